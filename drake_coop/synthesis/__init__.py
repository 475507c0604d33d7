"""Controller synthesis: H-inf output feedback by elimination (2.49), grid LPV, the robust IQC loop,
and the cooperative level (lumped and distributed, with the certificates of the distributed loop).

A script's cooperative synthesis: agents with the groups of :class:`CooperativeGroups` (e.g. the
F-16 agents of :mod:`drake_coop.plants.f16_cooperative`), an adjacency and the agents'
:class:`~drake_coop.iqc.Uncertainty`, then :func:`lumped_synthesis` or
:func:`distributed_synthesis` (and :func:`implied_bound` for the cooperative bound of the latter, or
:func:`implied_bounds` for those of K_nom and K_rob side by side on an executor).
"""

from drake_coop.synthesis.hinf import HinfSynthesis, hinf_synthesis
from drake_coop.synthesis.lpv import LpvSynthesis, lpv_synthesis
from drake_coop.synthesis.robust import (BestController, RobustSynthesis, analyze, best_of, nominal_synthesis,
                                         robust_synthesis, scaled_plant)
from drake_coop.synthesis.coop_plants import CooperativeGroups, g_group, g_hat, spatial_plant
from drake_coop.synthesis.coop_results import AgentSynthesis, DistributedSynthesis, LumpedSynthesis, SynthesisTiming
from drake_coop.synthesis.mixed import mixed_robust_performance
from drake_coop.synthesis.cooperative import (CooperativeLoop, distributed_syntheses, distributed_synthesis,
                                              lumped_synthesis)
from drake_coop.synthesis.coop_certificates import (BoundPoint, ImpliedBound, agent_closed_loop, assemble_certificate,
                                                    assembled_closed_loop, implied_bound, implied_bounds,
                                                    implied_bounds_of)

__all__ = ["HinfSynthesis", "hinf_synthesis", "LpvSynthesis", "lpv_synthesis", "RobustSynthesis", "analyze",
           "nominal_synthesis", "robust_synthesis", "scaled_plant", "best_of", "BestController",
           "CooperativeGroups", "g_group", "g_hat", "spatial_plant", "AgentSynthesis", "DistributedSynthesis",
           "LumpedSynthesis", "SynthesisTiming", "mixed_robust_performance", "CooperativeLoop",
           "distributed_synthesis", "distributed_syntheses", "lumped_synthesis", "BoundPoint", "ImpliedBound",
           "agent_closed_loop", "assemble_certificate", "assembled_closed_loop", "implied_bound", "implied_bounds",
           "implied_bounds_of"]
