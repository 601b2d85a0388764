"""Figures: what they show beyond the arrays (which the other modules' tests check)."""

import numpy as np

import dtl_jax
from dtl_jax import OUTSIDE_NAMES


def test_contour_map_hatches_points_out_of_the_gtl_by_reason(paper_layout, tmp_path):
    """The paper arm's offsets 0.2-1.3 m: near the base the elbow needs q2 > 4 pi / 5 (out of
    its range), which the map hatches and names; beyond reach nothing is hatched."""
    cm = dtl_jax.contour_map(paper_layout, np.linspace(0.2, 1.3, 12), np.linspace(-2.0, 2.0, 81))
    assert (cm.outside == OUTSIDE_NAMES.index("joint range")).any() and (cm.outside == OUTSIDE_NAMES.index("not reached")).any()
    fig = dtl_jax.plot_contour(cm)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["out of the GTL: joint range"]
    assert dtl_jax.save_figure(fig, tmp_path / "c.png").stat().st_size > 0
    # A map entirely in the GTL or beyond reach: no legend.
    far = dtl_jax.contour_map(paper_layout, np.linspace(1.0, 1.3, 4), np.linspace(-2.0, 2.0, 81))
    assert set(np.unique(far.outside)) == {0, 1}
    assert dtl_jax.plot_contour(far).axes[0].get_legend() is None
