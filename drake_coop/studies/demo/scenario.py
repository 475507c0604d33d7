"""Scenario of the demo study (``drake-coop demo``): the three-F-16 system of chapter 3 over A(a)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Optional

from drake_coop.scenario import require, require_size
from drake_coop.studies.common import FlightCondition
from drake_coop.studies.registry import register_study

__all__ = ["Sweep", "Simulation", "Reference", "DemoScenario"]


@dataclass(frozen=True)
class Sweep:
    """Grid of the free edge weight ``a`` of A(a) (3.59) and the refinement of its minimum.

    Attributes
    ----------
    a_min, a_max : float
        Interval of ``a``, inside [0, 1] (edge weights are in [0, 1]).
    points : int
        Number of equally spaced grid points, including both ends (>= 3).
    refine : bool
        Refine the grid minimum with a bounded scalar minimization of gamma(a).
    xatol : float
        Absolute tolerance on ``a`` of that refinement.
    """

    a_min: float = 0.0
    a_max: float = 1.0
    points: int = 21
    refine: bool = True
    xatol: float = 1e-6

    def __post_init__(self):
        require(0.0 <= self.a_min <= 1.0, "a_min", f"must be in [0, 1], got {self.a_min}")
        require(0.0 <= self.a_max <= 1.0, "a_max", f"must be in [0, 1], got {self.a_max}")
        require(self.a_min < self.a_max, "a_max", f"must be > a_min = {self.a_min}, got {self.a_max}")
        require(self.points >= 3, "points", f"must be >= 3, got {self.points}")
        require_size(self.points, "points", 10_001, "grid points")
        require(0 < self.xatol < 1, "xatol", f"must be in (0, 1), got {self.xatol}")


@dataclass(frozen=True)
class Simulation:
    """Step-response simulation of the cooperative Drake Diagram.

    Attributes
    ----------
    t_final : float
        Simulated time in seconds.
    step_agent : int
        Agent (1-based) whose input ``w1`` receives the step; the others get zero.
    amplitude : float
        Height of the step, applied at t = 0 from the zero state.
    a : float or None
        Edge weight of A(a) for the simulation; None uses the refined minimizer.
    samples : int
        Number of logged samples (equally spaced, both ends included).
    accuracy : float
        Target accuracy of Drake's error-controlled integrator.
    """

    t_final: float = 10.0
    step_agent: int = 1
    amplitude: float = 1.0
    a: Optional[float] = None
    samples: int = 201
    accuracy: float = 1e-8

    def __post_init__(self):
        require(math.isfinite(self.t_final) and 0 < self.t_final <= 1000, "t_final",
                f"must be in (0, 1000] s, got {self.t_final}")
        require(self.step_agent >= 1, "step_agent", f"must be >= 1, got {self.step_agent}")
        require(math.isfinite(self.amplitude) and abs(self.amplitude) <= 1e6, "amplitude",
                f"must be finite, at most 1e6 in size, got {self.amplitude}")
        require(self.a is None or 0.0 <= self.a <= 1.0, "a", f"must be null or in [0, 1], got {self.a}")
        require(self.samples >= 2, "samples", f"must be >= 2, got {self.samples}")
        require_size(self.samples, "samples", 100_001, "logged samples")
        require(0 < self.accuracy < 1, "accuracy", f"must be in (0, 1), got {self.accuracy}")


@dataclass(frozen=True)
class Reference:
    """The dissertation's published numbers for the study, shown next to ours (3.3.1)."""

    a_opt: float = 0.491
    gamma_opt: float = 0.832
    a0: float = 0.3
    gamma0: float = 1.0874
    source: str = "dissertation 3.3.1, Figure 3.6 and (3.61)"


@register_study("demo", runner="drake_coop.studies.demo.run:run_demo", default_file="f16_three_agents.yaml",
                summary="gamma(a) sweep of the chapter-3 three-F-16 system, A(a) of (3.59)")
@dataclass(frozen=True)
class DemoScenario:
    """The demo study: H-inf norm of the three-F-16 cooperative system over the edge weight a.

    Attributes
    ----------
    study : str
        Always ``"demo"``.
    name, description : str
        Free text shown in the report.
    flight_condition : FlightCondition
    sweep : Sweep
    simulation : Simulation
    reference : Reference
    """

    study: Literal["demo"] = "demo"
    name: str = "f16_three_agents"
    description: str = ("Chapter-3 cooperative system of three F-16 VISTA short-period agents at "
                        "h = 1000 ft, M = 0.35, connected by A(a) of (3.59); nominal H-inf "
                        "performance gamma(a) from w1 to z1 over a in [0, 1].")
    flight_condition: FlightCondition = field(default_factory=FlightCondition)
    sweep: Sweep = field(default_factory=Sweep)
    simulation: Simulation = field(default_factory=Simulation)
    reference: Reference = field(default_factory=Reference)

    def __post_init__(self):
        require(self.simulation.step_agent <= 3, "simulation.step_agent",
                 f"must be 1, 2 or 3 (three agents), got {self.simulation.step_agent}")
