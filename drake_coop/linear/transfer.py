"""Rational transfer functions as :class:`~drake_coop.linear.StateSpace` systems."""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.linear.statespace import StateSpace

__all__ = ["transfer_function"]


def transfer_function(num, den, *, inputs=None, outputs=None, name: str = "") -> StateSpace:
    """The SISO system ``num(s) / den(s)`` in phase-variable (controllable companion) form.

    With ``den = s^n + a_{n-1} s^{n-1} + ... + a_0`` (normalized by its leading coefficient) and
    ``num = D den + c_{n-1} s^{n-1} + ... + c_0``, the states are ``x, x', ..., x^(n-1)`` of
    ``den(s) x = u``: ``A`` is the companion matrix with last row ``-a_0 .. -a_{n-1}``,
    ``B = e_n``, ``C = [c_0 .. c_{n-1}]``.

    Parameters
    ----------
    num, den : sequence of float
        Coefficients, highest power first; ``len(num) <= len(den)`` (proper), ``den[0] != 0``.
    inputs, outputs : mapping, optional
        Group names of the single input and output (default ``u`` / ``y``).
    name : str, optional

    Raises
    ------
    DimensionError
        An improper or empty transfer function, a zero leading coefficient, non-finite entries.

    Examples
    --------
    >>> W = transfer_function([9.0], [1.0, 3.6, 9.0])
    >>> W.A.tolist(), W.C.tolist(), W.dcgain().item()
    ([[0.0, 1.0], [-9.0, -3.6]], [[9.0, 0.0]], 1.0)
    >>> transfer_function([0.5, 50.0], [1.0, 5.0]).D.item()
    0.5
    """
    b = np.atleast_1d(np.asarray(num, dtype=float))
    a = np.atleast_1d(np.asarray(den, dtype=float))
    if b.ndim != 1 or a.ndim != 1 or b.size == 0 or a.size == 0:
        raise DimensionError(f"transfer_function {name!r}: num and den must be nonempty coefficient lists")
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))) or a[0] == 0:
        raise DimensionError(f"transfer_function {name!r}: coefficients must be finite with den[0] != 0, got "
                             f"{b.tolist()} / {a.tolist()}")
    if b.size > a.size:
        raise DimensionError(f"transfer_function {name!r}: improper ({b.size - 1} zeros > {a.size - 1} poles)")
    n = a.size - 1
    a, b = a / a[0], np.concatenate([np.zeros(a.size - b.size), b]) / a[0]
    d = b[0]
    c = (b[1:] - d * a[1:])[::-1]                     # c_0 .. c_{n-1}
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    if n:
        A[:n - 1, 1:] = np.eye(n - 1)
        A[n - 1] = -a[1:][::-1]
        B[n - 1, 0] = 1.0
    return StateSpace(A, B, c.reshape(1, n), [[d]], inputs=inputs, outputs=outputs, name=name)
