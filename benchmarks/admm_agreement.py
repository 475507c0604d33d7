"""Compositional ADMM against the central SDP of the same decomposition, case by case.

For each case the central level (``method="central"``, ``decomposition="agents"``: the problem
ADMM solves) and ADMM's certified level per level form (``--levels``: ``inverse``, ``gamma2``;
:attr:`drake_coop.iqc.compositional.admm.AdmmOptions.level`) are computed, with their relative
difference, iterations, how ADMM stopped, its dual lower bound, the wall and CPU time and the load.
Cases (``--cases``, comma-separated):

* ``dense:SEED:N`` / ``dense:SEED:N:delay`` -- :func:`drake_coop.plants.random_uncertain_network`
  (a norm bound on every agent), with 0.1 s edge delays when ``delay`` is given: dense strongly
  connected networks, near their robust-stability limit with delays;
* ``path:N`` / ``random:N`` -- the teams of the scale study (``drake-coop nested scale``).

``--scaled``: the scaled set of (2.20) (ADMM's secant search on gamma, the central bisection).
Rows are written to the JSON file as they finish (atomically).

    python benchmarks/admm_agreement.py --out /tmp/admm_agreement.json \\
        --cases dense:6:3:delay,dense:2:5:delay,dense:3:6:delay,path:4,path:6,random:6
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

DEFAULT_CASES = ("dense:1:4,dense:1:4:delay,dense:2:5,dense:2:5:delay,dense:3:6,dense:3:6:delay,dense:7:5,"
                 "dense:7:5:delay,dense:6:3:delay,dense:20:4:delay,path:4,path:6,random:6")


def _system(case: str):
    from drake_coop.iqc import Uncertainty
    from drake_coop.iqc.norm_bound import NormBound
    from drake_coop.network import EdgeUncertainty

    p = case.split(":")
    if p[0] == "dense":
        from drake_coop.plants import random_uncertain_network

        coop = random_uncertain_network(int(p[2]), seed=int(p[1]))
        if len(p) > 3 and p[3] == "delay":
            coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.1))
        return coop, Uncertainty(("d", "v"), [NormBound()])
    if p[0] in ("path", "random") and len(p) == 2:
        from drake_coop.studies.nested.scale_run import scale_system
        from drake_coop.studies.registry import default_scenario

        return scale_system(default_scenario("nested-scale"), p[0], int(p[1])), None
    raise SystemExit(f"admm_agreement: unknown case {case!r} (dense:SEED:N[:delay], path:N, random:N)")


def run_case(case: str, levels, scaled: bool = False) -> dict:
    from drake_coop.iqc.compositional import compositional_performance
    from drake_coop.iqc.compositional.admm import AdmmOptions
    from drake_coop.lmi import SolveOptions

    opts = SolveOptions(backend="clarabel", fallback=False)
    coop, unc = _system(case)
    t0 = time.perf_counter()
    central = compositional_performance(coop, unc, options=opts, decomposition="agents", scaled=scaled)
    row = {"case": case, "n_agents": coop.n_agents, "central": central.gamma, "central_s": time.perf_counter() - t0,
           "admm": {}}
    for level in levels:
        t0, c0 = time.perf_counter(), time.process_time()
        res = compositional_performance(coop, unc, method="admm", options=opts, admm=AdmmOptions(level=level),
                                        scaled=scaled)
        row["admm"][level] = {
            "gamma": res.gamma, "verified": res.verified,
            "rel_to_central": (res.gamma - central.gamma) / central.gamma,
            "iterations": res.iterations, "stop": res.admm["stop"], "lower_bound": res.admm.get("lower_bound"),
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "load_average": list(os.getloadavg()), "notes": res.notes}
    return row


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", default=DEFAULT_CASES)
    p.add_argument("--levels", default="inverse,gamma2")
    p.add_argument("--scaled", action="store_true", help="the scaled set of (2.20) instead of the fixed set")
    p.add_argument("--out", default="benchmarks/results/admm_agreement.json")
    a = p.parse_args(argv)
    from drake_coop.report.atomic import atomic_write_text

    levels = [x.strip() for x in a.levels.split(",") if x.strip()]
    doc = {"benchmark": "admm_agreement", "python": platform.python_version(), "machine": platform.platform(),
           "cpus": os.cpu_count(), "levels": levels,
           "notion": "scaled" if a.scaled else "fixed", "rows": []}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for case in [c.strip() for c in a.cases.split(",") if c.strip()]:
        row = run_case(case, levels, a.scaled)
        doc["rows"].append(row)
        doc["worst_rel"] = {lv: max(r["admm"][lv]["rel_to_central"] for r in doc["rows"]) for lv in levels}
        atomic_write_text(out, json.dumps(doc, indent=1, default=float))
        print(f"{case:18s} central {row['central']:.6g}  " + "  ".join(
            f"{lv} {v['gamma']:.6g} ({v['rel_to_central']:+.1e}, {v['iterations']} it, {v['stop']}, {v['wall_s']:.0f} s)"
            for lv, v in row["admm"].items()), flush=True)
    print(f"worst relative excess over central: {doc['worst_rel']}; wrote {out}")


if __name__ == "__main__":
    sys.exit(main())
