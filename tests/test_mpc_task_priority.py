"""Task prioritization (5.13)-(5.26): null-space projections, strict priority, the task cost."""

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from drake_coop.errors import DimensionError
from drake_coop.mpc.task_priority import (DISSERTATION_PRIORITY, null_space_recursion, relative_task_matrix,
                                          state_subset_tasks)


def _random_tasks(seed, n_s, sizes):
    rng = np.random.default_rng(seed)
    return [rng.standard_normal((k, n_s)) for k in sizes], rng


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n_s=st.integers(3, 12), sizes=st.lists(st.integers(1, 4), min_size=1, max_size=5))
@example(seed=1062, n_s=3, sizes=[3])  # a full-rank first task: Phi_1 is round-off, and must be symmetric too
def test_projections_are_idempotent_symmetric_and_nested(seed, n_s, sizes):
    Ms, _ = _random_tasks(seed, n_s, sizes)
    rec = null_space_recursion(Ms)
    for t, Phi in enumerate(rec.Phi):
        np.testing.assert_allclose(Phi @ Phi, Phi, atol=1e-9)
        np.testing.assert_allclose(Phi, Phi.T, atol=1e-12)
        for M in Ms[:t + 1]:                        # Phi_t annihilates every task up to t
            np.testing.assert_allclose(M @ Phi, 0.0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n_s=st.integers(3, 12), sizes=st.lists(st.integers(1, 4), min_size=2, max_size=5))
def test_lower_priority_task_never_changes_higher_priority_velocity(seed, n_s, sizes):
    Ms, rng = _random_tasks(seed, n_s, sizes)       # possibly conflicting (more rows than n_s)
    rec = null_space_recursion(Ms)
    eps = rng.standard_normal(sum(sizes))
    S = rec.velocities(eps)
    for t in range(1, len(Ms)):
        for tau in range(t):
            np.testing.assert_allclose(Ms[tau] @ S[t], Ms[tau] @ S[t - 1], atol=1e-9)
    # and a different lower-priority request leaves the highest task velocity unchanged
    eps2 = eps.copy()
    eps2[sizes[0]:] = rng.standard_normal(eps.size - sizes[0])
    np.testing.assert_allclose(Ms[0] @ rec.velocities(eps2)[-1], Ms[0] @ S[-1], atol=1e-9)


def test_compatible_tasks_are_all_achieved():
    Ms, rng = _random_tasks(7, 10, [3, 3, 2])
    eps = rng.standard_normal(8)
    S = null_space_recursion(Ms).velocities(eps)[-1]
    np.testing.assert_allclose(np.vstack(Ms) @ S, eps, atol=1e-9)


def test_relative_task_matrix_5_14():
    M = relative_task_matrix([0, 1, 2], 12, a_ij=0.5)
    xj, xi = np.arange(12.0), np.ones(12)
    np.testing.assert_allclose(M @ np.concatenate([xj, xi]), 0.5 * (xj[:3] - xi[:3]))
    with pytest.raises(DimensionError):
        relative_task_matrix([12], 12)


def test_task_cost_weights_decrease_with_priority_remark_5_2_1():
    tasks = state_subset_tasks(DISSERTATION_PRIORITY)
    assert [t.name for t in tasks.ordered] == ["e", "p", "v", "w"]
    cost = tasks.cost(np.eye(12))
    gamma = np.diag(cost.Q_eps)                        # in priority order
    assert all(gamma[3 * k] >= gamma[3 * (k + 1)] - 1e-12 for k in range(3))
    assert np.linalg.eigvalsh(cost.Q_eps).min() > -1e-12
    # a DARE-like dense Q_s keeps the cost PSD and the e-x partition (5.24) consistent
    rng = np.random.default_rng(0)
    A = rng.standard_normal((12, 12))
    c2 = tasks.cost(A @ A.T + np.eye(12))
    (W11, W12), (W21, W22) = c2.blocks
    x_ref, x = rng.standard_normal(12), rng.standard_normal(12)
    z = np.concatenate([x_ref, x])
    big = np.block([[W11, W12], [W21, W22]])
    assert np.isclose(z @ big @ z, c2.value(x_ref, x))
    assert np.linalg.eigvalsh(c2.W).min() > 0
    Qbar = c2.horizon_blocks(3)
    assert Qbar[0][0].shape == (36, 36)


def test_bad_priority_maps_are_refused():
    with pytest.raises(DimensionError):
        state_subset_tasks({"p": 1, "q": 2})
    with pytest.raises(DimensionError):
        state_subset_tasks({"p": 1, "v": 1})
    with pytest.raises(DimensionError):
        null_space_recursion([np.eye(3), np.eye(4)])
