"""``method="central"``: the compositional certificate as one sparse SDP.

Variables: every agent's storage ``X_i``, multiplier weights ``lambda_i`` and supply matrix
``Q_i``, the split variables of the coupling decomposition and ``g2 = gamma^2``. Constraints:
the local LMIs (:mod:`~drake_coop.iqc.compositional.local`) and ``T_c <= 0`` for every clique of
the coupling decomposition (:mod:`~drake_coop.iqc.compositional.coupling`). Fixed set: minimize
``g2`` (the LMIs are linear in it). Scaled set: each probed level is a feasibility problem with
the strictness margins of the fixed set (a level counts as certified when the solution verifies);
a coarse bracket by halving or doubling from ``start``, then bisection inside it to ``rel_tol``.
(Maximizing one common margin ``t`` per level instead, as the lumped searches do, ends on
inaccurate points here: on four Table 2.4 F-16 agents on a path clarabel returned ``t = -0.003``
as optimal at levels where the supply rates of 2.3.2 alone give ``t = 0``, and the bound came out
2.4x above the kappa certificate and 12x above the lumped level. Regula falsi on that margin
needed 27 probes from 1.0 on the row-1 team and a solver failure inside the bracket stopped it
3 % high once.)
"""

from __future__ import annotations

import math
import time

import numpy as np

from drake_coop.errors import CertificateError, InfeasibleError
from drake_coop.iqc.compositional.certificate import CompositionalCertificate
from drake_coop.iqc.compositional.coupling import clique_expressions, clique_values
from drake_coop.iqc.compositional.fixed import certify_agent, certify_agent_scaled
from drake_coop.iqc.compositional.frequency import kyp_level
from drake_coop.iqc.compositional.local import add_local_lmi, values_of
from drake_coop.lmi import LmiProblem, SolveOptions, SolveStatus, feasibility_level_search

__all__ = ["central_fixed", "central_scaled", "repair_agents", "LOCAL_MARGIN", "COUPLING_MARGIN",
           "REPAIR_MAX_AGENTS"]

#: strictness of the local LMIs (relative to each one's constant term) and of the clique LMIs
LOCAL_MARGIN = 1e-7
COUPLING_MARGIN = 1e-7
#: at most this many agents are re-solved alone when only their local LMIs miss (:func:`repair_agents`)
REPAIR_MAX_AGENTS = 20


def _build(datas, st, g2, *, local_margin, coupling_margin, margin_var=False):
    prob = LmiProblem("compositional certificate")
    g = prob.scalar("gamma2") if g2 is None else float(g2)
    t = prob.scalar("t") if margin_var else None
    Qs = [prob.symmetric(d.n_supply, f"Q{d.index}") for d in datas]
    for d, Q in zip(datas, Qs):
        add_local_lmi(prob, d, Q, g, margin=local_margin, tag=str(d.index), t=t)
    for c, T in enumerate(clique_expressions(prob, st, Qs)):
        if margin_var:
            prob.add_lmi(T + t * np.eye(T.shape[0]), "<=", name=f"clique {c}")
        else:
            prob.add_lmi(T, "<=", margin=coupling_margin, name=f"clique {c}")
    if margin_var:
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    elif g2 is None:
        prob.minimize(g)
    return prob


def _certificate(res, datas, st, gamma, lmi_g2, nominal):
    Xs, lams, Qs = [], [], []
    for d in datas:
        X, lam = values_of(res, str(d.index), d)
        Xs.append(X)
        lams.append(lam)
        Q = res.values[f"Q{d.index}"]
        Qs.append(0.5 * (Q + Q.T))
    split = np.ravel(res.values["split"]) if "split" in res.values else np.zeros(0)
    Ts = clique_values(st, Qs, split)
    return CompositionalCertificate(datas, Xs, lams, Qs, Ts, st, gamma, lmi_g2, nominal)


def repair_agents(cert, options=None, max_agents: int = REPAIR_MAX_AGENTS):
    """A certificate that fails only because a few agents' local LMIs miss strictness (the central
    solution sits on their boundary; at N = 1000 on a random graph one agent of 1000 was off by
    4e-8): each of those agents alone, its supply rate fixed, is solved again for its storage and
    multipliers (fixed set: its least level, which may raise the common one; scaled set: feasible
    at unit level), and the whole certificate is verified again. Returns the verified certificate
    or None. Cheap beside a second central solve (one small SDP per agent)."""
    m = cert.local_margins()
    bad = [k for k, x in enumerate(m) if not x > 0]
    others = [f for f in cert.failures if not f.startswith("local LMI not strictly negative")]
    if not bad or len(bad) > max_agents or others:
        return None
    X, lams, g2 = list(cert.X), list(cert.lambdas), float(cert.lmi_g2)
    scaled = cert.lmi_g2 == 1.0 and cert.datas[0].gamma_scale is not None
    for k in bad:
        d = cert.datas[k]
        out = (certify_agent_scaled if scaled else certify_agent)((d.lmi, cert.Q[k], options))
        if not out["ok"]:
            return None
        X[k], lams[k] = out["X"], out["lambdas"]
        if not scaled:
            g2 = max(g2, float(out["g"]) * (1 + 1e-6) ** 2)
    gamma = cert.gamma if scaled else math.sqrt(g2)
    fixed = CompositionalCertificate(cert.datas, X, lams, cert.Q, cert.T, cert.structure, gamma, g2, cert.nominal)
    return fixed if fixed.verify() else None


def central_fixed(datas, st, nominal, *, options: SolveOptions | None = None, backoff: float = 1e-6,
                  stats: dict | None = None, local: str = "lmi"):
    """Least ``gamma`` of the fixed-set certificate; returns a verified CompositionalCertificate.
    ``local``: the local conditions as LMIs or in the frequency domain (``"kyp"``, :mod:`.frequency`).

    Raises
    ------
    InfeasibleError
        No certificate at any level (the SDP is infeasible).
    CertificateError
        The solver's point does not verify even after backing off.
    """
    t0 = time.perf_counter()
    if local == "kyp":
        answer, cert = kyp_level(datas, st, nominal, None, options, backoff=backoff, stats=stats)
        if cert is not None:
            return cert
        if answer < 0:
            raise InfeasibleError("compositional certificate: the frequency-domain grid SDP is infeasible",
                                  status=SolveStatus.INFEASIBLE)
        raise CertificateError("compositional certificate: the frequency-domain search found no verified storage")
    cert = None
    for boost in (1.0, 10.0, 100.0):   # strictness margins grown when the solution does not verify
        tb = time.perf_counter()
        prob = _build(datas, st, None, local_margin=boost * LOCAL_MARGIN, coupling_margin=boost * COUPLING_MARGIN)
        build = time.perf_counter() - tb
        res = prob.solve(options)
        if stats is not None:
            stats["build_s"] = stats.get("build_s", 0.0) + build + res.build_s
            stats["solve_s"] = stats.get("solve_s", 0.0) + res.solve_s
            stats.update(backend=res.backend, solver_iterations=stats.get("solver_iterations", 0) + res.iterations,
                         variables=prob.num_vars, lmis=len(prob.lmis))
        if not res.feasible:
            raise InfeasibleError(f"compositional certificate: the central SDP is {res.status.value} "
                                  f"({res.solver_status})", status=res.status)
        g2 = max(float(res.values["gamma2"]), 0.0)
        b = backoff
        for _ in range(3):
            gamma = math.sqrt(g2) * (1 + b) if g2 > 0 else b
            cert = _certificate(res, datas, st, gamma, gamma**2, nominal)
            if cert.verify():
                return cert
            b *= 10
        fixed = repair_agents(cert, options)   # a few agents off their strictness: those alone again
        if fixed is not None:
            if stats is not None:
                stats["repaired_agents"] = stats.get("repaired_agents", 0) + int(np.sum(cert.local_margins() <= 0))
            return fixed
    raise CertificateError(f"compositional certificate: the central solution does not verify at gamma = "
                           f"{cert.gamma:.6g} (time {time.perf_counter() - t0:.1f} s): {cert.failures}")


def central_scaled(datas_at, st, nominal, *, options: SolveOptions | None = None, start: float = 1.0,
                   rel_tol: float = 1e-3, gamma_max: float = 1e6, stats: dict | None = None, history=None,
                   local: str = "lmi"):
    """Least ``gamma`` of the scaled-set certificate (2.20); ``datas_at(gamma)`` gives the agents'
    LocalData at that level. ``local``: the local conditions as LMIs (``"lmi"``) or in the
    frequency domain (``"kyp"``, :mod:`.frequency`; the grids found at one level start the next).
    Returns a verified CompositionalCertificate (``lmi_g2 = 1``)."""
    stats = {} if stats is None else stats
    stats.setdefault("build_s", 0.0)
    stats.setdefault("solve_s", 0.0)
    history = [] if history is None else history
    grids = [None] * len(st.supports)

    def probe(gamma):
        """``(answer, certificate)``: answer 1 (certified), -1 (the solver proves the level
        infeasible) or NaN (it failed: says nothing about the level)."""
        t0 = time.perf_counter()
        datas = datas_at(gamma)
        stats["build_s"] += time.perf_counter() - t0
        if local == "kyp":
            answer, cert = kyp_level(datas, st, nominal, 1.0, options, stats=stats, grids=grids)
            history.append((gamma, answer))
            return answer, cert
        for boost in (1.0, 10.0):   # strictness margins grown once when the solution does not verify
            t0 = time.perf_counter()
            prob = _build(datas, st, 1.0, local_margin=boost * LOCAL_MARGIN, coupling_margin=boost * COUPLING_MARGIN)
            stats["build_s"] += time.perf_counter() - t0
            try:
                res = prob.solve(options)
            except InfeasibleError as exc:
                if exc.result is not None:
                    stats["solve_s"] += exc.result.solve_s
                answer = -1.0 if exc.status is SolveStatus.INFEASIBLE else math.nan
                history.append((gamma, answer))
                return answer, None
            stats["build_s"] += res.build_s
            stats["solve_s"] += res.solve_s
            stats["backend"] = res.backend
            cert = _certificate(res, datas, st, gamma, 1.0, nominal)
            if cert.verify():
                history.append((gamma, 1.0))
                return 1.0, cert
            fixed = repair_agents(cert, options)
            if fixed is not None:
                history.append((gamma, 1.0))
                return 1.0, fixed
        history.append((gamma, math.nan))
        return math.nan, None

    # frequency domain: a failed grid SDP is a refusal (see kyp_level), no retry a hair above
    return feasibility_level_search(probe, start, rel_tol, gamma_max, retry_failures=local != "kyp")

