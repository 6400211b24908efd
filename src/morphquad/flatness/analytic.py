"""Analytic flat trajectories (closed-form derivatives) for tests, demos and benchmarks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.flatness.outputs import FlatOutputs


@dataclass(frozen=True, kw_only=True)
class FigureEight:
    """Horizontal figure-eight with a breathing arm.

    ``p(t) = c + (A sin(w t), B sin(2 w t), 0)`` with ``w = 2 pi / period``, yaw 0, and
    ``l(t) = l_mid + l_amp cos(w t)`` (so ``l`` goes max -> min -> max over one period).

    Parameters
    ----------
    period_s : float
        Duration of one loop (default 2 s).
    amplitude_x_m, amplitude_y_m : float
        ``A`` and ``B`` (defaults 1.2 m and 0.1 m: peak speed 3.8 m/s, peak acceleration
        11.8 m/s^2; with the ``morphing`` preset every rotor stays within 3150-4400 rpm).
    center_m : tuple of 3 floats
        Centre (default (0, 0, 1.5)).
    arm_length_max_m, arm_length_min_m : float
        Arm length at ``t = 0`` and at half period (defaults 0.20 and 0.12 m).
    """

    period_s: float = 2.0
    amplitude_x_m: float = 1.2
    amplitude_y_m: float = 0.1
    center_m: tuple[float, float, float] = (0.0, 0.0, 1.5)
    arm_length_max_m: float = 0.20
    arm_length_min_m: float = 0.12

    @property
    def duration_s(self) -> float:
        """One period, s."""
        return self.period_s

    def sample(self, time_s) -> FlatOutputs:
        """Flat outputs at ``time_s`` (shape (N,)), derivatives up to snap (arm: jerk)."""
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        w = 2.0 * np.pi / self.period_s
        amp_x, amp_y = self.amplitude_x_m, self.amplitude_y_m
        sx, cx = np.sin(w * t), np.cos(w * t)
        sy, cy = np.sin(2 * w * t), np.cos(2 * w * t)
        zeros = np.zeros_like(t)

        def vec(x, y):
            return np.stack([x, y, zeros], axis=1)

        pos = vec(amp_x * sx, amp_y * sy) + np.asarray(self.center_m)
        vel = vec(amp_x * w * cx, amp_y * 2 * w * cy)
        acc = vec(-amp_x * w**2 * sx, -amp_y * (2 * w) ** 2 * sy)
        jerk = vec(-amp_x * w**3 * cx, -amp_y * (2 * w) ** 3 * cy)
        snap = vec(amp_x * w**4 * sx, amp_y * (2 * w) ** 4 * sy)
        mid = 0.5 * (self.arm_length_max_m + self.arm_length_min_m)
        la = 0.5 * (self.arm_length_max_m - self.arm_length_min_m)
        return FlatOutputs.from_position(
            t,
            pos,
            vel,
            acc,
            jerk,
            snap,
            arm_length_m=mid + la * cx,
            arm_rate_mps=-la * w * sx,
            arm_acc_mps2=-la * w**2 * cx,
            arm_jerk_mps3=la * w**3 * sx,
        )
