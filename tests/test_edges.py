"""drake_coop.edges: lumped nominal edge-weight synthesis (Algorithm 1)."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from drake_coop.edges import synthesize_nominal
from drake_coop.errors import StabilityError
from drake_coop.graphs import ParametricAdjacency
from drake_coop.linear import hinf_norm
from drake_coop.network import CooperativeSystem
from drake_coop.plants import chapter3_adjacency, chapter3_system, chapter4_agent


@pytest.fixture(scope="module")
def nominal():
    return synthesize_nominal(chapter3_system(0.3), chapter3_adjacency(), [0.3])


def true_gamma(a):
    H = chapter3_system(a).lumped()
    return hinf_norm(H["z1", "w1"])


def test_nominal_lands_on_the_true_norm_minimum(nominal):
    grid = np.linspace(0.0, 1.0, 201)
    vals = np.array([true_gamma(a) for a in grid])
    k = int(np.argmin(vals))
    ref = minimize_scalar(true_gamma, bounds=(grid[max(k - 1, 0)], grid[min(k + 1, 200)]), method="bounded",
                          options={"xatol": 1e-8})
    a_fin = float(nominal.theta[0])
    assert abs(a_fin - ref.x) <= 0.01
    assert nominal.gamma == pytest.approx(ref.fun, rel=5e-3)
    # certified: never below the true norm of the synthesized adjacency
    assert nominal.gamma >= nominal.true_norm * (1 - 1e-9)
    assert nominal.true_norm == pytest.approx(true_gamma(a_fin), rel=1e-9)
    # the start is the bounded-real optimum at a0 = 0.3 (Optimization 1)
    assert nominal.gamma_initial == pytest.approx(true_gamma(0.3), rel=1e-4)


def test_iterates_feasible_and_monotone(nominal):
    g = [it["gamma"] for it in nominal.iterations]
    assert all(b <= a * (1 + 1e-7) for a, b in zip(g, g[1:]))
    assert all(it["bmi_max_eig"] <= 1e-7 for it in nominal.iterations)
    assert nominal.converged and len(g) >= 2


def test_topology_fixed_and_weights_nonnegative():
    """Six agents (4.46) on a directed cycle with one free weight per edge: zeros stay zero."""
    N = 4
    agents = [chapter4_agent() for _ in range(N)]
    A0 = np.zeros((N, N))
    terms = []
    for i in range(N):
        Ak = np.zeros((N, N))
        Ak[(i + 1) % N, i] = 1.0
        terms.append(Ak)
    param = ParametricAdjacency(A0, terms, lower=[0.0] * N, upper=[1.0] * N)
    coop = CooperativeSystem(agents, param.at([0.5] * N))
    res = synthesize_nominal(coop, param, [0.5] * N, max_iter=30)
    mask = param.topology()
    assert np.all(res.adjacency[~mask] == 0.0)
    assert np.all(res.adjacency >= 0.0)
    assert res.gamma <= res.gamma_initial + 1e-9
    assert res.gamma >= res.true_norm * (1 - 1e-9)


def test_unstable_start_is_refused():
    param = chapter3_adjacency()
    coop = chapter3_system(0.3)
    # scale the agents' coupling until the lumped system at a = 0.3 is unstable
    big = ParametricAdjacency(20 * param.A0, [20 * t for t in param.terms], lower=[0.0], upper=[1.0])
    with pytest.raises(StabilityError, match="not stable"):
        synthesize_nominal(coop, big, [0.3])


# ------------------------------------------------------------------ robust (Algorithm 2)
@pytest.fixture(scope="module")
def robust():
    from drake_coop.edges import synthesize_robust
    from drake_coop.iqc import NormBound, Uncertainty, ZamesFalb
    from drake_coop.network import add_uncertainty_channel
    from drake_coop.plants import chapter3_agents

    agents = [add_uncertainty_channel(G, Bd=G.B[:, G.input_slice("w1")]) for G in chapter3_agents()]
    param = chapter3_adjacency()
    coop = CooperativeSystem(agents, param.at([0.3]))
    unc = Uncertainty(("d", "v"), [NormBound(), ZamesFalb()])
    with pytest.warns(RuntimeWarning, match="round budget of 3"):  # 3 rounds do not reach rounds_tol
        res = synthesize_robust(coop, param, [0.3], unc, rounds=3, max_iter=6)
    assert not res.converged and "round budget" in res.stopped
    return coop, unc, res


def test_robust_gamma_at_least_nominal_and_certified(robust):
    from drake_coop.iqc import robust_performance

    coop, unc, res = robust
    assert res.gamma >= res.nominal_norm
    assert res.gamma <= res.gamma_initial
    # independent re-analysis of the final adjacency gives the same certified gamma
    again = robust_performance(coop.with_adjacency(res.adjacency), unc, ("w1", "z1"))
    assert again.certificate.verify()
    assert again.gamma == pytest.approx(res.gamma, rel=1e-4)


def test_robust_iterates_feasible_and_monotone(robust):
    _, _, res = robust
    g = [it["gamma"] for it in res.iterations]
    assert all(b <= a * (1 + 1e-7) for a, b in zip(g, g[1:]))
    assert all(it["bmi_max_eig"] <= 1e-7 for it in res.iterations)
    finals = [r["gamma_final"] for r in res.rounds]
    assert all(b <= a * (1 + 1e-6) for a, b in zip(finals, finals[1:]))


def test_fixed_lambda_gamma_bounds_the_optimized_one(robust):
    from drake_coop.edges import robust_gamma_fixed_lambda
    from drake_coop.iqc import robust_performance

    coop, unc, res = robust
    lam = [res.lambdas[k] for k in res.lambdas]
    fixed = robust_gamma_fixed_lambda(coop, res.adjacency, unc, lam)
    free = robust_performance(coop.with_adjacency(res.adjacency), unc, ("w1", "z1")).gamma
    assert fixed >= free * (1 - 1e-5)


# ------------------------------------------------------------------ issue 16 item 8, issue 18 items 3, 7, 10
def _integrator_cycle(N=4):
    """Agents dx = -x + w + w1, z = z1 = x on a unit directed cycle: the consensus mode sits at ~1e-16."""
    from drake_coop.graphs import directed_cycle
    from drake_coop.linear import StateSpace

    G = [StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], np.zeros((2, 2)), inputs={"w1": 1, "w": 1},
                    outputs={"z1": 1, "z": 1}) for _ in range(N)]
    A = directed_cycle(N).adjacency
    return CooperativeSystem(G, A), A


def test_marginal_start_raises_a_named_error():
    from drake_coop.edges import synthesize_distributed, synthesize_robust
    from drake_coop.iqc import NormBound, Uncertainty

    coop, A = _integrator_cycle()
    param = ParametricAdjacency.from_edges([(int(j), int(i)) for i, j in np.argwhere(A > 0)], 4)
    th = param.theta_of(A)
    with pytest.raises(StabilityError, match="marginally stable"):
        synthesize_nominal(coop, param, th)
    with pytest.raises(StabilityError, match="marginally stable"):
        synthesize_distributed(coop)
    with pytest.raises(StabilityError, match="marginally stable"):
        synthesize_robust(coop, param, th, Uncertainty(("d", "v"), [NormBound()]))


def test_nominal_row_sums_kept_and_gamma_certified():
    """Algorithm 1 over free weights on a sparse digraph with keep_row_sums, and over the row-sum-
    preserving parametrization: row sums stay, the reported gamma is backed off and verified."""
    from drake_coop.edges.nominal import bounded_real_schur, lumped_blocks
    from drake_coop.graphs import random_in_degree

    N = 4
    U = random_in_degree(N, 2, 3, weight_range=(0.2, 1.0)).adjacency
    U = U / U.sum(axis=1, keepdims=True)
    edges = [(int(j), int(i)) for i, j in np.argwhere(U > 0)]
    coop = CooperativeSystem([chapter4_agent() for _ in range(N)], U)
    for param, keep in ((ParametricAdjacency.from_edges(edges, N), True),
                        (ParametricAdjacency.from_edges(edges, N, keep_row_sums=True), False)):
        res = synthesize_nominal(coop, param, param.theta_of(U), keep_row_sums=keep, max_iter=8)
        np.testing.assert_allclose(res.adjacency.sum(axis=1), 1.0, atol=1e-7)
        assert np.all(res.adjacency[U == 0] == 0)
        assert res.gamma >= res.gamma_solver and res.backoff > 0
        assert res.gamma >= res.true_norm and res.gamma_initial >= res.true_norm_initial
        M = bounded_real_schur(lumped_blocks(coop), res.adjacency, res.X, res.gamma)
        assert np.linalg.eigvalsh(0.5 * (M + M.T))[-1] < 0 or res.stopped


def test_robust_budget_stop_and_dead_channel():
    """A leader without in-edges carries no edge uncertainty: its channel is dropped (no lambda runs
    off); a time budget ends the run with converged False, the reason, and a warning."""
    from drake_coop.edges import synthesize_robust
    from drake_coop.iqc import NormBound, Uncertainty
    from drake_coop.network import add_uncertainty_channel
    from drake_coop.plants import chapter3_agents

    agents = [add_uncertainty_channel(G, Bd=0.2 * G.B[:, G.input_slice("w")]) for G in chapter3_agents()]
    param = ParametricAdjacency.from_edges([(0, 1), (1, 2), (0, 2)], 3, keep_row_sums=True)
    coop = CooperativeSystem(agents, param.at([0.5]))
    with pytest.warns(RuntimeWarning, match="time budget"):
        res = synthesize_robust(coop, param, [0.5], Uncertainty(("d", "v"), [NormBound()]), rounds=5,
                                max_iter=2, time_budget_s=1e-9)
    assert not res.converged and "time budget" in res.stopped and len(res.rounds) == 1
    assert res.dropped_channels == [1]
    assert len(res.lambdas) == 2 and max(res.lambdas.values()) < 1e3
    np.testing.assert_allclose(res.adjacency.sum(axis=1), [0.0, 1.0, 1.0], atol=1e-9)
