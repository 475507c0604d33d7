"""Runner of ``drake-coop nested single`` (dissertation 2.4, single agent): K_nom and K_rob on the
F-16 weighted plant, both analysed by the same IQC analysis, Bode plots of the closed loops and a
Drake run of step tracking with the dead zone in the loop.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from drake_coop.scenario import scenario_to_dict

__all__ = ["run_single", "single_agent_uncertainty", "simulate_step", "controller_at"]

_PAPER = {"gamma_nom": 2.29, "gamma_rob": 1.95, "source": "dissertation 2.4 (single vehicle)"}


def single_agent_uncertainty(names=("norm_bound", "sector", "zames_falb")):
    """The single-agent IQCs of Table 2.3 on the dead-zone channel ``d = dz(v)``, ``v = u``."""
    from drake_coop.iqc import NormBound, Sector, Uncertainty, ZamesFalb

    make = {"norm_bound": NormBound, "sector": Sector, "zames_falb": ZamesFalb}
    return Uncertainty(("d", "v"), [make[m]() for m in names])


def controller_at(K, mach: float):
    """The controller at a Mach number: the grid controller (GridLPV, interpolated) or K itself."""
    from drake_coop.linear.lpv import GridLPV

    return K.at(M=float(mach)) if isinstance(K, GridLPV) else K


def simulate_step(P, K, Wref, amplitude: float, dead_zone, t_final: float, samples: int):
    """Drake run: reference step ``amplitude``; controller ``K`` (inputs ``y = [ref, alpha]``);
    the elevator gets ``u - dz(u)`` (``dead_zone`` half width, None: linear loop). Returns a dict
    of logged signals ``t, alpha, target, u, elevator``."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, LogVectorOutput, Multiplexer

    from drake_coop.systems import AgentSystem, MakeDeadZone

    b = DiagramBuilder()
    plant = b.AddSystem(AgentSystem(P.copy(name="plant")))
    ctrl = b.AddSystem(AgentSystem(K.copy(name="controller")))
    target = b.AddSystem(AgentSystem(Wref.copy(name="W_ref")))
    ref = b.AddSystem(ConstantVectorSource([float(amplitude)]))
    mux = b.AddSystem(Multiplexer([1, 1]))
    b.Connect(ref.get_output_port(), mux.get_input_port(0))
    b.Connect(plant.GetOutputPort("y"), mux.get_input_port(1))
    b.Connect(mux.get_output_port(), ctrl.GetInputPort("y"))
    b.Connect(ref.get_output_port(), target.GetInputPort("u"))
    if dead_zone is None:
        elevator = ctrl.GetOutputPort("u")
    else:
        dz = b.AddSystem(MakeDeadZone(float(dead_zone)))
        neg = b.AddSystem(Gain(-1.0, 1))
        add = b.AddSystem(Adder(2, 1))
        b.Connect(ctrl.GetOutputPort("u"), dz.GetInputPort("v"))
        b.Connect(dz.GetOutputPort("d"), neg.get_input_port())
        b.Connect(ctrl.GetOutputPort("u"), add.get_input_port(0))
        b.Connect(neg.get_output_port(), add.get_input_port(1))
        elevator = add.get_output_port()
    b.Connect(elevator, plant.GetInputPort("u"))
    period = t_final / (samples - 1)
    logs = {"alpha": LogVectorOutput(plant.GetOutputPort("y"), b, publish_period=period),
            "target": LogVectorOutput(target.GetOutputPort("y"), b, publish_period=period),
            "u": LogVectorOutput(ctrl.GetOutputPort("u"), b, publish_period=period),
            "elevator": LogVectorOutput(elevator, b, publish_period=period)}
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    sim.AdvanceTo(t_final)
    ctx = sim.get_context()
    out = {k: lg.FindLog(ctx).data()[0] for k, lg in logs.items()}
    out["t"] = logs["alpha"].FindLog(ctx).sample_times()
    return out


def _fixed_set_gamma(plant, K, unc):
    """Robust gamma over the unscaled set (the real dead zone, sector [0, 1]); inf when no
    certificate exists (an unstable plant behind a saturation is not globally stabilizable)."""
    from drake_coop.errors import DrakeCoopError
    from drake_coop.iqc import robust_performance
    from drake_coop.linear.lpv import GridLPV

    pts = [plant.grid_system(*p) for p in plant.points] if isinstance(plant, GridLPV) else [plant]
    Ks = [K.grid_system(*p) for p in plant.points] if isinstance(plant, GridLPV) else [K]
    worst = 0.0
    for G, Kp in zip(pts, Ks):
        try:
            worst = max(worst, robust_performance(G.lft_lower(Kp, inputs="u", outputs="y"), unc, ("w", "z")).gamma)
        except (DrakeCoopError, ValueError, ArithmeticError):
            return math.inf
    return worst


def _storage(scenario, machs):
    """``(basis, rates)`` of the grid LPV syntheses (None: LTI plant or constant storage)."""
    if len(machs) < 2 or scenario.storage_degree is None:
        return None
    return scenario.storage_degree, {"M": scenario.mach_rate}


def _storage_note(scenario, machs) -> str:
    if len(machs) < 2:
        return "LTI plant (one Mach)"
    if scenario.storage_degree is None:
        return "LPV: constant storage over the Mach grid; the IQC analysis is per frozen grid point (worst)"
    kind = ("frozen (R and S of each grid point free: what the frozen-point analysis measures)"
            if scenario.mach_rate == 0 else f"S polynomial, R constant, |dM/dt| <= {scenario.mach_rate:g}")
    return (f"LPV: storage of degree {scenario.storage_degree} in Mach, {kind}; the IQC analysis is per frozen "
            f"grid point (worst)")


def run_single(scenario, out_dir="results/nested-single", source: str = ""):
    """K_nom vs K_rob (Table 2.1 steps 1-9) with Bode plots and Drake step tracking."""
    from drake_coop.linear import hinf_norm
    from drake_coop.plants.f16 import f16_short_period
    from drake_coop.plants.f16_cooperative import f16_weight
    from drake_coop.plants.f16_weights import f16_weighted_lpv, f16_weighted_plant
    from drake_coop.report import new_figure, write_results
    from drake_coop.synthesis.robust import analyze, best_of, nominal_synthesis, robust_synthesis

    h, machs = scenario.h_ft, list(scenario.mach)
    plant = f16_weighted_lpv(h, machs) if len(machs) > 1 else f16_weighted_plant(h, machs[0])
    unc = single_agent_uncertainty(scenario.multipliers)
    t0 = time.perf_counter()
    storage = _storage(scenario, machs)
    kn = nominal_synthesis(plant, unc, backoff=scenario.backoff, storage=storage)
    g_nom, lam_nom, _ = analyze(plant, kn.controller, unc)
    t_nom = time.perf_counter() - t0
    t1 = time.perf_counter()
    rob = robust_synthesis(plant, unc, max_iter=scenario.max_iter, patience=scenario.patience,
                           rel_tol=scenario.rel_tol, backoff=scenario.backoff, storage=storage,
                           handoff=scenario.handoff,
                           start=(kn.controller, g_nom) if scenario.start == "nominal" else None)
    t_rob = time.perf_counter() - t1
    best = best_of(rob, g_nom, kn.controller)
    g_rob, K_rob, k_rob_source = best.gamma, best.controller, best.source
    fixed = {"K_nom": _fixed_set_gamma(plant, kn.controller, unc), "K_rob": _fixed_set_gamma(plant, K_rob, unc)}
    # frequency responses of the loop ref -> alpha (d = 0, n = 0) at every grid Mach
    Wref = f16_weight("W_ref")
    omega = np.logspace(-2, 3, 400)
    fig_b = new_figure(7.0, 4.5)
    ax = fig_b.add_subplot(111)
    ax.loglog(omega, np.abs(Wref.freqresp(omega)[:, 0, 0]), "k--", lw=2, label=r"$W_{ref}$")
    bode = {"omega": omega}
    for m in machs:
        P = f16_short_period(h, m)
        Pj = P.freqresp(omega)[:, 0, 0]
        for lab, K, style in (("K_nom", kn.controller, "-"), ("K_rob", K_rob, ":")):
            Kj = controller_at(K, m).freqresp(omega)[:, 0, :]
            T = Pj * Kj[:, 0] / (1.0 - Pj * Kj[:, 1])
            bode[f"{lab} M={m:g}"] = np.abs(T)
            ax.loglog(omega, np.abs(T), style, label=f"{lab}, M = {m:g}")
    ax.set_xlabel(r"$\omega$ [rad/s]")
    ax.set_ylabel(r"$|\alpha / ref|$")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    # Drake step tracking at the simulation Mach, with and without the dead zone
    sim = scenario.simulation
    P = f16_short_period(h, sim.mach)
    runs = {}
    for lab, K in (("K_nom", kn.controller), ("K_rob", K_rob)):
        Km = controller_at(K, sim.mach)
        for dzl, width in (("dead zone", sim.dead_zone), ("linear", None)):
            runs[f"{lab}, {dzl}"] = simulate_step(P, Km, Wref, sim.amplitude, width, sim.t_final, sim.samples)
    fig_s = new_figure(7.0, 6.0)
    a1, a2 = fig_s.add_subplot(211), fig_s.add_subplot(212)
    first = next(iter(runs.values()))
    a1.plot(first["t"], first["target"], "k--", lw=2, label=r"$W_{ref}\, ref$")
    for k, r in runs.items():
        a1.plot(r["t"], r["alpha"], label=k)
        a2.plot(r["t"], r["elevator"], label=k)
    a1.set_ylabel(r"$\alpha$ [rad]")
    a2.set_ylabel("elevator command after dead zone")
    a2.set_xlabel("t [s]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig_g = new_figure()
    ax3 = fig_g.add_subplot(111)
    its = [e["iteration"] for e in rob.history]
    ax3.plot(its, [e["gamma_k"] for e in rob.history], "bo-", label=r"analysis of iterate $\gamma_k$")
    ax3.plot(its, [e["gamma"] for e in rob.history], "rs-", label=r"best $\gamma$")
    ax3.axhline(g_nom, color="k", ls=":", label=r"$K_{nom}$")
    ax3.set_xlabel("iteration")
    ax3.set_ylabel(r"robust $\gamma$ (scaled set)")
    ax3.grid(True, alpha=0.3)
    ax3.legend()
    track = {k: {"rms_error": float(np.sqrt(np.mean((r["alpha"] - r["target"]) ** 2))),
                 "peak_elevator": float(np.abs(r["elevator"]).max())} for k, r in runs.items()}
    results = {
        "study": scenario.study, "scenario": scenario_to_dict(scenario), "scenario_source": source,
        "gamma_nom": g_nom, "gamma_rob": g_rob, "k_rob_source": k_rob_source, "gamma_rob_loop": rob.gamma,
        "lambda_nom_analysis": lam_nom, "lambda_rob": rob.lambdas if k_rob_source == "robust loop" else lam_nom,
        "iterations": [{"gamma": e["gamma"], "lambda": e["lambda"], "gamma_k": e["gamma_k"],
                        "gamma_synthesis": e["gamma_synthesis"], "time_s": e["time_s"]} for e in rob.history],
        "converged": rob.converged, "time_s": t_nom + t_rob, "time_nominal_s": t_nom, "time_robust_s": t_rob,
        "nominal_hinf": {"gamma_certified": kn.gamma,
                         "true_norm_worst": max(hinf_norm(c) for c in _nominal_loops(plant, kn.controller, unc))},
        "fixed_set_gamma": fixed, "tracking": track, "bode": bode,
        "simulation": {k: {kk: vv for kk, vv in r.items()} for k, r in runs.items()},
        "paper": _PAPER,
        "notes": ["gamma_nom, gamma_rob: the dissertation's notion (2.19)-(2.26), robust performance of level gamma "
                  "over the scaled set Delta_{1/gamma}; both controllers analysed by the same call",
                  "fixed_set_gamma: over the unscaled set (the real dead zone, sector [0, 1]); inf means no "
                  "certificate, as expected: the plant is open-loop unstable at M >= 0.6 and a full-sector "
                  "nonlinearity includes losing the elevator",
                  "W_ref = 9/(s^2 + 3.6 s + 9) (described wn 3, zeta 0.6; (2.53) prints 0.36 s)",
                  _storage_note(scenario, machs),
                  "robust loop: " + ("starts from K_nom (its closed loop's handoff multipliers)"
                                     if scenario.start == "nominal" else "Table 2.1 steps 1-2 (lambda = (1, 0, 0))")
                  + (f"; each synthesis factorizes the multipliers of largest norm-bound weight at "
                     f"(1 + {scenario.handoff:g}) x the level certified" if scenario.handoff else
                     "; each synthesis factorizes the analysis multipliers")],
    }
    summary = {"gamma_nom (K_nom, IQC analysis)": g_nom, "gamma_rob (K_rob, IQC analysis)": g_rob,
               "K_rob from": k_rob_source, "best iterate of the robust loop": rob.gamma,
               "dissertation": "2.29 vs 1.95", "iterations": len(rob.history),
               "nominal H-inf of K_nom (certified)": kn.gamma,
               "fixed-set gamma K_nom / K_rob": f"{fixed['K_nom']:.4g} / {fixed['K_rob']:.4g}",
               "time nominal / robust [s]": f"{t_nom:.1f} / {t_rob:.1f}"}
    return write_results(Path(out_dir), results, {"bode": fig_b, "step_tracking": fig_s, "gamma_iterations": fig_g},
                         summary, title=f"nested single: {scenario.name}", description=scenario.description)


def _nominal_loops(plant, K, unc):
    from drake_coop.linear.lpv import GridLPV

    pts = list(plant.points) if isinstance(plant, GridLPV) else [None]
    out = []
    for p in pts:
        G = plant.grid_system(*p) if p is not None else plant
        Kp = K.grid_system(*p) if p is not None else K
        Gn = G.subsystem(outputs=["z", "y"], inputs=["w", "u"])
        out.append(Gn.lft_lower(Kp, inputs="u", outputs="y"))
    return out
