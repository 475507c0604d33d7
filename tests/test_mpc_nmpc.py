"""NMPC (5.6)-(5.7) and the selector of Fig. 5.1."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.mpc import LinearMpc, LmpcOptions, target_horizon
from drake_coop.mpc.nmpc import NmpcOptions, NonlinearMpc
from drake_coop.mpc.selector import DockingController, Selector, SelectorOptions
from drake_coop.plants.quadrotor import POSITION, TILT, QuadrotorParams, quadrotor_dynamics

P = QuadrotorParams()


@pytest.fixture(scope="module")
def nmpc():
    return NonlinearMpc(P, NmpcOptions())


def test_nmpc_trajectory_obeys_euler_dynamics_bounds_and_moves_towards_the_target(nmpc):
    x = np.zeros(12)
    x[2] = -10.0
    ref = target_horizon(np.array([10.0, 10.0, 0.0, 0.5, 0.0]), -0.23, nmpc.options.dt, nmpc.M)
    sol = nmpc.solve(x, P.hover_input(), ref, warm_start=False)
    assert sol.success, sol.status
    dt = nmpc.options.dt
    assert sol.X.shape == (11, 12) and sol.U.shape == (10, 4)
    np.testing.assert_allclose(sol.X[0], x, atol=1e-9)
    for k in range(nmpc.M):
        np.testing.assert_allclose(sol.X[k + 1], sol.X[k] + dt * quadrotor_dynamics(sol.X[k], sol.U[k], P), atol=1e-5)
    np.testing.assert_allclose(sol.U[nmpc.Mu:], np.tile(sol.U[nmpc.Mu - 1], (nmpc.M - nmpc.Mu, 1)))  # control horizon
    lo, hi = P.input_bounds()
    assert np.all(sol.U >= lo - 1e-6) and np.all(sol.U <= hi + 1e-6)
    assert np.all(np.abs(sol.X[1:, TILT]) <= np.deg2rad(25) + 1e-6)
    d0 = np.linalg.norm(ref[0, POSITION] - x[POSITION])
    assert np.linalg.norm(ref[-1, POSITION] - sol.X[-1, POSITION]) < d0
    times, states = sol.control_horizon_part(nmpc.Mu)
    np.testing.assert_allclose(times, dt * np.arange(1, 4))
    # warm-started re-solve from the state M_u steps on
    sol2 = nmpc.solve(states[-1], sol.U[nmpc.Mu - 1], ref)
    assert sol2.success
    with pytest.raises(DimensionError):
        nmpc.solve(np.zeros(5), P.hover_input(), ref)


def test_selector_switches_at_e_d_and_latches():
    sel = Selector(SelectorOptions(e_d=2.0, dock_z=-0.23))
    rover = np.array([0.0, 0.0, 0.0, 0.5, 0.0])
    far, near = np.zeros(12), np.zeros(12)
    far[POSITION], near[POSITION] = [3.0, 0.0, -0.23], [1.5, 0.0, -0.23]
    assert sel.distance(far, rover) == pytest.approx(3.0)
    assert sel.update(far, rover) == "nmpc"
    assert sel.update(near, rover) == "lmpc"
    assert sel.update(far, rover) == "lmpc"                  # latched
    assert Selector(SelectorOptions(use_nmpc=False)).update(far, rover) == "lmpc"


def test_controller_cuts_motors_on_touchdown_and_follows_the_nmpc_plan(nmpc):
    ctl = DockingController(LinearMpc(P, LmpcOptions()), nmpc, SelectorOptions(dock_z=-0.23))
    rover = np.array([5.0, 5.0, 0.0, 0.5, 0.0])
    x = np.zeros(12)
    x[2] = -5.0
    plan = ctl.nmpc_update(0.0, x, rover)
    assert plan is not None and ctl.mode == "nmpc"
    u = ctl.lmpc_update(0.0, x, rover)
    assert u.shape == (4,) and ctl.log["lmpc_failures"] == 0
    x_on = np.zeros(12)
    x_on[POSITION] = [5.0, 5.0, -0.23]
    ctl.selector.proximity = True
    np.testing.assert_array_equal(ctl.lmpc_update(1.0, x_on, rover), np.zeros(4))
    assert ctl.mode == "landed" and ctl.log["landed_time"] == 1.0
    assert ctl.nmpc_update(1.2, x_on, rover) is None


def test_split_dynamics_constraints_give_the_per_step_trajectory(nmpc):
    """One constraint per state group and step (position rows linear) is the same NLP as one
    12-row constraint per step: the same trajectory within SNOPT's tolerance."""
    x = np.zeros(12)
    x[POSITION] = [0.0, 0.0, -10.0]
    ref = target_horizon(np.array([3.0, 2.0, 0.0, 0.5, 0.0]), -0.23, nmpc.options.dt, nmpc.M)
    per_step = NonlinearMpc(P, NmpcOptions(dynamics_constraints="per_step"))
    a = nmpc.solve(x, P.hover_input(), ref, warm_start=False)
    b = per_step.solve(x, P.hover_input(), ref, warm_start=False)
    assert a.success and b.success
    assert len(nmpc.prog.GetAllConstraints()) > len(per_step.prog.GetAllConstraints())
    np.testing.assert_allclose(a.X, b.X, atol=1e-3)


def test_attitude_rows_are_the_euler_step_residual_scaled_by_cos_theta():
    """Off the dynamics too: the roll and yaw rows are cos(theta) times the Euler step's residual,
    the pitch row is the residual itself (so the constraint set is the Euler step's)."""
    from drake_coop.mpc.nmpc import attitude_rows
    from drake_coop.plants.quadrotor import ATTITUDE

    rng = np.random.default_rng(5)
    for _ in range(20):
        x, x1, u = rng.normal(size=12), rng.normal(size=12), P.hover_input() + rng.normal(size=4)
        res = (x1 - x - 0.1 * quadrotor_dynamics(x, u, P))[ATTITUDE]
        np.testing.assert_allclose(attitude_rows(x, x1, 0.1), res * np.array([np.cos(x[7]), 1.0, np.cos(x[7])]),
                                   atol=1e-12)


def _cost_5_7(nmpc, X, U, x, u_c, ref):
    """The cost (5.7) of states ``X`` (M + 1, 12) and free inputs ``U`` (M_u, 4) from ``x``, ``u_c``."""
    e, d, du = ref[1:] - X[1:], X[1:] - x, U - u_c
    return (np.einsum("ki,ij,kj->", e, nmpc._W, e) + np.einsum("ki,ij,kj->", d, nmpc._Qx, d)
            + np.einsum("ki,ij,kj->", du, nmpc._Ru, du))


def test_program_cost_is_the_cost_of_5_7_up_to_a_constant(nmpc):
    """The per-state quadratic costs and the per-call linear cost are (5.7) minus its constant:
    the program's cost difference between two trajectories equals that of (5.7)."""
    rng = np.random.default_rng(1)
    x, u_c = rng.standard_normal(12), P.hover_input() + rng.uniform(-0.1, 0.1, 4)
    ref = rng.standard_normal((nmpc.M + 1, 12))
    nmpc.solve(x, u_c, ref, warm_start=False)

    def dissertation(Xv, Uv):
        return _cost_5_7(nmpc, Xv, Uv, x, u_c, ref)

    def program(Xv, Uv):
        z = np.zeros(nmpc.prog.num_vars())
        z[nmpc._idx_x], z[nmpc._idx_u] = Xv.ravel(), Uv.ravel()
        return sum(float(b.evaluator().Eval(z[nmpc.prog.FindDecisionVariableIndices(b.variables())])[0])
                   for b in nmpc.prog.GetAllCosts())

    X1, U1, X2, U2 = (rng.standard_normal(s) for s in ((11, 12), (3, 4), (11, 12), (3, 4)))
    assert program(X1, U1) - program(X2, U2) == pytest.approx(dissertation(X1, U1) - dissertation(X2, U2),
                                                              rel=1e-10)


def test_cost_scaling_makes_the_cost_hessian_diagonal_uniform_at_the_states_level(nmpc):
    """SNOPT sees z / s: the program's scales make diag(H) s^2 one value, the states' geometric
    mean (so the states keep their units on average); entries without curvature keep scale 1."""
    from drake_coop.mpc.nmpc import cost_scaling

    M, Mu, n = nmpc.M, nmpc.Mu, 12
    h = 2.0 * np.concatenate([np.tile(np.diag(nmpc._W + nmpc._Qx), M), np.tile(np.diag(nmpc._Ru), Mu)])
    scaling = nmpc.prog.GetVariableScaling()
    s = np.array([scaling[int(i)] for i in nmpc.prog.FindDecisionVariableIndices(nmpc._z)])
    np.testing.assert_allclose(s, nmpc.scales, rtol=1e-15)
    np.testing.assert_allclose(h * s ** 2, np.exp(np.mean(np.log(h[:M * n]))), rtol=1e-12)
    assert np.exp(np.mean(np.log(s[:M * n]))) == pytest.approx(1.0)
    assert not set(scaling) & set(int(i) for i in nmpc.prog.FindDecisionVariableIndices(nmpc._X[0]))
    np.testing.assert_allclose(cost_scaling([2.0, 8.0, 0.0], [True, True, False]), [np.sqrt(2), np.sqrt(0.5), 1.0])
    np.testing.assert_array_equal(cost_scaling([0.0, 3.0], [True, False]), [1.0, 1.0])
    unscaled = NonlinearMpc(P, NmpcOptions(variable_scaling="none"))
    assert unscaled.prog.GetVariableScaling() == {} and np.all(unscaled.scales == 1.0)


def test_scaled_nmpc_is_the_same_nlp_as_the_unscaled_one(nmpc):
    """Scaling changes SNOPT's iterates, not the problem: from the same cold starts both programs
    meet the Euler dynamics to SNOPT's feasibility tolerance and lie near the tolerance-1e-9
    solution (in trajectory and in the cost (5.7))."""
    tight = NonlinearMpc(P, NmpcOptions(tolerance=1e-9, variable_scaling="none", max_iterations=500))
    unscaled = NonlinearMpc(P, NmpcOptions(variable_scaling="none"))
    u = P.hover_input()

    def cost(sol, x, ref):
        return _cost_5_7(nmpc, sol.X, sol.U[:nmpc.Mu], x, u, ref)

    for start, rover in (([1.0, -2.0, -6.0], [6.0, 4.0, 0.0, 0.6, 0.4]),
                         ([-3.0, 2.0, -4.0], [-7.0, -5.0, 0.0, 0.3, -0.8])):
        x = np.zeros(12)
        x[POSITION] = start
        ref = target_horizon(np.array(rover), -0.23, nmpc.options.dt, nmpc.M)
        t = tight.solve(x, u, ref, warm_start=False)
        assert t.success, t.status
        for sol in (nmpc.solve(x, u, ref, warm_start=False), unscaled.solve(x, u, ref, warm_start=False)):
            assert sol.success, sol.status
            dt = nmpc.options.dt
            residual = max(np.abs(sol.X[k + 1] - sol.X[k] - dt * quadrotor_dynamics(sol.X[k], sol.U[k], P)).max()
                           for k in range(nmpc.M))
            assert residual <= nmpc.options.tolerance * (1.0 + np.abs(sol.X).max())      # SNOPT's feasibility
            assert np.abs(sol.X - t.X).max() < 2e-2
            assert abs(cost(sol, x, ref) - cost(t, x, ref)) <= 1e-4 * cost(t, x, ref)


def test_dynamics_rows_declare_exactly_their_structural_gradient(nmpc):
    """Each dynamics constraint tells SNOPT which entries of its Jacobian can be nonzero: every
    entry outside that pattern is zero at random points (nothing dropped), and the pattern is
    smaller than the dense block."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    rng = np.random.default_rng(3)
    total = dense = 0
    for b in nmpc.prog.generic_constraints():
        e = b.evaluator()
        pattern = e.gradient_sparsity_pattern()
        assert pattern is not None
        mask = np.zeros((e.num_constraints(), e.num_vars()), bool)
        for i, j in pattern:
            mask[i, j] = True
        total, dense = total + mask.sum(), dense + mask.size
        for _ in range(3):
            J = ExtractGradient(e.Eval(InitializeAutoDiff(rng.normal(size=e.num_vars()))))
            assert np.all(J[~mask] == 0.0)
    assert total < dense


def test_nmpc_options_refuse_bad_scaling_and_weights():
    from drake_coop.errors import OptionError

    with pytest.raises(OptionError, match="variable_scaling"):
        NmpcOptions(variable_scaling="jacobi")
    for bad in ({"q": float("nan")}, {"r": -1.0}, {"q_s": float("inf")}, {"tolerance": 0.0}, {"a_ij": float("nan")}):
        with pytest.raises(OptionError, match=next(iter(bad))):
            NmpcOptions(**bad)
    NmpcOptions(q=0.0, a_ij=-0.5)           # no state weight, negative edge weight: allowed
