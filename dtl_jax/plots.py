"""Figures: the lam-vbar profile (paper Fig. 2), feasible tracking regions (Fig. 3), contour maps (Fig. 4).

Every function returns a ``matplotlib.figure.Figure`` built without pyplot, so importing or using
this module never touches the caller's matplotlib backend or pyplot state; ``save_figure`` writes
it atomically (PNG, rendered by Agg).
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import robot as _robot
from dtl_jax._io import atomic_write
from dtl_jax.cache import Program
from dtl_jax.layout import Layout
from dtl_jax.speed import BINDING_NAMES, OUTSIDE_NAMES, SpeedProfile
from dtl_jax.sweep import ContourMap, TrackingRegion

__all__ = ["cell_geometry", "draw_cell", "plot_cell", "plot_contour", "plot_placement", "plot_profile", "plot_regions", "save_figure", "workspace_points"]

_BINDING_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def Figure(**kwargs):
    """A ``matplotlib.figure.Figure`` (matplotlib is imported on first use: a query that draws
    nothing does not pay for it)."""
    from matplotlib.figure import Figure as _Figure

    return _Figure(**kwargs)


#: Figure file formats, by file name suffix.
FIGURE_FORMATS = (".png", ".pdf", ".svg")


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> Path:
    """Write a figure atomically (temporary file, then rename), in the format its suffix names
    (``FIGURE_FORMATS``: PNG, PDF or SVG; ValueError for another suffix)."""
    path = Path(path)
    if path.suffix.lower() not in FIGURE_FORMATS:
        raise ValueError(f"{path}: a figure file is written as {', '.join(FIGURE_FORMATS)} (by its suffix), not {path.suffix or 'no suffix'}")
    atomic_write(path, lambda f: fig.savefig(f, format=path.suffix.lower()[1:], dpi=dpi, bbox_inches="tight"))
    return path


#: Hatches of the points out of the GTL where the line is reached (``OUTSIDE_NAMES`` codes).
_OUTSIDE_HATCHES = ((OUTSIDE_NAMES.index("joint range"), "////"), (OUTSIDE_NAMES.index("singular"), "xx"))


def plot_profile(profile: SpeedProfile, gtl, dtls: dict[float, list], title: str = "") -> Figure:
    """lam-vbar plot (paper Fig. 2): vbar coloured by binding constraint, v_min, GTL and DTLs
    marked; where the line is reached but out of the GTL, hatched by the reason.

    Args:
        profile: the speed profile.
        gtl: GTL intervals [(lo, hi), ...] [m].
        dtls: {speed v [m/s]: DTL(v) intervals}.
        title: figure title.
    """
    fig = Figure(figsize=(8.4, 4.2))
    ax = fig.subplots()
    lam, vbar = profile.lam, np.where(profile.in_gtl, profile.vbar, 0.0)
    ax.plot(lam, vbar, color="0.25", lw=1.0, zorder=2, label=r"$\bar v(\lambda)$")
    for code, name in enumerate(BINDING_NAMES):
        sel = profile.binding == code
        if np.any(sel):
            ax.scatter(lam[sel], vbar[sel], s=4, color=_BINDING_COLOURS[code], zorder=3, label=f"binding: {name}")
    vmin = np.where(profile.in_gtl & np.isfinite(profile.vmin), profile.vmin, np.nan)
    if np.any(vmin > 0):
        ax.plot(lam, vmin, color="tab:red", lw=1.0, ls="--", label=r"$v_{min}(\lambda)$")
    top = float(np.nanmax(vbar)) if np.any(vbar > 0) else 1.0
    for lo, hi in gtl:
        ax.annotate("", xy=(lo, -0.04 * top), xytext=(hi, -0.04 * top), arrowprops=dict(arrowstyle="<->", color="k"))
        ax.text(0.5 * (lo + hi), -0.09 * top, f"GTL ({lo:.2f}, {hi:.2f})", ha="center", va="top", fontsize=8)
    for v, ivs in sorted(dtls.items()):
        ax.axhline(v, color="0.6", lw=0.6, ls=":")
        for lo, hi in ivs:
            ax.plot([lo, hi], [v, v], color="tab:purple", lw=2.5, solid_capstyle="butt")
            ax.plot([lo, lo], [0, v], color="tab:purple", lw=0.6, ls="--")
            ax.plot([hi, hi], [0, v], color="tab:purple", lw=0.6, ls="--")
            ax.text(0.5 * (lo + hi), v + 0.015 * top, f"DTL({v:g}) [{lo:.2f}, {hi:.2f}]", ha="center", va="bottom", fontsize=8, color="tab:purple")
    # Where the line is reached but not tracked, the reason, as hatched spans: each run of grid
    # points to the midpoints with its neighbours (a single singular point gets a width too).
    order = np.argsort(lam, kind="stable")
    ls, codes = np.asarray(lam)[order], np.asarray(profile.outside)[order]
    mid = np.concatenate([ls[:1], 0.5 * (ls[1:] + ls[:-1]), ls[-1:]])  # (N + 1,) cell edges
    for code, hatch in _OUTSIDE_HATCHES:
        for n, (i, j) in enumerate(_runs(codes == code)):
            ax.axvspan(mid[i], mid[j + 1], facecolor="none", edgecolor="0.5", hatch=hatch, lw=0, zorder=1, label=f"out of the GTL: {OUTSIDE_NAMES[code]}" if n == 0 else None)
    ax.set_xlabel(r"$\lambda$ [m]")
    ax.set_ylabel(r"$\bar v$ [m/s]")
    ax.set_ylim(-0.16 * top, 1.15 * top)
    ax.grid(alpha=0.3)
    # Beside the axes, never over the curve (savefig's tight box takes it in).
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7, markerscale=3)
    ax.set_title(title)
    return fig


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """First and last indices of each run of True in a 1-D mask (ascending order)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def workspace_points(layout: Layout, samples: int = 200_000, seed: int = 0) -> np.ndarray:
    """Site positions over random joint configurations within the ranges, in the conveyor plane.

    Returns:
        (samples, 2) coordinates [m]: along ``direction`` and along ``normal``, from ``origin``
        (an arc's: along ``start`` and ``axis x start``, from ``centre``, or from the first
        joint where the centre is more than ``FAR_CENTRE_REACHES`` reaches from it).
    """
    rob = layout.robot
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(rob.q_lower), rob.q_lower, -np.pi)
    hi = np.where(np.isfinite(rob.q_upper), rob.q_upper, np.pi)
    q = rng.uniform(lo, hi, size=(samples, rob.n))
    pos = np.asarray(_site_positions(rob, jnp.asarray(q, jnp.result_type(float))))
    e1, e2, o = _plane(layout)
    rel = pos - o
    return np.stack([rel @ e1, rel @ e2], axis=1)


#: An arc whose centre lies farther than this many reaches from the first joint is drawn in
#: coordinates from the first joint (the centre's would be long numbers for a view of the arm).
FAR_CENTRE_REACHES = 10.0


def _from_first_joint(layout: Layout) -> bool:
    """Whether an arc's drawings measure from the first joint, not the centre: where the centre
    is more than ``FAR_CENTRE_REACHES`` reaches from it (a 1 km arc's ticks would read 1000.15 m,
    with matplotlib's "+1e3" offset text over the axis label)."""
    centre, base = np.asarray(layout.conveyor.centre, float), np.asarray(layout.robot.base, float)
    return bool(np.linalg.norm(centre - base) > FAR_CENTRE_REACHES * layout.robot.reach)


def _arc_origin(layout: Layout) -> np.ndarray:
    """(3,) where an arc's drawings measure from [m]: its centre or the first joint."""
    return np.asarray(layout.robot.base if _from_first_joint(layout) else layout.conveyor.centre, float)


def _plane(layout: Layout):
    """The conveyor plane's axes and origin: a line's direction and normal from its origin; an
    arc's start and axis x start from its centre (or the first joint: ``_arc_origin``)."""
    c = layout.conveyor
    if c.path == "arc":
        e1 = np.asarray(c.start, float)
        return e1, np.cross(np.asarray(c.axis, float), e1), _arc_origin(layout)
    return np.asarray(c.direction, float), np.asarray(c.normal, float), np.asarray(c.origin, float)


def _arc_xy(layout: Layout, lam, radius=None):
    """Plane coordinates (workspace_points') of an arc's points at lam (any shape), radius r."""
    r = layout.conveyor.radius if radius is None else radius
    t = np.asarray(lam, float) / r
    e1, e2, o = _plane(layout)
    shift = np.asarray(layout.conveyor.centre, float) - o  # the centre in those coordinates
    return shift @ e1 + r * np.cos(t), shift @ e2 + r * np.sin(t)


def _site_positions(rob: _robot.Robot, q: jax.Array) -> jax.Array:
    return jax.vmap(lambda x: _robot.site_pose(rob, x)[0])(q)


_site_positions = Program(_site_positions, static_argnums=(0,))


def plot_regions(layout: Layout, cmap: ContourMap, regions: list[TrackingRegion], title: str = "") -> Figure:
    """Feasible tracking regions (paper Fig. 3): {(lam, d) : v_min <= v <= vbar} shaded in the workspace.

    Args:
        layout: the workcell (for the workspace).
        cmap: a contour map over (offset, lam) covering the region.
        regions: one TrackingRegion per speed (its speed and area are shown).
    """
    ws = workspace_points(layout)
    fig = Figure(figsize=(5.2 * len(regions), 4.6))
    axes = fig.subplots(1, len(regions), squeeze=False)
    c = layout.conveyor
    for ax, reg, tag in zip(axes[0], regions, "abcdefgh"):
        ax.hexbin(ws[:, 0], ws[:, 1], gridsize=120, cmap="Greys", bins="log", mincnt=1, alpha=0.35, linewidths=0)
        ok = cmap.in_gtl & (cmap.vbar >= reg.speed) & (cmap.vmin <= reg.speed)
        # The normal is perpendicular to b, so a point's coordinate along b (from origin) is lam
        # itself; on arcs (offsets are radii) the (lam, r) grid is mapped onto the plane.
        X, Y = np.meshgrid(cmap.lam, cmap.offsets)
        if c.path == "arc":
            ok = ok & (np.abs(X) <= np.pi * Y)  # each circle once: lam beyond +-pi r repeats it
            X, Y = _arc_xy(layout, X, Y)
        ax.contourf(X, Y, ok.astype(float), levels=[0.5, 1.5], colors=["tab:blue"], alpha=0.75)
        ax.contour(X, Y, ok.astype(float), levels=[0.5], colors=["navy"], linewidths=0.8)
        ax.plot([0], [0], "k+", ms=10)
        ax.set_aspect("equal")
        e1, e2, _ = _plane(layout)
        along = "along conveyor"
        if c.path == "arc":
            along = f"from the {'first joint' if _from_first_joint(layout) else 'centre'} along start"
        ax.set_xlabel(f"{along} {tuple(round(float(x), 3) + 0.0 for x in e1)} [m]")
        ax.set_ylabel(f"{'along axis x start' if c.path == 'arc' else 'offset along'} {tuple(round(float(x), 3) + 0.0 for x in e2)} [m]")
        ax.set_title(f"({tag}) v = {reg.speed:g} m/s, area {reg.area:.3f} m$^2$", fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return fig


def plot_contour(cmap: ContourMap, levels=None, title: str = "") -> Figure:
    """Contour map of vbar over (offset d, lam) (paper Fig. 4), labelled in m/s; where the arm
    reaches the line but is out of the GTL, hatched by the reason (joint range, singular). On an
    arc, over (radius r, lam), each circle once: lam beyond +-pi r (its circle again) is blank."""
    fig = Figure(figsize=(6.4, 5.2))
    ax = fig.subplots()
    arc = cmap.path == "arc"
    once = (np.abs(np.asarray(cmap.lam))[None, :] <= np.pi * np.asarray(cmap.offsets)[:, None]) if arc else True
    vb = np.where(cmap.in_gtl & once, cmap.vbar, 0.0).T
    top = float(np.max(vb)) if np.any(vb > 0) else 1.0
    if levels is None:
        step = 0.1 if top <= 1.5 else float(np.round(top / 10, 1)) or 0.1
        levels = np.arange(step, top + 1e-9, step)
    D, Lm = np.meshgrid(cmap.offsets, cmap.lam)
    if arc:  # blank (masked), not 0 m/s: the same points again
        vb = np.ma.masked_where(~np.broadcast_to(once, cmap.vbar.shape).T, vb)
    cf = ax.contourf(D, Lm, vb, levels=np.concatenate([[0.0], levels, [max(top, levels[-1]) * 1.001]]), cmap="viridis", alpha=0.35)
    cs = ax.contour(D, Lm, vb, levels=levels, colors="k", linewidths=0.7)
    ax.clabel(cs, fmt="%.1f", fontsize=7)
    # Why the arm cannot track outside the GTL where it reaches the line: hatched by reason (a
    # joint range moves with the seed or the ranges; the reach does not). Unhatched: not reached.
    from matplotlib.patches import Patch

    hatched = []
    for code, hatch in _OUTSIDE_HATCHES:
        mask = ((np.asarray(cmap.outside) == code) & once).T
        if mask.any():
            ax.contourf(D, Lm, mask.astype(float), levels=[0.5, 1.5], colors="none", hatches=[hatch])
            hatched.append(Patch(facecolor="none", edgecolor="k", hatch=hatch, label=f"out of the GTL: {OUTSIDE_NAMES[code]}"))
    if hatched:
        ax.legend(handles=hatched, loc="upper right", fontsize=7)
    fig.colorbar(cf, ax=ax, label=r"$\bar v$ [m/s]")
    ax.set_xlabel("radius r [m]" if arc else "offset d [m]")
    ax.set_ylabel(r"$\lambda$ [m]" + (" (arc length from start)" if arc else ""))
    ax.set_title(title)
    return fig


def plot_placement(result, title: str = "") -> Figure:
    """A placement search (``optimise_placement`` or ``max_line_speed``): (a) the value each start
    reached at each step, (b) the chosen line over the workspace (site positions over the joint
    ranges, in the chosen conveyor's plane) with its GTL and DTL.

    Args:
        result: a ``PlacementResult``.
    """
    from dtl_jax.tracking import geometric_tracking_line, search_range

    lay = result.layout
    fig = Figure(figsize=(11.5, 4.6))
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.25]})
    val = result.history["value"]
    speed_mode = result.window is not None
    for s in range(val.shape[0]):
        ax1.plot(np.arange(val.shape[1]), val[s], lw=1.0, label=f"start {s}")
    s, t = result.best
    ax1.plot([t], [val[s, t]], "k*", ms=10, label="best")
    ax1.set_xlabel("step")
    ax1.set_ylabel("highest speed with the window [m/s]" if speed_mode else f"DTL({result.speed:g}) length [m]")
    ax1.set_title("(a) convergence of each start", fontsize=10)
    ax1.grid(alpha=0.3)
    if val.shape[0] <= 10:
        ax1.legend(fontsize=7)

    ws = workspace_points(lay)
    ax2.hexbin(ws[:, 0], ws[:, 1], gridsize=120, cmap="Greys", bins="log", mincnt=1, alpha=0.35, linewidths=0)
    c = lay.conveyor
    lo, hi = search_range(lay)

    def xy(a, b):
        """Plane coordinates of the path between lam = a and b."""
        if c.path == "arc":
            return _arc_xy(lay, np.linspace(a, b, 120))
        return np.array([a, b]), np.array([c.offset, c.offset])

    ax2.plot(*xy(lo, hi), color="0.4", lw=0.8, ls="--", label="chosen arc" if c.path == "arc" else "chosen line")
    for i, (a, b) in enumerate(geometric_tracking_line(lay)):
        ax2.plot(*xy(a, b), color="tab:blue", lw=2.0, solid_capstyle="butt", label="GTL" if i == 0 else None)
    for i, (a, b) in enumerate(result.dtl):
        ax2.plot(*xy(a, b), color="tab:purple", lw=4.5, solid_capstyle="butt", label=f"DTL({result.speed:.3g}): {result.dtl_length:.3f} m" if i == 0 else None)
    e1, e2, o = _plane(lay)
    base = np.asarray(lay.robot.base) - o
    ax2.plot([base @ e1], [base @ e2], "k+", ms=10, label="first joint")
    ax2.set_aspect("equal")
    ax2.set_xlabel(f"along {tuple(round(float(x), 3) + 0.0 for x in e1)} [m]")
    ax2.set_ylabel(f"along {tuple(round(float(x), 3) + 0.0 for x in e2)} [m]")
    ax2.set_title("(b) the chosen line over the workspace", fontsize=10)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    return fig


def _poses_label(geo) -> str:
    ivs, what = (geo["dtl"], "DTL") if geo["dtl"] else (geo["gtl"], "GTL")
    return f"arm at the longest {what} interval's ends and middle" if len(ivs) > 1 else f"arm at the {what}'s ends and middle"


def cell_geometry(layout: Layout, speed: float | None = None) -> dict:
    """What :func:`plot_cell` draws, as numbers: the belt, its GTL and DTL(v) stretches, the arm's
    chain of body positions (MuJoCo's ``mj_kinematics``) at the DTL's ends and middle (the GTL's
    where the DTL is empty), the first joint and the reach.

    Returns:
        dict with ``frame`` (3, 3) rows: along the belt, the offset normal, up (against gravity)
        (an arc's: its start direction, axis x start, axis); ``origin`` (3,) [m] of the
        drawing's coordinates (a line's origin; an arc's centre, or the first joint where the
        centre is more than ``FAR_CENTRE_REACHES`` reaches from it); ``belt`` (k, 3) points of
        the searched stretch [m]; ``gtl``, ``dtl`` intervals [m] and ``gtl_points``,
        ``dtl_points`` (k, 3) per interval; ``lam`` the poses' positions [m]; ``chains`` one (k, 3) array per pose (world positions [m] from the first moving body
        to the tool); ``base`` (3,); ``reach`` [m].
    """
    import mujoco

    from dtl_jax.speed import speed_profile
    from dtl_jax.tracking import search_range, tracking_lines

    rob = layout.robot
    c = layout.conveyor
    v = c.speed if speed is None else speed
    gtl, dtl = tracking_lines(layout, v)
    g = np.asarray(rob.mj_model.opt.gravity, float)
    if c.path == "arc":
        # The arc's own plane: from the centre towards lam = 0, the travel direction there, the axis.
        e1, ax = np.asarray(c.start, float), np.asarray(c.axis, float)
        e2 = np.cross(ax, e1)
        b, n, up = e1, e2, ax
        centre, origin = np.asarray(c.centre, float), _arc_origin(layout)

        def at(lam):
            t = np.asarray(lam, float)[:, None] / c.radius
            return centre + c.radius * (np.cos(t) * e1 + np.sin(t) * e2)
    else:
        b, n = np.asarray(c.direction, float), np.asarray(c.normal, float)
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.cross(b, n)
        up = up - (up @ b) * b - (up @ n) * n
        up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-9 else np.cross(b, n)
        origin = np.asarray(c.origin, float)
        foot = origin + c.offset * n

        def at(lam):
            return foot + np.asarray(lam, float)[:, None] * b
    lo, hi = search_range(layout)
    ivs = dtl or gtl
    lam = []
    if ivs:
        # The longest interval's ends and middle: across a gap the middle could be out of the GTL.
        a, z = max(ivs, key=lambda iv: iv[1] - iv[0])
        inset = 1e-6 * max(1.0, z - a)  # just inside: an interval's end may be the workspace edge
        lam = [a + inset, 0.5 * (a + z), z - inset]
    chains = []
    if lam:
        # Along a fine grid, so that the continuation walks there (3 far-apart points would each
        # be one long Newton jump); the ends and the middle of it are the poses.
        grid = np.linspace(lam[0], lam[-1], 201)
        prof = speed_profile(layout.with_speed(v), grid)
        prof_q = np.asarray(prof.q, float)[[0, 100, 200]]
        m = rob.mj_model
        d = mujoco.MjData(m)
        body = rob.site_body
        path = []
        while body > 0:
            path.append(body)
            body = int(m.body_parentid[body])
        path = path[::-1]
        for q in prof_q:
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            chains.append(np.vstack([d.xpos[path], d.site_xpos[rob.site_id][None]]))
    return dict(frame=np.stack([b, n, up]), origin=origin, belt=at(np.linspace(lo, hi, 240)),
                gtl=gtl, dtl=dtl, gtl_points=[at(np.linspace(a, z, 80)) for a, z in gtl], dtl_points=[at(np.linspace(a, z, 80)) for a, z in dtl],
                speed=v, lam=lam, chains=chains, base=np.asarray(rob.base, float), reach=float(rob.reach), path=c.path)


def plot_cell(layout: Layout, speed: float | None = None, title: str = "") -> Figure:
    """The workcell as an engineer sketches it: (a) a top view and (b) a side view of the belt
    with its GTL and DTL(v) stretches, the first joint and the reach, and the arm (its chain of
    body positions) at the DTL's ends and middle.

    Args:
        layout: the workcell.
        speed: the line speed of the DTL [m/s] (default: the layout's).
        title: figure title (default: the layout's name, offset and speed).
    """
    return draw_cell(layout, cell_geometry(layout, speed), title)


def draw_cell(layout: Layout, geo: dict, title: str = "") -> Figure:
    """:func:`plot_cell`'s figure from ``geo``, :func:`cell_geometry`'s result for ``layout``
    (for a caller that also reports its GTL and DTL: one query, not two)."""
    F, o = geo["frame"], geo["origin"]

    def coords(p, axes):
        return (np.atleast_2d(p) - o) @ F[list(axes)].T

    fig = Figure(figsize=(11.5, 5.4))
    top, side = fig.subplots(1, 2)
    arc = geo["path"] == "arc"
    names_top = ("start", "axis x start") if arc else ("along the belt", "offset")
    names_side = ("start", "axis") if arc else ("along the belt", "up")
    frm = ", from the first joint" if arc and _from_first_joint(layout) else ""
    for ax, axes, names in ((top, (0, 1), names_top), (side, (0, 2), names_side)):
        belt = coords(geo["belt"], axes)
        ax.plot(belt[:, 0], belt[:, 1], color="0.55", lw=7, solid_capstyle="butt", alpha=0.5, label="belt (searched stretch)")
        for i, pts in enumerate(geo["gtl_points"]):
            s = coords(pts, axes)
            ax.plot(s[:, 0], s[:, 1], color="tab:blue", lw=3.5, solid_capstyle="butt", label="GTL" if i == 0 else None)
        for i, pts in enumerate(geo["dtl_points"]):
            s = coords(pts, axes)
            ax.plot(s[:, 0], s[:, 1], color="tab:purple", lw=6, solid_capstyle="butt", alpha=0.85,
                    label=f"DTL({geo['speed']:g} m/s)" if i == 0 else None)
        for k, ch in enumerate(geo["chains"]):
            xy = coords(ch, axes)
            ax.plot(xy[:, 0], xy[:, 1], "-o", color="k" if k == 1 else "0.45", lw=2.2 if k == 1 else 1.4, ms=3,
                    label=_poses_label(geo) if k == 0 else None)
        base = coords(geo["base"], axes)[0]
        ax.plot([base[0]], [base[1]], "ks", ms=7, label="first joint")
        reach_line = None
        if axes == (0, 1):
            t = np.linspace(0, 2 * np.pi, 200)
            (reach_line,) = ax.plot(base[0] + geo["reach"] * np.cos(t), base[1] + geo["reach"] * np.sin(t), color="0.3", lw=0.7, ls=":", label="reach bound")
        # The view: the arm, the first joint and the GTL (the reach bound and the searched belt
        # are upper bounds, often far larger), padded.
        stretch = np.vstack(geo["gtl_points"]) if geo["gtl_points"] else geo["belt"]
        pts = coords(np.vstack([np.vstack(geo["chains"]) if geo["chains"] else geo["base"][None], geo["base"][None], stretch]), axes)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.15 * max(float(np.max(hi - lo)), 0.2)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        if reach_line is not None:  # in the legend only where the view shows some of it
            x, y = reach_line.get_data()
            if not np.any((x >= lo[0] - pad) & (x <= hi[0] + pad) & (y >= lo[1] - pad) & (y <= hi[1] + pad)):
                reach_line.set_label("_reach bound (outside the view)")
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{names[0]} {tuple(round(float(x), 3) + 0.0 for x in F[axes[0]])} [m]{frm}")
        ax.set_ylabel(f"{names[1]} {tuple(round(float(x), 3) + 0.0 for x in F[axes[1]])} [m]{frm}")
        ax.grid(alpha=0.3)
    top.set_title("(a) top view", fontsize=10)
    side.set_title("(b) side view", fontsize=10)
    handles, labels = top.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.2)
    c = layout.conveyor
    where = f"arc of radius {c.radius:g} m" if arc else f"offset {c.offset:g} m"
    fig.suptitle(title or f"{layout.name}: {where}, v = {geo['speed']:g} m/s")
    return fig
