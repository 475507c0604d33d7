"""The scaled-set robust performance searches of :func:`drake_coop.iqc.analysis.robust_performance`
(2.19)-(2.26): at a level gamma the uncertainty channel is read as ``v / gamma`` and the
performance outputs over gamma; the least certified gamma is searched by feasibility LMIs
(bisection), by their largest margin (:func:`scaled_margin_search`), or by the best performance
level at a fixed uncertainty scale (:func:`scaled_level_search`). Every returned level carries a
re-verified :class:`~drake_coop.iqc.certificate.RobustCertificate`.

Every function takes a StateSpace or a CooperativeSystem (its lumped model) and the performance
channel ``(w, z)``; ``performance=None`` is the object's default (a cooperative system's
performance groups, ``("w", "z")`` for a StateSpace: :func:`~drake_coop.iqc.core.analysed_system`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from threadpoolctl import threadpool_limits

from drake_coop.errors import DimensionError, InfeasibleError
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import analysed_system, build_lmi, clip_lambdas, extended_system, level_scaled
from drake_coop.iqc.kyp import (ECONOMICAL_MAX_STATES, ECONOMICAL_ROUNDS, KYP_MARGIN, KYP_ROUNDS, LMI_FALLBACK_STATES,
                              NORM_BOUND_CAP, kyp_margin)
from drake_coop.linear.balance import balance_states, balanced
from drake_coop.lmi import SolveStatus, margin_level_search, secant_level_search

__all__ = ["scaled_feasible", "scaled_margin", "kyp_scaled_margin", "scaled_margin_search", "scaled_probe",
           "scaled_level_search", "auto_search", "synthesis_multipliers", "SECANT_MAX_STATES", "NOMINAL_START",
           "MARGIN_SEARCH_MARGIN"]


#: extended systems up to this many states use the secant search by default (measured here: a
#: 30-state per-agent analysis 3 SDPs / 1.1 s instead of 9 / 2.6 s; a 60-state lumped one needs
#: 15-37 s per fixed-scale optimization, which clarabel ends "AlmostSolved" on the LMI's boundary,
#: against 3-10 s per feasibility probe: bisection 81 s, secant 156 s). The margin search is no
#: alternative there: on the 60-state lumped loop of Table 2.4 row 1 clarabel's largest margin was
#: negative (-1.2e-4 at level 0.46) where a feasibility LMI found a point with max eig -6.8e-5, and
#: the search ended at 0.588 / 0.532 against bisection's 0.216 / 0.227 (K_nom / K_rob).
SECANT_MAX_STATES = 40

#: the first level of a scaled-set search without a guess, as a multiple of the loop's nominal gain
#: (w -> z, the uncertainty channel open): a lower bound of the level, since the uncertainty set holds
#: Delta = 0 (:func:`drake_coop.synthesis.robust.analyze` with ``start="nominal"``, and
#: :func:`drake_coop.synthesis.mixed.mixed_robust_performance`)
NOMINAL_START = 1.25


def auto_search(n_states: int, x_psd: bool = False) -> str:
    """The scaled-set search for an extended system of ``n_states`` states: ``"kyp"``
    (:mod:`drake_coop.iqc.kyp`) unless the storage must be X >= 0, then the secant search up to
    SECANT_MAX_STATES states and bisection above.

    Measured here (Table 2.4 row 1, one Mach): the 60-state lumped K_nom loop 0.170 in 9 probes
    / 6.9 s by KYP against bisection's 0.276 in 13 / 66.6 s (its feasibility LMIs fail below
    0.27); the 30-state per-agent loop 0.9346 in 10 probes / 1.2 s cold (margin LMI: 0.9361,
    14 / 4.5 s) and 4 / 0.7 s from a start within 2 % (0.9 s)."""
    if not x_psd:
        return "kyp"
    return "secant" if n_states <= SECANT_MAX_STATES else "bisection"


def _tally(stats, res):
    if stats is not None:
        stats["solve"] += res.solve_s
        stats["backend"], stats["iters"] = res.backend, stats["iters"] + res.iterations


def _level_problem(system, uncertainty, performance, gamma, margin, x_psd, unit_rows, stats):
    """``(ext, ext_s, LMI problem)`` at the scaled-set level gamma: the fixed ``margin``, or (None)
    the margin as a maximized variable; the build time is added to ``stats``."""
    tb = time.perf_counter()
    ext = extended_system(system, uncertainty, performance, v_scale=1.0 / gamma)
    ext_s = level_scaled(ext, gamma, unit_rows)
    prob = build_lmi(ext_s, 1.0, margin or 0.0, x_psd, margin_var=margin is None)
    if stats is not None:
        stats["build"] += time.perf_counter() - tb
    return ext, ext_s, prob


def scaled_feasible(system, uncertainty, performance, gamma: float, *, options=None, margin: float = 1e-7,
                    x_psd: bool = False, unit_rows: int = 0, stats=None, history=None):
    """Is the scaled-set level ``gamma`` certified? ``(certificate, lambdas, extended system)`` or
    None (a feasibility LMI in (X, lambda) on the system with ``v / gamma`` and ``z / gamma``)."""
    system, performance = analysed_system(system, performance)
    ext, ext_s, prob = _level_problem(system, uncertainty, performance, gamma, margin, x_psd, unit_rows, stats)
    try:
        res = prob.solve(options)
    except InfeasibleError:
        if history is not None:
            history.append({"gamma": gamma, "feasible": False})
        return None
    _tally(stats, res)
    lam = clip_lambdas(ext, [res.values[f"lambda{k}"] for k in range(len(ext.atoms))])
    cert = RobustCertificate(ext_s, res.values["X"], lam, gamma, lmi_level=1.0, x_psd=x_psd)
    ok = cert.verify()
    if history is not None:
        history.append({"gamma": gamma, "feasible": ok, "lambdas": lam.tolist()})
    return (cert, lam, ext_s) if ok else None


#: The margin a level needs in :func:`scaled_margin_search` (relative to the LMI's scale). The
#: feasibility LMIs of bisection ask for 1e-7 as a constraint but meet it only to the solver's
#: tolerance; here it is the maximized margin itself that is compared, and at 1e-7 that refused
#: levels bisection certifies (F-16 agent of Table 2.4 row 1: 0.958 against 0.944). The
#: certificate is checked by eigenvalues either way (``max eig < 0``, here <= -1e-9 s).
MARGIN_SEARCH_MARGIN = 1e-9


def scaled_margin(system, uncertainty, performance, gamma: float, *, options=None,
                  margin: float = MARGIN_SEARCH_MARGIN,
                  x_psd: bool = False, unit_rows: int = 0, stats=None, history=None):
    """The largest margin ``t`` of the scaled-set LMI at level ``gamma`` (that of
    :func:`scaled_feasible`, with ``F + t s I <= 0`` and ``t`` maximized, ``t <= 1``; ``s`` the
    LMI's scale). Returns ``(t, witness)``: the witness ``(certificate, lambdas, extended system)``
    when ``t >= margin`` and the certificate verifies -- the most strictly feasible (X, lambda)
    at that level, never a point on the LMI's boundary. ``t`` is NaN when the solver failed.
    One SDP like the feasibility LMI, and ``t`` says how far the level is from the least one
    (:func:`drake_coop.lmi.margin_level_search`)."""
    system, performance = analysed_system(system, performance)
    ext, ext_s, prob = _level_problem(system, uncertainty, performance, gamma, None, x_psd, unit_rows, stats)
    try:
        res = prob.solve(options)
    except InfeasibleError:
        if history is not None:
            history.append({"gamma": gamma, "feasible": False, "margin": math.nan})
        return math.nan, None
    _tally(stats, res)
    t = float(res.values["t"])
    lam = clip_lambdas(ext, [res.values[f"lambda{k}"] for k in range(len(ext.atoms))])
    cert = RobustCertificate(ext_s, res.values["X"], lam, gamma, lmi_level=1.0, x_psd=x_psd)
    ok = t >= margin and cert.verify()
    if history is not None:
        history.append({"gamma": gamma, "feasible": ok, "margin": t, "lambdas": lam.tolist()})
    return t - margin, ((cert, lam, ext_s) if ok else None)


def kyp_scaled_margin(system, uncertainty, performance, gamma: float, *, options=None, margin: float = KYP_MARGIN,
                      unit_rows: int = 0, stats=None, history=None, grid: list | None = None,
                      economize: float | None = None, hint: dict | None = None, max_rounds: int = KYP_ROUNDS,
                      lmi_fallback: bool = True):
    """:func:`scaled_margin` by :func:`drake_coop.iqc.kyp.kyp_margin`: ``(t - margin, witness)``
    at the scaled-set level ``gamma``, the witness ``(certificate, lambdas, extended system)``.
    ``grid``: a one-element list holding the frequency grid, read and replaced (a search passes
    the same list to every level). ``economize``, ``max_rounds``: see :func:`~drake_coop.iqc.kyp.kyp_margin`.
    Where the grid says feasible but no Riccati storage verified, the LMI (:func:`scaled_margin`)
    decides up to :data:`~drake_coop.iqc.kyp.LMI_FALLBACK_STATES` states (``lmi_fallback``; False for a
    caller that solves that LMI itself next)."""
    system, performance = analysed_system(system, performance)
    tb = time.perf_counter()
    ext = extended_system(system, uncertainty, performance, v_scale=1.0 / gamma)
    ext_s = level_scaled(ext, gamma, unit_rows)
    if stats is not None:
        stats["build"] += time.perf_counter() - tb
    found = []
    t, lam, X = kyp_margin(ext_s, options=options, margin=margin, stats=stats, grid_out=found,
                           omegas=grid[0] if grid else None, economize=economize, hint=hint, max_rounds=max_rounds)
    if grid is not None:
        grid[:] = found
    w = None
    if X is not None:
        lam = clip_lambdas(ext_s, lam)
        cert = RobustCertificate(ext_s, X, lam, gamma, lmi_level=1.0)
        w = (cert, lam, ext_s) if cert.verify() else None
    if (w is None and lmi_fallback and economize is None and math.isfinite(t) and t >= margin
            and ext_s.n_states <= LMI_FALLBACK_STATES):
        # the grid says feasible, but no Riccati storage verified (or the rounds ran out): the LMI decides
        t_lmi, w = scaled_margin(system, uncertainty, performance, gamma, options=options, unit_rows=unit_rows,
                                 stats=stats)
        if w is not None and stats is not None:
            stats["kyp_fallbacks"] = stats.get("kyp_fallbacks", 0) + 1
    if history is not None:
        history.append({"gamma": gamma, "feasible": w is not None, "margin": t,
                        "lambdas": None if lam is None else np.asarray(lam).tolist(), "method": "kyp",
                        "economical": economize is not None})
    return (t - margin if math.isfinite(t) else math.nan), w


def scaled_margin_search(system, uncertainty, performance, *, lo: float, start: float, options=None,
                         margin: float = MARGIN_SEARCH_MARGIN, x_psd: bool = False, unit_rows: int = 0,
                         rel_tol: float = 1e-4,
                         gamma_max: float = 1e6, stats=None, history=None, kyp: bool = False,
                         economical: bool | None = None, frequencies: dict | None = None):
    """The least certified scaled-set level by :func:`drake_coop.lmi.margin_level_search` over
    :func:`scaled_margin` (``BisectionResult``; witness ``(certificate, lambdas, ext)``); with
    ``kyp`` over :func:`kyp_scaled_margin`, the same LMI solved in the
    frequency domain.

    ``economical`` (``kyp`` only): the witness handed on is then, where it verifies, the economical
    one at the level found (the least weighted sum of the lambdas at half its margin, at most
    :data:`~drake_coop.iqc.kyp.ECONOMICAL_ROUNDS` grid rounds) instead of the largest-margin one; the
    level is the same either way. None: up to :data:`~drake_coop.iqc.kyp.ECONOMICAL_MAX_STATES` states
    of the extended system (above, on Table 2.4's lumped loops, it cost a quarter of the row and the
    robust loops did no better with it: row 1 37.0 -> 27.2 s without it, row 4 121 -> 92 s).

    ``frequencies`` (``kyp`` only): a dict carried between searches of related systems, e.g. a robust
    loop's iterates. Its ``"active"`` frequencies (those binding at the last search's final level) join
    the first level's grid and active set, and are replaced by this search's at the end. The grid SDP
    stays a relaxation on any grid, and every level is decided as before (dense grid, Hamiltonian,
    certificate); only the rounds that rediscover the binding frequencies are saved (Table 2.4 row 4's
    lumped loop: 109 -> 83 grid SDPs, the first probe of each robust iteration's search 3-7 SDPs)."""
    system, performance = analysed_system(system, performance)
    if kyp and x_psd:
        raise DimensionError("scaled_margin_search: the KYP search gives storage of any sign; X >= 0 (hard IQCs "
                             "without a norm bound) needs the LMI")
    if frequencies is not None and not isinstance(frequencies, dict):
        raise DimensionError(f"scaled_margin_search: frequencies must be a dict or None, got "
                             f"{type(frequencies).__name__}")
    grid = []     # the KYP search's frequency grid, grown over the levels
    hint = {}     # the frequencies binding at the last level
    if kyp and frequencies is not None and frequencies.get("active") is not None:
        hint["active"] = np.asarray(frequencies["active"], float)   # the first level's grid takes them too
    margins = {}  # and the largest margin found at each level

    def probe(s):
        if kyp:
            t, w = kyp_scaled_margin(system, uncertainty, performance, s, options=options,
                                     unit_rows=unit_rows, stats=stats, history=history, grid=grid, hint=hint)
            margins[s] = t + KYP_MARGIN
            return t, w
        return scaled_margin(system, uncertainty, performance, s, options=options, margin=margin, x_psd=x_psd,
                             unit_rows=unit_rows, stats=stats, history=history)

    with threadpool_limits(limits=1, user_api="blas"):  # small matrices (:func:`~drake_coop.iqc.kyp.kyp_margin`)
        out = margin_level_search(probe, lo, start, rel_tol=rel_tol,
                                  expand=max(1, int(math.log2(gamma_max / max(start, 1e-12))) + 1))
    if kyp and frequencies is not None and hint.get("active") is not None:
        frequencies["active"] = np.asarray(hint["active"], float).copy()
    if economical is None:
        economical = out.witness[2].n_states <= ECONOMICAL_MAX_STATES if kyp else False
    if economical and kyp and math.isfinite(margins.get(out.upper, math.nan)):
        # the witness handed on: the economical multipliers at the level found (its margin is known)
        _, w = kyp_scaled_margin(system, uncertainty, performance, out.upper, options=options, unit_rows=unit_rows,
                                 stats=stats, history=history, grid=grid, economize=margins[out.upper], hint=hint,
                                 max_rounds=ECONOMICAL_ROUNDS)
        if w is not None:
            out.witness = w
    return out


def scaled_probe(system, uncertainty, performance, scale: float, *, options=None, margin: float = 1e-7,
                 x_psd: bool = False, unit_rows: int = 0, stats=None, history=None):
    """The best performance level ``g`` at the fixed uncertainty scale ``scale`` (filters read
    ``v / scale``): one SDP, minimizing ``t = g^2`` in the LMI multiplied through by ``g^2``
    (``X~ = t X``, ``lambda~ = t lambda``). Returns ``(g, witness)``; the witness
    ``(certificate, lambdas, extended system)`` certifies the scaled-set level ``scale`` when
    ``g < scale``: ``X = X~ / t``, ``lambda = lambda~ / t`` satisfy the level-``scale`` LMI
    because ``|z|^2 / t >= |z|^2 / scale^2`` (re-verified numerically, as always)."""
    system, performance = analysed_system(system, performance)
    tb = time.perf_counter()
    ext = extended_system(system, uncertainty, performance, v_scale=1.0 / scale)
    prob = build_lmi(ext, None, margin, x_psd, unit_rows)
    if stats is not None:
        stats["build"] += time.perf_counter() - tb
    try:
        res = prob.solve(options)
    except InfeasibleError as exc:
        if exc.status is SolveStatus.INFEASIBLE:  # the solver's infeasibility certificate: no level at this scale
            if history is not None:
                history.append({"gamma": scale, "feasible": False, "level": math.inf})
            return math.inf, None
        # a numerical failure (e.g. clarabel "InsufficientProgress") says nothing about the level: taking it
        # for infeasibility raised the search's lower bound past feasible levels (a directed-path agent:
        # 1.28 returned where 0.97 is certified). The feasibility LMI at this scale decides instead.
        w = scaled_feasible(system, uncertainty, performance, scale, options=options, margin=margin, x_psd=x_psd,
                            unit_rows=unit_rows, stats=stats, history=history)
        return (math.nan, w) if w is not None else (math.inf, None)
    _tally(stats, res)
    t = float(res.values["gamma2"])
    g = math.sqrt(max(t, 0.0))
    if not g < scale:
        if history is not None:
            history.append({"gamma": scale, "feasible": False, "level": g})
        return g, None
    if t <= 1e-12 * scale**2:  # (almost) no performance output: certify the level directly
        w = scaled_feasible(system, uncertainty, performance, scale, options=options, margin=margin, x_psd=x_psd,
                            unit_rows=unit_rows, stats=stats, history=history)
        return g, w
    ext_s = level_scaled(ext, scale, unit_rows)
    lam = clip_lambdas(ext, [res.values[f"lambda{k}"] / t for k in range(len(ext.atoms))])
    X = res.values["X"] / t
    cert = RobustCertificate(ext_s, 0.5 * (X + X.T), lam, scale, lmi_level=1.0, x_psd=x_psd)
    ok = cert.verify()
    if history is not None:
        history.append({"gamma": scale, "feasible": ok, "level": g, "lambdas": lam.tolist()})
    if not ok:
        # the optimum sits on the LMI's boundary and the solver's tolerance can break it there
        # (large lumped LMIs): the feasibility LMI at this level finds an interior point instead
        w = scaled_feasible(system, uncertainty, performance, scale, options=options, margin=margin, x_psd=x_psd,
                            unit_rows=unit_rows, stats=stats, history=history)
        return g, w
    return g, (cert, lam, ext_s)


def scaled_level_search(system, uncertainty, performance, *, lo: float, start: float, options=None,
                        margin: float = 1e-7, x_psd: bool = False, unit_rows: int = 0, rel_tol: float = 1e-4,
                        gamma_max: float = 1e6, stats=None, history=None):
    """The least certified scaled-set level by :func:`drake_coop.lmi.secant_level_search` over
    :func:`scaled_probe` (``BisectionResult``; witness ``(certificate, lambdas, ext)``)."""
    system, performance = analysed_system(system, performance)
    def probe(s):
        return scaled_probe(system, uncertainty, performance, s, options=options, margin=margin, x_psd=x_psd,
                            unit_rows=unit_rows, stats=stats, history=history)

    out = secant_level_search(probe, lo, start, rel_tol=rel_tol,
                              expand=max(1, int(math.log2(gamma_max / max(start, 1e-12))) + 1))
    # The optimizations' multipliers sit on the boundary of their set (a weight at its bound):
    # a robust synthesis loop built on them went astray (F-16 grid: 2.80 -> 4.41 instead of
    # 2.80 -> 2.38 with bisection's). One feasibility LMI at the certified level gives an interior
    # solution there, like the one bisection returns
    # (at the level itself, else a relative rel_tol above it, still within the search's tolerance)
    for level in (out.upper, out.upper * (1 + rel_tol)):
        w = scaled_feasible(system, uncertainty, performance, level, options=options, margin=margin, x_psd=x_psd,
                            unit_rows=unit_rows, stats=stats, history=history)
        if w is not None:
            out.upper, out.witness = level, w
            break
    return out


def synthesis_multipliers(system, uncertainty, performance, gamma: float, *, options=None, margin: float = 1e-7,
                          unit_rows: int = 0, max_lmi_states: int | None = None):
    """The multipliers a robust synthesis step factorizes next: at the scaled-set level ``gamma``
    (a little above the certified one), those with the largest norm-bound weights. Returns the
    lambdas (array), or None when the level is refused or the problem has no norm bound.

    Why: the J-spectral factor of ``Pi_lambda`` (2.23) has ``Pi_11 = lambda_1 / gamma^2`` (the
    norm bound is the only multiplier with ``Pi_11 > 0`` here). With lambda_1 -> 0 the factor's
    ``d_lambda -> v_lambda`` channel tends to the identity whatever the controller, so the
    H-inf norm of ``F_l(G_scl, K)`` stays at the scale gamma for every K and the synthesis step
    cannot lower it (measured on the F-16 agent at Mach 0.6: 2.7730 for K_nom at every scale,
    the analysis lambda_1 = 1e-6). The analysis itself drops lambda_1 (the sector IQC implies the
    norm bound for a dead zone), and so does the economical witness. The multipliers of largest
    norm-bound weight at a slightly larger level keep that channel's gain below the scale and
    leave the synthesis room: the single-agent loop at Mach 0.6 goes 2.77 -> 1.85 -> 1.46 -> 1.38
    with them, and jumps between 1.66 and 2.39 with the analysis multipliers.

    The extended system's LMI decides up to ``max_lmi_states`` states (default
    :data:`~drake_coop.iqc.kyp.LMI_FALLBACK_STATES`), above it the KYP grid SDP
    (:func:`~drake_coop.iqc.kyp.kyp_margin`, ``objective="norm_bound"`` at half the largest
    margin, one SDP on the largest margin's grid). No certificate is needed: the analysis of the
    next controller certifies."""
    system, performance = analysed_system(system, performance)
    if system.n_states:  # a state similarity leaves the lambdas feasible; unbalanced, clarabel's optimum
        # was off (the F-16 K_nom loop at Mach 0.6: lambda_1 = 2e-5 raw, 0.068 balanced)
        system = balanced(system, balance_states([(system.A, system.B, system.C)]))
    ext = extended_system(system, uncertainty, performance, v_scale=1.0 / gamma)
    ext_s = level_scaled(ext, gamma, unit_rows)
    if not any(a.requires_positive for a in ext_s.atoms):
        return None
    limit = LMI_FALLBACK_STATES if max_lmi_states is None else max_lmi_states
    if ext_s.n_states > limit:
        # the largest margin with its converged grid, then one SDP on that grid: no certificate is
        # needed here, and refining the grid for these multipliers once took 765 s (a lumped G-hat loop)
        grid, hint = [], {}
        t, _, _ = kyp_margin(ext_s, options=options, grid_out=grid, hint=hint)
        if not (math.isfinite(t) and t >= KYP_MARGIN):
            return None
        _, lam, _ = kyp_margin(ext_s, options=options, economize=t, objective="norm_bound", omegas=grid[0],
                               max_rounds=1, hint=hint)
        return None if lam is None else clip_lambdas(ext_s, lam)
    prob = build_lmi(ext_s, 1.0, margin, False, unit_rows)
    obj = None
    C, D = ext_s.C, ext_s.D
    for k, (sl, at) in enumerate(zip(ext_s.rows, ext_s.atoms)):
        CD = np.hstack([C[sl], D[sl]])
        c = max(1e-12, float(np.abs(CD.T @ at.P @ CD).max()))
        lk = prob.variables[f"lambda{k}"].expr
        prob.add_linear(lk, "<=", NORM_BOUND_CAP / c, name=f"{at.name} weight cap")
        if at.requires_positive:
            obj = (-1.0 / c) * lk if obj is None else obj - (1.0 / c) * lk
    prob.minimize(obj)
    try:
        res = prob.solve(options)
    except InfeasibleError:
        return None
    return clip_lambdas(ext_s, [res.values[f"lambda{k}"] for k in range(len(ext_s.atoms))])
