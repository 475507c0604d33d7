"""Options and the per-step result of the LMPC (:class:`~drake_coop.mpc.lmpc.LinearMpc`), and the
check of typed option strings shared by the MPC modules.

Examples
--------
>>> LmpcOptions(solver="clarabel").qp_backend
'workspace'
>>> LmpcOptions(solver="gurobi")
Traceback (most recent call last):
...
drake_coop.errors.OptionError: LmpcOptions.solver = 'gurobi': expected one of ('osqp', 'clarabel')
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from drake_coop.errors import DimensionError, OptionError
from drake_coop.mpc.condensed import toeplitz_states
from drake_coop.mpc.task_priority import DISSERTATION_PRIORITY

__all__ = ["LmpcOptions", "LmpcSolution", "QpSolverName", "QpBackend", "check_choice"]

QpSolverName = Literal["osqp", "clarabel"]
QpBackend = Literal["workspace", "drake"]


def check_choice(owner: str, name: str, value, kind) -> None:
    """Raise :class:`~drake_coop.errors.OptionError` unless ``value`` is one of the ``Literal``
    type ``kind``'s values; the message names ``owner.name`` and the allowed values."""
    allowed = get_args(kind)
    if value not in allowed:
        raise OptionError(f"{owner}.{name} = {value!r}: expected one of {allowed}")


@dataclass(frozen=True)
class LmpcOptions:
    """LMPC parameters (Table 5.1a: M = 14, Q = 3 I, R = 3 I, Q_s from the DARE).

    Attributes
    ----------
    horizon, dt : int, float
        Prediction horizon ``M`` and sample time [s] (the dissertation gives no LMPC sample time).
    q, r : float
        ``Q = q I``, ``R = r I``.
    priority : dict
        Priority map on the state subsets p, v, e, w.
    a_ij : float
        Edge weight from the neighbour (leader) to this agent.
    tilt_max_deg, speed_xy_max, speed_z_max : float
        Soft state bounds: roll/pitch, horizontal and vertical speed [m/s].
    cone_slope, cone_margin, descent_tau, touchdown_speed : float
        The approach constraint ``kappa``, ``h_0`` [m], ``tau`` [s], ``v_td`` [m/s].
    slack_weight : float
        ``rho`` of the soft constraints.
    solver : {"osqp", "clarabel"}
    eps : float
        OSQP absolute and relative tolerance (of the normalized, rescaled QP; polishing then gives
        the active-set solution).
    qp_backend : {"workspace", "drake"}
        OSQP through a persistent :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace` (set up
        once, updated in place, warm-started primal and dual), or through Drake's ``OsqpSolver``
        (set up anew every step, primal warm start). Clarabel always runs through Drake.
    screen_rows : bool
        Workspace only: solve the QP first without the soft state rows, and with them only when
        that solution violates one of them or the last solution had one active
        (:class:`~drake_coop.lmi.osqp_screen.RowScreen`; exact: a solution that satisfies the rows
        left out solves the full QP).
    """

    horizon: int = 14
    dt: float = 0.04
    q: float = 3.0
    r: float = 3.0
    priority: dict = field(default_factory=lambda: dict(DISSERTATION_PRIORITY))
    a_ij: float = 1.0
    tilt_max_deg: float = 25.0
    speed_xy_max: float = 4.0
    speed_z_max: float = 3.0
    cone_slope: float = 1.0
    cone_margin: float = 0.1
    descent_tau: float = 1.0
    touchdown_speed: float = 0.25
    slack_weight: float = 1e4
    solver: QpSolverName = "osqp"
    eps: float = 1e-3
    qp_backend: QpBackend = "workspace"
    screen_rows: bool = True

    def __post_init__(self):
        check_choice("LmpcOptions", "solver", self.solver, QpSolverName)
        check_choice("LmpcOptions", "qp_backend", self.qp_backend, QpBackend)
        if int(self.horizon) != self.horizon or self.horizon < 2 or not self.dt > 0:
            raise DimensionError(f"LmpcOptions: horizon must be an integer >= 2 and dt > 0, got {self.horizon}, "
                                 f"{self.dt}")


@dataclass(frozen=True)
class LmpcSolution:
    """One LMPC step: the input to apply, the plan and solver statistics.

    ``X`` (M + 1, 12), the states predicted by (5.11)-(5.12) under the plan ``U``, is computed
    when first read (the controller does not need it).

    Attributes
    ----------
    u : numpy.ndarray (4,)
        The input to apply, ``U[0]``.
    U : numpy.ndarray (M, 4)
        The planned inputs.
    success : bool
    slack : numpy.ndarray (2,)
        The soft constraints' slacks (state bounds, approach constraint).
    solve_ms, step_ms : float
        Wall time of the QP solve (for the workspace: reading the program, updating and solving)
        and of the whole step.
    iterations : int
        OSQP iterations (0 for Clarabel).
    cost : float
        The QP's optimal cost (unscaled).
    """

    u: np.ndarray
    U: np.ndarray
    success: bool
    slack: np.ndarray
    solve_ms: float
    step_ms: float
    iterations: int
    cost: float
    _prediction: tuple = field(default=(), repr=False, compare=False)

    @property
    def X(self) -> np.ndarray:
        """The predicted states (M + 1, 12) of (5.11)-(5.12) under ``U``."""
        X = self.__dict__.get("_X")
        if X is None:
            x0, B, U, u_c, dm = self._prediction           # X = x + Gd + H z (x0 = x + Gd), z = (U - u_c) / dm
            X = x0 + toeplitz_states(B, ((U - u_c) / dm).ravel())
            object.__setattr__(self, "_X", X)
        return X
