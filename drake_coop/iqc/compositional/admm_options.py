"""Settings of the compositional ADMM (:mod:`.admm`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from drake_coop.errors import DimensionError

__all__ = ["AdmmOptions", "LEVELS"]

#: the level variables of the iteration (:attr:`AdmmOptions.level`)
LEVELS = ("gamma2", "inverse")


@dataclass(frozen=True)
class AdmmOptions:
    """ADMM settings.

    Attributes
    ----------
    rho : float
        Initial penalty of the split consensus (> 0).
    rho_gamma : float or None
        Initial penalty of the consensus on gamma^2; None: ``1 / N`` (the local objective is
        ``g_i / N``, so each iteration then moves the common level by about one unit).
    max_iter : int
        Iteration limit (>= 1).
    eps_abs, eps_rel : float
        Stopping tolerances on the primal and dual residuals (> 0).
    relaxation : float
        Over-relaxation ``alpha`` in (0, 2) (1: none; on the scale study's teams 1.6 converged slower).
    adaptive : bool
        Residual balancing: rho doubled / halved when one residual is ``mu_balance`` times the other,
        checked every ``adapt_every`` iterations up to iteration ``adapt_until`` (None: the whole
        run); after that rho stays fixed, and ADMM's convergence guarantee holds from there on.
        (Balanced at every iteration, rho oscillated and the residuals of a 3-agent path stalled at
        1e-2 - 1e-1 over 600 iterations. Every 20 iterations with factor 10, up to half the run, rho
        stopped falling early on the paths of the scale study, whose dual residual stays the larger:
        5.6e-3 above the central level after 400 iterations on 6 agents; every 10 with factor 2, and
        Anderson acceleration: 6e-5.)
    mu_balance : float
    adapt_every : int
    adapt_until : int or None
    accelerate : bool
        Nesterov momentum on the coupling iterate and the dual, restarted whenever the combined
        residual fails to fall by the factor ``restart`` (Goldstein, O'Donoghue, Setzer, Baraniuk
        2014, "Fast alternating direction optimization methods", Algorithm 8). The momentum is reset
        when rho changes.
    restart : float
        ``eta`` in (0, 1) of that restart test.
    anderson : int
        Memory of the safeguarded Anderson acceleration of the iteration (:mod:`.anderson`; 0: off).
        Not used with ``accelerate``. Scale-study teams, central level against ADMM's certified one with
        these defaults (and without acceleration, factor 10 every 20 iterations up to half of 400):
        paths of 3 / 4 / 6 / 10 agents 2e-7 / 6e-5 / 6e-5 / 4e-4 in 60 / 129 / 400 / 600
        iterations (9e-5 / 3e-3 / 6e-3 / -, 400 each), random graphs of 5 and 6 agents 2e-5 / 2e-4
        in 224 / 54 iterations (4e-4 / 5e-4 in 400 / 165).
    check_every : int
        Every this many iterations (0: never) the current splits are certified (an upper bound:
        :func:`~.admm_certify.certify_localized`) and the dual iterate gives a lower bound
        (:mod:`.admm_bound`); ADMM stops when the certified level is within ``gap_tol`` (relative,
        on gamma) of the lower bound, and the best certificate found is kept.
    gap_tol : float
        That relative gap (> 0).
    level : str
        The level variable of the iteration: ``"inverse"`` (``1 / gamma^2``, maximized, with every
        local LMI divided by the level: storage, multipliers and supply rates stay bounded as the
        level grows toward the robust-stability limit; rho_gamma's default is then ``10 / N``) or
        ``"gamma2"`` (``gamma^2``, minimized; they grow with the level). ADMM's certified level
        against central (relative, iterations), inverse / gamma2, ``benchmarks/admm_agreement.py``:
        dense random networks (:func:`drake_coop.plants.random_uncertain_network`) with 0.1 s edge
        delays, N = 3 at level 13.3 5e-6 (54) / 2.5e-3 (600, the limit); N = 5 at 18.3 2.3e-5 (170) /
        0.20 (600); N = 4 at 69.3 1.7e-4 (600) / 0.41 (600); without delays both within 5e-4.
    """

    rho: float = 1.0
    rho_gamma: float | None = None
    max_iter: int = 600
    relaxation: float = 1.0
    eps_abs: float = 1e-5
    eps_rel: float = 1e-4
    adaptive: bool = True
    mu_balance: float = 2.0
    adapt_every: int = 10
    adapt_until: int | None = None
    accelerate: bool = False
    restart: float = 0.999
    anderson: int = 10
    check_every: int = 10
    gap_tol: float = 2e-4
    level: str = "inverse"

    def __post_init__(self):
        for name in ("rho", "eps_abs", "eps_rel", "mu_balance", "gap_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise DimensionError(f"AdmmOptions: {name} must be finite and > 0, got {v!r}")
        if self.rho_gamma is not None and not (isinstance(self.rho_gamma, (int, float))
                                               and math.isfinite(self.rho_gamma) and self.rho_gamma > 0):
            raise DimensionError(f"AdmmOptions: rho_gamma must be None or finite and > 0, got {self.rho_gamma!r}")
        if not (isinstance(self.relaxation, (int, float)) and 0 < self.relaxation < 2):
            raise DimensionError(f"AdmmOptions: relaxation must be in (0, 2), got {self.relaxation!r}")
        if not (isinstance(self.adapt_every, int) and self.adapt_every >= 1):
            raise DimensionError(f"AdmmOptions: adapt_every must be an integer >= 1, got {self.adapt_every!r}")
        if self.adapt_until is not None and not (isinstance(self.adapt_until, int) and self.adapt_until >= 0):
            raise DimensionError(f"AdmmOptions: adapt_until must be None or an integer >= 0, got {self.adapt_until!r}")
        if not (isinstance(self.restart, (int, float)) and 0 < self.restart < 1):
            raise DimensionError(f"AdmmOptions: restart must be in (0, 1), got {self.restart!r}")
        if not (isinstance(self.anderson, int) and 0 <= self.anderson <= 100):
            raise DimensionError(f"AdmmOptions: anderson must be an integer in [0, 100], got {self.anderson!r}")
        if self.level not in LEVELS:
            raise DimensionError(f"AdmmOptions: level must be one of {LEVELS}, got {self.level!r}")
        if self.mu_balance <= 1:
            raise DimensionError(f"AdmmOptions: mu_balance must be > 1, got {self.mu_balance!r}")
        if not (isinstance(self.check_every, int) and self.check_every >= 0):
            raise DimensionError(f"AdmmOptions: check_every must be an integer >= 0, got {self.check_every!r}")
        if not (isinstance(self.max_iter, int) and 1 <= self.max_iter <= 100000):
            raise DimensionError(f"AdmmOptions: max_iter must be an integer in [1, 100000], got {self.max_iter!r}")
