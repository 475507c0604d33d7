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

Updates. A QP class may change the program's bindings directly (the workspace then re-reads every
binding on each solve) or through :meth:`QpSolver.update_linear_constraint`,
:meth:`QpSolver.update_quadratic_cost` and :meth:`QpSolver.set_bounds`. With the option
``defer_program_writes`` (workspace only) those go to the workspaces' data alone (OsqpSettings
``reread = False``, ``defer_program_writes``, ``check_structure = False``): nothing is converted for
the program nor read back from it on a solve; each slot's workspace takes the updates made since
its last solve when it solves next, and :meth:`QpSolver.sync_program` writes the latest values into
the program's bindings (it then holds exactly the QP last given to OSQP; a new slot's workspace
reads the program after it). Without the option the update methods write the bindings at once.

Every solve appends a :class:`QpTiming` to ``timings`` (wall and thread-CPU time of the call and of
the update methods called since the previous solve, the solver's own time, iterations), which the
walking benchmark reads.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import OptionError
from drake_coop.lmi.osqp_updates import update_linear_coefficients

__all__ = ["QpSolver", "QpSolve", "QpTiming", "QP_BACKENDS"]

QP_BACKENDS = ("workspace", "drake")
#: options of the workspace that Drake's OsqpSolver does not have
_WORKSPACE_ONLY = ("polish_retries", "hessian_pattern", "defer_program_writes")


@dataclass(frozen=True)
class QpTiming:
    """One solve: ``size`` (a horizon or another label of the program), ``wall_ms`` and ``cpu_ms`` of
    the call (with the update methods since the previous solve), ``solver_ms`` (OSQP's solve with
    polishing; Drake: the whole ``Solve``), ``update_ms`` (the update methods, reading the bindings
    and updating the workspace; Drake: the update methods), ``iterations``,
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
        tolerances and polishes again, up to this many times); ``defer_program_writes`` (workspace
        only: the update methods write the workspaces' data alone, see the module docstring).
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
        self.deferred = backend == "workspace" and bool(self.options.get("defer_program_writes", False))
        # deferred updates: per binding (its evaluator's id) (binding, method, arguments, version, evaluator);
        # the version each slot's workspace and the program hold; time spent in the update methods
        self._latest, self._version, self._seen, self._synced = {}, 0, {}, 0
        self._upd_wall = self._upd_cpu = 0.0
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
                                    hessian_pattern=o.get("hessian_pattern", "nonzero"),
                                    reread=not self.deferred, defer_program_writes=self.deferred,
                                    check_structure=not self.deferred)
            scale = None
            if self.variable_scale is not None:
                scale = np.ones(self.prog.num_vars())
                scale[self._idx] = self.variable_scale
            self.sync_program()                         # the workspace reads the latest values
            ws = self._slots[slot] = OsqpWorkspace(self.prog, settings, variable_scale=scale)
            self._seen[slot] = self._version
        elif self._seen[slot] < self._version:          # the updates since this slot's last solve
            seen = self._seen[slot]
            for binding, method, args, version, _ in self._latest.values():
                if version > seen:
                    getattr(ws, method)(binding, *args)
            self._seen[slot] = self._version
        return ws

    def _record(self, binding, method: str, args: tuple, t0: float, c0: float) -> None:
        """Apply or keep one update (see the module docstring); its time counts to the next solve."""
        if self.deferred:                   # (the evaluator kept: pybind returns the same object for it)
            self._version += 1
            e = binding.evaluator()
            self._latest[id(e)] = (binding, method, args, self._version, e)
        else:
            _write_binding(binding, method, args)
        self._upd_wall += time.perf_counter() - t0
        self._upd_cpu += time.thread_time() - c0

    def update_linear_constraint(self, binding, A, lb, ub) -> None:
        """``binding.evaluator().UpdateCoefficients(A, lb, ub)`` (A: a scipy CSC matrix on the pattern
        of the matrix the binding held when the workspaces were built, for a deferred write), deferred
        under ``defer_program_writes``. The arrays are kept, not copied: pass new ones each time."""
        t0, c0 = time.perf_counter(), time.thread_time()
        self._record(binding, "update_linear_constraint", (A, lb, ub), t0, c0)

    def update_quadratic_cost(self, binding, Q, b, is_convex: bool = True) -> None:
        """``binding.evaluator().UpdateCoefficients(Q, b, c, is_convex)`` with its constant ``c``
        kept; ``Q=None``: the Hessian it holds stays (OSQP is given ``q`` alone)."""
        t0, c0 = time.perf_counter(), time.thread_time()
        self._record(binding, "update_quadratic_cost", (Q, b, binding.evaluator().c(), is_convex), t0, c0)

    def set_bounds(self, binding, lb, ub) -> None:
        """``binding.evaluator().set_bounds(lb, ub)`` of a bounding box, deferred under
        ``defer_program_writes``."""
        t0, c0 = time.perf_counter(), time.thread_time()
        self._record(binding, "set_bounds", (lb, ub), t0, c0)

    def sync_program(self) -> None:
        """Write the deferred updates not yet in the program into its bindings (a no-op otherwise)."""
        for binding, method, args, version, _ in self._latest.values():
            if version > self._synced:
                _write_binding(binding, method, args)
        self._synced = self._version

    def solve(self, slot=None, timings: list | None = None, x0=None, y0=None) -> QpSolve:
        """Solve the program as its bindings are now; ``slot`` names the warm start (workspace backend).
        ``x0``: a primal warm start for ``variables`` (the other variables start from zero) instead of
        the slot's last solution; ``y0``: with ``x0``, the dual start (OSQP's rows, as
        ``QpSolve.y``; None: zero; ``"slot"``: the slot's last dual solution). The
        :class:`QpTiming` is appended to ``timings`` if given."""
        t0, c0 = time.perf_counter(), time.thread_time()
        uw, uc = 1e3 * self._upd_wall, 1e3 * self._upd_cpu
        self._upd_wall = self._upd_cpu = 0.0
        if self.backend == "drake":
            res = self._solver.Solve(self.prog, None, self._opts)
            wall, cpu = 1e3 * (time.perf_counter() - t0), 1e3 * (time.thread_time() - c0)
            ok = bool(res.is_success())
            x = np.asarray(res.GetSolution(self.variables), float)
            status, iters = str(res.get_solution_result()), int(res.get_solver_details().iter)
            objective = float(res.get_optimal_cost()) if ok else float("nan")
            timing = QpTiming(self.size, wall + uw, cpu + uc, wall, uw, iters)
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
            timing = QpTiming(self.size, wall + uw, cpu + uc, 1e3 * r.solve_s, 1e3 * r.update_s + uw, iters, setup)
        if timings is not None:
            timings.append(timing)
        return QpSolve(x, ok, status, iters, objective, timing, dual)


def _write_binding(binding, method: str, args: tuple) -> None:
    """One update of :class:`QpSolver` written into the program's binding."""
    e = binding.evaluator()
    if method == "update_linear_constraint":
        update_linear_coefficients(e, *args)
    elif method == "set_bounds":
        e.set_bounds(*args)
    else:
        Q, b, c, is_convex = args
        e.UpdateCoefficients(e.Q() if Q is None else Q, b, c, is_convex)
