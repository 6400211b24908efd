"""The planner's cost and gradient per piece (numba): sampling at the quadrature nodes, flatness
map, penalties (eq. 15), the flatness VJP and the chain to the piece's coefficients and duration.
:func:`~morphquad.planning.kernels.assembly.problem_kernel` runs it over the threads between the
MINCO solve and its adjoint.  It composes the kernels of
:mod:`morphquad.planning.kernels.minco`, :mod:`morphquad.planning.kernels.sampling`,
:mod:`morphquad.planning.kernels.penalty` and :mod:`morphquad.flatness.kernels` (the only
implementations of that math).
"""

from __future__ import annotations

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.flatness.kernels import N_CACHE, StateArrays, StateGrads, flat_backward, flat_forward
from morphquad.planning.kernels.bundles import FlatGrads
from morphquad.planning.kernels.penalty import corridor_penalty, gate_penalty, penalty_kernel
from morphquad.planning.kernels.sampling import accumulate_piece, sample_piece

MAX_ORDER = 5


@numba.njit(cache=True, error_model="numpy")
def piece_costs(t, n_threads, coeffs, durations, quad, pen, consts, guards, gates, out):
    """Pieces t, t + n_threads, ... of :func:`~morphquad.planning.kernels.assembly.problem_kernel`:
    sample, flatness map, penalty, VJP and the chain to the piece's coefficients
    (``out.grad_c[i]``) and duration (``out.grad_t[i]``).

    ``coeffs`` (M, 2s, D) and ``durations`` (M,) the pieces; ``consts`` and ``guards`` the
    flatness map's (:func:`~morphquad.flatness.kernels.flat_forward`); ``gates`` a
    :data:`~morphquad.planning.kernels.bundles.GateFit` (with a map's corridor: the frame inside
    the piece's polytope at every sample).

    Piece i is sampled on ``2^levels[i]`` equal sub-intervals of ``J`` nodes each (``quad``,
    :data:`~morphquad.planning.kernels.bundles.Quadrature`), with its own multipliers and
    recorded values ``pen.lam[i, q]``, ``pen.viol[i, q]``; ``out`` is a
    :data:`~morphquad.planning.kernels.bundles.PieceOutputs`."""
    m_pieces, _, dim = coeffs.shape
    sub_nodes, gamma, bases, levels = quad
    table, mu, rho, lam, viol = pen
    piece_gate, gate_edges, frame_margin, piece_poly, poly_faces, half_thickness, gate_row, corridor_row = gates
    grad_c, grad_t, penalty, codes, bads = out
    nj = sub_nodes.shape[1]
    dp = np.zeros((MAX_ORDER + 1, dim, nj))  # the flat outputs' derivatives at the nodes
    st = StateArrays(
        np.empty((nj, 4)),
        np.empty((nj, 3)),
        np.empty((nj, 3)),
        np.empty(nj),
        np.empty((nj, 3)),
        np.empty((nj, 4)),
        np.empty(nj),
        np.zeros(nj),
        np.zeros(nj),
    )
    fcache = np.empty((nj, N_CACHE))  # the forward map's values, read by its VJP
    zero3 = np.zeros((nj, 3))
    g = StateGrads(
        np.empty(nj),
        np.empty((nj, 3)),
        zero3,
        zero3,
        np.empty((nj, 4)),
        np.empty(nj),
        np.zeros((nj, 3)),
        np.empty(nj),
        np.empty(nj),
    )
    gd = FlatGrads(np.zeros((nj, 3)), np.empty(nj), np.empty((nj, 3)), np.empty(nj))
    gd_pos, gd_height, gd_vel, gd_arm = gd
    total = np.empty(nj)
    sw = np.empty(nj)
    gp = np.zeros((MAX_ORDER, dim, nj))  # orders 0..4; entries never set stay 0
    # orders sampled per dimension: position to snap and its derivative (the time gradient), the
    # arm to jerk (+1), the yaw to its acceleration (+1); the others stay 0 in dp and gp
    orders = np.full(dim, MAX_ORDER + 1)
    orders[3] = 5
    if dim > 4:
        orders[4] = 4
    for i in range(t, m_pieces, n_threads):
        nsub = 1 << levels[i]
        frac = 1.0 / nsub
        pen_i = 0.0
        gt_i = 1.0  # from T_sum
        for q in range(nsub):
            row = nsub - 1 + q
            basis = bases[row]
            terms = (mu, rho, lam[i, q], viol[i, q])
            sample_piece(coeffs[i], durations[i], basis, orders, dp)
            for j in range(nj):
                sw[j] = durations[i] * frac / (nj - 1) * gamma[j]
            bad, code = flat_forward(dp, consts, guards, st, fcache)
            if code != 0:
                codes[i] = code
                bads[i] = (i * nsub + q) * nj + bad
                break
            _zero_sample_grads(total, g, gd)
            penalty_kernel(table, terms, sw, dp, st, total, g, gd)
            gk = piece_gate[i]  # a point constraint at the crossing: unit weight, not a quadrature weight
            gate_pen = 0.0  # (so it does not scale with the piece's duration like the quadrature does)
            if gk >= 0 and gate_row >= 0 and q == nsub - 1:
                gate = (gate_edges[gk], frame_margin)
                gate_pen = gate_penalty(table, gate_row, terms, nj - 1, 1.0, dp, st, gate, gd, g)
            pk = piece_poly[i]  # a map: the frame inside the piece's polytope at every sample
            if pk >= 0 and corridor_row >= 0:
                poly = (poly_faces[pk], frame_margin, half_thickness)
                for j in range(nj):
                    total[j] += corridor_penalty(table, corridor_row, terms, j, sw[j], dp, st, poly, gd, g)
            flat_backward(dp, consts, g, gp, fcache)
            pp = 0.0
            for j in range(nj):
                pp += total[j]
                gp[0, 0, j] = gd_pos[j, 0]
                gp[0, 1, j] = gd_pos[j, 1]
                gp[0, 2, j] = gd_height[j] + gd_pos[j, 2]
                gp[0, 3, j] = gd_arm[j] + gp[0, 3, j]
                for d in range(3):
                    gp[1, d, j] = gd_vel[j, d] + gp[1, d, j]
            pen_i += pp + gate_pen
            # pp / T_i from the quadrature factor T_i / kappa, then the sample times
            gt_i = (
                gt_i
                + pp / durations[i]
                + accumulate_piece(gp, dp, durations[i], sub_nodes[row], basis, orders, grad_c[i])
            )
        penalty[i] = pen_i
        grad_t[i] = gt_i


@numba.njit(cache=True, error_model="numpy")
def _zero_sample_grads(total, g, gd):
    """Zero the per-sample penalty and the gradients the penalty adds into."""
    total[:] = 0.0
    g.rotor_thrust[:, :] = 0.0
    g.cos_tilt[:] = 0.0
    g.servo[:] = 0.0
    g.servo_rate[:] = 0.0
    g.omega[:, :] = 0.0
    g.thrust[:] = 0.0
    g.body_z[:, :] = 0.0
    gd.velocity[:, :] = 0.0
    gd.height[:] = 0.0
    gd.arm[:] = 0.0
    gd.position[:, :] = 0.0
