"""drake_coop.linear.reduction: balanced truncation against the Hankel operator and the H-inf norm,
and synthesis on a truncated plant analysed on the full one."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError, StabilityError
from drake_coop.linear import StateSpace, hinf_norm
from drake_coop.linear.reduction import balanced_truncation, hankel_singular_values


def _random_stable(seed, n=6, m=2, p=2):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)),
                      inputs={"w": m}, outputs={"z": p})


def _difference(G, Gr):
    n, r = G.n_states, Gr.n_states
    A = np.block([[G.A, np.zeros((n, r))], [np.zeros((r, n)), Gr.A]])
    return StateSpace(A, np.vstack([G.B, Gr.B]), np.hstack([G.C, -Gr.C]), G.D - Gr.D)


@pytest.mark.parametrize("seed", [0, 1])
def test_hankel_singular_values_from_quadrature_gramians(seed):
    """Independent: the gramians as integrals of the impulse responses (Simpson's rule on
    exp(A t) B), not Lyapunov equations; the Hankel singular values are sqrt(eig(Wc Wo))."""
    import scipy.linalg as sla

    G = _random_stable(seed, n=4, m=2, p=2)
    h, steps = 0.004, 20000  # t up to 80: exp(-0.5 t) < 1e-17
    E = sla.expm(G.A * h)
    Xc, Xo = G.B.copy(), G.C.T.copy()
    Wc, Wo = np.zeros((4, 4)), np.zeros((4, 4))
    for k in range(steps + 1):
        w = 1.0 if k in (0, steps) else (4.0 if k % 2 else 2.0)
        Wc += w * Xc @ Xc.T
        Wo += w * Xo @ Xo.T
        Xc, Xo = E @ Xc, E.T @ Xo
    Wc *= h / 3.0
    Wo *= h / 3.0
    hsv = np.sort(np.sqrt(np.abs(np.linalg.eigvals(Wc @ Wo))))[::-1]
    assert hsv == pytest.approx(hankel_singular_values(G), rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_truncation_error_is_within_the_bound(seed):
    G = _random_stable(seed)
    hsv = hankel_singular_values(G)
    tol = 0.5 * (hsv[3] + hsv[4]) / hsv[0]  # keep four states
    Gr, bound = balanced_truncation(G, tol)
    assert Gr.n_states == 4
    assert bound == pytest.approx(2 * hsv[4:].sum())
    err = hinf_norm(_difference(G, Gr))
    assert err <= bound * (1 + 1e-6)
    assert err >= hsv[4] * (1 - 1e-6)  # and no better than the first removed value allows
    assert dict(Gr.inputs) == dict(G.inputs) and dict(Gr.outputs) == dict(G.outputs)


def test_truncation_removes_uncontrollable_and_unobservable_states():
    G = _random_stable(3, n=4)
    n = 4
    # two states appended: one no input reaches, one no output sees
    A = np.block([[G.A, np.zeros((n, 2))], [np.zeros((2, n)), np.diag([-1.0, -3.0])]])
    B = np.vstack([G.B, [[0.0, 0.0], [1.0, 2.0]]])
    C = np.hstack([G.C, [[5.0, 0.0], [1.0, 0.0]]])
    Gbig = StateSpace(A, B, C, G.D, inputs={"w": 2}, outputs={"z": 2})
    Gr, bound = balanced_truncation(Gbig)
    assert Gr.n_states == n and bound < 1e-7
    assert hinf_norm(_difference(Gbig, Gr)) < 1e-6
    same, b0 = balanced_truncation(G, 0.0)
    assert same is G and b0 == 0.0


def test_truncation_errors():
    G = _random_stable(0)
    with pytest.raises(StabilityError):
        balanced_truncation(G.copy(A=G.A + 10 * np.eye(G.n_states)))
    with pytest.raises(DimensionError):
        balanced_truncation(G, -1.0)
