"""The walk study writes its results folder with the keys the issue lists."""

from __future__ import annotations

import json
from dataclasses import replace

from drake_coop.studies.registry import default_scenario
from drake_coop.studies.walk import WalkPhysics, run_walk


def test_walk_study_results_keys(tmp_path):
    s = default_scenario("walk")
    s = replace(s, planner=replace(s.planner, steps=2), physics=WalkPhysics(meshcat=False, steps=2),
                compare_other_horizon=False)
    run_walk(s, tmp_path)
    doc = json.loads((tmp_path / "results.json").read_text())
    for key in ("command_mps", "mean_forward_velocity_mps", "lateral_drift_m_per_step", "min_friction_margin_N",
                "qp_ms", "physics"):
        assert key in doc
    assert set(doc["qp_ms"]) >= {"contact", "swing", "force"}
    assert all(set(v) >= {"median", "p95"} for v in doc["qp_ms"].values())
    assert set(doc["physics"]) >= {"steps_walked", "fell", "mean_forward_velocity_mps", "max_loop_closure_error_m"}
    assert doc["physics"]["max_loop_closure_error_m"] < 1e-3
    # the closed loop walks the two steps; its diagnostics and the open-loop playback are reported
    assert doc["physics"]["steps_walked"] == 2 and doc["physics"]["fell"] is False
    for key in ("max_tilt_deg", "base_height_range_m", "max_foot_slip_m", "joint_tracking_error_rad",
                "stance_unloaded_fraction", "swing_loaded_fraction", "forward_velocity_second_half_mps",
                "heading_error_deg", "lateral_drift_m_per_step", "max_friction_ratio", "force_qp"):
        assert key in doc["physics"]
    assert doc["physics"]["force_qp"]["replans"] > 0 and doc["physics"]["force_qp"]["failures"] == 0
    assert set(doc["physics_open_loop"]) >= {"steps_walked", "fell", "mean_forward_velocity_mps"}
    assert (tmp_path / "index.html").is_file() and (tmp_path / "physics_closed_loop.png").is_file()
