"""Certification with the supply rates fixed: every agent's least level, then the certificate.

Used to certify an ADMM iterate (:mod:`.admm`) and to evaluate the small-gain certificate of 2.3.2
(:mod:`.kappa`), whose supply rates are fixed by the graph.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import InfeasibleError
from drake_coop.iqc.compositional.certificate import CompositionalCertificate
from drake_coop.iqc.compositional.local import add_local_lmi, local_matrix, strict_margin, values_of
from drake_coop.lmi import LmiProblem, SolveStatus, feasibility_level_search

__all__ = ["certify_agent", "certify_agent_scaled", "solve_with_growing_margin", "certify_scaled", "certify_fixed", "clique_matrices", "LOCAL_MARGIN"]

#: strictness of the local LMIs (relative to each one's scale)
LOCAL_MARGIN = 1e-7


def certify_agent(item) -> dict:
    """One agent's least level with its supply rate fixed (module level, for workers); ``item`` =
    ``(lmi, Q, options)``, or ``(lmi, Q, options, True)`` for the supply ``g Q`` scaled by the level.
    The LMI is solved with a strictness margin that grows (x10, three times)
    until the solution is strictly negative by the certificate's own test at its level."""
    lmi, Q, options = item[:3]
    times_g = len(item) > 3 and bool(item[3])   # the supply is g Q (the mixed level of 2.3.2)
    Q = np.asarray(Q, float)
    Qg = (lambda g: g * Q) if times_g else (lambda g: Q)

    def build(boost):
        prob = LmiProblem(f"certify agent {lmi.index}")
        g = prob.scalar("g")
        add_local_lmi(prob, lmi, g * Q if times_g else Q, g, margin=boost * LOCAL_MARGIN, tag="")
        prob.minimize(g)
        return prob

    def accept(res):
        X, lam = values_of(res, "", lmi)
        g2 = max(float(res.values["g"]), 0.0)
        if strict_margin(local_matrix(lmi, X, lam, Qg(g2), g2)) > 0:
            return {"ok": True, "index": lmi.index, "g": g2, "X": X, "lambdas": lam, "solve_s": res.solve_s}
        return None

    return solve_with_growing_margin(build, accept, options, lmi.index)


def solve_with_growing_margin(build, accept, options, index) -> dict:
    """Solve ``build(boost)`` (an LmiProblem whose strictness margins are ``boost`` times the
    nominal ones) for boost 1, 10, 100, 1000 until ``accept(result)`` returns a record (the solution
    is strictly feasible by the certificate's own test); ``{"ok": False, "index", "status"}`` when
    the problem is infeasible, the solver fails, or no boost gives a strictly feasible solution."""
    for boost in (1.0, 10.0, 100.0, 1000.0):
        try:
            res = build(boost).solve(options)
        except InfeasibleError as exc:   # a proof of infeasibility, or a solver failure (which says less)
            kind = "infeasible" if exc.status is SolveStatus.INFEASIBLE else "failed"
            return {"ok": False, "index": index, "status": f"{kind} ({exc})"}
        if not res.feasible:
            return {"ok": False, "index": index, "status": res.status.value}
        out = accept(res)
        if out is not None:
            return out
    return {"ok": False, "index": index, "status": "not strictly feasible"}


def clique_matrices(agents, Qs, splits) -> list:
    """``T_i = Q_i`` (in its clique's sorted order) plus its split values on the shared entries."""
    Ts = []
    for a, Q, S in zip(agents, Qs, splits):
        T = np.asarray(Q, float)[np.ix_(a.perm, a.perm)].copy()
        for (u, v), x in zip(a.shared.tolist(), S):
            T[u, v] += x
            if u != v:
                T[v, u] += x
        Ts.append(T)
    return Ts


def certify_fixed(datas, Qs, Ts, st, nominal, executor, options, backoff: float = 1e-6):
    """Fixed set: every agent's least ``gamma_i^2`` with its ``Q_i`` (in parallel), ``gamma`` the
    largest, backed off, and the certificate verified. Returns ``(certificate or None, note)``."""
    outs = executor.map(certify_agent, [(d.lmi, Q, options) for d, Q in zip(datas, Qs)])
    bad = [o["index"] for o in outs if not o["ok"]]
    if bad:
        return None, f"agents {bad[:10]} cannot be certified with these supply rates"
    g2 = max(o["g"] for o in outs)
    cert, b = None, backoff
    for _ in range(6):
        gamma = math.sqrt(g2) * (1 + b) if g2 > 0 else b
        cert = CompositionalCertificate(datas, [o["X"] for o in outs], [o["lambdas"] for o in outs], list(Qs), Ts, st,
                                        gamma, gamma**2, nominal)
        if cert.verify():
            return cert, ""
        b *= 10
    return cert, f"the certificate does not verify: {cert.failures}"


def certify_scaled(datas_at, Qf, Ts, st, nominal, ex, options, rel_tol):
    """The scaled-set level with the supply rates fixed: the least common level at which every
    agent's local LMI (at unit level, filters reading v / gamma) is feasible. Each probed level is a
    feasibility problem per agent with strictness margins (in parallel), searched by
    :func:`~drake_coop.lmi.feasibility_level_search`. (Maximizing each agent's margin t instead and
    searching on the least t stopped high: on four F-16 agents of Table 2.4 on a path it
    certified the kappa supply rates at 2.91, where feasibility probes certify 1.22.)"""

    def probe(gamma):
        datas = datas_at(gamma)
        outs = ex.map(certify_agent_scaled, [(d.lmi, Q, options) for d, Q in zip(datas, Qf)])
        if any(o["status"].startswith("infeasible") for o in outs if not o["ok"]):
            return -1.0, None
        if not all(o["ok"] for o in outs):
            return math.nan, None
        cert = CompositionalCertificate(datas, [o["X"] for o in outs], [o["lambdas"] for o in outs], Qf, Ts, st,
                                        gamma, 1.0, nominal)
        return (1.0, cert) if cert.verify() else (math.nan, None)

    try:
        return feasibility_level_search(probe, 1.0, rel_tol)
    except InfeasibleError:
        return None


def certify_agent_scaled(item) -> dict:
    """One agent's local LMI at unit level with its supply rate fixed (module level, for workers):
    feasible with the growing strictness margins of :func:`solve_with_growing_margin`."""
    lmi, Q, options = item
    Q = np.asarray(Q, float)

    def build(boost):
        prob = LmiProblem(f"scaled agent {lmi.index}")
        add_local_lmi(prob, lmi, Q, 1.0, margin=boost * LOCAL_MARGIN, tag="")
        return prob

    def accept(res):
        X, lam = values_of(res, "", lmi)
        if strict_margin(local_matrix(lmi, X, lam, Q, 1.0)) > 0:
            return {"ok": True, "index": lmi.index, "X": X, "lambdas": lam, "status": "ok"}
        return None

    return solve_with_growing_margin(build, accept, options, lmi.index)
