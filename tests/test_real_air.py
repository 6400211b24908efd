"""Issue 23's pieces on their own: the controller options resolved per kind, the bounds from the
vehicle's capability, the hover reading, the online aerodynamic filter, the reference's clock and
the torque bounds the attitude loop is given."""

import math

import numpy as np
import pytest

from morphquad.constants import GRAVITY_MPS2
from morphquad.control import ControllerOptions
from morphquad.control.options import KIND_DEFAULTS, PAPER_TILT_MAX_RAD, capability_tilt_rad
from morphquad.control.progress import ProgressClock, ProgressLimits
from morphquad.control.reference import TrackingReference
from morphquad.errors import OptionsError
from morphquad.estimation import aero
from morphquad.estimation.estimator import StateEstimate
from morphquad.flight.procedure import calibrated
from morphquad.flight.trackable import TrackingMargins
from morphquad.model import get_preset
from morphquad.model.allocation import allocate, torque_bounds_nm
from morphquad.model.rotation import euler_zyx_to_quat, quat_to_rotmat
from morphquad.planning.polynomial import PolyTrajectory


def test_options_resolve_per_kind_from_one_table():
    v = get_preset("morphing")
    for kind, table in KIND_DEFAULTS.items():
        s = ControllerOptions(kind=kind).resolve(v)
        for name, value in table.items():
            assert getattr(s, name) == value, (kind, name)
    # an explicit value wins over the kind's default; unknown options raise
    assert ControllerOptions(kind="paper", preview=True).resolve(v).preview is True
    with pytest.raises(TypeError):
        ControllerOptions(gain=3)
    with pytest.raises(OptionsError, match="tilt_max_rad"):
        ControllerOptions(tilt_max_rad=2.0)


def test_bounds_come_from_the_kind_and_the_vehicle():
    """paper: pi/5 and 2 m g; improved: the tilt at which full thrust (less the torque reserve)
    still carries a third of the weight, at most 80 deg, and the rotors' thrust less the reserve."""
    for name in ("morphing", "cpc"):
        v = get_preset(name)
        paper = ControllerOptions(kind="paper").resolve(v)
        assert paper.tilt_max_rad == PAPER_TILT_MAX_RAD
        assert paper.thrust_max_n == pytest.approx(min(2 * v.weight_n, paper.thrust_command_max_n))
        s = ControllerOptions().resolve(v)
        usable = 4 * (v.rotor_thrust_max_n - 0.01 * (v.rotor_thrust_max_n - v.rotor_thrust_min_n))
        assert s.thrust_max_n == pytest.approx(usable)
        assert s.tilt_max_rad == pytest.approx(min(math.acos(v.weight_n / (3 * usable)), math.radians(80)))
        assert ControllerOptions(tilt_max_rad=0.5).resolve(v).tilt_max_rad == 0.5  # --max-tilt overrides
    v = get_preset("morphing")
    # the hold-altitude tilt of the same rule (fraction 1): cos = m g / T_max
    assert math.cos(capability_tilt_rad(v, 0.0, 1.0)) == pytest.approx(v.weight_n / (4 * v.rotor_thrust_max_n))


def test_a_downward_push_reads_as_a_heavier_frame():
    v = get_preset("morphing")
    heavier, push = calibrated(v, np.array([0.3, -0.2, -0.98]))
    assert heavier.mass_kg == pytest.approx(v.mass_kg * (GRAVITY_MPS2 + 0.98) / GRAVITY_MPS2)
    assert push == (0.3, -0.2, 0.0)
    # the heavier model hovers on the thrust the hover needed
    assert heavier.weight_n == pytest.approx(v.mass_kg * (GRAVITY_MPS2 + 0.98))
    same, push = calibrated(v, np.array([0.1, 0.0, 1.0]))
    assert same is v and push == (0.1, 0.0, 1.0)


def test_planning_vehicle_turns_harder_and_the_plan_keeps_the_model():
    v = get_preset("morphing")
    pv = TrackingMargins().planning_vehicle(v)
    np.testing.assert_allclose(pv.inertia_diag_kgm2(0.15), 1.3 * v.inertia_diag_kgm2(0.15))
    assert TrackingMargins(inertia_scale=1.0).planning_vehicle(v) is v
    with pytest.raises(OptionsError, match="inertia_scale"):
        TrackingMargins(inertia_scale=0.5)


def _filter(v, push0=(0.0, 0.0, 0.0)):
    th = np.array([0.0, 0.0, 0.0, 0.0, *push0])
    cov = np.diag(np.array([0.3, 0.3, 0.02, 0.1, 1.0, 1.0, 1.0]) ** 2)
    q = np.array([0.05, 0.05, 0.002, 0.01, 0.4, 0.4, 0.4]) ** 2
    return th, cov, q


def test_aero_filter_learns_drag_lift_and_thrust_scale():
    """Residuals made by the filter's own model (known parameters, noise): it recovers them."""
    v = get_preset("morphing")
    rng = np.random.default_rng(3)
    truth = np.array([0.25, 0.5, 0.016, 0.08, 0.2, -0.1, 0.3])
    th, cov, q = _filter(v)
    out = np.zeros(6)
    dt = 0.004
    for k in range(5000):
        t = k * dt
        quat = euler_zyx_to_quat(0.6 * np.sin(0.7 * t), 0.5 * np.cos(0.4 * t), 0.3 * t)
        vel = np.array([6 * np.sin(0.5 * t), 5 * np.cos(0.3 * t), 2 * np.sin(0.9 * t)])
        thrust = v.weight_n * (1.2 + 0.6 * np.sin(1.3 * t))
        rho = 1.0 + 0.1 * np.sin(0.2 * t)
        r = quat_to_rotmat(quat)
        vb = r.T @ vel
        e = np.array([-truth[0] * rho * vb[0], -truth[0] * rho * vb[1], -truth[1] * rho * vb[2]])
        e[2] += truth[2] * (vb[0] ** 2 + vb[1] ** 2) + truth[3] * thrust / v.mass_kg
        e += r.T @ truth[4:7]
        accel_b = e + np.array([0.0, 0.0, thrust / v.mass_kg]) + rng.normal(0.0, 0.3, 3)
        aero.aero_update(th, cov, out, dt, quat, vel, accel_b, thrust, rho, v.mass_kg, 0.0, q, 0.5**2)
    assert np.all(np.abs(th[:4] - truth[:4]) <= [0.02, 0.03, 0.003, 0.01]), th[:4]
    np.testing.assert_allclose(th[4:], truth[4:], atol=0.15)
    # the disturbance handed to the controller: the model now without the thrust-scale term
    expect = r @ (e - np.array([0.0, 0.0, truth[3] * thrust / v.mass_kg]))
    np.testing.assert_allclose(out[:3], expect, atol=0.3)


def test_aero_filter_keeps_its_parameters_physical():
    """A burst of residual that no air gives (a transient) neither makes the drag negative nor
    sends the lift or the thrust scale out of their ranges."""
    v = get_preset("morphing")
    th, cov, q = _filter(v)
    out = np.zeros(6)
    for _ in range(500):
        aero.aero_update(
            th, cov, out, 0.004, np.array([1.0, 0, 0, 0]), np.array([8.0, 0, 3.0]),
            np.array([25.0, 0.0, -30.0]), v.weight_n, 1.0, v.mass_kg, 0.0, q, 0.25,
        )  # fmt: skip
    assert all(lo <= x <= hi for x, lo, hi in zip(th[:4], aero.PARAM_MIN, aero.PARAM_MAX))


def _estimate(theta=None, pos=np.zeros(3)):
    z = np.zeros(3)
    return StateEstimate(0.0, pos, z, np.array([1.0, 0, 0, 0]), z, 0.2, 0.0, 0.0, np.zeros(4), z, z, None,
                         None, theta)  # fmt: skip


def _straight_ref(v, accel=8.0):
    """A straight acceleration along x for 2 s from rest (pieces of the flat-output polynomial)."""
    c = np.zeros((1, 8, 4))
    c[0, 0, :3] = [0.0, 0.0, 1.0]
    c[0, 2, 0] = 0.5 * accel
    c[0, 0, 3] = v.arm_length_max_m
    return TrackingReference.from_trajectory(v, PolyTrajectory(c, np.array([2.0])), 0.004)


def _limits(v, thrust_max):
    return ProgressLimits(
        sigma_min=0.5, lag_tolerance_m=0.03, lag_gain_per_m=5.0, rate_per_s=1.0, rate_accel_mps2=2.0,
        thrust_min_n=4 * v.rotor_thrust_min_n, thrust_max_n=thrust_max, tilt_max_rad=math.radians(80),
    )  # fmt: skip


def test_clock_keeps_the_plans_pace_where_the_thrust_allows_it():
    v = get_preset("morphing")
    ref = _straight_ref(v)
    clk = ProgressClock(ref, v, _limits(v, 4 * v.rotor_thrust_max_n))
    for _ in range(50):
        clk.update(_estimate(np.zeros(7), ref.position_m[ref.index(clk.tau)]), 0.02)
        for _ in range(5):
            clk.advance(0.004)
    assert clk.sigma == 1.0 and clk.tau == pytest.approx(1.0)


def test_clock_slows_where_the_air_takes_the_thrust():
    """The same plan in air whose drag asks more than the rotors give at the planned speed: the
    clock slows, within its bounds, smoothly."""
    v = get_preset("morphing")
    ref = _straight_ref(v, accel=14.0)
    plan_need = v.mass_kg * np.linalg.norm(ref.specific_thrust_mps2, axis=1).max()
    clk = ProgressClock(ref, v, _limits(v, 1.02 * plan_need))
    drag = np.array([0.6, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0])
    rates = []
    for _ in range(60):
        clk.update(_estimate(drag, ref.position_m[ref.index(clk.tau)]), 0.02)
        for _ in range(5):
            clk.advance(0.004)
        rates.append(clk.sigma)
    rates = np.array(rates)
    assert rates.min() < 0.95 and rates.min() >= 0.5
    assert np.all(np.abs(np.diff(rates)) <= 0.02 * 1.0 + 1e-12)  # at most rate_per_s per second


def test_clock_waits_for_a_vehicle_behind():
    v = get_preset("morphing")
    ref = _straight_ref(v)
    clk = ProgressClock(ref, v, _limits(v, 4 * v.rotor_thrust_max_n))
    for _ in range(25):  # get going
        clk.update(_estimate(np.zeros(7), ref.position_m[ref.index(clk.tau)]), 0.02)
        for _ in range(5):
            clk.advance(0.004)
    for _ in range(25):  # the vehicle stays 20 cm behind the reference
        k = ref.index(clk.tau)
        clk.update(_estimate(np.zeros(7), ref.position_m[k] - [0.2, 0.0, 0.0]), 0.02)
        for _ in range(5):
            clk.advance(0.004)
    assert clk.sigma < 0.95


def test_clock_slows_ahead_of_a_turn_the_rotors_cannot_torque():
    """A turn 1 s ahead asks a roll torque the rotors cannot add to the collective at the plan's
    pace (but can at 0.8 of it, the torque scaling with sigma^2): the clock has shed most of the
    difference before the turn (no lower than needed), and flies the plan's pace without the turn."""
    import dataclasses

    v = get_preset("morphing")
    ref = _straight_ref(v, accel=4.0)
    turn = (ref.time_s >= 1.0) & (ref.time_s <= 1.2)
    share = 0.25 * v.mass_kg * np.linalg.norm(ref.specific_thrust_mps2[turn], axis=1).max()
    rotor_max = v.rotor_thrust_max_n
    torque = ref.torque_nm.copy()
    # roll torque whose per-rotor share reaches the ceiling at sigma = 0.85
    torque[turn, 0] = (rotor_max - share) / 0.85**2 * 2.0 * ref.arm_length_m[turn]
    lim = dataclasses.replace(_limits(v, 4 * rotor_max), rotor_max_n=rotor_max)
    clk = ProgressClock(dataclasses.replace(ref, torque_nm=torque), v, lim)
    plain = ProgressClock(ref, v, lim)
    at_turn, lowest = None, 1.0
    for _ in range(100):
        for c in (clk, plain):
            c.update(_estimate(np.zeros(7), ref.position_m[ref.index(c.tau)]), 0.02)
            for _ in range(5):
                c.advance(0.004)
        if at_turn is None and clk.tau >= 1.0:
            at_turn = clk.sigma
        lowest = min(lowest, clk.sigma)
    assert plain.sigma == 1.0 and plain.tau == pytest.approx(2.0)
    assert at_turn is not None and at_turn <= 0.92  # most of the way from 1 to 0.85 before the turn
    assert lowest >= 0.8


@pytest.mark.parametrize("q_frac", [0.02, 0.5, 0.97])
def test_torque_bounds_let_the_collective_move(q_frac):
    """The roll/pitch bound with the collective free to move down from the ceiling and a little up
    from the floor is what the torque-priority allocation delivers."""
    v = get_preset("morphing")
    lo, hi = v.rotor_thrust_min_n, v.rotor_thrust_max_n
    span = hi - lo
    thrust = 4 * (lo + q_frac * span)
    b = torque_bounds_nm(v, thrust, 0.15, 0.02 * span, 0.5 * span)
    q = thrust / 4
    rp = min(q - lo + 0.02 * span, hi - q + 0.5 * span, 0.5 * span)
    assert b[0] == pytest.approx(2 * 0.15 * rp) and b[1] == b[0]
    res = allocate(v, thrust, np.array([b[0], 0.0, 0.0]), 0.15, "torque")
    assert res.torque_nm[0] == pytest.approx(b[0], rel=1e-9)  # delivered, the collective moved


def test_splice_keeps_the_clock():
    from morphquad.control.dual_loop import DualLoopController

    v = get_preset("morphing")
    ref = _straight_ref(v)
    c = np.zeros((1, 8, 4))
    c[0, 0, :3] = [0.0, 0.0, 1.0]
    c[0, 0, 3] = v.arm_length_max_m
    ctrl = DualLoopController(v, PolyTrajectory(c, np.array([2.0])))
    ctrl.clock.tau = 0.7
    ctrl.ref = ref
    assert ctrl.ref is ref and ctrl.clock.ref is ref and ctrl.reference_time_s == 0.7
