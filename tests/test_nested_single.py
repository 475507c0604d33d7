"""``drake-coop nested single``: the registered scenario, its YAML, and a small run."""

import json

import numpy as np

from drake_coop.studies.registry import default_scenario, scenario_from_dict, study_info


def test_registered_with_bundled_yaml():
    info = study_info("nested-single")
    assert info.command == ("nested", "single") and info.runner == "drake_coop.studies.nested.single:run_single"
    sc = default_scenario("nested-single")
    assert list(sc.mach) == [0.4, 0.6, 0.8] and sc.multipliers == ["norm_bound", "sector", "zames_falb"]


def test_small_run_writes_results(tmp_path):
    from drake_coop.studies.nested.single import run_single

    sc = scenario_from_dict({"study": "nested-single", "mach": [0.6], "max_iter": 2, "patience": 1,
                             "simulation": {"t_final": 2.0, "samples": 41}})
    run_single(sc, tmp_path)
    d = json.loads((tmp_path / "results.json").read_text())
    assert {"gamma_nom", "gamma_rob", "iterations", "time_s"} <= set(d)
    assert d["gamma_rob"] <= d["gamma_nom"]
    assert all({"gamma", "lambda"} <= set(it) for it in d["iterations"])
    assert (tmp_path / "index.html").exists() and (tmp_path / "bode.png").exists()
    # the Drake run with the dead zone respects it: |elevator| <= width
    sim = d["simulation"]["K_nom, dead zone"]
    assert np.max(np.abs(sim["elevator"])) <= 0.01 + 1e-9


def test_scenario_storage_and_start_errors():
    import pytest

    from drake_coop.errors import ScenarioError

    for bad in ({"start": "warm"}, {"storage_degree": -1}, {"storage_degree": None, "mach_rate": 0.1},
                {"mach_rate": float("inf")}, {"handoff": 0.0}, {"handoff": None}):
        with pytest.raises(ScenarioError):
            scenario_from_dict({"study": "nested-single", **bad})
    sc = scenario_from_dict({"study": "nested-single", "start": "table", "handoff": None, "storage_degree": None})
    assert sc.start == "table" and sc.storage_degree is None
