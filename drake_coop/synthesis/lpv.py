"""Grid LPV H-inf synthesis with parameter-independent storage (Wu, Yang, Packard & Becker 1996).

One pair (R, S) is shared by the elimination LMIs (2.49) of every grid point of a
:class:`~drake_coop.linear.GridLPV` plant; the closed-loop Lyapunov matrix X_cl built from them
is therefore common, and at each grid point the controller matrices solve the (affine) bounded
real LMI at that X_cl. The scheduled controller is the :class:`GridLPV` of these controllers;
between grid points it interpolates their matrices multilinearly (:meth:`GridLPV.at`).

Storage: the dissertation uses parameter-independent storage, which is what is implemented.
With constant X, Y the rate terms ``sum_i d rho_i/dt dX/d rho_i`` vanish, so the parameter rate
bounds recorded in the GridLPV are not used: the certificate holds for arbitrarily fast
parameter variation over the grid points. Parameter-dependent storage ``X(rho) = sum_k f_k(rho)
X_k`` with basis functions ``f_k`` and rate bounds is not implemented (``basis`` must be None).

What is certified: at every grid point the frozen closed loop has ``||.|| <= gamma`` with the
common storage (checked by eigenvalues, in the coordinates where it is the identity; the
computation runs in balanced state coordinates common to the grid, see :mod:`.reconstruct`). Between grid points the interpolated controller is the
usual gridding heuristic; where B2, C2, D12, D21 do not depend on rho (e.g. an actuator at the
plant input and a constant measurement map) the closed-loop matrices are affine in the
interpolated controller matrices and the common storage covers the convex hull of the grid values.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import CertificateError, DimensionError, InfeasibleError
from drake_coop.linear.lpv import GridLPV, Parameter
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions
from drake_coop.synthesis.hinf import closed_loop_lyapunov, plant_parts, solve_xy, _restore_d22
from drake_coop.synthesis.reconstruct import (balance_states, balanced, certify_closed_loop,
                                              controller_from_lyapunov)

__all__ = ["lpv_synthesis", "LpvSynthesis"]


@dataclass
class LpvSynthesis:
    """Result of :func:`lpv_synthesis`: ``gamma`` is the largest certified per-point bound."""

    controller: GridLPV
    gamma: float
    gamma_opt: float
    gamma_backoff: float
    points: dict  # grid point -> {"controller", "closed_loop", "certificate", "gamma"}
    R: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    X_cl: np.ndarray = field(repr=False)
    timing: dict = field(default_factory=dict)

    def closed_loop(self, point) -> StateSpace:
        return self.points[tuple(float(v) for v in point)]["closed_loop"]

    def stats(self) -> dict:
        return {"gamma": self.gamma, "gamma_opt": self.gamma_opt, "gamma_backoff": self.gamma_backoff,
                "n_points": len(self.points), "x_size": int(self.X_cl.shape[0]), **self.timing}


def lpv_synthesis(plant: GridLPV, u="u", y="y", *, backoff: float = 1e-2, options: SolveOptions | None = None,
                  basis=None, name: str = "K", reconstruction: str = "sdp") -> LpvSynthesis:
    """Grid LPV output-feedback synthesis with common (R, S) over the grid.

    Parameters
    ----------
    plant : GridLPV
        Generalized plant at every grid point (same groups; ``u`` / ``y`` the control channel).
    backoff : float
        Suboptimality of the reconstruction level, as in :func:`hinf_synthesis`.
    basis : None
        Parameter-dependent storage basis; only None (constant storage) is implemented, and
        then the GridLPV's rate bounds are not needed (see the module docstring).
    reconstruction : {"sdp", "projection", "explicit"}
        As in :func:`hinf_synthesis`. Default "sdp" here: the two give the same levels (1e-6),
        but the most strictly feasible Omega is not unique (its margin t reaches its cap 1) and
        the robust loop of ``drake-coop nested single`` on the F-16 grid is sensitive to which
        one the solver returns: 2.80 -> 2.36 with "sdp", 2.80 -> 3.51 with "projection" at the
        second iteration (measured); "sdp" reproduces the validated runs.

    Examples
    --------
    >>> from drake_coop.linear import GridLPV, Parameter
    >>> P = GridLPV([Parameter("rho", (0.0, 1.0))], lambda r: StateSpace([[1.0 + r]], [[1.0, 1.0]],
    ...     [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]], inputs={"w": 1, "u": 1}, outputs={"z": 1, "y": 1}))
    >>> r = lpv_synthesis(P)
    >>> all(pt["closed_loop"].is_stable() for pt in r.points.values())
    True
    """
    if not isinstance(plant, GridLPV):
        raise DimensionError(f"lpv_synthesis: plant must be a GridLPV, got {type(plant).__name__}")
    if basis is not None:
        raise DimensionError("lpv_synthesis: parameter-dependent storage (basis functions) is not implemented; "
                             "use basis=None (constant storage, valid for any parameter rate)")
    if backoff < 0 or not math.isfinite(backoff):
        raise DimensionError(f"lpv_synthesis: backoff must be a finite number >= 0, got {backoff}")
    t0 = time.perf_counter()
    ref = plant.reference
    pts = list(plant.points)
    systems = [plant.grid_system(*pt) for pt in pts]
    d = balance_states([(G.A, G.B, G.C) for G in systems]) if ref.n_states else np.ones(0)
    systems = [balanced(G, d) for G in systems]  # one state scaling for all points (exact)
    parts = [plant_parts(G, u, y) for G in systems]
    R, S, gopt, _ = solve_xy(parts, options, tag=" (grid)")
    scale = 10.0 * max(np.linalg.norm(R, 2), np.linalg.norm(S, 2), 1.0)
    t1 = time.perf_counter()
    y_names, u_names = ref._resolve(y, "output"), ref._resolve(u, "input")
    last_exc = None
    for attempt in range(3):
        bo = backoff * 10 ** attempt
        gb = gopt * (1 + bo)
        try:
            if bo > 0:
                R, S, _, _ = solve_xy(parts, options, gamma_fixed=gb, tag=" (grid)", scale=scale)
            Xc = closed_loop_lyapunov(R, S)
        except (InfeasibleError, CertificateError) as exc:
            last_exc = exc
            continue
        out, ok = {}, True
        for pt, p, Gb in zip(pts, parts, systems):
            Ak, Bk, Ck, Dk, gk, _ = controller_from_lyapunov(p, Xc, options, method=reconstruction)
            Ak, Bk, Ck, Dk = _restore_d22(Ak, Bk, Ck, Dk, p.D22)
            K = StateSpace(Ak, Bk, Ck, Dk, inputs=[(g, ref.outputs[g]) for g in y_names],
                           outputs=[(g, ref.inputs[g]) for g in u_names], name=name)
            cert, _ = certify_closed_loop(Gb.lft_lower(K, inputs=u, outputs=y), Xc, gk, fallback=False)
            cl = plant.grid_system(*pt).lft_lower(K, inputs=u, outputs=y)
            if cert is None:
                ok = False
                break
            out[pt] = {"controller": K, "closed_loop": cl, "certificate": cert, "gamma": cert.gamma}
        if ok:
            break
        last_exc = CertificateError(f"lpv_synthesis: the common storage does not certify the closed loop at "
                                    f"{dict(zip(plant.names, pt))}")
    else:
        raise last_exc
    t2 = time.perf_counter()
    Kgrid = GridLPV([Parameter(p.name, p.values, p.rate) for p in plant.parameters],
                    {pt: v["controller"] for pt, v in out.items()})
    gamma = max(v["gamma"] for v in out.values())
    Tb = np.diag(np.r_[1.0 / d, np.ones(Xc.shape[0] - d.size)])
    R, S = d[:, None] * R * d[None, :], S / d[:, None] / d[None, :]  # back to the plant's coordinates
    return LpvSynthesis(Kgrid, gamma, gopt, gb, out, R, S, Tb @ Xc @ Tb,
                        {"xy_s": t1 - t0, "controllers_s": t2 - t1, "total_s": t2 - t0})
