"""Figures: what they show beyond the arrays (which the other modules' tests check)."""

import numpy as np

import dtl_jax
from dtl_jax import OUTSIDE_NAMES


def test_contour_map_hatches_points_out_of_the_gtl_by_reason(paper_layout, tmp_path):
    """The paper arm's offsets 0.2-1.3 m: near the base the joints leave their ranges (q2 past
    4 pi / 5, q1 below -pi / 6), which the map hatches and names; beyond reach nothing is."""
    from twolink_reference import TwoLink

    ref = TwoLink()
    cm = dtl_jax.contour_map(paper_layout, np.linspace(0.2, 1.3, 11), np.linspace(-2.0, 2.0, 81))
    # The map's reasons are the closed form's (no grid point on |p| = 2, where the stretched
    # arm is singular and Newton converges too slowly to tell): 1 no IK solution,
    # 2 out of the ranges, 0 in the GTL.
    want = [[1 if (q := ref.ik(np.array([x, d]))) is None else 0 if ref.in_gtl(q) else 2 for x in cm.lam] for d in cm.offsets]
    np.testing.assert_array_equal(cm.outside, want)
    assert (cm.outside == OUTSIDE_NAMES.index("joint range")).any() and (cm.outside == OUTSIDE_NAMES.index("not reached")).any()
    fig = dtl_jax.plot_contour(cm)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["out of the GTL: joint range"]
    assert dtl_jax.save_figure(fig, tmp_path / "c.png").stat().st_size > 0
    # A map entirely in the GTL or beyond reach: no legend.
    far = dtl_jax.contour_map(paper_layout, np.linspace(1.0, 1.3, 4), np.linspace(-2.0, 2.0, 81))
    assert set(np.unique(far.outside)) == {0, 1}
    assert dtl_jax.plot_contour(far).axes[0].get_legend() is None


def test_profile_hatches_the_joint_range_stretch(paper_layout):
    """The paper arm's line d = 0.3: one stretch out of the joint ranges (q2 > 4 pi / 5 near the
    base, then q1 < -pi / 6), the closed form's, as one hatched span named once in the legend."""
    from dtl_jax.plots import _runs
    from twolink_reference import TwoLink

    assert _runs(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == [(1, 2), (4, 4), (7, 7)] and _runs(np.zeros(3, bool)) == []
    ref = TwoLink()
    lam = np.linspace(-2.2, 2.2, 441)
    out_of_range = [ref.ik(np.array([x, 0.3])) is not None and not ref.in_gtl(ref.ik(np.array([x, 0.3]))) for x in lam]
    lay = paper_layout.with_conveyor(offset=0.3)
    prof = dtl_jax.speed_profile(lay, lam)
    assert _runs(prof.outside == OUTSIDE_NAMES.index("joint range")) == _runs(np.array(out_of_range)) and len(_runs(np.array(out_of_range))) == 1
    gtl, dtl = dtl_jax.tracking.tracking_lines(lay, 0.4)
    fig = dtl_jax.plot_profile(prof, gtl, {0.4: dtl})
    legend = fig.axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()].count("out of the GTL: joint range") == 1
    # The legend lies beside the axes, so it never covers the curve.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    r = FigureCanvasAgg(fig).get_renderer()
    assert legend.get_window_extent(r).x0 > fig.axes[0].get_window_extent(r).x1
