"""The walk studies' scenarios (gain ranges), the sweep (runs, checkpoint, resume) and the figures' layout."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from drake_coop.errors import ScenarioError
from drake_coop.studies.registry import default_scenario, scenario_from_dict
from drake_coop.studies.walk import GAIN_RANGES, WalkPhysics, WalkSweepScenario
from drake_coop.studies.walk.figures import closed_loop_figure, label_overlaps
from drake_coop.studies.walk.sweep import GainCheck, PushLadder, TurnSweep, run_specs, run_walk_sweep
from drake_coop.studies.walk.sweep_report import largest_recovered


@pytest.mark.parametrize("key,value", [("kp", 25.0), ("kp", 61.0), ("attitude_gain", 0.0), ("yaw_gain", 3.0)])
def test_a_gain_outside_its_working_range_is_refused_with_the_range(key, value):
    lo, hi = GAIN_RANGES[key]
    with pytest.raises(ScenarioError, match=rf"\[{lo:g}, {hi:g}\]"):
        scenario_from_dict({"study": "walk", "physics": {key: value}})
    WalkPhysics(**{key: lo}), WalkPhysics(**{key: hi})                    # the ends are accepted


def test_kd_is_checked_against_kp():
    """kd's working range is a damping time kd / kp: kd = 1 is refused at kp = 60 (its range is
    [1.2, 2.0]), accepted at kp = 40; null takes 0.025 s x kp."""
    from drake_coop.studies.walk import kd_of

    with pytest.raises(ScenarioError, match=r"\[1.2, 2\] Nm s/rad at kp = 60"):
        scenario_from_dict({"study": "walk", "physics": {"kp": 60.0, "kd": 1.0}})
    assert scenario_from_dict({"study": "walk", "physics": {"kp": 40.0, "kd": 1.0}}).physics.kd == 1.0
    assert kd_of(WalkPhysics(kp=60.0)) == pytest.approx(1.5)
    with pytest.raises(ScenarioError, match="kp"):
        scenario_from_dict({"study": "walk-sweep", "kp": [30.0, 70.0]})


def test_sweep_runs_cover_the_grid_with_unique_ids():
    sc = default_scenario("walk-sweep")
    specs = run_specs(sc)
    grid = [s for s in specs if s.kind == "grid"]
    assert len(grid) == len(sc.commands_mps) * len(sc.mu) * (1 + len(sc.push_directions)) * len(sc.kp)
    assert len({s.run_id for s in specs}) == len(specs)
    pushed = [s for s in grid if s.push_N_s]
    assert all(s.push_steps == tuple(range(sc.push_every, sc.steps + 1, sc.push_every)) for s in pushed)
    assert {g.name for g in sc.gain_checks} == {"kd", "attitude_gain", "yaw_gain"}
    assert sorted(g.value for g in sc.gain_checks if g.name == "kd") == pytest.approx([0.8, 40 / 30], abs=1e-3)


def test_largest_recovered_impulse_stops_at_the_first_failure():
    runs = [{"kind": "push_ladder", "push_direction": "forward", "push_Ns": j, "completed": ok}
            for j, ok in ((0.6, True), (1.2, True), (1.8, False), (2.4, True))]
    assert largest_recovered(runs, "forward") == 1.2
    assert largest_recovered(runs, "left") is None


def test_tiny_sweep_writes_runs_and_resumes_from_its_checkpoint(tmp_path):
    """Two 2-step runs in physics: results.json runs[] has the issue's keys; a rerun reuses the checkpoint."""
    sc = replace(WalkSweepScenario(), steps=2, commands_mps=[0.1], mu=[0.8], push_directions=[], push_N_s=0.0,
                 kp=[30.0, 60.0], gain_checks=[], push_ladder=PushLadder(directions=[], impulses_N_s=[]),
                 turning=TurnSweep(yaw_rates=[]), meshcat_pushed_run=False)
    doc = run_walk_sweep(sc, tmp_path)
    assert doc["runs_this_call"] == 2
    saved = json.loads((tmp_path / "results.json").read_text())
    for r in saved["runs"]:
        for key in ("command_mps", "mu", "push_Ns", "kp", "steps_walked", "fell", "velocity_second_half_mps",
                    "heading_error_deg", "lateral_drift_m_per_step", "max_foot_slip_m"):
            assert key in r
        assert r["steps_walked"] == 2 and r["fell"] is False
    assert {r["kp"] for r in saved["runs"]} == {30.0, 60.0}
    assert (tmp_path / "checkpoint.json").is_file() and list(tmp_path.glob("*.png"))
    again = run_walk_sweep(sc, tmp_path)
    assert again["runs_this_call"] == 0 and again["runs"] == doc["runs"]
    other = run_walk_sweep(replace(sc, kp=[45.0]), tmp_path)     # other settings: the checkpoint is not reused
    assert other["runs_this_call"] == 1


def _phys(n=300):
    t = np.linspace(0.01, 3.0, n)
    return {"t": t, "base_position_I": np.c_[0.1 * t, 0.35 + 0.005 * np.sin(9 * t), 0.01 * np.sin(6 * t)],
            "tilt_deg": 2 * np.abs(np.sin(5 * t)), "yaw_rad": 0.02 * np.sin(t), "psi_ref_rad": np.zeros(n),
            "normal_force_N": {"R": 58 * (np.sin(12 * t) > 0), "L": 58 * (np.sin(12 * t) <= 0)},
            "cross_track_m": 0.01 * np.sin(6 * t)}


def test_closed_loop_figure_has_no_overlapping_labels():
    assert label_overlaps(closed_loop_figure(_phys(), 0.1)) == []


def test_overlap_check_finds_the_old_twin_axis_layout():
    """The layout the closed-loop figure had (a twin y axis on the left of two panels) is flagged."""
    from drake_coop.report import new_figure

    p = _phys()
    fig = new_figure(9, 4)
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(p["t"], p["base_position_I"][:, 1])
    ax2 = ax.twinx()
    ax2.plot(p["t"], p["tilt_deg"])
    ax.set_ylabel("base height [m]"), ax2.set_ylabel("tilt [deg]")
    ax = fig.add_subplot(1, 2, 2)
    ax.plot(p["t"], p["normal_force_N"]["R"])
    ax.set_ylabel("normal force [N]")
    assert label_overlaps(fig)


def test_gain_check_names_are_the_ranged_gains():
    assert {f.name for f in GainCheck.__dataclass_fields__.values()} == {"name", "value"}
    with pytest.raises(ScenarioError, match="outside its working range"):
        scenario_from_dict({"study": "walk-sweep", "gain_checks": [{"name": "kd", "value": 5.0}]})
    with pytest.raises(ScenarioError, match="outside its working range"):
        scenario_from_dict({"study": "walk-sweep", "gain_checks": [{"name": "yaw_gain", "value": 0.1}]})


def test_planner_and_sweep_figures_have_no_overlapping_labels():
    from drake_coop.biped.walking import WalkSettings, walk
    from drake_coop.studies.walk.figures import planner_figures
    from drake_coop.studies.walk.sweep_report import sweep_figures

    log = walk(WalkSettings(steps=2, n_future=5, capture_margin=0.04, attitude_tau=0.3))
    for name, fig in planner_figures(log, 0.1).items():
        assert label_overlaps(fig) == [], name
    rng = np.random.default_rng(1)
    runs = [{"kind": "grid", "command_mps": v, "mu": mu, "push_direction": d, "push_Ns": 0.6 if d != "none" else 0.0,
             "velocity_error_pct": rng.normal(), "heading_error_deg": 3 * rng.random(),
             "lateral_drift_m_per_step": 1e-3 * rng.normal(), "max_foot_slip_m": 5e-3 * rng.random(), "completed": True}
            for v in (0.05, 0.1, 0.15) for mu in (0.5, 0.6, 0.8, 1.0) for d in ("none", "forward", "lateral")]
    runs += [{"kind": "push_ladder", "push_direction": d, "push_Ns": j, "completed": j < 2.0}
             for d in ("forward", "left") for j in (0.6, 1.2, 1.8, 2.4)]
    runs += [{"kind": "turn", "yaw_rate_cmd_radps": w, "yaw_rate_radps": 0.9 * w, "completed": w < 0.5,
              "heading_error_deg": 10 * w} for w in (0.1, 0.3, 0.6)]
    for name, fig in sweep_figures(runs).items():
        assert label_overlaps(fig) == [], name
