"""Compiled penalty of eq. (15) with its gradient (numba, ``cache=True``): one term per
constraint row, sample and rotor, either the smoothed L1 or the PHR augmented-Lagrangian term,
and the frame-fit rows of planar gates.  The constraints and their normalisation are documented
in :mod:`morphquad.planning.problem.constraints`, the penalty in
:mod:`morphquad.planning.problem.trajectory_problem`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)

# penalty kinds (see constraints.ConstraintSet.kernel_table)
K_ROTOR, K_ARM, K_SERVO, K_SERVO_RATE, K_SPEED, K_TILT, K_RATE_X, K_RATE_Y, K_RATE_Z, K_HEIGHT, K_THRUST, K_GATE = (
    range(12)
)
K_CORRIDOR = 12
K_NONE = 13
"""A row no kernel evaluates (a check of the dense verdict only: the map clearance)."""
ABS_SMOOTHING = 1e-3
"""``|x|`` of the rotor-plane thickness term is ``sqrt(x^2 + eps^2)`` with this eps (it errs outward
by at most ``eps h / 2``)."""


@numba.njit(cache=True, error_model="numpy")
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


@numba.njit(cache=True, error_model="numpy")
def _term(x, terms, r, i, j):
    """Penalty of one normalised violation ``x`` of row ``r`` at sample ``i``, slot ``j``:
    smoothed L1 (rho <= 0) or PHR augmented Lagrangian (which records ``x``).

    ``terms`` is ``(mu, rho, lam, viol)``: the smoothed L1's width, the augmented Lagrangian's
    rho and the sub-interval's multipliers and recorded values, each (R, J, slots)."""
    mu, rho, lam, viol = terms
    if rho <= 0.0:
        return smoothed_l1(x, mu)
    viol[r, i, j] = x
    lm = lam[r, i, j]
    y = lm + rho * x
    if y <= 0.0:
        return -lm * lm / (2.0 * rho), 0.0
    return (y * y - lm * lm) / (2.0 * rho), y


@numba.njit(cache=True, error_model="numpy")
def penalty_kernel(table, terms, sw, der, st, total, g, gd):
    """Evaluate every penalty row of ``table`` (kind, limit, scale, sign, weight) on every sample.

    ``terms`` as :func:`_term`'s; ``sw`` (J,) the samples' quadrature weights; ``der`` the flat
    outputs (:mod:`morphquad.flatness.kernels`' layout) and ``st`` their
    :data:`~morphquad.flatness.kernels.StateArrays`.  Adds each sample's penalty into ``total``
    (J,), its gradients with respect to the map's outputs into ``g``
    (:data:`~morphquad.flatness.kernels.StateGrads`) and those with respect to flat outputs into
    ``gd`` (:data:`~morphquad.planning.kernels.bundles.FlatGrads`).
    """
    nsamp = sw.size
    f, om_all, servo, servo_rate, cos_tilt, thrust = (
        st.rotor_thrust,
        st.omega,
        st.servo,
        st.servo_rate,
        st.cos_tilt,
        st.thrust,
    )
    g_f, g_om, g_servo, g_rate, g_cos, g_thrust = g.rotor_thrust, g.omega, g.servo, g.servo_rate, g.cos_tilt, g.thrust
    g_l, g_v, g_z = gd.arm, gd.velocity, gd.height
    s0 = np.int64(0)  # the slot of one-valued rows (not a literal: one specialisation of _term)
    for r in range(table.shape[0]):
        kind = int(table[r, 0])
        lim, scale, sign, w = table[r, 1], table[r, 2], table[r, 3], table[r, 4]
        for i in range(nsamp):
            ws = w * sw[i]
            if kind == K_ROTOR:
                for j in range(4):
                    v, dv = _term(sign * (f[i, j] - lim) / scale, terms, r, i, j)
                    total[i] += ws * v
                    g_f[i, j] += ws * dv * sign / scale
            elif kind == K_ARM:
                v, dv = _term(sign * (der[0, 3, i] - lim) / scale, terms, r, i, s0)
                total[i] += ws * v
                g_l[i] += ws * dv * sign / scale
            elif kind == K_SERVO:
                v, dv = _term(sign * (servo[i] - lim) / scale, terms, r, i, s0)
                total[i] += ws * v
                g_servo[i] += ws * dv * sign / scale
            elif kind == K_SERVO_RATE:
                q = servo_rate[i]
                v, dv = _term((q * q - lim * lim) / (lim * lim), terms, r, i, s0)
                total[i] += ws * v
                g_rate[i] += ws * dv * 2.0 * q / (lim * lim)
            elif kind == K_SPEED:
                v2 = der[1, 0, i] ** 2 + der[1, 1, i] ** 2 + der[1, 2, i] ** 2
                v, dv = _term((v2 - lim * lim) / (lim * lim), terms, r, i, s0)
                total[i] += ws * v
                for d in range(3):
                    g_v[i, d] += ws * dv * 2.0 * der[1, d, i] / (lim * lim)
            elif kind == K_TILT:
                v, dv = _term(lim - cos_tilt[i], terms, r, i, s0)  # lim holds cos(max tilt)
                total[i] += ws * v
                g_cos[i] -= ws * dv
            elif kind == K_RATE_X or kind == K_RATE_Y or kind == K_RATE_Z:
                ax = kind - K_RATE_X
                om = om_all[i, ax]
                v, dv = _term((om * om - lim * lim) / (lim * lim), terms, r, i, s0)
                total[i] += ws * v
                g_om[i, ax] += ws * dv * 2.0 * om / (lim * lim)
            elif kind == K_HEIGHT:
                v, dv = _term(sign * (der[0, 2, i] - lim) / scale, terms, r, i, s0)
                total[i] += ws * v
                g_z[i] += ws * dv * sign / scale
            elif kind == K_THRUST:
                v, dv = _term(sign * (thrust[i] - lim) / scale, terms, r, i, s0)
                total[i] += ws * v
                g_thrust[i] += ws * dv * sign / scale


@numba.njit(cache=True, error_model="numpy")
def gate_penalty(table, r, terms, j, sw, der, st, gate, gd, g):
    """The frame-fit constraint of a planar gate at sample ``j`` (the crossing), one term per edge:

    ``h_k = (u_k . p - d'_k + (l + frame_margin) sqrt(1 - (u_k . z_b)^2) - lim) / scale``, with
    ``d'_k = d_k + u_k . c`` folded into the edges' offsets (world), ``z_b`` the body z axis from
    the quaternion ``st.quat`` and ``lim`` (the row's limit, <= 0) the tightening in metres.
    ``gate`` is ``(edges (V, 4), frame_margin)``; ``terms`` as :func:`_term`'s, ``sw`` the
    sample's weight.  Returns the penalty; adds the gradients with respect to the position and
    the arm length into ``gd`` and to the body z axis into ``g.body_z``.  Edges with a zero
    normal are unused rows.
    """
    edges, frame_margin = gate
    lim, scale, w = table[r, 1], table[r, 2], table[r, 4]
    quat = st.quat
    qw, qx, qy, qz = quat[j, 0], quat[j, 1], quat[j, 2], quat[j, 3]
    z0 = 2.0 * (qx * qz + qw * qy)
    z1 = 2.0 * (qy * qz - qw * qx)
    z2 = 1.0 - 2.0 * (qx * qx + qy * qy)
    le = der[0, 3, j] + frame_margin
    ws = w * sw
    total = 0.0
    g_pos, g_l, g_zb = gd.position, gd.arm, g.body_z
    for k in range(edges.shape[0]):
        u0, u1, u2, dk = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
        if u0 == 0.0 and u1 == 0.0 and u2 == 0.0:
            continue
        uz = u0 * z0 + u1 * z1 + u2 * z2
        root = math.sqrt(max(1.0 - uz * uz, 1e-12))
        h = (u0 * der[0, 0, j] + u1 * der[0, 1, j] + u2 * der[0, 2, j] - dk + le * root - lim) / scale
        v, dv = _term(h, terms, r, j, k)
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


@numba.njit(cache=True, error_model="numpy")
def corridor_penalty(table, r, terms, j, sw, der, st, poly, gd, g):
    """The frame inside a corridor polytope at sample ``j``, one term per face (unit outward
    normal ``u``, offset ``d``, world):

    ``h_k = (u_k . p - d_k + (l + m) sqrt(1 - (u_k . z_b)^2) + (h/2) |u_k . z_b| - lim) / scale``

    (the planar gates' frame fit, :func:`gate_penalty`, with the rotor-plane thickness; ``|.|``
    smoothed as ``sqrt(x^2 + ABS_SMOOTHING^2)``, the root as the gate rows'; ``lim`` <= 0 the
    clearance and any tightening, m), ``sw`` the sample's quadrature weight, ``poly`` is
    ``(faces (F, 4), frame_margin, half_thickness)``.  A face the frame clears at any attitude
    with a zero multiplier adds nothing (the attitude terms are skipped).  Returns the
    penalty; adds the gradients with respect to the position and the arm length into ``gd`` and
    to the body z axis into ``g.body_z``.  Faces with a zero normal are unused rows.
    """
    faces, frame_margin, half_thickness = poly
    lim, scale, w = table[r, 1], table[r, 2], table[r, 4]
    _, rho, lam, viol = terms
    quat = st.quat
    qw, qx, qy, qz = quat[j, 0], quat[j, 1], quat[j, 2], quat[j, 3]
    z0 = 2.0 * (qx * qz + qw * qy)
    z1 = 2.0 * (qy * qz - qw * qx)
    z2 = 1.0 - 2.0 * (qx * qx + qy * qy)
    le = der[0, 3, j] + frame_margin
    ws = w * sw
    eps2 = ABS_SMOOTHING * ABS_SMOOTHING
    # the numerator's largest value over attitudes (root <= 1, absz <= sqrt(1 + eps^2)), less d
    reach = le + half_thickness * math.sqrt(1.0 + eps2) - lim
    px, py, pz = der[0, 0, j], der[0, 1, j], der[0, 2, j]
    total = 0.0
    g_pos, g_l, g_zb = gd.position, gd.arm, g.body_z
    for k in range(faces.shape[0]):
        u0, u1, u2, dk = faces[k, 0], faces[k, 1], faces[k, 2], faces[k, 3]
        if u0 == 0.0 and u1 == 0.0 and u2 == 0.0:
            continue
        p_u = u0 * px + u1 * py + u2 * pz
        bound = p_u - dk + reach
        if bound <= 0.0:  # satisfied at any attitude: no penalty and no gradient
            if rho <= 0.0:
                continue
            if lam[r, j, k] == 0.0:  # records the bound (< 0), which updates the multiplier alike
                viol[r, j, k] = bound / scale
                continue
        uz = u0 * z0 + u1 * z1 + u2 * z2
        root = math.sqrt(max(1.0 - uz * uz, 1e-12))
        absz = math.sqrt(uz * uz + eps2)
        h = (p_u - dk + le * root + half_thickness * absz - lim) / scale
        v, dv = _term(h, terms, r, j, k)
        total += ws * v
        gs = ws * dv / scale
        g_pos[j, 0] += gs * u0
        g_pos[j, 1] += gs * u1
        g_pos[j, 2] += gs * u2
        g_l[j] += gs * root
        c = gs * (half_thickness * uz / absz - le * uz / root)
        g_zb[j, 0] += c * u0
        g_zb[j, 1] += c * u1
        g_zb[j, 2] += c * u2
    return total
