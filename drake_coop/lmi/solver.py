"""Solver policy, results and certificates for :class:`~drake_coop.lmi.problem.LmiProblem`.

Backends, fastest first: ``"clarabel"`` (the clarabel package with faer, on the program's conic
data), then Drake's ``"drake-clarabel"``, ``"csdp"``, ``"scs"`` and ``"mosek"`` (where licensed).
``backend="auto"`` tries them in that order and takes the first whose *certificate verifies*;
every result names the backend used and lists the attempts. A result never says feasible when
its certificate fails.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import CertificateError, InfeasibleError, OptionError, SolverUnavailableError
from drake_coop.lmi.certificate import definiteness

__all__ = ["SolveOptions", "SolveStatus", "LmiResult", "Certificate", "solve", "available_backends",
           "BACKENDS"]

BACKENDS = ("clarabel", "drake-clarabel", "csdp", "scs", "mosek")
_DRAKE = {"drake-clarabel": "ClarabelSolver", "csdp": "CsdpSolver", "scs": "ScsSolver", "mosek": "MosekSolver"}


class SolveStatus(enum.Enum):
    OPTIMAL = "optimal"            # solved and the certificate re-check passed
    FEASIBLE = "feasible"          # stopped short of optimality, but its point verifies (SolveOptions.accept_verified)
    INFEASIBLE = "infeasible"      # the solver reports (primal) infeasibility
    UNVERIFIED = "unverified"      # the solver reports success but the certificate fails
    FAILED = "failed"              # numerical failure / iteration limit / unbounded


@dataclass(frozen=True)
class SolveOptions:
    """Options for one LMI solve.

    backend : "auto" or one of BACKENDS; fallback : for an explicit backend, whether to fall back.
    fallback_on_infeasible : also try the next backend when one reports primal infeasibility
    (off by default: bisections meet many infeasible levels, and an infeasibility certificate
    from an interior-point solver is trusted).
    tol : solver tolerance; feas_tol : allowed relative violation in the certificate re-check
    (``min eig >= -feas_tol * scale``); threads : 0 lets clarabel choose; max_iter.
    accept_verified : a solver that stops without converging (clarabel "InsufficientProgress",
    an iteration limit) but whose point verifies every constraint gives a FEASIBLE result instead
    of the next backend -- for problems where any verified point will do (the coupling step of
    the H-inf elimination: on the lumped 39-state plant of Table 2.4 row 4 clarabel stopped there
    after 24 s with a point violating nothing by more than 5e-12, and the chain then spent
    minutes in Drake's Clarabel and CSDP).
    refine : the clarabel backend's iterative refinement of each KKT solve (on by default). Off, an
    iteration costs about half as much at the same tolerance; for problems whose solution is
    re-checked anyway and few-variable SDPs of dense blocks (the KYP grid SDPs of
    :mod:`drake_coop.iqc.kyp_sdp`, where it was half of clarabel's time).
    """

    backend: str = "auto"
    fallback: bool = True
    fallback_on_infeasible: bool = False
    tol: float = 1e-8
    feas_tol: float = 1e-6
    threads: int = 0
    max_iter: int = 300
    verbose: bool = False
    time_limit: float | None = None
    accept_verified: bool = False
    refine: bool = True

    def __post_init__(self):
        if self.backend != "auto" and self.backend not in BACKENDS:
            raise OptionError(f"SolveOptions.backend must be 'auto' or one of {BACKENDS}, got {self.backend!r}")

    def drake_options(self, solver_id):
        """The same settings as pydrake SolverOptions for a Drake solver (the one conversion)."""
        from pydrake.solvers import SolverOptions

        opts = SolverOptions()
        name = solver_id.name()
        if name == "Clarabel":
            for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                opts.SetOption(solver_id, k, float(self.tol))
            opts.SetOption(solver_id, "max_iter", int(self.max_iter))
        elif name == "SCS":
            opts.SetOption(solver_id, "eps_abs", float(self.tol))
            opts.SetOption(solver_id, "eps_rel", float(self.tol))
            opts.SetOption(solver_id, "max_iters", int(max(self.max_iter, 100000)))
        return opts


@dataclass
class Certificate:
    """The decision vector and the problem's LMIs; :meth:`verify` re-evaluates every LMI."""

    problem: object = field(repr=False)
    x: np.ndarray = field(repr=False)
    feas_tol: float = 1e-6
    _margins: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def lmi_margins(self) -> dict:
        """Normalized minimum eigenvalue of each LMI ``G(x) >= 0`` (negative = violated). Computed once
        (LMIs of one size in one batched eigenvalue call) and kept while the problem's constraint lists
        and x stay the same objects of the same lengths."""
        key = (id(self.x), len(self.problem.lmis), len(self.problem.linear), len(self.problem.equalities))
        if self._margins is not None and self._margins[0] == key:
            return dict(self._margins[1])
        vals = [c.G.value(self.x) for c in self.problem.lmis]
        lmi_m = np.full(len(vals), np.inf)
        by_size = {}
        for k, V in enumerate(vals):
            if V.size:
                by_size.setdefault(V.shape[0], []).append(k)
        for ks in by_size.values():
            S = np.stack([vals[k] for k in ks])
            S = 0.5 * (S + np.swapaxes(S, 1, 2))
            lo = np.linalg.eigvalsh(S)[:, 0]
            lmi_m[ks] = lo / np.maximum(1.0, np.abs(S).max(axis=(1, 2)))
        out = {}
        for c, m in zip(self.problem.lmis, lmi_m):
            out[c.name] = float(m)
        for name, e in self.problem.linear:
            v = e.value(self.x).ravel()
            out[name] = float(v.min() / max(1.0, np.abs(v).max())) if v.size else np.inf
        for name, e in self.problem.equalities:
            v = e.value(self.x).ravel()
            out[name] = -float(np.abs(v).max() / max(1.0, np.abs(e.const).max())) if v.size else 0.0
        self._margins = (key, out)
        return dict(out)

    @property
    def worst(self) -> float:
        m = self.lmi_margins()
        return float(min(m.values())) if m else np.inf

    def verify(self, strict: bool = False) -> bool:
        """True when every constraint holds to ``feas_tol`` (relative). ``strict``: every LMI
        ``G(x) >= 0`` positive definite beyond the rounding margin
        (:func:`drake_coop.lmi.certificate.acceptance_margin`), every linear row positive, and
        the equalities to ``feas_tol``."""
        m = self.lmi_margins()
        if not m:
            return True
        if not strict:
            return bool(min(m.values()) >= -self.feas_tol)
        eq = {name for name, _ in self.problem.equalities}
        return bool(all(definiteness(c.G.value(self.x)).positive for c in self.problem.lmis)
                    and all(v > 0.0 for k, v in m.items() if k not in eq and k not in
                            {c.name for c in self.problem.lmis})
                    and all(m[k] >= -self.feas_tol for k in eq))


@dataclass
class LmiResult:
    """Outcome of one LMI solve: status, values by variable name, statistics and certificate."""

    status: SolveStatus
    objective: float
    values: dict
    backend: str
    build_s: float
    solve_s: float
    iterations: int
    certificate: Certificate
    solver_status: str = ""
    attempts: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return self.status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE)

    def __getitem__(self, name):
        return self.values[name]

    def stats(self) -> dict:
        return {"backend": self.backend, "status": self.status.value, "solver_status": self.solver_status,
                "build_s": self.build_s, "solve_s": self.solve_s, "iterations": self.iterations,
                "worst_margin": self.certificate.worst, "attempts": self.attempts, **self.info}


def available_backends() -> list[dict]:
    """Which LMI backends exist here: name, available, enabled, detail."""
    from drake_coop.lmi.clarabel_backend import clarabel_available

    rows = []
    ok = clarabel_available()
    ver = ""
    if ok:
        import importlib.metadata as md

        try:
            ver = md.version("clarabel")
        except md.PackageNotFoundError:  # pragma: no cover
            ver = "?"
    rows.append({"name": "clarabel", "available": ok, "enabled": ok, "detail": f"clarabel {ver} (faer)"})
    import pydrake.solvers as ps

    for name, cls in _DRAKE.items():
        s = getattr(ps, cls)()
        rows.append({"name": name, "available": bool(s.available()), "enabled": bool(s.enabled()),
                     "detail": f"pydrake {cls}"})
    return rows


def _usable(name) -> bool:
    if name == "clarabel":
        from drake_coop.lmi.clarabel_backend import clarabel_available

        return clarabel_available()
    import pydrake.solvers as ps

    s = getattr(ps, _DRAKE[name])()
    return bool(s.available() and s.enabled())


def _values(problem, x):
    return {name: v.value(x) for name, v in problem.variables.items()}


def _run_backend(name, problem, data, options):
    prog = data.prog
    if name == "clarabel":
        from drake_coop.lmi.clarabel_backend import solve_with_clarabel

        # the retry after a numerical error is clarabel's own fallback: taken when the caller
        # accepts fallbacks (a bisection's feasibility probe, fallback=False, wants a fast answer)
        out = solve_with_clarabel(prog, tol=options.tol, max_iter=options.max_iter, threads=options.threads,
                                  verbose=options.verbose, time_limit=options.time_limit,
                                  retry_numerical_error=options.fallback, refine=options.refine)
        xall = out.x
        idx = prog.FindDecisionVariableIndices(data.x) if data.x.size else []
        x = xall[np.asarray(idx, int)] if len(idx) else np.zeros(0)
        st = out.status
        if st in ("Solved", "AlmostSolved"):
            code = "ok"
        elif "Infeasible" in st and "Dual" not in st:
            code = "infeasible"
        else:
            code = "failed"
        return x, code, st, out.iterations, out.solve_s, out.info
    import pydrake.solvers as ps

    solver = getattr(ps, _DRAKE[name])()
    t0 = time.perf_counter()
    res = solver.Solve(prog, None, options.drake_options(solver.solver_id()))
    solve_s = time.perf_counter() - t0
    st = res.get_solution_result()
    x = res.GetSolution(data.x) if data.x.size else np.zeros(0)
    if st == ps.SolutionResult.kSolutionFound:
        code = "ok"
    elif st == ps.SolutionResult.kInfeasibleConstraints:
        code = "infeasible"
    else:
        code = "failed"
    iters = 0
    try:
        det = res.get_solver_details()
        iters = int(getattr(det, "iterations", getattr(det, "iter", 0)) or 0)
    except Exception:  # details differ per solver
        pass
    return np.asarray(x, float), code, str(st), iters, solve_s, {}


def solve(problem, options: SolveOptions | None = None) -> LmiResult:
    """Build and solve ``problem``; raise InfeasibleError when no backend gives a verified
    solution (the error carries the last result)."""
    options = options or SolveOptions()
    data = problem.to_program()
    if options.backend == "auto":
        order = [b for b in BACKENDS if _usable(b)]
    else:
        if not _usable(options.backend) and not options.fallback:
            raise SolverUnavailableError(f"LMI backend {options.backend!r} is not available here")
        order = [options.backend] + ([b for b in BACKENDS if b != options.backend and _usable(b)]
                                     if options.fallback else [])
        order = [b for b in order if _usable(b)]
    if not order:
        raise SolverUnavailableError("no SDP backend is available (install clarabel, or a pydrake SDP solver)")
    attempts = []
    last = None
    for name in order:
        try:
            x, code, st, iters, solve_s, info = _run_backend(name, problem, data, options)
        except SolverUnavailableError as exc:
            attempts.append({"backend": name, "status": "unsupported", "detail": str(exc)})
            continue
        finite = bool(np.all(np.isfinite(x)))
        if x.size and not finite:
            code = "infeasible" if code == "infeasible" else "failed"
            x = np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)
        cert = Certificate(problem, x, options.feas_tol)
        if code == "ok":
            status = SolveStatus.OPTIMAL if cert.verify() else SolveStatus.UNVERIFIED
        elif code == "infeasible":
            status = SolveStatus.INFEASIBLE
        elif options.accept_verified and x.size and finite and cert.verify():
            status = SolveStatus.FEASIBLE
        else:
            status = SolveStatus.FAILED
        obj = float(problem.objective.value(x)[0, 0]) if problem.objective is not None and x.size else 0.0
        attempts.append({"backend": name, "status": status.value, "solver_status": st, "solve_s": solve_s,
                         "worst_margin": cert.worst if (x.size and status is not SolveStatus.FAILED
                                                        and code != "infeasible") else None})
        last = LmiResult(status, obj, _values(problem, x), name, data.build_s, solve_s, iters, cert, st,
                         attempts, info)
        if status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE):
            return last
        if status is SolveStatus.INFEASIBLE and not (options.fallback and options.fallback_on_infeasible):
            break
    if last is None:
        raise SolverUnavailableError(f"no backend could take problem {problem.name!r}: {attempts}")
    kind = "infeasible" if last.status is SolveStatus.INFEASIBLE else "not solved to a verified solution"
    raise InfeasibleError(f"LMI problem {problem.name!r} {kind}; attempts: "
                          + ", ".join(f"{a['backend']}={a.get('solver_status', a['status'])}" for a in attempts),
                          status=last.status, result=last)


def require_verified(result: LmiResult, strict: bool = True) -> LmiResult:
    if not result.certificate.verify(strict=strict):
        raise CertificateError(f"certificate of {result.certificate.problem.name!r} fails: worst margin "
                               f"{result.certificate.worst:.3e}")
    return result
