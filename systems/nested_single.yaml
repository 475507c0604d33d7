# drake-coop nested single: K_nom vs K_rob on the F-16 weighted single agent (dissertation 2.4)
study: nested-single
name: F-16 single agent, nominal vs robust
h_ft: 15000.0
mach: [0.4, 0.6, 0.8]          # the LPV grid of 2.4
multipliers: [norm_bound, sector, zames_falb]   # Table 2.3, single agent
max_iter: 8
patience: 2
rel_tol: 1.0e-3
backoff: 1.0e-2
start: nominal                 # the loop starts from K_nom's closed loop; "table": lambda = (1, 0, 0) (Table 2.1 steps 1-2)
handoff: 0.02                  # next synthesis: multipliers of largest norm-bound weight at 1.02 x the level certified
storage_degree: 2              # grid LPV storage polynomial in Mach; null: parameter-independent (the dissertation's)
mach_rate: 0.0                 # |dM/dt| bound for that storage; 0 = frozen (what the frozen-point IQC analysis measures)
simulation:
  mach: 0.6
  amplitude: 0.01              # reference step [rad]
  dead_zone: 0.01              # Delta_d in [-0.01, 0.01] of 2.4
  t_final: 5.0
  samples: 501
