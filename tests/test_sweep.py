"""Contour maps and tracking regions equal their one-line counterparts."""

import numpy as np
import pytest

import dtl_jax
from twolink_reference import TwoLink

REF = TwoLink()


def test_contour_map_rows_equal_profiles(paper_layout):
    offsets = np.array([0.7, 1.0, 1.3, 1.9, 2.5])
    lam = np.linspace(-2.0, 2.0, 2048)
    cm = dtl_jax.contour_map(paper_layout, offsets, lam)
    assert cm.vbar.shape == (5, 2048)
    for i, d in enumerate(offsets):
        prof = dtl_jax.speed_profile(paper_layout.with_conveyor(offset=d), lam)
        np.testing.assert_array_equal(cm.in_gtl[i], prof.in_gtl)
        np.testing.assert_allclose(cm.vbar[i], prof.vbar, rtol=1e-12, atol=0)
    assert not np.any(cm.in_gtl[-1])  # d = 2.5 misses the workspace
    # Spot-check against the closed form.
    b = np.array([1.0, 0.0])
    for i, j in [(0, 700), (2, 1024), (3, 1100)]:
        ref = REF.eps(np.array([lam[j], offsets[i]]), b)[0]
        assert cm.vbar[i, j] == pytest.approx(1 / ref, rel=1e-9)


def test_tracking_region_equals_per_line_dtl(paper_layout):
    offsets = np.linspace(0.7, 1.9, 5)
    reg = dtl_jax.tracking_region(paper_layout, offsets, 0.7)
    for d, ivs, length in zip(offsets, reg.intervals, reg.length):
        one = dtl_jax.dynamic_tracking_line(paper_layout.with_conveyor(offset=d), 0.7)
        np.testing.assert_allclose(ivs, one, atol=1e-12)
        assert length == pytest.approx(sum(b - a for a, b in one), abs=1e-12)
    assert reg.area == pytest.approx(np.trapezoid(reg.length, offsets))
    gtl = dtl_jax.tracking_region(paper_layout, offsets, 0.0)  # speed 0: the GTLs
    np.testing.assert_allclose(gtl.length, 2 * np.sqrt(4 - offsets**2), atol=1e-8)


def test_bad_axes(paper_layout):
    with pytest.raises(ValueError, match="ascending"):
        dtl_jax.contour_map(paper_layout, [1.0], [0.0, -1.0])
    with pytest.raises(ValueError, match="offsets"):
        dtl_jax.contour_map(paper_layout, [], [0.0, 1.0])
