"""Grid LPV systems: a StateSpace at each point of a rectangular grid of named parameters.

Parameter ranges and rate bounds are recorded with the grid; evaluation at a grid point returns
the stored system, and :meth:`GridLPV.at` interpolates the matrices multilinearly in between
(groups and state dimension are the same at every point).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from drake_coop.errors import DimensionError, EnvelopeError
from drake_coop.linear.statespace import StateSpace

__all__ = ["GridLPV", "Parameter"]


@dataclass(frozen=True)
class Parameter:
    """A scheduling parameter: its grid values, and a rate bound ``|d rho/dt| <= rate`` (inf: none)."""

    name: str
    values: tuple
    rate: float = float("inf")

    @property
    def lower(self) -> float:
        return float(self.values[0])

    @property
    def upper(self) -> float:
        return float(self.values[-1])


class GridLPV:
    """A grid LPV system.

    Parameters
    ----------
    parameters : sequence of Parameter
        The grid axes, in order; values strictly increasing.
    systems : mapping from tuple of grid values to StateSpace, or callable
        The system at each grid point (a callable is evaluated at every point).

    Examples
    --------
    >>> from drake_coop.linear import StateSpace
    >>> lpv = GridLPV([Parameter("rho", (0.0, 1.0))], lambda rho: StateSpace([[-1 - rho]], [[1]], [[1]]))
    >>> float(lpv.at(rho=0.5).A[0, 0])
    -1.5
    """

    def __init__(self, parameters: Sequence[Parameter], systems):
        self.parameters = tuple(parameters)
        if not self.parameters:
            raise DimensionError("GridLPV needs at least one parameter")
        for p in self.parameters:
            v = np.asarray(p.values, dtype=float)
            if v.ndim != 1 or v.size < 1 or np.any(np.diff(v) <= 0):
                raise DimensionError(f"GridLPV parameter {p.name!r}: grid values must be strictly increasing, got {p.values}")
        self.names = tuple(p.name for p in self.parameters)
        self.points = list(itertools.product(*[tuple(float(x) for x in p.values) for p in self.parameters]))
        self._sys = {}
        for pt in self.points:
            s = systems(*pt) if callable(systems) else systems[pt]
            if not isinstance(s, StateSpace):
                raise DimensionError(f"GridLPV: the system at {dict(zip(self.names, pt))} is not a StateSpace")
            self._sys[pt] = s
        ref = self._sys[self.points[0]]
        for pt, s in self._sys.items():
            if (s.n_states, dict(s.inputs), dict(s.outputs)) != (ref.n_states, dict(ref.inputs), dict(ref.outputs)):
                raise DimensionError(f"GridLPV: the system at {dict(zip(self.names, pt))} differs in size or groups from the first grid point")

    @property
    def reference(self) -> StateSpace:
        return self._sys[self.points[0]]

    def __len__(self):
        return len(self.points)

    def __iter__(self):
        return iter(self._sys.items())

    def rates(self) -> dict:
        return {p.name: p.rate for p in self.parameters}

    def ranges(self) -> dict:
        return {p.name: (p.lower, p.upper) for p in self.parameters}

    def _point(self, args, kwargs):
        if args and kwargs:
            raise DimensionError("GridLPV: give parameter values either by position or by name")
        if kwargs:
            missing = set(self.names) - set(kwargs)
            extra = set(kwargs) - set(self.names)
            if missing or extra:
                raise DimensionError(f"GridLPV: parameters are {self.names}; missing {sorted(missing)}, unknown {sorted(extra)}")
            return tuple(float(kwargs[n]) for n in self.names)
        if len(args) != len(self.names):
            raise DimensionError(f"GridLPV: {len(self.names)} parameter values needed ({self.names}), got {len(args)}")
        return tuple(float(a) for a in args)

    def grid_system(self, *args, **kwargs) -> StateSpace:
        """The stored system at a grid point (exact match required)."""
        pt = self._point(args, kwargs)
        if pt not in self._sys:
            raise EnvelopeError(f"GridLPV: {dict(zip(self.names, pt))} is not a grid point")
        return self._sys[pt]

    def at(self, *args, **kwargs) -> StateSpace:
        """Multilinear interpolation of the matrices; outside the grid raises EnvelopeError."""
        pt = self._point(args, kwargs)
        if pt in self._sys:
            return self._sys[pt]
        weights = []
        for p, x in zip(self.parameters, pt):
            v = np.asarray(p.values, dtype=float)
            if x < v[0] - 1e-12 or x > v[-1] + 1e-12:
                raise EnvelopeError(f"GridLPV: {p.name} = {x} is outside the grid [{v[0]}, {v[-1]}]")
            if v.size == 1:
                weights.append([(float(v[0]), 1.0)])
                continue
            j = int(np.clip(np.searchsorted(v, x) - 1, 0, v.size - 2))
            t = (x - v[j]) / (v[j + 1] - v[j])
            weights.append([(float(v[j]), 1 - t), (float(v[j + 1]), t)])
        ref = self.reference
        mats = [np.zeros_like(M) for M in (ref.A, ref.B, ref.C, ref.D)]
        for combo in itertools.product(*weights):
            w = float(np.prod([c[1] for c in combo]))
            if w == 0.0:
                continue
            s = self._sys[tuple(c[0] for c in combo)]
            for M, S in zip(mats, (s.A, s.B, s.C, s.D)):
                M += w * S
        return ref.copy(A=mats[0], B=mats[1], C=mats[2], D=mats[3])
