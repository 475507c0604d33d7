"""Condensed ("implicit") prediction matrices of the LMPC, (5.10)-(5.12).

For ``Delta x_{k+1} = A Delta x_k + B Delta u_k + d`` and the stacked inputs
``Delta U = [Delta u_k; ...; Delta u_{k+M-1}]`` the stacked states
``Delta X = [Delta x_k; ...; Delta x_{k+M-1}]`` (5.10) are

    Delta X = F Delta x_k + H Delta U + G d                      (5.11)
    Delta x_{k+M} = A^M Delta x_k + Bbar Delta U + g_M d         (5.12)

with ``F = col{A^(m-1)}``, ``H`` block lower triangular with blocks ``A^(m-l-1) B`` (its first
block row zero) and ``Bbar = [A^(M-1) B ... A B  B]``. ``G`` and ``g_M`` collect the drift
(``G_m = sum_{l<m-1} A^l``), absent from the dissertation's (5.11) because its (5.5) has no drift.
(5.11) writes ``F x_{i,c}`` and (5.12) ``A^M x_{i,k}``; the deviation ``Delta x_k`` is meant (it
is zero when the model is linearized at the current state).

Examples
--------
>>> import numpy as np
>>> P = prediction_matrices(np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]]), 3)
>>> P.H.shape, P.Bbar.shape, bool(P.H[:2].any())
((6, 3), (2, 3), False)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError

__all__ = ["Prediction", "prediction_matrices", "prediction_pattern"]


@dataclass(frozen=True)
class Prediction:
    """``F, H, G`` of (5.11) and ``AM, Bbar, gM`` of (5.12); ``all_*`` stack both (M + 1 blocks)."""

    F: np.ndarray
    H: np.ndarray
    G: np.ndarray
    AM: np.ndarray
    Bbar: np.ndarray
    gM: np.ndarray
    horizon: int

    @property
    def all_F(self) -> np.ndarray:
        return np.vstack([self.F, self.AM])

    @property
    def all_H(self) -> np.ndarray:
        return np.vstack([self.H, self.Bbar])

    @property
    def all_G(self) -> np.ndarray:
        return np.vstack([self.G, self.gM])

    def states(self, dx0, dU, d=None) -> np.ndarray:
        """Predicted ``Delta x_k .. Delta x_{k+M}`` as an (M + 1, n) array."""
        n = self.AM.shape[0]
        X = self.all_F @ np.asarray(dx0, float) + self.all_H @ np.asarray(dU, float).ravel()
        if d is not None:
            X = X + self.all_G @ np.asarray(d, float)
        return X.reshape(self.horizon + 1, n)


def prediction_matrices(A, B, M: int) -> Prediction:
    """The matrices of (5.11)-(5.12) for horizon ``M`` (>= 1).

    Parameters
    ----------
    A : array_like, (n, n)
    B : array_like, (n, m)
    M : int

    Returns
    -------
    Prediction
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    if A.shape != (n, n):
        raise DimensionError(f"prediction_matrices: A must be ({n}, {n}) for B of shape {B.shape}, got {A.shape}")
    if int(M) != M or M < 1:
        raise DimensionError(f"prediction_matrices: horizon M must be an integer >= 1, got {M}")
    M = int(M)
    powers = [np.eye(n)]
    for _ in range(M):
        powers.append(A @ powers[-1])
    AB = [P @ B for P in powers]
    # block row r (r = 0..M) of the full stack: Delta x_{k+r} = A^r dx + sum_{l<r} A^(r-1-l) B du_l + S_r d
    r, l = np.meshgrid(np.arange(M + 1), np.arange(M), indexing="ij")
    lag = r - 1 - l                                            # block (r, l) is A^lag B for lag >= 0
    blocks = np.concatenate([np.array(AB[:M]), np.zeros((1, n, m))])
    Hfull = blocks[np.where(lag >= 0, lag, M)].transpose(0, 2, 1, 3).reshape((M + 1) * n, M * m)
    S = np.cumsum(np.array(powers[:M]), axis=0)                # S_r = sum_{j<r} A^j
    Gfull = np.concatenate([np.zeros((1, n, n)), S]).reshape((M + 1) * n, n)
    F = np.vstack(powers[:M])
    return Prediction(F, Hfull[:M * n], Gfull[:M * n], powers[M], Hfull[M * n:], Gfull[M * n:], M)


def prediction_pattern(A_pattern, B_pattern, M: int) -> np.ndarray:
    """Structural sparsity of the stacked ``H`` (all M + 1 block rows, as (M + 1, n, M m) booleans).

    Block ``(r, l)`` is the boolean product pattern of ``A^(r-l-1) B``: every entry that can be
    nonzero for some ``A, B`` with the given patterns (``A_pattern`` should include the diagonal of
    an Euler model ``I + dt A_c``). A product of matrices with zeros outside these patterns is
    exactly zero outside the result, so a sparse matrix on it loses nothing.
    """
    pa, pb = np.asarray(A_pattern, bool), np.asarray(B_pattern, bool)
    n, m = pb.shape
    if pa.shape != (n, n):
        raise DimensionError(f"prediction_pattern: A pattern must be ({n}, {n}) for B of shape {pb.shape}, "
                             f"got {pa.shape}")
    M = int(M)
    Zp = np.zeros((M + 1, n, m), bool)                     # Zp[t]: pattern of A^(t-1) B (t >= 1)
    Zp[1] = pb
    for t in range(2, M + 1):
        Zp[t] = (pa.astype(int) @ Zp[t - 1].astype(int)) > 0
    lag = np.arange(M + 1)[:, None] - np.arange(M)[None, :]          # block (r, l): Zp[r - l]
    Hp = Zp[np.clip(lag, 0, M)] & (lag >= 1)[:, :, None, None]       # (M + 1, M, n, m)
    return Hp.transpose(0, 2, 1, 3).reshape(M + 1, n, M * m)
