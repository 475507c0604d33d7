"""The rover of chapter 5: planar differential-drive dynamics (5.2) and its MultibodyPlant coupling.

State ``x_r = [p_x, p_y, Psi, v_x, w_z]`` (NED position on the ground, heading about the down
axis, forward speed and yaw rate in the body frame); input ``u_r = [f_r1, f_r2]``, the traction
forces of the right and the left wheel sets, acting along the body x axis at ``r_1 = [0, b, 0]``
and ``r_2 = [0, -b, 0]`` (Forward-Right-Down body), so ``J w_z' = b (f_r2 - f_r1)``.

In MultibodyPlant (``models/rover/rover.urdf``) the rover body moves on three actuated joints
(prismatic x, prismatic y, revolute z about the world's up axis). (5.2) assumes rolling without
side slip; the plant enforces it approximately with a stiff lateral tyre force
``-c_lat v_lateral`` (:func:`rover_generalized_forces`), the model of the wheels' side grip.

Examples
--------
>>> import numpy as np
>>> xdot = rover_dynamics(np.array([0.0, 0.0, 0.0, 0.5, 0.0]), np.array([0.1, 0.1]))
>>> xdot.tolist()
[0.5, 0.0, 0.0, 0.2, 0.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError

__all__ = ["RoverParams", "rover_dynamics", "rover_jacobians", "rover_state_from_plant",
           "rover_generalized_forces", "N_XR", "N_UR", "ROVER_POSITION", "ROVER_HEADING", "ROVER_SPEED",
           "ROVER_YAW_RATE", "ROVER_JOINTS"]

N_XR, N_UR = 5, 2
#: The state layout of (5.2), ``x_r = [p_x, p_y, Psi, v_x, w_z]``.
ROVER_POSITION, ROVER_HEADING, ROVER_SPEED, ROVER_YAW_RATE = slice(0, 2), 2, 3, 4
#: The rover's joints in the MultibodyPlant model (x, y, yaw; z-up world).
ROVER_JOINTS = ("rover_x", "rover_y", "rover_yaw")


@dataclass(frozen=True)
class RoverParams:
    """Rover mass, inertia and geometry (chapter 5: ``m_r = 1 kg``, ``J_r = diag(0.1) kg m^2``).

    Attributes
    ----------
    mass, inertia_z : float
        ``m_r`` [kg] and ``J_r`` about the vertical axis [kg m^2].
    half_track : float
        ``b``, lateral distance of each wheel set from the centre [m].
    lateral_damping : float
        ``c_lat`` [N s/m] of the side-grip force in the MultibodyPlant model.
    deck_height : float
        Height of the deck's top surface above the ground [m] (URDF geometry).
    deck_size : tuple of 2 float
        Deck length and width [m].
    force_max : float
        ``|f_r,i| <= force_max`` [N].
    """

    mass: float = 1.0
    inertia_z: float = 0.1
    half_track: float = 0.2
    lateral_damping: float = 200.0
    deck_height: float = 0.15
    deck_size: tuple = (0.6, 0.5)
    force_max: float = 5.0


def rover_dynamics(x, u, params: RoverParams | None = None) -> np.ndarray:
    """The right-hand side of (5.2) for float, AutoDiffXd or symbolic entries.

    Parameters
    ----------
    x : array_like, shape (5,)
        ``[p_x, p_y, Psi, v_x, w_z]``.
    u : array_like, shape (2,)
        ``[f_r1 (right), f_r2 (left)]``.
    params : RoverParams, optional
    """
    p = RoverParams() if params is None else params
    x, u = np.asarray(x), np.asarray(u)
    if x.shape != (N_XR,) or u.shape != (N_UR,):
        raise DimensionError(f"rover: expected x ({N_XR},) and u ({N_UR},), got {x.shape} and {u.shape}")
    psi, vx, wz = x[2], x[3], x[4]
    return np.array([np.cos(psi) * vx, np.sin(psi) * vx, wz, (u[0] + u[1]) / p.mass,
                     p.half_track * (u[1] - u[0]) / p.inertia_z])


def rover_jacobians(x, u, params: RoverParams | None = None):
    """``(df/dx (5, 5), df/du (5, 2))`` of (5.2) by Drake AutoDiff."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    z = InitializeAutoDiff(np.concatenate([np.asarray(x, float), np.asarray(u, float)])).ravel()
    G = ExtractGradient(rover_dynamics(z[:N_XR], z[N_XR:], params))
    return G[:, :N_XR], G[:, N_XR:]


def rover_state_from_plant(q, v) -> np.ndarray:
    """(5.2)'s NED state from the plant's joint positions ``q = [x, y, yaw]`` (z-up world) and rates."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    if q.shape != (3,) or v.shape != (3,):
        raise DimensionError(f"rover joints: expected q (3,) and v (3,), got {q.shape} and {v.shape}")
    c, s = math.cos(q[2]), math.sin(q[2])
    return np.array([q[0], -q[1], -q[2], c * v[0] + s * v[1], -v[2]])


def rover_generalized_forces(q, v, u, params: RoverParams | None = None) -> np.ndarray:
    """Joint forces ``[F_x, F_y, tau_z]`` (z-up world) of the traction forces ``u`` and side grip.

    The traction ``f_r1 + f_r2`` acts along the body's forward axis, the yaw torque is
    ``b (f_r1 - f_r2)`` about the up axis (``b (f_r2 - f_r1)`` about down, as in (5.2)), and the
    lateral tyre force ``-c_lat v_lat`` opposes side slip.
    """
    p = RoverParams() if params is None else params
    c, s = math.cos(q[2]), math.sin(q[2])
    v_lat = -s * v[0] + c * v[1]
    f_fwd, f_lat = u[0] + u[1], -p.lateral_damping * v_lat
    return np.array([c * f_fwd - s * f_lat, s * f_fwd + c * f_lat, p.half_track * (u[0] - u[1])])
