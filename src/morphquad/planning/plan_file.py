"""The plan file ``plan.npz``: the exact trajectory (coefficients and durations) and what else a
plan stores beside it (the scenario, the vehicle, the gates, the limits, the provenance).

Every reader of plans (``report/``, the CLI) goes through :func:`read_npz` and
:func:`load_trajectory`; :func:`save_trajectory` writes the file atomically.  Arrays only: no
pickles are read.

Array names: ``coefficients`` (M, n, D) per-piece coefficients in local time (D = 4: x, y, z in m
and the arm length l in m; D = 5 adds the yaw in rad) and ``durations_s`` (M,) the piece durations;
the others are written by :func:`morphquad.report.plan_report.write_plan_npz`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morphquad.errors import InputFileError
from morphquad.io_utils import atomic_write
from morphquad.planning.polynomial import PolyTrajectory


def read_npz(path: str | Path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file written by morphquad (no pickles).

    Raises
    ------
    InputFileError
        The file is missing, truncated, not an ``.npz`` archive, or lacks a ``required`` array.
    """
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("a single array, not an .npz archive")
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputFileError(f"{path}: no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        why = "not an .npz archive" if "pickle" in str(exc) else f"truncated or corrupt ({exc})"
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


def load_trajectory(path: str | Path) -> PolyTrajectory:
    """The trajectory of a file written by :func:`save_trajectory`.

    Raises
    ------
    InputFileError
        Not a plan file (see :func:`read_npz`), or its arrays are inconsistent (shapes, non-finite
        values, a duration <= 0).
    """
    data = read_npz(path, ("coefficients", "durations_s"))
    c, d = np.asarray(data["coefficients"]), np.asarray(data["durations_s"])
    if (
        c.ndim != 3
        or d.ndim != 1
        or c.shape[0] != d.size
        or c.shape[2] not in (4, 5)
        or d.size == 0
        or not np.all(np.isfinite(c))
        or not np.all(np.isfinite(d))
        or np.any(d <= 0)
    ):
        raise InputFileError(f"{path}: inconsistent plan arrays {c.shape}, {d.shape}")
    return PolyTrajectory(c, d)
