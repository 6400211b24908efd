"""Identification from flight logs round-trips: fly with known values, identify them back."""

import dataclasses
import json
import tomllib

import numpy as np
import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.errors import InputFileError
from morphquad.model import get_preset, load_vehicle
from morphquad.model.aero_identification import identify_aero_csv

runner = CliRunner()


@pytest.fixture(scope="module")
def aero_log(tmp_path_factory):
    """A flight of the Fig. 2 (c) hop in a plant with known drag and lift (ideal sensors), logged."""
    out = tmp_path_factory.mktemp("aero")
    plant = dataclasses.replace(
        get_preset("morphing"), drag_coeff_per_s=0.25, drag_quadratic_per_m=0.02, translational_lift_n_per_mps2=0.012
    )
    pf = out / "plant.toml"
    from morphquad.model.vehicle_file import vehicle_toml

    pf.write_text(vehicle_toml(plant))
    res = runner.invoke(
        app,
        [
            "track",
            "paper-fig3-seven-stage",
            "--fast",
            "--no-calibrate",
            "--sensors",
            "ideal",
            "--plant-vehicle",
            str(pf),
            "--out",
            str(out / "f"),
            "--json",
        ],
    )
    assert res.exit_code in (0, 3), res.output
    return out / "f" / "flight.csv", plant


def test_drag_and_lift_are_recovered(aero_log):
    log, plant = aero_log
    fit = identify_aero_csv(log, get_preset("morphing"))
    assert fit.drag_coeff_per_s == pytest.approx(plant.drag_coeff_per_s, rel=0.1)
    assert fit.drag_quadratic_per_m == pytest.approx(plant.drag_quadratic_per_m, rel=0.25)
    assert fit.translational_lift_n_per_mps2 == pytest.approx(plant.translational_lift_n_per_mps2, rel=0.15)
    assert fit.r_squared > 0.9 and fit.max_speed_mps > 5


def test_identify_cli_writes_a_vehicle_file(aero_log, tmp_path):
    log, plant = aero_log
    out = tmp_path / "fitted.toml"
    res = runner.invoke(app, ["identify", "drag", str(log), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["fitted"]["drag_coeff_per_s"] == pytest.approx(0.25, rel=0.1)
    v = load_vehicle(out)
    assert v.translational_lift_n_per_mps2 == pytest.approx(d["fitted"]["translational_lift_n_per_mps2"])
    assert "identified from a flight log" in v.assumptions[-1]
    res = runner.invoke(app, ["identify", "drag", str(log), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output  # its own file, unchanged: replaced
    out.write_text(out.read_text() + "# my edit\n")
    res = runner.invoke(app, ["identify", "drag", str(log), "-o", str(out), "--json"])
    assert res.exit_code == 2 and "did not write it" in res.stderr and out.read_text().endswith("# my edit\n")
    res = runner.invoke(app, ["identify", "arm", str(log), "-o", str(tmp_path / "arm.toml"), "--json"])
    assert res.exit_code == 0, res.output
    fitted = tomllib.loads((tmp_path / "arm.toml").read_text())["arm"]["dynamics"]
    truth = get_preset("morphing").arm.dynamics
    assert fitted["a_per_s"] == pytest.approx(truth.a_per_s, rel=0.05)
    assert fitted["b_per_s2"] == pytest.approx(truth.b_per_s2, rel=0.05)


@pytest.mark.parametrize(
    "content, message",
    [
        ("t,v_x\n0,1\n", "missing column"),
        ("", "empty file"),
        ("t,v_x,v_y,v_z,q_w,q_x,q_y,q_z,u_1,u_2,u_3,u_4\n0,a,0,0,1,0,0,0,1,1,1,1\n", "line 2"),
    ],
)
def test_bad_logs_are_refused(tmp_path, content, message):
    f = tmp_path / "log.csv"
    f.write_text(content)
    with pytest.raises(InputFileError, match=message):
        identify_aero_csv(f, get_preset("morphing"))
    res = runner.invoke(app, ["identify", "drag", str(f)])
    assert res.exit_code == 2 and message in res.stderr


def test_identify_needs_a_moving_log(tmp_path):
    n = 400
    t = np.arange(n) * 0.01
    rows = np.column_stack([t, np.zeros((n, 3)), np.tile([1, 0, 0, 0], (n, 1)), np.full((n, 4), 2.0846)])
    f = tmp_path / "hover.csv"
    np.savetxt(f, rows, delimiter=",", header="t,v_x,v_y,v_z,q_w,q_x,q_y,q_z,u_1,u_2,u_3,u_4", comments="")
    with pytest.raises(InputFileError, match="drag and lift need speed"):
        identify_aero_csv(f, get_preset("morphing"))
