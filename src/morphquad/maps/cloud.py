"""Point clouds from files: PLY (binary and ASCII, via ``plyfile``), PCD (ASCII, binary and
binary-compressed, via ``pypcd4``), NumPy ``.npy`` / ``.npz`` (N x 3) and OctoMap ``.bt`` (the
occupied leaves, via ``octomap-python``).  Every reader returns an (N, 3) float64 array in metres,
world frame z up, and :func:`check_cloud` refuses what cannot be a metric map.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morphquad.errors import MapInputError

MAX_EXTENT_M = 10_000.0
"""A cloud wider than this in any axis is taken for the wrong units (millimetres?)."""
MIN_EXTENT_M = 0.01
"""A cloud whose points all lie within this (every axis) is taken for the wrong units (kilometres?)."""
SUFFIXES = (".ply", ".pcd", ".npy", ".npz", ".bt")


def read_cloud(path: str | Path, *, field: str = "map.file") -> np.ndarray:
    """The points of a cloud file, (N, 3) float64 in metres, checked by :func:`check_cloud`.

    Parameters
    ----------
    path : path of a ``.ply``, ``.pcd``, ``.npy``, ``.npz`` or ``.bt`` file
    field : the scenario field that named the file (for messages)

    Raises
    ------
    MapInputError
        Unknown suffix, unreadable file, no x/y/z, empty, non-finite or wrong-unit cloud; the
        message names the file and the field.
    """
    p = Path(path)
    where = f"{p}: {field}"
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise MapInputError(f"{where}: unknown cloud format {p.suffix!r} (use {', '.join(SUFFIXES)})")
    if not p.is_file():
        raise MapInputError(f"{where}: no such file")
    try:
        pts = {".ply": _read_ply, ".pcd": _read_pcd, ".npy": _read_npy, ".npz": _read_npz, ".bt": _read_bt}[suffix](p)
    except MapInputError as exc:
        raise MapInputError(f"{where}: {exc}") from None
    except Exception as exc:  # each reader's own errors (format, truncation, encoding)
        raise MapInputError(f"{where}: cannot read the {suffix[1:].upper()} file: {_one_line(exc)}") from None
    return check_cloud(pts, where)


def _one_line(exc: Exception) -> str:
    errors = getattr(exc, "errors", None)
    if callable(errors):  # pypcd4 validates its header with pydantic
        try:
            bad = sorted({".".join(str(x) for x in e["loc"]) for e in errors()})
            return f"invalid header (missing or bad: {', '.join(bad)})"
        except Exception:  # pragma: no cover - not a pydantic error after all
            pass
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:197] + "..."


def check_cloud(points: np.ndarray, where: str) -> np.ndarray:
    """``points`` as a C-contiguous (N, 3) float64 array, or :class:`MapInputError` naming ``where``
    if it is empty, holds a NaN or infinity, or is in the wrong units (extent above
    :data:`MAX_EXTENT_M`, or every point within :data:`MIN_EXTENT_M`)."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MapInputError(f"{where}: expected N x 3 coordinates, got shape {pts.shape}")
    if not np.issubdtype(pts.dtype, np.number) or np.issubdtype(pts.dtype, np.complexfloating):
        raise MapInputError(f"{where}: coordinates must be real numbers, got dtype {pts.dtype}")
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    if len(pts) == 0:
        raise MapInputError(f"{where}: the cloud is empty")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        first = int(np.argmax(bad))
        raise MapInputError(f"{where}: {int(bad.sum())} points with NaN or infinite coordinates (first: point {first})")
    extent = pts.max(axis=0) - pts.min(axis=0)
    if extent.max() > MAX_EXTENT_M:
        raise MapInputError(
            f"{where}: the cloud spans {extent.max():.4g} m, above {MAX_EXTENT_M:g} m: wrong units? (give metres)"
        )
    if len(pts) > 1 and extent.max() < MIN_EXTENT_M:
        raise MapInputError(
            f"{where}: every point lies within {extent.max() * 1e3:.3g} mm, below {MIN_EXTENT_M * 1e3:g} mm: "
            "wrong units? (give metres)"
        )
    return pts


def _xyz(names: tuple[str, ...] | list[str], get) -> np.ndarray:
    lower = {n.lower(): n for n in names}
    missing = [a for a in "xyz" if a not in lower]
    if missing:
        raise MapInputError(f"no {'/'.join(missing)} field (has {', '.join(names) or 'none'})")
    return np.column_stack([np.asarray(get(lower[a]), dtype=np.float64) for a in "xyz"])


def _read_ply(path: Path) -> np.ndarray:
    from plyfile import PlyData

    ply = PlyData.read(str(path))
    if "vertex" not in ply:
        raise MapInputError("no 'vertex' element")
    v = ply["vertex"].data
    return _xyz(list(v.dtype.names or ()), lambda n: v[n])


def _read_pcd(path: Path) -> np.ndarray:
    from pypcd4 import PointCloud

    pc = PointCloud.from_path(path)
    return _xyz(list(pc.fields), lambda n: pc.numpy((n,))[:, 0])


def _points_array(a: np.ndarray, what: str) -> np.ndarray:
    if a.dtype.names:  # a structured array with x, y, z fields
        return _xyz(list(a.dtype.names), lambda n: a[n])
    if a.ndim != 2 or a.shape[1] != 3:
        raise MapInputError(f"{what} must be N x 3 (metres), got shape {a.shape}")
    return a


def _read_npy(path: Path) -> np.ndarray:
    return _points_array(np.load(path, allow_pickle=False), "the array")


def _read_npz(path: Path) -> np.ndarray:
    with np.load(path, allow_pickle=False) as z:
        names = list(z.files)
        if "points" in names:
            key = "points"
        elif len(names) == 1:
            key = names[0]
        else:
            raise MapInputError(f"holds {', '.join(names) or 'no arrays'}: name the cloud 'points'")
        return _points_array(z[key], f"array {key!r}")


def _read_bt(path: Path) -> np.ndarray:
    """The centres of the occupied voxels at the tree's resolution (pruned leaves expanded)."""
    try:
        import octomap
    except ImportError:  # pragma: no cover - a core dependency
        from morphquad.errors import ExtraNotInstalledError

        raise ExtraNotInstalledError("reading .bt needs octomap-python (pip install octomap-python)") from None
    with open(path, "rb") as fh:  # the binding aborts on a file that is not an OcTree: check the header
        head = fh.read(64)
    if not head.startswith(b"# Octomap OcTree binary file"):
        raise MapInputError("not an OctoMap binary tree (.bt) file")
    tree = octomap.OcTree(str(path).encode())
    res = float(tree.getResolution())
    centres, sizes = [], []
    for leaf in tree.begin_leafs():
        if tree.isNodeOccupied(leaf):
            centres.append(leaf.getCoordinate())
            sizes.append(leaf.getSize())
    if not centres:
        return np.zeros((0, 3))
    c = np.asarray(centres, dtype=np.float64)
    s = np.asarray(sizes, dtype=np.float64)
    out = [c[s <= res * 1.5]]
    for centre, size in zip(c[s > res * 1.5], s[s > res * 1.5], strict=True):
        k = int(round(size / res))
        offs = (np.arange(k) - (k - 1) / 2.0) * res
        g = np.stack(np.meshgrid(offs, offs, offs, indexing="ij"), axis=-1).reshape(-1, 3)
        out.append(centre + g)
    return np.concatenate(out)


def write_cloud(points: np.ndarray, path: str | Path) -> None:
    """Write (N, 3) points (metres) as ``.npy`` (float64) or binary little-endian ``.ply`` (float64
    x, y, z), by the suffix.  The caller stages the path (outputs are all or nothing)."""
    p = Path(path)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if p.suffix.lower() == ".npy":
        np.save(p, pts)
        return
    if p.suffix.lower() != ".ply":
        raise MapInputError(f"{p}: write .npy or .ply")
    from plyfile import PlyData, PlyElement

    v = np.empty(len(pts), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    v["x"], v["y"], v["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    PlyData([PlyElement.describe(v, "vertex")], text=False, byte_order="<").write(str(p))
