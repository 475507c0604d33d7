"""The constant-delay multiplier (Pi_3 multi-agent of Table 2.3).

The uncertainty is the delay minus identity, ``d = (exp(-s tau) - 1) v`` with a constant
``tau in [0, max_delay]`` (the delayed signal is ``v + d``). For every w,
``|exp(-j w tau) - 1| = 2 |sin(w tau / 2)| <= env(w)`` with the exact envelope over tau

    env(w) = 2 sin(w T / 2)  for w T <= pi,   2  for w T >= pi      (T = max_delay),

so a stable rational cover ``W`` with ``|W(jw)| >= env(w)`` gives ``|d^|^2 <= |W v^|^2``
pointwise in frequency: ``Pi = diag(|W(jw)|^2, -1)``, ``Psi = diag(W, 1)``,
``P = diag(1, -1)``. ``Pi_11 = |W|^2 >= 0`` (zero only at w = 0), ``Pi_22 = -1 < 0``.

Covers (``x = T s``), chosen by minimax optimization of ``max |W| / env`` and rounded:

* ``order=1``: ``W = 2.45 x / (x + 2)``; margin ``min |W| / env - 1 = 7.6e-3`` (at
  ``w T = 2.57``), tightness ``max |W| / env = 1.225`` (as ``w -> 0`` and ``w -> inf``).
* ``order=2`` (default): ``W = (2.01 x^2 + 5.3875 x) / (x^2 + 3.832 x + 5.361)``; margin
  ``4.9e-3`` (both ends), tightness ``1.0398`` (at ``w T = 4.57``).

Both were verified on ``w T`` in [1e-6, 1e6] (400001 log-spaced points) against the exact
envelope. The constructor repeats the check on every instance and raises if it fails: on 20000
log-spaced points of ``w T`` in [1e-4, 1e4] it requires ``min(|W(x_i)|, |W(x_i+1)|) >=
(1 + 1e-3) env(x_i+1)`` on each grid interval (env is nondecreasing, so this also covers the
points between), and the same margin for the asymptotes ``|W(j inf)| / 2`` and
``lim |W(jx)| / x`` (``env(x) <= x``). This interval test is conservative: it reports margins
7.3e-3 (order 1) and 4.0e-3 (order 2) for the exact 7.6e-3 and 4.9e-3 above.

Hard IQC: ``W`` is biproper with its zeros at 0 and in the open left half plane, so for any
T the input ``v' = W^-1 P_T W v`` agrees with v on [0, T] and ``W v'`` vanishes after T
(``v'`` is constant after T; a slow exponential taper of that constant changes both sides of
the frequency-domain inequality by an arbitrarily small amount). Causality of the delay then
gives ``int_0^T |W v|^2 - |d|^2 dt >= 0`` for every T.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError, OptionError
from drake_coop.iqc.multiplier import Multiplier
from drake_coop.linear.statespace import StateSpace

__all__ = ["ConstantDelay", "delay_envelope"]

# normalized covers W(x), x = T s: (numerator, denominator) coefficients, highest power first
_COVERS = {
    1: (np.array([2.45, 0.0]), np.array([1.0, 2.0])),
    2: (np.array([2.01, 5.3875, 0.0]), np.array([1.0, 3.832, 5.361])),
}
_MARGIN = 1e-3
_GRID = np.logspace(-4.0, 4.0, 20000)  # w T


def delay_envelope(omega, max_delay: float) -> np.ndarray:
    """``max_{0 <= theta <= max_delay} |exp(-j w theta) - 1|`` (exact) for each w >= 0."""
    x = np.abs(np.asarray(omega, dtype=float)) * float(max_delay)
    return np.where(x < np.pi, 2.0 * np.sin(np.minimum(x, np.pi) / 2.0), 2.0)


#: the delay bounds a ConstantDelay accepts [s]: below, its filter's poles (~1 / max_delay) overflow the
#: LMIs' scaling; above, the multiplier only restricts frequencies below 1e-6 rad/s
MIN_DELAY, MAX_DELAY = 1e-6, 1e6


class ConstantDelay(Multiplier):
    """IQC multiplier of ``d = (exp(-s tau) - 1) v`` for a constant ``tau in [0, max_delay]``.

    Parameters
    ----------
    max_delay : float
        Largest delay ``T > 0`` (seconds).
    order : {1, 2}, optional
        Order of the cover W (see the module docstring); 2 by default (tightness 1.04
        against 1.225 for order 1).
    _gain : float, optional
        Testing only: replaces the cover's high-frequency gain (the numerator is scaled), to
        exercise the constructor's validity check.

    Raises
    ------
    DimensionError
        If ``max_delay`` is not finite and positive, ``order`` is not 1 or 2, or the cover
        fails the check (the message names ``max_delay`` and the frequency of the worst
        violation).

    Examples
    --------
    >>> m = ConstantDelay(0.5)
    >>> m.margin > 1e-3, round(m.tightness, 3)
    (True, 1.04)
    >>> m.pi([0.0])[0].real
    array([[ 0.,  0.],
           [ 0., -1.]])
    """

    hard = True
    requires_positive = False
    semidefinite_blocks = True  # diag(|W|^2, -1)

    def __init__(self, max_delay: float, order: int = 2, *, _gain: float | None = None):
        owner = "ConstantDelay"
        try:
            T = float(max_delay)
        except (TypeError, ValueError):
            raise DimensionError(f"{owner}: max_delay must be a real number, got {max_delay!r}") from None
        if not math.isfinite(T) or T <= 0.0:
            raise DimensionError(f"{owner}: max_delay must be finite and > 0, got {T}")
        if not MIN_DELAY <= T <= MAX_DELAY:  # the cover is in omega * T: its filter's entries scale with 1 / T
            raise DimensionError(f"{owner}: max_delay must be in [{MIN_DELAY:g}, {MAX_DELAY:g}] s (the cover's filter "
                                 f"has entries of order 1 / max_delay), got {T:g}")
        if order not in _COVERS or isinstance(order, bool):
            raise OptionError(f"{owner}: order must be 1 or 2, got {order!r}")
        num, den = (c.copy() for c in _COVERS[order])
        if _gain is not None:
            num *= float(_gain) / num[0]
        self._T, self._order = T, int(order)
        self._num, self._den = num, den
        self.n_v = self.n_d = 1
        self.name = "delay"
        self._margin, self._tightness = self._verify()

    # ------------------------------------------------------------------ cover
    def _abs_w_normalized(self, x) -> np.ndarray:
        s = 1j * np.asarray(x, dtype=float)
        return np.abs(np.polyval(self._num, s) / np.polyval(self._den, s))

    def _verify(self):
        """Check ``|W| >= (1 + 1e-3) env`` on the grid and both asymptotes; (margin, tightness)."""
        x = _GRID
        aw = self._abs_w_normalized(x)
        env = delay_envelope(x, 1.0)
        # env is nondecreasing: on [x_i, x_i+1] it is at most env(x_i+1)
        lo_w = np.minimum(aw[:-1], aw[1:])
        ratio = lo_w / env[1:]
        high = abs(self._num[0]) / 2.0                      # |W(j inf)| / 2
        # |W(jx)| / x as x -> 0 (env ~ x): infinite unless W(0) = 0
        low = abs(self._num[-2] / self._den[-1]) if self._num[-1] == 0.0 else math.inf
        poles = np.roots(self._den)
        zeros = np.roots(self._num)
        if np.any(poles.real >= 0.0) or np.any(zeros.real > 0.0):
            raise DimensionError(f"ConstantDelay(max_delay={self._T}): the cover W must be stable and minimum "
                                 f"phase, poles {poles}, zeros {zeros}")
        worst = int(np.argmin(ratio))
        cases = [(ratio[worst], x[worst + 1]), (high, math.inf), (low, 0.0)]
        r_min, x_bad = min(cases, key=lambda c: c[0])
        if r_min < 1.0 + _MARGIN:
            w_bad = x_bad / self._T
            raise DimensionError(
                f"ConstantDelay(max_delay={self._T}): the order-{self._order} cover W is not a valid cover of "
                f"max_theta |exp(-j w theta) - 1|: at w = {w_bad:.6g} rad/s (w * max_delay = {x_bad:.6g}) "
                f"|W| / bound = {r_min:.6g} < 1 + {_MARGIN:g}")
        full = aw / env
        tight = float(max(full.max(), high, low))
        return float(r_min - 1.0), tight

    def cover(self) -> StateSpace:
        """The cover ``W(s)`` as a SISO StateSpace (poles scale with 1/max_delay)."""
        num, den = self._num / self._den[0], self._den / self._den[0]
        n = den.size - 1
        d0 = num[0]
        r = (num - d0 * den)[1:]                      # remainder, highest power first
        A_n = np.zeros((n, n))
        A_n[0, :] = -den[1:]
        if n > 1:
            A_n[1:, :-1] = np.eye(n - 1)
        B_n = np.zeros((n, 1))
        B_n[0, 0] = 1.0
        C_n = r.reshape(1, n)
        T = self._T
        return StateSpace(A_n / T, B_n / T, C_n, [[d0]], name="W")

    def cover_response(self, omega) -> np.ndarray:
        """``W(j omega)`` from the rational coefficients."""
        s = 1j * np.asarray(omega, dtype=float) * self._T
        return np.polyval(self._num, s) / np.polyval(self._den, s)

    # -------------------------------------------------------------- interface
    @property
    def max_delay(self) -> float:
        return self._T

    @property
    def order(self) -> int:
        return self._order

    @property
    def margin(self) -> float:
        """``min_w |W(jw)| / env(w) - 1`` as checked in the constructor."""
        return self._margin

    @property
    def tightness(self) -> float:
        """``max_w |W(jw)| / env(w)`` on the constructor's grid."""
        return self._tightness

    def factor(self):
        """``Psi = diag(W, 1)`` (inputs ``v``, ``d``; output ``z_psi`` of size 2), ``P = diag(1, -1)``."""
        W = self.cover()
        n = W.n_states
        A = W.A
        B = np.hstack([W.B, np.zeros((n, 1))])
        C = np.vstack([W.C, np.zeros((1, n))])
        D = np.array([[float(W.D[0, 0]), 0.0], [0.0, 1.0]])
        psi = StateSpace(A, B, C, D, inputs={"v": 1, "d": 1}, outputs={"z_psi": 2}, name=self.name)
        return self._check_psi(psi, np.diag([1.0, -1.0]))

    def pi(self, omega) -> np.ndarray:
        """``diag(|W(jw)|^2, -1)`` from the rational coefficients (not from Psi)."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        out = np.zeros((omega.size, 2, 2), complex)
        out[:, 0, 0] = np.abs(self.cover_response(omega)) ** 2
        out[:, 1, 1] = -1.0
        return out

    def __repr__(self):
        return f"ConstantDelay(max_delay={self._T!r}, order={self._order})"
