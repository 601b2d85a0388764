"""Compiled programs kept across processes: the program cache.

dtl_jax's jitted entry points (:class:`Program`) are traced and compiled once per robot, dtype and
argument shapes; tracing MJX and compiling take seconds to minutes where running takes
milliseconds. With the cache on, each compiled executable is also written to a folder and the
next process loads it instead of tracing and compiling again.

- The CLI uses the cache by default (``dtl-jax --no-cache`` or ``--cache-dir`` to change that);
  API users turn it on with one call, :func:`enable_cache`. Neither touches JAX's configuration:
  the cache is dtl_jax's own (``jax.experimental.serialize_executable``).
- Where: ``$DTL_JAX_CACHE_DIR`` if set (``off`` turns the cache off), else the platform's user
  cache folder (``$XDG_CACHE_HOME/dtl_jax``, ``~/.cache/dtl_jax``, ``~/Library/Caches/dtl_jax``,
  ``%LOCALAPPDATA%\\dtl_jax\\Cache``).
- An entry is keyed by a hash of everything its program depends on: the entry point, the
  compiled MuJoCo model (its MJB bytes), the site and task, the arguments' shapes, dtypes and
  shardings, the static arguments, dtl_jax's own source and settings, the JAX, jaxlib, MuJoCo
  and MJX versions, the backend and devices, and ``XLA_FLAGS``.
- Every entry carries its key and a SHA-256 of its contents: a stale, truncated, corrupt or
  foreign entry is detected (a :class:`CacheWarning`), rebuilt and replaced, never used.
- An entry that loads but whose program cannot run (its serialized code lacks functions: seen
  with jaxlib 0.10.2 on CPU, "Function broadcast_multiply_fusion.7 not found" at dispatch, in
  every process that loads it, for entries written by a process that had compiled other
  programs first with ``XLA_FLAGS`` set, as the test suite's do) is caught on its first run,
  which waits for the result: the call is compiled and run afresh, with a :class:`CacheWarning`,
  and the entry rewritten from the fresh executable. A result is never lost to a bad entry.
- Entries are written to a temporary file and renamed into place, so processes writing the same
  folder at once never see or leave a partial entry. A folder that cannot be written (read-only,
  full) gives one :class:`CacheWarning` and the answer as without the cache.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import inspect
import os
import pickle
import struct
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import numpy as np

__all__ = ["CacheInfo", "CacheWarning", "Program", "cache_dir", "cache_info", "clear_cache", "default_cache_dir", "disable_cache", "enable_cache"]

#: Environment variable that moves the cache folder (or turns the cache off: "off").
ENV_DIR = "DTL_JAX_CACHE_DIR"
#: File name suffix of entries (``clear_cache`` removes only these).
SUFFIX = ".dtlx"
_MAGIC = b"DTLJAX-PROGRAM-1"
_HEADER = struct.Struct(f"<{len(_MAGIC)}s32s32sQ")  # magic, sha256(key), sha256(payload), payload length


#: JAX settings a caller may set for its own thread only (``with jax.enable_x64(True): ...``)
#: that change a trace: part of every key, and applied in the CPU sweep's worker threads.
THREAD_LOCAL_CONFIG = ("enable_x64", "default_matmul_precision", "numpy_dtype_promotion", "numpy_rank_promotion", "default_device", "debug_nans", "debug_infs")


def _thread_local_states() -> list:
    """JAX's ``State`` objects of ``THREAD_LOCAL_CONFIG`` (those this JAX has)."""
    return [st for st in (getattr(jax, name, None) for name in THREAD_LOCAL_CONFIG) if hasattr(st, "value")]


def _context() -> tuple:
    """This thread's values of ``THREAD_LOCAL_CONFIG``."""
    return tuple(str(st.value) for st in _thread_local_states())


def caller_config():
    """A context manager factory that applies, in another thread, this thread's values of
    ``THREAD_LOCAL_CONFIG`` (JAX's context-manager settings do not cross threads)."""
    import contextlib

    states = [(st, st.value) for st in _thread_local_states()]

    @contextlib.contextmanager
    def apply():
        with contextlib.ExitStack() as stack:
            for st, value in states:
                stack.enter_context(st(value))
            yield

    return apply


@contextlib.contextmanager
def in_background(fn: Callable, *args, quiet: bool = False):
    """Run ``fn(*args)`` in a second thread (with this thread's JAX settings, see
    :func:`caller_config`) while the ``with`` body runs; on leaving it, wait for the thread (also
    where the body raised: that exception then propagates) and raise the thread's exception if
    it raised one; ``quiet``: drop its ``Exception`` instead, for work that only saves time)."""
    apply = caller_config()
    err: list[BaseException] = []

    def run():
        try:
            with apply():
                fn(*args)
        except Exception as exc:  # noqa: BLE001 - re-raised in the caller's thread (unless quiet)
            if not quiet:
                err.append(exc)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            err.append(exc)

    t = threading.Thread(target=run, name="dtl_jax-prepare")
    t.start()
    try:
        yield
    finally:
        t.join()  # also where the body raised: no thread left compiling at interpreter exit
    if err:
        raise err[0]


#: Executables a Program keeps in memory (the oldest are dropped beyond it, with the static
#: arguments they keep alive: a loop over many robots does not hold every model).
MEMORY_ENTRIES = 64
#: Traces or entries ``Program.out_shapes`` keeps for calls not yet made (per Program).
PENDING_ENTRIES = 4


class CacheWarning(UserWarning):
    """The program cache could not be used for one entry or folder (the answer is unaffected)."""


_lock = threading.Lock()
_dir: Path | None = None
_warned: set[str] = set()


def default_cache_dir() -> Path | None:
    """The folder the cache uses by default: ``$DTL_JAX_CACHE_DIR`` (None if it is "off"), else
    the platform's user cache folder."""
    env = os.environ.get(ENV_DIR)
    if env is not None and env.strip():
        return None if env.strip().lower() in ("off", "none", "0", "false") else Path(env).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
        return base / "dtl_jax" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "dtl_jax"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache") / "dtl_jax"


def enable_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep compiled programs in ``path`` (default :func:`default_cache_dir`) from now on.

    The one call an API user needs; it changes no JAX setting. Returns the folder (None where
    ``$DTL_JAX_CACHE_DIR`` is "off" and no path is given)."""
    global _dir
    _dir = Path(path).expanduser() if path is not None else default_cache_dir()
    return _dir


def disable_cache() -> None:
    """Stop reading and writing the cache (programs compiled in this process stay in memory)."""
    global _dir
    _dir = None


def cache_dir() -> Path | None:
    """The folder in use, or None when the cache is off."""
    return _dir


class CacheInfo(NamedTuple):
    path: Path | None
    entries: int
    bytes: int


def _entries(path: Path | None) -> list[Path]:
    if path is None or not path.is_dir():
        return []
    return sorted(p for p in path.iterdir() if p.name.endswith(SUFFIX) and p.is_file())


def cache_info(path: str | os.PathLike | None = None) -> CacheInfo:
    """Entries and their total size in ``path`` (default: the folder in use, else the default)."""
    p = Path(path) if path is not None else (_dir or default_cache_dir())
    files = _entries(p)
    return CacheInfo(p, len(files), sum(f.stat().st_size for f in files))


def clear_cache(path: str | os.PathLike | None = None) -> int:
    """Delete the cache's entries (only dtl_jax's files) in ``path``; returns how many."""
    p = Path(path) if path is not None else (_dir or default_cache_dir())
    n = 0
    for f in _entries(p):
        try:
            f.unlink()
            n += 1
        except FileNotFoundError:  # another process cleared it first
            pass
    return n


def _warn_once(kind: str, message: str) -> None:
    if kind not in _warned:
        _warned.add(kind)
        warnings.warn(message, CacheWarning, stacklevel=4)


# ---------------------------------------------------------------------------------------------
# Keys


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    """SHA-256 of dtl_jax's own source files: any code change gives new keys."""
    h = hashlib.sha256()
    pkg = Path(__file__).resolve().parent
    for f in sorted(pkg.rglob("*.py")):
        h.update(f.relative_to(pkg).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _versions() -> str:
    import importlib.metadata as md

    import jaxlib
    import mujoco

    try:
        mjx = md.version("mujoco-mjx")
    except md.PackageNotFoundError:
        mjx = "?"
    return f"python {sys.version_info[:3]} jax {jax.__version__} jaxlib {jaxlib.__version__} mujoco {mujoco.__version__} mjx {mjx}"


#: The modules whose settings a traced program reads.
_TRACED_MODULES = ("dtl_jax.robot", "dtl_jax.linalg", "dtl_jax.ik", "dtl_jax.speed", "dtl_jax.tracking", "dtl_jax.sweep", "dtl_jax.optimise", "dtl_jax.plots")


def _settings() -> str:
    """The settings read when a program is traced: dtl_jax's module constants (UPPER_CASE names,
    which a user may change), the JAX options that change a trace, and ``XLA_FLAGS``."""
    import importlib

    parts = []
    for name in _TRACED_MODULES:
        mod = importlib.import_module(name)
        for k, v in sorted(vars(mod).items()):
            text = _stable(v) if k.isupper() and not k.startswith("_") else None
            if text is not None:
                parts.append(f"{name}.{k}={text}")
    cfg = jax.config
    parts.append(f"x64={cfg.jax_enable_x64} matmul={cfg.jax_default_matmul_precision}")
    parts.append(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}")
    return "\n".join(parts)


def _stable(v) -> str | None:
    """repr of a setting that is the same in every process (None for other kinds of value)."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return repr(v)
    if isinstance(v, tuple):
        parts = [_stable(x) for x in v]
        return None if None in parts else "(" + ",".join(parts) + ")"
    if isinstance(v, dict):
        parts = sorted((str(k), _stable(x)) for k, x in v.items())
        return None if any(p[1] is None for p in parts) else "{" + ",".join(f"{k}:{x}" for k, x in parts) + "}"
    return None


def _devices(leaves) -> str:
    """The backend and the devices the program runs on (shardings of committed arrays, else the
    default device)."""
    dev = jax.devices()[0]
    out = [f"{dev.platform} {dev.client.platform_version} {dev.device_kind} x{jax.device_count()}"]
    for x in leaves:
        if isinstance(x, jax.Array):
            # The devices themselves, in mesh order: a sharding's text names only the mesh's
            # shape, and a program compiled for devices 0-1 cannot run on devices 2-3.
            sh = x.sharding
            mesh = getattr(sh, "mesh", None)
            ids = [d.id for d in mesh.devices.flat] if mesh is not None and hasattr(mesh, "devices") else sorted(d.id for d in sh.device_set)
            out.append(f"{sh} on {ids}")
    return "\n".join(out)


def _devices_of(ids: list[int]) -> list:
    """The default backend's devices with these ids, in this order."""
    by_id = {d.id: d for d in jax.devices()}
    return [by_id[i] for i in ids]


def _fingerprint(x: Any) -> str | None:
    """A stable text for a static argument, or None if it has none (then no disk cache)."""
    fp = getattr(x, "cache_fingerprint", None)
    return fp() if callable(fp) else _stable(x)


def _aval(x) -> str:
    t = jax.typeof(x)
    return f"{t.str_short()}{'~' if getattr(t, 'weak_type', False) else ''}"


# ---------------------------------------------------------------------------------------------
# Entries


def _read(path: Path, key_digest: bytes):
    """The payload of an entry, or None if there is none; raises ValueError where it is corrupt."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    if len(data) < _HEADER.size:
        raise ValueError("truncated header")
    magic, kd, pd, n = _HEADER.unpack_from(data)
    if magic != _MAGIC:
        raise ValueError("not a dtl_jax program entry")
    if kd != key_digest:
        raise ValueError("entry of another program")
    payload = data[_HEADER.size :]
    if len(payload) != n:
        raise ValueError(f"truncated ({len(payload)} of {n} bytes)")
    if hashlib.sha256(payload).digest() != pd:
        raise ValueError("checksum mismatch")
    return payload


def _missing_function(exc: Exception) -> bool:
    """Whether a runtime error is a loaded executable's missing code ("Function
    broadcast_multiply_fusion.7 not found (type id: 1)"), not the program's own failure."""
    msg = str(exc)
    return "Function " in msg and " not found" in msg


def _entry_path(folder: Path, key: str) -> tuple[bytes, Path]:
    """An entry's key digest and file."""
    kd = hashlib.sha256(key.encode()).digest()
    return kd, folder / (kd.hex()[:40] + SUFFIX)


def _write(path: Path, key_digest: bytes, payload: bytes) -> None:
    """Write an entry atomically (a temporary file renamed into place)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = _HEADER.pack(_MAGIC, key_digest, hashlib.sha256(payload).digest(), len(payload))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=SUFFIX + ".part")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(header)
            f.write(payload)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide a shared cache from its other users
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


@dataclasses.dataclass
class Stats:
    """What a :class:`Program` did in this process (for tests and benchmarks)."""

    compiled: int = 0  # traced and compiled here (with the cache on or off)
    loaded: int = 0  # loaded from the cache folder
    rebuilt: int = 0  # entries found corrupt or foreign and replaced
    unrunnable: int = 0  # entries that loaded but could not run (compiled afresh, rewritten)
    write_failed: int = 0


@functools.cache
def _takes_option(name: str, value) -> bool:
    """Whether this jaxlib's CPU compiler takes the XLA option: one trivial compile with it,
    once per process. jaxlib 0.11 has no ``xla_cpu_use_fusion_emitters`` (its CPU compiler
    dropped them) and fails every compile given it: "No such compile option"."""
    try:
        jax.jit(lambda x: x + 1, compiler_options={name: value}).lower(np.float32(0)).compile()
    except Exception:  # noqa: BLE001 - an option that fails a trivial compile would fail ours
        return False
    return True


def compiler_options(cpu: dict | None = None) -> dict:
    """XLA options for dtl_jax's programs on the current backend: on CPU, no fusion emitters
    (MJX's programs compile about a third faster and run 10-15% faster so; measured in
    BENCHMARKS.md) and a program's own ``cpu`` options, each unless ``XLA_FLAGS`` sets it or
    this jaxlib's compiler does not know it. Per program: nothing global."""
    if jax.default_backend() != "cpu":
        return {}
    flags = os.environ.get("XLA_FLAGS", "")
    opts = {"xla_cpu_use_fusion_emitters": False} | (cpu or {})
    return {k: v for k, v in opts.items() if k not in flags and _takes_option(k, v)}


class Program:
    """A jitted entry point whose compiled executables persist in the cache folder when it is on.

    Called like the function (static arguments included): ``jax.jit(fun, static_argnums)`` with
    :func:`compiler_options`, its executables kept in memory per signature (and in the cache
    folder when the cache is on). Called with tracers (under another transformation) it is part
    of that transformation's program. Calls from several threads at once (the CPU sweep's
    workers) are safe: a new signature is compiled once while the others wait, and each thread
    runs its own call.

    Args:
        fun: the function.
        static_argnums: its static arguments (each needs a stable fingerprint for the disk
            cache: a ``cache_fingerprint()`` method, or a number, string, None or a tuple of them).
        name: the entry point's name in keys (default ``module.qualname``).
        cpu_options: XLA options of this program on CPU (see :func:`compiler_options`).
    """

    def __init__(self, fun: Callable, static_argnums: tuple[int, ...] = (), name: str | None = None, cpu_options: dict | None = None):
        self.fun = fun
        self.cpu_options = dict(cpu_options or {})
        self.static_argnums = tuple(static_argnums)
        self._jits: dict = {}
        self.name = name or f"{fun.__module__}.{fun.__qualname__}"
        self._memory: dict = {}
        # What out_shapes found for a call not yet made (its trace, or its entry's bytes), by
        # memory key, for that call's compilation or loading; at most PENDING_ENTRIES.
        self._pending: dict = {}
        self._signature = inspect.signature(fun)
        self.stats = Stats()
        self._first = threading.RLock()  # held while a new signature is compiled
        self._unchecked: set = set()  # ids of executables loaded from the folder, not yet run
        functools.update_wrapper(self, fun)

    @property
    def jit(self):
        """``jax.jit`` of the function with this backend's :func:`compiler_options`."""
        opts = compiler_options(self.cpu_options)
        key = tuple(sorted(opts.items()))
        if key not in self._jits:
            self._jits[key] = jax.jit(self.fun, static_argnums=self.static_argnums, compiler_options=opts or None)
        return self._jits[key]

    def lower(self, *args, **kwargs):
        return self.jit.lower(*args, **kwargs)

    def _call_key(self, args):
        """(args with static defaults filled in, statics, dynamic args, treedef, signature,
        memory key) of a call; None inside another transformation (tracers); the memory key is
        None where a static argument is unhashable."""
        if self.static_argnums and len(args) <= max(self.static_argnums):  # static defaults, as arguments
            params = list(self._signature.parameters.values())
            args = args + tuple(p.default for p in params[len(args) : max(self.static_argnums) + 1])
        statics = tuple(args[i] for i in self.static_argnums)
        dynamic = tuple(a for i, a in enumerate(args) if i not in self.static_argnums)
        leaves, treedef = jax.tree_util.tree_flatten(dynamic)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return None
        sig = (treedef, tuple(_aval(x) for x in leaves), _devices(leaves))
        # Robots (hashed by identity) by id, kept alive with the entry; numbers, names by value.
        mem_key = (tuple(("id", id(s)) if hasattr(s, "cache_fingerprint") else s for s in statics), sig, _context())
        try:
            hash(mem_key)
        except TypeError:  # an unhashable static argument: jax.jit's own error
            mem_key = None
        return args, statics, dynamic, treedef, sig, mem_key

    def __call__(self, *args):
        call = self._call_key(args)
        if call is None:
            return self._inner(*args)  # inside another transformation: part of its program
        if call[5] is None:
            return self.jit(*args)
        compiled = self._executable(call)
        if id(compiled) in self._unchecked:
            return self._first_run(call, compiled)
        return compiled(*call[2])

    def _first_run(self, call, compiled):
        """The first run of an executable loaded from the cache folder, waited for: where its
        code is incomplete (:func:`_missing_function`) the call is compiled and run afresh, and
        its entry is rewritten from the fresh executable."""
        args, statics, dynamic, treedef, sig, mem_key = call
        try:
            out = jax.block_until_ready(compiled(*dynamic))
        except jax.errors.JaxRuntimeError as exc:
            if not _missing_function(exc):
                raise
            error = exc
        else:
            self._unchecked.discard(id(compiled))
            return out
        with self._first:
            hit = self._recall(mem_key, statics)
            if hit is not None and hit is not compiled:  # another thread replaced it already
                return hit(*dynamic)
            fresh = self._compile_trace(args)
            with _lock:
                self._memory[mem_key] = (statics, fresh)
            self._unchecked.discard(id(compiled))
            self.stats.unrunnable += 1
            folder, key = _dir, self._disk_key(statics, treedef, sig)
            path = None
            if folder is not None and key is not None:
                kd, path = _entry_path(folder, key)
                self._store(folder, path, kd, fresh)
            warnings.warn(f"dtl_jax: program cache entry {path} of {self.name} loaded but could not run ({error}); "
                          f"compiled afresh and rewritten", CacheWarning, stacklevel=3)
        return fresh(*dynamic)

    def prepare(self, *args) -> None:
        """Make the executable for a call with ``args`` ready (loaded from the cache folder, or
        traced and compiled) without running it: from a second thread, so that one program
        compiles or loads while another does (XLA compiles without Python's lock)."""
        call = self._call_key(args)
        if call is not None and call[5] is not None:
            self._executable(call)

    def out_shapes(self, *args):
        """The outputs' shapes and dtypes (a pytree of ``jax.ShapeDtypeStruct``) of a call with
        ``args``, without running it: from the executable in memory, else from its entry in the
        cache folder (no loading), else by tracing (kept for the call's compilation)."""
        call = self._call_key(args)
        if call is None:
            return self._inner.eval_shape(*args)
        if call[5] is None:
            return self.jit.eval_shape(*args)
        args, statics, dynamic, treedef, sig, mem_key = call
        compiled = self._recall(mem_key, statics)
        if compiled is not None:
            return compiled.out_info
        folder = _dir
        key = self._disk_key(statics, treedef, sig)
        if folder is not None and key is not None:
            try:
                kd, path = _entry_path(folder, key)
                payload = _read(path, kd)
                if payload is not None:
                    entry = pickle.loads(payload)
                    if len(entry) == 5:
                        self._keep(mem_key, ("payload", key, payload))  # read once: the call loads from it
                        return entry[2].unflatten([jax.ShapeDtypeStruct(shape, jax.numpy.dtype(dtype)) for shape, dtype in entry[3]])
            except Exception:  # noqa: BLE001 - an unreadable entry: the call rebuilds it, with its warning
                pass
        with _lock:
            kept = self._pending.get(mem_key)
        if kept is not None and kept[0] == "lowered":
            return kept[1].out_info
        lowered = self.jit.lower(*args)
        self._keep(mem_key, ("lowered", lowered))
        return lowered.out_info

    def _keep(self, mem_key, item) -> None:
        with _lock:
            self._pending[mem_key] = item
            while len(self._pending) > PENDING_ENTRIES:  # calls that never came: the oldest go
                self._pending.pop(next(iter(self._pending)))

    def _executable(self, call):
        args, statics, dynamic, treedef, sig, mem_key = call
        compiled = self._recall(mem_key, statics)
        if compiled is None:
            # A new signature is compiled (or loaded) once: threads calling at once wait for it
            # here, and each runs it after the lock is released.
            with self._first:
                compiled = self._recall(mem_key, statics)
                if compiled is None:
                    with _lock:
                        pending = self._pending.pop(mem_key, None)
                    compiled = self._compile(_dir, args, statics, treedef, sig, pending)
                    with _lock:
                        self._memory[mem_key] = (statics, compiled)  # statics kept alive: their ids stay theirs
                        while len(self._memory) > MEMORY_ENTRIES:  # the oldest go (robots, models with them)
                            self._memory.pop(next(iter(self._memory)))
        with _lock:
            self._pending.pop(mem_key, None)  # found in memory: what out_shapes kept is not needed
        return compiled

    def _recall(self, mem_key, statics):
        hit = self._memory.get(mem_key)
        if hit is not None and all(a is b or not hasattr(a, "cache_fingerprint") for a, b in zip(hit[0], statics)):
            return hit[1]
        return None

    def _disk_key(self, statics, treedef, sig) -> str | None:
        """The entry's key text, or None for static arguments without a stable fingerprint."""
        fps = [_fingerprint(s) for s in statics]
        if any(f is None for f in fps):
            return None
        return "\n".join([self.name, *fps, str(treedef), *sig[1], sig[2], _versions(), _source_digest(), _settings(), repr(_context()), repr(sorted(compiler_options(self.cpu_options).items()))])

    def _compile(self, folder: Path | None, args, statics, treedef, sig, pending=None):
        """The executable for ``args``: from the cache folder, or traced and compiled (and
        written there); without a folder, or for static arguments without a stable
        fingerprint, compiled and kept in memory only. ``pending``: what :meth:`out_shapes`
        kept for this call (its trace, or its entry's bytes)."""
        key = self._disk_key(statics, treedef, sig)
        lowered = pending[1] if pending is not None and pending[0] == "lowered" else None
        payload = pending[2] if pending is not None and pending[0] == "payload" and pending[1] == key else None
        if folder is None or key is None:
            return self._compile_trace(args, lowered)
        return self._load_or_compile(folder, key, args, lowered, payload)

    def _compile_trace(self, args, lowered=None):
        """Compile ``lowered`` (a kept trace of ``args``), else a new trace of ``args``."""
        compiled = (self.jit.lower(*args) if lowered is None else lowered).compile()
        self.stats.compiled += 1
        return compiled

    @functools.cached_property
    def _inner(self):
        """``jax.jit`` without compiler options, for calls inside another transformation (only
        a top-level program takes options)."""
        return jax.jit(self.fun, static_argnums=self.static_argnums)

    def _load_or_compile(self, folder: Path, key: str, args, lowered=None, payload=None):
        from jax.experimental import serialize_executable as se

        kd, path = _entry_path(folder, key)
        try:
            payload = _read(path, kd) if payload is None else payload
            if payload is not None:
                blob, in_tree, out_tree, _, device_ids = pickle.loads(payload)
                compiled = se.deserialize_and_load(blob, in_tree, out_tree, execution_devices=_devices_of(device_ids))
                self.stats.loaded += 1
                self._unchecked.add(id(compiled))  # its first run is checked (_first_run)
                return compiled
        except OSError as exc:  # e.g. a folder we may not read
            _warn_once(str(folder), f"dtl_jax: cannot use the program cache in {folder} ({exc}); continuing without it")
        except Exception as exc:  # noqa: BLE001 - any unreadable entry is rebuilt, never used
            self.stats.rebuilt += 1
            warnings.warn(f"dtl_jax: program cache entry {path} is unusable ({exc}); rebuilding it", CacheWarning, stacklevel=3)
        compiled = self._compile_trace(args, lowered)
        self._store(folder, path, kd, compiled)
        return compiled

    def _store(self, folder: Path, path: Path, kd: bytes, compiled) -> None:
        """Write ``compiled`` as the entry ``path`` (key digest ``kd``); an unwritable folder
        warns once."""
        from jax.experimental import serialize_executable as se

        try:
            blob, in_tree, out_tree = se.serialize(compiled)
            # The outputs' shapes and dtypes too: ``out_shapes`` reads them without loading.
            outs = [(tuple(x.shape), x.dtype.name) for x in jax.tree_util.tree_leaves(compiled.out_info)]
            # And the devices it was compiled for: loaded onto every device (the default), a
            # program for one device of several expects a shard on each.
            ids = [d.id for d in compiled._executable.xla_executable.local_devices()]
            _write(path, kd, pickle.dumps((blob, in_tree, out_tree, outs, ids), protocol=pickle.HIGHEST_PROTOCOL))
        except OSError as exc:
            self.stats.write_failed += 1
            _warn_once(str(folder), f"dtl_jax: cannot use the program cache in {folder} ({exc}); continuing without it")
