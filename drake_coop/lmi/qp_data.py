"""The QP data of a MathematicalProgram on fixed sparsity patterns, read from its bindings.

A program whose costs are quadratic or linear and whose constraints are linear (inequalities,
equalities, bounding boxes) over continuous variables is the QP

    min 0.5 x^T P x + q^T x + const    s.t.  l <= A x <= u

with ``P`` the sum of the quadratic costs' Hessians (upper triangle, CSC), and ``A`` the linear
constraints' rows (``linear_constraints()``, then ``linear_equality_constraints()``) followed by
one identity row per variable that a bounding box bounds (the tightest of the boxes' bounds).
:class:`QpData` fixes the patterns of ``P`` and ``A`` once and maps every binding's coefficients
onto them, so :meth:`QpData.read` gathers the current values (after ``UpdateCoefficients``,
``set_bounds`` ...) without rebuilding anything. Anything else is refused with an
:class:`~drake_coop.errors.OptionError` naming the binding.

Examples
--------
>>> import numpy as np
>>> from pydrake.solvers import MathematicalProgram
>>> prog = MathematicalProgram()
>>> x = prog.NewContinuousVariables(2, "x")
>>> _ = prog.AddQuadraticCost(np.array([[2.0, 1.0], [1.0, 2.0]]), np.ones(2), x, is_convex=True)
>>> _ = prog.AddBoundingBoxConstraint(0.0, 1.0, x[1])
>>> qp = QpData(prog)
>>> v = qp.read()
>>> qp.P_pattern.nnz, v.P.tolist(), qp.m, v.l.tolist(), v.u.tolist()
(3, [2.0, 1.0, 2.0], 1, [0.0], [1.0])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from drake_coop.errors import DimensionError, OptionError
from drake_coop.lmi.qp_patterns import cost_gather, csc_pattern, refuse_non_qp

__all__ = ["QpData", "QpValues"]


@dataclass(frozen=True)
class QpValues:
    """The values of a :class:`QpData`'s QP: ``P`` and ``A`` as data arrays on its patterns."""

    P: np.ndarray
    q: np.ndarray
    constant: float
    A: np.ndarray
    l: np.ndarray
    u: np.ndarray


class QpData:
    """The QP structure of ``prog``: its bindings and the fixed patterns of ``P`` and ``A``.

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
    hessian_pattern : {"dense", "nonzero"}
        Drake stores a quadratic cost's Hessian dense: ``"dense"`` puts every entry of its upper
        triangle in ``P``'s pattern, ``"nonzero"`` only the entries nonzero now.

    Attributes
    ----------
    n, m : int
        Variables and rows of ``A``.
    P_pattern, A_pattern : scipy.sparse.csc_matrix
        The patterns (values 1).
    counts : tuple
        ``(variables, costs, constraints)`` of the program when read (:meth:`structure_counts`).
    row_offsets : list of int
        Linear constraint ``k`` (in the order read) fills rows ``row_offsets[k]:row_offsets[k + 1]``.
    constraint_variables : list of numpy.ndarray
        The indices of linear constraint ``k``'s variables.
    """

    def __init__(self, prog, hessian_pattern: Literal["dense", "nonzero"] = "dense"):
        if hessian_pattern not in ("dense", "nonzero"):
            raise OptionError(f"QpData: hessian_pattern = {hessian_pattern!r}, expected 'dense' or 'nonzero'")
        refuse_non_qp(prog)
        self.n = n = prog.num_vars()
        self._quad = list(prog.quadratic_costs())
        self._lin = list(prog.linear_costs())
        self._cons = list(prog.linear_constraints()) + list(prog.linear_equality_constraints())
        self._boxes = list(prog.bounding_box_constraints())
        # the evaluators, held once (UpdateCoefficients / set_bounds change these same objects)
        self._quad_e, self._lin_e, self._cons_e, self._boxes_e = (
            [b.evaluator() for b in g] for g in (self._quad, self._lin, self._cons, self._boxes))
        self.counts = self.structure_counts(prog)
        idx = lambda b: np.asarray(prog.FindDecisionVariableIndices(b.variables()), int)
        # P: each quadratic cost's upper-triangle entries (local a <= c) -> global (min, max);
        # weight 2 for a < c on a repeated variable (both ordered pairs land on its diagonal)
        rows, cols, self._p_src, self._p_w = [], [], [], []
        for b in self._quad:
            v, Q = idx(b), b.evaluator().Q()
            a, c = np.triu_indices(v.size)
            if hessian_pattern == "nonzero":
                keep = Q[a, c] != 0
                a, c = a[keep], c[keep]
            rows.append(np.minimum(v[a], v[c]))
            cols.append(np.maximum(v[a], v[c]))
            self._p_src.append(c * v.size + a)          # Q(a, c) in column-major order (Eigen's)
            self._p_w.append(np.where((a != c) & (v[a] == v[c]), 2.0, 1.0))
        self.P_pattern, self._p_dest = csc_pattern(rows, cols, n, n)
        # A: the constraints' stored sparse entries, then one row per variable bounded by a box
        rows, cols, self._a_key, self._a_flat = [], [], [], []
        r0 = 0
        self.constraint_variables = []                  # the variables' indices of each linear constraint
        for b in self._cons:
            v, S = idx(b), b.evaluator().get_sparse_A()
            self.constraint_variables.append(v)
            self._a_key.append(_csc_key(S))
            S = S.tocoo()
            self._a_flat.append((S.shape, S.col.astype(np.int64) * S.shape[0] + S.row))   # column-major
            rows.append(r0 + S.row)
            cols.append(v[S.col])
            r0 += S.shape[0]
        box_vars = [idx(b) for b in self._boxes]
        bounded = np.flatnonzero(np.bincount(np.concatenate(box_vars), minlength=n)) if box_vars else np.zeros(0, int)
        self._box_rows = [r0 + np.searchsorted(bounded, v) for v in box_vars]
        self.m = r0 + bounded.size
        rows.append(np.arange(r0, self.m))
        cols.append(bounded)
        self.A_pattern, self._a_dest = csc_pattern(rows, cols, self.m, n)
        self._a_box = self._a_dest.pop()                      # the boxes' entries: constant 1
        self._nnz = (self.P_pattern.nnz, self.A_pattern.nnz)
        self._var_idx = [[idx(b) for b in group] for group in (self._quad, self._lin)]
        # fast paths of read(): plain indexing where no index repeats, constraint matrices read
        # dense where that is small (pybind's scipy conversion costs more than the copy then)
        self._unique = [[_distinct(v) for v in g] for g in self._var_idx]
        self._p_plain = [_distinct(d) and bool(np.all(w == 1.0)) for d, w in zip(self._p_dest, self._p_w)]
        # every cost writes its own entries of P: assign instead of accumulating
        self._p_disjoint = _distinct(np.concatenate(self._p_dest)) if self._p_dest else True
        self._box_plain = [_distinct(r) for r in self._box_rows]
        self._box_runs = [slice(int(r[0]), int(r[-1]) + 1) if r.size and np.array_equal(r, np.arange(r[0], r[-1] + 1))
                          else r for r in self._box_rows]
        self._a_dense = [self._dense_reader(S, d) for S, d in zip(self._a_flat, self._a_dest)]
        # one dense constraint (the usual condensed MPC): A's values in one gather from a buffer
        # holding its dense matrix and a 1 for the boxes' entries
        self._one = None
        if len(self._cons) == 1 and self._a_dense[0] is not None:
            shape, flat = self._a_dense[0]
            gidx = np.full(self.A_pattern.nnz, shape[0] * shape[1], np.int64)
            gidx[self._a_dest[0]] = flat
            self._one = (np.ones(shape[0] * shape[1] + 1), gidx, self._a_box.size)

        # in-place writes (write_*): a binding whose entries of P, q and l, u are its own alone
        nq = np.bincount(np.concatenate([v for g in self._var_idx for v in g] or [np.zeros(0, int)]), minlength=n)
        self._q_own = [bool(np.all(nq[v] == 1)) and plain and self._p_disjoint
                       for v, plain in zip(self._var_idx[0], self._p_plain)]
        nb = np.bincount(np.concatenate(self._box_rows), minlength=self.m) if self._box_rows else np.zeros(self.m, int)
        self._box_own = [plain and bool(np.all(nb[r] == 1)) for r, plain in zip(self._box_rows, self._box_plain)]
        self.row_offsets = np.cumsum([0] + [k[0][0] for k in self._a_key]).tolist()
        self._where = {id(e): (kind, k) for kind, group in (("quad", self._quad_e), ("cons", self._cons_e),
                                                             ("box", self._boxes_e)) for k, e in enumerate(group)}
        self._p_gather = [cost_gather(src, dest, int(v.size)) for src, dest, v in zip(self._p_src, self._p_dest,
                                                                                  self._var_idx[0])]
        # the entries Q(a, c) (a <= c) and Q(c, a) in C order, in the order of _p_dest
        self._p_src_t = list(self._p_src)                  # F order of Q(a, c) = C order of Q(c, a)
        self._p_src_c = [(s % v.size) * v.size + s // v.size for s, v in zip(self._p_src, self._var_idx[0])]

    def locate(self, binding) -> tuple:
        """``(kind, index)`` of ``binding`` among the program's quadratic costs (``"quad"``), linear
        constraints (``"cons"``) and bounding boxes (``"box"``) as read; None if it is not one of them."""
        return self._where.get(id(binding.evaluator()))

    def constraint_evaluator(self, k: int, kind: str = "cons"):
        """The evaluator of linear constraint ``k`` (in the order read; ``kind="quad"``, ``"box"``: of
        quadratic cost, bounding box ``k``)."""
        return {"cons": self._cons_e, "quad": self._quad_e, "box": self._boxes_e}[kind][k]

    def quadratic_cost_values(self, values: QpValues, k: int) -> tuple:
        """``(Q, b)`` of quadratic cost ``k`` as ``values`` hold them (``Q`` symmetric, from ``P``'s
        upper triangle): the inverse of :meth:`write_quadratic_cost`."""
        nv = self._var_idx[0][k].size
        U = np.zeros(nv * nv)
        U[self._p_src[k]] = values.P[self._p_dest[k]]           # Q(a, c), a <= c, in F order
        U = U.reshape(nv, nv).T
        return U + np.triu(U, 1).T, values.q[self._var_idx[0][k]].copy()

    def constraint_entries(self, k: int) -> np.ndarray:
        """Positions in ``A``'s data of linear constraint ``k``'s stored entries (in its CSC order)."""
        return self._a_dest[k]

    def hessian_entries(self, k: int):
        """Flat (C-order) indices into quadratic cost ``k``'s ``Q`` of the entries (upper triangle)
        that its run of ``P``'s data holds, in that order; None when they are not one run of their
        own (see :meth:`write_quadratic_cost`'s ``entries``)."""
        span, src_c, _ = self._p_gather[k]
        return src_c if span is not None and self._q_own[k] else None

    def write_quadratic_cost(self, values: QpValues, k: int, Q, b, symmetrize: bool = False,
                             entries: bool = False) -> bool:
        """Write quadratic cost ``k``'s new ``Q`` (``symmetrize``: ``(Q + Q^T) / 2``, as Drake stores it;
        ``entries``: ``Q`` holds only the entries at :meth:`hessian_entries`, in that order) and ``b``
        into ``values`` (in place; ``Q`` None: the Hessian unchanged, ``b`` alone); False (nothing
        written) when the cost shares entries of ``P`` or ``q`` with another cost: read instead."""
        if not self._q_own[k]:
            return False
        if Q is None:
            values.q[self._var_idx[0][k]] = b
            return True
        span, src_c, src_f = self._p_gather[k]              # gathers in range (mode "clip": no checks
        if entries:                                         # and no buffering); one gather, no copy of Q
            if span is None or np.shape(Q) != (src_c.size,):
                return False
            values.P[span] = Q
            values.q[self._var_idx[0][k]] = b
            return True
        Q = np.asarray(Q, float)
        nv = self._var_idx[0][k].size
        if Q.shape != (nv, nv):
            return False
        if symmetrize:
            flat = Q.ravel()
            h = flat.take(self._p_src_c[k], mode="clip")
            h += flat.take(self._p_src_t[k], mode="clip")
            h *= 0.5
            values.P[self._p_dest[k]] = h
        elif span is not None and Q.flags.c_contiguous:
            Q.reshape(-1).take(src_c, out=values.P[span], mode="clip")
        elif span is not None and Q.flags.f_contiguous:
            Q.T.reshape(-1).take(src_f, out=values.P[span], mode="clip")
        else:
            values.P[self._p_dest[k]] = Q.ravel(order="F")[self._p_src[k]]
        values.q[self._var_idx[0][k]] = b
        return True

    def write_linear_constraint(self, values: QpValues, k: int, A, lb, ub) -> bool:
        """Write linear constraint ``k``'s new matrix (scipy CSC on the stored pattern read at set-up,
        sorted indices; None: unchanged) and bounds (None: unchanged) into ``values``; False when
        ``A`` is not on that pattern."""
        shape, indptr, indices = self._a_key[k]
        if A is not None:
            if (getattr(A, "format", None) != "csc" or A.shape != shape or not _equal(A.indptr, indptr)
                    or not _equal(A.indices, indices)):
                return False
            values.A[self._a_dest[k]] = A.data
        if lb is not None:
            r0, r1 = self.row_offsets[k], self.row_offsets[k + 1]
            values.l[r0:r1], values.u[r0:r1] = lb, ub
        return True

    def linear_constraint_values(self, values: QpValues, k: int) -> tuple:
        """``(A, lb, ub)`` of linear constraint ``k`` as ``values`` hold them (``A`` a CSC matrix on
        the stored pattern read at set-up): the inverse of :meth:`write_linear_constraint`."""
        import scipy.sparse

        shape, indptr, indices = self._a_key[k]
        r0, r1 = self.row_offsets[k], self.row_offsets[k + 1]
        A = scipy.sparse.csc_matrix((values.A[self._a_dest[k]], np.frombuffer(indices, np.int32).copy(),
                                     np.frombuffer(indptr, np.int32).copy()), shape=shape)
        return A, values.l[r0:r1].copy(), values.u[r0:r1].copy()

    def write_bounds(self, values: QpValues, k: int, lb, ub) -> bool:
        """Write bounding box ``k``'s new bounds into ``values``; False when another box bounds one of
        its variables (the tightest bounds of both are needed: read instead)."""
        if not self._box_own[k]:
            return False
        rows = self._box_runs[k]                            # a slice when the rows are one run
        values.l[rows], values.u[rows] = lb, ub
        return True

    def bounds_values(self, values: QpValues, k: int) -> tuple:
        """``(lb, ub)`` of bounding box ``k`` as ``values`` hold them: the inverse of :meth:`write_bounds`."""
        return values.l[self._box_rows[k]], values.u[self._box_rows[k]]

    @staticmethod
    def _dense_reader(shape_flat, dest):
        """``(shape, flat indices)`` for reading a small constraint matrix dense, or None."""
        shape, flat = shape_flat
        return (shape, flat) if shape[0] * shape[1] <= 16 * max(flat.size, 1) + 4096 and _distinct(dest) else None

    @staticmethod
    def structure_counts(prog) -> tuple:
        """``(variables, costs, constraints)`` of ``prog``: a change needs a new :class:`QpData`."""
        return prog.num_vars(), len(prog.GetAllCosts()), len(prog.GetAllConstraints())

    def read(self) -> QpValues:
        """The bindings' current values on the fixed patterns.

        Raises
        ------
        DimensionError
            A linear constraint's matrix left its pattern: a nonzero outside it, another number of
            rows, or (read sparse) another stored pattern. An entry no longer stored is read as an
            explicit zero where the matrix is read dense (exact; a new :class:`QpData` drops it).
        """
        P = np.zeros(self._nnz[0])
        q, const = np.zeros(self.n), 0.0
        self._q_now = []
        for e, v, u, src, w, dest, plain in zip(self._quad_e, self._var_idx[0], self._unique[0], self._p_src,
                                                 self._p_w, self._p_dest, self._p_plain):
            Q = e.Q()
            self._q_now.append(Q)
            if plain and self._p_disjoint:
                P[dest] = Q.ravel(order="F")[src]
            elif plain:
                P[dest] += Q.ravel(order="F")[src]
            else:
                P += np.bincount(dest, w * Q.ravel(order="F")[src], minlength=P.size)
            _add(q, v, u, e.b())
            const += e.c()
        for e, v, u in zip(self._lin_e, self._var_idx[1], self._unique[1]):
            _add(q, v, u, e.a())
            const += e.b()
        lo, hi = np.full(self.m, -np.inf), np.full(self.m, np.inf)
        A = self._read_one(lo, hi) if self._one is not None else self._read_all(lo, hi)
        for e, rows, plain in zip(self._boxes_e, self._box_rows, self._box_plain):
            if plain:
                lo[rows] = np.maximum(lo[rows], e.lower_bound())
                hi[rows] = np.minimum(hi[rows], e.upper_bound())
            else:
                np.maximum.at(lo, rows, e.lower_bound())
                np.minimum.at(hi, rows, e.upper_bound())
        return QpValues(P, q, const, A, lo, hi)

    def _read_one(self, lo, hi) -> np.ndarray:
        buf, gidx, n_box = self._one
        e = self._cons_e[0]
        D = e.GetDenseA()
        if D.shape != self._a_dense[0][0]:
            self._pattern_changed(0, e)
        buf[:-1] = D.ravel(order="F")
        A = buf[gidx]
        if np.count_nonzero(A) - n_box != np.count_nonzero(D):
            self._pattern_changed(0, e)
        lo[:D.shape[0]], hi[:D.shape[0]] = e.lower_bound(), e.upper_bound()
        return A

    def _read_all(self, lo, hi) -> np.ndarray:
        A, r0 = np.zeros(self._nnz[1]), 0
        A[self._a_box] = 1.0
        for k, (e, dest, dense) in enumerate(zip(self._cons_e, self._a_dest, self._a_dense)):
            if dense is not None:
                D = e.GetDenseA()
                vals = D.ravel(order="F")[dense[1]]
                if D.shape != dense[0] or np.count_nonzero(vals) != np.count_nonzero(D):
                    self._pattern_changed(k, e)
                A[dest] += vals
            else:
                S = e.get_sparse_A()
                if _csc_key(S) != self._a_key[k]:
                    self._pattern_changed(k, e)
                A += np.bincount(dest, S.data, minlength=A.size)
            r1 = r0 + self._a_key[k][0][0]
            lo[r0:r1], hi[r0:r1] = e.lower_bound(), e.upper_bound()
            r0 = r1
        return A

    @staticmethod
    def _pattern_changed(k, e):
        raise DimensionError(f"QpData: the sparsity pattern of linear constraint {k} "
                             f"({e.get_description() or type(e).__name__}) changed since it was read")

    def hessian_outside_pattern(self) -> bool:
        """A quadratic cost has a nonzero outside ``P``'s pattern (possible with ``"nonzero"``).

        After :meth:`read` it checks the Hessians that read saw; one bitwise equal to one checked
        before is not checked again (a Hessian that never changes costs one memory comparison)."""
        now = getattr(self, "_q_now", None) or [b.evaluator().Q() for b in self._quad]
        if not hasattr(self, "_q_checked"):
            self._q_checked = [None] * len(self._quad)
        for i, (Q, src) in enumerate(zip(now, self._p_src)):
            key = Q.tobytes()
            if key == self._q_checked[i]:
                continue
            inside = np.zeros(Q.size, bool)
            inside[src] = True
            if np.any(np.triu(Q).ravel(order="F")[~inside] != 0):
                return True
            self._q_checked[i] = key
        return False


def _distinct(a) -> bool:
    """No entry of the non-negative integer array ``a`` repeats."""
    return a.size == 0 or int(np.bincount(a).max()) <= 1


def _add(q, v, unique: bool, values) -> None:
    if unique:
        q[v] += values
    else:
        np.add.at(q, v, values)


def _csc_key(S) -> tuple:
    S = S.tocsc()
    return S.shape, S.indptr.tobytes(), S.indices.tobytes()


def _equal(a, key: bytes) -> bool:
    """The index array ``a`` equals the one stored as ``key`` (int32 bytes, as scipy stores it)."""
    a = np.asarray(a)
    return a.dtype == np.int32 and a.nbytes == len(key) and a.tobytes() == key
