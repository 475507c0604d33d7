"""ASLB biped (dissertation chapter 6): 5R kinematics, agent split, contact / swing / force QPs, walking loop.

The faces a script uses: the planner (:class:`WalkSettings`, :class:`PhasePlanner`, :func:`walk`),
the outer loop of a commanded walk (:class:`GaitCommand`, :class:`HeadingTracker`) and the numbers
of a walk (:func:`gait_metrics`). The closed loop on the MultibodyPlant is
:func:`drake_coop.systems.aslb_walk.walk_on_plant`.
"""

from drake_coop.biped.gait_metrics import GaitMetrics, foot_slip, gait_metrics
from drake_coop.biped.heading import GaitCommand, HeadingTracker, PhaseReference
from drake_coop.biped.walking import PhasePlan, PhasePlanner, WalkLog, WalkSettings, walk

__all__ = ["GaitMetrics", "foot_slip", "gait_metrics", "GaitCommand", "HeadingTracker", "PhaseReference", "PhasePlan",
           "PhasePlanner", "WalkLog", "WalkSettings", "walk"]
