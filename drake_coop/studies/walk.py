"""The ``walk`` study: ASLB graph-theoretic online walking (dissertation 6.4) and its physics playback.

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
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from drake_coop.scenario import require, scenario_to_dict
from drake_coop.studies.registry import register_study

__all__ = ["WalkPlanner", "WalkPhysics", "WalkScenario", "run_walk", "summarize"]


@dataclass(frozen=True)
class WalkPlanner:
    """Planner settings (6.4); see :class:`drake_coop.biped.walking.WalkSettings`."""

    dt: float = 0.05
    n_n: int = 20
    n_p: int = 4
    q_s: float = 5.0
    q_p: float = 2.0
    q_0: float = 12.5
    q_f: float = 12.5
    q_t: float = 30.0
    q_u: float = 100.0
    q_w: float = 5.0
    u_ref: tuple[float, float, float] = (0.1, 0.0, 0.0)
    steps: int = 12
    n_min: int = 5
    mu: float = 0.7
    n_future: Optional[int] = 6
    second_term: Literal["position", "velocity"] = "position"
    capture_margin: Optional[float] = 0.04
    attitude_tau: Optional[float] = 0.3

    def __post_init__(self):
        require(self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        require(self.n_n >= 2 and self.n_p >= 2, "n_n", f"n_n and n_p must be >= 2, got {self.n_n}, {self.n_p}")
        require(1 <= self.n_min <= self.n_n, "n_min", f"must be in [1, n_n], got {self.n_min}")
        require(self.steps >= 1, "steps", f"must be >= 1, got {self.steps}")
        require(self.mu > 0, "mu", f"must be > 0, got {self.mu}")
        require(self.n_future is None or self.n_future >= 2, "n_future", f"must be null or >= 2, got {self.n_future}")
        require(self.capture_margin is None or self.capture_margin >= 0, "capture_margin",
                 f"must be null or >= 0, got {self.capture_margin}")
        require(self.attitude_tau is None or self.attitude_tau > 0, "attitude_tau",
                 f"must be null or > 0, got {self.attitude_tau}")
        # upper bounds: sizes that set the run time, weights and the commanded velocity
        require(self.dt <= 1.0, "dt", f"must be <= 1 s, got {self.dt}")
        require(self.n_n <= 200 and self.n_p <= 200, "n_n", f"n_n and n_p must be <= 200, got {self.n_n}, {self.n_p}")
        require(self.steps <= 200, "steps", f"must be <= 200 steps, got {self.steps}")
        require(self.n_future is None or self.n_future <= 200, "n_future", f"must be null or <= 200, got {self.n_future}")
        require(self.mu <= 10, "mu", f"must be in (0, 10], got {self.mu}")
        require(self.capture_margin is None or self.capture_margin <= 1, "capture_margin",
                f"must be null or <= 1 m, got {self.capture_margin}")
        require(self.attitude_tau is None or self.attitude_tau <= 100, "attitude_tau",
                f"must be null or <= 100 s, got {self.attitude_tau}")
        for name in ("q_s", "q_p", "q_0", "q_f", "q_t", "q_u", "q_w"):
            q = getattr(self, name)
            require(0 <= q <= 1e8, name, f"a cost weight must be in [0, 1e8], got {q}")
        require(all(abs(u) <= 2.0 for u in self.u_ref), "u_ref", f"commanded velocities must be within 2 m/s, got "
                f"{list(self.u_ref)}")


@dataclass(frozen=True)
class WalkPhysics:
    """Walking on the MultibodyPlant (see :mod:`drake_coop.systems.aslb_walk`).

    The closed loop (reported as ``physics``): the planner replans every phase from the measured
    state and re-solves the force QP every dt from it (``replan_force``); the actuated joints track
    the planned joint trajectories with SAP's implicit PD (``kp``, ``kd``) and the force QP's
    torques as feed-forward, with the stance target rotated by ``attitude_gain`` times the measured
    tilt and the swing target put on the measured ground with ``swing_clearance``.
    ``steps``: phases walked on the plant (None: the planner's ``steps``; more show whether the gait
    keeps going after its start-up transient). ``open_loop``: also play the planner's own gait back without feedback (``physics_open_loop``,
    the playback the planner alone gives).
    """

    enabled: bool = True
    time_step: float = 1e-3
    kp: float = 40.0
    kd: float = 1.0
    control_dt: float = 0.005
    attitude_gain: float = 1.0
    swing_clearance: float = 0.0
    touchdown_depth: float = 0.0
    replan_force: bool = True
    steps: Optional[int] = 40
    open_loop: bool = True
    meshcat: bool = True

    def __post_init__(self):
        require(self.time_step > 0, "time_step", f"must be > 0, got {self.time_step}")
        require(self.kp >= 0 and self.kd >= 0, "kp", f"gains must be >= 0, got {self.kp}, {self.kd}")
        require(self.steps is None or self.steps >= 1, "steps", f"must be null or >= 1, got {self.steps}")
        require(self.control_dt > 0, "control_dt", f"must be > 0, got {self.control_dt}")
        require(self.swing_clearance >= 0 and self.touchdown_depth >= 0, "swing_clearance",
                 f"must be >= 0, got {self.swing_clearance}, {self.touchdown_depth}")
        require(self.time_step <= 0.01, "time_step", f"must be in (0, 0.01] s, got {self.time_step}")
        require(self.control_dt <= 1.0, "control_dt", f"must be in (0, 1] s, got {self.control_dt}")
        require(self.kp <= 1e6 and self.kd <= 1e6, "kp", f"gains must be <= 1e6, got {self.kp}, {self.kd}")
        require(self.steps is None or self.steps <= 400, "steps", f"must be null or <= 400, got {self.steps}")
        require(abs(self.attitude_gain) <= 1e3, "attitude_gain", f"must be within 1e3, got {self.attitude_gain}")
        require(self.swing_clearance <= 0.5 and self.touchdown_depth <= 0.5, "swing_clearance",
                f"need swing_clearance and touchdown_depth <= 0.5 m, got {self.swing_clearance}, {self.touchdown_depth}")


@register_study("walk", runner="drake_coop.studies.walk:run_walk", default_file="aslb_walk.yaml",
                summary="ASLB online walking trajectory optimization (ch. 6) and physics playback",
                command=("walk",))
@dataclass(frozen=True)
class WalkScenario:
    """The walk study: planner, physics playback and the dissertation's reference numbers."""

    study: Literal["walk"] = "walk"
    name: str = "aslb_walk"
    description: str = ("ASLB biped, contact LIPM / swing Bezier / cooperative force QPs (6.3) from the initial "
                        "state of 6.4 with u_B,ref = [0.1, 0, 0] m/s; planned gait played back on MultibodyPlant.")
    planner: WalkPlanner = field(default_factory=WalkPlanner)
    physics: WalkPhysics = field(default_factory=WalkPhysics)
    compare_other_horizon: bool = True
    reference_velocity_mps: float = 0.28

    def __post_init__(self):
        require(abs(self.reference_velocity_mps) <= 2.0, "reference_velocity_mps",
                f"must be within 2 m/s, got {self.reference_velocity_mps}")


def _settings(pl: WalkPlanner):
    from drake_coop.biped.force_qp import ForceWeights
    from drake_coop.biped.walking import WalkSettings

    return WalkSettings(dt=pl.dt, n_n=pl.n_n, n_p=pl.n_p, q_s=pl.q_s, q_p=pl.q_p, q_0=pl.q_0, q_f=pl.q_f, q_t=pl.q_t,
                        q_u=pl.q_u, q_w=pl.q_w, u_ref=tuple(pl.u_ref), steps=pl.steps, n_min=pl.n_min, mu=pl.mu,
                        n_future=pl.n_future, second_term=pl.second_term, capture_margin=pl.capture_margin,
                        attitude_tau=pl.attitude_tau,
                        weights=ForceWeights(q_u=pl.q_u, q_w=pl.q_w))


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


def _figures(log, phys):
    from drake_coop.report import new_figure

    figs = {}
    fig = new_figure(9, 4)
    for i, ph in enumerate(log.phases[:2]):
        ax = fig.add_subplot(1, 2, i + 1)
        c = ph["contact_plan"]
        ax.plot(c[0][:, 0], c[0][:, 1], "b.-", label=f"contact ({ph['contact']}), N1 = {ph['n1']}")
        for p in c[1:]:
            ax.plot(p[:, 0], p[:, 1], "b:", lw=0.8)
        ax.plot(ph["swing"][:, 0], ph["swing"][:, 2], "r.--", label="swing (Bezier)")
        ax.plot([0], [0], "ko", mfc="none", ms=10, label="CoM")
        ax.set_xlabel("x rel. CoM [m]"), ax.set_ylabel("z rel. CoM [m]"), ax.set_title(f"step {ph['step']} (Figs. 6.10/6.12)")
        ax.legend(fontsize=7), ax.grid(alpha=0.3)
    figs["contact_swing_steps"] = fig
    fig = new_figure(9, 4)
    for i, ph in enumerate(log.phases[:2]):
        ax = fig.add_subplot(1, 2, i + 1)
        for j, (nm, col) in enumerate(zip("xyz", ("C0", "C1", "C2"))):
            ax.plot(ph["F0"][:, j], "--", color=col, label=f"0F_{nm}")
            ax.plot(ph["F"][:, j], "-", color=col, label=f"optF_{nm}")
        ax.set_xlabel("k"), ax.set_ylabel("F_C in F_B [N]"), ax.set_title(f"step {ph['step']} (Figs. 6.11/6.13)")
        ax.legend(fontsize=7, ncol=2), ax.grid(alpha=0.3)
    figs["contact_forces"] = fig
    fig = new_figure(6.4, 4)
    ax = fig.add_subplot(111)
    u = np.array(log.u_B)
    ax.plot(log.t, u[:, 0], label="u_B,x"), ax.plot(log.t, u[:, 2], label="u_B,z"), ax.plot(log.t, u[:, 1], label="u_B,y")
    ax.axhline(0.1, color="k", ls=":", label="command")
    ax.set_xlabel("t [s]"), ax.set_ylabel("body velocity [m/s]"), ax.set_title("u_B (Fig. 6.14)"), ax.legend(), ax.grid(alpha=0.3)
    figs["u_B"] = fig
    fig = new_figure(6.4, 4)
    ax = fig.add_subplot(111)
    r = np.array(log.r_B)
    ax.plot(r[:, 0], r[:, 2], "k-", label="planned r_B")
    for leg, col in (("R", "b"), ("L", "r")):
        f = np.array([rb + R @ fb[leg] for rb, R, fb in zip(log.r_B, log.R_IB, log.feet_B)])
        ax.plot(f[:, 0], f[:, 2], ".", color=col, ms=3, label=f"foot {leg}")
    if phys is not None and len(phys["base_position_I"]):
        ax.plot(phys["base_position_I"][:, 0], phys["base_position_I"][:, 2], "g-", label="physics r_B")
    ax.set_xlabel("x_I [m]"), ax.set_ylabel("z_I [m]"), ax.set_title("r_B in F_I (Fig. 6.15)"), ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["r_B_inertial"] = fig
    if phys is not None and len(phys.get("t", ())):
        fig = new_figure(9, 4)
        ax = fig.add_subplot(1, 2, 1)
        ax.plot(phys["t"], phys["base_position_I"][:, 1], "k-", label="base height [m]")
        ax2 = ax.twinx()
        ax2.plot(phys["t"], phys["tilt_deg"], "m-", lw=0.8, label="tilt [deg]")
        ax.set_xlabel("t [s]"), ax.set_ylabel("base height [m]"), ax2.set_ylabel("tilt [deg]")
        ax.set_title("physics: base height and tilt"), ax.grid(alpha=0.3)
        ax = fig.add_subplot(1, 2, 2)
        for leg, col in (("R", "b"), ("L", "r")):
            ax.plot(phys["t"], phys["normal_force_N"][leg], color=col, lw=0.8, label=f"foot {leg}")
        ax.set_xlabel("t [s]"), ax.set_ylabel("normal force [N]"), ax.set_title("physics: contact forces")
        ax.legend(fontsize=8), ax.grid(alpha=0.3)
        figs["physics_closed_loop"] = fig
    return figs


def run_walk(scenario: WalkScenario | None = None, out_dir="results/walk", source: str = ""):
    """Run the walk study and write its results folder; returns the results document."""
    from drake_coop.biped.walking import walk
    from drake_coop.report import write_results

    scenario = WalkScenario() if scenario is None else scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log = walk(_settings(scenario.planner))
    plan_s = time.perf_counter() - t0
    main = summarize(log, scenario.planner.u_ref)
    variants = {}
    if scenario.compare_other_horizon:
        other = None if scenario.planner.n_future is not None else 6
        # the dissertation's horizon is run with its velocity-level planner (no capture margin, no
        # attitude feedback: with 1 s future phases the capture margin leaves no feasible plan)
        extra = {} if other is not None else dict(capture_margin=None, attitude_tau=None)
        alt = walk(_settings(replace(scenario.planner, n_future=other, **extra)))
        variants[f"n_future={other if other is not None else 'N_n (dissertation)'}"] = summarize(alt, scenario.planner.u_ref)
    phys, physics, open_loop = None, {"steps_walked": 0, "fell": None, "mean_forward_velocity_mps": None,
                                      "max_loop_closure_error_m": None, "enabled": scenario.physics.enabled}, None
    if scenario.physics.enabled and log.joint_rates:
        from drake_coop.systems.aslb import play_back
        from drake_coop.systems.aslb_walk import ClosedLoopOptions, walk_on_plant

        ph = scenario.physics
        opts = ClosedLoopOptions(time_step=ph.time_step, kp=ph.kp, kd=ph.kd, friction=scenario.planner.mu,
                                 control_dt=ph.control_dt, attitude_gain=ph.attitude_gain,
                                 swing_clearance=ph.swing_clearance, touchdown_depth=ph.touchdown_depth,
                                 replan_force=ph.replan_force)
        n_phys = scenario.planner.steps if ph.steps is None else ph.steps
        phys = walk_on_plant(_settings(replace(scenario.planner, steps=n_phys)), opts,
                             meshcat_html=(out / "meshcat_walk.html") if ph.meshcat else None)
        physics = {"enabled": True, "mode": "closed loop (replanning from the measured state)",
                   **{k: v for k, v in phys.items() if k not in ("t", "base_position_I", "tilt_deg", "normal_force_N",
                                                                  "loop_closure_error_m")},
                   "t": phys["t"], "base_position_I": phys["base_position_I"],
                   "meshcat_html": "meshcat_walk.html" if ph.meshcat else None}
        if ph.open_loop:
            ends = [p["t0"] + p["n1"] * scenario.planner.dt for p in log.phases]
            t1 = time.perf_counter()
            ol = play_back(log.t, log.joints, log.joint_rates, log.torques, time_step=ph.time_step, kp=ph.kp, kd=ph.kd,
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
        summary.update({"physics lateral drift [m/step]": phys.get("lateral_drift_m_per_step"),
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
    write_results(out, res, _figures(log, phys), summary, title=f"walk: {scenario.name}", description=scenario.description)
    return res
