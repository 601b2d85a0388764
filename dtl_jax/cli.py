"""The ``dtl-jax`` command line.

Bad input (a layout, an argument) prints one line on stderr and exits with code 2; ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

EXAMPLES = {
    "reproduce-paper": "example: dtl-jax reproduce-paper --out results/",
    "profile": "example: dtl-jax profile layouts/paper_2link.toml --offset 1.3 --speed 0.4 --out profile.png --json profile.json",
    "contour": "example: dtl-jax contour layouts/paper_2link.toml --offsets 0.62:2:81 --lam -2:2:201 --out contour.png --npz contour.npz",
    "dtl": "example: dtl-jax dtl layouts/paper_2link.toml --speed 0.7",
    "draw": "example: dtl-jax draw layouts/ur5e_conveyor.toml --out cell.png  (top and side views: belt, GTL, DTL(v), the arm at the DTL's ends and middle)",
    "sweep": "example: dtl-jax sweep layouts/ur5e_conveyor.toml --offsets 0.3:0.8:51 --lam -0.8:0.8:401 --directions '0,1,0;0.2,0.98,0' --out sweep.npz\n"
             "(Ctrl-C or SIGTERM keeps the finished chunks in OUT.partial.npz; the same command with --resume continues)",
    "layouts": "examples:\n  dtl-jax layouts                          # the bundled layouts\n"
               "  dtl-jax layouts copy ur5e_conveyor cell/ # cell/ur5e_conveyor.toml and cell/robots/ur5e.xml, to edit\n"
               "Every command also takes a bundled layout by name: dtl-jax dtl paper_2link --speed 0.7",
    "cache": "examples:\n  dtl-jax cache            # where the program cache is, and its size\n  dtl-jax cache --clear    # delete its entries",
    "optimise": "examples:\n  dtl-jax optimise layouts/paper_2link.toml --speed 0.4 --vary offset --out best.toml --figure best.png\n"
                "  dtl-jax optimise layouts/ur5e_conveyor.toml --window 0.8 --vary offset,height --bounds height=-0.3:0.3 --out fast.toml",
}


class Terminated(KeyboardInterrupt):
    """SIGTERM (a batch scheduler's stop, ``kill``) during a sweep: handled as Ctrl-C is, so the
    finished chunks are kept in the checkpoint."""


class _StopOnSignal:
    """The sweep's signal handlers: each records its signal in ``stop`` (the sweep's stop flag)
    before raising, so that a stop whose exception is lost still stops the sweep at its next
    chunk. Python loses an exception raised by a handler that runs inside a garbage collector
    callback (JAX registers one): it prints "Exception ignored in gc callback" and goes on."""

    def __init__(self):
        import threading

        self.stop = threading.Event()
        self.signum = None

    def __call__(self, signum, frame):
        import signal

        self.signum = signum
        self.stop.set()
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


class UsageError(ValueError):
    """A bad command-line argument."""


#: Most points on one --offsets/--lam axis: 10^8 points of results alone take about 1 GB.
MAX_AXIS_POINTS = 10**8
#: Most optimiser starts (searched at once, each with its grid of 512 points and its gradient).
MAX_STARTS = 10**4
#: The file each output flag writes, by its suffix (figures: plots.FIGURE_FORMATS).
DATA_SUFFIXES = {("sweep", "out"): ".npz", ("optimise", "out"): ".toml", ("contour", "npz"): ".npz"}


def _axis(text: str, name: str):
    import numpy as np

    parts = text.split(":")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise UsageError(f"--{name} {text!r}: expected A:B:N (start, stop, number of points), e.g. -2:2:201") from None
    if len(parts) != 3 or n < 2 or not (np.isfinite(a) and np.isfinite(b)) or b <= a:
        raise UsageError(f"--{name} {text!r}: expected A:B:N with A < B finite and N >= 2")
    if n > MAX_AXIS_POINTS:
        raise UsageError(f"--{name} {text!r}: N = {n} points; at most {MAX_AXIS_POINTS:.0e} on one axis")
    return np.linspace(a, b, n)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dtl-jax", description="Dynamic tracking lines of robot arms on conveyors (JAX + MuJoCo MJX).")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--float32", action="store_true", help="compute in float32 (default: float64)")
    p.add_argument("--cache-dir", type=Path, help="keep compiled programs here (default: ${DTL_JAX_CACHE_DIR}, else the user cache folder)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write compiled programs (also: DTL_JAX_CACHE_DIR=off)")
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, help_):
        sp = sub.add_parser(name, help=help_, description=help_, epilog=EXAMPLES[name], formatter_class=argparse.RawDescriptionHelpFormatter)
        sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
        sp.add_argument("--float32", action="store_true", default=argparse.SUPPRESS, help="compute in float32")
        sp.add_argument("--cache-dir", type=Path, default=argparse.SUPPRESS, help="keep compiled programs here")
        sp.add_argument("--no-cache", action="store_true", default=argparse.SUPPRESS, help="neither read nor write compiled programs")
        return sp

    rp = add("reproduce-paper", "Reproduce Section IV of the paper: fig2-4 and paper.json.")
    rp.add_argument("--out", required=True, type=Path, help="output directory")
    rp.add_argument("--layout", type=Path, default=None, help="layout: a planar two-link arm on a straight conveyor, as the paper's (default: the bundled paper_2link)")

    pp = add("profile", "Plot vbar (and v_min) along a conveyor line, with GTL and DTL.")
    pp.add_argument("layout", type=Path)
    pp.add_argument("--offset", type=float, help="conveyor offset d [m] (default: the layout's)")
    pp.add_argument("--speed", type=float, help="line speed v [m/s] (default: the layout's)")
    pp.add_argument("--points", type=int, default=1601, help="points along the line")
    pp.add_argument("--grid", type=int, default=None, help="grid points bracketing the GTL/DTL ends (default 2048; more for an arc far larger than the reach)")
    pp.add_argument("--out", required=True, type=Path, help="PNG file")
    pp.add_argument("--json", type=Path, help="also write the numbers as JSON")
    pp.add_argument("--cell", type=Path, help="also draw the workcell (PNG, as dtl-jax draw)")

    cp = add("contour", "Contour map of vbar over (offset, lam).")
    cp.add_argument("layout", type=Path)
    cp.add_argument("--offsets", help="A:B:N offsets [m] (default: 81 around the layout's offset, +- reach; on an arc its radii, r +- reach within [r/4, 2r])")
    cp.add_argument("--lam", help="A:B:N positions along the line [m], e.g. --lam -2:2:201; default: the search range, 201 points (on an arc, the circles' stretches within reach, or every circle once)")
    cp.add_argument("--out", required=True, type=Path, help="PNG file")
    cp.add_argument("--npz", type=Path, help="also write the arrays as NPZ")

    wp = add("draw", "Draw the workcell: top and side views of the belt with its GTL and DTL(v), the arm at the DTL's ends and middle, the first joint and the reach bound (where it is in view).")
    wp.add_argument("layout", type=Path)
    wp.add_argument("--offset", type=float, help="conveyor offset d [m] (default: the layout's)")
    wp.add_argument("--speed", type=float, help="line speed v [m/s] (default: the layout's)")
    wp.add_argument("--out", required=True, type=Path, help="PNG file")

    dp = add("dtl", "Print the GTL and DTL(v) intervals as JSON.")
    dp.add_argument("layout", type=Path)
    dp.add_argument("--offset", type=float, help="conveyor offset d [m] (default: the layout's)")
    dp.add_argument("--speed", type=float, help="line speed v [m/s] (default: the layout's)")
    dp.add_argument("--grid", type=int, default=None, help="grid points bracketing the GTL/DTL ends (default 2048; more for an arc far larger than the reach)")

    sw = add("sweep", "eps, vbar, v_min and the binding constraint over offsets x lam (and directions, origins), saved as NPZ.")
    sw.add_argument("layout", type=Path)
    sw.add_argument("--offsets", help="A:B:N offsets [m] (default: the layout's offset)")
    sw.add_argument("--lam", help="A:B:N positions along the lines [m], e.g. --lam -2:2:201 (default: the search range, 2048 points)")
    sw.add_argument("--directions", help="belt directions 'x,y,z;x,y,z;...' (default: the layout's)")
    sw.add_argument("--origins", help="conveyor origins 'x,y,z;...' [m] (default: the layout's)")
    sw.add_argument("--chunk-points", type=int, help="points per chunk")
    sw.add_argument("--out", required=True, type=Path, help="NPZ file (dtl_jax.load_sweep reads it)")
    sw.add_argument("--resume", action="store_true", help="continue an interrupted sweep from OUT.partial.npz")

    op = add("optimise", "Place the conveyor for the longest DTL at a speed (--speed), or for the highest speed with a "
                         "tracking window (--window), by gradient search; write the best layout as TOML and a figure.")
    op.add_argument("layout", type=Path)
    goal = op.add_mutually_exclusive_group()
    goal.add_argument("--speed", type=float, help="line speed v [m/s] whose DTL to lengthen (default: the layout's)")
    goal.add_argument("--window", type=float, help="tracking window [m]: find the highest speed that has one")
    op.add_argument("--vary", default=None, help="parameters, comma-separated, from offset [m], height [m], direction [rad], pitch [rad] (default: offset,direction); "
                                                 "for an arc conveyor from centre_u, centre_v, radius [m], angle [rad] (default: centre_u,centre_v,radius)")
    op.add_argument("--bounds", default="", help="NAME=LO:HI,... overriding the default bounds, e.g. offset=0:2,direction=-0.5:0.5")
    op.add_argument("--objective", choices=("total", "longest"), default="total",
                    help="with --speed: lengthen the DTL's total length (default) or its longest interval (an arm tracks a part over one interval)")
    op.add_argument("--starts", type=int, default=8, help="starting placements, searched at once (default 8)")
    op.add_argument("--steps", type=int, default=200, help="optimizer steps (default 200)")
    op.add_argument("--out", required=True, type=Path, help="TOML file for the best layout")
    op.add_argument("--figure", type=Path, help="PNG: convergence of each start, and the chosen line with its DTL")
    op.add_argument("--json", type=Path, help="also write the result (parameters, DTL, history) as JSON")
    op.add_argument("--cell", type=Path, help="also draw the chosen workcell (PNG, as dtl-jax draw)")
    la = add("layouts", "List the bundled layouts, or copy one (with its robot file) into a folder to edit.")
    la.add_argument("action", nargs="?", help="copy NAME DIR")
    la.add_argument("name", nargs="?", help="the bundled layout to copy")
    la.add_argument("dir", nargs="?", type=Path, help="the folder to copy it into (made if missing)")
    la.add_argument("--force", action="store_true", help="overwrite files that exist in DIR")
    ca = add("cache", "Show where compiled programs are kept and their size, or clear them.")
    ca.add_argument("--clear", action="store_true", help="delete the cache's entries")
    return p


def _writable(path: Path | None, flag: str, *, directory: bool = False) -> None:
    """Check before any computation that ``path`` can be written (the missing directories are made
    at writing time), so that a long run never ends without its result."""
    if path is None:
        return
    try:
        _check_writable(path, flag, directory)
    except OSError as exc:  # a name the file system refuses even to look up (too long, say)
        raise UsageError(f"{flag} {path}: {exc.strerror or exc}") from None


def _check_writable(path: Path, flag: str, directory: bool) -> None:
    if not directory and path.is_dir():
        raise UsageError(f"{flag} {path}: is a directory; give a file name")
    if directory and path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path}: is a file; give a directory")
    target = path if directory else path.parent
    while not target.exists():
        target = target.parent
    if not target.is_dir():
        raise UsageError(f"{flag} {path}: cannot create the directory, {target} is a file")
    # Try it: permission bits (os.access) say nothing of read-only mounts, /proc or root's rights.
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=target):
            pass
    except OSError as exc:
        # The system's reason as its own words: on /proc it is "No such file or directory".
        raise UsageError(f"{flag} {path}: the directory {target} is not writable (creating a file there failed: {exc.strerror or exc})") from None


def _distinct_outputs(args) -> None:
    """Refuse two outputs that are one file, or an output that is the input layout: one result
    would overwrite another (or the layout), and be lost."""
    seen = {}
    if getattr(args, "layout", None) is not None:
        seen[Path(args.layout).resolve()] = "the input layout"
    for flag in ("out", "json", "npz", "figure", "cell"):
        path = getattr(args, flag, None)
        if path is None:
            continue
        key = Path(path).resolve()
        if key in seen:
            raise UsageError(f"--{flag} {path}: is also {seen[key]}; give each output a file of its own")
        seen[key] = f"--{flag}"


def _finite(value: float | None, flag: str, unit: str, *, positive: bool = False) -> None:
    import math

    if value is None:
        return
    if not math.isfinite(value) or (positive and not value > 0):
        raise UsageError(f"{flag} {value}: must be a {'positive ' if positive else ''}finite number [{unit}]")


def _where(lay) -> str:
    """A figure title: the layout and where its conveyor is."""
    c = lay.conveyor
    if c.path == "arc":
        return f"{lay.name}: arc of radius {c.radius:g} m (lam = arc length)"
    return f"{lay.name}: offset {c.offset:g} m"


def _layout_path(path: Path) -> Path:
    """A layout argument: the file, else the bundled layout it names (said on stderr)."""
    from dtl_jax.layout import resolve_layout_path

    p, bundled = resolve_layout_path(path)
    if bundled:
        print(f"{path}: not a file here; using the bundled layout {p.stem} ({p})", file=sys.stderr)
    return p


def _layouts(args) -> None:
    import dtl_jax

    if args.action not in (None, "copy"):
        raise UsageError(f"layouts {args.action}: unknown; to copy one, say 'dtl-jax layouts copy NAME DIR'")
    if args.action is None:
        for name, path in dtl_jax.bundled_layouts().items():
            lay = dtl_jax.load_layout(path)
            print(f"{name:<24} {lay.robot.n}-joint {lay.mjcf.name:<20} {lay.description}")
        print(f"(in {next(iter(dtl_jax.bundled_layouts().values())).parent}; copy one with: dtl-jax layouts copy NAME DIR)")
        return
    if not args.name or args.dir is None:
        raise UsageError("layouts copy: give NAME and DIR, e.g. dtl-jax layouts copy paper_2link mycell/")
    _writable(args.dir, "DIR", directory=True)
    out = dtl_jax.copy_bundled_layout(args.name, args.dir, overwrite=args.force)
    print(f"wrote {out} and its robot; run e.g.: dtl-jax dtl {out}")


def _layout(args):
    import dtl_jax
    from dtl_jax.layout import LayoutError

    _finite(getattr(args, "offset", None), "--offset", "m")
    _finite(getattr(args, "speed", None), "--speed", "m/s", positive=True)
    lay = dtl_jax.load_layout(args.layout)
    changes = {}
    if getattr(args, "offset", None) is not None:
        if lay.conveyor.path == "arc":
            raise UsageError(f"--offset: {args.layout} is an arc conveyor, which has no offset (its size is conveyor.radius: change it there, or sweep radii with dtl-jax sweep --offsets)")
        changes["offset"] = args.offset
    if getattr(args, "speed", None) is not None:
        changes["speed"] = args.speed
    try:
        return lay.with_conveyor(**changes) if changes else lay
    except LayoutError as exc:
        # The layout loaded as it is: what is wrong is the flags' values (an offset too far, or
        # one that leaves a planar arm's plane along the layout's normal), not the file.
        flags = " ".join(f"--{k} {v:g}" for k, v in changes.items())
        raise UsageError(f"{flags}: {exc.problem} (layout {args.layout}, {exc.key})") from None


def _run(args) -> None:
    import numpy as np

    import dtl_jax
    from dtl_jax._io import atomic_write, metadata, write_json

    if getattr(args, "layout", None) is not None:
        args.layout = _layout_path(args.layout)
    if args.command != "reproduce-paper":
        for flag in ("out", "json", "npz", "figure", "cell"):
            _writable(getattr(args, flag, None), f"--{flag}")
        _distinct_outputs(args)
    from dtl_jax.plots import FIGURE_FORMATS

    figures = {"profile": ("out", "cell"), "contour": ("out",), "draw": ("out",), "optimise": ("figure", "cell")}.get(args.command, ())
    for flag in figures:
        path = getattr(args, flag, None)
        if path is not None and path.suffix.lower() not in FIGURE_FORMATS:
            raise UsageError(f"--{flag} {path}: a figure is written as {', '.join(FIGURE_FORMATS)} (by the suffix), not {path.suffix or 'no suffix'}")
    for (command, flag), suffix in DATA_SUFFIXES.items():
        path = getattr(args, flag, None) if args.command == command else None
        if path is not None and path.suffix.lower() != suffix:
            raise UsageError(f"--{flag} {path}: {command} writes a {suffix} file; give a name ending in {suffix}")
    json_path = getattr(args, "json", None)
    if json_path is not None and json_path.suffix.lower() != ".json":
        raise UsageError(f"--json {json_path}: give a name ending in .json")
    if args.command == "reproduce-paper":
        _writable(args.out, "--out", directory=True)
        for name in ("fig2.png", "fig3.png", "fig4.png", "paper.json"):  # the files it writes
            _writable(args.out / name, "--out")
        res = dtl_jax.reproduce_paper(args.out, args.layout)
        print(f"wrote {args.out}/fig2.png fig3.png fig4.png paper.json")
        print(f"GTL {res['gtl']}  DTL(0.4) {res['dtl_0.4']}  DTL(0.7) {res['dtl_0.7']}  max vbar {res['max_vbar_at_d_1.3']:.4f} m/s")
        return
    if args.command == "cache":
        return _cache(args)
    if args.command == "layouts":
        return _layouts(args)
    if args.command == "optimise":
        return _optimise(args)
    if args.command == "sweep":
        return _sweep(args)
    lay = _layout(args)
    if args.command == "draw":
        from dtl_jax.plots import cell_geometry, draw_cell

        geo = cell_geometry(lay)
        dtl_jax.save_figure(draw_cell(lay, geo), args.out)
        print(f"wrote {args.out}", flush=True)
        _note_empty(lay, geo["gtl"], None, geo["dtl"])  # the figure's own stretches
        return
    if args.command == "profile":
        _point_count(args.points, "--points")
        gtl, dtl = dtl_jax.tracking.tracking_lines(lay, grid=_grid(args.grid))
        lo, hi = (gtl[0][0], gtl[-1][1]) if gtl else dtl_jax.search_range(lay)
        pad = 0.03 * (hi - lo)
        if lay.conveyor.path == "arc":  # at most one turn: padding a whole circle drew its ends twice
            pad = max(0.0, min(pad, 0.5 * (2 * np.pi * lay.conveyor.radius - (hi - lo))))
        prof = dtl_jax.speed_profile(lay, np.linspace(lo - pad, hi + pad, args.points))
        v = lay.conveyor.speed
        dtl_jax.save_figure(dtl_jax.plot_profile(prof, gtl, {v: dtl}, title=_where(lay)), args.out)
        if args.json:
            fin = lambda x: [float(a) if np.isfinite(a) else None for a in x]  # noqa: E731
            write_json(args.json, metadata(lay) | {
                "units": {"lam": "m", "vbar": "m/s", "vmin": "m/s", "eps": "s/m"},
                **({"radius": lay.conveyor.radius} if lay.conveyor.path == "arc" else {"offset": lay.conveyor.offset}), "speed": v, "gtl": [list(i) for i in gtl], "dtl": [list(i) for i in dtl],
                "lam": fin(prof.lam), "vbar": fin(prof.vbar), "vmin": fin(prof.vmin), "eps": fin(prof.eps),
                "binding": prof.binding_names, "binding_joint": [int(j) for j in prof.binding_joint], "outside": prof.outside_names,
            })
        if args.cell:
            dtl_jax.save_figure(dtl_jax.plot_cell(lay), args.cell)
        wrote = " ".join(str(x) for x in (args.out, args.json, args.cell) if x)
        print(f"GTL {gtl}\nDTL({v:g}) {dtl}\nwrote {wrote}", flush=True)
        _note_empty(lay, gtl, prof, dtl)
    elif args.command == "contour":
        c = lay.conveyor
        if args.offsets is not None:
            offsets = _axis(args.offsets, "offsets")
        elif c.path == "arc":  # the radius is an arc's offset axis: +- reach, within [r/4, 2r]
            reach = lay.robot.reach
            offsets = np.linspace(max(0.25 * c.radius, c.radius - reach), min(2.0 * c.radius, c.radius + reach), 81)
        else:
            offsets = np.linspace(c.offset - lay.robot.reach, c.offset + lay.robot.reach, 81)
        if args.lam is not None:
            lam = _axis(args.lam, "lam")
        else:  # a line's search range; on an arc, sweep.arc_lam_range
            from dtl_jax.sweep import arc_lam_range

            lam = np.linspace(*(arc_lam_range(lay, offsets) if c.path == "arc" else dtl_jax.search_range(lay)), 201)
        try:
            cm = dtl_jax.contour_map(lay, offsets, lam)
        except ValueError as exc:  # the axes' checks, in the flags' words
            raise UsageError(_flag_words(str(exc))) from None
        dtl_jax.save_figure(dtl_jax.plot_contour(cm, title=rf"{lay.name}: $\bar v$ [m/s]"), args.out)
        if args.npz:
            import json

            meta = json.dumps(metadata(lay) | {"units": {"offsets": "m", "lam": "m", "vbar": "m/s", "vmin": "m/s", "in_gtl": "bool", "binding": "index into BINDING_NAMES, -1 outside", "outside": "index into OUTSIDE_NAMES (why a point is outside the GTL)"}})
            atomic_write(args.npz, lambda f: np.savez(f, offsets=cm.offsets, lam=cm.lam, vbar=cm.vbar, vmin=cm.vmin, in_gtl=cm.in_gtl, binding=cm.binding, outside=cm.outside, meta=np.array(meta)))
        print(f"wrote {args.out}")
    elif args.command == "dtl":
        import json

        gtl, dtl = dtl_jax.tracking.tracking_lines(lay, grid=_grid(args.grid))
        c = lay.conveyor
        where = {"radius": c.radius} if c.path == "arc" else {"offset": c.offset}
        print(json.dumps({"layout": lay.name, "path": c.path} | where | {"speed": c.speed, "gtl": gtl, "dtl": dtl}), flush=True)
        _note_empty(lay, gtl, None, dtl, grid=_grid(args.grid))  # after the answer: a diagnostic never costs it


def _note_empty(lay, gtl, prof=None, dtl=None, grid=None) -> None:
    """Where the GTL or the DTL is empty, say why on stderr (an answer of [] alone leaves a user
    guessing): for the GTL, how many points of a grid over the line (the profile's, else the
    search grid) are not reached, out of a joint range or singular; for the DTL, the range of
    vbar and v_min over the GTL's points, against the line speed."""
    if gtl and (dtl or dtl is None):
        return
    import numpy as np

    import dtl_jax

    if prof is None:  # the query's own grid, so that the counts are of the points it saw
        prof = dtl_jax.speed_profile(lay, np.linspace(*dtl_jax.search_range(lay), grid or dtl_jax.tracking.GRID))
    if not gtl:
        path = "arc" if lay.conveyor.path == "arc" else "line"
        counts = np.bincount(prof.outside, minlength=len(dtl_jax.OUTSIDE_NAMES))
        why = ", ".join(f"{counts[k]} {name}" for k, name in enumerate(dtl_jax.OUTSIDE_NAMES) if k)
        if counts[0]:  # (cannot happen on the query's grid; a profile's finer one can hold a sliver)
            print(f"dtl-jax: note: no GTL interval was found, though {counts[0]} of {prof.lam.size} grid points are in the GTL ({why}): pass a finer --grid", file=sys.stderr)
            return
        print(f"dtl-jax: note: no point of the {path} is in the GTL (of {prof.lam.size} grid points: {why})", file=sys.stderr)
        return
    v, inside = lay.conveyor.speed, prof.in_gtl
    if not inside.any():  # the GTL narrower than the grid's spacing
        return
    i = int(np.argmax(np.where(inside, prof.vbar, -np.inf)))
    j = int(np.argmin(np.where(inside, prof.vmin, np.inf)))
    top, low = float(prof.vbar[i]), float(prof.vmin[j])
    if top == 0:  # no speed at all: say which torque cannot hold the arm, or that the band is empty
        load = np.abs(np.asarray(prof.g)) / np.asarray(lay.torque)  # (N, n): gravity / limit
        worst = np.where(inside, load.max(axis=1), np.inf)
        k = int(np.argmin(worst))
        if worst[k] > 1:
            jj = int(np.argmax(load[k]))
            why = (f"no speed is feasible on the GTL: holding the arm against gravity needs more torque than a limit at every point "
                   f"(at best, lam = {float(prof.lam[k]):.4g} m, joint {lay.robot.joint_names[jj]!r} needs {abs(float(prof.g[k][jj])):.4g} of its {lay.torque[jj]:.4g} N m or N)")
        else:
            parts = {"velocity": prof.eps_velocity, "acceleration": prof.eps_acceleration, "torque": prof.eps_torque}
            dead = [k for k, e in parts.items() if not np.isfinite(np.asarray(e)[inside]).any()]
            if dead:  # eps = inf, not v_min > vbar: a limit so small that 1 / limit overflows
                why = (f"no speed is feasible on the GTL: the {' and '.join(dead)} bound{'s' if len(dead) > 1 else ''} on eps "
                       f"{'are' if len(dead) > 1 else 'is'} infinite at every point (vbar = 0): a limit too small for the float range")
            else:
                why = "no speed is feasible on the GTL: at every point the speed needed against gravity (v_min) exceeds the largest one the limits allow (vbar)"
    elif top < v:
        # The grid's peak, not the line's: a DTL about a sharper peak may lie between its points.
        h = float(np.max(np.diff(np.sort(np.asarray(prof.lam))))) if prof.lam.size > 1 else 0.0
        why = (f"on the GTL vbar is at most {top:.6g} m/s at the {prof.lam.size} grid points (at lam = {float(prof.lam[i]):.6g} m; "
               f"a DTL narrower than their {h * 1e3:.3g} mm spacing about a peak can be missed)")
    elif v < low:
        why = f"on the GTL v_min is at least {low:.4g} m/s (at lam = {float(prof.lam[j]):.4g} m): slower, the torques cannot hold the part against gravity"
    else:
        why = f"no point of the GTL has v_min <= {v:g} <= vbar (vbar up to {top:.4g} m/s, v_min from {low:.4g} m/s, at different points)"
    print(f"dtl-jax: note: DTL({v:g}) is empty: {why}", file=sys.stderr)


def _cache(args) -> None:
    from dtl_jax import cache

    info = cache.cache_info()
    if info.path is None:
        print(f"the program cache is off ({cache.ENV_DIR}=off)")
        return
    if args.clear:
        n = cache.clear_cache(info.path)
        print(f"removed {n} entries ({info.bytes / 1e6:.1f} MB) from {info.path}")
        return
    state = "off for this command (--no-cache)" if args.no_cache else "on"
    print(f"program cache: {info.path} ({state})\n{info.entries} entries, {info.bytes / 1e6:.1f} MB")


def _bounds(text: str) -> dict:
    out = {}
    for part in filter(None, text.split(",")):
        name, _, rng = part.partition("=")
        lo, _, hi = rng.partition(":")
        try:
            bound = (float(lo), float(hi))
        except ValueError:
            raise UsageError(f"--bounds {part!r}: expected NAME=LO:HI, e.g. offset=0:2") from None
        if name.strip() in out:
            raise UsageError(f"--bounds {text!r}: {name.strip()} is bounded twice; give each parameter one NAME=LO:HI")
        out[name.strip()] = bound
    return out


def _point_count(n: int, flag: str) -> int:
    """``n`` points along a line (``flag``'s value): from 2 to ``MAX_AXIS_POINTS``."""
    if not 2 <= n <= MAX_AXIS_POINTS:
        raise UsageError(f"{flag} {n}: from 2 to {MAX_AXIS_POINTS:.0e}")
    return n


def _grid(grid: int | None) -> int:
    """--grid: the query grid's points (default ``tracking.GRID``)."""
    from dtl_jax.tracking import GRID

    return GRID if grid is None else _point_count(grid, "--grid")


def _flag_words(msg: str) -> str:
    """A check's message (``vary: ...``, ``bounds['radius']: ...``, ``offsets[2]: ...``) with the CLI's flags."""
    import re

    msg = re.sub(r"^bounds\['(\w+)'\]", r"--bounds \1", msg)
    # A sweep's or contour map's axes (``offsets[2]: ...``): the flags that gave them.
    msg = re.sub(r"^(offsets|lam|directions|origins)(\[\d+\])?(?=[: ])", r"--\1\2", msg)
    return re.sub(r"^(vary|bounds):", r"--\1:", msg)


def _vectors(text: str, name: str):
    import numpy as np

    try:
        rows = [[float(x) for x in part.split(",")] for part in text.split(";") if part.strip()]
        arr = np.array(rows, float)
    except ValueError:
        arr = np.zeros((0, 0))
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
        raise UsageError(f"--{name} {text!r}: expected 'x,y,z;x,y,z;...' (finite numbers, three per vector)")
    return arr


def _sweep(args) -> None:
    import dtl_jax

    lay = dtl_jax.load_layout(args.layout)
    kw = dict(offsets=_axis(args.offsets, "offsets") if args.offsets is not None else None, lam=_axis(args.lam, "lam") if args.lam is not None else None,
              directions=_vectors(args.directions, "directions") if args.directions is not None else None,
              origins=_vectors(args.origins, "origins") if args.origins is not None else None, chunk_points=args.chunk_points)
    if args.chunk_points is not None and args.chunk_points < 1:
        raise UsageError("--chunk-points must be >= 1")
    partial = args.out.with_name(args.out.name + ".partial.npz")
    if not args.resume and partial.exists():
        raise UsageError(f"{partial} holds an interrupted sweep: continue it with --resume, or delete it")
    if args.resume and not partial.exists():
        print(f"dtl-jax: note: --resume: no interrupted sweep in {partial}; starting from the beginning", file=sys.stderr)
    import signal
    import threading

    # SIGTERM as Ctrl-C: the sweep writes its checkpoint (else only the periodic one survives).
    # Python takes signals in its main thread only (main() called from another keeps its own).
    main_thread = threading.current_thread() is threading.main_thread()
    handler = _StopOnSignal()
    signums = (signal.SIGTERM, signal.SIGINT)
    previous = {n: signal.signal(n, handler) for n in signums} if main_thread else {}
    try:
        s = dtl_jax.sweep(lay, checkpoint=partial, resume=args.resume, stop=handler.stop, **kw)
    except ValueError as exc:  # the axes' checks, in the flags' words
        raise UsageError(_flag_words(str(exc))) from None
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated) or handler.signum == signal.SIGTERM
        how = "terminated" if terminated else "interrupted"
        print(f"dtl-jax: {how}; the finished chunks are in {partial}: run the same command with --resume to continue", file=sys.stderr)
        raise SystemExit(143 if terminated else 130) from None
    finally:
        for n, h in previous.items():
            if h is not None:  # None: a handler set outside Python, which cannot be put back
                signal.signal(n, h)
    s.save(args.out)
    partial.unlink(missing_ok=True)
    axes = "centres x 1 x radii x lam" if lay.conveyor.path == "arc" else "origins x directions x offsets x lam"
    print(f"wrote {args.out}: {'x'.join(map(str, s.shape))} points ({axes})")


def _optimise(args) -> None:
    import dataclasses

    import numpy as np

    import dtl_jax
    from dtl_jax._io import metadata, write_json

    _finite(args.speed, "--speed", "m/s", positive=True)
    _finite(args.window, "--window", "m", positive=True)
    if not 1 <= args.starts <= MAX_STARTS or args.steps < 0:
        raise UsageError(f"--starts must be from 1 to {MAX_STARTS} and --steps >= 0")
    lay = dtl_jax.load_layout(args.layout)
    vary = None if args.vary is None else tuple(x.strip() for x in args.vary.split(",") if x.strip())
    kw = dict(vary=vary, bounds=_bounds(args.bounds), starts=args.starts, steps=args.steps)
    try:  # before computing, in the flags' words: --vary, --bounds NAME (the API's are vary=, bounds[NAME])
        varied = dtl_jax.optimise._check_vary(lay, vary, kw["bounds"])[0]
    except ValueError as exc:
        raise UsageError(_flag_words(str(exc))) from None
    for k in kw["bounds"]:
        if k not in varied and k in dtl_jax.optimise._params_of(lay):  # a bound that would silently do nothing
            raise UsageError(f"--bounds {k}: not varied (--vary {','.join(varied)}): add it to --vary, or drop its bound")
    if args.window is not None and args.objective != "total":
        raise UsageError("--objective: for --speed searches; --window already asks for one interval of that length")
    try:
        if args.window is not None:
            res = dtl_jax.max_line_speed(lay, args.window, **kw)
        else:
            res = dtl_jax.optimise_placement(lay, args.speed, objective=args.objective, **kw)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    params = ", ".join(f"{k} {v:.6g} {dtl_jax.optimise.UNITS[k]}" for k, v in res.params.items())
    # The input's description no longer says where the conveyor is: the file says it was moved.
    placed = f"conveyor placed by dtl-jax optimise ({params})"
    dtl_jax.save_layout(dataclasses.replace(res.layout, description=f"{lay.description}; {placed}" if lay.description else placed), args.out)
    if args.figure:
        goal = f"window {args.window:g} m" if args.window is not None else f"v = {res.speed:g} m/s"
        dtl_jax.save_figure(dtl_jax.plot_placement(res, title=f"{lay.name}: placement for {goal}"), args.figure)
    if args.cell:
        cell = res.layout.with_speed(res.speed) if res.speed and res.speed > 0 else res.layout
        dtl_jax.save_figure(dtl_jax.plot_cell(cell), args.cell)
    if args.json:
        write_json(args.json, metadata(lay) | {
            "units": {"speed": "m/s", "dtl": "m", "dtl_length": "m", "window": "m"} | {k: dtl_jax.optimise.UNITS[k] for k in res.vary},
            "speed": res.speed, "window": args.window, "objective": None if args.window is not None else args.objective, "params": res.params, "bounds": {k: list(v) for k, v in res.bounds.items()},
            "dtl": [list(i) for i in res.dtl], "dtl_length": res.dtl_length, "best": {"start": res.best[0], "step": res.best[1]},
            "line_evaluations": res.line_evaluations, "restarts": res.restarts, "seconds": res.seconds, "out": str(args.out),
            "history": {"vary": list(res.vary), "params": np.asarray(res.history["params"]).tolist(), "value": np.asarray(res.history["value"]).tolist()},
        })
    if not res.dtl:
        print(f"no placement within the bounds has a DTL ({params} came closest); wrote {args.out}")
        return
    longest = f" (longest {max(b - a for a, b in res.dtl):.6g} m)" if len(res.dtl) > 1 else ""
    print(f"best: {params}; DTL({res.speed:.6g}) {[(round(a, 6), round(b, 6)) for a, b in res.dtl]} = {res.dtl_length:.6g} m{longest}; wrote {args.out}")


#: Flags whose value may start with '-' (a negative number, range start or vector component),
#: which argparse would otherwise take for an option unless it looks like "-0.1" (not "-1e-1"):
#: "--lam -2:2:201" is read as "--lam=-2:2:201". The numbers that must be positive are here too,
#: so that a negative one gets its own message, not argparse's "expected one argument".
_SIGNED_VALUE_FLAGS = ("--offsets", "--lam", "--directions", "--origins", "--offset", "--speed", "--window", "--chunk-points", "--points",
                       "--starts", "--steps")


def _join_signed_values(argv: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _SIGNED_VALUE_FLAGS and i + 1 < len(argv) and re.match(r"-([\d.]|inf|nan)", argv[i + 1], re.IGNORECASE):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(_join_signed_values(sys.argv[1:] if argv is None else list(argv)))
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    from dtl_jax import cache
    from dtl_jax.layout import LayoutError
    from dtl_jax.tracking import AnalysisError

    # Compiled programs persist across runs (an application's choice; the library's default is off).
    if args.no_cache:
        cache.disable_cache()
    else:
        cache.enable_cache(args.cache_dir)

    import warnings

    def one_line(message, category, filename, lineno, file=None, line=None):
        print(f"dtl-jax: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            if not args.debug:
                warnings.showwarning = one_line  # dtl_jax's warnings (cache, dropped geometry): one line each
            _run(args)
    except (LayoutError, UsageError, AnalysisError) as exc:  # AnalysisError: no answer for this input
        if args.debug:
            raise
        print(f"dtl-jax: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:  # bad numeric arguments (e.g. an empty axis); unreadable or unwritable files
        if args.debug:
            raise
        print(f"dtl-jax: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # a run too large for this machine (numpy names the size)
        if args.debug:
            raise
        print(f"dtl-jax: error: not enough memory for this run ({exc}); use fewer points, lines or starts", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("dtl-jax: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
