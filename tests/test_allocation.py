import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.model.allocation import (
    allocate,
    allocation_matrix,
    rotor_thrusts_from_wrench,
    rotor_thrusts_vjp,
    torque_bounds_nm,
    wrench_from_rotor_speeds,
    wrench_from_rotor_thrusts,
)
from morphquad.model.presets import get_preset

MORPHING = get_preset("morphing")


def test_eq2_signs(morphing):
    # rotor 2 on +y -> positive roll torque; rotor 3 on -x -> positive pitch torque
    f = np.array([0.0, 1.0, 0.0, 0.0])
    thrust, tau = wrench_from_rotor_thrusts(morphing, f, 0.2)
    assert thrust == 1.0 and tau == pytest.approx([0.2, 0.0, -0.016])
    f = np.array([0.0, 0.0, 1.0, 0.0])
    assert wrench_from_rotor_thrusts(morphing, f, 0.2)[1] == pytest.approx([0.0, 0.2, 0.016])
    a = allocation_matrix(morphing, 0.15)
    w2 = np.array([1.0, 2.0, 3.0, 4.0]) * 1e5
    t, tau = wrench_from_rotor_speeds(morphing, np.sqrt(w2), 0.15)
    assert np.r_[t, tau] == pytest.approx(a @ (morphing.thrust_coeff_n_per_radps2 * w2))


@settings(max_examples=60, deadline=None)
@given(st.floats(0.11, 0.20), st.lists(st.floats(0.5, 4.0), min_size=4, max_size=4))
def test_round_trip(ell, f):
    f = np.array(f)
    thrust, tau = wrench_from_rotor_thrusts(MORPHING, f, ell)
    assert rotor_thrusts_from_wrench(MORPHING, thrust, tau, ell) == pytest.approx(f, rel=1e-10)


def test_hover_allocation_exact(morphing):
    res = allocate(morphing, morphing.weight_n, np.zeros(3), 0.15)
    assert res.rotor_speed_radps == pytest.approx([morphing.hover_rotor_speed_radps] * 4)
    assert not res.saturated


def test_saturation_priority(morphing):
    ell = 0.11
    # huge roll + yaw request at hover thrust: thrust kept exactly, roll scaled, yaw dropped first
    res = allocate(morphing, morphing.weight_n, np.array([0.5, 0.0, 0.2]), ell)
    assert res.saturated
    assert res.thrust_n == pytest.approx(morphing.weight_n)
    assert res.roll_pitch_scale < 1.0 and res.yaw_scale == pytest.approx(0.0)
    assert res.torque_nm[0] == pytest.approx(0.5 * res.roll_pitch_scale)
    w = res.rotor_speed_radps
    assert np.all(w >= morphing.rotor_speed_min_radps - 1e-9) and np.all(w <= morphing.rotor_speed_max_radps + 1e-9)
    # feasible roll, infeasible yaw: roll exact, yaw scaled
    res = allocate(morphing, morphing.weight_n, np.array([0.05, 0.0, 0.2]), ell)
    assert res.roll_pitch_scale == 1.0 and 0.0 < res.yaw_scale < 1.0
    assert res.torque_nm[0] == pytest.approx(0.05)
    # thrust beyond the rotors' total: clipped to 4 f_max, no torque left
    res = allocate(morphing, 3 * morphing.weight_n, np.array([0.01, 0.0, 0.0]), ell)
    assert res.thrust_n == pytest.approx(4 * morphing.rotor_thrust_max_n)
    assert res.roll_pitch_scale == pytest.approx(0.0)


def test_allocation_vectorised_and_bounded(morphing, rng):
    n = 500
    thrust = rng.uniform(0.0, 25.0, n)
    tau = rng.normal(0, 0.1, (n, 3))
    ell = rng.uniform(0.11, 0.2, n)
    res = allocate(morphing, thrust, tau, ell)
    assert res.rotor_speed_radps.shape == (n, 4)
    assert np.all(res.rotor_speed_radps >= morphing.rotor_speed_min_radps - 1e-9)
    assert np.all(res.rotor_speed_radps <= morphing.rotor_speed_max_radps + 1e-9)
    exact = ~res.saturated
    assert exact.any() and res.saturated.any()
    np.testing.assert_allclose(res.thrust_n[exact], thrust[exact], rtol=1e-9)
    np.testing.assert_allclose(res.torque_nm[exact], tau[exact], atol=1e-12)


def test_torque_bounds_shrink_with_arm(morphing):
    b_short = torque_bounds_nm(morphing, morphing.weight_n, 0.11)
    b_long = torque_bounds_nm(morphing, morphing.weight_n, 0.20)
    assert b_short[0] < b_long[0] and b_short[0] / b_long[0] == pytest.approx(0.11 / 0.20)
    # the bound is exactly achievable
    res = allocate(morphing, morphing.weight_n, np.array([b_short[0], 0, 0]), 0.11)
    thrust, torque = wrench_from_rotor_speeds(morphing, res.rotor_speed_radps, 0.11)
    np.testing.assert_allclose(torque, [b_short[0], 0, 0], rtol=1e-6, atol=1e-9)  # delivered in full
    assert float(thrust) == pytest.approx(morphing.weight_n, rel=1e-6)
    res = allocate(morphing, morphing.weight_n, np.array([1.01 * b_short[0], 0, 0]), 0.11)
    assert res.saturated


def test_rotor_thrusts_vjp_fd(morphing, rng):
    n = 7
    thrust, tau, ell = rng.uniform(5, 15, n), rng.normal(0, 0.1, (n, 3)), rng.uniform(0.11, 0.2, n)
    gf = rng.normal(size=(n, 4))
    gt, gtau, gl = rotor_thrusts_vjp(morphing, gf, tau, ell)
    h = 1e-6

    def val(t_, tau_, l_):
        return np.sum(gf * rotor_thrusts_from_wrench(morphing, t_, tau_, l_), axis=1)

    np.testing.assert_allclose((val(thrust + h, tau, ell) - val(thrust - h, tau, ell)) / (2 * h), gt, rtol=1e-6)
    np.testing.assert_allclose((val(thrust, tau, ell + h) - val(thrust, tau, ell - h)) / (2 * h), gl, rtol=1e-5)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        np.testing.assert_allclose(
            (val(thrust, tau + e, ell) - val(thrust, tau - e, ell)) / (2 * h), gtau[:, k], rtol=1e-6
        )


def test_torque_priority_keeps_roll_pitch_at_the_rotor_floor(morphing):
    """Asked for less thrust than the rotors' floor with a roll torque: thrust priority clips the
    collective to the floor and leaves no differential (no torque); torque priority raises the
    collective just enough to keep the roll torque."""
    v = morphing
    floor = 4 * v.rotor_thrust_min_n
    tau = np.array([0.05, 0.0, 0.0])
    thr = allocate(v, 0.9 * floor, tau, 0.15, priority="thrust")
    tq = allocate(v, 0.9 * floor, tau, 0.15, priority="torque")
    assert thr.torque_nm[0] == pytest.approx(0.0, abs=1e-12)
    assert tq.torque_nm[0] == pytest.approx(0.05, rel=1e-9)
    assert tq.thrust_n > floor  # the collective moved up, off the floor
    assert np.all(tq.rotor_speed_radps >= v.rotor_speed_min_radps - 1e-9)
    # a torque no collective can carry is scaled, direction kept, and the rest is thrust
    big = allocate(v, v.weight_n, np.array([1.0, 0.5, 0.0]), 0.11, priority="torque")
    assert big.roll_pitch_scale < 1 and big.torque_nm[0] / big.torque_nm[1] == pytest.approx(2.0)
    with pytest.raises(Exception, match="priority"):
        allocate(v, v.weight_n, tau, 0.15, priority="yaw")
