"""The plan file ``plan.npz``: the exact trajectory (coefficients and durations) and what else a
plan stores beside it (the scenario, the vehicle, the gates, the limits, the provenance).

Every reader of plans (``report/``, the CLI) goes through :func:`read_npz`, :func:`load_trajectory`
and :func:`read_plan` (:func:`morphquad.report.plan_report.load_plan` makes a flyable plan of it);
:func:`save_trajectory` / :func:`save_plan_npz` write the file atomically.
Arrays only: no pickles are read.

Array names: ``coefficients`` (M, n, D) per-piece coefficients in local time (D = 4: x, y, z in m
and the arm length l in m; D = 5 adds the yaw in rad) and ``durations_s`` (M,) the piece durations;
:func:`save_plan_npz` adds ``scenario``, ``vehicle``, ``mode``, ``status`` (0-d strings),
``vehicle_json``, ``limits``, ``provenance_json`` (0-d JSON strings), ``waypoint_centers_m`` (W, 3),
``waypoint_radii_m`` (W,), ``waypoint_times_s`` (W,), ``external_acceleration_mps2`` (3,),
``point_gates`` (0-d bool) and the ``crossing_*`` arrays of
:func:`morphquad.scenarios.crossings.crossing_arrays`; a plan through a map also stores the map
its flight is checked against: ``map_points_m`` (N, 3) the raw points, ``map_bounds_m`` (2, 3)
and ``map_clearance_m`` (0-d, the clearance the plan kept from the points), all in m.

A file is a user's input like any other: before anything is allocated from it, every array's
header is read and checked against :data:`LIMITS` (count, dtype, shape, size), and every array a
plan needs is checked for its dtype, shape, finiteness and range; an unknown ``status`` or
``mode``, a wrong-length vector or a lap longer than :data:`MAX_LAP_S` is refused, named.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from morphquad.errors import InputFileError
from morphquad.io_utils import atomic_write, to_json
from morphquad.planning.polynomial import PolyTrajectory

log = logging.getLogger(__name__)

MAX_ARRAYS = 64
"""Most arrays a plan file may hold (a plan writes about 25)."""
MAX_ARRAY_BYTES = 256_000_000
"""Largest array (uncompressed) read from a plan file."""
MAX_PIECES = 100_000
"""Most polynomial pieces a plan may have."""
MAX_COEFFICIENTS = 16
"""Most coefficients per piece (the planner writes 2 s = 8 for minimum snap)."""
MAX_LAP_S = 3600.0
"""Longest lap a plan file may describe (a flight of it is simulated at 1 kHz)."""
MAX_WAYPOINTS = 10_000
"""Most waypoints (and crossings) a plan file may list."""
MAX_TEXT = 1_000_000
"""Longest text field (the vehicle, the provenance) in characters."""


def _headers(path: str | Path) -> None:
    """Check every member's header before any array is allocated (count, dtype, size)."""
    import zipfile

    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        if len(infos) > MAX_ARRAYS:
            raise ValueError(f"{len(infos)} arrays, more than the {MAX_ARRAYS} a plan file may hold")
        for info in infos:
            if info.file_size > MAX_ARRAY_BYTES:
                raise ValueError(f"array {info.filename} is {info.file_size} bytes uncompressed, more than allowed")
            with z.open(info) as fh:
                fmt = np.lib.format
                version = fmt.read_magic(fh)
                read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
                shape, _, dtype = read(fh)
            if dtype.hasobject:
                raise ValueError(f"array {info.filename} holds Python objects")
            if math.prod(shape) * max(dtype.itemsize, 1) > MAX_ARRAY_BYTES:
                raise ValueError(f"array {info.filename} of shape {shape} is larger than allowed")


def read_npz(path: str | Path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file written by morphquad (no pickles; headers checked first).

    Raises
    ------
    InputFileError
        The file is missing, truncated, not an ``.npz`` archive, holds too many or too large
        arrays or Python objects, or lacks a ``required`` array.
    """
    import zipfile

    try:
        _headers(path)
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("a single array, not an .npz archive")
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputFileError(f"{path}: no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, TypeError) as exc:
        why = "not an .npz archive" if "pickle" in str(exc) else f"truncated, corrupt or too large ({exc})"
        raise InputFileError(f"{path}: not a morphquad plan file: {why}") from None
    missing = [k for k in required if k not in data]
    if missing:
        raise InputFileError(f"{path}: not a morphquad plan file: lacks {', '.join(missing)}")
    return data


def save_trajectory(path: str | Path, trajectory: PolyTrajectory, **extra) -> Path:
    """Write the exact coefficients and durations of ``trajectory`` (atomic); ``extra`` arrays are
    stored beside them."""
    return atomic_write(
        path,
        lambda fh: np.savez(fh, coefficients=trajectory.coefficients, durations_s=trajectory.durations_s, **extra),
    )


def trajectory_from_arrays(data: dict[str, np.ndarray], source: str) -> PolyTrajectory:
    """The trajectory of a plan file's arrays (dtype, shape, finiteness and size checked)."""
    c, d = np.asarray(data["coefficients"]), np.asarray(data["durations_s"])
    why = None
    if c.dtype.kind != "f" or d.dtype.kind != "f":
        why = f"coefficients and durations_s must be floating point, got {c.dtype} and {d.dtype}"
    elif c.ndim != 3 or d.ndim != 1 or c.shape[0] != d.size or c.shape[2] not in (4, 5):
        why = f"coefficients (M, n, 4|5) and durations_s (M,) do not match: {c.shape}, {d.shape}"
    elif not 0 < d.size <= MAX_PIECES or not 2 <= c.shape[1] <= MAX_COEFFICIENTS:
        why = f"{d.size} pieces of {c.shape[1]} coefficients (at most {MAX_PIECES} of {MAX_COEFFICIENTS})"
    elif not (np.all(np.isfinite(c)) and np.all(np.isfinite(d))):
        why = "coefficients or durations_s hold NaN or infinite values"
    elif np.any(d <= 0):
        why = "a piece duration is <= 0"
    if why:
        raise InputFileError(f"{source}: inconsistent plan arrays: {why}")
    lap = float(d.sum())
    if lap > MAX_LAP_S:
        raise InputFileError(
            f"{source}: the plan's lap is {lap:.4g} s, longer than the {MAX_LAP_S:g} s a plan may have"
        )
    if np.abs(c).max() > 1e12:
        raise InputFileError(f"{source}: the plan's coefficients exceed 1e12: not a plan morphquad wrote")
    return PolyTrajectory(c.astype(float), d.astype(float))


def load_trajectory(path: str | Path) -> PolyTrajectory:
    """The trajectory of a file written by :func:`save_trajectory`.

    Raises
    ------
    InputFileError
        Not a plan file (see :func:`read_npz`), or its arrays are inconsistent (dtype, shapes,
        non-finite values, a duration <= 0, too many pieces, a lap beyond :data:`MAX_LAP_S`).
    """
    return trajectory_from_arrays(read_npz(path, ("coefficients", "durations_s")), str(path))


def save_plan_npz(result: Any, path: str | Path, provenance: dict | None = None) -> Path:
    """Exact coefficients and durations of a :class:`~morphquad.planning.result.PlanResult` plus
    what a flight needs (waypoints, the full vehicle, limits) and the provenance; reload with
    :func:`read_plan`."""
    from morphquad.model.vehicle_file import vehicle_to_mapping
    from morphquad.scenarios.crossings import crossing_arrays

    w = result.waypoints
    items = tuple(x.crossing for x in w if x.crossing is not None)
    extra = crossing_arrays(items) if len(items) == len(w) else {}
    check = getattr(result, "map_check", None)
    if check is not None:  # the map a flight of this plan is checked against (read_plan validates it)
        extra["map_points_m"] = np.ascontiguousarray(check.index.points_m, dtype=np.float64)
        extra["map_bounds_m"] = np.asarray(check.bounds_m, dtype=np.float64)
        extra["map_clearance_m"] = np.array(float(check.margin_m))
    return save_trajectory(
        path,
        result.trajectory,
        scenario=np.array(result.scenario_name),
        vehicle=np.array(result.vehicle.name),
        vehicle_json=np.array(json.dumps(vehicle_to_mapping(result.vehicle))),
        provenance_json=np.array(to_json(provenance or {})),
        mode=np.array(result.mode),
        status=np.array(result.status.value),
        waypoint_centers_m=np.array([x.center_m for x in w]).reshape(-1, 3),
        waypoint_radii_m=np.array([x.radius_m for x in w]),
        waypoint_times_s=np.array([x.time_s for x in w]),
        limits=np.array(to_json(dataclasses.asdict(result.limits))),
        external_acceleration_mps2=np.asarray(result.flatness.external_acceleration_mps2, dtype=float),
        point_gates=np.array(bool(result.point_gates)),
        **extra,
    )


class _Arrays:
    """Typed access to a plan file's arrays, each problem an :class:`InputFileError` naming it."""

    def __init__(self, data: dict[str, np.ndarray], source: str):
        self.data, self.source = data, source

    def fail(self, key: str, why: str) -> InputFileError:
        return InputFileError(f"{self.source}: array '{key}' {why}; not a plan morphquad wrote (re-plan)")

    def get(self, key: str) -> np.ndarray:
        if key not in self.data:
            raise InputFileError(f"{self.source}: plan file lacks '{key}' (flight metadata); re-plan with this version")
        return np.asarray(self.data[key])

    def text(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        a = self.get(key)
        if a.dtype.kind != "U" or a.ndim != 0 or len(str(a)) > MAX_TEXT:
            raise self.fail(key, f"must be one text of at most {MAX_TEXT} characters (got {a.dtype}, shape {a.shape})")
        s = str(a)
        if choices is not None and s not in choices:
            raise self.fail(key, f"is {s[:40]!r}, not one of {', '.join(choices)}")
        return s

    def floats(self, key: str, shape: tuple[int | None, ...], *, low: float = -1e6, high: float = 1e6) -> np.ndarray:
        a = self.get(key)
        ok_shape = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape, strict=True))
        if a.dtype.kind not in "fiu" or not ok_shape:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            raise self.fail(key, f"must be numbers of shape {want}, got {a.dtype} {a.shape}")
        a = a.astype(float)
        finite = a[np.isfinite(a)] if key == "crossing_opening_m" else a  # unused vertices are NaN
        if finite.size and (not np.all(np.isfinite(finite)) or finite.min() < low or finite.max() > high):
            raise self.fail(key, f"must be finite numbers in [{low:g}, {high:g}]")
        return a

    def flag(self, key: str) -> bool:
        a = self.get(key)
        if a.dtype.kind != "b" or a.ndim != 0:
            raise self.fail(key, f"must be one boolean, got {a.dtype} {a.shape}")
        return bool(a)

    def ints(self, key: str, n: int, low: int, high: int) -> np.ndarray:
        a = self.get(key)
        if a.dtype.kind not in "iu" or a.shape != (n,) or (n and (a.min() < low or a.max() > high)):
            raise self.fail(key, f"must be {n} whole numbers in [{low}, {high}], got {a.dtype} {a.shape}")
        return a.astype(np.int64)


def _crossings(arr: _Arrays, n_waypoints: int, centers: np.ndarray, radii: np.ndarray) -> tuple:
    from morphquad.scenarios.crossings import Crossing

    if "crossing_radius_m" not in arr.data:
        return tuple(Crossing(i, 0, "ball", centers[i].copy(), float(radii[i])) for i in range(n_waypoints))
    radius = arr.floats("crossing_radius_m", (None,), low=0.0, high=1e4)
    n = radius.size
    if n > MAX_WAYPOINTS:
        raise arr.fail("crossing_radius_m", f"lists {n} crossings, more than {MAX_WAYPOINTS}")
    nvert = arr.ints("crossing_nvert", n, 0, 1000)
    opening = arr.floats("crossing_opening_m", (n, None, 2), low=-1e4, high=1e4)
    if n and nvert.max() > opening.shape[1]:
        raise arr.fail("crossing_nvert", "names more vertices than crossing_opening_m holds")
    shapes = arr.get("crossing_shape")
    if n == 0 and shapes.shape == (0,):  # (older files store no crossings as an empty float array)
        shapes = shapes.astype(np.str_)
    if shapes.dtype.kind != "U" or shapes.shape != (n,):
        raise arr.fail("crossing_shape", f"must be {n} texts, got {shapes.dtype} {shapes.shape}")
    known = {"ball", "triangle", "rectangle", "pentagon", "hexagon", "polygon"}
    if not set(shapes.tolist()) <= known:
        raise arr.fail("crossing_shape", f"names an unknown shape (known: {', '.join(sorted(known))})")
    waypoint = arr.ints("crossing_waypoint", n, 0, max(n_waypoints - 1, 0))
    section = arr.ints("crossing_section", n, 0, 10_000)
    center = arr.floats("crossing_center_m", (n, 3), low=-1e6, high=1e6)
    rotation = arr.floats("crossing_rotation", (n, 3, 3), low=-1.0 - 1e-9, high=1.0 + 1e-9)
    out = []
    for k in range(n):
        m = int(nvert[k])
        ball = m == 0
        if not ball and not np.all(np.isfinite(opening[k, :m])):
            raise arr.fail("crossing_opening_m", f"crossing {k}: a vertex is not finite")
        out.append(
            Crossing(
                int(waypoint[k]),
                int(section[k]),
                str(shapes[k]),
                center[k].copy(),
                float(radius[k]),
                None if ball else rotation[k].copy(),
                None if ball else opening[k, :m].copy(),
            )
        )
    return tuple(out)


def _stored_vehicle(arr: _Arrays, vname: str) -> Any:
    from morphquad.input_files import parse_json
    from morphquad.model.presets import get_preset
    from morphquad.model.vehicle_file import vehicle_from_mapping

    if "vehicle_json" in arr.data:
        text = arr.text("vehicle_json")
        try:
            return vehicle_from_mapping(parse_json(text, f"{arr.source}:vehicle"), source=f"{arr.source}:vehicle")
        except ValueError as exc:
            raise InputFileError(f"{arr.source}: the stored vehicle is invalid: {exc}") from None
    try:
        return get_preset(vname)
    except KeyError:
        raise InputFileError(f"{arr.source}: vehicle {vname!r} is not a preset; pass --vehicle FILE") from None


def check_vehicle_fits(source: str, stored: Any, vehicle: Any, arm_min_m: float, arm_max_m: float) -> None:
    """Refuse flying a plan whose arm lengths ``[arm_min_m, arm_max_m]`` the given vehicle cannot
    have; log a warning when it is another vehicle that can (a model mismatch on purpose?)."""
    tol = 1e-3
    if arm_min_m < vehicle.arm_length_min_m - tol or arm_max_m > vehicle.arm_length_max_m + tol:
        kind = "rigid" if vehicle.is_rigid else "morphing"
        raise InputFileError(
            f"{source}: the plan was made for vehicle '{stored.name}' and moves the arm over "
            f"{arm_min_m:.3f}..{arm_max_m:.3f} m; vehicle '{vehicle.name}' ({kind}, arm "
            f"{vehicle.arm_length_min_m:.3f}..{vehicle.arm_length_max_m:.3f} m) cannot: re-plan for it, or keep the "
            "plan's vehicle and give the other one as --plant-vehicle (a model mismatch)"
        )
    from morphquad.model.vehicle_file import vehicle_to_mapping

    if vehicle_to_mapping(vehicle) != vehicle_to_mapping(stored):
        log.warning(
            "the plan was made for vehicle '%s'; the controller flies it with the model of '%s'",
            stored.name,
            vehicle.name,
        )


@dataclasses.dataclass(frozen=True)
class StoredPlan:
    """What a plan file holds, validated (:func:`read_plan`).

    Attributes
    ----------
    path : Path                       the ``plan.npz`` read
    trajectory : PolyTrajectory
    scenario_name, mode, status : str
    vehicle : VehicleParams           the vehicle the plan was made for
    limits : Limits
    flatness : FlatnessOptions        the external acceleration it was planned for
    point_gates : bool
    crossings : tuple of Crossing     every ball and gate section, in flight order
    waypoint_times_s : ndarray (W,)   planned crossing times
    map : StoredMap or None           a plan through a map: the map its flight is checked against
    """

    path: Path
    trajectory: PolyTrajectory
    scenario_name: str
    mode: str
    status: str
    vehicle: Any
    limits: Any
    flatness: Any
    point_gates: bool
    crossings: tuple
    waypoint_times_s: np.ndarray
    map: StoredMap | None = None


@dataclasses.dataclass(frozen=True)
class StoredMap:
    """The map a plan file stores (validated by :func:`read_plan`).

    Attributes
    ----------
    points_m : ndarray (N, 3)   the raw points, m (finite, N >= 1, within 10 km of each other)
    bounds_m : ndarray (2, 3)   the box the frame must stay in, [low; high], m
    clearance_m : float         the clearance the plan kept from the points, m
    """

    points_m: np.ndarray
    bounds_m: np.ndarray
    clearance_m: float


MAP_ARRAYS = ("map_points_m", "map_bounds_m", "map_clearance_m")
"""The arrays of a plan through a map (all or none)."""


def _stored_map(arr: _Arrays) -> StoredMap | None:
    present = [k for k in MAP_ARRAYS if k in arr.data]
    if not present:
        return None
    if len(present) < len(MAP_ARRAYS):
        missing = ", ".join(k for k in MAP_ARRAYS if k not in arr.data)
        raise arr.fail(present[0], f"comes without {missing} (a plan through a map stores all three)")
    from morphquad.maps.cloud import MAX_EXTENT_M

    pts = arr.floats("map_points_m", (None, 3))
    if len(pts) == 0:
        raise arr.fail("map_points_m", "holds no point")
    if float((pts.max(axis=0) - pts.min(axis=0)).max()) > MAX_EXTENT_M:
        raise arr.fail("map_points_m", f"spans more than {MAX_EXTENT_M:g} m")
    bounds = arr.floats("map_bounds_m", (2, 3))
    if not np.all(bounds[1] > bounds[0]) or float((bounds[1] - bounds[0]).max()) > MAX_EXTENT_M:
        raise arr.fail("map_bounds_m", f"must be [low; high] with low < high, at most {MAX_EXTENT_M:g} m apart")
    clearance = arr.floats("map_clearance_m", (), low=0.0, high=1.0)
    return StoredMap(np.ascontiguousarray(pts), bounds, float(clearance))


def read_plan(path: str | Path) -> StoredPlan:
    """A ``plan.npz`` (or the folder holding it) with every array checked (module docstring).

    Raises
    ------
    InputFileError
        Not a plan file, an array that is not what morphquad writes (named), or the stored vehicle
        invalid (or not a preset, for files without ``vehicle_json``).
    """
    from morphquad.flatness.map import FlatnessOptions
    from morphquad.planning.result import PlanStatus
    from morphquad.scenarios.schema import Limits

    p = Path(path)
    if p.is_dir():
        p = p / "plan.npz"
    data = read_npz(p, ("coefficients", "durations_s"))
    traj = trajectory_from_arrays(data, str(p))
    arr = _Arrays(data, str(p))
    name, vname = arr.text("scenario"), arr.text("vehicle")
    mode = arr.text("mode", ("morphing", "rigid"))
    status = arr.text("status", tuple(s.value for s in PlanStatus))
    radii = arr.floats("waypoint_radii_m", (None,), low=0.0, high=1e4)
    n = radii.size
    if n > MAX_WAYPOINTS:
        raise arr.fail("waypoint_radii_m", f"lists {n} waypoints, more than {MAX_WAYPOINTS}")
    centers = arr.floats("waypoint_centers_m", (n, 3))
    times = arr.floats("waypoint_times_s", (n,), low=0.0, high=traj.duration_s * (1 + 1e-9))
    ext = np.zeros(3)
    if "external_acceleration_mps2" in data:
        ext = arr.floats("external_acceleration_mps2", (3,), low=-100, high=100)
    return StoredPlan(
        path=p,
        trajectory=traj,
        scenario_name=name,
        mode=mode,
        status=status,
        vehicle=_stored_vehicle(arr, vname),
        limits=_limits(arr, Limits),
        flatness=FlatnessOptions(external_acceleration_mps2=(float(ext[0]), float(ext[1]), float(ext[2]))),
        point_gates=arr.flag("point_gates") if "point_gates" in data else False,
        crossings=_crossings(arr, n, centers, radii),
        waypoint_times_s=times,
        map=_stored_map(arr),
    )


def _limits(arr: _Arrays, cls: Any) -> Any:
    from morphquad.input_files import parse_json

    raw = parse_json(arr.text("limits"), f"{arr.source}:limits")
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(raw, dict) or not set(raw) <= names:
        raise arr.fail("limits", f"must be a JSON table of {', '.join(sorted(names))}")
    for k, v in raw.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise arr.fail("limits", f"field {k} must be a finite number or null, got {v!r}")
    return cls(**raw)
