import json

import numpy as np
import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.report.trajectory_csv import COLUMNS, read_trajectory_csv

runner = CliRunner()


def test_plan_json_and_outputs(tmp_path):
    out = tmp_path / "o"
    res = runner.invoke(app, ["plan", "paper-fig2-a", "--json", "--out", str(out), "--rate", "100"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)  # exactly one JSON object on stdout
    for key in (
        "scenario",
        "vehicle",
        "mode",
        "lap_time_s",
        "path_length_m",
        "arm_length_m",
        "waypoints",
        "max_excess",
        "feasible",
        "iterations",
        "wall_time_s",
    ):
        assert key in data
    assert data["mode"] == "morphing" and data["feasible"] is True
    assert set(data["waypoints"][0]) >= {"index", "time_s", "position_m", "arm_length_m", "clearance_m"}
    for name in (
        "plan.json",
        "trajectory.csv",
        "plan.npz",
        "trajectory_3d.png",
        "top_view.png",
        "arm_length.png",
        "dynamics.png",
    ):
        assert (out / name).is_file(), name
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == COLUMNS and len(COLUMNS) == 34
    csv = read_trajectory_csv(out / "trajectory.csv")
    assert np.diff(csv["t"]).max() == pytest.approx(0.01, abs=1e-6)
    thrust = csv["u_1"] + csv["u_2"] + csv["u_3"] + csv["u_4"]
    assert thrust[0] == pytest.approx(0.85 * 9.81, rel=1e-6)  # starts at hover


def test_plan_rigid_seven_stage_exit_2():
    res = runner.invoke(app, ["plan", "paper-fig3-seven-stage", "--rigid", "--json"])
    assert res.exit_code == 2
    assert "impassable" in res.stderr and res.stdout == ""


@pytest.mark.parametrize(
    "args, message",
    [
        (["no-such-scenario"], "neither built in"),
        (["paper-fig2-a", "--arm-length", "0.15"], "--arm-length only applies to a rigid plan"),
        (["paper-fig2-a", "--rigid", "--arm-length", "0.5"], "outside the vehicle's range"),
        (["paper-fig2-a", "--vehicle", "nope"], "neither a preset"),
        (["paper-fig2-a", "--penalty", "l2"], "'l2' is not one of"),
        (["paper-fig2-a", "--refine-pieces", "0"], "--refine-pieces must be an integer in [1, 16]"),
        (["paper-fig2-a", "--refine-pieces", "100"], "--refine-pieces must be an integer in [1, 16]"),
        (["paper-fig2-a", "--rate", "1e6"], "--rate must be in (0, 1000] Hz"),
        (["paper-fig2-a", "--clearance-margin", "-1"], "--clearance-margin must be in [0, 1) m"),
    ],
)
def test_plan_bad_inputs_exit_2_naming_the_cause(args, message):
    res = runner.invoke(app, ["plan", *args])
    assert res.exit_code == 2, res.output
    assert message in res.output + res.stderr
    assert "Traceback" not in res.output + res.stderr


def test_plan_two_stage_and_smoothed_l1_json():
    res = runner.invoke(app, ["plan", "paper-fig2-a", "--refine-pieces", "2", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert [s["pieces_per_segment"] for s in d["stages"]][-1] >= 2
    assert all(s["max_sampled_violation"] is not None for s in d["stages"])
    res = runner.invoke(app, ["plan", "paper-fig2-a", "--fast", "--penalty", "smoothed-l1", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["feasible"] is True


def test_plan_start_faster_than_the_limit_is_refused_up_front(tmp_path):
    f = tmp_path / "fast.toml"
    f.write_text(
        'name = "fast"\n[start]\nposition = [0, 0, 1]\nvelocity = [2, 0, 0]\n[end]\nposition = [3, 0, 1]\n'
        "[[waypoints]]\ncenter = [1.5, 0.5, 1]\nradius = 0.3\n[limits]\nmax_speed_mps = 1.0\n"
    )
    res = runner.invoke(app, ["plan", str(f), "--json"])
    assert res.exit_code == 2, res.output
    assert "start velocity" in res.stderr and "max_speed_mps" in res.stderr and res.stdout == ""


def test_plan_infeasible_result_exits_3(monkeypatch):
    """A plan that solved but violates a limit: one JSON object, exit 3, the limit named."""
    import dataclasses

    from morphquad.planning.result import PlanStatus
    from morphquad.planning.solve import planner as planner_mod

    real = planner_mod.Planner.plan

    def infeasible(self, *a, **kw):
        res = real(self, *a, **kw)
        bad = dataclasses.replace(res.checks[0], excess=1.0)
        return dataclasses.replace(res, checks=(bad,) + res.checks[1:], status=PlanStatus.INFEASIBLE)

    monkeypatch.setattr(planner_mod.Planner, "plan", infeasible)
    res = runner.invoke(app, ["plan", "paper-fig2-a", "--fast", "--json"])
    assert res.exit_code == 3, res.output
    data = json.loads(res.stdout)
    assert data["feasible"] is False and data["violated"] == [next(iter(data["max_excess"]))]
    assert "plan infeasible" in res.stderr


def test_compare_json():
    res = runner.invoke(app, ["compare", "paper-fig2-b", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["morphing"]["mode"] == "morphing" and d["rigid"]["mode"] == "rigid"
    assert d["lap_time_reduction_pct"] > 0 and d["path_length_reduction_pct"] > 0


def test_scenarios_lists_builtins():
    res = runner.invoke(app, ["scenarios"])
    assert res.exit_code == 0 and "split-s" in res.stdout
