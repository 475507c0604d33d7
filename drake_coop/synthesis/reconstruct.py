"""Well-conditioned controller reconstruction for the elimination method of :mod:`~drake_coop.synthesis.hinf`.

Three measures, each an exact equivalence of the synthesis problem (none changes what is
certified):

* **State balancing** (:func:`drake_coop.linear.balance_states`): a diagonal similarity
  ``x = T x_b`` with powers of two (exact) equalizing the row norms of ``[A B]`` and the column
  norms of ``[A; C]``. The controller ``y -> u`` does not depend on the plant's state coordinates;
  the LMIs, which do, become far better scaled (the F-16 weighted plant's step-1 optimum: 0.1188 in
  raw coordinates, the solver stopping early; 0.0865 balanced; the two-Riccati optimum 0.0854).
* **Closed-loop LMI in normalized coordinates** (:func:`controller_from_lyapunov`): with
  ``X_cl = Xh Xh`` fixed, the bounded-real LMI in ``Omega = [[A_K, B_K], [C_K, D_K]]`` is
  written for the closed loop in the coordinates ``x~ = Xh x`` (congruence by ``Xh^-1``), where
  the storage is the identity. The LMI matrix is then of order one whatever ``cond(X_cl)``
  (1e10 on the F-16 plant), and its strictness margin ``t I`` is a margin relative to ``X_cl``.
  It is solved in the projection basis (:func:`_controller_lmi`): rows rotated by an orthogonal
  matrix and the controller replaced by its image ``O`` under U and V, which makes the SDP's
  constraint matrix sparse (5x faster, no clarabel NumericalError) without changing the problem.
* **Certificate in the same coordinates** (:func:`certify_closed_loop`): the recomputed closed
  loop is transformed by ``Xh`` and the bounded-real matrix is checked with storage
  ``gamma I``; congruence preserves inertia, so this is the same inequality, evaluated where it
  is well conditioned. A fresh :func:`drake_coop.lmi.hinf_bound` is the fallback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from drake_coop.errors import CertificateError, DimensionError, InfeasibleError, OptionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import LmiProblem, SolveOptions, he, hinf_bound, sym_bmat
from drake_coop.lmi.hinf import HinfCertificate, RateCertificate

__all__ = ["normalizing_root", "controller_explicit", "controller_from_lyapunov",
           "certify_closed_loop"]


def normalizing_root(X: np.ndarray):
    """``(Xh, Xh^-1)`` with ``Xh Xh = X`` (symmetric root); CertificateError if X is not > 0."""
    w, V = np.linalg.eigh(0.5 * (X + X.T))
    if w.size and w[0] <= 0:
        raise CertificateError(f"hinf_synthesis: the closed-loop storage is not positive definite "
                               f"(min eigenvalue {w[0]:.3e}); raise the back-off")
    return (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T


def _normalized_data(p, Xc: np.ndarray):
    """The bounded-real matrix at fixed ``X_cl`` in normalized coordinates, affine in Omega:
    ``F(Omega, g) = Theta0 - g E + U Omega V + (U Omega V)'`` (module docstring)."""
    n, nw, nu, nz, ny = p.sizes
    nk = Xc.shape[0] - n
    Xh, Xih = normalizing_root(Xc)
    A0 = sla.block_diag(p.A, np.zeros((nk, nk)))
    B0 = np.block([[np.zeros((n, nk)), p.B2], [np.eye(nk), np.zeros((nk, nu))]])
    C0 = np.block([[np.zeros((nk, n)), np.eye(nk)], [p.C2, np.zeros((ny, nk))]])
    B1, D21 = np.vstack([p.B1, np.zeros((nk, nw))]), np.vstack([np.zeros((nk, nw)), p.D21])
    C1, D12 = np.hstack([p.C1, np.zeros((nz, nk))]), np.hstack([np.zeros((nz, nk)), p.D12])
    XB0, C0i = Xh @ B0, C0 @ Xih
    return nk, Xh, Xih, A0, B0, C0, B1, D21, C1, D12, XB0, C0i


@dataclass(frozen=True)
class _Projection:
    """The bounded-real matrix at fixed X_cl, ``Theta(g) + he(U Omega V)`` with
    ``Theta(g) = T0 - g E``, and its projection-lemma bases: ``U = Gam diag(su) Wu'``,
    ``V' = Lam diag(sv) Wv'`` (thin SVDs on the numerical ranks), ``Nu`` / ``Nv`` orthonormal
    complements of Gam / Lam, ``T = [Gam, Nu]``."""

    nk: int
    T0: np.ndarray
    E: np.ndarray
    U: np.ndarray
    V: np.ndarray
    Gam: np.ndarray
    su: np.ndarray
    Wu: np.ndarray
    Lam: np.ndarray
    sv: np.ndarray
    Wv: np.ndarray
    Nu: np.ndarray
    Nv: np.ndarray

    @property
    def T(self) -> np.ndarray:
        return np.hstack([self.Gam, self.Nu])

    def omega(self, values) -> np.ndarray:
        """Omega (minimum norm) from ``O`` with ``U Omega V = Gam O Lam'``."""
        O = values["O"] if isinstance(values, dict) else values
        return (self.Wu / self.su) @ O @ (self.Wv / self.sv).T


def _projection_data(p, Xc: np.ndarray) -> _Projection:
    n, nw, nu, nz, ny = p.sizes
    nk, Xh, Xih, A0, B0, C0, B1, D21, C1, D12, XB0, C0i = _normalized_data(p, Xc)
    nx = n + nk
    At0, Bt0, Ct0 = Xh @ A0 @ Xih, Xh @ B1, C1 @ Xih
    T0 = np.block([[At0 + At0.T, Bt0, Ct0.T],
                   [Bt0.T, np.zeros((nw, nw)), p.D11.T],
                   [Ct0, p.D11, np.zeros((nz, nz))]])
    E = sla.block_diag(np.zeros((nx, nx)), np.eye(nw + nz))
    U = np.vstack([XB0, np.zeros((nw, nk + nu)), D12])
    V = np.hstack([C0i, D21, np.zeros((nk + ny, nz))])
    Gam, su, Wu = _orth_range(U)
    Lam, sv, Wv = _orth_range(V.T)
    Nu = sla.null_space(Gam.T) if 0 < Gam.shape[1] < U.shape[0] else np.zeros((U.shape[0], 0))
    Nv = sla.null_space(Lam.T) if 0 < Lam.shape[1] < V.shape[1] else np.zeros((V.shape[1], 0))
    if Gam.shape[1] == 0:
        Nu = np.eye(U.shape[0])
    if Lam.shape[1] == 0:
        Nv = np.eye(V.shape[1])
    return _Projection(nk, T0, E, U, V, Gam, su, Wu, Lam, sv, Wv, Nu, Nv)


def _controller_lmi(p, Xc: np.ndarray, level=None, congruence: bool = False, rate_terms=None):
    """The bounded-real LMI at fixed ``X_cl`` as an SDP in the controller (module docstring).

    Written in the projection basis (:func:`_projection_data`): rows rotated by the orthogonal
    ``T = [Gamma, U_perp]`` and the controller entered as ``O`` with ``U Omega V = Gamma O Lambda'``.
    An orthogonal congruence keeps every eigenvalue and the change of variables is one-to-one
    (minimum-norm Omega where U or V lose rank), so the level, the margin ``t`` and the feasible
    set are those of the LMI in Omega. But each entry of O now enters one row and column of the
    LMI instead of all of them: on a cooperative F-16 agent (44 x 44 LMI, 342 controller entries)
    the constraint matrix has 13.7e3 nonzeros instead of 275e3, clarabel takes 0.5-0.6 s instead of
    2.6-3.2 s, and it no longer stops with a NumericalError on an ill-conditioned X_cl.
    ``congruence``: the last resort of :func:`controller_from_lyapunov`, the Omega form with the
    diagonal congruence below.
    ``rate_terms``: derivatives ``dX_cl`` (closed-loop state coordinates) of a parameter-dependent
    storage at the vertices of the rate bounds; the LMI is then imposed once per term with it
    added to the state block (one controller for every rate, :mod:`~drake_coop.synthesis.lpv`).
    """
    if congruence:
        if rate_terms:
            raise DimensionError("controller LMI: rate terms need the projection basis form")
        return _controller_lmi_congruence(p, Xc, level)
    d = _projection_data(p, Xc)
    N, r = d.T.shape[0], d.Gam.shape[1]
    prob = LmiProblem("hinf controller (projection basis)")
    O = prob.full(r, d.Lam.shape[1], "O")
    TtE = d.T.T @ d.E @ d.T
    TtE = 0.5 * (TtE + TtE.T)
    T0s = [d.T0]
    if rate_terms:
        _, Xih = normalizing_root(Xc)
        nx = Xc.shape[0]
        T0s = []
        for D in rate_terms:
            T0 = d.T0.copy()
            T0[:nx, :nx] += Xih @ D @ Xih
            T0s.append(T0)
    g = prob.scalar("gamma") if level is None else level
    t = None if level is None else prob.scalar("t")
    for v, T0 in enumerate(T0s):
        TtT0 = d.T.T @ T0 @ d.T
        TtT0 = 0.5 * (TtT0 + TtT0.T)  # symmetric up to rounding of large entries
        F = TtT0 - g * TtE + he(np.eye(N)[:, :r] @ O @ (d.Lam.T @ d.T))
        tag = f", rate vertex {v}" if rate_terms else ""
        if level is None:
            prob.add_lmi(F, "<=", name="bounded real, storage I" + tag)
        else:  # fixed level: the most strictly feasible controller (relative margin t <= 1)
            prob.add_lmi(F + t * np.eye(N), "<=", name="bounded real, storage I, margin t" + tag)
    if level is None:
        prob.minimize(g)
    else:
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    return prob, d.nk, d.omega


def _controller_lmi_congruence(p, Xc: np.ndarray, level=None):
    n, nw, nu, nz, ny = p.sizes
    nk, Xh, Xih, A0, B0, C0, B1, D21, C1, D12, XB0, C0i = _normalized_data(p, Xc)
    prob = LmiProblem("hinf controller (normalized, congruence)")
    Om = prob.full(nk + nu, nk + ny, "Omega")
    At = Xh @ A0 @ Xih + XB0 @ Om @ C0i
    Bt = Xh @ B1 + XB0 @ Om @ D21
    Ct = C1 @ Xih + D12 @ Om @ C0i
    Dt = p.D11 + D12 @ Om @ D21
    g = prob.scalar("gamma") if level is None else level
    F = sym_bmat([[he(At), Bt, Ct.T],
                  [None, -(g * np.eye(nw)), Dt.T],
                  [None, None, -(g * np.eye(nz))]])
    # an ill-conditioned X_cl leaves the normalized state block orders of magnitude above the
    # level (|Xh A0 Xih| 1.3e5 against 0.39 for a cooperative F-16 agent). A diagonal congruence
    # D F D (same feasible Omega) brings the blocks to unit size, but its "most strictly feasible"
    # Omega is another one, nearly on the state block's boundary (margin 4e-10): the F-16
    # single-agent K_nom analysed at 2.128 instead of 1.906 with it. So it is only the last resort.
    a = np.linalg.norm(Xh @ A0 @ Xih, 2) + np.linalg.norm(XB0, 2) * np.linalg.norm(C0i, 2)
    ref = 1.0 if level is None else max(level, 1e-12)
    if a > ref:
        dd = np.r_[np.full(At.shape[0], 1.0 / math.sqrt(a)), np.full(nw + nz, 1.0 / math.sqrt(ref))]
        F = np.diag(dd) @ F @ np.diag(dd)
    if level is None:
        prob.add_lmi(F, "<=", name="bounded real, storage I")
        prob.minimize(g)
    else:
        t = prob.scalar("t")
        prob.add_lmi(F + t * np.eye(F.shape[0]), "<=", name="bounded real, storage I, margin t")
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    return prob, nk, lambda values: values["Omega"]


def _orth_range(M, rtol=1e-10):
    """``(Q, s, W)``: thin SVD of M restricted to its numerical rank (``M = Q diag(s) W'``)."""
    Q, s, Wt = np.linalg.svd(M, full_matrices=False)
    r = int(np.sum(s > rtol * max(s[0], 1e-300))) if s.size else 0
    return Q[:, :r], s[:r], Wt[:r].T


def _level_threshold(T0, E, lo=0.0, hi=None, rel_tol=1e-10):
    """Least ``g >= lo`` with ``T0 - g E < 0`` (E >= 0; bisection on the largest eigenvalue)."""
    if T0.size == 0:
        return lo
    neg = lambda g: np.linalg.eigvalsh(T0 - g * E)[-1] < 0  # noqa: E731
    hi = max(1.0, lo) if hi is None else hi
    for _ in range(200):
        if neg(hi):
            break
        hi *= 2.0
    else:
        return math.inf
    lo_ = lo
    while hi - lo_ > rel_tol * hi:
        mid = 0.5 * (lo_ + hi)
        lo_, hi = (lo_, mid) if neg(mid) else (mid, hi)
    return hi


def controller_explicit(p, Xc: np.ndarray, backoff: float = 1e-3, level_only: bool = False):
    """Controller matrices at fixed ``X_cl`` in closed form (no SDP).

    With X_cl fixed the bounded-real matrix in normalized coordinates is
    ``F = Theta(g) + U Omega V + (U Omega V)'``. It has a solution Omega iff the two projections
    ``U_perp' Theta(g) U_perp < 0`` and ``V_perp' Theta(g) V_perp < 0`` hold (projection lemma);
    both are monotone in g, so the least level ``gamma_K`` is found by bisection on eigenvalues.
    At ``gamma_K (1 + backoff)``, with ``Gamma``, ``Lambda`` orthonormal bases of U's range and
    V's row space (``U Omega V = Gamma O Lambda``; rank-deficient U / V give the minimum-norm
    Omega), rows in the basis ``[Gamma, U_perp]`` turn ``F < 0`` by a Schur complement on the
    ``U_perp`` block into the quadratic inequality ``O W O' + he(O b) + c < 0``; its central
    solution ``O = -b' W^-1`` is the smallest left-hand side in the matrix order, hence feasible
    whenever any O is. (Skelton, Iwasaki & Grigoriadis's parametrization with ``R = I / tau``
    tends to it as ``tau -> inf`` but loses all precision there: the admissible tau was 1e12 on
    the F-16 plant.)

    Returns ``(Ak, Bk, Ck, Dk, level, max_eig)`` or None when no admissible Omega is found
    (the caller then solves the SDPs of :func:`controller_from_lyapunov`); with ``level_only``
    just ``gamma_K`` (inf if none).

    Measured: the central solution reaches the level but is a high-gain controller (largest
    ``|A_K|`` entry 1.5e6 against 4e3-1e4 for the most strictly feasible SDP solution at the same
    level, on the cooperative F-16 agents), and such a K_nom was not robust at all under the IQC
    analysis (gamma inf / 169 against 7.79 / 8.54): it is not the default of the LMI path. On the
    Riccati path of :func:`~drake_coop.synthesis.hinf.hinf_synthesis` (storage from the Riccati
    equations, contragredient coordinates) it is, and was robust there: the lumped robust loop of
    Table 2.4 row 4 ended at 0.232 with it and at 0.223 with the SDP, in 250 s instead of 437 s.
    """
    d = _projection_data(p, Xc)
    nk, T0, E, U, V, Gam, su, Wu, LamT, sv, Wv, Nu, Nv = (d.nk, d.T0, d.E, d.U, d.V, d.Gam, d.su, d.Wu, d.Lam,
                                                            d.sv, d.Wv, d.Nu, d.Nv)
    if Gam.shape[1] == 0 or LamT.shape[1] == 0:
        return None
    g_min = max(_level_threshold(Nu.T @ T0 @ Nu, Nu.T @ E @ Nu), _level_threshold(Nv.T @ T0 @ Nv, Nv.T @ E @ Nv))
    if level_only:
        return g_min
    if not math.isfinite(g_min):
        return None
    level = max(g_min, 1e-12) * (1 + backoff)
    Th = T0 - level * E
    if Nu.shape[1] == 0:
        return None
    # rows in the basis [Gam, Nu]: F = [[T11 + he(O L1), T12 + O L2], [., T22]] with O = Omega~,
    # L1 = Lam Gam, L2 = Lam Nu; T22 < 0 (first projection). Its Schur complement is
    # O W O' + he(O b) + c with W = L2 N L2', N = -T22^-1, b = L1 + L2 N T21, c = T11 + T12 N T21:
    # smallest (matrix sense) at the central solution O = -b' W^-1, feasible iff any O is.
    Lam = LamT.T
    T12, T22 = Gam.T @ Th @ Nu, Nu.T @ Th @ Nu
    try:
        c22 = np.linalg.cholesky(-T22)
    except np.linalg.LinAlgError:
        return None
    L1, L2 = Lam @ Gam, Lam @ Nu
    Y2 = sla.solve_triangular(c22, L2.T, lower=True)          # N = c22^-T c22^-1
    Y1 = sla.solve_triangular(c22, T12.T, lower=True)
    W = Y2.T @ Y2
    bm = L1 + Y2.T @ Y1
    Ot = -np.linalg.lstsq(W, bm, rcond=1e-13)[0].T
    Om = (Wu / su) @ Ot @ (Wv / sv).T
    X = U @ Om @ V
    scale = max(np.abs(Th).max(), 1e-300)
    ev = np.linalg.eigvalsh(Th + X + X.T)[-1] / scale
    if not (np.isfinite(ev) and ev < 0):
        return None
    best = (ev, Om)
    Om = best[1]
    return Om[:nk, :nk], Om[:nk, nk:], Om[nk:, :nk], Om[nk:, nk:], level, best[0]


def controller_from_lyapunov(p, Xc: np.ndarray, options: SolveOptions | None = None, backoff: float = 1e-3,
                             method: str = "projection", rate_terms=None, level_hint: float | None = None):
    """Controller matrices at fixed ``X_cl`` (plant ``p`` with D22 = 0).

    The least level gamma_K, then at ``gamma_K (1 + backoff)`` the most strictly feasible
    ``Omega`` of the bounded-real LMI in normalized coordinates (module docstring; an SDP).
    ``method`` says how gamma_K is found: ``"projection"`` (default) from the projection lemma's
    two eigenvalue conditions (:func:`controller_explicit` with ``level_only``; exact, no SDP),
    ``"sdp"`` by minimizing it in a first SDP. ``"explicit"``: also Omega in closed form (the
    central solution; fast but high-gain, see :func:`controller_explicit`), the SDPs if it
    fails. The caller certifies the closed loop (:func:`certify_closed_loop`). Returns
    ``(Ak, Bk, Ck, Dk, level, LmiResult or None)``.

    ``rate_terms`` (a parameter-dependent storage's derivatives at the rate vertices, see
    :func:`_controller_lmi`): one controller for all of them, found by the SDPs whatever the
    ``method`` (the projection-lemma level holds for one LMI, not for several with one Omega).
    ``level_hint``: a level at which X_cl is known to admit a controller (the synthesis level it
    was built for), used when the SDP that minimizes the level fails (clarabel reported
    "PrimalInfeasible" for it on ill-conditioned storages of the F-16 scaled plants).
    """
    if method not in ("projection", "explicit", "sdp"):
        raise OptionError(f"controller_from_lyapunov: method must be 'projection', 'explicit' or 'sdp', got {method!r}")
    if rate_terms:
        prob, nk, _ = _controller_lmi(p, Xc, rate_terms=rate_terms)
        try:
            level = max(float(prob.solve(options).values["gamma"]), 1e-12) * (1 + backoff)
        except InfeasibleError:
            if level_hint is None:
                raise
            level = float(level_hint)
        prob, nk, omega = _controller_lmi(p, Xc, level, rate_terms=rate_terms)
        res = prob.solve(options)
        O = omega(res.values)
        return O[:nk, :nk], O[:nk, nk:], O[nk:, :nk], O[nk:, nk:], level, res
    gk = None
    if method == "explicit":
        out = controller_explicit(p, Xc, backoff)
        if out is not None:
            return (*out[:5], None)
    elif method == "projection":
        g = controller_explicit(p, Xc, backoff, level_only=True)
        gk = float(g) if g is not None and math.isfinite(g) else None
    if gk is None:
        prob, nk, _ = _controller_lmi(p, Xc)
        try:
            gk = float(prob.solve(options).values["gamma"])
        except InfeasibleError:
            if level_hint is None:
                raise
            gk = float(level_hint) / (1 + backoff)
    level = max(gk, 1e-12) * (1 + backoff)
    prob, nk, omega = _controller_lmi(p, Xc, level)
    try:
        res = prob.solve(options)
    except InfeasibleError:  # no backend solved it: the congruence-scaled LMI
        prob, nk, omega = _controller_lmi(p, Xc, level, congruence=True)
        res = prob.solve(options)
    O = omega(res.values)
    return O[:nk, :nk], O[:nk, nk:], O[nk:, :nk], O[nk:, nk:], level, res


def certify_closed_loop(cl: StateSpace, Xc: np.ndarray | None, gamma: float, backoff: float = 1e-6,
                        fallback: bool = True, rate_terms=None):
    """A strictly verified bounded-real certificate of ``||cl|| < gamma_c``.

    First from the synthesis storage: the certificate holds ``cl`` itself with the similarity
    ``x = X_cl^-1/2 x~`` into the coordinates where ``X_cl = I``, and checks the LMI there with
    storage ``gamma_c I``; else, with
    ``fallback``, from a fresh :func:`hinf_bound` on ``cl`` itself. Returns
    ``(certificate, refreshed)``; ``(None, False)`` when neither applies. ``rate_terms``: the
    storage's derivatives at the rate vertices (a parameter-dependent storage): the certificate
    is then a :class:`~drake_coop.lmi.hinf.RateCertificate` with them, and there is no fallback.
    """
    if Xc is not None and cl.is_stable():
        try:
            Xh, Xih = normalizing_root(Xc)
        except CertificateError:
            Xh = None
        if Xh is not None:
            A, B, C, D = cl.A, cl.B, cl.C, cl.D
            T = [Xih @ Dx @ Xih for Dx in rate_terms] if rate_terms else None
            bo = 0.0
            for _ in range(4):
                gc = gamma * (1 + bo)
                cert = (RateCertificate(A, B, C, D, T, gc, T=Xih) if T else
                        HinfCertificate(A, B, C, D, gc * np.eye(A.shape[0]), gc, T=Xih))
                if cert.verify():
                    return cert, False
                bo = max(10 * bo, backoff)
    if not fallback or rate_terms:
        return None, False
    try:
        hb = hinf_bound(cl, backoff=backoff)
    except (CertificateError, InfeasibleError) as exc:
        raise CertificateError(f"hinf_synthesis: the closed loop could not be certified at {gamma:.6g} ({exc}); "
                               "raise the back-off") from None
    return hb.certificate, True
