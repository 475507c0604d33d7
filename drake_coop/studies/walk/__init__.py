"""The walk studies (chapter 6): ``drake-coop walk`` (the planner of 6.4 and its closed loop on the
plant) and ``drake-coop walk sweep`` (the closed loop over commands, friction, pushes and gains).

Importing this package registers both studies; the runners are in :mod:`.run` and :mod:`.sweep`.
"""

from drake_coop.studies.walk.run import run_walk, summarize
from drake_coop.studies.walk.scenario import (GAIN_RANGES, KD_PER_KP, WalkCommand, WalkPhysics, WalkPlanner, WalkPush,
                                              WalkScenario, closed_loop_options, gait_command, kd_of, planner_settings)
from drake_coop.studies.walk.sweep import WalkSweepScenario, run_walk_sweep

__all__ = ["run_walk", "summarize", "GAIN_RANGES", "KD_PER_KP", "kd_of", "WalkCommand", "WalkPhysics", "WalkPlanner", "WalkPush",
           "WalkScenario", "closed_loop_options", "gait_command", "planner_settings", "WalkSweepScenario",
           "run_walk_sweep"]
