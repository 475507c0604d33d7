"""Compositional certificates at scale: time and memory against N, the three bounds side by side.

Each (graph, N) row of ``drake-coop nested scale`` (:func:`drake_coop.studies.nested.scale_run.run_scale_row`)
runs in its own process, so that its peak resident memory is its own; rows are written to the JSON
file as they finish (atomically), and the log-log slope of time against N (from N = 50) is added per
graph.

    python benchmarks/compositional_scaling.py --agents 10,50,200,1000 --graphs path,random \\
        --out benchmarks/results/compositional_scaling.json

``--family``, ``--method``, ``--executor``, ``--admm-max-agents`` and ``--lumped-max-agents`` are the
scenario's fields of the same names; ``--f16-agents 50,200`` adds rows of the Table 2.4 F-16 agents
(their single-agent controllers computed once, kept beside the output as JSON).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np


def _row(args):
    from drake_coop.studies.nested.scale_run import run_scale_row
    from drake_coop.studies.registry import default_scenario, override_scenario

    graph, N, overrides, inner_file = args
    sc = override_scenario(default_scenario("nested-scale"), overrides)
    inner = None
    if inner_file is not None:    # a row of Table 2.4 F-16 agents, their single-agent controllers computed once
        from drake_coop.linear.serialize import system_from_dict

        inner = [system_from_dict(d) for d in json.loads(Path(inner_file).read_text())["controllers"]]
    t0, c0 = time.perf_counter(), time.process_time()
    row = run_scale_row(sc, graph, N, executor=sc.executor, inner=inner)
    row["wall_s"] = time.perf_counter() - t0
    # the row's CPU time (this process, all threads) and the load beside it: on a shared machine
    # the wall clock includes the time spent waiting for a core
    row["cpu_s"] = time.process_time() - c0
    row["load_average"] = list(os.getloadavg())
    row["peak_memory_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


def _inner(overrides, path: Path):
    """The F-16 agents' single-agent controllers (``f16_inner`` of the scenario), as plain data."""
    from drake_coop.studies.nested.scale_f16 import inner_controllers
    from drake_coop.studies.registry import default_scenario, override_scenario

    sc = override_scenario(default_scenario("nested-scale"), overrides)
    ck: dict = {}
    inner_controllers(sc, ck)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(ck["f16_inner"], default=float))
    tmp.replace(path)


def _slope(rows, graph, family=None):
    pts = [(r["n_agents"], r["time_s"]) for r in rows if r["graph"] == graph and r["n_agents"] >= 50
           and (family is None or (r.get("agents") == "f16") == (family == "f16"))]
    if len(pts) < 2:
        return None
    return float(np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", default="10,50,200,1000")
    p.add_argument("--graphs", default="path,random")
    p.add_argument("--family", default="mixed")
    p.add_argument("--method", default="central")
    p.add_argument("--executor", default="inline")
    p.add_argument("--admm-max-agents", default="10")
    p.add_argument("--lumped-max-agents", default="6")
    p.add_argument("--f16-agents", default="", help="rows of Table 2.4 F-16 agents at these N too (comma-separated)")
    p.add_argument("--out", default="benchmarks/results/compositional_scaling.json")
    a = p.parse_args(argv)
    overrides = {"family": a.family, "method": a.method, "executor": a.executor,
                 "admm_max_agents": a.admm_max_agents, "lumped_max_agents": a.lumped_max_agents}
    sizes = [int(x) for x in a.agents.split(",") if x.strip()]
    graphs = [g.strip() for g in a.graphs.split(",") if g.strip()]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"benchmark": "compositional_scaling", "python": platform.python_version(), "machine": platform.platform(),
           "cpus": os.cpu_count(), "overrides": overrides, "rows": []}
    ctx = mp.get_context("spawn")
    f16 = [int(x) for x in a.f16_agents.split(",") if x.strip()]
    inner_file = None
    if f16:
        inner_file = out.with_name(out.stem + "_f16_inner.json")
        if not inner_file.exists():
            with ctx.Pool(1) as pool:
                pool.apply(_inner, (overrides, inner_file))
    todo = [(g, N, None) for g in graphs for N in sizes] + [(g, N, inner_file) for g in graphs for N in f16]
    for g, N, inner in todo:
        load = os.getloadavg()[0]
        with ctx.Pool(1) as pool:
            row = pool.apply(_row, ((g, N, overrides, None if inner is None else str(inner)),))
        row["load_average_1min_at_start"] = load
        doc["rows"].append(row)
        doc["time_slope_from_50"] = {gg: _slope(doc["rows"], gg, "small") for gg in graphs}
        if f16:
            doc["time_slope_from_50_f16"] = {gg: _slope(doc["rows"], gg, "f16") for gg in graphs}
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1, default=float))
        tmp.replace(out)
        print(f"{g:6s} N={N:5d}{' F-16' if inner else ''}: compositional {row['bound_compositional']}, kappa {row.get('bound_kappa')}, "
              f"lumped {row.get('bound_lumped')}, {row['time_s']:.1f} s, {row['peak_memory_mb']:.0f} MB",
              flush=True)
    print(f"slopes of time against N (N >= 50): {doc['time_slope_from_50']}; wrote {out}")


if __name__ == "__main__":
    sys.exit(main())
