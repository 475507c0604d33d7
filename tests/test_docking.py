"""The docking Diagram (contract tests) and the two dock studies in MultibodyPlant."""

import json
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_coop.mpc.docking_metrics import CONTACT_FORCE, CONTACT_TIME
from drake_coop.plants.quadrotor import HORIZONTAL, N_U, QuadrotorParams
from drake_coop.plants.rover import ROVER_SPEED, ROVER_YAW_RATE
from drake_coop.studies.registry import default_scenario
from drake_coop.studies.dock import build_controller, run_dock
from drake_coop.systems import DockingConfig, DockingDiagram, MakeDockingDiagram, set_initial_state


def _diagram(study="dock_proximity"):
    scenario = default_scenario(study)
    ctl = build_controller(scenario)
    h = MakeDockingDiagram(DockingConfig(controller=ctl))
    return scenario, ctl, h


def test_ports_state_conversion_and_rover_speed_loop():
    scenario, ctl, h = _diagram()
    assert isinstance(h, DockingDiagram)
    lm = h.lmpc
    assert [lm.get_input_port(k).get_name() for k in range(lm.num_input_ports())] == ["x_i", "x_j", "x_nmpc"]
    assert lm.GetOutputPort("u").size() == N_U and h.nmpc is None
    sim = Simulator(h.diagram)
    ctx = sim.get_mutable_context()
    plant = h.plant
    xq0 = np.array([0.5, -0.3, -2.0, 0.1, 0.0, -0.2, 0.05, -0.02, 0.3, 0.0, 0.0, 0.0])
    xr0 = np.array([1.0, 2.0, 0.2, 0.3, 0.0])
    set_initial_state(plant, plant.GetMyMutableContextFromRoot(ctx), xq0, xr0)
    # the NED conversions feeding the controller reproduce the initial states
    x_i = lm.GetInputPort("x_i").Eval(lm.GetMyContextFromRoot(ctx))
    x_j = lm.GetInputPort("x_j").Eval(lm.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(x_i, xq0, atol=1e-12)
    np.testing.assert_allclose(x_j, xr0, atol=1e-12)
    sim.AdvanceTo(1.0)                                       # rover speed loop pulls 0.3 -> 0.5 m/s
    x_j = lm.GetInputPort("x_j").Eval(lm.GetMyContextFromRoot(sim.get_context()))
    assert abs(x_j[ROVER_SPEED] - 0.5) < 0.05 and abs(x_j[ROVER_YAW_RATE]) < 1e-3
    # the handles' NED states of the log start at the initial states
    t, xq, xr = h.ned_states(sim.get_context())
    assert t[0] == 0.0 and xq.shape == (t.size, 12) and xr.shape == (t.size, 5)
    np.testing.assert_allclose(xq[0], xq0, atol=1e-12)
    np.testing.assert_allclose(xr[0], xr0, atol=1e-12)
    u = h.loggers.u.FindLog(sim.get_context()).data()
    lo, hi = QuadrotorParams().input_bounds()
    assert np.all(u >= lo[:, None] - 1e-9) and np.all(u <= hi[:, None] + 1e-9)


def test_long_range_diagram_has_the_nmpc_planner():
    scenario, ctl, h = _diagram("dock_long_range")
    assert h.nmpc is not None and h.nmpc.get_output_port().get_name() == "x_nmpc"
    assert h.lmpc.GetInputPort("x_nmpc").size() == h.nmpc.GetOutputPort("x_nmpc").size()


KEYS = ("docked", "time_to_dock_s", "final_position_error_m", "touchdown_relative_speed_mps", "max_tilt_deg",
        "penetration_m", "lmpc_step_ms", "nmpc_step_ms", "real_time_factor")


@pytest.mark.parametrize("study", ["dock_proximity", "dock_long_range"])
def test_both_cases_dock_in_multibodyplant_within_the_time_limit(study, tmp_path):
    scenario = default_scenario(study)                      # the bundled systems/dock_*.yaml
    res = run_dock(scenario, tmp_path, source="test")
    doc = json.loads((tmp_path / "results.json").read_text())
    for key in KEYS:
        assert key in doc, key
    for key in ("median", "p95", "max"):
        assert key in doc["lmpc_step_ms"] and key in doc["nmpc_step_ms"]
    assert res["docked"] and doc["docked"] is True
    assert doc["time_to_dock_s"] <= scenario.simulation.time_limit
    assert doc["final_position_error_m"] < 0.05
    assert doc["penetration_m"] < 0.005                      # resting on the deck, not through it
    assert not doc["constraint_violations"]["ground_contact"]
    assert math.isfinite(doc["real_time_factor"]) and doc["real_time_factor"] > 0
    for fig in ("states", "inputs", "trajectory_3d", "position_error", "solve_times"):
        assert (tmp_path / f"{fig}.png").stat().st_size > 0
    assert (tmp_path / "index.html").is_file()
    if doc["meshcat_recording"]:
        assert (tmp_path / doc["meshcat_recording"]).stat().st_size > 1000
    if study == "dock_long_range":
        assert doc["switch_time_s"] is not None and doc["nmpc_step_ms"]["n"] > 0


def test_approach_constraint_brings_a_low_start_down_over_the_deck_centre():
    import dataclasses

    from drake_coop.mpc.docking_metrics import relative_states
    from drake_coop.studies.dock import DockInitial, simulate_docking

    offsets = {}
    for label, kw in (("with", {}), ("without", {"cone_margin": 1e3, "touchdown_speed": 1e3, "descent_tau": 1e6})):
        sc = default_scenario("dock_proximity")
        sc = dataclasses.replace(sc, initial=DockInitial((-0.8, 0.6, -0.35) + (0.0,) * 9, (0.0, 0.0, 0.0, 0.5, 0.0)),
                                 lmpc=dataclasses.replace(sc.lmpc, **kw),
                                 simulation=dataclasses.replace(sc.simulation, meshcat=False, time_limit=5.0))
        sim = simulate_docking(sc)
        rel, _ = relative_states(sim["xq"], sim["xr"], sim["dock_z"])
        c = sim["contact"]
        first = np.nonzero(c[:, CONTACT_FORCE] > 0)[0]
        assert first.size, label
        k = max(int(np.searchsorted(sim["t"], c[first[0], CONTACT_TIME], side="right")) - 1, 0)
        offsets[label] = float(np.hypot(*rel[k, HORIZONTAL]))
    # the pyramid admits |offset| <= (h + h_0) / kappa, i.e. h_0 / kappa at touchdown (h = 0)
    lc = default_scenario("dock_proximity").lmpc
    admitted = lc.cone_margin / lc.cone_slope
    assert offsets["with"] <= admitted + 0.005 < offsets["without"]


def test_unknown_agent_and_bad_options_are_refused():
    from pydrake.multibody.plant import MultibodyPlant

    from drake_coop.errors import OptionError
    from drake_coop.mpc import LmpcOptions, NmpcOptions
    from drake_coop.systems.docking import PlantStateToNed

    plant = MultibodyPlant(0.0)
    plant.Finalize()
    with pytest.raises(OptionError, match="agent"):
        PlantStateToNed(plant, "boat")
    with pytest.raises(OptionError, match="qp_backend"):
        LmpcOptions(qp_backend="cvxpy")
    with pytest.raises(OptionError, match="solver"):
        NmpcOptions(solver="knitro")


def test_scenario_nmpc_variable_scaling_reaches_the_nmpc_and_is_checked():
    """``nmpc.variable_scaling`` of a docking scenario selects the NMPC's scaling; a bad value is
    a ScenarioError that names the key."""
    from drake_coop.errors import ScenarioError
    from drake_coop.studies.dock import build_controller
    from drake_coop.studies.registry import scenario_from_dict

    sc = scenario_from_dict({"study": "dock_long_range", "nmpc": {"enabled": True, "variable_scaling": "none"}})
    assert build_controller(sc).nmpc.options.variable_scaling == "none"
    assert build_controller(scenario_from_dict({"study": "dock_long_range"})).nmpc.options.variable_scaling \
        == "cost_hessian"
    with pytest.raises(ScenarioError, match="variable_scaling"):
        scenario_from_dict({"study": "dock_long_range", "nmpc": {"variable_scaling": "jacobi"}})


def test_every_docking_scenario_setting_reaches_the_mpc_options():
    """The controller is built from the scenario sections' fields of the same names, so each
    LMPC / NMPC setting must be an option of its MPC (the selector's ``enabled`` / ``e_d`` aside),
    and the built options carry the scenario's values."""
    from dataclasses import fields, replace

    from drake_coop.mpc import LmpcOptions
    from drake_coop.mpc.nmpc import NmpcOptions
    from drake_coop.studies.dock import DockLmpc, DockNmpc, build_controller
    from drake_coop.studies.registry import default_scenario

    names = lambda t: {f.name for f in fields(t)}                                  # noqa: E731
    assert names(DockLmpc) <= names(LmpcOptions)
    assert names(DockNmpc) - {"enabled", "e_d"} <= names(NmpcOptions)
    sc = default_scenario("dock_long_range")
    sc = replace(sc, lmpc=replace(sc.lmpc, horizon=9, cone_margin=0.3), nmpc=replace(sc.nmpc, q_s=12.0, t_f=1.5))
    ctl = build_controller(sc)
    lo, no = ctl.lmpc.options, ctl.nmpc.options
    assert (lo.horizon, lo.cone_margin, no.q_s, no.t_f) == (9, 0.3, 12.0, 1.5)
    assert no.priority == lo.priority == sc.priority.as_dict()
