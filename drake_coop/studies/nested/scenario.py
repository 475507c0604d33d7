"""Scenarios of the nested robust synthesis studies of chapter 2 (``drake-coop nested single``,
``drake-coop nested table-2.4``).

The runners live in :mod:`drake_coop.studies.nested.single` and :mod:`drake_coop.studies.nested.table24`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import List, Optional

from drake_coop.scenario import require, require_size
from drake_coop.studies.common import require_executor
from drake_coop.studies.nested.reference import TABLE_2_4, table_row
from drake_coop.studies.registry import register_study

__all__ = ["NestedSingleScenario", "StepTracking", "NestedTable24Scenario", "TABLE_2_4"]


@dataclass(frozen=True)
class StepTracking:
    """The Drake run: a step on the reference, alpha against W_ref * ref, dead zone in the loop.

    Attributes
    ----------
    mach : float
        Mach number of the simulated (frozen) flight condition; its grid controller is used.
    amplitude : float
        Height of the reference step [rad of alpha].
    dead_zone : float
        Half width of the dead zone ``d = dz(u)``; the elevator gets ``u - dz(u)`` (a saturation
        at this level, the placement of :mod:`drake_coop.plants.f16_weights`).
    t_final : float
        Simulated time [s].
    samples : int
        Logged samples.
    """

    mach: float = 0.6
    amplitude: float = 0.01
    dead_zone: float = 0.01
    t_final: float = 5.0
    samples: int = 501

    def __post_init__(self):
        require(self.mach > 0, "mach", f"must be > 0, got {self.mach}")
        require(math.isfinite(self.amplitude), "amplitude", "must be finite")
        require(self.dead_zone >= 0, "dead_zone", f"must be >= 0, got {self.dead_zone}")
        require(self.t_final > 0 and self.samples >= 2, "t_final", "need t_final > 0 and samples >= 2")
        require(self.t_final <= 1000, "t_final", f"must be <= 1000 s, got {self.t_final}")
        require_size(self.samples, "samples", 100_001, "logged samples")
        require(0.4 <= self.mach <= 0.8, "mach", f"must be in [0.4, 0.8] (the F-16 envelope (2.52)), got {self.mach}")
        require(abs(self.amplitude) <= 1 and self.dead_zone <= 1, "amplitude",
                f"need |amplitude| <= 1 rad and dead_zone <= 1 rad, got {self.amplitude}, {self.dead_zone}")


@register_study("nested-single", runner="drake_coop.studies.nested.single:run_single", default_file="nested_single.yaml",
                summary="single-agent K_nom vs K_rob with IQCs (2.4, 2.29 vs 1.95)", command=("nested", "single"))
@dataclass(frozen=True)
class NestedSingleScenario:
    """Table 2.1 steps 1-9 on the F-16 weighted plant (Fig. 2.5, weights (2.53)).

    Attributes
    ----------
    h_ft : float
        Altitude of the LPV grid (2.4: 15000 ft).
    mach : list of float
        Mach grid (2.4: 0.4, 0.6, 0.8); one value gives an LTI synthesis.
    multipliers : list of str
        Single-agent IQCs of Table 2.3: ``norm_bound``, ``sector``, ``zames_falb``.
    max_iter, patience, rel_tol : robust loop settings (:func:`~drake_coop.synthesis.robust_synthesis`).
    backoff : float
        H-inf back-off of every synthesis.
    start : str
        ``nominal``: the loop's first synthesis factorizes the handoff multipliers of K_nom's
        closed loop (``start`` of :func:`~drake_coop.synthesis.robust_synthesis`); ``table``:
        Table 2.1 steps 1-2 (lambda = (1, 0, ...), gamma = 1).
    handoff : float or None
        Relative level above the certified one at which step 9 picks the next synthesis'
        multipliers (largest norm-bound weight); None: the analysis' own multipliers.
    storage_degree : int or None
        Grid LPV storage (:func:`~drake_coop.synthesis.lpv_synthesis`): None, parameter
        independent (the dissertation's); an int, R and S polynomial in Mach of that degree.
    mach_rate : float
        ``|dM/dt|`` bound for a polynomial storage: 0 (frozen storage, what the frozen-point IQC
        analysis measures; R and S then both vary) or > 0 (S varies, R constant, rate terms).
    simulation : StepTracking
    """

    study: str = "nested-single"
    name: str = "F-16 single agent, nominal vs robust"
    description: str = ("K_nom (no IQCs) and K_rob (Table 2.1 steps 1-9 with the single-agent IQCs of Table 2.3) "
                        "on the weighted F-16 VISTA short period, both analysed by the same IQC analysis.")
    h_ft: float = 15000.0
    mach: List[float] = field(default_factory=lambda: [0.4, 0.6, 0.8])
    multipliers: List[str] = field(default_factory=lambda: ["norm_bound", "sector", "zames_falb"])
    max_iter: int = 8
    patience: int = 2
    rel_tol: float = 1e-3
    backoff: float = 1e-2
    start: str = "nominal"
    handoff: Optional[float] = 0.02
    storage_degree: Optional[int] = 2
    mach_rate: float = 0.0
    simulation: StepTracking = field(default_factory=StepTracking)

    def __post_init__(self):
        require(self.start in ("nominal", "table"), "start", f"must be 'nominal' or 'table', got {self.start!r}")
        require(self.handoff is None or (isinstance(self.handoff, (int, float)) and 0 < self.handoff < 1), "handoff",
                 f"must be null or in (0, 1), got {self.handoff!r}")
        require(self.start == "table" or self.handoff is not None, "start", "start: nominal needs a handoff")
        require(self.storage_degree is None or (isinstance(self.storage_degree, int) and self.storage_degree >= 0),
                 "storage_degree", f"must be null or an integer >= 0, got {self.storage_degree!r}")
        require(math.isfinite(self.mach_rate) and self.mach_rate >= 0, "mach_rate",
                 f"must be finite and >= 0, got {self.mach_rate}")
        require(self.storage_degree is not None or self.mach_rate == 0, "mach_rate",
                 "a rate bound needs a polynomial storage (storage_degree)")
        require(self.storage_degree is None or self.storage_degree <= 6, "storage_degree",
                f"must be null or <= 6, got {self.storage_degree}")
        require(self.mach_rate <= 10, "mach_rate", f"must be <= 10 per s, got {self.mach_rate}")
        known = {"norm_bound", "sector", "zames_falb"}
        bad = [m for m in self.multipliers if m not in known]
        require(not bad, "multipliers", f"unknown multipliers {bad}; known are {sorted(known)}")
        require("norm_bound" in self.multipliers, "multipliers", "the norm bound is needed (lambda_1 > 0)")
        require(len(self.mach) >= 1 and all(m > 0 for m in self.mach), "mach", "need Mach numbers > 0")
        require(self.max_iter >= 1 and self.patience >= 1, "max_iter", "max_iter and patience must be >= 1")
        require(self.rel_tol > 0 and self.backoff >= 0, "rel_tol", "need rel_tol > 0 and backoff >= 0")
        _loop_bounds(self)


def _loop_bounds(s) -> None:
    """Upper bounds shared by both nested scenarios (robust loop and flight condition)."""
    from drake_coop.plants.f16 import F16_ENVELOPE

    require(s.max_iter <= 100, "max_iter", f"must be <= 100, got {s.max_iter}")
    require(s.patience <= 100, "patience", f"must be <= 100, got {s.patience}")
    require(s.rel_tol < 1, "rel_tol", f"must be in (0, 1), got {s.rel_tol}")
    require(s.backoff < 1, "backoff", f"must be in [0, 1), got {s.backoff}")
    lo, hi = F16_ENVELOPE["h"]
    require(lo <= s.h_ft <= hi, "h_ft", f"must be in [{lo:g}, {hi:g}] ft (the F-16 envelope (2.52)), got {s.h_ft}")
    lo, hi = F16_ENVELOPE["M"]
    out = [m for m in s.mach if not lo <= m <= hi]
    require(not out, "mach", f"Mach numbers must be in [{lo:g}, {hi:g}] (the F-16 envelope (2.52)), got {out}")
    require(len(set(s.mach)) == len(s.mach), "mach", f"a Mach number is given twice: {s.mach}")


@register_study("nested-table24", runner="drake_coop.studies.nested.table24:run_table24",
                default_file="nested_table24.yaml",
                summary="cooperative K_nom vs K_rob, lumped and distributed, Table 2.4 (+ N = 20, 50)",
                command=("nested", "table-2.4"),
                options=("rows", "executor", "workers", "schedule", "resume", "lumped_max_agents",
                         "lumped_check_max_agents", "compositional_max_agents", "compositional_loop_max_agents",
                         "simulate_rows", "t_final"))
@dataclass(frozen=True)
class NestedTable24Scenario:
    """Table 2.4: the cooperative level of the nested synthesis on DP / DG / DC graphs.

    Rows 1-12 are the dissertation's (graphs reconstructed: DP ``1 -> 2 -> ... -> N``, DC the
    same closed ``N -> 1``, row 3 DG ``1 -> 2, 2 -> 3, 3 -> 2``, row 4 DG ``1 -> 2, 1 -> 3, 2 -> 3``,
    vehicle 1 receiving nothing, as 2.4.2 says); rows 13, 14 are DP with N = 20 and 50
    (distributed only). Lumped runs where the dissertation has them (rows 1, 4) and up to
    ``lumped_max_agents`` agents.

    Attributes
    ----------
    rows : list of int
        Rows to run (1-14); ``--rows 1,4``.
    h_ft, mach : flight condition(s) of the agents; one Mach gives LTI agents, several a grid LPV
        cooperative plant (every synthesis then on the grid with common storage).
    single_multipliers : single-agent IQCs for the inner K_rob (``drake-coop nested single``).
    inner : ``K_rob`` or ``K_nom``: the single-agent controller inside each agent (Fig. 2.6).
    inner_start : ``nominal`` or ``table``: where the inner K_rob's loop starts (``start`` of
        ``drake-coop nested single``).
    lumped_handoff : the lumped loop's step-9 handoff margin (``handoff`` of ``nested single``);
        null (default): the analysis' multipliers, which keep the norm-bound weight large on G-hat
        (:class:`~drake_coop.synthesis.CooperativeLoop`). The distributed loop keeps its
        analysis' multipliers.
    hinf_method : ``auto`` (default), ``lmi`` or ``riccati``: how the cooperative loops' H-inf
        syntheses find gamma_opt and (R, S) (:class:`~drake_coop.synthesis.CooperativeLoop`);
        ``auto`` takes the Riccati equations from
        :data:`~drake_coop.synthesis.hinf.RICCATI_MIN_STATES` plant states (the per-agent plants), the
        elimination SDPs below (the single agent).
    edge_weight, max_delay, topology_variation, rate_bound : the F-16 agents' cooperative design
        (:class:`~drake_coop.plants.f16_cooperative.F16CooperativeDesign`).
    tracking : ``target`` (default) or ``leader``: what each agent's performance output compares
        alpha with through W_ref: its own target ``t = (1 - s_i) r0 + received`` (the agents keep
        the single agent's performance output) or the leader command alone. ``leader`` does not
        track: in the per-agent plant w is a disturbance to be rejected while the controller sees
        only t, and the H-inf optimum splits the difference (alpha ~ 0.5 in steady state).
    max_iter, patience, rel_tol, backoff : robust loop settings.
    executor : str
        Where the distributed syntheses' per-agent problems run: ``inline``, ``process:N``,
        ``dask:N`` or ``tcp://host:port`` (:func:`drake_coop.parallel.check_spec`); ``--executor``.
    workers : int
        Deprecated alias: ``workers: N`` (N > 1) means ``executor: process:N``.
    dedupe : bool
        Solve identical agent problems once (agents with equal in-degree are identical here).
    schedule : str
        ``rows`` (default): the distributed rows one after another, each row's agent problems and then its
        checks on the executor; ``batch``: the agent problems of all pending distributed rows in one map
        and their checks in a second (:mod:`drake_coop.studies.nested.table24_batch`: the same numbers,
        every worker busy; a row's ``time_s`` is then its assembly alone, the results' ``batch`` holds the
        maps' wall times).
    lumped_max_agents : int
        Lumped syntheses only for rows the dissertation has and N up to this.
    compositional_max_agents : int
        Rows with at most this many agents also get the compositional method (issue 17): the
        localized synthesis against each agent's supply rate, alternating with the compositional
        analysis (:func:`~drake_coop.synthesis.compositional.compositional_synthesis`), K_nom the
        distributed K_nom; every gamma a verified compositional certificate (scaled set); 0: none.
    compositional_loop_max_agents : int
        Rows with more agents run no localized loop: their compositional K_rob is the better
        certified of the distributed K_nom and K_rob (each loop iteration costs one synthesis per
        agent and a scaled-set analysis of the whole team).
    lumped_check_max_agents : int
        Distributed rows with N up to this also get the lumped IQC analysis of the assembled
        closed loop (an independent number below the distributed bound; its LMI has N times the
        agent's states: ~80 s per controller at N = 2, over 10 min at N = 3 on this machine).
        The assembled certificate is verified for every N regardless.
    resume : bool
        Reuse per-row checkpoints in the results folder (``checkpoint.json``).
    simulate_rows : list of int
        Rows whose K_nom and K_rob are simulated in Drake after the syntheses
        (:mod:`drake_coop.systems.nested_flight`): the leader's unit step, delays (2.56) on the
        edges, the plant following ``mach_trajectory``. Default: the dissertation's figures, row 4
        (lumped Fig. 2.10, distributed Fig. 2.11), row 2 (Fig. 2.12), row 6 (Fig. 2.13). A row not
        in ``rows`` (or not yet computed) is skipped with a note; ``[]`` simulates nothing.
    t_final : float
        Simulated time [s].
    samples : int
        Logged samples per run.
    mach_trajectory : list of [time, Mach]
        Breakpoints of the piecewise linear Mach schedule of every plant (held after the last),
        inside the F-16 envelope [0.4, 0.8] and, with a Mach grid ``mach``, inside the grid
        (the controllers are scheduled on it); with one design Mach the controllers stay LTI.
    dead_zone : float or None
        Half width of the actuator dead zone in the simulation (the elevator gets
        ``u - dz(u)``, as in ``drake-coop nested single``); None: linear loop.
    delay_period : float
        Sample period [s] of the delay lines; must divide the delays 0.25, 0.5, 0.75 s.

    The simulation fields do not enter the checkpoint key: changing them reuses the syntheses.
    """

    study: str = "nested-table24"
    name: str = "Table 2.4: cooperative nested synthesis"
    description: str = ("K_nom and K_rob of the cooperative level (lumped G-hat and distributed G-bar^i with kappa), "
                        "robustly closed F-16 agents inside, edge delays and slowly varying topology as IQCs; every "
                        "gamma is robust performance over the scaled edge-uncertainty set, w1 -> z1 of all agents.")
    rows: List[int] = field(default_factory=lambda: list(range(1, 15)))
    h_ft: float = 15000.0
    mach: List[float] = field(default_factory=lambda: [0.6])
    single_multipliers: List[str] = field(default_factory=lambda: ["norm_bound", "sector", "zames_falb"])
    inner: str = "K_rob"
    inner_start: str = "nominal"
    lumped_handoff: Optional[float] = None
    hinf_method: str = "auto"
    edge_weight: float = 0.25
    max_delay: float = 1.0
    topology_variation: float = 0.1
    rate_bound: float = 1.0
    tracking: str = "target"
    max_iter: int = 6
    patience: int = 2
    rel_tol: float = 1e-3
    backoff: float = 1e-2
    executor: str = "inline"
    workers: int = 1
    dedupe: bool = True
    schedule: str = "rows"
    lumped_max_agents: int = 3
    lumped_check_max_agents: int = 2
    compositional_max_agents: int = 6
    compositional_loop_max_agents: int = 6
    resume: bool = True
    simulate_rows: List[int] = field(default_factory=lambda: [2, 4, 6])
    t_final: float = 20.0
    samples: int = 2001
    mach_trajectory: List[List[float]] = field(default_factory=lambda: [[0.0, 0.6], [10.0, 0.7], [20.0, 0.6]])
    dead_zone: Optional[float] = None
    delay_period: float = 0.01

    def __post_init__(self):
        known = {r.row for r in TABLE_2_4}
        bad = [r for r in self.rows if r not in known]
        require(self.rows and not bad, "rows", f"rows must be among {sorted(known)}, got {self.rows}")
        require(len(set(self.rows)) == len(self.rows), "rows", f"a row is given twice: {self.rows}")
        require(len(self.mach) >= 1 and all(m > 0 for m in self.mach), "mach", "need Mach numbers > 0")
        require(self.inner in ("K_rob", "K_nom"), "inner", f"must be K_rob or K_nom, got {self.inner!r}")
        require(self.inner_start in ("nominal", "table"), "inner_start",
                 f"must be 'nominal' or 'table', got {self.inner_start!r}")
        require(self.lumped_handoff is None or (isinstance(self.lumped_handoff, (int, float))
                                                 and 0 < self.lumped_handoff < 1), "lumped_handoff",
                 f"must be null or in (0, 1), got {self.lumped_handoff!r}")
        from drake_coop.synthesis.hinf import HINF_METHODS

        require(self.hinf_method in HINF_METHODS, "hinf_method",
                 f"must be one of {', '.join(HINF_METHODS)}, got {self.hinf_method!r}")
        require("norm_bound" in self.single_multipliers, "single_multipliers", "the norm bound is needed")
        require(0 < self.edge_weight <= 0.5, "edge_weight", f"must be in (0, 0.5] (row sums <= 1), got "
                 f"{self.edge_weight}")
        require(self.max_delay > 0 and self.topology_variation >= 0 and self.rate_bound >= 0, "max_delay",
                 "need max_delay > 0, topology_variation >= 0, rate_bound >= 0")
        require(self.tracking in ("target", "leader"), "tracking", f"must be target or leader, got {self.tracking!r}")
        require(self.rate_bound <= 1.2550, "rate_bound", "phi = 1 with H = 1/(s+1) holds for rate <= 1.255")
        require(self.max_iter >= 1 and self.patience >= 1, "max_iter", "max_iter and patience must be >= 1")
        require(self.rel_tol > 0 and self.backoff >= 0, "rel_tol", "need rel_tol > 0 and backoff >= 0")
        require(1 <= self.workers <= 256, "workers", f"must be in [1, 256], got {self.workers}")
        require(self.schedule in ("rows", "batch"), "schedule", f"must be rows or batch, got {self.schedule!r}")
        require_executor(self.executor)
        if self.workers != 1:  # the deprecated alias
            alias = f"process:{self.workers}"
            require(self.executor in ("inline", alias), "workers",
                    f"workers: {self.workers} (deprecated: executor {alias}) contradicts executor: {self.executor}")
            warnings.warn(f"nested-table24: workers is deprecated; use executor: {alias}", DeprecationWarning,
                          stacklevel=3)
            object.__setattr__(self, "executor", alias)
        _loop_bounds(self)
        require_size(self.samples, "samples", 100_001, "logged samples")
        require(self.t_final <= 1000, "t_final", f"must be <= 1000 s, got {self.t_final}")
        require(self.lumped_max_agents >= 0, "lumped_max_agents", "must be >= 0")
        require(self.lumped_check_max_agents >= 0, "lumped_check_max_agents", "must be >= 0")
        require(self.lumped_check_max_agents <= 4, "lumped_check_max_agents", "must be <= 4: the lumped check has N "
                f"times the agent's states (~80 s at N = 2, > 10 min at N = 3), got {self.lumped_check_max_agents}")
        require(self.max_delay <= 10 and self.topology_variation <= 1, "max_delay",
                f"need max_delay <= 10 s and topology_variation <= 1, got {self.max_delay}, {self.topology_variation}")
        require(self.dead_zone is None or self.dead_zone <= 1, "dead_zone", f"must be <= 1 rad, got {self.dead_zone}")
        require(0 <= self.compositional_max_agents <= 1000, "compositional_max_agents", "must be in [0, 1000]")
        require(0 <= self.compositional_loop_max_agents <= 1000, "compositional_loop_max_agents",
                "must be in [0, 1000]")
        bad = [r for r in self.simulate_rows if r not in known]
        require(not bad, "simulate_rows", f"rows must be among {sorted(known)}, got {self.simulate_rows}")
        require(len(set(self.simulate_rows)) == len(self.simulate_rows), "simulate_rows",
                 f"a row is given twice: {self.simulate_rows}")
        require(math.isfinite(self.t_final) and self.t_final > 0, "t_final", f"must be > 0, got {self.t_final}")
        require(self.samples >= 2, "samples", f"must be >= 2, got {self.samples}")
        require(self.dead_zone is None or (math.isfinite(self.dead_zone) and self.dead_zone >= 0), "dead_zone",
                 f"must be null (linear) or a half width >= 0, got {self.dead_zone}")
        steps = 0.25 / self.delay_period if self.delay_period > 0 else math.nan
        require(math.isfinite(steps) and steps >= 1 and abs(steps - round(steps)) < 1e-9, "delay_period",
                 f"must be > 0 and divide 0.25 s (the delays of (2.56)), got {self.delay_period}")
        tr = self.mach_trajectory
        require(len(tr) >= 1 and all(len(p) == 2 for p in tr), "mach_trajectory",
                 f"need [[time, Mach], ...] pairs, got {tr}")
        times = [p[0] for p in tr]
        require(times[0] >= 0 and all(b > a for a, b in zip(times, times[1:])), "mach_trajectory",
                 f"times must be >= 0 and strictly increasing, got {times}")
        from drake_coop.plants.f16 import F16_ENVELOPE

        lo, hi = F16_ENVELOPE["M"] if len(self.mach) == 1 else (min(self.mach), max(self.mach))
        where = "the F-16 envelope (2.52)" if len(self.mach) == 1 else "the Mach grid of the scheduled controllers"
        out = [p for p in tr if not lo <= p[1] <= hi]
        require(not out, "mach_trajectory", f"Mach must stay in [{lo:g}, {hi:g}] ({where}); {out} is outside")

    def methods(self, row: int) -> list:
        """The methods run for a row: ``"lumped"`` where the dissertation has a lumped result and N
        is at most ``lumped_max_agents``, then ``"distributed"``, then ``"compositional"`` (N at most
        ``compositional_max_agents``)."""
        spec = table_row(row)
        return (["lumped"] if spec.lumped is not None and spec.n_agents <= self.lumped_max_agents else []) + \
            ["distributed"] + (["compositional"] if spec.n_agents <= self.compositional_max_agents else [])
