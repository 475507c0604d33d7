"""Scenario files: strict conversion to dataclasses, error messages naming file, key and type."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal, Optional

import pytest

from drake_coop.errors import ScenarioError
from drake_coop.scenario import scenario_to_dict
from drake_coop.studies import registry as sc
from drake_coop.studies.demo.scenario import DemoScenario, Sweep
from drake_coop.studies.registry import bundled_scenario_path, default_scenario, load_scenario, scenario_from_dict


def _write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _error(tmp_path, text) -> str:
    p = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(p) in msg
    assert "\n" not in msg
    return msg


def test_bundled_scenario_loads_and_equals_the_builtin_defaults():
    path = bundled_scenario_path("demo")
    assert path is not None and path.name == "f16_three_agents.yaml"
    s = load_scenario(path)
    assert isinstance(s, DemoScenario)
    assert s == DemoScenario()  # the wheel (no systems/ folder) behaves like the repository
    assert s.flight_condition.h_ft == 1000.0 and s.flight_condition.mach == 0.35
    assert (s.sweep.a_min, s.sweep.a_max, s.sweep.points) == (0.0, 1.0, 21)
    assert (s.simulation.t_final, s.simulation.step_agent) == (10.0, 1)
    assert default_scenario("demo") == s


def test_partial_file_takes_defaults_and_reads_exponent_floats(tmp_path):
    s = load_scenario(_write(tmp_path, "study: demo\nsweep:\n  points: 6\n  xatol: 1e-4\n"))
    assert s.sweep.points == 6 and s.sweep.xatol == 1e-4 and isinstance(s.sweep.xatol, float)
    assert s.simulation == DemoScenario().simulation


def test_int_is_accepted_for_float(tmp_path):
    s = load_scenario(_write(tmp_path, "study: demo\nflight_condition: {h_ft: 5000, mach: 1}\n"))
    assert s.flight_condition.h_ft == 5000.0 and isinstance(s.flight_condition.h_ft, float)


def test_unknown_key_is_named_with_its_path(tmp_path):
    msg = _error(tmp_path, "study: demo\nsweep:\n  point: 6\n")
    assert "sweep.point" in msg and "unknown key" in msg and "points" in msg


def test_unknown_top_level_key(tmp_path):
    assert "'colour'" in _error(tmp_path, "study: demo\ncolour: red\n")


def test_wrong_type_names_key_and_expected_type(tmp_path):
    msg = _error(tmp_path, "study: demo\nsweep:\n  points: six\n")
    assert "sweep.points" in msg and "expected int" in msg and "six" in msg
    msg = _error(tmp_path, "study: demo\nsweep:\n  points: 6.5\n")
    assert "sweep.points" in msg and "expected int" in msg
    msg = _error(tmp_path, "study: demo\nsweep:\n  refine: 1\n")
    assert "sweep.refine" in msg and "expected bool" in msg
    msg = _error(tmp_path, "study: demo\nsimulation:\n  a: [1]\n")
    assert "simulation.a" in msg and "float or null" in msg
    msg = _error(tmp_path, "study: demo\nflight_condition: 3\n")
    assert "flight_condition" in msg and "mapping" in msg


def test_bool_is_not_an_int(tmp_path):
    assert "expected int" in _error(tmp_path, "study: demo\nsweep: {points: true}\n")


def test_out_of_range_value_names_key(tmp_path):
    assert "sweep.points" in _error(tmp_path, "study: demo\nsweep: {points: 2}\n")
    assert "sweep.a_max" in _error(tmp_path, "study: demo\nsweep: {a_min: 0.6, a_max: 0.5}\n")
    assert "simulation.step_agent" in _error(tmp_path, "study: demo\nsimulation: {step_agent: 4}\n")


def test_missing_study_key(tmp_path):
    msg = _error(tmp_path, "name: x\n")
    assert "'study'" in msg and "missing" in msg and "demo" in msg


def test_unknown_study(tmp_path):
    assert "unknown study 'nope'" in _error(tmp_path, "study: nope\n")


def test_malformed_yaml_gives_line(tmp_path):
    msg = _error(tmp_path, "study: demo\nsweep: [1, 2\n")
    assert "malformed YAML" in msg and "line" in msg


def test_duplicate_key_is_rejected(tmp_path):
    assert "twice" in _error(tmp_path, "study: demo\nsweep: {points: 5}\nsweep: {points: 6}\n")


def test_top_level_not_a_mapping(tmp_path):
    assert "mapping" in _error(tmp_path, "- 1\n- 2\n")
    assert "mapping" in _error(tmp_path, "")


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.yaml"):
        load_scenario(tmp_path / "nothere.yaml")


def test_scenario_to_dict_round_trips():
    s = DemoScenario()
    assert scenario_from_dict(scenario_to_dict(s)) == s


def test_direct_construction_validates():
    with pytest.raises(ScenarioError, match="points"):
        Sweep(points=1)


@dataclass(frozen=True)
class _Inner:
    gains: list[float]
    label: str = "x"


@dataclass(frozen=True)
class _Study:
    study: Literal["unit-test"]
    inner: _Inner
    counts: list[int] = field(default_factory=list)
    pair: tuple[int, float] = (1, 2.0)
    many: tuple[float, ...] = ()
    maybe: Optional[_Inner] = None
    mode: Literal["fast", "slow"] = "fast"


@pytest.fixture
def unit_study():
    sc.register_study("unit-test", runner="nowhere:run")(_Study)
    yield _Study
    sc._STUDIES.pop("unit-test", None)


def test_generic_types_of_a_registered_study(unit_study):
    s = scenario_from_dict({"study": "unit-test", "inner": {"gains": [1, 2.5]}, "counts": [3, 4],
                            "pair": [5, 6], "many": [1, 2, 3], "maybe": {"gains": []}, "mode": "slow"})
    assert s.inner == _Inner([1.0, 2.5]) and s.counts == [3, 4]
    assert s.pair == (5, 6.0) and s.many == (1.0, 2.0, 3.0) and s.maybe == _Inner([])
    assert dataclasses.is_dataclass(s) and s.mode == "slow"


@pytest.mark.parametrize("data, key, expected", [
    ({"inner": {}}, "inner.gains", "missing required key"),
    ({}, "inner", "missing required key"),
    ({"inner": {"gains": [1, "a"]}}, "inner.gains[1]", "expected float"),
    ({"inner": {"gains": 1.0}}, "inner.gains", "expected list[float]"),
    ({"inner": {"gains": []}, "counts": [1.5]}, "counts[0]", "expected int"),
    ({"inner": {"gains": []}, "pair": [1]}, "pair", "2 items"),
    ({"inner": {"gains": []}, "maybe": {"gains": [], "bad": 1}}, "maybe.bad", "unknown key"),
    ({"inner": {"gains": []}, "mode": "medium"}, "mode", "one of 'fast', 'slow'"),
])
def test_generic_errors(unit_study, data, key, expected):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict({"study": "unit-test", **data}, source="f.yaml")
    msg = str(info.value)
    assert msg.startswith("f.yaml: ") and f"'{key}'" in msg and expected in msg


def test_executor_is_a_checked_scenario_key_and_option():
    from drake_coop.studies.registry import override_scenario

    for study in ("edges-envelope", "edges-distributed", "nested-table24"):
        s = override_scenario(default_scenario(study), {"executor": "dask:2"})
        assert s.executor == "dask:2"
        with pytest.raises(ScenarioError, match="--executor.*unknown kind 'gpu'"):
            override_scenario(default_scenario(study), {"executor": "gpu"})
    with pytest.raises(ScenarioError, match="'executor'.*worker count"):
        scenario_from_dict({"study": "edges-envelope", "executor": "process:0"}, source="f.yaml")


def test_workers_is_a_deprecated_alias_of_executor():
    with pytest.warns(DeprecationWarning, match="executor: process:2"):
        s = scenario_from_dict({"study": "nested-table24", "workers": 2})
    assert s.executor == "process:2"
    assert scenario_from_dict({"study": "nested-table24"}).executor == "inline"
    with pytest.raises(ScenarioError, match="'workers'.*contradicts"):
        scenario_from_dict({"study": "nested-table24", "workers": 2, "executor": "dask:2"})
    with pytest.warns(DeprecationWarning):  # its own dict form loads again (executor process:2, workers 2)
        assert scenario_from_dict(scenario_to_dict(s)) == s


@pytest.mark.parametrize("text, key", [
    ("tol: .nan", "tol"), ("proximal: -.inf", "proximal"), ("flight_condition: {h_ft: .inf}", "flight_condition.h_ft"),
    ("a0: 1e400", "a0"),
])
def test_floats_must_be_finite(tmp_path, text, key):
    msg = _error(tmp_path, f"study: edges-nominal\n{text}\n")
    assert f"'{key}'" in msg


def test_a_nonfinite_field_is_allowed_where_the_dataclass_says_so(unit_study):
    from drake_coop.scenario import NONFINITE, from_mapping

    @dataclass(frozen=True)
    class Limits:
        upper: float = field(default=math.inf, metadata=NONFINITE)
        lower: float = 0.0

    assert from_mapping(Limits, {"upper": math.inf}).upper == math.inf
    with pytest.raises(ScenarioError, match="'lower': must be a finite number"):
        from_mapping(Limits, {"lower": -math.inf})


def test_sizes_are_bounded_with_an_estimate():
    with pytest.raises(ScenarioError, match=r"'h_ft': 1200 grid points .* above the limit of 400 \(about 10 h"):
        scenario_from_dict({"study": "edges-envelope", "h_ft": [5000.0 + k for k in range(400)],
                            "mach": [0.5, 0.6, 0.7]})


def test_run_time_checks_are_made_at_load_time_with_the_key_path():
    with pytest.raises(ScenarioError, match=r"'disturbances.t_final'.*agent 6"):
        scenario_from_dict({"study": "edges-distributed", "disturbances": {"t_final": 5.0}}, source="d.yaml")
