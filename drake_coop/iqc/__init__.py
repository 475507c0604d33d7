"""IQC robustness analysis: multipliers, uncertainty blocks, J-spectral factorization, analysis.

Multiplier families each live in their own module; :class:`Uncertainty` binds them to named
channels of a system; :func:`robust_performance` certifies robust performance by the LMI
(2.26)/(3.42).
"""

from drake_coop.iqc.analysis import RobustPerformance, robust_performance
from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import ExtendedSystem, extended_system
from drake_coop.iqc.jspectral import (FactorizationError, JSpectralFactor, combined_factorization,
                                      j_spectral_factor, partition_margins, psi_plus)
from drake_coop.iqc.delay import ConstantDelay, delay_envelope
from drake_coop.iqc.multiplier import Multiplier, Repeated, factor_response
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.iqc.sector import Sector
from drake_coop.iqc.slowly_varying import SlowlyVarying, commutator_bound
from drake_coop.iqc.zames_falb import ZamesFalb, impulse_l1
from drake_coop.iqc.uncertainty import Atom, StackedUncertainty, Uncertainty

__all__ = [
    "ExtendedSystem", "RobustCertificate", "RobustPerformance", "extended_system", "robust_performance",
    "FactorizationError", "JSpectralFactor", "combined_factorization", "j_spectral_factor",
    "partition_margins", "psi_plus", "Multiplier", "Repeated", "factor_response", "Atom", "Uncertainty",
    "StackedUncertainty",
    "ConstantDelay", "delay_envelope", "NormBound", "Sector", "SlowlyVarying", "commutator_bound", "ZamesFalb",
    "impulse_l1",
]
