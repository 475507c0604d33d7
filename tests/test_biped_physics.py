"""ASLB on MultibodyPlant: feed-forward torque mapping, measured state, closed-loop walking."""

from __future__ import annotations

import numpy as np
import pytest

from drake_coop.biped.agents import agent_terms
from drake_coop.biped.dynamics import AslbDynamics, base_configuration
from drake_coop.plants.aslb import JOINTS
from drake_coop.systems.aslb import R_WI, make_aslb_plant, set_aslb_state
from drake_coop.systems.aslb_walk import ClosedLoopOptions, Push, level_frame, measure_state, walk_on_plant


def _static_drift(tau_R, F_B, q):
    """Largest joint motion [rad] of the right leg in 0.05 s on the plant (base welded level, loops closed
    under SAP) with torques tau_R on its actuators and the force F_B (F_B = F_I here) on its foot."""
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    dyn = AslbDynamics()
    builder = DiagramBuilder()
    plant, _ = make_aslb_plant(1e-3, builder=builder, close_loops=True, weld_base=(np.zeros(3), np.eye(3)))
    diagram = builder.Build()
    sim = Simulator(diagram)
    pc = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    set_aslb_state(plant, pc, joints={leg: dyn.legs[leg].full(q[leg]) for leg in "RL"})
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
    # the left leg holds itself against gravity (no foot force)
    tL = agent_terms(dyn, 3, {"base": base_configuration(), "L": q["L"]}, np.zeros(9))
    tau = {"R": np.asarray(tau_R, float), "L": tL.G[6:9]}
    plant.get_actuation_input_port().FixValue(
        pc, np.array([tau[n.rsplit("_", 1)[1]][("shoulder", "hip1", "hip3").index(n.rsplit("_", 1)[0])] for n in names]))
    f = ExternallyAppliedSpatialForce()
    f.body_index = plant.GetBodyByName("foot_R").index()
    f.p_BoBq_B = np.zeros(3)
    f.F_Bq_W = SpatialForce(np.zeros(3), R_WI @ np.asarray(F_B, float))
    plant.get_applied_spatial_force_input_port().FixValue(pc, [f])
    th0 = np.array([plant.GetJointByName(f"{j}_R").get_angle(pc) for j in JOINTS])
    sim.AdvanceTo(0.05)
    return float(np.max(np.abs(np.array([plant.GetJointByName(f"{j}_R").get_angle(pc) for j in JOINTS]) - th0)))


def test_feedforward_torques_reproduce_contact_force_in_static_pose():
    """tau = G_q - J_a^T F of the reduced (passive joints eliminated) leg agent, applied to the three
    actuated joints of the closed 5R loop on the plant, balances the foot force F: the leg stays put.
    The same force with the torques of the opposite force (or none) moves it."""
    dyn = AslbDynamics()
    q = dyn.default_configuration()
    t = agent_terms(dyn, 2, {"base": base_configuration(), "R": q["R"]}, np.zeros(9))
    F = np.array([-2.0, 30.0, -8.0])            # a stance force like the force QP's (friction pyramid inside)
    tau = t.G[6:9] - t.Jc[:, 6:9].T @ F
    assert np.max(np.abs(tau)) > 1.0           # the test is not trivially balanced
    assert _static_drift(tau, F, q) < 1e-4     # balanced (the pose is unstable: it diverges later)
    assert _static_drift(t.G[6:9] + t.Jc[:, 6:9].T @ F, F, q) > 1e-2
    assert _static_drift(t.G[6:9], F, q) > 1e-2


def test_measure_state_reads_back_the_set_state():
    dyn = AslbDynamics()
    q = dyn.default_configuration()
    plant, _ = make_aslb_plant(1e-3, close_loops=False)
    ctx = plant.CreateDefaultContext()
    from scipy.spatial.transform import Rotation

    R_IB = Rotation.from_rotvec([0.05, 0.3, -0.04]).as_matrix()
    joints = {leg: dyn.legs[leg].full(q[leg]) for leg in "RL"}
    rates = {leg: np.arange(5) * 0.1 + (leg == "L") for leg in "RL"}
    set_aslb_state(plant, ctx, base_position_I=[0.1, 0.35, -0.02], R_IB=R_IB, joints=joints, v_B=[0.1, -0.02, 0.03],
                   w_B=[0.2, -0.1, 0.3], joint_rates=rates)
    m = measure_state(plant, ctx)
    np.testing.assert_allclose(m["r_B"], [0.1, 0.35, -0.02], atol=1e-12)
    np.testing.assert_allclose(m["R_IB"], R_IB, atol=1e-12)
    np.testing.assert_allclose(m["v_B"], [0.1, -0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(m["w_B"], [0.2, -0.1, 0.3], atol=1e-12)
    for leg in "RL":
        np.testing.assert_allclose(m["th"][leg], q[leg], atol=1e-12)
        np.testing.assert_allclose(m["th_dot"][leg], rates[leg][[0, 1, 3]], atol=1e-12)


def test_level_frame_splits_yaw_and_tilt():
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("YZX", [0.7, -0.15, 0.1]).as_matrix()   # yaw about F_I y, pitch, roll
    yaw, R_tilt = level_frame(R)
    assert yaw == pytest.approx(0.7, abs=1e-12)
    c, s = np.cos(yaw), np.sin(yaw)
    np.testing.assert_allclose(np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ R_tilt, R, atol=1e-12)
    assert level_frame(R_tilt)[0] == pytest.approx(0.0, abs=1e-12)


def test_closed_loop_walks_three_steps_level_with_closed_loops():
    """Three steps on the plant with the planner fed the measured state: no fall, the body stays
    nearly level (the open-loop playback has tilted ~11 deg by then), the loops stay closed."""
    from drake_coop.biped.walking import WalkSettings

    s = WalkSettings(steps=3, n_future=6, capture_margin=0.04, attitude_tau=0.3)
    r = walk_on_plant(s, ClosedLoopOptions())
    assert not r["fell"] and r["steps_walked"] == 3 and not r["planner_stopped"]
    assert r["max_loop_closure_error_m"] < 1e-4
    assert r["max_tilt_deg"] < 8.0
    lo, hi = r["base_height_range_m"]
    assert 0.32 < lo and hi < 0.37
    assert r["joint_tracking_error_rad"]["rms"] < 0.1
    assert r["force_qp"]["replans"] > 0 and r["force_qp"]["failures"] == 0
    assert r["t"][-1] == pytest.approx(sum(r["n1_per_step"]) * s.dt, abs=0.011)
    # the path, started at the CoM, was moved onto the feet's midpoint at the first touchdown
    assert 0.005 < abs(r["path_anchor_m"]) < 0.12


def test_closed_loop_recovers_a_lateral_push_with_replanned_footholds():
    """A 1.5 N s lateral push at the base in the stance of step 3 (0.25 m/s): the footholds replanned
    every dt from the measured state catch it (six steps, no fall); with the footholds fixed at the
    phase start the planner runs out of the leg's workspace before the sixth step. The speed is
    ramped up as in the walk studies (without the ramp the push, 0.7 s after a start at full speed,
    ends in a fall at step 5 since the path is anchored at the first touchdown)."""
    from drake_coop.biped.heading import GaitCommand
    from drake_coop.biped.walking import WalkSettings

    s = WalkSettings(steps=6, n_future=5, capture_margin=0.04, attitude_tau=0.3, lipm_discretization="exact",
                     lipm_friction=True, recovery_min=2)
    push = (Push(3, (0.0, 0.0, 1.5)),)
    cmd = GaitCommand(0.1, speed_ramp_s=2.0)
    r = walk_on_plant(s, ClosedLoopOptions(pushes=push), command=cmd)
    assert not r["fell"] and r["steps_walked"] == 6 and not r["planner_stopped"]
    assert r["foothold_qp"]["replans"] > 0          # (an infeasible replan keeps the previous foothold)
    assert r["pushes"] == [{"step": 3, "impulse_N_s": [0.0, 0.0, 1.5], "duration_s": 0.1}]
    fixed = walk_on_plant(s, ClosedLoopOptions(pushes=push, foothold_replan=False), command=cmd)
    assert fixed["fell"] or fixed["steps_walked"] < 6
