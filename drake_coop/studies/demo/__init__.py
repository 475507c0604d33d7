"""The demo study: H-inf norm gamma(a) of the chapter-3 three-F-16 system over the edge weight a.

:mod:`~drake_coop.studies.demo.scenario` holds the scenario dataclasses (registered on import),
:mod:`~drake_coop.studies.demo.run` the runner (imported when the study runs).
"""

from drake_coop.studies.demo.scenario import DemoScenario, Reference, Simulation, Sweep

__all__ = ["DemoScenario", "Reference", "Simulation", "Sweep"]
