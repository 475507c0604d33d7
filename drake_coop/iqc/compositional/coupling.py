"""The coupling condition of the compositional certificate and its sparse decomposition.

The supply signals of agent ``i`` are ``s_i = [zeta_i; z_i; w1_i]`` with ``zeta_i`` the spatial
outputs of its in-neighbours, so ``s_i = E_i g`` for the global vector ``g = [z_1; ...; z_N;
w1_1; ...; w1_N]`` and a 0/1 selection ``E_i``. The supplies compose when

    F(Q) = sum_i E_i' Q_i E_i  <=  0          (the coupling LMI, size N n_z + sum n_w1).

``F`` is sparse: an entry ``(p, q)`` is structurally nonzero only if ``p`` and ``q`` are supply
signals of the same agent, so its pattern is the union of the cliques ``C_i = supp(E_i)``. The
coupling LMI is decomposed over a set of cliques ``c`` that cover this pattern:
``F = sum_c E_c' T_c E_c`` with ``T_c <= 0`` (an entry shared by several cliques is split among
them by free variables that sum to zero; an entry of one clique is the entry of F). Any such
decomposition proves ``F <= 0``; it is also necessary (Agler, Helton, McCullough, Rodman 1988;
Grone et al. 1984) when the cliques are those of a *chordal* pattern containing F's:

* ``"dense"``: one LMI on F itself (exact; size N n_z + sum n_w1);
* ``"chordal"``: the maximal cliques of a chordal extension of the pattern, by greedy
  minimum-degree elimination (exact; small when the graph is tree-like, e.g. a directed path);
* ``"agents"``: the cliques ``C_i`` themselves, one per agent (sufficient; exact whenever the
  pattern with these cliques is chordal, e.g. on a directed path; always of size
  ``(in-degree + 1) n_z + n_w1`` -- the decomposition that scales, and the one ADMM uses).

Examples
--------
A directed path 1 -> 2 -> 3 with scalar signals: agent 2's supply signals are ``[z_1; z_2; w1_2]``.

>>> st = coupling_structure([(), (1,), (2,)], n_z=1, n_w1=[1, 1, 1], decomposition="agents")
>>> [s.tolist() for s in st.supports]
[[0, 3], [0, 1, 4], [1, 2, 5]]
>>> st.max_clique, len(st.shared)
(3, 2)
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import DimensionError
from drake_coop.lmi import AffineMatrix

__all__ = ["CouplingStructure", "coupling_structure", "DECOMPOSITIONS", "chordal_cliques"]

DECOMPOSITIONS = ("dense", "chordal", "agents")


@dataclass
class CouplingStructure:
    """Supports, cliques and entry ownership of a coupling LMI (module docstring).

    Attributes
    ----------
    n_total : int
        Size of the global vector ``g``.
    supports : list of ndarray
        Per agent, the global indices of ``s_i = [zeta_i; z_i; w1_i]`` in that order.
    cliques : list of ndarray
        Sorted global indices of each clique.
    decomposition : str
        ``"dense"``, ``"chordal"`` or ``"agents"``.
    """

    n_total: int
    supports: list
    cliques: list
    decomposition: str
    #: per clique: local (u, v), u <= v, of entries owned by it (F's value goes there)
    owned: list = field(default_factory=list, repr=False)
    #: per shared entry: the list of (clique, u, v) holding it
    shared: list = field(default_factory=list, repr=False)

    @property
    def max_clique(self) -> int:
        return max((c.size for c in self.cliques), default=0)

    def coupling_matrix(self, Qs) -> np.ndarray:
        """``F(Q) = sum_i E_i' Q_i E_i`` (dense) at numeric supply matrices."""
        F = np.zeros((self.n_total, self.n_total))
        for supp, Q in zip(self.supports, Qs):
            F[np.ix_(supp, supp)] += Q
        return 0.5 * (F + F.T)

    def coupling_sparse(self, Qs) -> sp.csr_matrix:
        """``F(Q)`` as a sparse matrix."""
        rows, cols, vals = [], [], []
        for supp, Q in zip(self.supports, Qs):
            r, c = np.meshgrid(supp, supp, indexing="ij")
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(0.5 * (Q + Q.T).ravel())
        if not rows:
            return sp.csr_matrix((self.n_total, self.n_total))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(self.n_total, self.n_total))

    def assemble(self, Ts) -> sp.csr_matrix:
        """``sum_c E_c' T_c E_c`` (sparse) for numeric clique matrices."""
        rows, cols, vals = [], [], []
        for cl, T in zip(self.cliques, Ts):
            r, c = np.meshgrid(cl, cl, indexing="ij")
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(0.5 * (T + T.T).ravel())
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(self.n_total, self.n_total))


def _block_layout(in_neighbors, n_z, n_w1):
    N = len(in_neighbors)
    zoff = [j * n_z for j in range(N)]
    woff = np.cumsum([N * n_z] + list(n_w1))[:-1]
    supports = []
    for i in range(N):
        parts = [np.arange(zoff[j - 1], zoff[j - 1] + n_z) for j in in_neighbors[i]]
        parts.append(np.arange(zoff[i], zoff[i] + n_z))
        parts.append(np.arange(woff[i], woff[i] + n_w1[i]))
        supports.append(np.concatenate(parts).astype(int))
    return supports, int(N * n_z + sum(n_w1))


def chordal_cliques(adjacency: list, weights=None) -> list:
    """Maximal cliques of a chordal extension of an undirected graph, by greedy minimum-degree
    elimination (ties by the smallest node).

    Parameters
    ----------
    adjacency : list of set of int
        ``adjacency[k]``: the neighbours of node ``k``.

    Returns
    -------
    list of sorted lists of nodes
        Every edge of the graph lies in one of them; each is maximal.

    Examples
    --------
    >>> sorted(chordal_cliques([{1}, {0, 2}, {1}]))      # a path is chordal: its edges
    [[0, 1], [1, 2]]
    >>> sorted(chordal_cliques([{1, 3}, {0, 2}, {1, 3}, {0, 2}]))   # a 4-cycle gets a chord
    [[0, 1, 3], [1, 2, 3]]
    """
    adj = [set(a) for a in adjacency]
    n = len(adj)
    alive = [True] * n
    heap = [(len(adj[k]), k) for k in range(n)]
    heapq.heapify(heap)
    cliques = []
    while heap:
        deg, k = heapq.heappop(heap)
        if not alive[k] or deg != len(adj[k]):
            continue
        nb = adj[k]
        cliques.append(sorted(nb | {k}))
        for a in nb:
            adj[a].discard(k)
            new = nb - {a} - adj[a]
            if new:
                adj[a] |= new
            heapq.heappush(heap, (len(adj[a]), a))
        alive[k] = False
        adj[k] = set()
    # keep the maximal ones
    sets = [set(c) for c in cliques]
    order = sorted(range(len(sets)), key=lambda i: -len(sets[i]))
    kept = []
    for i in order:
        if not any(sets[i] <= sets[j] for j in kept):
            kept.append(i)
    return [sorted(sets[i]) for i in sorted(kept)]


def coupling_structure(in_neighbors, n_z: int, n_w1, decomposition: str = "agents") -> CouplingStructure:
    """The :class:`CouplingStructure` of agents with the given in-neighbours (1-based tuples),
    spatial size ``n_z`` and performance input sizes ``n_w1`` (one per agent)."""
    if decomposition not in DECOMPOSITIONS:
        raise DimensionError(f"compositional: decomposition must be one of {DECOMPOSITIONS}, got {decomposition!r}")
    supports, n_total = _block_layout(in_neighbors, n_z, list(n_w1))
    N = len(in_neighbors)
    if decomposition == "dense":
        cliques = [np.arange(n_total)]
    elif decomposition == "agents":
        cliques = [np.array(sorted(s)) for s in supports]
    else:
        # block graph: nodes 0..N-1 the z blocks, N..2N-1 the w1 blocks (absent when empty)
        adj = [set() for _ in range(2 * N)]
        for i, nb in enumerate(in_neighbors):
            members = [j - 1 for j in nb] + [i] + ([N + i] if n_w1[i] else [])
            for a in members:
                adj[a] |= set(members) - {a}
        used = [k for k in range(2 * N) if k < N or n_w1[k - N]]
        remap = {k: r for r, k in enumerate(used)}
        blocks = chordal_cliques([{remap[b] for b in adj[k]} for k in used])
        zoff = [j * n_z for j in range(N)]
        woff = np.cumsum([N * n_z] + list(n_w1))[:-1]

        def scalars(r):
            k = used[r]
            return np.arange(zoff[k], zoff[k] + n_z) if k < N else np.arange(woff[k - N], woff[k - N] + n_w1[k - N])

        cliques = [np.sort(np.concatenate([scalars(r) for r in cl])).astype(int) for cl in blocks]
    st = CouplingStructure(n_total, supports, cliques, decomposition)
    _ownership(st)
    return st


def _ownership(st: CouplingStructure) -> None:
    """Owner clique of every pattern entry and the list of entries shared by several cliques."""
    pattern = set()
    for supp in st.supports:
        s = np.sort(supp)
        ii, jj = np.triu_indices(s.size)
        pattern.update(zip(s[ii].tolist(), s[jj].tolist()))
    holders: dict = {}
    for c, cl in enumerate(st.cliques):
        ii, jj = np.triu_indices(cl.size)
        for u, v in zip(ii.tolist(), jj.tolist()):
            holders.setdefault((int(cl[u]), int(cl[v])), []).append((c, u, v))
    missing = [e for e in pattern if e not in holders]
    if missing:
        raise DimensionError(f"compositional: the cliques do not cover the coupling pattern (entry {missing[0]})")
    st.owned = [[] for _ in st.cliques]
    st.shared = []
    for e, hs in holders.items():
        if e in pattern:
            c, u, v = hs[0]
            st.owned[c].append((u, v, e))
        if len(hs) > 1:
            st.shared.append(hs)


def clique_expressions(prob, st: CouplingStructure, Q_vars, *, tag: str = "") -> list:
    """AffineMatrix ``T_c`` of every clique in ``prob``: the owned entries of ``F(Q)`` (from the
    symmetric supply variables ``Q_vars``, one AffineMatrix per agent) plus split variables on the
    shared entries, which are constrained to sum to zero. Returns the list of ``T_c``."""
    # where each global pair (p, q) gets its value: sum over agents of Q_i[pos_i(p), pos_i(q)]
    contrib: dict = {}
    for i, supp in enumerate(st.supports):
        for a, p in enumerate(supp.tolist()):
            for b, q in enumerate(supp.tolist()):
                if p <= q:
                    contrib.setdefault((p, q), []).append((i, a, b))
    nv0 = prob.num_vars
    n_split = sum(len(hs) for hs in st.shared)
    split = prob.full(1, n_split, f"split{tag}") if n_split else None
    split_idx = prob.variables[f"split{tag}"].indices if n_split else None
    # the Q entries are affine in prob's variables: read their (row -> coefficient) data once
    Qc = [Q.coef.tocsr() for Q in Q_vars]
    Qn = [Q.shape[0] for Q in Q_vars]
    N = prob.num_vars
    per = [([], [], []) for _ in st.cliques]   # rows, cols, vals of each T_c's coef
    for c, entries in enumerate(st.owned):
        m = st.cliques[c].size
        rows, cols, vals = per[c]
        for u, v, (p, q) in entries:
            for i, a, b in contrib.get((p, q), ()):
                r = Qc[i][a * Qn[i] + b]
                for rr in ({u * m + v, v * m + u}):
                    rows.append(np.full(r.nnz, rr))
                    cols.append(r.indices)
                    vals.append(r.data)
    eq_rows, eq_cols, k = [], [], 0
    for e, hs in enumerate(st.shared):
        for (c, u, v) in hs:
            m = st.cliques[c].size
            col = split_idx[k]
            rows, cols, vals = per[c]
            for rr in ({u * m + v, v * m + u}):
                rows.append(np.array([rr]))
                cols.append(np.array([col]))
                vals.append(np.array([1.0]))
            eq_rows.append(e)
            eq_cols.append(col)
            k += 1
    Ts = []
    for c, (rows, cols, vals) in enumerate(per):
        m = st.cliques[c].size
        if rows:
            coef = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                 shape=(m * m, N))
        else:
            coef = sp.csr_matrix((m * m, N))
        Ts.append(AffineMatrix(np.zeros((m, m)), coef, prob))
    if st.shared:
        E = sp.csr_matrix((np.ones(len(eq_rows)), (eq_rows, eq_cols)), shape=(len(st.shared), N))
        prob.add_linear(AffineMatrix(np.zeros((len(st.shared), 1)), E, prob), "==", 0.0, name=f"splits sum to zero{tag}")
    del nv0, split
    return Ts


def clique_values(st: CouplingStructure, Qs, split) -> list:
    """Numeric ``T_c`` from numeric supply matrices and split values (the order of
    :func:`clique_expressions`)."""
    F = st.coupling_sparse(Qs).tolil()
    Ts = []
    for c, cl in enumerate(st.cliques):
        T = np.zeros((cl.size, cl.size))
        for u, v, (p, q) in st.owned[c]:
            T[u, v] = T[v, u] = F[p, q]
        Ts.append(T)
    k = 0
    for hs in st.shared:
        for (c, u, v) in hs:
            Ts[c][u, v] += split[k]
            if u != v:
                Ts[c][v, u] += split[k]
            k += 1
    return Ts
