"""Lumped nominal edge-weight synthesis by sequential LMIs (Algorithm 1, 3.2.1).

The lumped system H = F_L(S, A(theta) kron I) (3.7)-(3.8) has ``||H||_inf < gamma`` iff some X
satisfies the bounded real lemma (3.9); written in its three-block Schur form

    [[X Acl + Acl' X, X B1cl, C1cl'], [B1cl' X, -gamma I, D1cl'], [C1cl, D1cl, -gamma I]] < 0

with ``Acl = A + B Abb C``, ``B1cl = B1 + B Abb F1``, ``C1cl = C1 + E1 Abb C``,
``D1cl = D1 + E1 Abb F1`` and ``Abb = A(theta) kron I``, the only bilinear terms are
``X B Abb [C, F1]``: the BMI ``Xb'Yb + Yb'Xb + Z < 0`` with ``Xb = [B'X, 0, 0]``,
``Yb = [Abb C, Abb F1, 0]`` (3.10), handled by :func:`drake_coop.lmi.sequential_lmi`. The
topology is fixed by the parametric adjacency: entries outside it stay zero; every entry of
A(theta) is kept >= 0 and theta within its bounds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import CertificateError, DimensionError, StabilityError
from drake_coop.graphs.parametric import ParametricAdjacency
from drake_coop.linear.norms import hinf_norm
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import (AffineMatrix, Bmi, Formulation, SolveOptions, bmat, he, hinf_bound, sequential_lmi,
                            solve_fixed, sym_bmat)

__all__ = ["EdgeSynthesis", "synthesize_nominal", "lumped_blocks", "LumpedBlocks", "require_stable", "certify_gamma",
           "bounded_real_schur", "add_weight_constraints"]


@dataclass(frozen=True)
class LumpedBlocks:
    """The stacked system (3.7): dx = A x + B1 w1 + B w ; z1 = C1 x + D1 w1 + E1 w ; z = C x + F1 w1."""

    A: np.ndarray
    B1: np.ndarray
    B: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    E1: np.ndarray
    C: np.ndarray
    F1: np.ndarray
    n_z: int
    n_agents: int


def lumped_blocks(coop, performance=("w1", "z1"), spatial=("w", "z")) -> LumpedBlocks:
    """Blocks of the stacked system of a CooperativeSystem (agents' groups by name)."""
    S: StateSpace = coop.stacked()
    w1, z1 = performance
    w, z = spatial
    iw1, iw = S.input_index(w1), S.input_index(w)
    oz1, oz = S.output_index(z1), S.output_index(z)
    Dzw = S.D[np.ix_(oz, iw)]
    if np.any(Dzw):
        raise DimensionError("edge synthesis: the agents have a direct feedthrough from the spatial input "
                             f"{w!r} to the spatial output {z!r}; (3.7) needs it zero")
    return LumpedBlocks(S.A, S.B[:, iw1], S.B[:, iw], S.C[oz1], S.D[np.ix_(oz1, iw1)], S.D[np.ix_(oz1, iw)],
                        S.C[oz], S.D[np.ix_(oz, iw1)], coop.n_z, coop.n_agents)


@dataclass
class EdgeSynthesis:
    """Result of an edge-weight synthesis: the parameters, adjacency, certified gamma, iterates.

    ``gamma``, ``gamma_initial``: certified (backed off by ``backoff`` and strictly re-verified);
    ``gamma_solver``: the sequence's final objective; ``iterations[k]["gamma"]``: subproblem
    objectives; ``true_norm*``: Hamiltonian H-inf norms (NaN when not computed)."""

    theta: np.ndarray
    adjacency: np.ndarray
    gamma: float
    gamma_initial: float
    theta_initial: np.ndarray
    iterations: list  # [{"theta": [...], "gamma": g, "bmi_max_eig": e}, ...] (index 0: start)
    true_norm: float
    true_norm_initial: float
    time_s: float
    solve_s: float
    build_s: float
    converged: bool
    backend: str
    X: np.ndarray = field(repr=False, default=None)
    stopped: str = ""
    gamma_solver: float = math.nan
    backoff: float = 0.0

    def to_dict(self) -> dict:
        return {"theta_initial": self.theta_initial.tolist(), "theta_final": self.theta.tolist(),
                "adjacency_final": self.adjacency.tolist(), "gamma_initial": self.gamma_initial,
                "gamma_final": self.gamma, "true_norm_initial": self.true_norm_initial,
                "true_norm_final": self.true_norm, "iterations": self.iterations, "time_s": self.time_s,
                "solve_s": self.solve_s, "build_s": self.build_s, "converged": self.converged,
                "backend": self.backend, "stopped": self.stopped, "gamma_solver": self.gamma_solver,
                "backoff": self.backoff}


def _kron_terms(param: ParametricAdjacency, n_z: int):
    I = np.eye(n_z)
    return np.kron(param.A0, I), [np.kron(Ak, I) for Ak in param.terms]


def _adjacency_expr(prob, theta, K0, Ks):
    A = AffineMatrix(K0, None, prob)
    for k, Kk in enumerate(Ks):
        A = A + theta[k:k + 1, :].kron(Kk)
    return A


def add_weight_constraints(prob, param: ParametricAdjacency, theta, row_sums=None):
    """Entries of ``A(theta)`` in the topology stay >= 0 (weights of a graph), theta in its box, and,
    with ``row_sums``, every row with an edge keeps its sum (a row-sum-preserving synthesis for any
    parametrization; :meth:`ParametricAdjacency.from_edges` with ``keep_row_sums`` keeps them by
    construction)."""
    lo, hi = np.asarray(param.lower, float), np.asarray(param.upper, float)
    for k in range(param.n_params):
        if np.isfinite(lo[k]):
            prob.add_linear(theta[k:k + 1, :], ">=", float(lo[k]), name=f"theta{k} lower")
        if np.isfinite(hi[k]):
            prob.add_linear(theta[k:k + 1, :], "<=", float(hi[k]), name=f"theta{k} upper")
    Aexpr = AffineMatrix(param.A0, None, prob)
    for k, Ak in enumerate(param.terms):
        Aexpr = Aexpr + theta[k:k + 1, :].kron(Ak)
    mask = param.topology()
    flat = np.flatnonzero(mask.ravel())
    if flat.size:
        entries = AffineMatrix(Aexpr.const.ravel()[flat].reshape(-1, 1), Aexpr.coef[flat], prob)
        prob.add_linear(entries, ">=", 0.0, name="weights >= 0")
    if row_sums is not None:
        keep = np.flatnonzero(mask.any(axis=1))
        if keep.size:
            S = Aexpr @ np.ones((param.n, 1))
            prob.add_linear(AffineMatrix(S.const[keep], S.coef[keep], prob), "==",
                            np.asarray(row_sums, float)[keep].reshape(-1, 1), name="row sums")


def make_formulation(blocks: LumpedBlocks, param: ParametricAdjacency, margin: float = 1e-8, row_sums=None):
    """The ``formulate(prob)`` callable of the nominal problem (variables X, theta, gamma)."""
    K0, Ks = _kron_terms(param, blocks.n_z)
    b = blocks
    n, m1, p1, nw = b.A.shape[0], b.B1.shape[1], b.C1.shape[0], b.B.shape[1]

    def formulate(prob):
        X = prob.symmetric(n, "X")
        theta = prob.full(param.n_params, 1, "theta")
        g = prob.scalar("gamma")
        Abb = _adjacency_expr(prob, theta, K0, Ks)
        Xb = bmat([[b.B.T @ X, np.zeros((nw, m1)), np.zeros((nw, p1))]])
        Yb = bmat([[Abb @ b.C, Abb @ b.F1, np.zeros((nw, p1))]])
        C1cl = b.C1 + b.E1 @ Abb @ b.C
        D1cl = b.D1 + b.E1 @ Abb @ b.F1
        Z = sym_bmat([[he(X @ b.A), X @ b.B1, C1cl.T],
                      [None, -g * np.eye(m1), D1cl.T],
                      [None, None, -g * np.eye(p1)]])
        add_weight_constraints(prob, param, theta, row_sums)
        return Formulation(g, [Bmi(Xb, Yb, Z, "bounded real", margin)], proximal=("theta",))

    return formulate


def require_stable(H: StateSpace, what: str, where: str) -> None:
    """Refuse a start whose lumped system is unstable *or marginally stable*: a pole within
    ``1e-8 max(1, ||A||)`` of the imaginary axis (e.g. the consensus mode of a directed cycle with unit
    weights, at about -1e-16) has no finite certified H-inf level, and the LMIs would only fail late
    with a solver error."""
    if H.n_states == 0:
        return
    p = H.poles()
    tol = 1e-8 * max(1.0, float(np.linalg.norm(H.A, 1)))
    worst = float(np.max(p.real))
    if worst >= -tol:
        kind = "not stable" if worst > tol else "marginally stable"
        raise StabilityError(f"{what}: the lumped system at {where} is {kind} (max Re pole {worst:.3g}, "
                             f"within {tol:.1e} of the imaginary axis or right of it); start from a "
                             "stabilizing adjacency")


def _strictly_negative(M: np.ndarray) -> bool:
    """``max eig(M) < -n eps ||M||``: negative definite with a margin relative to the matrix's scale
    (local acceptance rule; issue 18 item 6 moves it to a shared helper in drake_coop.lmi)."""
    M = 0.5 * (M + M.T)
    n = M.shape[0]
    return bool(np.linalg.eigvalsh(M)[-1] < -n * np.finfo(float).eps * max(np.linalg.norm(M, 2), 1e-300))


def bounded_real_schur(blocks: LumpedBlocks, A, X, gamma: float) -> np.ndarray:
    """The three-block bounded-real matrix of the module docstring at numeric (A, X, gamma)."""
    b = blocks
    Abb = np.kron(np.asarray(A, float), np.eye(b.n_z))
    Acl, B1cl = b.A + b.B @ Abb @ b.C, b.B1 + b.B @ Abb @ b.F1
    C1cl, D1cl = b.C1 + b.E1 @ Abb @ b.C, b.D1 + b.E1 @ Abb @ b.F1
    m1, p1 = b.B1.shape[1], b.C1.shape[0]
    return np.block([[X @ Acl + Acl.T @ X, X @ B1cl, C1cl.T],
                     [B1cl.T @ X, -gamma * np.eye(m1), D1cl.T],
                     [C1cl, D1cl, -gamma * np.eye(p1)]])


def certify_gamma(blocks: LumpedBlocks, A, X, gamma_solver: float, backoff: float = 1e-6) -> tuple:
    """``(gamma, backoff)``: the solver's level backed off until ``(X, gamma)`` satisfies the
    bounded-real LMI strictly (and X > 0), as :func:`drake_coop.lmi.hinf_bound` does; raises
    CertificateError when no back-off up to 1e-1 verifies."""
    X = 0.5 * (np.asarray(X, float) + np.asarray(X, float).T)
    bo = backoff
    for _ in range(6):
        g = max(float(gamma_solver), 1e-12) * (1.0 + bo)
        if _strictly_negative(bounded_real_schur(blocks, A, X, g)) and _strictly_negative(-X):
            return g, bo
        bo *= 10.0
    raise CertificateError(f"edge synthesis: the solver's X does not certify any gamma up to {g:.6g}")


def synthesize_nominal(coop, param: ParametricAdjacency, theta0, *, performance=("w1", "z1"),
                       spatial=("w", "z"), options: SolveOptions | None = None, max_iter: int = 100,
                       tol: float = 1e-5, proximal: float = 1e-3, margin: float = 1e-8,
                       keep_row_sums: bool = False, true_norms: bool = True, on_iterate=None) -> EdgeSynthesis:
    """Algorithm 1: from ``theta0`` (a stabilizing adjacency), minimize the certified H-inf norm
    of the lumped system over the parametric adjacency by sequential LMIs.

    Parameters
    ----------
    coop : CooperativeSystem
        Agents and (any) adjacency; the adjacency is replaced by ``param.at(theta)``.
    param : ParametricAdjacency
        ``A(theta) = A0 + sum theta_k A_k`` with bounds; fixes the topology (e.g.
        :meth:`ParametricAdjacency.from_edges`).
    theta0 : array_like
        Start; the lumped system at ``param.at(theta0)`` must be stable (a marginally stable start,
        a pole within 1e-8 of the axis, raises StabilityError).
    keep_row_sums : bool
        Every row of ``A(theta)`` keeps its sum at ``theta0`` (linear equalities; any parametrization).
    true_norms : bool
        Compute the true lumped norms (Hamiltonian method) at the start and the end (NaN otherwise).

    Returns
    -------
    EdgeSynthesis
        ``gamma`` / ``gamma_initial``: *certified* (the solver's level backed off until the LMI holds
        strictly at the iterate's X, :func:`certify_gamma`); ``gamma_solver``: the sequence's objective;
        ``iterations[k]["gamma"]``: each subproblem's objective (not re-verified).
    """
    t0 = time.perf_counter()
    theta0 = np.atleast_1d(np.asarray(theta0, dtype=float))
    A_init = param.at(theta0)
    H0 = coop.with_adjacency(A_init).lumped()
    require_stable(H0, "synthesize_nominal", f"theta0 = {theta0.tolist()}")
    blocks = lumped_blocks(coop, performance, spatial)
    row_sums = A_init.sum(axis=1) if keep_row_sums else None
    formulate = make_formulation(blocks, param, margin, row_sums)
    start, res0 = solve_fixed(formulate, {"theta": theta0.reshape(-1, 1)}, options, margin=margin)
    seq = sequential_lmi(formulate, start, options=options, max_iter=max_iter, tol=tol, proximal=proximal,
                         on_iterate=on_iterate)
    fin = seq.final
    theta = np.clip(np.asarray(fin.values["theta"]).ravel(), param.lower, param.upper)
    A_fin = param.at(theta)
    gamma0, _ = certify_gamma(blocks, A_init, np.asarray(seq.iterates[0].values["X"]), seq.iterates[0].objective)
    try:
        gamma, backoff = certify_gamma(blocks, A_fin, np.asarray(fin.values["X"]), fin.objective)
    except CertificateError:  # the clipped theta moved the point: certify the final adjacency afresh
        cert = hinf_bound(coop.with_adjacency(A_fin).lumped(), performance[1], performance[0], options=options)
        gamma, backoff = cert.gamma, cert.backoff
    iters = [{"theta": np.asarray(it.values["theta"]).ravel().tolist(), "gamma": it.objective,
              "bmi_max_eig": it.bmi_max_eig} for it in seq.iterates]
    true = true0 = math.nan
    if true_norms:
        H = coop.with_adjacency(A_fin).lumped()
        true = hinf_norm(H[performance[1], performance[0]])
        true0 = hinf_norm(H0[performance[1], performance[0]])
    solve_s = res0.solve_s + sum(it.solve_s for it in seq.iterates)
    build_s = res0.build_s + sum(it.build_s for it in seq.iterates)
    return EdgeSynthesis(theta, A_fin, gamma, gamma0, theta0, iters, true, true0,
                         time.perf_counter() - t0, solve_s, build_s, seq.converged, seq.backend,
                         np.asarray(fin.values["X"]), seq.stopped, gamma_solver=fin.objective, backoff=backoff)
