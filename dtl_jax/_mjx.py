"""MJX, imported on first use and without its console noise.

Only the ``"mjx"`` backend needs MJX: importing it takes about half a second, which every CLI
query on the default (chain) backend would otherwise pay. MJX prints "Failed to import warp"
when the optional warp backend is absent; dtl_jax uses the JAX backend only, so that message is
misleading for our users and is swallowed here.
"""

import contextlib
import functools
import io


@functools.cache
def _load():
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
        # MJX's port of mj_jacDot (the site Jacobian's time derivative); mujoco.mjx does not
        # re-export it (3.17), so it comes from its support module (pyproject pins that version up).
        from mujoco.mjx._src.support import jac_dot
    return mjx, jac_dot


def mjx():
    """The ``mujoco.mjx`` module."""
    return _load()[0]


def jac_dot(*args, **kwargs):
    """``mujoco.mjx._src.support.jac_dot``."""
    return _load()[1](*args, **kwargs)


__all__ = ["jac_dot", "mjx"]
