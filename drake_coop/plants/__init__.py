"""Agent models as code: F-16 VISTA short period (LTI and grid LPV) and the cooperative F-16 agent
of Table 2.4, the chapter-3 and chapter-4 agents, the chapter-5 quadrotor and rover (5.1)/(5.2),
the chapter-6 ASLB biped parameters."""

from drake_coop.plants.f16 import ACTUATOR_BANDWIDTH, F16_ENVELOPE, f16_derivatives, f16_lpv, f16_short_period
from drake_coop.plants.f16_weights import F16_WEIGHTS, f16_weighted_lpv, f16_weighted_plant
from drake_coop.plants.f16_cooperative import (F16CooperativeDesign, cooperative_agent, edge_uncertainty, edge_weights,
                                               f16_cooperative_agents, f16_weight, inner_loop)
from drake_coop.plants.chapter3 import (CHAPTER3_GAINS, chapter3_adjacency, chapter3_agent, chapter3_agents,
                                        chapter3_system)
from drake_coop.plants.chapter4 import chapter4_agent, chapter4_initial_adjacency
from drake_coop.plants.quadrotor import QuadrotorParams, quadrotor_dynamics, quadrotor_jacobians
from drake_coop.plants.rover import RoverParams, rover_dynamics, rover_jacobians
from drake_coop.plants.aslb import AslbParameters, aslb_urdf_path
from drake_coop.plants.random_networks import random_uncertain_agent, random_uncertain_network

__all__ = [
    "ACTUATOR_BANDWIDTH", "F16_ENVELOPE", "f16_derivatives", "f16_lpv", "f16_short_period",
    "F16_WEIGHTS", "f16_weighted_lpv", "f16_weighted_plant",
    "F16CooperativeDesign", "cooperative_agent", "edge_uncertainty", "edge_weights", "f16_cooperative_agents",
    "f16_weight", "inner_loop",
    "CHAPTER3_GAINS", "chapter3_adjacency", "chapter3_agent", "chapter3_agents", "chapter3_system",
    "chapter4_agent", "chapter4_initial_adjacency",
    "QuadrotorParams", "quadrotor_dynamics", "quadrotor_jacobians", "RoverParams", "rover_dynamics",
    "rover_jacobians", "AslbParameters", "aslb_urdf_path", "random_uncertain_agent", "random_uncertain_network",
]
