"""The ``dock`` studies: cooperative MPC docking of a quadrotor on a moving rover (chapter 5).

``drake-coop dock proximity`` is case 1 (5.27), LMPC only; ``drake-coop dock long-range`` is case 2
(5.28), NMPC trajectory generation + LMPC tracking switched by the selector of Fig. 5.1. Both are
simulated in MultibodyPlant (quadrotor, rover, ground; point contact under SAP) and judged there
(:func:`drake_coop.mpc.docking_metrics.docking_metrics`). The results folder holds
``results.json``, figures like Figs. 5.2-5.9, ``index.html`` and ``meshcat_recording.html``.

The initial states of (5.27)-(5.28) are printed with 10 or 11 entries for 12 (quadrotor) and 5
(rover) states; they are read as ``p_q = (0, 0.5, -10)`` resp. ``(0, 0, -10)`` with the other
quadrotor states zero, and ``x_r = (0, 0, 0, 0.5, 0)`` resp. ``(10, 10, 0, 0.5, 0)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Literal

import numpy as np

from drake_coop.report.atomic import atomic_write_text
from drake_coop.scenario import require, require_size, scenario_to_dict
from drake_coop.studies.common import require_ranges
from drake_coop.studies.registry import register_study

__all__ = ["DockInitial", "DockPriority", "DockLmpc", "DockNmpc", "DockSimulation", "DockReference",
           "DockProximityScenario", "DockLongRangeScenario", "build_controller", "simulate_docking", "docking_figures", "run_dock"]


@dataclass(frozen=True)
class DockInitial:
    """Initial NED states: quadrotor (5.1) ``[p, v, eta, omega]`` and rover (5.2) ``[p_x, p_y, Psi, v_x, w_z]``."""

    quadrotor: tuple[float, ...] = (0.0, 0.5, -10.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    rover: tuple[float, ...] = (0.0, 0.0, 0.0, 0.5, 0.0)

    def __post_init__(self):
        require(len(self.quadrotor) == 12, "quadrotor", f"needs 12 entries, got {len(self.quadrotor)}")
        require(len(self.rover) == 5, "rover", f"needs 5 entries, got {len(self.rover)}")
        require_ranges(self, quadrotor=(-1e3, 1e3), rover=(-1e3, 1e3))  # m, m/s, rad


@dataclass(frozen=True)
class DockPriority:
    """Priority map ``{P_p, P_v, P_e, P_w}`` (section 5.3: {2, 3, 1, 4})."""

    p: int = 2
    v: int = 3
    e: int = 1
    w: int = 4

    def __post_init__(self):
        require(sorted(self.as_dict().values()) == [1, 2, 3, 4], "p", f"p, v, e, w must be 1-4 in some order: {self}")

    def as_dict(self) -> dict:
        return {"p": self.p, "v": self.v, "e": self.e, "w": self.w}


@dataclass(frozen=True)
class DockLmpc:
    """LMPC settings (Table 5.1a and :class:`drake_coop.mpc.LmpcOptions`)."""

    horizon: int = 14
    dt: float = 0.04
    q: float = 3.0
    r: float = 3.0
    tilt_max_deg: float = 25.0
    cone_slope: float = 1.0
    cone_margin: float = 0.1
    descent_tau: float = 1.0
    touchdown_speed: float = 0.25
    solver: Literal["osqp", "clarabel"] = "osqp"
    qp_backend: Literal["workspace", "drake"] = "workspace"

    def __post_init__(self):
        require_ranges(self, horizon=(2, 200), dt=(0, 1, "open"), q=(0, 1e8), r=(0, 1e8), tilt_max_deg=(0, 85, "open"),
                       cone_slope=(0, 1e6, "open"), cone_margin=(0, 1e9), descent_tau=(0, 1e9, "open"), touchdown_speed=(0, 1e9))


@dataclass(frozen=True)
class DockNmpc:
    """NMPC and selector settings (Table 5.1b)."""

    enabled: bool = False
    horizon: int = 10
    control_horizon: int = 3
    t_f: float = 1.0
    q: float = 5.0
    r: float = 1.0
    q_s: float = 40.0
    e_d: float = 2.0
    solver: Literal["snopt", "ipopt"] = "snopt"
    variable_scaling: Literal["cost_hessian", "none"] = "cost_hessian"

    def __post_init__(self):
        require(1 <= self.control_horizon <= self.horizon, "control_horizon",
                 f"must be in [1, horizon], got {self.control_horizon}")
        require(self.t_f > 0 and self.e_d > 0, "t_f", f"t_f and e_d must be > 0, got {self.t_f}, {self.e_d}")
        require_ranges(self, horizon=(1, 100), t_f=(0, 60), q=(0, 1e8), r=(0, 1e8), q_s=(0, 1e8), e_d=(0, 1e3))


@dataclass(frozen=True)
class DockSimulation:
    """MultibodyPlant run: time limit, step, rover command, docking criterion, Meshcat."""

    time_limit: float = 20.0
    time_step: float = 0.002
    rover_speed: float = 0.5
    rover_yaw_rate: float = 0.0
    settle_time: float = 1.5
    dwell: float = 0.5
    speed_tol: float = 0.05
    meshcat: bool = True

    def __post_init__(self):
        require_ranges(self, time_limit=(0, 600, "open"), time_step=(0, 0.05, "open"), rover_speed=(-5, 5),
                       rover_yaw_rate=(-5, 5), settle_time=(0, 600), dwell=(0, 600), speed_tol=(0, 10, "open"))
        require_size(self.time_limit / self.time_step, "time_step", 1e6, "plant steps (time_limit / time_step)")


@dataclass(frozen=True)
class DockReference:
    """The dissertation's numbers for chapter 5, shown beside ours."""

    transition_time_s: float = 41.0
    nmpc_trigger_s: tuple[float, float] = (0.05, 0.1)
    nmpc_total_s: float = 13.91
    thrust_max_N: float = 12.0
    free_fall_s: float = 0.75
    z_offset_m: float = -0.1
    source: str = "dissertation 5.3, Figs. 5.2-5.9"


@dataclass(frozen=True)
class _DockBase:
    name: str = ""
    description: str = ""
    initial: DockInitial = field(default_factory=DockInitial)
    priority: DockPriority = field(default_factory=DockPriority)
    lmpc: DockLmpc = field(default_factory=DockLmpc)
    nmpc: DockNmpc = field(default_factory=DockNmpc)
    simulation: DockSimulation = field(default_factory=DockSimulation)
    reference: DockReference = field(default_factory=DockReference)


@register_study("dock_proximity", runner="drake_coop.studies.dock:run_dock", default_file="dock_proximity.yaml",
                summary="quadrotor docking on a moving rover, case 1 (5.27): LMPC (ch. 5)",
                command=("dock", "proximity"))
@dataclass(frozen=True)
class DockProximityScenario(_DockBase):
    """Case 1 of section 5.3.1: proximity docking with the LMPC only."""

    study: Literal["dock_proximity"] = "dock_proximity"
    name: str = "dock_proximity"
    description: str = ("Quadrotor 10 m above and 0.5 m beside a rover driving at 0.5 m/s (5.27); LMPC with task "
                        "priorities {2, 3, 1, 4} and the approach constraint; MultibodyPlant with contact.")


@register_study("dock_long_range", runner="drake_coop.studies.dock:run_dock", default_file="dock_long_range.yaml",
                summary="quadrotor docking on a moving rover, case 2 (5.28): NMPC + LMPC (ch. 5)",
                command=("dock", "long-range"))
@dataclass(frozen=True)
class DockLongRangeScenario(_DockBase):
    """Case 2 of section 5.3.2: long-range docking, NMPC trajectory + LMPC tracking."""

    study: Literal["dock_long_range"] = "dock_long_range"
    name: str = "dock_long_range"
    description: str = ("Quadrotor at (0, 0, -10), rover at (10, 10) driving at 0.5 m/s (5.28); NMPC trajectory "
                        "generation beyond e_d = 2 m, LMPC tracking, LMPC on the rover's state inside e_d.")
    initial: DockInitial = field(default_factory=lambda: DockInitial((0.0, 0.0, -10.0) + (0.0,) * 9,
                                                                     (10.0, 10.0, 0.0, 0.5, 0.0)))
    nmpc: DockNmpc = field(default_factory=lambda: DockNmpc(enabled=True))
    simulation: DockSimulation = field(default_factory=lambda: DockSimulation(time_limit=40.0))


def _options(section, options_type, **extra):
    """``options_type`` from the scenario ``section``'s fields of the same names, plus ``extra``."""
    names = {f.name for f in fields(options_type)} & {f.name for f in fields(section)}
    return options_type(**{name: getattr(section, name) for name in names}, **extra)


def build_controller(scenario, quadrotor=None, rover=None):
    """The follower's :class:`~drake_coop.mpc.selector.DockingController` for a scenario."""
    from drake_coop.mpc import LinearMpc, LmpcOptions
    from drake_coop.mpc.nmpc import NmpcOptions, NonlinearMpc
    from drake_coop.mpc.selector import DockingController, SelectorOptions
    from drake_coop.plants.quadrotor import QuadrotorParams
    from drake_coop.plants.rover import RoverParams

    qp, rp = QuadrotorParams() if quadrotor is None else quadrotor, RoverParams() if rover is None else rover
    nc, pr = scenario.nmpc, scenario.priority.as_dict()
    lmpc = LinearMpc(qp, _options(scenario.lmpc, LmpcOptions, priority=pr))
    nmpc = NonlinearMpc(qp, _options(nc, NmpcOptions, priority=pr)) if nc.enabled else None
    dock_z = -(rp.deck_height + qp.skid_height)
    return DockingController(lmpc, nmpc, SelectorOptions(e_d=nc.e_d, use_nmpc=nc.enabled, dock_z=dock_z))


def simulate_docking(scenario, meshcat=None) -> dict:
    """Build the Diagram for ``scenario`` and simulate it; logs, contact samples and timings.

    The run stops at the scenario's time limit or ``settle_time`` after touchdown.
    """
    from pydrake.systems.analysis import Simulator

    from drake_coop.plants import QuadrotorParams, RoverParams
    from drake_coop.systems import DockingConfig, MakeDockingDiagram, set_initial_state

    qp, rp, sim_cfg = QuadrotorParams(), RoverParams(), scenario.simulation
    t0 = time.perf_counter()
    ctl = build_controller(scenario, qp, rp)
    h = MakeDockingDiagram(DockingConfig(controller=ctl, time_step=sim_cfg.time_step, quadrotor=qp, rover=rp,
                                         rover_command=(sim_cfg.rover_speed, sim_cfg.rover_yaw_rate), meshcat=meshcat))
    plant = h.plant
    simulator = Simulator(h.diagram)
    ctx = simulator.get_mutable_context()
    set_initial_state(plant, plant.GetMyMutableContextFromRoot(ctx), scenario.initial.quadrotor, scenario.initial.rover)
    if h.visualizer is not None:
        h.visualizer.StartRecording(False)
    simulator.Initialize()
    build_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    t = 0.0
    while t < sim_cfg.time_limit - 1e-9:
        t = min(t + 0.5, sim_cfg.time_limit)
        simulator.AdvanceTo(t)
        landed = ctl.log["landed_time"]
        if landed is not None and t >= landed + sim_cfg.settle_time:
            break
    wall = time.perf_counter() - t1
    if h.visualizer is not None:
        h.visualizer.StopRecording()
        h.visualizer.PublishRecording()
    times, xq, xr = h.ned_states(simulator.get_context())
    ulog = h.loggers.u.FindLog(simulator.get_context())
    mlog = h.loggers.mode.FindLog(simulator.get_context())
    return {"t": times, "xq": xq, "xr": xr, "u_t": np.asarray(ulog.sample_times()), "u": np.asarray(ulog.data()).T,
            "mode": np.asarray(mlog.data()).ravel(), "contact": np.array(h.monitor.samples).reshape(-1, 4),
            "controller": ctl, "quadrotor": qp, "rover": rp, "sim_time_s": float(t), "wall_s": wall,
            "build_s": build_s, "dock_z": -(rp.deck_height + qp.skid_height)}


def docking_figures(sim, res, scenario) -> dict:
    """Figures like Figs. 5.2-5.9: states, inputs, 3-D trajectory, position error, solve times."""
    from drake_coop.plants.quadrotor import ATTITUDE, BODY_RATES, DOWN, POSITION, THRUST, TORQUE, VELOCITY, YAW
    from drake_coop.plants.rover import ROVER_POSITION
    from drake_coop.report import new_figure

    t, xq, xr, ctl = sim["t"], sim["xq"], sim["xr"], sim["controller"]
    events = [(res["switch_time_s"], "NMPC -> LMPC", "tab:purple"), (res["touchdown_time_s"], "touchdown", "k"),
              (res["time_to_dock_s"], "docked", "tab:green")]

    def marks(ax):
        for tv, label, color in events:
            if tv is not None and np.isfinite(tv):
                ax.axvline(tv, color=color, ls=":", lw=1, label=label)

    fig = new_figure(10, 7)
    labels = ((POSITION, "p [m]", "xyz", 1.0), (VELOCITY, "v [m/s]", ("v_x", "v_y", "v_z"), 1.0),
              (ATTITUDE, "Euler angles [deg]", ("phi", "theta", "psi"), 180 / np.pi),
              (BODY_RATES, "omega [rad/s]", ("p", "q", "r"), 1.0))
    for k, (group, ylabel, names, scale) in enumerate(labels):
        ax = fig.add_subplot(2, 2, k + 1)
        for j, values in enumerate(xq[:, group].T):
            ax.plot(t, scale * values, label=names[j])
        marks(ax)
        ax.set_xlabel("t [s]"), ax.set_ylabel(ylabel), ax.grid(alpha=0.3), ax.legend(fontsize=7)
    fig.suptitle(f"{scenario.name}: quadrotor states (NED, cf. Figs. 5.2 / 5.6)")
    figs = {"states": fig}

    fig = new_figure(10, 4)
    ax = fig.add_subplot(1, 2, 1)
    ax.step(sim["u_t"], sim["u"][:, THRUST], where="post", color="tab:red")
    ax.set_xlabel("t [s]"), ax.set_ylabel("f_q [N]"), ax.grid(alpha=0.3)
    ax2 = fig.add_subplot(1, 2, 2)
    for name, values in zip(("t_x", "t_y", "t_z"), sim["u"][:, TORQUE].T):
        ax2.step(sim["u_t"], values, where="post", label=name)
    ax2.set_xlabel("t [s]"), ax2.set_ylabel("t_q [N m]"), ax2.grid(alpha=0.3), ax2.legend(fontsize=7)
    fig.suptitle("inputs (cf. Figs. 5.3 / 5.7)")
    figs["inputs"] = fig

    fig = new_figure(7, 6)
    ax = fig.add_subplot(111, projection="3d")
    north, east, down = xq[:, POSITION].T
    ax.plot(north, east, -down, color="tab:blue", label="quadrotor")
    ax.plot(*xr[:, ROVER_POSITION].T, np.zeros(len(xr)), color="tab:green", label="rover")
    step = max(1, len(t) // 25)
    yaw = xq[::step, YAW]
    ax.quiver(north[::step], east[::step], -xq[::step, DOWN], np.cos(yaw), np.sin(yaw), 0 * yaw, length=0.5,
              color="tab:red", label="heading u_1")
    ax.set_xlabel("x (north) [m]"), ax.set_ylabel("y (east) [m]"), ax.set_zlabel("altitude [m]")
    ax.legend(fontsize=7)
    ax.set_title("trajectory and heading (cf. Figs. 5.4 / 5.5)")
    figs["trajectory_3d"] = fig

    from drake_coop.mpc.docking_metrics import relative_states

    rel, _ = relative_states(xq, xr, sim["dock_z"])
    fig = new_figure(7, 4)
    ax = fig.add_subplot(111)
    for j, name in enumerate("xyz"):
        ax.plot(t, rel[:, j], label=f"{name}_q - {name}_dock")
    marks(ax)
    ax.set_xlabel("t [s]"), ax.set_ylabel("position error [m]"), ax.grid(alpha=0.3), ax.legend(fontsize=7)
    ax.set_title(f"quadrotor - touchdown point (deck + {-sim['dock_z']:.2f} m), cf. Fig. 5.8")
    figs["position_error"] = fig

    fig = new_figure(7, 4)
    ax = fig.add_subplot(111)
    ax.semilogy(ctl.log["lmpc_t"], ctl.log["lmpc_ms"], ".", ms=2, label="LMPC step")
    lm = ctl.lmpc.options.dt * 1e3
    ax.axhline(lm, color="tab:blue", ls="--", lw=1, label=f"LMPC period {lm:.0f} ms")
    if ctl.log["nmpc_ms"]:
        ax.semilogy(ctl.log["nmpc_t"], ctl.log["nmpc_ms"], "o", ms=3, color="tab:orange", label="NMPC trigger")
        mu = ctl.nmpc.Mu * ctl.nmpc.options.dt * 1e3
        ax.axhline(mu, color="tab:orange", ls="--", lw=1, label=f"NMPC control horizon M_u dt = {mu:.0f} ms")
    marks(ax)
    ax.set_xlabel("t [s]"), ax.set_ylabel("wall time per step [ms]"), ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("per-step solve times (cf. Fig. 5.9)")
    figs["solve_times"] = fig
    return figs


def run_dock(scenario, out_dir="results/dock", source: str = ""):
    """Run a dock study and write its results folder; returns the results document (a dict)."""
    from drake_coop.mpc.docking_metrics import docking_metrics, percentiles_ms
    from drake_coop.plants.quadrotor import THRUST, TILT, TORQUE, V_DOWN, V_HORIZONTAL
    from drake_coop.report import write_results

    meshcat, meshcat_note = None, ""
    if scenario.simulation.meshcat:
        try:
            from pydrake.geometry import Meshcat, MeshcatParams

            params = MeshcatParams()
            params.host = "localhost"
            meshcat = Meshcat(params)
        except RuntimeError as exc:                     # no free local port: run without recording
            meshcat_note = f"Meshcat unavailable: {exc}"
    sim = simulate_docking(scenario, meshcat)
    ctl, qp, sc = sim["controller"], sim["quadrotor"], scenario.simulation
    m = docking_metrics(sim["t"], sim["xq"], sim["xr"], sim["contact"], sim["dock_z"], qp.mass, qp.gravity,
                        dwell=sc.dwell, speed_tol=sc.speed_tol)
    docked_in_time = m["docked"] and m["time_to_dock_s"] <= sc.time_limit
    lo, hi = qp.input_bounds()
    u = sim["u"]
    violations = {"input_bounds": int(np.sum((u < lo - 1e-6) | (u > hi + 1e-6))),
                  "tilt_over_bound_samples": int(np.sum(np.degrees(np.abs(sim["xq"][:, TILT])).max(axis=1)
                                                        > scenario.lmpc.tilt_max_deg + 1e-6)),
                  "speed_over_bound_samples": int(np.sum(
                      (np.abs(sim["xq"][:, V_DOWN]) > ctl.lmpc.options.speed_z_max + 1e-6)
                      | (np.abs(sim["xq"][:, V_HORIZONTAL]).max(axis=1) > ctl.lmpc.options.speed_xy_max + 1e-6))),
                  "ground_contact": m["ground_contact"], "lmpc_failures": ctl.log["lmpc_failures"],
                  "nmpc_failures": ctl.log["nmpc_failures"], "max_soft_constraint_slack": ctl.log["slack_max"]}
    ut, low = sim["u_t"], u[:, THRUST] < 0.01 * qp.mass * qp.gravity
    free_fall = 0.0                                     # first stretch of zero thrust, if it starts at once
    start = int(np.argmax(low)) if low.any() else -1
    if start >= 0 and ut[start] <= 0.1:
        rest = np.nonzero(~low[start:])[0]
        free_fall = float(ut[start + rest[0]] - ut[start]) if rest.size else float(ut[-1] - ut[start])
    comparison = {"initial_free_fall_s": free_fall, "dissertation_free_fall_s": scenario.reference.free_fall_s,
                  "max_thrust_N": float(u[:, THRUST].max()),
                  "dissertation_max_thrust_N": scenario.reference.thrust_max_N,
                  "torque_min_Nm": u[:, TORQUE].min(axis=0), "torque_max_Nm": u[:, TORQUE].max(axis=0),
                  "max_descent_speed_mps": float(sim["xq"][:, V_DOWN].max()),
                  "switch_time_s": ctl.log["switch_time"],
                  "dissertation_switch_time_s": scenario.reference.transition_time_s if scenario.nmpc.enabled else None}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = out / "meshcat_recording.html" if meshcat is not None else None
    if rec is not None:
        atomic_write_text(rec, meshcat.StaticHtml())
    res = {"study": scenario.study, "scenario": scenario_to_dict(scenario), "scenario_source": source,
           "docked": bool(docked_in_time), **m,
           "lmpc_step_ms": percentiles_ms(ctl.log["lmpc_ms"]), "nmpc_step_ms": percentiles_ms(ctl.log["nmpc_ms"]),
           "solve_log": {k: ctl.log[k] for k in ("lmpc_t", "lmpc_ms", "lmpc_solve_ms", "lmpc_iterations", "nmpc_t",
                                                 "nmpc_ms", "nmpc_solve_ms")},
           "lmpc_solver_ms": percentiles_ms(ctl.log["lmpc_solve_ms"]),
           "nmpc_solver_ms": percentiles_ms(ctl.log["nmpc_solve_ms"]),
           "real_time_factor": sim["sim_time_s"] / sim["wall_s"], "simulated_time_s": sim["sim_time_s"],
           "wall_time_s": sim["wall_s"], "build_s": sim["build_s"], "switch_time_s": ctl.log["switch_time"],
           "motor_cut_time_s": ctl.log["landed_time"], "constraint_violations": violations,
           "nmpc_total_s": float(np.sum(ctl.log["nmpc_ms"]) / 1e3),
           "meshcat_recording": rec.name if rec is not None else None, "meshcat_note": meshcat_note,
           "reference": scenario_to_dict(scenario.reference), "dissertation_comparison": comparison,
           "trajectory": {"t": sim["t"], "xq": sim["xq"], "xr": sim["xr"], "u_t": sim["u_t"], "u": u}}
    summary = {"docked (physics)": res["docked"], "time to dock [s]": m["time_to_dock_s"],
               "final relative position error [m]": m["final_position_error_m"],
               "touchdown relative speed [m/s]": m["touchdown_relative_speed_mps"],
               "max tilt [deg]": m["max_tilt_deg"], "deepest deck penetration [m]": m["penetration_m"],
               "LMPC step median / p95 / max [ms]": [res["lmpc_step_ms"][k] for k in ("median", "p95", "max")],
               "NMPC step median / p95 / max [ms]": [res["nmpc_step_ms"][k] for k in ("median", "p95", "max")],
               "NMPC -> LMPC switch [s] (dissertation ~41 s, case 2)": ctl.log["switch_time"],
               "real-time factor": res["real_time_factor"], "constraint violations": violations}
    figures = docking_figures(sim, res, scenario)
    write_results(out, res, figures, summary, title=f"dock: {scenario.name}", description=scenario.description,
                  extra_files=[rec.name] if rec is not None else ())
    return res
