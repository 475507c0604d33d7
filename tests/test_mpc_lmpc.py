"""LMPC: condensed prediction (5.11)-(5.12) against forward simulation, the QP built once and
updated in place against a freshly built one, and a short closed loop."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.mpc import LinearMpc, LmpcOptions, euler_linearize, prediction_matrices, target_horizon
from drake_coop.plants.quadrotor import QuadrotorParams, quadrotor_dynamics, quadrotor_jacobians

P = QuadrotorParams()


def test_condensed_prediction_reproduces_forward_simulation():
    rng = np.random.default_rng(4)
    x = rng.standard_normal(12) * 0.3
    u = P.hover_input() + rng.standard_normal(4) * 0.2
    lin = euler_linearize(lambda a, b: quadrotor_dynamics(a, b, P), lambda a, b: quadrotor_jacobians(a, b, P),
                          x, u, 0.04)
    M = 9
    pred = prediction_matrices(lin.A, lin.B, M)
    dx0, dU = rng.standard_normal(12), rng.standard_normal((M, 4))
    sim = [dx0]
    for k in range(M):
        sim.append(lin.step(sim[-1], dU[k]))
    sim = np.array(sim)
    np.testing.assert_allclose(pred.states(dx0, dU, lin.d), sim, rtol=1e-12, atol=1e-12)
    # (5.11) rows k .. k+M-1 and (5.12) terminal separately; first block row of H is zero
    np.testing.assert_allclose(pred.F @ dx0 + pred.H @ dU.ravel() + pred.G @ lin.d, sim[:M].ravel(), atol=1e-12)
    np.testing.assert_allclose(pred.AM @ dx0 + pred.Bbar @ dU.ravel() + pred.gM @ lin.d, sim[M], atol=1e-12)
    assert not pred.H[:12].any()
    np.testing.assert_allclose(pred.Bbar[:, -4:], lin.B)
    with pytest.raises(DimensionError):
        prediction_matrices(np.eye(3), np.ones((2, 1)), 3)


def _problem(seed):
    rng = np.random.default_rng(seed)
    x = np.zeros(12)
    x[0:3] = [0.3, -0.4, -2.0] + 0.1 * rng.standard_normal(3)
    x[3:6] = 0.2 * rng.standard_normal(3)
    x[6:9] = 0.05 * rng.standard_normal(3)
    rover = np.array([0.0, 0.0, 0.1, 0.5, 0.05])
    return x, rover


@pytest.mark.parametrize("solver,tol", [("clarabel", 1e-5), ("osqp", 2e-3)])
def test_in_place_update_equals_fresh_build(solver, tol):
    opts = LmpcOptions(horizon=8, solver=solver, eps=1e-7)
    mpc = LinearMpc(P, opts)
    prog = mpc.prog
    n_costs, n_cons = len(prog.GetAllCosts()), len(prog.GetAllConstraints())
    for seed in (1, 2):                                 # updated in place twice
        x, rover = _problem(seed)
        ref = target_horizon(rover, -0.23, opts.dt, opts.horizon)
        dock = ref[:, :3] + [0, 0, 0.0]
        used = mpc.solve(x, P.hover_input(), ref, dock=dock)
    fresh = LinearMpc(P, opts).solve(x, P.hover_input(), ref, dock=dock, warm_start=False)
    assert used.success and fresh.success
    assert mpc.prog is prog and len(prog.GetAllCosts()) == n_costs and len(prog.GetAllConstraints()) == n_cons
    scale = 1.0 + np.abs(fresh.U).max()
    np.testing.assert_allclose(used.U, fresh.U, atol=tol * scale)


def test_input_bounds_hold_and_bad_sizes_are_refused():
    opts = LmpcOptions(horizon=6)
    mpc = LinearMpc(P, opts)
    x = np.zeros(12)
    x[2] = -8.0                                          # far above the target: wants full descent
    ref = target_horizon(np.zeros(5), -0.23, opts.dt, opts.horizon)
    sol = mpc.solve(x, P.hover_input(), ref)
    lo, hi = P.input_bounds()
    assert sol.success and np.all(sol.U >= lo - 1e-6) and np.all(sol.U <= hi + 1e-6)
    with pytest.raises(DimensionError):
        mpc.solve(np.zeros(11), P.hover_input(), ref)
    with pytest.raises(DimensionError):
        mpc.solve(x, P.hover_input(), ref[:-1])


def test_short_closed_loop_on_the_model_approaches_a_moving_target():
    opts = LmpcOptions()
    mpc = LinearMpc(P, opts)
    x = np.zeros(12)
    x[1], x[2] = 0.5, -2.0
    rover = np.array([0.0, 0.0, 0.0, 0.5, 0.0])
    u = P.hover_input()
    e0 = None
    for k in range(int(3.0 / opts.dt)):
        ref = target_horizon(rover, -0.23, opts.dt, opts.horizon)
        sol = mpc.solve(x, u, ref, dock=ref[:, :3])
        u = sol.u
        for _ in range(10):
            x = x + opts.dt / 10 * quadrotor_dynamics(x, u, P)
            rover = rover + opts.dt / 10 * np.array([rover[3], 0, 0, 0, 0])
        e = np.linalg.norm(x[:3] - [rover[0], rover[1], -0.23])
        e0 = e if e0 is None else e0
    assert e < 0.25 * e0


# states of the proximity docking run (descending fast over the rover, slowing down, on the deck)
_DOCKING_STATES = [
    ([1.05, 0.039, -3.272, 0.596, -0.108, 2.971, 0.019, 0.015, 0.0, -0.03, -0.021, 0.0], [1.09, 0.0, 0.0, 0.5, 0.0]),
    ([1.81, -0.002, -0.828, 0.501, 0.001, 0.707, 0.0, 0.001, 0.0, -0.002, -0.002, 0.0], [1.81, 0.0, 0.0, 0.5, 0.0]),
    ([3.27, 0.0, -0.23, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [3.27, 0.0, 0.0, 0.5, 0.0]),
]


@pytest.mark.parametrize("state", range(len(_DOCKING_STATES)))
def test_default_osqp_settings_solve_the_qp_like_an_interior_point_method(state):
    """The controller's OSQP settings (eps 1e-3, rescaled variables, polishing) against Clarabel on
    the same step: the applied input agrees to 1e-3 (thrust in N, torques in N m). Without the
    per-input rescaling the thrust came out 0.1-1.2 N off on these states."""
    x, rover = (np.array(v, float) for v in _DOCKING_STATES[state])
    u_c, dock_z = P.hover_input(), -0.23
    out = {}
    for solver in ("osqp", "clarabel"):
        opts = LmpcOptions(solver=solver)
        ref = target_horizon(rover, dock_z + 0.03, opts.dt, opts.horizon)
        dock = target_horizon(rover, dock_z, opts.dt, opts.horizon)[:, :3]
        out[solver] = LinearMpc(P, opts).solve(x, u_c, ref, dock=dock, warm_start=False)
    assert out["osqp"].success and out["clarabel"].success
    assert np.abs(out["clarabel"].u - u_c).max() > 0.1           # the step is not trivial
    np.testing.assert_allclose(out["osqp"].u, out["clarabel"].u, atol=1e-3)


def _reference_qp(mpc, x, u_c, ref, dock):
    """The scaled QP of one step built the direct way: stacked H from ``prediction_matrices``,
    dense block-diagonal weights, every soft-constraint row (none dropped)."""
    import scipy.linalg

    M, n, m, o = mpc.M, 12, 4, mpc.options
    lin, pred = mpc.linearize(x, u_c)
    H, Gd = pred.all_H * mpc._D[None, :], pred.all_G @ lin.d
    W = scipy.linalg.block_diag(np.zeros((n, n)), *([mpc.task_cost.W] * (M - 1)), mpc.P_M)
    Qw = scipy.linalg.block_diag(np.zeros((n, n)), *([o.q * np.eye(n)] * (M - 1)), np.zeros((n, n)))
    r = ref.ravel() - np.tile(x, M + 1) - Gd
    hess = 2.0 * (H.T @ (W + Qw) @ H + o.r * np.diag(mpc._D ** 2)) / mpc._scale
    grad = -2.0 * H.T @ (W @ r - Qw @ Gd) / mpc._scale
    Hs, X0 = H.reshape(M + 1, n, M * m)[1:], (np.tile(x, M + 1) + Gd).reshape(M + 1, n)[1:]
    rows, rhs = [], []
    for k in range(M):
        d = dock[k + 1]
        for c, b, j in zip(mpc._C_all, mpc._c_all, range(15)):
            extra = mpc._K_app[j - 10] @ d if j >= 10 else 0.0
            rows.append(np.concatenate([c @ Hs[k], [-1.0, 0.0] if j < 10 else [0.0, -1.0]]))
            rhs.append(b + extra - c @ X0[k])
    return hess, grad, np.array(rows), np.array(rhs)


@pytest.mark.parametrize("state", range(len(_DOCKING_STATES)))
def test_per_step_update_equals_the_directly_built_qp(state):
    """The per-step recursion, structural sparsity pattern and dropped constant rows give the QP
    of the direct construction: same Hessian, gradient, rows and (as slack bounds) the rows
    without a decision-variable entry; the lazily computed X is (5.11)-(5.12)."""
    x, rover = (np.array(v, float) for v in _DOCKING_STATES[state])
    mpc = LinearMpc(P, LmpcOptions())
    ref = target_horizon(rover, -0.2, mpc.options.dt, mpc.M)
    dock = target_horizon(rover, -0.23, mpc.options.dt, mpc.M)[:, :3]
    u_c = P.hover_input() + np.array([0.4, 0.01, -0.02, 0.003])
    sol = mpc.solve(x, u_c, ref, dock=dock)
    hess, grad, rows, rhs = _reference_qp(mpc, x, u_c, ref, dock)
    Mm = mpc.M * 4
    _ = mpc.prog                               # the program, its deferred constraint write synchronized
    Q, b = mpc._cost.evaluator().Q(), mpc._cost.evaluator().b()
    np.testing.assert_allclose(Q[:Mm, :Mm], hess, rtol=0, atol=1e-12 * np.abs(hess).max())
    np.testing.assert_allclose(b[:Mm], grad, rtol=0, atol=1e-12 * np.abs(grad).max())
    lin = mpc._lin.evaluator()
    keep = mpc._keep
    np.testing.assert_allclose(lin.GetDenseA(), rows[keep], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lin.upper_bound(), rhs[keep], rtol=0, atol=1e-12)
    dropped = np.setdiff1d(np.arange(rows.shape[0]), keep)
    assert dropped.size and not rows[dropped, :Mm].any()          # no z entry: slack bounds
    lb = mpc._box.evaluator().lower_bound()[Mm:]
    for j in range(2):
        mine = dropped[rows[dropped, Mm + j] != 0]
        assert lb[j] == pytest.approx(max(0.0, -rhs[mine].min()), abs=1e-12)
    # the constraint pattern holds every nonzero (explicit zeros allowed)
    assert not np.abs(rows[keep][~mpc._A_pattern[keep]]).any()
    lin_, pred = mpc.linearize(x, u_c)
    np.testing.assert_allclose(sol.X, x + pred.states(np.zeros(12), sol.U - u_c, lin_.d), atol=1e-10)


def test_structural_pattern_covers_random_states():
    """Far from hover (large angles and rates) no constraint entry falls outside the pattern."""
    rng = np.random.default_rng(3)
    mpc = LinearMpc(P, LmpcOptions(horizon=6))
    for _ in range(5):
        x = rng.standard_normal(12) * np.r_[np.ones(6), 0.5, 0.5, 3.0, 2.0 * np.ones(3)]
        u_c = P.hover_input() + rng.standard_normal(4) * 0.5
        ref = target_horizon(np.zeros(5), -0.23, mpc.options.dt, mpc.M)
        mpc.solve(x, u_c, ref, dock=ref[:, :3], warm_start=False)
        rows = mpc._tq.dense_rows()                       # [C H_1; ..; C H_M] of this step
        assert np.abs(rows).max() > 0.1 and not np.abs(rows[~mpc._A_pattern[:, :mpc.M * 4]]).any()


def test_prediction_pattern_covers_the_prediction_matrices():
    from drake_coop.mpc.condensed import prediction_pattern

    rng = np.random.default_rng(8)
    pa = rng.random((5, 5)) < 0.3
    pb = rng.random((5, 2)) < 0.4
    A = np.where(pa | np.eye(5, dtype=bool), rng.standard_normal((5, 5)), 0.0)
    B = np.where(pb, rng.standard_normal((5, 2)), 0.0)
    H = prediction_matrices(A, B, 6).all_H.reshape(7, 5, 12)
    pat = prediction_pattern(pa | np.eye(5, dtype=bool), pb, 6)
    assert not H[~pat].any()
    assert (H[pat] != 0).mean() > 0.9                    # and it is not much larger than needed


def test_without_dock_the_approach_rows_carry_no_stored_entries():
    """Without a docking point (NMPC tracking) the constraint matrix passed to OSQP holds only the
    slack entries of the approach rows (their z part is zero and they are bounded by +inf), and
    every other row is the one of the direct construction; the solution is the one obtained with
    the full structural pattern (explicit zeros) passed instead."""
    x, rover = (np.array(v, float) for v in _DOCKING_STATES[0])
    mpc = LinearMpc(P, LmpcOptions(qp_backend="drake"))                 # what Drake passes to OSQP
    ref = target_horizon(rover, -0.2, mpc.options.dt, mpc.M)
    u_c = P.hover_input() + np.array([0.4, 0.01, -0.02, 0.003])
    sol = mpc.solve(x, u_c, ref, warm_start=False)
    Mm = mpc.M * 4
    lin = mpc._lin.evaluator()
    A = lin.get_sparse_A().tocsr()
    approach = (mpc._keep % 15) >= 10
    assert A[approach][:, :Mm].nnz == 0 and A[approach][:, Mm + 1].nnz == approach.sum()
    hess, grad, rows, rhs = _reference_qp(mpc, x, u_c, ref, ref[:, :3])
    keep = mpc._keep
    np.testing.assert_allclose(lin.GetDenseA()[~approach], rows[keep][~approach], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lin.upper_bound()[~approach], rhs[keep][~approach], rtol=0, atol=1e-12)
    assert np.all(np.isinf(lin.upper_bound()[approach]))
    # the same QP with the full pattern (the approach rows' z entries stored as zeros)
    full = mpc._A_csc.copy()
    full.data[:] = mpc._tq.constraint_values(mpc._Bf.reshape(12, Mm))[mpc._A_take]
    cols = np.repeat(np.arange(full.shape[1]), np.diff(full.indptr))
    full.data[approach[full.indices] & (cols < Mm)] = 0.0
    lin.UpdateCoefficients(full, lin.lower_bound(), lin.upper_bound())
    assert lin.get_sparse_A().nnz > A.nnz
    result = mpc._solver.Solve(mpc.prog, None, mpc._solver_options)
    np.testing.assert_allclose(result.GetSolution()[:Mm] * mpc._D, (sol.U - u_c).ravel(), atol=1e-7)


def test_toeplitz_qp_data_equal_the_stacked_prediction_products():
    """Hessian, gradient, constraint rows and predicted states from the powers A^t B alone equal
    the products with the stacked H of prediction_matrices (random A, B, weights, horizon 6)."""
    from drake_coop.mpc.condensed import ToeplitzQp, toeplitz_states

    rng = np.random.default_rng(4)
    n, m, M, q = 5, 2, 6, 3
    A, B, C = 0.5 * rng.standard_normal((n, n)), rng.standard_normal((n, m)), rng.standard_normal((q, n))
    S, Pm = (G @ G.T for G in rng.standard_normal((2, n, n)))
    Hs1 = prediction_matrices(A, B, M).all_H[n:]
    W = np.kron(np.diag(np.r_[np.ones(M - 1), 0.0]), S) + np.kron(np.diag(np.r_[np.zeros(M - 1), 1.0]), Pm)
    Bs = np.array([np.linalg.matrix_power(A, t) @ B for t in range(M)])
    Bf = Bs.transpose(1, 0, 2).reshape(n, M * m)
    tq = ToeplitzQp(M, n, m, C)
    hess = tq.hessian(Bf, S, Pm, np.zeros((M * m, M * m)))
    np.testing.assert_allclose(hess, Hs1.T @ W @ Hs1, rtol=0, atol=1e-12 * np.abs(hess).max())
    assert np.array_equal(hess, hess.T)                        # exactly symmetric
    w = rng.standard_normal((M, n))
    np.testing.assert_allclose(tq.gradient(Bf, w, np.zeros(M * m)), Hs1.T @ w.ravel(), atol=1e-12)
    tq.constraint_values(Bf)
    np.testing.assert_allclose(tq.dense_rows(), np.vstack([C @ Hs1[r * n:(r + 1) * n] for r in range(M)]), atol=1e-12)
    dU = rng.standard_normal(M * m)
    X = prediction_matrices(A, B, M).states(np.zeros(n), dU)
    np.testing.assert_allclose(toeplitz_states(Bs, dU), X, atol=1e-12)
    with pytest.raises(DimensionError):
        toeplitz_states(Bs, dU[:-1])
    # the fused step (two products instead of five) gives the same three
    tq2 = ToeplitzQp(M, n, m, C)
    tq2.set_weights(S, Pm)
    hess2, grad2 = np.zeros((M * m, M * m)), np.zeros(M * m)
    values = tq2.step(Bf, w, hess2, grad2)
    np.testing.assert_allclose(hess2, hess, rtol=0, atol=1e-13 * np.abs(hess).max())
    assert np.array_equal(hess2, hess2.T)
    np.testing.assert_allclose(grad2, Hs1.T @ w.ravel(), atol=1e-12)
    np.testing.assert_allclose(values, tq.constraint_values(Bf), atol=1e-13)
    np.testing.assert_allclose(tq2.dense_rows(), tq.dense_rows(), atol=1e-13)
    np.testing.assert_allclose(tq2.row_products(dU).ravel(), tq.dense_rows() @ dU, atol=1e-12)   # without the rows
    with pytest.raises(DimensionError):
        tq2.set_weights(S[:-1], Pm)


def test_powers_times_equals_the_step_by_step_products():
    from drake_coop.mpc.condensed import powers_times

    rng = np.random.default_rng(4)
    A = np.eye(6) + 0.1 * rng.standard_normal((6, 6))
    A[0, 3:] = 0.0                                           # structural zeros stay exact zeros
    for T in (1, 2, 3, 7, 14, 16):
        Z = np.zeros((T, 6, 3))
        Z[0] = rng.standard_normal((6, 3))
        Z[0, 1:] = 0.0
        ref = [Z[0].copy()]
        for _ in range(T - 1):
            ref.append(A @ ref[-1])
        np.testing.assert_allclose(powers_times(A, Z), np.array(ref), rtol=1e-12, atol=1e-14)
    with pytest.raises(DimensionError):
        powers_times(np.ones((2, 3)), np.zeros((3, 2, 1)))


def test_lazy_prediction_does_not_read_the_callers_arrays_later():
    """X is computed when read, from copies: reusing the x and u_c buffers afterwards changes nothing."""
    mpc = LinearMpc(P, LmpcOptions(horizon=6))
    ref = target_horizon(np.zeros(5), -1.0, mpc.options.dt, mpc.M)
    x, u_c = np.zeros(12), P.hover_input() + 0.2
    x[2], x[3] = -1.0, 0.3
    expected = mpc.solve(x.copy(), u_c.copy(), ref, warm_start=False).X
    mpc.reset()
    sol = mpc.solve(x, u_c, ref, warm_start=False)
    x[:], u_c[:] = 5.0, -1.0                                  # the caller reuses its buffers
    np.testing.assert_array_equal(sol.X, expected)
