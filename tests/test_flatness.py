import dataclasses

import numpy as np
import pytest

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import FlatnessSingularityError
from morphquad.flatness import FigureEight, FlatnessOptions, FlatOutputs, FlatStateGrad, flat_state, flat_state_vjp
from morphquad.model.allocation import wrench_from_rotor_thrusts
from morphquad.model.rotation import quat_to_rotmat

INPUTS = [
    "velocity_mps",
    "acceleration_mps2",
    "jerk_mps3",
    "snap_mps4",
    "yaw_rad",
    "yaw_rate_radps",
    "yaw_acc_radps2",
    "arm_length_m",
    "arm_rate_mps",
    "arm_acc_mps2",
    "arm_jerk_mps3",
]
OUTPUTS = [
    "thrust_n",
    "body_rate_radps",
    "body_acc_radps2",
    "torque_nm",
    "rotor_thrust_n",
    "cos_tilt",
    "servo_angle_rad",
    "servo_rate_radps",
]


def _random_flat(rng, n):
    return FlatOutputs.from_position(
        np.arange(n) * 0.1,
        rng.normal(size=(n, 3)),
        rng.normal(0, 2, (n, 3)),
        rng.normal(0, 4, (n, 3)),
        rng.normal(0, 10, (n, 3)),
        rng.normal(0, 40, (n, 3)),
        arm_length_m=rng.uniform(0.11, 0.2, n),
        arm_rate_mps=rng.normal(0, 0.1, n),
        arm_acc_mps2=rng.normal(0, 0.5, n),
        arm_jerk_mps3=rng.normal(0, 2, n),
        yaw_rad=rng.uniform(-3, 3, n),
        yaw_rate_radps=rng.normal(0, 1, n),
        yaw_acc_radps2=rng.normal(0, 2, n),
    )


def test_hover_is_equilibrium(morphing):
    flat = FlatOutputs.from_position([0.0], [[0, 0, 1]], 0, 0, 0, 0, arm_length_m=0.15)
    st = flat_state(morphing, flat)
    assert st.thrust_n == pytest.approx([morphing.weight_n])
    assert st.rotor_speed_radps == pytest.approx(np.full((1, 4), morphing.hover_rotor_speed_radps))
    assert np.abs(st.body_rate_radps).max() == 0 and np.abs(st.torque_nm).max() == 0
    np.testing.assert_allclose(st.quaternion_wxyz, [[1, 0, 0, 0]])
    assert st.servo_angle_rad == pytest.approx(morphing.arm.dynamics.servo_angle_for(0.15, 0, 0))


def test_attitude_rates_match_finite_differences(morphing):
    fe = FigureEight()
    t = np.linspace(0, 2, 4001)
    st = flat_state(morphing, fe.sample(t))
    r = quat_to_rotmat(st.quaternion_wxyz)
    acc = fe.sample(t).acceleration_mps2 + [0, 0, GRAVITY_MPS2]
    np.testing.assert_allclose(r[:, :, 2], acc / np.linalg.norm(acc, axis=1)[:, None], atol=1e-12)
    dt = t[1] - t[0]
    w_hat = np.einsum("nji,njk->nik", r[1:-1], (r[2:] - r[:-2]) / (2 * dt))
    om_fd = np.stack([w_hat[:, 2, 1], w_hat[:, 0, 2], w_hat[:, 1, 0]], 1)
    np.testing.assert_allclose(om_fd, st.body_rate_radps[1:-1], atol=2e-4 * np.abs(st.body_rate_radps).max())
    omd_fd = (st.body_rate_radps[2:] - st.body_rate_radps[:-2]) / (2 * dt)
    np.testing.assert_allclose(omd_fd, st.body_acc_radps2[1:-1], atol=2e-4 * np.abs(st.body_acc_radps2).max())
    # the inputs reproduce the wrench
    thrust, tau = wrench_from_rotor_thrusts(morphing, st.rotor_thrust_n, fe.sample(t).arm_length_m)
    np.testing.assert_allclose(thrust, st.thrust_n)
    np.testing.assert_allclose(tau, st.torque_nm, atol=1e-12)


def test_yaw_enters_as_expected(morphing, rng):
    flat = _random_flat(rng, 4)
    st = flat_state(morphing, flat)
    st0 = flat_state(morphing, dataclasses.replace(flat, yaw_rad=np.zeros(4)))
    # same thrust direction and magnitude, rates rotated about body z
    np.testing.assert_allclose(
        quat_to_rotmat(st.quaternion_wxyz)[:, :, 2], quat_to_rotmat(st0.quaternion_wxyz)[:, :, 2]
    )
    np.testing.assert_allclose(
        np.linalg.norm(st.body_rate_radps[:, :2], axis=1), np.linalg.norm(st0.body_rate_radps[:, :2], axis=1)
    )


@pytest.mark.parametrize(
    "seed, lift, ext",
    [(1, 0.0, (0, 0, 0)), (2, 0.0, (0, 0, 0)), (3, 0.0, (0, 0, 0)), (4, 0.05, (0.7, -0.4, 1.1)), (5, 0.2, (0, 0, 0))],
)
def test_vjp_matches_central_differences(morphing, seed, lift, ext):
    """Seeded finite-difference check of the hand-written VJP, with drag, translational lift and
    an external acceleration (which shifts the thrust direction but carries no gradient)."""
    rng = np.random.default_rng(seed)
    vehicle = dataclasses.replace(morphing, drag_coeff_per_s=0.3, translational_lift_n_per_mps2=lift)
    opts = FlatnessOptions(external_acceleration_mps2=ext)
    n = 6
    flat = _random_flat(rng, n)
    st = flat_state(vehicle, flat, opts)
    weights = {k: rng.normal(size=np.shape(getattr(st, k))) for k in OUTPUTS}

    def scalar(f):
        s = flat_state(vehicle, f, opts)
        return sum(np.sum(w * getattr(s, k)) for k, w in weights.items())

    grad = flat_state_vjp(vehicle, st, FlatStateGrad(**weights), opts)
    h = 1e-6
    for name in INPUTS:
        base = getattr(flat, name)
        g = getattr(grad, name)
        fd = np.zeros_like(base)
        for idx in np.ndindex(base.shape):
            plus, minus = base.copy(), base.copy()
            plus[idx] += h * max(1.0, abs(base[idx]))
            minus[idx] -= h * max(1.0, abs(base[idx]))
            step = plus[idx] - minus[idx]
            fd[idx] = (
                scalar(dataclasses.replace(flat, **{name: plus})) - scalar(dataclasses.replace(flat, **{name: minus}))
            ) / step
        np.testing.assert_allclose(g, fd, rtol=2e-5, atol=2e-6 * (1 + np.abs(fd).max()), err_msg=name)


def test_singularities_raise_clear_errors(morphing):
    free_fall = FlatOutputs.from_position(
        [0.0, 0.1], np.zeros((2, 3)), 0, [[0, 0, 0], [0, 0, -GRAVITY_MPS2]], 0, 0, arm_length_m=0.15
    )
    with pytest.raises(FlatnessSingularityError, match="free fall") as exc:
        flat_state(morphing, free_fall)
    assert exc.value.sample_index == 1
    inverted = FlatOutputs.from_position(
        [0.0], np.zeros((1, 3)), 0, [[0, 0, -2 * GRAVITY_MPS2]], 0, 0, arm_length_m=0.15
    )
    with pytest.raises(FlatnessSingularityError, match="inverted"):
        flat_state(morphing, inverted)


def test_rigid_vehicle_has_no_servo(cpc):
    flat = FlatOutputs.from_position([0.0], [[0, 0, 1]], 0, 0, 0, 0, arm_length_m=0.15)
    st = flat_state(cpc, flat)
    assert st.servo_angle_rad is None
    assert st.rotor_thrust_n == pytest.approx(np.full((1, 4), cpc.weight_n / 4))


def test_lift_and_external_acceleration_in_hover(morphing):
    """Lift carries part of the weight in forward flight; an updraft lowers the hover thrust."""
    v = dataclasses.replace(morphing, translational_lift_n_per_mps2=0.01)
    fwd = FlatOutputs.from_position([0.0], [[0, 0, 1]], [[5.0, 0, 0]], 0, 0, 0, arm_length_m=0.15)
    st = flat_state(v, fwd)
    assert st.thrust_n[0] == pytest.approx(morphing.weight_n - 0.01 * 25.0)
    up = flat_state(
        morphing,
        FlatOutputs.from_position([0.0], [[0, 0, 1]], 0, 0, 0, 0, arm_length_m=0.15),
        FlatnessOptions(external_acceleration_mps2=(0.0, 0.0, 1.0)),
    )
    assert up.thrust_n[0] == pytest.approx(morphing.mass_kg * (9.81 - 1.0))
