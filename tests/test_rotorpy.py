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


def _dash_plan(vehicle, length_m=12.0, duration_s=3.0):
    """A rest-to-rest dash along x (septic polynomial, peak 8.75 m/s) as a plan."""
    from morphquad.flight.procedure import hover_plan
    from morphquad.planning.polynomial import PolyTrajectory
    from morphquad.scenarios import load_scenario

    base = hover_plan(load_scenario("paper-fig2-a"), vehicle, duration_s)
    c = base.trajectory.coefficients.copy()
    for k, a in ((4, 35.0), (5, -84.0), (6, 70.0), (7, -20.0)):
        c[0, k, 0] = length_m * a / duration_s**k
    return dataclasses.replace(base, trajectory=PolyTrajectory(c, np.array([duration_s])))


def test_estimator_tracks_rotorpys_aerodynamic_wrench():
    """Flown in RotorPy's aerodynamics without an identification flight, the estimator's
    acceleration disturbance follows RotorPy's aerodynamic force, and its torque disturbance its
    aerodynamic moment: what the controller rejects is what the air does (the aero cells of
    ``benchmarks/robustness.py`` fail on authority, rotors at their floor, not on estimation)."""
    from morphquad.flight import FlightOptions, fly_plan
    from morphquad.model import get_preset
    from morphquad.sim.rotorpy_plant import RotorPySimulator

    v = get_preset("morphing")
    res = fly_plan(_dash_plan(v), FlightOptions(plant="rotorpy-aero", sensors="ideal", seed=0))
    assert res.passed
    force, moment = RotorPySimulator(v, aero=True).aero_wrench(res.log)
    est, t = res.estimates, res.log.time_s
    late = t >= 0.3  # the observers' start-up
    est_f = np.column_stack([np.interp(t, est.time_s, est.accel_disturbance_mps2[:, i]) for i in range(3)])
    est_m = np.column_stack([np.interp(t, est.time_s, est.torque_disturbance_nm[:, i]) for i in range(3)])
    f_rms = float(np.sqrt(np.mean(force[late] ** 2)))
    f_err = float(np.sqrt(np.mean((est_f * v.mass_kg - force)[late] ** 2)))
    m_rms = float(np.sqrt(np.mean(moment[late] ** 2)))
    m_err = float(np.sqrt(np.mean((est_m - moment)[late] ** 2)))
    assert f_rms > 0.5  # the air is there, N (measured 0.82 N)
    assert f_err < 0.15 * f_rms  # measured 0.079 N
    assert m_err < 0.5 * max(m_rms, 1e-3)  # measured 1.2 of 5.7 mN m
