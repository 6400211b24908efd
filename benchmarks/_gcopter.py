"""GCOPTER's timing driver (benchmarks/gcopter/) from Python: its options from one of our map
scenarios, one process kept alive per map in ``--step`` mode, and its JSON lines parsed.

Build the driver first: ``bash benchmarks/gcopter/build.sh`` (README.md beside it); its path is
``$GCOPTER_MEASURE`` or ``~/.cache/morphquad-peers/gcopter/bin/gcopter_measure``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from _step import StepDriver

NO_SPEED_LIMIT_MPS = 30.0
"""GCOPTER's speed bound when our scenario has none (above what either planner reaches on the maps)."""
DRIVER = Path(os.environ.get("GCOPTER_MEASURE", Path.home() / ".cache/morphquad-peers/gcopter/bin/gcopter_measure"))


@dataclass(frozen=True, kw_only=True)
class GcopterConfig:
    """The driver's options (SI units; the names of its flags with ``_`` for ``-``).

    ``labels`` records, per option, where its value came from when it is not one of ours
    (``"upstream"``: GCOPTER's default; ``"none"``: our scenario sets no such limit).
    """

    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    bounds: tuple[float, float, float, float, float, float]
    voxel: float
    dilate: float
    vmax: float
    omgmax: float
    tilt: float
    thrust_min: float
    thrust_max: float
    mass: float
    grav: float
    drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    weight_t: float = 1000.0
    rrt_timeout: float = 0.01
    rrt_retries: int = 0
    dt: float = 0.01
    ds: float = 0.0
    seed: int = 1
    labels: tuple[tuple[str, str], ...] = ()

    def args(self) -> list[str]:
        """The command-line flags."""
        out = []
        for f in fields(self):
            if f.name == "labels":
                continue
            v = getattr(self, f.name)
            text = ",".join(repr(float(x)) for x in v) if isinstance(v, tuple) else repr(v)
            out += ["--" + f.name.replace("_", "-"), text]
        return out


def config_for(scenario, vehicle, *, clearance_m: float, **options) -> GcopterConfig:
    """GCOPTER's options for a map scenario, rigid, with our limits (``options``: the remaining
    :class:`GcopterConfig` fields, e.g. ``weight_t``, ``rrt_timeout``, ``rrt_retries``, ``dt``).

    Its dilation radius is the ball our front end uses for the full-span frame: the ball holding
    the disc of radius ``l_max + frame_margin_m`` and thickness ``frame_thickness_m`` at any
    attitude, plus ``clearance_m`` (the map's point spacing).  Speed, tilt and body
    rate come from ``scenario.limits`` (a body-rate limit from the vehicle's per-axis limits is the
    smallest axis, since GCOPTER bounds the norm); the total thrust range is four rotors' range;
    drag maps our linear ``c_d v`` (per unit mass) to GCOPTER's horizontal and vertical drag.
    """
    from morphquad.constants import GRAVITY_MPS2, NUM_ROTORS

    m = scenario.map
    lim = scenario.limits
    labels = []
    margin = float(getattr(vehicle, "frame_margin_m", 0.0) or 0.0)
    thick = float(getattr(vehicle, "frame_thickness_m", 0.0) or 0.0)
    radius = math.hypot(vehicle.arm_length_max_m + margin, 0.5 * thick) + clearance_m
    vmax = lim.max_speed_mps
    if vmax is None:  # GCOPTER needs one (its bound and its first time allocation, 3 x vmax)
        vmax = NO_SPEED_LIMIT_MPS
        labels.append(("vmax", f"{NO_SPEED_LIMIT_MPS:g} m/s: our scenario sets no speed limit"))
    tilt = lim.max_tilt_deg
    if tilt is None:
        tilt = math.degrees(1.05)
        labels.append(("tilt", "upstream's 1.05 rad (our scenario sets no tilt limit)"))
    rate = lim.max_body_rate_radps
    if rate is None and vehicle.max_body_rate_radps is not None:
        rate = float(min(vehicle.max_body_rate_radps[:2]))
    if rate is None:
        rate = 1.0e3
        labels.append(("omgmax", "1000 rad/s: none (no body-rate limit in our scenario or vehicle)"))
    lo, hi = np.asarray(m.bounds_m, float)
    drag = vehicle.mass_kg * vehicle.drag_coeff_per_s
    return GcopterConfig(
        start=tuple(float(x) for x in scenario.start.position_m),
        goal=tuple(float(x) for x in scenario.end.position_m),
        bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]),
        voxel=float(m.voxel_m),
        dilate=radius,
        vmax=float(vmax),
        omgmax=float(rate),
        tilt=math.radians(tilt),
        thrust_min=NUM_ROTORS * vehicle.rotor_thrust_min_n,
        thrust_max=NUM_ROTORS * vehicle.rotor_thrust_max_n,
        mass=vehicle.mass_kg,
        grav=GRAVITY_MPS2,
        drag=(drag, drag, 0.0),
        labels=tuple(labels),
        **options,
    )


def command(map_npy: Path, config: GcopterConfig, *extra: str) -> list[str]:
    """The driver's command line for one map file."""
    return [str(DRIVER), "--map", str(map_npy), *config.args(), *extra]


SAMPLE_KEYS = ("t_s", "pos_m", "vel_mps", "quat_wxyz", "thrust_n", "body_rate_radps")


@dataclass(frozen=True)
class GcopterRun:
    """One of the driver's runs (its JSON line), arrays as numpy.

    ``stages_s`` holds voxel, dilate, route, corridor and optimise wall times (s);
    ``failed`` names the stage that failed (``""`` on success); the samples are empty on failure.
    """

    ok: bool
    failed: str
    total_s: float
    stages_s: dict[str, float]
    lap_s: float
    time_s: np.ndarray
    position_m: np.ndarray
    quaternion_wxyz: np.ndarray
    raw: dict
    thrust_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    body_rate_radps: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @classmethod
    def from_line(cls, line: str) -> GcopterRun:
        d = json.loads(line)
        ok = bool(d["ok"])
        return cls(
            ok=ok,
            failed=d["failed"],
            total_s=1e-3 * d["total_ms"],
            stages_s={k: 1e-3 * v for k, v in d["stages_ms"].items()},
            lap_s=float(d["lap_s"]) if ok else math.nan,
            time_s=np.asarray(d.get("t_s", []), float),
            position_m=np.asarray(d.get("pos_m", []), float).reshape(-1, 3),
            quaternion_wxyz=np.asarray(d.get("quat_wxyz", []), float).reshape(-1, 4),
            raw={k: v for k, v in d.items() if k not in SAMPLE_KEYS},
            thrust_n=np.asarray(d.get("thrust_n", []), float),
            body_rate_radps=np.asarray(d.get("body_rate_radps", []), float).reshape(-1, 3),
        )

    def rotor_thrusts_n(self, vehicle, arm_length_m: float) -> np.ndarray:
        """Per-rotor thrusts our vehicle needs to fly these samples, (T, 4), N: GCOPTER's collective
        thrust and the body torque ``J w' + w x J w`` of its body rates (``w'`` by finite
        differences; rotor gyroscopics left out), allocated at ``arm_length_m`` (eq. 2)."""
        from morphquad.model.allocation import rotor_thrusts_from_wrench

        w = self.body_rate_radps
        inertia = np.asarray(vehicle.inertia_base_kgm2) + np.asarray(vehicle.inertia_arm_kg) * arm_length_m**2
        torque = np.gradient(w, self.time_s, axis=0) * inertia + np.cross(w, w * inertia)
        return rotor_thrusts_from_wrench(vehicle, self.thrust_n, torque, np.full(self.thrust_n.shape, arm_length_m))

    @property
    def body_z(self) -> np.ndarray:
        """The body z axis (the thrust direction) at every sample, (T, 3)."""
        w, x, y, z = self.quaternion_wxyz.T
        return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


class GcopterDriver(StepDriver):
    """The driver kept alive on one map in ``--step`` mode: :meth:`run` plans once, whole pipeline."""

    def __init__(self, map_npy: Path, config: GcopterConfig):
        super().__init__(command(map_npy, config, "--repeat", "100000", "--step"), "GCOPTER")

    def run(self) -> GcopterRun:
        return GcopterRun.from_line(self.next_line())

    def __enter__(self) -> GcopterDriver:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
