"""Certifying an ADMM iterate (:mod:`.admm`): the splits' localization, and the repair fallback."""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import InfeasibleError
from drake_coop.iqc.compositional.local import add_local_lmi
from drake_coop.lmi import AffineMatrix, LmiProblem

__all__ = ["local_final", "certify_localized", "repair", "LOCAL_MARGIN", "CLIQUE_MARGIN"]

#: strictness of the local LMIs and of the clique LMIs
LOCAL_MARGIN = 1e-7
CLIQUE_MARGIN = 1e-7


def split_matrix(prob, k, m, shared, name):
    """The symmetric clique matrix of ``k`` split variables on ``shared`` positions (and the
    variable), or a zero constant when there are none."""
    if k == 0:
        return prob.constant(np.zeros((m, m))), None
    S = prob.full(1, k, name)
    idx = prob.variables[name].indices
    rows, cols = [], []
    for r, (u, v) in enumerate(shared):
        rows.append(u * m + v)
        cols.append(idx[r])
        if u != v:
            rows.append(v * m + u)
            cols.append(idx[r])
    coef = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(m * m, prob.num_vars))
    return AffineMatrix(np.zeros((m, m)), coef, prob), S


def clique_of(prob, agent, Q, split_name):
    """``P Q P' + S``: agent's supply matrix in its clique's order plus its split variables."""
    m = agent.perm.size
    P = np.zeros((m, m))
    P[np.arange(m), agent.perm] = 1.0
    Smat, S = split_matrix(prob, len(agent.shared), m, agent.shared, split_name)
    return (P @ Q @ P.T) + Smat if not isinstance(Q, np.ndarray) else prob.constant(P @ Q @ P.T) + Smat, S


def local_final(item) -> dict:
    """An agent's least level with the splits fixed (module level, for workers): with
    ``sum_i E_i' S_i E_i = 0`` exactly, any supply matrices with ``Q_i + S_i <= 0`` compose, so each
    agent picks its own ``Q_i`` (and storage, weights) for the least ``g_i`` -- the localization
    of the coupling. ``item`` = ``(agent, S_i, options)``. The local LMI's strictness margin grows
    until the solution is strictly negative by the certificate's own test."""
    from drake_coop.iqc.compositional.fixed import solve_with_growing_margin
    from drake_coop.iqc.compositional.local import local_matrix, strict_margin, values_of

    agent, S_fixed, options = item[:3]
    inverse = bool(item[3]) if len(item) > 3 else False
    lmi = agent.lmi
    m = agent.perm.size
    Sm = np.zeros((m, m))
    for (u, v), x in zip(agent.shared.tolist(), np.asarray(S_fixed, float)):
        Sm[u, v] += x
        if u != v:
            Sm[v, u] += x
    P = np.zeros((m, m))
    P[np.arange(m), agent.perm] = 1.0

    def build(boost):
        prob = LmiProblem(f"admm final, agent {lmi.index}")
        Q = prob.symmetric(lmi.n_supply, "Q")
        g = prob.scalar("g")
        if inverse:   # the largest inverse level t with the split fixed, every constraint over the level
            add_local_lmi(prob, lmi, Q, 1.0, margin=boost * LOCAL_MARGIN, tag="", z1=g)
            prob.add_lmi(P @ Q @ P.T + Sm + g * (boost * CLIQUE_MARGIN * np.eye(m)), "<=", name="clique")
            prob.minimize(-1.0 * g)
        else:
            add_local_lmi(prob, lmi, Q, g, margin=boost * LOCAL_MARGIN, tag="")
            prob.add_lmi(P @ Q @ P.T + Sm, "<=", margin=boost * CLIQUE_MARGIN, name="clique")
            prob.minimize(g)
        return prob

    def accept(res):
        Qv = 0.5 * (res.values["Q"] + res.values["Q"].T)
        if inverse:   # checked in the gamma^2 form at the agent's own level 1 / t (the test is scale-free)
            t = float(res.values["g"])
            if not t > 0:
                return None
            X, lam = _raw_values(res, lmi)
            rec = {"t": t, "X_inv": X, "lambdas_inv": lam, "Q_inv": Qv, "T_inv": P @ Qv @ P.T + Sm}
            X, lam, Qv, g2 = X / t, np.maximum(lam / t, lmi.floors) if lam.size else lam, Qv / t, 1.0 / t
            T = rec["T_inv"] / t
        else:
            X, lam = values_of(res, "", lmi)
            g2 = max(float(res.values["g"]), 0.0)
            T, rec = P @ Qv @ P.T + Sm, {}
        if strict_margin(local_matrix(lmi, X, lam, Qv, g2)) > 0 and strict_margin(T) > 0:
            return {"ok": True, "index": lmi.index, "g": g2, "X": X, "lambdas": lam, "Q": Qv, "T": T, **rec}
        return None

    return solve_with_growing_margin(build, accept, options, lmi.index)


def _raw_values(res, lmi):
    """``(X, lambdas)`` of a solved local problem as they are (no floors applied)."""
    X = res.values["X"] if lmi.n_states else np.zeros((0, 0))
    lam = np.ravel(res.values["lambda"]) if lmi.forms else np.zeros(0)
    return 0.5 * (X + X.T), lam


def repair(agents, Qs, st, options):
    """The coupling repair SDP: splits summing to zero and the least shift delta (module docstring)."""
    prob = LmiProblem("coupling repair")
    delta = prob.scalar("delta")
    prob.add_linear(delta, ">=", 0.0, name="delta >= 0")
    split_names = []
    for a, Q in zip(agents, Qs):
        m = a.perm.size
        name = f"S{a.lmi.index}"
        T, S = clique_of(prob, a, np.asarray(Q, float), name)
        split_names.append(name if S is not None else None)
        prob.add_lmi(T - delta * np.eye(m), "<=", margin=CLIQUE_MARGIN, name=f"clique {a.lmi.index}")
    # splits of each shared entry sum to zero
    rows, cols = [], []
    pos = {}
    for c, (a, name) in enumerate(zip(agents, split_names)):
        if name is None:
            continue
        idx = prob.variables[name].indices
        for r in range(len(a.shared)):
            pos[(c, r)] = idx[r]
    # st.shared lists (clique, u, v) per entry; each agent's splits follow that order
    k_of = {}
    for c, a in enumerate(agents):
        for r, (u, v) in enumerate(a.shared.tolist()):
            k_of[(c, u, v)] = pos[(c, r)]
    for e, hs in enumerate(st.shared):
        for (c, u, v) in hs:
            rows.append(e)
            cols.append(k_of[(c, u, v)])
    if rows:
        E = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(st.shared), prob.num_vars))
        prob.add_linear(AffineMatrix(np.zeros((len(st.shared), 1)), E, prob), "==", 0.0, name="splits sum to zero")
    prob.minimize(delta)
    res = prob.solve(options)
    if not res.feasible:
        raise InfeasibleError(f"compositional ADMM: the coupling repair SDP is {res.status.value}")
    dlt = max(float(res.values["delta"]), 0.0)
    splits = [np.ravel(res.values[n]) if n is not None else np.zeros(0) for n in split_names]
    return dlt, splits


def certify_localized(datas, agents, zS, st, nominal, ex, options, backoff, *, inverse: bool = False):
    """The ADMM splits (the z iterate: they sum to zero exactly), then every agent's least level with
    them fixed (:func:`local_final`, in parallel); ``(certificate or None, note)``.

    ``inverse``: splits of the inverse-level form (:mod:`.admm`), certified in that form: every agent
    its largest ``t_i`` with them fixed; at the least, ``t*``, every agent's solution still holds (its
    constraints only loosen as t falls), and all are divided by ``t*`` -- the splits too, so they still
    sum to zero -- for the certificate at ``gamma^2 = 1 / t*``. The splits are never multiplied by a
    level before the local solves (near the limit, ~4800 times their rounding)."""
    from drake_coop.iqc.compositional.certificate import CompositionalCertificate

    outs = ex.map(local_final, [(a, S, options, inverse) for a, S in zip(agents, zS)])
    bad = [o["index"] for o in outs if not o["ok"]]
    if bad:
        return None, f"agents {bad[:10]} cannot be certified with the ADMM splits"
    if inverse:
        t = min(o["t"] for o in outs)
        outs = [dict(o, X=o["X_inv"] / t, Q=o["Q_inv"] / t, T=o["T_inv"] / t,
                     lambdas=np.maximum(o["lambdas_inv"] / t, a.lmi.floors) if o["lambdas_inv"].size else o["lambdas_inv"])
                for o, a in zip(outs, agents)]
    g2 = (1.0 / t) if inverse else max(o["g"] for o in outs)
    cert, b = None, backoff
    for _ in range(6):
        gamma = math.sqrt(g2) * (1 + b) if g2 > 0 else b
        cert = CompositionalCertificate(datas, [o["X"] for o in outs], [o["lambdas"] for o in outs],
                                        [o["Q"] for o in outs], [o["T"] for o in outs], st, gamma, gamma**2, nominal)
        if cert.verify():
            return cert, ""
        b *= 10
    return None, f"the localized certificate does not verify: {cert.failures}"
