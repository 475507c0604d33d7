"""``method="admm"``: the compositional certificate by ADMM over per-agent SDPs.

With the per-agent decomposition of the coupling LMI (:mod:`.coupling`, ``"agents"``) agent ``i``
holds the clique matrix ``T_i = Q_i + S_i <= 0`` of its own supply matrix plus *split* variables
``S_i`` on the entries its clique shares with others, and the cliques compose when the splits of
every shared entry sum to zero: ``sum_i E_i' S_i E_i = 0`` (then ``sum_i E_i' T_i E_i = F(Q)``).
The performance level is a local copy ``g_i`` with ``g_i = g``. So everything is local but two
linear constraints, and ADMM (Boyd et al. 2011, the *exchange* form for the splits and the
*consensus* form for ``g``) alternates

1. per agent, in parallel (an executor of :mod:`drake_coop.parallel`): the local SDP
   ``min g_i / N + rho/2 |S_i - S_i^k + mean(S)^k + U^k|^2 + rho/2 (g_i - g^k + u_i^k)^2`` over
   ``(X_i, lambda_i, Q_i, S_i, g_i)`` subject to the local LMI and ``T_i <= 0``;
2. the coupling step, closed form: the mean of every shared entry over its cliques and of the
   ``g_i``;
3. the dual updates; stopping when the primal residual (how far the splits are from summing to
   zero, and the ``g_i`` from their mean) and the dual residual (the change of the means, times
   rho) are below ``eps_abs sqrt(dim) + eps_rel * scale`` (rho adapted by residual balancing).

An ADMM iterate is not a certificate. At the end the supply rates are fixed and made to compose:
one small SDP over the splits and a shift ``delta >= 0`` (``Q_i - delta I + S_i <= -mu I``,
splits summing to zero, ``delta`` minimized), then ``Q_i <- Q_i - delta I``; every agent then
finds its least level with its supply rate fixed (in parallel), ``gamma`` is the largest, backed
off, and the whole certificate is re-verified (:class:`~.certificate.CompositionalCertificate`).
What is reported is therefore certified whenever ADMM stopped, at a level at most slightly
above what it converged to.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from drake_coop.errors import DimensionError, InfeasibleError
from drake_coop.iqc.compositional.admm_certify import (CLIQUE_MARGIN, LOCAL_MARGIN, certify_localized, clique_of,
                                                       repair)
from drake_coop.iqc.compositional.fixed import certify_fixed, certify_scaled, clique_matrices
from drake_coop.iqc.compositional.local import LocalLmi, add_local_lmi
from drake_coop.lmi import LmiProblem, SolveOptions, bmat
from drake_coop.parallel import as_executor

__all__ = ["AdmmOptions", "admm_certificate", "local_step"]

@dataclass(frozen=True)
class AdmmOptions:
    """ADMM settings.

    Attributes
    ----------
    rho : float
        Initial penalty of the split consensus (> 0).
    rho_gamma : float or None
        Initial penalty of the consensus on gamma^2; None: ``1 / N`` (the local objective is
        ``g_i / N``, so each iteration then moves the common level by about one unit).
    max_iter : int
        Iteration limit (>= 1).
    eps_abs, eps_rel : float
        Stopping tolerances on the primal and dual residuals (> 0).
    relaxation : float
        Over-relaxation ``alpha`` in (0, 2) (1: none; on the scale study's teams 1.6 converged slower).
    adaptive : bool
        Residual balancing: rho doubled / halved when one residual is ``mu_balance`` times the other,
        checked every ``adapt_every`` iterations up to iteration ``adapt_until`` (None: half of
        ``max_iter``); after that rho stays fixed, so that ADMM's convergence guarantee holds. (Balanced
        at every iteration, rho oscillated and the residuals of a 3-agent path stalled at 1e-2 - 1e-1
        over 600 iterations, the last iterate not certifiable; with rho fixed they decrease steadily.)
    mu_balance : float
    adapt_every : int
    adapt_until : int or None
    """

    rho: float = 1.0
    rho_gamma: float | None = None
    max_iter: int = 400
    relaxation: float = 1.0
    eps_abs: float = 1e-5
    eps_rel: float = 1e-4
    adaptive: bool = True
    mu_balance: float = 10.0
    adapt_every: int = 20
    adapt_until: int | None = None

    def __post_init__(self):
        for name in ("rho", "eps_abs", "eps_rel", "mu_balance"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise DimensionError(f"AdmmOptions: {name} must be finite and > 0, got {v!r}")
        if self.rho_gamma is not None and not (isinstance(self.rho_gamma, (int, float))
                                               and math.isfinite(self.rho_gamma) and self.rho_gamma > 0):
            raise DimensionError(f"AdmmOptions: rho_gamma must be None or finite and > 0, got {self.rho_gamma!r}")
        if not (isinstance(self.relaxation, (int, float)) and 0 < self.relaxation < 2):
            raise DimensionError(f"AdmmOptions: relaxation must be in (0, 2), got {self.relaxation!r}")
        if not (isinstance(self.adapt_every, int) and self.adapt_every >= 1):
            raise DimensionError(f"AdmmOptions: adapt_every must be an integer >= 1, got {self.adapt_every!r}")
        if self.adapt_until is not None and not (isinstance(self.adapt_until, int) and self.adapt_until >= 0):
            raise DimensionError(f"AdmmOptions: adapt_until must be None or an integer >= 0, got {self.adapt_until!r}")
        if not (isinstance(self.max_iter, int) and 1 <= self.max_iter <= 100000):
            raise DimensionError(f"AdmmOptions: max_iter must be an integer in [1, 100000], got {self.max_iter!r}")


@dataclass(frozen=True)
class _Agent:
    """What a worker needs for agent ``lmi.index``: its LMI, its clique's order and shared entries."""

    lmi: LocalLmi
    perm: np.ndarray          # clique (sorted) position -> supply position
    shared: np.ndarray        # (k, 2) clique positions (u <= v) of its shared entries
    weights: np.ndarray       # 1 on the diagonal, 2 off it (Frobenius weights)


#: a worker's local problems, kept between iterations: (run token, agent, rho, rho_gamma) -> problem
_PROBLEMS: dict = {}
_PROBLEMS_MAX = 4096


def _local_problem(agent: _Agent, rho: float, rho_g: float, N: int):
    """Agent's local ADMM problem with placeholder targets; returns ``(prob, epigraph constraint,
    weights)``. The targets enter only the epigraph's constant part, which :func:`local_step`
    rewrites each iteration."""
    lmi = agent.lmi
    prob = LmiProblem(f"admm agent {lmi.index}")
    Q = prob.symmetric(lmi.n_supply, "Q")
    g = prob.scalar("g")
    add_local_lmi(prob, lmi, Q, g, margin=LOCAL_MARGIN, tag="")
    T, S = clique_of(prob, agent, Q, "S")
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
    prob.minimize(g * (1.0 / N) + t)
    return prob, epi, np.concatenate([w, [math.sqrt(0.5 * rho_g)]]), S is not None


def local_step(item) -> dict:
    """One agent's ADMM step (module level, for process and dask workers); ``item`` =
    ``(agent, target_S, target_g, (rho, rho_gamma), n_agents, options, token)``. The local problem
    is built once per worker and penalty, and only its targets change between iterations."""
    agent, tS, tg, (rho, rho_g), N, options, token = item
    lmi = agent.lmi
    key = (token, lmi.index, rho, rho_g)
    if key not in _PROBLEMS:
        if len(_PROBLEMS) >= _PROBLEMS_MAX:
            _PROBLEMS.clear()
        _PROBLEMS[key] = _local_problem(agent, rho, rho_g, N)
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
        return {"ok": False, "status": f"infeasible ({exc})", "index": lmi.index}
    if not res.feasible:
        return {"ok": False, "status": res.status.value, "index": lmi.index}
    out = {"ok": True, "index": lmi.index, "Q": 0.5 * (res.values["Q"] + res.values["Q"].T), "g": float(res.values["g"]),
           "S": np.ravel(res.values["S"]) if has_S else np.zeros(0), "solve_s": res.solve_s,
           "build_s": res.build_s}
    return out


def _agents(datas, st) -> list:
    held = {}
    for e, hs in enumerate(st.shared):
        for (c, u, v) in hs:
            held.setdefault(c, []).append((u, v, e))
    agents = []
    for c, (d, supp) in enumerate(zip(datas, st.supports)):
        cl = st.cliques[c]
        pos = {int(p): a for a, p in enumerate(supp.tolist())}
        perm = np.array([pos[int(p)] for p in cl.tolist()])
        sh = held.get(c, [])
        shared = np.array([(u, v) for u, v, _ in sh], dtype=int).reshape(-1, 2)
        weights = np.array([1.0 if u == v else 2.0 for u, v, _ in sh])
        agents.append(_Agent(d.lmi, perm, shared, weights))
    return agents, held


def admm_certificate(datas, st, nominal, *, datas_at=None, executor=None, options: AdmmOptions = AdmmOptions(),
                     solve_options: SolveOptions | None = None, backoff: float = 1e-6, rel_tol: float = 1e-3,
                     stats: dict | None = None):
    """Run ADMM, then certify its supply rates (module docstring). Returns ``(certificate or None,
    info)``; ``info`` has the iterations, residual history, convergence and notes."""
    if st.decomposition != "agents":
        raise DimensionError("compositional ADMM needs the per-agent decomposition")
    if solve_options is None:   # one thread per local SDP: the same numbers on every executor
        solve_options = SolveOptions(backend="clarabel", fallback=False, threads=1)
    stats = {} if stats is None else stats
    N = len(datas)
    agents, held = _agents(datas, st)
    # ADMM in the form x_i = z_i: x_i = (S_i, g_i) local, z in {splits summing to zero} x {equal levels}
    n_sh = len(st.shared)
    entry_of = [np.array([e for _, _, e in held.get(c, [])], dtype=int) for c in range(N)]
    counts = np.array([len(hs) for hs in st.shared], dtype=float)
    zS = [np.zeros(len(a.shared)) for a in agents]
    uS = [np.zeros(len(a.shared)) for a in agents]
    zg, ug = 1.0, np.zeros(N)
    S_cur = [np.zeros(len(a.shared)) for a in agents]
    g_cur = np.ones(N)
    rho = float(options.rho)
    rho_g = float(options.rho_gamma) if options.rho_gamma is not None else 1.0 / N
    alpha = float(options.relaxation)
    token = f"{time.time_ns()}-{id(st)}"
    history, converged, it = [], False, 0
    ex, owned = as_executor(executor)
    solve_s = build_s = 0.0
    Qs = [None] * N
    mean = np.zeros(n_sh)
    try:
        for it in range(1, options.max_iter + 1):
            items = [(a, zS[c] - uS[c], zg - ug[c], (rho, rho_g), N, solve_options, token)
                     for c, a in enumerate(agents)]
            outs = ex.map(local_step, items)
            bad = [o["index"] for o in outs if not o["ok"]]
            if bad:
                raise InfeasibleError(f"compositional ADMM: the local problems of agents {bad[:10]} have no solution; "
                                      "an agent cannot be certified for any supply rate")
            for c, o in enumerate(outs):
                S_cur[c], g_cur[c], Qs[c] = o["S"], o["g"], o["Q"]
                solve_s += o["solve_s"]
                build_s += o["build_s"]
            # over-relaxation, then the z-update: splits projected to sum to zero (minus their mean over
            # the cliques holding each entry), levels averaged
            xS = [alpha * S_cur[c] + (1 - alpha) * zS[c] for c in range(N)]
            xg = alpha * g_cur + (1 - alpha) * zg
            tot = np.zeros(n_sh)
            for c in range(N):
                np.add.at(tot, entry_of[c], xS[c] + uS[c])
            mean = tot / np.maximum(counts, 1)
            zS_new = [xS[c] + uS[c] - mean[entry_of[c]] for c in range(N)]
            zg_new = float(np.mean(xg + ug))
            for c in range(N):
                uS[c] = uS[c] + xS[c] - zS_new[c]
            ug = ug + xg - zg_new
            r_S = math.sqrt(sum(float(np.sum((S_cur[c] - zS_new[c]) ** 2)) for c in range(N)))
            s_S = rho * math.sqrt(sum(float(np.sum((zS_new[c] - zS[c]) ** 2)) for c in range(N)))
            r_g = float(np.linalg.norm(g_cur - zg_new))
            s_g = rho_g * math.sqrt(N) * abs(zg_new - zg)
            zS, zg = zS_new, zg_new
            dim_S, dim_g = max(1, sum(x.size for x in zS)), N
            sc_x = max(math.sqrt(sum(float(np.sum(x ** 2)) for x in S_cur)),
                       math.sqrt(sum(float(np.sum(x ** 2)) for x in zS)), 1e-12)
            ok_S = r_S <= options.eps_abs * math.sqrt(dim_S) + options.eps_rel * sc_x and \
                s_S <= options.eps_abs * math.sqrt(dim_S) + options.eps_rel * rho * math.sqrt(
                    sum(float(np.sum(x ** 2)) for x in uS))
            ok_g = r_g <= options.eps_abs * math.sqrt(dim_g) + options.eps_rel * max(float(np.linalg.norm(g_cur)), 1e-12) \
                and s_g <= options.eps_abs * math.sqrt(dim_g) + options.eps_rel * rho_g * float(np.linalg.norm(ug))
            history.append({"iteration": it, "primal": math.hypot(r_S, r_g), "dual": math.hypot(s_S, s_g),
                            "primal_splits": r_S, "dual_splits": s_S, "primal_gamma": r_g, "dual_gamma": s_g,
                            "rho": rho, "rho_gamma": rho_g, "gamma2": zg})
            if ok_S and ok_g:
                converged = True
                break
            until = options.max_iter // 2 if options.adapt_until is None else options.adapt_until
            if options.adaptive and it % options.adapt_every == 0 and it <= until:
                if r_S > options.mu_balance * s_S:
                    rho *= 2.0
                    uS = [x / 2.0 for x in uS]
                elif s_S > options.mu_balance * r_S:
                    rho /= 2.0
                    uS = [x * 2.0 for x in uS]
                if r_g > options.mu_balance * s_g:
                    rho_g *= 2.0
                    ug = ug / 2.0
                elif s_g > options.mu_balance * r_g:
                    rho_g /= 2.0
                    ug = ug * 2.0
        t_cert = time.perf_counter()
        notes = [] if converged else [f"ADMM stopped at its iteration limit ({options.max_iter}) before its residuals "
                                      "met the tolerances; its last supply rates were certified"]
        delta = 0.0
        cert = None
        if datas_at is None:
            cert, note = certify_localized(datas, agents, zS, st, nominal, ex, solve_options, backoff)
            if cert is None:
                notes.append(note + "; falling back to the ADMM supply rates shifted to compose")
        if cert is None:
            delta, splits = repair(agents, Qs, st, solve_options)
            Qf = [Q - delta * np.eye(Q.shape[0]) for Q in Qs]
            Ts = clique_matrices(agents, Qf, splits)
        if cert is not None:
            pass
        elif datas_at is None:
            cert, note = certify_fixed(datas, Qf, Ts, st, nominal, ex, solve_options, backoff)
            if note:
                notes.append(note)
        else:
            cert = certify_scaled(datas_at, Qf, Ts, st, nominal, ex, solve_options, rel_tol)
            notes.append("scaled set: the supply rates come from the fixed-set ADMM iteration; each agent's least "
                         "scaled-set level was then searched with its rate fixed")
        stats["certify_s"] = time.perf_counter() - t_cert
    finally:
        if owned:
            ex.close()
    stats.update(build_s=build_s, solve_s=solve_s)
    info = {"iterations": it, "converged": converged, "rho_final": rho, "rho_gamma_final": rho_g, "history": history,
            "delta": delta,
            "notes": notes, "executor": ex.kind}
    return cert, info
