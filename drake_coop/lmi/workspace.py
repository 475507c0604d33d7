"""A sequence of LMI problems that share most of their data, read into the solver's form once.

Sequential LMIs (the convex-concave steps of :mod:`drake_coop.lmi.sequential`, loop 2 of chapter 4's
Algorithm 4) solve many problems that differ only in a few LMIs: the linearized ones, whose data move
with the iterate. Drake cannot update an LMI constraint of a MathematicalProgram in place (NOTES.md),
and rebuilding the whole program -- then reading it back into clarabel's standard form -- costs more
than the solve on programs of many small blocks (chapter 4, N = 48 per-node form: ~0.2 s of the two
against 0.09 s of solver time per step).

:class:`LmiWorkspace` holds the shared part, an :class:`~drake_coop.lmi.problem.LmiProblem` with its
objective. Its MathematicalProgram is built once and read into clarabel's conic form once
(:func:`~drake_coop.lmi.clarabel_backend.conic_form`); each :meth:`LmiWorkspace.solve` takes the LMIs
of this step as :class:`~drake_coop.lmi.problem.LmiConstraint` s and appends their cones straight from
their affine data (:func:`~drake_coop.lmi.clarabel_backend.lmi_cone_rows`, the rows their program
binding would read to). The problem of the step -- shared part plus step LMIs,
:meth:`~drake_coop.lmi.problem.LmiProblem.with_lmis` -- is what the result's certificate re-checks,
exactly as :func:`~drake_coop.lmi.solver.solve` does; when clarabel does not give a verified solution,
or another backend was asked for, the step is solved by :func:`~drake_coop.lmi.solver.solve` on that
problem (the usual fallback chain).
"""

from __future__ import annotations

import time

import numpy as np

from drake_coop.lmi.clarabel_backend import clarabel_available, conic_form, lmi_cone_rows, solve_conic
from drake_coop.lmi.solver import Certificate, LmiResult, SolveOptions, SolveStatus, solve

__all__ = ["LmiWorkspace"]


class LmiWorkspace:
    """The shared part of a sequence of LMI problems (``problem``: variables, shared constraints and
    the objective; not modified afterwards), solved together with the LMIs of each step."""

    def __init__(self, problem):
        self.problem = problem
        self._form = None
        self._cols = None
        self._prog = None
        self.reads = 0  # how often the shared part was written to a program and read back (once)

    def _shared_form(self):
        if self._form is None:
            t0 = time.perf_counter()
            data = self.problem.to_program()
            self._form = conic_form(data.prog)
            idx = data.prog.FindDecisionVariableIndices(data.x) if data.x.size else []
            self._cols = self._form.columns(np.asarray(idx, int))
            self._prog = data
            self.reads += 1
            return time.perf_counter() - t0
        return 0.0

    def step_problem(self, lmis):
        """The problem of one step: the shared part plus ``lmis``."""
        return self.problem.with_lmis(lmis)

    def solve(self, lmis, options: SolveOptions | None = None) -> LmiResult:
        """Solve the shared part plus ``lmis`` (a list of LmiConstraint over the same variables)."""
        options = options or SolveOptions()
        step = self.step_problem(lmis)
        if options.backend not in ("auto", "clarabel") or not clarabel_available():
            return solve(step, options)
        build = self._shared_form()
        t0 = time.perf_counter()
        ncol = self._form.keep_cols.size
        extra = [lmi_cone_rows([(c.G.const, c.G.coef) for c in lmis], self._cols, ncol)]
        build += time.perf_counter() - t0
        xr, st, iters, solve_s, setup_s, info = solve_conic(
            self._form, extra, tol=options.tol, max_iter=options.max_iter, threads=options.threads,
            verbose=options.verbose, time_limit=options.time_limit, retry_numerical_error=options.fallback,
            refine=options.refine)
        x = np.asarray(xr, float)[self._cols] if self._cols.size else np.zeros(0)
        cert = Certificate(step, x, options.feas_tol)
        ok = st in ("Solved", "AlmostSolved") and bool(np.all(np.isfinite(x))) and cert.verify()
        attempt = {"backend": "clarabel", "status": "optimal" if ok else "unverified", "solver_status": st,
                   "solve_s": solve_s, "workspace": True}
        if not ok:  # the full policy on the same problem (rebuilt from scratch), fallbacks included
            res = solve(step, options)
            res.attempts = [attempt] + list(res.attempts)
            res.solve_s += solve_s
            return res
        obj = float(step.objective.value(x)[0, 0]) if step.objective is not None else 0.0
        attempt["worst_margin"] = cert.worst
        values = {name: v.value(x) for name, v in step.variables.items()}
        return LmiResult(SolveStatus.OPTIMAL, obj, values, "clarabel", build + setup_s, solve_s, iters, cert, st,
                         [attempt], {"setup_s": setup_s, **info})
