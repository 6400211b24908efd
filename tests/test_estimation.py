"""The state estimator: consistency (NEES, NIS), bias convergence, latency compensation, arm filter
and disturbance observers, each against the simulator's truth."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from morphquad.estimation.estimator import EstimatorOptions, StateEstimator
from morphquad.flatness import FigureEight, flat_state
from morphquad.model import get_preset
from morphquad.model.rotation import quat_multiply
from morphquad.sim import FeedForwardController, Simulator
from morphquad.sim.sensors import SensorStream, sensor_preset


class _Recorder:
    """Feed-forward flight; the estimator runs alongside and is sampled every 10 ms with the truth."""

    def __init__(self, ff, est, every=10):
        self.ff, self.est, self.every = ff, est, every
        self.k = 0
        self.rows = []

    def __call__(self, t, frame):
        self.est.push(t, frame.imu, frame.poses, frame.arm_length_m, frame.servo_angle_rad, frame.rotor_speed_radps)
        self.k += 1
        if self.k % self.every == 0:
            e = self.est.estimate(t)
            self.rows.append((t, self.est.nominal(), self.est.covariance(), e))
        return self.ff(t, frame)


def _fly(preset="onboard", seed=3, duration=2.0, options=None, suite=None):
    v = get_preset("morphing")
    traj = FigureEight()
    suite = suite or sensor_preset(preset)
    dt = 0.001
    steps = int(round(duration / dt))
    s0 = flat_state(v, traj.sample([0.0])).plant_state(0)
    rng = np.random.default_rng(seed)
    est = StateEstimator(v, suite, dt, s0, np.random.default_rng(seed + 100), options)
    rec = _Recorder(FeedForwardController(v, traj), est)
    log = Simulator(v).run(rec, duration, s0, sensors=SensorStream(suite, steps, dt, rng))
    return log, rec, est


def _errors(log, rec):
    out = []
    for t, x, p, e in rec.rows:
        k = int(round(t / 0.001))
        q_true = log.quaternion_wxyz[k]
        qe = quat_multiply(np.array([x[6], -x[7], -x[8], -x[9]]), q_true)  # q_hat^-1 q
        qe = qe if qe[0] >= 0 else -qe
        dth = 2.0 * qe[1:]
        err = np.r_[log.position_m[k] - x[0:3], log.velocity_mps[k] - x[3:6], dth]
        out.append((err, p[:9, :9]))
    return out


@pytest.mark.parametrize("preset", ["mocap", "onboard"])
def test_filter_is_consistent_nees_and_nis(preset):
    log, rec, est = _fly(preset, duration=2.0)
    errs = _errors(log, rec)[20:]  # after the first 0.2 s
    nees = np.array([e @ np.linalg.solve(p, e) for e, p in errs])
    n = nees.size
    lo, hi = chi2.ppf([0.005, 0.995], 9 * n) / n  # two-sided 99 % bounds of the mean of chi2(9)
    # the model's discretisation and the flight's sampling correlate the samples: allow 25 % slack
    assert 0.75 * lo <= nees.mean() <= 1.25 * hi, nees.mean()
    nis = np.asarray(est.nis)
    lo, hi = chi2.ppf([0.005, 0.995], 6 * nis.size) / nis.size
    assert lo <= nis.mean() <= hi, nis.mean()
    assert est.rejected == 0


def test_biases_converge():
    log, rec, est = _fly("onboard", duration=4.0)
    x = est.nominal()
    # the simulator's draw of the biases (same seed, same order as the flight's SensorStream)
    s = SensorStream(sensor_preset("onboard"), 4000, 0.001, np.random.default_rng(3))
    true_bg, true_ba = s.gyro_bias[-1], s.accel_bias[-1]
    assert np.linalg.norm(x[13:16] - true_bg) < 0.3 * np.linalg.norm(true_bg)
    assert np.linalg.norm(x[10:13] - true_ba) < 0.5 * np.linalg.norm(true_ba)


def test_latency_is_compensated():
    """20 ms pose latency at figure-eight speed: the re-propagating filter keeps the error near its
    noise floor; one that treats late measurements as current lags behind."""
    suite = dataclasses.replace(
        sensor_preset("onboard"),
        pose=dataclasses.replace(
            sensor_preset("onboard").pose, position_noise_m=0.002, attitude_noise_deg=0.1, latency_s=0.04
        ),
    )
    log, rec, _ = _fly(suite=suite, duration=2.0)
    log2, rec2, _ = _fly(suite=suite, duration=2.0, options=EstimatorOptions(compensate_latency=False))
    e1 = np.array([np.linalg.norm(e[:3]) for e, _ in _errors(log, rec)[20:]])
    e2 = np.array([np.linalg.norm(e[:3]) for e, _ in _errors(log2, rec2)[20:]])
    rms1, rms2 = math.sqrt(np.mean(e1**2)), math.sqrt(np.mean(e2**2))
    assert rms1 < 0.006 and rms2 > 3 * rms1, (rms1, rms2)


def test_arm_filter_tracks_the_arm():
    log, rec, _ = _fly("onboard", duration=2.0)
    arm_err = [abs(e.arm_length_m - log.arm_length_m[int(round(t / 0.001))]) for t, _, _, e in rec.rows]
    assert max(arm_err[10:]) < 1e-3  # the encoder's noise is 0.3 mm


def test_disturbance_observer_measures_a_steady_push():
    """A constant 1 m/s^2 push (and a mass error) shows up in the estimate within its time constant."""
    from morphquad.flight.procedure import measure_bias
    from morphquad.flight.run import FlightOptions
    from morphquad.scenarios import load_scenario

    v = get_preset("morphing")
    sc = load_scenario("paper-fig2-a")
    light = dataclasses.replace(v, mass_kg=0.9 * v.mass_kg)
    bias = measure_bias(sc, v, FlightOptions(sensors="mocap", disturbance_mps2=0.0), plant_vehicle=light)
    assert bias[2] == pytest.approx(9.81 * 0.1, abs=0.1) and np.abs(bias[:2]).max() < 0.1
    bias = measure_bias(sc, v, FlightOptions(sensors="onboard", disturbance_mps2=2.0))
    np.testing.assert_allclose(bias, [1.0, 1.0, 1.0], atol=0.15)


def test_initial_disturbance_is_the_first_estimate():
    """Both estimators start their acceleration-disturbance estimate where they are told to."""
    from morphquad.errors import OptionsError
    from morphquad.estimation.estimator import TruthEstimator
    from morphquad.flight.run import FlightOptions

    v = get_preset("morphing")
    s0 = flat_state(v, FigureEight().sample([0.0])).plant_state(0)
    push = np.array([0.3, -0.2, 1.0])
    truth = TruthEstimator(v, initial_disturbance_mps2=push)
    truth.push(0.0, None, [], s0.arm_length_m, s0.servo_angle_rad, s0.rotor_speed_radps, s0)
    np.testing.assert_array_equal(truth.estimate(0.0).accel_disturbance_mps2, push)
    est = StateEstimator(v, sensor_preset("mocap"), 0.001, s0, np.random.default_rng(0), initial_disturbance_mps2=push)
    np.testing.assert_array_equal(est.estimate(0.0).accel_disturbance_mps2, push)
    assert FlightOptions(initial_disturbance_mps2=push).initial_disturbance_mps2 == (0.3, -0.2, 1.0)
    assert FlightOptions().initial_disturbance_mps2 is None  # fly_plan: the plan's planned push
    for bad in ((1.0, 2.0), (0.0, float("nan"), 0.0), 3.0):
        with pytest.raises(OptionsError, match="initial_disturbance_mps2"):
            FlightOptions(initial_disturbance_mps2=bad)
