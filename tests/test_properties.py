"""Properties over random conveyor lines for a planar arm (the paper's two-link) and a SCARA
(the shipped Cobra 600 model), by hypothesis: eps >= 0 and never NaN, DTLs sorted, disjoint,
nested in the GTL and in each other, mirrored by reversing b, zero-length lines, vbar scaling
with the limits, and DTL pieces split only where no one shift of a turn-wide range holds them.

Lines are drawn around the arm, many of them missing its workspace (an empty GTL and DTL, not an
error). The robots stay fixed, so every example runs the already compiled functions.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import dtl_jax
from conftest import LAYOUTS

#: Mirror tolerance [m]: both lines' roots are bisected to ~1e-15 m, but a GTL end at a fold of
#: the workspace sits ~1e-9 m inside it, differently on the two grids.
MIRROR_TOL = 1e-7
#: Scaling tolerance (relative): vbar is 1/eps with eps a max of square roots of the same ratios.
SCALE_RTOL = 1e-12

#: A point's eps reached by homotopy and by the walk (the same IK solution): Newton stops at
#: 64 eps (1 + reach) of residual, ~1e-13 rad in q.
ZERO_LENGTH_RTOL = 1e-9

SETTINGS = settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _layout(name, d, psi):
    lay = dtl_jax.load_layout(LAYOUTS / f"{name}.toml")
    c = lay.conveyor
    b0, n0 = np.array(c.direction), np.array(c.normal)
    b, n = np.cos(psi) * b0 + np.sin(psi) * n0, np.cos(psi) * n0 - np.sin(psi) * b0
    return lay.with_conveyor(direction=b, normal=n, offset=d)


def _check_intervals(ivs):
    flat = [x for iv in ivs for x in iv]
    assert all(np.isfinite(flat))
    assert all(a < b for a, b in ivs), ivs
    assert all(b1 < a2 for (_, b1), (a2, _) in zip(ivs, ivs[1:])), ivs  # sorted and disjoint


def _inside(inner, outer, tol=1e-9):
    return all(any(a >= c - tol and b <= e + tol for c, e in outer) for a, b in inner)


# Explicit examples besides the drawn ones: lines with one and two DTL intervals, and lines that
# miss the workspace (so that no property holds only vacuously).
@SETTINGS
@given(d=st.floats(-2.6, 2.6), psi=st.floats(-np.pi, np.pi), v1=st.floats(0.2, 2.0), ratio=st.floats(1.05, 3.0))
@example(d=1.3, psi=0.0, v1=0.4, ratio=1.75).via("the paper's line: DTL(0.4), DTL(0.7)")
@example(d=0.7, psi=0.0, v1=0.5, ratio=1.4).via("two DTL(0.7) intervals")
@example(d=2.5, psi=0.4, v1=0.4, ratio=2.0).via("beyond reach")
def test_random_planar_lines(d, psi, v1, ratio):
    _check_line("paper_2link", d, psi, v1, v1 * ratio)


@pytest.mark.xdist_group("scara")  # beside test_layout's SCARA case: one compile
@SETTINGS
@given(d=st.floats(-0.8, 0.8), psi=st.floats(-np.pi, np.pi), v1=st.floats(0.2, 3.0), ratio=st.floats(1.05, 3.0))
@example(d=0.5, psi=0.0, v1=0.5, ratio=2.0).via("the shipped layout's line")
@example(d=0.75, psi=1.0, v1=0.5, ratio=2.0).via("beyond reach")
def test_random_scara_lines(d, psi, v1, ratio):
    _check_line("scara_conveyor", d, psi, v1, v1 * ratio)


def _check_line(name, d, psi, v1, v2):
    lay = _layout(name, d, psi)

    lo, hi = dtl_jax.search_range(lay)
    prof = dtl_jax.speed_profile(lay, np.linspace(lo, hi, 2048))
    assert not np.any(np.isnan(prof.eps)) and np.all(prof.eps >= 0)
    assert not np.any(np.isnan(prof.vbar)) and not np.any(np.isnan(prof.vmin))

    # A zero-length line (one point, twice): the same finite values at both copies. On the
    # paper's arm the ranges leave one IK solution, so where both are in the GTL they agree.
    inside = np.flatnonzero(prof.in_gtl)
    j = inside[inside.size // 2] if inside.size else prof.lam.size // 2
    pt = dtl_jax.speed_profile(lay, [prof.lam[j], prof.lam[j]])
    assert not np.any(np.isnan(pt.eps)) and np.all(pt.eps >= 0) and not np.any(np.isnan(pt.vmin))
    np.testing.assert_array_equal(pt.eps[0], pt.eps[1])
    if name == "paper_2link" and pt.in_gtl[0] and prof.in_gtl[j]:
        np.testing.assert_allclose(pt.eps[0], prof.eps[j], rtol=ZERO_LENGTH_RTOL)

    gtl = dtl_jax.geometric_tracking_line(lay)
    dtl1, dtl2 = dtl_jax.dynamic_tracking_line(lay, v1), dtl_jax.dynamic_tracking_line(lay, v2)
    for ivs in (gtl, dtl1, dtl2):
        _check_intervals(ivs)
    assert _inside(dtl1, gtl) and _inside(dtl2, gtl)
    if np.all(prof.vmin[prof.in_gtl] == 0):  # no gravity band: faster lines only shrink
        assert _inside(dtl2, dtl1)

    # Reversing b (same foot, same normal) mirrors the DTL: lam -> -lam.
    rev = lay.with_conveyor(direction=-np.array(lay.conveyor.direction))
    mirrored = [(-b, -a) for a, b in reversed(dtl1)]
    back = dtl_jax.dynamic_tracking_line(rev, v1)
    assert len(back) == len(mirrored), (back, mirrored)
    np.testing.assert_allclose(np.array(back).reshape(-1, 2), np.array(mirrored).reshape(-1, 2), atol=MIRROR_TOL)


@SETTINGS
@given(d=st.floats(-2.2, 2.2), psi=st.floats(-np.pi, np.pi), k=st.floats(0.2, 5.0))
def test_vbar_scales_with_the_limits(d, psi, k):
    """Horizontal arm (g = 0): velocity limits x k, accelerations and torques x k^2 give vbar x k
    (eps_v = |f_lam| / V, eps_a = sqrt(|f_lamlam| / A), eps_t = sqrt(|h| / tau))."""
    lay = _layout("paper_2link", d, psi)
    fast = dataclasses.replace(lay, velocity=tuple(k * x for x in lay.velocity), acceleration=tuple(k * k * x for x in lay.acceleration),
                               torque=tuple(k * k * x for x in lay.torque))
    lam = np.linspace(*dtl_jax.search_range(lay), 2048)
    a, b = dtl_jax.speed_profile(lay, lam), dtl_jax.speed_profile(fast, lam)
    np.testing.assert_array_equal(a.in_gtl, b.in_gtl)
    np.testing.assert_allclose(b.vbar[a.in_gtl], k * a.vbar[a.in_gtl], rtol=SCALE_RTOL)
    np.testing.assert_array_equal(a.binding, b.binding)


#: q1's range for the joint-stop property: wider than a turn, and the chords' q1 (up to ~4.1 rad
#: down to ~1.6) needs shift -1 above 3.5 rad and shift 0 below 2 pi - 3.5 (2.78 rad).
STOP_Q1 = 3.5


@SETTINGS
@given(d=st.floats(0.5, 1.95), v=st.floats(0.25, 1.2))
@example(d=1.3, v=0.4).via("split: no one shift holds DTL(0.4)")
@example(d=1.3, v=0.7).via("one interval: shift 0 holds DTL(0.7)")
def test_each_dtl_piece_is_split_only_where_no_one_shift_of_a_turn_wide_range_holds_it(tmp_path_factory, d, v):
    """The paper arm with q1 in [-3.5, 3.5] on the line x = -d along y, against the closed form's
    continuous q1 (elbow branch, tests/twolink_reference.py): every DTL(v) interval is held by one
    shift of q1; two that touch are not (else they would be one); and together they are the closed
    form's DTL with q1 unlimited (each interval within one of its, its total short by at most the
    slivers past a range end inside a grid cell, one cell per interval)."""
    from conftest import q1_opened_layout
    from twolink_reference import TwoLink, dtl_reference, q1_on_x_line

    def q1(lam):
        return q1_on_x_line(lam, d)

    def shifts(a, b):  # the shifts k of q1's range holding q1 over [a, b]
        th = q1(np.linspace(a, b, 4001))
        return {k for k in (-2, -1, 0, 1) if np.all(np.abs(th + 2 * np.pi * k) <= STOP_Q1 + 1e-9)}

    lay = q1_opened_layout(tmp_path_factory.mktemp("q1"), -STOP_Q1, STOP_Q1).with_conveyor(offset=-d)
    dtl = dtl_jax.dynamic_tracking_line(lay, v)
    assert all(np.isfinite([x for iv in dtl for x in iv])) and all(a < b for a, b in dtl), dtl
    ref = dtl_reference(TwoLink(q_lo=(-10.0, 0.0), q_hi=(10.0, 4 * np.pi / 5)), d, v)
    for a, b in dtl:
        # (ends to the refinement's bisection, ~1e-13 m: shrunk by 1e-9 m for the check)
        assert shifts(a + 1e-9, b - 1e-9), (d, v, a, b)
    for (a1, b1), (a2, b2) in zip(dtl, dtl[1:]):  # sorted, disjoint; touching only at a stop
        assert b1 <= a2 and (b1 < a2 or not shifts(a1 + 1e-9, b2 - 1e-9)), (d, v, dtl)
    assert _inside(dtl, ref, tol=1e-9)
    lo, hi = dtl_jax.tracking.search_range(lay)
    cell = (hi - lo) / (dtl_jax.tracking.GRID - 1)
    short = sum(b - a for a, b in ref) - sum(b - a for a, b in dtl)
    assert -1e-9 <= short <= cell * len(dtl) + 1e-9, (d, v, dtl, ref)
