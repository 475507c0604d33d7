"""Tests of drake_coop.graphs: validation, Laplacian, topologies, random graphs, parametric adjacency."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drake_coop.errors import DimensionError, DrakeCoopError, EnvelopeError
from drake_coop.graphs import (Graph, GraphError, ParametricAdjacency, complete, directed_cycle, directed_path,
                               from_edges, kron_expand, laplacian, random_graph)


# ---------------------------------------------------------------- validation
def test_negative_weight_names_entry():
    with pytest.raises(GraphError, match=r"\[1, 0\].*negative"):
        Graph([[0.0, 1.0], [-0.5, 0.0]])


def test_self_loop_names_entry():
    with pytest.raises(GraphError, match=r"\[1, 1\].*self loop"):
        Graph([[0.0, 1.0], [1.0, 2.0]])


def test_non_square_is_dimension_error():
    with pytest.raises(DimensionError, match=r"square.*\(2, 3\)"):
        Graph(np.zeros((2, 3)))
    with pytest.raises(DimensionError):
        Graph(np.zeros(3))


def test_non_finite_rejected():
    with pytest.raises(GraphError, match=r"\[0, 1\].*not finite"):
        Graph([[0.0, np.nan], [0.0, 0.0]])


def test_errors_are_valueerrors_and_drakecoop_errors():
    for bad in ([[0, -1], [0, 0]], [[1, 0], [0, 0]], np.zeros((1, 2))):
        with pytest.raises(ValueError):
            Graph(bad)
        with pytest.raises(DrakeCoopError):
            Graph(bad)


def test_adjacency_is_copy_and_edges_convention():
    A = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    G = Graph(A)
    B = G.adjacency
    B[0, 1] = 99.0
    assert G.adjacency[0, 1] == 2.0
    # a[i, j] is the edge j -> i
    assert G.edges() == [(0, 2, 3.0), (1, 0, 2.0)]
    assert G.n == 3 and G.n_edges == 2
    np.testing.assert_array_equal(G.topology(), A != 0)


def test_expand_is_kron():
    G = directed_cycle(3, weight=0.5)
    E = G.expand(2)
    assert E.shape == (6, 6)
    np.testing.assert_array_equal(E, np.kron(G.adjacency, np.eye(2)))
    np.testing.assert_array_equal(kron_expand(G, 2), E)
    with pytest.raises(DimensionError):
        kron_expand(G, 0)


# ---------------------------------------------------------------- laplacian
@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.integers(1, 7), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_laplacian_rows_sum_to_zero(N, p, seed):
    G = random_graph(N, p, seed, weight_range=(0.1, 3.0))
    L = G.laplacian()
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(L), G.adjacency.sum(axis=1))
    off = ~np.eye(N, dtype=bool)
    np.testing.assert_array_equal(L[off], -G.adjacency[off])
    np.testing.assert_array_equal(laplacian(G.adjacency), L)


# ---------------------------------------------------------------- topologies
@pytest.mark.parametrize("N", [1, 2, 3, 6])
def test_topology_edge_counts(N):
    assert directed_path(N).n_edges == N - 1
    assert directed_cycle(N).n_edges == (N if N >= 2 else 0)
    assert complete(N).n_edges == N * (N - 1)


def test_directed_path_and_cycle_direction():
    P = directed_path(4, weight=2.0).adjacency
    for k in range(3):
        assert P[k + 1, k] == 2.0
    assert P.sum() == 6.0
    C = directed_cycle(4).adjacency
    assert C[0, 3] == 1.0  # edge 3 -> 0 closes the cycle
    np.testing.assert_array_equal(C.sum(axis=0), np.ones(4))
    np.testing.assert_array_equal(C.sum(axis=1), np.ones(4))


def test_from_edges():
    G = from_edges(3, [(0, 1), (1, 2, 0.25)])
    assert G.edges() == [(0, 1, 1.0), (1, 2, 0.25)]
    with pytest.raises(GraphError, match="self loop"):
        from_edges(3, [(1, 1)])
    with pytest.raises(GraphError, match="twice"):
        from_edges(3, [(0, 1), (0, 1, 2.0)])
    with pytest.raises(DimensionError, match="not a node"):
        from_edges(3, [(0, 3)])
    with pytest.raises(GraphError, match="weight"):
        from_edges(3, [(0, 1, -1.0)])


def test_random_graph_reproducible_and_requires_seed():
    a = random_graph(6, 0.5, 123)
    b = random_graph(6, 0.5, np.random.default_rng(123))
    assert a == b
    assert random_graph(6, 0.5, 124) != a
    assert np.all(np.diag(a.adjacency) == 0)
    w = a.adjacency[a.topology()]
    assert np.all((w > 0) & (w <= 1))
    assert random_graph(5, 1.0, 0, weight_range=(0.5, 0.5)) == complete(5, weight=0.5)
    assert random_graph(5, 0.0, 0).n_edges == 0
    with pytest.raises(DimensionError, match="seed"):
        random_graph(4, 0.5, None)
    with pytest.raises(GraphError):
        random_graph(4, 1.5, 0)
    with pytest.raises(GraphError):
        random_graph(4, 0.5, 0, weight_range=(-1.0, 1.0))


def test_with_weights_topology_check():
    G = directed_path(3)
    H = G.with_weights(2.0 * G.adjacency, same_topology=True)
    assert H.edges() == [(0, 1, 2.0), (1, 2, 2.0)]
    with pytest.raises(GraphError, match=r"\[0, 2\]"):
        G.with_weights(G.adjacency + np.array([[0, 0, 1.0], [0, 0, 0], [0, 0, 0]]), same_topology=True)
    assert G.with_weights(complete(3).adjacency).n_edges == 6
    with pytest.raises(DimensionError):
        G.with_weights(np.zeros((2, 2)))


# ---------------------------------------------------------------- parametric
def _triangle():
    A0 = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    A1 = np.array([[0.0, 1.0, -1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    return ParametricAdjacency(A0, [A1], [0.0], [1.0], names=["a"])


def test_parametric_evaluation_and_bounds():
    P = _triangle()
    assert P.n_params == 1 and P.names == ("a",) and P.bounds == ((0.0, 1.0),)
    np.testing.assert_allclose(P.at(0.3), [[0, 0.3, 0.7], [0.3, 0, 0.7], [0.7, 0.3, 0]])
    np.testing.assert_array_equal(P.at({"a": 0.3}), P.at([0.3]))
    for a in (0.0, 1.0):  # the endpoints are valid and give exact zeros
        assert np.all(P.at(a) >= 0)
    with pytest.raises(EnvelopeError, match=r"a = 1\.2.*\[0, 1\]"):
        P.at(1.2)
    with pytest.raises(EnvelopeError, match="a = -0.1"):
        P.at(-0.1)
    with pytest.raises(DimensionError, match="missing"):
        P.at({"b": 0.1})
    with pytest.raises(DimensionError):
        P.at([0.1, 0.2])


def test_parametric_topology_and_negative_result():
    P = _triangle()
    np.testing.assert_array_equal(P.topology(), ~np.eye(3, dtype=bool))
    Q = ParametricAdjacency(np.zeros((3, 3)), [np.array([[0, 1.0, 0], [0, 0, 0], [0, 0, 0]])], [0.0], [1.0])
    np.testing.assert_array_equal(Q.topology(), np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]], bool))
    R = ParametricAdjacency(np.zeros((2, 2)), [[[0, 1.0], [0, 0]]], [-1.0], [1.0], names=["t"])
    lo, hi = R.entry_bounds()
    assert lo[0, 1] == -1.0 and hi[0, 1] == 1.0
    with pytest.raises(GraphError, match=r"t=-0\.5.*\[0, 1\].*negative"):
        R.at(-0.5)
    with pytest.raises(GraphError, match="diagonal"):
        ParametricAdjacency(np.zeros((2, 2)), [np.eye(2)], [0.0], [1.0])
    with pytest.raises(DimensionError, match="lower <= upper"):
        ParametricAdjacency(np.zeros((2, 2)), [np.zeros((2, 2))], [1.0], [0.0])
    with pytest.raises(DimensionError, match="term 0"):
        ParametricAdjacency(np.zeros((2, 2)), [np.zeros((3, 3))], [0.0], [1.0])


def test_parametric_data_are_copies():
    P = _triangle()
    T = P.terms[0]
    T[0, 1] = 5.0
    A0 = P.A0
    A0[0, 2] = 7.0
    np.testing.assert_allclose(P.at(0.0), [[0, 0, 1], [0, 0, 1], [1, 0, 0]])


# ---------------------------------------------------------------- edge lists and sparse random graphs
def test_parametric_from_edges_frees_only_listed_edges():
    from drake_coop.graphs import ParametricAdjacency

    edges = [(0, 1), (2, 1), (1, 2), (3, 0)]
    P = ParametricAdjacency.from_edges(edges, 4, lower=0.0, upper=2.0)
    assert P.n_params == 4
    mask = np.zeros((4, 4), bool)
    for j, i in edges:
        mask[i, j] = True
    np.testing.assert_array_equal(P.topology(), mask)
    A = P.at([0.5, 1.0, 1.5, 2.0])
    assert A[1, 0] == 0.5 and A[1, 2] == 1.0 and A[2, 1] == 1.5 and A[0, 3] == 2.0
    np.testing.assert_allclose(P.theta_of(A), [0.5, 1.0, 1.5, 2.0])


@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.integers(3, 7), st.integers(0, 2**31 - 1))
def test_row_sum_preserving_parametrization(N, seed):
    from drake_coop.graphs import ParametricAdjacency, random_in_degree

    G = random_in_degree(N, 3, seed, weight_range=(0.1, 1.0))
    U = G.adjacency
    rs = U.sum(axis=1)
    edges = [(int(j), int(i)) for i, j in np.argwhere(U > 0)]
    P = ParametricAdjacency.from_edges(edges, N, keep_row_sums=True, row_sums=rs)
    assert P.n_params == len(edges) - int(np.count_nonzero(rs))
    th = P.theta_of(U)  # the start is in the parametrization
    np.testing.assert_allclose(P.at(th), U, atol=1e-12)
    rng = np.random.default_rng(seed)
    for T in P.terms:  # every direction keeps every row sum
        np.testing.assert_allclose(T.sum(axis=1), 0.0, atol=0)
    th2 = th * rng.uniform(0.0, 1.0, th.size)  # shrinking the free weights stays feasible
    np.testing.assert_allclose(P.at(th2).sum(axis=1), rs, atol=1e-12)
    assert np.all(P.at(th2)[~P.topology()] == 0)


def test_from_edges_bad_input_is_named():
    from drake_coop.errors import OptionError
    from drake_coop.graphs import ParametricAdjacency

    with pytest.raises(GraphError, match="self loop"):
        ParametricAdjacency.from_edges([(1, 1)], 3)
    with pytest.raises(GraphError, match="given twice"):
        ParametricAdjacency.from_edges([(0, 1), (0, 1)], 3)
    with pytest.raises(DimensionError, match="not a node"):
        ParametricAdjacency.from_edges([(0, 5)], 3)
    with pytest.raises(OptionError, match="keep_row_sums"):
        ParametricAdjacency.from_edges([(0, 1)], 3, row_sums=[1, 1, 1])
    with pytest.raises(DimensionError, match="lower <= upper"):
        ParametricAdjacency.from_edges([(0, 1)], 3, lower=1.0, upper=0.5)
    P = ParametricAdjacency.from_edges([(0, 1)], 3)
    with pytest.raises(GraphError, match="no theta"):
        P.theta_of([[0, 1, 0], [0, 0, 0], [0, 0, 0]])


def test_random_in_degree_bounds_and_seed():
    from drake_coop.graphs import random_in_degree

    G = random_in_degree(30, 3, 7, weight_range=(0.1, 1.0))
    deg = G.topology().sum(axis=1)
    assert deg.min() >= 1 and deg.max() <= 3
    assert G == random_in_degree(30, 3, 7, weight_range=(0.1, 1.0))
    assert random_in_degree(4, 9, 0).topology().sum(axis=1).max() <= 3  # capped at N - 1
    with pytest.raises(GraphError, match="min_in_degree"):
        random_in_degree(5, 1, 0, min_in_degree=2)
    with pytest.raises(DimensionError, match="seed_or_rng"):
        random_in_degree(5, 2, None)
