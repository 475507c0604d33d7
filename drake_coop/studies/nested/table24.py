"""Runner of ``drake-coop nested table-2.4`` (dissertation Table 2.4, Figs. 2.14, 2.15).

Per row: the graph, N robustly closed F-16 agents (:mod:`drake_coop.plants.f16_cooperative`), the
distributed synthesis (Table 2.2, :func:`drake_coop.synthesis.distributed_synthesis`) and, where the
dissertation has it, the lumped one (Table 2.1 steps 10-12, :func:`drake_coop.synthesis.lumped_synthesis`);
K_nom and K_rob of each, all gammas from the same IQC analysis. Every (row, method)
entry is checkpointed atomically to ``checkpoint.json`` in the results folder, and a rerun with
``resume`` skips the entries already there (same scenario settings only). The entry's K_nom and
K_rob are stored beside it (``controllers`` of the checkpoint, not in ``results.json``); after the
rows, the ``simulate_rows`` are simulated in Drake (:mod:`drake_coop.studies.nested.flight`,
Figs. 2.10-2.13). Simulation-only settings do not enter the checkpoint key.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from drake_coop.linear.serialize import system_from_dict, system_to_dict
from drake_coop.scenario import scenario_to_dict
from drake_coop.studies.nested.reference import table_row
from drake_coop.studies.nested.table24_batch import distributed_entry, finite_or_inf, run_distributed_batch

__all__ = ["run_table24", "table_graph", "single_agent_controller", "build_agents", "design_of", "loop_of",
           "run_row"]

CHECKPOINT = "checkpoint.json"


def table_graph(kind: str, N: int, row: int | None = None) -> np.ndarray:
    """The 0/1 topology of a Table 2.4 row (``a[i, j] = 1``: an edge from j to i).

    DP ``1 -> 2 -> ... -> N``; DC the path closed by ``N -> 1``; DG (N = 3 only; the figures are
    missing from the text): row 3 ``1 -> 2, 2 -> 3, 3 -> 2``, row 4 ``1 -> 2, 1 -> 3, 2 -> 3``.
    """
    A = np.zeros((N, N))
    if kind == "DP":
        A[np.arange(1, N), np.arange(N - 1)] = 1.0
    elif kind == "DC":
        A[np.arange(1, N), np.arange(N - 1)] = 1.0
        A[0, N - 1] = 1.0
    elif kind == "DG" and N == 3:
        edges = [(0, 1), (1, 2), (2, 1)] if row == 3 else [(0, 1), (0, 2), (1, 2)]
        for j, i in edges:
            A[i, j] = 1.0
    else:
        raise ValueError(f"table_graph: unknown graph {kind!r} with N = {N}")
    return A


def _controllers_json(res) -> dict:
    """K_nom and K_rob of a row, always as lists (one per agent, or the single lumped K)."""
    out = {}
    for k in ("K_nom", "K_rob"):
        Ks = getattr(res, k)
        out[k] = [system_to_dict(K) for K in (Ks if isinstance(Ks, list) else [Ks])]
    return out


def single_agent_controller(scenario) -> tuple[list, dict]:
    """The inner controller (K_rob or K_nom of the single agent) at each Mach of the scenario;
    returns ``(controllers per Mach, info)``."""
    from drake_coop.plants.f16_weights import f16_weighted_lpv, f16_weighted_plant
    from drake_coop.synthesis.robust import analyze, best_of, nominal_synthesis, robust_synthesis
    from drake_coop.studies.nested.single import controller_at, single_agent_uncertainty

    machs = list(scenario.mach)
    plant = f16_weighted_lpv(scenario.h_ft, machs) if len(machs) > 1 else f16_weighted_plant(scenario.h_ft, machs[0])
    unc = single_agent_uncertainty(scenario.single_multipliers)
    t0 = time.perf_counter()
    if scenario.inner == "K_rob":
        start = None
        if scenario.inner_start == "nominal":
            kn = nominal_synthesis(plant, unc, backoff=scenario.backoff)
            start = (kn.controller, analyze(plant, kn.controller, unc)[0])
        res = robust_synthesis(plant, unc, max_iter=scenario.max_iter, patience=scenario.patience,
                               rel_tol=scenario.rel_tol, backoff=scenario.backoff, start=start)
        best = best_of(res, start[1], start[0]) if start is not None else None
        gamma, K = (best.gamma, best.controller) if best is not None else (res.gamma, res.controller)
    else:
        K = nominal_synthesis(plant, unc, backoff=scenario.backoff).controller
        gamma = analyze(plant, K, unc)[0]
    Ks = [controller_at(K, m) if len(machs) > 1 else K for m in machs]
    return Ks, {"controller": scenario.inner, "gamma_single": gamma, "time_s": time.perf_counter() - t0}


def build_agents(scenario, Ks, A) -> list:
    """The N agents (:func:`~drake_coop.plants.f16_cooperative.f16_cooperative_agents`): LTI for
    one Mach number, else GridLPV over ``"M"`` (the single-agent controller of each Mach inside)."""
    from drake_coop.plants.f16_cooperative import f16_cooperative_agents

    return f16_cooperative_agents(Ks, A, h_ft=scenario.h_ft, mach=scenario.mach, design=design_of(scenario))


def design_of(scenario):
    """The F-16 agents' cooperative design of the scenario (:class:`F16CooperativeDesign`)."""
    from drake_coop.plants.f16_cooperative import F16CooperativeDesign

    return F16CooperativeDesign(edge_weight=scenario.edge_weight, max_delay=scenario.max_delay,
                                topology_variation=scenario.topology_variation, rate_bound=scenario.rate_bound,
                                tracking=scenario.tracking)


def loop_of(scenario):
    """The cooperative loop settings of the scenario (:class:`~drake_coop.synthesis.CooperativeLoop`)."""
    from drake_coop.synthesis.cooperative import CooperativeLoop

    return CooperativeLoop(max_iter=scenario.max_iter, patience=scenario.patience, rel_tol=scenario.rel_tol,
                           backoff=scenario.backoff, handoff=scenario.lumped_handoff, hinf_method=scenario.hinf_method)


def _row_setup(scenario, row, method, Ks):
    """``(entry head, agents' build time, A, agents, uncertainty, loop)`` of a (row, method)."""
    from drake_coop.plants.f16_cooperative import edge_uncertainty, edge_weights

    spec = table_row(row)
    A = edge_weights(table_graph(spec.graph, spec.n_agents, row), scenario.edge_weight)
    tb = time.perf_counter()
    agents = build_agents(scenario, Ks, A)
    t_build = time.perf_counter() - tb
    paper = spec.paper(method)
    entry = {"row": row, "graph": spec.graph, "n_agents": spec.n_agents, "method": method, "adjacency": A.tolist(),
             "paper": paper.as_dict() if paper else None}
    return entry, t_build, A, agents, edge_uncertainty(design_of(scenario)), loop_of(scenario)


def run_row(scenario, row, method: str, Ks, executor=None, stored=None, solved=None) -> tuple[dict, dict]:
    """One (row, method) entry of the table; returns ``(entry, raw result)``. ``stored``: controllers
    of entries already computed (``"row/method"`` -> JSON); the compositional method starts from the
    distributed entry's K_nom and K_rob when they are there. ``solved``: the distributed agent results
    of this run so far (in memory, by content: :func:`~drake_coop.synthesis.distributed_synthesis`), so
    that a row's agent problem solved in an earlier row (the directed cycles' agents are the directed
    paths' followers with the same N) is not solved again; ``reused_agents`` of the entry counts them."""
    from drake_coop.synthesis.coop_certificates import implied_bounds
    from drake_coop.synthesis.cooperative import distributed_synthesis, lumped_synthesis

    entry, t_build_agents, A, agents, unc, loop = _row_setup(scenario, row, method, Ks)
    N = entry["n_agents"]
    if method == "lumped":
        res = lumped_synthesis(agents, A, unc, loop=loop)
        entry.update(time_s=res.timing.total_s + t_build_agents, gamma_nom=finite_or_inf(res.gamma_nom),
                     gamma_rob=finite_or_inf(res.gamma_rob), x_size=res.x_size, k_rob_source=res.k_rob_source,
                     gamma_rob_loop=finite_or_inf(res.gamma_rob_loop), build_s=res.timing.build_s + t_build_agents,
                     time_nominal_s=res.timing.nominal_s, time_robust_s=res.timing.robust_s,
                     iterations=[{k: e[k] for k in ("gamma", "gamma_k", "time_s")} for e in res.history],
                     meaning="robust performance level w1 -> z1 of the lumped closed loop over the scaled edge set")
        entry["n_iterations"] = len(res.history) + 1
        entry["time_per_iteration_s"] = entry["time_s"] / entry["n_iterations"]
    elif method == "compositional":
        prev = (stored or {}).get(f"{row}/distributed")
        res = _compositional_row(entry, scenario, agents, A, unc, executor, N, prev)
        entry["time_s"] += t_build_agents
    else:
        res = distributed_synthesis(agents, A, unc, loop=loop, executor=executor, dedupe=scenario.dedupe,
                                    solved=solved)
        t_check = time.perf_counter()
        # K_nom's and K_rob's side by side on the row's workers
        checks = implied_bounds(res, A, lumped_check=N <= scenario.lumped_check_max_agents,
                                executor=getattr(executor, "inner", executor))
        entry, res = distributed_entry(entry, res, checks, t_build_agents, time.perf_counter() - t_check)
    return entry, res


def _compositional_row(entry, scenario, agents, A, unc, executor, N, distributed=None):
    """The compositional method of a row (issue 17): K_nom the distributed synthesis' (recomputed
    the same way when the distributed entry is not at hand), the distributed K_rob a candidate start,
    the localized loop for K_rob (up to ``compositional_loop_max_agents``; above it, the better
    certified of those two), every gamma certified compositionally (scaled set); for small rows the
    lumped IQC level of both closed loops beside them. Fills ``entry``; returns the result."""
    from drake_coop.iqc import robust_performance
    from drake_coop.lmi import SolveOptions
    from drake_coop.synthesis.compositional import compositional_synthesis
    from drake_coop.synthesis.coop_plants import g_hat, lumped_uncertainty

    t0 = time.perf_counter()
    K_nom = K_start = None
    if distributed is not None:
        K_nom = [system_from_dict(d) for d in distributed["K_nom"]]
        K_start = [system_from_dict(d) for d in distributed["K_rob"]]
    loop = N <= scenario.compositional_loop_max_agents
    res = compositional_synthesis(agents, A, unc, K_nom=K_nom, K_start=K_start, scaled=True,
                                  max_iter=scenario.max_iter if loop else 0, patience=scenario.patience,
                                  rel_tol=scenario.rel_tol, backoff=scenario.backoff, executor=executor,
                                  options=SolveOptions(backend="clarabel", fallback=False))
    entry.update(time_s=time.perf_counter() - t0, gamma_nom=finite_or_inf(res.gamma_nom),
                 gamma_rob=finite_or_inf(res.gamma_rob),
                 verified=bool(res.analysis_nom.verified and res.analysis_rob.verified), k_rob_source=res.k_rob_source,
                 decomposition=res.analysis_rob.decomposition, storage_psd=res.analysis_rob.storage_psd,
                 iterations=[{k: v for k, v in h.items() if k != "synthesis_levels"} for h in res.history],
                 n_iterations=len(res.history) + 1, x_size=None,
                 meaning="the compositional certificate (local storages, supply rates, one coupling LMI) of the "
                         "interconnected closed loop, w1 -> z1 of all agents over the scaled edge set")
    entry["time_per_iteration_s"] = entry["time_s"] / entry["n_iterations"]
    if N <= scenario.lumped_check_max_agents:
        lunc = lumped_uncertainty([unc] * N, agents, ("d", "v"))
        fast = SolveOptions(backend="clarabel", fallback=False)
        checks = {}
        for lab, Ks in (("K_nom", res.K_nom), ("K_rob", res.K_rob)):
            H = g_hat(agents, A).lft_lower(_block_diag(Ks), inputs="u", outputs="y")
            checks[lab] = robust_performance(H, lunc, ("w1", "z1"), scaled=True, options=fast, rel_tol=1e-3).gamma
        entry["lumped_check"] = {k.replace("K_", "gamma_"): finite_or_inf(checks[k]) for k in ("K_nom", "K_rob")}
    else:
        entry["lumped_check"] = None
        entry["lumped_check_note"] = (f"not computed: the lumped IQC analysis of N = {N} F-16 agents stops at "
                                      f"lumped_check_max_agents = {scenario.lumped_check_max_agents} (> 10 min at N = 3)")
        # what can be computed: the nominal gain w1 -> z1 (no uncertainty), which every robust level of
        # the same loop, lumped or compositional, is at least
        entry["nominal_gain_sweep"] = {lab: _nominal_peak(g_hat(agents, A).lft_lower(_block_diag(Ks), inputs="u",
                                                                                   outputs="y"))
                                       for lab, Ks in (("gamma_nom", res.K_nom), ("gamma_rob", res.K_rob))}
    return res


def _nominal_peak(H) -> float:
    """The peak of the largest singular value of ``H``'s w1 -> z1 response over a frequency sweep
    (log grid and the damped natural frequencies of its modes): a lower bound of its H-inf norm."""
    from drake_coop.iqc.kyp import frequency_grid
    from drake_coop.linear.norms import sigma_max

    T = H.subsystem(outputs=["z1"], inputs=["w1"])
    return float(np.max(sigma_max(T, frequency_grid(T.A, 20, dense=True))))


def _block_diag(Ks):
    """One controller for the stacked measurements of all agents (agent-major)."""
    from drake_coop.linear.statespace import append

    S = append(*Ks)
    return S.regroup(inputs={"y": S.n_inputs}, outputs={"u": S.n_outputs})


def _scenario_key(scenario) -> str:
    d = scenario_to_dict(scenario)
    # run-only and simulation-only fields: changing them reuses the syntheses
    for k in ("rows", "resume", "workers", "executor", "schedule", "name", "description", "simulate_rows", "t_final",
              "samples", "mach_trajectory", "dead_zone", "delay_period"):
        d.pop(k, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _load_checkpoint(path: Path, key: str) -> dict:
    from drake_coop.report.checkpoint import load_checkpoint

    # a corrupt file is moved aside (and said so on stderr); infinities come back as floats
    return load_checkpoint(path, key)


def _save_checkpoint(path: Path, doc: dict) -> None:
    from drake_coop.report.atomic import atomic_write_text
    from drake_coop.report.jsonable import dumps

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, dumps(doc))


def run_table24(scenario, out_dir="results/nested-table24", source: str = ""):
    """All requested rows (checkpointed), figures 2.14 / 2.15, the table next to the paper's."""
    from drake_coop.parallel import as_executor
    from drake_coop.report import ProgressExecutor, new_figure, progress, say, write_results

    out = Path(out_dir)
    ck_path = out / CHECKPOINT
    key = _scenario_key(scenario)
    ck = _load_checkpoint(ck_path, key) if scenario.resume else {}
    ck.setdefault("key", key)
    ck.setdefault("entries", {})
    ck.setdefault("controllers", {})
    if "single" in ck:
        Ks = [system_from_dict(k) for k in ck["single"]["controllers"]]
        single = ck["single"]["info"]
    else:
        Ks, single = single_agent_controller(scenario)
        ck["single"] = {"controllers": [system_to_dict(K) for K in Ks], "info": single}
        _save_checkpoint(ck_path, ck)
    executor, owned = as_executor(scenario.executor)  # workers: N (deprecated) is executor process:N
    solved = {}  # the distributed agent results of this run, by content (run_row)
    try:
        pending = [r for r in scenario.rows if f"{r}/distributed" not in ck["entries"]]
        if scenario.schedule == "batch" and pending:
            say(f"table 2.4: the distributed rows {pending} as one batch")
            batched, ck["batch"] = run_distributed_batch([_row_setup(scenario, r, "distributed", Ks) for r in pending],
                                                         scenario, ProgressExecutor(executor, "agents"), solved)
            for row, (entry, raw) in batched.items():  # checkpointed at once: the batch is the long part
                ck["entries"][f"{row}/distributed"] = entry
                ck["controllers"][f"{row}/distributed"] = _controllers_json(raw)
            _save_checkpoint(ck_path, ck)
        for row in progress(scenario.rows, "table 2.4 rows"):
            for method in scenario.methods(row):
                tag = f"{row}/{method}"
                if tag in ck["entries"]:
                    continue
                say(f"table 2.4: row {row}, {method}")
                entry, raw = run_row(scenario, row, method, Ks, ProgressExecutor(executor, f"row {row} agents"),
                                     stored=ck["controllers"], solved=solved)
                ck["entries"][tag] = entry
                ck["controllers"][tag] = _controllers_json(raw)
                _save_checkpoint(ck_path, ck)
    finally:
        if owned:
            executor.close()
    rows = [ck["entries"][f"{r}/{m}"] for r in scenario.rows for m in scenario.methods(r)]
    figures = _figures(rows, new_figure)
    from drake_coop.studies.nested.flight import simulate_table_rows, summary_line

    sims, sim_figures, sim_notes = simulate_table_rows(scenario, ck["entries"], ck["controllers"], Ks, new_figure)
    figures.update(sim_figures)
    results = {"study": scenario.study, "scenario": scenario_to_dict(scenario), "scenario_source": source,
               "single_agent": single, "rows": rows, "simulations": sims, "batch": ck.get("batch"),
               "notes": ["every gamma: robust performance level w1 -> z1 of the interconnected closed loop over the "
                         "scaled edge-uncertainty set (the nested-single notion); the paper's numbers are of its own, "
                         "unstated weights and graphs, so compare trends, not values",
                         "distributed gamma = max_i of per-agent mixed-level certificates (supply |w1|^2 - |z1|^2/g^2 "
                         "+ |w|^2 - kappa^2 |z|^2); certificate_check: their assembly verified on the lumped LMI, and "
                         "for N <= 3 the lumped IQC number of the same closed loop (<= the distributed bound)",
                         "edge weights 0.25 with the leader taking the rest of each row (unit weights give kappa "
                         "||H_zw|| >= 1: no decentralized certificate exists)",
                         "time_s: wall time of the row's synthesis on this machine (2 cores), build_s its model "
                         "building; time_per_iteration_s = time_s / n_iterations (the nominal synthesis counted as "
                         "one; distributed: the agent loop with most iterations) is the dissertation's own measure, "
                         "'the average of elapsed CPU times for each iteration of the algorithm' (2.4); agent "
                         "problems solved in an earlier row of the run are reused (reused_agents), not timed again; "
                         "with schedule: batch every distributed row's agents and checks were solved in two maps "
                         "over all rows (batch: their wall times), and a row's time_s is its assembly alone",
                         "simulations: Drake runs (drake_coop.systems.nested_flight) of K_nom and K_rob with the "
                         "delays (2.56) on the edges, the plants following mach_trajectory, the leader's unit step "
                         "to every agent; step metrics against r0 = 1 (2 % band)"] + sim_notes}
    g1 = single["gamma_single"]   # NaN is null in a checkpoint
    g1 = f"{g1:.4g}" if isinstance(g1, (int, float)) else str(g1)
    summary = {"inner controller": f"{single['controller']} (single-agent gamma {g1})"}
    for e in rows:
        p = e["paper"]
        ptxt = (f"paper {p['gamma_nom']:.3g} / {p['gamma_rob']:.3g}, {p['time_s']:.0f} s, X {p['x_size']}"
                if p else "paper: -")
        chk = e.get("certificate_check", {}).get("K_rob", {})
        extra = f", kappa {e['kappa']:.3g}, certificate {'verified' if chk.get('verified') else 'NOT verified'}" \
            if e["method"] == "distributed" else ""
        summary[f"row {e['row']} {e['graph']} N={e['n_agents']} {e['method']}"] = (
            f"gamma_nom {e['gamma_nom']:.4g} / gamma_rob {e['gamma_rob']:.4g}, "
            + ("agents solved in the batch" if e.get("batch") else
               f"{e['time_s']:.1f} s ({e.get('time_per_iteration_s', float('nan')):.1f} s per iteration)")
            + f", X {e['x_size']}"
            f"{extra} | {ptxt}")
    for sim in sims:
        summary[f"simulation row {sim['row']} {sim['method']} ({sim['figure'] or '-'})"] = summary_line(sim)
    return write_results(out, results, figures, summary, title=f"nested table-2.4: {scenario.name}",
                         description=scenario.description)


def _figures(rows, new_figure):
    from drake_coop.report import tidy_log_axis

    marks = {"DP": "o", "DG": "s", "DC": "^"}
    fig_t = new_figure(7.0, 4.5)
    ax = fig_t.add_subplot(111)
    styles = {"distributed": ("k", "-"), "lumped": ("r", "--"), "compositional": ("tab:blue", "-.")}
    for meth, (color, ls) in styles.items():
        for g, mk in marks.items():
            pts = sorted((e["n_agents"], e["time_s"]) for e in rows if e["method"] == meth and e["graph"] == g)
            if pts:
                ax.plot(*zip(*pts), mk + ls, color=color, label=f"{meth} {g}")
        pp = sorted((e["n_agents"], e["paper"]["time_s"]) for e in rows if e["method"] == meth and e["paper"])
        if pp:
            ax.plot(*zip(*pp), "*", color=color, alpha=0.4, ms=10, label=f"{meth}, dissertation (MATLAB)")
    ax.set_xlabel("number of vehicles N")
    ax.set_ylabel("elapsed time [s]")
    ax.set_yscale("log")
    tidy_log_axis(ax.yaxis)  # plain 1-2-5 labels; minor labels of a short log axis collide
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Fig. 2.14 analogue: time to find the robust controllers")
    fig_g = new_figure(7.0, 4.5)
    ax2 = fig_g.add_subplot(111)
    for meth, (color, ls) in styles.items():
        for g, mk in marks.items():
            pts = sorted((e["n_agents"], e["gamma_rob"]) for e in rows
                         if e["method"] == meth and e["graph"] == g and math.isfinite(e["gamma_rob"]))
            if pts:
                ax2.plot(*zip(*pts), mk + ls, color=color, label=f"{meth} {g}")
    ax2.set_xlabel("number of vehicles N")
    ax2.set_ylabel(r"$\gamma_{rob}$")
    ax2.set_xscale("log")
    tidy_log_axis(ax2.xaxis)
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=7)
    ax2.set_title(r"Fig. 2.15 analogue: $\gamma_{rob}$ vs N and topology")
    return {"elapsed_time": fig_t, "gamma_rob": fig_g}
