"""Benchmark: lumped (Algorithm 1) vs distributed (Algorithm 4) nominal edge-weight synthesis as N grows,
on dense and on sparse graphs.

N copies of agent (4.46), rows normalized, every row sum and the topology kept (row-normalized stays
row-normalized, as (4.48)). Graphs (``--graphs``):

* ``dense``: fully populated, weights uniform in (0, 1) (seed ``--seed + N``), ``N(N - 1)`` edges;
* ``sparse``: :func:`drake_coop.graphs.random_in_degree`, in-degree 1..3 (seed ``--seed + N``), ``<= 3N`` edges;
* ``path``: the directed path ``0 -> 1 -> ... -> N-1`` (weight 1; node 0 has no in-edge). With one in-edge
  per row, keeping the row sums would leave nothing free: on the path the ``N - 1`` weights are free in
  [0, 1] (row sums not kept) for both methods.

Methods:

* ``lumped``: :func:`drake_coop.edges.synthesize_nominal` over
  ``ParametricAdjacency.from_edges(..., keep_row_sums=True)`` (one free weight per edge less one per row).
  One bounded-real LMI of size ``4N`` per step.
* ``distributed``: :func:`drake_coop.edges.synthesize_distributed` (``synthetic="auto"``: cG as one block of
  size ``2N``, or one small block per node on sparse graphs);
* ``distributed-full``: the same with ``synthetic="full"`` (cG as one block), for the comparison.

Both without the engine's proximal LMI. Each run is a spawned child process stopped after ``--time-cap``
seconds; a (graph, method) that hit the cap is skipped at larger N. Recorded per run: wall time of the
synthesis, the solver's time (``solve_s``) and model building (``build_s``) separately, the number of SDPs,
the certified bounds before and after, and -- outside the timed synthesis -- the true lumped H-inf norms
(Hamiltonian method) of the start and of the final weights with ``sound`` = every reported certified
bound >= its true norm (a bound below it is a bug). Then the log-log slope of time over N per (graph,
method), total and per SDP.

    python benchmarks/edges_scaling.py --out benchmarks/results/edges_scaling.json
    python benchmarks/edges_scaling.py --graphs sparse path --methods distributed --sizes 6 12 24 48 96
"""
from __future__ import annotations

import argparse
import datetime
import multiprocessing
import os
import platform
import queue
import time

import numpy as np

from drake_coop.report.atomic import atomic_write_text
from drake_coop.report.jsonable import dumps


def start_adjacency(graph: str, N: int, seed: int) -> np.ndarray:
    from drake_coop.graphs import directed_path, random_in_degree

    if graph == "dense":
        rng = np.random.default_rng(seed + N)
        U = rng.uniform(0.0, 1.0, (N, N))
        np.fill_diagonal(U, 0.0)
    elif graph == "sparse":
        U = random_in_degree(N, 3, seed + N, weight_range=(0.05, 1.0)).adjacency
    elif graph == "path":
        U = directed_path(N).adjacency
    else:
        raise ValueError(f"unknown graph {graph!r}")
    s = U.sum(axis=1, keepdims=True)
    return np.divide(U, s, out=np.zeros_like(U), where=s > 0)


def _true_norms(coop, U0, U1) -> tuple:
    from drake_coop.linear import hinf_norm

    t0 = time.perf_counter()
    a = hinf_norm(coop.with_adjacency(U0).performance_map())
    b = hinf_norm(coop.with_adjacency(U1).performance_map())
    return a, b, time.perf_counter() - t0


def run_lumped(graph: str, N: int, seed: int) -> dict:
    from drake_coop.edges import synthesize_nominal
    from drake_coop.graphs import ParametricAdjacency
    from drake_coop.network import CooperativeSystem
    from drake_coop.plants import chapter4_agent

    U0 = start_adjacency(graph, N, seed)
    edges = [(int(j), int(i)) for i, j in np.argwhere(U0 > 0)]
    keep = graph != "path"
    param = (ParametricAdjacency.from_edges(edges, N, keep_row_sums=True, row_sums=U0.sum(axis=1)) if keep
             else ParametricAdjacency.from_edges(edges, N, lower=0.0, upper=1.0))
    theta0 = param.theta_of(U0)
    coop = CooperativeSystem([chapter4_agent() for _ in range(N)], U0)
    t0 = time.perf_counter()
    r = synthesize_nominal(coop, param, theta0, proximal=0.0, true_norms=False)
    wall = time.perf_counter() - t0
    tn0, tn1, verify_s = _true_norms(coop, U0, r.adjacency)
    sdps = len(r.iterations) + (1 if r.stopped else 0)
    return {"time_s": wall, "solve_s": r.solve_s, "build_s": r.build_s, "sdps": sdps,
            "time_per_sdp_s": wall / max(sdps, 1), "gamma_initial": r.gamma_initial, "gamma_final": r.gamma,
            "true_norm_initial": tn0, "true_norm_final": tn1, "verify_s": verify_s,
            "sound": bool(r.gamma >= tn1 and r.gamma_initial >= tn0), "converged": r.converged,
            "n_params": param.n_params, "n_edges": len(edges)}


def _run_distributed(graph: str, N: int, seed: int, synthetic: str) -> dict:
    from drake_coop.edges.distributed import synthesize_distributed
    from drake_coop.network import CooperativeSystem
    from drake_coop.plants import chapter4_agent

    U0 = start_adjacency(graph, N, seed)
    coop = CooperativeSystem([chapter4_agent() for _ in range(N)], U0)
    t0 = time.perf_counter()
    r = synthesize_distributed(coop, true_norms=False, synthetic=synthetic, keep_row_sums=graph != "path")
    wall = time.perf_counter() - t0
    tn0, tn1, verify_s = _true_norms(coop, U0, r.upsilon)
    sound = (r.sound_bound_initial >= tn0 and r.sound_bound_final >= tn1 and r.bound_initial >= tn0
             and r.bound_final >= tn1)
    return {"time_s": wall, "solve_s": r.solve_s, "build_s": r.build_s, "sdps": r.n_sdps,
            "time_per_sdp_s": wall / max(r.n_sdps, 1), "synthetic": r.synthetic,
            "bound_initial": r.bound_initial, "bound_final": r.bound_final,
            "sound_bound_initial": r.sound_bound_initial, "sound_bound_final": r.sound_bound_final,
            "gamma_initial": r.sound_bound_initial, "gamma_final": r.sound_bound_final,
            "true_norm_initial": tn0, "true_norm_final": tn1, "verify_s": verify_s, "sound": bool(sound),
            "converged": r.converged, "loop1_passes": r.loop1_passes, "n_edges": int(np.count_nonzero(U0)),
            "all_iterates_feasible": r.all_feasible()}


def run_distributed(graph: str, N: int, seed: int) -> dict:
    return _run_distributed(graph, N, seed, "auto")


def run_distributed_full(graph: str, N: int, seed: int) -> dict:
    return _run_distributed(graph, N, seed, "full")


METHODS = {"lumped": run_lumped, "distributed": run_distributed, "distributed-full": run_distributed_full}
GRAPHS = ("dense", "sparse", "path")


def _child(method, graph, N, seed, q):
    try:
        q.put(("ok", METHODS[method](graph, N, seed)))
    except Exception as exc:  # reported, not raised: the benchmark goes on
        q.put(("error", f"{type(exc).__name__}: {exc}"))


def run_capped(method: str, graph: str, N: int, seed: int, cap: float) -> dict:
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(method, graph, N, seed, q))
    t0 = time.perf_counter()
    p.start()
    try:
        kind, payload = q.get(timeout=cap)
    except queue.Empty:
        kind, payload = "timeout", f"stopped after {cap:g} s"
    p.join(timeout=10)
    if p.is_alive():
        p.terminate()  # our own child, by its handle
        p.join()
    row = {"method": method, "graph": graph, "N": N, "status": kind, "elapsed_s": time.perf_counter() - t0}
    row.update(payload if kind == "ok" else {"detail": payload})
    return row


def growth(rows, key) -> float | None:
    pts = [(r["N"], r[key]) for r in rows if r["status"] == "ok" and r.get(key)]
    if len(pts) < 2:
        return None
    n, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(n, t, 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/edges_scaling.json")
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 12, 24, 48, 96])
    ap.add_argument("--graphs", nargs="+", default=list(GRAPHS), choices=GRAPHS)
    ap.add_argument("--methods", nargs="+", default=["lumped", "distributed"], choices=sorted(METHODS))
    ap.add_argument("--time-cap", type=float, default=600.0, help="seconds per run (child process stopped)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    doc = {"benchmark": "edges_scaling", "sizes": args.sizes, "graphs": args.graphs, "time_cap_s": args.time_cap,
           "seed": args.seed, "platform": {"python": platform.python_version(), "machine": platform.machine(),
                                           "cpus": multiprocessing.cpu_count()},
           "load_average_start": list(os.getloadavg()),
           "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "runs": []}
    capped = set()
    for N in sorted(args.sizes):
        for graph in args.graphs:
            for m in args.methods:
                if (graph, m) in capped:
                    row = {"method": m, "graph": graph, "N": N, "status": "skipped",
                           "detail": "hit the time cap (or failed) at a smaller N"}
                else:
                    row = run_capped(m, graph, N, args.seed, args.time_cap)
                    if row["status"] != "ok":
                        capped.add((graph, m))
                row["load_average"] = list(os.getloadavg())
                doc["runs"].append(row)
                print(f"N={N:3d} {graph:6s} {m:16s} {row['status']:8s} "
                      + (f"{row['time_s']:8.2f} s (solve {row['solve_s']:.2f}, build {row['build_s']:.2f}, "
                         f"{row['sdps']} SDPs)  gamma {row['gamma_initial']:.4f} -> {row['gamma_final']:.4f}  "
                         f"true {row['true_norm_initial']:.4f} -> {row['true_norm_final']:.4f}  sound {row['sound']}"
                         if row["status"] == "ok" else row.get("detail", "")), flush=True)
                doc["exponents"] = {f"{g}/{mm}": {
                    "time": growth([r for r in doc["runs"] if r["method"] == mm and r["graph"] == g], "time_s"),
                    "time_per_sdp": growth([r for r in doc["runs"] if r["method"] == mm and r["graph"] == g],
                                           "time_per_sdp_s")} for g in args.graphs for mm in args.methods}
                doc["all_sound"] = all(r.get("sound", True) for r in doc["runs"] if r["status"] == "ok")
                atomic_write_text(args.out, dumps(doc))
    print("growth exponents (log-log slope of time over N):", doc["exponents"])
    print("every certified bound >= its true norm:", doc["all_sound"])
    return doc


if __name__ == "__main__":
    main()
