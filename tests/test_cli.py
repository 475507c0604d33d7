"""The drake-coop command line: info, run / demo on a small scenario, report, exit code 2."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_coop.cli import main
from drake_coop.linear import hinf_norm
from drake_coop.network import CooperativeSystem
from drake_coop.plants import chapter3_adjacency, chapter3_agents

SMALL = """\
study: demo
name: small
sweep:
  points: 6
simulation:
  t_final: 1.0
  samples: 11
"""


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """One small demo run through `drake-coop run`, shared by the tests below."""
    d = tmp_path_factory.mktemp("cli")
    scenario = d / "small.yaml"
    scenario.write_text(SMALL)
    out = d / "out"
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def _norm(a):
    agents, adjacency = chapter3_agents(h=1000.0, M=0.35), chapter3_adjacency()
    return hinf_norm(CooperativeSystem(agents, adjacency.at([a])).lumped())


def test_info_lists_versions_and_solvers(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    for word in ("drake", "pin", "numpy", "scipy", "clarabel", "ClarabelSolver", "CsdpSolver", "demo"):
        assert word in out


def test_run_writes_the_results_folder(small_run):
    out, doc = small_run
    assert {p.name for p in out.iterdir()} >= {"results.json", "index.html", "gamma_vs_a.png", "step_response.png"}
    for key in ("sweep", "a_min", "gamma_min", "grid_min", "timing", "simulation", "scenario", "summary"):
        assert key in doc
    assert doc["scenario"]["sweep"]["points"] == 6
    assert len(doc["sweep"]["a"]) == len(doc["sweep"]["gamma"]) == 6
    sim = doc["simulation"]
    assert len(sim["t"]) == 11 and math.isclose(sim["t"][-1], 1.0)
    assert set(sim["z1"]) == {"z1[1]", "z1[2]", "z1[3]"}
    assert doc["checks"]["drake_vs_lumped_step_max_abs_error"] < 1e-5


def test_sweep_values_are_the_recomputed_norm(small_run):
    _, doc = small_run
    a, gamma = np.array(doc["sweep"]["a"]), np.array(doc["sweep"]["gamma"], dtype=float)
    assert np.allclose(a, np.linspace(0.0, 1.0, 6))
    for k in (1, 4):
        assert math.isclose(gamma[k], _norm(a[k]), rel_tol=1e-8)
    assert math.isclose(doc["gamma_min"], _norm(doc["a_min"]), rel_tol=1e-8)


def test_minimum_is_interior_and_refined(small_run):
    _, doc = small_run
    gamma = np.array(doc["sweep"]["gamma"], dtype=float)
    grid = doc["grid_min"]
    assert 0.0 < doc["a_min"] < 1.0 and 0 < grid["index"] < len(gamma) - 1
    assert grid["gamma"] == gamma.min()
    assert doc["gamma_min"] <= grid["gamma"]
    lo, hi = doc["refined"]["bracket"]
    assert lo <= doc["a_min"] <= hi
    # a local minimum: the norm rises on both sides of it
    assert _norm(doc["a_min"] - 0.01) > doc["gamma_min"] < _norm(doc["a_min"] + 0.01)


def test_report_prints_the_summary(small_run, capsys):
    out, _ = small_run
    assert main(["report", str(out)]) == 0
    text = capsys.readouterr().out
    assert "a_min" in text and "gamma_min" in text and "gamma_vs_a.png" in text


def test_demo_with_scenario_option(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SMALL.replace("points: 6", "points: 3").replace("t_final: 1.0", "t_final: 0.2"))
    assert main(["demo", "--scenario", str(scenario), "--out", str(tmp_path / "o")]) == 0
    doc = json.loads((tmp_path / "o" / "results.json").read_text())
    assert len(doc["sweep"]["a"]) == 3


def _bad(capsys, argv, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err
    return err


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: demo\nsweep:\n  points: many\n")
    _bad(capsys, ["run", str(bad)], "bad.yaml", "sweep.points", "expected int")
    _bad(capsys, ["demo", "--scenario", str(bad)], "sweep.points")
    _bad(capsys, ["run", str(tmp_path / "missing.yaml")], "missing.yaml")
    _bad(capsys, ["report", str(tmp_path)], "results.json")
    (tmp_path / "results.json").write_text("[1, 2")
    _bad(capsys, ["report", str(tmp_path)], "not a valid results file")
    malformed = tmp_path / "m.yaml"
    malformed.write_text("study: demo\n  sweep: [\n")
    _bad(capsys, ["run", str(malformed)], "malformed YAML")


def test_unknown_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["frobnicate"])
    assert info.value.code == 2


def test_console_script_exit_code(tmp_path):
    """The installed `drake-coop` script (one subprocess): bad input gives 2, no traceback."""
    exe = shutil.which("drake-coop", path=str(Path(sys.executable).parent)) or shutil.which("drake-coop")
    if exe is None:
        pytest.skip("the drake-coop console script is not installed")
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: demo\nsweeep: {}\n")
    proc = subprocess.run([exe, "run", str(bad)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "sweeep" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_demo_without_the_systems_folder_uses_builtin_defaults(tmp_path, monkeypatch, capsys):
    """As from an installed wheel: no bundled scenario file, the dataclass defaults are used."""
    import drake_coop.studies.registry as sc

    monkeypatch.setattr(sc, "bundled_scenario_path", lambda study: None)
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0
    doc = json.loads((tmp_path / "results" / "demo" / "results.json").read_text())
    from drake_coop.scenario import scenario_to_dict
    from drake_coop.studies.demo import DemoScenario

    assert doc["scenario"] == scenario_to_dict(DemoScenario())
    assert len(doc["sweep"]["a"]) == 21 and 0.0 < doc["a_min"] < 1.0
    assert "built-in defaults" in capsys.readouterr().out


def test_out_that_is_a_file_is_bad_input(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SMALL)
    (tmp_path / "file").write_text("x")
    _bad(capsys, ["run", str(scenario), "--out", str(tmp_path / "file")], "not a folder")


@pytest.mark.parametrize("error, code", [("DimensionError", 2), ("GroupError", 2), ("InfeasibleError", 1)])
def test_library_errors_map_to_exit_codes(tmp_path, monkeypatch, capsys, error, code):
    import drake_coop.cli as cli
    import drake_coop.errors as errors

    def fail(*args, **kwargs):
        raise getattr(errors, error)(f"agent 2: group 'w' has 2 signals,\n expected 1 ({error})")

    monkeypatch.setattr(cli, "run_study", fail)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SMALL)
    assert main(["run", str(scenario), "--out", str(tmp_path / "o")]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and error in err and "Traceback" not in err


def test_study_option_overrides_are_checked_like_the_scenario_file(capsys):
    """``--runs -1`` is bad input naming the option; a list field takes comma-separated values."""
    from drake_coop.studies.registry import default_scenario, override_scenario

    assert main(["edges", "distributed", "--runs", "-1", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert "--runs" in err and "must be >= 0" in err
    assert main(["edges", "distributed", "--seed", "x", "--out", "unused"]) == 2
    assert "--seed" in capsys.readouterr().err
    sc = override_scenario(default_scenario("edges-envelope"), {"mach": "0.5,0.7"})
    assert sc.mach == [0.5, 0.7]


ENVELOPE = """\
study: edges-envelope
h_ft: [5000.0, 6000.0]
mach: [0.5, 0.6]
executor: inline
"""


def _fake_point(args):
    h, M = args[0], args[1]
    return {"h_ft": h, "mach": M, "a": 0.3 + M / 10, "gamma": h / 1e4 + M, "time_s": 0.0, "status": "ok"}


def test_envelope_checkpoints_every_point_and_resumes(tmp_path, monkeypatch, capsys):
    """An interrupted envelope keeps its finished points; the rerun computes only the rest and
    writes what an undisturbed run writes."""
    from drake_coop.studies.edges import chapter3

    calls = []

    def interrupted(args):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(args[:2])
        return _fake_point(args)

    scenario = tmp_path / "env.yaml"
    scenario.write_text(ENVELOPE)
    monkeypatch.setattr(chapter3, "_envelope_point", interrupted)
    assert main(["run", str(scenario), "--out", str(tmp_path / "a")]) == 130
    ck = json.loads((tmp_path / "a" / "checkpoint.json").read_text())
    assert len(ck["points"]) == 2
    calls.clear()
    monkeypatch.setattr(chapter3, "_envelope_point", lambda args: calls.append(args[:2]) or _fake_point(args))
    assert main(["run", str(scenario), "--out", str(tmp_path / "a")]) == 0
    assert calls == [(5000.0, 0.6), (6000.0, 0.6)]
    assert main(["run", str(scenario), "--out", str(tmp_path / "b")]) == 0  # undisturbed
    a, b = (json.loads((tmp_path / d / "results.json").read_text()) for d in "ab")
    assert a["points"] == b["points"] and a["gamma"] == b["gamma"] and a["resumed_points"] == 2
    capsys.readouterr()


def test_distributed_runs_checkpoint_and_resume(tmp_path, monkeypatch, capsys):
    from drake_coop.parallel import InlineExecutor
    from drake_coop.studies.edges import EdgesDistributedScenario
    from drake_coop.studies.edges import distributed as study

    seen = []

    def fake(item):
        U, params = item
        seen.append(float(U[0, 1]))
        return {"time_s": 1.0, "first_weight": float(U[0, 1]), **params}

    monkeypatch.setattr(study, "_run_item", fake)
    rng = np.random.default_rng(0)
    starts = [study.random_row_normalized(rng, 6) for _ in range(5)]
    rows3, resumed = study._runs(EdgesDistributedScenario(runs=3), starts[:3], InlineExecutor(), tmp_path)
    assert resumed == 0 and len(seen) == 3
    rows5, resumed = study._runs(EdgesDistributedScenario(runs=5), starts, InlineExecutor(), tmp_path)
    assert resumed == 3 and len(seen) == 5 and rows5[:3] == rows3
    assert [r["first_weight"] for r in rows5] == [float(U[0, 1]) for U in starts]
    # other settings: not resumed, said so; a corrupt file: moved aside, said so
    study._runs(EdgesDistributedScenario(runs=5, tol=1e-3), starts, InlineExecutor(), tmp_path)
    assert len(seen) == 10 and "other settings" in capsys.readouterr().err
    (tmp_path / "checkpoint.json").write_text("{\"key\": ")
    study._runs(EdgesDistributedScenario(runs=5), starts, InlineExecutor(), tmp_path)
    assert len(seen) == 15 and "corrupt" in capsys.readouterr().err
    assert any(p.name.startswith("checkpoint.json.corrupt-") for p in tmp_path.iterdir())


def test_out_is_checked_before_the_study_starts(tmp_path, monkeypatch, capsys):
    import drake_coop.cli as cli

    monkeypatch.setattr(cli, "run_study", lambda *a, **k: pytest.fail("the study started"))
    (tmp_path / "file").write_text("x")
    assert main(["edges", "nominal", "--out", str(tmp_path / "file" / "sub")]) == 2
    assert "--out" in capsys.readouterr().err


def test_a_failed_run_removes_the_folders_it_created(tmp_path, monkeypatch, capsys):
    import drake_coop.cli as cli
    from drake_coop.errors import InfeasibleError

    def fail(*args, **kwargs):
        raise InfeasibleError("no")

    monkeypatch.setattr(cli, "run_study", fail)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SMALL)
    assert main(["run", str(scenario), "--out", str(tmp_path / "new" / "deeper")]) == 1
    assert not (tmp_path / "new").exists()
    capsys.readouterr()


def test_rerun_into_the_same_folder_leaves_no_old_figure(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SMALL)
    out = tmp_path / "o"
    out.mkdir()
    (out / "my_notes.txt").write_text("mine")
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    manifest = json.loads((out / ".drake-coop-manifest.json").read_text())["files"]
    (out / "stale.png").write_bytes(b"old")  # as if the previous run had drawn it
    (out / ".drake-coop-manifest.json").write_text(json.dumps({"files": manifest + ["stale.png"]}))
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    assert not (out / "stale.png").exists() and (out / "my_notes.txt").read_text() == "mine"
    capsys.readouterr()
