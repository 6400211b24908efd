"""What crosses the link, as typed events, and their MAVLink 2 encoding (``pymavlink``, common set).

Every event is in morphquad's frames and units (world z-up, body FLU, SI); the conversion to
MAVLink's NED / FRD happens here and only here, through :mod:`morphquad.link.frames`.

============================ ============================== ====================================
event                        MAVLink message                on the wire
============================ ============================== ====================================
:class:`ImuSample`           HIGHRES_IMU (105)              FRD gyro rad/s, specific force m/s^2
pose (``PoseMeasurement``)   ODOMETRY (331) or              NED position, FRD->NED quaternion,
                             ATT_POS_MOCAP (138)            ``time_usec`` = when it was taken
:class:`VehicleTelemetry`    DEBUG_FLOAT_ARRAY (350)        name ``morph``: rotor speeds rad/s
                                                            (4), arm length m, servo angle rad
:class:`AttitudeSetpoint`    SET_ATTITUDE_TARGET (82)       FRD->NED quaternion, collective
                                                            thrust 0..1 over the rotors' thrust
                                                            range, the body rates (FRD) with
                                                            ``type_mask`` 7: PX4 >= 1.14 reads
                                                            the attitude and the thrust only
:class:`ServoSetpoint`       COMMAND_LONG (76)              the arm servo -1..1 over its angle
                             MAV_CMD_DO_SET_ACTUATOR (187)  range as param 1 (PX4's output
                                                            function "Peripheral via Actuator
                                                            Set 1"), params 2-6 NaN, index 0
:class:`ActuatorSetpoint`    SET_ACTUATOR_CONTROL_TARGET    group 0 through a pass-through
                             (139)                          mixer: controls 0-3 the rotors
                                                            (0..1 over the rotor-speed range),
                                                            control 4 the arm servo (-1..1);
                                                            PX4 < 1.14 and other autopilots only
:class:`GateUpdate`          DEBUG_FLOAT_ARRAY (350)        name ``gate``, ``array_id`` = gate
                                                            index (0-based), data[0:3] the new
                                                            NED centre (m; orientation kept)
:class:`Heartbeat`           HEARTBEAT (0)                  armed flag, PX4 custom mode
:class:`CommandRequest`      COMMAND_LONG (76)              DO_SET_MODE (offboard), ARM_DISARM
:class:`CommandAck`          COMMAND_ACK (77)
:class:`StatusText`          STATUSTEXT (253)
============================ ============================== ====================================

Time stamps are the vehicle's clock in microseconds (``time_usec``; ``time_boot_ms`` for
SET_ATTITUDE_TARGET), read as seconds here.

PX4 removed SET_ACTUATOR_CONTROL_TARGET with its mixers in v1.14 (PX4-Autopilot PR 20837, the
control allocator replaced them); its offboard mode takes SET_ATTITUDE_TARGET as attitude +
thrust or as body rates + thrust (with an attitude it ignores the roll and pitch rates and reads
the yaw rate as a feed-forward, ``mavlink_receiver.cpp``), and MAV_CMD_DO_SET_ACTUATOR drives the
outputs given the functions "Peripheral via Actuator Set 1..6" (index 0 only).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from morphquad.link import framing
from morphquad.link.frames import quat_tuple_to_ned_frd, vec_tuple_body_frd, vec_tuple_world_ned
from morphquad.model.params import VehicleParams
from morphquad.sim.sensors import PoseMeasurement

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as _mav

PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
"""PX4's main mode number of OFFBOARD (``custom_mode = 6 << 16`` in HEARTBEAT)."""
PX4_OFFBOARD_CUSTOM_MODE = PX4_CUSTOM_MAIN_MODE_OFFBOARD << 16
CMD_SET_MODE = _mav.MAV_CMD_DO_SET_MODE
CMD_ARM_DISARM = _mav.MAV_CMD_COMPONENT_ARM_DISARM
CMD_SET_ACTUATOR = getattr(_mav, "MAV_CMD_DO_SET_ACTUATOR", 187)
"""MAV_CMD_DO_SET_ACTUATOR (187 in MAVLink's common.xml); pymavlink names it only from 2.4.50,
so older releases (the floor in pyproject) encode the same number in COMMAND_LONG."""
ATTITUDE_TYPE_MASK = (
    _mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | _mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | _mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
"""SET_ATTITUDE_TARGET's type mask: attitude and thrust (PX4's supported combination), rates ignored."""
RESULT_ACCEPTED = _mav.MAV_RESULT_ACCEPTED
RESULT_DENIED = _mav.MAV_RESULT_DENIED
_NAN = float("nan")
_COV = [_NAN] + [0.0] * 20
_IMU_FIELDS = 0b111111  # xacc..zgyro updated


@dataclass(frozen=True)
class ImuSample:
    """One IMU sample: the mean body rate and specific force over the last step (body FLU)."""

    time_s: float
    gyro_radps: np.ndarray
    accel_mps2: np.ndarray


@dataclass(frozen=True)
class VehicleTelemetry:
    """Rotor telemetry (ESC rpm), arm encoder and servo feedback at ``time_s``."""

    time_s: float
    rotor_speed_radps: np.ndarray
    arm_length_m: float
    servo_angle_rad: float


@dataclass(frozen=True)
class ActuatorSetpoint:
    """Rotor speeds (4,) rad/s and the arm servo angle rad to hold from ``time_s`` (vehicle clock)."""

    time_s: float
    rotor_speed_radps: np.ndarray
    servo_angle_rad: float


@dataclass(frozen=True)
class AttitudeSetpoint:
    """Attitude (body FLU -> world, ``[w, x, y, z]``), collective thrust normalised over the
    rotors' thrust range (:meth:`ActuatorScaling.thrust_to_normalised`) and the body rates there
    (FLU, rad/s: carried for the record; the type mask tells the autopilot to ignore them)."""

    time_s: float
    quaternion_wxyz: np.ndarray
    thrust_normalised: float
    body_rate_radps: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class ServoSetpoint:
    """The arm servo angle (rad) to hold, sent as MAV_CMD_DO_SET_ACTUATOR."""

    servo_angle_rad: float


@dataclass(frozen=True)
class GateUpdate:
    """Gate ``gate_index`` (0-based waypoint index) now has its centre at ``center_m`` (world)."""

    time_s: float
    gate_index: int
    center_m: np.ndarray


@dataclass(frozen=True)
class Heartbeat:
    """A HEARTBEAT: who sent it, and (from a vehicle) whether it is armed and in OFFBOARD."""

    system_id: int
    from_vehicle: bool
    armed: bool
    offboard: bool


@dataclass(frozen=True)
class CommandRequest:
    """A COMMAND_LONG: ``command`` (MAV_CMD) with its seven parameters."""

    command: int
    params: tuple[float, ...]


@dataclass(frozen=True)
class CommandAck:
    """A COMMAND_ACK: ``result`` is a MAV_RESULT (0 accepted)."""

    command: int
    result: int


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT (``severity`` a MAV_SEVERITY, 2 critical .. 6 info)."""

    severity: int
    text: str


@dataclass(frozen=True)
class ActuatorScaling:
    """How rotor speeds and the servo angle map to MAVLink's normalised actuator controls.

    Rotors: ``(w - w_min) / (w_max - w_min)`` in 0..1 (linear in speed: with zero idle speed
    thrust is quadratic in the command, PX4's ``THR_MDL_FAC = 1``).
    Servo: ``2 (a - a_min) / (a_max - a_min) - 1`` in -1..1 (a rigid vehicle sends 0).
    Collective thrust: ``(T / 4 - f_min) / (f_max - f_min)`` in 0..1, linear over the rotors'
    thrust range (the autopilot's thrust curve, ``THR_MDL_FAC``, set so that it is linear).
    """

    rotor_speed_min_radps: float
    rotor_speed_max_radps: float
    servo_angle_min_rad: float
    servo_angle_max_rad: float
    rotor_thrust_min_n: float
    rotor_thrust_max_n: float

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams) -> ActuatorScaling:
        arm = vehicle.arm
        lo, hi = (0.0, 1.0) if arm is None else (arm.servo_angle_min_rad, arm.servo_angle_max_rad)
        return cls(
            vehicle.rotor_speed_min_radps,
            vehicle.rotor_speed_max_radps,
            lo,
            hi,
            vehicle.rotor_thrust_min_n,
            vehicle.rotor_thrust_max_n,
        )

    def thrust_to_normalised(self, thrust_n: float) -> float:
        span = self.rotor_thrust_max_n - self.rotor_thrust_min_n
        return min(max((0.25 * thrust_n - self.rotor_thrust_min_n) / span, 0.0), 1.0)

    def thrust_from_normalised(self, c: float) -> float:
        span = self.rotor_thrust_max_n - self.rotor_thrust_min_n
        return 4.0 * (self.rotor_thrust_min_n + min(max(c, 0.0), 1.0) * span)

    def rotor_to_control(self, w: float) -> float:
        return min(
            max((w - self.rotor_speed_min_radps) / (self.rotor_speed_max_radps - self.rotor_speed_min_radps), 0.0), 1.0
        )

    def control_to_rotor(self, u: float) -> float:
        return self.rotor_speed_min_radps + min(max(u, 0.0), 1.0) * (
            self.rotor_speed_max_radps - self.rotor_speed_min_radps
        )

    def servo_to_control(self, a: float) -> float:
        span = self.servo_angle_max_rad - self.servo_angle_min_rad
        return min(max(2.0 * (a - self.servo_angle_min_rad) / span - 1.0, -1.0), 1.0)

    def control_to_servo(self, u: float) -> float:
        span = self.servo_angle_max_rad - self.servo_angle_min_rad
        return self.servo_angle_min_rad + 0.5 * (min(max(u, -1.0), 1.0) + 1.0) * span


Event = (
    ImuSample
    | PoseMeasurement
    | VehicleTelemetry
    | ActuatorSetpoint
    | AttitudeSetpoint
    | ServoSetpoint
    | GateUpdate
    | Heartbeat
    | CommandRequest
    | CommandAck
    | StatusText
)


_IMU = _mav.MAVLink_highres_imu_message
_ACT = _mav.MAVLink_set_actuator_control_target_message
_IMU_REST = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # mag, pressures, altitude, temperature: not sent


def _usec(t: float) -> int:
    return max(int(round(t * 1e6)), 0)


class MavlinkCodec:
    """Encode events to MAVLink 2 packets and decode packets to events (one per side of the link).

    Parameters
    ----------
    scaling : ActuatorScaling
    vehicle_side : bool
        True for the vehicle's end (system 1, component autopilot), False for the companion
        (system 1, component onboard computer: PX4's offboard convention).
    pose_message : str
        ``"odometry"`` (default) or ``"mocap"`` (ATT_POS_MOCAP) for the poses this side encodes;
        both are decoded.
    """

    def __init__(self, scaling: ActuatorScaling, *, vehicle_side: bool, pose_message: str = "odometry"):
        self.scaling = scaling
        self.vehicle_side = vehicle_side
        comp = _mav.MAV_COMP_ID_AUTOPILOT1 if vehicle_side else _mav.MAV_COMP_ID_ONBOARD_COMPUTER
        self._tx = _mav.MAVLink(None, srcSystem=1, srcComponent=comp)
        self._rx = _mav.MAVLink(None, srcSystem=1, srcComponent=comp)
        self._rx.robust_parsing = True
        if pose_message not in ("odometry", "mocap"):
            raise ValueError(f"pose_message must be 'odometry' or 'mocap', got {pose_message!r}")
        self.pose_message = pose_message
        self.bad_packets = 0
        self.ignored_packets = 0
        self._armed = False
        self._offboard = False

    def set_vehicle_state(self, *, armed: bool, offboard: bool) -> None:
        """What this side's heartbeats say (vehicle side)."""
        self._armed, self._offboard = armed, offboard

    # ------------------------------------------------------------------ encoding
    def encode(self, event: Event) -> bytes:
        """One MAVLink 2 packet for ``event`` (the IMU sample and the actuator setpoint of every
        tick packed directly, :mod:`morphquad.link.framing`: the same bytes)."""
        if isinstance(event, ImuSample):
            g, a = event.gyro_radps, event.accel_mps2
            acc = vec_tuple_body_frd(float(a[0]), float(a[1]), float(a[2]))
            gyro = vec_tuple_body_frd(float(g[0]), float(g[1]), float(g[2]))
            return framing.pack(self._tx, _IMU, _usec(event.time_s), *acc, *gyro, *_IMU_REST, _IMU_FIELDS, 0)
        if isinstance(event, ActuatorSetpoint):
            s, w = self.scaling, event.rotor_speed_radps
            controls = [s.rotor_to_control(float(w[j])) for j in range(4)]
            servo = s.servo_to_control(float(event.servo_angle_rad))
            rest = (0.0, 0.0, 0.0, 0, 1, _mav.MAV_COMP_ID_AUTOPILOT1)  # unused controls, group 0, the autopilot
            return framing.pack(self._tx, _ACT, _usec(event.time_s), *controls, servo, *rest)
        return self._message(event).pack(self._tx)

    def _message(self, e: Event) -> Any:
        tx = self._tx
        s = self.scaling
        if isinstance(e, PoseMeasurement):
            p, q = e.position_m, e.quaternion_wxyz
            x, y, z = vec_tuple_world_ned(float(p[0]), float(p[1]), float(p[2]))
            qn = list(quat_tuple_to_ned_frd(float(q[0]), float(q[1]), float(q[2]), float(q[3])))
            if self.pose_message == "mocap":
                return tx.att_pos_mocap_encode(_usec(e.stamp_s), qn, x, y, z, _COV)
            return tx.odometry_encode(
                _usec(e.stamp_s),
                _mav.MAV_FRAME_LOCAL_NED,
                _mav.MAV_FRAME_BODY_FRD,
                x,
                y,
                z,
                qn,
                _NAN,
                _NAN,
                _NAN,
                _NAN,
                _NAN,
                _NAN,
                _COV,
                _COV,
                0,
                _mav.MAV_ESTIMATOR_TYPE_MOCAP,
                100,
            )
        if isinstance(e, VehicleTelemetry):
            w = e.rotor_speed_radps
            data = [float(w[0]), float(w[1]), float(w[2]), float(w[3]), e.arm_length_m, e.servo_angle_rad] + [0.0] * 52
            return tx.debug_float_array_encode(_usec(e.time_s), b"morph", 0, data)
        if isinstance(e, GateUpdate):
            c = e.center_m
            x, y, z = vec_tuple_world_ned(float(c[0]), float(c[1]), float(c[2]))
            return tx.debug_float_array_encode(_usec(e.time_s), b"gate", int(e.gate_index), [x, y, z] + [0.0] * 55)
        if isinstance(e, AttitudeSetpoint):
            q, w = e.quaternion_wxyz, e.body_rate_radps
            qn = list(quat_tuple_to_ned_frd(float(q[0]), float(q[1]), float(q[2]), float(q[3])))
            r = vec_tuple_body_frd(float(w[0]), float(w[1]), float(w[2]))
            return tx.set_attitude_target_encode(
                int(round(e.time_s * 1e3)),
                1,
                _mav.MAV_COMP_ID_AUTOPILOT1,
                ATTITUDE_TYPE_MASK,
                qn,
                *r,
                e.thrust_normalised,
            )
        if isinstance(e, ServoSetpoint):
            u = s.servo_to_control(float(e.servo_angle_rad))
            return tx.command_long_encode(
                1, _mav.MAV_COMP_ID_AUTOPILOT1, CMD_SET_ACTUATOR, 0, u, _NAN, _NAN, _NAN, _NAN, _NAN, 0.0
            )
        if isinstance(e, Heartbeat):
            if self.vehicle_side:
                base = _mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (_mav.MAV_MODE_FLAG_SAFETY_ARMED if e.armed else 0)
                custom = PX4_OFFBOARD_CUSTOM_MODE if e.offboard else 0
                return tx.heartbeat_encode(
                    _mav.MAV_TYPE_QUADROTOR, _mav.MAV_AUTOPILOT_PX4, base, custom, _mav.MAV_STATE_ACTIVE
                )
            return tx.heartbeat_encode(
                _mav.MAV_TYPE_ONBOARD_CONTROLLER, _mav.MAV_AUTOPILOT_INVALID, 0, 0, _mav.MAV_STATE_ACTIVE
            )
        if isinstance(e, CommandRequest):
            seven = (tuple(e.params) + (0.0,) * 7)[:7]
            return tx.command_long_encode(1, _mav.MAV_COMP_ID_AUTOPILOT1, e.command, 0, *seven)
        if isinstance(e, CommandAck):
            return tx.command_ack_encode(e.command, e.result)
        if isinstance(e, StatusText):
            return tx.statustext_encode(e.severity, e.text.encode("ascii", "replace")[:50])
        raise TypeError(f"cannot encode {type(e).__name__}")

    def heartbeat(self) -> bytes:
        """This side's HEARTBEAT packet."""
        return self.encode(Heartbeat(1, self.vehicle_side, self._armed, self._offboard))

    # ------------------------------------------------------------------ decoding
    def decode(self, data: bytes) -> list[Event]:
        """The events in ``data`` (one datagram, any number of packets).  Packets that fail the
        CRC are counted in ``bad_packets``; messages outside the set above in ``ignored_packets``."""
        frames = framing.split(data)
        if frames is not None:  # whole, good frames: each decoded on its own, IMU samples directly
            out: list[Event] = []
            for mid, frame in frames:
                ev = self._imu(frame) if mid == _IMU.id else self._event(self._rx.decode(bytearray(frame)))
                if ev is not None:
                    out.append(ev)
            return out
        try:
            msgs = self._rx.parse_buffer(data) or []
        except Exception:  # pymavlink raises its own MAVError on malformed input
            self.bad_packets += 1
            return []
        return [ev for ev in map(self._event, msgs) if ev is not None]

    @staticmethod
    def _imu(frame: bytes) -> ImuSample:
        """HIGHRES_IMU's sample, as :meth:`_event` reads it from pymavlink's message."""
        f = framing.fields(_IMU, frame)
        return ImuSample(
            f[0] * 1e-6, np.array(vec_tuple_body_frd(f[4], f[5], f[6])), np.array(vec_tuple_body_frd(f[1], f[2], f[3]))
        )

    def _event(self, m: Any) -> Event | None:
        mid = m.get_msgId()
        s = self.scaling
        if mid < 0:
            self.bad_packets += 1
            return None
        if mid == _mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            return ImuSample(
                m.time_usec * 1e-6,
                np.array(vec_tuple_body_frd(m.xgyro, m.ygyro, m.zgyro)),
                np.array(vec_tuple_body_frd(m.xacc, m.yacc, m.zacc)),
            )
        if mid == _mav.MAVLINK_MSG_ID_ODOMETRY or mid == _mav.MAVLINK_MSG_ID_ATT_POS_MOCAP:
            q = m.q
            return PoseMeasurement(
                m.time_usec * 1e-6,
                np.array(vec_tuple_world_ned(m.x, m.y, m.z)),
                _unit(quat_tuple_to_ned_frd(q[0], q[1], q[2], q[3])),
            )
        if mid == _mav.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY:
            name = m.name if isinstance(m.name, str) else m.name.decode("ascii", "replace")
            d = m.data
            if name == "morph":
                return VehicleTelemetry(m.time_usec * 1e-6, np.array(d[0:4], dtype=float), float(d[4]), float(d[5]))
            if name == "gate":
                return GateUpdate(m.time_usec * 1e-6, int(m.array_id), np.array(vec_tuple_world_ned(d[0], d[1], d[2])))
        elif mid == _mav.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET:
            c = m.controls
            return ActuatorSetpoint(
                m.time_usec * 1e-6, np.array([s.control_to_rotor(c[j]) for j in range(4)]), s.control_to_servo(c[4])
            )
        elif mid == _mav.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
            q = m.q
            rates = np.array(vec_tuple_body_frd(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate))
            return AttitudeSetpoint(
                m.time_boot_ms * 1e-3, _unit(quat_tuple_to_ned_frd(q[0], q[1], q[2], q[3])), m.thrust, rates
            )
        elif mid == _mav.MAVLINK_MSG_ID_HEARTBEAT:
            vehicle = m.type != _mav.MAV_TYPE_ONBOARD_CONTROLLER and m.autopilot != _mav.MAV_AUTOPILOT_INVALID
            return Heartbeat(
                m.get_srcSystem(),
                vehicle,
                bool(m.base_mode & _mav.MAV_MODE_FLAG_SAFETY_ARMED),
                (m.custom_mode >> 16) & 0xFF == PX4_CUSTOM_MAIN_MODE_OFFBOARD,
            )
        elif mid == _mav.MAVLINK_MSG_ID_COMMAND_LONG:
            if m.command == CMD_SET_ACTUATOR and int(round(m.param7)) == 0 and math.isfinite(m.param1):
                return ServoSetpoint(s.control_to_servo(m.param1))
            return CommandRequest(m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7))
        elif mid == _mav.MAVLINK_MSG_ID_COMMAND_ACK:
            return CommandAck(m.command, m.result)
        elif mid == _mav.MAVLINK_MSG_ID_STATUSTEXT:
            text = m.text if isinstance(m.text, str) else m.text.decode("ascii", "replace")
            return StatusText(m.severity, text.rstrip("\x00"))
        self.ignored_packets += 1
        return None


def _unit(q: tuple[float, float, float, float]) -> np.ndarray:
    """The quaternion renormalised (the wire carries float32) with ``w >= 0``."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[0] < 0 else 1.0
    return np.array(q) * (sign / n)


def set_offboard_command() -> CommandRequest:
    """MAV_CMD_DO_SET_MODE to PX4's OFFBOARD (custom main mode 6)."""
    return CommandRequest(
        CMD_SET_MODE, (float(_mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(PX4_CUSTOM_MAIN_MODE_OFFBOARD))
    )


def arm_command(arm: bool = True) -> CommandRequest:
    """MAV_CMD_COMPONENT_ARM_DISARM."""
    return CommandRequest(CMD_ARM_DISARM, (1.0 if arm else 0.0,))
