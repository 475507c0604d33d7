"""Nested cooperative synthesis (dissertation 2.3.2, 2.3.3, 2.4.1.2; Tables 2.1 steps 10-12 and 2.2).

The cooperative plant
---------------------
Agent i is the robustly closed single agent H (Fig. 2.6): the F-16 short period with its
single-agent controller K_s (K_rob or K_nom of ``drake-coop nested single``) closed,
:func:`inner_loop`, ``T: [ref, n] -> alpha``. The cooperative level adds (:func:`cooperative_agent`,
the per-agent block of G_cons, Fig. 2.8, in the form (2.14)):

* spatial channel ``w -> z``: ``z = alpha``, ``w = sum_j a_ij z_j`` (2.12), duplicated from the
  agent's output as G_cons does;
* leader G_0 (Fig. 2.10): every agent receives the leader command ``r0``; its target is
  ``t = (1 - s_i) r0 + received``, ``s_i = sum_j a_ij`` (row sums <= 1), so vehicle 1 of a
  directed path (no incoming edges) tracks the leader alone, as 2.4.2 describes;
* edge uncertainty on the received signal (Table 2.3, multi-agent column):
  ``received = (1 + Delta_tau)(1 + eps delta(t)) w``, with ``Delta_tau = exp(-s tau) - 1``,
  ``tau in [0, max_delay]`` (2.56: 0.25, 0.5, 0.75 s; IQC for ``theta in [0, 1]``) and a slowly
  time-varying relative edge-weight perturbation ``|delta| <= 1``, ``|delta'| <= rate``. LFT form
  (exact, in series): ``v_s = eps w, d_s = delta v_s; v_tau = w + d_s, d_tau = Delta_tau v_tau;
  received = v_tau + d_tau``. Uncertainty channel ``d = [d_s; d_tau] <- v = [v_s; v_tau]``
  (:func:`edge_uncertainty`) with NormBound + SlowlyVarying (Pi_1, Pi_2) on the first block and
  NormBound(2) + ConstantDelay (Pi_1 scaled to the gain 2 of ``exp(-s tau) - 1``, Pi_3) on the second;
* cooperative control ``u``: a correction added to the inner reference, ``ref = t + u``
  (nested: u = 0 is the single-agent loop alone); measurement ``y = [t; alpha + W_n n]``;
* performance ``w1 = [r0; n] -> z1 = [W_p (W_ref t - alpha); W_u u]`` with the weights (2.53): every agent
  follows its own target through the model W_ref, as the single agent follows its reference (the robustly
  closed agents of Fig. 2.7 keep their performance outputs; ``tracking="target"``, below).

G_group (Fig. 2.7) is the stack of the agents (:meth:`CooperativeSystem.stacked`); G-hat (Fig. 2.9)
closes ``w = (A kron I) z`` and leaves ``d -> v`` (uncertainty), ``w1 -> z1`` (performance) and
``u -> y`` (control of all agents): :func:`g_hat`.

What each gamma bounds
----------------------
All gammas are *robust performance of level gamma over the scaled edge-uncertainty set*
Delta_{1/gamma} (2.19)-(2.26), the notion of ``drake-coop nested single``, from ``w1`` (all agents)
to ``z1`` (all agents) of the interconnected closed loop.

* Lumped (:func:`lumped_synthesis`): Table 2.1 steps 10-12, :func:`robust_synthesis` on G-hat;
  K_nom (no IQCs) and K_rob are both analysed by :func:`analyze` on the lumped closed loop.
* Distributed (:func:`distributed_synthesis`): Table 2.2. Per agent the plant G-bar^i (2.42) has
  the spatial output magnified by kappa (2.32); the per-agent certificate
  (:func:`mixed_robust_performance`) is the dissipation inequality with supply
  ``|w1|^2 - |z1|^2 / gamma^2 + |w|^2 - kappa^2 |z|^2`` (level gamma on performance, level one on
  the spatial channel). Summed over agents, with ``|w|^2 = |A_bb z|^2 <= kappa^2 |z|^2``, it is
  a certificate of the lumped LMI at the same gamma (block-diagonal storage, the agents' lambdas):
  the least common level, from ``max_i gamma_i`` up, at which every agent is certified bounds the
  lumped robust performance (the scaled-set notion is not monotone in the level for a fixed
  multiplier family, so ``max_i gamma_i`` itself can fail). :func:`assemble_certificate` builds that
  lumped certificate and :meth:`RobustCertificate.verify` re-checks it on the assembled closed loop
  (:mod:`drake_coop.synthesis.coop_certificates`).

Where the dissertation is ambiguous or wrong (choices made here)
-----------------------------------------------------------------
* Its distributed gamma is ``kappa ||H_zw||`` per agent (2.33) with unit level on the spatial
  channel. That certifies nothing about the cooperative performance unless it is below one, and
  "individually stable agents, hence robustly stable" (2.3.2.1) is false for cycles. We use the
  mixed-level supply above: sound for every gamma, and it needs ``kappa ||H_zw|| < 1``.
* The agent with unit-gain tracking has ``|H_zw(0)| = 1`` and ``kappa >= 1`` for unit edge
  weights, so no per-agent certificate can exist with weights 1: edge weights are
  ``design.edge_weight`` (0.25) and the leader gets the rest of each row.
* Pi_1 = diag(1, -1) is not valid for ``exp(-s tau) - 1`` (gain 2): NormBound(bound=2) is used.
  Pi_2 with ``phi = 1`` and ``H = 1/(s+1)`` needs ``rate <= 1.255`` (NOTES.md); rate 1 is used.
  The relative size of the topology variation (``eps``) is not given: 0.1.
* The dissertation's Psi_0 delay cover is replaced by our verified cover (:class:`ConstantDelay`).
* What alpha is compared with is not stated for the cooperative level. ``tracking="target"``
  (default): W_ref follows the agent's own target ``t``, the performance output the robustly
  closed single agent already has (Fig. 2.7 groups those agents). ``tracking="leader"``: W_ref
  follows r0 alone. That design does not track: in the per-agent plant G-bar^i the spatial input
  w is an independent disturbance, the controller sees only ``t = (1 - s_i) r0 + w`` and the H-inf
  optimum of ``|W_p (1 - g (1 - s_i))|^2 + |W_p g|^2`` at DC is ``g = (1 - s_i) / ((1 - s_i)^2 + 1)``
  (0.5 for a vehicle without neighbours; measured 0.50 / 0.42 / 0.41 on a directed path, every gamma
  ~8.5 whatever the inner loop). With "target" the same path tracks (DC 1.000-1.008), gamma 1.6-1.7.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError, DrakeCoopError, InfeasibleError, OptionError
from drake_coop.graphs.graph import as_adjacency
from drake_coop.iqc import ConstantDelay, NormBound, SlowlyVarying, Uncertainty
from drake_coop.iqc.analysis import RobustPerformance, _named, _storage_psd, extended_system
from drake_coop.iqc.scaled import scaled_feasible
from drake_coop.iqc.distributed import StackedUncertainty, kappa as kappa_of
from drake_coop.linear.lpv import GridLPV, Parameter
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions, bisect
from drake_coop.lmi.bisection import bisect_from
from drake_coop.network.cooperative import CooperativeSystem
from drake_coop.parallel import as_executor
from drake_coop.plants.f16_weights import F16_WEIGHTS
from drake_coop.synthesis.reconstruct import balance_states, balanced
from drake_coop.synthesis.robust import analyze, best_of, nominal_synthesis, robust_synthesis

__all__ = ["CooperativeDesign", "inner_loop", "cooperative_agent", "edge_uncertainty", "edge_weights", "g_group",
           "g_hat", "lumped_synthesis", "distributed_synthesis", "mixed_robust_performance"]


@dataclass(frozen=True)
class CooperativeDesign:
    """Settings of the cooperative level (module docstring for their meaning)."""

    edge_weight: float = 0.25
    max_delay: float = 1.0
    delay_order: int = 2
    topology_variation: float = 0.1
    rate_bound: float = 1.0
    nu: float = 1.0
    phi: float = 1.0
    max_iter: int = 6
    patience: int = 2
    rel_tol: float = 1e-3
    backoff: float = 1e-2
    analysis_tol: float = 1e-3
    tracking: str = "target"
    #: synthesis on the balanced truncation of each synthesis plant (Hankel singular values below this
    #: times the largest removed; :func:`drake_coop.linear.reduction.balanced_truncation`), every gamma
    #: from the IQC analysis of the full closed loop. The robustly closed F-16 agents have two states
    #: each at ~1e-8; None: the full plants
    synthesis_reduction: float | None = 1e-7
    #: the lumped loop's step 9 (:func:`~drake_coop.synthesis.robust.robust_synthesis`'s ``handoff``).
    #: None (the analysis' multipliers): on G-hat the analysis keeps the norm-bound weight large, and
    #: the handoff's largest one runs to its cap (1e6) and costs KYP rounds (Table 2.4 row 1 lumped:
    #: 0.1277 / 0.1131 in 58 s without, 0.1277 / 0.1148 in 834 s with 0.02, one handoff 765 s). The
    #: distributed loop always keeps its mixed-level analysis' own multipliers
    handoff: float | None = None

    def __post_init__(self):
        if self.tracking not in ("target", "leader"):
            raise OptionError(f"CooperativeDesign: tracking must be 'target' or 'leader', got {self.tracking!r}")
        if self.handoff is not None and not (0 < self.handoff < 1):
            raise DimensionError(f"CooperativeDesign: handoff must be None or in (0, 1), got {self.handoff}")
        if self.synthesis_reduction is not None and not (0 <= self.synthesis_reduction < 1):
            raise DimensionError(f"CooperativeDesign: synthesis_reduction must be None or in [0, 1), got "
                                 f"{self.synthesis_reduction}")
        if not (self.edge_weight > 0 and self.max_delay > 0 and self.topology_variation >= 0):
            raise DimensionError(f"CooperativeDesign: need edge_weight > 0, max_delay > 0, topology_variation >= 0; "
                                 f"got {self.edge_weight}, {self.max_delay}, {self.topology_variation}")


# ---------------------------------------------------------------------------------------------- plants
def inner_loop(P: StateSpace, K: StateSpace) -> StateSpace:
    """The robustly closed single agent (Fig. 2.6): ``[ref, n] -> alpha`` of the short period ``P``
    (input ``u``, output ``y = alpha``) with the single-agent controller ``K`` (reads
    ``[ref, alpha + W_n n]``). States ``[x_P; x_K]``."""
    if P.n_inputs != 1 or P.n_outputs != 1 or K.n_inputs != 2 or K.n_outputs != 1:
        raise DimensionError(f"inner_loop: need a SISO plant and a 2-input 1-output controller, got {P.shape}, "
                             f"{K.shape}")
    n = P.n_states
    O = StateSpace(P.A, np.hstack([np.zeros((n, 2)), P.B]), np.vstack([P.C, np.zeros((1, n)), P.C]),
                   [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, F16_WEIGHTS["W_n"], 0.0]],
                   inputs={"ref": 1, "n": 1, "u": 1}, outputs={"alpha": 1, "ym": 2})
    return O.lft_lower(K, inputs="u", outputs="ym").copy(name="H (closed single agent)")


def cooperative_agent(T: StateSpace, row_sum: float, design: CooperativeDesign = CooperativeDesign(),
                      name: str = "") -> StateSpace:
    """G-hat^i in the form (2.14): inputs ``d (2), w (1), w1 = [r0, n], u``; outputs ``v (2),
    z = alpha, z1 = [W_p (W_ref t - alpha), W_u u], y = [t, alpha + W_n n]`` (module docstring).

    Examples
    --------
    >>> T = StateSpace([[-1.0]], [[1.0, 0.0]], [[1.0]], inputs={"ref": 1, "n": 1}, outputs={"alpha": 1})
    >>> G = cooperative_agent(T, 0.25)
    >>> dict(G.inputs), dict(G.outputs), G.n_states
    ({'d': 2, 'w': 1, 'w1': 2, 'u': 1}, {'v': 2, 'z': 1, 'z1': 2, 'y': 2}, 4)
    """
    if not 0.0 <= row_sum <= 1.0 + 1e-12:
        raise DimensionError(f"cooperative_agent {name}: the row sum of the adjacency must be in [0, 1] (the leader "
                             f"gets 1 - row sum), got {row_sum}")
    if np.any(np.abs(T.D) > 0):
        raise DimensionError("cooperative_agent: the inner loop must be strictly proper (alpha = C x)")
    eps, s = float(design.topology_variation), float(row_sum)
    nT = T.n_states
    BTr, BTn, CT = T.B[:, [0]], T.B[:, [1]], T.C
    wn, zeta = 3.0, F16_WEIGHTS["W_ref"][1][1] / 6.0
    Ar, Br, Cr = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]]), np.array([[0.0], [1.0]]), np.array([[wn**2, 0.0]])
    Aw, Bw, Cw, Dw = -5.0, 1.0, 47.5, 0.5  # W_p = 0.5 + 47.5 / (s + 5)
    Wn, Wu = F16_WEIGHTS["W_n"], F16_WEIGHTS["W_u"]
    # inputs [d_s, d_tau, w, r0, n, u]; the inner reference ref = t + u, t = d_s + d_tau + w + (1 - s) r0
    ref = np.array([[1.0, 1.0, 1.0, 1.0 - s, 0.0, 1.0]])
    n = nT + 3
    A = np.zeros((n, n))
    A[:nT, :nT] = T.A
    A[nT:nT + 2, nT:nT + 2] = Ar
    A[nT + 2, :nT] = -Bw * CT[0]
    A[nT + 2, nT:nT + 2] = Bw * Cr[0]
    A[nT + 2, nT + 2] = Aw
    B = np.zeros((n, 6))
    B[:nT] = BTr @ ref
    B[:nT, 4:5] += BTn
    # the model W_ref follows the agent's target t (its own reference, as the single agent's z does) or, with
    # tracking="leader", the leader command alone (module docstring: that design does not track)
    B[nT:nT + 2] = Br @ (ref - np.eye(6)[[5]]) if design.tracking == "target" else Br @ np.eye(6)[[3]]
    C = np.zeros((7, n))
    D = np.zeros((7, 6))
    D[0, 2] = eps                               # v_s = eps w
    D[1, [0, 2]] = 1.0                          # v_tau = w + d_s
    C[2, :nT] = CT[0]                           # z = alpha
    C[3, :nT], C[3, nT:nT + 2], C[3, nT + 2] = -Dw * CT[0], Dw * Cr[0], Cw   # W_p (W_ref t - alpha)
    D[4, 5] = Wu                                # W_u u
    D[5] = ref[0] - np.eye(6)[5]                # t
    C[6, :nT], D[6, 4] = CT[0], Wn              # alpha + W_n n
    states = [f"H.{k}" for k in range(nT)] + ["W_ref.x1", "W_ref.x2", "W_p.x"]
    return StateSpace(A, B, C, D,
                      inputs={"d": 2, "w": 1, "w1": 2, "u": 1}, outputs={"v": 2, "z": 1, "z1": 2, "y": 2},
                      states=states, name=name or "cooperative agent")


def edge_uncertainty(design: CooperativeDesign = CooperativeDesign()) -> StackedUncertainty:
    """The multi-agent IQCs of Table 2.3 on one agent's channel ``d = [d_s; d_tau] <- v``."""
    sv = Uncertainty(("d", "v"), [NormBound(), SlowlyVarying(design.rate_bound, nu=design.nu, phi=design.phi)])
    dl = Uncertainty(("d", "v"), [NormBound(bound=2.0), ConstantDelay(design.max_delay, order=design.delay_order)])
    return StackedUncertainty([(sv, 1, 1), (dl, 1, 1)], channel=("d", "v"))


def edge_weights(topology, weight: float) -> np.ndarray:
    """The weighted adjacency ``weight * topology``; refuses row sums above one."""
    A = float(weight) * (as_adjacency(topology, what="topology") != 0)
    if A.sum(axis=1).max() > 1.0 + 1e-12:
        raise DimensionError(f"edge_weights: weight {weight} gives row sums up to {A.sum(axis=1).max():.3g} > 1; "
                             "the leader needs 1 - row sum >= 0")
    return A


def _coop(agents, A) -> CooperativeSystem:
    return CooperativeSystem(agents, A, performance=("w1", "z1"), spatial=("w", "z"), name="cooperative system")


def g_group(agents) -> StateSpace:
    """G_group (Fig. 2.7): the agents stacked without interconnection (groups ``w[i]`` ...)."""
    return _coop(agents, np.zeros((len(agents), len(agents)))).stacked()


def _flat(S: StateSpace, outputs, inputs, name) -> StateSpace:
    sub = S.subsystem(outputs=outputs, inputs=inputs)
    return sub.regroup(inputs={g: sub.input_size(g) for g in inputs},
                       outputs={g: sub.output_size(g) for g in outputs}).copy(name=name)


def g_hat(agents, A) -> StateSpace:
    """G-hat (Fig. 2.9): ``w = (A kron I) z`` closed; flat groups ``d, w1, u`` / ``v, z1, y``
    (agent-major inside each group; states agent 1, agent 2, ...)."""
    return _flat(_coop(agents, A).lumped(), ["v", "z1", "y"], ["d", "w1", "u"], "G-hat")


def _grid(items, machs):
    """A GridLPV over Mach from per-point systems, or the system itself for one point."""
    if len(machs) == 1:
        return items[0]
    return GridLPV([Parameter("M", tuple(float(m) for m in machs))], {(float(m),): s for m, s in zip(machs, items)})


def _points(plant):
    return [plant.grid_system(*p) for p in plant.points] if isinstance(plant, GridLPV) else [plant]


# ---------------------------------------------------------------------------------------------- lumped
def _warm_started(analysis):
    """``analysis(plant, K, start)`` as ``(plant, K) -> (gamma, lambdas, results)`` that starts each
    search at the previous call's (finite) level: K_nom's, then each robust iterate's."""
    last = [None]

    def ana(p, K):
        out = analysis(p, K, last[0])
        if math.isfinite(out[0]):
            last[0] = out[0]
        return out

    return ana


def lumped_synthesis(agents_per_point, A, machs, design: CooperativeDesign = CooperativeDesign(),
                     options: SolveOptions | None = None, progress=None) -> dict:
    """Table 2.1 steps 10-12: K_nom and K_rob on G-hat, both analysed by :func:`analyze`.

    ``agents_per_point[k]`` is the list of N agents at Mach ``machs[k]``.
    """
    tb = time.perf_counter()
    N = len(agents_per_point[0])
    unc = StackedUncertainty([(edge_uncertainty(design), 2, 2)] * N, channel=("d", "v"))
    plant = _grid([g_hat(ag, A) for ag in agents_per_point], machs)
    build = time.perf_counter() - tb
    t0 = time.perf_counter()
    ana = _warm_started(lambda p, K, start: analyze(p, K, unc, ("w1", "z1"), options=options or FAST,
                                                     rel_tol=design.analysis_tol, start=start))
    kn = nominal_synthesis(plant, unc, backoff=design.backoff, options=options, reduction=design.synthesis_reduction)
    g_nom, lam_nom, res_nom = ana(plant, kn.controller)
    t_nom = time.perf_counter() - t0
    rob = robust_synthesis(plant, unc, ("w1", "z1"), max_iter=design.max_iter, rel_tol=design.rel_tol,
                           backoff=design.backoff, options=options, analysis_tol=design.analysis_tol,
                           patience=design.patience, progress=progress, analysis=ana,
                           reduction=design.synthesis_reduction, handoff=design.handoff)
    ref = _points(plant)[0]
    g_rob, K_rob, src = best_of(rob, g_nom, kn.controller)
    return {"method": "lumped", "gamma_nom": g_nom, "gamma_rob": g_rob, "K_nom": kn.controller,
            "K_rob": K_rob, "k_rob_source": src, "gamma_rob_loop": rob.gamma, "history": rob.history, "lambda_rob": rob.lambdas, "lambda_nom": lam_nom,
            "x_size": ref.n_states + 4 * N, "build_s": build, "time_nominal_s": t_nom, "time_robust_s": rob.time_s,
            "time_s": build + t_nom + rob.time_s, "plant": plant, "uncertainty": unc,
            "analysis_build_s": sum(r.build_s for r in res_nom), "analysis_solve_s": sum(r.solve_s for r in res_nom)}


# ---------------------------------------------------------------------------------- distributed pieces
def _spatial_output(G: StateSpace, kap: float) -> StateSpace:
    """G-bar^i (2.42) with merged groups: ``p = [w1; w]``, ``q = [z1; kappa z]``."""
    sub = G.subsystem(outputs=["v", "z1", "z", "y"], inputs=["d", "w1", "w", "u"])
    g = np.ones((sub.n_outputs, 1))
    g[sub.output_slice("z")] = kap
    sub = sub.scale_outputs(g)
    return sub.regroup(inputs={"d": 2, "p": 3, "u": 1}, outputs={"v": 2, "q": 3, "y": 2})


def _at_level(G: StateSpace, gamma_scale: float) -> StateSpace:
    """The synthesis plant at the current level: ``q = [z1; gamma kappa z]``, so that a uniform
    H-inf level gamma is the mixed-level supply of :func:`mixed_robust_performance`."""
    g = np.ones((G.n_outputs, 1))
    g[G.output_slice("q").stop - 1] = gamma_scale
    return G.scale_outputs(g)


def _mixed_feasible(H, unc, gamma, x_psd, options, stats=None, history=None):
    """The mixed-level supply's feasibility LMI at ``gamma`` (z1 at level gamma, the spatial row
    at level one): :func:`drake_coop.iqc.scaled.scaled_feasible` with one unit row; the
    certificate or None."""
    w = scaled_feasible(H, unc, ("p", "q"), gamma, options=options, margin=1e-7, x_psd=x_psd, unit_rows=1,
                        stats=stats, history=history)
    return w[0] if w is not None else None


#: bisection steps: clarabel without the fallback chain (an infeasible level is refused in ~0.8 s instead of
#: ~5 s through the fallbacks; a level clarabel cannot solve counts as infeasible, which only raises gamma)
FAST = SolveOptions(backend="clarabel", fallback=False)


def mixed_robust_performance(H: StateSpace, unc, *, options: SolveOptions | None = None, rel_tol: float = 1e-3,
                             gamma_max: float = 1e3, start: float | None = None,
                             search: str = "auto") -> RobustPerformance:
    """Per-agent certificate of Table 2.2 step 18: the smallest gamma with
    ``V' + IQC(v / gamma, d) + |z1|^2 / gamma^2 + |kappa z|^2 - |w1|^2 - |w|^2 < 0`` for the closed
    loop ``H`` (inputs ``d, p = [w1; w]``, outputs ``v, q = [z1; kappa z]``). gamma = inf when no
    level up to ``gamma_max`` is certified (e.g. ``kappa ||H_zw|| >= 1``).

    ``search="auto"`` (default): ``"kyp"`` (:func:`drake_coop.iqc.scaled.auto_search`), the
    margin search below with each level's LMI solved in the frequency domain
    (:mod:`drake_coop.iqc.kyp`): on the F-16 agent of row 1, 0.9346 in 4 probes / 0.7 s from a
    start within 2 %, 10 / 1.2 s cold.
    ``search="margin"``: :func:`drake_coop.iqc.scaled.scaled_margin_search`, the
    largest margin of the LMI at each probed level and regula falsi on it, from ``start`` (e.g.
    the previous iterate's gamma) when it is given. Measured on the F-16 agent of row 1: 4-6
    SDPs from a start within 5 % (0.8-1.3 s) against bisection's 6-11 (1.7-3.0 s), and the
    level 0.938 against bisection's 0.943-0.945 (its feasibility LMIs fail near the boundary).
    ``"bisection"``: feasibility LMIs, by :func:`drake_coop.lmi.bisection.bisect_from` from ``start``
    when it is given.
    ``"secant"``: :func:`drake_coop.iqc.scaled.scaled_level_search`, the best z1 level at
    fixed uncertainty scales (the supply multiplied through by gamma^2 is linear in it, the
    spatial row staying at level one). The secant search does not suit these agents:
    with agents that track their targets the level is set by the unit-level spatial row under the
    scaled edge uncertainty, not by z1; the fixed-scale optimum of z1 sits far below the scale
    (0.13-0.16 at scales 0.92-1.31 for the F-16 agent of row 1) and on the LMI's boundary, its
    certificate does not verify and every probe needs a feasibility LMI as well (measured: 26 SDPs
    and 11.3 s against bisection's 14 and 4.6 s from a cold bracket)."""
    from drake_coop.iqc.scaled import MARGIN_SEARCH_MARGIN, auto_search, scaled_level_search, scaled_margin_search

    x_psd = _storage_psd(H, unc)
    if search == "auto":
        search = auto_search(extended_system(H, unc, ("p", "q")).A.shape[0], x_psd)
    options = FAST if options is None else options
    stats = {"build": 0.0, "solve": 0.0, "backend": "", "iters": 0}
    history = []

    def feasible(g):
        return _mixed_feasible(H, unc, g, x_psd, options, stats, history)

    # bracket: with d = 0 and w = 0 the supply gives gamma >= ||H_{z1 w1}|| (nominal, Hamiltonian)
    from drake_coop.linear import hinf_norm

    nq = H.output_size("q")
    lo = float(hinf_norm(H.subsystem(outputs="q", inputs="p").copy(C=H.C[H.output_index("q")][:nq - 1],
                                                                   D=H.D[np.ix_(H.output_index("q")[:nq - 1],
                                                                                H.input_index("p"))],
                                                                   outputs={"q": nq - 1})))
    lo = 0.999 * lo
    first = max(1.25 * lo, 1e-6) if start is None or not (math.isfinite(start) and start > lo) else float(start)
    try:
        if search == "secant":
            out = scaled_level_search(H, unc, ("p", "q"), lo=lo, start=first, options=options, margin=1e-7,
                                      x_psd=x_psd, unit_rows=1, rel_tol=rel_tol, gamma_max=gamma_max,
                                      stats=stats, history=history)
            cert = out.witness[0]
        elif search in ("margin", "kyp"):
            out = scaled_margin_search(H, unc, ("p", "q"), lo=lo, start=first, options=options,
                                       margin=MARGIN_SEARCH_MARGIN, x_psd=x_psd, unit_rows=1, rel_tol=rel_tol,
                                       gamma_max=gamma_max, stats=stats, history=history, kyp=search == "kyp")
            cert = out.witness[0]
        elif search == "bisection":
            expand = max(1, int(math.log2(gamma_max / max(lo, 1e-6))) + 1)
            if start is not None and first == float(start):  # a guess (the previous iterate's level)
                out = bisect_from(feasible, first, lo, rel_tol=rel_tol, expand=expand)
            else:
                out = bisect(feasible, lo, first, rel_tol=rel_tol, expand=expand)
            cert = out.witness
        else:
            raise OptionError(f"mixed_robust_performance: search must be 'margin', 'secant' or 'bisection', "
                                 f"got {search!r}")
    except InfeasibleError:
        return RobustPerformance(math.inf, {}, None, True, stats["build"], stats["solve"], "", 0, history)
    return RobustPerformance(out.upper, _named(cert.ext, cert.lambdas), cert, True, stats["build"], stats["solve"],
                             "", len(history), history)


def _mixed_analyze(plant, K, unc, options, rel_tol, start=None):
    cls = [G.lft_lower(Kp, inputs="u", outputs="y") for G, Kp in zip(_points(plant), _points(K))]
    cls = [balanced(H, balance_states([(H.A, H.B, H.C)])) for H in cls]
    res = []
    for H in cls:
        try:
            res.append(mixed_robust_performance(H, unc, options=options, rel_tol=rel_tol, start=start))
        except DrakeCoopError:  # an unstable closed loop: no certificate
            res.append(RobustPerformance(math.inf, {}, None, True, 0.0, 0.0, "", 0))
    worst = max(res, key=lambda r: r.gamma)
    return worst.gamma, worst.lambdas, res


def _agent_job(job: dict) -> dict:
    """K_nom and K_rob of one agent (module level for process / dask workers)."""
    t0 = time.perf_counter()
    plant, unc, design, options = job["plant"], job["uncertainty"], job["design"], job["options"]

    ana = _warm_started(lambda p, K, start: _mixed_analyze(p, K, unc, options, design.analysis_tol, start=start))
    kn = nominal_synthesis(plant, unc, u="u", y="y", backoff=design.backoff, options=options,
                           reduction=design.synthesis_reduction)
    g_nom, _, res_nom = ana(plant, kn.controller)
    t_nom = time.perf_counter() - t0
    rob = robust_synthesis(plant, unc, ("p", "q"), max_iter=design.max_iter, rel_tol=design.rel_tol,
                           backoff=design.backoff, options=options, analysis_tol=design.analysis_tol,
                           patience=design.patience, analysis=ana, plant_at=_at_level,
                           reduction=design.synthesis_reduction, handoff=None)  # the mixed-level LMI is not analyze's
    g_rob, K_rob, src = best_of(rob, g_nom, kn.controller)
    return {"K_nom": kn.controller, "K_rob": K_rob, "gamma_nom": g_nom, "gamma_rob": g_rob, "k_rob_source": src,
            "gamma_rob_loop": rob.gamma,
            "history": rob.history, "time_nominal_s": t_nom, "time_robust_s": rob.time_s,
            "wall_s": time.perf_counter() - t0,
            "analysis_build_s": sum(r.build_s for r in res_nom), "analysis_solve_s": sum(r.solve_s for r in res_nom)}


def distributed_synthesis(agents_per_point, A, machs, design: CooperativeDesign = CooperativeDesign(), *,
                          executor=None, options: SolveOptions | None = None, dedupe: bool = False) -> dict:
    """Table 2.2: one synthesis per agent on G-bar^i (kappa of (2.32) on z), through ``executor``
    (:mod:`drake_coop.parallel`). ``dedupe`` solves identical agent plants once (agents with equal
    row sums are identical here) and says so in the result."""
    tb = time.perf_counter()
    N = len(agents_per_point[0])
    kap = kappa_of(A, 1)
    unc = edge_uncertainty(design)
    plants = [_grid([_spatial_output(ag[i], kap) for ag in agents_per_point], machs) for i in range(N)]
    keys, jobs, index = {}, [], []
    for p in plants:
        key = (np.round(np.concatenate([np.ravel(M) for s in _points(p) for M in (s.A, s.B, s.C, s.D)]),
                        12).tobytes() if dedupe else len(index))
        if key not in keys:
            keys[key] = len(jobs)
            jobs.append({"plant": p, "uncertainty": unc, "design": design, "options": options})
        index.append(keys[key])
    build = time.perf_counter() - tb
    ex, owned = as_executor(executor)
    t0 = time.perf_counter()
    try:
        outs = ex.map(_agent_job, jobs)
    finally:
        if owned:
            ex.close()
    wall = time.perf_counter() - t0
    per = [outs[k] for k in index]
    ref = _points(plants[0])[0]
    return {"method": "distributed", "kappa": kap, "gamma_nom": max(o["gamma_nom"] for o in per),
            "gamma_rob": max(o["gamma_rob"] for o in per), "agents": per, "K_nom": [o["K_nom"] for o in per],
            "K_rob": [o["K_rob"] for o in per], "plants": plants, "uncertainty": unc,
            "x_size": ref.n_states + 4, "build_s": build, "wall_s": wall, "time_s": build + wall,
            "solved_agents": len(jobs), "dedupe": bool(dedupe), "executor": ex.kind,
            "per_agent_wall_s": [o["wall_s"] for o in outs]}
