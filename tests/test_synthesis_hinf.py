"""H-inf synthesis by elimination: closed loops recomputed with hinf_norm, a DGKF reference."""

import numpy as np
import pytest
import scipy.linalg as sla

from drake_coop.errors import DimensionError, GroupError
from drake_coop.linear import StateSpace, hinf_norm
from drake_coop.synthesis import hinf_synthesis


def _ric(H):
    """Stabilizing solution of the Riccati equation with Hamiltonian H (None if there is none)."""
    n = H.shape[0] // 2
    T, U, sdim = sla.schur(H, sort="lhp")
    if sdim != n:
        return None
    U11, U21 = U[:n, :n], U[n:, :n]
    if np.linalg.cond(U11) > 1e12:
        return None
    X = U21 @ np.linalg.inv(U11)
    return 0.5 * (X + X.T)


def dgkf_gamma(A, B1, B2, C1, C2, tol=1e-7):
    """Optimal gamma of the regular problem (D11 = 0, D12 = [0; I], D21 = [0, I], orthogonal) by
    the two-Riccati conditions of Doyle, Glover, Khargonekar and Francis (1989) and bisection."""
    def ok(g):
        X = _ric(np.block([[A, B1 @ B1.T / g**2 - B2 @ B2.T], [-C1.T @ C1, -A.T]]))
        Y = _ric(np.block([[A.T, C1.T @ C1 / g**2 - C2.T @ C2], [-B1 @ B1.T, -A]]))
        if X is None or Y is None or np.linalg.eigvalsh(X).min() < -1e-9 or np.linalg.eigvalsh(Y).min() < -1e-9:
            return False
        return max(abs(np.linalg.eigvals(X @ Y))) < g**2
    lo, hi = 1e-3, 1.0
    while not ok(hi):
        hi *= 2
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def regular_plant(seed, n=4):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    B1 = np.hstack([rng.standard_normal((n, 2)), np.zeros((n, 1))])  # w = [w_proc (2); w_meas (1)]
    B2 = rng.standard_normal((n, 1))
    C1 = np.vstack([rng.standard_normal((2, n)), np.zeros((1, n))])  # z = [z_state (2); z_u (1)]
    C2 = rng.standard_normal((1, n))
    D12 = np.array([[0.0], [0.0], [1.0]])
    D21 = np.array([[0.0, 0.0, 1.0]])
    G = StateSpace(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                   np.block([[np.zeros((3, 3)), D12], [D21, np.zeros((1, 1))]]),
                   inputs={"w": 3, "u": 1}, outputs={"z": 3, "y": 1}, name=f"regular{seed}")
    return G, (A, B1[:, :2], B2, C1[:2], C2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_riccati_and_closed_loop_achieves_gamma(seed):
    G, (A, B1, B2, C1, C2) = regular_plant(seed)
    # DGKF with the orthogonality structure: the w_meas / z_u channels carry the identities
    g_ric = dgkf_gamma(A, np.hstack([B1, np.zeros((4, 1))]), B2, np.vstack([C1, np.zeros((1, 4))]), C2)
    r = hinf_synthesis(G, backoff=1e-3)
    assert abs(r.gamma_opt - g_ric) <= 1e-2 * g_ric
    assert r.closed_loop.is_stable() and r.certificate.verify()
    norm = hinf_norm(r.closed_loop)
    assert norm <= r.gamma * (1 + 1e-9)  # sound
    assert norm >= r.gamma_opt * (1 - 1e-3)  # nobody beats the optimum
    assert r.gamma <= r.gamma_backoff * (1 + 2e-3) and r.gamma <= 1.02 * r.gamma_opt  # close to it
    assert set(r.controller.inputs) == {"y"} and set(r.controller.outputs) == {"u"}


@pytest.mark.parametrize("seed", [1, 3])
def test_singular_d12_where_riccati_does_not_apply(seed):
    rng = np.random.default_rng(seed)
    n = 3
    A = rng.standard_normal((n, n))  # unstable for these seeds
    B = np.hstack([rng.standard_normal((n, 2)), rng.standard_normal((n, 1))])
    C = np.vstack([rng.standard_normal((1, n)), rng.standard_normal((1, n))])
    D = np.zeros((2, 3))
    D[1, 1] = 1.0  # D12 = 0: no control penalty, the DGKF assumptions fail
    G = StateSpace(A, B, C, D, inputs={"w": 2, "u": 1}, outputs={"z": 1, "y": 1})
    assert not G.is_stable()
    r = hinf_synthesis(G, backoff=1e-2)
    norm = hinf_norm(r.closed_loop)
    assert r.closed_loop.is_stable() and r.certificate.verify()
    assert r.gamma_opt * (1 - 1e-3) <= norm <= r.gamma
    assert r.gamma <= r.gamma_opt * 1.012


def test_d22_and_group_names():
    G, _ = regular_plant(3)
    G = G.copy(D=G.D + np.pad(np.array([[0.5]]), ((3, 0), (3, 0))))  # D22 = 0.5
    G = G.rename(inputs={"u": "de"}, outputs={"y": "meas"})
    r = hinf_synthesis(G, u="de", y="meas")
    assert list(r.controller.inputs) == ["meas"] and list(r.controller.outputs) == ["de"]
    cl = G.lft_lower(r.controller, inputs="de", outputs="meas")
    assert cl.is_stable() and hinf_norm(cl) <= r.gamma


def test_input_errors():
    G, _ = regular_plant(0)
    with pytest.raises(DimensionError):
        hinf_synthesis(G, backoff=-1.0)
    with pytest.raises(GroupError):
        hinf_synthesis(G, u="nope")


@pytest.mark.parametrize("seed", [0, 1, 2, 5])
def test_explicit_reconstruction_matches_the_sdp_one(seed):
    """At the same X_cl the projection lemma's eigenvalue conditions give the least level of the
    reconstruction SDP, and the closed-form controller (central solution) reaches it: every
    variant's closed loop is certified there."""
    from drake_coop.synthesis.hinf import closed_loop_lyapunov, plant_parts, solve_xy
    from drake_coop.linear import balance_states, balanced
    from drake_coop.synthesis.reconstruct import certify_closed_loop, controller_from_lyapunov

    G, _ = regular_plant(seed)
    Gb = balanced(G, balance_states([(G.A, G.B, G.C)]))
    p = plant_parts(Gb)
    R, S, gopt, _ = solve_xy([p])
    R, S, _, _ = solve_xy([p], gamma_fixed=gopt * 1.01, scale=10 * max(np.linalg.norm(R, 2), np.linalg.norm(S, 2), 1))
    Xc = closed_loop_lyapunov(R, S)
    levels = {}
    for method in ("explicit", "projection", "sdp"):
        Ak, Bk, Ck, Dk, level, res = controller_from_lyapunov(p, Xc, method=method)
        assert (res is None) == (method == "explicit")
        K = StateSpace(Ak, Bk, Ck, Dk, inputs={"y": 1}, outputs={"u": 1})
        cl = Gb.lft_lower(K, inputs="u", outputs="y")
        cert, refreshed = certify_closed_loop(cl, Xc, level, fallback=False)
        assert cert is not None and not refreshed and cert.verify()
        assert hinf_norm(cl) <= cert.gamma * (1 + 1e-9)
        levels[method] = level
    assert levels["explicit"] == pytest.approx(levels["sdp"], rel=1e-5)
    assert levels["projection"] == pytest.approx(levels["sdp"], rel=1e-5)
    with pytest.raises(ValueError):
        controller_from_lyapunov(p, Xc, method="riccati")


@pytest.mark.parametrize("seed", [0, 3])
def test_projection_basis_lmi_is_the_omega_lmi(seed):
    """The reconstruction SDP in the projection basis (rows rotated by [Gamma, U_perp], controller
    entered as O with U Omega V = Gamma O Lambda') is the bounded-real LMI in Omega: at the
    returned Omega the normalized bounded-real matrix has largest eigenvalue -t, the SDP's margin,
    and its constraint matrix is far sparser."""
    from drake_coop.synthesis.hinf import closed_loop_lyapunov, plant_parts, solve_xy
    from drake_coop.linear import balance_states, balanced
    from drake_coop.synthesis.reconstruct import _controller_lmi, _projection_data, controller_explicit

    G, _ = regular_plant(seed)
    p = plant_parts(balanced(G, balance_states([(G.A, G.B, G.C)])))
    R, S, gopt, _ = solve_xy([p])
    R, S, _, _ = solve_xy([p], gamma_fixed=gopt * 1.01, scale=10 * max(np.linalg.norm(R, 2), np.linalg.norm(S, 2), 1))
    Xc = closed_loop_lyapunov(R, S)
    level = controller_explicit(p, Xc, level_only=True) * 1.001
    prob, nk, omega = _controller_lmi(p, Xc, level)
    res = prob.solve()
    Om = omega(res.values)
    d = _projection_data(p, Xc)
    X = d.U @ Om @ d.V
    F = d.T0 - level * d.E + X + X.T
    t = float(res.values["t"])
    assert 0 < t <= 1
    assert np.linalg.eigvalsh(F)[-1] == pytest.approx(-t, rel=1e-4, abs=1e-9)
    prob_min, _, _ = _controller_lmi(p, Xc)
    assert float(prob_min.solve().values["gamma"]) == pytest.approx(level / 1.001, rel=1e-5)
    assert res.info["nnz"] < 0.5 * F.shape[0] * (F.shape[0] + 1) / 2 * Om.size


@pytest.mark.parametrize("method", ["lmi", "riccati"])
def test_certificate_is_for_the_reported_closed_loop(method):
    """The synthesis works in balanced (and, on the Riccati path, contragredient) coordinates and
    checks its LMI where the storage is the identity; the certificate holds the reported closed
    loop itself and the similarity into those coordinates, and a different loop fails it."""
    import dataclasses

    G, _ = regular_plant(1)
    G = G.copy(A=G.A * np.array([1.0, 30.0, 1.0, 0.05])[:, None])  # badly scaled states: balancing acts
    r = hinf_synthesis(G, "u", "y", method=method)
    c, cl = r.certificate, r.closed_loop
    assert all(np.array_equal(a, b) for a, b in ((c.A, cl.A), (c.B, cl.B), (c.C, cl.C), (c.D, cl.D)))
    assert c.T is not None and c.verify() and hinf_norm(cl) <= r.gamma
    assert not dataclasses.replace(c, B=1.5 * c.B).verify()
