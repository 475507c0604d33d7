"""The cooperative F-16 agent of Table 2.4 (dissertation 2.3.3, 2.4.1.2; Figs. 2.6-2.10).

Agent i is the robustly closed single agent H (Fig. 2.6): the F-16 short period with its
single-agent controller K_s (K_rob or K_nom of ``drake-coop nested single``) closed,
:func:`inner_loop`, ``T: [ref, n] -> alpha``. The cooperative level adds
(:func:`cooperative_agent`, the per-agent block of G_cons, Fig. 2.8, in the form (2.14)):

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
* performance ``w1 = [r0; n] -> z1 = [W_p (W_ref t - alpha); W_u u]`` with the weights (2.53)
  (:func:`f16_weight`): every agent follows its own target through the model W_ref, as the single
  agent follows its reference (``tracking="target"``, below).

Every block is a :class:`~drake_coop.linear.StateSpace` joined by group name
(:func:`~drake_coop.linear.junction`, :func:`~drake_coop.linear.connect`,
:func:`~drake_coop.linear.merge_groups`); states ``[H; W_ref; W_p]``.

Choices made here (the dissertation is silent or wrong)
-------------------------------------------------------
* The agent with unit-gain tracking has ``|H_zw(0)| = 1`` and ``kappa >= 1`` for unit edge
  weights, so no per-agent certificate can exist with weights 1: edge weights are
  ``design.edge_weight`` (0.25) and the leader gets the rest of each row (:func:`edge_weights`).
* Pi_1 = diag(1, -1) is not valid for ``exp(-s tau) - 1`` (gain 2): NormBound(bound=2) is used.
  Pi_2 with ``phi = 1`` and ``H = 1/(s+1)`` holds for ``rate <= 1.255``; rate 1 is used.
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

from dataclasses import dataclass
from typing import Literal

import numpy as np

from drake_coop.errors import DimensionError, GroupError, OptionError
from drake_coop.graphs.graph import as_adjacency
from drake_coop.iqc import ConstantDelay, NormBound, SlowlyVarying, Uncertainty
from drake_coop.iqc.distributed import StackedUncertainty
from drake_coop.linear.interconnect import connect, junction, merge_groups
from drake_coop.linear.lpv import GridLPV, Parameter
from drake_coop.linear.statespace import StateSpace, append, static_gain
from drake_coop.linear.transfer import transfer_function
from drake_coop.plants.f16 import f16_short_period
from drake_coop.plants.f16_weights import F16_WEIGHTS

__all__ = ["F16CooperativeDesign", "f16_weight", "inner_loop", "cooperative_agent", "edge_uncertainty",
           "edge_weights", "f16_cooperative_agents"]


@dataclass(frozen=True)
class F16CooperativeDesign:
    """The cooperative level of the F-16 agent (module docstring for the meaning of each choice).

    Attributes
    ----------
    edge_weight : float
        Weight of every edge (:func:`edge_weights`); the leader gets ``1 - row sum``.
    max_delay : float
        Largest edge delay [s] of the ConstantDelay IQC.
    delay_order : int
        Order of the delay cover.
    topology_variation : float
        ``eps``, the relative size of the slowly varying edge-weight perturbation.
    rate_bound, nu, phi : float
        The SlowlyVarying multiplier: ``|delta'| <= rate_bound``, its ``nu`` and ``phi``.
    tracking : {"target", "leader"}
        What W_ref follows: the agent's own target ``t`` or the leader command ``r0``.
    """

    edge_weight: float = 0.25
    max_delay: float = 1.0
    delay_order: int = 2
    topology_variation: float = 0.1
    rate_bound: float = 1.0
    nu: float = 1.0
    phi: float = 1.0
    tracking: Literal["target", "leader"] = "target"

    def __post_init__(self):
        if self.tracking not in ("target", "leader"):
            raise OptionError(f"F16CooperativeDesign: tracking must be 'target' or 'leader', got {self.tracking!r}")
        if not (self.edge_weight > 0 and self.max_delay > 0 and self.topology_variation >= 0):
            raise DimensionError(f"F16CooperativeDesign: need edge_weight > 0, max_delay > 0, topology_variation >= 0;"
                                 f" got {self.edge_weight}, {self.max_delay}, {self.topology_variation}")


def f16_weight(name: Literal["W_p", "W_ref", "W_n", "W_u"], inputs=None, outputs=None) -> StateSpace:
    """The weight ``name`` of (2.53) (:data:`~drake_coop.plants.f16_weights.F16_WEIGHTS`) as a
    StateSpace: W_p and W_ref by :func:`~drake_coop.linear.transfer_function` (phase-variable
    states), W_n and W_u static gains.

    Examples
    --------
    >>> f16_weight("W_p").dcgain().item(), f16_weight("W_ref").poles().round(6).tolist()
    (10.0, [(-1.8+2.4j), (-1.8-2.4j)])
    """
    if name not in F16_WEIGHTS:
        raise GroupError(f"f16_weight: no weight {name!r}; the weights are {sorted(F16_WEIGHTS)}")
    w = F16_WEIGHTS[name]
    if isinstance(w, tuple):
        return transfer_function(*w, inputs=inputs, outputs=outputs, name=name)
    return static_gain([[float(w)]], inputs=inputs, outputs=outputs, name=name)


def inner_loop(P: StateSpace, K: StateSpace) -> StateSpace:
    """The robustly closed single agent (Fig. 2.6): ``[ref, n] -> alpha`` of the short period ``P``
    (input ``u``, output ``y = alpha``) with the single-agent controller ``K`` (input ``y`` =
    ``[ref, alpha + W_n n]``, output ``u``). States ``[x_P; x_K]``."""
    if P.n_inputs != 1 or P.n_outputs != 1 or K.n_inputs != 2 or K.n_outputs != 1:
        raise DimensionError(f"inner_loop: need a SISO plant and a 2-input 1-output controller, got {P.shape}, "
                             f"{K.shape}")
    plant = P.regroup(inputs={"u": 1}, outputs={"alpha_P": 1})
    sensors = junction({"alpha": {"alpha_P": 1.0}, "ym_ref": {"ref": 1.0},
                        "ym_alpha": {"alpha_P": 1.0, "n": F16_WEIGHTS["W_n"]}},
                       {"ref": 1, "n": 1, "alpha_P": 1}, name="sensors")
    O = connect(append(plant, sensors), [("alpha_P", "alpha_P")])
    O = merge_groups(O, outputs={"alpha": "alpha", "ym": ["ym_ref", "ym_alpha"]},
                     inputs={"ref": "ref", "n": "n", "u": "u"})
    return O.lft_lower(K, inputs="u", outputs="ym").copy(name="H (closed single agent)")


def cooperative_agent(T: StateSpace, row_sum: float, design: F16CooperativeDesign = F16CooperativeDesign(),
                      name: str = "") -> StateSpace:
    """G-hat^i in the form (2.14): inputs ``d (2), w (1), w1 = [r0, n], u``; outputs ``v (2),
    z = alpha, z1 = [W_p (W_ref t - alpha), W_u u], y = [t, alpha + W_n n]`` (module docstring).

    Parameters
    ----------
    T : StateSpace
        The inner loop ``[ref, n] -> alpha`` (:func:`inner_loop`), strictly proper.
    row_sum : float
        ``s_i``, the agent's row sum of the adjacency, in [0, 1].
    design : F16CooperativeDesign
    name : str, optional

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
    if dict(T.inputs) != {"ref": 1, "n": 1} or dict(T.outputs) != {"alpha": 1}:
        raise GroupError(f"cooperative_agent {name}: the inner loop needs inputs ref, n and output alpha (1 signal "
                         f"each), got {dict(T.inputs)} -> {dict(T.outputs)}")
    if np.any(np.abs(T.D) > 0):
        raise DimensionError("cooperative_agent: the inner loop must be strictly proper (alpha = C x)")
    eps, s = float(design.topology_variation), float(row_sum)
    target = {"d_s": 1.0, "d_tau": 1.0, "w": 1.0, "r0": 1.0 - s}       # t = (1 - s) r0 + received
    signals = junction({
        "v_s": {"w": eps},                                               # v_s = eps w
        "v_tau": {"w": 1.0, "d_s": 1.0},                                 # v_tau = w + d_s
        "z": {"alpha": 1.0},
        "e_u": {"u": F16_WEIGHTS["W_u"]},
        "t": target,
        "y_alpha": {"alpha": 1.0, "n": F16_WEIGHTS["W_n"]},
        "ref": {**target, "u": 1.0},                                     # the inner reference t + u
        "n_T": {"n": 1.0},
        "t_model": target if design.tracking == "target" else {"r0": 1.0},
        "e": {"r_model": 1.0, "alpha": -1.0},                            # W_ref t - alpha
    }, {"d_s": 1, "d_tau": 1, "w": 1, "r0": 1, "n": 1, "u": 1, "alpha": 1, "r_model": 1}, name="signals")
    blocks = append(T.rename(inputs={"n": "n_T"}), f16_weight("W_ref", {"t_model": 1}, {"r_model": 1}),
                    f16_weight("W_p", {"e": 1}, {"e_track": 1}), signals)
    G = connect(blocks, [(g, g) for g in ("alpha", "r_model", "ref", "n_T", "t_model", "e")])
    G = merge_groups(G, outputs={"v": ["v_s", "v_tau"], "z": "z", "z1": ["e_track", "e_u"], "y": ["t", "y_alpha"]},
                     inputs={"d": ["d_s", "d_tau"], "w": "w", "w1": ["r0", "n"], "u": "u"})
    states = [f"H.{k}" for k in range(T.n_states)] + ["W_ref.x1", "W_ref.x2", "W_p.x"]
    return G.copy(states=states, name=name or "cooperative agent")


def edge_uncertainty(design: F16CooperativeDesign = F16CooperativeDesign()) -> StackedUncertainty:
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


def f16_cooperative_agents(controllers, adjacency, *, h_ft: float = 15000.0, mach=(0.6,),
                           design: F16CooperativeDesign = F16CooperativeDesign()) -> list:
    """The N agents of Table 2.4: agent i is :func:`cooperative_agent` of the inner loop of the
    short period at ``(h_ft, M)`` with the single-agent controller of that Mach number.

    Parameters
    ----------
    controllers : sequence of StateSpace
        The single-agent controller at each Mach number of ``mach``.
    adjacency : (N, N) array_like
        The weighted adjacency (:func:`edge_weights`); agent i gets the row sum ``s_i``.
    h_ft : float
    mach : sequence of float
        One Mach number: LTI agents; several: each agent a GridLPV over the parameter ``"M"``.
    design : F16CooperativeDesign

    Returns
    -------
    list of StateSpace or GridLPV
    """
    A = as_adjacency(adjacency, what="f16_cooperative_agents adjacency")
    machs = [float(m) for m in mach]
    controllers = list(controllers)
    if len(controllers) != len(machs) or not machs:
        raise DimensionError(f"f16_cooperative_agents: {len(controllers)} controllers for {len(machs)} Mach numbers")
    loops = [inner_loop(f16_short_period(h_ft, m), K) for m, K in zip(machs, controllers)]
    agents = []
    for i in range(A.shape[0]):
        pts = [cooperative_agent(T, float(A[i].sum()), design, name=f"agent {i + 1}") for T in loops]
        agents.append(pts[0] if len(machs) == 1 else
                      GridLPV([Parameter("M", tuple(machs))], {(m,): G for m, G in zip(machs, pts)}))
    return agents
