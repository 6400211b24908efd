"""The full-dynamics minimum-time problem as a stage-structured NLP (CasADi SX).

Variables in stage order ``[x_0, u_0, x_1, u_1, ..., x_K]`` (layout in :mod:`.full_model`);
constraint rows in stage order too: the gap-closing RK4 step ``x_{k+1} - F(x_k, u_k) = 0``, then
stage ``k``'s own constraints.  Simple limits (rotor thrusts, body rates, minimum height, arm
and servo ranges, the boundary states, ``dh = 0`` inside a segment) are variable bounds; the
rest are rows: tilt, speed and total thrust at every node, and the
waypoint ball ``|p - o_j| <= delta_j - l`` at the end of segment ``j``.  This is the form
``fatrop`` detects (``equality`` flags which rows are equalities) and IPOPT solves as is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError
from morphquad.model.params import VehicleParams
from morphquad.planning.reference.full_model import (
    BODY_RATE,
    POSITION,
    QUATERNION,
    QUATERNION_TILT,
    ROTOR_THRUST,
    VELOCITY,
    StageLayout,
    rk4_step,
)
from morphquad.scenarios.schema import Limits, Scenario

MIN_SEGMENT_TIME_S = 0.02


@dataclass(frozen=True, kw_only=True)
class ProblemSpec:
    """What the NLP describes (built by :func:`~.full_bound.full_dynamics_optimum`).

    Attributes
    ----------
    scenario, vehicle, limits
    intervals_per_segment : int
    morphing : bool                 arm states and servo rate (else the arm is fixed)
    fixed_arm_m : float             the arm of a rigid solve, m
    end_at_rest : bool              end at rest and level (else: position within
                                    ``end_tolerance_m``, any velocity and attitude)
    end_tolerance_m : float
    """

    scenario: Scenario
    vehicle: VehicleParams
    limits: Limits
    intervals_per_segment: int
    morphing: bool
    fixed_arm_m: float
    end_at_rest: bool = True
    end_tolerance_m: float = 0.0

    @property
    def n_segments(self) -> int:
        """Segments: one per waypoint, plus the last to the end."""
        return len(self.scenario.waypoints) + 1

    @property
    def n_intervals(self) -> int:
        """RK4 intervals in all."""
        return self.n_segments * self.intervals_per_segment


def pack_stages(states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """``states (K + 1, nx)`` and ``controls (K, nu)`` -> the NLP's variable vector (stage order)."""
    return np.concatenate([np.hstack([states[:-1], controls]).ravel(), states[-1]])


@dataclass(frozen=True)
class StagedNlp:
    """The NLP and its bounds; :meth:`pack` / :meth:`unpack` map stage arrays to its vector.

    Attributes
    ----------
    problem : dict                   CasADi's ``{"x", "f", "g"}`` (MX)
    lbx, ubx, lbg, ubg : ndarray
    equality : list of bool          per row of ``g``
    layout : StageLayout
    n_intervals : int
    notes : tuple of str             the assumptions in force
    """

    problem: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    equality: list
    layout: StageLayout
    n_intervals: int
    notes: tuple[str, ...]

    def pack(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """``states (K + 1, nx)`` and ``controls (K, nu)`` -> the NLP's variable vector."""
        return pack_stages(states, controls)

    def unpack(self, w) -> tuple[np.ndarray, np.ndarray]:
        """The NLP's variable vector -> ``(states (K + 1, nx), controls (K, nu))``."""
        lay, k = self.layout, self.n_intervals
        w = np.asarray(w, dtype=float).ravel()
        body = w[: k * (lay.nx + lay.nu)].reshape(k, lay.nx + lay.nu)
        return np.vstack([body[:, : lay.nx], w[-lay.nx :]]), body[:, lay.nx :].copy()


def body_rate_limits(vehicle: VehicleParams, limits: Limits) -> np.ndarray:
    """Per-axis body-rate bound (rad/s, inf where none): the vehicle's and the scenario's."""
    rates = np.full(3, np.inf)
    if vehicle.max_body_rate_radps is not None:
        rates = np.minimum(rates, np.asarray(vehicle.max_body_rate_radps, float))
    if limits.max_body_rate_radps is not None:
        rates = np.minimum(rates, limits.max_body_rate_radps)
    return rates


def _variable_bounds(spec: ProblemSpec, lay: StageLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stage-wise bounds ``(x_lo, x_hi)`` of shape (K + 1, nx) and ``(u_lo, u_hi)`` (K, nu)."""
    v, lim, kk = spec.vehicle, spec.limits, spec.n_intervals
    x_lo, x_hi = np.full((kk + 1, lay.nx), -np.inf), np.full((kk + 1, lay.nx), np.inf)
    u_lo, u_hi = np.full((kk, lay.nu), -np.inf), np.full((kk, lay.nu), np.inf)
    u_lo[:, ROTOR_THRUST], u_hi[:, ROTOR_THRUST] = v.rotor_thrust_min_n, v.rotor_thrust_max_n
    rates = body_rate_limits(v, lim)
    x_lo[:, BODY_RATE], x_hi[:, BODY_RATE] = -rates, rates
    if lim.min_height_m is not None:
        x_lo[:, 2] = lim.min_height_m
    x_lo[:, lay.segment_time] = MIN_SEGMENT_TIME_S
    # the segment duration may change only where a segment starts
    new_segment = (np.arange(kk) + 1) % spec.intervals_per_segment == 0
    u_lo[~new_segment, lay.segment_step] = u_hi[~new_segment, lay.segment_step] = 0.0
    if lay.morphing:
        arm = v.arm
        assert arm is not None and lay.arm_length is not None and lay.servo_angle is not None
        x_lo[:, lay.arm_length], x_hi[:, lay.arm_length] = v.arm_length_min_m, v.arm_length_max_m
        x_lo[:, lay.servo_angle], x_hi[:, lay.servo_angle] = arm.servo_angle_min_rad, arm.servo_angle_max_rad
        u_lo[:, lay.servo_rate], u_hi[:, lay.servo_rate] = -arm.servo_rate_max_radps, arm.servo_rate_max_radps
    _boundary_bounds(spec, lay, x_lo, x_hi)
    return x_lo, x_hi, u_lo, u_hi


def _fix(lo: np.ndarray, hi: np.ndarray, row: int, index, value) -> None:
    lo[row, index] = value
    hi[row, index] = value


def _boundary_bounds(spec: ProblemSpec, lay: StageLayout, x_lo: np.ndarray, x_hi: np.ndarray) -> None:
    """Start at rest, level, yaw 0 (and the start arm); the end at rest and level (any yaw)."""
    s, e, v = spec.scenario.start, spec.scenario.end, spec.vehicle
    _fix(x_lo, x_hi, 0, POSITION, s.position_m)
    _fix(x_lo, x_hi, 0, VELOCITY, s.velocity_mps)
    _fix(x_lo, x_hi, 0, QUATERNION, (1.0, 0.0, 0.0, 0.0))
    _fix(x_lo, x_hi, 0, BODY_RATE, 0.0)
    if spec.end_at_rest:
        _fix(x_lo, x_hi, -1, POSITION, e.position_m)
        _fix(x_lo, x_hi, -1, VELOCITY, e.velocity_mps)
        _fix(x_lo, x_hi, -1, QUATERNION_TILT, 0.0)
        _fix(x_lo, x_hi, -1, BODY_RATE, 0.0)
    if lay.morphing:
        arm = v.arm
        assert arm is not None and lay.arm_length is not None
        l0 = s.arm_length_m if s.arm_length_m is not None else v.arm_length_max_m
        a0 = float(
            np.clip(arm.dynamics.servo_angle_for(l0, 0.0, 0.0), arm.servo_angle_min_rad, arm.servo_angle_max_rad)
        )
        _fix(x_lo, x_hi, 0, [lay.arm_length, lay.arm_rate, lay.servo_angle], (l0, 0.0, a0))
        _fix(x_lo, x_hi, -1, lay.arm_rate, 0.0)
        if e.arm_length_m is not None:
            _fix(x_lo, x_hi, -1, lay.arm_length, e.arm_length_m)


def _node_rows(ca, spec: ProblemSpec, x) -> tuple[list, list, list]:
    """Path limits at one node (tilt, speed): expressions and bounds."""
    lim = spec.limits
    expr, lo, hi = [], [], []
    if lim.max_tilt_deg is not None:  # 1 - 2 (qx^2 + qy^2) / |q|^2 = cos(tilt)
        q = x[QUATERNION]
        expr.append(1 - 2 * ca.sumsqr(q[1:3]) / ca.sumsqr(q))
        lo.append(np.cos(np.radians(lim.max_tilt_deg)))
        hi.append(np.inf)
    if lim.max_speed_mps is not None:
        expr.append(ca.sumsqr(x[VELOCITY]))
        lo.append(-np.inf)
        hi.append(lim.max_speed_mps**2)
    return expr, lo, hi


def _stage_function(ca, spec: ProblemSpec, lay: StageLayout):
    """``S(x_k, u_k, x_{k+1}) = [x_{k+1} - F(x_k, u_k); node limits; total thrust]`` and its bounds."""
    step = rk4_step(ca, spec.vehicle, lay, spec.fixed_arm_m, spec.intervals_per_segment)
    x, u, nxt = ca.SX.sym("x", lay.nx), ca.SX.sym("u", lay.nu), ca.SX.sym("x_next", lay.nx)
    expr, lo, hi = _node_rows(ca, spec, x)
    if spec.limits.max_total_thrust_n is not None:
        expr.append(ca.sum1(u[ROTOR_THRUST]))
        lo.append(-np.inf)
        hi.append(spec.limits.max_total_thrust_n)
    fn = ca.Function("stage", [x, u, nxt], [ca.vertcat(nxt - step(x, u), *expr)])
    return fn, np.r_[np.zeros(lay.nx), lo], np.r_[np.zeros(lay.nx), hi]


def _waypoint_function(ca, spec: ProblemSpec, lay: StageLayout):
    """``B(x, o, delta)``: the ball ``|p - o|^2 - (delta - l)^2 <= 0`` (and ``delta - l >= 0`` morphing)."""
    x, centre, hole = ca.SX.sym("x", lay.nx), ca.SX.sym("o", 3), ca.SX.sym("delta")
    reach = x[lay.arm_length] if lay.morphing else spec.fixed_arm_m
    rows = [ca.sumsqr(x[POSITION] - centre) - (hole - reach) ** 2]
    lo, hi = [-np.inf], [0.0]
    if lay.morphing:
        rows.append(hole - reach)
        lo.append(0.0)
        hi.append(np.inf)
    return ca.Function("waypoint", [x, centre, hole], [ca.vertcat(*rows)]), np.array(lo), np.array(hi)


def build_nlp(ca, spec: ProblemSpec) -> StagedNlp:
    """Assemble the stage-structured NLP of ``spec`` (module docstring).

    One SX stage function (the RK4 step and the path limits) is mapped over all intervals, so
    CasADi differentiates one stage and maps its derivatives; the NLP graph is MX.

    Raises
    ------
    OptionsError
        A rigid solve whose fixed arm does not fit a waypoint's hole.
    """
    for j, w in enumerate(spec.scenario.waypoints):
        if not spec.morphing and w.radius_m - spec.fixed_arm_m < 0:
            raise OptionsError(
                f"waypoint {j}: the fixed arm {spec.fixed_arm_m:g} m does not fit its {w.radius_m:g} m hole"
            )
    lay = StageLayout.for_vehicle(spec.morphing)
    kk, k_int = spec.n_intervals, spec.intervals_per_segment
    w = ca.MX.sym("w", kk * (lay.nx + lay.nu) + lay.nx)
    body = ca.reshape(w[: kk * (lay.nx + lay.nu)], lay.nx + lay.nu, kk)
    xs = ca.horzcat(body[: lay.nx, :], w[kk * (lay.nx + lay.nu) :])
    stage, s_lo, s_hi = _stage_function(ca, spec, lay)
    staged = stage.map(kk)(xs[:, :-1], body[lay.nx :, :], xs[:, 1:])
    ball, b_lo, b_hi = _waypoint_function(ca, spec, lay)
    rows, lower, upper = [], [], []
    for k in range(kk):  # stage order: the step, the stage's limits, then its waypoint if any
        rows.append(staged[:, k])
        lower.append(s_lo)
        upper.append(s_hi)
        j, rem = divmod(k, k_int)
        if rem == 0 and j > 0:
            wp = spec.scenario.waypoints[j - 1]
            rows.append(ball(xs[:, k], wp.center_m, wp.radius_m))
            lower.append(b_lo)
            upper.append(b_hi)
    end_expr, end_lo, end_hi = _node_rows(ca, spec, xs[:, kk])
    if not spec.end_at_rest:
        end_expr.append(ca.sumsqr(xs[POSITION, kk] - spec.scenario.end.position_m))
        end_lo.append(-np.inf)
        end_hi.append(spec.end_tolerance_m**2)
    rows += end_expr
    lower.append(np.asarray(end_lo, float))
    upper.append(np.asarray(end_hi, float))
    lbg, ubg = np.concatenate(lower), np.concatenate(upper)
    x_lo, x_hi, u_lo, u_hi = _variable_bounds(spec, lay)
    return StagedNlp(
        problem={"x": w, "f": ca.sum1(xs[lay.segment_time, :-1].T) / k_int, "g": ca.vertcat(*rows)},
        lbx=pack_stages(x_lo, u_lo),
        ubx=pack_stages(x_hi, u_hi),
        lbg=lbg,
        ubg=ubg,
        equality=[bool(e) for e in lbg == ubg],
        layout=lay,
        n_intervals=kk,
        notes=tuple(_notes(spec)),
    )


def _notes(spec: ProblemSpec) -> list[str]:
    v, lim = spec.vehicle, spec.limits
    notes = [
        f"rotor thrust in [{v.rotor_thrust_min_n:.3f}, {v.rotor_thrust_max_n:.3f}] N",
        f"{spec.intervals_per_segment} RK4 intervals per segment",
    ]
    rates = body_rate_limits(v, lim)
    if np.isfinite(rates).any():
        notes.append("body rates <= (" + ", ".join(f"{r:g}" for r in rates) + ") rad/s")
    if lim.max_tilt_deg is not None:
        notes.append(f"tilt <= {lim.max_tilt_deg:g} deg")
    if spec.morphing:
        notes.append("arm length and servo angle as states (eq. 4), servo rate bounded")
    if not spec.end_at_rest:
        notes.append(f"free end: within {spec.end_tolerance_m:g} m of the end position, any velocity")
    return notes
