"""The LMPC's soft-constraint matrix as OSQP data: a CSC matrix on its structural pattern whose
values are gathered from :class:`~drake_coop.mpc.condensed.ToeplitzQp`'s constraint entries, on
two patterns (with the approach rows' ``z`` entries, and without them when no docking point is
given: those rows are zero in ``z`` and bounded by +inf then, and Drake passes stored zeros on to
OSQP, which would carry them, 1495 of the 4797 entries at M = 14, through its factorizations and
every iteration), evaluated when the QP backend needs them (:meth:`RowMatrices.fill`), and the rows' values
``A [z; s]`` from the Toeplitz structure without the matrix (:meth:`RowMatrices.product`: the
row-screening check, :class:`~drake_coop.lmi.osqp_screen.RowScreen`).

Examples
--------
>>> import numpy as np
>>> from drake_coop.mpc.condensed import ToeplitzQp
>>> tq = ToeplitzQp(2, 2, 1, np.eye(2))
>>> pat = np.array([[1, 0, 1, 0], [1, 0, 1, 0], [1, 1, 1, 0], [1, 1, 1, 0]], bool)
>>> rows = RowMatrices(tq, pat, np.arange(4), n_box=2, n_app=0)
>>> _ = tq.constraint_values(np.array([[1.0, 2.0], [3.0, 4.0]]))      # B_0 = (1, 3), B_1 = (2, 4)
>>> rows.fill().toarray().tolist()
[[1.0, 0.0, -1.0, 0.0], [3.0, 0.0, -1.0, 0.0], [2.0, 1.0, -1.0, 0.0], [4.0, 3.0, -1.0, 0.0]]
>>> zs = np.array([1.0, 1.0, 0.5, 0.0])
>>> bool(np.allclose(rows.product(zs), rows.fill() @ zs))
True
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from drake_coop.mpc.condensed import prediction_pattern
from drake_coop.plants.quadrotor import N_U, N_X, quadrotor_linearization

__all__ = ["RowMatrices", "structural_pattern"]


def structural_pattern(params, C_all, n_box: int, M: int) -> np.ndarray:
    """The pattern (M q, M m + 2) of the stacked rows ``[C_all H_r z, -1 in the slack column of the
    row's group]`` (``q`` rows per step, the first ``n_box`` on slack 0): the entries of ``A^t B``
    that can be nonzero, boolean products of the patterns of the Jacobians of (5.1) (sampled at
    three random states and inputs around hover)."""
    n, m, Mm = N_X, N_U, M * N_U
    pat_a, pat_b = np.eye(n, dtype=bool), np.zeros((n, m), bool)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = rng.uniform(-0.5, 0.5, n)
        u = params.hover_input() + rng.uniform(-0.5, 0.5, m)
        _, Ac, Bc = quadrotor_linearization(x, u, params)
        pat_a |= Ac != 0
        pat_b |= Bc != 0
    Hp = prediction_pattern(pat_a, pat_b, M)[1:].astype(int)
    q = C_all.shape[0]
    pat = np.zeros((M, q, Mm + 2), bool)
    pat[:, :, :Mm] = (np.abs(C_all) @ Hp) > 0
    pat[:, :n_box, Mm], pat[:, n_box:, Mm + 1] = True, True
    return pat.reshape(-1, Mm + 2)


class RowMatrices:
    """The constraint rows ``keep`` (of the stacked ``M q`` rows, ``q = n_box + n_app`` per step)
    over ``[z; s]``: ``C H_r z - s_g`` (``g``: 0 for the first ``n_box`` rows of a step, 1 for the
    approach rows).

    Parameters
    ----------
    tq : ToeplitzQp
        Its last :meth:`~drake_coop.mpc.condensed.ToeplitzQp.step` holds the entries.
    pattern : numpy.ndarray of bool (len(keep), M m + 2)
        The structural pattern of the kept rows (slack columns included).
    keep : numpy.ndarray of int
    n_box, n_app : int

    Attributes
    ----------
    csc, take : dict
        Per pattern (``True``: with the approach rows' ``z`` entries): the CSC matrix and the index
        of its entries into the Toeplitz buffer.
    dock : bool
        The pattern in use (:meth:`select`).
    """

    def __init__(self, tq, pattern, keep, n_box: int, n_app: int):
        self.tq, self.keep = tq, np.asarray(keep, np.intp)
        self.Mm = pattern.shape[1] - 2
        j = self.keep % (n_box + n_app)
        self.row_slack = (j >= n_box).astype(np.intp)          # the slack of each row's group
        self._box_rows = (j < n_box).astype(float)             # rows with z entries without a dock
        nodock = pattern.copy()
        nodock[j >= n_box, :self.Mm] = False
        self.csc, self.take = {}, {}
        for dock, pat in ((True, pattern), (False, nodock)):
            self.csc[dock], self.take[dock] = self._csc_on_pattern(pat)
        self.dock = True

    def _csc_on_pattern(self, pat):
        A = scipy.sparse.csc_matrix(pat.astype(float))
        A.sort_indices()
        rows, cols = A.indices, np.repeat(np.arange(pat.shape[1]), np.diff(A.indptr))
        take = self.tq.entry_index(self.keep[rows], cols)
        A.data[:] = self.tq.constraint_values(np.zeros((self.tq.n, self.Mm)))[take]
        return A, take

    def select(self, dock: bool):
        """Use the pattern with (True) or without the approach rows' ``z`` entries; its matrix."""
        self.dock = bool(dock)
        return self.csc[self.dock]

    def fill(self, entries=None):
        """The matrix of the pattern in use with the values of the last Toeplitz step (``entries``:
        only the values of those of its stored entries, in CSC order)."""
        if entries is not None:
            return self.tq.values.take(self.take[self.dock].take(entries), mode="clip")
        A = self.csc[self.dock]
        self.tq.values.take(self.take[self.dock], out=A.data, mode="clip")
        return A

    def product(self, zs) -> np.ndarray:
        """``A [z; s]`` of the pattern in use at the last Toeplitz step, without forming ``A``."""
        v = self.tq.row_products(zs[:self.Mm]).ravel().take(self.keep, mode="clip")
        if not self.dock:
            v *= self._box_rows
        v -= zs[self.Mm:].take(self.row_slack, mode="clip")
        return v
