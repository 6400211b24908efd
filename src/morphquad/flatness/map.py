"""Differential flatness map (paper Sec. II.D, eqs. 7-8) with its vector-Jacobian product.

From flat outputs ``(p, psi, l)`` and derivatives to attitude, body rates and accelerations,
thrust, torques, per-rotor thrusts and speeds (with the arm-dependent allocation of eq. 2 and
``J(l)``) and the servo angle (eq. 4 solved for alpha).

Steps (vectorised over samples)::

    t  = a + g e3 + c_d v,   t' = j + c_d a,   t'' = s + c_d j        (eq. 1b with linear drag)
    n  = |t|,  T = m n,  z = t / n,  z' , z''                         (body z axis and derivatives)
    Hopf tilt (z = (za, zb, zc), k = 1/(1 + zc), u = zc' k, w = zc'' k - u^2):
        W1 = -zb' + zb u,  W2 = za' - za u,  W3 = (zb za' - za zb') k
        W1' = -zb'' + zb' u + zb w,  W2' = za'' - za' u - za w,  W3' = (zb za'' - za zb'') k - W3 u
    yaw:  w = Rz(psi)^T W + psi' e3,   w' = Rz(psi)^T W' + psi' (w2, -w1, 0) + psi'' e3
    tau = J(l) w' + J'(l) l' w + w x J(l) w                           (eq. 1c with J' w)
    f   = A(l)^-1 [T, tau]                                            (eq. 2 inverted)
    alpha = (l'' - a l' - b l - d) / c,  alpha' = (l''' - a l'' - b l') / c   (eq. 4)

The attitude is ``q = q_tilt(z) * q_z(psi)`` with ``q_tilt = [1 + zc, -zb, za, 0] / sqrt(2 (1 + zc))``:
singular only for an inverted vehicle (``zc -> -1``) and for zero thrust (``n -> 0``); both raise
:class:`~morphquad.errors.FlatnessSingularityError`.  The yaw ``psi`` is this parametrisation's
heading; it equals the ZYX yaw when the tilt is about a single body axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import FlatnessSingularityError
from morphquad.flatness.outputs import FlatOutputs, FlatOutputsGrad
from morphquad.model.allocation import rotor_thrusts_from_wrench, rotor_thrusts_vjp
from morphquad.model.params import VehicleParams


@dataclass(frozen=True, kw_only=True)
class FlatnessOptions:
    """Guards of the flatness map.

    Parameters
    ----------
    min_specific_thrust_mps2 : float
        Smallest ``|a + g e3|`` accepted (default 1e-3 m/s^2): below it the thrust direction
        is undefined.
    min_one_plus_cos_tilt : float
        Smallest ``1 + cos(tilt)`` accepted (default 1e-6, i.e. tilt up to ~179.9 deg).
    """

    min_specific_thrust_mps2: float = 1e-3
    min_one_plus_cos_tilt: float = 1e-6


@dataclass(frozen=True)
class FlatState:
    """States and inputs along flat outputs (N samples, time-major).

    Attributes
    ----------
    quaternion_wxyz : (N, 4)       body -> world, scalar first
    body_rate_radps : (N, 3)       body frame
    body_acc_radps2 : (N, 3)       body frame
    thrust_n : (N,)                total thrust
    torque_nm : (N, 3)             body torques
    rotor_thrust_n : (N, 4)        per-rotor thrusts (may be negative if infeasible)
    rotor_speed_radps : (N, 4)     ``sqrt(max(f, 0) / k_T)``
    cos_tilt : (N,)                ``z_body . e3``
    servo_angle_rad, servo_rate_radps : (N,) or None   None for a rigid vehicle
    flat : FlatOutputs             the inputs (kept for the vector-Jacobian product)
    """

    quaternion_wxyz: np.ndarray
    body_rate_radps: np.ndarray
    body_acc_radps2: np.ndarray
    thrust_n: np.ndarray
    torque_nm: np.ndarray
    rotor_thrust_n: np.ndarray
    rotor_speed_radps: np.ndarray
    cos_tilt: np.ndarray
    servo_angle_rad: np.ndarray | None
    servo_rate_radps: np.ndarray | None
    flat: FlatOutputs
    _cache: tuple

    @property
    def tilt_rad(self) -> np.ndarray:
        """Angle between body z and world z, rad, (N,)."""
        return np.arccos(np.clip(self.cos_tilt, -1.0, 1.0))

    def plant_state(self, index: int):
        """The simulator state at sample ``index`` (rotors at their feed-forward speeds)."""
        from morphquad.model.dynamics import PlantState

        f = self.flat
        servo = 0.0 if self.servo_angle_rad is None else float(self.servo_angle_rad[index])
        return PlantState(f.position_m[index].copy(), f.velocity_mps[index].copy(),
                          self.quaternion_wxyz[index].copy(), self.body_rate_radps[index].copy(),
                          self.rotor_speed_radps[index].copy(), float(f.arm_length_m[index]),
                          float(f.arm_rate_mps[index]), servo)


@dataclass(frozen=True)
class FlatStateGrad:
    """Gradient of a scalar w.r.t. outputs of :func:`flat_state`; any field may be None (zero)."""

    thrust_n: np.ndarray | None = None
    body_rate_radps: np.ndarray | None = None
    body_acc_radps2: np.ndarray | None = None
    torque_nm: np.ndarray | None = None
    rotor_thrust_n: np.ndarray | None = None
    cos_tilt: np.ndarray | None = None
    servo_angle_rad: np.ndarray | None = None
    servo_rate_radps: np.ndarray | None = None


def _dot(x, y):
    return np.einsum("ij,ij->i", x, y)


def flat_state(params: VehicleParams, flat: FlatOutputs, options: FlatnessOptions | None = None) -> FlatState:
    """Evaluate the flatness map (module docstring) on N samples.

    Raises
    ------
    FlatnessSingularityError
        At zero specific thrust or an inverted attitude (names the first sample and value).
    """
    opts = options or FlatnessOptions()
    cd = params.drag_coeff_per_s
    t = flat.acceleration_mps2 + cd * flat.velocity_mps
    t[:, 2] += GRAVITY_MPS2
    td = flat.jerk_mps3 + cd * flat.acceleration_mps2
    tdd = flat.snap_mps4 + cd * flat.jerk_mps3
    n = np.linalg.norm(t, axis=1)
    bad = np.flatnonzero(n < opts.min_specific_thrust_mps2)
    if bad.size:
        i = int(bad[0])
        raise FlatnessSingularityError(
            i, f"flatness map undefined at sample {i} (t = {flat.time_s[i]:.4f} s): specific thrust "
               f"|a + g e3| = {n[i]:.2e} m/s^2 < {opts.min_specific_thrust_mps2:g} (free fall)")
    z = t / n[:, None]
    nd = _dot(z, td)
    zd = (td - nd[:, None] * z) / n[:, None]
    ndd = _dot(zd, td) + _dot(z, tdd)
    zdd = (tdd - 2.0 * nd[:, None] * zd - ndd[:, None] * z) / n[:, None]
    a, b, c = z[:, 0], z[:, 1], z[:, 2]
    ad, bd, cdot = zd[:, 0], zd[:, 1], zd[:, 2]
    add, bdd, cdd = zdd[:, 0], zdd[:, 1], zdd[:, 2]
    opc = 1.0 + c
    bad = np.flatnonzero(opc < opts.min_one_plus_cos_tilt)
    if bad.size:
        i = int(bad[0])
        raise FlatnessSingularityError(
            i, f"flatness map singular at sample {i} (t = {flat.time_s[i]:.4f} s): vehicle inverted "
               f"(tilt {np.degrees(np.arccos(np.clip(c[i], -1, 1))):.2f} deg)")
    k = 1.0 / opc
    u = cdot * k
    w = cdd * k - u * u
    om_t = np.stack([-bd + b * u, ad - a * u, (b * ad - a * bd) * k], axis=1)
    omd_t = np.stack([-bdd + bd * u + b * w, add - ad * u - a * w,
                      (b * add - a * bdd) * k - om_t[:, 2] * u], axis=1)
    psi, psid, psidd = flat.yaw_rad, flat.yaw_rate_radps, flat.yaw_acc_radps2
    cp, sp = np.cos(psi), np.sin(psi)
    omega = np.stack([cp * om_t[:, 0] + sp * om_t[:, 1], -sp * om_t[:, 0] + cp * om_t[:, 1],
                      om_t[:, 2] + psid], axis=1)
    r1 = cp * omd_t[:, 0] + sp * omd_t[:, 1]
    r2 = -sp * omd_t[:, 0] + cp * omd_t[:, 1]
    omega_d = np.stack([r1 + psid * omega[:, 1], r2 - psid * omega[:, 0], omd_t[:, 2] + psidd], axis=1)
    ell, elld = flat.arm_length_m, flat.arm_rate_mps
    jmat = params.inertia_diag_kgm2(ell)
    jdot = params.inertia_diag_derivative(ell) * elld[:, None]
    jw = jmat * omega
    torque = jmat * omega_d + jdot * omega + np.cross(omega, jw)
    thrust = params.mass_kg * n
    f = rotor_thrusts_from_wrench(params, thrust, torque, ell)
    speed = np.sqrt(np.maximum(f, 0.0) / params.thrust_coeff_n_per_radps2)
    s2 = np.sqrt(2.0 * opc)
    q_tilt = np.stack([opc / s2, -b / s2, a / s2], axis=1)
    ch, sh = np.cos(0.5 * psi), np.sin(0.5 * psi)
    quat = np.stack([q_tilt[:, 0] * ch, q_tilt[:, 1] * ch + q_tilt[:, 2] * sh,
                     q_tilt[:, 2] * ch - q_tilt[:, 1] * sh, q_tilt[:, 0] * sh], axis=1)
    servo = servo_rate = None
    if params.arm is not None:
        dyn = params.arm.dynamics
        servo = dyn.servo_angle_for(ell, elld, flat.arm_acc_mps2)
        servo_rate = dyn.servo_rate_for(elld, flat.arm_acc_mps2, flat.arm_jerk_mps3)
    cache = (t, td, tdd, n, z, nd, zd, ndd, zdd, k, u, w, om_t, omd_t, cp, sp, jmat, jdot, jw)
    return FlatState(quat, omega, omega_d, thrust, torque, f, speed, c.copy(), servo, servo_rate, flat, cache)


def flat_state_vjp(params: VehicleParams, state: FlatState, grad: FlatStateGrad) -> FlatOutputsGrad:
    """Vector-Jacobian product of :func:`flat_state` (reverse mode, hand-written).

    Parameters
    ----------
    state : FlatState
        Output of :func:`flat_state` (holds the forward intermediates).
    grad : FlatStateGrad
        Gradient of a scalar w.r.t. any of the outputs (None means zero).

    Returns
    -------
    FlatOutputsGrad
        Gradient of the same scalar w.r.t. the flat-output samples.
    """
    flat = state.flat
    nsamp = flat.num_samples
    (t, td, tdd, n, z, nd, zd, ndd, zdd, k, u, w, om_t, omd_t, cp, sp, jmat, jdot, jw) = state._cache
    z3, z1 = np.zeros((nsamp, 3)), np.zeros(nsamp)

    def g(x, zero):
        return zero.copy() if x is None else np.array(x, dtype=float)

    g_thrust = g(grad.thrust_n, z1)
    g_om = g(grad.body_rate_radps, z3)
    g_omd = g(grad.body_acc_radps2, z3)
    g_tau = g(grad.torque_nm, z3)
    ell, elld = flat.arm_length_m, flat.arm_rate_mps
    g_ell, g_elld, g_elldd, g_ellddd = z1.copy(), z1.copy(), z1.copy(), z1.copy()
    if grad.rotor_thrust_n is not None:
        gt, gtau, gl = rotor_thrusts_vjp(params, grad.rotor_thrust_n, state.torque_nm, ell)
        g_thrust += gt
        g_tau += gtau
        g_ell += gl
    omega, omega_d = state.body_rate_radps, state.body_acc_radps2
    # tau = J w' + J' w + w x (J w)
    g_omd += jmat * g_tau
    g_om += jdot * g_tau + np.cross(jw, g_tau) + jmat * np.cross(g_tau, omega)
    g_j = g_tau * omega_d + omega * np.cross(g_tau, omega)
    g_jdot = g_tau * omega
    dj = params.inertia_diag_derivative(ell)  # 2 J_arm l
    g_ell += np.sum(g_j * dj, axis=1) + np.sum(g_jdot * 2.0 * np.asarray(params.inertia_arm_kg), axis=1) * elld
    g_elld += np.sum(g_jdot * dj, axis=1)
    # yaw rotation of the tilt rates
    psid = flat.yaw_rate_radps
    g_om[:, 1] += g_omd[:, 0] * psid
    g_om[:, 0] -= g_omd[:, 1] * psid
    g_psid = g_omd[:, 0] * omega[:, 1] - g_omd[:, 1] * omega[:, 0] + g_om[:, 2]
    g_psidd = g_omd[:, 2].copy()
    r1 = cp * omd_t[:, 0] + sp * omd_t[:, 1]
    r2 = -sp * omd_t[:, 0] + cp * omd_t[:, 1]
    g_psi = g_omd[:, 0] * r2 - g_omd[:, 1] * r1 + g_om[:, 0] * omega[:, 1] - g_om[:, 1] * (omega[:, 0])
    g_psi = g_psi + 0.0
    g_Wd = np.stack([cp * g_omd[:, 0] - sp * g_omd[:, 1], sp * g_omd[:, 0] + cp * g_omd[:, 1], g_omd[:, 2]], 1)
    g_W = np.stack([cp * g_om[:, 0] - sp * g_om[:, 1], sp * g_om[:, 0] + cp * g_om[:, 1], g_om[:, 2]], 1)
    # Hopf tilt rates
    a, b, c = z[:, 0], z[:, 1], z[:, 2]
    ad, bd, cdot = zd[:, 0], zd[:, 1], zd[:, 2]
    add, bdd, cdd = zdd[:, 0], zdd[:, 1], zdd[:, 2]
    gz, gzd, gzdd = z3.copy(), z3.copy(), z3.copy()
    gz[:, 2] += g(grad.cos_tilt, z1)
    W3 = om_t[:, 2]
    # W3' = (b a'' - a b'') k - W3 u
    g3 = g_Wd[:, 2]
    g_W3 = g_W[:, 2] - g3 * u
    g_u = -g3 * W3
    g_k = g3 * (b * add - a * bdd)
    gz[:, 1] += g3 * add * k
    gzdd[:, 0] += g3 * b * k
    gz[:, 0] -= g3 * bdd * k
    gzdd[:, 1] -= g3 * a * k
    # W2' = a'' - a' u - a w
    g2 = g_Wd[:, 1]
    gzdd[:, 0] += g2
    gzd[:, 0] -= g2 * u
    g_u -= g2 * ad
    gz[:, 0] -= g2 * w
    g_w = -g2 * a
    # W1' = -b'' + b' u + b w
    g1 = g_Wd[:, 0]
    gzdd[:, 1] -= g1
    gzd[:, 1] += g1 * u
    g_u += g1 * bd
    gz[:, 1] += g1 * w
    g_w += g1 * b
    # W3 = (b a' - a b') k
    gz[:, 1] += g_W3 * ad * k
    gzd[:, 0] += g_W3 * b * k
    gz[:, 0] -= g_W3 * bd * k
    gzd[:, 1] -= g_W3 * a * k
    g_k += g_W3 * (b * ad - a * bd)
    # W2 = a' - a u ;  W1 = -b' + b u
    gzd[:, 0] += g_W[:, 1]
    gz[:, 0] -= g_W[:, 1] * u
    g_u -= g_W[:, 1] * a
    gzd[:, 1] -= g_W[:, 0]
    gz[:, 1] += g_W[:, 0] * u
    g_u += g_W[:, 0] * b
    # w = c'' k - u^2 ; u = c' k ; k = 1 / (1 + c)
    gzdd[:, 2] += g_w * k
    g_k += g_w * cdd
    g_u -= 2.0 * u * g_w
    gzd[:, 2] += g_u * k
    g_k += g_u * cdot
    gz[:, 2] -= g_k * k * k
    # normalisation: z'' = (t'' - 2 n' z' - n'' z)/n, n'' = z'.t' + z.t'', z' = (t' - n' z)/n, n' = z.t'
    inv_n = 1.0 / n
    g_n = params.mass_kg * g_thrust
    g_tdd = gzdd * inv_n[:, None]
    g_nd = -2.0 * _dot(gzdd, zd) * inv_n
    gzd += -2.0 * (nd * inv_n)[:, None] * gzdd
    g_ndd = -_dot(gzdd, z) * inv_n
    gz += -(ndd * inv_n)[:, None] * gzdd
    g_n -= _dot(gzdd, zdd) * inv_n
    gzd += g_ndd[:, None] * td
    g_td = g_ndd[:, None] * zd
    gz += g_ndd[:, None] * tdd
    g_tdd += g_ndd[:, None] * z
    g_td += gzd * inv_n[:, None]
    g_nd -= _dot(gzd, z) * inv_n
    gz += -(nd * inv_n)[:, None] * gzd
    g_n -= _dot(gzd, zd) * inv_n
    gz += g_nd[:, None] * td
    g_td += g_nd[:, None] * z
    g_t = (gz - _dot(gz, z)[:, None] * z) * inv_n[:, None] + g_n[:, None] * z
    cdr = params.drag_coeff_per_s
    # servo angle and rate (eq. 4)
    if params.arm is not None:
        ka, kb, kc = params.arm.dynamics.servo_angle_gradient()  # d alpha / d(l, l', l'')
        ga = g(grad.servo_angle_rad, z1)
        gr = g(grad.servo_rate_radps, z1)
        g_ell += ka * ga
        g_elld += kb * ga + ka * gr
        g_elldd += kc * ga + kb * gr
        g_ellddd += kc * gr
    return FlatOutputsGrad(
        velocity_mps=cdr * g_t,
        acceleration_mps2=g_t + cdr * g_td,
        jerk_mps3=g_td + cdr * g_tdd,
        snap_mps4=g_tdd,
        yaw_rad=g_psi,
        yaw_rate_radps=g_psid,
        yaw_acc_radps2=g_psidd,
        arm_length_m=g_ell,
        arm_rate_mps=g_elld,
        arm_acc_mps2=g_elldd,
        arm_jerk_mps3=g_ellddd,
    )
