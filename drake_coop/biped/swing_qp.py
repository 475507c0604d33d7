"""Swing-phase optimization (6.37)-(6.42): a Bezier curve from the lifted foot to the next foothold.

The curve has ``n_b`` control points in 3-D (body frame, relative to the CoM): the first and last
are ``c_b`` (6.38), the current foot and the next contact phase's initial point, the interior
ones ``v_b`` are optimized. Samples ``k = 1..N`` at ``s_k = (k-1)/(N-1)`` give (6.40)
``x_k = J_bc(k) c_b + J_bv(k) v_b`` and the velocities with ``dJ``. The cost (6.42) pulls the start
velocity along n_0 (towards the CoM: the foot lifts), the end velocity along n_f (away from the
CoM: it lands) and the samples towards the straight line L.

(6.42) compares unit vectors with velocities and the vector L with positions; we scale the unit
vectors by the mean swing speed ``|L| / T`` and measure the distance of each sample from its point
``x_1 + s_k L`` on the line. State bounds (6.41) are the swing leg's box, with the ground as the
lower bound of y.

Examples
--------
>>> qp = SwingQP(n_b=6, dt=0.05)
>>> plan = qp.solve([0.0, -0.34, 0.15], [0.1, -0.34, 0.15], n=8,
...                 lower=[-0.2, -0.34, 0.05], upper=[0.2, -0.2, 0.3])
>>> bool(plan.points[:, 1].max() > -0.34)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from drake_coop.errors import DimensionError, InfeasibleError

__all__ = ["SwingQP", "SwingPlan", "bezier_matrices"]


def bezier_matrices(n_b: int, n: int, duration: float):
    """Bernstein sample matrices B (n, n_b) and dB/dt (n, n_b) at s_k = k / (n-1)."""
    s = np.linspace(0.0, 1.0, n)
    d = n_b - 1
    B = np.column_stack([comb(d, j) * s ** j * (1 - s) ** (d - j) for j in range(n_b)])
    dB = np.zeros_like(B)
    for j in range(n_b):
        t1 = j * s ** np.maximum(j - 1, 0) * (1 - s) ** (d - j) if j > 0 else 0.0
        t2 = (d - j) * s ** j * (1 - s) ** np.maximum(d - j - 1, 0) if j < d else 0.0
        dB[:, j] = comb(d, j) * (t1 - t2)
    return B, dB / duration


@dataclass(frozen=True)
class SwingPlan:
    """Swing samples ``points`` (n, 3) and ``velocities`` (n, 3); control points (n_b, 3); timing."""

    points: np.ndarray
    velocities: np.ndarray
    control_points: np.ndarray
    cost: float
    solve_ms: float


class SwingQP:
    """The swing QP (6.39), one MathematicalProgram per horizon N (built on first use, then updated).

    Parameters
    ----------
    n_b : int
        Number of Bezier control points (>= 3).
    dt : float
    q_0, q_f, q_t : float
        Weights of (6.42).
    backend : {"workspace", "drake"}
        How the QP is solved (:mod:`drake_coop.biped.qp_backend`).
    """

    def __init__(self, n_b: int = 6, dt: float = 0.05, q_0: float = 12.5, q_f: float = 12.5, q_t: float = 30.0,
                 backend: str = "workspace"):
        if n_b < 3:
            raise DimensionError(f"SwingQP: n_b must be >= 3, got {n_b}")
        self.n_b, self.dt, self.q_0, self.q_f, self.q_t = n_b, dt, q_0, q_f, q_t
        self._progs = {}
        self.backend = backend
        #: one QpTiming per solve
        self.timings = []

    def _program(self, n: int):
        from pydrake.solvers import MathematicalProgram

        from drake_coop.biped.qp_backend import QpSolver

        if n in self._progs:
            return self._progs[n]
        T = (n - 1) * self.dt
        B, dB = bezier_matrices(self.n_b, n, T)
        nv = 3 * (self.n_b - 2)
        prog = MathematicalProgram()
        v = prog.NewContinuousVariables(nv, "v_b")
        # x_k = Jc(k) c_b + Jv(k) v_b, with c_b = [P_0; P_last] and v_b = [P_1; ...; P_{n_b-2}]
        Jc = np.kron(B[:, [0, -1]], np.eye(3))
        Jv = np.kron(B[:, 1:-1], np.eye(3))
        dJc = np.kron(dB[:, [0, -1]], np.eye(3))
        dJv = np.kron(dB[:, 1:-1], np.eye(3))
        H = 2 * (self.q_0 * dJv[:3].T @ dJv[:3] + self.q_f * dJv[-3:].T @ dJv[-3:] + self.q_t * Jv.T @ Jv)
        cost = prog.AddQuadraticCost(H, np.zeros(nv), v, is_convex=True)
        inner = slice(3, 3 * (n - 1))   # the end samples are c_b itself: bound the interior ones
        lim = prog.AddLinearConstraint(Jv[inner], -np.ones(3 * (n - 2)), np.ones(3 * (n - 2)), v)
        # no polishing: the bounds are rarely active here (OSQP then prints "Polishing not needed" to
        # stdout on every solve, whatever its verbose setting) and eps 1e-7 is far below the mm scale
        qp = QpSolver(prog, v, {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": 0, "max_iter": 20000}, self.backend, n)
        entry = dict(prog=prog, v=v, cost=cost, lim=lim, Jc=Jc, Jv=Jv, dJc=dJc, dJv=dJv, H=H, T=T,
                     s=np.linspace(0, 1, n), qp=qp, inner=inner)
        self._progs[n] = entry
        return entry

    def solve(self, start, goal, n: int, lower, upper) -> SwingPlan:
        """Swing trajectory of ``n`` samples from ``start`` to ``goal`` (3-D, relative to the CoM).

        Raises
        ------
        InfeasibleError
            The bounds cannot be met (e.g. an endpoint outside them).
        """
        start, goal = (np.asarray(a, float).reshape(-1) for a in (start, goal))
        if start.size != 3 or goal.size != 3:
            raise DimensionError(f"SwingQP.solve: start and goal need 3 entries, got {start.size}, {goal.size}")
        if n < 3:
            raise DimensionError(f"SwingQP.solve: n must be >= 3, got {n}")
        e = self._program(n)
        cb = np.r_[start, goal]
        L = goal - start
        speed = np.linalg.norm(L) / e["T"]
        n0 = -start / np.linalg.norm(start)                     # (6.37)
        nf = goal / np.linalg.norm(goal)
        line = np.concatenate([start + sk * L for sk in e["s"]])
        # residuals r = A v + b with targets: (dJ0 v + dJc0 cb - speed n0), ...
        terms = [(self.q_0, e["dJv"][:3], e["dJc"][:3] @ cb - speed * n0),
                 (self.q_f, e["dJv"][-3:], e["dJc"][-3:] @ cb - speed * nf),
                 (self.q_t, e["Jv"], e["Jc"] @ cb - line)]
        b = sum(2 * w * A.T @ r for w, A, r in terms)
        c = sum(w * float(r @ r) for w, _, r in terms)
        e["cost"].evaluator().UpdateCoefficients(e["H"], b, c, True)
        inner = e["inner"]
        lo = np.tile(np.asarray(lower, float), n - 2) - (e["Jc"] @ cb)[inner]        # (6.41)
        hi = np.tile(np.asarray(upper, float), n - 2) - (e["Jc"] @ cb)[inner]
        e["lim"].evaluator().UpdateCoefficients(e["Jv"][inner], lo, hi)
        res = e["qp"].solve(None, self.timings)
        if not res.success:
            raise InfeasibleError(f"SwingQP: {res.status} (start {np.round(start, 3)}, goal {np.round(goal, 3)})",
                                  status=res.status)
        vb = res.x
        pts = (e["Jc"] @ cb + e["Jv"] @ vb).reshape(n, 3)
        vel = (e["dJc"] @ cb + e["dJv"] @ vb).reshape(n, 3)
        ctrl = np.vstack([start, vb.reshape(-1, 3), goal])
        return SwingPlan(pts, vel, ctrl, float(res.objective), res.timing.wall_ms)
