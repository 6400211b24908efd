"""Seeded random race tracks: a start, 5-8 gates (balls) within a box, an end; for benchmarks,
sweeps and property tests.  The same seed always gives the same track."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError
from morphquad.scenarios.schema import BoundaryState, Limits, Scenario, Waypoint


@dataclass(frozen=True, kw_only=True)
class RandomTrackOptions:
    """How random tracks are drawn (documented defaults).

    Parameters
    ----------
    gates : tuple of 2 ints      inclusive range of the gate count (default 5..8)
    extent_m : float             gates, start and end lie within +-extent in x and y (default 8 m)
    height_m : tuple of 2 floats range of z (default 0.8..4.0 m)
    radius_m : tuple of 2 floats range of the hole radii (default 0.15..0.35 m)
    min_spacing_m : float        least distance between consecutive points (default 3 m)
    vehicle : str                the scenario's vehicle (default ``morphing``)
    """

    gates: tuple[int, int] = (5, 8)
    extent_m: float = 8.0
    height_m: tuple[float, float] = (0.8, 4.0)
    radius_m: tuple[float, float] = (0.15, 0.35)
    min_spacing_m: float = 3.0
    vehicle: str = "morphing"

    def __post_init__(self) -> None:
        if not 1 <= self.gates[0] <= self.gates[1] <= 200:
            raise OptionsError(f"gates must be a range within 1..200, got {self.gates}")
        if not (self.extent_m > 0 and self.height_m[0] < self.height_m[1] and 0 < self.radius_m[0] <= self.radius_m[1]):
            raise OptionsError("extent_m > 0, height_m and radius_m must be increasing ranges")
        if not 0 <= self.min_spacing_m < self.extent_m:
            raise OptionsError(f"min_spacing_m must be in [0, extent_m), got {self.min_spacing_m}")


def random_track(seed: int, options: RandomTrackOptions | None = None) -> Scenario:
    """The random track of ``seed`` (a frozen :class:`Scenario` named ``random-<seed>``)."""
    opts = options or RandomTrackOptions()
    rng = np.random.default_rng(np.random.SeedSequence([20261215, int(seed)]))
    n = int(rng.integers(opts.gates[0], opts.gates[1] + 1))
    lo = np.array([-opts.extent_m, -opts.extent_m, opts.height_m[0]])
    hi = np.array([opts.extent_m, opts.extent_m, opts.height_m[1]])
    pts = [rng.uniform(lo, hi)]
    while len(pts) < n + 2:
        for _ in range(1000):
            p = rng.uniform(lo, hi)
            if np.linalg.norm(p - pts[-1]) >= opts.min_spacing_m:
                break
        pts.append(p)
    radii = rng.uniform(opts.radius_m[0], opts.radius_m[1], n)
    zero = np.zeros(3)
    text = _toml(f"random-{seed}", opts.vehicle, pts, radii)
    return Scenario(
        name=f"random-{seed}",
        description=f"seeded random track ({n} gates, seed {seed})",
        vehicle=opts.vehicle,
        start=BoundaryState(pts[0], zero, zero),
        end=BoundaryState(pts[-1], zero, zero),
        waypoints=tuple(Waypoint(pts[i + 1], float(radii[i])) for i in range(n)),
        limits=Limits(),
        source=f"random:{seed}",
        text=text,
    )


def scenario_or_random_track(name: str, vehicle: str | None = None) -> Scenario:
    """``random-N`` as the seeded random track N (its vehicle replaced by ``vehicle`` if given),
    any other name as :func:`~morphquad.scenarios.load_scenario` reads it (built-in or file)."""
    if name.startswith("random-") and name[7:].isdigit():
        sc = random_track(int(name[7:]))
        return sc if vehicle is None else dataclasses.replace(sc, vehicle=vehicle)
    from morphquad.scenarios import load_scenario

    return load_scenario(name, vehicle=vehicle)


def _toml(name: str, vehicle: str, pts: list[np.ndarray], radii: np.ndarray) -> str:
    def vec(p: np.ndarray) -> str:
        return "[" + ", ".join(f"{x:.6f}" for x in p) + "]"

    lines = [
        f'name = "{name}"',
        f'vehicle = "{vehicle}"',
        "",
        "[start]",
        f"position = {vec(pts[0])}",
        "",
        "[end]",
        f"position = {vec(pts[-1])}",
    ]
    for p, r in zip(pts[1:-1], radii, strict=True):
        lines += ["", "[[waypoints]]", f"center = {vec(p)}", f"radius = {r:.6f}"]
    return "\n".join(lines) + "\n"
