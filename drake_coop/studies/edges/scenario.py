"""Scenarios of the edge-weight studies of chapter 3 (``drake-coop edges nominal|robust|envelope``).

and of the distributed study of chapter 4 (``drake-coop edges distributed``). Runners live in
:mod:`drake_coop.studies.edges.chapter3` and :mod:`drake_coop.studies.edges.distributed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Literal

from drake_coop.scenario import ScenarioValueError, require, require_size
from drake_coop.studies.common import MACH_RANGE, ALTITUDE_RANGE_FT, FlightCondition, require_executor
from drake_coop.studies.registry import register_study

__all__ = ["EdgesNominalScenario", "EdgesRobustScenario", "EdgesEnvelopeScenario", "EdgesDistributedScenario",
           "Uncertain", "TimeDomain", "Disturbances", "MAX_SIMULATED_S", "MAX_SAMPLES"]

#: Longest simulated time [s] and most logged samples of the Drake runs (the dissertation's runs
#: are 10-20 s with a few thousand samples).
MAX_SIMULATED_S = 1000.0
MAX_SAMPLES = 100_001


@dataclass(frozen=True)
class Uncertain:
    """The uncertainty channel of 3.2.2 / 3.3.2 on every agent.

    Attributes
    ----------
    multipliers : list of str
        Names among ``norm_bound``, ``sector``, ``zames_falb`` ((3.62): norm bound and Zames-Falb).
    d_gain : float
        How strongly ``d`` enters: ``u = -K x + w1 + w + d_gain * d``; ``v = w`` (the incoming
        spatial signal, the feed-forward channel z1 = E1 w of (3.33)).
    """

    multipliers: List[Literal["norm_bound", "sector", "zames_falb"]] = field(
        default_factory=lambda: ["norm_bound", "zames_falb"])
    d_gain: float = 1.0

    def __post_init__(self):
        known = {"norm_bound", "sector", "zames_falb"}
        bad = [m for m in self.multipliers if m not in known]
        require(not bad, "multipliers", f"unknown multipliers {bad}; known are {sorted(known)}")
        require(len(self.multipliers) > 0, "multipliers", "give at least one")
        require(math.isfinite(self.d_gain) and 0 < self.d_gain <= 1e6, "d_gain", f"must be in (0, 1e6], got {self.d_gain}")


@dataclass(frozen=True)
class TimeDomain:
    """The Drake comparison of Fig. 3.9: initial vs synthesized adjacency under (3.64).

    Attributes
    ----------
    t_final : float
        Simulated time [s].
    step_agent : int
        Agent (1-based) whose ``w1`` gets a unit step at t = 0.
    t_set, zeta : float
        The uncertainty ``d_i = delta(t) v_i`` of (3.64) switches on at ``t_set`` for ``zeta`` s.
    samples : int
        Logged samples.
    """

    t_final: float = 10.0
    step_agent: int = 1
    t_set: float = 1.0
    zeta: float = 3.0
    samples: int = 401

    def __post_init__(self):
        require(0 < self.t_final <= MAX_SIMULATED_S, "t_final", f"must be in (0, {MAX_SIMULATED_S:g}] s, got {self.t_final}")
        require(1 <= self.step_agent <= 3, "step_agent", f"must be 1, 2 or 3 (three agents), got {self.step_agent}")
        require(0 <= self.t_set <= self.t_final, "t_set", f"must be in [0, t_final], got {self.t_set}")
        require(0 < self.zeta <= MAX_SIMULATED_S, "zeta", f"must be in (0, {MAX_SIMULATED_S:g}] s, got {self.zeta}")
        require(self.samples >= 2, "samples", f"must be >= 2, got {self.samples}")
        require_size(self.samples, "samples", MAX_SAMPLES, "logged samples")


@register_study("edges-nominal", runner="drake_coop.studies.edges.chapter3:run_nominal", default_file="edges_nominal.yaml",
                summary="nominal edge-weight sLMI on the three-F-16 system (Fig. 3.6)", command=("edges", "nominal"))
@dataclass(frozen=True)
class EdgesNominalScenario:
    """Algorithm 1 on the chapter-3 system: A(a) of (3.59) from a0.

    Attributes
    ----------
    study : str
        ``"edges-nominal"``.
    flight_condition : FlightCondition
    a0 : float
        Start of the sLMI (the dissertation's 0.3).
    sweep_points : int
        Points of the true-norm sweep over a in [0, 1] (the dissertation's step 0.1: 11).
    check_points : int
        Points of the fine independent sweep the sLMI result is compared with.
    max_iter, tol, proximal : sLMI settings.
    """

    study: str = "edges-nominal"
    name: str = "three F-16 agents, nominal edge weights"
    description: str = "Sequential LMIs (Algorithm 1) on A(a) of (3.59) at h = 1000 ft, M = 0.35."
    flight_condition: FlightCondition = field(default_factory=FlightCondition)
    a0: float = 0.3
    sweep_points: int = 11
    check_points: int = 201
    max_iter: int = 100
    tol: float = 1e-6
    proximal: float = 1e-3

    def __post_init__(self):
        require(0.0 <= self.a0 <= 1.0, "a0", f"must be in [0, 1], got {self.a0}")
        require(self.sweep_points >= 3, "sweep_points", f"need >= 3 points, got {self.sweep_points}")
        require(self.check_points >= 3, "check_points", f"need >= 3 points, got {self.check_points}")
        require_size(self.sweep_points, "sweep_points", 10_001, "grid points")
        require_size(self.check_points, "check_points", 100_001, "grid points")
        require(1 <= self.max_iter <= 10_000, "max_iter", f"must be in [1, 10000], got {self.max_iter}")
        require(0 < self.tol < 1, "tol", f"must be in (0, 1), got {self.tol}")
        require(0 <= self.proximal <= 1e6, "proximal", f"must be in [0, 1e6], got {self.proximal}")


@register_study("edges-robust", runner="drake_coop.studies.edges.chapter3:run_robust", default_file="edges_robust.yaml",
                summary="robust edge-weight sLMI with IQCs (Fig. 3.7, Fig. 3.9)", command=("edges", "robust"))
@dataclass(frozen=True)
class EdgesRobustScenario:
    """Algorithm 2 on the chapter-3 system with the uncertainty channel and multipliers (3.62).

    Attributes
    ----------
    rounds, max_iter : int
        Alternations of (sLMI with fixed lambdas, lambda optimization), sLMI steps per round.
    sweep_points : int
        Points of the sweeps with lambda = [1, 0] and with optimized lambda.
    time_domain : TimeDomain
    """

    study: str = "edges-robust"
    name: str = "three F-16 agents, robust edge weights"
    description: str = "Algorithm 2 with the norm-bound and Zames-Falb multipliers of (3.62)."
    flight_condition: FlightCondition = field(default_factory=FlightCondition)
    uncertainty: Uncertain = field(default_factory=Uncertain)
    a0: float = 0.3
    sweep_points: int = 11
    rounds: int = 20
    max_iter: int = 15
    time_domain: TimeDomain = field(default_factory=TimeDomain)

    def __post_init__(self):
        require(0.0 <= self.a0 <= 1.0, "a0", f"must be in [0, 1], got {self.a0}")
        require(self.sweep_points >= 3, "sweep_points", f"need >= 3 points, got {self.sweep_points}")
        require_size(self.sweep_points, "sweep_points", 1001, "grid points (two IQC analyses each)")
        require(1 <= self.rounds <= 1000, "rounds", f"must be in [1, 1000], got {self.rounds}")
        require(1 <= self.max_iter <= 1000, "max_iter", f"must be in [1, 1000], got {self.max_iter}")


#: Most grid points of ``edges envelope``, and the rough cost of one (Algorithm 2, 8 rounds, on
#: one core of the 2-core machine)
MAX_ENVELOPE_POINTS = 400
ENVELOPE_POINT_S = 30.0


@register_study("edges-envelope", runner="drake_coop.studies.edges.chapter3:run_envelope", default_file="edges_envelope.yaml",
                summary="robust edge weights over the flight envelope (Fig. 3.10)", command=("edges", "envelope"),
                options=("executor", "resume"))
@dataclass(frozen=True)
class EdgesEnvelopeScenario:
    """The robust synthesis from a0 at every grid point of the flight envelope (3.3.2, Fig. 3.10).

    Attributes
    ----------
    h_ft, mach : list of float
        Altitudes and Mach numbers of the grid.
    executor : str
        Where the grid points run: ``inline``, ``process``, ``process:N``, ``dask:N`` (a private
        LocalCluster on 127.0.0.1) or ``tcp://host:port`` (:func:`drake_coop.parallel.check_spec`);
        ``--executor`` on the command line.
    resume : bool
        Reuse the points already in the results folder's ``checkpoint.json`` (written after every
        point) when the scenario's other settings are the same.
    """

    study: str = "edges-envelope"
    name: str = "robust edge weights over the flight envelope"
    description: str = "Algorithm 2 from a0 = 0.3 at h = 1000..10000 ft, M = 0.5, 0.6, 0.7."
    h_ft: List[float] = field(default_factory=lambda: [1000.0 * k for k in range(1, 11)])
    mach: List[float] = field(default_factory=lambda: [0.5, 0.6, 0.7])
    uncertainty: Uncertain = field(default_factory=Uncertain)
    a0: float = 0.3
    rounds: int = 8
    max_iter: int = 10
    executor: str = "process"
    resume: bool = True

    def __post_init__(self):
        require(len(self.h_ft) >= 1, "h_ft", "need at least one altitude")
        require(len(self.mach) >= 1, "mach", "need at least one Mach number")
        lo, hi = ALTITUDE_RANGE_FT
        out = [h for h in self.h_ft if not lo <= h <= hi]
        require(not out, "h_ft", f"altitudes must be in [{lo:g}, {hi:g}] ft, got {out}")
        lo, hi = MACH_RANGE
        out = [m for m in self.mach if not lo < m <= hi]
        require(not out, "mach", f"Mach numbers must be in ({lo:g}, {hi:g}], got {out}")
        require_size(len(self.h_ft) * len(self.mach), "h_ft", MAX_ENVELOPE_POINTS,
                     f"grid points ({len(self.h_ft)} altitudes x {len(self.mach)} Mach numbers)",
                     seconds_each=ENVELOPE_POINT_S)
        require(0.0 <= self.a0 <= 1.0, "a0", f"must be in [0, 1], got {self.a0}")
        require(1 <= self.rounds <= 1000, "rounds", f"must be in [1, 1000], got {self.rounds}")
        require(1 <= self.max_iter <= 1000, "max_iter", f"must be in [1, 1000], got {self.max_iter}")
        require_executor(self.executor)


@dataclass(frozen=True)
class Disturbances:
    """The disturbance injection of Fig. 4.4 / 4.5 (4.49) into every agent's ``w1``.

    Agent ``i`` (1-based) gets a pulse of ``-amplitude`` on ``[T1_i, T1_i + width)`` and of
    ``+amplitude`` on ``[T2_i, T2_i + width)``, with ``T1_i = t_first + (i - 1) spacing`` and
    ``T2_i = T1_i + gap``. (4.49) writes the pulses as gains on ``z1``; from rest ``z1`` is zero
    and so would stay any gain times it, hence the pulses are injected as signals (Fig. 4.4 shows
    them as such). The dissertation's times are "arbitrary" and not given.

    Attributes
    ----------
    amplitude, width : float
        Pulse height and duration (dissertation: 1 and 0.5 s).
    t_first, spacing, gap : float
        Pulse times as above [s].
    t_final : float
        Simulated time [s]; every pulse must end before it.
    samples : int
        Logged samples.
    """

    amplitude: float = 1.0
    width: float = 0.5
    t_first: float = 0.5
    spacing: float = 1.0
    gap: float = 2.5
    t_final: float = 20.0
    samples: int = 2001

    def __post_init__(self):
        require(math.isfinite(self.amplitude) and 0 < self.amplitude <= 1e6, "amplitude",
                f"must be in (0, 1e6], got {self.amplitude}")
        require(self.width > 0, "width", f"must be > 0, got {self.width}")
        require(self.t_first >= 0, "t_first", f"must be >= 0, got {self.t_first}")
        require(self.spacing >= 0, "spacing", f"must be >= 0, got {self.spacing}")
        require(self.gap >= self.width, "gap", f"must be >= width ({self.width}) so the pulses do not overlap")
        require(self.t_final > self.t_first, "t_final", f"must be > t_first, got {self.t_final}")
        require(self.t_final <= MAX_SIMULATED_S, "t_final", f"must be <= {MAX_SIMULATED_S:g} s, got {self.t_final}")
        require(self.samples >= 2, "samples", f"must be >= 2, got {self.samples}")
        require_size(self.samples, "samples", MAX_SAMPLES, "logged samples")
        # the simulation's step is bounded by width / 20 (the pulses are discontinuous)
        require_size(math.ceil(20 * self.t_final / self.width), "width", 2_000_000,
                     "integration steps (t_final / (width / 20))")

    def times(self, n_agents: int):
        """``[(T1_i, T2_i)]`` for the agents; a ScenarioValueError if a pulse ends after t_final."""
        out = [(self.t_first + k * self.spacing, self.t_first + k * self.spacing + self.gap) for k in range(n_agents)]
        last = out[-1][1] + self.width
        require(last <= self.t_final, "t_final",
                 f"the last pulse (agent {n_agents}) ends at {last:g} s, after t_final = {self.t_final:g} s")
        return out


@register_study("edges-distributed", runner="drake_coop.studies.edges.distributed:run_distributed_study",
                default_file="edges_distributed.yaml", command=("edges", "distributed"),
                options=("runs", "seed", "executor", "resume"),
                summary="distributed edge-weight synthesis, Algorithm 4 (six agents (4.46), Figs. 4.3, 4.5)")
@dataclass(frozen=True)
class EdgesDistributedScenario:
    """Algorithm 4 on copies of agent (4.46) from Upsilon0 (4.47) (chapter 4.4).

    Attributes
    ----------
    n_agents : int
        Copies of agent (4.46); with 6 the start is (4.47), otherwise a random fully populated
        row-normalized adjacency from ``seed``.
    runs : int
        Extra syntheses from random fully populated row-normalized Upsilon0 (0: none); the
        dissertation's statistics use 100.
    seed : int
        Seed of the numpy Generator for the random starts.
    objective : {"sound", "theorem"}
        Minimize the certified bound of the lumped norm, or Theorem 4.3.2's gamma.
    keep_row_sums : bool
        A row-normalized Upsilon stays row-normalized (as (4.48) is).
    max_loop1, max_loop2 : int
        Iteration limits of loop 1 and loop 2 of Algorithm 4.
    tol : float
        Relative improvement of gamma per loop-1 pass below which the synthesis stops.
    executor : str
        Where the runs and the per-agent parts go: ``inline``, ``process:2``, ``dask:2``,
        ``tcp://host:8786`` (:func:`drake_coop.parallel.check_spec`); ``--executor``.
    resume : bool
        Reuse the ``runs`` already in the results folder's ``checkpoint.json`` (written after every
        run) when the scenario's other settings are the same.
    disturbances : Disturbances
        The Drake comparison of Fig. 4.5.
    """

    study: str = "edges-distributed"
    name: str = "six agents (4.46), distributed edge weights"
    description: str = "Algorithm 4 (synthetic agent cG, neutral interconnections) from Upsilon0 of (4.47)."
    n_agents: int = 6
    runs: int = 0
    seed: int = 0
    objective: Literal["sound", "theorem"] = "sound"
    keep_row_sums: bool = True
    max_loop1: int = 10
    max_loop2: int = 40
    tol: float = 1e-4
    executor: str = "inline"
    resume: bool = True
    disturbances: Disturbances = field(default_factory=Disturbances)

    def __post_init__(self):
        require(self.n_agents >= 2, "n_agents", f"must be >= 2, got {self.n_agents}")
        require_size(self.n_agents, "n_agents", 100, "agents (one LMI of n_agents^2 edge weights per step)")
        require(self.runs >= 0, "runs", f"must be >= 0, got {self.runs}")
        require_size(self.runs, "runs", 10_000, "runs")
        require(0 <= self.seed <= 2**63 - 1, "seed", f"must be >= 0 (and < 2**63), got {self.seed}")
        require(1 <= self.max_loop1 <= 1000, "max_loop1", f"must be in [1, 1000], got {self.max_loop1}")
        require(1 <= self.max_loop2 <= 10_000, "max_loop2", f"must be in [1, 10000], got {self.max_loop2}")
        require(0 < self.tol < 1, "tol", f"must be in (0, 1), got {self.tol}")
        require_executor(self.executor)
        try:  # the pulses of every agent end before t_final: checked now, not after the synthesis
            self.disturbances.times(self.n_agents)
        except ScenarioValueError as exc:
            raise ScenarioValueError(f"disturbances.{exc.key}", exc.reason) from None
