"""Sequential LMIs for bilinear matrix inequalities by convex-concave decomposition.

A BMI ``X'Y + Y'X + Z <= 0`` with X, Y, Z affine in the decision vector (3.10) is split with
``X'Y + Y'X = 1/2 (X+Y)'(X+Y) - 1/2 (X-Y)'(X-Y)`` (the decomposition (3.21)-(3.23): psd-convex
minus psd-convex). The concave part is linearized at the current iterate (3.26)-(3.29): with
``D = X - Y``, ``D'D >= D_t'D + D'D_t - D_t'D_t``, so

    1/2 (X+Y)'(X+Y) + Z - 1/2 (D_t'D + D'D_t - D_t'D_t) <= 0

implies the BMI and is exact at the iterate. A Schur complement (3.31) makes it the LMI

    [[Z - 1/2 (D_t'D + D'D_t) + 1/2 D_t'D_t, (X+Y)'], [X+Y, -2 I]] <= 0.

Every subproblem is therefore an *inner* convex approximation: its solutions satisfy the BMI,
the previous iterate is feasible for it, and the objective cannot increase (Tran Dinh,
Gumussoy, Michiels & Diehl 2012). A proximal term ``rho/2 ||x_P - x_P^t||^2`` on chosen
variables keeps the iterates from drifting when the objective is flat. Each iterate is checked
against the *original* BMI numerically; the history records objective and BMI margin.

The scaling ``X'Y = (s X)'(Y / s)`` changes how much curvature the split gives to each part;
``balance=True`` picks ``s^2 = ||Y_t|| / ||X_t||`` at every iterate.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from drake_coop.errors import DimensionError, InfeasibleError
from drake_coop.lmi.affine import AffineMatrix, bmat, sym_bmat
from drake_coop.lmi.certificate import definiteness
from drake_coop.lmi.problem import LmiProblem
from drake_coop.lmi.solver import LmiResult, SolveOptions

__all__ = ["Bmi", "Formulation", "sequential_lmi", "SequentialResult", "Iterate", "solve_fixed",
           "split_quadratic"]


@dataclass
class Bmi:
    """``X'Y + Y'X + sum_i P_i'P_i - sum_j N_j'N_j + Z <= -margin I``.

    X, Y (r x m) and Z (m x m, symmetric) are affine; ``convex`` lists affine ``P_i`` (psd-convex
    terms, kept exactly through a Schur complement) and ``concave`` lists affine ``N_j``
    (psd-concave terms, linearized at the iterate). An indefinite quadratic term ``R' Q R``
    enters as ``P = Q_+^{1/2} R`` and ``N = Q_-^{1/2} R`` (see :func:`split_quadratic`).
    X and Y may be None when there is no bilinear product.
    """

    X: AffineMatrix | None
    Y: AffineMatrix | None
    Z: AffineMatrix
    name: str = "bmi"
    margin: float = 0.0
    convex: list = field(default_factory=list)
    concave: list = field(default_factory=list)

    def value(self, x) -> np.ndarray:
        M = self.Z.value(x).copy()
        if self.X is not None:
            Xv, Yv = self.X.value(x), self.Y.value(x)
            M += Xv.T @ Yv + Yv.T @ Xv
        for P in self.convex:
            Pv = P.value(x)
            M += Pv.T @ Pv
        for N in self.concave:
            Nv = N.value(x)
            M -= Nv.T @ Nv
        return 0.5 * (M + M.T)

    def max_eig(self, x) -> float:
        return float(np.linalg.eigvalsh(self.value(x))[-1])

    def holds(self, x, margin: float = 0.0) -> bool:
        """The BMI at ``x`` negative definite beyond the rounding margin
        (:func:`drake_coop.lmi.certificate.acceptance_margin`), and by ``margin`` times its
        scale (its largest absolute eigenvalue, at least one) when ``margin > 0``."""
        d = definiteness(self.value(x))
        scale = max(1.0, abs(d.min_eig), abs(d.max_eig))
        return bool(d.negative and d.max_eig <= -margin * scale)


@dataclass
class Formulation:
    """What ``formulate(prob)`` returns: the objective and the BMIs (LMIs go straight into prob)."""

    objective: AffineMatrix
    bmis: list
    proximal: Sequence[str] = ()  # variable names that get the proximal term


@dataclass
class Iterate:
    objective: float
    bmi_max_eig: float
    values: dict
    solve_s: float
    build_s: float


@dataclass
class SequentialResult:
    """Iterates (index 0 is the start), the final values and the convergence flag."""

    iterates: list
    converged: bool
    time_s: float
    backend: str = ""
    stopped: str = ""  # why the sequence ended early ("" when converged or at max_iter)

    @property
    def final(self) -> Iterate:
        return self.iterates[-1]

    @property
    def objectives(self) -> list:
        return [it.objective for it in self.iterates]

    def monotone(self, tol: float = 1e-7) -> bool:
        obj = self.objectives
        return all(b <= a + tol * max(1.0, abs(a)) for a, b in zip(obj, obj[1:]))

    def all_feasible(self, tol: float = 0.0) -> bool:
        return all(it.bmi_max_eig <= tol for it in self.iterates)


def split_quadratic(R: AffineMatrix, Q) -> tuple[list, list]:
    """``R' Q R = P'P - N'N`` with ``P = Q_+^{1/2} R``, ``N = Q_-^{1/2} R`` (eigen-split of Q)."""
    Q = np.asarray(Q, dtype=float)
    w, V = np.linalg.eigh(0.5 * (Q + Q.T))
    pos, neg = w > 1e-14 * max(1.0, np.abs(w).max()), w < -1e-14 * max(1.0, np.abs(w).max())
    convex = [(np.sqrt(w[pos])[:, None] * V[:, pos].T) @ R] if np.any(pos) else []
    concave = [(np.sqrt(-w[neg])[:, None] * V[:, neg].T) @ R] if np.any(neg) else []
    return convex, concave


def _linearized(b: Bmi, x, balance: bool) -> tuple[AffineMatrix, list]:
    """The inner convex approximation of b at x: (affine part, stacked rows kept by Schur)."""
    lin = b.Z
    rows = []
    if b.X is not None:
        Xt, Yt = b.X.value(x), b.Y.value(x)
        s = 1.0
        if balance:
            nx, ny = np.linalg.norm(Xt), np.linalg.norm(Yt)
            if nx > 0 and ny > 0:
                s = math.sqrt(ny / nx)
        Xs, Ys = s * b.X, (1.0 / s) * b.Y
        D, Dt = Xs - Ys, s * Xt - Yt / s
        lin = lin - 0.5 * ((Dt.T @ D) + (Dt.T @ D).T) + 0.5 * (Dt.T @ Dt)
        rows.append((1.0 / math.sqrt(2.0)) * (Xs + Ys))
    for N in b.concave:
        Nt = N.value(x)
        lin = lin - ((Nt.T @ N) + (Nt.T @ N).T) + Nt.T @ Nt
    rows.extend(b.convex)
    return lin, rows


def _schur_lmi(prob: LmiProblem, lin: AffineMatrix, rows: list, margin: float, name: str):
    """``lin + sum_i R_i'R_i <= -margin I`` as ``[[lin, R'], [R, -I]] <= 0`` (R = stacked rows)."""
    if not rows:
        prob.add_lmi(lin, "<=", margin=margin, name=name)
        return
    R = bmat([[r] for r in rows])
    prob.add_lmi(sym_bmat([[lin, R.T], [None, -np.eye(R.shape[0])]]), "<=", margin=margin, name=name)


def _vector(prob: LmiProblem, values: dict) -> np.ndarray:
    """Decision vector from named variable values (symmetric: upper triangle; full: row-major)."""
    x = np.zeros(prob.num_vars)
    for name, var in prob.variables.items():
        if name not in values:
            raise DimensionError(f"sequential_lmi: no value given for variable {name!r}")
        v = np.atleast_2d(np.asarray(values[name], dtype=float))
        if var.kind == "symmetric":
            n = var.shape[0]
            iu, ju = np.triu_indices(n)
            x[var.indices] = 0.5 * (v + v.T)[iu, ju]
        else:
            if v.size != var.indices.size:
                raise DimensionError(f"sequential_lmi: variable {name!r} needs {var.indices.size} values, got {v.size}")
            x[var.indices] = v.ravel()
    return x


def _depends_only_on(expr: AffineMatrix, cols: np.ndarray) -> bool:
    used = np.where(np.diff(expr.coef.tocsc().indptr) > 0)[0]
    return bool(np.all(np.isin(used, cols)))


def solve_fixed(formulate: Callable, fixed: dict, options: SolveOptions | None = None,
                margin: float = 0.0) -> tuple[dict, LmiResult]:
    """Optimization 1 of Algorithm 1: fix some variables (e.g. the adjacency parameters); every
    BMI whose X or Y then depends only on fixed variables is an LMI, solved exactly. Returns the
    values of all variables (a strictly feasible start when ``margin > 0``)."""
    prob = LmiProblem("sequential start")
    form = formulate(prob)
    xf = np.zeros(prob.num_vars)
    cols = []
    for name, val in fixed.items():
        var = prob.variables[name]
        cols.append(var.indices)
        xf[var.indices] = np.asarray(val, dtype=float).ravel()
        prob.add_linear(var.expr, "==", np.asarray(val, dtype=float).reshape(var.expr.shape), name=f"fix {name}")
    cols = np.concatenate(cols) if cols else np.zeros(0, int)
    for b in form.bmis:
        lin = b.Z
        if b.X is not None:
            if _depends_only_on(b.Y, cols):
                Yc = b.Y.value(xf)
                lin = lin + (b.X.T @ Yc) + (b.X.T @ Yc).T
            elif _depends_only_on(b.X, cols):
                Xc = b.X.value(xf)
                lin = lin + (b.Y.T @ Xc) + (b.Y.T @ Xc).T
            else:
                raise DimensionError(f"solve_fixed: BMI {b.name!r} stays bilinear with {sorted(fixed)} fixed")
        for N in b.concave:
            if not _depends_only_on(N, cols):
                raise DimensionError(f"solve_fixed: BMI {b.name!r} keeps a concave term with {sorted(fixed)} fixed")
            Nc = N.value(xf)
            lin = lin - AffineMatrix(Nc.T @ Nc, None, prob)
        _schur_lmi(prob, lin, list(b.convex), margin + b.margin, b.name)
    prob.minimize(form.objective)
    res = prob.solve(options)
    return dict(res.values), res


def sequential_lmi(formulate: Callable[[LmiProblem], Formulation], start: dict, *,
                   options: SolveOptions | None = None, max_iter: int = 50, tol: float = 1e-4,
                   proximal: float = 1e-4, balance: bool = True, feas_tol: float = 0.0, strict: float = 1e-7,
                   on_iterate: Callable | None = None) -> SequentialResult:
    """Algorithm 1 (Optimization 2): sequential inner convex approximations of the BMIs.

    Parameters
    ----------
    formulate : callable
        ``formulate(prob)`` declares the variables (same names and order every call), adds any
        plain LMIs to ``prob`` and returns a :class:`Formulation`.
    start : dict
        Values of every variable at a point that satisfies the BMIs (e.g. from :func:`solve_fixed`).
    tol : float
        Stop when the objective improves by less than ``tol`` (relative) in one iteration.
    proximal : float
        Weight rho of ``rho/2 ||x_P - x_P^t||^2`` on the variables named in
        ``Formulation.proximal`` (0 disables it).
    feas_tol : float
        An iterate is accepted only if every BMI is negative definite beyond rounding (its largest
        eigenvalue below ``-n eps ||M||``, :func:`drake_coop.lmi.certificate.acceptance_margin`),
        and, when ``feas_tol > 0``, below ``-feas_tol`` times its scale.
    strict : float
        Each subproblem asks for its linearized BMIs ``<= -(margin + strict * s) I`` (``s`` the
        BMI's scale at the iterate, its largest absolute entry, at least one): solvers meet an LMI
        only to their tolerance, and a solution on the boundary would not satisfy the BMI beyond
        rounding. Still an inner approximation.
    """
    t0 = time.perf_counter()
    prob = LmiProblem("sequential")
    form = formulate(prob)
    x = _vector(prob, start)
    vals = {k: v.value(x) for k, v in prob.variables.items()}
    it0 = Iterate(float(form.objective.value(x)[0, 0]), max(b.max_eig(x) for b in form.bmis), vals, 0.0, 0.0)
    iterates = [it0]
    backend = ""
    converged = False
    stopped = ""
    for k in range(max_iter):
        tb = time.perf_counter()
        prob = LmiProblem(f"sequential {k + 1}")
        form = formulate(prob)
        obj = form.objective
        for b in form.bmis:
            lin, rows = _linearized(b, x, balance)
            s_b = max(1.0, float(np.abs(b.Z.value(x)).max()))
            _schur_lmi(prob, lin, rows, b.margin + strict * s_b, f"{b.name} (linearized)")
        if proximal > 0 and form.proximal:
            idx = np.concatenate([prob.variables[n].indices for n in form.proximal])
            t = prob.scalar("_prox")
            # r = x_P - x_P^t ;  t >= rho/2 |r|^2  <=>  [[t, r'], [r, (2/rho) I]] >= 0
            for n in form.proximal:
                if prob.variables[n].kind == "symmetric":
                    raise DimensionError("sequential_lmi: the proximal term takes scalar or full variables")
            sel = np.zeros((idx.size, prob.num_vars))
            sel[np.arange(idx.size), idx] = 1.0
            rvec = AffineMatrix(-x[idx].reshape(-1, 1), sel, prob)
            prob.add_lmi(sym_bmat([[t, rvec.T], [None, (2.0 / proximal) * np.eye(idx.size)]]), ">=",
                         name="proximal")
            obj = obj + t
        prob.minimize(obj)
        build = time.perf_counter() - tb
        try:
            res = prob.solve(options)
        except InfeasibleError as exc:
            raise InfeasibleError(f"sequential_lmi: subproblem {k + 1} failed ({exc}); the start may not be "
                                  "strictly feasible", status=getattr(exc, "status", None)) from exc
        backend = res.backend
        # the decision vector of this subproblem without the proximal epigraph variable
        names = [n for n in prob.variables if n != "_prox"]
        xn = _vector_from_result(prob, res, names)
        worst = max(b.max_eig(xn) for b in form.bmis)
        if not all(b.holds(xn, feas_tol) for b in form.bmis):
            # the solver met the inner approximation only to its tolerance: the new point is not
            # certified, so the sequence ends at the last iterate that is
            stopped = (f"iterate {k + 1} does not satisfy the BMI strictly (max eig {worst:.3e}, beyond "
                       "rounding required); stopped at the last feasible iterate")
            break
        new_obj = float(form.objective.value(xn)[0, 0])
        vals = {n: prob.variables[n].value(xn) for n in names}
        iterates.append(Iterate(new_obj, worst, vals, res.solve_s, build + res.build_s))
        if on_iterate is not None:
            on_iterate(len(iterates) - 1, iterates[-1])
        prev = iterates[-2].objective
        x = xn[: _n_without_prox(prob)]
        if abs(prev - new_obj) <= tol * max(1.0, abs(prev)):
            converged = True
            break
    return SequentialResult(iterates, converged, time.perf_counter() - t0, backend, stopped)


def _n_without_prox(prob: LmiProblem) -> int:
    return prob.variables["_prox"].indices[0] if "_prox" in prob.variables else prob.num_vars


def _vector_from_result(prob: LmiProblem, res: LmiResult, names) -> np.ndarray:
    x = np.zeros(prob.num_vars)
    for n in names:
        var = prob.variables[n]
        v = np.atleast_2d(np.asarray(res.values[n], dtype=float))
        if var.kind == "symmetric":
            iu, ju = np.triu_indices(var.shape[0])
            x[var.indices] = v[iu, ju]
        else:
            x[var.indices] = v.ravel()
    return x
