"""The walking loop's outer layer, the gait metrics and the rotations (pure numpy, fast)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_coop.biped.gait_metrics import foot_slip, gait_metrics
from drake_coop.biped.heading import GaitCommand, HeadingTracker, heading_vector, lateral_vector, wrap_angle
from drake_coop.biped.rotations import matrix_to_quat_xyzw, matrix_to_rotvec, rotvec_to_matrix
from drake_coop.errors import DimensionError


def test_reference_path_is_the_integral_of_the_commanded_velocity():
    """The closed-form path of a turning command equals the numerical integral of speed * h(psi_cmd)."""
    tr = HeadingTracker(GaitCommand(speed=0.12, yaw_rate=0.3), start_xz=[0.2, -0.1], psi0=0.4)
    t = np.linspace(0.0, 7.0, 70001)
    h = np.array([heading_vector(tr.commanded_heading(s)) for s in t])
    p = np.array([0.2, -0.1]) + 0.12 * np.vstack([np.zeros(2), np.cumsum(0.5 * (h[1:] + h[:-1]) * np.diff(t)[:, None], 0)])
    np.testing.assert_allclose(tr.reference_position(7.0), p[-1], atol=1e-7)
    # on the circle: every point at the radius from the centre
    c = tr.reference_position(0.0) - tr.c.radius * lateral_vector(0.4)      # turning towards -n
    for s in (1.0, 3.0, 6.0):
        assert np.linalg.norm(tr.reference_position(s) - c) == pytest.approx(0.4, abs=1e-12)


def test_steering_turns_back_towards_the_path_and_is_limited():
    """A CoM to the right of the path (+n) gives a heading correction whose direction has a -n component."""
    c = GaitCommand(speed=0.1, steer_gain=0.5, steer_limit=0.05)
    tr = HeadingTracker(c)
    ref = tr.update(0.0, [0.0, 0.02], 0.0)
    assert ref.cross_track_m == pytest.approx(0.02)
    assert ref.psi_ref == pytest.approx(0.01) and ref.psi_cmd == 0.0
    assert heading_vector(ref.psi_ref) @ lateral_vector(0.0) < 0
    assert HeadingTracker(c).update(0.0, [0.0, -1.0], 0.0).psi_ref == pytest.approx(-0.05)   # limited
    ref = HeadingTracker(c).update(0.0, [0.0, 0.03], 0.0, line_xz=[0.0, 0.004])     # steered on the feet's line
    assert ref.cross_track_m == pytest.approx(0.004) and ref.psi_ref == pytest.approx(0.002)
    # the body-frame reference: the speed along the target heading, seen from the measured yaw
    ref = HeadingTracker(GaitCommand(speed=0.1, steer_gain=0.0)).update(0.0, [0.0, 0.0], 0.3)
    assert ref.u_body[0] == pytest.approx(0.1 * np.cos(0.3)) and ref.u_body[2] == pytest.approx(0.1 * np.sin(0.3))


def test_integral_speed_correction_removes_a_constant_bias():
    """A walker that realises the reference plus 0.04 m/s is brought to the command by the integral term."""
    tr = HeadingTracker(GaitCommand(speed=0.1, speed_integral_gain=0.5, steer_gain=0.0))
    x, t, T = 0.0, 0.0, 0.25
    for _ in range(60):
        ref = tr.update(t, [x, 0.0], 0.0)
        x += (ref.u_body[0] + 0.04) * T
        t += T
    assert ref.measured_speed_mps == pytest.approx(0.1, abs=1e-4)
    assert ref.speed_correction_mps == pytest.approx(-0.04, abs=1e-4)
    tr = HeadingTracker(GaitCommand(speed=0.1, speed_integral_gain=0.5, speed_integral_limit=0.01, steer_gain=0.0))
    for k in range(40):
        ref = tr.update(k * T, [0.0, 0.0], 0.0)          # a stuck walker: the correction saturates
    assert ref.speed_correction_mps == pytest.approx(0.01)


def test_speed_ramp_starts_from_rest_on_the_same_path():
    """With a ramp the speed and turning rate rise smoothly over T, the path is the same circle
    travelled T / 2 later, and a walker that follows the ramped reference sees no speed error."""
    c = GaitCommand(speed=0.1, yaw_rate=0.2, speed_ramp_s=1.0, steer_gain=0.0)
    tr, full = HeadingTracker(c), HeadingTracker(GaitCommand(speed=0.1, yaw_rate=0.2))
    assert tr.ramp(0.0) == (0.0, 0.0) and tr.ramp(0.5) == (0.09375, 0.5) and tr.ramp(3.0) == (2.5, 1.0)
    t = np.linspace(0.0, 1.0, 100001)                      # tau is the integral of its rate
    rate = np.array([tr.ramp(s)[1] for s in t])
    assert tr.ramp(1.0)[0] == pytest.approx(np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t)), abs=1e-9)
    np.testing.assert_allclose(tr.reference_position(3.0), full.reference_position(2.5), atol=1e-15)
    assert tr.heading(0.5)[1] == pytest.approx(0.1) and tr.commanded_heading(3.0) == pytest.approx(0.5)
    # the reference's speed is the ramp's, and the integral correction stays at zero along it
    tr, T = HeadingTracker(GaitCommand(speed=0.1, speed_ramp_s=1.0, steer_gain=0.0)), 0.25
    for k in range(12):
        ref = tr.update(k * T, tr.reference_position(k * T), tr.commanded_heading(k * T))
        assert ref.u_body[0] == pytest.approx(0.1 * tr.ramp(k * T)[1], abs=1e-12)
        assert ref.speed_correction_mps == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(DimensionError):
        GaitCommand(speed_ramp_s=-1.0)


def test_anchor_moves_the_path_sideways_only():
    """Anchoring puts the path through the given point without moving it along the heading."""
    tr = HeadingTracker(GaitCommand(speed=0.1, yaw_rate=0.0), start_xz=[0.0, 0.0], psi0=0.3)
    before = tr.reference_position(2.0)
    point = tr.reference_position(1.0) + 0.03 * lateral_vector(0.3) + 0.5 * heading_vector(0.3)
    assert tr.anchor(1.0, point) == pytest.approx(0.03)
    assert tr.cross_track(1.0, point) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(tr.reference_position(2.0) - before, 0.03 * lateral_vector(0.3), atol=1e-15)


def test_tracker_refuses_bad_input():
    with pytest.raises(DimensionError):
        HeadingTracker(GaitCommand()).update(0.0, [0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="steer_gain"):
        GaitCommand(steer_gain=-1.0)
    assert wrap_angle(3 * np.pi) == pytest.approx(-np.pi)


def test_gait_metrics_of_a_known_walk():
    t = np.linspace(0.0, 10.0, 1001)
    r = np.c_[0.1 * t, np.full_like(t, 0.35), np.where(t > 5, 0.004 * (t - 5), 0.0)]
    yaw = np.radians(3.0) * np.sin(t)
    m = gait_metrics(t, r, yaw, np.zeros_like(t), r[:, 2], steps_walked=40)
    assert m.velocity_second_half_mps == pytest.approx(0.1, abs=1e-9)
    assert m.heading_error_deg == pytest.approx(3.0, abs=1e-3)
    assert m.lateral_drift_m_per_step == pytest.approx(0.004 * 5 / 20, rel=1e-9)
    assert m.max_cross_track_m == pytest.approx(0.02)
    with pytest.raises(DimensionError):
        gait_metrics(t, r, yaw[:-1], yaw, yaw, 1)


def test_foot_slip_counts_a_loaded_foot_only():
    n = 50
    fn = {"R": np.r_[np.full(25, 50.0), np.zeros(25)], "L": np.r_[np.zeros(25), np.full(25, 50.0)]}
    feet = {"R": np.c_[np.linspace(0, 0.049, n), np.zeros(n), np.zeros(n)],      # 1 mm per sample throughout
            "L": np.zeros((n, 3))}
    assert foot_slip(fn, feet, weight=58.0) == pytest.approx(0.024, abs=1e-12)      # 24 loaded intervals


def test_rotations_match_scipy():
    rng = np.random.default_rng(0)
    for _ in range(200):
        v = rng.normal(size=3) * rng.uniform(0.0, 3.1)
        R = Rotation.from_rotvec(v).as_matrix()
        np.testing.assert_allclose(rotvec_to_matrix(v), R, atol=1e-12)
        np.testing.assert_allclose(matrix_to_rotvec(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
        q = Rotation.from_matrix(R).as_quat()
        np.testing.assert_allclose(matrix_to_quat_xyzw(R), q if q[3] >= 0 else -q, atol=1e-12)
    np.testing.assert_allclose(matrix_to_rotvec(np.eye(3)), np.zeros(3))
