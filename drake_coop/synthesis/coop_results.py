"""Results of the cooperative synthesis (:mod:`drake_coop.synthesis.cooperative`): what the lumped
and the distributed loops return, per agent and for the team, with their timing.

Every gamma is the robust performance level ``w1 -> z1`` over the scaled uncertainty set
(2.19)-(2.26) of the closed loop it names; ``inf`` where no level is certified.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["SynthesisTiming", "LumpedSynthesis", "AgentSynthesis", "DistributedSynthesis"]


@dataclass(frozen=True)
class SynthesisTiming:
    """Wall-clock seconds of one synthesis (0 where a phase does not apply).

    Attributes
    ----------
    build_s : float
        Model building (plants, uncertainty) before any LMI.
    nominal_s : float
        K_nom: its H-inf synthesis and its IQC analysis.
    robust_s : float
        The robust loop (Table 2.1 steps 3-9).
    wall_s : float
        Distributed: the per-agent jobs on the executor; per agent: the whole job.
    total_s : float
        The whole call (lumped: build + nominal + robust; distributed: build + wall).
    analysis_build_s, analysis_solve_s : float
        K_nom's IQC analysis: LMI building and solver time, summed over the grid points.
    """

    build_s: float = 0.0
    nominal_s: float = 0.0
    robust_s: float = 0.0
    wall_s: float = 0.0
    total_s: float = 0.0
    analysis_build_s: float = 0.0
    analysis_solve_s: float = 0.0


@dataclass(frozen=True)
class LumpedSynthesis:
    """Result of :func:`~drake_coop.synthesis.cooperative.lumped_synthesis` (Table 2.1 steps 10-12).

    Attributes
    ----------
    gamma_nom, gamma_rob : float
        Certified levels of K_nom and of the reported K_rob on the lumped closed loop.
    K_nom, K_rob : StateSpace or GridLPV
        The controllers ``y -> u`` of all agents (flat groups, agent-major).
    k_rob_source : str
        ``"robust loop"``, or K_nom when the loop ended above it (:func:`~drake_coop.synthesis.best_of`).
    gamma_rob_loop : float
        The best certified iterate of the robust loop.
    history : list of dict
        The robust loop's iterations (:class:`~drake_coop.synthesis.RobustSynthesis`).
    lambda_nom, lambda_rob : dict
        Multiplier weights of K_nom's analysis and of the loop's best iterate.
    x_size : int
        States of the synthesis plant G_scl (plant and IQC filters), the size of the synthesis LMI's X.
    plant : StateSpace or GridLPV
        G-hat (:func:`~drake_coop.synthesis.g_hat`).
    uncertainty : Uncertainty
        The stacked per-agent uncertainty on G-hat's channel.
    timing : SynthesisTiming
    analysis_nom : list of RobustPerformance
        K_nom's analysis at each grid point (certificates).
    """

    gamma_nom: float
    gamma_rob: float
    K_nom: object
    K_rob: object
    k_rob_source: str
    gamma_rob_loop: float
    history: list
    lambda_nom: dict
    lambda_rob: dict
    x_size: int
    plant: object = field(repr=False)
    uncertainty: object = field(repr=False)
    timing: SynthesisTiming = field(default_factory=SynthesisTiming)
    analysis_nom: list = field(default_factory=list, repr=False)

    method = "lumped"


@dataclass(frozen=True)
class AgentSynthesis:
    """One agent's K_nom and K_rob in :func:`~drake_coop.synthesis.cooperative.distributed_synthesis`.

    Attributes
    ----------
    gamma_nom, gamma_rob : float
        The per-agent mixed-level certificates (:func:`~drake_coop.synthesis.mixed_robust_performance`).
    K_nom, K_rob : StateSpace or GridLPV
        The agent's controller ``y -> u``.
    k_rob_source, gamma_rob_loop, history
        As in :class:`LumpedSynthesis`.
    timing : SynthesisTiming
        ``nominal_s``, ``robust_s`` and ``wall_s`` (the job) of this agent.
    analysis_nom, analysis_rob : list of RobustPerformance
        The mixed-level analyses of K_nom and of K_rob at each grid point.
    """

    gamma_nom: float
    gamma_rob: float
    K_nom: object
    K_rob: object
    k_rob_source: str
    gamma_rob_loop: float
    history: list
    timing: SynthesisTiming = field(default_factory=SynthesisTiming)
    analysis_nom: list = field(default_factory=list, repr=False)
    analysis_rob: list = field(default_factory=list, repr=False)

    @property
    def certificates(self) -> list:
        """The certificates of K_rob's mixed-level analysis, one per grid point (None where none)."""
        return [r.certificate for r in self.analysis_rob]


@dataclass(frozen=True)
class DistributedSynthesis:
    """Result of :func:`~drake_coop.synthesis.cooperative.distributed_synthesis` (Table 2.2).

    Attributes
    ----------
    kappa : float
        The magnification (2.32) of every agent's spatial output.
    gamma_nom, gamma_rob : float
        ``max_i`` of the agents' certificates (the cooperative bound from it:
        :func:`~drake_coop.synthesis.implied_bound`).
    agents : list of AgentSynthesis
        One per agent (identical agents share one record when ``dedupe``).
    plants : list of StateSpace or GridLPV
        Each agent's synthesis plant G-bar^i (:func:`~drake_coop.synthesis.spatial_plant`).
    uncertainty : list of Uncertainty
        Each agent's uncertainty on its channel.
    adjacency : ndarray
        The weighted adjacency the agents were coupled by.
    groups : CooperativeGroups
        The agents' groups (:class:`~drake_coop.synthesis.coop_plants.CooperativeGroups`).
    n_spatial : int
        Size of each agent's spatial signal ``z`` (the last rows of ``q`` in G-bar^i).
    x_size : int
        States of agent 1's synthesis plant G_scl (plant and IQC filters).
    timing : SynthesisTiming
        ``build_s``, ``wall_s`` (the executor) and ``total_s``.
    solved_agents : int
        Syntheses run (fewer than the agents when ``dedupe`` found identical ones).
    reused_agents : int
        Agent problems taken from the ``solved`` results of an earlier call (not run here).
    dedupe : bool
    executor : str
        The executor kind (:mod:`drake_coop.parallel`).
    per_agent_wall_s : list of float
        Wall time of each job (a reused one: where it was solved).
    """

    kappa: float
    gamma_nom: float
    gamma_rob: float
    agents: list
    plants: list = field(repr=False)
    uncertainty: list = field(repr=False)
    adjacency: object = field(repr=False)
    groups: object = None
    n_spatial: int = 1
    x_size: int = 0
    timing: SynthesisTiming = field(default_factory=SynthesisTiming)
    solved_agents: int = 0
    dedupe: bool = False
    executor: str = "inline"
    per_agent_wall_s: list = field(default_factory=list)
    reused_agents: int = 0

    method = "distributed"

    @property
    def K_nom(self) -> list:
        """Every agent's K_nom."""
        return [a.K_nom for a in self.agents]

    @property
    def K_rob(self) -> list:
        """Every agent's K_rob."""
        return [a.K_rob for a in self.agents]

    @property
    def certificates(self) -> list:
        """Every agent's K_rob certificates (:attr:`AgentSynthesis.certificates`)."""
        return [a.certificates for a in self.agents]
