"""The IQC LMI solved in the frequency domain, its storage X from the KYP lemma.

The scaled-set LMI of :mod:`drake_coop.iqc.scaled` at a fixed level is

    L(X, lambda) = [[A'X + XA, XB], [B'X, 0]] + M(lambda) < 0,
    M(lambda) = M_0 + sum_k lambda_k M_k,

on the extended system (A, B) (:func:`~drake_coop.iqc.core.lmi_matrix` with X = 0 is
M(lambda)). For Hurwitz A the strict KYP lemma makes it equivalent to the frequency-domain
inequality

    Phi(w, lambda) = [T(w); I]^* M(lambda) [T(w); I] < 0   for all w in [0, inf],
    T(w) = (jwI - A)^{-1} B,

with X of any sign. The LMI has n(n+1)/2 storage entries (4100 on the ~90-state lumped loops of
Table 2.4, 1-2 min per SDP here); the inequality has only the multiplier weights, and it is
linear in them at every frequency. So:

1. *Cutting planes in frequency.* Maximize the margin ``tau`` with ``Phi(w_i, lambda) + tau I <= 0``
   on a grid of frequencies (an SDP with a few dozen variables and small LMIs). The grid is a
   relaxation: a level refused on it is refused by the LMI.
2. *Exact check.* ``Phi(w) + tau' I < 0`` for all w (``tau' = tau / 2``) holds iff the Hamiltonian
   of that Popov function has no imaginary eigenvalue (its value at w = inf is on the grid). Its
   imaginary eigenvalues are the frequencies where the inequality breaks: they and the midpoints
   between them join the grid, and 1-2 repeat.
3. *Storage.* With M(lambda) + diag(e1 I, e2 I) (e2 = tau'/2, e1 small enough to keep the
   inequality) the Riccati equation of the Popov function has a stabilizing solution X
   (Willems 1971; A is Hurwitz), at which the perturbed L is <= 0 by its Schur complement; the
   LMI itself then holds with margin min(e1, e2).

The result is a :class:`~drake_coop.iqc.certificate.RobustCertificate` re-verified by eigenvalues
like every other; steps 1-3 only find it. Storage with a sign constraint (X >= 0, hard IQCs
without a norm bound) is not what the KYP lemma gives: those problems keep the LMI.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from drake_coop.errors import DimensionError, InfeasibleError, OptionError
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import LAMBDA_MIN, ExtendedSystem, lmi_matrix
from drake_coop.lmi import LmiProblem
from drake_coop.lmi.affine import AffineMatrix

__all__ = ["kyp_margin", "frequency_grid", "KYP_ROUNDS", "KYP_MARGIN", "LMI_FALLBACK_STATES", "NORM_BOUND_CAP"]

#: rounds of steps 1-2 before a level is given up (measured: 1-4 on the agents of Table 2.4)
KYP_ROUNDS = 12
_CHUNK = 64  # frequencies per batched resolvent solve
#: the least grid margin taken for feasible (the margin is absolute: ``Phi + t I``, and the supply
#: has -I on w at every level). Any t > 0 would do, as the certificate's eigenvalues decide every
#: level; this only spares the Riccati step a margin of zero. The LMI searches need 1e-9 of their
#: scale against their solvers' noise (MARGIN_SEARCH_MARGIN)
KYP_MARGIN = 1e-12
#: where the grid finds a margin but no Riccati storage verifies, the LMI decides the level up to
#: this many states; above, the level counts as refused (lumped loops of Table 2.4 row 1, ~60
#: states: 3 such LMIs cost 33 s of a 603 s run, and the LMI there fails below levels the KYP search
#: certifies)
LMI_FALLBACK_STATES = 40


def frequency_grid(A: np.ndarray, points: int = 12, dense: bool = False) -> np.ndarray:
    """Frequencies for A's dynamics: 0, ``points`` log-spaced over two decades beyond its
    eigenvalue magnitudes, and the damped natural frequencies of its lightly damped modes (where
    the inequality binds first; all of them with ``dense``, and ``points`` per decade)."""
    ev = np.linalg.eigvals(A) if A.size else np.zeros(0)
    mag = np.abs(ev[np.abs(ev) > 1e-12])
    if mag.size == 0:
        mag = np.array([1.0])
    lo, hi = max(mag.min(), 1e-9) / 100.0, mag.max() * 100.0
    if dense:
        points = int(points * max(1.0, np.log10(hi / lo)))
    light = ev[(ev.imag > 1e-9) & (np.abs(ev.real) < (1.0 if dense else 0.3) * np.abs(ev))]
    grid = np.unique(np.concatenate([[0.0], np.geomspace(lo, hi, points), np.abs(light.imag)]))
    # merge frequencies within 1 % of each other (a grid of near twins only costs LMIs)
    keep = np.concatenate([[True], grid[1:] > 1.01 * grid[:-1]])
    return grid[keep]


class _Pieces:
    """Frequency responses of the LMI's pieces: ``Phi_k(w) = H_k(w)^* P_k H_k(w)`` per atom and
    ``Phi_0(w) = H_z^* H_z - E_w`` (level one), ``H(w) = C T(w) + D``."""

    def __init__(self, ext: ExtendedSystem):
        self.ext = ext
        n, m = ext.B.shape
        self.n, self.m = n, m
        zero = np.zeros(len(ext.atoms))
        self.M0 = lmi_matrix(ext, np.zeros((n, n)), zero, 1.0)  # M(0): the constant part
        self.Mk = []
        for k in range(len(ext.atoms)):
            e = np.zeros(len(ext.atoms))
            e[k] = 1.0
            self.Mk.append(lmi_matrix(ext, np.zeros((n, n)), e, 1.0) - self.M0)
        # the margin: t I on the inequality (the Popov function of M + t W). The LMI's own margin
        # t s I_{n+m} maps through KYP to t s (I + T^* T); with it the grid SDP meets its tolerance
        # long before the margins of ~1e-9 near the least level (Table 2.4 row 1's lumped loop: 0.1811
        # certified, against 0.1702 with t I). The margin t I rewards large norm-bound weights instead
        # (2.7e6 there, 57 in the LMI's solution): the witness handed on is therefore the economical
        # one of :func:`kyp_margin`.
        self.W = np.zeros((n + m, n + m))
        self.W[n:, n:] = np.eye(m)
        self.weights = np.array([max(1e-12, float(np.abs(Mk).max())) for Mk in self.Mk])
        self._cache = {}  # frequency set -> stack(): the dense grid is evaluated every round
        self._gains = {}  # frequency set -> the largest |(jwI - A)^-1 B| there

    def at(self, omegas) -> tuple[np.ndarray, list]:
        """``(Phi_0, [Phi_k, ..., I])`` stacked over ``omegas`` (inf allowed): arrays (F, m, m), the
        last one the margin's (``[T; I]^* W [T; I] = I``)."""
        ext, n, m = self.ext, self.n, self.m
        omegas = np.asarray(omegas, dtype=float)
        F = omegas.size
        G = np.zeros((F, n + m, m), dtype=complex)  # [T(w); I]
        G[:, n:, :] = np.eye(m)
        fin = np.where(np.isfinite(omegas))[0]
        I = np.eye(n)
        for c in range(0, fin.size, _CHUNK):
            idx = fin[c:c + _CHUNK]
            Z = 1j * omegas[idx, None, None] * I - ext.A
            G[idx, :n, :] = np.linalg.solve(Z, np.broadcast_to(ext.B, (idx.size, n, m)))
        if fin.size:
            self._gains[omegas.tobytes()] = float(np.max(np.linalg.norm(G[fin, :n, :], ord=2, axis=(1, 2))))
        GH = np.conj(np.swapaxes(G, 1, 2))

        def form(Mat):
            return GH @ (Mat @ G)

        return form(self.M0), [form(Mk) for Mk in self.Mk] + [np.broadcast_to(np.eye(m), (F, m, m))]

    def stack(self, omegas) -> np.ndarray:
        """The Hermitian parts of ``Phi_0, Phi_k, ..., I`` over ``omegas``: array (K + 2, F, m, m),
        kept for the last few frequency sets (a KYP analysis evaluates its dense grid every round)."""
        omegas = np.asarray(omegas, dtype=float)
        key = omegas.tobytes()
        if key in self._cache:  # least recently used first
            self._cache[key] = self._cache.pop(key)
        else:
            P0, Pk = self.at(omegas)
            S = np.stack([P0] + Pk)
            if len(self._cache) >= 4:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = 0.5 * (S + np.conj(np.swapaxes(S, 2, 3)))
        return self._cache[key]

    def value(self, omegas, lam, tau: float = 0.0) -> np.ndarray:
        """``Phi(w, lambda) + tau I`` at each of ``omegas`` (Hermitian)."""
        return np.tensordot(np.r_[1.0, np.asarray(lam, dtype=float), tau], self.stack(omegas), axes=1)


def _embed(H: np.ndarray) -> np.ndarray:
    """Hermitian H <= 0 as the real symmetric [[Re, -Im], [Im, Re]] <= 0."""
    return np.block([[H.real, -H.imag], [H.imag, H.real]])


#: the cap on every weight when the norm-bound weights are maximized (``objective="norm_bound"``):
#: they are bounded wherever v depends on w, the cap only keeps a degenerate problem bounded
NORM_BOUND_CAP = 1e6


#: a grid frequency outside the grid SDP's active set joins it when its constraint is violated by
#: more than this relative to the margin t (:func:`_grid_sdp`)
ACTIVE_TOL = 1e-3


def _grid_sdp(pieces: _Pieces, omegas, lam_lo, options, t_fixed: float | None = None,
              objective: str = "economical", hint: dict | None = None):
    """Step 1: max t, ``Phi(w_i, lambda) + t I <= 0`` on the grid and at w = inf, t <= 1; with
    ``t_fixed``, at that margin, the least weighted sum of the lambdas (``objective="economical"``,
    the economical multiplier) or the largest norm-bound weights (``"norm_bound"``, each over its
    quadratic form's largest entry, every weight capped at NORM_BOUND_CAP: the multipliers of
    :func:`drake_coop.iqc.scaled.synthesis_multipliers`). Returns ``(t, lambda, solve_s)``, lambda
    None on a solver failure.

    Only a few frequencies bind at the optimum (three of 14 on the lumped loop of Table 2.4 row 1),
    and the SDP's cost grows with every block it carries (clarabel: about the cube of each block's
    ``2m (2m + 1) / 2`` entries). It is therefore solved on an active set: the frequencies of
    ``hint["active"]`` (those that bound the last solve on this system) or every third one, and
    w = inf; every grid frequency violated by more than ``ACTIVE_TOL |t|`` then joins it, until none
    is. Each SDP relaxes the grid SDP (refusals stay sound); the last one's lambda attains its margin
    on the whole grid to within that tolerance."""
    pts = np.concatenate([np.asarray(omegas, float), [np.inf]])
    S = pieces.stack(pts)
    F = pts.size
    known = np.asarray((hint or {}).get("active", []), dtype=float)
    sub = np.zeros(F, dtype=bool)
    sub[-1] = True
    if known.size:
        sub |= np.isin(pts, known)
    if sub.sum() < 2:
        sub[::3] = True
    solve_s = 0.0
    for _ in range(F):
        t, lam, s_s = _subset_sdp(pieces, pts[sub], S[:, sub], lam_lo, options, t_fixed, objective)
        solve_s += s_s
        if lam is None:
            return t, lam, solve_s
        tt = t if t_fixed is None else t_fixed
        top = np.linalg.eigvalsh(np.tensordot(np.r_[1.0, np.maximum(lam, lam_lo), tt], S, axes=1))[:, -1]
        new = ~sub & (top > ACTIVE_TOL * max(abs(tt), 1e-9))
        if not new.any():
            break
        sub |= new
    if hint is not None:
        hint["active"] = pts[sub & (top > -0.5 * max(abs(tt), 1e-9))]
    return t, lam, solve_s


def _subset_sdp(pieces: _Pieces, pts, S, lam_lo, options, t_fixed, objective):
    """The SDP of :func:`_grid_sdp` on the frequencies ``pts`` (their pieces ``S``)."""
    K = len(pieces.Mk)  # the multipliers; the last piece of ``stack`` is the margin's
    prob = LmiProblem("kyp multipliers" if t_fixed is None else "kyp economical multipliers")
    lams = [prob.scalar(f"lambda{k}") for k in range(K)]
    t = prob.scalar("t")
    for i in range(pts.size):
        real = not np.isfinite(pts[i]) or pts[i] == 0.0
        mats = [H.real if real else _embed(H) for H in S[:, i]]
        coef = np.column_stack([Mk.ravel() for Mk in mats])[:, 1:]
        prob.add_lmi(AffineMatrix(mats[0], sp.csr_matrix(coef), prob), "<=", name=f"w={pts[i]:.4g}")
    for k, lk in enumerate(lams):
        prob.add_linear(lk, ">=", lam_lo[k], name=f"lambda{k} bound")
    if t_fixed is None:
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    else:
        prob.add_linear(t, "==", float(t_fixed), name="t fixed")
        obj = 0.0 * t
        if objective == "economical":
            for lk, c in zip(lams, pieces.weights):
                obj = obj + (1.0 / c) * lk
        elif objective == "norm_bound":
            for lk, c, at in zip(lams, pieces.weights, pieces.ext.atoms):
                prob.add_linear(lk, "<=", NORM_BOUND_CAP / c, name="weight cap")
                if at.requires_positive:
                    obj = obj - (1.0 / c) * lk
        else:
            raise OptionError(f"kyp: objective must be 'economical' or 'norm_bound', got {objective!r}")
        prob.minimize(obj)
    try:
        res = prob.solve(options)
    except InfeasibleError:
        return math.nan, None, 0.0
    lam = np.array([res.values[f"lambda{k}"] for k in range(K)])
    return float(res.values["t"]), lam, res.solve_s


def _popov_parts(pieces: _Pieces, lam, tau: float = 0.0):
    """``(Q, S, R)`` of ``M(lambda) + tau W`` (W the margin's matrix: Phi + tau I)."""
    M = pieces.M0 + sum(l * Mk for l, Mk in zip(lam, pieces.Mk)) + tau * pieces.W
    M = 0.5 * (M + M.T)
    n = pieces.n
    return M[:n, :n], M[:n, n:], M[n:, n:]


def _largest(pieces: _Pieces, omegas, lam, tau: float = 0.0) -> np.ndarray:
    """``lambda_max(Phi(w, lambda) + tau I)`` at each of ``omegas``."""
    return np.linalg.eigvalsh(pieces.value(omegas, lam, tau))[:, -1]


def _violated_peaks(pieces: _Pieces, dense, lam, tau) -> np.ndarray:
    """The local maxima of ``lambda_max(Phi + tau I)`` on the dense grid where it is >= 0."""
    g = _largest(pieces, dense, lam, tau)
    up = np.concatenate([[True], g[1:] >= g[:-1]]) & np.concatenate([g[:-1] >= g[1:], [True]])
    return dense[up & (g >= 0)]


def _crossings(pieces: _Pieces, lam, tau) -> np.ndarray:
    """Step 2: the frequencies where ``Phi(w, lambda) + tau I`` (the Popov function of
    ``M(lambda) + tau W``) is singular and not negative: imaginary eigenvalues of its Hamiltonian.
    Empty: the inequality holds at every w (it holds at w = inf, where R + tau I < 0 is on the grid)."""
    Q, S, R = _popov_parts(pieces, lam, tau)
    A, B = pieces.ext.A, pieces.ext.B
    Ri = np.linalg.inv(R)
    Ac = A - B @ Ri @ S.T
    Ham = np.block([[Ac, -B @ Ri @ B.T], [-(Q - S @ Ri @ S.T), -Ac.T]])
    ev = np.linalg.eigvals(Ham)
    tol = 1e-7 * max(1.0, np.abs(ev).max())
    w = np.unique(np.round(np.abs(ev.imag[np.abs(ev.real) <= tol]), 12))
    if w.size == 0:
        return w
    # a near-imaginary pair of a satisfied inequality would loop: keep the frequencies where the
    # largest eigenvalue is really >= 0 (it is at a true crossing)
    return w[_largest(pieces, w, lam, tau) > -1e-9]


def _storage(pieces: _Pieces, lam, tau, gain: float):
    """Step 3: X of the Riccati equation of ``M(lambda) + diag(e1 I, e2 I)``, ``e2 = tau / 2`` and
    ``e1 = tau / (4 (1 + gain^2))`` (then ten times smaller), ``gain`` the largest
    ``|(jwI - A)^{-1} B|`` seen: the inequality, which holds with margin tau, keeps a margin, and
    the LMI holds with margin min(e1, e2). Yielded for the certificate check."""
    n, m = pieces.n, pieces.m
    ext = pieces.ext
    Q0, S, R0 = _popov_parts(pieces, lam)
    for e1 in (0.25 * tau / (1.0 + gain**2), 0.025 * tau / (1.0 + gain**2)):
        try:
            X = sla.solve_continuous_are(ext.A, ext.B, Q0 + e1 * np.eye(n), R0 + 0.5 * tau * np.eye(m), s=S)
        except (np.linalg.LinAlgError, ValueError):
            continue
        X = 0.5 * (X + X.T)
        if np.all(np.isfinite(X)):
            yield X


def _gain(pieces: _Pieces, omegas) -> float:
    """The largest ``|(jwI - A)^{-1} B|`` over ``omegas`` (from the resolvents of :meth:`_Pieces.at`)."""
    key = np.asarray(omegas, dtype=float).tobytes()
    if key not in pieces._gains:
        pieces.at(omegas)
    return pieces._gains.get(key, 0.0)


def kyp_margin(ext: ExtendedSystem, *, options=None, margin: float = KYP_MARGIN, omegas=None, stats=None,
               grid_out: list | None = None, economize: float | None = None, objective: str = "economical",
               max_rounds: int = KYP_ROUNDS, hint: dict | None = None):
    """The multipliers of the level-one LMI on ``ext`` by steps 1-3 (module docstring).

    Each round solves the grid SDP, then adds to the grid the violated peaks of the largest
    eigenvalue on a dense grid and, when there are none, the Hamiltonian's crossings (with the
    midpoints between them). Returns ``(t, lambdas, X)``: ``t`` the grid's largest margin
    (absolute, ``Phi + t I``; <= 1; NaN when an SDP failed) and ``X`` a storage at which
    :class:`~drake_coop.iqc.core.RobustCertificate` verifies, or None (``t < margin``, or
    no verified storage was found in ``KYP_ROUNDS`` rounds). ``omegas`` is the starting grid
    (default :func:`frequency_grid`); the final one is appended to ``grid_out`` when given (a
    search over levels of one system passes it on: the cuts found at one level are the
    binding frequencies of the next, and the margins of refused levels come from one growing grid).

    ``economize``: the largest margin t at this level, already found (a search's earlier probe):
    instead of maximizing it again, the least weighted sum of the lambdas (each over its quadratic
    form's largest entry) at the margin t / 2 is sought the same way; ``X`` is None when its
    storage does not verify. The largest margin alone rewards large weights on the norm bound;
    ``objective="norm_bound"`` seeks the largest norm-bound weights there instead (see
    :func:`_grid_sdp`). ``max_rounds``: at most this many grid SDPs (the lambdas of the last are
    returned, X None if the rounds ran out). ``hint``: a dict a search passes to every level of
    one system (the frequencies that bound the last grid SDP, where the next one starts).

    The analysis runs with one BLAS thread: its matrices are small (dozens to a few hundred rows),
    where a second thread only costs (on this machine's two shared cores: the eigenvalues of a
    116-square Hamiltonian took 0.36 s with two threads, 0.04 s with one)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _kyp_margin(ext, options, margin, omegas, stats, grid_out, economize, objective, max_rounds,
                           {} if hint is None else hint)


def _kyp_margin(ext, options, margin, omegas, stats, grid_out, economize, objective, max_rounds, hint):
    if ext.n_states and np.any(np.linalg.eigvals(ext.A).real >= 0):
        raise DimensionError("kyp_margin: the extended system must be stable (the KYP lemma needs Hurwitz A)")
    pieces = _Pieces(ext)
    lam_lo = np.array([LAMBDA_MIN if a.requires_positive else 0.0 for a in ext.atoms])
    grid = frequency_grid(ext.A) if omegas is None else np.unique(np.asarray(omegas, float))
    dense = frequency_grid(ext.A, 40, dense=True)
    if economize is None:
        out = _kyp_rounds(pieces, grid, dense, lam_lo, options, margin, stats, rounds=max_rounds, hint=hint)
    else:
        out = _kyp_rounds(pieces, grid, dense, lam_lo, options, margin, stats, t_fixed=0.5 * economize,
                          objective=objective, rounds=max_rounds, hint=hint)
        out = (economize,) + out[1:]
    if grid_out is not None:
        grid_out.append(out[3])
    return out[:3]


def _kyp_rounds(pieces, grid, dense, lam_lo, options, margin, stats, t_fixed=None, objective="economical",
                rounds=KYP_ROUNDS, hint=None):
    ext = pieces.ext
    t, lam = math.nan, None
    for _ in range(rounds):
        t, lam, solve_s = _grid_sdp(pieces, grid, lam_lo, options, t_fixed, objective, hint)
        if stats is not None:
            stats["solve"] += solve_s
            stats["iters"] += 1
        if lam is None:
            return t, lam, None, grid
        lam = np.maximum(lam, lam_lo)
        refused = not t >= margin
        # the grid's t bounds the margin from above; at this lambda the margin is -max lambda_max(Phi).
        # Refused: t is accepted once the dense grid is within a quarter of it (so that the margins of
        # refused levels, which steer the search, come from a converged grid); feasible: once the
        # inequality holds with tau = t / 2 on the dense grid and then exactly (Hamiltonian)
        tau = 1.25 * t if refused else 0.5 * t
        w = _violated_peaks(pieces, dense, lam, tau)
        if w.size == 0:
            if refused:
                return t, lam, None, grid
            w = _crossings(pieces, lam, tau)
            if w.size == 0:
                break
            ws = np.sort(w)
            w = np.concatenate([ws, np.sqrt(ws[:-1] * ws[1:]), 0.5 * ws[:1], 2.0 * ws[-1:]])
        grid = np.unique(np.concatenate([grid, w]))
    else:
        return t, lam, None, grid
    for X in _storage(pieces, lam, tau, _gain(pieces, dense)):
        if RobustCertificate(ext, X, lam, 1.0, lmi_level=1.0).verify():
            return t, lam, X, grid
    return t, lam, None, grid
