"""Drake LeafSystems and Diagram factories (agents, controllers, adjacency interconnect, delays,
IQC monitors, the docking scene of chapter 5; the ASLB scene lives in ``drake_coop.systems.aslb``).

Not to be confused with the top-level ``systems/`` folder of the repository, which holds YAML
scenario files and no code.
"""

from drake_coop.systems.agent import AgentSystem, AgentSystem_, StateSpaceController
from drake_coop.systems.cooperative import MakeCooperativeDiagram
from drake_coop.systems.gains import SwitchedGain
from drake_coop.systems.docking import DockingConfig, DockingDiagram, MakeDockingDiagram, set_initial_state
from drake_coop.systems.interconnect import AdjacencyInterconnect, AdjacencyInterconnect_, delay_periods
from drake_coop.systems.iqc import (IqcFilter, IqcFilter_, IqcIntegral, IqcIntegral_, MakeDeadZone, MakeSaturation,
                                    attach_iqc_monitor)
from drake_coop.systems.lpv_agent import LpvAgentSystem
from drake_coop.systems.f16_scheduled import MakeScheduledF16Plant
from drake_coop.systems.nested_flight_diagram import MakeNestedFlightDiagram, NestedFlightDiagram
from drake_coop.systems.nested_flight import NestedFlightRun, simulate_nested_flight
from drake_coop.systems.simulate import linearize_ports, simulate_step

__all__ = [
    "AgentSystem", "AgentSystem_", "StateSpaceController", "LpvAgentSystem",
    "AdjacencyInterconnect", "AdjacencyInterconnect_", "delay_periods",
    "MakeCooperativeDiagram", "linearize_ports", "simulate_step", "SwitchedGain", "MakeDockingDiagram", "DockingConfig",
    "DockingDiagram", "set_initial_state",
    "IqcFilter", "IqcFilter_", "IqcIntegral", "IqcIntegral_", "attach_iqc_monitor", "MakeDeadZone", "MakeSaturation",
    "MakeNestedFlightDiagram", "NestedFlightDiagram", "MakeScheduledF16Plant", "NestedFlightRun",
    "simulate_nested_flight",
]
