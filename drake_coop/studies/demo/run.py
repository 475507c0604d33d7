"""The demo study: gamma(a) of the chapter-3 three-F-16 cooperative system, and a Drake step run.

Three F-16 VISTA short-period agents (3.56)-(3.58) at the scenario's flight condition are coupled
by the adjacency matrix A(a) of (3.59). For every ``a`` of the scenario's grid the lumped system
``H(a) = F_L(S, A(a))`` from ``w1`` to ``z1`` is formed and its H-infinity norm gamma(a) computed
by the Hamiltonian method (never read from a table); the grid minimum is then refined by a
bounded scalar minimization of gamma(a). The cooperative Drake Diagram at the minimizer is
simulated for a step on one agent's ``w1`` and checked against the exact step response of the
lumped StateSpace. Results go to a results folder (``results.json``, two PNG figures,
``index.html``).

Examples
--------
>>> import tempfile
>>> from drake_coop.studies.registry import scenario_from_dict
>>> s = scenario_from_dict({"study": "demo", "sweep": {"points": 5},
...                         "simulation": {"t_final": 1.0, "samples": 11}})
>>> r = run_demo(s, tempfile.mkdtemp())
>>> round(r.a_min, 3), round(r.gamma_min, 3)
(0.482, 0.807)
>>> sorted(p.name for p in r.folder.out_dir.iterdir())
['.drake-coop-manifest.json', 'gamma_vs_a.png', 'index.html', 'results.json', 'step_response.png']
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_coop.linear import StateSpace, hinf_norm, hinf_peak, sigma_max
from drake_coop.scenario import scenario_to_dict
from drake_coop.studies.demo.scenario import DemoScenario

__all__ = ["DemoResult", "gamma_of_a", "lumped_at", "simulate_step_response", "run_demo"]


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` computed; ``results`` is the document written to ``results.json``."""

    a: np.ndarray
    gamma: np.ndarray
    peak_frequency: np.ndarray
    a_grid_min: float
    gamma_grid_min: float
    a_min: float
    gamma_min: float
    timing: dict
    results: dict = field(repr=False)
    summary: dict = field(repr=False)
    folder: object = field(repr=False)


def _system(scenario: DemoScenario):
    from drake_coop.plants import chapter3_adjacency, chapter3_agents

    fc = scenario.flight_condition
    return chapter3_agents(h=fc.h_ft, M=fc.mach), chapter3_adjacency()


def lumped_at(agents, adjacency, a: float) -> StateSpace:
    """The lumped performance map ``w1 -> z1`` of the agents coupled by ``adjacency.at([a])``."""
    from drake_coop.network import CooperativeSystem

    return CooperativeSystem(agents, adjacency.at([float(a)])).lumped()["z1", "w1"]


def gamma_of_a(agents, adjacency, a: float):
    """H-infinity norm (with peak frequency) of the lumped system at edge weight ``a``."""
    return hinf_peak(lumped_at(agents, adjacency, a))


def _sweep(agents, adjacency, grid):
    from tqdm import tqdm

    gamma, freq = np.empty(grid.size), np.empty(grid.size)
    for k, a in enumerate(tqdm(grid, desc="gamma(a)", unit="pt", file=sys.stderr, disable=None, leave=False)):
        peak = gamma_of_a(agents, adjacency, a)
        gamma[k], freq[k] = peak.value, peak.frequency
    return gamma, freq


def _refine(agents, adjacency, grid, gamma, k, xatol):
    from scipy.optimize import minimize_scalar

    lo, hi = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)])
    res = minimize_scalar(lambda a: hinf_norm(lumped_at(agents, adjacency, a)), bounds=(lo, hi),
                          method="bounded", options={"xatol": xatol})
    a_ref = float(res.x)
    g_ref = hinf_norm(lumped_at(agents, adjacency, a_ref))  # recomputed, not taken from the optimizer
    return {"a": a_ref, "gamma": g_ref, "bracket": [lo, hi], "evaluations": int(res.nfev),
            "converged": bool(res.success), "message": str(res.message)}


def _exact_step(H: StateSpace, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Step response of H from the zero state at equally spaced times t (matrix exponential)."""
    from scipy.linalg import expm

    n = H.n_states
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = H.A, H.B @ u
    Phi = expm(M * (t[1] - t[0]))
    z, y = np.zeros(n + 1), np.empty((t.size, H.n_outputs))
    z[n] = 1.0
    for k in range(t.size):
        y[k] = H.C @ z[:n] + H.D @ u
        z = Phi @ z
    return y


def simulate_step_response(coop, step_agent: int, amplitude: float, t_final: float, samples: int,
                           accuracy: float = 1e-8) -> dict:
    """Simulate the cooperative Drake Diagram for a step on ``w1`` of one agent.

    Parameters
    ----------
    coop : drake_coop.network.CooperativeSystem
    step_agent : int
        1-based agent whose ``w1`` input is stepped; the other ``w1`` inputs are zero.
    amplitude, t_final : float
    samples : int
        Logged samples, equally spaced on [0, t_final].
    accuracy : float
        Target accuracy of the error-controlled integrator.

    Returns
    -------
    dict
        ``t`` (samples,), ``z1`` mapping ``"z1[i]"`` to its samples, ``build_s``, ``simulate_s``.
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from drake_coop.systems import MakeCooperativeDiagram

    t0 = time.perf_counter()
    N = coop.n_agents
    builder = DiagramBuilder()
    plant = builder.AddSystem(MakeCooperativeDiagram(coop))
    period = t_final / (samples - 1)
    loggers = {}
    for i in range(1, N + 1):
        port = plant.GetInputPort(f"w1[{i}]")
        value = np.zeros(port.size())
        if i == step_agent:
            value[:] = amplitude
        src = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), port)
        loggers[f"z1[{i}]"] = LogVectorOutput(plant.GetOutputPort(f"z1[{i}]"), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(accuracy)
    simulator.Initialize()
    build_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    simulator.AdvanceTo(t_final + 0.5 * period)  # so the sample at t_final is logged
    simulate_s = time.perf_counter() - t1
    ctx = simulator.get_context()
    t, z1 = None, {}
    for name, logger in loggers.items():
        log = logger.FindLog(ctx)
        times, data = np.asarray(log.sample_times()), np.asarray(log.data())
        keep = times <= t_final * (1 + 1e-12)
        t = times[keep]
        z1[name] = data[0, keep] if data.shape[0] == 1 else data[:, keep].T
    return {"t": t, "z1": z1, "build_s": build_s, "simulate_s": simulate_s}


def _figures(grid, gamma, res, scenario):
    from drake_coop.report import new_figure

    ref = scenario.reference
    fig = new_figure(6.4, 4.2)
    ax = fig.add_subplot(111)
    ax.plot(grid, gamma, "o-", color="tab:red", ms=4, label=r"$\gamma(a)$ (Hamiltonian $H_\infty$ norm)")
    ax.plot([res["a_min"]], [res["gamma_min"]], "*", color="k", ms=12,
            label=fr"our minimum $a$={res['a_min']:.4f}, $\gamma$={res['gamma_min']:.4f}")
    ax.plot([ref.a_opt], [ref.gamma_opt], "D", color="tab:blue", mfc="none", ms=9,
            label=fr"dissertation $a$={ref.a_opt}, $\gamma$={ref.gamma_opt}")
    ax.plot([ref.a0], [ref.gamma0], "D", color="m", mfc="none", ms=9,
            label=fr"dissertation $\gamma^0$={ref.gamma0} at $a^0$={ref.a0}")
    ax.set_xlabel("edge weight $a$ of $\\mathbb{A}(a)$ (3.59)")
    ax.set_ylabel(r"$\gamma = \|H(a)\|_\infty$, $w_1 \to z_1$")
    fc = scenario.flight_condition
    ax.set_title(f"Three F-16 agents, h = {fc.h_ft:g} ft, M = {fc.mach:g}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)

    sim = res["simulation"]
    fig2 = new_figure(6.4, 4.2)
    ax2 = fig2.add_subplot(111)
    for name, z in sim["z1"].items():
        ax2.plot(sim["t"], z, label=name)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel(r"$z_1 = \alpha$ of each agent")
    ax2.set_title(f"Drake step on w1[{sim['step_agent']}] (amplitude {sim['amplitude']:g}), a = {sim['a']:.4f}")
    ax2.grid(True, alpha=0.3)
    ax2.legend()
    return {"gamma_vs_a": fig, "step_response": fig2}


def run_demo(scenario: DemoScenario | None = None, out_dir="results/demo", source: str = "") -> DemoResult:
    """Run the demo study and write its results folder.

    Parameters
    ----------
    scenario : DemoScenario, optional
        Defaults to the dataclass defaults (the values of ``systems/f16_three_agents.yaml``).
    out_dir : str or os.PathLike
        Results folder; ``results.json``, ``gamma_vs_a.png``, ``step_response.png`` and
        ``index.html`` are written (atomically) into it.
    source : str
        Where the scenario came from, recorded in the results.

    Returns
    -------
    DemoResult
    """
    from drake_coop.network import CooperativeSystem
    from drake_coop.report import write_results

    import scipy.optimize  # noqa: F401 - imported here so that the timings below exclude imports
    import tqdm  # noqa: F401

    scenario = DemoScenario() if scenario is None else scenario
    t_start = time.perf_counter()
    agents, adjacency = _system(scenario)
    sw, sim_cfg, ref = scenario.sweep, scenario.simulation, scenario.reference
    grid = np.linspace(sw.a_min, sw.a_max, sw.points)

    t0 = time.perf_counter()
    gamma, freq = _sweep(agents, adjacency, grid)
    sweep_s = time.perf_counter() - t0
    finite = np.isfinite(gamma)
    if not finite.any():
        raise RuntimeError("demo: the lumped system is unstable at every grid point")
    k = int(np.argmin(np.where(finite, gamma, np.inf)))
    grid_min = {"a": float(grid[k]), "gamma": float(gamma[k]), "index": k}

    t0 = time.perf_counter()
    refined = _refine(agents, adjacency, grid, gamma, k, sw.xatol) if sw.refine else None
    refine_s = time.perf_counter() - t0
    best = refined if refined is not None and refined["gamma"] <= grid_min["gamma"] else grid_min
    a_min, gamma_min = float(best["a"]), float(best["gamma"])

    # independent checks: a dense frequency grid never exceeds the norm and comes close to it
    H_min = lumped_at(agents, adjacency, a_min)
    w = np.concatenate([[0.0], np.logspace(-3, 3, 4000)])
    sigma_grid = float(np.max(sigma_max(H_min, w)))
    gamma_a0 = hinf_norm(lumped_at(agents, adjacency, ref.a0))
    gamma_at_ref = hinf_norm(lumped_at(agents, adjacency, ref.a_opt))

    a_sim = a_min if sim_cfg.a is None else float(sim_cfg.a)
    coop = CooperativeSystem(agents, adjacency.at([a_sim]))
    sim = simulate_step_response(coop, sim_cfg.step_agent, sim_cfg.amplitude, sim_cfg.t_final,
                                 sim_cfg.samples, sim_cfg.accuracy)
    H_sim = coop.lumped()["z1", "w1"]
    u = np.zeros(H_sim.n_inputs)
    u[H_sim.input_index(f"w1[{sim_cfg.step_agent}]")] = sim_cfg.amplitude
    t = np.asarray(sim["t"])
    exact = _exact_step(H_sim, u, np.linspace(0.0, sim_cfg.t_final, t.size))
    drake = np.column_stack([sim["z1"][f"z1[{i}]"] for i in range(1, coop.n_agents + 1)])
    sim_error = float(np.max(np.abs(drake - exact))) if t.size else math.nan

    timing = {"sweep_s": sweep_s, "per_point_ms": 1e3 * sweep_s / grid.size, "refine_s": refine_s,
              "refine_evaluations": refined["evaluations"] if refined else 0,
              "diagram_build_s": sim["build_s"], "simulate_s": sim["simulate_s"],
              "total_s": time.perf_counter() - t_start}
    res = {
        "study": "demo", "scenario": scenario_to_dict(scenario), "scenario_source": source,
        "sweep": {"a": grid, "gamma": gamma, "peak_frequency_rad_s": freq},
        "grid_min": grid_min, "refined": refined, "a_min": a_min, "gamma_min": gamma_min,
        "reference": {**scenario_to_dict(ref), "gamma_ours_at_a0": gamma_a0, "gamma_ours_at_a_opt": gamma_at_ref,
                      "a_min_minus_reference": a_min - ref.a_opt,
                      "gamma_min_minus_reference": gamma_min - ref.gamma_opt},
        "checks": {"sigma_max_on_dense_frequency_grid_at_a_min": sigma_grid,
                   "n_frequencies": int(w.size),
                   "drake_vs_lumped_step_max_abs_error": sim_error,
                   "lumped_poles_at_a_min": H_min.poles()},
        "timing": timing,
        "simulation": {"a": a_sim, "step_agent": sim_cfg.step_agent, "amplitude": sim_cfg.amplitude,
                       "t": t, "z1": sim["z1"], "dc_gain_lumped": H_sim.dcgain() @ u},
    }
    figures = _figures(grid, gamma, res, scenario)
    summary = {
        "a_min (refined)" if refined else "a_min": a_min,
        "gamma_min (refined)" if refined else "gamma_min": gamma_min,
        "a_min (grid)": grid_min["a"], "gamma_min (grid)": grid_min["gamma"],
        "dissertation a_opt": ref.a_opt, "dissertation gamma_opt": ref.gamma_opt,
        f"gamma at a = {ref.a_opt:g} (dissertation {ref.gamma_opt:g})": gamma_at_ref,
        f"gamma at a0 = {ref.a0:g} (dissertation {ref.gamma0:g})": gamma_a0,
        "grid points": int(grid.size), "sweep time [s]": sweep_s,
        "time per point [ms]": timing["per_point_ms"], "refinement time [s]": refine_s,
        "Drake simulation time [s]": sim["simulate_s"],
        "Drake vs lumped step max error": sim_error,
    }
    folder = write_results(Path(out_dir), res, figures, summary, title=f"demo: {scenario.name}",
                           description=scenario.description)
    return DemoResult(grid, gamma, freq, grid_min["a"], grid_min["gamma"], a_min, gamma_min, timing,
                      res, summary, folder)
