# Chapter 5, case 2 (5.28): long-range docking, NMPC trajectory generation + LMPC tracking.
# NED coordinates (z down): quadrotor at (0, 0, -10), rover at (10, 10) driving north at 0.5 m/s.
study: dock_long_range
name: dock_long_range
initial:
  quadrotor: [0.0, 0.0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
  rover: [10.0, 10.0, 0.0, 0.5, 0.0]
priority: {p: 2, v: 3, e: 1, w: 4}
lmpc:
  horizon: 14
  dt: 0.04
  q: 3.0
  r: 3.0
  solver: osqp
nmpc:
  enabled: true
  horizon: 10          # Table 5.1b
  control_horizon: 3
  t_f: 1.0
  q: 5.0
  r: 1.0
  q_s: 40.0
  e_d: 2.0
  solver: snopt
  variable_scaling: cost_hessian   # SNOPT's variables scaled by the cost's Hessian (or none)
simulation:
  time_limit: 40.0
  time_step: 0.002
  rover_speed: 0.5
  rover_yaw_rate: 0.0
  meshcat: true
