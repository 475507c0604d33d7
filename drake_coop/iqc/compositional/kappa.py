"""The small-gain certificate of 2.3.2 on the compositional machinery: fixed supply rates.

In 2.3.2 each agent is certified at the level of the performance channel with its spatial
output magnified by ``kappa`` of (2.32) (2.33): ``|z1_i|^2 + gamma^2 kappa^2 |z_i|^2 <= gamma^2
(|w1_i|^2 + |w_i|^2)`` -- the mixed-level certificate of the Table 2.4 study, supply
``gamma^2 (|w_i|^2 - kappa^2 |z_i|^2)`` on the spatial channel. On the routed local models
(:func:`drake_coop.network.edges.local_models`) the received aggregate is
``w_i = sum_j a_ij zeta_ij``, so the supply matrix is ``gamma^2 Q_i`` with
``Q_i = blkdiag(a_i a_i' kron I, -kappa^2 I, 0)`` on ``[zeta_i; z_i; w1_i]``; the supplies compose
because ``sum_i |a_i' zeta_i|^2 = |(A kron I) z|^2 <= kappa^2 |z|^2``. Every agent finds its
least level (in parallel; linear in gamma^2), and the least common level from their largest up at
which every agent is certified with the common supply is ``gamma`` (:mod:`.fixed`); the
certificate is the same :class:`~.certificate.CompositionalCertificate`, its clique matrices
split as ``a_i a_i' - diag(a_ij r_i)`` (``r_i`` the row sum) on the in-neighbours and
``-kappa^2 + sum_i a_ij r_i`` on each agent's own output, both <= 0 when
``kappa^2 >= ||A' A||_inf``, which (2.32) guarantees. Edge uncertainty stays inside each receiver,
as the dissertation's received-signal uncertainty does.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.iqc.compositional.coupling import coupling_structure
from drake_coop.iqc.compositional.fixed import certify_fixed, certify_scaled
from drake_coop.lmi import ladder_level

__all__ = ["kappa_supplies", "kappa_certificate"]


def kappa_supplies(adjacency, in_neighbors, n_z: int, n_w1, kappa: float) -> list:
    """The fixed supply matrices ``Q_i`` of 2.3.2 on ``[zeta_i; z_i; w1_i]`` (module docstring)."""
    A = np.asarray(adjacency, float)
    out = []
    for i, nb in enumerate(in_neighbors):
        a = np.array([A[i, j - 1] for j in nb])
        k = len(nb) * n_z
        Q = np.zeros((k + n_z + n_w1[i], k + n_z + n_w1[i]))
        Q[:k, :k] = np.kron(np.outer(a, a), np.eye(n_z))
        Q[k:k + n_z, k:k + n_z] = -kappa**2 * np.eye(n_z)
        out.append(Q)
    return out


def _clique_split(st, adjacency, in_neighbors, n_z, Qs):
    """The clique matrices of the module docstring (agents decomposition, sorted clique order)."""
    A = np.asarray(adjacency, float)
    r = A.sum(axis=1)
    N = len(in_neighbors)
    give = np.zeros(N)   # what each agent's own output receives back from its out-neighbours' cliques
    for i, nb in enumerate(in_neighbors):
        for j in nb:
            give[j - 1] += A[i, j - 1] * r[i]
    Ts = []
    for i, (nb, Q, supp, cl) in enumerate(zip(in_neighbors, Qs, st.supports, st.cliques)):
        pos = {int(p): a for a, p in enumerate(supp.tolist())}
        perm = np.array([pos[int(p)] for p in cl.tolist()])
        D = np.zeros(Q.shape[0])
        for p, j in enumerate(nb):
            D[p * n_z:(p + 1) * n_z] = -A[i, j - 1] * r[i]
        k = len(nb) * n_z
        D[k:k + n_z] = give[i]
        T = Q + np.diag(D)
        Ts.append(T[np.ix_(perm, perm)])
    return Ts


def kappa_certificate(datas, adjacency, in_neighbors, n_z, kappa, nominal, executor, options, *, datas_at=None,
                      backoff: float = 1e-6, rel_tol: float = 1e-3, local: str = "lmi", refused: list | None = None):
    """The certificate of 2.3.2 (module docstring); ``(certificate or None, note)``. ``local="kyp"``
    (scaled set): the agents' conditions in the frequency domain (:mod:`.frequency`), the supply
    rates fixed. ``refused``: a list that gets ``True`` when that search certified nothing and the
    solver refused its grid relaxation at the largest level probed -- then the equivalent LMIs
    (strict KYP lemma; the grid SDP is a relaxation of them) are refused there too, and by
    monotonicity below it, so a caller need not solve them. On the fixed set the common level climbs a
    ladder from the agents' largest (``1e-6``, then ``1e-3 * 2^k`` above it), and the step that holds it
    is closed by bisection to ``rel_tol`` (:func:`~drake_coop.lmi.ladder_level`)."""
    n_w1 = [d.n_w1 for d in datas]
    st = coupling_structure(in_neighbors, n_z, n_w1, "agents")
    Qs = kappa_supplies(adjacency, in_neighbors, n_z, n_w1, kappa)
    Ts = _clique_split(st, adjacency, in_neighbors, n_z, Qs)
    if datas_at is not None and local == "kyp":
        from drake_coop.errors import InfeasibleError
        from drake_coop.iqc.compositional.frequency import kyp_level
        from drake_coop.lmi import feasibility_level_search

        grids = [None] * len(datas)

        answers = []

        def probe(g):
            out = kyp_level(datas_at(g), st, nominal, 1.0, options, grids=grids, supplies=(Qs, Ts))
            answers.append((g, out[0]))
            return out

        try:
            return feasibility_level_search(probe, 1.0, rel_tol, retry_failures=False), ""
        except InfeasibleError:
            top = max(answers) if answers else (0.0, math.nan)
            if refused is not None and top[1] < 0:
                refused.append(True)
            return None, (f"no scaled-set level certified with the supply rates of 2.3.2 (up to {top[0]:.3g}"
                          f"{', refused by the solver there' if top[1] < 0 else ''})")
    if datas_at is not None:
        # scaled set: the supply at unit level, gamma in the filters and z1 (2.20)
        cert = certify_scaled(datas_at, Qs, Ts, st, nominal, executor, options, rel_tol)
        return cert, "" if cert is not None else "no scaled-set level certified with the supply rates of 2.3.2"
    from drake_coop.iqc.compositional.fixed import certify_agent

    outs = executor.map(certify_agent, [(d.lmi, Q, options, True) for d, Q in zip(datas, Qs)])
    bad = [o["index"] for o in outs if not o["ok"]]
    if bad:
        return None, f"agents {bad[:10]} have no level certified with the supply rates of 2.3.2"
    g0 = max(o["g"] for o in outs)
    notes = [""]

    def common(g2):
        cert, notes[0] = certify_fixed(datas, [g2 * Q for Q in Qs], [g2 * T for T in Ts], st, nominal, executor,
                                       options, backoff)
        return cert if cert is not None and cert.checked else None

    # the least common level: the supply scales with it, so max_i of the agents' may fail; the ladder's step
    # that holds it is closed to rel_tol (:func:`~drake_coop.lmi.ladder_level`)
    levels = [g0 * (1 + (1e-6 if k == 0 else 1e-3 * 2 ** (k - 1))) for k in range(9)]
    _, cert, _ = ladder_level(common, levels, rel_tol)
    if cert is not None:
        return cert, ""
    return None, notes[0] or "no common level certified"


def kappa_of(adjacency, n_z: int) -> float:
    """kappa of (2.32) (:func:`drake_coop.iqc.distributed.kappa`)."""
    from drake_coop.iqc.distributed import kappa

    return float(kappa(adjacency, n_z)) if np.any(adjacency) else 0.0

