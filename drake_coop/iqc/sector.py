"""The sector multiplier: a memoryless nonlinearity ``d = phi(v, t)`` in the sector [alpha, beta].

A (possibly time-varying) scalar map with ``(phi(v) - alpha v)(beta v - phi(v)) >= 0`` for
every v satisfies this inequality pointwise in time, hence for every T

    int_0^T 2 (d - alpha v)(beta v - d) dt
        = int_0^T [v; d]' [[-2 alpha beta, alpha + beta], [alpha + beta, -2]] [v; d] dt >= 0,

a hard IQC with the constant ``Pi`` and the static factorization ``Psi = I``, ``P = Pi``. For
``[alpha, beta] = [0, 1]`` this is ``[[0, 1], [1, -2]]``, the dead-zone / saturation multiplier
Pi_2 (single agent) of Table 2.3.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.iqc.multiplier import Multiplier
from drake_coop.linear.statespace import static_gain

__all__ = ["Sector"]


class Sector(Multiplier):
    """IQC multiplier of a scalar memoryless nonlinearity in the sector ``[alpha, beta]``.

    ``Pi = [[-2 alpha beta, alpha + beta], [alpha + beta, -2]]`` at every frequency.
    ``Pi_22 = -2 < 0`` (strict); ``Pi_11 = -2 alpha beta`` is ``>= 0`` only when
    ``alpha beta <= 0`` and is ``0`` for the default sector [0, 1], so this multiplier alone
    does not have ``Pi_11 > 0`` (NOTES.md).

    Parameters
    ----------
    alpha, beta : float, optional
        Finite sector bounds with ``alpha < beta``; [0, 1] by default (dead zone, saturation).

    Examples
    --------
    >>> m = Sector()
    >>> m.pi(1.0)[0].real
    array([[ 0.,  1.],
           [ 1., -2.]])
    >>> Sector(-1.0, 2.0)
    Sector(alpha=-1.0, beta=2.0)
    """

    hard = True
    requires_positive = False

    @property
    def semidefinite_blocks(self) -> bool:
        """``Pi_11 = -2 alpha beta >= 0`` (``alpha beta <= 0``); ``Pi_22 = -2 < 0`` always."""
        return self._alpha * self._beta <= 0.0

    def __init__(self, alpha: float = 0.0, beta: float = 1.0):
        try:
            a, b = float(alpha), float(beta)
        except (TypeError, ValueError):
            raise DimensionError(f"Sector: alpha and beta must be real numbers, got {alpha!r}, {beta!r}") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise DimensionError(f"Sector: alpha and beta must be finite, got alpha={a}, beta={b}")
        if not a < b:
            raise DimensionError(f"Sector: need alpha < beta, got alpha={a}, beta={b}")
        self._alpha, self._beta = a, b
        self.n_v = self.n_d = 1
        self.name = "sector" if (a, b) == (0.0, 1.0) else f"sector[{a:g},{b:g}]"

    @property
    def alpha(self) -> float:
        """Lower sector bound."""
        return self._alpha

    @property
    def beta(self) -> float:
        """Upper sector bound."""
        return self._beta

    def matrix(self) -> np.ndarray:
        """The constant 2x2 ``Pi``."""
        a, b = self._alpha, self._beta
        return np.array([[-2.0 * a * b + 0.0, a + b + 0.0], [a + b + 0.0, -2.0]])  # + 0.0: no -0.0

    def quadratic_form(self, v, d) -> np.ndarray:
        """``[v; d]' Pi [v; d] = 2 (d - alpha v)(beta v - d)`` for real arrays v, d."""
        v, d = np.asarray(v, dtype=float), np.asarray(d, dtype=float)
        return 2.0 * (d - self._alpha * v) * (self._beta * v - d)

    def factor(self):
        """``Psi = I_2`` (no states) with inputs ``v``, ``d``; ``P = Pi``."""
        psi = static_gain(np.eye(2), inputs={"v": 1, "d": 1}, outputs={"z_psi": 2}, name=self.name)
        return self._check_psi(psi, self.matrix())

    def pi(self, omega) -> np.ndarray:
        """The constant ``Pi`` at every frequency."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        return np.repeat(self.matrix()[None].astype(complex), omega.size, axis=0)

    def __repr__(self):
        return f"Sector(alpha={self._alpha!r}, beta={self._beta!r})"
