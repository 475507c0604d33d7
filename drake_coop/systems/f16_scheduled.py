"""The F-16 short period scheduled on Mach number in Drake (dissertation 2.4, (2.52)): the plant of
the nested flight runs at the current ``M(t)``, not an interpolation of a grid.

:func:`MakeScheduledF16Plant` is a ``SymbolicVectorSystem`` with inputs ``[delta_ec, M]`` whose
matrices are the exact polynomials (2.52) in M (quadratic at fixed h, :func:`f16_plant_polynomial`);
:func:`mach_schedule` checks a piecewise linear Mach schedule against the envelope.
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError, EnvelopeError
from drake_coop.plants.f16 import F16_ENVELOPE, f16_short_period

__all__ = ["mach_schedule", "f16_plant_polynomial", "MakeScheduledF16Plant"]


def mach_schedule(trajectory, envelope=None) -> tuple[np.ndarray, np.ndarray]:
    """Validated breakpoints ``(times, machs)`` of a piecewise linear Mach schedule.

    Parameters
    ----------
    trajectory : float or sequence of (time, Mach)
        A constant Mach, or breakpoints with strictly increasing times >= 0.
    envelope : (float, float), optional
        Allowed Mach range; by default the F-16 envelope of (2.52).
    """
    lo, hi = envelope if envelope is not None else F16_ENVELOPE["M"]
    if np.ndim(trajectory) == 0:
        trajectory = [[0.0, float(trajectory)]]
    tr = np.asarray(trajectory, dtype=float)
    if tr.ndim != 2 or tr.shape[1] != 2 or tr.shape[0] < 1:
        raise DimensionError(f"mach_trajectory: need [[time, Mach], ...] pairs, got shape {tr.shape}")
    if not np.all(np.isfinite(tr)):
        raise DimensionError("mach_trajectory: entries must be finite")
    t, m = tr[:, 0], tr[:, 1]
    if t[0] < 0 or np.any(np.diff(t) <= 0):
        raise DimensionError(f"mach_trajectory: times must be >= 0 and strictly increasing, got {t.tolist()}")
    bad = np.flatnonzero((m < lo - 1e-12) | (m > hi + 1e-12))
    if bad.size:
        k = int(bad[0])
        raise EnvelopeError(f"mach_trajectory: Mach {m[k]:g} at t = {t[k]:g} s is outside [{lo:g}, {hi:g}]")
    return t, m


def f16_plant_polynomial(h_ft: float):
    """``A(M) = A0 + M A1 + M^2 A2``, ``B``, ``C`` of the short period with actuator at altitude h.

    (2.52) is at most quadratic in M at fixed h, so three evaluations give the coefficients
    exactly (up to rounding).
    """
    ms = (0.4, 0.6, 0.8)
    Ps = [f16_short_period(h_ft, m) for m in ms]
    V = np.vander(ms, 3, increasing=True)
    coef = np.linalg.solve(V, np.stack([P.A.ravel() for P in Ps]))
    return [c.reshape(3, 3) for c in coef], Ps[0].B, Ps[0].C


def MakeScheduledF16Plant(h_ft: float):
    """The short period with actuator at altitude ``h_ft`` and the Mach number of its second input:
    a ``SymbolicVectorSystem``, inputs ``[delta_ec, M]``, states ``[alpha, q, x_act]``, output alpha."""
    from pydrake.symbolic import MakeVectorVariable
    from pydrake.systems.primitives import SymbolicVectorSystem

    (A0, A1, A2), B, C = f16_plant_polynomial(h_ft)
    x = MakeVectorVariable(3, "x")
    u = MakeVectorVariable(2, "u")  # [delta_ec, M]
    M = u[1]
    f = [sum((A0[r, c] + A1[r, c] * M + A2[r, c] * M * M) * x[c] for c in range(3)) + B[r, 0] * u[0]
         for r in range(3)]
    y = [sum(C[0, c] * x[c] for c in range(3))]
    return SymbolicVectorSystem(state=x, input=u, dynamics=f, output=y)
