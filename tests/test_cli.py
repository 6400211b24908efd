import json

from typer.testing import CliRunner

from morphquad.cli.main import app

runner = CliRunner()


def test_vehicle_show_json():
    res = runner.invoke(app, ["vehicle", "show", "morphing", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["name"] == "morphing" and not data["rigid"]
    assert abs(data["derived"]["hover_rotor_speed_rpm"] - 3337.5) < 1
    assert abs(data["derived"]["thrust_to_weight"] - 2.0) < 1e-3
    assert data["parameters"]["mass"] == {"value": 0.85, "unit": "kg"}
    assert any("assumed" in a for a in data["assumptions"])


def test_vehicle_show_table_cpc():
    res = runner.invoke(app, ["vehicle", "show", "cpc"])
    assert res.exit_code == 0 and "rigid" in res.stdout and "assumptions" in res.stdout


def test_vehicle_show_bad_file_exit_2(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text('base = "morphing"\narm_length_min_m = 0.3\n')
    res = runner.invoke(app, ["vehicle", "show", str(f)])
    assert res.exit_code == 2
    assert "arm_length_min_m" in res.stderr and "Traceback" not in res.output + res.stderr
