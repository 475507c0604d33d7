"""The cooperative F-16 agent of Table 2.4 (drake_coop.plants.f16_cooperative), built by group name,
against an independent matrix realization (the hand-indexed one the package had before), and the
generic cooperative synthesis' checks of its input."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError, GroupError
from drake_coop.linear.statespace import StateSpace
from drake_coop.plants import f16_cooperative as f16c
from drake_coop.plants.f16 import f16_short_period
from drake_coop.plants.f16_weights import F16_WEIGHTS
from drake_coop.synthesis import CooperativeLoop, distributed_synthesis, lumped_synthesis

OMEGA = np.array([0.0, 1e-2, 0.3, 1.0, 3.0, 10.0, 100.0])


def _controller():
    """A stable 2-state controller y = [ref, alpha + W_n n] -> u (any will do for the algebra)."""
    return StateSpace([[-3.0, 1.0], [0.0, -7.0]], [[1.0, -2.0], [0.5, 1.5]], [[0.8, -0.4]], [[0.1, -0.2]])


def _reference_inner(P, K):
    """The inner loop by matrices: O = [P; ref; alpha + W_n n] over [ref, n, u], closed by K."""
    n = P.n_states
    O = StateSpace(P.A, np.hstack([np.zeros((n, 2)), P.B]), np.vstack([P.C, np.zeros((1, n)), P.C]),
                   [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, F16_WEIGHTS["W_n"], 0.0]],
                   inputs={"ref": 1, "n": 1, "u": 1}, outputs={"alpha": 1, "ym": 2})
    return O.lft_lower(K, inputs="u", outputs="ym")


def _reference_agent(T, s, eps, tracking):
    """G-hat^i by stacked matrices, inputs [d_s, d_tau, w, r0, n, u], states [T; W_ref; W_p]."""
    nT = T.n_states
    BTr, BTn, CT = T.B[:, [0]], T.B[:, [1]], T.C
    Ar, Br, Cr = np.array([[0.0, 1.0], [-9.0, -3.6]]), np.array([[0.0], [1.0]]), np.array([[9.0, 0.0]])
    Aw, Bw, Cw, Dw = -5.0, 1.0, 47.5, 0.5
    ref = np.array([[1.0, 1.0, 1.0, 1.0 - s, 0.0, 1.0]])
    target = ref - np.eye(6)[[5]]
    A = np.zeros((nT + 3, nT + 3))
    A[:nT, :nT] = T.A
    A[nT:nT + 2, nT:nT + 2] = Ar
    A[nT + 2, :nT] = -Bw * CT[0]
    A[nT + 2, nT:nT + 2] = Bw * Cr[0]
    A[nT + 2, nT + 2] = Aw
    B = np.zeros((nT + 3, 6))
    B[:nT] = BTr @ ref
    B[:nT, 4:5] += BTn
    B[nT:nT + 2] = Br @ (target if tracking == "target" else np.eye(6)[[3]])
    C, D = np.zeros((7, nT + 3)), np.zeros((7, 6))
    D[0, 2] = eps
    D[1, [0, 2]] = 1.0
    C[2, :nT] = CT[0]
    C[3, :nT], C[3, nT:nT + 2], C[3, nT + 2] = -Dw * CT[0], Dw * Cr[0], Cw
    D[4, 5] = F16_WEIGHTS["W_u"]
    D[5] = target[0]
    C[6, :nT], D[6, 4] = CT[0], F16_WEIGHTS["W_n"]
    return StateSpace(A, B, C, D, inputs={"d": 2, "w": 1, "w1": 2, "u": 1}, outputs={"v": 2, "z": 1, "z1": 2, "y": 2})


def test_weights_are_the_transfer_functions_of_f16_weights():
    s = 1j * OMEGA
    for name in ("W_p", "W_ref"):
        num, den = F16_WEIGHTS[name]
        W = f16c.f16_weight(name)
        assert np.allclose(W.freqresp(OMEGA)[:, 0, 0], np.polyval(num, s) / np.polyval(den, s), rtol=1e-13)
    assert f16c.f16_weight("W_u").D.item() == F16_WEIGHTS["W_u"] and f16c.f16_weight("W_n").n_states == 0
    with pytest.raises(GroupError, match="W_q"):
        f16c.f16_weight("W_q")


def test_inner_loop_equals_the_matrix_realization():
    P, K = f16_short_period(15000.0, 0.6), _controller()
    T, R = f16c.inner_loop(P, K), _reference_inner(P, K)
    assert dict(T.inputs) == {"ref": 1, "n": 1} and dict(T.outputs) == {"alpha": 1}
    for M in "ABCD":
        assert np.array_equal(getattr(T, M), getattr(R, M)), M
    with pytest.raises(DimensionError, match="SISO"):
        f16c.inner_loop(P, StateSpace([[-1.0]], [[1.0]], [[1.0]]))


@pytest.mark.parametrize("tracking", ["target", "leader"])
@pytest.mark.parametrize("s", [0.0, 0.25, 0.5, 1.0])
def test_cooperative_agent_equals_the_matrix_realization(s, tracking):
    T = f16c.inner_loop(f16_short_period(15000.0, 0.6), _controller())
    design = f16c.F16CooperativeDesign(tracking=tracking)
    G, R = f16c.cooperative_agent(T, s, design), _reference_agent(T, s, design.topology_variation, tracking)
    assert list(G.inputs.items()) == list(R.inputs.items()) and list(G.outputs.items()) == list(R.outputs.items())
    assert G.states[-3:] == ["W_ref.x1", "W_ref.x2", "W_p.x"]
    # the same realization (states [H; W_ref; W_p]) and so the same transfer function
    for M in "ABCD":
        assert np.allclose(getattr(G, M), getattr(R, M), rtol=0, atol=1e-15), M
    assert np.allclose(G.freqresp(OMEGA), R.freqresp(OMEGA), rtol=1e-12, atol=1e-14)


def test_cooperative_agent_refuses_bad_inner_loops():
    T = f16c.inner_loop(f16_short_period(15000.0, 0.6), _controller())
    with pytest.raises(GroupError, match="ref, n"):
        f16c.cooperative_agent(T.rename(inputs={"n": "noise"}), 0.25)
    with pytest.raises(DimensionError, match="strictly proper"):
        f16c.cooperative_agent(T.copy(D=np.ones((1, 2))), 0.25)


def test_f16_agents_on_a_mach_grid():
    K = _controller()
    A = f16c.edge_weights([[0, 0], [1, 0]], 0.25)
    lti = f16c.f16_cooperative_agents([K], A, mach=[0.6])
    grid = f16c.f16_cooperative_agents([K, K], A, mach=[0.5, 0.7])
    assert all(isinstance(G, StateSpace) for G in lti) and grid[1].names == ("M",)
    assert np.array_equal(grid[1].grid_system(0.7).A,
                          f16c.cooperative_agent(f16c.inner_loop(f16_short_period(15000.0, 0.7), K), 0.25).A)
    with pytest.raises(DimensionError, match="2 controllers for 1 Mach"):
        f16c.f16_cooperative_agents([K, K], A, mach=[0.6])


def test_generic_synthesis_names_bad_input():
    T = StateSpace([[-1.0]], [[1.0, 0.0]], [[1.0]], inputs={"ref": 1, "n": 1}, outputs={"alpha": 1})
    A = f16c.edge_weights([[0, 0], [1, 0]], 0.25)
    agents = [f16c.cooperative_agent(T, A[i].sum()) for i in range(2)]
    unc = f16c.edge_uncertainty()
    loop = CooperativeLoop(max_iter=1, patience=1)
    with pytest.raises(DimensionError, match="3 x 3 for 2 agents"):
        lumped_synthesis(agents, np.zeros((3, 3)), unc, loop=loop)
    with pytest.raises(GroupError, match="agent 2 .*has no output group 'y'"):
        distributed_synthesis([agents[0], agents[1].rename(outputs={"y": "meas"})], A, unc, loop=loop)
    with pytest.raises(DimensionError, match="list of 2"):
        distributed_synthesis(agents, A, [unc], loop=loop)
    with pytest.raises(DimensionError, match="uncertainty"):
        lumped_synthesis(agents, A, loop=loop)
    with pytest.raises(DimensionError, match="synthesis_reduction"):
        CooperativeLoop(synthesis_reduction=2.0)


def test_grid_of_the_agents():
    """GridLPV agents bring the grid; an LTI agent beside them is the same at every point; agents
    on different grids are refused; a CooperativeSystem brings its adjacency."""
    from drake_coop.linear.lpv import GridLPV, Parameter
    from drake_coop.network import CooperativeSystem
    from drake_coop.synthesis.coop_plants import agent_grid, g_hat, grid_plants

    A = f16c.edge_weights([[0, 0], [1, 0]], 0.25)

    def agent(a, s):
        T = StateSpace([[-a]], [[a, 0.0]], [[1.0]], inputs={"ref": 1, "n": 1}, outputs={"alpha": 1})
        return f16c.cooperative_agent(T, s)

    grid = GridLPV([Parameter("M", (0.5, 0.7))], {(0.5,): agent(1.0, 0.0), (0.7,): agent(2.0, 0.0)})
    lti = agent(3.0, 0.25)
    params, points = agent_grid([grid, lti])
    assert [p.name for p in params] == ["M"] and points == [(0.5,), (0.7,)]
    plant = grid_plants([grid, lti], lambda ag: g_hat(ag, A))
    assert isinstance(plant, GridLPV) and plant.points == points
    for pt, a in zip(points, (1.0, 2.0)):
        assert np.array_equal(plant.grid_system(*pt).A, g_hat([agent(a, 0.0), lti], A).A)
    other = GridLPV([Parameter("M", (0.5, 0.8))], {(0.5,): lti, (0.8,): lti})
    with pytest.raises(DimensionError, match="one grid"):
        agent_grid([grid, other])
    with pytest.raises(DimensionError, match="uncertainty"):
        distributed_synthesis(CooperativeSystem([lti, lti], A), loop=CooperativeLoop())
