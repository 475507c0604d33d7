"""OsqpWorkspace: the persistent OSQP backend behind a MathematicalProgram, against Drake's
OsqpSolver (and Clarabel) on random QPs, in-place updates against fresh solves, warm starts and
the refusal of what is not a convex QP."""

import numpy as np
import pytest
import scipy.sparse
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

from drake_coop.errors import DimensionError, OptionError
from drake_coop.lmi import OsqpSettings, OsqpWorkspace

TIGHT = OsqpSettings(eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, polishing=True)


def _random_qp(seed, n=12, m_in=8, m_eq=2):
    """A feasible, strictly convex QP spread over several bindings: two quadratic costs on
    overlapping variable subsets (one given in permuted order), a linear cost, a sparse inequality
    and an equality constraint, two overlapping bounding boxes (one on a subset)."""
    rng = np.random.default_rng(seed)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(n, "x")
    x_feas = rng.uniform(-0.5, 0.5, n)
    L = rng.standard_normal((n, n))
    perm = rng.permutation(n)
    k = n // 2
    sub = perm[:k]
    L2 = rng.standard_normal((k, k))
    costs = [prog.AddQuadraticCost(L @ L.T + 0.1 * np.eye(n), rng.standard_normal(n), 0.3, x, is_convex=True),
             prog.AddQuadraticCost(L2 @ L2.T, rng.standard_normal(k), -0.1, x[sub], is_convex=True),
             prog.AddLinearCost(rng.standard_normal(n), 0.7, x)]
    A = scipy.sparse.random(m_in, n, density=0.4, random_state=seed, format="csc") + scipy.sparse.eye(m_in, n)
    A = A.tocsc()
    r = A @ x_feas
    lin = prog.AddLinearConstraint(A, r - rng.uniform(0.0, 0.3, m_in), r + rng.uniform(0.0, 0.3, m_in), x)
    Ae = rng.standard_normal((m_eq, n))
    eq = prog.AddLinearEqualityConstraint(Ae, Ae @ x_feas, x) if m_eq else None
    box = prog.AddBoundingBoxConstraint(-1.0, 1.0, x)
    box2 = prog.AddBoundingBoxConstraint(x_feas[perm[:3]] - 0.2, np.full(3, np.inf), x[perm[:3]])
    return prog, x, {"costs": costs, "lin": lin, "eq": eq, "box": box, "box2": box2, "x_feas": x_feas, "A": A}


def _drake(prog, solver=None, eps=1e-9):
    solver = OsqpSolver() if solver is None else solver
    opts = SolverOptions()
    if isinstance(solver, OsqpSolver):
        for k, v in (("eps_abs", eps), ("eps_rel", eps), ("max_iter", 200000), ("polishing", 1)):
            opts.SetOption(OsqpSolver.id(), k, v)
    r = solver.Solve(prog, None, opts)
    assert r.is_success()
    return r


@pytest.mark.parametrize("seed", range(6))
def test_random_qps_match_drakes_osqp_and_clarabel(seed):
    prog, x, _ = _random_qp(seed, m_eq=2 if seed % 2 else 0)     # several constraints, or one
    res = OsqpWorkspace(prog, TIGHT).solve()
    assert res.success and res.status == "solved"
    drake, clarabel = _drake(prog), _drake(prog, ClarabelSolver())
    scale = 1.0 + np.abs(clarabel.GetSolution(x)).max()
    np.testing.assert_allclose(res.value(x), drake.GetSolution(x), atol=1e-6 * scale)
    np.testing.assert_allclose(res.value(x), clarabel.GetSolution(x), atol=1e-6 * scale)
    assert res.objective == pytest.approx(clarabel.get_optimal_cost(), rel=1e-6, abs=1e-6)
    # the reported objective is the program's own cost at x (constants included)
    direct = sum(b.evaluator().Eval(res.value(b.variables()))[0] for b in prog.GetAllCosts())
    assert res.objective == pytest.approx(direct, rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("m_eq", [2, 0])
def test_in_place_updates_equal_a_fresh_solve(m_eq):
    prog, x, h = _random_qp(11, m_eq=m_eq)
    ws = OsqpWorkspace(prog, TIGHT)
    ws.solve()
    rng = np.random.default_rng(5)
    for _ in range(3):                                  # change every kind of data, same pattern
        e = h["costs"][0].evaluator()
        L = rng.standard_normal((12, 12))
        e.UpdateCoefficients(L @ L.T + 0.1 * np.eye(12), rng.standard_normal(12), 1.5, True)
        h["costs"][2].evaluator().UpdateCoefficients(rng.standard_normal(12), -0.2)
        A = h["A"].copy()
        A.data = A.data * rng.uniform(0.5, 1.5, A.nnz)
        r = A @ h["x_feas"]
        h["lin"].evaluator().UpdateCoefficients(A, r - 0.2, r + 0.2)
        lo = rng.uniform(-1.5, -0.8, 12)
        h["box"].evaluator().set_bounds(lo, -lo)
        used = ws.solve()
        fresh = OsqpWorkspace(prog, TIGHT).solve()
        assert used.success and fresh.success and not used.rebuilt
        np.testing.assert_allclose(used.x, fresh.x, atol=1e-6)
        np.testing.assert_allclose(used.value(x), _drake(prog).GetSolution(x), atol=1e-6)
        assert used.objective == pytest.approx(fresh.objective, rel=1e-7, abs=1e-7)
    assert ws.n_setups == 1


def test_warm_start_reduces_iterations():
    """A sequence of slightly perturbed QPs (as in MPC): started from the previous primal and dual
    solution, OSQP needs fewer iterations than started from zero each time."""
    settings = OsqpSettings(eps_abs=1e-6, eps_rel=1e-6, polishing=False)
    iters = {}
    for warm in (True, False):
        prog, x, h = _random_qp(3, n=30, m_in=20)
        ws = OsqpWorkspace(prog, OsqpSettings(**{**settings.__dict__, "warm_start": warm}))
        ws.solve()
        q0 = h["costs"][0].evaluator().b()
        Q0 = h["costs"][0].evaluator().Q()
        rng = np.random.default_rng(0)
        its, sols = [], []
        for _ in range(8):
            h["costs"][0].evaluator().UpdateCoefficients(Q0, q0 + 0.01 * rng.standard_normal(q0.size), 0.3, True)
            r = ws.solve()
            assert r.success
            its.append(r.iterations)
            sols.append(r.x)
        iters[warm] = (np.array(its), np.array(sols))
    np.testing.assert_allclose(iters[True][1], iters[False][1], atol=1e-4)
    assert iters[True][0].sum() < 0.7 * iters[False][0].sum()
    # an explicit primal-dual start at the solution converges at the first termination test
    prog, x, h = _random_qp(3, n=30, m_in=20)
    one = OsqpSettings(**{**settings.__dict__, "check_termination": 1})
    ws = OsqpWorkspace(prog, one)
    first = ws.solve()
    again = OsqpWorkspace(prog, one).solve(first.x, first.y)
    assert again.iterations < max(3, first.iterations // 5)
    assert ws.solve().iterations < max(3, first.iterations // 5)      # its own previous solution
    ws.reset_warm_start()                               # from zero again (rho keeps its adaptation)
    cold = ws.solve()
    assert cold.iterations > 2 * again.iterations
    np.testing.assert_allclose(cold.x, first.x, atol=1e-4)


def test_variable_scale_and_a_binding_with_a_repeated_variable():
    prog, x, _ = _random_qp(7)
    y = prog.NewContinuousVariables(1, "y")[0]
    # 0.5 [x0 x0 y] Q [x0 x0 y]^T: the repeated x0 sums its entries
    Q = np.array([[2.0, 1.0, 0.5], [1.0, 3.0, 0.0], [0.5, 0.0, 1.0]])
    prog.AddQuadraticCost(Q, np.array([1.0, 0.0, -1.0]), [x[0], x[0], y], is_convex=True)
    prog.AddBoundingBoxConstraint(-3.0, 3.0, y)
    ref = _drake(prog, ClarabelSolver())
    s = np.geomspace(1e-2, 1e2, prog.num_vars())
    for scale in (None, s):
        r = OsqpWorkspace(prog, TIGHT, variable_scale=scale).solve()
        assert r.success
        np.testing.assert_allclose(r.x, ref.GetSolution(prog.decision_variables()), atol=1e-6)
    with pytest.raises(DimensionError):
        OsqpWorkspace(prog, TIGHT, variable_scale=-s)


def test_non_qps_and_bad_settings_are_refused():
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(3, "x")
    prog.AddQuadraticCost(np.eye(3), np.zeros(3), x, is_convex=True)
    prog.AddLorentzConeConstraint(x)
    with pytest.raises(OptionError, match="LorentzConeConstraint"):
        OsqpWorkspace(prog)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2, "x")
    prog.AddQuadraticCost(np.diag([1.0, -1.0]), np.zeros(2), x)
    with pytest.raises(OptionError, match="not convex"):
        OsqpWorkspace(prog)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2, "x")
    prog.AddL2NormCost(np.eye(2), np.zeros(2), x)
    with pytest.raises(OptionError, match="L2NormCost"):
        OsqpWorkspace(prog)
    prog = MathematicalProgram()
    prog.NewBinaryVariables(2, "b")
    with pytest.raises(OptionError, match="continuous"):
        OsqpWorkspace(prog)
    with pytest.raises(OptionError, match="on_pattern_change"):
        OsqpSettings(on_pattern_change="ignore")
    with pytest.raises(OptionError, match="hessian_pattern"):
        OsqpSettings(hessian_pattern="diagonal")
    with pytest.raises(OptionError, match="retry_factor"):
        OsqpSettings(polish_retries=2, retry_factor=2.0)


def test_pattern_and_structure_changes_are_refused_or_rebuilt():
    prog, x, h = _random_qp(2)
    ws = OsqpWorkspace(prog, TIGHT)
    ws.solve()
    A = h["A"].tolil()
    i, j = np.argwhere(h["A"].toarray() == 0)[0]
    A[i, j] = 0.3                                       # a new entry
    A = A.tocsc()
    r = A @ h["x_feas"]
    h["lin"].evaluator().UpdateCoefficients(A, r - 0.2, r + 0.2)
    with pytest.raises(DimensionError, match="pattern"):
        ws.solve()
    h["lin"].evaluator().UpdateCoefficients(h["A"], r - 0.2, r + 0.2)
    rebuilding = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "on_pattern_change": "rebuild"}))
    res = rebuilding.solve()
    assert not res.rebuilt
    fewer = h["A"].tolil()
    k, l_ = h["A"].nonzero()
    fewer[k[0], l_[0]] = 0.0                            # an entry dropped: read as an explicit zero
    fewer = fewer.tocsc()
    fewer.eliminate_zeros()
    r = fewer @ h["x_feas"]
    h["lin"].evaluator().UpdateCoefficients(fewer, r - 0.2, r + 0.2)
    res = rebuilding.solve()
    assert not res.rebuilt
    np.testing.assert_allclose(res.value(x), _drake(prog).GetSolution(x), atol=1e-6)
    h["lin"].evaluator().UpdateCoefficients(A, r - 0.2, r + 0.2)   # a new entry again: rebuilt
    res = rebuilding.solve()
    assert res.rebuilt and res.setup_s > 0 and rebuilding.n_setups == 2
    np.testing.assert_allclose(res.value(x), _drake(prog).GetSolution(x), atol=1e-6)
    prog.AddLinearCost(np.ones(12), x)                  # a new binding
    with pytest.raises(DimensionError, match="rebuild"):
        ws.solve()
    ws.rebuild()
    np.testing.assert_allclose(ws.solve().value(x), _drake(prog).GetSolution(x), atol=1e-6)
    # a large sparse constraint is read sparse: its stored pattern is compared
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(400, "x")
    prog.AddQuadraticCost(np.eye(400), np.ones(400), x, is_convex=True)
    S = scipy.sparse.eye(300, 400, format="csc")
    lin = prog.AddLinearConstraint(S, -np.ones(300), np.ones(300), x)
    ws = OsqpWorkspace(prog)
    ws.solve()
    S2 = S.tolil()
    S2[0, 0] = 0.0
    S2 = S2.tocsc()
    S2.eliminate_zeros()
    lin.evaluator().UpdateCoefficients(S2, -np.ones(300), np.ones(300))
    with pytest.raises(DimensionError, match="pattern"):
        ws.solve()
    # a Hessian nonzero outside a "nonzero" pattern
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2, "x")
    c = prog.AddQuadraticCost(np.eye(2), np.ones(2), x, is_convex=True)
    ws = OsqpWorkspace(prog, OsqpSettings(hessian_pattern="nonzero"))
    ws.solve()
    c.evaluator().UpdateCoefficients(np.array([[2.0, 0.5], [0.5, 2.0]]), np.ones(2), 0.0, True)
    with pytest.raises(DimensionError, match="Hessian pattern"):
        ws.solve()


def test_updates_through_the_workspace_without_rereading():
    """reread=False: the update methods change the program's bindings and the workspace's data
    together (the data equal a fresh read of the program); what cannot be written in place (costs
    sharing variables, overlapping boxes, a constraint matrix on another pattern) is read from the
    program instead; a change made to a binding directly is not seen."""
    rng = np.random.default_rng(5)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(6, "x")
    y = prog.NewContinuousVariables(2, "y")
    L = rng.standard_normal((6, 6))
    cost = prog.AddQuadraticCost(L @ L.T + np.eye(6), rng.standard_normal(6), x, is_convex=True)
    ycost = prog.AddQuadraticCost(np.eye(2), np.ones(2), y, is_convex=True)
    A = scipy.sparse.random(4, 8, density=0.5, random_state=1, format="csc") + scipy.sparse.eye(4, 8)
    A = A.tocsc()
    A.sort_indices()
    lin = prog.AddLinearConstraint(A, -np.ones(4), np.ones(4), np.concatenate([x, y]))
    box = prog.AddBoundingBoxConstraint(-2.0, 2.0, np.concatenate([x, y]))
    ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False}))
    ws.solve()
    for k in range(3):
        L = rng.standard_normal((6, 6))
        ws.update_quadratic_cost(cost, L @ L.T + np.eye(6), rng.standard_normal(6), 0.0, True)
        A.data = rng.standard_normal(A.nnz)
        ws.update_linear_constraint(lin, A, -np.ones(4) - k, np.ones(4))
        ws.set_bounds(box, np.full(8, -1.5), np.full(8, 1.0 + k))
        assert not ws._need_read and ws._dirty == {"P", "q", "A", "lu"}
        res = ws.solve()
        fresh = ws._qp.read()
        for name in ("P", "q", "A", "l", "u"):
            np.testing.assert_array_equal(getattr(ws._data, name), getattr(fresh, name))
        np.testing.assert_allclose(res.x, _drake(prog).GetSolution(), atol=1e-6)
    A2 = A.tolil()
    A2[0, :] = 0.5                                          # another pattern: read at the next solve
    ws.update_linear_constraint(lin, A2.tocsc(), -np.ones(4), np.ones(4))
    assert ws._need_read
    with pytest.raises(DimensionError, match="pattern"):
        ws.solve()
    ws.rebuild()
    before = ws.solve().x
    np.testing.assert_allclose(before, _drake(prog).GetSolution(), atol=1e-6)
    ycost.evaluator().UpdateCoefficients(4.0 * np.eye(2), -4.0 * np.ones(2), 0.0, True)   # directly
    after = _drake(prog).GetSolution()
    assert np.abs(after - before).max() > 0.1
    np.testing.assert_allclose(ws.solve().x, before, atol=1e-6)                  # not seen
    ws.update_quadratic_cost(ycost, 4.0 * np.eye(2), -4.0 * np.ones(2), 0.0, True)
    np.testing.assert_allclose(ws.solve().x, after, atol=1e-6)


def test_deferred_constraint_writes_reach_the_program_at_sync():
    """defer_program_writes: a constraint update changes OSQP's data at once and the binding only
    at sync_program (or rebuild), then exactly (bitwise) as written; a write that cannot be
    deferred (another pattern) goes to the binding at once and supersedes the deferred one."""
    prog, x, h = _random_qp(4)
    lin, A = h["lin"], h["A"].copy()
    A.sort_indices()
    ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False, "defer_program_writes": True}))
    ws.solve()
    old = lin.evaluator().GetDenseA().copy()
    rng = np.random.default_rng(9)
    for k in range(2):
        A.data = rng.standard_normal(A.nnz)
        r = A @ h["x_feas"]
        lo, hi = r - 0.1 - k, r + 0.2
        ws.update_linear_constraint(lin, A, lo, hi)
        np.testing.assert_array_equal(lin.evaluator().GetDenseA(), old)        # not written yet
        res = ws.solve()
        ws.sync_program()
        np.testing.assert_array_equal(lin.evaluator().GetDenseA(), A.toarray())
        np.testing.assert_array_equal(lin.evaluator().lower_bound(), lo)
        np.testing.assert_array_equal(lin.evaluator().upper_bound(), hi)
        np.testing.assert_allclose(res.x, _drake(prog).GetSolution(), atol=1e-6)
        old = A.toarray()
    A.data = rng.standard_normal(A.nnz)
    lo, hi = A @ h["x_feas"] - 0.1, A @ h["x_feas"] + 0.1
    ws.update_linear_constraint(lin, A, lo, hi)
    ws.rebuild()                                               # syncs before reading the program
    np.testing.assert_array_equal(lin.evaluator().GetDenseA(), A.toarray())
    np.testing.assert_allclose(ws.solve().x, _drake(prog).GetSolution(), atol=1e-6)
    A.data = rng.standard_normal(A.nnz)
    ws.update_linear_constraint(lin, A, lo, hi)                # deferred ...
    dense = A.toarray()
    dense[dense == 0] = 0.25                                   # ... then another pattern: written now
    ws.update_linear_constraint(lin, scipy.sparse.csc_matrix(dense), lo - 5, hi + 5)
    ws.sync_program()
    np.testing.assert_array_equal(lin.evaluator().GetDenseA(), dense)
    with pytest.raises(DimensionError, match="pattern"):
        ws.solve()


def test_structure_check_off_counts_only_variables():
    """check_structure=False: a binding added after set-up is not seen until rebuild() (the caller
    promised to rebuild), a new variable still is (refused, or rebuilt under "rebuild")."""
    prog, x, h = _random_qp(6)
    ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "check_structure": False}))
    before = ws.solve().x
    prog.AddLinearCost(5.0 * np.ones(12), x)
    np.testing.assert_allclose(ws.solve().x, before, atol=1e-9)            # not seen
    assert np.abs(_drake(prog).GetSolution() - before).max() > 1e-2
    ws.rebuild()
    np.testing.assert_allclose(ws.solve().x, _drake(prog).GetSolution(), atol=1e-6)
    prog.NewContinuousVariables(1, "y")
    with pytest.raises(DimensionError, match="rebuild"):
        ws.solve()


def test_shared_entries_are_read_instead_of_written():
    prog, x, h = _random_qp(3, m_eq=0)
    ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False}))
    ws.solve()
    c0 = h["costs"][0]
    Q = c0.evaluator().Q() + np.eye(12)
    ws.update_quadratic_cost(c0, Q, c0.evaluator().b(), 0.3, True)   # shares P and q with cost 1
    assert ws._need_read
    np.testing.assert_allclose(ws.solve().x, _drake(prog).GetSolution(), atol=1e-6)
    ws.set_bounds(h["box"], np.full(12, -0.9), np.full(12, 0.9))           # overlaps box2
    assert ws._need_read
    np.testing.assert_allclose(ws.solve().x, _drake(prog).GetSolution(), atol=1e-6)


def test_native_osqp_equals_the_osqp_interface():
    """NativeOsqp makes the osqp package's compiled calls without its Python wrapper: the same
    iterates (bitwise), iterations and status as ``osqp.OSQP`` through set-up, vector and matrix
    updates, warm starts and a settings change; bad settings are refused by name."""
    import osqp

    from drake_coop.lmi.osqp_native import NativeOsqp

    rng = np.random.default_rng(7)
    n, m = 10, 14
    L = rng.standard_normal((n, n))
    P = scipy.sparse.csc_matrix(L @ L.T + np.eye(n))
    A = (scipy.sparse.random(m, n, density=0.5, random_state=3, format="csc") + scipy.sparse.eye(m, n)).tocsc()
    q, l, u = rng.standard_normal(n), -rng.uniform(0.1, 1.0, m), rng.uniform(0.1, 1.0, m)
    l[0] = -np.inf                                           # clipped to -OSQP_INFTY by both
    kw = dict(eps_abs=1e-5, eps_rel=1e-5, polishing=True, rho=0.2, check_termination=5, verbose=False)
    ref = osqp.OSQP(algebra="builtin")
    ref.setup(P, q, A, l, u, **kw)
    mine = NativeOsqp(P, q, A, l, u, **kw)
    Pu = scipy.sparse.triu(P, format="csc")
    for k in range(4):
        r, info = ref.solve(raise_error=False), mine.solve()
        assert info.status_val == r.info.status_val == 1 and info.iter == r.info.iter
        np.testing.assert_array_equal(mine.x(), r.x)
        np.testing.assert_array_equal(mine.y(), r.y)
        q2, u2 = rng.standard_normal(n), rng.uniform(0.1, 1.0, m)
        Px, Ax = Pu.data * rng.uniform(0.9, 1.1, Pu.nnz), A.data * rng.uniform(0.9, 1.1, A.nnz)
        ref.update(q=q2, u=u2, Px=Px, Ax=Ax)
        mine.update(q=q2, u=u2, Px=Px, Ax=Ax)
        if k == 1:
            x0, y0 = rng.standard_normal(n), rng.standard_normal(m)
            ref.warm_start(x=x0, y=y0)
            mine.warm_start(x0, y0)
        if k == 2:
            ref.update_settings(eps_abs=1e-7, eps_rel=1e-7)
            mine.update_settings(eps_abs=1e-7, eps_rel=1e-7)
    with pytest.raises(OptionError, match="no_such_setting"):
        NativeOsqp(P, q, A, l, u, no_such_setting=1)


def test_written_hessian_is_the_programs_in_every_memory_layout():
    """update_quadratic_cost writes the Hessian the binding holds (Drake symmetrizes a
    non-symmetric Q): the data equal a fresh read of the program; QpData.write_quadratic_cost
    gathers from Q in its own memory layout (C, F, or neither) with the same result."""
    rng = np.random.default_rng(2)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(5, "x")
    s = prog.NewContinuousVariables(2, "s")
    L = rng.standard_normal((5, 5))
    cost = prog.AddQuadraticCost(L @ L.T + np.eye(5), np.zeros(5), x, is_convex=True)
    prog.AddQuadraticCost(np.eye(2), np.ones(2), s, is_convex=True)
    prog.AddBoundingBoxConstraint(-1.0, 1.0, np.concatenate([x, s]))
    ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False}))
    L = rng.standard_normal((5, 5))
    Q = L @ L.T + 2.0 * np.eye(5)
    Q[0, 1] += 1.0                                           # not symmetric
    ws.update_quadratic_cost(cost, Q, rng.standard_normal(5), 0.0, True)
    assert not ws._need_read
    np.testing.assert_array_equal(ws._data.P, ws._qp.read().P)
    np.testing.assert_allclose(ws.solve().x, _drake(prog).GetSolution(), atol=1e-6)
    Qs = cost.evaluator().Q()
    written = {}
    for layout, Ql in (("C", np.ascontiguousarray(Qs)), ("F", np.asfortranarray(Qs)),
                       ("strided", np.kron(Qs, np.ones((2, 2)))[::2, ::2])):
        data = ws._qp.read()
        data.P[:15] = 0.0                                    # the 5 x 5 cost's upper triangle
        assert ws._qp.write_quadratic_cost(data, 0, Ql, np.zeros(5))
        written[layout] = data.P.copy()
    np.testing.assert_array_equal(written["C"], ws._data.P)
    np.testing.assert_array_equal(written["F"], ws._data.P)
    np.testing.assert_array_equal(written["strided"], ws._data.P)


def test_screened_rows_give_the_full_qps_solution():
    """Screening (rows left out first, the full QP when one is violated) solves every QP of a
    sequence like the unscreened workspace: the rows loosened (every relaxed solution accepted at
    the lowest level), then tightened (rejected, solved one level up or in full, from the
    relaxed solution); the level follows the groups active in the last solution."""
    prog, x, h = _random_qp(2, m_eq=0)
    lin = h["lin"]
    e = lin.evaluator()
    lo, hi = e.lower_bound().copy(), e.upper_bound().copy()
    groups = [(lin, [0, 1, 2, 3]), (lin, [4, 5, 6, 7])]
    ws = OsqpWorkspace(prog, TIGHT, screened=groups)
    plain = OsqpWorkspace(prog, TIGHT)
    assert len(ws.screens) == 2 and ws.level == 2             # the full QP first
    levels = []
    for widen in (10.0, 10.0, 10.0, 0.0, 10.0, 0.0, 0.0):
        e.UpdateLowerBound(lo - widen)
        e.UpdateUpperBound(hi + widen)
        r, ref = ws.solve(), plain.solve()
        levels.append(ws.level)
        assert r.success
        np.testing.assert_allclose(r.x, ref.x, atol=1e-6)
        assert r.objective == pytest.approx(ref.objective, rel=1e-6, abs=1e-9)
        A_x = h["A"] @ r.x
        assert np.all(A_x <= e.upper_bound() + 1e-6) and np.all(A_x >= e.lower_bound() - 1e-6)
    assert ws.screens[0].accepted >= 2 and sum(sc.rejected for sc in ws.screens) >= 1
    assert levels[1] == 0 and levels[-1] >= 1                # nothing active when widened; rows active at the end
    ws.reset_warm_start()
    assert ws.level == 2
    with pytest.raises(DimensionError):
        OsqpWorkspace(prog, TIGHT, screened=[(h["box"], None)])         # not a linear constraint


def test_deferred_cost_writes_reach_the_program_at_sync():
    """defer_program_writes: box bounds and a Hessian go to OSQP at once and to the binding at
    sync_program, bitwise (a non-symmetric Hessian as Drake symmetrizes it); a cost with another
    constant is written to the binding at once."""
    rng = np.random.default_rng(2)
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(12, "x")
    cost = prog.AddQuadraticCost(np.eye(12), np.ones(12), x, is_convex=True)
    prog.AddLinearConstraint(scipy.sparse.csc_matrix(rng.standard_normal((4, 12))), -np.ones(4), np.ones(4), x)
    box = prog.AddBoundingBoxConstraint(-1.0, 1.0, x)
    ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False, "defer_program_writes": True}))
    ws.solve()
    ws.set_bounds(box, np.full(12, -0.5), np.full(12, 0.75))                   # deferred too
    np.testing.assert_array_equal(box.evaluator().upper_bound(), np.ones(12))
    old = cost.evaluator().Q().copy()
    L = rng.standard_normal((12, 12))
    Q, b = L @ L.T + np.eye(12), rng.standard_normal(12)
    Q = 0.5 * (Q + Q.T)                                                        # exactly symmetric
    ws.update_quadratic_cost(cost, Q, b, cost.evaluator().c(), True)
    np.testing.assert_array_equal(cost.evaluator().Q(), old)                   # not written yet
    res = ws.solve()
    ws.sync_program()
    np.testing.assert_array_equal(cost.evaluator().Q(), Q)
    np.testing.assert_array_equal(cost.evaluator().b(), b)
    np.testing.assert_array_equal(box.evaluator().lower_bound(), np.full(12, -0.5))
    np.testing.assert_array_equal(box.evaluator().upper_bound(), np.full(12, 0.75))
    np.testing.assert_allclose(res.x, _drake(prog).GetSolution(), atol=1e-6)
    N = Q + np.triu(rng.standard_normal((12, 12)), 1)                           # non-symmetric: symmetrized
    ws.update_quadratic_cost(cost, N, b, cost.evaluator().c(), True)
    res = ws.solve()
    data = ws._data.P.copy()
    ws.sync_program()
    np.testing.assert_array_equal(cost.evaluator().Q(), (N + N.T) / 2)        # as Drake stores it
    np.testing.assert_array_equal(data, ws._qp.read().P)                       # and what OSQP was given
    np.testing.assert_allclose(res.x, _drake(prog).GetSolution(), atol=1e-6)
    ws.update_quadratic_cost(cost, 3.0 * Q, b, cost.evaluator().c(), True, symmetric=True)   # as it is
    ws.solve()
    ws.sync_program()
    np.testing.assert_array_equal(cost.evaluator().Q(), 3.0 * Q)
    idx = ws.hessian_entries(cost)                                             # the upper triangle's entries
    assert idx.size == 78 and np.all(idx // 12 <= idx % 12)
    ws.update_quadratic_cost(cost, (2.0 * Q).ravel()[idx], b, cost.evaluator().c(), True, entries=True)
    ws.solve()
    ws.sync_program()
    np.testing.assert_array_equal(cost.evaluator().Q(), 2.0 * Q)
    plain = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False}))
    plain.update_quadratic_cost(cost, Q.ravel()[idx], b, cost.evaluator().c(), True, entries=True)   # not deferred
    np.testing.assert_array_equal(cost.evaluator().Q(), Q)
    ws.update_quadratic_cost(cost, Q, b, cost.evaluator().c() + 1.0, True)     # another constant: at once
    assert cost.evaluator().c() == pytest.approx(1.0 + 0.0)


def test_lazy_constraint_matrix_is_evaluated_only_when_needed():
    """A constraint matrix given as a callable (with its product for the screening check) is not
    evaluated while the relaxed QP without its rows is accepted, is evaluated for the full QP and at
    sync_program, and every solve equals the eager workspace's."""
    prog, x, h = _random_qp(5, m_eq=0)
    lin, A = h["lin"], h["A"].copy()
    A.sort_indices()
    e = lin.evaluator()
    lo, hi = e.lower_bound().copy(), e.upper_bound().copy()
    st = OsqpSettings(**{**TIGHT.__dict__, "reread": False, "defer_program_writes": True})
    ws = OsqpWorkspace(prog, st, screened=[(lin, None)])
    eager = OsqpWorkspace(prog, st)
    calls = []

    def fill(entries=None):
        calls.append(1)
        return A

    rng = np.random.default_rng(1)
    evaluated = []
    for widen in (10.0, 10.0, 0.0, 10.0):
        A.data = A.data * (1.0 + 0.1 * rng.standard_normal(A.nnz))
        before = len(calls)
        ws.update_linear_constraint(lin, fill, lo - widen, hi + widen, product=lambda v: A @ v)
        eager.update_linear_constraint(lin, A, lo - widen, hi + widen)
        r, ref = ws.solve(), eager.solve()
        np.testing.assert_allclose(r.x, ref.x, atol=1e-6)
        evaluated.append(len(calls) > before)
    # the full QP first; then relaxed and accepted (not evaluated); tightened: rejected, the full
    # QP; its rows active, the full QP again
    assert evaluated == [True, False, True, True] and ws.screens[0].rejected == 1
    ws.update_linear_constraint(lin, fill, lo - 10.0, hi + 10.0, product=lambda v: A @ v)
    n = len(calls)
    ws.sync_program()                                               # evaluated for the binding
    assert len(calls) == n + 1
    # two groups, the second one's rows loosened: after the full QP, the level keeping the first
    # group's rows (some active) is accepted, evaluating only their entries
    g0 = [0, 1, 2]
    ws2 = OsqpWorkspace(prog, st, screened=[(lin, g0), (lin, [3, 4, 5, 6, 7])])
    part = []

    def fill2(entries=None):
        if entries is None:
            return A
        part.append(np.asarray(entries))
        return A.data[entries]

    wide = np.r_[0.0, 0.0, 0.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    for _ in range(3):
        ws2.update_linear_constraint(lin, fill2, lo - wide, hi + wide, product=lambda v: A @ v)
        eager.update_linear_constraint(lin, A, lo - wide, hi + wide)
        r = ws2.solve()
        np.testing.assert_allclose(r.x, eager.solve().x, atol=1e-6)
    assert np.any(r.y[g0]) and ws2.screen_counts[1][0] >= 1
    assert part and all(np.isin(A.indices[p], g0).all() for p in part)

def test_linear_term_and_equality_updates_reach_osqp_and_the_program():
    """update_quadratic_cost(binding, None, b): the Hessian stays, only q changes (deferred: written
    at sync_program; otherwise at once); an equality constraint's deferred write reaches its binding
    (its UpdateCoefficients takes (A, b)), and lb != ub for it is refused."""
    from drake_coop.lmi.osqp_updates import update_linear_coefficients

    rng = np.random.default_rng(5)
    n = 6
    L = rng.standard_normal((n, n))
    Q = L @ L.T + np.eye(n)
    for defer in (True, False):
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(n, "x")
        cost = prog.AddQuadraticCost(Q, np.zeros(n), x, is_convex=True)
        A0 = scipy.sparse.csc_matrix(rng.standard_normal((2, n)))
        eq = prog.AddLinearEqualityConstraint(A0, np.zeros(2), x)
        prog.AddBoundingBoxConstraint(-1.0, 1.0, x)
        ws = OsqpWorkspace(prog, OsqpSettings(**{**TIGHT.__dict__, "reread": False, "defer_program_writes": defer}))
        ws.solve()
        b, c = rng.standard_normal(n), rng.standard_normal(2) * 0.1
        A = A0.copy()
        A.data = rng.standard_normal(A.nnz)
        ws.update_quadratic_cost(cost, None, b, 0.0, True)
        ws.update_linear_constraint(eq, A, c, c)
        np.testing.assert_array_equal(cost.evaluator().b(), np.zeros(n) if defer else b)
        res = ws.solve()
        ws.sync_program()
        np.testing.assert_array_equal(cost.evaluator().b(), b)
        np.testing.assert_allclose(cost.evaluator().Q(), Q, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(eq.evaluator().GetDenseA(), A.toarray())
        np.testing.assert_array_equal(eq.evaluator().upper_bound(), c)
        np.testing.assert_allclose(res.x, _drake(prog).GetSolution(x), atol=1e-6)
        with pytest.raises(DimensionError, match="lb == ub"):
            ws.update_linear_constraint(eq, A, c, c + 1.0)
    with pytest.raises(DimensionError, match="lb == ub"):
        update_linear_coefficients(eq.evaluator(), A, c, c + 1.0)
    lin = prog.AddLinearConstraint(np.ones((1, n)), [-1.0], [1.0], x)
    update_linear_coefficients(lin.evaluator(), 2.0 * np.ones((1, n)), [-0.5], [0.5])
    np.testing.assert_array_equal(lin.evaluator().GetDenseA(), 2.0 * np.ones((1, n)))
    np.testing.assert_array_equal(lin.evaluator().upper_bound(), [0.5])
