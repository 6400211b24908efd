"""Identification of the arm-length dynamics of eq. (4) (with offset d) from samples.

Two stages:

1. *Equation error*: smooth ``l`` with a Savitzky-Golay filter to get ``l'`` and ``l''``, then
   solve ``l'' = a l' + b l + c alpha + d`` by linear least squares.
2. *Output error* (refinement): simulate eq. (4) driven by the measured servo angle from the
   measured initial state and minimise the arm-length residual over ``(a, b, c, d)``
   (``scipy.optimize.least_squares``, started from stage 1).

The quality is reported on the simulated output: ``R^2 = 1 - SS_res / SS_tot`` and the
residual RMS, so a model that is not second order shows a worse R^2.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.errors import InputError, InputFileError
from morphquad.model.arm import ArmDynamics


@dataclass(frozen=True, kw_only=True)
class IdentificationOptions:
    """Options of :func:`identify_arm_dynamics`.

    Parameters
    ----------
    smoothing_window_s : float
        Savitzky-Golay window for the derivative estimates (default 0.05 s).
    smoothing_order : int
        Savitzky-Golay polynomial order (default 3).
    refine : bool
        Run the output-error refinement (default True).
    """

    smoothing_window_s: float = 0.05
    smoothing_order: int = 3
    refine: bool = True


@dataclass(frozen=True)
class ArmFit:
    """Result of :func:`identify_arm_dynamics`.

    Attributes
    ----------
    dynamics : ArmDynamics
        Identified ``(a, b, c, d)``.
    r_squared : float
        Coefficient of determination of the simulated arm length.
    residual_rms_m : float
        RMS of measured minus simulated arm length, m.
    equation_error_dynamics : ArmDynamics
        Stage-1 (equation-error) estimate.
    simulated_arm_length_m : ndarray (N,)
        Arm length simulated with the fitted model.
    num_samples : int
    """

    dynamics: ArmDynamics
    r_squared: float
    residual_rms_m: float
    equation_error_dynamics: ArmDynamics
    simulated_arm_length_m: np.ndarray
    num_samples: int


@numba.njit(cache=True)
def _recurrence(e_steps, alpha, ell0, rate0):
    n = alpha.size
    out = np.empty(n)
    x0, x1 = ell0, rate0
    out[0] = ell0
    for k in range(n - 1):
        e = e_steps[0] if e_steps.shape[0] == 1 else e_steps[k]
        dt_slope = alpha[k + 1] - alpha[k]
        y0 = e[0, 0] * x0 + e[0, 1] * x1 + e[0, 2] * alpha[k] + e[0, 3] * dt_slope + e[0, 4]
        y1 = e[1, 0] * x0 + e[1, 1] * x1 + e[1, 2] * alpha[k] + e[1, 3] * dt_slope + e[1, 4]
        x0, x1 = y0, y1
        out[k + 1] = x0
    return out


def _simulate(theta: np.ndarray, t: np.ndarray, alpha: np.ndarray, ell0: float, rate0: float) -> np.ndarray:
    """Exact discretisation of eq. (4) with the servo angle linear between samples.

    Augmented state ``[l, l', alpha, alpha_slope * dt, 1]``; the transition is the matrix
    exponential of its generator (one per distinct step length).
    """
    a, b, c, d = theta
    dts = np.diff(t)
    uniform = np.allclose(dts, dts[0], rtol=1e-6, atol=0)
    steps = dts[:1] if uniform else dts
    mats = np.empty((steps.size, 2, 5))
    for k, dt in enumerate(steps):
        m = np.zeros((5, 5))
        m[0, 1] = 1.0
        m[1, :] = [b, a, c, 0.0, d]
        m[2, 3] = 1.0 / dt
        mats[k] = expm(m * dt)[:2]
    return _recurrence(mats, alpha, float(ell0), float(rate0))


def identify_arm_dynamics(t_s, servo_angle_rad, arm_length_m, options: IdentificationOptions | None = None) -> ArmFit:
    """Fit ``(a, b, c, d)`` of ``l'' = a l' + b l + c alpha + d`` by least squares.

    Parameters
    ----------
    t_s : array (N,)
        Strictly increasing sample times, s.
    servo_angle_rad : array (N,)
        Servo angle, rad.
    arm_length_m : array (N,)
        Measured arm length, m.
    options : IdentificationOptions, optional

    Returns
    -------
    ArmFit

    Raises
    ------
    ValueError
        Mismatched lengths, too few samples, non-finite values or non-increasing time.
    """
    opts = options or IdentificationOptions()
    t = np.asarray(t_s, dtype=float)
    alpha = np.asarray(servo_angle_rad, dtype=float)
    ell = np.asarray(arm_length_m, dtype=float)
    if not (t.ndim == alpha.ndim == ell.ndim == 1 and t.size == alpha.size == ell.size):
        raise InputError(
            f"t, servo_angle and arm_length must be 1-D of equal length, got {t.shape}, {alpha.shape}, {ell.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(alpha)) and np.all(np.isfinite(ell))):
        raise InputError("identification data contain NaN or infinite values")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("sample times must be strictly increasing")
    h = float(np.median(dt))
    window = max(opts.smoothing_order + 2, int(round(opts.smoothing_window_s / h)) | 1)
    if t.size < max(20, 2 * window):
        raise InputError(f"need at least {max(20, 2 * window)} samples, got {t.size}")
    ell_s = savgol_filter(ell, window, opts.smoothing_order, deriv=0, delta=h)
    ell_d = savgol_filter(ell, window, opts.smoothing_order, deriv=1, delta=h)
    ell_dd = savgol_filter(ell, window, opts.smoothing_order, deriv=2, delta=h)
    inner = slice(window, t.size - window)
    reg = np.column_stack([ell_d, ell_s, alpha, np.ones_like(t)])[inner]
    theta0, *_ = np.linalg.lstsq(reg, ell_dd[inner], rcond=None)
    rate0 = float(ell_d[0])

    def resid(th):
        return _simulate(th, t, alpha, float(ell_s[0]), rate0) - ell

    theta = theta0
    if opts.refine:
        scale = np.maximum(np.abs(theta0), 1e-3)
        sol = least_squares(lambda z: resid(theta0 + z * scale), np.zeros(4), method="lm", max_nfev=400)
        cand = theta0 + sol.x * scale
        if np.all(np.isfinite(cand)) and sol.cost <= 0.5 * np.sum(resid(theta0) ** 2):
            theta = cand
    sim = _simulate(theta, t, alpha, float(ell_s[0]), rate0)
    res = ell - sim
    ss_tot = float(np.sum((ell - ell.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / ss_tot if ss_tot > 0 else float("nan")
    return ArmFit(
        dynamics=ArmDynamics(
            a_per_s=float(theta[0]),
            b_per_s2=float(theta[1]),
            c_m_per_rad_s2=float(theta[2]),
            d_m_per_s2=float(theta[3]),
        ),
        r_squared=r2,
        residual_rms_m=float(np.sqrt(np.mean(res**2))),
        equation_error_dynamics=ArmDynamics(
            a_per_s=float(theta0[0]),
            b_per_s2=float(theta0[1]),
            c_m_per_rad_s2=float(theta0[2]),
            d_m_per_s2=float(theta0[3]),
        ),
        simulated_arm_length_m=sim,
        num_samples=int(t.size),
    )


def read_arm_samples_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a CSV with header ``t,servo_angle,arm_length`` (columns matched by name).

    Returns
    -------
    t_s, servo_angle_rad, arm_length_m : ndarray (N,)

    Raises
    ------
    InputFileError
        Missing columns or non-numeric cells (with the line number).
    """
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            need = ("t", "servo_angle", "arm_length")
            if reader.fieldnames is None or any(k not in reader.fieldnames for k in need):
                raise InputFileError(f"{p}: header must contain {', '.join(need)}; got {reader.fieldnames}")
            rows = []
            for line_no, row in enumerate(reader, start=2):
                try:
                    rows.append([float(row[k]) for k in need])
                except (TypeError, ValueError):
                    raise InputFileError(f"{p}: line {line_no}: non-numeric value in {row}") from None
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read: {exc}") from None
    arr = np.asarray(rows, dtype=float).reshape(-1, 3)
    return arr[:, 0], arr[:, 1], arr[:, 2]


def identify_arm_dynamics_csv(path: str | Path, options: IdentificationOptions | None = None) -> ArmFit:
    """:func:`identify_arm_dynamics` on a CSV of samples (``t,servo_angle,arm_length``)."""
    t, a, ell = read_arm_samples_csv(path)
    try:
        return identify_arm_dynamics(t, a, ell, options)
    except ValueError as exc:
        raise InputFileError(f"{path}: {exc}") from None
