# Scenario of the walk sweep (issue 19): the ASLB closed loop on MultibodyPlant over commanded speed x
# friction x pushes x kp, the other gains at the ends of their working ranges, a push ladder and a
# turning sweep. Every run is a physics run; they go through drake_coop.parallel and are checkpointed.
#
# Run with `drake-coop walk sweep [--executor process:2] [--steps 100] [--resume false]`.
# Long: 103 runs, about 8000 steps (~1 h on 2 idle cores with --executor process:2).
# planner / physics / command: the base settings of every run (keys as in systems/aslb_walk.yaml).
study: walk-sweep
name: aslb_walk_sweep
description: >-
  ASLB closed loop on MultibodyPlant over commanded speed x friction x pushes x kp, gain checks,
  a push ladder and a turning sweep (issue 19).

physics:
  kp: 40.0
  meshcat: false
  open_loop: false

steps: 100                      # steps of a grid run
commands_mps: [0.05, 0.10, 0.15]
mu: [0.5, 0.6, 0.8, 1.0]        # the ground's and the feet's coefficient, and the force QP's pyramid
push_N_s: 0.6                   # pushes of the grid: this impulse at the base (about 0.1 m/s) ...
push_directions: [forward, lateral]
push_every: 10                  # ... mid-stance every this many steps
kp: [30.0, 60.0]                # the ends of kp's working range (kd: 0.025 s x kp)
gain_checks:                    # the other gains at the ends of their working ranges (kp 40, mu 0.7)
  - {name: kd, value: 0.8}      # 0.02 s x kp
  - {name: kd, value: 1.3333}   # 0.0333 s x kp
  - {name: attitude_gain, value: 0.5}
  - {name: attitude_gain, value: 1.5}
  - {name: yaw_gain, value: 0.5}
  - {name: yaw_gain, value: 2.0}
push_ladder:                    # one push at mid-stance of push_step, per direction and impulse
  directions: [forward, backward, right, left]
  impulses_N_s: [0.6, 1.2, 1.8, 2.4, 3.0]
  steps: 20
  push_step: 10
turning:                        # yaw-rate commands at speed_mps (a circle of radius speed / rate)
  yaw_rates: [0.1, 0.2, 0.3, 0.45, 0.6]
  speed_mps: 0.1
  steps: 40
meshcat_pushed_run: true        # meshcat_pushed_run.html: 24 steps, 0.6 N s lateral at steps 10 and 20
executor: inline                # inline | process:N | dask:N | tcp://host:port
resume: true                    # skip the runs already in checkpoint.json (same settings only)
