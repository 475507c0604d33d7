"""Closed-loop walking of ASLB on the MultibodyPlant: the 6.4 planner fed with the measured state.

The dissertation's walking loop (6.4) replans from its own prediction; its 6.6 names running it on a
physics simulator as future work. Here the planner of :mod:`drake_coop.biped.walking` runs against
the ASLB MultibodyPlant (ground contact, 5R loops closed by constraints under SAP):

- **Outer loop** (every step, :class:`~drake_coop.biped.heading.HeadingTracker`): the commanded
  speed and turning rate become the heading reference and the planner's body-frame velocity
  reference (the path's direction, a lateral correction against the cross-track error, an integral
  correction of the speed), from the measured CoM and yaw.
- **Phase level** (every step): :meth:`PhasePlanner.plan` from the measured state. The contact QP's
  LIPM state is the stance foot relative to the *measured* centre of mass and the CoM velocity, in
  the yaw-aligned level frame (``measured_com``; the dissertation's CoM is fixed in F_B at the
  initial posture, whose legs are rolled 16 deg: 3 mm off in z, enough for a 0.06 m/s sideways
  drift).
- **Force level** (every dt = 0.05 s): :meth:`PhasePlanner.replan_force` re-solves the cooperative
  force QP over the rest of the phase from the measured base velocity, joint rates and attitude,
  with the heading in its yaw term; its torques for the next interval are the feed-forward.
- **Joint level** (every ``control_dt``, SAP's implicit PD at every time step): the actuated joints
  track the planned joint trajectories, obtained by inverse kinematics of the planned feet with
  corrections (ours). The swing foot's target is moved from the body frame into the level frame
  and onto the measured ground height; ``touchdown_depth`` and ``swing_clearance`` (off by default)
  lower its end or lift it. The stance foot's target is rotated by the measured tilt times
  ``attitude_gain`` (a body-attitude servo through the stance leg, Raibert's torso servo in task
  space) and, about the body y axis, by ``yaw_gain`` times the heading error (plus
  ``yaw_rate_gain`` times the yaw-rate error): with the point foot pinned, this shifts the body
  fore and aft over the foot, and that horizontal contact force at the foot's lateral lever arm is
  the yaw moment about the CoM (the same sign on both legs, since lever arm and shift both flip).

Pushes (:class:`Push`) are horizontal forces on the base at its origin, centred in the stance of
a given step. A fall ends the run: base height below half the initial one or the body y axis more
than 45 deg from vertical.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError

from drake_coop.biped.rotations import matrix_to_rotvec, rotvec_to_matrix
from drake_coop.plants.aslb import LEGS, AslbParameters
from drake_coop.systems.aslb import (base_push, com_in_base, joint_index, level_frame, make_aslb_plant, measure_state,
                                     set_aslb_state)

__all__ = ["ClosedLoopOptions", "Push", "walk_on_plant", "measure_state", "level_frame"]

_ACT = ("shoulder", "hip1", "hip3")
_OTHER = {"R": "L", "L": "R"}


@dataclass(frozen=True)
class Push:
    """A push on the base: ``impulse_N_s`` (F_I: x forward, y up, z right) spread evenly over
    ``duration_s``, centred in the middle of the stance of phase ``step`` (1-based)."""

    step: int
    impulse_N_s: tuple
    duration_s: float = 0.1

    def __post_init__(self):
        if self.step < 1 or len(self.impulse_N_s) != 3 or not self.duration_s > 0:
            raise DimensionError(f"Push: need step >= 1, a 3-vector impulse and duration > 0, got {self}")


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Settings of the closed loop on the plant (see the module docstring).

    ``kp``, ``kd``: implicit PD gains of the actuated joints [Nm/rad, Nm s/rad]; ``friction``: the
    ground's and the feet's Coulomb coefficient (the force QP's pyramid uses the planner's ``mu``);
    ``control_dt``: period of the joint targets [s]; ``attitude_gain``: fraction of the measured
    tilt the stance target undoes (0: no attitude servo); ``touchdown_depth``: the swing target's
    end below the ground [m], reached as s^4 over the swing (s in [0, 1]); ``swing_clearance``: a
    lift of ``4 s (1 - s)`` times this [m] added to the swing target; ``replan_force``: re-solve
    the force QP every dt from the measured state (False: the phase plan's torques);
    ``replan_phase``: plan each phase from the measured state (False: from the planner's own
    prediction, the open-loop gait); ``feedforward``: apply the force QP's torques;
    ``measured_com``: the LIPM state from the measured CoM (False: the CoM fixed in F_B);
    ``heading_control``: the outer loop, the yaw servo and the force QP's heading term (False: the
    planner's fixed ``u_ref``, no heading feedback); ``yaw_gain``, ``yaw_rate_gain`` [s],
    ``yaw_integral_gain`` [1/s]: the yaw servo (rotation of the stance target per rad of heading
    error ``e + yaw_rate_gain e_dot + yaw_integral_gain int e``); ``yaw_servo_limit`` [rad]: its
    largest rotation (the integral is clamped to it); ``foothold_replan``: re-solve the contact QP every dt from the measured state
    with the rest of the phase fixed and move the swing target's end to the new foothold (needs
    ``measured_com``); ``steer_on_feet``: the path is steered on the midpoint of the feet at each
    touchdown instead of the CoM, which sways 2-3 cm about the walking line every step (off by
    default: over 100 steps at mu = 0.5 it lowers the largest heading error by only 0.1-0.6 deg,
    and a 1.5 N s lateral push at step 3 then ends in a fall at step 5); ``anchor_path``: the reference
    path is moved sideways onto the feet's midpoint at the first touchdown (the start of phase 2),
    the centre line the gait has set up, instead of staying where the initial posture put it (its
    CoM is 6.6 cm inside the first stance foot and 23.5 cm from the other: the line the first step
    walks to lies 2-6 cm from both the CoM and the feet's midpoint, depending on the speed, and the
    path steering would otherwise hold the heading up to ``steer_limit`` off for tens of steps);
    ``pushes``: :class:`Push` events.
    """

    time_step: float = 1e-3
    kp: float = 40.0
    kd: float = 1.0
    friction: float = 0.7
    control_dt: float = 0.005
    attitude_gain: float = 1.0
    touchdown_depth: float = 0.0
    swing_clearance: float = 0.0
    replan_force: bool = True
    replan_phase: bool = True
    feedforward: bool = True
    measured_com: bool = True
    heading_control: bool = True
    yaw_gain: float = 1.0
    yaw_rate_gain: float = 0.0
    yaw_integral_gain: float = 0.5
    yaw_servo_limit: float = 0.3
    foothold_replan: bool = True
    steer_on_feet: bool = False
    anchor_path: bool = True
    pushes: tuple = ()

    def __post_init__(self):
        for name in ("time_step", "control_dt", "friction"):
            if not getattr(self, name) > 0:
                raise DimensionError(f"ClosedLoopOptions.{name}: must be > 0, got {getattr(self, name)}")
        if self.kp < 0 or self.kd < 0:
            raise DimensionError(f"ClosedLoopOptions: gains must be >= 0, got kp={self.kp}, kd={self.kd}")
        if any(not isinstance(pu, Push) for pu in self.pushes):
            raise DimensionError("ClosedLoopOptions.pushes: expected a tuple of Push")


_rot = rotvec_to_matrix
_rotvec = matrix_to_rotvec


def _bezier(ctrl, s: float) -> np.ndarray:
    """Point of a Bezier curve with control points ``ctrl`` (n_b, 3) at s in [0, 1]."""
    from math import comb

    d = len(ctrl) - 1
    return np.array([comb(d, j) * s ** j * (1 - s) ** (d - j) for j in range(d + 1)]) @ ctrl


class _Sim:
    """The plant, its context and ports, and the command of the actuated joints."""

    def __init__(self, o: ClosedLoopOptions, p: AslbParameters, meshcat_html):
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        self.plant, scene = make_aslb_plant(o.time_step, p, ground=True, close_loops=True, builder=builder,
                                            friction=o.friction, kp=o.kp, kd=o.kd)
        plant = self.plant
        act = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
        self.act_idx = [(n.rsplit("_", 1)[1], _ACT.index(n.rsplit("_", 1)[0])) for n in act]
        self.meshcat = self.vis = None
        if meshcat_html is not None:
            from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer

            self.meshcat = Meshcat(MeshcatParams(host="localhost"))
            self.vis = MeshcatVisualizer.AddToBuilder(builder, scene, self.meshcat)
        self.sim = Simulator(builder.Build())
        self.pc = plant.GetMyMutableContextFromRoot(self.sim.get_mutable_context())
        self.xd_port = plant.get_desired_state_input_port(plant.GetModelInstanceByName("aslb"))
        self.u_port = plant.get_actuation_input_port()
        self.cr_port = plant.get_contact_results_output_port()
        self.f_port = plant.get_applied_spatial_force_input_port()
        self.feedforward = o.feedforward
        self.index = joint_index(plant)
        self.push(np.zeros(3))

    def measure(self) -> dict:
        return measure_state(self.plant, self.pc, self.index)

    def command(self, th_des, rate_des, tau):
        ai = self.act_idx
        self.xd_port.FixValue(self.pc, np.r_[[th_des[leg][i] for leg, i in ai], [rate_des[leg][i] for leg, i in ai]])
        self.u_port.FixValue(self.pc, np.array([tau[leg][i] for leg, i in ai]) if self.feedforward else np.zeros(len(ai)))

    def push(self, force_I):
        self.f_port.FixValue(self.pc, base_push(self.plant, force_I))

    def com_I(self, m) -> np.ndarray:
        return m["r_B"] + m["R_IB"] @ com_in_base(self.plant, self.pc, m)[0]


def _timing_stats(timings) -> dict:
    """Median and p95 of the QP solves' wall and CPU times [ms], the workspaces' set-ups apart."""
    steady = [t for t in timings if t.setup_ms == 0]
    if not steady:
        return {"n": 0}
    w, c = np.array([t.wall_ms for t in steady]), np.array([t.cpu_ms for t in steady])
    return {"n": len(steady), "wall_median": float(np.median(w)), "wall_p95": float(np.percentile(w, 95)),
            "cpu_median": float(np.median(c)), "cpu_p95": float(np.percentile(c, 95)),
            "setups": len(timings) - len(steady)}


def walk_on_plant(settings=None, options: ClosedLoopOptions | None = None, params: AslbParameters | None = None,
                  meshcat_html=None, sample_dt: float = 0.01, command=None) -> dict:
    """Walk ASLB on the MultibodyPlant with the planner in the loop (module docstring).

    Parameters
    ----------
    settings : WalkSettings, optional
        The planner's settings; ``settings.steps`` phases are walked.
    options : ClosedLoopOptions, optional
    meshcat_html : path, optional
        Write a Meshcat recording (self-contained HTML; Meshcat bound to localhost).
    sample_dt : float
        Period of the logged samples [s].
    command : GaitCommand, optional
        Speed and turning rate (default: ``settings.u_ref[0]`` straight ahead).

    Returns
    -------
    dict
        ``fell``, ``fall_time``, ``steps_walked`` (phases completed before a fall), ``steps_planned``,
        ``metrics`` (:class:`~drake_coop.biped.gait_metrics.GaitMetrics`), ``mean_forward_velocity_mps``
        and ``forward_velocity_second_half_mps`` (base displacement along the reference heading, F_I x
        for a straight walk), ``max_loop_closure_error_m``, the logged samples (``t``,
        ``base_position_I``, ``tilt_deg``, ``yaw_rad``, ``psi_ref_rad``, ``normal_force_N``) and
        the diagnostics of :func:`drake_coop.systems.aslb_walk_log.diagnostics`; ``path_anchor_m``:
        the sideways shift of the path at the first touchdown (None without ``anchor_path``).
    """
    from drake_coop.biped.heading import GaitCommand, HeadingTracker, wrap_angle
    from drake_coop.biped.kinematics import KinematicsError
    from drake_coop.biped.walking import PhasePlanner, WalkSettings
    from drake_coop.errors import InfeasibleError
    from drake_coop.systems.aslb_walk_log import WalkRecorder

    s = WalkSettings() if settings is None else settings
    o = ClosedLoopOptions() if options is None else options
    p = AslbParameters() if params is None else params
    cmd = GaitCommand(speed=float(s.u_ref[0])) if command is None else command
    t_wall = time.perf_counter()
    planner = PhasePlanner(s)
    dyn, com, ground_y = planner.dyn, planner.com, planner.ground_y
    S = _Sim(o, p, meshcat_html)
    plant, pc = S.plant, S.pc
    h0 = -ground_y + p.foot_radius
    set_aslb_state(plant, pc, base_position_I=[0.0, h0, 0.0], joints={leg: dyn.legs[leg].full(planner.th0[leg]) for leg in LEGS})
    S.command({leg: planner.th0[leg] for leg in LEGS}, {leg: np.zeros(3) for leg in LEGS}, {leg: np.zeros(3) for leg in LEGS})
    m = S.measure()
    feet0 = [m["r_B"] + m["R_IB"] @ dyn.legs[leg].fk(m["th"][leg]) for leg in LEGS]
    # the path starts at the CoM (its z on the feet's midline when steering on the feet)
    start = S.com_I(m)[[0, 2]] if not o.steer_on_feet else np.array([S.com_I(m)[0], 0.5 * (feet0[0][2] + feet0[1][2])])
    tracker = HeadingTracker(cmd, start, level_frame(m["R_IB"])[0])
    if S.vis is not None:
        S.vis.StartRecording()
    rec = WalkRecorder(plant, pc, S.cr_port, tracker, sample_dt, S.index)
    stats = {"force_replans": 0, "force_failures": 0, "plan_ms": [], "force_ms": [], "phases": [],
             "foothold_ms": [], "foothold_failures": 0, "yaw_servo_saturated": 0, "yaw_servo_steps": 0}
    yaw_int = 0.0
    # the open-loop gait: the planner's own prediction (replan_phase=False)
    pred = {"th": {leg: planner.th0[leg].copy() for leg in LEGS}, "v": np.zeros(3), "w": np.zeros(3),
            "r": np.zeros(3), "R": np.eye(3)}
    contact, t, fell, stopped = "R", 0.0, False, ""
    n_ctrl = max(1, int(round(s.dt / o.control_dt)))
    completed = 0
    for step in range(s.steps):
        m = S.measure()
        yaw, R_tilt = level_frame(m["R_IB"])
        t0 = time.perf_counter()
        ref, heading = None, None
        try:
            if o.replan_phase:
                rc = dyn.legs[contact].fk(m["th"][contact])
                com_B, vcom_B = com_in_base(plant, pc, m) if o.measured_com else (com, m["v_B"])
                d, v = R_tilt @ (rc - com_B), R_tilt @ vcom_B
                if o.heading_control:
                    feet = [m["r_B"] + m["R_IB"] @ dyn.legs[leg].fk(m["th"][leg]) for leg in LEGS]
                    line = 0.5 * (feet[0] + feet[1])           # both feet are down at a phase start
                    if step == 1 and o.anchor_path:
                        stats["path_anchor_m"] = tracker.anchor(t, line[[0, 2]])
                    ref = tracker.update(t, (m["r_B"] + m["R_IB"] @ com_B)[[0, 2]], yaw,
                                         line[[0, 2]] if o.steer_on_feet else None)
                    heading = (ref.psi_ref, ref.psi_dot_ref)
                plan = planner.plan(contact, m["th"], m["v_B"], m["w_B"], m["r_B"], m["R_IB"],
                                    lipm_state=[d[0], d[2], -v[0], -v[2]], com=com_B,
                                    u_ref=None if ref is None else ref.u_body, heading=heading)
            else:
                plan = planner.plan(contact, pred["th"], pred["v"], pred["w"], pred["r"], pred["R"])
        except (InfeasibleError, KinematicsError) as exc:
            stopped = f"phase {step + 1}: {exc}"
            break
        stats["plan_ms"].append(1e3 * (time.perf_counter() - t0))
        x0 = np.r_[d[0], d[2], -v[0], -v[2]] if o.replan_phase else None
        stats["phases"].append({"t0": t, "contact": contact, "n1": plan.n1, "yaw": yaw, "lipm_state": x0,
                                "lipm_predicted_end": None if x0 is None else planner.cqp.powers[plan.n1] @ x0,
                                "foothold": plan.cplan.next_foothold.copy(),
                                "u_ref": None if ref is None else ref.u_body.copy(),
                                "cross_track_m": None if ref is None else ref.cross_track_m,
                                "speed_correction_mps": None if ref is None else ref.speed_correction_mps})
        fplan, swing = plan.fplan, plan.swing
        ctrl = plan.splan.control_points + plan.com    # swing Bezier in F_B
        t_push = [(t + 0.5 * plan.n1 * s.dt - 0.5 * pu.duration_s, pu) for pu in o.pushes if pu.step == step + 1]
        for k in range(plan.n1):
            m = S.measure()
            tau = {contact: fplan.tau_C[k], swing: fplan.tau_S[k]}
            rates = {contact: fplan.x_C[k, 6:9], swing: fplan.x_S[k, 6:9]}
            if o.foothold_replan and o.replan_phase and k > 0:
                com_B, vcom_B = com_in_base(plant, pc, m) if o.measured_com else (com, m["v_B"])
                _, R_tilt = level_frame(m["R_IB"])
                d, v = R_tilt @ (dyn.legs[contact].fk(m["th"][contact]) - com_B), R_tilt @ vcom_B
                t0 = time.perf_counter()
                try:
                    fh = planner.replan_foothold(plan, k, [d[0], d[2], -v[0], -v[2]])
                    ctrl[-1] = [fh[0] + com_B[0], ctrl[-1][1], fh[1] + com_B[2]]
                except InfeasibleError:
                    stats["foothold_failures"] += 1
                stats["foothold_ms"].append(1e3 * (time.perf_counter() - t0))
            if o.replan_force and k > 0:
                t0 = time.perf_counter()
                try:
                    fk = planner.replan_force(plan, k, m["th"], m["th_dot"], m["v_B"], m["w_B"], m["r_B"], m["R_IB"])
                    stats["force_replans"] += 1
                    tau = {contact: fk.tau_C[0], swing: fk.tau_S[0]}
                    rates = {contact: fk.x_C[0, 6:9], swing: fk.x_S[0, 6:9]}
                except InfeasibleError:
                    stats["force_failures"] += 1
                stats["force_ms"].append(1e3 * (time.perf_counter() - t0))
            # open-loop prediction (used when replan_phase is False)
            pred["th"][contact] = pred["th"][contact] + s.dt * fplan.x_C[k, 6:9]
            pred["th"][swing] = pred["th"][swing] + s.dt * fplan.x_S[k, 6:9]
            pred["r"] = pred["r"] + s.dt * pred["R"] @ fplan.x_B[k, 0:3]
            pred["R"] = pred["R"] @ _rot(fplan.x_B[k, 3:6] * s.dt)
            pred["v"], pred["w"] = fplan.x_B[k + 1, 0:3].copy(), fplan.x_B[k + 1, 3:6].copy()
            for j in range(n_ctrl):
                sk = k + (j + 1) / n_ctrl                          # target at the end of this control period
                m = S.measure()
                yaw_m, R_tilt = level_frame(m["R_IB"])
                # stance: planned foot (level F_B), rotated by the measured tilt (attitude servo) and heading error
                i0 = min(int(sk), plan.n1 - 1)
                a = sk - i0
                r_c = (1 - a) * plan.r_c[i0] + a * plan.r_c[i0 + 1]
                r_c[1] = ground_y                                  # the nominal base height
                R_att = _rot(o.attitude_gain * _rotvec(R_tilt)) if o.attitude_gain else np.eye(3)
                if heading is not None and o.yaw_gain:
                    psi_ref, psi_dot = tracker.heading(t)
                    e = wrap_angle(yaw_m - psi_ref)
                    if o.yaw_integral_gain:
                        lim = o.yaw_servo_limit / (o.yaw_gain * o.yaw_integral_gain)
                        yaw_int = float(np.clip(yaw_int + e * s.dt / n_ctrl, -lim, lim))
                    u_yaw = o.yaw_gain * (e + o.yaw_rate_gain * (m["w_B"][1] - psi_dot) + o.yaw_integral_gain * yaw_int)
                    stats["yaw_servo_saturated"] += int(abs(u_yaw) >= o.yaw_servo_limit)
                    stats["yaw_servo_steps"] += 1
                    R_att = R_att @ _rot([0.0, float(np.clip(u_yaw, -o.yaw_servo_limit, o.yaw_servo_limit)), 0.0])
                # swing: Bezier point as a level-frame offset from the base, on the measured ground
                sb = min(sk / plan.n1, 1.0)
                r_s = _bezier(ctrl, sb)
                r_s[1] = (p.foot_radius - m["r_B"][1] + (r_s[1] - ground_y) - o.touchdown_depth * sb ** 4
                          + o.swing_clearance * 4.0 * sb * (1.0 - sb))
                try:
                    th_des = {contact: dyn.legs[contact].ik(R_att @ r_c), swing: dyn.legs[swing].ik(R_tilt.T @ r_s)}
                except KinematicsError:
                    th_des = {contact: plan.th_c[min(i0 + 1, plan.n1)], swing: plan.th_s[min(i0 + 1, plan.n1)]}
                S.command(th_des, rates, tau)
                t_next = t + s.dt / n_ctrl
                S.push(sum((np.asarray(pu.impulse_N_s, float) / pu.duration_s for ts, pu in t_push
                            if ts <= t + 1e-9 < ts + pu.duration_s), np.zeros(3)))
                S.sim.AdvanceTo(t_next)
                t = t_next
                if rec.sample(t, contact, th_des, h0):
                    fell = True
                    break
            if fell:
                break
        if fell:
            break
        completed += 1
        contact = swing
    if S.vis is not None:
        S.vis.StopRecording()
        S.vis.PublishRecording()
        from drake_coop.report.atomic import atomic_write_text

        atomic_write_text(meshcat_html, S.meshcat.StaticHtml())
    out = rec.diagnostics(stats, s, p, completed)
    out["qp_solve_ms"] = {k: _timing_stats(q.timings) for k, q in (("contact", planner.cqp), ("swing", planner.sqp),
                                                                    ("force", planner.fqp))}
    out.update({"fell": fell, "fall_time": rec.fall_time, "steps_walked": completed, "steps_planned": s.steps,
                "planner_stopped": stopped, "wall_s": time.perf_counter() - t_wall,
                "path_anchor_m": stats.get("path_anchor_m"),
                "command": {"speed_mps": cmd.speed, "yaw_rate_radps": cmd.yaw_rate},
                "pushes": [{"step": pu.step, "impulse_N_s": list(pu.impulse_N_s), "duration_s": pu.duration_s}
                           for pu in o.pushes]})
    return out
