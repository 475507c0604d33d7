"""ASLB on Drake's MultibodyPlant: the robot with its 5R loops closed by constraints (SAP), and helpers.

World frame W (Drake): z up. The dissertation's inertial frame F_I has y up; ``X_WI`` rotates F_I
into W (a rotation of +90 deg about x), so a base pose in F_I maps to Drake by ``X_WB = X_WI X_IB``.

The loop of each leg is closed with a ball constraint between the two copies of point v (on link2
and on link4). For a planar loop this constraint is rank deficient (one of its three rows repeats
what the revolute joints impose); SAP regularizes it (NOTES.md).

Examples
--------
>>> plant, _ = make_aslb_plant(time_step=0.0)
>>> plant.num_positions(), plant.num_velocities(), plant.num_actuators()
(17, 16, 6)
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError

from drake_coop.plants.aslb import JOINTS, LEGS, AslbParameters, aslb_urdf

__all__ = ["make_aslb_plant", "R_WI", "set_aslb_state", "foot_positions_in_base", "loop_closure_errors",
           "drake_to_pinocchio_velocity_map", "play_back", "level_frame", "measure_state", "joint_index", "com_in_base",
           "contact_forces", "base_push"]

#: rotation of the y-up inertial frame F_I into Drake's z-up world: x -> x, y -> z, z -> -y
R_WI = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def make_aslb_plant(time_step: float = 1e-3, params: AslbParameters | None = None, ground: bool = False,
                    close_loops: bool | None = None, builder=None, friction: float = 0.7, kp=None, kd=None,
                    weld_base=None):
    """A MultibodyPlant of ASLB, optionally with ground contact, loop constraints and PD actuators.

    Parameters
    ----------
    time_step : float
        0 for a continuous plant (kinematics / dynamics queries; loops cannot be closed); > 0 for
        a discrete plant with the SAP solver.
    params : AslbParameters, optional
    ground : bool
        Add a ground half space at world z = 0 (point contact stiffness 2e4 N/m, Hunt-Crossley
        dissipation 0.5 s/m) and give it and the feet the friction coefficient ``friction``.
    close_loops : bool, optional
        Add the two ball constraints; default: when ``time_step > 0``.
    builder : DiagramBuilder, optional
        Add the plant (and a SceneGraph) to this builder; otherwise a standalone plant is built.
    friction : float
        Coulomb friction of the feet and the ground.
    kp, kd : float, optional
        If given, every actuator gets implicit PD gains (SAP), tracking the desired-state port.
    weld_base : (position_I (3,), R_IB (3, 3)), optional
        Weld the base to the world at this pose (given in F_I): a fixed-base robot.

    Returns
    -------
    (MultibodyPlant, SceneGraph or None)
        The plant is finalized.
    """
    from pydrake.geometry import HalfSpace, ProximityProperties, AddContactMaterial
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, CoulombFriction,
                                         DiscreteContactApproximation, MultibodyPlant)

    p = AslbParameters() if params is None else params
    close = (time_step > 0) if close_loops is None else close_loops
    if close and time_step <= 0:
        raise DimensionError("make_aslb_plant: the loop constraints need a discrete plant (time_step > 0, SAP)")
    if builder is not None:
        plant, scene = AddMultibodyPlantSceneGraph(builder, time_step)
    elif ground:
        from pydrake.systems.framework import DiagramBuilder

        plant, scene = AddMultibodyPlantSceneGraph(DiagramBuilder(), time_step)
    else:
        plant, scene = MultibodyPlant(time_step), None
    if time_step > 0:
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
    Parser(plant).AddModelsFromString(aslb_urdf(p), "urdf")
    if ground:
        props = ProximityProperties()
        AddContactMaterial(dissipation=0.5, point_stiffness=2e4, friction=CoulombFriction(friction, friction),
                           properties=props)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "ground", props)
        # the feet get the same friction: Drake combines mu_1, mu_2 as 2 mu_1 mu_2 / (mu_1 + mu_2), and the
        # parser's default of 1.0 on the feet would make the effective coefficient 0.82 for mu = 0.7
        from pydrake.geometry import RoleAssign

        inspector = scene.model_inspector()
        for leg in LEGS:
            for gid in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(f"foot_{leg}")):
                fp = ProximityProperties(inspector.GetProximityProperties(gid))
                fp.UpdateProperty("material", "coulomb_friction", CoulombFriction(friction, friction))
                scene.AssignRole(plant.get_source_id(), gid, fp, RoleAssign.kReplace)
    if close:
        for leg in LEGS:
            plant.AddBallConstraint(plant.GetBodyByName(f"link2_{leg}"), [p.a3, 0.0, 0.0],
                                    plant.GetBodyByName(f"link4_{leg}"), [p.a5, 0.0, 0.0])
    if weld_base is not None:
        from pydrake.math import RotationMatrix

        pos, R_IB = weld_base
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"),
                         RigidTransform(RotationMatrix(R_WI @ np.asarray(R_IB, float)), R_WI @ np.asarray(pos, float)))
    if kp is not None:
        from pydrake.multibody.tree import PdControllerGains

        for i in plant.GetJointActuatorIndices():
            plant.get_joint_actuator(i).set_controller_gains(PdControllerGains(p=kp, d=kd or 0.0))
    plant.Finalize()
    return plant, scene


def set_aslb_state(plant, context, base_position_I=(0, 0, 0), R_IB=None, joints=None, v_B=None, w_B=None,
                   joint_rates=None) -> None:
    """Set the free base pose (given in F_I) and the named joints of a plant context.

    ``joints`` / ``joint_rates``: mapping ``{"R": theta (5,), "L": theta (5,)}`` in the order
    theta_0..theta_4. ``v_B``, ``w_B``: base velocity in F_B (pinocchio's convention).
    """
    from pydrake.math import RigidTransform, RotationMatrix

    R_IB = np.eye(3) if R_IB is None else np.asarray(R_IB, float)
    R_WB = R_WI @ R_IB
    base = plant.GetBodyByName("base")
    if base.is_floating_base_body():      # a welded base (make_aslb_plant(weld_base=...)) keeps its pose
        from pydrake.multibody.math import SpatialVelocity

        plant.SetFreeBodyPose(context, base, RigidTransform(RotationMatrix(R_WB), R_WI @ np.asarray(base_position_I, float)))
        v = np.zeros(3) if v_B is None else np.asarray(v_B, float)
        w = np.zeros(3) if w_B is None else np.asarray(w_B, float)
        plant.SetFreeBodySpatialVelocity(context, base, SpatialVelocity(R_WB @ w, R_WB @ v))
    for leg, th in (joints or {}).items():
        for name, value in zip(JOINTS, th):
            plant.GetJointByName(f"{name}_{leg}").set_angle(context, float(value))
    for leg, rates in (joint_rates or {}).items():
        for name, value in zip(JOINTS, rates):
            plant.GetJointByName(f"{name}_{leg}").set_angular_rate(context, float(value))


def level_frame(R_IB):
    """Split ``R_IB = R_yaw R_tilt`` (yaw about the F_I y axis: the heading of the body x axis; the
    tilt R_tilt = R_z(pitch) R_x(roll) keeps x in the x-y plane); returns (yaw [rad], R_tilt)."""
    R_IB = np.asarray(R_IB, float)
    yaw = float(np.arctan2(-R_IB[2, 0], R_IB[0, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    R_yaw = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return yaw, R_yaw.T @ R_IB


def joint_index(plant) -> dict:
    """Per leg, the plant's position and velocity indices of theta_0..theta_4 (for :func:`measure_state`)."""
    out = {}
    for leg in LEGS:
        js = [plant.GetJointByName(f"{j}_{leg}") for j in JOINTS]
        out[leg] = (np.array([j.position_start() for j in js]), np.array([j.velocity_start() for j in js]))
    return out


def measure_state(plant, context, index: dict | None = None) -> dict:
    """The planner's state from a plant context: base pose in F_I, body-frame velocities, joints.

    Returns ``r_B`` (F_I), ``R_IB``, ``v_B``, ``w_B`` (F_B), ``th`` / ``th_dot`` (actuated joints per
    leg, theta_0, theta_1, theta_3) and ``full`` (all five joints per leg). ``index``: the
    :func:`joint_index` of the plant (computed if not given).
    """
    base = plant.GetBodyByName("base")
    X = base.EvalPoseInWorld(context)
    V = base.EvalSpatialVelocityInWorld(context)
    R_WB = X.rotation().matrix()
    out = {"r_B": R_WI.T @ X.translation(), "R_IB": R_WI.T @ R_WB, "v_B": R_WB.T @ V.translational(),
           "w_B": R_WB.T @ V.rotational(), "th": {}, "th_dot": {}, "full": {}}
    q, v = plant.GetPositions(context), plant.GetVelocities(context)
    for leg, (iq, iv) in (joint_index(plant) if index is None else index).items():
        out["full"][leg] = q[iq]
        out["th"][leg] = q[iq[[0, 1, 3]]]
        out["th_dot"][leg] = v[iv[[0, 1, 3]]]
    return out


def com_in_base(plant, context, state: dict) -> tuple:
    """The robot's centre of mass in F_B and its velocity (in F_I, expressed in F_B axes).

    ``state``: the :func:`measure_state` of the same context (its ``r_B`` and ``R_IB``).
    """
    p = R_WI.T @ plant.CalcCenterOfMassPositionInWorld(context)
    v = R_WI.T @ plant.CalcCenterOfMassTranslationalVelocityInWorld(context)
    return state["R_IB"].T @ (p - state["r_B"]), state["R_IB"].T @ v


def contact_forces(plant, contact_results) -> dict:
    """Contact force [N] on each foot, in F_I (zero when the foot is in the air)."""
    out = {leg: np.zeros(3) for leg in LEGS}
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        a, b = (plant.get_body(info.bodyA_index()).name(), plant.get_body(info.bodyB_index()).name())
        f = R_WI.T @ info.contact_force()     # on body B, minus on body A
        for leg in LEGS:
            if b == f"foot_{leg}":
                out[leg] += f
            elif a == f"foot_{leg}":
                out[leg] -= f
    return out


def base_push(plant, force_I) -> list:
    """An applied-spatial-force list pushing the base at its origin with ``force_I`` (F_I) [N]."""
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce

    f = ExternallyAppliedSpatialForce()
    f.body_index = plant.GetBodyByName("base").index()
    f.p_BoBq_B = np.zeros(3)
    f.F_Bq_W = SpatialForce(np.zeros(3), R_WI @ np.asarray(force_I, float))
    return [f]


def foot_positions_in_base(plant, context) -> dict:
    """Foot (sphere centre) positions in F_B, per leg."""
    base = plant.GetFrameByName("base")
    return {leg: plant.CalcPointsPositions(context, plant.GetFrameByName(f"foot_{leg}"), np.zeros(3), base).ravel()
            for leg in LEGS}


def loop_closure_errors(plant, context) -> dict:
    """Distance [m] between the two copies of point v of each leg."""
    W = plant.world_frame()
    out = {}
    for leg in LEGS:
        a = plant.CalcPointsPositions(context, plant.GetFrameByName(f"v_a_{leg}"), np.zeros(3), W).ravel()
        b = plant.CalcPointsPositions(context, plant.GetFrameByName(f"v_b_{leg}"), np.zeros(3), W).ravel()
        out[leg] = float(np.linalg.norm(a - b))
    return out


def drake_to_pinocchio_velocity_map(plant, context, pin_model) -> np.ndarray:
    """T with ``v_drake = T v_pin`` (base: Drake [w_W, v_W], pinocchio [v_B, w_B]; joints by name)."""
    R = plant.GetBodyByName("base").EvalPoseInWorld(context).rotation().matrix()
    T = np.zeros((plant.num_velocities(), pin_model.nv))
    T[0:3, 3:6] = R
    T[3:6, 0:3] = R
    for leg in LEGS:
        for j in JOINTS:
            name = f"{j}_{leg}"
            T[plant.GetJointByName(name).velocity_start(), pin_model.joints[pin_model.getJointId(name)].idx_v] = 1.0
    return T


def play_back(times, joints, joint_rates, torques, params: AslbParameters | None = None, time_step: float = 1e-3,
              kp: float = 40.0, kd: float = 1.0, friction: float = 0.7, phase_times=(), meshcat_html=None,
              sample_dt: float = 0.01) -> dict:
    """Play a planned gait on the ASLB MultibodyPlant with ground contact and closed loops (SAP).

    Each actuated joint tracks the planned angle and rate with implicit PD gains (``kp``, ``kd``)
    and gets the force QP's torque as feed-forward; the passive joints and the base are free.

    Parameters
    ----------
    times : array (n,)
        Sample times of the plan.
    joints : list of dict
        Per sample, ``{"R": theta (5,), "L": theta (5,)}`` (only theta_0, theta_1, theta_3 are tracked).
    joint_rates, torques : list of dict
        Per interval, ``{"R": (3,), "L": (3,)}`` actuated rates and feed-forward torques.
    phase_times : sequence of float
        End times of the planned steps, to count the steps walked before a fall.
    meshcat_html : path, optional
        Write a Meshcat recording (self-contained HTML; Meshcat bound to localhost).

    Returns
    -------
    dict
        ``t``, ``base_position_I`` (F_I, y up), ``fell``, ``fall_time``, ``steps_walked``,
        ``mean_forward_velocity_mps``, ``max_loop_closure_error_m``, ``loop_closure_error_m`` (per sample).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    p = AslbParameters() if params is None else params
    times = np.asarray(times, float)
    builder = DiagramBuilder()
    plant, scene = make_aslb_plant(time_step, p, ground=True, close_loops=True, builder=builder, friction=friction,
                                   kp=kp, kd=kd)
    act = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    names = [a.joint().name() for a in act]

    def col(leg_joint, seq, full):
        j, leg = leg_joint.rsplit("_", 1)
        idx = (JOINTS.index(j) if full else ("shoulder", "hip1", "hip3").index(j))
        return np.array([s[leg][idx] for s in seq])

    qd = np.array([col(n, joints, True) for n in names])
    rates = list(joint_rates) + [joint_rates[-1]]
    vd = np.array([col(n, rates, False) for n in names])
    tau = list(torques) + [torques[-1]]
    ff = np.array([col(n, tau, False) for n in names])
    src_x = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, np.vstack([qd, vd]))))
    src_u = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, ff)))
    builder.Connect(src_x.get_output_port(), plant.get_desired_state_input_port(plant.GetModelInstanceByName("aslb")))
    builder.Connect(src_u.get_output_port(), plant.get_actuation_input_port())
    meshcat = None
    if meshcat_html is not None:
        from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer

        meshcat = Meshcat(MeshcatParams(host="localhost"))
        vis = MeshcatVisualizer.AddToBuilder(builder, scene, meshcat)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    h0 = -min(float(np.min(_foot_heights(plant, pc, joints[0]))), 0.0) + p.foot_radius
    set_aslb_state(plant, pc, base_position_I=[0.0, h0, 0.0], joints=joints[0])
    if meshcat is not None:
        vis.StartRecording()
    out_t, pos, loop = [], [], []
    fell, fall_time = False, None
    t_end = float(times[-1])
    t = 0.0
    while t < t_end - 1e-9:
        t = min(t + sample_dt, t_end)
        sim.AdvanceTo(t)
        X = plant.GetBodyByName("base").EvalPoseInWorld(pc)
        r_I = R_WI.T @ X.translation()
        up = (R_WI.T @ X.rotation().matrix())[:, 1]          # body y axis in F_I
        out_t.append(t), pos.append(r_I), loop.append(max(loop_closure_errors(plant, pc).values()))
        if r_I[1] < 0.5 * h0 or up[1] < np.cos(np.radians(45)):
            fell, fall_time = True, t
            break
    if meshcat is not None:
        vis.StopRecording()
        vis.PublishRecording()
        from drake_coop.report.atomic import atomic_write_text

        atomic_write_text(meshcat_html, meshcat.StaticHtml())
    pos = np.array(pos)
    t_stop = out_t[-1] if out_t else 0.0
    walked = int(sum(1 for te in phase_times if te <= t_stop + 1e-9)) if not fell else \
        int(sum(1 for te in phase_times if te <= fall_time))
    return {"t": np.array(out_t), "base_position_I": pos, "fell": fell, "fall_time": fall_time,
            "steps_walked": walked, "mean_forward_velocity_mps": float((pos[-1, 0] - pos[0, 0]) / max(t_stop - out_t[0], 1e-9))
            if len(pos) > 1 else 0.0,
            "max_loop_closure_error_m": float(max(loop)) if loop else 0.0, "loop_closure_error_m": np.array(loop)}


def _foot_heights(plant, context, joints) -> np.ndarray:
    """Foot heights in F_B (y) for a joint posture (base at the origin)."""
    set_aslb_state(plant, context, joints=joints)
    return np.array([v[1] for v in foot_positions_in_base(plant, context).values()])
