# drake-coop nested table-2.4: the cooperative level of the nested synthesis (dissertation Table 2.4)
study: nested-table24
name: "Table 2.4: cooperative nested synthesis"
rows: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]   # 13, 14: DP with N = 20, 50 (distributed)
h_ft: 15000.0
mach: [0.6]                    # one Mach: LTI agents; [0.4, 0.6, 0.8] for the grid LPV plant
single_multipliers: [norm_bound, sector, zames_falb]   # Table 2.3, single agent (inner K_rob)
inner: K_rob                   # single-agent controller inside each agent (Fig. 2.6)
inner_start: nominal           # its loop starts from K_nom ("table": lambda = (1, 0, 0)); as in nested single
lumped_handoff: null           # lumped step 9: the analysis' multipliers (a margin such as 0.02: the handoff of nested single)
hinf_method: auto              # the cooperative loops' H-inf syntheses: Riccati equations from 10 plant states, SDPs below (lmi / riccati: always one)
edge_weight: 0.25              # a_ij on every edge; the leader gets 1 - row sum
max_delay: 1.0                 # delay IQC for theta in [0, 1] s (2.4); simulated delays (2.56)
topology_variation: 0.1        # relative slowly varying edge-weight perturbation
rate_bound: 1.0                # |delta'| <= 1 (phi = 1 of Table 2.3 valid up to 1.255)
tracking: target               # W_ref follows each agent's target t (leader: W_ref r0 only; does not track)
max_iter: 6
patience: 1                     # stop at the first iteration that improves gamma by less than rel_tol
rel_tol: 5.0e-3                # the analysis reproduces a level to ~0.5 % (bisections of one loop from
                               # different brackets: 0.9461 / 0.9530), finer gains are noise
backoff: 1.0e-2
workers: 1                     # distributed agents on process:<workers>
dedupe: true                   # identical agent problems solved once
schedule: rows                 # batch: all distributed rows' agent problems in one map, then their checks
lumped_max_agents: 3           # lumped only where the dissertation has it (rows 1, 4)
lumped_check_max_agents: 2     # lumped IQC cross-check of distributed rows up to this N (slow beyond)
resume: true                   # per-row checkpoints in the results folder
# Drake simulation of K_nom and K_rob after the syntheses (Figs. 2.10-2.13); these fields do not
# enter the checkpoint key, so changing them reuses the computed controllers.
simulate_rows: [2, 4, 6]       # row 4: Figs. 2.10 (lumped) / 2.11 (distributed); row 2: Fig. 2.12; row 6: Fig. 2.13
t_final: 20.0                  # simulated seconds; leader G_0: unit step at t = 0 to every agent
samples: 2001                  # logged samples per run
mach_trajectory: [[0.0, 0.6], [10.0, 0.7], [20.0, 0.6]]   # (time s, Mach) breakpoints, linear between, in [0.4, 0.8]
dead_zone: null                # actuator dead zone half width in the simulation (0.01 of 2.4); null: linear loop
delay_period: 0.01             # sample period of the edge delay lines (delays (2.56): 0.25, 0.5, 0.75 s)
