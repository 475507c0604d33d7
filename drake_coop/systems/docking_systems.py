"""The LeafSystems of the chapter-5 docking Diagram (:func:`~drake_coop.systems.docking.MakeDockingDiagram`).

The follower's controllers (``NmpcPlanner``, ``LmpcController``: periodic discrete updates that
call a :class:`~drake_coop.mpc.selector.DockingController`), the plant state -> NED state
conversions, the rover's own speed loop and traction, and the contact monitor. Every port has a
name and is read through the port object it was declared as.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_coop.mpc.lmpc_options import check_choice
from drake_coop.plants.quadrotor import N_X, quadrotor_state_from_plant
from drake_coop.plants.rover import (N_UR, N_XR, ROVER_JOINTS, ROVER_SPEED, ROVER_YAW_RATE, RoverParams,
                                     rover_generalized_forces, rover_state_from_plant)

__all__ = ["PlantStateToNed", "NmpcPlanner", "LmpcController", "RoverSpeedController", "RoverTraction",
           "ContactMonitor", "Agent", "MODE_CODES"]

Agent = Literal["quadrotor", "rover"]
#: The LMPC controller's ``mode`` output: selector branch, or landed (motors cut).
MODE_CODES = {"nmpc": 0.0, "lmpc": 1.0, "landed": 2.0}


class PlantStateToNed(LeafSystem):
    """The plant state -> the NED state of the quadrotor (5.1) (``agent="quadrotor"``, 12) or the
    rover (5.2) (``agent="rover"``, 5). Evaluated only when a controller samples it.

    Ports: input ``plant_state``, output ``x_quadrotor`` or ``x_rover``."""

    def __init__(self, plant, agent: Agent):
        super().__init__()
        check_choice("PlantStateToNed", "agent", agent, Agent)
        self._agent = agent
        self._convert = self.converter(plant, agent)
        self._plant_state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self.DeclareVectorOutputPort(f"x_{agent}", N_X if agent == "quadrotor" else N_XR, self._calc)

    @staticmethod
    def converter(plant, agent: Agent):
        """A function: plant state vector -> the agent's NED state."""
        check_choice("PlantStateToNed", "agent", agent, Agent)
        nq = plant.num_positions()
        if agent == "quadrotor":
            body = plant.GetBodyByName("base_link", plant.GetModelInstanceByName("quadrotor"))
            iq, iv = body.floating_positions_start(), nq + body.floating_velocities_start_in_v()
            return lambda s: quadrotor_state_from_plant(s[iq:iq + 7], s[iv:iv + 6])
        joints = [plant.GetJointByName(n) for n in ROVER_JOINTS]
        jq, jv = [j.position_start() for j in joints], [nq + j.velocity_start() for j in joints]
        return lambda s: rover_state_from_plant(s[jq], s[jv])

    def _calc(self, context, output):
        output.SetFromVector(self._convert(self._plant_state.Eval(context)))


class NmpcPlanner(LeafSystem):
    """NMPC trigger every ``M_u dt_nmpc``: output ``x_nmpc`` = ``[valid, t_0..t_Mu, x_0..x_Mu]``."""

    def __init__(self, controller):
        super().__init__()
        self.controller = controller
        nm = controller.nmpc
        self._Mu = nm.Mu
        self.size = 1 + (self._Mu + 1) * (1 + N_X)
        self._x_i = self.DeclareVectorInputPort("x_i", N_X)
        self._x_j = self.DeclareVectorInputPort("x_j", N_XR)
        state = self.DeclareDiscreteState(self.size)
        self.DeclareStateOutputPort("x_nmpc", state)
        self.DeclarePeriodicDiscreteUpdateEvent(nm.Mu * nm.options.dt, 0.0, self._update)

    def _update(self, context, discrete_state):
        x, xr = self._x_i.Eval(context), self._x_j.Eval(context)
        plan = self.controller.nmpc_update(context.get_time(), x, xr)
        if plan is not None:
            discrete_state.set_value(np.concatenate([[1.0], plan[0], plan[1].ravel()]))

    def unpack(self, value):
        """``(times, states)`` from an ``x_nmpc`` vector, or None when not valid."""
        v = np.asarray(value)
        if v[0] < 0.5:
            return None
        k = self._Mu + 1
        return v[1:1 + k], v[1 + k:].reshape(k, N_X)


class LmpcController(LeafSystem):
    """The follower's LMPC with the selector and touchdown: output ``u = [f, tau]`` (held).

    Ports: inputs ``x_i`` (own state), ``x_j`` (the rover's), ``x_nmpc`` (the planner's output, or
    a constant when there is none); outputs ``u`` and ``mode`` (:data:`MODE_CODES`)."""

    def __init__(self, controller, planner: NmpcPlanner | None = None):
        super().__init__()
        self.controller, self._planner = controller, planner
        self._x_i = self.DeclareVectorInputPort("x_i", N_X)
        self._x_j = self.DeclareVectorInputPort("x_j", N_XR)
        self._x_nmpc = self.DeclareVectorInputPort("x_nmpc", planner.size if planner is not None else 1)
        self._u = self.DeclareDiscreteState(BasicVector(controller.lmpc.params.hover_input()))
        self.DeclareStateOutputPort("u", self._u)
        self._mode = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("mode", self._mode)
        self.DeclarePeriodicDiscreteUpdateEvent(controller.lmpc.options.dt, 0.0, self._update)

    def _update(self, context, discrete_state):
        x, xr = self._x_i.Eval(context), self._x_j.Eval(context)
        plan = None
        if self._planner is not None:
            plan = self._planner.unpack(self._x_nmpc.Eval(context))
        u = self.controller.lmpc_update(context.get_time(), x, xr, plan=plan)
        discrete_state.get_mutable_vector(self._u).SetFromVector(u)
        discrete_state.get_mutable_vector(self._mode).SetFromVector([MODE_CODES[self.controller.mode]])


class RoverSpeedController(LeafSystem):
    """The rover's own motion loop: command ``[v, w]`` -> traction ``[f_r1, f_r2]`` (periodic)."""

    def __init__(self, params: RoverParams, k_v: float, k_w: float, period: float):
        super().__init__()
        self._p, self._kv, self._kw = params, k_v, k_w
        self._x_r = self.DeclareVectorInputPort("x_r", N_XR)
        self._command = self.DeclareVectorInputPort("command", 2)     # [v, w]
        state = self.DeclareDiscreteState(N_UR)
        self.DeclareStateOutputPort("u_r", state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        x, (v_cmd, w_cmd) = self._x_r.Eval(context), self._command.Eval(context)
        p = self._p
        f = p.mass * self._kv * (v_cmd - x[ROVER_SPEED])
        tau = p.inertia_z * self._kw * (w_cmd - x[ROVER_YAW_RATE])          # about down: b (f2 - f1)
        d = tau / p.half_track
        u = np.clip([(f - d) / 2, (f + d) / 2], -p.force_max, p.force_max)
        discrete_state.get_mutable_vector().SetFromVector(u)


class RoverTraction(LeafSystem):
    """Traction forces and tyre side grip -> the rover's joint actuation ``[F_x, F_y, tau_z]``."""

    def __init__(self, plant, params: RoverParams):
        super().__init__()
        nq = plant.num_positions()
        j = [plant.GetJointByName(n) for n in ROVER_JOINTS]
        self._jq = [jj.position_start() for jj in j]
        self._jv = [nq + jj.velocity_start() for jj in j]
        self._p = params
        self._plant_state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._u_r = self.DeclareVectorInputPort("u_r", N_UR)
        self.DeclareVectorOutputPort("actuation", len(ROVER_JOINTS), self._calc)

    def _calc(self, context, output):
        s = self._plant_state.Eval(context)
        output.SetFromVector(rover_generalized_forces(s[self._jq], s[self._jv], self._u_r.Eval(context), self._p))


class ContactMonitor(LeafSystem):
    """Records, every plant step, the deepest quadrotor-rover penetration and the contact force."""

    def __init__(self, plant, period: float):
        super().__init__()
        quad = plant.GetModelInstanceByName("quadrotor")
        rover = plant.GetModelInstanceByName("rover")
        self._quad = {int(b) for b in plant.GetBodyIndices(quad)}
        self._rover = {int(b) for b in plant.GetBodyIndices(rover)}
        self._contact = self.DeclareAbstractInputPort("contact_results",
                                                      plant.get_contact_results_output_port().Allocate())
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.samples = []             # (t, depth_deck, force_z_deck, depth_ground): docking_metrics.CONTACT_*

    def _publish(self, context):
        res = self._contact.Eval(context)
        depth, fz, ground = 0.0, 0.0, 0.0
        for k in range(res.num_point_pair_contacts()):
            info = res.point_pair_contact_info(k)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            if (a in self._quad and b in self._rover) or (b in self._quad and a in self._rover):
                depth = max(depth, info.point_pair().depth)
                fz += abs(info.contact_force()[2])          # z of Drake's z-up world: the normal force
            elif a in self._quad or b in self._quad:
                ground = max(ground, info.point_pair().depth)
        self.samples.append((context.get_time(), depth, fz, ground))
