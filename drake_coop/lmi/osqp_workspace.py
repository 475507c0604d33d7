"""A persistent OSQP workspace behind a MathematicalProgram: set up once, updated in place.

Drake's ``OsqpSolver`` converts the program and redoes OSQP's setup (scaling, the symbolic and
numeric factorization of the KKT matrix) on every ``Solve``, and warm-starts only the primal.
:class:`OsqpWorkspace` reads the program's QP data once -- quadratic and linear costs, linear
equality and inequality constraints, bounding boxes -- builds one OSQP workspace (the osqp package's
compiled solver, called through :class:`~drake_coop.lmi.osqp_native.NativeOsqp`), and on
every :meth:`OsqpWorkspace.solve` re-reads the bindings' evaluators (after ``UpdateCoefficients``,
``UpdateLowerBound``, ``set_bounds`` ...), passes OSQP only what changed (``q``, ``l``, ``u``, the
values of ``P`` and ``A`` on their fixed sparsity pattern), and warm-starts primal *and* dual
from the previous solution. The program stays the model: the workspace changes it only in its
update methods (:mod:`~drake_coop.lmi.osqp_updates`), which write the binding and OSQP's data
together (the binding at :meth:`OsqpWorkspace.sync_program` under
``OsqpSettings.defer_program_writes``; a constraint matrix may be given lazily). With ``screened``
row groups it solves each QP first without them (:mod:`~drake_coop.lmi.osqp_screen`; exact).

The data OSQP receives is the program's QP ``min 0.5 x^T P x + q^T x  s.t.  l <= A x <= u`` with
``P`` the sum of the quadratic costs' Hessians (upper triangle), ``A`` the linear constraints (in
the order of ``linear_constraints()``, then ``linear_equality_constraints()``) and one identity
row per variable that a bounding box bounds (the tightest bounds of all boxes on it). An optional
``variable_scale`` ``s`` solves in ``z = x / s`` (exact: ``P -> S P S``, ``q -> S q``,
``A -> A S``), which helps OSQP when the curvature of the variables spans orders of magnitude.

Sparsity: the pattern of ``A`` is the stored pattern of each constraint's sparse matrix (Drake
keeps explicit zeros); Drake stores a quadratic cost's Hessian dense, so by default every entry of
its upper triangle is in ``P``'s pattern (``hessian_pattern="nonzero"`` keeps only the nonzeros
at set-up). A later change of pattern -- a nonzero outside it, another number of rows, and for a
constraint read sparse also a dropped entry -- is refused with a
:class:`~drake_coop.errors.DimensionError` (``on_pattern_change="raise"``), or rebuilds the
workspace, reported in the result (``"rebuild"``); :meth:`OsqpWorkspace.rebuild` does it
explicitly. (A small constraint matrix is read dense, a copy cheaper than pybind's conversion to
scipy; an entry it no longer stores is then passed as an explicit zero: exact, and a rebuild drops
it.) Anything but a convex QP (other costs or constraints, integer variables, a
non-convex Hessian) is refused with an :class:`~drake_coop.errors.OptionError` naming it.

Examples
--------
>>> import numpy as np
>>> from pydrake.solvers import MathematicalProgram
>>> prog = MathematicalProgram()
>>> x = prog.NewContinuousVariables(2, "x")
>>> cost = prog.AddQuadraticCost(np.diag([2.0, 4.0]), np.array([-2.0, 0.0]), x, is_convex=True)
>>> box = prog.AddBoundingBoxConstraint(-0.5, 0.5, x)
>>> ws = OsqpWorkspace(prog, OsqpSettings(eps_abs=1e-8, eps_rel=1e-8))
>>> r = ws.solve()
>>> r.success, np.round(r.value(x), 6).tolist()
(True, [0.5, 0.0])
>>> box.evaluator().set_bounds(np.array([-2.0, -2.0]), np.array([2.0, 2.0]))   # in place
>>> r = ws.solve()                                      # only l and u passed to OSQP
>>> np.round(r.value(x), 6).tolist(), r.rebuilt
([1.0, 0.0], False)
"""

from __future__ import annotations

import time

import numpy as np

from drake_coop.errors import DimensionError, SolverUnavailableError
from drake_coop.lmi.osqp_native import NativeOsqp, solve_polished
from drake_coop.lmi.osqp_screen import RowScreen
from drake_coop.lmi.osqp_updates import WorkspaceUpdates
from drake_coop.lmi.osqp_settings import OsqpResult, OsqpSettings
from drake_coop.lmi.qp_data import QpData

__all__ = ["OsqpWorkspace"]

def _same(a, b) -> bool:
    """Bitwise equal arrays of the same size (a memory comparison that stops at the first
    difference; a -0.0 for a 0.0 counts as a change, which only costs an update)."""
    return a.tobytes() == b.tobytes()


class OsqpWorkspace(WorkspaceUpdates):
    """One OSQP workspace for a QP held in a MathematicalProgram (see the module docstring).

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
        A convex QP. Its bindings may be updated in place between solves; adding or removing
        costs, constraints or variables needs :meth:`rebuild`.
    settings : OsqpSettings, optional
    variable_scale : array_like (num_vars,), optional
        Positive scale ``s``: OSQP solves in ``z = x / s``; results are in ``x``.
    screened : list of (binding, rows), optional
        Groups of rows screened (:class:`~drake_coop.lmi.osqp_screen.RowScreen`): ``rows`` (local
        indices, None: all) of the linear constraint ``binding``. Level ``j`` leaves groups ``j, j+1,
        ..`` out; each solve starts at the level above the last group active in the last solution
        (the full QP at first and after a rebuild) and moves up while a left-out row is violated
        (exact: a solution that satisfies the rows left out solves the full QP).

    Attributes
    ----------
    n_setups : int
        OSQP set-ups so far (1 + rebuilds).
    screens : list of RowScreen
        The relaxed solvers, one per level below the full QP (empty without ``screened``).
    level : int
        The level the next solve starts at (``len(screens)``: the full QP).
    """

    def __init__(self, prog, settings: OsqpSettings | None = None, variable_scale=None, screened=None):
        try:
            import osqp  # noqa: F401
        except ImportError as exc:                      # pragma: no cover - osqp is a dependency
            raise SolverUnavailableError("OsqpWorkspace needs the osqp package (pip install 'osqp>=1.0')") from exc
        self.prog = prog
        self.settings = OsqpSettings() if settings is None else settings
        n = prog.num_vars()
        s = np.ones(n) if variable_scale is None else np.asarray(variable_scale, float)
        if s.shape != (n,) or not np.all(np.isfinite(s)) or not np.all(s > 0):
            raise DimensionError(f"OsqpWorkspace: variable_scale must be {n} finite positive entries, got shape "
                                 f"{s.shape}")
        self.variable_scale = s
        self.n_setups = 0
        self._x = self._y = None
        self._pending = set()                   # bindings whose write awaits sync_program
        self._lazy = {}                         # linear constraint -> (matrix callable, product callable)
        self._equality = {}                     # id(binding) -> (binding, is an equality): once per binding
        self._screened, self.screens, self.level, self._counts = list(screened or []), [], 0, []
        self.rebuild()

    def rebuild(self) -> float:
        """Read the program's structure again and set OSQP up anew; returns the seconds taken.

        The last solution stays the warm start when the sizes still fit."""
        t0 = time.perf_counter()
        self.sync_program()
        self._qp = qp = QpData(self.prog, self.settings.hessian_pattern)
        if qp.n != self.variable_scale.size:
            raise DimensionError(f"OsqpWorkspace: the program has {qp.n} variables now, variable_scale "
                                 f"{self.variable_scale.size}")
        s = self.variable_scale
        self._p_fac = s[qp.P_pattern.indices] * np.repeat(s, np.diff(qp.P_pattern.indptr))
        self._a_fac = np.repeat(s, np.diff(qp.A_pattern.indptr))
        self._unit = bool(np.all(s == 1.0))
        self._data = d = qp.read()
        self._dirty, self._need_read = set(), False
        Ps, As = qp.P_pattern.copy(), qp.A_pattern.copy()
        Ps.data, As.data = d.P * self._p_fac, d.A * self._a_fac
        self._solver = NativeOsqp(Ps, d.q * s, As, d.l, d.u, **self.settings.osqp_kwargs())   # QDLDL
        self._full_pending = set()              # data keys not yet passed to the full solver
        self._vars_in_order = [v.size == qp.n and bool(np.all(v == np.arange(qp.n))) for v in qp.constraint_variables]
        self._group = np.full(qp.m, -1)
        for g, (b, local) in enumerate(self._screened):
            where = qp.locate(b)
            if where is None or where[0] != "cons":
                raise DimensionError(f"OsqpWorkspace: screened group {g} is not a linear constraint of the program")
            rows = np.arange(qp.row_offsets[where[1]], qp.row_offsets[where[1] + 1])
            self._group[rows if local is None else rows[np.asarray(local, int)]] = g
        self._keeps = [{k for k in range(len(qp.row_offsets) - 1)
                        if np.any(self._group[qp.row_offsets[k]:qp.row_offsets[k + 1]] < j)} for j in range(len(self._screened))]
        owner_k, owner_i = np.full(qp.A_pattern.nnz, -1), np.zeros(qp.A_pattern.nnz, np.intp)
        for k in range(len(qp.row_offsets) - 1):
            owner_k[qp.constraint_entries(k)], owner_i[qp.constraint_entries(k)] = k, np.arange(qp.constraint_entries(k).size)
        self._counts = [(a + sc.accepted, r + sc.rejected) for (a, r), sc in zip(self._counts, self.screens)] or \
            [(0, 0)] * len(self._screened)
        kw = self.settings.osqp_kwargs()
        kw0 = {**kw, "check_termination": self.settings.screen_check_termination or kw["check_termination"]}
        self.screens = [RowScreen(qp.A_pattern, np.flatnonzero(self._group >= j), qp.P_pattern, Ps.data, d.q * s,
                                  As.data, d.l, d.u, **(kw0 if j == 0 else kw)) for j in range(len(self._screened))]
        # per level and kept constraint: (positions in the relaxed A's data, the constraint's entries)
        self._partial = [{k: (np.flatnonzero(owner_k[sc.a_keep] == k), owner_i[sc.a_keep[owner_k[sc.a_keep] == k]])
                          for k in keep} for sc, keep in zip(self.screens, self._keeps)]
        self.level = len(self.screens)          # the full QP first (nothing known of the active rows)
        self.n_setups += 1
        if self._x is not None and self._x.size != qp.n:
            self._x = None
        if self._y is not None and self._y.size != qp.m:
            self._y = None
        return time.perf_counter() - t0

    @property
    def screen_counts(self) -> list:
        """``(accepted, rejected)`` relaxed solutions per level since construction (rebuilds included)."""
        return [(a + sc.accepted, r + sc.rejected) for (a, r), sc in zip(self._counts, self.screens)]

    def reset_warm_start(self) -> None:
        """Start the next solve from zero, primal and dual (as a fresh workspace would)."""
        self._x, self._y = np.zeros(self._qp.n), np.zeros(self._qp.m)
        self.level = len(self.screens)

    @property
    def last_dual(self):
        """The dual solution of the last successful solve (None before it)."""
        return self._y

    @property
    def num_rows(self) -> int:
        """Rows of OSQP's ``A`` (linear constraints, then bounded variables)."""
        return self._qp.m

    def solve(self, x0=None, y0=None) -> OsqpResult:
        """Re-read the bindings (or take what the update methods wrote, ``settings.reread = False``),
        update the workspace in place and solve.

        Parameters
        ----------
        x0 : array_like (num_vars,), optional
            Primal warm start (default: the previous solution, when ``settings.warm_start``).
        y0 : array_like (num_rows,), optional
            Dual warm start (default: the previous dual solution).
        """
        t0 = time.perf_counter()
        rebuilt, setup_s, self._osqp_update_s = False, 0.0, 0.0
        if (QpData.structure_counts(self.prog) != self._qp.counts if self.settings.check_structure
                else self.prog.num_vars() != self._qp.n):
            if self.settings.on_pattern_change == "raise":
                raise DimensionError("OsqpWorkspace: costs, constraints or variables were added to the program "
                                     "after the workspace was built; call rebuild()")
            setup_s, rebuilt = self.rebuild(), True
        elif self.settings.reread or self._need_read:
            values = self._read()
            if values is None:
                setup_s, rebuilt = self.rebuild(), True
            else:                       # after in-place writes, _data is not what OSQP holds: pass all
                self._update(values, everything=self._need_read)
        else:
            self._update(self._data, self._dirty)
        self._dirty, self._need_read = set(), False
        t2 = time.perf_counter()
        level, iterations, info = (len(self.screens) if rebuilt else self.level), 0, None
        while level < len(self.screens):
            x = self._x if x0 is None else np.asarray(x0, float)
            y = self._y if y0 is None else np.asarray(y0, float)
            part = [(pos, self._lazy[k][0](local)) for k, (pos, local) in self._partial[level].items()
                    if k in self._lazy]                 # the kept entries of a lazy matrix, evaluated
            info, x, y, it, violated, upd_s = self.screens[level].solve(self._data, self._p_fac, self._a_fac,
                                                                        self.variable_scale, x, y, self.settings,
                                                                        self._unit, self._covered_rows(not self._unit),
                                                                        part)
            iterations, self._osqp_update_s = iterations + it, self._osqp_update_s + upd_s
            if violated is None:
                break
            x0, y0 = x, y                               # the next level up, from this solution
            level = max(level + 1, int(self._group[violated].max()) + 1)
        if level == len(self.screens):
            self._pass_full(self._full_pending)
            self._warm_start(x0, y0)
            info, it, retries = solve_polished(self._solver, self.settings)
            iterations += it
            x, y = self._solver.x(), self._solver.y()
        if self.screens:                                # next: above the last group active now
            if info.status_val not in (1, 2):
                self.level = len(self.screens)
            elif level > 0:                             # (accepted at level 0: no screened row active)
                self.level = int(self._group[y != 0].max(initial=-1)) + 1
            else:
                self.level = 0
        solve_s = time.perf_counter() - t2
        s = self.variable_scale
        ok = info.status_val in (1, 2)                  # OSQP_SOLVED, OSQP_SOLVED_INACCURATE
        if not self._unit:
            x *= s
        if ok:
            self._x, self._y = x.copy(), y.copy()
        objective = float(info.obj_val) + self._data.constant if ok else float("nan")
        return OsqpResult(x, y, str(info.status), bool(ok), iterations, objective, info.status_polish == 1,
                          int(info.status_polish), solve_s, setup_s, t2 - t0 - setup_s,
                          self._osqp_update_s, rebuilt, self.prog)

    def _read(self):
        """The bindings' values, or None (an error under ``"raise"``) when they left the set-up's
        patterns."""
        self.sync_program()
        try:
            values = self._qp.read()
            if self.settings.hessian_pattern == "nonzero" and self._qp.hessian_outside_pattern():
                raise DimensionError("QpData: a quadratic cost has a nonzero outside the Hessian pattern of the set-up")
        except DimensionError as exc:
            if self.settings.on_pattern_change == "raise":
                raise DimensionError(f"OsqpWorkspace: {exc}; call rebuild() or use on_pattern_change='rebuild'") \
                    from None
            return None
        return values

    def _update(self, d, keys=None, everything=False) -> None:
        """Pass OSQP what differs from the data it holds (vectors; matrix values on the pattern), or
        the parts named in ``keys`` ("q", "lu", "P", "A"), or everything."""
        d0 = self._data
        if keys is None:
            keys = {"q", "lu", "P", "A"} if everything else {k for k, same in (
                ("q", _same(d.q, d0.q)), ("lu", _same(d.l, d0.l) and _same(d.u, d0.u)), ("P", _same(d.P, d0.P)),
                ("A", _same(d.A, d0.A))) if not same}
        self._data = d
        self._full_pending |= set(keys)
        for sc in self.screens:                 # the relaxed solvers take them at their next solve
            sc.pending |= set(keys)
        if self.level == len(self.screens):
            self._pass_full(self._full_pending)

    def _pass_full(self, keys) -> None:
        """Pass the full solver the parts ``keys`` of the current data (lazy matrices evaluated)."""
        self._materialize()
        keys = keys | self._full_pending
        d, s, kw, unit = self._data, self.variable_scale, {}, self._unit
        if "q" in keys:
            kw["q"] = d.q if unit else d.q * s
        if "lu" in keys:
            kw["l"], kw["u"] = d.l, d.u
        if "P" in keys:
            kw["Px"] = d.P if unit else d.P * self._p_fac
        if "A" in keys:
            kw["Ax"] = d.A if unit else d.A * self._a_fac
        if kw:
            t0 = time.perf_counter()
            self._solver.update(**kw)
            self._osqp_update_s += time.perf_counter() - t0
        self._full_pending = set()

    def _warm_start(self, x0, y0) -> None:
        if not self.settings.warm_start and x0 is None and y0 is None:
            return
        x = self._x if x0 is None else np.asarray(x0, float)
        y = self._y if y0 is None else np.asarray(y0, float)
        if x is not None and x.shape != (self._qp.n,):
            raise DimensionError(f"OsqpWorkspace.solve: x0 must have {self._qp.n} entries, got {x.shape}")
        if y is not None and y.shape != (self._qp.m,):
            raise DimensionError(f"OsqpWorkspace.solve: y0 must have {self._qp.m} entries, got {y.shape}")
        if x is not None or y is not None:
            self._solver.warm_start(None if x is None else (x if self._unit else x / self.variable_scale), y)
