"""The elimination LMIs (2.49) of the H-inf output-feedback synthesis and their solution for (R, S).

:func:`plant_parts` splits a plant into the blocks of (2.49); :func:`add_elimination_lmis` writes
the two projected LMIs and the coupling ``[[R, I], [I, S]] >= 0`` into an LMI problem;
:func:`solve_xy` / :func:`solve_xy_storage` solve them (least level, then the best-coupled pair at
a backed-off level, with constant or parameter-dependent storage); :func:`closed_loop_lyapunov`
builds the closed loop's storage from (R, S); :func:`restore_d22` undoes the removal of a nonzero
D22. Used by :func:`~drake_coop.synthesis.hinf.hinf_synthesis` and the grid LPV synthesis.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from drake_coop.errors import CertificateError, DimensionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import LmiProblem, SolveOptions, he, sym_bmat

__all__ = ["PlantParts", "plant_parts", "add_elimination_lmis", "closed_loop_lyapunov", "restore_d22", "solve_xy",
           "rate_vertices", "solve_xy_storage", "XY_COUPLING_TOL"]

#: solver tolerance of step (2), the best-coupled (R, S) at the backed-off level
XY_COUPLING_TOL = 1e-6


@dataclass(frozen=True)
class PlantParts:
    """The plant split at the control channel (u, y); ``w``/``z``: every other group."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray

    @property
    def sizes(self):
        """``(n, n_w, n_u, n_z, n_y)``."""
        return (self.A.shape[0], self.B1.shape[1], self.B2.shape[1], self.C1.shape[0], self.C2.shape[0])


def plant_parts(G: StateSpace, u="u", y="y") -> PlantParts:
    """Split ``G`` at the control input group(s) ``u`` and measurement group(s) ``y``."""
    ui, yi = G.input_index(u), G.output_index(y)
    if ui.size == 0 or yi.size == 0:
        raise DimensionError(f"hinf_synthesis: the control groups {u!r} / {y!r} of {G.name or 'G'} are empty")
    wi = np.setdiff1d(np.arange(G.n_inputs), ui)
    zi = np.setdiff1d(np.arange(G.n_outputs), yi)
    if wi.size == 0 or zi.size == 0:
        raise DimensionError("hinf_synthesis: the plant needs exogenous inputs and performance outputs "
                             f"beside {u!r} / {y!r}")
    B, C, D = G.B, G.C, G.D
    return PlantParts(G.A, B[:, wi], B[:, ui], C[zi], C[yi], D[np.ix_(zi, wi)], D[np.ix_(zi, ui)],
                      D[np.ix_(yi, wi)], D[np.ix_(yi, ui)])


def _kernel(M) -> np.ndarray:
    return sla.null_space(M, rcond=1e-10) if M.size else np.eye(M.shape[1])


def add_elimination_lmis(prob: LmiProblem, p: PlantParts, R, S, g, tag: str = "", margin: float = 0.0,
                         s_rates=None):
    """Add the two projected LMIs of (2.49) for plant ``p`` (R, S, g: variables or constants).

    ``s_rates``: terms added to the S-side state block, one S-side LMI per term (the vertices
    ``sum_i +-nu_i dS/drho_i`` of a parameter-dependent S with rate bounds, :mod:`~drake_coop.synthesis.lpv`);
    None or empty: one LMI without."""
    n, nw, nu, nz, ny = p.sizes
    NR = _kernel(np.hstack([p.B2.T, p.D12.T]))
    NS = _kernel(np.hstack([p.C2, p.D21]))
    Iw, Iz = np.eye(nw), np.eye(nz)
    if NR.shape[1]:
        HR = sym_bmat([[he(R @ p.A.T), R @ p.C1.T, p.B1],
                       [None, -(g * Iz), p.D11],
                       [None, None, -(g * Iw)]])
        TR = sla.block_diag(NR, Iw)
        prob.add_lmi(TR.T @ HR @ TR, "<=", margin=margin, name=f"theta{tag}")
    if NS.shape[1]:
        TS = sla.block_diag(NS, Iz)
        for v, term in enumerate(s_rates or [None]):
            top = he(S @ p.A) if term is None else he(S @ p.A) + term
            HS = sym_bmat([[top, S @ p.B1, p.C1.T],
                           [None, -(g * Iw), p.D11.T],
                           [None, None, -(g * Iz)]])
            prob.add_lmi(TS.T @ HS @ TS, "<=", margin=margin, name=f"phi{tag}" + (f" vertex {v}" if term is not None else ""))


def closed_loop_lyapunov(R: np.ndarray, S: np.ndarray, M: np.ndarray | None = None) -> np.ndarray:
    """``X_cl`` with ``X_cl = [[S, N], [N', *]]`` and ``X_cl^-1 = [[R, M], [M', *]]``, ``M N' = I - R S``:
    M and N' the balanced halves of an SVD of ``I - R S``, or ``N' = M^-1 (I - R S)`` for a given M
    (one M for several S, as a parameter-dependent storage needs, :mod:`~drake_coop.synthesis.lpv`)."""
    n = R.shape[0]
    U, sig, Vt = np.linalg.svd(np.eye(n) - R @ S)
    if sig.size and sig[-1] <= 1e-12 * max(1.0, sig[0]):
        raise CertificateError("hinf_synthesis: I - R S is singular; raise the back-off")
    if M is None:
        M = U * np.sqrt(sig)
        Nt = np.sqrt(sig)[:, None] * Vt
    else:
        Nt = np.linalg.solve(M, np.eye(n) - R @ S)
    P1 = np.block([[R, np.eye(n)], [M.T, np.zeros((n, n))]])
    P2 = np.block([[np.eye(n), S], [np.zeros((n, n)), Nt]])
    X = np.linalg.solve(P1.T, P2.T).T  # X P1 = P2
    return 0.5 * (X + X.T)


def restore_d22(Ak, Bk, Ck, Dk, D22):
    """The controller for the plant with ``D22`` from the one designed on ``y0 = y - D22 u``.

    Parameters
    ----------
    Ak, Bk, Ck, Dk : numpy.ndarray
        The controller designed for the plant without ``D22``.
    D22 : numpy.ndarray
        The plant's feedthrough from u to y.

    Returns
    -------
    tuple of numpy.ndarray
        ``(Ak, Bk, Ck, Dk)`` of the same controller in the loop with ``D22``.
    """
    if not np.any(D22):
        return Ak, Bk, Ck, Dk
    Mi = np.linalg.inv(np.eye(Dk.shape[0]) + Dk @ D22)
    return (Ak - Bk @ D22 @ Mi @ Ck, Bk @ (np.eye(D22.shape[0]) - D22 @ Mi @ Dk), Mi @ Ck, Mi @ Dk)


def solve_xy(parts_list, options=None, gamma_fixed: float | None = None, tag="", bound: float = 1e5,
             scale: float | None = None, coupling: float = 1e-6):
    """Steps (1)/(2) for one or several plants sharing (R, S). Returns ``(R, S, gamma, result)``.

    In step (1) ``R, S <= bound I``: in singular problems (D12 or D21 rank deficient) the infimum
    is approached only as R or S grows without bound, and the bound keeps the SDP solvable.
    In step (2) (``gamma_fixed``) the coupling ``alpha`` of ``[[R, alpha I], [alpha I, S]] >= 0``
    is maximized under ``R, S <= scale I`` (``result.values["alpha"]``; ``alpha > 1`` makes
    ``I - R S`` nonsingular with margin).
    """
    R, S, _, gam, res = solve_xy_storage(parts_list, None, options, gamma_fixed, tag, bound, scale, coupling)
    return R[0], S[0], gam, res


def rate_vertices(dS, nu):
    """``sum_i s_i nu_i dS_i`` over the sign vectors s of the parameters that move (``nu_i > 0``
    and ``dS_i`` not None); an empty list when none does (frozen storage)."""
    import itertools

    moving = [i for i in range(len(nu)) if nu[i] > 0 and dS[i] is not None]
    out = []
    for signs in (itertools.product((1.0, -1.0), repeat=len(moving)) if moving else ()):
        term = None
        for sgn, i in zip(signs, moving):
            t = (sgn * nu[i]) * dS[i]
            term = t if term is None else term + t
        out.append(term)
    return out


def solve_xy_storage(parts_list, storage=None, options=None, gamma_fixed: float | None = None, tag="",
                     bound: float = 1e5, scale: float | None = None, coupling: float = 1e-6):
    """:func:`solve_xy` with a parameter-dependent storage ``storage = (F, dF, nu)``
    (:mod:`~drake_coop.synthesis.lpv`): ``S = sum_k F[j, k] S_k`` at plant j, its S-side LMI at every rate vertex
    (``dF[j, k, i]``: derivatives in parameter i, ``nu``: rate bounds), coupling and bound at every
    plant; R constant, or ``sum_k F[j, k] R_k`` too when no parameter moves (all ``nu`` zero).
    None: one (R, S) for all plants. Returns ``([R per plant], [S per plant], [[dS/drho_i per
    plant]], gamma, result)``."""
    P = len(parts_list)
    F, dF, nu = storage if storage is not None else (np.ones((P, 1)), np.zeros((P, 1, 0)), np.zeros(0))
    scale = bound if scale is None else min(float(scale), bound)
    n = parts_list[0].sizes[0]
    nb = F.shape[1]
    frozen = not np.any(np.asarray(nu) > 0)  # no rate terms: R may depend on the parameters too
    prob = LmiProblem("hinf elimination" + tag)
    name = (lambda c, k: c) if nb == 1 else (lambda c, k: f"{c}{k}")
    Rk = [prob.symmetric(n, name("R", k)) for k in range(nb if frozen else 1)]
    Sk = [prob.symmetric(n, name("S", k)) for k in range(nb)]
    I = np.eye(n)

    def comb(c, mats):
        out = None
        for ck, V in zip(c, mats):
            if ck:
                out = ck * V if out is None else out + ck * V
        return out

    if gamma_fixed is None:
        g, margin, lim = prob.scalar("gamma"), 0.0, bound
    else:  # the best-coupled (R, S) of bounded size at the backed-off level
        # any well-coupled feasible point will do, not the optimum: a looser tolerance (1e-6) halves
        # clarabel's iterations here (cooperative F-16 agents: 65 -> 32, 93 -> 38)
        # (a stop short of the optimum with a verified point is accepted: the controller is certified after)
        options = replace(options or SolveOptions(), tol=max((options or SolveOptions()).tol, XY_COUPLING_TOL),
                          accept_verified=True)
        g, margin, lim = float(gamma_fixed), 1e-7 * max(1.0, gamma_fixed), scale
        a = prob.scalar("alpha")
    storages = {}  # distinct storages (rows of F) -> (R, S)
    for j, p in enumerate(parts_list):
        Sj = Sk[0] if nb == 1 else comb(F[j], Sk)
        Rj = Rk[0] if len(Rk) == 1 else comb(F[j], Rk)
        dS = [comb(dF[j, :, i], Sk) for i in range(dF.shape[2])]
        add_elimination_lmis(prob, p, Rj, Sj, g, tag=f"[{j}]", margin=margin, s_rates=rate_vertices(dS, nu))
        storages.setdefault(tuple(F[j]), (j, Rj, Sj))
    for count, (j, Rj, Sj) in enumerate(storages.values()):
        at = "" if len(storages) == 1 else f"[{j}]"
        if gamma_fixed is None:
            prob.add_lmi(sym_bmat([[Rj, I], [None, Sj]]), ">=", name="coupling" + at)
        else:
            prob.add_lmi(sym_bmat([[Rj, a * I], [None, Sj]]), ">=", margin=coupling, name="coupling alpha" + at)
        if len(Rk) > 1 or count == 0:
            prob.add_lmi(lim * I - Rj, ">=", name="R bound" + at)
        prob.add_lmi(lim * I - Sj, ">=", name="S bound" + at)
    if gamma_fixed is None:
        prob.minimize(g)
    else:
        prob.add_linear(a, ">=", 1.0, name="alpha >= 1")
        prob.minimize(-1.0 * a)
    res = prob.solve(options)

    def value(v):
        return 0.5 * (res.values[v] + res.values[v].T)

    Sv = [value(name("S", k)) for k in range(nb)]
    Rv = [value(name("R", k)) for k in range(len(Rk))]
    S_pts = [Sv[0] if nb == 1 else sum(c * V for c, V in zip(F[j], Sv)) for j in range(P)]
    R_pts = [Rv[0] if len(Rv) == 1 else sum(c * V for c, V in zip(F[j], Rv)) for j in range(P)]
    dS_pts = [[sum(c * V for c, V in zip(dF[j, :, i], Sv)) if np.any(dF[j, :, i]) else None
               for i in range(dF.shape[2])] for j in range(P)]
    gam = float(res.values["gamma"]) if gamma_fixed is None else float(gamma_fixed)
    return R_pts, S_pts, dS_pts, gam, res


