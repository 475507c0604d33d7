"""Loop 2 of Algorithm 4 on the per-node form of cG: the sequential LMIs written node by node.

With cG split into one block per node (:mod:`drake_coop.edges.distributed_cliques`), each node's block
is a tiny BMI ``Z_c + sum P'P - sum N'N <= 0`` in its in-edge weights ``u_c`` and ``Y12_c``
(:func:`~drake_coop.edges.distributed_cliques.clique_bmis` states it). This module writes its inner
convex approximation at the iterate directly as LMI data -- the concave part linearized,
``-N'N <= -(N_t'N + N'N_t) + N_t'N_t`` (exact at the iterate), the convex part kept by a Schur
complement::

    [[Z_c - (N_t'N + N'N_t) + N_t'N_t, P'], [P, -I]] <= 0

-- the same subproblem :func:`drake_coop.lmi.sequential_lmi` builds from the BMI by sparse matrix
algebra, without that algebra's per-node cost (N small blocks per step: at N = 48 it took 1 s per step,
against 0.16 s of solver time). The loop is the engine's (accept an iterate only if it satisfies the
original inequalities, stop when g improves by less than ``tol``); the caller checks every iterate
against the original (4.24) (``check``).
"""

from __future__ import annotations

import math
import time

import numpy as np

import scipy.sparse as sp

from drake_coop.edges.distributed_cliques import CliqueCover, LmiData
from drake_coop.errors import InfeasibleError
from drake_coop.lmi import AffineMatrix, Iterate, LmiProblem, LmiWorkspace, SequentialResult, SolveOptions
from drake_coop.lmi.problem import LmiConstraint, upper_triangle

__all__ = ["node_terms", "NodeLinearization", "add_linearized_nodes", "sparse_sequential", "decision_vector"]


def decision_vector(prob, values: dict) -> np.ndarray:
    """The decision vector of ``prob`` from named values (symmetric: upper triangle; full: row-major)."""
    x = np.zeros(prob.num_vars)
    for name, var in prob.variables.items():
        v = np.atleast_2d(np.asarray(values[name], dtype=float))
        if var.kind == "symmetric":
            iu, ju = upper_triangle(var.shape[0])
            x[var.indices] = (0.5 * (v + v.T))[iu, ju]
        else:
            x[var.indices] = v.ravel()
    return x


def node_terms(prob, cover: CliqueCover, edges, c: int, y11, eps: float) -> tuple:
    """Node c's BMI as data: ``(Z, convex, concave)`` with ``Z`` a list of ``(index, k x k)`` and the
    others lists of rows, each row a list of ``(index, r x k)`` coefficient matrices (no constants)."""
    nz, k = cover.n_z, cover.sizes[c]
    pos = {a: t for t, a in enumerate(cover.cliques[c])}
    vb = prob.variables["v"].indices
    u = []
    for e, (i, j) in enumerate(edges.edges):
        if i == c:
            B = np.zeros((nz, k))
            B[:, pos[j] * nz:(pos[j] + 1) * nz] = np.eye(nz)
            u.append((vb[e], B))
    ye = []
    for t, idx in enumerate(prob.variables[f"Y12_{c}"].indices):
        B = np.zeros((nz, k))
        B[divmod(t, nz)] = 1.0
        ye.append((idx, B))
    S = -np.asarray(y11[c], float).reshape(nz, nz) + eps * np.eye(nz)
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    tiny = 1e-14 * max(1.0, float(np.abs(w).max()))
    Dp = np.sqrt(w[w > tiny])[:, None] * V[:, w > tiny].T
    Dm = np.sqrt(-w[w < -tiny])[:, None] * V[:, w < -tiny].T
    se = math.sqrt(eps)
    convex = ([[(i, Dp @ B) for i, B in u]] if Dp.size and u else []) + [[(i, B / se) for i, B in ye]]
    concave = ([[(i, Dm @ B) for i, B in u]] if Dm.size and u else []) + [[(i, se * B) for i, B in u]
                                                                          + [(i, B / se) for i, B in ye]]
    Z = []
    iu, ju = np.triu_indices(nz)
    for t, (p, q) in enumerate(zip(iu, ju)):
        E = np.zeros((k, k))
        E[p, q] -= 1.0
        if p != q:
            E[q, p] -= 1.0
        Z.append((prob.variables[f"Y22_{c}"].indices[t], E))
    return Z, convex, concave


class NodeLinearization:
    """The nodes' inner convex approximations, prepared once per loop-2 run (topology, ``Y11`` and
    ``eps`` fixed): each node's data that do not move with the iterate (``Z``, the exchange terms, the
    Schur blocks of the convex part) and its concave rows; :meth:`at` writes the LMIs at an iterate."""

    def __init__(self, prob, cover: CliqueCover, edges, y11, eps: float, rname, margin: float = 0.0):
        self.prob, self.cover, self.margin = prob, cover, float(margin)
        self.nodes = []
        for c in range(cover.n):
            k = cover.sizes[c]
            Z, convex, concave = node_terms(prob, cover, edges, c, y11, eps)
            rp = sum(row[0][1].shape[0] for row in convex if row)
            F = LmiData(k + rp)
            F.const[k:, k:] = -np.eye(rp)
            for i, E in Z:
                F.add(i, E)
            if rname is not None:
                base = prob.variables[rname].indices
                for p, q, r in cover.shared[c]:
                    E = np.zeros((k, k))
                    E[p, q] -= 1.0
                    if p != q:
                        E[q, p] -= 1.0
                    F.add(base[r], E)
            r0 = k
            for row in convex:
                for i, B in row:
                    F.add_block(i, B, r0, 0)
                r0 += row[0][1].shape[0]
            n = k + rp
            rows = [(np.array([i for i, _ in row], int), np.stack([B for _, B in row])) for row in concave if row]
            pq = (np.arange(k)[:, None] * n + np.arange(k)[None, :]).ravel()
            # every entry the node's LMI can hold (fixed ones, then each concave row's), merged once into
            # a CSR pattern; an iterate only sums its values into that pattern
            rr = [np.concatenate(F.rows) if F.rows else np.zeros(0, int)] + [np.tile(pq, i.size) for i, _ in rows]
            cc = [np.concatenate(F.cols) if F.cols else np.zeros(0, int)] + [np.repeat(i, k * k) for i, _ in rows]
            v0 = np.concatenate(F.vals) if F.vals else np.zeros(0)
            rr, cc = np.concatenate(rr), np.concatenate(cc)
            keys, where = np.unique(rr * prob.num_vars + cc, return_inverse=True)
            r_u, c_u = np.divmod(keys, prob.num_vars)
            indptr = np.concatenate([[0], np.cumsum(np.bincount(r_u, minlength=n * n))])
            self.nodes.append((k, n, F.const, v0, rows, where.ravel(), (c_u, indptr), keys.size))

    def at(self, x) -> list:
        """Every node's linearized LMI at the decision vector ``x`` (LmiConstraints of ``prob``)."""
        out = []
        for c, (k, n, const0, v0, rows, where, (indices, indptr), nnz) in enumerate(self.nodes):
            const = const0.copy()
            V = [v0]
            for idx, Bs in rows:
                Nt = np.tensordot(x[idx], Bs, axes=1)  # the concave row at the iterate
                const[:k, :k] += Nt.T @ Nt
                G = np.einsum("rk,mrl->mkl", Nt, Bs)  # Nt' B_i
                V.append(-(G + np.swapaxes(G, 1, 2)).ravel())
            data = np.bincount(where, weights=np.concatenate(V), minlength=nnz)
            # the "<=" LMI F <= -margin I stored normalized, G = -F - margin I >= 0 (as lmi_constraint)
            coef = sp.csr_matrix((-data, indices, indptr), shape=(n * n, self.prob.num_vars))
            G = AffineMatrix(-const - self.margin * np.eye(n), coef, self.prob)
            out.append(LmiConstraint(f"synthetic agent, node {c + 1} (linearized)", G, self.margin, "<="))
        return out


def add_linearized_nodes(prob, cover: CliqueCover, edges, y11, eps: float, x, rname, margin: float = 0.0):
    """Every node's inner convex approximation at the decision vector ``x`` as one small LMI."""
    prob.lmis.extend(NodeLinearization(prob, cover, edges, y11, eps, rname, margin).at(np.asarray(x, float)))


def sparse_sequential(formulate, cover: CliqueCover, edges, y11, eps: float, start: dict, check, *,
                      options: SolveOptions | None = None, max_iter: int = 40, tol: float = 1e-5,
                      exchange: str | None = "R", margin: float = 0.0) -> SequentialResult:
    """The sequential inner approximations of loop 2 with cG per node.

    ``formulate(prob)`` declares the variables and adds every plain LMI (agents, weights, row sums,
    exchange sums) and returns the objective; ``check(values) -> (ok, max_eig)`` tests an iterate
    against the original inequalities (4.24). Returns a :class:`drake_coop.lmi.SequentialResult`.

    The plain part is the same in every step: it is formulated once and held in an
    :class:`~drake_coop.lmi.LmiWorkspace` (written to a program and read into the solver's form once);
    each step adds only the nodes' linearized LMIs at the current iterate.
    """
    t0 = time.perf_counter()
    prob = LmiProblem("sequential (per node)")
    obj = formulate(prob)
    prob.minimize(obj)
    lin = NodeLinearization(prob, cover, edges, y11, eps, exchange, margin)
    ws = LmiWorkspace(prob)
    shared_s = time.perf_counter() - t0
    x = decision_vector(prob, start)
    vals = {n: v.value(x) for n, v in prob.variables.items()}
    iterates = [Iterate(float(obj.value(x)[0, 0]), 0.0, vals, 0.0, 0.0)]
    converged, stopped, backend = False, "", ""
    for k in range(max_iter):
        tb = time.perf_counter()
        nodes = lin.at(x)
        build = time.perf_counter() - tb + (shared_s if k == 0 else 0.0)
        try:
            res = ws.solve(nodes, options)
        except InfeasibleError as exc:
            raise InfeasibleError(f"distributed synthesis: loop-2 subproblem {k + 1} failed ({exc})",
                                  status=getattr(exc, "status", None)) from exc
        backend = res.backend
        xn = decision_vector(prob, res.values)
        vals = {n: v.value(xn) for n, v in prob.variables.items()}
        ok, worst = check(vals)
        if not ok:
            stopped = (f"iterate {k + 1} violated the original inequalities (4.24); stopped at the last "
                       "feasible iterate")
            break
        new = float(obj.value(xn)[0, 0])
        iterates.append(Iterate(new, worst, vals, res.solve_s, build + res.build_s))
        prev = iterates[-2].objective
        x = xn
        if abs(prev - new) <= tol * max(1.0, abs(prev)):
            converged = True
            break
    return SequentialResult(iterates, converged, time.perf_counter() - t0, backend, stopped)
