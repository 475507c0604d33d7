"""Diagram factory for a cooperative system: agents, optional local controllers, interconnection.

:func:`MakeCooperativeDiagram` builds the Drake Diagram of ``N`` agents ``G_i`` coupled through
``w = (A kron I) z`` (the spatial groups, ``"w"`` in and ``"z"`` out by default), optionally with a
local controller ``K_i`` closing ``y_i -> K_i -> u_i``. Every other agent port is exported as
``"<group>[i]"`` (1-based agent index).

Ordering guarantees (what ``Linearize`` and the lumped model rely on):

* continuous state: agent 1's states, then controller 1's (if any), then agent 2's, controller 2's
  ... - the state of ``append(*closed_loop_agents)``, where ``closed_loop_agent_i =
  G_i.lft_lower(K_i, inputs="u", outputs="y")``;
* exported input ports: agent-major, each agent's input groups in its own order without the
  spatial group (and without ``"u"`` when a controller drives it), then controller i's extra
  input groups; exported output ports likewise (without the spatial group, and without ``"y"``
  when a controller reads it). This is the group order of
  ``append(*agents).lft_lower(np.kron(A, np.eye(n_z)), inputs="w", outputs="z")`` and of
  ``CooperativeSystem(agents, A).lumped()``;
* with ``export``: the same order restricted to the chosen groups, a chosen spatial group in its
  place among the agent's groups, as ``CooperativeSystem(agents, A).lumped(keep=export)`` orders
  them.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder

from drake_coop.errors import DimensionError, GroupError, NotWellPosedError
from drake_coop.linear.lpv import GridLPV
from drake_coop.linear.statespace import StateSpace
from drake_coop.systems.agent import AgentSystem
from drake_coop.systems.interconnect import AdjacencyInterconnect
from drake_coop.systems.lpv_agent import LpvAgentSystem

__all__ = ["MakeCooperativeDiagram"]


def _model(agent):
    return agent.reference if isinstance(agent, GridLPV) else agent


def _controller_ports(K, i, y_size, u_size):
    """Names of K's input (fed by the agent's y) and output (driving the agent's u) groups."""
    who = f"controller {i}"
    if len(K.inputs) == 1:
        k_in = next(iter(K.inputs))
    elif "y" in K.inputs:
        k_in = "y"
    else:
        raise GroupError(f"{who}: has input groups {list(K.inputs)}; name the one fed by the agent's 'y' as 'y'")
    if len(K.outputs) == 1:
        k_out = next(iter(K.outputs))
    elif "u" in K.outputs:
        k_out = "u"
    else:
        raise GroupError(f"{who}: has output groups {list(K.outputs)}; name the one driving the agent's 'u' as 'u'")
    if K.inputs[k_in] != y_size:
        raise DimensionError(f"{who}: input group {k_in!r} has {K.inputs[k_in]} signals, agent {i}'s 'y' has {y_size}")
    if K.outputs[k_out] != u_size:
        raise DimensionError(f"{who}: output group {k_out!r} has {K.outputs[k_out]} signals, agent {i}'s 'u' has {u_size}")
    return k_in, k_out


def _unpack(agents, adjacency, spatial):
    if adjacency is None and hasattr(agents, "agents") and hasattr(agents, "adjacency"):
        spatial = tuple(getattr(agents, "spatial", spatial))
        agents, adjacency = agents.agents, agents.adjacency
    adjacency = getattr(adjacency, "adjacency", adjacency)  # a graphs.Graph
    if adjacency is None:
        raise DimensionError("MakeCooperativeDiagram: give (agents, adjacency), or one object with "
                             ".agents and .adjacency (e.g. a CooperativeSystem)")
    agents = list(agents)
    if not agents:
        raise DimensionError("MakeCooperativeDiagram: no agents given")
    for i, g in enumerate(agents, 1):
        if not isinstance(g, (StateSpace, GridLPV)):
            raise DimensionError(f"MakeCooperativeDiagram: agent {i} is a {type(g).__name__}, "
                                 "not a StateSpace or GridLPV")
    A = np.asarray(adjacency, dtype=float)
    if A.shape != (len(agents), len(agents)):
        raise DimensionError(f"MakeCooperativeDiagram: adjacency must be {len(agents)} x {len(agents)} "
                             f"for {len(agents)} agents, got shape {A.shape}")
    if len(spatial) != 2:
        raise GroupError(f"MakeCooperativeDiagram: spatial must be a pair (input group, output group), got {spatial!r}")
    return agents, A, (str(spatial[0]), str(spatial[1]))


def MakeCooperativeDiagram(agents, adjacency=None, *, n_z=None, spatial=("w", "z"), controllers=None,
                           delays=None, period=0.001, export=None, name="cooperative"):
    """Build the Drake Diagram of a cooperative system.

    Parameters
    ----------
    agents : sequence of StateSpace or GridLPV, or an object with ``.agents`` and ``.adjacency``
        The agents ``G_1 .. G_N``; each has the input group ``spatial[0]`` and the output group
        ``spatial[1]``, both of size ``n_z``. A GridLPV agent becomes an
        :class:`LpvAgentSystem` whose ``"rho"`` port is exported as ``"rho[i]"`` (such a Diagram
        is double only). When a single object is given (e.g. a
        :class:`~drake_coop.network.CooperativeSystem`), leave ``adjacency`` out; its ``spatial``
        attribute, if any, replaces ``spatial``.
    adjacency : (N, N) array_like or Graph
        Edge weights: ``w_i = sum_j a_ij z_j`` (any finite real weights, self loops allowed).
    n_z : int, optional
        Size of the spatial signals; by default that of agent 1's ``spatial[0]`` group.
    spatial : (str, str)
        Names of the spatial input and output groups.
    controllers : sequence of (StateSpace or None), optional
        One entry per agent: ``K_i`` reads agent i's output ``"y"`` and drives its input ``"u"``
        (K's input/output group is its only one, else the one named ``"y"`` / ``"u"``). K's
        other groups are exported as ``"<group>[i]"``.
    delays : (N, N) array_like, optional
        Per-edge transport delays in seconds, see :class:`AdjacencyInterconnect`.
    period : float
        Update period of the delay lines (used only with ``delays``).
    export : sequence of str, optional
        The groups (names without the index) exported as ports ``"<group>[i]"``, of the agents and
        the controllers; None (default): every group not wired inside. The spatial output ``z``
        (also sent to the neighbours) may be chosen, and so may a measurement ``y`` a controller
        reads; the spatial input ``w`` too, as an additive input: an ``Adder`` gives agent i
        ``sum_j a_ij z_j`` (after its delay) plus the port ``"w[i]"``. An input a controller
        drives (``u``) cannot be exported.
    name : str
        Name of the Diagram.

    Returns
    -------
    pydrake.systems.framework.Diagram
        Subsystems ``"agent[i]"``, ``"controller[i]"`` and ``"interconnect"``. See the module
        docstring for the order of states and exported ports.

    Raises
    ------
    DimensionError, GroupError
        On missing groups or mismatched sizes (naming agent, group and sizes).
    NotWellPosedError
        When direct feedthrough closes an algebraic loop (Drake does not solve those).

    Examples
    --------
    >>> import numpy as np
    >>> from drake_coop.linear import StateSpace
    >>> G = StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]],
    ...                inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    >>> d = MakeCooperativeDiagram([G, G], np.array([[0.0, 1.0], [1.0, 0.0]]))
    >>> [d.get_input_port(k).get_name() for k in range(d.num_input_ports())]
    ['w1[1]', 'w1[2]']
    """
    agents, A, (w_name, z_name) = _unpack(agents, adjacency, spatial)
    N = len(agents)
    if export is not None:
        export = {export} if isinstance(export, str) else {str(g) for g in export}
        known = {g for a in agents for g in list(_model(a).inputs) + list(_model(a).outputs)} | \
            {g for K in (controllers or []) if isinstance(K, StateSpace) for g in list(K.inputs) + list(K.outputs)}
        if export - known:
            raise GroupError(f"MakeCooperativeDiagram: no agent or controller has the groups {sorted(export - known)} "
                             f"to export; their groups are {sorted(known)}")
    first = _model(agents[0])
    if n_z is None:
        if w_name not in first.inputs:
            raise GroupError(f"MakeCooperativeDiagram: agent 1 has no input group {w_name!r}; "
                             f"input groups are {list(first.inputs)}")
        n_z = first.inputs[w_name]
    controllers = [None] * N if controllers is None else list(controllers)
    if len(controllers) != N:
        raise DimensionError(f"MakeCooperativeDiagram: {len(controllers)} controllers for {N} agents")
    interconnect = AdjacencyInterconnect(A, n_z, delays=delays, period=period if delays is not None else None)

    builder = DiagramBuilder()
    exported_in, exported_out = set(), set()

    def export_port(port, group, i, side):
        label = f"{group}[{i}]"
        names = exported_in if side == "input" else exported_out
        if label in names:
            raise GroupError(f"MakeCooperativeDiagram: exported {side} name {label!r} occurs twice")
        names.add(label)
        (builder.ExportInput if side == "input" else builder.ExportOutput)(port, label)

    systems = []
    for i, (agent, K) in enumerate(zip(agents, controllers), 1):
        G = _model(agent)
        for group, side, groups in ((w_name, "input", G.inputs), (z_name, "output", G.outputs)):
            if group not in groups:
                raise GroupError(f"MakeCooperativeDiagram: agent {i} has no {side} group {group!r}; "
                                 f"{side} groups are {list(groups)}")
            if groups[group] != n_z:
                raise DimensionError(f"MakeCooperativeDiagram: agent {i}'s {side} group {group!r} has "
                                     f"{groups[group]} signals, expected n_z = {n_z}")
        sys = builder.AddSystem(LpvAgentSystem(agent) if isinstance(agent, GridLPV) else AgentSystem(agent))
        sys.set_name(f"agent[{i}]")
        ksys = k_in = k_out = None
        if K is not None:
            if not isinstance(K, StateSpace):
                raise DimensionError(f"MakeCooperativeDiagram: controller {i} is a {type(K).__name__}, not a StateSpace")
            for group, side, groups in (("y", "output", G.outputs), ("u", "input", G.inputs)):
                if group not in groups:
                    raise GroupError(f"MakeCooperativeDiagram: controller {i} given, but agent {i} has no "
                                     f"{side} group {group!r}; {side} groups are {list(groups)}")
            k_in, k_out = _controller_ports(K, i, G.outputs["y"], G.inputs["u"])
            if np.any(G[("y", "u")].D != 0) and np.any(K[(k_out, k_in)].D != 0):
                raise NotWellPosedError(f"MakeCooperativeDiagram: agent {i} (y <- u) and controller {i} both "
                                        "have direct feedthrough: an algebraic loop Drake cannot solve")
            ksys = builder.AddSystem(AgentSystem(K))
            ksys.set_name(f"controller[{i}]")
            builder.Connect(sys.GetOutputPort("y"), ksys.GetInputPort(k_in))
            builder.Connect(ksys.GetOutputPort(k_out), sys.GetInputPort("u"))
        systems.append((sys, ksys, k_in, k_out, G, K))
    builder.AddSystem(interconnect)
    spatial_inputs = {}
    for i, (sys, *_rest) in enumerate(systems, 1):
        builder.Connect(sys.GetOutputPort(z_name), interconnect.GetInputPort(f"z[{i}]"))
        if export is not None and w_name in export:  # w_i = received + the exported input
            add = builder.AddSystem(Adder(2, n_z))
            add.set_name(f"spatial input[{i}]")
            builder.Connect(interconnect.GetOutputPort(f"w[{i}]"), add.get_input_port(0))
            builder.Connect(add.get_output_port(), sys.GetInputPort(w_name))
            spatial_inputs[i] = add.get_input_port(1)
        else:
            builder.Connect(interconnect.GetOutputPort(f"w[{i}]"), sys.GetInputPort(w_name))

    for side in ("input", "output"):
        for i, (sys, ksys, k_in, k_out, G, K) in enumerate(systems, 1):
            if side == "input":
                wired = {w_name} | ({"u"} if ksys is not None else set())
                groups = list(G.inputs) + (["rho"] if isinstance(agents[i - 1], GridLPV) else [])
                kgroups = [g for g in K.inputs if g != k_in] if ksys is not None else []
                get = "GetInputPort"
            else:
                wired = {z_name} | ({"y"} if ksys is not None else set())
                groups = list(G.outputs)
                kgroups = [g for g in K.outputs if g != k_out] if ksys is not None else []
                get = "GetOutputPort"
            for g in groups:
                if export is None:
                    if g not in wired:
                        export_port(getattr(sys, get)(g), g, i, side)
                elif g in export:
                    if side == "input" and g == w_name:
                        export_port(spatial_inputs[i], g, i, side)
                    elif side == "input" and g in wired:
                        raise GroupError(f"MakeCooperativeDiagram: agent {i}'s input {g!r} is driven by controller "
                                         f"{i}; it cannot be exported")
                    else:
                        export_port(getattr(sys, get)(g), g, i, side)
            for g in kgroups:
                if export is None or g in export:
                    export_port(getattr(ksys, get)(g), g, i, side)
    try:
        diagram = builder.Build()
    except RuntimeError as err:
        if "algebraic loop" in str(err).lower():
            raise NotWellPosedError(f"MakeCooperativeDiagram: the interconnection has an algebraic loop "
                                    f"(direct feedthrough {w_name} -> {z_name} around a cycle of the graph "
                                    f"without delays): {err}") from err
        raise
    diagram.set_name(name)
    return diagram
