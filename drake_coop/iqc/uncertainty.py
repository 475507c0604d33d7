"""An uncertainty block bound to named channels, and the IQC multipliers assigned to it.

Declare what, then how::

    unc = Uncertainty(channel=("d", "v"), multipliers=[NormBound(), ZamesFalb()])
    res = robust_performance(system, unc, performance=("w", "z"))

``channel=(d, v)`` names the system's input group ``d`` driven by the uncertainty and its output
group ``v`` read by it (``d = Delta(v)``); family names (``"d"`` for ``d[1] .. d[N]``) expand, so
the same call takes a stacked or lumped cooperative system. Each multiplier covers the whole
channel (``n_v``, ``n_d`` equal to the channel sizes) or one of its scalar sub-channels
repeated with :meth:`Multiplier.repeat`; a multiplier built for a 1x1 channel is repeated over
the channel automatically.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.iqc.multiplier import Multiplier, Repeated
from drake_coop.linear.statespace import StateSpace

__all__ = ["Uncertainty", "Atom", "StackedUncertainty"]


@dataclass(frozen=True)
class Atom:
    """One multiplier with its own lambda, acting on channel indices ``v_index`` / ``d_index``."""

    name: str
    psi: StateSpace
    P: np.ndarray
    v_index: np.ndarray
    d_index: np.ndarray
    requires_positive: bool
    source: Multiplier


class Uncertainty:
    """Uncertainty ``d = Delta(v)`` on named channels with a list of IQC multipliers.

    Parameters
    ----------
    channel : (str, str)
        ``(d, v)``: the system input group the uncertainty drives and the output group it reads.
    multipliers : sequence of Multiplier
        At least one. Multipliers for a 1x1 channel are repeated over a larger channel.
    """

    def __init__(self, channel=("d", "v"), multipliers=()):
        if isinstance(channel, str) or len(tuple(channel)) != 2:
            raise DimensionError(f"Uncertainty: channel must be (d_group, v_group), got {channel!r}")
        self.d_group, self.v_group = (str(c) for c in channel)
        self.multipliers = tuple(multipliers)
        if not self.multipliers:
            raise DimensionError("Uncertainty: give at least one multiplier")
        for m in self.multipliers:
            if not isinstance(m, Multiplier):
                raise DimensionError(f"Uncertainty: {m!r} is not a Multiplier")

    def __repr__(self):
        return f"<Uncertainty d={self.d_group!r} v={self.v_group!r} {[m.name for m in self.multipliers]}>"

    def with_multipliers(self, multipliers) -> "Uncertainty":
        return Uncertainty((self.d_group, self.v_group), multipliers)

    def sizes(self, system: StateSpace) -> tuple[int, int]:
        """(n_v, n_d) of the channel in ``system`` (raises GroupError naming missing groups)."""
        return system.output_size(self.v_group), system.input_size(self.d_group)

    def fitted(self, n_v: int, n_d: int) -> list[Multiplier]:
        """The multipliers sized to an ``n_v x n_d`` channel (1x1 ones repeated)."""
        out = []
        for m in self.multipliers:
            if (m.n_v, m.n_d) == (n_v, n_d):
                out.append(m)
            elif m.n_v == m.n_d == 1 and n_v == n_d:
                out.append(m.repeat(n_v))
            else:
                raise DimensionError(f"Uncertainty: multiplier {m.name} is for a {m.n_v}x{m.n_d} channel, "
                                     f"the channel {self.d_group!r} <- {self.v_group!r} is {n_d}x{n_v}")
        return out

    def atoms(self, n_v: int, n_d: int) -> list[Atom]:
        """Every multiplier with its own lambda: repeated independent copies split per channel."""
        atoms = []
        for m in self.fitted(n_v, n_d):
            if isinstance(m, Repeated) and m.independent:
                b = m.base
                psi, P = b.factor()
                for k in range(m.count):
                    atoms.append(Atom(f"{b.name}[{k + 1}]", psi, P, np.arange(k * b.n_v, (k + 1) * b.n_v),
                                      np.arange(k * b.n_d, (k + 1) * b.n_d), b.requires_positive, m))
            else:
                psi, P = m.factor()
                atoms.append(Atom(m.name, psi, P, np.arange(n_v), np.arange(n_d), m.requires_positive, m))
        return atoms

    def combined_pi(self, lambdas, n_v: int, n_d: int, omega) -> np.ndarray:
        """``Pi_lambda(jw) = sum_k lambda_k Pi_k(jw)`` (2.22) on the full channel, from the closed
        forms (not from the factorizations)."""
        atoms = self.atoms(n_v, n_d)
        lambdas = np.asarray(lambdas, dtype=float).ravel()
        if lambdas.size != len(atoms):
            raise DimensionError(f"combined_pi: {len(atoms)} lambdas needed, got {lambdas.size}")
        omega = np.atleast_1d(np.asarray(omega, float))
        out = np.zeros((omega.size, n_v + n_d, n_v + n_d), complex)
        for lam, at in zip(lambdas, atoms):
            base = at.source.base if (isinstance(at.source, Repeated) and at.source.independent) else at.source
            Pi = base.pi(omega)
            idx = np.concatenate([at.v_index, n_v + at.d_index])
            out[:, idx[:, None], idx[None, :]] += lam * Pi
        return out


class StackedUncertainty(Uncertainty):
    """Block-diagonal uncertainty ``diag(Delta_1, ..., Delta_N)`` on a stacked channel, each block
    with its own multipliers (agents with different delays, say); atoms are named ``name@i``.

    Every block must contain a norm-bound multiplier, or none may (then only hard IQCs, with
    ``X >= 0``): a norm bound on some blocks only would not give the whole channel ``Pi_11 > 0``.
    """

    def __init__(self, blocks, channel=("d", "v")):
        blocks = [(u, int(nv), int(nd)) for u, nv, nd in blocks]
        super().__init__(channel, [m for u, _, _ in blocks for m in u.multipliers])
        has_nb = [any(m.requires_positive for m in u.multipliers) for u, _, _ in blocks]
        if any(has_nb) and not all(has_nb):
            raise DimensionError(f"StackedUncertainty: blocks {[k + 1 for k, h in enumerate(has_nb) if not h]} have "
                                 "no NormBound while others do; give every block a NormBound or none (hard IQCs only)")
        self.blocks = blocks

    def atoms(self, n_v: int, n_d: int):
        tv, td = sum(b[1] for b in self.blocks), sum(b[2] for b in self.blocks)
        if (n_v, n_d) != (tv, td):
            raise DimensionError(f"StackedUncertainty: the blocks cover a {td}x{tv} channel, the system's "
                                 f"{self.d_group!r} <- {self.v_group!r} is {n_d}x{n_v}")
        out, ov, od = [], 0, 0
        for k, (u, nv, nd) in enumerate(self.blocks, start=1):
            for at in u.atoms(nv, nd):
                out.append(dataclasses.replace(at, name=f"{at.name}@{k}", v_index=at.v_index + ov,
                                               d_index=at.d_index + od))
            ov, od = ov + nv, od + nd
        return out
