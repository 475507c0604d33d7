"""Helpers of :class:`~drake_coop.lmi.qp_data.QpData`: the CSC pattern of index pairs, the gather
that writes a quadratic cost's entries into ``P``'s data, and the refusal of a program that is not
a convex QP.

Examples
--------
>>> M, dest = csc_pattern([np.array([1, 0])], [np.array([0, 0])], 2, 1)
>>> M.indices.tolist(), dest[0].tolist()
([0, 1], [1, 0])
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import OptionError

__all__ = ["cost_gather", "csc_pattern", "refuse_non_qp"]


def csc_pattern(rows, cols, m, n):
    """The CSC pattern (sorted, unique) of all ``(rows, cols)`` pairs and, for each group, the
    position of each of its pairs in the pattern's data array."""
    import scipy.sparse

    r = np.concatenate(rows) if rows else np.zeros(0, int)
    c = np.concatenate(cols) if cols else np.zeros(0, int)
    key = np.sort(c.astype(np.int64) * m + r)              # CSC order: by column, then row
    uniq = key[np.concatenate([[True], key[1:] != key[:-1]])] if key.size else key
    col = uniq // max(m, 1)
    indptr = np.searchsorted(col, np.arange(n + 1))
    M = scipy.sparse.csc_matrix((np.ones(uniq.size), (uniq % max(m, 1)).astype(np.int32), indptr), shape=(m, n))
    dest = [np.searchsorted(uniq, cc.astype(np.int64) * m + rr) for rr, cc in zip(rows, cols)]
    return M, dest


def refuse_non_qp(prog) -> None:
    """Raise :class:`~drake_coop.errors.OptionError` naming the first cost, constraint or variable
    of ``prog`` that a convex QP cannot hold."""
    from pydrake.solvers import LinearConstraint, LinearCost, QuadraticCost
    from pydrake.symbolic import Variable

    costs, linear = (QuadraticCost, LinearCost), LinearConstraint
    for b in prog.GetAllCosts():
        e = b.evaluator()
        if not isinstance(e, costs):
            raise OptionError(f"QpData: cost {type(e).__name__} ({e.get_description() or b}) is not a quadratic or "
                              f"linear cost; a QP takes QuadraticCost and LinearCost only")
        if hasattr(e, "is_convex") and not e.is_convex():
            raise OptionError(f"QpData: quadratic cost {e.get_description() or b} is not convex")
    for b in prog.GetAllConstraints():
        e = b.evaluator()
        if not isinstance(e, linear):           # LinearEqualityConstraint and BoundingBoxConstraint derive from it
            raise OptionError(f"QpData: constraint {type(e).__name__} ({e.get_description() or b}) is not linear; a "
                              f"QP takes LinearConstraint, LinearEqualityConstraint and BoundingBoxConstraint only")
    kinds = {v.get_type() for v in prog.decision_variables()}
    if kinds - {Variable.Type.CONTINUOUS}:
        raise OptionError(f"QpData: the program has {sorted(str(k) for k in kinds)} variables; a QP takes continuous "
                          f"variables only")


def cost_gather(src, dest, nv: int) -> tuple:
    """``(span, src_c, src_f)`` for writing a quadratic cost's entries into ``P``'s data in one
    gather: the slice of ``P``'s data its entries fill (None unless they fill one contiguous run)
    and, in that order, their flat indices into ``Q`` in C order and into ``Q.T`` in C order (i.e.
    ``Q`` in F order)."""
    if dest.size == 0:
        return None, None, None
    order = np.argsort(dest, kind="stable")
    d = dest[order]
    if d[-1] - d[0] + 1 != d.size or np.any(d[1:] == d[:-1]):
        return None, None, None
    col, row = np.divmod(src[order], nv)               # src: Q(row, col) in F order
    return slice(int(d[0]), int(d[-1]) + 1), row * nv + col, src[order]
