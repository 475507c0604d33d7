"""The distributed model of chapter 4: agents, the synthetic agent cG, neutral supply rates.

Agent ``i`` (4.4)::

    dx_i = A x_i + B1 w1_i + B w_i,   z1_i = C1 x_i + D1 w1_i + E1 w_i,   z_i = C x_i + F1 w1_i.

The synthetic agent cG (Fig. 4.2) holds the adjacency: it is static, its spatial input is
``cw = col{z_i}`` and its spatial output ``cz = (Upsilon kron I) cw``; every agent talks to cG
only, through an *ideal* interconnection of weight one, (4.12): ``cw_i = z_i``, ``w_i = cz_i``.
Its own performance channel ``cz1 = (Upsilon kron I) cw1`` (the second row of (4.22)) is what
makes Theorem 4.3.2's gamma a bound for the *modified* system ``diag(H, Upsilon)``.

Supply rates (4.9) on the ideal edges, ordered ``[w_i; z_i]``::

    Phi_i = [w_i; z_i]' [[Y11_i, Y12_i], [Y12_i', Y22_i]] [w_i; z_i],

and cG's rate on the same edge is fixed by neutrality (4.13) through (4.23):
``cY11 = -Y22_i``, ``cY12 = -Y12_i'``, ``cY22 = -Y11_i``, so ``sum_i Phi_i + Phi_c = 0`` along
every trajectory. :func:`neutrality_residual` checks this on signals.

All inequalities are written in the gamma^2-scaled variables of the bounded real lemma (storage
``gamma^2 X``, rates ``gamma^2 Y``; ``g = gamma^2``), in which (4.24) reads, for agent i on
``[x; w1; w]``::

    [[He(X A), X B1, X B], [*, -g I, 0], [*, *, 0]] + [C1 D1 E1]'[C1 D1 E1] + N' Y N  <  0,
    N = [[0, 0, I], [C, F1, 0]]                       (the agent rows of (4.16)-(4.21))

and for cG on ``cw`` (Upsilon standing for ``Upsilon kron I``, hats for block-diagonal stacks)::

    -(Y22^ + He(Y12^' Upsilon) + Upsilon' Y11^ Upsilon)  <=  0       (spatial part)
    Upsilon' Upsilon - g I  <=  0                                     (own channel, Thm 4.3.2)

The only non-linear terms are ``Y12^' Upsilon`` (bilinear, (4.39)-(4.41)) and
``Upsilon' Y11^ Upsilon`` (the quadratic term (4.42) approximates).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.parallel import map_on

__all__ = ["AgentBlocks", "agent_blocks", "cooperative_blocks", "SupplyRate", "SyntheticAgent",
           "neutral_rates", "neutrality_residual", "agent_matrix", "synthetic_matrix",
           "synthetic_performance_matrix", "agent_margin"]


@dataclass(frozen=True)
class AgentBlocks:
    """The matrices of one agent (4.4)."""

    A: np.ndarray
    B1: np.ndarray
    B: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    E1: np.ndarray
    C: np.ndarray
    F1: np.ndarray
    name: str = ""

    @property
    def n_x(self) -> int:
        return self.A.shape[0]

    @property
    def n_w1(self) -> int:
        return self.B1.shape[1]

    @property
    def n_w(self) -> int:
        return self.B.shape[1]

    @property
    def n_z(self) -> int:
        return self.C.shape[0]

    @property
    def n_z1(self) -> int:
        return self.C1.shape[0]

    @functools.cached_property
    def key(self) -> tuple:
        """The matrices as bytes (equal keys: equal agents)."""
        return tuple((M.shape, np.ascontiguousarray(M, float).tobytes())
                     for M in (self.A, self.B1, self.B, self.C1, self.D1, self.E1, self.C, self.F1))

    def spatial_rows(self) -> np.ndarray:
        """``N = [[0, 0, I], [C, F1, 0]]``: ``[w; z]`` from ``[x; w1; w]`` ((4.21))."""
        nx, m1, nw, nz = self.n_x, self.n_w1, self.n_w, self.n_z
        return np.block([[np.zeros((nw, nx)), np.zeros((nw, m1)), np.eye(nw)],
                         [self.C, self.F1, np.zeros((nz, nw))]])

    def performance_rows(self) -> np.ndarray:
        """``[C1, D1, E1]``: ``z1`` from ``[x; w1; w]``."""
        return np.hstack([self.C1, self.D1, self.E1])


def agent_blocks(G: StateSpace, performance=("w1", "z1"), spatial=("w", "z")) -> AgentBlocks:
    """The blocks (4.4) of one agent from its named groups (no spatial feedthrough allowed)."""
    w1, z1 = performance
    w, z = spatial
    iw1, iw = G.input_index(w1), G.input_index(w)
    oz1, oz = G.output_index(z1), G.output_index(z)
    if np.any(G.D[np.ix_(oz, iw)]):
        raise DimensionError(f"distributed synthesis: agent {G.name!r} has a feedthrough from {w!r} to {z!r}; "
                             "(4.4) needs it zero")
    if len(iw) != len(oz):
        raise DimensionError(f"distributed synthesis: agent {G.name!r} has {len(iw)} spatial inputs but "
                             f"{len(oz)} spatial outputs")
    return AgentBlocks(G.A, G.B[:, iw1], G.B[:, iw], G.C[oz1], G.D[np.ix_(oz1, iw1)], G.D[np.ix_(oz1, iw)],
                       G.C[oz], G.D[np.ix_(oz, iw1)], G.name)


def _agent_blocks_item(item):
    G, performance, spatial = item
    return agent_blocks(G, performance, spatial)


def cooperative_blocks(coop, executor=None) -> list:
    """Per-agent blocks of a CooperativeSystem, extracted agent by agent through ``executor``."""
    return map_on(executor, _agent_blocks_item, [(G, coop.performance, coop.spatial) for G in coop.agents])


@dataclass(frozen=True)
class SupplyRate:
    """``Phi = [w; z]' [[Y11, Y12], [Y12', Y22]] [w; z]`` (4.9)."""

    Y11: np.ndarray
    Y12: np.ndarray
    Y22: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        return np.block([[self.Y11, self.Y12], [self.Y12.T, self.Y22]])

    def value(self, w, z) -> float:
        v = np.concatenate([np.ravel(w), np.ravel(z)])
        return float(v @ self.matrix @ v)


def neutral_rates(rates) -> SupplyRate:
    """cG's supply rate on the stacked edges, (4.23): block diagonals of ``-Y22_i``, ``-Y12_i'``,
    ``-Y11_i``, ordered ``[cw; cz] = [col z_i; col w_i]``."""
    from scipy.linalg import block_diag

    return SupplyRate(block_diag(*[-r.Y22 for r in rates]), block_diag(*[-r.Y12.T for r in rates]),
                      block_diag(*[-r.Y11 for r in rates]))


def neutrality_residual(rates, upsilon, z_samples) -> float:
    """``max |sum_i Phi_i + Phi_c|`` over samples of the stacked spatial outputs, with the ideal
    interconnections (4.12) ``cw = z``, ``w = cz = (Upsilon kron I) cw``: zero for neutral rates."""
    nz = rates[0].Y22.shape[0]
    U = np.kron(np.asarray(upsilon, float), np.eye(nz))
    cg = neutral_rates(rates)
    worst = 0.0
    for z in np.atleast_2d(z_samples):
        w = U @ z
        phi = sum(r.value(w[i * nz:(i + 1) * nz], z[i * nz:(i + 1) * nz]) for i, r in enumerate(rates))
        worst = max(worst, abs(phi + cg.value(z, w)))  # cG: [cw; cz] = [z; w]
    return worst


@dataclass(frozen=True)
class SyntheticAgent:
    """cG of Fig. 4.2: the static map ``cz = (Upsilon kron I) cw`` plus its own performance
    channel ``cz1 = (Upsilon kron I) cw1``."""

    upsilon: np.ndarray = field(repr=False)
    n_z: int = 1

    @property
    def gain(self) -> np.ndarray:
        return np.kron(np.asarray(self.upsilon, float), np.eye(self.n_z))

    def system(self) -> StateSpace:
        """cG as a static StateSpace with groups ``cw1, cw -> cz1, cz``."""
        K = self.gain
        n = K.shape[0]
        D = np.block([[K, np.zeros((n, n))], [np.zeros((n, n)), K]])
        return StateSpace(np.zeros((0, 0)), np.zeros((0, 2 * n)), np.zeros((2 * n, 0)), D,
                          inputs={"cw1": n, "cw": n}, outputs={"cz1": n, "cz": n}, name="synthetic agent cG")

    def performance_norm(self) -> float:
        """``||Upsilon||_2``, the H-inf norm of cG's own channel."""
        return float(np.linalg.norm(self.gain, 2)) if self.gain.size else 0.0


# ------------------------------------------------------------------ numeric inequalities (4.24)
def agent_matrix(b: AgentBlocks, X, rate: SupplyRate, g: float) -> np.ndarray:
    """Left side of agent i's inequality (4.24) at numeric values (negative definite: holds)."""
    X = np.asarray(X, float)
    m1, nw = b.n_w1, b.n_w
    T1 = np.block([[X @ b.A + b.A.T @ X, X @ b.B1, X @ b.B],
                   [b.B1.T @ X, -g * np.eye(m1), np.zeros((m1, nw))],
                   [b.B.T @ X, np.zeros((nw, m1)), np.zeros((nw, nw))]])
    P, Nm = b.performance_rows(), b.spatial_rows()
    M = T1 + P.T @ P + Nm.T @ rate.matrix @ Nm
    return 0.5 * (M + M.T)


def _agent_margin_group(item):
    """``(max eig, min eig of X)`` for agents of equal matrices ``b``, batched (one eigvalsh call each)."""
    b, X, Y, g = item  # X: (m, nx, nx), Y: (m, 2 nz, 2 nz)
    nx, m1, nw = b.n_x, b.n_w1, b.n_w
    n = nx + m1 + nw
    T = np.zeros((X.shape[0], n, n))
    T[:, :nx, :nx] = X @ b.A + b.A.T @ X
    XB1, XB = X @ b.B1, X @ b.B
    T[:, :nx, nx:nx + m1], T[:, nx:nx + m1, :nx] = XB1, np.swapaxes(XB1, 1, 2)
    T[:, :nx, nx + m1:], T[:, nx + m1:, :nx] = XB, np.swapaxes(XB, 1, 2)
    T[:, nx:nx + m1, nx:nx + m1] -= g * np.eye(m1)
    P, Nm = b.performance_rows(), b.spatial_rows()
    M = T + P.T @ P + Nm.T @ Y @ Nm
    M = 0.5 * (M + np.swapaxes(M, 1, 2))
    ev = np.linalg.eigvalsh(M)[:, -1]
    xe = np.linalg.eigvalsh(0.5 * (X + np.swapaxes(X, 1, 2)))[:, 0]
    return [(float(a), float(c)) for a, c in zip(ev, xe)]


def _same_matrices(a: AgentBlocks, b: AgentBlocks) -> bool:
    return a is b or a.key == b.key


def agent_margin(blocks, Xs, rates, g: float, executor=None, chunk: int = 64) -> list:
    """Per agent ``(max eig of (4.24) agent inequality, min eig of X_i)``, through ``executor``: runs of
    agents with equal matrices (at most ``chunk`` each) are evaluated batched, one item per run."""
    groups, start = [], 0
    for i in range(1, len(blocks) + 1):
        if i == len(blocks) or i - start >= chunk or not _same_matrices(blocks[start], blocks[i]):
            X = np.stack([np.asarray(Xs[k], float) for k in range(start, i)])
            nz = rates[start].Y22.shape[0]
            Y = np.zeros((i - start, 2 * nz, 2 * nz))
            for t, k in enumerate(range(start, i)):
                r = rates[k]
                Y[t, :nz, :nz], Y[t, :nz, nz:], Y[t, nz:, nz:] = r.Y11, r.Y12, r.Y22
                Y[t, nz:, :nz] = r.Y12.T
            groups.append((blocks[start], X, Y, float(g)))
            start = i
    return [r for part in map_on(executor, _agent_margin_group, groups) for r in part]


def _block_diagonal(mats) -> np.ndarray:
    """``diag(M_1, ..., M_n)`` of equal square blocks."""
    S = np.stack([np.atleast_2d(np.asarray(M, float)) for M in mats])
    n, k = S.shape[0], S.shape[1]
    out = np.zeros((n, k, n, k))
    out[np.arange(n), :, np.arange(n), :] = S
    return out.reshape(n * k, n * k)


def synthetic_matrix(upsilon, rates) -> np.ndarray:
    """cG's spatial inequality (4.24), ``-(Y22^ + He(Y12^' U) + U' Y11^ U)`` (<= 0: holds)."""
    nz = rates[0].Y22.shape[0]
    U = np.kron(np.asarray(upsilon, float), np.eye(nz))
    Y11 = _block_diagonal([r.Y11 for r in rates])
    Y12 = _block_diagonal([r.Y12 for r in rates])
    Y22 = _block_diagonal([r.Y22 for r in rates])
    M = -(Y22 + Y12.T @ U + U.T @ Y12 + U.T @ Y11 @ U)
    return 0.5 * (M + M.T)


def synthetic_performance_matrix(upsilon, n_z: int, g: float) -> np.ndarray:
    """cG's own channel: ``U'U - g I`` (<= 0: ``||Upsilon||_2^2 <= g``)."""
    U = np.kron(np.asarray(upsilon, float), np.eye(n_z))
    return U.T @ U - g * np.eye(U.shape[0])
