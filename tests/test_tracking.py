"""GTL (eq. (34), (38)) and DTL (problem (36)) against closed forms and dense-grid references."""

import numpy as np
import pytest

import dtl_jax
from conftest import LAYOUTS, SCARA_END_TOL, q1_opened_layout, rrr_layout, scara_gtl
from twolink_reference import TwoLink, dtl_reference, gtl_reference, q1_level_on_x_line, q1_on_x_line

REF = TwoLink()

#: GTL ends at the workspace edge sit on a fold singularity, where Newton converges only
#: linearly: points up to ``ik.converge_tol`` (~5e-10 m) beyond the edge count as reached, so
#: the ends lie that far outside it (measured ~6e-10 m). Ends at a joint range's end are exact.
GTL_TOL = 5e-9
#: DTL roots: both sides bisect to below 1e-12; eps near a root is smooth (slope ~1 s/m^2), so
#: rounding in eps (~1e-13) moves the root by ~1e-13. 1e-9 is the issue's accuracy.
ROOT_TOL = 1e-9


@pytest.mark.parametrize("d", [0.7, 1.3, 1.9])
def test_gtl_is_eq38(paper_layout, d):
    gtl = dtl_jax.geometric_tracking_line(paper_layout.with_conveyor(offset=d))
    half = np.sqrt(4 - d**2)  # eq. (38); the q1 range and the inner hole do not cut these lines
    assert len(gtl) == 1
    np.testing.assert_allclose(gtl[0], (-half, half), atol=GTL_TOL)


@pytest.mark.parametrize("d", [0.0, 1e-5, -0.3, 0.3])
def test_gtl_in_pieces_on_lines_near_the_base(paper_layout, d):
    """Lines through or near the base: the q1 range and the fold at the base (q2 = pi, beyond
    q2's range) cut the line into two pieces, which a walk from one cannot cross into the other
    (through the base it meets a singular point; past it, the other elbow). Both pieces, against
    the closed form's dense-grid reference."""
    gtl = dtl_jax.geometric_tracking_line(paper_layout.with_conveyor(offset=d))
    ref = gtl_reference(REF, d)
    assert len(ref) == 2 and ref[1][0] - ref[0][1] > 0.5  # two pieces, far apart
    assert len(gtl) == 2, gtl
    np.testing.assert_allclose(gtl, ref, atol=GTL_TOL)


def test_dtl_matches_dense_grid_reference(paper_layout):
    lay = paper_layout.with_conveyor(offset=1.3)
    for v in (0.4, 0.7, 0.95):
        got = dtl_jax.dynamic_tracking_line(lay, v)
        ref = dtl_reference(REF, 1.3, v)
        assert len(got) == len(ref) == 1
        np.testing.assert_allclose(got, ref, atol=ROOT_TOL)


def test_dtl_with_two_intervals(paper_layout):
    """Near the inner workspace boundary at v = 0.7 eps dips below 1/v twice (Fig. 3b)."""
    lay = paper_layout.with_conveyor(offset=0.7)
    got = dtl_jax.dynamic_tracking_line(lay, 0.7)
    ref = dtl_reference(REF, 0.7, 0.7)
    assert len(ref) == 2
    assert len(got) == 2
    np.testing.assert_allclose(got, ref, atol=ROOT_TOL)
    assert got[0][1] < got[1][0]  # sorted and disjoint


def test_dtl_nested_in_gtl_and_monotone_in_speed(paper_layout):
    lay = paper_layout.with_conveyor(offset=1.0)
    (g0, g1), = dtl_jax.geometric_tracking_line(lay)
    prev = [(g0, g1)]
    for v in (0.2, 0.5, 0.8, 0.9):
        cur = dtl_jax.dynamic_tracking_line(lay, v)
        for a, b in cur:
            assert a < b
            assert any(pa - 1e-12 <= a and b <= pb + 1e-12 for pa, pb in prev)
        prev = cur


def test_default_speed_is_the_layouts(paper_layout):
    assert dtl_jax.dynamic_tracking_line(paper_layout) == dtl_jax.dynamic_tracking_line(paper_layout, 0.4)


def test_empty_results(paper_layout):
    far = paper_layout.with_conveyor(offset=2.5)  # misses the workspace: empty, not an error
    assert dtl_jax.geometric_tracking_line(far) == []
    assert dtl_jax.dynamic_tracking_line(far) == []
    assert dtl_jax.dynamic_tracking_line(paper_layout, 5.0) == []  # faster than vbar anywhere
    with pytest.raises(ValueError, match="positive"):
        dtl_jax.dynamic_tracking_line(paper_layout, -1.0)


def test_tracking_lines_is_both_calls_from_one_evaluation(paper_layout):
    """The CLI's (GTL, DTL) from one line evaluation: the same numbers as the two public calls,
    and the paper's: the GTL of eq. (38) and the DTL(0.7) of the dense-grid reference."""
    lay = paper_layout.with_conveyor(offset=1.3)
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.7)
    assert gtl == dtl_jax.geometric_tracking_line(lay)
    assert dtl == dtl_jax.dynamic_tracking_line(lay, 0.7)
    np.testing.assert_allclose(gtl[0], (-np.sqrt(4 - 1.3**2), np.sqrt(4 - 1.3**2)), atol=GTL_TOL)
    with pytest.raises(ValueError, match="speed must be a positive finite number"):
        dtl_jax.tracking.tracking_lines(lay, -1.0)


def test_a_change_of_branch_between_walks_splits_the_gtl(tmp_path, paper_layout):
    """Two walks' pieces that touch (``ik.walk_pieces``) are one stretch only where they are one
    branch. An arm with both elbows in range, on the line y = 1.3: the elbow-up states left of
    lam = 0 spliced to the elbow-down ones right of it (as a second walk's piece) give two
    stretches, split between the two grid points about 0; the elbow-up states spliced to
    themselves under the same piece numbers give one, the whole chord of eq. (38)."""
    import jax
    import jax.numpy as jnp

    from dtl_jax import speed, tracking

    # The paper arm with q2's range opened to both elbows.
    arm = (paper_layout.mjcf.read_text()).replace('range="0 2.5132741228718345"', 'range="-3.0 3.0"')
    assert 'range="-3.0 3.0"' in arm
    (tmp_path / "arm.xml").write_text(arm)
    text = (paper_layout.source.read_text()).replace('mjcf = "robots/planar_2r.xml"', 'mjcf = "arm.xml"')
    assert 'mjcf = "arm.xml"' in text
    (tmp_path / "l.toml").write_text(text)
    lay = dtl_jax.load_layout(tmp_path / "l.toml")
    rob, dtype = lay.robot, jnp.float64
    lim, line = speed.limits_of(lay, dtype), speed.line_of(lay, dtype)
    lam = jnp.linspace(-2.0, 2.0, 401)
    up = speed.evaluate_line_jit(rob, lim, line, lam, jnp.asarray([0.7, 1.7]))
    down = speed.evaluate_line_jit(rob, lim, line, lam, jnp.asarray([2.4, -1.7]))
    assert np.all(np.asarray(up[0].q[:, 1])[np.asarray(up[0].valid)] > 0) and np.all(np.asarray(down[0].q[:, 1])[np.asarray(down[0].valid)] < 0)
    right = np.asarray(lam) > 0

    def splice(a, b):
        (sa, pa), (sb, pb) = a, b
        cut = lambda x, y: jnp.where(right.reshape((-1,) + (1,) * (x.ndim - 1)), y, x)  # noqa: E731
        # det J's sign set alike on both sides: on a six-axis arm two branches can share it, so
        # the split must not rest on the sign change that tells the two-link's elbows apart.
        st = jax.tree_util.tree_map(cut, sa, sb)._replace(piece=jnp.where(right, 1, 0).astype(jnp.int32), sign=jnp.where(sa.valid | sb.valid, 1.0, 0.0))
        return st, jax.tree_util.tree_map(cut, pa, pb)

    half = np.sqrt(4 - 1.3**2)
    seed = jnp.asarray([0.7, 1.7])
    two = tracking._refine_jit(rob, lim, line, lam, seed, *splice(up, down), jnp.asarray(0.0)).as_list()
    one = tracking._refine_jit(rob, lim, line, lam, seed, *splice(up, up), jnp.asarray(0.0)).as_list()
    assert len(two) == 2 and len(one) == 1, (two, one)
    for iv in (two, one):
        assert abs(iv[0][0] + half) < GTL_TOL and abs(iv[-1][1] - half) < GTL_TOL
    k = int(np.argmax(right))  # the right piece's first grid point
    assert float(lam[k - 1]) <= two[0][1] <= two[1][0] <= float(lam[k])  # split between them, disjoint


#: The paper arm's q1 range opened to (lo, hi) [rad], and the continuous-q1 levels where the GTL
#: on x = -1.3 splits (the two intervals' inner ends; none: one interval).
STOP_CASES = {
    "a turn, [-pi, pi]": ((-np.pi, np.pi), (np.pi, np.pi)),
    # The gap (6 mm of the line) between grid points only on the coarse grid (17 mm).
    "a hair under a turn": ((-np.pi + 2e-3, np.pi - 2e-3), (np.pi + 2e-3, np.pi - 2e-3)),
    # Wider than a turn, the chord's q1 (4.0 down to 1.9 rad) fits no one shift: k = -1 holds
    # it from the left end down to q1 = 2 pi - 3.5 (0.94 m), k = 0 from q1 = 3.5 on to the right
    # end (2.80 m): the longer is kept whole, the other ends where it starts (left-greedy, the
    # split was at q1 = 2 pi - 3.5 and the longest interval 2.10 m).
    "wider, [-3.5, 3.5]": ((-3.5, 3.5), (3.5, 3.5)),
    "wider, [-4.2, 4.2]": ((-4.2, 4.2), None),  # one shift fits the whole chord
}


def test_two_walks_holding_one_angle_a_turn_apart_are_one_motion(tmp_path):
    """Where a range is a turn wide each angle near its ends has two wraps, and two walks
    (``ik.walk_pieces``) meeting there may hold one configuration a turn apart. The paper arm,
    q1 in [-4.2, 4.2], on the line x = -1.3 (one shift holds the whole chord: GTL (-half, half)):
    its states from the middle on given to a second walk holding q1 - 2 pi where that is in
    the range (as such a walk would), the GTL and DTL(0.4) are those of the one walk, to the
    bisection (they were split at the junction, which compared the two q by plain difference,
    and the joint stops cut at every change of walk)."""
    import jax.numpy as jnp

    from dtl_jax import speed, tracking

    lay = q1_opened_layout(tmp_path, -4.2, 4.2)
    _, args, _ = tracking._query_args(lay, tracking.GRID)
    states, sp = speed.evaluate_line_jit(lay.robot, *args)
    N = states.q.shape[0]
    later = np.arange(N) > N // 2 - 64
    q1 = np.asarray(states.q[:, 0])
    shifted = later & (q1 - 2 * np.pi >= -4.2)
    assert shifted[N // 2 - 63] and not shifted.all()  # (the junction at a point held a turn apart)
    moved = states._replace(q=states.q.at[:, 0].set(jnp.where(shifted, q1 - 2 * np.pi, q1)), piece=jnp.where(later, 1, 0).astype(states.piece.dtype))
    half = np.sqrt(4 - 1.3**2)
    for v in (0.0, 0.4):
        one = tracking._refine_jit(lay.robot, *args, states, sp, jnp.asarray(v)).as_list()
        two = tracking._refine_jit(lay.robot, *args, moved, sp, jnp.asarray(v)).as_list()
        assert len(one) == 1 and len(two) == 1, (v, one, two)
        np.testing.assert_allclose(two, one, atol=ROOT_TOL)
        if v == 0.0:
            np.testing.assert_allclose(one, [(-half, half)], atol=GTL_TOL)


@pytest.mark.parametrize("case", list(STOP_CASES))
def test_a_joint_stop_that_every_point_passes_splits_the_line(tmp_path, paper_layout, case):
    """A hinge's range of a turn or more holds every angle after a shift by 2 pi, and one a
    hair under a turn has a gap between its ends that the grid steps over, so each point passes
    its own range check; but the joint moves continuously and cannot jump a turn mid-track. The
    paper arm with q1's range opened, on the line x = -1.3 along y, where q1 passes pi at
    lam ~ -0.93: the GTL, DTL(0.4) and DTL(0.7) split where the closed form's continuous q1 reaches the
    range's end (on the default grid; the gap a hair under a turn leaves on a coarse one)."""
    (lo, hi), levels = STOP_CASES[case]
    lay = q1_opened_layout(tmp_path, lo, hi)
    half = np.sqrt(4 - 1.3**2)
    # The arm is symmetric about its base (no gravity in its plane): this line's vbar is that of
    # y = 1.3 along x at the same lam, whose DTL the closed form gives (q1 unbounded there).
    (d_lo, d_hi), = dtl_reference(TwoLink(q_lo=(-10.0, 0.0), q_hi=(10.0, 4 * np.pi / 5)), 1.3, 0.4)
    cut = None if levels is None else (q1_level_on_x_line(levels[0]), q1_level_on_x_line(levels[1]))
    for grid in (256,) if "hair" in case else (dtl_jax.tracking.GRID,):
        gtl, dtl, dtl_fast = dtl_jax.tracking._line_intervals(lay, (0.0, 0.4, 0.7), grid)
        if cut is None:
            np.testing.assert_allclose(gtl, [(-half, half)], atol=GTL_TOL)
            np.testing.assert_allclose(dtl, [(d_lo, d_hi)], atol=ROOT_TOL)
        else:
            assert d_lo < cut[0] - 0.05 and cut[1] + 0.05 < d_hi  # the split lies inside the DTL (by 0.069 m or more)
            np.testing.assert_allclose(gtl, [(-half, cut[0]), (cut[1], half)], atol=GTL_TOL)
            np.testing.assert_allclose(dtl, [(d_lo, cut[0]), (cut[1], d_hi)], atol=ROOT_TOL)
            # DTL(0.7) (its start at q1 = 3.37 rad) is split by itself, only where no one shift
            # holds it (``ik.range_stops``' hold): on [-pi, pi] at q1 = pi, as the GTL (a review
            # found an earlier DTL ran across that split); on [-3.5, 3.5] shift 0 holds all of it
            # (2.23 m; split left-greedy at q1 = 2 pi - 3.5, its longest piece was 1.64 m).
            (f_lo, f_hi), = dtl_reference(TwoLink(q_lo=(-10.0, 0.0), q_hi=(10.0, 4 * np.pi / 5)), 1.3, 0.7)
            want = [(f_lo, cut[0]), (cut[1], f_hi)] if f_lo < cut[0] else [(f_lo, f_hi)]
            assert (len(want) == 1) == ("3.5" in case)
            np.testing.assert_allclose(dtl_fast, want, atol=ROOT_TOL)


def test_a_query_compiles_each_of_its_programs_once(tmp_path, paper_layout, no_program_cache):
    """The refinement is compiled in a second thread while the evaluation compiles, from
    stand-ins shaped like the evaluation's outputs: their signature is the call's, so each
    program compiles once (a stand-in of another shape, dtype or weak type would compile the
    refinement a second time, silently), and the answer is the one of a robot already compiled."""
    import shutil

    from conftest import LAYOUTS
    from dtl_jax import speed, tracking

    shutil.copytree(LAYOUTS / "robots", tmp_path / "robots")
    shutil.copy(LAYOUTS / "paper_2link.toml", tmp_path / "fresh.toml")
    lay = dtl_jax.load_layout(tmp_path / "fresh.toml")  # a new path: a new robot, nothing compiled for it
    before = speed.evaluate_line_jit.stats.compiled, tracking._refine_jit.stats.compiled
    got = tracking.tracking_lines(lay, 0.4)
    after = speed.evaluate_line_jit.stats.compiled, tracking._refine_jit.stats.compiled
    assert (after[0] - before[0], after[1] - before[1]) == (1, 1)
    assert got == tracking.tracking_lines(paper_layout, 0.4)


def test_prepare_queries_leaves_nothing_to_compile(tmp_path, paper_layout, no_program_cache):
    """``prepare_queries`` (run by the placement search beside its own compilation) compiles
    both programs of a GTL/DTL query, so that the query itself compiles nothing."""
    import shutil

    from conftest import LAYOUTS
    from dtl_jax import speed, tracking

    shutil.copytree(LAYOUTS / "robots", tmp_path / "robots")
    shutil.copy(LAYOUTS / "paper_2link.toml", tmp_path / "prepared.toml")
    lay = dtl_jax.load_layout(tmp_path / "prepared.toml")
    count = lambda: (speed.evaluate_line_jit.stats.compiled, tracking._refine_jit.stats.compiled)  # noqa: E731
    before = count()
    tracking.prepare_queries(lay)
    prepared = count()
    assert (prepared[0] - before[0], prepared[1] - before[1]) == (1, 1)
    got = tracking.dynamic_tracking_line(lay.with_conveyor(offset=1.1), 0.4)  # another conveyor: the same programs
    assert count() == prepared
    assert got == tracking.dynamic_tracking_line(paper_layout.with_conveyor(offset=1.1), 0.4)


@pytest.mark.parametrize("grid", [0, 1, -5, 100.5, True, "512"])
def test_a_bad_grid_is_refused_saying_what_is_allowed(paper_layout, grid):
    """grid is a number of points: 0, 1, negative, fractional, bool or text gave a gather
    TypeError, "argmin of an empty sequence" or numpy's "Number of samples" from deep inside."""
    for call in (lambda: dtl_jax.geometric_tracking_line(paper_layout, grid=grid), lambda: dtl_jax.dynamic_tracking_line(paper_layout, 0.5, grid=grid),
                 lambda: dtl_jax.tracking_region(paper_layout, [1.0, 1.2], 0.5, grid=grid)):
        with pytest.raises(ValueError, match=r"grid must be an integer number of points >= 2, got"):
            call()


def test_a_2d_lam_or_bad_chunk_is_refused(paper_layout):
    """speed_profile walks one line: a 2-D lam was flattened into one walk over its rows; sweep's
    chunk_points of 0 or below was taken as 1 without a word (the CLI refuses it)."""
    with pytest.raises(ValueError, match=r"lam must be 1-D .* got shape \(2, 3\)"):
        dtl_jax.speed_profile(paper_layout, np.zeros((2, 3)))
    for bad in (0, -5, 2.5):
        with pytest.raises(ValueError, match="chunk_points must be an integer >= 1"):
            dtl_jax.sweep(paper_layout, offsets=[1.3], lam=np.linspace(-1, 1, 11), chunk_points=bad, progress=False)


def test_a_line_grazing_the_workspace_has_its_short_gtl(tmp_path):
    """A belt at the shoulder's height, 0.1 mm inside the farthest reach (the tool point 0.35 m
    along the last link and 0.05 m off it, so the reach is 0.4 + |(0.35, 0.05)| with the elbow at
    atan(0.05/0.35), inside its range): its GTL is that sphere's chord, 2 x 12.3 mm, closed form.
    The walk from the seed missed it and it lay between two of the 16 points re-solved from the
    seed, so the query gave []; 17 put one at the middle of the stretch within reach, where such
    a line meets the workspace."""
    R = 0.4 + np.hypot(0.35, 0.05)
    d = R - 1e-4
    half = np.sqrt(R * R - d * d)
    lay = rrr_layout(tmp_path, tip=(0.35, 0.0, 0.05), seed=(0.5, -0.3, 1.2), origin=[0.0, 0.0, 0.4], direction=[1.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0], offset=float(d))
    (a, b), = dtl_jax.geometric_tracking_line(lay)
    # Ends at the workspace edge: GTL_TOL's Newton tolerance there, along a line that meets the
    # sphere at a grazing angle, moves them R / half ~ 60 times as far (measured 3e-9 m).
    np.testing.assert_allclose([a, b], [-half, half], atol=60 * GTL_TOL)


#: A GTL end at the outer reach on a line 0.1 mm inside it: Newton's residual tolerance there
#: (4.5e-10 m on the paper arm) along a line that meets the circle at a slope of lam / r ~ 0.01
#: moves the end ~4.5e-8 m (measured 4.3e-8 m): 1e-7 m.
GRAZE_TOL = 1e-7


def test_a_belt_grazing_the_outer_reach_has_both_ends_at_it(paper_layout):
    """The paper arm's belt 0.1 mm inside its 2 m reach: GTL = (-sqrt(4 - d^2), +sqrt(4 - d^2)),
    40 mm (q2 near 0 but regular, q1 in range). No start candidate lies in it: the walk starts
    beyond reach and enters it with a stale configuration, from which Newton failed at the first
    grid points within reach; the upper end was 1.4 mm short on 2048 points, 1.9 mm on 4096 and
    2.2 mm on 8192 (the lower end right). The bundled SCARA's belt yawed 0.4 rad, 1 mm inside its 0.6 m reach,
    lost 0.2-0.7 mm of one end the same way; against the closed form."""
    d = 1.9999
    half = np.sqrt(4 - d * d)
    lay = paper_layout.with_conveyor(offset=d)
    for grid in (2048, 4096):  # (8192 as well, measured; left out: its compile)
        (a, b), = dtl_jax.geometric_tracking_line(lay, grid=grid)
        np.testing.assert_allclose([a, b], [-half, half], atol=GRAZE_TOL, err_msg=f"grid {grid}")
    # A sweep's walks (``walk_lines``) too: its grid points in the GTL are those within reach.
    lam = np.linspace(-0.03, 0.03, 61)  # 1 mm (this grid's walk got 19 mm before as well)
    sw = dtl_jax.sweep(paper_layout, offsets=[d], lam=lam, progress=False)
    np.testing.assert_array_equal(sw.in_gtl.reshape(-1), np.abs(lam) < half)
    psi, d = 0.4, 0.599
    b, n, o = np.array([-np.sin(psi), np.cos(psi), 0.0]), np.array([np.cos(psi), np.sin(psi), 0.0]), np.array([0.0, 0.0, 0.25])
    lay = dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml").with_conveyor(offset=d, direction=b.tolist(), normal=n.tolist(), origin=o.tolist())
    (ra, rb), = scara_gtl(lambda lam: o + d * n + lam[:, None] * b, *dtl_jax.search_range(lay))
    for grid in (2048,):
        (a, b_), = dtl_jax.geometric_tracking_line(lay, grid=grid)
        # The SCARA's circle is met at lam / r ~ 0.06: its fold tolerance, SCARA_END_TOL.
        np.testing.assert_allclose([a, b_], [ra, rb], atol=2 * SCARA_END_TOL, err_msg=f"grid {grid}")


@pytest.mark.xdist_group("scara")  # one worker compiles the SCARA's query programs
def test_scara_gtl_is_the_seeds_elbow_alone_on_straight_lines():
    """The bundled SCARA's belt at offsets from 0.05 to 0.58 m (and behind the base): the GTL is
    the closed form's on the seed's elbow (J2 > 0) alone. At 0.05 m the belt touches the inner
    reach circle at lam = 0, where the walk went on onto the other elbow (q2 through pi), and
    (-0.4734, -0.4301), a piece the other elbow reaches (q1 = -0.81) but the seed's does not
    (q1 = -2.11, out of its +-0.87 range), was reported. Profiles on a fine and a 2-point grid
    agree."""
    lay0 = dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml")
    for d in (0.05, 0.1, 0.2, 0.35, 0.5, 0.58, -0.3):
        lay = lay0.with_conveyor(offset=d)
        lo, hi = dtl_jax.search_range(lay)
        line = lambda lam: np.stack([d + 0 * lam, lam, 0.25 + 0 * lam], 1)  # noqa: E731
        ref, got = scara_gtl(line, lo, hi), dtl_jax.geometric_tracking_line(lay)
        assert len(got) == len(ref), (d, got, ref)
        np.testing.assert_allclose(np.ravel(got), np.ravel(ref), atol=SCARA_END_TOL, err_msg=f"offset {d}")
        if d == 0.05:
            assert len(ref) == 1 and scara_gtl(line, lo, hi, elbow=-1)[0][1] < 0  # the other elbow's piece: not vacuous
            for lam in (np.linspace(-0.6, 0.6, 2401), np.array([-0.45, 0.45])):
                prof = dtl_jax.speed_profile(lay, lam)
                np.testing.assert_array_equal(prof.in_gtl, (prof.lam > ref[0][0]) & (prof.lam < ref[0][1]))
                assert np.all(prof.q[prof.in_gtl, 1] > 0)


def test_a_joint_range_end_in_a_dtl_pieces_last_cell_ends_it(tmp_path):
    """The paper arm on x = -1.3 with q1 in [-hi, hi], hi just under the closed form's q1 at
    DTL(0.7)'s start f_lo (3.367993 rad; a range wider than a turn): shift 0 fails until q1 falls
    to hi, 0.090 mm into the DTL, and shift -1 (q1 >= 2 pi - hi) further on, so the DTL starts
    where q1 = hi (the sliver before it, shift -1's, narrower than a grid cell, is left out). Its
    end is found in the cell where P changes, bisected within its interval's shifts (a review
    found DTL (-1.170007, 1.059607) m, which no shift holds). With the range end 3.59 mm in (on
    the search's 512-point grid, in the cell where P changes) the search's longest interval is
    the query's (it read 2.229614 m, the whole DTL, where the query's is 2.226020), its gradient
    in the offset the central differences'."""
    from conftest import central_differences
    from twolink_reference import bisect

    v = 0.7

    q1 = q1_on_x_line  # (the elbow branch on x = -1.3)

    (f_lo, f_hi), = dtl_reference(TwoLink(q_lo=(-10.0, 0.0), q_hi=(10.0, 4 * np.pi / 5)), 1.3, v)
    hi = float(q1(f_lo) - 1e-4)
    end = bisect(lambda x: q1(x) - hi, f_lo, 0.0)
    assert 0 < end - f_lo < 1e-4  # (0.090 mm)
    lay = q1_opened_layout(tmp_path, -hi, hi)
    dtl = dtl_jax.dynamic_tracking_line(lay, v)
    assert len(dtl) == 1
    np.testing.assert_allclose(dtl[0], (end, f_hi), atol=1e-9)  # (bisection to 1e-9 m)
    th = q1(np.linspace(*dtl[0], 20001)[1:-1])
    assert np.all(np.abs(th) <= hi + 1e-12)  # shift 0 holds it
    hi = float(q1(f_lo) - 4e-3)
    end = bisect(lambda x: q1(x) - hi, f_lo, 0.0)
    (tmp_path / "b").mkdir()
    lay = q1_opened_layout(tmp_path / "b", -hi, hi)
    longest = max(b - a for a, b in dtl_jax.dynamic_tracking_line(lay, v))
    assert longest == pytest.approx(f_hi - end, abs=1e-9)
    f = dtl_jax.placement_objective(lay, vary=["offset"], bounds={"offset": (-1.5, -1.1)}, objective="longest")
    g, (fd,), ev, _ = central_differences(f, np.array([[-1.3]]), (1e-5,), speed=v)
    # (the search bisects its roots 32 times on a 512-point grid: to ~1e-12 m)
    assert float(ev.objective[0]) == pytest.approx(longest, abs=1e-9)
    # central differences at h = 1e-5 m: O(h^2) error on a smooth length, ~1e-6 relative here
    np.testing.assert_allclose(g[0, 0], fd[0, 0], rtol=1e-5)
