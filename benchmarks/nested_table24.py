"""Table 2.4 timings: lumped vs distributed cooperative synthesis, distributed on 1 and 2 workers.

Writes JSON atomically (``--out``, default ``benchmarks/results/nested_table24.json``) after every
case, so an interrupted run keeps what it measured. The dissertation (MATLAB, Xeon E-2124G): 3360 s
lumped and 306.55 s distributed for the 3-vehicle directed graph (row 4), 922 s distributed for 10
vehicles (row 12). Distributed cases run without deduplication (every agent solved, the paper's
"one synthesis per agent"), and with it for reference.

Usage::

    python benchmarks/nested_table24.py --rows 1,4 --workers 1,2
    python benchmarks/nested_table24.py --rows 1,4 --methods lumped     # the lumped rows alone
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

PAPER = {1: {"lumped": 542.94, "distributed": 203.79}, 4: {"lumped": 3360.0, "distributed": 306.55},
         12: {"distributed": 922.3607}}


def main(argv=None):
    from drake_coop.parallel import get_executor
    from drake_coop.report.atomic import atomic_write_text
    from drake_coop.report.jsonable import dumps
    from drake_coop.studies.registry import default_scenario, override_scenario
    from drake_coop.studies.nested import table24

    logging.getLogger("drake").setLevel(logging.WARNING)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="1,4")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--no-lumped", action="store_true")
    ap.add_argument("--methods", default="lumped,distributed", help="which methods of each row (comma-separated)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "nested_table24.json"))
    args = ap.parse_args(argv)
    rows = [int(r) for r in args.rows.split(",")]
    workers = [int(w) for w in args.workers.split(",")]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"benchmark": "nested_table24", "paper_s": PAPER, "cases": []}
    t0 = time.perf_counter()
    sc0 = default_scenario("nested-table24")
    Ks, single = table24.single_agent_controller(sc0)
    doc["single_agent"] = single
    for row in rows:
        # timing only: no lumped IQC cross-check of the distributed rows (the assembled certificate is still verified)
        sc = override_scenario(sc0, {"rows": str(row), "dedupe": "false", "lumped_check_max_agents": "0"})
        methods = [m for m in sc.methods(row) if not (args.no_lumped and m == "lumped")
                   and m in args.methods.split(",")]
        for method in methods:
            for w in (workers if method == "distributed" else [1]):
                for dedupe in ((False, True) if method == "distributed" and w == workers[0] else (False,)):
                    scw = override_scenario(sc, {"dedupe": str(dedupe).lower()})
                    ex = get_executor("inline") if w == 1 else get_executor("process", workers=w)
                    try:
                        t = time.perf_counter()
                        entry, _ = table24.run_row(scw, row, method, Ks, ex)
                        wall = time.perf_counter() - t
                    finally:
                        ex.close()
                    case = {"row": row, "load_avg": list(os.getloadavg()), "graph": entry["graph"],
                            "n_agents": entry["n_agents"], "method": method,
                            "workers": w, "dedupe": dedupe, "wall_s": wall, "time_s": entry["time_s"],
                            "build_s": entry["build_s"], "gamma_nom": entry["gamma_nom"],
                            "gamma_rob": entry["gamma_rob"], "x_size": entry["x_size"],
                            "n_iterations": entry.get("n_iterations"),
                            "time_per_iteration_s": entry.get("time_per_iteration_s"),
                            "paper_s": PAPER.get(row, {}).get(method)}
                    if case["paper_s"]:
                        case["speedup_vs_paper"] = case["paper_s"] / wall
                        if case["time_per_iteration_s"]:  # the paper's time is an average per iteration (2.4)
                            case["speedup_vs_paper_per_iteration"] = case["paper_s"] / case["time_per_iteration_s"]
                    doc["cases"].append(case)
                    doc["total_s"] = time.perf_counter() - t0
                    atomic_write_text(out, dumps(doc))
                    print(case, flush=True)
    return doc


if __name__ == "__main__":
    main()
