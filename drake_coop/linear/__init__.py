"""Linear systems with named signal groups, interconnections, norms, grid LPV models and state balancing."""

from drake_coop.linear.statespace import StateSpace, append, static_gain
from drake_coop.linear.interconnect import connect, feedback, junction, merge_groups, series
from drake_coop.linear.transfer import transfer_function
from drake_coop.linear.norms import HinfNorm, h2_norm, hinf_norm, hinf_peak, sigma_max
from drake_coop.linear.lpv import GridLPV, Parameter
from drake_coop.linear.balance import balance_states, balanced

__all__ = [
    "StateSpace", "append", "connect", "feedback", "junction", "merge_groups", "series", "static_gain",
    "transfer_function",
    "HinfNorm", "h2_norm", "hinf_norm", "hinf_peak", "sigma_max",
    "GridLPV", "Parameter", "balance_states", "balanced",
]
