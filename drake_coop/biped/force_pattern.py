"""Fixed sparsity patterns of the force QP's updated constraint matrices
(:class:`drake_coop.biped.force_qp.ForceQP`).

The dynamics and contact rows change value on every solve but never pattern: :class:`OnesTerms`
gives every structurally possible entry of the agents' blocks (whatever the values at a state:
zero velocities zero the Coriolis terms, ``theta_0 = 0`` zeros Jacobian entries), and
:class:`PatternMatrix` holds one scipy CSC matrix on such a pattern, whose values are written in
place (scipy's constructor from coordinates sorts them on every call: ~0.2 ms at N = 6).

Examples
--------
>>> import numpy as np
>>> m = PatternMatrix(np.array([1, 0, 1]), np.array([0, 1, 1]), (2, 2))
>>> m.set(np.array([1.0, 2.0, 0.0])).toarray().tolist()        # explicit zeros stay stored
[[0.0, 2.0], [1.0, 0.0]]
>>> m.matrix.nnz
3
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.lmi.qp_patterns import csc_pattern

__all__ = ["OnesTerms", "PatternMatrix"]


class OnesTerms:
    """Agent terms (``M``, ``C``, ``G``, ``Jc`` of an AgentTerms) with every structurally possible
    entry 1: the base's (n = 6) by default, :meth:`leg` a leg's (9)."""

    def __init__(self, n: int = 6):
        self.M = self.C = np.ones((n, n))
        self.G = np.ones(n)
        self.Jc = np.ones((3, n))

    def leg(self) -> OnesTerms:
        """The terms of a leg agent (n = 9)."""
        return OnesTerms(9)


class PatternMatrix:
    """A CSC matrix on the fixed pattern of entries ``(rows[i], cols[i])`` (distinct), its values
    given in that order.

    Parameters
    ----------
    rows, cols : array_like of int
    shape : tuple

    Attributes
    ----------
    matrix : scipy.sparse.csc_matrix
        The matrix (sorted indices, every pattern entry stored), updated in place by :meth:`set`.
    """

    def __init__(self, rows, cols, shape):
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        # the pattern and each entry's place in its data: the workspace's own construction
        self.matrix, (dest,) = csc_pattern([rows], [cols], *shape)
        if self.matrix.nnz != rows.size:
            raise DimensionError("PatternMatrix: an entry repeats")
        self.order = np.empty_like(dest)                 # data[k] = values[order[k]]: one gather per set
        self.order[dest] = np.arange(dest.size)
        self.matrix.data[:] = 0.0

    def set(self, values):
        """Write ``values`` (in the order of the entries given) into :attr:`matrix`; returns it."""
        np.take(values, self.order, out=self.matrix.data)
        return self.matrix
