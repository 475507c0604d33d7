"""Scenario pieces shared by several study families."""

from __future__ import annotations

import math
from dataclasses import dataclass

from drake_coop.scenario import ScenarioValueError, require

__all__ = ["FlightCondition", "ALTITUDE_RANGE_FT", "MACH_RANGE", "require_executor", "require_ranges"]

#: Flight conditions a chapter-3 study accepts. The F-16 fits of (2.52) hold for h in [5000, 25000]
#: ft and M in [0.4, 0.8]; chapter 3 evaluates them outside (h = 1000 ft, M = 0.35), so the studies
#: extrapolate, but only to subsonic flight below the F-16's ceiling.
ALTITUDE_RANGE_FT = (0.0, 50000.0)
MACH_RANGE = (0.0, 1.0)  # open at 0


def require_executor(spec, key: str = "executor") -> None:
    """In ``__post_init__``: the field ``key`` is an executor specification that
    :func:`drake_coop.parallel.check_spec` accepts (``inline``, ``process:N``, ``dask:N``,
    ``tcp://host:port``); a ScenarioValueError naming the key otherwise."""
    from drake_coop.parallel import ExecutorError, check_spec

    try:
        check_spec(spec)
    except ExecutorError as exc:
        raise ScenarioValueError(key, str(exc)) from None


def require_ranges(obj, **bounds) -> None:
    """In ``__post_init__``: every field ``name=(lo, hi)`` of ``obj`` is in ``[lo, hi]`` (``name=(lo,
    hi, "open")``: in ``(lo, hi]``); a list or tuple field entry by entry, None passes. A
    ScenarioValueError naming the first field outside its range.

    >>> from dataclasses import dataclass
    >>> @dataclass
    ... class Run:
    ...     dt: float = 0.1
    >>> require_ranges(Run(0.0), dt=(0, 1, "open"))
    Traceback (most recent call last):
    ...
    drake_coop.scenario.ScenarioValueError: key 'dt': must be in (0, 1], got 0.0
    """
    for name, (lo, hi, *kind) in bounds.items():
        value = getattr(obj, name)
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        if any(v is not None and not ((lo < v if kind else lo <= v) and v <= hi) for v in values):
            shown = list(value) if isinstance(value, tuple) else value
            raise ScenarioValueError(name, f"must be in {'(' if kind else '['}{lo:g}, {hi:g}], got {shown}")


@dataclass(frozen=True)
class FlightCondition:
    """Trim point of the F-16 VISTA short-period LPV model (3.56)-(3.57).

    Attributes
    ----------
    h_ft : float
        Altitude in feet, in :data:`ALTITUDE_RANGE_FT`.
    mach : float
        Mach number, in :data:`MACH_RANGE` (open at 0).
    """

    h_ft: float = 1000.0
    mach: float = 0.35

    def __post_init__(self):
        lo, hi = ALTITUDE_RANGE_FT
        require(math.isfinite(self.h_ft) and lo <= self.h_ft <= hi, "h_ft",
                f"must be in [{lo:g}, {hi:g}] ft, got {self.h_ft}")
        lo, hi = MACH_RANGE
        require(math.isfinite(self.mach) and lo < self.mach <= hi, "mach", f"must be in ({lo:g}, {hi:g}], got {self.mach}")
