"""Arc conveyors for the paper's two-link arm against a closed form of our own: along an arc
p(lam) (arc length lam), f_lam = J^-1 p_lam and f_lamlam = J^-1 (p_lamlam - Jdot f_lam) with the
textbook J, Jdot, M and C (tests/twolink_reference.py), eps by Theorems 1-2 (float64). Lines are
the paper's case p_lamlam = 0; a huge arc tangent to a line approaches it as 1/r."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dtl_jax
from conftest import LAYOUTS, SCARA_END_TOL, central_differences, drawn_axes, scara_gtl
from twolink_reference import TwoLink, bisect

#: eps from two exact evaluations (closed form, float64; dtl_jax's IK converged to ~1e-13 m):
#: relative agreement to rounding of near-singular J^-1 products.
VBAR_RTOL = 1e-9
#: Roots: bisection of eps = 1/v on both sides to ~1e-13 m.
ROOT_TOL = 1e-9
#: The SCARA turntable's eps against _scara_eps_c (relative): both exact in float64, rounding
#: grows as J^-1 near the reach (cond J up to ~1e3 on the grid).
EPS_C_RTOL = 1e-10
#: Its DTL ends: both bisected to ~1e-13 m; eps's rounding over its slope there.
DTL_C_TOL = 1e-9

ARM = TwoLink()
PAPER = (LAYOUTS / "paper_2link.toml").read_text()


def _on_arc(tmp_path, text, robot, conveyor, name):
    """A shipped layout's text with its [conveyor] table replaced, its robot path made absolute."""
    text = text[: text.index("[conveyor]")] + conveyor + text[text.index("[ik]"):]
    text = text.replace(f'mjcf = "robots/{robot}"', f'mjcf = "{(LAYOUTS / "robots" / robot).as_posix()}"')
    p = tmp_path / name
    p.write_text(text)
    return dtl_jax.load_layout(p)


def _arc_layout(tmp_path, centre, radius, start=(1.0, 0.0, 0.0), speed=0.4, name="arc.toml"):
    conveyor = (f'[conveyor]\npath = "arc"\ncentre = {list(map(float, centre))}\naxis = [0.0, 0.0, 1.0]\n'
                f'start = {list(map(float, start))}\nradius = {float(radius)!r}\nspeed = {speed!r}\n')
    return _on_arc(tmp_path, PAPER, "planar_2r.xml", conveyor, name)


def _arc(centre, radius, start, lam):
    c, s = np.cos(lam / radius), np.sin(lam / radius)
    e1 = np.asarray(start[:2], float)
    e2 = np.array([-e1[1], e1[0]])  # z x start
    p = np.asarray(centre[:2], float) + radius * (c * e1 + s * e2)
    return p, -s * e1 + c * e2, -(c * e1 + s * e2) / radius


def _eps_ref(centre, radius, start, lam, arm=ARM):
    p, t, k = _arc(centre, radius, start, lam)
    q = arm.ik(p)
    if not arm.in_gtl(q):
        return np.inf
    J = arm.jac(q)
    fl = np.linalg.solve(J, t)
    fll = np.linalg.solve(J, k - (arm.djac(q) @ fl) @ fl)
    h = arm.mass(q) @ fll + arm.coriolis(q, fl)
    tau = np.asarray(arm.tau)  # g = 0: the arm is horizontal
    return max(np.max(np.abs(fl) / np.asarray(arm.vel)), np.sqrt(np.max(np.abs(fll) / np.asarray(arm.acc))), np.sqrt(np.max(np.abs(h) / tau)))


#: q1's range for _q1_stop_layout: wider than a turn, too narrow for its circle's q1 with one shift.
Q1_STOP_RANGE = (-1.4 - 2 * np.pi, -0.5)


def _q1_stop_layout(tmp_path, angle=0.0, q_range=Q1_STOP_RANGE, centre=(1.2, 0.0), radius=0.5, q2_range=None):
    """The paper arm with q1 in q_range (None: unlimited) and q2 in q2_range (None: the paper's)
    on the whole circle about centre of radius [m], its start (lam = 0) at angle [rad] about the
    centre from +x."""
    q1 = 'limited="false"' if q_range is None else f'range="{float(q_range[0])!r} {float(q_range[1])!r}"'
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text().replace('range="-0.5235987755982988 3.665191429188092"', q1)
    if q2_range is not None:
        xml = xml.replace('range="0 2.5132741228718345"', f'range="{float(q2_range[0])!r} {float(q2_range[1])!r}"')
    (tmp_path / "arm.xml").write_text(xml)
    conveyor = (f'[conveyor]\npath = "arc"\ncentre = [{float(centre[0])!r}, {float(centre[1])!r}, 0.0]\naxis = [0.0, 0.0, 1.0]\n'
                f'start = [{float(np.cos(angle))!r}, {float(np.sin(angle))!r}, 0.0]\nradius = {float(radius)!r}\nspeed = 0.1\n')
    text = PAPER[: PAPER.index("[conveyor]")] + conveyor + '[ik]\nseed = [-0.5, 1.2]\n'
    (tmp_path / "l.toml").write_text(text.replace('mjcf = "robots/planar_2r.xml"', 'mjcf = "arm.xml"'))
    return dtl_jax.load_layout(tmp_path / "l.toml")


#: The circle about (0.3, 0) of radius 1.2 [m] (the base inside it: q1 gains a turn per lap) of
#: the lap tests below, and the paper arm with q1 unlimited for its eps (eps does not depend on q1).
LAP_R = 1.2
LAP_ARM = TwoLink(q_lo=(-np.pi, 0.0), q_hi=(np.pi, ARM.q_hi[1]))


def _lap_q1(phi):
    """The closed form's q1 [rad] (elbow branch, in (-pi, pi]) at circle angle phi of the lap circle."""
    p = np.array([0.3, 0.0]) + LAP_R * np.array([np.cos(phi), np.sin(phi)])
    return np.arctan2(p[1], p[0]) - np.arccos(np.linalg.norm(p) / 2)


def _lap_eps(phi):
    """The closed form's eps [s/m] at circle angle phi of the lap circle (start +x)."""
    return _eps_ref((0.3, 0.0, 0.0), LAP_R, (1.0, 0.0, 0.0), LAP_R * phi, LAP_ARM)


def _lap_gap(v, start, end):
    """The circle angles (a, b) between which eps > 1 / v, a bisected in the bracket ``start``,
    b in ``end`` (pairs of circle angles)."""
    g = lambda phi: _lap_eps(phi) - 1 / v  # noqa: E731
    return bisect(g, *start), bisect(g, *end)


@pytest.mark.parametrize("angle", [0.0, 1.5, -2.0])
def test_a_whole_circle_is_split_at_a_joint_stop_wherever_its_seam_is(tmp_path, angle):
    """The paper arm with q1's range [-1.4 - 2 pi, -0.5] (wider than a turn, too narrow for the
    circle's q1 with one shift) on the whole circle about (1.2, 0) of radius 0.5, its start
    turned by ``angle``: q1 = atan2(y, x) - acos(|p| / 2) runs from -1.49 to -0.42 rad, so shift
    0 fails where q1 > -0.5 and shift -1 where q1 < -1.4. Round the circle shift -1 holds the
    longest stretch, between the closed form's two roots of q1 = -1.4 the long way (2.689 m),
    kept whole; shift 0 the rest (0.452 m), wherever the seam is (split along the grid from the
    seam, the longest read 2.534, 2.547 and 2.375 m at these angles; left-greedy 1.677, 2.547 and
    1.620 m; joined across the seam, one full turn that no shift fits, a review found). Each
    reported interval's closed-form q1 fits one shift."""
    lay = _q1_stop_layout(tmp_path, angle)
    lo_q, hi_q = Q1_STOP_RANGE
    centre, r = (1.2, 0.0, 0.0), 0.5

    def q1(lam):  # at the layout's lam (its start turned by angle)
        p = _arc(centre, r, (1.0, 0.0, 0.0), lam + angle * r)[0]
        return np.arctan2(p[1], p[0]) - np.arccos(np.linalg.norm(p) / 2)

    a = bisect(lambda x: q1(x - angle * r) + 1.4, -1.5, -1.3)  # in the unturned numbers
    b = bisect(lambda x: q1(x - angle * r) + 1.4, -1.0, -0.9)
    assert abs(2 * np.pi * r - (b - a) - 2.689) < 1e-3
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.1)
    assert dtl == gtl  # vbar >= 0.1 m/s all round
    assert len(gtl) == 2
    np.testing.assert_allclose(sorted(y - x for x, y in gtl), [b - a, 2 * np.pi * r - (b - a)], atol=ROOT_TOL)
    # Each end is one of the two roots, round the circle.
    def apart(x, y):
        d = np.mod(x - y, 2 * np.pi * r)
        return min(d, 2 * np.pi * r - d)

    assert all(min(apart(x + angle * r, a), apart(x + angle * r, b)) < ROOT_TOL for iv in gtl for x in iv), gtl
    for x0, x1 in gtl:
        th = np.array([q1(x) for x in np.linspace(x0, x1, 2001)[1:-1]])
        assert any(np.all((th + 2 * np.pi * k >= lo_q) & (th + 2 * np.pi * k <= hi_q)) for k in (-1, 0)), (x0, x1)


def test_a_circle_round_which_a_joint_gains_a_turn_is_one_lap(tmp_path):
    """The paper arm on the circle about (0.3, 0) of r = 1.2 (the base inside it): q1 gains a turn
    per lap, and its range [1.1626, 7.7457] (a turn and 0.3 rad) holds one lap with one shift but
    not more. The GTL is one lap (2 pi r) and DTL(0.66) two intervals meeting at a joint stop,
    the circle less the closed form's gap, each fitting one shift of the closed form's q1 (one
    interval of 6.64 m through the lap's start fitted none, a review found). The DTL's piece is
    split by itself, not where the GTL's lap is cut: its stop lies elsewhere."""
    lo_q, hi_q = 1.1625568131471917, 7.745742120326778
    lay = _q1_stop_layout(tmp_path, 0.0, q_range=(lo_q, hi_q), centre=(0.3, 0.0), radius=1.2)
    r = 1.2

    def q1(lam):
        p = _arc((0.3, 0.0, 0.0), r, (1.0, 0.0, 0.0), lam)[0]
        return np.arctan2(p[1], p[0]) - np.arccos(np.linalg.norm(p) / 2)

    arm = TwoLink(q_lo=(-np.pi, 0.0), q_hi=(np.pi, ARM.q_hi[1]))  # (eps does not depend on q1)
    g = lambda x: _eps_ref((0.3, 0.0, 0.0), r, (1.0, 0.0, 0.0), x, arm) - 1 / 0.66  # noqa: E731
    gap = bisect(g, -3.6, -3.0), bisect(g, -3.0, -2.3)
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.66)
    assert len(gtl) == 1 and abs(gtl[0][1] - gtl[0][0] - 2 * np.pi * r) < 1e-9
    assert len(dtl) == 2 and dtl[0][1] == dtl[1][0], dtl
    # (ends to the refinement's bisection, 1e-9 m)
    np.testing.assert_allclose([dtl[0][0], dtl[1][1] - 2 * np.pi * r], gap[::-1], atol=1e-9)
    for x0, x1 in dtl:
        th = np.unwrap(np.array([q1(x) for x in np.linspace(x0, x1, 4001)[1:-1]]))
        assert any(np.all((th + 2 * np.pi * k >= lo_q) & (th + 2 * np.pi * k <= hi_q)) for k in range(-3, 4)), (x0, x1)


def test_a_circle_round_which_an_unlimited_joint_gains_a_turn_is_tracked_through_the_seam(tmp_path):
    """As above with q1 unlimited: the arm may track round and round, so the GTL is the whole
    circle and DTL(0.66) one interval, the circle less the closed form's gap of eps > 1 / 0.66
    (about (-3.394, -2.495)), from the gap's end through the seam to its start a lap on
    (6.641 m). With q2's range a turn wide (so the split is taken round the circle), q1's lap
    counted as a stop and cut that interval in two (0.38 and 6.26 m). q2 stays in (1.16, 2.21)
    rad round this circle: one shift of its range [-0.3, 2 pi]. (With q2's paper range no range
    is a turn wide and the split along the grid is used, as in every paper-arm arc test; it read
    the same cut before that.)"""
    lay = _q1_stop_layout(tmp_path, 0.0, q_range=None, centre=(0.3, 0.0), radius=1.2, q2_range=(-0.3, 2 * np.pi))
    r = 1.2
    arm = TwoLink(q_lo=(-np.pi, 0.0), q_hi=(np.pi, ARM.q_hi[1]))  # (eps does not depend on q1)
    g = lambda x: _eps_ref((0.3, 0.0, 0.0), r, (1.0, 0.0, 0.0), x, arm) - 1 / 0.66  # noqa: E731
    assert g(-3.6) < 0 < g(-3.0) and g(-2.3) < 0  # (one gap, about (-3.394, -2.495))
    g0, g1 = bisect(g, -3.6, -3.0), bisect(g, -3.0, -2.3)
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.66)
    assert gtl == [(-np.pi * r, np.pi * r)]
    assert len(dtl) == 1, dtl
    # Reported from the gap's end, through the seam, to its start a lap on (lam past pi r); ends
    # to the refinement's bisection (1e-9 m, as the tests above).
    np.testing.assert_allclose(dtl[0], (g1, g0 + 2 * np.pi * r), atol=1e-9)


def test_a_lap_of_a_joint_gaining_a_turn_is_cut_where_its_longest_stretch_starts_and_a_dtl_piece_one_shift_holds_is_whole(tmp_path):
    """As above with q1's range [-2 pi, 2 pi] (two turns): round and round the circle q1's
    continuous angle gains 2 pi a lap, and one shift holds it over at most two laps, longest from
    where q1 = 0 (then it rises to 4 pi two laps on): the closed form's root of q1 = 0 at circle
    angle 0.98415 rad. The GTL is one lap from there, wherever the seam is. DTL(0.66) is one
    interval, from the closed form's gap's end round to its start (6.641 m), through the GTL's
    cut: a DTL piece is split by itself, and one shift of the closed form's q1 holds it. (Split
    where the GTL is, DTL(0.66) read 2.97 + 3.68 m; with the lap cut at the seam, 0.38 + 6.26 m at
    start angle 0 and 5.52 + 1.12 m at 2.)"""
    r = LAP_R
    lo_q, hi_q = -2 * np.pi, 2 * np.pi
    q1 = _lap_q1
    root = bisect(q1, 0.9, 1.1)
    gap = _lap_gap(0.66, (np.pi + 0.1, 3.6), (3.6, 4.6))  # (about 3.455 and 4.204)
    for angle in (0.0, 2.0):
        lay = _q1_stop_layout(tmp_path, angle, q_range=(lo_q, hi_q), centre=(0.3, 0.0), radius=r)
        phase = lambda lam: np.mod(lam / r + angle, 2 * np.pi)  # noqa: E731
        gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.66)
        assert len(gtl) == 1 and abs(gtl[0][1] - gtl[0][0] - 2 * np.pi * r) < 1e-9
        assert len(dtl) == 1, (angle, dtl)
        # (ends to the refinement's bisection, 1e-9 rad; phases mod 2 pi)
        np.testing.assert_allclose(phase(gtl[0][0]), root, atol=1e-9)
        np.testing.assert_allclose([phase(dtl[0][0]), phase(dtl[0][1])], gap[::-1], atol=1e-9)
        assert dtl_jax.dtl_length(lay, speed=0.66) == pytest.approx(r * (2 * np.pi - (gap[1] - gap[0])), abs=1e-8)
        for x0, x1 in dtl:
            th = np.unwrap(np.array([q1(x / r + angle) for x in np.linspace(x0, x1, 4001)[1:-1]]))
            assert any(np.all((th + 2 * np.pi * k >= lo_q) & (th + 2 * np.pi * k <= hi_q)) for k in range(-3, 4)), (angle, x0, x1)


def test_a_dtl_piece_one_shift_holds_is_whole_across_the_gtls_lap_cut(tmp_path):
    """q1's range [0.6835, 0.6835 + 2 pi + 1] on the circle about (0.3, 0) of r = 1.2 (q1 gains
    a turn per lap): the GTL is one lap, cut at a range end; DTL(0.75) is the circle less the
    closed form's gap of eps > 1 / 0.75, one piece of 4.696385 m that one shift (k = 1) of the
    closed form's q1 holds, run through the GTL's cut: one interval at every start angle. (Split
    where the GTL is, it read 1.160108 + 3.536277 m; with the lap cut at the grid point of least
    vbar, a review found a 3.7-6.2 mm sliver and the rest, or one interval, as the angle turned.)"""
    r, v = LAP_R, 0.75
    lo_q, hi_q = 0.6835, 0.6835 + 2 * np.pi + 1.0
    q1 = _lap_q1
    gap = _lap_gap(v, (2.7, 3.0), (5.1, 5.4))
    assert _lap_eps(4.0) > 1 / v > _lap_eps(1.0)  # (one gap)
    th = np.unwrap([q1(x) for x in np.linspace(gap[1], gap[0] + 2 * np.pi, 20001)])
    assert np.all(th + 2 * np.pi >= lo_q) and np.all(th + 2 * np.pi <= hi_q)  # shift 1 holds the piece
    for angle in (0.0, 1.5, -2.5):
        lay = _q1_stop_layout(tmp_path, angle, q_range=(lo_q, hi_q), centre=(0.3, 0.0), radius=r)
        phase = lambda lam: np.mod(lam / r + angle, 2 * np.pi)  # noqa: E731
        gtl, dtl = dtl_jax.tracking.tracking_lines(lay, v)
        assert len(gtl) == 1 and abs(gtl[0][1] - gtl[0][0] - 2 * np.pi * r) < 1e-9
        assert len(dtl) == 1, (angle, dtl)
        # (ends to the refinement's bisection, 1e-9 rad; phases mod 2 pi)
        np.testing.assert_allclose([phase(dtl[0][0]), phase(dtl[0][1])], gap[::-1], atol=1e-9)
        # The GTL's cut (a range end) lies inside the piece, round the circle from its start.
        assert 1e-3 < np.mod(phase(gtl[0][0]) - gap[1], 2 * np.pi) < gap[0] + 2 * np.pi - gap[1] - 1e-3, (angle, gtl, dtl)


def test_a_range_end_in_the_cell_where_a_circles_dtl_piece_starts_ends_it_there(tmp_path):
    """As above (v = 0.75) with q1's range [lo, lo + 2 pi + 1], lo the closed form's continuous q1
    0.1 mm into the DTL piece (its least, at the piece's start; the range holds the rest): the
    piece starts where q1 = lo, in the cell where P changes, bisected within its shifts (the
    0.1 mm sliver before it is left out), at start angles 0 and -2 (there the grid's first cut is
    that cell: round the circle, the rolled grid's last cell, ``ik.RangeStops.rise_lo``)."""
    r, v = LAP_R, 0.75
    q1 = _lap_q1
    gap = _lap_gap(v, (2.7, 3.0), (5.1, 5.4))
    ph = np.linspace(gap[1], gap[0] + 2 * np.pi, 40001)
    th = np.unwrap([q1(x) for x in ph])
    assert np.argmin(th) == 0 and np.ptp(th) < 2 * np.pi + 1 - 1e-3  # least at the start; the range holds the rest
    start = gap[1] + 1e-4 / r
    lo = float(q1(start) - 2 * np.pi * np.round((q1(start) - th[0]) / (2 * np.pi)))  # (on th's branch of turns)
    for angle in (0.0, -2.0):
        (tmp_path / str(angle)).mkdir()
        lay = _q1_stop_layout(tmp_path / str(angle), angle, q_range=(lo, lo + 2 * np.pi + 1.0), centre=(0.3, 0.0), radius=r)
        phase = lambda lam: np.mod(lam / r + angle, 2 * np.pi)  # noqa: E731
        dtl = dtl_jax.dynamic_tracking_line(lay, v)
        assert len(dtl) == 1, (angle, dtl)
        # (ends to the refinement's bisection, 1e-9 rad; phases mod 2 pi)
        np.testing.assert_allclose([phase(dtl[0][0]), phase(dtl[0][1])], [start, gap[0]], atol=1e-9)



def test_a_dtl_piece_before_the_gtls_lap_cut_is_in_the_gtls_numbers_where_the_dtl_misses_the_seam(tmp_path):
    """As above (v = 0.75) with q1's range [lo, lo + 2 pi + 1], lo the closed form's q1 0.1 rad
    into the gap of eps > 1 / v, so the GTL's lap is cut there, and the seam 0.5 rad into the gap:
    going round from the seam, the DTL's one piece lies before the GTL's cut, in the GTL's piece
    joined across the seam. It is reported in the GTL's numbers, within its one interval, by the
    query and by tracking_region. (Joined by the DTL's own seam flag, cut where the DTL misses
    the seam, the GTL read (3.2899, 10.8297) m and the DTL (-1.5265, 3.1699) m outside it: a
    review found the same on a 6R on a turntable.)"""
    r, v = LAP_R, 0.75
    gap = _lap_gap(v, (2.7, 3.0), (5.1, 5.4))
    cut, angle = gap[0] + 0.1, gap[0] + 0.5 - np.pi  # (the seam is at angle + pi)
    th = np.unwrap([_lap_q1(x) for x in np.linspace(cut, cut + 2 * np.pi, 40001)])
    assert np.argmin(th) == 0 and np.ptp(th) < 2 * np.pi + 1 - 1e-3  # one shift holds a lap from the cut
    lay = _q1_stop_layout(tmp_path, angle, q_range=(float(th[0]), float(th[0]) + 2 * np.pi + 1.0), centre=(0.3, 0.0), radius=r)
    phase = lambda lam: np.mod(lam / r + angle, 2 * np.pi)  # noqa: E731
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, v)
    (g0, g1), = gtl
    (d0, d1), = dtl
    # (ends to the refinement's bisection, 1e-9 rad; phases mod 2 pi)
    np.testing.assert_allclose([phase(g0), g1 - g0], [cut, 2 * np.pi * r], atol=1e-9)
    np.testing.assert_allclose([phase(d0), phase(d1)], gap[::-1], atol=1e-9)
    assert g0 < d0 < d1 < g1, (gtl, dtl)
    assert dtl_jax.dynamic_tracking_line(lay, v) == dtl
    reg = dtl_jax.tracking_region(lay, [r - 0.1, r], v)
    np.testing.assert_allclose(reg.intervals[1], dtl, atol=1e-9)

@pytest.mark.parametrize("centre, radius", [((0.3, 1.2, 0.0), 0.5), ((0.0, 0.0, 0.0), 1.5), ((1.5, 0.0, 0.0), 1.0)],
                         ids=["inside", "concentric", "leaves-the-workspace"])
def test_vbar_on_arcs_matches_the_closed_form(tmp_path, centre, radius):
    lay = _arc_layout(tmp_path, centre, radius)
    lam = np.linspace(-np.pi * radius, np.pi * radius, 301)[1:-1]
    prof = dtl_jax.speed_profile(lay, lam)
    ref = np.array([_eps_ref(centre, radius, (1.0, 0.0, 0.0), x) for x in lam])
    inside = np.isfinite(ref)
    assert inside.any()
    # GTL membership agrees except within a grid step of its ends.
    differ = np.flatnonzero(prof.in_gtl != inside)
    assert differ.size <= 2, lam[differ]
    both = prof.in_gtl & inside
    np.testing.assert_allclose(prof.eps[both], ref[both], rtol=VBAR_RTOL)
    if radius == 1.5:  # concentric: the arm turns rigidly, eps is the same wherever q1 is in range
        np.testing.assert_allclose(prof.eps[both], prof.eps[both][0], rtol=1e-9)


def test_dtl_ends_on_an_arc_leaving_the_workspace(tmp_path):
    centre, radius, v = (1.5, 0.0, 0.0), 1.0, 0.4
    lay = _arc_layout(tmp_path, centre, radius, speed=v)
    dtl = dtl_jax.dynamic_tracking_line(lay)
    lam = np.linspace(-np.pi * radius, np.pi * radius, 4001)
    ok = np.array([_eps_ref(centre, radius, (1.0, 0.0, 0.0), x) <= 1 / v for x in lam])
    edges = np.flatnonzero(np.diff(ok.astype(int)))
    f = lambda x: (_eps_ref(centre, radius, (1.0, 0.0, 0.0), x) if np.isfinite(_eps_ref(centre, radius, (1.0, 0.0, 0.0), x)) else 1e9) - 1 / v  # noqa: E731
    roots = [bisect(f, lam[i], lam[i + 1]) for i in edges]
    ref = list(zip(roots[0::2], roots[1::2]))
    assert len(dtl) == len(ref) and len(ref) >= 1
    np.testing.assert_allclose(np.asarray(dtl), np.asarray(ref), atol=ROOT_TOL)


def test_a_large_arc_tangent_to_a_line_approaches_its_vbar(tmp_path):
    """The arc through (0, 1.3) with tangent +x there: centre (0, 1.3 + r), start -y. Its curvature
    term J^-1 p_lamlam is O(1/r): the difference from the line's vbar falls tenfold per decade."""
    lam = np.linspace(-1.0, 1.0, 41)
    line = dtl_jax.speed_profile(dtl_jax.load_layout(LAYOUTS / "paper_2link.toml"), lam)
    errs = []
    for r in (1e2, 1e3, 1e4):
        arc = dtl_jax.speed_profile(_arc_layout(tmp_path, (0.0, 1.3 + r, 0.0), r, start=(0.0, -1.0, 0.0), name=f"r{r:g}.toml"), lam)
        assert np.array_equal(arc.in_gtl, line.in_gtl)
        errs.append(np.max(np.abs(arc.vbar - line.vbar)[line.in_gtl] / line.vbar[line.in_gtl]))
    assert errs[0] > 1e-4  # the curvature shows at r = 100 m
    for a, b in zip(errs, errs[1:]):
        assert 6 < a / b < 15, errs


BAD = [
    ("radius = 0.5", "radius = 0.0", "conveyor.radius", "positive"),
    ("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 2.0]", "conveyor.axis", "unit vector"),
    ("start = [1.0, 0.0, 0.0]", "start = [0.0, 0.6, 0.8]", "conveyor.start", "perpendicular to conveyor.axis"),
    ("radius = 0.5", "radius = 0.5\noffset = 1.0", "conveyor.offset", "belongs to the other path kind"),
    ('path = "arc"', 'path = "spline"', "conveyor.path", '"line" or "arc"'),
    ("centre = [0.3, 1.2, 0.0]", "centre = [0.3, 1e17, 0.0]", "conveyor.centre", "at most 200000 m"),
    ("radius = 0.5", "radius = 1e17", "conveyor.radius", "at most 200000 m"),
    # An arc out of the planar arm's held plane (x, y): its z motion would go untracked.
    ("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 1.0, 0.0]", "conveyor.axis", "the arc moves the part along z, which robot.task = ['x', 'y'] does not hold"),
]


@pytest.mark.parametrize("old, new, key, words", BAD, ids=[b[2] for b in BAD])
def test_bad_arcs_raise_layout_errors(tmp_path, old, new, key, words):
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    text = lay.source.read_text().replace(old, new)
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(dtl_jax.LayoutError) as exc:
        dtl_jax.load_layout(tmp_path / "bad.toml")
    assert exc.value.key == key and words in str(exc.value), str(exc.value)


def test_arc_layouts_save_and_load_back_equal(tmp_path):
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    back = dtl_jax.load_layout(dtl_jax.save_layout(lay, tmp_path / "saved.toml"))
    assert back == lay
    assert lay.conveyor.tool_turns is True


@pytest.mark.xdist_group("arc-placement")  # its optimise shares the arc searches' program (2 starts)
def test_what_takes_lines_only_says_so_and_the_cli_profiles_an_arc(tmp_path, capsys):
    import json

    from dtl_jax import cli

    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    assert cli.main(["dtl", str(lay.source)]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["dtl"], dtl_jax.dynamic_tracking_line(lay), atol=1e-12)
    assert cli.main(["profile", str(lay.source), "--out", str(tmp_path / "p.png"), "--points", "64", "--json", str(tmp_path / "p.json")]) == 0
    assert (tmp_path / "p.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "p.json").read_text())
    assert data["radius"] == 0.5 and "offset" not in data  # (it wrote "offset": null)
    # The whole circle is the GTL here: the profile spans one turn, not 6 % more (which drew
    # the points past the seam a second time).
    assert data["gtl"] == [[-np.pi * 0.5, np.pi * 0.5]] and data["lam"][-1] - data["lam"][0] <= 2 * np.pi * 0.5 + 1e-12
    # The default lam: every circle once, +-pi r of the largest (it was +-pi r of the layout's
    # 0.5 m circle: 0.7 m's covered to 71 %).
    assert cli.main(["contour", str(lay.source), "--out", str(tmp_path / "m.png"), "--offsets", "0.3:0.7:5", "--npz", str(tmp_path / "m.npz")]) == 0
    assert (tmp_path / "m.png").stat().st_size > 10_000
    np.testing.assert_allclose(np.load(tmp_path / "m.npz")["lam"][[0, -1]], [-np.pi * 0.7, np.pi * 0.7], rtol=1e-12)
    assert cli.main(["optimise", str(lay.source), "--starts", "2", "--steps", "2", "--out", str(tmp_path / "best.toml"), "--figure", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").stat().st_size > 20_000
    best = dtl_jax.load_layout(tmp_path / "best.toml")
    assert best.conveyor.path == "arc"
    # The description says the conveyor moved, and where to (it kept the input's words only).
    assert best.description.startswith(lay.description + "; conveyor placed by dtl-jax optimise (centre_u ")
    assert f"radius {best.conveyor.radius:.6g} m" in best.description
    capsys.readouterr()
    # --offset is a line's: on an arc it is refused, naming the flag (not a key the file lacks).
    assert cli.main(["dtl", str(lay.source), "--offset", "0.2"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtl-jax: error: --offset: ") and "arc conveyor, which has no offset" in err and "Traceback" not in err, err
    # draw shows the arc: the drawn tool is on the arc at the DTL's ends and middle.
    assert cli.main(["draw", str(lay.source), "--out", str(tmp_path / "c.png")]) == 0
    from dtl_jax.plots import cell_geometry

    geo = cell_geometry(lay)
    for lam, chain in zip(geo["lam"], geo["chains"]):
        p, _, _ = _arc((0.3, 1.2, 0.0), 0.5, (1.0, 0.0, 0.0), lam)
        np.testing.assert_allclose(chain[-1][:2], p, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(geo["belt"][:, :2] - [0.3, 1.2], axis=1), 0.5, atol=1e-12)


SCARA = (LAYOUTS / "scara_conveyor.toml").read_text()


def _turntable(tmp_path, turns: bool, name, radius=0.12):
    """The SCARA over a turntable: centre 0.45 m out at the belt's height, radius 0.12 m."""
    conveyor = ('[conveyor]\npath = "arc"\ncentre = [0.45, 0.0, 0.25]\naxis = [0.0, 0.0, 1.0]\nstart = [1.0, 0.0, 0.0]\n'
                f'radius = {radius!r}\nspeed = 0.3\ntool_turns = {str(turns).lower()}\n')
    return _on_arc(tmp_path, SCARA, "scara_cobra600.xml", conveyor, name)


def _newton_c(m, d, site, p, R0, q, rows):
    """MuJoCo C Newton on [site position - p; rotation error] (held rows), to 1e-14."""
    import mujoco

    for _ in range(50):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        E = d.site_xmat[site].reshape(3, 3) @ R0.T
        rot = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        r = np.concatenate([d.site_xpos[site] - p, rot])[rows]
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, site)
        q = q - np.linalg.solve(np.vstack([jp, jr])[rows], r)
        if np.linalg.norm(r) < 1e-14:
            break
    return q


@pytest.mark.parametrize("turns", [True, False], ids=["tool-turns", "tool-fixed"])
def test_scara_on_a_turntable_against_mujoco_c_differences(tmp_path, turns):
    """f_lam, f_lamlam from central differences of MuJoCo C Newton solutions along the arc (steps
    h = 1e-3 and h/2, Richardson: truncation O(h^4 / r^5) ~ 1e-9, rounding 1e-14 / h^2 = 1e-8 on
    f_lamlam), with the tool's target orientation turning about the axis (R(lam) = Rz(lam / r)
    R0) or fixed."""
    import mujoco

    lay = _turntable(tmp_path, turns, f"tt{turns}.toml")
    rob = lay.robot
    m, d = rob.mj_model, mujoco.MjData(rob.mj_model)
    r = 0.12
    lam = np.linspace(-0.15, 0.15, 11)  # +-1.25 rad of the table: inside the joint ranges
    prof = dtl_jax.speed_profile(lay, lam)
    assert prof.in_gtl.all()
    from dtl_jax.speed import tool_rotation

    R0 = tool_rotation(lay)
    rows = list(rob.task_rows)
    H = 1e-3

    def solve(x, q):
        t = x / r
        p = np.array([0.45 + r * np.cos(t), r * np.sin(t), 0.25])
        Rz = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]]) if turns else np.eye(3)
        return _newton_c(m, d, rob.site_id, p, Rz @ R0, q, rows)

    for i, x in enumerate(lam):
        q0 = solve(x, prof.q[i])
        np.testing.assert_allclose(q0, prof.q[i], atol=1e-10)
        d1, d2 = [], []
        for h in (H, H / 2):
            qp, qm = solve(x + h, q0), solve(x - h, q0)
            d1.append((qp - qm) / (2 * h))
            d2.append((qp - 2 * q0 + qm) / h**2)
        np.testing.assert_allclose(prof.f_lam[i], (4 * d1[1] - d1[0]) / 3, atol=1e-8)
        np.testing.assert_allclose(prof.f_lamlam[i], (4 * d2[1] - d2[0]) / 3, atol=1e-6)
    if turns:
        # The wrist turns with the table: the tool's yaw rate is 1/r more than with it fixed.
        fixed = dtl_jax.speed_profile(_turntable(tmp_path, False, "fixed.toml"), lam)
        yaw_rate = prof.f_lam.sum(axis=1) - prof.f_lam[:, 2]  # J1 + J2 + J4 (J3 is the quill)
        yaw_fixed = fixed.f_lam.sum(axis=1) - fixed.f_lam[:, 2]
        np.testing.assert_allclose(yaw_rate - yaw_fixed, 1 / r, rtol=1e-9)


def test_contour_map_over_radii_is_each_arcs_profile_and_the_closed_form(tmp_path):
    """sweep/contour_map on an arc conveyor: the offset axis is the radius (origins: centres)."""
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    radii = np.array([0.4, 0.5, 0.6])
    lam = np.linspace(-1.2, 1.2, 97)
    cm = dtl_jax.contour_map(lay, radii, lam, progress=False)
    assert cm.vbar.shape == (3, 97)
    for i, r in enumerate(radii):
        prof = dtl_jax.speed_profile(_arc_layout(tmp_path, (0.3, 1.2, 0.0), r, name=f"c{i}.toml"), lam)
        np.testing.assert_array_equal(cm.in_gtl[i], prof.in_gtl)
        np.testing.assert_allclose(cm.eps[i][prof.in_gtl], prof.eps[prof.in_gtl], rtol=1e-12)
        ref = np.array([_eps_ref((0.3, 1.2, 0.0), r, (1.0, 0.0, 0.0), x) for x in lam])
        both = cm.in_gtl[i] & np.isfinite(ref)
        np.testing.assert_allclose(cm.eps[i][both], ref[both], rtol=VBAR_RTOL)
    with pytest.raises(ValueError, match="radii must be > 0"):
        dtl_jax.contour_map(lay, [0.0, 0.5], lam, progress=False)
    with pytest.raises(ValueError, match="directions: an arc conveyor has none"):
        dtl_jax.sweep(lay, directions=[[1.0, 0.0, 0.0]], lam=lam, progress=False)


def test_a_stretch_across_the_seam_of_the_circle_is_one_interval(tmp_path):
    """Concentric with the base at r = 1.5 the paper arm reaches the polar angles q1 + q2/2 (q2 =
    arccos(1/8) on this circle) for q1 in its range [-pi/6, 7pi/6]: one stretch of 240 degrees
    through the angle pi, which lam in [-pi r, pi r] cuts in two: reported as one."""
    r = 1.5
    lay = _arc_layout(tmp_path, (0.0, 0.0, 0.0), r)
    q2 = np.arccos((r**2 - 2) / 2)
    gtl = dtl_jax.geometric_tracking_line(lay)
    np.testing.assert_allclose(gtl, [(r * (-np.pi / 6 + q2 / 2), r * (7 * np.pi / 6 + q2 / 2))], atol=ROOT_TOL)
    assert gtl[0][1] > np.pi * r
    assert abs(dtl_jax.dtl_length(lay.with_speed(1e-3)) - r * 4 * np.pi / 3) < 1e-8


def test_the_seam_joins_only_one_configuration_on_one_branch(tmp_path):
    """``ik.range_stops``'s seam flag on the concentric r = 1.5 circle (its GTL runs through the
    seam, above): the grid's two ends are one point, reached by the walk's two ends on one
    branch (their q agree to rounding), so they join; with the last point's q moved 0.01 rad
    (another configuration there: a cuspidal arm's other branch of the same det J sign) or its
    det J sign flipped (the other elbow), they do not."""
    import jax.numpy as jnp

    from dtl_jax import ik, speed

    lay = _arc_layout(tmp_path, (0.0, 0.0, 0.0), 1.5)
    lam = jnp.linspace(-np.pi * 1.5, np.pi * 1.5, 256)
    states, _ = speed.evaluate_line(lay.robot, speed.limits_of(lay, jnp.float64), speed.line_of(lay, jnp.float64), lam,
                                    jnp.asarray(speed.seed_of(lay, lay.robot)), entries=False)
    assert bool(states.valid[0]) and bool(states.valid[-1])
    assert float(np.max(np.abs(np.asarray(states.q[0] - states.q[-1])))) < 1e-12
    assert bool(ik.range_stops(lay.robot, states).seam)
    moved = states._replace(q=states.q.at[-1, 1].add(0.01))
    assert not bool(ik.range_stops(lay.robot, moved).seam)
    assert bool(ik.range_stops(lay.robot, states._replace(q=states.q.at[-1, 1].add(0.5 * ik.SEAM_Q_TOL))).seam)
    flipped = states._replace(sign=states.sign.at[-1].multiply(-1))
    assert not bool(ik.range_stops(lay.robot, flipped).seam)


#: The arc placement tests' variables and batch: every call evaluates ARC_BATCH placements, so
#: the two gradient tests share one compiled program (and the searches theirs: 2 starts).
ARC_VARY = ("centre_u", "centre_v", "radius", "angle")
ARC_BATCH = 18


@pytest.mark.xdist_group("arc-placement")
def test_placement_gradient_on_an_arc_against_central_differences(tmp_path):
    """d(DTL length)/d(centre_u, centre_v, radius, angle) on an arc, by the implicit function theorem at
    its roots (placement_objective), against central differences of the objective (h = 1e-5:
    truncation ~1e-10, the roots bisected to ~1e-12 m: ~1e-7 after dividing by 2h)."""
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5, speed=0.4)
    f = dtl_jax.placement_objective(lay, vary=ARC_VARY)
    theta = np.array([[0.0, 0.0, 0.5, 0.0], [0.05, -0.1, 0.45, 0.3]])
    H = 1e-5
    g, (fd,), ev, blocks = central_differences(f, theta, (H,), rows=ARC_BATCH)
    at = [b.start for b in blocks]  # the rows of theta
    assert np.all(ev.length[at] > 0.5) and np.all(np.isfinite(ev.gradient))
    # The objective is the same DTL that dynamic_tracking_line finds (coarser grid, same roots).
    from dtl_jax.optimise import placement_layout

    for i in range(2):
        moved = placement_layout(lay, dict(zip(ARC_VARY, theta[i])))
        np.testing.assert_allclose(ev.length[at[i]], dtl_jax.dtl_length(moved), atol=1e-9)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(g[:, 2]) > 0.1)  # the radius matters
    # The horizontal arm, the tool not held in rotation: turning the start only relabels lam.
    np.testing.assert_allclose(g[:, 3], 0.0, atol=1e-6)
    np.testing.assert_allclose(ev.length[0], f(np.repeat([[0.0, 0.0, 0.5, 0.7]], ARC_BATCH, axis=0)).length[0], atol=1e-9)


_arc_placements = st.lists(st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.04, 3.0), st.floats(-np.pi, np.pi)),
                           min_size=ARC_BATCH, max_size=ARC_BATCH)


@pytest.mark.xdist_group("arc-placement")
@settings(max_examples=3, deadline=None, derandomize=True)
@given(theta=_arc_placements)
def test_the_search_measures_each_arc_placement_as_the_query_does(tmp_path_factory, theta):
    """At arc placements drawn over the default bounds (centre moved +-2 m, radius 0.04-3 m, any
    start angle), the search's DTL(0.4) total and longest interval (its 512 points over each
    whole circle, pieces joined through the seam) equal the query's on its own grid and range
    (both bisected to ~1e-12 m), but where the query has a piece or a gap within two search cells
    (2 pi r / 511) of its size, which the search's grid can miss (at r = 2.25 m, a piece of
    8.9 mm on 27.7 mm cells: hypothesis found it). Most placements compare. Of 18 such
    placements one crossed the seam, where the longest read short before."""
    from dtl_jax.optimise import SEARCH_GRID, placement_layout

    lay = _arc_layout(tmp_path_factory.mktemp("arc"), (0.3, 1.2, 0.0), 0.5, speed=0.4)
    theta = np.array(theta)
    ev = dtl_jax.placement_objective(lay, vary=ARC_VARY, objective="longest")(theta, speed=0.4)
    compared = 0
    for t, longest, total in zip(theta, ev.longest, ev.length):
        dtl = dtl_jax.dynamic_tracking_line(placement_layout(lay, dict(zip(ARC_VARY, t))))
        cell = 2 * np.pi * t[2] / (SEARCH_GRID - 1)
        sizes = [b - a for a, b in dtl] + [c - b for (_, b), (c, _) in zip(dtl, dtl[1:])]
        if any(x < 2 * cell for x in sizes):
            continue
        compared += 1
        np.testing.assert_allclose([longest, total], [max((b - a for a, b in dtl), default=0.0), sum(b - a for a, b in dtl)], atol=1e-9, err_msg=str(t))
    assert compared >= len(theta) // 2


@pytest.mark.xdist_group("arc-placement")
def test_the_search_joins_a_stretch_through_the_seam_as_the_query_does(tmp_path):
    """The 1 m circle whose stretch within reach runs across lam = pi r (as above): the search
    grids the whole circle [-pi r, pi r], where its GTL and DTL(0.4) come in two pieces, one at
    each end of the grid. Its objectives join them as the query does: the longest interval is
    the DTL's one interval (it read half of it, 0.8908 m against the query's 1.6640 m, a review
    found), with the gradient of central differences (h = 1e-5, as above); a window through the
    seam scores between the exact speeds (bisected on the query's DTL) of windows one search
    cell longer and of the window itself (the grid's window is a whole number of cells, at most
    one more than the window: every one of its points is in the DTL at the first speed), and a
    window longer than either piece fits (1.0 m read 0.133 m/s, 1.5 m 0)."""
    from dtl_jax.optimise import SEARCH_GRID, _window_speed

    lay = _arc_layout(tmp_path, (0.0, 2.3, 0.0), 1.0, start=(0.0, 1.0, 0.0), speed=0.4, name="seam.toml")
    dtl = dtl_jax.dynamic_tracking_line(lay)
    assert len(dtl) == 1 and dtl[0][0] < np.pi < dtl[0][1]
    theta = np.array([[0.0, 0.0, 1.0, 0.0]])
    H = 1e-5
    f = dtl_jax.placement_objective(lay, vary=ARC_VARY, objective="longest")
    g, (fd,), ev, _ = central_differences(f, theta, (H,), rows=ARC_BATCH)
    np.testing.assert_allclose([ev.longest[0], ev.length[0]], dtl[0][1] - dtl[0][0], atol=1e-9)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)
    assert abs(g[0, 2]) > 0.1
    cell = 2 * np.pi * 1.0 / (SEARCH_GRID - 1)
    f = dtl_jax.placement_objective(lay, vary=ARC_VARY)
    for w in (1.0, 1.5):
        g, (fd,), ev, _ = central_differences(f, theta, (H,), rows=ARC_BATCH, window=w)
        lo, hi = (_window_speed(lay, x, 1e-7, 0.0, 0.0) for x in (w + cell, w))
        assert lo * (1 - 1e-6) <= ev.window_speed[0] <= hi * (1 + 1e-6), (w, lo, ev.window_speed[0], hi)
        assert ev.window_speed[0] > 0.44  # (the exact speeds: 0.540 and 0.452)
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_the_search_does_not_join_through_the_seam_past_a_joint_stop(tmp_path):
    """The q1 stop's circle (above): the GTL's two pieces take different shifts of q1, so the
    search's longest interval is the longer piece (2.689 m through the seam), not the whole
    circle, and a window longer than either piece does not fit (joined, they read 2 pi r =
    3.14 m); the longest does not change as the start angle turns (its derivative 0: split along
    the grid from the seam it was -0.5, a review found)."""
    lay = _q1_stop_layout(tmp_path)
    gtl = dtl_jax.geometric_tracking_line(lay)
    assert len(gtl) == 2 and abs(max(b - a for a, b in gtl) - 2.689) < 1e-3
    # (One program for every call: radius and angle varied, three start angles.)
    f = dtl_jax.placement_objective(lay, vary=("radius", "angle"), objective="longest")
    theta = [[0.5, 0.0], [0.5, 1.5], [0.5, -2.0]]
    ev = f(theta, speed=0.1)
    np.testing.assert_allclose(ev.longest, max(b - a for a, b in gtl), atol=1e-9)
    np.testing.assert_allclose(ev.length, np.pi, atol=1e-9)
    np.testing.assert_allclose(ev.gradient[:, 1], 0.0, atol=1e-9)  # d longest / d angle
    longer = max(b - a for a, b in gtl) + 0.05
    assert np.all(f(theta, window=longer).window_speed == 0.0)
    assert np.all(f(theta, window=longer - 0.1).window_speed > 0.1)


@pytest.mark.xdist_group("arc-placement")
def test_a_window_longer_than_the_circle_does_not_fit(tmp_path):
    """The paper arm reaches the whole circle of r = 0.3 m about (0, 1.3) (1.885 m long): the
    search finds a window of 1.8 m on it, but none of 1.9 or 5 m, as the query's DTL (one
    interval, the circle) has none (they read 0.329 m/s, the window clipped to the circle, a
    review found)."""
    from dtl_jax.optimise import _window_speed

    lay = _arc_layout(tmp_path, (0.0, 1.3, 0.0), 0.3, speed=0.5, name="small.toml")
    assert dtl_jax.geometric_tracking_line(lay) == [(-np.pi * 0.3, np.pi * 0.3)]
    f = dtl_jax.placement_objective(lay, vary=ARC_VARY)
    theta = np.repeat([[0.0, 0.0, 0.3, 0.0]], ARC_BATCH, axis=0)
    assert f(theta, window=1.8).window_speed[0] > 0.3
    for w in (1.9, 5.0):
        assert f(theta, window=w).window_speed[0] == 0.0 and _window_speed(lay, w, 1e-6, 0.0, 0.0) == 0.0


def test_a_whole_circle_grid_is_closed_to_its_dtypes_rounding():
    """``ik.closed_grid`` on the natural whole-circle grid linspace(-pi r, pi r): in float32 it
    spans up to an ulp short of 2 pi r (at r = 0.982 m), which a tolerance of 1e-9 (rounded away
    in float32) read as a partial arc, so nothing was joined through the seam (line_measures'
    longest 0.871 m against the query's 1.620 m, a review found). Not closed a cell short."""
    import jax
    import jax.numpy as jnp

    from dtl_jax.ik import Arc
    from dtl_jax.ik import closed_grid as _closed

    with jax.enable_x64(False):
        for r in np.linspace(0.1, 3.0, 300):
            lam = jnp.linspace(-np.pi * r, np.pi * r, 512, dtype=jnp.float32)
            arc = Arc(jnp.zeros(3), jnp.array([0.0, 0.0, 1.0]), jnp.array([1.0, 0.0, 0.0]), jnp.float32(r), jnp.eye(3), jnp.float32(0.0))
            assert bool(_closed(arc, lam)), r
            assert not bool(_closed(arc, lam[:-1]))


@pytest.mark.xdist_group("arc-placement")
def test_optimise_placement_on_an_arc_lengthens_the_dtl(tmp_path):
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5, speed=0.4)
    before = dtl_jax.dtl_length(lay)
    res = dtl_jax.optimise_placement(lay, starts=2, steps=15, progress=False)
    assert res.vary == ("centre_u", "centre_v", "radius") and res.layout.conveyor.path == "arc"
    assert res.dtl_length > before + 0.05
    np.testing.assert_allclose(res.dtl_length, dtl_jax.dtl_length(res.layout), atol=1e-9)


@pytest.mark.xdist_group("arc-placement")
def test_max_line_speed_on_an_arc(tmp_path):
    """The highest speed with a 0.5 m window over arc placements: exact (bisected) at the best
    placement, and at least the layout's own placement's."""
    from dtl_jax.optimise import placement_layout

    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5, speed=0.4)
    res = dtl_jax.max_line_speed(lay, 0.5, starts=2, steps=10, progress=False)
    assert res.layout.conveyor.path == "arc" and res.speed > 0

    def has(layout, v):
        return any(b - a >= 0.5 for a, b in dtl_jax.dynamic_tracking_line(layout, v))

    best = placement_layout(lay, res.params)
    assert has(best, res.speed) and not has(best, res.speed * (1 + 1e-4))
    own = 0.0  # the layout's own placement, by bisection on a coarse ladder
    for v in np.linspace(0.05, 3.0, 60):
        if has(lay, v):
            own = v
    assert res.speed >= own


@pytest.mark.xdist_group("arc-region")  # one worker: the region and map programs compiled once
def test_tracking_region_over_radii_is_each_arcs_dtl_and_draws(tmp_path):
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5, speed=0.4)
    radii = np.array([0.3, 0.5, 0.7])
    reg = dtl_jax.tracking_region(lay, radii, 0.4)
    for i, r in enumerate(radii):
        ref = dtl_jax.dynamic_tracking_line(_arc_layout(tmp_path, (0.3, 1.2, 0.0), r, speed=0.4, name=f"tr{i}.toml"))
        assert len(reg.intervals[i]) == len(ref)
        np.testing.assert_allclose(reg.intervals[i], ref, atol=1e-9)
        np.testing.assert_allclose(reg.length[i], sum(b - a for a, b in ref), atol=1e-9)
    np.testing.assert_allclose(reg.area, np.trapezoid(reg.length, radii), rtol=1e-12)
    cm = dtl_jax.contour_map(lay, radii, np.linspace(-2.2, 2.2, 65), progress=False)
    assert cm.path == "arc"  # plot_contour draws each circle once (lam within +-pi r)
    dtl_jax.save_figure(dtl_jax.plot_contour(cm), tmp_path / "contour.png")
    fig = dtl_jax.plot_regions(lay, cm, [reg])
    dtl_jax.save_figure(fig, tmp_path / "regions.png")
    assert (tmp_path / "regions.png").stat().st_size > 20_000
    # workspace_points on an arc: in its plane from the centre; the first joint (at the origin)
    # is 1.237 m from the centre (0.3, 1.2), so the reachable set (radius 2) spans it.
    ws = dtl_jax.plots.workspace_points(lay, samples=2000)
    assert np.max(np.linalg.norm(ws + [0.3, 1.2], axis=1)) <= 2.0 + 1e-9


@pytest.mark.xdist_group("arc-region")  # one worker: the region and map programs compiled once
def test_regions_on_a_far_arc_are_drawn_from_the_first_joint(tmp_path):
    """A 1 km arc past the paper arm (centre (0, 1001.3), its point at lam = 0 at (0, 1.3), like
    the paper's line): plot_regions measures from the first joint (``plots.FAR_CENTRE_REACHES``),
    so its ticks read the view's own numbers, not 1000.3 m with a "+1e3" offset text (as
    plot_cell, tests/test_cell.py); the workspace and the region are in those coordinates. The
    same shapes as the test above (3 radii, 65 lam): its programs."""
    from dtl_jax.plots import _arc_xy, workspace_points

    lay = _arc_layout(tmp_path, (0.0, 1001.3, 0.0), 1000.0, start=(0.0, -1.0, 0.0), speed=0.4)
    radii = np.array([999.9, 1000.0, 1000.1])
    reg = dtl_jax.tracking_region(lay, radii, 0.4)
    assert reg.area > 0
    cm = dtl_jax.contour_map(lay, radii, np.linspace(-2.2, 2.2, 65), progress=False)
    # From the first joint (the origin) along start (0, -1) and axis x start (1, 0).
    np.testing.assert_allclose(_arc_xy(lay, 0.0), (-1.3, 0.0), atol=1e-9)
    np.testing.assert_allclose(_arc_xy(lay, 1000.0 * np.pi / 2), (-1001.3, 1000.0), atol=1e-9)  # world (1000, 1001.3)
    assert np.max(np.linalg.norm(workspace_points(lay, samples=2000), axis=1)) <= 2.0 + 1e-9
    for ax in drawn_axes(dtl_jax.plot_regions(lay, cm, [reg]), 5.0):
        assert ax.get_xlabel().startswith("from the first joint along start")


#: Surrogate gradients on an arc against central differences: the objective is a max over grid
#: points at lam = r * half, smooth between kinks (the best point switching); steps h and 2h
#: must agree (no kink within them) and the gradient must match, to truncation ~h^2 f''' ~1e-9
#: plus the Newton/minimiser's rounding ~1e-12 / h: 2e-7 as the UR5e's.
ARC_SURROGATE_FD_TOL = 2e-7


@pytest.mark.xdist_group("arc-placement")
def test_arc_surrogate_gradient_includes_the_grid_moving_with_the_radius(tmp_path):
    """Where DTL(v) is empty the search follows the surrogate at grid points lam = r * half,
    which move along the circle as the radius changes: the radius component must include that
    motion (inside the GTL: the best point's speed margin; beyond reach: the distance of the
    nearest point). The circle about (0.3, 1.2) of radius 0.5 is inside the arm's reach; one
    about (2.6, 0.4) of radius 0.2 lies wholly beyond it (|p| >= 2.43 > 2)."""
    for centre, r, v, inside in (((0.3, 1.2, 0.0), 0.5, 50.0, True), ((2.6, 0.4, 0.0), 0.2, 0.4, False)):
        lay = _arc_layout(tmp_path, centre, r, speed=v, name=f"arc_{inside}.toml")
        f = dtl_jax.placement_objective(lay, vary=ARC_VARY)
        g, (fd1, fd), ev, _ = central_differences(f, np.array([[0.01, -0.02, r * 1.03, 0.1]]), (1e-4, 2e-4), rows=ARC_BATCH)
        g, fd1, fd = g[0], fd1[0], fd[0]
        assert np.all(ev.length == 0)
        if inside:
            assert -lay.robot.reach < ev.objective[0] < 0  # the in-GTL surrogate
        else:
            assert ev.objective[0] < -lay.robot.reach  # beyond reach: -reach - distance
        np.testing.assert_allclose(fd1, fd, rtol=0, atol=ARC_SURROGATE_FD_TOL)
        np.testing.assert_allclose(g, fd1, rtol=0, atol=ARC_SURROGATE_FD_TOL)
        assert abs(g[2]) > 1e-3  # the radius matters


def test_dtl_intervals_past_the_seam_are_in_the_numbers_of_their_gtl_interval(tmp_path):
    """The RRR arm (tests/conftest.py) on a tilted arc of r = 0.3 m whose GTL runs through lam =
    pi r, so it is one interval ending past pi r. A DTL interval past the seam was reported at
    its lam - 2 pi r, outside that GTL interval, and the CLI profile drew it where no curve was.
    Now every DTL interval lies in a GTL interval, v-bar >= v on it along a profile over that
    stretch, and tracking_region reports the same intervals."""
    from conftest import RRR, RRR_LAYOUT

    (tmp_path / "rrr.xml").write_text(RRR.replace('pos="0.3 0 0"/>', 'pos="0.35 0 0.05"/>'))
    arc = ('[conveyor]\npath = "arc"\ncentre = [0.45, 0.3, 0.3]\naxis = [0.0, 0.19611613513818404, 0.9805806756909202]\n'
           'start = [1.0, 0.0, 0.0]\nradius = 0.3\nspeed = 0.3\n[ik]\nseed = [0.3, -0.3, 1.2]\n')
    text = RRR_LAYOUT[: RRR_LAYOUT.index("[conveyor]")].replace("torque = [40.0, 60.0, 25.0]", "torque = [0.1, 16.0, 3.0]") + arc
    (tmp_path / "arc.toml").write_text(text)
    lay = dtl_jax.load_layout(tmp_path / "arc.toml")
    r = 0.3
    (g0, g1), = dtl_jax.geometric_tracking_line(lay)
    assert g0 < np.pi * r < g1
    lam = np.linspace(g0, g1, 2048)  # the queries' grid size: the profile runs their program
    step = lam[1] - lam[0]
    prof = dtl_jax.speed_profile(lay, lam)
    for v in (0.2, 0.3):
        dtl = dtl_jax.dynamic_tracking_line(lay, v)
        assert dtl and any(a > np.pi * r for a, _ in dtl)  # a piece wholly past the seam
        assert all(g0 <= a < b <= g1 for a, b in dtl), dtl
        # Along the profile over the GTL interval, v is feasible exactly on the DTL (points
        # within a grid spacing of an end aside: the ends are roots between grid points).
        near = np.zeros(lam.size, bool)
        inside = np.zeros(lam.size, bool)
        for a, b in dtl:
            inside |= (lam > a) & (lam < b)
            near |= (np.abs(lam - a) < 1.5 * step) | (np.abs(lam - b) < 1.5 * step)
        feasible = prof.in_gtl & (prof.vbar >= v) & (prof.vmin <= v)
        np.testing.assert_array_equal(feasible[~near], inside[~near])
        reg = dtl_jax.tracking_region(lay, [0.25, r], v)
        np.testing.assert_allclose(reg.intervals[1], dtl, atol=1e-9)


@pytest.mark.parametrize("turns", [True, False], ids=["tool-turns", "tool-fixed"])
def test_scara_turntables_reaching_out_of_the_workspace_against_the_closed_form(tmp_path, turns):
    """Turntables 0.45 m out with radii 0.39-0.5 m: most of the circle is beyond the SCARA's
    0.6 m reach, and the start (nearest the seed's tool point) is out of it. The seed's elbow
    holds the closed form's pieces; with the tool turning, the homotopies from the seed held the
    whole turn of the tool at their first step, missed it, and found nothing: the GTL was [] for
    every radius (r = 0.39: the closed form has a 0.2 m piece). Every piece reported is the
    closed form's, and every one of 5 mm (3.6 grid cells) or more is reported: r = 0.39 m has an
    11 mm sliver where the circle leaves the reach just inside J1's range, which holds no
    candidate (cells of 0.14 m) and which the first walk, lost across the stretch beyond reach,
    missed; it is found from the candidates out of J1's range beside it. (r = 0.45 m's 0.46 mm
    sliver is narrower than the grid's 1.4 mm spacing.)"""
    for r in (0.39, 0.45, 0.5):
        lay = _turntable(tmp_path, turns, f"tt{r}.toml", radius=r)
        lo, hi = dtl_jax.search_range(lay)
        ref = scara_gtl(lambda lam: np.stack([0.45 + r * np.cos(lam / r), r * np.sin(lam / r), 0.25 + 0 * lam], 1), lo, hi)
        # Into [-pi r, pi r], as reported: the range runs past pi r, the GTL not across it here.
        assert not any(a < np.pi * r < b for a, b in ref)
        ref = sorted((a - 2 * np.pi * r, b - 2 * np.pi * r) if a >= np.pi * r else (a, b) for a, b in ref)
        got = dtl_jax.geometric_tracking_line(lay)
        assert sum(b - a >= 0.05 for a, b in ref) >= 1  # not vacuous
        assert r != 0.39 or sum(0.005 <= b - a < 0.05 for a, b in ref) == 1  # the sliver
        for a, b in got:
            assert min(abs(a - ra) + abs(b - rb) for ra, rb in ref) < 2 * SCARA_END_TOL, (r, got, ref)
        for ra, rb in ref:
            if rb - ra >= 0.005:
                assert min(abs(a - ra) + abs(b - rb) for a, b in got) < 2 * SCARA_END_TOL, (r, got, ref)


def test_a_sweep_over_scara_turntables_is_the_closed_form_at_every_grid_point(tmp_path):
    """A sweep over turntable radii (centre 0.45 m out, the tool turning): at every grid point
    within each circle, in the GTL exactly where the closed form is (points within 2 um of its
    ends excepted). Before stray candidates were walked, points beside J1's range ends that no
    candidate held were missing: here at r = 0.37 m; on 1024 points over +-0.6 pi m, 19 at
    r = 0.26 m and 5 at 0.37 m, and 1-3 at five radii 0.40-0.45 m."""
    lay = _turntable(tmp_path, True, "tt.toml", radius=0.39)
    radii = np.array([0.26, 0.37, 0.45])
    lam = np.linspace(-np.pi * 0.45, np.pi * 0.45, 1024)
    got = dtl_jax.sweep(lay, offsets=radii, lam=lam, progress=False).in_gtl.reshape(len(radii), -1)
    assert got.sum() > 200  # not vacuous
    for r, row in zip(radii, got):
        ref = scara_gtl(lambda x: np.stack([0.45 + r * np.cos(x / r), r * np.sin(x / r), 0.25 + 0 * x], 1), -np.pi * r, np.pi * r)
        inside = np.zeros(lam.size, bool)
        near = np.abs(lam) > np.pi * r  # beyond the circle: its points again
        for a, b in ref:
            inside |= (lam > a) & (lam < b)
            near |= (np.abs(lam - a) < 2e-6) | (np.abs(lam - b) < 2e-6)
        np.testing.assert_array_equal(row[~near], inside[~near], err_msg=f"r = {r}")


#: A split at a singular point det J only touches: the rcond < 1e-6 band is +-3e-6 m about it
#: (rcond ~ 0.35 |lam| per m here), and the GTL's ends stop within it or at its edge.
TOUCH_TOL = 1e-5


def test_an_arc_tangent_to_the_reach_circle_splits_the_gtl_and_dtl_there(tmp_path):
    """The arc of radius 0.5 m about (1.5, 0) touches the 2 m reach circle at lam = 0, where the
    arm is stretched (q2 = 0: det J = 0) and bends back on the same elbow: det J touches zero
    without a sign change and q2 = k |lam| turns at a kink, which no speed > 0 tracks through.
    The grid (1.5 mm spacing) has no point there (rcond 2.7e-4 at the nearest), and the GTL and
    every DTL ran through it as one interval; now they are split there. The outer ends are the
    closed form's (joint ranges), and the closed-form eps on either side, finite up to the
    singular point, puts the DTL's inner ends there too (dtl_jax stops up to 1e-4 m short: Newton
    converges only linearly next to the singular point)."""
    centre, radius = (1.5, 0.0, 0.0), 0.5
    lay = _arc_layout(tmp_path, centre, radius, speed=0.1)
    gtl = dtl_jax.geometric_tracking_line(lay)
    assert len(gtl) == 2, gtl
    assert abs(gtl[0][1]) < TOUCH_TOL and abs(gtl[1][0]) < TOUCH_TOL and gtl[0][1] <= gtl[1][0], gtl
    lam = np.linspace(-np.pi * radius, np.pi * radius, 4001)
    inside = np.array([np.isfinite(_eps_ref(centre, radius, (1.0, 0.0, 0.0), x)) for x in lam])
    f = lambda x: 1.0 if np.isfinite(_eps_ref(centre, radius, (1.0, 0.0, 0.0), x)) else -1.0  # noqa: E731
    edges = [bisect(f, lam[i], lam[i + 1]) for i in np.flatnonzero(np.diff(inside.astype(int)))]
    # The closed form's GTL: two stretches, split by its own singular test within 1.2e-8 m of 0.
    assert len(edges) == 4 and max(abs(edges[1]), abs(edges[2])) < 1e-7, edges
    edges = [edges[0], edges[3]]
    np.testing.assert_allclose([gtl[0][0], gtl[1][1]], edges, atol=ROOT_TOL)
    dtl = dtl_jax.dynamic_tracking_line(lay)
    eps_max = max(_eps_ref(centre, radius, (1.0, 0.0, 0.0), x) for x in lam[inside])
    assert eps_max < 10.0  # 1 / v: the closed form's DTL(0.1) is its whole GTL
    assert len(dtl) == 2, dtl
    np.testing.assert_allclose([dtl[0][0], dtl[1][1]], edges, atol=ROOT_TOL)
    assert -1e-4 < dtl[0][1] < 0 < dtl[1][0] < 1e-4, dtl


def test_the_turntables_query_programs_reloaded_from_the_cache_give_the_same_gtl(tmp_path):
    """The SCARA turntable's query programs, loaded back from the program cache (as a second
    process would): with jaxlib 0.10.2 on CPU their entries loaded, then failed to run with
    "Function broadcast_multiply_fusion.7 not found" (the serialized code lacked it: 5 of 5
    tries). The cache must answer as without it (dtl_jax.cache: such an entry is compiled
    afresh and rewritten)."""
    import warnings

    from dtl_jax import cache, speed, tracking

    lay = _turntable(tmp_path, False, "tt.toml", radius=0.39)
    folder = tmp_path / "programs"
    cache.enable_cache(folder)  # for this test only (conftest's _program_cache_restored)
    first = dtl_jax.geometric_tracking_line(lay)
    for program in (speed.evaluate_line_jit, tracking._refine_jit):
        program._memory.clear()  # the next call loads from the folder
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cache.CacheWarning)
        again = dtl_jax.geometric_tracking_line(lay)
    assert cache.cache_info(folder).entries >= 2
    assert first and again == first


def test_radius_bounds_at_or_below_zero_are_refused_as_bounds(tmp_path, capsys):
    """--bounds radius=-0.5:-0.1 was blamed on the layout file ("conveyor.radius: expected a
    positive finite number, got -0.0999"), whose radius was 0.5."""
    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    with pytest.raises(ValueError, match=r"bounds\['radius'\]: an arc's radius must stay > 0, got \(-0.5, -0.1\)"):
        dtl_jax.optimise._check_vary(lay, ("radius",), {"radius": (-0.5, -0.1)})
    assert dtl_jax.optimise._check_vary(lay, ("radius",), {"radius": (0.1, 0.9)})[1] == {"radius": (0.1, 0.9)}
    # The CLI says it in its flag's words.
    from dtl_jax import cli

    assert cli.main(["optimise", str(lay.source), "--vary", "radius", "--bounds", "radius=-0.5:-0.1", "--out", str(tmp_path / "b.toml")]) == 2
    assert capsys.readouterr().err == "dtl-jax: error: --bounds radius: an arc's radius must stay > 0, got (-0.5, -0.1)\n"
    assert not (tmp_path / "b.toml").exists()


#: A GTL end on the reach circle: a point counts as reached once Newton's residual is below
#: ``ik.converge_tol`` (4.5e-10 m on the paper arm), so the end lies up to that far outside the
#: circle, 5.4e-10 m along a path crossing it as the line d = 1.3 does; 2e-9 m with the roots'.
REACH_END_TOL = 2e-9


def _reach_crossing(r, c):
    """Arc length [m], from the point nearest the base, to where the circle of radius r about
    (0, c) (c > r) crosses the paper arm's reach circle of radius 2 about the base (0, 0)."""
    y = (4.0 - r * r + c * c) / (2 * c)
    return r * np.arctan2(np.sqrt(4.0 - y * y), c - y)


@pytest.mark.parametrize("r", [1e3, 1e5])
def test_an_arc_much_larger_than_the_reach_is_gridded_within_reach(tmp_path, r):
    """A 1 km (and 100 km) arc tangent to the paper's line d = 1.3: its GTL is where the circle
    is within the reach, against the closed form of the two circles' crossing. Gridded over the
    whole circle, the query's 2048 points were 3.07 m apart at r = 1 km, more than the 3 m GTL,
    which read [] (a review found it); the search range is now the stretch within reach
    (``tracking.arc_window``), and no CoarseGridWarning is raised."""
    import warnings

    big = _arc_layout(tmp_path, (0.0, 1.3 + r, 0.0), r, start=(0.0, -1.0, 0.0), name="big.toml")
    lo, hi = dtl_jax.search_range(big)
    np.testing.assert_allclose([lo, hi], [-2.0002, 2.0002], atol=1e-4)  # +-reach about lam = 0
    end = _reach_crossing(r, 1.3 + r)
    with warnings.catch_warnings():
        warnings.simplefilter("error", dtl_jax.CoarseGridWarning)
        (a, b), = dtl_jax.geometric_tracking_line(big)
        reg = dtl_jax.tracking_region(big, [0.999 * r, r], 0.0)
    np.testing.assert_allclose([a, b], [-end, end], atol=REACH_END_TOL)
    assert abs(end - np.sqrt(4 - 1.3**2)) < 1e-3  # the line's, nearly (1/r)
    np.testing.assert_allclose(reg.intervals[1], [(a, b)], atol=1e-12)  # the query's numbers


def test_an_arc_whose_reachable_stretch_crosses_the_seam_is_one_interval(tmp_path):
    """A circle of radius 1 m with its start (lam = 0) the farthest point from the base: its
    stretch within reach runs across lam = pi r, which is gridded as one window (lo in
    [-pi r, pi r), hi past pi r); the GTL is one interval pi +- the closed form's crossing, the
    region's the same, and every DTL interval lies within it. A grid too coarse for the window
    warns, naming the grid that puts ``ARC_POINTS_IN_REACH`` points across the reach."""
    from dtl_jax.tracking import ARC_POINTS_IN_REACH

    lay = _arc_layout(tmp_path, (0.0, 2.3, 0.0), 1.0, start=(0.0, 1.0, 0.0), name="seam.toml")
    lo, hi = dtl_jax.search_range(lay)
    assert -np.pi <= lo < np.pi < hi < lo + 2 * np.pi
    end = _reach_crossing(1.0, 2.3)
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.4)
    np.testing.assert_allclose(gtl, [(np.pi - end, np.pi + end)], atol=REACH_END_TOL)
    assert dtl and all(gtl[0][0] <= c <= d <= gtl[0][1] for c, d in dtl)
    reg = dtl_jax.tracking_region(lay, [0.9, 1.0], 0.4)
    np.testing.assert_allclose(reg.intervals[1], dtl, atol=1e-12)
    need = int(np.ceil(ARC_POINTS_IN_REACH * (hi - lo) / (2 * 2.0))) + 1
    assert need == 66
    with pytest.warns(dtl_jax.CoarseGridWarning, match=r"gridded over 4 m, 0\.571 m apart, against the arm's reach bound of 2 m: .* pass grid >= 66 to the query \(CLI: --grid 66\)"):
        dtl_jax.geometric_tracking_line(lay, grid=8)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(cx=st.floats(-3, 3), cy=st.floats(-3, 3), cz=st.floats(-1, 1), tilt=st.floats(0, 1.5), spin=st.floats(-np.pi, np.pi),
       log_r=st.floats(-2, 4), reach=st.floats(0.1, 3.0))
def test_arc_window_holds_every_point_within_reach(cx, cy, cz, tilt, spin, log_r, reach):
    """``tracking.arc_window`` against 20001 points of the circle: every one within reach of the
    anchor (the origin) lies in the window (mod 2 pi r), which is the whole circle where all of
    them are, and only then on a circle longer than 2 reach; the reachable points lie in
    [-pi r, pi r] or run across pi r, and the window is at most one turn long."""
    from dtl_jax.tracking import arc_window

    r = 10.0**log_r
    axis = np.array([np.sin(tilt) * np.cos(spin), np.sin(tilt) * np.sin(spin), np.cos(tilt)])
    start = np.cross(axis, [0.3, -0.7, 0.2])
    start /= np.linalg.norm(start)
    centre = np.array([cx, cy, cz])
    lo, hi = (float(x) for x in arc_window(centre, axis, start, r, np.zeros(3), reach))
    assert lo < hi <= lo + 2 * np.pi * r * (1 + 1e-15) and -np.pi * r - reach <= lo < np.pi * r
    t = np.linspace(-np.pi, np.pi, 20001)
    pts = centre + r * (np.cos(t)[:, None] * start + np.sin(t)[:, None] * np.cross(axis, start))
    near = np.linalg.norm(pts, axis=1) <= reach * (1 - 1e-9)
    lam = np.mod(r * t - lo, 2 * np.pi * r) + lo  # each point's lam in [lo, lo + 2 pi r)
    lam = np.where(np.isclose(lam, lo + 2 * np.pi * r, rtol=1e-12, atol=0), lo, lam)  # (lo itself, rounded up)
    assert np.all(lam[near] <= hi + 1e-9 * r)
    # The reachable points lie in [-pi r, pi r] or run across pi r, never below -pi r.
    assert np.all(lam[near] >= -np.pi * r * (1 + 1e-12))
    dist = np.linalg.norm(pts, axis=1)
    whole = dtl_jax.tracking.whole_circle(lo, hi, r)
    assert whole or not np.all(near)
    # (A circle shorter than 2 reach is gridded whole, as the window's shortest is +-reach.)
    assert not whole or np.pi * r <= reach or np.all(dist <= reach * (1 + 1e-9))


def test_a_placement_search_over_radii_too_large_for_its_grid_warns(tmp_path):
    """The placement search grids each candidate's whole circle on ``SEARCH_GRID`` points: with
    radii up to 100 m on the paper arm (reach 2 m) they are 1.23 m apart, under 16 across the
    reach, and it warns (before any compiling: here the bad objective after it is refused),
    naming the largest radius that is fine, 511 * 4 / (16 * 2 pi) = 20.3 m; the default bounds
    (radii up to 1.5 x reach) and a fixed radius of 10 m do not warn, a fixed 50 m does."""
    import warnings

    from dtl_jax.optimise import SEARCH_GRID, warn_if_coarse_search

    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    top = (SEARCH_GRID - 1) * 4.0 / (16 * 2 * np.pi)
    assert abs(top - 20.33) < 0.01
    with pytest.warns(dtl_jax.CoarseGridWarning, match=r"1\.23 m apart at radius 100 m, against the arm's reach bound of 2 m: .* at most 20\.3 m"):
        with pytest.raises(ValueError, match="objective"):
            dtl_jax.optimise_placement(lay, bounds={"radius": (1.0, 100.0)}, objective="bogus")
    with warnings.catch_warnings():
        warnings.simplefilter("error", dtl_jax.CoarseGridWarning)
        warn_if_coarse_search(lay, ("centre_u", "centre_v", "radius"), dtl_jax.optimise.default_bounds(lay))
        warn_if_coarse_search(_arc_layout(tmp_path, (0.0, 11.3, 0.0), 10.0, name="r10.toml"), ("angle",), {"angle": (-1.0, 1.0)})
    with pytest.warns(dtl_jax.CoarseGridWarning, match="radius 50 m"):
        warn_if_coarse_search(_arc_layout(tmp_path, (0.0, 51.3, 0.0), 50.0, name="r50.toml"), ("angle",), {"angle": (-1.0, 1.0)})


def test_a_stretch_padded_across_the_seam_is_reported_in_minus_pi_r_to_pi_r(tmp_path):
    """The 1 m circle beside the paper arm turned so that its point nearest the base is at
    lam = -1.6416 m: its search range's padding runs below -pi r, but its stretch within reach
    does not, so the range is not moved a turn up and the GTL is the closed form's crossing about
    that point, in [-pi r, pi r] (moved, it read (3.5919, 5.6913), a review found)."""
    a = 0.0708
    lay = _arc_layout(tmp_path, (0.0, 2.3, 0.0), 1.0, start=(np.cos(a), np.sin(a), 0.0), name="turned.toml")
    lo, hi = dtl_jax.search_range(lay)
    assert lo < -np.pi < hi < np.pi
    mid = np.arctan2(-np.cos(a), -np.sin(a))  # the base's direction from the centre, from start
    end = _reach_crossing(1.0, 2.3)
    np.testing.assert_allclose(dtl_jax.geometric_tracking_line(lay), [(mid - end, mid + end)], atol=REACH_END_TOL)
    with pytest.raises(ValueError, match="grid must be an integer number of points >= 2"):
        dtl_jax.geometric_tracking_line(lay, grid=1)  # (not a ZeroDivisionError from the coarse-grid check)


def test_intervals_past_pi_r_fold_a_turn_back_unless_in_the_gtl_through_the_seam():
    """``tracking._fold`` on r = 1: a piece wholly past pi r goes a turn back; pieces within the
    GTL interval through pi r stay in its numbers."""
    from dtl_jax.tracking import _fold

    two_pi = 2 * np.pi
    assert _fold([(1.0, 2.0), (3.5, 4.0)], 1.0, [(1.0, 2.0), (3.5, 4.0)]) == [(3.5 - two_pi, 4.0 - two_pi), (1.0, 2.0)]
    assert _fold([(2.6, 3.0), (3.3, 4.0), (4.6, 5.0)], 1.0, [(2.5, 4.5), (4.6, 5.0)]) == [(4.6 - two_pi, 5.0 - two_pi), (2.6, 3.0), (3.3, 4.0)]


def test_the_walk_starts_nearest_the_seed_on_a_range_past_pi_r(tmp_path):
    """On the seam-crossing range of the 1 m circle, the grid point nearest the seed's tool point
    at lam = pi is chosen (lam past pi r is the same point as lam - 2 pi r): taken as -pi, it
    was the range's first point, out of reach (a review found)."""
    import jax.numpy as jnp

    lay = _arc_layout(tmp_path, (0.0, 2.3, 0.0), 1.0, start=(0.0, 1.0, 0.0), name="seam.toml")
    line = dtl_jax.speed.line_of(lay, jnp.float64)
    lam = jnp.linspace(*dtl_jax.search_range(lay), 2048)
    k = int(dtl_jax.ik._nearest(lay.robot, line, lam, line.point(jnp.pi)))
    assert abs(float(lam[k]) - np.pi) <= float(lam[1] - lam[0]) / 2 + 1e-12
    np.testing.assert_allclose(float(line.gap(jnp.pi + 0.3, line.point(jnp.pi - 0.2))), 0.5, rtol=1e-12)
    np.testing.assert_allclose(float(line.gap(-jnp.pi + 0.1, line.point(jnp.pi - 0.1))), 0.2, rtol=1e-9)


def test_a_region_over_radii_beyond_float32s_precision_is_refused(tmp_path):
    """In float32, a circle of 400 m whose point nearest the base is at lam = 400 * 2.897 m puts
    lam at up to 1160.65 m, where float32 numbers are 1.2e-4 m apart: refused with the offsets
    named (only the layout's own radius was checked before)."""
    import jax

    lay = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 1.0, start=(0.0, 1.0, 0.0))
    assert abs(400 * np.arctan2(0.3, -1.2) + 2.0002 - 1160.65) < 0.01
    with jax.enable_x64(False):
        with pytest.raises(ValueError, match=r"offsets: the largest position on these circles .* float32 numbers are 0\.000122 m apart"):
            dtl_jax.tracking_region(lay, [1.0, 400.0], 0.4)


def test_the_default_lam_of_contour_maps_and_sweeps_on_a_large_arc_is_its_stretch_within_reach(tmp_path):
    """The CLI contour's default axes on a 1 km arc tangent to the paper's line d = 1.3: radii
    r +- reach and lam over their stretches within reach (about +-2 m), not 250 m to 2 km and
    +-pi 2 km on 201 points 62.8 m apart, where every point was out of reach and the map empty
    (a review found); a turntable the arm's size keeps every circle once. A sweep's default lam
    on 2048 points over +-pi km was 3 m apart: it is the same range now."""
    big = _arc_layout(tmp_path, (0.0, 1.3 + 1e3, 0.0), 1e3, start=(0.0, -1.0, 0.0), name="big.toml")
    from dtl_jax.sweep import arc_lam_range

    lo, hi = arc_lam_range(big, np.linspace(998.0, 1002.0, 81))
    assert -2.1 < lo < -1.9 and 1.9 < hi < 2.1
    small = _arc_layout(tmp_path, (0.3, 1.2, 0.0), 0.5)
    assert arc_lam_range(small, [0.3, 0.7]) == (-np.pi * 0.7, np.pi * 0.7)
    # A sweep's default lam is the same range (over its centres too), so that its points are
    # the arm's: here the GTL's, against the query's.
    s = dtl_jax.sweep(big, offsets=[1e3], progress=False)
    assert -2.1 < s.lam[0] < -1.9 and 1.9 < s.lam[-1] < 2.1
    (a, b), = dtl_jax.geometric_tracking_line(big)
    inside = s.lam[s.in_gtl.ravel()]
    assert a - 3e-3 < inside.min() and inside.max() < b + 3e-3 and inside.size > 0.7 * s.lam.size * (b - a) / (hi - lo)


def test_an_empty_gtl_note_counts_the_querys_own_grid_points(tmp_path, capsys):
    """``dtl --grid 2`` on a 0.5 m circle whose seam (both grid points) is its far side, out of
    reach: GTL [] and a note counting those 2 points, for the arc (it counted a 2048-point
    profile, 546 of them in the GTL, and said "line")."""
    import json

    from dtl_jax import cli

    lay = _arc_layout(tmp_path, (0.0, 2.3, 0.0), 0.5, start=(0.0, -1.0, 0.0), name="b2.toml")
    assert cli.main(["dtl", str(lay.source), "--grid", "2"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["gtl"] == []
    assert "dtl-jax: note: no point of the arc is in the GTL (of 2 grid points: 2 not reached, 0 joint range, 0 singular)" in cap.err, cap.err


def test_a_scara_turntable_on_a_grid_too_coarse_to_join_its_walk_warns(tmp_path):
    """The SCARA over a turntable 0.7 m out, r = 0.25 m, the tool turning: on 24 points its GTL
    was split at a point that moved with the grid (a review found), with no warning; such a
    grid now warns (64 points across the reach's diameter: ``ARC_POINTS_IN_REACH``)."""
    conveyor = ('[conveyor]\npath = "arc"\ncentre = [0.7, 0.0, 0.25]\naxis = [0.0, 0.0, 1.0]\nstart = [1.0, 0.0, 0.0]\n'
                'radius = 0.25\nspeed = 0.5\ntool_turns = true\n')
    lay = _on_arc(tmp_path, SCARA, "scara_cobra600.xml", conveyor, "s2.toml")
    with pytest.warns(dtl_jax.CoarseGridWarning, match="pass grid >= "):
        dtl_jax.tracking.warn_if_coarse_arc(lay, 24)


def _scara_eps_c(lay, lam, v_limits):
    """(3,) eps's velocity, acceleration and torque parts [s/m] of the bundled SCARA turntable at lam [m] (float64) from the textbook kinematics of its
    planar 2R (links 0.325, 0.275 m: ``TwoLink``'s IK, J and dJ/dq) and MuJoCo C's dynamics:
    f_lam = J^-1 p_lam and f_lamlam = J^-1 (p_lamlam - Jdot f_lam) for J1, J2; J3 still (the rim
    is level); J4 turns the tool yaw with the table (1/r) less J1 + J2's; M from mj_fullM,
    h = M f_lamlam + C f_lam f_lam and g from mj_rne; the torque bound solved for u = v^2
    (|u h + g| <= tau, as speed.py does)."""
    import mujoco

    from conftest import SCARA_A1, SCARA_A2, SCARA_D1

    c = lay.conveyor
    rob = lay.robot
    m, d = rob.mj_model, mujoco.MjData(rob.mj_model)
    arm = TwoLink(l=(SCARA_A1, SCARA_A2), q_lo=(-np.pi, 0.0))
    s1, s2, _, s4 = lay.seed
    r, t = c.radius, lam / c.radius
    e1 = np.asarray(c.start[:2], float)
    e2 = np.array([-e1[1], e1[0]])  # axis z: z x start
    u = np.cos(t) * e1 + np.sin(t) * e2
    p, p_l, p_ll = np.asarray(c.centre[:2], float) + r * u, -np.sin(t) * e1 + np.cos(t) * e2, -u / r
    q12 = arm.ik(p)
    J = arm.jac(q12)
    f12 = np.linalg.solve(J, p_l)
    f12_ll = np.linalg.solve(J, p_ll - (arm.djac(q12) @ f12) @ f12)
    q = np.array([*q12, SCARA_D1 - c.centre[2], s1 + s2 + s4 + t - q12.sum()])
    fl = np.array([*f12, 0.0, 1 / r - f12.sum()])
    fll = np.array([*f12_ll, 0.0, -f12_ll.sum()])
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_crb(m, d)
    M = np.zeros((4, 4))
    mujoco.mj_fullM(m, d, M)
    g = np.zeros(4)
    mujoco.mj_rne(m, d, 0, g)
    d.qvel[:] = fl
    mujoco.mj_comVel(m, d)
    cff = np.zeros(4)
    mujoco.mj_rne(m, d, 0, cff)
    h = M @ fll + cff - g
    vel, acc, tau = (np.asarray(x, float) for x in v_limits)
    # |u h_i + g_i| <= tau_i with |g_i| <= tau_i here: u <= (tau_i - sign(h_i) g_i) / |h_i|.
    u_t = np.min(np.where(h != 0, (tau - np.sign(h) * g) / np.maximum(np.abs(h), 1e-300), np.inf))
    assert np.all(np.abs(g) < tau)
    return np.array([np.max(np.abs(fl) / vel), np.sqrt(np.max(np.abs(fll) / acc)), 1 / np.sqrt(u_t)])


def test_the_bundled_scara_turntable_against_its_closed_form_and_mujoco_c():
    """layouts/scara_turntable.toml (the SCARA over a rotary table 0.75 m out, rim radius 0.3 m,
    the tool turning with it): its GTL is the closed form's, and its DTL at the layout's 0.3 m/s and at 0.6 m/s are where
    the closed-form/MuJoCo C eps (``_scara_eps_c``) crosses 1/v, bisected; eps itself agrees on
    a grid across the GTL."""
    lay = dtl_jax.load_layout(LAYOUTS / "scara_turntable.toml")
    c = lay.conveyor
    assert c.path == "arc" and c.tool_turns
    lo, hi = dtl_jax.search_range(lay)
    r = c.radius
    ref = scara_gtl(lambda lam: np.stack([0.75 - r * np.cos(lam / r), -r * np.sin(lam / r), 0.25 + 0 * lam], 1), lo, hi)
    (ga, gb), = dtl_jax.geometric_tracking_line(lay)
    ((ra, rb),) = ref
    assert abs(ga - ra) < SCARA_END_TOL and abs(gb - rb) < SCARA_END_TOL
    import tomllib

    file = tomllib.loads((LAYOUTS / "scara_turntable.toml").read_text())["limits"]  # as the file says
    lims = (file["velocity"], file["acceleration"], file["torque"])
    lam = np.linspace(ga + 1e-3, gb - 1e-3, 41)
    prof = dtl_jax.speed_profile(lay, lam)
    parts = np.array([_scara_eps_c(lay, x, lims) for x in lam])
    for k, name in enumerate(("eps_velocity", "eps_acceleration", "eps_torque")):
        np.testing.assert_allclose(getattr(prof, name), parts[:, k], rtol=EPS_C_RTOL, err_msg=name)
    ref_eps = parts.max(axis=1)
    np.testing.assert_allclose(prof.eps, ref_eps, rtol=EPS_C_RTOL)
    for v in (c.speed, 2 * c.speed):
        dtl = dtl_jax.dynamic_tracking_line(lay, v)
        inside = ref_eps < 1 / v
        assert inside.any() and not inside.all()  # the DTL is a part of the GTL: not vacuous
        # One interval here, both ends set by eps (inside the GTL's ends).
        i, j = np.flatnonzero(inside)[[0, -1]]
        f = lambda x: _scara_eps_c(lay, x, lims).max() - 1 / v  # noqa: E731
        want = (bisect(f, lam[i - 1], lam[i]), bisect(f, lam[j], lam[j + 1]))
        assert len(dtl) == 1
        np.testing.assert_allclose(dtl[0], want, atol=DTL_C_TOL)
