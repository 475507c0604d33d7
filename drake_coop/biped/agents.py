"""Graph-theoretic split of ASLB into three agents (6.22)-(6.28) and the partitioned dynamics (6.43)-(6.45).

Agent 1 is the floating base with two coincident nodes (1 and 2), agent 2 the right leg (node 3),
agent 3 the left leg (node 4). The edges (node 3, node 1) and (node 2, node 4) are rigid and
bidirectional, giving the adjacency (6.23) and the Laplacian ``L = I_4 - A`` (6.24).

Every agent's state is its velocity in the body frame: ``x_1 = [v_B, w_B]`` (6),
``x_i = [v_B, w_B, theta_a_dot]`` (9) for the legs, whose bases are massless copies of the node.
Agent dynamics (6.28)::

    M_1 x1_dot + C_1 x1 + G_1 = -W_1 - W_2                    (base: reactions of the two edges)
    M_i xi_dot + C_i xi + G_i = S_i tau_i + J_Ci^T F_Ci + [I_6; 0] W_i     (legs i = 2, 3)

(6.26) as written makes the wrenches at the two ends of an edge *equal*: that holds for the edge's
wrench variable, which acts on the leg and, with opposite sign (the bar of (6.44)), on the base.
With the Laplacian constraints ``L_x = 0`` (equal base velocities) and ``L_w = 0`` the three agents
sum to the lumped model exactly (checked in the tests against Drake's mass matrix).

Examples
--------
>>> A = adjacency()
>>> laplacian().tolist()[0]
[1.0, 0.0, -1.0, 0.0]
>>> L_x = laplacian_kron(6) @ np.ones(24)
>>> float(abs(L_x).max())
0.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_coop.biped.dynamics import AslbDynamics
from drake_coop.errors import DimensionError, OptionError

__all__ = ["adjacency", "laplacian", "laplacian_kron", "node_stack", "AgentTerms", "agent_terms",
           "partition", "assemble_lumped", "AGENT_OF_LEG", "LEG_OF_AGENT"]

AGENT_OF_LEG = {"R": 2, "L": 3}
LEG_OF_AGENT = {2: "R", 3: "L"}


def adjacency() -> np.ndarray:
    """(6.23): nodes 1, 2 on the base, node 3 on the right leg, node 4 on the left leg."""
    A = np.zeros((4, 4))
    A[0, 2] = A[2, 0] = 1.0
    A[1, 3] = A[3, 1] = 1.0
    return A


def laplacian() -> np.ndarray:
    """(6.24) L = I_4 - A (every node has one neighbour, so this is D - A)."""
    return np.eye(4) - adjacency()


def laplacian_kron(p: int) -> np.ndarray:
    """(6.25) L kron I_p for a shared signal of size p."""
    if p < 1:
        raise DimensionError(f"laplacian_kron: signal size p must be >= 1, got {p}")
    return np.kron(laplacian(), np.eye(p))


def node_stack(x1, x2, x3) -> np.ndarray:
    """The node vector [x1; x1; x2_base; x3_base] of (6.26) (node 1 and 2 both carry agent 1)."""
    x1, x2, x3 = (np.asarray(v, float).reshape(-1) for v in (x1, x2, x3))
    if x1.size != 6 or x2.size < 6 or x3.size < 6:
        raise DimensionError(f"node_stack: expected agent states of size 6, 9, 9, got {x1.size}, {x2.size}, {x3.size}")
    return np.r_[x1, x1, x2[:6], x3[:6]]


@dataclass(frozen=True)
class AgentTerms:
    """M, C, G (6.28) of one agent at a state, partitioned (6.43) into base (b) and joint (q) blocks.

    Attributes
    ----------
    agent : int
    M, C : ndarray (n, n)
    G : ndarray (n,)
    S : ndarray (n, n_tau)
        Torque selection (joint rows).
    Jc : ndarray (3, n) or None
        Foot velocity Jacobian of a leg agent (F_B), ``J_C`` of (6.28).
    r_c : ndarray (3,) or None
        Foot position in F_B.
    Ja : ndarray (6, n)
        Where the edge wrench enters: ``J_A^T W`` with ``J_A = [I_6, 0]``.
    """

    agent: int
    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    S: np.ndarray
    Jc: np.ndarray | None
    r_c: np.ndarray | None
    Ja: np.ndarray

    def blocks(self, name: str = "M") -> dict:
        """The (6.43) partition ``bb, bq, qb, qq`` of ``M`` or ``C``."""
        return partition(getattr(self, name))


def partition(X: np.ndarray) -> dict:
    """Split an (n, n) matrix into base (first 6) and joint blocks: bb, bq, qb, qq (6.43)."""
    X = np.asarray(X, float)
    return {"bb": X[:6, :6], "bq": X[:6, 6:], "qb": X[6:, :6], "qq": X[6:, 6:]}


def agent_terms(dyn: AslbDynamics, agent: int, q: dict, x) -> AgentTerms:
    """Pinocchio M, C, G of an agent sub-model at configuration ``q`` and agent state ``x``.

    Parameters
    ----------
    dyn : AslbDynamics
    agent : int
        1 (base), 2 (right leg) or 3 (left leg).
    q : dict
        ``"base"`` (7,) and the leg's ``"R"`` / ``"L"`` theta_a (3,).
    x : array
        The agent state (6 or 9).
    """
    if agent not in (1, 2, 3):
        raise OptionError(f"agent must be 1, 2 or 3, got {agent!r}")
    t = dyn.terms(agent, q, x)
    n = 6 if agent == 1 else 9
    S = np.zeros((n, n - 6))
    S[6:, :] = np.eye(n - 6)
    leg = LEG_OF_AGENT.get(agent)
    Ja = np.zeros((6, n))
    Ja[:, :6] = np.eye(6)
    return AgentTerms(agent, t["M"], t["C"], t["G"], S, t.get(f"J_{leg}"), t.get(f"r_{leg}"), Ja)


def assemble_lumped(terms: dict) -> tuple:
    """Lumped (12-coordinate) M and C x + G from the three agents under L_x = 0 and L_w = 0.

    Eliminating the edge wrenches (their sum over both ends vanishes) adds the base rows of all
    agents and keeps the joint rows of the legs. ``terms`` maps agent -> (AgentTerms, x).
    """
    M = np.zeros((12, 12))
    h = np.zeros(12)
    for agent, (t, x) in terms.items():
        x = np.asarray(x, float)
        idx = np.r_[0:6] if agent == 1 else np.r_[0:6, 6 + 3 * (agent - 2): 9 + 3 * (agent - 2)]
        M[np.ix_(idx, idx)] += t.M
        h[idx] += t.C @ x + t.G
    return M, h
