"""Certified robust performance by IQCs: the front end :func:`robust_performance`.

The extended system, its LMI (2.26)/(3.42) with the multiplier weights lambda_k as decision
variables, and the certificate are in :mod:`drake_coop.iqc.core`; the scaled-set searches in
:mod:`drake_coop.iqc.scaled` (with the frequency-domain solver of :mod:`drake_coop.iqc.kyp`).
Two notions of robust performance:

* ``scaled=False`` (default): the uncertainty set is fixed; the LMI is linear in gamma^2, which
  is minimized directly.
* ``scaled=True``: the dissertation's (2.19)-(2.26), robust performance of level gamma over the
  scaled set Delta_{1/gamma}: each filter reads ``v / gamma`` (2.20). The LMI is then not linear
  in gamma; gamma is found by a search over levels.

The returned gamma is certified: the LMI is re-assembled numerically from the matrices (not from
the solver's data) and must hold strictly at the reported gamma.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from drake_coop.errors import CertificateError, DimensionError
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import (analysed_system, build_lmi, clip_lambdas, extended_system, named_lambdas,
                                 storage_psd)
from drake_coop.iqc.scaled import auto_search, scaled_feasible, scaled_level_search, scaled_margin_search
from drake_coop.iqc.uncertainty import Uncertainty
from drake_coop.lmi import SolveOptions, bisect
from drake_coop.lmi.bisection import bisect_from

__all__ = ["robust_performance", "RobustPerformance"]


@dataclass
class RobustPerformance:
    """Result of :func:`robust_performance`."""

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
    def X(self):
        return self.certificate.X

    def stats(self) -> dict:
        return {"gamma": self.gamma, "lambdas": self.lambdas, "scaled": self.scaled, "build_s": self.build_s,
                "solve_s": self.solve_s, "backend": self.backend, "iterations": self.iterations,
                "certificate_max_eig": self.certificate.max_eig(), "solves": len(self.history) or 1}


def robust_performance(system, uncertainty: Uncertainty, performance=None, *,
                       scaled: bool = False, options: SolveOptions | None = None, margin: float = 1e-7,
                       backoff: float = 1e-6, rel_tol: float = 1e-4, gamma_max: float = 1e6,
                       search: str = "auto", start: float | None = None) -> RobustPerformance:
    """Certified robust performance gamma of F_u(system, Delta) from ``performance[0]`` to
    ``performance[1]`` over the uncertainties described by ``uncertainty``.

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
        False: fixed uncertainty set, gamma^2 minimized directly. True: the scaled set of (2.20),
        bisection on gamma (``rel_tol``).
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
    """
    system, performance = analysed_system(system, performance)  # a CooperativeSystem: its lumped model
    x_psd = storage_psd(system, uncertainty)
    t0 = time.perf_counter()
    history = []
    if not scaled:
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
                                         res.backend, res.iterations, history)
            backoff *= 10
        raise CertificateError(f"robust_performance: the solution does not certify gamma = {g_c:.6g} "
                               f"(max eig {cert.max_eig():.3e}); try a larger margin")
    # scaled set: each level a feasibility LMI in (X, lambda) (bisection), or (default) the
    # secant search on the best performance level at a fixed uncertainty scale (one SDP, linear
    # in gamma^2): 3-5 SDPs instead of 10-15 (:func:`drake_coop.lmi.secant_level_search`)
    stats = {"build": 0.0, "solve": 0.0, "backend": "", "iters": 0}
    if search == "auto":
        search = auto_search(extended_system(system, uncertainty, performance).A.shape[0], x_psd)
    if search == "secant":
        out = scaled_level_search(system, uncertainty, performance, lo=0.0, start=start or 1.0, options=options,
                                  margin=margin, x_psd=x_psd, rel_tol=rel_tol, gamma_max=gamma_max, stats=stats,
                                  history=history)
    elif search in ("margin", "kyp"):
        out = scaled_margin_search(system, uncertainty, performance, lo=0.0, start=start or 1.0, options=options,
                                   x_psd=x_psd, rel_tol=rel_tol, gamma_max=gamma_max, stats=stats, history=history,
                                   kyp=search == "kyp")
    elif search == "bisection":
        def feasible(gamma):
            return scaled_feasible(system, uncertainty, performance, gamma, options=options, margin=margin,
                                   x_psd=x_psd, stats=stats, history=history)

        if start:  # a guess (e.g. the previous iterate's level): walk from it, then bisect the bracket
            out = bisect_from(feasible, start, 0.0, rel_tol=rel_tol, expand=int(math.log2(gamma_max)) + 1)
        else:
            out = bisect(feasible, 0.0, 1.0, rel_tol=rel_tol, expand=int(math.log2(gamma_max)) + 1)
    else:
        raise DimensionError(f"robust_performance: search must be 'auto', 'kyp', 'margin', 'secant' or 'bisection', "
                             f"got {search!r}")
    cert, lam, ext_s = out.witness
    return RobustPerformance(out.upper, named_lambdas(ext_s, lam), cert, True, stats["build"], stats["solve"],
                             stats["backend"], stats["iters"], history)
