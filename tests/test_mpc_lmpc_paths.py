"""The LMPC's two OSQP paths on a recorded closed loop: the persistent workspace (set up once,
updated in place, warm-started primal and dual) applies the inputs of Drake's OsqpSolver path
(set up every step) within OSQP's tolerance, and both are as close to Clarabel's solution."""

import numpy as np
import pytest

from drake_coop.mpc import LinearMpc, LmpcOptions, target_horizon
from drake_coop.plants.quadrotor import QuadrotorParams, quadrotor_dynamics

P = QuadrotorParams()


def _record(steps=50, no_dock=15):
    """The LMPC calls of a closed loop on the model (5.1): tracking without a docking point first
    (as in the NMPC branch), then descending onto the moving target with the approach rows."""
    mpc = LinearMpc(P, LmpcOptions(qp_backend="drake"))
    x = np.zeros(12)
    x[1], x[2], x[5] = 0.5, -3.0, 1.0
    rover, u, calls = np.array([0.0, 0.0, 0.0, 0.5, 0.0]), P.hover_input(), []
    for k in range(steps):
        ref = target_horizon(rover, -0.2, 0.04, 14)
        dock = None if k < no_dock else target_horizon(rover, -0.23, 0.04, 14)[:, :3]
        calls.append((x.copy(), u.copy(), ref, dock))
        u = mpc.solve(x, u, ref, dock=dock).u
        for _ in range(10):
            x = x + 0.004 * quadrotor_dynamics(x, u, P)
        rover = rover + 0.04 * np.array([0.5, 0.0, 0.0, 0.0, 0.0])
    return calls


@pytest.fixture(scope="module")
def replay():
    calls = _record()
    paths = {"workspace": LinearMpc(P, LmpcOptions()), "drake": LinearMpc(P, LmpcOptions(qp_backend="drake")),
             "clarabel": LinearMpc(P, LmpcOptions(solver="clarabel"))}
    out = {k: [m.solve(x, u, ref, dock=dock) for x, u, ref, dock in calls] for k, m in paths.items()}
    return paths, out


def test_workspace_inputs_equal_the_drake_paths_within_tolerance(replay):
    paths, out = replay
    u = {k: np.array([s.u for s in v]) for k, v in out.items()}
    assert all(s.success for v in out.values() for s in v)
    assert np.abs(u["clarabel"] - u["clarabel"][0]).max() > 0.5            # the inputs move
    err = {k: np.abs(u[k] - u["clarabel"]).max(axis=1) for k in ("workspace", "drake")}
    assert np.abs(u["workspace"] - u["drake"]).max() < 5e-3
    assert err["workspace"].max() <= err["drake"].max() + 1e-3
    np.testing.assert_allclose(np.median(err["workspace"]), np.median(err["drake"]), atol=1e-4)


def test_workspace_is_set_up_once_per_pattern_and_warm_started(replay):
    paths, out = replay
    ws = paths["workspace"]._workspace
    assert ws.n_setups == 3            # built (dock pattern), no-dock steps, then the dock rows again
    it_ws = np.array([s.iterations for s in out["workspace"]])
    it_drake = np.array([s.iterations for s in out["drake"]])
    assert np.median(it_ws) < 0.5 * np.median(it_drake)
    # the program is the one Drake solves: same costs and constraints, updated in place
    assert len(paths["workspace"].prog.GetAllConstraints()) == len(paths["drake"].prog.GetAllConstraints())


def test_cold_workspace_solve_matches_clarabel_on_a_step():
    x, u_c, ref, dock = _record(steps=20, no_dock=0)[-1]
    a = LinearMpc(P, LmpcOptions()).solve(x, u_c, ref, dock=dock, warm_start=False)
    b = LinearMpc(P, LmpcOptions(solver="clarabel")).solve(x, u_c, ref, dock=dock, warm_start=False)
    np.testing.assert_allclose(a.u, b.u, atol=2e-3)
    assert a.cost == pytest.approx(b.cost, rel=1e-3)


def test_warm_start_carries_the_last_slacks():
    """The warm start's slacks are the last solution's (not zero): with the approach constraint's
    slack active (a start behind and above the deck, moving fast), every warm step needs fewer
    OSQP iterations than with the slacks started at zero, and applies the same inputs; reset()
    forgets them. (On the full QP: screened, these steps solve the QP without the soft rows, whose
    slacks are set by their bounds alone, in fewer iterations either way.)"""
    def run(zero_slacks, screen_rows=False):
        mpc = LinearMpc(P, LmpcOptions(screen_rows=screen_rows))
        x = np.zeros(12)
        x[0], x[2], x[3] = -1.5, -1.0, 2.5
        rover, u, out = np.array([0.0, 0.0, 0.0, 0.5, 0.0]), P.hover_input(), []
        for _ in range(8):
            ref = target_horizon(rover, -0.2, 0.04, 14)
            if zero_slacks:
                mpc._guess[mpc.M * 4:] = 0.0
            s = mpc.solve(x, u, ref, dock=target_horizon(rover, -0.23, 0.04, 14)[:, :3])
            u = s.u
            out.append(s)
            for _ in range(10):
                x = x + 0.004 * quadrotor_dynamics(x, u, P)
            rover = rover + 0.04 * np.array([0.5, 0.0, 0.0, 0.0, 0.0])
        return mpc, out
    mpc, carried = run(False)
    _, zeroed = run(True)
    assert all(s.success for s in carried + zeroed)
    assert min(s.slack.max() for s in carried) > 0.05                   # the slack is active throughout
    np.testing.assert_array_equal(mpc._guess[mpc.M * 4:], carried[-1].slack)
    it_c, it_z = (np.array([s.iterations for s in v[1:]]) for v in (carried, zeroed))
    assert np.all(it_c < it_z) and np.median(it_c) < 0.7 * np.median(it_z)
    np.testing.assert_allclose([s.u for s in carried], [s.u for s in zeroed], atol=1e-3)
    mpc.reset()
    assert not mpc._guess.any()
    _, screened = run(False, screen_rows=True)
    assert np.all(np.array([s.iterations for s in screened[1:]]) <= it_c)
    np.testing.assert_allclose([s.u for s in screened], [s.u for s in carried], atol=1e-9)


def test_screened_rows_apply_the_unscreened_inputs(replay):
    """Row screening (the QP solved first without the soft rows, or with only the groups active in
    the last solution) applies the inputs of the unscreened workspace within OSQP's tolerance, and
    most settled steps are solved without any soft row."""
    calls = _record()
    plain = LinearMpc(P, LmpcOptions(screen_rows=False))
    paths, out = replay
    u_plain = np.array([plain.solve(x, u, ref, dock=dock).u for x, u, ref, dock in calls])
    u = np.array([s.u for s in out["workspace"]])
    np.testing.assert_allclose(u, u_plain, atol=1e-4)
    ws = paths["workspace"]._workspace
    assert len(ws.screens) == 4 and ws.screen_counts[0][0] >= 10
    assert [sc.solver.settings.check_termination for sc in ws.screens] == [1, 4, 4, 4]
