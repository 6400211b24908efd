"""benchmarks/realtime.py: which flights it asks ``fly`` for and how it labels them (no flight)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from realtime import _row, fly_cases, run_name


def test_every_fly_case_uses_the_setpoint_asked_for_and_attitude_is_labelled():
    for setpoint in ("actuator", "attitude"):
        cases = fly_cases("plan", "paper-fig3-seven-stage", ["--sim-vehicle"], setpoint)
        assert len(cases) == 4
        for args in cases.values():
            assert args[0] == "fly" and args[args.index("--setpoint") + 1] == setpoint
    assert run_name("actuator")[0] == "realtime"  # the CLI's default: the registered result
    name, title = run_name("attitude")
    assert name == "realtime_attitude" and "not the CLI's default" in title


def test_the_lap_column_is_the_flown_lap_as_track_reports_it():
    doc = {"lap_flown_s": 12.03, "realtime": {"flown_s": 12.53, "lap_flown_s": 12.03, "loops": {}}, "gates": []}
    assert _row("fly", doc, {"lap_flown_s": 12.0})["lap_s"] == 12.03
