"""The unconstrained planning problem of eq. (17): variables, cost ``T_sum + rho`` and gradient.

Decision vector ``x`` (layout held by :class:`VariableLayout`):

* ``tau`` (M,)            piece durations through the C^2 time map;
* ``q`` (n, 3)            waypoint pass points through the ball map of eq. (11);
* ``s`` (n,)              waypoint radius / arm length through the sigmoid of eq. (11) (morphing);
* ``xi`` (n + 1) (K - 1) x D   free interior points when a segment has K > 1 pieces;
* ``e`` (1,)              end arm length through a sigmoid onto ``[l_min, l_max]`` (morphing, end
                          arm length free);
* ``y`` (M,)              yaw at every interior point and at the end (when yaw is planned, the
                          fifth flat output; the start yaw is 0).

Cost: ``sum T + rho(T, c) + energy_weight * sum int |x^(s)|^2``; ``rho`` is eq. (15) with
trapezoidal weights and the constraints of :mod:`morphquad.planning.constraints`.  The gradient
runs backwards through the flatness map (VJP), the sample times, MINCO's adjoint and the maps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.errors import FlatnessSingularityError
from morphquad.flatness.kernels import vehicle_constants
from morphquad.flatness.map import FlatnessOptions
from morphquad.planning.constraints import ConstraintSet
from morphquad.planning.fused import MAX_ORDER, cost_kernel
from morphquad.planning.maps import ball_map, ball_map_vjp, sigmoid, time_from_tau, time_gradient
from morphquad.planning.polynomial import derivative_table

DIM = 4  # flat output (x, y, z, l); a planned yaw adds a fifth column


@dataclass(frozen=True)
class VariableLayout:
    """Slices of the decision vector."""

    num_pieces: int
    num_waypoints: int
    pieces_per_segment: int
    morphing: bool
    free_end_arm: bool
    plan_yaw: bool = False

    @property
    def free_dim(self) -> int:
        """Dimensions of a free interior point (the arm is fixed in rigid mode)."""
        return DIM if self.morphing else 3

    @property
    def num_free_points(self) -> int:
        """Free interior points, (n + 1)(K - 1)."""
        return (self.num_waypoints + 1) * (self.pieces_per_segment - 1)

    @property
    def sizes(self) -> tuple[int, int, int, int, int, int]:
        """Sizes of (tau, q, s, xi, e, y)."""
        n = self.num_waypoints
        return (self.num_pieces, 3 * n, n if self.morphing else 0, self.num_free_points * self.free_dim,
                1 if self.free_end_arm else 0, self.num_pieces if self.plan_yaw else 0)

    @property
    def size(self) -> int:
        """Length of the decision vector."""
        return int(sum(self.sizes))

    def split(self, x: np.ndarray):
        """(tau, q (n, 3), s (n,), xi (F, free_dim), e (0|1,), y (0|M,)) views of ``x``."""
        o = np.cumsum([0, *self.sizes])
        return (x[o[0]:o[1]], x[o[1]:o[2]].reshape(-1, 3), x[o[2]:o[3]],
                x[o[3]:o[4]].reshape(-1, self.free_dim), x[o[4]:o[5]], x[o[5]:o[6]])

    def join(self, tau, q, s, xi, e, y=()) -> np.ndarray:
        """Inverse of :meth:`split`."""
        return np.concatenate([np.ravel(tau), np.ravel(q), np.ravel(s), np.ravel(xi), np.ravel(e), np.ravel(y)])


@dataclass(frozen=True, kw_only=True)
class CostOptions:
    """Weights and sampling of the cost (all documented defaults; see :class:`PlannerOptions`)."""

    samples_per_piece: int = 16
    smoothing: float = 1e-2
    energy_weight: float = 0.0
    weights: dict | None = None


@dataclass(frozen=True)
class Evaluation:
    """Everything one cost evaluation produced (for reporting and the refinement stage)."""

    cost: float
    total_time_s: float
    penalty: float
    energy: float
    durations_s: np.ndarray
    coefficients: np.ndarray
    pass_points_m: np.ndarray
    pass_arm_lengths_m: np.ndarray
    end_arm_length_m: float


class TrajectoryProblem:
    """Cost and gradient of the planning problem for one piece structure.

    Parameters
    ----------
    vehicle, constraints : VehicleParams, ConstraintSet
    head, tail : (s, 4)     boundary derivatives of (x, y, z, l); the tail arm length is
                            overwritten by ``e`` when the end arm is free
    centers : (n, 3), r_min, r_max, radius : (n,)   waypoint balls (centre radius range, hole radius)
    pieces_per_segment : int
    morphing : bool
    fixed_arm_m : float     arm length of a rigid plan
    s : int                 MINCO order
    options : CostOptions
    free_end_arm : bool
    plan_yaw : bool         plan the yaw as a fifth flat output (start yaw 0, the rest free)
    """

    def __init__(self, vehicle, constraints: ConstraintSet, head, tail, centers, r_min, r_max, radius, *,
                 pieces_per_segment: int, morphing: bool, fixed_arm_m: float, s: int, options: CostOptions,
                 free_end_arm: bool, plan_yaw: bool = False):
        self.vehicle = vehicle
        self.constraints = constraints
        self.dim = DIM + 1 if plan_yaw else DIM
        self.head = np.zeros((s, self.dim))
        self.head[:, :DIM] = head
        self.tail = np.zeros((s, self.dim))
        self.tail[:, :DIM] = tail
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.r_min, self.r_max = np.asarray(r_min, float), np.asarray(r_max, float)
        self.radius = np.asarray(radius, float)
        n = self.centers.shape[0]
        self.num_waypoints = n
        self.K = int(pieces_per_segment)
        self.M = self.K * (n + 1)
        self.morphing = morphing
        self.fixed_arm_m = float(fixed_arm_m)
        self.s = s
        self.options = options
        self.layout = VariableLayout(self.M, n, self.K, morphing, free_end_arm and morphing, plan_yaw)
        self._consts = vehicle_constants(vehicle)
        self.set_samples(options.samples_per_piece)
        self._n = 2 * s
        self._dtab = np.ascontiguousarray(derivative_table(self._n, max(MAX_ORDER + 1, self._n)))
        # row index of each waypoint among the M - 1 interior points
        self._wp_rows = self.K * np.arange(1, n + 1) - 1
        mask = np.ones(self.M - 1, dtype=bool)
        mask[self._wp_rows] = False
        self._free_rows = np.flatnonzero(mask)
        self._weights = {name: 1.0 for name in constraints.names}
        if options.weights:
            self._weights.update(options.weights)
        self._table = constraints.kernel_table(self._weights)
        self.flat_options = FlatnessOptions()
        self.num_evaluations = 0

    def set_samples(self, kappa: int) -> None:
        """Quadrature intervals per piece (``kappa + 1`` trapezoidal nodes), eq. (15)."""
        self.kappa = int(kappa)
        self._tau = np.linspace(0.0, 1.0, self.kappa + 1)
        gam = np.ones(self.kappa + 1)
        gam[0] = gam[-1] = 0.5
        self._gamma = gam

    @property
    def weights(self) -> dict:
        """Penalty weight per constraint name."""
        return dict(self._weights)

    def set_weights(self, weights: dict) -> None:
        """Replace penalty weights (continuation between solves)."""
        self._weights.update(weights)
        self._table = self.constraints.kernel_table(self._weights)

    # ------------------------------------------------------------------ assembly
    def _assemble(self, x: np.ndarray):
        tau, q, sv, xi, e, yaw = self.layout.split(x)
        durations = time_from_tau(tau)
        if self.morphing:
            p, r = ball_map(q, sv, self.centers, self.r_min, self.r_max)
            ell = self.radius - r
        else:
            p, _ = ball_map(q, np.zeros(self.num_waypoints), self.centers, self.r_min, self.r_max)
            ell = np.full(self.num_waypoints, self.fixed_arm_m)
        points = np.zeros((self.M - 1, self.dim))
        points[self._wp_rows, :3] = p
        points[self._wp_rows, 3] = ell
        if self.layout.num_free_points:
            points[self._free_rows, : self.layout.free_dim] = xi
            if not self.morphing:
                points[self._free_rows, 3] = self.fixed_arm_m
        tail = self.tail.copy()
        if self.layout.plan_yaw:
            points[:, DIM] = yaw[:-1]
            tail[0, DIM] = yaw[-1]
        end_arm = float(tail[0, 3])
        if self.layout.free_end_arm:
            v = self.vehicle
            end_arm = v.arm_length_min_m + (v.arm_length_max_m - v.arm_length_min_m) * float(sigmoid(e[0]))
            tail[0, 3] = end_arm
        return durations, p, ell, points, tail, end_arm

    def evaluate(self, x: np.ndarray, *, need_grad: bool = True):
        """Cost and gradient at ``x`` (one compiled call, :func:`~morphquad.planning.fused.cost_kernel`).

        Returns
        -------
        cost : float
        grad : ndarray (size,) or None
        evaluation : Evaluation

        Raises
        ------
        FlatnessSingularityError
            The trajectory crosses zero thrust or inverts (the optimiser backs off).
        """
        self.num_evaluations += 1
        lay = self.layout
        tau, q, sv, xi, e, yaw = lay.split(x)
        durations, p, ell, points, tail, end_arm = self._assemble(x)
        M = self.M
        coeffs = np.empty((M, self._n, self.dim))
        g_pts = np.empty((M - 1, self.dim))
        g_t = np.empty(M)
        g_tail = np.empty((self.s, self.dim))
        fo = self.flat_options
        code, bad, total_t, pen, energy = cost_kernel(
            self.s, np.ascontiguousarray(durations), points, self.head, tail, self._dtab, self._tau, self._gamma,
            self._table, self.options.smoothing, self._consts, self.options.energy_weight,
            fo.min_specific_thrust_mps2, fo.min_one_plus_cos_tilt, coeffs, g_pts, g_t, g_tail)
        if code == 3:
            raise FlatnessSingularityError(-1, f"MINCO system singular for durations {durations}")
        if code != 0:
            raise FlatnessSingularityError(int(bad), "trajectory crosses a flatness singularity "
                                                     f"({'zero thrust' if code == 1 else 'inverted'}) at sample {bad}")
        cost = total_t + pen + energy
        ev = Evaluation(cost, total_t, pen, energy, durations, coeffs, p, ell, end_arm)
        if not need_grad:
            return cost, None, ev
        g_tau = g_t * time_gradient(tau)
        g_p = g_pts[self._wp_rows, :3]
        if self.morphing:
            g_r = -g_pts[self._wp_rows, 3]
            g_q, g_s = ball_map_vjp(q, sv, self.r_min, self.r_max, g_p, g_r)
        else:
            g_q, _ = ball_map_vjp(q, np.zeros(self.num_waypoints), self.r_min, self.r_max, g_p,
                                  np.zeros(self.num_waypoints))
            g_s = np.zeros(0)
        g_xi = g_pts[self._free_rows, : lay.free_dim] if lay.num_free_points else np.zeros((0, lay.free_dim))
        g_e = np.zeros(0)
        if lay.free_end_arm:
            v = self.vehicle
            sg = float(sigmoid(e[0]))
            g_e = np.array([g_tail[0, 3] * (v.arm_length_max_m - v.arm_length_min_m) * sg * (1 - sg)])
        g_y = np.r_[g_pts[:, DIM], g_tail[0, DIM]] if lay.plan_yaw else np.zeros(0)
        return cost, lay.join(g_tau, g_q, g_s, g_xi, g_e, g_y), ev
