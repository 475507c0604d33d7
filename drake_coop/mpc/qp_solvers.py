"""The LMPC's QP solvers and their settings: Drake's OSQP / Clarabel, or a persistent OSQP workspace.

Examples
--------
>>> s = osqp_settings(1e-3)
>>> s.polishing, s.check_termination, s.polish_retries, s.scaling, s.reread, s.defer_program_writes
(True, 4, 2, 0, False, True)
"""

from __future__ import annotations

from drake_coop.errors import SolverUnavailableError
from drake_coop.mpc.lmpc_options import QpSolverName, check_choice

__all__ = ["make_qp_solver", "osqp_settings"]


def make_qp_solver(name: QpSolverName, eps: float = 1e-3):
    """``(solver, SolverOptions)`` for ``"osqp"`` or ``"clarabel"`` through Drake.

    OSQP: tolerance ``eps`` (absolute and relative), rho adapted every 25 iterations (measured:
    half the iterations of OSQP's time-based default on the condensed docking QP), polishing on
    (on recorded docking QPs it brings the applied input to within 1e-3 of Clarabel's
    interior-point solution for +0.15 ms; without it the worst first-input error was 0.18), no
    iterative refinement of the polished solution (its regularization is 1e-6; the applied inputs
    were unchanged, 0.03 ms less) and 3 Ruiz scaling passes instead of 10 (the variables are
    already rescaled; on 450 perturbed docking QPs, two seeds: run time median 1.47 / 1.90 ms
    against 1.64 / 2.12 ms, iterations p90 100 / 90 against 150 / 145, setup 0.44 against 0.53
    ms, and as close to Clarabel). The termination test is evaluated every 15 iterations instead
    of every 5: each test (residuals, i.e. products with ``P``, ``A`` and ``A^T``) costs about one
    iteration, and these QPs stop at 75 or 90 iterations either way (the same iterates and
    tolerance, so the returned point meets the same criterion; on the 343 recorded LMPC calls of
    both docking runs the applied inputs moved by at most 9e-5, the solver time fell 0.09-0.15 ms;
    on three sets of perturbed states as close to Clarabel as before; every 10 or 20 took 20-60 %
    more iterations). OSQP's iteration counts are very sensitive to these options (5 or 6 passes,
    rho 0.15 or alpha 1.8 took 3-7 times the iterations): re-measure before changing them.
    """
    from pydrake.solvers import ClarabelSolver, OsqpSolver, SolverOptions

    check_choice("make_qp_solver", "name", name, QpSolverName)
    opts = SolverOptions()
    if name == "osqp":
        solver = OsqpSolver()
        for k, v in (("eps_abs", eps), ("eps_rel", eps), ("max_iter", 10000), ("adaptive_rho_interval", 25),
                     ("check_termination", 15), ("polishing", 1), ("polish_refine_iter", 0), ("scaling", 3)):
            opts.SetOption(OsqpSolver.id(), k, v)
    else:
        solver = ClarabelSolver()
    if not solver.available():
        raise SolverUnavailableError(f"QP solver {name!r} is not available in this pydrake")
    return solver, opts


def osqp_settings(eps: float = 1e-3):
    """The LMPC's settings of its :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace`.

    Those of :func:`make_qp_solver` (tolerance ``eps``, rho adapted every 25 iterations,
    polishing without refinement), except three that the warm start changes:

    * the termination test every 4 iterations instead of 15: warm-started primal and dual, most
      of these QPs first meet the tolerance at iteration 4 (ADMM's residuals are not monotone: on
      the 343 recorded LMPC calls of both docking runs, tested every iteration the median stop
      was 4, tested every 5 the median was 10 / 5 (proximity / long range), every 4 it is 4 / 4;
      75-90 from Drake's set-up every step); the applied inputs stayed within 7.6e-4 of the
      Drake path's (3.6e-4 at 5) and the proximity step's thread-CPU median fell ~0.1 ms;
    * ``polish_retries = 2``: a warm-started solve meets the tolerance from an iterate whose guess
      of the active set can be wrong; polishing then fails (3-6 of those 343 calls), and the ADMM
      point alone was up to 0.058 (N, N m) from Clarabel's solution. Continuing ADMM at a tenth of
      the tolerance and polishing again made every call polish, and the applied inputs as close
      to Clarabel's as the Drake path's (at most 1.7e-3);
    * no Ruiz scaling (``scaling = 0`` instead of 3): the variables and the objective are already
      rescaled, and OSQP redoes the equilibration in every matrix update (every step here). On
      the 343 recorded calls, replayed interleaved (2 cores at load ~9): OSQP's update time median
      0.21 against 0.29 ms, step median 1.50 against 1.57 ms, but iterations mean 25 against 17.5
      (median 5 either way), so the step's mean rose 1.86 against 1.81 ms and its p95 stayed
      (3.37 / 3.34 ms); the applied inputs within 5.6e-4 of the Drake path's (1.1e-3 with
      scaling) and as close to Clarabel's (at most 1.7e-3);

    and ``reread = False``: the LMPC changes its program only through the workspace's update
    methods, so the workspace does not re-read every binding on each solve; with
    ``defer_program_writes`` the constraint binding is written when the program is read
    (``LinearMpc.prog``) instead of every step (pybind's conversion of the 202 x 58 sparse matrix
    and Drake's copy and finiteness check: ~20-40 us of the step); ``check_structure = False``:
    the LMPC adds no binding after its construction and rebuilds the workspace itself when the
    constraint pattern changes (2-3 % of the step: the count copies every binding);
    ``screen_check_termination = 1``: the relaxed QPs of the LMPC's row screening (without the soft
    rows, or with the groups active in the last solution) test termination every iteration, their
    residuals being cheap (on the 343 recorded calls: iterations median 8 -> 5, mean 7.5 -> 5.4 on
    long range; instructions per settled step 2.62M -> 2.48M, callgrind; inputs unchanged).
    """
    from drake_coop.lmi.osqp_workspace import OsqpSettings

    return OsqpSettings(eps_abs=eps, eps_rel=eps, max_iter=10000, adaptive_rho_interval=25, check_termination=4,
                        polishing=True, polish_refine_iter=0, scaling=0, polish_retries=2,
                        reread=False, defer_program_writes=True, check_structure=False, screen_check_termination=1)
