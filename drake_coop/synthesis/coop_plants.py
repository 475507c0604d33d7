"""The synthesis plants of the cooperative level, built from the agents by group name.

An agent (StateSpace, or GridLPV on a grid shared by the agents) has four channels: uncertainty
``d -> v`` (the groups of its :class:`~drake_coop.iqc.Uncertainty`), spatial ``w -> z``,
performance ``w1 -> z1`` and control ``u -> y`` (:class:`CooperativeGroups`).

* G_group (Fig. 2.7), :func:`g_group`: the agents stacked, groups ``w[i]`` ...;
* G-hat (Fig. 2.9), :func:`g_hat`: ``w = (A kron I) z`` closed; flat groups ``d, w1, u`` /
  ``v, z1, y`` (agent-major), the plant of the lumped synthesis;
* G-bar^i (2.42), :func:`spatial_plant`: one agent with the spatial output magnified by kappa and
  merged with the performance channel, ``p = [w1; w] -> q = [z1; kappa z]``, the plant of the
  distributed synthesis; :func:`at_level` scales its spatial rows by the current level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError, GroupError
from drake_coop.iqc import Uncertainty
from drake_coop.iqc.distributed import stacked_uncertainty
from drake_coop.linear.interconnect import merge_groups
from drake_coop.linear.lpv import GridLPV, Parameter
from drake_coop.linear.statespace import StateSpace
from drake_coop.network.cooperative import CooperativeSystem

__all__ = ["CooperativeGroups", "check_agents", "cooperative_system", "g_group", "g_hat", "spatial_plant", "at_level",
           "frozen_points", "agent_grid", "on_grid", "grid_plants", "per_agent_uncertainty", "lumped_uncertainty",
           "filter_states", "content_key"]

#: the merged groups of G-bar^i: performance and spatial input, performance and (magnified) spatial output
P_GROUP, Q_GROUP = "p", "q"


def _pair(value, what) -> tuple:
    if isinstance(value, str) or len(tuple(value)) != 2:
        raise GroupError(f"CooperativeGroups: {what} must be a pair (input group, output group), got {value!r}")
    return tuple(str(v) for v in value)


@dataclass(frozen=True)
class CooperativeGroups:
    """Signal groups of a cooperative agent besides its uncertainty channel.

    Attributes
    ----------
    spatial : (str, str)
        ``(w, z)``: the signals exchanged with the neighbours, ``w_i = sum_j a_ij z_j``.
    performance : (str, str)
        ``(w1, z1)``: the performance channel.
    control : (str, str)
        ``(u, y)``: the controller's output (the agent's input) and the measurement.
    """

    spatial: tuple = ("w", "z")
    performance: tuple = ("w1", "z1")
    control: tuple = ("u", "y")

    def __post_init__(self):
        pairs = [_pair(getattr(self, k), k) for k in ("spatial", "performance", "control")]
        for k, p in zip(("spatial", "performance", "control"), pairs):
            object.__setattr__(self, k, p)
        names = [g for p in pairs for g in p]
        if len(set(names)) != len(names) or set(names) & {P_GROUP, Q_GROUP}:
            raise GroupError(f"CooperativeGroups: the groups {names} must be distinct and not "
                             f"{P_GROUP!r} / {Q_GROUP!r} (the merged groups of G-bar^i)")


def frozen_points(plant) -> list:
    """The systems at every grid point of a GridLPV, or ``[plant]`` for a StateSpace."""
    return [plant.grid_system(*p) for p in plant.points] if isinstance(plant, GridLPV) else [plant]


def agent_grid(agents) -> tuple:
    """``(parameters, points)`` of the grid the GridLPV agents share; ``(None, [None])`` when all
    agents are LTI (an LTI agent beside GridLPV ones is the same at every point).

    Raises
    ------
    DimensionError
        An agent that is neither, or GridLPV agents on different grids.
    """
    params, points = None, [None]
    for i, G in enumerate(agents, start=1):
        if not isinstance(G, (StateSpace, GridLPV)):
            raise DimensionError(f"cooperative synthesis: agent {i} is a {type(G).__name__}, not a StateSpace or "
                                 "GridLPV")
        if isinstance(G, GridLPV):
            if params is None:
                params, points, first = G.parameters, list(G.points), i
            elif G.names != tuple(p.name for p in params) or list(G.points) != points:
                raise DimensionError(f"cooperative synthesis: agent {i} is on the grid {G.names} {G.points}, agent "
                                     f"{first} on {tuple(p.name for p in params)} {points}; the agents need one grid")
    return params, points


def on_grid(agents, point) -> list:
    """The agents at one grid point (``point`` None: the LTI agents themselves)."""
    return [G.grid_system(*point) if isinstance(G, GridLPV) else G for G in agents]


def _grid_of(systems, params, points):
    if params is None:
        return systems[0]
    return GridLPV([Parameter(p.name, p.values, p.rate) for p in params], dict(zip(points, systems)))


def per_agent_uncertainty(uncertainty, N: int) -> list:
    """One Uncertainty per agent, on one channel: ``uncertainty`` repeated, or the list given."""
    uncs = [uncertainty] * N if isinstance(uncertainty, Uncertainty) else list(uncertainty)
    bad = [k for k, u in enumerate(uncs, start=1) if not isinstance(u, Uncertainty)]
    if len(uncs) != N or bad:
        raise DimensionError(f"cooperative synthesis: need one Uncertainty or a list of {N} (one per agent), got "
                             f"{len(uncs)} items" + (f" (items {bad} are not Uncertainty objects)" if bad else ""))
    channels = {(u.d_group, u.v_group) for u in uncs}
    if len(channels) != 1:
        raise GroupError(f"cooperative synthesis: the agents' uncertainties are on different channels {channels}")
    return uncs


def check_agents(agents, channel, groups: CooperativeGroups = CooperativeGroups()) -> int:
    """Check that every LTI agent has the uncertainty ``channel`` ``(d, v)`` and the groups of
    ``groups``, with spatial input and output of one size ``n_z`` for all; returns ``n_z``.

    Raises
    ------
    GroupError, DimensionError
        Naming the agent (1-based) and the group.
    """
    n_z = None
    w, z = groups.spatial
    for k, G in enumerate(agents, start=1):
        label = f"agent {k}" + (f" ({G.name!r})" if G.name else "")
        needs = [("input", channel[0]), ("output", channel[1])] + \
            [(side, g) for pair in (groups.spatial, groups.performance, groups.control)
             for side, g in zip(("input", "output"), pair)]
        for side, g in needs:
            have = G.inputs if side == "input" else G.outputs
            if g not in have:
                raise GroupError(f"cooperative synthesis: {label} has no {side} group {g!r}; its {side} groups are "
                                 f"{list(have)}")
        if G.inputs[w] != G.outputs[z] or (n_z is not None and G.inputs[w] != n_z):
            raise DimensionError(f"cooperative synthesis: {label} has {G.inputs[w]} spatial inputs {w!r} and "
                                 f"{G.outputs[z]} spatial outputs {z!r}" +
                                 (f"; agent 1 has {n_z}" if n_z is not None else "; they must be equal"))
        n_z = G.inputs[w]
    return int(n_z)


def cooperative_system(agents, adjacency, groups: CooperativeGroups = CooperativeGroups()) -> CooperativeSystem:
    """The LTI agents coupled over their spatial groups (a :class:`CooperativeSystem`)."""
    return CooperativeSystem(agents, adjacency, performance=groups.performance, spatial=groups.spatial,
                             name="cooperative system")


def g_group(agents, groups: CooperativeGroups = CooperativeGroups()) -> StateSpace:
    """G_group (Fig. 2.7): the LTI agents stacked without interconnection (groups ``w[i]`` ...)."""
    N = len(agents)
    return cooperative_system(agents, np.zeros((N, N)), groups).stacked()


def g_hat(agents, adjacency, channel=("d", "v"), groups: CooperativeGroups = CooperativeGroups()) -> StateSpace:
    """G-hat (Fig. 2.9) of LTI agents: ``w = (A kron I) z`` closed; flat groups ``d, w1, u`` /
    ``v, z1, y`` (agent-major inside each group; states agent 1, agent 2, ...); ``channel`` is the
    uncertainty's ``(d, v)``."""
    check_agents(agents, channel, groups)
    (d, v), (w1, z1), (u, y) = channel, groups.performance, groups.control
    lumped = cooperative_system(agents, adjacency, groups).lumped()
    return merge_groups(lumped, outputs={g: g for g in (v, z1, y)}, inputs={g: g for g in (d, w1, u)}, name="G-hat")


def spatial_plant(G: StateSpace, kappa: float, channel=("d", "v"),
                  groups: CooperativeGroups = CooperativeGroups()) -> StateSpace:
    """G-bar^i (2.42) of an LTI agent: groups ``d, p = [w1; w], u`` / ``v, q = [z1; kappa z], y``."""
    (d, v), (w, z), (w1, z1), (u, y) = channel, groups.spatial, groups.performance, groups.control
    sub = G.subsystem(outputs=[v, z1, z, y], inputs=[d, w1, w, u])
    g = np.ones((sub.n_outputs, 1))
    g[sub.output_slice(z)] = kappa
    return merge_groups(sub.scale_outputs(g), outputs={v: v, Q_GROUP: [z1, z], y: y},
                        inputs={d: d, P_GROUP: [w1, w], u: u})


def at_level(G: StateSpace, gamma_scale: float, n_spatial: int = 1) -> StateSpace:
    """G-bar^i at the current level: ``q = [z1; gamma kappa z]`` (its last ``n_spatial`` rows
    scaled), so that a uniform H-inf level gamma is the mixed-level supply of
    :func:`~drake_coop.synthesis.mixed_robust_performance`."""
    g = np.ones((G.n_outputs, 1))
    stop = G.output_slice(Q_GROUP).stop
    g[stop - n_spatial:stop] = gamma_scale
    return G.scale_outputs(g)


def lumped_uncertainty(uncertainties, agents, channel) -> Uncertainty:
    """The per-agent uncertainties stacked on G-hat's flat channel (atoms ``name@i``)."""
    return stacked_uncertainty(uncertainties, agents, *channel)


def filter_states(plant: StateSpace, uncertainty: Uncertainty) -> int:
    """States of the IQC filters Psi of ``uncertainty`` on ``plant``'s channel."""
    n_v, n_d = uncertainty.sizes(plant)
    return sum(a.psi.n_states for a in uncertainty.atoms(n_v, n_d))


def grid_plants(agents, build) -> object:
    """``build(agents at a point)`` at every grid point of the agents, as a GridLPV (an LTI result
    for LTI agents)."""
    params, points = agent_grid(agents)
    return _grid_of([build(on_grid(agents, pt)) for pt in points], params, points)


def content_key(systems, uncertainty: Uncertainty | None = None, digits: int = 12) -> bytes:
    """A key that two problems share when they are the same numbers: the StateSpace models ``systems``
    (their group structure and their matrices, rounded to ``digits`` decimals) and, optionally, the
    ``uncertainty`` on their channel (its atoms at that channel's size: names, filters, quadratic forms,
    indices and flags -- everything the IQC LMI is built from). Identical agents of a team built one by
    one, or the same agent in two teams, get one key; the key is for caches in memory (``repr`` bytes)."""
    systems = list(systems)
    parts = []
    for S in systems:
        parts.append(repr((S.A.shape, S.B.shape, sorted(S.inputs.items()), sorted(S.outputs.items()))).encode())
        parts.append(np.round(np.concatenate([np.ravel(M) for M in (S.A, S.B, S.C, S.D)]), digits).tobytes())
    if uncertainty is not None and systems:
        S = systems[0]
        n_v, n_d = S.output_size(uncertainty.v_group), S.input_size(uncertainty.d_group)
        for at in uncertainty.atoms(n_v, n_d):
            src = at.source
            parts.append(repr((at.name, type(src).__name__, at.requires_positive, bool(src.semidefinite_blocks),
                               bool(src.hard), np.asarray(at.v_index).tolist(), np.asarray(at.d_index).tolist())).encode())
            parts.append(content_key([at.psi], digits=digits))
            parts.append(np.round(np.asarray(at.P), digits).tobytes())
    return b"|".join(parts)
