import json
import tomllib

from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.model import get_preset, load_vehicle

runner = CliRunner()


def test_vehicle_show_json_round_trips_as_a_vehicle_file(tmp_path):
    for name in ("morphing", "cpc"):
        res = runner.invoke(app, ["vehicle", "show", name, "--json"])
        assert res.exit_code == 0, res.output
        data = json.loads(res.stdout)
        assert data["mass_kg"] == 0.85 and "arm_length_min_m" in data  # field names, not labels
        f = tmp_path / f"{name}.json"
        f.write_text(res.stdout)
        assert load_vehicle(f) == get_preset(name)


def test_vehicle_show_toml_round_trips(tmp_path):
    res = runner.invoke(app, ["vehicle", "show", "morphing", "--toml"])
    assert res.exit_code == 0, res.output
    f = tmp_path / "m.toml"
    f.write_text(res.stdout)
    assert tomllib.loads(res.stdout)["arm"]["dynamics"]["a_per_s"] < 0
    assert load_vehicle(f) == get_preset("morphing")


def test_vehicle_show_derived():
    res = runner.invoke(app, ["vehicle", "show", "morphing", "--json", "--derived"])
    data = json.loads(res.stdout)
    assert abs(data["derived"]["hover_rotor_speed_rpm"] - 3337.5) < 1
    assert abs(data["derived"]["thrust_to_weight"] - 2.0) < 1e-3
    assert any("assumed" in a for a in data["vehicle"]["assumptions"])


def test_vehicle_show_table_cpc():
    res = runner.invoke(app, ["vehicle", "show", "cpc"])
    assert res.exit_code == 0 and "rigid" in res.stdout and "assumptions" in res.stdout
    assert "inertia_base_kgm2" in res.stdout and "kg m^2" in res.stdout


def test_vehicle_show_bad_file_exit_2(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text('base = "morphing"\narm_length_min_m = 0.3\n')
    res = runner.invoke(app, ["vehicle", "show", str(f)])
    assert res.exit_code == 2
    assert "arm_length_min_m" in res.stderr and "arm_length_max_m" in res.stderr
    assert "Traceback" not in res.output + res.stderr
    f.write_text('base = "morphing"\nmass_kg = "0.9"\n')
    res = runner.invoke(app, ["vehicle", "show", str(f)])
    assert res.exit_code == 2 and "mass_kg" in res.stderr and "valid number" in res.stderr
