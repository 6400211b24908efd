import dataclasses

import numpy as np
import pytest

from morphquad.flatness import FigureEight, flat_state
from morphquad.model.dynamics import PlantState, state_derivative
from morphquad.sim import (
    ActuatorCommand,
    ConstantDisturbance,
    FeedForwardController,
    SimLog,
    Simulator,
    UniformDisturbance,
)


class Hold:
    def __init__(self, w, alpha=0.0):
        self.w, self.alpha = np.full(4, w), alpha

    def __call__(self, t, state):
        return ActuatorCommand(self.w, self.alpha)


def test_hover_derivative_is_zero(morphing):
    s = PlantState.hover(morphing, arm_length_m=0.15)
    dx = state_derivative(morphing, s, np.full(4, morphing.hover_rotor_speed_radps))
    np.testing.assert_allclose(dx, 0.0, atol=1e-12)


def test_hover_holds_in_simulation(morphing):
    s = PlantState.hover(morphing, position_m=(1, 2, 3))
    log = Simulator(morphing).run(Hold(morphing.hover_rotor_speed_radps, s.servo_angle_rad), 2.0, s)
    assert log.num_samples == 2001
    np.testing.assert_allclose(log.position_m[-1], [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(log.arm_length_m, 0.20, atol=1e-9)


def test_free_fall_and_constant_disturbance(morphing):
    s = PlantState.hover(morphing)
    # rotors at the floor: 0.86 m g
    lo = morphing.rotor_speed_min_radps
    log = Simulator(morphing).run(Hold(0.0, s.servo_angle_rad), 1.0, s)
    assert np.all(log.rotor_speed_cmd_radps == lo)  # commands clipped to the range
    # it sinks with the net acceleration of the floor thrust: z = -(g - 4 k_T w_min^2 / m) t^2 / 2, less
    # what the 20 ms motor lag adds on the way down from hover (tau * dw * t to first order)
    k, m, tau = morphing.thrust_coeff_n_per_radps2, morphing.mass_kg, morphing.motor_time_constant_s
    a_net = 9.81 - 4 * k * lo**2 / m
    w_h = morphing.hover_rotor_speed_radps
    lag = 4 * k * (w_h**2 - lo**2) / m * tau * (1.0 - tau)  # extra thrust impulse while the rotors slow down
    assert log.position_m[-1, 2] - s.position_m[2] == pytest.approx(-0.5 * a_net + lag, rel=0.03)
    assert np.abs(log.position_m[-1, :2] - s.position_m[:2]).max() < 1e-9
    log = Simulator(morphing).run(
        Hold(morphing.hover_rotor_speed_radps, s.servo_angle_rad),
        1.0,
        s,
        disturbance=ConstantDisturbance(acceleration_mps2=(0.2, 0, 0)),
    )
    assert log.position_m[-1, 0] == pytest.approx(0.1, rel=1e-6)  # x = a t^2 / 2


def test_servo_rate_and_range_limits(morphing):
    s = PlantState.hover(morphing)
    log = Simulator(morphing).run(Hold(morphing.hover_rotor_speed_radps, 10.0), 1.0, s)
    rate = np.diff(log.servo_angle_rad) / 0.001
    assert rate.max() <= 6.0 + 1e-9
    assert log.servo_angle_rad.max() == pytest.approx(np.pi)
    # the arm contracts toward the static length at alpha = pi (0.11 m)
    assert log.arm_length_m[-1] == pytest.approx(0.11, abs=2e-3)


def test_inertia_and_jdot_term(morphing):
    """With J(l) changing and a body rate, angular momentum about z is conserved (no torques)."""
    v = dataclasses.replace(morphing, rotor_inertia_kgm2=0.0, motor_time_constant_s=0.0)
    s = dataclasses.replace(PlantState.hover(v), body_rate_radps=np.array([0.0, 0.0, 2.0]))
    # yaw-free rotor speeds, arm contracting (servo to pi)
    log = Simulator(v).run(Hold(v.hover_rotor_speed_radps, np.pi), 1.0, s)
    jz = v.inertia_diag_kgm2(log.arm_length_m)[:, 2]
    h = jz * log.body_rate_radps[:, 2]
    assert log.body_rate_radps[-1, 2] > 2.5  # spins up as the arms fold in
    np.testing.assert_allclose(h, h[0], rtol=1e-6)


def test_uniform_disturbance_is_seeded(morphing):
    s = PlantState.hover(morphing)
    hold = Hold(morphing.hover_rotor_speed_radps, s.servo_angle_rad)
    a = Simulator(morphing).run(hold, 0.2, s, UniformDisturbance(), np.random.default_rng(3))
    b = Simulator(morphing).run(hold, 0.2, s, UniformDisturbance(), np.random.default_rng(3))
    np.testing.assert_array_equal(a.position_m, b.position_m)
    assert 0.0 <= a.disturbance_mps2.min() and a.disturbance_mps2.max() <= 0.01
    assert a.disturbance_mps2.mean() == pytest.approx(0.005, abs=0.001)


def test_open_loop_feed_forward_figure_eight(morphing):
    """Flatness map, allocation, J(l) and simulator agree: open-loop replay stays on the path."""
    fe = FigureEight()  # 2 s loop, 3.8 m/s peak, arm 0.20 -> 0.12 -> 0.20 m
    samples = fe.sample(np.linspace(0, 2, 401))
    assert np.linalg.norm(samples.velocity_mps, axis=1).max() >= 3.0
    assert samples.arm_length_m.min() == pytest.approx(0.12) and samples.arm_length_m.max() == pytest.approx(0.20)
    st = flat_state(morphing, samples)
    assert st.rotor_speed_radps.min() >= morphing.rotor_speed_min_radps
    assert st.rotor_speed_radps.max() <= morphing.rotor_speed_max_radps
    log = Simulator(morphing).run(FeedForwardController(morphing, fe), 1.0, st.plant_state(0))
    ref = fe.sample(log.time_s)
    err = np.linalg.norm(log.position_m - ref.position_m, axis=1)
    assert err.max() < 0.02  # a few centimetres over the first second (measured: ~3e-5 m)
    assert np.abs(log.arm_length_m - ref.arm_length_m).max() < 1e-4
    # without the gyroscopic compensation the same replay drifts: the term is really simulated
    log_raw = Simulator(morphing).run(FeedForwardController(morphing, fe, gyro_passes=0), 1.0, st.plant_state(0))
    assert np.linalg.norm(log_raw.position_m - ref.position_m, axis=1).max() > 10 * err.max()


def test_log_round_trip(tmp_path, morphing):
    s = PlantState.hover(morphing)
    log = Simulator(morphing).run(Hold(morphing.hover_rotor_speed_radps, s.servo_angle_rad), 0.05, s)
    path = log.save_npz(tmp_path / "sub" / "log.npz")
    back = SimLog.load_npz(path)
    np.testing.assert_array_equal(back.position_m, log.position_m)
    assert back.vehicle_name == "morphing"
    assert back.euler_zyx_rad.shape == (51, 3)
    assert not list(path.parent.glob("*.tmp"))


def test_the_servo_saturates_where_the_arm_range_ends(morphing):
    """A plant whose arm ends at 0.16 m, its servo commanded to the 0.20 m end: the servo stops
    at the angle that holds 0.16 m (servo saturation), the arm never passes it, and the log says
    how long it was held there.  The full-range preset is not narrowed."""
    from morphquad.sim.simulator import arm_saturation_s

    assert morphing.servo_range_rad == (morphing.arm.servo_angle_min_rad, morphing.arm.servo_angle_max_rad)
    short = dataclasses.replace(morphing, name="short", arm_length_max_m=0.16, arm_length_min_m=0.12)
    lo, hi = short.servo_range_rad
    dyn = short.arm.dynamics
    assert dyn.static_arm_length_m(lo) == pytest.approx(0.16) and dyn.static_arm_length_m(hi) == pytest.approx(0.12)
    s = PlantState.hover(short, arm_length_m=0.14)
    for servo, end in ((0.0, 0.16), (np.pi, 0.12)):
        log = Simulator(short).run(Hold(short.hover_rotor_speed_radps, servo), 1.5, s)
        assert log.arm_length_m.min() >= 0.12 - 1e-4 and log.arm_length_m.max() <= 0.16 + 1e-4
        assert log.arm_length_m[-1] == pytest.approx(end, abs=1e-4)
        assert 1.0 < arm_saturation_s(log, short) < 1.5
    log = Simulator(morphing).run(Hold(morphing.hover_rotor_speed_radps, 0.0), 0.5, PlantState.hover(morphing))
    assert arm_saturation_s(log, morphing) == 0.0  # its own servo end, not an arm-range one
