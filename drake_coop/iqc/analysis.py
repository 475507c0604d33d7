"""Certified robust performance by IQCs: the extended system (2.21)/(3.37) and the LMI
(2.26)/(3.42) with the multiplier weights lambda_k as decision variables.

For ``M`` with the uncertainty channel ``d -> v`` and the performance channel ``w -> z``, and the
multipliers ``Pi_k = Psi_k^* P_k Psi_k`` of an :class:`Uncertainty`, the extended system ``H`` has
the states ``[x; x_psi]``, inputs ``[d; w]`` and outputs ``[z_psi; z]``. The LMI

    [[A'X + XA, XB], [B'X, 0]] + sum_k lambda_k [C_k D_k]' P_k [C_k D_k]
        + [C_z D_z]' [C_z D_z] - diag(0, gamma^2 I_w)  <  0

with ``lambda_1 > 0`` on the norm bound (so that the combined multiplier has Pi_11 > 0, Pi_22 < 0
and X need not be positive, Seiler 2015) -- or, without a norm bound, only hard IQCs and X >= 0 --
certifies ``||F_u(M, Delta)|| < gamma`` for every Delta
satisfying the IQCs. Two notions of robust performance:

* ``scaled=False`` (default): the uncertainty set is fixed; the LMI is linear in gamma^2, which
  is minimized directly.
* ``scaled=True``: the dissertation's (2.19)-(2.26), robust performance of level gamma over the
  scaled set Delta_{1/gamma}: each filter reads ``v / gamma`` (2.20). The LMI is then not linear
  in gamma; gamma is found by bisection.

The returned gamma is certified: the LMI is re-assembled numerically from the matrices (not from
the solver's data) and must hold strictly at the reported gamma.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import CertificateError, DimensionError, OptionError, StabilityError
from drake_coop.iqc.uncertainty import Uncertainty
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import LmiProblem, SolveOptions, bisect, he, sym_bmat
from drake_coop.lmi.bisection import bisect_from

__all__ = ["robust_performance", "RobustPerformance", "RobustCertificate", "extended_system",
           "ExtendedSystem"]

LAMBDA_MIN = 1e-6  # lower bound on the lambdas that must stay strictly positive


@dataclass
class ExtendedSystem:
    """The plant M with every atom's filter attached: states [x; x_psi_1; ...], inputs [d; w],
    outputs [z_psi_1; ...; z]. ``rows[k]`` is the slice of atom k's z_psi in the outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    n_d: int
    n_w: int
    n_z: int
    rows: list
    atoms: list

    @property
    def n_states(self):
        return self.A.shape[0]


def _channel(system: StateSpace, uncertainty: Uncertainty, performance):
    w_group, z_group = performance
    v_idx = system.output_index(uncertainty.v_group)
    z_idx = system.output_index(z_group)
    d_idx = system.input_index(uncertainty.d_group)
    w_idx = system.input_index(w_group)
    if not (v_idx.size and d_idx.size):
        raise DimensionError(f"robust_performance: the uncertainty channel {uncertainty.d_group!r} <- "
                             f"{uncertainty.v_group!r} is empty")
    A, B, C, D = system.A, system.B, system.C, system.D
    return A, B[:, d_idx], B[:, w_idx], C[v_idx], C[z_idx], D[np.ix_(v_idx, d_idx)], D[np.ix_(v_idx, w_idx)], \
        D[np.ix_(z_idx, d_idx)], D[np.ix_(z_idx, w_idx)]


def extended_system(system: StateSpace, uncertainty: Uncertainty, performance=("w", "z"),
                    v_scale: float = 1.0) -> ExtendedSystem:
    """The extended system (2.21)/(3.37); ``v_scale`` multiplies v before the filters (1/gamma
    for the scaled set (2.20))."""
    A, Bd, Bw, Cv, Cz, Dvd, Dvw, Dzd, Dzw = _channel(system, uncertainty, performance)
    n, nd, nw = A.shape[0], Bd.shape[1], Bw.shape[1]
    nv, nz = Cv.shape[0], Cz.shape[0]
    atoms = uncertainty.atoms(nv, nd)
    blocksA = [A]
    rowsB = [np.hstack([Bd, Bw])]
    C_rows, D_rows, rows = [], [], []
    ncol = n + sum(a.psi.n_states for a in atoms)
    off = n
    r = 0
    for at in atoms:
        ps = at.psi
        kv, kd = at.v_index, at.d_index
        Bv, Bdd = ps.B[:, :kv.size], ps.B[:, kv.size:]
        Dv, Ddd = ps.D[:, :kv.size], ps.D[:, kv.size:]
        # v_k = s * (Cv x + Dvd d + Dvw w)[kv],  d_k = d[kd]
        Sd = np.zeros((kd.size, nd))
        Sd[np.arange(kd.size), kd] = 1.0
        Cvk, Dvdk, Dvwk = v_scale * Cv[kv], v_scale * Dvd[kv], v_scale * Dvw[kv]
        Ak = np.zeros((ps.n_states, ncol))
        Ak[:, :n] = Bv @ Cvk
        Ak[:, off:off + ps.n_states] = ps.A
        blocksA.append(Ak)
        rowsB.append(np.hstack([Bv @ Dvdk + Bdd @ Sd, Bv @ Dvwk]))
        Ck = np.zeros((ps.n_outputs, ncol))
        Ck[:, :n] = Dv @ Cvk
        Ck[:, off:off + ps.n_states] = ps.C
        C_rows.append(Ck)
        D_rows.append(np.hstack([Dv @ Dvdk + Ddd @ Sd, Dv @ Dvwk]))
        rows.append(slice(r, r + ps.n_outputs))
        r += ps.n_outputs
        off += ps.n_states
    Afull = np.zeros((ncol, ncol))
    Afull[:n, :n] = A
    rr = n
    for Ak in blocksA[1:]:
        Afull[rr:rr + Ak.shape[0]] = Ak
        rr += Ak.shape[0]
    Bfull = np.vstack(rowsB)
    Cz_full = np.hstack([Cz, np.zeros((nz, ncol - n))])
    Cfull = np.vstack(C_rows + [Cz_full])
    Dfull = np.vstack(D_rows + [np.hstack([Dzd, Dzw])])
    return ExtendedSystem(Afull, Bfull, Cfull, Dfull, nd, nw, nz, rows, atoms)


def _lmi_matrix(ext: ExtendedSystem, X, lambdas, gamma2):
    """Numeric LMI matrix at (X, lambda, gamma^2): the independent re-assembly."""
    A, B, C, D = ext.A, ext.B, ext.C, ext.D
    n = A.shape[0]
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A.T @ X + X @ A
    M[:n, n:] = X @ B
    M[n:, :n] = B.T @ X
    for lam, sl, at in zip(lambdas, ext.rows, ext.atoms):
        CD = np.hstack([C[sl], D[sl]])
        M += lam * CD.T @ at.P @ CD
    nz = ext.n_z
    CDz = np.hstack([C[-nz:], D[-nz:]]) if nz else np.zeros((0, n + m))
    M += CDz.T @ CDz
    M[n + ext.n_d:, n + ext.n_d:] -= gamma2 * np.eye(ext.n_w)
    return 0.5 * (M + M.T)


@dataclass
class RobustCertificate:
    """Storage X, multiplier weights and gamma on the extended system; :meth:`verify` re-checks."""

    ext: ExtendedSystem = field(repr=False)
    X: np.ndarray = field(repr=False)
    lambdas: np.ndarray
    gamma: float
    #: For the scaled notion the extended system already carries v/gamma and z/gamma (2.26), and
    #: the LMI is checked at unit level; None means the LMI level is gamma itself.
    lmi_level: float | None = None
    #: X >= 0 is part of the certificate (hard IQCs without a norm bound)
    x_psd: bool = False

    def max_eig(self) -> float:
        level = self.gamma if self.lmi_level is None else self.lmi_level
        return float(np.linalg.eigvalsh(_lmi_matrix(self.ext, self.X, self.lambdas, level**2))[-1])

    def verify(self) -> bool:
        """LMI strictly negative, every lambda >= 0, the positive ones (norm bound) > 0, and the
        extended system stable (M and every filter Hurwitz)."""
        lam_ok = all(l >= 0 for l in self.lambdas) and all(
            l > 0 for l, a in zip(self.lambdas, self.ext.atoms) if a.requires_positive)
        stable = bool(np.all(np.linalg.eigvals(self.ext.A).real < 0)) if self.ext.n_states else True
        x_ok = (not self.x_psd) or (np.linalg.eigvalsh(0.5 * (self.X + self.X.T)).min() >= 0 if self.X.size else True)
        return bool(lam_ok and stable and x_ok and self.max_eig() < 0)


@dataclass
class RobustPerformance:
    """Result of :func:`robust_performance`."""

    gamma: float
    lambdas: dict
    certificate: RobustCertificate
    scaled: bool
    build_s: float
    solve_s: float
    backend: str
    iterations: int
    history: list = field(default_factory=list)

    @property
    def X(self):
        return self.certificate.X

    def stats(self) -> dict:
        return {"gamma": self.gamma, "lambdas": self.lambdas, "scaled": self.scaled, "build_s": self.build_s,
                "solve_s": self.solve_s, "backend": self.backend, "iterations": self.iterations,
                "certificate_max_eig": self.certificate.max_eig(), "solves": len(self.history) or 1}


def _build(ext: ExtendedSystem, gamma2=None, margin=0.0, x_psd=False, unit_rows: int = 0, margin_var: bool = False):
    """The LMI problem; gamma2=None makes gamma^2 a decision variable (minimized).

    ``margin_var`` (with a fixed gamma2): the margin is a variable ``t <= 1`` (maximized) in
    ``F + t s I <= 0``, ``s`` the LMI's scale, instead of the constant ``margin``.

    ``unit_rows``: the last ``unit_rows`` performance outputs are at level one beside the inputs
    (a mixed supply ``|z_a|^2 - gamma^2 (|w|^2 - |z_b|^2)`` after multiplying through by
    gamma^2): with gamma2 a variable their quadratic form is scaled by it with the inputs'."""
    n, m = ext.A.shape[0], ext.B.shape[1]
    prob = LmiProblem("iqc robust performance")
    X = prob.symmetric(n, "X")
    if x_psd:
        prob.add_lmi(X, ">=", margin=1e-9, name="X psd (hard IQCs)")
    lams = [prob.scalar(f"lambda{k}") for k in range(len(ext.atoms))]
    C, D = ext.C, ext.D
    nz = ext.n_z
    CDz = np.hstack([C[-nz:], D[-nz:]]) if nz else np.zeros((0, n + m))
    if unit_rows and gamma2 is None:
        CDu, CDz = CDz[nz - unit_rows:], CDz[:nz - unit_rows]
    const = CDz.T @ CDz
    F = sym_bmat([[he(X @ ext.A), X @ ext.B], [None, np.zeros((m, m))]]) + const
    for lam, sl, at in zip(lams, ext.rows, ext.atoms):
        CD = np.hstack([C[sl], D[sl]])
        F = F + lam * (CD.T @ at.P @ CD)
        prob.add_linear(lam, ">=", LAMBDA_MIN if at.requires_positive else 0.0, name=f"{at.name} weight")
    Ew = np.zeros((n + m, n + m))
    Ew[n + ext.n_d:, n + ext.n_d:] = np.eye(ext.n_w)
    if unit_rows and gamma2 is None:
        Ew = Ew - CDu.T @ CDu
    g = None
    if gamma2 is None:
        g = prob.scalar("gamma2")
        F = F - g * Ew
        prob.minimize(g)
    else:
        F = F - gamma2 * Ew
    scale = max(1.0, float(np.abs(const).max()) if const.size else 1.0)
    if margin_var and gamma2 is not None:
        t = prob.scalar("t")
        prob.add_lmi(F + (scale * t) * np.eye(n + m), "<=", name="iqc, margin t")
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    else:
        prob.add_lmi(F, "<=", margin=margin * scale, name="iqc")
    return prob


def _storage_psd(system, uncertainty) -> bool:
    """Which theorem certifies the LMI: with a norm-bound multiplier weighted lambda_1 > 0 the
    combined multiplier has Pi_11 > 0 and Pi_22 < 0, and X needs no sign (Seiler 2015); without
    one, every multiplier must give a hard IQC and X >= 0 is imposed (Megretski-Rantzer with a
    dissipation inequality). Soft IQCs without a norm bound are refused."""
    if not system.is_stable():
        raise StabilityError(f"robust_performance: the nominal system {system.name or ''} is not stable "
                             f"(max Re pole {np.max(system.poles().real):.3g}); IQC analysis needs a stable M")
    if any(m.requires_positive for m in uncertainty.multipliers):
        return False
    soft = [m.name for m in uncertainty.multipliers if not m.hard]
    if soft:
        raise DimensionError(f"robust_performance: the soft IQCs {soft} need a NormBound multiplier beside them "
                             "(lambda_1 > 0 gives Pi_11 > 0; see NOTES.md)")
    return True


def robust_performance(system: StateSpace, uncertainty: Uncertainty, performance=("w", "z"), *,
                       scaled: bool = False, options: SolveOptions | None = None, margin: float = 1e-7,
                       backoff: float = 1e-6, rel_tol: float = 1e-4, gamma_max: float = 1e6,
                       search: str = "auto", start: float | None = None) -> RobustPerformance:
    """Certified robust performance gamma of F_u(system, Delta) from ``performance[0]`` to
    ``performance[1]`` over the uncertainties described by ``uncertainty``.

    Parameters
    ----------
    system : StateSpace or CooperativeSystem
        Stable, with the uncertainty groups of ``uncertainty`` and the performance groups; a
        cooperative system is analysed through its lumped model (family names such as ``"d"``
        for ``d[1] .. d[N]`` select the stacked channels).
    scaled : bool
        False: fixed uncertainty set, gamma^2 minimized directly. True: the scaled set of (2.20),
        bisection on gamma (``rel_tol``).
    margin : float
        Strictness margin of the LMI, relative to its constant term.
    search : {"auto", "kyp", "margin", "secant", "bisection"}
        Scaled set: how the least level is searched (:func:`~drake_coop.iqc.scaled.scaled_level_search`, a few
        optimizations at fixed scales, :func:`~drake_coop.iqc.scaled.scaled_margin_search`, regula falsi on the LMI's
        largest margin -- ``"kyp"``: the same with each level solved in the frequency domain,
        :mod:`drake_coop.iqc.kyp` -- or bisection on feasibility LMIs). All return a level
        certified by a re-verified LMI, equal to within ``rel_tol``. ``"auto"``:
        :func:`~drake_coop.iqc.scaled.auto_search`.
    start : float, optional
        Scaled set: the first level probed (a good guess, e.g. the previous iterate's, saves SDPs).
    """
    from drake_coop.iqc.scaled import auto_search, scaled_feasible, scaled_level_search, scaled_margin_search

    if not isinstance(system, StateSpace) and hasattr(system, "lumped"):
        system = system.lumped()  # a CooperativeSystem: analyse its lumped model F_L(S, A kron I)
    x_psd = _storage_psd(system, uncertainty)
    t0 = time.perf_counter()
    history = []
    if not scaled:
        ext = extended_system(system, uncertainty, performance)
        prob = _build(ext, None, margin, x_psd)
        build = time.perf_counter() - t0
        res = prob.solve(options)
        lam = _clip_lambdas(ext, [res.values[f"lambda{k}"] for k in range(len(ext.atoms))])
        X = res.values["X"]
        gamma = math.sqrt(max(res.values["gamma2"], 0.0))
        for _ in range(6):
            g_c = max(gamma, 1e-12) * (1 + backoff)
            cert = RobustCertificate(ext, 0.5 * (X + X.T), lam, g_c, x_psd=x_psd)
            if cert.verify():
                return RobustPerformance(g_c, _named(ext, lam), cert, False, build + res.build_s, res.solve_s,
                                         res.backend, res.iterations, history)
            backoff *= 10
        raise CertificateError(f"robust_performance: the solution does not certify gamma = {g_c:.6g} "
                               f"(max eig {cert.max_eig():.3e}); try a larger margin")
    # scaled set: each level a feasibility LMI in (X, lambda) (bisection), or (default) the
    # secant search on the best performance level at a fixed uncertainty scale (one SDP, linear
    # in gamma^2): 3-5 SDPs instead of 10-15 (:func:`drake_coop.lmi.secant_level_search`)
    stats = {"build": 0.0, "solve": 0.0, "backend": "", "iters": 0}
    if search == "auto":
        search = auto_search(extended_system(system, uncertainty, performance).A.shape[0], x_psd)
    if search == "secant":
        out = scaled_level_search(system, uncertainty, performance, lo=0.0, start=start or 1.0, options=options,
                                  margin=margin, x_psd=x_psd, rel_tol=rel_tol, gamma_max=gamma_max, stats=stats,
                                  history=history)
    elif search in ("margin", "kyp"):
        out = scaled_margin_search(system, uncertainty, performance, lo=0.0, start=start or 1.0, options=options,
                                   x_psd=x_psd, rel_tol=rel_tol, gamma_max=gamma_max, stats=stats, history=history,
                                   kyp=search == "kyp")
    elif search == "bisection":
        def feasible(gamma):
            return scaled_feasible(system, uncertainty, performance, gamma, options=options, margin=margin,
                                   x_psd=x_psd, stats=stats, history=history)

        if start:  # a guess (e.g. the previous iterate's level): walk from it, then bisect the bracket
            out = bisect_from(feasible, start, 0.0, rel_tol=rel_tol, expand=int(math.log2(gamma_max)) + 1)
        else:
            out = bisect(feasible, 0.0, 1.0, rel_tol=rel_tol, expand=int(math.log2(gamma_max)) + 1)
    else:
        raise OptionError(f"robust_performance: search must be 'auto', 'kyp', 'margin', 'secant' or 'bisection', "
                             f"got {search!r}")
    cert, lam, ext_s = out.witness
    return RobustPerformance(out.upper, _named(ext_s, lam), cert, True, stats["build"], stats["solve"],
                             stats["backend"], stats["iters"], history)


def _clip_lambdas(ext: ExtendedSystem, lam) -> np.ndarray:
    """Solvers meet ``lambda >= 0`` only to their tolerance (-1e-10 is common): clip to the
    bounds; the certificate then re-checks the LMI with exactly these values."""
    lam = np.asarray(lam, dtype=float)
    lo = np.array([LAMBDA_MIN if a.requires_positive else 0.0 for a in ext.atoms])
    return np.maximum(lam, lo)


def _named(ext: ExtendedSystem, lam) -> dict:
    return {at.name: float(l) for at, l in zip(ext.atoms, lam)}
