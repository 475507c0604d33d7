"""Benchmark of the biped's QPs in the CLOSED loop on MultibodyPlant, Drake's OsqpSolver against the workspace.

1. Walks ASLB on the plant (``drake_coop.systems.aslb_walk.walk_on_plant``, the walk study's
   settings) for ``--steps`` steps with the QPs on the persistent OSQP workspace
   (``drake_coop.biped.qp_backend``), recording every contact, swing and force QP call the closed
   loop makes (its inputs and its live timing).
2. Replays the recorded calls, in the loop's order, through fresh QP objects on both backends --
   Drake's ``OsqpSolver`` (set up on every solve, primal warm start only: the path before) and the
   workspace -- ``--repeats`` times, the backends interleaved so that both see the same load.
   Every call's wall and thread-CPU time, OSQP's own time, the time reading the program and
   updating the workspace, and the iterations are kept; the two backends' solutions are compared.
3. Writes ``benchmarks/results/biped_qp.json``: per QP and backend the median and p95 of wall and
   CPU time, where the p95 comes from (the slowest 5 % of the calls by horizon, iterations, time
   waiting for a core), the largest difference between the backends' solutions, the machine's load
   average, and the issue's targets beside the numbers (force QP p95 <= 2 ms, contact and swing
   medians <= 1 ms). The workspace's set-up (its first solve per horizon and slot: a one-time cost
   of a walk) is reported apart and left out of the medians and p95s; ``drake_before`` is Drake's
   OsqpSolver with the force QP's settings before this change (eps 1e-5), ``drake`` with today's.
   The QP timings are the solver call (``QpSolver.solve``: reading the program, updating the
   workspace, OSQP) with the solver's update methods called since the previous solve (the force
   QP's deferred writes of its new data; Drake: writing the bindings); ``call_cpu_*`` is the whole
   ``solve`` of the QP class (also building the program's data from the agents' terms), without
   the set-ups.

Run ``PYTHONPATH=. python benchmarks/biped_qp.py [--steps 24] [--repeats 3] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def _record(calls: list):
    """Wrap the three QP classes' solve methods to record each call's inputs and live timing."""
    from drake_coop.biped import contact_qp, force_qp, swing_qp

    originals = {}

    def wrap(cls, kind):
        orig = cls.solve
        originals[cls] = orig

        def solve(self, *args, **kw):
            out = orig(self, *args, **kw)
            calls.append((kind, args, kw, list(self.timings[-(out.n_solves if kind == "contact" else 1):])))
            return out

        cls.solve = solve

    wrap(force_qp.ForceQP, "force")
    wrap(contact_qp.ContactQP, "contact")
    wrap(swing_qp.SwingQP, "swing")
    return originals


def _restore(originals):
    for cls, fn in originals.items():
        cls.solve = fn


#: the force QP's OSQP settings before this change (Drake's OsqpSolver at eps 1e-5)
BEFORE_FORCE_OPTIONS = {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": 1, "adaptive_rho_interval": 25, "max_iter": 40000}


def _fresh(settings, backend):
    """New contact, swing and force QPs of a PhasePlanner with ``backend`` (``"drake_before"``: Drake's
    OsqpSolver with the force QP's settings before, the path the issue measured)."""
    from dataclasses import replace

    from drake_coop.biped.force_qp import ForceQP
    from drake_coop.biped.walking import PhasePlanner

    pl = PhasePlanner(replace(settings, qp_backend="drake" if backend == "drake_before" else backend))
    force = pl.fqp
    if backend == "drake_before":
        force = ForceQP(settings.dt, settings.mu, settings.weights, osqp_options=BEFORE_FORCE_OPTIONS, backend="drake")
    return {"contact": pl.cqp, "swing": pl.sqp, "force": force}


def _replay(calls, qps) -> dict:
    """Solve the recorded calls in order; per kind the timings and the solutions."""
    out = {k: {"timings": [], "solutions": [], "call_cpu_ms": []} for k in qps}
    for kind, args, kw, _ in calls:
        q = qps[kind]
        n0 = len(q.timings)
        c0 = time.thread_time()
        res = q.solve(*args, **kw)
        c1 = time.thread_time()
        out[kind]["timings"].extend(q.timings[n0:])
        if all(t.setup_ms == 0 for t in q.timings[n0:]):
            out[kind]["call_cpu_ms"].append(1e3 * (c1 - c0))
        if kind == "force":
            out[kind]["solutions"].append(np.r_[res.F.ravel(), res.tau_C.ravel(), res.tau_S.ravel()])
        elif kind == "contact":
            out[kind]["solutions"].append(np.r_[res.next_foothold, res.n1])
        else:
            out[kind]["solutions"].append(res.control_points.ravel())
    return out


def _stats(timings) -> dict:
    """Median and p95 of the calls without a workspace set-up (a one-time cost per horizon and slot,
    reported apart as ``setups`` / ``setup_median_ms``)."""
    if not timings:
        return {"n": 0}
    setups = [t.setup_ms for t in timings if t.setup_ms > 0]
    timings = [t for t in timings if t.setup_ms == 0] or timings
    extra = {"setups": len(setups), "setup_median_ms": float(np.median(setups)) if setups else 0.0}
    wall = np.array([t.wall_ms for t in timings])
    cpu = np.array([t.cpu_ms for t in timings])
    return {"n": int(wall.size), "wall_median_ms": float(np.median(wall)), "wall_p95_ms": float(np.percentile(wall, 95)),
            "cpu_median_ms": float(np.median(cpu)), "cpu_p95_ms": float(np.percentile(cpu, 95)),
            "solver_median_ms": float(np.median([t.solver_ms for t in timings])),
            "update_median_ms": float(np.median([t.update_ms for t in timings])),
            "iterations_median": float(np.median([t.iterations for t in timings])),
            "iterations_p95": float(np.percentile([t.iterations for t in timings], 95)), **extra}


def _tail(timings) -> dict:
    """Where the slowest 5 % (by wall time) of the calls come from."""
    timings = [t for t in timings if t.setup_ms == 0]
    if len(timings) < 20:
        return {}
    wall = np.array([t.wall_ms for t in timings])
    cut = np.percentile(wall, 95)
    slow = [t for t in timings if t.wall_ms >= cut]
    rest = [t for t in timings if t.wall_ms < cut]

    def share(ts, f):
        return float(np.mean([f(t) for t in ts])) if ts else None

    sizes = sorted({t.size for t in timings})
    return {"p95_ms": float(cut),
            "slow_calls": len(slow),
            "slow_wait_share": share(slow, lambda t: max(t.wall_ms - t.cpu_ms, 0.0) / t.wall_ms),
            "rest_wait_share": share(rest, lambda t: max(t.wall_ms - t.cpu_ms, 0.0) / t.wall_ms),
            "slow_iterations_median": float(np.median([t.iterations for t in slow])),
            "rest_iterations_median": float(np.median([t.iterations for t in rest])),
            "slow_cpu_median_ms": float(np.median([t.cpu_ms for t in slow])),
            "rest_cpu_median_ms": float(np.median([t.cpu_ms for t in rest])),
            "slow_update_median_ms": float(np.median([t.update_ms for t in slow])),
            "slow_share_by_size": {int(n): sum(t.size == n for t in slow) / len(slow) for n in sizes},
            "all_share_by_size": {int(n): sum(t.size == n for t in timings) / len(timings) for n in sizes},
            "cpu_p95_by_size_ms": {int(n): float(np.percentile([t.cpu_ms for t in timings if t.size == n], 95))
                                   for n in sizes}}


def main(argv=None) -> dict:
    from drake_coop.report import dumps
    from drake_coop.studies.walk import WalkScenario, closed_loop_options, gait_command, planner_settings
    from drake_coop.systems.aslb_walk import walk_on_plant

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=24)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "biped_qp.json"))
    args = ap.parse_args(argv)
    sc = WalkScenario()
    settings = planner_settings(sc.planner, steps=args.steps)
    load0 = os.getloadavg()
    calls: list = []
    originals = _record(calls)
    t0 = time.perf_counter()
    try:
        live = walk_on_plant(settings, closed_loop_options(sc), command=gait_command(sc))
    finally:
        _restore(originals)
    loop_s = time.perf_counter() - t0
    live_t = {k: [t for kind, _, _, ts in calls if kind == k for t in ts] for k in ("contact", "swing", "force")}
    reps = {"drake_before": [], "drake": [], "workspace": []}
    for _ in range(args.repeats):
        for backend in reps:
            reps[backend].append(_replay(calls, _fresh(settings, backend)))
    qps = {}
    for kind in ("contact", "swing", "force"):
        entry = {"live_closed_loop_workspace": _stats(live_t[kind])}
        for backend, runs in reps.items():
            ts = [t for r in runs for t in r[kind]["timings"]]
            call = [c for r in runs for c in r[kind]["call_cpu_ms"]]
            entry[backend] = {**_stats(ts), "tail": _tail(ts),
                              "call_cpu_median_ms": float(np.median(call)) if call else None,
                              "call_cpu_p95_ms": float(np.percentile(call, 95)) if call else None}
        a = reps["drake_before"][0][kind]["solutions"]
        b = reps["workspace"][0][kind]["solutions"]
        entry["max_solution_difference"] = float(max((np.max(np.abs(x - y)) for x, y in zip(a, b)), default=0.0))
        qps[kind] = entry
    per_plan = [sum(t.wall_ms for t in ts) for kind, _, _, ts in calls if kind == "contact"]
    qps["contact"]["workspace_per_plan_wall_median_ms"] = float(np.median(per_plan)) if per_plan else None
    w = {k: qps[k]["workspace"] for k in ("contact", "swing", "force")}
    doc = {"benchmark": "biped_qp", "python": platform.python_version(), "machine": platform.machine(),
           "cpus": os.cpu_count(), "load_average_start": list(load0), "load_average_end": list(os.getloadavg()),
           "steps": args.steps, "repeats": args.repeats, "closed_loop_wall_s": loop_s,
           "closed_loop": {k: live[k] for k in ("steps_walked", "fell", "forward_velocity_second_half_mps",
                                                "heading_error_deg", "lateral_drift_m_per_step")},
           "calls": {k: sum(kind == k for kind, _, _, _ in calls) for k in ("contact", "swing", "force")},
           "qp": qps,
           "targets": {"force_p95_wall_le_2ms": w["force"]["wall_p95_ms"] <= 2.0,
                       "force_p95_cpu_le_2ms": w["force"]["cpu_p95_ms"] <= 2.0,
                       "contact_median_wall_le_1ms": w["contact"]["wall_median_ms"] <= 1.0,
                       "swing_median_wall_le_1ms": w["swing"]["wall_median_ms"] <= 1.0}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(dumps(doc), encoding="utf-8")
    short = {k: {b: {m: round(v[b][m], 3) for m in ("wall_median_ms", "wall_p95_ms", "cpu_median_ms", "cpu_p95_ms")}
                 for b in reps} for k, v in qps.items()}
    print(json.dumps({"load": doc["load_average_start"], "qp": short, "targets": doc["targets"]}, indent=1))
    return doc


if __name__ == "__main__":
    main()
