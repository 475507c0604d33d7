"""A backend that hands a MathematicalProgram's conic data to the ``clarabel`` package (faer).

Drake's bundled ClarabelSolver runs single-threaded QDLDL and does not accept
``direct_solve_method``; the ``clarabel`` PyPI package with ``direct_solve_method="faer"`` and
``max_threads`` is an order of magnitude faster on LMIs of the sizes of the dissertation
(NOTES.md). This module reads the program's linear costs, linear (in)equalities, bounding
boxes, PSD constraints and LMI constraints, and builds Clarabel's standard form
``min q'x  s.t.  A x + s = b, s in K``.

Presolve: a PSD matrix variable S that appears only in its PSD constraint and in linear
equalities that define it entry by entry (``S_ij + a'x = b`` with one S entry per row: the
slack form :class:`~drake_coop.lmi.problem.LmiProblem` writes for large LMIs) is eliminated,
so the PSD cone is placed directly on the affine expression. That halves the KKT system.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import SolverUnavailableError

__all__ = ["clarabel_available", "solve_with_clarabel", "ClarabelOutcome", "ConicForm", "conic_form", "solve_conic",
           "lmi_cone_rows"]

_SQ2 = np.sqrt(2.0)


def clarabel_available() -> bool:
    try:
        import clarabel  # noqa: F401
    except ImportError:
        return False
    return True


class ClarabelOutcome:
    def __init__(self, x, status, iterations, solve_s, setup_s, info):
        self.x, self.status, self.iterations = x, status, iterations
        self.solve_s, self.setup_s, self.info = solve_s, setup_s, info


@functools.lru_cache(maxsize=64)
def _svec_rows(n):
    """Upper-triangle column-major order (i <= j, by column): Clarabel's PSDTriangleConeT (the
    row-major lower triangle, transposed). Cached: the arrays are read-only."""
    jj, ii = np.tril_indices(n)
    scale = np.where(ii == jj, 1.0, _SQ2)
    for a in (ii, jj, scale):
        a.setflags(write=False)
    return ii, jj, scale


def _clarabel():
    try:
        import clarabel
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise SolverUnavailableError("the 'clarabel' package is not installed (pip install clarabel)") from exc
    return clarabel


@dataclass
class ConicForm:
    """A program's data in clarabel's standard form ``min q'x, A x + s = b, s in K``, over the program's
    variables less the eliminated slacks (``keep_cols``); a caller may append PSD cones
    (:func:`lmi_cone_rows`) when it calls :func:`solve_conic`."""

    nv: int
    q: np.ndarray
    keep_cols: np.ndarray
    A: sp.csr_matrix
    b: np.ndarray
    cones: list
    psd_sizes: list
    eliminated: dict
    AeqR: object
    beq: np.ndarray
    setup_s: float

    def columns(self, prog_index) -> np.ndarray:
        """Columns of the reduced form for program variable indices (none of them eliminated)."""
        return np.searchsorted(self.keep_cols, np.asarray(prog_index, int))

    def program_vector(self, x_reduced) -> np.ndarray:
        """The full program vector from a reduced solution (eliminated slacks recovered)."""
        x = np.zeros(self.nv)
        x[self.keep_cols] = np.asarray(x_reduced)
        if self.eliminated:
            ev = np.array(sorted(self.eliminated))
            rows = np.array([self.eliminated[v][0] for v in ev])
            cs = np.array([self.eliminated[v][1] for v in ev])
            R = self.AeqR[rows].tolil()
            R[np.arange(rows.size), ev] = 0.0
            x[ev] = (self.beq[rows] - sp.csr_matrix(R) @ x) / cs
        return x


@functools.lru_cache(maxsize=64)
def _svec_position(n):
    """``pos[p * n + q]``: the svec index of entry (p, q), p <= q (-1 below the diagonal); and the scales."""
    ii, jj, scale = _svec_rows(n)
    pos = np.full(n * n, -1)
    pos[ii * n + jj] = np.arange(ii.size)
    pos.setflags(write=False)
    return pos, scale


def lmi_cone_rows(lmis, cols, ncols: int) -> tuple:
    """Cone rows ``(A, b, sizes)`` of LMIs ``G(x) = const + sum_k x_k G_k >= 0`` given as ``(const, coef)``
    pairs (``coef``: column k is row-major vec(G_k), k over our variables; ``cols``: their columns in the
    reduced form), stacked: what the program's LMI bindings of the same data read to,
    ``b - A x = scale * svec(G(x))`` per LMI. One sparse matrix for all of them (many small LMIs)."""
    R, C, V, b, sizes = [], [], [], [], []
    off = 0
    cols = np.asarray(cols)
    for const, coef in lmis:
        n = const.shape[0]
        pos, scale = _svec_position(n)
        coef = sp.csr_matrix(coef)
        rows = np.repeat(np.arange(coef.shape[0]), np.diff(coef.indptr))
        r = pos[rows]
        keep = r >= 0
        R.append(off + r[keep])
        C.append(cols[coef.indices[keep]])
        V.append(-scale[r[keep]] * coef.data[keep])
        ii, jj, _ = _svec_rows(n)
        b.append(const[ii, jj] * scale)
        sizes.append(n)
        off += ii.size
    if not sizes:
        return sp.csr_matrix((0, ncols)), np.zeros(0), []
    A = sp.csr_matrix((np.concatenate(V), (np.concatenate(R), np.concatenate(C))), shape=(off, ncols))
    return A, np.concatenate(b), sizes


def conic_form(prog) -> ConicForm:
    """Read a MathematicalProgram's linear costs, linear (in)equalities, bounding boxes, PSD and LMI
    constraints into a :class:`ConicForm` (slack PSD matrices eliminated, module docstring)."""
    clarabel = _clarabel()
    t0 = time.perf_counter()
    for getter in ("quadratic_costs", "generic_costs", "generic_constraints", "lorentz_cone_constraints",
                   "rotated_lorentz_cone_constraints", "exponential_cone_constraints",
                   "linear_complementarity_constraints", "quadratic_constraints", "l2norm_costs"):
        if getattr(prog, getter)():
            raise SolverUnavailableError(f"clarabel backend: programs with {getter} are not supported")
    nv = prog.num_vars()
    q = np.zeros(nv)
    for b in prog.linear_costs():
        idx = prog.FindDecisionVariableIndices(b.variables())
        np.add.at(q, idx, b.evaluator().a())

    # equality rows Aeq x = beq, inequality rows lb <= Ain x <= ub
    eq_blocks, eq_rhs, in_blocks, in_lo, in_hi = [], [], [], [], []

    def sparse_of(binding):
        idx = prog.FindDecisionVariableIndices(binding.variables())
        A = binding.evaluator().get_sparse_A().tocoo()
        return sp.csr_matrix((A.data, (A.row, np.asarray(idx)[A.col])), shape=(A.shape[0], nv))

    for b in prog.linear_equality_constraints():
        eq_blocks.append(sparse_of(b))
        eq_rhs.append(np.asarray(b.evaluator().lower_bound()))
    for b in list(prog.linear_constraints()) + list(prog.bounding_box_constraints()):
        ev = b.evaluator()
        if hasattr(ev, "get_sparse_A"):
            A = sparse_of(b)
        else:
            idx = prog.FindDecisionVariableIndices(b.variables())
            A = sp.csr_matrix((np.ones(len(idx)), (np.arange(len(idx)), idx)), shape=(len(idx), nv))
        lo, hi = np.asarray(ev.lower_bound()), np.asarray(ev.upper_bound())
        both = np.isclose(lo, hi)
        if np.any(both):
            eq_blocks.append(A[np.where(both)[0]])
            eq_rhs.append(lo[both])
        in_blocks.append(A[np.where(~both)[0]])
        in_lo.append(lo[~both])
        in_hi.append(hi[~both])
    Aeq = sp.vstack(eq_blocks, format="csc") if eq_blocks else sp.csc_matrix((0, nv))
    beq = np.concatenate(eq_rhs) if eq_rhs else np.zeros(0)

    # PSD cones on variable matrices, with slack elimination
    psd_parts = []  # (A_rows (sparse, rows = svec entries), b_rows, n)
    eliminated = {}  # var index -> (row of Aeq, coefficient)
    drop_rows = []
    col_counts = np.diff(Aeq.tocsc().indptr) if Aeq.shape[0] else np.zeros(nv, int)
    other_use = np.zeros(nv, int)  # uses outside equalities
    other_use[q != 0] += 1
    for blk in in_blocks:
        other_use += np.diff(sp.csc_matrix(blk).indptr)
    psd_bindings = list(prog.positive_semidefinite_constraints())
    seen_psd = np.zeros(nv, int)
    for b in psd_bindings:
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()), dtype=int)
        seen_psd[np.unique(idx)] += 1
    for b in prog.linear_matrix_inequality_constraints():
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()), dtype=int)
        other_use[np.unique(idx)] += 1
    AeqT = Aeq.tocsc()
    AeqR = Aeq.tocsr()
    for b in psd_bindings:
        n = b.evaluator().matrix_rows()
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables())).reshape(n, n, order="F")
        ii, jj, scale = _svec_rows(n)
        vars_ = idx[ii, jj]
        ok = bool(Aeq.shape[0]) and np.all(col_counts[vars_] == 1) and np.all(other_use[vars_] == 0) \
            and np.all(seen_psd[vars_] == 1) and len(np.unique(vars_)) == vars_.size
        if ok:
            rows = AeqT.indices[AeqT.indptr[vars_]]
            coefs = AeqT.data[AeqT.indptr[vars_]]
            ok = len(np.unique(rows)) == rows.size and np.all(np.abs(coefs) > 1e-12)
            if ok:  # each defining row must contain exactly one entry of this S
                sub = AeqR[rows][:, np.where(seen_psd > 0)[0]]
                ok = np.all(np.diff(sub.indptr) == 1)  # no other PSD-bound entry in the row
        if ok:
            # S_v = (beq_r - a_r' x_rest) / c ;  cone entry s = scale * S_v = b - A x
            R = AeqR[rows].tolil()
            R[np.arange(rows.size), vars_] = 0.0
            R = sp.csr_matrix(R)
            R.eliminate_zeros()
            inv = scale / coefs
            A_rows = sp.diags(inv) @ R
            b_rows = inv * beq[rows]
            psd_parts.append((A_rows, b_rows, n))
            for v, r, c in zip(vars_, rows, coefs):
                eliminated[int(v)] = (int(r), float(c))
            drop_rows.extend(rows.tolist())
        else:
            A_rows = sp.csr_matrix((-scale, (np.arange(vars_.size), vars_)), shape=(vars_.size, nv))
            psd_parts.append((A_rows, np.zeros(vars_.size), n))
    for b in prog.linear_matrix_inequality_constraints():
        F = np.asarray(b.evaluator().F())  # (1 + variables, n, n)
        idx = np.asarray(prog.FindDecisionVariableIndices(b.variables()), dtype=int)
        n = F.shape[1]
        ii, jj, scale = _svec_rows(n)
        A_rows = sp.csr_matrix(-(F[1:, ii, jj] * scale).T) if F.shape[0] > 1 else sp.csr_matrix((ii.size, 0))
        A_rows = sp.csr_matrix((A_rows.data, idx[A_rows.indices], A_rows.indptr), shape=(ii.size, nv))
        psd_parts.append((A_rows, F[0][ii, jj] * scale, n))

    keep_rows = np.setdiff1d(np.arange(Aeq.shape[0]), np.array(drop_rows, int))
    keep_cols = np.setdiff1d(np.arange(nv), np.array(sorted(eliminated), int))
    blocks, rhs, cones = [], [], []
    if keep_rows.size:
        blocks.append(AeqR[keep_rows])
        rhs.append(beq[keep_rows])
        cones.append(clarabel.ZeroConeT(int(keep_rows.size)))
    # inequalities: Ax <= hi  ->  A x + s = hi ; Ax >= lo -> -A x + s = -lo
    for A, lo, hi in zip(in_blocks, in_lo, in_hi):
        fh, fl = np.isfinite(hi), np.isfinite(lo)
        if np.any(fh):
            blocks.append(A[np.where(fh)[0]])
            rhs.append(hi[fh])
            cones.append(clarabel.NonnegativeConeT(int(fh.sum())))
        if np.any(fl):
            blocks.append(-A[np.where(fl)[0]])
            rhs.append(-lo[fl])
            cones.append(clarabel.NonnegativeConeT(int(fl.sum())))
    for A_rows, b_rows, n in psd_parts:
        blocks.append(A_rows)
        rhs.append(b_rows)
        cones.append(clarabel.PSDTriangleConeT(int(n)))
    A = sp.vstack(blocks, format="csc")[:, keep_cols] if blocks else sp.csc_matrix((0, keep_cols.size))
    A = sp.csr_matrix(A)
    b = np.concatenate(rhs) if rhs else np.zeros(0)
    return ConicForm(nv, q, keep_cols, A, b, cones, [p[2] for p in psd_parts], eliminated, AeqR, beq,
                     time.perf_counter() - t0)


def solve_conic(form: ConicForm, extra=(), *, tol=1e-8, max_iter=200, threads=0, verbose=False, time_limit=None,
                retry_numerical_error: bool = True, refine: bool = True) -> tuple:
    """Solve ``form`` with its cones plus ``extra`` (a list of :func:`lmi_cone_rows` triples, already in
    the reduced columns: rows, right-hand side, PSD cone sizes); returns ``(x_reduced, status, iterations, solve_s, setup_s, info)``."""
    clarabel = _clarabel()
    t0 = time.perf_counter()
    ncol = form.keep_cols.size
    blocks, rhs, cones = [form.A], [form.b], list(form.cones)
    extra_sizes = [int(n) for _, _, ns in extra for n in ns]
    for A_rows, b_rows, ns in extra:
        blocks.append(A_rows)
        rhs.append(b_rows)
        cones.extend(clarabel.PSDTriangleConeT(int(n)) for n in ns)
    Afull = sp.vstack(blocks, format="csr").tocsc()  # CSR blocks stack by concatenation
    Afull.sum_duplicates()
    Afull.eliminate_zeros()
    b = np.concatenate(rhs)
    P = sp.csc_matrix((ncol, ncol))
    psd_max = max(list(form.psd_sizes) + extra_sizes, default=0)
    settings = clarabel.DefaultSettings()
    settings.verbose = bool(verbose)
    settings.max_iter = int(max_iter)
    settings.tol_gap_abs = tol
    settings.tol_gap_rel = tol
    settings.tol_feas = tol
    settings.tol_ktratio = 1e-6
    settings.iterative_refinement_enable = bool(refine)
    if not threads:
        # measured here (2 cores): faer's threading slows LMIs up to ~60x60 (48 states: 1.5 s on
        # one thread, 1.9-2.1 s on two) and pays off beyond (102 states: ~35-50 s on two)
        threads = 1 if psd_max <= 64 else 0
    try:
        settings.direct_solve_method = "faer"
        if threads:
            settings.max_threads = int(threads)
    except Exception:  # older clarabel without faer: keep its default
        pass
    if time_limit:
        settings.time_limit = float(time_limit)
    q = form.q[form.keep_cols]
    setup_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    solver = clarabel.DefaultSolver(P, q, Afull, b, cones, settings)
    sol = solver.solve()
    retried = False
    if str(sol.status) == "NumericalError" and retry_numerical_error:
        # clarabel can stop at its first factorization when the constraint map is nearly rank
        # deficient (decision directions the LMI barely feels, e.g. controller entries of the
        # H-inf reconstruction in normalized coordinates: smallest singular value 1e-7 of the
        # map); its dynamic regularization then declares a numerical error. Without it the same
        # problems solve (measured on the cooperative H-inf reconstructions: 1819 variables in
        # 26 iterations, 3.5 s, against 11 s through Drake's Clarabel; 575 variables in 0.3 s).
        # The caller re-verifies every LMI at the solution.
        settings.dynamic_regularization_enable = False
        solver = clarabel.DefaultSolver(P, q, Afull, b, cones, settings)
        sol = solver.solve()
        retried = True
    solve_s = time.perf_counter() - t1
    info = {"rows": int(Afull.shape[0]), "cols": int(Afull.shape[1]), "nnz": int(Afull.nnz),
            "eliminated_slacks": len(form.eliminated), "psd_cones": list(form.psd_sizes) + extra_sizes,
            "obj_val": float(sol.obj_val) if sol.obj_val is not None else None,
            "retried_without_dynamic_regularization": retried}
    return np.asarray(sol.x), str(sol.status), int(sol.iterations), solve_s, setup_s, info


def solve_with_clarabel(prog, *, tol=1e-8, max_iter=200, threads=0, verbose=False, time_limit=None,
                        retry_numerical_error: bool = True, refine: bool = True):
    """Solve a MathematicalProgram with the clarabel package; returns ClarabelOutcome with the
    full decision vector (program order). Raises SolverUnavailableError for unsupported content.
    ``refine``: clarabel's iterative refinement of the KKT solves."""
    form = conic_form(prog)
    xr, status, iters, solve_s, setup_s, info = solve_conic(
        form, tol=tol, max_iter=max_iter, threads=threads, verbose=verbose, time_limit=time_limit,
        retry_numerical_error=retry_numerical_error, refine=refine)
    setup_s += form.setup_s
    info = {"setup_s": setup_s, **info}
    return ClarabelOutcome(form.program_vector(xr), status, iters, solve_s, setup_s, info)
