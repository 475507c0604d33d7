"""Adjacency matrices affine in a few bounded parameters, ``A(theta) = A0 + sum_k theta_k A_k``.

Example: the three-agent adjacency (3.59) of chapter 3, ``A(a) = A0 + a A1`` with ``a`` in [0, 1].
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drake_coop.errors import DimensionError, EnvelopeError, OptionError
from drake_coop.graphs.graph import Graph, GraphError, as_adjacency
from drake_coop.graphs.topologies import from_edges as graph_from_edges

__all__ = ["ParametricAdjacency"]

_TOL = 1e-12


class ParametricAdjacency:
    """An adjacency matrix affine in box-bounded parameters.

    Parameters
    ----------
    A0 : array_like
        ``N x N`` constant part (zero diagonal).
    terms : sequence of array_like
        ``A_1, ..., A_p``, each ``N x N`` with zero diagonal.
    lower, upper : sequence of float
        Bounds ``lower[k] <= theta_k <= upper[k]`` (a scalar is allowed when ``p = 1``).
    names : sequence of str, optional
        Parameter names (default ``theta1, theta2, ...``).

    Examples
    --------
    >>> P = ParametricAdjacency([[0, 1], [1, 0]], [[[0, -1], [1, 0]]], [0.0], [1.0], names=["a"])
    >>> P.at(0.25)
    array([[0.  , 0.75],
           [1.25, 0.  ]])
    >>> float(P.at({"a": 1.0})[0, 1])
    0.0
    """

    def __init__(self, A0, terms, lower, upper, names=None):
        A0 = np.array(A0, dtype=float)
        if A0.ndim != 2 or A0.shape[0] != A0.shape[1]:
            raise DimensionError(f"ParametricAdjacency: A0 must be a square 2-D matrix, got shape {A0.shape}")
        if not np.all(np.isfinite(A0)) or np.any(np.diag(A0) != 0):
            raise GraphError("ParametricAdjacency: A0 must be finite with a zero diagonal")
        T = []
        for k, Ak in enumerate(terms):
            Ak = np.array(Ak, dtype=float)
            if Ak.shape != A0.shape:
                raise DimensionError(f"ParametricAdjacency: term {k} must be {A0.shape}, got shape {Ak.shape}")
            if not np.all(np.isfinite(Ak)):
                raise GraphError(f"ParametricAdjacency: term {k} has non-finite entries")
            d = np.flatnonzero(np.diag(Ak))
            if d.size:
                raise GraphError(f"ParametricAdjacency: term {k} has a nonzero diagonal entry [{d[0]}, {d[0]}]")
            T.append(Ak)
        p = len(T)
        lo = np.atleast_1d(np.asarray(lower, dtype=float)).ravel()
        hi = np.atleast_1d(np.asarray(upper, dtype=float)).ravel()
        if lo.size != p or hi.size != p:
            raise DimensionError(f"ParametricAdjacency: {p} terms need {p} lower and upper bounds, got {lo.size} and {hi.size}")
        names = tuple(f"theta{k + 1}" for k in range(p)) if names is None else tuple(str(n) for n in names)
        if len(names) != p:
            raise DimensionError(f"ParametricAdjacency: {len(names)} names for {p} parameters")
        if len(set(names)) != p:
            raise DimensionError(f"ParametricAdjacency: parameter names {names} are not distinct")
        for k in range(p):
            if not (np.isfinite(lo[k]) and np.isfinite(hi[k])) or lo[k] > hi[k]:
                raise DimensionError(
                    f"ParametricAdjacency: bounds of {names[k]!r} must be finite with lower <= upper, "
                    f"got [{lo[k]}, {hi[k]}]"
                )
        self._A0, self._terms, self._lo, self._hi, self._names = A0, tuple(T), lo, hi, names
        for M in (A0, *T, lo, hi):
            M.setflags(write=False)

    # --------------------------------------------------------- constructors
    @classmethod
    def from_edges(cls, edges, N: int, *, lower: float = 0.0, upper: float = 1.0, keep_row_sums: bool = False,
                   row_sums=None) -> "ParametricAdjacency":
        """Free weights on the listed edges only; every other entry is zero for every theta.

        Parameters
        ----------
        edges : sequence of (int, int)
            ``(j, i)``: the edge from node ``j`` to node ``i`` (its weight is ``A[i, j]``), 0-based,
            as in :func:`drake_coop.graphs.from_edges`.
        N : int
            Number of nodes.
        lower, upper : float
            Bounds of every free weight (``0 <= lower <= upper``).
        keep_row_sums : bool
            Row-sum-preserving: in every row with ``d`` in-edges, ``d - 1`` weights are free and the
            row's last edge carries ``row_sums[i]`` minus their sum, so ``A(theta)`` keeps its row sums
            for every theta (the last weight's sign is a polytope condition, ``sum <= row_sums[i]``,
            which the edge-weight syntheses impose as "weights >= 0"). A row with one in-edge is fixed.
        row_sums : sequence of float, optional
            With ``keep_row_sums``: the sum of each row (default 1 for every row with an in-edge).

        Raises
        ------
        DimensionError, GraphError
            On a malformed edge list (named), a self loop, a repeated edge or bad bounds.
        OptionError
            ``row_sums`` given without ``keep_row_sums``.

        Examples
        --------
        >>> P = ParametricAdjacency.from_edges([(0, 1), (2, 1), (1, 2)], 3, keep_row_sums=True)
        >>> P.n_params, P.at([0.25]).sum(axis=1).tolist()
        (1, [0.0, 1.0, 1.0])
        """
        G = graph_from_edges(N, [tuple(e)[:2] for e in edges])  # validates indices, self loops, repeats
        N = G.n
        lo, hi = float(lower), float(upper)
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0 or lo > hi:
            raise DimensionError(f"ParametricAdjacency.from_edges: bounds must satisfy 0 <= lower <= upper, "
                                 f"got [{lower}, {upper}]")
        order = [(int(tuple(e)[1]), int(tuple(e)[0])) for e in edges]  # (row i, column j)
        A0 = np.zeros((N, N))
        terms, names = [], []
        if not keep_row_sums:
            if row_sums is not None:
                raise OptionError("ParametricAdjacency.from_edges: row_sums needs keep_row_sums=True")
            for i, j in order:
                T = np.zeros((N, N))
                T[i, j] = 1.0
                terms.append(T)
                names.append(f"a{i}_{j}")
            return cls(A0, terms, [lo] * len(terms), [hi] * len(terms), names=names)
        rs = np.ones(N) if row_sums is None else np.asarray(row_sums, float).ravel()
        if rs.size != N or not np.all(np.isfinite(rs)) or np.any(rs < 0):
            raise DimensionError(f"ParametricAdjacency.from_edges: row_sums must be {N} finite values >= 0")
        lows, highs = [], []
        for i in range(N):
            js = [j for r, j in order if r == i]
            if not js:
                continue
            ref = js[-1]
            A0[i, ref] = rs[i]
            for j in js[:-1]:
                T = np.zeros((N, N))
                T[i, j], T[i, ref] = 1.0, -1.0
                terms.append(T)
                names.append(f"a{i}_{j}")
                lows.append(min(lo, rs[i]))
                highs.append(min(hi, rs[i]))
        return cls(A0, terms, lows, highs, names=names)

    def theta_of(self, adjacency) -> np.ndarray:
        """The parameters with ``A(theta) = adjacency`` (exactly, to 1e-9), e.g. a start for a synthesis.

        Raises
        ------
        GraphError
            If no theta reproduces ``adjacency`` (an entry outside the parametrization, a changed row sum).
        """
        A = as_adjacency(adjacency)
        if A.shape != self._A0.shape:
            raise DimensionError(f"ParametricAdjacency.theta_of: adjacency must be {self._A0.shape}, got {A.shape}")
        if not self._terms:
            th = np.zeros(0)
        else:
            M = np.column_stack([T.ravel() for T in self._terms])
            th = np.linalg.lstsq(M, (A - self._A0).ravel(), rcond=None)[0]
        fit = self._A0 + sum((t * T for t, T in zip(th, self._terms)), np.zeros_like(self._A0))
        err = float(np.max(np.abs(fit - A), initial=0.0))
        if err > 1e-9 * max(1.0, float(np.abs(A).max(initial=0.0))):
            i, j = np.unravel_index(int(np.argmax(np.abs(fit - A))), A.shape)
            raise GraphError(f"ParametricAdjacency.theta_of: no theta gives this adjacency (entry [{i}, {j}] "
                             f"is {A[i, j]:g}, the closest A(theta) has {fit[i, j]:g})")
        return th

    # ----------------------------------------------------------------- data
    @property
    def n(self) -> int:
        """Number of nodes."""
        return self._A0.shape[0]

    @property
    def n_params(self) -> int:
        return len(self._terms)

    @property
    def A0(self) -> np.ndarray:
        return self._A0.copy()

    @property
    def terms(self) -> tuple:
        """``(A_1, ..., A_p)`` as copies."""
        return tuple(T.copy() for T in self._terms)

    @property
    def names(self) -> tuple:
        return self._names

    @property
    def lower(self) -> np.ndarray:
        return self._lo.copy()

    @property
    def upper(self) -> np.ndarray:
        return self._hi.copy()

    @property
    def bounds(self) -> tuple:
        """``((lower_1, upper_1), ..., (lower_p, upper_p))``."""
        return tuple((float(a), float(b)) for a, b in zip(self._lo, self._hi))

    def __repr__(self):
        b = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in zip(self._names, self.bounds))
        return f"<ParametricAdjacency n={self.n} {b}>"

    # ----------------------------------------------------------- evaluation
    def _theta(self, theta) -> np.ndarray:
        p = self.n_params
        if isinstance(theta, Mapping):
            missing = [n for n in self._names if n not in theta]
            extra = [n for n in theta if n not in self._names]
            if missing or extra:
                raise DimensionError(f"ParametricAdjacency: parameters are {list(self._names)}; "
                                     f"missing {missing}, unknown {extra}")
            th = np.array([float(theta[n]) for n in self._names])
        else:
            th = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
        if th.size != p:
            raise DimensionError(f"ParametricAdjacency: {p} parameter values needed ({list(self._names)}), got {th.size}")
        for k in range(p):
            x, lo, hi = th[k], self._lo[k], self._hi[k]
            tol = _TOL * max(1.0, abs(lo), abs(hi))
            if not np.isfinite(x) or x < lo - tol or x > hi + tol:
                raise EnvelopeError(f"ParametricAdjacency: {self._names[k]} = {x} is outside its bounds [{lo:g}, {hi:g}]")
            th[k] = min(max(x, lo), hi)
        return th

    def at(self, theta) -> np.ndarray:
        """``A(theta)`` as a validated adjacency matrix.

        Parameters
        ----------
        theta : float, sequence of float, or mapping name -> float

        Raises
        ------
        EnvelopeError
            If a parameter is outside its bounds (the parameter is named).
        GraphError
            If ``A(theta)`` has a negative entry (entries above ``-1e-12`` are set to 0).
        """
        th = self._theta(theta)
        A = self._A0 + sum((t * T for t, T in zip(th, self._terms)), np.zeros_like(self._A0))
        scale = max(1.0, float(np.max(np.abs(self._A0))) if self._A0.size else 1.0)
        A[(A < 0) & (A > -_TOL * scale)] = 0.0
        neg = np.argwhere(A < 0)
        if neg.size:
            i, j = neg[0]
            vals = ", ".join(f"{n}={t:g}" for n, t in zip(self._names, th))
            raise GraphError(f"ParametricAdjacency: at {vals} entry [{i}, {j}] = {A[i, j]:g} is negative")
        return as_adjacency(A)

    def graph(self, theta) -> Graph:
        """``Graph(A(theta))``."""
        return Graph(self.at(theta))

    def entry_bounds(self) -> tuple:
        """Exact ``(min, max)`` of every entry over the parameter box (entries are affine)."""
        lo = self._A0.copy()
        hi = self._A0.copy()
        for T, a, b in zip(self._terms, self._lo, self._hi):
            lo += np.minimum(a * T, b * T)
            hi += np.maximum(a * T, b * T)
        return lo, hi

    def topology(self) -> np.ndarray:
        """Boolean mask of the entries that are nonzero for some theta in the box."""
        lo, hi = self.entry_bounds()
        return (np.abs(lo) > _TOL) | (np.abs(hi) > _TOL)
