"""Weighted directed graphs, standard topologies and parametric adjacency matrices.

``adjacency[i, j] = a_ij`` is the weight of the edge from node ``j`` to node ``i`` (node ``i``
receives ``w_i = sum_j a_ij z_j``, (2.12)); weights are non-negative, the diagonal is zero.
"""

from drake_coop.graphs.graph import Graph, GraphError, as_adjacency, kron_expand, laplacian
from drake_coop.graphs.parametric import ParametricAdjacency
from drake_coop.graphs.topologies import (complete, directed_cycle, directed_path, from_edges, random_graph,
                                         random_in_degree)

__all__ = [
    "Graph", "GraphError", "as_adjacency", "kron_expand", "laplacian",
    "ParametricAdjacency",
    "complete", "directed_cycle", "directed_path", "from_edges", "random_graph", "random_in_degree",
]
