"""Cooperative systems: agents with spatial and performance channels, coupled by a graph.

Each agent ``G^i`` has a *spatial* input/output pair (default ``w`` / ``z``) through which it
exchanges signals with its neighbours, ``w^i = sum_j a_ij z^j`` (2.12), and a *performance*
pair (default ``w1`` / ``z1``). Stacking the agents gives ``S = diag{G^i}`` (3.7)/(4.5); closing
``w = (A kron I_nz) z`` gives the lumped system ``H = F_L(S, A kron I)`` (3.8)/(4.6).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.linalg import block_diag

from drake_coop.errors import DimensionError, GroupError, NotWellPosedError
from drake_coop.graphs.graph import Graph, as_adjacency, kron_expand
from drake_coop.linear.groups import FAMILY_PATTERN
from drake_coop.linear.statespace import StateSpace, append

__all__ = ["CooperativeSystem"]


def _pair(value, what):
    if isinstance(value, str) or len(tuple(value)) != 2:
        raise GroupError(f"CooperativeSystem: {what} must be a pair (input group, output group), got {value!r}")
    a, b = (str(v) for v in value)
    return a, b


class CooperativeSystem:
    """N agents coupled through a weighted graph over their spatial channels.

    Parameters
    ----------
    agents : sequence of StateSpace
        Every agent has the input group ``spatial[0]`` and the output group ``spatial[1]``, of
        the same size ``n_z`` (the same for all agents), and the performance groups
        ``performance[0]`` (input) and ``performance[1]`` (output). Other groups (``d``, ``v``,
        ``u``, ``y`` ...) are kept as external channels of the lumped system.
    adjacency : array_like or Graph
        ``N x N``, ``a_ij >= 0`` the weight of the edge from agent ``j`` to agent ``i``,
        zero diagonal.
    performance : (str, str)
        Performance input and output group names.
    spatial : (str, str)
        Spatial input and output group names.
    name : str, optional

    Raises
    ------
    DimensionError, GroupError
        The message names the agent (1-based, as in the stacked group names ``w[i]``) and the
        group, with the expected and actual sizes.

    Examples
    --------
    >>> from drake_coop.linear import StateSpace
    >>> G = StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]],
    ...                inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    >>> S = CooperativeSystem([G, G], [[0, 0.5], [0.5, 0]])
    >>> H = S.lumped()
    >>> list(H.inputs), list(H.outputs)
    (['w1[1]', 'w1[2]'], ['z1[1]', 'z1[2]'])
    >>> sorted(H.poles().real.round(6).tolist())
    [-1.5, -0.5]
    """

    def __init__(self, agents: Sequence[StateSpace], adjacency, *, performance=("w1", "z1"),
                 spatial=("w", "z"), name: str = "", edge_uncertainty=None):
        agents = tuple(agents)
        if not agents:
            raise DimensionError("CooperativeSystem: no agents given")
        self.performance = _pair(performance, "performance")
        self.spatial = _pair(spatial, "spatial")
        if set(self.performance) & set(self.spatial):
            raise GroupError(f"CooperativeSystem: performance groups {self.performance} and spatial "
                             f"groups {self.spatial} must differ")
        self.name = str(name)
        n_z = None
        for k, G in enumerate(agents, start=1):
            if not isinstance(G, StateSpace):
                raise DimensionError(f"CooperativeSystem: agent {k} is a {type(G).__name__}, not a StateSpace")
            label = f"agent {k}" + (f" ({G.name!r})" if G.name else "")
            for side, groups, grp in (("input", G.inputs, self.spatial[0]), ("output", G.outputs, self.spatial[1]),
                                      ("input", G.inputs, self.performance[0]),
                                      ("output", G.outputs, self.performance[1])):
                if grp not in groups:
                    raise GroupError(f"CooperativeSystem: {label} has no {side} group {grp!r}; "
                                     f"its {side} groups are {list(groups)}")
            nw, nz = G.inputs[self.spatial[0]], G.outputs[self.spatial[1]]
            if nw != nz:
                raise DimensionError(
                    f"CooperativeSystem: {label}: spatial input {self.spatial[0]!r} has {nw} signals but "
                    f"spatial output {self.spatial[1]!r} has {nz}; they must be equal"
                )
            if nz < 1:
                raise DimensionError(f"CooperativeSystem: {label}: spatial group {self.spatial[1]!r} is empty")
            if n_z is None:
                n_z = nz
            elif nz != n_z:
                raise DimensionError(
                    f"CooperativeSystem: {label}: spatial output {self.spatial[1]!r} has {nz} signals, "
                    f"expected {n_z} (the size in agent 1)"
                )
        self.agents = agents
        self.n_z = int(n_z)
        A = as_adjacency(adjacency, what="CooperativeSystem adjacency")
        if A.shape != (len(agents), len(agents)):
            raise DimensionError(f"CooperativeSystem: adjacency must be {len(agents)}x{len(agents)} "
                                 f"for {len(agents)} agents, got shape {A.shape}")
        A.setflags(write=False)
        self._A = A
        if edge_uncertainty is not None:
            from drake_coop.network.edges import EdgeUncertainty, edge_list

            if not isinstance(edge_uncertainty, EdgeUncertainty):
                raise DimensionError(f"CooperativeSystem: edge_uncertainty must be an EdgeUncertainty, got "
                                     f"{type(edge_uncertainty).__name__}")
            edge_uncertainty.validate(edge_list(A))
        self.edge_uncertainty = edge_uncertainty

    # ------------------------------------------------------------------ data
    @property
    def n_agents(self) -> int:
        return len(self.agents)

    @property
    def adjacency(self) -> np.ndarray:
        """A copy of the ``N x N`` adjacency matrix."""
        return self._A.copy()

    @property
    def graph(self) -> Graph:
        return Graph(self._A, name=self.name)

    def __repr__(self):
        nm = f" {self.name!r}" if self.name else ""
        return (f"<CooperativeSystem{nm} agents={self.n_agents} n_z={self.n_z} "
                f"states={sum(G.n_states for G in self.agents)}>")

    @property
    def edges(self) -> tuple:
        """The edges, 1-based ``(i, j)`` (from agent j to agent i) with ``a_ij != 0``, sorted."""
        from drake_coop.network.edges import edge_list

        return edge_list(self._A)

    def with_adjacency(self, adjacency) -> "CooperativeSystem":
        """The same agents (and edge uncertainty declaration) coupled by another adjacency matrix."""
        return CooperativeSystem(self.agents, adjacency, performance=self.performance,
                                 spatial=self.spatial, name=self.name, edge_uncertainty=self.edge_uncertainty)

    def with_edge_uncertainty(self, edge_uncertainty) -> "CooperativeSystem":
        """The same system with uncertainty on its edges
        (:class:`~drake_coop.network.edges.EdgeUncertainty`; None removes it)."""
        return CooperativeSystem(self.agents, self._A, performance=self.performance, spatial=self.spatial,
                                 name=self.name, edge_uncertainty=edge_uncertainty)

    # -------------------------------------------------------------- models
    def _indexed(self, k: int, G: StateSpace) -> StateSpace:
        return G.rename(inputs={g: f"{g}[{k}]" for g in G.inputs},
                        outputs={g: f"{g}[{k}]" for g in G.outputs})

    def stacked(self) -> StateSpace:
        """``S = diag{G^i}`` with groups indexed by agent, ``"w1[1]", "w[1]", ..., "z[N]"``.

        Every group of agent ``i`` gets the suffix ``[i]`` (1-based); states are ordered agent 1,
        agent 2, ...
        """
        return append(*[self._indexed(k, G) for k, G in enumerate(self.agents, start=1)], name=self.name)

    def interconnection(self) -> np.ndarray:
        """``kron(A, I_nz)``, the static map ``w = (A kron I) z`` (2.15)."""
        return kron_expand(self._A, self.n_z)

    def lumped(self, keep: Sequence[str] | None = None) -> StateSpace:
        """The lumped system ``H = F_L(S, A kron I)`` of (3.8)/(4.6).

        Parameters
        ----------
        keep : sequence of str, optional
            The agents' groups (names without the index) the lumped system keeps, e.g.
            ``("w1", "z1", "z")``; None (default): every group but the spatial ones. The spatial
            output ``z`` may be kept (``z[i]``, the signal agent i sends its neighbours), and the
            spatial input ``w`` too, as an additive input: ``w_i = sum_j a_ij z_j + w[i]``.

        Returns
        -------
        StateSpace
            Groups ``g[i]`` in the order of :meth:`stacked` (agent-major, each agent's groups in
            its own order, a kept spatial group in its place); states agent 1, agent 2, ...

        Raises
        ------
        GroupError
            A kept name that is no group of any agent.
        NotWellPosedError
            If ``I - (A kron I) D_zw`` is singular (only possible when agents have spatial
            feedthrough ``D_zw != 0``).

        Examples
        --------
        >>> from drake_coop.linear import StateSpace
        >>> G = StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]],
        ...                inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
        >>> H = CooperativeSystem([G, G], [[0, 0.5], [0.5, 0]]).lumped(keep=("w1", "z"))
        >>> list(H.inputs), list(H.outputs)
        (['w1[1]', 'w1[2]'], ['z[1]', 'z[2]'])
        """
        w, z = self.spatial
        S = self.stacked()
        if keep is None:
            return S.lft_lower(self.interconnection(), inputs=w, outputs=z)
        keep = [keep] if isinstance(keep, str) else [str(g) for g in keep]
        known = {g for G in self.agents for g in list(G.inputs) + list(G.outputs)}
        unknown = [g for g in keep if g not in known]
        if unknown:
            raise GroupError(f"CooperativeSystem.lumped: no agent has the groups {unknown} to keep; the agents' "
                             f"groups are {sorted(known)}")
        kept = "{}~kept[{}]"  # the duplicate of a kept spatial group, renamed back after the loop is closed

        def duplicated(groups, index, name_of):
            cols, out, back = [], [], {}
            for g, n in groups.items():
                cols.append(index(g))
                out.append((g, n))
                m = FAMILY_PATTERN.match(g)
                if m and m.group("base") == name_of and name_of in keep:
                    tmp = kept.format(name_of, m.group("idx"))
                    cols.append(index(g))
                    out.append((tmp, n))
                    back[tmp] = g
            return np.concatenate(cols).astype(int), out, back

        ii, outs, back_out = duplicated(S.outputs, S.output_index, z)
        jj, ins, back_in = duplicated(S.inputs, S.input_index, w)
        S2 = StateSpace(S.A, S.B[:, jj], S.C[ii], S.D[np.ix_(ii, jj)], inputs=ins, outputs=outs, states=S.states,
                        name=S.name)
        L = S2.lft_lower(self.interconnection(), inputs=w, outputs=z).rename(inputs=back_in, outputs=back_out)

        def chosen(groups):
            return [g for g in groups if (FAMILY_PATTERN.match(g).group("base") if FAMILY_PATTERN.match(g) else g)
                    in keep]

        return L.subsystem(outputs=chosen(L.outputs), inputs=chosen(L.inputs))

    def performance_map(self) -> StateSpace:
        """The lumped map from every agent's performance input to every performance output."""
        return self.lumped()[self.performance[1], self.performance[0]]

    def lumped_matrices(self) -> StateSpace:
        """The lumped system by the explicit formula (3.8), from the agents' block matrices.

        With ``S`` partitioned as in (3.7) into external channels ``(e, o)`` and spatial channels
        ``(w, z)``::

            A_H = A + B G C,   B_H = B1 + B G F1,   C_H = C1 + E1 G C,   D_H = D1 + E1 G F1,

        where ``G = (I - AA D_zw)^-1 AA`` and ``AA = A kron I_nz``; for ``D_zw = 0``, as assumed in
        (3.7), ``G = AA`` and this is exactly (3.8). Computed independently of
        :meth:`StateSpace.lft_lower`, as a check of :meth:`lumped`; same groups and state order.
        """
        w_in, z_out = self.spatial
        blocks = {key: [] for key in ("A", "B1", "B", "C1", "C", "D1", "E1", "F1", "Dzw")}
        in_groups, out_groups, states = [], [], []
        named = any(G.states for G in self.agents)
        for k, G in enumerate(self.agents, start=1):
            ext_in = [g for g in G.inputs if g != w_in]
            ext_out = [g for g in G.outputs if g != z_out]
            ei = G.input_index(ext_in) if ext_in else np.zeros(0, int)
            eo = G.output_index(ext_out) if ext_out else np.zeros(0, int)
            wi, zi = G.input_index(w_in), G.output_index(z_out)
            blocks["A"].append(G.A)
            blocks["B1"].append(G.B[:, ei])
            blocks["B"].append(G.B[:, wi])
            blocks["C1"].append(G.C[eo, :])
            blocks["C"].append(G.C[zi, :])
            blocks["D1"].append(G.D[np.ix_(eo, ei)])
            blocks["E1"].append(G.D[np.ix_(eo, wi)])
            blocks["F1"].append(G.D[np.ix_(zi, ei)])
            blocks["Dzw"].append(G.D[np.ix_(zi, wi)])
            in_groups += [(f"{g}[{k}]", G.inputs[g]) for g in ext_in]
            out_groups += [(f"{g}[{k}]", G.outputs[g]) for g in ext_out]
            if named:
                states += [f"{s}[{k}]" for s in (G.states or [f"x{i}" for i in range(G.n_states)])]
        M = {key: block_diag(*v) for key, v in blocks.items()}
        AA = self.interconnection()
        if np.any(M["Dzw"]):
            L = np.eye(AA.shape[0]) - AA @ M["Dzw"]
            if np.linalg.cond(L) > 1e12:
                raise NotWellPosedError("CooperativeSystem: I - (A kron I) D_zw is singular; the "
                                        "interconnection is not well posed")
            Gm = np.linalg.solve(L, AA)
        else:
            Gm = AA
        A_H = M["A"] + M["B"] @ Gm @ M["C"]
        B_H = M["B1"] + M["B"] @ Gm @ M["F1"]
        C_H = M["C1"] + M["E1"] @ Gm @ M["C"]
        D_H = M["D1"] + M["E1"] @ Gm @ M["F1"]
        return StateSpace(A_H, B_H, C_H, D_H, inputs=in_groups, outputs=out_groups,
                          states=states if named else None, name=self.name)
