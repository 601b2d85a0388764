"""Reproduce Section IV of the paper: Figs. 2-4 and its numbers, on the bundled two-link layout."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dtl_jax import plots
from dtl_jax._io import metadata, write_json
from dtl_jax.cache import in_background
from dtl_jax.layout import Layout, bundled_layout, load_layout
from dtl_jax.speed import speed_profile
from dtl_jax.sweep import contour_map, prepare_tracking_region, tracking_region
from dtl_jax.tracking import dynamic_tracking_line, geometric_tracking_line, search_range

__all__ = ["PAPER_VALUES", "check_paper_layout", "default_layout_path", "offset_range", "max_vbar", "reproduce_paper"]

#: What the paper reports (Section IV), read from its text.
PAPER_VALUES = {
    "gtl": [-1.52, 1.52],
    "dtl_0.4": [-1.35, 1.33],
    "dtl_0.7": [-1.18, 1.02],
    "max_vbar_at_d_1.3": 1.0,
}


def default_layout_path() -> Path:
    """The bundled paper layout, ``paper_2link`` (package data; ``layouts/`` of the source tree)."""
    return bundled_layout("paper_2link")


def check_paper_layout(layout: Layout) -> None:
    """ValueError unless ``layout`` is an arm that the paper's Section IV applies to: a planar
    two-link arm (2 joints, task = ["x", "y"], the second joint's range bounded above: eq. (37))
    on a straight conveyor, as ``paper_2link`` and ``paper_2link_rods``."""
    c, rob = layout.conveyor, layout.robot
    wrong = []
    if c.path != "line":
        wrong.append(f"an {c.path} conveyor")
    if layout.n != 2 or tuple(layout.task) != ("x", "y"):
        wrong.append(f"{layout.n} joints with task = {list(layout.task)}")
    elif not np.isfinite(rob.q_upper[1]):
        wrong.append("an unlimited second joint")
    if wrong:
        raise ValueError(f"reproduce-paper: {layout.source or layout.name}: the paper's example needs a planar two-link arm (2 joints, task = ['x', 'y'], "
                         f"a second joint with an upper limit) on a straight conveyor, as paper_2link; this layout has {' and '.join(wrong)}. "
                         "For other arms: dtl-jax profile, contour and sweep")


def offset_range(layout: Layout) -> tuple[float, float]:
    """Eq. (37): sqrt(l1^2 + l2^2 - 2 l1 l2 cos(pi - q2max)) <= d <= l1 + l2, from the MJCF.

    l1 is the offset of the second body from the first, l2 the site's offset on the second body.
    """
    m = layout.robot.mj_model
    site_body = layout.robot.site_body
    l1 = float(np.linalg.norm(m.body_pos[site_body]))
    l2 = float(np.linalg.norm(m.site_pos[layout.robot.site_id]))
    q2max = float(layout.robot.q_upper[1])
    return float(np.sqrt(l1**2 + l2**2 - 2 * l1 * l2 * np.cos(np.pi - q2max))), l1 + l2


def max_vbar(layout: Layout, lo: float, hi: float, points: int = 2048) -> tuple[float, float]:
    """Largest vbar on [lo, hi] and where: a grid, then a finer grid around the best point.

    Returns:
        (vbar_max [m/s], lam at the maximum [m]); accurate to about ((hi - lo) / points)^2 / points in lam.
    """
    lam = np.linspace(lo, hi, points)
    p = speed_profile(layout, lam)
    i = int(np.argmax(p.vbar))
    h = 2 * (hi - lo) / (points - 1)
    fine = np.linspace(lam[i] - h, lam[i] + h, points)
    pf = speed_profile(layout, fine)
    j = int(np.argmax(pf.vbar))
    return float(pf.vbar[j]), float(fine[j])


def reproduce_paper(out_dir: str | os.PathLike, layout: Layout | str | os.PathLike | None = None, *, offsets: int = 161, lam_points: int = 401) -> dict:
    """Write fig2.png, fig3.png, fig4.png and paper.json for the paper's example (Section IV).

    Args:
        out_dir: output directory (created).
        layout: the layout or its path; default the bundled ``paper_2link.toml``.
        offsets: number of offsets d over eq. (37) for Figs. 3-4 and the region areas.
        lam_points: number of lam values per line in the contour map.

    Returns:
        The dict written to paper.json.
    """
    out = Path(out_dir)
    if layout is None:
        layout = default_layout_path()
    if not isinstance(layout, Layout):
        layout = load_layout(layout)
    check_paper_layout(layout)
    lay = layout.with_conveyor(offset=1.3)
    d_lo, d_hi = offset_range(layout)
    ds = np.linspace(d_lo, d_hi, offsets)
    # The contour map and the regions' program (the largest) in two more threads meanwhile: a
    # first run's wall time is its programs' compile times, and XLA compiles without Python's
    # lock (a first run 72 -> 46 s on 2 cores, BENCHMARKS.md).
    maps: list = []
    with in_background(prepare_tracking_region, layout, ds, 0.5, quiet=True), \
            in_background(lambda: maps.append(contour_map(layout, ds, np.linspace(*search_range(layout), lam_points)))):
        gtl = geometric_tracking_line(lay)
        dtl = {v: dynamic_tracking_line(lay, v) for v in (0.4, 0.7)}
        span = (gtl[0][0] - 0.05, gtl[-1][1] + 0.05) if gtl else (-2.0, 2.0)
        prof = speed_profile(lay, np.linspace(*span, 1601))
        vmax, lam_at = max_vbar(lay, *span)
        plots.save_figure(plots.plot_profile(prof, gtl, dtl, title=f"{layout.name}: d = 1.3 m"), out / "fig2.png")
    (cm,) = maps
    regions = [tracking_region(layout, ds, v) for v in (0.5, 0.7)]
    plots.save_figure(plots.plot_regions(layout, cm, regions, title=f"{layout.name}: feasible tracking regions"), out / "fig3.png")
    plots.save_figure(plots.plot_contour(cm, title=rf"{layout.name}: contour map of $\bar v$ [m/s]"), out / "fig4.png")

    result = metadata(layout) | {
        "units": {"lam": "m", "offset": "m", "speed": "m/s", "area": "m^2"},
        "offset": 1.3,
        "gtl": [list(iv) for iv in gtl],
        "dtl_0.4": [list(iv) for iv in dtl[0.4]],
        "dtl_0.7": [list(iv) for iv in dtl[0.7]],
        "max_vbar_at_d_1.3": vmax,
        "lam_of_max_vbar": lam_at,
        "offset_range_eq37": [d_lo, d_hi],
        "region_area_v_0.5": regions[0].area,
        "region_area_v_0.7": regions[1].area,
        "paper": PAPER_VALUES,
    }
    write_json(out / "paper.json", result)
    return result
