"""Differential flatness map (paper Sec. II.D, eqs. 7-8) with its vector-Jacobian product.

From flat outputs ``(p, psi, l)`` and derivatives to attitude, body rates and accelerations,
thrust, torques, per-rotor thrusts and speeds (with the arm-dependent allocation of eq. 2 and
``J(l)``) and the servo angle (eq. 4 solved for alpha).

Steps (vectorised over samples)::

    t  = a + g e3 + c_d v - a_ext,   t' = j + c_d a,   t'' = s + c_d j   (eq. 1b, drag, environment)
    n  = |t|,  z = t / n,  z' , z''                                   (body z axis and derivatives)
    T  = m n - k_L (|v|^2 - (v . z)^2)                                (rotor thrust: less the lift)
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

The per-sample arithmetic is compiled (:mod:`morphquad.flatness.kernels`); these wrappers
allocate the outputs and raise the typed errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import FlatnessSingularityError
from morphquad.flatness.kernels import N_CACHE, StateArrays, StateGrads, flat_backward, flat_forward
from morphquad.flatness.outputs import FlatOutputs, FlatOutputsGrad
from morphquad.model.packing import pack_vehicle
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
    external_acceleration_mps2 : tuple of 3 floats
        A steady acceleration the environment adds (world frame, e.g. a known updraft or a
        calibrated bias; default zero): the thrust then provides ``a + g e3 + c_d v - a_ext``.
    """

    min_specific_thrust_mps2: float = 1e-3
    min_one_plus_cos_tilt: float = 1e-6
    external_acceleration_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class FlatState:
    """States and inputs along flat outputs (N samples, time-major).

    Attributes
    ----------
    quaternion_wxyz : (N, 4)       body -> world, scalar first
    body_rate_radps : (N, 3)       body frame
    body_acc_radps2 : (N, 3)       body frame
    thrust_n : (N,)                the rotors' total thrust (the force along body z less the
                                   translational lift, when the vehicle has one)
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

    @property
    def tilt_rad(self) -> np.ndarray:
        """Angle between body z and world z, rad, (N,)."""
        return np.arccos(np.clip(self.cos_tilt, -1.0, 1.0))

    def plant_state(self, index: int):
        """The simulator state at sample ``index`` (rotors at their feed-forward speeds)."""
        from morphquad.model.dynamics import PlantState

        f = self.flat
        servo = 0.0 if self.servo_angle_rad is None else float(self.servo_angle_rad[index])
        return PlantState(
            f.position_m[index].copy(),
            f.velocity_mps[index].copy(),
            self.quaternion_wxyz[index].copy(),
            self.body_rate_radps[index].copy(),
            self.rotor_speed_radps[index].copy(),
            float(f.arm_length_m[index]),
            float(f.arm_rate_mps[index]),
            servo,
        )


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


def flat_derivatives(f: FlatOutputs) -> np.ndarray:
    """The kernels' layout of ``f`` (:mod:`morphquad.flatness.kernels`): ``der[k, d, j]``, (5, 5, N),
    the k-th derivative of the position (d = 0-2, orders 0-4), the arm length (d = 3, orders 0-3)
    and the yaw (d = 4, orders 0-2) at sample j; the orders a flat output does not have are 0."""
    n = f.num_samples
    der = np.zeros((5, 5, n))
    for k, v in enumerate((f.position_m, f.velocity_mps, f.acceleration_mps2, f.jerk_mps3, f.snap_mps4)):
        der[k, :3] = np.asarray(v, dtype=float).T
    for k, v in enumerate((f.arm_length_m, f.arm_rate_mps, f.arm_acc_mps2, f.arm_jerk_mps3)):
        der[k, 3] = v
    for k, v in enumerate((f.yaw_rad, f.yaw_rate_radps, f.yaw_acc_radps2)):
        der[k, 4] = v
    return der


def _forward(params: VehicleParams, f: FlatOutputs, opts: FlatnessOptions, *, keep: bool = False):
    """Run the compiled forward map on ``f``: (bad, code, the outputs as :data:`StateArrays`, the
    cache its VJP reads, which has no rows unless ``keep``)."""
    n = f.num_samples
    st = StateArrays(
        np.empty((n, 4)),
        np.empty((n, 3)),
        np.empty((n, 3)),
        np.empty(n),
        np.empty((n, 3)),
        np.empty((n, 4)),
        np.empty(n),
        np.zeros(n),
        np.zeros(n),
    )
    cache = np.empty((n if keep else 0, N_CACHE))
    guards = (float(opts.min_specific_thrust_mps2), float(opts.min_one_plus_cos_tilt))
    consts = pack_vehicle(params, opts.external_acceleration_mps2)
    bad, code = flat_forward(flat_derivatives(f), consts, guards, st, cache)
    return bad, code, st, cache


def flat_state(params: VehicleParams, flat: FlatOutputs, options: FlatnessOptions | None = None) -> FlatState:
    """Evaluate the flatness map (module docstring) on N samples (compiled kernel).

    Raises
    ------
    FlatnessSingularityError
        At zero specific thrust or an inverted attitude (names the first sample and value).
    """
    opts = options or FlatnessOptions()
    f = flat
    bad, code, out, _ = _forward(params, f, opts)
    quat, om, omd, thrust, torque, rf, cos_tilt, servo, rate = out
    if code == 1:
        t = (
            f.acceleration_mps2[bad]
            + params.drag_coeff_per_s * f.velocity_mps[bad]
            + [0.0, 0.0, GRAVITY_MPS2]
            - np.asarray(opts.external_acceleration_mps2)
        )
        raise FlatnessSingularityError(
            bad,
            f"flatness map undefined at sample {bad} (t = {f.time_s[bad]:.4f} s): specific thrust "
            f"|a + g e3| = {np.linalg.norm(t):.2e} m/s^2 < {opts.min_specific_thrust_mps2:g} (free fall)",
        )
    if code == 2:
        raise FlatnessSingularityError(
            bad,
            f"flatness map singular at sample {bad} (t = {f.time_s[bad]:.4f} s): vehicle inverted "
            f"(tilt within {np.degrees(np.sqrt(2 * opts.min_one_plus_cos_tilt)):.2f} deg of 180 deg)",
        )
    speed = np.sqrt(np.maximum(rf, 0.0) / params.thrust_coeff_n_per_radps2)
    has_arm = params.arm is not None
    return FlatState(
        quat, om, omd, thrust, torque, rf, speed, cos_tilt, servo if has_arm else None, rate if has_arm else None, flat
    )


def flat_state_vjp(
    params: VehicleParams, state: FlatState, grad: FlatStateGrad, options: FlatnessOptions | None = None
) -> FlatOutputsGrad:
    """Vector-Jacobian product of :func:`flat_state` (reverse mode, hand-written, compiled).

    Parameters
    ----------
    state : FlatState
        Output of :func:`flat_state`.
    grad : FlatStateGrad
        Gradient of a scalar w.r.t. any of the outputs (None means zero).

    Returns
    -------
    FlatOutputsGrad
        Gradient of the same scalar w.r.t. the flat-output samples.
    """
    f = state.flat
    n = f.num_samples
    opts = options or FlatnessOptions()
    cache = _forward(params, f, opts, keep=True)[3]  # the forward's intermediate values, which the VJP reads

    def g(x, shape):
        return np.zeros(shape) if x is None else np.ascontiguousarray(x, dtype=float)

    grads = StateGrads(
        g(grad.thrust_n, n),
        g(grad.body_rate_radps, (n, 3)),
        g(grad.body_acc_radps2, (n, 3)),
        g(grad.torque_nm, (n, 3)),
        g(grad.rotor_thrust_n, (n, 4)),
        g(grad.cos_tilt, n),
        np.zeros((n, 3)),
        g(grad.servo_angle_rad, n),
        g(grad.servo_rate_radps, n),
    )
    out = np.zeros((5, 5, n))
    flat_backward(flat_derivatives(f), pack_vehicle(params, opts.external_acceleration_mps2), grads, out, cache)
    vectors = (np.ascontiguousarray(out[k, :3].T) for k in (1, 2, 3, 4))
    yaw = (out[k, 4].copy() for k in range(3))
    return FlatOutputsGrad(*vectors, *yaw, *(out[k, 3].copy() for k in range(4)))
