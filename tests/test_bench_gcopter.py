"""benchmarks/_gcopter.py: GCOPTER's options from our scenario and its JSON lines (no driver needed)."""

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _gcopter import NO_SPEED_LIMIT_MPS, GcopterRun, config_for

from morphquad.model import get_preset
from morphquad.scenarios.schema import Limits


def scenario(limits: Limits):
    return SimpleNamespace(
        map=SimpleNamespace(bounds_m=np.array([[0.0, -1.0, 0.0], [10.0, 1.0, 3.0]]), voxel_m=0.05),
        limits=limits,
        start=SimpleNamespace(position_m=np.array([1.0, 0.0, 1.0])),
        end=SimpleNamespace(position_m=np.array([9.0, 0.0, 1.0])),
    )


def test_config_carries_our_limits_and_the_full_span_ball():
    v = get_preset("morphing")
    cfg = config_for(scenario(Limits(max_speed_mps=6.0, max_tilt_deg=36.0)), v, clearance_m=0.03, rrt_retries=2)
    assert cfg.dilate == pytest.approx(v.arm_length_max_m + 0.03)
    assert cfg.tilt == pytest.approx(math.radians(36.0))
    assert cfg.vmax == 6.0 and cfg.labels[0][0] == "omgmax"  # the morphing preset has no body-rate limit
    assert cfg.thrust_min == pytest.approx(4 * v.rotor_thrust_min_n)
    assert cfg.thrust_max == pytest.approx(4 * v.rotor_thrust_max_n)
    args = cfg.args()
    assert args[args.index("--bounds") + 1] == "0.0,10.0,-1.0,1.0,0.0,3.0"
    assert args[args.index("--rrt-retries") + 1] == "2"
    assert "--labels" not in args


def test_missing_speed_limit_is_labelled_and_body_rate_comes_from_the_vehicle():
    cfg = config_for(scenario(Limits()), get_preset("cpc"), clearance_m=0.0)
    assert cfg.vmax == NO_SPEED_LIMIT_MPS
    names = dict(cfg.labels)
    assert "vmax" in names and "tilt" in names and "omgmax" not in names
    assert cfg.omgmax == 15.0  # the smaller of cpc's roll/pitch-rate limits


def test_run_line_parses_and_gives_the_thrust_axis():
    s = math.sqrt(0.5)
    line = json.dumps(
        {
            "ok": True,
            "failed": "",
            "total_ms": 12.0,
            "stages_ms": {"voxel": 1.0, "route": 11.0},
            "lap_s": 2.5,
            "t_s": [0.0, 0.1],
            "pos_m": [[0, 0, 0], [1, 0, 0]],
            "quat_wxyz": [[1, 0, 0, 0], [s, s, 0, 0]],
            "polytopes": 3,
        }
    )
    r = GcopterRun.from_line(line)
    assert r.total_s == pytest.approx(0.012) and r.stages_s["route"] == pytest.approx(0.011)
    assert r.raw["polytopes"] == 3 and "pos_m" not in r.raw
    np.testing.assert_allclose(r.body_z, [[0, 0, 1], [0, -1, 0]], atol=1e-12)  # 90 deg about x
    failed = GcopterRun.from_line(json.dumps({"ok": False, "failed": "route", "total_ms": 5.0, "stages_ms": {}}))
    assert not failed.ok and math.isnan(failed.lap_s) and failed.position_m.shape == (0, 3)
