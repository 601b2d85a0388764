"""The ``dtl-jax`` command line.

Bad input (a layout, an argument) prints one line on stderr and exits with code 2; ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXAMPLES = {
    "reproduce-paper": "example: dtl-jax reproduce-paper --out results/",
    "profile": "example: dtl-jax profile layouts/paper_2link.toml --offset 1.3 --speed 0.4 --out profile.png --json profile.json",
    "contour": "example: dtl-jax contour layouts/paper_2link.toml --offsets 0.62:2:81 --lam=-2:2:201 --out contour.png --npz contour.npz",
    "dtl": "example: dtl-jax dtl layouts/paper_2link.toml --speed 0.7",
}


class UsageError(ValueError):
    """A bad command-line argument."""


def _axis(text: str, name: str):
    import numpy as np

    parts = text.split(":")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise UsageError(f"--{name} {text!r}: expected A:B:N (start, stop, number of points), e.g. -2:2:201") from None
    if len(parts) != 3 or n < 2 or not (np.isfinite(a) and np.isfinite(b)) or b <= a:
        raise UsageError(f"--{name} {text!r}: expected A:B:N with A < B finite and N >= 2")
    return np.linspace(a, b, n)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dtl-jax", description="Dynamic tracking lines of robot arms on conveyors (JAX + MuJoCo MJX).")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--float32", action="store_true", help="compute in float32 (default: float64)")
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, help_):
        sp = sub.add_parser(name, help=help_, description=help_, epilog=EXAMPLES[name])
        sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
        sp.add_argument("--float32", action="store_true", default=argparse.SUPPRESS, help="compute in float32")
        return sp

    rp = add("reproduce-paper", "Reproduce Section IV of the paper: fig2-4 and paper.json.")
    rp.add_argument("--out", required=True, type=Path, help="output directory")
    rp.add_argument("--layout", type=Path, default=None, help="layout (default: the bundled layouts/paper_2link.toml)")

    pp = add("profile", "Plot vbar (and v_min) along a conveyor line, with GTL and DTL.")
    pp.add_argument("layout", type=Path)
    pp.add_argument("--offset", type=float, help="conveyor offset d [m] (default: the layout's)")
    pp.add_argument("--speed", type=float, help="line speed v [m/s] (default: the layout's)")
    pp.add_argument("--points", type=int, default=1601, help="points along the line")
    pp.add_argument("--out", required=True, type=Path, help="PNG file")
    pp.add_argument("--json", type=Path, help="also write the numbers as JSON")

    cp = add("contour", "Contour map of vbar over (offset, lam).")
    cp.add_argument("layout", type=Path)
    cp.add_argument("--offsets", help="A:B:N offsets [m] (default: 81 around the layout's offset, +- reach)")
    cp.add_argument("--lam", help="A:B:N positions along the line [m], e.g. --lam=-2:2:201 (write = before a negative start); default: the search range, 201 points")
    cp.add_argument("--out", required=True, type=Path, help="PNG file")
    cp.add_argument("--npz", type=Path, help="also write the arrays as NPZ")

    dp = add("dtl", "Print the GTL and DTL(v) intervals as JSON.")
    dp.add_argument("layout", type=Path)
    dp.add_argument("--offset", type=float)
    dp.add_argument("--speed", type=float)
    return p


def _layout(args):
    import dtl_jax

    lay = dtl_jax.load_layout(args.layout)
    changes = {}
    if getattr(args, "offset", None) is not None:
        changes["offset"] = args.offset
    if getattr(args, "speed", None) is not None:
        if not args.speed > 0:
            raise UsageError(f"--speed {args.speed}: must be a positive speed in m/s")
        changes["speed"] = args.speed
    return lay.with_conveyor(**changes) if changes else lay


def _run(args) -> None:
    import numpy as np

    import dtl_jax
    from dtl_jax._io import atomic_write, metadata, write_json

    if args.command == "reproduce-paper":
        res = dtl_jax.reproduce_paper(args.out, args.layout)
        print(f"wrote {args.out}/fig2.png fig3.png fig4.png paper.json")
        print(f"GTL {res['gtl']}  DTL(0.4) {res['dtl_0.4']}  DTL(0.7) {res['dtl_0.7']}  max vbar {res['max_vbar_at_d_1.3']:.4f} m/s")
        return
    lay = _layout(args)
    if args.command == "profile":
        if args.points < 2:
            raise UsageError("--points must be >= 2")
        gtl = dtl_jax.geometric_tracking_line(lay)
        dtl = dtl_jax.dynamic_tracking_line(lay)
        lo, hi = (gtl[0][0], gtl[-1][1]) if gtl else dtl_jax.search_range(lay)
        pad = 0.03 * (hi - lo)
        prof = dtl_jax.speed_profile(lay, np.linspace(lo - pad, hi + pad, args.points))
        v = lay.conveyor.speed
        dtl_jax.save_figure(dtl_jax.plot_profile(prof, gtl, {v: dtl}, title=f"{lay.name}: offset {lay.conveyor.offset:g} m"), args.out)
        if args.json:
            fin = lambda x: [float(a) if np.isfinite(a) else None for a in x]  # noqa: E731
            write_json(args.json, metadata(lay) | {
                "units": {"lam": "m", "vbar": "m/s", "vmin": "m/s", "eps": "s/m"},
                "offset": lay.conveyor.offset, "speed": v, "gtl": [list(i) for i in gtl], "dtl": [list(i) for i in dtl],
                "lam": fin(prof.lam), "vbar": fin(prof.vbar), "vmin": fin(prof.vmin), "eps": fin(prof.eps),
                "binding": prof.binding_names, "binding_joint": [int(j) for j in prof.binding_joint],
            })
        print(f"GTL {gtl}\nDTL({v:g}) {dtl}")
    elif args.command == "contour":
        lo, hi = dtl_jax.search_range(lay)
        offsets = _axis(args.offsets, "offsets") if args.offsets else np.linspace(lay.conveyor.offset - lay.robot.reach, lay.conveyor.offset + lay.robot.reach, 81)
        lam = _axis(args.lam, "lam") if args.lam else np.linspace(lo, hi, 201)
        cm = dtl_jax.contour_map(lay, offsets, lam)
        dtl_jax.save_figure(dtl_jax.plot_contour(cm, title=rf"{lay.name}: $\bar v$ [m/s]"), args.out)
        if args.npz:
            import json

            meta = json.dumps(metadata(lay) | {"units": {"offsets": "m", "lam": "m", "vbar": "m/s", "vmin": "m/s"}})
            atomic_write(args.npz, lambda f: np.savez(f, offsets=cm.offsets, lam=cm.lam, vbar=cm.vbar, vmin=cm.vmin, in_gtl=cm.in_gtl, binding=cm.binding, meta=np.array(meta)))
        print(f"wrote {args.out}")
    elif args.command == "dtl":
        import json

        print(json.dumps({"layout": lay.name, "offset": lay.conveyor.offset, "speed": lay.conveyor.speed,
                          "gtl": dtl_jax.geometric_tracking_line(lay), "dtl": dtl_jax.dynamic_tracking_line(lay)}))


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # MJX on CPU compiles and runs much faster without XLA's fusion emitters; the CLI is an
    # application, so it may choose (the library never does). Must precede JAX's backend start.
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_cpu_use_fusion_emitters=false").strip()
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    from dtl_jax.layout import LayoutError

    try:
        _run(args)
    except (LayoutError, UsageError) as exc:
        if args.debug:
            raise
        print(f"dtl-jax: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # bad numeric arguments (e.g. an empty axis) surface as ValueError
        if args.debug:
            raise
        print(f"dtl-jax: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
