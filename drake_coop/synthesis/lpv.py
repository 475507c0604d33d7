"""Grid LPV H-inf synthesis (Wu, Yang, Packard & Becker 1996).

Storage. One R is shared by the elimination LMIs (2.49) of every grid point of a
:class:`~drake_coop.linear.GridLPV` plant, and S is either shared too (``basis=None``: the
parameter-independent storage the dissertation uses) or parameter dependent,
``S(rho) = sum_k f_k(rho) S_k`` over basis functions ``f_k`` (``basis``). At each grid point the
controller matrices then solve the (affine) bounded-real LMI at the closed-loop storage built
from (R, S(rho)). The scheduled controller is the :class:`GridLPV` of these controllers; between
grid points it interpolates their matrices multilinearly (:meth:`GridLPV.at`).

*Constant storage.* With constant X, Y the rate terms ``sum_i d rho_i/dt dX/d rho_i`` vanish, so
the parameter rate bounds recorded in the GridLPV are not used: the certificate holds for
arbitrarily fast parameter variation over the grid points.

*Parameter-dependent S.* With ``|d rho_i / dt| <= nu_i`` (the parameters' ``rate``, or
``rates``) the S-side LMI of (2.49) gains ``sum_i +-nu_i dS/d rho_i`` in its state block, one LMI
per vertex of the rate box, and the R-side none, as R is constant. Keeping R constant is what
makes the controller independent of the rates (Apkarian & Adams 1998): with
``X_cl^-1 = [[R, M], [M', *]]`` for one constant M, ``X_cl = [[S, N], [N', *]]`` has
``N' = M^-1 (I - R S)`` and ``dX_cl = E dS E'``, ``E = [I; -M^-1 R]``, so the closed-loop
rate term is known once S's is, and one controller per grid point satisfies the bounded-real
LMI with it at every rate vertex (an SDP with one LMI per vertex). With all rates zero the
storage is frozen: every grid point has its own S (frozen-parameter synthesis, which is what the
frozen-point IQC analysis of :mod:`~drake_coop.synthesis.robust` measures), and any factorization of ``I - R S``
will do at each point.

What is certified: at every grid point the frozen closed loop has ``||.|| <= gamma`` with the
storage, and with a parameter-dependent S the dissipation inequality including its rate term at
every vertex of the rate box (:class:`RateCertificate`; checked by eigenvalues, in the
coordinates where the storage is the identity; the computation runs in balanced state
coordinates common to the grid, see :mod:`.reconstruct`). Between grid points the interpolated
controller is the usual gridding heuristic; where B2, C2, D12, D21 do not depend on rho (e.g. an
actuator at the plant input and a constant measurement map) the closed-loop matrices are affine
in the interpolated controller matrices and the common storage covers the convex hull of the
grid values.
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
from drake_coop.lmi.hinf import RateCertificate
from drake_coop.linear.balance import balance_states, balanced
from drake_coop.synthesis.elimination import (closed_loop_lyapunov, plant_parts, rate_vertices, restore_d22, solve_xy, solve_xy_storage)
from drake_coop.synthesis.reconstruct import certify_closed_loop, controller_from_lyapunov

__all__ = ["lpv_synthesis", "LpvSynthesis", "RateCertificate", "polynomial_basis"]


def polynomial_basis(plant: GridLPV, degree: int) -> list:
    """Monomials of total degree <= ``degree`` in the parameters, each normalized to [-1, 1]
    over its grid: a list of ``(f, grad)``, ``f(point) -> float`` and ``grad(point) -> partial
    derivatives in the parameters' own units``.

    Examples
    --------
    >>> P = GridLPV([Parameter("M", (0.4, 0.6, 0.8))], lambda m: StateSpace([[-m]], [[1.0]], [[1.0]], [[0.0]]))
    >>> [round(f((0.8,)), 6) for f, _ in polynomial_basis(P, 2)], [round(float(g((0.8,))[0]), 9) for _, g in polynomial_basis(P, 2)]
    ([1.0, 1.0, 1.0], [0.0, 5.0, 10.0])
    """
    import itertools

    if int(degree) != degree or degree < 0:
        raise DimensionError(f"polynomial_basis: degree must be an integer >= 0, got {degree!r}")
    lo = np.array([p.lower for p in plant.parameters])
    hi = np.array([p.upper for p in plant.parameters])
    span = np.where(hi > lo, hi - lo, 1.0)
    exps = sorted((e for e in itertools.product(range(int(degree) + 1), repeat=len(lo)) if sum(e) <= degree),
                  key=lambda e: (sum(e), e[::-1]))

    def make(e):
        e = np.array(e)

        def z(pt):
            return np.where(hi > lo, (2.0 * np.asarray(pt, float) - lo - hi) / span, 0.0)

        def f(pt):
            return float(np.prod(z(pt) ** e))

        def grad(pt):
            zz = z(pt)
            out = np.zeros(len(e))
            for i in range(len(e)):
                if e[i] and hi[i] > lo[i]:
                    ei = e.copy()
                    ei[i] -= 1
                    out[i] = e[i] * float(np.prod(zz ** ei)) * 2.0 / span[i]
            return out

        return f, grad

    return [make(e) for e in exps]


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
                  basis=None, rates=None, name: str = "K", reconstruction: str | None = None) -> LpvSynthesis:
    """Grid LPV output-feedback synthesis with common R and common or parameter-dependent S.

    Parameters
    ----------
    plant : GridLPV
        Generalized plant at every grid point (same groups; ``u`` / ``y`` the control channel).
    backoff : float
        Suboptimality of the reconstruction level, as in :func:`hinf_synthesis`.
    basis : None, int or sequence of (f, grad)
        S's basis functions (module docstring): None, constant storage (no rate bounds needed);
        an int, the monomials of :func:`polynomial_basis` up to that degree; or pairs of
        callables ``f(point) -> float`` and ``grad(point) -> [df/drho_i]``. The values on the grid
        must be linearly independent (no more functions than grid points).
    rates : mapping, optional
        ``{parameter name: bound on |d rho/dt|}`` in place of the parameters' ``rate``. A basis
        that depends on a parameter needs a finite bound on it (0: frozen parameters).
    reconstruction : {None, "sdp", "projection", "explicit"}
        As in :func:`hinf_synthesis`. None: "projection" with a basis (with "sdp" the level SDP
        failed, "PrimalInfeasible", or its controller did not certify on frozen storages of the
        F-16 scaled plants, where "projection" certified every iteration) and "sdp" for constant
        storage. For constant storage the two give the same levels (1e-6),
        but the most strictly feasible Omega is not unique (its margin t reaches its cap 1) and
        the robust loop of ``drake-coop nested single`` on the F-16 grid is sensitive to which
        one the solver returns: 2.80 -> 2.36 with "sdp", 2.80 -> 3.51 with "projection" at the
        second iteration (measured); "sdp" reproduces the validated runs. With rate terms the
        SDPs are used whatever is asked (:func:`controller_from_lyapunov`).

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
    if backoff < 0 or not math.isfinite(backoff):
        raise DimensionError(f"lpv_synthesis: backoff must be a finite number >= 0, got {backoff}")
    t0 = time.perf_counter()
    ref = plant.reference
    pts = list(plant.points)
    funcs = _basis_values(plant, basis, rates)
    if reconstruction is None:
        reconstruction = "sdp" if funcs is None else "projection"
    systems = [plant.grid_system(*pt) for pt in pts]
    d = balance_states([(G.A, G.B, G.C) for G in systems]) if ref.n_states else np.ones(0)
    systems = [balanced(G, d) for G in systems]  # one state scaling for all points (exact)
    parts = [plant_parts(G, u, y) for G in systems]
    if funcs is None:
        R, S, gopt, _ = solve_xy(parts, options, tag=" (grid)")
        S_pts = [S] * len(pts)
        scale = 10.0 * max(np.linalg.norm(R, 2), np.linalg.norm(S, 2), 1.0)
    else:
        R_pts, S_pts, dS_pts, gopt, _ = solve_xy_storage(parts, funcs, options, tag=" (grid)")
        # a tighter bound than the constant storage's 10x: the coupling is maximized at it, and with
        # R, S near 5e4 on F-16 scaled plants the closed-loop storage lost the controller at a grid
        # point (level 7e10 at 1 % back-off; 1.62 with the bound at 2x)
        scale = 2.0 * max(max(np.linalg.norm(M, 2) for M in R_pts + S_pts), 1.0)
    t1 = time.perf_counter()
    y_names, u_names = ref._resolve(y, "output"), ref._resolve(u, "input")
    last_exc, failed = None, []
    for attempt in range(3):
        bo = backoff * 10 ** attempt
        gb = gopt * (1 + bo)
        try:
            if bo > 0 and funcs is None:
                R, S, _, _ = solve_xy(parts, options, gamma_fixed=gb, tag=" (grid)", scale=scale)
                S_pts = [S] * len(pts)
            elif bo > 0:
                R_pts, S_pts, dS_pts, _, _ = solve_xy_storage(parts, funcs, options, gamma_fixed=gb, tag=" (grid)",
                                                              scale=scale)
            if funcs is None:
                Xcs, dXs = [closed_loop_lyapunov(R, S)] * len(pts), [None] * len(pts)
            else:
                Xcs, dXs = _storages(R_pts, S_pts, dS_pts, funcs)
                R = R_pts[0]
        except (InfeasibleError, CertificateError) as exc:
            last_exc = exc
            failed.append(f"backoff {bo:g}: {exc}")
            continue
        out, ok = {}, True
        for pt, p, Gb, Xc, dX in zip(pts, parts, systems, Xcs, dXs):
            try:
                Ak, Bk, Ck, Dk, gk, _ = controller_from_lyapunov(p, Xc, options, method=reconstruction, rate_terms=dX,
                                                                 level_hint=gb)
            except (InfeasibleError, CertificateError) as exc:
                ok, last_exc = False, exc
                break
            Ak, Bk, Ck, Dk = restore_d22(Ak, Bk, Ck, Dk, p.D22)
            K = StateSpace(Ak, Bk, Ck, Dk, inputs=[(g, ref.outputs[g]) for g in y_names],
                           outputs=[(g, ref.inputs[g]) for g in u_names], name=name)
            clb = Gb.lft_lower(K, inputs=u, outputs=y)
            cert, _ = certify_closed_loop(clb, Xc, gk, fallback=False, rate_terms=dX)
            cl = plant.grid_system(*pt).lft_lower(K, inputs=u, outputs=y)
            if cert is not None:  # for the reported closed loop: its plant states are diag(d) x_b
                cert = cert.for_realization(cl.A, cl.B, cl.C, cl.D, np.diag(np.r_[d, np.ones(K.n_states)]))
            if cert is None:
                ok = False
                last_exc = CertificateError(f"lpv_synthesis: the storage does not certify the closed loop at "
                                            f"{dict(zip(plant.names, pt))}")
                break
            out[pt] = {"controller": K, "closed_loop": cl, "certificate": cert, "gamma": cert.gamma}
        if ok:
            break
        failed.append(f"backoff {bo:g}: {last_exc}")
    else:
        raise last_exc
    t2 = time.perf_counter()
    Kgrid = GridLPV([Parameter(p.name, p.values, p.rate) for p in plant.parameters],
                    {pt: v["controller"] for pt, v in out.items()})
    gamma = max(v["gamma"] for v in out.values())
    Tb = np.diag(np.r_[1.0 / d, np.ones(Xcs[0].shape[0] - d.size)])
    for pt, S, Xc in zip(pts, S_pts, Xcs):  # each point's storage, in the plant's coordinates
        out[pt]["S"], out[pt]["X_cl"] = S / d[:, None] / d[None, :], Tb @ Xc @ Tb
    R, S = d[:, None] * R * d[None, :], S_pts[0] / d[:, None] / d[None, :]  # back to the plant's coordinates
    timing = {"xy_s": t1 - t0, "controllers_s": t2 - t1, "total_s": t2 - t0,
              "storage": "constant" if funcs is None else f"{funcs[0].shape[1]} basis functions",
              "failed_backoffs": failed}
    return LpvSynthesis(Kgrid, gamma, gopt, gb, out, R, S, Tb @ Xcs[0] @ Tb, timing)


def _basis_values(plant: GridLPV, basis, rates):
    """``(F, dF, nu)`` on the grid: ``F[j, k] = f_k(point j)``, ``dF[j, k, i]`` its derivative in
    parameter i, ``nu[i]`` the rate bounds; None for constant storage."""
    if basis is None:
        if rates is not None:
            raise DimensionError("lpv_synthesis: rates need a basis (constant storage holds for any rate)")
        return None
    if isinstance(basis, (int, np.integer)) and not isinstance(basis, bool):
        basis = polynomial_basis(plant, int(basis))
    try:
        basis = list(basis)
        ok = all(len(b) == 2 and callable(b[0]) and callable(b[1]) for b in basis)
    except TypeError:
        ok = False
    if not ok or not basis:
        raise DimensionError("lpv_synthesis: basis must be None, a polynomial degree, or a non-empty sequence of "
                             "(f, grad) pairs of callables")
    pts, npar = list(plant.points), len(plant.parameters)
    F = np.array([[float(f(pt)) for f, _ in basis] for pt in pts])
    dF = np.array([[np.asarray(g(pt), float).reshape(-1) for _, g in basis] for pt in pts])
    if dF.shape != (len(pts), len(basis), npar) or not (np.all(np.isfinite(F)) and np.all(np.isfinite(dF))):
        raise DimensionError(f"lpv_synthesis: each basis function needs a finite value and {npar} finite partial "
                             f"derivatives at every grid point")
    if np.linalg.matrix_rank(F) < len(basis):
        raise DimensionError(f"lpv_synthesis: the {len(basis)} basis functions are linearly dependent on the "
                             f"{len(pts)} grid points")
    rates = dict(rates or {})
    unknown = set(rates) - set(plant.names)
    if unknown:
        raise DimensionError(f"lpv_synthesis: rates name unknown parameters {sorted(unknown)}")
    nu = np.array([float(rates.get(p.name, p.rate)) for p in plant.parameters])
    for i, p in enumerate(plant.parameters):
        if np.any(dF[:, :, i]) and not (math.isfinite(nu[i]) and nu[i] >= 0):
            raise DimensionError(f"lpv_synthesis: the storage depends on {p.name!r}, which needs a finite rate "
                                 f"bound |d {p.name}/dt| <= rate (got {nu[i]}); set it on the Parameter or in rates")
    return F, dF, nu


def _storages(R_pts, S_pts, dS_pts, funcs):
    """``X_cl`` at every point and its derivative at the rate vertices (module docstring). Frozen
    (no parameter moves): each point's own factorization of ``I - R S``, no derivatives.
    Otherwise (R constant) one constant ``M`` (that of the point where ``I - R S`` is worst
    conditioned)."""
    _, _, nu = funcs
    vert = [rate_vertices(dS, nu) for dS in dS_pts]
    if not any(vert):
        return [closed_loop_lyapunov(R, S) for R, S in zip(R_pts, S_pts)], [None] * len(S_pts)
    R = R_pts[0]
    n = R.shape[0]
    conds = [np.linalg.cond(np.eye(n) - R @ S) for S in S_pts]
    U, sig, _ = np.linalg.svd(np.eye(n) - R @ S_pts[int(np.argmax(conds))])
    M = U * np.sqrt(sig)
    E = np.vstack([np.eye(n), -np.linalg.solve(M, R)])
    Xcs = [closed_loop_lyapunov(R, S, M) for S in S_pts]
    dXs = [[E @ (0.5 * (T + T.T)) @ E.T for T in v] if v else None for v in vert]
    return Xcs, dXs
