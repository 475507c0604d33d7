"""The quadrotor of chapter 5: rigid-body dynamics (5.1), its Jacobians, and frame conversions.

Conventions of the dissertation (5.1): the inertial frame is North-East-Down (z down, gravity
``+g u3``), the body frame Forward-Right-Down, Euler angles z-y-x (``C = Rz(psi) Ry(theta)
Rx(phi)``). The state is ``x = [p (3), v (3), eta = (phi, theta, psi), omega (3)]`` with ``p``,
``v`` inertial and ``omega`` in the body frame; the input is ``u = [f, tau (3)]``, the total
thrust along ``-u3`` of the body and the body torques.

Drake's world is z up. The MultibodyPlant model (``models/quadrotor/quadrotor.urdf``) uses a
Forward-Left-Up body frame; :func:`quadrotor_state_from_plant` and
:func:`plant_pose_from_state` convert between the two with the rotation ``R_x(pi)``.

Physical parameters (:class:`QuadrotorParams`): a 1.0 kg, 0.40 m (motor to motor) frame in
'+' configuration with inertia ``diag(0.0095, 0.0095, 0.0186) kg m^2``, values typical of an
F330-class quadrotor with a 3S battery (the dissertation takes its quadrotor from its ref. [133]
without listing the values). The same numbers are in the URDF.

Examples
--------
>>> import numpy as np
>>> p = QuadrotorParams()
>>> x = np.zeros(12)
>>> xdot = quadrotor_dynamics(x, p.hover_input(), p)   # hover: no acceleration
>>> float(np.abs(xdot).max()) < 1e-12
True
>>> A, B = quadrotor_jacobians(x, p.hover_input(), p)
>>> A.shape, B.shape, round(float(A[3, 7]), 2)          # dvx/dtheta = -g at hover
((12, 12), (12, 4), -9.81)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError

__all__ = [
    "QuadrotorParams", "quadrotor_dynamics", "quadrotor_jacobians", "quadrotor_jacobians_closed_form",
    "quadrotor_linearization", "quadrotor_linearization_entries", "JACOBIAN_A_ENTRIES", "JACOBIAN_B_ENTRIES",
    "rotation_zyx",
    "euler_rate_matrix", "euler_from_rotation", "quadrotor_state_from_plant", "plant_pose_from_state",
    "rotor_mixer", "R_NED_FROM_WORLD", "N_X", "N_U", "POSITION", "VELOCITY", "ATTITUDE", "BODY_RATES",
    "HORIZONTAL", "DOWN", "V_HORIZONTAL", "V_DOWN", "ROLL", "PITCH", "YAW", "TILT", "YAW_RATE", "STATE_GROUPS", "THRUST", "TORQUE",
]

N_X, N_U = 12, 4
#: The state layout of (5.1), ``x = [p, v, eta, omega]`` (NED): named groups and entries.
POSITION, VELOCITY, ATTITUDE, BODY_RATES = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
HORIZONTAL, DOWN = slice(0, 2), 2                  # p_N, p_E and p_D (down: negative is up)
V_HORIZONTAL, V_DOWN = slice(3, 5), 5
ROLL, PITCH, YAW = 6, 7, 8                         # eta = (phi, theta, psi)
TILT = slice(6, 8)                                 # roll and pitch
YAW_RATE = 11                                      # omega_z (body z, down)
#: The state subsets of the task priorities (5.13): position, velocity, Euler angles, body rates.
STATE_GROUPS = {"p": POSITION, "v": VELOCITY, "e": ATTITUDE, "w": BODY_RATES}
#: The input layout ``u = [f, tau]``.
THRUST, TORQUE = 0, slice(1, 4)
#: R_x(pi): NED coordinates from Drake's z-up world coordinates (x forward, y left, z up).
R_NED_FROM_WORLD = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class QuadrotorParams:
    """Mass, inertia, geometry and actuator limits of the quadrotor.

    Attributes
    ----------
    mass : float
        ``m_q`` [kg].
    inertia : tuple of 3 float
        Principal moments of inertia ``J_q = diag(Jxx, Jyy, Jzz)`` [kg m^2].
    arm_length : float
        Centre to rotor axis [m] ('+' configuration: rotors on the body +-x and +-y axes).
    moment_ratio : float
        Rotor drag torque per unit thrust [m].
    gravity : float
        ``g`` [m/s^2] (9.81 as in chapter 5).
    thrust_max : float
        Largest total thrust [N] (``f`` is in ``[0, thrust_max]``).
    torque_max : tuple of 3 float
        Bounds ``|tau_i| <= torque_max[i]`` [N m].
    skid_height : float
        Height of the CoM above the lowest point of the landing skids [m] (URDF geometry).
    """

    mass: float = 1.0
    inertia: tuple = (0.0095, 0.0095, 0.0186)
    arm_length: float = 0.2
    moment_ratio: float = 0.016
    gravity: float = 9.81
    thrust_max: float = 20.0
    torque_max: tuple = (0.5, 0.5, 0.1)
    skid_height: float = 0.08

    def __post_init__(self):
        if not (self.mass > 0 and len(self.inertia) == 3 and min(self.inertia) > 0):
            raise DimensionError(f"QuadrotorParams: mass and 3 inertias must be > 0, got {self.mass}, {self.inertia}")

    @property
    def J(self) -> np.ndarray:
        """The inertia matrix ``J_q`` (3, 3)."""
        return np.diag(np.asarray(self.inertia, float))

    def hover_input(self) -> np.ndarray:
        """``u_c = [m g, 0, 0, 0]``, the initial input of chapter 5."""
        return np.array([self.mass * self.gravity, 0.0, 0.0, 0.0])

    def input_bounds(self):
        """``(u_min, u_max)`` as arrays of 4."""
        t = np.asarray(self.torque_max, float)
        return np.concatenate([[0.0], -t]), np.concatenate([[self.thrust_max], t])


def _check(x, u):
    if np.shape(x) != (N_X,):
        raise DimensionError(f"quadrotor state: expected shape ({N_X},), got {np.shape(x)}")
    if np.shape(u) != (N_U,):
        raise DimensionError(f"quadrotor input: expected shape ({N_U},), got {np.shape(u)}")


def rotation_zyx(eta) -> np.ndarray:
    """``C(eta) = Rz(psi) Ry(theta) Rx(phi)`` for ``eta = (phi, theta, psi)``; any scalar type."""
    phi, th, psi = eta[0], eta[1], eta[2]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def euler_rate_matrix(eta) -> np.ndarray:
    """``E^{-1}(eta)``, the map from body rates ``omega`` to Euler-angle rates (z-y-x)."""
    phi, th = eta[0], eta[1]
    cf, sf, ct, tt = np.cos(phi), np.sin(phi), np.cos(th), np.tan(th)
    return np.array([[1.0 + 0 * phi, sf * tt, cf * tt], [0 * phi, cf, -sf], [0 * phi, sf / ct, cf / ct]])


def quadrotor_dynamics(x, u, params: QuadrotorParams | None = None) -> np.ndarray:
    """The right-hand side ``f(x, u)`` of (5.1) for float, AutoDiffXd or symbolic entries.

    Parameters
    ----------
    x : array_like, shape (12,)
        ``[p, v, eta, omega]`` (NED, z-y-x Euler angles, body rates).
    u : array_like, shape (4,)
        ``[f, tau_x, tau_y, tau_z]``.
    params : QuadrotorParams, optional

    Returns
    -------
    numpy.ndarray, shape (12,)
        Of the scalar type of the arguments (``dtype=object`` for AutoDiffXd / Expression).
    """
    p = QuadrotorParams() if params is None else params
    x, u = np.asarray(x), np.asarray(u)
    _check(x, u)
    v, eta, w = x[VELOCITY], x[ATTITUDE], x[BODY_RATES]
    C = rotation_zyx(eta)
    acc = -(u[0] / p.mass) * C[:, 2]
    acc = acc + np.array([0.0, 0.0, p.gravity])
    eta_dot = euler_rate_matrix(eta) @ w
    J = np.asarray(p.inertia, dtype=w.dtype if w.dtype == object else float)
    Jw = J * w
    cross = np.array([w[1] * Jw[2] - w[2] * Jw[1], w[2] * Jw[0] - w[0] * Jw[2], w[0] * Jw[1] - w[1] * Jw[0]])
    w_dot = np.array([(u[k + 1] - cross[k]) * (1.0 / float(p.inertia[k])) for k in range(3)])
    return np.concatenate([v, acc, eta_dot, w_dot])


def quadrotor_jacobians(x, u, params: QuadrotorParams | None = None):
    """``(df/dx, df/du)`` of (5.1) at ``(x, u)`` by Drake forward-mode AutoDiff.

    Returns
    -------
    A : numpy.ndarray, shape (12, 12)
    B : numpy.ndarray, shape (12, 4)
    """
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    x, u = np.asarray(x, float), np.asarray(u, float)
    _check(x, u)
    z = InitializeAutoDiff(np.concatenate([x, u])).ravel()
    G = ExtractGradient(quadrotor_dynamics(z[:N_X], z[N_X:], params))
    return G[:, :N_X], G[:, N_X:]


def quadrotor_jacobians_closed_form(x, u, params: QuadrotorParams | None = None):
    """``(df/dx, df/du)`` of (5.1) in closed form (floats only): the LMPC's per-step linearization.

    The same derivatives as :func:`quadrotor_jacobians` (Drake AutoDiff, the reference it is
    tested against to 1e-12), at a fraction of the cost: no AutoDiffXd object arrays.
    """
    _, A, B = quadrotor_linearization(x, u, params)
    return A, B


#: Flat (row-major) indices of the nonzero entries of ``df/dx`` (12 x 12) and ``df/du`` (12 x 4) in
#: the order :func:`quadrotor_linearization_entries` lists them (after the 12 entries of ``f``).
JACOBIAN_A_ENTRIES = (3, 16, 29, 42, 43, 44, 54, 55, 56, 66, 67, 78, 79, 81, 82, 83, 90, 94, 95, 102, 103, 106, 107,
                      118, 119, 129, 131, 141, 142)
JACOBIAN_B_ENTRIES = (12, 16, 20, 37, 42, 47)


def quadrotor_linearization_entries(x, u, params: QuadrotorParams | None = None) -> list:
    """``f`` (12) of (5.1) at ``(x, u)`` and the structurally nonzero entries of ``df/dx`` and
    ``df/du`` (at :data:`JACOBIAN_A_ENTRIES`, :data:`JACOBIAN_B_ENTRIES`) as one list of floats, from
    one set of trigonometric values (for a caller that writes them into its own buffers)."""
    p = QuadrotorParams() if params is None else params
    _check(x, u)
    _, _, _, v0, v1, v2, phi, th, psi, w0, w1, w2 = (x.tolist() if isinstance(x, np.ndarray) else
                                                     [float(t) for t in x])
    u0, u1, u2, u3 = u.tolist() if isinstance(u, np.ndarray) else [float(t) for t in u]
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    tt, ict = st / ct, 1.0 / ct
    mass = p.mass
    J0, J1, J2 = (float(j) for j in p.inertia)          # w_dot_k = (tau_k - (w x J w)_k) / J_k
    c20, c21, c22 = cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf     # third column of C(eta)
    k = -u0 / mass                                       # acc = k C[:, 2] + g e3
    r1, r2 = sf * w1 + cf * w2, cf * w1 - sf * w2
    return [v0, v1, v2, k * c20, k * c21, k * c22 + p.gravity, w0 + r1 * tt, r2, r1 * ict,
            (u1 - (J2 - J1) * w1 * w2) / J0, (u2 - (J0 - J2) * w2 * w0) / J1, (u3 - (J1 - J0) * w0 * w1) / J2,
            # df/dx: d p / d v; d v_dot / d (phi, theta, psi); d eta_dot / d (phi, theta), / d omega; d omega_dot
            1.0, 1.0, 1.0,
            k * (-cp * st * sf + sp * cf), k * cp * ct * cf, k * (-sp * st * cf + cp * sf),
            k * (-sp * st * sf - cp * cf), k * sp * ct * cf, k * c20, k * (-ct * sf), k * (-st * cf),
            r2 * tt, r1 * ict * ict, 1.0, sf * tt, cf * tt, -r1, cf, -sf, r2 * ict, r1 * st * ict * ict, sf * ict,
            cf * ict, -(J2 - J1) * w2 / J0, -(J2 - J1) * w1 / J0, -(J0 - J2) * w2 / J1, -(J0 - J2) * w0 / J1,
            -(J1 - J0) * w1 / J2, -(J1 - J0) * w0 / J2,
            # df/du: d v_dot / d thrust, d omega_dot / d tau
            -c20 / mass, -c21 / mass, -c22 / mass, 1.0 / J0, 1.0 / J1, 1.0 / J2]


def quadrotor_linearization(x, u, params: QuadrotorParams | None = None):
    """``(f, df/dx, df/du)`` of (5.1) at ``(x, u)`` in closed form (floats only), sharing one set
    of trigonometric values: the right-hand side of :func:`quadrotor_dynamics` and the Jacobians of
    :func:`quadrotor_jacobians` (both tested against those references), from
    :func:`quadrotor_linearization_entries`."""
    v = quadrotor_linearization_entries(np.asarray(x, float), np.asarray(u, float), params)
    nA = len(JACOBIAN_A_ENTRIES)
    A, B = np.zeros(N_X * N_X), np.zeros(N_X * N_U)
    A.put(JACOBIAN_A_ENTRIES, v[N_X:N_X + nA])
    B.put(JACOBIAN_B_ENTRIES, v[N_X + nA:])
    return np.array(v[:N_X]), A.reshape(N_X, N_X), B.reshape(N_X, N_U)


def euler_from_rotation(R) -> np.ndarray:
    """z-y-x Euler angles ``(phi, theta, psi)`` of a rotation matrix (theta in [-pi/2, pi/2])."""
    R = np.asarray(R, float)
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    return np.array([math.atan2(R[2, 1], R[2, 2]), theta, math.atan2(R[1, 0], R[0, 0])])


def quadrotor_state_from_plant(q, v) -> np.ndarray:
    """The NED state of (5.1) from a Drake floating body's ``q = [qw, qx, qy, qz, x, y, z]`` and
    ``v = [omega_W, v_W]`` (world frame, z up; body frame Forward-Left-Up)."""
    from pydrake.common.eigen_geometry import Quaternion

    q, v = np.asarray(q, float), np.asarray(v, float)
    if q.shape != (7,) or v.shape != (6,):
        raise DimensionError(f"floating body: expected q (7,) and v (6,), got {q.shape} and {v.shape}")
    R_WB = Quaternion(q[:4] / np.linalg.norm(q[:4])).rotation()
    S = R_NED_FROM_WORLD
    C = S @ R_WB @ S                                  # FRD body in NED
    omega_frd = S @ (R_WB.T @ v[:3])                  # body rates, FRD
    return np.concatenate([S @ q[4:7], S @ v[3:6], euler_from_rotation(C), omega_frd])  # POSITION .. BODY_RATES


def plant_pose_from_state(x):
    """``(R_WB, p_WB, omega_W, v_W)`` of the Drake floating body for an NED state of (5.1)."""
    x = np.asarray(x, float)
    if x.shape != (N_X,):
        raise DimensionError(f"quadrotor state: expected shape ({N_X},), got {x.shape}")
    S = R_NED_FROM_WORLD
    R_WB = S @ rotation_zyx(x[ATTITUDE]) @ S
    return R_WB, S @ x[POSITION], R_WB @ (S @ x[BODY_RATES]), S @ x[VELOCITY]


def rotor_mixer(params: QuadrotorParams | None = None) -> np.ndarray:
    """Gain (4, 4) from ``u = [f, tau]`` of (5.1) (FRD torques) to the four rotor thrusts.

    Rotors 1-4 sit on the Forward-Left-Up body axes +x, +y, -x, -y and spin alternately, rotor 1
    clockwise seen from above (drag torque ``+moment_ratio * thrust`` about the body z-up axis for
    rotors 1 and 3, minus for 2 and 4), as in the URDF and the Drake ``Propeller`` setup.
    """
    p = QuadrotorParams() if params is None else params
    L, k = p.arm_length, p.moment_ratio
    # [f, tau_x, tau_y, tau_z] in FLU from thrusts T1..T4
    M = np.array([[1.0, 1.0, 1.0, 1.0], [0.0, L, 0.0, -L], [-L, 0.0, L, 0.0], [k, -k, k, -k]])
    return np.linalg.solve(M, np.diag([1.0, 1.0, -1.0, -1.0]))  # FRD torques -> FLU torques first
