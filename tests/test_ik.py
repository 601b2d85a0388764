"""The IK map: branch, continuation, f_lam and f_lamlam (eq. (12)) against closed forms and differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dtl_jax import ik, linalg, speed
from twolink_reference import TwoLink

REF = TwoLink()

#: Newton converges to rounding; closed-form IK agrees to a few ulps of pi.
Q_TOL = 1e-12
#: Central differences with step H, Richardson-extrapolated (H, H/2): truncation O(H^4) ~ 1e-12 times
#: the 5th/6th derivatives (large near the workspace edge), rounding ~1e-16 / H^2 = 1e-10 for f_lamlam.
H = 1e-3
FD_TOL = 1e-7


def _fd(f, x):
    """Richardson-extrapolated central first and second differences of f at x."""

    def d(h):
        fp, f0, fm = f(x + h), f(x), f(x - h)
        return (fp - fm) / (2 * h), (fp - 2 * f0 + fm) / h**2

    (a1, a2), (b1, b2) = d(H), d(H / 2)
    return (4 * b1 - a1) / 3, (4 * b2 - a2) / 3


def _line(layout, offset=1.3):
    return speed.line_of(layout.with_conveyor(offset=offset), jnp.float64)


def test_continuation_follows_the_closed_form_branch(paper_layout):
    rob = paper_layout.robot
    lam = jnp.linspace(-1.5, 1.5, 301)
    st = jax.jit(ik.ik_along_line, static_argnums=0)(rob, _line(paper_layout), lam, jnp.asarray(paper_layout.seed))
    assert bool(jnp.all(st.valid))
    for x, q in zip(np.asarray(lam), np.asarray(st.q)):
        np.testing.assert_allclose(q, REF.ik(np.array([x, 1.3])), atol=Q_TOL)


def test_derivatives_match_eq12_closed_form_and_differences(paper_layout):
    rob = paper_layout.robot
    line = _line(paper_layout)
    deriv = jax.jit(lambda lam, q: speed.derivatives(rob, line, lam, q))
    b = np.array([1.0, 0.0])
    for x in (-1.4, -0.6, 0.0, 0.5, 1.45):
        q0 = REF.ik(np.array([x, 1.3]))
        q, fl, fll = map(np.asarray, deriv(jnp.asarray(x), jnp.asarray(q0)))
        # eq. (12): f_lam = J^-1 b, f_lamlam = -J^-1 (dJ/dlam) f_lam, from the closed-form Jacobian.
        _, fl_ref, fll_ref, _, _ = REF.point(np.array([x, 1.3]), b)
        np.testing.assert_allclose(fl, fl_ref, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(fll, fll_ref, rtol=1e-10, atol=1e-11)
        # Central differences of the closed-form IK (independent of JAX).
        d1, d2 = _fd(lambda y: REF.ik(np.array([y, 1.3])), x)
        np.testing.assert_allclose(fl, d1, atol=FD_TOL)
        np.testing.assert_allclose(fll, d2, atol=FD_TOL)


def test_derivatives_match_differences_of_newton_solutions(paper_layout):
    """f_lam, f_lamlam from jacfwd of the IK map vs central differences of converged Newton solves."""
    rob = paper_layout.robot
    line = _line(paper_layout, 1.1)
    solve = jax.jit(lambda lam, q0: ik.solve_ik(rob, line.point(lam), line.rot, q0, 20))
    deriv = jax.jit(lambda lam, q: speed.derivatives(rob, line, lam, q))
    for x in (-1.0, 0.3, 1.2):
        q0 = solve(x, jnp.asarray(REF.ik(np.array([x, 1.1])) + 0.05))
        _, fl, fll = deriv(x, q0)
        d1, d2 = _fd(lambda y: np.asarray(solve(y, q0)), x)
        np.testing.assert_allclose(fl, d1, atol=FD_TOL)
        np.testing.assert_allclose(fll, d2, atol=FD_TOL)


def test_ik_is_differentiable_in_the_target(paper_layout):
    """custom_jvp: dq/dtarget = J^-1 restricted to the task rows, also under jacrev."""
    rob = paper_layout.robot
    q0 = jnp.asarray(REF.ik(np.array([0.2, 1.3])))
    f = lambda t: ik.solve_ik(rob, t, jnp.eye(3), q0, 0)  # noqa: E731
    Jf = np.asarray(jax.jacfwd(f)(jnp.array([0.2, 1.3, 0.0])))
    np.testing.assert_allclose(Jf[:, :2], np.linalg.inv(REF.jac(np.asarray(q0))), rtol=1e-12)
    np.testing.assert_array_equal(Jf[:, 2], 0.0)


def test_singular_and_unreachable_points_are_out_of_the_gtl(paper_layout):
    rob = paper_layout.robot
    line = _line(paper_layout)
    pt = jax.jit(lambda lam, q: ik.solve_point(rob, line, lam, q))
    far = pt(3.0, jnp.array([0.7, 1.7]))  # |p| > l1 + l2: unreachable
    assert not bool(far.converged) and not bool(far.valid)
    # Stretched arm (q2 = 0) is singular; q2 < 0 is out of range.
    stretched = ik.point_state(rob, speed.line_of(paper_layout.with_conveyor(offset=2.0), jnp.float64), 0.0, jnp.array([np.pi / 2, 0.0]))
    assert bool(stretched.converged) and not bool(stretched.regular)
    assert bool(stretched.in_range)
    wrong_branch = ik.point_state(rob, line, 0.0, jnp.asarray(REF.ik(np.array([0.0, 1.3])) * np.array([1, -1]) + np.array([2 * np.arctan2(np.sin(1.726), 1 + np.cos(1.726)), 0])))
    assert not bool(wrong_branch.in_range)


@pytest.mark.parametrize("n", [2, 3, 6])
def test_small_solve_matches_numpy(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    b = rng.normal(size=(n,))
    B = rng.normal(size=(n, 3))
    np.testing.assert_allclose(linalg.solve(jnp.asarray(A), jnp.asarray(b)), np.linalg.solve(A, b), rtol=1e-11)
    np.testing.assert_allclose(linalg.solve(jnp.asarray(A), jnp.asarray(B)), np.linalg.solve(A, B), rtol=1e-11)
    s = np.linalg.svd(A, compute_uv=False)
    rc = float(linalg.rcond(jnp.asarray(A)))
    assert s[-1] / s[0] / n <= rc <= s[-1] / s[0] * (1 + 1e-12)
    assert float(linalg.rcond(jnp.zeros((n, n)))) == 0.0
    np.testing.assert_allclose(float(linalg.det(jnp.asarray(A))), np.linalg.det(A), rtol=1e-11)
    assert float(linalg.det(jnp.zeros((n, n)))) == 0.0
    P = np.eye(n)[::-1]  # a permutation: det = +-1 exactly, exercising the pivot-swap sign
    assert float(linalg.det(jnp.asarray(P))) == np.linalg.det(P)


def test_unrolled_newton_gives_the_while_loops_solutions(paper_layout):
    """The "fixed" Newton loop (no loop condition) runs all iterations with those after
    convergence masked to no-ops: the "while" loop's solutions wherever either converges, for
    targets that converge in a few iterations, in nearly ``STEP_ITERS``, never (out of reach) and
    from a singular start (the stretched arm). (Where Newton does not converge its iterate is no
    result: the walk leaves the point out and carries the last converged one.)"""
    rob = paper_layout.robot
    rng = np.random.default_rng(0)
    targets = np.concatenate([rng.uniform(-2.2, 2.2, (60, 2)), [[3.0, 0.0], [0.0, 1.0]]])
    q0 = np.concatenate([REF.ik(np.array([0.8, 1.3]))[None].repeat(61, 0), [[0.3, 0.0]]])
    eye = jnp.eye(3)

    def newton(loop, unrolled=0):
        f = jax.jit(jax.vmap(lambda t, q: ik._newton(rob, jnp.append(t, 0.0), eye, q, ik.STEP_ITERS, unrolled=unrolled, loop=loop)[0]))
        q = np.asarray(f(jnp.asarray(targets), jnp.asarray(q0)))
        return q, np.linalg.norm(np.stack([REF.fk(x) for x in q]) - targets, axis=1) < ik.converge_tol(rob)

    q_while, ok_while = newton("while")
    q_fixed, ok_fixed = newton("fixed")
    # The walk's loop (its first iterations straight-line) against the homotopies' (one
    # kinematics evaluation in the loop body): the same iterates.
    q_walk, ok_walk = newton("while", ik.WHILE_UNROLLED)
    np.testing.assert_array_equal(ok_fixed, ok_while)
    np.testing.assert_array_equal(ok_walk, ok_while)
    np.testing.assert_allclose(q_fixed[ok_while], q_while[ok_while], rtol=0, atol=Q_TOL)
    np.testing.assert_allclose(q_walk[ok_while], q_while[ok_while], rtol=0, atol=Q_TOL)
    assert 10 < ok_while.sum() < len(targets) - 2  # both kinds are in the batch
    assert not ok_while[-2] and np.all(np.isfinite(q_fixed))  # out of reach; and no NaN anywhere
    with pytest.raises(ValueError, match="newton must be one of"):
        newton("until")


def test_the_walks_static_choices_per_platform(paper_layout):
    """Stride and Newton loop are static arguments with per-platform defaults (no module state
    read at trace time): stride 1 on CPU, ceil(sqrt N) on accelerators; and the walk gives the
    same states with either loop and either stride (on this CPU)."""
    assert not hasattr(ik, "NEWTON_LOOP")
    assert ik.default_stride(2048, "cpu") == 1 and ik.default_stride(2048, "gpu") == 46 and ik.default_stride(10, "gpu") == 1
    assert ik.default_stride(2048) == ik.default_stride(2048, jax.default_backend())
    for platform in ("cpu", "gpu", "tpu"):
        assert ik.default_newton(platform) in ik.NEWTON_LOOPS
    rob = paper_layout.robot
    line = speed.line_of(paper_layout, jnp.float64)
    lam = jnp.linspace(-2.2, 2.2, 301)
    seed = speed.seed_of(paper_layout, rob)
    walk = jax.jit(lambda stride, newton: ik.ik_along_line(rob, line, lam, seed, stride, newton=newton), static_argnums=(0, 1))
    ref = walk(1, "while")
    assert 50 < int(ref.valid.sum()) < 301  # the line leaves the workspace: both kinds of point
    # Both choices at once (each alone: test_unrolled_newton_gives_the_while_loops_solutions and
    # test_sweep's strided walk): two walks compiled, not four.
    for stride, newton in [(17, "fixed")]:
        got = walk(stride, newton)
        np.testing.assert_array_equal(np.asarray(got.valid), np.asarray(ref.valid))
        np.testing.assert_allclose(np.asarray(got.q)[ref.valid], np.asarray(ref.q)[ref.valid], rtol=0, atol=Q_TOL)


def _lines(layout, offsets, dtype=jnp.float64):
    """The layout's line at each offset, batched (leading axis)."""
    lines = [speed.line_of(layout.with_conveyor(offset=d), dtype) for d in offsets]
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *lines)


def test_walk_lines_skips_only_points_beyond_reach_and_gives_the_walks_states(paper_layout):
    """``ik.walk_lines`` (the CPU sweep's walk) visits each line only within the reach bound, yet
    every state equals the one-level walk's (``vmap(ik_along_line)``, stride 1): flags exactly,
    q to Q_TOL; every point it skips is unconverged there. The lines: through the base, off
    centre, grazing the workspace, beyond it (nothing visited), and one whose start the homotopy
    cannot reach (the walk starts beyond reach)."""
    rob = paper_layout.robot
    R = rob.reach
    offsets = [0.0, 0.7, 1.3, R - 0.05, R + 0.3]
    lines = _lines(paper_layout, offsets)
    lam = jnp.linspace(-2.6, 2.6, 241)
    seed = speed.seed_of(paper_layout, rob)
    starts = jax.jit(lambda ls: ik.walk_starts(rob, ls, lam, seed))(lines)
    each = lambda ln, l, st: (st.q, st.converged, st.valid, st.sign, jnp.asarray(True))  # noqa: E731
    fill = (jnp.full(rob.n, jnp.nan), jnp.asarray(False), jnp.asarray(False), jnp.asarray(0.0), jnp.asarray(False))
    q, conv, valid, sign, visited = jax.jit(lambda ls, st: ik.walk_lines(rob, ls, lam, seed, st, each, fill))(lines, starts)
    ref = jax.jit(jax.vmap(lambda ln, st: ik.ik_along_line(rob, ln, lam, seed, 1, st)))(lines, starts)
    visited = np.asarray(visited)
    np.testing.assert_array_equal(np.asarray(conv), np.asarray(ref.converged) & visited)
    assert not np.any(np.asarray(ref.converged)[~visited])  # a skipped point: never reached
    np.testing.assert_array_equal(np.asarray(valid), np.asarray(ref.valid))
    np.testing.assert_array_equal(np.asarray(sign)[visited], np.asarray(ref.sign)[visited])
    ok = np.asarray(ref.valid)
    np.testing.assert_allclose(np.asarray(q)[ok], np.asarray(ref.q)[ok], rtol=0, atol=Q_TOL)
    counts = visited.sum(1)
    assert counts[0] < 241 and counts[-1] == 0  # points were skipped; the line beyond reach entirely
    assert 0 < ok[3].sum() <= counts[3] < 60  # the grazing line: a short stretch, reached


def test_walk_lines_on_arcs_walks_the_whole_grid(paper_layout):
    """An arc keeps every grid point (``reach_interval`` bounds lines only): the same states as
    the one-level walk's."""
    rob = paper_layout.robot
    dtype = jnp.float64
    radii = jnp.asarray([0.6, 1.2, 1.9])
    arcs = ik.Arc(centre=jnp.zeros((3, 3)), axis=jnp.tile(jnp.array([0.0, 0.0, 1.0]), (3, 1)), start=jnp.tile(jnp.array([1.0, 0.0, 0.0]), (3, 1)),
                  radius=radii, rot=jnp.tile(jnp.eye(3), (3, 1, 1)), turns=jnp.zeros(3))
    lam = jnp.linspace(-3.0, 3.0, 97).astype(dtype)
    seed = speed.seed_of(paper_layout, rob)
    starts = jax.jit(lambda ls: ik.walk_starts(rob, ls, lam, seed))(arcs)
    a, b = jax.vmap(lambda ln: ik.reach_interval(rob, ln, lam))(arcs)
    assert np.all(np.asarray(a) == 0) and np.all(np.asarray(b) == 96)
    each = lambda ln, l, st: (st.q, st.valid)  # noqa: E731
    q, valid = ik.walk_lines(rob, arcs, lam, seed, starts, each, (jnp.zeros(rob.n), jnp.asarray(False)))
    ref = jax.jit(jax.vmap(lambda ln, st: ik.ik_along_line(rob, ln, lam, seed, 1, st)))(arcs, starts)
    np.testing.assert_array_equal(np.asarray(valid), np.asarray(ref.valid))
    assert np.asarray(valid).sum() > 100
    ok = np.asarray(ref.valid)
    np.testing.assert_allclose(np.asarray(q)[ok], np.asarray(ref.q)[ok], rtol=0, atol=Q_TOL)


@settings(max_examples=60, deadline=None)
@given(foot=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3), angle=st.floats(0.0, 2 * np.pi), tilt=st.floats(-1.5, 1.5))
def test_reach_interval_keeps_every_point_within_reach(paper_layout, foot, angle, tilt):
    """Property: every grid point outside ``reach_interval``'s [a, b] is beyond the reach bound
    (Newton's "hopeless" test: farther than reach + converge_tol from the first joint in the held
    position rows), and every point inside is within reach (1 + 2 REACH_MARGIN): the interval
    is the reach ball's chord, widened by the margin only."""
    rob = paper_layout.robot
    direction = np.array([np.cos(angle) * np.cos(tilt), np.sin(angle) * np.cos(tilt), np.sin(tilt)])
    line = ik.Line(foot=jnp.asarray(foot), direction=jnp.asarray(direction), rot=jnp.eye(3))
    lam = jnp.linspace(-4.0, 4.0, 301)
    a, b = (int(x) for x in ik.reach_interval(rob, line, lam))
    rows = [r for r in rob.task_rows if r < 3]
    gap = np.linalg.norm((np.asarray(foot)[None] + np.asarray(lam)[:, None] * direction[None] - np.asarray(rob.base)[None])[:, rows], axis=1)
    i = np.arange(301)
    outside = (i < a) | (i > b)
    assert np.all(gap[outside] > rob.reach + ik.converge_tol(rob))
    assert np.all(gap[~outside] <= rob.reach * (1 + 2 * ik.REACH_MARGIN) + ik.converge_tol(rob))


def test_reach_interval_in_float32_far_along_the_line(paper_layout):
    """float32 (the sweep's default dtype), the foot 1000 m along the belt: every point left out
    is hopeless as Newton computes it in float32 (the chord comes from the perpendicular offset,
    without the cancellation of the quadratic's discriminant), and the chord is found."""
    rob = paper_layout.robot
    f32 = jnp.float32
    for d in (0.3, 1.1, rob.reach - 0.05):
        foot = jnp.asarray([-1000.0, d, 0.0], f32)
        line = ik.Line(foot=foot, direction=jnp.asarray([1.0, 0.0, 0.0], f32), rot=jnp.eye(3, dtype=f32))
        lam = jnp.linspace(997.0, 1003.0, 2001, dtype=f32)
        a, b = (int(x) for x in ik.reach_interval(rob, line, lam))
        rows = jnp.array([r for r in rob.task_rows if r < 3])
        gap = np.asarray(jax.vmap(lambda l: jnp.linalg.norm((line.point(l) - jnp.asarray(rob.base, f32))[rows]))(lam))
        i = np.arange(lam.size)
        outside = (i < a) | (i > b)
        assert b > a and np.all(gap[outside] > rob.reach + ik.converge_tol(rob)), d


#: nearest_reachable's distance against the closed form: Newton's quadratic convergence takes the
#: residual to rounding (the distances are O(1) m: a few ulps).
R_TOL = 1e-12
#: ... and its q: the cost is flat to rounding (eps c) within sqrt(eps c / c'') ~ 1e-8 of the
#: minimum, so q is known to about that (1e-7 allows the curvature's spread).
Q_NEAR_TOL = 1e-7


def _nearest(rob, targets, rot, seed, iters=None):
    """nearest_reachable at each target, the stacked residual's norm r at the result."""
    from dtl_jax import optimise
    from dtl_jax import robot as _robot

    iters = optimise.REACH_ITERS if iters is None else iters

    def one(t):
        q = ik.nearest_reachable(rob, t, rot, seed, iters)
        pos, R = _robot.site_pose(rob, q)
        e = ik.residual(rob, pos, R, t, rot)
        return q, jnp.sqrt(jnp.sum(e**2) + rob.reach**2 * jnp.sum(ik.range_violation(rob, q) ** 2))

    return jax.jit(jax.vmap(one))(jnp.asarray(targets))


def test_nearest_reachable_beyond_reach_is_the_distance_to_the_reach_disc(paper_layout):
    """Beyond reach the two-link arm's nearest reachable point is the stretched arm's (q2 = 0, a
    range end) pointing at the target, where q1's range [-30, 210] deg allows: r = |p| - 2 (the
    reach disc of radius l1 + l2). Gauss-Newton with a fixed damping cycled there (J^T J is
    singular along the bending direction), e.g. between q = (1.765, 0.0085) and (1.899, -0.260)
    on the placement search's line at offset 2.3, direction 0.2 (its point nearest the base, the
    first target here), and stopped up to 0.29 m short. The iteration count must not matter."""
    from dtl_jax import tracking

    rob = paper_layout.robot
    rot = speed.line_of(paper_layout, jnp.float64).rot
    seed = jnp.asarray(speed.seed_of(paper_layout, rob))
    psi, hw = 0.2, tracking.search_half_width(rob)
    b, n = np.array([np.cos(psi), np.sin(psi), 0.0]), np.array([-np.sin(psi), np.cos(psi), 0.0])
    lam0 = np.linspace(-hw, hw, 512)[256]  # the placement search's reach sub-grid point nearest the base
    angles = np.radians([101.5, -29.0, 0.0, 45.0, 90.0, 137.0, 179.0, 209.0])
    dists = np.array([0.0, 0.3, 1.0, 0.05, 0.7, 1.3, 1e-3, 0.5]) + 2.0
    targets = np.stack([dists * np.cos(angles), dists * np.sin(angles), 0 * dists], 1)
    targets[0] = 2.3 * n + lam0 * b
    ref = np.linalg.norm(targets[:, :2], axis=1) - 2.0
    q, r = (np.asarray(x) for x in _nearest(rob, targets, rot, seed))
    np.testing.assert_allclose(r, ref, rtol=0, atol=R_TOL)
    np.testing.assert_allclose(q[:, 1], 0.0, atol=Q_NEAR_TOL)
    np.testing.assert_allclose(np.mod(q[:, 0] - np.arctan2(targets[:, 1], targets[:, 0]) + np.pi, 2 * np.pi) - np.pi, 0.0, atol=Q_NEAR_TOL)
    # No cycle: one more step changes nothing.
    q33, r33 = (np.asarray(x) for x in _nearest(rob, targets, rot, seed, 33))
    np.testing.assert_allclose(q33, q, rtol=0, atol=Q_NEAR_TOL)
    np.testing.assert_allclose(r33, r, rtol=0, atol=R_TOL)


def test_nearest_reachable_on_a_planar_3r_against_an_independent_minimiser():
    """The UR5e's planar 3R (task x, y, rz; every angle in range): at targets beyond reach r is
    the least |[x - tx, y - ty, rz error]| that scipy's least_squares finds from many starts on
    MuJoCo's own forward kinematics (an independent model and minimiser). Gauss-Newton stopped
    up to 60% off in the placement gradient here (the verifier's offset 1.1)."""
    import mujoco
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    import dtl_jax
    from conftest import LAYOUTS

    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_planar3r_conveyor.toml")
    rob = lay.robot
    rot = np.asarray(speed.line_of(lay, jnp.float64).rot)
    seed = jnp.asarray(speed.seed_of(lay, rob))
    m = rob.mj_model
    d = mujoco.MjData(m)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "flange")

    def res(q, t):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        R = d.site_xmat[site].reshape(3, 3)
        return np.concatenate([d.site_xpos[site][:2] - t[:2], Rotation.from_matrix(R @ rot.T).as_rotvec()[2:]])

    rng = np.random.default_rng(1)
    targets = np.array([[-1.1, 0.0, 0.0], [-1.1, 0.4, 0.0], [-0.3, 1.2, 0.0], [0.9, -0.8, 0.0], [-1.0, -0.9, 0.0], [1.4, 0.2, 0.0]])
    q, r = (np.asarray(x) for x in _nearest(rob, targets, jnp.asarray(rot), seed))
    for t, rk in zip(targets, r):
        starts = [np.asarray(seed)] + list(rng.uniform(-np.pi, np.pi, (24, 3)))
        best = min(np.linalg.norm(least_squares(res, s, args=(t,), xtol=1e-15, ftol=1e-15, gtol=1e-15).fun) for s in starts)
        assert abs(rk - best) < 1e-9, (t, rk, best)
    assert np.all(r > 0.05)  # all beyond reach


def test_a_range_of_a_turn_holds_every_angle_in_either_dtype(paper_layout):
    """q1's range [pi/2, pi/2 + 2 pi] (one turn) holds every angle, wrapped into it by whole turns:
    also a hair below pi/2 in float32, which wraps to lo + 2 pi and rounds a hair above hi (a
    review: the UR5e with such a wrist range read 31 float32 GTL pieces with holes of microns)."""
    import dataclasses

    rob = dataclasses.replace(paper_layout.robot, q_lower=np.array([np.pi / 2, 0.0]), q_upper=np.array([np.pi / 2 + 2 * np.pi, 2.5]))
    for dtype in (np.float32, np.float64):
        lo, hi = dtype(np.pi / 2), dtype(np.pi / 2 + 2 * np.pi)
        for q1 in (np.nextafter(lo, dtype(0)), lo, np.nextafter(lo, dtype(9)), np.nextafter(hi, dtype(9)), hi, dtype(-3.0), dtype(20.0)):
            qw, ok = ik.wrap_to_range(rob, jnp.asarray([q1, 1.0], dtype))
            turns = (float(qw[0]) - float(q1)) / (2 * np.pi)
            # whole turns, to the dtype's rounding of angles up to 20 rad
            assert bool(ok) and lo <= qw[0] <= hi and abs(turns - round(turns)) < 8 * np.finfo(dtype).eps * 20, (dtype, q1, qw)


#: q1 ranges under a turn (``ik.TURN_RANGE``): the paper's, one a hair under it (its gap 0.0094
#: rad, which a grid step of the paths below always crosses), a narrow one.
UNDER_A_TURN = {"paper": (-np.pi / 6, 7 * np.pi / 6), "hair": (-3.1, -3.1 + 2 * np.pi * (1 - 1.5e-3)), "narrow": (1.0, 2.0)}
_ROUND_FNS: dict = {}


@pytest.mark.parametrize("name", list(UNDER_A_TURN))
@settings(max_examples=40, deadline=None)
@given(theta0=st.floats(-6.0, 6.0), wind=st.integers(-2, 2), amp=st.floats(0.0, 4.0), k=st.integers(1, 3), phase=st.floats(0.0, 6.3),
       cut_seed=st.integers(0, 2**31 - 1), cut_p=st.sampled_from([0.0, 0.03]))
def test_a_whole_circles_split_round_it_is_the_split_along_it_where_no_range_is_a_turn(paper_layout, name, theta0, wind, amp, k, phase, cut_seed, cut_p):
    """``ik.range_stops`` leaves the split round a whole circle out where no hinge's range is a
    turn wide: each point then allows one shift at most, so built anyway (``split_round=True``)
    it places the same stops, and its seam flag is the grid's where both ends are in the GTL.
    Synthetic states of the paper arm round a closed grid of 200 points: q1's continuous angle
    theta0 + 2 pi wind s + amp sin(2 pi k s + phase) over s in [0, 1] (its ends one point after
    wind turns), each q wrapped into [lo, lo + 2 pi), out of the range past hi; some points
    randomly not converged (cuts). (With q1's range [-3.5, 3.5], a turn wide, 41 of 100 such
    paths have stops that differ.)"""
    import dataclasses

    lo, hi = UNDER_A_TURN[name]
    assert hi - lo < ik.TURN_RANGE
    if name not in _ROUND_FNS:
        rob = dataclasses.replace(paper_layout.robot, q_lower=np.array([lo, 0.0]), q_upper=np.array([hi, 2.5]))
        assert not ik._turn_ranges(rob)[1].any()
        _ROUND_FNS[name] = jax.jit(lambda s: (ik.range_stops(rob, s, True, split_round=False), ik.range_stops(rob, s, True, split_round=True)))
    N = 200
    s = np.linspace(0.0, 1.0, N)
    theta = theta0 + 2 * np.pi * wind * s + amp * np.sin(2 * np.pi * k * s + phase)
    theta[-1] = theta[0] + 2 * np.pi * wind  # (the same point)
    q1 = lo + np.mod(theta - lo, 2 * np.pi)
    conv = np.random.default_rng(cut_seed).random(N) >= cut_p
    conv[-1] = conv[0]
    yes = jnp.ones(N, bool)
    states = ik.PointState(q=jnp.asarray(np.stack([q1, np.full(N, 1.0)], axis=1)), converged=jnp.asarray(conv), in_range=jnp.asarray(q1 <= hi),
                           regular=yes, sign=jnp.ones(N), piece=jnp.zeros(N, jnp.int32), rcond=jnp.ones(N))
    along, round_ = _ROUND_FNS[name](states)
    np.testing.assert_array_equal(np.asarray(round_.stop), np.asarray(along.stop))
    ends = bool(states.valid[0] & states.valid[-1])
    assert bool(round_.seam) == (bool(along.seam) and ends)


@pytest.mark.parametrize("N, x64", [(4001, True), (80001, False)], ids=["float64", "float32-80001"])
def test_range_stops_keep_the_longest_stretch_whole_and_split_greedily_from_it(paper_layout, N, x64):
    """``ik.range_stops`` on synthetic states of the paper arm with q1's range [-pi - 0.3,
    pi + 0.3] (a turn and 0.6 rad): along 4001 points q1's continuous angle theta runs
    7 pi sqrt(x) over x in [0, 1] (slower to the right), each q wrapped into the range. Shift k
    holds theta in [-pi - 0.3 - 2 pi k, pi + 0.3 - 2 pi k]; the longest such stretch (in points)
    is k = -3 from theta = 5 pi - 0.3 to the end, kept whole; back from it each interval runs as
    far as one shift fits: stops at theta = 5 pi - 0.3, 3 pi - 0.3 and pi - 0.3 (left-greedy,
    they were at pi + 0.3, 3 pi + 0.3 and 5 pi + 0.3), each within a grid step. Also in float32
    on 80001 points (a key of length and index overflowed int32 there, placing a false stop, a
    review found)."""
    with jax.enable_x64(x64):
        _check_range_stops_from_the_longest(paper_layout, N)


def _check_range_stops_from_the_longest(paper_layout, N):
    import dataclasses

    rob = dataclasses.replace(paper_layout.robot, q_lower=np.array([-np.pi - 0.3, 0.0]), q_upper=np.array([np.pi + 0.3, 2.5]))
    x = np.linspace(0.0, 1.0, N)
    theta = 7 * np.pi * np.sqrt(x)
    q1 = np.mod(theta + np.pi, 2 * np.pi) - np.pi  # in [-pi, pi): within the range
    q = jnp.asarray(np.stack([q1, np.full(N, 1.0)], axis=1))
    yes = jnp.ones(N, bool)
    states = ik.PointState(q=q, converged=yes, in_range=yes, regular=yes, sign=jnp.ones(N), piece=jnp.zeros(N, jnp.int32), rcond=jnp.ones(N))
    st = ik.range_stops(rob, states)
    cells = np.flatnonzero(np.asarray(st.stop))
    # A stop's cell holds the level theta crosses (between its two points).
    want = [np.pi - 0.3, 3 * np.pi - 0.3, 5 * np.pi - 0.3]
    assert len(cells) == 3
    for c, level in zip(cells, want):
        assert theta[c] - 1e-5 <= level <= theta[c + 1] + 1e-5, (c, theta[c], level, theta[c + 1])  # (float32's rounding of q)
    # Each interval fits one shift of its own (theta + 2 pi k within the range).
    bounds = [0, *(cells + 1), N]
    for i0, i1 in zip(bounds[:-1], bounds[1:]):
        th = theta[i0:i1]
        assert any(np.all((th + 2 * np.pi * k >= -np.pi - 0.3) & (th + 2 * np.pi * k <= np.pi + 0.3)) for k in range(-4, 1)), (i0, i1)
    # The walks: the cell before the longest stretch from its right with k = -3 (shifts in the
    # run's frame, theta = q + 2 pi turns), the others from their right too; none from the left.
    assert np.all(np.asarray(st.from_right)[cells])
    k3 = np.asarray(st.walk_lo)[cells[-1], 0], np.asarray(st.walk_hi)[cells[-1], 0]
    assert k3 == (-3.0, -3.0)
