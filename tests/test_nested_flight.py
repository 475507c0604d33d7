"""Drake runs of the nested cooperative F-16 system (drake_coop.systems.nested_flight, its Diagram in
drake_coop.systems.nested_flight_diagram, the scheduled plant in drake_coop.systems.f16_scheduled).

Checked independently: the Drake Diagram (delays 0, constant Mach, linear) against scipy's
``lsim`` of the closed loop assembled from the synthesis StateSpaces (``g_hat`` closed by the
controllers); the delays against a run with the follower cut from its neighbours; the symbolic
scheduled plant against ``f16_short_period``. Controllers are cheap H-inf syntheses
(``nominal_synthesis``, no robust loop).
"""

import logging

import numpy as np
import pytest
from scipy import signal

from drake_coop.errors import DimensionError, EnvelopeError, GroupError, OptionError
from drake_coop.linear.statespace import StateSpace, append
from drake_coop.plants.f16 import f16_short_period
from drake_coop.plants import f16_cooperative as f16c
from drake_coop.plants.f16_weights import F16_WEIGHTS, f16_weighted_plant
from drake_coop.synthesis.coop_plants import g_hat, spatial_plant
from drake_coop.synthesis.robust import nominal_synthesis
from drake_coop.studies.nested.single import single_agent_uncertainty
from drake_coop.studies.nested.table24 import table_graph
from drake_coop.systems import f16_scheduled
from drake_coop.systems import nested_flight as nf
from drake_coop.systems.nested_flight_diagram import MakeNestedFlightDiagram, NestedFlightDiagram

logging.getLogger("drake").setLevel(logging.WARNING)

H_FT, MACH = 15000.0, 0.6
DESIGN = f16c.F16CooperativeDesign()


@pytest.fixture(scope="module")
def case():
    """DP with N = 3: inner K_nom, agents as the synthesis models them, distributed K^i_nom."""
    Ks = nominal_synthesis(f16_weighted_plant(H_FT, MACH), single_agent_uncertainty(), backoff=1e-2).controller
    T = f16c.inner_loop(f16_short_period(H_FT, MACH), Ks)
    A = f16c.edge_weights(table_graph("DP", 3), DESIGN.edge_weight)
    agents = [f16c.cooperative_agent(T, float(A[i].sum()), DESIGN) for i in range(3)]
    from drake_coop.iqc.distributed import kappa

    kap, unc = kappa(A, 1), f16c.edge_uncertainty(DESIGN)
    by_row_sum = {}
    K = []
    for i, G in enumerate(agents):  # agents with equal row sums are identical: one synthesis each
        s = float(A[i].sum())
        if s not in by_row_sum:
            by_row_sum[s] = nominal_synthesis(spatial_plant(G, kap), unc, backoff=1e-2).controller
        K.append(by_row_sum[s])
    return {"Ks": Ks, "A": A, "agents": agents, "K": K}


def _lumped_from(K, N):
    """A lumped controller y (2N) -> u (N): the K^i stacked, plus a cross coupling (agent 3's target
    into K^1's state), so that the stacked wiring is exercised beyond a block diagonal."""
    Kb = append(*K).regroup(inputs={"y": 2 * N}, outputs={"u": N})
    B = Kb.B.copy()
    B[0, 4] += 0.05
    return Kb.copy(B=B)


def _reference(agents, A, K_lumped, t):
    """lsim of g_hat closed by K (w1 = [r0 = 1, n = 0] per agent): alpha, t_i and u_i per agent."""
    Gh = g_hat(agents, A)
    iy = Gh.output_index("y")
    G2 = StateSpace(Gh.A, Gh.B, np.vstack([Gh.C, Gh.C[iy]]), np.vstack([Gh.D, Gh.D[iy]]),
                    inputs=dict(Gh.inputs), outputs=list(Gh.outputs.items()) + [("ym", len(iy))])
    H = G2.lft_lower(K_lumped, inputs="u", outputs="y")
    assert H.is_stable()
    N = A.shape[0]
    w1 = H.input_index("w1")
    Bw = H.B[:, w1[0::2]].sum(axis=1, keepdims=True)           # r0 = 1 into every agent, n = 0
    Dw = H.D[:, w1[0::2]].sum(axis=1, keepdims=True)
    _, yout, _ = signal.lsim((H.A, Bw, H.C, Dw), np.ones_like(t), t)
    ym = yout[:, H.output_index("ym")]
    z1 = yout[:, H.output_index("z1")]
    return ym[:, 1::2].T, ym[:, 0::2].T, z1[:, 1::2].T / F16_WEIGHTS["W_u"], N


def test_plant_polynomial_is_the_f16_model():
    (A0, A1, A2), B, C = f16_scheduled.f16_plant_polynomial(H_FT)
    for m in (0.4, 0.47, 0.63, 0.8):
        P = f16_short_period(H_FT, m)
        assert np.allclose(A0 + m * A1 + m * m * A2, P.A, rtol=1e-12, atol=1e-12)
        assert np.array_equal(B, P.B) and np.array_equal(C, P.C)


def test_paper_delays():
    assert nf.paper_delays(3).tolist() == [0.25, 0.5, 0.75]
    assert nf.paper_delays(4).tolist() == [0.25, 0.5, 0.75, 0.25]


@pytest.mark.parametrize("method", ["distributed", "lumped"])
def test_drake_matches_lsim_without_delays(case, method):
    A, N = case["A"], 3
    Kl = _lumped_from(case["K"], N)
    coop = case["K"] if method == "distributed" else Kl
    run = nf.simulate_nested_flight(A, case["Ks"], coop, method=method, h_ft=H_FT, mach_trajectory=MACH,
                                    delays=None, t_final=6.0, samples=601, accuracy=1e-10)
    # the block-diagonal stack is the distributed controller; the lumped one has the extra coupling
    K_ref = Kl if method == "lumped" else append(*case["K"]).regroup(inputs={"y": 2 * N}, outputs={"u": N})
    alpha, target, u, _ = _reference(case["agents"], A, K_ref, run.t)
    for name, ref, got in (("alpha", alpha, run.alpha), ("target", target, run.target), ("u", u, run.u_coop)):
        scale = np.abs(ref).max()
        assert np.abs(got - ref).max() <= 1e-6 * scale, (name, np.abs(got - ref).max() / scale)
    assert np.allclose(run.mach, MACH) and np.allclose(run.reference[-1], 1.0, atol=1e-3)
    assert run.realtime_factor > 0


def test_delays_hold_back_the_followers(case):
    A, Ks, K = case["A"], case["Ks"], case["K"]
    kw = dict(method="distributed", h_ft=H_FT, mach_trajectory=MACH, t_final=3.0, samples=301, accuracy=1e-9)
    D = nf.paper_delays(3)
    delayed = nf.simulate_nested_flight(A, Ks, K, delays=D, **kw)
    prompt = nf.simulate_nested_flight(A, Ks, K, delays=None, **kw)
    # cut from their neighbours, keeping the leader gain 1 - s_i
    cut = nf.simulate_nested_flight(np.zeros_like(A), Ks, K, leader_weights=1.0 - A.sum(axis=1), **kw)
    assert delayed.info["delays_s"] == [0.25, 0.5, 0.75]
    t = delayed.t
    # vehicle 1 receives nothing: the delays do not touch it
    assert np.abs(delayed.alpha[0] - prompt.alpha[0]).max() < 1e-8
    # followers: the delays change the response ...
    assert np.abs(delayed.alpha[1:] - prompt.alpha[1:]).max() > 1e-3
    # ... and a follower does not react to its predecessor before its own Delta_i
    for i in (1, 2):
        diff = np.abs(delayed.alpha[i] - cut.alpha[i])
        assert diff[t <= D[i]].max() < 1e-8, i
        assert diff[(t > D[i]) & (t <= D[i] + 0.5)].max() > 1e-6, i
        first = t[np.flatnonzero(np.abs(delayed.received[i]) > 0)[0]]
        assert first >= D[i] - 1e-12


def test_mach_schedule_moves_the_plant(case):
    A, Ks, K = case["A"], case["Ks"], case["K"]
    kw = dict(method="distributed", h_ft=H_FT, delays=nf.paper_delays(3), t_final=4.0, samples=401)
    flat = nf.simulate_nested_flight(A, Ks, K, mach_trajectory=MACH, **kw)
    moving = nf.simulate_nested_flight(A, Ks, K, mach_trajectory=[[0.0, 0.6], [2.0, 0.75], [3.0, 0.7]], **kw)
    assert moving.mach[0] == pytest.approx(0.6) and moving.mach[-1] == pytest.approx(0.7)
    assert moving.mach[np.searchsorted(moving.t, 2.0)] == pytest.approx(0.75, abs=1e-9)
    assert np.abs(moving.alpha - flat.alpha).max() > 1e-4
    assert np.all(np.isfinite(moving.alpha))


def test_dead_zone_in_the_loop(case):
    A, Ks, K = case["A"], case["Ks"], case["K"]
    kw = dict(method="distributed", h_ft=H_FT, mach_trajectory=MACH, delays=nf.paper_delays(3), t_final=3.0,
              samples=301, accuracy=1e-9)
    # a small step never reaches the dead zone: the run is the linear one
    small = nf.simulate_nested_flight(A, Ks, K, r0=1e-3, dead_zone=0.01, **kw)
    linear = nf.simulate_nested_flight(A, Ks, K, r0=1e-3, **kw)
    assert np.abs(small.elevator).max() < 0.01
    assert np.abs(small.alpha - linear.alpha).max() <= 1e-9 * np.abs(linear.alpha).max()
    # the unit step saturates the elevator at the dead zone's width; the unstable inner controller
    # (a pole at +9.7 rad/s here) winds up and the run is stopped as diverging
    big = nf.simulate_nested_flight(A, Ks, K, r0=1.0, dead_zone=0.01, **{**kw, "accuracy": 1e-6})
    assert np.abs(big.elevator).max() <= 0.01 + 1e-9
    assert big.info["diverged_at_s"] is not None and big.t[-1] < kw["t_final"]
    assert linear.info["diverged_at_s"] is None and linear.t[-1] == pytest.approx(kw["t_final"])


def test_step_metrics():
    t = np.linspace(0, 10, 1001)
    y = 1 - np.exp(-t) * np.cos(3 * t)
    m = nf.step_metrics(t, y)
    assert 0 < m["overshoot"] < 0.5 and abs(m["steady_state_error"]) < 1e-3
    assert np.all(np.abs(y[t >= m["settling_time_s"]] - 1) <= 0.02)
    assert nf.step_metrics(t, 0.5 * y)["settling_time_s"] == np.inf


def test_bad_inputs_raise(case):
    A, Ks, K = case["A"], case["Ks"], case["K"]
    make = MakeNestedFlightDiagram
    built = make(A, Ks, K, delays=nf.paper_delays(3))
    assert isinstance(built, NestedFlightDiagram) and set(built.logs) == {
        "alpha", "reference", "mach", "elevator", "target", "received", "u_coop"}
    assert built.info["delays_s"] == [0.25, 0.5, 0.75] and built.alpha_port.size() == 3
    with pytest.raises(DimensionError, match="one cooperative controller per agent"):
        make(A, Ks, K[:2])
    with pytest.raises(DimensionError, match="inner controllers for N = 3"):
        make(A, [Ks, Ks], K)
    with pytest.raises(DimensionError, match="3 delays|2 delays"):
        make(A, Ks, K, delays=[0.25, 0.5])
    with pytest.raises(DimensionError, match="agent 2 .*>= 0"):
        make(A, Ks, K, delays=[0.25, -0.5, 0.75])
    with pytest.raises(DimensionError, match="whole number of periods"):
        make(A, Ks, K, delays=[0.25, 0.5, 0.755], period=0.01)
    with pytest.raises(GroupError, match="K\\^2"):
        make(A, Ks, [K[0], K[1].rename(inputs={"y": "meas"}), K[2]])
    with pytest.raises(GroupError, match="lumped cooperative controller K"):
        make(A, Ks, K[0], method="lumped")
    with pytest.raises(OptionError, match="method"):
        make(A, Ks, K, method="central")
    with pytest.raises(DimensionError, match="row 2"):
        make(5 * A, Ks, K)
    with pytest.raises(EnvelopeError, match="Mach 0.9"):
        make(A, Ks, K, mach_trajectory=[[0, 0.6], [5, 0.9]])
    with pytest.raises(DimensionError, match="strictly increasing"):
        make(A, Ks, K, mach_trajectory=[[0, 0.6], [0, 0.7]])
    with pytest.raises(EnvelopeError):
        make(A, Ks, K, h_ft=40000.0)
