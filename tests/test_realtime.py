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
    assert rep.lap_flown_s >= plan.lap_time_s
    m, m0 = f.metrics, in_process.metrics
    # the same plan, controller and plant behind float32 messages, from an estimator started on the
    # first pose: the tracking error is that of the in-process flight
    assert abs(m.position_rmse_m - m0.position_rmse_m) < 0.1 * m0.position_rmse_m + 0.003
    assert m.estimation_position_rmse_m < 0.005
    assert rep.packets["bad"] == 0 and rep.packets["imu_filled"] == 0
    assert rf.vehicle.failsafe_s is None
    assert rep.loop("inner").steps == pytest.approx(rep.lap_flown_s / 0.004, abs=2)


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
    assert 0.45 <= rep.lap_flown_s <= 0.5 + 0.25
    assert rep.failsafe_delay_s <= 0.5
    v = rf.vehicle
    assert v.failsafe_s is not None and v.failsafe_s - v.lap_start_s <= 0.5 + 0.5
    assert not rf.passed


def test_a_vehicle_that_stops_sending_pose_fails_safe(plan):
    rf = _fly(plan, downlink=LinkFaults(pose_silent_after_s=0.4))
    rep = rf.report
    assert rep.status == "failsafe" and "no pose" in rep.reason
    assert 0.35 <= rep.lap_flown_s <= 0.4 + 0.3
    assert rf.vehicle.failsafe_s is not None
    assert any("hold" in text for _, text in rf.vehicle.events)  # the companion's command, not the timeout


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
