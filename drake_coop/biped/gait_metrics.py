"""Numbers of a walk from its logged samples: speed, heading, drift, foot slip, contact timing.

:func:`gait_metrics` reads the samples the closed loop on the plant logs
(:func:`drake_coop.systems.aslb_walk.walk_on_plant`) -- or any walk with the same arrays -- and
returns a :class:`GaitMetrics`. Definitions (F_I: x forward, y up, z to the right):

- ``velocity_second_half_mps``: base displacement along the reference heading ``h(psi_ref)``
  over the second half of the time walked, divided by that time (for a straight walk: the mean
  F_I x velocity; on a circle: the speed along it);
- ``heading_error_deg``: the largest ``|psi - psi_ref|`` over the walk; ``heading_error_after_start_deg``
  the same after ``start_s`` (the dissertation's initial posture puts the CoM 6.6 cm inside the
  first stance foot and 23.6 cm from the other: the first steps' sway yaws the body by up to
  ~6 deg at kp = 60 before the yaw servo brings it back);
- ``lateral_drift_m_per_step``: change of the cross-track error of the base from the reference
  path over the second half of the walk, per step walked in it (the start-up transient, where the
  dissertation's initial posture puts the CoM 9 cm beside the feet's centre line, is excluded;
  ``max_cross_track_m`` covers the whole walk);
- ``max_foot_slip_m``: horizontal travel of a loaded foot (normal force above 10 % of the
  weight in two consecutive samples), summed over each stance, the largest stance.

Examples
--------
>>> t = np.linspace(0.0, 2.0, 201)
>>> r = np.c_[0.1 * t, np.full_like(t, 0.35), 0.001 * t]
>>> m = gait_metrics(t, r, yaw=np.zeros_like(t), psi_ref=np.zeros_like(t), cross_track=r[:, 2],
...                  steps_walked=8)
>>> round(m.velocity_second_half_mps, 6), round(m.lateral_drift_m_per_step, 6)
(0.1, 0.00025)
>>> round(m.max_cross_track_m, 6)
0.002
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.biped.heading import heading_vector
from drake_coop.errors import DimensionError

__all__ = ["GaitMetrics", "gait_metrics", "foot_slip"]


@dataclass(frozen=True)
class GaitMetrics:
    """Summary of a walk (see the module docstring for the definitions).

    Attributes
    ----------
    time_walked_s : float
    steps_walked : int
    mean_velocity_mps, velocity_second_half_mps : float
        Along the reference heading, over the whole walk and over its second half.
    heading_error_deg, final_heading_error_deg : float
        Largest and last ``|psi - psi_ref|``.
    heading_error_after_start_deg : float
        Largest ``|psi - psi_ref|`` after ``start_s``.
    lateral_drift_m_per_step : float
    max_cross_track_m : float
        Largest distance of the base from the reference path.
    max_foot_slip_m : float or None
        None without contact samples.
    mean_yaw_rate_radps : float
        Yaw change over the second half divided by its time.
    """

    time_walked_s: float
    steps_walked: int
    mean_velocity_mps: float
    velocity_second_half_mps: float
    heading_error_deg: float
    final_heading_error_deg: float
    lateral_drift_m_per_step: float
    max_cross_track_m: float
    max_foot_slip_m: float | None
    mean_yaw_rate_radps: float
    heading_error_after_start_deg: float = 0.0


def foot_slip(normal_force: dict, feet: dict, weight: float) -> float:
    """Largest horizontal travel of a loaded foot over one stance [m].

    ``normal_force`` and ``feet`` map a leg to its per-sample normal force (n,) and foot position
    in F_I (n, 3); a foot is loaded when its normal force exceeds 10 % of ``weight``.
    """
    slips = []
    for leg, fn in normal_force.items():
        fn = np.asarray(fn, float)
        f = np.asarray(feet[leg], float)
        if f.shape != (fn.size, 3):
            raise DimensionError(f"foot_slip: feet[{leg!r}] expected shape ({fn.size}, 3), got {f.shape}")
        run = 0.0
        for i in range(1, fn.size):
            if fn[i] > 0.1 * weight and fn[i - 1] > 0.1 * weight:
                run += float(np.hypot(*(f[i, [0, 2]] - f[i - 1, [0, 2]])))
            elif run > 0:
                slips.append(run)
                run = 0.0
        if run > 0:
            slips.append(run)
    return float(max(slips)) if slips else 0.0


def gait_metrics(t, base_position, yaw, psi_ref, cross_track, steps_walked: int, normal_force=None, feet=None,
                 weight: float | None = None, start_s: float = 1.0) -> GaitMetrics:
    """The :class:`GaitMetrics` of logged samples.

    Parameters
    ----------
    t : array (n,)
        Sample times [s].
    base_position : array (n, 3)
        Base origin in F_I.
    yaw, psi_ref : array (n,)
        Measured yaw and its reference [rad].
    cross_track : array (n,)
        Signed distance of the base from the reference path [m].
    steps_walked : int
    normal_force, feet : dict, optional
        Per leg, normal force (n,) and foot position in F_I (n, 3), for the foot slip.
    weight : float, optional
        The robot's weight [N] (needed with ``normal_force``).
    start_s : float
        Samples before this time do not count for ``heading_error_after_start_deg``.
    """
    t = np.asarray(t, float).reshape(-1)
    n = t.size
    r = np.asarray(base_position, float).reshape(n, 3) if n else np.zeros((0, 3))
    yaw, psi_ref, e = (np.asarray(a, float).reshape(-1) for a in (yaw, psi_ref, cross_track))
    if not (yaw.size == psi_ref.size == e.size == n):
        raise DimensionError(f"gait_metrics: yaw, psi_ref, cross_track need {n} samples, got "
                             f"{yaw.size}, {psi_ref.size}, {e.size}")
    if n < 2:
        return GaitMetrics(0.0, int(steps_walked), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, None, 0.0)
    T = float(t[-1] - t[0])
    mid = 0.5 * (psi_ref[1:] + psi_ref[:-1])
    along = np.einsum("ij,ij->i", np.diff(r[:, [0, 2]], axis=0), np.array([heading_vector(p) for p in mid]))
    h = int(np.searchsorted(t, t[0] + T / 2))
    h = min(h, n - 2)
    v2 = float(along[h:].sum() / (t[-1] - t[h]))
    err = np.degrees(np.abs((yaw - psi_ref + np.pi) % (2 * np.pi) - np.pi))
    ok = t >= t[0] + start_s
    slip = None
    if normal_force is not None and feet is not None:
        if weight is None:
            raise DimensionError("gait_metrics: weight is needed with normal_force")
        slip = foot_slip(normal_force, feet, weight)
    half_steps = max(int(steps_walked), 1) * (t[-1] - t[h]) / T
    return GaitMetrics(T, int(steps_walked), float(along.sum() / T), v2, float(err.max()), float(err[-1]),
                       float((e[-1] - e[h]) / half_steps), float(np.abs(e).max()), slip,
                       float((np.unwrap(yaw)[-1] - np.unwrap(yaw)[h]) / (t[-1] - t[h])),
                       float(err[ok].max()) if ok.any() else 0.0)
