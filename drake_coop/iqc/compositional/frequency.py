r"""``local="kyp"``: the local LMIs of the central certificate in the frequency domain.

Agent ``i``'s local LMI (:mod:`~drake_coop.iqc.compositional.local`) is

.. math:: [[A'X + XA, XB], [B'X, 0]] + M_i(\lambda_i, Q_i, g_2) < 0,

with ``M_i`` affine in the multiplier weights, the supply matrix and the level (the LMI at
``X = 0``). Its extended system is Hurwitz, so by the strict KYP lemma the LMI has a solution
``X`` (of any sign) iff the Popov function

.. math:: \Phi_i(\omega) = [T_i(j\omega); I]^* M_i [T_i(j\omega); I] < 0
          \quad \text{for all } \omega \in [0, \infty], \qquad T_i = (j\omega I - A)^{-1} B,

and ``Phi_i`` is linear in ``(lambda_i, Q_i, g2)``. The storage's ``n(n+1)/2`` entries leave the
SDP: each agent contributes small Hermitian LMIs (its input size, ``d; zeta; w1``) at a few
frequencies, the coupling LMI is unchanged. The F-16 agents of Table 2.4 have 24 states and 5
inputs: 300 storage entries and a 29-square LMI per agent against 10-square real blocks.

The steps, per probed level (:mod:`drake_coop.iqc.kyp` does the same for one lumped system):

1. *Grid SDP.* ``Phi_i(w) + mu_i I <= 0`` on each agent's grid (and at ``w = inf``), the clique
   LMIs of the coupling: a relaxation (a level it refuses, every LMI refuses).
2. *Exact check, per agent.* ``Phi_i + tau_i I < 0`` (``tau_i = mu_i / 2``) at every frequency:
   first the peaks of the largest eigenvalue on a dense grid, then the imaginary eigenvalues of the
   Hamiltonian of the Popov function. Violated frequencies join that agent's grid; repeat 1-2.
3. *Storage, per agent.* The stabilizing solution of the Riccati equation of
   ``M_i + diag(e1 I, tau_i / 2 I)`` (Willems 1971), at which the local LMI holds with margin.

What is returned is a :class:`~drake_coop.iqc.compositional.certificate.CompositionalCertificate`
re-verified by eigenvalues like every other: the frequency domain only finds it. The KYP storage
has no sign, so this path serves agents whose storage may be indefinite (a norm bound among their
multipliers, and a nominal interconnection whose stability is checked); the others keep the LMI.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from drake_coop.errors import InfeasibleError
from drake_coop.iqc.compositional.certificate import CompositionalCertificate
from drake_coop.iqc.compositional.coupling import clique_expressions, clique_values
from drake_coop.iqc.compositional.local import local_matrix, strict_margin
from drake_coop.iqc.kyp import frequency_grid
from drake_coop.lmi import AffineMatrix, LmiProblem, SolveOptions, SolveStatus

__all__ = ["AgentPopov", "kyp_level", "FDI_MARGIN", "FDI_ROUNDS"]

#: the grid LMIs hold with this margin times the local LMI's scale (``Phi_i + mu_i I <= 0``)
FDI_MARGIN = 1e-6
#: rounds of steps 1-2 before a level is given up
FDI_ROUNDS = 12
#: the starting grid's log-spaced points (:func:`~drake_coop.iqc.kyp.frequency_grid`; the checks
#: add the frequencies where the inequality binds). Measured on 10 F-16 agents at one level: 4
#: points, 4 grid SDPs of ~70-90 blocks, 4.4 s; 12 points, 3 SDPs of ~150-165 blocks, 7.4 s
GRID_POINTS = 4
#: clarabel's iterative refinement on the grid SDPs (:class:`~drake_coop.lmi.SolveOptions`). Kept on,
#: unlike the lumped grid SDPs: at one level of 10 F-16 agents, off took 6 grid SDPs and 2.5 s of
#: solve (the less accurate points called for more rounds), on 4 SDPs and 1.9 s
REFINE = True
#: the clique LMIs' strictness (as the LMI path's)
COUPLING_MARGIN = 1e-7
#: clarabel's iteration limit on a grid SDP. Measured on 20 Table 2.4 F-16 agents on a path
#: (scaled set, one search): solved grid SDPs took 14-32 iterations; the failures at refused
#: levels 18-44, one 300 (the default limit, 12 s: a quarter of the search's solver time)
GRID_MAX_ITER = 80


def _embed(H: np.ndarray) -> np.ndarray:
    """Hermitian ``H <= 0`` as the real ``[[Re, -Im], [Im, Re]] <= 0`` (last two axes)."""
    return np.concatenate([np.concatenate([H.real, -H.imag], axis=-1),
                           np.concatenate([H.imag, H.real], axis=-1)], axis=-2)


class AgentPopov:
    """One agent's Popov functions: the pieces of ``Phi_i`` at frequencies, the exact check and
    the storage (module docstring). ``lmi``: the agent's :class:`~.local.LocalLmi`."""

    def __init__(self, lmi):
        self.lmi = lmi
        self.n, self.m = lmi.A.shape[0], lmi.B.shape[1]
        self.grid = frequency_grid(lmi.A, GRID_POINTS) if self.n else np.array([0.0])
        self.dense = frequency_grid(lmi.A, 40, dense=True) if self.n else np.array([0.0])
        self.mu = FDI_MARGIN * lmi.scale
        self._gain = None
        self._known = {}      # frequency -> [T(w); I]: the grid grows by a few points per round

    def responses(self, omegas) -> np.ndarray:
        """``[T(w); I]`` stacked over ``omegas`` (inf allowed): array (F, n + m, m)."""
        n, m = self.n, self.m
        omegas = np.asarray(omegas, float)
        new = [w for w in np.unique(omegas) if w not in self._known]
        if new:
            w = np.asarray(new)
            G = np.zeros((w.size, n + m, m), complex)
            G[:, n:, :] = np.eye(m)
            fin = np.where(np.isfinite(w))[0]
            if n and fin.size:
                Z = 1j * w[fin, None, None] * np.eye(n) - self.lmi.A
                G[fin, :n, :] = np.linalg.solve(Z, np.broadcast_to(self.lmi.B, (fin.size, n, m)))
            self._known.update(zip(w.tolist(), G))
        return np.stack([self._known[float(w)] for w in omegas]) if omegas.size else np.zeros((0, n + m, m), complex)

    def form(self, lam, Q, g2) -> np.ndarray:
        """``M_i`` at numbers: the local LMI matrix at ``X = 0``."""
        return local_matrix(self.lmi, np.zeros((self.n, self.n)), lam, Q, g2)

    def popov(self, omegas, M, tau: float = 0.0) -> np.ndarray:
        """``Phi(w) + tau I`` of the form ``M`` at ``omegas`` (Hermitian, (F, m, m))."""
        G = self.responses(omegas)
        P = np.conj(np.swapaxes(G, 1, 2)) @ (M @ G)
        return 0.5 * (P + np.conj(np.swapaxes(P, 1, 2))) + tau * np.eye(self.m)

    def gain(self) -> float:
        """The largest ``|(jwI - A)^{-1} B|`` on the dense grid (for the storage's margin)."""
        if self._gain is None:
            G = self.responses(self.dense)[:, :self.n, :]
            self._gain = float(np.max(np.linalg.norm(G, ord=2, axis=(1, 2)))) if self.n else 0.0
        return self._gain

    def violations(self, M, tau: float) -> np.ndarray:
        """Frequencies where ``Phi + tau I < 0`` fails: the violated peaks on the dense grid, else
        the Hamiltonian's imaginary eigenvalues with the midpoints between them. Empty: it holds at
        every frequency (``w = inf`` is on every grid SDP)."""
        top = np.linalg.eigvalsh(self.popov(self.dense, M, tau))[:, -1]
        up = np.concatenate([[True], top[1:] >= top[:-1]]) & np.concatenate([top[:-1] >= top[1:], [True]])
        peaks = self.dense[up & (top >= 0)]
        if peaks.size or not self.n:
            return peaks
        n = self.n
        Mt = M.copy()
        Mt[n:, n:] += tau * np.eye(self.m)
        Qx, S, R = Mt[:n, :n], Mt[:n, n:], Mt[n:, n:]
        try:
            Ri = np.linalg.inv(R)
        except np.linalg.LinAlgError:
            return np.array([np.inf])
        A, B = self.lmi.A, self.lmi.B
        Ac = A - B @ Ri @ S.T
        ham = np.block([[Ac, -B @ Ri @ B.T], [-(Qx - S @ Ri @ S.T), -Ac.T]])
        ev = np.linalg.eigvals(ham)
        tol = 1e-7 * max(1.0, float(np.abs(ev).max()))
        w = np.unique(np.round(np.abs(ev.imag[np.abs(ev.real) <= tol]), 12))
        if w.size:   # a near-imaginary pair of a satisfied inequality would loop: keep the real crossings
            w = w[np.linalg.eigvalsh(self.popov(w, M, tau))[:, -1] > -1e-9 * max(1.0, tau)]
        if w.size == 0:
            return w
        w = np.sort(w)
        return np.concatenate([w, np.sqrt(w[:-1] * w[1:]), 0.5 * w[:1], 2.0 * w[-1:]])

    def storage(self, M, tau: float, lam, Q, g2):
        """Step 3: a storage at which the local LMI is strictly negative by the certificate's own
        test, or None."""
        n, m = self.n, self.m
        if not n:
            return np.zeros((0, 0)) if strict_margin(M) > 0 else None
        Qx, S, R = M[:n, :n], M[:n, n:], M[n:, n:]
        for e1 in (0.25 * tau / (1.0 + self.gain() ** 2), 0.025 * tau / (1.0 + self.gain() ** 2)):
            try:
                X = sla.solve_continuous_are(self.lmi.A, self.lmi.B, Qx + e1 * np.eye(n), R + 0.5 * tau * np.eye(m),
                                             s=S)
            except (np.linalg.LinAlgError, ValueError):
                continue
            X = 0.5 * (X + X.T)
            if np.all(np.isfinite(X)) and strict_margin(local_matrix(self.lmi, X, lam, Q, g2)) > 0:
                return X
        return None

    def constraints(self, prob, lam_idx, q_idx, g2_idx, omegas, g2: float = 1.0, Q=None):
        """The grid LMIs ``Phi_i(w) + mu I <= 0`` at ``omegas`` and ``w = inf``, added to ``prob``:
        ``lam_idx``, ``q_idx`` (upper-triangle order), ``g2_idx`` (None: the level is the number
        ``g2``) the variables' indices; ``Q``: a fixed supply matrix instead of variables."""
        lmi = self.lmi
        pts = np.concatenate([np.asarray(omegas, float), [np.inf]])
        G = self.responses(pts)
        GH = np.conj(np.swapaxes(G, 1, 2))
        H = lmi.L @ G                                       # (F, n_s, m): the supply signals
        iu, ju = np.triu_indices(lmi.L.shape[0])
        # basis forms, each (F, m, m): lambdas, -Ew (level), -(h_a^* h_b + h_b^* h_a) (supply entries)
        pieces = [GH @ (F @ G) for F in lmi.forms]
        cols = list(lam_idx)
        if g2_idx is not None:
            pieces.append(-(GH @ (lmi.Ew @ G)))
            cols.append(g2_idx)
        const = GH @ (lmi.Z1 @ G)
        if Q is None:
            for a, b in zip(iu, ju):
                P = np.conj(H[:, a, :])[:, :, None] * H[:, b, None, :]
                pieces.append(-(P + np.conj(np.swapaxes(P, 1, 2))) if a != b else -P)
            cols.extend(int(c) for c in q_idx)
        else:
            const = const - np.conj(np.swapaxes(H, 1, 2)) @ (np.asarray(Q, float) @ H)
        if g2_idx is None:
            const = const - float(g2) * (GH @ (lmi.Ew @ G))
        cols = np.asarray(cols, int)
        S = np.stack([const] + pieces)                       # (1 + K, F, m, m)
        S = 0.5 * (S + np.conj(np.swapaxes(S, 2, 3)))        # Hermitian exactly: its embedding is symmetric
        real = ~np.isfinite(pts) | (pts == 0.0)
        E = _embed(S)                                        # (1 + K, F, 2m, 2m)
        N = prob.num_vars
        for f in range(pts.size):
            blk = S[:, f].real if real[f] else E[:, f]
            k = blk.shape[1]
            D = blk[1:].reshape(len(pieces), k * k).T
            rr, jj = np.nonzero(D)
            coef = sp.csr_matrix((D[rr, jj], (rr, cols[jj])), shape=(k * k, N))
            prob.add_lmi(AffineMatrix(blk[0], coef, prob), "<=", margin=self.mu, name=f"agent {lmi.index} w={pts[f]:.4g}",
                         symmetric=True)


def _grid_problem(pops, st, g2, margin_boost, supplies=None):
    prob = LmiProblem("compositional certificate (frequency domain)")
    g = prob.scalar("gamma2") if g2 is None else None
    Qs = []
    for p in pops:
        d = p.lmi
        if supplies is None:
            Qs.append(prob.symmetric(d.L.shape[0], f"Q{d.index}"))
        lam = prob.full(len(d.forms), 1, f"lambda{d.index}") if d.forms else None
        if lam is not None:
            prob.add_linear(lam, ">=", np.asarray(d.floors, float).reshape(-1, 1), name=f"lambda{d.index} floors")
    if supplies is None:
        for c, T in enumerate(clique_expressions(prob, st, Qs)):
            prob.add_lmi(T, "<=", margin=margin_boost * COUPLING_MARGIN, name=f"clique {c}")
    for k, p in enumerate(pops):
        d = p.lmi
        lam_idx = prob.variables[f"lambda{d.index}"].indices if d.forms else []
        p.constraints(prob, lam_idx, prob.variables[f"Q{d.index}"].indices if supplies is None else [],
                      None if g is None else int(prob.variables["gamma2"].indices[0]), p.grid,
                      1.0 if g2 is None else float(g2), None if supplies is None else supplies[0][k])
    if g is not None:
        prob.minimize(g)
    return prob


def kyp_level(datas, st, nominal, g2, options, *, backoff: float = 1e-6, stats: dict | None = None,
              grids: list | None = None, supplies=None):
    """Steps 1-3 at a level: ``g2`` = 1 (the scaled set at the level ``datas`` were built for;
    ``gamma = datas[0].gamma_scale``) or None (the fixed set: the least ``gamma^2`` is sought,
    backed off by ``backoff``). Returns ``(answer, certificate)``: answer 1 with a verified
    certificate, -1 when the grid SDP is infeasible (the level is refused by every LMI), NaN when
    the search failed (a solver failure, or no verified storage in ``FDI_ROUNDS`` rounds).
    ``grids``: each agent's starting grid, updated in place with the final one (a search over
    levels passes it on). ``supplies``: ``(Q_i list, clique matrices)`` fixed (the certificate of
    2.3.2 and the certification of an ADMM iterate): only the multipliers are sought, agent by
    agent in one SDP."""
    stats = {} if stats is None else stats
    pops = [AgentPopov(d.lmi) for d in datas]
    if grids is not None:
        for p, gr in zip(pops, grids):
            if gr is not None:
                p.grid = np.unique(np.concatenate([p.grid, gr]))
    try:
        for _ in range(FDI_ROUNDS):
            t0 = time.perf_counter()
            prob = _grid_problem(pops, st, g2, 1.0, supplies)
            stats["grid_build_s"] = stats.get("grid_build_s", 0.0) + time.perf_counter() - t0
            try:
                opts = options or SolveOptions()
                # a point the solver did not finish with still serves if it verifies the grid LMIs
                # (steps 2-3 check it anyway); a failure is a refusal to the level searches: at
                # the levels it happens at (weakly infeasible ones: the multipliers would have to
                # grow without bound) clarabel ends in NumericalError, not in an infeasibility
                # certificate, and a retry there fails again (20 F-16 agents: 5 of 5 retries)
                res = prob.solve(replace(opts, refine=REFINE, accept_verified=True,
                                         max_iter=min(opts.max_iter, GRID_MAX_ITER)))
            except InfeasibleError as exc:
                if exc.result is not None:
                    stats["solve_s"] = stats.get("solve_s", 0.0) + exc.result.solve_s
                return (-1.0 if exc.status is SolveStatus.INFEASIBLE else math.nan), None
            stats["build_s"] = stats.get("build_s", 0.0) + res.build_s
            stats["solve_s"] = stats.get("solve_s", 0.0) + res.solve_s
            stats["solver_iterations"] = stats.get("solver_iterations", 0) + res.iterations
            stats["grid_sdps"] = stats.get("grid_sdps", 0) + 1
            stats.update(backend=res.backend, variables=prob.num_vars, lmis=len(prob.lmis))
            if g2 is None:
                g2v = max(float(res.values["gamma2"]), 0.0)
                gamma = math.sqrt(g2v) * (1 + backoff) if g2v > 0 else backoff
                level = gamma**2
            else:
                gamma, level = float(datas[0].gamma_scale), float(g2)
            lams, Qs = [], []
            for k, p in enumerate(pops):
                d = p.lmi
                lam = np.maximum(np.ravel(res.values[f"lambda{d.index}"]), d.floors) if d.forms else np.zeros(0)
                Q = res.values[f"Q{d.index}"] if supplies is None else np.asarray(supplies[0][k], float)
                lams.append(lam)
                Qs.append(0.5 * (Q + Q.T))
            t0 = time.perf_counter()
            forms = [p.form(lam, Q, level) for p, lam, Q in zip(pops, lams, Qs)]
            grew = False
            for p, M in zip(pops, forms):
                w = p.violations(M, 0.5 * p.mu)
                if w.size:
                    p.grid = np.unique(np.concatenate([p.grid, w[np.isfinite(w)]]))
                    grew = True
            stats["check_s"] = stats.get("check_s", 0.0) + time.perf_counter() - t0
            if grew:
                continue
            t0 = time.perf_counter()
            Xs = [p.storage(M, 0.5 * p.mu, lam, Q, level) for p, M, lam, Q in zip(pops, forms, lams, Qs)]
            stats["storage_s"] = stats.get("storage_s", 0.0) + time.perf_counter() - t0
            if any(X is None for X in Xs):
                return math.nan, None
            if supplies is None:
                split = np.ravel(res.values["split"]) if "split" in res.values else np.zeros(0)
                Ts = clique_values(st, Qs, split)
            else:
                Ts = list(supplies[1])
            cert = CompositionalCertificate(datas, Xs, lams, Qs, Ts, st, gamma, level, nominal)
            t0 = time.perf_counter()
            ok = cert.verify()
            stats["verify_s"] = stats.get("verify_s", 0.0) + time.perf_counter() - t0
            return (1.0, cert) if ok else (math.nan, None)
        return math.nan, None
    finally:
        if grids is not None:
            grids[:] = [p.grid for p in pops]
