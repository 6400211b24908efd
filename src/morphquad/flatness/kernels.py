"""Compiled per-sample kernels of the flatness map and its VJP (numba, ``cache=True``).

The math is documented in :mod:`morphquad.flatness.map`; this module holds the only
implementation.  Vehicle constants come packed by :func:`morphquad.model.packing.pack_vehicle`.

What the kernels pass, named once here:

* ``der`` (K >= 5, D >= 4, N): the flat outputs and their derivatives, ``der[k, d, j]`` the
  k-th time derivative of output ``d`` at sample ``j``; outputs 0-2 the position (m), 3 the arm
  length (m), 4 (when ``D > 4``) the yaw (rad; without that column the yaw is 0).  The map reads
  the position's orders 1-4, the arm's 0-3 and the yaw's 0-2; the planner's piece sampler writes
  this layout.
* :data:`StateArrays`: the map's outputs, one array per quantity, time on axis 0.
* :data:`StateGrads`: the gradient of a scalar with respect to those outputs (the VJP's input).
* the forward cache (N, :data:`N_CACHE`): per sample the intermediate values the VJP reads back,
  in the slots named ``S_*``.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numba

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.model.packing import C_ARM, C_CD, C_EXT, C_G, C_HAS_ARM, C_JA, C_JB, C_KAPPA, C_LIFT, C_MASS

StateArrays = namedtuple(
    "StateArrays", ["quat", "omega", "omega_dot", "thrust", "torque", "rotor_thrust", "cos_tilt", "servo", "servo_rate"]
)
"""The flatness map's outputs for N samples: ``quat`` (N, 4) body -> world (w, x, y, z); ``omega``,
``omega_dot`` (N, 3) body rates (rad/s) and accelerations (rad/s^2), body frame; ``thrust`` (N,) the
rotors' total thrust (N); ``torque`` (N, 3) body torques (N m); ``rotor_thrust`` (N, 4) per rotor
(N); ``cos_tilt`` (N,) ``z_body . e3``; ``servo``, ``servo_rate`` (N,) the servo angle (rad) and
rate (rad/s) of eq. (4), written only for a vehicle with an arm mechanism."""

StateGrads = namedtuple(
    "StateGrads",
    ["thrust", "omega", "omega_dot", "torque", "rotor_thrust", "cos_tilt", "body_z", "servo", "servo_rate"],
)
"""Gradients of a scalar with respect to the quantities of :data:`StateArrays` (same shapes), and
``body_z`` (N, 3), one with respect to the body z axis (the gate frame fit)."""

# the forward cache's slots: n, n', n''; the body z axis and its two derivatives; t', t''; the
# tilt-rate terms; cos and sin of the yaw; body rates, their tilt parts' derivatives and the body
# accelerations; the inertia and its derivative; the torque
S_N, S_ND, S_NDD, S_ZA, S_ZB, S_ZC, S_ZA_D, S_ZB_D, S_ZC_D, S_ZA_DD, S_ZB_DD, S_ZC_DD = range(12)
S_D0, S_D1, S_D2, S_E0, S_E1, S_E2, S_K, S_U, S_W, S_W3, S_COS_PSI, S_SIN_PSI = range(12, 24)
S_O1, S_O2, S_O3, S_R1, S_R2, S_OD1, S_OD2, S_OD3, S_JX, S_JY, S_JZ = range(24, 35)
S_DJX, S_DJY, S_DJZ, S_T1, S_T2, S_T3 = range(35, 41)
N_CACHE = 41
"""Columns of the forward cache (:func:`flat_forward` fills the ``S_*`` slots, :func:`flat_backward`
reads them)."""


@numba.njit(cache=True, error_model="numpy")
def _front(der, i, c):
    """Normalised thrust direction z and its first two derivatives, plus n, n', n''."""
    cd, g = c[C_CD], c[C_G]
    t0 = der[2, 0, i] + cd * der[1, 0, i] - c[C_EXT]
    t1 = der[2, 1, i] + cd * der[1, 1, i] - c[C_EXT + 1]
    t2 = der[2, 2, i] + cd * der[1, 2, i] + g - c[C_EXT + 2]
    d0 = der[3, 0, i] + cd * der[2, 0, i]
    d1 = der[3, 1, i] + cd * der[2, 1, i]
    d2 = der[3, 2, i] + cd * der[2, 2, i]
    e0 = der[4, 0, i] + cd * der[3, 0, i]
    e1 = der[4, 1, i] + cd * der[3, 1, i]
    e2 = der[4, 2, i] + cd * der[3, 2, i]
    n = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    z0, z1, z2 = t0 / n, t1 / n, t2 / n
    nd = z0 * d0 + z1 * d1 + z2 * d2
    zd0, zd1, zd2 = (d0 - nd * z0) / n, (d1 - nd * z1) / n, (d2 - nd * z2) / n
    ndd = zd0 * d0 + zd1 * d1 + zd2 * d2 + z0 * e0 + z1 * e1 + z2 * e2
    zdd0 = (e0 - 2.0 * nd * zd0 - ndd * z0) / n
    zdd1 = (e1 - 2.0 * nd * zd1 - ndd * z1) / n
    zdd2 = (e2 - 2.0 * nd * zd2 - ndd * z2) / n
    return (n, nd, ndd, z0, z1, z2, zd0, zd1, zd2, zdd0, zdd1, zdd2, d0, d1, d2, e0, e1, e2)


@numba.njit(cache=True, error_model="numpy")
def _rates_torque(z, yaw, arm, c):
    """Hopf tilt rates, yaw rotation, body rates/accelerations, inertia and torque of one sample:
    ``z`` the body z axis and its first two derivatives (9 values), ``yaw`` (psi, psi', psi''),
    ``arm`` the arm length and its rate."""
    a, b, cz, ad, bd, cdt, add, bdd, cdd = z
    psi, psid, psidd = yaw
    l, elld = arm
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
    cp, sp = math.cos(psi), math.sin(psi)
    o1 = cp * W1 + sp * W2
    o2 = -sp * W1 + cp * W2
    o3 = W3 + psid
    r1 = cp * Wd1 + sp * Wd2
    r2 = -sp * Wd1 + cp * Wd2
    od1 = r1 + psid * o2
    od2 = r2 - psid * o1
    od3 = Wd3 + psidd
    l2 = l * l
    jx, jy, jz = c[C_JB] + c[C_JA] * l2, c[C_JB + 1] + c[C_JA + 1] * l2, c[C_JB + 2] + c[C_JA + 2] * l2
    djx = 2.0 * c[C_JA] * l * elld
    djy = 2.0 * c[C_JA + 1] * l * elld
    djz = 2.0 * c[C_JA + 2] * l * elld
    # tau = J w' + J' w + w x (J w)
    t1 = jx * od1 + djx * o1 + (o2 * jz * o3 - o3 * jy * o2)
    t2 = jy * od2 + djy * o2 + (o3 * jx * o1 - o1 * jz * o3)
    t3 = jz * od3 + djz * o3 + (o1 * jy * o2 - o2 * jx * o1)
    return (k, u, w, W3, cp, sp, o1, o2, o3, r1, r2, od1, od2, od3, jx, jy, jz, djx, djy, djz, t1, t2, t3)


@numba.njit(cache=True, error_model="numpy")
def _lift(der, i, a, b, cz, c):
    """Translational lift ``k (|v|^2 - (v.z)^2)`` along the body z axis ``z = (a, b, cz)``."""
    kl = c[C_LIFT]
    if kl == 0.0:
        return 0.0
    v0, v1, v2 = der[1, 0, i], der[1, 1, i], der[1, 2, i]
    vz = v0 * a + v1 * b + v2 * cz
    return kl * (v0**2 + v1**2 + v2**2 - vz * vz)


@numba.njit(cache=True, error_model="numpy")
def _yaw_arm(der, i):
    """The yaw with its two derivatives (zeros without its column) and the arm length with its
    three, of sample i."""
    if der.shape[1] > 4:
        yaw = (der[0, 4, i], der[1, 4, i], der[2, 4, i])
    else:
        yaw = (0.0, 0.0, 0.0)
    return yaw, (der[0, 3, i], der[1, 3, i], der[2, 3, i], der[3, 3, i])


@numba.njit(cache=True, error_model="numpy")
def flat_forward(der, c, guards, st, cache):
    """Forward map for every sample of ``der``; returns (bad_index, code): code 1 free fall (``n``
    below ``guards[0]``, m/s^2), 2 inverted (``1 + cos(tilt)`` below ``guards[1]``), 0 ok.

    ``st`` (:data:`StateArrays`) receives the outputs; ``cache`` (N, :data:`N_CACHE`) each
    sample's intermediate values, which :func:`flat_backward` reads instead of computing them
    again (a square root, ten divisions, a cosine and a sine per sample); pass a (0, N_CACHE)
    array when no VJP follows."""
    m, kap = c[C_MASS], c[C_KAPPA]
    min_n, min_opc = guards
    keep = cache.shape[0] > 0
    f, thrust, torque, omega, omegad, cos_tilt, quat = (
        st.rotor_thrust,
        st.thrust,
        st.torque,
        st.omega,
        st.omega_dot,
        st.cos_tilt,
        st.quat,
    )
    servo, servo_rate = st.servo, st.servo_rate
    for i in range(der.shape[2]):
        (n, nd, ndd, a, b, cz, ad, bd, cdt, add, bdd, cdd, d0, d1, d2, e0, e1, e2) = _front(der, i, c)
        if not n >= min_n:
            return i, 1
        opc = 1.0 + cz
        if not opc >= min_opc:
            return i, 2
        yaw, (l, elld, elldd, ellddd) = _yaw_arm(der, i)
        (k, u, w, W3, cp, sp, o1, o2, o3, r1, r2, od1, od2, od3, jx, jy, jz, djx, djy, djz, t1, t2, t3) = _rates_torque(
            (a, b, cz, ad, bd, cdt, add, bdd, cdd), yaw, (l, elld), c
        )
        if keep:  # for flat_backward
            r = cache[i]
            r[S_N], r[S_ND], r[S_NDD] = n, nd, ndd
            r[S_ZA], r[S_ZB], r[S_ZC] = a, b, cz
            r[S_ZA_D], r[S_ZB_D], r[S_ZC_D] = ad, bd, cdt
            r[S_ZA_DD], r[S_ZB_DD], r[S_ZC_DD] = add, bdd, cdd
            r[S_D0], r[S_D1], r[S_D2] = d0, d1, d2
            r[S_E0], r[S_E1], r[S_E2] = e0, e1, e2
            r[S_K], r[S_U], r[S_W], r[S_W3] = k, u, w, W3
            r[S_COS_PSI], r[S_SIN_PSI] = cp, sp
            r[S_O1], r[S_O2], r[S_O3] = o1, o2, o3
            r[S_R1], r[S_R2] = r1, r2
            r[S_OD1], r[S_OD2], r[S_OD3] = od1, od2, od3
            r[S_JX], r[S_JY], r[S_JZ] = jx, jy, jz
            r[S_DJX], r[S_DJY], r[S_DJZ] = djx, djy, djz
            r[S_T1], r[S_T2], r[S_T3] = t1, t2, t3
        T = m * n - _lift(der, i, a, b, cz, c)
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
        ch, sh = math.cos(0.5 * yaw[0]), math.sin(0.5 * yaw[0])
        quat[i, 0] = qw * ch
        quat[i, 1] = qx * ch + qy * sh
        quat[i, 2] = qy * ch - qx * sh
        quat[i, 3] = qw * sh
        if c[C_HAS_ARM] > 0.0:
            aa, bb, cc, dd = c[C_ARM], c[C_ARM + 1], c[C_ARM + 2], c[C_ARM + 3]
            servo[i] = (elldd - aa * elld - bb * l - dd) / cc
            servo_rate[i] = (ellddd - aa * elldd - bb * elld) / cc
    return -1, 0


@numba.njit(cache=True, error_model="numpy")
def flat_backward(der, c, g, out, cache):
    """Vector-Jacobian product of :func:`flat_forward`: from the gradients ``g`` (:data:`StateGrads`)
    of a scalar with respect to the map's outputs at the samples of ``der``, the gradients with
    respect to the flat outputs the map reads, written into ``out`` (the layout of ``der``: the
    position's orders 1-4, the arm's 0-3 and, when ``out`` has a yaw column, the yaw's 0-2; the
    other entries are left as they are).

    ``cache`` is the forward call's (the same samples, kept).  ``g.body_z`` is a gradient with
    respect to the body z axis (the gate frame-fit constraint); ``g.cos_tilt`` one with respect
    to its world-z component (the tilt)."""
    m, cd, kap = c[C_MASS], c[C_CD], c[C_KAPPA]
    if cache.shape[0] < der.shape[2]:
        raise ValueError("flat_backward needs the forward cache of every sample (flat_forward's, kept)")
    yaw_out = out.shape[1] > 4
    g_thrust, g_om, g_omd, g_tau, g_f, g_cos, g_zb, g_servo, g_rate = g
    for i in range(der.shape[2]):
        r = cache[i]  # the forward's values
        n, nd, ndd = r[S_N], r[S_ND], r[S_NDD]
        a, b, cz = r[S_ZA], r[S_ZB], r[S_ZC]
        ad, bd, cdt = r[S_ZA_D], r[S_ZB_D], r[S_ZC_D]
        add, bdd, cdd = r[S_ZA_DD], r[S_ZB_DD], r[S_ZC_DD]
        d0, d1, d2 = r[S_D0], r[S_D1], r[S_D2]
        e0, e1, e2 = r[S_E0], r[S_E1], r[S_E2]
        k, u, w, W3 = r[S_K], r[S_U], r[S_W], r[S_W3]
        cp, sp = r[S_COS_PSI], r[S_SIN_PSI]
        o1, o2, o3 = r[S_O1], r[S_O2], r[S_O3]
        r1, r2 = r[S_R1], r[S_R2]
        od1, od2, od3 = r[S_OD1], r[S_OD2], r[S_OD3]
        jx, jy, jz = r[S_JX], r[S_JY], r[S_JZ]
        djx, djy, djz = r[S_DJX], r[S_DJY], r[S_DJZ]
        t1, t2 = r[S_T1], r[S_T2]  # (the yaw torque S_T3 is not needed)
        yaw, (l, elld, _, _) = _yaw_arm(der, i)
        psid = yaw[1]
        # ---- allocation inverse
        gf0, gf1, gf2, gf3 = g_f[i, 0], g_f[i, 1], g_f[i, 2], g_f[i, 3]
        gT = g_thrust[i] + 0.25 * (gf0 + gf1 + gf2 + gf3)
        # translational lift: T = m n - k (|v|^2 - (v.z)^2)
        kl = c[C_LIFT]
        v0, v1, v2 = der[1, 0, i], der[1, 1, i], der[1, 2, i]
        vz = v0 * a + v1 * b + v2 * cz
        lv0 = -2.0 * kl * gT * (v0 - vz * a)
        lv1 = -2.0 * kl * gT * (v1 - vz * b)
        lv2 = -2.0 * kl * gT * (v2 - vz * cz)
        g_r = gf1 - gf3
        g_p = gf2 - gf0
        g_y = gf0 - gf1 + gf2 - gf3
        gt1 = g_tau[i, 0] + 0.5 * g_r / l
        gt2 = g_tau[i, 1] + 0.5 * g_p / l
        gt3 = g_tau[i, 2] + 0.25 * g_y / kap
        g_l = -0.5 * (g_r * t1 + g_p * t2) / (l * l)
        g_ld = 0.0
        # ---- torque
        gw1 = g_omd[i, 0] + jx * gt1
        gw2 = g_omd[i, 1] + jy * gt2
        gw3 = g_omd[i, 2] + jz * gt3
        jw1, jw2, jw3 = jx * o1, jy * o2, jz * o3
        # cross(jw, gt) + J * cross(gt, omega)
        go1 = g_om[i, 0] + djx * gt1 + (jw2 * gt3 - jw3 * gt2) + jx * (gt2 * o3 - gt3 * o2)
        go2 = g_om[i, 1] + djy * gt2 + (jw3 * gt1 - jw1 * gt3) + jy * (gt3 * o1 - gt1 * o3)
        go3 = g_om[i, 2] + djz * gt3 + (jw1 * gt2 - jw2 * gt1) + jz * (gt1 * o2 - gt2 * o1)
        gj1 = gt1 * od1 + o1 * (gt2 * o3 - gt3 * o2)
        gj2 = gt2 * od2 + o2 * (gt3 * o1 - gt1 * o3)
        gj3 = gt3 * od3 + o3 * (gt1 * o2 - gt2 * o1)
        gjd1, gjd2, gjd3 = gt1 * o1, gt2 * o2, gt3 * o3
        dj1, dj2, dj3 = 2.0 * c[C_JA] * l, 2.0 * c[C_JA + 1] * l, 2.0 * c[C_JA + 2] * l
        g_l += gj1 * dj1 + gj2 * dj2 + gj3 * dj3
        g_l += 2.0 * elld * (gjd1 * c[C_JA] + gjd2 * c[C_JA + 1] + gjd3 * c[C_JA + 2])
        g_ld += gjd1 * dj1 + gjd2 * dj2 + gjd3 * dj3
        # ---- yaw rotation
        go2 += gw1 * psid
        go1 -= gw2 * psid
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
        gz0 = g_zb[i, 0] + 2.0 * kl * gT * vz * v0
        gz1 = g_zb[i, 1] + 2.0 * kl * gT * vz * v1
        gz2 = g_zb[i, 2] + g_cos[i] + 2.0 * kl * gT * vz * v2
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
        out[4, 0, i], out[4, 1, i], out[4, 2, i] = g_e0, g_e1, g_e2
        out[3, 0, i], out[3, 1, i], out[3, 2, i] = g_d0 + cd * g_e0, g_d1 + cd * g_e1, g_d2 + cd * g_e2
        out[2, 0, i], out[2, 1, i], out[2, 2, i] = g_t0 + cd * g_d0, g_t1 + cd * g_d1, g_t2 + cd * g_d2
        out[1, 0, i], out[1, 1, i], out[1, 2, i] = cd * g_t0 + lv0, cd * g_t1 + lv1, cd * g_t2 + lv2
        if yaw_out:
            out[0, 4, i], out[1, 4, i], out[2, 4, i] = g_psi, g_psid, g_psidd
        g_ldd = 0.0
        g_lddd = 0.0
        if c[C_HAS_ARM] > 0.0:
            aa, bb, cc = c[C_ARM], c[C_ARM + 1], c[C_ARM + 2]
            ga, gr = g_servo[i], g_rate[i]
            g_l += -bb / cc * ga
            g_ld += -aa / cc * ga - bb / cc * gr
            g_ldd += ga / cc - aa / cc * gr
            g_lddd += gr / cc
        out[0, 3, i], out[1, 3, i], out[2, 3, i], out[3, 3, i] = g_l, g_ld, g_ldd, g_lddd
