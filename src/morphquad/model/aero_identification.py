"""Identification of the aerodynamic terms of the model from a flight log: linear drag, quadratic
drag and translational lift (the terms of :class:`~morphquad.model.params.VehicleParams` that the
plant, the flatness map and the controller use).

Model (world frame, z up; ``z_b`` the body z axis, ``f_j`` the rotor thrusts)::

    a + g e3 - (sum f_j / m) z_b = -c1 v - c2 |v| v + (k_L / m) |v_perp|^2 z_b + b

with ``|v_perp|^2 = |v|^2 - (v . z_b)^2`` (airspeed in the rotor plane) and a constant ``b`` that
takes whatever steady acceleration the log holds (a mass error, a mean disturbance).  Linear in
``(c1, c2, k_L, b)``: bounded least squares with ``c1, c2, k_L >= 0`` on every sample and axis.
The acceleration is the log's ``a_lin`` columns when present, else the Savitzky-Golay derivative of
the velocity; both are smoothed with the same filter as the thrust so that the two sides line up.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import InputError, InputFileError
from morphquad.model.params import VehicleParams

LOG_COLUMNS = ("t", "v_x", "v_y", "v_z", "q_w", "q_x", "q_y", "q_z", "u_1", "u_2", "u_3", "u_4")
"""Columns a drag log must have (names as in ``flight.csv``; ``a_lin_x/y/z`` optional)."""


@dataclass(frozen=True)
class AeroFit:
    """Result of :func:`identify_aero`.

    Attributes
    ----------
    drag_coeff_per_s, drag_quadratic_per_m, translational_lift_n_per_mps2 : float
        The fitted coefficients (the ``VehicleParams`` field names).
    bias_mps2 : (3,)            the constant acceleration the fit attributed to the rest
    r_squared : float           fraction of the residual acceleration's variance explained
    residual_rms_mps2 : float   RMS of what is left
    std_errors : (3,)           standard errors of (c1, c2, k_L)
    num_samples : int
    max_speed_mps : float       the fastest sample (the fit holds up to about this speed)
    """

    drag_coeff_per_s: float
    drag_quadratic_per_m: float
    translational_lift_n_per_mps2: float
    bias_mps2: np.ndarray
    r_squared: float
    residual_rms_mps2: float
    std_errors: np.ndarray
    num_samples: int
    max_speed_mps: float

    def apply(self, vehicle: VehicleParams) -> VehicleParams:
        """``vehicle`` with the fitted aerodynamic coefficients (and an assumption saying so)."""
        note = (
            f"identified from a flight log: drag {self.drag_coeff_per_s:.4g} 1/s + {self.drag_quadratic_per_m:.4g} "
            f"|v| 1/m, lift {self.translational_lift_n_per_mps2:.4g} N/(m/s)^2 (R^2 {self.r_squared:.3f}, up to "
            f"{self.max_speed_mps:.1f} m/s)"
        )
        return dataclasses.replace(
            vehicle,
            drag_coeff_per_s=self.drag_coeff_per_s,
            drag_quadratic_per_m=self.drag_quadratic_per_m,
            translational_lift_n_per_mps2=self.translational_lift_n_per_mps2,
            assumptions=tuple(vehicle.assumptions) + (note,),
        )


def _smooth(x: np.ndarray, window: int, deriv: int, dt: float) -> np.ndarray:
    from scipy.signal import savgol_filter

    return savgol_filter(x, window, 3, deriv=deriv, delta=dt, axis=0)


def identify_aero(
    vehicle: VehicleParams,
    t_s,
    velocity_mps,
    quaternion_wxyz,
    rotor_thrust_n,
    acceleration_mps2=None,
    *,
    smoothing_window_s: float = 0.05,
    min_speed_mps: float = 0.0,
) -> AeroFit:
    """Fit drag and lift (module docstring) from time-major samples.

    Parameters
    ----------
    vehicle : VehicleParams        mass from here
    t_s : (N,)                     strictly increasing, s
    velocity_mps : (N, 3)          world frame
    quaternion_wxyz : (N, 4)       body -> world
    rotor_thrust_n : (N, 4)        measured (telemetry k_T w^2) rotor thrusts
    acceleration_mps2 : (N, 3), optional   world frame (default: derivative of the velocity)
    smoothing_window_s : float     Savitzky-Golay window (default 0.05 s)
    min_speed_mps : float          samples slower than this are left out (default 0)

    Raises
    ------
    InputError
        Shapes, non-finite values, too few samples, or a log too slow to tell drag from noise.
    """
    from scipy.optimize import lsq_linear

    from morphquad.model.rotation import quat_to_rotmat

    t = np.asarray(t_s, dtype=float)
    v = np.asarray(velocity_mps, dtype=float)
    q = np.asarray(quaternion_wxyz, dtype=float)
    f = np.asarray(rotor_thrust_n, dtype=float)
    n = t.size
    if t.ndim != 1 or v.shape != (n, 3) or q.shape != (n, 4) or f.shape != (n, 4):
        raise InputError(
            f"identify_aero: need t (N,), velocity (N, 3), quaternion (N, 4), rotor thrust (N, 4); "
            f"got {t.shape}, {v.shape}, {q.shape}, {f.shape}"
        )
    for name, arr in (("t", t), ("velocity", v), ("quaternion", q), ("rotor thrust", f)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"identify_aero: {name} holds NaN or infinite values")
    norms = np.linalg.norm(q, axis=1)
    off = np.flatnonzero(np.abs(norms - 1.0) > 0.1)
    if off.size:
        k = int(off[0])
        raise InputError(
            f"identify_aero: the quaternion of sample {k} (q_w..q_z) has norm {norms[k]:.3g}, not 1: "
            "not a body-to-world attitude (all zero?)"
        )
    q = q / norms[:, None]
    dt = np.diff(t)
    if n < 50 or np.any(dt <= 0):
        raise InputError(f"identify_aero: need at least 50 samples at increasing times, got {n}")
    h = float(np.median(dt))
    window = max(5, int(round(smoothing_window_s / h)) | 1)
    if 2 * window >= n:
        raise InputError(f"identify_aero: the log ({n} samples) is shorter than twice the smoothing window ({window})")
    acc = (
        _smooth(v, window, 1, h)
        if acceleration_mps2 is None
        else _smooth(np.asarray(acceleration_mps2, dtype=float), window, 0, h)
    )
    z = quat_to_rotmat(q)[:, :, 2]
    thrust = _smooth(f.sum(axis=1), window, 0, h)
    vs = _smooth(v, window, 0, h)
    zs = _smooth(z, window, 0, h)
    zs /= np.linalg.norm(zs, axis=1, keepdims=True)
    m = vehicle.mass_kg
    lhs = acc + np.array([0.0, 0.0, GRAVITY_MPS2]) - (thrust / m)[:, None] * zs
    speed = np.linalg.norm(vs, axis=1)
    vperp2 = np.maximum(speed**2 - np.sum(vs * zs, axis=1) ** 2, 0.0)
    keep = np.zeros(n, dtype=bool)
    keep[window : n - window] = True
    keep &= speed >= min_speed_mps
    if keep.sum() < 20:
        raise InputError(f"identify_aero: only {int(keep.sum())} usable samples (faster than {min_speed_mps} m/s)")
    if speed[keep].max() < 1.0:
        raise InputError(f"identify_aero: the log never exceeds {speed[keep].max():.2f} m/s; drag and lift need speed")
    cols = [-vs, -speed[:, None] * vs, (vperp2 / m)[:, None] * zs]
    rows = np.stack([c[keep] for c in cols], axis=-1)  # (K, 3 axes, 3 coefficients)
    k = int(keep.sum())
    a_mat = np.zeros((3 * k, 6))
    a_mat[:, :3] = rows.reshape(3 * k, 3)
    a_mat[:, 3:] = np.tile(np.eye(3), (k, 1))
    y = lhs[keep].reshape(3 * k)
    scale = np.maximum(np.abs(a_mat).max(axis=0), 1e-12)
    sol = lsq_linear(a_mat / scale, y, bounds=(np.r_[np.zeros(3), np.full(3, -np.inf)], np.full(6, np.inf)))
    theta = sol.x / scale
    res = y - a_mat @ theta
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / ss_tot if ss_tot > 0 else float("nan")
    dof = max(3 * k - 6, 1)
    sigma2 = float(np.sum(res**2)) / dof
    try:
        cov = sigma2 * np.linalg.inv(a_mat.T @ a_mat)
        std = np.sqrt(np.maximum(np.diag(cov)[:3], 0.0))
    except np.linalg.LinAlgError:
        std = np.full(3, np.nan)
    return AeroFit(
        drag_coeff_per_s=float(theta[0]),
        drag_quadratic_per_m=float(theta[1]),
        translational_lift_n_per_mps2=float(theta[2]),
        bias_mps2=theta[3:].copy(),
        r_squared=r2,
        residual_rms_mps2=float(np.sqrt(np.mean(res**2))),
        std_errors=std,
        num_samples=k,
        max_speed_mps=float(speed[keep].max()),
    )


def read_log_csv(path: str | Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named columns of a log CSV (:func:`morphquad.input_files.read_csv_columns`)."""
    from morphquad.input_files import read_csv_columns

    return read_csv_columns(path, columns)


def identify_aero_csv(path: str | Path, vehicle: VehicleParams, **kw) -> AeroFit:
    """:func:`identify_aero` on a log CSV with :data:`LOG_COLUMNS` (``flight.csv`` has them)."""
    from morphquad.input_files import read_csv_columns

    acc_cols = ("a_lin_x", "a_lin_y", "a_lin_z")
    cols = read_csv_columns(path, LOG_COLUMNS, optional=acc_cols)
    acc = np.column_stack([cols[c] for c in acc_cols]) if all(c in cols for c in acc_cols) else None
    try:
        return identify_aero(
            vehicle,
            cols["t"],
            np.column_stack([cols["v_x"], cols["v_y"], cols["v_z"]]),
            np.column_stack([cols[f"q_{c}"] for c in "wxyz"]),
            np.column_stack([cols[f"u_{j}"] for j in range(1, 5)]),
            acc,
            **kw,
        )
    except InputError as exc:
        raise InputFileError(f"{path}: {exc}") from None
