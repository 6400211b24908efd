"""Start-up stays light: importing morphquad, --version, --help, listing and refusing bad input
load no numba kernel, scipy, matplotlib, casadi, rotorpy, dask, pyarrow, plotly, foxglove or
pydantic."""

import json
import subprocess
import sys

import pytest

HEAVY = (
    "numba",
    "scipy",
    "matplotlib",
    "casadi",
    "rotorpy",
    "dask",
    "distributed",
    "pyarrow",
    "plotly",
    "foxglove",
    "mcap",
    "daqp",
    "pydantic",  # file schemas only; typer 0.29 imports it to coerce every parameter (+0.15-0.2 s)
)

PROBE = """
import atexit, json, sys
def dump():
    sys.stderr.write("MODULES=" + json.dumps(sorted(m for m in sys.modules)) + "\\n")
atexit.register(dump)
{body}
"""


def _modules(body: str) -> set[str]:
    r = subprocess.run([sys.executable, "-c", PROBE.format(body=body)], capture_output=True, text=True, timeout=120)
    line = [x for x in r.stderr.splitlines() if x.startswith("MODULES=")]
    assert line, r.stderr
    return set(json.loads(line[-1][8:]))


def _cli(*args: str) -> str:
    return (
        "import sys\nfrom morphquad.cli.main import main\nsys.argv = ['morphquad', "
        + ", ".join(repr(a) for a in args)
        + "]\ntry:\n    main()\nexcept SystemExit:\n    pass\n"
    )


LIGHT = [
    "import morphquad",
    "import morphquad.planning, morphquad.flight, morphquad.sweep, morphquad.report, morphquad.scenarios",
    _cli("--version"),
    _cli("--help"),
    _cli("plan", "--help"),
    _cli("scenarios"),
    _cli("plan", "no-such-scenario"),
    _cli("track", "x", "--seed", "-1"),
    _cli("track", "no-such-scenario"),
    _cli("bound", "no-such-scenario"),
]


@pytest.mark.parametrize(
    ("body", "allowed"),
    [(b, ()) for b in LIGHT] + [(_cli("sweep", "--list"), ("pydantic",))],  # it reads the sweep files
)
def test_light_start(body, allowed):
    loaded = _modules(body)
    heavy = sorted(m for m in loaded if m.split(".")[0] in HEAVY and m.split(".")[0] not in allowed)
    assert not heavy, heavy
