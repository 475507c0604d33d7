"""Step 1 of :mod:`drake_coop.iqc.kyp`: the frequency responses of the LMI's pieces and the grid
SDP on them (``max t`` with ``Phi(w_i, lambda) + t I <= 0`` on a grid of frequencies), solved on an
active set of frequencies."""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import InfeasibleError, OptionError
from drake_coop.iqc.core import ExtendedSystem, lmi_matrix
from drake_coop.lmi import LmiProblem, LmiWorkspace, SolveOptions
from drake_coop.lmi.affine import AffineMatrix
from drake_coop.lmi.problem import LmiConstraint

__all__ = ["FrequencyPieces", "grid_sdp", "grid_problem", "embed_hermitian", "NORM_BOUND_CAP", "ACTIVE_TOL",
           "MODAL_COND"]

_CHUNK = 64  # frequencies per batched resolvent solve
#: the cap on every weight when the norm-bound weights are maximized (``objective="norm_bound"``):
#: they are bounded wherever v depends on w, the cap only keeps a degenerate problem bounded
NORM_BOUND_CAP = 1e6
#: the frequency responses come from A's eigendecomposition when its eigenvector matrix is
#: conditioned better than this, else from a solve per frequency (measured on the lumped loops of
#: Table 2.4 rows 1 and 4, 60-96 states, cond 5e5 - 9e6: relative differences 7e-14 - 8e-11 on the
#: dense grid; 2.6-3.2x less time per analysed level)
MODAL_COND = 1e7
#: a grid frequency outside the grid SDP's active set joins it when its constraint is
#: violated by more than this relative to the margin t (:func:`grid_sdp`)
ACTIVE_TOL = 1e-3


class FrequencyPieces:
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
        # (2.7e6 there, 57 in the LMI's solution). The economical witness of
        # :func:`drake_coop.iqc.kyp.kyp_margin` is meant against that; on large loops a robust
        # synthesis step did no worse with the large weights (``ECONOMICAL_MAX_STATES``).
        self.W = np.zeros((n + m, n + m))
        self.W[n:, n:] = np.eye(m)
        self.weights = np.array([max(1e-12, float(np.abs(Mk).max())) for Mk in self.Mk])
        self._cache = {}  # frequency set -> stack(): the dense grid is evaluated every round
        self.gains = {}  # frequency set -> the largest |(jwI - A)^-1 B| there
        self._eig = None  # A's eigendecomposition (:meth:`_modes`), computed on first use
        self.workspaces = {}  # the grid SDPs' shared part, per margin and objective (:func:`grid_sdp`)
        self.solved = {}  # subset SDPs already solved here, by their data's bytes (:func:`_subset_sdp`)

    def _modes(self):
        """``(eigenvalues, W = V^-1 B, C V, V)`` of A's eigendecomposition A = V diag(ev) V^-1, or None
        where V is ill-conditioned (cond > MODAL_COND) and the resolvents are solved directly."""
        if self._eig is None:
            ext = self.ext
            self._eig = False
            if self.n:
                ev, V = np.linalg.eig(ext.A)
                if np.all(np.isfinite(ev)) and np.linalg.cond(V) < MODAL_COND:
                    self._eig = (ev, np.linalg.solve(V, ext.B.astype(complex)), ext.C @ V, V)
        return self._eig or None

    def _resolvents(self, w) -> np.ndarray:
        """``T(w) = (jwI - A)^-1 B`` at the finite frequencies ``w``: (F, n, m)."""
        ext, n, m = self.ext, self.n, self.m
        modes = self._modes()
        if modes is not None:
            ev, W, _, V = modes
            return V @ (W[None] / (1j * w[:, None] - ev[None])[:, :, None])
        T = np.zeros((w.size, n, m), dtype=complex)
        I = np.eye(n)
        for c in range(0, w.size, _CHUNK):
            Z = 1j * w[c:c + _CHUNK, None, None] * I - ext.A
            T[c:c + _CHUNK] = np.linalg.solve(Z, np.broadcast_to(ext.B, (Z.shape[0], n, m)))
        return T

    def gain(self, omegas) -> float:
        """The largest ``|(jwI - A)^-1 B|`` over the finite ``omegas`` (kept per frequency set)."""
        omegas = np.asarray(omegas, dtype=float)
        key = omegas.tobytes()
        if key not in self.gains:
            w = omegas[np.isfinite(omegas)]
            T = self._resolvents(w) if self.n and w.size else np.zeros((0, self.n, self.m))
            self.gains[key] = float(np.max(np.linalg.norm(T, ord=2, axis=(1, 2)))) if T.size else 0.0
        return self.gains[key]

    def at(self, omegas) -> tuple[np.ndarray, list]:
        """``(Phi_0, [Phi_k, ..., I])`` stacked over ``omegas`` (inf allowed): arrays (F, m, m), the
        last one the margin's (``[T; I]^* W [T; I] = I``).

        ``H(w) = C T(w) + D`` from A's eigendecomposition where it is well conditioned,
        ``(C V) diag(1 / (jw - ev)) (V^-1 B) + D`` (n m + p n m per frequency instead of an n-square
        solve: the dense grid of every KYP analysis is evaluated this way), else by solving."""
        ext, n, m = self.ext, self.n, self.m
        omegas = np.asarray(omegas, dtype=float)
        F = omegas.size
        H = np.broadcast_to(ext.D, (F,) + ext.D.shape).astype(complex)  # T(inf) = 0
        fin = np.where(np.isfinite(omegas))[0]
        if fin.size and n:
            modes = self._modes()
            w = omegas[fin]
            if modes is not None:
                ev, W, CV, _ = modes
                H[fin] += CV @ (W[None] / (1j * w[:, None] - ev[None])[:, :, None])
            else:
                H[fin] += ext.C @ self._resolvents(w)
        # [T; I]^* M_k [T; I] with M_k = [C_k D_k]' P_k [C_k D_k] (:func:`~drake_coop.iqc.core.lmi_matrix`)
        # is H_k^* P_k H_k, H = C T + D: one product with C for all pieces, not one (n + m)-square
        # product per piece (the same numbers, a fraction of the work: n is 60-90 here, m 8-12)
        nz = ext.n_z
        Hz = H[:, H.shape[1] - nz:, :] if nz else np.zeros((F, 0, m))
        P0 = np.conj(np.swapaxes(Hz, 1, 2)) @ Hz
        P0[:, ext.n_d:, ext.n_d:] -= np.eye(ext.n_w)
        Pk = []
        for sl, at in zip(ext.rows, ext.atoms):
            Hk = H[:, sl, :]
            Pk.append(np.conj(np.swapaxes(Hk, 1, 2)) @ (at.P @ Hk))
        return P0, Pk + [np.broadcast_to(np.eye(m), (F, m, m))]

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


def embed_hermitian(H: np.ndarray) -> np.ndarray:
    """Hermitian H <= 0 as the real symmetric [[Re, -Im], [Im, Re]] <= 0."""
    return np.block([[H.real, -H.imag], [H.imag, H.real]])


def grid_sdp(pieces: FrequencyPieces, omegas, lam_lo, options, t_fixed: float | None = None,
             objective: str = "economical", hint: dict | None = None):
    """Step 1 of :func:`~drake_coop.iqc.kyp.kyp_margin`: max t, ``Phi(w_i, lambda) + t I <= 0`` on
    the grid and at w = inf, t <= 1; with ``t_fixed``, at that margin, the least weighted sum of the
    lambdas (``objective="economical"``, the economical multiplier) or the largest norm-bound weights
    (``"norm_bound"``, each over its quadratic form's largest entry, every weight capped at
    NORM_BOUND_CAP: the multipliers of :func:`drake_coop.iqc.scaled.synthesis_multipliers`). Returns
    ``(t, lambda, solve_s)``, lambda None on a solver failure.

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
        t, lam, s_s = _subset_sdp(pieces, pts[sub], S[:, sub], lam_lo, options, t_fixed, objective,
                                  pieces.workspaces if hint is None else hint.setdefault("workspaces", {}))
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


def grid_problem(pieces: FrequencyPieces, omegas, lam_lo, t_fixed: float | None = None,
                 objective: str = "economical") -> LmiProblem:
    """The SDP that :func:`grid_sdp` solves on exactly the frequencies ``omegas`` (no active set; inf
    allowed) as one :class:`~drake_coop.lmi.LmiProblem`: the shared part and every frequency's LMI, the
    data clarabel is handed there. For solving the same grid SDP with another backend, or looking at its
    blocks (``benchmarks/kyp_grid.py`` compares the backends on it)."""
    pts = np.asarray(omegas, float)
    ws = _shared_part(pieces, lam_lo, t_fixed, objective, {})
    return ws.step_problem(_frequency_lmis(ws.problem, pts, pieces.stack(pts)))


def _shared_part(pieces: FrequencyPieces, lam_lo, t_fixed, objective, cache: dict):
    """The part of the grid SDPs that no frequency changes -- the lambdas and t, their bounds and the
    objective -- as an :class:`~drake_coop.lmi.LmiWorkspace`, kept in ``cache`` (a search's hint, shared
    by its levels, or the pieces' own) per (multipliers, margin, objective, bounds; the economical
    objective's weights): its program is written and read into clarabel's form once, and every grid
    SDP appends only its frequencies' LMIs (each written, then read back, cost as much as the solve
    of the small SDPs: Table 2.4 row 1's lumped loop, 155 grid SDPs)."""
    lam_lo = np.asarray(lam_lo, float)
    key = (len(pieces.Mk), t_fixed, objective, lam_lo.tobytes(),
           None if t_fixed is None else pieces.weights.tobytes())
    if key in cache:
        return cache[key]
    K = len(pieces.Mk)  # the multipliers; the last piece of ``stack`` is the margin's
    prob = LmiProblem("kyp multipliers" if t_fixed is None else "kyp economical multipliers")
    lam = prob.full(K, 1, "lambda")  # one block: one bound row set, not K constraints to build and read
    t = prob.scalar("t")
    prob.add_linear(lam, ">=", lam_lo.reshape(K, 1), name="lambda bounds")
    inv_w = (1.0 / pieces.weights)[None, :]
    if t_fixed is None:
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    else:
        prob.add_linear(t, "==", float(t_fixed), name="t fixed")
        if objective == "economical":
            obj = inv_w @ lam
        elif objective == "norm_bound":
            prob.add_linear(lam, "<=", (NORM_BOUND_CAP / pieces.weights).reshape(K, 1), name="weight caps")
            positive = np.array([1.0 if at.requires_positive else 0.0 for at in pieces.ext.atoms])
            obj = (-inv_w * positive) @ lam
        else:
            raise OptionError(f"kyp: objective must be 'economical' or 'norm_bound', got {objective!r}")
        prob.minimize(obj)
    cache[key] = LmiWorkspace(prob)
    return cache[key]


def _frequency_lmis(prob: LmiProblem, pts, S) -> list:
    """``Phi(w_i, lambda) + t I <= 0`` at each of ``pts`` as LmiConstraints of ``prob`` (variables:
    the K lambdas, then t), normalized ``G = -Phi - t I >= 0``: real blocks at w = 0 and inf, the
    real embeddings (:func:`embed_hermitian`) elsewhere. ``S``: the pieces there, (K + 2, F, m, m)."""
    out = []
    real = ~np.isfinite(pts) | (pts == 0.0)
    E = np.concatenate([np.concatenate([S.real, -S.imag], axis=3), np.concatenate([S.imag, S.real], axis=3)],
                       axis=2)
    for i in range(pts.size):
        mats = S[:, i].real if real[i] else E[:, i]
        n = mats.shape[1]
        # exactly symmetric (``stack`` keeps Hermitian parts): no check, no symmetrization
        G = AffineMatrix(-mats[0], sp.csr_matrix(-mats[1:].reshape(len(mats) - 1, n * n).T), prob)
        out.append(LmiConstraint(f"w={pts[i]:.4g}", G, 0.0, "<="))
    return out


def _subset_sdp(pieces: FrequencyPieces, pts, S, lam_lo, options, t_fixed, objective, cache: dict | None = None):
    """The SDP of :func:`grid_sdp` on the frequencies ``pts`` (their pieces ``S``).

    An SDP whose data are bit for bit those of one already solved on these pieces is not solved again:
    its result is the earlier one (clarabel is deterministic on one thread, so the numbers are those a
    second solve would give). The rounds of one analysis repeat such SDPs: each round starts again from
    the frequencies binding at the last one (Table 2.4 row 1's lumped analyses: 22 of 155 grid SDPs, 12 of
    them the first SDP of an economical witness' round, the same frequencies and the same margin)."""
    key = hashlib.sha1(b"".join([np.asarray(pts, float).tobytes(), np.ascontiguousarray(S).tobytes(),
                                  np.asarray(lam_lo, float).tobytes(),
                                  repr((t_fixed, objective, options)).encode()])).digest()
    if key in pieces.solved:
        t, lam = pieces.solved[key]
        return t, (None if lam is None else lam.copy()), 0.0
    out = _solve_subset(pieces, pts, S, lam_lo, options, t_fixed, objective, cache)
    pieces.solved[key] = (out[0], None if out[1] is None else out[1].copy())
    return out


def _solve_subset(pieces, pts, S, lam_lo, options, t_fixed, objective, cache):
    ws = _shared_part(pieces, lam_lo, t_fixed, objective, pieces.workspaces if cache is None else cache)
    try:
        # without iterative refinement: half of clarabel's time on these SDPs of dense blocks, and their
        # lambdas are re-checked on the dense grid, by the Hamiltonian and by the certificate's eigenvalues
        # (Table 2.4 row 1's lumped K_nom loop: 0.125859 in 26 SDPs, with refinement 0.125858 in 26)
        res = ws.solve(_frequency_lmis(ws.problem, pts, S), replace(options or SolveOptions(), refine=False))
    except InfeasibleError:
        return math.nan, None, 0.0
    return float(res.values["t"]), np.asarray(res.values["lambda"], float).ravel(), res.solve_s
