"""Certified H-infinity bounds by the bounded real lemma, (3.5) / (3.9).

For a stable ``(A, B, C, D)``, ``||G||_inf < gamma`` iff some X satisfies

    [[A'X + XA + C'C, XB + C'D], [B'X + D'C, D'D - gamma^2 I]] < 0,

an LMI in (X, gamma^2) (the dissertation's (3.9) with the output term kept outside the Schur
complement, which keeps the LMI one block smaller). When A is Hurwitz the cone X >= 0 is implied
and dropped by default (NOTES.md: 3.5x faster at 68 states).

Solvers stop about 1e-7 short of the boundary, so the returned ``gamma`` is *certified*: it is
``gamma_solver * (1 + backoff)``, and the LMI is re-checked there with eigenvalues below zero by
more than the rounding margin (:mod:`drake_coop.lmi.certificate`). If the solver's X is not strictly feasible at that level, X is moved into the
interior along the Lyapunov solution P (A'P + PA = -I), which lowers the (1,1) block while the
backed-off gamma pays for the coupling term.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from drake_coop.errors import CertificateError, StabilityError
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi.affine import he, sym_bmat
from drake_coop.lmi.certificate import definiteness
from drake_coop.lmi.problem import LmiProblem
from drake_coop.lmi.solver import LmiResult, SolveOptions

__all__ = ["hinf_bound", "HinfBound", "HinfCertificate", "RateCertificate", "bounded_real_matrix"]


def bounded_real_matrix(A, B, C, D, X, gamma) -> np.ndarray:
    """The bounded-real matrix at numeric (X, gamma); negative definite certifies ||G|| < gamma."""
    m = B.shape[1]
    return np.block([[A.T @ X + X @ A + C.T @ C, X @ B + C.T @ D],
                     [B.T @ X + D.T @ C, D.T @ D - gamma**2 * np.eye(m)]])


class _Similar:
    """A realization ``(A, B, C, D)`` -- the system a certificate is reported for -- and an optional
    similarity ``x = T x~``: the inequality is checked on ``(T^-1 A T, T^-1 B, C T, D)``, which
    :meth:`realization` computes from the reported matrices every time (by solves with T, so the
    checked realization is the reported one up to ``cond(T) * eps``)."""

    def realization(self):
        """``(A~, B~, C~, D)``: the reported realization in the certificate's coordinates."""
        if self.T is None:
            return self.A, self.B, self.C, self.D
        T = np.asarray(self.T, dtype=float)
        return np.linalg.solve(T, self.A @ T), np.linalg.solve(T, self.B), self.C @ T, self.D

    def for_realization(self, A, B, C, D, P):
        """The same certificate for the realization ``(A, B, C, D)`` whose states are ``x0 = P x``
        (x the states of this certificate's reported realization): ``T`` becomes ``P T``."""
        T = np.asarray(P, dtype=float) if self.T is None else np.asarray(P, dtype=float) @ self.T
        return dataclasses.replace(self, A=np.asarray(A, float), B=np.asarray(B, float), C=np.asarray(C, float),
                                   D=np.asarray(D, float), T=T)


@dataclass
class HinfCertificate(_Similar):
    """Storage X and level gamma of the bounded-real LMI of ``(A, B, C, D)``; :meth:`verify`
    recomputes the LMI's eigenvalues.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        The realization the certificate is for (e.g. ``HinfSynthesis.closed_loop``).
    X : numpy.ndarray
        Storage, in the coordinates ``x = T x~`` when ``T`` is given.
    gamma : float
        The certified level.
    T : numpy.ndarray, optional
        State similarity into the coordinates where the LMI is checked (a balancing, the
        coordinates where the synthesis storage is the identity); None: the realization's own.
    """

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    X: np.ndarray = field(repr=False)
    gamma: float = math.inf
    T: np.ndarray | None = field(default=None, repr=False)

    def matrix(self) -> np.ndarray:
        """The bounded-real matrix at the certificate."""
        M = bounded_real_matrix(*self.realization(), self.X, self.gamma)
        return 0.5 * (M + M.T)

    def max_eig(self) -> float:
        return float(np.linalg.eigvalsh(self.matrix())[-1])

    def min_eig_X(self) -> float:
        return float(np.linalg.eigvalsh(0.5 * (self.X + self.X.T))[0]) if self.X.size else math.inf

    def verify(self) -> bool:
        """The LMI matrix negative definite and X positive definite, both beyond the rounding
        margin of :func:`drake_coop.lmi.certificate.acceptance_margin`."""
        return bool(definiteness(self.matrix()).negative and definiteness(self.X).positive)


@dataclass
class RateCertificate(_Similar):
    """The bounded-real LMI with a time-varying storage (a grid point of an LPV synthesis with
    parameter-dependent storage), checked in the coordinates where the storage is the identity.

    ``(A, B, C, D)`` is the reported system and ``T`` the similarity into those coordinates (None:
    they are the realization's own, as in :class:`HinfCertificate`); ``rate_terms`` the storage's
    derivative ``X^-1/2 dX X^-1/2`` there at each vertex of the rate box. :meth:`verify` re-checks
    ``A' X + X A + rate + C'C ... < 0`` at ``X = gamma I`` for every vertex (the dissipation
    inequality along every admissible parameter rate), beyond the rounding margin."""

    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    rate_terms: list = field(repr=False)
    gamma: float = math.inf
    T: np.ndarray | None = field(default=None, repr=False)

    def matrices(self) -> list:
        """The bounded-real matrix at every rate vertex."""
        A, B, C, D = self.realization()
        n = A.shape[0]
        M0 = bounded_real_matrix(A, B, C, D, self.gamma * np.eye(n), self.gamma)
        out = []
        for Tr in self.rate_terms or [np.zeros((n, n))]:
            M = M0.copy()
            M[:n, :n] += self.gamma * Tr
            out.append(0.5 * (M + M.T))
        return out

    def max_eig(self) -> float:
        return max(float(np.linalg.eigvalsh(M)[-1]) for M in self.matrices())

    def verify(self) -> bool:
        return bool(all(definiteness(M).negative for M in self.matrices()))


@dataclass
class HinfBound:
    """``gamma``: certified bound (verified strictly); ``gamma_solver``: the solver's value."""

    gamma: float
    gamma_solver: float
    certificate: HinfCertificate
    lmi: LmiResult = field(repr=False)
    backoff: float = 0.0
    repaired: bool = False

    @property
    def X(self):
        return self.certificate.X

    def stats(self) -> dict:
        return {**self.lmi.stats(), "gamma": self.gamma, "gamma_solver": self.gamma_solver,
                "backoff": self.backoff, "repaired": self.repaired,
                "certificate_max_eig": self.certificate.max_eig()}


def hinf_bound(sys: StateSpace, outputs=None, inputs=None, *, options: SolveOptions | None = None,
               enforce_x_psd: bool | None = None, backoff: float = 1e-6) -> HinfBound:
    """Certified bound on ||sys[outputs, inputs]||_inf from the bounded real lemma.

    Examples
    --------
    >>> G = StateSpace([[-1.0]], [[1.0]], [[1.0]])
    >>> r = hinf_bound(G)
    >>> 1.0 <= r.gamma < 1.0001 and r.certificate.verify()
    True
    """
    G = sys.subsystem(outputs, inputs) if (outputs is not None or inputs is not None) else sys
    A, B, C, D = G.A, G.B, G.C, G.D
    n, m = A.shape[0], B.shape[1]
    if not G.is_stable():
        raise StabilityError(f"hinf_bound: system {G.name or ''} is not stable (max Re pole "
                             f"{np.max(G.poles().real):.3g}); its H-inf norm is infinite")
    prob = LmiProblem("bounded real")
    X = prob.symmetric(n, "X") if n else None
    g = prob.scalar("gamma2")
    I = np.eye(m)
    if n:
        F = sym_bmat([[he(X @ A) + C.T @ C, X @ B + C.T @ D], [None, D.T @ D - g * I]])
    else:
        F = D.T @ D - g * I
    prob.add_lmi(F, "<=", name="bounded real")
    if n and (enforce_x_psd or enforce_x_psd is None and not G.is_stable()):
        prob.add_lmi(X, ">=", name="X psd")
    prob.minimize(g)
    res = prob.solve(options)
    g_opt = max(res.values["gamma2"], 0.0)
    Xv = res.values["X"] if n else np.zeros((0, 0))
    Xv = 0.5 * (Xv + Xv.T)
    gamma_solver = math.sqrt(g_opt)
    repaired = False
    P = sla.solve_continuous_lyapunov(A.T, -np.eye(n)) if n else None
    bo = backoff
    for _ in range(8):
        gamma_c = max(gamma_solver, float(np.linalg.norm(D, 2)) if D.size else 0.0, 1e-12) * (1.0 + bo)
        cert = HinfCertificate(A, B, C, D, Xv, gamma_c)
        if cert.verify():
            return HinfBound(gamma_c, gamma_solver, cert, res, bo, repaired)
        if n:
            # interior move along P: the (1,1) block drops by eps*I, coupling eps*P B is paid by
            # the back-off (gamma_c^2 - g_opt) when eps * ||P B||^2 < gamma_c^2 - g_opt
            dg = gamma_c**2 - g_opt
            pb = float(np.linalg.norm(P @ B, 2)) ** 2 if m else 0.0
            eps = 0.25 * dg / pb if pb > 0 else 1e-6
            for scale in (1.0, 0.1, 0.01):
                cand = HinfCertificate(A, B, C, D, Xv + scale * eps * P, gamma_c)
                if cand.verify():
                    return HinfBound(gamma_c, gamma_solver, cand, res, bo, True)
        bo *= 10.0
    raise CertificateError(f"hinf_bound: the solver's X does not certify any gamma up to "
                           f"{gamma_solver * (1 + bo):.6g} (worst eigenvalue {cert.max_eig():.3e})")
