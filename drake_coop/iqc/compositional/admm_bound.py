"""A lower bound on the compositional level from an ADMM dual iterate (:mod:`.admm`).

ADMM solves ``min sum_i g_i / N`` over the local sets ``C_i`` of ``x_i = (S_i, g_i)`` (the local
LMI, and the clique matrix ``T_i <= 0``) subject to ``x = z`` with ``z`` in the subspace ``Z`` of
splits summing to zero and equal levels. For any multiplier ``y`` in the orthogonal complement of
``Z`` (one value per shared entry, the same in every clique holding it; level multipliers summing to
zero) weak duality gives

    g*  >=  d(y) = sum_i  min_{x_i in C_i}  g_i / N + <y_i, x_i>,

and ADMM's scaled dual ``u`` is such a multiplier after every coupling step (``y = rho W u`` with the
Frobenius weights ``W``). So ``N`` small SDPs, one per agent and in parallel, bound the optimal
``gamma^2`` of the agents' decomposition from below; with the certified level of the current
splits (:func:`~.admm_certify.certify_localized`) above, the two bracket the optimum and ADMM can
stop on the certified gap rather than on residuals alone. A local minimum that is unbounded (a
multiplier of the wrong sign, common in early iterations) gives ``-inf``: no bound yet.

The bound is as exact as the local solves (an interior-point solver's optimum, ~1e-8 relative): it
decides when to stop, while what is reported stays the verified certificate.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import InfeasibleError
from drake_coop.iqc.compositional.admm_certify import clique_of
from drake_coop.iqc.compositional.local import add_local_lmi
from drake_coop.lmi import LmiProblem

__all__ = ["local_dual", "dual_bound"]


def local_dual(item) -> dict:
    """``min c_g g + c_S . S`` over agent's local set (module level, for workers); ``item`` =
    ``(agent, c_S, c_g, options)``. Returns ``{"index", "value"}`` (``-inf`` when unbounded or
    not solved)."""
    agent, cS, cg, options = item
    idx = agent.lmi.index
    if not (cg >= 0.0):   # the level can always grow: a negative weight on it is unbounded below
        return {"index": idx, "value": -math.inf}
    prob = LmiProblem(f"admm dual bound, agent {idx}")
    Q = prob.symmetric(agent.lmi.n_supply, "Q")
    g = prob.scalar("g")
    add_local_lmi(prob, agent.lmi, Q, g, margin=0.0, tag="")
    T, S = clique_of(prob, agent, Q, "S")
    prob.add_lmi(T, "<=", name="clique")
    obj = g * float(cg)
    if S is not None:
        obj = obj + S @ np.asarray(cS, float).reshape(-1, 1)
    prob.minimize(obj)
    try:
        res = prob.solve(options)
    except InfeasibleError:
        return {"index": idx, "value": -math.inf}
    if not res.feasible:
        return {"index": idx, "value": -math.inf}
    S_v = np.ravel(res.values["S"]) if S is not None else np.zeros(0)
    value = float(cg) * float(res.values["g"]) + float(np.dot(np.asarray(cS, float), S_v))
    return {"index": idx, "value": value if math.isfinite(value) else -math.inf}


def dual_bound(agents, uS, ug, rho, rho_g, ex, options) -> float:
    """``d(y)`` of the module docstring at ADMM's scaled dual ``(uS, ug)`` and penalties; ``-inf``
    when some agent's minimum is unbounded. ``uS`` must already agree across the cliques holding an
    entry and ``ug`` sum to zero (true after every coupling step)."""
    N = len(agents)
    items = [(a, rho * a.weights * np.asarray(uS[c], float), 1.0 / N + rho_g * float(ug[c]), options)
             for c, a in enumerate(agents)]
    outs = ex.map(local_dual, items)
    return float(sum(o["value"] for o in outs))
