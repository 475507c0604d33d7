"""Certificates of the distributed cooperative synthesis (Table 2.2): the per-agent mixed-level
certificates of :mod:`drake_coop.synthesis.cooperative` assembled into a certificate of the lumped
LMI of the interconnected closed loop, the least common level at which they do, and the
independent lumped IQC cross-check.

Summed over agents, with ``|w|^2 = |A_bb z|^2 <= kappa^2 |z|^2``, the per-agent dissipation
inequalities (supply ``|w1|^2 - |z1|^2 / gamma^2 + |w|^2 - kappa^2 |z|^2``) certify the lumped
LMI at the same gamma with block-diagonal storage and the agents' lambdas;
:meth:`~drake_coop.iqc.certificate.RobustCertificate.verify` re-checks it on the assembled loop.
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.iqc.certificate import RobustCertificate
from drake_coop.iqc.core import extended_system, level_scaled, storage_psd
from drake_coop.iqc.scaled import scaled_margin
from drake_coop.iqc.distributed import StackedUncertainty
from drake_coop.linear.balance import balance_states, balanced
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions
from drake_coop.synthesis.cooperative import FAST, _coop, _flat, _points

__all__ = ["agent_closed_loop", "assembled_closed_loop", "assemble_certificate", "implied_bound"]


def agent_closed_loop(plant: StateSpace, K: StateSpace) -> StateSpace:
    """``F_l(G-bar^i, K^i)`` (inputs ``d, p``; outputs ``v, q``), balanced as the analysis does."""
    H = plant.lft_lower(K, inputs="u", outputs="y")
    return balanced(H, balance_states([(H.A, H.B, H.C)]))


def assembled_closed_loop(closed_loops, A, kap: float) -> StateSpace:
    """The cooperative closed loop of per-agent closed loops (as from :func:`agent_closed_loop`):
    ``w = (A kron I) z`` closed, flat groups ``d, w1`` / ``v, z1``; states agent-major."""
    parts = []
    for H in closed_loops:
        g = np.ones((H.n_outputs, 1))
        g[H.output_slice("q").stop - 1] = 1.0 / kap
        Hs = H.scale_outputs(g).regroup(inputs={"d": 2, "w1": 2, "w": 1}, outputs={"v": 2, "z1": 2, "z": 1})
        parts.append(Hs)
    return _flat(_coop(parts, A).lumped(), ["v", "z1"], ["d", "w1"], "cooperative closed loop")


def assemble_certificate(closed_loops, A, kap: float, unc, gamma: float, options: SolveOptions | None = None):
    """Per-agent mixed certificates at the common level ``gamma``, assembled into a certificate of
    the lumped LMI of :func:`assembled_closed_loop` (block-diagonal storage, the agents' lambdas).

    Returns ``(certificate, per_agent_certificates)``; the certificate is None if some agent is not
    certified at ``gamma``. ``certificate.verify()`` re-checks the lumped LMI independently.
    """
    certs = []
    for H in closed_loops:
        # the most strictly feasible (X, lambda) at the common level (the per-agent search's margin LMI), by
        # clarabel alone: a level refused there is followed by a higher one, and the backends' chain spent
        # ~100 s per refused level on row 4 (SCS "solved inaccurate")
        _, w = scaled_margin(H, unc, ("p", "q"), gamma, options=options or FAST, x_psd=storage_psd(H, unc),
                             unit_rows=1)
        c = w[0] if w is not None else None
        if c is None:
            return None, certs
        certs.append(c)
    N = len(closed_loops)
    HL = assembled_closed_loop(closed_loops, A, kap)
    lunc = StackedUncertainty([(unc, 2, 2)] * N, channel=("d", "v"))
    ext = level_scaled(extended_system(HL, lunc, ("w1", "z1"), v_scale=1.0 / gamma), gamma)
    n_pl = [H.n_states for H in closed_loops]
    n_ps = [c.ext.n_states - n for c, n in zip(certs, n_pl)]
    idx, off_x, off_p = [], 0, sum(n_pl)
    for n, m in zip(n_pl, n_ps):
        idx.append(np.r_[np.arange(off_x, off_x + n), np.arange(off_p, off_p + m)])
        off_x, off_p = off_x + n, off_p + m
    X = np.zeros((ext.n_states, ext.n_states))
    for c, ii in zip(certs, idx):
        X[np.ix_(ii, ii)] = c.X
    lam = np.concatenate([c.lambdas for c in certs])
    cert = RobustCertificate(ext, 0.5 * (X + X.T), lam, gamma, lmi_level=1.0, x_psd=certs[0].x_psd)
    return cert, certs


def implied_bound(result: dict, A, *, which: str = "K_rob", options: SolveOptions | None = None,
                  lumped_check: bool = False, max_raise: float = 0.25) -> dict:
    """The cooperative bound implied by a distributed result (LTI plants or each grid point): the
    least common level, from ``gamma = max_i gamma_i`` up, at which the per-agent certificates
    assemble into a verified lumped certificate. The scaled-set notion is not monotone in the
    level for a fixed multiplier family (an agent certified at its own gamma_i can fail at a
    larger common one, and a fresh solve at an agent's own boundary level can fail numerically),
    so the levels ``gamma (1 + 1e-6)`` and then ``gamma (1 + 1e-3 * 2^k)`` up to
    ``gamma (1 + max_raise)`` are tried. ``gamma``: the verified common level (``agents_max``
    beside it), ``verified``: whether one was found at every grid point. With ``lumped_check``
    also the lumped IQC analysis of the assembled closed loop (independent number, must be <= the
    bound) and its nominal H-inf norm."""
    from drake_coop.iqc import robust_performance
    from drake_coop.linear import hinf_norm

    gkey = "gamma_rob" if which == "K_rob" else "gamma_nom"
    g0 = result[gkey]
    out = {"gamma": g0, "agents_max": g0, "verified": False, "points": []}
    if not math.isfinite(g0):
        return out
    kap, unc, N = result["kappa"], result["uncertainty"], len(result["plants"])
    levels = [g0 * (1 + 1e-6)]
    while levels[-1] < g0 * (1 + max_raise):
        levels.append(g0 * (1 + 1e-3 * 2 ** (len(levels) - 1)))
    points = range(len(_points(result["plants"][0])))
    loops = [[agent_closed_loop(_points(p)[k], _points(K)[k]) for p, K in zip(result["plants"], result[which])]
             for k in points]
    common = None
    for level in levels:  # the least level certified at every grid point
        certs = [assemble_certificate(cls, A, kap, unc, level, options)[0] for cls in loops]
        if all(c is not None and c.verify() for c in certs):
            common = level
            break
    for cls in loops:
        HL = assembled_closed_loop(cls, A, kap)
        pt = {"verified": common is not None, "stable": bool(HL.is_stable())}
        if lumped_check:
            lunc = StackedUncertainty([(unc, 2, 2)] * N, channel=("d", "v"))
            # no start: a guess makes the bisection walk from it, and the lumped level is far below the
            # distributed bound (row 1: 0.22 against 0.97); bisection on [0, 1] (doubled if need be)
            pt["lumped_gamma"] = robust_performance(HL, lunc, ("w1", "z1"), scaled=True, options=options or FAST,
                                                    rel_tol=1e-3).gamma
            pt["nominal_hinf"] = hinf_norm(HL.subsystem(outputs="z1", inputs="w1"))
        out["points"].append(pt)
    out["verified"] = common is not None
    out["gamma"] = common if common is not None else g0
    return out
