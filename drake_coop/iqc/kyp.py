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
from threadpoolctl import threadpool_limits

from drake_coop.errors import DimensionError
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import LAMBDA_MIN, ExtendedSystem
from drake_coop.iqc.kyp_sdp import NORM_BOUND_CAP, FrequencyPieces, grid_sdp

__all__ = ["kyp_margin", "frequency_grid", "KYP_ROUNDS", "ECONOMICAL_ROUNDS", "ECONOMICAL_MAX_STATES", "KYP_MARGIN",
           "LMI_FALLBACK_STATES", "NORM_BOUND_CAP"]

#: rounds of steps 1-2 before a level is given up (measured: 1-4 on the agents of Table 2.4)
KYP_ROUNDS = 12
#: rounds of the economical witness at a level already certified (the last step of a search with
#: ``scaled_margin_search(economical=True)``; its largest-margin witness kept when this one does not
#: verify). Measured on the lumped loops of Table 2.4 rows 1 and 4: every economical witness that
#: verified did so within 3 rounds; one that did not ran all 12 (24 grid SDPs, 205 blocks of 24 x 24:
#: a sixth of row 4's SDP time) and was dropped
ECONOMICAL_ROUNDS = 4
#: the economical witness is sought by default up to this many states of the extended system. On the
#: per-agent loops of the distributed Table 2.4 (~30 states) it is cheap and the robust loops got K_rob
#: up to 0.3 % lower with it (rows 4, 6, 8, 12); on the lumped loops (60-95 states) it cost a quarter
#: of the row, few of its witnesses verified within their rounds (3 of 7 on row 1, none in their first
#: round on rows 1 and 4), and the loops did no better with it (gamma_rob 0.11533 / 0.20402 with,
#: 0.11505 / 0.20396 without)
ECONOMICAL_MAX_STATES = 40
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


def _popov_parts(pieces: FrequencyPieces, lam, tau: float = 0.0):
    """``(Q, S, R)`` of ``M(lambda) + tau W`` (W the margin's matrix: Phi + tau I)."""
    M = pieces.M0 + sum(l * Mk for l, Mk in zip(lam, pieces.Mk)) + tau * pieces.W
    M = 0.5 * (M + M.T)
    n = pieces.n
    return M[:n, :n], M[:n, n:], M[n:, n:]


def _largest(pieces: FrequencyPieces, omegas, lam, tau: float = 0.0) -> np.ndarray:
    """``lambda_max(Phi(w, lambda) + tau I)`` at each of ``omegas``."""
    return np.linalg.eigvalsh(pieces.value(omegas, lam, tau))[:, -1]


def _violated_peaks(pieces: FrequencyPieces, dense, lam, tau) -> np.ndarray:
    """The local maxima of ``lambda_max(Phi + tau I)`` on the dense grid where it is >= 0."""
    g = _largest(pieces, dense, lam, tau)
    up = np.concatenate([[True], g[1:] >= g[:-1]]) & np.concatenate([g[:-1] >= g[1:], [True]])
    return dense[up & (g >= 0)]


def _crossings(pieces: FrequencyPieces, lam, tau) -> np.ndarray:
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


def _storage(pieces: FrequencyPieces, lam, tau, gain: float):
    """Step 3: X of the Riccati equation of ``M(lambda) + diag(e1 I, e2 I)``, ``e2 = tau / 2`` and
    ``e1 = tau / (4 (1 + gain^2))`` (then ten times smaller), ``gain`` the largest
    ``|(jwI - A)^{-1} B|`` seen: the inequality, which holds with margin tau, keeps a margin, and
    the LMI holds with margin min(e1, e2). Yielded for the certificate check, each after one Newton
    step on its equation (:func:`_newton_step`)."""
    n, m = pieces.n, pieces.m
    ext = pieces.ext
    Q0, S, R0 = _popov_parts(pieces, lam)
    for e1 in (0.25 * tau / (1.0 + gain**2), 0.025 * tau / (1.0 + gain**2)):
        Q, R = Q0 + e1 * np.eye(n), R0 + 0.5 * tau * np.eye(m)
        try:
            X = sla.solve_continuous_are(ext.A, ext.B, Q, R, s=S)
        except (np.linalg.LinAlgError, ValueError):
            continue
        X = 0.5 * (X + X.T)
        if np.all(np.isfinite(X)):
            yield _newton_step(ext.A, ext.B, Q, S, R, X)


def _riccati_residual(A, B, Q, S, R, X):
    """``A'X + XA + Q - (XB + S) R^-1 (B'X + S')`` and the gain ``K = R^-1 (B'X + S')``."""
    K = np.linalg.solve(R, B.T @ X + S.T)
    return A.T @ X + X @ A + Q - (X @ B + S) @ K, K


def _newton_step(A, B, Q, S, R, X):
    """X after one Newton (Kleinman) step on its Riccati equation, ``(A - BK)' dX + dX (A - BK) =
    -residual``, when that lowers the residual's largest entry; else X.

    The margin the storage leaves in the LMI is e1, which on large loops is far below the Riccati
    solver's residual (Table 2.4 row 1's lumped loops: e1 ~ 1e-9, residual 1e-8 .. 1e-6), so the
    certificate failed at levels whose grid margin was positive and the search stepped on; one step
    brings the residual to ~1e-10 there and the LMI's largest eigenvalue to about -e1."""
    res, K = _riccati_residual(A, B, Q, S, R, X)
    try:
        dX = sla.solve_continuous_lyapunov((A - B @ K).T, -res)
    except (np.linalg.LinAlgError, ValueError):
        return X
    Xn = X + 0.5 * (dX + dX.T)
    if not np.all(np.isfinite(Xn)):
        return X
    new, _ = _riccati_residual(A, B, Q, S, R, Xn)
    return Xn if np.abs(new).max() < np.abs(res).max() else X


def _gain(pieces: FrequencyPieces, omegas) -> float:
    """The largest ``|(jwI - A)^-1 B|`` over ``omegas`` (:meth:`FrequencyPieces.gain`)."""
    return pieces.gain(omegas)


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
    :func:`~drake_coop.iqc.kyp_sdp.grid_sdp`). ``max_rounds``: at most this many grid SDPs (the lambdas of the last are
    returned, X None if the rounds ran out). ``hint``: a dict a search passes to every level of
    one system (the frequencies that bound the last grid SDP, where the next one starts); without
    ``omegas`` its frequencies also join the starting grid (carried from a related system).

    The analysis runs with one BLAS thread: its matrices are small (dozens to a few hundred rows),
    where a second thread only costs (on this machine's two shared cores: the eigenvalues of a
    116-square Hamiltonian took 0.36 s with two threads, 0.04 s with one)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _kyp_margin(ext, options, margin, omegas, stats, grid_out, economize, objective, max_rounds,
                           {} if hint is None else hint)


def _kyp_margin(ext, options, margin, omegas, stats, grid_out, economize, objective, max_rounds, hint):
    if ext.n_states and np.any(np.linalg.eigvals(ext.A).real >= 0):
        raise DimensionError("kyp_margin: the extended system must be stable (the KYP lemma needs Hurwitz A)")
    pieces = FrequencyPieces(ext)
    lam_lo = np.array([LAMBDA_MIN if a.requires_positive else 0.0 for a in ext.atoms])
    grid = frequency_grid(ext.A) if omegas is None else np.unique(np.asarray(omegas, float))
    if omegas is None and hint.get("active") is not None:  # frequencies carried from a related system
        active = np.asarray(hint["active"], float)
        grid = np.unique(np.concatenate([grid, active[np.isfinite(active) & (active >= 0)]]))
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
        t, lam, solve_s = grid_sdp(pieces, grid, lam_lo, options, t_fixed, objective, hint)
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
