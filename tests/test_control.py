import numpy as np
import pytest

from morphquad.control import AugmentedMpc, ControllerOptions, MpcSpec
from morphquad.control.loops import InnerLoop
from morphquad.control.models import double_integrator, outer_paper_model
from morphquad.control.mpc import augment
from morphquad.model import get_preset
from morphquad.scenarios import load_scenario
from morphquad.flight import FlightOptions, fly_plan, plan_for_tracking


def _spec(ny=8, nu=3, bound=1e3, dbound=1e3, rate=1e-2):
    a0, b0, c0 = double_integrator(np.array([1.0, 2.0, 0.5]), 0.05)
    return MpcSpec(a0=a0, b0=b0, c0=c0, ny=ny, nu=nu, output_weight=np.ones(3), rate_weight=np.full(3, rate),
                   u_min=np.full(3, -bound), u_max=np.full(3, bound), du_min=np.full(3, -dbound),
                   du_max=np.full(3, dbound))


def test_augmented_model_structure():
    a0, b0, c0 = outer_paper_model(0.85, 0.02)
    a, b, c = augment(a0, b0, c0)
    np.testing.assert_allclose(a[:6, :6], a0)
    np.testing.assert_allclose(a[6:, :6], c0 @ a0)
    np.testing.assert_allclose(a[6:, 6:], np.eye(3))
    np.testing.assert_allclose(b, np.vstack([b0, c0 @ b0]))
    np.testing.assert_allclose(c, np.hstack([np.zeros((3, 6)), np.eye(3)]))


def test_prediction_matrices_equal_brute_force_rollout(rng):
    mpc = AugmentedMpc(_spec(ny=7, nu=3))
    xa = rng.normal(size=mpc.A.shape[0])
    du = rng.normal(size=(3, 3))
    ys, x = [], xa.copy()
    for i in range(7):
        x = mpc.A @ x + mpc.B @ (du[i] if i < 3 else np.zeros(3))  # moves beyond Nu are zero
        ys.append(mpc.C @ x)
    np.testing.assert_allclose(mpc.P @ xa + mpc.H @ du.ravel(), np.concatenate(ys), atol=1e-12)


def test_unconstrained_optimum_is_closed_form(rng):
    mpc = AugmentedMpc(_spec())
    x = rng.normal(size=6)
    ref = rng.normal(size=3)
    mpc.reset(rng.normal(size=6), rng.normal(size=3))
    m, f = mpc.qp_terms(x, ref)
    z = -np.linalg.solve(m, f)
    u_prev = mpc.u_prev.copy()
    st = mpc.step(x, ref)
    assert not st.fallback
    np.testing.assert_allclose(st.du, z[:3], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(st.u, u_prev + z[:3], rtol=1e-6, atol=1e-9)


def test_constraints_hold_when_saturating():
    spec = _spec(bound=0.5, dbound=0.1, rate=1e-6)
    mpc = AugmentedMpc(spec)
    a0, b0 = spec.a0, spec.b0
    x = np.zeros(6)
    mpc.reset(x, np.zeros(3))
    us, dus = [], []
    for _ in range(60):
        st = mpc.step(x, np.array([10.0, -10.0, 10.0]))  # far away: saturates
        us.append(st.u), dus.append(st.du)
        x = a0 @ x + b0 @ st.u
    us, dus = np.array(us), np.array(dus)
    assert np.abs(us).max() <= 0.5 + 1e-9 and np.isclose(np.abs(us).max(), 0.5)
    assert np.abs(dus).max() <= 0.1 + 1e-9 and np.isclose(np.abs(dus).max(), 0.1)


def test_offset_free_step_tracking_under_constant_disturbance():
    spec = _spec(ny=20, nu=3, rate=1e-3)
    mpc = AugmentedMpc(spec)
    a0, b0 = spec.a0, spec.b0
    dist = np.array([0.0, 0.0, 0.0, 0.3, -0.2, 0.5]) * 0.05  # constant unknown acceleration
    x = np.zeros(6)
    mpc.reset(x, np.zeros(3))
    target = np.array([1.0, -0.5, 0.25])
    for _ in range(400):
        st = mpc.step(x, target)
        x = a0 @ x + b0 @ st.u + dist
    np.testing.assert_allclose(x[:3], target, atol=1e-6)  # no steady-state offset


def test_qp_fallback_flags_and_stays_within_bounds():
    spec = _spec(bound=1.0, dbound=0.01)
    mpc = AugmentedMpc(spec)
    mpc.reset(np.zeros(6), np.full(3, 5.0))  # previous input far outside the bounds: QP infeasible
    st = mpc.step(np.zeros(6), np.zeros(3))
    assert st.fallback and st.qp_status < 0
    assert np.all(np.abs(st.u) <= 1.0 + 1e-12)


def test_inner_torque_bounds_shrink_with_arm_length():
    v = get_preset("morphing")
    inner = InnerLoop(v, dt_s=0.004, ny=10, nu=3, attitude_weight=np.ones(3), rate_weights=np.ones(3),
                      change_fraction=0.6)
    inner.reset(np.zeros(3), np.zeros(3), np.zeros(3), 0.2)
    bounds = []
    for ell in (0.20, 0.15, 0.11):
        inner.step(np.zeros(3), np.zeros(3), np.zeros(3), ell, v.weight_n, np.array([0.3, 0.0, 0.0]))
        bounds.append(inner.torque_bound.copy())
    assert bounds[0][0] > bounds[1][0] > bounds[2][0]
    assert bounds[2][0] / bounds[0][0] == pytest.approx(0.11 / 0.20)
    # and the model gain follows J(l): shorter arms, smaller inertia, larger gain
    assert inner.mpc._gain[0] == pytest.approx(1.0 / v.inertia_diag_kgm2(0.11)[0])


@pytest.fixture(scope="module")
def fig2_plan():
    v = get_preset("morphing")
    return plan_for_tracking(load_scenario("paper-fig2-a"), v)


def test_closed_loop_plan_and_fly_improved(fig2_plan):
    res = fly_plan(fig2_plan, FlightOptions(seed=3))
    m = res.metrics
    assert fig2_plan.feasible
    assert m.position_rmse_m < 0.05 and m.position_max_error_m < 0.1
    assert m.arm_length_rmse_m < 5e-3
    assert m.qp_fallbacks == 0
    v = fig2_plan.vehicle
    assert v.rotor_speed_min_radps - 1e-6 <= m.min_rotor_speed_radps
    assert m.max_rotor_speed_radps <= v.rotor_speed_max_radps + 1e-6
    assert m.max_servo_rate_radps <= v.arm.servo_rate_max_radps + 1e-9
    assert m.all_gates_passed


def test_closed_loop_paper_controller_flies(fig2_plan):
    res = fly_plan(fig2_plan, FlightOptions(controller=ControllerOptions(kind="paper"), seed=3))
    assert res.metrics.position_rmse_m < 0.5  # the paper's formulation lags but holds on a short hop
    assert res.metrics.qp_fallbacks == 0


def test_controller_options_validation():
    with pytest.raises(ValueError, match="kind"):
        ControllerOptions(kind="pid")
    with pytest.raises(TypeError):
        ControllerOptions(gain=3)
