"""KYP grid SDP micro-benchmark on the 60-state lumped loop of Table 2.4 row 1.

The loop: ``F_l(G-hat, K_nom)`` of row 1 (directed path, N = 2, the robust single-agent K_rob
inside each agent, Mach 0.6), balanced, with the edge uncertainty of the lumped analysis; its
extended system at the scaled-set level ``gamma`` has 58 states and 8 channel inputs. It is
generated once (single-agent and lumped nominal synthesis, about a minute) and stored as JSON
(:mod:`drake_coop.linear.serialize`) in ``--loop`` (a temporary file; never committed); each tree
rebuilds the uncertainty (the defaults of Table 2.3) itself.

For each source tree (``--trees``: this checkout, and e.g. a ``git archive`` of the commit before
the change, so that before and after run in the same run, same moment) a subprocess times, on
that loop:

* ``grid_sdp``: one grid SDP of :mod:`drake_coop.iqc.kyp` at the start grid
  (``frequency_grid``): wall, model building (LmiProblem and MathematicalProgram), conic-data
  extraction of the clarabel backend, solver time, iterations, the margin t;
* ``kyp_margin``: the whole KYP analysis of one level (grid rounds, Hamiltonian checks, Riccati
  storage and certificate), with the number of grid SDPs;
* ``search``: ``robust_performance(..., scaled=True, search="kyp")`` on the loop (the lumped
  analysis of one Table 2.4 controller), its gamma and whether its certificate verifies.

Each is the median of ``--repeat`` runs. Writes JSON (``--out``).

    python benchmarks/kyp_grid.py --trees .,/tmp/base --out /tmp/kyp_grid.json

``--backends clarabel,drake-clarabel,csdp,scs`` (this checkout only) instead solves one and the same
grid SDP (:func:`drake_coop.iqc.kyp_sdp.grid_problem`; for CSDP with ``t >= -1e3``, see ``_solve_with``)
at each level of ``LEVELS`` with each backend through its MathematicalProgram: on its binding frequencies
after :func:`~drake_coop.iqc.kyp_sdp.grid_sdp`, and with ``--backend-grids binding,start`` also on the
whole start grid. Per backend: wall and solver time, iterations, status, the margin t and whether the
certificate re-verifies. Beside them clarabel on the relaxation with the real parts ``Re Phi(w) <= 0``
of the Hermitian blocks (half their size, not the grid SDP: about the cost of a Hermitian cone), and
clarabel's time per interior-point iteration on the first k blocks of the start grid (k = 1, 2, 4, 8, ...).
CSDP and SCS take minutes per SDP here.

    python benchmarks/kyp_grid.py --backends clarabel,drake-clarabel,csdp --out /tmp/kyp_backends.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drake_coop.report.atomic import atomic_write_text

LEVELS = (0.2, 0.12)


def _uncertainty():
    """The lumped edge uncertainty of row 1 (two agents, Table 2.3's defaults), built by the tree run."""
    from drake_coop.iqc.distributed import StackedUncertainty
    try:
        from drake_coop.plants.f16_cooperative import edge_uncertainty
    except ImportError:  # a tree before the layout issue
        from drake_coop.synthesis.cooperative import edge_uncertainty

    return StackedUncertainty([(edge_uncertainty(), 2, 2)] * 2, channel=("d", "v"))


def make_loop(path: Path) -> None:
    """Row 1's lumped closed loop with K_nom to ``path`` (JSON of the state-space model)."""
    from drake_coop.linear.serialize import system_to_dict
    from drake_coop.plants.f16_cooperative import edge_weights
    from drake_coop.studies.nested import table24
    from drake_coop.studies.registry import default_scenario
    from drake_coop.synthesis.coop_plants import g_hat
    from drake_coop.synthesis.robust import nominal_synthesis

    sc = default_scenario("nested-table24")
    Ks, _ = table24.single_agent_controller(sc)
    A = edge_weights(table24.table_graph("DP", 2, 1), sc.edge_weight)
    loop = table24.loop_of(sc)
    plant = g_hat(table24.build_agents(sc, Ks, A), A)
    K = nominal_synthesis(plant, _uncertainty(), backoff=loop.backoff,
                          reduction=loop.synthesis_reduction).controller
    H = plant.lft_lower(K, inputs="u", outputs="y")
    path.write_text(json.dumps(system_to_dict(H)))


def _measure(loop: Path, repeat: int) -> dict:
    """Run inside one tree (its drake_coop first on sys.path)."""
    import numpy as np

    import drake_coop.lmi.problem as problem
    from drake_coop.iqc import kyp, robust_performance
    from drake_coop.linear import StateSpace
    from drake_coop.lmi import SolveOptions

    try:
        from drake_coop.iqc.kyp_sdp import FrequencyPieces, grid_sdp
    except ImportError:  # the tree before the grid SDP's own module
        FrequencyPieces, grid_sdp = kyp._Pieces, kyp._grid_sdp
    try:
        from drake_coop.iqc.core import extended_system, level_scaled
        from drake_coop.linear.balance import balanced
    except ImportError:  # the tree before the IQC core module
        from drake_coop.iqc.analysis import extended_system
        from drake_coop.iqc.scaled import level_scaled
        from drake_coop.linear.balance import balance_states, balanced as _bal

        def balanced(G):
            return _bal(G, balance_states([(G.A, G.B, G.C)]))

    d = json.loads(loop.read_text())
    H = balanced(StateSpace(d["A"], d["B"], d["C"], d["D"], inputs=[tuple(g) for g in d["inputs"]],
                            outputs=[tuple(g) for g in d["outputs"]]))
    unc = _uncertainty()
    fast = SolveOptions(backend="clarabel", fallback=False)
    tally = {"sdps": 0, "program_s": 0.0, "extract_s": 0.0, "solve_s": 0.0, "iterations": 0}
    orig = problem.LmiProblem.solve

    def counted(self, options=None):
        r = orig(self, options)
        tally["sdps"] += 1
        tally["program_s"] += r.build_s
        tally["extract_s"] += r.info.get("setup_s", 0.0)
        tally["solve_s"] += r.solve_s
        tally["iterations"] += r.iterations
        return r

    problem.LmiProblem.solve = counted

    def run(f):
        for k in tally:
            tally[k] = 0 if isinstance(tally[k], int) else 0.0
        t0 = time.perf_counter()
        out = f()
        return time.perf_counter() - t0, dict(tally), out

    def median_of(f):
        runs = [run(f) for _ in range(repeat)]
        runs.sort(key=lambda r: r[0])
        wall, tal, out = runs[len(runs) // 2]
        return wall, tal, out, [r[0] for r in runs]

    res = {"levels": {}}
    for gamma in LEVELS:
        ext = level_scaled(extended_system(H, unc, ("w1", "z1"), v_scale=1.0 / gamma), gamma)
        pieces = FrequencyPieces(ext)
        grid = kyp.frequency_grid(ext.A)
        lam_lo = np.array([kyp.LAMBDA_MIN if a.requires_positive else 0.0 for a in ext.atoms])
        wall, tal, out, walls = median_of(lambda: grid_sdp(pieces, grid, lam_lo, fast))
        entry = {"states": ext.n_states, "channel_inputs": int(ext.B.shape[1]), "grid": int(grid.size) + 1,
                 "grid_sdp": {"wall_s": wall, "walls_s": walls, "t": float(out[0]), **tal,
                              "model_s": wall - tal["extract_s"] - tal["solve_s"]}}
        wall, tal, out, walls = median_of(lambda: kyp.kyp_margin(ext, options=fast))
        entry["kyp_margin"] = {"wall_s": wall, "walls_s": walls, "t": float(out[0]), "storage": out[2] is not None,
                               **tal}
        res["levels"][str(gamma)] = entry
    wall, tal, out, walls = median_of(lambda: robust_performance(H, unc, ("w1", "z1"), scaled=True, search="kyp",
                                                                 options=fast, rel_tol=1e-3, start=0.15))
    res["search"] = {"wall_s": wall, "walls_s": walls, "gamma": out.gamma, "verified": bool(out.certificate.verify()),
                     "probes": len(out.history), **tal}
    return res


def _solve_with(problem, backend: str, repeat: int) -> dict:
    """``problem`` solved by ``backend`` (no fallback), the median of ``repeat`` runs."""
    from drake_coop.errors import InfeasibleError
    from drake_coop.lmi import SolveOptions

    opts = SolveOptions(backend=backend, fallback=False, refine=backend != "clarabel")
    if backend == "csdp":
        # a lower bound on the margin, far below every margin here (|t| < 1): a free t is removed by Drake's
        # CSDP by a null-space computation first (minutes more). Only there: the same bound handed to
        # clarabel ended its start-grid SDP at level 0.12 after 29 iterations "Solved" at t 2.8 % low
        problem = problem.with_lmis([])
        problem.add_linear(problem.variables["t"].expr, ">=", -1e3, name="t >= -1e3")
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            res = problem.solve(opts)
        except InfeasibleError as exc:  # a failed solve (status and message), timed like the others
            runs.append({"wall_s": time.perf_counter() - t0, "status": f"failed: {str(exc)[:160]}"})
            continue
        runs.append({"wall_s": time.perf_counter() - t0, "solve_s": res.solve_s, "build_s": res.build_s,
                     "iterations": res.iterations, "status": res.status.name, "solver_status": res.solver_status,
                     "t": float(res.values["t"]), "verified": bool(res.certificate.verify()),
                     "worst_margin": float(res.certificate.worst)})
    runs.sort(key=lambda r: r["wall_s"])
    return {**runs[len(runs) // 2], "walls_s": [r["wall_s"] for r in runs]}


def _real_part_problem(pieces, omegas, lam_lo):
    """The relaxation ``Re Phi(w_i, lambda) + t I <= 0`` of the grid SDP on ``omegas`` (real m x m blocks in
    place of the 2m x 2m embeddings): timing only, a lower bound on the cost of a Hermitian cone."""
    import numpy as np
    import scipy.sparse as sp

    from drake_coop.iqc.kyp_sdp import grid_problem
    from drake_coop.lmi.affine import AffineMatrix
    from drake_coop.lmi.problem import LmiConstraint

    prob = grid_problem(pieces, [], lam_lo)  # the shared part alone
    S = pieces.stack(np.asarray(omegas, float)).real
    for i, w in enumerate(omegas):
        mats = S[:, i]
        n = mats.shape[1]
        G = AffineMatrix(-mats[0], sp.csr_matrix(-mats[1:].reshape(len(mats) - 1, n * n).T), prob)
        prob.lmis.append(LmiConstraint(f"Re w={w:.4g}", G, 0.0, "<="))
    return prob


def _backends(loop: Path, backends, grids, repeat: int) -> dict:
    """The grid SDPs of row 1's loop solved by each backend (module docstring, ``--backends``)."""
    import numpy as np

    from drake_coop.iqc import kyp
    from drake_coop.iqc.core import extended_system, level_scaled
    from drake_coop.iqc.kyp_sdp import FrequencyPieces, grid_problem, grid_sdp
    from drake_coop.linear import StateSpace
    from drake_coop.linear.balance import balanced
    from drake_coop.lmi import SolveOptions

    d = json.loads(loop.read_text())
    H = balanced(StateSpace(d["A"], d["B"], d["C"], d["D"], inputs=[tuple(g) for g in d["inputs"]],
                            outputs=[tuple(g) for g in d["outputs"]]))
    unc = _uncertainty()
    out = {"levels": {}}
    for gamma in LEVELS:
        ext = level_scaled(extended_system(H, unc, ("w1", "z1"), v_scale=1.0 / gamma), gamma)
        pieces = FrequencyPieces(ext)
        start = np.concatenate([kyp.frequency_grid(ext.A), [np.inf]])
        lam_lo = np.array([kyp.LAMBDA_MIN if a.requires_positive else 0.0 for a in ext.atoms])
        hint = {}
        grid_sdp(pieces, start[:-1], lam_lo, SolveOptions(backend="clarabel", fallback=False), hint=hint)
        sets = {"binding": np.asarray(hint["active"], float), "start": start}
        entry = {"states": ext.n_states, "channel_inputs": int(ext.B.shape[1]), "multipliers": len(ext.atoms)}
        for name in grids:
            pts = sets[name]
            prob = grid_problem(pieces, pts, lam_lo)
            row = {"frequencies": pts.tolist(), "blocks": sorted(c.size for c in prob.lmis),
                   "backends": {b: _solve_with(prob, b, repeat) for b in backends}}
            row["real_part_relaxation_clarabel"] = _solve_with(_real_part_problem(pieces, pts, lam_lo), "clarabel",
                                                               repeat)
            entry[name] = row
        per_it = {}
        k = 1
        while k <= start.size:
            r = _solve_with(grid_problem(pieces, start[:k], lam_lo), "clarabel", repeat)
            if r.get("iterations"):
                per_it[str(k)] = {"solve_s": r["solve_s"], "iterations": r["iterations"],
                                  "ms_per_iteration": 1e3 * r["solve_s"] / r["iterations"]}
            k *= 2
        entry["clarabel_per_iteration_by_blocks"] = per_it
        out["levels"][str(gamma)] = entry
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", default=".", help="comma-separated source trees (each holding drake_coop/)")
    ap.add_argument("--loop", default=str(Path(tempfile.gettempdir()) / "kyp_grid_row1_loop.json"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "kyp_grid.json"))
    ap.add_argument("--backends", help="comma-separated backends: solve the same grid SDPs with each (this tree)")
    ap.add_argument("--backend-grids", default="binding", help="binding and/or start (comma-separated)")
    ap.add_argument("--measure", help=argparse.SUPPRESS)  # internal: run in one tree, print JSON
    args = ap.parse_args(argv)
    loop = Path(args.loop)
    if args.measure:
        print(json.dumps(_measure(loop, args.repeat)))
        return None
    if args.repeat < 1:
        ap.error(f"--repeat: at least 1, got {args.repeat}")
    grids = [g for g in args.backend_grids.split(",") if g]
    if args.backends and (not grids or set(grids) - {"binding", "start"}):
        ap.error(f"--backend-grids: binding and/or start, got {args.backend_grids!r}")
    if args.backends is not None:
        from drake_coop.lmi import BACKENDS

        unknown = sorted(set(args.backends.split(",")) - set(BACKENDS))
        if unknown or not args.backends:
            ap.error(f"--backends: comma-separated names of {', '.join(BACKENDS)}; got {args.backends!r}")
    if not loop.exists():
        t0 = time.perf_counter()
        make_loop(loop)
        print(f"loop generated in {time.perf_counter() - t0:.1f} s: {loop}", flush=True)
    if args.backends:
        doc = {"benchmark": "kyp_grid backends", "loop": str(loop), "repeat": args.repeat,
               "load_avg": os.getloadavg(), **_backends(loop, args.backends.split(","), grids, args.repeat),
               "load_avg_end": os.getloadavg()}
        atomic_write_text(Path(args.out), json.dumps(doc, indent=1))
        return doc
    doc = {"benchmark": "kyp_grid", "loop": str(loop), "repeat": args.repeat, "load_avg": os.getloadavg(),
           "trees": {}}
    for tree in args.trees.split(","):
        root = str(Path(tree).resolve())
        env = {**os.environ, "PYTHONPATH": root}
        out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--measure", "1", "--loop", str(loop),
                              "--repeat", str(args.repeat)], env=env, cwd=root, capture_output=True, text=True)
        if out.returncode:
            doc["trees"][root] = {"error": out.stderr[-2000:]}
        else:
            doc["trees"][root] = json.loads(out.stdout.strip().splitlines()[-1])
        print(root, json.dumps(doc["trees"][root])[:600], flush=True)
    doc["load_avg_end"] = os.getloadavg()
    atomic_write_text(Path(args.out), json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main()
