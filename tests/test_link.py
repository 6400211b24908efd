"""The MAVLink link: frames at the boundary, message round trips, addresses, faults, the simulated vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.errors import OptionsError
from morphquad.link import frames
from morphquad.link.address import parse_link
from morphquad.link.messages import (
    RESULT_ACCEPTED,
    RESULT_DENIED,
    ActuatorScaling,
    ActuatorSetpoint,
    AttitudeSetpoint,
    CommandAck,
    GateUpdate,
    Heartbeat,
    ImuSample,
    MavlinkCodec,
    StatusText,
    VehicleTelemetry,
    arm_command,
    set_offboard_command,
)
from morphquad.link.transport import FaultyChannel, LinkFaults, UdpTransport
from morphquad.link.vehicle import SimVehicle, SimVehicleOptions
from morphquad.model.dynamics import PlantState
from morphquad.model.presets import get_preset
from morphquad.model.rotation import euler_zyx_to_quat, quat_to_euler_zyx, quat_to_rotmat
from morphquad.sim.sensors import PoseMeasurement

finite = st.floats(-50.0, 50.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


@st.composite
def unit_quats(draw):
    q = np.array(draw(st.tuples(*(st.floats(-1.0, 1.0, allow_nan=False),) * 4)))
    n = np.linalg.norm(q)
    if n < 1e-3:
        q, n = np.array([1.0, 0.0, 0.0, 0.0]), 1.0
    return q / n


# ---------------------------------------------------------------------- frames
@given(vec3)
def test_vector_maps_are_involutions(v):
    np.testing.assert_allclose(frames.ned_to_world(frames.world_to_ned(v)), v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(frames.frd_to_body(frames.body_to_frd(v)), v, rtol=0, atol=1e-12)


@given(unit_quats())
def test_quaternion_map_round_trip_and_unit(q):
    n = frames.quat_to_ned_frd(q)
    assert abs(np.linalg.norm(n) - 1.0) < 1e-12
    np.testing.assert_allclose(frames.ned_frd_to_quat(n), q, atol=1e-12)
    np.testing.assert_allclose(frames.quat_tuple_to_ned_frd(*q), n, atol=1e-15)


@given(unit_quats(), vec3)
@settings(max_examples=200)
def test_quaternion_map_rotates_consistently(q, v_body):
    """R_ned_frd (v in FRD) equals (R v) in NED: the attitude and the vectors convert alike."""
    r_ned = quat_to_rotmat(frames.quat_to_ned_frd(q))
    lhs = r_ned @ frames.body_to_frd(v_body)
    rhs = frames.world_to_ned(quat_to_rotmat(q) @ v_body)
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)


def test_frames_analytic_cases():
    # identity: body x along world x (east) -> NED yaw +90 degrees, no tilt
    np.testing.assert_allclose(
        quat_to_euler_zyx(frames.quat_to_ned_frd([1.0, 0, 0, 0])), [0, 0, math.pi / 2], atol=1e-12
    )
    # up in ENU is -z in NED; east is NED y
    np.testing.assert_allclose(frames.world_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(frames.body_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    # roll keeps its sign (right side down in both), pitch flips (FLU +pitch is nose down),
    # yaw is measured from north clockwise: psi_ned = pi/2 - psi_enu
    for roll, pitch, yaw in [(0.3, 0.0, math.pi / 2), (0.0, 0.4, 0.0), (0.2, -0.3, 1.0), (-0.5, 0.1, -2.0)]:
        q = euler_zyx_to_quat(roll, pitch, yaw)
        got = quat_to_euler_zyx(frames.quat_to_ned_frd(q))
        want = np.array([roll, -pitch, math.pi / 2 - yaw])
        d = (got - want + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(d, 0.0, atol=1e-9)


# ---------------------------------------------------------------------- messages
def _one(codec, data):
    evs = codec.decode(data)
    assert len(evs) == 1, evs
    return evs[0]


def test_sensor_messages_round_trip(codecs):
    veh, comp = codecs
    imu = ImuSample(1.234, np.array([0.1, -0.2, 0.3]), np.array([0.5, -0.6, 9.7]))
    got = _one(comp, veh.encode(imu))
    assert isinstance(got, ImuSample) and abs(got.time_s - 1.234) < 1e-9
    np.testing.assert_allclose(got.gyro_radps, imu.gyro_radps, rtol=1e-6)
    np.testing.assert_allclose(got.accel_mps2, imu.accel_mps2, rtol=1e-6)
    q = euler_zyx_to_quat(0.2, -0.4, 2.5)
    pose = PoseMeasurement(0.5, np.array([3.0, -4.0, 1.5]), q)
    for kind in ("odometry", "mocap"):
        veh.pose_message = kind
        got = _one(comp, veh.encode(pose))
        assert isinstance(got, PoseMeasurement) and abs(got.stamp_s - 0.5) < 1e-9
        np.testing.assert_allclose(got.position_m, pose.position_m, rtol=1e-6)
        assert abs(abs(float(got.quaternion_wxyz @ q)) - 1.0) < 1e-6
    tele = VehicleTelemetry(2.0, np.array([400.0, 410.0, 420.0, 430.0]), 0.21, 1.2)
    got = _one(comp, veh.encode(tele))
    np.testing.assert_allclose(got.rotor_speed_radps, tele.rotor_speed_radps, rtol=1e-6)
    assert abs(got.arm_length_m - 0.21) < 1e-6 and abs(got.servo_angle_rad - 1.2) < 1e-6
    gate = GateUpdate(3.0, 2, np.array([1.0, 2.0, 3.0]))
    got = _one(comp, veh.encode(gate))
    assert got.gate_index == 2
    np.testing.assert_allclose(got.center_m, gate.center_m, rtol=1e-6)


def test_setpoint_messages_round_trip(morphing, codecs):
    veh, comp = codecs
    lo, hi = morphing.rotor_speed_min_radps, morphing.rotor_speed_max_radps
    w = np.array([lo + 1.0, 0.5 * (lo + hi), hi - 1.0, 0.3 * lo + 0.7 * hi])
    arm = morphing.arm
    servo = 0.25 * arm.servo_angle_min_rad + 0.75 * arm.servo_angle_max_rad
    got = _one(veh, comp.encode(ActuatorSetpoint(0.8, w, servo)))
    assert isinstance(got, ActuatorSetpoint)
    np.testing.assert_allclose(got.rotor_speed_radps, w, rtol=1e-5)
    assert abs(got.servo_angle_rad - servo) < 1e-5
    # out-of-range commands are clipped to the normalised range, not wrapped
    got = _one(veh, comp.encode(ActuatorSetpoint(0.8, np.full(4, 10 * hi), 100.0)))
    np.testing.assert_allclose(got.rotor_speed_radps, hi, rtol=1e-6)
    assert abs(got.servo_angle_rad - arm.servo_angle_max_rad) < 1e-6
    q = euler_zyx_to_quat(0.3, 0.1, -0.7)
    got = _one(veh, comp.encode(AttitudeSetpoint(1.5, q, 0.42)))
    assert abs(abs(float(got.quaternion_wxyz @ q)) - 1) < 1e-6 and abs(got.thrust_normalised - 0.42) < 1e-6
    hb = _one(comp, veh.encode(Heartbeat(1, True, True, True)))
    assert hb.from_vehicle and hb.armed and hb.offboard
    hb = _one(veh, comp.heartbeat())
    assert not hb.from_vehicle
    cmd = _one(veh, comp.encode(set_offboard_command()))
    assert cmd.command == 176 and cmd.params[1] == 6.0
    assert _one(comp, veh.encode(CommandAck(400, RESULT_DENIED))).result == RESULT_DENIED
    assert _one(comp, veh.encode(StatusText(2, "failsafe"))).text == "failsafe"


def test_corrupt_packets_are_counted_not_raised(codecs):
    veh, comp = codecs
    good = veh.encode(ImuSample(0.0, np.zeros(3), np.array([0, 0, 9.8])))
    bad = bytearray(good)
    bad[12] ^= 0xFF  # payload byte: the CRC fails
    assert comp.decode(bytes(bad)) == []
    assert comp.bad_packets >= 1
    assert comp.decode(b"\x00\x01garbage") == []
    # two packets in one datagram both decode
    assert len(comp.decode(good + good)) == 2


def test_direct_frames_are_pymavlinks_bytes_and_decode_as_pymavlink_does(morphing, codecs):
    """The IMU sample and the actuator setpoint are packed without pymavlink's message objects
    (:mod:`morphquad.link.framing`): byte for byte pymavlink's frames, and a datagram of good
    frames decodes to the events pymavlink's parser gives; anything else goes to that parser."""
    from pymavlink.dialects.v20 import common as mav

    from morphquad.link import framing

    veh, comp = codecs
    sc, rng = comp.scaling, np.random.default_rng(4)
    ref_rx = mav.MAVLink(None)
    for _ in range(200):
        t = float(rng.uniform(0.0, 1e4))
        imu = ImuSample(t, rng.normal(size=3), rng.normal(size=3) + [0.0, 0.0, 9.8])
        g, a = (frames.vec_tuple_body_frd(*map(float, v)) for v in (imu.gyro_radps, imu.accel_mps2))
        want = veh._tx.highres_imu_encode(round(t * 1e6), *a, *g, 0, 0, 0, 0, 0, 0, 0, 0b111111).pack(veh._tx)
        assert veh.encode(imu) == want
        w = rng.uniform(morphing.rotor_speed_min_radps, morphing.rotor_speed_max_radps, 4)
        sp = ActuatorSetpoint(t, w, float(rng.uniform(-1.0, 1.0)))
        controls = [sc.rotor_to_control(float(x)) for x in w] + [sc.servo_to_control(sp.servo_angle_rad), 0, 0, 0]
        want_sp = comp._tx.set_actuator_control_target_encode(round(t * 1e6), 0, 1, 1, controls).pack(comp._tx)
        assert comp.encode(sp) == want_sp
        tele = veh.encode(VehicleTelemetry(t, w, 0.2, 0.1))
        data = want + tele + want
        got = comp.decode(data)
        ref = [comp._event(m) for m in ref_rx.parse_buffer(data)]
        assert [type(e) for e in got] == [ImuSample, VehicleTelemetry, ImuSample] == [type(e) for e in ref]
        for e, r in zip(got, ref, strict=True):
            for name in ("time_s", "gyro_radps", "accel_mps2", "rotor_speed_radps"):
                if hasattr(e, name):
                    np.testing.assert_array_equal(getattr(e, name), getattr(r, name))
    assert framing.split(want + want) is not None and len(framing.split(want + want)) == 2
    for broken in (
        want[:-1],
        want[1:],
        bytes([want[0], want[1] + 1]) + want[2:],
        want[:12] + bytes([want[12] ^ 0x5A]) + want[13:],
    ):
        assert framing.split(broken) is None  # cut, shifted, a wrong length, a byte changed
    before = comp.bad_packets
    assert comp.decode(want[:12] + bytes([want[12] ^ 0xFF]) + want[13:]) == [] and comp.bad_packets > before


# ---------------------------------------------------------------------- addresses
@pytest.mark.parametrize(
    "text, scheme, host, port",
    [("udp:127.0.0.1:14540", "udp", "127.0.0.1", 14540), ("udpout:localhost:14580", "udpout", "localhost", 14580)],
)
def test_parse_link(text, scheme, host, port):
    a = parse_link(text)
    assert (a.scheme, a.host, a.port) == (scheme, host, port)
    assert str(a) == text


@pytest.mark.parametrize(
    "text",
    [
        "",
        "udp:127.0.0.1",
        "tcp:127.0.0.1:5760",
        "udp::14540",
        "udp:127.0.0.1:0",
        "udp:127.0.0.1:70000",
        "udp:127.0.0.1:port",
        "udp:bad host:1",
        "serial:/dev/ttyUSB0:57600",
        "udp:999.1.1.1:5",
    ],
)
def test_parse_link_rejects_naming_the_string(text):
    with pytest.raises(OptionsError) as info:
        parse_link(text)
    assert repr(text) in str(info.value)


# ---------------------------------------------------------------------- faults and transport
def test_faulty_channel_drops_delays_reorders_and_silences():
    rng = np.random.default_rng(1)
    ch = FaultyChannel(LinkFaults(drop_fraction=0.1), rng)
    for i in range(5000):
        ch.submit(i * 1e-3, i.to_bytes(4, "little"))
    got = ch.due(10.0)
    assert 0.08 < 1 - len(got) / 5000 < 0.12 and ch.dropped == 5000 - len(got)
    assert [int.from_bytes(b, "little") for b in got] == sorted(int.from_bytes(b, "little") for b in got)

    ch = FaultyChannel(LinkFaults(delay_s=0.05), rng)
    ch.submit(0.0, b"a")
    assert ch.due(0.049) == [] and ch.due(0.05) == [b"a"]

    ch = FaultyChannel(LinkFaults(reorder_fraction=0.5), rng)
    for i in range(200):
        ch.submit(0.0, bytes([i]))
    order = [b[0] for b in ch.due(0.0)]
    assert sorted(order) == list(range(200)) and order != list(range(200)) and ch.reordered > 50

    ch = FaultyChannel(LinkFaults(silent_after_s=1.0, pose_silent_after_s=0.5), rng)
    ch.submit(0.6, b"pose", is_pose=True)
    ch.submit(0.6, b"imu")
    ch.submit(1.0, b"late")
    assert ch.due(2.0) == [b"imu"] and ch.silenced == 2


def test_link_faults_validate():
    with pytest.raises(OptionsError, match="drop_fraction"):
        LinkFaults(drop_fraction=1.5)
    with pytest.raises(OptionsError, match="delay_s"):
        LinkFaults(delay_s=-1)
    assert LinkFaults().none and not LinkFaults(jitter_s=0.01).none


def test_udp_transport_loopback_learns_its_peer():
    server = UdpTransport(parse_link("udp:127.0.0.1:1"), binds=False)  # placeholder to get a free port
    port = server.sock.getsockname()[1]
    server.close()
    listener = UdpTransport(parse_link(f"udp:127.0.0.1:{port}"), binds=True)
    sender = UdpTransport(parse_link(f"udp:127.0.0.1:{port}"), binds=False)
    try:
        assert not listener.send(b"nobody yet")  # no peer learned
        assert sender.send(b"hello")
        got = []
        for _ in range(50):
            got += listener.receive(0.1)
            if got:
                break
        assert got == [b"hello"]
        assert listener.send(b"back")
        back = []
        for _ in range(50):
            back += sender.receive(0.1)
            if back:
                break
        assert back == [b"back"]
    finally:
        listener.close()
        sender.close()


def test_udp_transport_refuses_an_address_in_use():
    a = UdpTransport(parse_link("udp:127.0.0.1:1"), binds=False)
    port = a.sock.getsockname()[1]
    try:
        with pytest.raises(OptionsError, match="cannot use"):
            UdpTransport(parse_link(f"udp:127.0.0.1:{port}"), binds=True)
    finally:
        a.close()


# ---------------------------------------------------------------------- the simulated vehicle
def _hover_state(vehicle, z=1.0):
    arm = vehicle.arm_length_max_m
    return PlantState(
        position_m=np.array([0.0, 0.0, z]),
        velocity_mps=np.zeros(3),
        quaternion_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        body_rate_radps=np.zeros(3),
        rotor_speed_radps=np.full(4, vehicle.hover_rotor_speed_radps),
        arm_length_m=arm,
        arm_rate_mps=0.0,
        servo_angle_rad=float(vehicle.arm.dynamics.servo_angle_for(arm, 0.0, 0.0)) if vehicle.arm else 0.0,
    )


def _run(v, steps, setpoint=None):
    out = []
    for _ in range(steps):
        if setpoint is not None:
            v.handle(setpoint(v.time_s))
        out += v.step()
    return out


def test_sim_vehicle_offboard_needs_a_setpoint_stream_then_flies_and_fails_safe(morphing):
    s0 = _hover_state(morphing)
    v = SimVehicle(morphing, s0, SimVehicleOptions(duration_s=6.0, disturbance_mps2=0.0))
    hover = np.full(4, morphing.hover_rotor_speed_radps)
    sp = lambda t: ActuatorSetpoint(t, hover, s0.servo_angle_rad)
    # before any setpoint: OFFBOARD denied, the vehicle holds still but streams its sensors
    out = _run(v, 300)
    kinds = {type(e).__name__ for e, _ in out}
    assert {"ImuSample", "PoseMeasurement", "VehicleTelemetry", "Heartbeat"} <= kinds
    assert v.handle(set_offboard_command())[0].result == RESULT_DENIED
    # half a second of setpoints is not enough; a second is
    _run(v, 500, sp)
    assert v.handle(set_offboard_command())[0].result == RESULT_DENIED
    _run(v, 600, sp)
    assert v.handle(set_offboard_command())[0].result == RESULT_ACCEPTED
    assert v.lap_start_s is None
    assert v.handle(arm_command())[0].result == RESULT_ACCEPTED
    _run(v, 500, sp)
    assert v.lap_start_s is not None and not v.failsafe
    # the setpoints stop: failsafe after setpoint_timeout_s, a STATUSTEXT, the vehicle stays up and level
    out = _run(v, 2500)
    texts = [e for e, _ in out if isinstance(e, StatusText)]
    assert v.failsafe and len(texts) == 1 and "failsafe" in texts[0].text
    assert abs(v.failsafe_s - (v.lap_start_s + 0.5 + 0.5)) < 0.01  # last setpoint 0.5 s after lap start, + 0.5 s
    log = v.log()
    assert abs(log.position_m[-1, 2] - 1.0) < 0.3
    assert np.all(np.abs(quat_to_euler_zyx(log.quaternion_wxyz)[:, :2]) < 0.2)
    assert v.handle(set_offboard_command())[0].result == RESULT_DENIED  # no return to OFFBOARD


def test_sim_vehicle_options_validate():
    with pytest.raises(OptionsError, match="ideal"):
        SimVehicleOptions(sensors="ideal")
    with pytest.raises(OptionsError, match="dt_s"):
        SimVehicleOptions(dt_s=0.5)
    with pytest.raises(TypeError):
        SimVehicleOptions(bogus=1)


# ---------------------------------------------------------------------- across processes, over UDP
def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(port, queue):
    from morphquad.link.endpoint import EndpointOptions, serve_vehicle

    v = get_preset("morphing")
    vehicle = SimVehicle(v, _hover_state(v), SimVehicleOptions(duration_s=30.0, disturbance_mps2=0.0))
    opts = EndpointOptions(lap_s=1.5, timeout_s=20.0, downlink=LinkFaults(drop_fraction=0.1))
    queue.put(serve_vehicle(vehicle, parse_link(f"udp:127.0.0.1:{port}"), opts))


def test_sim_vehicle_endpoint_over_udp_in_another_process(morphing):
    """A bare companion here: hears the vehicle, streams hover setpoints, asks for OFFBOARD and
    arming, and gets a lap; the vehicle's report comes back from its process."""
    import multiprocessing as mp
    import time

    port = _free_port()
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_serve, args=(port, queue), daemon=True)
    comp = MavlinkCodec(ActuatorScaling.for_vehicle(morphing), vehicle_side=False)
    link = UdpTransport(parse_link(f"udp:127.0.0.1:{port}"), binds=True)
    proc.start()
    seen: dict[str, int] = {}
    acks = []
    hover = np.full(4, morphing.hover_rotor_speed_radps)
    servo = float(morphing.arm.dynamics.servo_angle_for(morphing.arm_length_max_m, 0.0, 0.0))
    try:
        t_end = time.monotonic() + 15.0
        start = None
        asked = -1.0
        last_t = 0.0
        while time.monotonic() < t_end:
            for data in link.receive(0.02):
                for ev in comp.decode(data):
                    seen[type(ev).__name__] = seen.get(type(ev).__name__, 0) + 1
                    if isinstance(ev, ImuSample):
                        last_t = ev.time_s
                    if isinstance(ev, CommandAck):
                        acks.append(ev)
            if "Heartbeat" in seen and start is None:
                start = time.monotonic()
            if start is not None:
                link.send(comp.encode(ActuatorSetpoint(last_t, hover, servo)))
                now = time.monotonic()
                done = {a.command for a in acks if a.result == RESULT_ACCEPTED} >= {176, 400}
                if not done and now - start > 1.3 and now - asked > 0.2:  # commands are resent until acknowledged
                    link.send(comp.encode(set_offboard_command()) + comp.encode(arm_command()))
                    asked = now
            if not proc.is_alive():
                break
        report = queue.get(timeout=20.0)
    finally:
        link.close()
        proc.join(timeout=5.0)
        if proc.is_alive():
            proc.terminate()
    assert {"ImuSample", "PoseMeasurement", "VehicleTelemetry", "Heartbeat"} <= set(seen)
    assert RESULT_ACCEPTED in [a.result for a in acks if a.command == 176]
    assert report.lap_start_s is not None and report.setpoints > 50
    assert 0.07 < report.dropped / report.submitted < 0.13
    assert abs(report.log.position_m[-1, 2] - 1.0) < 0.2  # hovered at hover speed for 1.5 s
