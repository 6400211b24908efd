import dataclasses

import numpy as np
import pytest

from morphquad.control import AugmentedMpc, ControllerOptions, MpcSpec
from morphquad.control.loops import InnerLoop, OuterLoop
from morphquad.control.models import double_integrator, outer_paper_model
from morphquad.control.mpc import augment
from morphquad.control.reference import TrackingReference
from morphquad.errors import OptionsError
from morphquad.flight import FlightOptions, fly_plan, plan_for_tracking
from morphquad.model import get_preset
from morphquad.planning.options import PlannerOptions
from morphquad.scenarios import load_scenario


def _spec(ny=8, nu=3, bound=1e3, dbound=1e3, rate=1e-2):
    a0, b0, c0 = double_integrator(np.array([1.0, 2.0, 0.5]), 0.05)
    return MpcSpec(
        a0=a0,
        b0=b0,
        c0=c0,
        ny=ny,
        nu=nu,
        output_weight=np.ones(3),
        rate_weight=np.full(3, rate),
        u_min=np.full(3, -bound),
        u_max=np.full(3, bound),
        du_min=np.full(3, -dbound),
        du_max=np.full(3, dbound),
    )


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


def test_bounds_moving_past_the_input_keep_the_qp_feasible():
    """The previous input far outside the new bounds (a bound that follows the plan can jump):
    the QP stays solvable (no fallback) and the applied input is within the bounds."""
    spec = _spec(bound=1.0, dbound=0.01)
    mpc = AugmentedMpc(spec)
    mpc.reset(np.zeros(6), np.full(3, 5.0))
    st = mpc.step(np.zeros(6), np.zeros(3))
    assert not st.fallback and st.qp_status >= 1
    assert np.all(np.abs(st.u) <= 1.0 + 1e-12)


def test_qp_failure_falls_back_within_bounds():
    spec = _spec(bound=1.0, dbound=0.5)
    mpc = AugmentedMpc(spec)
    mpc.reset(np.zeros(6), np.zeros(3))
    st = mpc.step(np.zeros(6), np.full(3, np.nan))  # a broken reference: DAQP cannot solve
    assert st.fallback
    assert np.all(np.isfinite(st.u)) and np.all(np.abs(st.u) <= 1.0 + 1e-12)


def test_inner_torque_bounds_shrink_with_arm_length():
    v = get_preset("morphing")
    inner = InnerLoop(
        v, dt_s=0.004, ny=10, nu=3, attitude_weight=np.ones(3), rate_weights=np.ones(3), change_fraction=0.6
    )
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


@pytest.mark.parametrize("name", ["paper-fig2-a", "paper-fig2-b", "paper-fig2-c"])
def test_paper_controller_passes_the_fig2_gates(name):
    """What ``track HOP --controller paper`` flies (the default mocap sensors, the hover, the
    paper's one-shot plan): the paper's formulation (small-angle outer model, constant r(k),
    median filter) passes the single gate of each Fig. 2 hop, and lags (RMSE in the tens of cm)."""
    from morphquad.flight.procedure import track_scenario

    sc = load_scenario(name)
    done = track_scenario(sc, get_preset("morphing"), FlightOptions(controller=ControllerOptions(kind="paper")))
    assert done.plan.trajectory.coefficients.shape[0] == len(sc.waypoints) + 1  # one piece a segment: one-shot
    m = done.flight.metrics
    assert m.all_gates_passed and m.qp_fallbacks == 0
    assert m.position_rmse_m > 0.05  # and it is far from the improved controller's centimetre


def _linear_rollout(preview):
    """The paper's outer MPC flying a plant that *is* its own linear model, on the Fig. 2 (a) plan."""
    v = get_preset("morphing")
    plan = plan_for_tracking(load_scenario("paper-fig2-a"), v, planner_options=PlannerOptions(two_stage=False))
    ref = TrackingReference.from_trajectory(v, plan.trajectory, 0.02)
    ol = OuterLoop(
        v,
        kind="paper",
        dt_s=0.02,
        ny=20,
        nu=3,
        tilt_max_rad=np.pi / 5,
        thrust_max_n=2 * v.weight_n,
        change_fraction=0.6,
        position_weight=1.0,
        velocity_weight=0.0,
        rate_weights=np.array([1e-2, 1e-2, 1e-4]),
        median_window=1,
    )
    x = np.r_[ref.position_m[0], ref.velocity_mps[0]]
    ol.reset(x[:3], x[3:], np.array([ref.attitude_rad[0, 0], ref.attitude_rad[0, 1], ref.thrust_n[0]]))
    a0, b0 = ol.mpc.spec.a0, ol.mpc.spec.b0
    grav = np.r_[0, 0, -0.5 * 9.81 * 0.02**2, 0, 0, -9.81 * 0.02]  # the constant the incremental form removes
    errs = []
    for k in range(ref.time_s.size - 21):
        r = ref.window(ref.position_m, k, 20, 1) if preview else ref.position_m[k]
        cmd = ol.step(x[:3], x[3:], r)
        x = a0 @ x + b0 @ np.array([cmd.roll_rad, cmd.pitch_rad, cmd.thrust_n]) + grav
        errs.append(np.linalg.norm(x[:3] - ref.position_m[k + 1]))
    return np.array(errs)


def test_paper_mpc_tracks_its_own_linear_model():
    """Checked against its own model the implementation is exact: with the planned reference over
    the horizon it tracks the plan to millimetres; with the paper's constant r(k) it lags the moving
    reference (the formulation, not the code, is what falls behind in flight)."""
    e_prev = _linear_rollout(preview=True)
    e_const = _linear_rollout(preview=False)
    assert np.sqrt(np.mean(e_prev[10:] ** 2)) < 5e-3
    assert np.sqrt(np.mean(e_const[10:] ** 2)) > 5 * np.sqrt(np.mean(e_prev[10:] ** 2))


def test_positional_form_predictions_equal_a_rollout(rng):
    spec = dataclasses.replace(_spec(ny=7, nu=3), incremental=False)
    mpc = AugmentedMpc(spec)
    mpc.set_input_gain(np.array([0.5, 2.0, 1.5]))
    x, u_prev = rng.normal(size=6), rng.normal(size=3)
    mpc.reset(x, u_prev)
    du = rng.normal(size=(3, 3))
    b0 = spec.b0 * mpc._gain[None, :]
    ys, xs, u = [], x.copy(), u_prev.copy()
    for i in range(7):
        if i < 3:
            u = u + du[i]
        xs = spec.a0 @ xs + b0 @ u
        ys.append(spec.c0 @ xs)
    np.testing.assert_allclose(mpc.P @ mpc.augmented_state(x) + mpc.H @ du.ravel(), np.concatenate(ys), atol=1e-12)


def test_controller_options_validation():
    with pytest.raises(OptionsError, match="kind"):
        ControllerOptions(kind="pid")
    with pytest.raises(OptionsError, match="allocation_priority"):
        ControllerOptions(allocation_priority="yaw")
    with pytest.raises(TypeError):
        ControllerOptions(gain=3)


def test_refined_plan_flown_on_its_own_attitude():
    """The improved controller tracks the plan's attitude (its heading included) in local
    coordinates: random-3's refined plan with every gate passed, the attitude within hundredths
    of a radian of the plan's and no saturated allocation.  (With yaw-0 ZYX roll/pitch references
    the heading drifted by up to 15 deg with the rotors at the floor and the thrust pointed
    sideways: gate 5 missed by 13.7 mm at 2.2 cm RMSE.)"""
    from morphquad.scenarios.random import scenario_or_random_track

    v = get_preset("morphing")
    plan = plan_for_tracking(scenario_or_random_track("random-3"), v)
    res = fly_plan(plan, FlightOptions(sensors="ideal", seed=0))
    m = res.metrics
    assert m.all_gates_passed and m.qp_fallbacks == 0
    assert min(g.clearance_m for g in m.gates) > 0.005
    assert m.position_rmse_settled_m < 0.01
    assert m.attitude_rmse_rad < 0.03


def test_updraft_hop_starts_from_the_measured_push():
    """A 1 m/s^2 push on every axis (upward included) on the Fig. 2 (a) hop, its refined plan: the
    lap is planned for the push the hover measured, and its estimator starts from that estimate.
    Starting from zero instead, the controller first asks for no tilt and the torque left at the
    rotor floor cannot catch up.  The vehicle hovers 3.6 % of its thrust range above the floor
    there: the attitude keeps its authority from a small rise of the collective."""
    from morphquad.flight.conditions import condition, fly_condition
    from morphquad.scenarios import load_scenario

    done = fly_condition(load_scenario("paper-fig2-a"), get_preset("morphing"), condition("updraft"), seed=0)
    assert done.replanned
    np.testing.assert_allclose(done.flight.options.initial_disturbance_mps2, done.measured_bias_mps2)
    m = done.flight.metrics
    assert done.flight.passed and m.qp_fallbacks == 0
    assert m.position_rmse_settled_m < 0.03
    assert m.position_max_error_m < 0.1
    assert m.attitude_rmse_rad < 0.1
    # fly_plan on its own starts from the push the plan was made for
    short = fly_plan(done.plan, FlightOptions(sensors="ideal", disturbance_mps2=2.0), duration_s=0.05)
    np.testing.assert_allclose(
        short.estimates.accel_disturbance_mps2[0], done.plan.flatness.external_acceleration_mps2, atol=0.05
    )
