"""The Zames-Falb multiplier: an odd monotone nonlinearity with slope in [0, 1].

For a memoryless odd map phi with ``0 <= (phi(x) - phi(y)) / (x - y) <= 1`` and a stable LTI
filter ``H`` whose impulse response (``h`` plus any direct term ``D delta``) has
``||h||_1 <= 1``, ``d = phi(v)`` satisfies (Zames and Falb 1968; Megretski and Rantzer 1997,
the IQC list) the frequency-domain IQC with

    Pi(jw) = [[0,              1 + H(jw)             ],
              [1 + H(-jw),     -2 (1 + Re H(jw))      ]].

Derivation in short: ``v - phi(v)`` and ``phi`` are both monotone, so
``int (v - d)((delta -/+ h) * d) dt >= 0`` for odd phi and any h with ``||h||_1 <= 1``
(h may change sign because phi is odd); in the frequency domain this is the form above. It is
an infinite-horizon (soft) IQC: ``hard = False``. ``Pi_11 = 0``; ``Pi_22 <= -2 (1 - ||h||_1)``
``<= 0``, strictly negative for ``H = 1/(s + 1)`` (``Re H > 0``).

The default filter is ``H(s) = 1/(s + 1)`` (Pi_3 single agent of Table 2.3, Pi_2 of (3.62)).
A given ``H`` must be a stable SISO StateSpace; ``||h||_1 <= 1`` is checked by
:func:`impulse_l1`: exactly (``||h||_1 = |H(0)|``) when the sampled impulse response has one
sign, otherwise numerically (sign changes of h located on a fine grid, h integrated exactly
between them); the sign test and the root search are numerical checks, not proofs.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError, StabilityError
from drake_coop.iqc.multiplier import Multiplier
from drake_coop.linear.statespace import StateSpace

__all__ = ["ZamesFalb", "impulse_l1", "default_filter", "stable_siso"]

_L1_TOL = 1e-6
_MAX_SAMPLES = 1_000_000


def default_filter() -> StateSpace:
    """``H(s) = 1/(s + 1)``, the filter used by the dissertation."""
    return StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], name="H")


def stable_siso(H, owner: str) -> StateSpace:
    """``H`` checked to be a stable SISO StateSpace (the filter of a Zames-Falb or slowly-varying
    multiplier).

    Parameters
    ----------
    H : StateSpace or None
        None gives :func:`default_filter`.
    owner : str
        Named in the error messages.

    Returns
    -------
    StateSpace
        A copy of H (named ``"H"`` when it has no name).

    Raises
    ------
    DimensionError
        If H is not a SISO StateSpace.
    StabilityError
        If H is not stable.
    """
    if H is None:
        return default_filter()
    if not isinstance(H, StateSpace):
        raise DimensionError(f"{owner}: H must be a SISO StateSpace, got {type(H).__name__}")
    if H.shape != (1, 1):
        raise DimensionError(f"{owner}: H must be SISO (1x1), got {H.n_outputs}x{H.n_inputs}")
    if not H.is_stable():
        worst = float(np.max(H.poles().real))
        raise StabilityError(f"{owner}: H must be stable, but it has a pole with real part {worst:.6g}")
    return StateSpace(H.A, H.B, H.C, H.D, name=H.name or "H")


def _modal(H: StateSpace):
    """``(lam, coef)`` with ``h(t) = Re sum coef_k exp(lam_k t)``, or None if not diagonalizable."""
    lam, V = np.linalg.eig(H.A)
    if np.linalg.cond(V) >= 1e8:
        return None
    return lam, (H.C @ V).ravel() * np.linalg.solve(V, H.B).ravel()


def _impulse(H: StateSpace, t: np.ndarray) -> np.ndarray:
    """Impulse response ``C exp(A t) B`` of the strictly proper part at the times t."""
    if H.n_states == 0:
        return np.zeros_like(t)
    modal = _modal(H)
    if modal is not None:
        lam, coef = modal
        return np.real(np.exp(np.outer(t, lam)) @ coef)
    from scipy.linalg import expm

    out = np.empty_like(t)
    for k0 in range(0, t.size, 4096):  # stacked expm, in chunks
        tk = t[k0:k0 + 4096]
        E = expm(H.A[None] * tk[:, None, None])
        out[k0:k0 + 4096] = np.einsum("i,fij,j->f", H.C[0], E, H.B[:, 0])
    return out


def _time_grid(H: StateSpace) -> np.ndarray:
    lam = H.poles()
    sigma = float(np.min(-lam.real))
    rho = float(np.max(np.abs(lam)))
    t_max = (40.0 + 10.0 * H.n_states) / sigma
    n = int(min(_MAX_SAMPLES, max(4001, math.ceil(t_max * rho / 0.01))))
    return np.linspace(0.0, t_max, n)


def _l1_modal(H: StateSpace, t: np.ndarray, h: np.ndarray) -> float:
    """``int |h|`` from the sign changes of h (located on the grid, refined by brentq) and the
    exact integral of the modal sum between them."""
    from scipy.optimize import brentq

    lam, coef = _modal(H)

    def h_at(x):
        return float(np.real(np.exp(lam * x) @ coef))

    def prim(x):  # antiderivative vanishing at infinity
        return 0.0 if math.isinf(x) else float(np.real((np.exp(lam * x) / lam) @ coef))

    sgn = np.sign(h)
    idx = np.nonzero(sgn[:-1] * sgn[1:] < 0)[0]
    cuts = [0.0] + [brentq(h_at, t[i], t[i + 1], xtol=1e-15, rtol=1e-14) for i in idx] + [math.inf]
    return float(sum(abs(prim(b) - prim(a)) for a, b in zip(cuts[:-1], cuts[1:])))


def impulse_l1(H: StateSpace) -> tuple[float, str]:
    """``||h||_1`` of a stable SISO filter, counting a direct term ``D`` as ``|D|``.

    Returns
    -------
    value : float
        The L1 norm of the impulse response (measure ``D delta + h``).
    method : str
        ``"exact"`` when the sampled strictly proper response has one sign and ``D`` shares it
        (then ``||h||_1 = |H(0)|``); ``"numerical"`` otherwise: the sign changes of h are
        located on a uniform grid resolving the fastest mode (up to a time where every mode
        has decayed by ``exp(-40)`` or more) and h is integrated exactly between them (modal
        form), or by the trapezoid rule when A is not diagonalizable.

    Examples
    --------
    >>> impulse_l1(default_filter())
    (1.0, 'exact')
    """
    H = stable_siso(H, "impulse_l1")
    D = float(H.D[0, 0])
    dc = float(np.real(H.evaluate(0.0))[0, 0])
    if H.n_states == 0:
        return abs(D), "exact"
    t = _time_grid(H)
    h = _impulse(H, t)
    scale = float(np.max(np.abs(h))) or 1.0
    if (np.all(h >= -1e-12 * scale) and D >= 0.0) or (np.all(h <= 1e-12 * scale) and D <= 0.0):
        return abs(dc), "exact"
    if _modal(H) is not None:
        return abs(D) + _l1_modal(H, t, h), "numerical"
    a = np.abs(h)
    return abs(D) + float(np.sum(0.5 * (a[1:] + a[:-1]) * np.diff(t))), "numerical"


class ZamesFalb(Multiplier):
    """Zames-Falb IQC multiplier of a scalar odd monotone nonlinearity with slope in [0, 1].

    ``Pi(jw) = [[0, 1 + H(jw)], [1 + H(-jw), -2 (1 + Re H(jw))]]`` (soft IQC).

    Parameters
    ----------
    H : StateSpace, optional
        Stable SISO filter with ``||h||_1 <= 1``; ``1/(s + 1)`` by default. Rejected with
        :class:`~drake_coop.errors.StabilityError` when unstable and with
        :class:`~drake_coop.errors.DimensionError` when ``|H(0)| > 1`` or the (numerical)
        ``||h||_1`` exceeds 1. For the non-odd monotone case one would need ``h >= 0`` and
        the sign ``1 - H``; this class is for odd nonlinearities (saturation, dead zone).

    Notes
    -----
    Factorization: ``z_psi = [v; d; H d]`` (the states of H, driven by d) and

        P = [[0, 1, 1], [1, -2, -1], [1, -1, 0]],

    so ``Psi^* P Psi = Pi`` exactly. ``Pi_11 = 0``: combine with a norm-bound multiplier
    (lambda > 0) for a J-spectral factorization (NOTES.md).

    Examples
    --------
    >>> m = ZamesFalb()
    >>> np.round(m.pi([0.0])[0], 12)
    array([[ 0.+0.j,  2.+0.j],
           [ 2.+0.j, -4.+0.j]])
    >>> m.l1_norm
    1.0
    """

    hard = False
    requires_positive = False
    semidefinite_blocks = True  # Pi_11 = 0, Pi_22 <= 0

    def __init__(self, H: StateSpace | None = None):
        owner = "ZamesFalb"
        self._H = stable_siso(H, owner)
        dc = float(np.real(self._H.evaluate(0.0))[0, 0])
        if abs(dc) > 1.0 + 1e-12:
            raise DimensionError(f"{owner}: the filter needs ||h||_1 <= 1, but |H(0)| = {abs(dc):.6g} > 1 "
                                 f"(and ||h||_1 >= |H(0)|)")
        l1, method = impulse_l1(self._H)
        tol = 1e-12 if method == "exact" else _L1_TOL
        if l1 > 1.0 + tol:
            raise DimensionError(f"{owner}: the filter needs ||h||_1 <= 1, got ||h||_1 = {l1:.6g} "
                                 f"({method}; H(0) = {dc:.6g})")
        self._l1, self._l1_method = l1, method
        self.n_v = self.n_d = 1
        self.name = "zames_falb"

    @property
    def H(self) -> StateSpace:
        """The filter (a copy)."""
        return self._H.copy()

    @property
    def l1_norm(self) -> float:
        """``||h||_1`` of the filter, as checked in the constructor."""
        return self._l1

    @property
    def l1_method(self) -> str:
        """``"exact"`` or ``"numerical"``, see :func:`impulse_l1`."""
        return self._l1_method

    def factor(self):
        """``Psi``: inputs ``v``, ``d``; states of H; outputs ``z_psi = [v; d; H d]``; P constant."""
        H = self._H
        n = H.n_states
        A = H.A
        B = np.hstack([np.zeros((n, 1)), H.B])
        C = np.vstack([np.zeros((2, n)), H.C])
        D = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, float(H.D[0, 0])]])
        psi = StateSpace(A, B, C, D, inputs={"v": 1, "d": 1}, outputs={"z_psi": 3}, name=self.name)
        P = np.array([[0.0, 1.0, 1.0], [1.0, -2.0, -1.0], [1.0, -1.0, 0.0]])
        return self._check_psi(psi, P)

    def pi(self, omega) -> np.ndarray:
        """Closed form from ``H(jw)`` (not from the factorization)."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        h = self._H.freqresp(omega)[:, 0, 0]
        out = np.zeros((omega.size, 2, 2), complex)
        out[:, 0, 1] = 1.0 + h
        out[:, 1, 0] = 1.0 + np.conj(h)
        out[:, 1, 1] = -2.0 * (1.0 + h.real)
        return out

    def __repr__(self):
        H = self._H
        if H.n_states == 1 and np.allclose([H.A[0, 0], H.B[0, 0] * H.C[0, 0], H.D[0, 0]], [-1.0, 1.0, 0.0]):
            return "ZamesFalb(H=1/(s+1))"
        return f"ZamesFalb(H=<{H.n_states}-state filter, ||h||_1={self._l1:.4g}>)"
