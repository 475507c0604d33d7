# Scenario of the demo study: the chapter-3 cooperative system of three F-16 VISTA agents.
#
# The dissertation ("Robust Synthesis Methods for Cooperative Systems", 3.3 and 3.3.1):
#   - each agent is the F-16 VISTA short-period model with a first-order actuator (3.56), whose
#     stability and control derivatives are the LPV fits (3.57) in altitude h and Mach number M,
#     stabilized by its own state feedback K_i of (3.58);
#   - the three agents are connected by the adjacency matrix A(a) of (3.59),
#         A(a) = [[0, a, 1-a], [a, 0, 1-a], [1-a, a, 0]],   a in [0, 1];
#   - the nominal H-inf performance gamma(a) of the lumped system from w1 to z1 is minimized over a;
#     the dissertation reports a = 0.491, gamma = 0.832 (3.61) from a = 0.3, gamma = 1.0874.
#
# Run it with `drake-coop run systems/f16_three_agents.yaml` (or `drake-coop demo`, which uses this
# file by default). Every key below is optional except `study`; an omitted key takes the value shown
# here, which is also the default built into drake_coop.studies.demo.scenario.DemoScenario. Unknown keys and
# values of the wrong type are errors. Floats may be written as 1e-6.

# Which study this file is for; selects the dataclass and the runner (drake_coop.studies.demo.run.run_demo).
study: demo

# Free text, shown in the HTML report.
name: f16_three_agents
description: >-
  Chapter-3 cooperative system of three F-16 VISTA short-period agents at h = 1000 ft, M = 0.35,
  connected by A(a) of (3.59); nominal H-inf performance gamma(a) from w1 to z1 over a in [0, 1].

# Trim point of the LPV agent model (3.57) (the dissertation's nominal synthesis point).
flight_condition:
  h_ft: 1000.0       # altitude [ft], >= 0
  mach: 0.35         # Mach number, > 0

# Grid of the free edge weight a of A(a), and the refinement of its minimum.
sweep:
  a_min: 0.0         # lower end of the a interval, in [0, 1]
  a_max: 1.0         # upper end, in [0, 1] and > a_min
  points: 21         # number of equally spaced grid points including both ends (>= 3); the
                     # dissertation's Figure 3.6 uses steps of 0.1 (11 points)
  refine: true       # refine the grid minimum by bounded scalar minimization of gamma(a)
  xatol: 1.0e-6      # absolute tolerance on a of that refinement (> 0)

# Step response of the cooperative Drake Diagram (pydrake Simulator), logged at `samples` points.
simulation:
  t_final: 10.0      # simulated time [s], > 0
  step_agent: 1      # agent (1, 2 or 3) whose input w1 gets the step; the others get zero
  amplitude: 1.0     # height of the step, applied at t = 0 from the zero state
  a: null            # edge weight used in the simulation, in [0, 1]; null = the refined minimizer
  samples: 201       # number of logged samples, both ends included (>= 2)
  accuracy: 1.0e-8   # target accuracy of Drake's error-controlled integrator, in (0, 1)

# The dissertation's published numbers, drawn next to ours in the figure and the report table.
reference:
  a_opt: 0.491       # optimal edge weight of the sequential-LMI synthesis (3.61)
  gamma_opt: 0.832   # its gamma
  a0: 0.3            # initial edge weight A^0 (3.60)
  gamma0: 1.0874     # its gamma
  source: dissertation 3.3.1, Figure 3.6 and (3.61)
