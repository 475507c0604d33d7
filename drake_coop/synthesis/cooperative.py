"""Nested cooperative synthesis (dissertation 2.3.2, 2.3.3; Tables 2.1 steps 10-12 and 2.2).

The cooperative level synthesizes controllers for N agents coupled over their spatial channels
``w = (A kron I) z``. Each agent is a StateSpace, or a GridLPV on a grid shared by all agents
(every synthesis is then on that grid, every analysis at each frozen point), with the groups of
:class:`~drake_coop.synthesis.coop_plants.CooperativeGroups` (spatial ``w -> z``, performance
``w1 -> z1``, control ``u -> y``) and the uncertainty channel ``d -> v`` of its
:class:`~drake_coop.iqc.Uncertainty` (one for all agents, or one per agent). The loop settings
are a :class:`CooperativeLoop`. The F-16 agents of Table 2.4 are built in
:mod:`drake_coop.plants.f16_cooperative`.

What each gamma bounds
----------------------
All gammas are *robust performance of level gamma over the scaled uncertainty set*
Delta_{1/gamma} (2.19)-(2.26), the notion of ``drake-coop nested single``, from ``w1`` (all agents)
to ``z1`` (all agents) of the interconnected closed loop.

* Lumped (:func:`lumped_synthesis`): Table 2.1 steps 10-12, :func:`robust_synthesis` on G-hat
  (:func:`~drake_coop.synthesis.coop_plants.g_hat`); K_nom (no IQCs) and K_rob are both analysed
  by :func:`analyze` on the lumped closed loop.
* Distributed (:func:`distributed_synthesis`): Table 2.2. Per agent the plant G-bar^i (2.42) has
  the spatial output magnified by kappa (2.32); the per-agent certificate
  (:func:`~drake_coop.synthesis.mixed.mixed_robust_performance`) is the dissipation inequality with
  supply ``|w1|^2 - |z1|^2 / gamma^2 + |w|^2 - kappa^2 |z|^2`` (level gamma on performance, level
  one on the spatial channel). Summed over agents, with ``|w|^2 = |A_bb z|^2 <= kappa^2 |z|^2``, it
  is a certificate of the lumped LMI at the same gamma (block-diagonal storage, the agents'
  lambdas): the least common level, from ``max_i gamma_i`` up, at which every agent is certified
  bounds the lumped robust performance (the scaled-set notion is not monotone in the level for a
  fixed multiplier family, so ``max_i gamma_i`` itself can fail).
  :func:`~drake_coop.synthesis.coop_certificates.implied_bound` builds that lumped certificate and
  :meth:`RobustCertificate.verify` re-checks it on the assembled closed loop.

Where the dissertation is ambiguous or wrong (choices made here)
-----------------------------------------------------------------
Its distributed gamma is ``kappa ||H_zw||`` per agent (2.33) with unit level on the spatial
channel. That certifies nothing about the cooperative performance unless it is below one, and
"individually stable agents, hence robustly stable" (2.3.2.1) is false for cycles. We use the
mixed-level supply above: sound for every gamma, and it needs ``kappa ||H_zw|| < 1``.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.graphs.graph import as_adjacency
from drake_coop.iqc.distributed import kappa as kappa_of
from drake_coop.lmi import SolveOptions
from drake_coop.network.cooperative import CooperativeSystem
from drake_coop.parallel import as_executor
from drake_coop.synthesis.coop_plants import (P_GROUP, Q_GROUP, CooperativeGroups, agent_grid, at_level, check_agents,
                                              content_key, filter_states, frozen_points, g_hat, grid_plants, lumped_uncertainty, on_grid,
                                              per_agent_uncertainty, spatial_plant)
from drake_coop.synthesis.coop_results import AgentSynthesis, DistributedSynthesis, LumpedSynthesis, SynthesisTiming
from drake_coop.synthesis.hinf import check_hinf_method
from drake_coop.synthesis.mixed import FAST, mixed_analysis
from drake_coop.synthesis.robust import analyze, best_of, nominal_synthesis, robust_synthesis

__all__ = ["CooperativeLoop", "lumped_synthesis", "distributed_synthesis", "distributed_syntheses"]


@dataclass(frozen=True)
class CooperativeLoop:
    """Settings of the cooperative loops (lumped and per agent).

    Attributes
    ----------
    max_iter, patience, rel_tol : int, int, float
        The robust loop's iterations, stall limit and relative improvement (:func:`robust_synthesis`).
    backoff : float
        H-inf back-off of every synthesis.
    analysis_tol : float
        Relative tolerance of every level search.
    synthesis_reduction : float or None
        Synthesis on the balanced truncation of each synthesis plant (Hankel singular values below
        this times the largest removed; :func:`drake_coop.linear.reduction.balanced_truncation`),
        every gamma from the IQC analysis of the full closed loop. The robustly closed F-16 agents
        have two states each at ~1e-8; None: the full plants.
    handoff : float or None
        The lumped loop's step 9 (:func:`robust_synthesis`'s ``handoff``). None (the analysis'
        multipliers): on G-hat the analysis keeps the norm-bound weight large, and the handoff's
        largest one runs to its cap (1e6) and costs KYP rounds (Table 2.4 row 1 lumped: 0.1277 /
        0.1131 in 58 s without, 0.1277 / 0.1148 in 834 s with 0.02, one handoff 765 s). The
        distributed loop always keeps its mixed-level analysis' own multipliers.
    hinf_method : {"auto", "lmi", "riccati"}
        How every H-inf synthesis of the loops finds gamma_opt and (R, S) (``method`` of
        :func:`~drake_coop.synthesis.hinf.hinf_synthesis`): "auto" by two Riccati equations from
        :data:`~drake_coop.synthesis.hinf.RICCATI_MIN_STATES` plant states where the plant is regular
        (the per-agent plants of Table 2.4, 13-15 states: the LMI path's levels, a quarter of its
        time), by the elimination SDPs below; "lmi" always by the SDPs; "riccati" always by the
        Riccati equations (a plant without full-rank D12 / D21 is then an error).
    """

    max_iter: int = 6
    patience: int = 2
    rel_tol: float = 1e-3
    backoff: float = 1e-2
    analysis_tol: float = 1e-3
    synthesis_reduction: float | None = 1e-7
    handoff: float | None = None
    hinf_method: str = "auto"

    def __post_init__(self):
        check_hinf_method(self.hinf_method, "CooperativeLoop")
        if self.handoff is not None and not (0 < self.handoff < 1):
            raise DimensionError(f"CooperativeLoop: handoff must be None or in (0, 1), got {self.handoff}")
        if self.synthesis_reduction is not None and not (0 <= self.synthesis_reduction < 1):
            raise DimensionError(f"CooperativeLoop: synthesis_reduction must be None or in [0, 1), got "
                                 f"{self.synthesis_reduction}")
        if self.max_iter < 1 or self.patience < 1 or not (self.rel_tol > 0 and self.analysis_tol > 0):
            raise DimensionError(f"CooperativeLoop: need max_iter, patience >= 1 and rel_tol, analysis_tol > 0; got "
                                 f"{self.max_iter}, {self.patience}, {self.rel_tol}, {self.analysis_tol}")
        if not self.backoff >= 0:
            raise DimensionError(f"CooperativeLoop: backoff must be >= 0, got {self.backoff}")


def _team(agents, adjacency, uncertainty, groups):
    """The agents, adjacency, per-agent uncertainties and groups, checked."""
    if isinstance(agents, CooperativeSystem):
        adjacency = agents.adjacency if adjacency is None else adjacency
        groups = CooperativeGroups(spatial=agents.spatial, performance=agents.performance, control=groups.control)
        agents = agents.agents
    agents = list(agents)
    if not agents:
        raise DimensionError("cooperative synthesis: no agents given")
    if adjacency is None or uncertainty is None:
        raise DimensionError("cooperative synthesis: give the adjacency and the agents' uncertainty")
    A = as_adjacency(adjacency, what="cooperative synthesis adjacency")
    if A.shape != (len(agents), len(agents)):
        raise DimensionError(f"cooperative synthesis: the adjacency is {A.shape[0]} x {A.shape[1]} for "
                             f"{len(agents)} agents")
    uncs = per_agent_uncertainty(uncertainty, len(agents))
    _, points = agent_grid(agents)
    channel = (uncs[0].d_group, uncs[0].v_group)
    n_z = check_agents(on_grid(agents, points[0]), channel, groups)
    return agents, A, uncs, channel, groups, n_z


def _warm_started(analysis, first=None):
    """``analysis(plant, K, start)`` as ``(plant, K) -> (gamma, lambdas, results)`` that starts each
    search at the previous call's (finite) level: K_nom's, then each robust iterate's; the first at
    ``first``."""
    last = [first]

    def ana(p, K):
        out = analysis(p, K, last[0])
        if math.isfinite(out[0]):
            last[0] = out[0]
        return out

    return ana


def lumped_synthesis(agents, adjacency=None, uncertainty=None, *, loop: CooperativeLoop = CooperativeLoop(),
                     groups: CooperativeGroups = CooperativeGroups(), options: SolveOptions | None = None,
                     progress=None) -> LumpedSynthesis:
    """Table 2.1 steps 10-12: K_nom and K_rob on G-hat, both analysed by :func:`analyze`.

    Parameters
    ----------
    agents : sequence of StateSpace or GridLPV, or a CooperativeSystem
        The agents (module docstring for their groups); a CooperativeSystem brings its adjacency
        and its spatial and performance groups.
    adjacency : (N, N) array_like or Graph
        ``a_ij``, the weight of the edge from agent j to agent i.
    uncertainty : Uncertainty or list of Uncertainty
        On each agent's channel ``d -> v`` (one for all, or one per agent), stacked on G-hat.
    loop : CooperativeLoop
    groups : CooperativeGroups
    options : SolveOptions, optional
        Of the syntheses; the analyses default to :data:`~drake_coop.synthesis.mixed.FAST`.
    progress : callable, optional
        Called with each iteration of the robust loop.

    Returns
    -------
    LumpedSynthesis
    """
    tb = time.perf_counter()
    agents, A, uncs, channel, groups, n_z = _team(agents, adjacency, uncertainty, groups)
    perf, (u, y) = groups.performance, groups.control
    unc = lumped_uncertainty(uncs, on_grid(agents, agent_grid(agents)[1][0]), channel)
    plant = grid_plants(agents, lambda ag: g_hat(ag, A, channel, groups))
    build = time.perf_counter() - tb
    t0 = time.perf_counter()
    freqs = []  # the KYP searches' binding frequencies, handed from each analysis to the next
    ana = _warm_started(lambda p, K, start: analyze(p, K, unc, perf, u, y, options=options or FAST,
                                                     rel_tol=loop.analysis_tol, start=start, frequencies=freqs),
                        first="nominal")
    kn = nominal_synthesis(plant, unc, u, y, backoff=loop.backoff, options=options, reduction=loop.synthesis_reduction,
                           hinf_method=loop.hinf_method)
    g_nom, lam_nom, res_nom = ana(plant, kn.controller)
    t_nom = time.perf_counter() - t0
    rob = robust_synthesis(plant, unc, perf, u, y, max_iter=loop.max_iter, rel_tol=loop.rel_tol,
                           backoff=loop.backoff, options=options, analysis_tol=loop.analysis_tol,
                           patience=loop.patience, progress=progress, analysis=ana,
                           reduction=loop.synthesis_reduction, handoff=loop.handoff, hinf_method=loop.hinf_method)
    ref = frozen_points(plant)[0]
    best = best_of(rob, g_nom, kn.controller)
    timing = SynthesisTiming(build_s=build, nominal_s=t_nom, robust_s=rob.time_s, total_s=build + t_nom + rob.time_s,
                             analysis_build_s=sum(r.build_s for r in res_nom),
                             analysis_solve_s=sum(r.solve_s for r in res_nom))
    return LumpedSynthesis(gamma_nom=g_nom, gamma_rob=best.gamma, K_nom=kn.controller, K_rob=best.controller,
                           k_rob_source=best.source, gamma_rob_loop=rob.gamma, history=rob.history,
                           lambda_nom=lam_nom, lambda_rob=rob.lambdas, x_size=ref.n_states + filter_states(ref, unc),
                           plant=plant, uncertainty=unc, timing=timing, analysis_nom=res_nom)


@dataclass(frozen=True)
class _AgentJob:
    """One agent's synthesis problem (module level, so process and dask workers can run it)."""

    plant: object
    uncertainty: object
    loop: CooperativeLoop
    options: object
    control: tuple
    n_spatial: int


def _agent_job(job: _AgentJob) -> AgentSynthesis:
    """K_nom and K_rob of one agent on G-bar^i, both analysed by the mixed-level certificate."""
    t0 = time.perf_counter()
    plant, unc, loop, (u, y) = job.plant, job.uncertainty, job.loop, job.control
    ana = _warm_started(lambda p, K, start: mixed_analysis(p, K, unc, job.options, loop.analysis_tol, start=start,
                                                            unit_rows=job.n_spatial, control=job.control))
    kn = nominal_synthesis(plant, unc, u=u, y=y, backoff=loop.backoff, options=job.options,
                           reduction=loop.synthesis_reduction, hinf_method=loop.hinf_method)
    g_nom, _, res_nom = ana(plant, kn.controller)
    t_nom = time.perf_counter() - t0
    rob = robust_synthesis(plant, unc, (P_GROUP, Q_GROUP), u, y, max_iter=loop.max_iter, rel_tol=loop.rel_tol,
                           backoff=loop.backoff, options=job.options, analysis_tol=loop.analysis_tol,
                           patience=loop.patience, analysis=ana,
                           plant_at=functools.partial(at_level, n_spatial=job.n_spatial),
                           reduction=loop.synthesis_reduction, handoff=None,  # the mixed-level LMI is not analyze's
                           hinf_method=loop.hinf_method)
    best = best_of(rob, g_nom, kn.controller)
    wall = time.perf_counter() - t0
    timing = SynthesisTiming(nominal_s=t_nom, robust_s=rob.time_s, wall_s=wall, total_s=wall,
                             analysis_build_s=sum(r.build_s for r in res_nom),
                             analysis_solve_s=sum(r.solve_s for r in res_nom))
    return AgentSynthesis(gamma_nom=g_nom, gamma_rob=best.gamma, K_nom=kn.controller, K_rob=best.controller,
                          k_rob_source=best.source, gamma_rob_loop=rob.gamma, history=rob.history, timing=timing,
                          analysis_nom=res_nom, analysis_rob=rob.analysis if best.source == "robust loop" else res_nom)


def distributed_synthesis(agents, adjacency=None, uncertainty=None, *, loop: CooperativeLoop = CooperativeLoop(),
                          groups: CooperativeGroups = CooperativeGroups(), executor=None,
                          options: SolveOptions | None = None, dedupe: bool = False,
                          solved: dict | None = None) -> DistributedSynthesis:
    """Table 2.2: one synthesis per agent on G-bar^i (kappa of (2.32) on z), through ``executor``.

    Parameters
    ----------
    agents, adjacency, uncertainty, loop, groups, options
        As in :func:`lumped_synthesis`; each agent's uncertainty stays on its own channel.
    executor : str or Executor, optional
        Where the per-agent jobs run (:func:`drake_coop.parallel.as_executor`: ``"inline"``,
        ``"process:N"``, ``"dask:N"``, an address, or an executor); default in-process.
    dedupe : bool
        Solve identical agent problems (same plant matrices at every grid point, same uncertainty
        object) once, and say so in the result (``solved_agents``).
    solved : dict, optional
        Agent results kept across calls, filled here: an agent problem found in it (the same plant at
        every grid point, uncertainty, loop settings, options and groups: the numbers, by
        :func:`~drake_coop.synthesis.coop_plants.content_key`) is taken from it, not solved again
        (``reused_agents`` of the result). A table of teams passes one dict to all of them: Table 2.4's
        directed cycles have the agents of the directed paths with the same N (same kappa).

    Returns
    -------
    DistributedSynthesis
    """
    tb = time.perf_counter()
    built = _team_jobs(agents, adjacency, uncertainty, loop, groups, options, dedupe)
    return _run_team(built, time.perf_counter() - tb, executor, solved, dedupe)


def _run_team(built, build: float, executor, solved, dedupe) -> DistributedSynthesis:
    """The agent jobs of a team (:func:`_team_jobs`) not in ``solved`` run on ``executor``; the result."""
    A, uncs, groups, n_z, kap, plants, jobs, index = built
    ex, owned = as_executor(executor)
    t0 = time.perf_counter()
    job_keys = [_job_key(job) for job in jobs] if solved is not None else [None] * len(jobs)
    todo = [k for k, key in enumerate(job_keys) if solved is None or key not in solved]
    try:
        fresh = ex.map(_agent_job, [jobs[k] for k in todo]) if todo else []
    finally:
        if owned:
            ex.close()
    wall = time.perf_counter() - t0
    if solved is not None:
        solved.update({job_keys[k]: out for k, out in zip(todo, fresh)})
        outs = [solved[key] for key in job_keys]
    else:
        outs = list(fresh)
    per = [outs[k] for k in index]
    ref = frozen_points(plants[0])[0]
    return DistributedSynthesis(kappa=kap, gamma_nom=max(a.gamma_nom for a in per),
                                gamma_rob=max(a.gamma_rob for a in per), agents=per, plants=plants,
                                uncertainty=uncs, adjacency=A, groups=groups, n_spatial=n_z,
                                x_size=ref.n_states + filter_states(ref, uncs[0]),
                                timing=SynthesisTiming(build_s=build, wall_s=wall, total_s=build + wall),
                                solved_agents=len(todo), dedupe=bool(dedupe), executor=ex.kind,
                                per_agent_wall_s=[o.timing.wall_s for o in outs], reused_agents=len(jobs) - len(todo))


def _team_jobs(agents, adjacency, uncertainty, loop, groups, options, dedupe):
    """A team's agent problems: ``(A, uncertainties, groups, n_spatial, kappa, plants, jobs, index)``,
    ``jobs`` the distinct ones (all with ``dedupe`` False) and ``index[i]`` agent i's job."""
    agents, A, uncs, channel, groups, n_z = _team(agents, adjacency, uncertainty, groups)
    kap = kappa_of(A, n_z)
    plants = [grid_plants([G], lambda ag: spatial_plant(ag[0], kap, channel, groups)) for G in agents]
    keys, jobs, index = {}, [], []
    for i, p in enumerate(plants):
        key = (np.round(np.concatenate([np.ravel(M) for s in frozen_points(p) for M in (s.A, s.B, s.C, s.D)]),
                        12).tobytes(), next(k for k, v in enumerate(uncs) if v is uncs[i])) if dedupe else i
        if key not in keys:
            keys[key] = len(jobs)
            jobs.append(_AgentJob(p, uncs[i], loop, options, groups.control, n_z))
        index.append(keys[key])
    return A, uncs, groups, n_z, kap, plants, jobs, index


def distributed_syntheses(teams, *, executor=None, solved: dict | None = None) -> list:
    """:func:`distributed_synthesis` of several teams with the agent problems of all of them in one map on
    ``executor``: each distinct problem (by content, as ``solved`` keys them; also in teams without
    ``dedupe``) solved once, those of the largest teams first (a packing order only: every problem is
    solved on its own), then each team assembled from them. A table of teams on a cluster then runs all
    its agent problems at once, not team by team (two or three at a time).

    Parameters
    ----------
    teams : list of dict
        Each the keyword arguments of :func:`distributed_synthesis` for one team (``agents``,
        ``adjacency``, ``uncertainty``, and optionally ``loop``, ``groups``, ``options``, ``dedupe``).
    executor : str or Executor, optional
        As in :func:`distributed_synthesis`.
    solved : dict, optional
        Agent results kept across calls (:func:`distributed_synthesis`), filled here.

    Returns
    -------
    list of DistributedSynthesis
        One per team, in order; each counts its agent problems as ``reused_agents`` (solved in the
        common map, or before it) and keeps every job's wall time in ``per_agent_wall_s``.
    """
    solved = {} if solved is None else solved
    allowed = {"agents", "adjacency", "uncertainty", "loop", "groups", "options", "dedupe"}
    found, builds = [], []  # (team size, key, job) of every team's problems; each team's jobs, built once
    for team in teams:
        bad = set(team) - allowed
        if bad:
            raise DimensionError(f"distributed_syntheses: unknown team arguments {sorted(bad)}")
        tb = time.perf_counter()
        built = _team_jobs(team.get("agents"), team.get("adjacency"), team.get("uncertainty"),
                           team.get("loop", CooperativeLoop()), team.get("groups", CooperativeGroups()),
                           team.get("options"), team.get("dedupe", False))
        builds.append((built, time.perf_counter() - tb, team.get("dedupe", False)))
        found += [(built[0].shape[0], _job_key(job), job) for job in built[6]]
    pending = {}
    for _, key, job in sorted(found, key=lambda f: -f[0]):  # stable: team order within a size
        if key not in solved:
            pending.setdefault(key, job)
    ex, owned = as_executor(executor)
    try:
        if pending:
            solved.update(zip(pending, ex.map(_agent_job, list(pending.values()))))
        return [_run_team(built, build, ex, solved, dedupe) for built, build, dedupe in builds]
    finally:
        if owned:
            ex.close()


def _job_key(job: _AgentJob) -> tuple:
    """What makes two agent jobs the same problem (:func:`distributed_synthesis`, ``solved``)."""
    return (content_key(frozen_points(job.plant), job.uncertainty), repr(job.loop), repr(job.options),
            tuple(job.control), job.n_spatial)
