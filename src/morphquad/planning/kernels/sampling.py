"""Compiled sampling of the polynomial pieces (numba, ``cache=True``): derivatives at the quadrature
nodes of a piece through a precomputed basis, their transpose (the chain of the sample gradients to
the coefficients and the duration), and the Horner evaluation of the dense checks.  The math of the
pieces is :mod:`morphquad.planning.polynomial`'s.
"""

from __future__ import annotations

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)


@numba.njit(cache=True, error_model="numpy")
def node_basis(nodes, dtab, orders, n):
    """``B[k, m, j] = m!/(m-k)! nodes_j^(m-k)`` (0 for m < k), shape (orders, n, J).

    With ``c_hat[m] = c[m] T^m`` a piece's k-th derivative at ``t = nodes_j T`` is
    ``T^-k sum_m c_hat[m] B[k, m, j]``: axpy loops over the nodes instead of a Horner chain.
    """
    nj = nodes.size
    b = np.zeros((orders, n, nj))
    for j in range(nj):
        for k in range(orders):
            p = 1.0
            for m in range(k, n):
                b[k, m, j] = dtab[k, m] * p
                p *= nodes[j]
    return b


@numba.njit(cache=True)
def level_bases(kappa, max_level, dtab, orders, n):
    """Nodes and bases of the sub-intervals of sampling levels ``0..max_level``.

    Level ``l`` splits a piece into ``2^l`` equal sub-intervals of ``kappa + 1`` trapezoidal nodes;
    sub-interval ``q`` of level ``l`` is row ``2^l - 1 + q``.  Returns ``sub_nodes``
    (2^(L+1) - 1, kappa + 1), in [0, 1] of the piece, and their :func:`node_basis` rows
    (2^(L+1) - 1, orders, n, kappa + 1).
    """
    rows = (1 << (max_level + 1)) - 1
    nj = kappa + 1
    sub_nodes = np.empty((rows, nj))
    bases = np.empty((rows, orders, n, nj))
    for lev in range(max_level + 1):
        nsub = 1 << lev
        for q in range(nsub):
            r = nsub - 1 + q
            for j in range(nj):
                sub_nodes[r, j] = (q + j / kappa) / nsub
            b = node_basis(sub_nodes[r], dtab, orders, n)
            for k in range(orders):  # element loops, as in lbfgs._accept (compile time)
                for m in range(n):
                    for j in range(nj):
                        bases[r, k, m, j] = b[k, m, j]
    return sub_nodes, bases


@numba.njit(cache=True, error_model="numpy")
def sample_local(coeffs, piece, tau, dtab, orders):
    """``out[k, i, d] = d^k/dt^k x_d`` of piece ``piece[i]`` at its local time ``tau[i]`` (s), k < orders.

    coeffs (M, n, D) in local time; piece (N,) int; tau (N,); dtab (>= orders, n) from
    :func:`~morphquad.planning.polynomial.derivative_table`.  Horner's rule per order: the
    compiled twin of :meth:`~morphquad.planning.polynomial.PolyTrajectory.derivatives` (equal
    to rounding) for the planner's dense checks.  Returns (orders, N, D).
    """
    n, dim = coeffs.shape[1], coeffs.shape[2]
    out = np.empty((orders, tau.size, dim))
    for i in range(tau.size):
        c = coeffs[piece[i]]
        t = tau[i]
        for k in range(orders):
            for d in range(dim):
                acc = c[n - 1, d] * dtab[k, n - 1]
                for m in range(n - 2, k - 1, -1):
                    acc = acc * t + c[m, d] * dtab[k, m]
                out[k, i, d] = acc
    return out


@numba.njit(cache=True, error_model="numpy")
def sample_piece(c, duration, basis, orders, out):
    """``out[k, d, j] = d^k/dt^k x_d(nodes_j T)`` of one piece, k < orders[d] <= out.shape[0].

    c (n, D) coefficients, duration T, basis (>= K, n, J) from :func:`node_basis`, orders (D,)
    the orders needed per dimension (the rest of ``out`` is left as it is), out (K, D, J).
    """
    korders, dim, nj = out.shape
    n = c.shape[0]
    # plain indexing, no row views: at 17 nodes a view per (order, dim, coefficient) cost a third
    # of the time; the m = k term initialises the row (T^0), the others add T^(m-k) c_m B[k, m]
    for k in range(korders):
        for d in range(dim):
            if k >= orders[d]:
                continue
            w = c[k, d]
            for j in range(nj):
                out[k, d, j] = w * basis[k, k, j]
            p = duration
            for m in range(k + 1, n):
                w = c[m, d] * p
                for j in range(nj):
                    out[k, d, j] += w * basis[k, m, j]
                p *= duration


@numba.njit(cache=True, error_model="numpy")
def accumulate_piece(g, der, duration, nodes, basis, orders, grad_c):
    """Chain one piece's sample gradients to its coefficients and duration.

    g (K, D, J) gradients w.r.t. the derivatives of orders 0..K-1 at the nodes; der (K + 1, D, J)
    those derivatives (:func:`sample_piece`, with the same ``orders`` (D,): dimension d has
    gradients of orders below ``orders[d] - 1`` only, the rest of ``g`` is zero and skipped).
    Adds ``sum_jk g[k] d x^(k) / d c`` into grad_c (n, D) and returns the sample-time part
    ``sum_jk g[k] nodes_j x^(k+1)`` (the transpose of :func:`sample_piece` through the same basis).
    """
    korders, dim, nj = g.shape
    n = grad_c.shape[0]
    gt = 0.0
    for k in range(korders):
        for d in range(dim):
            if k + 1 >= orders[d]:
                continue
            gk = g[k, d]
            dk = der[k + 1, d]
            acc = 0.0
            for j in range(nj):
                acc += gk[j] * nodes[j] * dk[j]
            gt += acc
            p = 1.0  # T^(m-k), from m = k
            for m in range(k, n):
                bk = basis[k, m]
                acc = 0.0
                for j in range(nj):
                    acc += bk[j] * gk[j]
                grad_c[m, d] += acc * p
                p *= duration
    return gt
