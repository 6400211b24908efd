"""MINCO (Wang et al. 2022, the paper's ref. [20]): minimum-control piecewise polynomials.

For ``s`` (4: minimum snap, degree-7 pieces; 3: minimum jerk, degree 5), ``M`` pieces with
durations ``T`` and ``M - 1`` intermediate points ``q``, head and tail derivatives up to order
``s - 1``, the optimal coefficients solve the banded linear system ``A(T) c = b(q, head, tail)``:

* head rows: ``x_1^(k)(0) = head_k``, k < s;
* joint i, row 0: ``x_i(T_i) = q_i``; rows 1..2s-1: ``x_i^(k)(T_i) - x_{i+1}^(k)(0) = 0``, k < 2s-1;
* tail rows: ``x_M^(k)(T_M) = tail_k``, k < s.

With unknowns ordered piece by piece this matrix has lower bandwidth ``s + 1`` and upper
bandwidth ``s - 1``; it is LU-factorised once per solve (LAPACK ``gbtrf``, O(M)) and the same
factors solve the adjoint system ``A^T lam = dK/dc`` (``gbtrs`` transposed).  The gradient of a
cost ``K(c, T)`` is then ``dK/db = lam`` and ``dK/dT_i = dK/dT_i|explicit - lam_i^T dA/dT_i c``
where ``dA/dT_i c`` only involves the rows that evaluate piece i at ``T_i``:
``d/dT x_i^(k)(T_i) = x_i^(k+1)(T_i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgbtrf, dgbtrs

from morphquad.planning.polynomial import derivative_table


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
        Control order (3 or 4).
    num_pieces : int
    dim : int
    """

    def __init__(self, s: int, num_pieces: int, dim: int):
        if s not in (2, 3, 4):
            raise ValueError(f"MINCO order s must be 2, 3 or 4, got {s}")
        if num_pieces < 1:
            raise ValueError("need at least one piece")
        self.s, self.num_pieces, self.dim = s, num_pieces, dim
        n = 2 * s
        self.n = n
        self.kl, self.ku = s + 1, s - 1
        self._dtab = derivative_table(n, n)
        size = n * num_pieces
        self.size = size
        # --- static part of A (the "-k!" entries at t = 0 of the next piece, and the head rows)
        rows_t, cols_t, ords_t, piece_t = [], [], [], []  # entries depending on T: A[r, c] = D[k, m] T^(m-k)
        rows_c, cols_c, vals_c = [], [], []
        for k in range(s):
            rows_c.append(k), cols_c.append(k), vals_c.append(self._dtab[k, k])
        self._joint_rows = []  # (piece, row, order) for rows that evaluate piece i at T_i
        for i in range(num_pieces - 1):
            base = s + n * i
            for j in range(n):
                order = 0 if j == 0 else j - 1
                r = base + j
                self._joint_rows.append((i, r, order))
                for m in range(order, n):
                    rows_t.append(r), cols_t.append(n * i + m), ords_t.append((order, m)), piece_t.append(i)
                if j >= 1:
                    rows_c.append(r), cols_c.append(n * (i + 1) + order), vals_c.append(-self._dtab[order, order])
        for k in range(s):
            r = size - s + k
            i = num_pieces - 1
            self._joint_rows.append((i, r, k))
            for m in range(k, n):
                rows_t.append(r), cols_t.append(n * i + m), ords_t.append((k, m)), piece_t.append(i)
        self._rows_t = np.array(rows_t)
        self._cols_t = np.array(cols_t)
        ords = np.array(ords_t)
        self._ord_k, self._ord_m = ords[:, 0], ords[:, 1]
        self._coef_t = self._dtab[self._ord_k, self._ord_m]
        self._pow_t = self._ord_m - self._ord_k
        self._piece_t = np.array(piece_t)
        self._rows_c, self._cols_c, self._vals_c = np.array(rows_c), np.array(cols_c), np.array(vals_c)
        jr = np.array(self._joint_rows)
        self._jr_piece, self._jr_row, self._jr_order = jr[:, 0], jr[:, 1], jr[:, 2]
        self._point_rows = s + n * np.arange(num_pieces - 1)
        self._band_rows = 2 * self.kl + self.ku + 1
        self._lu = None
        self._piv = None
        self.coefficients = None
        self.durations = None

    def _band_index(self, rows, cols):
        return self.kl + self.ku + rows - cols, cols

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
        durations = np.asarray(durations, dtype=float)
        ab = np.zeros((self._band_rows, self.size))
        vals = self._coef_t * durations[self._piece_t] ** self._pow_t
        br, bc = self._band_index(self._rows_t, self._cols_t)
        ab[br, bc] = vals
        br, bc = self._band_index(self._rows_c, self._cols_c)
        ab[br, bc] = self._vals_c
        lu, piv, info = dgbtrf(ab, self.kl, self.ku)
        if info != 0:
            raise np.linalg.LinAlgError(f"MINCO system singular (info={info}); durations {durations}")
        b = np.zeros((self.size, self.dim))
        b[: self.s] = head
        b[self._point_rows] = points
        b[self.size - self.s:] = tail
        x, info = dgbtrs(lu, self.kl, self.ku, b, piv)
        self._lu, self._piv = lu, piv
        self.durations = durations
        self.coefficients = x.reshape(self.num_pieces, self.n, self.dim)
        return self.coefficients

    def propagate_gradient(self, grad_coeffs: np.ndarray, grad_durations: np.ndarray) -> MincoGradient:
        """Adjoint of :meth:`solve`: from ``dK/dc`` (M, 2s, D) and explicit ``dK/dT`` (M,)."""
        lam, info = dgbtrs(self._lu, self.kl, self.ku, grad_coeffs.reshape(self.size, self.dim), self._piv, trans=1)
        c = self.coefficients
        t = self.durations
        # x_i^(k+1)(T_i) for each row that evaluates piece i at its end
        piece, order = self._jr_piece, self._jr_order
        m = np.arange(self.n)
        k1 = order + 1
        e = np.maximum(m[None, :] - k1[:, None], 0)
        fac = self._dtab[k1][:, :] * np.power(t[piece][:, None], e)  # (R, n)
        deriv = np.einsum("rm,rmd->rd", fac, c[piece])
        g_t = np.array(grad_durations, dtype=float).copy()
        np.add.at(g_t, piece, -np.sum(lam[self._jr_row] * deriv, axis=1))
        return MincoGradient(points=lam[self._point_rows].copy(), durations=g_t,
                             head=lam[: self.s].copy(), tail=lam[self.size - self.s:].copy())

    def energy(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Control effort ``sum_i int_0^T_i |x_i^(s)|^2 dt`` and its explicit gradients.

        Returns
        -------
        value : float
        grad_coeffs : (M, 2s, D)
        grad_durations : (M,)
        """
        s, n = self.s, self.n
        c, t = self.coefficients, self.durations
        d = self._dtab[s]
        m = np.arange(s, n)
        # G[a, b](T) = d_a d_b T^(a+b-2s+1) / (a+b-2s+1)
        p = m[:, None] + m[None, :] - 2 * s + 1
        dd = d[m][:, None] * d[m][None, :]
        tp = np.power(t[:, None, None], p[None])  # (M, k, k)
        g = dd / p * tp
        cs = c[:, s:, :]  # (M, k, D)
        gc = np.einsum("iab,ibd->iad", g, cs)
        value = float(np.einsum("iad,iad->", cs, gc))
        grad_c = np.zeros_like(c)
        grad_c[:, s:, :] = 2.0 * gc
        dg = dd * np.power(t[:, None, None], p[None] - 1)
        grad_t = np.einsum("iad,iab,ibd->i", cs, dg, cs)
        return value, grad_c, grad_t
