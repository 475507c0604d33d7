"""Scenario of the ``walk`` study: planner (6.4), the closed loop on the plant, the walking command.

``WalkScenario`` is what ``systems/aslb_walk.yaml`` holds; :func:`planner_settings`,
:func:`closed_loop_options` and :func:`gait_command` turn it into the library's option objects
(:class:`~drake_coop.biped.walking.WalkSettings`,
:class:`~drake_coop.systems.aslb_walk.ClosedLoopOptions`,
:class:`~drake_coop.biped.heading.GaitCommand`), which the walk and the walk-sweep studies share.

Gains. The closed loop is verified (``drake-coop walk sweep``) over the ranges of :data:`GAIN_RANGES`;
a scenario with a gain outside them is refused with the range in the message.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal, Optional

from drake_coop.scenario import require
from drake_coop.studies.registry import register_study

__all__ = ["WalkPlanner", "WalkPhysics", "WalkCommand", "WalkPush", "WalkScenario", "GAIN_RANGES", "KD_PER_KP",
           "kd_of", "planner_settings", "closed_loop_options", "gait_command"]

#: the working range of each closed-loop gain, as verified by the walk sweep (closed intervals);
#: ``kd_per_kp`` [s] is the joint PD's damping time kd / kp (kd = 0.025 kp by default): at mu = 0.5,
#: kp = 60 with kd = 1 (0.017 s) and kp = 30 with kd = 1.5 (0.05 s) slip and fall in the first steps
GAIN_RANGES = {"kp": (30.0, 60.0), "kd_per_kp": (0.02, 1.0 / 30.0), "attitude_gain": (0.5, 1.5),
               "yaw_gain": (0.5, 2.0)}
#: the damping time kd / kp when kd is not given [s]
KD_PER_KP = 0.025


def _in_range(name: str, value: float, unit: str) -> None:
    lo, hi = GAIN_RANGES[name]
    require(lo <= value <= hi, name, f"{value:g} is outside the working range [{lo:g}, {hi:g}] {unit} "
                                      f"(the range the closed loop is verified over by 'drake-coop walk sweep')")


@dataclass(frozen=True)
class WalkPlanner:
    """Planner settings (6.4); see :class:`drake_coop.biped.walking.WalkSettings`.

    ``lipm_discretization``: ``"exact"`` (ours) or the dissertation's ``"euler"`` (6.31);
    ``lipm_friction``: keep the planned contact points inside the friction pyramid (6.55) mapped
    into the LIPM (ours); ``recovery_min``: the shortest step after a push (ours, null: off);
    ``mu`` is the friction coefficient of the ground and the feet alike, and the force QP's.
    """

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
    n_future: Optional[int] = 5
    second_term: Literal["position", "velocity"] = "position"
    capture_margin: Optional[float] = 0.04
    attitude_tau: Optional[float] = 0.3
    lipm_discretization: Literal["euler", "exact"] = "exact"
    lipm_friction: bool = True
    recovery_min: Optional[int] = 2
    qp_backend: Literal["workspace", "drake"] = "workspace"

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
        require(self.recovery_min is None or 2 <= self.recovery_min <= self.n_min, "recovery_min",
                 f"must be null or in [2, n_min] (a swing needs 3 samples), got {self.recovery_min}")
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
class WalkPush:
    """A push on the base: ``impulse_N_s`` (F_I: x forward, y up, z right) over ``duration_s``,
    centred in the stance of step ``step`` (1-based)."""

    step: int
    impulse_N_s: tuple[float, float, float]
    duration_s: float = 0.1

    def __post_init__(self):
        require(self.step >= 1, "step", f"must be >= 1, got {self.step}")
        require(self.duration_s > 0, "duration_s", f"must be > 0, got {self.duration_s}")
        require(self.step <= 400, "step", f"must be <= 400, got {self.step}")
        require(self.duration_s <= 10.0, "duration_s", f"must be in (0, 10] s, got {self.duration_s}")
        require(all(abs(p) <= 1e3 for p in self.impulse_N_s), "impulse_N_s",
                f"each component must be within 1e3 N s, got {list(self.impulse_N_s)}")


@dataclass(frozen=True)
class WalkPhysics:
    """Walking on the MultibodyPlant (see :mod:`drake_coop.systems.aslb_walk`).

    The closed loop (reported as ``physics``): every phase planned from the measured state (the
    LIPM state from the measured CoM), the foothold and the force QP re-solved every dt; the
    actuated joints track the planned joint trajectories with SAP's implicit PD (``kp``, ``kd``;
    ``kd`` null: :data:`KD_PER_KP` times kp)
    and the force QP's torques as feed-forward; the stance target is rotated by ``attitude_gain``
    times the measured tilt and by the yaw servo (``yaw_gain`` ...) against the heading error; the
    swing target lies on the measured ground with ``swing_clearance``. ``steps``: phases walked on
    the plant (None: the planner's ``steps``). ``open_loop``: also play the planner's own gait
    back without feedback (``physics_open_loop``). Gains outside :data:`GAIN_RANGES` are refused.
    """

    enabled: bool = True
    time_step: float = 1e-3
    kp: float = 40.0
    kd: Optional[float] = None
    control_dt: float = 0.005
    attitude_gain: float = 1.0
    swing_clearance: float = 0.0
    touchdown_depth: float = 0.0
    replan_force: bool = True
    measured_com: bool = True
    heading_control: bool = True
    yaw_gain: float = 1.0
    yaw_rate_gain: float = 0.0
    yaw_integral_gain: float = 0.5
    yaw_servo_limit: float = 0.3
    foothold_replan: bool = True
    steer_on_feet: bool = False
    pushes: list[WalkPush] = field(default_factory=list)
    steps: Optional[int] = 24
    open_loop: bool = True
    meshcat: bool = True

    def __post_init__(self):
        require(self.time_step > 0, "time_step", f"must be > 0, got {self.time_step}")
        _in_range("kp", self.kp, "Nm/rad")
        if self.kd is not None:
            lo, hi = GAIN_RANGES["kd_per_kp"]
            require(lo * self.kp - 1e-9 <= self.kd <= hi * self.kp + 1e-9, "kd",
                     f"{self.kd:g} Nm s/rad is outside the working range [{lo:g}, {hi:.4g}] s x kp = "
                     f"[{lo * self.kp:.4g}, {hi * self.kp:.4g}] Nm s/rad at kp = {self.kp:g} (the range the closed "
                     f"loop is verified over by 'drake-coop walk sweep'; null: {KD_PER_KP:g} s x kp)")
        _in_range("attitude_gain", self.attitude_gain, "")
        _in_range("yaw_gain", self.yaw_gain, "")
        require(self.steps is None or self.steps >= 1, "steps", f"must be null or >= 1, got {self.steps}")
        require(self.control_dt > 0, "control_dt", f"must be > 0, got {self.control_dt}")
        require(self.swing_clearance >= 0 and self.touchdown_depth >= 0, "swing_clearance",
                 f"must be >= 0, got {self.swing_clearance}, {self.touchdown_depth}")
        require(self.yaw_rate_gain >= 0 and self.yaw_integral_gain >= 0, "yaw_rate_gain",
                 f"yaw_rate_gain and yaw_integral_gain must be >= 0, got {self.yaw_rate_gain}, {self.yaw_integral_gain}")
        require(self.yaw_servo_limit > 0, "yaw_servo_limit", f"must be > 0, got {self.yaw_servo_limit}")
        require(self.time_step <= 0.01, "time_step", f"must be in (0, 0.01] s, got {self.time_step}")
        require(self.control_dt <= 1.0, "control_dt", f"must be in (0, 1] s, got {self.control_dt}")
        require(self.steps is None or self.steps <= 400, "steps", f"must be null or <= 400, got {self.steps}")
        require(self.swing_clearance <= 0.5 and self.touchdown_depth <= 0.5, "swing_clearance",
                f"need swing_clearance and touchdown_depth <= 0.5 m, got {self.swing_clearance}, {self.touchdown_depth}")
        require(self.yaw_rate_gain <= 1e3 and self.yaw_integral_gain <= 1e3, "yaw_rate_gain",
                f"yaw_rate_gain and yaw_integral_gain must be <= 1e3, got {self.yaw_rate_gain}, {self.yaw_integral_gain}")
        require(self.yaw_servo_limit <= 3.2, "yaw_servo_limit", f"must be in (0, pi] rad, got {self.yaw_servo_limit}")


@dataclass(frozen=True)
class WalkCommand:
    """The walk the closed loop is commanded (:class:`drake_coop.biped.heading.GaitCommand`): the
    speed is the planner's ``u_ref[0]``; ``yaw_rate`` [rad/s] turns it into a circle of radius
    ``speed / yaw_rate``; ``steer_gain`` [rad/m] / ``steer_limit`` [rad] turn the cross-track error
    into a heading correction; ``lateral_gain`` [1/s] / ``lateral_limit`` [m/s] into a lateral
    velocity (0.5: lateral pushes of 0.6 N s every 10 steps at 0.1 m/s leave 1.7 mm/step of drift
    instead of 3.7 with 0, and 0.31 m of largest cross-track error instead of 0.48);
    ``speed_integral_gain`` / ``speed_integral_limit`` [m/s]: the integral speed correction;
    ``speed_ramp_s`` [s]: the commanded speed rises from rest over this time (0: full speed at once)."""

    yaw_rate: float = 0.0
    steer_gain: float = 0.5
    steer_limit: float = 0.05
    lateral_gain: float = 0.5
    lateral_limit: float = 0.05
    speed_integral_gain: float = 0.5
    speed_integral_limit: float = 0.1
    speed_ramp_s: float = 2.0

    def __post_init__(self):
        for name in ("steer_gain", "steer_limit", "lateral_gain", "lateral_limit", "speed_integral_gain",
                     "speed_integral_limit", "speed_ramp_s"):
            require(0 <= getattr(self, name) <= 1e3, name, f"must be in [0, 1e3], got {getattr(self, name)}")
        require(abs(self.yaw_rate) <= 10.0, "yaw_rate", f"must be within 10 rad/s, got {self.yaw_rate}")


@register_study("walk", runner="drake_coop.studies.walk.run:run_walk", default_file="aslb_walk.yaml",
                summary="ASLB online walking trajectory optimization (ch. 6) and closed-loop walking on the plant",
                command=("walk",))
@dataclass(frozen=True)
class WalkScenario:
    """The walk study: planner, physics, command and the dissertation's reference numbers."""

    study: Literal["walk"] = "walk"
    name: str = "aslb_walk"
    description: str = ("ASLB biped, contact LIPM / swing Bezier / cooperative force QPs (6.3) from the initial "
                        "state of 6.4 with u_B,ref = [0.1, 0, 0] m/s; planned gait and the closed loop walked on "
                        "MultibodyPlant.")
    planner: WalkPlanner = field(default_factory=WalkPlanner)
    physics: WalkPhysics = field(default_factory=WalkPhysics)
    command: WalkCommand = field(default_factory=WalkCommand)
    compare_other_horizon: bool = True
    reference_velocity_mps: float = 0.28

    def __post_init__(self):
        require(abs(self.reference_velocity_mps) <= 2.0, "reference_velocity_mps",
                f"must be within 2 m/s, got {self.reference_velocity_mps}")


def planner_settings(pl: WalkPlanner, **overrides):
    """The :class:`~drake_coop.biped.walking.WalkSettings` of a :class:`WalkPlanner` (fields of
    WalkPlanner may be overridden by keyword)."""
    from drake_coop.biped.force_qp import ForceWeights
    from drake_coop.biped.walking import WalkSettings

    pl = replace(pl, **overrides) if overrides else pl
    return WalkSettings(dt=pl.dt, n_n=pl.n_n, n_p=pl.n_p, q_s=pl.q_s, q_p=pl.q_p, q_0=pl.q_0, q_f=pl.q_f, q_t=pl.q_t,
                        q_u=pl.q_u, q_w=pl.q_w, u_ref=tuple(pl.u_ref), steps=pl.steps, n_min=pl.n_min, mu=pl.mu,
                        n_future=pl.n_future, second_term=pl.second_term, capture_margin=pl.capture_margin,
                        attitude_tau=pl.attitude_tau, lipm_discretization=pl.lipm_discretization,
                        lipm_friction=pl.lipm_friction, recovery_min=pl.recovery_min, qp_backend=pl.qp_backend,
                        weights=ForceWeights(q_u=pl.q_u, q_w=pl.q_w))


def kd_of(physics: WalkPhysics) -> float:
    """The PD's derivative gain of a :class:`WalkPhysics`: ``kd``, or :data:`KD_PER_KP` times ``kp``."""
    return KD_PER_KP * physics.kp if physics.kd is None else float(physics.kd)


def closed_loop_options(scenario: WalkScenario, pushes=None):
    """The :class:`~drake_coop.systems.aslb_walk.ClosedLoopOptions` of a walk scenario (friction: the
    planner's ``mu``); ``pushes`` (a list of WalkPush) replaces the scenario's."""
    from drake_coop.systems.aslb_walk import ClosedLoopOptions, Push

    ph = scenario.physics
    pushes = ph.pushes if pushes is None else pushes
    return ClosedLoopOptions(time_step=ph.time_step, kp=ph.kp, kd=kd_of(ph), friction=scenario.planner.mu,
                             control_dt=ph.control_dt, attitude_gain=ph.attitude_gain,
                             swing_clearance=ph.swing_clearance, touchdown_depth=ph.touchdown_depth,
                             replan_force=ph.replan_force, measured_com=ph.measured_com,
                             heading_control=ph.heading_control, yaw_gain=ph.yaw_gain, yaw_rate_gain=ph.yaw_rate_gain,
                             yaw_integral_gain=ph.yaw_integral_gain, yaw_servo_limit=ph.yaw_servo_limit,
                             foothold_replan=ph.foothold_replan, steer_on_feet=ph.steer_on_feet,
                             pushes=tuple(Push(p.step, tuple(p.impulse_N_s), p.duration_s) for p in pushes))


def gait_command(scenario: WalkScenario):
    """The :class:`~drake_coop.biped.heading.GaitCommand` of a walk scenario (speed: ``u_ref[0]``)."""
    from drake_coop.biped.heading import GaitCommand

    c = scenario.command
    return GaitCommand(speed=float(scenario.planner.u_ref[0]), yaw_rate=c.yaw_rate, steer_gain=c.steer_gain,
                       steer_limit=c.steer_limit, lateral_gain=c.lateral_gain, lateral_limit=c.lateral_limit,
                       speed_integral_gain=c.speed_integral_gain,
                       speed_integral_limit=c.speed_integral_limit, speed_ramp_s=c.speed_ramp_s)
