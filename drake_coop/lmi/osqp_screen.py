"""Row screening for an :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace`: the QP solved first
without some of its constraint rows, the full QP only when the solution violates one of them.

Leaving rows out of a convex QP relaxes it: its optimum is at most the full QP's, and a solution
of the relaxed QP that satisfies the rows left out is feasible for the full QP, hence optimal for
it (the left-out rows are inactive, their duals zero: the relaxed QP's KKT conditions are the full
QP's). :class:`RowScreen` holds a second persistent OSQP solver for the QP without the screened
rows (their KKT entries are most of what OSQP factorizes when they are many and dense, as the
soft state rows of the condensed MPC), the check of the screened rows at its solution (one sparse
product), and the indices that take its data from the workspace's. The result is exact: a
solution that violates a screened row, however little, is not accepted, and the full QP is then
solved, warm-started from it.

Examples
--------
>>> import numpy as np
>>> from pydrake.solvers import MathematicalProgram
>>> from drake_coop.lmi import OsqpSettings, OsqpWorkspace
>>> prog = MathematicalProgram()
>>> x = prog.NewContinuousVariables(2, "x")
>>> _ = prog.AddQuadraticCost(np.eye(2), np.array([-1.0, -1.0]), x, is_convex=True)
>>> row = prog.AddLinearConstraint(np.array([[1.0, 1.0]]), [-np.inf], [5.0], x)
>>> ws = OsqpWorkspace(prog, OsqpSettings(eps_abs=1e-8, eps_rel=1e-8), screened=[(row, None)])
>>> r = ws.solve()                                   # the full QP first; the row is inactive
>>> r = ws.solve()                                   # x = (1, 1) satisfies x0 + x1 <= 5
>>> np.round(r.x, 6).tolist(), ws.screens[0].accepted
([1.0, 1.0], 1)
>>> row.evaluator().UpdateUpperBound([1.0])
>>> r = ws.solve()                                   # violated: the full QP is solved
>>> np.round(r.x, 6).tolist(), ws.screens[0].rejected, ws.level
([0.5, 0.5], 1, 1)
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse

from drake_coop.errors import DimensionError
from drake_coop.lmi.osqp_native import NativeOsqp, solve_polished

__all__ = ["RowScreen"]


class RowScreen:
    """The QP of a :class:`~drake_coop.lmi.qp_data.QpData` without the rows ``rows`` (see the
    module docstring), set up once on the workspace's current (scaled) data.

    Parameters
    ----------
    A_pattern : scipy.sparse.csc_matrix
        The workspace's constraint pattern (m x n).
    rows : array_like of int
        The screened rows of ``A``.
    P, q, A, l, u : numpy.ndarray
        The data OSQP is given (``P`` and ``A`` as data on their patterns, already scaled).
    P_pattern : scipy.sparse.csc_matrix
    **osqp_kwargs
        OSQP settings.

    Attributes
    ----------
    accepted, rejected : int
        Relaxed solutions accepted / rejected so far.
    """

    def __init__(self, A_pattern, rows, P_pattern, P, q, A, l, u, **osqp_kwargs):
        m, n = A_pattern.shape
        mask = np.zeros(m, bool)
        rows = np.asarray(rows, int)
        if rows.size and (rows.min() < 0 or rows.max() >= m):
            raise DimensionError(f"RowScreen: screened rows must lie in [0, {m}), got {rows.min()}..{rows.max()}")
        mask[rows] = True
        entry_row = A_pattern.indices
        keep_e = ~mask[entry_row]
        self.rows_keep, self.rows_chk = np.flatnonzero(~mask), np.flatnonzero(mask)
        self.a_keep = np.flatnonzero(keep_e)                          # relaxed A's data from A's
        new_row = np.cumsum(~mask) - 1
        cols = np.repeat(np.arange(n), np.diff(A_pattern.indptr))
        indptr = np.searchsorted(cols[self.a_keep], np.arange(n + 1))
        A_red = scipy.sparse.csc_matrix((A[self.a_keep], new_row[entry_row[self.a_keep]].astype(np.int32), indptr),
                                        shape=(self.rows_keep.size, n))
        # the check: A x from A's data as row sums (bincount: no sparse-matrix object per product),
        # and the mask of the screened rows
        self._entry_row, self._entry_col, self._mask = entry_row.astype(np.intp), cols, mask
        self._subsets, self._none = {}, np.zeros(0, np.intp)
        Ps = P_pattern.copy()
        Ps.data = np.array(P, float)
        self.solver = NativeOsqp(Ps, q, A_red, l[self.rows_keep], u[self.rows_keep], **osqp_kwargs)
        k = self.rows_keep                                            # one run of rows: slices, not gathers
        self._keep = slice(int(k[0]), int(k[-1]) + 1) if k.size and k[-1] - k[0] + 1 == k.size else k
        self._red_a = A[self.a_keep].copy()                           # the relaxed A's data OSQP holds
        self.pending: set = set()                                     # data keys not yet passed
        self.accepted, self.rejected = 0, 0

    def update(self, keys, P, q, A, l, u, part=()) -> None:
        """Pass the relaxed solver the parts named in ``keys`` (and pending ones) of the current
        data; the relaxed ``A``'s values only when they changed (``part``: ``(positions, values)``
        in the relaxed ``A``'s data that replace ``A``'s there, unscaled)."""
        keys = self.pending | set(keys)
        self.pending = set()
        kw = {}
        if "q" in keys:
            kw["q"] = q
        if "lu" in keys:
            kw["l"], kw["u"] = l[self._keep], u[self._keep]
        if "P" in keys:
            kw["Px"] = P
        if "A" in keys or part:
            red = A.take(self.a_keep)
            for pos, vals in part:
                red[pos] = vals
            if red.tobytes() != self._red_a.tobytes():
                kw["Ax"] = self._red_a = red
        if kw:
            self.solver.update(**kw)

    def violated(self, x, A, l, u, covered=()) -> np.ndarray:
        """The screened rows (indices into the full ``A``) that do not hold at ``x`` (scaled
        variables), exactly: not ``l <= A_rows x <= u``; ``covered``: ``(r0, r1, f)``, rows whose
        ``A x`` is ``f(x)`` (their data in ``A`` not used)."""
        key = tuple(c[0] for c in covered)
        sub = self._subsets.get(key)
        if sub is None:                                 # the entries of the other screened rows
            rows = self._mask.copy()
            for r0, r1, _ in covered:
                rows[r0:r1] = False
            e = np.flatnonzero(rows[self._entry_row])
            sub = self._subsets[key] = (e, self._entry_row[e], self._entry_col[e], rows)
        e, er, ec, rows = sub
        out = []
        if e.size:
            w = x.take(ec, mode="clip")
            v = np.bincount(er, weights=np.multiply(w, A.take(e, mode="clip"), out=w), minlength=l.size)
            bad = (v > u) | (v < l)
            out.append(np.flatnonzero(np.logical_and(bad, rows, out=bad)))
        for r0, r1, f in covered:
            v = f(x)
            bad = v > u[r0:r1]
            bad |= v < l[r0:r1]
            bad &= self._mask[r0:r1]
            if bad.any():
                out.append(np.flatnonzero(bad) + r0)
        return out[0] if len(out) == 1 else (np.concatenate(out) if out else self._none)

    def full_dual(self, y_red, m: int) -> np.ndarray:
        """The full QP's dual of a relaxed solution: zero on the screened rows."""
        y = np.zeros(m)
        y[self._keep] = y_red
        return y

    def solve(self, d, p_fac, a_fac, scale, x, y, settings, unit: bool = False, covered=(), part=()):
        """Update with the workspace's data ``d`` (a :class:`~drake_coop.lmi.qp_data.QpValues`;
        ``p_fac``, ``a_fac``, ``scale``: its variable scaling, ``unit``: all ones) and solve the relaxed QP from ``x``,
        ``y`` (unscaled, full size; None: OSQP's own). Returns ``(info, x, y, iterations,
        violated, update seconds)``: ``x`` scaled when accepted (unscaled when rejected), ``y``
        full, ``violated`` the screened rows violated (None: accepted; all when not solved);
        ``covered`` as in :meth:`violated`, ``part`` as in :meth:`update`."""
        A = d.A if unit else d.A * a_fac
        t0 = time.perf_counter()
        if part and not unit:
            part = [(pos, vals * a_fac[self.a_keep[pos]]) for pos, vals in part]
        self.update((), d.P if unit else d.P * p_fac, d.q if unit else d.q * scale, A, d.l, d.u, part)
        upd_s = time.perf_counter() - t0
        if x is not None or y is not None:
            self.solver.warm_start(None if x is None else (x if unit else x / scale),
                                   None if y is None else y[self._keep])
        info, iterations, _ = solve_polished(self.solver, settings)
        x, y = self.solver.x(), self.full_dual(self.solver.y(), d.l.size)
        violated = self.violated(x, A, d.l, d.u, covered) if info.status_val in (1, 2) else self.rows_chk
        if violated.size == 0:
            self.accepted += 1
            return info, x, y, iterations, None, upd_s
        self.rejected += 1
        return info, (x if unit else x * scale), y, iterations, violated, upd_s
