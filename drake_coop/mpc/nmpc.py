"""The NMPC trajectory generator (5.6)-(5.7): direct transcription with Euler steps, built once.

Decision variables are the states ``x_0 .. x_M`` and the ``M_u`` free inputs of the control
horizon (``u_k = u_{M_u - 1}`` for ``k >= M_u``), Table 5.1b: ``M = 10``, ``M_u = 3``,
``t_f = 1 s`` (so ``dt = t_f / M``), ``Q = 5 I``, ``R = I``, ``Q_s = 40 I``. The dynamics
``x_{k+1} = x_k + dt f(x_k, u_k)`` of (5.1) are symbolic expressions, so Drake evaluates them and
their exact sparse gradients in C++: per step, the position rows (linear) as one linear equality
and the velocity, Euler-angle and body-rate rows as one constraint each, over only the variables
they contain. (One 12-row constraint per step gives SNOPT a dense 12 x 28 Jacobian block: on the
17 recorded NMPC triggers of the long-range docking run, the split took 0.59-0.62 of its solver
time for the same trajectories within 2e-4, SNOPT's tolerance 1e-4.) The Euler-angle rows are
:func:`attitude_rows`, roll and yaw rows multiplied by ``cos(theta)``: Drake differentiates
``tan`` and ``1 / cos`` into ``pow`` terms that it evaluates on every call (a third of SNOPT's
time went to evaluating the constraints); on the same triggers, replayed five times per process
in three alternating old / new processes (load ~4), thread-CPU median 9.2-9.4 against 9.9-10.5
ms, trajectories within 4e-4 of the unscaled rows' (each 1.4e-2 from the solution at tolerance
1e-8). The cost (5.7) is

    sum_{k=1}^{M} (x_ref,k - x_k)^T W (x_ref,k - x_k) + (x_k - x_c)^T Q (x_k - x_c)
        + sum_{l<M_u} (u_l - u_c)^T R (u_l - u_c),

with ``W`` the task-priority weight of ``Q_s`` (5.21) and, as in the LMPC, ``Q`` and ``R`` on the
deviations from the current state and previous input (our reading of (5.7); on absolute states
they would pull the vehicle to the origin). ``C_eq`` fixes ``x_0 = x_c`` (5.6); ``C_ineq`` bounds
the inputs, tilt and speeds.

Only bounds, the linear part of the cost and the initial guess change between calls; the initial
guess is the previous solution shifted by one step (warm start). The cost is one quadratic binding
per state and free input (constant) and one linear cost (updated per call): Drake's SNOPT
evaluates each cost binding with AutoDiff gradients over its own variables, and one binding over
all 144 variables cost 0.66 ms of SNOPT's ~11 ms per trigger (CPU medians, the 17 recorded
triggers of the long-range run replayed four times interleaved on a loaded machine; trajectories
equal to 1.4e-11).

SNOPT's quasi-Newton approximation of the Lagrangian's Hessian starts from a multiple of the
identity on every call, but the cost's Hessian, ``2 (W + Q)`` on the states and ``2 R`` on the
inputs, is diagonal with entries from 2 to 170: most major iterations went into learning the
curvature of a quadratic cost that is known. :func:`cost_scaling` gives each variable the scale
that makes that diagonal uniform (Drake's ``SetVariableScaling``; SNOPT sees ``z / s``), at the
states' geometric-mean curvature, so the states keep their own units on average and the
tolerances their meaning. On the 17 recorded triggers of the long-range run, each solved from
the same warm start, the thread-CPU median fell to 0.68-0.71 of the unscaled one (5.0-5.5
against 7.1-8.1 ms), and the trajectories came closer to the tolerance-1e-9 solution: median /
max error 1.3e-3 / 6.8e-3, against 2.9e-3 / 1.4e-2. Scales at 0.5x and 1.4x that level were
within 15 % of its time, at 0.1x, 2x and 3x 14 %, 31 % and 55 % slower. From 12 random cold
starts, both lie 2e-3 .. 1.7e-2 from the tight solution, with costs within 4e-6 of its cost and
Euler residuals up to 1.5e-4 (scaled) and 3.1e-4 (unscaled), in 0.55-0.75 of the unscaled time.
On other weights and horizons (q = 1, r = 0.1, q_s = 10; r = 20, q = 2; M = 20, M_u = 5), the times
were 0.53-0.80 of the unscaled ones. The exact sparsity of each dynamics row (the variables it
contains, Drake's ``SetGradientSparsityPattern``) leaves SNOPT 470 constraint-Jacobian entries
to be evaluated instead of 840 (602 first derivatives with the cost's, against 972), which saved
2-7 % of the solve time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from typing import Literal

import numpy as np

from drake_coop.errors import DimensionError, OptionError, SolverUnavailableError
from drake_coop.mpc.lmpc_options import check_choice
from drake_coop.mpc.task_priority import DISSERTATION_PRIORITY, state_subset_tasks
from drake_coop.plants.quadrotor import (BODY_RATES, N_U, N_X, PITCH, POSITION, ROLL, TILT, V_DOWN, V_HORIZONTAL,
                                         VELOCITY, YAW, QuadrotorParams, quadrotor_dynamics)

__all__ = ["NmpcOptions", "NmpcSolution", "NonlinearMpc", "NlpSolverName", "DynamicsConstraints", "VariableScaling",
           "cost_scaling"]

NlpSolverName = Literal["snopt", "ipopt"]
DynamicsConstraints = Literal["per_group", "per_step"]
VariableScaling = Literal["cost_hessian", "none"]


@dataclass(frozen=True)
class NmpcOptions:
    """NMPC parameters (Table 5.1b).

    Attributes
    ----------
    horizon, control_horizon : int
        ``M`` and ``M_u``.
    t_f : float
        Prediction time [s]; ``dt = t_f / M``.
    q, r, q_s : float
        ``Q = q I``, ``R = r I``, ``Q_s = q_s I``.
    priority : dict
        Priority map on the state subsets.
    a_ij : float
        Edge weight from the neighbour.
    tilt_max_deg, speed_xy_max, speed_z_max : float
        State bounds.
    solver : {"snopt", "ipopt"}
    tolerance : float
        Optimality and feasibility tolerance.
    max_iterations : int
        Major iteration limit (SNOPT) / iteration limit (IPOPT).
    dynamics_constraints : {"per_group", "per_step"}
        The Euler steps as one constraint per state group and step (position rows linear), or as
        one 12-row constraint per step (the earlier formulation, kept for comparison).
    variable_scaling : {"cost_hessian", "none"}
        The decision variables scaled by :func:`cost_scaling` of the cost's Hessian diagonal, or
        unscaled (the earlier formulation, kept for comparison). SNOPT only: Drake's IPOPT
        interface does not support variable scaling, so IPOPT always solves the unscaled program.
    """

    horizon: int = 10
    control_horizon: int = 3
    t_f: float = 1.0
    q: float = 5.0
    r: float = 1.0
    q_s: float = 40.0
    priority: dict = field(default_factory=lambda: dict(DISSERTATION_PRIORITY))
    a_ij: float = 1.0
    tilt_max_deg: float = 25.0
    speed_xy_max: float = 3.0
    speed_z_max: float = 2.0
    solver: NlpSolverName = "snopt"
    tolerance: float = 1e-4
    max_iterations: int = 100
    dynamics_constraints: DynamicsConstraints = "per_group"
    variable_scaling: VariableScaling = "cost_hessian"

    def __post_init__(self):
        check_choice("NmpcOptions", "solver", self.solver, NlpSolverName)
        check_choice("NmpcOptions", "dynamics_constraints", self.dynamics_constraints, DynamicsConstraints)
        check_choice("NmpcOptions", "variable_scaling", self.variable_scaling, VariableScaling)
        value = {name: getattr(self, name) for name in ("q", "r", "q_s", "a_ij", "tolerance")}
        bad = [n for n, v in value.items() if not (isinstance(v, (int, float)) and np.isfinite(v))]
        bad += [n for n in ("q", "r", "q_s") if n not in bad and value[n] < 0]
        bad += ["tolerance"] if "tolerance" not in bad and value["tolerance"] <= 0 else []
        if bad:
            raise OptionError(f"NmpcOptions: {', '.join(f'{n} = {value[n]!r}' for n in bad)}: the weights must be "
                              f"finite and >= 0, a_ij finite, the tolerance finite and > 0")

    @property
    def dt(self) -> float:
        return self.t_f / self.horizon


@dataclass(frozen=True)
class NmpcSolution:
    """The NMPC trajectory ``X`` (M + 1, 12), inputs ``U`` (M, 4) and solver statistics."""

    X: np.ndarray
    U: np.ndarray
    times: np.ndarray
    success: bool
    status: str
    solve_ms: float
    step_ms: float

    def control_horizon_part(self, M_u: int):
        """``x_nmpc``: the states ``x_1 .. x_{M_u}`` and their times (section 5.2.4)."""
        return self.times[1:M_u + 1], self.X[1:M_u + 1]


def attitude_rows(x, x_next, dt: float) -> np.ndarray:
    """The Euler-angle rows of the Euler step ``x_next = x + dt f(x, u)`` of (5.1), the roll and yaw
    rows multiplied by ``cos(theta)`` (> 0 within the tilt bounds; the same solutions):

        cos(theta) (phi' - phi - dt p) - dt sin(theta) (q sin(phi) + r cos(phi)) = 0,
        theta' - theta - dt (q cos(phi) - r sin(phi)) = 0,
        cos(theta) (psi' - psi) - dt (q sin(phi) + r cos(phi)) = 0.

    Without ``tan`` and ``1 / cos``, whose symbolic derivatives Drake evaluates through ``pow`` on
    every constraint evaluation (36 ``pow`` per step, e.g. ``0 / pow(cos(theta), 2)``).

    >>> x = np.zeros(12); x[6:12] = [0.2, 0.3, 0.1, 0.5, 1.0, -0.4]
    >>> x1 = x + 0.1 * quadrotor_dynamics(x, QuadrotorParams().hover_input())
    >>> bool(np.allclose(attitude_rows(x, x1, 0.1), 0.0, atol=1e-15))
    True
    """
    from pydrake.math import cos, sin

    phi, th = x[ROLL], x[PITCH]
    p, q, r = x[BODY_RATES]
    sf, cf, ct = sin(phi), cos(phi), cos(th)
    a = q * sf + r * cf
    return np.array([ct * (x_next[ROLL] - phi - dt * p) - dt * sin(th) * a,
                     x_next[PITCH] - th - dt * (q * cf - r * sf),
                     ct * (x_next[YAW] - x[YAW]) - dt * a])


def cost_scaling(hessian_diagonal, reference) -> np.ndarray:
    """Scales ``s`` that make a Hessian diagonal uniform: ``s_i = sqrt(h_ref / h_i)`` with
    ``h_ref`` the geometric mean of the positive entries of ``hessian_diagonal[reference]``.

    In the scaled variables ``y = z / s`` the diagonal is ``h_ref`` wherever it is positive, and
    the reference variables keep their own units on average. Entries without curvature
    (``h_i = 0``) keep scale 1, and so does everything if no reference entry is positive.

    >>> s = cost_scaling([4.0, 16.0, 1.0, 0.0], [True, True, False, False])
    >>> s.round(6).tolist(), (s ** 2 * [4.0, 16.0, 1.0, 0.0]).round(6).tolist()
    ([1.414214, 0.707107, 2.828427, 1.0], [8.0, 8.0, 8.0, 0.0])
    """
    h = np.asarray(hessian_diagonal, float)
    ref = np.asarray(reference, bool)
    if h.ndim != 1 or ref.shape != h.shape:
        raise DimensionError(f"cost_scaling: need a 1-D diagonal and a boolean mask of its shape, got shapes {h.shape} "
                             f"and {ref.shape}")
    if not (np.isfinite(h).all() and (h >= 0).all()):
        raise OptionError(f"cost_scaling: the Hessian diagonal must be finite and non-negative, got {h.min()!r} .. "
                          f"{h.max()!r}")
    s, pos = np.ones(h.size), h > 0
    if (ref & pos).any():
        s[pos] = np.sqrt(np.exp(np.mean(np.log(h[ref & pos]))) / h[pos])
    return s


def _add_rows(prog, rows) -> None:
    """``rows == 0`` as one Drake ``ExpressionConstraint`` that declares its exact gradient
    sparsity (each row's own variables), so SNOPT's Jacobian holds only structural nonzeros."""
    from pydrake.solvers import ExpressionConstraint

    con = ExpressionConstraint(rows, np.zeros(len(rows)), np.zeros(len(rows)))
    column = {v.get_id(): j for j, v in enumerate(con.vars())}
    con.SetGradientSparsityPattern(sorted((i, column[v.get_id()]) for i, e in enumerate(con.expressions())
                                          for v in e.GetVariables()))
    prog.AddConstraint(con, con.vars())


class NonlinearMpc:
    """Direct-transcription NMPC of (5.6) for the quadrotor, built once.

    Parameters
    ----------
    params : QuadrotorParams
    options : NmpcOptions

    Attributes
    ----------
    prog : pydrake.solvers.MathematicalProgram
        The NLP (bounds and the linear cost are updated per call).
    scales : numpy.ndarray
        The variable scale of each entry of ``z = [x_1 .. x_M, u_0 .. u_{M_u - 1}]`` that the
        solver sees (:func:`cost_scaling`; ones when unscaled).
    """

    def __init__(self, params: QuadrotorParams | None = None, options: NmpcOptions | None = None):
        from pydrake.solvers import ExpressionConstraint, IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

        self.params = p = QuadrotorParams() if params is None else params
        self.options = o = NmpcOptions() if options is None else options
        M, Mu = int(o.horizon), int(o.control_horizon)
        if M < 1 or not 1 <= Mu <= M or not o.t_f > 0:
            raise DimensionError(f"NMPC: need 1 <= M_u <= M and t_f > 0, got M={o.horizon}, M_u={o.control_horizon}, "
                                 f"t_f={o.t_f}")
        self.M, self.Mu, dt = M, Mu, o.dt
        n, m = N_X, N_U
        self.task_cost = state_subset_tasks(o.priority, n_x=n, a_ij=o.a_ij).cost(o.q_s * np.eye(n))
        W, Qx, Ru = self.task_cost.W, o.q * np.eye(n), o.r * np.eye(m)
        prog = MathematicalProgram()
        X = prog.NewContinuousVariables(M + 1, n, "x")
        U = prog.NewContinuousVariables(Mu, m, "u")
        self._X, self._U = X, U
        with np.errstate(invalid="ignore"):      # Drake's symbolic C++ may leave the FPU flag set
            for k in range(M):
                u = U[min(k, Mu - 1)]
                residual = X[k + 1] - X[k] - dt * quadrotor_dynamics(X[k], u, p)
                if o.dynamics_constraints == "per_step":
                    con = ExpressionConstraint(residual, np.zeros(n), np.zeros(n))
                    prog.AddConstraint(con, con.vars())
                    continue
                prog.AddLinearEqualityConstraint(residual[POSITION], np.zeros(3))
                for rows in (residual[VELOCITY], attitude_rows(X[k], X[k + 1], dt), residual[BODY_RATES]):
                    _add_rows(prog, rows)
        self._x0 = prog.AddBoundingBoxConstraint(np.zeros(n), np.zeros(n), X[0])
        lo, hi = p.input_bounds()
        prog.AddBoundingBoxConstraint(np.tile(lo, Mu), np.tile(hi, Mu), U.ravel())
        tilt = np.deg2rad(o.tilt_max_deg)
        xlo, xhi = np.full(n, -np.inf), np.full(n, np.inf)
        xlo[TILT], xhi[TILT] = -tilt, tilt
        xlo[V_HORIZONTAL], xhi[V_HORIZONTAL] = -o.speed_xy_max, o.speed_xy_max
        xlo[V_DOWN], xhi[V_DOWN] = -o.speed_z_max, o.speed_z_max
        prog.AddBoundingBoxConstraint(np.tile(xlo, M), np.tile(xhi, M), X[1:].ravel())
        # the quadratic cost, one binding per state x_1..x_M and per free input (constant) and one
        # linear cost b^T z on z = [x_1..x_M, u_0..u_{Mu-1}] (updated per call): Drake's SNOPT
        # evaluates every cost with AutoDiff gradients over the binding's variables, so one binding
        # over all 144 variables builds a 144 x 144 gradient on every evaluation, and a change of b
        # re-sent the constant 144 x 144 Hessian to the binding
        self._z = np.concatenate([X[1:].ravel(), U.ravel()])
        self._W, self._Qx, self._Ru = W, Qx, Ru
        for k in range(1, M + 1):
            prog.AddQuadraticCost(2.0 * (W + Qx), np.zeros(n), X[k], is_convex=True)
        for l in range(Mu):
            prog.AddQuadraticCost(2.0 * Ru, np.zeros(m), U[l], is_convex=True)
        self._lin_cost = prog.AddLinearCost(np.zeros(self._z.size), 0.0, self._z)
        self.scales = np.ones(self._z.size)          # of z; SNOPT sees z / scales
        if o.variable_scaling == "cost_hessian" and o.solver == "snopt":     # Drake's IPOPT has no scaling
            h = 2.0 * np.concatenate([np.tile(np.diag(W + Qx), M), np.tile(np.diag(Ru), Mu)])
            self.scales = cost_scaling(h, np.arange(h.size) < M * n)
            for v, s in zip(self._z, self.scales):
                prog.SetVariableScaling(v, float(s))
        self._b = np.zeros(self._z.size)
        self._u_of_step = np.minimum(np.arange(M), Mu - 1)
        self._W2, self._Qx2, self._Ru2 = -2.0 * W, -2.0 * Qx, -2.0 * Ru
        self._guess_buffer = np.zeros(prog.num_vars())
        self._shift_t = np.arange(1, Mu + 1) * dt          # the shifted warm start's extra steps
        self._last_u = np.full(Mu, Mu - 1)
        self._times = np.arange(M + 1) * dt
        self.prog = prog
        self._idx_x = np.asarray(prog.FindDecisionVariableIndices(X.ravel()), int)
        self._idx_u = np.asarray(prog.FindDecisionVariableIndices(U.ravel()), int)
        if o.solver == "snopt":
            self._solver = SnoptSolver()
            opts = SolverOptions()
            sid = SnoptSolver.id()
            opts.SetOption(sid, "Major optimality tolerance", o.tolerance)
            opts.SetOption(sid, "Major feasibility tolerance", o.tolerance)
            opts.SetOption(sid, "Major iterations limit", int(o.max_iterations))
            opts.SetOption(sid, "Verify level", -1)          # no gradient checks (exact gradients)
        else:
            self._solver = IpoptSolver()
            opts = SolverOptions()
            opts.SetOption(IpoptSolver.id(), "tol", o.tolerance)
            opts.SetOption(IpoptSolver.id(), "max_iter", int(o.max_iterations))
            opts.SetOption(IpoptSolver.id(), "linear_solver", "spral")
        if not self._solver.available():
            raise SolverUnavailableError(f"NMPC solver {o.solver!r} is not available in this pydrake")
        self._options = opts
        self._guess = None

    def solve(self, x, u_c, x_ref, warm_start: bool = True) -> NmpcSolution:
        """One NMPC trigger from the current state ``x`` and previous input ``u_c``.

        Parameters
        ----------
        x : array_like (12,)
        u_c : array_like (4,)
        x_ref : array_like (M + 1, 12) or (12,)
            The neighbour's (reference) state over the horizon, or one state held constant.
        """
        t0 = time.perf_counter()
        M, Mu, n, m = self.M, self.Mu, N_X, N_U
        x, u_c = np.asarray(x, float), np.asarray(u_c, float)
        x_ref = np.asarray(x_ref, float)
        if x_ref.shape == (n,):
            x_ref = np.tile(x_ref, (M + 1, 1))
        if x.shape != (n,) or u_c.shape != (m,) or x_ref.shape != (M + 1, n):
            raise DimensionError(f"NMPC.solve: expected x ({n},), u_c ({m},), x_ref ({M + 1}, {n}); "
                                 f"got {x.shape}, {u_c.shape}, {x_ref.shape}")
        self._x0.evaluator().set_bounds(x, x)
        b = self._b                                    # -2 (W x_ref,k + Q x_c), -2 R u_c
        bx, bu = b[:M * n].reshape(M, n), b[M * n:].reshape(Mu, m)
        np.matmul(x_ref[1:], self._W2, out=bx)          # the weights times -2 (exact)
        bx += x @ self._Qx2
        bu[:] = u_c @ self._Ru2
        self._lin_cost.evaluator().UpdateCoefficients(b, 0.0)
        guess = self._guess_buffer                      # every entry written below
        if warm_start and self._guess is not None:
            Xg, Ug = self._guess
            guess[self._idx_x], guess[self._idx_u] = Xg.ravel(), Ug.ravel()
            guess[self._idx_x[:n]] = x
        else:                                          # hover at the current state, current input
            Xg, Ug = np.tile(x, (M + 1, 1)), np.tile(u_c, (Mu, 1))
            guess[self._idx_x], guess[self._idx_u] = Xg.ravel(), Ug.ravel()
        t1 = time.perf_counter()
        result = self._solver.Solve(self.prog, guess, self._options)
        solve_ms = 1e3 * (time.perf_counter() - t1)
        ok = bool(result.is_success())
        sol = result.GetSolution()
        X, Us = sol[self._idx_x].reshape(M + 1, n), sol[self._idx_u].reshape(Mu, m)
        if not np.isfinite(X).all():
            Xg = guess[self._idx_x].reshape(M + 1, n)
            X, Us, ok = Xg, guess[self._idx_u].reshape(Mu, m), False
        U = Us[self._u_of_step]
        # warm start of the next trigger (M_u steps later): shift the trajectory by M_u steps
        Xs = np.empty_like(X)
        Xs[:M + 1 - Mu], Xs[M + 1 - Mu:] = X[Mu:], X[-1]
        Xs[-Mu:, POSITION] = X[-1, POSITION] + self._shift_t[:, None] * X[-1, VELOCITY]
        self._guess = (Xs, Us[self._last_u])
        # (after SNOPT every numpy call is slow, code and data out of the caches: ~250 us for
        # these lines with np.outer, np.tile, np.all; the precomputed versions make fewer calls)
        return NmpcSolution(X, U, self._times.copy(), ok, result.get_solution_result().name, solve_ms,
                            1e3 * (time.perf_counter() - t0))

    def reset(self) -> None:
        """Forget the warm start."""
        self._guess = None
