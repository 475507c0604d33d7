"""Identical agent problems solved once: the content key of agent problems, the assembled certificate
of identical agents, and agent results reused across teams (distributed synthesis, ``solved``).

The agents are the cheap stand-in of tests/test_nested_cooperative.py (a stable second-order inner
loop in place of the robustly closed F-16 agent)."""

import logging
import math

import numpy as np
import pytest

from drake_coop.errors import DimensionError
from drake_coop.linear.statespace import StateSpace
from drake_coop.parallel import InlineExecutor
from drake_coop.plants import f16_cooperative as f16c
from drake_coop.synthesis import coop_certificates as cc
from drake_coop.synthesis import cooperative as co
from drake_coop.synthesis.coop_plants import content_key

logging.getLogger("drake").setLevel(logging.WARNING)

DESIGN = f16c.F16CooperativeDesign()
LOOP = co.CooperativeLoop(max_iter=2, patience=1, analysis_tol=2e-3)


def _inner():
    return StateSpace([[0.0, 1.0], [-4.0, -2.8]], [[0.0, 0.0], [1.0, 0.0]], [[4.0, 0.0]],
                      inputs={"ref": 1, "n": 1}, outputs={"alpha": 1}, name="inner loop")


def _team(graph):
    A = f16c.edge_weights(graph, DESIGN.edge_weight)
    return A, [f16c.cooperative_agent(_inner(), A[i].sum(), DESIGN) for i in range(A.shape[0])]


PATH3 = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
CYCLE3 = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]


@pytest.fixture(scope="module")
def path3():
    A, agents = _team(PATH3)
    solved = {}
    res = co.distributed_synthesis(agents, A, f16c.edge_uncertainty(DESIGN), loop=LOOP, dedupe=True, solved=solved)
    return A, agents, res, solved


def test_content_key_is_the_numbers():
    G1 = f16c.cooperative_agent(_inner(), 0.25, DESIGN)
    G2 = f16c.cooperative_agent(_inner(), 0.25, DESIGN)      # built again: the same numbers
    u1, u2 = f16c.edge_uncertainty(DESIGN), f16c.edge_uncertainty(DESIGN)
    assert G1 is not G2 and u1 is not u2
    assert content_key([G1], u1) == content_key([G2], u2)
    assert content_key([G1], u1) != content_key([f16c.cooperative_agent(_inner(), 0.5, DESIGN)], u1)
    assert content_key([G1], u1) != content_key([G1.copy(A=G1.A + 1e-6)], u1)
    # another uncertainty (a longer delay), or the same matrices under other group names: another problem
    other = f16c.edge_uncertainty(f16c.F16CooperativeDesign(max_delay=0.5))
    assert content_key([G1], u1) != content_key([G1], other)
    assert content_key([G1]) != content_key([G1.regroup(inputs={"all": G1.n_inputs})])


@pytest.mark.parametrize("witness", ["auto", "kyp", "lmi"])
def test_identical_agents_share_one_assembled_lmi(path3, monkeypatch, witness):
    """Agents 2 and 3 of the path are the same problem: per level and witness source one per-agent
    problem each for agents 1 and 2, none for 3; the assembled certificate is still checked on the
    lumped LMI of all three loops. ``"lmi"`` never runs the KYP search, ``"kyp"`` never the LMI."""
    A, _, res, _ = path3
    assert res.solved_agents == 2 and res.reused_agents == 0
    calls = []

    def spy(name, orig):
        def f(H, u, perf, gamma, **kw):
            calls.append((name, gamma))
            return orig(H, u, perf, gamma, **kw)
        return f

    monkeypatch.setattr(cc, "scaled_margin", spy("lmi", cc.scaled_margin))
    monkeypatch.setattr(cc, "kyp_scaled_margin", spy("kyp", cc.kyp_scaled_margin))
    chk = cc.implied_bound(res, A, which="K_rob", witness=witness)
    assert chk.verified and chk.certificates[0].verify()
    levels = sorted({g for _, g in calls})
    assert chk.gamma == levels[-1]
    assert all(calls.count(c) <= 2 for c in set(calls))          # agent 3 never: it is agent 2's problem
    assert 2 in (calls.count(("kyp", chk.gamma)), calls.count(("lmi", chk.gamma)))
    assert {name for name, _ in calls} <= ({"kyp", "lmi"} if witness == "auto" else {witness})
    cls = [cc.agent_closed_loop(p, K) for p, K in zip(res.plants, res.K_rob)]
    cert, per_agent = cc.assemble_certificate(cls, A, res.kappa, res.uncertainty, chk.gamma, witness=witness)
    assert len(per_agent) == 3 and per_agent[2] is per_agent[1] and per_agent[0] is not per_agent[1]
    assert cert is not None and cert.verify()
    # it certifies the lumped loop of all three agents, not of two
    assert cert.ext.n_states == sum(c.ext.n_states for c in per_agent)


def test_agents_solved_in_an_earlier_team_are_reused(path3, monkeypatch):
    """The directed cycle of three has the path's followers as agents (same kappa, one neighbour each):
    with the path's results at hand nothing is solved, and the results are the path's."""
    A_p, _, res_p, solved = path3
    A, agents = _team(CYCLE3)
    res = co.distributed_synthesis(agents, A, f16c.edge_uncertainty(DESIGN), loop=LOOP, dedupe=True, solved=solved)
    assert res.kappa == pytest.approx(res_p.kappa)
    assert res.solved_agents == 0 and res.reused_agents == 1 and len(res.agents) == 3
    follower = res_p.agents[1]
    for a in res.agents:
        assert a.gamma_rob == follower.gamma_rob and a.gamma_nom == follower.gamma_nom
        assert np.array_equal(a.K_rob.A, follower.K_rob.A)
    chk = cc.implied_bound(res, A, which="K_rob")
    assert chk.verified and math.isfinite(chk.gamma)
    # a changed loop setting is another problem: solved, not reused (its job is not run here)
    ran = []
    monkeypatch.setattr(co, "_agent_job", lambda job: ran.append(job) or follower)
    out = co.distributed_synthesis(agents, A, f16c.edge_uncertainty(DESIGN), dedupe=True, solved=solved,
                                   loop=co.CooperativeLoop(max_iter=1, patience=1, analysis_tol=2e-3))
    assert len(ran) == 1 and out.solved_agents == 1 and out.reused_agents == 0


def test_both_bounds_side_by_side_equal_the_single_calls(path3):
    """implied_bounds runs K_nom's and K_rob's implied_bound as two jobs on an executor (the workers
    get the result without the agents' histories): the same levels, checks and certificates."""
    A, _, res, _ = path3
    both = cc.implied_bounds(res, A, executor="inline")
    assert set(both) == {"K_nom", "K_rob"}
    for k, b in both.items():
        one = cc.implied_bound(res, A, which=k)
        assert b.as_dict() == one.as_dict()
        assert b.verified and all(c.verify() for c in b.certificates)
    assert cc.implied_bounds(res, A, which=("K_rob",))["K_rob"].gamma == both["K_rob"].gamma
    with pytest.raises(DimensionError, match="K_nom"):
        cc.implied_bounds(res, A, which=("K_best",))


def test_teams_in_one_map_equal_team_by_team(path3):
    """distributed_syntheses: the agent problems of a path and a cycle of three in one map give the
    results of the teams solved one after another (the same numbers), each distinct problem solved once
    (the cycle's agents are the path's followers), and the checks of both in one map equal theirs."""
    A_p, agents_p, res_p, solved_p = path3
    A_c, agents_c = _team(CYCLE3)
    unc = f16c.edge_uncertainty(DESIGN)
    solved, calls = {}, []
    teams = [{"agents": agents_p, "adjacency": A_p, "uncertainty": unc, "loop": LOOP, "dedupe": True},
             {"agents": agents_c, "adjacency": A_c, "uncertainty": unc, "loop": LOOP, "dedupe": True}]
    ex = InlineExecutor()
    ex_map = ex.map

    def counting_map(fn, items, on_result=None):
        calls.append(len(items))
        return ex_map(fn, items, on_result=on_result)

    ex.map = counting_map
    both = co.distributed_syntheses(teams, executor=ex, solved=solved)
    assert calls == [2] and len(solved) == 2  # leader and follower; the cycle's agents are the followers
    ref_c = co.distributed_synthesis(agents_c, A_c, unc, loop=LOOP, dedupe=True, solved=dict(solved_p))  # as a table
    for got, ref in ((both[0], res_p), (both[1], ref_c)):
        assert (got.gamma_nom, got.gamma_rob, got.kappa) == (ref.gamma_nom, ref.gamma_rob, ref.kappa)
        assert all(np.array_equal(a.K_rob.A, b.K_rob.A) and np.array_equal(a.K_nom.C, b.K_nom.C)
                   for a, b in zip(got.agents, ref.agents))
        assert got.solved_agents == 0 and got.reused_agents == len(set(map(id, got.agents)))
    checks = cc.implied_bounds_of(both, [A_p, A_c], executor="inline")
    assert [sorted(c) for c in checks] == [["K_nom", "K_rob"]] * 2
    assert checks[0]["K_rob"].as_dict() == cc.implied_bound(res_p, A_p, which="K_rob").as_dict()
    with pytest.raises(DimensionError, match="2 results, 1 adjacencies"):
        cc.implied_bounds_of(both, [A_p], executor="inline")
    with pytest.raises(DimensionError, match="unknown team arguments"):
        co.distributed_syntheses([{"agents": agents_p, "adjacency": A_p, "uncertainty": unc, "speed": 2}])


def test_a_batch_of_rows_gives_the_row_by_row_entries(path3):
    """The study's batch schedule (run_distributed_batch) gives each row the entry of the row-by-row
    path (distributed_entry on its own synthesis and checks): the same gammas, verdicts and per-agent
    numbers; only the timing fields differ."""
    from types import SimpleNamespace

    from drake_coop.studies.nested.table24_batch import distributed_entry, run_distributed_batch

    A_p, agents_p, res_p, solved = path3
    A_c, agents_c = _team(CYCLE3)
    unc = f16c.edge_uncertainty(DESIGN)
    sc = SimpleNamespace(dedupe=True, lumped_check_max_agents=0)
    rows = [({"row": r, "n_agents": 3}, 0.0, A, ag, unc, LOOP) for r, A, ag in ((1, A_p, agents_p), (2, A_c, agents_c))]
    out, batch = run_distributed_batch(rows, sc, executor="inline")
    assert sorted(out) == [1, 2] and batch["agent_jobs"] == 2 and batch["rows"] == [1, 2]
    timing = {"time_s", "build_s", "synthesis_wall_s", "check_s", "time_per_iteration_s", "solved_agents",
              "reused_agents", "batch", "per_agent"}
    for (r, A, ag) in ((1, A_p, agents_p), (2, A_c, agents_c)):
        res = co.distributed_synthesis(ag, A, unc, loop=LOOP, dedupe=True, solved=dict(solved))  # solved already
        ref, _ = distributed_entry({"row": r, "n_agents": 3}, res, cc.implied_bounds(res, A), 0.0, 0.0)
        got = out[r][0]
        assert got["batch"] is True and got["check_s"] is None
        assert {k: v for k, v in got.items() if k not in timing} == {k: v for k, v in ref.items() if k not in timing}
        assert [{k: v for k, v in a.items() if k != "wall_s"} for a in got["per_agent"]] == \
            [{k: v for k, v in a.items() if k != "wall_s"} for a in ref["per_agent"]]
