"""What the planner's compiled kernels pass to each other, named once (numba namedtuples; the
Python side builds them in :class:`~morphquad.planning.problem.trajectory_problem.TrajectoryProblem`).

Shapes: ``M`` pieces, ``n`` crossings, ``D`` flat outputs (4, or 5 with the yaw), ``s`` the MINCO
order, ``J`` quadrature nodes per sub-interval, ``L`` the deepest sampling level, ``R`` penalty
rows, ``V`` vertex slots of a planar gate, ``slots`` multiplier slots per row (4 rotors, or one
per edge of a planar gate).
"""

from __future__ import annotations

from collections import namedtuple

Geometry = namedtuple(
    "Geometry",
    [
        "offsets",
        "free_dim",
        "centers",
        "r_min",
        "r_max",
        "radius",
        "morphing",
        "fixed_arm",
        "arm_lo",
        "arm_hi",
        "wp_rows",
        "free_rows",
        "kinds",
        "qoff",
        "verts",
        "nvert",
    ],
)
"""The decision vector's layout and the crossings' maps (:mod:`morphquad.planning.kernels.assembly`):
``offsets`` (7,) int, the blocks ``(tau, q, s, xi, e, y)`` of ``x``; ``free_dim`` the dimensions
of a free interior point (4 morphing, 3 rigid); ``centers`` (n, 3) m; ``r_min``, ``r_max``,
``radius`` (n,) m (:class:`~morphquad.planning.problem.gates.GateSet`); ``morphing`` bool;
``fixed_arm`` the rigid arm, m; ``arm_lo``, ``arm_hi`` the end arm's range, m; ``wp_rows`` (n,)
and ``free_rows`` (M - 1 - n,) int, the interior points that are crossings and free points;
``kinds`` (n,) int (0 ball, 1 planar); ``qoff`` (n + 1,) int, each crossing's point variables in
the ``q`` block; ``verts`` (n, V, 3) m; ``nvert`` (n,) int."""

GateFit = namedtuple(
    "GateFit",
    ["piece_gate", "edges", "frame_margin", "piece_poly", "poly_faces", "half_thickness", "gate_row", "corridor_row"],
)
"""The frame-fit rows of planar gates and of a map's corridor: ``piece_gate`` (M,) int, the
crossing a piece ends at (-1: none, or a ball); ``edges`` (n, V, 4), world outward edge normals
and offsets ``d' = d + u . c`` (m); ``frame_margin`` the frame's reach beyond the arm, m;
``piece_poly`` (M,) int, the corridor polytope of each piece (-1: none), ``poly_faces`` (P, F, 4)
its faces ``(u, d)`` (zero rows unused), ``half_thickness`` half the rotor-plane thickness, m;
``gate_row`` and ``corridor_row`` the two rows in the penalty table (-1: not in force)."""

Minco = namedtuple("Minco", ["s", "head", "tail_template", "dtab", "energy_weight"])
"""The MINCO problem: order ``s``; ``head`` (s, D) and ``tail_template`` (s, D) boundary rows (the
tail's arm and yaw are overwritten from ``x`` when free); ``dtab`` (>= 6, 2s) the derivative
table; ``energy_weight`` the weight of the control effort in the cost."""

Quadrature = namedtuple("Quadrature", ["sub_nodes", "gamma", "bases", "levels"])
"""The quadrature of eq. (15): ``sub_nodes`` (2^(L+1) - 1, J) the nodes in [0, 1] of every
sub-interval of levels 0..L (level l splits a piece into 2^l; sub-interval q of level l is row
2^l - 1 + q); ``gamma`` (J,) trapezoid weights; ``bases`` (2^(L+1) - 1, 6, 2s, J) their
:func:`~morphquad.planning.kernels.sampling.node_basis`; ``levels`` (M,) int each piece's level."""

Penalty = namedtuple("Penalty", ["table", "mu", "rho", "lam", "viol"])
"""The penalty of eq. (15): ``table`` (R, 5) rows (kind, limit, scale, sign, weight)
(:meth:`~morphquad.planning.problem.constraints.ConstraintSet.kernel_table`); ``mu`` the
smoothed L1's width (used while ``rho <= 0``); ``rho`` the augmented-Lagrangian penalty;
``lam``, ``viol`` (M, 2^L, R, J, slots) its multipliers and the recorded constraint values."""

PieceOutputs = namedtuple("PieceOutputs", ["grad_c", "grad_t", "penalty", "codes", "bads"])
"""What the per-piece pass writes, piece i at row i: ``grad_c`` (M, 2s, D) the gradient with
respect to the coefficients, ``grad_t`` (M,) to the durations, ``penalty`` (M,), ``codes`` (M,)
int (0, or a flatness singularity's code) and ``bads`` (M,) int (the sample it met)."""

FlatGrads = namedtuple("FlatGrads", ["position", "height", "velocity", "arm"])
"""Gradients of the penalty taken directly with respect to flat outputs at the J samples of a
sub-interval (not through the flatness map): ``position`` (J, 3) from the gate frame fit,
``height`` (J,) from the height limit, ``velocity`` (J, 3) from the speed limit, ``arm`` (J,)
from the arm range and the frame fit."""
