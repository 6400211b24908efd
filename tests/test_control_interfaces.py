"""The controller's public interfaces beside ``step``: splicing a replanned reference in, and the
attitude setpoint an autopilot's attitude loop takes (``attitude_step``)."""

from __future__ import annotations

import numpy as np
import pytest

from morphquad.control import ControllerOptions
from morphquad.control.attitude_setpoint import AttitudeSetpointController
from morphquad.control.dual_loop import DualLoopController
from morphquad.control.reference import TrackingReference
from morphquad.errors import OptionsError
from morphquad.estimation.estimator import StateEstimate
from morphquad.flatness.map import flat_state
from morphquad.flight.trackable import plan_for_tracking
from morphquad.model.presets import get_preset
from morphquad.model.rotation import quat_to_rotmat
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.scenarios import load_scenario


@pytest.fixture(scope="module")
def plan():
    return plan_for_tracking(load_scenario("paper-fig2-a"), get_preset("morphing"))


def _estimates(plan, times):
    """The plan's own states as estimates (a vehicle exactly on the plan)."""
    st = flat_state(plan.vehicle, plan.trajectory.sample(np.asarray(times)), plan.flatness)
    return [StateEstimate.from_state(float(t), st.plant_state(i)) for i, t in enumerate(times)]


def _controller(plan, options=None, kind=DualLoopController):
    gates = [w.time_s for w in plan.waypoints]
    return kind(plan.vehicle, plan.trajectory, options, plan.flatness, gate_times_s=gates)


def _shifted(traj: PolyTrajectory, dx_m: float) -> PolyTrajectory:
    c = traj.coefficients.copy()
    c[:, 0, 0] += dx_m  # the constant term of x in every piece
    return PolyTrajectory(c, traj.durations_s.copy())


def test_splicing_the_same_reference_changes_nothing(plan):
    times = np.arange(60) * 0.004
    a, b = _controller(plan), _controller(plan)
    for k, e in enumerate(_estimates(plan, times)):
        if k == 20:
            b.splice(b.ref, [w.time_s for w in plan.waypoints])
        ca, cb = a.step(e.time_s, e), b.step(e.time_s, e)
        assert np.array_equal(ca.rotor_speed_radps, cb.rotor_speed_radps)
        assert ca.servo_angle_rad == cb.servo_angle_rad


def test_a_spliced_reference_is_flown_from_the_next_step(plan):
    """The new reference is 0.3 m further along +x: the outer loop, on the plan before, now sees
    the vehicle 0.3 m behind and tilts its thrust towards +x (a larger pitch than without the splice)."""
    times = np.arange(40) * 0.004
    a, b = _controller(plan), _controller(plan)
    new = TrackingReference.from_trajectory(
        plan.vehicle, _shifted(plan.trajectory, 0.3), b.dt_in, flatness=plan.flatness
    )
    for k, e in enumerate(_estimates(plan, times)):
        if k == 10:
            b.splice(new)
        a.step(e.time_s, e)
        b.step(e.time_s, e)
    pa, pb = np.asarray(a.trace.outer_filtered)[:, 1], np.asarray(b.trace.outer_filtered)[:, 1]
    assert np.array_equal(pa[:2], pb[:2])  # the outer steps before the splice (every 5 inner steps)
    assert pb[-1] > pa[-1] + 0.02


def test_splice_moves_the_gate_emphasis_and_refuses_another_grid(plan):
    c = _controller(plan)
    gates = [w.time_s for w in plan.waypoints]
    t = gates[0] - 0.1
    before = c._weights(t, 1.0)
    c.splice(c.ref, [g + 1.0 for g in gates])  # the gates a second later: none near t any more
    assert before is not None and c._weights(t, 1.0) is None
    coarse = TrackingReference.from_trajectory(plan.vehicle, plan.trajectory, 0.01, flatness=plan.flatness)
    with pytest.raises(OptionsError, match="step"):
        c.splice(coarse)
    paper = _controller(plan, ControllerOptions(kind="paper"))
    paper.splice(paper.ref, gates)  # the paper controller has no gate emphasis: nothing to move
    assert paper._gates.size == 0


def test_attitude_step_gives_the_plans_attitude_and_thrust_on_the_plan(plan):
    """On the plan, the attitude setpoint's thrust axis is the plan's (the outer loop has nothing
    to correct), its thrust the plan's one motor time constant ahead, the servo the arm loop's."""
    c = _controller(plan, kind=AttitudeSetpointController)
    times = np.arange(30) * 0.004
    est = _estimates(plan, times)
    lead = int(round(plan.vehicle.motor_time_constant_s / c.dt_in))
    for e in est:
        cmd = c.attitude_step(e.time_s, e)
    k = c.ref.index(times[-1])
    z_plan = quat_to_rotmat(est[-1].quaternion_wxyz)[:, 2]
    z_cmd = quat_to_rotmat(cmd.quaternion_wxyz)[:, 2]
    assert np.degrees(np.arccos(np.clip(z_plan @ z_cmd, -1, 1))) < 1.0
    assert cmd.thrust_n == pytest.approx(c.ref.thrust_n[k + lead], rel=0.02)
    np.testing.assert_allclose(cmd.body_rate_radps, c.ref.body_rate_radps[k])
    assert np.linalg.norm(cmd.quaternion_wxyz) == pytest.approx(1.0)
    assert len(c.trace.inner_time_s) == len(times) and np.isnan(c.trace.torque_nm[-1]).all()


def test_attitude_step_leads_the_reference_when_asked(plan):
    """``lead_s`` reads the reference that much later (the autopilot's attitude loop lags)."""
    a, b = (_controller(plan, kind=AttitudeSetpointController) for _ in range(2))
    est = _estimates(plan, np.arange(126) * a.dt_in)  # from the start (the reference clock's 0) to 0.5 s
    for e in est[:-1]:
        a.attitude_step(e.time_s, e)
        b.attitude_step(e.time_s, e, lead_s=0.1)
    k = a.ref.index(a.clock.tau)
    ca, cb = a.attitude_step(est[-1].time_s, est[-1]), b.attitude_step(est[-1].time_s, est[-1], lead_s=0.1)
    np.testing.assert_allclose(cb.body_rate_radps, b.ref.body_rate_radps[k + 25])
    assert not np.allclose(ca.quaternion_wxyz, cb.quaternion_wxyz)
