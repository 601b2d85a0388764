"""Atomic output: write to a temporary file beside the target, then rename over it.

An interrupted run never leaves a half-written PNG, JSON or NPZ behind.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Callable, IO


def _umask() -> int:
    """The process's umask. Read from /proc where it can be (Linux): setting it to read it back
    is process-wide, so another thread creating a file meanwhile would get the wrong mode."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _mode(path: Path) -> int:
    """Permission bits for a new ``path``: those of the file it replaces, else 0o666 less the umask
    (what ``open`` would give; mkstemp's files are 0o600)."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return 0o666 & ~_umask()


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(f)`` on a temporary binary file in the target's directory, then rename it
    (with the replaced file's permissions, or the umask's for a new file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The temporary name: the target's, cut short so that it fits where the target's own name
    # does (255 bytes on most file systems) with mkstemp's 8 characters and the suffix.
    stem = path.name.encode()[:200].decode(errors="ignore")
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _mode(path))
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def metadata(layout) -> dict:
    """Metadata every JSON/NPZ output carries: layout name, file and SHA-256, the robot file and a
    hash of its compiled model, the dtl_jax, JAX and MuJoCo versions, dtype, the joint limits'
    sources, date."""
    import datetime
    import hashlib

    import jax
    import jax.numpy as jnp
    import mujoco

    import dtl_jax

    src = layout.source.read_bytes() if layout.source and layout.source.is_file() else b""
    return {
        "layout": layout.name,
        "layout_file": str(layout.source) if layout.source else None,
        "layout_sha256": hashlib.sha256(src).hexdigest(),
        # The layout file does not pin the robot: the file it names (and what that includes) can
        # change. This hash of the compiled model, site, task, dtype and backend does.
        "robot_file": str(layout.mjcf),
        "robot_sha256": layout.robot.cache_fingerprint(),
        "dtl_jax_version": dtl_jax.__version__,
        # The numbers follow JAX's and MuJoCo's versions too (XLA's rounding, the model compiler).
        "jax_version": jax.__version__,
        "mujoco_version": mujoco.__version__,
        "dtype": str(jnp.result_type(float)),
        # Where each joint limit came from: "layout", or the robot file's element.
        "limit_sources": {k: list(v) for k, v in getattr(layout, "limit_sources", ())},
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def write_json(path: str | os.PathLike, data: Any) -> Path:
    """Write JSON atomically (UTF-8, indented, finite numbers only)."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))
