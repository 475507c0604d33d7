"""Benchmark of the chapter-5 docking controllers and closed-loop simulation.

1. LMPC step (AutoDiff linearization + condensed QP + OSQP) on recorded closed-loop states:
   the program updated in place with the shifted previous solution as warm start (what the
   controller does), the same without warm start, a new ``LinearMpc`` every step (program, hover
   DARE and weights rebuilt: what "not built once" costs) and Clarabel instead of OSQP.
2. NMPC trigger (SNOPT) warm-started from the shifted previous solution against cold starts,
   and IPOPT (SPRAL) cold.
3. Both studies in MultibodyPlant (no Meshcat): docking outcome, per-step times, real-time factor.
4. The approach constraint switched off (bounds made inactive) on both studies and on two low
   starts behind the rover: touchdown speed and horizontal offset at first deck contact.

Targets (issue 6): median LMPC step < 2 ms, median NMPC step < 20 ms, final position error < 5 cm.
Timings are wall-clock on whatever else the machine runs; the load average is recorded.

    python benchmarks/docking.py --out benchmarks/results/docking.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time

import numpy as np

from drake_coop.mpc import LinearMpc, LmpcOptions, target_horizon
from drake_coop.mpc.docking_metrics import percentiles_ms
from drake_coop.mpc.nmpc import NmpcOptions, NonlinearMpc
from drake_coop.mpc.reference import align_yaw
from drake_coop.plants.quadrotor import QuadrotorParams
from drake_coop.report import to_jsonable
from drake_coop.report.atomic import atomic_write_text
from drake_coop.studies.registry import default_scenario
from drake_coop.studies.dock import simulate_docking
from drake_coop.mpc.docking_metrics import docking_metrics  # noqa: E402


def _closed_loop(study):
    sc = default_scenario(study)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, meshcat=False))
    sim = simulate_docking(sc)
    qp, ctl = sim["quadrotor"], sim["controller"]
    m = docking_metrics(sim["t"], sim["xq"], sim["xr"], sim["contact"], sim["dock_z"], qp.mass)
    return sim, {"docked": m["docked"], "time_to_dock_s": m["time_to_dock_s"],
                 "final_position_error_m": m["final_position_error_m"],
                 "touchdown_relative_speed_mps": m["touchdown_relative_speed_mps"], "penetration_m": m["penetration_m"],
                 "max_tilt_deg": m["max_tilt_deg"], "lmpc_step_ms": percentiles_ms(ctl.log["lmpc_ms"]),
                 "lmpc_solver_ms": percentiles_ms(ctl.log["lmpc_solve_ms"]),
                 "lmpc_osqp_iterations_median": float(np.median(ctl.log["lmpc_iterations"])),
                 "nmpc_step_ms": percentiles_ms(ctl.log["nmpc_ms"]), "real_time_factor": sim["sim_time_s"] / sim["wall_s"],
                 "simulated_s": sim["sim_time_s"], "wall_s": sim["wall_s"], "switch_time_s": ctl.log["switch_time"]}


def _lmpc_variants(sim, n_steps):
    """Re-solve the LMPC on states of a recorded closed loop, in several ways."""
    qp = QuadrotorParams()
    dock_z = sim["dock_z"]
    idx = np.linspace(0, len(sim["t"]) - 1, n_steps).astype(int)
    out = {}
    for name, solver, warm, rebuild in (("in_place_osqp_warm", "osqp", True, False), ("in_place_osqp_cold", "osqp", False, False),
                                        ("new_LinearMpc_every_step_osqp", "osqp", False, True),
                                        ("in_place_clarabel", "clarabel", False, False)):
        opts = LmpcOptions(solver=solver)
        mpc = LinearMpc(qp, opts)
        times, u = [], qp.hover_input()
        for i in idx:
            x, xr = sim["xq"][i], sim["xr"][i]
            t0 = time.perf_counter()
            if rebuild:
                mpc = LinearMpc(qp, opts)
            ref = align_yaw(target_horizon(xr, dock_z + 0.03, opts.dt, opts.horizon), x[8])
            sol = mpc.solve(x, u, ref, dock=target_horizon(xr, dock_z, opts.dt, opts.horizon)[:, :3], warm_start=warm)
            times.append(1e3 * (time.perf_counter() - t0))
            u = sol.u
        out[name] = percentiles_ms(times)
    return out


def _nmpc_variants(n_triggers):
    qp = QuadrotorParams()
    rover = np.array([10.0, 10.0, 0.0, 0.5, 0.0])
    out = {}
    for name, solver, warm in (("snopt_warm", "snopt", True), ("snopt_cold", "snopt", False), ("ipopt_cold", "ipopt", False)):
        nm = NonlinearMpc(qp, NmpcOptions(solver=solver))
        x, u, times, ok = np.zeros(12), qp.hover_input(), [], 0
        x[2] = -10.0
        for k in range(n_triggers):
            xr = rover + np.array([0.3 * k * 0.5, 0, 0, 0, 0])
            sol = nm.solve(x, u, target_horizon(xr, -0.23, nm.options.dt, nm.M), warm_start=warm)
            times.append(sol.step_ms)
            ok += sol.success
            x, u = sol.X[nm.Mu].copy(), sol.U[nm.Mu - 1]
        out[name] = {**percentiles_ms(times), "successes": ok}
    return out


OFF = {"cone_margin": 1e3, "touchdown_speed": 1e3, "descent_tau": 1e6}


def _approach_ablation():
    from drake_coop.mpc.docking_metrics import relative_states
    from drake_coop.studies.dock import DockInitial

    starts = {"dock_proximity": None, "dock_long_range": None,
              "low_behind": (-1.2, 0.0, -0.45), "low_behind_left": (-0.8, 0.6, -0.35)}
    out = {}
    for name, start in starts.items():
        for label, kw in (("with", {}), ("without", OFF)):
            sc = default_scenario("dock_proximity" if start is not None else name)
            sim_cfg = dataclasses.replace(sc.simulation, meshcat=False, time_limit=8.0 if start else sc.simulation.time_limit)
            sc = dataclasses.replace(sc, lmpc=dataclasses.replace(sc.lmpc, **kw), simulation=sim_cfg)
            if start is not None:
                sc = dataclasses.replace(sc, initial=DockInitial(tuple(start) + (0.0,) * 9, (0.0, 0.0, 0.0, 0.5, 0.0)))
            sim = simulate_docking(sc)
            m = docking_metrics(sim["t"], sim["xq"], sim["xr"], sim["contact"], sim["dock_z"], sim["quadrotor"].mass)
            rel, _ = relative_states(sim["xq"], sim["xr"], sim["dock_z"])
            c = sim["contact"]
            first = np.nonzero(c[:, 2] > 0)[0]
            k = max(int(np.searchsorted(sim["t"], c[first[0], 0], side="right")) - 1, 0) if first.size else -1
            out[f"{name}/{label}"] = {"docked": m["docked"], "time_to_dock_s": m["time_to_dock_s"],
                                      "touchdown_relative_speed_mps": m["touchdown_relative_speed_mps"],
                                      "offset_at_first_contact_m": float(np.hypot(*rel[k, :2])) if first.size else None,
                                      "penetration_m": m["penetration_m"]}
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="benchmarks/results/docking.json")
    p.add_argument("--lmpc-steps", type=int, default=150)
    p.add_argument("--nmpc-triggers", type=int, default=25)
    args = p.parse_args(argv)
    doc = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                       "load_average_start": os.getloadavg()}}
    for study in ("dock_proximity", "dock_long_range"):
        sim, summary = _closed_loop(study)
        doc[study] = summary
        if study == "dock_proximity":
            doc["lmpc_variants_ms"] = _lmpc_variants(sim, args.lmpc_steps)
    doc["nmpc_variants_ms"] = _nmpc_variants(args.nmpc_triggers)
    doc["approach_constraint_ablation"] = _approach_ablation()
    doc["machine"]["load_average_end"] = os.getloadavg()
    doc["targets"] = {"lmpc_median_ms": 2.0, "nmpc_median_ms": 20.0, "final_position_error_m": 0.05}
    text = json.dumps(to_jsonable(doc), indent=2)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    atomic_write_text(args.out, text + "\n")
    print(text)
    return doc


if __name__ == "__main__":
    main()
