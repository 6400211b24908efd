"""Fuzzing the file inputs: generated scenario and vehicle files -- valid, mutated and garbage --
through the CLI.  Exit 0, 2 or 3 only, never a traceback, never a partial output folder."""

from pathlib import Path

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.model import get_preset
from morphquad.model.vehicle_file import vehicle_to_mapping

RUNNER = CliRunner()
GARBAGE = st.one_of(
    st.text(max_size=20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**12), 10**12),
    st.booleans(),
    st.lists(st.floats(-1e3, 1e3), max_size=5),
    st.just({}),
    st.none(),
)


def _scenario(rng_vals) -> dict:
    x, y, z, r, shape, w, h, yaw = rng_vals
    way = (
        {"center": [x, y, z], "radius": r}
        if shape == "ball"
        else {
            "shape": shape,
            "position": [x, y, z],
            "rpy_deg": [0.0, -90.0, yaw],
            **(
                {"width_m": w, "height_m": h}
                if shape in ("rectangle", "triangle")
                else {"radius_m": w}
                if shape == "pentagon"
                else {"side_m": w}
            ),
        }
    )
    return {
        "name": "fuzz",
        "vehicle": "morphing",
        "start": {"position": [-2.0, 0.0, 1.2]},
        "end": {"position": [2.0, 0.0, 1.2]},
        "waypoints": [way],
    }


scenarios = st.tuples(
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
    st.floats(0.8, 2.0),
    st.floats(0.1, 0.6),
    st.sampled_from(["ball", "rectangle", "triangle", "pentagon", "hexagon"]),
    st.floats(0.2, 1.5),
    st.floats(0.2, 1.5),
    st.floats(-180, 180),
).map(_scenario)


def _paths(d: dict, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, item in enumerate(v):
                yield from _paths(item, (*prefix, k, i))


def _mutate(data: dict, path, kind: str, value):
    node = data
    for k in path[:-1]:
        node = node[k]
    last = path[-1]
    if kind == "delete":
        del node[last]
    elif kind == "unknown":
        node[f"{last}_x"] = 1
    else:
        node[last] = value
    return data


def _dump(data) -> str | None:
    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [clean(x) for x in v if x is not None]
        return v

    try:
        return tomli_w.dumps(clean(data))
    except (TypeError, ValueError):
        return None


def _check(result, out: Path | None = None):
    assert result.exit_code in (0, 2, 3), (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output, result.output
    if out is not None and out.exists():  # all or nothing
        names = {p.name for p in out.iterdir()}
        assert {"plan.json", "plan.npz", "trajectory.csv"} <= names, names


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scenarios)
def test_valid_scenarios_plan_or_fail_cleanly(tmp_path, data):
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    if out.exists():
        import shutil

        shutil.rmtree(out)
    r = RUNNER.invoke(app, ["plan", str(f), "--fast", "--out", str(out)])
    _check(r, out)
    if r.exit_code == 2:  # refused input names something
        assert "error:" in r.output


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scenarios, st.data(), st.sampled_from(["delete", "unknown", "value"]), GARBAGE)
def test_mutated_scenarios_are_refused_or_planned(tmp_path, data, draw, kind, value):
    paths = list(_paths(data))
    path = draw.draw(st.sampled_from(paths))
    text = _dump(_mutate(data, path, kind, value))
    if text is None:
        return
    f = tmp_path / "m.toml"
    f.write_text(text)
    r = RUNNER.invoke(app, ["plan", str(f), "--fast"])
    _check(r)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data(), st.sampled_from(["delete", "unknown", "value"]), GARBAGE)
def test_mutated_vehicle_files_are_refused_or_shown(tmp_path, draw, kind, value):
    data = vehicle_to_mapping(get_preset("morphing"))
    path = draw.draw(st.sampled_from(list(_paths(data))))
    text = _dump(_mutate(data, path, kind, value))
    if text is None:
        return
    f = tmp_path / "v.toml"
    f.write_text(text)
    r = RUNNER.invoke(app, ["vehicle", "show", str(f), "--json"])
    _check(r)
    if r.exit_code == 0:  # accepted: it must also be usable
        r2 = RUNNER.invoke(app, ["plan", "paper-fig2-a", "--vehicle", str(f), "--fast"])
        _check(r2)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=400) | st.text(max_size=400))
def test_garbage_files_exit_2(tmp_path, blob):
    for name, args in (
        ("g.toml", ["plan"]),
        ("g.yaml", ["plan"]),
        ("v.toml", ["vehicle", "show"]),
        ("w.toml", ["sweep", "--dry-run"]),
    ):
        f = tmp_path / name
        if isinstance(blob, bytes):
            f.write_bytes(blob)
        else:
            f.write_text(blob)
        r = RUNNER.invoke(app, [*args, str(f)])
        _check(r)
        assert r.exit_code == 2, r.output


def test_a_huge_gate_is_refused_naming_the_field(tmp_path):
    """Found by the mutation fuzz above (lowest-dependency CI job): a pentagon of circumradius
    1.5e308 m overflowed the gate geometry into a singular matrix and a traceback (exit 1).
    Sizes are now at most 1 km and coordinates within 100 km."""
    f = tmp_path / "huge.toml"
    f.write_text(
        'name = "fuzz"\nvehicle = "morphing"\n[start]\nposition = [-2.0, 0.0, 1.2]\n[end]\nposition = [2.0, 0.0, 1.2]\n'
        '[[waypoints]]\nshape = "pentagon"\nposition = [0.0, 0.0, 1.0]\nrpy_deg = [0.0, -90.0, 0.0]\n'
        "radius_m = 1.5292091183395417e+308\n"
    )
    r = RUNNER.invoke(app, ["plan", str(f), "--fast"])
    assert r.exit_code == 2, (r.exit_code, r.output, r.exception)
    assert "waypoints.0.radius_m" in r.output
    f.write_text(
        f.read_text()
        .replace("radius_m = 1.5292091183395417e+308", "radius_m = 0.5")
        .replace("position = [0.0, 0.0, 1.0]", "position = [1.0e6, 0.0, 1.0]")
    )
    r = RUNNER.invoke(app, ["plan", str(f), "--fast"])
    assert r.exit_code == 2 and "waypoints.0.position" in r.output, r.output
