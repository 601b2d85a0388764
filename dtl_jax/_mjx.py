"""Import MJX without its console noise.

MJX prints "Failed to import warp" when the optional warp backend is absent; dtl_jax uses the JAX
backend only, so that message is misleading for our users and is swallowed here.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
    # MJX's port of mj_jacDot (the site Jacobian's time derivative); mujoco.mjx does not
    # re-export it (3.17), so it comes from its support module (pyproject pins that version up).
    from mujoco.mjx._src.support import jac_dot as mjx_jac_dot  # noqa: F401

__all__ = ["mjx", "mjx_jac_dot"]
