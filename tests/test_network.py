"""Tests of drake_coop.network: stacking, the lumped model F_L(S, A kron I), extended agents."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drake_coop.errors import DimensionError, GroupError
from drake_coop.graphs import Graph, directed_cycle, random_graph
from drake_coop.linear import StateSpace
from drake_coop.network import CooperativeSystem, add_uncertainty_channel


def _agent(rng, n_x, n_z, n_w1, extra=0, spatial_feedthrough=False, name=""):
    """A random agent with groups w1, w (and u) / z1, z (and y)."""
    inputs = {"w1": n_w1, "w": n_z}
    outputs = {"z1": n_w1 + 1, "z": n_z}
    if extra:
        inputs["u"] = extra
        outputs["y"] = extra
    m, p = sum(inputs.values()), sum(outputs.values())
    A = rng.standard_normal((n_x, n_x)) - 3.0 * np.eye(n_x)
    D = rng.standard_normal((p, m))
    zi = slice(n_w1 + 1, n_w1 + 1 + n_z)
    wi = slice(n_w1, n_w1 + n_z)
    D[zi, wi] = 0.3 * D[zi, wi] / max(1.0, np.linalg.norm(D[zi, wi], 2)) if spatial_feedthrough else 0.0
    return StateSpace(A, rng.standard_normal((n_x, m)), rng.standard_normal((p, n_x)), D,
                      inputs=inputs, outputs=outputs,
                      states=[f"s{k}" for k in range(n_x)], name=name)


def _lft_at(S, K, s, w_in="w", z_out="z"):
    """F_L at one complex frequency from the stacked transfer matrix (independent of both methods)."""
    Gs = S.evaluate(s)
    ui, yi = S.input_index(w_in), S.output_index(z_out)
    ei = np.setdiff1d(np.arange(S.n_inputs), ui)
    oi = np.setdiff1d(np.arange(S.n_outputs), yi)
    G11, G12 = Gs[np.ix_(oi, ei)], Gs[np.ix_(oi, ui)]
    G21, G22 = Gs[np.ix_(yi, ei)], Gs[np.ix_(yi, ui)]
    return G11 + G12 @ K @ np.linalg.solve(np.eye(len(yi)) - G22 @ K, G21)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(n_xs=st.lists(st.integers(0, 3), min_size=1, max_size=4), n_z=st.integers(1, 2),
       n_w1=st.integers(1, 2), extra=st.integers(0, 1), feedthrough=st.booleans(), p=st.floats(0.0, 1.0),
       seed=st.integers(0, 2**31 - 1))
def test_lumped_equals_explicit_formula(n_xs, n_z, n_w1, extra, feedthrough, p, seed):
    # different state counts per agent, some static; not all static (linear.append cannot
    # stack only static systems yet)
    if sum(n_xs) == 0:
        n_xs[0] = 1
    N = len(n_xs)
    rng = np.random.default_rng(seed)
    agents = [_agent(rng, n_x, n_z, n_w1, extra, feedthrough) for n_x in n_xs]
    graph = random_graph(N, p, rng, weight_range=(0.0, 1.0 / max(N, 1)))
    sys = CooperativeSystem(agents, graph)
    H, F = sys.lumped(), sys.lumped_matrices()
    for X, Y in ((H.A, F.A), (H.B, F.B), (H.C, F.C), (H.D, F.D)):
        assert X.shape == Y.shape
        np.testing.assert_allclose(X, Y, rtol=0, atol=1e-12)
    assert list(H.inputs.items()) == list(F.inputs.items())
    assert list(H.outputs.items()) == list(F.outputs.items())
    assert H.states == F.states
    # and both agree with the LFT of the stacked transfer matrix at a frequency point
    s = 0.7j + 0.1
    np.testing.assert_allclose(H.evaluate(s), _lft_at(sys.stacked(), sys.interconnection(), s),
                               rtol=1e-8, atol=1e-9)


def test_explicit_formula_is_38_without_feedthrough():
    rng = np.random.default_rng(5)
    agents = [_agent(rng, 2, 1, 1) for _ in range(3)]
    A = directed_cycle(3, 0.7).adjacency
    F = CooperativeSystem(agents, A).lumped_matrices()
    S = CooperativeSystem(agents, np.zeros((3, 3))).stacked()
    B = S.B[:, S.input_index("w")]
    C = S.C[S.output_index("z"), :]
    np.testing.assert_allclose(F.A, S.A + B @ np.kron(A, np.eye(1)) @ C, atol=1e-14)


def test_groups_states_and_order():
    rng = np.random.default_rng(0)
    agents = [_agent(rng, k + 1, 2, 1, extra=1, name=f"a{k}") for k in range(3)]
    sys = CooperativeSystem(agents, Graph(np.zeros((3, 3))), name="team")
    S = sys.stacked()
    assert list(S.inputs) == ["w1[1]", "w[1]", "u[1]", "w1[2]", "w[2]", "u[2]", "w1[3]", "w[3]", "u[3]"]
    assert list(S.outputs)[:3] == ["z1[1]", "z[1]", "y[1]"]
    H = sys.lumped()
    assert list(H.inputs) == ["w1[1]", "u[1]", "w1[2]", "u[2]", "w1[3]", "u[3]"]
    assert list(H.outputs) == ["z1[1]", "y[1]", "z1[2]", "y[2]", "z1[3]", "y[3]"]
    assert H.states == ["s0[1]", "s0[2]", "s1[2]", "s0[3]", "s1[3]", "s2[3]"]
    # with no edges the lumped A is block diagonal in agent order
    from scipy.linalg import block_diag

    np.testing.assert_array_equal(H.A, block_diag(*[G.A for G in agents]))
    assert sys.n_agents == 3 and sys.n_z == 2
    np.testing.assert_array_equal(sys.interconnection(), np.zeros((6, 6)))
    P = sys.performance_map()
    assert list(P.inputs) == ["w1[1]", "w1[2]", "w1[3]"] and list(P.outputs) == ["z1[1]", "z1[2]", "z1[3]"]


def test_single_agent_groups_are_indexed():
    rng = np.random.default_rng(1)
    sys = CooperativeSystem([_agent(rng, 1, 1, 1)], [[0.0]])
    assert list(sys.stacked().inputs) == ["w1[1]", "w[1]"]
    assert list(sys.lumped().inputs) == ["w1[1]"]


def test_with_adjacency_and_interconnection():
    rng = np.random.default_rng(2)
    agents = [_agent(rng, 2, 2, 1) for _ in range(2)]
    sys = CooperativeSystem(agents, np.zeros((2, 2)))
    A = np.array([[0, 0.4], [0.9, 0]])
    sys2 = sys.with_adjacency(A)
    np.testing.assert_array_equal(sys2.adjacency, A)
    np.testing.assert_array_equal(sys.adjacency, np.zeros((2, 2)))
    np.testing.assert_array_equal(sys2.interconnection(), np.kron(A, np.eye(2)))
    # adjacency returned is a copy
    X = sys2.adjacency
    X[0, 1] = 5
    assert sys2.adjacency[0, 1] == 0.4


def test_dimension_errors_name_the_agent():
    rng = np.random.default_rng(3)
    a1, a2 = _agent(rng, 1, 1, 1), _agent(rng, 1, 2, 1, name="wide")
    with pytest.raises(DimensionError, match=r"agent 2 \('wide'\).*'z' has 2 signals, expected 1"):
        CooperativeSystem([a1, a2], np.zeros((2, 2)))
    no_w = a1.rename(inputs={"w": "q"})
    with pytest.raises(GroupError, match=r"agent 3 has no input group 'w'"):
        CooperativeSystem([a1, a1, no_w], np.zeros((3, 3)))
    no_z1 = a1.rename(outputs={"z1": "p"})
    with pytest.raises(GroupError, match=r"agent 2 has no output group 'z1'"):
        CooperativeSystem([a1, no_z1], np.zeros((2, 2)))
    lop = StateSpace([[-1.0]], [[1.0, 1.0, 1.0]], [[1.0], [1.0]], inputs={"w1": 1, "w": 2},
                     outputs={"z1": 1, "z": 1})
    with pytest.raises(DimensionError, match=r"agent 1.*'w' has 2 signals.*'z' has 1"):
        CooperativeSystem([lop], [[0.0]])
    with pytest.raises(DimensionError, match=r"2x2 for 2 agents.*\(3, 3\)"):
        CooperativeSystem([a1, a1], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="negative"):
        CooperativeSystem([a1, a1], [[0, -1.0], [0, 0]])
    with pytest.raises(DimensionError, match="agent 2 is a"):
        CooperativeSystem([a1, "not a system"], np.zeros((2, 2)))


def test_custom_group_names():
    G = StateSpace([[-2.0]], [[1.0, 1.0]], [[1.0], [1.0]], inputs={"r": 1, "s": 1}, outputs={"e": 1, "t": 1})
    sys = CooperativeSystem([G, G], [[0, 1.0], [1.0, 0]], performance=("r", "e"), spatial=("s", "t"))
    H = sys.lumped()
    assert list(H.inputs) == ["r[1]", "r[2]"]
    np.testing.assert_allclose(np.sort(H.poles().real), [-3.0, -1.0])
    np.testing.assert_allclose(H.A, sys.lumped_matrices().A)


# ------------------------------------------------------------ extended agents
def test_uncertainty_channel_v_equals_w_and_d_enters_as_specified():
    rng = np.random.default_rng(4)
    G = _agent(rng, 3, 2, 1, extra=1)
    Bd = rng.standard_normal((3, 2))
    Dz = rng.standard_normal((2, 2))
    Ge = add_uncertainty_channel(G, Bd, Dd={"z": Dz})
    assert list(Ge.inputs) == ["d", "w1", "w", "u"] and Ge.inputs["d"] == 2
    assert list(Ge.outputs) == ["v", "z1", "z", "y"] and Ge.outputs["v"] == 2
    assert Ge.states == G.states
    # v = w exactly: identity feedthrough from w, nothing from the state or other inputs
    V = Ge["v", :]
    np.testing.assert_array_equal(V.C, np.zeros((2, 3)))
    np.testing.assert_array_equal(Ge["v", "w"].D, np.eye(2))
    for grp in ("d", "w1", "u"):
        np.testing.assert_array_equal(Ge["v", grp].D, 0.0)
    for s in (0.0, 1.3j, 0.2 + 5j):
        np.testing.assert_allclose(Ge["v", "w"].evaluate(s), np.eye(2), atol=1e-14)
    # d enters the state through Bd and the outputs through Dd (zero where not given)
    np.testing.assert_array_equal(Ge.B[:, Ge.input_slice("d")], Bd)
    np.testing.assert_array_equal(Ge["z", "d"].D, Dz)
    np.testing.assert_array_equal(Ge["z1", "d"].D, 0.0)
    np.testing.assert_array_equal(Ge["y", "d"].D, 0.0)
    # the original agent is unchanged inside
    Gb = Ge[list(G.outputs), list(G.inputs)]
    for X, Y in ((Gb.A, G.A), (Gb.B, G.B), (Gb.C, G.C), (Gb.D, G.D)):
        np.testing.assert_array_equal(X, Y)


def test_uncertainty_channel_errors_and_options():
    G = StateSpace([[-1.0, 0], [0, -2.0]], np.ones((2, 2)), np.ones((2, 2)),
                   inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1}, name="g")
    with pytest.raises(DimensionError, match=r"'g'.*Bd must have 2 rows.*\(3, 1\)"):
        add_uncertainty_channel(G, np.ones((3, 1)))
    with pytest.raises(DimensionError, match=r"Dd\['z'\] must be 1x1"):
        add_uncertainty_channel(G, np.ones((2, 1)), Dd={"z": np.ones((1, 2))})
    with pytest.raises(GroupError, match="'q'"):
        add_uncertainty_channel(G, np.ones((2, 1)), Dd={"q": 1.0})
    with pytest.raises(GroupError, match="passthrough 'x'"):
        add_uncertainty_channel(G, np.ones((2, 1)), passthrough="x")
    with pytest.raises(GroupError, match="already has an input group 'w1'"):
        add_uncertainty_channel(G, np.ones((2, 1)), d_name="w1")
    Ge = add_uncertainty_channel(G, [1.0, 2.0], passthrough="w1", d_name="dd", v_name="vv")
    assert Ge.inputs["dd"] == 1
    np.testing.assert_array_equal(Ge["vv", "w1"].D, [[1.0]])
    np.testing.assert_array_equal(Ge["vv", "w"].D, [[0.0]])


def test_extended_agents_in_cooperative_system():
    rng = np.random.default_rng(6)
    agents = [add_uncertainty_channel(_agent(rng, 2, 1, 1), rng.standard_normal((2, 1)),
                                      Dd={"z": [[0.5]]}) for _ in range(3)]
    A = random_graph(3, 1.0, 7, weight_range=(0.1, 0.5)).adjacency
    sys = CooperativeSystem(agents, A)
    H = sys.lumped()
    assert list(H.inputs) == ["d[1]", "w1[1]", "d[2]", "w1[2]", "d[3]", "w1[3]"]
    assert list(H.outputs) == ["v[1]", "z1[1]", "v[2]", "z1[2]", "v[3]", "z1[3]"]
    np.testing.assert_allclose(H.D, sys.lumped_matrices().D, atol=1e-12)
    np.testing.assert_allclose(H.evaluate(0.3j), _lft_at(sys.stacked(), sys.interconnection(), 0.3j),
                               rtol=1e-9, atol=1e-10)
    # v = w = A z: v[i] from d is the neighbours' z from d
    Vd = H["v", "d"].D
    Zd = 0.5 * np.eye(3)  # z[j] = ... + 0.5 d[j] in every agent, and there is no spatial feedthrough
    np.testing.assert_allclose(Vd, A @ Zd, atol=1e-12)


def _closed_at(S, K, s, w_in="w", z_out="z"):
    """Independent reference at one frequency: ``[e; w_ext] -> [o; z]`` of ``w = K z + w_ext``."""
    Gs = S.evaluate(s)
    ui, yi = S.input_index(w_in), S.output_index(z_out)
    ei, oi = np.setdiff1d(np.arange(S.n_inputs), ui), np.setdiff1d(np.arange(S.n_outputs), yi)
    G11, G12, G21, G22 = Gs[np.ix_(oi, ei)], Gs[np.ix_(oi, ui)], Gs[np.ix_(yi, ei)], Gs[np.ix_(yi, ui)]
    L = np.linalg.inv(np.eye(len(yi)) - G22 @ K)           # z = L (G21 e + G22 w_ext)
    Z = np.hstack([L @ G21, L @ G22])
    W = K @ Z + np.hstack([np.zeros((len(ui), len(ei))), np.eye(len(ui))])   # w = K z + w_ext
    O = np.hstack([G11, np.zeros((len(oi), len(ui)))]) + G12 @ W
    return np.vstack([O, Z]), ei, oi


@pytest.mark.parametrize("feedthrough", [False, True])
def test_lumped_keeps_chosen_groups(feedthrough):
    rng = np.random.default_rng(21)
    agents = [_agent(rng, 2, 2, 1, extra=1, spatial_feedthrough=feedthrough) for _ in range(3)]
    A = np.array([[0, 0.4, 0.0], [0.3, 0, 0.5], [0.2, 0, 0]])
    sys = CooperativeSystem(agents, A)
    H = sys.lumped(keep=("w1", "z1", "z", "w"))
    assert list(H.inputs) == ["w1[1]", "w[1]", "w1[2]", "w[2]", "w1[3]", "w[3]"]
    assert list(H.outputs) == ["z1[1]", "z[1]", "z1[2]", "z[2]", "z1[3]", "z[3]"]
    S = sys.stacked()
    for s in (0.4j, 2.0 + 1.0j):
        ref, _, _ = _closed_at(S, sys.interconnection(), s)
        names_e = [n for n in S.inputs if not n.startswith("w[")]
        names_o = [n for n in S.outputs if not n.startswith("z[")]
        # reorder the reference rows / columns by name: [e; w_ext] and [o; z]
        cols = names_e + [f"w[{i}]" for i in (1, 2, 3)]
        rows = names_o + [f"z[{i}]" for i in (1, 2, 3)]
        for r, rg in enumerate(rows):
            for c, cg in enumerate(cols):
                if rg.split("[")[0] not in ("z1", "z") or cg.split("[")[0] not in ("w1", "w"):
                    continue
                got = H.subsystem(outputs=rg, inputs=cg).evaluate(s)
                want = ref[np.ix_(_span(rows, r, S, "out"), _span(cols, c, S, "in"))]
                np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    # the default keeps every non-spatial group, as keep=None does
    full = sys.lumped(keep=("w1", "z1", "u", "y"))
    assert list(full.inputs) == list(sys.lumped().inputs) and np.allclose(full.D, sys.lumped().D)
    only_z = sys.lumped(keep="z")
    assert list(only_z.outputs) == ["z[1]", "z[2]", "z[3]"] and only_z.n_inputs == 0
    with pytest.raises(GroupError, match="'q'"):
        sys.lumped(keep=("z", "q"))


def _span(names, k, S, side):
    """Rows / columns of group ``names[k]`` in the stacked reference order ``[non-spatial; spatial]``."""
    size = (S.outputs if side == "out" else S.inputs)
    off = sum(size[n] for n in names[:k])
    return np.arange(off, off + size[names[k]])
