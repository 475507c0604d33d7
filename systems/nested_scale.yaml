# drake-coop nested scale: compositional robust performance certificates of large teams
# (drake_coop.studies.nested.scale.NestedScaleScenario; every key is documented there).
# Heterogeneous chapter-3 / chapter-4 agents (a seeded 20 % parameter spread) on a directed path and a
# seeded random sparse digraph (in-degree <= 3), a constant delay on every edge with its own bound in
# [0.1, 0.2] s; the compositional certificate, the small-gain certificate of 2.3.2 (kappa) and, up to 6
# agents, the lumped IQC analysis of the same uncertain system. Then teams of the Table 2.4 F-16 agents.
study: nested-scale
agents: [10, 50, 200, 1000]
graphs: [path, random]
family: mixed
spread: 0.2
seed: 0
max_in_degree: 3
edge_weight: 0.5
max_delay: 0.2
scaled: false
method: central
admm_max_agents: 6
lumped_max_agents: 6
kappa: true
f16_agents: [50, 200]           # also teams of the Table 2.4 F-16 agents (robustly closed, own Mach; scaled set)
f16_mach: [0.4, 0.6, 0.8]       # agent i at f16_mach[i % 3]
f16_inner: K_rob                # the single-agent controller inside each F-16 agent (computed once, ~5 min)
executor: inline
resume: true
