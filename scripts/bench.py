"""Benchmark eps throughput: dtl_jax's sweep against MuJoCo C, Pinocchio, MuJoCo batch and NumPy.

    python scripts/bench.py [--sizes 1e3,1e4,...] [--layouts a.toml,b.toml] [--out BENCHMARKS.md]

Set XLA_FLAGS=--xla_cpu_use_fusion_emitters=false on CPU (this script does, unless set).
"""

import argparse
import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")

from dtl_jax import bench  # noqa: E402

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--sizes", default="1e3,1e4,1e5,1e6,1e7", help="point counts, comma-separated")
p.add_argument("--layouts", help="layout files, comma-separated (default: paper_2link and ur5e_conveyor)")
p.add_argument("--peers", default=",".join(bench.PEERS), help="peers to run beside dtl_jax")
p.add_argument("--budget", type=float, default=60.0, help="skip a method where it would take longer [s]")
p.add_argument("--chunk-points", type=int, help="points per sweep chunk")
p.add_argument("--strides", default="default", help="IK continuation strides to time, comma-separated ('default': the sweep's)")
p.add_argument("--newtons", default="while", help="Newton loops to time with each stride, comma-separated (while, fixed)")
p.add_argument("--devices", default="all", help="shard over the first k local devices, for each k, comma-separated ('all')")
p.add_argument("--out", help="append the Markdown table to this file")
a = p.parse_args()
bench.run(a.layouts.split(",") if a.layouts else bench.default_layouts(), [int(float(x)) for x in a.sizes.split(",")],
          peers=[x for x in a.peers.split(",") if x], budget_s=a.budget, chunk_points=a.chunk_points,
          strides=[None if x == "default" else int(x) for x in a.strides.split(",")],
          newtons=a.newtons.split(","), device_counts=[None if x == "all" else int(x) for x in a.devices.split(",")], out=a.out)
