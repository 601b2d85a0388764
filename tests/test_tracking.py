"""GTL (eq. (34), (38)) and DTL (problem (36)) against closed forms and dense-grid references."""

import numpy as np
import pytest

import dtl_jax
from twolink_reference import TwoLink, dtl_reference

REF = TwoLink()

#: GTL ends sit at the workspace edge, a fold singularity where Newton converges only linearly
#: and the rcond threshold (1e-6) stops the GTL a hair inside: measured offset ~6e-10 m.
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
