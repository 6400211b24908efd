"""Bad input of every kind ends in exit 2 (or 3) with a message naming the cause: never a
traceback, a signal, a hang or a silent wrong answer (issue 22's kinds; the whole catalogue runs as
``python benchmarks/bad_input.py``)."""

from __future__ import annotations

import os
import subprocess
import sys

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from morphquad.cli.main import app

runner = CliRunner()

SCENARIO = """
name = "{name}"
vehicle = "{vehicle}"
[start]
position = [0.0, 0.0, 1.0]
[end]
position = [2.0, 0.0, 1.0]
[[waypoints]]
name = "{gate}"
center = [1.0, 0.0, 1.0]
radius = 0.5
"""


def _morph(**extra: str) -> str:
    lines = ['base = "morphing"'] + [f"{k} = {v}" for k, v in extra.items()]
    return "\n".join(lines) + "\n"


markup_names = st.text(alphabet="[]/\\abc =#:", min_size=1, max_size=20).filter(
    lambda s: s.strip() and "\\" not in s and '"' not in s
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=markup_names)
@example(name=":a:")  # an emoji code: rich would print it as a glyph
@example(name="[/]")
def test_names_with_rich_markup_print_as_written(tmp_path, name):
    v = tmp_path / "v.toml"
    v.write_text(_morph(name=f'"{name}"'))
    res = runner.invoke(app, ["vehicle", "show", str(v)])
    assert res.exit_code == 0, res.output
    assert name in res.stdout.replace("\n", "")


def test_a_plan_of_names_with_markup_prints_its_tables(tmp_path):
    v = tmp_path / "v.toml"
    v.write_text(_morph(name='"[/]"'))
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.format(name="[/]", vehicle=v.name, gate="[bold]g[/]"))
    res = runner.invoke(app, ["plan", str(f), "--fast"])
    assert res.exit_code in (0, 3), res.output
    assert "plan '[/]'" in res.stdout and "vehicle '[/]'" in res.stdout


def _run(args: list[str], env: dict[str, str] | None = None, stdout=subprocess.PIPE) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "morphquad.cli.main", *args],
        env={**os.environ, **(env or {})},
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
    )


def test_stdout_on_a_full_device_is_exit_2_with_a_message():
    with open("/dev/full", "w") as full:
        for args in (["--version"], ["scenarios"], ["vehicle", "show", "morphing", "--json"]):
            res = _run(args, stdout=full)
            assert res.returncode == 2 and "No space left on device" in res.stderr, (args, res.stderr)
            assert "Traceback" not in res.stderr


def test_stdout_into_a_closed_pipe_exits_0_quietly():
    """``morphquad vehicle show morphing | head -1``: the reader left, nothing failed (exit 0, no message)."""
    for args in (["vehicle", "show", "morphing"], ["scenarios"], ["vehicle", "show", "morphing", "--json"]):
        r, w = os.pipe()
        os.close(r)  # the reader is gone before the first write
        with os.fdopen(w, "w") as closed:
            res = _run(args, stdout=closed)
        assert res.returncode == 0 and res.stderr == "", (args, res.returncode, res.stderr)


def test_numba_thread_counts_are_validated_before_numba_loads():
    for value in ("0", "100000", "-3", "two"):
        res = _run(["scenarios"], env={"NUMBA_NUM_THREADS": value})
        assert res.returncode == 2 and "NUMBA_NUM_THREADS" in res.stderr and "Traceback" not in res.stderr, value


def _nested(fmt: str, depth: int) -> str:
    inner = "[" * depth + "1" + "]" * depth
    if fmt == "toml":
        return f"name = 'x'\nmass_kg = {inner}\n"
    if fmt == "json":
        return '{"name": "x", "mass_kg": ' + inner + "}"
    return "initState:\n  pos: " + inner + "\nendState: {pos: [0, 0, 1]}\norders: [g]\ng: {type: SingleBall}\n"


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(["toml", "json", "yaml"]), depth=st.sampled_from([33, 100, 400, 3000, 60000]))
def test_deep_nesting_is_refused_by_name(tmp_path, fmt, depth):
    f = tmp_path / f"deep.{fmt}"
    f.write_text(_nested(fmt, depth))
    args = ["import-togt", str(f)] if fmt == "yaml" else ["vehicle", "show", str(f)]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "nested more than 32 levels" in res.output or "invalid" in res.output


def test_deep_nesting_in_scenario_and_sweep_files(tmp_path):
    deep = "[" * 500 + "1" + "]" * 500
    s = tmp_path / "s.toml"
    s.write_text(SCENARIO.format(name="x", vehicle="morphing", gate="g") + f"\n[limits]\nmax_speed_mps = {deep}\n")
    w = tmp_path / "w.toml"
    w.write_text(f'name = "w"\n[base]\nscenario = "slot"\n[[axes]]\nfield = "seed"\nvalues = {deep}\n')
    for args in (["plan", str(s)], ["sweep", str(w), "--dry-run"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and "nested more than" in res.output, (args, res.output)


TOGT = """initState: {pos: [0.0, 0.0, 1.0]}
endState: {pos: [4.0, 0.0, 1.0]}
orders: [g1]
g1: {type: SingleBall, position: [2.0, 0.0, 1.0], radius: 0.5}
"""


def test_yaml_alias_bombs_duplicate_keys_and_fractional_midpoints_are_refused(tmp_path):
    bomb = 'a: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x"]\n'
    for k in "bcdefghi":
        bomb += f"{k}: &{k} [*{chr(ord(k) - 1)}, *{chr(ord(k) - 1)}, *{chr(ord(k) - 1)}, *{chr(ord(k) - 1)}]\n"
    cases = {
        "bomb": TOGT.replace("g1: {type", "name: *i\ng1: {type").replace("orders", bomb + "orders"),
        "dup": TOGT + "g1: {type: SingleBall, position: [3.0, 0.0, 1.0], radius: 0.2}\n",
        "mid": TOGT.replace(
            "g1: {type: SingleBall, position: [2.0, 0.0, 1.0], radius: 0.5}",
            "g1: {type: RectanglePrisma, position: [2.0, 0.0, 1.0], rpy: [0, 0, 0], width: 1, height: 1, "
            "length: 1.0, midpoints: 2.7}",
        ),
    }
    for what, message in (("bomb", "aliases"), ("dup", "appears twice"), ("mid", "midpoints")):
        f = tmp_path / f"{what}.yaml"
        f.write_text(cases[what])
        res = runner.invoke(app, ["import-togt", str(f)])
        assert res.exit_code == 2 and message in res.output, (what, res.output)
    (tmp_path / "ok.yaml").write_text(TOGT)
    assert runner.invoke(app, ["import-togt", str(tmp_path / "ok.yaml")]).exit_code == 0


RECT = "g1: {type: RectanglePrisma, position: [2.0, 0.0, 1.0], rpy: [0, 0, 0], width: 1, height: 1"


def test_no_togt_field_is_dropped_or_cut_silently(tmp_path):
    """Every TOGT value the import would drop or change is refused, naming the field and value."""
    ball = "g1: {type: SingleBall, position: [2.0, 0.0, 1.0], radius: 0.5}"
    cases = {
        "midpoints 2.7 on a flat gate": (RECT + ", midpoints: 2.7}", "midpoints: expected a whole number", "2.7"),
        "midpoints 2 on a flat gate": (RECT + ", midpoints: 2}", "has none", "midpoints = 2"),
        "midpoints on a 1 mm gate": (RECT + ", length: 0.001, midpoints: 1}", "length = 0.001 m", "midpoints"),
        "a ball's length": (ball[:-1] + ", length: 2.0}", "length is not a SingleBall field", "radius"),
        "a ball's rpy": (ball[:-1] + ", rpy: [0, 90, 0]}", "rpy is not a SingleBall field", "margin"),
        "a triangle's marginW": (RECT.replace("Rectangle", "Triangle") + ", marginW: 0.2}", "marginW", "Triangle"),
        "a negative margin": (ball[:-1] + ", margin: -0.4}", "margin = -0.4", ">= 0"),
        "a margin past the size": (RECT + ", marginW: 1.5}", "width - marginW = -0.5 m", "no opening"),
        "a list as name": (ball[:-1] + ", name: [a, b]}", ".name", "['a', 'b']"),
        "a long name": (ball[:-1] + ", name: " + "n" * 61 + "}", "at most 60 characters", "nnnn"),
        "stationary as text": (ball[:-1] + ", stationary: maybe}", "stationary", "'maybe'"),
        "a start's jerk": (ball, "initState.jer", "zero jerk"),
    }
    for what, (gate, *messages) in cases.items():
        text = TOGT.replace(ball, gate)
        if what == "a start's jerk":
            text = text.replace(
                "initState: {pos: [0.0, 0.0, 1.0]}", "initState: {pos: [0.0, 0.0, 1.0], jer: [0, 1, 0]}"
            )
        f = tmp_path / "race.yaml"
        f.write_text(text)
        res = runner.invoke(app, ["import-togt", str(f)])
        assert res.exit_code == 2 and all(m in res.output for m in messages), (what, res.output)
        assert "Traceback" not in res.output
    ok = TOGT.replace(ball, RECT + ", length: 0.0, midpoints: 0, stationary: true}")  # TOGT's own flat gates
    (tmp_path / "ok.yaml").write_text(ok.replace("{pos: [0.0, 0.0, 1.0]}", "{pos: [0.0, 0.0, 1.0], jer: [0, 0, 0]}"))
    assert runner.invoke(app, ["import-togt", str(tmp_path / "ok.yaml")]).exit_code == 0


def test_encodings_are_named_and_a_utf8_bom_is_accepted(tmp_path):
    text = 'base = "morphing"\nname = "caf\u00e9"\n'
    cases = {
        "bom": (b"\xef\xbb\xbf" + text.encode(), 0, "caf\u00e9"),
        "utf16": (text.encode("utf-16"), 2, "UTF-16"),
        "latin1": (text.encode("latin-1"), 2, "not UTF-8"),
        "binary": (b"\x00\x01\x02PK\x03\x04" * 50, 2, "not a text file"),
    }
    for what, (raw, code, message) in cases.items():
        f = tmp_path / f"{what}.toml"
        f.write_bytes(raw)
        res = runner.invoke(app, ["vehicle", "show", str(f)])
        assert res.exit_code == code and message in res.output, (what, res.output)
        log = tmp_path / f"{what}.csv"
        log.write_bytes(raw if what != "bom" else b"\xef\xbb\xbft,servo_angle,arm_length\n")
        res = runner.invoke(app, ["identify", "arm", str(log)])
        assert res.exit_code == 2 and "Traceback" not in res.output, (what, res.output)
        if what != "bom":
            assert message in res.output, (what, res.output)


def test_a_doubled_or_stray_byte_order_mark_is_named_with_its_file(tmp_path):
    """A doubled UTF-8 BOM (a parser's "invalid statement at line 1, column 1") and a BOM inside
    the text (two files joined) are named, with the file, in every kind of file users give."""
    bom = b"\xef\xbb\xbf"
    vehicle = b'base = "morphing"\nmass_kg = 1.0\n'
    cases = [
        ("v.toml", bom + bom + vehicle, ["vehicle", "show"], "starts with two UTF-8 byte-order marks"),
        ("v2.toml", bom + b'base = "morphing"\n' + bom + b"mass_kg = 1.0\n", ["vehicle", "show"], "line 2, column 1"),
        ("race.yaml", bom + bom + TOGT.encode(), ["import-togt"], "two UTF-8 byte-order marks"),
        ("s.toml", bom + bom + SCENARIO.format(name="a", vehicle="morphing", gate="g").encode(), ["plan"], "two"),
        ("log.csv", bom + bom + b"t,servo_angle,arm_length\n0,0,0.2\n", ["identify", "arm"], "byte-order marks"),
    ]
    for name, raw, argv, message in cases:
        f = tmp_path / name
        f.write_bytes(raw)
        res = runner.invoke(app, [*argv, str(f)])
        assert res.exit_code == 2 and message in res.output and name in res.output, (name, res.output)
        assert "Invalid statement" not in res.output and f.read_bytes() == raw


def test_a_path_too_long_is_named(tmp_path):
    long = str(tmp_path / ("n" * 300) / "s.toml")
    for args in (["plan", long], ["vehicle", "show", long], ["track", str(tmp_path / ("n" * 300))], ["sweep", long]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and "Traceback" not in res.output, (args, res.output)
    res = runner.invoke(app, ["plan", "slot", "--out", str(tmp_path / ("o" * 300))])
    assert res.exit_code == 2 and "longer than this file system allows" in res.output


def _arm_log(tmp_path, name, t, alpha, ell):
    f = tmp_path / name
    lines = ["t,servo_angle,arm_length"] + [f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(t, alpha, ell)]
    f.write_text("\n".join(lines) + "\n")
    return f


def test_identify_arm_refuses_degenerate_logs_and_writes_no_vehicle(tmp_path):
    import numpy as np

    t = np.arange(400) * 0.01
    rng = np.random.default_rng(3)
    cases = {
        "constant": (np.full(t.size, 0.5), np.full(t.size, 0.15), 2, "constant"),
        "still-servo": (np.full(t.size, 0.5), 0.15 + 1e-3 * rng.standard_normal(t.size), 2, "servo angle is constant"),
        "noise": (rng.uniform(0, 3, t.size), 0.15 + 0.01 * rng.standard_normal(t.size), 3, "R^2"),
        "few": (np.linspace(0, 1, 10), np.linspace(0.2, 0.1, 10), 2, "at least 50 samples"),
    }
    for what, (alpha, ell, code, message) in cases.items():
        tt = t[: alpha.size]
        f = _arm_log(tmp_path, f"{what}.csv", tt, alpha, ell)
        out = tmp_path / f"{what}.toml"
        res = runner.invoke(app, ["identify", "arm", str(f), "-o", str(out)])
        assert res.exit_code == code and message in res.output, (what, res.output)
        assert not out.exists(), what


def test_identify_drag_refuses_zero_quaternions(tmp_path):
    import numpy as np

    n = 400
    t = np.arange(n) * 0.01
    v = np.column_stack([np.linspace(0, 5, n), np.zeros(n), np.zeros(n)])
    rows = np.column_stack([t, v, np.zeros((n, 4)), np.full((n, 4), 2.0846)])
    f = tmp_path / "drag.csv"
    np.savetxt(f, rows, delimiter=",", header="t,v_x,v_y,v_z,q_w,q_x,q_y,q_z,u_1,u_2,u_3,u_4", comments="")
    res = runner.invoke(app, ["identify", "drag", str(f)])
    assert res.exit_code == 2 and "quaternion" in res.output and "norm 0" in res.output, res.output
