"""The LMPC's soft state constraints, one group of rows per prediction step.

* State bounds: ``[C; -C] x - s_0 <= [ub; -ub]`` on roll, pitch, the horizontal and the vertical
  speed (``C`` picks them).
* The *approach constraint* the dissertation's conclusion asks for, when a docking point ``d``
  (the touchdown point of that step) is given: a pyramid
  ``kappa |p_j - d_j| <= h + h_0`` (``j`` north and east, ``h = d_D - p_D`` the height above the
  touchdown height) and a descent-rate limit ``v_D <= v_td + h / tau``, written as
  ``C_app x - s_1 <= c_app + K_app d``.

Examples
--------
>>> from drake_coop.mpc.lmpc_options import LmpcOptions
>>> rows = soft_constraint_rows(LmpcOptions())
>>> rows.C_all.shape, rows.n_box, rows.n_app
((15, 12), 10, 5)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.plants.quadrotor import DOWN, N_X, PITCH, ROLL, V_DOWN, V_HORIZONTAL

__all__ = ["SoftConstraintRows", "soft_constraint_rows"]


@dataclass(frozen=True)
class SoftConstraintRows:
    """The rows of one step: ``C_all x - s <= c_all + [0; K_app d]`` (box rows, then approach rows)."""

    C_box: np.ndarray
    b_box: np.ndarray
    C_app: np.ndarray
    c_app: np.ndarray
    K_app: np.ndarray

    @property
    def C_all(self) -> np.ndarray:
        return np.vstack([self.C_box, self.C_app])

    @property
    def c_all(self) -> np.ndarray:
        return np.concatenate([self.b_box, self.c_app])

    @property
    def n_box(self) -> int:
        return self.C_box.shape[0]

    @property
    def n_app(self) -> int:
        return self.C_app.shape[0]


def soft_constraint_rows(options) -> SoftConstraintRows:
    """The rows for :class:`~drake_coop.mpc.lmpc_options.LmpcOptions` ``options``."""
    o = options
    tilt = np.deg2rad(o.tilt_max_deg)
    bounded = [ROLL, PITCH, *range(N_X)[V_HORIZONTAL], V_DOWN]
    lim = np.array([tilt, tilt, o.speed_xy_max, o.speed_xy_max, o.speed_z_max])
    C = np.eye(N_X)[bounded]
    k, tau = o.cone_slope, o.descent_tau
    Ca, Ka = np.zeros((5, N_X)), np.zeros((5, 3))
    for r, (j, sgn) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):     # j: north, east
        Ca[r, j], Ca[r, DOWN] = sgn * k, 1.0            # +-k (p_j - d_j) - (d_D - p_D) <= h0
        Ka[r, j], Ka[r, DOWN] = sgn * k, 1.0
    Ca[4, V_DOWN], Ca[4, DOWN] = 1.0, 1.0 / tau         # v_D - (d_D - p_D) / tau <= v_td
    Ka[4, DOWN] = 1.0 / tau
    return SoftConstraintRows(np.vstack([C, -C]), np.concatenate([lim, lim]), Ca,
                              np.concatenate([np.full(4, o.cone_margin), [o.touchdown_speed]]), Ka)
