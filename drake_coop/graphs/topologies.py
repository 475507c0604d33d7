"""Standard topologies: directed path and cycle, complete graph, edge lists, random graphs.

Nodes are numbered from 0; ``a[i, j]`` is the weight of the edge ``j -> i`` (see
:mod:`drake_coop.graphs.graph`).
"""

from __future__ import annotations

import numbers

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.graphs.graph import Graph, GraphError

__all__ = ["directed_path", "directed_cycle", "complete", "from_edges", "random_graph", "random_in_degree"]


def _n_nodes(N, what) -> int:
    if isinstance(N, bool) or not isinstance(N, numbers.Integral) or int(N) < 1:
        raise DimensionError(f"{what}: the number of nodes N must be a positive integer, got {N!r}")
    return int(N)


def _weight(weight, what) -> float:
    w = float(weight)
    if not np.isfinite(w) or w <= 0:
        raise GraphError(f"{what}: weight must be finite and > 0, got {weight!r}")
    return w


def _rng(seed_or_rng, what) -> np.random.Generator:
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    if isinstance(seed_or_rng, numbers.Integral) and not isinstance(seed_or_rng, bool):
        return np.random.default_rng(int(seed_or_rng))
    raise DimensionError(f"{what}: seed_or_rng must be an int seed or a numpy.random.Generator, "
                         f"got {type(seed_or_rng).__name__}")


def directed_path(N: int, weight: float = 1.0) -> Graph:
    """Directed path ``0 -> 1 -> ... -> N-1`` (``a[k+1, k] = weight``), ``N - 1`` edges.

    Examples
    --------
    >>> directed_path(3).edges()
    [(0, 1, 1.0), (1, 2, 1.0)]
    """
    N, w = _n_nodes(N, "directed_path"), _weight(weight, "directed_path")
    A = np.zeros((N, N))
    k = np.arange(N - 1)
    A[k + 1, k] = w
    return Graph(A, name=f"directed path ({N})")


def directed_cycle(N: int, weight: float = 1.0) -> Graph:
    """Directed cycle ``0 -> 1 -> ... -> N-1 -> 0``; ``N`` edges for ``N >= 2`` (none for N = 1).

    Examples
    --------
    >>> directed_cycle(3).edges()
    [(0, 1, 1.0), (1, 2, 1.0), (2, 0, 1.0)]
    """
    N, w = _n_nodes(N, "directed_cycle"), _weight(weight, "directed_cycle")
    A = np.zeros((N, N))
    if N >= 2:
        k = np.arange(N)
        A[(k + 1) % N, k] = w
    return Graph(A, name=f"directed cycle ({N})")


def complete(N: int, weight: float = 1.0) -> Graph:
    """Complete digraph: every ordered pair ``j != i`` has an edge, ``N (N - 1)`` edges.

    Examples
    --------
    >>> complete(3).n_edges
    6
    """
    N, w = _n_nodes(N, "complete"), _weight(weight, "complete")
    return Graph(w * (np.ones((N, N)) - np.eye(N)), name=f"complete ({N})")


def from_edges(N: int, edges) -> Graph:
    """A graph from an edge list of ``(j, i)`` (weight 1) or ``(j, i, w)``, 0-based, ``j -> i``.

    Raises
    ------
    DimensionError
        On a node index outside ``0..N-1`` or a malformed edge.
    GraphError
        On a self loop, a repeated edge or a negative weight.

    Examples
    --------
    >>> from_edges(3, [(0, 1), (2, 1, 0.5)]).adjacency[1]
    array([1. , 0. , 0.5])
    """
    N = _n_nodes(N, "from_edges")
    A = np.zeros((N, N))
    seen = set()
    for k, e in enumerate(edges):
        e = tuple(e)
        if len(e) not in (2, 3):
            raise DimensionError(f"from_edges: edge {k} must be (j, i) or (j, i, w), got {e!r}")
        j, i = e[0], e[1]
        for nm, v in (("source", j), ("target", i)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 0 <= int(v) < N:
                raise DimensionError(f"from_edges: edge {k} {e!r}: {nm} {v!r} is not a node in 0..{N - 1}")
        j, i = int(j), int(i)
        w = float(e[2]) if len(e) == 3 else 1.0
        if i == j:
            raise GraphError(f"from_edges: edge {k} {e!r} is a self loop on node {i}")
        if (j, i) in seen:
            raise GraphError(f"from_edges: edge {k} {e!r}: edge {j} -> {i} is given twice")
        if not np.isfinite(w) or w < 0:
            raise GraphError(f"from_edges: edge {k} {e!r}: weight must be finite and >= 0")
        seen.add((j, i))
        A[i, j] = w
    return Graph(A)


def random_graph(N: int, p: float, seed_or_rng, weight_range=(0.0, 1.0)) -> Graph:
    """Random digraph: each ordered pair ``j != i`` is an edge with probability ``p``, its weight
    uniform in ``weight_range``.

    Parameters
    ----------
    N : int
    p : float
        Edge probability in [0, 1].
    seed_or_rng : int or numpy.random.Generator
        Required: the only source of randomness.
    weight_range : (float, float)
        ``0 <= low <= high``; with ``low = 0`` a drawn weight of exactly 0 means no edge.

    Examples
    --------
    >>> random_graph(4, 0.5, seed_or_rng=1) == random_graph(4, 0.5, seed_or_rng=1)
    True
    """
    N = _n_nodes(N, "random_graph")
    p = float(p)
    if not 0.0 <= p <= 1.0:
        raise GraphError(f"random_graph: edge probability p must be in [0, 1], got {p}")
    rng = _rng(seed_or_rng, "random_graph")
    try:
        lo, hi = (float(x) for x in weight_range)
    except (TypeError, ValueError):
        raise DimensionError(f"random_graph: weight_range must be (low, high), got {weight_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0 or lo > hi:
        raise GraphError(f"random_graph: weight_range must satisfy 0 <= low <= high, got {weight_range!r}")
    mask = rng.random((N, N)) < p
    W = rng.uniform(lo, hi, size=(N, N))
    A = np.where(mask, W, 0.0)
    np.fill_diagonal(A, 0.0)
    return Graph(A, name=f"random ({N}, p={p:g})")


def random_in_degree(N: int, max_in_degree: int, seed_or_rng, weight_range=(0.0, 1.0),
                     min_in_degree: int = 1) -> Graph:
    """Sparse random digraph: every node receives from ``d`` distinct other nodes, ``d`` uniform in
    ``min_in_degree .. max_in_degree`` (capped at ``N - 1``), weights uniform in ``weight_range``.

    Parameters
    ----------
    N : int
    max_in_degree, min_in_degree : int
        ``0 <= min_in_degree <= max_in_degree``.
    seed_or_rng : int or numpy.random.Generator
        Required: the only source of randomness.
    weight_range : (float, float)
        ``0 < low <= high`` is needed for every drawn edge to exist; ``low = 0`` may drop edges.

    Examples
    --------
    >>> G = random_in_degree(10, 3, seed_or_rng=0, weight_range=(0.1, 1.0))
    >>> bool((G.topology().sum(axis=1) <= 3).all() and (G.topology().sum(axis=1) >= 1).all())
    True
    """
    N = _n_nodes(N, "random_in_degree")
    for nm, d in (("max_in_degree", max_in_degree), ("min_in_degree", min_in_degree)):
        if isinstance(d, bool) or not isinstance(d, numbers.Integral) or int(d) < 0:
            raise DimensionError(f"random_in_degree: {nm} must be an integer >= 0, got {d!r}")
    hi_d, lo_d = min(int(max_in_degree), N - 1), min(int(min_in_degree), N - 1)
    if lo_d > hi_d:
        raise GraphError(f"random_in_degree: min_in_degree {min_in_degree} > max_in_degree {max_in_degree}")
    rng = _rng(seed_or_rng, "random_in_degree")
    lo, hi = (float(x) for x in weight_range)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0 or lo > hi:
        raise GraphError(f"random_in_degree: weight_range must satisfy 0 <= low <= high, got {weight_range!r}")
    A = np.zeros((N, N))
    for i in range(N):
        d = int(rng.integers(lo_d, hi_d + 1))
        others = np.array([j for j in range(N) if j != i])
        js = rng.choice(others, size=d, replace=False) if d else np.zeros(0, int)
        A[i, js] = rng.uniform(lo, hi, d)
    return Graph(A, name=f"random in-degree <= {max_in_degree} ({N})")
