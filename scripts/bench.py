"""Benchmark eps throughput: dtl_jax's sweep against MuJoCo C, Pinocchio, MuJoCo batch and NumPy.

    python scripts/bench.py [--sizes 1e3,1e4,...] [--layouts a.toml,b.toml] [--out BENCHMARKS.md]
"""

import argparse

from dtl_jax import bench

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--sizes", default="1e3,1e4,1e5,1e6,1e7", help="point counts, comma-separated")
p.add_argument("--layouts", help="layout files, comma-separated (default: paper_2link and ur5e_conveyor)")
p.add_argument("--peers", default=",".join(bench.PEERS), help="peers to run beside dtl_jax")
p.add_argument("--budget", type=float, default=60.0, help="skip a method where it would take longer [s]")
p.add_argument("--chunk-points", type=int, help="points per sweep chunk")
p.add_argument("--strides", default="default", help="IK continuation strides to time, comma-separated ('default': the sweep's)")
p.add_argument("--newtons", default="default", help="Newton loops to time with each stride, comma-separated (while, fixed; 'default': the sweep's)")
p.add_argument("--backends", default="chain", help="kinematics/dynamics backends to time, comma-separated (chain, mjx)")
p.add_argument("--devices", default="all", help="shard over the first k local devices, for each k, comma-separated ('all')")
p.add_argument("--out", help="append the Markdown table to this file")
p.add_argument("--contour", type=int, metavar="N", help="instead: the paper arm's full-workspace N x N contour map against closed-form NumPy")
p.add_argument("--answers", action="store_true", help="instead: CLI queries as new processes, first and warm runs, against the import time")
p.add_argument("--placement-compile", action="store_true", help="instead: compile seconds of the placement program (float64) per layout")
a = p.parse_args()
if a.contour:
    bench.run_contour(a.layouts.split(",")[0] if a.layouts else bench.default_layouts()[0], a.contour, out=a.out)
    raise SystemExit
if a.answers:
    bench.run_answers(out=a.out)
    raise SystemExit
if a.placement_compile:
    import jax

    jax.config.update("jax_enable_x64", True)
    for lay in a.layouts.split(",") if a.layouts else bench.default_layouts():
        print(f"{lay}: placement program compiled in {bench.placement_compile_seconds(lay):.1f} s", flush=True)
    raise SystemExit
bench.run(a.layouts.split(",") if a.layouts else bench.default_layouts(), [int(float(x)) for x in a.sizes.split(",")],
          peers=[x for x in a.peers.split(",") if x], budget_s=a.budget, chunk_points=a.chunk_points,
          strides=[None if x == "default" else int(x) for x in a.strides.split(",")],
          newtons=[None if x == "default" else x for x in a.newtons.split(",")], backends=a.backends.split(","), device_counts=[None if x == "all" else int(x) for x in a.devices.split(",")], out=a.out)
