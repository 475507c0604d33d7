"""The biped's QPs on the persistent OSQP workspace against Drake's OsqpSolver, and the contact QP's additions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from drake_coop.biped.contact_qp import ContactQP, lipm_matrices
from drake_coop.biped.force_qp import FRICTION_SCALE, ForceQP
from drake_coop.biped.qp_backend import QpSolver
from drake_coop.biped.swing_qp import SwingQP
from drake_coop.biped.walking import PhasePlanner, WalkSettings
from drake_coop.errors import DimensionError, InfeasibleError

W0 = np.sqrt(9.81 / 0.33)
BOUNDS = {"R": (np.array([-0.1, 0.0]), np.array([0.1, 0.25])), "L": (np.array([-0.1, -0.25]), np.array([0.1, 0.0]))}


def _cqp(**kw):
    return ContactQP(W0, 0.05, 20, 4, 5.0, 2.0, BOUNDS, n_min=5, n_future=5, capture_margin=0.04, **kw)


def test_exact_lipm_transition_is_the_matrix_exponential():
    A, Phi = lipm_matrices(W0, 0.05, "exact")
    np.testing.assert_allclose(Phi, expm(0.05 * A), atol=1e-13)
    A, Phi = lipm_matrices(W0, 0.05, "euler")
    np.testing.assert_allclose(Phi, np.eye(4) + 0.05 * A)
    with pytest.raises(ValueError, match="discretization"):
        lipm_matrices(W0, 0.05, "rk4")


def test_friction_box_keeps_every_planned_contact_point_inside_the_pyramid():
    """With mu = 0.5 every planned foot (relative to the CoM) is within 0.707 mu h on each axis: the
    contact force of the pendulum then meets (6.55)."""
    mu, h = 0.5, 9.81 / W0 ** 2
    q = _cqp(friction=mu)
    plan = q.solve([0.01, 0.066, -0.1, 0.2], "R", [0.1, 0.0])
    c = FRICTION_SCALE * mu * h
    for ph in plan.phases[1:]:
        assert np.all(np.abs(ph[:, 0:2]) <= c + 1e-6)
    wide = _cqp().solve([0.01, 0.066, -0.1, 0.2], "R", [0.1, 0.0])
    assert max(np.abs(ph[:, 0:2]).max() for ph in wide.phases[1:]) > c      # the box is active here


def test_recovery_phase_when_the_measured_state_leaves_the_box():
    """A measured foot outside its box: without recovery the contact QP fails, with it a short step is taken."""
    x0 = [-0.13, 0.08, -0.4, -0.1]          # the foot far behind the CoM after a forward push
    with pytest.raises(InfeasibleError):
        _cqp().solve(x0, "R", [0.1, 0.0])
    plan = _cqp(recovery_min=2).solve(x0, "R", [0.1, 0.0])
    assert plan.relaxed and 2 <= plan.n1 <= 5
    assert plan.next_foothold[0] > 0.0        # the next foot lands ahead of the CoM


def test_fixed_first_phase_replans_the_foothold():
    q = _cqp()
    full = q.solve([0.012, 0.1, -0.11, -0.3], "R", [0.1, 0.0])
    fixed = q.solve([0.012, 0.1, -0.11, -0.3], "R", [0.1, 0.0], n1=full.n1)
    np.testing.assert_allclose(fixed.next_foothold, full.next_foothold, atol=1e-6)
    faster = q.solve([0.012, 0.1, -0.2, -0.3], "R", [0.1, 0.0], n1=full.n1)
    assert faster.next_foothold[0] > fixed.next_foothold[0]     # a faster CoM: the foot lands further ahead


def _plan(backend):
    s = WalkSettings(steps=2, n_future=5, capture_margin=0.04, attitude_tau=0.3, qp_backend=backend)
    pl = PhasePlanner(s)
    th = {leg: pl.th0[leg].copy() for leg in "RL"}
    return pl, pl.plan("R", th, np.zeros(3), np.zeros(3), np.zeros(3), np.eye(3))


def test_workspace_and_drake_backends_give_the_same_plans():
    """Same contact plan, swing curve and force plan (polished) on both backends; the workspace
    keeps one workspace per horizon and warm-starts a repeated solve."""
    pa, a = _plan("drake")
    pb, b = _plan("workspace")
    assert a.n1 == b.n1
    np.testing.assert_allclose(a.cplan.next_foothold, b.cplan.next_foothold, atol=1e-6)
    np.testing.assert_allclose(a.splan.control_points, b.splan.control_points, atol=1e-6)
    for name in ("F", "tau_C", "tau_S", "x_B"):
        np.testing.assert_allclose(getattr(a.fplan, name), getattr(b.fplan, name), atol=1e-6)
    assert b.fplan.dynamics_residual < 1e-8
    again = pb.fqp.solve(b.terms, b.nominal, np.array([0.1, 0.0]), b.omega_ref, slot="R")
    assert again.iterations < pb.fqp.timings[0].iterations or again.iterations <= 25
    np.testing.assert_allclose(again.F, b.fplan.F, atol=1e-6)


def test_force_qp_patterns_survive_a_state_with_new_nonzeros():
    """From rest (zero Coriolis terms) to a moving state: the workspace's fixed sparsity patterns hold
    (Drake would drop the zeros of the first matrices and the pattern would change)."""
    pl, plan = _plan("workspace")
    q = ForceQP(0.05, 0.7, backend="workspace")
    q.solve(plan.terms, plan.nominal, np.array([0.1, 0.0]), slot="R")
    th = {leg: pl.th0[leg].copy() for leg in "RL"}
    moving = pl.plan("R", th, np.array([0.1, 0.01, -0.05]), np.array([0.05, -0.1, 0.02]), np.zeros(3), np.eye(3))
    r = q.solve(moving.terms, moving.nominal, np.array([0.1, 0.0]), slot="R")
    ref = ForceQP(0.05, 0.7, backend="drake").solve(moving.terms, moving.nominal, np.array([0.1, 0.0]))
    np.testing.assert_allclose(r.F, ref.F, atol=1e-6)


def test_swing_qp_backends_agree_and_record_timings():
    for backend in ("workspace", "drake"):
        qp = SwingQP(6, 0.05, backend=backend)
        p = qp.solve([0.0, -0.33, 0.15], [0.05, -0.33, 0.12], 6, [-0.2, -0.33, 0.0], [0.2, -0.23, 0.3])
        assert len(qp.timings) == 1 and qp.timings[0].size == 6
        if backend == "workspace":
            ctrl = p.control_points
        else:
            np.testing.assert_allclose(p.control_points, ctrl, atol=1e-6)
    with pytest.raises(ValueError, match="backend"):
        SwingQP(6, 0.05, backend="gurobi").solve([0.0, -0.33, 0.15], [0.05, -0.33, 0.12], 6,
                                                 [-0.2, -0.33, 0.0], [0.2, -0.23, 0.3])


def test_force_qp_warm_starts_line_up_with_the_program_and_keep_the_solution():
    """The shifted start's row blocks are the program's rows (friction, dynamics, contact, swing
    boxes per step, in the workspace's order), and every warm start ends at the same polished plan."""
    from drake_coop.biped.force_start import ROW_BLOCKS, nominal_start, shifted_start

    pl, plan = _plan("workspace")
    n = len(plan.terms)
    u = np.array([0.1, 0.0])
    plans = {}
    for warm in ("nominal", "shift", "slot"):
        q = ForceQP(0.05, 0.7, warm_start=warm)
        first = q.solve(plan.terms, plan.nominal, u, plan.omega_ref, slot="R")
        second = q.solve(plan.terms[1:], plan.nominal[1:], u, plan.omega_ref, slot="R")     # the next dt
        plans[warm] = (first, second)
        data = q._progs[n]["qp"]._slots["R"]._qp
        rows = [b.evaluator().num_constraints() for b in data._cons] + [data.m - sum(
            b.evaluator().num_constraints() for b in data._cons)]
        assert rows == [b * (n - 1) for b in ROW_BLOCKS]
    ref = ForceQP(0.05, 0.7, backend="drake")
    r1 = ref.solve(plan.terms, plan.nominal, u, plan.omega_ref)
    r2 = ref.solve(plan.terms[1:], plan.nominal[1:], u, plan.omega_ref)
    for first, second in plans.values():
        np.testing.assert_allclose(first.F, r1.F, atol=1e-6)
        np.testing.assert_allclose(second.F, r2.F, atol=1e-6)
    x, y = shifted_start(np.arange(3 * 33.0), np.arange(3 * 37.0), 3)      # horizon 4 -> 3
    assert x[0] == 12.0 and x[24] == 3 * 12 + 21 and y[0] == 7.0 and y[14] == 3 * 7 + 24 and y.size == 2 * 37
    with pytest.raises(DimensionError):
        nominal_start(np.zeros((4, 24)), np.zeros((4, 21)))


def _small_qp():
    """min 0.5 x^T Q x + b^T x s.t. A x = c, |x| <= 10 (the box inactive) over 4 variables."""
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(4, "x")
    Q = np.diag([2.0, 3.0, 4.0, 5.0]) + 0.5
    cost = prog.AddQuadraticCost(Q, np.zeros(4), x, is_convex=True)
    eq = prog.AddLinearEqualityConstraint(np.zeros((2, 4)), np.zeros(2), x)
    box = prog.AddBoundingBoxConstraint(-10.0, 10.0, x)
    return prog, x, Q, cost, eq, box


def _kkt(Q, b, A, c):
    """The equality-constrained QP's solution from its KKT system."""
    n, m = Q.shape[0], A.shape[0]
    K = np.block([[Q, A.T], [A, np.zeros((m, m))]])
    return np.linalg.solve(K, np.r_[-b, c])[:n]


def test_deferred_updates_reach_every_slot_and_the_program():
    """defer_program_writes: each slot's workspace solves the QP of the latest updates (the other
    slot's included), equal to the KKT solution; the program holds them only after sync_program;
    the update methods' time is part of the next solve's timing; the Drake backend writes at once."""
    import scipy.sparse as sp

    A1 = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 1.0]])
    A2 = np.array([[1.0, 2.0, 0.0, 0.0], [0.0, 1.0, 0.0, -1.0]])
    c1, c2 = np.array([1.0, 2.0]), np.array([-1.0, 0.5])
    b1, b2 = np.array([1.0, -1.0, 0.5, 0.0]), np.array([0.0, 2.0, -1.0, 1.0])
    pattern = sp.csc_matrix(np.ones((2, 4)))
    opts = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": 1, "max_iter": 100000}
    for backend, defer in (("workspace", True), ("workspace", False), ("drake", True)):
        prog, x, Q, cost, eq, box = _small_qp()
        qp = QpSolver(prog, x, {**opts, "defer_program_writes": defer}, backend)
        assert qp.deferred == (backend == "workspace" and defer)

        def csc(A):
            M = pattern.copy()
            M.data = A.ravel(order="F").copy()
            return M

        timings = []
        qp.update_linear_constraint(eq, csc(A1), c1, c1)
        qp.update_quadratic_cost(cost, None, b1)
        r = qp.solve("a", timings)
        np.testing.assert_allclose(r.x, _kkt(Q, b1, A1, c1), atol=1e-7)
        qp.update_linear_constraint(eq, csc(A2), c2, c2)
        r = qp.solve("b", timings)                         # a new slot: built from the synced program
        np.testing.assert_allclose(r.x, _kkt(Q, b1, A2, c2), atol=1e-7)
        qp.update_quadratic_cost(cost, None, b2)
        in_program = cost.evaluator().b().copy()
        r = qp.solve("a", timings)                         # slot a takes A2, c2 and b2
        np.testing.assert_allclose(r.x, _kkt(Q, b2, A2, c2), atol=1e-7)
        np.testing.assert_array_equal(in_program, b1 if qp.deferred else b2)
        assert timings[-1].update_ms > 0 and timings[-1].wall_ms >= timings[-1].solver_ms
        qp.sync_program()
        np.testing.assert_array_equal(eq.evaluator().GetDenseA(), A2)
        np.testing.assert_array_equal(eq.evaluator().lower_bound(), c2)
        np.testing.assert_array_equal(cost.evaluator().b(), b2)
        np.testing.assert_array_equal(cost.evaluator().Q(), Q)        # the Hessian kept
        qp.set_bounds(box, np.full(4, -10.0), np.full(4, 0.2))      # x_3 <= 0.2 active (x_3 = 0.39 before)
        r = qp.solve("b")
        e3 = np.array([[0.0, 0.0, 1.0, 0.0]])
        np.testing.assert_allclose(r.x, _kkt(Q, b2, np.r_[A2, e3], np.r_[c2, 0.2]), atol=1e-7)


def test_force_qp_program_holds_the_deferred_data():
    """ForceQP.program(n): after deferred solves the bindings hold what the workspace was given (the
    same as the path that writes them on every solve), and Drake's OsqpSolver on that program
    gives the workspace's force plan."""
    from dataclasses import replace

    from pydrake.solvers import OsqpSolver, SolverOptions

    from drake_coop.biped.force_qp import OSQP_OPTIONS

    pl, plan = _plan("workspace")
    u = np.array([0.1, 0.0])
    n = len(plan.terms)
    fast = ForceQP(0.05, 0.7)
    direct = ForceQP(0.05, 0.7, osqp_options={k: v for k, v in OSQP_OPTIONS.items() if k != "defer_program_writes"})
    for q in (fast, direct):
        q.solve(plan.terms, plan.nominal, u, plan.omega_ref, slot="R")
        q.solve(plan.terms[1:], plan.nominal[1:], u, plan.omega_ref, slot="R")
        last = q.solve(plan.terms, plan.nominal, 0.5 * u, plan.omega_ref, slot="L")
    assert fast._progs[n]["qp"].deferred and not direct._progs[n]["qp"].deferred
    pf, pd = fast.program(n), direct.program(n)
    for a, b in zip(pf.GetAllConstraints(), pd.GetAllConstraints()):
        np.testing.assert_array_equal(a.evaluator().lower_bound(), b.evaluator().lower_bound())
        np.testing.assert_array_equal(a.evaluator().upper_bound(), b.evaluator().upper_bound())
        if hasattr(a.evaluator(), "GetDenseA"):
            np.testing.assert_array_equal(a.evaluator().GetDenseA(), b.evaluator().GetDenseA())
    for a, b in zip(pf.quadratic_costs(), pd.quadratic_costs()):
        np.testing.assert_array_equal(a.evaluator().b(), b.evaluator().b())
        np.testing.assert_array_equal(a.evaluator().Q(), b.evaluator().Q())
    opts = SolverOptions()
    for k, v in (("eps_abs", 1e-9), ("eps_rel", 1e-9), ("polishing", 1), ("max_iter", 100000)):
        opts.SetOption(OsqpSolver.id(), k, v)
    res = OsqpSolver().Solve(pf, None, opts)
    assert res.is_success()
    e = fast._progs[n]
    y = e["P"] @ res.GetSolution(e["allv"])
    F = y[e["nx"]:].reshape(n - 1, 21)[:, 12:15]
    np.testing.assert_allclose(F, last.F, atol=1e-5)
    np.testing.assert_allclose(last.F, direct.solve(plan.terms, plan.nominal, 0.5 * u, plan.omega_ref, slot="L").F,
                               atol=1e-9)


def test_pattern_matrix_is_scipys_matrix_of_the_entries():
    from drake_coop.biped.force_pattern import PatternMatrix
    import scipy.sparse as sp

    rng = np.random.default_rng(3)
    flat = rng.choice(7 * 5, size=12, replace=False)
    r, c = flat % 7, flat // 7
    m = PatternMatrix(r, c, (7, 5))
    for _ in range(2):
        v = rng.standard_normal(12)
        v[0] = 0.0
        M = m.set(v)
        np.testing.assert_array_equal(M.toarray(), sp.coo_matrix((v, (r, c)), shape=(7, 5)).toarray())
        assert M.nnz == 12 and M.has_sorted_indices
    with pytest.raises(DimensionError):
        PatternMatrix([0, 0], [1, 1], (2, 2))
