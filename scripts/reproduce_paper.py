"""Reproduce Section IV of the paper (same as `dtl-jax reproduce-paper`).

usage: python scripts/reproduce_paper.py --out results/ [--layout layouts/paper_2link.toml]
"""

import sys

from dtl_jax.cli import main

if __name__ == "__main__":
    sys.exit(main(["reproduce-paper", *sys.argv[1:]]))
