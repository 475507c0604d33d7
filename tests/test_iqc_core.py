"""drake_coop.iqc core: robust-performance LMI against independent computations, J-spectral
factorization, Psi+."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from drake_coop.errors import DimensionError, OptionError, StabilityError
from drake_coop.iqc import (FactorizationError, Uncertainty, combined_factorization, extended_system,
                            factor_response, j_spectral_factor, psi_plus, robust_performance)
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.iqc.sector import Sector
from drake_coop.iqc.zames_falb import ZamesFalb
from drake_coop.linear import StateSpace, hinf_norm


def plant(seed, n=4, small=0.3):
    """A stable M with SISO uncertainty channel d -> v (small gain) and SISO performance w -> z."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0) * np.eye(n)
    M = StateSpace(A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)), 0.1 * rng.standard_normal((2, 2)),
                   inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    g = hinf_norm(M["v", "d"])
    return M.copy(C=M.C * np.array([[small / g], [1.0]]), D=M.D * np.array([[small / g], [1.0]]))


def scaled_hinf(M, d):
    Dl, Dr = np.diag([d, 1.0]), np.diag([1.0 / d, 1.0])
    return hinf_norm(M.copy(B=M.B @ Dr, C=Dl @ M.C, D=Dl @ M.D @ Dr))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_norm_bound_scaled_gamma_equals_scaled_hinf(seed):
    """Scaled set (2.20): with the norm bound only, gamma = min_d ||D M D^-1||_inf (mu upper bound
    with one D scaling), computed here by a scalar search on Hamiltonian norms."""
    M = plant(seed)
    res = robust_performance(M, Uncertainty(("d", "v"), [NormBound()]), ("w", "z"), scaled=True, rel_tol=1e-6)
    ref = minimize_scalar(lambda t: scaled_hinf(M, math.exp(t)), bounds=(-10, 10), method="bounded",
                          options={"xatol": 1e-10}).fun
    assert res.certificate.verify()
    assert res.gamma >= ref * (1 - 1e-9)
    assert res.gamma == pytest.approx(ref, rel=1e-4)


@pytest.mark.parametrize("seed", [0, 3])
def test_norm_bound_fixed_set_equals_small_gain_answer(seed):
    """Fixed set ||Delta|| <= 1: gamma = min over lambda of the smallest g with
    ||diag(sqrt(lambda), 1) M diag(1/sqrt(lambda), 1/g)||_inf <= 1 (scaled small gain)."""
    M = plant(seed)
    res = robust_performance(M, Uncertainty(("d", "v"), [NormBound()]), ("w", "z"))

    def level(t):
        s = math.exp(t / 2)

        def nrm(g):
            Dl, Dr = np.diag([s, 1.0]), np.diag([1.0 / s, 1.0 / g])
            return hinf_norm(M.copy(B=M.B @ Dr, C=Dl @ M.C, D=Dl @ M.D @ Dr))

        lo, hi = 1e-6, 1e6
        if nrm(hi) >= 1:
            return 1e9
        for _ in range(80):
            mid = math.sqrt(lo * hi)
            lo, hi = (lo, mid) if nrm(mid) < 1 else (mid, hi)
        return hi

    ref = minimize_scalar(level, bounds=(-12, 12), method="bounded", options={"xatol": 1e-10}).fun
    assert res.certificate.verify()
    assert res.gamma >= ref * (1 - 1e-7)
    assert res.gamma == pytest.approx(ref, rel=1e-4)
    # never below the nominal norm (Delta = 0 is in the set)
    assert res.gamma >= hinf_norm(M["z", "w"])


def test_more_multipliers_never_increase_gamma():
    M = plant(5, small=0.6)
    g1 = robust_performance(M, Uncertainty(("d", "v"), [NormBound()]), ("w", "z")).gamma
    g2 = robust_performance(M, Uncertainty(("d", "v"), [NormBound(), Sector(0.0, 1.0)]), ("w", "z")).gamma
    g3 = robust_performance(M, Uncertainty(("d", "v"), [NormBound(), Sector(0.0, 1.0), ZamesFalb()]),
                            ("w", "z")).gamma
    assert g2 <= g1 * (1 + 1e-6) and g3 <= g2 * (1 + 1e-6)


def test_errors_name_the_problem():
    M = plant(0)
    with pytest.raises(StabilityError):
        robust_performance(M.copy(A=-M.A), Uncertainty(("d", "v"), [NormBound()]), ("w", "z"))
    with pytest.raises(DimensionError, match="soft IQCs"):
        robust_performance(M, Uncertainty(("d", "v"), [ZamesFalb()]), ("w", "z"))
    with pytest.raises(Exception, match="no output group 'q'"):
        robust_performance(M, Uncertainty(("d", "q"), [NormBound()]), ("w", "z"))


def test_extended_system_is_the_series_connection():
    """The extended system's d -> z_psi map equals Psi [M_vd; I] computed by frequency response."""
    M = plant(1)
    unc = Uncertainty(("d", "v"), [ZamesFalb(), NormBound()])
    ext = extended_system(M, unc, ("w", "z"))
    H = StateSpace(ext.A, ext.B, ext.C, ext.D)
    w = np.array([0.0, 0.3, 2.0, 10.0])
    Hf = H.freqresp(w)
    for at, sl in zip(ext.atoms, ext.rows):
        Pf = at.psi.freqresp(w)
        Mvd = M["v", "d"].freqresp(w)[:, 0, 0]
        ref = Pf[:, :, 0] * Mvd[:, None] + Pf[:, :, 1]
        assert np.allclose(Hf[:, sl, 0], ref, atol=1e-10)


def test_j_spectral_factorization():
    unc = Uncertainty(("d", "v"), [NormBound(), ZamesFalb()])
    lam = [0.7, 1.3]
    psi, Mc = combined_factorization(unc, lam, 1, 1)
    fac = j_spectral_factor(psi, Mc)
    w = np.logspace(-3, 3, 300)
    Pi = unc.combined_pi(lam, 1, 1, w)
    PiJ = factor_response(fac.psi, fac.J, w)
    assert np.max(np.abs(PiJ - Pi)) <= 1e-8 * np.max(np.abs(Pi))
    assert fac.psi.is_stable() and np.all(fac.inverse_poles().real < 0)
    # Psi+ (2.30): reproduces d from (d_lambda, v) consistently with Psi_J
    plus = psi_plus(fac)
    s = 0.7j
    F = fac.psi.evaluate(s)
    Fp = plus.evaluate(s)
    v, dl = 0.4 + 0.1j, -0.3 + 0.2j
    d = (Fp[1, 0] * dl + Fp[1, 1] * v)
    out = F @ np.array([v, d])
    assert out[1] == pytest.approx(dl, abs=1e-10)
    assert out[0] == pytest.approx(Fp[0, 0] * dl + Fp[0, 1] * v, abs=1e-10)


def test_j_spectral_factorization_fails_clearly():
    unc = Uncertainty(("d", "v"), [NormBound(), ZamesFalb()])
    psi, Mc = combined_factorization(unc, [0.0, 1.0], 1, 1)   # lambda_1 = 0: Pi_11 = 0
    with pytest.raises(FactorizationError, match="Pi_11 > 0"):
        j_spectral_factor(psi, Mc)


def test_norm_bound_with_a_gain_bound():
    m = NormBound(bound=2.0)
    psi, P = m.factor()
    assert np.allclose(factor_response(psi, P, [0.0, 3.0]), m.pi([0.0, 3.0]))
    assert np.allclose(m.pi([1.0])[0].real, np.diag([4.0, -1.0]))
    # a delta of gain 2 satisfies it pointwise, a gain above 2 does not
    for delta, ok in ((2.0, True), (-1.5, True), (2.01, False)):
        x = np.array([1.0, delta])
        assert (x @ m.pi([0.0])[0].real @ x >= 0) == ok
    with pytest.raises(DimensionError, match="bound"):
        NormBound(bound=0.0)


def test_cooperative_system_lumped_analysis():
    """A cooperative system is analysed through its lumped model: per-agent uncertainty channels
    d[i] <- v[i] (repeated norm bounds, one lambda each), performance w1 -> z1 of all agents."""
    from drake_coop.network import CooperativeSystem, add_uncertainty_channel
    from drake_coop.plants import chapter3_agents, chapter3_adjacency

    agents = [add_uncertainty_channel(G, Bd=0.2 * G.B[:, :1]) for G in chapter3_agents()]
    coop = CooperativeSystem(agents, chapter3_adjacency().at([0.48]))
    res = robust_performance(coop, Uncertainty(("d", "v"), [NormBound()]), ("w1", "z1"))
    assert res.certificate.verify() and len(res.lambdas) == 3
    nominal = hinf_norm(coop.lumped()["z1", "w1"])
    assert res.gamma >= nominal


def test_slower_rate_bound_never_gives_a_larger_gamma():
    """A slowly varying parameter |delta| <= 1, |delta'| <= r: a slower r (a smaller set) never
    certifies a larger gamma than a faster one. The plant needs a frequency-dependent scaling
    (d -> z low-pass, w -> v high-pass), which the rate-bounded multipliers supply and the
    constant norm bound cannot."""
    from drake_coop.iqc import SlowlyVarying

    M = StateSpace([[-1.0, 0], [0, -1.0]], [[1.0, 0], [0, 1.0]], [[0.2, -1.0], [1.0, 0]], [[0, 1.0], [0, 0]],
                   inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    alone = robust_performance(M, Uncertainty(("d", "v"), [NormBound()]), ("w", "z")).gamma
    gammas = []
    for rate in (10.0, 1.0, 0.1, 0.01):
        ms = [NormBound()] + [SlowlyVarying(rate, nu=nu) for nu in (1e-3, 1e-2, 0.1, 1.0)]
        res = robust_performance(M, Uncertainty(("d", "v"), ms), ("w", "z"))
        assert res.certificate.verify()
        gammas.append(res.gamma)
    assert all(b <= a * (1 + 1e-6) for a, b in zip(gammas, gammas[1:]))
    assert gammas[0] <= alone * (1 + 1e-6)
    assert gammas[-1] < 0.7 * alone   # slow variation is worth a lot here (measured 1.02 -> 0.59)


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_scaled_secant_search_matches_bisection_with_fewer_sdps(seed):
    """The two searches of the scaled-set level (fixed-scale optimizations vs feasibility
    bisection) certify the same gamma; the secant one with fewer SDPs."""
    M = plant(seed, small=0.6)
    unc = Uncertainty(("d", "v"), [NormBound(), Sector(0.0, 1.0)])
    sec = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="secant")
    bis = robust_performance(M, unc, ("w", "z"), scaled=True, rel_tol=1e-4, search="bisection")
    assert sec.certificate.verify() and bis.certificate.verify()
    assert sec.certificate.gamma == sec.gamma
    assert sec.gamma == pytest.approx(bis.gamma, rel=3e-4)
    assert len(sec.history) < len(bis.history)
    with pytest.raises(OptionError, match="golden"):
        robust_performance(M, unc, ("w", "z"), scaled=True, search="golden")


def _platoon():
    """A heterogeneous platoon from the public API: three different agents (a fast and a slow lag,
    a damped second-order one) reading their predecessor through the spatial input w, each with
    an uncertainty channel on it (v = w, d entering the state)."""
    from drake_coop.graphs import directed_path
    from drake_coop.network import CooperativeSystem, add_uncertainty_channel

    def agent(A, B, C):
        A, B, C = np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C)
        return StateSpace(A, np.hstack([B, 0.5 * B]), np.vstack([C, C]), np.zeros((2, 2)),
                          inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})

    agents = [agent([[-1.0]], [[1.0]], [[1.0]]), agent([[-3.0]], [[2.0]], [[1.5]]),
              agent([[0.0, 1.0], [-4.0, -2.0]], [[0.0], [1.0]], [[3.0, 0.5]])]
    agents = [add_uncertainty_channel(G, Bd=0.3 * G.B[:, 1]) for G in agents]
    return CooperativeSystem(agents, 0.5 * directed_path(3).adjacency)


def test_cooperative_system_defaults_to_its_performance_groups():
    """performance=None is the object's default: a CooperativeSystem's performance groups
    (w1, z1; the spatial w, z are closed by the graph), a StateSpace's ("w", "z"); every IQC
    entry point (fixed and scaled analysis, the scaled searches, the extended system, the
    distributed analysis) takes it."""
    from drake_coop.errors import GroupError
    from drake_coop.iqc.distributed import distributed_robust_performance
    from drake_coop.iqc.scaled import scaled_margin

    coop = _platoon()
    unc = Uncertainty(("d", "v"), [NormBound()])
    assert coop.performance == ("w1", "z1")
    res = robust_performance(coop, unc)
    explicit = robust_performance(coop.lumped(), unc, ("w1", "z1"))
    assert res.certificate.verify() and res.gamma == pytest.approx(explicit.gamma, rel=1e-9)
    assert res.gamma >= hinf_norm(coop.lumped()["z1", "w1"])
    ext = extended_system(coop, unc)
    assert (ext.n_w, ext.n_z, ext.n_d) == (3, 3, 3)
    sc = robust_performance(coop, unc, scaled=True, rel_tol=1e-3)
    assert sc.certificate.verify() and math.isfinite(sc.gamma)
    t, w = scaled_margin(coop, unc, None, 1.05 * sc.gamma)
    assert w is not None and w[0].verify()
    # a StateSpace keeps ("w", "z")
    M = plant(0)
    assert robust_performance(M, unc).gamma == pytest.approx(robust_performance(M, unc, ("w", "z")).gamma,
                                                                rel=1e-9)
    with pytest.raises(DimensionError, match="pair"):
        robust_performance(M, unc, "w")
    # the distributed analysis: the system's spatial groups by default, another pair refused
    dist = distributed_robust_performance(coop, uncertainty_per_agent=unc)
    assert dist.verify() and len(dist.agents) == 3
    with pytest.raises(GroupError, match="spatial"):
        distributed_robust_performance(coop, uncertainty_per_agent=unc, spatial=("w1", "z1"))
