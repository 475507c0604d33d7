"""The local dissipation inequality of one agent in the compositional certificate.

Agent ``i``'s routed local model (:func:`drake_coop.network.edges.local_models`) with its IQC
filters attached is the extended system ``(A, B, C, D)`` with state ``x`` (agent and filters) and
input ``xi_in = [d; zeta; w1]``. Its *supply signals* are ``s_i = [zeta; z; w1] = L xi`` with
``xi = [x; xi_in]``. The local LMI in the storage ``X``, the multiplier weights ``lambda``, the
supply matrix ``Q`` and the performance level ``g2 = gamma^2`` is

    [[A'X + XA, XB], [B'X, 0]] + sum_k lambda_k [C_k D_k]' P_k [C_k D_k]
        + [C_z1 D_z1]' [C_z1 D_z1] - g2 E_w1 - L' Q L  <  0,

i.e. ``V' + sum_k lambda_k z_psi' P_k z_psi < s_i' Q s_i + g2 |w1|^2 - |z1|^2``. For the scaled set
of (2.20) the filters read ``v / gamma``, ``z1`` is divided by gamma and ``g2 = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError, GroupError, StabilityError
from drake_coop.iqc.core import ExtendedSystem, extended_system
from drake_coop.linear.balance import balance_states
from drake_coop.lmi import LmiProblem

__all__ = ["LocalData", "LocalLmi", "local_data", "add_local_lmi", "local_matrix", "values_of", "strict_margin",
           "LAMBDA_FLOOR"]

#: lambdas that must stay strictly positive (norm bounds) are kept at least this large
LAMBDA_FLOOR = 1e-6


@dataclass
class LocalLmi:
    """The numbers of one local LMI, numpy only (cheap to send to a worker process).

    ``[[A'X + XA, XB], [B'X, 0]] + sum_k lambda_k forms[k] + Z1 - g2 Ew - L' Q L`` with
    ``lambda_k >= floors[k]``; ``x_psd``: X >= 0 as well.
    """

    index: int
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    forms: list = field(repr=False)
    floors: np.ndarray = field(repr=False)
    Z1: np.ndarray = field(repr=False)
    Ew: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    x_psd: bool = False

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_supply(self) -> int:
        return self.L.shape[0]

    @property
    def size(self) -> int:
        return self.A.shape[0] + self.B.shape[1]

    @property
    def scale(self) -> float:
        return max(1.0, float(np.abs(self.Z1).max()) if self.Z1.size else 1.0)


@dataclass
class LocalData:
    """Agent ``index``'s extended system and the maps of its local LMI (module docstring).

    Attributes
    ----------
    index : int
        1-based agent number.
    ext : ExtendedSystem
        Inputs ``[d; zeta; w1]``; outputs ``[z_psi; z; z1]`` (``ext.n_z = n_z + n_z1``), in balanced
        state coordinates (``state_scale``).
    n_zeta, n_z, n_w1, n_z1 : int
        Sizes of the routed spatial input, spatial output and performance channels.
    in_neighbors : tuple of int
        1-based; ``zeta`` is their ``z``, in this order.
    x_psd : bool
        The storage must be positive semidefinite (no norm bound in the agent's multipliers).
    labels : list of str
        The names of the multiplier atoms (``norm_bound@agent(2)``, ``delay@edge(3,1)`` ...).
    """

    index: int
    ext: ExtendedSystem = field(repr=False)
    n_zeta: int
    n_z: int
    n_w1: int
    n_z1: int
    in_neighbors: tuple
    x_psd: bool
    labels: list
    gamma_scale: float | None = None
    #: ``x = diag(state_scale) x_b``: the extended system here is in the balanced coordinates x_b
    #: (a storage X_b there is ``X = D^-1 X_b D^-1`` in the original ones)
    state_scale: np.ndarray | None = field(default=None, repr=False)
    _lmi: LocalLmi | None = field(default=None, repr=False)

    @property
    def n_supply(self) -> int:
        return self.n_zeta + self.n_z + self.n_w1

    @property
    def n_states(self) -> int:
        return self.ext.A.shape[0]

    @property
    def size(self) -> int:
        return self.ext.A.shape[0] + self.ext.B.shape[1]

    def supply_map(self) -> np.ndarray:
        """``L`` with ``[zeta; z; w1] = L [x; d; zeta; w1]``."""
        e = self.ext
        n, m = e.A.shape[0], e.B.shape[1]
        nd = e.n_d
        L = np.zeros((self.n_supply, n + m))
        L[:self.n_zeta, n + nd:n + nd + self.n_zeta] = np.eye(self.n_zeta)
        zr = slice(e.C.shape[0] - e.n_z, e.C.shape[0] - self.n_z1)
        L[self.n_zeta:self.n_zeta + self.n_z] = np.hstack([e.C[zr], e.D[zr]])
        L[self.n_zeta + self.n_z:, n + nd + self.n_zeta:] = np.eye(self.n_w1)
        return L

    def performance_parts(self):
        """``([C_z1 D_z1]' [C_z1 D_z1], E_w1)``: the performance output's form and the selector of w1."""
        e = self.ext
        n, m = e.A.shape[0], e.B.shape[1]
        CD = np.hstack([e.C[e.C.shape[0] - self.n_z1:], e.D[e.C.shape[0] - self.n_z1:]])
        Ew = np.zeros((n + m, n + m))
        k = n + m - self.n_w1
        Ew[k:, k:] = np.eye(self.n_w1)
        return CD.T @ CD, Ew

    def atom_forms(self) -> list:
        """``[C_k D_k]' P_k [C_k D_k]`` of every multiplier atom."""
        e = self.ext
        return [np.hstack([e.C[sl], e.D[sl]]).T @ at.P @ np.hstack([e.C[sl], e.D[sl]])
                for sl, at in zip(e.rows, e.atoms)]

    def lambda_floor(self) -> np.ndarray:
        return np.array([LAMBDA_FLOOR if at.requires_positive else 0.0 for at in self.ext.atoms])

    @property
    def lmi(self) -> LocalLmi:
        """The local LMI's numbers (computed once)."""
        if self._lmi is None:
            Z1, Ew = self.performance_parts()
            self._lmi = LocalLmi(self.index, self.ext.A, self.ext.B, self.atom_forms(), self.lambda_floor(), Z1, Ew,
                                 self.supply_map(), self.x_psd)
        return self._lmi


def _no_uncertainty_ext(sys, zeta_groups, perf_in, perf_out) -> ExtendedSystem:
    ins = zeta_groups + [perf_in]
    outs = ["z", perf_out]
    sub = sys.subsystem(outputs=outs, inputs=ins)
    return ExtendedSystem(sub.A, sub.B, sub.C, sub.D, 0, sub.n_inputs, sub.n_outputs, [], [])


def local_data(model, uncertainty, performance=("w1", "z1"), *, gamma_scale: float | None = None,
               x_psd: bool | None = None) -> LocalData:
    """The :class:`LocalData` of a routed local model with its uncertainty (or None).

    ``gamma_scale``: the scaled set of (2.20) at this level (filters read ``v / gamma``, ``z1`` over
    gamma); None: the fixed set. ``x_psd``: force the storage sign (None: PSD exactly when the
    multipliers have no norm bound).
    """
    sys = model.system
    w1, z1 = performance
    for side, groups, g in (("input", sys.inputs, w1), ("output", sys.outputs, z1)):
        if g not in groups:
            raise GroupError(f"compositional: agent {model.index} has no performance {side} group {g!r}; its {side} "
                             f"groups are {list(groups)}")
    if not sys.is_stable():
        raise StabilityError(f"compositional: agent {model.index} ({sys.name}) is not stable (max Re pole "
                             f"{float(np.max(sys.poles().real)):.3g}); each agent must be stable with its local loop")
    zeta = ["zeta"] if sys.inputs.get("zeta", 0) else []
    v_scale = 1.0 if gamma_scale is None else 1.0 / float(gamma_scale)
    if uncertainty is None:
        if sys.inputs.get("d", 0):
            raise DimensionError(f"compositional: agent {model.index} has an uncertainty channel d but no multipliers")
        ext = _no_uncertainty_ext(sys, zeta, w1, z1)
        labels, has_nb = [], False
    else:
        # one performance input [zeta; w1] and one output [z; z1], in that order
        sub = sys.subsystem(outputs=["v", "z", z1], inputs=["d"] + zeta + [w1])
        sub = sub.regroup(inputs=[("d", sub.inputs["d"]), ("_p", sub.input_size(zeta + [w1]))],
                          outputs=[("v", sub.outputs["v"]), ("_q", sub.output_size(["z", z1]))])
        ext = extended_system(sub, uncertainty, performance=("_p", "_q"), v_scale=v_scale)
        labels = [at.name for at in ext.atoms]
        has_nb = any(at.requires_positive for at in ext.atoms)
        soft = [at.name for at in ext.atoms if not at.source.hard]
        if soft and not has_nb:
            raise DimensionError(f"compositional: agent {model.index}: the soft IQCs {soft} need a NormBound beside "
                                 "them (lambda_1 > 0 gives Pi_11 > 0)")
    n_z1 = sys.outputs[z1]
    if gamma_scale is not None and n_z1:
        rows = np.ones(ext.C.shape[0])
        rows[ext.C.shape[0] - n_z1:] = 1.0 / float(gamma_scale)
        ext = ExtendedSystem(ext.A, ext.B, ext.C * rows[:, None], ext.D * rows[:, None], ext.n_d, ext.n_w, ext.n_z,
                             ext.rows, ext.atoms)
    psd = (not has_nb) if x_psd is None else bool(x_psd)
    # the LMIs are written on the balanced realization (a diagonal similarity by powers of two, exact): the
    # agents' and filters' states can differ in scale by orders of magnitude (the F-16 agents of Table 2.4)
    d = balance_states([(ext.A, ext.B, ext.C)]) if ext.A.size else np.ones(0)
    ext = ExtendedSystem(ext.A / d[:, None] * d[None, :], ext.B / d[:, None], ext.C * d[None, :], ext.D, ext.n_d,
                         ext.n_w, ext.n_z, ext.rows, ext.atoms)
    return LocalData(model.index, ext, sys.inputs.get("zeta", 0), sys.outputs["z"], sys.inputs[w1], n_z1,
                     tuple(model.in_neighbors), psd, labels, gamma_scale, state_scale=d)


def local_matrix(lmi, X, lambdas, Q, g2) -> np.ndarray:
    """The local LMI matrix at numeric values (the independent re-assembly of the certificate);
    ``lmi``: a LocalLmi or LocalData."""
    lmi = lmi.lmi if isinstance(lmi, LocalData) else lmi
    n = lmi.A.shape[0]
    M = np.zeros((lmi.size, lmi.size))
    M[:n, :n] = lmi.A.T @ X + X @ lmi.A
    M[:n, n:] = X @ lmi.B
    M[n:, :n] = lmi.B.T @ X
    for lam, F in zip(lambdas, lmi.forms):
        M += lam * F
    M += lmi.Z1 - g2 * lmi.Ew - lmi.L.T @ Q @ lmi.L
    return 0.5 * (M + M.T)


def _sym_basis(n: int) -> np.ndarray:
    """``S`` with ``vec_r(X) = S x`` for the upper-triangle coordinates ``x`` of a symmetric X
    (the order of :meth:`LmiProblem.symmetric`)."""
    iu, ju = np.triu_indices(n)
    S = np.zeros((n * n, iu.size))
    S[iu * n + ju, np.arange(iu.size)] = 1.0
    S[ju * n + iu, np.arange(iu.size)] = 1.0
    return S


def _storage_map(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The matrix of ``X -> [[A'X + XA, XB], [B'X, 0]]`` on row-major vecs (``vec_r(P X R) =
    (P kron R') vec_r(X)``), restricted to symmetric X: ``((n+m)^2, n(n+1)/2)``."""
    n, m = A.shape[0], B.shape[1]
    k = n + m
    In = np.eye(n)
    T = np.zeros((k, k, n * n))
    T[:n, :n] = (np.kron(A.T, In) + np.kron(In, A.T)).reshape(n, n, n * n)
    T[:n, n:] = np.kron(In, B.T).reshape(n, m, n * n)
    T[n:, :n] = np.kron(B.T, In).reshape(m, n, n * n)
    return T.reshape(k * k, n * n) @ _sym_basis(n)


def add_local_lmi(prob: LmiProblem, lmi, Q, g2, *, margin: float = 0.0, tag: str = "", t=None, z1=None):
    """Add an agent's local LMI to ``prob`` (``lmi``: LocalLmi or LocalData): new variables
    ``X{tag}``, ``lambda{tag}`` (one per multiplier atom); ``Q`` and ``g2`` are AffineMatrix
    expressions of ``prob`` (or constants). ``margin``: the LMI holds with ``margin`` times its
    scale (its constant term's largest entry, at least 1) to spare; ``t`` (a scalar variable):
    instead ``F + t * scale * I <= 0`` (a margin to maximize). ``z1`` (a scalar variable): the
    performance output's term ``Z1`` is weighted by it, ``z1 * Z1`` -- the LMI divided by the level,
    with ``g2 = 1`` and ``z1 = 1 / gamma^2`` (the *inverse-level* form, whose variables stay bounded
    as the level grows); the multiplier floors and ``margin`` are then divided by the level as well
    (``lambda >= floor z1``, ``F <= -margin scale z1 I``), so that the constraints are exactly those
    of the ``g2`` form over its level. The coefficients are assembled in one step from the plant data (row-major
    vec identities), not by matrix algebra on expressions. Returns ``(X, lambdas, constraint)``."""
    import scipy.sparse as sp

    from drake_coop.lmi import AffineMatrix

    lmi = lmi.lmi if isinstance(lmi, LocalData) else lmi
    n, m = lmi.A.shape[0], lmi.B.shape[1]
    k = n + m
    X = prob.symmetric(n, f"X{tag}") if n else None
    if lmi.x_psd and n:
        prob.add_lmi(X, ">=", margin=1e-9, name=f"X{tag} psd")
    lam = prob.full(len(lmi.forms), 1, f"lambda{tag}") if lmi.forms else None
    if lam is not None:
        floors = np.asarray(lmi.floors, float).reshape(-1, 1)
        if z1 is None:
            prob.add_linear(lam, ">=", floors, name=f"lambda{tag} floors")
        else:   # the LMI divided by the level: so are the floors (lambda >= floor / gamma^2)
            prob.add_linear(lam - z1 * floors, ">=", 0.0, name=f"lambda{tag} floors")
    const = lmi.Z1.astype(float).copy() if z1 is None else np.zeros_like(lmi.Z1, dtype=float)
    blocks, cols = [], []
    if n:
        blocks.append(_storage_map(lmi.A, lmi.B))
        cols.append(prob.variables[f"X{tag}"].indices)
    if lam is not None:
        blocks.append(np.stack([F.reshape(-1) for F in lmi.forms], axis=1))
        cols.append(prob.variables[f"lambda{tag}"].indices)
    N = prob.num_vars
    coef = sp.csr_matrix((k * k, N))
    if blocks:
        D = np.hstack(blocks)
        cc = np.concatenate(cols)
        rr, jj = np.nonzero(D)
        coef = sp.csr_matrix((D[rr, jj], (rr, cc[jj])), shape=(k * k, N))
    L = lmi.L
    # - L' Q L:  vec_r(L' Q L) = (L' kron L') vec_r(Q)
    if isinstance(Q, np.ndarray):
        const -= L.T @ Q @ L
    else:
        const -= L.T @ Q.const @ L
        coef = coef - sp.csr_matrix(np.kron(L.T, L.T)) @ _padded(Q.coef, N)
    # - g2 Ew
    ew = sp.csr_matrix(lmi.Ew.reshape(-1, 1))
    if isinstance(g2, (float, int)):
        const -= float(g2) * lmi.Ew
    else:
        const -= float(g2.const[0, 0]) * lmi.Ew
        coef = coef - ew @ _padded(g2.coef, N)
    if z1 is not None:  # + z1 Z1
        const += float(z1.const[0, 0]) * lmi.Z1
        coef = coef + sp.csr_matrix(lmi.Z1.reshape(-1, 1)) @ _padded(z1.coef, N)
    if z1 is not None and margin > 0 and t is None:   # the margin divided by the level too: + z1 margin scale I
        const += margin * lmi.scale * float(z1.const[0, 0]) * np.eye(k)
        coef = coef + sp.csr_matrix((margin * lmi.scale * np.eye(k)).reshape(-1, 1)) @ _padded(z1.coef, N)
        margin = 0.0
    if t is not None:  # + t scale I
        const += lmi.scale * float(t.const[0, 0]) * np.eye(k)
        coef = coef + sp.csr_matrix((lmi.scale * np.eye(k)).reshape(-1, 1)) @ _padded(t.coef, N)
    F = AffineMatrix(const, coef, prob)
    name = f"local{tag}" + (", margin t" if t is not None else "")
    c = prob.add_lmi(F, "<=", margin=0.0 if t is not None else margin * lmi.scale, name=name)
    return X, lam, c


def _padded(coef, N):
    import scipy.sparse as sp

    coef = sp.csr_matrix(coef)
    return sp.csr_matrix((coef.data, coef.indices, coef.indptr), shape=(coef.shape[0], N))


def values_of(result, tag: str, lmi):
    """``(X, lambdas)`` of agent ``tag``'s variables in a solved problem (lambdas clipped to their floor)."""
    lmi = lmi.lmi if isinstance(lmi, LocalData) else lmi
    X = result.values[f"X{tag}"] if lmi.n_states else np.zeros((0, 0))
    lam = np.ravel(result.values[f"lambda{tag}"]) if lmi.forms else np.zeros(0)
    lam = np.maximum(lam, lmi.floors) if lam.size else lam
    return 0.5 * (X + X.T), lam


def strict_margin(M: np.ndarray) -> float:
    """How far below the acceptance line the largest eigenvalue of ``M`` is: the acceptance line is
    ``-n eps ||M||`` (n the size), so a positive value means strictly negative definite beyond
    rounding."""
    if M.size == 0:
        return math.inf
    lam = np.linalg.eigvalsh(0.5 * (M + M.T))
    tol = M.shape[0] * np.finfo(float).eps * max(1.0, float(np.abs(lam).max()))
    return float(-lam[-1] - tol)
