"""drake_coop.lmi.sequential: convex-concave sequential LMIs on BMIs."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.lmi import Bmi, Formulation, he, sequential_lmi, solve_fixed


def sof_formulation(A, B, C, margin=1e-8):
    """Static output feedback decay-rate problem: minimize t with
    X(A + B K C) + (A + B K C)'X <= t I ... written as the BMI X B K C + (.)' + he(X A) - t I <= 0
    with X >= I (so t bounds the Lyapunov decay), a classic bilinear problem."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]

    def formulate(prob):
        X = prob.symmetric(n, "X")
        K = prob.full(m, p, "K")
        t = prob.scalar("t")
        prob.add_lmi(X - np.eye(n), ">=", name="X >= I")
        prob.add_lmi(100.0 * np.eye(n) - X, ">=", name="X <= 100 I")
        prob.add_linear(K, "<=", 5.0)
        prob.add_linear(K, ">=", -5.0)
        Xb = B.T @ X                     # m x n
        Yb = K @ C                        # m x n
        Z = he(X @ A) - t * np.eye(n)
        return Formulation(t, [Bmi(Xb, Yb, Z, "lyapunov", margin)], proximal=("K",))

    return formulate


def test_sequential_descends_and_stays_feasible():
    rng = np.random.default_rng(4)
    n, m, p = 4, 1, 2
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    formulate = sof_formulation(A, B, C)
    start, _ = solve_fixed(formulate, {"K": np.zeros((m, p))})
    res = sequential_lmi(formulate, start, max_iter=40, tol=1e-6)
    objs = res.objectives
    assert len(objs) >= 3
    assert res.monotone(tol=1e-7)
    assert res.all_feasible(tol=1e-7)
    assert objs[-1] < objs[0] - 1e-3  # output feedback does improve the decay bound here
    # independent check of the final point: the closed-loop Lyapunov inequality holds
    K = res.final.values["K"]
    X = res.final.values["X"]
    Acl = A + B @ K @ C
    t = res.final.objective
    assert np.linalg.eigvalsh(Acl.T @ X + X @ Acl - t * np.eye(n)).max() <= 1e-6


def test_solve_fixed_refuses_a_bilinear_leftover():
    A, B, C = -np.eye(2), np.ones((2, 1)), np.ones((1, 2))
    with pytest.raises(DimensionError, match="stays bilinear"):
        solve_fixed(sof_formulation(A, B, C), {"t": 1.0})
