"""Runners of the chapter-3 edge-weight studies: nominal (Fig. 3.6), robust (Figs. 3.7, 3.9),
flight envelope (Fig. 3.10). Each writes a results folder (results.json, PNG figures, index.html).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from drake_coop.linear import hinf_norm
from drake_coop.scenario import scenario_to_dict

__all__ = ["run_nominal", "run_robust", "run_envelope", "robust_agents", "uncertainty_of",
           "simulate_switched_uncertainty"]

_REF_NOMINAL = {"a0": 0.3, "gamma0": 1.0874, "a_final": 0.491, "gamma_final": 0.832,
                "source": "dissertation 3.3.1, Fig. 3.6, (3.61)"}
_REF_ROBUST = {"lambda_opt": [17.029, 42.073], "gamma_final": 0.812, "a_final": 0.4816,
               "source": "dissertation 3.3.2, Fig. 3.7"}


def _true_gamma(coop, a, param):
    return hinf_norm(coop.with_adjacency(param.at([a])).lumped()["z1", "w1"])


def run_nominal(scenario, out_dir="results/edges-nominal", source: str = ""):
    """Algorithm 1 on A(a) of (3.59), with the true-norm sweep and an independent fine sweep."""
    from scipy.optimize import minimize_scalar

    from drake_coop.edges import synthesize_nominal
    from drake_coop.plants import chapter3_adjacency, chapter3_system
    from drake_coop.report import new_figure, write_results

    fc = scenario.flight_condition
    coop = chapter3_system(scenario.a0, h=fc.h_ft, M=fc.mach)
    param = chapter3_adjacency()
    t0 = time.perf_counter()
    res = synthesize_nominal(coop, param, [scenario.a0], max_iter=scenario.max_iter, tol=scenario.tol,
                             proximal=scenario.proximal)
    synth_s = time.perf_counter() - t0
    grid = np.linspace(0.0, 1.0, scenario.sweep_points)
    sweep = np.array([_true_gamma(coop, a, param) for a in grid])
    fine = np.linspace(0.0, 1.0, scenario.check_points)
    fine_g = np.array([_true_gamma(coop, a, param) for a in fine])
    k = int(np.argmin(fine_g))
    ref = minimize_scalar(lambda a: _true_gamma(coop, a, param),
                          bounds=(fine[max(k - 1, 0)], fine[min(k + 1, fine.size - 1)]), method="bounded",
                          options={"xatol": 1e-9})
    a_fin = float(res.theta[0])
    iters = [{"a": it["theta"][0], "gamma": it["gamma"], "bmi_max_eig": it["bmi_max_eig"]} for it in res.iterations]
    results = {
        "study": scenario.study, "scenario": scenario_to_dict(scenario), "scenario_source": source,
        "a_initial": scenario.a0, "gamma_initial": res.gamma_initial, "a_final": a_fin, "gamma_final": res.gamma,
        "true_norm_initial": res.true_norm_initial, "true_norm_final": res.true_norm,
        "iterations": iters, "converged": res.converged,
        "sweep": {"a": grid, "gamma": sweep},
        "sweep_minimum": {"a": float(ref.x), "gamma": float(ref.fun), "points": int(fine.size)},
        "gap_to_sweep_minimum": {"a": a_fin - float(ref.x), "gamma_rel": res.gamma / float(ref.fun) - 1.0},
        "time_s": synth_s, "solve_s": res.solve_s, "build_s": res.build_s, "backend": res.backend,
        "reference": _REF_NOMINAL,
    }
    fig = new_figure()
    ax = fig.add_subplot(111)
    ax.plot(grid, sweep, "r-", label=r"true $\|H(a)\|_\infty$ (Hamiltonian)")
    ax.plot([it["a"] for it in iters], [it["gamma"] for it in iters], "gs", ms=5, label="sLMI iterates")
    ax.plot([scenario.a0], [res.gamma_initial], "mD", ms=8, label=r"start $\gamma^0$")
    ax.plot([a_fin], [res.gamma], "rD", ms=8, label="final")
    ax.plot([_REF_NOMINAL["a_final"]], [_REF_NOMINAL["gamma_final"]], "kx", ms=8, label="dissertation final")
    ax.set_xlabel("a")
    ax.set_ylabel(r"$\gamma$")
    ax.grid(True, alpha=0.3)
    ax.legend()
    summary = {"a_initial": scenario.a0, "gamma_initial": res.gamma_initial, "a_final": a_fin,
               "gamma_final (certified)": res.gamma, "true norm at a_final": res.true_norm,
               "sweep minimum a": float(ref.x), "sweep minimum gamma": float(ref.fun),
               "iterations": len(iters) - 1, "time [s]": synth_s,
               "dissertation": "gamma0 1.0874 -> 0.832 at a = 0.491"}
    return write_results(Path(out_dir), results, {"gamma_vs_a": fig}, summary, title=f"edges nominal: {scenario.name}",
                         description=scenario.description)


def uncertainty_of(spec):
    from drake_coop.iqc import NormBound, Sector, Uncertainty, ZamesFalb

    make = {"norm_bound": NormBound, "sector": Sector, "zames_falb": ZamesFalb}
    return Uncertainty(("d", "v"), [make[m]() for m in spec.multipliers])


def robust_agents(spec, h=1000.0, M=0.35):
    """Chapter-3 agents with the uncertainty channel: ``d`` enters where w1 does, ``v = w``."""
    from drake_coop.network import add_uncertainty_channel
    from drake_coop.plants import chapter3_agents

    return [add_uncertainty_channel(G, Bd=spec.d_gain * G.B[:, G.input_slice("w1")]) for G in chapter3_agents(h, M)]


def simulate_switched_uncertainty(agents, adjacency, td):
    """Drake run of the uncertain cooperative system: unit step on w1[step_agent], and
    ``d_i = delta(t) v_i`` switched on over [t_set, t_set + zeta) (3.64). Returns t, z1 (N x K)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from drake_coop.systems import MakeCooperativeDiagram
    from drake_coop.systems.gains import SwitchedGain

    N = len(agents)
    builder = DiagramBuilder()
    coop = builder.AddSystem(MakeCooperativeDiagram(agents, adjacency))
    logs = []
    for i in range(1, N + 1):
        g = builder.AddSystem(SwitchedGain(1, td.t_set, td.t_set + td.zeta))
        builder.Connect(coop.GetOutputPort(f"v[{i}]"), g.get_input_port())
        builder.Connect(g.get_output_port(), coop.GetInputPort(f"d[{i}]"))
        src = builder.AddSystem(ConstantVectorSource([1.0 if i == td.step_agent else 0.0]))
        builder.Connect(src.get_output_port(), coop.GetInputPort(f"w1[{i}]"))
        logs.append(LogVectorOutput(coop.GetOutputPort(f"z1[{i}]"), builder, publish_period=td.t_final / (td.samples - 1)))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    sim.AdvanceTo(td.t_final)
    ctx = sim.get_context()
    t = logs[0].FindLog(ctx).sample_times()
    z1 = np.vstack([lg.FindLog(ctx).data()[0] for lg in logs])
    return t, z1


def run_robust(scenario, out_dir="results/edges-robust", source: str = ""):
    """Algorithm 2 with sweeps (lambda = [1, 0] and optimized) and the Drake comparison of Fig. 3.9."""
    from drake_coop.edges import robust_gamma_fixed_lambda, synthesize_robust
    from drake_coop.errors import InfeasibleError
    from drake_coop.iqc import robust_performance
    from drake_coop.network import CooperativeSystem
    from drake_coop.plants import chapter3_adjacency
    from drake_coop.report import new_figure, progress, write_results

    fc = scenario.flight_condition
    agents = robust_agents(scenario.uncertainty, fc.h_ft, fc.mach)
    param = chapter3_adjacency()
    coop = CooperativeSystem(agents, param.at([scenario.a0]))
    unc = uncertainty_of(scenario.uncertainty)
    t0 = time.perf_counter()
    res = synthesize_robust(coop, param, [scenario.a0], unc, rounds=scenario.rounds, max_iter=scenario.max_iter)
    synth_s = time.perf_counter() - t0
    grid = np.linspace(0.0, 1.0, scenario.sweep_points)
    n_atoms = len(res.lambdas)
    unit = [1.0 if name.startswith("norm_bound") else 0.0 for name in res.lambdas]
    fixed, optimized, nominal = [], [], []
    for a in progress(grid, "robust sweep"):
        A = param.at([a])
        try:
            fixed.append(robust_gamma_fixed_lambda(coop, A, unc, unit))
        except InfeasibleError:
            fixed.append(math.inf)
        try:
            optimized.append(robust_performance(coop.with_adjacency(A), unc, ("w1", "z1")).gamma)
        except InfeasibleError:
            optimized.append(math.inf)
        nominal.append(hinf_norm(coop.with_adjacency(A).lumped()["z1", "w1"]))
    t, z_init = simulate_switched_uncertainty(agents, param.at([scenario.a0]), scenario.time_domain)
    _, z_rob = simulate_switched_uncertainty(agents, res.adjacency, scenario.time_domain)
    from scipy.integrate import trapezoid

    def energy(z):
        return float(trapezoid(np.sum(z**2, axis=0), t))

    a_fin = float(res.theta[0])
    iters = [{"a": it["theta"][0], "gamma": it["gamma"], "round": it["round"]} for it in res.iterations]
    results = {
        "study": scenario.study, "scenario": scenario_to_dict(scenario), "scenario_source": source,
        "a_initial": scenario.a0, "gamma_initial": res.gamma_initial, "a_final": a_fin, "gamma_final": res.gamma,
        "gamma_fixed_lambda_first_round": res.gamma_fixed_lambda, "lambda_opt": res.lambdas,
        "nominal_norm_final": res.nominal_norm, "iterations": iters, "rounds": res.rounds,
        "sweep": {"a": grid, "gamma": fixed, "lambda": unit},
        "sweep_optimized": {"a": grid, "gamma": optimized}, "sweep_nominal": {"a": grid, "gamma": nominal},
        "time_domain": {"t": t, "z1_initial": z_init, "z1_robust": z_rob,
                        "peak_initial": float(np.abs(z_init).max()), "peak_robust": float(np.abs(z_rob).max()),
                        "energy_initial": energy(z_init), "energy_robust": energy(z_rob)},
        "time_s": synth_s, "reference": _REF_ROBUST,
        "notes": ["lambda has one weight per agent and multiplier (independent channels); the dissertation's "
                  f"two weights correspond to a shared one ({n_atoms} here)",
                  "Zames-Falb multipliers hold for static monotone odd nonlinearities; the switched gain of (3.64) "
                  "is time-varying, for which only the norm bound and sector IQCs are valid"],
    }
    fig = new_figure()
    ax = fig.add_subplot(111)
    ax.plot(grid, fixed, "rx", label=r"$\lambda$ = [1, 0] (fixed)")
    ax.plot(grid, optimized, "bd", ms=4, label=r"$\lambda$ optimized")
    ax.plot(grid, nominal, "k:", label="nominal norm")
    ax.plot([it["a"] for it in iters], [it["gamma"] for it in iters], "gs", ms=4, label="sLMI iterates")
    ax.plot([scenario.a0], [res.gamma_initial], "mD", ms=8, label="start")
    ax.plot([a_fin], [res.gamma], "rD", ms=8, label="final")
    ax.set_xlabel("a")
    ax.set_ylabel(r"robust $\gamma$")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig2 = new_figure()
    ax2 = fig2.add_subplot(111)
    for i in range(z_init.shape[0]):
        ax2.plot(t, z_init[i], "--", label=f"initial A, agent {i + 1}")
        ax2.plot(t, z_rob[i], "-", label=f"robust A, agent {i + 1}")
    ax2.axvspan(scenario.time_domain.t_set, scenario.time_domain.t_set + scenario.time_domain.zeta, alpha=0.1)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel(r"$\alpha$")
    ax2.legend(fontsize=7)
    ax2.grid(True, alpha=0.3)
    summary = {"a_final": a_fin, "gamma_final (certified, lambda optimized)": res.gamma,
               "gamma_initial": res.gamma_initial, "nominal norm at a_final": res.nominal_norm,
               "rounds": len(res.rounds), "time [s]": synth_s,
               "peak |alpha| initial / robust": f"{results['time_domain']['peak_initial']:.4g} / "
                                                f"{results['time_domain']['peak_robust']:.4g}",
               "dissertation": "lambda_opt [17.029, 42.073], gamma 0.812, a 0.4816"}
    return write_results(Path(out_dir), results, {"robust_gamma_vs_a": fig, "time_response": fig2}, summary,
                         title=f"edges robust: {scenario.name}", description=scenario.description)


#: scenario fields the envelope's points do not depend on (outside the checkpoint key)
_RUN_ONLY_ENVELOPE = ("executor", "resume", "name", "description", "h_ft", "mach")


def _envelope_point(args):
    h, M, spec, a0, rounds, max_iter = args
    from drake_coop.edges import synthesize_robust
    from drake_coop.network import CooperativeSystem
    from drake_coop.plants import chapter3_adjacency

    agents = robust_agents(spec, h, M)
    param = chapter3_adjacency()
    coop = CooperativeSystem(agents, param.at([a0]))
    t0 = time.perf_counter()
    try:
        res = synthesize_robust(coop, param, [a0], uncertainty_of(spec), rounds=rounds, max_iter=max_iter)
        return {"h_ft": h, "mach": M, "a": float(res.theta[0]), "gamma": res.gamma, "time_s": time.perf_counter() - t0,
                "status": "ok"}
    except Exception as exc:  # one failing grid point is reported, not fatal
        return {"h_ft": h, "mach": M, "a": math.nan, "gamma": math.nan, "time_s": time.perf_counter() - t0,
                "status": f"{type(exc).__name__}: {exc}"}


def _point_tag(job) -> str:
    return f"h={job[0]!r},M={job[1]!r}"


def run_envelope(scenario, out_dir="results/edges-envelope", source: str = ""):
    """Robust synthesis at every (h, M) of the grid, through drake_coop.parallel (Fig. 3.10).

    Every finished point is written to ``checkpoint.json`` in the results folder (atomically); with
    ``resume`` a rerun takes the points already there (same uncertainty, a0, rounds and max_iter;
    the grid may change) and computes the rest.
    """
    from drake_coop.parallel import from_spec
    from drake_coop.report import ProgressExecutor, new_figure, write_results
    from drake_coop.report.checkpoint import CHECKPOINT_FILE, checkpoint_key, load_checkpoint, save_checkpoint

    out = Path(out_dir)
    jobs = [(float(h), float(M), scenario.uncertainty, scenario.a0, scenario.rounds, scenario.max_iter)
            for M in scenario.mach for h in scenario.h_ft]
    ck_path = out / CHECKPOINT_FILE
    key = checkpoint_key(scenario_to_dict(scenario), drop=_RUN_ONLY_ENVELOPE)
    done = (load_checkpoint(ck_path, key).get("points") or {}) if scenario.resume else {}
    resumed = sum(_point_tag(j) in done for j in jobs)
    todo = [j for j in jobs if _point_tag(j) not in done]

    def record(k, point):
        done[_point_tag(todo[k])] = point
        save_checkpoint(ck_path, {"key": key, "points": done})

    t0 = time.perf_counter()
    if todo:
        with ProgressExecutor(from_spec(scenario.executor), "envelope points",
                              describe=lambda k, job: f"h = {job[0]:.0f} ft, M = {job[1]:.2f}") as ex:
            ex.map(_envelope_point, todo, on_result=record)
    wall = time.perf_counter() - t0
    points = [{k: (math.nan if v is None else v) for k, v in done[_point_tag(j)].items()} for j in jobs]
    H, Mg = len(scenario.h_ft), len(scenario.mach)
    gam = np.array([p["gamma"] for p in points]).reshape(Mg, H)
    aa = np.array([p["a"] for p in points]).reshape(Mg, H)
    fig = new_figure(9, 3.6)
    for k, (data, label) in enumerate(((gam, r"robust $\gamma$"), (aa, "a"))):
        ax = fig.add_subplot(1, 2, k + 1)
        im = ax.imshow(data, aspect="auto", origin="lower", cmap="viridis",
                       extent=[min(scenario.h_ft), max(scenario.h_ft), min(scenario.mach), max(scenario.mach)])
        fig.colorbar(im, ax=ax)
        ax.set_xlabel("h [ft]")
        ax.set_ylabel("M")
        ax.set_title(f"{label} mapping")
    ok = [p for p in points if p["status"] == "ok"]
    results = {"study": scenario.study, "scenario": scenario_to_dict(scenario), "scenario_source": source,
               "points": points, "gamma": gam, "a": aa, "h_ft": scenario.h_ft, "mach": scenario.mach,
               "wall_s": wall, "executor": scenario.executor, "resumed_points": resumed,
               "reference": {"a_range": [0.36, 0.385], "source": "dissertation 3.3.2, Fig. 3.10"}}
    summary = {"grid points": len(points), "solved": len(ok), "wall time [s]": wall,
               "a range": f"{np.nanmin(aa):.4f} .. {np.nanmax(aa):.4f}" if ok else "n/a",
               "gamma range": f"{np.nanmin(gam):.4f} .. {np.nanmax(gam):.4f}" if ok else "n/a",
               "dissertation a range": "0.36 .. 0.385"}
    return write_results(Path(out_dir), results, {"envelope": fig}, summary, title=f"edges envelope: {scenario.name}",
                         description=scenario.description)
