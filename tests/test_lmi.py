"""drake_coop.lmi: affine algebra, backends, certificates, bisection, hinf_bound."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drake_coop.errors import DimensionError, InfeasibleError, StabilityError
from drake_coop.linear import StateSpace, hinf_norm
from drake_coop.lmi import (LmiProblem, SolveOptions, SolveStatus, available_backends, bisect, bmat, he,
                            hinf_bound, sym_bmat)
import importlib
solve_mod = importlib.import_module("drake_coop.lmi.solver")


def random_stable(rng, n, m, p):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.1 + rng.random()) * np.eye(n)
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), 0.3 * rng.standard_normal((p, m)))


def usable(name):
    return any(b["name"] == name and b["available"] and b["enabled"] for b in available_backends())


# ------------------------------------------------------------------ affine algebra
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 5), m=st.integers(1, 4))
def test_affine_matches_numeric_algebra(seed, n, m):
    rng = np.random.default_rng(seed)
    prob = LmiProblem()
    X = prob.symmetric(n, "X")
    Y = prob.full(n, m, "Y")
    s = prob.scalar("s")
    A, B, C = rng.standard_normal((n, n)), rng.standard_normal((n, m)), rng.standard_normal((m, m))
    expr = sym_bmat([[he(X @ A) + 2.0 * X, X @ B + Y], [None, C.T @ C - s * np.eye(m)]])
    x = rng.standard_normal(prob.num_vars)
    Xv, Yv, sv = X.value(x), Y.value(x), float(s.value(x)[0, 0])
    ref = np.block([[A.T @ Xv + Xv @ A + 2 * Xv, Xv @ B + Yv], [(Xv @ B + Yv).T, C.T @ C - sv * np.eye(m)]])
    assert np.allclose(Xv, Xv.T)
    assert np.allclose(expr.value(x), ref)
    assert np.allclose((B.T @ X).value(x), B.T @ Xv)
    assert np.allclose(Y.T.value(x), Yv.T)
    assert np.allclose(expr[:n, n:].value(x), ref[:n, n:])
    assert np.allclose(bmat([[X, None], [None, 0 * np.eye(1)]]).value(x)[:n, :n], Xv)


# ------------------------------------------------------------------ backends / certificates
@pytest.mark.parametrize("backend", ["clarabel", "drake-clarabel", "csdp", "scs"])
def test_backends_agree_on_bounded_real(backend):
    if not usable(backend):
        pytest.skip(f"{backend} not available here")
    G = random_stable(np.random.default_rng(11), 12, 2, 2)  # 14x14 LMI: the slack path
    r = hinf_bound(G, options=SolveOptions(backend=backend, fallback=False))
    assert r.lmi.backend == backend and r.lmi.status is SolveStatus.OPTIMAL
    h = hinf_norm(G)
    assert r.gamma >= h  # a certified bound is never below the true norm
    assert r.gamma == pytest.approx(h, rel=1e-4)
    assert r.certificate.verify()


def test_clarabel_without_iterative_refinement(monkeypatch):
    """``refine=False`` reaches clarabel's settings, and the bounded-real LMI solved so keeps its
    level and a certificate that verifies; the default keeps the refinement."""
    clarabel = pytest.importorskip("clarabel")
    seen = []
    Real = clarabel.DefaultSolver

    def spy(P, q, A, b, cones, settings):
        seen.append(bool(settings.iterative_refinement_enable))
        return Real(P, q, A, b, cones, settings)

    monkeypatch.setattr(clarabel, "DefaultSolver", spy)
    G = random_stable(np.random.default_rng(11), 12, 2, 2)
    r = hinf_bound(G, options=SolveOptions(backend="clarabel", fallback=False, refine=False))
    r_ref = hinf_bound(G, options=SolveOptions(backend="clarabel", fallback=False))
    assert seen == [False, True]
    assert r.certificate.verify() and r.gamma >= hinf_norm(G)
    assert r.gamma == pytest.approx(r_ref.gamma, rel=1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 8), m=st.integers(1, 3), p=st.integers(1, 3))
def test_hinf_bound_agrees_with_hamiltonian(seed, n, m, p):
    G = random_stable(np.random.default_rng(seed), n, m, p)
    r = hinf_bound(G)
    h = hinf_norm(G)
    assert r.gamma >= h * (1 - 1e-12)
    assert r.gamma == pytest.approx(h, rel=1e-4)
    # independent re-check of the certificate: LMI strictly negative at the certified gamma
    assert r.certificate.max_eig() < 0 and r.certificate.min_eig_X() > 0
    assert r.lmi.build_s >= 0 and r.lmi.solve_s >= 0


def test_hinf_bound_rejects_unstable_and_names_it():
    G = StateSpace([[0.5]], [[1.0]], [[1.0]], name="agent 2")
    with pytest.raises(StabilityError, match="agent 2"):
        hinf_bound(G)


def test_hinf_bound_on_named_channel():
    G = StateSpace(-np.eye(2), np.eye(2), np.eye(2), inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    r = hinf_bound(G, outputs="z1", inputs="w1")
    assert r.gamma == pytest.approx(1.0, rel=1e-4)


def test_infeasible_lmi_raises_with_status():
    prob = LmiProblem("contradiction")
    x = prob.scalar("x")
    prob.add_lmi(x * np.eye(2), ">=", margin=1.0)   # x >= 1
    prob.add_lmi(x * np.eye(2), "<=", margin=1.0)   # x <= -1
    with pytest.raises(InfeasibleError) as info:
        prob.solve()
    assert info.value.status in (SolveStatus.INFEASIBLE, SolveStatus.FAILED, SolveStatus.UNVERIFIED)


def test_result_never_feasible_when_certificate_fails(monkeypatch):
    prob = LmiProblem("tiny")
    x = prob.scalar("x")
    prob.add_lmi(x * np.eye(1), ">=", margin=1.0)
    prob.minimize(x)

    def lying_backend(name, problem, data, options):
        return np.array([-5.0]), "ok", "Solved", 1, 0.0, {}   # claims success, violates x >= 1

    monkeypatch.setattr(solve_mod, "_run_backend", lying_backend)
    with pytest.raises(InfeasibleError) as info:
        prob.solve()
    assert info.value.status is SolveStatus.UNVERIFIED
    assert not info.value.result.feasible and not info.value.result.certificate.verify()


def test_auto_falls_back_when_first_backend_fails(monkeypatch):
    prob = LmiProblem("fallback")
    x = prob.scalar("x")
    prob.add_lmi(x * np.eye(1), ">=", margin=1.0)
    prob.minimize(x)
    real = solve_mod._run_backend

    def first_fails(name, problem, data, options):
        if name == "clarabel":
            return np.array([0.0]), "failed", "NumericalError", 0, 0.0, {}
        return real(name, problem, data, options)

    monkeypatch.setattr(solve_mod, "_run_backend", first_fails)
    res = prob.solve()
    assert res.feasible and res.backend != "clarabel"
    assert res.attempts[0]["backend"] == "clarabel" and res.attempts[0]["status"] == "failed"
    assert res.values["x"] == pytest.approx(1.0, abs=1e-6)


def test_bisection_on_bounded_real_feasibility():
    G = random_stable(np.random.default_rng(2), 4, 1, 1)
    h = hinf_norm(G)

    def feasible(gamma):
        prob = LmiProblem("feas")
        X = prob.symmetric(4, "X")
        F = sym_bmat([[he(X @ G.A) + G.C.T @ G.C, X @ G.B + G.C.T @ G.D], [None, G.D.T @ G.D - gamma**2 * np.eye(1)]])
        prob.add_lmi(F, "<=", margin=1e-9)
        try:
            res = prob.solve()
        except InfeasibleError:
            return None
        # a level counts as certified only when its LMI holds strictly at the solution
        return res if res.certificate.verify(strict=True) else None

    out = bisect(feasible, 0.0, 2 * h + 1, rel_tol=1e-5)
    assert out.upper >= h * (1 - 1e-6)
    assert out.upper == pytest.approx(h, rel=1e-3)
    assert out.witness.feasible and any(not f for _, f in out.history)


def test_constant_lmis_are_checked_not_sent():
    """An LMI whose variables were all eliminated is checked numerically: kept out of the
    program when it holds (the certificate still re-checks it), InfeasibleError when it does not."""
    prob = LmiProblem("constant ok")
    g = prob.scalar("g")
    prob.add_lmi(0.0 * g * np.eye(2) + np.eye(2), ">=")
    prob.add_lmi(g * np.eye(1), ">=", margin=1.0)
    prob.minimize(g)
    res = prob.solve()
    assert res.values["g"] == pytest.approx(1.0, abs=1e-6) and res.certificate.verify()
    bad = LmiProblem("constant violated")
    h = bad.scalar("h")
    bad.add_lmi(0.0 * h * np.eye(1) - np.eye(1), ">=", name="impossible")
    bad.minimize(h)
    with pytest.raises(InfeasibleError, match="impossible"):
        bad.solve()


@pytest.mark.parametrize("fallback", [True, False])
def test_clarabel_numerical_error_is_retried_without_dynamic_regularization(monkeypatch, fallback):
    """A NumericalError from clarabel is retried once with its dynamic regularization off, only when
    the caller accepts fallbacks (a bisection probe with fallback=False gets the failure at once)."""
    clarabel = pytest.importorskip("clarabel")
    prob = LmiProblem("retry")
    x = prob.scalar("x")
    prob.add_lmi(x * np.eye(2), ">=", margin=1.0)
    prob.minimize(x)
    seen = []
    Real = clarabel.DefaultSolver

    class FirstFails:
        def __init__(self, P, q, A, b, cones, settings):
            seen.append(bool(settings.dynamic_regularization_enable))
            self._real = Real(P, q, A, b, cones, settings)

        def solve(self):
            sol = self._real.solve()
            if len(seen) == 1:
                class Failed:
                    status, x, iterations, obj_val = "NumericalError", sol.x, 1, None
                return Failed()
            return sol

    monkeypatch.setattr(clarabel, "DefaultSolver", FirstFails)
    opts = SolveOptions(backend="clarabel", fallback=fallback)
    if fallback:
        res = prob.solve(opts)
        assert seen == [True, False] and res.backend == "clarabel"
        assert res.values["x"] == pytest.approx(1.0, abs=1e-6)
    else:
        with pytest.raises(InfeasibleError):
            prob.solve(opts)
        assert seen == [True]


@pytest.mark.parametrize("a, b, start", [(1.0, 2.0, 0.5), (3.0, 0.1, 50.0), (0.2, 5.0, 3.0)])
def test_secant_level_search_finds_the_fixed_point(a, b, start):
    """g(s) = a + b / s is nonincreasing; the least certified level solves g(s) = s. The search
    brackets it, certifies only levels with g(s) < s and needs far fewer probes than bisection."""
    from drake_coop.lmi import secant_level_search

    root = 0.5 * (a + math.sqrt(a * a + 4 * b))
    calls = []

    def probe(s):
        calls.append(s)
        g = a + b / s
        return g, ("certificate", s) if g < s else None

    out = secant_level_search(probe, 0.0, start, rel_tol=1e-6)
    assert out.witness == ("certificate", out.upper)
    assert out.upper >= root and out.lower <= root
    assert out.upper == pytest.approx(root, rel=1e-6)
    assert len(calls) <= 12


def test_secant_level_search_raises_when_nothing_is_certified():
    from drake_coop.lmi import secant_level_search

    with pytest.raises(InfeasibleError):
        secant_level_search(lambda s: (math.inf, None), 0.0, 1.0, expand=5)
    with pytest.raises(DimensionError):
        secant_level_search(lambda s: (1.0, None), 0.0, 0.0)


@pytest.mark.parametrize("f, start", [(lambda s: s - 2.0, 3.0), (lambda s: s - 2.0, 1.0),
                                      (lambda s: math.tanh(5.0 * (s - 2.0)), 0.3),
                                      (lambda s: (s - 2.0) ** 3 + 0.01 * (s - 2.0), 10.0),
                                      (lambda s: 1.0 - 4.0 / s ** 2, 50.0)])
def test_margin_level_search_finds_the_root_of_the_margin(f, start):
    """A nondecreasing margin t(s) with its root at 2: the least certified level is within rel_tol
    above it, every probe below it is refused, and a near-linear margin takes a few probes where
    bisection from the same bracket would take log2(width / rel_tol)."""
    from drake_coop.lmi import margin_level_search

    calls = []

    def probe(s):
        calls.append(s)
        t = f(s)
        return t, ("certificate", s) if t >= 0 else None

    out = margin_level_search(probe, 0.1, start, rel_tol=1e-4)
    assert out.witness == ("certificate", out.upper)
    assert 2.0 <= out.upper <= 2.0 * (1 + 1e-4) and out.lower <= 2.0
    assert all((s >= 2.0) == ok for s, ok in out.history)
    assert len(calls) <= (6 if f(3.0) == 1.0 else 30)


def test_margin_level_search_failed_probes_and_errors():
    """A failed probe (NaN) is refused, which can only raise the result; no feasible level raises."""
    from drake_coop.lmi import margin_level_search

    def probe(s):
        if 1.9 < s < 2.3:
            return math.nan, None
        return s - 2.0, (s if s >= 2.0 else None)

    out = margin_level_search(probe, 0.0, 1.0, rel_tol=1e-3)
    assert 2.3 <= out.upper <= 2.3 * (1 + 1e-3) + 1e-12
    with pytest.raises(InfeasibleError):
        margin_level_search(lambda s: (-1.0, None), 0.0, 1.0, expand=3)
    with pytest.raises(DimensionError):
        margin_level_search(lambda s: (1.0, s), 1.0, 0.5)


@pytest.mark.parametrize("point, accepted", [(2.0, True), (0.5, False)])
def test_accept_verified_takes_a_stopped_solver_point_only_when_it_verifies(monkeypatch, point, accepted):
    """A solver stop short of convergence ("InsufficientProgress") gives a FEASIBLE result with
    accept_verified when its point satisfies every constraint, and is a failure otherwise (or
    without the option)."""
    from drake_coop.lmi import SolveStatus
    import drake_coop.lmi.solver as solver_mod

    prob = LmiProblem("stopped")
    x = prob.scalar("x")
    prob.add_lmi(x * np.eye(2), ">=", margin=1.0)
    prob.minimize(x)

    def stopped(name, problem, data, options):
        return np.array([point]), "failed", "InsufficientProgress", 7, 0.0, {}

    monkeypatch.setattr(solver_mod, "_run_backend", stopped)
    opts = SolveOptions(backend="clarabel", fallback=False, accept_verified=True)
    if accepted:
        res = prob.solve(opts)
        assert res.status is SolveStatus.FEASIBLE and res.feasible and res.values["x"] == pytest.approx(point)
    else:
        with pytest.raises(InfeasibleError):
            prob.solve(opts)
    with pytest.raises(InfeasibleError):
        prob.solve(SolveOptions(backend="clarabel", fallback=False))


def test_feasibility_level_search_failures_retried_or_refused():
    """A solver failure (NaN) is retried a hair above by default; with ``retry_failures=False`` it
    counts as a refusal at once. Either way the result is a certified level (>= the least one)."""
    import math

    from drake_coop.lmi import feasibility_level_search

    def make(fail_below):
        calls = []

        def probe(g):
            calls.append(g)
            if g >= 0.7:
                return 1.0, ("cert", g)
            return (math.nan if g >= fail_below else -1.0), None
        return probe, calls

    probe, calls = make(0.5)      # failures in [0.5, 0.7), refusals below
    out = feasibility_level_search(probe, 1.0, 1e-3)
    assert 0.7 <= out[1] <= 0.7 * (1 + 1e-3)
    nan_levels = [g for g in calls if 0.5 <= g < 0.7]
    assert any(math.isclose(b, a * (1 + 0.25e-3)) for a, b in zip(nan_levels, nan_levels[1:]))   # retried
    probe2, calls2 = make(0.5)
    out2 = feasibility_level_search(probe2, 1.0, 1e-3, retry_failures=False)
    assert 0.7 <= out2[1] <= 0.7 * (1 + 1e-3)
    assert len(calls2) < len(calls)
    assert not any(math.isclose(b, a * (1 + 0.25e-3)) for a, b in zip(calls2, calls2[1:]))


@pytest.mark.parametrize("threshold", [1.0, 1.0005, 1.013, 1.2, 2.0])
def test_ladder_level_is_the_first_certified_step_closed_to_the_resolution(threshold):
    """ladder_level: the first step of the ladder at or above the test's threshold; with a resolution
    the step is bisected until a refused level lies within it below the level returned; every level
    tried is listed, in order, with its verdict; nothing certified gives None."""
    from drake_coop.errors import DimensionError
    from drake_coop.lmi import ladder_level

    levels = [1.0 + (1e-6 if k == 0 else 1e-3 * 2 ** (k - 1)) for k in range(9)]

    def certify(g):
        return ("cert", g) if g >= threshold else None

    level, res, tried = ladder_level(certify, levels)
    first = next((g for g in levels if g >= threshold), None)
    assert level == first and (res is None) == (first is None)
    assert [g for g, _ in tried] == levels[:levels.index(first) + 1 if first else None]
    level, res, tried = ladder_level(certify, levels, 1e-3)
    if first is None:
        assert level is None and res is None and all(not ok for _, ok in tried)
        return
    assert res == ("cert", level) and threshold <= level <= first
    assert all(ok == (g >= threshold) for g, ok in tried)
    refused_below = [g for g, ok in tried if not ok and g < level]
    if first == levels[0]:
        assert len(tried) == 1
    else:
        assert level <= max(refused_below) * (1 + 1e-3)
    with pytest.raises(DimensionError):
        ladder_level(certify, levels, 1.5)
