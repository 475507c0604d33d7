"""The ``walk`` study: ASLB graph-theoretic online walking (dissertation 6.4) and the closed loop on the plant.

``drake-coop walk [--out DIR]`` runs the planner of :mod:`drake_coop.biped.walking` from the
dissertation's initial state with u_B,ref = [0.1, 0, 0], then walks the ASLB MultibodyPlant
(contact, loops closed under SAP) with the same planner in closed loop on the measured state
(``physics``, :mod:`drake_coop.systems.aslb_walk`) and plays the planned gait back open loop
(``physics_open_loop``), and writes results.json, figures like Figs. 6.10-6.15, a Meshcat HTML
recording of the closed loop and index.html. A second planner run with the other choice of
the future-phase horizon (the dissertation's N_n for every phase, or ours) is reported beside it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_coop.scenario import scenario_to_dict
from drake_coop.studies.walk.scenario import WalkScenario, closed_loop_options, gait_command, kd_of, planner_settings

__all__ = ["run_walk", "summarize"]

#: the closed loop's numbers kept in results.json (the samples are kept apart, see run_walk)
_PHYSICS_KEYS = ("fell", "fall_time", "steps_walked", "steps_planned", "planner_stopped", "wall_s", "command", "pushes",
                 "time_walked_s", "mean_velocity_mps", "velocity_second_half_mps", "heading_error_deg",
                 "heading_error_after_start_deg",
                 "final_heading_error_deg", "lateral_drift_m_per_step", "max_cross_track_m", "max_foot_slip_m",
                 "mean_yaw_rate_radps", "mean_forward_velocity_mps", "forward_velocity_second_half_mps",
                 "mean_lateral_velocity_mps", "max_loop_closure_error_m", "base_height_range_m", "roll_range_deg",
                 "pitch_range_deg", "max_tilt_deg", "joint_tracking_error_rad", "stance_unloaded_fraction",
                 "swing_loaded_fraction", "max_friction_ratio", "force_qp", "foothold_qp",
                 "yaw_servo_saturated_fraction", "phase_plan_ms_median", "n1_per_step", "qp_solve_ms")


def _stats(v) -> dict:
    v = np.asarray(v, float)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "n": int(v.size)} if v.size else \
        {"median": None, "p95": None, "n": 0}


def summarize(log, command) -> dict:
    """Velocity, drift, friction and timing numbers of a walking log."""
    u = np.array(log.u_B)
    r = np.array(log.r_B)
    T = log.t[-1] if log.t else 0.0
    n = len(log.phases)
    starts = [0] + list(np.cumsum([ph["n1"] for ph in log.phases]))
    drift = [float(r[b, 2] - r[a, 2]) for a, b in zip(starts[:-1], starts[1:])]
    return {"command_mps": float(command[0]), "steps_planned": n, "planned_time_s": float(T),
            "mean_forward_velocity_mps": float(u[1:, 0].mean()) if len(u) > 1 else 0.0,
            "displacement_velocity_mps": float(r[-1, 0] / T) if T > 0 else 0.0,
            "mean_lateral_velocity_mps": float(u[1:, 2].mean()) if len(u) > 1 else 0.0,
            "lateral_drift_m_per_step": float((r[-1, 2] - r[0, 2]) / n) if n else 0.0,
            "lateral_drift_per_step_m": drift,
            "min_friction_margin_N": float(min(ph["min_friction_margin"] for ph in log.phases)) if n else None,
            "max_dynamics_residual": float(max(ph["dynamics_residual"] for ph in log.phases)) if n else None,
            "n1_per_step": [int(ph["n1"]) for ph in log.phases],
            "qp_ms": {k: _stats(v) for k, v in log.qp_ms.items()}, "stopped": log.stopped}


def run_walk(scenario: WalkScenario | None = None, out_dir="results/walk", source: str = ""):
    """Run the walk study and write its results folder; returns the results document."""
    from drake_coop.biped.walking import walk
    from drake_coop.report import write_results
    from drake_coop.studies.walk.figures import closed_loop_figure, planner_figures

    scenario = WalkScenario() if scenario is None else scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # the planner's own walk integrates the force QP's Euler model (6.46): its contact QP plans on the
    # Euler LIPM of (6.31) too (the exact one, right for the plant, would plan against another model)
    log = walk(planner_settings(scenario.planner, lipm_discretization="euler"))
    plan_s = time.perf_counter() - t0
    main = summarize(log, scenario.planner.u_ref)
    variants = {}
    if scenario.compare_other_horizon:
        other = None if scenario.planner.n_future is not None else 6
        # the dissertation's horizon is run with its velocity-level planner (Euler LIPM, no capture
        # margin, no attitude feedback, no friction box: with 1 s future phases the capture margin
        # leaves no feasible plan)
        extra = {} if other is not None else dict(capture_margin=None, attitude_tau=None, lipm_discretization="euler",
                                                  lipm_friction=False, recovery_min=None)
        alt = walk(planner_settings(scenario.planner, **{"n_future": other, "lipm_discretization": "euler", **extra}))
        variants[f"n_future={other if other is not None else 'N_n (dissertation)'}"] = summarize(alt, scenario.planner.u_ref)
    phys, physics, open_loop = None, {"steps_walked": 0, "fell": None, "mean_forward_velocity_mps": None,
                                      "max_loop_closure_error_m": None, "enabled": scenario.physics.enabled}, None
    if scenario.physics.enabled and log.joint_rates:
        from drake_coop.systems.aslb import play_back
        from drake_coop.systems.aslb_walk import walk_on_plant

        ph = scenario.physics
        n_phys = scenario.planner.steps if ph.steps is None else ph.steps
        phys = walk_on_plant(planner_settings(scenario.planner, steps=n_phys), closed_loop_options(scenario),
                             meshcat_html=(out / "meshcat_walk.html") if ph.meshcat else None,
                             command=gait_command(scenario))
        physics = {"enabled": True, "mode": "closed loop (replanning from the measured state)",
                   **{k: v for k, v in phys.items() if k in _PHYSICS_KEYS},
                   "t": phys["t"], "base_position_I": phys["base_position_I"],
                   "meshcat_html": "meshcat_walk.html" if ph.meshcat else None}
        if ph.open_loop:
            ends = [p["t0"] + p["n1"] * scenario.planner.dt for p in log.phases]
            t1 = time.perf_counter()
            ol = play_back(log.t, log.joints, log.joint_rates, log.torques, time_step=ph.time_step, kp=ph.kp, kd=kd_of(ph),
                           friction=scenario.planner.mu, phase_times=ends)
            open_loop = {"mode": "open loop (the planned gait, joint PD + feed-forward, no replanning)",
                         "steps_walked": ol["steps_walked"], "fell": ol["fell"], "fall_time_s": ol["fall_time"],
                         "mean_forward_velocity_mps": ol["mean_forward_velocity_mps"],
                         "max_loop_closure_error_m": ol["max_loop_closure_error_m"], "wall_s": time.perf_counter() - t1}
    res = {"study": "walk", "scenario": scenario_to_dict(scenario), "scenario_source": source, **main,
           "physics": physics, "physics_open_loop": open_loop, "variants": variants, "planning_wall_s": plan_s,
           "reference": {"dissertation_mean_forward_velocity_mps": scenario.reference_velocity_mps,
                         "dissertation_first_n1": 6, "dissertation_second_n1": 16,
                         "dissertation_lateral_drift": "not quantified (Fig. 6.15: drifts off z = 0, not corrected)"},
           "trajectory": {"t": log.t, "u_B": log.u_B, "r_B": log.r_B}}
    q = main["qp_ms"]
    summary = {"command [m/s]": main["command_mps"], "mean forward velocity [m/s]": main["mean_forward_velocity_mps"],
               "dissertation mean forward velocity [m/s]": scenario.reference_velocity_mps,
               "lateral drift [m/step]": main["lateral_drift_m_per_step"], "steps planned": main["steps_planned"],
               "planner stopped": main["stopped"] or "-", "N1 per step": main["n1_per_step"],
               "min friction margin [N]": main["min_friction_margin_N"],
               "contact QP median / p95 [ms]": [q["contact"]["median"], q["contact"]["p95"]],
               "swing QP median / p95 [ms]": [q["swing"]["median"], q["swing"]["p95"]],
               "force QP median / p95 [ms]": [q["force"]["median"], q["force"]["p95"]],
               "physics steps walked": physics["steps_walked"], "physics fell": physics["fell"],
               "physics mean forward velocity [m/s]": physics["mean_forward_velocity_mps"],
               "physics forward velocity, second half [m/s]": physics.get("forward_velocity_second_half_mps"),
               "physics max loop-closure error [m]": physics["max_loop_closure_error_m"]}
    if phys is not None:
        summary.update({"physics lateral drift, second half [m/step]": phys.get("lateral_drift_m_per_step"),
                        "physics largest heading error [deg]": phys.get("heading_error_deg"),
                        "physics largest distance from the path [m]": phys.get("max_cross_track_m"),
                        "physics force QP re-solve (terms and solve), median / p95 [ms]":
                            [phys["force_qp"]["median_ms"], phys["force_qp"]["p95_ms"]],
                        **{f"physics {k} QP solve, CPU median / p95 [ms]": [v.get("cpu_median"), v.get("cpu_p95")]
                           for k, v in phys["qp_solve_ms"].items()},
                        "physics max tilt [deg]": phys.get("max_tilt_deg"),
                        "physics base height range [m]": phys.get("base_height_range_m"),
                        "physics max foot slip [m]": phys.get("max_foot_slip_m"),
                        "physics joint tracking error rms / max [rad]":
                            [phys["joint_tracking_error_rad"]["rms"], phys["joint_tracking_error_rad"]["max"]]
                            if phys.get("joint_tracking_error_rad") else None,
                        "physics planner stopped": phys.get("planner_stopped") or "-"})
    if open_loop is not None:
        summary.update({"open-loop playback steps walked": open_loop["steps_walked"],
                        "open-loop playback fell": open_loop["fell"],
                        "open-loop playback mean forward velocity [m/s]": open_loop["mean_forward_velocity_mps"]})
    for name, v in variants.items():
        summary[f"{name}: mean forward velocity [m/s]"] = v["mean_forward_velocity_mps"]
        summary[f"{name}: steps planned"] = v["steps_planned"]
    figs = planner_figures(log, float(scenario.planner.u_ref[0]), phys)
    if phys is not None and len(phys.get("t", ())):
        figs["physics_closed_loop"] = closed_loop_figure(phys, float(scenario.planner.u_ref[0]))
    recordings = [physics["meshcat_html"]] if physics.get("meshcat_html") else []
    write_results(out, res, figs, summary, title=f"walk: {scenario.name}", description=scenario.description,
                  extra_files=recordings)
    return res
