"""The program cache (``dtl_jax.cache``): compiled programs persist across processes, every entry
is checked before use (a corrupt, truncated or foreign one is rebuilt, never used), concurrent
writers lose nothing, and an unwritable folder costs one warning, never the answer."""

import errno
import json
import os
import subprocess
import sys
import textwrap
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import LAYOUTS, ROOT
from dtl_jax import cache, cli


def _f(k, x):
    return jnp.sin(x) * k, jnp.cumsum(x)


def _program():
    """A fresh entry point (no programs in memory), as in a new process."""
    return cache.Program(_f, static_argnums=(0,), name="tests.toy")


X = jnp.linspace(0.0, 1.0, 7)


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "_dir", None)
    monkeypatch.setattr(cache, "_warned", set())
    path = tmp_path / "cache"
    cache.enable_cache(path)
    return path


def _same(a, b):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_an_entry_is_loaded_instead_of_compiled(folder):
    ref = _f(3, X)
    p = _program()
    _same(p(3, X), ref)
    assert (p.stats.compiled, p.stats.loaded) == (1, 0)
    assert cache.cache_info(folder).entries == 1
    q = _program()
    _same(q(3, X), ref)
    assert (q.stats.compiled, q.stats.loaded) == (0, 1)
    # Another static value, another shape: new programs; the same again: from memory.
    q(4, X)
    q(3, X[:5])
    q(3, X)
    assert (q.stats.compiled, q.stats.loaded) == (2, 1)
    assert cache.cache_info(folder).entries == 3


def test_off_compiles_in_memory_only(folder):
    cache.disable_cache()
    p = _program()
    _same(p(3, X), _f(3, X))
    _same(p(3, X), _f(3, X))
    assert p.stats.compiled == 1 and cache.cache_info(folder).entries == 0


def test_under_other_transformations_a_program_is_part_of_theirs(folder):
    """Called with tracers (under jit, grad, vmap) a Program is inlined into the caller's
    program: on CPU its compiler options, which only a top-level jit takes, are left out."""
    p = _program()
    ref = np.cos(np.asarray(X)) * 3
    np.testing.assert_allclose(np.asarray(jax.jit(lambda x: p(3, x)[0])(X)), np.sin(np.asarray(X)) * 3, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(jax.grad(lambda x: p(3, x)[0].sum())(X)), ref, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(jax.vmap(lambda x: p(3, x)[0])(X[:, None]))[:, 0], np.sin(np.asarray(X)) * 3, rtol=1e-15)


def _corrupt_flip(path, other):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _corrupt_truncate(path, other):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _corrupt_header(path, other):
    path.write_bytes(path.read_bytes()[:10])


def _corrupt_empty(path, other):
    path.write_bytes(b"")


def _foreign(path, other):
    path.write_bytes(other.read_bytes())  # a valid entry of another program, under this name


@pytest.mark.parametrize("damage", [_corrupt_flip, _corrupt_truncate, _corrupt_header, _corrupt_empty, _foreign])
def test_a_damaged_entry_is_rebuilt_never_used(folder, damage):
    ref = _f(3, X)
    _program()(3, X)
    (entry,) = cache._entries(folder)
    _program()(5, X)  # another entry, for the foreign case
    other = next(e for e in cache._entries(folder) if e != entry)
    damage(entry, other)
    p = _program()
    with pytest.warns(cache.CacheWarning, match="unusable"):
        out = p(3, X)
    _same(out, ref)
    assert (p.stats.rebuilt, p.stats.compiled, p.stats.loaded) == (1, 1, 0)
    q = _program()  # the rebuilt entry is good again
    _same(q(3, X), ref)
    assert (q.stats.compiled, q.stats.loaded) == (0, 1)


def _unrunnable_loads(monkeypatch, message):
    """Executables loaded from the folder raise ``message`` when run, as jaxlib 0.10.2's CPU
    executables do whose serialized code lacks a function."""
    from jax.experimental import serialize_executable as se

    real = se.deserialize_and_load

    def load(*args, **kwargs):
        real(*args, **kwargs)  # a real load: only running fails

        def run(*a):
            raise jax.errors.JaxRuntimeError(message)

        return run

    monkeypatch.setattr(se, "deserialize_and_load", load)


def test_an_entry_that_loads_but_cannot_run_is_compiled_afresh_and_rewritten(folder, monkeypatch):
    ref = _f(3, X)
    _same(_program()(3, X), ref)  # writes the entry
    with monkeypatch.context() as m:
        _unrunnable_loads(m, "NOT_FOUND: Function broadcast_multiply_fusion.7 not found (type id: 1)")
        q = _program()
        with pytest.warns(cache.CacheWarning, match="loaded but could not run"):
            _same(q(3, X), ref)
        assert (q.stats.loaded, q.stats.unrunnable, q.stats.compiled) == (1, 1, 1)
        _same(q(3, X), ref)  # the fresh executable, from memory
        assert q.stats.compiled == 1
    # The entry was rewritten from the fresh executable: a later process loads and runs it,
    # unwarned.
    r = _program()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _same(r(3, X), ref)
    assert (r.stats.loaded, r.stats.compiled, r.stats.unrunnable) == (1, 0, 0)
    assert cache.cache_info(folder).entries == 1


def test_a_loaded_programs_own_runtime_error_is_raised(folder, monkeypatch):
    _program()(3, X)
    _unrunnable_loads(monkeypatch, "INTERNAL: something else failed")
    with pytest.raises(jax.errors.JaxRuntimeError, match="something else"):
        _program()(3, X)


def test_an_unwritable_folder_warns_once_and_answers(tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "_warned", set())
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    cache.enable_cache(blocker / "cache")  # cannot be created: its parent is a file
    try:
        p = _program()
        with pytest.warns(cache.CacheWarning, match="cannot use the program cache") as record:
            _same(p(3, X), _f(3, X))
        assert len(record) == 1, [str(w.message) for w in record]
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no second warning
            _same(_program()(4, X), _f(4, X))
    finally:
        cache.disable_cache()


def test_a_full_disk_warns_and_answers(folder, monkeypatch):
    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cache, "_write", full)
    p = _program()
    with pytest.warns(cache.CacheWarning, match="No space left"):
        _same(p(3, X), _f(3, X))
    assert p.stats.write_failed == 1 and cache.cache_info(folder).entries == 0


WRITER = textwrap.dedent("""
    import sys, json
    sys.path.insert(0, {tests!r})
    import jax.numpy as jnp
    from dtl_jax import cache
    import test_cache
    cache.enable_cache({folder!r})
    p = test_cache._program()
    out = p(3, test_cache.X)
    print(json.dumps(dict(compiled=p.stats.compiled, loaded=p.stats.loaded, rebuilt=p.stats.rebuilt, sum=float(out[1].sum()))))
""")


def test_concurrent_writers_lose_nothing(tmp_path):
    folder = tmp_path / "cache"
    code = WRITER.format(tests=str(ROOT / "tests"), folder=str(folder))
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for _ in range(4)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    results = [json.loads(o.strip().splitlines()[-1]) for o, _ in outs]
    assert all(r["rebuilt"] == 0 for r in results), results  # nobody read a partial entry
    assert cache.cache_info(folder).entries == 1
    assert not [f for f in folder.iterdir() if not f.name.endswith(cache.SUFFIX)]  # no temporary files left
    after = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout.strip().splitlines()[-1])
    assert (after["compiled"], after["loaded"]) == (0, 1)
    assert len({r["sum"] for r in results + [after]}) == 1


QUERY = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import dtl_jax
    from dtl_jax import cache, speed, tracking
    cache.enable_cache(sys.argv[1])
    lay = dtl_jax.load_layout(sys.argv[2])
    out = dict(gtl=dtl_jax.geometric_tracking_line(lay), dtl=dtl_jax.dynamic_tracking_line(lay, 0.7))
    progs = (speed.evaluate_line_jit, tracking._refine_jit)
    out.update(compiled=sum(p.stats.compiled for p in progs), loaded=sum(p.stats.loaded for p in progs))
    print(json.dumps(out))
""")


def test_a_second_process_loads_and_gives_the_same_numbers(tmp_path):
    """The real entry points (the IK walk, eps, the root refinement) across processes: the second
    traces and compiles nothing and its tracking lines equal the first's bit for bit."""
    env = dict(os.environ, JAX_PLATFORMS="cpu")

    def run():
        proc = subprocess.run([sys.executable, "-c", QUERY, str(tmp_path / "c"), str(LAYOUTS / "paper_2link.toml")], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr[-4000:]  # why, when it fails
        return json.loads(proc.stdout.strip().splitlines()[-1])

    first, second = run(), run()
    assert (first["compiled"], first["loaded"]) == (2, 0)
    assert (second["compiled"], second["loaded"]) == (0, 2)
    assert (first["gtl"], first["dtl"]) == (second["gtl"], second["dtl"])
    # And the numbers are the paper's: the GTL of eq. (38), sqrt(4 - 1.3^2) (tests/test_paper.py checks the rest).
    assert abs(second["gtl"][0][1] - np.sqrt(4 - 1.3**2)) < 5e-9


def test_cli_cache_command_shows_and_clears(folder, capsys, monkeypatch):
    _program()(3, X)
    _program()(4, X)
    assert cli.main(["--cache-dir", str(folder), "cache"]) == 0
    out = capsys.readouterr().out
    assert str(folder) in out and "2 entries" in out
    assert cli.main(["--cache-dir", str(folder), "cache", "--clear"]) == 0
    assert "removed 2 entries" in capsys.readouterr().out
    assert cache.cache_info(folder).entries == 0
    monkeypatch.setenv(cache.ENV_DIR, "off")
    assert cli.main(["cache"]) == 0
    assert "off" in capsys.readouterr().out


def test_cli_no_cache_and_env_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(cache, "_dir", None)
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "env"))
    assert cache.default_cache_dir() == tmp_path / "env"
    cli.main(["--no-cache", "cache"])
    assert cache.cache_dir() is None
    cli.main(["cache"])
    assert cache.cache_dir() == tmp_path / "env"
    cache.disable_cache()


def test_default_folder_follows_the_platform(monkeypatch, tmp_path):
    monkeypatch.delenv(cache.ENV_DIR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    if sys.platform.startswith("linux"):
        assert cache.default_cache_dir() == tmp_path / "dtl_jax"
    monkeypatch.setenv(cache.ENV_DIR, "OFF")
    assert cache.default_cache_dir() is None


def test_cpu_compiler_options_are_per_program_and_yield_to_xla_flags(monkeypatch):
    """On CPU every program gets no fusion emitters, plus its own options (here LLVM -O0); a
    flag named in XLA_FLAGS is the user's and is left out (no global setting is ever changed),
    and so is an option this jaxlib's compiler does not know: jaxlib 0.11 dropped the fusion
    emitters' option (seen: 0.11.2 fails every compile given it, "No such compile option";
    0.10.2 takes it)."""
    from conftest import JAXLIB

    o0 = {"xla_backend_optimization_level": 0}
    assert jax.default_backend() == "cpu"
    monkeypatch.setenv("XLA_FLAGS", "")
    has_emitters = JAXLIB < (0, 11)
    assert cache._takes_option("xla_cpu_use_fusion_emitters", False) == has_emitters
    emitters = {"xla_cpu_use_fusion_emitters": False} if has_emitters else {}
    assert cache.compiler_options() == emitters
    assert cache.compiler_options(o0) == emitters | {"xla_backend_optimization_level": 0}
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true --xla_backend_optimization_level=2")
    assert cache.compiler_options(o0) == {}
    # The options reach the compiled program: its result is the plain function's; an unknown
    # option is left out, so the program still compiles.
    monkeypatch.setenv("XLA_FLAGS", "")
    unknown = {"xla_dtl_jax_no_such_option": True}
    assert cache.compiler_options(unknown) == emitters
    for opts in (o0, unknown):
        p = cache.Program(_f, static_argnums=(0,), name="tests.toy", cpu_options=opts)
        _same(p(3, X), _f(3, X))


@pytest.mark.parametrize("on", [False, True])
def test_threads_calling_at_once_compile_once(on, tmp_path, monkeypatch):
    """The CPU sweep calls one entry point from several threads at once: a new signature is
    traced and compiled once (the others wait for it), the threads then run at once (with the
    cache off, each run waits inside the program until all six are running: one after another
    they would time out; a program with a Python callback cannot be written to the cache), and
    every thread gets its own answer."""
    import threading

    monkeypatch.setattr(cache, "_dir", None)
    if on:
        cache.enable_cache(tmp_path / "cache")
    traces = []
    running = threading.Barrier(6)

    def meet(v):
        running.wait(timeout=60)
        return v

    def g(k, x):
        traces.append(1)  # once per trace
        if not on:
            x = jax.pure_callback(meet, jax.ShapeDtypeStruct(x.shape, x.dtype), x)
        return jnp.sin(x) * k

    prog = cache.Program(g, static_argnums=(0,), name="tests.threads")
    xs = [X + i for i in range(6)]
    out = [None] * 6
    go = threading.Barrier(6)

    def call(i):
        go.wait()
        out[i] = np.asarray(prog(2.0, xs[i]))

    threads = [threading.Thread(target=call, args=(i,)) for i in range(6)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    assert len(traces) == 1
    for i in range(6):
        np.testing.assert_allclose(out[i], np.sin(np.asarray(xs[i])) * 2.0, rtol=1e-15)
    if on:
        assert prog.stats.compiled == 1


def test_memory_keeps_the_newest_entries(monkeypatch):
    """A Program keeps at most MEMORY_ENTRIES executables: the oldest go, and a dropped
    signature compiles again when called again."""
    monkeypatch.setattr(cache, "_dir", None)
    monkeypatch.setattr(cache, "MEMORY_ENTRIES", 3)
    p = _program()
    for k in range(5):
        _same(p(k, X), _f(k, X))
    assert len(p._memory) == 3 and p.stats.compiled == 5
    p(4, X)
    assert p.stats.compiled == 5  # still held
    p(0, X)
    assert p.stats.compiled == 6  # dropped, compiled again


def test_a_thread_local_setting_is_part_of_the_key(monkeypatch):
    """The same float32 argument under ``jax.enable_x64(False)`` and without it (x64 in this suite)
    is two programs: the default-dtype constant inside promotes to float64 in one only."""
    monkeypatch.setattr(cache, "_dir", None)
    p = cache.Program(lambda x: x + jnp.zeros(3), name="tests.context")
    x = np.ones(3, np.float32)
    assert p(x).dtype == jnp.float64
    with jax.enable_x64(False):
        assert p(x).dtype == jnp.float32
    assert p(x).dtype == jnp.float64 and p.stats.compiled == 2


TRACES = []


def _counted_program():
    """A Program of a new function object each time (JAX keeps traces per function: a new one is
    traced anew, as in a new process), with the same name (the same cache entry)."""

    def counted(k, x):
        TRACES.append(k)  # once per trace
        return _f(k, x)

    return cache.Program(counted, static_argnums=(0,), name="tests.counted")


@pytest.mark.parametrize("on", [True, False], ids=["cache-on", "cache-off"])
def test_out_shapes_without_running_and_prepare_without_running(on, folder):
    """``out_shapes`` gives the outputs' shapes and dtypes before any call: by a trace that the
    call's compilation then reuses (one trace in all), from the executable in memory, and in a
    new process from the entry's record without loading it. ``prepare`` compiles or loads so
    that the call does neither."""
    if not on:
        cache.disable_cache()
    want = [(x.shape, x.dtype) for x in jax.tree_util.tree_leaves(_f(3, X))]
    got = lambda s: [(x.shape, x.dtype) for x in jax.tree_util.tree_leaves(s)]  # noqa: E731
    TRACES.clear()
    p = _counted_program()
    assert got(p.out_shapes(3, X)) == want and TRACES == [3]
    _same(p(3, X), _f(3, X))
    assert TRACES == [3] and p.stats.compiled == 1  # the trace was reused
    assert got(p.out_shapes(3, X)) == want  # from memory
    q = _counted_program()  # a new process
    assert got(q.out_shapes(3, X)) == want
    # With the cache on, from the entry (no trace, nothing loaded); off, by a trace.
    assert (q.stats.loaded, q.stats.compiled) == (0, 0) and TRACES == ([3] if on else [3, 3])
    q.prepare(3, X)
    assert (q.stats.loaded, q.stats.compiled) == ((1, 0) if on else (0, 1))
    _same(q(3, X), _f(3, X))
    assert (q.stats.loaded, q.stats.compiled) == ((1, 0) if on else (0, 1))  # prepared: nothing more
    assert TRACES == ([3] if on else [3, 3])  # off, prepare compiled out_shapes' trace


def test_in_background_runs_with_the_callers_settings_and_raises_its_error():
    seen = []
    with jax.numpy_rank_promotion("raise"):
        with cache.in_background(lambda: seen.append(jax.numpy_rank_promotion.value)):
            pass
    assert seen == ["raise"]

    def fail():
        raise ValueError("from the second thread")

    with pytest.raises(ValueError, match="from the second thread"):
        with cache.in_background(fail):
            pass


def test_out_shapes_keeps_little_for_calls_that_never_come(folder):
    """What ``out_shapes`` keeps for a call (its trace) goes with the call, and for calls never
    made at most ``PENDING_ENTRIES`` stay (the oldest go): no robot or model held for good."""
    p = _counted_program()
    for m in range(cache.PENDING_ENTRIES + 3):
        p.out_shapes(3, X[: m + 1])
    assert len(p._pending) == cache.PENDING_ENTRIES
    p(3, X[:7])  # the newest: its kept trace is used and dropped
    assert len(p._pending) == cache.PENDING_ENTRIES - 1 and p.stats.compiled == 1
    p.out_shapes(3, X[:7])  # in memory now: nothing kept
    assert len(p._pending) == cache.PENDING_ENTRIES - 1


DEVICE_SUBSETS = textwrap.dedent("""
    import os, sys, json
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    import jax, jax.numpy as jnp, numpy as np
    from dtl_jax import cache
    cache.enable_cache(sys.argv[1])
    f = lambda k, x: (jnp.sin(x) * k, jnp.cumsum(x))
    def on(devs):
        if devs is None:  # uncommitted: on the default device
            return jnp.linspace(0.0, 1.0, 8)
        sh = jax.sharding.NamedSharding(jax.sharding.Mesh(np.array(devs), ("lines",)), jax.sharding.PartitionSpec("lines"))
        return jax.device_put(jnp.linspace(0.0, 1.0, 8), sh)
    d = jax.devices()
    out = {}
    for name, devs in (("first", d[:2]), ("last", d[2:]), ("first_again", d[:2]), ("default", None), ("default_again", None)):
        prog = cache.Program(f, static_argnums=(0,), name="tests.subset")  # nothing in memory, as a new process
        y = prog(3, on(devs))
        out[name] = dict(compiled=prog.stats.compiled, loaded=prog.stats.loaded, devices=sorted(x.id for x in y[0].sharding.device_set),
                         value=np.asarray(y[0]).tolist())
    print(json.dumps(out))
""")


def test_programs_for_other_devices_are_other_entries(tmp_path):
    """With 4 devices: a program compiled for devices 0-1 is not loaded for devices 2-3 (a mesh of
    the same shape): its entry names the devices, so the second compiles its own and runs there,
    and the first subset's entry is still found. A program for the default device alone loads
    onto that device (loaded onto all four, it expected four shards and failed)."""
    run = subprocess.run([sys.executable, "-c", DEVICE_SUBSETS, str(tmp_path / "c")], capture_output=True, text=True, timeout=300,
                         env={k: v for k, v in os.environ.items() if k != "XLA_FLAGS"})
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert (out["first"]["compiled"], out["first"]["loaded"], out["first"]["devices"]) == (1, 0, [0, 1])
    assert (out["last"]["compiled"], out["last"]["loaded"], out["last"]["devices"]) == (1, 0, [2, 3])
    assert (out["first_again"]["compiled"], out["first_again"]["loaded"], out["first_again"]["devices"]) == (0, 1, [0, 1])
    assert (out["default"]["compiled"], out["default"]["loaded"], out["default"]["devices"]) == (1, 0, [0])
    assert (out["default_again"]["compiled"], out["default_again"]["loaded"], out["default_again"]["devices"]) == (0, 1, [0])
    expected = (3 * np.sin(np.linspace(0.0, 1.0, 8))).tolist()
    for name in out:
        np.testing.assert_allclose(out[name]["value"], expected, rtol=1e-6)
