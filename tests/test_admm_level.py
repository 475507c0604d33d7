"""Compositional ADMM near the robust-stability limit: the inverse-level form, the residual stop
confirmed by a certificate, and the dual bound's level weights."""

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.iqc import Uncertainty
from drake_coop.iqc.compositional import compositional_performance
from drake_coop.iqc.compositional.admm import AdmmOptions
from drake_coop.iqc.compositional.admm_bound import level_weights
from drake_coop.iqc.norm_bound import NormBound
from drake_coop.lmi import SolveOptions
from drake_coop.network import CooperativeSystem, EdgeUncertainty
from drake_coop.plants import chapter4_agent, random_uncertain_network

FAST = SolveOptions(backend="clarabel", fallback=False)
NB = Uncertainty(("d", "v"), [NormBound()])


def test_inverse_level_admm_agrees_with_central_near_the_robust_stability_limit():
    """A dense 3-agent network with 0.1 s edge delays at level 13.3: in the gamma^2 form ADMM ended
    2.5e-3 above central after 600 iterations; dividing every local LMI by the level (the default)
    takes it within 1e-3 in a few dozen."""
    coop = random_uncertain_network(3, seed=6).with_edge_uncertainty(EdgeUncertainty(max_delay=0.1))
    central = compositional_performance(coop, NB, options=FAST, decomposition="agents")
    assert central.gamma > 10                                   # near the limit: the case of interest
    admm = compositional_performance(coop, NB, method="admm", options=FAST, admm=AdmmOptions(max_iter=200))
    assert AdmmOptions().level == "inverse"
    assert admm.verified and admm.certificate.verify()
    assert central.gamma * (1 - 1e-6) <= admm.gamma <= central.gamma * (1 + 1e-3)
    assert admm.admm["converged"] and admm.iterations < 200
    hist = admm.admm["history"]
    assert hist[-1]["gamma2"] == pytest.approx(central.gamma ** 2, rel=1e-2)   # the iterate's level, as gamma^2


def test_both_level_forms_certify_the_same_family_and_agree_on_a_small_network():
    coop = CooperativeSystem([chapter4_agent()] * 3, [[0, 0, 0], [0.5, 0, 0], [0.3, 0.4, 0]])
    coop = coop.with_edge_uncertainty(EdgeUncertainty(max_delay=0.2))
    central = compositional_performance(coop, decomposition="agents", options=FAST)
    for level in ("inverse", "gamma2"):
        admm = compositional_performance(coop, method="admm", options=FAST, admm=AdmmOptions(level=level, max_iter=300))
        assert admm.verified and admm.certificate.verify(), level
        assert central.gamma * (1 - 1e-6) <= admm.gamma <= central.gamma * (1 + 1e-3), level
        lower = admm.admm["lower_bound"]
        assert lower is None or lower <= central.gamma * (1 + 1e-6), level   # a lower bound, never above


def test_loose_residual_tolerances_do_not_stop_on_a_poor_certificate():
    """With tolerances 1000x the defaults the residuals are met early, where the splits certify a
    level well above the optimum: ADMM tightens its tolerances instead of stopping there."""
    coop = random_uncertain_network(3, seed=6).with_edge_uncertainty(EdgeUncertainty(max_delay=0.1))
    central = compositional_performance(coop, NB, options=FAST, decomposition="agents")
    admm = compositional_performance(coop, NB, method="admm", options=FAST,
                                     admm=AdmmOptions(eps_abs=1e-2, eps_rel=1e-1, max_iter=200))
    tightened = [n for n in admm.notes if "tolerances tightened" in n]
    assert tightened                                              # the first meeting did not stop it
    assert admm.verified and admm.gamma <= central.gamma * (1 + 1e-3)


def test_level_weights_are_the_projection_onto_the_simplex():
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = rng.normal(size=rng.integers(1, 8)) * rng.choice([0.01, 1.0, 10.0])
        w = level_weights(p)
        assert np.all(w >= 0) and w.sum() == pytest.approx(1.0, abs=1e-12)
        # KKT of min |w - p|^2 on the simplex: p - w is one constant theta where w > 0, and p <= theta elsewhere
        theta = (p - w)[w > 0]
        assert np.ptp(theta) < 1e-12
        assert np.all(p[w == 0] <= theta[0] + 1e-12)
    assert level_weights(np.array([0.2, 0.3, 0.5])) == pytest.approx([0.2, 0.3, 0.5])   # on it already


def test_bad_level_form_is_refused():
    with pytest.raises(DimensionError, match="level"):
        AdmmOptions(level="gamma")


def test_a_local_solve_that_fails_numerically_keeps_the_agents_last_step_but_not_for_ever():
    from drake_coop.errors import InfeasibleError
    from drake_coop.iqc.compositional.admm_local import MAX_FAILS, stale_failures

    ok = [{"ok": True, "index": 1, "g": 1.0, "solve_s": 0.1, "build_s": 0.0},
          {"ok": True, "index": 2, "g": 2.0, "solve_s": 0.1, "build_s": 0.0}]
    last, fails = [None, None], [0, 0]
    assert stale_failures(list(ok), last, fails) == ok and last == ok
    failed = {"ok": False, "index": 2, "status": "failed (InsufficientProgress)", "failed": True}
    for k in range(1, MAX_FAILS):
        outs = stale_failures([ok[0], dict(failed)], last, fails)
        assert outs[1]["g"] == 2.0 and outs[1]["solve_s"] == 0.0 and fails == [0, k]   # agent 2's last step
    with pytest.raises(InfeasibleError, match=r"agents \[\(2, 'failed"):
        stale_failures([ok[0], dict(failed)], last, fails)                             # MAX_FAILS in a row
    with pytest.raises(InfeasibleError, match="infeasible"):                         # proven: at once
        stale_failures([ok[0], {"ok": False, "index": 2, "status": "infeasible (...)", "failed": False}],
                       list(ok), [0, 0])
    with pytest.raises(InfeasibleError):                                               # nothing to keep
        stale_failures([ok[0], dict(failed)], [ok[0], None], [0, 0])
