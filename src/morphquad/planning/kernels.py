"""Compiled hot loops of the planner's cost (numba, ``cache=True``): sampling the pieces at
the quadrature nodes, accumulating the coefficient and duration gradients, and the penalty of
eq. (15) with its gradient.  The math is documented where the Python callers live
(:mod:`morphquad.planning.problem`, :mod:`morphquad.planning.constraints`).
"""

from __future__ import annotations

import numba

# penalty kinds (see constraints.ConstraintSet.kernel_table)
K_ROTOR, K_ARM, K_SERVO, K_SERVO_RATE, K_SPEED, K_TILT, K_RATE_X, K_RATE_Y, K_RATE_Z, K_HEIGHT, K_THRUST = range(11)


@numba.njit(cache=True, error_model="numpy")
def sample_pieces(c, durations, nodes, dtab, max_order, out):
    """``out[k, i, j, d] = d^k/dt^k x_i(nodes[j] * T_i)`` for k <= max_order.

    c (M, n, D), durations (M,), nodes (J,), dtab (>= max_order + 1, n) the factors
    ``m!/(m-k)!``, out (max_order + 1, M, J, D).
    """
    m_pieces, n, dim = c.shape
    nj = nodes.size
    for i in range(m_pieces):
        for j in range(nj):
            t = nodes[j] * durations[i]
            for k in range(max_order + 1):
                for d in range(dim):
                    acc = 0.0
                    # Horner on sum_{m>=k} c_m m!/(m-k)! t^(m-k)
                    for m in range(n - 1, k - 1, -1):
                        acc = acc * t + c[i, m, d] * dtab[k, m]
                    out[k, i, j, d] = acc


@numba.njit(cache=True, error_model="numpy")
def accumulate_gradients(g, der, durations, nodes, dtab, grad_c, grad_t):
    """Chain the sample gradients to the coefficients and the durations.

    g (K, M, J, D) with K = orders 0..K-1 of the sample gradients; der (K + 1, M, J, D) the
    sampled derivatives.  Adds ``sum_jk g[k] d x^(k) / d c`` into grad_c (M, n, D) and the
    sample-time part ``sum_jk g[k] nodes_j x^(k+1)`` into grad_t (M,).
    """
    korders, m_pieces, nj, dim = g.shape
    n = grad_c.shape[1]
    for i in range(m_pieces):
        for j in range(nj):
            t = nodes[j] * durations[i]
            for k in range(korders):
                for d in range(dim):
                    gv = g[k, i, j, d]
                    if gv == 0.0:
                        continue
                    grad_t[i] += gv * nodes[j] * der[k + 1, i, j, d]
                    p = 1.0  # t^(m-k)
                    for m in range(k, n):
                        grad_c[i, m, d] += gv * dtab[k, m] * p
                        p *= t


@numba.njit(cache=True, error_model="numpy", inline="always")
def smoothed_l1(x, mu):
    """Smoothed L1 (GCOPTER): 0 for x <= 0; x^3/mu^2 - x^4/(2 mu^3) below mu; x - mu/2 beyond.

    Returns (value, derivative).
    """
    if x <= 0.0:
        return 0.0, 0.0
    if x >= mu:
        return x - 0.5 * mu, 1.0
    return x * x * x / (mu * mu) - x * x * x * x / (2.0 * mu * mu * mu), 3.0 * x * x / (mu * mu) - 2.0 * x * x * x / (mu * mu * mu)


@numba.njit(cache=True, error_model="numpy")
def penalty_kernel(table, mu, sw, f, cos_tilt, servo, servo_rate, omega, thrust, pos, vel, ell,
                   total, g_f, g_cos, g_servo, g_rate, g_om, g_thrust, g_z, g_v, g_l):
    """Evaluate every penalty row of ``table`` (kind, limit, scale, sign, weight) on every sample.

    Outputs (zeroed by the caller) receive per-sample penalty and gradients.
    """
    nsamp = sw.size
    for r in range(table.shape[0]):
        kind = int(table[r, 0])
        lim, scale, sign, w = table[r, 1], table[r, 2], table[r, 3], table[r, 4]
        for i in range(nsamp):
            ws = w * sw[i]
            if kind == K_ROTOR:
                for j in range(4):
                    v, dv = smoothed_l1(sign * (f[i, j] - lim) / scale, mu)
                    total[i] += ws * v
                    g_f[i, j] += ws * dv * sign / scale
            elif kind == K_ARM:
                v, dv = smoothed_l1(sign * (ell[i] - lim) / scale, mu)
                total[i] += ws * v
                g_l[i] += ws * dv * sign / scale
            elif kind == K_SERVO:
                v, dv = smoothed_l1(sign * (servo[i] - lim) / scale, mu)
                total[i] += ws * v
                g_servo[i] += ws * dv * sign / scale
            elif kind == K_SERVO_RATE:
                q = servo_rate[i]
                v, dv = smoothed_l1((q * q - lim * lim) / (lim * lim), mu)
                total[i] += ws * v
                g_rate[i] += ws * dv * 2.0 * q / (lim * lim)
            elif kind == K_SPEED:
                v2 = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
                v, dv = smoothed_l1((v2 - lim * lim) / (lim * lim), mu)
                total[i] += ws * v
                for d in range(3):
                    g_v[i, d] += ws * dv * 2.0 * vel[i, d] / (lim * lim)
            elif kind == K_TILT:
                v, dv = smoothed_l1(lim - cos_tilt[i], mu)  # lim holds cos(max tilt)
                total[i] += ws * v
                g_cos[i] -= ws * dv
            elif kind == K_RATE_X or kind == K_RATE_Y or kind == K_RATE_Z:
                ax = kind - K_RATE_X
                om = omega[i, ax]
                v, dv = smoothed_l1((om * om - lim * lim) / (lim * lim), mu)
                total[i] += ws * v
                g_om[i, ax] += ws * dv * 2.0 * om / (lim * lim)
            elif kind == K_HEIGHT:
                v, dv = smoothed_l1(sign * (pos[i, 2] - lim) / scale, mu)
                total[i] += ws * v
                g_z[i] += ws * dv * sign / scale
            elif kind == K_THRUST:
                v, dv = smoothed_l1(sign * (thrust[i] - lim) / scale, mu)
                total[i] += ws * v
                g_thrust[i] += ws * dv * sign / scale
