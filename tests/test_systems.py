"""Contract tests for drake_coop.systems: ports, scalar conversion, prerequisites, errors,
Linearize of cooperative Diagrams against the lumped StateSpace, delays and step responses."""

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings, strategies as st
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

import drake_coop.network as network
from drake_coop.errors import DimensionError, EnvelopeError, GroupError, NotWellPosedError
from drake_coop.linear import GridLPV, Parameter, StateSpace, append
from drake_coop.systems import (AdjacencyInterconnect, AgentSystem, LpvAgentSystem, MakeCooperativeDiagram,
                                StateSpaceController, delay_periods, linearize_ports, simulate_step)

GROUPS_IN = lambda n_z: {"w1": 1, "w": n_z}  # noqa: E731
GROUPS_OUT = lambda n_z: {"z1": 1, "z": n_z}  # noqa: E731


def random_agent(rng, n, n_z, name=""):
    """A stable agent with groups w1, w / z1, z; D is random except D[z, w] = 0."""
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5 + rng.random()) * np.eye(n)
    B = rng.standard_normal((n, 1 + n_z))
    C = rng.standard_normal((1 + n_z, n))
    D = rng.standard_normal((1 + n_z, 1 + n_z))
    D[1:, 1:] = 0.0
    return StateSpace(A, B, C, D, inputs=GROUPS_IN(n_z), outputs=GROUPS_OUT(n_z), name=name)


def port_names(system, side):
    if side == "input":
        return [(system.get_input_port(k).get_name(), system.get_input_port(k).size())
                for k in range(system.num_input_ports())]
    return [(system.get_output_port(k).get_name(), system.get_output_port(k).size())
            for k in range(system.num_output_ports())]


def lumped_reference(agents, adjacency, n_z):
    return append(*agents).lft_lower(np.kron(adjacency, np.eye(n_z)), inputs="w", outputs="z")


def assert_same_system(lin, ref, tol=1e-10):
    ref = ref.subsystem(outputs=list(lin.outputs), inputs=list(lin.inputs))
    assert list(ref.inputs.items()) == list(lin.inputs.items())
    assert list(ref.outputs.items()) == list(lin.outputs.items())
    for M, R in zip((lin.A, lin.B, lin.C, lin.D), (ref.A, ref.B, ref.C, ref.D)):
        np.testing.assert_allclose(M, R, rtol=0, atol=tol)


# --------------------------------------------------------------------------- AgentSystem
def test_agent_ports_and_names():
    G = StateSpace(-np.eye(2), np.ones((2, 4)), np.ones((3, 2)), inputs={"w1[2]": 1, "w": 2, "u": 1},
                   outputs={"z1": 1, "z": 2}, name="g")
    sys = AgentSystem(G)
    assert sys.get_name() == "g"
    assert port_names(sys, "input") == [("w1[2]", 1), ("w", 2), ("u", 1)]
    assert port_names(sys, "output") == [("z1", 1), ("z", 2)]
    assert sys.num_continuous_states() == 2
    assert sys.state_space is G
    assert StateSpaceController(G).num_input_ports() == 3


def test_agent_scalar_conversion_and_values():
    rng = np.random.default_rng(0)
    G = random_agent(rng, 3, 2)
    sys = AgentSystem(G)
    for conv, T in ((sys.ToAutoDiffXd, AutoDiffXd), (sys.ToSymbolic, Expression)):
        other = conv()
        assert port_names(other, "input") == port_names(sys, "input")
        assert other.num_continuous_states() == 3
    x = rng.standard_normal(3)
    u = rng.standard_normal(3)
    ctx = sys.CreateDefaultContext()
    ctx.SetContinuousState(x)
    sys.get_input_port(0).FixValue(ctx, u[:1])
    sys.get_input_port(1).FixValue(ctx, u[1:])
    y = np.concatenate([sys.get_output_port(k).Eval(ctx) for k in range(2)])
    np.testing.assert_allclose(y, G.C @ x + G.D @ u, atol=1e-14)
    xdot = sys.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(xdot, G.A @ x + G.B @ u, atol=1e-14)
    lin = linearize_ports(sys)
    assert_same_system(lin, G, tol=1e-14)


def test_agent_prerequisites():
    D = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]])  # z1 strictly proper, z <- w only
    G = StateSpace(-np.eye(1), np.ones((1, 3)), np.ones((2, 1)), D,
                   inputs={"w1": 1, "w": 1, "u": 1}, outputs={"z1": 1, "z": 1})
    sys = AgentSystem(G)
    assert not any(sys.HasDirectFeedthrough(k, 0) for k in range(3))
    assert [sys.HasDirectFeedthrough(k, 1) for k in range(3)] == [False, True, False]


def test_agent_feedback_loop_without_feedthrough():
    """D = 0 agent and a static (D-only) controller in a loop: no algebraic loop."""
    G = StateSpace([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]])  # u -> y
    K = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-1.0]])
    b = DiagramBuilder()
    g, k = b.AddSystem(AgentSystem(G)), b.AddSystem(StateSpaceController(K))
    b.Connect(g.GetOutputPort("y"), k.GetInputPort("u"))
    b.Connect(k.GetOutputPort("y"), g.GetInputPort("u"))
    d = b.Build()
    ctx = d.CreateDefaultContext()
    ctx.SetContinuousState([1.0, 0.0])
    np.testing.assert_allclose(d.EvalTimeDerivatives(ctx).CopyToVector(), [0.0, -1.0])


def test_agent_bad_input():
    with pytest.raises(DimensionError, match="StateSpace"):
        AgentSystem(np.eye(2))


# ---------------------------------------------------------------------- LpvAgentSystem
def _lpv():
    return GridLPV([Parameter("a", (0.0, 1.0)), Parameter("b", (0.0, 2.0))],
                   lambda a, b: StateSpace([[-1.0 - a]], [[1.0 + b, 0.0]], [[1.0], [b]],
                                           inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1}))


def test_lpv_agent_ports_values_and_envelope():
    lpv = _lpv()
    sys = LpvAgentSystem(lpv)
    assert port_names(sys, "input") == [("w1", 1), ("w", 1), ("rho", 2)]
    assert port_names(sys, "output") == [("z1", 1), ("z", 1)]
    # z1 = x regardless of rho; z = b x depends on rho
    assert not sys.HasDirectFeedthrough(2, 0) and sys.HasDirectFeedthrough(2, 1)
    assert not sys.HasDirectFeedthrough(0, 1)
    ctx = sys.CreateDefaultContext()
    ctx.SetContinuousState([2.0])
    sys.get_input_port(0).FixValue(ctx, [1.0])
    sys.get_input_port(1).FixValue(ctx, [5.0])
    sys.get_input_port(2).FixValue(ctx, [0.5, 1.0])
    ref = lpv.at(a=0.5, b=1.0)
    np.testing.assert_allclose(sys.EvalTimeDerivatives(ctx).CopyToVector(), ref.A @ [2.0] + ref.B @ [1.0, 5.0])
    np.testing.assert_allclose(sys.GetOutputPort("z").Eval(ctx), [2.0])
    sys.get_input_port(2).FixValue(ctx, [1.5, 1.0])
    with pytest.raises(EnvelopeError, match="outside the grid"):
        sys.EvalTimeDerivatives(ctx)
    with pytest.raises(DimensionError):
        LpvAgentSystem(ref)


def test_lpv_agent_rejects_rho_group():
    lpv = GridLPV([Parameter("a", (0.0, 1.0))], lambda a: StateSpace([[-1.0]], [[1.0]], [[1.0]], inputs={"rho": 1}))
    with pytest.raises(GroupError, match="rho"):
        LpvAgentSystem(lpv)


# ------------------------------------------------------------------ AdjacencyInterconnect
def test_interconnect_ports_values_and_conversion():
    A = np.array([[0.0, 2.0, 0.0], [1.0, 0.0, -1.0], [0.0, 0.0, 0.5]])
    sys = AdjacencyInterconnect(A, 2)
    assert port_names(sys, "input") == [(f"z[{j}]", 2) for j in (1, 2, 3)]
    assert port_names(sys, "output") == [(f"w[{i}]", 2) for i in (1, 2, 3)]
    assert sys.ToAutoDiffXd().num_input_ports() == 3
    assert sys.ToSymbolic().num_output_ports() == 3
    for i in range(3):
        assert [sys.HasDirectFeedthrough(j, i) for j in range(3)] == list(A[i] != 0)
    ctx = sys.CreateDefaultContext()
    z = np.arange(6.0)
    for j in range(3):
        sys.get_input_port(j).FixValue(ctx, z[2 * j:2 * j + 2])
    w = np.concatenate([sys.get_output_port(i).Eval(ctx) for i in range(3)])
    np.testing.assert_allclose(w, np.kron(A, np.eye(2)) @ z)


@pytest.mark.parametrize("kwargs, match", [
    (dict(adjacency=np.ones((2, 3)), n_z=1), "square"),
    (dict(adjacency=np.ones((2, 2)), n_z=0), "n_z"),
    (dict(adjacency=[[0, np.nan], [1, 0]], n_z=1), r"adjacency\[0, 1\]"),
    (dict(adjacency=np.ones((2, 2)), n_z=1, delays=np.zeros((3, 3)), period=0.1), "shape"),
    (dict(adjacency=np.ones((2, 2)), n_z=1, delays=[[0, -0.1], [0, 0]], period=0.1), r"delays\[0, 1\].*agent 2 to agent 1"),
    (dict(adjacency=np.ones((2, 2)), n_z=1, delays=np.zeros((2, 2))), "period"),
    (dict(adjacency=np.ones((2, 2)), n_z=1, delays=np.zeros((2, 2)), period=-1.0), "period"),
])
def test_interconnect_bad_input(kwargs, match):
    with pytest.raises(DimensionError, match=match):
        AdjacencyInterconnect(**kwargs)


def test_delay_periods_ignores_non_edges():
    L = delay_periods([[0, 1], [0, 0]], [[np.nan, 0.3], [-5.0, 0]], 0.1)
    assert L.tolist() == [[0, 3], [0, 0]]


def test_interconnect_delay_step():
    """A step sent at t = 0 over an edge with a 0.25 s delay arrives at t = 0.25 s."""
    h = 0.01
    A = np.array([[0.0, 2.0], [1.0, 0.0]])
    inter = AdjacencyInterconnect(A, 1, delays=[[0.0, 0.25], [0.0, 0.0]], period=h)
    assert inter.delay_periods.tolist() == [[0, 25], [0, 0]]
    assert not inter.HasDirectFeedthrough(1, 0) and inter.HasDirectFeedthrough(0, 1)
    assert inter.ToAutoDiffXd().num_discrete_state_groups() == 1
    b = DiagramBuilder()
    sys = b.AddSystem(inter)
    b.Connect(b.AddSystem(ConstantVectorSource([0.0])).get_output_port(), sys.get_input_port(0))
    b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(), sys.get_input_port(1))
    log = LogVectorOutput(sys.get_output_port(0), b, h / 4)
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(0.5)
    lg = log.FindLog(sim.get_context())
    t, w = lg.sample_times(), lg.data()[0]
    first = t[np.argmax(w > 1.0)]
    assert abs(first - 0.25) <= h + 1e-12
    np.testing.assert_allclose(w[t < 0.25 - h], 0.0)
    np.testing.assert_allclose(w[t > 0.25 + h], 2.0)


# ------------------------------------------------------------------ MakeCooperativeDiagram
def _two_agents(n_z=1):
    rng = np.random.default_rng(7)
    return [random_agent(rng, 2, n_z), random_agent(rng, 1, n_z)]


def test_cooperative_ports_and_states():
    agents = _two_agents(2)
    A = np.array([[0.0, 1.0], [0.5, 0.0]])
    d = MakeCooperativeDiagram(agents, A, name="coop")
    assert d.get_name() == "coop"
    assert port_names(d, "input") == [("w1[1]", 1), ("w1[2]", 1)]
    assert port_names(d, "output") == [("z1[1]", 1), ("z1[2]", 1)]
    ctx = d.CreateDefaultContext()
    ctx.SetContinuousState(np.arange(3.0))
    agent2 = d.GetSubsystemByName("agent[2]")
    np.testing.assert_allclose(agent2.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector(), [2.0])
    assert d.ToAutoDiffXd().num_input_ports() == 2


def test_cooperative_with_controllers_matches_lft():
    rng = np.random.default_rng(3)
    agents, Ks = [], []
    for i in range(2):
        g = random_agent(rng, 2, 1)
        B = np.hstack([g.B, rng.standard_normal((2, 1))])
        C = np.vstack([g.C, rng.standard_normal((1, 2))])
        D = np.zeros((3, 3))
        agents.append(StateSpace(g.A, B, C, D, inputs={"w1": 1, "w": 1, "u": 1}, outputs={"z1": 1, "z": 1, "y": 1}))
        Ks.append(StateSpace([[-2.0]], [[1.0]], [[rng.standard_normal()]], [[0.3]]))
    A = np.array([[0.0, 0.7], [1.2, 0.0]])
    d = MakeCooperativeDiagram(agents, A, controllers=[Ks[0], Ks[1]])
    closed = [g.lft_lower(K, inputs="u", outputs="y") for g, K in zip(agents, Ks)]
    assert_same_system(linearize_ports(d), lumped_reference(closed, A, 1))
    d_partial = MakeCooperativeDiagram(agents, A, controllers=[Ks[0], None])
    assert [n for n, _ in port_names(d_partial, "input")] == ["w1[1]", "w1[2]", "u[2]"]
    assert [n for n, _ in port_names(d_partial, "output")] == ["z1[1]", "z1[2]", "y[2]"]


def test_cooperative_bad_input():
    agents = _two_agents()
    A = np.array([[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(DimensionError, match="2 x 2"):
        MakeCooperativeDiagram(agents, np.eye(3))
    with pytest.raises(DimensionError, match="adjacency"):
        MakeCooperativeDiagram(agents)
    with pytest.raises(GroupError, match="agent 2 has no input group 'v'"):
        MakeCooperativeDiagram([agents[0].rename(inputs={"w": "v"}, outputs={"z": "q"}),
                                agents[1]], A, spatial=("v", "q"), n_z=1)
    with pytest.raises(DimensionError, match="n_z = 2"):
        MakeCooperativeDiagram(agents, A, n_z=2)
    with pytest.raises(GroupError, match="no output group 'y'"):
        MakeCooperativeDiagram(agents, A, controllers=[StateSpace([[-1.0]], [[1.0]], [[1.0]]), None])
    with pytest.raises(DimensionError, match="controllers"):
        MakeCooperativeDiagram(agents, A, controllers=[None])
    proper = [g.copy(D=np.ones_like(g.D)) for g in agents]
    with pytest.raises(NotWellPosedError, match="algebraic loop"):
        MakeCooperativeDiagram(proper, A)


def test_cooperative_accepts_object_with_agents_and_adjacency():
    class Net:
        def __init__(self, agents, adjacency):
            self.agents, self.adjacency = agents, adjacency

    agents = _two_agents()
    A = np.array([[0.0, 1.0], [1.0, 0.0]])
    d = MakeCooperativeDiagram(Net(agents, A))
    assert_same_system(linearize_ports(d), lumped_reference(agents, A, 1))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), N=st.integers(2, 4), n_z=st.sampled_from([1, 2]))
def test_linearize_equals_lumped(seed, N, n_z):
    rng = np.random.default_rng(seed)
    agents = [random_agent(rng, int(rng.integers(1, 4)), n_z) for _ in range(N)]
    A = rng.uniform(0.1, 2.0, (N, N)) * (rng.random((N, N)) < 0.6)  # weighted digraph
    np.fill_diagonal(A, 0.0)
    d = MakeCooperativeDiagram(agents, A)
    lin = linearize_ports(d)
    assert list(lin.inputs) == [f"w1[{i}]" for i in range(1, N + 1)]
    assert list(lin.outputs) == [f"z1[{i}]" for i in range(1, N + 1)]
    assert_same_system(lin, lumped_reference(agents, A, n_z))
    CooperativeSystem = getattr(network, "CooperativeSystem", None)
    if CooperativeSystem is not None:
        net = CooperativeSystem(agents, A)
        assert_same_system(lin, net.lumped())
        assert_same_system(linearize_ports(MakeCooperativeDiagram(net)), net.lumped())



def test_cooperative_exports_chosen_groups_as_the_lumped_model_keeps_them():
    """export=("w1", "z1", "z", "w"): the spatial output as a port (it still feeds the neighbours),
    the spatial input as an additive port; Linearize equals CooperativeSystem.lumped(keep=...)."""
    rng = np.random.default_rng(9)
    agents = [random_agent(rng, 2, 2), random_agent(rng, 1, 2), random_agent(rng, 2, 2)]
    A = np.array([[0.0, 0.6, 0.0], [0.4, 0.0, 0.7], [0.0, 0.5, 0.0]])
    net = network.CooperativeSystem(agents, A)
    keep = ("w1", "z1", "z", "w")
    d = MakeCooperativeDiagram(agents, A, export=keep)
    assert [n for n, _ in port_names(d, "input")] == ["w1[1]", "w[1]", "w1[2]", "w[2]", "w1[3]", "w[3]"]
    assert [n for n, _ in port_names(d, "output")] == ["z1[1]", "z[1]", "z1[2]", "z[2]", "z1[3]", "z[3]"]
    assert_same_system(linearize_ports(d), net.lumped(keep=keep))
    only = MakeCooperativeDiagram(agents, A, export=("z",))
    assert only.num_input_ports() == 0 and [n for n, _ in port_names(only, "output")] == ["z[1]", "z[2]", "z[3]"]
    with pytest.raises(GroupError, match="'q'"):
        MakeCooperativeDiagram(agents, A, export=("z", "q"))


def test_cooperative_export_with_controllers():
    rng = np.random.default_rng(4)
    agents, Ks = [], []
    for _ in range(2):
        g = random_agent(rng, 2, 1)
        agents.append(StateSpace(g.A, np.hstack([g.B, rng.standard_normal((2, 1))]),
                                 np.vstack([g.C, rng.standard_normal((1, 2))]), np.zeros((3, 3)),
                                 inputs={"w1": 1, "w": 1, "u": 1}, outputs={"z1": 1, "z": 1, "y": 1}))
        Ks.append(StateSpace([[-2.0]], [[1.0]], [[rng.standard_normal()]], [[0.3]]))
    A = np.array([[0.0, 0.7], [1.2, 0.0]])
    d = MakeCooperativeDiagram(agents, A, controllers=Ks, export=("w1", "z", "y"))
    assert [n for n, _ in port_names(d, "output")] == ["z[1]", "y[1]", "z[2]", "y[2]"]   # y read by K and exported
    closed = []
    for g, K in zip(agents, Ks):   # keep y beside the loop: duplicate it before closing
        iy = g.output_index("y")
        g2 = StateSpace(g.A, g.B, np.vstack([g.C, g.C[iy]]), np.vstack([g.D, g.D[iy]]), inputs=dict(g.inputs),
                        outputs=list(g.outputs.items()) + [("y_out", 1)])
        closed.append(g2.lft_lower(K, inputs="u", outputs="y").rename(outputs={"y_out": "y"}))
    ref = network.CooperativeSystem(closed, A).lumped(keep=("w1", "z", "y"))
    assert_same_system(linearize_ports(d), ref)
    with pytest.raises(GroupError, match="driven by controller 1"):
        MakeCooperativeDiagram(agents, A, controllers=Ks, export=("u",))


# ---------------------------------------------------------------------------- simulation
def test_step_response_matches_lumped_solution():
    agents = _two_agents()
    A = np.array([[0.0, 0.8], [-0.6, 0.0]])
    d = MakeCooperativeDiagram(agents, A)
    t, out = simulate_step(d, ["w1[1]"], 2.0, amplitude=1.5)
    assert set(out) == {"z1[1]", "z1[2]"}
    S = lumped_reference(agents, A, 1)
    assert list(S.inputs) == ["w1[1]", "w1[2]"] and list(S.outputs) == ["z1[1]", "z1[2]"]
    u = np.array([1.5, 0.0])
    n = S.n_states
    # exact step response: x(t) = int_0^t e^{A s} ds B u  via the augmented exponential
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = S.A, S.B @ u
    for tk in (0.3, 1.0, 2.0):
        k = int(np.argmin(abs(t - tk)))
        x = scipy.linalg.expm(M * t[k])[:n, n]
        z = np.array([out["z1[1]"][0, k], out["z1[2]"][0, k]])
        np.testing.assert_allclose(z, S.C @ x + S.D @ u, rtol=0, atol=1e-6)
    # the diagram itself was cloned, not consumed
    assert MakeCooperativeDiagram(agents, A).num_input_ports() == d.num_input_ports()
    with pytest.raises(GroupError, match="no input port"):
        simulate_step(d, ["w1[9]"], 1.0)


def test_cooperative_with_delays_simulates():
    """Agent 2 receives agent 1's z 0.2 s late: its response is the undelayed one shifted."""
    G = StateSpace([[-1.0]], [[1.0, 0.0]], [[1.0], [1.0]], inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    H = StateSpace([[-2.0]], [[0.0, 2.0]], [[1.0], [1.0]], inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    A = np.array([[0.0, 0.0], [1.0, 0.0]])
    h = 0.001
    d = MakeCooperativeDiagram([G, H], A, delays=[[0.0, 0.0], [0.2, 0.0]], period=h)
    t, out = simulate_step(d, ["w1[1]"], 1.0)
    d0 = MakeCooperativeDiagram([G, H], A)
    t0, out0 = simulate_step(d0, ["w1[1]"], 1.0)
    z2 = out["z1[2]"][0]
    ref = np.interp(t - 0.2, t0, out0["z1[2]"][0], left=0.0)
    mask = t > 0.05
    np.testing.assert_allclose(z2[mask], ref[mask], atol=5 * h)
    np.testing.assert_allclose(z2[t < 0.2], 0.0, atol=1e-12)


def test_cooperative_with_lpv_agent():
    lpv = _lpv()
    G = lpv.at(a=0.5, b=1.0)
    d = MakeCooperativeDiagram([lpv, G], np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert port_names(d, "input") == [("w1[1]", 1), ("rho[1]", 2), ("w1[2]", 1)]
    t, out = simulate_step(d, ["w1[1]", "rho[1]"], 0.5, amplitude={"rho[1]": [0.5, 1.0]})
    frozen = MakeCooperativeDiagram([G, G], np.array([[0.0, 1.0], [1.0, 0.0]]))
    t0, out0 = simulate_step(frozen, ["w1[1]"], 0.5)
    np.testing.assert_allclose(out["z1[2]"][0, -1], out0["z1[2]"][0, -1], atol=1e-7)
    with pytest.raises(EnvelopeError, match="outside the grid"):
        simulate_step(MakeCooperativeDiagram([lpv, G], np.zeros((2, 2))), ["rho[1]"], 0.1, amplitude=3.0)


def test_switched_gain_contract_and_schedule():
    import pytest as _pytest

    from drake_coop.errors import DimensionError as _DimErr
    from drake_coop.systems import SwitchedGain

    g = SwitchedGain(2, t_on=1.0, t_off=2.0, gain=3.0)
    assert g.num_input_ports() == 1 and g.get_input_port(0).get_name() == "v" and g.get_input_port(0).size() == 2
    assert g.num_output_ports() == 1 and g.get_output_port(0).get_name() == "d"
    ctx = g.CreateDefaultContext()
    g.get_input_port(0).FixValue(ctx, [1.0, -2.0])
    for t, expect in ((0.5, [0.0, 0.0]), (1.0, [3.0, -6.0]), (1.99, [3.0, -6.0]), (2.0, [0.0, 0.0])):
        ctx.SetTime(t)
        assert list(g.get_output_port(0).Eval(ctx)) == expect
    with _pytest.raises(_DimErr):
        SwitchedGain(1, t_on=2.0, t_off=1.0)
