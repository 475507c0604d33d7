"""Robust (LPV) controller synthesis with IQCs: the loop of Table 2.1, steps 1-9
(Wang, Pfifer & Seiler 2016; dissertation 2.3.1).

For a plant ``G`` with the uncertainty channel ``d = Delta(v)``, the performance channel
``w -> z`` and the control channel ``u -> y``, and multipliers ``Pi_k`` (an
:class:`~drake_coop.iqc.Uncertainty`):

1.   (and 2.) ``lambda = (1, 0, ..., 0)`` (the norm bound first, see NOTES.md), ``gamma = 1``.

3.   (and 4.) ``Pi_lambda = sum_k lambda_k S_{1/gamma} Pi_k S_{1/gamma}`` (2.22) and its J-spectral factor
     ``Psi_J`` (``Pi_lambda = Psi_J^* J Psi_J``, J = diag(I, -I)); the output ``v_lambda`` is
     multiplied by gamma (``Psi_lambda = S_gamma Psi_J``, (2.23)), so that the IQC reads
     ``int |v_lambda|^2 / gamma^2 - |d_lambda|^2 >= 0``.

5.   ``Psi+`` (2.30): the ``d <-> d_lambda`` channel swapped; inputs ``[d_lambda; v]``, outputs
     ``[v_lambda; d]``.
6.   ``G_scl = F_u(G, Psi+)`` by name (:func:`~drake_coop.linear.append`,
     :func:`~drake_coop.linear.connect`): inputs ``[d_lambda, w, u]``, outputs
     ``[v_lambda, z, y]``.
7.   H-inf synthesis on ``[d_lambda; w] -> [v_lambda; z]`` (:func:`hinf_synthesis`, or
     :func:`lpv_synthesis` for a GridLPV plant). ``||.|| < gamma_s`` and the IQC give
     ``||z|| < gamma_s ||w||`` over the scaled set.
8.   IQC analysis of ``H = F_l(G, K)`` (:func:`~drake_coop.iqc.robust_performance`,
     ``scaled=True``): the certified robust gamma and new lambdas.
9.   Repeat from 3 with them until gamma improves by less than ``rel_tol`` (or ``max_iter``).

The result keeps the best certified iterate; ``history`` records each iteration's analysis
(``gamma_k``), the best so far (``gamma``, never increasing), the synthesis level and lambda.
For a GridLPV plant the analysis is done at every frozen grid point and gamma is the largest
(frozen-parameter robust performance; the lambdas are those of the worst point).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError, OptionError
from drake_coop.iqc import Uncertainty, combined_factorization, j_spectral_factor, psi_plus, robust_performance
from drake_coop.iqc.scaled import NOMINAL_START, synthesis_multipliers
from drake_coop.linear.lpv import GridLPV
from drake_coop.linear.norms import hinf_norm
from drake_coop.linear.reduction import balanced_truncation
from drake_coop.linear.interconnect import connect
from drake_coop.linear.statespace import StateSpace, append
from drake_coop.lmi import SolveOptions
from drake_coop.synthesis.hinf import check_hinf_method, hinf_synthesis
from drake_coop.synthesis.lpv import lpv_synthesis

__all__ = ["robust_synthesis", "RobustSynthesis", "scaled_plant", "nominal_synthesis", "analyze", "best_of",
           "BestController"]


def scaled_plant(G: StateSpace, unc: Uncertainty, lambdas, gamma: float = 1.0) -> StateSpace:
    """``G_scl = F_u(G, Psi+)`` (steps 3-6) for weights ``lambdas`` and scaling ``1/gamma``.

    Examples
    --------
    >>> from drake_coop.iqc import NormBound
    >>> G = StateSpace([[-1.0]], [[1.0, 1.0, 1.0]], [[1.0], [1.0], [1.0]], np.zeros((3, 3)),
    ...                inputs={"d": 1, "w": 1, "u": 1}, outputs={"v": 1, "z": 1, "y": 1})
    >>> Gs = scaled_plant(G, Uncertainty(("d", "v"), [NormBound()]), [1.0])
    >>> list(Gs.inputs), list(Gs.outputs)
    (['d_lambda', 'w', 'u'], ['v_lambda', 'z', 'y'])
    """
    dg, vg = unc.d_group, unc.v_group
    n_v, n_d = G.output_size(vg), G.input_size(dg)
    psi, M = combined_factorization(unc, lambdas, n_v, n_d, v_scale=1.0 / gamma)
    fac = j_spectral_factor(psi, M, n_v)
    pp = psi_plus(fac).rename(inputs={"v": "_v"}, outputs={"d": "_d"})
    Gr = G.rename(inputs={dg: "_d"}, outputs={vg: "_v"})
    big = append(Gr, pp)
    scl = connect(big, [("_d", "_d"), ("_v", "_v")])
    rest_in = [g for g in G.inputs if g != dg]
    rest_out = [g for g in G.outputs if g != vg]
    scl = scl.subsystem(outputs=["v_lambda"] + rest_out, inputs=["d_lambda"] + rest_in)
    gain = np.ones(scl.n_outputs)
    gain[scl.output_slice("v_lambda")] = gamma  # Psi_lambda = S_gamma Psi_J (2.23)
    return scl.scale_outputs(gain[:, None]).copy(name=f"G_scl({G.name})")


#: the robust loop factorizes, for its next synthesis, the multipliers of
#: :func:`~drake_coop.iqc.scaled.synthesis_multipliers` at this much (relative) above the level
#: just certified (measured on the F-16 agent at Mach 0.6 from K_nom: 0 -> best 1.62, the loop
#: oscillating; 0.01 -> 1.364; 0.03 -> 1.365)
HANDOFF_MARGIN = 0.02


def _points(plant):
    return [plant.grid_system(*pt) for pt in plant.points] if isinstance(plant, GridLPV) else [plant]


def _map(plant, f, indexed: bool = False):
    """``f`` on every frozen plant (a GridLPV of the results for a GridLPV); ``f(G, k)`` with the
    point's index ``k`` when ``indexed``."""
    def g(G, k):
        return f(G, k) if indexed else f(G)

    if isinstance(plant, GridLPV):
        from drake_coop.linear.lpv import Parameter

        return GridLPV([Parameter(p.name, p.values, p.rate) for p in plant.parameters],
                       {pt: g(plant.grid_system(*pt), k) for k, pt in enumerate(plant.points)})
    return g(plant, 0)


def _check_method(plant, method, who: str) -> None:
    """``method`` is an H-inf method :func:`_synthesize` can use on ``plant`` (OptionError otherwise)."""
    check_hinf_method(method, who)
    if method == "riccati" and isinstance(plant, GridLPV):
        raise OptionError(f"{who}: hinf_method='riccati' is for LTI plants; a grid LPV plant is synthesized by the "
                          f"LMIs of lpv_synthesis (use 'auto' or 'lmi')")


def _synthesize(plant, u, y, backoff, options, name, reduction=None, storage=None, guess=None, method="auto"):
    """H-inf (LTI) or grid LPV synthesis. ``reduction``: a stable LTI plant is first truncated to
    its balanced states with Hankel singular values above ``reduction`` times the largest
    (:func:`~drake_coop.linear.reduction.balanced_truncation`) and the controller synthesized on
    that model; its ``gamma`` and certificate are the model's (``timing`` records the states kept
    and the error bound). Callers analyse the controller on the full plant. ``storage``: the
    ``(basis, rates)`` of :func:`lpv_synthesis` for a GridLPV plant (None: constant storage).
    ``guess``: the level expected (the loop's scale: the last controller nearly attains it on the
    scaled plant), the ``level_guess`` of :func:`hinf_synthesis`. ``method``: ``hinf_synthesis``'s
    (``"auto"``, ``"lmi"``, ``"riccati"``); a GridLPV plant is always synthesized by the LMIs of
    :func:`lpv_synthesis`, so it takes ``"auto"`` or ``"lmi"`` only (:func:`_check_method`, by the callers)."""
    if isinstance(plant, GridLPV):
        basis, rates = storage if storage is not None else (None, None)
        return lpv_synthesis(plant, u, y, backoff=backoff, options=options, name=name, basis=basis, rates=rates)
    if reduction and plant.is_stable():
        model, bound = balanced_truncation(plant, reduction)
        syn = hinf_synthesis(model, u, y, backoff=backoff, options=options, name=name, level_guess=guess,
                             method=method)
        syn.timing.update({"model_states": model.n_states, "plant_states": plant.n_states,
                           "truncation_bound": bound})
        return syn
    return hinf_synthesis(plant, u, y, backoff=backoff, options=options, name=name, level_guess=guess,
                          method=method)


def _frozen_loops(plant, controller, u="u", y="y"):
    """``F_l(plant, controller)`` at every frozen point (one for an LTI plant)."""
    if isinstance(plant, GridLPV):
        return [plant.grid_system(*pt).lft_lower(controller.grid_system(*pt), inputs=u, outputs=y)
                for pt in plant.points]
    return [plant.lft_lower(controller, inputs=u, outputs=y)]


def _handoff(plant, controller, unc, performance, level, u, y, options):
    """:func:`~drake_coop.iqc.scaled.synthesis_multipliers` of every frozen closed loop at ``level``
    (None where it is refused; the function balances each loop itself)."""
    return [synthesis_multipliers(H, unc, performance, level, options=options)
            for H in _frozen_loops(plant, controller, u, y)]


def analyze(plant, controller, unc: Uncertainty, performance=("w", "z"), u="u", y="y",
            options: SolveOptions | None = None, rel_tol: float = 1e-4, start: float | str | None = None,
            frequencies: list | None = None):
    """Certified robust gamma (scaled set, (2.26)) of ``F_l(plant, controller)``; for a GridLPV the
    worst frozen point. ``start``: the first level probed (a guess such as the previous
    iterate's gamma); ``"nominal"``: :data:`~drake_coop.iqc.scaled.NOMINAL_START` times each frozen loop's nominal gain
    (on Table 2.4 row 1's lumped K_nom loop 0.134 for a level of 0.1325, where the default 1.0 took
    five probes to come down). ``frequencies``: a list carried from one call to the next (a robust
    loop's iterates), one dict per frozen loop, filled here
    (:func:`~drake_coop.iqc.scaled.scaled_margin_search`). Returns ``(gamma, lambdas,
    [RobustPerformance per point])``, each certificate for its frozen closed loop
    ``F_l(plant, controller)`` itself."""
    # balanced coordinates: clarabel then solves levels it failed on in raw coordinates (1.582
    # instead of 1.717, in 0.5 s, not 30 s); each certificate is mapped back to its frozen loop
    cls = _frozen_loops(plant, controller, u, y)
    if isinstance(start, str):
        if start != "nominal":
            raise DimensionError(f"analyze: start must be a level > 0, None or 'nominal', got {start!r}")
        w_g, z_g = performance
        starts = [NOMINAL_START * float(hinf_norm(H.subsystem(outputs=[z_g], inputs=[w_g]))) for H in cls]
        starts = [g if math.isfinite(g) and g > 0 else None for g in starts]
    else:
        starts = [start if start is not None and math.isfinite(start) and start > 0 else None] * len(cls)
    if frequencies is not None:
        frequencies.extend({} for _ in range(len(cls) - len(frequencies)))
    res = [robust_performance(H, unc, performance, scaled=True, options=options, rel_tol=rel_tol, start=s0,
                              balance=True, frequencies=None if frequencies is None else frequencies[k])
           for k, (H, s0) in enumerate(zip(cls, starts))]
    worst = max(res, key=lambda r: r.gamma)
    return worst.gamma, worst.lambdas, res


def nominal_synthesis(plant, unc: Uncertainty, u="u", y="y", *, backoff: float = 1e-2,
                      options: SolveOptions | None = None, name: str = "K_nom", reduction: float | None = None,
                      storage=None, hinf_method: str = "auto"):
    """K_nom: H-inf synthesis on the performance channel alone (the uncertainty channel removed).
    ``reduction``: synthesis on a balanced truncation (:func:`_synthesize`); the returned gamma is
    then the truncated model's. ``storage``: ``(basis, rates)`` of a GridLPV synthesis.
    ``hinf_method``: the ``method`` of :func:`~drake_coop.synthesis.hinf.hinf_synthesis`."""
    _check_method(plant, hinf_method, "nominal_synthesis")

    def nominal(G):
        return G.subsystem(outputs=[g for g in G.outputs if g != unc.v_group],
                           inputs=[g for g in G.inputs if g != unc.d_group])

    return _synthesize(_map(plant, nominal), u, y, backoff, options, name, reduction, storage, method=hinf_method)


@dataclass
class RobustSynthesis:
    """Result of :func:`robust_synthesis`: the best certified iterate and the history."""

    controller: object  # StateSpace or GridLPV
    gamma: float
    lambdas: dict
    synthesis: object = field(repr=False)
    analysis: list = field(repr=False)
    history: list = field(default_factory=list)
    converged: bool = False
    time_s: float = 0.0

    def stats(self) -> dict:
        return {"gamma": self.gamma, "lambdas": self.lambdas, "iterations": len(self.history),
                "converged": self.converged, "time_s": self.time_s}


def robust_synthesis(plant, unc: Uncertainty, performance=("w", "z"), u="u", y="y", *, max_iter: int = 10,
                     rel_tol: float = 1e-3, backoff: float = 1e-2, options: SolveOptions | None = None,
                     analysis_tol: float = 1e-4, patience: int = 2, name: str = "K_rob",
                     progress=None, analysis=None, plant_at=None,
                     reduction: float | None = None, initial=None,
                     handoff: float | None = HANDOFF_MARGIN, start=None, storage=None,
                     hinf_method: str = "auto") -> RobustSynthesis:
    """The robust synthesis loop of Table 2.1, steps 1-9 (module docstring).

    Parameters
    ----------
    plant : StateSpace or GridLPV
        With the groups of ``unc`` (``d`` in, ``v`` out), ``performance`` and ``u`` / ``y``.
    unc : Uncertainty
        Its first NormBound multiplier starts with lambda = 1, the others with 0.
    max_iter, rel_tol : int, float
        An iteration improves when the certified gamma drops by at least ``rel_tol`` (relative).
    patience : int
        Stop after this many iterations in a row without improvement (gamma stalls); the loop
        continues meanwhile from the latest lambdas and gamma (the analysis lambdas are not
        unique, so one worse iterate does not end the search).
    progress : callable, optional
        Called with each history entry.
    analysis : callable, optional
        ``analysis(plant, K) -> (gamma, lambdas, results)`` in place of :func:`analyze` (step 8),
        e.g. the mixed-level per-agent analysis of :mod:`drake_coop.synthesis.cooperative`.
    plant_at : callable, optional
        ``plant_at(G, gamma_scale) -> G'`` applied to each frozen plant before step 6 (a plant
        whose performance scaling follows the current level, as the distributed synthesis needs).
    reduction : float, optional
        Step 7 on the balanced truncation of G_scl (states with Hankel singular values below
        ``reduction`` times the largest removed, :func:`_synthesize`); step 8 analyses the
        controller on the full plant, so every gamma of the loop is the full closed loop's.
    initial : (lambdas, gamma), optional
        Start steps 3-6 from these multiplier weights and scale instead of steps 1-2.
    start : (controller, gamma), optional
        Start from a controller certified at ``gamma`` (e.g. K_nom and its analysis): the first
        synthesis factorizes the handoff multipliers of its closed loops (needs ``handoff``).
    storage : (basis, rates), optional
        A GridLPV plant's storage in step 7 (:func:`lpv_synthesis`); None: constant.
    hinf_method : {"auto", "lmi", "riccati"}
        Step 7's ``method`` of :func:`~drake_coop.synthesis.hinf.hinf_synthesis` for LTI plants
        ("auto": the Riccati path from :data:`~drake_coop.synthesis.hinf.RICCATI_MIN_STATES` states).
    handoff : float or None
        Step 9 hands the next synthesis, at every frozen point, the multipliers of largest
        norm-bound weight at the level ``(1 + handoff) gamma_k``
        (:func:`~drake_coop.iqc.scaled.synthesis_multipliers`; the analysis' own lambdas where
        that level is refused), and that level as the scale. None: the analysis' lambdas (of
        the worst point) at the scale ``gamma_k``, as Table 2.1 reads; also what a custom
        ``analysis`` whose LMI is not that of :func:`analyze` should use.

    Returns
    -------
    RobustSynthesis
    """
    _check_method(plant, hinf_method, "robust_synthesis")
    if max_iter < 1 or not (rel_tol > 0 and math.isfinite(rel_tol)):
        raise DimensionError(f"robust_synthesis: need max_iter >= 1 and rel_tol > 0, got {max_iter}, {rel_tol}")
    t0 = time.perf_counter()
    ref = _points(plant)[0]
    atoms = unc.atoms(ref.output_size(unc.v_group), ref.input_size(unc.d_group))
    first = next((k for k, a in enumerate(atoms) if a.requires_positive), None)
    if first is None:
        raise DimensionError("robust_synthesis: the uncertainty needs a NormBound multiplier (lambda_1 > 0)")
    if handoff is not None and not (handoff > 0 and math.isfinite(handoff)):
        raise DimensionError(f"robust_synthesis: handoff must be a finite number > 0 or None, got {handoff}")
    n_pts = len(_points(plant))
    lam = np.zeros(len(atoms))
    lam[[k for k, a in enumerate(atoms) if a.requires_positive]] = 1.0  # every block's norm bound (stacked blocks)
    gamma_scale = 1.0
    if initial is not None:
        lam0, gamma_scale = initial
        lam = np.asarray(list(lam0.values()) if isinstance(lam0, dict) else lam0, dtype=float).copy()
        if lam.shape != (len(atoms),):
            raise DimensionError(f"robust_synthesis: initial lambdas need {len(atoms)} entries, got {lam.shape}")
        if not (gamma_scale > 0 and math.isfinite(gamma_scale)):
            raise DimensionError(f"robust_synthesis: the initial scale must be finite and > 0, got {gamma_scale}")
    lam_pts = [lam] * n_pts  # the weights factorized at each frozen point
    if start is not None:
        if handoff is None or initial is not None:
            raise DimensionError("robust_synthesis: start needs handoff, and excludes initial")
        K0, g0 = start
        if not (g0 > 0 and math.isfinite(g0)):
            raise DimensionError(f"robust_synthesis: the start controller's level must be finite and > 0, got {g0}")
        gamma_scale = g0 * (1.0 + handoff)
        picked = _handoff(plant, K0, unc, performance, gamma_scale, u, y, options)
        if any(p is None for p in picked):
            raise DimensionError(f"robust_synthesis: the start controller is not certified at {gamma_scale:.6g}")
        lam_pts = picked
    best, history, converged, stall = None, [], False, 0
    w_g, z_g = performance
    for j in range(1, max_iter + 1):
        tj = time.perf_counter()
        def _scl(G, k):
            G = G if plant_at is None else plant_at(G, gamma_scale)
            return scaled_plant(G.subsystem(outputs=[unc.v_group, z_g, y], inputs=[unc.d_group, w_g, u]), unc,
                                lam_pts[k], gamma_scale)

        scl = _map(plant, _scl, indexed=True)
        syn = _synthesize(scl, u, y, backoff, options, name, reduction, storage, guess=gamma_scale,
                          method=hinf_method)
        K = syn.controller
        if analysis is None:
            g_k, lam_named, res = analyze(plant, K, unc, performance, u, y, options, analysis_tol,
                                          start=history[-1]["gamma_k"] if history else None)
        else:
            g_k, lam_named, res = analysis(plant, K)
        entry = {"iteration": j, "gamma_k": g_k, "gamma_synthesis": syn.gamma, "gamma_scale": gamma_scale,
                 "lambda_used": [np.asarray(lp).tolist() for lp in lam_pts] if n_pts > 1 else np.asarray(lam_pts[0]).tolist(),
                 "lambda": list(lam_named.values()), "time_s": time.perf_counter() - tj}
        improved = best is None or g_k < best[0] * (1 - rel_tol)
        if best is None or g_k < best[0]:
            best = (g_k, lam_named, syn, res)
        stall = 0 if improved else stall + 1
        entry["gamma"] = best[0]
        history.append(entry)
        if progress is not None:
            progress(entry)
        if stall >= patience:
            converged = True
            break
        if j == max_iter:
            break
        if not math.isfinite(g_k):
            continue  # no certificate: the next synthesis keeps this one's weights and scale
        if lam_named:
            lam = np.array(list(lam_named.values()))
        lam_pts, gamma_scale = [lam] * n_pts, g_k
        if handoff is not None:
            th = time.perf_counter()
            level = g_k * (1.0 + handoff)
            picked = _handoff(plant, K, unc, performance, level, u, y, options)
            lam_pts, gamma_scale = [lam if p is None else p for p in picked], level
            entry["handoff_level"], entry["handoff_s"] = level, time.perf_counter() - th
            entry["handoff_refused_points"] = sum(p is None for p in picked)
    g, lam_named, syn, res = best
    return RobustSynthesis(syn.controller, g, lam_named, syn, res, history, converged, time.perf_counter() - t0)


@dataclass(frozen=True)
class BestController:
    """The controller reported as K_rob (:func:`best_of`).

    Attributes
    ----------
    gamma : float
        Its certified level.
    controller : StateSpace or GridLPV
    source : str
        ``"robust loop"`` (the loop's best iterate) or ``"K_nom (the robust loop ended above it)"``.
    """

    gamma: float
    controller: object
    source: str


def best_of(rob: RobustSynthesis, g_nom: float, K_nom) -> BestController:
    """K_rob as reported: the best certified iterate of the loop, or K_nom when the loop ended above
    it. A loop from steps 1-2 (lambda = (1, 0, ...)), or from K_nom's handoff, can end above it;
    with K_nom as iterate 0 "K_rob cannot be worse than K_nom" (dissertation 2.4.3) holds."""
    if rob.gamma <= g_nom:
        return BestController(rob.gamma, rob.controller, "robust loop")
    return BestController(g_nom, K_nom, "K_nom (the robust loop ended above it)")
