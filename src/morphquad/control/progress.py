"""The reference's clock of the improved controller: the plan flown slower where the vehicle, in the
air it meets, cannot fly it at the planned pace.

The controller tracks the plan at the reference time ``tau`` (s), advanced at the rate
``sigma = d tau / dt`` in ``[sigma_min, 1]``: the reference is ``p(tau)``, its velocity
``sigma v(tau)``, its acceleration ``sigma^2 a(tau) + sigma' v(tau)`` (the same path, slower).
Every outer step sets the rate from two tests, and moves it there with a bounded rate of change
(``|sigma'| |v|`` held below ``rate_accel_mps2``) that itself changes smoothly (the reference's
acceleration ``sigma' v`` does not jump):

* **the thrust envelope ahead**: at reference points up to 2 s ahead (``LOOK_AHEAD_S``), the
  largest ``sigma`` whose thrust vector, with the estimator's aerodynamic model at the slowed
  velocity and its push, lies within the rotors' range (less a reserve for the feedback) and the
  tilt bound, and whose rotor thrusts (the collective's share plus the plan's roll/pitch torque,
  which scales with ``sigma^2``) stay within each rotor's range; where no rate passes, the one
  that misses least.  A point ahead lowers the rate now by what the clock cannot shed on the
  way there (its rate of change is bounded), so the clock has slowed when the vehicle arrives.
  A plan made for still air asks for thrust the rotors cannot give once drag, inflow and lift
  are there; slowed, the same path needs less (its accelerations scale with ``sigma^2``, the
  aerodynamic forces with ``sigma`` and ``sigma^2``);
* **the lag**: the vehicle's position behind the reference along the path beyond
  ``lag_tolerance_m`` lowers the rate by ``lag_gain_per_m`` per metre (a plant that cannot keep
  up for a reason the envelope does not see: a heavier frame, slower motors).

With both satisfied the rate returns to 1: a flight the vehicle can fly runs on the plan's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.control.reference import TrackingReference
from morphquad.estimation.estimator import StateEstimate
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat

LOOK_AHEAD_S = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0)
"""Reference time ahead (s, at the plan's pace) at which the thrust envelope is tested."""
CANDIDATES = np.linspace(1.0, 0.5, 11)
"""Rates tried, fastest first (below ``sigma_min`` they are clipped)."""


@dataclass(frozen=True, kw_only=True)
class ProgressLimits:
    """What the reference's clock honours (from :class:`~morphquad.control.options.ControllerSettings`).

    Attributes
    ----------
    sigma_min : float              slowest rate
    lag_tolerance_m, lag_gain_per_m : float
    rate_per_s : float             largest change of the rate per second
    rate_accel_mps2 : float        largest ``|sigma'| |v|``
    thrust_min_n, thrust_max_n : float   the thrust the envelope test allows, N
    tilt_max_rad : float
    rotor_min_n, rotor_max_n : float     the per-rotor thrust the envelope test allows, N
                                   (collective share plus the plan's roll/pitch torque)
    """

    sigma_min: float
    lag_tolerance_m: float
    lag_gain_per_m: float
    rate_per_s: float
    rate_accel_mps2: float
    thrust_min_n: float
    thrust_max_n: float
    tilt_max_rad: float
    rotor_min_n: float = 0.0
    rotor_max_n: float = math.inf


class ProgressClock:
    """The reference time and its rate (module docstring)."""

    def __init__(self, ref: TrackingReference, params: VehicleParams, limits: ProgressLimits):
        self.ref, self.params, self.limits = ref, params, limits
        self.tau = 0.0
        self.sigma = 1.0
        self.sigma_dot = 0.0
        self._ahead = np.round(np.asarray(LOOK_AHEAD_S) / ref.dt_s).astype(int)
        self._rot = quat_to_rotmat(ref.quaternion_wxyz)
        self._cand = np.maximum(CANDIDATES, limits.sigma_min)

    def set_reference(self, ref: TrackingReference) -> None:
        """Go on with another reference (same sample period), keeping the clock's time and rate."""
        self.ref = ref
        self._rot = quat_to_rotmat(ref.quaternion_wxyz)

    def advance(self, dt_s: float) -> None:
        """Move the reference time on by ``sigma dt``."""
        self.tau += self.sigma * dt_s

    def update(self, est: StateEstimate, dt_s: float) -> None:
        """Set the rate for the next ``dt_s`` (one outer step) from the estimate."""
        r, lim = self.ref, self.limits
        k = r.index(self.tau)
        speed = float(np.linalg.norm(r.velocity_mps[k]))
        fastest = min(lim.rate_per_s, lim.rate_accel_mps2 / max(speed, 1e-3))
        envelope = self._envelope_rate(k, est, fastest)
        target = min(max(min(envelope, self._lag_rate(k, est)), lim.sigma_min), 1.0)
        # the rate's change follows the target within a bounded second derivative, so that the
        # reference's acceleration sigma' v changes smoothly
        wanted = min(max(4.0 * (target - self.sigma), -fastest), 0.5 * fastest)
        step = 4.0 * fastest * dt_s
        self.sigma_dot = min(max(wanted, self.sigma_dot - step), self.sigma_dot + step)
        new = min(max(self.sigma + self.sigma_dot * dt_s, lim.sigma_min), 1.0)
        self.sigma_dot = (new - self.sigma) / dt_s
        self.sigma = new

    def _lag_rate(self, k: int, est: StateEstimate) -> float:
        r, lim = self.ref, self.limits
        v = r.velocity_mps[k]
        speed = float(np.linalg.norm(v))
        if speed < 0.5:
            return 1.0
        lag = -float((est.position_m - r.position_m[k]) @ v) / speed
        return 1.0 - lim.lag_gain_per_m * max(lag - lim.lag_tolerance_m, 0.0)

    def _envelope_rate(self, k: int, est: StateEstimate, fastest: float) -> float:
        """The rate to slow to now: at every point ahead the fastest candidate rate whose thrust
        vector and rotor thrusts are within the envelope (the least violating one where none is),
        raised by what the clock can still shed before it gets there (``fastest`` per second,
        after the quarter second its rate of change takes to build up)."""
        r, lim, p = self.ref, self.limits, self.params
        last = r.time_s.size - 1
        idx = np.minimum(k + self._ahead, last)
        s = self._cand[:, None, None]
        vel = s * r.velocity_mps[idx][None]  # (C, J, 3)
        acc = s * s * r.acceleration_mps2[idx][None]
        rot = self._rot[idx]  # (J, 3, 3)
        theta = est.aero_parameters
        if theta is None:  # the vehicle's own model
            d_h = d_v = p.drag_coeff_per_s
            lift, scale = p.translational_lift_n_per_mps2 / p.mass_kg, 0.0
            push = est.accel_disturbance_mps2 - (est.aero_accel_mps2 if est.aero_accel_mps2 is not None else 0.0)
        else:
            d_h, d_v, lift, scale = (float(x) for x in theta[:4])
            push = np.asarray(theta[4:7], dtype=float)
        vb = np.einsum("jik,cji->cjk", rot, vel)  # body-frame velocity R^T v
        speed = np.linalg.norm(vel, axis=-1, keepdims=True)
        quad = p.drag_quadratic_per_m * speed
        # the rotors' speed over hover's at the thrust the plan asks for (the drag grows with it)
        bare = acc - push
        bare[..., 2] += GRAVITY_MPS2
        rho = np.sqrt(np.linalg.norm(bare, axis=-1, keepdims=True) / GRAVITY_MPS2)
        aero_b = -(rho * np.array([d_h, d_h, d_v]) + quad) * vb
        aero_b[..., 2] += lift * (vb[..., 0] ** 2 + vb[..., 1] ** 2)
        aero = np.einsum("jik,cjk->cji", rot, aero_b)
        thrust = acc - push - aero
        thrust[..., 2] += GRAVITY_MPS2
        n = np.linalg.norm(thrust, axis=-1)
        need = p.mass_kg * n / (1.0 + scale)
        cos_tilt = thrust[..., 2] / np.maximum(n, 1e-9)
        # the plan's roll/pitch torque at the slowed pace (angular accelerations scale with
        # sigma^2), shared by the two rotors of its axis
        tq = np.max(np.abs(r.torque_nm[idx, :2]), axis=1) / (2.0 * r.arm_length_m[idx])
        share = s[..., 0] * s[..., 0] * tq[None]
        over = np.stack(
            [
                need - lim.thrust_max_n,
                lim.thrust_min_n - need,
                0.25 * need + share - lim.rotor_max_n,
                lim.rotor_min_n - (0.25 * need - share),
            ]
        ).max(axis=0)
        tilt_over = math.cos(lim.tilt_max_rad) - cos_tilt
        bad = np.maximum(over, 0.0) + 10.0 * np.maximum(tilt_over, 0.0)  # N, and ~N per 0.1 of cos
        ok = bad <= 0.0  # (C, J), candidates fastest first
        pick = np.where(ok.any(axis=0), np.argmax(ok, axis=0), np.argmin(bad, axis=0))
        rates = self._cand[pick]
        ahead_s = np.maximum(np.asarray(LOOK_AHEAD_S) / max(self.sigma, 1e-3) - 0.25, 0.0)
        return float(np.min(rates + fastest * ahead_s))
