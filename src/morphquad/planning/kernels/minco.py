"""MINCO (Wang et al. 2022, the paper's ref. [20]): minimum-control piecewise polynomials.

For ``s`` (4: minimum snap, degree-7 pieces; 3: minimum jerk, degree 5), ``M`` pieces with
durations ``T`` and ``M - 1`` intermediate points ``q``, head and tail derivatives up to order
``s - 1``, the optimal coefficients solve the banded linear system ``A(T) c = b(q, head, tail)``:

* head rows: ``x_1^(k)(0) = head_k``, k < s;
* joint i, row 0: ``x_i(T_i) = q_i``; rows 1..2s-1: ``x_i^(k)(T_i) - x_{i+1}^(k)(0) = 0``, k < 2s-1;
* tail rows: ``x_M^(k)(T_M) = tail_k``, k < s.

With unknowns ordered piece by piece and GCOPTER's row order the matrix has bandwidths
``kl = ku = 2s``.  It is LU-factorised in band storage without pivoting (as GCOPTER does;
the tests check it against LAPACK's pivoted ``gbsv``), O(M); the same factors solve the adjoint
system ``A^T lam = dK/dc``.  The gradient of a cost ``K(c, T)`` is ``dK/db = lam`` and
``dK/dT_i = dK/dT_i|explicit - lam^T (dA/dT_i) c``, where only the rows that evaluate piece i
at ``T_i`` depend on ``T_i``: ``d/dT x_i^(k)(T_i) = x_i^(k+1)(T_i)``.
All kernels are compiled with numba and shared with the planner's fused cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.errors import OptionsError
from morphquad.planning.polynomial import derivative_table


@numba.njit(cache=True)
def _row_order(s, j, last):
    """Derivative order evaluated at T_i by row j of piece i's block (GCOPTER's row order)."""
    if last:
        return j  # tail rows: orders 0..s-1
    if j < s - 1:
        return s + j  # continuity of orders s..2s-2 first
    if j == s - 1:
        return 0  # the position row x_i(T_i) = q_i
    return j - s  # continuity of orders 0..s-1


@numba.njit(cache=True)
def _block(s, i, m_pieces):
    """(is the tail, first row, row count) of the rows that evaluate piece i at its end."""
    n = 2 * s
    last = i == m_pieces - 1
    return last, (n * m_pieces - s if last else s + n * i), (s if last else n)


@numba.njit(cache=True, error_model="numpy")
def minco_factorize(s, durations, dtab, ab):
    """Build ``A(T)`` in row-band storage ``ab[i, kl + j - i]`` (kl = ku = 2s; ab (size, 4s + 1))
    and LU it in place.

    Row order inside joint i (GCOPTER's, so that no pivoting is needed): continuity of
    derivatives s..2s-2, then the position row, then continuity of derivatives 0..s-1.  A row's
    band is contiguous, so the elimination's inner loops run over contiguous memory.
    """
    n = 2 * s
    m_pieces = durations.size
    size = n * m_pieces
    kl = ku = 2 * s
    ab[:, :] = 0.0
    for k in range(s):
        ab[k, kl] = dtab[k, k]
    for i in range(m_pieces):
        t = durations[i]
        last, base, nrows = _block(s, i, m_pieces)
        for j in range(nrows):
            order = _row_order(s, j, last)
            r = base + j
            p = 1.0
            for m in range(order, n):
                col = n * i + m
                ab[r, kl + col - r] = dtab[order, m] * p
                p *= t
            if not last and j != s - 1:
                col = n * (i + 1) + order
                ab[r, kl + col - r] = -dtab[order, order]
    # LU without pivoting (L unit-lower stored left of the diagonal)
    for k in range(size):
        piv = ab[k, kl]
        jend = min(k + ku, size - 1) + 1
        for i in range(k + 1, min(k + kl, size - 1) + 1):
            off = kl + k - i  # column k in row i
            l = ab[i, off] / piv
            ab[i, off] = l
            if l != 0.0:
                for j in range(k + 1, jend):
                    ab[i, off + j - k] -= l * ab[k, kl + j - k]


@numba.njit(cache=True, error_model="numpy")
def minco_solve(s, ab, b):
    """Solve ``L U x = b`` in place (b: (size, D); ab from :func:`minco_factorize`)."""
    size, dim = b.shape
    kl = ku = 2 * s
    for i in range(size):
        for k in range(max(0, i - kl), i):
            l = ab[i, kl + k - i]
            if l != 0.0:
                for d in range(dim):
                    b[i, d] -= l * b[k, d]
    for i in range(size - 1, -1, -1):
        for j in range(i + 1, min(i + ku, size - 1) + 1):
            u = ab[i, kl + j - i]
            if u != 0.0:
                for d in range(dim):
                    b[i, d] -= u * b[j, d]
        inv = 1.0 / ab[i, kl]
        for d in range(dim):
            b[i, d] *= inv


@numba.njit(cache=True, error_model="numpy")
def minco_solve_transposed(s, ab, g):
    """Solve ``(L U)^T lam = g`` in place (g: (size, D))."""
    size, dim = g.shape
    kl = ku = 2 * s
    for i in range(size):  # U^T y = g
        for k in range(max(0, i - ku), i):
            u = ab[k, kl + i - k]
            if u != 0.0:
                for d in range(dim):
                    g[i, d] -= u * g[k, d]
        inv = 1.0 / ab[i, kl]
        for d in range(dim):
            g[i, d] *= inv
    for i in range(size - 1, -1, -1):  # L^T lam = y
        for k in range(i + 1, min(i + kl, size - 1) + 1):
            l = ab[k, kl + i - k]
            if l != 0.0:
                for d in range(dim):
                    g[i, d] -= l * g[k, d]


@numba.njit(cache=True, error_model="numpy")
def minco_duration_gradient(s, coeffs, durations, dtab, lam, grad_t):
    """Add the implicit part ``-lam^T (dA/dT_i) c`` to grad_t (M,)."""
    n = 2 * s
    m_pieces, _, dim = coeffs.shape
    for i in range(m_pieces):
        t = durations[i]
        last, base, nrows = _block(s, i, m_pieces)
        for j in range(nrows):
            order = _row_order(s, j, last)
            k1 = order + 1
            r = base + j
            for d in range(dim):
                acc = 0.0
                for m in range(n - 1, k1 - 1, -1):
                    acc = acc * t + coeffs[i, m, d] * dtab[k1, m]
                grad_t[i] -= lam[r, d] * acc


@numba.njit(cache=True, error_model="numpy")
def minco_energy(s, coeffs, durations, dtab, grad_c, grad_t, weight):
    """``weight * sum_i int_0^T_i |x_i^(s)|^2``; adds its gradients into grad_c and grad_t."""
    n = 2 * s
    m_pieces, _, dim = coeffs.shape
    total = 0.0
    for i in range(m_pieces):
        t = durations[i]
        for a in range(s, n):
            for b in range(s, n):
                p = a + b - 2 * s + 1
                dd = dtab[s, a] * dtab[s, b]
                tp = t**p
                for d in range(dim):
                    cc = coeffs[i, a, d] * coeffs[i, b, d]
                    total += weight * dd / p * tp * cc
                    grad_c[i, a, d] += 2.0 * weight * dd / p * tp * coeffs[i, b, d]
                    grad_t[i] += weight * dd * t ** (p - 1) * cc
    return total


@dataclass(frozen=True)
class MincoGradient:
    """Gradient of a cost w.r.t. MINCO's parameters.

    Attributes
    ----------
    points : (M - 1, D)
    durations : (M,)
    head, tail : (s, D)
    """

    points: np.ndarray
    durations: np.ndarray
    head: np.ndarray
    tail: np.ndarray


class Minco:
    """Reusable MINCO solver for a fixed order ``s``, piece count ``M`` and dimension ``D``.

    Parameters
    ----------
    s : int
        Control order (2, 3 or 4).
    num_pieces : int
    dim : int
    """

    def __init__(self, s: int, num_pieces: int, dim: int):
        if s not in (2, 3, 4):
            raise OptionsError(f"MINCO order s must be 2, 3 or 4, got {s}")
        if num_pieces < 1:
            raise OptionsError("MINCO needs at least one piece")
        self.s, self.num_pieces, self.dim = s, num_pieces, dim
        self.n = 2 * s
        self.size = self.n * num_pieces
        self.dtab = np.ascontiguousarray(derivative_table(self.n, self.n))
        self.point_rows = 2 * s - 1 + self.n * np.arange(num_pieces - 1)
        self._ab = np.zeros((self.size, 4 * s + 1))
        self.coefficients: np.ndarray | None = None
        self.durations: np.ndarray | None = None

    def solve(self, head: np.ndarray, tail: np.ndarray, points: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """Solve for the coefficients.

        Parameters
        ----------
        head, tail : (s, D)   derivatives 0..s-1 at the start and the end
        points : (M - 1, D)   intermediate points
        durations : (M,)      piece durations, s (> 0)

        Returns
        -------
        ndarray (M, 2s, D)  coefficients (also kept for :meth:`propagate_gradient`)
        """
        durations = np.ascontiguousarray(durations, dtype=float)
        minco_factorize(self.s, durations, self.dtab, self._ab)
        b = np.zeros((self.size, self.dim))
        b[: self.s] = head
        b[self.point_rows] = points
        b[self.size - self.s :] = tail
        minco_solve(self.s, self._ab, b)
        if not np.all(np.isfinite(b)):
            raise np.linalg.LinAlgError(f"MINCO system singular for durations {durations}")
        coefficients = b.reshape(self.num_pieces, self.n, self.dim)
        self.durations, self.coefficients = durations, coefficients
        return coefficients

    def propagate_gradient(self, grad_coeffs: np.ndarray, grad_durations: np.ndarray) -> MincoGradient:
        """Adjoint of :meth:`solve`: from ``dK/dc`` (M, 2s, D) and explicit ``dK/dT`` (M,)."""
        lam = np.array(grad_coeffs, dtype=float).reshape(self.size, self.dim)
        minco_solve_transposed(self.s, self._ab, lam)
        g_t = np.array(grad_durations, dtype=float)
        minco_duration_gradient(self.s, self.coefficients, self.durations, self.dtab, lam, g_t)
        return MincoGradient(
            points=lam[self.point_rows].copy(),
            durations=g_t,
            head=lam[: self.s].copy(),
            tail=lam[self.size - self.s :].copy(),
        )

    def energy(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Control effort ``sum_i int_0^T_i |x_i^(s)|^2 dt`` and its explicit gradients.

        Returns
        -------
        value : float
        grad_coeffs : (M, 2s, D)
        grad_durations : (M,)
        """
        gc = np.zeros_like(self.coefficients)
        gt = np.zeros(self.num_pieces)
        val = minco_energy(self.s, self.coefficients, self.durations, self.dtab, gc, gt, 1.0)
        return float(val), gc, gt
