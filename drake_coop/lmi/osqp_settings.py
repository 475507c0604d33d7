"""The settings and the result of an :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace`.

Examples
--------
>>> OsqpSettings(polish_retries=2).osqp_kwargs()["polishing"]
True
>>> OsqpSettings(hessian_pattern="sparse")
Traceback (most recent call last):
...
drake_coop.errors.OptionError: OsqpSettings.hessian_pattern = 'sparse': expected one of ('dense', 'nonzero')
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from drake_coop.errors import OptionError

__all__ = ["OsqpSettings", "OsqpResult"]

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
    reread : bool
        Re-read every binding of the program on each solve, so that changes made to the bindings
        directly are seen. False: the bindings are read at (re)build only, and afterwards the QP
        changes only through the workspace's update methods (``update_quadratic_cost``,
        ``update_linear_constraint``, ``set_bounds``), which update the program's binding and the
        workspace's data together -- for a caller that changes the program only through them.
    defer_program_writes : bool
        With ``reread = False``: :meth:`OsqpWorkspace.update_linear_constraint`,
        :meth:`OsqpWorkspace.set_bounds` and (for a symmetric Hessian)
        :meth:`OsqpWorkspace.update_quadratic_cost` write the workspace's data
        at once but the binding (pybind's conversion of the matrix and Drake's copy, the largest
        part of the update) only at :meth:`OsqpWorkspace.sync_program`, which
        :meth:`OsqpWorkspace.rebuild` calls first; the program then holds exactly what OSQP was
        given. A change made to such a binding directly in between is overwritten.
    check_structure : bool
        On every solve, compare the program's numbers of variables, costs and constraints with
        the set-up's (pybind copies every binding to count them: ~10 us); False: the number of
        variables only, for a caller that rebuilds explicitly whenever it adds a binding.
    screen_check_termination : int
        ``check_termination`` of the lowest screened level's relaxed QP, without any screened row
        (0: the same as the full QP's; its residuals cost little when the screened rows are most
        of ``A``).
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
    reread: bool = True
    defer_program_writes: bool = False
    check_structure: bool = True
    screen_check_termination: int = 0

    def __post_init__(self):
        for name, kind in (("hessian_pattern", HessianPattern), ("on_pattern_change", PatternPolicy)):
            if getattr(self, name) not in get_args(kind):
                raise OptionError(f"OsqpSettings.{name} = {getattr(self, name)!r}: expected one of {get_args(kind)}")
        if not (0 < self.retry_factor < 1 and self.polish_retries >= 0):
            raise OptionError(f"OsqpSettings: retry_factor must be in (0, 1) and polish_retries >= 0, got "
                              f"{self.retry_factor}, {self.polish_retries}")
        if self.screen_check_termination < 0:
            raise OptionError(f"OsqpSettings: screen_check_termination must be >= 0, got {self.screen_check_termination}")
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
