"""The walking loop's outer layer: commanded speed and turning rate -> the planner's velocity reference.

The planner of 6.3 tracks a body-frame velocity ``u_B,ref``; a user commands a walk in the world:
a forward speed along a path and a turning rate (a straight line, or a circle of radius
``speed / yaw_rate``). At every phase start :class:`HeadingTracker` turns the command and the
measured state (CoM position, yaw) into

- the commanded heading ``psi_cmd(t) = psi_0 + yaw_rate t`` and the heading target
  ``psi_target = psi_cmd + clip(steer_gain * e)``, which the walking loop's yaw servo and the force
  QP's yaw term track: the cross-track error ``e`` of the CoM from the reference path turns the
  walk back towards the path (the contact QP cannot walk sideways: its capture margin makes
  every step reverse the sway, so the path is held through the heading);
- the planner's body-frame velocity reference: the speed along ``h(psi_target)``, plus an optional
  lateral velocity ``-lateral_gain * e``, rotated into the level frame of the measured yaw (the
  walk studies use 0.5 /s: the steps do not follow it directly, but after lateral pushes the drift
  per step is halved);
- an integral correction of the speed (ours): the LIPM of the contact QP is not the robot (the swing
  leg's momentum, the body's rotation), so the speed the planner achieves differs from the one it
  plans; the measured mean velocity of the last step along the path corrects the reference by
  ``speed_integral_gain`` times the summed error (clamped to ``speed_integral_limit``);
- a start-up ramp (ours, ``speed_ramp_s``): the path is travelled with the arc length
  ``s(t) = speed tau(t)``, ``tau' = 3 x^2 - 2 x^3`` (``x = t / T``) for ``t < T`` and ``tau = t - T / 2``
  after, so the commanded speed rises from rest over ``T`` with no step in the acceleration and the
  heading turns with the arc length (the same circle). From rest a full-speed command makes the first steps accelerate the body hard with a
  point foot beside the CoM: the fore-aft and lateral forces of those steps are a yaw moment that
  the yaw servo only damps out over several seconds.

Angles: yaw ``psi`` about the F_I y axis (up); the body x axis points along
``h(psi) = (cos psi, -sin psi)`` in the F_I (x, z) plane and the body z axis along
``n(psi) = (sin psi, cos psi)``.

Examples
--------
>>> tr = HeadingTracker(GaitCommand(speed=0.1, yaw_rate=0.1))
>>> ref = tr.update(0.0, [0.0, 0.0], 0.0)
>>> [round(float(v), 3) for v in ref.u_body]
[0.1, 0.0, 0.0]
>>> p = tr.reference_position(np.pi / 0.1)     # half a circle of radius 1 m: 2 m to the left
>>> [round(float(v), 6) for v in p]
[0.0, -2.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError

__all__ = ["GaitCommand", "PhaseReference", "HeadingTracker", "heading_vector", "lateral_vector", "wrap_angle"]


def wrap_angle(a: float) -> float:
    """An angle in [-pi, pi)."""
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def heading_vector(psi: float) -> np.ndarray:
    """The body x axis at yaw ``psi`` in the F_I (x, z) plane."""
    return np.array([np.cos(psi), -np.sin(psi)])


def lateral_vector(psi: float) -> np.ndarray:
    """The body z axis at yaw ``psi`` in the F_I (x, z) plane."""
    return np.array([np.sin(psi), np.cos(psi)])


@dataclass(frozen=True)
class GaitCommand:
    """What the user commands, and the outer loop's gains.

    Attributes
    ----------
    speed : float
        Forward speed along the path [m/s].
    yaw_rate : float
        Turning rate [rad/s] (positive: towards the body's -z, the left leg); 0: a straight line.
    steer_gain : float
        Cross-track error to heading correction [rad/m] (0: the path is not held, only the heading).
    steer_limit : float
        Largest heading correction [rad].
    lateral_gain : float
        Cross-track error to lateral velocity [1/s] (default 0: see the module docstring).
    lateral_limit : float
        Largest lateral velocity the path feedback commands [m/s].
    speed_integral_gain : float
        Per-step gain of the integral speed correction (0: off).
    speed_integral_limit : float
        Largest correction of the speed [m/s].
    speed_ramp_s : float
        Duration of the start-up ramp of the speed [s] (0: full speed from t = 0).
    """

    speed: float = 0.1
    yaw_rate: float = 0.0
    steer_gain: float = 0.5
    steer_limit: float = 0.05
    lateral_gain: float = 0.0
    lateral_limit: float = 0.05
    speed_integral_gain: float = 0.5
    speed_integral_limit: float = 0.1
    speed_ramp_s: float = 0.0

    def __post_init__(self):
        for name in ("steer_gain", "steer_limit", "lateral_gain", "lateral_limit", "speed_integral_gain",
                     "speed_integral_limit", "speed_ramp_s"):
            if not getattr(self, name) >= 0:
                raise DimensionError(f"GaitCommand.{name}: must be >= 0, got {getattr(self, name)}")

    @property
    def radius(self) -> float:
        """Radius of the commanded circle [m] (inf for a straight line)."""
        return float("inf") if self.yaw_rate == 0 else abs(self.speed / self.yaw_rate)


@dataclass(frozen=True)
class PhaseReference:
    """The outer loop's output at a phase start.

    Attributes
    ----------
    u_body : ndarray (3,)
        The planner's velocity reference in the level body frame ``[x, y, z]`` (y = 0).
    psi_ref, psi_dot_ref : float
        Heading target [rad] (the commanded heading plus the path steering) and its rate [rad/s].
    psi_cmd : float
        The commanded heading [rad].
    cross_track_m : float
        Signed distance of the CoM from the reference path along ``n(psi_ref)``.
    speed_correction_mps : float
        The integral correction added to the commanded speed.
    measured_speed_mps : float or None
        Mean velocity along the path over the last step (None at the first phase).
    """

    u_body: np.ndarray
    psi_ref: float
    psi_dot_ref: float
    psi_cmd: float
    cross_track_m: float
    speed_correction_mps: float
    measured_speed_mps: float | None


class HeadingTracker:
    """Reference path and heading of a :class:`GaitCommand`, and the per-phase velocity reference.

    Parameters
    ----------
    command : GaitCommand
    start_xz : array (2,)
        Start of the reference path in F_I (x, z) (the CoM at t = 0).
    psi0 : float
        Initial heading [rad].
    """

    def __init__(self, command: GaitCommand, start_xz=(0.0, 0.0), psi0: float = 0.0):
        self.c = command
        self.start = _xz(start_xz, "start_xz")
        self.psi0 = float(psi0)
        self._integral = 0.0
        self._steer = 0.0
        self._last = None          # (t, com_xz, psi_cmd) of the previous update

    def ramp(self, t: float) -> tuple[float, float]:
        """``(tau(t), tau'(t))``: the time the path has been travelled at full speed, and its rate
        (the fraction of the commanded speed and turning rate at t; see ``speed_ramp_s``)."""
        T, t = self.c.speed_ramp_s, float(t)
        if T <= 0 or t >= T:
            return t - 0.5 * T if T > 0 else t, 1.0
        x = max(t, 0.0) / T
        return T * (x ** 3 - 0.5 * x ** 4), x * x * (3.0 - 2.0 * x)

    def commanded_heading(self, t: float) -> float:
        """``psi_cmd(t) = psi_0 + yaw_rate tau(t)`` (``tau = t`` without a ramp)."""
        return self.psi0 + self.c.yaw_rate * self.ramp(t)[0]

    def heading(self, t: float) -> tuple[float, float]:
        """``(psi_target(t), psi_dot_ref)``: the commanded heading plus the steering of the last update."""
        return self.commanded_heading(t) + self._steer, self.c.yaw_rate * self.ramp(t)[1]

    def reference_position(self, t: float) -> np.ndarray:
        """Point of the reference path at time t: the start plus the integral of ``speed h(psi_ref)``."""
        w, v, p0 = self.c.yaw_rate, self.c.speed, self.psi0
        tau = self.ramp(t)[0]
        if abs(w) < 1e-12:
            return self.start + v * tau * heading_vector(p0)
        return self.start + v / w * np.array([np.sin(p0 + w * tau) - np.sin(p0), np.cos(p0 + w * tau) - np.cos(p0)])

    def cross_track(self, t: float, com_xz) -> float:
        """Signed distance of ``com_xz`` from the reference path at time t, along ``n(psi_ref)``."""
        return float((_xz(com_xz, "com_xz") - self.reference_position(t)) @ lateral_vector(self.commanded_heading(t)))

    def anchor(self, t: float, xz) -> float:
        """Move the reference path sideways (along ``n(psi_cmd(t))``) so that it passes through ``xz`` at
        time t; returns the shift [m]. The walking loop anchors it on the feet's midpoint at the
        first touchdown (the gait's own centre line), not on the initial posture."""
        d = self.cross_track(t, xz)
        self.start = self.start + d * lateral_vector(self.commanded_heading(t))
        return d

    def update(self, t: float, com_xz, psi: float, line_xz=None) -> PhaseReference:
        """The velocity reference of the phase starting at ``t`` from the measured CoM and yaw.

        ``line_xz``: the point whose cross-track error steers (default the CoM). The walking loop
        passes the midpoint of the two feet at touchdown: the CoM sways +-2-3 cm about the walking
        line every step, and steering on it would turn the heading back and forth with the sway.
        """
        com = _xz(com_xz, "com_xz")
        c = self.c
        tau, frac = self.ramp(t)
        psi_cmd, psi_dot = self.commanded_heading(t), c.yaw_rate * frac
        measured = None
        if self._last is not None and t > self._last[0]:
            t1, com1, psi1 = self._last
            measured = float((com - com1) @ heading_vector(0.5 * (psi1 + psi_cmd)) / (t - t1))
            if c.speed_integral_gain > 0:
                lim = c.speed_integral_limit / c.speed_integral_gain
                v_cmd = c.speed * (tau - self.ramp(t1)[0]) / (t - t1)     # the commanded mean speed of the step
                self._integral = float(np.clip(self._integral + (v_cmd - measured), -lim, lim))
        self._last = (float(t), com, psi_cmd)
        corr = c.speed_integral_gain * self._integral
        e = self.cross_track(t, com if line_xz is None else _xz(line_xz, "line_xz"))
        self._steer = float(np.clip(c.steer_gain * e, -c.steer_limit, c.steer_limit))
        psi_ref = psi_cmd + self._steer
        u_lat = float(np.clip(-c.lateral_gain * e, -c.lateral_limit, c.lateral_limit))
        u_world = (c.speed * frac + corr) * heading_vector(psi_ref) + u_lat * lateral_vector(psi_ref)
        u_body = np.array([u_world @ heading_vector(psi), 0.0, u_world @ lateral_vector(psi)])
        return PhaseReference(u_body, psi_ref, psi_dot, psi_cmd, e, corr, measured)


def _xz(x, name: str) -> np.ndarray:
    x = np.asarray(x, float).reshape(-1)
    if x.size != 2:
        raise DimensionError(f"HeadingTracker: {name} expected 2 entries (F_I x, z), got {x.size}")
    return x
