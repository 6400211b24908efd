"""The unconstrained planning problem of eq. (17): variables, cost ``T_sum + rho`` and gradient.

Decision vector ``x`` (layout held by :class:`VariableLayout`):

* ``tau`` (M,)            piece durations through the C^2 time map;
* ``q`` (sum qsize,)      crossing points: 3 per ball (the ball map of eq. 11), one per vertex of
                          a planar gate (the polygon map, :mod:`morphquad.planning.problem.gates`);
* ``s`` (n,)              ball radius / gate arm length through the sigmoid of eq. (11) (morphing);
* ``xi`` (n + 1) (K - 1) x D   free interior points when a segment has K > 1 pieces;
* ``e`` (1,)              end arm length through a sigmoid onto ``[l_min, l_max]`` (morphing, end
                          arm length free);
* ``y`` (M,)              yaw at every interior point and at the end (when yaw is planned, the
                          fifth flat output; the start yaw is 0).

Cost: ``sum T + rho(T, c) + energy_weight * sum int |x^(s)|^2``; ``rho`` is the quadrature of
eq. (15) (trapezoidal weights ``w_i``) over the constraints ``h_i`` of
:mod:`morphquad.planning.problem.constraints`, each sample's term either the smoothed L1 of eq. (15)
(``self.rho == 0``) or the PHR augmented-Lagrangian term
``(max(0, lam_i + rho h_i)^2 - lam_i^2) / (2 rho)`` with a multiplier per constraint row, sample
and rotor (``self.rho > 0``; see :meth:`TrajectoryProblem.update_multipliers`).  The gradient
runs backwards through the flatness map (VJP), the sample times, MINCO's adjoint and the maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numba
import numpy as np

from morphquad.errors import FlatnessSingularityError, MincoSingularError, OptionsError
from morphquad.flatness.map import FlatnessOptions
from morphquad.model.packing import pack_vehicle
from morphquad.planning.kernels.assembly import assemble, problem_kernel
from morphquad.planning.kernels.bundles import GateFit, Geometry, Minco, Penalty, Quadrature
from morphquad.planning.kernels.fused import MAX_ORDER
from morphquad.planning.kernels.sampling import level_bases
from morphquad.planning.kernels.threads import ThreadTuner
from morphquad.planning.polynomial import PolyTrajectory, derivative_table
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.gates import PLANAR, GateSet

DIM = 4  # flat output (x, y, z, l); a planned yaw adds a fifth column


def boundary_rows(b, arm: float, s: int) -> np.ndarray:
    """MINCO boundary rows (s, 4) of a start or end state: position, velocity, acceleration and the
    arm length (its derivatives zero)."""
    out = np.zeros((s, DIM))
    out[0, :3] = b.position_m
    out[1, :3] = b.velocity_mps
    if s > 2:
        out[2, :3] = b.acceleration_mps2
    out[0, 3] = arm
    return out


@dataclass(frozen=True)
class VariableLayout:
    """Slices of the decision vector."""

    num_pieces: int
    num_waypoints: int
    morphing: bool
    free_end_arm: bool
    plan_yaw: bool = False
    point_vars: int = -1  # length of the q block (-1: 3 per waypoint, all balls)

    @property
    def free_dim(self) -> int:
        """Dimensions of a free interior point (the arm is fixed in rigid mode)."""
        return DIM if self.morphing else 3

    @property
    def num_free_points(self) -> int:
        """Free interior points, ``M - (n + 1)`` (``sum_i (K_i - 1)`` over the segments)."""
        return self.num_pieces - (self.num_waypoints + 1)

    @cached_property
    def sizes(self) -> tuple[int, int, int, int, int, int]:
        """Sizes of (tau, q, s, xi, e, y)."""
        n = self.num_waypoints
        nq = 3 * n if self.point_vars < 0 else self.point_vars
        return (
            self.num_pieces,
            nq,
            n if self.morphing else 0,
            self.num_free_points * self.free_dim,
            1 if self.free_end_arm else 0,
            self.num_pieces if self.plan_yaw else 0,
        )

    @cached_property
    def size(self) -> int:
        """Length of the decision vector (computed once: the optimiser asks at every cost call)."""
        return int(sum(self.sizes))

    def split(self, x: np.ndarray):
        """(tau, q (packed,), s (n,), xi (F, free_dim), e (0|1,), y (0|M,)) views of ``x``."""
        o = np.cumsum([0, *self.sizes])
        return (
            x[o[0] : o[1]],
            x[o[1] : o[2]],
            x[o[2] : o[3]],
            x[o[3] : o[4]].reshape(-1, self.free_dim),
            x[o[4] : o[5]],
            x[o[5] : o[6]],
        )

    def join(self, tau, q, s, xi, e, y=()) -> np.ndarray:
        """Inverse of :meth:`split`."""
        return np.concatenate([np.ravel(tau), np.ravel(q), np.ravel(s), np.ravel(xi), np.ravel(e), np.ravel(y)])


class KernelBundles(NamedTuple):
    """One problem's bundles for the compiled cost (:mod:`morphquad.planning.kernels.bundles`), in
    :func:`~morphquad.planning.kernels.assembly.problem_kernel`'s order."""

    geometry: Geometry
    minco: Minco
    quadrature: Quadrature
    penalty: Penalty
    consts: np.ndarray
    guards: tuple[float, float]
    gates: GateFit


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
    gates : GateSet         the crossings (balls and planar gates), :func:`~morphquad.planning.problem.gates.gate_set`
    pieces_per_segment : int or (n + 1,) ints   pieces of each segment (one number: all alike)
    morphing : bool
    fixed_arm_m : float     arm length of a rigid plan
    s : int                 MINCO order
    samples_per_piece : int   quadrature intervals per piece, eq. (15)
    smoothing : float       width of the smoothed L1 (the penalty while ``rho == 0``)
    energy_weight : float   weight of the control effort in the cost
    free_end_arm : bool
    plan_yaw : bool         plan the yaw as a fifth flat output (start yaw 0, the rest free)
    corridor : CorridorPieces or None   a map plan: each piece's polytope
                            (:mod:`morphquad.planning.problem.corridor`), enforced by the
                            ``corridor`` row at every sample
    """

    def __init__(
        self,
        vehicle,
        constraints: ConstraintSet,
        head,
        tail,
        gates: GateSet,
        *,
        pieces_per_segment: int | np.ndarray,
        morphing: bool,
        fixed_arm_m: float,
        s: int,
        samples_per_piece: int,
        smoothing: float,
        energy_weight: float,
        free_end_arm: bool,
        plan_yaw: bool = False,
        flat_options: FlatnessOptions | None = None,
        tuner: ThreadTuner | None = None,
        corridor=None,
    ):
        self.vehicle = vehicle
        self.constraints = constraints
        self.dim = DIM + 1 if plan_yaw else DIM
        self.head = np.zeros((s, self.dim))
        self.head[:, :DIM] = head
        self.tail = np.zeros((s, self.dim))
        self.tail[:, :DIM] = tail
        self.gates = gates
        self.centers = gates.centers
        self.r_min, self.r_max = gates.r_min, gates.r_max
        self.radius = gates.radius
        n = gates.size
        self.num_waypoints = n
        self.segment_pieces = np.broadcast_to(np.asarray(pieces_per_segment, dtype=np.int64), (n + 1,)).copy()
        if self.segment_pieces.min() < 1:
            raise OptionsError(f"pieces_per_segment must be >= 1, got {pieces_per_segment}")
        self.K = int(round(float(self.segment_pieces.mean())))  # nominal, for reports
        self.M = int(self.segment_pieces.sum())
        self.morphing = morphing
        self.fixed_arm_m = float(fixed_arm_m)
        self.s = s
        self.smoothing, self.energy_weight = float(smoothing), float(energy_weight)
        self.layout = VariableLayout(self.M, n, morphing, free_end_arm and morphing, plan_yaw, int(gates.qsize.sum()))
        # the frame-fit rows of planar gates need one multiplier slot per edge
        self._frame_fit = gates.frame and gates.any_planar and "gate_frame" in constraints.names
        self._slots = max(4, int(gates.nvert.max(initial=0))) if self._frame_fit else 4
        self.corridor = corridor if corridor is not None and "corridor" in constraints.names else None
        if self.corridor is not None:
            if self.corridor.piece_poly.size != self.M:
                raise OptionsError(
                    f"the corridor assigns {self.corridor.piece_poly.size} pieces, the problem has {self.M}"
                )
            self._slots = max(self._slots, self.corridor.max_faces)  # one multiplier slot per face
        self.flat_options = flat_options or FlatnessOptions()
        self._consts = pack_vehicle(vehicle, self.flat_options.external_acceleration_mps2)
        self.rho = 0.0  # 0: smoothed-L1 penalty; > 0: augmented Lagrangian with this rho
        self._n = 2 * s
        self._dtab = np.ascontiguousarray(derivative_table(self._n, max(MAX_ORDER + 1, self._n)))
        self.set_samples(samples_per_piece)
        # row index of each waypoint among the M - 1 interior points
        self._wp_rows = np.cumsum(self.segment_pieces)[:-1] - 1
        mask = np.ones(self.M - 1, dtype=bool)
        mask[self._wp_rows] = False
        self._free_rows = np.flatnonzero(mask)
        self._weights = {name: 1.0 for name in constraints.names}
        self.tightening: dict[str, float] = {}
        self._table = constraints.kernel_table(self._weights)
        self.num_evaluations = 0
        # threads per kernel call (planning.threads); a refinement adopts its coarse stage's tuner
        self.tuner = tuner if tuner is not None else ThreadTuner(numba.get_num_threads())
        self.tuner.rebase()
        self._last_run: tuple[np.ndarray, np.ndarray] | None = None  # (x, coefficients) of the last cost call
        self.geometry = self._geometry()
        self._minco = Minco(self.s, self.head, self.tail, self._dtab, self.energy_weight)
        fo = self.flat_options
        self._guards = (float(fo.min_specific_thrust_mps2), float(fo.min_one_plus_cos_tilt))

    def set_samples(self, kappa: int) -> None:
        """Quadrature intervals per piece (``kappa + 1`` trapezoidal nodes), eq. (15); every piece
        back to one sub-interval (level 0, see :meth:`refine_samples`).

        Augmented-Lagrangian multipliers carry over: on a refinement of the nodes (``kappa``
        doubled from a problem at level 0) the new nodes take the mean of their neighbours';
        otherwise they restart at 0.
        """
        old_kappa = getattr(self, "kappa", None)
        old = getattr(self, "multipliers", None)
        self.kappa = int(kappa)
        gam = np.ones(self.kappa + 1)
        gam[0] = gam[-1] = 0.5
        self._gamma = gam
        self.levels = np.zeros(self.M, dtype=np.int64)
        self._set_levels_table(0)
        lam = np.zeros(self._sample_shape(1))
        # the doubling interpolates when no piece had been refined on its own
        if old is not None and old_kappa is not None and old.shape[1] == 1 and self.kappa == 2 * old_kappa:
            lam[:, :, :, ::2] = old
            lam[:, :, :, 1::2] = 0.5 * (old[:, :, :, :-1] + old[:, :, :, 1:])
        self.multipliers: np.ndarray = lam
        self.violations: np.ndarray = np.zeros(lam.shape)

    def _sample_shape(self, subs: int) -> tuple[int, int, int, int, int]:
        # piece, sub-interval, constraint row, node, rotor or edge
        return (self.M, subs, len(self.constraints.names), self.kappa + 1, self._slots)

    def _set_levels_table(self, max_level: int) -> None:
        self._sub_nodes, self._bases = level_bases(self.kappa, max_level, self._dtab, MAX_ORDER + 1, self._n)

    @property
    def samples_per_piece(self) -> np.ndarray:
        """Quadrature intervals of every piece (M,): ``kappa 2^level``."""
        return self.kappa << self.levels

    def refine_samples(self, pieces) -> None:
        """Double the quadrature nodes of ``pieces`` (indices): each of their sub-intervals splits in
        two of ``kappa`` intervals (one level more).  Their multipliers are interpolated (a kept node
        keeps its multiplier, a new one the mean of its neighbours'); the other pieces keep theirs.
        """
        pieces = np.unique(np.asarray(pieces, dtype=np.int64))
        if pieces.size == 0:
            return
        new_levels = self.levels.copy()
        new_levels[pieces] += 1
        top = int(new_levels.max())
        if top > int(self.levels.max()):
            self._set_levels_table(top)
        subs = 1 << top
        lam = np.zeros(self._sample_shape(subs))
        old = self.multipliers
        lam[:, : old.shape[1]] = old
        k = self.kappa
        # new sub-interval 2q + half, node j sits at old node (half k + j) / 2 of sub-interval q
        at = np.stack([(half * k + np.arange(k + 1)) / 2.0 for half in range(2)])  # (2, k + 1)
        lo = np.floor(at).astype(np.int64)
        hi = np.minimum(lo + 1, k)
        wgt = (at - lo)[:, None, :, None]
        for i in pieces:
            n_old = 1 << int(self.levels[i])
            src = old[i, :n_old]  # (subs, rows, nodes, slots)
            for q in range(n_old):
                for half in range(2):
                    lam[i, 2 * q + half] = (1.0 - wgt[half]) * src[q][:, lo[half]] + wgt[half] * src[q][:, hi[half]]
        self.levels = new_levels
        self.multipliers = lam
        self.violations = np.zeros(lam.shape)

    def update_multipliers(self) -> float:
        """PHR update ``lam <- max(0, lam + rho h)`` from the last evaluation; returns
        ``max(0, max h)`` (the unused rotor slots of one-valued constraints hold 0).

        ``h`` is the normalised constraint value at each quadrature sample (recorded by the
        kernel while ``rho > 0``).  A constraint with weight 0 (not enforced in this stage, as the
        frame fit in a coarse stage) neither gets multipliers nor counts toward the returned worst.
        """
        active = np.array([self._weights[name] > 0.0 for name in self.constraints.names])
        if active.all():  # the common case, in place (a masked copy of these arrays costs more)
            lam, h = self.multipliers, self.violations
            np.maximum(lam + self.rho * h, 0.0, out=lam)
        else:
            lam, h = self.multipliers[:, :, active], self.violations[:, :, active]
            self.multipliers[:, :, active] = np.maximum(lam + self.rho * h, 0.0)
        return float(h.max()) if h.size else 0.0

    @property
    def waypoint_rows(self) -> np.ndarray:
        """Index of each waypoint among the M - 1 interior points (and of the piece ending there)."""
        return self._wp_rows.copy()

    @property
    def weights(self) -> dict:
        """Penalty weight per constraint name."""
        return dict(self._weights)

    def set_weights(self, weights: dict) -> None:
        """Replace penalty weights (continuation between solves)."""
        self._weights.update(weights)
        self._table = self.constraints.kernel_table(self._weights, self.tightening)

    def tighten(self, name: str, amount: float) -> None:
        """Move constraint ``name``'s optimising limit inward by ``amount`` more (physical units)."""
        self.tightening[name] = self.tightening.get(name, 0.0) + float(amount)
        self._table = self.constraints.kernel_table(self._weights, self.tightening)

    # ------------------------------------------------------------------ evaluation
    def _geometry(self) -> Geometry:
        """The layout and the crossings' maps for the kernels, and the frame-fit rows."""
        lay, v = self.layout, self.vehicle
        lo = v.arm_length_min_m if v.arm is not None else self.fixed_arm_m
        hi = v.arm_length_max_m if v.arm is not None else self.fixed_arm_m
        g = self.gates
        piece_gate = np.full(self.M, -1, dtype=np.int64)
        edges = np.ascontiguousarray(g.edges.copy())
        # world offsets: d' = d + u . c (the kernel tests u . p - d')
        edges[..., 3] += np.einsum("nvk,nk->nv", edges[..., :3], g.centers)
        if self._frame_fit:
            planar = np.flatnonzero(g.kinds == PLANAR)
            piece_gate[self._wp_rows[planar]] = planar
        c = self.corridor
        names = self.constraints.names
        self._gate_fit = GateFit(
            piece_gate,
            edges,
            float(g.frame_margin_m),
            c.piece_poly if c is not None else np.full(self.M, -1, dtype=np.int64),
            c.faces if c is not None else np.zeros((1, 1, 4)),
            float(c.half_thickness_m) if c is not None else 0.0,
            names.index("gate_frame") if "gate_frame" in names else -1,
            names.index("corridor") if "corridor" in names else -1,
        )
        return Geometry(
            offsets=np.cumsum([0, *lay.sizes]).astype(np.int64),
            free_dim=lay.free_dim,
            centers=self.centers,
            r_min=self.r_min,
            r_max=self.r_max,
            radius=self.radius,
            morphing=self.morphing,
            fixed_arm=self.fixed_arm_m,
            arm_lo=float(lo),
            arm_hi=float(hi),
            wp_rows=self._wp_rows.astype(np.int64),
            free_rows=self._free_rows.astype(np.int64),
            kinds=g.kinds,
            qoff=g.qoff,
            verts=np.ascontiguousarray(g.vertices),
            nvert=g.nvert,
        )

    def kernel_bundles(self) -> KernelBundles:
        """What :func:`~morphquad.planning.kernels.assembly.problem_kernel` takes besides ``x``,
        its outputs and the thread count, as they stand now (samples, multipliers, rho)."""
        return KernelBundles(
            self.geometry,
            self._minco,
            Quadrature(self._sub_nodes, self._gamma, self._bases, self.levels),
            Penalty(self._table, self.smoothing, float(self.rho), self.multipliers, self.violations),
            self._consts,
            self._guards,
            self._gate_fit,
        )

    def _run(self, x: np.ndarray, grad: np.ndarray, *, timed: bool = True):
        self.num_evaluations += 1
        coeffs = np.empty((self.M, self._n, self.dim))
        xc = np.ascontiguousarray(x, dtype=float)
        b = self.kernel_bundles()

        def kernel(n_threads: int):
            return problem_kernel(xc, *b, (coeffs, grad), n_threads)

        code, bad, total_t, pen_value, energy = self.tuner.call(kernel, timed=timed)
        self._last_run = (np.array(x, dtype=float), coeffs) if code == 0 else None
        if code == 3:
            raise MincoSingularError("MINCO system singular (degenerate piece durations)")
        if code != 0:
            raise FlatnessSingularityError(
                int(bad),
                "trajectory crosses a flatness singularity "
                f"({'zero thrust' if code == 1 else 'inverted'}) at sample {bad}",
            )
        return total_t, pen_value, energy, coeffs

    def cost_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and gradient at ``x`` (one compiled call,
        :func:`~morphquad.planning.kernels.assembly.problem_kernel`).

        Raises
        ------
        FlatnessSingularityError
            The trajectory crosses zero thrust or inverts (the optimiser backs off).
        """
        grad = np.empty(self.layout.size)
        total_t, pen, energy, _ = self._run(x, grad)
        return total_t + pen + energy, grad

    def trajectory(self, x: np.ndarray) -> PolyTrajectory:
        """The trajectory at ``x``.

        When the last cost call was at exactly ``x`` (the optimiser's accepted point, as a rule)
        its MINCO coefficients are reused: they depend on ``x`` only, and the constraint values it
        recorded are those at ``x`` as long as the problem has not been changed since.  Otherwise
        the cost runs once more at ``x`` (recording them).

        Raises
        ------
        FlatnessSingularityError
            The trajectory crosses zero thrust or inverts.
        """
        last = self._last_run
        if last is not None and np.array_equal(last[0], x):
            self.tuner.pause()  # the caller's own work follows, as after an untimed call
            durations = assemble(np.ascontiguousarray(x, dtype=float), self.geometry, self.tail)[0]
            return PolyTrajectory(last[1], durations)
        ev = self.evaluate(x, need_grad=False)[2]
        return PolyTrajectory(ev.coefficients, ev.durations_s)

    def evaluate(self, x: np.ndarray, *, need_grad: bool = True):
        """Cost, gradient (or None) and the :class:`Evaluation` at ``x``.

        Raises
        ------
        FlatnessSingularityError
            The trajectory crosses zero thrust or inverts.
        """
        grad = np.empty(self.layout.size)
        total_t, pen, energy, coeffs = self._run(x, grad, timed=False)  # outside the optimiser's loop
        durations, _, tail, p, ell = assemble(np.ascontiguousarray(x, dtype=float), self.geometry, self.tail)
        cost = total_t + pen + energy
        ev = Evaluation(cost, total_t, pen, energy, durations, coeffs, p, ell, float(tail[0, 3]))
        return cost, (grad if need_grad else None), ev
