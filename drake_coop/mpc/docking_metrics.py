"""Docking judged in the physics simulation: from logged plant states and contact samples.

The quadrotor has docked at ``t*`` when, during ``[t*, t* + dwell]``, the deck carries its
weight (quadrotor-deck normal force at least ``weight_fraction m g``), its speed relative to the
rover stays below ``speed_tol`` and its CoM stays over the deck (horizontal offset from the deck
centre below ``radius_tol``). ``time_to_dock_s`` is the first such ``t*``.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0, 2, 101)
>>> xq = np.zeros((101, 12)); xq[:, 2] = -0.23; xr = np.zeros((101, 5))
>>> contact = np.column_stack([t, np.full(101, 1e-4), np.full(101, 9.81), np.zeros(101)])
>>> m = docking_metrics(t, xq, xr, contact, dock_z=-0.23, mass=1.0)
>>> m["docked"], m["time_to_dock_s"], m["penetration_m"]
(True, 0.0, 0.0001)
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.plants.quadrotor import DOWN, HORIZONTAL, N_X, PITCH, POSITION, ROLL, VELOCITY
from drake_coop.plants.rover import N_XR, ROVER_HEADING, ROVER_POSITION, ROVER_SPEED

__all__ = ["relative_states", "docking_metrics", "percentiles_ms", "CONTACT_TIME", "CONTACT_DEPTH", "CONTACT_FORCE",
           "CONTACT_GROUND_DEPTH"]

#: Columns of a contact sample: time, deepest quadrotor-deck penetration, quadrotor-deck normal
#: force, deepest quadrotor-ground penetration.
CONTACT_TIME, CONTACT_DEPTH, CONTACT_FORCE, CONTACT_GROUND_DEPTH = 0, 1, 2, 3


def relative_states(xq, xr, dock_z: float):
    """Relative position ``p_q - p_dock`` (N, 3) and velocity ``v_q - v_r`` (N, 3), NED."""
    xq, xr = np.asarray(xq, float), np.asarray(xr, float)
    p_dock = np.column_stack([xr[:, ROVER_POSITION], np.full(len(xr), dock_z)])
    psi, v = xr[:, ROVER_HEADING], xr[:, ROVER_SPEED]
    v_r = np.column_stack([np.cos(psi) * v, np.sin(psi) * v, np.zeros(len(xr))])
    return xq[:, POSITION] - p_dock, xq[:, VELOCITY] - v_r


def percentiles_ms(samples) -> dict:
    """``{median, p95, max, n}`` of a list of milliseconds (NaN when empty)."""
    a = np.asarray(samples, float)
    if a.size == 0:
        return {"median": math.nan, "p95": math.nan, "max": math.nan, "n": 0}
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max()), "n": int(a.size)}


def docking_metrics(t, xq, xr, contact, dock_z: float, mass: float, gravity: float = 9.81, dwell: float = 0.5,
                    speed_tol: float = 0.05, radius_tol: float = 0.15, weight_fraction: float = 0.9) -> dict:
    """Docking outcome from logs.

    Parameters
    ----------
    t : array_like (N,)
        Log times.
    xq, xr : array_like (N, 12), (N, 5)
        Quadrotor and rover NED states at ``t``.
    contact : array_like (K, 4)
        ``(time, deepest quadrotor-deck penetration, quadrotor-deck normal force, deepest
        quadrotor-ground penetration)`` samples.
    dock_z : float
        Touchdown height of the CoM (NED).
    mass, gravity : float
    dwell, speed_tol, radius_tol, weight_fraction : float
        The docking criterion (see the module docstring).

    Returns
    -------
    dict
        ``docked``, ``time_to_dock_s``, ``final_position_error_m`` (norm) and
        ``final_relative_position_m`` (NED vector), ``touchdown_time_s``,
        ``touchdown_relative_speed_mps`` (norm of the relative velocity at first contact) and
        ``touchdown_vertical_speed_mps``, ``max_tilt_deg``, ``penetration_m``,
        ``ground_contact`` (bool), ``final_relative_speed_mps``.
    """
    t = np.asarray(t, float)
    xq, xr, c = np.asarray(xq, float), np.asarray(xr, float), np.asarray(contact, float)
    if xq.shape != (t.size, N_X) or xr.shape != (t.size, N_XR) or c.ndim != 2 or c.shape[1] != 4:
        raise DimensionError(f"docking_metrics: expected t (N,), xq (N, 12), xr (N, 5), contact (K, 4); "
                             f"got {t.shape}, {xq.shape}, {xr.shape}, {c.shape}")
    rel_p, rel_v = relative_states(xq, xr, dock_z)
    tilt = np.degrees(np.arccos(np.clip(np.cos(xq[:, ROLL]) * np.cos(xq[:, PITCH]), -1.0, 1.0)))
    # contact force at the log times (latest contact sample at or before each log time)
    k = np.clip(np.searchsorted(c[:, CONTACT_TIME], t, side="right") - 1, 0, len(c) - 1) if len(c) else None
    force = c[k, CONTACT_FORCE] if len(c) else np.zeros(t.size)
    ok = (force >= weight_fraction * mass * gravity) & (np.linalg.norm(rel_v, axis=1) <= speed_tol) \
        & (np.hypot(*rel_p[:, HORIZONTAL].T) <= radius_tol)
    time_to_dock = math.nan
    n_dwell = max(1, int(round(dwell / max(np.median(np.diff(t)), 1e-9)))) if t.size > 1 else 1
    run = 0
    for i, flag in enumerate(ok):
        run = run + 1 if flag else 0
        if run >= n_dwell:
            time_to_dock = float(t[i - n_dwell + 1])
            break
    first = np.nonzero(c[:, CONTACT_FORCE] > 0)[0] if len(c) else np.array([], int)
    if first.size:
        t_td = float(c[first[0], CONTACT_TIME])
        j = max(int(np.searchsorted(t, t_td, side="right")) - 1, 0)
        v_td = rel_v[j]
    else:
        t_td, v_td = math.nan, np.full(3, math.nan)
    return {
        "docked": bool(math.isfinite(time_to_dock)),
        "time_to_dock_s": time_to_dock,
        "final_position_error_m": float(np.linalg.norm(rel_p[-1])),
        "final_relative_position_m": rel_p[-1].tolist(),
        "final_relative_speed_mps": float(np.linalg.norm(rel_v[-1])),
        "touchdown_time_s": t_td,
        "touchdown_relative_speed_mps": float(np.linalg.norm(v_td)),
        "touchdown_vertical_speed_mps": float(v_td[DOWN]),
        "max_tilt_deg": float(tilt.max()) if tilt.size else math.nan,
        "penetration_m": float(c[:, CONTACT_DEPTH].max()) if len(c) else 0.0,
        "ground_contact": bool(len(c) and c[:, CONTACT_GROUND_DEPTH].max() > 0),
    }
