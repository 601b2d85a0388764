"""dtl_jax: dynamic tracking lines of robot arms on conveyors, in JAX on MuJoCo MJX.

The public API is re-exported here. Nothing in it changes global JAX settings: enable float64 with
``jax.config.update("jax_enable_x64", True)`` before calling, if you want it.
"""

from dtl_jax.cache import cache_info, clear_cache, disable_cache, enable_cache
from dtl_jax.layout import Conveyor, Layout, LayoutError, bundled_layout, bundled_layouts, copy_bundled_layout, load_layout, save_layout
from dtl_jax.optimise import PlacementResult, dtl_length, max_line_speed, optimise_placement, placement_objective
from dtl_jax.paper import reproduce_paper
from dtl_jax.plots import plot_cell, plot_contour, plot_placement, plot_profile, plot_regions, save_figure
from dtl_jax.speed import BINDING_NAMES, OUTSIDE_NAMES, SpeedProfile, speed_profile
from dtl_jax.sweep import ContourMap, Sweep, TrackingRegion, contour_map, load_sweep, sweep, tracking_region  # noqa: F811 (the function sweep shadows its module's name here)
from dtl_jax.tracking import AnalysisError, CoarseGridWarning, dynamic_tracking_line, geometric_tracking_line, search_range

__version__ = "0.1.0"

__all__ = [
    "AnalysisError",
    "CoarseGridWarning",
    "BINDING_NAMES",
    "OUTSIDE_NAMES",
    "ContourMap",
    "Conveyor",
    "Layout",
    "LayoutError",
    "PlacementResult",
    "SpeedProfile",
    "Sweep",
    "TrackingRegion",
    "bundled_layout",
    "bundled_layouts",
    "cache_info",
    "clear_cache",
    "contour_map",
    "copy_bundled_layout",
    "disable_cache",
    "dtl_length",
    "dynamic_tracking_line",
    "enable_cache",
    "geometric_tracking_line",
    "load_layout",
    "load_sweep",
    "max_line_speed",
    "optimise_placement",
    "placement_objective",
    "plot_cell",
    "plot_contour",
    "plot_placement",
    "plot_profile",
    "plot_regions",
    "reproduce_paper",
    "save_layout",
    "save_figure",
    "search_range",
    "speed_profile",
    "sweep",
    "tracking_region",
]
