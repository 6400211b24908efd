import json

import numpy as np
import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.report.trajectory_csv import COLUMNS, read_trajectory_csv
from morphquad.sim import SimLog

runner = CliRunner()


def test_track_scenario_json_and_outputs(tmp_path):
    out = tmp_path / "f"
    res = runner.invoke(app, ["track", "paper-fig2-a", "--json", "--out", str(out), "--seed", "2"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    for key in (
        "position_rmse_m",
        "position_max_error_m",
        "attitude_rmse_rad",
        "arm_length_rmse_m",
        "rotor_saturation_fraction",
        "qp_fallbacks",
        "controller_step_us",
        "flight_time_s",
        "sim_wall_time_s",
    ):
        assert key in d
    assert set(d["controller_step_us"]) >= {"median", "p99"}
    assert d["position_rmse_m"] < 0.05 and d["qp_fallbacks"] == 0 and d["all_gates_passed"]
    for name in (
        "flight.json",
        "flight.csv",
        "flight.npz",
        "position.png",
        "outer_outputs.png",
        "attitude.png",
        "torques.png",
        "arm_rotors.png",
        "flight_top_view.png",
    ):
        assert (out / name).is_file(), name
    assert (out / "flight.csv").read_text().splitlines()[0].split(",") == COLUMNS
    log = SimLog.load_npz(out / "flight.npz")
    csv = read_trajectory_csv(out / "flight.csv")
    np.testing.assert_allclose(csv["p_x"], log.position_m[:, 0], rtol=1e-7, atol=1e-9)


def test_track_a_saved_plan(tmp_path):
    p = tmp_path / "p"
    res = runner.invoke(app, ["plan", "paper-fig2-b", "--for-tracking", "--out", str(p), "--json"])
    assert res.exit_code == 0
    (p / "NOTES.txt").write_text("my notes")
    plan_files = {f.name: f.read_bytes() for f in p.iterdir() if f.name.startswith(("plan.", "trajectory"))}
    # --out the plan's own folder adds the flight's files and keeps the plan's (and the user's)
    res = runner.invoke(app, ["track", str(p), "--json", "--sensors", "ideal", "--out", str(p)])
    assert res.exit_code == 0, res.output
    assert {f: (p / f).read_bytes() for f in plan_files} == plan_files and len(plan_files) >= 4
    assert (p / "NOTES.txt").read_text() == "my notes" and (p / "flight.json").is_file()
    d = json.loads(res.stdout)
    assert d["controller"] == "improved" and d["scenario"] == "paper-fig2-b" and d["sensors"] == "ideal"
    assert d["all_gates_passed"] and d["provenance"]["vehicle"]["mass_kg"] == 0.85


@pytest.mark.parametrize(
    "args, message",
    [
        (["paper-fig2-a", "--controller", "pid"], "'pid' is not one of"),
        (["paper-fig2-a", "--disturbance", "-1"], "--disturbance must be in [0, 50]"),
        (["paper-fig2-a", "--seed", "-1"], "--seed must be an integer >= 0"),
        (["paper-fig2-a", "--sensors", "gps"], "'gps' is not one of"),
        (["nothing-here"], "neither built in"),
        (["paper-fig2-a", "--plant-vehicle", "nope.toml"], "neither a preset"),
    ],
)
def test_track_bad_inputs_exit_2_naming_the_cause(args, message):
    res = runner.invoke(app, ["track", *args])
    assert res.exit_code == 2, res.output
    assert message in res.output + res.stderr and "Traceback" not in res.output + res.stderr


def test_track_diverging_flight_exits_3():
    res = runner.invoke(app, ["track", "paper-fig2-a", "--fast", "--no-calibrate", "--disturbance", "50", "--json"])
    assert res.exit_code == 3, res.output
    d = json.loads(res.stdout)
    assert d["status"] == "diverged" and not d["passed"]
    assert "diverged" in res.stderr


def test_demo_writes_everything(tmp_path):
    out = tmp_path / "demo"
    res = runner.invoke(app, ["demo", "--out", str(out)])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["plan"]["feasible"] and s["flight"]["all_gates_passed"]
    assert s["flight"]["position_rmse_m"] < 0.05 and s["flight"]["arm_length_rmse_m"] < 5e-3
    assert s["flight"]["qp_fallbacks"] == 0
    assert (out / "summary.md").read_text().startswith("# morphquad demo")
    assert len(list(out.glob("*.png"))) >= 10
    assert str(out.resolve()) in res.stdout.replace("\n", "")


def test_a_rigid_plant_flies_its_own_arm_and_the_mismatch_is_warned(tmp_path, caplog):
    """A morphing plan flown on a rigid simulated vehicle: the recorded arm is the plant's (not
    the controller's model's), and the user is told the arm commands are ignored."""
    plan = tmp_path / "P"
    assert CliRunner().invoke(app, ["-q", "plan", "paper-fig2-a", "--fast", "--out", str(plan)]).exit_code == 0
    out = tmp_path / "F"
    r = CliRunner().invoke(
        app, ["track", str(plan), "--plant-vehicle", "cpc", "--sensors", "ideal", "--json", "--out", str(out)]
    )
    assert r.exit_code in (0, 3), r.output
    assert "'cpc' is rigid" in caplog.text and "ignored" in caplog.text
    traj = read_trajectory_csv(out / "flight.csv")
    assert np.allclose(traj["arm_length"], 0.15) and np.allclose(traj["arm_rate"], 0.0)


@pytest.fixture(scope="module")
def fig2a_one_shot():
    from morphquad.model import get_preset
    from morphquad.planning import Planner, PlannerOptions
    from morphquad.scenarios import load_scenario

    return Planner(PlannerOptions(two_stage=False)).plan(load_scenario("paper-fig2-a"), get_preset("morphing"))


def _short(plan):
    import dataclasses

    return dataclasses.replace(plan.vehicle, name="short", arm_length_max_m=0.16)


def test_a_morphing_plant_with_a_shorter_range_starts_inside_it(caplog, fig2a_one_shot):
    from morphquad.flight.run import FlightOptions, fly_plan

    plan = fig2a_one_shot
    res = fly_plan(plan, FlightOptions(sensors="ideal"), plant_vehicle=_short(plan), duration_s=0.2)
    assert plan.trajectory.sample([0.0]).arm_length_m[0] > 0.19
    assert res.log.arm_length_m[0] == pytest.approx(0.16)
    assert "'short' is morphing" in caplog.text


def test_a_morphing_plant_never_flies_an_arm_beyond_its_range_and_says_so(caplog, fig2a_one_shot):
    """The plan holds the arm near 0.20 m; a plant whose arm ends at 0.16 m saturates its servo
    there (the controller keeps commanding 0.20 m) and the flight reports how long."""
    from morphquad.flight.run import FlightOptions, fly_plan
    from morphquad.sim.simulator import arm_saturation_s

    plan = fig2a_one_shot
    short = _short(plan)
    res = fly_plan(plan, FlightOptions(sensors="ideal"), plant_vehicle=short, duration_s=0.6)
    assert res.log.arm_length_m.max() <= 0.16 + 1e-4
    assert arm_saturation_s(res.log, short) > 0.3
    assert "held its arm at the end of its range" in caplog.text
    caplog.clear()
    own = fly_plan(plan, FlightOptions(sensors="ideal"), duration_s=0.2)  # the plan's own vehicle
    assert arm_saturation_s(own.log, plan.vehicle) == 0.0 and "held its arm" not in caplog.text


def test_a_real_time_flight_starts_from_the_plant_vehicles_arm(fig2a_one_shot):
    """``fly``'s simulated vehicle starts where an in-process flight starts (``plant_start``)."""
    from morphquad.flight.realtime import initial_state_for
    from morphquad.flight.realtime_run import _vehicle
    from morphquad.flight.run import FlightOptions
    from morphquad.model import get_preset

    plan, fopts = fig2a_one_shot, FlightOptions(sensors="ideal")
    for plant, arm in ((get_preset("cpc"), 0.15), (_short(plan), 0.16)):
        s0 = initial_state_for(plan, fopts, plant)
        assert s0.arm_length_m == pytest.approx(arm)
        servo = 0.0 if plant.arm is None else plant.arm.dynamics.servo_angle_for(arm, 0.0, 0.0)
        assert s0.servo_angle_rad == pytest.approx(servo)  # held there by its own servo
        assert _vehicle(plan, FlightOptions(), plant, 1.0).x[17] == pytest.approx(arm)
    assert initial_state_for(plan, fopts).arm_length_m > 0.19  # the plan's own vehicle: the plan's arm


def test_fly_plant_vehicle_needs_the_simulated_vehicle():
    r = CliRunner().invoke(app, ["fly", "paper-fig2-a", "--plant-vehicle", "cpc"])
    assert r.exit_code == 2 and "--plant-vehicle is the simulated vehicle: it needs --sim-vehicle" in r.output
