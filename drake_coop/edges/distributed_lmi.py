"""The LMIs of (4.24)/(4.45) over :class:`~drake_coop.lmi.LmiProblem`: per-agent blocks + cG.

Structure. The problem is *one* coupled SDP: the N agent inequalities involve only the agent's
own variables ``(X_i, Y_i)`` and the shared level ``g``; agents are coupled only through cG's
inequality, which involves every ``Y_i`` and the edge weights. We exploit that structure: N small
agent LMIs (``n_x + n_w1 + n_w`` each, 4x4 for (4.46)) and N cones ``X_i >= 0`` (``n_x``)
instead of one lumped ``N n_x``-sized bounded-real LMI, and a single cG block of size
``N n_z`` (Schur-extended to ``3 N n_z`` in the sequential steps) that carries the adjacency.

Variables (declared in this order every call, as the sequential engine requires): per agent
``X{i}``, ``Y12_{i}``, ``Y22_{i}`` and -- when the rates' input weight is free -- ``Y11_{i}``;
then ``v`` (one weight per edge of the fixed topology) when Upsilon is a variable; then ``g``.

Upsilon enters as ``sum_e v_e (E_e kron I)`` over the edges of the topology only, so a zero entry
stays zero by construction; ``v >= 0`` and, by default, every row keeps its sum (the row sums of
Upsilon0: row-normalized stays row-normalized, as (4.48) does). Any digraph is allowed.

With Upsilon fixed every inequality is an LMI (Phase 1 of Algorithm 4). With Upsilon variable,
``Y11`` is fixed (the role of (4.42): cZ22 = -Y11^ is frozen at its current value) and cG's
inequality is the BMI ``X'Y + Y'X + P'P - N'N + Z <= 0`` with ``X = -Y12^``, ``Y = Upsilon``,
``Z = -Y22^`` and ``P'P - N'N = Upsilon'(-Y11^)Upsilon`` -- handed to
:func:`drake_coop.lmi.sequential_lmi`, whose split ``X'Y + Y'X = 1/2(X+Y)'(X+Y) - 1/2(X-Y)'(X-Y)``
with the concave part linearized is (4.39)-(4.41) with ``Q = [[0, I], [I, 0]]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from drake_coop.edges.distributed_cliques import (add_fixed_cliques, append_lmi, clique_bmis, declare_exchange,
                                                  exchange_sums)
from drake_coop.errors import DimensionError, GraphError, OptionError
from drake_coop.lmi import AffineMatrix, Bmi, Formulation, LmiProblem, bmat, he, split_quadratic, sym_bmat

__all__ = ["EdgeSet", "formulation", "agent_templates", "DEFAULT_MARGIN"]

#: strictness of the agents' inequalities and of X_i > 0 (relative to entries of order one)
DEFAULT_MARGIN = 1e-7


@dataclass(frozen=True)
class EdgeSet:
    """The fixed topology: edges ``(i, j)`` (weight ``Upsilon[i, j]``, from j to i) and the
    row sums kept (None: free)."""

    n: int
    edges: tuple
    row_sums: tuple | None

    @classmethod
    def from_adjacency(cls, upsilon0, topology=None, keep_row_sums: bool = True) -> "EdgeSet":
        U = np.asarray(upsilon0, float)
        if U.ndim != 2 or U.shape[0] != U.shape[1]:
            raise DimensionError(f"distributed synthesis: Upsilon0 must be square, got shape {U.shape}")
        if np.any(U < 0) or np.any(np.diag(U) != 0):
            raise GraphError("distributed synthesis: Upsilon0 needs non-negative weights and a zero diagonal")
        mask = (U != 0) if topology is None else np.asarray(topology, bool)
        if mask.shape != U.shape:
            raise DimensionError(f"distributed synthesis: topology mask {mask.shape} != Upsilon0 {U.shape}")
        if np.any(np.diag(mask)):
            raise GraphError("distributed synthesis: the topology may not contain self-loops")
        off = np.argwhere((U != 0) & ~mask)
        if off.size:
            i, j = off[0]
            raise GraphError(f"distributed synthesis: Upsilon0[{i}, {j}] = {U[i, j]:g} is outside the topology")
        edges = tuple((int(i), int(j)) for i, j in np.argwhere(mask))
        rs = tuple(float(s) for s in U.sum(axis=1)) if keep_row_sums else None
        return cls(U.shape[0], edges, rs)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def mask(self) -> np.ndarray:
        """Boolean ``n x n`` mask of the edges."""
        M = np.zeros((self.n, self.n), bool)
        for i, j in self.edges:
            M[i, j] = True
        return M

    def weights(self, upsilon) -> np.ndarray:
        U = np.asarray(upsilon, float)
        return np.array([U[i, j] for i, j in self.edges])

    def matrix(self, v, clip: bool = False) -> np.ndarray:
        """Upsilon from edge weights (``clip``: negatives from solver round-off set to 0 and each
        kept row sum restored exactly)."""
        v = np.asarray(v, float).ravel()
        U = np.zeros((self.n, self.n))
        for (i, j), x in zip(self.edges, v):
            U[i, j] = x
        if clip:
            U = np.maximum(U, 0.0)
            if self.row_sums is not None:
                for i, r in enumerate(self.row_sums):
                    s = U[i].sum()
                    if s > 0:
                        U[i] *= r / s
        return U

    def selector(self, n_z: int, col_offset: np.ndarray, nvar: int) -> sp.csr_matrix:
        """Coefficients of vec(Upsilon kron I_nz) (row-major) in the variables ``v``."""
        n = self.n * n_z
        rows, cols = [], []
        for e, (i, j) in enumerate(self.edges):
            for a in range(n_z):
                rows.append((i * n_z + a) * n + (j * n_z + a))
                cols.append(int(col_offset[e]))
        return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n * n, nvar))


def _blkdiag(blocks):
    N = len(blocks)
    return bmat([[blocks[i] if i == j else None for j in range(N)] for i in range(N)])


# ------------------------------------------------------------------ per-agent LMI templates
# An agent's inequality depends only on its own variables (X_i, Y12_i, Y22_i, Y11_i) and g. Its
# coefficient matrix is built once per distinct agent (a tiny LmiProblem) and placed at the agent's
# variable indices: N identical agents cost one small build, not N chains of sparse products.
_AGENT_VARS = ("X", "Y12", "Y22", "Y11", "g")


def _agent_template(b, nz: int):
    p = LmiProblem("agent template")
    X = p.symmetric(b.n_x, "X")
    Y12 = p.full(nz, nz, "Y12")
    Y22 = p.symmetric(nz, "Y22")
    Y11 = p.symmetric(nz, "Y11")
    g = p.scalar("g")
    m1, nw = b.n_w1, b.n_w
    Yi = sym_bmat([[Y11, Y12], [None, Y22]])
    T1 = sym_bmat([[he(X @ b.A), X @ b.B1, X @ b.B],
                   [None, -g * np.eye(m1), np.zeros((m1, nw))],
                   [None, None, np.zeros((nw, nw))]])
    P, Nm = b.performance_rows(), b.spatial_rows()
    F = (T1 + P.T @ P + Nm.T @ Yi @ Nm).symmetric_part()
    cols = {n: p.variables[n].indices for n in _AGENT_VARS}
    return F.const, sp.csr_matrix(F.coef).tocoo(), cols


def _template_key(b) -> tuple:
    return tuple((M.shape, M.tobytes()) for M in (b.A, b.B1, b.B, b.C1, b.D1, b.E1, b.C, b.F1))


def agent_templates(blocks, nz: int) -> list:
    """One template per agent (shared between agents with equal matrices)."""
    cache, out = {}, []
    for b in blocks:
        key = _template_key(b)
        if key not in cache:
            cache[key] = _agent_template(b, nz)
        out.append(cache[key])
    return out


def _append_lmi(prob, const, coef, sense: str, margin: float, name: str):
    """An LMI given by symmetric data (const, coef over prob's variables), without re-checking it."""
    coef = sp.csr_matrix(coef)
    if coef.shape[1] != prob.num_vars:
        coef = sp.csr_matrix((coef.data, coef.indices, coef.indptr), shape=(coef.shape[0], prob.num_vars))
    append_lmi(prob, AffineMatrix(const, coef, prob), sense, margin, name)


def _place(prob, template, index: dict, y11=None):
    """The template's LMI data at the agent's global variable indices (Y11 folded in when fixed)."""
    const, coo, cols = template
    m = const.shape[0]
    gidx = np.full(max(int(c.max()) for c in cols.values()) + 1, -1)
    for n in _AGENT_VARS:
        if n in index:
            gidx[cols[n]] = index[n]
    const = const.copy()
    if y11 is not None:
        Y = np.asarray(y11, float)
        iu, ju = np.triu_indices(Y.shape[0])
        vals = np.zeros(gidx.size)
        vals[cols["Y11"]] = Y[iu, ju]
        sel = np.isin(coo.col, cols["Y11"])
        np.add.at(const.ravel(), coo.row[sel], coo.data[sel] * vals[coo.col[sel]])
    keep = gidx[coo.col] >= 0
    coef = sp.csr_matrix((coo.data[keep], (coo.row[keep], gidx[coo.col[keep]])), shape=(m * m, prob.num_vars))
    return const, coef


def formulation(blocks, edges: EdgeSet, *, upsilon=None, y11=None, channel: str = "sound",
                margin: float = DEFAULT_MARGIN, bmi_margin: float = 0.0, split: str = "young",
                epsilon: float = 1.0, cover=None, node_bmis: bool = True):
    """The ``formulate(prob)`` callable of (4.24).

    Parameters
    ----------
    blocks : list of AgentBlocks
    edges : EdgeSet
    upsilon : array_like, optional
        Fixed adjacency (Phase 1 / certification: all LMIs); None: the edge weights ``v`` are
        variables and ``y11`` must be given.
    y11 : list of arrays, optional
        Fixed ``Y11_i`` (loop 2); None: free variables (only with a fixed ``upsilon``).
    channel : {"sound", "theorem"}
        "theorem" adds cG's own performance channel ``Upsilon'Upsilon <= g I`` (Theorem 4.3.2);
        "sound" leaves it out: the certificate then bounds ``||F_L(G, Upsilon)||_inf`` alone.
    split : {"young", "engine"}
        Convex-concave split of cG's bilinear term (only with Upsilon variable). "engine": the
        engine's ``X'Y + Y'X`` split, (4.39)-(4.40) with ``Q = [[0, I], [I, 0]]``; its Schur block
        is ``3 N n_z``. "young" (default): the scaled split
        ``-He(Y12^' U) = eps U'U + Y12^'Y12^/eps - (sqrt(eps) U + Y12^/sqrt(eps))'(...)``, with
        ``Y12^'Y12^/eps`` (block diagonal) bounded by per-agent epigraph matrices
        ``T_i >= Y12_i'Y12_i/eps`` (small per-agent LMIs) and ``eps U'U`` merged with
        ``U'(-Y11^)U``: cG's Schur block is ``2 N n_z`` (about 10x cheaper per interior-point
        step). Both are inner approximations exact at the iterate ((4.40): the split is not unique).
    epsilon : float
        The scale ``eps`` of the "young" split (fixed during one loop-2 run).
    cover : CliqueCover, optional
        Write cG's inequality as one block per node (:mod:`drake_coop.edges.distributed_cliques`;
        only with the "young" split); None: one block of size ``N n_z``.
    node_bmis : bool
        With a cover and Upsilon variable: return the nodes' BMIs (for
        :func:`drake_coop.lmi.sequential_lmi`); False leaves them to
        :func:`drake_coop.edges.distributed_sparse.sparse_sequential`, which writes their
        linearizations directly. With a cover and Upsilon fixed: False leaves the nodes' LMIs out
        (only the exchange sums; ``upsilon`` then only says that Upsilon is fixed), for
        :class:`~drake_coop.edges.distributed_certify.DistributedCertifier`, which adds them per Upsilon.
    """
    if split not in ("young", "engine"):
        raise OptionError(f"distributed synthesis: split must be one of ('young', 'engine'), got {split!r}")
    if channel not in ("sound", "theorem"):
        raise OptionError(f"distributed synthesis: channel must be one of ('sound', 'theorem'), got {channel!r}")
    if upsilon is None and y11 is None:
        raise DimensionError("distributed synthesis: with Upsilon variable, Y11 must be fixed (loop 2)")
    nz = blocks[0].n_z
    if any(b.n_z != nz or b.n_w != nz for b in blocks):
        raise DimensionError("distributed synthesis: every agent needs the same spatial size n_z = n_w")
    if len(blocks) != edges.n:
        raise DimensionError(f"distributed synthesis: {len(blocks)} agents but a {edges.n}-node topology")
    if cover is not None and upsilon is None and split != "young":
        raise OptionError("distributed synthesis: the per-node form of cG (synthetic='cliques') needs "
                          "split='young'")
    N = len(blocks)
    Ufix = None if upsilon is None else np.kron(np.asarray(upsilon, float), np.eye(nz))
    templates = agent_templates(blocks, nz)
    eps = float(epsilon)

    def formulate(prob):
        Xs, Y12s, Y22s, Y11s = [], [], [], []
        for i, b in enumerate(blocks):
            Xs.append(prob.symmetric(b.n_x, f"X{i}"))
            Y12s.append(prob.full(nz, nz, f"Y12_{i}"))
            Y22s.append(prob.symmetric(nz, f"Y22_{i}"))
            Y11s.append(prob.symmetric(nz, f"Y11_{i}") if y11 is None
                        else AffineMatrix(np.asarray(y11[i], float).reshape(nz, nz), None, prob))
        Ts = ([prob.symmetric(nz, f"T{i}") for i in range(N)]
              if (Ufix is None and split == "young" and cover is None) else [])
        if Ufix is None:
            v = prob.full(edges.n_edges, 1, "v")
            vidx = prob.variables["v"].indices
        names = declare_exchange(prob, cover, channel) if cover is not None else (None, None)
        g = prob.scalar("g")
        gidx = prob.variables["g"].indices
        # ---- agents: (4.24) second inequality and X_i > 0, each its own small LMI
        for i, b in enumerate(blocks):
            index = {"X": prob.variables[f"X{i}"].indices, "Y12": prob.variables[f"Y12_{i}"].indices,
                     "Y22": prob.variables[f"Y22_{i}"].indices, "g": gidx}
            if y11 is None:
                index["Y11"] = prob.variables[f"Y11_{i}"].indices
            const, coef = _place(prob, templates[i], index, None if y11 is None else y11[i])
            _append_lmi(prob, const, coef, "<=", margin, f"agent {i + 1}")
            X = Xs[i]
            _append_lmi(prob, X.const, X.coef, ">=", margin, f"X{i} > 0")
        bmis = []
        if Ufix is not None:
            if cover is not None and node_bmis:
                add_fixed_cliques(prob, cover, np.asarray(upsilon, float), y11, channel, names)
            elif cover is not None:  # the nodes' LMIs are added per Upsilon by the caller
                exchange_sums(prob, cover, names)
            else:
                Y12h, Y22h, Y11h = _blkdiag(Y12s), _blkdiag(Y22s), _blkdiag(Y11s)
                M = -(Y22h + he(Y12h.T @ Ufix) + Ufix.T @ Y11h @ Ufix)
                prob.add_lmi(M.symmetric_part(), "<=", name="synthetic agent")
                if channel == "theorem":
                    prob.add_lmi(Ufix.T @ Ufix - g * np.eye(N * nz), "<=", name="synthetic agent channel")
            proximal = ()
        else:
            if split == "young" and cover is None:
                for i in range(N):  # T_i >= Y12_i' Y12_i / eps
                    prob.add_lmi(sym_bmat([[Ts[i], Y12s[i].T], [None, eps * np.eye(nz)]]), ">=",
                                 name=f"epigraph {i + 1}")
            if cover is not None:
                bmis = clique_bmis(prob, cover, edges, "v", y11, eps, channel, names, bmi_margin, node_bmis)
            else:
                U = AffineMatrix(np.zeros((N * nz, N * nz)), edges.selector(nz, vidx, prob.num_vars), prob)
                Y12h, Y22h = _blkdiag(Y12s), _blkdiag(Y22s)
                from scipy.linalg import block_diag

                S = -block_diag(*[np.asarray(y, float).reshape(nz, nz) for y in y11])  # cZ22 = -Y11^, fixed
                if split == "young":
                    convex, concave = split_quadratic(U, S + eps * np.eye(N * nz))
                    concave = concave + [math.sqrt(eps) * U + (1.0 / math.sqrt(eps)) * Y12h]
                    bmis.append(Bmi(None, None, _blkdiag(Ts) - Y22h, "synthetic agent", bmi_margin,
                                    convex=convex, concave=concave))
                else:
                    convex, concave = split_quadratic(U, S)
                    bmis.append(Bmi(-1.0 * Y12h, U, -1.0 * Y22h, "synthetic agent", bmi_margin, convex=convex,
                                    concave=concave))
                if channel == "theorem":
                    n = N * nz
                    prob.add_lmi(sym_bmat([[g * np.eye(n), U.T], [None, np.eye(n)]]), ">=",
                                 name="synthetic agent channel")
            prob.add_linear(v, ">=", 0.0, name="weights >= 0")
            if edges.row_sums is not None:
                R = np.zeros((N, edges.n_edges))
                for e, (i, j) in enumerate(edges.edges):
                    R[i, e] = 1.0
                keep = R.sum(axis=1) > 0
                prob.add_linear(R[keep] @ v, "==", np.asarray(edges.row_sums)[keep].reshape(-1, 1),
                                name="row sums")
            proximal = ("v",)
        return Formulation(g, bmis, proximal=proximal)

    return formulate
