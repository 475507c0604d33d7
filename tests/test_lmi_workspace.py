"""drake_coop.lmi.workspace and the conic-form split of the clarabel backend."""

import numpy as np
import pytest

from drake_coop.lmi import LmiProblem, LmiWorkspace, SolveOptions, SolveStatus, available_backends, solve
from drake_coop.lmi.clarabel_backend import conic_form, lmi_cone_rows
from drake_coop.lmi.solver import Certificate


def _usable(name):
    return any(b["name"] == name and b["available"] and b["enabled"] for b in available_backends())


def _shared(n=3):
    """min t  s.t.  t I - X >= 0 (shared); each step adds X >= C (so t* = lambda_max(C))."""
    p = LmiProblem("shared")
    X = p.symmetric(n, "X")
    t = p.scalar("t")
    p.add_lmi(t * np.eye(n) - X, ">=", name="t >= X")
    p.minimize(t)
    return p, X


def _step(p, X, C):
    """The step's LMI as a constraint over p's variables (written on a copy: p is left alone)."""
    return [p.with_lmis([]).add_lmi(X - C, ">=", name="X >= C")]


@pytest.mark.skipif(not _usable("clarabel"), reason="clarabel not installed")
def test_workspace_solves_each_step_like_a_fresh_problem_and_reads_the_shared_part_once():
    rng = np.random.default_rng(3)
    p, X = _shared()
    n_lmis = len(p.lmis)
    ws = LmiWorkspace(p)
    for _ in range(4):
        G = rng.normal(size=(3, 3))
        C = G @ G.T
        step = _step(p, X, C)
        r = ws.solve(step)
        fresh = solve(ws.step_problem(step))
        assert r.status is SolveStatus.OPTIMAL and r.backend == "clarabel"
        assert r.objective == pytest.approx(np.linalg.eigvalsh(C)[-1], rel=1e-6, abs=1e-7)
        assert r.objective == pytest.approx(fresh.objective, rel=1e-6, abs=1e-7)
        # the certificate re-checks the step's problem: shared LMIs and the step's
        names = {c.name for c in r.certificate.problem.lmis}
        assert names == {"t >= X", "X >= C"} and r.certificate.verify()
        np.testing.assert_allclose(r.values["X"], r.values["X"].T)
    assert ws.reads == 1 and len(p.lmis) == n_lmis  # the shared problem is left as it was


@pytest.mark.skipif(not _usable("drake-clarabel"), reason="Drake's Clarabel not available")
def test_workspace_hands_other_backends_to_the_full_policy():
    p, X = _shared(2)
    ws = LmiWorkspace(p)
    r = ws.solve(_step(p, X, np.diag([2.0, 0.5])), SolveOptions(backend="drake-clarabel", fallback=False))
    assert r.backend == "drake-clarabel" and r.objective == pytest.approx(2.0, rel=1e-5)
    assert ws.reads == 0


def test_lmi_cone_rows_match_what_the_program_reads_back():
    rng = np.random.default_rng(0)
    p = LmiProblem("one lmi")
    X = p.symmetric(3, "X")
    y = p.full(2, 1, "y")
    M = rng.normal(size=(3, 3))
    F = X + (M + M.T) + y[0:1, 0:1] * np.eye(3) - 2.0 * y[1:2, 0:1] * np.diag([1.0, 0.0, 3.0])
    c = p.add_lmi(F, ">=", name="F")
    form = conic_form(p.to_program().prog)
    A, b, sizes = lmi_cone_rows([(c.G.const, c.G.coef)], np.arange(p.num_vars), form.keep_cols.size)
    assert sizes == [3]
    np.testing.assert_allclose(A.toarray(), form.A.toarray(), atol=1e-14)
    np.testing.assert_allclose(b, form.b, atol=1e-14)


def test_certificate_margins_batched_equal_one_by_one():
    rng = np.random.default_rng(1)
    p = LmiProblem("margins")
    Xs = [p.symmetric(k, f"X{k}_{j}") for k in (2, 3) for j in range(3)]
    for i, X in enumerate(Xs):
        p.add_lmi(X, ">=", name=f"lmi{i}")
    x = rng.normal(size=p.num_vars)
    cert = Certificate(p, x)
    m = cert.lmi_margins()
    for c in p.lmis:
        assert m[c.name] == pytest.approx(c.min_eig(x) / c.scale(x), rel=1e-12, abs=1e-14)
    assert cert.lmi_margins() == m  # kept
    p.add_lmi(Xs[0] + 5 * np.eye(2), ">=", name="late")  # the problem grew: recomputed
    assert "late" in cert.lmi_margins()


def test_variable_value_matches_its_affine_expression():
    rng = np.random.default_rng(2)
    p = LmiProblem("vars")
    p.scalar("a")
    p.symmetric(4, "S")
    p.full(2, 3, "F")
    x = rng.normal(size=p.num_vars)
    for v in p.variables.values():
        e = v.expr.value(x)
        np.testing.assert_array_equal(np.asarray(v.value(x)), e[0, 0] if v.kind == "scalar" else e)
