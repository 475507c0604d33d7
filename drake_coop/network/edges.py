"""Uncertainty on the edges of a cooperative system, and the routed local model of each agent.

Agent ``i`` receives ``w_i = sum_j a_ij r_ij`` (2.12), where ``r_ij`` is what arrives over the
edge from ``j``. Without uncertainty ``r_ij = z_j``. :class:`EdgeUncertainty` declares, per edge,

* a slowly varying relative weight perturbation, ``a_ij(t) = a_ij (1 + eps delta_ij(t))`` with
  ``|delta_ij| <= 1`` (and ``|delta_ij'| <= rate`` where a rate is given), and / or
* a constant transport delay ``tau_ij in [0, max_delay_ij]``,

in series, as an exact LFT per edge (the form of Table 2.3's multi-agent uncertainty):
``v_s = eps z_j``, ``d_s = delta v_s`` (weight); ``v_tau = z_j + d_s``,
``d_tau = (exp(-s tau) - 1) v_tau`` (delay); ``r_ij = v_tau + d_tau``. Only edges that exist carry
channels, and each channel is labelled by its edge ``(i, j)`` (1-based: the edge from agent
``j`` to agent ``i``).

The uncertainty of an edge is attached to its *receiver*: :func:`local_models` gives agent ``i``
the routed spatial input ``zeta_i = [z_j for j in in(i)]`` (its in-neighbours' spatial outputs,
in increasing ``j``) and folds the weights and the edge channels into the agent, so that the
network becomes a pure routing ``zeta = (R kron I) z`` with a 0/1 matrix ``R``
(:func:`routing_matrix`). This is the form the compositional analysis works on
(:mod:`drake_coop.iqc.compositional`); :func:`uncertain_lumped` closes the routing to give the
lumped model with every agent's and every edge's uncertainty channel. Which IQC multipliers
describe the channels is decided in :mod:`drake_coop.iqc.edges`.

Examples
--------
>>> from drake_coop.linear import StateSpace
>>> from drake_coop.network import CooperativeSystem
>>> G = StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
>>> coop = CooperativeSystem([G, G, G], [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
>>> coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
>>> coop.edges
((2, 1), (3, 1), (3, 2))
>>> m = local_models(coop)[2]
>>> m.in_neighbors, [c.label for c in m.channels], dict(m.system.inputs)
((1, 2), ['delay@edge(3,1)', 'delay@edge(3,2)'], {'d': 2, 'zeta': 2, 'w1': 1})
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np

from drake_coop.errors import DimensionError, GraphError, GroupError
from drake_coop.linear.interconnect import connect
from drake_coop.linear.statespace import StateSpace, append, static_gain

__all__ = ["EdgeUncertainty", "EdgeChannel", "LocalModel", "local_models", "routing_matrix", "uncertain_lumped",
           "edge_list"]

#: Delays larger than this many seconds are refused (a bound of years is an input error, and the
#: delay cover of :class:`~drake_coop.iqc.ConstantDelay` is built on ``omega * max_delay``).
MAX_DELAY_S = 1e6
#: Delays below this are refused (the delay multiplier's own floor, :data:`drake_coop.iqc.delay.MIN_DELAY`).
MIN_DELAY_S = 1e-6


def _finite_positive(value, what, lo=0.0, hi=math.inf, allow_zero=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DimensionError(f"EdgeUncertainty: {what} must be a real number, got {value!r}") from None
    if not math.isfinite(v) or v < lo or (v == lo and not allow_zero) or v > hi:
        rng = f"in [{lo:g}, {hi:g}]" if math.isfinite(hi) else (">= 0" if allow_zero else "> 0")
        raise DimensionError(f"EdgeUncertainty: {what} must be finite and {rng}, got {value!r}")
    return v


def _edge_key(e, what) -> tuple:
    try:
        i, j = (int(x) for x in e)
    except (TypeError, ValueError):
        raise GraphError(f"EdgeUncertainty: {what}: an edge is a pair (i, j) of 1-based agent numbers, got {e!r}")
    return i, j


@dataclass(frozen=True)
class EdgeUncertainty:
    """Uncertainty on the edges of a cooperative system (module docstring for the model).

    Parameters
    ----------
    max_delay : float or mapping of (i, j) to float, optional
        Largest constant delay ``tau_ij`` [s] on every edge (a float) or on the edges named
        (``{(2, 1): 0.2}``; the others carry no delay). None: no delays.
    weight_variation : float
        ``eps >= 0``: the relative size of the weight perturbation ``a_ij (1 + eps delta)``;
        0 (default): no weight uncertainty.
    weight_rate : float or None
        ``|delta'| <= weight_rate`` (slowly varying); None: arbitrarily fast (only the norm bound).
    edges : sequence of (i, j), optional
        The edges that carry the uncertainty (1-based, edge from ``j`` to ``i``; each must exist
        in the graph); None: every edge.
    delay_order : {1, 2}
        Order of the delay cover of :class:`~drake_coop.iqc.ConstantDelay`.

    Raises
    ------
    DimensionError
        A delay not finite or outside ``[MIN_DELAY_S, MAX_DELAY_S]``, a negative variation or rate,
        nothing declared at all.
    GraphError
        An edge that is not a pair of agent numbers.
    """

    max_delay: object = None
    weight_variation: float = 0.0
    weight_rate: Optional[float] = None
    edges: Optional[tuple] = None
    delay_order: int = 2
    _delays: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        delays = ()
        if isinstance(self.max_delay, Mapping):
            delays = tuple(sorted((_edge_key(k, "max_delay"),
                                   _finite_positive(v, f"max_delay[{k}]", MIN_DELAY_S, MAX_DELAY_S))
                                  for k, v in self.max_delay.items()))
        elif self.max_delay is not None:
            _finite_positive(self.max_delay, "max_delay", MIN_DELAY_S, MAX_DELAY_S)
        object.__setattr__(self, "_delays", delays)
        eps = _finite_positive(self.weight_variation, "weight_variation", allow_zero=True)
        object.__setattr__(self, "weight_variation", eps)
        if self.weight_rate is not None:
            object.__setattr__(self, "weight_rate", _finite_positive(self.weight_rate, "weight_rate", allow_zero=True))
        if self.edges is not None:
            object.__setattr__(self, "edges", tuple(sorted({_edge_key(e, "edges") for e in self.edges})))
        if self.delay_order not in (1, 2) or isinstance(self.delay_order, bool):
            raise DimensionError(f"EdgeUncertainty: delay_order must be 1 or 2, got {self.delay_order!r}")
        if self.max_delay is None and eps == 0.0:
            raise DimensionError("EdgeUncertainty: declares nothing (give max_delay and / or weight_variation > 0)")

    def delay_of(self, edge) -> Optional[float]:
        """The largest delay on ``edge`` (1-based (i, j)), or None if it carries none."""
        if self.max_delay is None:
            return None
        if self._delays:
            return dict(self._delays).get(tuple(edge))
        return float(self.max_delay)

    def applies_to(self, edge) -> bool:
        """Whether ``edge`` carries this uncertainty (it is among ``edges``, or ``edges`` is None)."""
        return self.edges is None or tuple(edge) in self.edges

    def validate(self, graph_edges) -> None:
        """Refuse edges named here that are not edges of the graph (GraphError naming them)."""
        known = set(graph_edges)
        named = set(self.edges or ()) | {e for e, _ in self._delays}
        missing = sorted(named - known)
        if missing:
            raise GraphError(f"EdgeUncertainty: {missing} are not edges of the graph (edges are {sorted(known)})")


@dataclass(frozen=True)
class EdgeChannel:
    """One uncertainty channel of an edge in a local model.

    Attributes
    ----------
    edge : (int, int)
        1-based ``(i, j)``: the edge from agent ``j`` to agent ``i``.
    kind : {"weight", "delay"}
    size : int
        Signals in the channel (``n_z``).
    offset : int
        Where the channel starts in the local model's ``d`` / ``v`` groups.
    max_delay : float or None
        The delay bound (``kind == "delay"``).
    rate : float or None
        The weight's rate bound (``kind == "weight"``; None: arbitrarily fast).
    """

    edge: tuple
    kind: Literal["weight", "delay"]
    size: int
    offset: int
    max_delay: Optional[float] = None
    rate: Optional[float] = None

    @property
    def label(self) -> str:
        return f"{self.kind}@edge({self.edge[0]},{self.edge[1]})"


@dataclass(frozen=True)
class LocalModel:
    """Agent ``index`` with its in-edges folded in (module docstring).

    Attributes
    ----------
    index : int
        1-based agent number.
    system : StateSpace
        Inputs ``d`` (the agent's own uncertainty input first, then its edge channels), ``zeta``
        (routed: ``z_j`` of each in-neighbour; absent without in-neighbours), then the agent's other
        inputs (``w1``, ``u``, ...); outputs ``v`` (own, then edges), ``z``, then the others.
        ``d`` / ``v`` are absent when the agent has neither.
    in_neighbors : tuple of int
        1-based, increasing; ``zeta`` is ordered the same way.
    own_size : (int, int)
        ``(n_v, n_d)`` of the agent's own uncertainty channel at the start of ``v`` / ``d``.
    channels : tuple of EdgeChannel
        The edge channels, in the order they follow the own channel.
    weights : tuple of float
        ``a_ij`` of each in-neighbour.
    """

    index: int
    system: StateSpace
    in_neighbors: tuple
    own_size: tuple
    channels: tuple
    weights: tuple

    @property
    def n_zeta(self) -> int:
        return self.system.inputs.get("zeta", 0)


def edge_list(adjacency) -> tuple:
    """The edges of an adjacency matrix, 1-based ``(i, j)`` with ``a_ij != 0``, sorted."""
    A = np.asarray(adjacency, dtype=float)
    ii, jj = np.nonzero(A)
    return tuple(sorted((int(i) + 1, int(j) + 1) for i, j in zip(ii, jj)))


def routing_matrix(coop) -> np.ndarray:
    """The 0/1 matrix ``R`` with ``zeta = (R kron I_nz) z`` for the local models of ``coop``:
    one row per edge, ordered by receiver then sender."""
    N = coop.n_agents
    edges = edge_list(coop.adjacency)
    R = np.zeros((len(edges), N))
    for r, (i, j) in enumerate(sorted(edges)):
        R[r, j - 1] = 1.0
    return R


def _edge_map(a_row, in_nb, n_z, channels_of) -> tuple[StateSpace, list]:
    """The static map ``[zeta; d_e] -> [v_e; w]`` of one receiver (module docstring)."""
    deg = len(in_nb)
    chans, off = [], 0
    for j in in_nb:
        for kind, extra in channels_of(j):
            chans.append((j, kind, off, extra))
            off += n_z
    n_e = off
    K = np.zeros((n_e + n_z, deg * n_z + n_e))   # rows [v_e; w], columns [zeta; d_e]
    I = np.eye(n_z)
    for p, j in enumerate(in_nb):
        col_zeta = slice(p * n_z, (p + 1) * n_z)
        # the running received signal r, as a row block over [zeta; d_e]
        r = np.zeros((n_z, deg * n_z + n_e))
        r[:, col_zeta] = I
        for (jj, kind, o, extra) in chans:
            if jj != j:
                continue
            v_rows = slice(o, o + n_z)
            d_cols = slice(deg * n_z + o, deg * n_z + o + n_z)
            if kind == "weight":
                K[v_rows] = extra * r        # v_s = eps r
            else:
                K[v_rows] = r                # v_tau = r
            r = r.copy()
            r[:, d_cols] += I                # r <- r + d
        K[n_e:] += a_row[j - 1] * r          # w += a_ij r_ij
    S = static_gain(K, inputs=[("zeta", deg * n_z), ("de", n_e)], outputs=[("ve", n_e), ("w_in", n_z)])
    return S, chans


def local_models(coop, own=None) -> list:
    """The routed local model of every agent (module docstring).

    Parameters
    ----------
    coop : CooperativeSystem
        Its ``edge_uncertainty`` (or None) declares the edge channels.
    own : sequence of (str, str) or None, optional
        Per agent, the ``(d_group, v_group)`` of its own uncertainty channel (None for an agent
        without one); None: no agent has one.

    Returns
    -------
    list of LocalModel
    """
    N, n_z = coop.n_agents, coop.n_z
    A = coop.adjacency
    w_in, z_out = coop.spatial
    eu = coop.edge_uncertainty
    own = [None] * N if own is None else list(own)
    if len(own) != N:
        raise DimensionError(f"local_models: {len(own)} own uncertainty channels given for {N} agents")
    out = []
    for i in range(1, N + 1):
        G = coop.agents[i - 1]
        in_nb = tuple(int(j) + 1 for j in np.flatnonzero(A[i - 1]))

        def channels_of(j, i=i):
            if eu is None or not eu.applies_to((i, j)):
                return []
            res = []
            if eu.weight_variation > 0:
                res.append(("weight", eu.weight_variation))
            tau = eu.delay_of((i, j))
            if tau is not None:
                res.append(("delay", tau))
            return res

        S, chans = _edge_map(A[i - 1], in_nb, n_z, channels_of)
        og = own[i - 1]
        if og is not None:
            dg, vg = og
            if dg not in G.inputs or vg not in G.outputs:
                raise GroupError(f"local_models: agent {i} has no uncertainty channel {dg!r} <- {vg!r}; its groups "
                                 f"are {list(G.inputs)} / {list(G.outputs)}")
            own_size = (G.outputs[vg], G.inputs[dg])
            Gr = G.rename(inputs={dg: "d_own"}, outputs={vg: "v_own"})
        else:
            own_size, Gr = (0, 0), G
        Gr = Gr.rename(inputs={w_in: "w_in"}, outputs={z_out: "z"})
        big = connect(append(S, Gr), [("w_in", "w_in")])
        rest_in = [g for g in Gr.inputs if g not in ("d_own", "w_in")]
        rest_out = [g for g in Gr.outputs if g not in ("v_own", "z")]
        ins = [g for g in ("d_own", "de", "zeta") if big.inputs.get(g, 0)] + rest_in
        outs = [g for g in ("v_own", "ve") if big.outputs.get(g, 0)] + ["z"] + rest_out
        sub = big.subsystem(outputs=outs, inputs=ins)
        n_d = sub.input_size([g for g in ("d_own", "de") if g in ins]) if {"d_own", "de"} & set(ins) else 0
        n_v = sub.output_size([g for g in ("v_own", "ve") if g in outs]) if {"v_own", "ve"} & set(outs) else 0
        in_groups = ([("d", n_d)] if n_d else []) + [(g, sub.inputs[g]) for g in ins if g not in ("d_own", "de")]
        out_groups = ([("v", n_v)] if n_v else []) + [(g, sub.outputs[g]) for g in outs if g not in ("v_own", "ve")]
        local = sub.regroup(inputs=in_groups, outputs=out_groups).copy(name=G.name or f"agent {i}")
        ov, od = own_size
        edge_channels = tuple(EdgeChannel((i, j), kind, n_z, ov + o,
                                          max_delay=extra if kind == "delay" else None,
                                          rate=eu.weight_rate if kind == "weight" else None)
                              for (j, kind, o, extra) in chans)
        out.append(LocalModel(i, local, in_nb, own_size, edge_channels, tuple(float(A[i - 1, j - 1]) for j in in_nb)))
    return out


def uncertain_lumped(coop, own=None) -> tuple:
    """The lumped model of the routed local models with the routing closed.

    Returns
    -------
    (StateSpace, list of LocalModel)
        The StateSpace has inputs ``d[i]`` (agents with a channel) and the agents' other inputs
        indexed ``w1[i]``, ..., outputs ``v[i]``, ``z[i]`` and the others indexed; states agent 1,
        agent 2, ... So ``d`` / ``v`` (families) is every agent's and every edge's uncertainty
        channel, agent-major.
    """
    models = local_models(coop, own)
    n_z = coop.n_z
    parts = [m.system.rename(inputs={g: f"{g}[{m.index}]" for g in m.system.inputs},
                             outputs={g: f"{g}[{m.index}]" for g in m.system.outputs}) for m in models]
    S = append(*parts, name=coop.name)
    zeta = [f"zeta[{m.index}]" for m in models if m.n_zeta]
    if not zeta:
        return S, models
    rows = []
    for m in models:
        for j in m.in_neighbors:
            r = np.zeros((n_z, coop.n_agents * n_z))
            r[:, (j - 1) * n_z:j * n_z] = np.eye(n_z)
            rows.append(r)
    K = np.vstack(rows)
    z_all = [f"z[{m.index}]" for m in models]
    # keep z readable after closing: duplicate the spatial outputs, close the copies
    D = StateSpace(S.A, S.B, np.vstack([S.C, S.C[S.output_index(z_all)]]),
                   np.vstack([S.D, S.D[S.output_index(z_all)]]),
                   inputs=list(S.inputs.items()),
                   outputs=list(S.outputs.items()) + [(f"_z[{m.index}]", n_z) for m in models],
                   states=S.states, name=S.name)
    H = D.lft_lower(K, inputs=zeta, outputs=[f"_z[{m.index}]" for m in models])
    return H.copy(name=coop.name or "uncertain cooperative system"), models
