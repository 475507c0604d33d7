"""The Table 2.4 F-16 agents in ``drake-coop nested scale``: large teams of robustly closed F-16s.

Agent ``i`` is the cooperative F-16 agent of Table 2.4 (:func:`drake_coop.plants.f16_cooperative.cooperative_agent`:
the short period at ``h_ft`` and Mach ``f16_mach[i % len(f16_mach)]``, closed by the single-agent
controller of that Mach number, with W_ref and W_p) on the study's graph, with its own cooperative
controller ``K_nom`` synthesized as the distributed synthesis of Table 2.2 does (H-inf on the agent's
G-bar^i with the spatial output scaled by kappa of (2.32)); agents of the same Mach number and row
sum are the same system, so their controller is synthesized once. The uncertainty is Table 2.3's on
each agent's channel ``d <- v`` (slowly varying edge weights and a delay up to ``max_delay`` of the
design, :func:`~drake_coop.plants.f16_cooperative.edge_uncertainty`).

The single-agent controllers (``f16_inner``: the nested single study's K_rob, or K_nom) are computed
once per results folder and kept in its checkpoint as plain data.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

__all__ = ["inner_controllers", "f16_system"]


def inner_controllers(scenario, checkpoint: dict) -> list:
    """The single-agent controller at each Mach number of ``scenario.f16_mach`` (from the checkpoint
    when it holds them; stored there otherwise)."""
    from drake_coop.linear.serialize import system_from_dict, system_to_dict
    from drake_coop.studies.nested.table24 import single_agent_controller
    from drake_coop.studies.registry import default_scenario

    stored = checkpoint.get("f16_inner")
    if stored is not None and len(stored.get("controllers", ())) == len(scenario.f16_mach):
        return [system_from_dict(d) for d in stored["controllers"]]
    sc = replace(default_scenario("nested-table24"), mach=list(scenario.f16_mach), inner=scenario.f16_inner)
    t0 = time.perf_counter()
    Ks, info = single_agent_controller(sc)      # one controller per Mach number
    checkpoint["f16_inner"] = {"controllers": [system_to_dict(k) for k in Ks], "mach": list(scenario.f16_mach),
                               "inner": scenario.f16_inner, "time_s": time.perf_counter() - t0,
                               "gamma_single": info.get("gamma_single")}
    return Ks


def f16_system(scenario, A, inner, executor=None):
    """The closed-loop cooperative system of F-16 agents on adjacency ``A`` and each agent's
    uncertainty; returns ``(system, uncertainties, info)`` with the synthesis time and the number of
    distinct controllers in ``info``."""
    from drake_coop.iqc.distributed import kappa as kappa_of
    from drake_coop.network import CooperativeSystem
    from drake_coop.parallel import as_executor
    from drake_coop.plants.f16 import f16_short_period
    from drake_coop.plants.f16_cooperative import (F16CooperativeDesign, cooperative_agent, edge_uncertainty,
                                                   inner_loop)
    from drake_coop.studies.registry import default_scenario

    h_ft = default_scenario("nested-table24").h_ft
    design = F16CooperativeDesign()
    machs = list(scenario.f16_mach)
    loops = [inner_loop(f16_short_period(h_ft, m), K) for m, K in zip(machs, inner)]
    N = A.shape[0]
    classes = [(i % len(machs), round(float(A[i].sum()), 12)) for i in range(N)]
    unique = sorted(set(classes))
    open_agents = {c: cooperative_agent(loops[c[0]], c[1], design, name=f"F-16 agent (M = {machs[c[0]]:g}, "
                                                                          f"row sum {c[1]:g})") for c in unique}
    unc = edge_uncertainty(design)
    kap = kappa_of(np.asarray(A, float), open_agents[unique[0]].output_size("z"))
    t0 = time.perf_counter()
    ex, owned = as_executor(executor)
    try:
        Ks = dict(zip(unique, ex.map(_synthesize, [(open_agents[c], kap, unc) for c in unique])))
    finally:
        if owned:
            ex.close()
    t_syn = time.perf_counter() - t0
    closed = {c: open_agents[c].lft_lower(Ks[c], inputs="u", outputs="y") for c in unique}
    agents = [closed[c].copy(name=f"agent {i + 1} (M = {machs[c[0]]:g})") for i, c in enumerate(classes)]
    coop = CooperativeSystem(agents, A, performance=("w1", "z1"), spatial=("w", "z"),
                             name=f"F-16 team, N = {N}")
    return coop, [unc] * N, {"synthesis_s": t_syn, "distinct_controllers": len(unique), "kappa_synthesis": kap}


def _synthesize(item):
    """K_nom of one agent class (module level, for workers): H-inf on its G-bar^i."""
    from drake_coop.synthesis.coop_plants import spatial_plant
    from drake_coop.synthesis.robust import nominal_synthesis

    G, kap, unc = item
    return nominal_synthesis(spatial_plant(G, kap, ("d", "v")), unc, backoff=1e-2).controller
