"""Robust synthesis loop (Table 2.1 steps 1-9) on the F-16 weighted plant at one flight condition."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.iqc import NormBound, Sector, Uncertainty, ZamesFalb
from drake_coop.plants.f16_weights import f16_weighted_plant
from drake_coop.iqc.scaled import NOMINAL_START
from drake_coop.synthesis.robust import (HANDOFF_MARGIN, analyze, nominal_synthesis, robust_synthesis,
                                         scaled_plant)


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
    from drake_coop.synthesis.robust import BestController, RobustSynthesis, best_of

    rob = RobustSynthesis("K_loop", 2.36, {}, None, [])
    assert best_of(rob, 1.91, "K_nom") == BestController(1.91, "K_nom", "K_nom (the robust loop ended above it)")
    assert best_of(rob, 2.5, "K_nom") == BestController(2.36, "K_loop", "robust loop")


def test_handoff_multipliers_give_the_synthesis_room(case):
    """Why step 9 hands over the multipliers of largest norm-bound weight: with the analysis' own
    (lambda_1 at its floor) the scaled plant's norm is pinned at the scale for every controller;
    with the handoff ones K_nom is strictly inside and the synthesis optimum is below the scale."""
    from drake_coop.iqc.scaled import synthesis_multipliers
    from drake_coop.linear import hinf_norm
    from drake_coop.synthesis import hinf_synthesis

    G, unc, kn, g_nom, rob = case
    Gp = G.subsystem(outputs=["v", "z", "y"], inputs=["d", "w", "u"])
    _, lam, res = analyze(G, kn.controller, unc)
    assert lam["norm_bound"] < 1e-4
    pinned = scaled_plant(Gp, unc, list(lam.values()), g_nom)
    assert hinf_norm(pinned.lft_lower(kn.controller, inputs="u", outputs="y")) >= g_nom * (1 - 1e-3)
    level = g_nom * (1 + HANDOFF_MARGIN)
    H = G.lft_lower(kn.controller, inputs="u", outputs="y")
    lam_h = synthesis_multipliers(H, unc, ("w", "z"), level)
    assert lam_h is not None and lam_h[0] > 1e-3 and np.all(lam_h >= 0)
    scl = scaled_plant(Gp, unc, lam_h, level)
    assert hinf_norm(scl.lft_lower(kn.controller, inputs="u", outputs="y")) <= level * (1 + 1e-4)
    assert hinf_synthesis(scl).gamma_opt < 0.98 * level
    # refused below the least level
    assert synthesis_multipliers(H, unc, ("w", "z"), 0.5 * g_nom) is None


def test_start_from_k_nom_improves_on_it(case):
    G, unc, kn, g_nom, _ = case
    rob = robust_synthesis(G, unc, max_iter=2, patience=2, start=(kn.controller, g_nom))
    first = rob.history[0]
    assert first["gamma_scale"] == pytest.approx(g_nom * (1 + HANDOFF_MARGIN))
    assert first["lambda_used"][0] > 1e-3  # the handoff multipliers, not lambda = (1, 0, 0)
    assert rob.gamma < 0.9 * g_nom
    g_again, _, res = analyze(G, rob.controller, unc)
    assert res[0].certificate.verify() and g_again <= rob.gamma * (1 + 1e-3)


def test_handoff_and_start_errors():
    G = f16_weighted_plant()
    unc = Uncertainty(("d", "v"), [NormBound(), Sector()])
    with pytest.raises(DimensionError, match="handoff"):
        robust_synthesis(G, unc, max_iter=1, handoff=0.0)
    with pytest.raises(DimensionError, match="start needs handoff"):
        robust_synthesis(G, unc, max_iter=1, handoff=None, start=("K", 1.0))
    with pytest.raises(DimensionError, match="finite and > 0"):
        robust_synthesis(G, unc, max_iter=1, start=("K", float("nan")))


def test_grid_loop_with_frozen_storage_beats_k_nom():
    """On the Mach grid the frozen storage (R, S of each point free; what the frozen-point analysis
    measures) lets the loop beat K_nom; the first iterate already does (measured 2.61 -> 1.84)."""
    from drake_coop.plants.f16_weights import f16_weighted_lpv

    P = f16_weighted_lpv(15000.0, [0.4, 0.6, 0.8])
    unc = Uncertainty(("d", "v"), [NormBound(), Sector(), ZamesFalb()])
    storage = (2, {"M": 0.0})
    kn = nominal_synthesis(P, unc, storage=storage)
    g_nom, _, _ = analyze(P, kn.controller, unc)
    rob = robust_synthesis(P, unc, max_iter=1, storage=storage, start=(kn.controller, g_nom))
    assert len(rob.history[0]["lambda_used"]) == 3  # one multiplier per grid point
    assert rob.gamma < 0.9 * g_nom
    g_again, _, res = analyze(P, rob.controller, unc)
    assert all(r.certificate.verify() for r in res) and g_again <= rob.gamma * (1 + 1e-3)
    assert all(v["certificate"].verify() for v in rob.synthesis.points.values())


def test_handoff_multipliers_by_kyp_match_the_lmi(case):
    """The frequency-domain branch (used above 40 states) on the same loop: the same kind of
    multipliers, K_nom strictly inside the scaled plant's bound."""
    from drake_coop.iqc.scaled import synthesis_multipliers
    from drake_coop.linear import hinf_norm

    G, unc, kn, g_nom, _ = case
    level = g_nom * (1 + HANDOFF_MARGIN)
    H = G.lft_lower(kn.controller, inputs="u", outputs="y")
    lam_lmi = synthesis_multipliers(H, unc, ("w", "z"), level)
    lam_kyp = synthesis_multipliers(H, unc, ("w", "z"), level, max_lmi_states=0)
    assert lam_kyp is not None and lam_kyp[0] > 0.1 * lam_lmi[0]
    Gp = G.subsystem(outputs=["v", "z", "y"], inputs=["d", "w", "u"])
    scl = scaled_plant(Gp, unc, lam_kyp, level)
    assert hinf_norm(scl.lft_lower(kn.controller, inputs="u", outputs="y")) <= level * (1 + 1e-4)


def test_initial_weights_replace_steps_1_2(case):
    G, unc, kn, g_nom, _ = case
    _, lam, _ = analyze(G, kn.controller, unc)
    rob = robust_synthesis(G, unc, max_iter=1, initial=(lam, g_nom), handoff=None)
    assert rob.history[0]["gamma_scale"] == g_nom
    assert rob.history[0]["lambda_used"] == pytest.approx(list(lam.values()))
    with pytest.raises(DimensionError, match="initial lambdas"):
        robust_synthesis(G, unc, max_iter=1, initial=([1.0], 1.0))


def test_analysis_from_the_nominal_start(case):
    """``start="nominal"``: the search's first level is NOMINAL_START times the loop's nominal gain (w -> z,
    a lower bound of the level), and it ends at the same least level as from the default start."""
    from drake_coop.linear import hinf_norm
    from drake_coop.synthesis.robust import _frozen_loops

    G, unc, kn, g_nom, _ = case
    g, _, res = analyze(G, kn.controller, unc, start="nominal")
    H = _frozen_loops(G, kn.controller, "u", "y")[0]
    nominal = float(hinf_norm(H.subsystem(outputs=["z"], inputs=["w"])))
    assert res[0].history[0]["gamma"] == pytest.approx(NOMINAL_START * nominal, rel=1e-12)
    assert nominal <= g and res[0].certificate.verify()
    assert g == pytest.approx(g_nom, rel=2e-4)   # both within the search's rel_tol (1e-4) of the least level
    with pytest.raises(DimensionError, match="start"):
        analyze(G, kn.controller, unc, start="lowest")
