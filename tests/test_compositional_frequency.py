"""The compositional certificate with its local conditions in the frequency domain (local="kyp"),
and the nominal stability check by strongly connected components."""

import numpy as np
import pytest

from drake_coop.errors import OptionError
from drake_coop.iqc import Uncertainty, robust_performance
from drake_coop.iqc.compositional import NominalNetwork, compositional_performance
from drake_coop.iqc.edges import network_uncertainty
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.linear import StateSpace
from drake_coop.lmi import SolveOptions
from drake_coop.network import CooperativeSystem, EdgeUncertainty, add_uncertainty_channel, uncertain_lumped
from drake_coop.plants import chapter4_agent

FAST = SolveOptions(backend="clarabel", fallback=False)
NB = Uncertainty(("d", "v"), [NormBound()])


def _agent(rng, k, n=3):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5 + rng.uniform()) * np.eye(n)
    b, c = rng.standard_normal((n, 1)), rng.standard_normal((1, n))
    G = StateSpace(A, np.hstack([b, b]), np.vstack([c, c]), inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1},
                   name=f"a{k}")
    return add_uncertainty_channel(G, Bd=0.3 * rng.standard_normal((n, 1)), Dd={"z": [[0.1]], "z1": [[0.1]]})


def _network(seed, N):
    rng = np.random.default_rng(seed)
    A = np.zeros((N, N))
    for i in range(N):
        for j in range(N):
            if i != j and rng.uniform() < 0.6:
                A[i, j] = rng.uniform(0.05, 0.3)
    return CooperativeSystem([_agent(rng, k) for k in range(N)], A)


def _lumped_gamma(coop, unc):
    H, models = uncertain_lumped(coop, [(unc.d_group, unc.v_group)] * coop.n_agents)
    return robust_performance(H, network_uncertainty(models, unc), ("w1", "z1"), options=FAST).gamma


@pytest.mark.parametrize("seed", [1, 4, 7])
def test_frequency_domain_local_conditions_match_the_lmis_and_stay_above_lumped(seed):
    coop = _network(seed, 3)
    try:
        lumped = _lumped_gamma(coop, NB)
    except Exception:       # not robustly stable: nothing to compare (the seeds are chosen where it is)
        pytest.skip("network not robustly stable")
    kyp = compositional_performance(coop, NB, options=FAST, local="kyp")
    lmi = compositional_performance(coop, NB, options=FAST, local="lmi")
    assert kyp.verified and kyp.certificate.verify()
    assert any("frequency domain" in n for n in kyp.notes)
    # with storage of any sign the KYP lemma makes both the same problem: equal up to the grid
    # margins (1e-6 of each LMI's scale) and the back-off
    assert kyp.gamma == pytest.approx(lmi.gamma, rel=2e-3)
    assert kyp.gamma >= lumped * (1 - 1e-4)
    # every storage came from a Riccati equation and satisfies its local LMI strictly
    assert np.all(kyp.certificate.local_margins() > 0)


def test_frequency_domain_scaled_set_with_edge_delays():
    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    kyp = compositional_performance(coop, scaled=True, options=FAST, local="kyp")
    lmi = compositional_performance(coop, scaled=True, options=FAST, local="lmi")
    assert kyp.verified and lmi.verified and kyp.notion == "scaled"
    # two bisections to rel_tol 1e-3 over the same quasi-convex family
    assert kyp.gamma == pytest.approx(lmi.gamma, rel=5e-3)


def test_unknown_local_is_refused():
    coop = _network(1, 2)
    with pytest.raises(OptionError, match="local"):
        compositional_performance(coop, NB, options=FAST, local="riccati")


def _random_nominal(seed, N, gain):
    rng = np.random.default_rng(seed)
    As, Bs, Cs, Ds, nbs = [], [], [], [], []
    for i in range(N):
        nb = tuple(sorted(set(int(j) + 1 for j in rng.choice(N, size=rng.integers(0, 3)) if j != i)))
        n = int(rng.integers(1, 4))
        A = rng.standard_normal((n, n))
        As.append(A - (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n))
        Bs.append(gain * rng.standard_normal((n, len(nb))))
        Cs.append(rng.standard_normal((1, n)))
        Ds.append(0.1 * rng.standard_normal((1, len(nb))))
        nbs.append(nb)
    return NominalNetwork(As, Bs, Cs, Ds, nbs, 1)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("gain", [0.2, 3.0])
def test_stability_by_components_is_the_stability_of_the_whole_interconnection(seed, gain):
    net = _random_nominal(seed, 9, gain)
    comps = net.components()
    assert sorted(np.concatenate(comps).tolist()) == list(range(9))
    whole = bool(np.all(np.linalg.eigvals(net.lumped_A()).real < 0))
    assert net.is_stable() == whole
    # the spectra agree: the union of the components' eigenvalues is the whole one's
    def ordered(ev):
        return ev[np.lexsort((np.round(ev.imag, 6), np.round(ev.real, 6)))]

    ev = ordered(np.concatenate([np.linalg.eigvals(net.lumped_A(c)) for c in comps]))
    assert np.allclose(ev, ordered(np.linalg.eigvals(net.lumped_A())), atol=1e-6)


def test_a_directed_path_has_one_agent_per_component():
    net = _random_nominal(0, 1, 1.0)
    N = 6
    path = NominalNetwork([net.A[0]] * N, [np.zeros((net.A[0].shape[0], 0))] + [np.ones((net.A[0].shape[0], 1))] * (N - 1),
                          [net.C[0]] * N, [np.zeros((1, 0))] + [np.zeros((1, 1))] * (N - 1),
                          [()] + [(i,) for i in range(1, N)], 1)
    assert [c.tolist() for c in sorted(path.components(), key=lambda c: c[0])] == [[i] for i in range(N)]
    assert path.largest_component_states() == net.A[0].shape[0]


def test_kappa_certificate_by_feasibility_probes_agrees_in_both_domains_and_bounds_the_compositional_one():
    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.1))
    from drake_coop.iqc.compositional import kappa_performance

    k_lmi = kappa_performance(coop, scaled=True, options=FAST, local="lmi")
    k_kyp = kappa_performance(coop, scaled=True, options=FAST, local="kyp")
    comp = compositional_performance(coop, scaled=True, options=FAST)
    assert k_lmi.verified and k_kyp.verified and comp.verified
    # the same fixed supply rates and the same search: the two domains agree to the search's tolerance
    assert k_kyp.gamma == pytest.approx(k_lmi.gamma, rel=5e-3)
    # the kappa supply rates are a feasible point of the compositional problem
    assert comp.gamma <= min(k_lmi.gamma, k_kyp.gamma) * (1 + 2e-3)
