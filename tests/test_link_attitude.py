"""PX4 >= 1.14's offboard setpoints: SET_ATTITUDE_TARGET (attitude + normalised thrust) and the arm
servo by MAV_CMD_DO_SET_ACTUATOR, on the wire and through the simulated vehicle's own attitude and
rate loops (PX4's laws, :mod:`morphquad.link.autopilot`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from morphquad.link.autopilot import AutopilotGains, attitude_rate_setpoint
from morphquad.link.messages import (
    ATTITUDE_TYPE_MASK,
    CMD_SET_ACTUATOR,
    RESULT_ACCEPTED,
    ActuatorScaling,
    AttitudeSetpoint,
    CommandAck,
    ServoSetpoint,
    arm_command,
    set_offboard_command,
)
from morphquad.link.vehicle import SimVehicle, SimVehicleOptions
from morphquad.model.dynamics import PlantState
from morphquad.model.presets import get_preset
from morphquad.model.rotation import euler_zyx_to_quat, quat_to_euler_zyx


def _raw(data: bytes):
    """The MAVLink message as pymavlink parses it (what an autopilot reads)."""
    msgs = mav.MAVLink(None).parse_buffer(data)
    assert msgs is not None and len(msgs) == 1
    return msgs[0]


def test_attitude_setpoint_on_the_wire_is_px4s_attitude_and_thrust(codecs):
    veh, comp = codecs
    q = euler_zyx_to_quat(0.3, -0.2, 0.0)
    rates = np.array([1.0, -2.0, 0.5])
    data = comp.encode(AttitudeSetpoint(2.5, q, 0.4, rates))
    m = _raw(data)
    assert m.get_msgId() == mav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
    assert m.type_mask == ATTITUDE_TYPE_MASK == 7  # body rates ignored: attitude + thrust
    assert m.time_boot_ms == 2500 and m.thrust == pytest.approx(0.4)
    # NED/FRD on the wire: a roll to the right (FLU +x) is a roll to the right in FRD; pitch flips
    np.testing.assert_allclose(quat_to_euler_zyx(np.array(m.q))[:2], [0.3, 0.2], atol=1e-6)
    np.testing.assert_allclose([m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate], [1.0, 2.0, -0.5], rtol=1e-6)
    (got,) = veh.decode(data)
    assert abs(abs(float(got.quaternion_wxyz @ q)) - 1.0) < 1e-6
    np.testing.assert_allclose(got.body_rate_radps, rates, rtol=1e-6)


def test_servo_setpoint_is_do_set_actuator_and_acknowledged(morphing, codecs):
    veh, comp = codecs
    arm = morphing.arm
    angle = 0.75 * arm.servo_angle_min_rad + 0.25 * arm.servo_angle_max_rad
    m = _raw(comp.encode(ServoSetpoint(angle)))
    assert m.get_msgId() == mav.MAVLINK_MSG_ID_COMMAND_LONG and m.command == CMD_SET_ACTUATOR == 187
    assert m.param1 == pytest.approx(-0.5) and m.param7 == 0.0  # -1..1 over the angle range; index 0
    assert all(math.isnan(p) for p in (m.param2, m.param3, m.param4, m.param5, m.param6))  # other outputs kept
    (got,) = veh.decode(comp.encode(ServoSetpoint(angle)))
    assert isinstance(got, ServoSetpoint) and got.servo_angle_rad == pytest.approx(angle, abs=1e-6)


@given(st.floats(0.0, 1.0))
def test_normalised_thrust_is_linear_over_the_rotors_range(c):
    sc = ActuatorScaling.for_vehicle(get_preset("morphing"))
    lo, hi = 4 * sc.rotor_thrust_min_n, 4 * sc.rotor_thrust_max_n
    assert sc.thrust_from_normalised(c) == pytest.approx(lo + c * (hi - lo))
    assert sc.thrust_to_normalised(sc.thrust_from_normalised(c)) == pytest.approx(c, abs=1e-12)
    assert sc.thrust_to_normalised(lo - 1.0) == 0.0 and sc.thrust_to_normalised(hi + 1.0) == 1.0


def test_px4_attitude_law_analytic_cases():
    g = AutopilotGains()
    one = np.array([1.0, 0.0, 0.0, 0.0])
    roll = 0.2
    r = attitude_rate_setpoint(one, euler_zyx_to_quat(roll, 0.0, 0.0), g)
    np.testing.assert_allclose(r, [2 * math.sin(roll / 2) * g.attitude_p_per_s[0], 0, 0], atol=1e-12)
    # yaw: only the yaw weight's share of the error is taken, at the gain divided by that weight
    yaw = 0.5
    r = attitude_rate_setpoint(one, euler_zyx_to_quat(0.0, 0.0, yaw), g)
    w = g.yaw_weight
    np.testing.assert_allclose(r, [0, 0, 2 * math.sin(w * yaw / 2) * g.attitude_p_per_s[2] / w], atol=1e-12)
    # a large error is clipped to the rate limits
    r = attitude_rate_setpoint(one, euler_zyx_to_quat(3.0, 0.0, 0.0), g)
    assert r[0] == pytest.approx(g.rate_max_radps[0])


def _hover(vehicle, arm):
    return PlantState(
        position_m=np.array([0.0, 0.0, 1.0]),
        velocity_mps=np.zeros(3),
        quaternion_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        body_rate_radps=np.zeros(3),
        rotor_speed_radps=np.full(4, vehicle.hover_rotor_speed_radps),
        arm_length_m=arm,
        arm_rate_mps=0.0,
        servo_angle_rad=float(vehicle.arm.dynamics.servo_angle_for(arm, 0.0, 0.0)),
    )


def test_sim_vehicle_flies_attitude_setpoints_through_its_own_loops_and_moves_the_servo(morphing):
    """Hover, then a 15 deg roll: the vehicle's attitude loop settles on it (PX4's gains give it
    a time constant of 1 / MC_ROLL_P = 0.15 s); the servo setpoint moves the arm."""
    arm = morphing.arm
    v = SimVehicle(morphing, _hover(morphing, morphing.arm_length_max_m), SimVehicleOptions(disturbance_mps2=0.0))
    sc = ActuatorScaling.for_vehicle(morphing)
    hover = sc.thrust_to_normalised(morphing.weight_n)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(1100):  # > 1 s of setpoints before OFFBOARD
        v.handle(AttitudeSetpoint(v.time_s, level, hover))
        v.step()
    assert v.handle(set_offboard_command())[0].result == RESULT_ACCEPTED
    assert v.handle(arm_command())[0].result == RESULT_ACCEPTED
    tilted = euler_zyx_to_quat(math.radians(15.0), 0.0, 0.0)
    target = arm.servo_angle_min_rad
    assert v.handle(ServoSetpoint(target)) == [CommandAck(CMD_SET_ACTUATOR, RESULT_ACCEPTED)]
    for _ in range(600):  # 0.6 s
        v.handle(AttitudeSetpoint(v.time_s, tilted, hover / math.cos(math.radians(15.0))))
        v.step()
    log = v.log()
    roll = np.degrees(quat_to_euler_zyx(log.quaternion_wxyz)[:, 0])
    assert abs(roll[-1] - 15.0) < 1.0 and roll.max() < 15.0 * 1.3  # settled, overshoot bounded
    assert abs(roll[150] - 15.0 * (1 - math.exp(-1))) < 6.0  # about one time constant in
    assert not v.failsafe and log.servo_angle_rad[-1] == pytest.approx(target, abs=1e-3)
