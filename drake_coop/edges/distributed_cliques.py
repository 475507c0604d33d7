"""cG's inequality on sparse graphs: one small block per node instead of one block of size N n_z.

cG's spatial inequality (4.24), ``-(Y22^ + He(Y12^' U) + U' Y11^ U) <= 0`` with ``U = Upsilon kron I``,
is a sum of per-node terms (``n_z = 1`` for brevity; blocks of ``n_z`` in general)::

    Y22^ + He(Y12^' U) + U' Y11^ U  =  sum_i E_i' Q_i E_i,    Q_i = L_i' [[Y11_i, Y12_i], [Y12_i', Y22_i]] L_i,

where ``E_i`` picks the agents of the *clique* ``C_i = {i} + in-neighbours of i`` and
``L_i = [u_i; e_i]`` maps ``z_{C_i}`` to ``[w_i; z_i]`` (``u_i``: row i of U on ``C_i``, ``e_i``: the
selector of ``z_i``). So cG's matrix has the nonzero pattern of ``U + U' + U'U`` and every term lives on
one clique. The inequality holds if there are exchange matrices ``R_i`` on the cliques with
``sum_i E_i' R_i E_i = 0`` (entries shared by several cliques move between them; the others are zero)
and ``Q_i + R_i >= 0`` for every i: N LMIs of size ``|C_i| n_z`` (4 for in-degree 3) and a sparse
equality, instead of one LMI of size ``N n_z``. This is the clique decomposition of a sparse
semidefinite cone (Agler, Helton, McCullough & Rodman 1988; Vandenberghe & Andersen, *Chordal Graphs
and Semidefinite Optimization*, 2015): exact when the pattern is chordal with the ``C_i`` among its
cliques (the directed path: a tridiagonal pattern), an inner (sufficient, possibly conservative)
approximation otherwise (a cycle, a random digraph), *without* the chordal extension whose cliques grow
like N on random digraphs. Either way it is sound: every certificate re-checks the full N x N matrix by
eigenvalues (:meth:`~drake_coop.edges.distributed_certify.DistributedCertificate.verify`).

Theorem 4.3.2's channel ``U'U <= g I`` splits the same way: ``g I - U'U = sum_i E_i'(g e_i'e_i - u_i'u_i)E_i``.

With Upsilon variable (loop 2, ``Y11`` fixed) each node's block is a small BMI in ``(u_i, Y12_i)``,
split exactly like the full block ("young" split, :func:`~drake_coop.edges.distributed_lmi.formulation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import OptionError
from drake_coop.lmi import AffineMatrix, Bmi, split_quadratic
from drake_coop.lmi.problem import LmiConstraint

__all__ = ["CliqueCover", "SyntheticForm", "choose_cover", "declare_exchange", "add_fixed_cliques", "clique_bmis",
           "append_lmi", "lmi_constraint", "LmiData", "fixed_clique_lmis", "exchange_sums"]

#: how cG's inequality is written: one block, per-node cliques, or chosen by size
SyntheticForm = Literal["auto", "full", "cliques"]
_FORMS = ("auto", "full", "cliques")


@dataclass(frozen=True)
class CliqueCover:
    """Per-node cliques ``C_i = (i, in-neighbours...)`` of a topology and the shared entries.

    ``shared[i]``: ``(p, q, r)`` -- local scalar positions ``p <= q`` of clique i carried by exchange
    variable ``r``; ``groups``: for every entry shared by several cliques, its exchange variables
    (which sum to zero).
    """

    n: int
    n_z: int
    cliques: tuple
    shared: tuple
    groups: tuple

    @property
    def n_exchange(self) -> int:
        return sum(len(s) for s in self.shared)

    @property
    def sizes(self) -> tuple:
        return tuple(len(c) * self.n_z for c in self.cliques)

    @classmethod
    def of(cls, edges, n_z: int) -> "CliqueCover":
        """The cover of an :class:`~drake_coop.edges.distributed_lmi.EdgeSet`."""
        ins = [[] for _ in range(edges.n)]
        for i, j in edges.edges:
            ins[i].append(j)
        cliques = tuple((i, *sorted(set(ins[i]))) for i in range(edges.n))
        where = {}
        for c, C in enumerate(cliques):
            glob = [a * n_z + al for a in C for al in range(n_z)]
            for p in range(len(glob)):
                for q in range(p, len(glob)):
                    key = (min(glob[p], glob[q]), max(glob[p], glob[q]))
                    where.setdefault(key, []).append((c, p, q))
        shared = [[] for _ in cliques]
        groups = []
        r = 0
        for members in where.values():
            if len(members) < 2:
                continue
            grp = []
            for c, p, q in members:
                shared[c].append((p, q, r))
                grp.append(r)
                r += 1
            groups.append(tuple(grp))
        # exchange indices numbered clique by clique (contiguous per clique)
        order = {}
        k = 0
        for s in shared:
            for _, _, rr in s:
                order[rr] = k
                k += 1
        shared = tuple(tuple((p, q, order[rr]) for p, q, rr in s) for s in shared)
        groups = tuple(tuple(order[rr] for rr in g) for g in groups)
        return cls(edges.n, int(n_z), cliques, shared, groups)

    def cost_ratio(self) -> float:
        """``sum_i |C_i|^3 / N^3`` (in scalars): interior-point work of the cliques against one block."""
        full = float(self.n * self.n_z) ** 3
        return float(sum(float(s) ** 3 for s in self.sizes)) / full if full else 1.0


def choose_cover(edges, n_z: int, form: str = "auto") -> CliqueCover | None:
    """The cover to use (None: one full block). ``"auto"``: cliques when they cost at most an
    eighth of the full block (sparse graphs from about N = 16), the full block otherwise."""
    if form not in _FORMS:
        raise OptionError(f"distributed synthesis: synthetic must be one of {_FORMS}, got {form!r}")
    if form == "full":
        return None
    cover = CliqueCover.of(edges, n_z)
    if form == "cliques" or cover.cost_ratio() <= 0.125:
        return cover
    return None


class LmiData:
    """Symmetric LMI data ``F0 + sum_k x_k F_k`` of size n accumulated entry by entry (no sparse
    algebra: the per-node blocks are tiny and there are N of them)."""

    def __init__(self, n: int):
        self.n = n
        self.const = np.zeros((n, n))
        self.rows, self.cols, self.vals = [], [], []

    def add(self, index: int, M: np.ndarray, offset: int = 0):
        """``x_index * M`` placed at rows/cols ``offset ...`` (M square)."""
        r, c = np.nonzero(M)
        if r.size:
            self.rows.append((r + offset) * self.n + (c + offset))
            self.cols.append(np.full(r.size, int(index)))
            self.vals.append(M[r, c])

    def add_block(self, index: int, B: np.ndarray, row0: int, col0: int):
        """``x_index * B`` at block (row0, col0) and its transpose at (col0, row0)."""
        r, c = np.nonzero(B)
        if r.size:
            self.rows += [(r + row0) * self.n + (c + col0), (c + col0) * self.n + (r + row0)]
            self.cols += [np.full(r.size, int(index))] * 2
            self.vals += [B[r, c], B[r, c]]

    def affine(self, prob) -> AffineMatrix:
        if self.rows:
            coef = sp.csr_matrix((np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
                                 shape=(self.n * self.n, prob.num_vars))
        else:
            coef = sp.csr_matrix((self.n * self.n, prob.num_vars))
        return AffineMatrix(self.const, coef, prob)


def lmi_constraint(prob, F: AffineMatrix, sense: str, margin: float, name: str) -> LmiConstraint:
    """A symmetric affine ``F`` as an LMI of ``prob`` (normalized as ``LmiProblem.add_lmi`` does), without
    re-checking its symmetry (data built symmetric) and without adding it."""
    G = -F if sense == "<=" else F
    if margin:
        G = AffineMatrix(G.const - margin * np.eye(G.shape[0]), G.coef, prob)
    return LmiConstraint(name, G, float(margin), sense)


def append_lmi(prob, F: AffineMatrix, sense: str, margin: float, name: str):
    """Add a symmetric affine ``F`` as an LMI without re-checking its symmetry (data built symmetric)."""
    prob.lmis.append(lmi_constraint(prob, F, sense, margin, name))


def _unit(n: int, p: int, q: int) -> np.ndarray:
    E = np.zeros((n, n))
    E[p, q] += 1.0
    if p != q:
        E[q, p] += 1.0
    return E


def _rate_entries(prob, c: int, nz: int, free_y11: bool) -> list:
    """``(a, b, index)``: variable ``index`` multiplies ``E_ab + E_ba`` in ``[[Y11, Y12], [Y12', Y22]]``."""
    out = []
    iu, ju = np.triu_indices(nz)
    if free_y11:
        for k, (p, q) in enumerate(zip(iu, ju)):
            out.append((p, q, prob.variables[f"Y11_{c}"].indices[k]))
    for k in range(nz * nz):
        p, q = divmod(k, nz)
        out.append((p, nz + q, prob.variables[f"Y12_{c}"].indices[k]))
    for k, (p, q) in enumerate(zip(iu, ju)):
        out.append((nz + p, nz + q, prob.variables[f"Y22_{c}"].indices[k]))
    return out


def _add_exchange(F: LmiData, prob, cover: CliqueCover, c: int, var, sign: float = 1.0):
    if var is None:
        return
    base = prob.variables[var].indices
    for p, q, r in cover.shared[c]:
        F.add(base[r], sign * _unit(F.n, p, q))


def _zero_sum(prob, cover: CliqueCover, var: str, name: str):
    if not cover.groups:
        return
    base = prob.variables[var].indices
    rows = np.concatenate([np.full(len(g), k) for k, g in enumerate(cover.groups)])
    cols = np.concatenate([base[list(g)] for g in cover.groups])
    coef = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(len(cover.groups), prob.num_vars))
    prob.add_linear(AffineMatrix(np.zeros((len(cover.groups), 1)), coef, prob), "==", 0.0, name=name)


def _selector(cover: CliqueCover, c: int) -> np.ndarray:
    """``e_c``: picks z_c (the first agent of its clique)."""
    nz, k = cover.n_z, cover.sizes[c]
    E = np.zeros((nz, k))
    E[:, :nz] = np.eye(nz)
    return E


def _row_numeric(cover: CliqueCover, c: int, U: np.ndarray) -> np.ndarray:
    """``u_c``: row c of Upsilon kron I on the clique's agents."""
    return np.kron(U[c, list(cover.cliques[c])].reshape(1, -1), np.eye(cover.n_z))


def _row_affine(prob, cover: CliqueCover, c: int, edges, vname: str) -> AffineMatrix:
    nz, k = cover.n_z, cover.sizes[c]
    pos = {a: t for t, a in enumerate(cover.cliques[c])}
    base = prob.variables[vname].indices
    rows, cols = [], []
    for e, (i, j) in enumerate(edges.edges):
        if i != c:
            continue
        for al in range(nz):
            rows.append(al * k + pos[j] * nz + al)
            cols.append(base[e])
    coef = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(nz * k, prob.num_vars))
    return AffineMatrix(np.zeros((nz, k)), coef, prob)


def _y12_row(prob, cover: CliqueCover, c: int) -> AffineMatrix:
    """``Y12_c e_c`` (n_z x |C_c| n_z)."""
    nz, k = cover.n_z, cover.sizes[c]
    base = prob.variables[f"Y12_{c}"].indices
    rows = [p * k + q for p in range(nz) for q in range(nz)]
    coef = sp.csr_matrix((np.ones(nz * nz), (rows, base[: nz * nz])), shape=(nz * k, prob.num_vars))
    return AffineMatrix(np.zeros((nz, k)), coef, prob)


def declare_exchange(prob, cover: CliqueCover, channel: str) -> tuple:
    """Declare the exchange vectors ``R`` (and ``Rc`` for Theorem 4.3.2's channel); names or None."""
    if cover.n_exchange == 0:
        return None, None
    prob.full(cover.n_exchange, 1, "R")
    if channel == "theorem":
        prob.full(cover.n_exchange, 1, "Rc")
        return "R", "Rc"
    return "R", None


def fixed_clique_lmis(prob, cover: CliqueCover, U, y11, channel: str, names: tuple) -> list:
    """cG's blocks at a fixed Upsilon (certification) as LmiConstraints, not added: ``Q_i + R_i >= 0`` per
    node, and for the "theorem" channel ``g e_i'e_i + Rc_i - u_i'u_i >= 0``. ``y11``: fixed ``Y11_i``
    values, or None (variables ``Y11_i``)."""
    rname, cname = names
    U = np.asarray(U, float)
    nz = cover.n_z
    g = prob.variables["g"].indices[0]
    out = []
    for c in range(cover.n):
        u, e = _row_numeric(cover, c, U), _selector(cover, c)
        L = np.vstack([u, e])
        F = LmiData(cover.sizes[c])
        for a, b, idx in _rate_entries(prob, c, nz, y11 is None):
            M = np.outer(L[a], L[b])
            F.add(idx, M + M.T if a != b else M)
        if y11 is not None:
            F.const += u.T @ np.asarray(y11[c], float).reshape(nz, nz) @ u
        _add_exchange(F, prob, cover, c, rname)
        out.append(lmi_constraint(prob, F.affine(prob), ">=", 0.0, f"synthetic agent, node {c + 1}"))
        if channel == "theorem":
            Ch = LmiData(cover.sizes[c])
            Ch.const = -(u.T @ u)
            Ch.add(g, e.T @ e)
            _add_exchange(Ch, prob, cover, c, cname)
            out.append(lmi_constraint(prob, Ch.affine(prob), ">=", 0.0, f"synthetic agent channel, node {c + 1}"))
    return out


def exchange_sums(prob, cover: CliqueCover, names: tuple):
    """The exchange variables of every shared entry sum to zero (and those of the channel's)."""
    rname, cname = names
    if rname:
        _zero_sum(prob, cover, rname, "exchange sums")
    if cname:
        _zero_sum(prob, cover, cname, "channel exchange sums")


def add_fixed_cliques(prob, cover: CliqueCover, U, y11, channel: str, names: tuple):
    """cG's blocks at a fixed Upsilon (:func:`fixed_clique_lmis`) added to ``prob``, with the exchange sums."""
    prob.lmis.extend(fixed_clique_lmis(prob, cover, U, y11, channel, names))
    exchange_sums(prob, cover, names)


def _node_bmi(prob, cover: CliqueCover, c: int, u, y11, eps: float, rname, bmi_margin: float) -> Bmi:
    nz, k = cover.n_z, cover.sizes[c]
    ye = _y12_row(prob, cover, c)
    S = -np.asarray(y11[c], float).reshape(nz, nz)
    convex, concave = split_quadratic(u, S + eps * np.eye(nz))
    convex = convex + [(1.0 / math.sqrt(eps)) * ye]
    concave = concave + [math.sqrt(eps) * u + (1.0 / math.sqrt(eps)) * ye]
    Z = LmiData(k)
    iu, ju = np.triu_indices(nz)
    for t, (p, q) in enumerate(zip(iu, ju)):
        Z.add(prob.variables[f"Y22_{c}"].indices[t], -_unit(k, p, q))
    _add_exchange(Z, prob, cover, c, rname, -1.0)
    return Bmi(None, None, Z.affine(prob), f"synthetic agent, node {c + 1}", bmi_margin, convex=convex,
               concave=concave)


def clique_bmis(prob, cover: CliqueCover, edges, vname: str, y11, eps: float, channel: str, names: tuple,
                bmi_margin: float = 0.0, with_nodes: bool = True) -> list:
    """Loop 2 (Upsilon variable, Y11 fixed): one BMI per node, ``-(Q_i + R_i) <= 0``, with the "young"
    split of its bilinear term ``-He(e'Y12'u) = eps u'u + e'Y12'Y12 e / eps - (sqrt(eps) u + Y12 e /
    sqrt(eps))'(...)``; the psd-convex parts are kept exactly (Schur), the concave one linearized.
    ``with_nodes=False``: only the channel LMIs and the exchange sums (the nodes' linearizations are
    written directly by :mod:`drake_coop.edges.distributed_sparse`)."""
    rname, cname = names
    nz = cover.n_z
    g = prob.variables["g"].indices[0]
    bmis = []
    for c in range(cover.n):
        k = cover.sizes[c]
        if with_nodes:
            bmis.append(_node_bmi(prob, cover, c, _row_affine(prob, cover, c, edges, vname), y11, eps, rname,
                                  bmi_margin))
        if channel == "theorem":  # [[g e'e + Rc, u'], [u, I]] >= 0
            Ch = LmiData(k + nz)
            Ch.const[k:, k:] = np.eye(nz)
            Ch.add(g, np.pad(_selector(cover, c).T @ _selector(cover, c), (0, nz)))
            _add_exchange(Ch, prob, cover, c, cname)
            base = prob.variables[vname].indices
            pos = {a: t for t, a in enumerate(cover.cliques[c])}
            for e_, (i, j) in enumerate(edges.edges):
                if i == c:
                    B = np.zeros((nz, k))
                    B[:, pos[j] * nz:(pos[j] + 1) * nz] = np.eye(nz)
                    Ch.add_block(base[e_], B, k, 0)
            append_lmi(prob, Ch.affine(prob), ">=", 0.0, f"synthetic agent channel, node {c + 1}")
    if rname:
        _zero_sum(prob, cover, rname, "exchange sums")
    if cname:
        _zero_sum(prob, cover, cname, "channel exchange sums")
    return bmis
