"""The certificate of an IQC analysis: storage, multiplier weights and level on an extended system.

:class:`RobustCertificate` holds ``(X, lambda, gamma)`` for the LMI of :mod:`drake_coop.iqc.core`
and :meth:`RobustCertificate.verify` re-checks, independently of any solver, every condition of
the theorem it stands for (:meth:`RobustCertificate.conditions` names them):

* the LMI negative definite beyond the rounding margin ``n eps ||M||``
  (:mod:`drake_coop.lmi.certificate`), every weight ``lambda_k >= 0`` and those of norm bounds
  ``> 0``, the extended system (plant and filters) Hurwitz;
* storage without sign (Seiler 2015): the combined multiplier ``Pi = sum_k lambda_k Pi_k`` has
  ``Pi_11(jw) > 0`` and ``Pi_22(jw) < 0`` at every ``w`` in ``[0, inf]``
  (:func:`combined_blocks_definite`);
* storage ``X >= 0`` (a dissipation inequality with hard IQCs): X positive semidefinite beyond
  rounding and every multiplier's IQC hard.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from drake_coop.iqc.core import ExtendedSystem, lmi_matrix
from drake_coop.linear.spectrum import block_eigvals
from drake_coop.lmi.certificate import definiteness

__all__ = ["RobustCertificate", "combined_multiplier", "popov_positive", "combined_blocks_definite",
           "channel_components"]


def combined_multiplier(ext: ExtendedSystem, lambdas):
    """A realization of the combined multiplier ``Pi = Psi^* P Psi`` on the channel ``[v; d]``.

    Returns
    -------
    (A, B, C, D, P, n_v)
        ``Psi = C (sI - A)^-1 B + D`` stacks every atom's filter on the whole channel (its inputs
        ``[v; d]``, ``n_v + n_d`` of them), ``P = blkdiag(lambda_k P_k)``.
    """
    n_v = 1 + max(int(np.max(at.v_index)) for at in ext.atoms)
    n_d = ext.n_d
    As, Bs, Cs, Ds, Ps = [], [], [], [], []
    for lam, at in zip(lambdas, ext.atoms):
        ps = at.psi
        sel = np.zeros((at.v_index.size + at.d_index.size, n_v + n_d))
        sel[np.arange(at.v_index.size), at.v_index] = 1.0
        sel[at.v_index.size + np.arange(at.d_index.size), n_v + at.d_index] = 1.0
        As.append(ps.A)
        Bs.append(ps.B @ sel)
        Cs.append(ps.C)
        Ds.append(ps.D @ sel)
        Ps.append(float(lam) * at.P)
    A = sla.block_diag(*As) if As else np.zeros((0, 0))
    B = np.vstack(Bs)
    C = sla.block_diag(*Cs)
    D = np.vstack(Ds)
    return A, B, C, D, sla.block_diag(*Ps), n_v


def _popov_value(A, B, C, D, P, omegas) -> np.ndarray:
    """``Psi(jw)^* P Psi(jw)`` (Hermitian part) stacked over ``omegas``: one batched solve."""
    n = A.shape[0]
    omegas = np.asarray(omegas, dtype=float)
    H = np.broadcast_to(D, (omegas.size,) + D.shape).astype(complex)
    if n and omegas.size:
        Z = 1j * omegas[:, None, None] * np.eye(n) - A
        H = H + C @ np.linalg.solve(Z, np.broadcast_to(B, (omegas.size,) + B.shape).astype(complex))
    V = np.conj(np.swapaxes(H, 1, 2)) @ P @ H
    return 0.5 * (V + np.conj(np.swapaxes(V, 1, 2)))


def _min_eig_ok(V) -> np.ndarray:
    """Each Hermitian ``V[i] > 0`` beyond rounding (through its real embedding's margin)."""
    ev = np.linalg.eigvalsh(V)
    return ev[:, 0] > V.shape[-1] * np.finfo(float).eps * np.maximum(np.abs(ev[:, 0]), np.abs(ev[:, -1]))


def popov_positive(A, B, C, D, P, n_grid: int = 200) -> bool:
    """``Phi(jw) = Psi(jw)^* P Psi(jw) > 0`` for every ``w`` in ``[0, inf]``, ``Psi = C (sI - A)^-1 B + D``
    with A Hurwitz.

    What is checked: ``Phi(inf) = D' P D > 0`` beyond rounding; then ``Phi`` is singular at some
    finite ``w`` exactly when ``jw`` is an eigenvalue of the Hamiltonian of the Popov function
    (``Q = C' P C``, ``S = C' P D``, ``R = D' P D``), so no eigenvalue within ``1e-8 |lambda|``
    of the imaginary axis proves the claim (continuity from ``w = inf``). Near-imaginary
    eigenvalues are not taken on trust either way: ``Phi`` must be positive definite beyond
    rounding at their frequencies, at ``w = 0`` and on ``n_grid`` log-spaced frequencies around
    A's eigenvalues (sampling can only refuse). A static ``Psi`` (no states) is ``R`` itself.
    """
    A, B, C, D, P = (np.asarray(M, dtype=float) for M in (A, B, C, D, P))
    Q, S, R = C.T @ P @ C, C.T @ P @ D, D.T @ P @ D
    R = 0.5 * (R + R.T)
    if not definiteness(R).positive:
        return False
    n = A.shape[0]
    if n == 0:
        return True
    Ri = np.linalg.inv(R)
    Ac = A - B @ Ri @ S.T
    Ham = np.block([[Ac, -B @ Ri @ B.T], [-(Q - S @ Ri @ S.T), -Ac.T]])
    ev = np.linalg.eigvals(Ham)
    near = np.abs(ev.real) <= 1e-8 * np.maximum(1.0, np.abs(ev))
    mag = np.abs(np.linalg.eigvals(A))
    mag = mag[mag > 1e-12] if np.any(mag > 1e-12) else np.array([1.0])
    grid = np.geomspace(mag.min() / 1e3, mag.max() * 1e3, n_grid)
    omegas = np.concatenate([[0.0], np.abs(ev.imag[near]), grid])
    return bool(np.all(_min_eig_ok(_popov_value(A, B, C, D, P, omegas))))


def channel_components(index_sets, n: int) -> list[np.ndarray] | None:
    """The atoms grouped by the channels they share: atoms whose index sets (into ``n`` channels)
    intersect, directly or through others, are one group. Returns the groups (arrays of atom
    numbers, atoms with empty sets left out), or None when some channel is in no atom's set."""
    parent = list(range(len(index_sets)))

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    owner = {}
    for k, idx in enumerate(index_sets):
        for i in np.asarray(idx, dtype=int).ravel():
            if i in owner:
                parent[root(k)] = root(owner[i])
            else:
                owner[i] = k
    if len(owner) < n:
        return None
    groups = {}
    for k, idx in enumerate(index_sets):
        if np.asarray(idx).size:
            groups.setdefault(root(k), []).append(k)
    return [np.array(g) for g in groups.values()]


def _side_multiplier(ext: ExtendedSystem, lambdas, atoms, side: str):
    """``(A, B, C, D, P)`` of the combined multiplier of ``atoms`` on the columns of one side (``"v"``
    or ``"d"``) of the channel, restricted to the channels those atoms act on (local numbering)."""
    index = [getattr(ext.atoms[k], f"{side}_index") for k in atoms]
    chans = np.unique(np.concatenate([np.asarray(i, dtype=int).ravel() for i in index]))
    local = {int(c): j for j, c in enumerate(chans)}
    As, Bs, Cs, Ds, Ps = [], [], [], [], []
    for k, idx in zip(atoms, index):
        at = ext.atoms[k]
        ps = at.psi
        nv = at.v_index.size
        sel = np.zeros((nv + at.d_index.size, chans.size))
        rows = np.arange(np.asarray(idx).size) + (0 if side == "v" else nv)
        sel[rows, [local[int(c)] for c in np.asarray(idx, dtype=int).ravel()]] = 1.0
        As.append(ps.A)
        Bs.append(ps.B @ sel)
        Cs.append(ps.C)
        Ds.append(ps.D @ sel)
        Ps.append(float(lambdas[k]) * at.P)
    return sla.block_diag(*As), np.vstack(Bs), sla.block_diag(*Cs), np.vstack(Ds), sla.block_diag(*Ps)


def combined_blocks_definite(ext: ExtendedSystem, lambdas) -> tuple[bool, bool]:
    """``(Pi_11 > 0, Pi_22 < 0)`` at every frequency for the combined multiplier of ``ext``'s atoms
    weighted by ``lambdas`` (:func:`popov_positive` on the v columns, and on the d columns of -P).

    ``Pi_11`` is the sum of each atom's term on its own v channels, so it is block diagonal by the
    groups of atoms that share channels (:func:`channel_components`; the agents of a lumped loop,
    each with its own uncertainty): it is positive definite exactly when every group's block is,
    and each distinct block (the same filters and weighted ``P``) is tested once. The same holds
    for ``Pi_22`` on the d channels. A channel no atom acts on has a zero block: not definite."""
    lam = np.asarray(lambdas, dtype=float)
    out = []
    for side, n, sign in (("v", 1 + max(int(np.max(at.v_index)) for at in ext.atoms), 1.0), ("d", ext.n_d, -1.0)):
        groups = channel_components([getattr(at, f"{side}_index") for at in ext.atoms], n)
        ok, seen = groups is not None, {}
        for g in groups or []:
            A, B, C, D, P = _side_multiplier(ext, lam, g, side)
            key = b"".join(np.ascontiguousarray(M).tobytes() + bytes(str(M.shape), "ascii") for M in (A, B, C, D, P))
            if key not in seen:
                seen[key] = popov_positive(A, B, C, D, sign * P)
            if not seen[key]:
                ok = False
                break
        out.append(ok)
    return out[0], out[1]


@dataclass
class RobustCertificate:
    """Storage X, multiplier weights and level on an extended system; :meth:`verify` re-checks.

    Attributes
    ----------
    ext : ExtendedSystem
        The system the LMI is written for.
    X : numpy.ndarray
        Storage.
    lambdas : numpy.ndarray
        One weight per atom of ``ext``.
    gamma : float
        The certified level.
    lmi_level : float, optional
        For the scaled notion the extended system already carries ``v / gamma`` and
        ``z / gamma`` (2.26) and the LMI is checked at level one; None: the LMI level is gamma.
    x_psd : bool
        Which theorem: True, ``X >= 0`` with hard IQCs; False, X of any sign with the combined
        multiplier's ``Pi_11 > 0``, ``Pi_22 < 0`` (module docstring).
    T : numpy.ndarray, optional
        A similarity of the plant states, ``x = T x~``, into the coordinates where the LMI is
        checked (X is in those); ``ext`` is then the reported system's and :meth:`checked_ext`
        recomputes the checked one from it. None: X is in ``ext``'s own coordinates.
    """

    ext: ExtendedSystem = field(repr=False)
    X: np.ndarray = field(repr=False)
    lambdas: np.ndarray
    gamma: float
    lmi_level: float | None = None
    x_psd: bool = False
    T: np.ndarray | None = field(default=None, repr=False)

    def checked_ext(self) -> ExtendedSystem:
        """``ext`` in the coordinates of X: ``(T_f^-1 A T_f, T_f^-1 B, C T_f, D)``, ``T_f = blkdiag(T, I)``
        (exact for a diagonal T of powers of two, by solves otherwise)."""
        if self.T is None:
            return self.ext
        return _transformed(self.ext, np.linalg.inv(self.T) if not _is_diagonal(self.T) else
                            np.diag(1.0 / np.diag(self.T)))

    def matrix(self) -> np.ndarray:
        """The LMI matrix at the certificate (:func:`~drake_coop.iqc.core.lmi_matrix`)."""
        level = self.gamma if self.lmi_level is None else self.lmi_level
        return lmi_matrix(self.checked_ext(), self.X, self.lambdas, level**2)

    def max_eig(self) -> float:
        """The largest eigenvalue of the LMI matrix (negative: the LMI holds)."""
        return float(np.linalg.eigvalsh(self.matrix())[-1])

    def conditions(self) -> dict:
        """Every condition of the certificate's theorem by name (module docstring), each a bool."""
        lam = np.asarray(self.lambdas, dtype=float)
        out = {"lambdas": bool(np.all(lam >= 0) and all(
            l > 0 for l, a in zip(lam, self.ext.atoms) if a.requires_positive)),
            "stable": bool(np.all(block_eigvals(self.ext.A).real < 0)) if self.ext.n_states else True,
            "lmi": definiteness(self.matrix()).negative}
        if self.x_psd:
            d = definiteness(self.X)
            out["X >= 0"] = bool(d.min_eig >= d.margin) if self.X.size else True
            out["hard IQCs"] = all(a.source.hard for a in self.ext.atoms)
        else:
            out["Pi_11 > 0"], out["Pi_22 < 0"] = combined_blocks_definite(self.ext, lam)
        return out

    def verify(self) -> bool:
        """Every condition of :meth:`conditions` holds."""
        c = self.conditions()
        return bool(all(c.values()))

    def similar(self, T: np.ndarray) -> "RobustCertificate":
        """The certificate for the plant whose states are ``x = T x_c`` (``x_c`` this certificate's
        plant states; the filters' states unchanged): ``ext`` becomes that plant's extended system
        ``(T_f A T_f^-1, T_f B, C T_f^-1, D)``, ``T_f = blkdiag(T, I)``, and the LMI is still checked
        in this certificate's coordinates, recomputed from it (:meth:`checked_ext`). A diagonal T
        of powers of two (:func:`drake_coop.linear.balance_states`) maps the realization exactly."""
        T = np.asarray(T, dtype=float)
        return dataclasses.replace(self, ext=_transformed(self.ext, T),
                                   T=T if self.T is None else T @ self.T)


def _is_diagonal(T) -> bool:
    return bool(np.array_equal(T, np.diag(np.diag(T))))


def _transformed(ext: ExtendedSystem, T: np.ndarray) -> ExtendedSystem:
    """``ext`` with plant states ``x' = T x``: ``(T_f A T_f^-1, T_f B, C T_f^-1, D)``."""
    n, N = T.shape[0], ext.n_states
    if _is_diagonal(T):
        t = np.r_[np.diag(T), np.ones(N - n)]
        return dataclasses.replace(ext, A=ext.A * t[:, None] / t[None, :], B=ext.B * t[:, None],
                                   C=ext.C / t[None, :])
    Tf = sla.block_diag(T, np.eye(N - n))
    return dataclasses.replace(ext, A=Tf @ np.linalg.solve(Tf.T, ext.A.T).T, B=Tf @ ext.B,
                               C=np.linalg.solve(Tf.T, ext.C.T).T)
