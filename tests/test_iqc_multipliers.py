"""IQC multiplier families: factorizations against closed forms, partition signs, the real
uncertainties against their IQCs (frequency and time domain), and input validation."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.signal import lsim

from drake_coop.errors import DimensionError, OptionError, StabilityError
from drake_coop.iqc.delay import ConstantDelay, delay_envelope
from drake_coop.iqc.multiplier import Multiplier, factor_response
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.iqc.sector import Sector
from drake_coop.iqc.slowly_varying import SlowlyVarying, commutator_bound
from drake_coop.iqc.zames_falb import ZamesFalb, impulse_l1
from drake_coop.linear.statespace import StateSpace

OMEGA = np.concatenate([[0.0], np.logspace(-4, 4, 400)])
DENSE = np.concatenate([[0.0], np.logspace(-5, 5, 5000)])


def two_state_filter():
    """H = 2/(s+1) - 2.5/(s+2): H(0) = 0.75, impulse response changes sign, ||h||_1 = 0.85."""
    return StateSpace(np.diag([-1.0, -2.0]), [[1.0], [1.0]], [[2.0, -2.5]], [[0.0]])


def families():
    return [NormBound(), NormBound(2), Sector(), Sector(-0.5, 2.0), ZamesFalb(), ZamesFalb(two_state_filter()),
            SlowlyVarying(0.5), SlowlyVarying(0.3, H=StateSpace([[-1.0, 2.0], [-2.0, -1.0]], [[0.0], [1.0]],
                                                                 [[1.0, 0.0]], [[0.1]])),
            ConstantDelay(1.0, order=1), ConstantDelay(0.4, order=2)]


ALL = families()
IDS = [repr(m) for m in ALL]


@pytest.mark.parametrize("base", ALL, ids=IDS)
@pytest.mark.parametrize("count", [None, 3])
def test_factorization_reproduces_closed_form(base, count):
    m = base if count is None else base.repeat(count)
    psi, P = m.factor()
    assert list(psi.inputs.items()) == [("v", m.n_v), ("d", m.n_d)]
    assert list(psi.outputs) == ["z_psi"]
    assert psi.is_stable()
    assert np.array_equal(P, P.T)
    Pi = m.pi(OMEGA)
    assert Pi.shape == (OMEGA.size, m.size, m.size)
    err = np.abs(factor_response(psi, P, OMEGA) - Pi).max()
    assert err <= 1e-8 * np.abs(Pi).max()
    assert np.allclose(Pi, np.conj(np.swapaxes(Pi, 1, 2)), atol=1e-14)


@settings(max_examples=25, deadline=None)
@given(st.floats(-5, 5), st.floats(0.01, 5))
def test_sector_factorization_any_sector(alpha, width):
    m = Sector(alpha, alpha + width)
    psi, P = m.factor()
    assert np.allclose(factor_response(psi, P, [0.0, 3.0]), m.pi([0.0, 3.0]), atol=1e-12)


# (family, Pi_11 strictly positive, Pi_22 strictly negative) on finite frequencies
PARTITION = [
    (NormBound(), True, True),
    (Sector(), False, True),            # Pi_11 = 0
    (ZamesFalb(), False, True),         # Pi_11 = 0, Pi_22 = -2 (1 + Re H) <= -2
    (SlowlyVarying(0.5), True, False),  # Pi_22 = -|H|^2 -> 0 as w -> inf
    (ConstantDelay(1.0), False, True),  # Pi_11 = |W|^2 = 0 at w = 0
]


@pytest.mark.parametrize("m, strict11, strict22", PARTITION, ids=[repr(p[0]) for p in PARTITION])
def test_partition_signs(m, strict11, strict22):
    p11, _, p22 = m.blocks(DENSE)
    e11 = np.linalg.eigvalsh(p11)
    e22 = np.linalg.eigvalsh(p22)
    assert e11.min() >= -1e-12 and e22.max() <= 1e-12
    if strict11:
        assert e11.min() > 1e-3
    if strict22:
        assert e22.max() < -1e-3


def test_norm_bound_partition_is_strict_and_holds_for_contractions():
    m = NormBound(2)
    p11, p12, p22 = m.blocks([0.0, 1.0])
    assert np.allclose(p11, np.eye(2)) and np.allclose(p22, -np.eye(2)) and not p12.any()
    rng = np.random.default_rng(1)
    scalar = NormBound().pi([0.0])[0]
    for _ in range(200):
        delta = rng.uniform(0, 1) * np.exp(2j * np.pi * rng.uniform())
        x = np.array([1.0, delta])
        assert np.real(x.conj() @ scalar @ x) >= -1e-14
        G = rng.standard_normal((2, 2)) + 1j * rng.standard_normal((2, 2))
        G *= rng.uniform(0, 1) / np.linalg.norm(G, 2)
        X = np.vstack([np.eye(2), G])
        assert np.linalg.eigvalsh(X.conj().T @ m.pi([0.0])[0] @ X).min() >= -1e-12


def dead_zone(v, a=0.01):
    return np.sign(v) * np.maximum(np.abs(v) - a, 0.0)


def saturation(v, a=1.0):
    return np.clip(v, -a, a)


@pytest.mark.parametrize("phi", [dead_zone, saturation, lambda v: dead_zone(v, 0.5), np.tanh])
def test_sector_holds_for_dead_zone_and_saturation(phi):
    v = np.linspace(-10, 10, 20001)
    d = phi(v)
    m = Sector()
    Pi = m.pi([0.0])[0].real
    form = Pi[0, 0] * v * v + 2 * Pi[0, 1] * v * d + Pi[1, 1] * d * d
    assert np.allclose(form, m.quadratic_form(v, d))
    assert form.min() >= -1e-12
    assert np.allclose(form, 2 * (d - 0 * v) * (1 * v - d))


def test_general_sector_holds_for_maps_inside_it():
    rng = np.random.default_rng(3)
    m = Sector(-0.5, 2.0)
    v = np.linspace(-5, 5, 5001)
    d = (-0.5 + 2.5 * rng.uniform(size=v.size)) * v
    assert m.quadratic_form(v, d).min() >= -1e-12
    assert m.quadratic_form(np.array([1.0]), np.array([2.1]))[0] < 0


def test_sector_rejects_bad_bounds():
    for a, b in [(1.0, 0.0), (1.0, 1.0), (0.0, math.inf), (math.nan, 1.0)]:
        with pytest.raises(DimensionError):
            Sector(a, b)


# ------------------------------------------------------------------ delay
@pytest.mark.parametrize("order, T", [(1, 1.0), (2, 0.3), (2, 2.0)])
def test_delay_cover_holds_for_every_delay(order, T):
    """Independent of the constructor's check: [1; e^{-jw tau} - 1]^* Pi [1; e^{-jw tau} - 1]
    >= 0 on 30000 frequencies x 301 delays in [0, T], and against the exact envelope on 40000."""
    m = ConstantDelay(T, order=order)
    w = np.logspace(-4, 4, 30000) / T
    Pi = m.pi(w)
    tau = np.linspace(0.0, T, 301)
    worst = np.inf
    for k in range(0, w.size, 5000):
        wk, Pk = w[k:k + 5000], Pi[k:k + 5000]
        delta = np.exp(-1j * np.outer(wk, tau)) - 1.0
        form = (Pk[:, 0, 0, None] + (Pk[:, 0, 1, None] * delta + Pk[:, 1, 0, None] * delta.conj())
                + Pk[:, 1, 1, None] * np.abs(delta) ** 2).real
        worst = min(worst, float((form / np.maximum(np.abs(delta) ** 2, 1e-300)).min()))
    assert worst >= 2e-3  # relative: |W|^2 / |delta|^2 - 1
    w = np.logspace(-4, 4, 40000) / T
    ratio = np.abs(m.cover_response(w)) / delay_envelope(w, T)
    assert ratio.min() >= 1 + 1e-3
    assert ratio.max() <= m.tightness * (1 + 1e-6)
    assert m.margin >= 1e-3
    assert m.tightness == pytest.approx({1: 1.225, 2: 1.0398}[order], abs=5e-4)


def test_delay_hard_iqc_in_time_domain():
    """int_0^t |W v|^2 - |v(. - tau) - v|^2 >= 0 for every t (a hard IQC), simulated."""
    rng = np.random.default_rng(7)
    dt, T = 1e-3, 0.8
    t = np.arange(0.0, 12.0, dt)
    knots = rng.standard_normal(60)
    v = np.interp(t, np.linspace(0, 12, 60), knots) * (t < 8)
    for order in (1, 2):
        psi, P = ConstantDelay(T, order=order).factor()
        W = psi["z_psi", "v"]
        for tau in (0.1, 0.4, 0.8):
            lag = int(round(tau / dt))
            d = np.concatenate([np.zeros(lag), v[:-lag]]) - v
            _, wv, _ = lsim((W.A, W.B, W.C[:1], W.D[:1]), v, t)
            integrand = wv ** 2 - d ** 2
            cum = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * dt)])
            assert cum.min() >= -1e-6


def test_delay_rejects_invalid_cover_and_names_the_frequency():
    with pytest.raises(DimensionError, match=r"max_delay=0\.7.*rad/s") as err:
        ConstantDelay(0.7, order=1, _gain=2.3)
    w_bad = float(str(err.value).split("at w = ")[1].split(" rad/s")[0])
    assert w_bad * 0.7 == pytest.approx(2.57, abs=0.02)  # where the first-order cover is tightest
    for order in (1, 2):
        with pytest.raises(DimensionError, match="max_delay=2.0"):
            ConstantDelay(2.0, order=order, _gain=2.0)  # |W(j inf)| = 2: no margin left
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(DimensionError):
            ConstantDelay(bad)
    with pytest.raises(OptionError, match="order"):
        ConstantDelay(1.0, order=3)


# ------------------------------------------------------------- Zames-Falb
def test_zames_falb_rejects_bad_filters():
    with pytest.raises(StabilityError):
        ZamesFalb(StateSpace([[1.0]], [[1.0]], [[0.5]]))
    with pytest.raises(DimensionError, match="H\\(0\\)"):
        ZamesFalb(StateSpace([[-1.0]], [[1.0]], [[1.5]]))
    sign_changing = StateSpace(np.diag([-1.0, -2.0]), [[1.0], [1.0]], [[3.0, -4.0]])  # H(0) = 1, ||h||_1 = 1.25
    with pytest.raises(DimensionError, match="1.25"):
        ZamesFalb(sign_changing)
    with pytest.raises(DimensionError):
        ZamesFalb(StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0]]))


def test_zames_falb_l1_norms():
    assert impulse_l1(ZamesFalb().H) == (1.0, "exact")
    m = ZamesFalb(two_state_filter())
    assert m.l1_method == "numerical" and m.l1_norm == pytest.approx(0.85, abs=1e-9)
    assert impulse_l1(StateSpace([[-2.0]], [[1.0]], [[-1.0]], [[-0.3]]))[0] == pytest.approx(0.8)


def _cumulative(integrand, dt):
    return np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * dt)])


@pytest.mark.parametrize("H", [None, StateSpace([[-1.0]], [[1.0]], [[-1.0]]), two_state_filter()],
                         ids=["1/(s+1)", "-1/(s+1)", "two-state"])
def test_zames_falb_holds_for_odd_monotone_maps_in_time_domain(H):
    """The soft IQC int_0^inf z' P z >= 0 for d = phi(v), phi odd with slope in [0, 1],
    simulated. (For saturation with H = 1/(s+1) the integrand is pointwise >= 0; the dead
    zones make it change sign.)"""
    rng = np.random.default_rng(11)
    dt = 4e-3
    t = np.arange(0.0, 50.0, dt)
    psi, P = ZamesFalb(H).factor()
    for phi in (saturation, lambda v: dead_zone(v, 0.5), lambda v: dead_zone(v, 1.5)):
        for _ in range(2):
            v = 3 * np.interp(t, np.linspace(0, 20, 80), rng.standard_normal(80)) * (t < 20)
            _, z, _ = lsim((psi.A, psi.B, psi.C, psi.D), np.column_stack([v, phi(v)]), t)
            f = np.einsum("ti,ij,tj->t", z, P, z)
            assert _cumulative(f, dt)[-1] >= 0.5 * _cumulative(np.abs(f), dt)[-1]


# ---------------------------------------------------------- slowly varying
def test_slowly_varying_monotone_in_rate_bound():
    rates = [0.0, 0.05, 0.2, 0.5, 1.0, 2.0, 10.0]
    ms = [SlowlyVarying(r) for r in rates]
    phis = [m.phi for m in ms]
    assert all(a <= b for a, b in zip(phis, phis[1:])) and phis[0] == 0.0
    p11 = np.stack([m.blocks(DENSE)[0][:, 0, 0].real for m in ms])
    p22 = np.stack([m.blocks(DENSE)[2][:, 0, 0].real for m in ms])
    assert np.all(np.diff(p11, axis=0) >= -1e-15)
    assert np.allclose(p22, p22[0])
    assert phis[-1] <= 2.0  # never above the trivial bound 2 ||H||_inf


def test_slowly_varying_phi_validation_and_dissertation_choice():
    assert commutator_bound(None, 1.0) == pytest.approx(1 - math.exp(-2))
    SlowlyVarying(1.25, phi=1.0)  # the dissertation's phi(H, d) = 1 covers d <= 1.2550
    with pytest.raises(DimensionError, match="rate_bound"):
        SlowlyVarying(1.26, phi=1.0)
    with pytest.raises(DimensionError):
        SlowlyVarying(0.5, nu=0.0)
    with pytest.raises(DimensionError):
        SlowlyVarying(-0.1)
    with pytest.raises(StabilityError):
        SlowlyVarying(0.1, H=StateSpace([[0.5]], [[1.0]], [[1.0]]))
    m = SlowlyVarying(0.5, nu=2.0, phi=0.7)
    assert (m.rate_bound, m.nu, m.phi) == (0.5, 2.0, 0.7)
    with pytest.raises(AttributeError):
        m.phi = 0.1


@pytest.mark.parametrize("H", [None, StateSpace([[-1.0, 2.0], [-2.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.1]])],
                         ids=["first-order", "second-order"])
def test_slowly_varying_commutator_and_hard_iqc_in_time_domain(H):
    """||H(delta v) - delta H v|| <= phi ||v|| and int_0^t z' P z >= 0 for every t."""
    rng = np.random.default_rng(5)
    dt, rate = 4e-3, 0.8
    t = np.arange(0.0, 40.0, dt)
    m = SlowlyVarying(rate, H=H, nu=0.3)
    Hs = m.H
    psi, P = m.factor()
    for k in range(2):
        v = np.interp(t, np.linspace(0, 30, 50), rng.standard_normal(50)) * (t < 30)
        delta = np.cos(rate * t + k)  # |delta| <= 1, |delta'| <= rate
        sysH = (Hs.A, Hs.B, Hs.C, Hs.D)
        _, h_dv, _ = lsim(sysH, delta * v, t)
        _, h_v, _ = lsim(sysH, v, t)
        e = h_dv - delta * h_v
        assert np.sqrt(np.sum(e ** 2)) <= m.phi * np.sqrt(np.sum(v ** 2))
        _, z, _ = lsim((psi.A, psi.B, psi.C, psi.D), np.column_stack([v, delta * v]), t)
        assert _cumulative(np.einsum("ti,ij,tj->t", z, P, z), dt).min() >= -1e-9


# ------------------------------------------------------------- attributes
def test_attributes_and_reprs():
    for m in ALL:
        assert isinstance(m, Multiplier) and m.n_v == m.n_d
        assert type(m).__name__ in repr(m)
    assert NormBound().requires_positive and NormBound().hard
    assert not ZamesFalb().hard and not Sector().requires_positive
    assert SlowlyVarying(0.1).hard and ConstantDelay(1.0).hard
    s = Sector(-1.0, 2.0)
    assert (s.alpha, s.beta) == (-1.0, 2.0)
    d = ConstantDelay(0.5, order=1)
    assert (d.max_delay, d.order) == (0.5, 1)
    with pytest.raises(AttributeError):
        d.max_delay = 1.0
    assert repr(d) == "ConstantDelay(max_delay=0.5, order=1)"
    assert repr(ZamesFalb()) == "ZamesFalb(H=1/(s+1))"
    with pytest.raises(DimensionError):
        NormBound(0)
