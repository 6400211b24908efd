"""L-BFGS with the Lewis-Overton weak-Wolfe line search (as GCOPTER / TOGT use).

The weak-Wolfe bracketing search (Lewis & Overton 2013) suits costs that are only piecewise
smooth (our smoothed-L1 penalties): it needs no interpolation, only the sufficient-decrease
condition ``f(x + a d) <= f + c1 a g^T d`` and the weak curvature condition
``g(x + a d)^T d >= c2 g^T d``, bisecting or doubling the step until both hold.
A cost that raises :class:`~morphquad.errors.MorphquadError` or returns a non-finite value at a
trial point is treated as +inf (the step is shortened).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.errors import MorphquadError, PlanningFailedError
from morphquad.planning.options import LbfgsOptions


@numba.njit(cache=True)
def _two_loop(s_mat, y_mat, count, newest, g):
    """L-BFGS direction ``-H g`` from the ``count`` most recent pairs (circular buffer).

    The updates of the direction are explicit loops (no temporary array per pair); the same
    operations as the array expressions, so the same rounding."""
    mem, n = s_mat.shape
    d = -g
    alpha = np.zeros(mem)
    rho = np.zeros(mem)
    for k in range(count):
        i = (newest - k) % mem
        rho[i] = 1.0 / np.dot(y_mat[i], s_mat[i])
        a = rho[i] * np.dot(s_mat[i], d)
        alpha[i] = a
        for j in range(n):
            d[j] -= a * y_mat[i, j]
    if count > 0:
        i = newest % mem
        scale = np.dot(s_mat[i], y_mat[i]) / np.dot(y_mat[i], y_mat[i])
        for j in range(n):
            d[j] *= scale
    for k in range(count - 1, -1, -1):
        i = (newest - k) % mem
        beta = rho[i] * np.dot(y_mat[i], d)
        c = alpha[i] - beta
        for j in range(n):
            d[j] += c * s_mat[i, j]
    return d


@numba.njit(cache=True)
def _direction(s_mat, y_mat, count, newest, g):
    """:func:`_two_loop`'s direction ``d`` and its slope ``d . g`` (one compiled call)."""
    d = _two_loop(s_mat, y_mat, count, newest, g)
    return d, np.dot(d, g)


@numba.njit(cache=True)
def _trial(x, step, d):
    """``x + step d`` (the same two roundings per entry as the array expression)."""
    out = np.empty_like(x)
    for j in range(x.size):
        out[j] = x[j] + step * d[j]
    return out


@numba.njit(cache=True)
def _all_finite(g):
    """Whether every entry of ``g`` is finite."""
    for v in g.flat:
        if not np.isfinite(v):
            return False
    return True


@numba.njit(cache=True)
def _max_abs(a):
    """``max |a_j|`` (0 for an empty array)."""
    m = 0.0
    for v in a.flat:
        m = max(m, abs(v))
    return m


@numba.njit(cache=True)
def _accept(s_mat, y_mat, newest, x, xn, g, gn, tolerance):
    """After a step ``x -> xn``: store the pair ``(xn - x, gn - g)`` after ``newest`` when its
    curvature ``s . y > 1e-12 y . y``, and test convergence ``|gn|_inf <= tolerance max(1, |xn|_inf)``.

    Returns (stored, converged).  One compiled call for what were eight array operations per
    iteration (the same dot products and differences, so the same rounding)."""
    s_v = xn - x
    y_v = gn - g
    stored = np.dot(s_v, y_v) > 1e-12 * np.dot(y_v, y_v)
    if stored:
        i = (newest + 1) % s_mat.shape[0]
        for j in range(s_v.size):  # element loops: a row assignment compiles numba's shape-error path
            s_mat[i, j] = s_v[j]
            y_mat[i, j] = y_v[j]
    return stored, _max_abs(gn) <= tolerance * max(1.0, _max_abs(xn))


def _line_search(call, x, f, d, dg, step, opts: LbfgsOptions):
    """Lewis-Overton's weak-Wolfe search along ``d`` (slope ``dg`` at ``x``, cost ``f``) from
    ``step``: the last trial point, its cost and gradient, and whether it met both conditions."""
    lo, hi = 0.0, np.inf
    xn, fn, gn = x, np.inf, None
    for _ in range(opts.max_line_search):
        xn = _trial(x, step, d)
        fn, gn = call(xn)
        if not (fn <= f + opts.c1 * step * dg):
            hi = step
            if opts.interpolate and lo == 0.0 and np.isfinite(fn):
                # minimiser of the quadratic through f, the slope dg at 0 and fn at step,
                # kept within [0.1, 0.5] of the step (safeguarded backtracking)
                curv = fn - f - dg * step
                trial = -dg * step * step / (2.0 * curv) if curv > 0 else 0.5 * step
                step = min(max(trial, 0.1 * step), 0.5 * step)
                continue
        elif float(np.dot(gn, d)) < opts.c2 * dg:
            lo = step
        else:
            return xn, fn, gn, True
        step = 0.5 * (lo + hi) if np.isfinite(hi) else 2.0 * lo
    return xn, fn, gn, False


class LbfgsStatus(str, Enum):
    """Why the optimiser stopped."""

    CONVERGED = "converged"
    STALLED = "stalled"
    MAX_ITERATIONS = "max_iterations"
    LINE_SEARCH_FAILED = "line_search_failed"


@dataclass(frozen=True)
class LbfgsMemory:
    """The correction pairs of a finished run, to warm-start the next one on a nearby cost.

    ``s``, ``y`` (memory, n) circular buffers; ``count`` pairs held; ``newest`` the last index.
    """

    s: np.ndarray
    y: np.ndarray
    count: int
    newest: int


@dataclass(frozen=True)
class LbfgsResult:
    """Outcome of :func:`minimize_lbfgs`."""

    x: np.ndarray
    cost: float
    gradient: np.ndarray
    iterations: int
    evaluations: int
    status: LbfgsStatus
    memory: LbfgsMemory | None = None


def minimize_lbfgs(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    options: LbfgsOptions | None = None,
    memory: LbfgsMemory | None = None,
) -> LbfgsResult:
    """Minimise ``fun(x) -> (f, g)`` from ``x0``.

    ``memory`` (from a previous result on the same variables) seeds the curvature pairs, so a
    sequence of nearby problems (augmented-Lagrangian rounds) does not restart from steepest
    descent each time.
    """
    opts = options or LbfgsOptions()
    evals = 0

    def call(x):
        nonlocal evals
        evals += 1
        try:
            f, g = fun(x)
        except (MorphquadError, np.linalg.LinAlgError, FloatingPointError):
            return np.inf, None
        if g is None or not math.isfinite(f):
            return np.inf, None
        g = np.asarray(g, dtype=float)
        if not _all_finite(g):
            return np.inf, None
        return float(f), g

    x = np.array(x0, dtype=float)
    f, g = call(x)
    if not np.isfinite(f):
        raise PlanningFailedError(
            "the cost is undefined at the initial guess (a flatness singularity or a singular MINCO system)"
        )
    s_mat = np.zeros((opts.memory, x.size))
    y_mat = np.zeros((opts.memory, x.size))
    count, newest = 0, -1
    if memory is not None and memory.s.shape == s_mat.shape:
        s_mat[:], y_mat[:] = memory.s, memory.y
        count, newest = memory.count, memory.newest
    past = deque([f], maxlen=opts.past + 1)
    status = LbfgsStatus.MAX_ITERATIONS
    it = 0
    for it in range(1, opts.max_iterations + 1):  # noqa: B007 - the count is reported after the loop
        d, dg = _direction(s_mat, y_mat, count, newest, g)
        if dg >= 0:  # not a descent direction: restart
            count = 0
            d, dg = -g, -float(np.dot(g, g))
        step = 1.0 if count else min(1.0, 1.0 / max(float(np.linalg.norm(g)), 1e-300))
        xn, fn, gn, accepted = _line_search(call, x, f, d, dg, step, opts)
        if not accepted:
            if np.isfinite(fn) and fn < f:  # take the decrease we found
                pass
            else:
                status = LbfgsStatus.LINE_SEARCH_FAILED
                break
        stored, converged = _accept(s_mat, y_mat, newest, x, xn, g, gn, opts.gradient_tolerance)
        if stored:
            newest = (newest + 1) % opts.memory
            count = min(count + 1, opts.memory)
        x, f, g = xn, fn, gn
        if converged:
            status = LbfgsStatus.CONVERGED
            break
        past.append(f)
        if len(past) == past.maxlen and (past[0] - f) <= opts.relative_decrease * max(1.0, abs(f)):
            status = LbfgsStatus.STALLED
            break
    return LbfgsResult(x, f, g, it, evals, status, LbfgsMemory(s_mat, y_mat, count, newest))
