"""Options of the planner and its optimiser, grouped by concern (keyword-only frozen dataclasses,
each default defined once, every field documented and validated, unknown keys refused; a light
module: importing it loads no numba kernel).

:class:`PlannerOptions` holds what to plan (rigid or morphing, one-shot or refined, the yaw, the
gate model, the environment, the cost) and one group per concern: :class:`StageOptions` (how the
stages split the segments into pieces), :class:`SamplingOptions` (the quadrature and the dense
check), :class:`MarginOptions` (what the plan keeps from its limits), the solver
(:class:`~morphquad.planning.solver_options.AlmOptions` or
:class:`~morphquad.planning.solver_options.SmoothedL1Options`, with the optimiser's
:class:`~morphquad.planning.solver_options.LbfgsOptions`; importable from here too) and
:class:`GuessOptions` (the starting point).

Scenario and sweep files name the options by flat keys (``planner.refine_pieces``,
``planner.alm_rho``, ``planner.penalty``, ...); :data:`FLAT_KEYS` is the one mapping from those keys
to the grouped fields, used by :meth:`PlannerOptions.from_mapping` and
:meth:`PlannerOptions.updated`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from morphquad.errors import OptionsError
from morphquad.planning.solver_options import (
    PENALTIES,
    SOLVERS,
    AlmOptions,
    LbfgsOptions,
    SmoothedL1Options,
    require_count,
    require_number,
)

__all__ = [
    "DEFAULT_CLEARANCE_M",
    "FLAT_KEYS",
    "AlmOptions",
    "GuessOptions",
    "LbfgsOptions",
    "MarginOptions",
    "PlannerOptions",
    "SamplingOptions",
    "SmoothedL1Options",
    "StageOptions",
]

MAX_PIECES_PER_SEGMENT = 16
"""Cap on the polynomial pieces of one segment (``--refine-pieces``): beyond it the plans do not
improve measurably on the built-in scenarios while the cost grows linearly."""

MAX_SAMPLES_PER_PIECE = 128
"""Cap on the quadrature samples per piece."""

ALLOCATIONS = ("rotation", "uniform")


@dataclass(frozen=True, kw_only=True)
class StageOptions:
    """How the plan's stages split the segments (between consecutive waypoints) into pieces.

    Parameters
    ----------
    pieces_per_segment : int
        Pieces per segment of a one-shot plan (``two_stage=False``; default 1).
    coarse_pieces : int or None
        Pieces per segment of the coarse stage of a two-stage plan.  None (default): 2, whose free
        mid-segment points let the coarse plan turn back at a hairpin instead of looping wide; a
        track of at most two waypoints is refined from 1 and from 2 pieces and the faster plan
        kept.
    refine_allocation : str
        How the refinement stage splits the segments.  ``"rotation"`` (default): one piece per
        ``refine_rotation_per_piece_rad`` of thrust-axis turn in the coarse plan (the integral of
        the tilt rate ``|(w_x, w_y)|`` over the segment), ``refine_pieces`` to
        ``refine_max_pieces`` pieces, so flips get more pieces than straights.  ``"uniform"``:
        ``refine_pieces`` in every segment.
    refine_rotation_per_piece_rad : float
        Thrust-axis turn per refined piece under ``"rotation"`` (default 0.5 rad, about 29 deg).
    refine_pieces : int
        Pieces per segment under ``"uniform"``, the least a segment gets under ``"rotation"``
        (default 3).
    refine_max_pieces : int
        Most pieces a segment gets under ``"rotation"`` (default 8).
    """

    pieces_per_segment: int = 1
    coarse_pieces: int | None = None
    refine_allocation: str = "rotation"
    refine_rotation_per_piece_rad: float = 0.5
    refine_pieces: int = 3
    refine_max_pieces: int = 8

    def __post_init__(self) -> None:
        for name in ("pieces_per_segment", "refine_pieces", "refine_max_pieces"):
            require_count(name, getattr(self, name), 1, MAX_PIECES_PER_SEGMENT)
        if self.coarse_pieces is not None:
            require_count("coarse_pieces", self.coarse_pieces, 1, MAX_PIECES_PER_SEGMENT)
        if self.refine_allocation not in ALLOCATIONS:
            raise OptionsError(f"refine_allocation must be one of {ALLOCATIONS}, got {self.refine_allocation!r}")
        require_number("refine_rotation_per_piece_rad", self.refine_rotation_per_piece_rad, 0.0, low_open=True)


@dataclass(frozen=True, kw_only=True)
class SamplingOptions:
    """The quadrature of the cost and the dense check of the verdict.

    Parameters
    ----------
    samples_per_piece : int
        Quadrature intervals per piece in the cost, eq. (15) (default 16).
    check_samples_per_piece : int
        Samples per piece of the dense feasibility check (default 64, at least 64).  Where it finds a
        limit exceeded between the quadrature samples of a piece that meet it, that piece's
        samples double (up to this count; the other pieces keep theirs), then the limit tightens.
    resolve_rounds : int
        One-shot plans (one stage) with the augmented Lagrangian: after each of the first
        ``resolve_rounds`` rounds (default 2) the pieces whose samples miss a peak get twice the
        samples before the constraints converge, instead of after; 0 turns it off.
    resolve_gap_factor : float
        A piece's samples miss a peak when the dense grid exceeds a limit by more than this many
        times its tolerance beyond the worst of the piece's own samples (default 4, at least 1).
    """

    samples_per_piece: int = 16
    check_samples_per_piece: int = 64
    resolve_rounds: int = 2
    resolve_gap_factor: float = 4.0

    def __post_init__(self) -> None:
        require_count("samples_per_piece", self.samples_per_piece, 2, MAX_SAMPLES_PER_PIECE)
        require_count("check_samples_per_piece", self.check_samples_per_piece, 64, 4 * MAX_SAMPLES_PER_PIECE)
        require_count("resolve_rounds", self.resolve_rounds, 0, 16)
        require_number("resolve_gap_factor", self.resolve_gap_factor, 1.0)


@dataclass(frozen=True, kw_only=True)
class MarginOptions:
    """What the plan keeps from its limits while optimising (the verdict uses the true limits).

    Parameters
    ----------
    r_floor_m : float
        Smallest centre radius a waypoint may have (SPEC-NOTES ``r_floor``, default 0.01 m).
    clearance_margin_m : float or None
        Kept between the frame and the hole at every waypoint (None, default: the scenario's
        ``[limits] clearance_margin_m``, else :data:`DEFAULT_CLEARANCE_M`).
    constraint_margin : float or None
        Fraction of each constraint's scale kept free while optimising, so that the residual
        violation (and the one between samples) stays inside the true limits (None, default: the
        solver's, :attr:`AlmOptions.constraint_margin` or :attr:`SmoothedL1Options.constraint_margin`).
    rotor_floor_margin, rotor_ceiling_margin : float or None
        Fractions of the rotor-thrust range kept free above the rotors' minimum and below their
        maximum thrust while optimising (None, default: the constraint margin in force).  A plan
        for the controller keeps more at the floor (:mod:`morphquad.flight.trackable`).
    clip_clearance_margin : bool
        False (default): a hole that cannot keep ``clearance_margin_m`` with the shortest arm is
        refused, naming it.  True: such a hole gets the largest margin it allows (a logged
        warning); used by trackable plans, whose margin is a wish, not a limit.
    """

    r_floor_m: float = 0.01
    clearance_margin_m: float | None = None
    constraint_margin: float | None = None
    rotor_floor_margin: float | None = None
    rotor_ceiling_margin: float | None = None
    clip_clearance_margin: bool = False

    def __post_init__(self) -> None:
        for name in ("r_floor_m", "clearance_margin_m"):
            v = getattr(self, name)
            if v is None and name == "clearance_margin_m":
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v < 1.0):
                raise OptionsError(f"{name} must be in [0, 1) m, got {v!r}")
        for name in ("constraint_margin", "rotor_floor_margin", "rotor_ceiling_margin"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int | float) and 0 <= v < 0.5):
                raise OptionsError(f"{name} must be in [0, 0.5), got {v!r}")


DEFAULT_CLEARANCE_M = 1e-3
"""Clearance kept at every hole when neither the options nor the scenario set one (m)."""


@dataclass(frozen=True, kw_only=True)
class GuessOptions:
    """The starting point of the first stage (:func:`~morphquad.planning.problem.guess.initial_guess`).

    Parameters
    ----------
    corner_cut_fraction : float
        Initial pass points sit this fraction of the allowed radius toward the inside of the
        corner (default 0.6), so the optimiser starts away from the ball centre.
    initial_accel_mps2 : float or None
        Acceleration of the initial time allocation, m/s^2 (None, default:
        ``0.5 g sqrt(max(TW^2 - 1, 0.25))``, ``TW`` the vehicle's thrust-to-weight ratio).
    """

    corner_cut_fraction: float = 0.6
    initial_accel_mps2: float | None = None

    def __post_init__(self) -> None:
        require_number("corner_cut_fraction", self.corner_cut_fraction, 0.0, 1.0)
        if self.initial_accel_mps2 is not None:
            require_number("initial_accel_mps2", self.initial_accel_mps2, 0.0, low_open=True)


@dataclass(frozen=True, kw_only=True)
class PlannerOptions:
    """Planner options: what to plan, and one group per concern (module docstring).

    Parameters
    ----------
    rigid : bool
        Plan with a fixed arm (the TOGT baseline). Default False (morphing).
    arm_length_m : float or None
        Fixed arm of a rigid plan, m (default: the vehicle's ``arm_length_max_m``).
    two_stage : bool
        Solve a coarse stage first, then refine it (default True: the refined plan);
        False gives the one-shot plan (``plan --fast``), see :class:`StageOptions`.
    plan_yaw : bool or None
        Plan the yaw as a fifth flat output (start yaw 0, the rest free), so that a yaw-rate limit
        can be met by turning the heading.  None (default): when the vehicle limits the body rates
        (the ``cpc`` preset: |w_z| <= 3 rad/s); False keeps yaw at 0 as the paper's controller does.
    minco_order : int
        MINCO control order ``s`` (4: minimum snap, default; 3: minimum jerk).
    point_gates : bool
        False (default): the whole frame must pass every gate (a ball: eq. 9; a planar gate: the
        frame disc at the planned attitude and arm length).  True: TOGT-Planner's point model, the
        centre inside each ball or inside each opening shrunk by its margins, for like-for-like
        comparisons with TOGT (``--point-mass-gates``).
    external_acceleration_mps2 : tuple of 3 floats
        A steady acceleration the environment adds, world frame, m/s^2 (a known updraft or wind,
        or the bias a hover calibration measured; default zero, each component below 5): the
        flatness map plans the thrust for ``a + g e3 + c_d v - a_ext``
        (:class:`~morphquad.flatness.map.FlatnessOptions`).
    energy_weight : float
        Weight of the control effort ``sum_i int |x^(s)|^2`` in the cost (default 0: purely
        time-optimal).
    stages : StageOptions
    sampling : SamplingOptions
    margins : MarginOptions
    solver : AlmOptions or SmoothedL1Options
        The constraint handling (default :class:`AlmOptions`).
    guess : GuessOptions
    """

    rigid: bool = False
    arm_length_m: float | None = None
    two_stage: bool = True
    plan_yaw: bool | None = None
    minco_order: int = 4
    point_gates: bool = False
    external_acceleration_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    energy_weight: float = 0.0
    stages: StageOptions = field(default_factory=StageOptions)
    sampling: SamplingOptions = field(default_factory=SamplingOptions)
    margins: MarginOptions = field(default_factory=MarginOptions)
    solver: AlmOptions | SmoothedL1Options = field(default_factory=AlmOptions)
    guess: GuessOptions = field(default_factory=GuessOptions)

    def __post_init__(self) -> None:
        if self.minco_order not in (3, 4):
            raise OptionsError(f"minco_order must be 3 or 4, got {self.minco_order}")
        ext = tuple(self.external_acceleration_mps2)
        if len(ext) != 3 or not all(isinstance(x, int | float) and math.isfinite(x) and abs(x) < 5.0 for x in ext):
            raise OptionsError(f"external_acceleration_mps2 must be 3 finite numbers below 5 m/s^2, got {ext!r}")
        object.__setattr__(self, "external_acceleration_mps2", tuple(float(x) for x in ext))
        require_number("energy_weight", self.energy_weight, 0.0)
        for name, kind in (
            ("stages", StageOptions),
            ("sampling", SamplingOptions),
            ("margins", MarginOptions),
            ("solver", (AlmOptions, SmoothedL1Options)),
            ("guess", GuessOptions),
        ):
            if not isinstance(getattr(self, name), kind):
                raise OptionsError(f"{name} must be a {getattr(kind, '__name__', 'solver options')} instance")

    @property
    def penalty(self) -> str:
        """``"alm"`` or ``"smoothed-l1"``: the solver's flat name."""
        return self.solver.penalty

    @property
    def margin(self) -> float:
        """The constraint margin in force (``margins.constraint_margin``, else the solver's)."""
        m = self.margins.constraint_margin
        return self.solver.constraint_margin if m is None else m

    @property
    def final_pieces_per_segment(self) -> int:
        """Most pieces a segment of the final stage can have (``refine_max_pieces`` or
        ``pieces_per_segment``)."""
        return self.stages.refine_max_pieces if self.two_stage else self.stages.pieces_per_segment

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> PlannerOptions:
        """Options from flat keys (:data:`FLAT_KEYS`; the rest at their defaults).

        Raises
        ------
        OptionsError
            An unknown key (the known ones are listed), a key of the other solver than
            ``penalty``'s, or an invalid value.
        """
        return cls().updated(**values)

    def updated(self, **values: Any) -> PlannerOptions:
        """A copy with the flat keys ``values`` (:data:`FLAT_KEYS`) changed.

        ``penalty`` switches the solver (to its defaults, then the other keys given); a solver key
        applies to the solver in force after that.
        """
        unknown = set(values) - set(FLAT_KEYS)
        if unknown:
            raise OptionsError(f"unknown planner option(s) {sorted(unknown)}; known: {sorted(FLAT_KEYS)}")
        values = dict(values)
        solver = self.solver
        if "penalty" in values:
            name = values.pop("penalty")
            if name not in SOLVERS:
                raise OptionsError(f"penalty must be one of {PENALTIES}, got {name!r}")
            if name != solver.penalty:
                solver = SOLVERS[name]()
        groups: dict[str, dict[str, Any]] = {}
        for key, value in values.items():
            group, name = FLAT_KEYS[key]
            if group == "solver":
                kind, name = name.split(".")
                if kind != solver.penalty:
                    raise OptionsError(f"planner option {key!r} applies to penalty={kind!r}, not {solver.penalty!r}")
            groups.setdefault(group, {})[name] = value
        top = groups.pop("", {})
        parts = {g: replace(getattr(self, g), **kw) for g, kw in groups.items() if g != "solver"}
        parts["solver"] = replace(solver, **groups.get("solver", {}))
        return replace(self, **top, **parts)

    def flat(self) -> dict[str, Any]:
        """The flat keys and values of these options (``from_mapping(o.flat()) == o``)."""
        out: dict[str, Any] = {}
        for key, (group, name) in FLAT_KEYS.items():
            if key == "penalty":
                out[key] = self.penalty
            elif group == "solver":
                kind, name = name.split(".")
                if kind == self.penalty:
                    out[key] = getattr(self.solver, name)
            else:
                out[key] = getattr(getattr(self, group), name) if group else getattr(self, name)
        return out


def _flat_keys() -> dict[str, tuple[str, str]]:
    keys: dict[str, tuple[str, str]] = {}
    for f in fields(PlannerOptions):
        if f.name not in ("stages", "sampling", "margins", "solver", "guess"):
            keys[f.name] = ("", f.name)
    for group, kind in (("stages", StageOptions), ("sampling", SamplingOptions), ("margins", MarginOptions)):
        keys.update({f.name: (group, f.name) for f in fields(kind)})
    keys.update({f.name: ("guess", f.name) for f in fields(GuessOptions)})
    keys["penalty"] = ("solver", "penalty")
    for f in fields(AlmOptions):
        if f.name != "constraint_margin":
            flat = f.name if f.name == "refine_relative_decrease" else f"alm_{f.name}"
            keys[flat] = ("solver", f"alm.{f.name}")
    for f in fields(SmoothedL1Options):
        if f.name != "constraint_margin":
            keys[f.name] = ("solver", f"smoothed-l1.{f.name}")
    return keys


FLAT_KEYS: dict[str, tuple[str, str]] = _flat_keys()
"""Flat key (as scenario and sweep files write ``planner.<key>``) -> (group, field): the top-level
fields by their names, the fields of :class:`StageOptions`, :class:`SamplingOptions`,
:class:`MarginOptions` and :class:`GuessOptions` by theirs, ``penalty`` for the solver's kind, the
fields of :class:`AlmOptions` as ``alm_<field>`` (``alm_rho``, ``alm_lbfgs``, ...; its
``refine_relative_decrease`` as it is) and those of :class:`SmoothedL1Options` as they are
(``initial_weight``, ``smoothing``, ``lbfgs``, ...).  The solvers' ``constraint_margin`` defaults
have no key: ``constraint_margin`` sets :attr:`MarginOptions.constraint_margin`."""
