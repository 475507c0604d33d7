"""Random small cooperative systems for the compositional tests (a helper module, not a test file)."""

import numpy as np

from drake_coop.linear import StateSpace
from drake_coop.network import CooperativeSystem, add_uncertainty_channel


def random_agent(rng, k):
    """A stable 2-state agent with an uncertainty channel on its spatial input, and a performance
    channel that enters where the spatial input does and reads the spatial output (w_ext -> z)."""
    A = rng.standard_normal((2, 2))
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0 + rng.uniform()) * np.eye(2)
    b, c = rng.standard_normal((2, 1)), rng.standard_normal((1, 2))
    G = StateSpace(A, np.hstack([b, b]), np.vstack([c, c]), inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1},
                   name=f"r{k}")
    bd = 0.3 * rng.standard_normal((2, 1))
    return add_uncertainty_channel(G, Bd=bd, Dd={"z": [[0.1]], "z1": [[0.1]]})


def random_network(seed, N):
    """``N`` random agents (:func:`random_agent`) on a seeded dense digraph: each edge with
    probability 0.6, weight in [0.05, 0.3]."""
    rng = np.random.default_rng(seed)
    agents = [random_agent(rng, k) for k in range(N)]
    A = np.zeros((N, N))
    for i in range(N):
        for j in range(N):
            if i != j and rng.uniform() < 0.6:
                A[i, j] = rng.uniform(0.05, 0.3)
    return CooperativeSystem(agents, A)
