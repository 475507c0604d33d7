"""The ``walk sweep`` study: the closed loop on the plant over commands x friction x pushes x gains.

``drake-coop walk sweep [--executor SPEC] [--out DIR]`` (scenario ``systems/aslb_walk_sweep.yaml``)
walks ASLB on the MultibodyPlant (:func:`drake_coop.systems.aslb_walk.walk_on_plant`) for

- the **grid**: every commanded speed x friction coefficient (ground and feet alike, and the force
  QP's pyramid) x push (none, or ``push_N_s`` forward or lateral at the base, mid-stance every
  ``push_every`` steps) x ``kp``, ``steps`` steps each;
- the **gain checks**: each other gain at the ends of its working range (:data:`GAIN_RANGES`);
- the **push ladder**: one push of growing impulse per direction, to find the largest recovered;
- the **turning sweep**: commanded yaw rates at one speed, to find the largest rate reached and
  what stops it (a fall, the planner, or the yaw servo at its limit);

each run in physics, through :mod:`drake_coop.parallel` (``executor``: ``inline``, ``process:N``,
``dask:N``, ``tcp://host:port``), checkpointed after every batch of runs (atomic
``checkpoint.json``; a rerun with ``resume`` skips the runs already there, same settings only).
results.json holds ``runs[]`` (one record per run), the summary per question of issue 19, figures
and a Meshcat recording of one pushed run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from drake_coop.scenario import require, scenario_to_dict
from drake_coop.studies.common import require_executor
from drake_coop.studies.registry import register_study
from drake_coop.studies.walk.scenario import (GAIN_RANGES, WalkCommand, WalkPhysics, WalkPlanner, WalkPush,
                                              WalkScenario, closed_loop_options, gait_command, planner_settings)

__all__ = ["GainCheck", "PushLadder", "TurnSweep", "WalkSweepScenario", "RunSpec", "run_specs", "run_one",
           "run_walk_sweep", "CHECKPOINT"]

CHECKPOINT = "checkpoint.json"
_DIRECTION = {"forward": (1.0, 0.0, 0.0), "backward": (-1.0, 0.0, 0.0), "lateral": (0.0, 0.0, 1.0),
              "right": (0.0, 0.0, 1.0), "left": (0.0, 0.0, -1.0)}
Direction = Literal["forward", "backward", "lateral", "right", "left"]


@dataclass(frozen=True)
class GainCheck:
    """One gain set to ``value`` (the others at their defaults; the runs are at kp = 40, so a ``kd``
    check is within ``GAIN_RANGES["kd_per_kp"]`` times 40)."""

    name: Literal["kp", "kd", "attitude_gain", "yaw_gain"]
    value: float


@dataclass(frozen=True)
class PushLadder:
    """Single pushes of growing impulse at mid-stance of step ``push_step``, per direction."""

    directions: list[Direction] = field(default_factory=lambda: ["forward", "backward", "right", "left"])
    impulses_N_s: list[float] = field(default_factory=lambda: [0.6, 1.2, 1.8, 2.4, 3.0])
    steps: int = 20
    push_step: int = 10

    def __post_init__(self):
        require(len(self.impulses_N_s) <= 50 and all(0 <= p <= 1e3 for p in self.impulses_N_s), "impulses_N_s",
                f"need at most 50 impulses in [0, 1e3] N s, got {self.impulses_N_s}")
        require(1 <= self.steps <= 400, "steps", f"must be in [1, 400], got {self.steps}")
        require(1 <= self.push_step <= self.steps, "push_step", f"must be in [1, steps], got {self.push_step}")


@dataclass(frozen=True)
class TurnSweep:
    """Commanded yaw rates [rad/s] at ``speed_mps`` (a circle of radius speed / rate)."""

    yaw_rates: list[float] = field(default_factory=lambda: [0.1, 0.2, 0.3, 0.45, 0.6])
    speed_mps: float = 0.1
    steps: int = 40

    def __post_init__(self):
        require(len(self.yaw_rates) <= 50 and all(abs(r) <= 10.0 for r in self.yaw_rates), "yaw_rates",
                f"need at most 50 yaw rates within 10 rad/s, got {self.yaw_rates}")
        require(abs(self.speed_mps) <= 2.0, "speed_mps", f"must be within 2 m/s, got {self.speed_mps}")
        require(1 <= self.steps <= 400, "steps", f"must be in [1, 400], got {self.steps}")


@register_study("walk-sweep", runner="drake_coop.studies.walk.sweep:run_walk_sweep", default_file="aslb_walk_sweep.yaml",
                summary="ASLB closed loop on the plant over commands x friction x pushes x gains (issue 19)",
                command=("walk", "sweep"), options=("steps", "executor", "resume"))
@dataclass(frozen=True)
class WalkSweepScenario:
    """The walk sweep (module docstring); ``planner`` / ``physics`` / ``command`` are the base settings
    every run starts from (the walk study's), ``steps`` the length of a grid run."""

    study: Literal["walk-sweep"] = "walk-sweep"
    name: str = "aslb_walk_sweep"
    description: str = ("ASLB closed loop on MultibodyPlant over commanded speed x friction x pushes x kp, gain "
                        "checks, a push ladder and a turning sweep.")
    planner: WalkPlanner = field(default_factory=WalkPlanner)
    physics: WalkPhysics = field(default_factory=lambda: WalkPhysics(meshcat=False, open_loop=False))
    command: WalkCommand = field(default_factory=WalkCommand)
    steps: int = 100
    commands_mps: list[float] = field(default_factory=lambda: [0.05, 0.10, 0.15])
    mu: list[float] = field(default_factory=lambda: [0.5, 0.6, 0.8, 1.0])
    push_N_s: float = 0.6
    push_directions: list[Direction] = field(default_factory=lambda: ["forward", "lateral"])
    push_every: int = 10
    kp: list[float] = field(default_factory=lambda: [30.0, 60.0])
    gain_checks: list[GainCheck] = field(default_factory=lambda: [
        GainCheck("kd", 40.0 * v) for v in GAIN_RANGES["kd_per_kp"]] + [
        GainCheck(n, v) for n in ("attitude_gain", "yaw_gain") for v in GAIN_RANGES[n]])
    push_ladder: PushLadder = field(default_factory=PushLadder)
    turning: TurnSweep = field(default_factory=TurnSweep)
    meshcat_pushed_run: bool = True
    executor: str = "inline"
    resume: bool = True

    def __post_init__(self):
        require_executor(self.executor)
        require(self.steps >= 1, "steps", f"must be >= 1, got {self.steps}")
        require(self.push_every >= 1, "push_every", f"must be >= 1, got {self.push_every}")
        require(self.push_N_s >= 0, "push_N_s", f"must be >= 0, got {self.push_N_s}")
        require(all(0 < m <= 10 for m in self.mu), "mu", f"must be in (0, 10], got {self.mu}")
        require(self.steps <= 400, "steps", f"must be <= 400, got {self.steps}")
        require(self.push_N_s <= 1e3, "push_N_s", f"must be <= 1e3 N s, got {self.push_N_s}")
        require(self.push_every <= 400, "push_every", f"must be <= 400, got {self.push_every}")
        require(all(abs(c) <= 2.0 for c in self.commands_mps), "commands_mps",
                f"commanded speeds must be within 2 m/s, got {self.commands_mps}")
        n_grid = len(self.commands_mps) * len(self.mu) * max(1, len(self.push_directions)) * len(self.kp)
        require(n_grid <= 2000, "commands_mps", f"the grid commands x mu x pushes x kp has {n_grid} runs (at most 2000)")
        for g in self.gain_checks:
            if g.name == "kd":
                lo, hi = (40.0 * v for v in GAIN_RANGES["kd_per_kp"])     # the checks run at kp = 40
            else:
                lo, hi = GAIN_RANGES[g.name]
            require(lo - 1e-9 <= g.value <= hi + 1e-9, "gain_checks",
                     f"{g.name} = {g.value:g} is outside its working range [{lo:.4g}, {hi:.4g}]")
        for kp in self.kp:
            lo, hi = GAIN_RANGES["kp"]
            require(lo <= kp <= hi, "kp", f"{kp:g} is outside the working range [{lo:g}, {hi:g}] Nm/rad")


@dataclass(frozen=True)
class RunSpec:
    """One run of the sweep (picklable: it travels to the executor's workers)."""

    kind: Literal["grid", "gain", "push_ladder", "turn"]
    command_mps: float
    mu: float
    push_N_s: float
    push_direction: str
    push_steps: tuple
    kp: float
    steps: int
    gain: tuple = ()
    yaw_rate: float = 0.0

    @property
    def run_id(self) -> str:
        g = f"/{self.gain[0]}={self.gain[1]:g}" if self.gain else ""
        p = f"/push{self.push_N_s:g}{self.push_direction}@{','.join(map(str, self.push_steps))}" if self.push_N_s else ""
        return (f"{self.kind}/v{self.command_mps:g}/mu{self.mu:g}{p}/kp{self.kp:g}{g}"
                f"/yaw{self.yaw_rate:g}/n{self.steps}")


def run_specs(sc: WalkSweepScenario) -> list:
    """Every run of a sweep scenario, in order: grid, gain checks, push ladder, turning."""
    base_kp, base_mu = sc.physics.kp, sc.planner.mu
    pushes = [(0.0, "none")] + ([(sc.push_N_s, d) for d in sc.push_directions] if sc.push_N_s > 0 else [])
    every = tuple(range(sc.push_every, sc.steps + 1, sc.push_every))
    out = [RunSpec("grid", v, mu, p, d, every if p else (), kp, sc.steps)
           for v, mu, (p, d), kp in itertools.product(sc.commands_mps, sc.mu, pushes, sc.kp)]
    v0 = float(sc.planner.u_ref[0])
    out += [RunSpec("gain", v0, base_mu, 0.0, "none", (), g.value if g.name == "kp" else 40.0, sc.steps,
                    () if g.name == "kp" else (g.name, g.value)) for g in sc.gain_checks]
    lad = sc.push_ladder
    out += [RunSpec("push_ladder", v0, base_mu, j, d, (lad.push_step,), base_kp, lad.steps)
            for d in lad.directions for j in lad.impulses_N_s]
    tu = sc.turning
    out += [RunSpec("turn", tu.speed_mps, base_mu, 0.0, "none", (), base_kp, tu.steps, (), w) for w in tu.yaw_rates]
    return out


def _walk_scenario(sc: WalkSweepScenario, spec: RunSpec) -> WalkScenario:
    planner = replace(sc.planner, u_ref=(spec.command_mps, 0.0, 0.0), mu=spec.mu, steps=spec.steps)
    physics = replace(sc.physics, kp=spec.kp, steps=spec.steps, meshcat=False, open_loop=False,
                      pushes=[WalkPush(k, tuple(spec.push_N_s * c for c in _DIRECTION[spec.push_direction]))
                              for k in spec.push_steps] if spec.push_N_s else [],
                      **({spec.gain[0]: spec.gain[1]} if spec.gain else {}))
    return WalkScenario(planner=planner, physics=physics, command=replace(sc.command, yaw_rate=spec.yaw_rate))


def run_one(item) -> dict:
    """Walk one :class:`RunSpec` of a sweep on the plant; ``item`` is ``(sweep scenario, spec)`` or
    ``(sweep scenario, spec, meshcat_html)``. Returns the run's record (``runs[]`` of results.json)."""
    from drake_coop.systems.aslb_walk import walk_on_plant

    sc, spec = item[0], item[1]
    html = item[2] if len(item) > 2 else None
    ws = _walk_scenario(sc, spec)
    t0 = time.perf_counter()
    r = walk_on_plant(planner_settings(ws.planner), closed_loop_options(ws), meshcat_html=html, command=gait_command(ws))
    m = r["metrics"]
    return {"run_id": spec.run_id, "kind": spec.kind, "command_mps": spec.command_mps, "mu": spec.mu,
            "push_Ns": spec.push_N_s, "push_direction": spec.push_direction, "push_steps": list(spec.push_steps),
            "kp": spec.kp, "gain": list(spec.gain) if spec.gain else None, "yaw_rate_cmd_radps": spec.yaw_rate,
            "steps": spec.steps, "steps_walked": r["steps_walked"], "fell": bool(r["fell"]),
            "completed": bool(r["steps_walked"] == spec.steps and not r["fell"]),
            "planner_stopped": r["planner_stopped"], "velocity_second_half_mps": m.velocity_second_half_mps,
            "velocity_error_pct": 100.0 * (m.velocity_second_half_mps - spec.command_mps) / spec.command_mps,
            "heading_error_deg": m.heading_error_deg, "heading_error_after_start_deg": m.heading_error_after_start_deg,
            "lateral_drift_m_per_step": m.lateral_drift_m_per_step,
            "max_cross_track_m": m.max_cross_track_m, "max_foot_slip_m": m.max_foot_slip_m,
            "yaw_rate_radps": m.mean_yaw_rate_radps, "max_tilt_deg": r["max_tilt_deg"],
            "max_friction_ratio": r.get("max_friction_ratio"),
            "yaw_servo_saturated_fraction": r["yaw_servo_saturated_fraction"],
            "force_qp_median_ms": r["force_qp"]["median_ms"], "force_qp_p95_ms": r["force_qp"]["p95_ms"],
            "wall_s": time.perf_counter() - t0}


def _key(sc: WalkSweepScenario) -> str:
    d = scenario_to_dict(sc)
    for k in ("executor", "resume", "name", "description", "meshcat_pushed_run"):
        d.pop(k, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _load(path: Path, key: str) -> dict:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if doc.get("key") != key:
        return {}
    from drake_coop.report.jsonable import from_jsonable

    return {"key": key, "runs": from_jsonable(doc.get("runs", {}))}


def _save(path: Path, doc: dict) -> None:
    from drake_coop.report.atomic import atomic_write_text
    from drake_coop.report.jsonable import dumps

    atomic_write_text(path, dumps(doc))


def run_walk_sweep(scenario: WalkSweepScenario | None = None, out_dir="results/walk-sweep", source: str = ""):
    """Run the sweep (module docstring) and write its results folder; returns the results document."""
    from drake_coop.parallel import as_executor
    from drake_coop.report import write_results
    from drake_coop.studies.walk.sweep_report import sweep_figures, sweep_summary

    sc = WalkSweepScenario() if scenario is None else scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ck_path = out / CHECKPOINT
    key = _key(sc)
    ck = _load(ck_path, key) if sc.resume else {}
    ck.setdefault("key", key)
    ck.setdefault("runs", {})
    specs = run_specs(sc)
    todo = [s for s in specs if s.run_id not in ck["runs"]]
    t0 = time.perf_counter()
    executor, owned = as_executor(sc.executor)
    try:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="walk sweep", unit="run", file=sys.stderr,
                   disable=not sys.stderr.isatty())
        batch = max(1, int(getattr(executor, "workers", 1) or 1))
        for i in range(0, len(todo), batch):
            chunk = todo[i:i + batch]
            for rec in executor.map(run_one, [(sc, s) for s in chunk]):
                ck["runs"][rec["run_id"]] = rec
            _save(ck_path, ck)
            bar.update(len(chunk))
        bar.close()
    finally:
        if owned:
            executor.close()
    runs = [ck["runs"][s.run_id] for s in specs]
    meshcat = None
    if sc.meshcat_pushed_run:
        spec = RunSpec("grid", float(sc.planner.u_ref[0]), sc.planner.mu, sc.push_N_s or 0.6, "lateral",
                       (10, 20), sc.physics.kp, 24)
        pushed = run_one((replace(sc, push_directions=["lateral"]), spec, out / "meshcat_pushed_run.html"))
        meshcat = {"file": "meshcat_pushed_run.html", "run": pushed,
                   "pushes": "0.6 N s lateral (F_I +z) at the base, mid-stance of steps 10 and 20"}
    summary, answers = sweep_summary(sc, runs)
    res = {"study": sc.study, "scenario": scenario_to_dict(sc), "scenario_source": source, "runs": runs,
           "answers": answers, "meshcat": meshcat, "wall_s": time.perf_counter() - t0,
           "runs_this_call": len(todo), "executor": sc.executor}
    write_results(out, res, sweep_figures(runs), summary, title=f"walk sweep: {sc.name}", description=sc.description,
                  extra_files=[meshcat["file"]] if meshcat else ())
    return res
