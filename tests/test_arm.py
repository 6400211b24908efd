import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.errors import InputFileError
from morphquad.model.arm import ArmDynamics
from morphquad.model.identification import identify_arm_dynamics, identify_arm_dynamics_csv
from morphquad.model.presets import get_preset

GEOM = get_preset("morphing").arm.geometry


def test_geometry_end_points_and_monotone():
    assert GEOM.arm_length_m(0.0) == pytest.approx(0.20)
    assert GEOM.arm_length_m(math.pi) == pytest.approx(0.11)
    a = np.linspace(0, math.pi, 500)
    assert np.all(np.diff(GEOM.arm_length_m(a)) < 0)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, math.pi))
def test_geometry_round_trip_and_gradient(alpha):
    ell = GEOM.arm_length_m(alpha)
    assert GEOM.servo_angle_rad(ell) == pytest.approx(alpha, abs=1e-6)
    if 1e-3 < alpha < math.pi - 1e-3:
        h = 1e-7
        fd = (GEOM.arm_length_m(alpha + h) - GEOM.arm_length_m(alpha - h)) / (2 * h)
        assert GEOM.arm_length_gradient(alpha) == pytest.approx(fd, rel=1e-5)


def test_geometry_inverse_out_of_range():
    with pytest.raises(ValueError, match="reachable range"):
        GEOM.servo_angle_rad(0.25)


def test_servo_for_motion_inverts_eq4():
    dyn = get_preset("morphing").arm.dynamics
    ell, rate, acc = 0.15, -0.05, 0.3
    alpha = dyn.servo_angle_for(ell, rate, acc)
    assert dyn.acceleration(ell, rate, alpha) == pytest.approx(acc)


def _servo_track(t, targets, period, rate_limit):
    """Servo angles following piecewise-constant arm-length targets through the geometry."""
    want = GEOM.servo_angle_rad(np.asarray(targets))[(t // period).astype(int) % len(targets)]
    alpha = np.empty_like(t)
    alpha[0] = want[0]
    dt = t[1] - t[0]
    for k in range(1, t.size):
        alpha[k] = alpha[k - 1] + np.clip(want[k] - alpha[k - 1], -rate_limit * dt, rate_limit * dt)
    return alpha


def _simulate_eq4(dyn, t, alpha, ell0):
    dt = t[1] - t[0]
    ell, rate = np.empty_like(t), 0.0
    ell[0] = ell0
    sub = 10
    for k in range(t.size - 1):
        x, v = ell[k], rate
        for j in range(sub):
            a_in = alpha[k] + (alpha[k + 1] - alpha[k]) * (j + 0.5) / sub
            acc = dyn.acceleration(x, v, a_in)
            x, v = x + v * dt / sub + 0.5 * acc * (dt / sub) ** 2, v + acc * dt / sub
        ell[k + 1], rate = x, v
    return ell


@pytest.fixture(scope="module")
def synthetic():
    dyn = get_preset("morphing").arm.dynamics
    rng = np.random.default_rng(7)
    t = np.arange(0, 6.0, 0.002)
    alpha = _servo_track(t, [0.20, 0.12, 0.17, 0.11, 0.19, 0.14], 1.0, 6.0)
    ell0 = float(dyn.static_arm_length_m(alpha[0]))
    clean = _simulate_eq4(dyn, t, alpha, ell0)
    return dyn, t, alpha, clean, clean + rng.normal(0, 2e-4, t.size)


def test_identification_recovers_known_parameters(synthetic):
    dyn, t, alpha, clean, noisy = synthetic
    fit = identify_arm_dynamics(t, alpha, noisy)
    got = fit.dynamics
    assert got.a_per_s == pytest.approx(dyn.a_per_s, rel=0.05)
    assert got.b_per_s2 == pytest.approx(dyn.b_per_s2, rel=0.03)
    assert got.c_m_per_rad_s2 == pytest.approx(dyn.c_m_per_rad_s2, rel=0.03)
    assert got.d_m_per_s2 == pytest.approx(dyn.d_m_per_s2, rel=0.03)
    assert fit.r_squared > 0.999
    assert fit.residual_rms_m < 3e-4  # about the noise level
    assert fit.num_samples == t.size


def test_identification_worse_when_not_second_order(synthetic):
    _, t, alpha, _, noisy = synthetic
    good = identify_arm_dynamics(t, alpha, noisy)
    rng = np.random.default_rng(8)
    # static nonlinear geometry followed by a pure 60 ms delay: not a 2nd-order linear system
    delayed = np.interp(t - 0.06, t, GEOM.arm_length_m(alpha))
    bad = identify_arm_dynamics(t, alpha, delayed + rng.normal(0, 2e-4, t.size))
    assert bad.r_squared < good.r_squared - 0.002
    assert bad.residual_rms_m > 3 * good.residual_rms_m


def test_identification_from_csv(tmp_path, synthetic):
    _, t, alpha, _, noisy = synthetic
    f = tmp_path / "arm.csv"
    lines = ["t,servo_angle,arm_length"] + [f"{a},{b},{c}" for a, b, c in zip(t, alpha, noisy)]
    f.write_text("\n".join(lines))
    fit = identify_arm_dynamics_csv(f)
    assert fit.r_squared > 0.999
    f.write_text("time,angle\n0,1\n")
    with pytest.raises(InputFileError, match="header"):
        identify_arm_dynamics_csv(f)
    f.write_text("t,servo_angle,arm_length\n0,1,x\n")
    with pytest.raises(InputFileError, match="line 2"):
        identify_arm_dynamics_csv(f)


def test_identification_rejects_bad_arrays():
    t = np.linspace(0, 1, 100)
    with pytest.raises(ValueError, match="equal length"):
        identify_arm_dynamics(t, t[:-1], t)
    with pytest.raises(ValueError, match="NaN"):
        identify_arm_dynamics(t, np.full(100, np.nan), t)
    with pytest.raises(ValueError, match="increasing"):
        identify_arm_dynamics(t[::-1], t, t)


def test_from_second_order_round_trip():
    dyn = ArmDynamics.from_second_order(
        natural_frequency_radps=10, damping_ratio=0.7, arm_length_at_min_servo_m=0.2, arm_length_at_max_servo_m=0.1
    )
    assert dyn.natural_frequency_radps == pytest.approx(10)
    assert dyn.damping_ratio == pytest.approx(0.7)
    assert dyn.static_arm_length_m(math.pi) == pytest.approx(0.1)


def _jittered_log(n, jitter=0.1, dt=0.002, noise=2e-4, seed=0):
    """An arm log sampled at irregular times (+-jitter), simulated independently of the identifier
    (RK45 with tight tolerances on a smooth servo track)."""
    from scipy.integrate import solve_ivp

    dyn = get_preset("morphing").arm.dynamics
    rng = np.random.default_rng(seed)
    t = np.cumsum(dt * (1 + rng.uniform(-jitter, jitter, n)))
    t -= t[0]
    want = GEOM.servo_angle_rad(np.array([0.20, 0.12, 0.17, 0.11, 0.19, 0.14]))

    def servo(x):
        k = np.floor(np.asarray(x) / 0.8).astype(int)
        f = np.clip((np.asarray(x) - 0.8 * k) / 0.25, 0, 1)
        return want[(k - 1) % 6] + (want[k % 6] - want[(k - 1) % 6]) * f * f * (3 - 2 * f)

    sol = solve_ivp(
        lambda x, s: [s[1], float(dyn.acceleration(s[0], s[1], servo(x)))],
        (0, t[-1]),
        [float(dyn.static_arm_length_m(servo(0.0))), 0.0],
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
        max_step=dt,
    )
    return dyn, t, servo(t), sol.y[0] + rng.normal(0, noise, n)


@pytest.mark.parametrize("jitter", [0.0, 0.1, 0.3])
def test_identification_on_irregular_sampling_recovers_eq4(jitter):
    dyn, t, alpha, ell = _jittered_log(4000, jitter=jitter)
    fit = identify_arm_dynamics(t, alpha, ell)
    got = fit.dynamics
    for name in ("a_per_s", "b_per_s2", "c_m_per_rad_s2", "d_m_per_s2"):
        assert getattr(got, name) == pytest.approx(getattr(dyn, name), rel=0.02), name
    assert fit.r_squared > 0.999 and fit.residual_rms_m < 2.5e-4


@settings(max_examples=60, deadline=None)
@given(a=st.floats(-200, -0.1), b=st.floats(-5e4, -0.1), h=st.floats(1e-5, 2.0))
def test_exact_step_matches_the_matrix_exponential(a, b, h):
    from scipy.linalg import expm

    from morphquad.model.identification import _step

    m = np.zeros((4, 4))
    m[0, 1], m[1, 0], m[1, 1], m[1, 2], m[2, 3] = 1.0, b, a, 1.0, 1.0
    e = expm(m * h)
    want = np.array([e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2], e[0, 3], e[1, 3]])
    got = np.array(_step(a, b, h))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(want).max()))
