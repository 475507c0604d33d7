"""System norms: H-infinity by the Hamiltonian method, H2 by a Lyapunov equation.

``hinf_norm`` implements the quadratically convergent level-set iteration of Boyd, Balakrishnan
and Kabamba / Bruinsma and Steinbuch (1990): for a level gamma above sigma_max(D), gamma is a
singular value of G(jw) exactly where the Hamiltonian matrix H(gamma) has the eigenvalue jw.
Each iteration evaluates sigma_max(G(jw)) at the midpoints of the intervals where it exceeds the
level, which raises the lower bound quadratically fast. The returned value is always an actual
singular value at an actual frequency (so never above the true norm); the loop stops when the
Hamiltonian at ``(1 + 2 tol)`` times it has no imaginary-axis eigenvalue, which certifies the
upper end.

A pole on the imaginary axis makes the norm infinite. Poles are computed, so "on the axis" means
within ``MARGINAL_RTOL * max(1, ||A||)`` of it (the consensus mode of a directed cycle with unit
weights comes out at about +-1e-16): such a system gets ``inf``, like an unstable one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from drake_coop.errors import OptionError
from drake_coop.linear.statespace import StateSpace

__all__ = ["hinf_norm", "hinf_peak", "HinfNorm", "h2_norm", "sigma_max", "MARGINAL_RTOL", "marginal_threshold"]

#: A pole with real part above ``-MARGINAL_RTOL * max(1, ||A||_1)`` is taken as on the imaginary axis.
MARGINAL_RTOL = 1e3 * np.finfo(float).eps


@dataclass(frozen=True)
class HinfNorm:
    """H-infinity norm with the frequency (rad/s) where it is attained (inf: at infinity)."""

    value: float
    frequency: float
    iterations: int
    upper: float  # the level certified to have no crossing (value <= true norm <= upper)


def sigma_max(sys: StateSpace, omega) -> np.ndarray:
    """Largest singular value of G(j omega) for each omega."""
    G = sys.freqresp(omega)
    return np.linalg.svd(G, compute_uv=False)[:, 0] if G.shape[1] and G.shape[2] else np.zeros(len(G))


def _sv(sys, w):
    if math.isinf(w):
        return float(np.linalg.norm(sys.D, 2)) if sys.D.size else 0.0
    try:
        return float(np.linalg.norm(sys.evaluate(1j * w), 2))
    except np.linalg.LinAlgError:  # j w is a pole (to working precision)
        return math.inf


def _check_options(tol, max_iter, what="hinf_norm"):
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) or not math.isfinite(tol) \
            or not 0 < tol < 1:
        raise OptionError(f"{what}: tol must be a number in (0, 1), got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise OptionError(f"{what}: max_iter must be an integer >= 1, got {max_iter!r}")


def marginal_threshold(A: np.ndarray) -> float:
    """The real part above which a computed pole of ``A`` counts as on the imaginary axis."""
    return MARGINAL_RTOL * max(1.0, float(np.linalg.norm(A, 1)) if A.size else 1.0)


def _imag_crossings(sys: StateSpace, gamma: float, tol_re: float) -> np.ndarray:
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    m, p = D.shape[1], D.shape[0]
    R = D.T @ D - gamma**2 * np.eye(m)
    S = D @ D.T - gamma**2 * np.eye(p)
    Ri = np.linalg.inv(R)
    Si = np.linalg.inv(S)
    H = np.block([
        [A - B @ Ri @ D.T @ C, -gamma * B @ Ri @ B.T],
        [gamma * C.T @ Si @ C, -(A - B @ Ri @ D.T @ C).T],
    ])
    ev = sla.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(ev)))) if ev.size else 1.0
    on_axis = ev[(np.abs(ev.real) <= tol_re * scale) & (ev.imag >= 0)]
    return np.sort(on_axis.imag)


def hinf_peak(sys: StateSpace, tol: float = 1e-10, max_iter: int = 100) -> HinfNorm:
    """H-infinity norm and peak frequency of a stable system (inf for an unstable one).

    Parameters
    ----------
    sys : StateSpace
    tol : float
        Relative accuracy, in (0, 1): the certified interval is [value, value * (1 + 2 tol)].
    max_iter : int
        Most level-set iterations (>= 1).

    Returns
    -------
    HinfNorm
        ``inf`` with the frequency of the pole for an unstable system, or one with a pole on the
        imaginary axis (within :func:`marginal_threshold`).

    Raises
    ------
    OptionError
        ``tol`` not in (0, 1) or not a number, ``max_iter`` < 1.

    Examples
    --------
    >>> import numpy as np
    >>> G = StateSpace([[-1.0]], [[1.0]], [[1.0]])
    >>> round(hinf_norm(G), 8)
    1.0
    """
    _check_options(tol, max_iter, "hinf_peak")
    if sys.n_inputs == 0 or sys.n_outputs == 0:
        return HinfNorm(0.0, 0.0, 0, 0.0)
    if sys.n_states == 0:
        v = _sv(sys, math.inf)
        return HinfNorm(v, math.inf, 0, v)
    poles = sys.poles()
    if np.any(poles.real >= -marginal_threshold(sys.A)):
        return HinfNorm(math.inf, float(np.abs(poles[np.argmax(poles.real)].imag)), 0, math.inf)
    # initial lower bound: D, DC gain, and the pole frequencies (Bruinsma-Steinbuch start)
    cands = [math.inf, 0.0]
    r = poles[np.argmax(np.abs(poles.imag / poles.real))] if np.any(poles.imag != 0) else None
    if r is not None:
        cands.append(abs(r))
    else:
        cands.append(float(np.min(np.abs(poles))))
    cands += list(np.abs(poles[poles.imag > 0]))[:50]
    # and a coarse log grid over the poles' range: a start at ||D|| (peak at infinity so far) puts
    # the Hamiltonian test at gamma ~ sigma_max(D), where R = gamma^2 I - D'D is nearly singular
    # and its imaginary-axis eigenvalues are lost (a 4-state case returned 1.0896 for 1.1498)
    mags = np.abs(poles)
    cands += list(np.logspace(np.log10(mags.min()) - 2, np.log10(mags.max()) + 2, 60))
    vals = [_sv(sys, w) for w in cands]
    k = int(np.argmax(vals))
    lb, w_peak = vals[k], cands[k]
    if not math.isfinite(lb):  # a candidate frequency sits on a pole
        return HinfNorm(math.inf, float(w_peak), 0, math.inf)
    it = 0
    ub = math.inf
    while it < max_iter:
        it += 1
        gamma = (1.0 + 2.0 * tol) * lb
        if gamma <= _sv(sys, math.inf) * (1 + 1e-14):
            gamma = _sv(sys, math.inf) * (1 + 2 * tol) + 1e-300
        ws = _imag_crossings(sys, gamma, tol_re=1e-9)
        if ws.size == 0:
            ub = gamma
            break
        # sigma > gamma between consecutive crossings, and on [0, first crossing] when the peak is
        # at or near DC (then the crossings are odd in number: a single one is common)
        mids = np.concatenate([[0.0, 0.5 * ws[0]], 0.5 * (ws[:-1] + ws[1:]), ws])
        vals = np.array([_sv(sys, w) for w in mids])
        j = int(np.argmax(vals))
        if vals[j] <= lb * (1 + 1e-15):
            # numerical plateau: the level cannot be raised further; certify at this level
            ub = gamma
            break
        lb, w_peak = float(vals[j]), float(mids[j])
    # local polish of the peak (only raises the lower bound, which stays an attained value)
    if not math.isinf(w_peak) and w_peak > 0:
        from scipy.optimize import minimize_scalar

        lo, hi = np.log(w_peak) - 0.05, np.log(w_peak) + 0.05
        res = minimize_scalar(lambda t: -_sv(sys, float(np.exp(t))), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12})
        if -res.fun > lb:
            lb, w_peak = float(-res.fun), float(np.exp(res.x))
    return HinfNorm(float(lb), float(w_peak), it, float(max(ub, lb)))


def hinf_norm(sys: StateSpace, tol: float = 1e-10) -> float:
    """H-infinity norm (Hamiltonian method); ``math.inf`` when the system is unstable or has a
    pole on the imaginary axis (:func:`hinf_peak`); an OptionError for ``tol`` not in (0, 1)."""
    _check_options(tol, 1, "hinf_norm")
    return hinf_peak(sys, tol=tol).value


def h2_norm(sys: StateSpace) -> float:
    """H2 norm ``sqrt(trace(C P C'))`` with P the controllability Gramian; inf when unstable or D != 0."""
    if sys.n_states == 0:
        return 0.0 if not np.any(sys.D) else math.inf
    if np.any(sys.poles().real >= -marginal_threshold(sys.A)):
        return math.inf
    if np.any(sys.D):
        return math.inf
    P = sla.solve_continuous_lyapunov(sys.A, -sys.B @ sys.B.T)
    return float(math.sqrt(max(np.trace(sys.C @ P @ sys.C.T), 0.0)))
