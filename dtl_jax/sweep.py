"""Sweeps over conveyor lines: eps, vbar and v_min over (origin, direction, offset, lam) grids,
contour maps of vbar over (offset, lam), and DTLs per offset.

Every line is solved by IK continuation along lam (the same walk as ``speed_profile``'s, so a
sweep follows the same branch), lines are ``vmap``-ed, and the batch of lines is cut into
fixed-size chunks (one compiled shape) whose lines are sharded over the devices; on CPU the
chunks run in a thread per core.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import zipfile
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import _io
from dtl_jax import ik as _ik
from dtl_jax import speed as _speed
from dtl_jax import tracking as _tracking
from dtl_jax.cache import Program, caller_config
from dtl_jax.layout import UNIT_TOL, Layout, far_reach_error, first_off_arm, precision_error, unheld_motion_error, unheld_position_error

__all__ = ["ContourMap", "Sweep", "TrackingRegion", "contour_map", "default_chunk_points", "load_sweep", "sweep", "tracking_region"]

#: Units of the arrays a sweep stores (also written into its NPZ file).
SWEEP_UNITS = {"origins": "m", "directions": "1", "normals": "1", "offsets": "m", "lam": "m", "eps": "s/m", "vmin": "m/s", "binding": "index into BINDING_NAMES, -1 outside", "in_gtl": "bool",
               "outside": "index into OUTSIDE_NAMES (why a point is outside the GTL); -1 not recorded (no index)"}


@dataclasses.dataclass(frozen=True)
class Sweep:
    """eps and v_min over the product of origins x directions x offsets x lam.

    Line (o, k, d) is ``origins[o] + offsets[d] * normals[k] + lam * directions[k]``.

    Attributes:
        origins: (O, 3) conveyor origins [m]; for an arc, its centres (and no ``directions``).
        directions: (K, 3) unit belt directions b.
        normals: (K, 3) unit offset directions, perpendicular to each b.
        offsets: (D,) offsets along the normals [m].
        lam: (N,) positions along every line [m].
        eps: (O, K, D, N) 1 / vbar [s/m]; inf outside the GTL.
        vmin: (O, K, D, N) minimum feasible line speed [m/s] (0 in the paper's case, inf where none).
        binding: (O, K, D, N) int8, the binding constraint (index into ``BINDING_NAMES``; -1 outside).
        in_gtl: (O, K, D, N) bool, inside the geometric tracking line.
        outside: (O, K, D, N) int8, why a point is outside the GTL: index into
            ``OUTSIDE_NAMES`` (0 inside; -1 in a sweep saved before it was recorded).
        meta: layout name, file, TOML text and hash, the dtl_jax, JAX and MuJoCo versions, dtype, date.
    """

    origins: np.ndarray
    directions: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    lam: np.ndarray
    eps: np.ndarray
    vmin: np.ndarray
    binding: np.ndarray
    in_gtl: np.ndarray
    outside: np.ndarray
    meta: dict

    @property
    def vbar(self) -> np.ndarray:
        """(O, K, D, N) maximum permissible line speed [m/s]: 1 / eps (0 outside the GTL)."""
        with np.errstate(divide="ignore"):
            return np.where(self.eps > 0, 1.0 / self.eps, np.inf).astype(self.eps.dtype)

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return self.eps.shape

    def save(self, path: str | os.PathLike) -> None:
        """Write every array, the axes, their units and the metadata to one NPZ file (atomically)."""
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "meta"}
        meta = json.dumps(self.meta | {"units": SWEEP_UNITS})
        _io.atomic_write(path, lambda f: np.savez(f, **arrays, meta=np.array(meta)))


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read a sweep written by :meth:`Sweep.save`.

    Raises:
        ValueError: the file is not a dtl_jax sweep (names the missing array).
    """
    with np.load(path, allow_pickle=False) as z:
        names = [f.name for f in dataclasses.fields(Sweep)]
        missing = [n for n in names if n not in z.files and n != "outside"]
        if missing:
            raise ValueError(f"{path}: not a dtl_jax sweep (no {', '.join(missing)})")
        kw = {n: z[n] for n in names if n != "meta" and n in z.files}
        # A sweep saved before ``outside`` was recorded: 0 inside the GTL, -1 (not recorded) out.
        kw.setdefault("outside", np.where(kw["in_gtl"], 0, -1).astype(np.int8))
        meta = json.loads(str(z["meta"]))
    meta.pop("units", None)
    return Sweep(**kw, meta=meta)


def default_chunk_points(platform: str | None = None) -> int:
    """Points per chunk on a JAX ``platform`` (default: JAX's default backend): 2^16 on CPU (a
    few hundred MB of work space for a six-axis arm, per worker thread), 2^23 per accelerator:
    the continuation is latency-bound, so a GPU needs thousands of lines in flight (an H100 ran
    10^7 UR5e points in one chunk; see BENCHMARKS.md)."""
    return 1 << 16 if (platform or jax.default_backend()) == "cpu" else 1 << 23


def _member(line, a, b):
    """The swept path: a line's foot and direction, or an arc's centre and radius (b[0])."""
    if isinstance(line, _ik.Arc):
        return line._replace(centre=a, radius=b[0])
    return line._replace(foot=a, direction=b)


def _sweep_lines(robot, limits, line, feet, dirs, lam, seed, stride, newton):
    lines = jax.vmap(lambda foot, b: _member(line, foot, b))(feet, dirs)
    starts = _ik.walk_starts(robot, lines, lam, seed)  # once for the chunk: see its docstring
    if stride == 1:
        # The walk over the points within reach only, then each visited point's speed.
        def each(ln, l, st):
            sp = _speed.point_speed(robot, limits, ln, l, st, seed)
            return sp.eps, sp.vmin, sp.binding.astype(jnp.int8), _speed.outside_codes(st.converged, st.in_range, st.regular)

        inf = jnp.asarray(jnp.inf, lam.dtype)
        return _ik.walk_lines(robot, lines, lam, seed, starts, each, (inf, inf, jnp.int8(-1), jnp.int8(1)), newton)

    def one(ln, start):
        states, sp = _speed.evaluate_line(robot, limits, ln, lam, seed, stride, start, newton)
        return sp.eps, sp.vmin, sp.binding.astype(jnp.int8), _speed.outside_codes(states.converged, states.in_range, states.regular)

    return jax.vmap(one)(lines, starts)


_sweep_jit = Program(_sweep_lines, static_argnums=(0, 7, 8))


def _vectors(name: str, x, unit: bool) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a non-empty (K, 3) array of finite numbers, got shape {x.shape}")
    if unit:
        bad = np.flatnonzero(np.abs(np.linalg.norm(x, axis=1) - 1) > UNIT_TOL)
        if bad.size:
            raise ValueError(f"{name}[{bad[0]}] must be a unit vector (|b| = 1 within {UNIT_TOL}), got {x[bad[0]].tolist()}")
    return x


def _normals(layout: Layout, directions: np.ndarray) -> np.ndarray:
    """The layout's normal made perpendicular to each direction (Gram-Schmidt)."""
    n0 = np.asarray(layout.conveyor.normal, float)
    n = n0[None, :] - (directions @ n0)[:, None] * directions
    size = np.linalg.norm(n, axis=1)
    bad = np.flatnonzero(size < 1e-6)
    if bad.size:
        raise ValueError(f"directions[{bad[0]}] is parallel to the layout's conveyor.normal {n0.tolist()}: no offset direction")
    return n / size[:, None]


def sweep(
    layout: Layout,
    *,
    offsets=None,
    lam=None,
    directions=None,
    origins=None,
    chunk_points: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    progress: bool | None = None,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = False,
    stride: int | None = None,
    newton: str | None = None,
    stop=None,
) -> Sweep:
    """eps, vbar, v_min and the binding constraint over a product of conveyor lines and positions.

    One jitted, vmapped computation per chunk of lines; chunks have one fixed shape (the last is
    padded), so a sweep compiles once per robot, lam size and chunk size (sweeps of at most
    ``BALANCE_CHUNKS`` chunks are cut into equal, smaller chunks: a shape per size). Each chunk's lines are
    sharded over ``devices`` (``jax.sharding.NamedSharding`` on a 1-D mesh). On CPU the chunks
    run in one thread per core (up to ``MAX_CPU_WORKERS``) at once. With ``stride`` 1 (the CPU's
    default) each line is walked only over its points within the arm's reach bound
    (``ik.walk_lines``). The arrays are the same either way.

    Args:
        layout: the workcell; unspecified axes take its conveyor's single value.
        offsets: (D,) offsets along the normal [m]; for an arc conveyor, its radii [m].
        lam: (N,) ascending positions along every line [m]; default 2048 points over the union of
            the lines' search ranges (on an arc, :func:`arc_lam_range`).
        directions: (K, 3) unit belt directions; each line's normal is the layout's normal made
            perpendicular to its direction.
        origins: (O, 3) conveyor origins [m]; for an arc, its centres (and no ``directions``).
        chunk_points: points per chunk (default :func:`default_chunk_points` per device); bounds
            the working memory, which is about 11 bytes per output point (19 in float64) plus the work space of
            each chunk in flight (one per CPU worker thread).
        devices: devices to shard over (default all local devices of the default backend).
        progress: show a tqdm bar (default: when stderr is a terminal).
        checkpoint: NPZ file for the finished chunks: written on Ctrl-C (KeyboardInterrupt, which
            is then re-raised) and every ``CHECKPOINT_SECONDS``; left in place on success.
        resume: continue from ``checkpoint`` if it exists (it must be of this same sweep: layout
            file, compiled robot model, limits, axes, dtype, chunk size, stride, Newton loop,
            platform, dtl_jax's code and the JAX/MuJoCo versions; else ValueError).
        stride: the IK continuation's segment length (``ik.ik_along_line``; the same values
            either way); default ``ik.default_stride`` for the devices' platform: 1 on CPU,
            about sqrt(N) on accelerators.
        newton: the continuation's Newton loop (``ik.NEWTON_LOOPS``; the same values either
            way); default ``ik.default_newton`` for the devices' platform.
        stop: a ``threading.Event`` (anything with ``is_set()``), looked at before each chunk is
            dispatched (or, on CPU, waited for): once set, the sweep stops as on Ctrl-C
            (checkpoint written, KeyboardInterrupt raised). A signal handler that sets it stops
            the sweep even where the exception it raises is lost (raised inside a garbage
            collector callback, such as JAX's, Python only prints it).

    Returns:
        Sweep in the JAX default float dtype (float32 unless the caller enabled x64).
    """
    dtype = jnp.result_type(float)
    c = layout.conveyor
    rob = layout.robot
    arc = c.path == "arc"
    if arc:
        # An arc's sweep: the radius as the offset axis, the centre as the origins.
        if directions is not None:
            raise ValueError("directions: an arc conveyor has none to sweep (offsets are radii, origins are centres)")
        offsets = _check_axis("offsets", [c.radius] if offsets is None else offsets)
        if np.any(offsets <= 0):
            raise ValueError("offsets: an arc's radii must be > 0")
        origins = _vectors("origins", c.centre if origins is None else origins, unit=False)
        directions = np.asarray([c.start], float)
        normals = np.asarray([c.axis], float)
    else:
        offsets = _check_axis("offsets", [c.offset] if offsets is None else offsets)
        origins = _vectors("origins", c.origin if origins is None else origins, unit=False)
        directions = _vectors("directions", c.direction if directions is None else directions, unit=True)
        directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        for k, b in enumerate(directions):
            msg = unheld_motion_error(rob, f"directions[{k}]", b)
            if msg is not None:
                raise ValueError(msg)
        normals = _normals(layout, directions)
    _near_base(rob, origins, "origins", f"the distance of the {'centre' if arc else 'origin'} from the robot's base")
    _near_base(rob, offsets[:, None], "offsets", "the radius" if arc else "|offset|", relative=False)
    if lam is None:
        if arc:
            lam = np.linspace(*arc_lam_range(layout, offsets, origins), _tracking.GRID)
        else:
            # Union of the lines' search ranges: the reach ball about the base, projected on each b.
            centers = ((rob.base[None, :] - origins[:, None, :]) * directions[None, :, :]).sum(-1)
            r = _tracking.search_half_width(rob)
            lam = np.linspace(centers.min() - r, centers.max() + r, _tracking.GRID)
    lam = _check_axis("lam", lam)
    if np.any(np.diff(lam) <= 0):
        raise ValueError("lam must be strictly ascending")
    O, K, D, N = origins.shape[0], directions.shape[0], offsets.size, lam.size
    if arc:
        feet = np.broadcast_to(origins[:, None, None, :], (O, K, D, 3)).reshape(-1, 3)
        dirs = np.broadcast_to(np.stack([offsets, 0 * offsets, 0 * offsets], -1)[None, None], (O, K, D, 3)).reshape(-1, 3)
    else:
        feet = (origins[:, None, None, :] + offsets[None, None, :, None] * normals[None, :, None, :]).reshape(-1, 3)
        dirs = np.broadcast_to(directions[None, :, None, :], (O, K, D, 3)).reshape(-1, 3)
    _check_in_arm_plane(rob, feet, (O, K, D), arc)
    L = feet.shape[0]
    for name, x in (("lam", np.abs(lam).max()), ("origins and offsets", np.linalg.norm(feet, axis=1).max() + (offsets.max() if arc else 0.0))):
        msg = precision_error(dtype, f"the largest of {name}", float(x))
        if msg is not None:
            raise ValueError(f"{name}: {msg}")

    devices = list(jax.local_devices() if devices is None else devices)
    ndev = len(devices)
    # The walk's static choices and the chunk size, from the platform the chunks run on (not
    # JAX's default backend).
    platform = devices[0].platform
    stride = _ik.default_stride(N, platform) if stride is None else _ik.check_stride(stride)
    newton = _ik.check_newton(_ik.default_newton(platform) if newton is None else newton)
    if chunk_points is not None and (isinstance(chunk_points, bool) or not isinstance(chunk_points, (int, np.integer)) or chunk_points < 1):
        raise ValueError(f"chunk_points must be an integer >= 1, got {chunk_points!r}")
    per_dev = max(1, (default_chunk_points(platform) if chunk_points is None else int(chunk_points)) // N)
    lines_per_chunk = _lines_per_chunk(L, per_dev, ndev)
    n_chunks = math.ceil(L / lines_per_chunk)
    mesh = jax.sharding.Mesh(np.array(devices), ("lines",))
    by_line = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("lines"))
    replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    put = lambda x, sh=replicated: jax.device_put(jnp.asarray(x, dtype), sh)  # noqa: E731
    fixed = (
        jax.tree_util.tree_map(put, _speed.limits_of(layout, dtype)),
        jax.tree_util.tree_map(put, _speed.line_of(layout, dtype)),
    )
    lam_d, seed_d = put(lam), put(_speed.seed_of(layout, rob))

    eps = np.empty((L, N), dtype)
    vmin = np.empty((L, N), dtype)
    binding = np.empty((L, N), np.int8)
    outside = np.empty((L, N), np.int8)
    arrays = (eps, vmin, binding, outside)

    def collect(i, out, bar):
        """Copy chunk i's results into the arrays (waiting for them); returns the chunks done."""
        lo, hi = i * lines_per_chunk, min(L, (i + 1) * lines_per_chunk)
        for dst, x in zip(arrays, out):
            dst[lo:hi] = np.asarray(x)[: hi - lo]
        bar.update((hi - lo) * N)
        return i + 1

    # Checkpoint: the finished lines, written on Ctrl-C (and every CHECKPOINT_SECONDS), keyed by
    # everything that decides the values, so that a resumed sweep equals an uninterrupted one.
    key = _checkpoint_key(layout, dtype, origins, directions, offsets, lam, lines_per_chunk, (stride, newton, platform))
    done = 0  # chunks finished
    if checkpoint is not None and resume and os.path.exists(checkpoint):
        done = _load_checkpoint(checkpoint, key, arrays, lines_per_chunk)

    def save_checkpoint(n_done):
        if checkpoint is not None:
            _io.atomic_write(checkpoint, lambda f: np.savez(f, key=np.array(key), done=np.array(n_done), eps=eps, vmin=vmin, binding=binding, outside=outside))

    from tqdm.auto import tqdm

    show = progress if progress is not None else _stderr_is_tty()
    last_save = time.monotonic()

    def dispatch(i):
        idx = np.minimum(np.arange(i * lines_per_chunk, (i + 1) * lines_per_chunk), L - 1)  # pad: repeat the last line
        return _sweep_jit(rob, *fixed, put(feet[idx], by_line), put(dirs[idx], by_line), lam_d, seed_d, stride, newton)

    def saved(n_done):
        nonlocal last_save
        if checkpoint is not None and time.monotonic() - last_save > CHECKPOINT_SECONDS:
            save_checkpoint(n_done)
            last_save = time.monotonic()

    def check_stop():
        if stop is not None and stop.is_set():
            raise KeyboardInterrupt("stop requested")

    workers = _host_workers(devices, n_chunks - done)
    with tqdm(total=L * N, unit="pt", unit_scale=True, disable=not show, desc=layout.name) as bar:
        bar.update(min(L, done * lines_per_chunk) * N)
        if workers == 1:
            pending = None
            try:
                for i in range(done, n_chunks):
                    check_stop()
                    out = dispatch(i)  # async dispatch
                    if pending is not None:
                        done = collect(*pending, bar)
                        saved(done)
                    pending = (i, out)
                if pending is not None:
                    done = collect(*pending, bar)  # (a stop set now: the sweep is complete, nothing to keep)
            except KeyboardInterrupt:
                if checkpoint is not None:
                    if pending is not None and pending[0] == done:  # dispatched before the interrupt: keep it
                        done = collect(*pending, bar)
                    save_checkpoint(done)
                raise
        else:
            # On CPU a program runs on its caller's thread, and a walk's loop on one core: chunks
            # run in ``workers`` threads at once, collected in order.
            from concurrent.futures import ThreadPoolExecutor

            pool = ThreadPoolExecutor(workers, thread_name_prefix="dtl_jax-sweep")
            config = caller_config()

            def run(i):
                with config():
                    return [np.asarray(x) for x in dispatch(i)]

            # At most 2 x workers chunks submitted ahead of the one collected next: finished
            # chunks wait for it in memory.
            futures = {i: pool.submit(run, i) for i in range(done, min(n_chunks, done + 2 * workers))}
            try:
                for i in range(done, n_chunks):
                    check_stop()
                    out = futures[i].result()
                    del futures[i]
                    nxt = i + 2 * workers
                    if nxt < n_chunks:
                        futures[nxt] = pool.submit(run, nxt)
                    done = collect(i, out, bar)
                    saved(done)
            except KeyboardInterrupt:
                pool.shutdown(wait=False, cancel_futures=True)
                if checkpoint is not None:
                    # Keep the chunks finished in order before the interrupt.
                    while done in futures and futures[done].done() and not futures[done].cancelled() and futures[done].exception() is None:
                        done = collect(done, futures.pop(done).result(), bar)
                    save_checkpoint(done)
                raise
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=True)

    shape = (O, K, D, N)
    meta = _io.metadata(layout)
    src = layout.source
    meta["layout_toml"] = src.read_text() if src is not None and src.is_file() else None
    meta["devices"] = [str(d) for d in devices]
    return Sweep(
        origins=origins.astype(dtype), directions=directions.astype(dtype), normals=normals.astype(dtype),
        offsets=offsets.astype(dtype), lam=lam.astype(dtype),
        eps=eps.reshape(shape), vmin=vmin.reshape(shape), binding=binding.reshape(shape), in_gtl=(outside == 0).reshape(shape), outside=outside.reshape(shape),
        meta=meta,
    )


#: Sweeps of up to this many full chunks are cut into equal chunks instead (a shape per sweep
#: size, but no padded chunk: 100 lines in chunks of 65 computed 130); larger sweeps use full
#: chunks, one compiled shape whatever their size, padding at most 1 / BALANCE_CHUNKS of it.
BALANCE_CHUNKS = 4


#: Most chunks a CPU sweep runs at once (one per core up to this): each needs its own work space.
MAX_CPU_WORKERS = 8


def _host_workers(devices, n_chunks: int) -> int:
    """Chunks run at once: on CPU one per core for the devices (up to ``MAX_CPU_WORKERS``),
    since XLA runs a program on its caller's thread and the walk's loop on one core; elsewhere 1
    (dispatch is asynchronous and the device runs one chunk's many lines at once)."""
    if devices[0].platform != "cpu" or n_chunks < 2:
        return 1
    return max(1, min(_cores() // len(devices), MAX_CPU_WORKERS, n_chunks))


def _cores() -> int:
    """CPU cores this process may use: its affinity, within a cgroup v2 CPU quota if any."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:
            quota, period = f.read().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, int(int(quota) // int(period))))
    except (OSError, ValueError):
        pass
    return cores


def _lines_per_chunk(L: int, per_dev: int, ndev: int) -> int:
    """Lines per chunk (a multiple of the device count) for L lines, at most per_dev per device."""
    n = math.ceil(L / (per_dev * ndev))
    if n > BALANCE_CHUNKS:
        return per_dev * ndev
    return ndev * math.ceil(math.ceil(L / n) / ndev)


def _check_in_arm_plane(rob, feet, shape, arc: bool) -> None:
    """Refuse a line whose foot (an arc's centre) lies off the arm along a direction no joint
    moves the tool (``layout.unheld_position_error``: a planar arm's plane): it would be computed
    as if it were in the plane. All lines at once; the message names the first such one."""
    i = first_off_arm(rob, feet)
    if i is not None:
        o, k, d = np.unravel_index(i, shape)
        what = f"origins[{o}]" if arc else f"origins[{o}] + offsets[{d}] * normal[{k}]"
        raise ValueError(unheld_position_error(rob, what, feet[i]))


#: Seconds between checkpoint writes during a sweep (it is also written on Ctrl-C).
CHECKPOINT_SECONDS = 60.0


def _checkpoint_key(layout, dtype, origins, directions, offsets, lam, lines_per_chunk, walk=()) -> str:
    import hashlib

    from dtl_jax import cache

    h = hashlib.sha256()
    src = layout.source
    h.update(src.read_bytes() if src is not None and src.is_file() else repr(layout).encode())
    # The layout file alone does not decide the values: the robot file it names (and its
    # includes) can change under it, and so can dtl_jax. The compiled model, the limits in use
    # (robot-file limits included) and dtl_jax's source do.
    h.update(layout.robot.cache_fingerprint().encode())
    h.update(repr((layout.velocity, layout.acceleration, layout.torque, layout.seed, layout.payload, layout.conveyor)).encode())
    h.update(cache._source_digest().encode())
    # The walk's choices (stride, Newton loop, platform) and the versions give the same values
    # only to the tests' tolerances: a point on a joint-range end may fall either side.
    h.update(f"{walk} {cache._versions()}".encode())
    for a in (origins, directions, offsets, lam):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    h.update(f"{np.dtype(dtype)} {lines_per_chunk}".encode())
    return h.hexdigest()


def _load_checkpoint(path, key, arrays, lines_per_chunk) -> int:
    """Copy a checkpoint's finished lines into ``arrays``; returns the chunks finished.

    Raises:
        ValueError: naming the file, where it is not a readable checkpoint (truncated, not an NPZ,
            missing arrays) or is of another sweep.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            found = str(z["key"])
            if found == key:
                done = int(z["done"])
                n = min(arrays[0].shape[0], done * lines_per_chunk)
                for dst, name in zip(arrays[:3], ("eps", "vmin", "binding")):
                    dst[:n] = z[name][:n]
                # A checkpoint written before ``outside`` was recorded holds in_gtl: -1 (not
                # recorded) outside the GTL, as load_sweep reads such a sweep.
                arrays[3][:n] = z["outside"][:n] if "outside" in z.files else np.where(z["in_gtl"][:n], 0, -1)
    # np.load raises ValueError for a file that is no NPZ (or holds pickled objects), zipfile's
    # BadZipFile for a truncated one.
    except (OSError, KeyError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable sweep checkpoint ({type(exc).__name__}: {exc}): remove it or drop resume") from None
    if found != key:
        raise ValueError(f"{path}: checkpoint of another sweep (layout, robot model, limits, axes, dtype, chunk size or dtl_jax's code differ): remove it or drop resume")
    return done


def _stderr_is_tty() -> bool:
    import sys

    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


@dataclasses.dataclass(frozen=True)
class ContourMap:
    """vbar and friends over a grid of conveyor offsets and line positions.

    Attributes:
        offsets: (D,) conveyor offsets d [m] along ``conveyor.normal``.
        lam: (N,) positions along the line [m].
        vbar: (D, N) maximum permissible line-speed [m/s]; 0 outside the GTL.
        vmin: (D, N) minimum feasible line-speed [m/s] (0 in the paper's case; inf where none).
        eps: (D, N) 1 / vbar [s/m].
        in_gtl: (D, N) bool, inside the geometric tracking line.
        binding: (D, N) int, binding constraint (index into ``BINDING_NAMES``; -1 outside).
        outside: (D, N) int8, why a point is outside the GTL (index into ``OUTSIDE_NAMES``; 0 inside).
        path: the conveyor's kind, "line" or "arc" (then ``offsets`` are radii, and lam beyond
            +-pi r goes round its circle again).
    """

    offsets: np.ndarray
    lam: np.ndarray
    vbar: np.ndarray
    vmin: np.ndarray
    eps: np.ndarray
    in_gtl: np.ndarray
    binding: np.ndarray
    outside: np.ndarray
    path: str = "line"


def _lines(layout: Layout, offsets: np.ndarray, dtype):
    line = _speed.line_of(layout, dtype)
    c = layout.conveyor
    feet = jnp.asarray(np.asarray(c.origin)[None, :] + offsets[:, None] * np.asarray(c.normal)[None, :], dtype)
    return line, feet


def _near_base(robot, x: np.ndarray, name: str, what: str, relative: bool = True) -> None:
    """Refuse distances beyond ``layout.FAR_REACHES`` reaches, as a layout's conveyor does (far
    beyond reach, float32 cannot place the line to the workspace's scale): of the points ``x``
    (K, 3) from the base (``relative``), or of the values ``x`` (K, 1)."""
    dist = np.linalg.norm(x - np.asarray(robot.base)[None, :] if relative else x, axis=1)
    for i, d in enumerate(dist):
        msg = far_reach_error(robot, what, float(d))
        if msg is not None:
            raise ValueError(f"{name}[{i}]: {msg}")


def _check_axis(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a non-empty array of finite numbers [m]")
    return x


def contour_map(layout: Layout, offsets, lam, **sweep_kw) -> ContourMap:
    """vbar over (offset, lam) (Fig. 4 of the paper): a :func:`sweep` over offsets.

    Args:
        layout: the workcell; its conveyor's offset is replaced by each of ``offsets``.
        offsets: (D,) offsets d [m]; for an arc conveyor, its radii [m].
        lam: (N,) ascending positions along each line [m].
        **sweep_kw: ``chunk_points``, ``devices``, ``progress`` of :func:`sweep`.

    Returns:
        ContourMap with (D, N) arrays.
    """
    s = sweep(layout, offsets=offsets, lam=lam, **sweep_kw)
    return ContourMap(offsets=s.offsets, lam=s.lam, vbar=s.vbar[0, 0], vmin=s.vmin[0, 0], eps=s.eps[0, 0], in_gtl=s.in_gtl[0, 0], binding=s.binding[0, 0], outside=s.outside[0, 0],
                      path=layout.conveyor.path)


@dataclasses.dataclass(frozen=True)
class TrackingRegion:
    """The feasible tracking region at one speed: DTL(v) for each offset (Fig. 3 of the paper).

    Attributes:
        speed: line speed v [m/s].
        offsets: (D,) offsets [m].
        intervals: per offset, the sorted DTL intervals [(lam_1, lam_2), ...] [m].
        length: (D,) total DTL length per offset [m].
        area: integral of ``length`` over the offsets [m^2] (trapezoid rule).
    """

    speed: float
    offsets: np.ndarray
    intervals: list[list[tuple[float, float]]]
    length: np.ndarray
    area: float


def _region(robot, with_gtl, limits, line, feet, dirs, lams, seed, speed):
    """Each line's intervals at ``speed`` and, where ``with_gtl`` (static), its GTL's too (an
    arc's DTL intervals are reported in the numbers of the GTL interval that holds them)."""

    def one(foot, b, lam):
        ln = _member(line, foot, b)
        states, sp = _speed.evaluate_line(robot, limits, ln, lam, seed)
        iv = _tracking.refine_intervals(robot, limits, ln, lam, seed, states, sp, speed)
        return iv, (_tracking.refine_intervals(robot, limits, ln, lam, seed, states, sp, jnp.zeros_like(speed)) if with_gtl else None)

    return jax.vmap(one)(feet, dirs, lams)


_region_jit = Program(_region, static_argnums=(0, 1))


def _region_args(layout: Layout, offsets, speed: float, grid: int):
    """``tracking_region``'s checked offsets (D,), on an arc each circle's search range (lo, hi)
    ((D,), (D,) [m]; None on a line), and its program's arguments."""
    grid = _tracking.check_grid(grid)
    offsets = _check_axis("offsets", offsets)
    if np.any(np.diff(offsets) <= 0):  # the area integrates over them: descending ones gave a negative area
        raise ValueError("offsets must be strictly ascending")
    if not (np.isfinite(speed) and speed >= 0):
        raise ValueError(f"speed must be a finite number >= 0 [m/s], got {speed!r}")
    dtype = jnp.result_type(float)
    rob = layout.robot
    c = layout.conveyor
    line = _speed.line_of(layout, dtype)
    arc = c.path == "arc"
    if arc:
        # Offsets are radii: each circle's lam over its own stretch within reach (its search
        # range: the whole circle, [-pi r, pi r], where the reach holds it all).
        if np.any(offsets <= 0):
            raise ValueError("offsets: an arc's radii must be > 0")
        _tracking.warn_if_coarse_arc(layout, grid, offsets)
        feet = jnp.asarray(np.broadcast_to(np.asarray(c.centre, float), (offsets.size, 3)), dtype)
        dirs = jnp.asarray(np.stack([offsets, 0 * offsets, 0 * offsets], -1), dtype)
        windows = lo, hi = _tracking.arc_windows(layout, offsets)
        # Each circle's points and lam (the layout's own radius is checked by line_of).
        far = max(float(np.linalg.norm(c.centre)) + float(offsets.max()), float(np.max(np.abs([lo, hi]))))
        msg = precision_error(dtype, "the largest position on these circles (from the world's origin, or along them)", far)
        if msg is not None:
            raise ValueError(f"offsets: {msg}")
        lams = jnp.asarray(lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, grid)[None, :], dtype)
    else:
        windows = None
        line, feet = _lines(layout, offsets, dtype)
        dirs = jnp.broadcast_to(jnp.asarray(c.direction, dtype), (offsets.size, 3))
        # Offsets move the line along the normal (perpendicular to b): every line has the same range.
        lams = jnp.broadcast_to(jnp.linspace(*_tracking.search_range(layout), grid, dtype=dtype), (offsets.size, grid))
    return offsets, windows, (rob, bool(arc and speed > 0), _speed.limits_of(layout, dtype), line, feet, dirs, lams, jnp.asarray(_speed.seed_of(layout, rob), dtype), jnp.asarray(speed, dtype))


def arc_lam_range(layout: Layout, radii, centres=None) -> tuple[float, float]:
    """A lam range [m] over the circles of ``radii`` [m] about each of ``centres`` ((C, 3) [m],
    default the layout's; its axis and start): the union of their stretches within reach
    (``tracking.arc_window``), or every circle once, +-pi r of the largest, where one of them is
    gridded whole or its stretch runs across the seam (a 1 km arc's 4 m, not its whole circle:
    2048 points over +-pi km are 3 m apart, 201 points 31 m). The default lam of a sweep and of
    the CLI's contour map on an arc."""
    radii = np.atleast_1d(np.asarray(radii, float))
    centres = np.atleast_2d(np.asarray(layout.conveyor.centre if centres is None else centres, float))
    top = float(np.pi * radii.max())
    lows, highs = [], []
    for centre in centres:
        lo, hi = _tracking.arc_windows(layout, radii, centre)
        if any(_tracking.whole_circle(a, b, r) for a, b, r in zip(lo, hi, radii)) or np.any(lo < -np.pi * radii) or np.any(hi > np.pi * radii):
            return -top, top
        lows.append(lo.min())
        highs.append(hi.max())
    return float(min(lows)), float(max(highs))


def prepare_tracking_region(layout: Layout, offsets, speed: float, *, grid: int = _tracking.GRID) -> None:
    """Compile (or load) the program of ``tracking_region(layout, offsets, speed, grid=grid)``
    without running it: for a caller with other work meanwhile (``cache.in_background``). Any
    speed (> 0 on an arc) and offsets of the same count use it."""
    _region_jit.prepare(*_region_args(layout, offsets, speed, grid)[2])


def tracking_region(layout: Layout, offsets, speed: float, *, grid: int = _tracking.GRID) -> TrackingRegion:
    """DTL(v) on every line of ``offsets`` (speed 0 gives the GTLs), vmapped over the lines.

    Args:
        layout: the workcell.
        offsets: (D,) strictly ascending offsets [m]; for an arc conveyor, its radii [m] (each
            circle's lam over its own search range, ``tracking.arc_window``: [-pi r, pi r]
            where the reach holds the whole circle, else its stretch within reach).
        speed: line speed v [m/s] (>= 0).
        grid: grid points per line for bracketing.

    Raises:
        ValueError: offsets not finite or not strictly ascending, or speed not finite and >= 0.
    """
    offsets, windows, args = _region_args(layout, offsets, speed, grid)
    iv, gtl = _region_jit(*args)
    if bool(jnp.any(iv.overflow)):
        raise _tracking.AnalysisError(f"more than {_tracking.MAX_INTERVALS} intervals on a line (tracking.MAX_INTERVALS): its feasibility changes too often to report")
    as_lists = lambda x: [[(float(a), float(b)) for a, b in zip(np.asarray(x.start)[i, : c], np.asarray(x.end)[i, : c])] for i, c in enumerate(np.asarray(x.count))]  # noqa: E731
    intervals = as_lists(iv)
    if windows is not None:  # an arc: in the numbers tracking reports (one interval through the seam)
        gtls, gtl_seams = (as_lists(gtl), np.asarray(gtl.seam)) if gtl is not None else (intervals, np.asarray(iv.seam))
        intervals = [_tracking.arc_numbers(ivs, a, b, r, g, bool(j), bool(k)) for ivs, r, g, a, b, j, k in zip(intervals, offsets, gtls, *windows, np.asarray(iv.seam), gtl_seams)]
    length = np.asarray(jax.vmap(_tracking.Intervals.length)(iv))
    area = float(np.trapezoid(length, offsets)) if offsets.size > 1 else 0.0
    return TrackingRegion(speed=float(speed), offsets=offsets, intervals=intervals, length=length, area=area)
