"""Options of the planner's solvers: the L-BFGS optimiser and the two ways of handling the
constraints, :class:`AlmOptions` (the default) and :class:`SmoothedL1Options` (keyword-only frozen
dataclasses, documented defaults, validated; a light module, importing it loads no compiled
kernel).  :class:`~morphquad.planning.options.PlannerOptions` holds one of them as ``solver``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from morphquad.errors import OptionsError


def require_count(name: str, value: Any, lo: int, hi: int) -> None:
    """Raise :class:`~morphquad.errors.OptionsError` unless ``value`` is an integer in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise OptionsError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")


def require_number(name: str, value: Any, lo: float, hi: float = math.inf, *, low_open: bool = False) -> None:
    """Raise :class:`~morphquad.errors.OptionsError` unless ``value`` is a finite number in [lo, hi]
    (``(lo, hi]`` with ``low_open``)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not (value > lo if low_open else value >= lo) or not value <= hi:
        bound = f"({lo:g}" if low_open else f"[{lo:g}"
        raise OptionsError(f"{name} must be a finite number in {bound}, {hi:g}], got {value!r}")


@dataclass(frozen=True, kw_only=True)
class LbfgsOptions:
    """Options of :func:`~morphquad.planning.solve.lbfgs.minimize_lbfgs`.

    Parameters
    ----------
    memory : int
        Correction pairs kept (default 32).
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


@dataclass(frozen=True, kw_only=True)
class AlmOptions:
    """The PHR augmented Lagrangian (``penalty="alm"``, the default solver): the constraints of the
    quadrature of eq. (15), sample by sample, by a smooth quadratic penalty plus multipliers
    updated between L-BFGS solves (:meth:`~morphquad.planning.solve.planner.Planner.plan`).

    Parameters
    ----------
    rho : float
        Initial penalty ``rho`` (default 30, per second of normalised violation squared).
    rho_growth : float
        ``rho`` is multiplied by this when a solve did not cut the worst sampled violation below
        ``progress`` times the previous one (default 10).
    progress : float
        See ``rho_growth`` (default 0.25).
    rho_max : float
        Cap on ``rho`` (default 1e6).
    rounds : int
        Solves (multiplier updates) per stage at most (default 16).
    tolerance : float
        Worst normalised violation at the quadrature samples accepted as converged (default 1e-3,
        i.e. 0.1 % of a constraint's scale beyond the margined limit).
    tighten_factor : float
        When the sampled constraints hold at the most samples but the dense check finds a peak
        between them, that constraint's optimising limit moves inward by this factor times the
        excess found (default 1.5) and the solve continues from the multipliers it has.
    lbfgs : LbfgsOptions
        Optimiser options of each solve (default: relative decrease 1e-4, loose: the multiplier
        updates carry the accuracy).
    refine_relative_decrease : float
        In a refinement stage the inner relative-decrease tolerance tightens by
        ``decrease_factor`` per round from ``lbfgs``'s down to this (default 1e-5): the refined
        plan is the accurate one.
    decrease_factor : float
        See ``refine_relative_decrease`` (default 0.1).
    constraint_margin : float
        The constraint margin when :attr:`MarginOptions.constraint_margin` is None (default 0.003:
        the augmented Lagrangian meets the sampled constraints almost exactly).
    """

    rho: float = 30.0
    rho_growth: float = 10.0
    progress: float = 0.25
    rho_max: float = 1e6
    rounds: int = 16
    tolerance: float = 1e-3
    tighten_factor: float = 1.5
    lbfgs: LbfgsOptions = field(default_factory=lambda: LbfgsOptions(relative_decrease=1e-4))
    refine_relative_decrease: float = 1e-5
    decrease_factor: float = 0.1
    constraint_margin: float = 0.003

    penalty = "alm"
    """The flat key ``penalty``'s value of this solver."""

    def __post_init__(self) -> None:
        if not (
            self.rho > 0
            and self.rho_growth >= 1
            and self.rho_max >= self.rho
            and self.rounds >= 1
            and self.tolerance > 0
            and 0 < self.progress <= 1
        ):
            raise OptionsError(
                "augmented-Lagrangian options: need alm_rho > 0, alm_rho_growth >= 1, "
                "alm_rho_max >= alm_rho, alm_rounds >= 1, alm_tolerance > 0, 0 < alm_progress <= 1"
            )


@dataclass(frozen=True, kw_only=True)
class SmoothedL1Options:
    """Eq. (15) literally (``penalty="smoothed-l1"``): a weighted smoothed-L1 penalty with weight
    continuation (the paper's and GCOPTER's formulation).

    Parameters
    ----------
    initial_weight : float
        Penalty weight of the first solve (default 1e3).  While the dense check fails, the weight
        is multiplied by ``weight_growth`` and the quadrature samples are doubled (up to
        ``check_samples_per_piece``; narrow violations hide between samples), for at most
        ``max_weight_rounds`` solves per stage.
    weight_growth : float
        Continuation factor (default 10).
    max_weight_rounds : int
        Solves per stage at most (default 4).
    smoothing : float
        Width of the smoothed L1 in normalised constraint units (default 0.1; wider converges
        faster).
    lbfgs : LbfgsOptions
        Optimiser options of each solve (default :class:`LbfgsOptions`).
    constraint_margin : float
        The constraint margin when :attr:`MarginOptions.constraint_margin` is None (default 0.01).
    """

    initial_weight: float = 1e3
    weight_growth: float = 10.0
    max_weight_rounds: int = 4
    smoothing: float = 0.1
    lbfgs: LbfgsOptions = field(default_factory=LbfgsOptions)
    constraint_margin: float = 0.01

    penalty = "smoothed-l1"
    """The flat key ``penalty``'s value of this solver."""

    def __post_init__(self) -> None:
        require_number("initial_weight", self.initial_weight, 0.0, low_open=True)
        require_number("weight_growth", self.weight_growth, 1.0)
        require_count("max_weight_rounds", self.max_weight_rounds, 1, 64)
        require_number("smoothing", self.smoothing, 0.0, low_open=True)


SOLVERS: dict[str, type[AlmOptions] | type[SmoothedL1Options]] = {"alm": AlmOptions, "smoothed-l1": SmoothedL1Options}
PENALTIES = tuple(SOLVERS)
