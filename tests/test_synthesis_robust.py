"""Robust synthesis loop (Table 2.1 steps 1-9) on the F-16 weighted plant at one flight condition."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.iqc import NormBound, Sector, Uncertainty, ZamesFalb
from drake_coop.plants.f16_weights import f16_weighted_plant
from drake_coop.synthesis.robust import analyze, nominal_synthesis, robust_synthesis, scaled_plant


@pytest.fixture(scope="module")
def case():
    G = f16_weighted_plant(15000.0, 0.6)
    unc = Uncertainty(("d", "v"), [NormBound(), Sector(), ZamesFalb()])
    kn = nominal_synthesis(G, unc)
    g_nom, _, _ = analyze(G, kn.controller, unc)
    rob = robust_synthesis(G, unc, max_iter=2, patience=2)
    return G, unc, kn, g_nom, rob


def test_first_scaled_plant_is_the_plant():
    """lambda = (1, 0, 0), gamma = 1: Pi_lambda is the norm bound, Psi+ passes d and v through."""
    G = f16_weighted_plant()
    unc = Uncertainty(("d", "v"), [NormBound(), Sector(), ZamesFalb()])
    Gs = scaled_plant(G, unc, [1.0, 0.0, 0.0], 1.0)
    assert list(Gs.inputs) == ["d_lambda", "w", "u"] and list(Gs.outputs) == ["v_lambda", "z", "y"]
    w = np.logspace(-2, 2, 7)
    ref = G.subsystem(outputs=["v", "z", "y"], inputs=["d", "w", "u"]).freqresp(w)
    assert np.allclose(np.abs(Gs.freqresp(w)), np.abs(ref), rtol=1e-8, atol=1e-10)


def test_gamma_never_increases_and_certificate_verifies(case):
    G, unc, kn, g_nom, rob = case
    gam = [e["gamma"] for e in rob.history]
    assert all(b <= a for a, b in zip(gam, gam[1:]))
    assert rob.gamma == gam[-1] == min(e["gamma_k"] for e in rob.history)
    assert all(r.certificate.verify() for r in rob.analysis)
    assert all(set(e) >= {"gamma", "lambda"} for e in rob.history)


def test_robust_beats_nominal_under_the_same_analysis(case):
    G, unc, kn, g_nom, rob = case
    g_again, _, res = analyze(G, rob.controller, unc)  # the same call as for K_nom
    assert res[0].certificate.verify()
    assert g_again <= rob.gamma * (1 + 1e-3)
    assert g_again < g_nom


def test_needs_a_norm_bound():
    G = f16_weighted_plant()
    with pytest.raises(DimensionError):
        robust_synthesis(G, Uncertainty(("d", "v"), [Sector()]), max_iter=1)


def test_best_of_keeps_k_nom_when_the_loop_ends_above_it():
    from drake_coop.synthesis.robust import RobustSynthesis, best_of

    rob = RobustSynthesis("K_loop", 2.36, {}, None, [])
    assert best_of(rob, 1.91, "K_nom") == (1.91, "K_nom", "K_nom (the robust loop ended above it)")
    assert best_of(rob, 2.5, "K_nom") == (2.36, "K_loop", "robust loop")
