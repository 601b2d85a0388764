"""eps(lam), vbar, its parts and the binding constraint against an independent closed form."""

import numpy as np
import pytest

import dtl_jax
from dtl_jax import BINDING_NAMES
from conftest import rrr_layout
from twolink_reference import TwoLink

REF = TwoLink()
#: eps agrees to rounding amplified by J^-1 near the workspace edge (cond(J) <= ~1e3 on these
#: points), plus the MJCF's 1e-10 diaginertia that the reference also carries.
EPS_RTOL = 1e-9


def _ref_parts(lam, d=1.3):
    b = np.array([1.0, 0.0])
    return np.array([REF.eps(np.array([x, d]), b) for x in lam])


@pytest.mark.parametrize("offset", [0.8, 1.3, 1.9])
def test_eps_matches_closed_form(paper_layout, offset):
    lam = np.linspace(-2.1, 2.1, 421)
    prof = dtl_jax.speed_profile(paper_layout.with_conveyor(offset=offset), lam)
    ref = _ref_parts(lam, offset)
    inside = np.isfinite(ref[:, 0])
    np.testing.assert_array_equal(prof.in_gtl, inside)
    for k, name in enumerate(["eps", "eps_velocity", "eps_acceleration", "eps_torque"]):
        got = getattr(prof, name)
        np.testing.assert_allclose(got[inside], ref[inside, k], rtol=EPS_RTOL)
        assert np.all(np.isinf(got[~inside]))
    np.testing.assert_allclose(prof.vbar[inside], 1 / ref[inside, 0], rtol=EPS_RTOL)
    np.testing.assert_array_equal(prof.vbar[~inside], 0.0)
    np.testing.assert_array_equal(prof.vmin[inside], 0.0)  # g = 0: every speed up to vbar is feasible
    # The binding constraint is the largest part (ties are measure-zero on this grid).
    parts = ref[inside, 1:]
    np.testing.assert_array_equal(prof.binding[inside], np.argmax(parts, axis=1))
    assert np.all(prof.binding[~inside] == -1) and np.all(prof.binding_joint[~inside] == -1)


def test_profile_is_never_nan_and_order_free(paper_layout):
    lam = np.array([5.0, -0.3, 1.52, -1.5198684, 0.0, 1.0, -5.0])  # unsorted, edge, far outside
    prof = dtl_jax.speed_profile(paper_layout, lam)
    for name in ("vbar", "vmin", "eps", "eps_velocity", "eps_acceleration", "eps_torque", "q"):
        assert not np.any(np.isnan(getattr(prof, name))), name
    np.testing.assert_array_equal(prof.lam, lam)
    sorted_prof = dtl_jax.speed_profile(paper_layout, np.sort(lam))
    np.testing.assert_allclose(np.sort(lam), sorted_prof.lam)
    order = np.argsort(lam)
    np.testing.assert_allclose(prof.vbar[order], sorted_prof.vbar, rtol=1e-12)
    assert prof.vbar[0] == 0 and prof.vbar[-1] == 0
    assert prof.binding_names[1] in BINDING_NAMES and prof.binding_names[0] == ""


def test_h_is_eq15(paper_layout):
    """h = M f_lamlam + f_lam^T C f_lam from the closed-form M and C."""
    lam = np.linspace(-1.4, 1.4, 15)
    prof = dtl_jax.speed_profile(paper_layout, lam)
    for i, x in enumerate(lam):
        _, fl, fll, h, g = REF.point(np.array([x, 1.3]), np.array([1.0, 0.0]))
        np.testing.assert_allclose(prof.f_lam[i], fl, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(prof.f_lamlam[i], fll, rtol=1e-10, atol=1e-11)
        np.testing.assert_allclose(prof.h[i], h, rtol=1e-10, atol=1e-11)
        np.testing.assert_array_equal(prof.g[i], 0.0)


def test_paper_max_speed_about_one(paper_layout):
    """Section IV: 'For the case of d = 1.3 m, the maximum value of vbar is about 1 m/s'."""
    vmax, _ = dtl_jax.paper.max_vbar(paper_layout, -1.5, 1.5)
    lam = np.linspace(-1.5, 1.5, 30001)
    ref = 1 / _ref_parts(lam)[:, 0]
    assert vmax == pytest.approx(ref.max(), abs=2e-4)  # the reference grid's resolution (1e-4 m x slope ~1)
    assert vmax >= ref.max() - 1e-12  # our refined maximum is at least the dense grid's
    assert abs(vmax - 1.0) < 0.02


def test_bad_lam_is_rejected(paper_layout):
    with pytest.raises(ValueError, match="empty"):
        dtl_jax.speed_profile(paper_layout, [])
    with pytest.raises(ValueError, match="finite"):
        dtl_jax.speed_profile(paper_layout, [0.0, np.nan])


def test_why_a_point_is_outside_the_gtl(paper_layout):
    """``outside`` against the closed form on the line d = 0.3: beyond reach (|p| > 2) the IK has
    no solution; within |p| < 2 cos(2 pi / 5) = 0.618 the elbow needs q2 > 4 pi / 5, and from
    there to lam ~ 1.46 the shoulder q1 < -pi / 6: out of the ranges; elsewhere the point is in
    the GTL. (No grid point lies on a boundary, so the grid's classification is not a matter of
    rounding.)"""
    from dtl_jax.speed import outside_codes

    lam = np.linspace(-2.2, 2.2, 441)
    prof = dtl_jax.speed_profile(paper_layout.with_conveyor(offset=0.3), lam)
    ref = []
    for x in lam:
        q = REF.ik(np.array([x, 0.3]))
        ref.append(1 if q is None else 0 if REF.in_gtl(q) else 2)
    np.testing.assert_array_equal(prof.outside, ref)
    assert set(prof.outside_names) == {"", "not reached", "joint range"}
    assert np.array_equal(prof.outside == 0, prof.in_gtl)
    # The precedence, written out for every combination of the IK's flags.
    table = {  # (converged, in range, regular) -> reason
        (1, 1, 1): "", (1, 1, 0): "singular", (1, 0, 1): "joint range", (1, 0, 0): "joint range",
        (0, 1, 1): "not reached", (0, 1, 0): "not reached", (0, 0, 1): "not reached", (0, 0, 0): "not reached",
    }
    flags = np.array(list(table), bool)
    assert [dtl_jax.OUTSIDE_NAMES[k] for k in outside_codes(*flags.T)] == list(table.values())


def _rrr_ik(lam):
    """Closed-form IK of RRR at (0, lam, 0.2) on the walk's branch: the yaw turned away from the
    point (q1 = -sign(lam) pi/2, the arm reaching back over its shoulder: the branch the seed's
    walk keeps through the yaw axis), elbow in j3's range (> 0)."""
    r, z = -abs(lam), 0.2 - 0.4  # in the arm's plane: along its x axis, up from the shoulder
    c3 = (r * r + z * z - 0.4**2 - 0.3**2) / (2 * 0.4 * 0.3)
    q3 = np.arccos(c3)
    # x = 0.4 cos q2 + 0.3 cos(q2 + q3), z = -(0.4 sin q2 + 0.3 sin(q2 + q3)) (pitch about +y).
    q2 = np.arctan2(-z, r) - np.arctan2(0.3 * np.sin(q3), 0.4 + 0.3 * np.cos(q3))
    return np.array([-np.sign(lam) * np.pi / 2, q2, q3])


def test_a_short_profile_through_a_singular_point_keeps_the_branch(tmp_path):
    """A profile of a few points (filled up to the compiled grid size) walks the same branch as a
    dense one, through the yaw axis (a singular point at lam = 0): before, the fill repeated the
    last point, so the walk's start candidates all lay there and every point of this profile came
    back unreached (v-bar 0), and coarse grids crossed to another branch."""
    lay = rrr_layout(tmp_path)
    lam = np.array([-0.3, -0.1, -0.01, -1e-4, 0.0, 1e-4, 0.01, 0.1, 0.3])
    prof = dtl_jax.speed_profile(lay, lam)
    np.testing.assert_array_equal(prof.in_gtl, [0, 1, 1, 1, 0, 1, 1, 1, 0])
    assert prof.outside_names[0] == prof.outside_names[-1] == "joint range" and prof.outside_names[4] == "singular"
    inside = prof.in_gtl
    # IK to rounding (Newton converged); v-bar the dense profile's at the same points.
    np.testing.assert_allclose(prof.q[inside], np.array([_rrr_ik(x) for x in lam[inside]]), atol=1e-10)
    dense = dtl_jax.speed_profile(lay, np.union1d(lam, np.linspace(-0.3, 0.3, 2001)))  # <= 2048 points: the same program
    np.testing.assert_allclose(prof.vbar[inside], dense.vbar[np.searchsorted(dense.lam, lam[inside])], rtol=1e-10)
    # A 201-point grid (lam = 0 on it): in the GTL exactly where the GTL query says.
    gtl = dtl_jax.geometric_tracking_line(lay)
    assert len(gtl) == 2 and abs(gtl[0][1]) < 1e-5 and abs(gtl[1][0]) < 1e-5
    grid = np.linspace(-0.3, 0.3, 201)
    np.testing.assert_array_equal(dtl_jax.speed_profile(lay, grid).in_gtl, [any(a < x < b for a, b in gtl) for x in grid])


def test_joint_limits_tiny_enough_to_square_past_overflow_keep_their_speed(paper_layout):
    """Velocity limits of 1e-160 rad/s: eps ~ 1e160, whose square overflows float64. The point was
    declared infeasible (0 * inf in u_min eps^2 <= 1: vbar 0, eps inf); vbar is V / max|f_lam|
    (the velocity bound is the largest part by ~1e160) against the closed form's f_lam."""
    import dataclasses

    lam = np.array([0.0, 0.5])
    V = 1e-160
    prof = dtl_jax.speed_profile(dataclasses.replace(paper_layout, velocity=(V, V)), lam)
    assert prof.in_gtl.all()
    ref = [V / np.abs(REF.point(np.array([x, 1.3]), np.array([1.0, 0.0]))[1]).max() for x in lam]
    np.testing.assert_allclose(prof.vbar, ref, rtol=EPS_RTOL)
    np.testing.assert_allclose(prof.eps, 1 / np.asarray(ref), rtol=EPS_RTOL)


def test_path_terms_outside_the_gtl_are_zero_even_from_a_singular_seed(paper_layout):
    """Outside the GTL the point's terms were the stand-in configuration's (the seed's): the same
    f_lam at every such point, and with a seed the layouts accept at q2 = 0 (in its range, but
    singular) |f_lam| 5e16, |f_lamlam| 1e50. They are 0 there; inside they are the closed form's."""
    import dataclasses

    lam = np.linspace(-2.1, 2.1, 201)
    for seed in ((0.7, 1.7), (0.7, 0.0)):
        prof = dtl_jax.speed_profile(dataclasses.replace(paper_layout, seed=seed), lam)
        out = ~prof.in_gtl
        assert out.sum() > 50 and prof.in_gtl.sum() > 50
        for name in ("f_lam", "f_lamlam", "h", "g"):
            x = getattr(prof, name)
            assert np.all(np.isfinite(x)), (seed, name)
            np.testing.assert_array_equal(x[out], 0.0, err_msg=f"{seed} {name}")
        # q2's range [0, 4 pi / 5] holds one branch: the closed form's, from either seed.
        for i in np.flatnonzero(prof.in_gtl)[::10]:
            _, fl, fll, h, _ = REF.point(np.array([lam[i], 1.3]), np.array([1.0, 0.0]))
            np.testing.assert_allclose(prof.f_lam[i], fl, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(prof.h[i], h, rtol=1e-8, atol=1e-10)
