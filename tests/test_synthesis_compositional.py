"""Localized cooperative synthesis against supply rates, alternating with the compositional analysis."""

import math

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.iqc import NormBound, Uncertainty
from drake_coop.iqc.compositional import compositional_performance
from drake_coop.linear import StateSpace, hinf_norm
from drake_coop.lmi import SolveOptions
from drake_coop.network import CooperativeSystem
from drake_coop.synthesis.compositional import compositional_synthesis, supply_transform

FAST = SolveOptions(backend="clarabel", fallback=False)
NB = Uncertainty(("d", "v"), [NormBound()])


def _plant(k):
    """A lightly damped 2-state agent with an uncertain input gain, a control input and a noisy
    measurement; spatial input and output, performance w1 -> z1 = [x1; 0.1 u]."""
    a = 0.3 + 0.1 * k
    A = np.array([[0.0, 1.0], [-1.0 - 0.2 * k, -a]])
    Bd, Bw, Bw1, Bu = (np.array([[0.0], [c]]) for c in (0.3, 1.0, 1.0, 1.0))
    Cv, Cz, Cy = np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]])
    B = np.hstack([Bd, Bw, Bw1, Bu])
    C = np.vstack([Cv, Cz, Cz, np.zeros((1, 2)), Cy])
    D = np.zeros((5, 4))
    D[3, 3] = 0.1                           # z1 = [x1; 0.1 u]
    D[4, 2] = 0.01                          # y = x1 + 0.01 w1
    return StateSpace(A, B, C, D, inputs={"d": 1, "w": 1, "w1": 1, "u": 1}, outputs={"v": 1, "z": 1, "z1": 2, "y": 1},
                      name=f"plant {k + 1}")


def test_supply_transform_completes_the_square():
    rng = np.random.default_rng(1)
    for _ in range(20):
        n_u, n_y = 2, 2
        M = rng.standard_normal((4, 4))
        S = np.block([[np.eye(n_u) * 3, M[:2, 2:]], [M[:2, 2:].T, -np.eye(n_y) * 2]]) + 0.1 * (M + M.T)
        tr = supply_transform(S, n_u)
        if tr is None:
            continue
        Ru, Ty, G = tr
        for _ in range(5):
            u, y = rng.standard_normal(n_u), rng.standard_normal(n_y)
            s = np.r_[u, y] @ S @ np.r_[u, y]
            assert s == pytest.approx(np.sum((Ru @ u) ** 2) - np.sum((Ty @ (y + G @ u)) ** 2), rel=1e-8, abs=1e-9)
    assert supply_transform(np.diag([-1.0, -1.0]), 1) is None     # a negative input weight: no system meets it


def test_localized_loop_certifies_below_k_nom_and_its_certificate_holds():
    agents = [_plant(0), _plant(1), _plant(2)]
    A = np.array([[0, 0, 0], [0.4, 0, 0], [0, 0.4, 0]])
    res = compositional_synthesis(agents, A, NB, scaled=False, max_iter=2, patience=1, options=FAST)
    assert math.isfinite(res.gamma_nom) and res.analysis_nom.verified
    assert res.gamma_rob <= res.gamma_nom * (1 + 1e-9)
    # on this network every localized synthesis meets its supply with room (levels < 1) and the loop
    # improves on K_nom (measured: 0.152 -> 0.127 -> 0.114)
    assert res.k_rob_source == "compositional loop" and res.gamma_rob < 0.9 * res.gamma_nom
    assert all(lv < 1 for lv in res.history[0]["synthesis_levels"])
    assert res.analysis_rob.certificate.verify()
    # the reported K_rob, analysed again from scratch, gives the reported level; its nominal norm is below it
    closed = [G.lft_lower(K, inputs="u", outputs="y") for G, K in zip(agents, res.K_rob)]
    coop = CooperativeSystem(closed, A)
    again = compositional_performance(coop, NB, options=FAST)
    assert again.verified and again.gamma == pytest.approx(res.gamma_rob, rel=1e-4)
    H = coop.lumped()
    assert H.is_stable() and hinf_norm(H.subsystem(outputs="z1", inputs="w1")) <= res.gamma_rob * (1 + 1e-6)
    assert len(res.history) >= 1 and res.notion == "fixed"


def test_localized_synthesis_refuses_grid_agents_and_wrong_controller_counts():
    from drake_coop.linear.lpv import GridLPV, Parameter

    G = _plant(0)
    lpv = GridLPV([Parameter("M", (0.4, 0.6))], {(0.4,): G, (0.6,): G})
    with pytest.raises(DimensionError, match="LTI"):
        compositional_synthesis([lpv, lpv], np.zeros((2, 2)), NB)
    with pytest.raises(DimensionError, match="controllers"):
        compositional_synthesis([G, G], np.array([[0, 0], [0.4, 0]]), NB, K_nom=[None])
