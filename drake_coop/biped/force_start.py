"""Warm starts of the force QP's reduced program (:class:`drake_coop.biped.force_qp.ForceQP`).

The walking loop re-solves the force QP every dt over the rest of the phase, so each solve's
horizon is one step shorter than the previous one's: :func:`shifted_start` moves that solution,
primal and dual, one step on. A phase's first solve has no such predecessor; :func:`nominal_start`
starts it from the phase's nominal trajectory.

The reduced program's variables are ``z_k = [x_B (6), theta_C_dot (3), theta_S_dot (3)]`` for
``k = 1..N-1``, then the inputs ``u_k`` (21) for ``k = 0..N-2``; OSQP's rows are, per step and in
the workspace's order (:class:`drake_coop.lmi.qp_data.QpData`), the friction pyramid (7, a
``linear_constraint``), the dynamics (24) and the contact (3) (``linear_equality_constraints``),
and the swing boxes (3, bounded variables).

Examples
--------
>>> import numpy as np
>>> x = np.arange(3 * 12 + 3 * 21, dtype=float)          # horizon 4: 3 z-blocks, 3 u-blocks
>>> xs, ys = shifted_start(x, None, 3)
>>> xs.size, float(xs[0]), ys is None                    # horizon 3: z_2 becomes z_1
(66, 12.0, True)
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError

__all__ = ["ROW_BLOCKS", "shifted_start", "nominal_start"]

#: OSQP's rows of the reduced program per step: friction, dynamics, contact, swing boxes
ROW_BLOCKS = (7, 24, 3, 3)
_NZ, _NU = 12, 21


def shifted_start(x_old, y_old, n: int):
    """``(x, y)``: the solution ``x_old`` (and dual ``y_old``) of horizon ``n + 1`` with its steps 2..
    as steps 1.. of horizon ``n``; ``y`` is None when ``y_old`` is None or of another size."""
    x_old = np.asarray(x_old, float)
    if x_old.size != n * (_NZ + _NU):
        raise DimensionError(f"shifted_start: a horizon-{n + 1} solution has {n * (_NZ + _NU)} entries, got "
                             f"{x_old.size}")
    z, u = x_old[:_NZ * n].reshape(n, _NZ), x_old[_NZ * n:].reshape(n, _NU)
    x = np.r_[z[1:].ravel(), u[1:].ravel()]
    if y_old is None or np.size(y_old) != n * sum(ROW_BLOCKS):
        return x, None
    y_old = np.asarray(y_old, float)
    parts, i = [], 0
    for b in ROW_BLOCKS:
        parts.append(y_old[i + b:i + b * n])
        i += b * n
    return x, np.concatenate(parts)


def nominal_start(x0, u0) -> np.ndarray:
    """The nominal trajectory as a primal start: ``z_k`` of the nominal states ``x0`` (N, 24) for
    k >= 1, then the nominal inputs ``u0`` (N - 1, 21)."""
    x0, u0 = np.asarray(x0, float), np.asarray(u0, float)
    if x0.ndim != 2 or x0.shape[1] != 24 or u0.shape != (x0.shape[0] - 1, _NU):
        raise DimensionError(f"nominal_start: expected x0 (N, 24) and u0 (N - 1, 21), got {x0.shape}, {u0.shape}")
    return np.concatenate([np.c_[x0[1:, 0:6], x0[1:, 12:15], x0[1:, 21:24]].ravel(), u0.ravel()])
