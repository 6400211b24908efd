"""The simulated vehicle's own attitude and rate loops: PX4's multicopter controllers, in our frames.

What a PX4 vehicle does with an offboard attitude setpoint (SET_ATTITUDE_TARGET: attitude and
collective thrust), so that a flight in ``--setpoint attitude`` mode has the split of control it
has against a real autopilot:

* **attitude loop** (PX4 ``mc_att_control``, ``AttitudeControl::update``, at ``attitude_rate_hz``):
  the tilt first (the reduced attitude that turns the body z axis onto the desired one), yaw
  mixed in with ``yaw_weight`` (``MC_YAW_WEIGHT``), the error ``2 Im(q^-1 q_d)`` times the gains
  ``MC_ROLL_P, MC_PITCH_P, MC_YAW_P`` (the yaw gain divided by the yaw weight, as PX4 does) is the
  body-rate setpoint, clipped to ``MC_ROLLRATE_MAX`` etc.;
* **rate loop** (PX4 ``mc_rate_control``, ``RateControl::update``, every plant step): PID on the
  gyro (low-passed at ``IMU_GYRO_CUTOFF``), the D term on the angular acceleration (the gyro's
  derivative low-passed at ``IMU_DGYRO_CUTOFF``), the integrator scaled down for large errors
  (PX4's ``i_factor``), clipped to ``MC_*R_INT_LIM`` and frozen on an axis the allocation saturated;
* **allocation**: the normalised torque times the airframe's authority, times the inertia at the
  measured arm length, through :func:`~morphquad.model.allocation.allocate` (torque first, as
  PX4's airmode).  The normalised thrust maps linearly onto the rotors' thrust range
  (:meth:`~morphquad.link.messages.ActuatorScaling.thrust_from_normalised`).

Gains (:class:`AutopilotGains`): PX4's defaults, with two documented changes for a racing lap:
the roll and pitch rate limits at PX4's acro default ``MC_ACRO_R_MAX`` = 720 deg/s (the
seven-stage lap needs 410 deg/s; PX4's ``MC_ROLLRATE_MAX`` default 220 deg/s would clip it).
PX4's rate gains are in normalised torque per rad/s; what they do depends on the airframe, so
they are applied with the authority (angular acceleration per unit of normalised torque) they
have on PX4's default simulated airframe, the x500 (``4001_gz_x500`` with the PX4-gazebo-models
x500: J = diag(0.0217, 0.0217, 0.040) kg m^2, rotors at (+-0.174, +-0.174) m, 8.55e-6 N/(rad/s)^2,
150..1000 rad/s, moment 0.016 m; ``CA_ROTOR*`` at x 0.13 m, y 0.20-0.22 m).  Linearised at its
hover (757 rad/s: 11.0 N per unit command), the allocator's normalisation gives 3.4 N m (roll)
and 5.4 N m (pitch) per unit, 155 and 250 rad/s^2; their mean is used for both axes of our
symmetric frame, 0.70 N m / 0.040 = 17.6 rad/s^2 for yaw.  So the rate loop has the bandwidth
PX4's defaults give the x500 (about 30 rad/s in roll and pitch); a real vehicle is tuned anew.

The attitude the loops act on is the true one (the autopilot's estimator is not simulated; with a
motion-capture pose it is close), the rates are the IMU's gyro (noise and bias included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.model.allocation import allocate
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_multiply

_DEG = math.pi / 180.0
X500_AUTHORITY_PER_S2 = (0.5 * (155.0 + 250.0), 0.5 * (155.0 + 250.0), 17.6)
"""Angular acceleration per unit of PX4's normalised torque on the x500 SITL airframe (module docstring)."""


@dataclass(frozen=True, kw_only=True)
class AutopilotGains:
    """The simulated autopilot's attitude and rate loops (PX4 parameter names; defaults documented
    in the module docstring).  Tuples are (roll, pitch, yaw)."""

    attitude_p_per_s: tuple[float, float, float] = (6.5, 6.5, 2.8)  # MC_ROLL_P, MC_PITCH_P, MC_YAW_P
    yaw_weight: float = 0.4  # MC_YAW_WEIGHT
    rate_max_radps: tuple[float, float, float] = (720 * _DEG, 720 * _DEG, 200 * _DEG)  # MC_ACRO_R_MAX; MC_YAWRATE_MAX
    rate_p: tuple[float, float, float] = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    rate_i: tuple[float, float, float] = (0.2, 0.2, 0.1)  # MC_*RATE_I
    rate_d: tuple[float, float, float] = (0.003, 0.003, 0.0)  # MC_*RATE_D
    rate_ff: tuple[float, float, float] = (0.0, 0.0, 0.0)  # MC_*RATE_FF
    integrator_limit: tuple[float, float, float] = (0.3, 0.3, 0.3)  # MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM
    authority_per_s2: tuple[float, float, float] = X500_AUTHORITY_PER_S2
    gyro_cutoff_hz: float = 40.0  # IMU_GYRO_CUTOFF
    dgyro_cutoff_hz: float = 30.0  # IMU_DGYRO_CUTOFF
    attitude_rate_hz: float = 250.0  # the attitude loop runs on each attitude estimate


class LowPass2p:
    """PX4's ``math::LowPassFilter2p`` (second-order Butterworth, direct form II) on (3,) vectors."""

    def __init__(self, sample_hz: float, cutoff_hz: float):
        ohm = math.tan(math.pi * cutoff_hz / sample_hz)
        c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
        self.b0 = ohm * ohm / c
        self.a1 = 2.0 * (ohm * ohm - 1.0) / c
        self.a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
        self.d1 = np.zeros(3)
        self.d2 = np.zeros(3)

    def reset(self, value: np.ndarray) -> None:
        """Steady state at ``value``."""
        d = np.asarray(value, dtype=float) / (self.b0 * 4.0)
        self.d1, self.d2 = d.copy(), d.copy()

    def apply(self, x: np.ndarray) -> np.ndarray:
        d0 = x - self.d1 * self.a1 - self.d2 * self.a2
        out = self.b0 * (d0 + 2.0 * self.d1 + self.d2)
        self.d2, self.d1 = self.d1, d0
        return out


def _conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _z_axis(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation taking unit vector ``a`` onto ``b`` (PX4's ``Quatf(a, b)``)."""
    c = np.cross(a, b)
    d = float(a @ b)
    if d < -1.0 + 1e-6:  # opposite: any perpendicular axis
        axis = np.cross(a, [1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([1.0 + d, *c])
    return q / np.linalg.norm(q)


def attitude_rate_setpoint(q: np.ndarray, q_d: np.ndarray, gains: AutopilotGains) -> np.ndarray:
    """PX4's attitude law (module docstring): the body-rate setpoint (3,) rad/s, body FLU, that
    turns attitude ``q`` towards ``q_d`` (both body -> world, ``[w, x, y, z]``)."""
    yaw_w = min(max(gains.yaw_weight, 0.0), 1.0)
    k = np.array(gains.attitude_p_per_s, dtype=float)
    if yaw_w > 1e-4:
        k[2] /= yaw_w
    e_z, e_z_d = _z_axis(q), _z_axis(q_d)
    qd_red = _between(e_z, e_z_d)
    if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
        qd_red = q_d.copy()
    else:
        qd_red = quat_multiply(qd_red, q)  # the tilt-only desired attitude, in the world frame
    q_mix = quat_multiply(_conj(qd_red), q_d)
    if q_mix[0] < 0:
        q_mix = -q_mix
    w0, w3 = min(max(q_mix[0], -1.0), 1.0), min(max(q_mix[3], -1.0), 1.0)
    qd = quat_multiply(qd_red, np.array([math.cos(yaw_w * math.acos(w0)), 0.0, 0.0, math.sin(yaw_w * math.asin(w3))]))
    qe = quat_multiply(_conj(q), qd)
    if qe[0] < 0:
        qe = -qe
    rate = 2.0 * qe[1:] * k
    lim = np.asarray(gains.rate_max_radps, dtype=float)
    return np.minimum(np.maximum(rate, -lim), lim)


class AttitudeRateController:
    """The autopilot's attitude and rate loops on one vehicle (module docstring), stepped every
    plant step ``dt_s``.

    Parameters
    ----------
    vehicle : VehicleParams
    dt_s : float
        Plant (and gyro) step, s.
    gains : AutopilotGains, optional
    """

    def __init__(self, vehicle: VehicleParams, dt_s: float, gains: AutopilotGains | None = None):
        self.vehicle = vehicle
        self.gains = g = gains or AutopilotGains()
        self.dt = float(dt_s)
        fs = 1.0 / self.dt
        self._gyro_lp = LowPass2p(fs, min(g.gyro_cutoff_hz, 0.45 * fs))
        self._dgyro_lp = LowPass2p(fs, min(g.dgyro_cutoff_hz, 0.45 * fs))
        self._att_every = max(1, int(round(fs / g.attitude_rate_hz)))
        self._p, self._i, self._d, self._ff = (
            np.array(v, dtype=float) for v in (g.rate_p, g.rate_i, g.rate_d, g.rate_ff)
        )
        self._int_lim = np.array(g.integrator_limit, dtype=float)
        self._authority = np.array(g.authority_per_s2, dtype=float)
        self.reset()

    def reset(self, gyro_radps: np.ndarray | None = None) -> None:
        """Integrators cleared, filters at rest (at ``gyro_radps`` when given)."""
        w = np.zeros(3) if gyro_radps is None else np.asarray(gyro_radps, dtype=float)
        self._gyro_lp.reset(w)
        self._dgyro_lp.reset(np.zeros(3))
        self._gyro_prev = w.copy()
        self._integral = np.zeros(3)
        self._rate_sp = np.zeros(3)
        self._sat = (np.zeros(3, dtype=bool), np.zeros(3, dtype=bool))  # saturated positive / negative
        self._k = 0

    def step(
        self, q: np.ndarray, gyro_radps: np.ndarray, q_d: np.ndarray, thrust_n: float, arm_length_m: float
    ) -> np.ndarray:
        """Rotor speeds (4,) rad/s for the attitude setpoint ``q_d`` and collective ``thrust_n`` N,
        from the attitude ``q`` and the measured body rates ``gyro_radps`` (body FLU)."""
        g = self.gains
        if self._k % self._att_every == 0:
            self._rate_sp = attitude_rate_setpoint(q, q_d, g)
        self._k += 1
        gyro = np.asarray(gyro_radps, dtype=float)
        rate = self._gyro_lp.apply(gyro)
        accel = self._dgyro_lp.apply((gyro - self._gyro_prev) / self.dt)
        self._gyro_prev = gyro
        err = self._rate_sp - rate
        torque = self._p * err + self._integral - self._d * accel + self._ff * self._rate_sp
        self._integrate(err)
        v = self.vehicle
        inertia = np.asarray(v.inertia_diag_kgm2(arm_length_m), dtype=float)
        alloc = allocate(v, thrust_n, inertia * self._authority * torque, arm_length_m, "torque")
        rp, yw = float(alloc.roll_pitch_scale), float(alloc.yaw_scale)
        sat = np.array([rp < 1.0, rp < 1.0, yw < 1.0])
        self._sat = (sat & (torque > 0), sat & (torque < 0))
        return np.asarray(alloc.rotor_speed_radps, dtype=float)

    def _integrate(self, err: np.ndarray) -> None:
        e = err.copy()
        pos, neg = self._sat
        e[pos] = np.minimum(e[pos], 0.0)  # no further integration into a saturated direction
        e[neg] = np.maximum(e[neg], 0.0)
        i_factor = np.maximum(0.0, 1.0 - (e / (400.0 * _DEG)) ** 2)
        nxt = self._integral + i_factor * self._i * e * self.dt
        ok = np.isfinite(nxt)
        self._integral[ok] = np.minimum(np.maximum(nxt[ok], -self._int_lim[ok]), self._int_lim[ok])
