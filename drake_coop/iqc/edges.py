"""IQC multipliers for the uncertainty on the edges of a cooperative system, and the uncertainty
blocks of the routed local models (:mod:`drake_coop.network.edges`).

Per edge channel (Table 2.3, multi-agent column):

* ``weight``: ``d_s = delta v_s`` with ``|delta| <= 1``: :class:`NormBound`, and with a rate bound
  ``|delta'| <= rate`` also :class:`SlowlyVarying` (Pi_2);
* ``delay``: ``d_tau = (exp(-s tau) - 1) v_tau``, ``tau in [0, T]``: :class:`NormBound` with bound
  2 (the gain of ``exp(-s tau) - 1``; the unit norm bound is not valid for it) and
  :class:`ConstantDelay` (the verified rational cover of ``|exp(-j w tau) - 1|``).

Every multiplier has its own lambda, and its atoms are labelled by what they describe:
``norm_bound@agent(2)``, ``delay@edge(3,1)``, ... (:class:`LabelledUncertainty`).

Examples
--------
>>> from drake_coop.network.edges import EdgeChannel
>>> [m.name for m in channel_multipliers(EdgeChannel((2, 1), "delay", 1, 0, max_delay=0.2))]
['norm_bound<=2', 'delay']
"""

from __future__ import annotations

import dataclasses

from drake_coop.errors import DimensionError
from drake_coop.iqc.delay import ConstantDelay
from drake_coop.iqc.uncertainty import StackedUncertainty
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.iqc.slowly_varying import SlowlyVarying
from drake_coop.iqc.uncertainty import Uncertainty

__all__ = ["channel_multipliers", "LabelledUncertainty", "local_uncertainty", "network_uncertainty",
           "with_edge_channels"]


def channel_multipliers(channel, delay_order: int = 2) -> list:
    """The multipliers of one edge channel (module docstring)."""
    if channel.kind == "weight":
        out = [NormBound()]
        if channel.rate is not None:
            out.append(SlowlyVarying(channel.rate))
        return out
    if channel.kind == "delay":
        return [NormBound(bound=2.0), ConstantDelay(channel.max_delay, order=delay_order)]
    raise DimensionError(f"channel_multipliers: unknown edge channel kind {channel.kind!r}")


class LabelledUncertainty(StackedUncertainty):
    """A block-diagonal uncertainty on one channel whose blocks carry labels; atoms are named
    ``<multiplier>@<label>`` (with the multiplier's own index for repeated copies).

    Parameters
    ----------
    blocks : sequence of (Uncertainty, n_v, n_d, label)
        In channel order.
    channel : (str, str)
        The ``(d, v)`` groups (family names expand).
    """

    def __init__(self, blocks, channel=("d", "v")):
        blocks = list(blocks)
        super().__init__([(u, nv, nd) for u, nv, nd, _ in blocks], channel=channel)
        self.labels = tuple(str(lab) for *_, lab in blocks)

    def atoms(self, n_v: int, n_d: int):
        out = super().atoms(n_v, n_d)
        # the parent names atoms "<name>@<block number>"; replace the block number by its label
        counts = [len(u.atoms(nv, nd)) for u, nv, nd in self.blocks]
        k, named = 0, []
        for label, c in zip(self.labels, counts):
            for at in out[k:k + c]:
                base = at.name.rsplit("@", 1)[0]
                named.append(dataclasses.replace(at, name=f"{base}@{label}"))
            k += c
        return named


def local_uncertainty(model, own: Uncertainty | None = None, delay_order: int = 2):
    """The uncertainty of a routed local model (:class:`~drake_coop.network.edges.LocalModel`): the
    agent's own multipliers on the start of its ``d`` / ``v`` channel, then each edge channel's.
    None when the model has no uncertainty channel."""
    blocks = []
    nv, nd = model.own_size
    if (nv or nd) and own is None:
        raise DimensionError(f"local_uncertainty: agent {model.index} has an own uncertainty channel but no "
                             "Uncertainty was given for it")
    if own is not None and (nv or nd):
        blocks += _own_blocks(own, nv, nd, f"agent({model.index})")
    for ch in model.channels:
        unc = Uncertainty(("d", "v"), channel_multipliers(ch, delay_order))
        blocks.append((unc, ch.size, ch.size, f"edge({ch.edge[0]},{ch.edge[1]})"))
    if not blocks:
        return None
    return LabelledUncertainty(blocks, channel=("d", "v"))


def _own_blocks(own: Uncertainty, nv: int, nd: int, label: str) -> list:
    """An agent's own uncertainty as labelled blocks. A StackedUncertainty keeps its blocks (each
    part of the channel with its own multipliers: a delay's block is not also norm-bounded by the
    weight's bound); flattening it would put every multiplier on every channel, a smaller and
    wrong uncertainty set."""
    if not isinstance(own, StackedUncertainty):
        return [(own.with_multipliers(own.multipliers), nv, nd, label)]
    tv, td = sum(b[1] for b in own.blocks), sum(b[2] for b in own.blocks)
    if (tv, td) != (nv, nd):
        raise DimensionError(f"local_uncertainty: the blocks of {label}'s uncertainty cover a {tv} x {td} channel, "
                             f"its channel is {nv} x {nd}")
    out = []
    for k, (u, bv, bd) in enumerate(own.blocks, start=1):
        out += _own_blocks(u, bv, bd, f"{label}[{k}]")
    return out


def network_uncertainty(models, own=None, delay_order: int = 2):
    """The uncertainty of :func:`drake_coop.network.edges.uncertain_lumped`'s model: every local
    model's blocks, agent-major, on the families ``d`` / ``v``. ``own``: one Uncertainty for all
    agents, a list (None entries for agents without one), or None."""
    own = _per_agent(own, len(models))
    blocks = []
    for m, u in zip(models, own):
        loc = local_uncertainty(m, u, delay_order)
        if loc is None:
            continue
        for (ub, nv, nd), lab in zip(loc.blocks, loc.labels):
            blocks.append((ub, nv, nd, lab))
    if not blocks:
        return None
    return LabelledUncertainty(blocks, channel=("d", "v"))


def _per_agent(own, N):
    if own is None or isinstance(own, Uncertainty):
        return [own] * N
    own = list(own)
    if len(own) != N:
        raise DimensionError(f"need one Uncertainty per agent ({N}), got {len(own)}")
    return own


def with_edge_channels(system, uncertainty):
    """``(system, uncertainty)`` for an analysis: a CooperativeSystem with uncertainty on its edges
    becomes the lumped model with every agent's and every edge's channel on the families ``d`` /
    ``v`` (:func:`drake_coop.network.edges.uncertain_lumped`) and the matching labelled
    uncertainty (``uncertainty``: the agents' own, one for all or a list; None: only the edges);
    anything else is returned as it is."""
    from drake_coop.network.cooperative import CooperativeSystem
    from drake_coop.network.edges import uncertain_lumped

    if not isinstance(system, CooperativeSystem) or system.edge_uncertainty is None:
        return system, uncertainty
    own = _per_agent(uncertainty, system.n_agents)
    H, models = uncertain_lumped(system, [None if u is None else (u.d_group, u.v_group) for u in own])
    return H, network_uncertainty(models, own, system.edge_uncertainty.delay_order)
