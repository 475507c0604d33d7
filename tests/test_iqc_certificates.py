"""What a certificate checks: the conditions of its theorem (Pi_11 > 0, Pi_22 < 0 where X has no
sign; X >= 0 with hard IQCs otherwise), acceptance beyond rounding, the system it is reported
for, and which uncertainty set a gamma is for."""

import dataclasses
import math

import numpy as np
import pytest

from drake_coop.iqc import (ConstantDelay, NormBound, Sector, SlowlyVarying, Uncertainty, ZamesFalb,
                            robust_performance)
from drake_coop.iqc.certificate import RobustCertificate, combined_blocks_definite
from drake_coop.iqc.core import build_lmi, clip_lambdas, extended_system, storage_psd
from drake_coop.linear import StateSpace, hinf_norm
from drake_coop.lmi import HinfCertificate, acceptance_margin, definiteness, strictly_negative, strictly_positive


def sector_plant(seed: int = 5) -> StateSpace:
    """A stable 3-state M whose loop with any gain in [0.5, 1] is stable (||M_vd|| = 0.9)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((3, 3))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(3)
    M = StateSpace(A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), 0.1 * rng.standard_normal((2, 2)),
                   inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    g = hinf_norm(M["v", "d"])
    s = np.array([[0.9 / g], [1.0]])
    return M.copy(C=M.C * s, D=M.D * s)


def worst_static_gain(M, gains) -> float:
    return max(hinf_norm(M.lft_upper(np.array([[g]]), inputs="d", outputs="v")) for g in gains)


def test_sector_away_from_zero_beside_a_norm_bound_at_its_floor_is_refused_without_psd_storage():
    """Sector(0.5, 1.5) has Pi_11 = -2 alpha beta = -1.5 < 0. Beside a norm bound whose weight the
    optimum drops to its floor (1e-6), the combined Pi_11 is negative: the LMI with X of any sign
    holds, but its theorem does not apply, and the certificate now says so. The analysis takes
    X >= 0 instead (both IQCs are hard) and certifies a gamma above the worst static gain."""
    M = sector_plant()
    unc = Uncertainty(("d", "v"), [NormBound(), Sector(0.5, 1.5)])
    ext = extended_system(M, unc, ("w", "z"))
    res = build_lmi(ext, None, 1e-7, x_psd=False).solve()
    lam = clip_lambdas(ext, [res.values["lambda0"], res.values["lambda1"]])
    assert lam[0] < 1e-5 < lam[1]  # the norm bound at its floor
    old = RobustCertificate(ext, res.values["X"], lam, math.sqrt(res.values["gamma2"]) * (1 + 1e-5), x_psd=False)
    cond = old.conditions()
    assert cond["lmi"] and cond["lambdas"] and cond["stable"]  # all that verify() checked before
    assert not cond["Pi_11 > 0"] and cond["Pi_22 < 0"]
    assert not old.verify()
    # the analysis: X >= 0 with hard IQCs
    assert storage_psd(M, unc) is True
    rp = robust_performance(M, unc)
    assert rp.certificate.x_psd and rp.certificate.verify()
    assert set(rp.certificate.conditions()) >= {"X >= 0", "hard IQCs"}
    assert rp.gamma >= worst_static_gain(M, np.linspace(0.5, 1.0, 26)) * (1 - 1e-9)


def test_combined_blocks_checked_for_dynamic_and_static_multipliers():
    """Pi_11 > 0 and Pi_22 < 0 of the combined multiplier: the norm bound's positive weight makes
    it hold beside semidefinite multipliers (dynamic ones too); without the norm bound the
    zero Pi_11 of a sector [0, 1] fails it."""
    M = StateSpace([[-1.0, 0], [0, -2.0]], [[1.0, 0], [0, 1.0]], [[0.3, 0.1], [1.0, 0]], np.zeros((2, 2)),
                   inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    ms = [NormBound(), ZamesFalb(), SlowlyVarying(1.0), ConstantDelay(0.5), Sector(-1.0, 2.0)]
    ext = extended_system(M, Uncertainty(("d", "v"), ms), ("w", "z"))
    lam = np.array([1e-6, 3.0, 2.0, 5.0, 1.0])
    assert combined_blocks_definite(ext, lam) == (True, True)
    ext1 = extended_system(M, Uncertainty(("d", "v"), [NormBound(), ZamesFalb()]), ("w", "z"))
    assert combined_blocks_definite(ext1, [1e-6, 3.0]) == (True, True)
    assert combined_blocks_definite(ext1, [0.0, 3.0])[0] is False        # Pi_11 of ZF alone is 0
    ext2 = extended_system(M, Uncertainty(("d", "v"), [NormBound(), Sector(0.5, 1.5)]), ("w", "z"))
    assert combined_blocks_definite(ext2, [2.0, 1.0]) == (True, True)     # 2 - 1.5 > 0
    assert combined_blocks_definite(ext2, [1.0, 1.0])[0] is False         # 1 - 1.5 < 0


@pytest.mark.parametrize("mult", [NormBound(bound=2.0), ZamesFalb(), SlowlyVarying(1.0, nu=0.3), ConstantDelay(1.0),
                                  Sector(-0.5, 1.0), Sector(0.5, 1.5), Sector(0.0, 1.0)])
def test_semidefinite_blocks_flag_matches_the_closed_form(mult):
    """The flag storage_psd relies on agrees with Pi(jw) sampled from the closed form."""
    w = np.r_[0.0, np.geomspace(1e-3, 1e3, 121)]
    P11, _, P22 = mult.blocks(w)
    holds = bool(np.all(np.linalg.eigvalsh(P11).min(axis=1) >= -1e-12)
                 and np.all(np.linalg.eigvalsh(P22).max(axis=1) <= 1e-12))
    assert mult.semidefinite_blocks == holds


def test_acceptance_is_relative_to_the_scale_of_the_lmi():
    """max eig < 0 is not enough: the eigenvalue must be below -n eps ||M||."""
    assert strictly_negative(-np.eye(3)) and not strictly_negative(np.diag([-1.0, -1e-17]))
    assert strictly_positive(np.eye(2)) and not strictly_positive(np.diag([1e6, 1e-12]))
    M = np.diag([-2e6, -1e-11])
    assert np.linalg.eigvalsh(M)[-1] < 0 and definiteness(M).margin == pytest.approx(2 * 2e6 * np.finfo(float).eps)
    assert not strictly_negative(M) and acceptance_margin(M) > 1e-11
    # the bounded-real LMI of 1/(s+1) with storage x = 1e6 at gamma^2 = x b^2 / (2a) (1 + delta):
    # largest eigenvalue about -4e5 delta
    x = 1e6
    for delta, ok in ((1e-3, True), (1e-16, False)):
        c = HinfCertificate(np.array([[-1.0]]), np.array([[1.0]]), np.zeros((1, 1)), np.zeros((1, 1)),
                            np.array([[x]]), math.sqrt(x / 2 * (1 + delta)))
        assert c.verify() is ok


def test_scaled_gamma_is_not_a_gain_bound_for_the_stated_set():
    """x' = -x + d + w, v = 0.8 x, z = x: with |delta| <= 1 the static gain delta = 1 gives
    ||F_u|| = 1 / (1 - 0.8) = 5. The scaled set of (2.20) at level gamma only holds
    |delta| <= 1/gamma, where the worst gain is gamma / (gamma - 0.8): its least level is 1.8, far
    below the true worst gain. The fixed-set gamma is a gain bound (>= 5). Each result names its
    notion."""
    M = StateSpace([[-1.0]], [[1.0, 1.0]], [[0.8], [1.0]], np.zeros((2, 2)),
                   inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    unc = Uncertainty(("d", "v"), [NormBound()])
    worst = worst_static_gain(M, np.linspace(-1.0, 1.0, 41))
    assert worst == pytest.approx(5.0, rel=1e-6)
    fixed = robust_performance(M, unc)
    scaled = robust_performance(M, unc, scaled=True, rel_tol=1e-4)
    assert fixed.notion == "fixed" and scaled.notion == "scaled"
    assert fixed.certificate.verify() and scaled.certificate.verify()
    assert fixed.gamma >= worst * (1 - 1e-9)
    assert scaled.gamma < 0.5 * worst and scaled.gamma == pytest.approx(1.8, rel=2e-3)
    assert fixed.stats()["notion"] == "fixed"


def test_balanced_analysis_certifies_the_system_given():
    """balance=True solves in balanced coordinates and maps the certificate back: it is the
    extended system of the system given, and a different system fails it."""
    rng = np.random.default_rng(3)
    A = np.diag([-1.0, -50.0, -0.2]) + np.triu(rng.standard_normal((3, 3)) * 100, 1)
    M = StateSpace(A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)) * np.array([[1e-2], [1.0]]),
                   np.zeros((2, 2)), inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    g = hinf_norm(M["v", "d"])
    M = M.copy(C=M.C * np.array([[0.5 / g], [1.0]]))
    unc = Uncertainty(("d", "v"), [NormBound()])
    rp = robust_performance(M, unc, scaled=True, balance=True, rel_tol=1e-3)
    ext = extended_system(M, unc, ("w", "z"), v_scale=1.0 / rp.gamma)
    assert np.allclose(rp.certificate.ext.A, ext.A, rtol=1e-13, atol=0)
    assert np.allclose(rp.certificate.ext.B, ext.B, rtol=1e-13, atol=0)
    assert rp.certificate.verify()
    other = dataclasses.replace(rp.certificate.ext, B=rp.certificate.ext.B * 3.0)
    assert not dataclasses.replace(rp.certificate, ext=other).verify()
