"""H-infinity output-feedback synthesis by elimination (Gahinet & Apkarian 1994), the LMIs (2.49).

For the plant ``x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w + D22 u``
a full-order controller with ``||F_l(G, K)||_inf < gamma`` exists iff symmetric R, S satisfy

    N_R' [[A R + R A', R C1', B1], [C1 R, -gamma I, D11], [B1', D11', -gamma I]] N_R < 0,
    N_S' [[A' S + S A, S B1, C1'], [B1' S, -gamma I, D11'], [C1, D11, -gamma I]] N_S < 0,
    [[R, I], [I, S]] >= 0,

with ``N_R = diag(ker [B2', D12'], I)`` and ``N_S = diag(ker [C2, D21], I)`` (the theta, phi of
(2.49)). Nothing needs D12 or D21 to have full rank, unlike the two-Riccati (DGKF) solution.

Procedure (every step in balanced state coordinates, :mod:`.reconstruct`): (1) minimize gamma
over (R, S); (2) back off to ``gamma_b = gamma * (1 + backoff)`` and re-solve for the
best-coupled (R, S): maximize ``alpha`` with ``[[R, alpha I], [alpha I, S]] >= 0`` (so that
``R S >= alpha^2`` and ``I - R S`` stays far from singular) under ``R, S <= rho I`` with ``rho``
ten times the size of step 1's solution; (3) build the closed-loop Lyapunov matrix ``X_cl`` from
R, S (``M N' = I - R S`` split by an SVD); (4) with X_cl fixed the bounded real LMI is affine in
the controller matrices ``Omega = [[A_K, B_K], [C_K, D_K]]``: solve it in the coordinates where
``X_cl = I``, minimizing the level, then most strictly feasible just above it; (5) form the
closed loop with :meth:`StateSpace.lft_lower` and certify its norm (bounded-real matrix with
storage ``gamma I`` in those coordinates, re-checked by eigenvalues; a fresh
:func:`drake_coop.lmi.hinf_bound` otherwise). A nonzero D22 is removed before and restored after
(``K = K0 (I + D22 K0)^-1``).

Steps (1)-(2) by Riccati equations (``method``): for a regular plant (D12, D21 of full rank)
each projected LMI is a strict Riccati inequality (:mod:`.riccati`), so the least level is a
bisection on two Riccati equations and (R, S) at the backed-off level are their stabilizing
solutions, in the contragredient coordinates where ``R = S`` is diagonal and X_cl has a closed
form. Same level as the LMIs (to their accuracy), no SDP; the reconstruction (4) and the
certificate (5) are unchanged. ``"auto"`` uses it from :data:`RICCATI_MIN_STATES` states.

Measured on the F-16 weighted plant (Fig. 2.5, nominal channel): before these measures the
step-1 optimum was 0.1188 and the certified controller 0.2217 (100 % back-off needed); now
0.0865 and 0.0874 at 1 % back-off, the two-Riccati optimum being 0.0854.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits

from drake_coop.errors import CertificateError, DimensionError, InfeasibleError, OptionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.lmi import SolveOptions
from drake_coop.lmi.hinf import HinfCertificate
from drake_coop.linear.balance import balance_states, balanced
from drake_coop.synthesis.elimination import (PlantParts, add_elimination_lmis, closed_loop_lyapunov, plant_parts,
                                              restore_d22, solve_xy)
from drake_coop.synthesis.reconstruct import certify_closed_loop, controller_explicit, controller_from_lyapunov
from drake_coop.synthesis.riccati import (contragredient, diagonal_storage, is_regular, plant_sides, riccati_level,
                                          riccati_pt)

__all__ = ["hinf_synthesis", "HinfSynthesis", "HINF_METHODS", "check_hinf_method",
           "PlantParts", "plant_parts", "add_elimination_lmis", "closed_loop_lyapunov", "controller_from_lyapunov",
           "certify_closed_loop", "restore_d22"]


@dataclass
class HinfSynthesis:
    """Result of :func:`hinf_synthesis`.

    ``gamma`` is certified (``certificate.verify()`` re-checks it); ``gamma_opt`` is the LMI
    optimum of step 1 and ``gamma_backoff`` the level the controller was reconstructed at.
    """

    controller: StateSpace
    gamma: float
    gamma_opt: float
    gamma_backoff: float
    closed_loop: StateSpace
    certificate: HinfCertificate
    R: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    X_cl: np.ndarray = field(repr=False)
    timing: dict = field(default_factory=dict)
    refreshed: bool = False  # True: the certificate came from a fresh bounded-real LMI

    def stats(self) -> dict:
        return {"gamma": self.gamma, "gamma_opt": self.gamma_opt, "gamma_backoff": self.gamma_backoff,
                "n_controller": self.controller.n_states, "certificate_max_eig": self.certificate.max_eig(),
                "refreshed": self.refreshed, **self.timing}


#: ``method="auto"`` takes the Riccati path from this many plant states. Below it the SDPs are
#: cheap and their bounded, best-coupled (R, S) gave the more robust controllers (F-16 single
#: agent at Mach 0.6, 6-7 states, robust loop: IQC level 1.59 by the LMIs in 1.2 s, 2.10 by the
#: Riccati path). From 24 states the step-1 SDP costs 30-60 s and the Riccati K_nom was the better
#: one (lumped G-hat of Table 2.4 row 1: IQC level 0.207 against 0.214, synthesis 1.8 s against
#: 5.6 s). In between, the per-agent plants G-bar^i of the distributed Table 2.4 (13-15 states after
#: truncation, 22 agent problems): every row's gamma_rob within -0.19 .. +0.10 % and gamma_nom
#: within -0.42 .. +0.94 % of the LMI path's, every certificate verified, the agents' syntheses
#: 117 -> 31 s (the elimination and reconstruction SDPs of 183-273 variables were ~2/3 of an agent);
#: only N = 50's gamma_nom, which moves with any rounding-level change, went 32.3 (no common level
#: certified) -> 38.5 (certified; 31.2 since the checks take the agents' KYP witnesses)
RICCATI_MIN_STATES = 10
#: the Riccati path's strictness ``eps`` (:mod:`.riccati`), tried in turn until a controller is
#: certified: in near-singular problems the storages are small where control and estimation are
#: cheap, and a small eps leaves X_cl too ill-conditioned to certify
RICCATI_EPS_LADDER = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4)
#: least ratio of the contragredient values sigma (the eigenvalues of X_cl spread as 1 / sigma)
XCL_RCOND = 1e-6
#: an eps of the ladder whose least level is more than this times the smallest eps' is tried only after
#: every back-off of the others: there the strictness term is no longer small (Table 2.4 row 1's nominal
#: G-hat with one inner K_rob: levels 0.0834, 0.0844, 0.895, 5.80 at eps 1e-8 .. 1e-5; the ladder took
#: 1e-6 and certified 0.905, where the LMI path certifies 0.0974)
LEVEL_JUMP = 1.5


#: the ``method`` values of :func:`hinf_synthesis`
HINF_METHODS = ("auto", "lmi", "riccati")


def check_hinf_method(method, who: str) -> str:
    """``method`` if it is one of :data:`HINF_METHODS`; otherwise an OptionError naming ``who``."""
    if not isinstance(method, str) or method not in HINF_METHODS:
        raise OptionError(f"{who}: the H-inf method must be 'auto', 'lmi' or 'riccati', got {method!r}")
    return method


def hinf_synthesis(G: StateSpace, u="u", y="y", *, backoff: float = 1e-2, options: SolveOptions | None = None,
                   name: str = "K", balance: bool = True, reconstruction: str | None = None,
                   method: str = "auto", level_guess: float | None = None) -> HinfSynthesis:
    """Full-order H-inf output-feedback controller by elimination and reconstruction.

    Parameters
    ----------
    G : StateSpace
        Generalized plant; the control input group(s) ``u`` and measurement group(s) ``y``; all
        other groups form the performance channel w -> z.
    backoff : float
        Suboptimality ``gamma_b = gamma_opt (1 + backoff)`` for a well-conditioned controller
        (0: reconstruct at the optimum, usually ill-conditioned). An uncertifiable
        reconstruction is retried with 10x and 100x the back-off.
    balance : bool
        Work in balanced state coordinates (:func:`balance_states`; the controller does not
        depend on them). False reproduces the raw-coordinate computation.
    reconstruction : {None, "projection", "sdp", "explicit"}
        How the controller is found at fixed X_cl (:func:`controller_from_lyapunov`):
        "projection" saves one SDP per synthesis and gives the same level to 1e-6; "explicit"
        is the closed-form central solution (no SDP). None (default): "projection" on the LMI
        path, "explicit" on the Riccati path, where the central controller is the natural one
        and the reconstruction SDP was the largest cost left (lumped Table 2.4 row 4: 250 s and
        gamma_nom / gamma_rob 0.273 / 0.232 with it, 437 s and 0.267 / 0.223 with "projection").
    method : {"auto", "lmi", "riccati"}
        How steps (1)-(2) find gamma_opt and (R, S): "lmi" by the SDPs of :func:`solve_xy`;
        "riccati" by the two Riccati equations of :mod:`.riccati` (D12 of full column rank and
        D21 of full row rank needed; same level, no SDP); "auto" takes "riccati" where the plant
        is regular and has at least :data:`RICCATI_MIN_STATES` states, and falls back to "lmi"
        if that path yields no certified controller. The reconstruction and the certificate
        are the same either way.
    level_guess : float, optional
        Riccati path: a level expected near gamma_opt (a synthesis loop's current scale), from
        which its bisection is bracketed (:func:`~drake_coop.synthesis.riccati.riccati_level`);
        any value is safe, a good one saves about half of the Riccati tests.

    Returns
    -------
    HinfSynthesis
        Controller (inputs ``y``, outputs ``u``: the plant's group names and sizes), certified
        gamma, closed loop ``G.lft_lower(K, u, y)``, certificate; R, S, X_cl in the plant's
        coordinates.

    Examples
    --------
    >>> G = StateSpace([[1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]],
    ...                inputs={"w": 1, "u": 1}, outputs={"z": 1, "y": 1})
    >>> r = hinf_synthesis(G)
    >>> r.closed_loop.is_stable() and r.certificate.verify()
    True
    """
    if backoff < 0 or not math.isfinite(backoff):
        raise DimensionError(f"hinf_synthesis: backoff must be a finite number >= 0, got {backoff}")
    check_hinf_method(method, "hinf_synthesis")
    t0 = time.perf_counter()
    p0 = plant_parts(G, u, y)
    d = balance_states([(G.A, G.B, G.C)]) if balance and G.n_states else np.ones(G.n_states)
    Gb = balanced(G, d)
    p = plant_parts(Gb, u, y)
    if method == "riccati" or (method == "auto" and G.n_states >= RICCATI_MIN_STATES):
        regular = is_regular(p)
        if method == "riccati" and not regular:
            raise DimensionError(f"hinf_synthesis: method='riccati' needs D12 of full column rank and D21 of full "
                                 f"row rank ({G.name or 'G'}); use method='lmi'")
        if regular:
            try:
                # one BLAS thread: the Riccati path's matrices are small (the Hamiltonian pencils of a
                # few dozen states), where a second thread only costs (the nominal G-hat of Table 2.4
                # row 1, 26 states, on two shared cores: 7.2 s with two threads, 2.7 s with one)
                with threadpool_limits(limits=1, user_api="blas"):
                    return _finish(G, Gb, p0, p, d, u, y, backoff, options, name, reconstruction, t0, "riccati",
                                   level_guess)
            except (CertificateError, InfeasibleError):
                if method == "riccati":
                    raise
    return _finish(G, Gb, p0, p, d, u, y, backoff, options, name, reconstruction, t0, "lmi")


def _finish(G, Gb, p0, p, d, u, y, backoff, options, name, reconstruction, t0, method, guess=None):
    """Steps (1)-(5) of :func:`hinf_synthesis` on the balanced plant ``Gb`` (parts ``p``).

    The Riccati path works in the contragredient coordinates of its (P, T)
    (:func:`~drake_coop.synthesis.riccati.contragredient`), where ``R = S`` is diagonal; at each
    back-off it tries the strictness values of :data:`RICCATI_EPS_LADDER` in turn (the smallest
    gives the least level, a larger one a better-conditioned storage)."""
    levels = {}
    spent = [0.0]
    sides = plant_sides(p) if method == "riccati" else None

    def level(eps):
        if eps not in levels:
            tl = time.perf_counter()
            # a larger eps only makes the test stricter: the levels a smaller eps refused (below its
            # least level, found to 1e-5) are refused here too, and bound this bisection from below
            below = [g for e, g in levels.items() if e < eps]
            lo = max(below) * (1.0 - 1e-5) if below else None
            # bracketed from the caller's guess, or a hair above the smaller eps' level (the levels of
            # the ladder are mostly within 1e-4 of each other; jumps are found by steps of x10)
            levels[eps] = riccati_level(p, eps=eps, sides=sides, lo=lo, hi=None if lo is None else 1.1 * lo,
                                        guess=guess if lo is None else lo * (1.0 + 1e-4))
            spent[0] += time.perf_counter() - tl
        return levels[eps]

    if method == "lmi":
        R, S, gopt, r1 = solve_xy([p], options)
        scale = 10.0 * max(np.linalg.norm(R, 2), np.linalg.norm(S, 2), 1.0)
    t1 = time.perf_counter()
    ny_names, nu_names = G._resolve(y, "output"), G._resolve(u, "input")
    last = None
    n = G.n_states

    def ladder(jumps):
        """The strictness values of one back-off: those whose least level is within LEVEL_JUMP of the
        smallest eps' (``jumps=False``), or the others (the last resort)."""
        for eps in (RICCATI_EPS_LADDER if method == "riccati" else (None,)):
            if method != "riccati" or (level(eps) > LEVEL_JUMP * level(RICCATI_EPS_LADDER[0])) == jumps:
                yield eps

    for attempt in range(6 if method == "riccati" else 3):
        # an uncertifiable reconstruction is retried with 10x the back-off; on the Riccati path the eps
        # whose level jumped come after every back-off of the others
        jumps, attempt = attempt >= 3, attempt % 3
        bo = backoff * 10 ** attempt
        for eps in ladder(jumps):
            V = Vi = None
            try:
                if method == "riccati":
                    gopt = level(eps)
                    gb = gopt * (1 + bo)
                    P, T, _ = riccati_pt(p, gb, eps, sides)
                    V, Vi, sig = contragredient(P, T)
                    if sig[-1] < XCL_RCOND * sig[0]:  # X_cl would be as ill-conditioned: a larger eps
                        raise CertificateError(f"hinf_synthesis: the Riccati storages span {sig[0] / sig[-1]:.1e}")
                    R = S = np.diag(1.0 / sig)
                    Xc = diagonal_storage(sig)
                    Gw = Gb.copy(A=Vi @ Gb.A @ V, B=Vi @ Gb.B, C=Gb.C @ V)
                    pw = plant_parts(Gw, u, y)
                    # the closed form first: a storage too ill-conditioned for it fails here in
                    # milliseconds, not in the reconstruction SDP (4 x 13 s on the lumped row-4 G_scl)
                    central = controller_explicit(pw, Xc)
                    if central is None:
                        raise CertificateError("hinf_synthesis: no closed-form controller at the Riccati storage")
                else:
                    gb = gopt * (1 + bo)
                    if bo > 0:
                        R, S, _, _ = solve_xy([p], options, gamma_fixed=gb, scale=scale)
                    Gw, pw = Gb, p
                    Xc = closed_loop_lyapunov(R, S)
                recon = reconstruction or ("explicit" if method == "riccati" else "projection")
                if method == "riccati" and recon == "explicit":
                    Ak, Bk, Ck, Dk, gk = central[:5]
                else:
                    Ak, Bk, Ck, Dk, gk, _ = controller_from_lyapunov(pw, Xc, options, method=recon)
            except (CertificateError, InfeasibleError, np.linalg.LinAlgError) as exc:
                last = exc if not isinstance(exc, np.linalg.LinAlgError) else CertificateError(
                    f"hinf_synthesis: the Riccati storages are not positive definite ({exc})")
                continue
            break
        else:
            continue
        t3 = time.perf_counter()
        Ak, Bk, Ck, Dk = restore_d22(Ak, Bk, Ck, Dk, p0.D22)
        K = StateSpace(Ak, Bk, Ck, Dk, inputs=[(g, G.outputs[g]) for g in ny_names],
                       outputs=[(g, G.inputs[g]) for g in nu_names], name=name)
        cl_w = Gw.lft_lower(K, inputs=u, outputs=y)  # exactly the closed loop, working coordinates
        cert, refreshed = certify_closed_loop(cl_w, Xc, gk, fallback=attempt == 2 or backoff == 0)
        if cert is not None:
            break
    else:
        raise last if last is not None else CertificateError("hinf_synthesis: no certified controller")
    cl = G.lft_lower(K, inputs=u, outputs=y)
    t4 = time.perf_counter()
    # x = Tm x_w: the working coordinates from the plant's
    Tm = d[:, None] * (np.eye(n) if V is None else V)
    Tmi = (np.eye(n) if Vi is None else Vi) / d[None, :]
    Tx = sla.block_diag(Tmi, np.eye(K.n_states))
    # the certificate of the reported closed loop: its states are x = blkdiag(Tm, I) x_w
    cert = cert.for_realization(cl.A, cl.B, cl.C, cl.D, sla.block_diag(Tm, np.eye(K.n_states)))
    timing = {"xy_s": t1 - t0 + spent[0], "reconstruct_s": t3 - t1 - spent[0], "certify_s": t4 - t3,
              "total_s": t4 - t0, "method": method}
    if method == "riccati":
        timing["riccati_eps"] = eps
    return HinfSynthesis(K, cert.gamma, gopt, gb, cl, cert, Tm @ R @ Tm.T, Tmi.T @ S @ Tmi,
                         Tx.T @ Xc @ Tx, timing, refreshed)
