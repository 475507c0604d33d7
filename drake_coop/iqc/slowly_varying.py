"""The slowly-time-varying parameter multiplier (Pi_2 multi-agent of Table 2.3).

The uncertainty is ``d(t) = delta(t) v(t)`` with a real scalar ``delta``, ``|delta(t)| <= 1``
and ``|delta'(t)| <= rate_bound``. For a stable SISO filter ``H`` and ``nu > 0`` we implement

    Pi(jw) = [[(1 + nu) (H(-jw) H(jw) + phi^2 / nu),   0              ],
              [0,                                      -H(-jw) H(jw)  ]]

which is the table's entry read with its missing closing brace after ``phi(H, d)^2 / nu I``:
Table 2.3 prints ``(1 + nu){H(-jw)H(jw) + phi(H,d)^2/nu I`` with the brace never closed.

Why it is an IQC (Megretski and Rantzer 1997, the slowly-varying entry of the IQC list):
write ``H d = delta (H v) + e`` with the commutator ``e = (H delta - delta H) v``. If
``||H delta - delta H|| <= phi`` then, by ``|a + b|^2 <= (1 + nu)|a|^2 + (1 + 1/nu)|b|^2`` and
``|delta| <= 1``, ``||H d||^2 <= (1 + nu) ||H v||^2 + (1 + nu) (phi^2 / nu) ||v||^2``: the
form above. Every operator involved is causal, so the same holds on every ``[0, T]``
(``P_T e = P_T (H delta - delta H) P_T v``): the IQC is *hard* with
``z_psi = [H v; v; H d]`` and ``P = diag(1 + nu, (1 + nu) phi^2 / nu, -1)``.

The commutator gain (``phi(H, d)`` of the table) follows from
``e(t) = int h(t - s) (delta(s) - delta(t)) v(s) ds`` (a direct term of H commutes with delta)
and ``|delta(s) - delta(t)| <= min(d |t - s|, 2)``: by Young's inequality
``||e|| <= ||min(d tau, 2) h(tau)||_1 ||v||``. For a first-order ``H = g/(s + a)`` this is::

    phi_min = |g| d (1 - exp(-2 a / d)) / a^2,

for ``H = 1/(s + 1)``: ``phi_min = d (1 - exp(-2/d))`` (<= d). Higher-order filters use the
certified bound ``min(d ||C (sI - A)^-1||_inf ||(sI - A)^-1 B||_inf, 2 ||H - D||_inf)`` (from
``e = -C (sI - A)^-1 delta' (sI - A)^-1 B v``). The dissertation's ``phi = 1`` with
``H = 1/(s + 1)`` is therefore valid only for ``rate_bound <= 1.2550`` (root of
``d (1 - exp(-2/d)) = 1``); the dissertation does not state the rate bound.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.iqc.multiplier import Multiplier
from drake_coop.iqc.zames_falb import stable_siso
from drake_coop.linear.norms import hinf_peak
from drake_coop.linear.statespace import StateSpace

__all__ = ["SlowlyVarying", "commutator_bound"]

_PHI_RTOL = 1e-9


def _positive_real(name, value, owner, allow_zero=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DimensionError(f"{owner}: {name} must be a real number, got {value!r}") from None
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        need = ">= 0" if allow_zero else "> 0"
        raise DimensionError(f"{owner}: {name} must be finite and {need}, got {x}")
    return x


def commutator_bound(H: StateSpace | None, rate_bound: float) -> float:
    """An upper bound ``phi_min`` on the gain of ``H delta - delta H`` over all real
    ``delta(t)`` with ``|delta| <= 1`` and ``|delta'| <= rate_bound``.

    Exact kernel bound for first-order filters, certified H-infinity bounds otherwise (see the
    module docstring).

    Examples
    --------
    >>> round(commutator_bound(None, 1.0), 6)   # H = 1/(s + 1): 1 - exp(-2)
    0.864665
    """
    H = stable_siso(H, "commutator_bound")
    d = _positive_real("rate_bound", rate_bound, "commutator_bound", allow_zero=True)
    if d == 0.0 or H.n_states == 0:
        return 0.0
    if H.n_states == 1:
        a = -float(H.A[0, 0])
        g = abs(float(H.C[0, 0] * H.B[0, 0]))
        return g * d * (-math.expm1(-2.0 * a / d)) / a**2
    n = H.n_states
    left = StateSpace(H.A, np.eye(n), H.C, np.zeros((1, n)))
    right = StateSpace(H.A, H.B, np.eye(n), np.zeros((n, 1)))
    strict = StateSpace(H.A, H.B, H.C, np.zeros((1, 1)))
    prod = d * hinf_peak(left).upper * hinf_peak(right).upper
    return float(min(prod, 2.0 * hinf_peak(strict).upper))


class SlowlyVarying(Multiplier):
    """IQC multiplier of ``d = delta(t) v`` with ``|delta| <= 1``, ``|delta'| <= rate_bound``.

    ``Pi = diag((1 + nu)(|H|^2 + phi^2 / nu), -|H|^2)``: ``Pi_11 > 0`` (strict when
    ``phi > 0``), ``Pi_22 = -|H(jw)|^2 <= 0`` (strict at finite frequencies, tending to 0 as
    ``w -> inf`` for a strictly proper H). Hard IQC.

    Parameters
    ----------
    rate_bound : float
        Bound ``d >= 0`` on ``|delta'(t)|`` (1/s).
    H : StateSpace, optional
        Stable SISO filter; ``1/(s + 1)`` by default (Table 2.3).
    nu : float, optional
        The Young-inequality weight ``nu > 0``; 1 by default (as in 2.4).
    phi : float, optional
        Commutator gain bound ``phi(H, d)``. By default the smallest value this module
        certifies, :func:`commutator_bound`; a given ``phi`` must be at least that (it may be
        larger: the dissertation's ``phi = 1`` is accepted for ``rate_bound <= 1.2550``).

    Notes
    -----
    A slower ``rate_bound`` gives a smaller ``phi`` and so a smaller ``Pi_11`` with the same
    ``H`` and ``nu``: the IQC constrains ``Delta`` more tightly. At ``rate_bound = 0``
    (a constant parameter) ``phi = 0`` and ``Pi_11 = (1 + nu) |H|^2``.

    Examples
    --------
    >>> m = SlowlyVarying(0.5)
    >>> round(m.phi, 6), m.nu
    (0.490842, 1.0)
    >>> np.round(m.pi([0.0])[0].real, 6)
    array([[ 2.481852,  0.      ],
           [ 0.      , -1.      ]])
    """

    hard = True
    requires_positive = False
    semidefinite_blocks = True  # Pi_11 = (1 + nu)(|H|^2 + phi^2 / nu) >= 0, Pi_22 = -|H|^2 <= 0

    def __init__(self, rate_bound: float, H: StateSpace | None = None, nu: float = 1.0, phi: float | None = None):
        owner = "SlowlyVarying"
        self._rate = _positive_real("rate_bound", rate_bound, owner, allow_zero=True)
        self._nu = _positive_real("nu", nu, owner)
        self._H = stable_siso(H, owner)
        self._phi_min = commutator_bound(self._H, self._rate)
        if phi is None:
            self._phi = self._phi_min
        else:
            p = _positive_real("phi", phi, owner, allow_zero=True)
            if p < self._phi_min * (1.0 - _PHI_RTOL):
                raise DimensionError(
                    f"{owner}: phi = {p:.6g} is below the commutator gain bound {self._phi_min:.6g} certified for "
                    f"rate_bound = {self._rate:.6g}; give phi >= {self._phi_min:.6g} or a smaller rate_bound")
            self._phi = p
        self.n_v = self.n_d = 1
        self.name = "slowly_varying"

    @property
    def rate_bound(self) -> float:
        """Bound on ``|delta'(t)|``."""
        return self._rate

    @property
    def nu(self) -> float:
        return self._nu

    @property
    def phi(self) -> float:
        """The commutator gain bound used in Pi."""
        return self._phi

    @property
    def phi_min(self) -> float:
        """The smallest ``phi`` certified for ``rate_bound`` (:func:`commutator_bound`)."""
        return self._phi_min

    @property
    def H(self) -> StateSpace:
        """The filter (a copy)."""
        return self._H.copy()

    def _weights(self):
        nu, phi = self._nu, self._phi
        return 1.0 + nu, (1.0 + nu) * phi**2 / nu

    def factor(self):
        """``Psi``: states ``[x_Hv; x_Hd]``, ``z_psi = [H v; v; H d]``; ``P = diag(1 + nu,
        (1 + nu) phi^2 / nu, -1)``."""
        H = self._H
        n = H.n_states
        Z = np.zeros((n, n))
        zc, zb = np.zeros((1, n)), np.zeros((n, 1))
        A = np.block([[H.A, Z], [Z, H.A]])
        B = np.block([[H.B, zb], [zb, H.B]])
        C = np.block([[H.C, zc], [zc, zc], [zc, H.C]])
        Dh = float(H.D[0, 0])
        D = np.array([[Dh, 0.0], [1.0, 0.0], [0.0, Dh]])
        psi = StateSpace(A, B, C, D, inputs={"v": 1, "d": 1}, outputs={"z_psi": 3}, name=self.name)
        w1, w2 = self._weights()
        return self._check_psi(psi, np.diag([w1, w2, -1.0]))

    def pi(self, omega) -> np.ndarray:
        """Closed form from ``|H(jw)|^2`` (not from the factorization)."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        h2 = np.abs(self._H.freqresp(omega)[:, 0, 0]) ** 2
        w1, w2 = self._weights()
        out = np.zeros((omega.size, 2, 2), complex)
        out[:, 0, 0] = w1 * h2 + w2
        out[:, 1, 1] = -h2
        return out

    def __repr__(self):
        return f"SlowlyVarying(rate_bound={self._rate!r}, nu={self._nu!r}, phi={self._phi:.6g})"
