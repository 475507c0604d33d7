"""The compositional certificate and its independent re-check (:meth:`CompositionalCertificate.verify`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from drake_coop.iqc.compositional.coupling import CouplingStructure
from drake_coop.iqc.compositional.local import LocalData, local_matrix, strict_margin

__all__ = ["CompositionalCertificate", "NominalNetwork", "DENSE_STABILITY_MAX_STATES", "pi_signs_ok"]

#: Storage that need not be PSD needs the nominal interconnection to be stable (Seiler 2015); it is
#: checked by the eigenvalues of each strongly connected part's state matrix up to this many states
#: (a directed path: one agent's).
DENSE_STABILITY_MAX_STATES = 2000
#: frequencies (rad/s, beside 0 and a large one) where the combined multiplier's signs are checked
_PI_GRID = np.r_[0.0, np.logspace(-3, 4, 60), 1e7]


@dataclass
class NominalNetwork:
    """The nominal interconnection (no uncertainty: ``d = 0``): per agent ``x' = A x + B zeta``,
    ``z = C x + D zeta`` and the routing ``zeta = (R kron I) z``; enough to form the lumped state
    matrix. ``A, B, C, D`` are lists (agent order); ``in_neighbors`` 1-based tuples."""

    A: list = field(repr=False)
    B: list = field(repr=False)
    C: list = field(repr=False)
    D: list = field(repr=False)
    in_neighbors: list
    n_z: int

    @property
    def n_states(self) -> int:
        return int(sum(a.shape[0] for a in self.A))

    def components(self) -> list:
        """The strongly connected components of the graph (0-based agent indices, each sorted).
        Ordered topologically, the interconnection's state matrix is block triangular with one
        diagonal block per component (a block (i, j) is nonzero only where j reaches i), so its
        eigenvalues are those of the components' own interconnections."""
        from scipy.sparse.csgraph import connected_components

        N = len(self.A)
        src = [j - 1 for nb in self.in_neighbors for j in nb]
        dst = [i for i, nb in enumerate(self.in_neighbors) for _ in nb]
        adj = sp.csr_matrix((np.ones(len(src)), (src, dst)), shape=(N, N))
        _, labels = connected_components(adj, directed=True, connection="strong")
        return [np.where(labels == c)[0] for c in np.unique(labels)]

    def largest_component_states(self) -> int:
        """States of the largest diagonal block of the stability check."""
        return max((int(sum(self.A[i].shape[0] for i in c)) for c in self.components()), default=0)

    def lumped_A(self, agents=None) -> np.ndarray:
        """The state matrix of the interconnected nominal system (needs ``I - D R`` invertible);
        ``agents`` (0-based indices): the interconnection of those agents alone (signals from the
        others left out: the diagonal block of a component, :meth:`components`)."""
        agents = list(range(len(self.A))) if agents is None else [int(a) for a in agents]
        pos = {a: k for k, a in enumerate(agents)}
        nz = self.n_z
        A = [self.A[a] for a in agents]
        n = int(sum(a.shape[0] for a in A))
        if n == 0:
            return np.zeros((0, 0))
        # zeta = R z, z = C x + D zeta  =>  zeta = (I - R D)^-1 R C x
        nzeta = [self.B[a].shape[1] for a in agents]
        zoff = np.cumsum([0] + nzeta)
        R = np.zeros((int(zoff[-1]), len(agents) * nz))
        for k, a in enumerate(agents):
            for p, j in enumerate(self.in_neighbors[a]):
                if j - 1 in pos:
                    q = pos[j - 1]
                    R[zoff[k] + p * nz:zoff[k] + (p + 1) * nz, q * nz:(q + 1) * nz] = np.eye(nz)
        Cb = sp.block_diag([self.C[a] for a in agents], format="csr").toarray()
        Db = sp.block_diag([self.D[a] for a in agents], format="csr").toarray()
        Bb = sp.block_diag([self.B[a] for a in agents], format="csr").toarray()
        zeta_of_x = np.linalg.solve(np.eye(R.shape[0]) - R @ Db, R @ Cb) if R.size else np.zeros((0, n))
        return sp.block_diag(A, format="csr").toarray() + Bb @ zeta_of_x

    def is_stable(self) -> bool:
        """Every eigenvalue of the interconnection in the open left half-plane, component by
        component (:meth:`components`)."""
        for c in self.components():
            Ac = self.lumped_A(c)
            if Ac.size and not np.all(np.linalg.eigvals(Ac).real < 0):
                return False
        return True


def pi_signs_ok(data: LocalData, lambdas) -> bool:
    """Whether the agent's combined multiplier ``sum_k lambda_k Pi_k`` has ``Pi_11 > 0`` and
    ``Pi_22 < 0`` on the frequency grid (the condition of Seiler 2015 for a storage that is not
    PSD), from the closed forms of the multipliers (not from the factorizations)."""
    atoms = data.ext.atoms
    if not atoms:
        return True
    n_v = 1 + max(int(at.v_index.max()) for at in atoms if at.v_index.size)
    n_d = 1 + max(int(at.d_index.max()) for at in atoms if at.d_index.size)
    Pi = np.zeros((_PI_GRID.size, n_v + n_d, n_v + n_d), complex)
    for lam, at in zip(lambdas, atoms):
        src = at.source
        base = src.base if getattr(src, "independent", False) else src
        Pk = base.pi(_PI_GRID)
        idx = np.concatenate([at.v_index, n_v + at.d_index])
        Pi[:, idx[:, None], idx[None, :]] += lam * Pk
    H = 0.5 * (Pi + np.conj(np.swapaxes(Pi, 1, 2)))
    return bool(np.all(np.linalg.eigvalsh(H[:, :n_v, :n_v])[:, 0] > 0)
                and np.all(np.linalg.eigvalsh(H[:, n_v:, n_v:])[:, -1] < 0))


@dataclass
class CompositionalCertificate:
    """Local storages, multiplier weights and supply rates, and the coupling decomposition.

    ``verify()`` re-assembles every local LMI and every clique matrix from the plant data and the
    numbers here (not from any solver data) and checks, with a margin relative to each matrix's
    scale (its size times machine epsilon times its norm):

    1. every local LMI negative definite at the reported level;
    2. every lambda at least its floor (norm bounds strictly positive);
    3. every agent's extended system (agent and IQC filters) Hurwitz;
    4. the coupling ``F(Q) = sum_i E_i' Q_i E_i <= 0`` (:meth:`coupling_ok`): its largest
       eigenvalue, bounded from the clique matrices ``T_c`` and the residual
       ``F - sum_c E_c' T_c E_c``, negative or small enough for the local LMIs' margins to absorb;
    5. storage: each ``X_i >= 0`` where required; where a storage is not PSD, the agent's combined
       multiplier has ``Pi_11 > 0`` and ``Pi_22 < 0`` and the nominal interconnection is stable
       (eigenvalues of the lumped state matrix).
    """

    datas: list = field(repr=False)
    X: list = field(repr=False)
    lambdas: list = field(repr=False)
    Q: list = field(repr=False)
    T: list = field(repr=False)
    structure: CouplingStructure = field(repr=False)
    gamma: float
    #: the local LMIs' performance level: gamma^2 (fixed set) or 1 (scaled set, at gamma)
    lmi_g2: float
    nominal: NominalNetwork | None = field(default=None, repr=False)
    failures: list = field(default_factory=list)
    #: the outcome of the last :meth:`verify` (None: not checked yet)
    checked: bool | None = None

    @property
    def storage_psd(self) -> bool:
        return all(d.x_psd for d in self.datas)

    def local_margins(self) -> np.ndarray:
        return np.array([strict_margin(local_matrix(d, X, l, Q, self.lmi_g2))
                         for d, X, l, Q in zip(self.datas, self.X, self.lambdas, self.Q)])

    def coupling_excess(self) -> float:
        """An upper bound on ``lambda_max(F(Q))`` from the clique matrices: with ``tau`` the largest
        eigenvalue of any ``T_c``, ``m`` the most cliques any signal is in and ``R = F - sum_c
        E_c' T_c E_c`` (the solver's residual), ``lambda_max(F) <= (tau m if tau > 0 else tau) +
        ||R||_inf``. Negative: the coupling LMI holds strictly."""
        tau = -math.inf
        for T in self.T:
            tau = max(tau, float(np.linalg.eigvalsh(0.5 * (T + T.T))[-1]))
        mult = np.zeros(self.structure.n_total)
        for cl in self.structure.cliques:
            mult[cl] += 1
        R = self.structure.coupling_sparse(self.Q) - self.structure.assemble(self.T)
        res = float(abs(R).sum(axis=1).max()) if R.nnz else 0.0
        return (tau * float(mult.max()) if tau > 0 else tau) + res

    def coupling_ok(self, local_margins=None) -> bool:
        """``F(Q) <= 0`` up to what the local LMIs' strictness absorbs: summed, the local
        inequalities hold with ``-mu_i |xi_i|^2`` to spare and ``g' F g <= excess |g|^2 <=
        excess sum_i ||L_i||^2 |xi_i|^2``, so an excess below ``min_i mu_i / ||L_i||^2`` still
        proves the lumped inequality (a negative excess always does)."""
        excess = self.coupling_excess()
        scale = max([1.0] + [float(np.abs(Q).max()) for Q in self.Q if Q.size])
        tol = self.structure.max_clique * np.finfo(float).eps * scale
        if excess + tol < 0:
            return True
        m = self.local_margins() if local_margins is None else local_margins
        room = min((mu / max(float(np.linalg.norm(d.lmi.L, 2)) ** 2, 1e-300) for d, mu in zip(self.datas, m)),
                   default=math.inf)
        return bool(excess + tol < room)

    def verify(self) -> bool:
        """All the conditions of the composition theorem (class docstring); the failed ones are
        listed in ``failures``."""
        fails = []
        m = self.local_margins()
        bad = [d.index for d, x in zip(self.datas, m) if not x > 0]
        if bad:
            fails.append(f"local LMI not strictly negative for agents {bad[:10]}")
        for d, lam in zip(self.datas, self.lambdas):
            if lam.size and np.any(lam < d.lambda_floor()):
                fails.append(f"agent {d.index}: a lambda below its floor")
        unstable = [d.index for d in self.datas if d.n_states and np.max(np.linalg.eigvals(d.ext.A).real) >= 0]
        if unstable:
            fails.append(f"extended systems not Hurwitz for agents {unstable[:10]}")
        if not self.coupling_ok(m):
            fails.append("coupling LMI not verified")
        free = [d for d in self.datas if not d.x_psd]
        for d, X in zip(self.datas, self.X):
            if d.x_psd and X.size and np.linalg.eigvalsh(X)[0] < -X.shape[0] * np.finfo(float).eps * max(
                    1.0, np.abs(X).max()):
                fails.append(f"agent {d.index}: storage required PSD is not")
        if free:
            for d, lam in zip(self.datas, self.lambdas):
                if not d.x_psd and not pi_signs_ok(d, lam):
                    fails.append(f"agent {d.index}: storage not PSD and the combined multiplier lacks Pi_11 > 0, "
                                 "Pi_22 < 0")
            if self.nominal is None:
                fails.append("storage not PSD and no nominal network to check its stability")
            elif self.nominal.largest_component_states() > DENSE_STABILITY_MAX_STATES:
                fails.append(f"storage not PSD and a strongly connected part of the nominal interconnection "
                             f"({self.nominal.largest_component_states()} states) too large for the eigenvalue check")
            elif not self.nominal.is_stable():
                fails.append("storage not PSD and the nominal interconnection is not stable")
        if not (math.isfinite(self.gamma) and self.gamma > 0):
            fails.append(f"gamma {self.gamma} is not a finite positive level")
        self.failures = fails
        self.checked = not fails
        return self.checked
