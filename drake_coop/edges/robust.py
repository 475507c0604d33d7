"""Lumped robust edge-weight synthesis with IQCs (Algorithm 2, 3.2.2).

The agents carry an uncertainty channel ``d -> v`` (3.33); stacked, coupled by
``A(theta) kron I`` and extended with the multipliers' filters they give the system H_{E,K}
(3.35)-(3.37), whose matrices are affine in theta (the spatial channel has no direct
feedthrough). With the multiplier weights fixed, the robust-performance LMI (3.42)

    he([X 0]' [A_e B_e]) + sum_k lambda_k [C_k D_k]' P_k [C_k D_k] + [C_z D_z]'[C_z D_z]
        - diag(0, gamma^2 I) < 0

is a BMI in (X, theta): the bilinear part ``X (A_e, B_e)`` and the quadratic terms in theta,
split into their psd-convex and psd-concave parts (``split_quadratic``; the dissertation's
(3.44)-(3.53)). Algorithm 2: (1) at theta0 with lambda = [1, 0, ...] solve the LMI;
(2) sequential LMIs over (X, theta, gamma^2) with lambda fixed; (3) at the final adjacency,
optimize the lambdas (``robust_performance``). With lambda held at its first value the
sequence creeps (measured on chapter 3: 100 iterations, gamma 2.78 -> 1.64); alternating (2) and
(3) (``rounds``, each a few sLMI steps) converges (8 rounds: 1.352), every step non-increasing.
``rounds=1, max_iter=100, lambdas0=[1, 0, ...]`` is the dissertation's single pass.

The extended system is built numerically by :func:`drake_coop.iqc.extended_system` at
``theta = 0`` and at each unit vector, and the affine dependence recovered exactly from the
differences (checked at a further point), so the model code is the analysis code.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.graphs.parametric import ParametricAdjacency
from drake_coop.iqc.analysis import extended_system, robust_performance
from drake_coop.iqc.uncertainty import Uncertainty
from drake_coop.linear.norms import hinf_norm
from drake_coop.edges.nominal import add_weight_constraints, require_stable
from drake_coop.lmi import (AffineMatrix, Bmi, Formulation, SolveOptions, bmat, sequential_lmi, solve_fixed,
                            split_quadratic)

__all__ = ["RobustEdgeSynthesis", "synthesize_robust", "affine_extended", "robust_gamma_fixed_lambda"]


def _lumped(coop, A, spatial):
    w, z = spatial
    return coop.stacked().lft_lower(np.kron(A, np.eye(coop.n_z)), inputs=w, outputs=z)


def affine_extended(coop, param: ParametricAdjacency, uncertainty: Uncertainty, performance=("w1", "z1"),
                    spatial=("w", "z")):
    """``[(E_0, [E_1, ..., E_p])]``: the extended system at theta = 0 and its theta-coefficients,
    per matrix name A, B, C, D; with the ExtendedSystem at 0 for the row layout."""
    p = param.n_params

    def ext_at(theta):
        A = param.A0 + sum(t * Ak for t, Ak in zip(theta, param.terms))
        return extended_system(_lumped(coop, A, spatial), uncertainty, performance)

    e0 = ext_at(np.zeros(p))
    coefs = {}
    for name in ("A", "B", "C", "D"):
        coefs[name] = (getattr(e0, name), [])
    for k in range(p):
        ek = ext_at(np.eye(p)[k])
        for name in ("A", "B", "C", "D"):
            coefs[name][1].append(getattr(ek, name) - getattr(e0, name))
    # the map must be affine (no spatial feedthrough): check at a generic point
    probe = np.linspace(0.3, 0.7, p)
    ep = ext_at(probe)
    for name in ("A", "B", "C", "D"):
        M0, Ms = coefs[name]
        pred = M0 + sum(t * Mk for t, Mk in zip(probe, Ms))
        if not np.allclose(pred, getattr(ep, name), atol=1e-9 * max(1.0, np.abs(pred).max())):
            raise DimensionError("robust edge synthesis: the extended system is not affine in theta (a direct "
                                 "feedthrough on the spatial channel?)")
    return e0, coefs


def _affine(prob, theta, M0, Ms):
    out = AffineMatrix(M0, None, prob)
    for k, Mk in enumerate(Ms):
        if np.any(Mk):
            out = out + theta[k:k + 1, :].kron(Mk)
    return out


@dataclass
class RobustEdgeSynthesis:
    """Result of Algorithm 2.

    ``gamma``: certified (the robust analysis at the final adjacency with the lambdas optimized,
    backed off and verified by :func:`drake_coop.iqc.robust_performance`); ``gamma_fixed_lambda`` and
    ``iterations[k]["gamma"]``: the sequential subproblems' objectives (not re-verified);
    ``gamma_initial``: certified when ``lambdas0`` is None (the analysis at theta0), else the start
    LMI's objective. ``converged``: the rounds met ``rounds_tol`` after at least one sequence moved;
    otherwise ``stopped`` says why (a sequence stopped at its start, the time or round budget) and a
    RuntimeWarning was emitted. ``dropped_channels``: agents (1-based) whose uncertainty channel
    carries nothing (its input v is identically zero for every theta: no in-edge), left out of the
    analysis -- their d = Delta(0) = 0 -- so that no lambda runs unbounded on them.
    """

    theta: np.ndarray
    adjacency: np.ndarray
    gamma_fixed_lambda: float      # sLMI result with the lambdas of step (1)
    gamma: float                   # certified, lambdas optimized at the final adjacency
    lambdas: dict
    gamma_initial: float
    theta_initial: np.ndarray
    iterations: list
    nominal_norm: float            # H-inf norm of the nominal lumped system at the final adjacency
    time_s: float
    rounds: list = field(default_factory=list)
    converged: bool = False
    stopped: str = ""
    dropped_channels: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"theta_initial": self.theta_initial.tolist(), "theta_final": self.theta.tolist(),
                "adjacency_final": self.adjacency.tolist(), "gamma_initial": self.gamma_initial,
                "gamma_fixed_lambda": self.gamma_fixed_lambda, "gamma_final": self.gamma,
                "lambda_opt": self.lambdas, "iterations": self.iterations, "nominal_norm": self.nominal_norm,
                "time_s": self.time_s, "rounds": self.rounds, "converged": self.converged, "stopped": self.stopped,
                "dropped_channels": self.dropped_channels}


def _formulation(e0, coefs, param, lambdas, margin, row_sums=None):
    A0, As = coefs["A"]
    B0, Bs = coefs["B"]
    C0, Cs = coefs["C"]
    D0, Ds = coefs["D"]
    n, m = A0.shape[0], B0.shape[1]
    nz, nd, nw = e0.n_z, e0.n_d, e0.n_w
    Ew = np.zeros((n + m, n + m))
    Ew[n + nd:, n + nd:] = np.eye(nw)

    def formulate(prob):
        X = prob.symmetric(n, "X")
        theta = prob.full(param.n_params, 1, "theta")
        g = prob.scalar("gamma2")
        Ae, Be = _affine(prob, theta, A0, As), _affine(prob, theta, B0, Bs)
        Ce, De = _affine(prob, theta, C0, Cs), _affine(prob, theta, D0, Ds)
        Xb = bmat([[X, np.zeros((n, m))]])
        Yb = bmat([[Ae, Be]])
        CD = bmat([[Ce, De]])
        convex = [CD[CD.shape[0] - nz:, :]] if nz else []
        concave = []
        for lam, sl, at in zip(lambdas, e0.rows, e0.atoms):
            if lam == 0:
                continue
            cv, cc = split_quadratic(CD[sl, :], lam * at.P)
            convex += cv
            concave += cc
        Z = -(g * Ew)
        add_weight_constraints(prob, param, theta, row_sums)
        return Formulation(g, [Bmi(Xb, Yb, Z, "robust performance", margin, convex, concave)],
                           proximal=("theta",))

    return formulate


def robust_gamma_fixed_lambda(coop, A, uncertainty, lambdas, performance=("w1", "z1"), spatial=("w", "z"),
                              options=None, margin=1e-8) -> float:
    """gamma of the LMI (3.42) at a fixed adjacency with the lambdas fixed (Fig. 3.7 red crosses)."""
    A = np.asarray(A, float)
    param = ParametricAdjacency(A, [np.zeros_like(A)], [0.0], [0.0])  # a fixed adjacency
    e0, coefs = affine_extended(coop, param, uncertainty, performance, spatial)
    formulate = _formulation(e0, coefs, param, list(lambdas), margin)
    vals, _ = solve_fixed(formulate, {"theta": np.zeros((1, 1))}, options, margin=margin)
    return math.sqrt(max(float(vals["gamma2"]), 0.0))


def _drop_dead_channels(coop, param: ParametricAdjacency, uncertainty: Uncertainty, spatial):
    """Agents whose uncertainty input ``v`` is zero for every theta (rows of C and D vanish at
    theta = 0 and along every term), and the system without their ``d`` / ``v`` groups."""
    v, d = uncertainty.v_group, uncertainty.d_group
    lumps = [_lumped(coop, param.A0, spatial)] + [_lumped(coop, param.A0 + T, spatial) for T in param.terms]
    dead = []
    for i, G in enumerate(coop.agents):
        if v not in G.outputs or d not in G.inputs:
            continue
        name = f"{v}[{i + 1}]"
        if all(not np.any(L.C[L.output_index(name)]) and not np.any(L.D[L.output_index(name)]) for L in lumps):
            dead.append(i)
    if not dead or len(dead) == len(coop.agents):
        return coop, []
    agents = [G.subsystem(outputs=[o for o in G.outputs if o != v], inputs=[n for n in G.inputs if n != d])
              if i in dead else G for i, G in enumerate(coop.agents)]
    reduced = type(coop)(agents, coop.adjacency, performance=coop.performance, spatial=coop.spatial,
                         name=getattr(coop, "name", ""))
    return reduced, [i + 1 for i in dead]


def synthesize_robust(coop, param: ParametricAdjacency, theta0, uncertainty: Uncertainty, *,
                      performance=("w1", "z1"), spatial=("w", "z"), lambdas0=None, rounds: int = 20,
                      rounds_tol: float = 1e-5, options: SolveOptions | None = None, max_iter: int = 15,
                      tol: float = 1e-5, proximal: float = 1e-3, margin: float = 1e-8, keep_row_sums: bool = False,
                      time_budget_s: float | None = None, drop_dead_channels: bool = True,
                      on_iterate=None) -> RobustEdgeSynthesis:
    """Algorithm 2 from ``theta0``.

    ``lambdas0``: the multiplier weights held fixed in the sequential step. The dissertation fixes
    ``[1, 0, ...]`` (1 on the norm bound); whether that start is feasible depends on the model's
    scaling (for the chapter-3 agents with a unit norm bound on the incoming spatial signal it is
    not). By default (None) they come from the robust analysis at theta0 (lambdas free), whose
    certificate is also the strictly feasible start.

    Budgets: ``rounds`` (iterations of steps 2-3) and ``time_budget_s`` (checked between rounds);
    ``keep_row_sums`` keeps every row sum of ``A(theta0)``; ``drop_dead_channels`` leaves out the
    uncertainty channels that carry nothing (see :class:`RobustEdgeSynthesis`). A run that ends
    without converging returns normally with ``converged=False``, the reason in ``stopped``, and a
    RuntimeWarning.
    """
    t0 = time.perf_counter()
    if time_budget_s is not None and not (math.isfinite(float(time_budget_s)) and float(time_budget_s) > 0):
        raise DimensionError(f"synthesize_robust: time_budget_s must be a positive number, got {time_budget_s!r}")
    theta0 = np.atleast_1d(np.asarray(theta0, dtype=float))
    H0 = _lumped(coop, param.at(theta0), spatial)
    require_stable(H0, "synthesize_robust", f"theta0 = {theta0.tolist()}")
    dropped = []
    if drop_dead_channels:
        coop, dropped = _drop_dead_channels(coop, param, uncertainty, spatial)
        H0 = _lumped(coop, param.at(theta0), spatial)
    row_sums = param.at(theta0).sum(axis=1) if keep_row_sums else None
    e0, coefs = affine_extended(coop, param, uncertainty, performance, spatial)
    if lambdas0 is None:
        # Optimization 1 with the lambdas free: the robust-performance LMI at theta0 gives a
        # strictly feasible start (its certificate is verified) and the lambdas to fix
        first = robust_performance(H0, uncertainty, performance, options=options)
        lam = np.array([first.lambdas[at.name] for at in first.certificate.ext.atoms])
        formulate = _formulation(e0, coefs, param, lam, margin, row_sums)
        start = {"X": first.X, "theta": theta0.reshape(-1, 1), "gamma2": first.gamma**2}
        gamma_initial = first.gamma
    else:
        lam = np.asarray(lambdas0, float)
        if lam.size != len(e0.atoms):
            raise DimensionError(f"synthesize_robust: {len(e0.atoms)} lambdas needed, got {lam.size}")
        formulate = _formulation(e0, coefs, param, lam, margin, row_sums)
        start, _ = solve_fixed(formulate, {"theta": theta0.reshape(-1, 1)}, options, margin=margin)
        gamma_initial = math.sqrt(max(float(start["gamma2"]), 0.0))
    iterations, rounds_log = [], []
    theta = theta0
    final = None
    met_tol, moved, stopped = False, False, ""
    for r in range(max(1, int(rounds))):
        seq = sequential_lmi(formulate, start, options=options, max_iter=max_iter, tol=tol, proximal=proximal,
                             on_iterate=on_iterate)
        moved = moved or len(seq.iterates) > 1
        for it in seq.iterates[(1 if iterations else 0):]:
            iterations.append({"theta": np.asarray(it.values["theta"]).ravel().tolist(),
                               "gamma": math.sqrt(max(it.objective, 0.0)), "bmi_max_eig": it.bmi_max_eig,
                               "round": r + 1})
        theta = np.clip(np.asarray(seq.final.values["theta"]).ravel(), param.lower, param.upper)
        gamma_fixed = math.sqrt(max(seq.final.objective, 0.0))
        # step (3): optimize the lambdas at the final adjacency
        final = robust_performance(_lumped(coop, param.at(theta), spatial), uncertainty, performance,
                                   options=options)
        lam_opt = np.array([final.lambdas[at.name] for at in final.certificate.ext.atoms])
        rounds_log.append({"gamma_fixed_lambda": gamma_fixed, "gamma_final": final.gamma,
                           "lambdas": dict(final.lambdas), "theta": theta.tolist(), "stopped": seq.stopped,
                           "steps": len(seq.iterates) - 1})
        if seq.stopped and len(seq.iterates) == 1:
            stopped = f"round {r + 1}: the sequential LMIs stopped at their start ({seq.stopped})"
        if len(rounds_log) > 1 and rounds_log[-2]["gamma_final"] - final.gamma <= rounds_tol * final.gamma:
            met_tol = True
            break
        if time_budget_s is not None and time.perf_counter() - t0 >= float(time_budget_s):
            stopped = stopped or f"time budget of {float(time_budget_s):g} s reached after round {r + 1}"
            break
        if r + 1 < rounds:
            lam = lam_opt
            formulate = _formulation(e0, coefs, param, lam, margin, row_sums)
            start = {"X": final.X, "theta": theta.reshape(-1, 1), "gamma2": final.gamma**2}
    if not met_tol and not stopped:
        stopped = f"round budget of {max(1, int(rounds))} reached before rounds_tol"
    if met_tol and not moved:
        stopped = stopped or "no sequential step moved theta"
    converged = bool(met_tol and moved and (not stopped or rounds_log[-1]["steps"] > 0))
    if not converged:
        warnings.warn(f"synthesize_robust did not converge: {stopped}; theta {theta0.tolist()} -> {theta.tolist()}, "
                      f"certified gamma {final.gamma:.6g}", RuntimeWarning, stacklevel=2)
    nominal = hinf_norm(_lumped(coop, param.at(theta), spatial)[performance[1], performance[0]])
    return RobustEdgeSynthesis(theta, param.at(theta), rounds_log[0]["gamma_fixed_lambda"], final.gamma,
                               dict(final.lambdas), gamma_initial, theta0, iterations, nominal,
                               time.perf_counter() - t0, rounds_log, converged, stopped if not converged else "",
                               dropped)
