"""Options of the planner and its optimiser (keyword-only, documented defaults, unknown keys refused;
a light module: importing it loads no numba kernel)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from morphquad.errors import OptionsError

MAX_PIECES_PER_SEGMENT = 16
"""Cap on the polynomial pieces of one segment (``--refine-pieces``): beyond it the plans do not
improve measurably on the built-in scenarios while the cost grows linearly."""

MAX_SAMPLES_PER_PIECE = 128
"""Cap on the quadrature samples per piece."""


@dataclass(frozen=True, kw_only=True)
class LbfgsOptions:
    """Options of :func:`minimize_lbfgs`.

    Parameters
    ----------
    memory : int
        Correction pairs kept (default 32; 16 and 64 converge slower on the built-in scenarios).
    max_iterations : int
        Iteration cap (default 3000).
    gradient_tolerance : float
        Stop when ``|g|_inf <= gradient_tolerance * max(1, |x|_inf)`` (default 1e-6).
    relative_decrease : float
        Stop when the cost fell by less than this fraction over ``past`` iterations (default 1e-6).
    past : int
        Window of the relative-decrease test (default 3).
    c1, c2 : float
        Wolfe constants (defaults 1e-4 and 0.9).
    max_line_search : int
        Trial steps per iteration (default 60).
    interpolate : bool
        Backtrack to the minimiser of the quadratic through the cost and slope at the start and
        the cost at the rejected step, kept in [0.1, 0.5] of it (default True); False halves the
        step (Lewis-Overton's plain bisection).
    """

    memory: int = 32
    max_iterations: int = 3000
    gradient_tolerance: float = 1e-6
    relative_decrease: float = 1e-6
    past: int = 3
    c1: float = 1e-4
    c2: float = 0.9
    max_line_search: int = 60
    interpolate: bool = True


PENALTIES = ("alm", "smoothed-l1")
ALLOCATIONS = ("rotation", "uniform")


@dataclass(frozen=True, kw_only=True)
class PlannerOptions:
    """Planner options (every default documented; unknown keywords raise ``TypeError``).

    Parameters
    ----------
    rigid : bool
        Plan with a fixed arm (the TOGT baseline). Default False (morphing).
    plan_yaw : bool or None
        Plan the yaw as a fifth flat output (start yaw 0, the rest free), so that a yaw-rate limit
        can be met by turning the heading.  None (default): when the vehicle limits the body rates
        (the ``cpc`` preset: |w_z| <= 3 rad/s); False keeps yaw at 0 as the paper's controller does.
    arm_length_m : float or None
        Fixed arm of a rigid plan (default: ``arm_length_max_m``).
    minco_order : int
        MINCO control order ``s`` (4: minimum snap, default; 3: minimum jerk).
    pieces_per_segment : int
        Polynomial pieces between consecutive waypoints (default 1).
    two_stage : bool
        Solve a coarse stage first (``coarse_pieces``), then refine (default True: the refined
        plan is the good plan; False gives the one-shot plan, ``plan --fast``, with
        ``pieces_per_segment``).
    coarse_pieces : int or None
        Pieces per segment of the coarse stage of a two-stage plan.  None (default): 2, whose free
        mid-segment points let the coarse plan turn back at a hairpin instead of looping wide
        (measured when chosen; seeded random tracks: 7.1 % mean gap to the point-mass bound
        instead of 14.4 %, random-5 9.75 s instead of 13.12 s; Split-S 17.777 s instead of
        17.798 s, seven-stage 10.613 instead of 10.718 s, narrow-multigate rigid 11.82 instead of
        13.42 s); a track of at most two waypoints is refined from 1 and from 2 and the faster
        plan kept (Fig. 2 (a): 0.987 s from 1, 1.027 s from 2).
    refine_allocation : str
        How the refinement stage splits the segments.  ``"rotation"`` (default): one piece per
        ``refine_rotation_per_piece_rad`` of thrust-axis turn in the coarse plan (the integral of
        the tilt rate ``|(w_x, w_y)|`` over the segment), ``refine_pieces`` to
        ``refine_max_pieces`` pieces, so flips get more pieces than straights.  ``"uniform"``:
        ``refine_pieces`` in every segment.
    refine_rotation_per_piece_rad : float
        Default 0.5 rad (about 29 deg).  Measured on the built-in scenarios (two-stage, from a
        one-piece coarse stage): seven-stage 10.78 s, Split-S 17.80 s; 0.6 gives 10.87 / 17.88 s a
        little faster; ``"uniform"`` with 3 pieces gives 10.97 / 18.07 s.
    refine_max_pieces : int
        Most pieces a segment gets under ``"rotation"`` (default 8).
    refine_pieces : int
        Pieces per segment under ``"uniform"``, the least a segment gets under ``"rotation"``
        (default 3).
    samples_per_piece : int
        Quadrature samples per piece in the cost, eq. (15) (default 16).
    check_samples_per_piece : int
        Samples per piece of the dense feasibility check (default 64, at least 64).  Where it finds a
        limit exceeded between the quadrature samples of a piece that meet it, that piece's
        samples double (up to this count; the other pieces keep theirs), then the limit tightens.
    resolve_rounds : int
        One-shot plans (one stage): after each of the first ``resolve_rounds`` augmented-Lagrangian
        rounds (default 2) the pieces whose samples miss a peak get twice the samples before the
        constraints converge, instead of after: a piece is refined when the dense grid exceeds a
        limit by more than ``resolve_gap_factor`` (default 4) times its tolerance beyond the worst
        of the piece's own samples.  Measured on Split-S (``cpc``, one-shot): 305 -> 198
        iterations, 20.919 -> 20.899 s; 0 turns it off.
    resolve_gap_factor : float
    r_floor_m : float
        Smallest centre radius a waypoint may have (SPEC-NOTES ``r_floor``, default 0.01 m).
    clearance_margin_m : float or None
        Kept between the frame and the hole at every waypoint (None, default: the scenario's
        ``[limits] clearance_margin_m``, else 1 mm).
    constraint_margin : float or None
        Fraction of each constraint's scale kept free while optimising, so that the residual
        violation (and the one between samples) stays inside the true limits.  None (default):
        0.003 with ``penalty="alm"`` (which meets the sampled constraints almost exactly), 0.01
        with ``"smoothed-l1"``.
    rotor_floor_margin, rotor_ceiling_margin : float or None
        Fractions of the rotor-thrust range kept free above the rotors' minimum and below their
        maximum thrust while optimising (None, default: ``constraint_margin``'s value).  A plan
        for the controller keeps more at the floor (:mod:`morphquad.flight.trackable`).
    clip_clearance_margin : bool
        False (default): a hole that cannot keep ``clearance_margin_m`` with the shortest arm is
        refused, naming it.  True: such a hole gets the largest margin it allows (a logged
        warning); used by trackable plans, whose margin is a wish, not a limit.
    point_gates : bool
        False (default): the whole frame must pass every gate (a ball: eq. 9; a planar gate: the
        frame disc at the planned attitude and arm length).  True: TOGT-Planner's point model, the
        centre inside each ball or inside each opening shrunk by its margins, for like-for-like
        comparisons with TOGT (``--point-mass-gates``).
    external_acceleration_mps2 : tuple of 3 floats
        A steady acceleration the environment adds, world frame (a known updraft or wind, or the
        bias a hover calibration measured; default zero): the flatness map plans the thrust for
        ``a + g e3 + c_d v - a_ext`` (:class:`~morphquad.flatness.map.FlatnessOptions`).
    penalty : str
        ``"alm"`` (default): the constraints of the quadrature of eq. (15), sample by sample,
        enforced by a PHR augmented Lagrangian (a smooth quadratic penalty plus multipliers
        updated between L-BFGS solves); it needs about 3x fewer iterations than the exact
        penalty on the built-in scenarios.  ``"smoothed-l1"``: eq. (15) literally, a weighted
        smoothed-L1 penalty with weight continuation (the paper's / GCOPTER's formulation).
    alm_rho : float
        Initial augmented-Lagrangian penalty ``rho`` (default 30, per second of normalised
        violation squared).
    alm_rho_growth : float
        ``rho`` is multiplied by this when a solve did not cut the worst sampled violation
        below ``alm_progress`` times the previous one (defaults 10 and 0.25).
    alm_progress : float
    alm_rho_max : float
        Cap on ``rho`` (default 1e6).
    alm_rounds : int
        Solves (multiplier updates) per stage at most (default 16).
    alm_tolerance : float
        Worst normalised violation at the quadrature samples accepted as converged (default
        1e-3, i.e. 0.1 % of a constraint's scale beyond the margined limit).
    alm_tighten_factor : float
        When the sampled constraints hold at the most samples but the dense check finds a peak
        between them, that constraint's optimising limit moves inward by this factor times the
        excess found (default 1.5) and the solve continues from the multipliers it has.
    alm_lbfgs : LbfgsOptions
        Optimiser options of each augmented-Lagrangian solve (default: relative decrease 1e-4,
        loose: the multiplier updates carry the accuracy).
    refine_relative_decrease : float
        In a refinement stage the inner relative-decrease tolerance tightens by
        ``alm_decrease_factor`` (default 0.1) per round from ``alm_lbfgs``'s down to this
        (default 1e-5): the refined plan is the accurate one.
    alm_decrease_factor : float
    initial_weight : float
        Smoothed-L1 only: penalty weight of the first solve (default 1e3).  While the dense check
        fails, the weight is multiplied by ``weight_growth`` and the quadrature samples are doubled
        (up to ``check_samples_per_piece``; narrow violations hide between samples), for at most
        ``max_weight_rounds`` solves per stage.
    weight_growth : float
        Smoothed-L1 continuation factor (default 10).
    max_weight_rounds : int
        Smoothed-L1 solves per stage at most (default 4).
    smoothing : float
        Smoothed-L1 width in normalised constraint units (default 0.1; wider converges faster).
    energy_weight : float
        Weight of the control effort regulariser (default 0: purely time-optimal).
    corner_cut_fraction : float
        Initial pass points sit this fraction of the allowed radius toward the inside of the
        corner (default 0.6), so the optimiser starts away from the ball centre.
    initial_accel_mps2 : float or None
        Acceleration used for the initial time allocation (default: ``0.5 g sqrt(TW^2 - 1)``).
    lbfgs : LbfgsOptions
        Optimiser options of the smoothed-L1 solves.
    """

    rigid: bool = False
    plan_yaw: bool | None = None
    arm_length_m: float | None = None
    minco_order: int = 4
    pieces_per_segment: int = 1
    two_stage: bool = True
    coarse_pieces: int | None = None
    refine_pieces: int = 3
    refine_allocation: str = "rotation"
    refine_rotation_per_piece_rad: float = 0.5
    refine_max_pieces: int = 8
    samples_per_piece: int = 16
    check_samples_per_piece: int = 64
    resolve_rounds: int = 2
    resolve_gap_factor: float = 4.0
    r_floor_m: float = 0.01
    clearance_margin_m: float | None = None
    constraint_margin: float | None = None
    rotor_floor_margin: float | None = None
    rotor_ceiling_margin: float | None = None
    clip_clearance_margin: bool = False
    point_gates: bool = False
    external_acceleration_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    penalty: str = "alm"
    alm_rho: float = 30.0
    alm_rho_growth: float = 10.0
    alm_progress: float = 0.25
    alm_rho_max: float = 1e6
    alm_rounds: int = 16
    alm_tolerance: float = 1e-3
    alm_tighten_factor: float = 1.5
    alm_lbfgs: LbfgsOptions = field(default_factory=lambda: LbfgsOptions(relative_decrease=1e-4))
    refine_relative_decrease: float = 1e-5
    alm_decrease_factor: float = 0.1
    initial_weight: float = 1e3
    weight_growth: float = 10.0
    max_weight_rounds: int = 4
    smoothing: float = 0.1
    energy_weight: float = 0.0
    corner_cut_fraction: float = 0.6
    initial_accel_mps2: float | None = None
    lbfgs: LbfgsOptions = field(default_factory=LbfgsOptions)

    def __post_init__(self) -> None:
        if self.minco_order not in (3, 4):
            raise OptionsError(f"minco_order must be 3 or 4, got {self.minco_order}")
        for name, lo, hi in (
            ("pieces_per_segment", 1, MAX_PIECES_PER_SEGMENT),
            ("refine_pieces", 1, MAX_PIECES_PER_SEGMENT),
            ("refine_max_pieces", 1, MAX_PIECES_PER_SEGMENT),
            ("samples_per_piece", 2, MAX_SAMPLES_PER_PIECE),
            ("check_samples_per_piece", 64, 4 * MAX_SAMPLES_PER_PIECE),
            ("resolve_rounds", 0, 16),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise OptionsError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
        c = self.coarse_pieces
        if c is not None and (isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= MAX_PIECES_PER_SEGMENT):
            raise OptionsError(f"coarse_pieces must be None or an integer in [1, {MAX_PIECES_PER_SEGMENT}], got {c!r}")
        if self.refine_allocation not in ALLOCATIONS:
            raise OptionsError(f"refine_allocation must be one of {ALLOCATIONS}, got {self.refine_allocation!r}")
        if not self.refine_rotation_per_piece_rad > 0:
            raise OptionsError(f"refine_rotation_per_piece_rad must be > 0, got {self.refine_rotation_per_piece_rad}")
        if not (isinstance(self.resolve_gap_factor, int | float) and math.isfinite(self.resolve_gap_factor)) or not (
            self.resolve_gap_factor >= 1.0
        ):
            raise OptionsError(f"resolve_gap_factor must be a finite number >= 1, got {self.resolve_gap_factor!r}")
        for name in ("r_floor_m", "clearance_margin_m"):
            v = getattr(self, name)
            if v is None and name == "clearance_margin_m":
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < 1.0):
                raise OptionsError(f"{name} must be in [0, 1) m, got {v!r}")
        for name in ("constraint_margin", "rotor_floor_margin", "rotor_ceiling_margin"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and 0 <= v < 0.5):
                raise OptionsError(f"{name} must be in [0, 0.5), got {v!r}")
        ext = tuple(self.external_acceleration_mps2)
        if len(ext) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) and abs(x) < 5.0 for x in ext):
            raise OptionsError(f"external_acceleration_mps2 must be 3 finite numbers below 5 m/s^2, got {ext!r}")
        object.__setattr__(self, "external_acceleration_mps2", tuple(float(x) for x in ext))
        if self.penalty not in PENALTIES:
            raise OptionsError(f"penalty must be one of {PENALTIES}, got {self.penalty!r}")
        if not (
            self.alm_rho > 0
            and self.alm_rho_growth >= 1
            and self.alm_rho_max >= self.alm_rho
            and self.alm_rounds >= 1
            and self.alm_tolerance > 0
            and 0 < self.alm_progress <= 1
        ):
            raise OptionsError(
                "augmented-Lagrangian options: need alm_rho > 0, alm_rho_growth >= 1, "
                "alm_rho_max >= alm_rho, alm_rounds >= 1, alm_tolerance > 0, 0 < alm_progress <= 1"
            )

    @property
    def margin(self) -> float:
        """The constraint margin in force (see ``constraint_margin``)."""
        if self.constraint_margin is not None:
            return self.constraint_margin
        return 0.003 if self.penalty == "alm" else 0.01

    @classmethod
    def from_mapping(cls, values: dict) -> PlannerOptions:
        """Build from a mapping, refusing unknown keys with the list of known ones."""
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise OptionsError(f"unknown planner option(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**values)
