"""Sensors: statistics of the noise they add, the latency of the pose, the presets' documented values."""

import math

import numpy as np
import pytest

from morphquad.errors import OptionsError, UnknownNameError
from morphquad.flatness import FigureEight, flat_state
from morphquad.model import get_preset
from morphquad.model.rotation import quat_multiply
from morphquad.sim import FeedForwardController, Simulator
from morphquad.sim.sensors import SENSOR_PRESETS, PoseSensorSpec, SensorStream, SensorSuite, sensor_preset


def test_presets_hold_the_documented_values():
    m, o = sensor_preset("mocap"), sensor_preset("onboard")
    assert (m.pose.position_noise_m, m.pose.attitude_noise_deg, m.pose.rate_hz, m.pose.latency_s) == (
        0.001,
        0.1,
        200,
        0.005,
    )
    assert m.imu.gyro_noise_radps == 0.005
    assert (o.pose.position_noise_m, o.pose.attitude_noise_deg, o.pose.rate_hz, o.pose.latency_s) == (
        0.01,
        0.5,
        100,
        0.02,
    )
    assert (o.imu.gyro_noise_radps, o.imu.accel_noise_mps2) == (0.02, 0.1)
    assert o.imu.gyro_bias_init_radps > 0 and o.imu.accel_bias_init_mps2 > 0
    assert sensor_preset("ideal").ideal and set(SENSOR_PRESETS) == {"ideal", "mocap", "onboard"}
    with pytest.raises(UnknownNameError, match="known: ideal, mocap, onboard"):
        sensor_preset("gps")


def test_bad_sensor_values_are_refused():
    with pytest.raises(OptionsError, match=r"pose\.rate_hz"):
        SensorSuite(pose=PoseSensorSpec(rate_hz=0.0))
    with pytest.raises(OptionsError, match="position_noise_m"):
        SensorSuite(pose=PoseSensorSpec(position_noise_m=-1.0))


class _Probe:
    def __init__(self, ff):
        self.ff, self.frames = ff, []

    def __call__(self, t, frame):
        self.frames.append(frame)
        return self.ff(t, frame)


def test_measurements_against_truth():
    """IMU noise has the preset's spread about truth + bias; poses arrive latency later, stamped when taken,
    with the preset's noise; the encoder and the rotor telemetry too."""
    v = get_preset("morphing")
    traj = FigureEight()
    suite = sensor_preset("onboard")
    s0 = flat_state(v, traj.sample([0.0])).plant_state(0)
    rng = np.random.default_rng(7)
    stream = SensorStream(suite, 2000, 0.001, rng)
    probe = _Probe(FeedForwardController(v, traj))
    log = Simulator(v).run(probe, 2.0, s0, sensors=stream)
    # gyro: sample k (delivered at k) covers [k-1, k]: mean rate + bias + noise
    gyro = np.array([f.imu[:3] for f in probe.frames[1:]])
    true_rate = 0.5 * (log.body_rate_radps[:-2] + log.body_rate_radps[1:-1])
    resid = gyro - true_rate - stream.gyro_bias[1:2000]
    assert resid.std(axis=0) == pytest.approx(np.full(3, 0.02), rel=0.1)
    # poses: taken every 10 ms, delivered 20 ms later, position noise 1 cm
    poses = [(k, p) for k, f in enumerate(probe.frames) for p in f.poses]
    assert len(poses) == pytest.approx(2000 / 10 - 2, abs=2)
    delays = {k - round(p.stamp_s / 0.001) for k, p in poses}
    assert delays == {20}
    perr = np.array([p.position_m - log.position_m[round(p.stamp_s / 0.001)] for _, p in poses])
    assert perr.std(axis=0) == pytest.approx(np.full(3, 0.01), rel=0.25)
    aerr = []
    for _, p in poses:
        qt = log.quaternion_wxyz[round(p.stamp_s / 0.001)]
        e = quat_multiply(np.array([qt[0], -qt[1], -qt[2], -qt[3]]), p.quaternion_wxyz)
        aerr.append(2 * e[1:] * np.sign(e[0]))
    assert np.std(aerr, axis=0) == pytest.approx(np.full(3, math.radians(0.5)), rel=0.25)
    arm = np.array([f.arm_length_m for f in probe.frames]) - log.arm_length_m[:-1]
    assert arm.std() == pytest.approx(3e-4, rel=0.1)
    rot = np.array([f.rotor_speed_radps for f in probe.frames]) - log.rotor_speed_radps[:-1]
    assert rot.std() == pytest.approx(3.0, rel=0.1)
    assert all(f.truth is None for f in probe.frames)  # realistic sensors never hand out the truth


def test_ideal_sensors_give_the_truth():
    v = get_preset("morphing")
    traj = FigureEight()
    s0 = flat_state(v, traj.sample([0.0])).plant_state(0)
    probe = _Probe(FeedForwardController(v, traj))
    log = Simulator(v).run(probe, 0.2, s0)
    np.testing.assert_allclose(probe.frames[50].truth.position_m, log.position_m[50])
    assert probe.frames[0].imu is None and probe.frames[1].imu is not None
