"""References for the docking MPCs: the neighbour's (rover's) state as a quadrotor target, its
extrapolation over a horizon, and the "line segments" through an NMPC trajectory (section 5.2.4).

Examples
--------
>>> import numpy as np
>>> x_r = np.array([1.0, 2.0, 0.0, 0.5, 0.0])
>>> rover_target_state(x_r, dock_z=-0.23)[[0, 1, 2, 3]].tolist()
[1.0, 2.0, -0.23, 0.5]
>>> rover_horizon(x_r, 0.1, 2)[:, 0].round(3).tolist()
[1.0, 1.05, 1.1]
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.plants.quadrotor import DOWN, HORIZONTAL, N_X, POSITION, V_HORIZONTAL, VELOCITY, YAW, YAW_RATE
from drake_coop.plants.rover import N_XR, ROVER_HEADING, ROVER_POSITION, ROVER_SPEED, ROVER_YAW_RATE

__all__ = ["rover_target_state", "rover_horizon", "target_horizon", "segments_reference", "wrap_angle",
           "align_yaw"]


def wrap_angle(a):
    """Angle(s) wrapped to ``[-pi, pi)``."""
    return (np.asarray(a, float) + math.pi) % (2 * math.pi) - math.pi


def rover_target_state(x_r, dock_z: float) -> np.ndarray:
    """The quadrotor state (5.1) of "sitting on the rover": ``xhat_j`` of the tasks (5.13).

    Position over the rover at the docking height ``dock_z`` (NED, negative is up), the rover's
    inertial velocity, level attitude with the rover's heading, and its yaw rate.
    """
    x_r = np.asarray(x_r, float)
    if x_r.shape != (N_XR,):
        raise DimensionError(f"rover state: expected shape ({N_XR},), got {x_r.shape}")
    psi, vx = x_r[ROVER_HEADING], x_r[ROVER_SPEED]
    x = np.zeros(N_X)
    x[HORIZONTAL], x[DOWN] = x_r[ROVER_POSITION], dock_z
    x[V_HORIZONTAL] = (math.cos(psi) * vx, math.sin(psi) * vx)
    x[YAW], x[YAW_RATE] = psi, x_r[ROVER_YAW_RATE]
    return x


def rover_horizon(x_r, dt: float, M: int) -> np.ndarray:
    """Rover states at ``t, t + dt, ..., t + M dt`` (M + 1, 5) assuming constant speed and yaw rate
    (Euler steps of (5.2) with zero traction: the neighbour's motion extrapolated as a line)."""
    x = np.asarray(x_r, float).copy()
    out = [x.copy()]
    for _ in range(int(M)):
        step = np.zeros(N_XR)
        psi, v = x[ROVER_HEADING], x[ROVER_SPEED]
        step[ROVER_POSITION], step[ROVER_HEADING] = (math.cos(psi) * v, math.sin(psi) * v), x[ROVER_YAW_RATE]
        x = x + dt * step
        out.append(x.copy())
    return np.array(out)


def target_horizon(x_r, dock_z: float, dt: float, M: int) -> np.ndarray:
    """Quadrotor targets (M + 1, 12) over the rover's extrapolated horizon."""
    return np.array([rover_target_state(xr, dock_z) for xr in rover_horizon(x_r, dt, M)])


def segments_reference(times, states, query) -> np.ndarray:
    """Line segments through trajectory points, sampled at ``query`` times.

    Piecewise-linear interpolation of every state component between the points ``(times,
    states)``; beyond the last point the position continues along the last point's velocity
    (``VELOCITY``) and the other components are held; before the first point it is held.

    Parameters
    ----------
    times : array_like, (K,)
        Increasing.
    states : array_like, (K, 12)
    query : array_like, (Q,)
    """
    t = np.asarray(times, float)
    X = np.asarray(states, float)
    q = np.asarray(query, float)
    if X.ndim != 2 or X.shape[0] != t.size or t.size < 1:
        raise DimensionError(f"segments_reference: {t.size} times for states of shape {X.shape}")
    out = np.column_stack([np.interp(q, t, X[:, k]) for k in range(X.shape[1])])
    late = q > t[-1]
    if np.any(late) and X.shape[1] == N_X:
        out[late, POSITION] = X[-1, POSITION] + np.outer(q[late] - t[-1], X[-1, VELOCITY])
    return out


def align_yaw(reference, yaw: float, index: int = YAW) -> np.ndarray:
    """Copy of ``reference`` whose yaw entries are shifted by multiples of 2 pi to lie within pi of
    ``yaw`` (so that ``x_ref - x`` is the short way round)."""
    ref = np.array(reference, float, copy=True)
    ref[..., index] = yaw + wrap_angle(ref[..., index] - yaw)
    return ref
