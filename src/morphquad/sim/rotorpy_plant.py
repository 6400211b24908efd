"""RotorPy (an independent simulator, optional extra ``morphquad[rotorpy]``) as the plant.

RotorPy 3's ``Multirotor`` integrates its own rigid-body and motor model (``solve_ivp``) and
optionally its aerodynamics (parasitic drag, rotor drag, induced inflow, translational lift).
It caches the inertia and the rotor geometry in ``__init__``; the morphing wrapper here
(:class:`MorphingMultirotor`, built on first use) updates ``rotor_pos``, the geometry, ``inertia``,
``inv_inertia`` and the allocation matrices from the arm length before every step.  The arm
itself is not part of RotorPy: its eq. (4) dynamics, driven by the rate-limited servo, are
integrated exactly here, and the wrapper adds the ``J'(l) w`` term of the time-varying inertia to
RotorPy's Euler equation.  RotorPy has no rotor gyroscopic term (our plant has); the two models
differ there by design.

The additive disturbance of the paper is applied as a velocity/position increment per step.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from morphquad.extras import available, require
from morphquad.model.dynamics import IDX_ARM, IDX_ARM_RATE, SL_POS, SL_QUAT, SL_RATE, SL_ROTOR, SL_VEL
from morphquad.model.params import VehicleParams
from morphquad.sim.simulator import SimOptions, Simulator

# RotorPy's Hummingbird aerodynamic coefficients, used when aero is on (assumed for our vehicle)
AERO_DEFAULTS = {
    "c_Dx": 0.5e-2,
    "c_Dy": 0.5e-2,
    "c_Dz": 1e-2,
    "k_d": 1.19e-4,
    "k_z": 2.32e-4,
    "k_h": 3.39e-3,
    "k_flap": 0.0,
}


def rotorpy_available() -> bool:
    """True when the optional ``rotorpy`` package is installed (a broken install raises)."""
    return available("rotorpy")


def quad_params(params: VehicleParams, arm_length_m: float, aero: bool) -> dict:
    """RotorPy's parameter dictionary for our "+" vehicle at one arm length."""
    j = params.inertia_diag_kgm2(arm_length_m)
    ell = float(arm_length_m)
    d = {
        "mass": params.mass_kg,
        "Ixx": j[0],
        "Iyy": j[1],
        "Izz": j[2],
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_radius": 0.1,
        "rotor_pos": {
            "r1": np.array([ell, 0, 0.0]),
            "r2": np.array([0, ell, 0.0]),
            "r3": np.array([-ell, 0, 0.0]),
            "r4": np.array([0, -ell, 0.0]),
        },
        "rotor_directions": np.array([1, -1, 1, -1]),  # eq. (2): +k_M for rotors 1 and 3
        "rI": np.zeros(3),
        "k_eta": params.thrust_coeff_n_per_radps2,
        "k_m": params.moment_coeff_nm_per_radps2,
        "tau_m": max(params.motor_time_constant_s, 1e-4),
        "rotor_speed_min": params.rotor_speed_min_radps,
        "rotor_speed_max": params.rotor_speed_max_radps,
        "motor_noise_std": 0.0,
    }
    d.update(AERO_DEFAULTS if aero else {k: 0.0 for k in AERO_DEFAULTS})
    return d


def _morphing_class():
    from rotorpy.vehicles.multirotor import Multirotor

    class MorphingMultirotor(Multirotor):
        """RotorPy multirotor whose arm length (rotor positions, inertia, allocation) can change."""

        jdot = np.zeros(3)

        def _s_dot_fn(self, t, s, cmd_rotor_speeds):
            # time-varying inertia: d(J w)/dt = M - w x J w adds -J^-1 J' w to RotorPy's w'
            s_dot = super()._s_dot_fn(t, s, cmd_rotor_speeds)
            s_dot[10:13] -= self.jdot * s[10:13] / np.diag(self.inertia)
            return s_dot

        def set_arm_length(self, params: VehicleParams, arm_length_m: float, arm_rate_mps: float = 0.0) -> None:
            self.jdot = params.inertia_diag_derivative(arm_length_m) * arm_rate_mps
            qp = quad_params(params, arm_length_m, self.aero)
            self.rotor_pos = qp["rotor_pos"]
            self.extract_geometry()
            self.Ixx, self.Iyy, self.Izz = qp["Ixx"], qp["Iyy"], qp["Izz"]
            self.inertia = np.diag([qp["Ixx"], qp["Iyy"], qp["Izz"]])
            self.inv_inertia = np.diag(1.0 / np.diag(self.inertia))
            k = self.k_m / self.k_eta
            self.f_to_TM = np.vstack(
                (
                    np.ones((1, 4)),
                    np.hstack(
                        [
                            np.cross(self.rotor_pos[key], np.array([0, 0, 1])).reshape(-1, 1)[0:2]
                            for key in self.rotor_pos
                        ]
                    ),
                    (k * self.rotor_dir).reshape(1, -1),
                )
            )
            self.TM_to_f = np.linalg.inv(self.f_to_TM)

    return MorphingMultirotor


class RotorPySimulator(Simulator):
    """Same interface as :class:`~morphquad.sim.simulator.Simulator`, RotorPy inside.

    Parameters
    ----------
    params : VehicleParams
    aero : bool
        RotorPy's aerodynamics on (default False).
    options : SimOptions, optional

    Raises
    ------
    ExtraNotInstalledError
        When the ``rotorpy`` extra is not installed.
    """

    def __init__(self, params: VehicleParams, aero: bool = False, options: SimOptions | None = None):
        super().__init__(params, options)
        require("rotorpy")
        cls = _morphing_class()
        self.aero = aero
        ell = params.arm_length_max_m
        self.vehicle = cls(
            quad_params(params, ell, aero),
            control_abstraction="cmd_motor_speeds",
            aero=aero,
            integrator_kwargs={"method": "RK45", "rtol": 1e-7, "atol": 1e-9},
        )
        self._arm_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def aero_wrench(self, log) -> tuple[np.ndarray, np.ndarray]:
        """RotorPy's aerodynamic wrench along a flown :class:`~morphquad.sim.log.SimLog` (what its
        aerodynamics add to the rotors' thrust and drag torque: parasitic drag, rotor drag,
        induced inflow, translational lift and, with ``k_flap``, flapping), in still air.

        Returns ``(force_world_n, moment_body_nm)``, each ``(N, 3)``: the force in the world
        frame, the moment about the centre of mass in the body frame.  Zero when aero is off.
        """
        from scipy.spatial.transform import Rotation

        n = log.num_samples
        force, moment = np.zeros((n, 3)), np.zeros((n, 3))
        if not self.aero:
            return force, moment
        veh = self.vehicle
        q = log.quaternion_wxyz
        rot = Rotation.from_quat(np.column_stack([q[:, 1], q[:, 2], q[:, 3], q[:, 0]])).as_matrix()
        for k in range(n):
            veh.set_arm_length(self.params, float(log.arm_length_m[k]))
            airspeed_b = rot[k].T @ log.velocity_mps[k]
            w, om = log.body_rate_radps[k], log.rotor_speed_radps[k]
            f_on, m_on = veh.compute_body_wrench(w, om, airspeed_b)
            veh.aero = False
            f_off, m_off = veh.compute_body_wrench(w, om, airspeed_b)
            veh.aero = True
            force[k], moment[k] = rot[k] @ (f_on - f_off), m_on - m_off
        return force, moment

    def _arm_step(self, ell: float, rate: float, alpha: float, dt: float) -> tuple[float, float]:
        arm = self.params.arm
        if arm is None:
            return ell, 0.0
        if dt not in self._arm_cache:
            dyn = arm.dynamics
            m = np.zeros((4, 4))
            m[0, 1] = 1.0
            m[1, :] = [dyn.b_per_s2, dyn.a_per_s, dyn.c_m_per_rad_s2, dyn.d_m_per_s2]
            self._arm_cache[dt] = expm(m * dt)
        e = self._arm_cache[dt]
        z = e[:2] @ np.array([ell, rate, alpha, 1.0])
        return float(z[0]), float(z[1])

    def _advance(self, x, rotor_cmd, servo_angle, disturbance, dt):
        veh = self.vehicle
        ell, rate = float(x[IDX_ARM]), float(x[IDX_ARM_RATE])
        veh.set_arm_length(self.params, ell, rate)
        q = x[SL_QUAT]
        state = {
            "x": x[SL_POS].copy(),
            "v": x[SL_VEL].copy(),
            "q": np.array([q[1], q[2], q[3], q[0]]),
            "w": x[SL_RATE].copy(),
            "wind": np.zeros(3),
            "rotor_speeds": x[SL_ROTOR].copy(),
        }
        new = veh.step(state, {"cmd_motor_speeds": np.asarray(rotor_cmd, dtype=float)}, dt)
        out = np.empty_like(x)
        out[SL_POS] = new["x"] + 0.5 * disturbance * dt * dt
        out[SL_VEL] = new["v"] + disturbance * dt
        qn = new["q"]
        out[SL_QUAT] = [qn[3], qn[0], qn[1], qn[2]]
        out[SL_RATE] = new["w"]
        out[SL_ROTOR] = new["rotor_speeds"]
        out[IDX_ARM], out[IDX_ARM_RATE] = self._arm_step(ell, rate, servo_angle, dt)
        return out
