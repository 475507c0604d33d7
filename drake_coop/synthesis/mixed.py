"""The per-agent certificate of the distributed cooperative synthesis (Table 2.2 step 18).

For the closed loop ``H = F_l(G-bar^i, K^i)`` (inputs ``d, p = [w1; w]``, outputs
``v, q = [z1; kappa z]``), the *mixed-level* supply puts the performance channel at level gamma
and the spatial channel at level one::

    V' + IQC(v / gamma, d) + |z1|^2 / gamma^2 + |kappa z|^2 - |w1|^2 - |w|^2 < 0.

Summed over the agents, with ``|w|^2 = |A_bb z|^2 <= kappa^2 |z|^2``, these certify the lumped LMI
at the same gamma (:mod:`drake_coop.synthesis.coop_certificates`).
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError, DrakeCoopError, InfeasibleError, OptionError
from drake_coop.iqc.analysis import RobustPerformance
from drake_coop.iqc.core import extended_system, named_lambdas, storage_psd
from drake_coop.iqc.scaled import (MARGIN_SEARCH_MARGIN, NOMINAL_START, auto_search, scaled_feasible,
                                   scaled_level_search, scaled_margin_search)
from drake_coop.linear.norms import hinf_norm
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions, bisect
from drake_coop.lmi.bisection import bisect_from
from drake_coop.synthesis.coop_plants import P_GROUP, Q_GROUP, frozen_points
from drake_coop.linear.balance import balance_states, balanced

__all__ = ["FAST", "mixed_robust_performance", "mixed_analysis"]

#: bisection steps: clarabel without the fallback chain (an infeasible level is refused in ~0.8 s instead of
#: ~5 s through the fallbacks; a level clarabel cannot solve counts as infeasible, which only raises gamma)
FAST = SolveOptions(backend="clarabel", fallback=False)

SEARCHES = ("auto", "kyp", "margin", "bisection", "secant")


def _mixed_feasible(H, unc, gamma, x_psd, options, unit_rows, stats=None, history=None):
    """The mixed-level supply's feasibility LMI at ``gamma`` (z1 at level gamma, the spatial rows
    at level one): :func:`drake_coop.iqc.scaled.scaled_feasible`; the certificate or None."""
    w = scaled_feasible(H, unc, (P_GROUP, Q_GROUP), gamma, options=options, margin=1e-7, x_psd=x_psd,
                        unit_rows=unit_rows, stats=stats, history=history)
    return w[0] if w is not None else None


def mixed_robust_performance(H: StateSpace, unc, *, options: SolveOptions | None = None, rel_tol: float = 1e-3,
                             gamma_max: float = 1e3, start: float | None = None, search: str = "auto",
                             unit_rows: int = 1) -> RobustPerformance:
    """Per-agent certificate of Table 2.2 step 18 (module docstring): the smallest certified gamma
    of the closed loop ``H`` (inputs ``d, p``, outputs ``v, q`` whose last ``unit_rows`` rows are
    the spatial output). gamma = inf when no level up to ``gamma_max`` is certified (e.g.
    ``kappa ||H_zw|| >= 1``).

    ``search="auto"`` (default): ``"kyp"`` (:func:`drake_coop.iqc.scaled.auto_search`), the
    margin search below with each level's LMI solved in the frequency domain
    (:mod:`drake_coop.iqc.kyp`): on the F-16 agent of row 1, 0.9346 in 4 probes / 0.7 s from a
    start within 2 %, 10 / 1.2 s cold.
    ``search="margin"``: :func:`drake_coop.iqc.scaled.scaled_margin_search`, the
    largest margin of the LMI at each probed level and regula falsi on it, from ``start`` (e.g.
    the previous iterate's gamma) when it is given. Measured on the F-16 agent of row 1: 4-6
    SDPs from a start within 5 % (0.8-1.3 s) against bisection's 6-11 (1.7-3.0 s), and the
    level 0.938 against bisection's 0.943-0.945 (its feasibility LMIs fail near the boundary).
    ``"bisection"``: feasibility LMIs, by :func:`drake_coop.lmi.bisection.bisect_from` from ``start``
    when it is given.
    ``"secant"``: :func:`drake_coop.iqc.scaled.scaled_level_search`, the best z1 level at
    fixed uncertainty scales (the supply multiplied through by gamma^2 is linear in it, the
    spatial row staying at level one). The secant search does not suit these agents:
    with agents that track their targets the level is set by the unit-level spatial row under the
    scaled edge uncertainty, not by z1; the fixed-scale optimum of z1 sits far below the scale
    (0.13-0.16 at scales 0.92-1.31 for the F-16 agent of row 1) and on the LMI's boundary, its
    certificate does not verify and every probe needs a feasibility LMI as well (measured: 26 SDPs
    and 11.3 s against bisection's 14 and 4.6 s from a cold bracket)."""
    if search not in SEARCHES:
        raise OptionError(f"mixed_robust_performance: search must be one of {SEARCHES}, got {search!r}")
    nq = H.output_size(Q_GROUP)
    if not 1 <= unit_rows < nq:
        raise DimensionError(f"mixed_robust_performance: unit_rows must be in [1, {nq - 1}] (the spatial rows of "
                             f"{Q_GROUP!r}), got {unit_rows}")
    x_psd = storage_psd(H, unc)
    if search == "auto":
        search = auto_search(extended_system(H, unc, (P_GROUP, Q_GROUP)).A.shape[0], x_psd)
    options = FAST if options is None else options
    stats = {"build": 0.0, "solve": 0.0, "backend": "", "iters": 0}
    history = []

    def feasible(g):
        return _mixed_feasible(H, unc, g, x_psd, options, unit_rows, stats, history)

    # bracket: with d = 0 and w = 0 the supply gives gamma >= ||H_{z1 w1}|| (nominal, Hamiltonian)
    iq, ip = H.output_index(Q_GROUP), H.input_index(P_GROUP)
    perf = H.subsystem(outputs=Q_GROUP, inputs=P_GROUP).copy(C=H.C[iq][:nq - unit_rows],
                                                              D=H.D[np.ix_(iq[:nq - unit_rows], ip)],
                                                              outputs={Q_GROUP: nq - unit_rows})
    lo = 0.999 * float(hinf_norm(perf))
    guess = start is not None and math.isfinite(start) and start > lo
    first = float(start) if guess else max(NOMINAL_START * lo, 1e-6)
    try:
        if search == "secant":
            out = scaled_level_search(H, unc, (P_GROUP, Q_GROUP), lo=lo, start=first, options=options, margin=1e-7,
                                      x_psd=x_psd, unit_rows=unit_rows, rel_tol=rel_tol, gamma_max=gamma_max,
                                      stats=stats, history=history)
            cert = out.witness[0]
        elif search in ("margin", "kyp"):
            out = scaled_margin_search(H, unc, (P_GROUP, Q_GROUP), lo=lo, start=first, options=options,
                                       margin=MARGIN_SEARCH_MARGIN, x_psd=x_psd, unit_rows=unit_rows,
                                       rel_tol=rel_tol, gamma_max=gamma_max, stats=stats, history=history,
                                       kyp=search == "kyp")
            cert = out.witness[0]
        else:
            expand = max(1, int(math.log2(gamma_max / max(lo, 1e-6))) + 1)
            if start is not None and first == float(start):  # a guess (the previous iterate's level)
                out = bisect_from(feasible, first, lo, rel_tol=rel_tol, expand=expand)
            else:
                out = bisect(feasible, lo, first, rel_tol=rel_tol, expand=expand)
            cert = out.witness
    except InfeasibleError:
        return RobustPerformance(math.inf, {}, None, True, stats["build"], stats["solve"], "", 0, history)
    return RobustPerformance(out.upper, named_lambdas(cert.ext, cert.lambdas), cert, True, stats["build"], stats["solve"],
                             "", len(history), history)


def mixed_analysis(plant, K, unc, options, rel_tol, start=None, unit_rows: int = 1, control=("u", "y")):
    """:func:`mixed_robust_performance` of ``F_l(plant, K)`` (K from ``control[1]`` to
    ``control[0]``) at every grid point (balanced coordinates); an unstable closed loop gets no
    certificate. Returns ``(gamma, lambdas, results)`` of the worst point, as
    :func:`~drake_coop.synthesis.analyze` does."""
    u, y = control
    cls = [G.lft_lower(Kp, inputs=u, outputs=y) for G, Kp in zip(frozen_points(plant), frozen_points(K))]
    cls = [balanced(H, balance_states([(H.A, H.B, H.C)])) for H in cls]
    res = []
    for H in cls:
        try:
            res.append(mixed_robust_performance(H, unc, options=options, rel_tol=rel_tol, start=start,
                                                unit_rows=unit_rows))
        except DrakeCoopError:  # an unstable closed loop: no certificate
            res.append(RobustPerformance(math.inf, {}, None, True, 0.0, 0.0, "", 0))
    worst = max(res, key=lambda r: r.gamma)
    return worst.gamma, worst.lambdas, res
