"""Import MJX without its console noise.

MJX prints "Failed to import warp" when the optional warp backend is absent; dtl_jax uses the JAX
backend only, so that message is misleading for our users and is swallowed here.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

__all__ = ["mjx"]
