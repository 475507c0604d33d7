"""Seeded random uncertain networks: small robustly hard test cases for the compositional certificates.

Each agent is a stable 2-state system with a performance channel (``w1 -> z1``) that enters where
its spatial input does and reads its spatial output, and a norm-bounded uncertainty channel
(groups ``d`` / ``v``, :func:`drake_coop.network.add_uncertainty_channel`) on its spatial input.
The digraph is dense: every ordered pair is an edge with probability ``edge_probability``, its
weight uniform in ``weights``. Such networks are strongly connected with many cycles, and with
edge delays their robust level is often close to the robust-stability limit: where compositional
ADMM is hardest (:mod:`drake_coop.iqc.compositional.admm`).

Examples
--------
>>> coop = random_uncertain_network(4, seed=1)
>>> coop.n_agents, [G.n_states for G in coop.agents]
(4, [2, 2, 2, 2])
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.network.cooperative import CooperativeSystem
from drake_coop.network.extended import add_uncertainty_channel
from drake_coop.plants.teams import MAX_TEAM_SIZE

__all__ = ["random_uncertain_agent", "random_uncertain_network"]


def random_uncertain_agent(rng: np.random.Generator, name: str = "r") -> StateSpace:
    """One agent of the module docstring, drawn from ``rng``: ``A`` a standard normal matrix shifted
    to a stability margin in ``[1, 2]``, ``b``, ``c`` standard normal, the uncertainty input
    ``0.3 N(0, 1)`` and its feedthrough 0.1 to ``z`` and ``z1``."""
    A = rng.standard_normal((2, 2))
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0 + rng.uniform()) * np.eye(2)
    b, c = rng.standard_normal((2, 1)), rng.standard_normal((1, 2))
    G = StateSpace(A, np.hstack([b, b]), np.vstack([c, c]), inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1},
                   name=name)
    bd = 0.3 * rng.standard_normal((2, 1))
    return add_uncertainty_channel(G, Bd=bd, Dd={"z": [[0.1]], "z1": [[0.1]]})


def random_uncertain_network(N: int, *, seed: int = 0, edge_probability: float = 0.6,
                             weights: tuple = (0.05, 0.3)) -> CooperativeSystem:
    """``N`` agents (:func:`random_uncertain_agent`, names ``r0``, ``r1``, ...) on the seeded dense
    digraph of the module docstring.

    Raises
    ------
    DimensionError
        ``N`` not an integer in ``[1, MAX_TEAM_SIZE]``, a negative seed, ``edge_probability`` not in
        ``[0, 1]``, ``weights`` not ``0 < low <= high`` (finite).
    """
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or not 1 <= int(N) <= MAX_TEAM_SIZE:
        raise DimensionError(f"random_uncertain_network: N must be an integer in [1, {MAX_TEAM_SIZE}], got {N!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DimensionError(f"random_uncertain_network: seed must be an integer >= 0, got {seed!r}")
    p = edge_probability
    if not (isinstance(p, (int, float)) and not isinstance(p, bool) and 0.0 <= p <= 1.0):
        raise DimensionError(f"random_uncertain_network: edge_probability must be in [0, 1], got {p!r}")
    try:
        lo, hi = (float(w) for w in weights)
    except (TypeError, ValueError):
        raise DimensionError(f"random_uncertain_network: weights must be a pair (low, high), got {weights!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise DimensionError(f"random_uncertain_network: weights must satisfy 0 < low <= high, got {weights!r}")
    rng = np.random.default_rng(int(seed))
    n = int(N)
    agents = [random_uncertain_agent(rng, f"r{k}") for k in range(n)]
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j and rng.uniform() < p:
                A[i, j] = rng.uniform(lo, hi)
    return CooperativeSystem(agents, A)
