"""Why the closed loop walked 17-20 % slow, and what each fix does: one ablation, same machine, same run.

Walks ASLB on the MultibodyPlant (``walk_on_plant``) at the commanded speeds for ``--steps`` steps
with the closed loop as it was (A) and with the fixes added one at a time:

A. before: the LIPM state from the base velocity and the CoM fixed in F_B (the initial posture's),
   Euler LIPM (6.31), future phases of 6 samples, no heading feedback, fixed footholds;
B. A + the yaw servo through the stance target (heading held at 0, no path steering);
C. B + the LIPM state from the measured CoM and CoM velocity;
D. C + exact LIPM discretization and future phases of the length walked (5 samples);
E. D + the integral speed correction and the path steering (the study's closed loop, also with
   foothold replanning, the friction box and recovery steps).

Per run: the mean velocity along F_I x over the second half (the issue's number), the speed along
the walked path and its direction, the yaw at the end, the sideways velocity in the body frame,
and the LIPM's prediction error: the CoM velocity measured at each touchdown minus the one the
contact QP predicted for it at the phase start. Writes ``benchmarks/results/biped_speed.json``.

Run ``PYTHONPATH=. python benchmarks/biped_speed.py [--steps 40] [--speeds 0.1] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

CONFIGS = {
    "A_before": dict(settings=dict(lipm_discretization="euler", n_future=6, lipm_friction=False, recovery_min=None),
                     options=dict(measured_com=False, heading_control=False, foothold_replan=False),
                     command=dict(steer_gain=0.0, speed_integral_gain=0.0)),
    "B_yaw_servo": dict(settings=dict(lipm_discretization="euler", n_future=6, lipm_friction=False, recovery_min=None),
                        options=dict(measured_com=False, heading_control=True, foothold_replan=False),
                        command=dict(steer_gain=0.0, speed_integral_gain=0.0)),
    "C_measured_com": dict(settings=dict(lipm_discretization="euler", n_future=6, lipm_friction=False, recovery_min=None),
                           options=dict(measured_com=True, heading_control=True, foothold_replan=False),
                           command=dict(steer_gain=0.0, speed_integral_gain=0.0)),
    "D_exact_lipm_n5": dict(settings=dict(lipm_discretization="exact", n_future=5, lipm_friction=False, recovery_min=None),
                            options=dict(measured_com=True, heading_control=True, foothold_replan=False),
                            command=dict(steer_gain=0.0, speed_integral_gain=0.0)),
    "E_study": dict(settings={}, options={}, command={}),
}


def run(item) -> dict:
    """One (config, speed, steps) walk on the plant and its numbers."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from drake_coop.biped.heading import GaitCommand
    from drake_coop.biped.walking import WalkSettings
    from drake_coop.studies.walk import WalkScenario, closed_loop_options, planner_settings
    from drake_coop.systems.aslb_walk import walk_on_plant

    name, speed, steps = item
    cfg = CONFIGS[name]
    sc = WalkScenario()
    s: WalkSettings = planner_settings(sc.planner, steps=steps, u_ref=(speed, 0.0, 0.0), **cfg["settings"])
    from dataclasses import replace

    o = replace(closed_loop_options(sc), **cfg["options"])
    cmd = GaitCommand(speed=speed, **cfg["command"])
    r = walk_on_plant(s, o, command=cmd)
    t, p, yaw = r["t"], r["base_position_I"], r["yaw_rad"]
    h = len(t) // 2
    d = p[-1, [0, 2]] - p[h, [0, 2]]
    T2 = t[-1] - t[h]
    v = np.diff(p, axis=0) / np.diff(t)[:, None]
    y = yaw[1:]
    lateral_body = v[:, 0] * np.sin(y) + v[:, 2] * np.cos(y)
    ph = r["phase_log"]
    err = [np.array(b["lipm_state"][2:]) - np.array(a["lipm_predicted_end"][2:]) for a, b in zip(ph[:-1], ph[1:])
           if a.get("lipm_predicted_end") is not None]
    half = err[len(err) // 2:]
    return {"config": name, "speed_cmd_mps": speed, "steps": steps, "steps_walked": r["steps_walked"], "fell": r["fell"],
            "v_x_second_half_mps": float(d[0] / T2), "speed_along_path_second_half_mps": float(np.hypot(*d) / T2),
            "path_direction_deg": float(np.degrees(np.arctan2(-d[1], d[0]))),
            "yaw_end_deg": float(np.degrees(yaw[-1])), "yaw_rate_second_half_degps": float(np.degrees(yaw[-1] - yaw[h]) / T2),
            "sideways_velocity_body_mps": float(np.mean(lateral_body[h:])),
            "lipm_velocity_error_at_touchdown_mps": {
                "forward_mean": float(-np.mean([e[0] for e in half])) if half else None,
                "lateral_mean_abs": float(np.mean([abs(e[1]) for e in half])) if half else None},
            "max_foot_slip_m": r["max_foot_slip_m"], "max_friction_ratio": r.get("max_friction_ratio")}


def main(argv=None) -> dict:
    from drake_coop.report import dumps

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--speeds", default="0.1", help="comma-separated commanded speeds [m/s]")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "biped_speed.json"))
    args = ap.parse_args(argv)
    items = [(c, float(v), args.steps) for v in args.speeds.split(",") for c in args.configs.split(",")]
    load0 = os.getloadavg()
    with ProcessPoolExecutor(args.workers) as ex:
        runs = list(ex.map(run, items))
    doc = {"benchmark": "biped_speed", "load_average_start": list(load0), "load_average_end": list(os.getloadavg()),
           "runs": runs}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(dumps(doc), encoding="utf-8")
    for r in runs:
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()
                          if k not in ("lipm_velocity_error_at_touchdown_mps",)}),
              r["lipm_velocity_error_at_touchdown_mps"])
    return doc


if __name__ == "__main__":
    main()
