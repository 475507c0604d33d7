"""The distributed rows of Table 2.4 as one batch (``schedule: batch``), and the entry of a distributed row.

Row by row (``schedule: rows``), a distributed row keeps the executor's workers busy only with its own
distinct agent problems (two or three) and then with its two certificate checks. As a batch, the agent
problems of every pending distributed row are solved in one map
(:func:`~drake_coop.synthesis.distributed_syntheses`: each distinct one once, the largest teams first),
and then the checks of all those rows in a second one
(:func:`~drake_coop.synthesis.implied_bounds_of`): on a cluster the table's agent problems all run at
once. The numbers are the same either way (every problem is solved on its own, deterministically); what
differs is the timing a row can report: its agents were solved among all the others', so the entry's
``time_s`` is its assembly alone and ``batch`` names the batch's own wall times.
"""

from __future__ import annotations

import dataclasses
import math
import time

__all__ = ["finite_or_inf", "distributed_entry", "run_distributed_batch"]


def finite_or_inf(x) -> float:
    """``x`` as a float, ``inf`` for None or a non-finite value (the table's "not certified")."""
    return float(x) if x is not None and math.isfinite(x) else math.inf


def distributed_entry(entry: dict, res, checks: dict, t_build_agents: float, check_s: float | None):
    """Fill a distributed row's ``entry`` from its synthesis ``res`` and its checks ``{K_nom, K_rob}``
    (:func:`~drake_coop.synthesis.implied_bounds`); returns ``(entry, res)``, ``res`` with K_rob
    replaced by K_nom where the assembled K_rob set certified above the K_nom set."""
    # best_of at the assembly: the per-agent choice keeps gamma_rob^i <= gamma_nom^i, but the common level
    # of the K_rob set can still end above that of the K_nom set; then K_nom is K_rob, and says so
    if checks["K_rob"].verified and checks["K_nom"].verified and checks["K_rob"].gamma > checks["K_nom"].gamma:
        checks["K_rob_assembled"], checks["K_rob"] = checks["K_rob"], checks["K_nom"]
        src = "K_nom (the assembled K_rob set certified above the K_nom set)"
        res = dataclasses.replace(res, gamma_rob=res.gamma_nom, agents=[dataclasses.replace(
            a, K_rob=a.K_nom, gamma_rob=a.gamma_nom, k_rob_source=src, analysis_rob=a.analysis_nom)
            for a in res.agents])
    fin = finite_or_inf
    entry.update(time_s=res.timing.total_s + t_build_agents, gamma_nom=fin(checks["K_nom"].gamma),
                 gamma_rob=fin(checks["K_rob"].gamma), x_size=res.x_size, kappa=res.kappa,
                 agents_max={"gamma_nom": fin(res.gamma_nom), "gamma_rob": fin(res.gamma_rob)},
                 build_s=res.timing.build_s + t_build_agents, synthesis_wall_s=res.timing.wall_s,
                 solved_agents=res.solved_agents, reused_agents=res.reused_agents, dedupe=res.dedupe,
                 executor=res.executor,
                 per_agent=[{"gamma_nom": fin(a.gamma_nom), "gamma_rob": fin(a.gamma_rob),
                             "gamma_rob_loop": fin(a.gamma_rob_loop), "k_rob_source": a.k_rob_source,
                             "wall_s": a.timing.wall_s, "n_iterations": len(a.history) + 1}
                            for a in res.agents],
                 certificate_check={k: c.as_dict() for k, c in checks.items()}, check_s=check_s,
                 meaning="the least common level, from max_i of the per-agent mixed-level certificates "
                         "(agents_max) up, at which their assembly certifies w1 -> z1 of the interconnected "
                         "closed loop (certificate_check.verified); max_i itself when none is found")
    entry["n_iterations"] = max(a["n_iterations"] for a in entry["per_agent"])
    entry["time_per_iteration_s"] = entry["time_s"] / entry["n_iterations"]
    return entry, res


def run_distributed_batch(rows: list, scenario, executor=None, solved=None) -> tuple[dict, dict]:
    """The distributed entries of ``rows`` as one batch (module docstring). ``rows``: per row
    ``(entry, t_build_agents, A, agents, uncertainty, loop)``, the entry holding the row's head
    (``row``, ``n_agents``, ...). Returns ``({row: (entry, raw result)}, batch)``, ``batch`` the wall
    times of the agents' map (``agents_s``) and of the checks' map (``checks_s``) and the number of agent
    problems solved (``agent_jobs``). ``solved``: agent results kept across calls
    (:func:`~drake_coop.synthesis.distributed_synthesis`)."""
    from drake_coop.synthesis import distributed_syntheses, implied_bounds_of

    solved = {} if solved is None else solved
    teams = [{"agents": agents, "adjacency": A, "uncertainty": unc, "loop": loop, "dedupe": scenario.dedupe}
             for _, _, A, agents, unc, loop in rows]
    before = len(solved)
    t0 = time.perf_counter()
    results = distributed_syntheses(teams, executor=executor, solved=solved)
    t1 = time.perf_counter()
    checks = implied_bounds_of(results, [r[2] for r in rows], executor=getattr(executor, "inner", executor),
                               lumped_checks=[r[0]["n_agents"] <= scenario.lumped_check_max_agents for r in rows])
    t2 = time.perf_counter()
    batch = {"rows": [r[0]["row"] for r in rows], "agents_s": t1 - t0, "checks_s": t2 - t1,
             "agent_jobs": len(solved) - before}
    out = {}
    for (entry, t_build, *_), res, chk in zip(rows, results, checks):
        entry["batch"] = True
        out[entry["row"]] = distributed_entry(entry, res, chk, t_build, None)
    return out, batch
