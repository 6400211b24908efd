"""A scenario's schedule of moving gates (``[[gate_moves]]``): read from the file, turned into the
lap's gate updates, and flown by ``fly`` (the companion announces them itself, so the schedule
works against any vehicle)."""

from __future__ import annotations

import numpy as np
import pytest

from morphquad.errors import InputFileError
from morphquad.flight.replan import ANNOUNCE_LEAD_S, gate_updates
from morphquad.flight.trackable import plan_for_tracking
from morphquad.model.presets import get_preset
from morphquad.scenarios import load_scenario
from morphquad.scenarios.schema import GateMove

BASE = """name = "moving"
[start]
position = [0.0, 0.0, 1.0]
[end]
position = [3.0, 0.0, 1.0]
[[waypoints]]
center = [1.0, 0.0, 1.0]
radius = 0.3
[[waypoints]]
center = [2.0, 0.5, 1.0]
radius = 0.3
"""


def _load(tmp_path, extra: str):
    p = tmp_path / "moving.toml"
    p.write_text(BASE + extra)
    return load_scenario(str(p))


def test_gate_moves_are_read_zero_based_in_metres(tmp_path):
    sc = _load(
        tmp_path,
        "[[gate_moves]]\ngate = 2\ndelta = [0.0, -0.3, 0.2]\nat_s = 1.5\n[[gate_moves]]\ngate = 1\ndelta = [0.1, 0, 0]\n",
    )
    a, b = sc.gate_moves
    assert a.gate_index == 1 and a.announce_s == 1.5 and b.gate_index == 0 and b.announce_s is None
    np.testing.assert_array_equal(a.displacement_m, [0.0, -0.3, 0.2])
    assert _load(tmp_path, "").gate_moves == ()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("gate = 3\ndelta = [0, 0, 0.1]\n", r"gate_moves\[0\]: gate 3 does not exist \(the scenario has 2\)"),
        ("gate = 0\ndelta = [0, 0, 0.1]\n", "gate"),
        ("gate = 1\ndelta = [0, 0, 2.5]\n", "more than 2 m"),
        ("gate = 1\ndelta = [0, 0, 0.1]\nat_s = -1\n", "at_s"),
        ("gate = 1\ndelta = [0, 0]\n", "delta"),
        ("gate = 1\ndelta = [0, 0, 0.1]\nwhen = 2\n", "when"),
    ],
)
def test_bad_gate_moves_are_refused_naming_the_field(tmp_path, table, message):
    with pytest.raises(InputFileError, match=message):
        _load(tmp_path, "[[gate_moves]]\n" + table)


@pytest.fixture(scope="module")
def fig2a():
    sc = load_scenario("paper-fig2-a")
    return sc, plan_for_tracking(sc, get_preset("morphing"))


def test_gate_updates_default_to_a_second_before_the_pass(fig2a):
    sc, plan = fig2a
    t_pass = plan.waypoints[0].time_s
    moves = (GateMove(0, np.array([0.0, -0.1, 0.05]), 0.3), GateMove(0, np.array([0.0, 0.1, 0.0])))
    (t0, first), (t1, second) = gate_updates(plan, sc, moves)  # sorted by announcement
    assert t0 == max(t_pass - ANNOUNCE_LEAD_S, 0.0) and t1 == 0.3
    np.testing.assert_allclose(first.center_m, np.asarray(sc.waypoints[0].center_m) + [0.0, 0.1, 0.0])
    np.testing.assert_allclose(second.center_m, np.asarray(sc.waypoints[0].center_m) + [0.0, -0.1, 0.05])
    with pytest.raises(IndexError, match="gate 2 does not exist"):
        gate_updates(plan, sc, (GateMove(1, np.zeros(3)),))
