"""The planner's cost and gradient in one compiled call (numba): MINCO solve, sampling at the
quadrature nodes, flatness map, penalties (eq. 15), the flatness VJP, the chain to the
coefficients and durations, and MINCO's adjoint.  It composes the kernels of
:mod:`morphquad.planning.kernels.minco`, :mod:`morphquad.planning.kernels.sampling`,
:mod:`morphquad.planning.kernels.penalty` and :mod:`morphquad.flatness.kernels` (the only
implementations of that math).
"""

from __future__ import annotations

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.flatness.kernels import N_CACHE, flat_backward, flat_forward
from morphquad.planning.kernels.minco import (
    minco_duration_gradient,
    minco_energy,
    minco_factorize,
    minco_solve,
    minco_solve_transposed,
)
from morphquad.planning.kernels.penalty import K_GATE, gate_penalty, penalty_kernel
from morphquad.planning.kernels.sampling import accumulate_piece, sample_piece

MAX_ORDER = 5


@numba.njit(cache=True, error_model="numpy")
def _thread_pieces(
    t,
    n_threads,
    coeffs,
    durations,
    sub_nodes,
    gamma,
    bases,
    levels,
    table,
    mu,
    lam,
    rho,
    viol,
    consts,
    min_n,
    min_opc,
    grad_c,
    grad_t,
    piece_pen,
    codes,
    bads,
    piece_gate,
    gate_edges,
    frame_margin,
):
    """Pieces t, t + n_threads, ... of :func:`cost_kernel`: sample, flatness map, penalty, VJP and the
    chain to the piece's coefficients (``grad_c[i]``) and duration (``grad_t[i]``).

    Piece i is sampled on ``2^levels[i]`` equal sub-intervals of ``J`` nodes each (sub-interval q of
    level L uses row ``2^L - 1 + q`` of ``sub_nodes`` and ``bases``), with its own multipliers and
    recorded values ``lam[i, q]``, ``viol[i, q]``."""
    m_pieces, _, dim = coeffs.shape
    nj = sub_nodes.shape[1]
    dp = np.zeros((MAX_ORDER + 1, dim, nj))
    pos, vel, acc, jerk, snap = (
        np.empty((nj, 3)),
        np.empty((nj, 3)),
        np.empty((nj, 3)),
        np.empty((nj, 3)),
        np.empty((nj, 3)),
    )
    ell, elld, elldd, ellddd = np.empty(nj), np.empty(nj), np.empty(nj), np.empty(nj)
    psi, psid, psidd = np.zeros(nj), np.zeros(nj), np.zeros(nj)
    sw = np.empty(nj)
    quat, f = np.empty((nj, 4)), np.empty((nj, 4))
    om, omd, torque = np.empty((nj, 3)), np.empty((nj, 3)), np.empty((nj, 3))
    thrust, cos_t = np.empty(nj), np.empty(nj)
    servo, rate = np.zeros(nj), np.zeros(nj)
    total = np.empty(nj)
    fcache = np.empty((nj, N_CACHE))  # the forward map's values, read by its VJP
    g_f = np.empty((nj, 4))
    g_cos, g_servo, g_rate = np.empty(nj), np.empty(nj), np.empty(nj)
    g_om, g_v = np.empty((nj, 3)), np.empty((nj, 3))
    g_thrust, g_z, g_l = np.empty(nj), np.empty(nj), np.empty(nj)
    g_pos, g_zb = np.zeros((nj, 3)), np.zeros((nj, 3))
    gate_row = -1
    for r in range(table.shape[0]):
        if int(table[r, 0]) == K_GATE:
            gate_row = r
    o_vel, o_acc, o_jerk, o_snap = np.empty((nj, 3)), np.empty((nj, 3)), np.empty((nj, 3)), np.empty((nj, 3))
    o_psi, o_psid, o_psidd = np.empty(nj), np.empty(nj), np.empty(nj)
    o_ell, o_elld, o_elldd, o_ellddd = np.empty(nj), np.empty(nj), np.empty(nj), np.empty(nj)
    zero3 = np.zeros((nj, 3))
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
            nodes = sub_nodes[row]
            lam_q, viol_q = lam[i, q], viol[i, q]
            sample_piece(coeffs[i], durations[i], basis, orders, dp)
            for j in range(nj):
                for d in range(3):
                    pos[j, d] = dp[0, d, j]
                    vel[j, d] = dp[1, d, j]
                    acc[j, d] = dp[2, d, j]
                    jerk[j, d] = dp[3, d, j]
                    snap[j, d] = dp[4, d, j]
                ell[j] = dp[0, 3, j]
                elld[j] = dp[1, 3, j]
                elldd[j] = dp[2, 3, j]
                ellddd[j] = dp[3, 3, j]
                if dim > 4:
                    psi[j] = dp[0, 4, j]
                    psid[j] = dp[1, 4, j]
                    psidd[j] = dp[2, 4, j]
                sw[j] = durations[i] * frac / (nj - 1) * gamma[j]
            bad, code = flat_forward(
                vel,
                acc,
                jerk,
                snap,
                psi,
                psid,
                psidd,
                ell,
                elld,
                elldd,
                ellddd,
                consts,
                min_n,
                min_opc,
                quat,
                om,
                omd,
                thrust,
                torque,
                f,
                cos_t,
                servo,
                rate,
                fcache,
            )
            if code != 0:
                codes[i] = code
                bads[i] = (i * nsub + q) * nj + bad
                break
            total[:] = 0.0
            g_f[:, :] = 0.0
            g_cos[:] = 0.0
            g_servo[:] = 0.0
            g_rate[:] = 0.0
            g_om[:, :] = 0.0
            g_v[:, :] = 0.0
            g_thrust[:] = 0.0
            g_z[:] = 0.0
            g_l[:] = 0.0
            penalty_kernel(
                table,
                mu,
                lam_q,
                rho,
                viol_q,
                sw,
                f,
                cos_t,
                servo,
                rate,
                om,
                thrust,
                pos,
                vel,
                ell,
                total,
                g_f,
                g_cos,
                g_servo,
                g_rate,
                g_om,
                g_thrust,
                g_z,
                g_v,
                g_l,
            )
            g_pos[:, :] = 0.0
            g_zb[:, :] = 0.0
            gk = piece_gate[i]  # a point constraint at the crossing: unit weight, not a quadrature weight
            gate_pen = 0.0  # (so it does not scale with the piece's duration like the quadrature does)
            if gk >= 0 and gate_row >= 0 and q == nsub - 1:
                gate_pen = gate_penalty(
                    table,
                    gate_row,
                    mu,
                    lam_q,
                    rho,
                    viol_q,
                    nj - 1,
                    1.0,
                    pos,
                    quat,
                    ell,
                    gate_edges[gk],
                    frame_margin,
                    g_pos,
                    g_l,
                    g_zb,
                )
            flat_backward(
                vel,
                acc,
                jerk,
                snap,
                psi,
                psid,
                psidd,
                ell,
                elld,
                elldd,
                ellddd,
                consts,
                g_thrust,
                g_om,
                zero3,
                zero3,
                g_f,
                g_cos,
                g_zb,
                g_servo,
                g_rate,
                o_vel,
                o_acc,
                o_jerk,
                o_snap,
                o_psi,
                o_psid,
                o_psidd,
                o_ell,
                o_elld,
                o_elldd,
                o_ellddd,
                fcache,
            )
            pp = 0.0
            for j in range(nj):
                pp += total[j]
                gp[0, 0, j] = g_pos[j, 0]
                gp[0, 1, j] = g_pos[j, 1]
                gp[0, 2, j] = g_z[j] + g_pos[j, 2]
                gp[0, 3, j] = g_l[j] + o_ell[j]
                for d in range(3):
                    gp[1, d, j] = g_v[j, d] + o_vel[j, d]
                    gp[2, d, j] = o_acc[j, d]
                    gp[3, d, j] = o_jerk[j, d]
                    gp[4, d, j] = o_snap[j, d]
                gp[1, 3, j] = o_elld[j]
                gp[2, 3, j] = o_elldd[j]
                gp[3, 3, j] = o_ellddd[j]
                if dim > 4:
                    gp[0, 4, j] = o_psi[j]
                    gp[1, 4, j] = o_psid[j]
                    gp[2, 4, j] = o_psidd[j]
            pen_i += pp + gate_pen
            # pp / T_i from the quadrature factor T_i / kappa, then the sample times
            gt_i = gt_i + pp / durations[i] + accumulate_piece(gp, dp, durations[i], nodes, basis, orders, grad_c[i])
        piece_pen[i] = pen_i
        grad_t[i] = gt_i


@numba.njit(cache=True, error_model="numpy", parallel=True)
def cost_kernel(
    s,
    durations,
    points,
    head,
    tail,
    dtab,
    sub_nodes,
    gamma,
    bases,
    levels,
    table,
    mu,
    lam,
    rho,
    viol,
    consts,
    energy_weight,
    min_n,
    min_opc,
    coeffs,
    grad_points,
    grad_t,
    grad_tail,
    n_threads,
    piece_gate,
    gate_edges,
    frame_margin,
):
    """Evaluate ``T_sum + rho + w_E E`` and its gradient w.r.t. points, durations and tail.

    Parameters
    ----------
    s : int; durations (M,); points (M-1, D); head, tail (s, D); dtab (>= 6, 2s);
    sub_nodes (2^(L+1) - 1, J) the nodes in [0, 1] of every sub-interval of levels 0..L (level l
    splits a piece into 2^l; :func:`~morphquad.planning.kernels.sampling.level_bases`); gamma (J,)
    trapezoid weights; bases (2^(L+1) - 1, 6, 2s, J) their
    :func:`~morphquad.planning.kernels.sampling.node_basis`; levels (M,) each piece's level; table
    penalty rows; mu smoothing; lam, viol (M, 2^L, R, J, slots) augmented-Lagrangian multipliers
    and the recorded constraint values per sub-interval (used when rho > 0, see
    :func:`~morphquad.planning.kernels.penalty.penalty_kernel`);
    consts flatness constants; energy_weight; min_n, min_opc flatness guards.
    Outputs: coeffs (M, 2s, D); grad_points (M-1, D); grad_t (M,); grad_tail (s, D).
    n_threads : pieces are shared out over this many threads (pass ``numba.get_num_threads()``;
    calling it in here would stop numba caching the kernel).

    The pieces are shared out over the threads (numba ``prange``), each thread reusing one
    small scratch set; a piece writes only its own rows, so the result does not depend on the
    thread count.

    Returns
    -------
    (code, bad_sample, total_time, penalty, energy): code 0 ok, 1/2 flatness singularity, 3 MINCO.
    """
    n = 2 * s
    m_pieces = durations.size
    size = n * m_pieces
    dim = coeffs.shape[2]  # 4: (x, y, z, l); 5: plus the yaw
    ab = np.empty((size, 4 * s + 1))
    minco_factorize(s, durations, dtab, ab)
    b = np.zeros((size, dim))
    for k in range(s):
        for d in range(dim):
            b[k, d] = head[k, d]
            b[size - s + k, d] = tail[k, d]
    for i in range(m_pieces - 1):
        for d in range(dim):
            b[2 * s - 1 + n * i, d] = points[i, d]
    minco_solve(s, ab, b)
    for i in range(m_pieces):
        for m in range(n):
            for d in range(dim):
                v = b[n * i + m, d]
                if not np.isfinite(v):
                    return 3, -1, 0.0, 0.0, 0.0
                coeffs[i, m, d] = v
    grad_c = np.zeros((m_pieces, n, dim))
    piece_pen = np.zeros(m_pieces)
    codes = np.zeros(m_pieces, dtype=np.int64)
    bads = np.full(m_pieces, -1, dtype=np.int64)
    n_threads = max(1, min(n_threads, m_pieces))
    # one scratch set per thread, reused piece after piece (small enough to stay in cache)
    for t in numba.prange(n_threads):
        _thread_pieces(
            np.int64(t),  # prange's index is unsigned: one specialisation of _thread_pieces, not two
            n_threads,
            coeffs,
            durations,
            sub_nodes,
            gamma,
            bases,
            levels,
            table,
            mu,
            lam,
            rho,
            viol,
            consts,
            min_n,
            min_opc,
            grad_c,
            grad_t,
            piece_pen,
            codes,
            bads,
            piece_gate,
            gate_edges,
            frame_margin,
        )
    for i in range(m_pieces):
        if codes[i] != 0:
            return codes[i], bads[i], 0.0, 0.0, 0.0
    penalty = 0.0
    for i in range(m_pieces):
        penalty += piece_pen[i]
    energy = 0.0
    if energy_weight > 0.0:
        energy = minco_energy(s, coeffs, durations, dtab, grad_c, grad_t, energy_weight)
    lam_c = grad_c.reshape(size, dim)
    minco_solve_transposed(s, ab, lam_c)
    minco_duration_gradient(s, coeffs, durations, dtab, lam_c, grad_t)
    for i in range(m_pieces - 1):
        for d in range(dim):
            grad_points[i, d] = lam_c[2 * s - 1 + n * i, d]
    for k in range(s):
        for d in range(dim):
            grad_tail[k, d] = lam_c[size - s + k, d]
    total_time = 0.0
    for i in range(m_pieces):
        total_time += durations[i]
    return 0, -1, total_time, penalty, energy
