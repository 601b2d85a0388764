"""Placement search against brute force: gradient search vs a dense grid over the same bounds.

    python scripts/optimise_bench.py [--out BENCHMARKS.md]

Runs in float64 (as the CLI does).
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

from dtl_jax import bench

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--out", help="append the Markdown table to this file")
p.add_argument("--cases", default="all", help="'all', or indices into bench.placement_cases(), comma-separated")
a = p.parse_args()
cases = bench.placement_cases()
if a.cases != "all":
    cases = [cases[int(i)] for i in a.cases.split(",")]
bench.run_placement(cases, out=a.out)
