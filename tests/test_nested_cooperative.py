"""Cooperative level of the nested synthesis (drake_coop.synthesis.cooperative), small LTI cases.

The agents are a cheap stand-in for the robustly closed F-16 agent (a stable second-order inner
loop ``ref -> alpha``), so that the whole N = 2 pipeline -- distributed with certificates and its
assembled lumped check, lumped robust synthesis -- runs in well under a minute.
"""

import logging
import math

import numpy as np
import pytest

from drake_coop.errors import DimensionError, OptionError
from drake_coop.linear import hinf_norm
from drake_coop.linear.statespace import StateSpace
from drake_coop.plants import f16_cooperative as f16c
from drake_coop.synthesis import coop_certificates as cc
from drake_coop.synthesis import cooperative as co
from drake_coop.synthesis.coop_plants import cooperative_system, g_group, g_hat
from drake_coop.synthesis.mixed import FAST

logging.getLogger("drake").setLevel(logging.WARNING)

DESIGN = f16c.F16CooperativeDesign()
LOOP = co.CooperativeLoop(max_iter=3, patience=1, analysis_tol=2e-3)
UNC = f16c.edge_uncertainty(DESIGN)


def _inner():
    # alpha / ref = 4 / (s^2 + 2.8 s + 4) (unit DC gain, damping 0.7), noise enters like ref
    return StateSpace([[0.0, 1.0], [-4.0, -2.8]], [[0.0, 0.0], [1.0, 0.0]], [[4.0, 0.0]],
                      inputs={"ref": 1, "n": 1}, outputs={"alpha": 1}, name="inner loop")


@pytest.fixture(scope="module")
def path2():
    A = f16c.edge_weights([[0, 0], [1, 0]], DESIGN.edge_weight)
    agents = [f16c.cooperative_agent(_inner(), A[i].sum(), DESIGN) for i in range(2)]
    return A, agents


@pytest.fixture(scope="module")
def distributed(path2):
    A, agents = path2
    return co.distributed_synthesis(agents, A, UNC, loop=LOOP)


def test_cooperative_agent_signals():
    T = _inner()
    G = f16c.cooperative_agent(T, 0.25, DESIGN)
    # the target t = (1 - s) r0 + received; at DC with u = 0 the loop tracks it: alpha = t
    H = G.subsystem(outputs=["z", "y"], inputs=["w", "w1"])
    dc = H.dcgain()
    assert np.allclose(dc[0], [1.0, 0.75, 0.0], atol=1e-12)      # z = alpha from w, r0, n
    assert np.allclose(dc[1], [1.0, 0.75, 0.0], atol=1e-12)      # y[0] = t
    V = G.subsystem(outputs="v", inputs=["d", "w"]).D           # v_s = eps w, v_tau = w + d_s
    assert np.allclose(V, [[0, 0, DESIGN.topology_variation], [1, 0, 1]])
    with pytest.raises(DimensionError):
        f16c.cooperative_agent(T, 1.5, DESIGN)
    with pytest.raises(DimensionError):
        f16c.edge_weights([[0, 1, 1], [0, 0, 0], [0, 0, 0]], 0.75)


def test_g_hat_matches_group_closed_by_adjacency(path2):
    A, agents = path2
    Gh = g_hat(agents, A)
    assert dict(Gh.inputs) == {"d": 4, "w1": 4, "u": 2} and dict(Gh.outputs) == {"v": 4, "z1": 4, "y": 4}
    # independent: close w = A z on G_group by hand (w[2] = a21 z[1])
    S = g_group(agents)
    L = S.lft_lower(np.kron(A, np.eye(1)), inputs=["w[1]", "w[2]"], outputs=["z[1]", "z[2]"])
    w = np.logspace(-2, 2, 7)
    F1 = Gh.subsystem(outputs="y", inputs="w1").freqresp(w)
    F2 = L.subsystem(outputs=["y[1]", "y[2]"], inputs=["w1[1]", "w1[2]"]).freqresp(w)
    assert np.allclose(F1, F2)


def test_distributed_certificates_imply_cooperative_bound(path2, distributed):
    A, _ = path2
    res = distributed
    assert res.kappa == pytest.approx(2 ** 0.25 * 0.25)
    for a in res.agents:
        assert math.isfinite(a.gamma_rob) and math.isfinite(a.gamma_nom)
        gs = [e["gamma"] for e in a.history]
        assert all(g2 <= g1 for g1, g2 in zip(gs, gs[1:]))             # never increases
        assert a.gamma_rob <= a.gamma_nom * (1 + 1e-9)                   # same analysis
        assert len(a.certificates) == 1 and a.certificates[0].verify()   # the per-agent certificate of K_rob
    assert res.K_rob == [a.K_rob for a in res.agents] and res.solved_agents == 2 and res.executor == "inline"
    for which, check in (("K_nom", False), ("K_rob", True)):
        chk = cc.implied_bound(res, A, which=which, lumped_check=check)
        assert chk.verified, which                                         # assembled certificate verifies
        assert len(chk.certificates) == 1 and chk.certificates[0].verify()
        pt = chk.points[0]
        assert pt.stable
        assert set(chk.as_dict()) == {"gamma", "agents_max", "verified", "points", "tried"}
        assert (chk.gamma, True) in chk.tried
        refused = [lv for lv, ok in chk.tried if not ok and lv < chk.gamma]
        if refused:                                                        # the step holding it was closed
            assert chk.gamma <= max(refused) * (1 + cc.BOUND_RESOLUTION) * (1 + 1e-12)
        if not check:
            assert pt.lumped_gamma is None and set(chk.as_dict()["points"][0]) == {"verified", "stable"}
            continue
        # the independent lumped IQC number of the assembled loop sits below the certified bound,
        # and the nominal H-inf norm below that
        assert pt.nominal_hinf <= pt.lumped_gamma * (1 + 1e-3)
        assert pt.lumped_gamma <= chk.gamma * (1 + 2e-3)


@pytest.mark.parametrize("threshold", [1.0 + 5e-7, 1.0 + 2.5e-3, 1.0 + 0.023, 1.0 + 0.2])
def test_implied_bound_closes_the_ladder_step(path2, distributed, monkeypatch, threshold):
    """Where the assembled certificates first verify above the ladder's first level, the bound is the
    least certified level to within BOUND_RESOLUTION of a refused one (not the ladder's step, which
    doubles); resolution=None keeps the ladder's level. Assembly stubbed: certified iff level >=
    threshold * agents_max."""
    A, _ = path2
    g0 = distributed.gamma_rob

    class _Cert:
        def __init__(self, ok):
            self.ok = ok

        def verify(self):
            return self.ok

    calls = []

    def assemble(cls, A_, kap, uncs, level, options, **kw):
        calls.append(level)
        return _Cert(level >= threshold * g0), []

    monkeypatch.setattr(cc, "assemble_certificate", assemble)
    ladder = cc.implied_bound(distributed, A, which="K_rob", resolution=None)
    fine = cc.implied_bound(distributed, A, which="K_rob")
    for chk in (ladder, fine):
        assert chk.verified and chk.gamma >= threshold * g0 and (chk.gamma, True) in chk.tried
    steps = [g0 * (1 + 1e-6)] + [g0 * (1 + 1e-3 * 2 ** k) for k in range(9)]
    assert ladder.gamma == min(s for s in steps if s >= threshold * g0)     # the first step that verifies
    assert fine.gamma <= ladder.gamma
    below = max([lv for lv, ok in fine.tried if not ok], default=None)
    if below is None:
        assert fine.gamma == ladder.gamma                                    # the first step held it
    else:
        assert below < threshold * g0 <= fine.gamma <= below * (1 + cc.BOUND_RESOLUTION) * (1 + 1e-12)
    with pytest.raises(DimensionError, match="resolution"):
        cc.implied_bound(distributed, A, which="K_rob", resolution=1.5)


def _leader_dc(agents, A, controllers):
    """Steady state of every alpha for a unit leader step: the agents interconnected by A and
    closed by their controllers (alpha taken from the spatial output z before it is consumed)."""
    tagged = []
    for G in agents:
        iz = G.output_index("z")
        tagged.append(StateSpace(G.A, G.B, np.vstack([G.C, G.C[iz]]), np.vstack([G.D, G.D[iz]]),
                                 inputs=dict(G.inputs), outputs={**dict(G.outputs), "alpha": 1}))
    L = cooperative_system(tagged, A).lumped()
    for i, K in enumerate(controllers):
        L = L.lft_lower(K, inputs=f"u[{i + 1}]", outputs=f"y[{i + 1}]")
    N = len(agents)
    S = L.subsystem(outputs=[f"alpha[{i + 1}]" for i in range(N)], inputs=[f"w1[{i + 1}]" for i in range(N)])
    return S.dcgain()[:, ::2].sum(axis=1)           # r0 is the first entry of every w1


def test_distributed_controllers_track_the_leader(path2, distributed):
    """Every vehicle settles on the leader's unit step (the failure of tracking="leader", where the
    per-agent optimum halves the target of a vehicle without neighbours, is the contrast)."""
    A, agents = path2
    for which in ("K_nom", "K_rob"):
        assert np.allclose(_leader_dc(agents, A, getattr(distributed, which)), 1.0, atol=0.02), which
    # W_ref follows the target: with u = 0 a unit-DC inner loop has no steady tracking error from r0 or w
    G = f16c.cooperative_agent(_inner(), 0.25, DESIGN)
    assert np.allclose(G.subsystem(outputs="z1", inputs=["w", "w1"]).dcgain()[0], 0.0, atol=1e-12)
    lead = f16c.F16CooperativeDesign(tracking="leader")
    ag = [f16c.cooperative_agent(_inner(), A[i].sum(), lead) for i in range(2)]
    res = co.distributed_synthesis(ag, A, f16c.edge_uncertainty(lead),
                                   loop=co.CooperativeLoop(max_iter=1, patience=1, analysis_tol=2e-3))
    dc = _leader_dc(ag, A, res.K_nom)
    assert dc[0] < 0.6                                # the vehicle without neighbours: g = 1/2 at the optimum
    with pytest.raises(OptionError, match="tracking"):
        f16c.F16CooperativeDesign(tracking="neighbours")


def test_assembled_certificate_fails_below_the_bound(path2, distributed):
    A, _ = path2
    cls = [cc.agent_closed_loop(p, K) for p, K in zip(distributed.plants, distributed.K_rob)]
    g = distributed.gamma_rob
    cert, _ = cc.assemble_certificate(cls, A, distributed.kappa, distributed.uncertainty, 0.9 * g)
    assert cert is None or not cert.verify()


def test_lumped_robust_synthesis(path2):
    A, agents = path2
    res = co.lumped_synthesis(agents, A, UNC, loop=co.CooperativeLoop(max_iter=2, patience=1, analysis_tol=2e-3))
    gs = [e["gamma"] for e in res.history]
    assert all(g2 <= g1 for g1, g2 in zip(gs, gs[1:]))
    assert min(e["gamma_k"] for e in res.history) == pytest.approx(res.gamma_rob_loop)
    assert res.gamma_rob <= res.gamma_nom * (1 + 1e-9)
    # the storage of the synthesis LMI: G-hat's states and the IQC filters of both agents (4 each)
    assert res.x_size == res.plant.n_states + 2 * 4
    t = res.timing
    assert t.total_s == pytest.approx(t.build_s + t.nominal_s + t.robust_s) and t.analysis_solve_s > 0
    assert res.analysis_nom[0].certificate.verify()
    # the reported K_rob, analysed again from scratch, gives the reported level; its certificate
    # verifies; closed loop stable; nominal norm below the robust level
    from drake_coop.synthesis.robust import analyze

    g, _, rp = analyze(res.plant, res.K_rob, res.uncertainty, ("w1", "z1"), options=FAST, rel_tol=2e-3)
    assert g == pytest.approx(res.gamma_rob, rel=5e-3) and rp[0].certificate.verify()
    H = res.plant.lft_lower(res.K_rob, inputs="u", outputs="y")
    assert H.is_stable()
    assert hinf_norm(H.subsystem(outputs="z1", inputs="w1")) <= res.gamma_rob * (1 + 1e-3)


def test_table24_study_one_row(tmp_path, monkeypatch):
    """The runner on row 1 (distributed only) with the stand-in agents: results keys, checkpoint, resume."""
    import json

    from drake_coop.studies.registry import default_scenario, override_scenario
    from drake_coop.studies.nested import table24

    monkeypatch.setattr(table24, "single_agent_controller",
                        lambda sc: ([None] * len(sc.mach), {"controller": "stand-in", "gamma_single": 1.0, "time_s": 0}))

    def agents(sc, Ks, A):
        return [f16c.cooperative_agent(_inner(), float(A[i].sum()), table24.design_of(sc)) for i in range(A.shape[0])]

    monkeypatch.setattr(table24, "build_agents", agents)
    sc = override_scenario(default_scenario("nested-table24"),
                           {"rows": "1", "lumped_max_agents": "0", "compositional_max_agents": "0",
                            "max_iter": "1", "patience": "1"})
    monkeypatch.setattr(table24, "system_to_dict", lambda K: None)
    monkeypatch.setattr(table24, "system_from_dict", lambda d: None)
    table24.run_table24(sc, tmp_path)
    doc = json.loads((tmp_path / "results.json").read_text())
    (row,) = doc["rows"]
    assert {"graph", "n_agents", "method", "time_s", "gamma_nom", "gamma_rob", "x_size", "paper"} <= set(row)
    assert (row["graph"], row["n_agents"], row["method"]) == ("DP", 2, "distributed")
    assert row["paper"] == {"time_s": 203.79, "gamma_nom": 5.61, "gamma_rob": 4.91, "x_size": 24}
    assert row["gamma_rob"] <= row["gamma_nom"] and row["certificate_check"]["K_rob"]["verified"]
    assert (tmp_path / "elapsed_time.png").is_file() and (tmp_path / "gamma_rob.png").is_file()
    assert "row 1 DP N=2 distributed" in (tmp_path / "index.html").read_text()
    # resume: the checkpointed row is reused, not recomputed
    monkeypatch.setattr(table24, "run_row", lambda *a, **k: (_ for _ in ()).throw(AssertionError("recomputed")))
    table24.run_table24(sc, tmp_path)


def test_table24_study_simulates_row(tmp_path, monkeypatch):
    """Row 2 (DP, N = 3, distributed) with the stand-in agents for the synthesis and a real inner
    K_nom of the F-16: controllers stored in the checkpoint, Drake runs of K_nom and K_rob (the
    cooperative controllers of the stand-in, closed around the F-16 loops), metrics, figure,
    resume with changed simulation settings (no new synthesis), a requested row not computed."""
    import json

    from drake_coop.plants.f16_weights import f16_weighted_plant
    from drake_coop.studies.registry import default_scenario, override_scenario
    from drake_coop.studies.nested import table24
    from drake_coop.synthesis.robust import nominal_synthesis
    from drake_coop.studies.nested.single import single_agent_uncertainty

    def single(sc):
        K = nominal_synthesis(f16_weighted_plant(sc.h_ft, sc.mach[0]), single_agent_uncertainty(), backoff=1e-2)
        return [K.controller], {"controller": "K_nom", "gamma_single": math.nan, "time_s": 0.0}

    monkeypatch.setattr(table24, "single_agent_controller", single)
    implied = cc.implied_bound      # the lumped IQC cross-check of N = 3 (~30 s each) is not this test's subject
    monkeypatch.setattr(cc, "implied_bound", lambda res, A, **kw: implied(res, A, **{**kw, "lumped_check": False}))
    monkeypatch.setattr(table24, "build_agents", lambda sc, Ks, A: [f16c.cooperative_agent(
        _inner(), float(A[i].sum()), table24.design_of(sc)) for i in range(A.shape[0])])
    sc = override_scenario(default_scenario("nested-table24"),
                           {"rows": "2", "simulate_rows": "2,6", "lumped_max_agents": "0", "compositional_max_agents": "0",
                            "max_iter": "1",
                            "patience": "1", "t_final": "4.0", "samples": "401",
                            "mach_trajectory": [[0.0, 0.6], [2.0, 0.7]]})
    table24.run_table24(sc, tmp_path)
    doc = json.loads((tmp_path / "results.json").read_text())
    ck = json.loads((tmp_path / "checkpoint.json").read_text())
    stored = ck["controllers"]["2/distributed"]
    assert len(stored["K_nom"]) == len(stored["K_rob"]) == 3
    assert "controllers" not in doc["rows"][0] and "K_nom" not in doc["rows"][0]
    (sim,) = doc["simulations"]
    assert (sim["row"], sim["method"], sim["figure"]) == (2, "distributed", "Fig. 2.12")
    assert sim["delays_used_s"] == [0.25, 0.5, 0.75] and sim["mach_trajectory"] == [[0.0, 0.6], [2.0, 0.7]]
    for lab in ("K_nom", "K_rob"):
        m = sim[lab]
        assert math.isfinite(m["max_abs_elevator_rad"]) and m["max_abs_elevator_rad"] > 0
        for i, v in enumerate(m["vehicles"]):
            assert math.isfinite(v["overshoot"]) and math.isfinite(v["steady_state_error"])
            assert v["settling_time_s"] is not None                      # a number or "inf", never NaN
            if i == 0:
                assert not v["receives"] and v["first_received_s"] is None
            else:                                                         # no neighbour signal before Delta_i
                assert v["first_received_s"] >= v["delay_s"] == [0.25, 0.5, 0.75][i]
    assert (tmp_path / "sim_row2_distributed.png").is_file()
    assert any("row 6" in n and "skipped" in n for n in doc["notes"])
    # resume with other simulation settings: syntheses reused, simulation redone
    monkeypatch.setattr(table24, "run_row", lambda *a, **k: (_ for _ in ()).throw(AssertionError("recomputed")))
    sc2 = override_scenario(sc, {"t_final": "2.0", "samples": "201", "dead_zone": "0.01"})
    table24.run_table24(sc2, tmp_path)
    doc2 = json.loads((tmp_path / "results.json").read_text())
    (sim2,) = doc2["simulations"]
    assert sim2["t_final"] == 2.0 and sim2["K_rob"]["max_abs_elevator_rad"] <= 0.01 + 1e-9
    assert "diverged_at_s" in sim2["K_rob"]      # the unit step behind the dead zone may diverge: reported


def test_inner_start_and_lumped_handoff_are_checked():
    from drake_coop.errors import ScenarioError
    from drake_coop.studies.registry import scenario_from_dict

    sc = scenario_from_dict({"study": "nested-table24"})
    assert sc.inner_start == "nominal" and sc.lumped_handoff is None
    for bad in ({"inner_start": "warm"}, {"lumped_handoff": 1.5}, {"lumped_handoff": 0.0}):
        with pytest.raises(ScenarioError):
            scenario_from_dict({"study": "nested-table24", **bad})
    with pytest.raises(DimensionError, match="handoff"):
        co.CooperativeLoop(handoff=0.0)


def test_loop_hinf_method_reaches_every_synthesis(path2, monkeypatch):
    """``CooperativeLoop.hinf_method`` is the method of every H-inf synthesis of the per-agent loops (K_nom and
    the robust loop's), and an unknown one is an OptionError naming the loop or the scenario key."""
    from drake_coop.errors import ScenarioError
    from drake_coop.studies.registry import scenario_from_dict
    from drake_coop.synthesis import robust as rb

    real, used = rb.hinf_synthesis, []

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        used.append((kwargs.get("method"), out.timing["method"]))
        return out

    monkeypatch.setattr(rb, "hinf_synthesis", spy)
    A, agents = path2
    loop = co.CooperativeLoop(max_iter=1, patience=1, analysis_tol=2e-3)
    for method in ("riccati", "lmi"):
        used.clear()
        res = co.distributed_synthesis(agents, A, UNC,
                                       loop=co.CooperativeLoop(**{**loop.__dict__, "hinf_method": method}))
        assert len(used) >= 2 * len(agents) and set(used) == {(method, method)}
        assert all(math.isfinite(a.gamma_nom) and math.isfinite(a.gamma_rob) for a in res.agents)
    with pytest.raises(OptionError, match="CooperativeLoop"):
        co.CooperativeLoop(hinf_method="dgkf")
    assert scenario_from_dict({"study": "nested-table24"}).hinf_method == "auto"
    with pytest.raises(ScenarioError, match="hinf_method"):
        scenario_from_dict({"study": "nested-table24", "hinf_method": "dgkf"})


def test_riccati_method_is_refused_for_grid_lpv_plants(path2):
    """A grid LPV plant is synthesized by the LMIs of lpv_synthesis: asking for the Riccati path is an
    OptionError before any SDP, not a silent LMI synthesis."""
    from drake_coop.linear.lpv import GridLPV, Parameter
    from drake_coop.synthesis.coop_plants import spatial_plant
    from drake_coop.synthesis.robust import nominal_synthesis

    _, agents = path2
    G = spatial_plant(agents[1], 0.5, (UNC.d_group, UNC.v_group))
    grid = GridLPV([Parameter("M", (0.5, 0.7), 0.0)], {(0.5,): G, (0.7,): G})
    with pytest.raises(OptionError, match="grid LPV"):
        nominal_synthesis(grid, UNC, hinf_method="riccati")
    with pytest.raises(OptionError, match="H-inf method"):
        nominal_synthesis(G, UNC, hinf_method="dgkf")


def test_kyp_witnesses_certify_at_or_below_the_lmi_ones(path2, distributed, monkeypatch):
    """The assembled certificate from the agents' KYP witnesses (``witness="auto"``) verifies on the lumped
    LMI like the one from clarabel's most strictly feasible points (``"lmi"``), at a level no higher,
    and above the independent lumped IQC level of the same loop; an unknown witness is an OptionError."""
    A, _ = path2
    auto = cc.implied_bound(distributed, A, which="K_nom", lumped_check=True)
    lmi = cc.implied_bound(distributed, A, which="K_nom", witness="lmi")
    for chk in (auto, lmi):
        assert chk.verified and chk.certificates[0].verify()
    assert auto.gamma <= lmi.gamma * (1 + 1e-12)
    assert auto.points[0].lumped_gamma <= auto.gamma * (1 + 2e-3)
    cls = [cc.agent_closed_loop(p, K) for p, K in zip(distributed.plants, distributed.K_nom)]
    def no_lmi(*args, **kwargs):
        raise AssertionError("the KYP witnesses assemble: no per-agent LMI is solved")

    with monkeypatch.context() as m:
        m.setattr(cc, "scaled_margin", no_lmi)
        cert, per_agent = cc.assemble_certificate(cls, A, distributed.kappa, distributed.uncertainty, auto.gamma)
    assert cert.verify() and len(per_agent) == 2
    with pytest.raises(OptionError, match="witness"):
        cc.assemble_certificate(cls, A, distributed.kappa, distributed.uncertainty, auto.gamma, witness="sdp")
    with pytest.raises(OptionError, match="witness"):
        cc.implied_bound(distributed, A, which="K_nom", witness="sdp")
