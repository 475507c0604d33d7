"""Scenario of ``drake-coop nested scale``: compositional certificates of large heterogeneous teams.

The runner is :mod:`drake_coop.studies.nested.scale_run`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Literal

from drake_coop.scenario import require
from drake_coop.studies.common import require_executor
from drake_coop.studies.registry import register_study

__all__ = ["NestedScaleScenario", "MAX_SCALE_AGENTS"]

#: the largest team the study accepts (its cost grows about linearly: ~1 s per agent here)
MAX_SCALE_AGENTS = 5000


@register_study("nested-scale", runner="drake_coop.studies.nested.scale_run:run_scale",
                default_file="nested_scale.yaml",
                summary="compositional vs kappa vs lumped certificates, N = 10 .. 1000 agents with edge delays",
                command=("nested", "scale"),
                options=("agents", "graphs", "f16_agents", "executor", "resume", "admm_max_agents", "lumped_max_agents"))
@dataclass(frozen=True)
class NestedScaleScenario:
    """Teams of heterogeneous small agents on a directed path and a seeded random sparse digraph, with
    constant delays on every edge, certified three ways: the compositional certificate
    (:func:`~drake_coop.iqc.compositional.compositional_performance`), the small-gain certificate
    of 2.3.2 (:func:`~drake_coop.iqc.compositional.kappa_performance`) and, for small teams, the
    lumped IQC analysis of the same uncertain system.

    Attributes
    ----------
    agents : list of int
        Team sizes (``--agents 10,50,200,1000``), each in ``[2, MAX_SCALE_AGENTS]``.
    graphs : list of {"path", "random"}
        ``path``: ``1 -> 2 -> ... -> N``; ``random``: every agent draws 1 to ``max_in_degree``
        in-neighbours (seeded).
    family : {"chapter3", "chapter4", "mixed"}
        The agents (:func:`drake_coop.plants.teams.heterogeneous_team`).
    spread : float
        Relative parameter spread of the agents, in [0, 0.5].
    seed : int
        Seed of the agents, the random graphs and the delay bounds (>= 0).
    max_in_degree : int
        Of the random graphs (1 .. 10).
    edge_weight : float
        Each agent's in-edge weights sum to this (path: the weight of its one edge), in (0, 1].
    max_delay : float
        Every edge carries a constant delay with its own bound drawn in ``[max_delay / 2,
        max_delay]`` [s] (> 0, <= 10).
    scaled : bool
        The scaled set of (2.20) instead of the fixed set (L2 gain).
    method : {"central", "admm"}
        The compositional method of every row.
    admm_max_agents : int
        Rows with at most this many agents also run ADMM (beside central), on ``executor``.
    lumped_max_agents : int
        Rows with at most this many agents also run the lumped IQC analysis (at most 8).
    kappa : bool
        Also the certificate of 2.3.2.
    f16_agents : list of int
        Team sizes with the Table 2.4 F-16 agents instead of the small ones (on every graph of
        ``graphs``; :mod:`~drake_coop.studies.nested.scale_f16`), each in ``[2, 1000]``; empty: none.
    f16_mach : list of float
        Agent i flies at ``f16_mach[i % len(f16_mach)]`` (each in [0.4, 0.8], the grid of (2.52)).
    f16_inner : {"K_rob", "K_nom"}
        The single-agent controller inside each F-16 agent (as the nested table-2.4 study's ``inner``).
    executor : str
        Where the per-agent work runs: ``inline``, ``process:N``, ``dask:N`` or ``tcp://host:port``.
    resume : bool
        Reuse the rows of ``checkpoint.json`` in the results folder (same settings only).
    """

    study: Literal["nested-scale"] = "nested-scale"
    name: str = "compositional certificates at scale"
    description: str = ("Heterogeneous chapter-3 / chapter-4 agents on a directed path and a random sparse digraph "
                        "(in-degree <= 3) with constant edge delays up to 0.2 s: the compositional certificate, the "
                        "small-gain certificate of 2.3.2 and (small teams) the lumped IQC analysis, with time and "
                        "memory against N.")
    agents: List[int] = field(default_factory=lambda: [10, 50, 200, 1000])
    graphs: List[Literal["path", "random"]] = field(default_factory=lambda: ["path", "random"])
    family: Literal["chapter3", "chapter4", "mixed"] = "mixed"
    spread: float = 0.2
    seed: int = 0
    max_in_degree: int = 3
    edge_weight: float = 0.5
    max_delay: float = 0.2
    scaled: bool = False
    method: Literal["central", "admm"] = "central"
    admm_max_agents: int = 6
    lumped_max_agents: int = 6
    kappa: bool = True
    f16_agents: List[int] = field(default_factory=lambda: [50, 200])
    f16_mach: List[float] = field(default_factory=lambda: [0.4, 0.6, 0.8])
    f16_inner: Literal["K_rob", "K_nom"] = "K_rob"
    executor: str = "inline"
    resume: bool = True

    def __post_init__(self):
        require(bool(self.agents) and all(isinstance(n, int) and 2 <= n <= MAX_SCALE_AGENTS for n in self.agents),
                "agents", f"need team sizes in [2, {MAX_SCALE_AGENTS}], got {self.agents}")
        require(len(set(self.agents)) == len(self.agents), "agents", f"a size is given twice: {self.agents}")
        require(bool(self.graphs) and len(set(self.graphs)) == len(self.graphs), "graphs",
                f"need distinct graphs among 'path', 'random', got {self.graphs}")
        require(math.isfinite(self.spread) and 0.0 <= self.spread <= 0.5, "spread",
                f"must be in [0, 0.5], got {self.spread}")
        require(0 <= self.seed <= 2**63 - 1, "seed", f"must be >= 0 (and < 2**63), got {self.seed}")
        require(1 <= self.max_in_degree <= 10, "max_in_degree", f"must be in [1, 10], got {self.max_in_degree}")
        require(math.isfinite(self.edge_weight) and 0.0 < self.edge_weight <= 1.0, "edge_weight",
                f"must be in (0, 1], got {self.edge_weight}")
        require(math.isfinite(self.max_delay) and 0.0 < self.max_delay <= 10.0, "max_delay",
                f"must be in (0, 10] s, got {self.max_delay}")
        require(0 <= self.admm_max_agents <= MAX_SCALE_AGENTS, "admm_max_agents",
                f"must be in [0, {MAX_SCALE_AGENTS}], got {self.admm_max_agents}")
        require(0 <= self.lumped_max_agents <= 8, "lumped_max_agents",
                f"must be in [0, 8] (the lumped LMI grows with N^2 states), got {self.lumped_max_agents}")
        require(all(isinstance(n, int) and 2 <= n <= 1000 for n in self.f16_agents)
                and len(set(self.f16_agents)) == len(self.f16_agents), "f16_agents",
                f"need distinct team sizes in [2, 1000] (or none), got {self.f16_agents}")
        require(bool(self.f16_mach) and len(self.f16_mach) <= 5 and len(set(self.f16_mach)) == len(self.f16_mach)
                and all(math.isfinite(m) and 0.4 <= m <= 0.8 for m in self.f16_mach), "f16_mach",
                f"need 1 to 5 distinct Mach numbers in [0.4, 0.8], got {self.f16_mach}")
        require_executor(self.executor)

