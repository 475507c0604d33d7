"""Drake systems of the chapter-5 docking study and ``MakeDockingDiagram``.

The Diagram holds a MultibodyPlant (discrete, SAP, point contact) with the quadrotor (free body,
``models/quadrotor``), the rover (three actuated planar joints, ``models/rover``) and the ground
(half space), and wires

* the follower's controllers, as LeafSystems with periodic discrete updates: ``NmpcPlanner``
  (every ``M_u dt`` of the NMPC, output ``x_nmpc``) and ``LmpcController`` (every LMPC ``dt``; the
  selector of Fig. 5.1 and the touchdown logic; output ``u = [f, tau]`` held between updates);
  both read only the follower's own state and the rover's state (the edge ``a_ij``);
* the quadrotor's actuation: rotor mixer (``MatrixGain``) -> Drake ``Propeller`` forces;
* the rover's own motion command -> ``RoverSpeedController`` (periodic) -> ``RoverTraction``
  (traction and side grip -> the rover's joint actuators);
* the conversions from the plant's state to the NED states of (5.1) and (5.2);
* optionally a Meshcat visualizer (recorded; bind Meshcat to localhost).

The MPC objects (warm starts, the programs updated in place) live in the Python systems, so one
Diagram is simulated by one Simulator at a time. The LeafSystems are in
:mod:`drake_coop.systems.docking_systems` (re-exported here).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.plants.quadrotor import N_X, QuadrotorParams, rotor_mixer
from drake_coop.plants.rover import N_XR, ROVER_JOINTS, RoverParams
from drake_coop.systems.docking_systems import (MODE_CODES, Agent, ContactMonitor, LmpcController, NmpcPlanner,
                                                PlantStateToNed, RoverSpeedController, RoverTraction)

__all__ = ["DockingConfig", "DockingDiagram", "DockingLoggers", "PlantStateToNed", "NmpcPlanner", "LmpcController",
           "RoverSpeedController", "RoverTraction", "ContactMonitor", "MakeDockingDiagram", "models_package_xml",
           "set_initial_state", "Agent", "MODE_CODES"]


def models_package_xml() -> Path:
    """``models/package.xml`` of the repository (package ``drake_coop_models``)."""
    return Path(__file__).resolve().parent.parent.parent / "models" / "package.xml"


@dataclass
class DockingConfig:
    """What :func:`MakeDockingDiagram` builds.

    Attributes
    ----------
    controller : drake_coop.mpc.selector.DockingController
        The follower's controller (its NMPC is used when present and enabled).
    rover_command : tuple of 2 float
        The rover's commanded forward speed [m/s] and yaw rate [rad/s] (NED, about down).
    time_step : float
        MultibodyPlant discrete step [s].
    quadrotor, rover : QuadrotorParams, RoverParams
    rover_speed_gain, rover_yaw_gain, rover_period : float
        The rover's own speed loop: proportional gains [1/s] and period [s].
    log_period : float
        Period of the state logs [s].
    meshcat : pydrake.geometry.Meshcat or None
        Visualize (and record) when given.
    """

    controller: object
    rover_command: tuple = (0.5, 0.0)
    time_step: float = 0.002
    quadrotor: QuadrotorParams = field(default_factory=QuadrotorParams)
    rover: RoverParams = field(default_factory=RoverParams)
    rover_speed_gain: float = 4.0
    rover_yaw_gain: float = 4.0
    rover_period: float = 0.01
    log_period: float = 0.02
    meshcat: object = None


@dataclass(frozen=True)
class DockingLoggers:
    """The Diagram's vector logs: the plant ``state`` (every ``log_period``), the quadrotor input
    ``u`` and the controller ``mode`` (every LMPC step), the rover's traction ``u_r``."""

    state: object
    u: object
    mode: object
    u_r: object


@dataclass(frozen=True)
class DockingDiagram:
    """What :func:`MakeDockingDiagram` returns: the Diagram and handles to its parts.

    Attributes
    ----------
    diagram : pydrake.systems.framework.Diagram
    plant : pydrake.multibody.plant.MultibodyPlant
    lmpc : LmpcController
    nmpc : NmpcPlanner or None
        None in the LMPC-only case.
    monitor : ContactMonitor
    loggers : DockingLoggers
    visualizer : pydrake.geometry.MeshcatVisualizer or None
    quadrotor_model : pydrake.multibody.tree.ModelInstanceIndex
    build_s : float
        Seconds spent building.
    """

    diagram: object
    plant: object
    lmpc: LmpcController
    nmpc: NmpcPlanner | None
    monitor: ContactMonitor
    loggers: DockingLoggers
    visualizer: object
    quadrotor_model: object
    build_s: float

    def ned_states(self, root_context):
        """``(t, x_q, x_r)``: the logged plant states as the NED states of (5.1) and (5.2)."""
        log = self.loggers.state.FindLog(root_context)
        data = np.asarray(log.data())
        to_q = PlantStateToNed.converter(self.plant, "quadrotor")
        to_r = PlantStateToNed.converter(self.plant, "rover")
        return (np.asarray(log.sample_times()), np.array([to_q(s) for s in data.T]).reshape(-1, N_X),
                np.array([to_r(s) for s in data.T]).reshape(-1, N_XR))


def MakeDockingDiagram(config: DockingConfig):
    """Build the docking Diagram: plant + contact, controllers, rover loop, loggers, Meshcat.

    Every connection is made by port name (or a named accessor of a Drake system).

    Returns
    -------
    DockingDiagram
    """
    from pydrake.geometry import Box, HalfSpace, MeshcatVisualizer, MeshcatVisualizerParams, Role
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import (AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig, Propeller,
                                         PropellerInfo)
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, MatrixGain

    t0 = time.perf_counter()
    qp = config.quadrotor
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=config.time_step, contact_model="point",
                                                                discrete_contact_approximation="sap"), builder)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_package_xml()))
    quad = parser.AddModelsFromUrl("package://drake_coop_models/quadrotor/quadrotor.urdf")[0]
    parser.AddModelsFromUrl("package://drake_coop_models/rover/rover.urdf")
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "ground",
                                    CoulombFriction(0.8, 0.6))
    plant.RegisterVisualGeometry(plant.world_body(), RigidTransform([0, 0, -0.005]),
                                 Box(60, 60, 0.01), "ground_visual",
                                 np.array([0.75, 0.75, 0.72, 1.0]))
    plant.Finalize()
    state_port = plant.get_state_output_port()

    # quadrotor actuation: u = [f, tau_FRD] -> rotor thrusts -> Propeller spatial forces
    body = plant.GetBodyByName("base_link", quad)
    L, k = qp.arm_length, qp.moment_ratio
    infos = [PropellerInfo(body.index(), RigidTransform(p), 1.0, m)
             for p, m in (([L, 0, 0], k), ([0, L, 0], -k), ([-L, 0, 0], k), ([0, -L, 0], -k))]
    props = builder.AddSystem(Propeller(infos))
    mixer = builder.AddSystem(MatrixGain(rotor_mixer(qp)))
    builder.Connect(mixer.get_output_port(), props.get_command_input_port())
    builder.Connect(plant.get_body_poses_output_port(), props.get_body_poses_input_port())
    builder.Connect(props.get_spatial_forces_output_port(), plant.get_applied_spatial_force_input_port())

    x_q = builder.AddSystem(PlantStateToNed(plant, "quadrotor"))
    x_r = builder.AddSystem(PlantStateToNed(plant, "rover"))
    for s in (x_q, x_r):
        builder.Connect(state_port, s.GetInputPort("plant_state"))

    ctl = config.controller
    planner = None
    if ctl.nmpc is not None and ctl.options.use_nmpc:
        planner = builder.AddSystem(NmpcPlanner(ctl))
        builder.Connect(x_q.GetOutputPort("x_quadrotor"), planner.GetInputPort("x_i"))
        builder.Connect(x_r.GetOutputPort("x_rover"), planner.GetInputPort("x_j"))
    lmpc = builder.AddSystem(LmpcController(ctl, planner))
    builder.Connect(x_q.GetOutputPort("x_quadrotor"), lmpc.GetInputPort("x_i"))
    builder.Connect(x_r.GetOutputPort("x_rover"), lmpc.GetInputPort("x_j"))
    if planner is not None:
        builder.Connect(planner.GetOutputPort("x_nmpc"), lmpc.GetInputPort("x_nmpc"))
    else:
        builder.Connect(builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(), lmpc.GetInputPort("x_nmpc"))
    builder.Connect(lmpc.GetOutputPort("u"), mixer.get_input_port())

    # the rover's own motion command and speed loop
    cmd = builder.AddSystem(ConstantVectorSource(np.asarray(config.rover_command, float)))
    speed = builder.AddSystem(RoverSpeedController(config.rover, config.rover_speed_gain, config.rover_yaw_gain,
                                                   config.rover_period))
    traction = builder.AddSystem(RoverTraction(plant, config.rover))
    builder.Connect(x_r.GetOutputPort("x_rover"), speed.GetInputPort("x_r"))
    builder.Connect(cmd.get_output_port(), speed.GetInputPort("command"))
    builder.Connect(state_port, traction.GetInputPort("plant_state"))
    builder.Connect(speed.GetOutputPort("u_r"), traction.GetInputPort("u_r"))
    builder.Connect(traction.GetOutputPort("actuation"),
                    plant.get_actuation_input_port(plant.GetModelInstanceByName("rover")))

    monitor = builder.AddSystem(ContactMonitor(plant, config.time_step))
    builder.Connect(plant.get_contact_results_output_port(), monitor.GetInputPort("contact_results"))
    loggers = DockingLoggers(LogVectorOutput(state_port, builder, config.log_period),
                             LogVectorOutput(lmpc.GetOutputPort("u"), builder, ctl.lmpc.options.dt),
                             LogVectorOutput(lmpc.GetOutputPort("mode"), builder, ctl.lmpc.options.dt),
                             LogVectorOutput(speed.GetOutputPort("u_r"), builder, config.log_period))
    vis = None
    if config.meshcat is not None:
        vis = MeshcatVisualizer.AddToBuilder(builder, scene_graph, config.meshcat,
                                             MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / 30))
    diagram = builder.Build()
    diagram.set_name("docking")
    return DockingDiagram(diagram, plant, lmpc, planner, monitor, loggers, vis, quad, time.perf_counter() - t0)


def set_initial_state(plant, plant_context, x_q, x_r) -> None:
    """Set the plant's state from the NED states of the quadrotor (5.1) and the rover (5.2)."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.math import SpatialVelocity

    from drake_coop.plants.quadrotor import plant_pose_from_state

    x_q, x_r = np.asarray(x_q, float), np.asarray(x_r, float)
    if x_q.shape != (N_X,) or x_r.shape != (N_XR,):
        raise DimensionError(f"initial state: expected quadrotor ({N_X},) and rover ({N_XR},), got {x_q.shape}, "
                             f"{x_r.shape}")
    R, p, w, v = plant_pose_from_state(x_q)
    body = plant.GetBodyByName("base_link", plant.GetModelInstanceByName("quadrotor"))
    plant.SetFreeBodyPose(plant_context, body, RigidTransform(RotationMatrix(R), p))
    plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity(w, v))
    jx, jy, jyaw = (plant.GetJointByName(n) for n in ROVER_JOINTS)
    px, py, psi, vx, wz = x_r                          # (5.2): [p_x, p_y, Psi, v_x, w_z]
    jx.set_translation(plant_context, px)
    jy.set_translation(plant_context, -py)
    jyaw.set_angle(plant_context, -psi)
    jx.set_translation_rate(plant_context, vx * np.cos(psi))
    jy.set_translation_rate(plant_context, -vx * np.sin(psi))
    jyaw.set_angular_rate(plant_context, -wz)
