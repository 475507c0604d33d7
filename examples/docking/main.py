"""Dock a quadrotor on a moving rover with the chapter-5 MPCs, simulated in MultibodyPlant.

The pieces are assembled by hand through the public API (the studies ``drake-coop dock
proximity`` / ``long-range`` do the same from a YAML scenario and write a full report):

1. ``drake_coop.mpc.LinearMpc`` - the condensed LMPC (5.8)-(5.12) with task priorities
   {P_p, P_v, P_e, P_w} = {2, 3, 1, 4} and the approach constraint, built once and solved by a
   persistent OSQP workspace;
2. ``drake_coop.mpc.NonlinearMpc`` - the NMPC trajectory generator (5.6) (``--case
   long-range`` only);
3. ``drake_coop.mpc.DockingController`` - the selector of Fig. 5.1 and touchdown;
4. ``drake_coop.systems.MakeDockingDiagram`` - MultibodyPlant (quadrotor, rover, ground,
   contact), the controllers as LeafSystems, the rover's speed loop; it returns a
   ``DockingDiagram`` of handles (plant, controllers, loggers, the NED states of the log);
5. ``drake_coop.mpc.docking_metrics`` - docking judged from the physics.

Run ``python examples/docking/main.py --out results/docking_example`` (case 1 of (5.27), a few
seconds) or add ``--case long-range`` for (5.28) and ``--meshcat`` for an HTML recording.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

CASES = {"proximity": ((0.0, 0.5, -10.0) + (0.0,) * 9, (0.0, 0.0, 0.0, 0.5, 0.0)),
         "long-range": ((0.0, 0.0, -10.0) + (0.0,) * 9, (10.0, 10.0, 0.0, 0.5, 0.0))}


def main(argv=None) -> dict:
    """Build, simulate, judge and plot; returns the key numbers (also printed)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/docking_example", help="output folder")
    parser.add_argument("--case", choices=sorted(CASES), default="proximity", help="initial states (5.27) or (5.28)")
    parser.add_argument("--time-limit", type=float, default=20.0, help="simulated seconds at most (default 20)")
    parser.add_argument("--meshcat", action="store_true", help="record a Meshcat HTML file (localhost only)")
    args = parser.parse_args(argv)
    if not args.time_limit > 0:
        parser.error(f"--time-limit must be > 0, got {args.time_limit}")

    from pydrake.systems.analysis import Simulator

    from drake_coop.mpc import (DockingController, LinearMpc, LmpcOptions, NmpcOptions, NonlinearMpc, SelectorOptions,
                                docking_metrics, percentiles_ms, relative_states)
    from drake_coop.plants import QuadrotorParams, RoverParams
    from drake_coop.report import atomic_write_bytes, new_figure
    from drake_coop.systems import DockingConfig, MakeDockingDiagram, set_initial_state

    qp, rp = QuadrotorParams(), RoverParams()
    long_range = args.case == "long-range"
    dock_z = -(rp.deck_height + qp.skid_height)             # CoM height on the deck, NED
    lmpc = LinearMpc(qp, LmpcOptions())                      # Table 5.1a, dt = 0.04 s
    nmpc = NonlinearMpc(qp, NmpcOptions()) if long_range else None   # Table 5.1b
    ctl = DockingController(lmpc, nmpc, SelectorOptions(e_d=2.0, use_nmpc=long_range, dock_z=dock_z))

    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams

        params = MeshcatParams()
        params.host = "localhost"
        meshcat = Meshcat(params)
    h = MakeDockingDiagram(DockingConfig(controller=ctl, rover_command=(0.5, 0.0), meshcat=meshcat))
    simulator = Simulator(h.diagram)
    x_q0, x_r0 = CASES[args.case]
    set_initial_state(h.plant, h.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), x_q0, x_r0)
    if h.visualizer is not None:
        h.visualizer.StartRecording(False)
    t, t0 = 0.0, time.perf_counter()
    while t < args.time_limit:
        t = min(t + 0.5, args.time_limit)
        simulator.AdvanceTo(t)
        if ctl.log["landed_time"] is not None and t >= ctl.log["landed_time"] + 1.0:
            break
    wall = time.perf_counter() - t0

    times, xq, xr = h.ned_states(simulator.get_context())
    m = docking_metrics(times, xq, xr, np.array(h.monitor.samples), dock_z, qp.mass)
    rel, _ = relative_states(xq, xr, dock_z)

    out = Path(args.out)
    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot(111)
    for name, values in zip("xyz", rel.T):
        ax.plot(times, values, label=f"{name}_q - {name}_dock (NED)")
    ax.set_xlabel("t [s]"), ax.set_ylabel("position error [m]"), ax.grid(True, alpha=0.3), ax.legend()
    ax.set_title(f"{args.case}: docked = {m['docked']}, t_dock = {m['time_to_dock_s']:.2f} s")
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    png = atomic_write_bytes(out / "docking_error.png", buf.getvalue())
    if meshcat is not None:
        h.visualizer.StopRecording()
        h.visualizer.PublishRecording()
        (out / "meshcat_recording.html").write_text(meshcat.StaticHtml(), encoding="utf-8")
    lm = percentiles_ms(ctl.log["lmpc_ms"])
    nm = percentiles_ms(ctl.log["nmpc_ms"])
    print(f"{args.case}: docked {m['docked']} at t = {m['time_to_dock_s']:.2f} s, final error "
          f"{100 * m['final_position_error_m']:.2f} cm, touchdown {m['touchdown_relative_speed_mps']:.3f} m/s, "
          f"penetration {1e3 * m['penetration_m']:.2f} mm")
    print(f"LMPC step median {lm['median']:.2f} ms" + (f", NMPC {nm['median']:.1f} ms" if nm["n"] else "")
          + f"; real-time factor {t / wall:.2f}; figure: {png}")
    result = {"docked": m["docked"], "final_position_error_m": m["final_position_error_m"],
              "touchdown_relative_speed_mps": m["touchdown_relative_speed_mps"], "penetration_m": m["penetration_m"],
              "lmpc_median_ms": lm["median"], "real_time_factor": t / wall, "png": str(png)}
    if m["docked"]:
        result["time_to_dock_s"] = m["time_to_dock_s"]
    if nm["n"]:
        result["nmpc_median_ms"] = nm["median"]
    return result


if __name__ == "__main__":
    main()
