"""The implicit linear MPC (5.8)-(5.12): one condensed QP, built once, updated in place every step.

Every step the quadrotor model (5.1) is linearized (closed-form Jacobians, equal to Drake
AutoDiff's) at the current state ``x_c`` and the previous input ``u_c = u(t-1)`` and
Euler-discretized (5.5, with its drift). The decision
variable is ``Delta U`` (5.10) (and two slacks ``s`` of the soft state constraints); the predicted
states follow from (5.11)-(5.12). The cost (5.9) is

    sum_{m=1}^{M-1} e_m^T W e_m + Delta x_m^T Q Delta x_m  +  sum_{m=0}^{M-1} Delta u_m^T R Delta u_m
        + e_M^T P_M e_M + rho (s + s^T s),

with ``e_m = x_ref,m - x_m``, ``W`` the task-priority weight (5.25) built from
``Q_s = DARE(A_h, B_h, Q, R)`` (Table 5.1a, hover linearization) and ``P_M = DARE(A_h, B_h, W, R)``
the cost-to-go of the stage cost at hover (our terminal weight; (5.12) gives the terminal state
but the dissertation does not say how it is weighed). ``Q`` and ``R`` act on the deviations from
the linearization point, as the decision variable of (5.9) is ``Delta u``.

Constraints: input bounds (box on ``Delta U``), soft state bounds (tilt, body rates, speeds) and,
when a docking point is given, the *approach constraint* the dissertation's conclusion asks for:
a pyramid ``kappa |p_xy - p_dock,xy| <= h + h_0`` around the deck's vertical axis (``h``: height
above the touchdown height) and a descent-rate limit ``v_down <= v_td + h / tau``, so the vehicle
can only come down over the deck and touches it at no more than ``v_td``.

The QP is solved in scaled variables ``z = Delta U / D`` (one scale per input channel, fixed at
hover; exact). The MathematicalProgram is built in ``__init__``, with one quadratic cost, one
bounding box and one linear constraint, each over ``[z; s]`` (Drake converts every Binding again
on each Solve); :meth:`LinearMpc.solve` only calls ``UpdateCoefficients`` / ``set_bounds`` and
re-solves with the shifted previous solution as OSQP's (primal) warm start.

Per step (all exact, tested against the direct construction from :meth:`LinearMpc.linearize` and
:func:`~drake_coop.mpc.condensed.prediction_matrices`): ``f`` and both Jacobians in one closed-form
call; ``A^t [B D, d]`` by the recursion, the block-Toeplitz ``H`` as a strided view of it; the
Hessian as sums of per-step products (in chunks small enough for single-threaded BLAS) with the
objective scale folded into the weights; the constraint matrix passed as a CSC matrix on its
structural sparsity pattern (boolean products of the Jacobians' patterns), its values gathered
from a preallocated buffer, and without the approach rows' entries when no docking point is given
(the NMPC-tracking steps of the long-range case: those rows are zero then, and their stored
zeros were a third of what OSQP factorizes and multiplies); the eight rows of step 1 without any ``z`` entry (tilt and position
do not depend on ``Delta u_0`` after one Euler step) are bounds on their slack instead of rows;
``X`` of the solution is computed when read. Measured on the recorded proximity-docking states
(same process, interleaved, machine loaded by two other jobs): step median 2.0 ms against 2.6 ms
before (Python outside the solver 0.31 against 0.72 ms; Drake + OSQP ~1.6 ms, of which OSQP's
setup, redone by Drake on every Solve, 0.44 ms).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError, OptionError, SolverUnavailableError
from drake_coop.mpc.condensed import prediction_matrices, prediction_pattern
from drake_coop.mpc.discretize import euler_linearize
from drake_coop.mpc.task_priority import DISSERTATION_PRIORITY, state_subset_tasks
from drake_coop.plants.quadrotor import (N_U, N_X, QuadrotorParams, quadrotor_dynamics, quadrotor_jacobians,
                                         quadrotor_jacobians_closed_form, quadrotor_linearization)

__all__ = ["LmpcOptions", "LmpcSolution", "LinearMpc", "hover_dare", "make_qp_solver"]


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
    solver: str = "osqp"
    eps: float = 1e-3


@dataclass(frozen=True)
class LmpcSolution:
    """One LMPC step: the input to apply, the plan and solver statistics.

    ``X`` (M + 1, 12), the states predicted by (5.11)-(5.12) under the plan ``U``, is computed
    when first read (the controller does not need it)."""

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
        X = self.__dict__.get("_X")
        if X is None:
            x0, Hs, dz = self._prediction                 # X = x + Gd + H z (x0 = x + Gd)
            X = x0 + Hs @ dz
            object.__setattr__(self, "_X", X)
        return X


def make_qp_solver(name: str, eps: float = 1e-3):
    """``(solver, SolverOptions)`` for ``"osqp"`` or ``"clarabel"``.

    OSQP: tolerance ``eps`` (absolute and relative), rho adapted every 25 iterations (measured:
    half the iterations of OSQP's time-based default on the condensed docking QP), polishing on
    (on recorded docking QPs it brings the applied input to within 1e-3 of Clarabel's
    interior-point solution for +0.15 ms; without it the worst first-input error was 0.18), no
    iterative refinement of the polished solution (its regularization is 1e-6; the applied inputs
    were unchanged, 0.03 ms less) and 3 Ruiz scaling passes instead of 10 (the variables are
    already rescaled; on 450 perturbed docking QPs, two seeds: run time median 1.47 / 1.90 ms
    against 1.64 / 2.12 ms, iterations p90 100 / 90 against 150 / 145, setup 0.44 against 0.53
    ms, and as close to Clarabel). The termination test is evaluated every 15 iterations instead
    of every 5: each test (residuals, i.e. products with ``P``, ``A`` and ``A^T``) costs about one
    iteration, and these QPs stop at 75 or 90 iterations either way (the same iterates and
    tolerance, so the returned point meets the same criterion; on the 343 recorded LMPC calls of
    both docking runs the applied inputs moved by at most 9e-5, the solver time fell 0.09-0.15 ms;
    on three sets of perturbed states as close to Clarabel as before; every 10 or 20 took 20-60 %
    more iterations). OSQP's iteration counts are very sensitive to these options (5 or 6 passes,
    rho 0.15 or alpha 1.8 took 3-7 times the iterations): re-measure before changing them.
    """
    from pydrake.solvers import ClarabelSolver, OsqpSolver, SolverOptions

    opts = SolverOptions()
    if name == "osqp":
        solver = OsqpSolver()
        for k, v in (("eps_abs", eps), ("eps_rel", eps), ("max_iter", 10000), ("adaptive_rho_interval", 25),
                     ("check_termination", 15), ("polishing", 1), ("polish_refine_iter", 0), ("scaling", 3)):
            opts.SetOption(OsqpSolver.id(), k, v)
    elif name == "clarabel":
        solver = ClarabelSolver()
    else:
        raise OptionError(f"QP solver {name!r}: expected 'osqp' or 'clarabel'")
    if not solver.available():
        raise SolverUnavailableError(f"QP solver {name!r} is not available in this pydrake")
    return solver, opts


def hover_dare(params: QuadrotorParams, dt: float, Q, R):
    """``(A_h, B_h, P)``: Euler model at hover and the DARE solution for weights ``Q, R``."""
    import scipy.linalg

    lin = euler_linearize(lambda x, u: quadrotor_dynamics(x, u, params),
                          lambda x, u: quadrotor_jacobians(x, u, params), np.zeros(N_X), params.hover_input(), dt)
    P = scipy.linalg.solve_discrete_are(lin.A, lin.B, Q, R)
    return lin.A, lin.B, 0.5 * (P + P.T)


class LinearMpc:
    """The LMPC of (5.8)-(5.12) for the quadrotor, with its QP built once.

    Parameters
    ----------
    params : QuadrotorParams
    options : LmpcOptions

    Examples
    --------
    >>> import numpy as np
    >>> from drake_coop.mpc.reference import target_horizon
    >>> mpc = LinearMpc(QuadrotorParams(), LmpcOptions(horizon=6))
    >>> x = np.zeros(12); x[2] = -1.0
    >>> ref = target_horizon(np.zeros(5), -1.0, mpc.options.dt, 6)
    >>> sol = mpc.solve(x, QuadrotorParams().hover_input(), ref)
    >>> sol.success, bool(np.allclose(sol.u, QuadrotorParams().hover_input(), atol=1e-3))
    (True, True)
    """

    def __init__(self, params: QuadrotorParams | None = None, options: LmpcOptions | None = None):
        from pydrake.solvers import MathematicalProgram

        self.params = QuadrotorParams() if params is None else params
        self.options = o = LmpcOptions() if options is None else options
        if int(o.horizon) != o.horizon or o.horizon < 2 or not o.dt > 0:
            raise DimensionError(f"LMPC: horizon must be an integer >= 2 and dt > 0, got {o.horizon}, {o.dt}")
        M, n, m = int(o.horizon), N_X, N_U
        self.M = M
        Qx, Ru = o.q * np.eye(n), o.r * np.eye(m)
        A_h, B_h, self.Q_s = hover_dare(self.params, o.dt, Qx, Ru)
        self.task_cost = state_subset_tasks(o.priority, n_x=n, a_ij=o.a_ij).cost(self.Q_s)
        W = self.task_cost.W
        import scipy.linalg
        P_M = scipy.linalg.solve_discrete_are(A_h, B_h, W, Ru)
        self.P_M = 0.5 * (P_M + P_M.T)
        self._Wbig = scipy.linalg.block_diag(np.zeros((n, n)), *([W] * (M - 1)), self.P_M)
        self._Qbig = scipy.linalg.block_diag(np.zeros((n, n)), *([Qx] * (M - 1)), np.zeros((n, n)))
        self._WQ = self._Wbig + self._Qbig
        self._Rbig = np.kron(np.eye(M), Ru)
        # soft constraint rows of every step 1..M on the predicted state x: [C; -C] x - s_0 <= [ub; -lb]
        # (tilt, horizontal and vertical speed) and the approach rows C_app x - s_1 <= c_app + K d
        # (d: touchdown point of that step); stored per step as 15 rows C_all x - s <= c + K d
        tilt = np.deg2rad(o.tilt_max_deg)
        idx = [6, 7, 3, 4, 5]
        lim = np.array([tilt, tilt, o.speed_xy_max, o.speed_xy_max, o.speed_z_max])
        C = np.eye(n)[idx]
        self._C_box, self._b_box = np.vstack([C, -C]), np.concatenate([lim, lim])
        k, tau = o.cone_slope, o.descent_tau
        Ca, Ka = np.zeros((5, n)), np.zeros((5, 3))
        for r, (j, sgn) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):
            Ca[r, j], Ca[r, 2] = sgn * k, 1.0           # +-k (p_j - d_j) - (d_z - p_z) <= h0
            Ka[r, j], Ka[r, 2] = sgn * k, 1.0
        Ca[4, 5], Ca[4, 2] = 1.0, 1.0 / tau             # v_z - (d_z - p_z)/tau <= v_td
        Ka[4, 2] = 1.0 / tau
        self._C_app = Ca
        n_box, n_app = self._C_box.shape[0], Ca.shape[0]
        self._n_box, self._n_app = n_box, n_app
        self._C_all = np.vstack([self._C_box, Ca])
        self._c_all = np.concatenate([self._b_box, np.full(4, o.cone_margin), [o.touchdown_speed]])
        self._K_app = Ka

        # Two exact rescalings of the QP, both from the hover Hessian (computed once):
        # * the objective is divided by its largest diagonal entry, so that OSQP's absolute
        #   tolerances mean something (the raw Hessian spans 1e5);
        # * the variable is z = Delta U / D with D one scale per input channel (thrust, three
        #   torques): the thrust's curvature is 1e-4 of the torques', and without this OSQP at
        #   eps = 1e-3 left the thrust increment as wrong as the increment itself (measured against
        #   Clarabel on recorded docking states: median error 0.105 N vs 7e-4 N with the scaling,
        #   and fewer iterations).
        H0 = prediction_matrices(A_h, B_h, M).all_H
        hess0 = np.diag(2.0 * (H0.T @ self._WQ @ H0 + self._Rbig))
        self._scale = float(np.max(hess0))
        per_input = np.sqrt(hess0 / self._scale).reshape(M, m).mean(axis=0)
        self._dm = 1.0 / per_input                           # Delta u_k = dm * z_k (every step)
        self._D = np.tile(self._dm, M)                       # Delta U = D z
        self._setup_step_data(W, Qx)

        # One cost, one bounding box, one linear constraint, each over [z; s] (Drake converts
        # every Binding again on each Solve): cost 0.5 [z; s]^T Q [z; s] + b^T [z; s], whose slack
        # parts (2 rho I and rho 1) are constant
        prog = MathematicalProgram()
        self._dU = prog.NewContinuousVariables(M * m, "z")
        self._s = prog.NewContinuousVariables(2, "s")
        self._vars = np.concatenate([self._dU, self._s])
        nz = M * m + 2
        rho = o.slack_weight / self._scale
        self._Qc = np.eye(nz)
        self._Qc[M * m:, M * m:] *= 2 * rho
        self._bc = np.zeros(nz)
        self._bc[M * m:] = rho
        self._cost = prog.AddQuadraticCost(self._Qc, self._bc, self._vars, is_convex=True)
        self._lb = np.zeros(nz)
        self._ub = np.concatenate([np.zeros(M * m), np.full(2, np.inf)])
        self._box = prog.AddBoundingBoxConstraint(self._lb, self._ub, self._vars)
        self._lin_lb = np.full(self._keep.size, -np.inf)
        self._lin = prog.AddLinearConstraint(self._A_csc, self._lin_lb, np.zeros(self._keep.size), self._vars)
        self.prog = prog
        self._solver, self._solver_options = make_qp_solver(o.solver, o.eps)
        self._u_min, self._u_max = self.params.input_bounds()
        self._zmin, self._zmax = self._u_min / self._dm, self._u_max / self._dm
        self._U_prev = None
        self.n_builds = 1

    def _setup_step_data(self, W, Qx):
        """What the per-step update needs and does not depend on the state: the weights folded
        with the objective scale, buffers, and the sparsity pattern of the constraint matrix."""
        M, n, m, o = self.M, N_X, N_U, self.options
        Mm, c = M * m, 1.0 / self._scale
        # scaled objective: Hessian c (2 sum_r H_r^T (W_r + Q_r) H_r + 2 D R D), gradient
        # -2 c sum_r H_r^T (W_r e0_r - Q_r Gd_r) (H in z, e0 = x_ref - x - Gd)
        self._S_c = (W + Qx) * c                              # stage weights of steps 1..M-1
        self._PM_c = self.P_M * c
        self._W_g, self._Q_g, self._PM_g = -2.0 * c * W, 2.0 * c * Qx, -2.0 * c * self.P_M
        self._RD_c = 2.0 * o.r * self._D ** 2 * c
        self._diag = slice(0, Mm * (Mm + 3), Mm + 3)           # diagonal of the z block in Q (flat)
        # Z[t] = A^t [B dm, d] (t = 0..M-1); Zr (n, 2M, m) holds the B part in reversed time,
        # Zr[:, j] = A^(M-1-j) B dm, followed by M zero blocks, so that the block Toeplitz H
        # (block (r, l) = A^(r-1-l) B dm, zero for l >= r) is a strided view of it whose rows are
        # contiguous: H[r, i, (l, k)] = Zr[i, M - r + l, k]
        self._Zc = np.zeros((M, n, m + 1))
        self._Zr = np.zeros((n, 2 * M, m))
        s0, s1, s2 = self._Zr.strides
        self._H_view = np.lib.stride_tricks.as_strided(self._Zr[:, M:, :], shape=(M + 1, n, Mm),
                                                       strides=(-s1, s0, s2), writeable=False)
        self._Gd = np.zeros((M + 1, n))
        # Hessian products in chunks of steps, each small enough for single-threaded BLAS
        per = max(1, int(2e5 // (Mm ** 2 * n)))
        self._chunks = [slice(a * n, min(a + per, M) * n) for a in range(0, M, per)]
        # constraint rows (M, 15): [C_all H_r z, -1 in the slack column of the row's group];
        # a dense buffer with the slack columns fixed, and a CSC matrix on the structural pattern
        # (the entries of A^t B that can be nonzero: boolean products of the patterns of the
        # Jacobians of (5.1)) whose data is gathered from the buffer every step
        nb, na = self._n_box, self._n_app
        self._Abuf = np.zeros((M, nb + na, Mm + 2))
        self._Abuf[:, :nb, Mm] = -1.0
        self._Abuf[:, nb:, Mm + 1] = -1.0
        self._Az = self._Abuf[:, :, :Mm]
        pat_a, pat_b = np.eye(n, dtype=bool), np.zeros((n, m), bool)
        rng = np.random.default_rng(0)
        for _ in range(3):
            x = rng.uniform(-0.5, 0.5, n)
            u = self.params.hover_input() + rng.uniform(-0.5, 0.5, m)
            _, Ac, Bc = quadrotor_linearization(x, u, self.params)
            pat_a |= Ac != 0
            pat_b |= Bc != 0
        Hp = prediction_pattern(pat_a, pat_b, M)[1:].astype(int)
        pat = np.zeros(self._Abuf.shape, bool)
        pat[:, :, :Mm] = (np.abs(self._C_all) @ Hp) > 0
        pat[:, :, Mm:] = self._Abuf[:, :, Mm:] != 0
        pat = pat.reshape(-1, Mm + 2)
        self._A_pattern = pat
        # rows without any z entry (step 1's tilt and position rows: B does not reach them) only
        # bound their slack, s_j >= -b_i: they become bounds of the bounding box (exact)
        const = ~pat[:, :Mm].any(axis=1)
        self._keep = np.nonzero(~const)[0]
        self._const_rows = [np.nonzero(const & pat[:, Mm + j])[0] for j in range(2)]
        # two CSC matrices: with the approach rows' z entries (dock given) and without them (no
        # dock: those rows are zero in z and bounded by +inf; Drake passes stored zeros on to
        # OSQP, which would carry them, 1495 of the 4797 entries at M = 14, through its
        # factorizations and every iteration)
        nodock = pat.copy()
        nodock.reshape(M, nb + na, Mm + 2)[:, nb:, :Mm] = False
        self._A_csc, self._A_take = self._csc_on_pattern(pat[self._keep])
        self._A_csc_nodock, self._A_take_nodock = self._csc_on_pattern(nodock[self._keep])
        self._b_nodock = np.concatenate([self._b_box, np.full(na, np.inf)])

    def _csc_on_pattern(self, pat):
        """A CSC matrix on the boolean pattern ``pat`` of the kept rows and the flat (row-major)
        index of each of its entries into the constraint buffer ``_Abuf``."""
        import scipy.sparse

        A_csc = scipy.sparse.csc_matrix(pat.astype(float))
        A_csc.sort_indices()
        rows, cols = A_csc.indices, np.repeat(np.arange(pat.shape[1]), np.diff(A_csc.indptr))
        take = self._keep[rows] * pat.shape[1] + cols
        A_csc.data[:] = self._Abuf.ravel()[take]
        return A_csc, take

    # ------------------------------------------------------------------ per step
    def linearize(self, x, u_c):
        """The Euler model (5.5) at ``(x, u_c)`` and its prediction matrices (5.11)-(5.12).

        The Jacobians are the closed-form ones (equal to Drake AutoDiff's to 1e-12, tested), a
        third of the AutoDiff cost per step."""
        p = self.params
        lin = euler_linearize(lambda a, b: quadrotor_dynamics(a, b, p),
                              lambda a, b: quadrotor_jacobians_closed_form(a, b, p), x, u_c, self.options.dt)
        return lin, prediction_matrices(lin.A, lin.B, self.M)

    def solve(self, x, u_c, x_ref, dock=None, warm_start=True) -> LmpcSolution:
        """One LMPC step.

        Parameters
        ----------
        x : array_like (12,)
            Current state ``x_c`` (NED, (5.1)).
        u_c : array_like (4,)
            Previous input ``u(t-1)``, the linearization input.
        x_ref : array_like (M + 1, 12)
            Reference at ``t, t + dt, ..., t + M dt``.
        dock : array_like (M + 1, 3), optional
            Touchdown point (CoM position on the deck) over the horizon; enables the approach
            constraint.
        warm_start : bool
            Pass the shifted previous plan to OSQP.
        """
        t0 = time.perf_counter()
        M, n, m, o = self.M, N_X, N_U, self.options
        Mm = M * m
        x, u_c = np.asarray(x, float), np.asarray(u_c, float)
        x_ref = np.asarray(x_ref, float)
        if x.shape != (n,) or u_c.shape != (m,) or x_ref.shape != (M + 1, n):
            raise DimensionError(f"LMPC.solve: expected x ({n},), u_c ({m},), x_ref ({M + 1}, {n}); "
                                 f"got {x.shape}, {u_c.shape}, {x_ref.shape}")
        # (5.5) at (x, u_c) and the prediction (5.11)-(5.12) in the scaled input z: the same
        # matrices as ``linearize`` (tested), by the recursion Z[t] = A Z[t-1]
        f, Ac, Bc = quadrotor_linearization(x, u_c, self.params)
        dt, Z = o.dt, self._Zc
        A = dt * Ac
        A.flat[::n + 1] += 1.0
        Z[0, :, :m] = Bc * (dt * self._dm)
        Z[0, :, m] = dt * f
        for t in range(1, M):
            np.matmul(A, Z[t - 1], out=Z[t])
        self._Zr[:, :M] = Z[::-1, :, :m].transpose(1, 0, 2)
        Gd = self._Gd                                       # drift part Gd[r] = sum_{t<r} A^t d
        np.cumsum(Z[:, :, m], axis=0, out=Gd[1:])
        Hs = self._H_view.copy()                            # Delta x_r = Hs[r] z + Gd[r]
        Hs1 = Hs[1:]
        # cost (5.9), scaled
        WQ = np.matmul(self._S_c, Hs1)
        WQ[M - 1] = self._PM_c @ Hs1[M - 1]
        Hf, WQf = Hs1.reshape(M * n, Mm), WQ.reshape(M * n, Mm)
        Hess = Hf[self._chunks[0]].T @ WQf[self._chunks[0]]
        for c in self._chunks[1:]:
            Hess += Hf[c].T @ WQf[c]
        Qc = self._Qc
        np.add(Hess, Hess.T, out=Qc[:Mm, :Mm])
        Qc.flat[self._diag] += self._RD_c
        e0 = x_ref[1:] - x - Gd[1:]
        wr = e0 @ self._W_g + Gd[1:] @ self._Q_g
        wr[M - 1] = self._PM_g @ e0[M - 1]
        np.matmul(wr.ravel(), Hf, out=self._bc[:Mm])
        self._cost.evaluator().UpdateCoefficients(Qc, self._bc, 0.0, True)
        # soft constraint rows on steps 1..M
        X0 = x + Gd[1:]
        if dock is not None:
            np.matmul(self._C_all, Hs1, out=self._Az)
            b = (self._c_all - X0 @ self._C_all.T)
            b[:, self._n_box:] += np.asarray(dock, float)[1:] @ self._K_app.T
            A_csc, take = self._A_csc, self._A_take
        else:                                               # approach rows: -s_1 <= inf
            np.matmul(self._C_box, Hs1, out=self._Az[:, :self._n_box])
            self._Az[:, self._n_box:] = 0.0
            b = self._b_nodock - X0 @ self._C_all.T
            A_csc, take = self._A_csc_nodock, self._A_take_nodock
        b = b.ravel()
        np.take(self._Abuf.ravel(), take, out=A_csc.data)
        self._lin.evaluator().UpdateCoefficients(A_csc, self._lin_lb, b[self._keep])
        lb, ub, uz = self._lb, self._ub, u_c / self._dm
        lb[:Mm].reshape(M, m)[:] = self._zmin - uz
        ub[:Mm].reshape(M, m)[:] = self._zmax - uz
        for j, rows in enumerate(self._const_rows):
            lb[Mm + j] = max(0.0, -float(b[rows].min())) if rows.size else 0.0
        self._box.evaluator().set_bounds(lb, ub)
        guess = None
        if warm_start and self._U_prev is not None:
            guess = np.zeros(Mm + 2)
            g = guess[:Mm].reshape(M, m)
            g[:M - 1] = self._U_prev[1:] / self._dm - uz
            g[M - 1] = g[M - 2]
        t1 = time.perf_counter()
        result = self._solver.Solve(self.prog, guess, self._solver_options)
        solve_ms = 1e3 * (time.perf_counter() - t1)
        ok = bool(result.is_success())
        if ok:
            sol = result.GetSolution()
            dU = (self._D * sol[:Mm]).reshape(M, m)
            s = sol[Mm:]
            U = np.minimum(np.maximum(u_c + dU, self._u_min), self._u_max)
        else:                                               # keep the previous plan, shifted
            U = (np.vstack([self._U_prev[1:], self._U_prev[-1:]]) if self._U_prev is not None
                 else np.tile(u_c, (M, 1)))
            s = np.full(2, np.nan)
        self._U_prev = U
        iters = 0
        if o.solver == "osqp":
            try:
                iters = int(result.get_solver_details().iter)
            except (RuntimeError, AttributeError):
                iters = 0
        cost = float(result.get_optimal_cost()) * self._scale if ok else float("nan")
        prediction = (x + Gd, Hs, ((U - u_c) / self._dm).ravel())
        return LmpcSolution(U[0].copy(), U, ok, s, solve_ms, 1e3 * (time.perf_counter() - t0), iters, cost, prediction)

    def reset(self) -> None:
        """Forget the warm start."""
        self._U_prev = None
