"""The selector of Fig. 5.1 and the follower's docking controller built on it.

Leader-follower topology: the rover (leader, agent j) drives on its own command; the quadrotor
(follower, agent i) receives the rover's state ``x_j(t-1)`` over the edge ``a_ij`` and nothing
else (local neighbour information only). The selector compares the distance
``e = ||p_j - p_i||`` with ``e_d``:

* ``e > e_d`` (and the NMPC enabled): the NMPC generates a trajectory towards the neighbour every
  ``M_u dt_nmpc`` seconds; its first ``M_u`` states ``x_nmpc`` become line segments over the
  LMPC's horizon, which the LMPC tracks;
* otherwise the LMPC tracks the neighbour's extrapolated state directly, with the approach
  constraint on. The switch is latched (once close, the follower stays in proximity mode).

The dissertation defines ``e`` as the *squared* distance but compares it with ``e_d = 2 m``; the
distance itself is used here. After touchdown (skids within ``touchdown_height`` of the deck) the
motors are cut and the vehicle rests on the deck.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.mpc.reference import align_yaw, rover_target_state, segments_reference, target_horizon
from drake_coop.plants.quadrotor import DOWN, HORIZONTAL, N_U, POSITION, YAW

__all__ = ["SelectorOptions", "Selector", "DockingController"]


@dataclass(frozen=True)
class SelectorOptions:
    """Selector and touchdown settings.

    Attributes
    ----------
    e_d : float
        Distance threshold [m] (Table 5.1b: 2 m).
    use_nmpc : bool
        False: LMPC only (case 1 of section 5.3).
    dock_z : float
        Touchdown height of the CoM in NED (negative: above the ground) = -(deck top + skid height).
    aim_depth : float
        The LMPC aims this far below the touchdown height [m], so that it presses onto the deck.
    touchdown_height, touchdown_radius : float
        Motors are cut when the CoM is within ``touchdown_height`` of the touchdown height and
        within ``touchdown_radius`` horizontally of the deck centre [m].
    """

    e_d: float = 2.0
    use_nmpc: bool = True
    dock_z: float = -0.23
    aim_depth: float = 0.03
    touchdown_height: float = 0.005
    touchdown_radius: float = 0.1


class Selector:
    """The decision of Fig. 5.1 (latched once the follower is within ``e_d``)."""

    def __init__(self, options: SelectorOptions | None = None):
        self.options = SelectorOptions() if options is None else options
        self.proximity = not self.options.use_nmpc

    def distance(self, x_i, x_j) -> float:
        """``||p_j - p_i||`` between the follower and its docking point over the rover."""
        target = rover_target_state(x_j, self.options.dock_z)
        return float(np.linalg.norm(target[POSITION] - np.asarray(x_i, float)[POSITION]))

    def update(self, x_i, x_j) -> str:
        """``"nmpc"`` or ``"lmpc"`` for the current states."""
        if not self.proximity and self.distance(x_i, x_j) <= self.options.e_d:
            self.proximity = True
        return "lmpc" if self.proximity else "nmpc"


class DockingController:
    """Follower controller: selector + NMPC (optional) + LMPC + touchdown, on local information.

    Parameters
    ----------
    lmpc : drake_coop.mpc.LinearMpc
    nmpc : drake_coop.mpc.nmpc.NonlinearMpc or None
    options : SelectorOptions
    """

    def __init__(self, lmpc, nmpc=None, options: SelectorOptions | None = None):
        self.lmpc, self.nmpc = lmpc, nmpc
        o = SelectorOptions() if options is None else options
        if nmpc is None and o.use_nmpc:
            o = SelectorOptions(**{**o.__dict__, "use_nmpc": False})
        self.options = o
        self.selector = Selector(o)
        self.reset()

    def reset(self) -> None:
        self.selector = Selector(self.options)
        self.plan = None                   # (times, states) of x_nmpc, absolute times
        self.landed = False
        self.u_prev = self.lmpc.params.hover_input()
        self.lmpc.reset()
        if self.nmpc is not None:
            self.nmpc.reset()
        self.log = {"lmpc_t": [], "lmpc_ms": [], "lmpc_solve_ms": [], "lmpc_iterations": [], "lmpc_failures": 0,
                    "nmpc_t": [], "nmpc_ms": [], "nmpc_solve_ms": [], "nmpc_failures": 0, "switch_time": None,
                    "landed_time": None, "slack_max": 0.0}

    @property
    def mode(self) -> str:
        return "landed" if self.landed else ("lmpc" if self.selector.proximity else "nmpc")

    def nmpc_update(self, t: float, x, x_r):
        """An NMPC trigger: a new ``x_nmpc`` as ``(times, states)`` (absolute times, the current
        state first), or None when the selector is not in the NMPC branch."""
        if self.nmpc is None or self.landed or self.selector.update(x, x_r) != "nmpc":
            return None
        ref = align_yaw(target_horizon(x_r, self.options.dock_z, self.nmpc.options.dt, self.nmpc.M), x[YAW])
        sol = self.nmpc.solve(x, self.u_prev, ref)
        self.log["nmpc_t"].append(float(t))
        self.log["nmpc_ms"].append(sol.step_ms)
        self.log["nmpc_solve_ms"].append(sol.solve_ms)
        if not sol.success:
            self.log["nmpc_failures"] += 1
        times, states = sol.control_horizon_part(self.nmpc.Mu)
        self.plan = (np.concatenate([[t], t + times]), np.vstack([x, states]))
        return self.plan

    def lmpc_update(self, t: float, x, x_r, plan=None) -> np.ndarray:
        """An LMPC step: the input ``u = [f, tau]`` to hold until the next step.

        ``plan`` is the latest ``x_nmpc`` as ``(times, states)``; default: the one computed by
        :meth:`nmpc_update` of this object.
        """
        plan = self.plan if plan is None else plan
        x, x_r = np.asarray(x, float), np.asarray(x_r, float)
        o, lm = self.options, self.lmpc
        if self.landed:
            return np.zeros(N_U)
        rel = x[POSITION] - rover_target_state(x_r, o.dock_z)[POSITION]
        if (self.selector.proximity and rel[DOWN] >= -o.touchdown_height
                and np.hypot(*rel[HORIZONTAL]) <= o.touchdown_radius):
            self.landed = True
            self.log["landed_time"] = float(t)
            return np.zeros(N_U)
        mode = self.selector.update(x, x_r)
        if mode == "lmpc" and self.log["switch_time"] is None and o.use_nmpc:
            self.log["switch_time"] = float(t)
        dt, M = lm.options.dt, lm.M
        if mode == "nmpc" and plan is not None:
            ref = segments_reference(plan[0], plan[1], t + dt * np.arange(M + 1))
            dock = None
        else:
            ref = target_horizon(x_r, o.dock_z + o.aim_depth, dt, M)
            dock = target_horizon(x_r, o.dock_z, dt, M)[:, POSITION] if mode == "lmpc" else None
        sol = lm.solve(x, self.u_prev, align_yaw(ref, x[YAW]), dock=dock)
        self.log["lmpc_t"].append(float(t))
        self.log["lmpc_ms"].append(sol.step_ms)
        self.log["lmpc_solve_ms"].append(sol.solve_ms)
        self.log["lmpc_iterations"].append(sol.iterations)
        if not sol.success:
            self.log["lmpc_failures"] += 1
        elif np.all(np.isfinite(sol.slack)):
            self.log["slack_max"] = max(self.log["slack_max"], float(np.max(sol.slack)))
        self.u_prev = sol.u
        return sol.u
