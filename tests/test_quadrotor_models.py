"""Chapter-5 agents: (5.1) and (5.2) with their AutoDiff Jacobians, frame conversions, the Euler
model (5.5) and the URDF models loaded through the package.xml."""

import math

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.mpc.discretize import euler_linearize, euler_rollout
from drake_coop.plants.quadrotor import (QuadrotorParams, plant_pose_from_state, quadrotor_dynamics,
                                         quadrotor_jacobians, quadrotor_state_from_plant, rotation_zyx, rotor_mixer)
from drake_coop.plants.rover import (RoverParams, rover_dynamics, rover_generalized_forces, rover_jacobians,
                                     rover_state_from_plant)

P = QuadrotorParams()


def _fd(f, x, u, eps=1e-6):
    z = np.concatenate([x, u])
    n = x.size
    cols = []
    for k in range(z.size):
        dz = np.zeros(z.size)
        dz[k] = eps
        cols.append((f((z + dz)[:n], (z + dz)[n:]) - f((z - dz)[:n], (z - dz)[n:])) / (2 * eps))
    J = np.column_stack(cols)
    return J[:, :n], J[:, n:]


def test_quadrotor_dynamics_terms_of_5_1():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(12) * 0.4
    u = np.array([12.0, 0.1, -0.05, 0.02])
    f = quadrotor_dynamics(x, u, P)
    C = rotation_zyx(x[6:9])
    np.testing.assert_allclose(f[0:3], x[3:6])
    np.testing.assert_allclose(f[3:6], [0, 0, 9.81] - u[0] / P.mass * C[:, 2], atol=1e-14)
    phi, th = x[6], x[7]
    E = np.array([[1, 0, -math.sin(th)], [0, math.cos(phi), math.sin(phi) * math.cos(th)],
                  [0, -math.sin(phi), math.cos(phi) * math.cos(th)]])        # omega = E eta'
    np.testing.assert_allclose(E @ f[6:9], x[9:12], atol=1e-12)
    J, w = P.J, x[9:12]
    np.testing.assert_allclose(f[9:12], np.linalg.solve(J, -np.cross(w, J @ w) + u[1:]), atol=1e-12)
    assert np.allclose(C.T @ C, np.eye(3)) and math.isclose(np.linalg.det(C), 1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    x, u = rng.standard_normal(12) * 0.5, P.hover_input() + rng.standard_normal(4) * 0.3
    A, B = quadrotor_jacobians(x, u, P)
    Af, Bf = _fd(lambda a, b: quadrotor_dynamics(a, b, P), x, u)
    np.testing.assert_allclose(A, Af, atol=1e-7)
    np.testing.assert_allclose(B, Bf, atol=1e-7)
    xr, ur = rng.standard_normal(5), rng.standard_normal(2)
    Ar, Br = rover_jacobians(xr, ur)
    Arf, Brf = _fd(rover_dynamics, xr, ur)
    np.testing.assert_allclose(Ar, Arf, atol=1e-7)
    np.testing.assert_allclose(Br, Brf, atol=1e-7)


def test_symbolic_dynamics_evaluate_like_floats():
    from pydrake.symbolic import Evaluate, MakeVectorVariable

    xs, us = MakeVectorVariable(12, "x"), MakeVectorVariable(4, "u")
    with np.errstate(invalid="ignore"):  # Drake's symbolic C++ leaves the FPU's invalid flag set
        f = quadrotor_dynamics(xs, us, P)
    x, u = np.linspace(-0.3, 0.3, 12), np.array([9.0, 0.1, 0.2, 0.3])
    env = dict(zip(list(xs) + list(us), list(x) + list(u)))
    np.testing.assert_allclose(Evaluate(f, env).ravel(), quadrotor_dynamics(x, u, P), atol=1e-12)


def test_rover_dynamics_5_2():
    x = np.array([1.0, 2.0, 0.3, 0.5, 0.1])
    f = rover_dynamics(x, np.array([1.0, 2.0]))
    rp = RoverParams()
    np.testing.assert_allclose(f, [0.5 * math.cos(0.3), 0.5 * math.sin(0.3), 0.1, 3.0,
                                   rp.half_track * (2.0 - 1.0) / rp.inertia_z])
    # joint forces: traction along the heading, yaw torque (up axis) b (f1 - f2), side grip opposes slip
    F = rover_generalized_forces([0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [1.0, 2.0])
    np.testing.assert_allclose(F, [3.0, -rp.lateral_damping * 0.1, rp.half_track * (1.0 - 2.0)])
    np.testing.assert_allclose(rover_state_from_plant([1.0, -2.0, -0.3], [0.0, 0.0, -0.1])[[0, 1, 2, 4]],
                               [1.0, 2.0, 0.3, 0.1])
    with pytest.raises(DimensionError):
        rover_dynamics(np.zeros(4), np.zeros(2))


def test_frame_conversion_round_trip_and_mixer():
    from pydrake.math import RotationMatrix

    rng = np.random.default_rng(3)
    x = rng.standard_normal(12) * 0.5
    R, p, w, v = plant_pose_from_state(x)
    q = np.concatenate([RotationMatrix(R).ToQuaternion().wxyz(), p])
    np.testing.assert_allclose(quadrotor_state_from_plant(q, np.concatenate([w, v])), x, atol=1e-12)
    T = rotor_mixer(P) @ np.array([8.0, 0.1, 0.2, 0.03])   # rotor thrusts of a thrust and FRD torques
    L, k = P.arm_length, P.moment_ratio
    assert math.isclose(T.sum(), 8.0)
    assert math.isclose(L * (T[1] - T[3]), 0.1)              # roll about forward
    assert math.isclose(L * (T[2] - T[0]), -0.2)             # FLU pitch = -FRD pitch
    assert math.isclose(k * (T[0] - T[1] + T[2] - T[3]), -0.03)


def test_euler_linearization_is_first_order_exact():
    x = np.zeros(12)
    x[3:6] = [1.0, -0.5, 0.2]
    x[6:9] = [0.1, -0.05, 0.3]
    u = P.hover_input() + np.array([0.5, 0.01, 0.0, -0.01])
    dt = 0.04
    lin = euler_linearize(lambda a, b: quadrotor_dynamics(a, b, P), lambda a, b: quadrotor_jacobians(a, b, P),
                          x, u, dt)
    nl = euler_rollout(lambda a, b: quadrotor_dynamics(a, b, P), x, [u], dt)[1]
    np.testing.assert_allclose(x + lin.step(np.zeros(12), np.zeros(4)), nl, atol=1e-14)
    for eps in (1e-3, 1e-4):
        du = eps * np.array([1.0, 0.1, -0.1, 0.1])
        dx = eps * np.linspace(-1, 1, 12)
        nl = euler_rollout(lambda a, b: quadrotor_dynamics(a, b, P), x + dx, [u + du], dt)[1]
        err = np.abs(x + lin.step(dx, du) - nl).max()
        assert err < 5 * eps ** 2


def test_urdf_models_load_from_the_package_xml():
    from pathlib import Path

    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.002)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(Path(__file__).resolve().parent.parent / "models" / "package.xml"))
    quad = parser.AddModelsFromUrl("package://drake_coop_models/quadrotor/quadrotor.urdf")[0]
    rover = parser.AddModelsFromUrl("package://drake_coop_models/rover/rover.urdf")[0]
    plant.Finalize()
    body = plant.GetBodyByName("base_link", quad)
    assert math.isclose(body.default_mass(), P.mass)
    np.testing.assert_allclose(body.default_rotational_inertia().CopyToFullMatrix3(), P.J)
    chassis = plant.GetBodyByName("chassis", rover)
    assert math.isclose(chassis.default_mass(), 1.0)
    assert math.isclose(chassis.default_rotational_inertia().CopyToFullMatrix3()[2, 2], 0.1)
    assert plant.num_actuators(rover) == 3 and plant.num_velocities() == 9


@pytest.mark.parametrize("seed", range(6))
def test_closed_form_jacobians_equal_drake_autodiff(seed):
    """The LMPC's closed-form linearization against Drake AutoDiff of (5.1), away from hover too."""
    from drake_coop.plants.quadrotor import quadrotor_jacobians_closed_form

    rng = np.random.default_rng(100 + seed)
    x = rng.standard_normal(12) * np.r_[np.ones(6), 0.6, 0.6, 3.0, 2.0 * np.ones(3)]
    u = P.hover_input() + rng.standard_normal(4)
    A, B = quadrotor_jacobians(x, u, P)
    Ac, Bc = quadrotor_jacobians_closed_form(x, u, P)
    np.testing.assert_allclose(Ac, A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bc, B, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_closed_form_linearization_equals_dynamics_and_autodiff(seed):
    """``quadrotor_linearization`` (f and both Jacobians from one set of trigonometric values)
    against ``quadrotor_dynamics`` and Drake AutoDiff."""
    from drake_coop.plants.quadrotor import quadrotor_linearization

    rng = np.random.default_rng(200 + seed)
    x = rng.standard_normal(12) * np.r_[np.ones(6), 0.6, 0.6, 3.0, 2.0 * np.ones(3)]
    u = P.hover_input() + rng.standard_normal(4)
    f, Ac, Bc = quadrotor_linearization(x, u, P)
    A, B = quadrotor_jacobians(x, u, P)
    np.testing.assert_allclose(f, quadrotor_dynamics(x, u, P), rtol=1e-14, atol=1e-13)
    np.testing.assert_allclose(Ac, A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bc, B, rtol=0, atol=1e-12)


def test_named_state_layout_is_the_one_of_5_1():
    """The named groups of plants.quadrotor / plants.rover against the layout written out above."""
    from drake_coop.plants import quadrotor as q
    from drake_coop.plants import rover as r

    idx = np.arange(12)
    assert idx[q.POSITION].tolist() == [0, 1, 2] and idx[q.VELOCITY].tolist() == [3, 4, 5]
    assert idx[q.ATTITUDE].tolist() == [6, 7, 8] and idx[q.BODY_RATES].tolist() == [9, 10, 11]
    assert (q.ROLL, q.PITCH, q.YAW, q.YAW_RATE, q.DOWN, q.V_DOWN) == (6, 7, 8, 11, 2, 5)
    assert idx[q.TILT].tolist() == [6, 7] and idx[q.HORIZONTAL].tolist() == [0, 1]
    assert idx[q.V_HORIZONTAL].tolist() == [3, 4]
    assert (q.THRUST, np.arange(4)[q.TORQUE].tolist()) == (0, [1, 2, 3])
    x = np.zeros(12)
    x[q.VELOCITY] = [1.0, -2.0, 0.5]
    np.testing.assert_allclose(quadrotor_dynamics(x, P.hover_input(), P)[q.POSITION], x[q.VELOCITY])
    xr = np.array([1.0, 2.0, 0.3, 0.5, 0.1])
    f = rover_dynamics(xr, np.zeros(2))
    np.testing.assert_allclose(f[r.ROVER_POSITION], 0.5 * np.array([math.cos(0.3), math.sin(0.3)]))
    assert f[r.ROVER_HEADING] == xr[r.ROVER_YAW_RATE] and xr[r.ROVER_SPEED] == 0.5
