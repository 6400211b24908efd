"""Error-state Kalman filter of an inertial navigation system (IMU-driven), with pose updates
that arrive late (Sola 2017, "Quaternion kinematics for the error-state Kalman filter").

Nominal state (16): ``p (3) v (3) q (4, wxyz, body -> world) b_a (3) b_g (3)``.
Error state (15): ``dp, dv, dtheta (local, q = q_hat * Exp(dtheta)), db_a, db_g``.

Propagation over one IMU sample ``(w_m, f_m)`` of length ``dt``::

    a   = R_mid (f_m - b_a) - g e3,    w = w_m - b_g      (R_mid: attitude at mid-step)
    p  += v dt + a dt^2 / 2,           v += a dt,            q = q * Exp(w dt)
    F   = I + [dp/dv: I dt; dv/dtheta: -R [f_m - b_a]x dt; dv/db_a: -R dt;
               dtheta/dtheta: Exp(w dt)^T - I; dtheta/db_g: -I dt]
    P   = F P F^T + diag(s_a^2 dt^2, s_g^2 dt^2, w_a^2 dt, w_g^2 dt)

Pose update ``(z_p, z_q)`` with ``H = [[I 0 0 0 0], [0 0 I 0 0]]`` and innovation
``y = (z_p - p, Log(q^-1 z_q))``; Joseph-form covariance update; the error is injected into the
nominal state.  **Latency**: every propagated state and covariance is kept in a ring buffer with
its IMU sample; a measurement stamped at step m (delivered later) updates the buffered state of
step m and the filter re-propagates from there to the present with the buffered IMU samples, so
the estimate at the present is what a filter with an undelayed measurement would hold.

The kernels are compiled with numba; :class:`~morphquad.estimation.estimator.StateEstimator`
holds the arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.model.packing import C_CD, C_CD2, C_JA, C_JB, C_KAPPA, C_KT, C_LIFT, C_MASS

NX, NE = 16, 15  # nominal and error-state sizes


@numba.njit(cache=True, inline="always")
def _rot(q, r):
    w, x, y, z = q[0], q[1], q[2], q[3]
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - w * z)
    r[0, 2] = 2 * (x * z + w * y)
    r[1, 0] = 2 * (x * y + w * z)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - w * x)
    r[2, 0] = 2 * (x * z - w * y)
    r[2, 1] = 2 * (y * z + w * x)
    r[2, 2] = 1 - 2 * (x * x + y * y)


@numba.njit(cache=True, inline="always")
def _qmul_exp(q, v, out):
    """``out = q * Exp(v)`` (v a rotation vector), normalised."""
    ang = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if ang > 1e-12:
        s = math.sin(0.5 * ang) / ang
        ew, ex, ey, ez = math.cos(0.5 * ang), s * v[0], s * v[1], s * v[2]
    else:
        ew, ex, ey, ez = 1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]
    w, x, y, z = q[0], q[1], q[2], q[3]
    a0 = w * ew - x * ex - y * ey - z * ez
    a1 = w * ex + x * ew + y * ez - z * ey
    a2 = w * ey - x * ez + y * ew + z * ex
    a3 = w * ez + x * ey - y * ex + z * ew
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
    out[0], out[1], out[2], out[3] = a0 / n, a1 / n, a2 / n, a3 / n


@numba.njit(cache=True, inline="always")
def _exp_mat(v, r):
    """Rotation matrix ``Exp(v)`` (Rodrigues)."""
    ang = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if ang < 1e-9:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(ang) / ang, (1.0 - math.cos(ang)) / (ang * ang)
    x, y, z = v[0], v[1], v[2]
    r[0, 0] = 1 - b * (y * y + z * z)
    r[0, 1] = -a * z + b * x * y
    r[0, 2] = a * y + b * x * z
    r[1, 0] = a * z + b * x * y
    r[1, 1] = 1 - b * (x * x + z * z)
    r[1, 2] = -a * x + b * y * z
    r[2, 0] = -a * y + b * x * z
    r[2, 1] = a * x + b * y * z
    r[2, 2] = 1 - b * (x * x + y * y)


@numba.njit(cache=True)
def propagate(x, p_cov, imu, dt, g, noise, x_out, p_out):
    """One IMU sample: nominal ``x`` (16,) and covariance (15, 15) into ``x_out``, ``p_out``.

    ``imu`` (6,) = gyro (rad/s), accelerometer (m/s^2); ``noise`` (4,) = white gyro, white
    accel (per sample), gyro-bias walk, accel-bias walk (per sqrt s).
    """
    f = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        f[i] = imu[3 + i] - x[10 + i]
        w[i] = (imu[i] - x[13 + i]) * dt
    # the accelerometer's sample is the mean over the step: rotate it with the mid-step attitude
    q_mid = np.empty(4)
    _qmul_exp(x[6:10], 0.5 * w, q_mid)
    r = np.empty((3, 3))
    _rot(q_mid, r)
    acc = np.empty(3)
    for i in range(3):
        acc[i] = r[i, 0] * f[0] + r[i, 1] * f[1] + r[i, 2] * f[2]
    acc[2] -= g
    for i in range(3):
        x_out[i] = x[i] + x[3 + i] * dt + 0.5 * acc[i] * dt * dt
        x_out[3 + i] = x[3 + i] + acc[i] * dt
        x_out[10 + i] = x[10 + i]
        x_out[13 + i] = x[13 + i]
    q_new = np.empty(4)
    _qmul_exp(x[6:10], w, q_new)
    for k in range(4):  # element copies (a slice assignment compiles numba's shape-error path)
        x_out[6 + k] = q_new[k]
    # F = I + sparse blocks
    fm = np.eye(NE)
    for i in range(3):
        fm[i, 3 + i] = dt
    # dv/dtheta = -R [f]x dt
    fx = np.array([[0.0, -f[2], f[1]], [f[2], 0.0, -f[0]], [-f[1], f[0], 0.0]])
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += r[i, k] * fx[k, j]
            fm[3 + i, 6 + j] = -s * dt
            fm[3 + i, 9 + j] = -r[i, j] * dt
    e = np.empty((3, 3))
    _exp_mat(w, e)
    for i in range(3):
        for j in range(3):
            fm[6 + i, 6 + j] = e[j, i]
        fm[6 + i, 12 + i] = -dt
    tmp = fm @ p_cov
    p_new = tmp @ fm.T
    qa, qg = (noise[1] * dt) ** 2, (noise[0] * dt) ** 2
    wg, wa = noise[2] ** 2 * dt, noise[3] ** 2 * dt
    for i in range(3):
        p_new[3 + i, 3 + i] += qa
        p_new[6 + i, 6 + i] += qg
        p_new[9 + i, 9 + i] += wa
        p_new[12 + i, 12 + i] += wg
    for i in range(NE):
        for j in range(i + 1, NE):
            s = 0.5 * (p_new[i, j] + p_new[j, i])
            p_new[i, j] = s
            p_new[j, i] = s
    for i in range(NE):
        for j in range(NE):
            p_out[i, j] = p_new[i, j]


@numba.njit(cache=True)
def pose_update(x, p_cov, zp, zq, r_diag, gate):
    """Update ``x``, ``p_cov`` in place with a pose ``(zp (3,), zq (4,))``.

    ``r_diag`` (6,) measurement variances (position m^2, attitude rad^2).  Returns the
    normalised innovation squared (NIS, chi-square with 6 dof); a measurement whose NIS exceeds
    ``gate`` is rejected (state unchanged) and its NIS returned negated.
    """
    y = np.empty(6)
    for i in range(3):
        y[i] = zp[i] - x[i]
    # Log(q^-1 zq)
    qw, qx, qy, qz = x[6], -x[7], -x[8], -x[9]
    a0 = qw * zq[0] - qx * zq[1] - qy * zq[2] - qz * zq[3]
    a1 = qw * zq[1] + qx * zq[0] + qy * zq[3] - qz * zq[2]
    a2 = qw * zq[2] - qx * zq[3] + qy * zq[0] + qz * zq[1]
    a3 = qw * zq[3] + qx * zq[2] - qy * zq[1] + qz * zq[0]
    if a0 < 0.0:
        a0, a1, a2, a3 = -a0, -a1, -a2, -a3
    sv = math.sqrt(a1 * a1 + a2 * a2 + a3 * a3)
    ang = 2.0 * math.atan2(sv, a0)
    k = ang / sv if sv > 1e-12 else 2.0
    y[3], y[4], y[5] = k * a1, k * a2, k * a3
    idx = np.array([0, 1, 2, 6, 7, 8])
    s_mat = np.empty((6, 6))
    ph = np.empty((NE, 6))
    for i in range(NE):
        for j in range(6):
            ph[i, j] = p_cov[i, idx[j]]
    for i in range(6):
        for j in range(6):
            s_mat[i, j] = ph[idx[i], j]
        s_mat[i, i] += r_diag[i]
    s_inv = np.linalg.inv(s_mat)
    nis = 0.0
    for i in range(6):
        for j in range(6):
            nis += y[i] * s_inv[i, j] * y[j]
    if nis > gate:
        return -nis
    kg = ph @ s_inv  # (15, 6)
    dx = kg @ y
    ikh = np.eye(NE)
    for i in range(NE):
        for j in range(6):
            ikh[i, idx[j]] -= kg[i, j]
    p_new = ikh @ p_cov @ ikh.T
    for i in range(NE):
        for j in range(NE):
            s = 0.0
            for m in range(6):
                s += kg[i, m] * r_diag[m] * kg[j, m]
            p_new[i, j] += s
    for i in range(NE):
        for j in range(i + 1, NE):
            s = 0.5 * (p_new[i, j] + p_new[j, i])
            p_new[i, j] = s
            p_new[j, i] = s
    for i in range(NE):
        for j in range(NE):
            p_cov[i, j] = p_new[i, j]
    for i in range(3):
        x[i] += dx[i]
        x[3 + i] += dx[3 + i]
        x[10 + i] += dx[9 + i]
        x[13 + i] += dx[12 + i]
    q_new = np.empty(4)
    _qmul_exp(x[6:10], dx[6:9], q_new)
    for k in range(4):
        x[6 + k] = q_new[k]
    return nis


@numba.njit(cache=True)
def run_batch(hx, hp, himu, hstep, head, imu, steps, dt, g, noise):
    """Propagate the ring buffer over ``imu`` (n, 6) samples taken at ``steps`` (n,); returns the new head."""
    size = hx.shape[0]
    for n in range(imu.shape[0]):
        nxt = (head + 1) % size
        propagate(hx[head], hp[head], imu[n], dt, g, noise, hx[nxt], hp[nxt])
        for k in range(imu.shape[1]):  # element copies, as above
            himu[nxt, k] = imu[n, k]
        hstep[nxt] = steps[n]
        head = nxt
    return head


@numba.njit(cache=True)
def delayed_update(hx, hp, himu, hstep, head, stamp_step, zp, zq, r_diag, gate, dt, g, noise):
    """Apply a pose taken at ``stamp_step`` to the buffered state of that step, then re-propagate
    to ``head`` with the buffered IMU samples.  Returns the NIS (negative: gated out; NaN: the
    stamp is older than the buffer)."""
    size = hx.shape[0]
    i = head
    for _ in range(size):
        if hstep[i] <= stamp_step:
            break
        i = (i - 1) % size
    if hstep[i] != stamp_step and hstep[i] < stamp_step - 1:
        return np.nan
    if hstep[i] > stamp_step:
        return np.nan
    nis = pose_update(hx[i], hp[i], zp, zq, r_diag, gate)
    if nis < 0.0:
        return nis
    while i != head:
        nxt = (i + 1) % size
        propagate(hx[i], hp[i], himu[nxt], dt, g, noise, hx[nxt], hp[nxt])
        i = nxt
    return nis


@numba.njit(cache=True)
def arm_filter(x, p, enc, phi, gam, q, r):
    """Kalman filter of the arm ``[l, l']`` over encoder samples ``enc`` (n, 2) = (arm length,
    servo angle): predict one step with eq. (4) discretised (``x+ = phi x + gam [alpha, 1]``,
    ``alpha`` the servo feedback of the sample: the angle that drove the step just ended),
    correct with the arm length.  ``x``, ``p`` in place."""
    for n in range(enc.shape[0]):
        alpha = enc[n, 1]
        x0 = phi[0, 0] * x[0] + phi[0, 1] * x[1] + gam[0, 0] * alpha + gam[0, 1]
        x1 = phi[1, 0] * x[0] + phi[1, 1] * x[1] + gam[1, 0] * alpha + gam[1, 1]
        a00 = phi[0, 0] * p[0, 0] + phi[0, 1] * p[1, 0]
        a01 = phi[0, 0] * p[0, 1] + phi[0, 1] * p[1, 1]
        a10 = phi[1, 0] * p[0, 0] + phi[1, 1] * p[1, 0]
        a11 = phi[1, 0] * p[0, 1] + phi[1, 1] * p[1, 1]
        p00 = a00 * phi[0, 0] + a01 * phi[0, 1] + q[0, 0]
        p01 = a00 * phi[1, 0] + a01 * phi[1, 1] + q[0, 1]
        p10 = a10 * phi[0, 0] + a11 * phi[0, 1] + q[1, 0]
        p11 = a10 * phi[1, 0] + a11 * phi[1, 1] + q[1, 1]
        s = p00 + r
        k0, k1 = p00 / s, p10 / s
        y = enc[n, 0] - x0
        x[0] = x0 + k0 * y
        x[1] = x1 + k1 * y
        p[0, 0] = p00 - k0 * p00
        p[0, 1] = p01 - k0 * p01
        p[1, 0] = p10 - k1 * p00
        p[1, 1] = p11 - k1 * p01


@numba.njit(cache=True)
def observer_update(state, dt, q, vel, accel_b, rate_b, rotors, ell, c, tau_a, wn, tau_t):
    """One step of the disturbance observers of :mod:`morphquad.estimation.estimator`.

    ``state`` (18,) = d_acc (3), d_tau (3), then the second-order filters: rate y, y' and rotor
    torque y, y' (3 each); ``c`` the packed vehicle constants.  In place.
    """
    kt, m, kap = c[C_KT], c[C_MASS], c[C_KAPPA]
    r = np.empty((3, 3))
    _rot(q, r)
    f0, f1, f2, f3 = kt * rotors[0] ** 2, kt * rotors[1] ** 2, kt * rotors[2] ** 2, kt * rotors[3] ** 2
    speed = math.sqrt(vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
    drag = c[C_CD] + c[C_CD2] * speed
    vz = vel[0] * r[0, 2] + vel[1] * r[1, 2] + vel[2] * r[2, 2]
    lift = c[C_LIFT] * max(speed * speed - vz * vz, 0.0)
    sb0, sb1, sb2 = accel_b[0], accel_b[1], accel_b[2] - (f0 + f1 + f2 + f3 + lift) / m
    a = dt / (tau_a + dt)
    for i in range(3):
        raw = r[i, 0] * sb0 + r[i, 1] * sb1 + r[i, 2] * sb2 + drag * vel[i]
        state[i] += a * (raw - state[i])
    tau = (ell * (f1 - f3), ell * (f2 - f0), kap * (f0 - f1 + f2 - f3))
    b = dt / (tau_t + dt)
    l2 = ell * ell
    for i in range(3):
        for off, u in ((6, rate_b[i]), (12, tau[i])):
            y, dy = state[off + i], state[off + 3 + i]
            dy += dt * (wn * wn * (u - y) - 1.4 * wn * dy)
            y += dt * dy
            state[off + i], state[off + 3 + i] = y, dy
        j = c[C_JB + i] + c[C_JA + i] * l2
        raw_t = j * state[9 + i] - state[12 + i]
        state[3 + i] += b * (raw_t - state[3 + i])


@numba.njit(cache=True)
def observer_init(state, rate_b, rotors, ell, c):
    """Start the second-order filters at the current rate and rotor torque (no transient)."""
    kt, kap = c[C_KT], c[C_KAPPA]
    f0, f1, f2, f3 = kt * rotors[0] ** 2, kt * rotors[1] ** 2, kt * rotors[2] ** 2, kt * rotors[3] ** 2
    tau = (ell * (f1 - f3), ell * (f2 - f0), kap * (f0 - f1 + f2 - f3))
    for i in range(3):
        state[6 + i] = rate_b[i]
        state[9 + i] = 0.0
        state[12 + i] = tau[i]
        state[15 + i] = 0.0
