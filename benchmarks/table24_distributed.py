"""The whole distributed Table 2.4 (14 rows, ``--lumped-max-agents 0``): wall and CPU time per source
tree, in one run, with every row's gammas, certificate checks and times.

For each source tree (``--trees``: this checkout and e.g. a ``git archive`` of main, so that before
and after run in the same session) and each repeat, a subprocess runs

    drake-coop nested table-2.4 --lumped-max-agents 0 --compositional-max-agents 0
        --lumped-check-max-agents 0 --simulate-rows , --executor process:2 --resume false

(``--executor`` and ``--rows`` can be changed; ``--schedules rows,batch`` runs each tree with each
``--schedule``) into a temporary folder and records its wall time,
the CPU time of it and its workers (user + system, ``resource.getrusage`` of the children), the load
average before and after, and from its ``results.json`` per row: ``time_s`` (the synthesis),
``check_s`` (the assembled certificates' checks), gamma_nom, gamma_rob and the checks' verdicts.
The trees alternate within each repeat. Writes JSON (``--out``) after every run.

    python benchmarks/table24_distributed.py --trees /tmp/main,. --repeat 3 --out /tmp/t24d.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 120.0  # issue 20: the whole distributed table


def _rows(results: Path) -> list:
    doc = json.loads(results.read_text())
    out = []
    for r in doc["rows"]:
        chk = r.get("certificate_check", {})
        out.append({"row": r["row"], "graph": r["graph"], "n_agents": r["n_agents"], "time_s": r.get("time_s"),
                    "check_s": r.get("check_s"), "gamma_nom": r.get("gamma_nom"), "gamma_rob": r.get("gamma_rob"),
                    "verified": {k: v.get("verified") for k, v in chk.items()},
                    "solved_agents": r.get("solved_agents"), "reused_agents": r.get("reused_agents")})
    return out


def _run(tree: str, executor: str, rows: str | None, schedule: str | None) -> dict:
    with tempfile.TemporaryDirectory(prefix="t24d-") as tmp:
        cmd = [sys.executable, "-m", "drake_coop.cli", "nested", "table-2.4", "--out", tmp, "--resume", "false",
               "--lumped-max-agents", "0", "--compositional-max-agents", "0", "--lumped-check-max-agents", "0",
               "--simulate-rows", ",", "--executor", executor]
        if rows:
            cmd += ["--rows", rows]
        if schedule:
            cmd += ["--schedule", schedule]
        env = {**os.environ, "PYTHONPATH": tree}
        load0 = os.getloadavg()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        run = {"tree": tree, "schedule": schedule, "wall_s": wall, "cpu_user_s": ru1.ru_utime - ru0.ru_utime,
               "cpu_system_s": ru1.ru_stime - ru0.ru_stime, "load_avg": [load0, os.getloadavg()],
               "returncode": p.returncode}
        if p.returncode:
            run["error"] = p.stderr[-3000:]
            return run
        rows_out = _rows(Path(tmp) / "results.json")
        batch = json.loads((Path(tmp) / "results.json").read_text()).get("batch")
        run.update(rows=rows_out, synthesis_s=sum(r["time_s"] or 0.0 for r in rows_out),
                   checks_s=sum(r["check_s"] or 0.0 for r in rows_out), batch=batch)
        return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", default=".", help="comma-separated source trees (each holding drake_coop/)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--executor", default="process:2")
    ap.add_argument("--rows", default=None, help="comma-separated rows (default: the scenario's 14)")
    ap.add_argument("--schedules", default="", help="comma-separated schedules to run each tree with (rows, batch; "
                                                    "default: the scenario's)")
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "table24_distributed.json"))
    args = ap.parse_args(argv)
    trees = [str(Path(t).resolve()) for t in args.trees.split(",")]
    doc = {"benchmark": "table24_distributed", "target_s": TARGET_S, "executor": args.executor, "rows": args.rows,
           "cpu_count": os.cpu_count(), "runs": []}
    out = Path(args.out)
    schedules = [x for x in args.schedules.split(",") if x] or [None]
    for _ in range(max(1, args.repeat)):
        for tree, schedule in [(t, s) for t in trees for s in schedules]:
            run = _run(tree, args.executor, args.rows, schedule)
            doc["runs"].append(run)
            out.write_text(json.dumps(doc, indent=1))
            print(tree, schedule, {k: run.get(k) for k in ("wall_s", "cpu_user_s", "synthesis_s", "checks_s", "batch",
                                                           "returncode")},
                  run.get("error", "")[-300:], flush=True)
    doc["median_wall_s"] = {}
    for tree, schedule in [(t, s) for t in trees for s in schedules]:
        walls = sorted(r["wall_s"] for r in doc["runs"]
                       if r["tree"] == tree and r["schedule"] == schedule and not r["returncode"])
        if walls:
            doc["median_wall_s"][f"{tree} {schedule or ''}".strip()] = walls[len(walls) // 2]
    out.write_text(json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main()
