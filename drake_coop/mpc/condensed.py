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

__all__ = ["Prediction", "ToeplitzQp", "powers_times", "prediction_matrices", "prediction_pattern",
           "toeplitz_states"]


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


def powers_times(A, Z) -> np.ndarray:
    """``Z[t] = A^t Z[0]`` for ``t = 1 .. len(Z) - 1``, in place (``Z``: (T, n, k)), by doubling:
    ``Z[j:2j] = A^j Z[0:j]``, one batched product and one squaring per doubling instead of one
    product per step (at the LMPC's sizes numpy's per-call overhead, not the arithmetic, is the
    cost: 4 products and 3 squarings instead of 13 products for T = 14). The same products up to
    rounding; an entry that is structurally zero in every ``A^t Z[0]`` stays exactly zero.

    >>> A = np.array([[1.0, 0.1], [0.0, 1.0]]); Z = np.zeros((5, 2, 1)); Z[0, :, 0] = [0.0, 1.0]
    >>> powers_times(A, Z)[:, 0, 0].round(6).tolist()
    [0.0, 0.1, 0.2, 0.3, 0.4]
    """
    A, T = np.asarray(A, float), Z.shape[0]
    if A.ndim != 2 or A.shape[0] != A.shape[1] or Z.ndim != 3 or Z.shape[1] != A.shape[0]:
        raise DimensionError(f"powers_times: A must be square and Z (T, {A.shape[0]}, k), got {A.shape}, {Z.shape}")
    j, Aj = 1, A
    while j < T:
        k = min(j, T - j)
        np.matmul(Aj, Z[:k], out=Z[j:j + k])
        j += k
        if j < T:
            Aj = Aj @ Aj
    return Z


def toeplitz_states(B, dU) -> np.ndarray:
    """``sum_{l<r} B[r-1-l] dU[l]`` for ``r = 0..M`` as an (M + 1, n) array: ``H dU`` of (5.11)-(5.12)
    from the powers ``B[t] = A^t B`` (an (M, n, m) array), without forming ``H``."""
    B, dU = np.asarray(B, float), np.asarray(dU, float)
    M, n, m = B.shape
    if dU.size != M * m:
        raise DimensionError(f"toeplitz_states: dU must have {M * m} entries for B of shape {B.shape}, got {dU.size}")
    P = np.einsum("tij,lj->tli", B, dU.reshape(M, m))       # P[t, l] = B[t] dU[l]
    X = np.zeros((M + 1, n))
    for r in range(1, M + 1):
        X[r] = P[np.arange(r - 1, -1, -1), np.arange(r)].sum(axis=0)
    return X


class ToeplitzQp:
    """The condensed QP's per-step Hessian, gradient and constraint entries from the powers
    ``B_t = A^t B`` alone (``t = 0..M-1``), by the block-Toeplitz structure of ``H``.

    With block ``(r, l)`` of ``H`` equal to ``B_(r-1-l)`` (zero for ``l >= r``), stage weights
    ``S`` for ``r = 1..M-1`` and ``P`` for ``r = M``, and the Gram blocks
    ``Y[a, b] = B_a^T S B_b``, ``Y_P[a, b] = B_a^T P B_b`` (two products of size ``M m x n``):

    * ``(H^T W H)[l, k] = sum_{j < M-1-k} Y[j + k - l, j] + Y_P[M-1-l, M-1-k]`` for ``l <= k``
      (cumulative sums along the block diagonals of ``Y``: gathers and one ``cumsum``);
    * ``(H^T w)[l] = sum_{s >= l} B_(s-l)^T w_(s+1)`` (one product ``w B`` and a gather);
    * row ``j`` of step ``r`` of ``C H`` at block ``l`` is ``(C B_(r-1-l))[j]`` (one product
      ``C B``), so a constraint matrix's entries are a gather from it.

    Exact (the same sums in another order). Every index array is computed here, once.
    :meth:`set_weights` fixes ``S`` and ``P``; :meth:`step` then computes all three from two
    products, ``[S; P; C] B`` and the batched Gram ``B^T [S B, P B]`` (the same entries as the
    separate methods up to rounding: one call of ~5 us instead of five at the LMPC's sizes).

    Parameters
    ----------
    M, n, m : int
        Horizon, states, inputs.
    C : array_like (q, n)
        Constraint rows of one step.
    """

    def __init__(self, M: int, n: int, m: int, C):
        self.M, self.n, self.m = M, n, m
        self.C = np.asarray(C, float)
        q, Mm = self.C.shape[0], M * m
        if self.C.shape != (q, n):
            raise DimensionError(f"ToeplitzQp: C must have {n} columns, got shape {self.C.shape}")
        self.q = q
        jj, t, i, j = np.meshgrid(np.arange(M), np.arange(M), np.arange(m), np.arange(m), indexing="ij")
        # D[jj, d] = Y[jj + d, jj] (zero past the horizon: index Mm^2 of the padded Y); summed
        # along its first axis, so that the cumulative sum runs over contiguous rows
        a = t + jj
        self._d_idx = np.where(a < M, (a * m + i) * Mm + jj * m + j, Mm * Mm).ravel()
        # the full Hessian from the cumulative sums Cc (M + 1, M, m, m), Cc[N, d] = sum_{jj<N} D[jj, d],
        # and Y_P
        lk = np.arange(Mm)
        (l, ii), (k, jx) = np.divmod(lk[:, None], m), np.divmod(lk[None, :], m)
        lo, hi = np.minimum(l, k), np.maximum(l, k)
        r_i, r_j = np.where(l <= k, ii, jx), np.where(l <= k, jx, ii)     # the (lo, hi) block's entry
        r_i, r_j = np.where(l == k, np.minimum(ii, jx), r_i), np.where(l == k, np.maximum(ii, jx), r_j)   # symmetric
        self._c_idx = ((((M - 1 - hi) * M + (hi - lo)) * m + r_i) * m + r_j).ravel()
        self._p_idx = (((M - 1 - lo) * m + r_i) * Mm + (M - 1 - hi) * m + r_j).ravel()
        self._Yd = np.zeros(Mm * Mm + 1)
        self._D = np.zeros((M, M, m * m))
        self._Cc = np.zeros((M + 1, M, m * m))
        self._L = np.tril(np.ones((M, M)))
        self._tmp = np.zeros(Mm * Mm)
        # gradient: G[l, s'] = V[l + s', s' m + i]
        l, s, i = np.meshgrid(np.arange(M), np.arange(M), np.arange(m), indexing="ij")
        self._g_idx = np.where(l + s < M, (l + s) * Mm + s * m + i, M * Mm).ravel()
        self._V = np.zeros(M * Mm + 1)
        self._G = np.zeros(M * M * m)
        self._cb = np.zeros(q * Mm + 2)
        self._cb[q * Mm] = -1.0                              # the slack entries
        self.SLACK, self.ZERO = q * Mm, q * Mm + 1
        self._values = self._cb                              # the last constraint buffer computed
        # row products: Zs[r, (t, i)] = z[(r - t) m + i] (zero for t > r), from z padded with a zero
        r, t, i = np.meshgrid(np.arange(M), np.arange(M), np.arange(m), indexing="ij")
        self._shift = np.where(r >= t, (r - t) * m + i, Mm).reshape(M, Mm)
        self._zpad = np.zeros(Mm + 1)

    def set_weights(self, S, P) -> None:
        """Fix the stage weight ``S`` and terminal weight ``P`` (n x n) for :meth:`step`."""
        n, q, Mm = self.n, self.q, self.M * self.m
        S, P = np.asarray(S, float), np.asarray(P, float)
        if S.shape != (n, n) or P.shape != (n, n):
            raise DimensionError(f"ToeplitzQp.set_weights: S and P must be ({n}, {n}), got {S.shape}, {P.shape}")
        self._K = np.vstack([S, P, self.C])
        self._KB = np.zeros((2 * n + q) * Mm + 2)          # [S B; P B; C B] (row-major), then -1, 0
        self._KB[-2] = -1.0
        self._G2 = np.zeros(2 * Mm * Mm + 1)               # [B^T S B, B^T P B] (row-major), then 0
        self._d2 = np.where(self._d_idx == Mm * Mm, 2 * Mm * Mm, self._d_idx)
        self._p2 = self._p_idx + Mm * Mm
        self._hp, self._hc = self._p2, self._c_idx                 # the Hessian entries step computes

    def set_hessian_entries(self, entries=None) -> None:
        """Make :meth:`step` compute only the Hessian's entries at the flat (C-order) indices
        ``entries`` into a vector (None: the whole matrix, the default)."""
        if entries is None:
            self._hp, self._hc = self._p2, self._c_idx
        else:
            e = np.asarray(entries, np.intp)
            self._hp, self._hc = self._p2[e], self._c_idx[e]

    def step(self, Bf, w, hess, grad) -> np.ndarray:
        """:meth:`hessian` (into ``hess``: the matrix, or the vector of the entries of
        :meth:`set_hessian_entries`), :meth:`gradient` (into ``grad``) and :meth:`constraint_values`
        (returned) for the weights of :meth:`set_weights`."""
        M, n, Mm = self.M, self.n, self.M * self.m
        KB, G2 = self._KB, self._G2
        np.matmul(self._K, Bf, out=KB[:-2].reshape(-1, Mm))
        np.matmul(Bf.T, KB[:2 * n * Mm].reshape(2, n, Mm), out=G2[:-1].reshape(2, Mm, Mm))
        G2.take(self._d2, out=self._D.reshape(-1), mode="clip")
        np.matmul(self._L, self._D.reshape(M, -1), out=self._Cc[1:].reshape(M, -1))     # cumulative sums
        flat = hess.reshape(-1)
        G2.take(self._hp, out=flat, mode="clip")
        flat += self._Cc.reshape(-1).take(self._hc, out=self._tmp[:flat.size], mode="clip")
        self.gradient(Bf, w, grad)
        self._values = KB[2 * n * Mm:]
        return self._values

    def hessian(self, Bf, S, P, out) -> np.ndarray:
        """``out[:] = H^T blkdiag(S, .., S, P) H`` (Mm x Mm) for ``Bf = [B_0 .. B_(M-1)]`` (n, Mm)."""
        M, m, Mm = self.M, self.m, self.M * self.m
        np.matmul(Bf.T, S @ Bf, out=self._Yd[:-1].reshape(Mm, Mm))
        YP = Bf.T @ (P @ Bf)
        np.take(self._Yd, self._d_idx, out=self._D.reshape(-1))
        np.matmul(self._L, self._D.reshape(M, -1), out=self._Cc[1:].reshape(M, -1))     # cumulative sums
        flat = out.reshape(-1)
        np.take(YP.reshape(-1), self._p_idx, out=flat)
        flat += np.take(self._Cc.reshape(-1), self._c_idx, out=self._tmp)
        return out

    def gradient(self, Bf, w, out) -> np.ndarray:
        """``out[:] = H^T [w_1; ..; w_M]`` for per-step vectors ``w`` (M, n)."""
        M, m = self.M, self.m
        np.matmul(w, Bf, out=self._V[:-1].reshape(M, M * m))
        self._V.take(self._g_idx, out=self._G, mode="clip").reshape(M, M, m).sum(axis=1, out=out.reshape(M, m))
        return out

    @property
    def values(self) -> np.ndarray:
        """The constraint buffer of the last :meth:`step` or :meth:`constraint_values`."""
        return self._values

    def row_products(self, z) -> np.ndarray:
        """``[C H_1 z, .., C H_M z]`` as an (M, q) array for the constraint entries of the last
        :meth:`step` or :meth:`constraint_values` (``z`` shifted by one gather, then one product
        with the ``C B_t`` blocks)."""
        q, Mm = self.q, self.M * self.m
        self._zpad[:Mm] = z
        return self._zpad.take(self._shift, mode="clip") @ self._values[:q * Mm].reshape(q, Mm).T

    def constraint_values(self, Bf) -> np.ndarray:
        """The buffer ``[C B_0 .. C B_(M-1) (row-major), -1, 0]`` that :meth:`entry_index` indexes."""
        np.matmul(self.C, Bf, out=self._cb[:self.SLACK].reshape(self.q, -1))
        self._values = self._cb
        return self._cb

    def entry_index(self, rows, cols) -> np.ndarray:
        """Index into :meth:`constraint_values` of the entries ``(rows, cols)`` of the stacked
        constraint matrix ``[C H_1 .. C H_M]`` (row ``r q + j``: step ``r + 1``, row ``j`` of ``C``)
        followed by slack columns (``-1``). Entries above the block diagonal index a zero."""
        M, m, q, Mm = self.M, self.m, self.q, self.M * self.m
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        r, j = np.divmod(rows, q)
        l, i = np.divmod(np.minimum(cols, Mm - 1), m)
        z = np.where(l <= r, j * Mm + (r - l) * m + i, self.ZERO)
        return np.where(cols < Mm, z, self.SLACK)

    def dense_rows(self, values=None) -> np.ndarray:
        """The stacked ``[C H_1; ..; C H_M]`` (M q, Mm) from the buffer of the last
        :meth:`constraint_values` or :meth:`step` (for checks)."""
        values = self._values if values is None else values
        rows, cols = np.meshgrid(np.arange(self.M * self.q), np.arange(self.M * self.m), indexing="ij")
        return values[self.entry_index(rows.ravel(), cols.ravel())].reshape(rows.shape)
