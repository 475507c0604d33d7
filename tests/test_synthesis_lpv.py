"""Grid LPV synthesis: every frozen closed loop stable with norm <= the certified gamma."""

import dataclasses

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.linear import GridLPV, Parameter, StateSpace, hinf_norm
from drake_coop.synthesis import hinf_synthesis, lpv_synthesis


def _plant(rho):
    A = np.array([[0.0, 1.0], [1.0 + rho, -0.5]])  # unstable for every rho
    B = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]])  # w = [d, n], u
    C = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])  # z = [x1, u], y
    D = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.1, 0.0]])
    return StateSpace(A, B, C, D, inputs={"w": 2, "u": 1}, outputs={"z": 2, "y": 1})


@pytest.fixture(scope="module")
def result():
    P = GridLPV([Parameter("rho", (0.0, 1.0, 2.0), rate=1.0)], _plant)
    return P, lpv_synthesis(P)


def test_every_grid_point_is_certified(result):
    P, r = result
    assert len(r.points) == 3
    for pt, v in r.points.items():
        cl = v["closed_loop"]
        assert cl.is_stable() and v["certificate"].verify()
        assert hinf_norm(cl) <= r.gamma
    # common storage costs something, but never beats the pointwise optimum
    worst_lti = max(hinf_synthesis(P.grid_system(*pt)).gamma_opt for pt in P.points)
    assert r.gamma >= worst_lti * (1 - 1e-3)


def test_scheduled_controller_interpolates(result):
    P, r = result
    K = r.controller.at(rho=0.5)
    cl = P.at(rho=0.5).lft_lower(K, inputs="u", outputs="y")
    assert cl.is_stable() and list(K.inputs) == ["y"]
    assert hinf_norm(cl) <= 1.5 * r.gamma  # heuristic between grid points, not certified


def _grid(rate=float("inf"), values=(0.0, 1.0, 2.0)):
    return GridLPV([Parameter("rho", values, rate=rate)], _plant)


@pytest.fixture(scope="module")
def by_storage():
    """gamma_opt and the syntheses: constant storage, frozen (rate 0, quadratic), rate-bounded (linear)."""
    out = {"constant": lpv_synthesis(_grid())}
    out["frozen"] = lpv_synthesis(_grid(0.0), basis=2)
    for nu in (0.5, 50.0):
        out[nu] = lpv_synthesis(_grid(nu), basis=1)
    return out


def test_frozen_storage_reaches_the_pointwise_optimum(by_storage):
    P, r = _grid(0.0), by_storage["frozen"]
    worst_lti = max(hinf_synthesis(P.grid_system(*pt)).gamma_opt for pt in P.points)
    assert abs(r.gamma_opt - worst_lti) <= 1e-3 * worst_lti
    assert r.timing["storage"] == "3 basis functions"
    for v in r.points.values():
        assert v["closed_loop"].is_stable() and v["certificate"].verify()
        assert hinf_norm(v["closed_loop"]) <= r.gamma
    # each point has its own storage
    S = [v["S"] for v in r.points.values()]
    assert np.linalg.norm(S[0] - S[2]) > 1e-6 * np.linalg.norm(S[0])


def test_rate_bounds_order_the_levels(by_storage):
    """Frozen <= slow <= fast <= constant storage (the constant one holds for any rate)."""
    g = [by_storage[k].gamma_opt for k in ("frozen", 0.5, 50.0, "constant")]
    assert all(a <= b * (1 + 1e-4) for a, b in zip(g, g[1:]))
    assert g[0] < g[-1] * (1 - 1e-3)


def test_rate_certificates_hold_at_every_vertex_and_can_fail(by_storage):
    from drake_coop.synthesis.lpv import RateCertificate

    r = by_storage[0.5]
    for v in r.points.values():
        cert = v["certificate"]
        assert isinstance(cert, RateCertificate) and len(cert.rate_terms) == 2  # +nu, -nu
        assert cert.verify() and hinf_norm(v["closed_loop"]) <= r.gamma
        assert np.allclose(cert.rate_terms[0], -cert.rate_terms[1])
        # not vacuous: a storage moving 1e4 times faster breaks it
        fast = dataclasses.replace(cert, rate_terms=[1e4 * T for T in cert.rate_terms])
        assert not fast.verify()


def test_storage_derivative_is_that_of_the_closed_loop_lyapunov_matrix():
    """dX_cl = E dS E' with one constant M (module docstring), against finite differences, and the
    factorization identities X_cl[:n, :n] = S, inv(X_cl)[:n, :n] = R at every point."""
    from drake_coop.synthesis.lpv import _storages

    rng = np.random.default_rng(3)
    n = 3
    Q = rng.standard_normal((n, n))
    R = Q @ Q.T + n * np.eye(n)
    S0 = np.linalg.inv(R) + np.eye(n)
    W = rng.standard_normal((n, n))
    S1 = 0.1 * (W + W.T)
    h, rho, nu = 1e-5, 0.3, 2.0
    S_pts = [S0 + (rho + t) * S1 for t in (-h, 0.0, h)]
    dS_pts = [[S1]] * 3
    funcs = (np.ones((3, 1)), np.ones((3, 1, 1)), np.array([nu]))
    Xcs, dXs = _storages([R] * 3, S_pts, dS_pts, funcs)
    for X, S in zip(Xcs, S_pts):
        assert np.allclose(X[:n, :n], S) and np.allclose(np.linalg.inv(X)[:n, :n], R, atol=1e-8)
    fd = (Xcs[2] - Xcs[0]) / (2 * h)
    plus = dXs[1][0]
    assert np.allclose(plus, nu * fd, rtol=1e-5, atol=1e-6)


def test_polynomial_basis_values():
    from drake_coop.synthesis.lpv import polynomial_basis

    P = GridLPV([Parameter("a", (0.0, 2.0)), Parameter("b", (1.0, 3.0))], lambda a, b: _plant(a + b))
    basis = polynomial_basis(P, 1)
    assert [f((2.0, 1.0)) for f, _ in basis] == [1.0, 1.0, -1.0]
    assert np.allclose([g((2.0, 1.0)) for _, g in basis], [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


def test_basis_errors_name_the_culprit():
    with pytest.raises(DimensionError, match="rho"):
        lpv_synthesis(_grid(), basis=1)  # rate inf: the storage may not depend on rho
    with pytest.raises(DimensionError, match="linearly dependent"):
        lpv_synthesis(_grid(0.0, (0.0, 1.0)), basis=2)
    with pytest.raises(DimensionError, match="unknown parameters"):
        lpv_synthesis(_grid(0.0), basis=1, rates={"mach": 0.1})
    with pytest.raises(DimensionError, match="rates need a basis"):
        lpv_synthesis(_grid(0.0), rates={"rho": 0.1})
    with pytest.raises(DimensionError, match="basis must be"):
        lpv_synthesis(_grid(0.0), basis=[lambda rho: 1.0])
    # a constant basis function is always allowed: constant S, any rate
    r = lpv_synthesis(_grid(), basis=[(lambda pt: 1.0, lambda pt: [0.0])])
    assert all(v["certificate"].verify() for v in r.points.values())
