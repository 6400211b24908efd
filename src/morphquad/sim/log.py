"""Simulation log: time-major arrays with named accessors; atomic save/load as ``.npz``."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from morphquad.errors import InputFileError
from morphquad.io_utils import atomic_write
from morphquad.model.rotation import quat_to_euler_zyx


@dataclass(frozen=True)
class SimLog:
    """What a simulation produced (N samples, sample k at ``time_s[k]``).

    Commands at row k are those applied over ``[t_k, t_k+1)`` (the last row repeats).

    Attributes
    ----------
    time_s : (N,)
    position_m, velocity_mps : (N, 3)       world frame
    quaternion_wxyz : (N, 4)                body -> world
    body_rate_radps : (N, 3)
    rotor_speed_radps : (N, 4)              actual (after the motor lag)
    arm_length_m, arm_rate_mps : (N,)
    servo_angle_rad : (N,)                  actual (rate- and range-limited)
    rotor_speed_cmd_radps : (N, 4)          commanded (after clipping to the range)
    servo_angle_cmd_rad : (N,)              commanded
    disturbance_mps2 : (N, 3)
    vehicle_name : str
    aborted : bool                          the run was stopped early (divergence)
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_wxyz: np.ndarray
    body_rate_radps: np.ndarray
    rotor_speed_radps: np.ndarray
    arm_length_m: np.ndarray
    arm_rate_mps: np.ndarray
    servo_angle_rad: np.ndarray
    rotor_speed_cmd_radps: np.ndarray
    servo_angle_cmd_rad: np.ndarray
    disturbance_mps2: np.ndarray
    vehicle_name: str = ""
    aborted: bool = False

    @property
    def num_samples(self) -> int:
        """N."""
        return int(self.time_s.size)

    @property
    def euler_zyx_rad(self) -> np.ndarray:
        """(roll, pitch, yaw), shape (N, 3)."""
        return quat_to_euler_zyx(self.quaternion_wxyz)

    def save_npz(self, path: str | Path) -> Path:
        """Write atomically (temporary file + rename) and return the path."""
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        return atomic_write(path, lambda fh: np.savez_compressed(fh, **data))

    @classmethod
    def load_npz(cls, path: str | Path) -> SimLog:
        """Read a log written by :meth:`save_npz`."""
        try:
            with np.load(path, allow_pickle=False) as z:
                kwargs = {f.name: z[f.name] for f in fields(cls) if f.name in z.files or f.name != "aborted"}
            kwargs.setdefault("aborted", np.array(False))
        except (OSError, KeyError, ValueError) as exc:
            raise InputFileError(f"{path}: not a morphquad simulation log: {exc}") from None
        kwargs["vehicle_name"] = str(kwargs["vehicle_name"])
        kwargs["aborted"] = bool(kwargs["aborted"])
        return cls(**kwargs)
