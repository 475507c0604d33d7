"""Cooperative MPC docking (chapter 5): task prioritization, Euler discretization, condensed
prediction, the implicit LMPC, the NMPC trajectory generator, the selector of Fig. 5.1 and the
docking metrics judged from a simulation.

Heavy modules (pydrake solvers) are imported by the classes that need them.
"""

from drake_coop.mpc.condensed import Prediction, prediction_matrices
from drake_coop.mpc.discretize import EulerLinearization, euler_linearize, euler_rollout, euler_step
from drake_coop.mpc.docking_metrics import docking_metrics, percentiles_ms, relative_states
from drake_coop.mpc.lmpc import LinearMpc, hover_dare
from drake_coop.mpc.lmpc_options import LmpcOptions, LmpcSolution
from drake_coop.mpc.nmpc import NmpcOptions, NmpcSolution, NonlinearMpc
from drake_coop.mpc.qp_solvers import make_qp_solver, osqp_settings
from drake_coop.mpc.reference import align_yaw, rover_horizon, rover_target_state, segments_reference, target_horizon
from drake_coop.mpc.selector import DockingController, Selector, SelectorOptions
from drake_coop.mpc.task_priority import (DISSERTATION_PRIORITY, QUADROTOR_SUBSETS, NullSpaceRecursion, TaskCost,
                                          TaskSet, null_space_recursion, relative_task_matrix, state_subset_tasks)

__all__ = [
    "Prediction", "prediction_matrices", "EulerLinearization", "euler_linearize", "euler_rollout", "euler_step",
    "docking_metrics", "percentiles_ms", "relative_states",
    "LinearMpc", "LmpcOptions", "LmpcSolution", "hover_dare", "make_qp_solver", "osqp_settings",
    "NonlinearMpc", "NmpcOptions", "NmpcSolution", "DockingController", "Selector", "SelectorOptions",
    "align_yaw", "rover_horizon", "rover_target_state", "segments_reference", "target_horizon",
    "DISSERTATION_PRIORITY", "QUADROTOR_SUBSETS", "NullSpaceRecursion", "TaskCost", "TaskSet",
    "null_space_recursion", "relative_task_matrix", "state_subset_tasks",
]
