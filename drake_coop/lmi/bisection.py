"""Bisection for quasi-convex problems: the smallest level at which a feasibility test passes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from drake_coop.errors import DimensionError, InfeasibleError

__all__ = ["bisect", "bisect_from", "secant_level_search", "margin_level_search", "feasibility_level_search",
           "ladder_level", "BisectionResult"]


@dataclass
class BisectionResult:
    """``upper``: smallest level found feasible (with its ``witness``), ``lower``: largest found
    infeasible; ``history``: (level, feasible) pairs in order."""

    upper: float
    lower: float
    witness: object
    history: list = field(default_factory=list)


def _witness(feasible, level):
    """``feasible(level)``'s witness, or None when it is falsy or raises InfeasibleError."""
    try:
        return feasible(level) or None
    except InfeasibleError:
        return None


def bisect(feasible: Callable[[float], object], lo: float, hi: float, rel_tol: float = 1e-4,
           abs_tol: float = 1e-9, max_iter: int = 100, expand: int = 20) -> BisectionResult:
    """Bisection on a monotone feasibility test.

    ``feasible(level)`` returns a witness (anything truthy, e.g. an LmiResult) when the level is
    feasible and ``None``/``False`` when not (it may also raise InfeasibleError). If ``hi`` is not
    feasible it is doubled up to ``expand`` times.
    """
    if not (hi > lo):
        raise DimensionError(f"bisect: need hi > lo, got lo={lo}, hi={hi}")

    def test(level):
        return _witness(feasible, level)

    history = []
    w = test(hi)
    history.append((hi, w is not None))
    k = 0
    while w is None:
        k += 1
        if k > expand:
            raise InfeasibleError(f"bisect: no feasible level up to {hi}")
        lo, hi = hi, 2.0 * hi
        w = test(hi)
        history.append((hi, w is not None))
    for _ in range(max_iter):
        if hi - lo <= max(abs_tol, rel_tol * abs(hi)):
            break
        mid = 0.5 * (lo + hi)
        wm = test(mid)
        history.append((mid, wm is not None))
        if wm is not None:
            hi, w = mid, wm
        else:
            lo = mid
    return BisectionResult(hi, lo, w, history)


def bisect_from(feasible: Callable[[float], object], guess: float, lo: float = 0.0, rel_tol: float = 1e-4,
                step: float = 1e-2, expand: int = 20, max_iter: int = 100) -> BisectionResult:
    """Bisection that starts from a good guess of the least feasible level (e.g. the previous
    iterate's): ``guess`` is tested, then levels a relative ``step``, ``2 step``, ``4 step`` ...
    below it (above it when it failed) until the feasibility flips, then :func:`bisect` on that
    bracket. A level within 1 % of the guess costs about ``2 + log2(step / rel_tol)`` tests
    instead of the ``log2(hi / lo) / rel_tol`` of a cold bracket. ``lo``: a level known
    infeasible (the walk down stops there).

    >>> out = bisect_from(lambda g: g >= 2.0 or None, 2.05, rel_tol=1e-3)
    >>> out.upper >= 2.0, out.upper - 2.0 <= 1e-3 * out.upper, len(out.history) < 10
    (True, True, True)
    """
    if not (guess > 0 and guess > lo):
        raise DimensionError(f"bisect_from: need guess > max(lo, 0), got guess={guess}, lo={lo}")

    def test(level):
        return _witness(feasible, level)

    history, w = [], test(guess)
    history.append((guess, w is not None))
    hi, k = guess, 0
    if w is not None:  # walk down to an infeasible level
        low = lo
        while True:
            cand = guess * (1.0 - step * 2 ** k)
            if cand <= lo or k > expand:
                break
            wc = test(cand)
            history.append((cand, wc is not None))
            if wc is None:
                low = cand
                break
            hi, w, k = cand, wc, k + 1
    else:  # walk up to a feasible level
        low = guess
        while w is None:
            if k > expand:
                raise InfeasibleError(f"bisect_from: no feasible level up to {hi}")
            cand = guess * (1.0 + step * 2 ** k)
            w = test(cand)
            history.append((cand, w is not None))
            if w is None:
                low = cand
            hi, k = cand, k + 1
    out = bisect(lambda g: w if g == hi else test(g), low, hi, rel_tol=rel_tol, max_iter=max_iter, expand=0)
    return BisectionResult(out.upper, out.lower, out.witness, history + out.history[1:])


def _secant_root(s1, f1, s2, f2, rising: bool = False):
    """Root of the line through ``(s1, f1)`` and ``(s2, f2)``; None when it is not defined (or,
    with ``rising``, when the line does not increase)."""
    if s1 == s2 or f1 == f2 or (rising and (f2 - f1) / (s2 - s1) <= 0):
        return None
    return s2 - f2 * (s2 - s1) / (f2 - f1)


def secant_level_search(probe: Callable[[float], tuple], lo: float, start: float, rel_tol: float = 1e-4,
                        max_iter: int = 60, expand: int = 20) -> BisectionResult:
    """The least level ``gamma*`` with ``g(gamma*) <= gamma*`` for a nonincreasing ``g``, found with
    a few evaluations of ``g`` instead of bisection steps.

    ``probe(s)`` returns ``(g, witness)``: ``g = g(s)`` the best performance level at the
    uncertainty scale ``s`` (``inf`` when there is none) and ``witness`` a verified certificate of
    the level ``s`` (not None iff ``g(s) < s`` was certified). Robust performance over the scaled
    set (level ``gamma`` on the performance and the uncertainty scaled by ``1/gamma``) is such a
    problem: at a fixed scale the best performance level is one SDP (linear in ``gamma^2``), and
    a larger scale (smaller set) can only lower it.

    Every probe brackets ``gamma*``: if ``s`` is certified, ``g(s) <= gamma* <= s`` (a level
    ``s' < g(s)`` has ``g(s') >= g(s) > s'``); if not, ``s <= gamma* <= g(s)``. Probes are placed
    by the secant of ``f(s) = g(s) - s`` on the last two finite evaluations (a fixed-point step
    after the first), a hair (``rel_tol / 4``) across the estimate from the last probe -- below
    it after a certified probe, above after an uncertified one -- so that the next probe closes
    the bracket; a geometric bisection step whenever the bracket stalls. Stops when the
    certified upper level and the lower bound meet within ``rel_tol``; ``upper`` is always the
    least certified level (``witness``), ``lower`` is only the solver's (uncertified) bound.
    Raises InfeasibleError if no level is certified after ``expand`` doublings.
    """
    if not (start > 0 and math.isfinite(start)):
        raise DimensionError(f"secant_level_search: need a finite start > 0, got {start}")
    lo = max(float(lo), 0.0)
    hi, w_hi = math.inf, None
    ub = math.inf  # gamma* <= g(s) of an uncertified probe (not strict: only places probes)
    pts, sides, widths, history = [], [], [], []
    s, doublings = float(start), 0
    for _ in range(max_iter):
        g, w = probe(s)
        g = float(g)
        ok = w is not None
        history.append((s, ok))
        if ok:
            if s < hi:
                hi, w_hi = s, w
            if math.isfinite(g):
                lo = max(lo, min(g, s))
        else:
            lo = max(lo, s)
            if not g >= s:  # the solver's level below s yet no certificate: do not trust it
                g = math.inf
            ub = min(ub, g)
        sides.append(ok)
        if math.isfinite(g):
            pts.append((s, g))
        if hi < math.inf and hi - lo <= rel_tol * hi:
            break
        cand = None
        if len(pts) >= 2:
            (s1, g1), (s2, g2) = pts[-2], pts[-1]
            cand = _secant_root(s1, g1 - s1, s2, g2 - s2)
        elif pts:  # one evaluation: a fixed-point step; from above, g(s) is only a lower bound and
            # the root is usually close to it (slope of g small), so aim a little above it
            s1, g1 = pts[-1]
            cand = g1 if g1 >= s1 else g1 + 0.05 * (s1 - g1)
        top = min(hi, ub * (1 + rel_tol)) if ub < math.inf else hi
        if top == math.inf:  # nothing certified yet: fixed-point step, else double
            if cand is not None and math.isfinite(cand) and cand > lo:
                s = max(cand, lo) * (1 + 0.5 * rel_tol)
            else:
                doublings += 1
                if doublings > expand:
                    raise InfeasibleError(f"secant_level_search: no certified level up to {s}")
                s = 2.0 * max(s, lo)
            continue
        widths.append(top - lo)
        stalled = len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]
        mid = math.sqrt(lo * top) if lo > 0 else 0.5 * (lo + top)
        if cand is None or not math.isfinite(cand) or not (lo < cand < top) or (stalled and len(widths) % 2):
            cand = mid
        # just across the estimate from the last probe, so that the next one closes the bracket
        step = 0.25 * rel_tol * cand
        s = cand - step if sides[-1] else cand + step
        if not (lo < s < top):
            s = mid
    if w_hi is None:
        raise InfeasibleError("secant_level_search: no certified level")
    return BisectionResult(hi, lo, w_hi, history)


def margin_level_search(probe: Callable[[float], tuple], lo: float, start: float, rel_tol: float = 1e-4,
                        step: float = 2e-2, max_iter: int = 40, expand: int = 20) -> BisectionResult:
    """The least level at which a monotone feasibility problem is feasible, from the *margin* of each
    probe instead of its yes / no: bisection's ``log2(width / rel_tol)`` tests become a few.

    ``probe(s)`` returns ``(t, witness)``: ``t`` the largest margin by which the problem at level
    ``s`` is feasible, less the margin required (negative when ``s`` is refused; NaN when the
    solver failed), nondecreasing in ``s``; ``witness`` a verified certificate of ``s`` (not None
    iff ``s`` counts as feasible). The least feasible level is the root of ``t``.

    Before there is a bracket the search steps away from ``start`` (a relative ``step`` first,
    then along the secant of the last two probes: up at most to twice the level, down at most to
    the middle of the known bracket). On a bracket it takes Illinois-modified regula falsi steps
    (the end point kept twice in a row has its value halved, so neither end stalls; a bisection
    step after four in a row). Each probe is placed a hair (``rel_tol / 4``) across the estimate
    from the last one -- below it after a feasible probe, above after a refused one -- so that
    the next probe closes the bracket. ``upper`` is the
    least level certified (``witness``), ``lower`` the largest refused; ``lo`` is a level known
    infeasible (the search stays above it). A failed probe (NaN) counts as refused, which can
    only raise the result.

    >>> out = margin_level_search(lambda s: (s - 2.0, True if s >= 2.0 else None), 0.0, 3.0, rel_tol=1e-3)
    >>> bool(2.0 <= out.upper <= 2.0 * (1 + 1e-3)), len(out.history) <= 5
    (True, True)
    """
    if not (start > 0 and math.isfinite(start) and start > lo):
        raise DimensionError(f"margin_level_search: need a finite start > max(lo, 0), got start={start}, lo={lo}")
    lo = max(float(lo), 0.0)
    a, ta = lo, math.nan                     # largest level refused, and its margin
    b, tb, w_b = math.inf, math.nan, None    # least level certified
    pts, history = [], []
    kept, streak = None, 0                   # which end the last probes moved, how often in a row
    s, k = float(start), 0
    hair = 0.25 * rel_tol
    for _ in range(max_iter):
        t, w = probe(s)
        t = float(t)
        ok = w is not None
        history.append((s, ok))
        moved = None
        if ok and s < b:
            b, tb, w_b, moved = s, t, w, "b"
        elif not ok and s > a:
            a, ta, moved = s, (t if math.isfinite(t) and t < 0 else math.nan), "a"
        streak = streak + 1 if moved is not None and moved == kept else 1
        kept = moved if moved is not None else kept
        if math.isfinite(t):
            pts.append((s, t))
        if b < math.inf and b - a <= rel_tol * b:
            break
        sec = _secant_root(*pts[-2], *pts[-1], rising=True) if len(pts) >= 2 else None
        if b == math.inf:  # nothing certified yet: up
            k += 1
            if k > expand + 2:
                raise InfeasibleError(f"margin_level_search: no feasible level up to {s}")
            # the secant keeps falling short (or probes fail): overshoot it, and step at least geometrically
            over = 0.0 if k <= 2 else 2.0 ** (k - 3)
            least = s * (1 + (hair if k <= 2 else min(1.0, step * 4 ** (k - 2))))
            if sec is not None and math.isfinite(sec):
                s = min(max(sec * (1 + hair) + over * max(sec - s, 0.0), least), 2.0 * s)
            else:
                s = s * (1 + step * 2 ** (k - 1))
            continue
        if not math.isfinite(ta):  # nothing refused with a margin yet: down, not below the middle of [a, b]
            k += 1
            floor = 0.5 * (a + b)
            over = 0.0 if k <= 2 else 2.0 ** (k - 3)
            most = min(s, b) * (1 - (hair if k <= 2 else step * 2 ** (k - 3)))
            if sec is not None and math.isfinite(sec) and sec < b:
                s = max(min(sec * (1 - hair) - over * (b - sec), most), floor)
            else:
                s = max(b * (1 - step * 2 ** (k - 1)), floor)
            continue
        fa = ta * (0.5 ** (streak - 1) if kept == "b" else 1.0)   # Illinois: the end kept in a row
        fb = tb * (0.5 ** (streak - 1) if kept == "a" else 1.0)
        mid = math.sqrt(a * b) if a > 0 else 0.5 * (a + b)
        cand = a - fa * (b - a) / (fb - fa) if fb > fa and streak < 4 else mid   # 4 in a row: bisect
        s = cand * (1 - hair) if history[-1][1] else cand * (1 + hair)
        if not (a < s < b):
            s = mid
    if w_b is None:
        raise InfeasibleError("margin_level_search: no certified level")
    return BisectionResult(b, a, w_b, history)


def feasibility_level_search(probe, start: float = 1.0, rel_tol: float = 1e-3, gamma_max: float = 1e6,
                             retry_failures: bool = True):
    """The least certified level of a scaled-set search: ``probe(gamma)`` returns ``(answer,
    certificate)`` (answer 1 with a verified certificate, -1 refused, NaN a solver failure). A
    coarse bracket by halving or doubling from ``start``, then bisection inside it to ``rel_tol``;
    returns the certificate of the least certified level. Raises InfeasibleError when no level up
    to ``gamma_max`` is.

    A solver failure says nothing about its level: with ``retry_failures`` it is retried once a
    hair above, then counted as a refusal; without, it counts as one at once (for problems whose
    failures are refusals in practice -- weakly infeasible levels, where an interior-point solver
    ends in a numerical error rather than an infeasibility certificate -- and whose probes already
    accept a verified point the solver did not finish with). A failure counted as a refusal can
    only raise the result, never make it uncertified."""
    lo, hi, cache = 0.0, float(start), {}

    def coarse(g):
        cache[g] = probe(g)
        if retry_failures and cache[g][1] is None and not (cache[g][0] <= 0):   # one retry a hair above
            cache[g] = probe(g * (1 + 0.25 * rel_tol))
        return cache[g][1] is not None

    if coarse(hi):
        while hi / 2 > 1e-9 and len(cache) < 30:
            if not coarse(hi / 2):
                lo = hi / 2
                break
            hi /= 2
    else:
        lo = hi
        while hi < gamma_max:
            hi *= 2
            if coarse(hi):
                break
        else:
            raise InfeasibleError(f"no level up to {gamma_max:g} is certified")
    if lo > 0 and hi / lo <= 1 + rel_tol:
        return cache[hi][1]
    known = dict(cache)

    def feasible(g):   # bisection inside the bracket: a probe's margin only decides yes / no
        t, cert = known.pop(g) if g in known else probe(g)
        if retry_failures and cert is None and not (t <= 0):   # a solver failure (NaN): one retry a hair above
            t, cert = probe(g * (1 + 0.25 * rel_tol))
        return cert

    out = bisect(feasible, lo, hi, rel_tol=rel_tol, expand=0)
    if out.witness is None:
        raise InfeasibleError(f"no level up to {gamma_max:g} is certified")
    return out.witness


def ladder_level(certify: Callable[[float], object], levels, resolution: float | None = None):
    """The least of the ascending ``levels`` at which ``certify(level)`` gives a result (not None), for
    tests that are not monotone in the level, so that no bracket can be trusted below the first
    certified step (a common level at which per-agent certificates assemble: an agent certified at its
    own level can fail at a larger common one). With ``resolution``, when that step is not the first,
    the gap to the refused step below it is bisected (geometric midpoints) until the least level
    certified and the largest refused one below it are within ``resolution`` (relative).

    Returns ``(level, result, tried)``: ``level`` None (and ``result`` None) when no step certified;
    ``tried`` every level tried, in order, with whether it was certified.

    >>> ladder_level(lambda g: g if g >= 1.3 else None, [1.0, 1.1, 1.2, 1.4], 0.01)[0] > 1.29
    True
    >>> ladder_level(lambda g: None, [1.0, 2.0])
    (None, None, [(1.0, False), (2.0, False)])
    """
    if resolution is not None and not (0.0 < resolution < 1.0):
        raise DimensionError(f"ladder_level: resolution must be in (0, 1) or None, got {resolution!r}")
    tried = []

    def attempt(level):
        out = certify(level)
        tried.append((level, out is not None))
        return out

    common, result, below = None, None, None
    for level in levels:
        out = attempt(level)
        if out is not None:
            common, result = level, out
            break
        below = level
    if common is not None and below is not None and resolution is not None:
        while common > below * (1.0 + resolution):
            mid = math.sqrt(below * common)
            out = attempt(mid)
            if out is not None:
                common, result = mid, out
            else:
                below = mid
    return common, result, tried
