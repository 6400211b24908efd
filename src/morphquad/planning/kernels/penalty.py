"""Compiled penalty of eq. (15) with its gradient (numba, ``cache=True``): one term per
constraint row, sample and rotor, either the smoothed L1 or the PHR augmented-Lagrangian term,
and the frame-fit rows of planar gates.  The constraints and their normalisation are documented
in :mod:`morphquad.planning.problem.constraints`, the penalty in
:mod:`morphquad.planning.problem.trajectory_problem`.
"""

from __future__ import annotations

import math

import numba

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)

# penalty kinds (see constraints.ConstraintSet.kernel_table)
K_ROTOR, K_ARM, K_SERVO, K_SERVO_RATE, K_SPEED, K_TILT, K_RATE_X, K_RATE_Y, K_RATE_Z, K_HEIGHT, K_THRUST, K_GATE = (
    range(12)
)


@numba.njit(cache=True, error_model="numpy", inline="always")
def smoothed_l1(x, mu):
    """Smoothed L1 (GCOPTER): 0 for x <= 0; x^3/mu^2 - x^4/(2 mu^3) below mu; x - mu/2 beyond.

    Returns (value, derivative).
    """
    if x <= 0.0:
        return 0.0, 0.0
    if x >= mu:
        return x - 0.5 * mu, 1.0
    return x * x * x / (mu * mu) - x * x * x * x / (2.0 * mu * mu * mu), 3.0 * x * x / (mu * mu) - 2.0 * x * x * x / (
        mu * mu * mu
    )


@numba.njit(cache=True, error_model="numpy", inline="always")
def _term(x, r, i, j, mu, lam, rho, viol):
    """Penalty of one normalised violation ``x``: smoothed L1 (rho <= 0) or PHR augmented Lagrangian."""
    if rho <= 0.0:
        return smoothed_l1(x, mu)
    viol[r, i, j] = x
    lm = lam[r, i, j]
    y = lm + rho * x
    if y <= 0.0:
        return -lm * lm / (2.0 * rho), 0.0
    return (y * y - lm * lm) / (2.0 * rho), y


@numba.njit(cache=True, error_model="numpy")
def penalty_kernel(
    table,
    mu,
    lam,
    rho,
    viol,
    sw,
    f,
    cos_tilt,
    servo,
    servo_rate,
    omega,
    thrust,
    pos,
    vel,
    ell,
    total,
    g_f,
    g_cos,
    g_servo,
    g_rate,
    g_om,
    g_thrust,
    g_z,
    g_v,
    g_l,
):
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
                    v, dv = _term(sign * (f[i, j] - lim) / scale, r, i, j, mu, lam, rho, viol)
                    total[i] += ws * v
                    g_f[i, j] += ws * dv * sign / scale
            elif kind == K_ARM:
                v, dv = _term(sign * (ell[i] - lim) / scale, r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                g_l[i] += ws * dv * sign / scale
            elif kind == K_SERVO:
                v, dv = _term(sign * (servo[i] - lim) / scale, r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                g_servo[i] += ws * dv * sign / scale
            elif kind == K_SERVO_RATE:
                q = servo_rate[i]
                v, dv = _term((q * q - lim * lim) / (lim * lim), r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                g_rate[i] += ws * dv * 2.0 * q / (lim * lim)
            elif kind == K_SPEED:
                v2 = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
                v, dv = _term((v2 - lim * lim) / (lim * lim), r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                for d in range(3):
                    g_v[i, d] += ws * dv * 2.0 * vel[i, d] / (lim * lim)
            elif kind == K_TILT:
                v, dv = _term(lim - cos_tilt[i], r, i, 0, mu, lam, rho, viol)  # lim holds cos(max tilt)
                total[i] += ws * v
                g_cos[i] -= ws * dv
            elif kind == K_RATE_X or kind == K_RATE_Y or kind == K_RATE_Z:
                ax = kind - K_RATE_X
                om = omega[i, ax]
                v, dv = _term((om * om - lim * lim) / (lim * lim), r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                g_om[i, ax] += ws * dv * 2.0 * om / (lim * lim)
            elif kind == K_HEIGHT:
                v, dv = _term(sign * (pos[i, 2] - lim) / scale, r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                g_z[i] += ws * dv * sign / scale
            elif kind == K_THRUST:
                v, dv = _term(sign * (thrust[i] - lim) / scale, r, i, 0, mu, lam, rho, viol)
                total[i] += ws * v
                g_thrust[i] += ws * dv * sign / scale


@numba.njit(cache=True, error_model="numpy")
def gate_penalty(table, r, mu, lam, rho, viol, j, sw, pos, quat, ell, edges, frame_margin, g_pos, g_l, g_zb):
    """The frame-fit constraint of a planar gate at sample ``j`` (the crossing), one term per edge:

    ``h_k = (u_k . p - d'_k + (l + frame_margin) sqrt(1 - (u_k . z_b)^2) - lim) / scale``, with
    ``d'_k = d_k + u_k . c`` folded into ``edges[k, 3]`` (world offsets), ``z_b`` the body z axis
    from the quaternion and ``lim`` (the row's limit, <= 0) the tightening in metres.  Returns the
    penalty; adds the gradients w.r.t. position, arm length and body z axis.  Edges with a zero
    normal are unused rows.
    """
    lim, scale, w = table[r, 1], table[r, 2], table[r, 4]
    qw, qx, qy, qz = quat[j, 0], quat[j, 1], quat[j, 2], quat[j, 3]
    z0 = 2.0 * (qx * qz + qw * qy)
    z1 = 2.0 * (qy * qz - qw * qx)
    z2 = 1.0 - 2.0 * (qx * qx + qy * qy)
    le = ell[j] + frame_margin
    ws = w * sw
    total = 0.0
    for k in range(edges.shape[0]):
        u0, u1, u2, dk = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
        if u0 == 0.0 and u1 == 0.0 and u2 == 0.0:
            continue
        uz = u0 * z0 + u1 * z1 + u2 * z2
        root = math.sqrt(max(1.0 - uz * uz, 1e-12))
        h = (u0 * pos[j, 0] + u1 * pos[j, 1] + u2 * pos[j, 2] - dk + le * root - lim) / scale
        v, dv = _term(h, r, j, k, mu, lam, rho, viol)
        total += ws * v
        gs = ws * dv / scale
        g_pos[j, 0] += gs * u0
        g_pos[j, 1] += gs * u1
        g_pos[j, 2] += gs * u2
        g_l[j] += gs * root
        # d root / d z = -(u.z) u / root
        c = -gs * le * uz / root
        g_zb[j, 0] += c * u0
        g_zb[j, 1] += c * u1
        g_zb[j, 2] += c * u2
    return total
