"""Identification of the arm-length dynamics of eq. (4) (with offset d) from samples taken at
any times: flight logs are sampled irregularly (timestamp jitter of +-10 % is normal), so no
stage assumes a uniform grid.

Model: ``l'' = a l' + b l + c alpha + d`` with the servo angle ``alpha`` linear between samples.

1. *Integral equation error* (linear least squares, no derivatives of noisy data): integrating
   eq. (4) twice from the start ``t_s`` of each segment of about :attr:`IdentificationOptions.segment_s`
   gives ``l - l_s - l'_s (t - t_s) = a (I[l] - l_s (t - t_s)) + b II[l] + c II[alpha] + d (t - t_s)^2 / 2``
   with ``I``, ``II`` the single and double trapezoidal integrals on the sample times and ``l'_s``
   one unknown per segment.
2. *Output error* (refinement): the arm length simulated by the exact discretisation of eq. (4)
   on the sample times (a 4x4 matrix exponential per step, the servo angle linear in each step)
   fitted to the measured one by variable projection: for a given ``(a, b)`` the output is linear
   in ``(c, d)`` and the initial state, which linear least squares gives; ``(a, b)`` are searched
   by ``scipy.optimize.least_squares`` as ``a = -exp(p), b = -exp(q)``, so every candidate model is
   stable (no overflow along a long log).

Quality is reported on the simulated output: ``R^2 = 1 - SS_res / SS_tot`` and the residual RMS.
A log that cannot determine the model (too few samples, a constant arm length or servo angle, a
rank-deficient fit) is refused (:class:`~morphquad.errors.InputError`); a fit that explains less
than :attr:`IdentificationOptions.min_r_squared` of the arm length's variance is a failure
(:class:`~morphquad.errors.IdentificationFailedError`), never a vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.errors import IdentificationFailedError, InputError, InputFileError
from morphquad.model.arm import ArmDynamics

MIN_SAMPLES = 50
"""Fewest samples a fit accepts (four parameters and one unknown rate per segment)."""


@dataclass(frozen=True, kw_only=True)
class IdentificationOptions:
    """Options of :func:`identify_arm_dynamics`.

    Parameters
    ----------
    segment_s : float
        Length of the integration segments of stage 1, s (default 0.5; about the arm's settling
        time: shorter segments track noise, longer ones accumulate it).
    refine : bool
        Run the output-error refinement (default True).
    min_r_squared : float
        Smallest R^2 of the simulated arm length accepted as a fit (default 0.9).
    """

    segment_s: float = 0.5
    refine: bool = True
    min_r_squared: float = 0.9

    def __post_init__(self) -> None:
        from morphquad.errors import OptionsError

        if not (math.isfinite(self.segment_s) and 0 < self.segment_s <= 1e4):
            raise OptionsError(f"segment_s must be in (0, 1e4] s, got {self.segment_s!r}")
        if not (math.isfinite(self.min_r_squared) and self.min_r_squared <= 1):
            raise OptionsError(f"min_r_squared must be <= 1, got {self.min_r_squared!r}")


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
        Stage-1 (integral equation-error) estimate.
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
def _step(a, b, h):
    """Exact step of eq. (4) over ``h`` s with the input linear in the step: ``(phi, g0, g1)`` with
    ``x(h) = phi x(0) + g0 u(0) + g1 u'`` for the state ``x = (l, l')`` and the input
    ``u = c alpha + d`` entering ``l''``.  Taylor series of ``exp`` of the augmented generator
    (degree 18 at a step scaled to ``|A h| <= 1/2``), then squaring for long steps."""
    s = 0
    hs = h
    norm = max(abs(b) * hs, hs + abs(a) * hs)
    while norm > 0.5:
        hs *= 0.5
        norm *= 0.5
        s += 1
    # P = (A hs)^k / k!, accumulated into phi, g0 = sum P e2 hs/(k+1), g1 = sum P e2 hs^2/((k+1)(k+2))
    p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0
    f00, f01, f10, f11 = 0.0, 0.0, 0.0, 0.0
    g0a, g0b, g1a, g1b = 0.0, 0.0, 0.0, 0.0
    for k in range(19):
        f00 += p00
        f01 += p01
        f10 += p10
        f11 += p11
        w0 = hs / (k + 1)
        w1 = hs * hs / ((k + 1) * (k + 2))
        g0a += p01 * w0
        g0b += p11 * w0
        g1a += p01 * w1
        g1b += p11 * w1
        # P <- P (A hs) / (k + 1), A = [[0, 1], [b, a]]
        q00 = (p01 * b) * hs / (k + 1)
        q01 = (p00 + p01 * a) * hs / (k + 1)
        q10 = (p11 * b) * hs / (k + 1)
        q11 = (p10 + p11 * a) * hs / (k + 1)
        p00, p01, p10, p11 = q00, q01, q10, q11
    for _ in range(s):  # E(2 hs) = E(hs)^2 for E = [[phi, g0, g1], [0, 1, hs], [0, 0, 1]]
        n0a = f00 * g1a + f01 * g1b + g0a * hs + g1a
        n0b = f10 * g1a + f11 * g1b + g0b * hs + g1b
        m0a = f00 * g0a + f01 * g0b + g0a
        m0b = f10 * g0a + f11 * g0b + g0b
        f00, f01, f10, f11 = f00 * f00 + f01 * f10, f00 * f01 + f01 * f11, f10 * f00 + f11 * f10, f10 * f01 + f11 * f11
        g0a, g0b, g1a, g1b = m0a, m0b, n0a, n0b
        hs *= 2.0
    return f00, f01, f10, f11, g0a, g0b, g1a, g1b


@numba.njit(cache=True)
def _responses(a, b, t, alpha):
    """Arm-length responses of eq. (4) on the sample times ``t`` (N,): columns (N, 4) are the
    output for input ``alpha`` (c = 1, d = 0), for a unit input (d = 1), for a unit initial
    length and for a unit initial rate.  Exact for an input linear in each step."""
    n = t.size
    out = np.zeros((n, 4))
    xs = np.zeros((4, 2))  # states (l, l') of the four responses
    xs[2, 0] = 1.0
    xs[3, 1] = 1.0
    out[0, 2] = 1.0
    for k in range(n - 1):
        h = t[k + 1] - t[k]
        f00, f01, f10, f11, g0a, g0b, g1a, g1b = _step(a, b, h)
        for r in range(4):
            u0, du = 0.0, 0.0
            if r == 0:
                u0, du = alpha[k], (alpha[k + 1] - alpha[k]) / h
            elif r == 1:
                u0 = 1.0
            l0, v0 = xs[r, 0], xs[r, 1]
            xs[r, 0] = f00 * l0 + f01 * v0 + g0a * u0 + g1a * du
            xs[r, 1] = f10 * l0 + f11 * v0 + g0b * u0 + g1b * du
            out[k + 1, r] = xs[r, 0]
    return out


def _cumtrapz(y: np.ndarray, t: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Trapezoidal integral of ``y`` from the start of each segment (``starts``: segment index of
    every sample, non-decreasing) on the sample times."""
    inc = np.zeros_like(y)
    inc[1:] = 0.5 * (y[1:] + y[:-1]) * np.diff(t)
    first = np.r_[True, starts[1:] != starts[:-1]]
    inc[first] = 0.0
    total = np.cumsum(inc)
    return total - np.maximum.accumulate(np.where(first, total, -np.inf))


def _segments(t: np.ndarray, segment_s: float) -> np.ndarray:
    idx = np.floor((t - t[0]) / segment_s).astype(np.int64)
    _, seg = np.unique(idx, return_inverse=True)
    return seg


def _integral_fit(t: np.ndarray, alpha: np.ndarray, ell: np.ndarray, segment_s: float) -> np.ndarray:
    """Stage 1 (module docstring): ``(a, b, c, d)`` by linear least squares."""
    seg = _segments(t, segment_s)
    first = np.r_[0, np.flatnonzero(np.diff(seg)) + 1]
    t_s = t[first][seg]
    l_s = ell[first][seg]
    tau = t - t_s
    i_l = _cumtrapz(ell, t, seg)
    ii_l = _cumtrapz(i_l, t, seg)
    ii_a = _cumtrapz(_cumtrapz(alpha, t, seg), t, seg)
    reg = np.column_stack([i_l - l_s * tau, ii_l, ii_a, 0.5 * tau**2])
    y = ell - l_s
    # the unknown rate l'_s of each segment multiplies tau there: project it out segment by segment
    tt = np.bincount(seg, weights=tau * tau)
    tt[tt == 0] = 1.0
    reg = reg - tau[:, None] * (np.stack([np.bincount(seg, weights=tau * c) for c in reg.T], axis=1) / tt[:, None])[seg]
    y = y - tau * (np.bincount(seg, weights=tau * y) / tt)[seg]
    scale = np.linalg.norm(reg, axis=0)
    scale[scale == 0] = 1.0
    z = reg / scale
    sv = np.linalg.svd(z, compute_uv=False)
    if sv[-1] <= 1e-9 * sv[0]:
        raise InputError(
            "the log does not determine eq. (4): the arm length and servo angle do not move enough "
            "(record the arm following several different servo angles)"
        )
    theta, *_ = np.linalg.lstsq(z, y, rcond=None)
    return theta / scale


def _project(ab: np.ndarray, t: np.ndarray, alpha: np.ndarray, ell: np.ndarray):
    """For fixed ``(a, b)``: the linear parameters ``(c, d, l0, l0')`` and the simulated output."""
    y = _responses(float(ab[0]), float(ab[1]), t, alpha)
    scale = np.linalg.norm(y, axis=0)
    scale[scale == 0] = 1.0
    lin, *_ = np.linalg.lstsq(y / scale, ell, rcond=None)
    lin = lin / scale
    return lin, y @ lin


def _check_samples(t: np.ndarray, alpha: np.ndarray, ell: np.ndarray) -> None:
    if not (t.ndim == alpha.ndim == ell.ndim == 1 and t.size == alpha.size == ell.size):
        raise InputError(
            f"t, servo_angle and arm_length must be 1-D of equal length, got {t.shape}, {alpha.shape}, {ell.shape}"
        )
    if t.size < MIN_SAMPLES:
        raise InputError(f"need at least {MIN_SAMPLES} samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(alpha)) and np.all(np.isfinite(ell))):
        raise InputError("identification data contain NaN or infinite values")
    if np.any(np.diff(t) <= 0):
        raise InputError("sample times must be strictly increasing")
    if max(np.max(np.abs(t)), np.max(np.abs(alpha)), np.max(np.abs(ell))) > 1e6:
        raise InputError("identification data beyond 1e6 (s, rad or m): not an arm log")
    if np.ptp(ell) <= 1e-9 * max(1.0, float(np.max(np.abs(ell)))):
        raise InputError(f"the arm length is constant ({ell[0]:.6g} m throughout): nothing to identify")
    if np.ptp(alpha) <= 1e-6:
        raise InputError(
            f"the servo angle is constant ({alpha[0]:.6g} rad throughout): eq. (4)'s gain c and offset d "
            "cannot be told apart; record a log in which the servo moves"
        )


def identify_arm_dynamics(t_s, servo_angle_rad, arm_length_m, options: IdentificationOptions | None = None) -> ArmFit:
    """Fit ``(a, b, c, d)`` of ``l'' = a l' + b l + c alpha + d`` (module docstring).

    Parameters
    ----------
    t_s : array (N,)
        Strictly increasing sample times, s (any spacing).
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
    InputError
        Mismatched lengths, too few samples, non-finite values, non-increasing time, or a log that
        cannot determine the model (constant arm length or servo angle, rank-deficient fit).
    IdentificationFailedError
        The fitted model is unstable or explains less than ``options.min_r_squared`` of the log.
    """
    from scipy.optimize import least_squares

    opts = options or IdentificationOptions()
    t = np.asarray(t_s, dtype=float)
    alpha = np.asarray(servo_angle_rad, dtype=float)
    ell = np.asarray(arm_length_m, dtype=float)
    _check_samples(t, alpha, ell)
    t = t - t[0]
    theta0 = _integral_fit(t, alpha, ell, opts.segment_s)
    ab0 = theta0[:2]
    if opts.refine:
        # start from stage 1 where it is stable, else from a well-damped 1 s arm
        p0 = np.log(np.where(ab0 < 0, -ab0, [10.0, 25.0]))
        with np.errstate(all="ignore"):
            sol = least_squares(
                lambda p: _project(-np.exp(p), t, alpha, ell)[1] - ell, p0, method="trf", x_scale=1.0, max_nfev=200
            )
        ab = -np.exp(sol.x)
    else:
        ab = ab0
    lin, sim = _project(ab, t, alpha, ell)
    theta = np.r_[ab, lin[:2]]
    res = ell - sim
    ss_tot = float(np.sum((ell - ell.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / ss_tot
    if not (np.all(np.isfinite(theta)) and theta[0] < 0 and theta[1] < 0 and theta[2] != 0):
        raise IdentificationFailedError(
            f"the fit gives an unstable or input-free arm (a={theta[0]:.4g}, b={theta[1]:.4g}, c={theta[2]:.4g}): "
            "the log does not follow eq. (4)"
        )
    if not r2 >= opts.min_r_squared:
        raise IdentificationFailedError(
            f"the fitted eq. (4) explains only R^2 = {r2:.3f} of the arm length (at least {opts.min_r_squared:g} "
            "needed): the log does not follow a second-order arm, or its columns are not what they are named"
        )
    return ArmFit(
        dynamics=_dynamics(theta),
        r_squared=r2,
        residual_rms_m=float(np.sqrt(np.mean(res**2))),
        equation_error_dynamics=_dynamics(theta0, check=False),
        simulated_arm_length_m=sim,
        num_samples=int(t.size),
    )


def _dynamics(theta: np.ndarray, check: bool = True) -> ArmDynamics:
    d = ArmDynamics(
        a_per_s=float(theta[0]), b_per_s2=float(theta[1]), c_m_per_rad_s2=float(theta[2]), d_m_per_s2=float(theta[3])
    )
    if check:
        d.validate()
    return d


ARM_COLUMNS = ("t", "servo_angle", "arm_length")
"""Columns an arm log must have (names as in ``flight.csv``)."""


def read_arm_samples_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a CSV with header ``t,servo_angle,arm_length`` (columns matched by name;
    :func:`morphquad.input_files.read_csv_columns`).

    Returns
    -------
    t_s, servo_angle_rad, arm_length_m : ndarray (N,)

    Raises
    ------
    InputFileError
        Not UTF-8 text, missing columns or non-numeric cells (with the line number).
    """
    from morphquad.input_files import read_csv_columns

    cols = read_csv_columns(path, ARM_COLUMNS)
    return cols["t"], cols["servo_angle"], cols["arm_length"]


def identify_arm_dynamics_csv(path: str | Path, options: IdentificationOptions | None = None) -> ArmFit:
    """:func:`identify_arm_dynamics` on a CSV of samples (``t,servo_angle,arm_length``)."""
    t, a, ell = read_arm_samples_csv(path)
    try:
        return identify_arm_dynamics(t, a, ell, options)
    except InputError as exc:
        raise InputFileError(f"{path}: {exc}") from None
    except IdentificationFailedError as exc:
        raise IdentificationFailedError(f"{path}: {exc}") from None
