"""The implicit linear MPC (5.8)-(5.12): one condensed QP, built once, updated in place every step.

Every step the quadrotor model (5.1) is linearized (closed-form Jacobians, equal to Drake AutoDiff's) at
the current state ``x_c`` and the previous input ``u_c = u(t-1)`` and Euler-discretized (5.5, with its
drift). The decision variable is ``Delta U`` (5.10) (and two slacks ``s`` of the soft state
constraints); the predicted states follow from (5.11)-(5.12). The cost (5.9) is

    sum_{m=1}^{M-1} e_m^T W e_m + Delta x_m^T Q Delta x_m  +  sum_{m=0}^{M-1} Delta u_m^T R Delta u_m
        + e_M^T P_M e_M + rho (s + s^T s),

with ``e_m = x_ref,m - x_m``, ``W`` the task-priority weight (5.25) built from ``Q_s = DARE(A_h, B_h, Q,
R)`` (Table 5.1a, hover linearization) and ``P_M = DARE(A_h, B_h, W, R)`` the cost-to-go of the stage
cost at hover (our terminal weight; (5.12) gives the terminal state but the dissertation does not say
how it is weighed). ``Q`` and ``R`` act on the deviations from the linearization point, as the decision
variable of (5.9) is ``Delta u``.

Constraints: input bounds (box on ``Delta U``), soft state bounds (tilt, body rates, speeds) and, when a
docking point is given, the *approach constraint* the dissertation's conclusion asks for: a pyramid
``kappa |p_xy - p_dock,xy| <= h + h_0`` around the deck's vertical axis (``h``: height above the
touchdown height) and a descent-rate limit ``v_down <= v_td + h / tau``, so the vehicle can only come
down over the deck and touches it at no more than ``v_td``.

The QP is solved in scaled variables ``z = Delta U / D`` (one scale per input channel, fixed at hover;
exact). The MathematicalProgram is built in ``__init__``, with two quadratic costs (on ``z``, updated
every step; the slacks' constant one), one bounding box and one linear constraint over ``[z; s]``;
:meth:`LinearMpc.solve` only updates their coefficients and bounds in place and re-solves it. By default
(``qp_backend="workspace"``) through an :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace`: OSQP set up
once, warm-started from the shifted previous plan, the last slacks and the previous dual solution, rebuilt
explicitly when the docking point appears or disappears (the constraint pattern changes); the step's cost,
constraint and bounds go to OSQP through the workspace's update methods and reach the program's bindings
when it is read (``prog``); with ``qp_backend="drake"`` through Drake's ``OsqpSolver``, which sets OSQP up
anew on every Solve and takes the shifted plan as a primal warm start. The workspace screens the soft rows
(``LmpcOptions.screen_rows``, :class:`~drake_coop.lmi.osqp_screen.RowScreen`): each step's QP is solved
first without them (or with only the groups active in the last solution: descent-rate rows, vertical-speed
bounds, approach pyramid, other state bounds), the full QP only when a left-out row is violated (exact);
their matrix is evaluated only when OSQP needs it (:class:`~drake_coop.mpc.lmpc_rows.RowMatrices`), the
check reads the Toeplitz row products.

Per step (all exact, tested against the direct construction from :meth:`LinearMpc.linearize` and
:func:`~drake_coop.mpc.condensed.prediction_matrices`): ``f`` and both Jacobians in one closed-form call,
written into the Euler model with the drift as a 13th state; the powers ``A^t B D`` and the drift sums by
one recursion; from them alone, by the block-Toeplitz structure of ``H``
(:meth:`~drake_coop.mpc.condensed.ToeplitzQp.step`: one product ``[S; P; C_all] A^t B D``, one batched
Gram product ``B_a^T [S, P] B_b`` and cumulative sums along its block diagonals), the Hessian, the
gradient and the constraint entries, with the objective scale folded into the weights; the constraint
matrix passed as a CSC matrix on its structural sparsity pattern (boolean products of the Jacobians'
patterns), its values gathered from those entries, and without the approach rows' entries when no docking
point is given (the NMPC-tracking steps of the long-range case: those rows are zero then, and their stored
zeros were a third of what OSQP factorizes and multiplies); the eight rows of step 1 without any ``z``
entry (tilt and position do not depend on ``Delta u_0`` after one Euler step) are bounds on their slack
instead of rows; ``X`` of the solution is computed when read (figures: ``benchmarks/docking.py``, the
README).
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.mpc.condensed import ToeplitzQp, powers_times, prediction_matrices
from drake_coop.mpc.discretize import euler_linearize
from drake_coop.mpc.lmpc_options import LmpcOptions, LmpcSolution
from drake_coop.mpc.lmpc_rows import RowMatrices, structural_pattern
from drake_coop.mpc.qp_solvers import make_qp_solver, osqp_settings
from drake_coop.mpc.soft_constraints import soft_constraint_rows
from drake_coop.mpc.task_priority import state_subset_tasks
from drake_coop.plants.quadrotor import (JACOBIAN_A_ENTRIES, JACOBIAN_B_ENTRIES, N_U, N_X, V_DOWN, QuadrotorParams,
                                         quadrotor_dynamics, quadrotor_jacobians, quadrotor_jacobians_closed_form,
                                         quadrotor_linearization_entries)

__all__ = ["LinearMpc", "hover_dare"]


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
        # soft constraint rows of every step 1..M on the predicted state x, 15 per step:
        # C_all x - s <= c_all + [0; K_app d] (d: touchdown point of that step)
        rows = soft_constraint_rows(o)
        self._C_box, self._b_box, self._K_app = rows.C_box, rows.b_box, rows.K_app
        self._n_box, self._n_app = rows.n_box, rows.n_app
        self._C_all, self._c_all = rows.C_all, rows.c_all

        # Two exact rescalings of the QP, both from the hover Hessian (computed once):
        # * the objective is divided by its largest diagonal entry, so that OSQP's absolute
        #   tolerances mean something (the raw Hessian spans 1e5);
        # * the variable is z = Delta U / D with D one scale per input channel (thrust, three torques):
        #   the thrust's curvature is 1e-4 of the torques', and without this OSQP at eps = 1e-3 left the
        #   thrust increment as wrong as the increment itself (against Clarabel on recorded docking
        #   states: median error 0.105 N vs 7e-4 N with the scaling, and fewer iterations).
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
        nz, Mm = M * m + 2, M * m
        rho = o.slack_weight / self._scale
        # the input cost over z (updated every step; dense) and the slacks' constant cost
        # rho (s + s^T s) in their own binding, so that the Hessian's pattern is exact
        self._Qc = np.eye(Mm)
        self._Q_diag = self._Qc.reshape(-1)[::Mm + 1]
        self._guess = np.zeros(Mm + 2)                      # [z; s]: the shifted plan, the last slacks
        self._guess_z = self._guess[:Mm].reshape(M, m)
        self._bc = np.zeros(Mm)
        self._cost = prog.AddQuadraticCost(self._Qc, self._bc, self._dU, is_convex=True)
        self._slack_cost = prog.AddQuadraticCost(2 * rho * np.eye(2), np.full(2, rho), self._s, is_convex=True)
        self._lb = np.zeros(nz)
        self._ub = np.concatenate([np.zeros(Mm), np.full(2, np.inf)])
        self._box = prog.AddBoundingBoxConstraint(self._lb, self._ub, self._vars)
        self._lin_lb = np.full(self._keep.size, -np.inf)
        self._lin = prog.AddLinearConstraint(self._A_csc, self._lin_lb, np.zeros(self._keep.size), self._vars)
        self._prog = prog
        self._cost_e, self._lin_e, self._box_e = (b.evaluator() for b in (self._cost, self._lin, self._box))
        self._workspace, self._ws_dock = None, True         # the workspace's pattern: with dock rows
        if o.solver == "osqp" and o.qp_backend == "workspace":
            from drake_coop.lmi.osqp_workspace import OsqpWorkspace

            # screened groups, the most often active first: descent-rate rows, vertical-speed bounds,
            # the approach pyramid, the other state bounds (kept rows' row j of their step)
            j = self._keep % (self._n_box + self._n_app)
            app, vert = j >= self._n_box, self._C_all[j, V_DOWN] != 0
            groups = [(self._lin, np.flatnonzero(g)) for g in (app & vert, ~app & vert, app & ~vert, ~app & ~vert)]
            self._workspace = OsqpWorkspace(prog, osqp_settings(o.eps), screened=groups if o.screen_rows else None)
        else:
            self._solver, self._solver_options = make_qp_solver(o.solver, o.eps)
        self._hess_e = None
        if self._workspace is not None:
            self._use_hessian_entries()
        self._u_min, self._u_max = self.params.input_bounds()
        self._lb_z, self._ub_z = self._lb[:M * m].reshape(M, m), self._ub[:M * m].reshape(M, m)   # views
        self._zmin, self._zmax = self._u_min / self._dm, self._u_max / self._dm
        self._U_prev = None
        self.n_builds = 1

    def _use_hessian_entries(self) -> None:
        """Compute only the Hessian entries the workspace holds (upper triangle, its order)."""
        e = self._hess_e = self._workspace.hessian_entries(self._cost)
        self._tq.set_hessian_entries(e)
        if e is not None:
            r, c = np.divmod(e, self.M * N_U)
            self._hu, self._RD_e = np.zeros(e.size), np.where(r == c, self._RD_c[r], 0.0)

    @property
    def prog(self):
        """The QP as a MathematicalProgram; its bindings hold the last step's data (the
        workspace's deferred constraint writes are synchronized on this access)."""
        if self._workspace is not None:
            self._workspace.sync_program()
        return self._prog

    def _setup_step_data(self, W, Qx):
        """What the per-step update needs and does not depend on the state: the weights folded
        with the objective scale, buffers, and the sparsity pattern of the constraint matrix."""
        M, n, m, o = self.M, N_X, N_U, self.options
        Mm, c = M * m, 1.0 / self._scale
        # scaled objective: Hessian c (2 sum_r H_r^T (W_r + Q_r) H_r + 2 D R D), gradient
        # -2 c sum_r H_r^T (W_r e0_r - Q_r Gd_r) (H in z, e0 = x_ref - x - Gd)
        self._S_c = (W + Qx) * c                              # stage weights of steps 1..M-1
        self._PM_c = self.P_M * c
        self._W_g, self._PM_g = -2.0 * c * W, -2.0 * c * self.P_M
        self._RD_c = 2.0 * o.r * self._D ** 2 * c
        # the Euler model (5.5) with the drift as a 13th state, A_a = [[I + dt A_c, dt f], [0, 1]] and
        # Z[0] = [[dt B_c dm, 0], [0, 1]]: Z[t] = A_a^t Z[0] = [[A^t B dm, Gd[t]], [0, 1]] (t = 0..M,
        # Gd[t] = sum_{s<t} A^s d), written from the linearization's entries in one gather;
        # Bf = [B_0 .. B_(M-1)] (n, M m), from which the Toeplitz structure of H gives the QP
        na = (n + 1) ** 2
        self._buf = np.zeros(na + (M + 1) * (n + 1) * (m + 1))
        self._A_a, self._Zc = self._buf[:na].reshape(n + 1, n + 1), self._buf[na:].reshape(M + 1, n + 1, m + 1)
        np.fill_diagonal(self._A_a, 1.0)
        self._Zc[0, n, m] = 1.0
        (ra, ca), (rb, cb) = (np.divmod(np.array(e), k) for e, k in ((JACOBIAN_A_ENTRIES, n), (JACOBIAN_B_ENTRIES, m)))
        self._lin_idx = np.concatenate([np.arange(n) * (n + 1) + n, ra * (n + 1) + ca, na + rb * (m + 1) + cb])
        self._lin_scale = np.concatenate([np.full(n + ra.size, o.dt), o.dt * self._dm[cb]])
        self._lin_off = np.concatenate([np.zeros(n), ra == ca, np.zeros(rb.size)])       # the identity's diagonal
        self._Bf = np.zeros((n, M, m))
        self._S2, self._P2 = 2.0 * self._S_c, 2.0 * self._PM_c
        self._tq = ToeplitzQp(M, n, m, self._C_all)
        self._tq.set_weights(self._S2, self._P2)
        # per step r, [x_ref_r - x, Gd_r, dock_r] times Kw gives the gradient weights w_r (stage,
        # terminal: w = W_g (x_ref - x - Gd) + Q_g Gd = W_g (x_ref - x) + S2 Gd) and the rows' right-hand
        # side part -C Gd + [0; K_app dock] (one product)
        q, nb = self._C_all.shape[0], self._n_box
        self._Y, self._YK = np.zeros((M, 2 * n + 3)), np.zeros((M, 2 * n + q))
        Kw = np.zeros((2 * n + 3, 2 * n + q))
        Kw[:n, :n], Kw[:n, n:2 * n] = self._W_g, self._PM_g
        Kw[n:2 * n, :n], Kw[n:2 * n, n:2 * n], Kw[n:2 * n, 2 * n:] = self._S2, self._P2, -self._C_all.T
        Kw[2 * n:, 2 * n + nb:] = self._K_app.T
        self._Kw = Kw
        # constraint rows (M, 15): a CSC matrix on the structural pattern, its data gathered every step
        nb, na = self._n_box, self._n_app
        self._A_pattern = pat = structural_pattern(self.params, self._C_all, nb, M)
        # rows without any z entry (step 1's tilt and position rows: B does not reach them) only
        # bound their slack, s_j >= -b_i: they become bounds of the bounding box (exact)
        const = ~pat[:, :Mm].any(axis=1)
        self._keep = np.nonzero(~const)[0]
        self._const_rows = [np.nonzero(const & pat[:, Mm + j])[0] for j in range(2)]
        if all(r.size for r in self._const_rows):       # both groups at once (reduceat)
            self._const_cat = np.concatenate(self._const_rows)
            self._const_at = np.array([0, self._const_rows[0].size])
        else:
            self._const_cat = self._const_at = None
        self._neg_s = np.zeros(2)
        # two CSC matrices: with the approach rows' z entries, and without them (no dock: see RowMatrices)
        self._rows = RowMatrices(self._tq, pat[self._keep], self._keep, nb, na)
        (self._A_csc, self._A_csc_nodock), (self._A_take, self._A_take_nodock) = (
            (d[True], d[False]) for d in (self._rows.csc, self._rows.take))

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
        M, n, m = self.M, N_X, N_U
        Mm = M * m
        x, u_c = np.asarray(x, float), np.asarray(u_c, float)
        x_ref = np.asarray(x_ref, float)
        if x.shape != (n,) or u_c.shape != (m,) or x_ref.shape != (M + 1, n):
            raise DimensionError(f"LMPC.solve: expected x ({n},), u_c ({m},), x_ref ({M + 1}, {n}); "
                                 f"got {x.shape}, {u_c.shape}, {x_ref.shape}")
        # (5.5) at (x, u_c) and (5.11)-(5.12) in z: the matrices of ``linearize`` (tested), Z[t] = A_a Z[t-1]
        Z = self._Zc
        v = np.multiply(quadrotor_linearization_entries(x, u_c, self.params), self._lin_scale)
        self._buf.put(self._lin_idx, np.add(v, self._lin_off, out=v))
        powers_times(self._A_a, Z)
        self._Bf[:] = Z[:M, :n, :m].transpose(1, 0, 2)
        Bf = self._Bf.reshape(n, Mm)
        Gd = Z[:, :n, m]                                    # drift part Gd[r] = sum_{t<r} A^t d
        # cost (5.9), scaled, and the constraint entries C A^t B D
        Qc, tq, Y = self._Qc, self._tq, self._Y
        np.subtract(x_ref[1:], x, out=Y[:, :n])
        Y[:, n:2 * n] = Gd[1:]
        Y[:, 2 * n:] = 0.0 if dock is None else np.asarray(dock, float)[1:]
        YK = np.matmul(Y, self._Kw, out=self._YK)
        wr = YK[:, :n]
        wr[M - 1] = YK[M - 1, n:2 * n]                      # the terminal weight
        ws = self._workspace
        if self._hess_e is not None:                        # OSQP's data (the binding when read)
            tq.step(Bf, wr, self._hu, self._bc)
            self._hu += self._RD_e
            ws.update_quadratic_cost(self._cost, self._hu, self._bc, 0.0, True, entries=True)
        else:
            tq.step(Bf, wr, Qc, self._bc)
            self._Q_diag += self._RD_c                       # a view of Qc's diagonal
            if ws is not None:                              # exactly symmetric (ToeplitzQp)
                ws.update_quadratic_cost(self._cost, Qc, self._bc, 0.0, True, symmetric=True)
            else:
                self._cost_e.UpdateCoefficients(Qc, self._bc, 0.0, True)
        # soft constraint rows on steps 1..M
        b = YK[:, 2 * n:]
        b += self._c_all - self._C_all @ x
        if dock is None:                                    # approach rows: -s_1 <= inf
            b[:, self._n_box:] = np.inf
        b = b.ravel()
        rows = self._rows
        if ws is None or self._ws_dock != (dock is not None):
            if ws is not None:
                ws.sync_program()                           # deferred writes first, then this one
            rows.select(dock is not None)
            self._lin_e.UpdateCoefficients(rows.fill(), self._lin_lb, b[self._keep])
            if ws is not None:
                ws.rebuild()                                # on the other pattern (explicitly)
                self._ws_dock = dock is not None
                self._use_hessian_entries()
        else:                                               # the matrix when OSQP needs it
            ws.update_linear_constraint(self._lin, rows.fill, self._lin_lb, b[self._keep], product=rows.product)
        lb, ub, uz = self._lb, self._ub, u_c / self._dm
        np.subtract(self._zmin, uz, out=self._lb_z)
        np.subtract(self._zmax, uz, out=self._ub_z)
        if self._const_at is not None:                      # s_j >= max(0, -min b_i) of those rows
            np.negative(np.minimum.reduceat(b.take(self._const_cat, mode="clip"), self._const_at), out=self._neg_s)
            np.maximum(self._neg_s, 0.0, out=lb[Mm:])
        else:
            for j, rows in enumerate(self._const_rows):
                lb[Mm + j] = max(0.0, -float(b[rows].min())) if rows.size else 0.0
        ws.set_bounds(self._box, lb, ub) if ws is not None else self._box_e.set_bounds(lb, ub)
        guess = None
        if warm_start and self._U_prev is not None:
            guess, g = self._guess, self._guess_z               # its slacks: the last solution's
            np.divide(self._U_prev[1:], self._dm, out=g[:M - 1])
            g[:M - 1] -= uz
            g[M - 1] = g[M - 2]
        t1 = time.perf_counter()
        ok, sol, iters, cost = self._solve_qp(guess, warm_start)
        solve_ms = 1e3 * (time.perf_counter() - t1)
        if ok:
            dU = (self._D * sol[:Mm]).reshape(M, m)
            s = self._guess[Mm:] = sol[Mm:]                 # the next warm start's slacks
            U = np.minimum(np.maximum(u_c + dU, self._u_min), self._u_max)
        else:                                               # keep the previous plan, shifted
            U = (np.vstack([self._U_prev[1:], self._U_prev[-1:]]) if self._U_prev is not None
                 else np.tile(u_c, (M, 1)))
            s = np.full(2, np.nan)
        self._U_prev = U
        cost = cost * self._scale if ok else float("nan")
        prediction = (x + Gd, Z[:M, :n, :m].copy(), U, u_c.copy(), self._dm)    # X when read (u_c copied)
        return LmpcSolution(U[0].copy(), U, ok, s, solve_ms, 1e3 * (time.perf_counter() - t0), iters, cost, prediction)

    def _solve_qp(self, guess, warm_start: bool):
        """``(success, [z; s], iterations, scaled cost)`` from the workspace or Drake's solver."""
        if self._workspace is not None:
            if not warm_start:                              # from zero, primal and dual
                guess = np.zeros(self._prog.num_vars())
                r = self._workspace.solve(x0=guess, y0=np.zeros(self._workspace.num_rows))
            else:
                r = self._workspace.solve(x0=guess)
            return r.success, r.x, r.iterations, r.objective
        result = self._solver.Solve(self._prog, guess, self._solver_options)
        iters = 0
        if self.options.solver == "osqp":
            with contextlib.suppress(RuntimeError, AttributeError):
                iters = int(result.get_solver_details().iter)
        return bool(result.is_success()), result.GetSolution(), iters, float(result.get_optimal_cost())

    def reset(self) -> None:
        """Forget the warm start (the previous plan and slacks, and the workspace's primal and dual)."""
        self._U_prev, self._guess[:] = None, 0.0
        if self._workspace is not None:
            self._workspace.reset_warm_start()
