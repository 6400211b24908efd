"""RotorPy as an independent plant (optional extra; skipped with a reason when absent)."""

import dataclasses

import numpy as np
import pytest

from morphquad.sim.rotorpy_plant import rotorpy_available

pytestmark = pytest.mark.skipif(
    not rotorpy_available(), reason="optional extra 'rotorpy' not installed (pip install 'morphquad[rotorpy]')"
)


def test_hover_holds_in_rotorpy(morphing):
    from morphquad.sim import ActuatorCommand, PlantState
    from morphquad.sim.rotorpy_plant import RotorPySimulator

    s = PlantState.hover(morphing, position_m=(0.0, 0.0, 1.0))
    w = morphing.hover_rotor_speed_radps

    def hold(t, state):
        return ActuatorCommand(np.full(4, w), s.servo_angle_rad)

    log = RotorPySimulator(morphing).run(hold, 0.5, s)
    np.testing.assert_allclose(log.position_m[-1], [0, 0, 1], atol=1e-6)


def test_feed_forward_agrees_with_our_simulator(morphing):
    """Both models fly the same open-loop morphing figure-eight within 2 cm over 1 s."""
    from morphquad.flatness import FigureEight, flat_state
    from morphquad.sim import FeedForwardController, Simulator
    from morphquad.sim.rotorpy_plant import RotorPySimulator

    v = dataclasses.replace(morphing, rotor_inertia_kgm2=0.0)  # RotorPy has no rotor gyroscopic term
    fe = FigureEight()
    st = flat_state(v, fe.sample([0.0])).plant_state(0)
    ours = Simulator(v).run(FeedForwardController(v, fe), 1.0, st)
    theirs = RotorPySimulator(v).run(FeedForwardController(v, fe), 1.0, st)
    gap = np.linalg.norm(ours.position_m - theirs.position_m, axis=1).max()
    assert gap < 0.02  # measured: 1.6 mm
    np.testing.assert_allclose(ours.arm_length_m, theirs.arm_length_m, atol=1e-4)


def test_planned_morphing_flight_in_rotorpy():
    from morphquad.flight import FlightOptions, fly_plan, plan_for_tracking
    from morphquad.model import get_preset
    from morphquad.scenarios import load_scenario

    plan = plan_for_tracking(load_scenario("paper-fig2-a"), get_preset("morphing"))
    m = fly_plan(plan, FlightOptions(plant="rotorpy", seed=1)).metrics  # mocap sensors, estimator
    assert m.position_rmse_settled_m < 0.015  # measured 0.8 cm after the first 0.5 s
    assert m.all_gates_passed and m.qp_fallbacks == 0
    assert m.estimation_position_rmse_m < 0.002
