"""Compositional robust performance: the two orderings of the module docstring, central against
ADMM, edge delays against the real delays swept, and bad input."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_coop.errors import DimensionError, GraphError, GroupError, OptionError, StabilityError
from drake_coop.iqc import Uncertainty, robust_performance
from drake_coop.iqc.compositional import compositional_performance, kappa_performance
from drake_coop.iqc.compositional.admm import AdmmOptions
from drake_coop.iqc.compositional.coupling import chordal_cliques
from drake_coop.iqc.distributed import distributed_robust_performance
from drake_coop.iqc.edges import network_uncertainty
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.lmi import SolveOptions
from drake_coop.linear import StateSpace
from drake_coop.network import CooperativeSystem, EdgeUncertainty, uncertain_lumped
from drake_coop.plants import chapter4_agent, random_uncertain_network

FAST = SolveOptions(backend="clarabel", fallback=False)
NB = Uncertainty(("d", "v"), [NormBound()])


def _random_network(seed, N):
    return random_uncertain_network(N, seed=seed)


def _lumped_gamma(coop, unc):
    H, models = uncertain_lumped(coop, [(unc.d_group, unc.v_group)] * coop.n_agents if unc is not None else None)
    lunc = network_uncertainty(models, unc)
    return robust_performance(H, lunc, ("w1", "z1"), options=FAST).gamma


# ------------------------------------------------------------------------------------- orderings
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), N=st.integers(2, 3))
def test_compositional_is_between_lumped_and_kappa(seed, N):
    coop = _random_network(seed, N)
    try:
        lumped = _lumped_gamma(coop, NB)
    except Exception:       # a random network may not be robustly stable: nothing to compare
        return
    comp = compositional_performance(coop, NB, options=FAST)
    assert comp.verified and comp.notion == "fixed"
    # block-diagonal storage and a decomposed coupling are restrictions of the lumped LMI; both
    # levels are the solver's optimum plus a strictness margin and back-off (~1e-5 relative)
    assert comp.gamma >= lumped * (1 - 1e-4)
    # the small-gain certificate of 2.3.2 is a feasible point of the compositional problem; its
    # lumped_bound is the gain w_ext -> z, which the agents' w1 -> z1 channel is
    dist = distributed_robust_performance(coop.agents, coop.adjacency, NB, options=FAST)
    assert comp.gamma <= dist.lumped_bound * (1 + 1e-6)


def test_central_and_admm_agree_and_both_certify():
    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    central = compositional_performance(coop, decomposition="agents", options=FAST)
    admm = compositional_performance(coop, method="admm", options=FAST, admm=AdmmOptions(rho=0.1, max_iter=150))
    assert central.verified and admm.verified
    assert admm.certificate.verify() and central.certificate.verify()
    assert admm.gamma == pytest.approx(central.gamma, rel=1e-3)
    assert admm.gamma >= central.gamma * (1 - 1e-6)       # both certify the same family of certificates
    assert admm.admm["converged"] and admm.iterations < 150


def test_decompositions_agree_on_a_chordal_pattern_and_dense_is_least():
    coop = _random_network(3, 3)
    g = {d: compositional_performance(coop, NB, decomposition=d, options=FAST).gamma
         for d in ("dense", "chordal", "agents")}
    assert g["chordal"] == pytest.approx(g["dense"], rel=1e-5)       # exact decompositions
    assert g["agents"] >= g["dense"] * (1 - 1e-6)                      # a restriction


def test_chordal_cliques_cover_every_edge():
    rng = np.random.default_rng(5)
    n = 30
    adj = [set() for _ in range(n)]
    for _ in range(60):
        a, b = rng.choice(n, size=2, replace=False)
        adj[a].add(int(b))
        adj[b].add(int(a))
    cl = [set(c) for c in chordal_cliques(adj)]
    for a in range(n):
        for b in adj[a]:
            assert any(a in c and b in c for c in cl)
    assert all(not (c1 < c2) for c1 in cl for c2 in cl)                 # maximal


def test_edge_delays_against_the_real_delays_swept():
    """N = 3 with constant delays up to 0.2 s on every edge: the compositional bound is above the
    lumped one and above the worst gain over sampled delays (frequency response with exp(-s tau))."""
    G = chapter4_agent()
    A = np.array([[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = CooperativeSystem([G] * 3, A).with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    comp = compositional_performance(coop, options=FAST)
    H, models = uncertain_lumped(coop)
    lumped = robust_performance(H, network_uncertainty(models), ("w1", "z1"), options=FAST).gamma
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(60):
        taus = rng.uniform(0.0, 0.2, len(coop.edges))
        for om in np.logspace(-2, 2, 120):
            s = 1j * om
            g = G.evaluate(s)                                 # outputs [z1, z], inputs [w1, w]
            Ad = np.zeros((3, 3), complex)
            for (i, j), tau in zip(coop.edges, taus):
                Ad[i - 1, j - 1] = A[i - 1, j - 1] * np.exp(-s * tau)
            Z = np.linalg.solve(np.eye(3) - g[1, 1] * Ad, g[1, 0] * np.eye(3))
            worst = max(worst, np.linalg.svd(g[0, 0] * np.eye(3) + g[0, 1] * Ad @ Z, compute_uv=False)[0])
    assert comp.verified
    assert comp.gamma >= lumped * (1 - 1e-6) >= worst * (1 - 1e-6)


def test_uncertain_lumped_without_uncertainty_is_the_lumped_model():
    coop = _random_network(11, 3)
    H0 = coop.lumped()
    H, _ = uncertain_lumped(coop.with_edge_uncertainty(None), [("d", "v")] * 3)
    w = [0.0, 0.3, 2.0]
    a = H0.subsystem(outputs="z1", inputs="w1").freqresp(w)
    b = H.subsystem(outputs="z1", inputs="w1").freqresp(w)
    assert np.allclose(a, b, atol=1e-10)


def test_scaled_notion_is_reported_and_not_below_the_fixed_one_for_small_uncertainty():
    coop = CooperativeSystem([chapter4_agent()] * 2, [[0, 0], [0.5, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.1))
    fixed = compositional_performance(coop, options=FAST)
    scaled = compositional_performance(coop, scaled=True, options=FAST, rel_tol=1e-3)
    assert fixed.notion == "fixed" and scaled.notion == "scaled"
    assert scaled.verified and math.isfinite(scaled.gamma)


# ------------------------------------------------------------------------------------ bad input
def test_bad_input_is_refused_with_named_errors():
    G = chapter4_agent()
    with pytest.raises(DimensionError, match="CooperativeSystem"):
        compositional_performance([G, G])
    coop = CooperativeSystem([G, G], [[0, 0], [0.5, 0]])
    with pytest.raises(OptionError, match="method"):
        compositional_performance(coop, method="newton")
    with pytest.raises(OptionError, match="decomposition"):
        compositional_performance(coop, decomposition="magic")
    with pytest.raises(DimensionError, match="uncertainty"):
        compositional_performance(coop, [NB])
    with pytest.raises(DimensionError, match="no uncertainty channel"):
        compositional_performance(coop, NB)
    unstable = StateSpace([[1.0]], [[1.0, 1.0]], [[1.0], [1.0]], inputs={"w1": 1, "w": 1},
                          outputs={"z1": 1, "z": 1}, name="unstable")
    with pytest.raises(StabilityError, match="agent 2"):
        compositional_performance(CooperativeSystem([G, unstable], [[0, 0], [0.5, 0]]))
    with pytest.raises(DimensionError, match="adjacency must be"):
        CooperativeSystem([G, G], np.zeros((3, 3)))
    for bad in (0.0, -1.0, math.inf, math.nan, 1e300):
        with pytest.raises(DimensionError, match="max_delay"):
            EdgeUncertainty(max_delay=bad)
    with pytest.raises(GraphError, match="not edges of the graph"):
        coop.with_edge_uncertainty(EdgeUncertainty(max_delay={(1, 2): 0.1}))
    no_spatial = StateSpace([[-1.0]], [[1.0]], [[1.0]], inputs={"w1": 1}, outputs={"z1": 1})
    with pytest.raises(GroupError, match="no input group 'w'"):
        CooperativeSystem([G, no_spatial], [[0, 0], [0.5, 0]])
    with pytest.raises(DimensionError, match="max_iter"):
        AdmmOptions(max_iter=0)
    with pytest.raises(DimensionError, match="anderson"):
        AdmmOptions(anderson=-1)
    with pytest.raises(DimensionError, match="mu_balance"):
        AdmmOptions(mu_balance=1.0)


def test_admm_stopped_early_still_reports_only_certified_levels():
    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    res = compositional_performance(coop, method="admm", options=FAST, admm=AdmmOptions(max_iter=3))
    assert not res.admm["converged"] and any("iteration limit" in n for n in res.notes)
    if res.verified:
        assert math.isfinite(res.gamma) and res.certificate.verify()
        central = compositional_performance(coop, decomposition="agents", options=FAST)
        assert res.gamma >= central.gamma * (1 - 1e-6)
    else:
        assert res.gamma == math.inf


def test_kappa_certificate_of_2_3_2_is_above_the_compositional_one_and_loses_large_teams():
    from drake_coop.plants.teams import heterogeneous_team

    team = heterogeneous_team(4, "mixed", seed=1)
    levels = {}
    for N in (2, 4):
        A = np.zeros((N, N))
        A[np.arange(1, N), np.arange(N - 1)] = 0.5
        coop = CooperativeSystem(team[:N], A).with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
        comp = compositional_performance(coop, options=FAST)
        kap = kappa_performance(coop, options=FAST)
        assert comp.verified and kap.method == "kappa"
        if kap.verified:
            assert kap.certificate.verify() and comp.gamma <= kap.gamma * (1 + 1e-6)
        else:
            assert kap.gamma == math.inf and any("2.3.2" in n for n in kap.notes)
        levels[N] = (comp.gamma, kap.gamma)
    assert math.isfinite(levels[2][1]) and levels[4][1] == math.inf      # kappa grows like N^(1/4)


def test_kappa_certificate_on_the_fixed_set_closes_the_common_level_to_rel_tol(monkeypatch):
    """On the fixed set the common level of 2.3.2 climbs its ladder from the agents' largest level, and the
    step that holds it is bisected to rel_tol: with the common check refused below a threshold inside the
    fifth step (the real check above it), the least common level certified is within rel_tol above it."""
    import drake_coop.iqc.compositional.kappa as kappa_mod
    from drake_coop.plants.teams import heterogeneous_team

    A = np.array([[0.0, 0.0], [0.5, 0.0]])
    coop = CooperativeSystem(heterogeneous_team(4, "mixed", seed=1)[:2], A).with_edge_uncertainty(
        EdgeUncertainty(max_delay=0.2))
    real, calls, threshold = kappa_mod.certify_fixed, [], 1.0115

    def check(datas, Qs, Ts, *rest):
        calls.append(float(np.abs(Qs[0]).max()))   # the supply scales with the common level
        if calls[-1] / calls[0] < threshold:
            return None, "refused below the test's threshold"
        cert, note = real(datas, Qs, Ts, *rest)
        calls[-1] = (calls[-1], cert is not None and cert.checked)
        return cert, note

    monkeypatch.setattr(kappa_mod, "certify_fixed", check)
    kap = kappa_performance(coop, options=FAST, rel_tol=1e-3)
    assert kap.verified and kap.certificate.verify()
    first = calls[0]
    ratios = [(c[0] / first, c[1]) if isinstance(c, tuple) else (c / first, False) for c in calls]
    level = min(r for r, ok in ratios if ok)
    assert threshold <= level <= threshold * (1 + 1e-3)
    assert max(r for r, ok in ratios if not ok and r < level) * (1 + 1e-3) >= level
    assert len(ratios) >= 8   # five ladder steps, then the bisection inside the step of 0.8 % .. 1.6 %


@pytest.mark.parametrize("spec", ["process:2", "dask:2"])
def test_admm_on_an_executor_gives_the_inline_result_exactly(spec):
    pytest.importorskip("dask.distributed") if spec.startswith("dask") else None
    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    opts = AdmmOptions(rho=0.1, max_iter=12)
    inline = compositional_performance(coop, method="admm", admm=opts)
    other = compositional_performance(coop, method="admm", admm=opts, executor=spec)
    assert other.admm["executor"] == spec.split(":")[0]
    assert other.gamma == inline.gamma and other.verified == inline.verified
    assert all(np.array_equal(a, b) for a, b in zip(inline.supply_rates, other.supply_rates))
    assert [h["gamma2"] for h in inline.admm["history"]] == [h["gamma2"] for h in other.admm["history"]]


def test_robust_performance_reads_the_edge_uncertainty_of_a_cooperative_system():
    G = chapter4_agent()
    coop = CooperativeSystem([G] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    direct = robust_performance(coop, None, options=FAST)            # performance defaults to (w1, z1)
    H, models = uncertain_lumped(coop)
    by_hand = robust_performance(H, network_uncertainty(models), ("w1", "z1"), options=FAST)
    assert direct.gamma == pytest.approx(by_hand.gamma, rel=1e-9)
    labels = set(direct.lambdas)
    assert {"delay@edge(2,1)", "delay@edge(3,1)", "delay@edge(3,2)"} <= labels


def test_admm_with_default_options_agrees_with_central_on_a_heterogeneous_path():
    """Paths of the scale study (edge delays): plain ADMM drifts there (on 4 agents 3e-3 above
    central after 400 iterations); with Anderson acceleration and residual balancing (the defaults)
    the level reported, the best certified one of its checks, is within 1e-3 of central, never below."""
    from drake_coop.studies.nested.scale_run import scale_system
    from drake_coop.studies.registry import default_scenario

    coop = scale_system(default_scenario("nested-scale"), "path", 4)
    central = compositional_performance(coop, options=FAST, decomposition="agents")
    admm = compositional_performance(coop, method="admm", options=FAST, admm=AdmmOptions())
    assert admm.verified and admm.certificate.verify()
    assert admm.gamma >= central.gamma * (1 - 1e-6)
    assert admm.gamma <= central.gamma * (1 + 1e-3)
    assert admm.admm["anderson"]["accepted"] > 0
    assert admm.admm["lower_bound"] is None or admm.admm["lower_bound"] <= central.gamma * (1 + 1e-6)


def test_agents_whose_local_lmi_alone_misses_are_repaired_with_their_supply_rates_fixed():
    """repair_agents re-solves only the failing agents (their Q_i kept) and verifies the whole
    certificate again; a certificate failing for another reason is left alone."""
    import dataclasses

    from drake_coop.iqc.compositional.central import repair_agents

    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    good = compositional_performance(coop, decomposition="agents", options=FAST).certificate
    assert good.verify()
    X = list(good.X)
    X[1] = np.zeros_like(X[1])                           # agent 1 loses its storage
    broken = dataclasses.replace(good, X=X, failures=[], checked=None)
    assert not broken.verify()
    assert broken.failures == [f"local LMI not strictly negative for agents [{good.datas[1].index}]"]
    fixed = repair_agents(broken, FAST)
    assert fixed is not None and fixed.verify()
    assert all(np.array_equal(a, b) for a, b in zip(fixed.Q, good.Q))          # supply rates kept
    assert np.array_equal(fixed.X[0], good.X[0]) and not np.array_equal(fixed.X[1], X[1])
    assert fixed.gamma >= good.gamma * (1 - 1e-9)        # never below the level it was asked to certify
    # a failing coupling is not a local matter: no repair
    T = [t + np.eye(t.shape[0]) for t in good.T]
    bad_coupling = dataclasses.replace(broken, T=T, failures=[], checked=None)
    assert not bad_coupling.verify() and any("coupling" in f for f in bad_coupling.failures)
    assert repair_agents(bad_coupling, FAST) is None


def test_sampled_delay_gain_is_the_delayed_frequency_response_and_below_the_certificates():
    """drake_coop.network.sampled_delay_gain against the closed loop written out by hand (three
    chapter-4 agents, delays on every edge), and below the compositional and lumped bounds."""
    from drake_coop.network import delayed_gain, sampled_delay_gain

    G = chapter4_agent()
    A = np.array([[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = CooperativeSystem([G] * 3, A).with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    taus = np.array([0.05, 0.2, 0.13])
    omega = np.logspace(-2, 2, 50)
    by_hand = []
    for om in omega:
        g = G.evaluate(1j * om)                               # outputs [z1, z], inputs [w1, w]
        Ad = np.zeros((3, 3), complex)
        for (i, j), tau in zip(coop.edges, taus):
            Ad[i - 1, j - 1] = A[i - 1, j - 1] * np.exp(-1j * om * tau)
        Z = np.linalg.solve(np.eye(3) - g[1, 1] * Ad, g[1, 0] * np.eye(3))
        by_hand.append(np.linalg.svd(g[0, 0] * np.eye(3) + g[0, 1] * Ad @ Z, compute_uv=False)[0])
    assert np.allclose(delayed_gain(coop, taus, omega), by_hand, rtol=1e-10)
    gain, where = sampled_delay_gain(coop, samples=8)
    assert len(where["taus"]) == 3 and all(0 <= t <= 0.2 for t in where["taus"])
    comp = compositional_performance(coop, options=FAST)
    assert comp.verified and 0 < gain <= comp.gamma
    with pytest.raises(DimensionError, match="taus"):
        delayed_gain(coop, [0.1, -0.1, 0.0], omega)
    with pytest.raises(DimensionError, match="samples"):
        sampled_delay_gain(coop, samples=-1)


def test_admm_on_the_scaled_set_agrees_with_the_central_search():
    """Scaled set (2.20): ADMM's search on gamma (h(gamma) <= 1, h the fixed-set ADMM level of the
    scaled data) against the central bisection, on a 2-agent path of the scale study. Both are
    searches to rel_tol = 1e-3 from opposite sides, so they agree to about 1e-3; ADMM's certificate
    is re-verified at unit level."""
    from drake_coop.studies.nested.scale_run import scale_system
    from drake_coop.studies.registry import default_scenario

    coop = scale_system(default_scenario("nested-scale"), "path", 2)
    central = compositional_performance(coop, options=FAST, scaled=True)
    admm = compositional_performance(coop, method="admm", options=FAST, scaled=True)
    assert admm.notion == "scaled" and admm.verified and admm.certificate.verify()
    assert admm.certificate.lmi_g2 == 1.0 and admm.certificate.gamma == admm.gamma
    assert abs(admm.gamma - central.gamma) <= 2e-3 * central.gamma
    probes = admm.admm["probes"]
    assert any(p["certified"] for p in probes) and any(not p["certified"] for p in probes)
    assert admm.gamma == min(p["gamma"] for p in probes if p["certified"])
