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

The three steps are a fixed-point map of ``w = z - u`` (what the local steps read). On directed
paths that map drifts: every agent's clique shares entries only with its neighbours, a change of
the supply rates travels one agent per iteration, and plain ADMM ended 3e-3 - 6e-3 above the central
level after 400 iterations on paths of 4 - 6 agents of the scale study. Safeguarded Anderson
acceleration of that map (:mod:`.anderson`) and residual balancing every 10 iterations (factor 2)
take both within 1e-3 (6e-5 - 4e-4 on paths of 4 - 10 agents; the note of :class:`AdmmOptions`).
Near the robust-stability limit the level variable matters. In the ``gamma^2`` form the storage,
multipliers and supply rates grow with the level, and on dense strongly connected networks with edge
delays the iterate oscillated with rho (5 % and 20 % above central after 600 iterations on random
5- and 6-agent networks). ``AdmmOptions(level="inverse")`` divides every local LMI by the level: the
variable is ``t = 1 / gamma^2`` (maximized), the performance output's term is ``t Z1``, and the
splits are those of the supply rates over the level, all bounded as the level grows; the same
networks then end within 2e-4 of central (the note of :class:`AdmmOptions`). The multiplier floors
and strictness margins are divided by the level too (left absolute, they were ``gamma^2`` times the
certificate's, and the iterate settled 0.7 % above central at gamma^2 ~ 4800). Its splits are
certified in that form (:func:`~.admm_certify.certify_localized`, ``inverse``): multiplied by the
level first, their rounding grew past the margins and certified nothing there.

Small residuals do not make a good certificate where the level is steep in the splits: at the
default tolerances the splits once certified 3.4 against an iterate at 0.87. So when the residuals
meet their tolerances the current splits are certified and the tolerances are tightened tenfold
(down to 1e-4 times the given ones). ADMM stops on its residuals when they are met again and the
best certified level has improved by at most ``gap_tol`` since and is at most ``gap_tol`` above the
iterate's least level since the last check; or, once they have been met, when the best certified
level, so close to the iterate's, has moved by at most ``gap_tol`` over three checks. (Stopping at
the first meeting ended 2.3e-3 above central on a 3-agent network whose iterate was that much above
its optimum; near the limit the iterate's level oscillates by ~2e-3, and against its current value
instead of its least one the rule stopped 1e-3 above central on a 6-agent network.)

An ADMM iterate is not a certificate. Every ``check_every`` iterations the current splits and
their average over the iterations since the last check (both sum to zero exactly) are certified:
every agent finds its least level with its split fixed (in parallel), ``gamma`` is the largest,
backed off, and the whole certificate is re-verified (:class:`~.certificate.CompositionalCertificate`).
The best certificate is kept -- on the scale study's paths the iterate oscillates, and the last one
certified up to 3e-3 above an earlier one. The window's average dual gives a lower bound
(:mod:`.admm_bound`), and ADMM stops once the best certified level is within ``gap_tol`` of it.
At the end the last splits are certified too (if they fail: one small SDP over the splits and a
shift ``delta >= 0``, ``Q_i - delta I + S_i <= -mu I``, then ``Q_i <- Q_i - delta I``). What is
reported is therefore certified whenever ADMM stopped.
"""

from __future__ import annotations

import math
import time

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.iqc.compositional.admm_bound import dual_bound
from drake_coop.iqc.compositional.admm_certify import certify_localized, repair
from drake_coop.iqc.compositional.admm_local import LocalAgent, local_step, stale_failures
from drake_coop.iqc.compositional.admm_options import AdmmOptions
from drake_coop.iqc.compositional.anderson import Anderson
from drake_coop.iqc.compositional.fixed import certify_fixed, clique_matrices
from drake_coop.lmi import SolveOptions
from drake_coop.parallel import as_executor

__all__ = ["AdmmOptions", "admm_certificate", "local_step"]

#: the residual tolerances are tightened at most down to this factor (then met again at most every
#: ``check_every`` iterations)
_TIGHTEST = 1e-4


#: checks without progress of the best certified level that end a run whose residuals have met their tolerances
_STALL = 3


def _level(x: float, inverse: bool) -> float:
    """gamma^2 of a level variable (``1 / x`` in the inverse form; inf where that is not positive)."""
    return (1.0 / x if x > 0 else math.inf) if inverse else x


def _split(v, cut) -> list:
    return [v[cut[c]:cut[c + 1]] for c in range(len(cut) - 1)]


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
        agents.append(LocalAgent(d.lmi, perm, shared, weights))
    return agents, held


def admm_certificate(datas, st, nominal, *, executor=None, options: AdmmOptions = AdmmOptions(),
                     solve_options: SolveOptions | None = None, backoff: float = 1e-6, stats: dict | None = None):
    """Run ADMM, then certify its supply rates (module docstring). Returns ``(certificate or None,
    info)``; ``info`` has the iterations, residual history, convergence and notes. (The scaled set:
    :func:`~.admm_scaled.admm_scaled_certificate`.)"""
    if st.decomposition != "agents":
        raise DimensionError("compositional ADMM needs the per-agent decomposition")
    if solve_options is None:   # one thread per local SDP: the same numbers on every executor
        solve_options = SolveOptions(backend="clarabel", fallback=False, threads=1)
    stats = {} if stats is None else stats
    N = len(datas)
    agents, held = _agents(datas, st)
    # ADMM in the form x = z: x = (S, g) local (the splits of all agents as one flat vector), z in
    # {splits summing to zero} x {equal levels}; the z-update is the projection onto that subspace
    ent = np.concatenate([np.array([e for _, _, e in held.get(c, [])], dtype=int) for c in range(N)] + [[]]).astype(int)
    cut = np.cumsum([0] + [len(a.shared) for a in agents])
    n_sh = len(st.shared)
    counts = np.maximum(np.bincount(ent, minlength=n_sh), 1).astype(float)

    def project(v):   # onto the splits summing to zero over the cliques of each entry
        return v - (np.bincount(ent, weights=v, minlength=n_sh) / counts)[ent]

    # current (z, u), the previous ones and the extrapolated ones the local steps read
    zS, uS, zg, ug = np.zeros(cut[-1]), np.zeros(cut[-1]), 1.0, np.zeros(N)
    rho = float(options.rho)
    inverse = options.level == "inverse"
    rho_g = float(options.rho_gamma) if options.rho_gamma is not None else (10.0 if inverse else 1.0) / N
    prev = hat = (zS, uS, zg, ug)
    mom, c_prev = 1.0, math.inf
    w_S = np.concatenate([a.weights for a in agents] + [np.zeros(0)])

    def aa_scale():   # the iteration's norm: each coordinate weighted by its penalty
        return np.concatenate([np.sqrt(rho * w_S), np.full(N, math.sqrt(rho_g))])

    def split_w(w):   # w = z - u -> (z, u): z in the consensus subspace, u in its complement
        wS, wg = w[:cut[-1]], w[cut[-1]:]
        z_S, z_g = project(wS), float(np.mean(wg))
        return z_S, z_S - wS, z_g, z_g - wg

    aa = Anderson(options.anderson, scale=aa_scale()) if options.anderson and not options.accelerate else None
    alpha = float(options.relaxation)
    token = f"{time.time_ns()}-{id(st)}"
    history, converged, stop, it = [], False, "limit", 0
    ex, owned = as_executor(executor)
    solve_s = build_s = 0.0
    Qs = [None] * N
    last, fails = [None] * N, [0] * N   # per agent: its last solved local step, and failures since
    best, best_it, lower, notes = None, 0, -math.inf, []
    win = (0.0, 0.0, 0.0, 0)
    tight = 1.0   # the residual tolerances' factor, and the best level when they were last met (module docstring)
    confirmed, next_meet, stall, low = math.inf, 1, 0, math.inf

    def _certify(splits):   # -> (certificate or None, note); the inverse form's splits are certified in that form
        return certify_localized(datas, agents, _split(splits, cut), st, nominal, ex, solve_options, backoff,
                                 inverse=inverse)

    try:
        for it in range(1, options.max_iter + 1):
            hzS, huS, hzg, hug = hat
            items = [(a, (hzS - huS)[cut[c]:cut[c + 1]], hzg - hug[c], (rho, rho_g), N, solve_options, token,
                      inverse) for c, a in enumerate(agents)]
            outs = stale_failures(list(ex.map(local_step, items)), last, fails)
            S_cur = np.concatenate([o["S"] for o in outs] + [np.zeros(0)])
            g_cur = np.array([o["g"] for o in outs])
            for c, o in enumerate(outs):
                Qs[c] = o["Q"]
                solve_s += o["solve_s"]
                build_s += o["build_s"]
            # over-relaxation, the z-update (projection), the dual update
            xS = alpha * S_cur + (1 - alpha) * hzS
            xg = alpha * g_cur + (1 - alpha) * hzg
            zS_n = project(xS + huS)
            zg_n = float(np.mean(xg + hug))
            uS_n, ug_n = huS + xS - zS_n, hug + xg - zg_n
            r_S, s_S = float(np.linalg.norm(S_cur - zS_n)), rho * float(np.linalg.norm(zS_n - hzS))
            r_g, s_g = float(np.linalg.norm(g_cur - zg_n)), rho_g * math.sqrt(N) * abs(zg_n - hzg)
            rec = {"iteration": it, "primal": math.hypot(r_S, r_g), "dual": math.hypot(s_S, s_g),
                   "primal_splits": r_S, "dual_splits": s_S, "primal_gamma": r_g, "dual_gamma": s_g,
                   "rho": rho, "rho_gamma": rho_g, "gamma2": _level(zg_n, inverse), "momentum": mom}
            history.append(rec)
            prev, (zS, uS, zg, ug) = (zS, uS, zg, ug), (zS_n, uS_n, zg_n, ug_n)
            low = min(low, math.sqrt(max(_level(zg, inverse), 0.0)))   # the iterate's least level since the last check
            dim_S = max(1, zS.size)
            e_abs, e_rel = options.eps_abs * tight, options.eps_rel * tight
            tol_S = e_abs * math.sqrt(dim_S)
            ok_S = r_S <= tol_S + e_rel * max(float(np.linalg.norm(S_cur)), float(np.linalg.norm(zS)), 1e-12) \
                and s_S <= tol_S + e_rel * rho * float(np.linalg.norm(uS))
            tol_g = e_abs * math.sqrt(N)
            ok_g = r_g <= tol_g + e_rel * max(float(np.linalg.norm(g_cur)), 1e-12) \
                and s_g <= tol_g + e_rel * rho_g * float(np.linalg.norm(ug))
            if ok_S and ok_g and it >= next_meet:
                # small residuals need not mean a good certificate (near the robust-stability limit the
                # level is steep in the splits): stop only if these splits certify the iterate's level
                cert = _certify(zS)[0] if not inverse or zg > 0 else None
                if cert is not None and (best is None or cert.gamma < best.gamma):
                    best, best_it = cert, it
                steady = best is not None and best.gamma >= confirmed * (1 - options.gap_tol)
                if steady and best.gamma <= low * (1 + options.gap_tol):
                    converged, stop = True, "residuals"
                    break
                confirmed = math.inf if best is None else best.gamma
                stall = 0
                tight, next_meet = max(0.1 * tight, _TIGHTEST), it + (options.check_every if tight <= _TIGHTEST else 1)
                notes.append(f"iteration {it}: the residuals met their tolerances, the splits certified "
                             f"{'no level' if cert is None else f'{cert.gamma:.6g}'} (the iterate's level "
                             f"{math.sqrt(_level(zg, inverse)):.6g}); tolerances tightened 10x")
            # window sums since the last check: splits, and the (unscaled) duals y = rho u
            win = (win[0] + zS, win[1] + rho * uS, win[2] + rho_g * ug, win[3] + 1)
            if options.check_every and it % options.check_every == 0:
                # the certified level is convex in the splits and the dual bound concave in y, so the
                # window's averages do at least as well as its average iterate (they oscillate)
                zbar, ySbar, ygbar = win[0] / win[3], win[1] / win[3], win[2] / win[3]
                win = (0.0, 0.0, 0.0, 0)
                before = math.inf if best is None else best.gamma
                for cand in ((zS, zbar) if not inverse or zg > 0 else ()):
                    cert = _certify(cand)[0]
                    if cert is not None and (best is None or cert.gamma < best.gamma):
                        best, best_it = cert, it
                lower = max(lower, dual_bound(agents, _split(ySbar, cut), ygbar, 1.0, 1.0, ex, solve_options,
                                              inverse=inverse))
                rec.update(certified=None if best is None else best.gamma, lower=math.sqrt(lower) if lower > 0 else None)
                if best is not None and lower > 0 and best.gamma <= math.sqrt(lower) * (1 + options.gap_tol):
                    converged, stop = True, "gap"
                    break
                stall = stall + 1 if best is not None and best.gamma >= before * (1 - options.gap_tol) else 0
                if tight < 1 and stall >= _STALL and best.gamma <= low * (1 + options.gap_tol):
                    converged, stop = True, "residuals"
                    notes.append(f"iteration {it}: the residuals had met their tolerances, and the best certified "
                                 f"level, at the iterate's, moved by less than gap_tol over {_STALL} checks")
                    break
                low = math.inf
            # momentum with restart (Goldstein et al. 2014, Algorithm 8), on z and the dual
            c_k = rho * (float(np.sum((uS - huS) ** 2)) + float(np.sum((zS - hzS) ** 2))) + \
                rho_g * (float(np.sum((ug - hug) ** 2)) + N * (zg - hzg) ** 2)
            if options.accelerate and c_k < options.restart * c_prev:
                m_n = 0.5 * (1 + math.sqrt(1 + 4 * mom * mom))
                f = (mom - 1) / m_n
                hat = tuple(cur + f * (cur - old) for cur, old in zip((zS, uS, zg, ug), prev))
                mom, c_prev = m_n, c_k
            elif options.accelerate:
                hat, mom, c_prev = prev, 1.0, c_prev / options.restart
            elif aa is not None:
                hat = split_w(aa.step(np.concatenate([hzS - huS, hzg - hug]), np.concatenate([zS - uS, zg - ug])))
            else:
                hat = (zS, uS, zg, ug)
            until = options.max_iter if options.adapt_until is None else options.adapt_until
            if options.adaptive and it % options.adapt_every == 0 and it <= until:
                f_S = 2.0 if r_S > options.mu_balance * s_S else 0.5 if s_S > options.mu_balance * r_S else 1.0
                f_g = 2.0 if r_g > options.mu_balance * s_g else 0.5 if s_g > options.mu_balance * r_g else 1.0
                if f_S != 1.0 or f_g != 1.0:   # the scaled duals follow rho; the momentum starts anew
                    rho, rho_g = rho * f_S, rho_g * f_g
                    uS, ug = uS / f_S, ug / f_g
                    prev = hat = (zS, uS, zg, ug)
                    mom, c_prev = 1.0, math.inf
                    if aa is not None:
                        aa.reset(aa_scale())
        t_cert = time.perf_counter()
        if stop == "limit":
            notes.append(f"ADMM stopped at its iteration limit ({options.max_iter}) before its residuals or its "
                         "certified gap met the tolerances; its best supply rates were certified")
        delta = 0.0
        if best is not None and best_it == it and stop in ("gap", "residuals"):   # the last check certified these splits
            cert = best
        else:
            unit = 1.0 / zg if inverse and zg > 0 else 1.0   # the inverse form's supply rates are those over the level
            cert, note = _certify(zS)
            if best is not None and (cert is None or best.gamma < cert.gamma):
                cert = best
                notes.append(f"the splits of iteration {best_it} certified a lower level than the last ones")
            elif cert is None:
                notes.append(note + "; falling back to the ADMM supply rates shifted to compose")
        if cert is None:
            Qs = [Q * unit for Q in Qs]
            delta, splits = repair(agents, Qs, st, solve_options)
            Qf = [Q - delta * np.eye(Q.shape[0]) for Q in Qs]
            cert, note = certify_fixed(datas, Qf, clique_matrices(agents, Qf, splits), st, nominal, ex, solve_options,
                                       backoff)
            if note:
                notes.append(note)
        stats["certify_s"] = stats.get("certify_s", 0.0) + time.perf_counter() - t_cert
    finally:
        if owned:
            ex.close()
    stats.update(build_s=stats.get("build_s", 0.0) + build_s, solve_s=stats.get("solve_s", 0.0) + solve_s)
    info = {"iterations": it, "converged": converged, "rho_final": rho, "rho_gamma_final": rho_g, "history": history,
            "delta": delta, "stop": stop, "lower_bound": math.sqrt(lower) if lower > 0 else None,
            "anderson": None if aa is None else {"accepted": aa.accepted, "rejected": aa.rejected},
            "notes": notes, "executor": ex.kind}
    return cert, info
