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

The level multipliers are used through their projection onto the simplex of weights
(:func:`level_weights`): any weights ``c_i >= 0`` with ``sum_i c_i = 1`` give
``sum_i c_i g_i = g`` under consensus, and the projection removes the rounding that leaves an agent
whose level is slack with a slightly negative, unbounded weight. An agent whose LMI has no level
term (no ``w1``; in the inverse form of :mod:`.admm`, no ``z1``) has a free level and gets weight 0.
In the inverse form ADMM minimizes ``-sum_i t_i / N`` over ``t = 1 / gamma^2`` and the bound on
``gamma^2`` is ``1 / (-d(y))``.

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

__all__ = ["local_dual", "dual_bound", "level_weights"]


def local_dual(item) -> dict:
    """``min c_g g + c_S . S`` over agent's local set (module level, for workers); ``item`` =
    ``(agent, c_S, c_g, options)``. Returns ``{"index", "value"}`` (``-inf`` when unbounded or
    not solved)."""
    agent, cS, cg, options = item[:4]
    inverse = bool(item[4]) if len(item) > 4 else False
    idx = agent.lmi.index
    # the level can always grow (the inverse level always fall): a weight of the wrong sign is unbounded
    if not (cg <= 0.0 if inverse else cg >= 0.0):
        return {"index": idx, "value": -math.inf}
    prob = LmiProblem(f"admm dual bound, agent {idx}")
    Q = prob.symmetric(agent.lmi.n_supply, "Q")
    g = prob.scalar("g")
    if inverse:
        add_local_lmi(prob, agent.lmi, Q, 1.0, margin=0.0, tag="", z1=g)
    else:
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


def level_weights(p) -> np.ndarray:
    """The Euclidean projection of ``p`` onto the simplex ``{p >= 0, sum p = 1}`` (sort-based).

    Weak duality holds for any level weights ``c_i`` with ``sum_i c_i g_i = g`` whenever all
    ``g_i = g``, i.e. on that simplex (``g_i`` can always grow, so a negative weight is unbounded
    below); ADMM's ``1/N + rho_g u_i`` sum to one, and their projection only removes the rounding
    that would make an agent with a slack level (weight ~0) unbounded.

    >>> level_weights(np.array([0.5, 0.5 + 1e-12, -1e-12])).round(9).tolist()
    [0.5, 0.5, 0.0]
    """
    p = np.asarray(p, float)
    u = np.sort(p)[::-1]
    css = np.cumsum(u) - 1.0
    k = np.arange(1, p.size + 1)
    r = k[u - css / k > 0][-1]
    return np.maximum(p - css[r - 1] / r, 0.0)


def dual_bound(agents, uS, ug, rho, rho_g, ex, options, *, inverse: bool = False) -> float:
    """A lower bound on gamma^2: ``d(y)`` of the module docstring at ADMM's scaled dual ``(uS, ug)``
    and penalties; ``-inf`` when some agent's minimum is unbounded. ``uS`` must already agree across
    the cliques holding an entry and ``ug`` sum to zero (true after every coupling step).
    ``inverse``: ADMM minimized ``-sum_i t_i / N`` over inverse levels ``t = 1 / gamma^2``, so
    ``d(y) <= -t*`` and the bound is ``1 / (-d(y))`` (``inf`` where ``-d(y) <= 0``: no level)."""
    N = len(agents)
    sign = -1.0 if inverse else 1.0
    # an agent without the level's term in its LMI (no w1; in the inverse form no z1) has a free level:
    # any weight on it is unbounded, so the weights live on the others' simplex
    held = np.array([bool(np.any(a.lmi.Z1 if inverse else a.lmi.Ew)) for a in agents])
    if not held.any():
        return -math.inf
    weights = np.zeros(N)
    weights[held] = level_weights((1.0 / N + sign * rho_g * np.asarray(ug, float))[held])
    items = [(a, rho * a.weights * np.asarray(uS[c], float), sign * float(weights[c]), options, inverse)
             for c, a in enumerate(agents)]
    outs = ex.map(local_dual, items)
    d = float(sum(o["value"] for o in outs))
    if not inverse or d == -math.inf:
        return d
    return 1.0 / -d if d < 0 else math.inf
