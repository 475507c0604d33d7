"""The nested robust synthesis studies of chapter 2 (``drake-coop nested single``, ``drake-coop
nested table-2.4``).

:mod:`~drake_coop.studies.nested.scenario` holds the scenario dataclasses (registered on import);
the runners, imported when a study runs, are :mod:`~drake_coop.studies.nested.single` (the single
agent of 2.4) and :mod:`~drake_coop.studies.nested.table24` (Table 2.4), whose Drake runs are in
:mod:`~drake_coop.studies.nested.flight`; ``drake-coop nested scale``
(:mod:`~drake_coop.studies.nested.scale`, runner :mod:`~drake_coop.studies.nested.scale_run`)
certifies large teams compositionally.
"""

from drake_coop.studies.nested.scale import NestedScaleScenario
from drake_coop.studies.nested.scenario import TABLE_2_4, NestedSingleScenario, NestedTable24Scenario, StepTracking

__all__ = ["NestedSingleScenario", "NestedTable24Scenario", "NestedScaleScenario", "StepTracking", "TABLE_2_4"]
