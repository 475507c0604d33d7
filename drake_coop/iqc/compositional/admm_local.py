"""The per-agent step of the compositional ADMM (:mod:`.admm`): an agent's local problem, built once
per worker and penalty, solved with new targets every iteration (module level, for process and dask
workers); and what a failed local solve means for the iteration."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import InfeasibleError
from drake_coop.iqc.compositional.admm_certify import CLIQUE_MARGIN, LOCAL_MARGIN, clique_of
from drake_coop.iqc.compositional.local import LocalLmi, add_local_lmi
from drake_coop.lmi import LmiProblem, SolveStatus, bmat

__all__ = ["LocalAgent", "local_step", "stale_failures", "MAX_FAILS"]


@dataclass(frozen=True)
class LocalAgent:
    """What a worker needs for agent ``lmi.index``: its LMI, its clique's order and shared entries."""

    lmi: LocalLmi
    perm: np.ndarray          # clique (sorted) position -> supply position
    shared: np.ndarray        # (k, 2) clique positions (u <= v) of its shared entries
    weights: np.ndarray       # 1 on the diagonal, 2 off it (Frobenius weights)


#: a worker's local problems, kept between iterations: (run token, agent, rho, rho_gamma, inverse) -> problem
_PROBLEMS: dict = {}
_PROBLEMS_MAX = 4096


def _local_problem(agent: LocalAgent, rho: float, rho_g: float, N: int, inverse: bool = False):
    """Agent's local ADMM problem with placeholder targets; returns ``(prob, epigraph constraint,
    weights)``. The targets enter only the epigraph's constant part, which :func:`local_step`
    rewrites each iteration. ``inverse``: the level variable is ``1 / gamma^2`` (maximized), the
    local LMI divided by the level (:func:`~.local.add_local_lmi`, ``z1``)."""
    lmi = agent.lmi
    prob = LmiProblem(f"admm agent {lmi.index}")
    Q = prob.symmetric(lmi.n_supply, "Q")
    g = prob.scalar("g")
    if inverse:
        add_local_lmi(prob, lmi, Q, 1.0, margin=LOCAL_MARGIN, tag="", z1=g)
    else:
        add_local_lmi(prob, lmi, Q, g, margin=LOCAL_MARGIN, tag="")
    T, S = clique_of(prob, agent, Q, "S")
    if inverse:   # the clique's margin over the level too (T <= -CLIQUE_MARGIN gamma^2 I, divided by it)
        prob.add_lmi(T + g * (CLIQUE_MARGIN * np.eye(T.shape[0])), "<=", name="clique")
    else:
        prob.add_lmi(T, "<=", margin=CLIQUE_MARGIN, name="clique")
    # proximal terms by an epigraph: [[t, r'], [r, I]] >= 0 <=> t >= |r|^2, r = W (x - target)
    t = prob.scalar("t")
    parts = []
    w = np.sqrt(0.5 * rho * agent.weights) if S is not None else np.zeros(0)
    if S is not None:
        parts.append((S @ np.diag(w)).T)
    parts.append(g * math.sqrt(0.5 * rho_g))
    r = bmat([[p] for p in parts])
    k = r.shape[0]
    epi = prob.add_lmi(bmat([[t, r.T], [r, np.eye(k)]]), ">=", name="proximal epigraph")
    prob.minimize(g * ((-1.0 if inverse else 1.0) / N) + t)
    return prob, epi, np.concatenate([w, [math.sqrt(0.5 * rho_g)]]), S is not None


def local_step(item) -> dict:
    """One agent's ADMM step (module level, for process and dask workers); ``item`` =
    ``(agent, target_S, target_g, (rho, rho_gamma), n_agents, options, token[, inverse])``. The
    local problem is built once per worker and penalty, and only its targets change between
    iterations."""
    agent, tS, tg, (rho, rho_g), N, options, token = item[:7]
    inverse = bool(item[7]) if len(item) > 7 else False
    lmi = agent.lmi
    key = (token, lmi.index, rho, rho_g, inverse)
    if key not in _PROBLEMS:
        if len(_PROBLEMS) >= _PROBLEMS_MAX:
            _PROBLEMS.clear()
        _PROBLEMS[key] = _local_problem(agent, rho, rho_g, N, inverse)
    prob, epi, w, has_S = _PROBLEMS[key]
    target = np.concatenate([np.asarray(tS, float), [float(tg)]])
    # the epigraph's normalized constant G0 = [[0, -(W target)'], [-(W target), I]] (no margin)
    c = -w * target
    G0 = epi.G.const
    G0[0, 1:] = c
    G0[1:, 0] = c
    try:
        res = prob.solve(options)
    except InfeasibleError as exc:
        # the solver converged but its point misses an LMI by more than feas_tol: an iterate need not
        # be feasible (it is never a certificate; the checks re-solve every agent), so it is used
        res = exc.result if exc.status is SolveStatus.UNVERIFIED and exc.result is not None else None
        if res is None:   # "failed": the solver gave up (numerical trouble), which proves nothing
            return {"ok": False, "status": f"{exc.status.value} ({exc})", "index": lmi.index,
                    "failed": exc.status is SolveStatus.FAILED}
    else:
        if not res.feasible:
            return {"ok": False, "status": res.status.value, "index": lmi.index}
    out = {"ok": True, "index": lmi.index, "Q": 0.5 * (res.values["Q"] + res.values["Q"].T), "g": float(res.values["g"]),
           "S": np.ravel(res.values["S"]) if has_S else np.zeros(0), "solve_s": res.solve_s,
           "build_s": res.build_s}
    return out


#: consecutive failed local solves of one agent (numerical trouble, not infeasibility) that end the run
MAX_FAILS = 3


def stale_failures(outs, last, fails) -> list:
    """The local steps' results, where a solve that failed numerically is replaced by the agent's last
    result (its iterate stays; an iterate is never a certificate). An infeasible local problem, a
    failure without a previous result or ``MAX_FAILS`` failures in a row raise InfeasibleError.
    ``last`` and ``fails`` (per agent) are updated in place."""
    bad = [(o["index"], o["status"]) for c, o in enumerate(outs) if not o["ok"]
           and not (o.get("failed") and last[c] is not None and fails[c] + 1 < MAX_FAILS)]
    if bad:
        raise InfeasibleError(f"compositional ADMM: the local problems of agents {bad[:10]} (agent, status) have no "
                              "solution (infeasible: the agent cannot be certified for any supply rate; failed: the "
                              f"solver gave up {MAX_FAILS} times in a row or at the first iteration)")
    for c, o in enumerate(outs):
        if o["ok"]:
            last[c], fails[c] = o, 0
        else:
            fails[c] += 1
            outs[c] = dict(last[c], solve_s=0.0, build_s=0.0)
    return outs
