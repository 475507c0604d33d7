"""Scenario pieces shared by several study families."""

from __future__ import annotations

import math
from dataclasses import dataclass

from drake_coop.scenario import require

__all__ = ["FlightCondition"]


@dataclass(frozen=True)
class FlightCondition:
    """Trim point of the F-16 VISTA short-period LPV model (3.56)-(3.57).

    Attributes
    ----------
    h_ft : float
        Altitude in feet.
    mach : float
        Mach number.
    """

    h_ft: float = 1000.0
    mach: float = 0.35

    def __post_init__(self):
        require(math.isfinite(self.h_ft) and self.h_ft >= 0, "h_ft", f"must be finite and >= 0, got {self.h_ft}")
        require(math.isfinite(self.mach) and self.mach > 0, "mach", f"must be finite and > 0, got {self.mach}")
