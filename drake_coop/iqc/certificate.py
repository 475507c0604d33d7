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
from drake_coop.lmi.certificate import definiteness

__all__ = ["RobustCertificate", "combined_multiplier", "popov_positive", "combined_blocks_definite"]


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
    n = A.shape[0]
    out = []
    for w in omegas:
        H = D + (C @ np.linalg.solve(1j * w * np.eye(n) - A, B) if n else 0.0)
        V = np.conj(H).T @ P @ H
        out.append(0.5 * (V + np.conj(V).T))
    return np.array(out)


def _min_eig_ok(V) -> bool:
    """Hermitian V > 0 beyond rounding (through its real embedding's margin)."""
    ev = np.linalg.eigvalsh(V)
    return bool(ev[0] > V.shape[0] * np.finfo(float).eps * max(abs(ev[0]), abs(ev[-1])))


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
    return all(_min_eig_ok(V) for V in _popov_value(A, B, C, D, P, omegas))


def combined_blocks_definite(ext: ExtendedSystem, lambdas) -> tuple[bool, bool]:
    """``(Pi_11 > 0, Pi_22 < 0)`` at every frequency for the combined multiplier of ``ext``'s atoms
    weighted by ``lambdas`` (:func:`popov_positive` on the v columns, and on the d columns of -P)."""
    A, B, C, D, P, n_v = combined_multiplier(ext, lambdas)
    pos11 = popov_positive(A, B[:, :n_v], C, D[:, :n_v], P)
    neg22 = popov_positive(A, B[:, n_v:], C, D[:, n_v:], -P)
    return pos11, neg22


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
    """

    ext: ExtendedSystem = field(repr=False)
    X: np.ndarray = field(repr=False)
    lambdas: np.ndarray
    gamma: float
    lmi_level: float | None = None
    x_psd: bool = False

    def matrix(self) -> np.ndarray:
        """The LMI matrix at the certificate (:func:`~drake_coop.iqc.core.lmi_matrix`)."""
        level = self.gamma if self.lmi_level is None else self.lmi_level
        return lmi_matrix(self.ext, self.X, self.lambdas, level**2)

    def max_eig(self) -> float:
        """The largest eigenvalue of the LMI matrix (negative: the LMI holds)."""
        return float(np.linalg.eigvalsh(self.matrix())[-1])

    def conditions(self) -> dict:
        """Every condition of the certificate's theorem by name (module docstring), each a bool."""
        lam = np.asarray(self.lambdas, dtype=float)
        out = {"lambdas": bool(np.all(lam >= 0) and all(
            l > 0 for l, a in zip(lam, self.ext.atoms) if a.requires_positive)),
            "stable": bool(np.all(np.linalg.eigvals(self.ext.A).real < 0)) if self.ext.n_states else True,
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
        plant states; the filters' states unchanged): the extended system ``(T_f A T_f^-1, T_f B,
        C T_f^-1, D)`` with ``T_f = blkdiag(T, I)``, and ``X -> T_f^-T X T_f^-1``. A diagonal T of
        powers of two (:func:`drake_coop.linear.balance_states`) maps the realization exactly.
        """
        T = np.asarray(T, dtype=float)
        n = T.shape[0]
        N = self.ext.n_states
        Tf = sla.block_diag(T, np.eye(N - n))
        if np.allclose(T, np.diag(np.diag(T)), rtol=0.0, atol=0.0):
            t = np.diag(Tf)
            A, B, C = self.ext.A * t[:, None] / t[None, :], self.ext.B * t[:, None], self.ext.C / t[None, :]
            X = self.X / t[:, None] / t[None, :]
        else:
            Ti = np.linalg.inv(Tf)
            A, B, C = Tf @ self.ext.A @ Ti, Tf @ self.ext.B, self.ext.C @ Ti
            X = Ti.T @ self.X @ Ti
        ext = dataclasses.replace(self.ext, A=A, B=B, C=C)
        return dataclasses.replace(self, ext=ext, X=0.5 * (X + X.T))
