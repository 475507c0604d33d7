"""Cooperative task prioritization, (5.13)-(5.26).

A task of agent ``i`` on a state subset ``t`` is ``eps_t = a_ij (xhat_j - xhat_i)`` (5.13), with
the task-space velocity ``eps_t' = M_t S'`` (5.14)-(5.15), ``S = [x_j; x_i]`` the local state
space (LSS). Tasks are stacked by priority with the null-space recursion (5.17)-(5.18):

    S'_1 = M_1^+ eps'_1,             Phi_1 = I - M_1^+ M_1
    S'_t = S'_{t-1} + (M_t Phi_{t-1})^+ (eps'_t - M_t S'_{t-1})
    Phi_t = Phi_{t-1} - (M_t Phi_{t-1})^+ (M_t Phi_{t-1}),

so that ``col{S'_t} = Psi eps'`` (5.19), linear in the stacked task velocity. The task cost
(5.21)/(5.23) is ``eps^T Psi^T diag{Q_s} Psi eps = eps^T Q_eps eps``.

Reading of the dissertation used here (it is not explicit): ``S'`` in (5.19)-(5.20) stacks the
intermediate ``S'_1 .. S'_T``, which is what gives Remark 5.2.1's decreasing weights
``gamma_1 >= ... >= gamma_T`` (a task enters every later stage); ``Q_s`` weighs each half (``x_j``
and ``x_i``) of every stage, i.e. the weight is ``I_T kron diag(Q_s, Q_s)`` ((5.21) prints two
blocks). The partition (5.24) is of the cost written on ``[x_ref; x]``.

Examples
--------
>>> import numpy as np
>>> tasks = state_subset_tasks({"p": 2, "v": 3, "e": 1, "w": 4})
>>> [t.name for t in tasks.ordered]
['e', 'p', 'v', 'w']
>>> tc = tasks.cost(np.eye(12))
>>> np.round(np.diag(tc.W)[[0, 3, 6, 9]], 3).tolist()   # p, v, e, w weights: 3, 2, 4, 1 stages
[1.5, 1.0, 2.0, 0.5]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.plants.quadrotor import N_X, STATE_GROUPS

__all__ = ["NullSpaceRecursion", "null_space_recursion", "relative_task_matrix", "Task", "TaskSet",
           "TaskCost", "state_subset_tasks", "QUADROTOR_SUBSETS", "DISSERTATION_PRIORITY"]

#: State subsets of the quadrotor (5.1): position, velocity, Euler angles, body rates.
QUADROTOR_SUBSETS = {name: tuple(range(N_X)[group]) for name, group in STATE_GROUPS.items()}
#: The priority map {P_p, P_v, P_e, P_w} = {2, 3, 1, 4} of section 5.3.
DISSERTATION_PRIORITY = {"p": 2, "v": 3, "e": 1, "w": 4}


def _pinv(M, scale: float, rtol: float = 1e-10):
    """Pseudo-inverse with singular values below ``rtol * scale`` treated as zero, where ``scale``
    is the size of the task matrix itself: a task already in the span of higher ones (``M_t Phi``
    = round-off) must contribute nothing, not the inverse of its round-off."""
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    keep = s > rtol * max(scale, 1e-300)
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


@dataclass(frozen=True)
class NullSpaceRecursion:
    """Result of (5.17)-(5.19): the projectors ``Phi_t`` and the maps ``Psi_t`` with
    ``S'_t = Psi_t eps'``; ``Psi`` stacks them (5.19)."""

    Phi: tuple
    Psi_stages: tuple
    task_sizes: tuple

    @property
    def Psi(self) -> np.ndarray:
        return np.vstack(self.Psi_stages)

    def velocities(self, eps_dot) -> list:
        """``[S'_1, ..., S'_T]`` for the stacked task velocity ``eps_dot``."""
        e = np.asarray(eps_dot, float)
        if e.shape != (sum(self.task_sizes),):
            raise DimensionError(f"task velocity: expected ({sum(self.task_sizes)},), got {e.shape}")
        return [P @ e for P in self.Psi_stages]


def null_space_recursion(Ms) -> NullSpaceRecursion:
    """The task-priority recursion (5.17)-(5.18) for task matrices ``M_1, ..., M_T`` (highest first).

    Parameters
    ----------
    Ms : sequence of array_like
        ``M_t`` of shape ``(n_t, n_s)``, all with the same number of columns (the LSS size).

    Returns
    -------
    NullSpaceRecursion
    """
    Ms = [np.atleast_2d(np.asarray(M, float)) for M in Ms]
    if not Ms:
        raise DimensionError("null_space_recursion: at least one task matrix is needed")
    n_s = Ms[0].shape[1]
    bad = [k for k, M in enumerate(Ms) if M.shape[1] != n_s]
    if bad:
        raise DimensionError(f"null_space_recursion: M_{bad[0] + 1} has {Ms[bad[0]].shape[1]} columns, "
                             f"expected {n_s} like M_1")
    sizes = tuple(M.shape[0] for M in Ms)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    n_eps = int(offsets[-1])

    def pick(t):
        E = np.zeros((sizes[t], n_eps))
        E[:, offsets[t]:offsets[t + 1]] = np.eye(sizes[t])
        return E

    Mp = _pinv(Ms[0], np.linalg.norm(Ms[0], 2))
    Psi = Mp @ pick(0)
    Phi = np.eye(n_s) - Mp @ Ms[0]
    Phi = 0.5 * (Phi + Phi.T)                          # as every later stage: a symmetric projector
    Phis, Psis = [Phi], [Psi]
    for t in range(1, len(Ms)):
        MP = Ms[t] @ Phi
        MPp = _pinv(MP, np.linalg.norm(Ms[t], 2))
        Psi = Psi + MPp @ (pick(t) - Ms[t] @ Psi)
        Phi = Phi - MPp @ MP
        Phi = 0.5 * (Phi + Phi.T)                      # symmetric projector; remove round-off asymmetry
        Phis.append(Phi)
        Psis.append(Psi)
    return NullSpaceRecursion(tuple(Phis), tuple(Psis), sizes)


def relative_task_matrix(selection, n_x: int, a_ij: float = 1.0) -> np.ndarray:
    """``M_t = a_ij [E_t, -E_t]`` (5.14) on ``S = [x_j; x_i]`` for the state indices ``selection``."""
    sel = list(selection)
    if not sel or min(sel) < 0 or max(sel) >= n_x:
        raise DimensionError(f"relative_task_matrix: indices {sel} outside a state of size {n_x}")
    E = np.eye(n_x)[sel]
    return a_ij * np.hstack([E, -E])


@dataclass(frozen=True)
class Task:
    """A relative-state task (5.13) on the named state subset ``indices`` with its priority."""

    name: str
    indices: tuple
    priority: int


@dataclass(frozen=True)
class TaskCost:
    """The task cost of (5.21)-(5.26) for one prediction step.

    ``Q_eps`` weighs the task vector in priority order; ``W`` is the same cost on the state error
    ``e = xhat_j - xhat_i`` in state order (``L = e^T W e``), and ``blocks`` its partition (5.24)
    on ``[x_ref; x]``: ``((W, -W), (-W, W))``.
    """

    Q_eps: np.ndarray
    W: np.ndarray
    order: tuple
    recursion: NullSpaceRecursion

    @property
    def blocks(self):
        return ((self.W, -self.W), (-self.W, self.W))

    def horizon_blocks(self, M: int):
        """``Qbar_eps,**`` of (5.26): each block repeated on the diagonal ``M`` times."""
        I = np.eye(int(M))
        return tuple(tuple(np.kron(I, B) for B in row) for row in self.blocks)

    def value(self, x_ref, x) -> float:
        e = np.asarray(x_ref, float) - np.asarray(x, float)
        return float(e @ self.W @ e)


@dataclass(frozen=True)
class TaskSet:
    """Tasks of one agent on state subsets, ordered by priority (1 = highest)."""

    tasks: tuple
    n_x: int
    a_ij: float = 1.0

    @property
    def ordered(self) -> tuple:
        return tuple(sorted(self.tasks, key=lambda t: t.priority))

    @property
    def permutation(self) -> np.ndarray:
        """State indices in task order (the map from state order to stacked ``eps``)."""
        return np.concatenate([np.asarray(t.indices, int) for t in self.ordered])

    def matrices(self) -> list:
        return [relative_task_matrix(t.indices, self.n_x, self.a_ij) for t in self.ordered]

    def recursion(self) -> NullSpaceRecursion:
        return null_space_recursion(self.matrices())

    def cost(self, Q_s) -> TaskCost:
        """The task cost for the LSS weight ``Q_s`` (n_x, n_x), applied to both halves of every stage."""
        Q_s = np.asarray(Q_s, float)
        if Q_s.shape != (self.n_x, self.n_x):
            raise DimensionError(f"task cost: Q_s must be ({self.n_x}, {self.n_x}), got {Q_s.shape}")
        rec = self.recursion()
        T = len(rec.Psi_stages)
        Q_S = np.kron(np.eye(T), np.kron(np.eye(2), Q_s))
        Psi = rec.Psi
        Q_eps = Psi.T @ Q_S @ Psi
        Q_eps = 0.5 * (Q_eps + Q_eps.T)
        perm = self.permutation
        P = np.eye(self.n_x)[perm] * self.a_ij          # eps = a_ij P (x_j - x_i) in task order
        W = P.T @ Q_eps @ P
        return TaskCost(Q_eps, 0.5 * (W + W.T), tuple(t.name for t in self.ordered), rec)


def state_subset_tasks(priority: dict, subsets: dict | None = None, n_x: int = 12, a_ij: float = 1.0) -> TaskSet:
    """Tasks on named state subsets with a priority map, e.g. ``{"p": 2, "v": 3, "e": 1, "w": 4}``.

    Parameters
    ----------
    priority : dict
        Subset name -> priority (distinct positive integers).
    subsets : dict, optional
        Subset name -> state indices (default :data:`QUADROTOR_SUBSETS`).
    n_x : int
        State size.
    a_ij : float
        Edge weight of the neighbour (5.3); > 0.
    """
    subsets = QUADROTOR_SUBSETS if subsets is None else subsets
    unknown = [k for k in priority if k not in subsets]
    if unknown:
        raise DimensionError(f"priority map names unknown state subsets {unknown}; known: {sorted(subsets)}")
    values = list(priority.values())
    if len(set(values)) != len(values) or min(values) < 1:
        raise DimensionError(f"priorities must be distinct integers >= 1, got {priority}")
    if not a_ij > 0:
        raise DimensionError(f"edge weight a_ij must be > 0, got {a_ij}")
    return TaskSet(tuple(Task(k, tuple(subsets[k]), int(v)) for k, v in priority.items()), int(n_x), float(a_ij))
