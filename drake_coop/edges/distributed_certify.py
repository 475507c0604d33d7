"""Distributed certificates for a fixed adjacency: what each certified number bounds.

For a given Upsilon, (4.24) is a set of LMIs in ``(X_i, Y_i, g)`` (Phase 1 of Algorithm 4, with
the rates ``Y_i`` -- including ``Y11_i`` -- free). Its optimum, backed off and re-verified by
eigenvalues of every block, is a *distributed certificate*:

``channel="sound"`` (without cG's own performance channel) certifies
``||F_L(G, Upsilon)||_inf <= gamma``. Proof: agent i's inequality, evaluated on ``[x; w1; w]``,
is ``d/dt x'X_i x + |z1_i|^2 - g|w1_i|^2 + Phi_i <= -m_i(|x_i|^2 + |w1_i|^2 + |w_i|^2)``; cG's
says ``Phi_c <= delta |cw|^2`` along ``cz = Upsilon cw``, and by neutrality (4.23)
``Phi_c = -sum Phi_i``, ``cw = z``. With ``|z_i|^2 <= c_i (|x_i|^2 + |w1_i|^2)``,
``c_i = ||[C F1]||^2``, the sum gives ``dV/dt + |z1|^2 - g|w1|^2 <= 0`` whenever
``delta c_i <= m_i`` (so a slightly violated cG block, from solver round-off, is still covered),
and ``dV/dt < 0`` for ``w1 = 0`` (X_i > 0): stability and the bound.

``channel="theorem"`` adds ``Upsilon'Upsilon <= g I`` -- cG's channel ``cz1 = Upsilon cw1``. The
certificate then bounds the modified system of Theorem 4.3.2, inputs ``(w1, cw1)``, outputs
``(z1, cz1)``: ``||diag(H, Upsilon)||_inf = max(||H||_inf, ||Upsilon||_2) <= gamma``. It is
therefore also >= the lumped norm, but never below ``||Upsilon||_2`` (>= 1 for a row-stochastic
Upsilon) -- it is the dissertation's gamma, not a tight bound on H.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import CertificateError
from drake_coop.edges.distributed_cliques import SyntheticForm, choose_cover, fixed_clique_lmis
from drake_coop.edges.distributed_lmi import DEFAULT_MARGIN, EdgeSet, formulation
from drake_coop.edges.distributed_model import SupplyRate, agent_margin, synthetic_matrix
from drake_coop.lmi import LmiProblem, LmiWorkspace, SolveOptions

__all__ = ["DistributedCertificate", "DistributedCertifier", "certify_distributed", "rates_from_values"]


def rates_from_values(values: dict, n_agents: int, y11=None) -> list:
    """SupplyRate per agent from LMI variable values (``y11``: the fixed Y11_i, if not variables)."""
    out = []
    for i in range(n_agents):
        Y12 = np.atleast_2d(values[f"Y12_{i}"])
        Y22 = np.atleast_2d(values[f"Y22_{i}"])
        Y11 = np.atleast_2d(values[f"Y11_{i}"]) if y11 is None else np.atleast_2d(y11[i])
        out.append(SupplyRate(Y11, Y12, Y22))
    return out


@dataclass
class DistributedCertificate:
    """``gamma`` (certified), the storage matrices, the supply rates and the adjacency."""

    gamma: float
    gamma_solver: float
    channel: str
    upsilon: np.ndarray = field(repr=False)
    blocks: list = field(repr=False)
    X: list = field(repr=False)
    rates: list = field(repr=False)
    solve_s: float = 0.0
    build_s: float = 0.0
    backoff: float = 0.0

    @property
    def g(self) -> float:
        return self.gamma ** 2

    def agent_margins(self, executor=None) -> list:
        """Per agent ``(max eig of its inequality at gamma, min eig of X_i)`` (via ``executor``)."""
        return agent_margin(self.blocks, self.X, self.rates, self.g, executor)

    def synthetic_max_eig(self) -> float:
        return float(np.linalg.eigvalsh(synthetic_matrix(self.upsilon, self.rates))[-1])

    def channel_max_eig(self) -> float:
        """``||Upsilon||_2^2 - gamma^2`` (only constrains the "theorem" certificate)."""
        return float(np.linalg.norm(self.upsilon, 2) ** 2 - self.g)

    def verify(self, executor=None) -> bool:
        """Re-check every block by eigenvalues (the argument in the module docstring)."""
        if not math.isfinite(self.gamma):
            return False
        margins = self.agent_margins(executor)
        if any(ev >= 0.0 or xmin <= 0.0 for ev, xmin in margins):
            return False
        delta = max(self.synthetic_max_eig(), 0.0)
        for (ev, _), b in zip(margins, self.blocks):
            c = float(np.linalg.norm(np.hstack([b.C, b.F1]), 2)) ** 2
            if delta * c >= -ev:
                return False
        if self.channel == "theorem" and self.channel_max_eig() > 0.0:
            return False
        return True

    def to_dict(self) -> dict:
        return {"gamma": self.gamma, "gamma_solver": self.gamma_solver, "channel": self.channel,
                "backoff": self.backoff, "synthetic_max_eig": self.synthetic_max_eig(),
                "upsilon_norm": float(np.linalg.norm(self.upsilon, 2))}


class DistributedCertifier:
    """Certificates of one topology at many adjacencies (Phase 1, every loop-1 step and the final
    certificates of Algorithm 4): with cG per node (a clique cover) the agents' LMIs, ``X_i > 0``, the
    exchange sums and the objective do not depend on Upsilon, so they are formulated once and held in an
    :class:`~drake_coop.lmi.LmiWorkspace`; :meth:`certify` adds cG's node LMIs at the given Upsilon. With
    cG as one block (no cover) every call builds its problem. Either way the same problem is solved, and
    the same back-off and :meth:`DistributedCertificate.verify` make the certificate.

    ``topology``: boolean mask of the edges (every Upsilon given later must lie in it).
    """

    def __init__(self, blocks, topology, *, channel: str = "sound", options: SolveOptions | None = None,
                 margin: float = DEFAULT_MARGIN, backoff: float = 1e-6, executor=None,
                 synthetic: SyntheticForm = "auto"):
        self.mask = np.asarray(topology, bool)
        self.blocks, self.channel, self.options = list(blocks), channel, options
        self.margin, self.backoff, self.executor = margin, backoff, executor
        self.edges = EdgeSet.from_adjacency(self.mask.astype(float), self.mask, keep_row_sums=False)
        self.cover = choose_cover(self.edges, self.blocks[0].n_z, synthetic)
        self._ws = None
        self._names = (None, None)

    def _shared(self):
        prob = LmiProblem(f"distributed certificate ({self.channel})")
        form = formulation(self.blocks, self.edges, upsilon=self.mask.astype(float), channel=self.channel,
                           margin=self.margin, cover=self.cover, node_bmis=False)(prob)
        prob.minimize(form.objective)
        self._names = tuple(n if n in prob.variables else None for n in ("R", "Rc"))  # declare_exchange's
        self._ws = LmiWorkspace(prob)

    def solve(self, U):
        """The solver's result for (4.24) at ``U`` with free rates, and the model-building time."""
        t0 = time.perf_counter()
        if self.cover is None:
            edges = EdgeSet.from_adjacency(U, self.mask, keep_row_sums=False)
            prob = LmiProblem(f"distributed certificate ({self.channel})")
            form = formulation(self.blocks, edges, upsilon=U, channel=self.channel, margin=self.margin)(prob)
            prob.minimize(form.objective)
            model_s = time.perf_counter() - t0
            return prob.solve(self.options), model_s
        EdgeSet.from_adjacency(U, self.mask, keep_row_sums=False)  # U inside the topology (raises if not)
        if self._ws is None:
            self._shared()
        nodes = fixed_clique_lmis(self._ws.problem, self.cover, U, None, self.channel, self._names)
        model_s = time.perf_counter() - t0
        return self._ws.solve(nodes, self.options), model_s

    def certify(self, upsilon, return_values: bool = False):
        """:func:`certify_distributed` at ``upsilon``."""
        U = np.asarray(upsilon, float)
        res, model_s = self.solve(U)
        g_opt = max(float(res.values["g"]), 0.0)
        N = len(self.blocks)
        X = [0.5 * (np.atleast_2d(res.values[f"X{i}"]) + np.atleast_2d(res.values[f"X{i}"]).T) for i in range(N)]
        rates = rates_from_values(res.values, N)
        gs = math.sqrt(g_opt)
        floor = float(np.linalg.norm(U, 2)) if self.channel == "theorem" else 0.0
        bo = self.backoff
        for _ in range(8):
            gamma = max(gs, floor, 1e-12) * (1.0 + bo)
            cert = DistributedCertificate(gamma, gs, self.channel, U, list(self.blocks), X, rates, res.solve_s,
                                          model_s + res.build_s, bo)
            if cert.verify(self.executor):
                return (cert, dict(res.values)) if return_values else cert
            bo *= 10.0
        raise CertificateError(f"certify_distributed: the solver's rates do not certify any gamma up to "
                               f"{gamma:.6g} (cG max eig {cert.synthetic_max_eig():.3e})")


def certify_distributed(blocks, upsilon, *, channel: str = "sound", options: SolveOptions | None = None,
                        margin: float = DEFAULT_MARGIN, backoff: float = 1e-6, executor=None,
                        return_values: bool = False, topology=None, synthetic: SyntheticForm = "auto"):
    """Phase 1 / certification: minimize g over (4.24) at the fixed ``upsilon`` with free rates.

    Returns a :class:`DistributedCertificate` whose ``gamma = sqrt(g_opt) (1 + backoff)`` passed
    :meth:`DistributedCertificate.verify` (the back-off grows tenfold until it does); with
    ``return_values`` also the solver's variable values (a start for Algorithm 4).

    ``topology`` (boolean mask, default the nonzeros of ``upsilon``) fixes the per-node cliques of
    cG's inequality; ``synthetic`` chooses its form (:func:`~drake_coop.edges.distributed_cliques.choose_cover`:
    one block, or one block per node on sparse graphs). Either way :meth:`DistributedCertificate.verify`
    re-checks the full cG matrix. Many adjacencies of one topology: :class:`DistributedCertifier`.
    """
    U = np.asarray(upsilon, float)
    mask = (U != 0) if topology is None else np.asarray(topology, bool)
    return DistributedCertifier(blocks, mask, channel=channel, options=options, margin=margin, backoff=backoff,
                                executor=executor, synthetic=synthetic).certify(U, return_values)
