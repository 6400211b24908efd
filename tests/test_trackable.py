"""The margins of a trackable plan against the controller that flies it."""

import pytest

from morphquad.constants import GRAVITY_MPS2
from morphquad.control import ControllerOptions
from morphquad.flight.trackable import TrackingMargins, trackable_planner_options
from morphquad.model import get_preset
from morphquad.planning.options import PlannerOptions


def _room(v, up_mps2: float) -> float:
    """Share of the rotor-thrust range hover leaves above the floor under an upward push."""
    hover = v.mass_kg * (GRAVITY_MPS2 - up_mps2) / 4.0
    return (hover - v.rotor_thrust_min_n) / (v.rotor_thrust_max_n - v.rotor_thrust_min_n)


def test_no_push_keeps_the_full_floor_margin():
    v = get_preset("morphing")
    opts = trackable_planner_options(PlannerOptions(), TrackingMargins(), v, ControllerOptions())
    assert opts.margins.rotor_floor_margin == pytest.approx(0.05)
    assert opts.margins.rotor_ceiling_margin == pytest.approx(0.15)


@pytest.mark.parametrize("reserve", [0.0, 0.02, 0.03])
def test_updraft_plan_stays_above_the_controller_clip_and_can_hover(reserve):
    """With a 1 m/s^2 updraft the morphing vehicle's hover sits 3.4 % of the range above the
    floor: the plan's floor margin must lie between the controller's collective clip (else the
    plan descends where the controller will not go) and hover (else it cannot hover)."""
    v = get_preset("morphing")
    room = _room(v, 1.0)
    assert 0.03 < room < 0.04
    ctrl = ControllerOptions(torque_reserve=reserve)
    base = PlannerOptions(external_acceleration_mps2=(0.0, 0.0, 1.0))
    margin = trackable_planner_options(base, TrackingMargins(), v, ctrl).margins.rotor_floor_margin
    assert reserve <= margin < room
    assert margin == pytest.approx(reserve + 0.5 * (room - reserve))


def test_clip_above_hover_falls_back_to_half_the_room():
    """A clip above hover cannot be honoured by any plan that hovers: half the room, as before."""
    v = get_preset("morphing")
    room = _room(v, 1.0)
    ctrl = ControllerOptions(torque_reserve=0.045)
    assert ctrl.torque_reserve > room
    base = PlannerOptions(external_acceleration_mps2=(0.0, 0.0, 1.0))
    margin = trackable_planner_options(base, TrackingMargins(), v, ctrl).margins.rotor_floor_margin
    assert margin == pytest.approx(0.5 * room)
