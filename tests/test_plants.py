"""Tests of drake_coop.plants: F-16 short period (3.56)-(3.57), chapter-3 team, chapter-4 agent."""

import math

import numpy as np
import pytest

from drake_coop.errors import EnvelopeError
from drake_coop.linear import GridLPV, StateSpace, hinf_norm
from drake_coop.network import CooperativeSystem
from drake_coop.plants import (CHAPTER3_GAINS, chapter3_adjacency, chapter3_agent, chapter3_agents, chapter3_system,
                               chapter4_agent, chapter4_initial_adjacency, f16_derivatives, f16_lpv,
                               f16_short_period)


# ---------------------------------------------------------------- F-16
def test_derivatives_match_polynomials_at_a_point():
    h, M = 15000.0, 0.6
    d = f16_derivatives(h, M)
    assert set(d) == {"Z_alpha", "M_alpha", "M_q", "Z_de", "M_de"}
    # hand-evaluated terms of (2.52)
    assert d["Z_alpha"] == pytest.approx(0.22 - 0.00615 - 1.56 + 0.4635)
    assert d["M_q"] == pytest.approx(-0.228 + 0.1059 - 1.272 + 0.4374)
    assert d["M_alpha"] == pytest.approx(17.1 - 12.105 - 41.04 + 29.79 + 20.232 - 5.4)


@pytest.mark.parametrize("h, M, which", [(4000.0, 0.6, "h = 4000"), (26000.0, 0.6, "h = 26000"),
                                         (15000.0, 0.35, "M = 0.35"), (15000.0, 0.81, "M = 0.81")])
def test_envelope_error(h, M, which):
    with pytest.raises(EnvelopeError, match=which):
        f16_derivatives(h, M)
    with pytest.raises(EnvelopeError, match="extrapolate=True"):
        f16_short_period(h, M)
    assert math.isfinite(f16_derivatives(h, M, extrapolate=True)["M_q"])


def test_envelope_corners_are_valid():
    for h in (5000.0, 25000.0):
        for M in (0.4, 0.8):
            assert f16_short_period(h, M).n_states == 3


def test_short_period_structure():
    G = f16_short_period(10000.0, 0.5)
    d = f16_derivatives(10000.0, 0.5)
    np.testing.assert_allclose(G.A, [[d["Z_alpha"], 1, 20.2 * d["Z_de"]],
                                     [d["M_alpha"], d["M_q"], 20.2 * d["M_de"]], [0, 0, -20.2]])
    np.testing.assert_array_equal(G.B, [[0], [0], [1]])
    np.testing.assert_array_equal(G.C, [[1, 0, 0]])
    assert list(G.inputs) == ["u"] and list(G.outputs) == ["y"]
    assert G.states == ["alpha", "q", "x_act"]
    # actuator realised as +20.2/(s + 20.2) (3.56), not -20.2/(s + 20.2) (2.51): delta_e = 20.2 x_act
    act = StateSpace([[-20.2]], G.B[2:], [[20.2]])
    assert act.dcgain()[0, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(G.A[:2, 2], 20.2 * np.array([d["Z_de"], d["M_de"]]))
    assert np.any(np.isclose(G.poles(), -20.2))


def test_open_loop_at_chapter3_point_is_stable():
    G = f16_short_period(1000.0, 0.35, extrapolate=True)
    ev = np.sort(np.linalg.eigvals(G.A).real)
    assert np.all(np.abs(np.linalg.eigvals(G.A).imag) < 1e-12)
    np.testing.assert_allclose(ev, [-20.2, -1.35, -0.27], atol=0.01)
    assert G.is_stable()


def test_lpv_grid():
    lpv = f16_lpv([5000.0, 15000.0, 25000.0], [0.4, 0.6, 0.8], h_rate=100.0)
    assert isinstance(lpv, GridLPV)
    assert lpv.names == ("h", "M") and len(lpv) == 9
    assert lpv.rates() == {"h": 100.0, "M": math.inf}
    np.testing.assert_allclose(lpv.grid_system(15000.0, 0.6).A, f16_short_period(15000.0, 0.6).A)
    with pytest.raises(EnvelopeError):
        f16_lpv([1000.0, 5000.0], [0.4, 0.8])
    assert len(f16_lpv([1000.0, 5000.0], [0.35, 0.8], extrapolate=True)) == 4


# ---------------------------------------------------------------- chapter 3
def test_chapter3_agents_closed_loop_stable():
    agents = chapter3_agents()
    assert len(agents) == 3
    P = f16_short_period(1000.0, 0.35, extrapolate=True)
    for G, K in zip(agents, CHAPTER3_GAINS):
        assert G.is_stable(margin=1.0)
        np.testing.assert_allclose(G.A, P.A - P.B @ np.array([K]))
        assert dict(G.inputs) == {"w1": 1, "w": 1} and dict(G.outputs) == {"z1": 1, "z": 1}
        # u = -K x + w1 + w: both inputs enter like the elevator command; z1 = z = alpha
        np.testing.assert_array_equal(G.B, np.hstack([P.B, P.B]))
        np.testing.assert_array_equal(G.C, np.vstack([P.C, P.C]))
    assert CHAPTER3_GAINS[1] == (-0.7818, -1.3827, 7.1276)
    with pytest.raises(ValueError):
        chapter3_agent([1.0, 2.0])


def test_chapter3_adjacency():
    P = chapter3_adjacency()
    assert P.names == ("a",) and P.bounds == ((0.0, 1.0),)
    for a in np.linspace(0.0, 1.0, 11):
        A = P.at(a)
        np.testing.assert_allclose(A, [[0, a, 1 - a], [a, 0, 1 - a], [1 - a, a, 0]], atol=1e-15)
        np.testing.assert_allclose(A.sum(axis=1), 1.0)
    with pytest.raises(EnvelopeError):
        P.at(1.01)


def _gamma(a):
    return hinf_norm(chapter3_system(a).performance_map())


def test_chapter3_sweep_minimum_is_interior():
    grid = np.round(np.linspace(0.0, 1.0, 11), 10)
    gam = np.array([_gamma(a) for a in grid])
    assert np.all(np.isfinite(gam))  # every a in [0, 1] gives a stable team
    k = int(np.argmin(gam))
    assert 0 < k < len(grid) - 1, f"minimum at an endpoint: {dict(zip(grid, gam))}"
    assert gam[k] < min(gam[0], gam[-1])
    # refine around the grid minimum: still interior, and not above the grid value
    fine = np.linspace(grid[k - 1], grid[k + 1], 41)
    gf = np.array([_gamma(a) for a in fine])
    assert 0.0 < fine[np.argmin(gf)] < 1.0
    assert gf.min() <= gam[k] + 1e-12


def test_chapter3_system_structure():
    sys = chapter3_system(0.3)
    assert isinstance(sys, CooperativeSystem) and sys.n_agents == 3 and sys.n_z == 1
    np.testing.assert_allclose(sys.adjacency, [[0, 0.3, 0.7], [0.3, 0, 0.7], [0.7, 0.3, 0]])
    H = sys.lumped()
    assert H.n_states == 9 and H.is_stable()
    assert H.states[:3] == ["alpha[1]", "q[1]", "x_act[1]"]
    np.testing.assert_allclose(H.A, sys.lumped_matrices().A, atol=1e-12)


# ---------------------------------------------------------------- chapter 4
def test_chapter4_agent():
    G = chapter4_agent()
    np.testing.assert_array_equal(G.A, [[0, 2], [-0.5, -3]])
    np.testing.assert_array_equal(G.B, [[0, 0], [1, 1]])
    np.testing.assert_array_equal(G.C, np.eye(2))
    np.testing.assert_array_equal(G.D, [[0, 0], [1, 0]])
    assert dict(G.inputs) == {"w1": 1, "w": 1} and dict(G.outputs) == {"z1": 1, "z": 1}
    np.testing.assert_allclose(np.sort(G.poles().real), np.sort(np.roots([1.0, 3.0, 1.0])))  # s^2 + 3 s + 1
    np.testing.assert_array_equal(G["z", "w"].D, [[0.0]])  # no spatial feedthrough, as (4.4) requires


def test_chapter4_initial_adjacency():
    U = chapter4_initial_adjacency()
    assert U.shape == (6, 6)
    np.testing.assert_array_equal(np.diag(U), 0.0)
    assert np.all(U[~np.eye(6, dtype=bool)] > 0)  # fully populated
    np.testing.assert_allclose(U.sum(axis=1), 1.0, atol=2e-4)  # row-normalised as printed
    assert U[0, 1] == 0.4546 and U[5, 2] == 0.0027
    sys = CooperativeSystem([chapter4_agent() for _ in range(6)], U)
    assert sys.lumped().is_stable()


def test_random_uncertain_network_is_seeded_stable_and_checks_its_input():
    from drake_coop.errors import DimensionError
    from drake_coop.plants import random_uncertain_network

    a, b = random_uncertain_network(5, seed=3), random_uncertain_network(5, seed=3)
    assert np.array_equal(a.adjacency, b.adjacency) and a.adjacency.shape == (5, 5)
    assert all(G.is_stable() for G in a.agents) and np.all(np.diag(a.adjacency) == 0)
    w = a.adjacency[a.adjacency > 0]
    assert w.size > 0 and np.all((0.05 <= w) & (w <= 0.3))
    assert not np.any(random_uncertain_network(4, seed=0, edge_probability=0.0).adjacency)
    for bad in ({"N": 0}, {"N": 2.5}, {"seed": -1}, {"edge_probability": 1.5}, {"weights": (0.3, 0.1)},
                {"weights": (float("nan"), 1.0)}, {"weights": 0.2}):
        kw = {"N": 3, **bad}
        with pytest.raises(DimensionError):
            random_uncertain_network(kw.pop("N"), **kw)
