import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.planning.kernels.maps import (
    ball_inverse,
    ball_map,
    ball_map_vjp,
    duration_from_tau,
    duration_gradient,
    tau_from_time,
)
from morphquad.planning.kernels.minco import Minco
from morphquad.planning.kernels.penalty import smoothed_l1 as _sl1
from morphquad.planning.polynomial import PolyTrajectory, basis
from morphquad.planning.solve.lbfgs import LbfgsOptions, LbfgsStatus, minimize_lbfgs


def _traj(c, t):
    m, n, d = c.shape
    return PolyTrajectory(np.concatenate([c, np.zeros((m, n, 4 - d))], axis=2), t)


@pytest.mark.parametrize(
    "s, shape",
    [(3, lambda u: 10 * u**3 - 15 * u**4 + 6 * u**5), (4, lambda u: 35 * u**4 - 84 * u**5 + 70 * u**6 - 20 * u**7)],
)
def test_one_piece_equals_closed_form_rest_to_rest(s, shape):
    """One MINCO piece between rests is the closed-form minimum-jerk / minimum-snap polynomial."""
    x0, x1, dur = np.array([1.0, -2.0]), np.array([4.0, 3.0]), 2.5
    head, tail = np.zeros((s, 2)), np.zeros((s, 2))
    head[0], tail[0] = x0, x1
    c = Minco(s, 1, 2).solve(head, tail, np.zeros((0, 2)), np.array([dur]))
    t = np.linspace(0, dur, 50)
    got = _traj(c, [dur]).derivatives(t, 0)[0, :, :2]
    want = x0 + np.outer(shape(t / dur), x1 - x0)
    np.testing.assert_allclose(got, want, atol=1e-10)


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 4), st.integers(2, 6), st.integers(0, 10_000))
def test_continuity_at_every_joint(s, m, seed):
    rng = np.random.default_rng(seed)
    mc = Minco(s, m, 3)
    durations = rng.uniform(0.3, 2.0, m)
    points = rng.normal(size=(m - 1, 3))
    c = mc.solve(rng.normal(size=(s, 3)), rng.normal(size=(s, 3)), points, durations)
    tr = _traj(c, durations)
    ends = np.cumsum(durations)[:-1]
    for i, te in enumerate(ends):
        left = np.einsum("knm,md->knd", basis(np.array([durations[i]]), 2 * s, 2 * s - 2), c[i])[:, 0]
        right = np.einsum("knm,md->knd", basis(np.array([0.0]), 2 * s, 2 * s - 2), c[i + 1])[:, 0]
        scale = 1 + np.abs(left).max()
        np.testing.assert_allclose(left, right, atol=1e-8 * scale)  # derivatives 0 .. 2s-2 continuous
    # passes the intermediate points
    np.testing.assert_allclose(tr.position_at(ends), points, atol=1e-9)


def test_minco_gradient_matches_finite_differences():
    rng = np.random.default_rng(4)
    s, m, d = 4, 4, 2
    mc = Minco(s, m, d)
    head, tail, pts, dur = (
        rng.normal(size=(s, d)),
        rng.normal(size=(s, d)),
        rng.normal(size=(m - 1, d)),
        rng.uniform(0.5, 1.5, m),
    )
    w = rng.normal(size=(m, 2 * s, d))

    def cost(pts_, dur_, head_=head, tail_=tail):
        c = mc.solve(head_, tail_, pts_, dur_)
        e, _, _ = mc.energy()
        return float(np.sum(w * c)) + 1e-3 * e

    cost(pts, dur)
    e, gc, gt = mc.energy()
    g = mc.propagate_gradient(w + 1e-3 * gc, 1e-3 * gt)
    h = 1e-6
    for i in range(m):
        dp, dm = dur.copy(), dur.copy()
        dp[i] += h
        dm[i] -= h
        assert g.durations[i] == pytest.approx((cost(pts, dp) - cost(pts, dm)) / (2 * h), rel=1e-5, abs=1e-6)
    for idx in np.ndindex(pts.shape):
        pp, pm = pts.copy(), pts.copy()
        pp[idx] += h
        pm[idx] -= h
        assert g.points[idx] == pytest.approx((cost(pp, dur) - cost(pm, dur)) / (2 * h), rel=1e-5, abs=1e-6)
    hp, hm = head.copy(), head.copy()
    hp[1, 0] += h
    hm[1, 0] -= h
    assert g.head[1, 0] == pytest.approx((cost(pts, dur, hp) - cost(pts, dur, hm)) / (2 * h), rel=1e-5, abs=1e-6)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-50, 50), min_size=3, max_size=3), st.floats(-30, 30), st.floats(0.01, 0.2), st.floats(0.0, 0.3)
)
def test_ball_map_always_inside(q, s, r_min, extra):
    q = np.array([q])
    center = np.array([[1.0, 2.0, 3.0]])
    p, r = ball_map(q, np.array([s]), center, np.array([r_min]), np.array([r_min + extra]))
    assert r_min - 1e-12 <= r[0] <= r_min + extra + 1e-12
    assert np.linalg.norm(p - center) <= r[0] + 1e-12


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_ball_map_onto(v):
    v = np.array(v)
    if np.linalg.norm(v) >= 0.999:
        v = 0.999 * v / np.linalg.norm(v)
    q = ball_inverse(v[None])
    p, _ = ball_map(q, np.zeros(1), np.zeros((1, 3)), np.ones(1), np.ones(1))
    np.testing.assert_allclose(p[0], v, atol=1e-9)


def test_ball_map_gradient(rng):
    q, s = rng.normal(size=(3, 3)), rng.normal(size=3)
    rmin, rmax = np.array([0.01, 0.05, 0.1]), np.array([0.02, 0.2, 0.1])
    gp, gr = rng.normal(size=(3, 3)), rng.normal(size=3)
    gq, gs = ball_map_vjp(q, s, rmin, rmax, gp, gr)

    def f(q_, s_):
        p, r = ball_map(q_, s_, np.zeros((3, 3)), rmin, rmax)
        return np.sum(gp * p) + np.sum(gr * r)

    h = 1e-7
    for idx in np.ndindex(q.shape):
        qp, qm = q.copy(), q.copy()
        qp[idx] += h
        qm[idx] -= h
        assert gq[idx] == pytest.approx((f(qp, s) - f(qm, s)) / (2 * h), rel=1e-6, abs=1e-9)
    for i in range(3):
        sp, sm = s.copy(), s.copy()
        sp[i] += h
        sm[i] -= h
        assert gs[i] == pytest.approx((f(q, sp) - f(q, sm)) / (2 * h), rel=1e-6, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(-50, 50))
def test_time_map(tau):
    t = float(duration_from_tau(tau))
    assert t > 0
    assert float(tau_from_time(t)) == pytest.approx(tau, abs=1e-6 * max(1, abs(tau)))
    h = 1e-6
    fd = (float(duration_from_tau(tau + h)) - float(duration_from_tau(tau - h))) / (2 * h)
    assert float(duration_gradient(tau)) == pytest.approx(fd, rel=1e-5, abs=1e-9)
    assert float(duration_gradient(tau)) > 0  # monotone


def test_time_map_is_c2_at_zero():
    h = 1e-4
    d2 = lambda x: (duration_from_tau(x + h) - 2 * duration_from_tau(x) + duration_from_tau(x - h)) / h**2
    assert float(duration_from_tau(0.0)) == 1.0 and float(duration_gradient(0.0)) == 1.0
    assert float(d2(-2 * h)) == pytest.approx(float(d2(2 * h)), abs=1e-3)


def test_smoothed_l1():
    x = np.linspace(-0.1, 0.3, 401)
    v, d = np.array([_sl1(float(xi), 0.1) for xi in x]).T
    assert np.all(v[x <= 0] == 0) and np.allclose(v[x >= 0.1], x[x >= 0.1] - 0.05)
    fd = np.gradient(v, x)
    np.testing.assert_allclose(d[1:-1], fd[1:-1], atol=2e-3)
    assert np.all(np.diff(v) >= -1e-15)


def test_lbfgs_rosenbrock():
    def f(x):
        return (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, np.array(
            [-2 * (1 - x[0]) - 400 * x[0] * (x[1] - x[0] ** 2), 200 * (x[1] - x[0] ** 2)]
        )

    res = minimize_lbfgs(f, np.array([-1.2, 1.0]), LbfgsOptions(gradient_tolerance=1e-10, relative_decrease=0))
    assert res.status is LbfgsStatus.CONVERGED
    np.testing.assert_allclose(res.x, [1, 1], atol=1e-6)


def test_lbfgs_interpolated_backtracking_lands_on_a_quadratic_minimum():
    """Along a line a quadratic is its own interpolant: the first trial (a unit move, 10 times
    the distance to the minimiser) is rejected and the interpolated backtrack lands on the
    minimiser at the second trial; bisection needs a ladder of halvings."""
    a = 25.0

    def f(x):
        return 0.5 * a * x[0] ** 2, np.array([a * x[0]])

    runs = {}
    for interp in (True, False):
        runs[interp] = minimize_lbfgs(
            f, np.array([0.1]), LbfgsOptions(max_iterations=1, interpolate=interp, relative_decrease=0)
        )
    # steepest descent from 0.1, first trial a unit move (step 1 / |g|) to -0.9
    assert abs(runs[True].x[0]) < 1e-12 and runs[True].evaluations == 3
    assert runs[False].evaluations == 5 and runs[False].x[0] == pytest.approx(-0.025)
    for interp in (True, False):  # both still solve Rosenbrock
        res = minimize_lbfgs(
            lambda x: (
                (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2,
                np.array([-2 * (1 - x[0]) - 400 * x[0] * (x[1] - x[0] ** 2), 200 * (x[1] - x[0] ** 2)]),
            ),
            np.array([-1.2, 1.0]),
            LbfgsOptions(gradient_tolerance=1e-10, relative_decrease=0, interpolate=interp),
        )
        assert res.status is LbfgsStatus.CONVERGED
        np.testing.assert_allclose(res.x, [1, 1], atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 40),
    seed=st.integers(0, 2**32 - 1),
    step=st.floats(1e-6, 4.0),
    tol=st.floats(1e-9, 1e-2),
    newest=st.integers(-1, 5),
)
def test_lbfgs_compiled_bookkeeping_matches_the_array_expressions(n, seed, step, tol, newest):
    """The optimiser's compiled helpers give bit for bit what the array expressions they replace
    give (the same plans on every path): the trial point, the pair update with its curvature
    test, the convergence test and the finiteness check."""
    from morphquad.planning.solve.lbfgs import _accept, _all_finite, _trial

    rng = np.random.default_rng(seed)
    x, d, g, gn = (rng.normal(size=n) * 10.0 ** rng.uniform(-3, 3, n) for _ in range(4))
    xn = _trial(x, step, d)
    assert np.array_equal(xn, x + step * d)
    if seed % 3 == 0:  # a pair with negative curvature: not stored
        gn = g - (xn - x)
    mem = 6
    s_mat, y_mat = rng.normal(size=(mem, n)), rng.normal(size=(mem, n))
    before = s_mat.copy(), y_mat.copy()
    stored, converged = _accept(s_mat, y_mat, newest, x, xn, g, gn, tol)
    s_v, y_v = xn - x, gn - g
    assert stored == bool(np.dot(s_v, y_v) > 1e-12 * np.dot(y_v, y_v))
    assert converged == bool(np.abs(gn).max() <= tol * max(1.0, np.abs(xn).max()))
    i = (newest + 1) % mem
    expect_s, expect_y = before[0].copy(), before[1].copy()
    if stored:
        expect_s[i], expect_y[i] = s_v, y_v
    assert np.array_equal(s_mat, expect_s) and np.array_equal(y_mat, expect_y)
    assert _all_finite(g)
    g[seed % n] = (np.nan, np.inf, -np.inf)[seed % 3]
    assert not _all_finite(g)


def test_lbfgs_treats_a_non_finite_gradient_as_an_undefined_point():
    """A trial whose gradient holds a NaN is a failed trial (the step shortens), not a step taken."""
    calls = []

    def f(x):
        calls.append(float(x[0]))
        g = np.array([2.0 * x[0]])
        if x[0] < 0.5:  # the first trial (a unit move, to 0.2) lowers the cost but lands here
            g[0] = np.nan
        return float(x[0] ** 2), g

    res = minimize_lbfgs(f, np.array([1.2]), LbfgsOptions(max_iterations=1, relative_decrease=0))
    assert calls[1] == pytest.approx(0.2) and 0.5 <= res.x[0] < 1.2 and np.isfinite(res.gradient).all()


@pytest.mark.parametrize("s", [3, 4])
def test_band_lu_matches_lapack(s):
    """The pivot-free band LU agrees with LAPACK's pivoted solve over a wide range of durations."""
    from scipy.linalg import solve_banded

    rng = np.random.default_rng(s)
    m = 12
    mc = Minco(s, m, 4)
    for durations in (rng.uniform(0.05, 5.0, m), np.full(m, 0.02), np.full(m, 8.0)):
        head, tail, pts = rng.normal(size=(s, 4)), rng.normal(size=(s, 4)), rng.normal(size=(m - 1, 4))
        c = mc.solve(head, tail, pts, durations)
        # rebuild the dense system independently and solve with LAPACK
        n = 2 * s
        size = n * m
        a = np.zeros((size, size))
        b = np.zeros((size, 4))
        from morphquad.planning.polynomial import derivative_table

        dt = derivative_table(n, n)
        for k in range(s):
            a[k, k] = dt[k, k]
            b[k] = head[k]
        for i in range(m - 1):
            r0 = s + n * i
            for j in range(n):
                order = 0 if j == 0 else j - 1
                for mm in range(order, n):
                    a[r0 + j, n * i + mm] = dt[order, mm] * durations[i] ** (mm - order)
                if j:
                    a[r0 + j, n * (i + 1) + order] = -dt[order, order]
            b[r0] = pts[i]
        for k in range(s):
            for mm in range(k, n):
                a[size - s + k, n * (m - 1) + mm] = dt[k, mm] * durations[-1] ** (mm - k)
            b[size - s + k] = tail[k]
        kl, ku = s + 1, s - 1
        band = np.zeros((kl + ku + 1, size))
        for i in range(size):
            for j in range(max(0, i - kl), min(size, i + ku + 1)):
                band[ku + i - j, j] = a[i, j]
        ref = solve_banded((kl, ku), band, b)
        np.testing.assert_allclose(c.reshape(size, 4), ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([4, 5]))
def test_compiled_piece_sampler_equals_the_trajectory_derivatives(seed, dim):
    """The planner's dense checks sample with :func:`sample_local` (Horner, compiled); it must give
    what :meth:`PolyTrajectory.derivatives` (power basis, numpy) gives at the same global times."""
    from morphquad.planning.kernels.sampling import sample_local
    from morphquad.planning.polynomial import derivative_table

    rng = np.random.default_rng(seed)
    m, n = 4, 8
    traj = PolyTrajectory(rng.normal(size=(m, n, dim)), rng.uniform(0.2, 2.0, m))
    piece = rng.integers(0, m, 50)
    tau = rng.uniform(0.02, 0.98, 50) * traj.durations_s[piece]  # inside the piece: not a joint
    tau[:4] = 0.0
    got = sample_local(traj.coefficients, piece, tau, derivative_table(n, 4), 5)
    want = traj.derivatives(traj.start_times_s[piece] + tau, 4)
    assert got.shape == want.shape == (5, 50, dim)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_sample_piece_computes_only_the_orders_asked_per_dimension():
    """Orders at or above ``orders[d]`` are left as they were; the others equal a full sampling,
    and the chain back skips the rows it may (their gradients are zero) with the same result."""
    from morphquad.planning.kernels.sampling import accumulate_piece, node_basis, sample_piece
    from morphquad.planning.polynomial import derivative_table

    rng = np.random.default_rng(5)
    n, dim, nj = 8, 5, 17
    c, dur = rng.normal(size=(n, dim)), 0.7
    nodes = np.linspace(0.0, 1.0, nj)
    basis = node_basis(nodes, derivative_table(n, 6), 6, n)
    full, part = np.zeros((6, dim, nj)), np.full((6, dim, nj), 7.0)
    orders = np.array([6, 6, 6, 5, 4])
    sample_piece(c, dur, basis, np.full(dim, 6), full)
    sample_piece(c, dur, basis, orders, part)
    for d in range(dim):
        assert np.array_equal(part[: orders[d], d], full[: orders[d], d])
        assert (part[orders[d] :, d] == 7.0).all()
    g = rng.normal(size=(5, dim, nj))
    for d in range(dim):
        g[orders[d] - 1 :, d] = 0.0  # the rows the fused kernel never sets
    gc_full, gc_part = np.zeros((n, dim)), np.zeros((n, dim))
    t_full = accumulate_piece(g, full, dur, nodes, basis, np.full(dim, 6), gc_full)
    t_part = accumulate_piece(g, full, dur, nodes, basis, orders, gc_part)
    assert t_part == t_full and np.array_equal(gc_part, gc_full)
