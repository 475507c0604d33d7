"""The norm-bound multiplier: ``||Delta|| <= b`` (``b = 1``: Pi_1 of Table 2.3 and (3.62)).

For any causal operator with induced L2 gain at most ``b`` (a static matrix, an LTI system with
``||Delta||_inf <= b``, a time-varying gain ...), ``d = Delta(v)`` satisfies, for every T::

    int_0^T b^2 |v|^2 - |d|^2 dt >= 0,

the hard IQC with ``Pi = diag(b^2 I_n, -I_n)`` and the static factorization ``Psi = diag(b I, I)``,
``P = diag(I_n, -I_n)``. A bound other than one serves uncertainties that are not contractive,
e.g. ``e^{-s tau} - 1`` (gain 2) beside a delay multiplier. This is the multiplier that supplies ``Pi_11 > 0`` to a combined
multiplier (NOTES.md), so its lambda must stay strictly positive.
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.iqc.multiplier import Multiplier
from drake_coop.linear.statespace import static_gain

__all__ = ["NormBound"]


class NormBound(Multiplier):
    """IQC multiplier of an ``n x n`` uncertainty with induced L2 gain at most one.

    ``Pi(jw) = diag(I_n, -I_n)``: ``Pi_11 = I > 0`` and ``Pi_22 = -I < 0`` (both strict).

    Parameters
    ----------
    bound : float, optional
        The gain bound b > 0 (1 by default).
    n : int, optional
        Channel size (``n_v = n_d = n``); 1 by default. For ``N`` independent scalar
        blocks prefer ``NormBound().repeat(N)``, which gives each block its own lambda; a
        ``NormBound(N)`` is a single full ``N x N`` block.

    Examples
    --------
    >>> m = NormBound()
    >>> m.pi([0.0, 1.0])[1].real
    array([[ 1.,  0.],
           [ 0., -1.]])
    >>> psi, P = m.factor()
    >>> psi.n_states, dict(psi.inputs), dict(psi.outputs)
    (0, {'v': 1, 'd': 1}, {'z_psi': 2})
    """

    hard = True
    requires_positive = True
    semidefinite_blocks = True

    def __init__(self, n: int = 1, bound: float = 1.0):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 1:
            raise DimensionError(f"NormBound: n must be a positive integer, got {n!r}")
        bound = float(bound)
        if not np.isfinite(bound) or bound <= 0:
            raise DimensionError(f"NormBound: bound must be finite and > 0, got {bound!r}")
        self._n = int(n)
        self._bound = bound
        self.n_v = self.n_d = self._n
        self.name = "norm_bound" if self._n == 1 else f"norm_bound({self._n})"
        if bound != 1.0:
            self.name += f"<={bound:g}"

    @property
    def bound(self) -> float:
        """The gain bound b."""
        return self._bound

    @property
    def n(self) -> int:
        """Channel size."""
        return self._n

    def _P(self) -> np.ndarray:
        n = self._n
        return np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), -np.eye(n)]])

    def factor(self):
        """``Psi = diag(b I_n, I_n)`` (no states) with inputs ``v``, ``d``; ``P = diag(I_n, -I_n)``."""
        n = self._n
        psi = static_gain(np.diag(np.r_[np.full(n, self._bound), np.ones(n)]), inputs={"v": n, "d": n}, outputs={"z_psi": 2 * n}, name=self.name)
        return self._check_psi(psi, self._P())

    def pi(self, omega) -> np.ndarray:
        """``diag(b^2 I_n, -I_n)`` at every frequency."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        Pi = self._P()
        Pi[: self._n, : self._n] *= self._bound**2
        return np.repeat(Pi[None].astype(complex), omega.size, axis=0)

    def __repr__(self):
        return f"NormBound(n={self._n})" if self._bound == 1.0 else f"NormBound(n={self._n}, bound={self._bound:g})"
