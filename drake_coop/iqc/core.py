"""The IQC core: the extended system (2.21)/(3.37) and its LMI (2.26)/(3.42).

For ``M`` with the uncertainty channel ``d -> v`` and the performance channel ``w -> z``, and the
multipliers ``Pi_k = Psi_k^* P_k Psi_k`` of an :class:`~drake_coop.iqc.uncertainty.Uncertainty`,
the extended system ``H`` (:func:`extended_system`) has the states ``[x; x_psi]``, inputs
``[d; w]`` and outputs ``[z_psi; z]``. The LMI (:func:`build_lmi`, re-assembled numerically by
:func:`lmi_matrix`)

    [[A'X + XA, XB], [B'X, 0]] + sum_k lambda_k [C_k D_k]' P_k [C_k D_k]
        + [C_z D_z]' [C_z D_z] - diag(0, gamma^2 I_w)  <  0

certifies ``||F_u(M, Delta)|| < gamma`` for every Delta satisfying the IQCs, under one of two
theorems (:func:`storage_psd` says which): with a norm-bound multiplier weighted ``lambda_1 > 0``
the combined multiplier has ``Pi_11 > 0`` and ``Pi_22 < 0`` and X needs no sign (Seiler 2015);
without one, only hard IQCs and ``X >= 0``. :class:`~drake_coop.iqc.certificate.RobustCertificate`
holds ``(X, lambda, gamma)`` on an extended system and re-checks the LMI and the theorem's
conditions.

The front end is :func:`drake_coop.iqc.analysis.robust_performance`; the scaled-set searches
(:mod:`drake_coop.iqc.scaled`) and the frequency-domain solver (:mod:`drake_coop.iqc.kyp`) build
on this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import DimensionError, StabilityError
from drake_coop.iqc.uncertainty import Uncertainty
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import LmiProblem, he, sym_bmat
from drake_coop.network.cooperative import CooperativeSystem

__all__ = ["LAMBDA_MIN", "SPARSE_MIN_STATES", "DEFAULT_PERFORMANCE", "analysed_system", "ExtendedSystem",
           "extended_system", "level_scaled", "lmi_matrix", "build_lmi", "clip_lambdas", "named_lambdas", "storage_psd"]

#: :func:`lmi_matrix` assembles systems of this many states and more by sparse products
SPARSE_MIN_STATES = 256
#: The lower bound on the multiplier weights that must stay strictly positive (the norm bound's).
LAMBDA_MIN = 1e-6

#: The performance channel ``(w, z)`` of a StateSpace when none is given.
DEFAULT_PERFORMANCE = ("w", "z")


def analysed_system(system, performance=None) -> tuple[StateSpace, tuple]:
    """The StateSpace an analysis works on and its performance channel.

    Parameters
    ----------
    system : StateSpace or CooperativeSystem
        A cooperative system is analysed through its lumped model ``F_L(S, A kron I)``.
    performance : (str, str), optional
        ``(w, z)``. None: the object's default, the performance groups of a CooperativeSystem
        (``system.performance``, normally ``("w1", "z1")``; the lumped model keeps them as the
        families ``w1[i]``, ``z1[i]``) and :data:`DEFAULT_PERFORMANCE` ``("w", "z")`` for a StateSpace.

    Returns
    -------
    (StateSpace, (str, str))

    Raises
    ------
    DimensionError
        If ``system`` is neither, or ``performance`` is not a pair of group names.
    """
    if isinstance(system, CooperativeSystem):
        default, system = tuple(system.performance), system.lumped()
    elif isinstance(system, StateSpace):
        default = DEFAULT_PERFORMANCE
    else:
        raise DimensionError(f"IQC analysis: the system must be a StateSpace or a CooperativeSystem, got "
                             f"{type(system).__name__}")
    if performance is None:
        return system, default
    if isinstance(performance, str) or len(tuple(performance)) != 2:
        raise DimensionError(f"IQC analysis: performance must be a pair (w_group, z_group), got {performance!r}")
    return system, tuple(str(g) for g in performance)


@dataclass
class ExtendedSystem:
    """The plant M with every atom's filter attached (2.21)/(3.37).

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        The realization: states ``[x; x_psi_1; ...]``, inputs ``[d; w]``, outputs
        ``[z_psi_1; ...; z]``.
    n_d, n_w, n_z : int
        Sizes of the uncertainty input d, the performance input w and the performance output z.
    rows : list of slice
        ``rows[k]`` is the slice of atom k's ``z_psi`` in the outputs.
    atoms : list of Atom
        The multipliers with their own weights, in the order of ``rows``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    n_d: int
    n_w: int
    n_z: int
    rows: list
    atoms: list

    @property
    def n_states(self) -> int:
        """Number of states (plant and filters)."""
        return self.A.shape[0]


def _channel(system: StateSpace, uncertainty: Uncertainty, performance):
    w_group, z_group = performance
    v_idx = system.output_index(uncertainty.v_group)
    z_idx = system.output_index(z_group)
    d_idx = system.input_index(uncertainty.d_group)
    w_idx = system.input_index(w_group)
    if not (v_idx.size and d_idx.size):
        raise DimensionError(f"robust_performance: the uncertainty channel {uncertainty.d_group!r} <- "
                             f"{uncertainty.v_group!r} is empty")
    A, B, C, D = system.A, system.B, system.C, system.D
    return A, B[:, d_idx], B[:, w_idx], C[v_idx], C[z_idx], D[np.ix_(v_idx, d_idx)], D[np.ix_(v_idx, w_idx)], \
        D[np.ix_(z_idx, d_idx)], D[np.ix_(z_idx, w_idx)]


def extended_system(system: StateSpace, uncertainty: Uncertainty, performance=None,
                    v_scale: float = 1.0) -> ExtendedSystem:
    """The extended system (2.21)/(3.37) of ``system`` with the filters of ``uncertainty``.

    Parameters
    ----------
    system : StateSpace or CooperativeSystem
        With the channel groups of ``uncertainty`` and the performance groups (a cooperative
        system: its lumped model).
    uncertainty : Uncertainty
        The channel ``d <- v`` and its multipliers.
    performance : (str, str), optional
        ``(w, z)``: the performance input and output groups; None: the object's default
        (:func:`analysed_system`).
    v_scale : float
        Multiplies v before the filters (``1 / gamma`` for the scaled set (2.20)).

    Returns
    -------
    ExtendedSystem

    Examples
    --------
    >>> from drake_coop.iqc import NormBound
    >>> M = StateSpace([[-1.0]], [[1.0, 1.0]], [[0.5], [1.0]], inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    >>> ext = extended_system(M, Uncertainty(("d", "v"), [NormBound()]), ("w", "z"))
    >>> ext.n_states, ext.n_d, ext.n_w, ext.n_z
    (1, 1, 1, 1)
    """
    system, performance = analysed_system(system, performance)
    A, Bd, Bw, Cv, Cz, Dvd, Dvw, Dzd, Dzw = _channel(system, uncertainty, performance)
    n, nd, nw = A.shape[0], Bd.shape[1], Bw.shape[1]
    nv, nz = Cv.shape[0], Cz.shape[0]
    atoms = uncertainty.atoms(nv, nd)
    ncol = n + sum(a.psi.n_states for a in atoms)
    Afull = np.zeros((ncol, ncol))
    Afull[:n, :n] = A
    rowsB = [np.hstack([Bd, Bw])]
    C_rows, D_rows, rows = [], [], []
    off = n
    r = 0
    for at in atoms:
        ps = at.psi
        kv, kd = at.v_index, at.d_index
        Bv, Bdd = ps.B[:, :kv.size], ps.B[:, kv.size:]
        Dv, Ddd = ps.D[:, :kv.size], ps.D[:, kv.size:]
        # v_k = s * (Cv x + Dvd d + Dvw w)[kv],  d_k = d[kd]
        Sd = np.zeros((kd.size, nd))
        Sd[np.arange(kd.size), kd] = 1.0
        Cvk, Dvdk, Dvwk = v_scale * Cv[kv], v_scale * Dvd[kv], v_scale * Dvw[kv]
        Afull[off:off + ps.n_states, :n] = Bv @ Cvk
        Afull[off:off + ps.n_states, off:off + ps.n_states] = ps.A
        rowsB.append(np.hstack([Bv @ Dvdk + Bdd @ Sd, Bv @ Dvwk]))
        Ck = np.zeros((ps.n_outputs, ncol))
        Ck[:, :n] = Dv @ Cvk
        Ck[:, off:off + ps.n_states] = ps.C
        C_rows.append(Ck)
        D_rows.append(np.hstack([Dv @ Dvdk + Ddd @ Sd, Dv @ Dvwk]))
        rows.append(slice(r, r + ps.n_outputs))
        r += ps.n_outputs
        off += ps.n_states
    Bfull = np.vstack(rowsB)
    Cz_full = np.hstack([Cz, np.zeros((nz, ncol - n))])
    Cfull = np.vstack(C_rows + [Cz_full])
    Dfull = np.vstack(D_rows + [np.hstack([Dzd, Dzw])])
    return ExtendedSystem(Afull, Bfull, Cfull, Dfull, nd, nw, nz, rows, atoms)


def level_scaled(ext: ExtendedSystem, gamma: float, unit_rows: int = 0) -> ExtendedSystem:
    """(2.26) divided through by gamma^2: the performance outputs (but the last ``unit_rows``)
    over gamma, so that the scaled-set level gamma is the LMI at level one."""
    if not ext.n_z:
        return ext
    sc = np.ones(ext.C.shape[0])
    sc[ext.C.shape[0] - ext.n_z:ext.C.shape[0] - unit_rows] = 1.0 / gamma
    return ExtendedSystem(ext.A, ext.B, ext.C * sc[:, None], ext.D * sc[:, None], ext.n_d, ext.n_w, ext.n_z,
                          ext.rows, ext.atoms)


def _performance_rows(ext: ExtendedSystem) -> np.ndarray:
    n, m = ext.A.shape[0], ext.B.shape[1]
    nz = ext.n_z
    return np.hstack([ext.C[-nz:], ext.D[-nz:]]) if nz else np.zeros((0, n + m))


def lmi_matrix(ext: ExtendedSystem, X, lambdas, gamma2: float) -> np.ndarray:
    """The LMI matrix at numeric ``(X, lambda, gamma^2)``, assembled from the realization (the
    certificate's independent re-assembly, not the solver's data).

    Parameters
    ----------
    ext : ExtendedSystem
    X : numpy.ndarray
        Storage, ``n x n`` (``n = ext.n_states``).
    lambdas : sequence of float
        One weight per atom.
    gamma2 : float
        The level squared.

    Returns
    -------
    numpy.ndarray
        The symmetric ``(n + n_d + n_w)``-square matrix; negative definite certifies the level.
    """
    A, B, C, D = ext.A, ext.B, ext.C, ext.D
    n = A.shape[0]
    m = B.shape[1]
    # the output weights: lambda_k P_k on atom k's rows, I on the performance rows; one product with [C D]
    W = np.zeros((C.shape[0], C.shape[0]))
    for lam, sl, at in zip(lambdas, ext.rows, ext.atoms):
        W[sl, sl] += lam * at.P
    if ext.n_z:
        W[C.shape[0] - ext.n_z:, C.shape[0] - ext.n_z:] += np.eye(ext.n_z)
    CD = np.hstack([C, D])
    # large loops (a team's lumped loop: block-sparse A, block-diagonal X) by sparse products
    mat = (lambda M_: sp.csr_matrix(M_)) if n >= SPARSE_MIN_STATES else (lambda M_: M_)
    dense = (lambda M_: M_.toarray()) if n >= SPARSE_MIN_STATES else (lambda M_: M_)
    As, Xs, CDs = mat(A), mat(np.asarray(X, dtype=float)), mat(CD)
    M = np.zeros((n + m, n + m))
    M[:n, :n] = dense(As.T @ Xs + Xs @ As)
    M[:n, n:] = dense(Xs @ mat(B))
    M[n:, :n] = dense(mat(B).T @ Xs)
    M += dense(CDs.T @ mat(W) @ CDs)
    M[n + ext.n_d:, n + ext.n_d:] -= gamma2 * np.eye(ext.n_w)
    return 0.5 * (M + M.T)


def build_lmi(ext: ExtendedSystem, gamma2: float | None = None, margin: float = 0.0, x_psd: bool = False,
              unit_rows: int = 0, margin_var: bool = False) -> LmiProblem:
    """The LMI problem of the module docstring over ``(X, lambda_k[, gamma2][, t])``.

    Parameters
    ----------
    ext : ExtendedSystem
    gamma2 : float, optional
        The level squared; None makes ``gamma2`` a decision variable, minimized.
    margin : float
        Strictness margin, relative to the scale of the LMI's constant term.
    x_psd : bool
        Add ``X >= 0`` (hard IQCs without a norm bound, :func:`storage_psd`).
    unit_rows : int
        The last ``unit_rows`` performance outputs are at level one beside the inputs (a mixed
        supply ``|z_a|^2 - gamma^2 (|w|^2 - |z_b|^2)`` after multiplying through by gamma^2):
        with gamma2 a variable their quadratic form is scaled by it with the inputs'.
    margin_var : bool
        With a fixed gamma2: the margin is a variable ``t <= 1`` (maximized) in ``F + t s I <= 0``,
        ``s`` the LMI's scale, instead of the constant ``margin``.

    Returns
    -------
    LmiProblem
        Variables ``X``, ``lambda0 ..``, and ``gamma2`` / ``t`` as chosen.
    """
    n, m = ext.A.shape[0], ext.B.shape[1]
    prob = LmiProblem("iqc robust performance")
    X = prob.symmetric(n, "X")
    if x_psd:
        prob.add_lmi(X, ">=", margin=1e-9, name="X psd (hard IQCs)")
    lams = [prob.scalar(f"lambda{k}") for k in range(len(ext.atoms))]
    C, D = ext.C, ext.D
    nz = ext.n_z
    CDz = _performance_rows(ext)
    if unit_rows and gamma2 is None:
        CDu, CDz = CDz[nz - unit_rows:], CDz[:nz - unit_rows]
    const = CDz.T @ CDz
    F = sym_bmat([[he(X @ ext.A), X @ ext.B], [None, np.zeros((m, m))]]) + const
    for lam, sl, at in zip(lams, ext.rows, ext.atoms):
        CD = np.hstack([C[sl], D[sl]])
        F = F + lam * (CD.T @ at.P @ CD)
        prob.add_linear(lam, ">=", LAMBDA_MIN if at.requires_positive else 0.0, name=f"{at.name} weight")
    Ew = np.zeros((n + m, n + m))
    Ew[n + ext.n_d:, n + ext.n_d:] = np.eye(ext.n_w)
    if unit_rows and gamma2 is None:
        Ew = Ew - CDu.T @ CDu
    if gamma2 is None:
        g = prob.scalar("gamma2")
        F = F - g * Ew
        prob.minimize(g)
    else:
        F = F - gamma2 * Ew
    scale = max(1.0, float(np.abs(const).max()) if const.size else 1.0)
    if margin_var and gamma2 is not None:
        t = prob.scalar("t")
        prob.add_lmi(F + (scale * t) * np.eye(n + m), "<=", name="iqc, margin t")
        prob.add_linear(t, "<=", 1.0, name="t <= 1")
        prob.minimize(-1.0 * t)
    else:
        prob.add_lmi(F, "<=", margin=margin * scale, name="iqc")
    return prob


def clip_lambdas(ext: ExtendedSystem, lam) -> np.ndarray:
    """The weights ``lam`` clipped to their bounds (``LAMBDA_MIN`` for the atoms that need a
    positive weight, else 0).

    Solvers meet ``lambda >= 0`` only to their tolerance (-1e-10 is common); the certificate then
    re-checks the LMI with exactly the clipped values.
    """
    lam = np.asarray(lam, dtype=float)
    lo = np.array([LAMBDA_MIN if a.requires_positive else 0.0 for a in ext.atoms])
    return np.maximum(lam, lo)


def named_lambdas(ext: ExtendedSystem, lam) -> dict:
    """``{atom name: weight}`` for the weights ``lam`` of ``ext``'s atoms."""
    return {at.name: float(l) for at, l in zip(ext.atoms, lam)}


def storage_psd(system: StateSpace, uncertainty: Uncertainty) -> bool:
    """Which theorem certifies the LMI of ``system`` with ``uncertainty``: whether X >= 0 is needed.

    * False, X of any sign (Seiler 2015): there is a norm-bound multiplier (its weight
      ``lambda_1 >= LAMBDA_MIN > 0``) and every other one has ``Pi_11 >= 0`` and ``Pi_22 <= 0``
      at every frequency (:attr:`~drake_coop.iqc.multiplier.Multiplier.semidefinite_blocks`), so
      the combined multiplier has ``Pi_11 > 0`` and ``Pi_22 < 0`` whatever the weights.
    * True, ``X >= 0`` imposed (a dissipation inequality with hard IQCs): otherwise, when every
      multiplier gives a hard IQC -- e.g. ``Sector(alpha, beta)`` with ``alpha beta > 0``
      (``Pi_11 = -2 alpha beta < 0``) beside a norm bound whose weight may sit at its floor.

    The certificate re-checks the conditions of the theorem chosen
    (:meth:`~drake_coop.iqc.certificate.RobustCertificate.conditions`).

    Raises
    ------
    StabilityError
        If ``system`` is not stable (IQC analysis needs a stable M).
    DimensionError
        When neither applies: soft IQCs without a norm bound, or beside a multiplier whose
        ``Pi_11`` may be negative.
    """
    if not system.is_stable():
        raise StabilityError(f"robust_performance: the nominal system {system.name or ''} is not stable "
                             f"(max Re pole {np.max(system.poles().real):.3g}); IQC analysis needs a stable M")
    ms = uncertainty.multipliers
    if any(m.requires_positive for m in ms) and all(m.requires_positive or m.semidefinite_blocks for m in ms):
        return False
    soft = [m.name for m in ms if not m.hard]
    if soft:
        indefinite = [m.name for m in ms if not (m.requires_positive or m.semidefinite_blocks)]
        why = (f"beside {indefinite}, whose Pi_11 can be negative" if indefinite and any(m.requires_positive for m in ms)
               else "without a NormBound beside them (lambda_1 > 0 gives Pi_11 > 0)")
        raise DimensionError(f"robust_performance: no theorem covers the soft IQCs {soft} {why}; X >= 0 needs hard "
                             "IQCs, X of any sign needs Pi_11 > 0 and Pi_22 < 0")
    return True
