"""The acceptance rule of every certificate: an LMI holds only if it holds beyond rounding.

A symmetric matrix ``M`` of order n computed in floating point, and its eigenvalues computed by a
backward-stable solver, are known only to about ``n * eps * ||M||_2`` (``eps`` the machine
epsilon): an eigenvalue of ``-1e-12`` on a matrix of norm ``1e6`` says nothing about its sign.
A certificate therefore accepts ``M < 0`` only when its largest eigenvalue is at least
:func:`acceptance_margin` below zero, and ``M > 0`` only when its smallest one is that far above
(:func:`strictly_negative`, :func:`strictly_positive`). Every certificate of the package
(H-infinity, IQC, KYP storage, sequential LMIs, distributed and cooperative certificates) uses
this one rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EPS", "acceptance_margin", "definiteness", "Definiteness", "strictly_negative", "strictly_positive"]

#: machine epsilon of float64
EPS = float(np.finfo(float).eps)


def acceptance_margin(M, norm: float | None = None) -> float:
    """``n * eps * ||M||_2`` for a square ``M`` of order n: how far from zero an eigenvalue must be
    for its sign to count.

    Parameters
    ----------
    M : array_like
        Square matrix (symmetrized before use).
    norm : float, optional
        ``||M||_2`` when it is known (the largest absolute eigenvalue of a symmetric M).

    Returns
    -------
    float

    Examples
    --------
    >>> acceptance_margin(np.eye(3)) == 3 * EPS
    True
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0] if M.ndim == 2 else 0
    if n == 0:
        return 0.0
    if norm is None:
        norm = float(np.max(np.abs(np.linalg.eigvalsh(0.5 * (M + M.T)))))
    return float(n * EPS * norm)


@dataclass(frozen=True)
class Definiteness:
    """The extreme eigenvalues of a symmetric matrix and its acceptance margin.

    Attributes
    ----------
    min_eig, max_eig : float
        Smallest and largest eigenvalue.
    margin : float
        :func:`acceptance_margin` of the matrix.
    """

    min_eig: float
    max_eig: float
    margin: float

    @property
    def negative(self) -> bool:
        """``max_eig < -margin``: negative definite beyond rounding."""
        return bool(self.max_eig < -self.margin)

    @property
    def positive(self) -> bool:
        """``min_eig > margin``: positive definite beyond rounding."""
        return bool(self.min_eig > self.margin)


def definiteness(M) -> Definiteness:
    """Eigenvalue extremes and acceptance margin of the symmetric part of ``M`` (one
    eigendecomposition). An empty matrix is both negative and positive definite."""
    M = np.asarray(M, dtype=float)
    if M.size == 0:
        return Definiteness(np.inf, -np.inf, 0.0)
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    norm = float(max(abs(ev[0]), abs(ev[-1])))
    return Definiteness(float(ev[0]), float(ev[-1]), acceptance_margin(M, norm))


def strictly_negative(M) -> bool:
    """``M < 0`` beyond rounding: its largest eigenvalue below ``-acceptance_margin(M)``.

    Examples
    --------
    >>> strictly_negative(-np.eye(2)), strictly_negative(np.diag([-1.0, -1e-17]))
    (True, False)
    """
    return definiteness(M).negative


def strictly_positive(M) -> bool:
    """``M > 0`` beyond rounding: its smallest eigenvalue above ``acceptance_margin(M)``."""
    return definiteness(M).positive
