"""drake_coop.edges.distributed*: synthetic agent, neutrality, distributed certificates, Algorithm 4."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drake_coop.edges.distributed import synthesize_distributed
from drake_coop.edges.distributed_certify import certify_distributed
from drake_coop.edges.distributed_model import (SupplyRate, SyntheticAgent, cooperative_blocks,
                                                neutrality_residual)
from drake_coop.errors import GraphError
from drake_coop.graphs import directed_cycle
from drake_coop.linear import hinf_norm
from drake_coop.network import CooperativeSystem
from drake_coop.parallel import InlineExecutor
from drake_coop.plants import chapter4_agent, chapter4_initial_adjacency


def six_agents(U=None):
    return CooperativeSystem([chapter4_agent() for _ in range(6)],
                             chapter4_initial_adjacency() if U is None else U)


def row_normalized(rng, N):
    U = rng.uniform(0.0, 1.0, (N, N))
    np.fill_diagonal(U, 0.0)
    return U / U.sum(axis=1, keepdims=True)


@pytest.fixture(scope="module")
def six():
    return synthesize_distributed(six_agents())


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 2), st.integers(2, 5))
def test_neutral_rates_cancel_on_ideal_interconnections(seed, nz, N):
    """(4.12)-(4.13) with (4.23): sum_i Phi_i + Phi_c = 0 for any rates and any adjacency."""
    rng = np.random.default_rng(seed)
    rates = []
    for _ in range(N):
        S = rng.normal(size=(2 * nz, 2 * nz))
        S = S + S.T
        rates.append(SupplyRate(S[:nz, :nz], S[:nz, nz:], S[nz:, nz:]))
    U = rng.uniform(0, 1, (N, N)) * (rng.random((N, N)) < 0.7)
    np.fill_diagonal(U, 0.0)
    z = rng.normal(size=(5, N * nz))
    scale = max(1.0, max(np.abs(r.matrix).max() for r in rates)) * np.abs(z).max() ** 2
    assert neutrality_residual(rates, U, z) <= 1e-12 * scale * N


def test_synthetic_agent_holds_the_adjacency():
    U = chapter4_initial_adjacency()
    cg = SyntheticAgent(U, n_z=2)
    S = cg.system()
    assert S.n_states == 0 and S.inputs == {"cw1": 12, "cw": 12}
    np.testing.assert_allclose(S["cz", "cw"].D, np.kron(U, np.eye(2)))
    assert cg.performance_norm() == pytest.approx(np.linalg.norm(U, 2))


@pytest.mark.parametrize("seed", [0, 1])
def test_certificates_bound_the_true_norm(seed):
    """sound >= ||F_L(G, U)||; theorem >= max(||F_L(G, U)||, ||U||_2) (the modified system)."""
    U = row_normalized(np.random.default_rng(seed), 6)
    coop = six_agents(U)
    blocks = cooperative_blocks(coop)
    true = hinf_norm(coop.performance_map())
    sound = certify_distributed(blocks, U)
    thm = certify_distributed(blocks, U, channel="theorem")
    assert sound.verify() and thm.verify()
    assert sound.gamma >= true
    assert thm.gamma >= max(true, np.linalg.norm(U, 2))
    assert sound.gamma <= 1.05 * true  # the distributed certificate is not far off here


def test_theorem_gamma_is_the_modified_system_norm():
    """At a fixed Upsilon the two certificates differ only by cG's channel: theorem = max(sound, ||U||)."""
    U = row_normalized(np.random.default_rng(5), 4)
    blocks = cooperative_blocks(CooperativeSystem([chapter4_agent() for _ in range(4)], U))
    sound = certify_distributed(blocks, U)
    thm = certify_distributed(blocks, U, channel="theorem")
    assert thm.gamma == pytest.approx(max(sound.gamma, np.linalg.norm(U, 2)), rel=1e-5)


def test_six_agents_iterates_feasible_and_monotone(six):
    assert six.all_feasible()
    assert six.monotone()
    assert [it["phase"] for it in six.iterations][0] == "phase 1"
    assert {it["phase"] for it in six.iterations} >= {"loop 1", "loop 2"}
    # every iterate was checked against the original (4.24): agents and cG by eigenvalues
    assert all(it["agents_max_eig"] < 0 and it["synthetic_max_eig"] <= 1e-6 for it in six.iterations)


def test_six_agents_improve_the_true_norm_and_bounds_are_sound(six):
    assert six.true_norm_final < six.true_norm_initial
    assert six.sound_bound_final < six.sound_bound_initial
    for b, s, t in ((six.bound_initial, six.sound_bound_initial, six.true_norm_initial),
                    (six.bound_final, six.sound_bound_final, six.true_norm_final)):
        assert s >= t and b >= t and b >= s * (1 - 1e-6)
    # row-stochastic Upsilon: the consensus mode (all agents equal, w = z) has gain 4 at s = 0,
    # so no row-normalized adjacency goes below 4 (the dissertation's 2.05 -> 1.58 is not ||H||)
    assert six.true_norm_final >= 4.0 - 1e-9
    np.testing.assert_allclose(six.upsilon.sum(axis=1), chapter4_initial_adjacency().sum(axis=1), atol=1e-9)
    assert six.certificate.verify() and six.theorem_certificate.verify()


@pytest.mark.parametrize("split", ["young", "engine"])
def test_directed_topology_fixed_zero_entries_stay_zero(split):
    """A directed cycle with two chords, not symmetric, not row-normalized; both splits of (4.39)."""
    A = directed_cycle(5, 0.5).adjacency
    A[0, 2], A[3, 1] = 0.3, 0.7
    coop = CooperativeSystem([chapter4_agent() for _ in range(5)], A)
    res = synthesize_distributed(coop, max_loop1=3, split=split)
    assert np.all(res.upsilon[A == 0] == 0.0)
    assert np.all(res.upsilon >= 0)
    np.testing.assert_allclose(res.upsilon.sum(axis=1), A.sum(axis=1), atol=1e-9)
    assert res.monotone() and res.all_feasible()
    assert res.sound_bound_final >= res.true_norm_final
    assert res.true_norm_final < res.true_norm_initial
    for it in res.iterations:
        assert np.all(np.asarray(it["upsilon"])[A == 0] == 0.0)


class CountingExecutor(InlineExecutor):
    def __init__(self):
        self.items = 0

    def _map(self, fn, items):
        self.items += len(items)
        return super()._map(fn, items)


def test_per_agent_parts_go_through_the_executor():
    ex = CountingExecutor()
    A = directed_cycle(3, 1.0).adjacency
    coop = CooperativeSystem([chapter4_agent() for _ in range(3)], A)
    res = synthesize_distributed(coop, max_loop1=1, executor=ex, keep_row_sums=False)
    # blocks (3) + one agent check per agent for every iterate and certificate verification
    assert ex.items >= 3 * (1 + len(res.iterations))


def test_study_runner_writes_the_results_folder(tmp_path):
    from drake_coop.studies.edges.distributed import run_distributed_study
    from drake_coop.studies.edges import EdgesDistributedScenario

    sc = EdgesDistributedScenario(runs=2, seed=3, max_loop1=2)
    run_distributed_study(sc, tmp_path)
    doc = json.loads((tmp_path / "results.json").read_text())
    for key in ("upsilon_initial", "upsilon_final", "bound_initial", "bound_final", "sound_bound_initial",
                "sound_bound_final", "true_norm_initial", "true_norm_final", "time_s", "runs"):
        assert key in doc
    assert set(doc["runs"]) >= {"mean_time_s", "std_time_s", "mean_improvement"}
    assert doc["sound_bound_final"] >= doc["true_norm_final"]
    # the consensus mode: no row-stochastic Upsilon gets below |G_c(0)| = 4 for agent (4.46)
    assert doc["consensus_lower_bound"] == pytest.approx(4.0, rel=1e-9)
    assert doc["true_norm_final"] >= doc["consensus_lower_bound"] * (1 - 1e-6)
    for name in ("index.html", "graph.png", "convergence.png", "disturbances.png", "runs.png"):
        assert (tmp_path / name).is_file(), name
    td = doc["time_domain"]
    z0, z1 = np.array(td["z1_initial"]), np.array(td["z1_final"])
    assert z0.shape == z1.shape == (6, sc.disturbances.samples)
    # a simulated L2 gain is a lower bound of the H-inf norm
    assert 0 < td["energy_ratio_initial"] <= doc["true_norm_initial"]
    assert 0 < td["energy_ratio_final"] <= doc["true_norm_final"]


def test_disturbance_run_matches_the_lumped_model():
    """The Drake run of Fig. 4.5 against an independent scipy simulation of F_L(G, Upsilon)."""
    from scipy.signal import lsim

    from drake_coop.studies.edges.distributed import _system, simulate_disturbances
    from drake_coop.plants.chapter4 import chapter4_initial_adjacency
    from drake_coop.studies.edges import Disturbances

    coop = _system(6, chapter4_initial_adjacency())
    dist = Disturbances(t_final=10.0, samples=2001)
    sim = simulate_disturbances(coop, dist)
    H = coop.performance_map()
    _, y, _ = lsim((H.A, H.B, H.C, H.D), sim["w1"].T, sim["t"], interp=False)  # pulses: zero-order hold
    assert np.max(np.abs(y.T - sim["z1"])) < 1e-4 * sim["peak"]


def test_disturbance_pulses_must_fit_in_the_run():
    from drake_coop.errors import ScenarioError
    from drake_coop.studies.registry import scenario_from_dict

    with pytest.raises(ScenarioError, match="t_final"):
        from drake_coop.studies.edges.distributed import _system, simulate_disturbances
        from drake_coop.plants.chapter4 import chapter4_initial_adjacency
        from drake_coop.studies.edges import Disturbances

        simulate_disturbances(_system(6, chapter4_initial_adjacency()), Disturbances(t_final=6.0))
    with pytest.raises(ScenarioError, match="disturbances.gap"):
        scenario_from_dict({"study": "edges-distributed", "disturbances": {"gap": 0.1}})


# ------------------------------------------------------------------ sparse graphs: cG per node (issue 20 item 4)
def _sparse_coop(N, seed, k=3):
    from drake_coop.graphs import random_in_degree

    U = random_in_degree(N, k, seed, weight_range=(0.1, 1.0)).adjacency
    U = U / U.sum(axis=1, keepdims=True)
    return CooperativeSystem([chapter4_agent() for _ in range(N)], U), U


def test_clique_certificate_exact_on_the_path_and_sound_on_random_graphs():
    from drake_coop.graphs import directed_path

    U = directed_path(8, 0.7).adjacency
    coop = CooperativeSystem([chapter4_agent() for _ in range(8)], U)
    b = cooperative_blocks(coop)
    full, cl = certify_distributed(b, U, synthetic="full"), certify_distributed(b, U, synthetic="cliques")
    assert cl.gamma == pytest.approx(full.gamma, rel=1e-5)  # tridiagonal pattern: chordal, exact
    true = hinf_norm(coop.performance_map())
    for seed in (0, 1):
        coop, U = _sparse_coop(10, seed)
        b = cooperative_blocks(coop)
        full, cl = certify_distributed(b, U, synthetic="full"), certify_distributed(b, U, synthetic="cliques")
        thm = certify_distributed(b, U, synthetic="cliques", channel="theorem")
        true = hinf_norm(coop.performance_map())
        assert cl.verify() and thm.verify()
        assert cl.gamma >= true and thm.gamma >= max(true, np.linalg.norm(U, 2))
        assert full.gamma * (1 - 1e-6) <= cl.gamma <= 1.01 * full.gamma  # an inner approximation, close


def test_cover_choice_and_bad_options():
    from drake_coop.edges.distributed_cliques import choose_cover
    from drake_coop.edges.distributed_lmi import EdgeSet
    from drake_coop.errors import OptionError

    dense = EdgeSet.from_adjacency(chapter4_initial_adjacency())
    assert choose_cover(dense, 1) is None
    _, U = _sparse_coop(24, 0)
    cov = choose_cover(EdgeSet.from_adjacency(U), 1)
    assert cov is not None and max(cov.sizes) <= 4
    with pytest.raises(OptionError, match="synthetic must be one of"):
        choose_cover(dense, 1, "sparse")
    with pytest.raises(OptionError, match="objective must be one of"):
        synthesize_distributed(six_agents(), objective="best")


def test_node_linearization_is_an_inner_approximation_exact_at_the_iterate():
    """The directly written node LMIs against the node BMIs: L + P'P >= BMI(x) everywhere, = at x_t."""
    from drake_coop.edges.distributed_cliques import CliqueCover
    from drake_coop.edges.distributed_lmi import EdgeSet, formulation
    from drake_coop.edges.distributed_sparse import add_linearized_nodes
    from drake_coop.lmi import LmiProblem

    coop, U = _sparse_coop(6, 2)
    b = cooperative_blocks(coop)
    edges = EdgeSet.from_adjacency(U)
    cover = CliqueCover.of(edges, 1)
    rng = np.random.default_rng(0)
    y11 = [np.atleast_2d(rng.normal()) for _ in range(6)]
    p1, p2 = LmiProblem("bmi"), LmiProblem("lin")
    f1 = formulation(b, edges, y11=y11, cover=cover, epsilon=0.7)(p1)
    formulation(b, edges, y11=y11, cover=cover, epsilon=0.7, node_bmis=False)(p2)
    assert p1.num_vars == p2.num_vars
    xt = rng.normal(size=p1.num_vars)
    n0 = len(p2.lmis)
    add_linearized_nodes(p2, cover, edges, y11, 0.7, xt, "R")
    nodes = p2.lmis[n0:]
    assert len(nodes) == len(f1.bmis) == 6
    for x, exact in ((xt, True), (rng.normal(size=p1.num_vars), False)):
        for bmi, c in zip(f1.bmis, nodes):
            F = -c.G.value(x)  # sense "<=": G = -F
            k = bmi.Z.shape[0]
            S = F[:k, :k] + F[k:, :k].T @ F[k:, :k]
            gap = np.linalg.eigvalsh(0.5 * (S + S.T) - bmi.value(x))
            scale = 1.0 + np.abs(S).max()
            assert gap[0] >= -1e-9 * scale
            if exact:
                assert np.abs(gap).max() <= 1e-9 * scale


def test_sparse_synthesis_stays_in_the_set_and_is_sound():
    """Algorithm 4 with cG per node: every iterate a valid adjacency (weights >= 0, row sums kept, zeros
    stay zero), every iterate checked against (4.24), bounds >= the true norms."""
    coop, U = _sparse_coop(12, 4)
    res = synthesize_distributed(coop, synthetic="cliques", max_loop1=2, max_loop2=6)
    assert res.synthetic == "cliques" and res.n_sdps >= 3 and res.build_s > 0 and res.solve_s > 0
    for it in res.iterations:
        if it["phase"] != "loop 2":
            A = np.asarray(it["upsilon"])
            assert np.all(A >= 0) and np.all(A[U == 0] == 0)
            np.testing.assert_allclose(A.sum(axis=1), 1.0, atol=1e-9)
    assert res.all_feasible() and res.monotone(rel=1e-6)
    assert res.sound_bound_final >= res.true_norm_final and res.bound_final >= res.true_norm_final
    assert res.sound_bound_initial >= res.true_norm_initial
    assert res.sound_bound_final <= res.sound_bound_initial


def test_projection_into_the_weight_set():
    from drake_coop.edges.distributed_lmi import EdgeSet

    U = np.array([[0, 0.5, 0.5], [1.0, 0, 0], [0.3, 0.7, 0]])
    es = EdgeSet.from_adjacency(U)
    v = es.weights(U) + np.array([1e-3, -1e-3, 0.0, -1e-10, 1e-10])
    P = es.matrix(v, clip=True)
    assert np.all(P >= 0)
    np.testing.assert_allclose(P.sum(axis=1), U.sum(axis=1), atol=1e-12)


def test_certifier_reuses_its_shared_part_and_equals_one_shot_certificates():
    """DistributedCertifier at several adjacencies of one topology: the Upsilon-free part read once, every
    certificate the one certify_distributed gives (and verified)."""
    from drake_coop.edges.distributed_certify import DistributedCertifier

    coop, U = _sparse_coop(10, 5)
    b = cooperative_blocks(coop)
    mask = U > 0
    rng = np.random.default_rng(5)
    for channel in ("sound", "theorem"):
        cf = DistributedCertifier(b, mask, channel=channel, synthetic="cliques")
        for _ in range(3):
            V = U * rng.uniform(0.3, 1.0, U.shape)
            V = V / V.sum(axis=1, keepdims=True)
            c1 = cf.certify(V)
            c2 = certify_distributed(b, V, channel=channel, topology=mask, synthetic="cliques")
            assert c1.verify() and c1.channel == channel
            assert c1.gamma == pytest.approx(c2.gamma, rel=1e-5)
        assert cf._ws.reads == 1
    with pytest.raises(GraphError, match="outside the topology"):
        cf.certify(np.ones_like(U) - np.eye(10))


def test_batched_agent_margins_equal_the_per_agent_matrices():
    from drake_coop.edges.distributed_model import agent_margin, agent_matrix

    rng = np.random.default_rng(7)
    A1 = chapter4_agent()
    A2 = chapter4_agent()
    A2 = type(A2)(A2.A * 1.3, A2.B, A2.C, A2.D, inputs=A2.inputs, outputs=A2.outputs, name="scaled")
    agents = [A1, A1, A2, A1, A2, A2, A2]
    b = cooperative_blocks(CooperativeSystem(agents, directed_cycle(len(agents)).adjacency))
    Xs, rates = [], []
    for bb in b:
        M = rng.normal(size=(bb.n_x, bb.n_x))
        Xs.append(M @ M.T + 0.1 * np.eye(bb.n_x))
        S = rng.normal(size=(2 * bb.n_z, 2 * bb.n_z))
        S = S + S.T
        nz = bb.n_z
        rates.append(SupplyRate(S[:nz, :nz], S[:nz, nz:], S[nz:, nz:]))
    got = agent_margin(b, Xs, rates, 2.5, chunk=2)
    assert len(got) == len(b)
    for (ev, xm), bb, X, r in zip(got, b, Xs, rates):
        assert ev == pytest.approx(np.linalg.eigvalsh(agent_matrix(bb, X, r, 2.5))[-1], rel=1e-12, abs=1e-12)
        assert xm == pytest.approx(np.linalg.eigvalsh(X)[0], rel=1e-12)


def test_per_node_loop2_step_in_the_workspace_equals_the_rebuilt_problem():
    """One loop-2 step: the workspace (shared part read once, node LMIs appended) and the full problem
    built and solved from scratch give the same optimum."""
    from drake_coop.edges.distributed_cliques import CliqueCover
    from drake_coop.edges.distributed_lmi import EdgeSet, formulation
    from drake_coop.edges.distributed_sparse import NodeLinearization, decision_vector
    from drake_coop.lmi import LmiProblem, LmiWorkspace, solve

    coop, U = _sparse_coop(8, 3)
    b = cooperative_blocks(coop)
    edges = EdgeSet.from_adjacency(U)
    cover = CliqueCover.of(edges, 1)
    cert, vals = certify_distributed(b, U, topology=U > 0, synthetic="cliques", return_values=True)
    y11 = [np.atleast_2d(vals[f"Y11_{i}"]) for i in range(8)]
    prob = LmiProblem("step")
    obj = formulation(b, edges, y11=y11, cover=cover, epsilon=0.5, node_bmis=False)(prob)
    prob.minimize(obj.objective)
    start = {k: v for k, v in vals.items() if not k.startswith("Y11_")}
    start["v"] = edges.weights(U).reshape(-1, 1)
    x = decision_vector(prob, start)
    nodes = NodeLinearization(prob, cover, edges, y11, 0.5, "R").at(x)
    ws = LmiWorkspace(prob)
    r1 = ws.solve(nodes)
    r2 = solve(ws.step_problem(nodes))
    assert r1.objective == pytest.approx(r2.objective, rel=1e-6)
    assert r1.objective <= float(obj.objective.value(x)[0, 0]) * (1 + 1e-7)  # the start is feasible
