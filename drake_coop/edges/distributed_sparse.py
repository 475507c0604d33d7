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

from drake_coop.edges.distributed_cliques import CliqueCover, LmiData, append_lmi
from drake_coop.errors import InfeasibleError
from drake_coop.lmi import Iterate, LmiProblem, SequentialResult, SolveOptions

__all__ = ["node_terms", "add_linearized_nodes", "sparse_sequential", "decision_vector"]


def decision_vector(prob, values: dict) -> np.ndarray:
    """The decision vector of ``prob`` from named values (symmetric: upper triangle; full: row-major)."""
    x = np.zeros(prob.num_vars)
    for name, var in prob.variables.items():
        v = np.atleast_2d(np.asarray(values[name], dtype=float))
        if var.kind == "symmetric":
            iu, ju = np.triu_indices(var.shape[0])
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


def _value(row, x) -> np.ndarray:
    return sum(x[i] * B for i, B in row)


def add_linearized_nodes(prob, cover: CliqueCover, edges, y11, eps: float, x, rname, margin: float = 0.0):
    """Every node's inner convex approximation at the decision vector ``x`` as one small LMI."""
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
        for row in concave:
            Nt = _value(row, x)
            F.const[:k, :k] += Nt.T @ Nt
            for i, B in row:
                G = Nt.T @ B
                F.add(i, -(G + G.T))
        r0 = k
        for row in convex:
            for i, B in row:
                F.add_block(i, B, r0, 0)
            r0 += row[0][1].shape[0]
        append_lmi(prob, F.affine(prob), "<=", margin, f"synthetic agent, node {c + 1} (linearized)")


def sparse_sequential(formulate, cover: CliqueCover, edges, y11, eps: float, start: dict, check, *,
                      options: SolveOptions | None = None, max_iter: int = 40, tol: float = 1e-5,
                      exchange: str | None = "R", margin: float = 0.0) -> SequentialResult:
    """The sequential inner approximations of loop 2 with cG per node.

    ``formulate(prob)`` declares the variables and adds every plain LMI (agents, weights, row sums,
    exchange sums) and returns the objective; ``check(values) -> (ok, max_eig)`` tests an iterate
    against the original inequalities (4.24). Returns a :class:`drake_coop.lmi.SequentialResult`.
    """
    t0 = time.perf_counter()
    prob = LmiProblem("sequential (per node)")
    obj = formulate(prob)
    x = decision_vector(prob, start)
    vals = {n: v.value(x) for n, v in prob.variables.items()}
    iterates = [Iterate(float(obj.value(x)[0, 0]), 0.0, vals, 0.0, 0.0)]
    converged, stopped, backend = False, "", ""
    for k in range(max_iter):
        tb = time.perf_counter()
        prob = LmiProblem(f"sequential (per node) {k + 1}")
        obj = formulate(prob)
        add_linearized_nodes(prob, cover, edges, y11, eps, x, exchange, margin)
        prob.minimize(obj)
        build = time.perf_counter() - tb
        try:
            res = prob.solve(options)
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
