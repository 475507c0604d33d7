"""The only code that builds SDPs: LMI problems over MathematicalProgram, backends, certificates.

``LmiProblem`` (variables, affine LMIs, objective) -> ``solve`` (backend policy, fallbacks) ->
``LmiResult`` (status, values, statistics, ``certificate.verify()``). ``hinf_bound`` is the
bounded real lemma with a strictly re-verified, backed-off gamma; ``bisect`` serves
quasi-convex level problems.
"""

from drake_coop.lmi.affine import AffineMatrix, bmat, he, sym_bmat
from drake_coop.lmi.certificate import acceptance_margin, definiteness, strictly_negative, strictly_positive
from drake_coop.lmi.bisection import (BisectionResult, bisect, feasibility_level_search, ladder_level,
                                     margin_level_search, secant_level_search)
from drake_coop.lmi.hinf import HinfBound, HinfCertificate, bounded_real_matrix, hinf_bound
from drake_coop.lmi.osqp_settings import OsqpResult, OsqpSettings
from drake_coop.lmi.osqp_workspace import OsqpWorkspace
from drake_coop.lmi.problem import LmiProblem
from drake_coop.lmi.sequential import (Bmi, Formulation, Iterate, SequentialResult, sequential_lmi, solve_fixed,
                                      split_quadratic)
from drake_coop.lmi.workspace import LmiWorkspace
from drake_coop.lmi.solver import (BACKENDS, Certificate, LmiResult, SolveOptions, SolveStatus,
                                  available_backends, require_verified, solve)

__all__ = [
    "AffineMatrix", "bmat", "he", "sym_bmat", "BisectionResult", "bisect", "feasibility_level_search", "ladder_level", "margin_level_search", "secant_level_search", "HinfBound", "HinfCertificate",
    "bounded_real_matrix", "hinf_bound", "LmiProblem", "LmiWorkspace", "BACKENDS", "Certificate", "LmiResult",
    "SolveOptions", "SolveStatus", "available_backends", "require_verified", "solve",
    "OsqpResult", "OsqpSettings", "OsqpWorkspace",
    "acceptance_margin", "definiteness", "strictly_negative", "strictly_positive",
    "Bmi", "Formulation", "Iterate", "SequentialResult", "sequential_lmi", "solve_fixed", "split_quadratic",
]
