"""Certificates of the distributed cooperative synthesis (Table 2.2): the per-agent mixed-level
certificates of :mod:`drake_coop.synthesis.mixed` assembled into a certificate of the lumped
LMI of the interconnected closed loop, the least common level at which they do, and the
independent lumped IQC cross-check.

Summed over agents, with ``|w|^2 = |A_bb z|^2 <= kappa^2 |z|^2``, the per-agent dissipation
inequalities (supply ``|w1|^2 - |z1|^2 / gamma^2 + |w|^2 - kappa^2 |z|^2``) certify the lumped
LMI at the same gamma with block-diagonal storage and the agents' lambdas;
:meth:`~drake_coop.iqc.certificate.RobustCertificate.verify` re-checks it on the assembled loop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from drake_coop.errors import DimensionError, OptionError
from drake_coop.iqc.analysis import robust_performance
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import extended_system, storage_psd
from drake_coop.iqc.scaled import kyp_scaled_margin, level_scaled, scaled_margin
from drake_coop.linear.interconnect import merge_groups
from drake_coop.linear.norms import hinf_norm
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions, ladder_level
from drake_coop.parallel import map_on
from drake_coop.synthesis.coop_plants import (P_GROUP, Q_GROUP, CooperativeGroups, content_key, cooperative_system,
                                              frozen_points, lumped_uncertainty, per_agent_uncertainty)
from drake_coop.synthesis.coop_results import DistributedSynthesis
from drake_coop.synthesis.mixed import FAST
from drake_coop.linear.balance import balance_states, balanced

__all__ = ["agent_closed_loop", "assembled_closed_loop", "assemble_certificate", "implied_bound", "implied_bounds",
           "implied_bounds_of", "ImpliedBound", "BoundPoint", "BOUND_RESOLUTION", "WITNESSES"]

#: the relative gap to which :func:`implied_bound` closes the step of its ladder that holds the bound
BOUND_RESOLUTION = 1e-3
#: the sources of the per-agent (X, lambda) of :func:`assemble_certificate`
WITNESSES = ("auto", "kyp", "lmi")


def _sources(witness: str) -> tuple:
    """The witness sources tried in turn for ``witness`` (``"auto"``: the KYP witnesses, then the LMI's)."""
    return ("kyp", "lmi") if witness == "auto" else (witness,)


def agent_closed_loop(plant: StateSpace, K: StateSpace, control=("u", "y")) -> StateSpace:
    """``F_l(G-bar^i, K^i)`` (inputs ``d, p``; outputs ``v, q``), balanced as the analysis does."""
    H = plant.lft_lower(K, inputs=control[0], outputs=control[1])
    return balanced(H, balance_states([(H.A, H.B, H.C)]))


def assembled_closed_loop(closed_loops, A, kap: float, uncertainty=None,
                          groups: CooperativeGroups = CooperativeGroups(), n_spatial: int = 1) -> StateSpace:
    """The cooperative closed loop of per-agent closed loops (as from :func:`agent_closed_loop`):
    the last ``n_spatial`` rows of ``q`` (the spatial output) divided by ``kap``, ``w = (A kron I) z``
    closed; flat groups ``d, w1`` / ``v, z1``; states agent-major. ``uncertainty`` (one, or one per
    agent) names the channel (default ``d``, ``v``)."""
    uncs = per_agent_uncertainty(uncertainty, len(closed_loops)) if uncertainty is not None else None
    d, v = (uncs[0].d_group, uncs[0].v_group) if uncs else ("d", "v")
    (w, z), (w1, z1) = groups.spatial, groups.performance
    parts = []
    for H in closed_loops:
        g = np.ones((H.n_outputs, 1))
        stop = H.output_slice(Q_GROUP).stop
        g[stop - n_spatial:stop] = 1.0 / kap
        nq, nd, nv = H.output_size(Q_GROUP), H.input_size(d), H.output_size(v)
        parts.append(H.scale_outputs(g).regroup(inputs={d: nd, w1: H.input_size(P_GROUP) - n_spatial, w: n_spatial},
                                                outputs={v: nv, z1: nq - n_spatial, z: n_spatial}))
    lumped = cooperative_system(parts, A, groups).lumped()
    return merge_groups(lumped, outputs={v: v, z1: z1}, inputs={d: d, w1: w1}, name="cooperative closed loop")


def assemble_certificate(closed_loops, A, kap: float, unc, gamma: float, options: SolveOptions | None = None, *,
                         groups: CooperativeGroups = CooperativeGroups(), n_spatial: int = 1,
                         witness: Literal["auto", "kyp", "lmi"] = "auto"):
    """Per-agent mixed certificates at the common level ``gamma``, assembled into a certificate of the
    lumped LMI of :func:`assembled_closed_loop` (block-diagonal storage, the agents' lambdas).

    ``unc``: one Uncertainty for all agents, or one per agent; ``groups`` and ``n_spatial`` (the
    size of each agent's spatial signal) as the distributed synthesis had them. Returns ``(certificate,
    per_agent_certificates)``; the certificate is None if some agent is not certified at
    ``gamma``. ``certificate.verify()`` re-checks the lumped LMI independently. Agents whose closed loops
    and uncertainty are the same numbers (:func:`~drake_coop.synthesis.coop_plants.content_key`) share one
    per-agent LMI and its certificate.

    ``witness``: where each agent's (X, lambda) comes from. ``"kyp"``: its KYP search at ``gamma``
    (:func:`~drake_coop.iqc.scaled.kyp_scaled_margin`: the agent's LMI in the frequency domain, X from
    the Riccati equation, the certificate verified; agents whose storage needs a sign have none).
    ``"lmi"``: the most strictly feasible (X, lambda) of each agent's LMI (clarabel). ``"auto"``: the
    KYP witnesses when every agent has one and their assembly verifies, else the LMI's. On the
    distributed Table 2.4 the KYP witnesses exist at levels where clarabel's margin of the same LMI
    came out below zero (row 14's K_nom: refused up to 1.23 x the agents' level; every assembly of
    KYP witnesses there verified), and cost a fifth of the SDP.
    """
    if witness not in WITNESSES:
        raise OptionError(f"assemble_certificate: witness must be 'auto', 'kyp' or 'lmi', got {witness!r}")
    uncs = per_agent_uncertainty(unc, len(closed_loops))
    sources = _sources(witness)
    for source in sources:
        ok, certs = _agent_certificates(closed_loops, uncs, gamma, options, n_spatial, kyp=source == "kyp")
        cert = _assembled(closed_loops, A, kap, uncs, gamma, groups, n_spatial, certs) if ok else None
        # the last source's assembly is the caller's to verify; an earlier one must verify to be taken
        if source == sources[-1] or (cert is not None and cert.verify()):
            return cert, certs


def _agent_certificates(closed_loops, uncs, gamma, options, n_spatial, kyp: bool):
    """``(all found, [certificate per agent found])`` at ``gamma``: by each agent's KYP search (``kyp``)
    or the most strictly feasible point of its LMI; stops at the first agent without one."""
    certs, solved = [], {}
    for H, u in zip(closed_loops, uncs):
        # identical agents (the same closed loop to 12 digits, the same uncertainty) have the same LMI: it is
        # solved once and its certificate used for each of them (the assembled certificate is checked on the
        # lumped LMI of the actual loops). Table 2.4 row 13, N = 20 with two distinct agents: 40 LMIs per
        # level otherwise, 76 s of the row's 87 s
        key = content_key([H], u)
        if key not in solved:
            x_psd = storage_psd(H, u)
            if kyp:  # the KYP lemma gives a storage of any sign only
                w = None if x_psd else kyp_scaled_margin(H, u, (P_GROUP, Q_GROUP), gamma, options=options or FAST,
                                                         unit_rows=n_spatial, lmi_fallback=False)[1]
            else:
                # by clarabel alone: a level refused there is followed by a higher one, and the backends'
                # chain spent ~100 s per refused level on row 4 (SCS "solved inaccurate")
                w = scaled_margin(H, u, (P_GROUP, Q_GROUP), gamma, options=options or FAST, x_psd=x_psd,
                                  unit_rows=n_spatial)[1]
            solved[key] = w[0] if w is not None else None
        if solved[key] is None:
            return False, certs
        certs.append(solved[key])
    return True, certs


def _assembled(closed_loops, A, kap, uncs, gamma, groups, n_spatial, certs) -> RobustCertificate:
    """The lumped certificate of the agents' ``certs`` (block-diagonal storage, their lambdas)."""
    HL = assembled_closed_loop(closed_loops, A, kap, uncs, groups, n_spatial)
    lunc = lumped_uncertainty(uncs, closed_loops, (uncs[0].d_group, uncs[0].v_group))
    ext = level_scaled(extended_system(HL, lunc, groups.performance, v_scale=1.0 / gamma), gamma)
    n_pl = [H.n_states for H in closed_loops]
    n_ps = [c.ext.n_states - n for c, n in zip(certs, n_pl)]
    idx, off_x, off_p = [], 0, sum(n_pl)
    for n, m in zip(n_pl, n_ps):
        idx.append(np.r_[np.arange(off_x, off_x + n), np.arange(off_p, off_p + m)])
        off_x, off_p = off_x + n, off_p + m
    X = np.zeros((ext.n_states, ext.n_states))
    for c, ii in zip(certs, idx):
        X[np.ix_(ii, ii)] = c.X
    lam = np.concatenate([c.lambdas for c in certs])
    return RobustCertificate(ext, 0.5 * (X + X.T), lam, gamma, lmi_level=1.0, x_psd=certs[0].x_psd)


@dataclass(frozen=True)
class BoundPoint:
    """The cooperative bound at one grid point (:class:`ImpliedBound`).

    Attributes
    ----------
    verified : bool
        The assembled certificate verified at the common level (at every point).
    stable : bool
        The assembled closed loop is stable.
    lumped_gamma, nominal_hinf : float or None
        With ``lumped_check``: the lumped IQC level of the assembled closed loop (an independent
        number, at most the bound) and its nominal H-inf norm ``w1 -> z1``.
    """

    verified: bool
    stable: bool
    lumped_gamma: float | None = None
    nominal_hinf: float | None = None

    def as_dict(self) -> dict:
        out = {"verified": self.verified, "stable": self.stable}
        if self.lumped_gamma is not None:
            out.update(lumped_gamma=self.lumped_gamma, nominal_hinf=self.nominal_hinf)
        return out


@dataclass(frozen=True)
class ImpliedBound:
    """Result of :func:`implied_bound`.

    Attributes
    ----------
    gamma : float
        The verified common level, or ``agents_max`` when none was found (``verified`` False).
    agents_max : float
        ``max_i`` of the per-agent certificates.
    verified : bool
        A common level was certified at every grid point.
    points : list of BoundPoint
    certificates : list of RobustCertificate
        The assembled lumped certificates at the common level, one per grid point (empty if none).
    tried : list of (float, bool)
        Every common level tried, in order, and whether it was certified at every grid point.
    """

    gamma: float
    agents_max: float
    verified: bool
    points: list = field(default_factory=list)
    certificates: list = field(default_factory=list, repr=False)
    tried: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """The plain-data form the studies write (``gamma, agents_max, verified, points, tried``)."""
        return {"gamma": self.gamma, "agents_max": self.agents_max, "verified": self.verified,
                "points": [p.as_dict() for p in self.points],
                "tried": [[float(level), bool(ok)] for level, ok in self.tried]}


def implied_bound(result: DistributedSynthesis, A=None, *, which: Literal["K_nom", "K_rob"] = "K_rob",
                  options: SolveOptions | None = None, lumped_check: bool = False,
                  max_raise: float = 0.25, resolution: float | None = BOUND_RESOLUTION,
                  witness: Literal["auto", "kyp", "lmi"] = "auto") -> ImpliedBound:
    """The cooperative bound implied by a distributed result (LTI plants or each grid point): the
    least common level, from ``gamma = max_i gamma_i`` up, at which the per-agent certificates
    assemble into a verified lumped certificate. The scaled-set notion is not monotone in the
    level for a fixed multiplier family (an agent certified at its own gamma_i can fail at a
    larger common one, and a fresh solve at an agent's own boundary level can fail numerically),
    so the levels ``gamma (1 + 1e-6)`` and then ``gamma (1 + 1e-3 * 2^k)`` up to
    ``gamma (1 + max_raise)`` are tried. ``A``: the adjacency (default the result's). With
    ``lumped_check`` also the lumped IQC analysis of the assembled closed loop (independent number,
    must be <= the bound) and its nominal H-inf norm.

    ``resolution``: when the first certified level of that ladder is not its first, the gap to the
    refused level below it is bisected (geometric midpoints) until the certified and the refused
    level are within this relative distance; the bound is the least level certified. The ladder's
    steps double, so without this the bound sits up to a whole step (3.2 % at the sixth) above a
    certified level, and which step it lands on moves with the last digits of the controllers. None:
    the ladder alone. ``ImpliedBound.tried`` lists every level tried and its verdict. ``witness``: the
    per-agent (X, lambda) of each level (:func:`assemble_certificate`; ``"auto"``: the KYP witnesses,
    then the LMI's where those do not verify, each assembly verified once)."""
    if which not in ("K_nom", "K_rob"):
        raise DimensionError(f"implied_bound: which must be 'K_nom' or 'K_rob', got {which!r}")
    if witness not in WITNESSES:
        raise OptionError(f"implied_bound: witness must be 'auto', 'kyp' or 'lmi', got {witness!r}")
    if resolution is not None and not (0.0 < resolution < 1.0):
        raise DimensionError(f"implied_bound: resolution must be in (0, 1) or None, got {resolution!r}")
    A = result.adjacency if A is None else A
    g0 = result.gamma_rob if which == "K_rob" else result.gamma_nom
    if not math.isfinite(g0):
        return ImpliedBound(g0, g0, False)
    kap, uncs = result.kappa, result.uncertainty
    levels = [g0 * (1 + 1e-6)]
    while levels[-1] < g0 * (1 + max_raise):
        levels.append(g0 * (1 + 1e-3 * 2 ** (len(levels) - 1)))
    Ks, groups, n_z = getattr(result, which), result.groups, result.n_spatial
    loops = [[agent_closed_loop(frozen_points(p)[k], frozen_points(K)[k], groups.control)
              for p, K in zip(result.plants, Ks)] for k in range(len(frozen_points(result.plants[0])))]

    def certified(level):
        """The assembled certificates at ``level`` (every grid point), or None where one fails."""
        certs = []
        for cls in loops:
            for source in _sources(witness):
                c = assemble_certificate(cls, A, kap, uncs, level, options, groups=groups, n_spatial=n_z,
                                         witness=source)[0]
                if c is not None and c.verify():
                    certs.append(c)
                    break
            else:
                return None
        return certs

    # the least level certified at every grid point
    common, certificates, tried = ladder_level(certified, levels, resolution)
    certificates = certificates or []
    points = []
    for cls in loops:
        HL = assembled_closed_loop(cls, A, kap, uncs, groups, n_z)
        lumped = nominal = None
        if lumped_check:
            lunc = lumped_uncertainty(uncs, cls, (uncs[0].d_group, uncs[0].v_group))
            # no start: a guess makes the bisection walk from it, and the lumped level is far below the
            # distributed bound (row 1: 0.22 against 0.97); bisection on [0, 1] (doubled if need be)
            lumped = robust_performance(HL, lunc, groups.performance, scaled=True, options=options or FAST,
                                        rel_tol=1e-3).gamma
            nominal = hinf_norm(HL.subsystem(outputs=groups.performance[1], inputs=groups.performance[0]))
        points.append(BoundPoint(common is not None, bool(HL.is_stable()), lumped, nominal))
    return ImpliedBound(common if common is not None else g0, g0, common is not None, points, certificates, tried)


@dataclass(frozen=True)
class _BoundJob:
    """One :func:`implied_bound` call (module level, so process and dask workers can run it)."""

    result: DistributedSynthesis
    A: object
    which: str
    options: object
    lumped_check: bool
    max_raise: float
    resolution: float | None = BOUND_RESOLUTION
    witness: str = "auto"


def _bound_job(job: _BoundJob) -> ImpliedBound:
    return implied_bound(job.result, job.A, which=job.which, options=job.options, lumped_check=job.lumped_check,
                         max_raise=job.max_raise, resolution=job.resolution, witness=job.witness)


def implied_bounds(result: DistributedSynthesis, A=None, *, which=("K_nom", "K_rob"), executor=None,
                   options: SolveOptions | None = None, lumped_check: bool = False,
                   max_raise: float = 0.25, resolution: float | None = BOUND_RESOLUTION,
                   witness: Literal["auto", "kyp", "lmi"] = "auto") -> dict:
    """:func:`implied_bound` of each controller set in ``which``, side by side on ``executor`` (an
    Executor, a spec string or None: in-process; :func:`drake_coop.parallel.map_on`). The workers get
    the result without the agents' synthesis histories and analyses, which the bound does not read.
    Returns ``{which: ImpliedBound}``."""
    return implied_bounds_of([result], [A], which=which, executor=executor, options=options,
                             lumped_checks=[lumped_check], max_raise=max_raise, resolution=resolution,
                             witness=witness)[0]


def implied_bounds_of(results, adjacencies=None, *, which=("K_nom", "K_rob"), executor=None,
                      options: SolveOptions | None = None, lumped_checks=None, max_raise: float = 0.25,
                      resolution: float | None = BOUND_RESOLUTION,
                      witness: Literal["auto", "kyp", "lmi"] = "auto") -> list:
    """:func:`implied_bounds` of several distributed results in one map on ``executor`` (every result's
    controller sets at once: a table of teams keeps all its workers busy). ``adjacencies`` and
    ``lumped_checks``: one per result (default each result's adjacency, no lumped check). Returns one
    ``{which: ImpliedBound}`` per result, in order."""
    results = list(results)
    adjacencies = [None] * len(results) if adjacencies is None else list(adjacencies)
    lumped_checks = [False] * len(results) if lumped_checks is None else list(lumped_checks)
    if not len(adjacencies) == len(lumped_checks) == len(results):
        raise DimensionError(f"implied_bounds_of: {len(results)} results, {len(adjacencies)} adjacencies and "
                             f"{len(lumped_checks)} lumped_checks")
    for k in which:
        if k not in ("K_nom", "K_rob"):
            raise DimensionError(f"implied_bounds: which must name 'K_nom' or 'K_rob', got {k!r}")
    jobs = []
    for res, A, lc in zip(results, adjacencies, lumped_checks):
        slim = dataclasses.replace(res, agents=[dataclasses.replace(a, history=[], analysis_nom=[], analysis_rob=[])
                                                for a in res.agents])
        jobs += [_BoundJob(slim, A, k, options, bool(lc), float(max_raise), resolution, witness) for k in which]
    # the largest teams first (a packing order: their checks take longest); results in the given order
    order = sorted(range(len(jobs)), key=lambda j: -len(jobs[j].result.agents))
    done = map_on(executor, _bound_job, [jobs[j] for j in order])
    outs = [None] * len(jobs)
    for j, out in zip(order, done):
        outs[j] = out
    n = len(which)
    return [dict(zip(which, outs[i * n:(i + 1) * n])) for i in range(len(results))]
