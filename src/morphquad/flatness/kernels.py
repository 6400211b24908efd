"""Compiled per-sample kernels of the flatness map and its VJP (numba, ``cache=True``).

The math is documented in :mod:`morphquad.flatness.map`; this module holds the only
implementation.  Vehicle constants come packed by :func:`morphquad.model.packing.pack_vehicle`.
"""

from __future__ import annotations

import math

import numba

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.model.packing import C_ARM, C_CD, C_EXT, C_G, C_HAS_ARM, C_JA, C_JB, C_KAPPA, C_LIFT, C_MASS


@numba.njit(cache=True, inline="always", error_model="numpy")
def _front(i, vel, acc, jerk, snap, cd, g, c):
    """Normalised thrust direction z and its first two derivatives, plus n, n', n''."""
    t0 = acc[i, 0] + cd * vel[i, 0] - c[C_EXT]
    t1 = acc[i, 1] + cd * vel[i, 1] - c[C_EXT + 1]
    t2 = acc[i, 2] + cd * vel[i, 2] + g - c[C_EXT + 2]
    d0 = jerk[i, 0] + cd * acc[i, 0]
    d1 = jerk[i, 1] + cd * acc[i, 1]
    d2 = jerk[i, 2] + cd * acc[i, 2]
    e0 = snap[i, 0] + cd * jerk[i, 0]
    e1 = snap[i, 1] + cd * jerk[i, 1]
    e2 = snap[i, 2] + cd * jerk[i, 2]
    n = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    z0, z1, z2 = t0 / n, t1 / n, t2 / n
    nd = z0 * d0 + z1 * d1 + z2 * d2
    zd0, zd1, zd2 = (d0 - nd * z0) / n, (d1 - nd * z1) / n, (d2 - nd * z2) / n
    ndd = zd0 * d0 + zd1 * d1 + zd2 * d2 + z0 * e0 + z1 * e1 + z2 * e2
    zdd0 = (e0 - 2.0 * nd * zd0 - ndd * z0) / n
    zdd1 = (e1 - 2.0 * nd * zd1 - ndd * z1) / n
    zdd2 = (e2 - 2.0 * nd * zd2 - ndd * z2) / n
    return (n, nd, ndd, z0, z1, z2, zd0, zd1, zd2, zdd0, zdd1, zdd2, d0, d1, d2, e0, e1, e2)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rates_torque(i, a, b, cz, ad, bd, cdt, add, bdd, cdd, psi, psid, psidd, ell, elld, c):
    """Hopf tilt rates, yaw rotation, body rates/accelerations, inertia and torque for sample i."""
    opc = 1.0 + cz
    k = 1.0 / opc
    u = cdt * k
    w = cdd * k - u * u
    W1 = -bd + b * u
    W2 = ad - a * u
    W3 = (b * ad - a * bd) * k
    Wd1 = -bdd + bd * u + b * w
    Wd2 = add - ad * u - a * w
    Wd3 = (b * add - a * bdd) * k - W3 * u
    cp, sp = math.cos(psi[i]), math.sin(psi[i])
    o1 = cp * W1 + sp * W2
    o2 = -sp * W1 + cp * W2
    o3 = W3 + psid[i]
    r1 = cp * Wd1 + sp * Wd2
    r2 = -sp * Wd1 + cp * Wd2
    od1 = r1 + psid[i] * o2
    od2 = r2 - psid[i] * o1
    od3 = Wd3 + psidd[i]
    l = ell[i]
    l2 = l * l
    jx, jy, jz = c[C_JB] + c[C_JA] * l2, c[C_JB + 1] + c[C_JA + 1] * l2, c[C_JB + 2] + c[C_JA + 2] * l2
    djx = 2.0 * c[C_JA] * l * elld[i]
    djy = 2.0 * c[C_JA + 1] * l * elld[i]
    djz = 2.0 * c[C_JA + 2] * l * elld[i]
    # tau = J w' + J' w + w x (J w)
    t1 = jx * od1 + djx * o1 + (o2 * jz * o3 - o3 * jy * o2)
    t2 = jy * od2 + djy * o2 + (o3 * jx * o1 - o1 * jz * o3)
    t3 = jz * od3 + djz * o3 + (o1 * jy * o2 - o2 * jx * o1)
    return (k, u, w, W3, cp, sp, o1, o2, o3, r1, r2, od1, od2, od3, jx, jy, jz, djx, djy, djz, t1, t2, t3)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _lift(i, vel, a, b, cz, c):
    """Translational lift ``k (|v|^2 - (v.z)^2)`` along the body z axis ``z = (a, b, cz)``."""
    kl = c[C_LIFT]
    if kl == 0.0:
        return 0.0
    vz = vel[i, 0] * a + vel[i, 1] * b + vel[i, 2] * cz
    return kl * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2 - vz * vz)


N_CACHE = 41
"""Columns of the forward cache: the values of :func:`_front` and :func:`_rates_torque` per sample
(:func:`flat_forward` fills it, :func:`flat_backward` reads it)."""


@numba.njit(cache=True, error_model="numpy")
def flat_forward(
    vel,
    acc,
    jerk,
    snap,
    psi,
    psid,
    psidd,
    ell,
    elld,
    elldd,
    ellddd,
    c,
    min_n,
    min_opc,
    quat,
    omega,
    omegad,
    thrust,
    torque,
    f,
    cos_tilt,
    servo,
    servo_rate,
    cache,
):
    """Forward map for every sample; returns (bad_index, code): code 1 free fall, 2 inverted, 0 ok.

    ``cache`` (N, :data:`N_CACHE`) receives each sample's intermediate values, which
    :func:`flat_backward` reads instead of computing them again (a square root, ten divisions,
    a cosine and a sine per sample); pass a (0, N_CACHE) array when no VJP follows."""
    m, g, cd, kap = c[C_MASS], c[C_G], c[C_CD], c[C_KAPPA]
    keep = cache.shape[0] > 0
    for i in range(vel.shape[0]):
        (n, nd, ndd, a, b, cz, ad, bd, cdt, add, bdd, cdd, d0, d1, d2, e0, e1, e2) = _front(
            i, vel, acc, jerk, snap, cd, g, c
        )
        if not n >= min_n:
            return i, 1
        opc = 1.0 + cz
        if not opc >= min_opc:
            return i, 2
        (k, u, w, W3, cp, sp, o1, o2, o3, r1, r2, od1, od2, od3, jx, jy, jz, djx, djy, djz, t1, t2, t3) = _rates_torque(
            i, a, b, cz, ad, bd, cdt, add, bdd, cdd, psi, psid, psidd, ell, elld, c
        )
        if keep:  # for flat_backward (the order of its reads)
            r = cache[i]
            r[0], r[1], r[2] = n, nd, ndd
            r[3], r[4], r[5] = a, b, cz
            r[6], r[7], r[8] = ad, bd, cdt
            r[9], r[10], r[11] = add, bdd, cdd
            r[12], r[13], r[14] = d0, d1, d2
            r[15], r[16], r[17] = e0, e1, e2
            r[18], r[19], r[20], r[21] = k, u, w, W3
            r[22], r[23] = cp, sp
            r[24], r[25], r[26] = o1, o2, o3
            r[27], r[28] = r1, r2
            r[29], r[30], r[31] = od1, od2, od3
            r[32], r[33], r[34] = jx, jy, jz
            r[35], r[36], r[37] = djx, djy, djz
            r[38], r[39], r[40] = t1, t2, t3
        l = ell[i]
        T = m * n - _lift(i, vel, a, b, cz, c)
        q4 = 0.25 * T
        rr = 0.5 * t1 / l
        pp = 0.5 * t2 / l
        yy = 0.25 * t3 / kap
        f[i, 0] = q4 - pp + yy
        f[i, 1] = q4 + rr - yy
        f[i, 2] = q4 + pp + yy
        f[i, 3] = q4 - rr - yy
        thrust[i] = T
        torque[i, 0], torque[i, 1], torque[i, 2] = t1, t2, t3
        omega[i, 0], omega[i, 1], omega[i, 2] = o1, o2, o3
        omegad[i, 0], omegad[i, 1], omegad[i, 2] = od1, od2, od3
        cos_tilt[i] = cz
        s2 = math.sqrt(2.0 * opc)
        qw, qx, qy = opc / s2, -b / s2, a / s2
        ch, sh = math.cos(0.5 * psi[i]), math.sin(0.5 * psi[i])
        quat[i, 0] = qw * ch
        quat[i, 1] = qx * ch + qy * sh
        quat[i, 2] = qy * ch - qx * sh
        quat[i, 3] = qw * sh
        if c[C_HAS_ARM] > 0.0:
            aa, bb, cc, dd = c[C_ARM], c[C_ARM + 1], c[C_ARM + 2], c[C_ARM + 3]
            servo[i] = (elldd[i] - aa * elld[i] - bb * l - dd) / cc
            servo_rate[i] = (ellddd[i] - aa * elldd[i] - bb * elld[i]) / cc
    return -1, 0


@numba.njit(cache=True, error_model="numpy")
def flat_backward(
    vel,
    acc,
    jerk,
    snap,
    psi,
    psid,
    psidd,
    ell,
    elld,
    elldd,
    ellddd,
    c,
    g_thrust,
    g_om_in,
    g_omd_in,
    g_tau_in,
    g_f,
    g_cos,
    g_zb,
    g_servo,
    g_rate,
    o_vel,
    o_acc,
    o_jerk,
    o_snap,
    o_psi,
    o_psid,
    o_psidd,
    o_ell,
    o_elld,
    o_elldd,
    o_ellddd,
    cache,
):
    """Vector-Jacobian product of :func:`flat_forward`, written into the ``o_*`` arrays (overwritten).

    ``cache`` is the forward call's (the same samples).  ``g_zb`` (N, 3) is a gradient with
    respect to the body z axis (the gate frame-fit constraint); ``g_cos`` one with respect to its
    world-z component (the tilt)."""
    m, cd, kap = c[C_MASS], c[C_CD], c[C_KAPPA]
    if cache.shape[0] < vel.shape[0]:
        raise ValueError("flat_backward needs the forward cache of every sample (flat_forward's, kept)")
    for i in range(vel.shape[0]):
        r = cache[i]  # the forward's values (same order as _front's and _rates_torque's tuples)
        n, nd, ndd = r[0], r[1], r[2]
        a, b, cz = r[3], r[4], r[5]
        ad, bd, cdt = r[6], r[7], r[8]
        add, bdd, cdd = r[9], r[10], r[11]
        d0, d1, d2 = r[12], r[13], r[14]
        e0, e1, e2 = r[15], r[16], r[17]
        k, u, w, W3 = r[18], r[19], r[20], r[21]
        cp, sp = r[22], r[23]
        o1, o2, o3 = r[24], r[25], r[26]
        r1, r2 = r[27], r[28]
        od1, od2, od3 = r[29], r[30], r[31]
        jx, jy, jz = r[32], r[33], r[34]
        djx, djy, djz = r[35], r[36], r[37]
        t1, t2 = r[38], r[39]  # (r[40]: the yaw torque, not needed)
        l = ell[i]
        # ---- allocation inverse
        gf0, gf1, gf2, gf3 = g_f[i, 0], g_f[i, 1], g_f[i, 2], g_f[i, 3]
        gT = g_thrust[i] + 0.25 * (gf0 + gf1 + gf2 + gf3)
        # translational lift: T = m n - k (|v|^2 - (v.z)^2)
        kl = c[C_LIFT]
        vz = vel[i, 0] * a + vel[i, 1] * b + vel[i, 2] * cz
        lv0 = -2.0 * kl * gT * (vel[i, 0] - vz * a)
        lv1 = -2.0 * kl * gT * (vel[i, 1] - vz * b)
        lv2 = -2.0 * kl * gT * (vel[i, 2] - vz * cz)
        g_r = gf1 - gf3
        g_p = gf2 - gf0
        g_y = gf0 - gf1 + gf2 - gf3
        gt1 = g_tau_in[i, 0] + 0.5 * g_r / l
        gt2 = g_tau_in[i, 1] + 0.5 * g_p / l
        gt3 = g_tau_in[i, 2] + 0.25 * g_y / kap
        g_l = -0.5 * (g_r * t1 + g_p * t2) / (l * l)
        g_ld = 0.0
        # ---- torque
        gw1 = g_omd_in[i, 0] + jx * gt1
        gw2 = g_omd_in[i, 1] + jy * gt2
        gw3 = g_omd_in[i, 2] + jz * gt3
        jw1, jw2, jw3 = jx * o1, jy * o2, jz * o3
        # cross(jw, gt) + J * cross(gt, omega)
        go1 = g_om_in[i, 0] + djx * gt1 + (jw2 * gt3 - jw3 * gt2) + jx * (gt2 * o3 - gt3 * o2)
        go2 = g_om_in[i, 1] + djy * gt2 + (jw3 * gt1 - jw1 * gt3) + jy * (gt3 * o1 - gt1 * o3)
        go3 = g_om_in[i, 2] + djz * gt3 + (jw1 * gt2 - jw2 * gt1) + jz * (gt1 * o2 - gt2 * o1)
        gj1 = gt1 * od1 + o1 * (gt2 * o3 - gt3 * o2)
        gj2 = gt2 * od2 + o2 * (gt3 * o1 - gt1 * o3)
        gj3 = gt3 * od3 + o3 * (gt1 * o2 - gt2 * o1)
        gjd1, gjd2, gjd3 = gt1 * o1, gt2 * o2, gt3 * o3
        dj1, dj2, dj3 = 2.0 * c[C_JA] * l, 2.0 * c[C_JA + 1] * l, 2.0 * c[C_JA + 2] * l
        g_l += gj1 * dj1 + gj2 * dj2 + gj3 * dj3
        g_l += 2.0 * elld[i] * (gjd1 * c[C_JA] + gjd2 * c[C_JA + 1] + gjd3 * c[C_JA + 2])
        g_ld += gjd1 * dj1 + gjd2 * dj2 + gjd3 * dj3
        # ---- yaw rotation
        go2 += gw1 * psid[i]
        go1 -= gw2 * psid[i]
        g_psid = gw1 * o2 - gw2 * o1 + go3
        g_psidd = gw3
        g_psi = gw1 * r2 - gw2 * r1 + go1 * o2 - go2 * o1
        gWd1 = cp * gw1 - sp * gw2
        gWd2 = sp * gw1 + cp * gw2
        gWd3 = gw3
        gW1 = cp * go1 - sp * go2
        gW2 = sp * go1 + cp * go2
        gW3 = go3
        # ---- Hopf tilt rates
        gz0 = g_zb[i, 0] + 2.0 * kl * gT * vz * vel[i, 0]
        gz1 = g_zb[i, 1] + 2.0 * kl * gT * vz * vel[i, 1]
        gz2 = g_zb[i, 2] + g_cos[i] + 2.0 * kl * gT * vz * vel[i, 2]
        gzd0 = 0.0
        gzd1 = 0.0
        gzd2 = 0.0
        gzdd0 = 0.0
        gzdd1 = 0.0
        gzdd2 = 0.0
        gW3 -= gWd3 * u
        g_u = -gWd3 * W3
        g_k = gWd3 * (b * add - a * bdd)
        gz1 += gWd3 * add * k
        gzdd0 += gWd3 * b * k
        gz0 -= gWd3 * bdd * k
        gzdd1 -= gWd3 * a * k
        gzdd0 += gWd2
        gzd0 -= gWd2 * u
        g_u -= gWd2 * ad
        gz0 -= gWd2 * w
        g_w = -gWd2 * a
        gzdd1 -= gWd1
        gzd1 += gWd1 * u
        g_u += gWd1 * bd
        gz1 += gWd1 * w
        g_w += gWd1 * b
        gz1 += gW3 * ad * k
        gzd0 += gW3 * b * k
        gz0 -= gW3 * bd * k
        gzd1 -= gW3 * a * k
        g_k += gW3 * (b * ad - a * bd)
        gzd0 += gW2
        gz0 -= gW2 * u
        g_u -= gW2 * a
        gzd1 -= gW1
        gz1 += gW1 * u
        g_u += gW1 * b
        gzdd2 += g_w * k
        g_k += g_w * cdd
        g_u -= 2.0 * u * g_w
        gzd2 += g_u * k
        g_k += g_u * cdt
        gz2 -= g_k * k * k
        # ---- normalisation
        inv_n = 1.0 / n
        g_n = m * gT
        g_e0, g_e1, g_e2 = gzdd0 * inv_n, gzdd1 * inv_n, gzdd2 * inv_n
        g_nd = -2.0 * (gzdd0 * ad + gzdd1 * bd + gzdd2 * cdt) * inv_n
        s_ = -2.0 * nd * inv_n
        gzd0 += s_ * gzdd0
        gzd1 += s_ * gzdd1
        gzd2 += s_ * gzdd2
        g_ndd = -(gzdd0 * a + gzdd1 * b + gzdd2 * cz) * inv_n
        s_ = -ndd * inv_n
        gz0 += s_ * gzdd0
        gz1 += s_ * gzdd1
        gz2 += s_ * gzdd2
        g_n -= (gzdd0 * add + gzdd1 * bdd + gzdd2 * cdd) * inv_n
        gzd0 += g_ndd * d0
        gzd1 += g_ndd * d1
        gzd2 += g_ndd * d2
        g_d0, g_d1, g_d2 = g_ndd * ad, g_ndd * bd, g_ndd * cdt
        gz0 += g_ndd * e0
        gz1 += g_ndd * e1
        gz2 += g_ndd * e2
        g_e0 += g_ndd * a
        g_e1 += g_ndd * b
        g_e2 += g_ndd * cz
        g_d0 += gzd0 * inv_n
        g_d1 += gzd1 * inv_n
        g_d2 += gzd2 * inv_n
        g_nd -= (gzd0 * a + gzd1 * b + gzd2 * cz) * inv_n
        s_ = -nd * inv_n
        gz0 += s_ * gzd0
        gz1 += s_ * gzd1
        gz2 += s_ * gzd2
        g_n -= (gzd0 * ad + gzd1 * bd + gzd2 * cdt) * inv_n
        gz0 += g_nd * d0
        gz1 += g_nd * d1
        gz2 += g_nd * d2
        g_d0 += g_nd * a
        g_d1 += g_nd * b
        g_d2 += g_nd * cz
        proj = gz0 * a + gz1 * b + gz2 * cz
        g_t0 = (gz0 - proj * a) * inv_n + g_n * a
        g_t1 = (gz1 - proj * b) * inv_n + g_n * b
        g_t2 = (gz2 - proj * cz) * inv_n + g_n * cz
        o_snap[i, 0], o_snap[i, 1], o_snap[i, 2] = g_e0, g_e1, g_e2
        o_jerk[i, 0], o_jerk[i, 1], o_jerk[i, 2] = g_d0 + cd * g_e0, g_d1 + cd * g_e1, g_d2 + cd * g_e2
        o_acc[i, 0], o_acc[i, 1], o_acc[i, 2] = g_t0 + cd * g_d0, g_t1 + cd * g_d1, g_t2 + cd * g_d2
        o_vel[i, 0], o_vel[i, 1], o_vel[i, 2] = cd * g_t0 + lv0, cd * g_t1 + lv1, cd * g_t2 + lv2
        o_psi[i], o_psid[i], o_psidd[i] = g_psi, g_psid, g_psidd
        g_ldd = 0.0
        g_lddd = 0.0
        if c[C_HAS_ARM] > 0.0:
            aa, bb, cc = c[C_ARM], c[C_ARM + 1], c[C_ARM + 2]
            ga, gr = g_servo[i], g_rate[i]
            g_l += -bb / cc * ga
            g_ld += -aa / cc * ga - bb / cc * gr
            g_ldd += ga / cc - aa / cc * gr
            g_lddd += gr / cc
        o_ell[i], o_elld[i], o_elldd[i], o_ellddd[i] = g_l, g_ld, g_ldd, g_lddd
