"""The simulated vehicle behind the link: our plant and sensors with a PX4-like offboard front end.

:class:`SimVehicle` is stepped once per plant step (``dt_s``, default 1 ms) and speaks only
link events (:mod:`morphquad.link.messages`), as an autopilot would:

* **before the lap** it holds its start state (an ideal position hold: the plant is not
  integrated) while its sensors stream: HIGHRES_IMU every step, the pose at the sensor's rate
  after its latency, the rotor / arm telemetry at ``telemetry_rate_hz``, a HEARTBEAT every
  second;
* **OFFBOARD** (MAV_CMD_DO_SET_MODE, custom main mode 6) is accepted only after actuator
  setpoints have streamed for ``offboard_warmup_s`` at more than 2 Hz (PX4's proof of life),
  **arming** (MAV_CMD_COMPONENT_ARM_DISARM) at any time; each command is answered by a
  COMMAND_ACK.  The lap starts (``lap_start_s``) at the first step that is both armed and in
  OFFBOARD;
* **in the lap** the plant integrates with the latest setpoint: an attitude setpoint
  (SET_ATTITUDE_TARGET, what PX4 >= 1.14 takes) goes through the vehicle's own attitude and rate
  loops (:mod:`morphquad.link.autopilot`, PX4's controllers) to rotor speeds, with the arm servo
  from the latest MAV_CMD_DO_SET_ACTUATOR; an actuator setpoint (SET_ACTUATOR_CONTROL_TARGET)
  sets the rotor speeds and the servo directly.  Rotor speeds are clipped to their range, the
  servo moves within its rate and angle limits, exactly as :class:`~morphquad.sim.simulator.Simulator`;
* **failsafe**: when no setpoint has arrived for ``setpoint_timeout_s`` (PX4's
  ``COM_OF_LOSS_T``), or the companion switches it to another mode (PX4's AUTO.LOITER, say),
  the vehicle leaves OFFBOARD and holds itself level at its heading with its own attitude loop,
  the thrust damping its climb rate, says so in a STATUSTEXT, and never returns to OFFBOARD in
  that flight.

Everything random (the disturbance, the sensor noise) comes from the generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import OptionsError
from morphquad.link.autopilot import AttitudeRateController, AutopilotGains
from morphquad.link.messages import (
    CMD_ARM_DISARM,
    CMD_SET_ACTUATOR,
    CMD_SET_MODE,
    PX4_CUSTOM_MAIN_MODE_OFFBOARD,
    RESULT_ACCEPTED,
    RESULT_DENIED,
    ActuatorScaling,
    ActuatorSetpoint,
    AttitudeSetpoint,
    CommandAck,
    CommandRequest,
    Event,
    Heartbeat,
    ImuSample,
    ServoSetpoint,
    StatusText,
    VehicleTelemetry,
)
from morphquad.model.dynamics import PlantState, imu_truth, rk4_step
from morphquad.model.packing import pack_vehicle
from morphquad.model.params import VehicleParams
from morphquad.sim.disturbance import UniformDisturbance, draw_disturbance
from morphquad.sim.log import SimLog
from morphquad.sim.sensors import SensorStream, SensorSuite, sensor_preset


@dataclass(frozen=True, kw_only=True)
class SimVehicleOptions:
    """Options of :class:`SimVehicle` (documented defaults; unknown keywords raise).

    Parameters
    ----------
    sensors : SensorSuite or str
        Preset name or suite (default ``mocap``; ``ideal`` is not a link sensor set and is refused).
    dt_s : float
        Plant and IMU step (default 0.001 s).
    telemetry_rate_hz : float
        Rotor / arm telemetry rate (default 250 Hz).
    offboard_warmup_s : float
        Setpoints must have streamed this long before OFFBOARD is accepted (default 1 s, PX4's).
    setpoint_timeout_s : float
        No setpoint for this long in OFFBOARD: the vehicle's failsafe (default 0.5 s).
    disturbance_mps2 : float
        The paper's uniform random acceleration disturbance (default 0.01, as ``FlightOptions``).
    duration_s : float
        Longest flight the sensor streams are drawn for (default 120 s, hold included).
    autopilot : AutopilotGains
        The vehicle's own attitude and rate loops (default: PX4's, :mod:`morphquad.link.autopilot`).
    """

    sensors: SensorSuite | str = "mocap"
    dt_s: float = 0.001
    telemetry_rate_hz: float = 250.0
    offboard_warmup_s: float = 1.0
    setpoint_timeout_s: float = 0.5
    disturbance_mps2: float = 0.01
    duration_s: float = 120.0
    autopilot: AutopilotGains = field(default_factory=AutopilotGains)

    def __post_init__(self) -> None:
        if isinstance(self.sensors, str):
            object.__setattr__(self, "sensors", sensor_preset(self.sensors))
        if self.suite.ideal:
            raise OptionsError(
                "sim vehicle: the 'ideal' sensor preset has no measurements to send; use mocap or onboard"
            )
        checks = {
            "dt_s": (1e-4, 0.01),
            "telemetry_rate_hz": (1.0, 1000.0),
            "offboard_warmup_s": (0.0, 10.0),
            "setpoint_timeout_s": (0.01, 10.0),
            "disturbance_mps2": (0.0, 50.0),
            "duration_s": (0.01, 3600.0),
        }
        if not isinstance(self.autopilot, AutopilotGains):
            raise OptionsError(f"sim vehicle: autopilot must be AutopilotGains, got {type(self.autopilot).__name__}")
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise OptionsError(f"sim vehicle: {name} must be in [{lo}, {hi}], got {v!r}")

    @property
    def suite(self) -> SensorSuite:
        assert isinstance(self.sensors, SensorSuite)
        return self.sensors


@dataclass
class VehicleRecord:
    """What happened on board (lists appended per step; see :meth:`SimVehicle.log`)."""

    states: list = field(default_factory=list)
    servo: list = field(default_factory=list)
    rotor_cmd: list = field(default_factory=list)
    servo_cmd: list = field(default_factory=list)
    disturbance: list = field(default_factory=list)
    events: list = field(default_factory=list)  # (time_s, text)


class SimVehicle:
    """The plant, its sensors and the offboard state machine (module docstring).

    Parameters
    ----------
    plant : VehicleParams
    initial_state : PlantState
        Where the vehicle holds before the lap.
    options : SimVehicleOptions, optional
    seed : int
        Seed of the sensor noise and the disturbance (independent streams; default 0).
    """

    def __init__(
        self,
        plant: VehicleParams,
        initial_state: PlantState,
        options: SimVehicleOptions | None = None,
        seed: int = 0,
    ):
        self.plant = plant
        self.options = o = options or SimVehicleOptions()
        sens_rng, dist_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
        self.dt = o.dt_s
        self.steps_max = int(round(o.duration_s / o.dt_s))
        self.sensors = SensorStream(o.suite, self.steps_max, o.dt_s, sens_rng)
        dist = UniformDisturbance(amplitude_mps2=o.disturbance_mps2) if o.disturbance_mps2 > 0 else None
        self._dist = None if dist is None else draw_disturbance(dist, np.arange(self.steps_max) * o.dt_s, dist_rng)
        self._consts = pack_vehicle(plant)
        self.x = initial_state.to_vector()
        self.alpha = float(initial_state.servo_angle_rad)
        self._servo_lo, self._servo_hi = plant.servo_range_rad  # servo saturation, as the Simulator
        self.k = 0
        self._imu: np.ndarray | None = None
        self._tele_every = max(1, int(round(1.0 / (o.telemetry_rate_hz * o.dt_s))))
        self._hb_every = int(round(1.0 / o.dt_s))
        self.armed = False
        self.offboard = False
        self.failsafe = False
        self.lap_start_s: float | None = None
        self.failsafe_s: float | None = None
        self._setpoint: ActuatorSetpoint | AttitudeSetpoint | None = None
        self._servo_target = self.alpha
        self._scaling = ActuatorScaling.for_vehicle(plant)
        self._autopilot = AttitudeRateController(plant, o.dt_s, o.autopilot)
        self._autopilot_on = False
        self._gyro = np.zeros(3)  # the IMU's gyro of the current step (what the autopilot reads)
        self._last_setpoint_s = -math.inf
        self._stream_since_s: float | None = None
        self.setpoints_received = 0
        self.record = VehicleRecord()
        self._hold_cmd = np.full(4, plant.hover_rotor_speed_radps)

    def warm_up(self) -> None:
        """Load (or compile) the kernels a step uses, so that the first real-time steps are not late."""
        rk4_step(self.x, self._hold_cmd, self.alpha, np.zeros(3), self._consts, self.dt)
        imu_truth(self.x, self.x, self.dt, GRAVITY_MPS2)
        AttitudeRateController(self.plant, self.dt).step(
            self.x[6:10], np.zeros(3), self.x[6:10], 1.0, float(self.x[17])
        )

    # ------------------------------------------------------------------ input
    @property
    def time_s(self) -> float:
        return self.k * self.dt

    def handle(self, event: Event) -> list[Event]:
        """Take one event from the link; returns the replies (COMMAND_ACK, STATUSTEXT)."""
        t = self.time_s
        if isinstance(event, ServoSetpoint):
            self._servo_target = float(event.servo_angle_rad)
            return [CommandAck(CMD_SET_ACTUATOR, RESULT_ACCEPTED)]
        if isinstance(event, (ActuatorSetpoint, AttitudeSetpoint)):
            if self._stream_since_s is None or t - self._last_setpoint_s > 0.5:  # > 2 Hz, else the stream restarts
                self._stream_since_s = t
            self._setpoint = event
            self._last_setpoint_s = t
            self.setpoints_received += 1
            return []
        if isinstance(event, CommandRequest):
            return [self._command(event)]
        return []

    def _command(self, c: CommandRequest) -> CommandAck:
        t = self.time_s
        if c.command == CMD_ARM_DISARM:
            self.armed = c.params[0] >= 0.5
            return CommandAck(c.command, RESULT_ACCEPTED)
        if c.command == CMD_SET_MODE and int(round(c.params[1])) != PX4_CUSTOM_MAIN_MODE_OFFBOARD:
            if self.offboard and not self.failsafe:  # another mode (PX4's hold): the vehicle flies itself
                self._engage_failsafe(t, "companion asked for the vehicle's hold")
            return CommandAck(c.command, RESULT_ACCEPTED)
        if c.command == CMD_SET_MODE:
            streaming = (
                self._stream_since_s is not None
                and t - self._last_setpoint_s <= 0.5
                and t - self._stream_since_s >= self.options.offboard_warmup_s
            )
            if self.failsafe or not streaming:
                return CommandAck(c.command, RESULT_DENIED)
            self.offboard = True
            return CommandAck(c.command, RESULT_ACCEPTED)
        return CommandAck(c.command, RESULT_DENIED)

    # ------------------------------------------------------------------ one step
    def step(self) -> list[tuple[Event, bool]]:
        """Advance one plant step; returns what the vehicle sends now as ``(event, is_pose)``
        (:meth:`sense` then :meth:`advance`)."""
        out = self.sense()
        self.advance()
        return out

    def sense(self) -> list[tuple[Event, bool]]:
        """What the sensors deliver at this step (the plant does not move): ``(event, is_pose)``."""
        k, t, x = self.k, self.time_s, self.x
        if k >= self.steps_max:
            raise OptionsError(f"sim vehicle: flight longer than duration_s = {self.options.duration_s} s")
        out: list[tuple[Event, bool]] = []
        s = self.sensors
        if s.pose_due(k):
            s.take_pose(k, x[0:3].copy(), x[6:10].copy())
        for pose in s.delivered(k):
            out.append((pose, True))
        if self._imu is not None:
            gyro = self._imu[:3] + s.gyro_bias[k] + s.gyro_noise[k]
            acc = self._imu[3:] + s.accel_bias[k] + s.accel_noise[k]
            self._gyro = gyro
            out.append((ImuSample(t, gyro, acc), False))
        if k % self._tele_every == 0:
            tele = VehicleTelemetry(t, x[13:17] + s.rotor_noise[k], float(x[17]) + float(s.arm_noise[k]), self.alpha)
            out.append((tele, False))
        if k % self._hb_every == 0:
            out.append((Heartbeat(1, True, self.armed, self.offboard), False))
        out.extend((ev, False) for ev in self._mode_step(t))
        return out

    def advance(self) -> None:
        """Integrate this step with the command held now, to the next step."""
        x = self.x
        cmd, servo = self._command_now(x)
        x_new = self._advance(x, cmd, servo)
        self._imu = imu_truth(x, x_new, self.dt, GRAVITY_MPS2)
        self.x = x_new
        self.k += 1

    def _mode_step(self, t: float) -> list[Event]:
        """Start the lap, or engage the failsafe (module docstring)."""
        if self.lap_start_s is None and self.armed and self.offboard:
            self.lap_start_s = t
            self.record.events.append((t, "lap started (armed, OFFBOARD)"))
        if self.offboard and not self.failsafe and t - self._last_setpoint_s > self.options.setpoint_timeout_s:
            return [self._engage_failsafe(t, f"no setpoint for {t - self._last_setpoint_s:.2f} s")]
        return []

    def _engage_failsafe(self, t: float, why: str) -> StatusText:
        self.failsafe = True
        self.offboard = False
        self.failsafe_s = t
        text = f"failsafe: {why}, holding level"
        self.record.events.append((t, text))
        return StatusText(2, text)

    def _command_now(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        p = self.plant
        if self.failsafe:
            return self._hold(x), self.alpha
        if self.lap_start_s is None or self._setpoint is None:
            return self._hold_cmd, self.alpha
        sp = self._setpoint
        if isinstance(sp, AttitudeSetpoint):
            thrust = self._scaling.thrust_from_normalised(float(sp.thrust_normalised))
            return self._attitude_loop(x, sp.quaternion_wxyz, thrust), self._servo_target
        self._autopilot_on = False
        cmd = np.minimum(np.maximum(sp.rotor_speed_radps, p.rotor_speed_min_radps), p.rotor_speed_max_radps)
        return cmd, float(sp.servo_angle_rad)

    def _attitude_loop(self, x: np.ndarray, q_d: np.ndarray, thrust_n: float) -> np.ndarray:
        """The vehicle's own attitude and rate loops (started afresh when they take over)."""
        if not self._autopilot_on:
            self._autopilot.reset(self._gyro)
            self._autopilot_on = True
        return self._autopilot.step(x[6:10], self._gyro, q_d, thrust_n, float(x[17]))

    def _advance(self, x: np.ndarray, cmd: np.ndarray, servo_cmd: float) -> np.ndarray:
        p, rec, k = self.plant, self.record, self.k
        d = np.zeros(3) if self._dist is None else self._dist[k]
        rec.states.append(x)
        rec.servo.append(self.alpha)
        rec.rotor_cmd.append(cmd)
        rec.servo_cmd.append(servo_cmd)
        rec.disturbance.append(d)
        if self.lap_start_s is None:  # held before the lap: the plant does not move
            return x
        arm = p.arm
        if arm is not None:
            step = arm.servo_rate_max_radps * self.dt
            self.alpha += min(max(servo_cmd - self.alpha, -step), step)
            self.alpha = min(max(self.alpha, self._servo_lo), self._servo_hi)
        return rk4_step(x, cmd, self.alpha, d, self._consts, self.dt)

    def _hold(self, x: np.ndarray) -> np.ndarray:
        """The vehicle's own failsafe: level at its heading through its attitude loop, the climb
        rate damped, hover thrust."""
        p = self.plant
        w, qx, qy, qz = x[6], x[7], x[8], x[9]
        yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        level = np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])
        z_b = 1.0 - 2.0 * (qx * qx + qy * qy)
        thrust = p.mass_kg * (GRAVITY_MPS2 - 2.0 * x[5]) / max(z_b, 0.5)
        return self._attitude_loop(x, level, thrust)

    # ------------------------------------------------------------------ output
    def log(self, from_lap_start: bool = True) -> SimLog:
        """The true flight as a :class:`~morphquad.sim.log.SimLog` (time 0 at the lap start)."""
        rec = self.record
        k0 = 0
        if from_lap_start and self.lap_start_s is not None:
            k0 = int(round(self.lap_start_s / self.dt))
        xs = np.array(rec.states[k0:]).reshape(-1, 19)
        n = xs.shape[0]
        return SimLog(
            time_s=np.arange(n) * self.dt,
            position_m=xs[:, 0:3],
            velocity_mps=xs[:, 3:6],
            quaternion_wxyz=xs[:, 6:10],
            body_rate_radps=xs[:, 10:13],
            rotor_speed_radps=xs[:, 13:17],
            arm_length_m=xs[:, 17],
            arm_rate_mps=xs[:, 18],
            servo_angle_rad=np.array(rec.servo[k0:]),
            rotor_speed_cmd_radps=np.array(rec.rotor_cmd[k0:]).reshape(-1, 4),
            servo_angle_cmd_rad=np.array(rec.servo_cmd[k0:]),
            disturbance_mps2=np.array(rec.disturbance[k0:]).reshape(-1, 3),
            vehicle_name=self.plant.name,
            aborted=self.failsafe,
        )
