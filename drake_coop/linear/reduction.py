"""Model reduction: the near-minimal part of a stable system by balanced truncation.

The cooperative plants of Table 2.4 carry states that the inputs barely reach or the outputs
barely see: each robustly closed F-16 agent has two with Hankel singular values ~1e-8 of the
largest. They cost the H-inf elimination dearly (the lumped G-hat of row 1, 26 states: 82 clarabel
iterations in step 1 against 32 on the 22 states left, the same gamma to 2 %). Synthesis can use
the truncated model; the controller is then analysed on the full plant, so nothing certified
depends on the truncation.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from drake_coop.errors import DimensionError, StabilityError
from drake_coop.linear.statespace import StateSpace

__all__ = ["hankel_singular_values", "balanced_truncation"]


def _gramian_factors(G: StateSpace):
    if not G.is_stable():
        raise StabilityError(f"balanced truncation of {G.name or 'a system'}: it must be stable "
                             f"(max Re pole {np.max(G.poles().real):.3g})")
    Wc = sla.solve_continuous_lyapunov(G.A, -G.B @ G.B.T)
    Wo = sla.solve_continuous_lyapunov(G.A.T, -G.C.T @ G.C)

    def factor(W):  # W = L L' (PSD up to rounding)
        w, V = np.linalg.eigh(0.5 * (W + W.T))
        return V * np.sqrt(np.maximum(w, 0.0))

    Lc, Lo = factor(Wc), factor(Wo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    return Lc, Lo, U, s, Vt


def hankel_singular_values(G: StateSpace) -> np.ndarray:
    """The Hankel singular values of a stable ``G``, largest first.

    >>> G = StateSpace([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]])
    >>> [round(float(h), 6) for h in hankel_singular_values(G)]
    [0.5, 0.0]
    """
    return _gramian_factors(G)[3] if G.n_states else np.zeros(0)


def balanced_truncation(G: StateSpace, rel_tol: float = 1e-7) -> tuple[StateSpace, float]:
    """``(G_r, bound)``: ``G`` without the balanced states whose Hankel singular value is below
    ``rel_tol`` times the largest (square-root method), and the error bound
    ``||G - G_r||_inf <= 2 sum(removed)``. ``G`` itself (bound 0) when nothing is removed.
    Groups and D are kept; the states of ``G_r`` are balanced coordinates."""
    if not (rel_tol >= 0 and np.isfinite(rel_tol)):
        raise DimensionError(f"balanced_truncation: rel_tol must be a finite number >= 0, got {rel_tol}")
    if G.n_states == 0:
        return G, 0.0
    Lc, Lo, U, s, Vt = _gramian_factors(G)
    r = int(np.sum(s > rel_tol * s[0])) if s[0] > 0 else 0
    if r == G.n_states:
        return G, 0.0
    Si = np.diag(s[:r] ** -0.5)
    T = Lc @ Vt[:r].T @ Si      # x = T x_r
    Ti = Si @ U[:, :r].T @ Lo.T  # x_r = Ti x, Ti T = I
    Gr = StateSpace(Ti @ G.A @ T, Ti @ G.B, G.C @ T, G.D, inputs=G.inputs, outputs=G.outputs,
                    name=f"{G.name or 'G'} (balanced truncation, {r} of {G.n_states} states)")
    return Gr, float(2.0 * s[r:].sum())
