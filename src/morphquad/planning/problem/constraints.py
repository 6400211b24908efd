"""Dynamic constraints of the planner, all through the flatness map (paper eqs. 8, 13e, 15).

Each constraint is ``h <= 0`` in physical units, evaluated per sample:

=====================  =========================================  ===========  ====================
name                   h                                          unit         scale (normalises h)
=====================  =========================================  ===========  ====================
rotor_thrust_max       f_j - f_max   (4 per sample)               N            f_max - f_min
rotor_thrust_min       f_min - f_j                                N            f_max - f_min
arm_length_max/min     l - l_max,  l_min - l                      m            l_max - l_min
servo_angle_max/min    alpha - alpha_max, alpha_min - alpha       rad          alpha range
servo_rate             |alpha'| - rate_max                        rad/s        rate_max
speed                  |v| - v_max                                m/s          v_max
tilt                   cos(tilt_max) - cos(tilt)                  1            1
body_rate              |w_k| - w_max,k  (per axis)                rad/s        w_max,k
min_height             z_min - z                                  m            1
total_thrust           T - T_max                                  N            T_max
gate_frame             (p - c).u + (l + m_f) sqrt(1 - (u.z_b)^2)  m            0.05 m
                       - d  (per edge of a planar gate, at its
                       crossing; see planning.gates)
corridor               u.p + (l + m_f) sqrt(1 - (u.z_b)^2)        m            0.05 m
                       + (h/2)|u.z_b| - d + c  (per face of the
                       piece's polytope, every sample; a map)
map_clearance          c - (frame's distance to the raw points)   m            (dense check only)
=====================  =========================================  ===========  ====================

Rotor thrusts come from the arm-length-dependent allocation and ``J(l)``, so a short arm (which
passes a narrower hole) costs torque authority: the planner sees that trade-off.
The penalty is ``sum_c w_c sum_samples quad_weight * P(h / scale)`` (eq. 15), ``P`` the
smoothed L1 or the augmented-Lagrangian term (:mod:`morphquad.planning.problem.trajectory_problem`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.flatness.map import FlatState
from morphquad.flatness.outputs import FlatOutputs
from morphquad.model.params import VehicleParams
from morphquad.planning.kernels import penalty as kn
from morphquad.planning.result import ConstraintCheck
from morphquad.scenarios.schema import Limits

MAP_CLEARANCE_TOLERANCE_M = 1e-4
"""How far inside the map clearance the dense verdict still accepts a sample, m."""
KERNEL_ONLY = ("gate_frame", "corridor")
"""Rows the optimiser penalises but the dense verdict judges by other checks (the gates'
clearance, the map clearance)."""


@dataclass(frozen=True)
class _Spec:
    name: str
    unit: str
    limit: float
    scale: float
    tolerance: float
    sign: float  # +1: quantity <= limit ; -1: quantity >= limit


def _arm_specs(v: VehicleParams, mg: float) -> list[_Spec]:
    """The arm-length range and the servo's angle and rate (``mg`` = 1 - margin) of a morphing vehicle."""
    arm = v.arm
    assert arm is not None  # morphing implies an arm mechanism
    l_rng = v.arm_length_max_m - v.arm_length_min_m
    a_rng = arm.servo_angle_max_rad - arm.servo_angle_min_rad
    rate = arm.servo_rate_max_radps
    return [
        _Spec("arm_length_max", "m", v.arm_length_max_m, l_rng, 5e-4, 1.0),
        _Spec("arm_length_min", "m", v.arm_length_min_m, l_rng, 5e-4, -1.0),
        _Spec("servo_angle_max", "rad", arm.servo_angle_max_rad, a_rng, 0.005 * a_rng, 1.0),
        _Spec("servo_angle_min", "rad", arm.servo_angle_min_rad, a_rng, 0.005 * a_rng, -1.0),
        _Spec("servo_rate", "rad/s", mg * rate, rate, 0.005 * rate, 1.0),
    ]


def _limit_specs(limits: Limits, rates: np.ndarray | None, mg: float) -> list[_Spec]:
    """The scenario's extra limits (speed, tilt, the body rates ``rates`` (3,) rad/s, height,
    total thrust), ``mg`` = 1 - margin."""
    specs = []
    if limits.max_speed_mps is not None:
        v = limits.max_speed_mps
        specs.append(_Spec("speed", "m/s", mg * v, v, 0.005 * v, 1.0))
    if limits.max_tilt_deg is not None:
        specs.append(_Spec("tilt", "deg", mg * limits.max_tilt_deg, 1.0, 0.005 * limits.max_tilt_deg, 1.0))
    if rates is not None:
        for k, ax in enumerate("xyz"):
            w = float(rates[k])
            specs.append(_Spec(f"body_rate_{ax}", "rad/s", mg * w, w, 0.005 * w, 1.0))
    if limits.min_height_m is not None:
        specs.append(_Spec("min_height", "m", limits.min_height_m, 1.0, 1e-3, -1.0))
    if limits.max_total_thrust_n is not None:
        t = limits.max_total_thrust_n
        specs.append(_Spec("total_thrust", "N", mg * t, t, 0.005 * t, 1.0))
    return specs


class ConstraintSet:
    """The constraints in force for a vehicle, extra limits and a mode.

    Parameters
    ----------
    vehicle : VehicleParams
    limits : Limits
    morphing : bool
        False fixes the arm (no arm-length or servo constraints apply).
    margin : float
        Fraction of each constraint's scale kept free during optimisation (the dense check uses
        the true limits).  Not applied to the arm-length and servo-angle ranges, whose end
        values the boundary states may sit on.
    rotor_tolerance : float
        Fraction of ``f_max`` accepted as excess by the verdict (default 0.5 %).
    rotor_floor_margin, rotor_ceiling_margin : float or None
        Fractions of the rotor-thrust range kept free above the minimum and below the maximum
        rotor thrust (None: ``margin``); a trackable plan keeps more at the floor, where a lighter
        plant or an updraft needs it.
    gate_frame : bool
        Add the frame-fit row of planar gates (evaluated only at the crossings, by the kernel; its
        verdict is the planner's gate-clearance check, not :meth:`check`).
    corridor_clearance_m : float or None
        A map plan: add the corridor row (the frame this far inside every face of its piece's
        polytope; its verdict is ``map_clearance``, not the faces).
    map_check : MapCheck or None
        The dense check of the frame's distance to the raw points
        (:class:`~morphquad.planning.problem.corridor.MapCheck`; not a kernel row).
    """

    GATE_FRAME_SCALE_M = 0.05

    def __init__(
        self,
        vehicle: VehicleParams,
        limits: Limits,
        *,
        morphing: bool,
        margin: float = 0.0,
        rotor_tolerance: float = 0.005,
        rotor_floor_margin: float | None = None,
        rotor_ceiling_margin: float | None = None,
        gate_frame: bool = False,
        corridor_clearance_m: float | None = None,
        map_check=None,
    ):
        v = vehicle
        self.vehicle = v
        self.morphing = morphing and v.arm is not None
        f_lo, f_hi = v.rotor_thrust_min_n, v.rotor_thrust_max_n
        f_rng = f_hi - f_lo
        m_lo = (margin if rotor_floor_margin is None else rotor_floor_margin) * f_rng
        m_hi = (margin if rotor_ceiling_margin is None else rotor_ceiling_margin) * f_rng
        mg = 1.0 - margin
        specs = [
            _Spec("rotor_thrust_max", "N", f_hi - m_hi, f_rng, rotor_tolerance * f_hi, 1.0),
            _Spec("rotor_thrust_min", "N", f_lo + m_lo, f_rng, rotor_tolerance * f_hi, -1.0),
        ]
        if self.morphing:
            specs += _arm_specs(v, mg)
        rates = None
        if v.max_body_rate_radps is not None:
            rates = np.asarray(v.max_body_rate_radps, dtype=float)
        if limits.max_body_rate_radps is not None:
            lim = np.full(3, limits.max_body_rate_radps)
            rates = lim if rates is None else np.minimum(rates, lim)
        self._rates = rates
        specs += _limit_specs(limits, rates, mg)
        if gate_frame:
            specs.append(_Spec("gate_frame", "m", 0.0, self.GATE_FRAME_SCALE_M, 1e-6, 1.0))
        if corridor_clearance_m is not None:
            specs.append(_Spec("corridor", "m", -float(corridor_clearance_m), self.GATE_FRAME_SCALE_M, 1e-6, 1.0))
        self.map_check = map_check
        if map_check is not None:
            specs.append(_Spec("map_clearance", "m", float(map_check.margin_m), 1.0, MAP_CLEARANCE_TOLERANCE_M, -1.0))
        self.specs = tuple(specs)
        self.names = tuple(s.name for s in specs)

    # ------------------------------------------------------------------ quantities
    def _quantity(self, spec: _Spec, flat: FlatOutputs, st: FlatState) -> np.ndarray:
        """The constrained quantity (N, k) in physical units."""
        n = spec.name
        if n.startswith("rotor_thrust"):
            return st.rotor_thrust_n
        if n.startswith("arm_length"):
            return flat.arm_length_m[:, None]
        if n.startswith("servo_angle"):
            assert st.servo_angle_rad is not None  # only in force for a morphing vehicle
            return st.servo_angle_rad[:, None]
        if n == "servo_rate":
            assert st.servo_rate_radps is not None
            return np.abs(st.servo_rate_radps)[:, None]
        if n == "speed":
            return np.linalg.norm(flat.velocity_mps, axis=1)[:, None]
        if n == "tilt":
            return np.degrees(st.tilt_rad)[:, None]
        if n.startswith("body_rate"):
            return np.abs(st.body_rate_radps[:, "xyz".index(n[-1])])[:, None]
        if n == "min_height":
            return flat.position_m[:, 2:3]
        if n == "total_thrust":
            return st.thrust_n[:, None]
        if n == "map_clearance":
            from morphquad.model.rotation import quat_to_rotmat

            z = quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]
            return self.map_check.distances_m(flat.time_s, flat.position_m, z, flat.arm_length_m)[:, None]
        raise KeyError(n)  # pragma: no cover

    def check(self, flat: FlatOutputs, st: FlatState) -> tuple[ConstraintCheck, ...]:
        """Worst excess of every constraint over the given samples."""
        out = []
        for spec in self.specs:
            if spec.name in KERNEL_ONLY:
                continue
            qv = self._quantity(spec, flat, st)
            h = spec.sign * (qv - spec.limit)
            idx = np.unravel_index(np.argmax(h), h.shape)
            ex = float(h[idx])
            out.append(
                ConstraintCheck(spec.name, spec.unit, spec.limit, float(qv[idx]), ex, ex / spec.scale, spec.tolerance)
            )
        return tuple(out)

    def excess(self, flat: FlatOutputs, st: FlatState) -> tuple[np.ndarray, np.ndarray]:
        """Every constraint's excess ``h`` (N, C) at each sample (physical units, positive:
        violated; the worst rotor) and their tolerances (C,), the frame fit aside as in :meth:`check`."""
        specs = [spec for spec in self.specs if spec.name not in KERNEL_ONLY]
        h = np.empty((flat.position_m.shape[0], len(specs)))
        for c, spec in enumerate(specs):
            h[:, c] = np.max(spec.sign * (self._quantity(spec, flat, st) - spec.limit), axis=1)
        return h, np.array([spec.tolerance for spec in specs])

    # ------------------------------------------------------------------ penalty
    def kernel_table(self, weights: dict[str, float], tighten: dict[str, float] | None = None) -> np.ndarray:
        """Rows ``(kind, limit, scale, sign, weight)`` for :func:`~morphquad.planning.kernels.penalty.penalty_kernel`.

        ``tighten`` moves named limits inward by that amount (physical units, e.g. rad/s).
        """
        rows = []
        tighten = tighten or {}
        for spec in self.specs:
            nm = spec.name
            lim = spec.limit - spec.sign * tighten.get(nm, 0.0)
            if nm.startswith("rotor_thrust"):
                kind = kn.K_ROTOR
            elif nm.startswith("arm_length"):
                kind = kn.K_ARM
            elif nm.startswith("servo_angle"):
                kind = kn.K_SERVO
            elif nm == "servo_rate":
                kind = kn.K_SERVO_RATE
            elif nm == "speed":
                kind = kn.K_SPEED
            elif nm == "tilt":
                kind, lim = kn.K_TILT, float(np.cos(np.radians(lim)))
            elif nm.startswith("body_rate"):
                kind = kn.K_RATE_X + "xyz".index(nm[-1])
            elif nm == "min_height":
                kind = kn.K_HEIGHT
            elif nm == "gate_frame":
                kind = kn.K_GATE
            elif nm == "corridor":
                kind = kn.K_CORRIDOR
            elif nm == "map_clearance":
                kind = kn.K_NONE
            else:
                kind = kn.K_THRUST
            rows.append((kind, lim, spec.scale, spec.sign, weights[nm]))
        return np.array(rows, dtype=float).reshape(-1, 5)
