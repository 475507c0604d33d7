"""Contact-phase optimization with the LIPM (6.30)-(6.36) and the minimized first-phase horizon.

State of a phase: ``xc = [dr (2), dr_dot (2)]``, the contact foot relative to the CoM in the body
x-z plane; ``dr_ddot = w0^2 dr`` (6.30), Euler-discretized (6.31): ``xc_{k+1} = Phi xc_k``.
Phase 1 starts from the measured state (foot position from the sensors, ``dr_dot = -u_B``), so its
trajectory is fixed once its horizon ``N_1`` is; phases ``p = 2..N_p`` have free initial states
(the foot placements and, by continuity (6.34), the CoM velocity), horizon ``N_n`` and bounds of
the leg in contact (6.35), alternating between the legs.

One QP structure serves every ``N_1``: only the continuity right-hand side (the velocity at the end
of phase 1, closed form) changes, updated in place. ``N_1`` is minimized by enumeration over
``[n_min, N_n]``: candidates whose phase-1 trajectory leaves the bounds are infeasible; among the
rest the one with the smallest mean stage cost of (6.36) over the whole horizon is kept (the
smallest such ``N_1`` on ties).

Lateral capture (ours, ``capture_margin``). Bounds (6.35) and cost (6.36) alone favour plans that
bring the CoM to rest over the stance foot at the edge of its box (v_z -> 0, dr -> 0): a balanced
inverted pendulum, feasible in the model but with no margin. Any mismatch (the force QP and the
swing leg move the base differently from the LIPM) then leaves a sideways velocity that the next
foot, confined to its side of the CoM, cannot catch. Requiring the lateral capture point to lie
``capture_margin`` beyond the foot on the stance side in every planned phase makes each step
reverse the sway, with that margin against the mismatch.

(6.36)'s second term weights ``[0 I] x`` with Q_p, the velocity again, which with Q_s = 5, Q_p = 2
caps the tracked speed at 5/7 of the command. We read it as the position ``[I 0] x`` (keep the foot
near the CoM); ``second_term="velocity"`` gives the literal reading.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError, InfeasibleError, OptionError

__all__ = ["ContactQP", "ContactPlan", "lipm_matrices"]


def lipm_matrices(omega0: float, dt: float, discretization: str = "euler"):
    """(A_lipm, Phi) of (6.30)-(6.31): ``Phi = I + dt A_lipm`` (Euler, (6.31)) or ``expm(dt A_lipm)``
    (``"exact"``: the zero-order-hold transition of the continuous LIPM)."""
    A = np.zeros((4, 4))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = omega0 ** 2 * np.eye(2)
    if discretization == "euler":
        return A, np.eye(4) + dt * A
    if discretization == "exact":
        c, s = np.cosh(omega0 * dt), np.sinh(omega0 * dt)
        Phi = np.block([[c * np.eye(2), s / omega0 * np.eye(2)], [omega0 * s * np.eye(2), c * np.eye(2)]])
        return A, Phi
    raise OptionError(f"lipm_matrices: discretization must be 'euler' or 'exact', got {discretization!r}")


@dataclass(frozen=True)
class ContactPlan:
    """Result of :meth:`ContactQP.solve`.

    Attributes
    ----------
    n1 : int
        Minimized horizon of the current phase.
    phases : list of ndarray
        Per phase p, the LIPM states (N_p, 4) (phase 1 has n1 rows).
    next_foothold : ndarray (2,)
        Initial contact point of phase 2 relative to the CoM (x, z): the swing target.
    cost : float
        Mean stage cost of the chosen horizon.
    costs : dict
        Mean cost per feasible candidate N_1.
    solve_ms : float
        Wall time of all QP solves of this call.
    n_solves : int
    relaxed : bool
        No plan met phase 1's bounds: the shortest recovery phase was taken (``recovery_min``).
    """

    n1: int
    phases: list
    next_foothold: np.ndarray
    cost: float
    costs: dict
    solve_ms: float
    n_solves: int
    relaxed: bool = False


class ContactQP:
    """The contact-phase QP (6.33), built once and re-solved with updated data.

    Parameters
    ----------
    omega0, dt : float
        LIPM frequency sqrt(g / h) and sampling time.
    n_n, n_p : int
        Nominal phase horizon and number of phases.
    q_s, q_p : float
        Weights of (6.36).
    bounds : dict
        Per leg "R" / "L": (lower (2,), upper (2,)) of the contact point in x, z relative to the CoM.
    n_min : int
        Shortest admissible first phase.
    second_term : "position" or "velocity"
        Reading of (6.36)'s Q_p term (see the module docstring).
    n_future : int, optional
        Horizon of the phases p >= 2 (default ``n_n``, the dissertation's nominal). Only phase 1 is
        executed before replanning, so the dissertation plans footholds for 1 s phases that last
        about a quarter of that; a shorter ``n_future`` plans for the phases actually walked.
    capture_margin : float, optional
        Ours (None: off). At the start of every planned phase p >= 2 the lateral divergent
        component ``dr_z + dr_z_dot / omega0`` (the foot relative to the capture point) lies on
        the stance leg's side by at least this margin [m]: the foot lands outside the capture
        point and the stance turns the sideways motion back towards the other leg.
    discretization : "euler" or "exact"
        (6.31)'s Euler step ``I + dt A`` or the exact transition ``expm(dt A)`` (ours; at
        dt = 0.05 s, omega0 dt = 0.27 and Euler's unstable mode grows 1.27 instead of 1.31 per
        step, so a planned phase of 5 steps under-predicts the sway by 15 %).
    friction : float, optional
        Ours (None: off). The friction pyramid (6.55) mapped into the LIPM: the contact force of a
        pendulum of height h points from the foot to the CoM, so ``|f_t| / f_n = |dr_x| / h`` and
        ``|f_s| / f_n = |dr_z| / h``; every planned contact point keeps ``|dr_x|, |dr_z| <=
        0.707 mu h`` (the bounds are intersected with this box).
    recovery_min : int, optional
        Ours (None: off). When the measured phase 1 leaves its bounds for every horizon (after a
        push), take the shortest horizon from ``recovery_min`` up for which the later phases can
        be planned (phase 1 unchecked; then also without the capture margin) instead of failing.
    backend : {"workspace", "drake"}
        How the QP is solved (:mod:`drake_coop.biped.qp_backend`; the workspace warm-starts each
        candidate N_1 from the last solve on the same leg).
    """

    def __init__(self, omega0: float, dt: float, n_n: int, n_p: int, q_s: float, q_p: float, bounds: dict,
                 n_min: int = 3, second_term: str = "position", n_future: int | None = None,
                 capture_margin: float | None = None, discretization: str = "euler", friction: float | None = None,
                 recovery_min: int | None = None, backend: str = "workspace"):
        from pydrake.solvers import MathematicalProgram

        from drake_coop.biped.qp_backend import QpSolver

        if n_p < 2 or n_n < 2 or not 1 <= n_min <= n_n:
            raise DimensionError(f"ContactQP: need n_p >= 2, n_n >= 2, 1 <= n_min <= n_n; got {n_p}, {n_n}, {n_min}")
        if second_term not in ("position", "velocity"):
            raise OptionError(f"ContactQP: second_term must be 'position' or 'velocity', got {second_term!r}")
        self.dt, self.n_max, self.n_p, self.n_min = dt, n_n, n_p, n_min
        n_n = n_n if n_future is None else int(n_future)
        if n_n < 2:
            raise DimensionError(f"ContactQP: n_future must be >= 2, got {n_n}")
        self.n_n = n_n
        self.q_s, self.q_p, self.second_term = q_s, q_p, second_term
        self.bounds = {k: (np.asarray(v[0], float), np.asarray(v[1], float)) for k, v in bounds.items()}
        self.recovery_min = None if recovery_min is None else max(2, int(recovery_min))
        if friction is not None:
            from drake_coop.biped.force_qp import FRICTION_SCALE

            c = FRICTION_SCALE * float(friction) * 9.81 / omega0 ** 2
            self.bounds = {k: (np.maximum(lo, -c), np.minimum(hi, c)) for k, (lo, hi) in self.bounds.items()}
        _, self.Phi = lipm_matrices(omega0, dt, discretization)
        self.powers = [np.linalg.matrix_power(self.Phi, k) for k in range(max(n_n, self.n_max) + 1)]
        self.prog = MathematicalProgram()
        nz = 4 * (n_p - 1)
        self.z = self.prog.NewContinuousVariables(nz, "z")
        # stage cost of a phase as a quadratic in its initial state: sum_k |u + v_k|^2 Q_s + |s_k|^2 Q_p
        Sv = np.hstack([np.zeros((2, 2)), np.eye(2)])
        Ss = np.hstack([np.eye(2), np.zeros((2, 2))]) if second_term == "position" else Sv
        self._Hv = sum(P.T @ Sv.T @ Sv @ P for P in self.powers[:n_n])
        self._Hs = sum(P.T @ Ss.T @ Ss @ P for P in self.powers[:n_n])
        self._gv = sum(Sv @ P for P in self.powers[:n_n])      # sum_k v_k = gv z
        H = np.kron(np.eye(n_p - 1), 2 * (q_s * self._Hv + q_p * self._Hs))
        self.cost = self.prog.AddQuadraticCost(H, np.zeros(nz), self.z, is_convex=True)
        # continuity (6.34): velocity of z_2 given; v(end of p) = v(z_{p+1})
        Aeq = np.zeros((2 * (n_p - 1), nz))
        Aeq[0:2, 2:4] = np.eye(2)
        End = Sv @ self.powers[n_n]
        for p in range(1, n_p - 1):
            Aeq[2 * p:2 * p + 2, 4 * (p - 1):4 * p] = End
            Aeq[2 * p:2 * p + 2, 4 * p + 2:4 * p + 4] = -np.eye(2)
        self.cont = self.prog.AddLinearEqualityConstraint(Aeq, np.zeros(Aeq.shape[0]), self.z)
        # bounds (6.35) on positions of every step of phases 2..N_p
        Sp = np.hstack([np.eye(2), np.zeros((2, 2))])
        rows = [Sp @ P for P in self.powers[:n_n]]
        self._Abound = np.kron(np.eye(n_p - 1), np.vstack(rows))
        self.bnd = self.prog.AddLinearConstraint(self._Abound, -np.ones(self._Abound.shape[0]),
                                                 np.ones(self._Abound.shape[0]), self.z)
        # ours (capture_margin): the lateral divergent component e = dr_z + dr_z_dot / w0 at the start
        # of every planned phase points to the side of its stance leg by at least the margin, so
        # each stance turns the sideways motion back (the foot lands outside the capture point)
        self.capture_margin, self.omega0 = capture_margin, omega0
        self.cap = None
        if capture_margin is not None:
            Ae = np.kron(np.eye(n_p - 1), np.array([[0.0, 1.0, 0.0, 1.0 / omega0]]))
            self.cap = self.prog.AddLinearConstraint(Ae, -np.ones(n_p - 1), np.ones(n_p - 1), self.z)
        self.qp = QpSolver(self.prog, self.z, {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000, "polishing": 1},
                           backend, n_p)
        #: one QpTiming per solve (every candidate N_1)
        self.timings = []

    def _phase1(self, x0, n1, u):
        traj = np.array([self.powers[k] @ x0 for k in range(n1)])
        return traj, self.powers[n1] @ x0

    def _stage(self, traj, u):
        v, s = traj[:, 2:4], (traj[:, 0:2] if self.second_term == "position" else traj[:, 2:4])
        return float(self.q_s * np.sum((u + v) ** 2) + self.q_p * np.sum(s ** 2))

    def solve(self, x0, contact_leg: str, u_ref_xz, n1: int | None = None) -> ContactPlan:
        """Plan the phases from the measured LIPM state ``x0`` of the leg in contact.

        ``n1``: a fixed first-phase horizon (ours: the rest of a phase under way, replanned from the
        state measured during it; phase 1's bounds are then not checked, it is under way). If no
        horizon in ``[n_min, N_n]`` is feasible, the longest feasible shorter one (>= 2) is taken
        (``ContactPlan.n1 < n_min`` tells).

        Raises
        ------
        InfeasibleError
            No admissible first-phase horizon.
        """
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.size != 4:
            raise DimensionError(f"ContactQP.solve: x0 expected 4 entries, got {x0.size}")
        u = np.asarray(u_ref_xz, float).reshape(2)
        legs = [contact_leg if p % 2 == 0 else ("L" if contact_leg == "R" else "R") for p in range(self.n_p)]
        lb = np.concatenate([np.tile(self.bounds[leg][0], self.n_n) for leg in legs[1:]])
        ub = np.concatenate([np.tile(self.bounds[leg][1], self.n_n) for leg in legs[1:]])
        self.bnd.evaluator().UpdateCoefficients(self._Abound, lb, ub)
        if self.cap is not None:
            m = float(self.capture_margin)
            side = [1.0 if float(np.mean(self.bounds[leg][1][1] + self.bounds[leg][0][1])) > 0 else -1.0
                    for leg in legs[1:]]
            self.cap.evaluator().set_bounds(np.array([m if sd > 0 else -np.inf for sd in side]),
                                            np.array([np.inf if sd > 0 else -m for sd in side]))
        nz = self.z.size
        b = np.kron(np.ones(self.n_p - 1), 2 * self.q_s * (self._gv.T @ u))
        const = (self.n_p - 1) * self.n_n * self.q_s * float(u @ u)
        self.cost.evaluator().UpdateCoefficients(self.cost.evaluator().Q(), b, const, True)
        lo1, hi1 = self.bounds[contact_leg]
        t0 = time.perf_counter()
        best, costs, n_solves = None, {}, 0
        beq = np.zeros(2 * (self.n_p - 1))
        def search(candidates, stop_on_exit, check_phase1=True):
            nonlocal best, n_solves
            for n1 in candidates:
                traj1, end1 = self._phase1(x0, n1, u)
                if check_phase1 and (np.any(traj1[:, 0:2] < lo1 - 1e-9) or np.any(traj1[:, 0:2] > hi1 + 1e-9)):
                    if stop_on_exit:
                        break  # every longer phase 1 contains this prefix, so it is infeasible too
                    continue
                beq[0:2] = end1[2:4]
                self.cont.evaluator().UpdateCoefficients(self.cont.evaluator().GetDenseA(), beq)
                res = self.qp.solve(contact_leg, self.timings)
                n_solves += 1
                if not res.success:
                    continue
                total = (res.objective + self._stage(traj1, u)) / (n1 + (self.n_p - 1) * self.n_n)
                costs[n1] = total
                if best is None or total < best[0] - 1e-12:
                    best = (total, n1, res.x, traj1)

        if n1 is not None:
            search([int(n1)], False, check_phase1=False)
            if best is None and self.cap is not None:
                lo_c, hi_c = self.cap.evaluator().lower_bound(), self.cap.evaluator().upper_bound()
                self.cap.evaluator().set_bounds(-np.inf * np.ones(lo_c.size), np.inf * np.ones(hi_c.size))
                search([int(n1)], False, check_phase1=False)
                self.cap.evaluator().set_bounds(lo_c, hi_c)
            if best is None:
                raise InfeasibleError(f"ContactQP: no plan with the first phase fixed to {n1} samples from "
                                      f"x0 = {np.round(x0, 4)} (leg {contact_leg})")
        else:
            search(range(self.n_min, self.n_max + 1), True)
        if best is None:   # fall back to the longest feasible phase shorter than n_min
            for n1 in range(self.n_min - 1, 1, -1):      # >= 2: a swing needs 3 samples
                search([n1], False)
                if best is not None:
                    break
        relaxed = best is None and self.recovery_min is not None
        if relaxed:
            # ours: the measured phase 1 leaves its box (a push, a slip): step as soon as a plan of
            # the later phases exists, then without the capture margin
            for n1 in range(self.recovery_min, self.n_min + 1):
                search([n1], False, check_phase1=False)
                if best is not None:
                    break
            if best is None and self.cap is not None:
                lo_c, hi_c = self.cap.evaluator().lower_bound(), self.cap.evaluator().upper_bound()
                self.cap.evaluator().set_bounds(-np.inf * np.ones(lo_c.size), np.inf * np.ones(hi_c.size))
                for n1 in range(self.recovery_min, self.n_min + 1):
                    search([n1], False, check_phase1=False)
                    if best is not None:
                        break
                self.cap.evaluator().set_bounds(lo_c, hi_c)
        solve_ms = 1e3 * (time.perf_counter() - t0)
        if best is None:
            raise InfeasibleError(f"ContactQP: no feasible first-phase horizon in [2, {self.n_max}] "
                                  f"from x0 = {np.round(x0, 4)} (leg {contact_leg})")
        total, n1, z, traj1 = best
        phases = [traj1] + [np.array([self.powers[k] @ z[4 * p:4 * p + 4] for k in range(self.n_n)])
                            for p in range(self.n_p - 1)]
        return ContactPlan(n1, phases, z[0:2].copy(), total, costs, solve_ms, n_solves, relaxed)
