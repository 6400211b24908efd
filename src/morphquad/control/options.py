"""Options of the dual-loop controller and their resolution per controller kind.

:class:`ControllerOptions` is what a caller sets: every field left at ``None`` means "the
controller kind's default".  :meth:`ControllerOptions.resolve` turns it, for one vehicle, into
:class:`ControllerSettings`, where every value is concrete; the per-kind defaults live in one
table (:data:`KIND_DEFAULTS`) and the vehicle-dependent bounds in :func:`capability_tilt_rad` and
:meth:`ControllerOptions.resolve`.  The controller reads only the settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from morphquad.errors import OptionsError
from morphquad.model.params import VehicleParams

KINDS = ("paper", "improved")

PAPER_TILT_MAX_RAD = math.pi / 5
"""The paper's roll/pitch bound (its small-angle outer model)."""

PAPER_OUTER_RATE_WEIGHTS = (30.0, 30.0, 1.0)
"""The paper's outer-loop increment weights K (not given in the paper): the lightest weights that
pass all three Fig. 2 gates; lighter ones make the small-angle loop diverge, heavier ones miss the
gate by lagging."""

KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "paper": {
        "outer_position_weight": 1.0,
        "outer_rate_weights": PAPER_OUTER_RATE_WEIGHTS,
        "inner_rate_weights": (1.0, 1.0, 1.0),
        "inner_motor_lag": False,
        "median_window": 3,
        "preview": False,
        "disturbance_rejection": False,
        "drag_feed_forward": False,
        "allocation_priority": "thrust",
        "time_scaling": False,
    },
    "improved": {
        "outer_position_weight": 2.0,
        "outer_rate_weights": (0.3, 0.3, 0.3),
        "inner_rate_weights": (1e-2, 1e-2, 1e-2),
        "inner_motor_lag": True,
        "median_window": 1,
        "preview": True,
        "disturbance_rejection": True,
        "drag_feed_forward": True,
        "allocation_priority": "torque",
        "time_scaling": True,
    },
}
"""The defaults that depend on the controller kind (the fields a caller leaves at ``None``);
the tilt and thrust bounds are resolved with the vehicle (:meth:`ControllerOptions.resolve`)."""

CAPABILITY_VERTICAL_FRACTION = 1.0 / 3.0
"""The ``improved`` tilt bound: the tilt at which the rotors' usable maximum thrust still carries
this fraction of the weight vertically (:func:`capability_tilt_rad`)."""


def capability_tilt_rad(vehicle: VehicleParams, torque_reserve: float, vertical_fraction: float | None = None) -> float:
    """The tilt bound the vehicle's thrust range gives: the tilt at which the usable maximum
    thrust ``T_max = 4 (f_max - r)`` (``r`` the torque reserve of the rotor-thrust range) still
    carries ``vertical_fraction`` of the weight, ``arccos(fraction m g / T_max)`` (rad; at most
    80 deg).  Fraction 1 (default :data:`CAPABILITY_VERTICAL_FRACTION`): the largest tilt at
    which full thrust still holds altitude."""
    frac = CAPABILITY_VERTICAL_FRACTION if vertical_fraction is None else vertical_fraction
    reserve = torque_reserve * (vehicle.rotor_thrust_max_n - vehicle.rotor_thrust_min_n)
    usable = 4.0 * (vehicle.rotor_thrust_max_n - reserve)
    ratio = frac * vehicle.weight_n / usable
    return min(math.acos(min(max(ratio, 0.0), 1.0)), math.radians(80.0))


@dataclass(frozen=True, kw_only=True)
class ControllerOptions:
    """Options of :class:`~morphquad.control.dual_loop.DualLoopController` (defaults documented;
    unknown keywords raise; ``None`` is the controller kind's default, :data:`KIND_DEFAULTS`).

    Parameters
    ----------
    kind : str
        ``"paper"``: small-angle outer model, constant reference r(k) over the horizon (eq. 6's
        R_s), median filter on the outer outputs, yaw-0 Euler angles.  ``"improved"``:
        acceleration outer model with exact thrust-vector inversion, the planned reference over
        the horizon (preview) for all loops, and the plan's full attitude (its heading included)
        tracked in local coordinates around the desired attitude
        (:mod:`morphquad.control.attitude`).
    outer_rate_hz, inner_rate_hz : float
        Loop rates (defaults 50 and 250 Hz; SPEC-NOTES: 50-100 and 200-500 Hz).
    outer_ny, outer_nu : int
        Outer horizons (paper: 20 and 3).
    outer_position_weight : float or None
        Position output weight of the outer MPC (paper: the identity; improved: 2, which takes out
        an initial offset twice as fast and still flies a plant 10 % lighter than its model).
    outer_velocity_weight : float
        Velocity output weight (improved only; default 0.05).
    outer_rate_weights : tuple of 3 or None
        Outer increment weights K (paper: :data:`PAPER_OUTER_RATE_WEIGHTS`; improved 0.3).
    inner_ny, inner_nu, arm_ny, arm_nu : int
        Inner and arm horizons (defaults 25/3 and 10/2).
    tilt_max_rad : float or None
        Tilt bound (paper: |phi|, |theta| <= pi/5; improved: the vehicle's capability,
        :func:`capability_tilt_rad`, a bound on the angle between the thrust axis and vertical).
    thrust_max_factor : float or None
        Total thrust <= factor * m g (paper: 2; improved: what the rotors give, less the torque
        reserve).
    change_fraction : float
        Per-step change <= this fraction of each bound (paper: 0.6).
    inner_attitude_weight : float
        Attitude output weight of the inner MPC (default 1).
    inner_yaw_weight : float
        Improved controller: the heading error's weight relative to the tilt error's (default
        0.3: the heading is brought back with the torque the tilt leaves).
    inner_rate_weights : tuple of 3 or None
        Torque-increment weights (paper 1.0, improved 0.01).
    inner_motor_lag : bool or None
        Model the motor lag in the inner loop, with the torque state from the measured rotor
        speeds (paper: no; improved: yes).
    arm_weight, arm_rate_weight : float
        Arm-length MPC weights (defaults 1 and 1e-4).
    median_window : int or None
        Median filter length on the outer outputs (paper 3, improved 1 = off).
    preview : bool or None
        Planned reference over the horizon (paper: no; improved: yes).
    torque_reserve : float
        Fraction of the per-rotor thrust range kept for the attitude loop: the total-thrust command
        is clipped to ``4 (f_min + r) .. 4 (f_max - r)``, ``r = torque_reserve (f_max - f_min)``
        (default 0.01, below the rotor margin of a trackable plan), so that the torque bounds
        never collapse to zero at the rotor floor or ceiling; it also takes descent authority away
        where there is least of it.
    disturbance_rejection : bool or None
        Feed the estimator's acceleration and torque disturbances into the outer and inner loops
        (paper: no; improved: yes).
    drag_feed_forward : bool or None
        With disturbance rejection: reject the aerodynamic part of the estimator's disturbance
        too (its drag and lift model at the current velocity; paper: no; improved: yes); False
        leaves only the rest.
    allocation_priority : str or None
        ``"thrust"`` or ``"torque"`` (paper: thrust; improved: torque; see
        :func:`~morphquad.model.allocation.allocate`).
    collective_shift_up, collective_shift_down : float
        With the torque-priority allocation, the inner loop's roll/pitch torque bound assumes the
        collective may move up from the rotors' floor, and down from their ceiling, by these
        fractions of the rotor-thrust range to carry the torque (defaults 0.02 and 0.5: at the
        ceiling the attitude keeps its authority and the thrust gives way; at the floor, where more
        thrust is what the vehicle cannot take back, a little: measured on Fig. 2 (a), a plant 10 %
        lighter overshot to 76 deg with none (28 cm RMSE) and flew 1.4 cm with 0.02, while the
        1 m/s^2 updraft climbed past the gate with 0.05 and flew 1.7 cm with 0.02).
    collective_shift_per_rad : float
        Improved controller: the shift up from the floor grows by this fraction of the range per
        radian of thrust-axis error (default 0.5): a vehicle losing its attitude at the floor gets
        the torque back from the collective, the thrust gives way.
    gate_weight : float
        Improved controller: the outer MPC weighs its predicted position error at each gate's
        pass time by up to this factor (a Gaussian in time of width ``gate_window_s``), so the
        feedback spends its authority where the clearance is decided (default 10; 1 disables).
    gate_window_s : float
        Width of that emphasis (default 0.15 s).
    time_scaling : bool or None
        Fly the plan slower where the vehicle cannot fly it at the planned pace
        (:mod:`morphquad.control.progress`; paper: no; improved: yes).
    time_scale_min : float
        Slowest rate of the reference's clock (default 0.5).
    lag_tolerance_m, lag_gain_per_m : float
        The clock slows by ``lag_gain_per_m`` per metre the vehicle is behind the reference along
        the path beyond ``lag_tolerance_m`` (defaults 0.03 m and 5 /m).
    time_scale_rate_per_s, time_scale_accel_mps2 : float
        The clock's rate changes by at most this per second, and by at most
        ``time_scale_accel_mps2 / |v|`` (defaults 1 /s and 2 m/s^2).
    time_scale_reserve : float
        The envelope test keeps this fraction of the rotor-thrust range below the ceiling for the
        feedback (default 0.05).
    """

    kind: str = "improved"
    outer_rate_hz: float = 50.0
    inner_rate_hz: float = 250.0
    outer_ny: int = 20
    outer_nu: int = 3
    inner_ny: int = 25
    inner_nu: int = 3
    arm_ny: int = 10
    arm_nu: int = 2
    tilt_max_rad: float | None = None
    thrust_max_factor: float | None = None
    change_fraction: float = 0.6
    outer_position_weight: float | None = None
    outer_velocity_weight: float = 0.05
    outer_rate_weights: tuple[float, float, float] | None = None
    inner_attitude_weight: float = 1.0
    inner_yaw_weight: float = 0.3
    inner_rate_weights: tuple[float, float, float] | None = None
    inner_motor_lag: bool | None = None
    arm_weight: float = 1.0
    arm_rate_weight: float = 1e-4
    median_window: int | None = None
    preview: bool | None = None
    torque_reserve: float = 0.01
    disturbance_rejection: bool | None = None
    drag_feed_forward: bool | None = None
    allocation_priority: str | None = None
    collective_shift_up: float = 0.02
    collective_shift_down: float = 0.5
    collective_shift_per_rad: float = 0.5
    gate_weight: float = 10.0
    gate_window_s: float = 0.15
    time_scaling: bool | None = None
    time_scale_min: float = 0.5
    lag_tolerance_m: float = 0.03
    lag_gain_per_m: float = 5.0
    time_scale_rate_per_s: float = 1.0
    time_scale_accel_mps2: float = 2.0
    time_scale_reserve: float = 0.05

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise OptionsError(f"controller kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not (self.inner_rate_hz >= self.outer_rate_hz > 0):
            raise OptionsError(
                f"need inner_rate_hz >= outer_rate_hz > 0, got {self.inner_rate_hz}, {self.outer_rate_hz}"
            )
        if self.allocation_priority not in (None, "thrust", "torque"):
            raise OptionsError(f"allocation_priority must be 'thrust' or 'torque', got {self.allocation_priority!r}")
        if not 0 <= self.torque_reserve < 0.5:
            raise OptionsError(f"torque_reserve must be in [0, 0.5), got {self.torque_reserve}")
        if not (self.gate_weight >= 1 and self.gate_window_s > 0):
            raise OptionsError(
                f"need gate_weight >= 1 and gate_window_s > 0, got {self.gate_weight}, {self.gate_window_s}"
            )
        if self.tilt_max_rad is not None and not (0 < self.tilt_max_rad < math.pi / 2):
            raise OptionsError(f"tilt_max_rad must be in (0, pi/2), got {self.tilt_max_rad}")
        if self.thrust_max_factor is not None and not self.thrust_max_factor > 1:
            raise OptionsError(f"thrust_max_factor must be > 1, got {self.thrust_max_factor}")
        if not (
            0 <= self.collective_shift_up <= 0.5
            and 0 <= self.collective_shift_down <= 0.5
            and self.collective_shift_per_rad >= 0
        ):
            raise OptionsError(
                f"collective shifts must be in [0, 0.5], got {self.collective_shift_up}, {self.collective_shift_down}"
            )
        if not 0.1 <= self.time_scale_min <= 1:
            raise OptionsError(f"time_scale_min must be in [0.1, 1], got {self.time_scale_min}")
        if not (
            self.lag_tolerance_m >= 0
            and self.lag_gain_per_m >= 0
            and self.time_scale_rate_per_s > 0
            and self.time_scale_accel_mps2 > 0
            and 0 <= self.time_scale_reserve < 0.5
        ):
            raise OptionsError(
                "time scaling: need lag_tolerance_m, lag_gain_per_m >= 0, rates > 0, reserve in [0, 0.5)"
            )
        if not self.inner_yaw_weight > 0:
            raise OptionsError(f"inner_yaw_weight must be > 0, got {self.inner_yaw_weight}")

    def resolve(self, vehicle: VehicleParams) -> ControllerSettings:
        """The concrete settings for ``vehicle``: ``None`` fields from :data:`KIND_DEFAULTS`, the
        tilt and thrust bounds from the kind and the vehicle."""
        base = KIND_DEFAULTS[self.kind]
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, default in base.items():
            if values[name] is None:
                values[name] = default
        improved = self.kind == "improved"
        span = vehicle.rotor_thrust_max_n - vehicle.rotor_thrust_min_n
        reserve = self.torque_reserve * span
        rotor_lo = 4.0 * (vehicle.rotor_thrust_min_n + reserve)
        rotor_hi = 4.0 * (vehicle.rotor_thrust_max_n - reserve)
        tilt = self.tilt_max_rad
        if tilt is None:
            tilt = capability_tilt_rad(vehicle, self.torque_reserve) if improved else PAPER_TILT_MAX_RAD
        factor = self.thrust_max_factor
        if factor is None:
            factor = rotor_hi / vehicle.weight_n if improved else 2.0
        values.pop("tilt_max_rad")
        values.pop("thrust_max_factor")
        return ControllerSettings(
            **values,
            tilt_max_rad=float(tilt),
            thrust_max_n=float(min(factor * vehicle.weight_n, rotor_hi)),
            thrust_command_max_n=float(rotor_hi),
            thrust_command_min_n=float(rotor_lo),
        )

    def tilt_bound_rad(self, vehicle: VehicleParams) -> float:
        """The tilt bound for ``vehicle`` (:meth:`resolve`)."""
        return self.resolve(vehicle).tilt_max_rad

    def thrust_bound_n(self, vehicle: VehicleParams) -> float:
        """The total-thrust bound for ``vehicle``, N (:meth:`resolve`)."""
        return self.resolve(vehicle).thrust_max_n


@dataclass(frozen=True, kw_only=True)
class ControllerSettings:
    """:class:`ControllerOptions` resolved for one vehicle: every value concrete (same field
    names and meanings), plus the bounds in newtons.

    Attributes
    ----------
    tilt_max_rad : float
    thrust_max_n : float            total-thrust bound of the outer loop, N
    thrust_command_min_n, thrust_command_max_n : float
        The collective the inner loop may command: the rotor range less the torque reserve, N.
    """

    kind: str
    outer_rate_hz: float
    inner_rate_hz: float
    outer_ny: int
    outer_nu: int
    inner_ny: int
    inner_nu: int
    arm_ny: int
    arm_nu: int
    change_fraction: float
    outer_position_weight: float
    outer_velocity_weight: float
    outer_rate_weights: tuple[float, float, float]
    inner_attitude_weight: float
    inner_yaw_weight: float
    inner_rate_weights: tuple[float, float, float]
    inner_motor_lag: bool
    arm_weight: float
    arm_rate_weight: float
    median_window: int
    preview: bool
    torque_reserve: float
    disturbance_rejection: bool
    drag_feed_forward: bool
    allocation_priority: str
    collective_shift_up: float
    collective_shift_down: float
    collective_shift_per_rad: float
    gate_weight: float
    gate_window_s: float
    time_scaling: bool
    time_scale_min: float
    lag_tolerance_m: float
    lag_gain_per_m: float
    time_scale_rate_per_s: float
    time_scale_accel_mps2: float
    time_scale_reserve: float
    tilt_max_rad: float
    thrust_max_n: float
    thrust_command_min_n: float
    thrust_command_max_n: float

    @property
    def improved(self) -> bool:
        """True for the improved controller."""
        return self.kind == "improved"
