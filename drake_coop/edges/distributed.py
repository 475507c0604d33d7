"""Distributed nominal H-inf edge-weight synthesis, Algorithm 4 of chapter 4.

Model and inequalities: :mod:`drake_coop.edges.distributed_model` (agents, synthetic agent cG,
neutral rates (4.12)-(4.13), (4.23)) and :mod:`drake_coop.edges.distributed_lmi` ((4.24) as
per-agent LMIs plus one cG block). What each number bounds:
:mod:`drake_coop.edges.distributed_certify`.

Algorithm 4 as implemented (in the gamma^2-scaled variables, g = gamma^2):

* Phase 1 -- with ``Upsilon0`` fixed, (4.45) is an LMI; minimize g with every rate free.
* loop 1 (index m, successive minimization) -- freeze cG's quadratic weight
  ``cZ22 = -Y11^`` at its current value (what (4.42) approximates), run loop 2, then re-optimize
  all rates, ``Y11`` included, at the new Upsilon (an exact LMI whose feasible set contains the
  loop-2 end point, so g cannot increase). Stop when one pass improves g by less than ``tol``.
* loop 2 (index k, sequential optimization) -- the convex-concave sequence (4.39)-(4.41) on cG's
  bilinear term ``Y12^' Upsilon`` by :func:`drake_coop.lmi.sequential_lmi` (inner convex
  approximations; optional proximal term on the edge weights), minimizing g directly.

In the dissertation loop 1 bisects on gamma because ``1/gamma^2`` multiplies the storage in
(4.17); in the scaled variables the level enters linearly, so it is minimized directly and
loop 1's "successive" layer updates cZ22 instead (monotone by construction, no bisection
bracket E to choose). Every iterate of both loops is checked against the original
(non-linearized) inequalities (4.24): each agent's block and cG's block by eigenvalues.

``objective="sound"`` (default) minimizes the certified bound on the lumped norm;
``objective="theorem"`` minimizes Theorem 4.3.2's gamma (cG's own channel included).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import CertificateError, OptionError
from drake_coop.edges.distributed_cliques import SyntheticForm, choose_cover
from drake_coop.edges.distributed_certify import DistributedCertificate, DistributedCertifier, rates_from_values
from drake_coop.edges.distributed_lmi import DEFAULT_MARGIN, EdgeSet, formulation
from drake_coop.edges.distributed_model import agent_margin, cooperative_blocks, synthetic_matrix
from drake_coop.edges.distributed_sparse import sparse_sequential
from drake_coop.edges.nominal import require_stable
from drake_coop.linear.norms import hinf_norm
from drake_coop.lmi import SolveOptions, sequential_lmi
from drake_coop.parallel import as_executor

__all__ = ["DistributedSynthesis", "synthesize_distributed"]


@dataclass
class DistributedSynthesis:
    """Result of Algorithm 4.

    ``bound_*``: Theorem 4.3.2's gamma (bounds ``max(||H||, ||Upsilon||_2)``);
    ``sound_bound_*``: distributed certificate of ``||F_L(G, Upsilon)||_inf``;
    ``true_norm_*``: that norm by the Hamiltonian method. ``iterations``: every iterate of every
    loop (index 0: Phase 1) with its objective and its check against (4.24). ``solve_s``: the SDP
    solver's own time; ``build_s``: model building (our LMI data and the MathematicalProgram);
    ``n_sdps``: SDPs solved; ``synthetic``: the form of cG's inequality used ("full" or "cliques").
    """

    upsilon_initial: np.ndarray
    upsilon: np.ndarray
    objective: str
    bound_initial: float
    bound_final: float
    sound_bound_initial: float
    sound_bound_final: float
    true_norm_initial: float
    true_norm_final: float
    iterations: list
    time_s: float
    solve_s: float
    converged: bool
    loop1_passes: int
    certificate: DistributedCertificate = field(repr=False, default=None)
    theorem_certificate: DistributedCertificate = field(repr=False, default=None)
    build_s: float = 0.0
    synthetic: str = "full"
    n_sdps: int = 0

    @property
    def gammas(self) -> list:
        return [it["gamma"] for it in self.iterations]

    def monotone(self, rel: float = 1e-6) -> bool:
        g = self.gammas
        return all(b <= a * (1 + rel) for a, b in zip(g, g[1:]))

    def all_feasible(self) -> bool:
        return all(it["feasible"] for it in self.iterations)

    def to_dict(self) -> dict:
        return {"upsilon_initial": self.upsilon_initial.tolist(), "upsilon_final": self.upsilon.tolist(),
                "objective": self.objective, "bound_initial": self.bound_initial, "bound_final": self.bound_final,
                "sound_bound_initial": self.sound_bound_initial, "sound_bound_final": self.sound_bound_final,
                "true_norm_initial": self.true_norm_initial, "true_norm_final": self.true_norm_final,
                "iterations": self.iterations, "time_s": self.time_s, "solve_s": self.solve_s,
                "build_s": self.build_s, "synthetic": self.synthetic, "n_sdps": self.n_sdps,
                "converged": self.converged, "loop1_passes": self.loop1_passes}


def _check_iterate(blocks, edges, values, y11, channel, executor, tol) -> dict:
    """The iterate against the original (4.24): agents' max eig, cG's max eig (both relative to their
    data's scale). Informational for loop-2 iterates (loop 1 re-certifies strictly)."""
    N = len(blocks)
    rates = rates_from_values(values, N, y11)
    Xs = [np.atleast_2d(values[f"X{i}"]) for i in range(N)]
    g = float(values["g"])
    U = edges.matrix(values["v"])
    ag = agent_margin(blocks, Xs, rates, g, executor)
    cg = synthetic_matrix(U, rates)
    scale = max(1.0, float(np.abs(cg).max()))
    cg_eig = float(np.linalg.eigvalsh(cg)[-1])
    ag_eig = max(ev for ev, _ in ag)
    x_min = min(x for _, x in ag)
    ch = float(np.linalg.norm(U, 2) ** 2 - g) if channel == "theorem" else -math.inf
    cg_ok = cg_eig <= tol * scale and ch <= tol * max(1.0, g)
    # the agents' blocks relative to their data's scale (the level, storages and rates)
    ag_scale = max([1.0, g] + [float(np.abs(X).max()) for X in Xs] + [float(np.abs(r.matrix).max()) for r in rates])
    ok = ag_eig <= tol * ag_scale and x_min >= -tol * ag_scale and cg_ok
    return {"agents_max_eig": ag_eig, "x_min_eig": x_min, "synthetic_max_eig": cg_eig,
            "channel_max_eig": ch if math.isfinite(ch) else None, "feasible": bool(ok),
            "synthetic_ok": bool(cg_ok)}


def _balance(values, edges, N) -> float:
    """``eps = ||Y12^|| / ||Upsilon||`` (the two convex terms of the "young" split of equal size)."""
    y = math.sqrt(sum(float(np.sum(np.atleast_2d(values[f"Y12_{i}"]) ** 2)) for i in range(N)))
    u = float(np.linalg.norm(np.asarray(values["v"], float)))
    if y <= 0 or u <= 0:
        return 1.0
    return float(min(max(y / u, 1e-6), 1e6))


def _record(history, kind, m, k, values, edges, check):
    g = float(values["g"])
    U = edges.matrix(values["v"])
    history.append({"phase": kind, "loop1": m, "loop2": k, "g": g, "gamma": math.sqrt(max(g, 0.0)),
                    "upsilon": np.asarray(U).tolist(), **check})


def synthesize_distributed(coop, upsilon0=None, *, topology=None, keep_row_sums: bool = True,
                           objective: str = "sound", options: SolveOptions | None = None, max_loop1: int = 10,
                           max_loop2: int = 40, tol: float = 1e-4, loop2_tol: float = 1e-5,
                           proximal: float = 0.0, margin: float = DEFAULT_MARGIN, split: str = "young",
                           executor=None, true_norms: bool = True,
                           synthetic: SyntheticForm = "auto") -> DistributedSynthesis:
    """Algorithm 4: distributed nominal H-inf edge-weight synthesis from ``upsilon0``.

    Parameters
    ----------
    coop : CooperativeSystem
        Agents of the form (4.4) (identical or not; spatial size n_z the same for all).
    upsilon0 : array_like, optional
        Start (default: ``coop.adjacency``); the lumped system must be stable there.
    topology : array_like of bool, optional
        Edges that may carry weight (default: the nonzero entries of ``upsilon0``); every other
        entry stays zero. Any digraph.
    keep_row_sums : bool
        Keep each row sum of ``upsilon0`` (row-normalized stays row-normalized, as in (4.48)).
        Without it, for stable agents, decoupling (Upsilon -> 0) is typically optimal.
    objective : {"sound", "theorem"}
        Which certified level the loops minimize (see the module docstring).
    split : {"young", "engine"}
        Convex-concave split of cG's bilinear term, see
        :func:`~drake_coop.edges.distributed_lmi.formulation`.
    proximal : float
        Weight of the engine's proximal term on the edge weights (0: off, the default). The
        engine writes it as one LMI of size ``n_edges + 1``, which for ``N(N-1)`` weights costs
        more than everything else (N = 16: 6 s instead of 0.2 s per step); the "young" split
        already regularizes the step by ``eps ||Upsilon - Upsilon_k||^2``.
    executor : Executor or spec, optional
        Runs the per-agent parts (block extraction, per-iterate agent checks, certificate
        re-verification); see :mod:`drake_coop.parallel`.
    true_norms : bool
        Compute the true lumped norms (Hamiltonian method) at the start and the end.
    synthetic : {"auto", "full", "cliques"}
        How cG's inequality is written: one block of size ``N n_z``, or one small block per node
        (its in-neighbours) tied by zero-sum exchange terms
        (:mod:`drake_coop.edges.distributed_cliques`; exact on chordal patterns such as the directed
        path, an inner approximation otherwise). "auto": per node when that costs at most an eighth of
        the full block (sparse graphs), else one block. Every certificate re-checks the full block.
    """
    t0 = time.perf_counter()
    if objective not in ("sound", "theorem"):
        raise OptionError(f"synthesize_distributed: objective must be one of ('sound', 'theorem'), "
                          f"got {objective!r}")
    U0 = np.asarray(coop.adjacency if upsilon0 is None else upsilon0, float)
    ex, owned = as_executor(executor)
    try:
        H0 = coop.with_adjacency(U0).performance_map()
        require_stable(H0, "synthesize_distributed", "Upsilon0")
        blocks = cooperative_blocks(coop, ex)
        edges = EdgeSet.from_adjacency(U0, topology, keep_row_sums)
        mask = edges.mask()
        cover = choose_cover(edges, blocks[0].n_z, synthetic)
        form_name = "full" if cover is None else "cliques"
        # one certifier per channel: the Upsilon-free part of (4.24) is formulated once for all of them
        certifiers = {ch: DistributedCertifier(blocks, mask, channel=ch, options=options, margin=margin, executor=ex,
                                               synthetic=form_name) for ch in ("sound", "theorem")}
        solve_s = build_s = 0.0
        n_sdps = 1
        history = []
        # ---------------- Phase 1: (4.45) with Upsilon0 given -> gamma0, X0, rates0
        cert0, vals = certifiers[objective].certify(U0, return_values=True)
        solve_s += cert0.solve_s
        build_s += cert0.build_s
        vals = dict(vals, v=edges.weights(U0))
        _record(history, "phase 1", 0, 0, vals, edges,
                _check_iterate(blocks, edges, vals, None, objective, ex, 1e-7))
        converged = False
        m = 0
        for m in range(1, max_loop1 + 1):
            g_before = float(vals["g"])
            N = len(blocks)
            y11 = [np.atleast_2d(vals[f"Y11_{i}"]) for i in range(N)]
            start = {k: val for k, val in vals.items() if k[0] in "XYgvR" and not k.startswith("Y11_")}
            start["v"] = np.asarray(start["v"], float).reshape(-1, 1)
            eps = _balance(start, edges, N)
            if split == "young":
                for i in range(N):
                    Y12 = np.atleast_2d(start[f"Y12_{i}"])
                    start[f"T{i}"] = Y12.T @ Y12 / eps
            form = formulation(blocks, edges, y11=y11, channel=objective, margin=margin, split=split, epsilon=eps,
                               cover=cover, node_bmis=cover is None)
            # ---------------- loop 2: sequential convex-concave optimization (4.39)-(4.41)
            checks = []
            if cover is None:
                seq = sequential_lmi(form, start, options=options, max_iter=max_loop2, tol=loop2_tol,
                                     proximal=proximal)
            else:  # cG per node: the same inner approximations, written node by node

                def check(values, y11=y11):
                    # as the engine's: the iterate must satisfy cG's original (non-linearized) block;
                    # the plain LMIs (agents, X_i > 0) hold to the solver's verified tolerance
                    checks.append(_check_iterate(blocks, edges, values, y11, objective, ex, 1e-7))
                    return checks[-1]["synthetic_ok"], checks[-1]["synthetic_max_eig"]

                seq = sparse_sequential(lambda p: form(p).objective, cover, edges, y11, eps, start, check,
                                        options=options, max_iter=max_loop2, tol=loop2_tol)
            solve_s += sum(it.solve_s for it in seq.iterates)
            build_s += sum(it.build_s for it in seq.iterates)
            n_sdps += len(seq.iterates) - 1 + (1 if seq.stopped else 0) + 1  # loop 2, then the loop-1 step
            for k, it in enumerate(seq.iterates[1:], start=1):
                chk = checks[k - 1] if checks else _check_iterate(blocks, edges, it.values, y11, objective, ex, 1e-7)
                _record(history, "loop 2", m, k, it.values, edges, chk)
            last = seq.final.values
            # ---------------- loop 1 step: all rates (Y11 too) re-optimized at the new Upsilon. The
            # solver meets ``v >= 0`` and the row sums only to its tolerance (weights of -1e-10 were
            # seen at N = 48): the iterate is projected back into the set (clipped, row sums restored)
            # and certified there, so every accepted point is a valid adjacency.
            U_m = edges.matrix(last["v"], clip=True)
            v_m = edges.weights(U_m)
            cert_m, vals_m = certifiers[objective].certify(U_m, return_values=True)
            solve_s += cert_m.solve_s
            build_s += cert_m.build_s
            if float(vals_m["g"]) <= float(last["g"]) * (1 + 1e-9):
                vals = dict(vals_m, v=v_m)
            else:  # solver round-off: keep the loop-2 rates at the projected point
                vals = dict(last, v=v_m, **{f"Y11_{i}": y for i, y in enumerate(y11)})
            _record(history, "loop 1", m, len(seq.iterates) - 1, vals, edges,
                    _check_iterate(blocks, edges, vals, None, objective, ex, 1e-7))
            if g_before - float(vals["g"]) <= tol * g_before:
                converged = True
                break
        U_fin = edges.matrix(vals["v"], clip=True)
        # ---------------- certified numbers at the start and at the reported (clipped) Upsilon
        sound0 = cert0 if objective == "sound" else certifiers["sound"].certify(U0)
        thm0 = cert0 if objective == "theorem" else certifiers["theorem"].certify(U0)
        sound1 = certifiers["sound"].certify(U_fin)
        thm1 = certifiers["theorem"].certify(U_fin)
        for c in (sound0, thm0, sound1, thm1):
            if not c.verify(ex):  # pragma: no cover - certify_distributed already verified
                raise CertificateError("synthesize_distributed: a final certificate does not verify")
        extra = [c for c in (sound0, thm0) if c is not cert0] + [sound1, thm1]
        solve_s += sum(c.solve_s for c in extra)
        build_s += sum(c.build_s for c in extra)
        n_sdps += len(extra)
        tn0 = tn1 = math.nan
        if true_norms:
            tn0 = hinf_norm(H0)
            tn1 = hinf_norm(coop.with_adjacency(U_fin).performance_map())
        return DistributedSynthesis(U0, U_fin, objective, thm0.gamma, thm1.gamma, sound0.gamma, sound1.gamma, tn0,
                                    tn1, history, time.perf_counter() - t0, solve_s, converged, m, sound1, thm1,
                                    build_s=build_s, synthetic=form_name, n_sdps=n_sdps)
    finally:
        if owned:
            ex.close()
