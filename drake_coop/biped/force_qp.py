"""Cooperative force optimization (6.46)-(6.60): agent dynamics, cooperation, contact and friction.

Per step ``k = 1..N`` the decision variables are the three agent states ``x_B`` (6), ``x_C``, ``x_S``
(9, the legs in contact and in swing), and for ``k < N`` the edge wrenches ``W_C``, ``W_S`` (6), the
contact force ``F_C`` (3, in F_B) and the leg torques ``tau_C``, ``tau_S`` (3). The QP is (6.52) with
absolute variables ``x = 0x + dx`` (the same problem as the dissertation's corrections, shifted):

- dynamics (6.46), Euler: ``(dt C_k - M_k) x_k + M_k x_{k+1} - dt (inputs) = -dt G_k`` for the base
  (inputs ``-W_C - W_S``), the swing leg (``S tau_S + [I;0] W_S``) and the contact leg
  (``S tau_C + J_C^T F_C + [I;0] W_C``). (6.46) omits the torques ``S tau``; without them the
  legs' joint rows could not be met; and its right side ``+dt G`` has the wrong sign for the
  gravity term G on the left of (6.20)/(6.44).
- cooperation (6.26): the independent rows of ``L x = 0``, base parts of x_C and x_S equal x_B.
- contact (6.29)/(6.54): the foot of the contact leg does not move in F_I,
  ``v_B + w_B x r_c + J_a theta_a_dot = 0`` (we keep the ``w x r`` term).
- friction pyramid (6.55) with n = y, t = x, s = z of F_B and ``F_n >= 0``. (6.56) as printed
  sums the unit vectors into one row and writes it twice with opposite signs (an equality);
  (6.55) is used.
- cost (6.57)-(6.60): ``Q_u |[v_x, v_z] - u_ref|^2 + Q_w |joint accelerations|^2``, plus (ours, to
  make the problem strictly convex and keep the swing foot on its Bezier path) small weights on
  ``w_B``, ``v_y`` (the LIPM's constant height), deviations of forces from their nominal values and
  of the swing joint rates from the swing plan (imposed by default, ``fix_swing``).

The program is built once per horizon N; per solve the dynamics and contact constraints are
updated in place with the matrices of the agents at the nominal configurations.

Size. With the cooperation constraints and the measured initial state passed to OSQP as equality
rows (``eliminate=False``), 24 of every step's 45 variables are copies (x_C and x_S repeat x_B)
and step 1 is fixed: 249 variables and 284 rows at N = 6. By default the same QP is solved in the
reduced variables ``z_k = [x_B, theta_C_dot, theta_S_dot]`` (k >= 1), ``x_k = T z_k``: the
cooperation constraints hold by construction (``ForcePlan.cooperation_residual`` is exactly 0), the
dynamics, contact and friction rows are the same rows with ``x_k`` substituted, and the cost is the
full cost restricted to the map (165 variables, 185 rows at N = 6; the tests check that both forms
give the same solution).

Solving (:mod:`drake_coop.biped.qp_backend`). Every kind of row is one binding over all steps (the
dynamics, the contact, the friction pyramid, the swing boxes), the Hessian (fixed per N, no
state-input terms) one cost on the states and one per step on the inputs, and the updated
matrices keep a fixed sparsity pattern (:mod:`~drake_coop.biped.force_pattern`). By default the QP
runs on a persistent OSQP workspace per N and stance leg, warm-started
(:mod:`~drake_coop.biped.force_start`); the per-solve updates go through the solver's update methods
with ``defer_program_writes`` (the workspace's data written directly, the program's bindings when
:meth:`ForceQP.program` is called: the same data, without converting it for Drake and reading it
back on every solve, 0.3 ms at N = 6); OSQP: eps 1e-3 with polishing
(the polished solution is the active-set one: the same as at eps 1e-5, to round-off, on every call
of a recorded closed loop; should polishing fail, ADMM continues at 1e-4 and 1e-5 and polishes
again), the rho update every 25 iterations (OSQP's default times it by the setup time, which on
a loaded machine changes the iteration count) and 5 Ruiz equilibration passes instead of 10: OSQP
redoes them on every matrix update, here every solve (0.115 of its 0.17 ms update at N = 6), and
passes 6-10 barely change the scaling (on a recorded 24-step closed loop, ADMM iterations mean /
p95 / max 33.2 / 50 / 175 against 32.7 / 50 / 175; the plans within 1.4e-13 of Drake's OsqpSolver
at eps 1e-5, the walk's metrics within 2e-15).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.biped.force_pattern import OnesTerms, PatternMatrix
from drake_coop.biped.force_start import nominal_start, shifted_start
from drake_coop.errors import DimensionError, InfeasibleError, OptionError

__all__ = ["ForceQP", "ForcePlan", "ForceWeights", "friction_margin", "FRICTION_SCALE", "OSQP_OPTIONS"]

#: the pyramid inscribed in the cone (6.55): ``|f_t|, |f_s| <= 0.707 mu f_n``
FRICTION_SCALE = 0.707

#: OSQP settings of the force QP
OSQP_OPTIONS = {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": 1, "polish_retries": 2, "adaptive_rho_interval": 25,
                "max_iter": 40000, "defer_program_writes": True, "scaling": 5}

#: x_k (24) = _T z_k with z_k = [x_B (6), theta_C_dot (3), theta_S_dot (3)]: the base parts of x_C, x_S are x_B
_T = np.zeros((24, 12))
_T[0:6, 0:6] = _T[6:12, 0:6] = _T[15:21, 0:6] = np.eye(6)
_T[12:15, 6:9] = _T[21:24, 9:12] = np.eye(3)


def friction_margin(F, mu: float) -> np.ndarray:
    """Smallest slack of the pyramid (6.55) per force row [N] (negative: violated); F rows [f_t, f_n, f_s]."""
    F = np.atleast_2d(np.asarray(F, float))
    c = FRICTION_SCALE * mu * F[:, 1]
    return np.min(np.column_stack([c - np.abs(F[:, 0]), c - np.abs(F[:, 2]),
                                   2 * c - np.abs(F[:, 0] + F[:, 2]), F[:, 1]]), axis=1)


@dataclass(frozen=True)
class ForceWeights:
    """Weights of the force QP: Q_u, Q_w of (6.57) and our regularization terms."""

    q_u: float = 100.0
    q_w: float = 5.0
    q_omega: float = 1000.0
    q_yaw: float | None = None
    q_vy: float = 1e5
    q_force: float = 1e-3
    q_swing: float = 1000.0


@dataclass(frozen=True)
class ForcePlan:
    """Solution: states ``x_B`` (N, 6), ``x_C``, ``x_S`` (N, 9); ``F`` (N-1, 3), ``W_C``, ``W_S`` (N-1, 6),
    ``tau_C``, ``tau_S`` (N-1, 3); nominal ``F0``; the largest dynamics residual; solve time [ms] (the
    ``Solve`` call: Drake's parse, OSQP setup, iterations and polishing); the largest residual of the
    cooperation constraints (6.26); OSQP iterations; CPU time of the ``Solve`` call [ms] (the wall
    time on a loaded machine includes waiting for a core)."""

    x_B: np.ndarray
    x_C: np.ndarray
    x_S: np.ndarray
    F: np.ndarray
    W_C: np.ndarray
    W_S: np.ndarray
    tau_C: np.ndarray
    tau_S: np.ndarray
    F0: np.ndarray
    dynamics_residual: float
    solve_ms: float
    cooperation_residual: float = 0.0
    iterations: int = 0
    solve_cpu_ms: float = 0.0


class ForceQP:
    """The cooperative force QP for horizons up to ``n_max`` (one program per N, built on first use).

    Parameters
    ----------
    dt, mu : float
        Sampling time and friction coefficient.
    weights : ForceWeights, optional
    fix_swing : bool
        Impose the swing plan's joint rates on the swing leg (so the foot lands on the foothold);
        False leaves them to the ``q_swing`` weight (the dissertation has neither).
    eliminate : bool
        Substitute the cooperation constraints (6.26) and the measured initial state into the
        program (default) instead of passing them to OSQP as equality rows: the same QP in 12
        instead of 24 state variables per step (see the module docstring).
    osqp_options : dict, optional
        OSQP settings (default :data:`OSQP_OPTIONS`).
    backend : {"workspace", "drake"}
        A persistent OSQP workspace per horizon and warm-start slot (default), or Drake's
        OsqpSolver set up on every solve (:mod:`drake_coop.biped.qp_backend`).
    warm_start : {"shift", "nominal", "slot"}
        Workspace backend, after the next-longer horizon of the same slot (the previous dt): its
        solution moved one step on, primal ("shift", default) or primal and dual ("nominal");
        otherwise the slot's last solution ("shift", "slot") or the nominal trajectory with the
        slot's dual ("nominal"). Same polished plans; ADMM iterations mean / p95 over a recorded
        24-step closed loop 33.2 / 50 ("shift"), 31.1 / 89 ("nominal"), 31.8 / 50 ("slot") (32.7 / 50,
        34.1 / 75 with 10 Ruiz passes).

    Attributes
    ----------
    timings : list of QpTiming
        One entry per solve (size: the horizon N).
    """

    def __init__(self, dt: float, mu: float, weights: ForceWeights | None = None, fix_swing: bool = True,
                 eliminate: bool = True, osqp_options: dict | None = None, backend: str = "workspace",
                 warm_start: str = "shift"):
        self.dt, self.mu, self.fix_swing, self.eliminate = dt, mu, fix_swing, bool(eliminate)
        self.w = ForceWeights() if weights is None else weights
        w = self.w
        #: per-axis weights of the base angular velocity (roll, yaw, pitch: F_B x, y, z)
        self._qw = np.array([w.q_omega, w.q_omega if w.q_yaw is None else w.q_yaw, w.q_omega])
        self.osqp_options = dict(OSQP_OPTIONS if osqp_options is None else osqp_options)
        self._progs = {}
        self.backend = backend
        self.timings = []
        if warm_start not in ("shift", "slot", "nominal"):
            raise OptionError(f"ForceQP: warm_start must be 'shift', 'slot' or 'nominal', got {warm_start!r}")
        self.warm = warm_start
        self._last = None

    # full variables of step k: x_B 0:6, x_C 6:15, x_S 15:24 | (k < N) W_C 24:30, W_S 30:36, F 36:39, tau_C 39:42,
    # tau_S 42:45. Eliminated: z_k = [x_B, theta_C_dot, theta_S_dot] for k >= 1, x_k = _T z_k, x_0 given.
    def _program(self, n: int):
        from pydrake.solvers import MathematicalProgram

        from drake_coop.biped.qp_backend import QpSolver

        if n in self._progs:
            return self._progs[n]
        if n < 2:
            raise DimensionError(f"ForceQP: horizon must be >= 2, got {n}")
        elim = self.eliminate
        nzs, k0, T = (12, 1, _T) if elim else (24, 0, np.eye(24))
        cidx, sidx = (slice(0, 9), slice(9, 12)) if elim else (slice(6, 15), slice(21, 24))
        prog = MathematicalProgram()
        Z = {k: prog.NewContinuousVariables(nzs, f"z{k}") for k in range(k0, n)}
        U = [prog.NewContinuousVariables(21, f"u{k}") for k in range(n - 1)]
        allv = np.concatenate([Z[k] for k in range(k0, n)] + U)
        nu_all = 21 * (n - 1)
        nr = nzs * (n - k0) + nu_all
        zoff = {k: nzs * (k - k0) for k in Z}
        uoff = [nzs * (n - k0) + 21 * k for k in range(n - 1)]
        # one binding per kind over all steps (the workspace reads each binding on every solve)
        dyn = prog.AddLinearEqualityConstraint(np.zeros((24 * (n - 1), nr)), np.zeros(24 * (n - 1)), allv)
        init = None
        if not elim:
            coop = np.hstack([np.vstack([np.eye(6), np.eye(6)]),
                              -np.kron(np.eye(2), np.hstack([np.eye(6), np.zeros((6, 3))]))])
            for k in range(n):
                prog.AddLinearEqualityConstraint(coop, np.zeros(12), Z[k])
            init = prog.AddBoundingBoxConstraint(np.zeros(24), np.zeros(24), Z[0])
        csteps = sorted(Z)
        ccols = np.concatenate([zoff[k] + np.arange(cidx.start, cidx.stop) for k in csteps])
        contact = prog.AddLinearEqualityConstraint(np.zeros((3 * len(csteps), ccols.size)), np.zeros(3 * len(csteps)),
                                                   allv[ccols])
        c = FRICTION_SCALE * self.mu
        Af = np.array([[1, -c, 0], [-1, -c, 0], [0, -c, 1], [0, -c, -1], [1, -2 * c, 1], [-1, -2 * c, -1],
                       [0, -1, 0]], float)
        prog.AddLinearConstraint(np.kron(np.eye(n - 1), Af), -np.inf * np.ones(7 * (n - 1)), np.zeros(7 * (n - 1)),
                                 np.concatenate([U[k][12:15] for k in range(n - 1)]))
        swing = prog.AddBoundingBoxConstraint(np.zeros(3 * (n - 1)), np.zeros(3 * (n - 1)),
                                              np.concatenate([Z[k][sidx] for k in range(1, n)]))
        # reduced -> full map y = P r + c(x_0); the cost is the full one of (6.57) restricted to it
        nx, nu = 24 * n, nu_all
        P = np.zeros((nx + nu, nr))
        for i, k in enumerate(range(k0, n)):
            P[24 * k:24 * k + 24, nzs * i:nzs * i + nzs] = T
        P[nx:, nzs * (n - k0):] = np.eye(nu)
        H = self._hessian(n)
        Hr = P.T @ H @ P
        # the Hessian has no state-input terms: one cost on the states, one on the inputs (Drake
        # stores a cost's Hessian dense; the workspace keeps its nonzeros and, with deferred
        # writes, updates only the linear terms: one update per cost and solve)
        nzv = nzs * (n - k0)
        if np.any(Hr[:nzv, nzv:]):
            raise AssertionError("ForceQP: the reduced Hessian couples states and inputs")   # pragma: no cover
        cost = [(sl, prog.AddQuadraticCost(Hr[sl, sl], np.zeros(sl.stop - sl.start), allv[sl], is_convex=True))
                for sl in (slice(0, nzv), slice(nzv, nr))]
        # fixed sparsity patterns of the updated constraint matrices (explicit zeros kept): the
        # structural nonzeros of the agents' blocks, whatever the values at a state (zero
        # velocities zero the Coriolis terms, theta_0 = 0 zeros Jacobian entries)
        ones = OnesTerms()
        A1 = np.abs(self._blocks(ones, ones.leg(), ones.leg())[0]) > 0
        T1 = np.abs(T) > 0
        dyn_local, rows, cols = [], [], []
        for k in range(n - 1):
            Ab = [(A1[:, 24:48].astype(float) @ T1) > 0, A1[:, 48:]]
            colmap = [zoff[k + 1] + np.arange(nzs), uoff[k] + np.arange(21)]
            if k >= k0:
                Ab.insert(0, (A1[:, :24].astype(float) @ T1) > 0)
                colmap.insert(0, zoff[k] + np.arange(nzs))
            r, cc = np.nonzero(np.hstack(Ab))
            dyn_local.append((r, cc))
            rows.append(24 * k + r), cols.append(np.concatenate(colmap)[cc])
        dyn_pattern = PatternMatrix(np.concatenate(rows), np.concatenate(cols), (24 * (n - 1), nr))
        cr, cc = np.nonzero(np.ones((3, 9)))
        contact_pattern = PatternMatrix(np.concatenate([3 * i + cr for i in range(len(csteps))]),
                                        np.concatenate([9 * i + cc for i in range(len(csteps))]),
                                        (3 * len(csteps), ccols.size))
        e = dict(prog=prog, dyn=dyn, contact=contact, init=init, swing=swing, cost=cost, Hr=Hr, P=P,
                 dyn_local=dyn_local, dyn_pattern=dyn_pattern, contact_pattern=contact_pattern, csteps=csteps,
                 cmask=(cr, cc),
                 PtH0=P.T @ H[:, :24], allv=allv, nx=nx, nu=nu, T=T, k0=k0,
                 qp=QpSolver(prog, allv, self.osqp_options, self.backend, n))
        self._progs[n] = e
        return e

    def program(self, n: int):
        """The MathematicalProgram of horizon ``n`` (built if needed), its bindings holding the data
        of the last solve (deferred updates written first)."""
        e = self._program(n)
        e["qp"].sync_program()
        return e["prog"]

    def _hessian(self, n: int) -> np.ndarray:
        """Hessian of (6.57)-(6.60) and our regularization over the full variables of horizon n."""
        nx, nu = 24 * n, 21 * (n - 1)
        w, dt = self.w, self.dt
        d = np.zeros(24)
        d[[0, 2]], d[1], d[3:6], d[21:24] = 2 * w.q_u, 2 * w.q_vy, 2 * self._qw, 2 * w.q_swing
        H = np.zeros((nx + nu, nx + nu))
        H[:nx, :nx] = np.diag(np.tile(d, n))
        D = np.zeros((6 * (n - 1), nx))                                   # (6.59)-(6.60)
        for k in range(n - 1):
            for j, col in enumerate(list(range(12, 15)) + list(range(21, 24))):
                D[6 * k + j, 24 * k + col] = -1.0 / dt
                D[6 * k + j, 24 * (k + 1) + col] = 1.0 / dt
        H[:nx, :nx] += 2 * w.q_w * D.T @ D
        H[nx:, nx:] += 2 * w.q_force * np.eye(nu)
        return H

    def _blocks(self, tB, tC, tS):
        """Dynamics rows (24 x 69) at one step from the agents' terms (AgentTerms)."""
        dt = self.dt
        A = np.zeros((24, 69))
        b = np.zeros(24)
        for rows, cols, t in ((slice(0, 6), slice(0, 6), tB), (slice(6, 15), slice(6, 15), tC),
                              (slice(15, 24), slice(15, 24), tS)):
            A[rows, cols] = dt * t.C - t.M
            A[rows, 24 + cols.start: 24 + cols.stop] = t.M
            b[rows] = -dt * t.G    # (6.46) prints +dt G: with G on the left of (6.20) it is -dt G
        u = 48
        A[0:6, u + 0:u + 6] = dt * np.eye(6)                  # base: -(-W_C - W_S) dt
        A[0:6, u + 6:u + 12] = dt * np.eye(6)
        A[6:12, u + 0:u + 6] = -dt * np.eye(6)                # contact leg: W_C, J_C^T F, S tau_C
        A[6:15, u + 12:u + 15] = -dt * tC.Jc.T
        A[12:15, u + 15:u + 18] = -dt * np.eye(3)
        A[15:21, u + 6:u + 12] = -dt * np.eye(6)              # swing leg: W_S, S tau_S
        A[21:24, u + 18:u + 21] = -dt * np.eye(3)
        return A, b

    def nominal_inputs(self, blocks, x0) -> np.ndarray:
        """Least-squares inputs (W_C, W_S, F, tau_C, tau_S) of the agent dynamics at the nominal states
        ("substituting q_a and x into the agent dynamics", Fig. 6.11's 0F_C); rows per step."""
        out = []
        for k, (A, b) in enumerate(blocks):
            r = b - A[:, :48] @ np.concatenate([x0[k], x0[k + 1]])
            out.append(np.linalg.lstsq(A[:, 48:], r, rcond=None)[0])
        return np.array(out)

    def solve(self, terms, x0, u_ref_xz, omega_ref=None, slot=None) -> ForcePlan:
        """Solve over the horizon N = len(terms).

        Parameters
        ----------
        terms : list of (AgentTerms, AgentTerms, AgentTerms)
            Base, contact leg and swing leg terms at the nominal configuration of each step.
        x0 : array (N, 24)
            Nominal states [x_B, x_C, x_S]; ``x0[0]`` is the measured initial state (imposed).
        u_ref_xz : array (2,)
        omega_ref : array (3,) or (N, 3), optional
            Reference of the ``q_omega`` term (default 0, the dissertation's velocity level): the
            walking loop's attitude feedback.
        slot : hashable, optional
            Warm-start slot of the workspace backend (the walking loop: the stance leg).

        Raises
        ------
        InfeasibleError
        """
        n = len(terms)
        x0 = np.asarray(x0, float)
        if x0.shape != (n, 24):
            raise DimensionError(f"ForceQP.solve: x0 expected shape ({n}, 24), got {x0.shape}")
        e = self._program(n)
        T, k0 = e["T"], e["k0"]
        blocks = [self._blocks(*terms[k]) for k in range(n - 1)]
        vals, rhs = [], []
        for k, (A, b) in enumerate(blocks):
            Ab = [A[:, 24:48] @ T, A[:, 48:]]
            if k >= k0:
                Ab.insert(0, A[:, :24] @ T)
            else:
                b = b - A[:, :24] @ x0[0]              # x_0 is the measured state
            r, c = e["dyn_local"][k]
            vals.append(np.hstack(Ab)[r, c]), rhs.append(b)
        qp = e["qp"]                    # (the updates: deferred to the workspace, see qp_backend)
        rhs = np.concatenate(rhs)
        qp.update_linear_constraint(e["dyn"], e["dyn_pattern"].set(np.concatenate(vals)), rhs, rhs)
        cr, cc = e["cmask"]
        cvals = np.concatenate([terms[k][1].Jc[cr, cc] for k in e["csteps"]])
        zc = np.zeros(3 * len(e["csteps"]))
        qp.update_linear_constraint(e["contact"], e["contact_pattern"].set(cvals), zc, zc)
        if e["init"] is not None:
            qp.set_bounds(e["init"], x0[0], x0[0])
        sw = np.concatenate([x0[k, 21:24] for k in range(1, n)])
        qp.set_bounds(e["swing"], *((sw, sw) if self.fix_swing else (np.full(sw.size, -np.inf), np.full(sw.size, np.inf))))
        u0 = self.nominal_inputs(blocks, x0)
        w = self.w
        lin = np.zeros(e["nx"] + e["nu"])
        wref = np.broadcast_to(np.zeros(3) if omega_ref is None else np.asarray(omega_ref, float), (n, 3))
        for k in range(n):
            o = 24 * k
            lin[o + 0] -= 2 * w.q_u * u_ref_xz[0]
            lin[o + 2] -= 2 * w.q_u * u_ref_xz[1]
            lin[o + 3:o + 6] -= 2 * self._qw * wref[k]
            lin[o + 21:o + 24] -= 2 * w.q_swing * x0[k, 21:24]
        lin[e["nx"]:] -= 2 * w.q_force * u0.ravel()
        lr = e["P"].T @ lin + (e["PtH0"] @ x0[0] if k0 else 0.0)
        for sl, cost in e["cost"]:
            qp.update_quadratic_cost(cost, None, lr[sl])          # the Hessian is fixed per N
        start = None
        if self.warm in ("shift", "nominal") and self.eliminate and self._last is not None \
                and self._last[:2] == (n + 1, slot):
            start = shifted_start(self._last[2], self._last[3] if self.warm == "nominal" else None, n)
        x_start, y_start = (None, None) if start is None else start
        if start is None and self.warm == "nominal" and self.eliminate:
            x_start, y_start = nominal_start(x0, u0), "slot"
        r = e["qp"].solve(slot, self.timings, x0=x_start, y0=y_start)
        self._last = (n, slot, r.x.copy(), None if r.y is None else r.y.copy())
        if not r.success:
            raise InfeasibleError(f"ForceQP: {r.status} (N = {n})", status=r.status)
        y = e["P"] @ r.x
        if k0:
            y[:24] = x0[0]
        X = y[:e["nx"]].reshape(n, 24)
        U = y[e["nx"]:].reshape(n - 1, 21)
        resid = max(float(np.max(np.abs(A @ np.concatenate([X[k], X[k + 1], U[k]]) - b))) for k, (A, b) in enumerate(blocks))
        coop = float(np.max(np.abs(np.concatenate([X[:, 0:6] - X[:, 6:12], X[:, 0:6] - X[:, 15:21]]))))
        return ForcePlan(X[:, 0:6], X[:, 6:15], X[:, 15:24], U[:, 12:15], U[:, 0:6], U[:, 6:12], U[:, 15:18],
                         U[:, 18:21], u0[:, 12:15], resid, r.timing.wall_ms, coop, r.iterations, r.timing.cpu_ms)
