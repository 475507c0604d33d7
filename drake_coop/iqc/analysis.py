"""Certified robust performance by IQCs: the front end :func:`robust_performance`.

The extended system, its LMI (2.26)/(3.42) with the multiplier weights lambda_k as decision
variables, and the certificate are in :mod:`drake_coop.iqc.core`; the scaled-set searches in
:mod:`drake_coop.iqc.scaled` (with the frequency-domain solver of :mod:`drake_coop.iqc.kyp`).
Two notions of robust performance:

* ``scaled=False`` (default): the uncertainty set is fixed; the LMI is linear in gamma^2, which
  is minimized directly.
* ``scaled=True``: the dissertation's (2.19)-(2.26), robust performance of level gamma over the
  scaled set Delta_{1/gamma}: each filter reads ``v / gamma`` (2.20). The LMI is then not linear
  in gamma; gamma is found by a search over levels. This gamma is for the scaled set, not an
  L2-gain bound for the stated uncertainty (it can lie below the worst gain over it); the result
  names its notion (:attr:`RobustPerformance.notion`).

The returned gamma is certified: the LMI is re-assembled numerically from the matrices (not from
the solver's data) and must hold strictly at the reported gamma.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from drake_coop.errors import CertificateError, DimensionError, OptionError
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.edges import with_edge_channels
from drake_coop.iqc.core import (analysed_system, build_lmi, clip_lambdas, extended_system, named_lambdas,
                                 storage_psd)
from drake_coop.iqc.scaled import auto_search, scaled_feasible, scaled_level_search, scaled_margin_search
from drake_coop.iqc.uncertainty import Uncertainty
from drake_coop.linear.balance import balance_states, balanced
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions, bisect
from drake_coop.lmi.bisection import bisect_from

__all__ = ["robust_performance", "RobustPerformance"]


@dataclass
class RobustPerformance:
    """Result of :func:`robust_performance`: a certified gamma and the notion it is certified for.

    ``notion == "fixed"``: gamma bounds the L2 gain of ``F_u(system, Delta)`` over the stated
    uncertainty set. ``notion == "scaled"``: gamma is the robust performance level of (2.26) over
    the *scaled* set of (2.20) (each filter reads ``v / gamma``), which is a different set: for
    gamma > 1 it is smaller than the stated one, and gamma can lie below the worst L2 gain over the
    stated uncertainty (it is not a gain bound for it).

    Attributes
    ----------
    gamma : float
        The certified level (``certificate.gamma``).
    lambdas : dict
        The multiplier weights by atom name.
    certificate : RobustCertificate
        Re-checked by ``certificate.verify()``, for the system given (in its state coordinates).
    scaled : bool
        The notion: True for the scaled set (``notion == "scaled"``).
    build_s, solve_s : float
        Model-building and solver time.
    backend : str
    iterations : int
    history : list
        The probes of a scaled-set search.
    """

    gamma: float
    lambdas: dict
    certificate: RobustCertificate
    scaled: bool
    build_s: float
    solve_s: float
    backend: str
    iterations: int
    history: list = field(default_factory=list)

    @property
    def notion(self) -> Literal["fixed", "scaled"]:
        """Which set gamma is certified for: ``"fixed"`` (the stated uncertainty set; gamma bounds
        its worst L2 gain) or ``"scaled"`` (the scaled set of (2.20); not an L2-gain bound for
        the stated set)."""
        return "scaled" if self.scaled else "fixed"

    @property
    def X(self):
        return self.certificate.X

    def stats(self) -> dict:
        return {"gamma": self.gamma, "notion": self.notion, "lambdas": self.lambdas, "scaled": self.scaled,
                "build_s": self.build_s, "solve_s": self.solve_s, "backend": self.backend,
                "iterations": self.iterations, "certificate_max_eig": self.certificate.max_eig(),
                "solves": len(self.history) or 1}


SEARCHES = ("auto", "kyp", "margin", "secant", "bisection")


def _check_settings(*, search, margin, backoff, rel_tol, gamma_max, start):
    """Refuse settings that would run to a misleading result (named errors, before any solve)."""
    if search not in SEARCHES:
        raise OptionError(f"robust_performance: search must be one of {SEARCHES}, got {search!r}")
    for name, v, lo, hi in (("margin", margin, 0.0, 1.0), ("backoff", backoff, 0.0, 1.0),
                            ("rel_tol", rel_tol, 0.0, 1.0), ("gamma_max", gamma_max, 0.0, 1e12)):
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo < v < hi
        if name == "margin" and isinstance(v, (int, float)) and v == 0.0:
            ok = True
        if not ok:
            raise DimensionError(f"robust_performance: {name} must be a finite number in ({lo:g}, {hi:g}), got {v!r}")
    if start is not None and not (isinstance(start, (int, float)) and math.isfinite(start) and start > 0):
        raise DimensionError(f"robust_performance: start must be None or a finite level > 0, got {start!r}")


def robust_performance(system, uncertainty: Uncertainty, performance=None, *,
                       scaled: bool = False, options: SolveOptions | None = None, margin: float = 1e-7,
                       backoff: float = 1e-6, rel_tol: float = 1e-4, gamma_max: float = 1e6,
                       search: str = "auto", start: float | None = None, balance: bool = False,
                       frequencies: dict | None = None) -> RobustPerformance:
    """Certified robust performance gamma of F_u(system, Delta) from ``performance[0]`` to
    ``performance[1]``: with ``scaled=False`` an L2-gain bound over the stated uncertainty set,
    with ``scaled=True`` the level of (2.26) over the scaled set of (2.20), which is *not* a gain
    bound for the stated set (``result.notion`` says which).

    Parameters
    ----------
    system : StateSpace or CooperativeSystem
        Stable, with the uncertainty groups of ``uncertainty`` and the performance groups; a
        cooperative system is analysed through its lumped model (family names such as ``"d"``
        for ``d[1] .. d[N]`` select the stacked channels).
    uncertainty : Uncertainty
        The channel ``d <- v`` and its multipliers.
    performance : (str, str), optional
        ``(w, z)``, the performance input and output groups. None (default): the object's own,
        ``system.performance`` of a CooperativeSystem (normally ``("w1", "z1")``) and
        ``("w", "z")`` for a StateSpace (:func:`~drake_coop.iqc.core.analysed_system`).
    scaled : bool
        False: fixed uncertainty set, gamma^2 minimized directly (``notion="fixed"``). True: the
        scaled set of (2.20), a search over levels (``rel_tol``; ``notion="scaled"``).
    margin : float
        Strictness margin of the LMI, relative to its constant term.
    search : {"auto", "kyp", "margin", "secant", "bisection"}
        Scaled set: how the least level is searched (:func:`~drake_coop.iqc.scaled.scaled_level_search`, a few
        optimizations at fixed scales, :func:`~drake_coop.iqc.scaled.scaled_margin_search`, regula falsi on the LMI's
        largest margin -- ``"kyp"``: the same with each level solved in the frequency domain,
        :mod:`drake_coop.iqc.kyp` -- or bisection on feasibility LMIs). All return a level
        certified by a re-verified LMI, equal to within ``rel_tol``. ``"auto"``:
        :func:`~drake_coop.iqc.scaled.auto_search`.
    start : float, optional
        Scaled set: the first level probed (a good guess, e.g. the previous iterate's, saves SDPs).
    frequencies : dict, optional
        Scaled set, ``search="kyp"``: carried between analyses of related systems (a robust loop's
        iterates): :func:`~drake_coop.iqc.scaled.scaled_margin_search`'s ``frequencies``.
    balance : bool
        Solve in balanced state coordinates (:func:`drake_coop.linear.balance_states`, an exact
        diagonal similarity of powers of two that conditions the LMI). The certificate is for
        ``system`` itself: its ``ext`` is ``system``'s extended system and it checks the LMI in
        the balanced coordinates it recomputes from it (``RobustCertificate.T``).

    Returns
    -------
    RobustPerformance
    """
    _check_settings(search=search, margin=margin, backoff=backoff, rel_tol=rel_tol, gamma_max=gamma_max, start=start)
    if frequencies is not None and not isinstance(frequencies, dict):
        raise OptionError(f"robust_performance: frequencies must be a dict (carried between analyses) or None, "
                          f"got {type(frequencies).__name__}")
    if performance is None and not isinstance(system, StateSpace) and hasattr(system, "performance"):
        performance = tuple(system.performance)   # a CooperativeSystem's, kept through its edge channels
    system, uncertainty = with_edge_channels(system, uncertainty)  # uncertainty declared on the edges, if any
    system, performance = analysed_system(system, performance)  # a CooperativeSystem: its lumped model
    if balance and system.n_states:
        d = balance_states([(system.A, system.B, system.C)])
        res = robust_performance(balanced(system, d), uncertainty, performance, scaled=scaled, options=options,
                                 margin=margin, backoff=backoff, rel_tol=rel_tol, gamma_max=gamma_max,
                                 search=search, start=start, frequencies=frequencies)
        res.certificate = res.certificate.similar(np.diag(d))
        return res
    x_psd = storage_psd(system, uncertainty)
    if not scaled:
        return _fixed_set(system, uncertainty, performance, x_psd, options, margin, backoff)
    # scaled set: each level a feasibility LMI in (X, lambda) (bisection), or the margin / secant
    # searches (:func:`drake_coop.lmi.margin_level_search`, :func:`drake_coop.lmi.secant_level_search`)
    stats = {"build": 0.0, "solve": 0.0, "backend": "", "iters": 0}
    history = []
    if search == "auto":
        search = auto_search(extended_system(system, uncertainty, performance).A.shape[0], x_psd)
    if search == "secant":
        out = scaled_level_search(system, uncertainty, performance, lo=0.0, start=start or 1.0, options=options,
                                  margin=margin, x_psd=x_psd, rel_tol=rel_tol, gamma_max=gamma_max, stats=stats,
                                  history=history)
    elif search in ("margin", "kyp"):
        out = scaled_margin_search(system, uncertainty, performance, lo=0.0, start=start or 1.0, options=options,
                                   x_psd=x_psd, rel_tol=rel_tol, gamma_max=gamma_max, stats=stats, history=history,
                                   kyp=search == "kyp", frequencies=frequencies)
    elif search == "bisection":
        def feasible(gamma):
            return scaled_feasible(system, uncertainty, performance, gamma, options=options, margin=margin,
                                   x_psd=x_psd, stats=stats, history=history)

        if start:  # a guess (e.g. the previous iterate's level): walk from it, then bisect the bracket
            out = bisect_from(feasible, start, 0.0, rel_tol=rel_tol, expand=int(math.log2(gamma_max)) + 1)
        else:
            out = bisect(feasible, 0.0, 1.0, rel_tol=rel_tol, expand=int(math.log2(gamma_max)) + 1)
    else:
        raise OptionError(f"robust_performance: search must be 'auto', 'kyp', 'margin', 'secant' or 'bisection', "
                             f"got {search!r}")
    cert, lam, ext_s = out.witness
    return RobustPerformance(out.upper, named_lambdas(ext_s, lam), cert, True, stats["build"], stats["solve"],
                             stats["backend"], stats["iters"], history)


def _fixed_set(system, uncertainty, performance, x_psd, options, margin, backoff) -> RobustPerformance:
    """The fixed set: gamma^2 minimized in one SDP, then backed off until the certificate verifies."""
    t0 = time.perf_counter()
    ext = extended_system(system, uncertainty, performance)
    prob = build_lmi(ext, None, margin, x_psd)
    build = time.perf_counter() - t0
    res = prob.solve(options)
    lam = clip_lambdas(ext, [res.values[f"lambda{k}"] for k in range(len(ext.atoms))])
    X = res.values["X"]
    gamma = math.sqrt(max(res.values["gamma2"], 0.0))
    for _ in range(6):
        g_c = max(gamma, 1e-12) * (1 + backoff)
        cert = RobustCertificate(ext, 0.5 * (X + X.T), lam, g_c, x_psd=x_psd)
        if cert.verify():
            return RobustPerformance(g_c, named_lambdas(ext, lam), cert, False, build + res.build_s, res.solve_s,
                                     res.backend, res.iterations, [])
        backoff *= 10
    failed = [k for k, ok in cert.conditions().items() if not ok]
    raise CertificateError(f"robust_performance: the solution does not certify gamma = {g_c:.6g} "
                           f"(failed: {failed}; LMI max eig {cert.max_eig():.3e}); try a larger margin")
