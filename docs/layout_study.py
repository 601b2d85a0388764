# %% [markdown]
# # A layout study with dtl_jax, end to end
#
# The question: where should the conveyor run past the paper's two-link arm, and over which
# stretch can the arm follow workpieces at 0.4 m/s? This walks through the Python API: load a
# layout, profile its line, map v̄ over offsets, optimise the placement, and export the results.
# It is a plain script in "percent" cells (open it as a notebook with jupytext, or run it:
# `python docs/layout_study.py OUT_DIR`); the test suite runs it (tests/test_docs.py), so every
# call here works on the current code.

# %%
import json
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # the caller's choice: dtl_jax changes no JAX setting

import numpy as np  # noqa: E402

import dtl_jax  # noqa: E402

LAYOUTS = Path(__file__).resolve().parent.parent / "layouts"


def main(out_dir="layout-study") -> dict:
    """Run the study; write its figures and files to ``out_dir``; return its numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    # %% [markdown]
    # ## 1. Load a layout
    # A TOML file names the MJCF robot, the joint limits and the conveyor (origin, direction,
    # normal, offset, speed); see the README for every key and unit. Bad files raise
    # `dtl_jax.LayoutError` naming the file and the key.

    # %%
    lay = dtl_jax.load_layout(LAYOUTS / "paper_2link.toml")
    v = lay.conveyor.speed  # 0.4 m/s

    # %% [markdown]
    # ## 2. Profile the line
    # v̄(λ) along the belt, which constraint binds where, and the tracking lines: the GTL (reach,
    # joint ranges, no singular point) and DTL(v) (where v̄ ≥ v), refined to float64 resolution.

    # %%
    lam = np.linspace(*dtl_jax.search_range(lay), 2048)
    prof = dtl_jax.speed_profile(lay, lam)
    gtl = dtl_jax.geometric_tracking_line(lay)
    dtl = dtl_jax.dynamic_tracking_line(lay, v)
    dtl_jax.save_figure(dtl_jax.plot_profile(prof, gtl, {v: dtl}, title=lay.name), out / "profile.png")
    print(f"GTL {gtl}\nDTL({v}) {dtl}, max vbar {prof.vbar.max():.4f} m/s")

    # %% [markdown]
    # ## 3. Map v̄ over conveyor offsets
    # One sweep over (offset, λ): each row is a line; the contour plot is the paper's Fig. 4.

    # %%
    cm = dtl_jax.contour_map(lay, offsets=np.linspace(0.62, 2.0, 64), lam=np.linspace(-2.0, 2.0, 1024))
    dtl_jax.save_figure(dtl_jax.plot_contour(cm, title="vbar [m/s]"), out / "contour.png")
    dl = cm.lam[1] - cm.lam[0]
    length = ((cm.vbar >= v) & (cm.vmin <= v)).sum(axis=1) * dl  # DTL(v) length per offset, to the grid
    print(f"longest DTL({v}) on the map: {length.max():.3f} m at offset {cm.offsets[length.argmax()]:.3f} m")

    # %% [markdown]
    # ## 4. Optimise the placement
    # Gradient ascent on the DTL length (derivatives from its roots by the implicit function
    # theorem) over the offset and the belt's direction, from 8 starts at once.

    # %%
    res = dtl_jax.optimise_placement(lay, v, vary=("offset", "direction"), bounds={"offset": (-2.5, 2.5)}, starts=8, steps=60, progress=False)
    print(f"best {res.params}: DTL({v}) {res.dtl} = {res.dtl_length:.4f} m (was {dtl_jax.dtl_length(lay, v):.4f} m)")

    # %% [markdown]
    # ## 5. Export
    # The best layout as TOML (it loads back), the figure of the search, the sweep as NPZ (arrays,
    # axes, units, the layout) and a JSON summary.

    # %%
    best_file = dtl_jax.save_layout(res.layout, out / "best.toml")
    dtl_jax.save_figure(dtl_jax.plot_placement(res), out / "placement.png")
    s = dtl_jax.sweep(lay, offsets=cm.offsets, lam=cm.lam, progress=False)
    s.save(out / "sweep.npz")
    summary = {
        "layout": lay.name, "speed_m_per_s": v, "gtl_m": gtl, "dtl_m": dtl,
        "map_best_offset_m": float(cm.offsets[length.argmax()]), "map_best_dtl_length_m": float(length.max()),
        "best_params": res.params, "best_dtl_m": res.dtl, "best_dtl_length_m": res.dtl_length, "best_layout": str(best_file),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main(*sys.argv[1:2])
