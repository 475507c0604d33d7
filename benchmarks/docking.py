"""Benchmark of the chapter-5 docking controllers and closed-loop simulation.

1. ``paths``: both docking cases simulated with the Drake path ("before": LMPC through Drake's
   ``OsqpSolver``, set up every step; NMPC with one 12-row dynamics constraint per step), every
   LMPC and NMPC call recorded, then replayed ``--repeats`` times, interleaved call by call,
   through the before and the after path (LMPC through the persistent OSQP workspace; NMPC with
   one constraint per state group and the variables scaled by the cost's Hessian; the NMPC also
   through ``unscaled``, the per-group rows without that scaling, and each path's trajectories
   against a tolerance-1e-9 solution from the same warm start). Per path: step and solver
   medians, the Python share of the step (the step minus the time inside OSQP, resp. Drake's
   Solve), OSQP iterations, the workspace's own breakdown (reading the program, OSQP's update,
   OSQP's solve), and the applied inputs against each other and against Clarabel's
   interior-point solution of the same QPs.
   The calls are also replayed path by path (``blockwise``: all calls through one path, then the
   other; LMPC and NMPC), as a controller runs them, without the other path's data in the caches in
   between.
   Every time is reported as wall clock and as the thread's CPU time (``time.thread_time``): on a
   loaded machine the wall clock includes the time spent waiting for a core, the CPU time does
   not (it is the wall time the step would take on an idle core, caches aside).
2. ``closed_loop``: both cases simulated in MultibodyPlant with each path: docking outcome and
   per-step times of the run itself.
3. ``variants``: LMPC on recorded states in further ways (no warm start, a new ``LinearMpc``
   every step, Clarabel) and the NMPC warm / cold / IPOPT.
4. ``ablation``: the approach constraint switched off (bounds made inactive) on both studies and
   on two low starts behind the rover: touchdown speed and horizontal offset at first deck contact.

Targets (issue 20): median LMPC step <= 1.0 ms, median NMPC step <= 10 ms; both cases dock.
Timings are wall-clock on whatever else the machine runs; the load average is recorded.

    python benchmarks/docking.py --out benchmarks/results/docking.json --parts paths closed_loop
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import platform
import time

import numpy as np

from drake_coop.mpc import (LinearMpc, LmpcOptions, NmpcOptions, NonlinearMpc, align_yaw, docking_metrics,
                            percentiles_ms, relative_states, target_horizon)
from drake_coop.mpc.docking_metrics import CONTACT_FORCE, CONTACT_TIME
from drake_coop.plants import QuadrotorParams
from drake_coop.plants.quadrotor import HORIZONTAL, POSITION, YAW
from drake_coop.report import to_jsonable
from drake_coop.report.atomic import atomic_write_text
from drake_coop.studies.registry import default_scenario
from drake_coop.studies.dock import DockInitial, simulate_docking

STUDIES = ("dock_proximity", "dock_long_range")
BEFORE = {"qp_backend": "drake", "dynamics_constraints": "per_step", "variable_scaling": "none"}
AFTER = {"qp_backend": "workspace", "dynamics_constraints": "per_group", "variable_scaling": "cost_hessian"}
# the NMPC paths replayed: the first and the last formulation, and the per-group rows unscaled
NMPC_PATHS = {"before": BEFORE, "unscaled": {**AFTER, "variable_scaling": "none"}, "after": AFTER}
NMPC_KEYS = ("dynamics_constraints", "variable_scaling")
REFERENCE_TOLERANCE = 1e-9
PARTS = ("paths", "closed_loop", "variants", "ablation")


def _scenario(study, path=AFTER, **lmpc):
    sc = default_scenario(study)
    return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, meshcat=False),
                               lmpc=dataclasses.replace(sc.lmpc, qp_backend=path["qp_backend"], **lmpc))


@contextlib.contextmanager
def _recording(path):
    """Record every LinearMpc / NonlinearMpc call made inside (and run the NMPC in ``path``'s
    dynamics formulation and variable scaling)."""
    calls = {"lmpc": [], "nmpc": []}
    lmpc_solve, nmpc_solve, nmpc_init = LinearMpc.solve, NonlinearMpc.solve, NonlinearMpc.__init__

    def lmpc(self, x, u_c, x_ref, dock=None, warm_start=True):
        calls["lmpc"].append((np.array(x), np.array(u_c), np.array(x_ref), None if dock is None else np.array(dock)))
        return lmpc_solve(self, x, u_c, x_ref, dock=dock, warm_start=warm_start)

    def nmpc(self, x, u_c, x_ref, warm_start=True):
        calls["nmpc"].append((np.array(x), np.array(u_c), np.array(x_ref)))
        return nmpc_solve(self, x, u_c, x_ref, warm_start=warm_start)

    def init(self, params=None, options=None):
        options = NmpcOptions() if options is None else options
        nmpc_init(self, params, dataclasses.replace(options, **{k: path[k] for k in NMPC_KEYS}))

    LinearMpc.solve, NonlinearMpc.solve, NonlinearMpc.__init__ = lmpc, nmpc, init
    try:
        yield calls
    finally:
        LinearMpc.solve, NonlinearMpc.solve, NonlinearMpc.__init__ = lmpc_solve, nmpc_solve, nmpc_init


def _simulate(study, path):
    with _recording(path) as calls:
        sim = simulate_docking(_scenario(study, path))
    qp, ctl = sim["quadrotor"], sim["controller"]
    m = docking_metrics(sim["t"], sim["xq"], sim["xr"], sim["contact"], sim["dock_z"], qp.mass)
    summary = {"docked": m["docked"], "time_to_dock_s": m["time_to_dock_s"],
               "final_position_error_m": m["final_position_error_m"],
               "touchdown_relative_speed_mps": m["touchdown_relative_speed_mps"], "penetration_m": m["penetration_m"],
               "max_tilt_deg": m["max_tilt_deg"], "lmpc_step_ms": percentiles_ms(ctl.log["lmpc_ms"]),
               "lmpc_solver_ms": percentiles_ms(ctl.log["lmpc_solve_ms"]),
               "lmpc_osqp_iterations_median": float(np.median(ctl.log["lmpc_iterations"])),
               "nmpc_step_ms": percentiles_ms(ctl.log["nmpc_ms"]),
               "real_time_factor": sim["sim_time_s"] / sim["wall_s"], "simulated_s": sim["sim_time_s"],
               "wall_s": sim["wall_s"], "switch_time_s": ctl.log["switch_time"]}
    return sim, summary, calls


@contextlib.contextmanager
def _cpu_clocks():
    """Thread CPU time spent in OSQP's update and solve calls (the workspace's
    :class:`~drake_coop.lmi.osqp_native.NativeOsqp`), accumulated in the yielded dict: wall-clock
    times on a loaded machine include the time the process waits for a core, CPU times do not."""
    from drake_coop.lmi.osqp_native import NativeOsqp

    acc = {"update": 0.0, "solve": 0.0}
    update, solve = NativeOsqp.update, NativeOsqp.solve

    def timed(name, f):
        def call(self, *a, **k):
            t0 = time.thread_time()
            try:
                return f(self, *a, **k)
            finally:
                acc[name] += time.thread_time() - t0
        return call

    NativeOsqp.update, NativeOsqp.solve = timed("update", update), timed("solve", solve)
    try:
        yield acc
    finally:
        NativeOsqp.update, NativeOsqp.solve = update, solve


def _timed_solver(mpc, acc):
    """Accumulate the thread CPU time of ``mpc``'s QP solve (Drake's Solve or the workspace)."""
    solve_qp = mpc._solve_qp

    def call(*a, **k):
        t0 = time.thread_time()
        try:
            return solve_qp(*a, **k)
        finally:
            acc["qp"] += time.thread_time() - t0

    mpc._solve_qp = call


def _lmpc_paths(calls, repeats):
    """Replay the recorded LMPC calls through both paths, interleaved; wall and CPU times."""
    qp = QuadrotorParams()
    exact = LinearMpc(qp, LmpcOptions(solver="clarabel"))
    u_exact = np.array([exact.solve(x, u, r, dock=d, warm_start=False).u for x, u, r, d in calls])
    keys = ("step", "solve", "iters", "u", "cpu_step", "cpu_qp", "cpu_osqp_update", "cpu_osqp_solve")
    rows = {name: {k: [] for k in keys} for name in ("before", "after")}
    with _cpu_clocks() as osqp_acc:
        for rep in range(repeats):
            mpcs = {"before": LinearMpc(qp, LmpcOptions(qp_backend="drake")), "after": LinearMpc(qp, LmpcOptions())}
            accs = {name: {"qp": 0.0} for name in mpcs}
            for name, m in mpcs.items():
                _timed_solver(m, accs[name])
            for i, (x, u, r, d) in enumerate(calls):
                for name in (("before", "after") if i % 2 else ("after", "before")):
                    row, acc = rows[name], accs[name]
                    qp0, up0, so0 = acc["qp"], osqp_acc["update"], osqp_acc["solve"]
                    c0 = time.thread_time()
                    s = mpcs[name].solve(x, u, r, dock=d)
                    row["cpu_step"].append(1e3 * (time.thread_time() - c0))
                    row["cpu_qp"].append(1e3 * (acc["qp"] - qp0))
                    row["cpu_osqp_update"].append(1e3 * (osqp_acc["update"] - up0))
                    row["cpu_osqp_solve"].append(1e3 * (osqp_acc["solve"] - so0))
                    row["step"].append(s.step_ms), row["solve"].append(s.solve_ms), row["iters"].append(s.iterations)
                    if rep == 0:
                        row["u"].append(s.u)
    n = len(calls)
    out = {"calls": n, "repeats": repeats}
    counts = mpcs["after"]._workspace.screen_counts    # the last repeat's row screening
    out["screening_last_repeat"] = {"accepted_per_level": [a for a, _ in counts],
                                    "rejected_per_level": [r for _, r in counts]}
    for name, row in rows.items():
        step, solve, cpu = np.array(row["step"]), np.array(row["solve"]), np.array(row["cpu_step"])
        compiled = np.array(row["cpu_qp"]) if name == "before" else \
            np.array(row["cpu_osqp_update"]) + np.array(row["cpu_osqp_solve"])
        u = np.array(row["u"])
        out[name] = {"step_ms": percentiles_ms(step), "solver_call_ms": percentiles_ms(solve),
                     "step_median_ms_per_repeat": [float(np.median(step[k * n:(k + 1) * n])) for k in range(repeats)],
                     "cpu_step_ms": percentiles_ms(cpu),
                     "cpu_step_median_ms_per_repeat": [float(np.median(cpu[k * n:(k + 1) * n])) for k in range(repeats)],
                     "cpu_solver_call_ms_median": float(np.median(row["cpu_qp"])),
                     "cpu_python_share_ms_median": float(np.median(cpu - compiled)),
                     "osqp_iterations": {"median": float(np.median(row["iters"])), "mean": float(np.mean(row["iters"])),
                                         "p95": float(np.percentile(row["iters"], 95))},
                     "applied_input_error_vs_clarabel": {"max": float(np.abs(u - u_exact).max()),
                                                         "p99": float(np.percentile(np.abs(u - u_exact).max(axis=1), 99))}}
        if name == "after":
            out[name]["cpu_breakdown_ms_median"] = {
                "osqp_update": float(np.median(row["cpu_osqp_update"])),
                "osqp_solve": float(np.median(row["cpu_osqp_solve"])),
                "workspace_reading_program": float(np.median(np.array(row["cpu_qp"]) - compiled)),
                "lmpc_outside_workspace": float(np.median(cpu - np.array(row["cpu_qp"])))}
    ub, ua = np.array(rows["before"]["u"]), np.array(rows["after"]["u"])
    out["applied_input_after_minus_before"] = {"max_per_channel": np.abs(ua - ub).max(axis=0),
                                               "max": float(np.abs(ua - ub).max()),
                                               "median_of_step_max": float(np.median(np.abs(ua - ub).max(axis=1)))}
    for kind in ("step_ms", "cpu_step_ms"):
        out[f"{kind}_median_ratio_after_over_before"] = out["after"][kind]["median"] / out["before"][kind]["median"]
    out["blockwise"] = _blockwise(calls, repeats,
                                  {"before": lambda: LinearMpc(qp, LmpcOptions(qp_backend="drake")),
                                   "after": lambda: LinearMpc(qp, LmpcOptions())},
                                  lambda mpc, c: mpc.solve(c[0], c[1], c[2], dock=c[3]))
    return out


def _blockwise(calls, repeats, controllers, solve):
    """The same calls replayed path by path (all calls through one path, then the other, per
    repeat): as a controller runs, without the other path's data in the caches between steps.
    ``controllers``: path name -> a new controller; ``solve(controller, call)`` -> its solution."""
    wall, cpu = {name: [] for name in controllers}, {name: [] for name in controllers}
    for rep in range(repeats):
        for name, make in controllers.items():
            ctl = make()
            for c in calls:
                c0 = time.thread_time()
                s = solve(ctl, c)
                cpu[name].append(1e3 * (time.thread_time() - c0))
                wall[name].append(s.step_ms)
    out = {name: {"step_ms": percentiles_ms(wall[name]), "cpu_step_ms": percentiles_ms(cpu[name])} for name in wall}
    for base in wall:
        if base != "after":
            out[f"cpu_step_ms_median_ratio_after_over_{base}"] = (out["after"]["cpu_step_ms"]["median"]
                                                                  / out[base]["cpu_step_ms"]["median"])
    return out


def _nmpc(path, **kw):
    return NonlinearMpc(QuadrotorParams(), NmpcOptions(**{k: path[k] for k in NMPC_KEYS}, **kw))


def _nmpc_paths(calls, repeats):
    """Replay the recorded NMPC triggers through every path of ``NMPC_PATHS``, interleaved, each
    warm started from its own previous solution as in a run. In the first repeat every trigger is
    also solved from the same warm start at ``REFERENCE_TOLERANCE`` (unscaled): each path's
    trajectory error against that solution."""
    if not calls:
        return {"calls": 0}
    names = list(NMPC_PATHS)
    reference = _nmpc(NMPC_PATHS["unscaled"], tolerance=REFERENCE_TOLERANCE)
    rows = {name: {"step": [], "solve": [], "cpu": [], "X": [], "error": [], "ok": 0} for name in names}
    for rep in range(repeats):
        nms = {name: _nmpc(p) for name, p in NMPC_PATHS.items()}
        for i, c in enumerate(calls):
            for name in (names if (i + rep) % 2 else names[::-1]):
                row, guess = rows[name], nms[name]._guess        # solve() replaces, never mutates, it
                c0 = time.thread_time()
                s = nms[name].solve(*c)
                row["cpu"].append(1e3 * (time.thread_time() - c0))
                row["step"].append(s.step_ms), row["solve"].append(s.solve_ms)
                row["ok"] += s.success
                if rep == 0:                                     # from the same warm start, after the timing
                    reference._guess = guess
                    ref = reference.solve(*c)
                    row["X"].append(s.X)
                    row["error"].append(float(np.abs(s.X - ref.X).max()) if ref.success else np.nan)
    out = {"calls": len(calls), "repeats": repeats, "paths": NMPC_PATHS, "reference_tolerance": REFERENCE_TOLERANCE}
    for name, row in rows.items():
        step, solve, err = np.array(row["step"]), np.array(row["solve"]), np.array(row["error"])
        out[name] = {"step_ms": percentiles_ms(step), "solver_ms": percentiles_ms(solve),
                     "cpu_step_ms": percentiles_ms(row["cpu"]),
                     "python_outside_solver_ms_median": float(np.median(step - solve)), "successes": row["ok"],
                     "trajectory_error_vs_reference": {"median": float(np.nanmedian(err)), "max": float(np.nanmax(err)),
                                                       "references_solved": int(np.isfinite(err).sum())}}
    out["trajectory_after_minus_before_max"] = float(max(np.abs(a - b).max()
                                                         for a, b in zip(rows["after"]["X"], rows["before"]["X"])))
    for kind in ("step_ms", "cpu_step_ms"):
        for base in ("before", "unscaled"):
            out[f"{kind}_median_ratio_after_over_{base}"] = out["after"][kind]["median"] / out[base][kind]["median"]
    # the NMPC triggers path by path too (warm started as in the run)
    out["blockwise"] = _blockwise(calls, repeats, {name: (lambda p=p: _nmpc(p)) for name, p in NMPC_PATHS.items()},
                                  lambda mpc, c: mpc.solve(*c))
    return out


def _lmpc_variants(sim, n_steps):
    """Re-solve the LMPC on states of a recorded closed loop, in several ways."""
    qp = QuadrotorParams()
    dock_z = sim["dock_z"]
    idx = np.linspace(0, len(sim["t"]) - 1, n_steps).astype(int)
    out = {}
    for name, opts, warm, rebuild in (
            ("in_place_workspace_warm", LmpcOptions(), True, False),
            ("in_place_drake_osqp_warm", LmpcOptions(qp_backend="drake"), True, False),
            ("in_place_drake_osqp_cold", LmpcOptions(qp_backend="drake"), False, False),
            ("new_LinearMpc_every_step_drake_osqp", LmpcOptions(qp_backend="drake"), False, True),
            ("in_place_clarabel", LmpcOptions(solver="clarabel"), False, False)):
        mpc = LinearMpc(qp, opts)
        times, u = [], qp.hover_input()
        for i in idx:
            x, xr = sim["xq"][i], sim["xr"][i]
            t0 = time.perf_counter()
            if rebuild:
                mpc = LinearMpc(qp, opts)
            ref = align_yaw(target_horizon(xr, dock_z + 0.03, opts.dt, opts.horizon), x[YAW])
            sol = mpc.solve(x, u, ref, dock=target_horizon(xr, dock_z, opts.dt, opts.horizon)[:, POSITION],
                            warm_start=warm)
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
    starts = {"dock_proximity": None, "dock_long_range": None,
              "low_behind": (-1.2, 0.0, -0.45), "low_behind_left": (-0.8, 0.6, -0.35)}
    out = {}
    for name, start in starts.items():
        for label, kw in (("with", {}), ("without", OFF)):
            sc = _scenario("dock_proximity" if start is not None else name, **kw)
            if start is not None:
                sc = dataclasses.replace(sc, initial=DockInitial(tuple(start) + (0.0,) * 9, (0.0, 0.0, 0.0, 0.5, 0.0)),
                                         simulation=dataclasses.replace(sc.simulation, time_limit=8.0))
            sim = simulate_docking(sc)
            m = docking_metrics(sim["t"], sim["xq"], sim["xr"], sim["contact"], sim["dock_z"], sim["quadrotor"].mass)
            rel, _ = relative_states(sim["xq"], sim["xr"], sim["dock_z"])
            c = sim["contact"]
            first = np.nonzero(c[:, CONTACT_FORCE] > 0)[0]
            k = max(int(np.searchsorted(sim["t"], c[first[0], CONTACT_TIME], side="right")) - 1, 0) if first.size else -1
            out[f"{name}/{label}"] = {"docked": m["docked"], "time_to_dock_s": m["time_to_dock_s"],
                                      "touchdown_relative_speed_mps": m["touchdown_relative_speed_mps"],
                                      "offset_at_first_contact_m": float(np.hypot(*rel[k, HORIZONTAL])) if first.size
                                      else None, "penetration_m": m["penetration_m"]}
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="benchmarks/results/docking.json")
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    p.add_argument("--repeats", type=int, default=3, help="replays of the recorded calls (part 'paths')")
    p.add_argument("--lmpc-steps", type=int, default=150)
    p.add_argument("--nmpc-triggers", type=int, default=25)
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    doc = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                       "load_average_start": os.getloadavg()}, "before": BEFORE, "after": AFTER}
    for study in STUDIES:
        entry = doc.setdefault(study, {})
        if "paths" in args.parts or "variants" in args.parts:
            sim, entry["closed_loop_before"], calls = _simulate(study, BEFORE)
            if "paths" in args.parts:
                entry["lmpc_paths"] = _lmpc_paths(calls["lmpc"], args.repeats)
                entry["nmpc_paths"] = _nmpc_paths(calls["nmpc"], args.repeats)
            if "variants" in args.parts and study == "dock_proximity":
                doc["lmpc_variants_ms"] = _lmpc_variants(sim, args.lmpc_steps)
        if "closed_loop" in args.parts:
            entry["closed_loop_after"] = _simulate(study, AFTER)[1]
            if "closed_loop_before" not in entry:
                entry["closed_loop_before"] = _simulate(study, BEFORE)[1]
    if "variants" in args.parts:
        doc["nmpc_variants_ms"] = _nmpc_variants(args.nmpc_triggers)
    if "ablation" in args.parts:
        doc["approach_constraint_ablation"] = _approach_ablation()
    doc["machine"]["load_average_end"] = os.getloadavg()
    doc["targets"] = {"lmpc_median_ms": 1.0, "nmpc_median_ms": 10.0, "final_position_error_m": 0.05}
    text = json.dumps(to_jsonable(doc), indent=2)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    atomic_write_text(args.out, text + "\n")
    print(text)
    return doc


if __name__ == "__main__":
    main()
