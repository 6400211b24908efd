"""Flights over the MAVLink link: the companion and the simulated vehicle in lock-step (repeatable,
independent of the machine's load), with the link's faults, and the failsafes."""

from __future__ import annotations

import pytest

from morphquad.flight.realtime import LinkError, RealtimeOptions
from morphquad.flight.realtime_run import fly_realtime
from morphquad.flight.run import FlightOptions, fly_plan
from morphquad.flight.trackable import plan_for_tracking
from morphquad.link.address import parse_link
from morphquad.link.endpoint import EndpointOptions
from morphquad.link.transport import LinkFaults
from morphquad.model.presets import get_preset
from morphquad.scenarios import load_scenario

LINK = parse_link("udp:127.0.0.1:14540")  # not opened in lock-step


@pytest.fixture(scope="module")
def plan():
    return plan_for_tracking(load_scenario("paper-fig2-a"), get_preset("morphing"))


@pytest.fixture(scope="module")
def in_process(plan):
    return fly_plan(plan, FlightOptions(seed=2))


def _fly(plan, **endpoint):
    return fly_realtime(plan, LINK, FlightOptions(seed=2), lockstep=True, endpoint=EndpointOptions(**endpoint))


def test_lockstep_flight_over_mavlink_matches_the_in_process_flight(plan, in_process):
    rf = _fly(plan)
    rep, f = rf.report, rf.flight
    assert rep.status == "completed" and f is not None and f.passed, rep.events
    assert rep.flown_s >= plan.lap_time_s
    assert rep.lap_flown_s == f.metrics.lap_flown_s  # one meaning: when the reference finished the lap
    m, m0 = f.metrics, in_process.metrics
    # the same plan, controller and plant behind float32 messages, from an estimator started on the
    # first pose: the tracking error is that of the in-process flight
    assert abs(m.position_rmse_m - m0.position_rmse_m) < 0.1 * m0.position_rmse_m + 0.003
    assert m.estimation_position_rmse_m < 0.005
    assert rep.packets["bad"] == 0 and rep.packets["imu_filled"] == 0
    assert rf.vehicle.failsafe_s is None
    assert rep.loop("inner").steps == pytest.approx(rep.flown_s / 0.004, abs=2)


def test_ten_percent_loss_reordering_and_delay_still_pass_every_gate(plan):
    faults = LinkFaults(drop_fraction=0.1, reorder_fraction=0.05, delay_s=0.003, jitter_s=0.002)
    rf = _fly(plan, downlink=faults, uplink=LinkFaults(drop_fraction=0.1), seed=5)
    assert rf.report.status == "completed", rf.report.events
    assert rf.flight.metrics.all_gates_passed
    assert rf.report.packets["imu_filled"] > 100  # the lost IMU samples were filled, not skipped
    assert rf.vehicle.dropped > 0.08 * rf.vehicle.submitted


def test_a_silent_link_fails_safe_within_half_a_second(plan):
    rf = _fly(plan, downlink=LinkFaults(silent_after_s=0.5))
    rep = rf.report
    assert rep.status == "failsafe" and "link silent" in rep.reason
    # the companion stops the lap within its link timeout, and the vehicle holds itself
    assert 0.45 <= rep.flown_s <= 0.5 + 0.25
    assert rep.failsafe_delay_s <= 0.5
    v = rf.vehicle
    assert v.failsafe_s is not None and v.failsafe_s - v.lap_start_s <= 0.5 + 0.5
    assert not rf.passed


def test_a_silent_link_is_named_as_such_where_the_plan_moves_fast(plan):
    """Silence mid-lap freezes the estimate while the ticks run on: the estimate is judged against
    the plan at its own sample's time, so the link's timeout (not a divergence) names the cause."""
    rf = fly_realtime(
        plan,
        LINK,
        FlightOptions(seed=2, divergence_m=0.1),
        lockstep=True,
        endpoint=EndpointOptions(downlink=LinkFaults(silent_after_s=0.6)),
    )
    rep = rf.report
    assert rep.status == "failsafe" and "link silent" in rep.reason, rep.reason
    assert rep.failsafe_delay_s is not None and rep.failsafe_delay_s <= 0.5


def test_a_vehicle_that_stops_sending_pose_fails_safe(plan):
    rf = _fly(plan, downlink=LinkFaults(pose_silent_after_s=0.4))
    rep = rf.report
    assert rep.status == "failsafe" and "no pose" in rep.reason
    assert 0.35 <= rep.flown_s <= 0.4 + 0.3
    assert rep.lap_flown_s != rep.lap_flown_s  # NaN: the reference never finished the lap
    assert rf.vehicle.failsafe_s is not None
    assert any("hold" in text for _, text in rf.vehicle.events)  # the companion's command, not the timeout


def test_fly_json_reports_the_lap_flown_as_track_does():
    """``fly --json`` has one lap flown, at the top and in ``realtime``: the flight time at which the
    reference finished the lap (``FlightMetrics.lap_flown_s``, what ``track --json`` reports), not
    the time flown with the tail."""
    import json

    from typer.testing import CliRunner

    from morphquad.cli.main import app

    runner = CliRunner()
    common = ["paper-fig2-a", "--seed", "2", "--json"]
    flown = runner.invoke(app, ["fly", *common, "--sim-vehicle", "--lockstep"])
    assert flown.exit_code == 0, flown.output
    tracked = runner.invoke(app, ["track", *common])
    assert tracked.exit_code == 0, tracked.output
    f, t = json.loads(flown.stdout), json.loads(tracked.stdout)
    assert f["lap_flown_s"] == f["realtime"]["lap_flown_s"]
    assert f["realtime"]["flown_s"] > f["lap_flown_s"] + 0.5 * FlightOptions().tail_s
    assert f["lap_flown_s"] == pytest.approx(t["lap_flown_s"], abs=0.02)


def test_a_vehicle_refusing_commands_is_a_link_error(plan):
    # every command from the companion is lost: OFFBOARD is never acknowledged
    with pytest.raises(LinkError, match="did not accept OFFBOARD"):
        fly_realtime(
            plan,
            LINK,
            FlightOptions(seed=2),
            lockstep=True,
            realtime=RealtimeOptions(command_timeout_s=1.0),
            endpoint=EndpointOptions(uplink=LinkFaults(drop_fraction=1.0)),
        )


def test_no_vehicle_on_the_link_is_a_clear_error_not_a_hang(plan):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(LinkError, match=rf"no HEARTBEAT from a vehicle \(udp:127.0.0.1:{port}, 0.3 s\)"):
        fly_realtime(
            plan,
            parse_link(f"udp:127.0.0.1:{port}"),
            realtime=RealtimeOptions(connect_timeout_s=0.3),
            sim_vehicle=False,
        )


def test_splice_is_exact_and_continuous(plan):
    """Splicing a trajectory with its own middle gives it back; the joints are continuous."""
    import numpy as np

    from morphquad.flight.replan import _cut, splice
    from morphquad.planning.polynomial import PolyTrajectory

    traj = plan.trajectory
    t_s, t_e = 0.31, 0.77
    middle = PolyTrajectory(*_cut(traj, t_s, t_e))
    assert middle.duration_s == pytest.approx(t_e - t_s)
    same = splice(traj, middle, t_s, t_e)
    t = np.linspace(0.0, traj.duration_s, 997)
    np.testing.assert_allclose(same.sample(t).position_m, traj.sample(t).position_m, atol=1e-9)
    np.testing.assert_allclose(same.sample(t).acceleration_mps2, traj.sample(t).acceleration_mps2, atol=1e-6)


def test_replan_request_is_local_and_starts_on_the_reference(plan):
    import numpy as np

    from morphquad.flight.replan import moved, replan_request, with_gates_at

    sc = load_scenario("paper-fig2-a")
    sc2 = moved(sc, 0, np.asarray(sc.waypoints[0].center_m) + [0.0, 0.2, 0.0])
    t_pass = plan.waypoints[0].time_s
    req = replan_request(0, plan, sc2, 0, 0.1, 0.2)
    assert req.splice_s == pytest.approx(0.3) and req.rejoin_s == pytest.approx(plan.trajectory.duration_s)
    ref = plan.trajectory.sample([0.3])
    np.testing.assert_allclose(req.scenario.start.position_m, ref.position_m[0])
    np.testing.assert_allclose(req.scenario.start.acceleration_mps2, ref.acceleration_mps2[0])
    np.testing.assert_allclose(req.scenario.waypoints[0].center_m, sc2.waypoints[0].center_m)
    assert replan_request(0, plan, sc2, 0, t_pass, 0.0) is None  # the gate is behind: nothing to replan
    judged = with_gates_at(plan, {0: sc2.waypoints[0].center_m}, sc)
    np.testing.assert_allclose(judged.waypoints[0].crossing.center_m, sc2.waypoints[0].center_m)


@pytest.fixture(scope="module")
def seven():
    from morphquad.control import ControllerOptions

    sc = load_scenario("paper-fig3-seven-stage")
    copts = ControllerOptions(tilt_max_rad=1.134)  # 65 deg
    return sc, copts, plan_for_tracking(sc, get_preset(sc.vehicle), copts)


@pytest.mark.slow
def test_moved_gates_announced_a_second_ahead_are_replanned_and_passed(seven):
    """Gates displaced by up to 0.5 m, announced 1 s before the plan reaches them: the one-shot
    replans are spliced in (no jump: the new plan starts where the reference is) and every gate,
    where it was when flown, is passed."""
    import numpy as np

    from morphquad.cli.fly import gate_schedule
    from morphquad.scenarios.schema import GateMove

    sc, copts, plan = seven
    moves = [GateMove(2, np.array([0.0, 0.3, 0.2])), GateMove(4, np.array([0.3, -0.3, 0.0]))]
    sched = gate_schedule(plan, sc, moves)
    rf = fly_realtime(
        plan,
        LINK,
        FlightOptions(controller=copts, seed=1),
        lockstep=True,
        endpoint=EndpointOptions(gate_updates=sched),
        scenario=sc,
    )
    rep = rf.report
    assert [r.status for r in rep.replans] == ["spliced", "spliced"], rep.events
    f = rf.flight
    clear = {g.waypoint: g.clearance_m for g in f.metrics.gates}
    assert clear[2] > 0 and clear[4] > 0, clear  # the moved gates, where they were when flown
    # the flown plan's gates 3 and 5 are the moved ones
    centres = {g.waypoint: g for g in f.plan.waypoints}
    np.testing.assert_allclose(centres[2].center_m, np.asarray(sc.waypoints[2].center_m) + [0.0, 0.3, 0.2], atol=1e-9)
    # no jump at the splices: the reference is continuous in position and velocity
    traj = f.plan.trajectory
    for r in rep.replans:
        a, b = traj.sample([r.splice_s - 1e-6]), traj.sample([r.splice_s + 1e-6])
        assert np.linalg.norm(a.position_m - b.position_m) < 1e-4
        assert np.linalg.norm(a.velocity_mps - b.velocity_mps) < 1e-2
    assert np.isfinite(rep.replan_latency_p95_s)


def test_attitude_setpoints_fly_through_the_vehicles_attitude_and_rate_loops(plan, in_process):
    """``setpoint="attitude"`` (SET_ATTITUDE_TARGET + DO_SET_ACTUATOR, PX4 >= 1.14): the simulated
    vehicle's P attitude / PID rate loops replace the inner MPC; every gate is passed, the position
    error within 2.5x the in-process flight's, the servo commands throttled (not one per setpoint)."""
    rf = fly_realtime(plan, LINK, FlightOptions(seed=2), realtime=RealtimeOptions(setpoint="attitude"), lockstep=True)
    assert rf.report.status == "completed" and rf.flight.passed, rf.report.events
    m, m0 = rf.flight.metrics, in_process.metrics
    assert m.position_rmse_m < 2.5 * m0.position_rmse_m  # about 2x measured
    acks = rf.report.packets.get("CommandAck", 0)
    assert rf.vehicle.setpoints > 0 and acks < 0.8 * rf.vehicle.setpoints  # a still servo is not re-sent


def test_the_default_actuator_setpoints_send_no_servo_commands(plan):
    """The default (SET_ACTUATOR_CONTROL_TARGET, PX4 < 1.14): the servo rides in the actuator
    message, so the acknowledgements are OFFBOARD's and ARM's (and their retries) only."""
    rf = _fly(plan)
    assert 2 <= rf.report.packets.get("CommandAck", 0) < 10


def test_the_collector_is_off_in_the_lap_and_back_after(plan):
    """No cyclic-GC pause in a tick: the lap (companion and vehicle) runs with the collector off,
    everything alive before it frozen; afterwards the collector is as it was."""
    import gc

    from morphquad.flight.realtime import RealtimeOptions
    from morphquad.link import lockstep

    seen = []

    class Watched(lockstep.LockstepLink):
        def send(self, datagram):
            if self.vehicle.lap_start_s is not None:
                seen.append((gc.isenabled(), gc.get_freeze_count() > 0))
            return super().send(datagram)

    original = lockstep.LockstepLink
    lockstep.LockstepLink = Watched
    try:
        assert gc.isenabled()
        rf = fly_realtime(plan, LINK, FlightOptions(seed=2), realtime=RealtimeOptions(lap_s=0.3), lockstep=True)
    finally:
        lockstep.LockstepLink = original
    assert rf.report.status == "completed"
    assert len(seen) > 50 and not any(enabled for enabled, _ in seen) and all(frozen for _, frozen in seen)
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_no_collector_pauses_restores_a_disabled_collector():
    import gc

    from morphquad.link.pauses import no_collector_pauses

    gc.disable()
    try:
        with no_collector_pauses():
            assert not gc.isenabled()
        assert not gc.isenabled()
    finally:
        gc.enable()
