"""Localized cooperative synthesis: each agent's controller against its own supply rate, alternating
with the compositional analysis (the compositional variant of Table 2.2).

The compositional certificate (:mod:`drake_coop.iqc.compositional`) of the closed loop gives every
agent a supply rate ``Q_i`` on ``[zeta_i; z_i; w1_i]``, weights ``lambda_i`` of its IQCs and the
level gamma. Holding them, agent ``i`` alone has to satisfy its local dissipation inequality::

    V_i' + |v_J|^2 - |d_J|^2  <=  s_i(u_p, y_p),   u_p = [zeta_i; w1_i],  y_p = [z_i; z1_i],

with the J-spectral factor ``(v_J, d_J)`` of its combined multiplier (steps 3-6 of Table 2.1,
:func:`~drake_coop.synthesis.robust.scaled_plant`) and ``s_i`` the supply plus the performance term
(``gamma^2 |w1|^2 - |z1|^2``; scaled set: ``|w1|^2 - |z1|^2 / gamma^2`` with the filters reading
``v / gamma``). Where the supply's output block ``S_yy`` is negative definite and its Schur
complement ``R = S_uu - S_uy S_yy^-1 S_yu`` positive definite, completing the square gives
``s_i = |R^(1/2) u_p|^2 - |(-S_yy)^(1/2) (y_p + S_yy^-1 S_yu u_p)|^2``: a static change of the
performance channel's input and output turns the local inequality into an H-inf level below one
on ``[d_lambda; u~] -> [v_J; y~]`` -- one H-inf synthesis per agent (the *localization* of the
global problem, arXiv 1504.03268), in parallel on an executor. The next analysis of all agents'
new controllers re-optimizes the supply rates, multipliers and gamma; the loop keeps the best
certified iterate (every gamma is a verified compositional certificate of the whole closed loop).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import scipy.linalg as sla

from drake_coop.errors import DimensionError, DrakeCoopError
from drake_coop.linear.lpv import GridLPV
from drake_coop.linear.statespace import StateSpace
from drake_coop.network.cooperative import CooperativeSystem
from drake_coop.parallel import as_executor
from drake_coop.synthesis.coop_plants import CooperativeGroups, per_agent_uncertainty

__all__ = ["CompositionalSynthesis", "compositional_synthesis", "supply_transform", "localized_plant"]


@dataclass
class CompositionalSynthesis:
    """Result of :func:`compositional_synthesis`.

    Attributes
    ----------
    gamma_nom, gamma_rob : float
        The compositional certificate's level of the closed loop with K_nom, and with K_rob (the
        best certified iterate of the loop, or K_nom if the loop never beat it); ``inf`` when not
        certified.
    K_nom, K_rob : list of StateSpace
        One controller per agent.
    k_rob_source : str
    analysis_nom, analysis_rob : CompositionalResult
    history : list of dict
        Per iteration: the analysis' level, the best so far, the agents' synthesis levels (below one:
        the agent meets its supply rate with room), refused agents, times.
    notion : {"fixed", "scaled"}
    timing : dict
    """

    gamma_nom: float
    gamma_rob: float
    K_nom: list = field(repr=False)
    K_rob: list = field(repr=False)
    k_rob_source: str
    analysis_nom: object = field(repr=False)
    analysis_rob: object = field(repr=False)
    history: list = field(default_factory=list, repr=False)
    notion: str = "scaled"
    timing: dict = field(default_factory=dict)


def supply_transform(S: np.ndarray, n_u: int, eps: float = 1e-9):
    """``(Ru, Ty, G)`` with ``s(u, y) = [u; y]' S [u; y] = |Ru u|^2 - |Ty (y + G u)|^2`` for a
    supply whose output block is negative definite (it is shifted by ``-eps`` times its scale where
    it is only semidefinite, which asks slightly more of the agent) and whose Schur complement is
    positive definite; None when it is not (no system can meet such a supply with positive input
    weight)."""
    S = 0.5 * (S + S.T)
    Suu, Suy, Syy = S[:n_u, :n_u], S[:n_u, n_u:], S[n_u:, n_u:]
    scale = max(1.0, float(np.abs(S).max()))
    lam = np.linalg.eigvalsh(Syy)
    if lam[-1] > -eps * scale:
        Syy = Syy - (lam[-1] + eps * scale) * np.eye(Syy.shape[0])
    G = np.linalg.solve(Syy, Suy.T)           # S_yy^-1 S_yu
    R = Suu - Suy @ G
    R = 0.5 * (R + R.T)
    lr = np.linalg.eigvalsh(R)
    if lr[0] <= 1e-12 * scale:
        return None
    return np.real(sla.sqrtm(R)), np.real(sla.sqrtm(-Syy)), G


def localized_plant(model_sys: StateSpace, unc, lambdas, Q: np.ndarray, gamma: float, *, scaled: bool,
                    n_zeta: int, performance=("w1", "z1"), control=("u", "y")) -> Optional[StateSpace]:
    """The synthesis plant of one agent (module docstring): inputs ``[d_lambda; pt; u]``, outputs
    ``[v_lambda; qt; y]``; an H-inf level below one means the agent meets its supply. None when the
    supply cannot be put in that form."""
    from drake_coop.synthesis.robust import scaled_plant

    w1, z1 = performance
    u, y = control
    if unc is not None:
        G = scaled_plant(model_sys, unc, lambdas, gamma if scaled else 1.0)
        g = np.ones(G.n_outputs)
        g[G.output_slice("v_lambda")] = 1.0 / (gamma if scaled else 1.0)   # the J-factor's v_J (S_gamma undone)
        G = G.scale_outputs(g[:, None])
    else:
        G = model_sys
    zeta = ["zeta"] if n_zeta else []
    up, yp = zeta + [w1], ["z", z1]
    n_w1, n_z, n_z1 = G.input_size(w1), G.output_size("z"), G.output_size(z1)
    # supply on [zeta; w1; z; z1] from Q on [zeta; z; w1] plus the performance terms
    nq = Q.shape[0]
    perm = np.r_[np.arange(n_zeta), np.arange(n_zeta + n_z, nq), np.arange(n_zeta, n_zeta + n_z)]  # -> [zeta, w1, z]
    Qp = Q[np.ix_(perm, perm)]
    n_u = n_zeta + n_w1
    S = np.zeros((n_u + n_z + n_z1,) * 2)
    S[:n_u + n_z, :n_u + n_z] = Qp
    w_pos, z1_pos = np.arange(n_zeta, n_u), np.arange(n_u + n_z, n_u + n_z + n_z1)
    S[w_pos, w_pos] += 1.0 if scaled else gamma**2
    S[z1_pos, z1_pos] -= 1.0 / gamma**2 if scaled else 1.0
    tr = supply_transform(S, n_u)
    if tr is None:
        return None
    Ru, Ty, Gm = tr
    unc_in = ["d_lambda"] if unc is not None else []
    unc_out = ["v_lambda"] if unc is not None else []
    sub = G.subsystem(outputs=unc_out + yp + [y], inputs=unc_in + up + [u])
    iu = sub.input_index(up)
    oy = sub.output_index(yp)
    Rinv = np.linalg.inv(Ru)
    B, D = sub.B.copy(), sub.D.copy()
    B[:, iu] = B[:, iu] @ Rinv
    D[:, iu] = D[:, iu] @ Rinv
    C, D2 = sub.C.copy(), D.copy()
    # y~ = Ty (y_p + G u_p) with u_p = Rinv u~
    C[oy] = Ty @ sub.C[oy]
    D2[oy] = Ty @ D[oy]
    D2[np.ix_(oy, iu)] += Ty @ Gm @ Rinv
    ins = [(g, sub.inputs[g]) for g in unc_in] + [("pt", int(iu.size)), (u, sub.inputs[u])]
    outs = [(g, sub.outputs[g]) for g in unc_out] + [("qt", int(oy.size)), (y, sub.outputs[y])]
    order_in = np.concatenate([sub.input_index(unc_in) if unc_in else np.zeros(0, int), iu, sub.input_index(u)])
    order_out = np.concatenate([sub.output_index(unc_out) if unc_out else np.zeros(0, int), oy, sub.output_index(y)])
    return StateSpace(sub.A, B[:, order_in], C[order_out], D2[np.ix_(order_out, order_in)], inputs=ins, outputs=outs,
                      name=f"localized plant ({model_sys.name})")


def _agent_synthesis(job) -> dict:
    """One agent's localized synthesis (module level, for workers)."""
    from drake_coop.synthesis.hinf import hinf_synthesis

    plant, control, backoff, options = job
    if plant is None:
        return {"ok": False, "reason": "the supply rate cannot be met (its input weight is not positive)"}
    u, y = control
    try:
        syn = hinf_synthesis(plant, u, y, backoff=backoff, options=options, name="K_loc")
    except DrakeCoopError as exc:
        return {"ok": False, "reason": " ".join(str(exc).split())[:200]}
    return {"ok": True, "K": syn.controller, "level": float(syn.gamma)}


def _closed(agents, Ks, control):
    u, y = control
    return [G.lft_lower(K, inputs=u, outputs=y) for G, K in zip(agents, Ks)]


def compositional_synthesis(agents, adjacency, uncertainty, *, K_nom=None, K_start=None,
                            groups: CooperativeGroups = CooperativeGroups(),
                            scaled: bool = True, max_iter: int = 6, patience: int = 2, rel_tol: float = 1e-3,
                            backoff: float = 1e-2, executor=None, options=None, analysis_tol: float = 1e-3,
                            progress=None) -> CompositionalSynthesis:
    """Localized synthesis alternating with the compositional analysis (module docstring).

    Parameters
    ----------
    agents : sequence of StateSpace
        Open-loop agents (LTI) with the uncertainty channel of ``uncertainty`` and the groups of
        ``groups`` (spatial, performance, control).
    adjacency : array_like
    uncertainty : Uncertainty or list of Uncertainty
        Each agent's own uncertainty.
    K_nom : list of StateSpace, optional
        The nominal controllers (e.g. the distributed synthesis' K_nom); default: the H-inf
        synthesis of each agent's nominal spatial plant (as the distributed synthesis does).
    K_start : list of StateSpace, optional
        Another candidate (e.g. the distributed synthesis' K_rob): analysed too, and the loop starts
        from the better certified of it and K_nom (K_rob can be it).
    scaled : bool
        The notion of every gamma: the scaled set of (2.20) (Table 2.4's) or the fixed set.
    max_iter, patience, rel_tol : int, int, float
        Loop iterations (0: no loop, K_rob the better certified of K_nom and K_start), the stall
        limit and the relative improvement that counts.
    backoff : float
        H-inf back-off of every synthesis.
    executor : str or Executor, optional
        Where the per-agent syntheses run (:mod:`drake_coop.parallel`).
    progress : callable, optional
        Called with a one-line message after each iteration.

    Returns
    -------
    CompositionalSynthesis
    """
    from drake_coop.iqc.compositional import compositional_performance
    from drake_coop.iqc.edges import local_uncertainty
    from drake_coop.network.edges import local_models
    from drake_coop.iqc.distributed import kappa as kappa_of
    from drake_coop.synthesis.coop_plants import spatial_plant
    from drake_coop.synthesis.robust import nominal_synthesis

    t0 = time.perf_counter()
    agents = list(agents)
    if any(isinstance(G, GridLPV) for G in agents):
        raise DimensionError("compositional_synthesis: the agents must be LTI (one grid point); for a grid, "
                             "synthesize at each frozen point")
    uncs = per_agent_uncertainty(uncertainty, len(agents))
    u, y = groups.control
    z = groups.spatial[1]
    channel = (uncs[0].d_group, uncs[0].v_group)
    if K_nom is None:   # as the distributed synthesis: H-inf on each agent's G-bar^i (kappa of (2.32) on z)
        kap = kappa_of(np.asarray(adjacency, float), agents[0].output_size(z))
        K_nom = [nominal_synthesis(spatial_plant(G, kap, channel, groups), unc, u=u, y=y, backoff=backoff,
                                   options=options).controller for G, unc in zip(agents, uncs)]
    K_nom = list(K_nom)
    if len(K_nom) != len(agents):
        raise DimensionError(f"compositional_synthesis: {len(K_nom)} controllers for {len(agents)} agents")
    if not (isinstance(max_iter, int) and 0 <= max_iter <= 100):
        raise DimensionError(f"compositional_synthesis: max_iter must be an integer in [0, 100], got {max_iter!r}")

    def analysis(Ks, start=None):
        coop = CooperativeSystem(_closed(agents, Ks, groups.control), adjacency, performance=groups.performance,
                                 spatial=groups.spatial)
        return compositional_performance(coop, uncs, scaled=scaled, options=options, rel_tol=analysis_tol,
                                         start=start)

    open_coop = CooperativeSystem(agents, adjacency, performance=groups.performance, spatial=groups.spatial)
    models = local_models(open_coop, [channel] * len(agents))
    lus = [local_uncertainty(m, unc) for m, unc in zip(models, uncs)]
    ana_nom = analysis(K_nom)
    g_nom = ana_nom.gamma if ana_nom.verified else math.inf
    best = (g_nom, K_nom, ana_nom, "K_nom (the loop never certified below it)")
    cur, Ks = ana_nom, K_nom
    if K_start is not None:
        K_start = list(K_start)
        if len(K_start) != len(agents):
            raise DimensionError(f"compositional_synthesis: {len(K_start)} start controllers for {len(agents)} agents")
        ana_s = analysis(K_start, start=g_nom if math.isfinite(g_nom) else None)
        if ana_s.verified and ana_s.gamma < best[0]:
            best = (ana_s.gamma, K_start, ana_s, "K_start (the loop never certified below it)")
            cur, Ks = ana_s, K_start
    history, stall = [], 0
    ex, owned = as_executor(executor)
    try:
        for k in range(1, max_iter + 1):
            if not cur.verified:
                break
            tk = time.perf_counter()
            jobs = []
            for m, lu, Q, lam in zip(models, lus, cur.supply_rates, cur.certificate.lambdas):
                try:
                    P = localized_plant(m.system, lu, lam, Q, cur.gamma, scaled=scaled, n_zeta=m.n_zeta,
                                        performance=groups.performance, control=groups.control)
                except DrakeCoopError:
                    P = None
                jobs.append((P, groups.control, backoff, options))
            outs = ex.map(_agent_synthesis, jobs)
            new_K = [o["K"] if o["ok"] else K for o, K in zip(outs, Ks)]
            refused = [i + 1 for i, o in enumerate(outs) if not o["ok"]]
            t_syn = time.perf_counter() - tk
            try:
                nxt = analysis(new_K, start=cur.gamma)
            except DrakeCoopError as exc:   # a synthesized loop the analysis cannot certify at all
                history.append({"iteration": k, "gamma_k": math.inf, "gamma": best[0], "refused": refused,
                                "note": " ".join(str(exc).split())[:200]})
                break
            g_k = nxt.gamma if nxt.verified else math.inf
            improved = g_k < best[0] * (1 - rel_tol)
            if g_k < best[0]:
                best = (g_k, new_K, nxt, "compositional loop")
            history.append({"iteration": k, "gamma_k": g_k, "gamma": best[0], "refused": refused,
                            "synthesis_levels": [o.get("level") for o in outs], "synthesis_s": t_syn,
                            "time_s": time.perf_counter() - tk})
            if progress is not None:
                progress(f"compositional loop {k}: gamma {g_k:.4g} (best {best[0]:.4g})")
            stall = 0 if improved else stall + 1
            if stall >= patience or not math.isfinite(g_k):
                break
            cur, Ks = nxt, new_K
    finally:
        if owned:
            ex.close()
    return CompositionalSynthesis(gamma_nom=g_nom, gamma_rob=best[0], K_nom=K_nom, K_rob=best[1], k_rob_source=best[3],
                                  analysis_nom=ana_nom, analysis_rob=best[2], history=history,
                                  notion="scaled" if scaled else "fixed",
                                  timing={"total_s": time.perf_counter() - t0})
