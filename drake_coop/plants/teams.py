"""Heterogeneous teams of small agents for scaling studies: the chapter-3 and chapter-4 agents with a
seeded per-agent parameter spread.

* ``"chapter3"``: the F-16 VISTA short period with its state feedback (3.56)-(3.58) at a flight
  condition drawn per agent (h in [1000, 10000] ft, M in [0.35, 0.6]) and the gains of (3.58)
  scaled by ``1 + spread u`` (u uniform in [-1, 1]); 3 states.
* ``"chapter4"``: the agent (4.46) with every entry of its A matrix scaled by ``1 + spread u``
  and a first-order sensor lag ``1 / (tau s + 1)`` on its spatial output (tau in [0.05, 0.2] s);
  3 states.
* ``"mixed"``: the two families alternating.

Every agent is checked stable with its local loop (drawn again otherwise). Groups are those of the
chapters' agents: inputs ``w1`` (performance), ``w`` (spatial); outputs ``z1``, ``z``.

Examples
--------
>>> team = heterogeneous_team(4, "mixed", seed=0)
>>> [G.n_states for G in team], all(G.is_stable() for G in team)
([3, 3, 3, 3], True)
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from drake_coop.errors import DimensionError, OptionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.plants.chapter3 import CHAPTER3_GAINS, chapter3_agent

__all__ = ["heterogeneous_team", "TEAM_FAMILIES", "MAX_TEAM_SIZE"]

TEAM_FAMILIES = ("chapter3", "chapter4", "mixed")
#: a bound on team sizes (a user error beyond it; the studies here go to 1000)
MAX_TEAM_SIZE = 100_000


def _chapter3(rng, spread, k):
    K = np.asarray(CHAPTER3_GAINS[k % 3], float) * (1 + spread * rng.uniform(-1, 1, 3))
    return chapter3_agent(K, h=float(rng.uniform(1000.0, 10000.0)), M=float(rng.uniform(0.35, 0.6)),
                          name=f"chapter-3 agent {k + 1}")


def _chapter4(rng, spread, k):
    A = np.array([[0.0, 2.0], [-0.5, -3.0]]) * (1 + spread * rng.uniform(-1, 1, (2, 2)))
    tau = float(rng.uniform(0.05, 0.2))
    # states [x1, x2, x_lag]: z = x_lag, x_lag' = (x2 + w1 - x_lag) / tau (the agent's z of (4.46), lagged)
    Af = np.zeros((3, 3))
    Af[:2, :2] = A
    Af[2, 1], Af[2, 2] = 1.0 / tau, -1.0 / tau
    B = np.array([[0.0, 0.0], [1.0, 1.0], [1.0 / tau, 0.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return StateSpace(Af, B, C, np.zeros((2, 2)), inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1},
                      name=f"chapter-4 agent {k + 1}")


def heterogeneous_team(N: int, family: Literal["chapter3", "chapter4", "mixed"] = "mixed", *, seed: int = 0,
                       spread: float = 0.2) -> list:
    """``N`` stable agents of ``family`` with a seeded parameter spread (module docstring).

    Raises
    ------
    OptionError
        An unknown family.
    DimensionError
        ``N`` not in ``[1, MAX_TEAM_SIZE]``, ``spread`` not in ``[0, 0.5]``, a negative seed.
    """
    if family not in TEAM_FAMILIES:
        raise OptionError(f"heterogeneous_team: family must be one of {TEAM_FAMILIES}, got {family!r}")
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or not 1 <= int(N) <= MAX_TEAM_SIZE:
        raise DimensionError(f"heterogeneous_team: N must be an integer in [1, {MAX_TEAM_SIZE}], got {N!r}")
    if not (isinstance(spread, (int, float)) and 0.0 <= float(spread) <= 0.5):
        raise DimensionError(f"heterogeneous_team: spread must be in [0, 0.5], got {spread!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DimensionError(f"heterogeneous_team: seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    team = []
    for k in range(int(N)):
        kind = family if family != "mixed" else ("chapter3" if k % 2 == 0 else "chapter4")
        make = _chapter3 if kind == "chapter3" else _chapter4
        for _ in range(100):
            G = make(rng, float(spread), k)
            if G.is_stable(margin=1e-3):
                break
        else:  # pragma: no cover - the spreads allowed keep every draw stable in practice
            raise DimensionError(f"heterogeneous_team: no stable {kind} agent drawn in 100 tries")
        team.append(G)
    return team
