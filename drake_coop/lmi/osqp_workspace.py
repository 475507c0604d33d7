"""A persistent OSQP workspace behind a MathematicalProgram: set up once, updated in place.

Drake's ``OsqpSolver`` converts the program and redoes OSQP's setup (scaling, the symbolic and
numeric factorization of the KKT matrix) on every ``Solve``, and warm-starts only the primal.
:class:`OsqpWorkspace` reads the program's QP data once -- quadratic and linear costs, linear
equality and inequality constraints, bounding boxes -- builds one ``osqp.OSQP`` workspace, and on
every :meth:`OsqpWorkspace.solve` re-reads the bindings' evaluators (after ``UpdateCoefficients``,
``UpdateLowerBound``, ``set_bounds`` ...), passes OSQP only what changed (``q``, ``l``, ``u``, the
values of ``P`` and ``A`` on their fixed sparsity pattern), and warm-starts primal *and* dual
from the previous solution. The program stays the model: the workspace never changes it.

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

import contextlib
import time
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from drake_coop.errors import DimensionError, OptionError, SolverUnavailableError
from drake_coop.lmi.qp_data import QpData

__all__ = ["OsqpSettings", "OsqpResult", "OsqpWorkspace"]

HessianPattern = Literal["dense", "nonzero"]
PatternPolicy = Literal["raise", "rebuild"]


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings of an :class:`OsqpWorkspace` (OSQP's own names and defaults, except polishing).

    Attributes
    ----------
    eps_abs, eps_rel : float
        Absolute and relative tolerance.
    max_iter : int
    polishing : bool
        Polish the ADMM solution (an active-set step: the solution to the active constraints).
    polish_refine_iter : int
        Iterative refinement steps of the polished solution.
    scaling : int
        Ruiz equilibration passes.
    adaptive_rho_interval : int
        Iterations between rho adaptations (0: OSQP's automatic choice).
    check_termination : int
        Iterations between termination tests.
    rho, sigma, alpha : float
        ADMM step, regularization and relaxation.
    warm_start : bool
        Start every solve from the previous primal and dual solution (cold from zero if False).
    hessian_pattern : {"dense", "nonzero"}
        ``P``'s pattern: every upper-triangle entry of each quadratic cost, or its nonzeros at
        set-up.
    on_pattern_change : {"raise", "rebuild"}
        What a change of sparsity pattern does.
    time_limit : float
        Seconds per solve (OSQP's default: none).
    polish_retries : int
        When polishing fails, continue ADMM from its last iterate with the tolerances times
        ``retry_factor`` and polish again, up to this many times (not when the residuals already
        meet the tighter tolerance: polishing then fails only because the ADMM point is as
        good). A warm-started solve meets the tolerance sooner, from an iterate whose guess of the
        active set can be wrong; polishing then fails and the ADMM point is returned, as
        inaccurate as the tolerance allows.
    retry_factor : float
        Tolerance factor of each retry, in (0, 1).
    """

    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    max_iter: int = 10000
    polishing: bool = True
    polish_refine_iter: int = 3
    scaling: int = 10
    adaptive_rho_interval: int = 0
    check_termination: int = 25
    rho: float = 0.1
    sigma: float = 1e-6
    alpha: float = 1.6
    warm_start: bool = True
    hessian_pattern: HessianPattern = "dense"
    on_pattern_change: PatternPolicy = "raise"
    time_limit: float = 1e10
    polish_retries: int = 0
    retry_factor: float = 0.1

    def __post_init__(self):
        for name, kind in (("hessian_pattern", HessianPattern), ("on_pattern_change", PatternPolicy)):
            if getattr(self, name) not in get_args(kind):
                raise OptionError(f"OsqpSettings.{name} = {getattr(self, name)!r}: expected one of {get_args(kind)}")
        if not (0 < self.retry_factor < 1 and self.polish_retries >= 0):
            raise OptionError(f"OsqpSettings: retry_factor must be in (0, 1) and polish_retries >= 0, got "
                              f"{self.retry_factor}, {self.polish_retries}")
        if not (self.eps_abs >= 0 and self.eps_rel >= 0 and self.max_iter >= 1):
            raise OptionError(f"OsqpSettings: eps_abs, eps_rel must be >= 0 and max_iter >= 1, got "
                              f"{self.eps_abs}, {self.eps_rel}, {self.max_iter}")

    def osqp_kwargs(self) -> dict:
        """The settings as keyword arguments of ``osqp.OSQP.setup``."""
        return {"eps_abs": self.eps_abs, "eps_rel": self.eps_rel, "max_iter": int(self.max_iter),
                "polishing": bool(self.polishing), "polish_refine_iter": int(self.polish_refine_iter),
                "scaling": int(self.scaling), "adaptive_rho_interval": int(self.adaptive_rho_interval),
                "check_termination": int(self.check_termination), "rho": self.rho, "sigma": self.sigma,
                "alpha": self.alpha, "warm_starting": bool(self.warm_start), "time_limit": self.time_limit,
                "verbose": False}


@dataclass(frozen=True)
class OsqpResult:
    """One :meth:`OsqpWorkspace.solve`.

    Attributes
    ----------
    x : numpy.ndarray
        The solution in the program's decision-variable order (``value`` picks variables); OSQP's
        last iterate when not ``success``.
    y : numpy.ndarray
        OSQP's dual solution, one entry per row of ``A`` (see the module docstring).
    status : str
        OSQP's status (``"solved"``, ``"solved inaccurate"``, ``"primal infeasible"`` ...).
    success : bool
        Solved (or solved inaccurate, as Drake's ``OsqpSolver`` counts it).
    iterations : int
    objective : float
        The program's cost at ``x``, constant terms included.
    polished : bool
        Polishing succeeded.
    polish_status : int
        OSQP's polishing status: 1 succeeded, 0 not performed (e.g. no active constraint), < 0
        failed.
    solve_s, setup_s, update_s : float
        Wall time of OSQP's solve (polishing and retries included), of a (re)build in this call (0
        if none) and of reading the bindings and updating the workspace.
    osqp_update_s : float
        The part of ``update_s`` inside OSQP (its update calls: rescaling and refactorization).
    rebuilt : bool
        The workspace was rebuilt in this call (a pattern change under ``"rebuild"``).
    """

    x: np.ndarray
    y: np.ndarray
    status: str
    success: bool
    iterations: int
    objective: float
    polished: bool
    polish_status: int
    solve_s: float
    setup_s: float
    update_s: float
    osqp_update_s: float
    rebuilt: bool
    _prog: object = None

    def value(self, variables) -> np.ndarray:
        """The solution of ``variables`` (a Variable or an array of them), in their shape."""
        v = np.asarray(variables, dtype=object)
        return self.x[self._prog.FindDecisionVariableIndices(v.ravel())].reshape(v.shape)


def _same(a, b) -> bool:
    """Bitwise equal arrays of the same size (a memory comparison that stops at the first
    difference; a -0.0 for a 0.0 counts as a change, which only costs an update)."""
    return a.tobytes() == b.tobytes()


class _Silent:
    """A stdout that drops what OSQP prints regardless of ``verbose``."""

    def write(self, text):
        return len(text)

    def flush(self):
        pass


_SILENT = _Silent()


class OsqpWorkspace:
    """One OSQP workspace for a QP held in a MathematicalProgram (see the module docstring).

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
        A convex QP. Its bindings may be updated in place between solves; adding or removing
        costs, constraints or variables needs :meth:`rebuild`.
    settings : OsqpSettings, optional
    variable_scale : array_like (num_vars,), optional
        Positive scale ``s``: OSQP solves in ``z = x / s``; results are in ``x``.

    Attributes
    ----------
    n_setups : int
        OSQP set-ups so far (1 + rebuilds).
    """

    def __init__(self, prog, settings: OsqpSettings | None = None, variable_scale=None):
        try:
            import osqp
        except ImportError as exc:                      # pragma: no cover - osqp is a dependency
            raise SolverUnavailableError("OsqpWorkspace needs the osqp package (pip install 'osqp>=1.0')") from exc
        self._osqp = osqp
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
        self.rebuild()

    def rebuild(self) -> float:
        """Read the program's structure again and set OSQP up anew; returns the seconds taken.

        The last solution stays the warm start when the sizes still fit."""
        t0 = time.perf_counter()
        self._qp = qp = QpData(self.prog, self.settings.hessian_pattern)
        if qp.n != self.variable_scale.size:
            raise DimensionError(f"OsqpWorkspace: the program has {qp.n} variables now, variable_scale "
                                 f"{self.variable_scale.size}")
        s = self.variable_scale
        self._p_fac = s[qp.P_pattern.indices] * np.repeat(s, np.diff(qp.P_pattern.indptr))
        self._a_fac = np.repeat(s, np.diff(qp.A_pattern.indptr))
        self._unit = bool(np.all(s == 1.0))
        self._data = d = qp.read()
        Ps, As = qp.P_pattern.copy(), qp.A_pattern.copy()
        Ps.data, As.data = d.P * self._p_fac, d.A * self._a_fac
        self._solver = self._osqp.OSQP(algebra="builtin")   # QDLDL on the CPU (no probing for others)
        self._solver.setup(Ps, d.q * s, As, d.l, d.u, **self.settings.osqp_kwargs())
        self.n_setups += 1
        if self._x is not None and self._x.size != qp.n:
            self._x = None
        if self._y is not None and self._y.size != qp.m:
            self._y = None
        return time.perf_counter() - t0

    def reset_warm_start(self) -> None:
        """Start the next solve from zero, primal and dual (as a fresh workspace would)."""
        self._x, self._y = np.zeros(self._qp.n), np.zeros(self._qp.m)

    @property
    def last_dual(self):
        """The dual solution of the last successful solve (None before it)."""
        return self._y

    @property
    def num_rows(self) -> int:
        """Rows of OSQP's ``A`` (linear constraints, then bounded variables)."""
        return self._qp.m

    def solve(self, x0=None, y0=None) -> OsqpResult:
        """Re-read the bindings, update the workspace in place and solve.

        Parameters
        ----------
        x0 : array_like (num_vars,), optional
            Primal warm start (default: the previous solution, when ``settings.warm_start``).
        y0 : array_like (num_rows,), optional
            Dual warm start (default: the previous dual solution).
        """
        t0 = time.perf_counter()
        rebuilt, setup_s, self._osqp_update_s = False, 0.0, 0.0
        if QpData.structure_counts(self.prog) != self._qp.counts:
            if self.settings.on_pattern_change == "raise":
                raise DimensionError("OsqpWorkspace: costs, constraints or variables were added to the program "
                                     "after the workspace was built; call rebuild()")
            setup_s, rebuilt = self.rebuild(), True
        else:
            values = self._read()
            if values is None:
                setup_s, rebuilt = self.rebuild(), True
            else:
                self._update(values)
        self._warm_start(x0, y0)
        t2 = time.perf_counter()
        res, iterations, retries = self._run()
        solve_s = time.perf_counter() - t2
        info = res.info
        s = self.variable_scale
        ok = info.status_val in (1, 2)                  # OSQP_SOLVED, OSQP_SOLVED_INACCURATE
        x, y = np.asarray(res.x, float) * s, np.array(res.y, float)
        if ok:
            self._x, self._y = x.copy(), y.copy()
        objective = float(info.obj_val) + self._data.constant if ok else float("nan")
        return OsqpResult(x, y, str(info.status), bool(ok), iterations, objective, info.status_polish == 1,
                          int(info.status_polish), solve_s, setup_s, t2 - t0 - setup_s,
                          self._osqp_update_s, rebuilt, self.prog)

    def _run(self):
        """OSQP's solve, retried from its own iterate at tighter tolerances while polishing fails
        (``settings.polish_retries``); ``(result, total iterations, retries)``."""
        st = self.settings
        with contextlib.redirect_stdout(_SILENT):         # "Polishing not needed" ignores verbose
            res = self._solver.solve(raise_error=False)
            iterations, k = int(res.info.iter), 0
            while st.polishing and res.info.status_polish < 0 and k < st.polish_retries:
                f = st.retry_factor ** (k + 1)
                if max(res.info.prim_res, res.info.dual_res) <= st.eps_abs * f:
                    break                               # as accurate as a retry would stop at
                k += 1
                self._solver.update_settings(eps_abs=st.eps_abs * f, eps_rel=st.eps_rel * f)
                self._solver.warm_start(x=np.array(res.x), y=np.array(res.y))
                res = self._solver.solve(raise_error=False)
                iterations += int(res.info.iter)
            if k:
                self._solver.update_settings(eps_abs=st.eps_abs, eps_rel=st.eps_rel)
        return res, iterations, k

    def _read(self):
        """The bindings' values, or None (an error under ``"raise"``) when they left the set-up's
        patterns."""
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

    def _update(self, d) -> None:
        """Pass OSQP what differs from the data it holds (vectors; matrix values on the pattern)."""
        d0, s, kw, unit = self._data, self.variable_scale, {}, self._unit
        if not _same(d.q, d0.q):
            kw["q"] = d.q if unit else d.q * s
        if not (_same(d.l, d0.l) and _same(d.u, d0.u)):
            kw["l"], kw["u"] = d.l, d.u
        if not _same(d.P, d0.P):
            kw["Px"] = d.P if unit else d.P * self._p_fac
        if not _same(d.A, d0.A):
            kw["Ax"] = d.A if unit else d.A * self._a_fac
        if kw:
            t0 = time.perf_counter()
            self._solver.update(**kw)
            self._osqp_update_s = time.perf_counter() - t0
        self._data = d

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
            self._solver.warm_start(x=None if x is None else x / self.variable_scale, y=y)
