"""The edge-weight studies of chapters 3 and 4 (``drake-coop edges nominal | robust | envelope |
distributed``).

:mod:`~drake_coop.studies.edges.scenario` holds the scenario dataclasses (registered on import);
the runners, imported when a study runs, are :mod:`~drake_coop.studies.edges.chapter3`
(Algorithms 1 and 2, the flight envelope) and :mod:`~drake_coop.studies.edges.distributed`
(Algorithm 4).
"""

from drake_coop.studies.edges.scenario import (Disturbances, EdgesDistributedScenario, EdgesEnvelopeScenario,
                                              EdgesNominalScenario, EdgesRobustScenario, TimeDomain, Uncertain)

__all__ = ["EdgesNominalScenario", "EdgesRobustScenario", "EdgesEnvelopeScenario", "EdgesDistributedScenario",
           "Uncertain", "TimeDomain", "Disturbances"]
