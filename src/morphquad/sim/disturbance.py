"""Additive disturbances on the plant's translational acceleration (world frame, m/s^2).

Randomness always comes in as an ``np.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Disturbance(Protocol):
    """Anything that returns a (3,) acceleration in m/s^2 for a time and a generator."""

    def sample(self, time_s: float, rng: np.random.Generator) -> np.ndarray:  # pragma: no cover
        ...


def draw_disturbance(disturbance: Disturbance, times_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The disturbance at every time (N, 3): one vectorised draw when the disturbance offers
    ``sample_many``, else one ``sample`` per time (same stream either way for ours)."""
    many = getattr(disturbance, "sample_many", None)
    if many is not None:
        return many(np.asarray(times_s, dtype=float), rng)
    return np.array([disturbance.sample(float(t), rng) for t in times_s]).reshape(-1, 3)


@dataclass(frozen=True, kw_only=True)
class UniformDisturbance:
    """The paper's "0.01 x rand(1)": each axis uniform on ``[0, amplitude]`` every step.

    Parameters
    ----------
    amplitude_mps2 : float
        Upper end of the uniform distribution (default 0.01 m/s^2, SPEC-NOTES).
    """

    amplitude_mps2: float = 0.01

    def sample(self, time_s: float, rng: np.random.Generator) -> np.ndarray:
        """A fresh draw, shape (3,)."""
        return rng.uniform(0.0, self.amplitude_mps2, size=3)

    def sample_many(self, times_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draws for every time, shape (N, 3) (the same numbers as N calls of :meth:`sample`)."""
        return rng.uniform(0.0, self.amplitude_mps2, size=(np.size(times_s), 3))


@dataclass(frozen=True, kw_only=True)
class ConstantDisturbance:
    """A constant acceleration (e.g. a steady wind or a thrust-model error), shape (3,)."""

    acceleration_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def sample(self, time_s: float, rng: np.random.Generator) -> np.ndarray:
        """The constant, shape (3,)."""
        return np.asarray(self.acceleration_mps2, dtype=float)


@dataclass(frozen=True, kw_only=True)
class GustDisturbance:
    """Uniform noise plus a sinusoidal gust ``amplitude * sin(2 pi t / period)`` along ``direction``."""

    noise_mps2: float = 0.01
    gust_mps2: float = 0.5
    period_s: float = 2.0
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def sample(self, time_s: float, rng: np.random.Generator) -> np.ndarray:
        """Noise plus gust at ``time_s``, shape (3,)."""
        d = np.asarray(self.direction, dtype=float)
        d = d / np.linalg.norm(d)
        return (
            rng.uniform(0.0, self.noise_mps2, size=3)
            + self.gust_mps2 * np.sin(2.0 * np.pi * time_s / self.period_s) * d
        )
