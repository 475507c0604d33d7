"""Study: distributed edge-weight synthesis of chapter 4.4 (six agents (4.46) from (4.47)).

:func:`run_distributed_study` synthesizes Upsilon by Algorithm 4 from ``Upsilon0`` (4.47), reports
the three numbers of :mod:`drake_coop.edges.distributed_certify` before and after (Theorem 4.3.2
gamma ``bound``, the distributed certificate of the lumped norm ``sound_bound``, the true lumped
norm), draws the graph of Fig. 4.3 and the convergence of the iterates, and with ``runs > 0``
repeats the synthesis from random fully populated row-normalized adjacencies (seeded numpy
Generator), the runs going through :mod:`drake_coop.parallel` and checkpointed one by one to the
results folder's ``checkpoint.json`` (a rerun with ``resume`` takes them from there).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from drake_coop.edges.distributed import synthesize_distributed
from drake_coop.edges.distributed_certify import certify_distributed
from drake_coop.edges.distributed_model import cooperative_blocks
from drake_coop.linear.norms import hinf_norm
from drake_coop.network import CooperativeSystem
from drake_coop.parallel import as_executor
from drake_coop.plants.chapter4 import chapter4_agent, chapter4_initial_adjacency
from drake_coop.scenario import scenario_to_dict

__all__ = ["run_distributed_study", "random_row_normalized", "simulate_disturbances", "DISSERTATION_UPSILON_FINAL"]

#: (4.48), the dissertation's synthesized adjacency, as printed
DISSERTATION_UPSILON_FINAL = np.array([
    [0, 0.9167, 0.0431, 0.0121, 0.0124, 0.0158],
    [0.0117, 0, 0.0091, 0.0404, 0.0129, 0.9259],
    [0.0213, 0.0935, 0, 0.0419, 0.8313, 0.0121],
    [0.1156, 0.0386, 0.2211, 0, 0.6191, 0.0056],
    [0.0056, 0.0138, 0.5910, 0.3791, 0, 0.0106],
    [0.8617, 0.0732, 0.0000, 0.0553, 0.0097, 0],
])


def random_row_normalized(rng: np.random.Generator, N: int) -> np.ndarray:
    """Fully populated, zero diagonal, weights uniform in (0, 1), each row divided by its sum."""
    U = rng.uniform(0.0, 1.0, (N, N))
    np.fill_diagonal(U, 0.0)
    return U / U.sum(axis=1, keepdims=True)


def _system(N: int, U) -> CooperativeSystem:
    return CooperativeSystem([chapter4_agent(f"agent {i + 1}") for i in range(N)], U)


def _run_item(item) -> dict:
    U0, sc = item
    r = synthesize_distributed(_system(U0.shape[0], U0), objective=sc["objective"], keep_row_sums=sc["keep_row_sums"],
                               max_loop1=sc["max_loop1"], max_loop2=sc["max_loop2"], tol=sc["tol"])
    return {"time_s": r.time_s, "bound_initial": r.bound_initial, "bound_final": r.bound_final,
            "sound_bound_initial": r.sound_bound_initial, "sound_bound_final": r.sound_bound_final,
            "true_norm_initial": r.true_norm_initial, "true_norm_final": r.true_norm_final,
            "iterations": len(r.iterations), "converged": r.converged}


#: scenario fields the random runs do not depend on (outside their checkpoint key); the starts are
#: a seeded stream, so a larger ``runs`` reuses the runs already done
_RUN_ONLY = ("runs", "executor", "resume", "name", "description", "disturbances")


def _runs(sc, starts, ex, out: Path) -> tuple[list, int]:
    """The random runs, each checkpointed to ``checkpoint.json`` as it finishes; with ``resume``
    the runs already there are taken. Returns ``(rows in run order, how many were resumed)``."""
    from drake_coop.report import ProgressExecutor
    from drake_coop.report.checkpoint import CHECKPOINT_FILE, checkpoint_key, load_checkpoint, save_checkpoint

    ck_path = out / CHECKPOINT_FILE
    key = checkpoint_key(scenario_to_dict(sc), drop=_RUN_ONLY)
    done = (load_checkpoint(ck_path, key).get("runs") or {}) if sc.resume else {}
    todo = [k for k in range(len(starts)) if str(k) not in done]
    params = {k: getattr(sc, k) for k in ("objective", "keep_row_sums", "max_loop1", "max_loop2", "tol")}

    def record(j, row):
        done[str(todo[j])] = row
        save_checkpoint(ck_path, {"key": key, "runs": done})

    runs = ProgressExecutor(ex, "random runs", describe=lambda j, item: f"run {todo[j] + 1}")
    runs.map(_run_item, [(starts[k], params) for k in todo], on_result=record)
    return [done[str(k)] for k in range(len(starts))], len(starts) - len(todo)


def _runs_summary(rows) -> dict:
    t = np.array([r["time_s"] for r in rows])
    db = np.array([r["bound_initial"] - r["bound_final"] for r in rows])
    dt = np.array([r["true_norm_initial"] - r["true_norm_final"] for r in rows])
    ds = np.array([r["sound_bound_initial"] - r["sound_bound_final"] for r in rows])
    return {"count": len(rows), "mean_time_s": float(t.mean()), "std_time_s": float(t.std(ddof=1)) if t.size > 1 else 0.0,
            "mean_improvement": float(db.mean()), "std_improvement": float(db.std(ddof=1)) if db.size > 1 else 0.0,
            "mean_sound_improvement": float(ds.mean()), "mean_true_improvement": float(dt.mean()),
            "std_true_improvement": float(dt.std(ddof=1)) if dt.size > 1 else 0.0,
            "true_norm_improved": int(np.sum(dt > 0)), "runs": rows}


def graph_figure(U0, U1):
    """Fig. 4.3: nodes on a circle, edge j -> i drawn with width proportional to its weight
    (relative to the largest weight of its matrix); black: initial, red: synthesized."""
    from matplotlib.patches import FancyArrowPatch

    from drake_coop.report import new_figure

    N = U0.shape[0]
    ang = np.pi / 2 - 2 * np.pi * np.arange(N) / N
    pos = np.c_[np.cos(ang), np.sin(ang)]
    fig = new_figure(6.0, 6.0)
    ax = fig.add_subplot(1, 1, 1)
    for U, color, rad, label in ((U0, "black", 0.12, "initial"), (U1, "red", 0.22, "synthesized")):
        top = float(np.max(U)) or 1.0
        for i, j in np.argwhere(U > 0):
            w = U[i, j] / top
            if w < 1e-3:
                continue
            ax.add_patch(FancyArrowPatch(pos[j], pos[i], connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                                         mutation_scale=8 + 6 * w, lw=0.3 + 4.0 * w, color=color, alpha=0.75,
                                         shrinkA=14, shrinkB=14))
        ax.plot([], [], color=color, lw=2, label=f"{label} (width ~ weight / max)")
    ax.scatter(pos[:, 0], pos[:, 1], s=500, c="white", edgecolors="k", zorder=3)
    for k, (x, y) in enumerate(pos):
        ax.text(x, y, str(k + 1), ha="center", va="center", zorder=4)
    ax.set_aspect("equal")
    ax.set_xlim(-1.4, 1.4)
    ax.set_ylim(-1.4, 1.4)
    ax.axis("off")
    ax.legend(loc="lower center", fontsize=8, frameon=False, bbox_to_anchor=(0.5, -0.05))
    ax.set_title("Edge weights: initial (black) vs synthesized (red)")
    return fig


def convergence_figure(res):
    from drake_coop.report import new_figure

    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    g = [it["gamma"] for it in res.iterations]
    ax.plot(range(len(g)), g, "-", color="0.6", lw=1)
    for phase, mk in (("phase 1", "s"), ("loop 2", "."), ("loop 1", "o")):
        idx = [k for k, it in enumerate(res.iterations) if it["phase"] == phase]
        ax.plot(idx, [g[k] for k in idx], mk, ls="none", label=f"{phase} iterate (certified level)")
    ax.axhline(res.true_norm_initial, color="k", ls="--", lw=1, label="true lumped norm, initial")
    ax.axhline(res.true_norm_final, color="r", ls="--", lw=1, label="true lumped norm, synthesized")
    ax.set_xlabel("iterate")
    ax.set_ylabel("gamma")
    ax.legend(fontsize=8)
    ax.set_title(f"Algorithm 4 ({res.objective} objective)")
    return fig


def simulate_disturbances(coop: CooperativeSystem, disturbances) -> dict:
    """Fig. 4.5: Drake run of the cooperative Diagram with the pulses of ``disturbances``
    (:class:`~drake_coop.studies.edges.Disturbances`) injected into every ``w1[i]``.

    Returns ``t``, ``w1`` and ``z1`` (N x samples) and per-agent metrics: ``energy_ratio``
    ``||z1||_2 / ||w1||_2`` of the whole run (a lower bound of the lumped H-inf norm, checked by
    the caller against it), the residual energy of ``z1`` after the last pulse, and the 2 %
    settling time after the last pulse (inf if not settled in the run).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial
    from scipy.integrate import trapezoid

    from drake_coop.systems import MakeCooperativeDiagram

    dist = disturbances
    N = len(coop.agents)
    times = dist.times(N)
    builder = DiagramBuilder()
    diagram = builder.AddSystem(MakeCooperativeDiagram(coop))
    logs = []
    for i, (t1, t2) in enumerate(times, start=1):
        knots = np.array([0.0, t1, t1 + dist.width, t2, t2 + dist.width, dist.t_final + 1.0])
        values = np.array([[0.0, -dist.amplitude, 0.0, dist.amplitude, 0.0, 0.0]])
        src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(knots, values)))
        builder.Connect(src.get_output_port(), diagram.GetInputPort(f"w1[{i}]"))
        logs.append(LogVectorOutput(diagram.GetOutputPort(f"z1[{i}]"), builder,
                                    publish_period=dist.t_final / (dist.samples - 1)))
    sim = Simulator(builder.Build())
    # the pulses are discontinuous: bounded steps so that no edge is stepped over
    sim.get_mutable_integrator().set_maximum_step_size(dist.width / 20)
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    sim.AdvanceTo(dist.t_final)
    ctx = sim.get_context()
    t = logs[0].FindLog(ctx).sample_times()
    z1 = np.vstack([lg.FindLog(ctx).data()[0] for lg in logs])
    w1 = np.zeros_like(z1)
    for i, (t1, t2) in enumerate(times):
        w1[i, (t >= t1) & (t < t1 + dist.width)] = -dist.amplitude
        w1[i, (t >= t2) & (t < t2 + dist.width)] = dist.amplitude
    t_end = times[-1][1] + dist.width
    after = t >= t_end
    peak = float(np.abs(z1).max())
    outside = np.any(np.abs(z1) > 0.02 * peak, axis=0) & after
    settle = (float(t[np.nonzero(outside)[0][-1]] - t_end) if outside.any() else 0.0)
    if outside.any() and np.nonzero(outside)[0][-1] == t.size - 1:
        settle = math.inf
    # the pulse energy is exact (piecewise constant); z1's by the trapezoid rule on the samples
    w_energy = 2 * N * dist.amplitude**2 * dist.width
    return {"t": t, "w1": w1, "z1": z1, "pulse_times": times, "peak": peak,
            "energy_ratio": math.sqrt(float(trapezoid(np.sum(z1**2, axis=0), t)) / w_energy),
            "residual_energy": float(trapezoid(np.sum(z1[:, after]**2, axis=0), t[after])),
            "settling_time_after_last_pulse_s": settle}


def disturbance_figure(sim0: dict, sim1: dict):
    """Fig. 4.5: z1 of every agent, initial Upsilon (dashed red) vs synthesized (solid black)."""
    from drake_coop.report import new_figure

    N = sim0["z1"].shape[0]
    fig = new_figure(8.0, 1.4 * N + 1.0)
    for i in range(N):
        ax = fig.add_subplot(N, 1, i + 1)
        ax.plot(sim0["t"], sim0["z1"][i], "r--", lw=1, label="initial Upsilon0")
        ax.plot(sim1["t"], sim1["z1"][i], "k-", lw=1, label="synthesized")
        ax.fill_between(sim0["t"], 0, 0.1 * sim0["w1"][i], step="post", color="0.85", label="w1 / 10")
        ax.set_ylabel(f"z1[{i + 1}]")
        ax.grid(True, alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, ncol=3, loc="upper right")
    ax.set_xlabel("t [s]")
    fig.suptitle("Disturbance injection at every node (Fig. 4.5)")
    return fig


def runs_figure(summary: dict):
    from drake_coop.report import new_figure

    rows = summary["runs"]
    fig = new_figure(8.0, 3.4)
    ax = fig.add_subplot(1, 2, 1)
    ax.hist([r["time_s"] for r in rows], bins=15, color="0.4")
    ax.set_xlabel("synthesis time [s]")
    ax.set_ylabel("runs")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot([r["true_norm_initial"] for r in rows], [r["true_norm_final"] for r in rows], "k.")
    lo = min(r["true_norm_final"] for r in rows)
    hi = max(r["true_norm_initial"] for r in rows)
    ax2.plot([lo, hi], [lo, hi], "r:", lw=1)
    ax2.set_xlabel("true lumped norm, initial")
    ax2.set_ylabel("true lumped norm, synthesized")
    fig.suptitle(f"{len(rows)} random row-normalized starts")
    return fig


def run_distributed_study(scenario, out_dir="results/edges-distributed", source: str = ""):
    """Run ``drake-coop edges distributed`` (scenario: :class:`~drake_coop.studies.edges.
    EdgesDistributedScenario`) and write the results folder (results.json, graph.png,
    convergence.png, disturbances.png, runs.png with ``runs``, index.html)."""
    from drake_coop.report import write_results

    sc = scenario
    t0 = time.perf_counter()
    rng = np.random.default_rng(sc.seed)
    U0 = chapter4_initial_adjacency() if sc.n_agents == 6 else random_row_normalized(rng, sc.n_agents)
    coop = _system(sc.n_agents, U0)
    ex, owned = as_executor(sc.executor)
    try:
        res = synthesize_distributed(coop, objective=sc.objective, keep_row_sums=sc.keep_row_sums,
                                     max_loop1=sc.max_loop1, max_loop2=sc.max_loop2, tol=sc.tol, executor=ex)
        results = res.to_dict()
        if sc.n_agents == 6:
            blocks = cooperative_blocks(coop)
            Ud = DISSERTATION_UPSILON_FINAL
            results["dissertation"] = {
                "gamma_initial": 2.05, "gamma_final": 1.58, "mean_time_s": 53.1028, "std_time_s": 12.6443,
                "upsilon_final": Ud.tolist(),
                "upsilon_final_true_norm": hinf_norm(coop.with_adjacency(Ud).performance_map()),
                "upsilon_final_sound_bound": certify_distributed(blocks, Ud).gamma,
                "upsilon_final_bound": certify_distributed(blocks, Ud, channel="theorem").gamma,
            }
        if sc.keep_row_sums and np.allclose(U0.sum(axis=1), 1.0, atol=1e-3):  # (4.47): to its 4 digits
            results["consensus_lower_bound"] = float(np.abs(_dc_gain(coop)))
        if sc.runs > 0:
            starts = [random_row_normalized(rng, sc.n_agents) for _ in range(sc.runs)]
            rows, resumed = _runs(sc, starts, ex, Path(out_dir))
            results["runs"] = _runs_summary(rows)
            results["runs"]["resumed"] = resumed
    finally:
        if owned:
            ex.close()
    sim0 = simulate_disturbances(coop, sc.disturbances)
    sim1 = simulate_disturbances(coop.with_adjacency(res.upsilon), sc.disturbances)
    for label, sim, norm in (("initial", sim0, res.true_norm_initial), ("final", sim1, res.true_norm_final)):
        if sim["energy_ratio"] > norm * (1 + 1e-3):  # pragma: no cover - a simulated gain above the norm is a bug
            raise AssertionError(f"simulated L2 gain {sim['energy_ratio']:.4f} of the {label} Upsilon exceeds "
                                 f"its H-inf norm {norm:.4f}")
    results["time_domain"] = {
        "t": sim0["t"], "pulse_times": sim0["pulse_times"], "z1_initial": sim0["z1"], "z1_final": sim1["z1"],
        **{f"{k}_{lab}": sim[k] for lab, sim in (("initial", sim0), ("final", sim1))
           for k in ("peak", "energy_ratio", "residual_energy", "settling_time_after_last_pulse_s")}}
    results["study"] = sc.study
    results["scenario"] = scenario_to_dict(sc)
    results["scenario_source"] = source
    results["wall_time_s"] = time.perf_counter() - t0
    summary = {"bound (Thm 4.3.2) initial -> final": f"{res.bound_initial:.4f} -> {res.bound_final:.4f}",
               "sound bound initial -> final": f"{res.sound_bound_initial:.4f} -> {res.sound_bound_final:.4f}",
               "true lumped norm initial -> final": f"{res.true_norm_initial:.4f} -> {res.true_norm_final:.4f}",
               "dissertation gamma": "2.05 -> 1.58", "time_s": round(res.time_s, 3),
               "disturbance run: residual energy initial -> final":
                   f"{sim0['residual_energy']:.4g} -> {sim1['residual_energy']:.4g}"}
    figures = {"graph": graph_figure(res.upsilon_initial, res.upsilon), "convergence": convergence_figure(res),
               "disturbances": disturbance_figure(sim0, sim1)}
    if "runs" in results:
        r = results["runs"]
        summary["runs"] = (f"{r['count']} runs: time {r['mean_time_s']:.2f} +- {r['std_time_s']:.2f} s "
                           f"(dissertation 53.1 +- 12.6 s), bound improvement {r['mean_improvement']:.4f}, "
                           f"true-norm improvement {r['mean_true_improvement']:.4f}")
        figures["runs"] = runs_figure(r)
    desc = ("Algorithm 4 (distributed nominal edge-weight synthesis, synthetic agent cG). 'bound' is "
            "Theorem 4.3.2's gamma, which bounds max(||H||, ||Upsilon||_2) (cG's own channel included); "
            "'sound bound' is the distributed certificate of the lumped norm ||F_L(G, Upsilon)||_inf; "
            "'true' is that norm by the Hamiltonian method. For row-stochastic Upsilon the consensus mode "
            "gives ||H|| >= |G_c(0)| (consensus_lower_bound), so the dissertation's 2.05 -> 1.58 cannot be "
            "lumped norms.")
    return write_results(out_dir, results, figures, summary, title="Distributed edge-weight synthesis (ch. 4)",
                         description=desc)


def _dc_gain(coop: CooperativeSystem) -> float:
    """``||G_c(0)||`` of the consensus mode. For identical agents and row-stochastic Upsilon the
    vector of ones is an eigenvector with eigenvalue 1: ``w1 = 1 (x) u`` gives ``z1 = 1 (x) G_c u``
    with ``G_c`` the agent closed by ``w = z``, so ``||F_L(G, Upsilon)||_inf >= ||G_c(0)||``
    whatever the row-stochastic Upsilon (for agent (4.46): 4)."""
    agent = coop.agents[0]
    n_z = agent.inputs["w"]
    Gc = agent.lft_lower(np.eye(n_z), inputs="w", outputs="z")["z1", "w1"]
    return float(np.linalg.norm(Gc.D - Gc.C @ np.linalg.solve(Gc.A, Gc.B), 2))
