"""Hostile input, table-driven (issue 18 items 1-4): a demanding new user's bad input to the CLI,
to scenario files and to the Python API.

Every case asserts the exit code (CLI) or the exception class (API), that no traceback is printed
and that the one line of the message names the file, the key path or the option. No case runs a
study: each must be refused before any computation starts (a case that would compute is cut by
a timer and counts as a failure). A few cases go through a subprocess of ``python -m
drake_coop.cli``; the rest call :func:`drake_coop.cli.main` in this process.

The hypothesis tests at the end draw hostile values for every scalar field of every registered
study: the value is accepted (and then every float of the scenario is finite) or refused with a
:class:`~drake_coop.errors.ScenarioError` naming the key.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_coop.cli import main
from drake_coop.errors import DimensionError, DrakeCoopError, ScenarioError

ROOT = Path(__file__).resolve().parents[1]
LONG = "n" * 300  # longer than NAME_MAX (255)


class TookTooLong(BaseException):
    """Raised by the timer: the case started a computation instead of refusing its input."""


@pytest.fixture
def timer():
    """Cut a case after ``seconds`` (SIGALRM in the main thread)."""

    def handler(signum, frame):
        raise TookTooLong("the input was not refused before the computation started")

    old = signal.signal(signal.SIGALRM, handler)

    def start(seconds=20):
        signal.alarm(seconds)

    yield start
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.fixture
def place(tmp_path, monkeypatch):
    """A folder with the files the cases refer to (``{d}`` in a case), also the working folder."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    os.symlink(tmp_path / "loop2", tmp_path / "loop1")
    os.symlink(tmp_path / "loop1", tmp_path / "loop2")
    return tmp_path


def _run_main(argv, capsys, timer):
    """``(exit code, stderr)`` of ``main(argv)``; a traceback (an exception out of main) fails."""
    problem = None
    timer(15)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    except TookTooLong:
        problem = "started computing instead of refusing the input"
    except BaseException as exc:  # noqa: BLE001 - the point: nothing may escape main
        problem = f"traceback: {type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
    if problem:
        pytest.fail(f"{argv}: {problem}")
    err = capsys.readouterr().err
    return code, err


def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{err}"
    return lines[0]


# ---------------------------------------------------------------------------------- CLI cases
# (id, argv with {d} for the case folder, words the one line must contain)
CLI_CASES = [
    ("out-empty", ["demo", "--out", ""], ["--out", "empty"]),
    ("scenario-empty", ["demo", "--scenario", ""], ["--scenario", "empty"]),
    ("run-empty", ["run", ""], ["empty"]),
    ("study-out-empty", ["edges", "nominal", "--out", ""], ["--out", "empty"]),
    ("study-scenario-empty", ["edges", "nominal", "--scenario", ""], ["--scenario", "empty"]),
    ("out-name-too-long", ["demo", "--out", "{d}/" + LONG], ["--out", "too long"]),
    ("out-symlink-loop", ["demo", "--out", "{d}/loop1"], ["--out", "loop1"]),
    ("out-under-a-file", ["demo", "--out", "{d}/file/sub"], ["--out", "file"]),
    ("out-is-a-file", ["demo", "--out", "{d}/file"], ["--out", "not a folder"]),
    ("out-not-writable", ["demo", "--out", "/sys/kernel/drake-coop-out"], ["--out", "/sys/kernel"]),
    ("out-checked-before-study", ["edges", "nominal", "--out", "{d}/file/x"], ["--out"]),
    ("run-name-too-long", ["run", "{d}/" + LONG + ".yaml"], ["too long"]),
    ("run-symlink-loop", ["run", "{d}/loop1"], ["loop1"]),
    ("run-directory", ["run", "{d}/dir"], ["dir", "directory"]),
    ("run-missing", ["run", "{d}/missing.yaml"], ["missing.yaml"]),
    ("scenario-symlink-loop", ["demo", "--scenario", "{d}/loop1"], ["loop1"]),
    ("report-name-too-long", ["report", "{d}/" + LONG], ["too long"]),
    ("report-symlink-loop", ["report", "{d}/loop1"], ["loop1"]),
    ("report-missing", ["report", "{d}/dir"], ["results.json"]),
    ("seed-negative", ["edges", "distributed", "--seed", "-1"], ["--seed", ">= 0"]),
    ("seed-huge", ["edges", "distributed", "--seed", str(2**70)], ["--seed"]),
    ("runs-not-yaml", ["edges", "distributed", "--runs", "[1"], ["--runs", "not a valid value"]),
    ("runs-bad-mapping", ["edges", "distributed", "--runs", "a: b: c"], ["--runs"]),
    ("runs-empty", ["edges", "distributed", "--runs", ""], ["--runs", "empty"]),
    ("runs-huge", ["edges", "distributed", "--runs", "100000000"], ["--runs"]),
    ("runs-float", ["edges", "distributed", "--runs", "2.5"], ["--runs", "int"]),
    ("rows-not-yaml", ["nested", "table-2.4", "--rows", "1,["], ["--rows"]),
    ("t-final-nan", ["nested", "table-2.4", "--t-final", "nan"], ["--t-final"]),
    ("t-final-yaml-nan", ["nested", "table-2.4", "--t-final", ".nan"], ["--t-final"]),
    ("t-final-huge", ["nested", "table-2.4", "--t-final", "1e9"], ["--t-final"]),
    ("workers-zero", ["nested", "table-2.4", "--workers", "0"], ["--workers"]),
    ("executor-unknown", ["edges", "envelope", "--executor", "threads:2"], ["--executor", "threads"]),
    ("executor-zero", ["edges", "distributed", "--executor", "process:0"], ["--executor"]),
    ("executor-negative", ["nested", "table-2.4", "--executor", "dask:-1"], ["--executor"]),
    ("unknown-option", ["demo", "--bogus"], ["--bogus"]),
    ("missing-case", ["edges"], ["edges"]),
]


@pytest.mark.parametrize("argv, words", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_cli_refuses_with_one_line(place, capsys, timer, argv, words):
    argv = [a.replace("{d}", str(place)) for a in argv]
    code, err = _run_main(argv, capsys, timer)
    assert code == 2, f"exit code {code}, stderr: {err}"
    line = _one_line(err)
    for w in words:
        assert w in line, f"{w!r} not in {line!r}"


# ------------------------------------------------------------------------- scenario-file cases
# (id, file text, words the one line must contain besides the file name)
FILE_CASES = [
    ("nominal-tol-nan", "study: edges-nominal\ntol: .nan\n", ["'tol'"]),
    ("nominal-tol-inf", "study: edges-nominal\ntol: .inf\n", ["'tol'"]),
    ("nominal-tol-negative", "study: edges-nominal\ntol: -1.0e-6\n", ["'tol'"]),
    ("nominal-proximal-nan", "study: edges-nominal\nproximal: .nan\n", ["'proximal'"]),
    ("nominal-proximal-negative", "study: edges-nominal\nproximal: -1\n", ["'proximal'"]),
    ("nominal-check-points-huge", "study: edges-nominal\ncheck_points: 100000000\n", ["'check_points'"]),
    ("nominal-max-iter-huge", "study: edges-nominal\nmax_iter: 1000000000\n", ["'max_iter'"]),
    ("nominal-a0-nan", "study: edges-nominal\na0: .nan\n", ["'a0'"]),
    ("demo-mach-nan", "study: demo\nflight_condition: {mach: .nan}\n", ["'flight_condition.mach'"]),
    ("demo-mach-out-of-range", "study: demo\nflight_condition: {mach: 50}\n", ["'flight_condition.mach'"]),
    ("demo-h-out-of-range", "study: demo\nflight_condition: {h_ft: 1.0e9}\n", ["'flight_condition.h_ft'"]),
    ("demo-points-huge", "study: demo\nsweep: {points: 100000000}\n", ["'sweep.points'"]),
    ("demo-xatol-inf", "study: demo\nsweep: {xatol: .inf}\n", ["'sweep.xatol'"]),
    ("demo-t-final-huge", "study: demo\nsimulation: {t_final: 1.0e12}\n", ["'simulation.t_final'"]),
    ("demo-samples-huge", "study: demo\nsimulation: {samples: 1000000000}\n", ["'simulation.samples'"]),
    ("demo-reference-nan", "study: demo\nreference: {gamma_opt: .nan}\n", ["'reference.gamma_opt'"]),
    ("robust-t-final-huge", "study: edges-robust\ntime_domain: {t_final: 1.0e9}\n", ["'time_domain.t_final'"]),
    ("robust-samples-huge", "study: edges-robust\ntime_domain: {samples: 1000000000}\n",
     ["'time_domain.samples'"]),
    ("robust-zeta-inf", "study: edges-robust\ntime_domain: {zeta: .inf}\n", ["'time_domain.zeta'"]),
    ("robust-rounds-huge", "study: edges-robust\nrounds: 1000000\n", ["'rounds'"]),
    ("envelope-h-nan", "study: edges-envelope\nh_ft: [.nan]\n", ["'h_ft"]),
    ("envelope-h-out-of-range", "study: edges-envelope\nh_ft: [1.0e9]\n", ["'h_ft'"]),
    ("envelope-grid-huge", "study: edges-envelope\nh_ft: [" + ", ".join(str(1000.0 + k) for k in range(400))
     + "]\nmach: [0.5, 0.6, 0.7]\n", ["'h_ft'"]),
    ("envelope-executor-bad", "study: edges-envelope\nexecutor: threads\n", ["'executor'"]),
    ("distributed-pulses-after-end", "study: edges-distributed\ndisturbances: {t_final: 2.0}\n",
     ["'disturbances.t_final'"]),
    ("distributed-agents-huge", "study: edges-distributed\nn_agents: 100000\n", ["'n_agents'"]),
    ("distributed-tol-nan", "study: edges-distributed\ntol: .nan\n", ["'tol'"]),
    ("distributed-seed-negative", "study: edges-distributed\nseed: -3\n", ["'seed'"]),
    ("distributed-amplitude-inf", "study: edges-distributed\ndisturbances: {amplitude: .inf}\n",
     ["'disturbances.amplitude'"]),
    ("dock-rover-speed-nan", "study: dock_proximity\nsimulation: {rover_speed: .nan}\n",
     ["'simulation.rover_speed'"]),
    ("dock-cost-weight-negative", "study: dock_proximity\nlmpc: {q: -1.0}\n", ["'lmpc.q'"]),
    ("dock-cost-weight-inf", "study: dock_proximity\nlmpc: {r: .inf}\n", ["'lmpc.r'"]),
    ("dock-initial-state-nan", "study: dock_proximity\ninitial: {quadrotor: [.nan, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0, 0]}\n",
     ["'initial.quadrotor"]),
    ("dock-time-limit-huge", "study: dock_proximity\nsimulation: {time_limit: 1.0e9}\n",
     ["'simulation.time_limit'"]),
    ("dock-time-step-tiny", "study: dock_proximity\nsimulation: {time_step: 1.0e-12}\n",
     ["'simulation.time_step'"]),
    ("walk-velocity-nan", "study: walk\nplanner: {u_ref: [.nan, 0, 0]}\n", ["'planner.u_ref"]),
    ("walk-steps-huge", "study: walk\nplanner: {steps: 10000000}\n", ["'planner.steps'"]),
    ("walk-mu-inf", "study: walk\nplanner: {mu: .inf}\n", ["'planner.mu'"]),
    ("walk-weight-negative", "study: walk\nplanner: {q_s: -5}\n", ["'planner.q_s'"]),
    ("single-backoff-inf", "study: nested-single\nbackoff: .inf\n", ["'backoff'"]),
    ("single-max-iter-huge", "study: nested-single\nmax_iter: 100000000\n", ["'max_iter'"]),
    ("table-max-delay-inf", "study: nested-table24\nmax_delay: .inf\n", ["'max_delay'"]),
    ("table-samples-huge", "study: nested-table24\nsamples: 1000000000\n", ["'samples'"]),
    ("table-schedule-bad", "study: nested-table24\nschedule: later\n", ["'schedule'"]),
    ("yaml-alias-bomb", "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi")) + "study: demo\n",
     ["aliases"]),
    ("yaml-python-tag", "study: !!python/object/apply:os.system ['true']\n", ["malformed YAML"]),
    ("yaml-repeated-key", "study: demo\nstudy: demo\n", ["twice"]),
    ("yaml-not-a-mapping", "- study\n- demo\n", ["mapping"]),
    ("yaml-binary", b"\xff\xfe\x00study", ["UTF-8"]),
    ("unknown-study", "study: walking\n", ["'study'", "unknown study"]),
]


@pytest.mark.parametrize("text, words", [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES])
def test_scenario_file_refused_with_file_and_key(place, capsys, timer, text, words):
    path = place / "s.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    code, err = _run_main(["run", str(path), "--out", str(place / "out")], capsys, timer)
    assert code == 2, f"exit code {code}, stderr: {err}"
    line = _one_line(err)
    for w in [str(path)] + words:
        assert w in line, f"{w!r} not in {line!r}"
    assert not (place / "out").exists(), "a refused scenario created its results folder"


# ----------------------------------------------------------------------------- report cases
REPORT_CASES = [
    ("summary-list", {"title": "t", "summary": [1, 2]}, ["summary"]),
    ("summary-string", {"summary": "text"}, ["summary"]),
    ("figures-number", {"summary": {"a": 1}, "figures": 3}, ["figures"]),
    ("figures-not-names", {"summary": {}, "figures": [1, None]}, ["figures"]),
    ("title-mapping", {"title": {"x": 1}, "summary": {}}, ["title"]),
    ("top-level-list", [1, 2, 3], ["JSON object"]),
]


@pytest.mark.parametrize("doc, words", [c[1:] for c in REPORT_CASES], ids=[c[0] for c in REPORT_CASES])
def test_report_of_a_wrong_shape(place, capsys, timer, doc, words):
    (place / "dir" / "results.json").write_text(json.dumps(doc))
    code, err = _run_main(["report", str(place / "dir")], capsys, timer)
    assert code == 2, f"exit code {code}, stderr: {err}"
    line = _one_line(err)
    for w in ["results.json"] + words:
        assert w in line


# ------------------------------------------------------------------------ subprocess cases
SUBPROCESS_CASES = [
    ("out-empty", ["demo", "--out", ""]),
    ("run-symlink-loop", ["run", "{d}/loop1"]),
    ("report-name-too-long", ["report", "{d}/" + LONG]),
    ("seed-negative", ["edges", "distributed", "--seed", "-1"]),
    ("unknown-option", ["walk", "--frobnicate"]),
]


@pytest.mark.parametrize("argv", [c[1] for c in SUBPROCESS_CASES], ids=[c[0] for c in SUBPROCESS_CASES])
def test_console_refuses_with_exit_2(place, argv):
    argv = [a.replace("{d}", str(place)) for a in argv]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-m", "drake_coop.cli", *argv], capture_output=True, text=True,
                          timeout=60, env=env, cwd=place)
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr)


# ------------------------------------------------------------------------------- API cases
def _ss(**kw):
    from drake_coop.linear import StateSpace

    base = dict(A=[[-1.0]], B=[[1.0]], C=[[1.0]])
    base.update(kw)
    return StateSpace(**base)


def _hinf(tol=1e-10, max_iter=100, **kw):
    from drake_coop.linear import hinf_peak

    return hinf_peak(_ss(**kw), tol=tol, max_iter=max_iter)


class _NoSuchError(Exception):
    """Stands for a named error class the package does not define (yet)."""


def _option_error():
    import drake_coop.errors as errors

    return getattr(errors, "OptionError", _NoSuchError)


def _cases_api():
    from drake_coop.lmi import SolveOptions
    from drake_coop.parallel import from_spec, get_executor, ProcessExecutor

    return [
        ("ss-nan", lambda: _ss(A=[[math.nan]]), DimensionError, "A"),
        ("ss-inf-b", lambda: _ss(B=[[math.inf]]), DimensionError, "B"),
        ("ss-overflowing", lambda: _ss(A=[[-1e308]], B=[[1e308]]), DimensionError, "A"),
        ("ss-string", lambda: _ss(A=[["a"]]), DimensionError, "A"),
        ("ss-numeric-string", lambda: _ss(C=[["1.0"]]), DimensionError, "C"),
        ("ss-complex", lambda: _ss(A=[[1 + 1j]]), DimensionError, "A"),
        ("ss-complex-array", lambda: _ss(B=np.array([[1 + 1j]])), DimensionError, "B"),
        ("ss-zero-states-with-b", lambda: _ss(A=np.zeros((0, 0)), B=[[1.0]], C=np.zeros((1, 0))), DimensionError,
         "B"),
        ("ss-zero-states-with-c", lambda: _ss(A=np.zeros((0, 0)), B=np.zeros((0, 1)), C=[[1.0, 2.0]]),
         DimensionError, "C"),
        ("hinf-tol-zero", lambda: _hinf(tol=0.0), _option_error(), "tol"),
        ("hinf-tol-negative", lambda: _hinf(tol=-1.0), _option_error(), "tol"),
        ("hinf-tol-nan", lambda: _hinf(tol=math.nan), _option_error(), "tol"),
        ("hinf-tol-string", lambda: _hinf(tol="1e-6"), _option_error(), "tol"),
        ("hinf-max-iter-zero", lambda: _hinf(max_iter=0), _option_error(), "max_iter"),
        ("solve-options-backend", lambda: SolveOptions(backend="gurobi"), _option_error(), "gurobi"),
        ("executor-kind", lambda: get_executor("threads"), _option_error(), "threads"),
        ("executor-spec", lambda: from_spec("bogus:2"), _option_error(), "bogus"),
        ("executor-spec-count", lambda: from_spec("process:two"), _option_error(), "process:two"),
        ("executor-workers", lambda: ProcessExecutor(workers=0), _option_error(), "workers"),
        ("executor-spec-type", lambda: from_spec(3), _option_error(), "3"),
        ("robust-gamma-max-nan", lambda: _robust(gamma_max=math.nan), DimensionError, "gamma_max"),
        ("robust-rel-tol-zero", lambda: _robust(rel_tol=0.0), DimensionError, "rel_tol"),
        ("robust-search", lambda: _robust(search="golden"), _option_error(), "golden"),
        ("delay-huge", lambda: _delay(1e308), DimensionError, "max_delay"),
        ("delay-tiny", lambda: _delay(1e-300), DimensionError, "max_delay"),
        ("edge-delay-nan", lambda: _edges(max_delay=math.nan), DimensionError, "max_delay"),
        ("edge-nothing", lambda: _edges(), DimensionError, "declares nothing"),
        ("compositional-method", lambda: _compositional(method="newton"), _option_error(), "newton"),
        ("compositional-storage", lambda: _compositional(storage="pd"), _option_error(), "storage"),
        ("compositional-not-a-network", lambda: _compositional(system=_ss()), DimensionError, "CooperativeSystem"),
    ]


def _robust(**kw):
    from drake_coop.iqc import NormBound, Uncertainty, robust_performance
    from drake_coop.linear import StateSpace

    G = StateSpace([[-1.0]], [[1.0, 1.0]], [[0.8], [1.0]], inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    return robust_performance(G, Uncertainty(("d", "v"), [NormBound()]), scaled=True, **kw)


def _delay(T):
    from drake_coop.iqc import ConstantDelay

    return ConstantDelay(T)


def _edges(**kw):
    from drake_coop.network import EdgeUncertainty

    return EdgeUncertainty(**kw)


def _compositional(system=None, **kw):
    from drake_coop.iqc.compositional import compositional_performance
    from drake_coop.network import CooperativeSystem
    from drake_coop.plants import chapter4_agent

    coop = CooperativeSystem([chapter4_agent()] * 2, [[0, 0], [0.5, 0]]) if system is None else system
    return compositional_performance(coop, **kw)


API_IDS = ["ss-nan", "ss-inf-b", "ss-overflowing", "ss-string", "ss-numeric-string", "ss-complex",
           "ss-complex-array", "ss-zero-states-with-b", "ss-zero-states-with-c", "hinf-tol-zero", "hinf-tol-negative",
           "hinf-tol-nan", "hinf-tol-string", "hinf-max-iter-zero", "solve-options-backend", "executor-kind",
           "executor-spec", "executor-spec-count", "executor-workers", "executor-spec-type", "robust-gamma-max-nan",
           "robust-rel-tol-zero", "robust-search", "delay-huge", "delay-tiny", "edge-delay-nan", "edge-nothing",
           "compositional-method", "compositional-storage", "compositional-not-a-network"]


@pytest.mark.parametrize("case_id", API_IDS)
def test_api_raises_a_named_error(case_id):
    cases = {c[0]: c for c in _cases_api()}
    _, call, error, word = cases[case_id]
    with pytest.raises(DrakeCoopError) as info:
        call()
    assert isinstance(info.value, error), f"{type(info.value).__name__} is not a {error.__name__}: {info.value}"
    assert word in str(info.value)


def _cycle(N):
    from drake_coop.graphs import directed_cycle
    from drake_coop.linear import StateSpace
    from drake_coop.network import CooperativeSystem

    agents = [StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], inputs={"w1": 1, "w": 1},
                         outputs={"z1": 1, "z": 1}, name=f"agent {i + 1}") for i in range(N)]
    return CooperativeSystem(agents, directed_cycle(N, 1.0)).performance_map()


@pytest.mark.parametrize("N", [3, 4, 6, 8, 9])
def test_marginal_consensus_pole_gives_inf_not_linalg_error(N):
    """A directed cycle with unit weights puts the consensus mode at ~1e-16 (either sign)."""
    from drake_coop.linear import hinf_norm

    H = _cycle(N)
    assert abs(max(H.poles().real)) < 1e-12
    assert hinf_norm(H) == math.inf


def test_slow_but_stable_pole_keeps_its_finite_norm():
    """The marginal test is relative to the scale of A: a real slow pole keeps its large finite norm."""
    from drake_coop.linear import StateSpace, hinf_norm

    G = StateSpace([[-1e-6]], [[1.0]], [[1.0]])
    assert math.isclose(hinf_norm(G), 1e6, rel_tol=1e-8)


def test_unreachable_scheduler_says_connection_refused_quickly():
    pytest.importorskip("distributed")
    from drake_coop.parallel import DaskExecutor, ExecutorUnavailableError

    t0 = time.perf_counter()
    with pytest.raises(ExecutorUnavailableError, match="connection refused"):
        DaskExecutor("tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 5.0


def test_unreachable_scheduler_through_the_cli(place, capsys, timer):
    pytest.importorskip("distributed")
    path = place / "s.yaml"
    path.write_text("study: edges-envelope\nh_ft: [5000.0]\nmach: [0.5]\nexecutor: tcp://127.0.0.1:9\n")
    t0 = time.perf_counter()
    code, err = _run_main(["run", str(path), "--out", str(place / "out")], capsys, timer)
    assert code == 1 and time.perf_counter() - t0 < 10.0  # the computation's environment, not its input
    assert "connection refused" in _one_line(err)


# ---------------------------------------------------------------- results folders, checkpoints
def test_rerun_removes_only_the_old_run_s_own_files(tmp_path):
    from drake_coop.report import new_figure, write_results

    fig = new_figure()
    fig.add_subplot(111).plot([0, 1])
    write_results(tmp_path, {"x": 1}, {"old_figure": fig, "kept": fig}, {"n": 1})
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "user.png").write_bytes(b"not ours")
    write_results(tmp_path, {"x": 2}, {"kept": fig}, {"n": 2})
    names = {p.name for p in tmp_path.iterdir()}
    assert "old_figure.png" not in names
    assert {"kept.png", "results.json", "index.html", "notes.txt", "user.png"} <= names
    assert (tmp_path / "user.png").read_bytes() == b"not ours"


def test_corrupt_checkpoint_is_kept_aside_and_reported(tmp_path, capsys):
    from drake_coop.report.checkpoint import load_checkpoint

    path = tmp_path / "checkpoint.json"
    path.write_text('{"key": "abc", "entries": {')
    assert load_checkpoint(path, "abc") == {}
    err = capsys.readouterr().err
    assert "corrupt" in err and "checkpoint.json" in err
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("checkpoint.json.corrupt-")]
    assert len(aside) == 1 and aside[0].read_text() == '{"key": "abc", "entries": {'
    assert not path.exists()


# ------------------------------------------------------------------------ hypothesis: fields
def _leaves(cls, prefix=()):
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init or f.name == "study":
            continue
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            yield from _leaves(tp, prefix + (f.name,))
        else:
            yield prefix + (f.name,)


def _study_leaves():
    from drake_coop.studies.registry import studies, study_info

    return [(name, path) for name in studies() for path in _leaves(study_info(name).cls)]


HOSTILE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 2, 10**9, -(10**12), 2**70, 1e-300, 1e308, -0.0]),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.text(max_size=8),
    st.booleans(),
    st.none(),
    st.lists(st.one_of(st.floats(), st.integers(-5, 5), st.text(max_size=3)), max_size=13),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _floats_of(obj):
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            yield from _floats_of(getattr(obj, f.name))
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _floats_of(v)
    elif isinstance(obj, float):
        yield obj


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_any_field_value_is_accepted_or_refused_by_name(data):
    from drake_coop.studies.registry import scenario_from_dict

    study, path = data.draw(st.sampled_from(_study_leaves()), label="field")
    value = data.draw(HOSTILE, label="value")
    doc = {"study": study}
    node = doc
    for k in path[:-1]:
        node = node.setdefault(k, {})
    node[path[-1]] = value
    try:
        scenario = scenario_from_dict(doc, source="h.yaml")
    except ScenarioError as exc:
        msg = str(exc)
        assert msg.startswith("h.yaml: ") and "\n" not in msg
        return
    bad = [x for x in _floats_of(scenario) if not math.isfinite(x)]
    assert not bad, f"{study}: {'.'.join(path)} = {value!r} accepted with non-finite floats {bad}"


EDGE_VALUES = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e12, 10**9, -(10**9), 2**70, -1, 0, "", "x", None,
               [], {}, [math.nan], [1e12]]
#: fields that may take a huge value on purpose: a seed, a threshold above the table's sizes, and the
#: docking constraints' switch-off values (tests/test_docking.py turns the approach cone off with 1e3 .. 1e6)
HUGE_OK = {("edges-distributed", "seed"), ("nested-scale", "seed"), ("nested-table24", "lumped_max_agents")} | {
    (s, f"lmpc.{f}") for s in ("dock_proximity", "dock_long_range") for f in ("cone_margin", "descent_tau",
                                                                             "touchdown_speed")}


def test_every_field_refuses_non_finite_and_unbounded_values():
    """Exhaustive over the fields of every study (the hypothesis test below samples): NaN, infinity,
    text, null, nesting are refused or harmless; a huge size or magnitude only where HUGE_OK says."""
    from drake_coop.studies.registry import scenario_from_dict

    problems = []
    for study, path in _study_leaves():
        for value in EDGE_VALUES:
            doc = {"study": study}
            node = doc
            for k in path[:-1]:
                node = node.setdefault(k, {})
            node[path[-1]] = value
            try:
                scenario = scenario_from_dict(doc, source="e.yaml")
            except ScenarioError as exc:
                assert "\n" not in str(exc) and str(exc).startswith("e.yaml: ")
                continue
            field = ".".join(path)
            if any(not math.isfinite(x) for x in _floats_of(scenario)):
                problems.append(f"{study} {field} = {value!r}: accepted with a non-finite float")
            huge = isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) >= 1e9 or \
                value == [1e12]
            if huge and (study, field) not in HUGE_OK and not (field.endswith(("name", "description", "source")) or
                                                              field.startswith("reference.")):
                problems.append(f"{study} {field} = {value!r}: a huge value accepted")
    assert not problems, "\n".join(problems)


@settings(max_examples=80, deadline=None, derandomize=True, database=None)
@given(text=st.text(max_size=12), option=st.sampled_from(["runs", "seed", "executor"]))
def test_any_override_text_is_accepted_or_refused_by_name(text, option):
    from drake_coop.studies.registry import default_scenario, override_scenario

    try:
        override_scenario(default_scenario("edges-distributed"), {option: text})
    except ScenarioError as exc:
        assert "\n" not in str(exc) and f"--{option}" in str(exc)
