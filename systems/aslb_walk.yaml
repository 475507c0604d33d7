# Scenario of the walk study: ASLB graph-theoretic online walking (dissertation 6.4) and the same planner
# walking the MultibodyPlant in closed loop.
#
# Run with `drake-coop walk` (uses this file) or `drake-coop run systems/aslb_walk.yaml`.
# Every key is optional except `study`; omitted keys take the values shown (the defaults of
# drake_coop.studies.walk.WalkScenario). The closed loop over commands, friction, pushes and gains is
# the `walk sweep` study (systems/aslb_walk_sweep.yaml).
study: walk
name: aslb_walk
description: >-
  ASLB biped, contact LIPM / swing Bezier / cooperative force QPs (6.3) from the initial state of 6.4
  with u_B,ref = [0.1, 0, 0] m/s; planned gait and the closed loop walked on MultibodyPlant.

planner:
  dt: 0.05            # sampling time [s] (6.4)
  n_n: 20             # nominal phase horizon N_n (6.4); also the largest first-phase horizon
  n_p: 4              # number of phases N_p (6.4)
  q_s: 5.0            # contact QP weights (6.36)
  q_p: 2.0
  q_0: 12.5           # swing QP weights (6.42)
  q_f: 12.5
  q_t: 30.0
  q_u: 100.0          # force QP weights (6.57)
  q_w: 5.0
  u_ref: [0.1, 0.0, 0.0]   # commanded body velocity [m/s]; u_ref[0] is the closed loop's speed
  steps: 12           # phases (steps) to plan
  n_min: 5            # shortest first phase (ours: a 0.25 s swing)
  mu: 0.7             # friction coefficient of the ground and the feet, and the force QP's pyramid (6.55)
  n_future: 5         # horizon of phases p >= 2 (ours: the phases walked, n_min); null = n_n (the dissertation's)
  second_term: position    # reading of (6.36)'s Q_p term: position (ours) or velocity (literal)
  capture_margin: 0.04     # ours: lateral capture point this far beyond the stance foot [m]; null = off
  attitude_tau: 0.3        # ours: force QP drives the base attitude back to level in ~tau [s]; null = off
  lipm_discretization: exact   # ours: expm(dt A) (euler: (6.31) as printed)
  lipm_friction: true      # ours: the planned contact points inside the friction pyramid mapped into the LIPM
  recovery_min: 2          # ours: the shortest step after a push [samples]; null = off
  qp_backend: workspace    # persistent OSQP workspaces (drake: Drake's OsqpSolver, set up per solve)

physics:               # closed loop on MultibodyPlant: replanning from the measured state
  enabled: true
  time_step: 1.0e-3    # SAP discrete step [s]
  kp: 40.0             # implicit PD gains of the actuated joints; working range [30, 60] Nm/rad
  kd: null             # [Nm s/rad]; null: 0.025 s x kp; working range [0.02, 0.0333] s x kp
  control_dt: 0.005    # period of the joint targets [s]
  attitude_gain: 1.0   # ours: stance target rotated by this times the measured tilt; range [0.5, 1.5]
  swing_clearance: 0.0     # ours: lift added mid-swing to the swing target [m]
  touchdown_depth: 0.0     # ours: swing target's end below the ground [m]
  replan_force: true   # re-solve the force QP every dt from the measured state
  measured_com: true   # ours: the LIPM state from the measured CoM (false: the CoM fixed in F_B)
  heading_control: true    # ours: heading and path from the command (yaw servo, force-QP yaw term, steering)
  yaw_gain: 1.0        # yaw servo: stance target rotation per rad of heading error; range [0.5, 2]
  yaw_rate_gain: 0.0   # [s]
  yaw_integral_gain: 0.5   # [1/s]
  yaw_servo_limit: 0.3     # largest rotation of the stance target [rad]
  foothold_replan: true    # ours: the next foothold re-solved every dt from the measured state
  steer_on_feet: false     # ours, off: steering on the feet's midpoint at touchdown (not on the swaying CoM) cuts the heading error by 0.1-0.6 deg over 100 steps but loses the 1.5 N s lateral push at step 5
  pushes: []           # e.g. [{step: 10, impulse_N_s: [0.6, 0.0, 0.0], duration_s: 0.1}] (F_I: x forward, z right)
  steps: 24            # phases walked on the plant (null: planner.steps)
  open_loop: true      # also play the planner's own gait back open loop (physics_open_loop)
  meshcat: true        # write meshcat_walk.html (Meshcat bound to localhost)

command:               # what the closed loop is commanded (speed: planner.u_ref[0])
  yaw_rate: 0.0        # [rad/s]; a circle of radius speed / yaw_rate
  steer_gain: 0.5      # cross-track error -> heading correction [rad/m]
  steer_limit: 0.05    # [rad]
  lateral_gain: 0.5    # cross-track error -> lateral velocity [1/s] (halves the drift after lateral pushes)
  lateral_limit: 0.05  # [m/s]
  speed_integral_gain: 0.5     # per step
  speed_integral_limit: 0.1    # [m/s]
  speed_ramp_s: 2.0    # ours: the speed rises smoothly from rest over this time [s] (0: full speed at once)

compare_other_horizon: true   # also run the planner with the other n_future choice
reference_velocity_mps: 0.28  # the dissertation's mean forward velocity (6.4)
