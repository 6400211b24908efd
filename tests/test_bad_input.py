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


def test_numba_thread_counts_are_validated_before_numba_loads():
    for value in ("0", "100000", "-3", "two"):
        res = _run(["scenarios"], env={"NUMBA_NUM_THREADS": value})
        assert res.returncode == 2 and "NUMBA_NUM_THREADS" in res.stderr and "Traceback" not in res.stderr, value
