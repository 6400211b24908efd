"""Options of the L-BFGS optimiser (a light module: importing it loads no numba kernel)."""

from __future__ import annotations

from dataclasses import dataclass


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
