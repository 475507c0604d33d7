"""drake_coop.iqc.kyp: the scaled-set IQC LMI solved in the frequency domain, its storage by the
KYP lemma -- against the LMI solved directly, and against the frequency-domain inequality on a
dense grid."""

import math

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.iqc import ConstantDelay, NormBound, Sector, SlowlyVarying, Uncertainty, robust_performance
from drake_coop.iqc.core import extended_system, level_scaled, lmi_matrix
from drake_coop.iqc.kyp import _crossings, _largest, _newton_step, _riccati_residual, frequency_grid, kyp_margin
from drake_coop.iqc.kyp_sdp import FrequencyPieces
from drake_coop.iqc.scaled import kyp_scaled_margin, scaled_margin
from drake_coop.linear import StateSpace, hinf_norm


def plant(seed, n=5, small=0.6):
    """A stable M, SISO uncertainty channel d -> v, performance w -> z (two inputs, one output)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    M = StateSpace(A, rng.standard_normal((n, 3)), rng.standard_normal((2, n)), 0.1 * rng.standard_normal((2, 3)),
                   inputs={"d": 1, "w": 2}, outputs={"v": 1, "z": 1})
    g = hinf_norm(M["v", "d"])
    return M.copy(C=M.C * np.array([[small / g], [1.0]]), D=M.D * np.array([[small / g], [1.0]]))


UNCERTAINTIES = {
    "sector": Uncertainty(("d", "v"), [NormBound(), Sector(0.0, 1.0)]),
    "slowly varying": Uncertainty(("d", "v"), [NormBound(), SlowlyVarying(1.0)]),
    "delay": Uncertainty(("d", "v"), [NormBound(bound=2.0), ConstantDelay(1.0, order=2)]),
}


def _grid_sdp_data(M, unc, factor):
    """A plant's scaled extended system at ``factor`` times its robust level, its frequency pieces on
    every third grid point (with 0 and infinity), their stack and zero multiplier floors."""
    gamma = factor * robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-3, search="kyp").gamma
    ext = level_scaled(extended_system(M, unc, ("w", "z"), v_scale=1.0 / gamma), gamma)
    pieces = FrequencyPieces(ext)
    pts = np.concatenate([[0.0], frequency_grid(ext.A)[1::3], [np.inf]])
    return ext, pieces, pts, pieces.stack(pts), np.zeros(len(ext.atoms))


@pytest.mark.parametrize("seed", [0, 3])
@pytest.mark.parametrize("kind", sorted(UNCERTAINTIES))
def test_kyp_level_is_the_lmi_level(seed, kind):
    """Same LMI, two ways to solve it: the KYP search certifies the level of the LMI margin
    search (each returned level re-verified by eigenvalues), and it is never below it by more
    than the search tolerance -- a KYP level far below would be a certificate the LMI cannot have."""
    M, unc = plant(seed), UNCERTAINTIES[kind]
    kyp = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="kyp")
    lmi = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="margin")
    assert kyp.certificate.verify() and lmi.certificate.verify()
    assert kyp.certificate.gamma == kyp.gamma
    assert kyp.gamma == pytest.approx(lmi.gamma, rel=2e-3)
    # the level just under the KYP one is refused by the LMI as well (the frequency-domain
    # refusal is exact: the grid is a relaxation of the inequality)
    t_lmi, w_lmi = scaled_margin(M, unc, ("w", "z"), kyp.gamma * (1 - 5e-3))
    assert w_lmi is None and t_lmi < 0


def test_kyp_storage_satisfies_the_inequality_on_a_dense_grid():
    """At the returned multipliers the frequency-domain inequality holds on a dense grid (the
    KYP lemma's other side), and the Riccati storage makes the LMI negative definite."""
    M, unc = plant(1), UNCERTAINTIES["slowly varying"]
    res = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="kyp")
    cert = res.certificate
    pieces = FrequencyPieces(cert.ext)
    dense = np.concatenate([[0.0], np.geomspace(1e-4, 1e4, 4000)])
    assert np.max(_largest(pieces, dense, cert.lambdas)) < 0
    L = lmi_matrix(cert.ext, cert.X, cert.lambdas, 1.0)
    assert np.linalg.eigvalsh(L)[-1] < 0
    assert cert.max_eig() < 0


def test_kyp_refusal_and_crossings():
    """Below the level, the grid SDP refuses; at multipliers that break the inequality the
    Hamiltonian's crossings are frequencies where lambda_max(Phi) >= 0."""
    M, unc = plant(0), UNCERTAINTIES["sector"]
    res = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="kyp")
    low = res.gamma * 0.8
    t, w = kyp_scaled_margin(M, unc, ("w", "z"), low)
    assert w is None and t < 0
    ext = level_scaled(extended_system(M, unc, ("w", "z"), v_scale=1.0 / low), low)
    t, lam, X = kyp_margin(ext)
    assert X is None and t < 0
    pieces = FrequencyPieces(ext)
    w = _crossings(pieces, lam, 0.0)
    assert w.size > 0
    assert np.all(_largest(pieces, w, lam) > -1e-6)


def test_kyp_errors():
    M, unc = plant(0), UNCERTAINTIES["sector"]
    ext = extended_system(M, unc, ("w", "z"))
    bad = ext.__class__(ext.A + 10 * np.eye(ext.A.shape[0]), ext.B, ext.C, ext.D, ext.n_d, ext.n_w, ext.n_z, ext.rows,
                        ext.atoms)
    with pytest.raises(DimensionError, match="stable"):
        kyp_margin(bad)
    # X >= 0 (hard IQCs without a norm bound) is not what the KYP lemma gives
    hard = Uncertainty(("d", "v"), [Sector(0.0, 1.0)])
    from drake_coop.iqc.scaled import scaled_margin_search

    with pytest.raises(DimensionError, match="X >= 0"):
        scaled_margin_search(M, hard, ("w", "z"), lo=0.0, start=1.0, x_psd=True, kyp=True)
    # auto picks the LMI there, and still certifies
    res = robust_performance(M, hard, ("w", "z"), scaled=True, rel_tol=1e-3)
    assert res.certificate.verify() and math.isfinite(res.gamma)


def test_frequency_grid_covers_the_modes():
    A = np.diag([-0.01, -100.0]) + np.array([[0, 0], [0, 0]])
    A = np.block([[A, np.zeros((2, 2))], [np.zeros((2, 2)), np.array([[-0.05, 7.0], [-7.0, -0.05]])]])
    g = frequency_grid(A)
    assert g[0] == 0.0 and g[1] <= 1e-4 and g[-1] >= 1e4
    assert np.min(np.abs(g - 7.0)) < 1e-9   # the lightly damped mode's frequency is on the grid
    assert np.all(g[2:] > 1.01 * g[1:-1] - 1e-15)


@pytest.mark.parametrize("kind", sorted(UNCERTAINTIES))
@pytest.mark.parametrize("t_fixed", [None, "half"])
def test_grid_sdp_workspace_is_the_program_sdp(kind, t_fixed):
    """The grid SDP assembled in clarabel's form directly (shared part read once, the frequencies'
    LMIs appended) is the SDP written as a MathematicalProgram: same margin, same multipliers, and
    they satisfy the program's own LMIs."""
    from drake_coop.iqc.kyp_sdp import _subset_sdp, embed_hermitian
    from drake_coop.lmi import AffineMatrix, LmiProblem, SolveOptions
    import scipy.sparse as sp

    ext, pieces, pts, S, lam_lo = _grid_sdp_data(plant(2), UNCERTAINTIES[kind], 1.3)
    opts = SolveOptions(refine=False)

    def reference(tf):
        K = len(pieces.Mk)
        prob = LmiProblem("reference")
        lam, t = prob.full(K, 1, "lambda"), prob.scalar("t")
        for i in range(pts.size):
            real = not np.isfinite(pts[i]) or pts[i] == 0.0
            mats = [H.real if real else embed_hermitian(H) for H in S[:, i]]
            coef = np.column_stack([Mk.ravel() for Mk in mats])[:, 1:]
            prob.add_lmi(AffineMatrix(mats[0], sp.csr_matrix(coef), prob), "<=")
        prob.add_linear(lam, ">=", lam_lo.reshape(K, 1))
        if tf is None:
            prob.add_linear(t, "<=", 1.0)
            prob.minimize(-1.0 * t)
        else:
            prob.add_linear(t, "==", tf)
            prob.minimize((1.0 / pieces.weights)[None, :] @ lam)
        res = prob.solve(opts)
        return float(res.values["t"]), np.asarray(res.values["lambda"]).ravel(), res.certificate

    t_ref, lam_ref, cert = reference(None)
    tf = None if t_fixed is None else 0.5 * t_ref
    if tf is not None:
        t_ref, lam_ref, cert = reference(tf)
    t, lam, _ = _subset_sdp(pieces, pts, S, lam_lo, opts, tf, "economical")
    assert t_ref > 0 and t == pytest.approx(t_ref, rel=1e-6, abs=1e-9)
    scale = max(1.0, np.abs(lam_ref).max())
    assert np.allclose(lam, lam_ref, rtol=1e-4, atol=1e-5 * scale)
    # the workspace's multipliers meet the program's LMIs (its certificate at their point)
    x = np.concatenate([lam, [t]])
    assert all(c.min_eig(x) >= -1e-6 * max(1.0, np.abs(c.G.const).max()) for c in cert.problem.lmis)


@pytest.mark.parametrize("t_fixed", [None, "half"])
def test_grid_problem_is_the_grid_sdp_on_those_frequencies(t_fixed):
    """grid_problem: the grid SDP on exactly the given frequencies as one LmiProblem (any backend can
    solve it): one block per frequency, real m x m at 0 and inf, the 2m x 2m embedding elsewhere, and
    its solution is the grid SDP's on those frequencies (same margin and multipliers)."""
    from drake_coop.iqc.kyp_sdp import _subset_sdp, grid_problem
    from drake_coop.lmi import SolveOptions

    ext, pieces, pts, S, lam_lo = _grid_sdp_data(plant(2), UNCERTAINTIES["delay"], 1.3)
    opts = SolveOptions(refine=False)
    t0, _, _ = _subset_sdp(pieces, pts, S, lam_lo, opts, None, "economical")
    tf = None if t_fixed is None else 0.5 * t0
    t, lam, _ = _subset_sdp(pieces, pts, S, lam_lo, opts, tf, "economical")
    prob = grid_problem(pieces, pts, lam_lo, tf)
    m = ext.B.shape[1]
    real = ~np.isfinite(pts) | (pts == 0.0)
    assert [c.size for c in prob.lmis] == [m if r else 2 * m for r in real]
    res = prob.solve(SolveOptions(backend="clarabel", fallback=False, refine=False))
    assert res.certificate.verify()
    assert float(res.values["t"]) == pytest.approx(t, rel=1e-6, abs=1e-9)
    if tf is not None:
        assert float(res.values["t"]) == pytest.approx(tf, rel=1e-9)
    scale = max(1.0, np.abs(lam).max())
    assert np.allclose(np.asarray(res.values["lambda"]).ravel(), lam, rtol=1e-4, atol=1e-5 * scale)


def test_economical_witness_by_size_has_few_rounds_and_the_level_is_unchanged(monkeypatch):
    """A KYP search hands on the economical witness (ECONOMICAL_ROUNDS grid rounds at most) on extended
    systems of up to ECONOMICAL_MAX_STATES states, and its largest-margin witness above that or with
    ``economical=False``. The level and its certificate are the search's either way."""
    import drake_coop.iqc.scaled as scaled
    from drake_coop.iqc.kyp import ECONOMICAL_MAX_STATES, ECONOMICAL_ROUNDS

    M, unc = plant(3), UNCERTAINTIES["slowly varying"]
    seen = []
    orig = scaled.kyp_margin

    def spy(ext, **kw):
        seen.append((ext.n_states, kw.get("max_rounds") if kw.get("economize") is not None else None))
        return orig(ext, **kw)

    monkeypatch.setattr(scaled, "kyp_margin", spy)

    def search(**kw):
        seen.clear()
        out = scaled.scaled_margin_search(M, unc, ("w", "z"), lo=0.0, start=1.0, rel_tol=1e-4, kyp=True, **kw)
        assert out.witness[0].verify() and out.witness[0].gamma == out.upper
        return out, [r for _, r in seen if r is not None]

    res = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="kyp")
    n = seen[0][0]
    assert n <= ECONOMICAL_MAX_STATES and [r for _, r in seen if r is not None] == [ECONOMICAL_ROUNDS]
    assert res.certificate.verify() and res.certificate.gamma == res.gamma
    for kw, rounds in (({}, [ECONOMICAL_ROUNDS]), ({"economical": False}, [])):
        out, got = search(**kw)
        assert got == rounds and out.upper == res.gamma
    monkeypatch.setattr(scaled, "ECONOMICAL_MAX_STATES", n - 1)  # the system now counts as large
    out, got = search()
    assert got == [] and out.upper == res.gamma
    out, got = search(economical=True)
    assert got == [ECONOMICAL_ROUNDS] and ECONOMICAL_ROUNDS < 12 and out.upper == res.gamma
    monkeypatch.setattr(scaled, "ECONOMICAL_ROUNDS", 12)
    out, got = search(economical=True)
    assert got == [12] and out.upper == res.gamma


@pytest.mark.parametrize("defective", [False, True])
def test_frequency_pieces_modal_is_the_solved_response(defective, monkeypatch):
    """The pieces from A's eigendecomposition are those from a solve per frequency; an ill-conditioned
    eigenvector matrix (a Jordan block) falls back to solving, with the same numbers."""
    import drake_coop.iqc.kyp_sdp as ks

    M, unc = plant(4), UNCERTAINTIES["delay"]
    if defective:  # a 2-by-2 Jordan block in the states: V singular to rounding
        A = M.A.copy()
        A[:2, :2] = [[-1.0, 1.0], [0.0, -1.0]]
        A[2:, :2] = 0.0
        A[:2, 2:] = 0.0
        M = M.copy(A=A)
    ext = level_scaled(extended_system(M, unc, ("w", "z"), v_scale=0.8), 1.25)
    dense = np.concatenate([frequency_grid(ext.A, 40, dense=True), [np.inf]])
    P = FrequencyPieces(ext)
    S = P.stack(dense)
    assert (P._modes() is None) == defective
    monkeypatch.setattr(ks, "MODAL_COND", 0.0)
    Q = FrequencyPieces(ext)
    assert Q._modes() is None
    R = Q.stack(dense)
    assert np.abs(S - R).max() <= 1e-9 * np.abs(R).max()
    assert P.gain(dense) == pytest.approx(Q.gain(dense), rel=1e-9)
    # and both are the direct evaluation [T; I]^* M_k [T; I] at one frequency
    w = dense[len(dense) // 2]
    T = np.linalg.solve(1j * w * np.eye(ext.A.shape[0]) - ext.A, ext.B)
    G = np.vstack([T, np.eye(ext.B.shape[1])])
    k = len(dense) // 2
    assert np.allclose(np.conj(G.T) @ P.M0 @ G, S[0, k], atol=1e-9 * np.abs(S[0, k]).max())


def test_repeated_subset_sdp_is_not_solved_again(monkeypatch):
    """A grid SDP whose data are those of one already solved on the same pieces gives the earlier result
    without a solve; other data (another margin, other frequencies) are solved. A whole search gives the
    same level and certificate with the repeats skipped as with every SDP solved."""
    import drake_coop.iqc.kyp_sdp as ks

    M, unc = plant(1), UNCERTAINTIES["delay"]
    ext, pieces, pts, S, lam_lo = _grid_sdp_data(M, unc, 1.2)
    solves = []
    orig = ks._solve_subset
    monkeypatch.setattr(ks, "_solve_subset", lambda *a: solves.append(a[1].size) or orig(*a))
    first = ks._subset_sdp(pieces, pts, S, lam_lo, None, None, "economical")
    again = ks._subset_sdp(pieces, pts.copy(), S.copy(), lam_lo, None, None, "economical")
    assert len(solves) == 1 and again[0] == first[0] and np.array_equal(again[1], first[1]) and again[2] == 0.0
    again[1][0] += 1.0                     # the caller's copy: the kept result is not changed through it
    assert np.array_equal(ks._subset_sdp(pieces, pts, S, lam_lo, None, None, "economical")[1], first[1])
    ks._subset_sdp(pieces, pts, S, lam_lo, None, 0.5 * first[0], "economical")       # another problem
    ks._subset_sdp(pieces, pts[1:], S[:, 1:], lam_lo, None, None, "economical")      # other frequencies
    assert solves == [pts.size, pts.size, pts.size - 1]
    kept = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="kyp")
    n_kept = len(solves)
    monkeypatch.setattr(ks, "_subset_sdp", lambda pieces, *a: orig(pieces, *a))   # every SDP solved
    full = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="kyp")
    assert full.gamma == kept.gamma and np.array_equal(full.certificate.lambdas, kept.certificate.lambdas)
    assert kept.certificate.verify() and n_kept > 3


def test_newton_step_on_the_storage_riccati_equation():
    """One Newton step from a perturbed Riccati solution shrinks its residual quadratically, keeps X
    symmetric and the gain stabilizing; from the solution itself it changes nothing beyond rounding."""
    import scipy.linalg as sla

    rng = np.random.default_rng(3)
    n, m = 12, 3
    A = rng.standard_normal((n, n)) - 5.0 * np.eye(n)
    B, S = rng.standard_normal((n, m)), 0.1 * rng.standard_normal((n, m))
    Q, R = -np.eye(n), -np.eye(m)          # the storage equations' signs: M(lambda) + margins <= 0
    X = sla.solve_continuous_are(A, B, Q, R, s=S)
    E = rng.standard_normal((n, n))
    Xp = X + 1e-4 * np.abs(X).max() * (E + E.T)
    r0 = np.abs(_riccati_residual(A, B, Q, S, R, Xp)[0]).max()
    Xn = _newton_step(A, B, Q, S, R, Xp)
    res, K = _riccati_residual(A, B, Q, S, R, Xn)
    assert np.abs(res).max() < 1e-3 * r0 and np.array_equal(Xn, Xn.T)   # quadratic: ~0.2 r0^2 here
    assert np.abs(Xn - X).max() < 1e-6 * np.abs(X).max() and np.all(np.linalg.eigvals(A - B @ K).real < 0)
    again = _newton_step(A, B, Q, S, R, X)
    assert np.abs(again - X).max() <= 1e-12 * np.abs(X).max()


def test_search_carries_the_binding_frequencies_to_a_related_system(monkeypatch):
    """``frequencies``: a search leaves the frequencies binding at its end in the dict; the next search (a
    related system) starts its first grid with them, and ends at the cold search's level."""
    import drake_coop.iqc.scaled as scaled
    from drake_coop.errors import OptionError

    M, unc = plant(3), UNCERTAINTIES["slowly varying"]
    related = M.copy(A=1.02 * M.A)
    calls = []
    orig = scaled.kyp_margin

    def spy(ext, **kw):
        carried = kw["hint"].get("active")
        out = orig(ext, **kw)
        calls.append((kw.get("omegas") is None, None if carried is None else carried.copy(), kw["grid_out"][-1]))
        return out

    monkeypatch.setattr(scaled, "kyp_margin", spy)

    def search(system, **kw):
        calls.clear()
        out = scaled.scaled_margin_search(system, unc, ("w", "z"), lo=0.0, start=1.0, rel_tol=1e-4, kyp=True, **kw)
        assert out.witness[0].verify() and out.witness[0].gamma == out.upper
        return out

    carry = {}
    search(M, frequencies=carry)
    active = carry["active"]
    assert active.size and np.all(np.isfinite(active)) and calls[0][1] is None   # nothing carried yet
    cold = search(related)
    warm = search(related, frequencies=carry)
    first_is_cold, seen, grid = calls[0]
    assert first_is_cold and np.array_equal(seen, active) and np.isin(active, grid).all()
    assert warm.upper == pytest.approx(cold.upper, rel=2e-4)
    assert np.isin(carry["active"], calls[-1][2]).all()   # replaced by the frequencies of this search's grid
    with pytest.raises(DimensionError, match="frequencies"):
        scaled.scaled_margin_search(M, unc, ("w", "z"), lo=0.0, start=1.0, kyp=True, frequencies=[1.0])
    with pytest.raises(OptionError, match="frequencies"):
        robust_performance(M, unc, ("w", "z"), scaled=True, search="kyp", frequencies=[1.0])
