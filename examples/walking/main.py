"""Walk ASLB on Drake's MultibodyPlant with the graph-theoretic online planner (chapter 6) in closed loop.

The walking loop of 6.4 (contact LIPM QP with minimized first-phase horizon, swing Bezier QP,
cooperative force QP, on persistent OSQP workspaces) walks the ASLB MultibodyPlant (ground contact,
5R loops closed by ball constraints under SAP) from the dissertation's initial state: every phase is
planned from the measured state (the LIPM state from the measured CoM), the next foothold and the
force QP are re-solved every dt, the heading is held by a yaw servo through the stance leg and the
path by steering, and an integral term corrects the speed. Optionally the robot turns (``--yaw-rate``)
or is pushed at the base (``--push``). The measured forward velocity, the heading error and the path
are plotted to ``<out>/walk.png``.

Run ``python examples/walking/main.py --out results/walking --steps 12 [--speed 0.1] [--yaw-rate 0.1]
[--push 0.6]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main(argv=None) -> dict:
    """Walk ``--steps`` steps on the plant, write ``walk.png``; return the key numbers."""
    from dataclasses import replace

    from drake_coop.report import new_figure
    from drake_coop.studies.walk import WalkPush, WalkScenario, closed_loop_options, gait_command, planner_settings
    from drake_coop.systems.aslb_walk import walk_on_plant

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/walking", help="output folder")
    ap.add_argument("--steps", type=int, default=6, help="number of steps to walk")
    ap.add_argument("--speed", type=float, default=0.1, help="commanded forward speed [m/s]")
    ap.add_argument("--yaw-rate", type=float, default=0.0, help="commanded turning rate [rad/s]")
    ap.add_argument("--push", type=float, default=0.0, help="lateral push at the base in step 4 [N s]")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = WalkScenario()
    sc = replace(sc, planner=replace(sc.planner, u_ref=(args.speed, 0.0, 0.0)),
                 command=replace(sc.command, yaw_rate=args.yaw_rate))
    pushes = [WalkPush(4, (0.0, 0.0, args.push))] if args.push else []
    r = walk_on_plant(planner_settings(sc.planner, steps=args.steps), closed_loop_options(sc, pushes),
                      command=gait_command(sc))
    fig = new_figure(10, 4)
    fig.set_layout_engine("constrained")
    ax, ax2 = fig.subplots(1, 2)
    t, p = r["t"], r["base_position_I"]
    k = max(1, int(round(0.25 / (t[1] - t[0])))) if len(t) > 1 else 1
    if len(t) > k:
        ax.plot(t[k:], (p[k:, 0] - p[:-k, 0]) / (t[k:] - t[:-k]), label="F_I x velocity (0.25 s mean)")
    ax.plot(t, np.degrees(r["yaw_rad"] - r["psi_ref_rad"]) / 100.0, label="heading error [deg / 100]")
    ax.axhline(args.speed, color="k", ls=":", label="command")
    ax.set_xlabel("t [s]"), ax.set_ylabel("m/s"), ax.legend(fontsize=8), ax.grid(alpha=0.3)
    ax2.plot(p[:, 0], p[:, 2], "g-")
    ax2.set_xlabel("x_I [m]"), ax2.set_ylabel("z_I [m]"), ax2.set_title("base path"), ax2.axis("equal"), ax2.grid(alpha=0.3)
    fig.savefig(out / "walk.png", dpi=100)
    result = {"steps_walked": r["steps_walked"], "fell": r["fell"],
              "velocity_second_half_mps": r["velocity_second_half_mps"], "heading_error_deg": r["heading_error_deg"],
              "lateral_drift_m_per_step": r["lateral_drift_m_per_step"], "max_foot_slip_m": r["max_foot_slip_m"],
              "max_loop_closure_error_m": r["max_loop_closure_error_m"]}
    print(result)
    return result


if __name__ == "__main__":
    main()
