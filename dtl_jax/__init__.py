"""dtl_jax: dynamic tracking lines of robot arms on conveyors, in JAX on MuJoCo MJX."""
from dtl_jax.layout import Conveyor, Layout, LayoutError, load_layout
from dtl_jax.speed import BINDING_NAMES, SpeedProfile, speed_profile

__all__ = ["BINDING_NAMES", "Conveyor", "Layout", "LayoutError", "SpeedProfile", "load_layout", "speed_profile"]
from dtl_jax.tracking import dynamic_tracking_line, geometric_tracking_line  # noqa: E402
__all__ += ["dynamic_tracking_line", "geometric_tracking_line"]
