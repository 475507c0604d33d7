"""How the biped's QPs are solved: a persistent OSQP workspace per program, or Drake's OsqpSolver.

The contact, swing and force QPs of 6.3 are MathematicalPrograms built once and updated in place
(``UpdateCoefficients``, ``set_bounds``). :class:`QpSolver` solves one such program either

- ``"workspace"`` (default): through :class:`drake_coop.lmi.osqp_workspace.OsqpWorkspace`, OSQP set
  up once and updated in place (q, l, u, matrix values), warm-started primal and dual from the
  previous solve of the same *slot* (the force QP keeps one slot per stance leg, so a step
  warm-starts from the last step on the same leg, whose agent matrices it shares); or
- ``"drake"``: Drake's ``OsqpSolver``, which converts the program and sets OSQP up anew on every
  ``Solve`` and warm-starts the primal only (the path before the workspace; kept for comparison).

The workspace keeps only the Hessian's nonzeros (``hessian_pattern="nonzero"``): the three QPs'
Hessians are fixed once their program is built (only linear terms and constraint values change),
and Drake stores a quadratic cost's Hessian dense, so the default pattern would hand OSQP all
13695 upper-triangle entries of the force QP at N = 6 instead of its 189 nonzeros (OSQP's
polishing factorization then dominates the solve).

Every solve appends a :class:`QpTiming` to ``timings`` (wall and thread-CPU time of the call, the
solver's own time, iterations), which the walking benchmark reads.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import OptionError

__all__ = ["QpSolver", "QpSolve", "QpTiming", "QP_BACKENDS"]

QP_BACKENDS = ("workspace", "drake")
#: options of the workspace that Drake's OsqpSolver does not have
_WORKSPACE_ONLY = ("polish_retries", "hessian_pattern")


@dataclass(frozen=True)
class QpTiming:
    """One solve: ``size`` (a horizon or another label of the program), ``wall_ms`` and ``cpu_ms`` of
    the call, ``solver_ms`` (OSQP's solve with polishing; Drake: the whole ``Solve``),
    ``update_ms`` (reading the bindings and updating the workspace; 0 for Drake), ``iterations``,
    ``setup_ms``: the part of ``wall_ms`` spent building the slot's workspace (its first solve: the
    program's QP data read and OSQP set up; 0 afterwards and for Drake, which sets up inside every
    solve)."""

    size: int
    wall_ms: float
    cpu_ms: float
    solver_ms: float
    update_ms: float
    iterations: int
    setup_ms: float = 0.0


@dataclass(frozen=True)
class QpSolve:
    """Outcome of :meth:`QpSolver.solve`: the solution of the solver's variables and its status."""

    x: np.ndarray
    success: bool
    status: str
    iterations: int
    objective: float
    timing: QpTiming
    y: np.ndarray | None = None


class QpSolver:
    """Solve one MathematicalProgram (a convex QP) repeatedly (see the module docstring).

    Parameters
    ----------
    prog : MathematicalProgram
    variables : array of Variables
        The variables whose values :meth:`solve` returns, in this order.
    options : dict
        OSQP settings by OSQP's names: ``eps_abs``, ``eps_rel``, ``max_iter``, ``polishing``,
        ``adaptive_rho_interval``, ``rho``, ``scaling``, ``check_termination``, ``polish_refine_iter``;
        ``polish_retries`` (workspace only: when polishing fails, ADMM continues at 10x tighter
        tolerances and polishes again, up to this many times).
    backend : {"workspace", "drake"}
    size : int
        Label recorded in the timings (the program's horizon).
    variable_scale : array (len(variables),), optional
        The workspace solves in ``variables / variable_scale`` (OSQP's data rescaled exactly).
    """

    def __init__(self, prog, variables, options: dict, backend: str = "workspace", size: int = 0, variable_scale=None):
        if backend not in QP_BACKENDS:
            raise OptionError(f"QpSolver: backend must be one of {QP_BACKENDS}, got {backend!r}")
        self.prog, self.variables, self.backend, self.size = prog, variables, backend, int(size)
        self.options = dict(options)
        self.variable_scale = variable_scale
        self._slots = {}
        self._idx = prog.FindDecisionVariableIndices(list(np.asarray(variables).ravel()))
        self._idx = np.asarray(self._idx)
        if backend == "drake":
            from pydrake.solvers import OsqpSolver, SolverOptions

            self._solver, self._opts = OsqpSolver(), SolverOptions()
            for k, v in self.options.items():
                if k not in _WORKSPACE_ONLY:
                    self._opts.SetOption(self._solver.solver_id(), k, v)

    def _workspace(self, slot):
        ws = self._slots.get(slot)
        if ws is None:
            from drake_coop.lmi.osqp_workspace import OsqpSettings, OsqpWorkspace

            o = self.options
            settings = OsqpSettings(eps_abs=o.get("eps_abs", 1e-3), eps_rel=o.get("eps_rel", 1e-3),
                                    max_iter=int(o.get("max_iter", 10000)), polishing=bool(o.get("polishing", True)),
                                    adaptive_rho_interval=int(o.get("adaptive_rho_interval", 0)),
                                    rho=float(o.get("rho", 0.1)), scaling=int(o.get("scaling", 10)),
                                    check_termination=int(o.get("check_termination", 25)),
                                    polish_refine_iter=int(o.get("polish_refine_iter", 3)),
                                    polish_retries=int(o.get("polish_retries", 0)),
                                    hessian_pattern=o.get("hessian_pattern", "nonzero"))
            scale = None
            if self.variable_scale is not None:
                scale = np.ones(self.prog.num_vars())
                scale[self._idx] = self.variable_scale
            ws = self._slots[slot] = OsqpWorkspace(self.prog, settings, variable_scale=scale)
        return ws

    def solve(self, slot=None, timings: list | None = None, x0=None, y0=None) -> QpSolve:
        """Solve the program as its bindings are now; ``slot`` names the warm start (workspace backend).
        ``x0``: a primal warm start for ``variables`` (the other variables start from zero) instead of
        the slot's last solution; ``y0``: with ``x0``, the dual start (OSQP's rows, as
        ``QpSolve.y``; None: zero; ``"slot"``: the slot's last dual solution). The
        :class:`QpTiming` is appended to ``timings`` if given."""
        t0, c0 = time.perf_counter(), time.thread_time()
        if self.backend == "drake":
            res = self._solver.Solve(self.prog, None, self._opts)
            wall, cpu = 1e3 * (time.perf_counter() - t0), 1e3 * (time.thread_time() - c0)
            ok = bool(res.is_success())
            x = np.asarray(res.GetSolution(self.variables), float)
            status, iters = str(res.get_solution_result()), int(res.get_solver_details().iter)
            objective = float(res.get_optimal_cost()) if ok else float("nan")
            timing = QpTiming(self.size, wall, cpu, wall, 0.0, iters)
            dual = None
        else:
            new = slot not in self._slots
            ws = self._workspace(slot)
            setup = 1e3 * (time.perf_counter() - t0) if new else 0.0
            if x0 is None:
                r = ws.solve()
            else:
                x = np.zeros(self.prog.num_vars())
                x[self._idx] = np.asarray(x0, float).ravel()
                if isinstance(y0, str):
                    if y0 != "slot":
                        raise OptionError(f"QpSolver.solve: y0 must be an array, None or 'slot', got {y0!r}")
                    y = None                                # the workspace's last dual
                else:
                    y = np.zeros(ws.num_rows) if y0 is None else np.asarray(y0, float)
                r = ws.solve(x0=x, y0=y)
            wall, cpu = 1e3 * (time.perf_counter() - t0), 1e3 * (time.thread_time() - c0)
            ok, status, iters, objective = r.success, r.status, r.iterations, r.objective
            x, dual = r.x[self._idx], r.y
            timing = QpTiming(self.size, wall, cpu, 1e3 * r.solve_s, 1e3 * r.update_s, iters, setup)
        if timings is not None:
            timings.append(timing)
        return QpSolve(x, ok, status, iters, objective, timing, dual)
