"""The planner's cost and gradient in one compiled call (numba): MINCO solve, sampling at the
quadrature nodes, flatness map, penalties (eq. 15), the flatness VJP, the chain to the
coefficients and durations, and MINCO's adjoint.  It composes the kernels of
:mod:`morphquad.planning.minco`, :mod:`morphquad.planning.kernels` and
:mod:`morphquad.flatness.kernels` (the only implementations of that math).
"""

from __future__ import annotations

import numba
import numpy as np

from morphquad.flatness.kernels import flat_backward, flat_forward
from morphquad.planning.kernels import accumulate_gradients, penalty_kernel, sample_pieces
from morphquad.planning.minco import (minco_duration_gradient, minco_energy, minco_factorize, minco_solve,
                                      minco_solve_transposed)

MAX_ORDER = 5


@numba.njit(cache=True, error_model="numpy")
def cost_kernel(s, durations, points, head, tail, dtab, nodes, gamma, table, mu, consts, energy_weight,
                min_n, min_opc, coeffs, grad_points, grad_t, grad_tail):
    """Evaluate ``T_sum + rho + w_E E`` and its gradient w.r.t. points, durations and tail.

    Parameters
    ----------
    s : int; durations (M,); points (M-1, 4); head, tail (s, 4); dtab (>= 6, 2s);
    nodes (J,) in [0, 1]; gamma (J,) trapezoid weights; table penalty rows; mu smoothing;
    consts flatness constants; energy_weight; min_n, min_opc flatness guards.
    Outputs: coeffs (M, 2s, 4); grad_points (M-1, 4); grad_t (M,); grad_tail (s, 4).

    Returns
    -------
    (code, bad_sample, total_time, penalty, energy): code 0 ok, 1/2 flatness singularity, 3 MINCO.
    """
    n = 2 * s
    m_pieces = durations.size
    size = n * m_pieces
    dim = coeffs.shape[2]  # 4: (x, y, z, l); 5: plus the yaw
    ab = np.empty((4 * s + 1, size))
    minco_factorize(s, durations, dtab, ab)
    b = np.zeros((size, dim))
    for k in range(s):
        for d in range(dim):
            b[k, d] = head[k, d]
            b[size - s + k, d] = tail[k, d]
    for i in range(m_pieces - 1):
        for d in range(dim):
            b[2 * s - 1 + n * i, d] = points[i, d]
    minco_solve(s, ab, b)
    for i in range(m_pieces):
        for m in range(n):
            for d in range(dim):
                v = b[n * i + m, d]
                if not np.isfinite(v):
                    return 3, -1, 0.0, 0.0, 0.0
                coeffs[i, m, d] = v
    nj = nodes.size
    ns = m_pieces * nj
    der = np.empty((MAX_ORDER + 1, m_pieces, nj, dim))
    sample_pieces(coeffs, durations, nodes, dtab, MAX_ORDER, der)
    pos = np.empty((ns, 3))
    vel = np.empty((ns, 3))
    acc = np.empty((ns, 3))
    jerk = np.empty((ns, 3))
    snap = np.empty((ns, 3))
    ell = np.empty(ns)
    elld = np.empty(ns)
    elldd = np.empty(ns)
    ellddd = np.empty(ns)
    sw = np.empty(ns)
    psi = np.zeros(ns)
    psid = np.zeros(ns)
    psidd = np.zeros(ns)
    for i in range(m_pieces):
        for j in range(nj):
            r = i * nj + j
            for d in range(3):
                pos[r, d] = der[0, i, j, d]
                vel[r, d] = der[1, i, j, d]
                acc[r, d] = der[2, i, j, d]
                jerk[r, d] = der[3, i, j, d]
                snap[r, d] = der[4, i, j, d]
            ell[r] = der[0, i, j, 3]
            elld[r] = der[1, i, j, 3]
            elldd[r] = der[2, i, j, 3]
            ellddd[r] = der[3, i, j, 3]
            if dim > 4:
                psi[r] = der[0, i, j, 4]
                psid[r] = der[1, i, j, 4]
                psidd[r] = der[2, i, j, 4]
            sw[r] = durations[i] / (nj - 1) * gamma[j]
    quat = np.empty((ns, 4))
    om = np.empty((ns, 3))
    omd = np.empty((ns, 3))
    thrust = np.empty(ns)
    torque = np.empty((ns, 3))
    f = np.empty((ns, 4))
    cos_t = np.empty(ns)
    servo = np.zeros(ns)
    rate = np.zeros(ns)
    bad, code = flat_forward(vel, acc, jerk, snap, psi, psid, psidd, ell, elld, elldd, ellddd, consts, min_n,
                             min_opc, quat, om, omd, thrust, torque, f, cos_t, servo, rate)
    if code != 0:
        return code, bad, 0.0, 0.0, 0.0
    total = np.zeros(ns)
    g_f = np.zeros((ns, 4))
    g_cos = np.zeros(ns)
    g_servo = np.zeros(ns)
    g_rate = np.zeros(ns)
    g_om = np.zeros((ns, 3))
    g_thrust = np.zeros(ns)
    g_z = np.zeros(ns)
    g_v = np.zeros((ns, 3))
    g_l = np.zeros(ns)
    penalty_kernel(table, mu, sw, f, cos_t, servo, rate, om, thrust, pos, vel, ell, total, g_f, g_cos, g_servo,
                   g_rate, g_om, g_thrust, g_z, g_v, g_l)
    o_vel = np.empty((ns, 3))
    o_acc = np.empty((ns, 3))
    o_jerk = np.empty((ns, 3))
    o_snap = np.empty((ns, 3))
    o_psi = np.empty(ns)
    o_psid = np.empty(ns)
    o_psidd = np.empty(ns)
    o_ell = np.empty(ns)
    o_elld = np.empty(ns)
    o_elldd = np.empty(ns)
    o_ellddd = np.empty(ns)
    zero3 = np.zeros((ns, 3))
    flat_backward(vel, acc, jerk, snap, psi, psid, psidd, ell, elld, elldd, ellddd, consts, g_thrust, g_om, zero3,
                  zero3, g_f, g_cos, g_servo, g_rate, o_vel, o_acc, o_jerk, o_snap, o_psi, o_psid, o_psidd, o_ell,
                  o_elld, o_elldd, o_ellddd)
    g = np.zeros((MAX_ORDER, m_pieces, nj, dim))  # orders 0..4
    penalty = 0.0
    for i in range(m_pieces):
        grad_t[i] = 1.0
        piece_pen = 0.0
        for j in range(nj):
            r = i * nj + j
            piece_pen += total[r]
            g[0, i, j, 2] = g_z[r]
            g[0, i, j, 3] = g_l[r] + o_ell[r]
            for d in range(3):
                g[1, i, j, d] = g_v[r, d] + o_vel[r, d]
                g[2, i, j, d] = o_acc[r, d]
                g[3, i, j, d] = o_jerk[r, d]
                g[4, i, j, d] = o_snap[r, d]
            g[1, i, j, 3] = o_elld[r]
            g[2, i, j, 3] = o_elldd[r]
            g[3, i, j, 3] = o_ellddd[r]
            if dim > 4:
                g[0, i, j, 4] = o_psi[r]
                g[1, i, j, 4] = o_psid[r]
                g[2, i, j, 4] = o_psidd[r]
        penalty += piece_pen
        grad_t[i] += piece_pen / durations[i]  # quadrature factor T_i / kappa
    grad_c = np.zeros((m_pieces, n, dim))
    accumulate_gradients(g, der, durations, nodes, dtab, grad_c, grad_t)
    energy = 0.0
    if energy_weight > 0.0:
        energy = minco_energy(s, coeffs, durations, dtab, grad_c, grad_t, energy_weight)
    lam = grad_c.reshape(size, dim)
    minco_solve_transposed(s, ab, lam)
    minco_duration_gradient(s, coeffs, durations, dtab, lam, grad_t)
    for i in range(m_pieces - 1):
        for d in range(dim):
            grad_points[i, d] = lam[2 * s - 1 + n * i, d]
    for k in range(s):
        for d in range(dim):
            grad_tail[k, d] = lam[size - s + k, d]
    total_time = 0.0
    for i in range(m_pieces):
        total_time += durations[i]
    return 0, -1, total_time, penalty, energy
