"""Contour maps and tracking regions equal their one-line counterparts."""

import dataclasses
import os

import jax
import numpy as np
import pytest

import dtl_jax
from conftest import LAYOUTS
from twolink_reference import TwoLink

REF = TwoLink()


#: Beside test_paper's reproduction (9 offsets x 2048 points): the same compiled map and regions.
PAPER = pytest.mark.xdist_group("paper")


@PAPER
def test_contour_map_rows_equal_profiles(paper_layout):
    offsets = np.array([0.7, 0.85, 1.0, 1.15, 1.3, 1.6, 1.9, 2.2, 2.5])
    lam = np.linspace(-2.0, 2.0, 2048)
    cm = dtl_jax.contour_map(paper_layout, offsets, lam)
    assert cm.vbar.shape == (9, 2048)
    for i, d in enumerate(offsets):
        prof = dtl_jax.speed_profile(paper_layout.with_conveyor(offset=d), lam)
        np.testing.assert_array_equal(cm.in_gtl[i], prof.in_gtl)
        np.testing.assert_array_equal(cm.outside[i], prof.outside)
        # The map's walks start from its batch's homotopies (ik.walk_starts), the profile's from its
        # own: q agree to Newton's stop (64 eps (1 + reach)), vbar to 1e-12 but where vbar -> 0 at a
        # GTL end (seen: 1.03e-12 at vbar = 0.0056 m/s).
        np.testing.assert_allclose(cm.vbar[i], prof.vbar, rtol=1e-9, atol=0)
    assert not np.any(cm.in_gtl[-1])  # d = 2.5 misses the workspace
    # Spot-check against the closed form.
    b = np.array([1.0, 0.0])
    for i, j in [(0, 700), (4, 1024), (6, 1100)]:
        ref = REF.eps(np.array([lam[j], offsets[i]]), b)[0]
        assert cm.vbar[i, j] == pytest.approx(1 / ref, rel=1e-9)


@PAPER
def test_tracking_region_equals_per_line_dtl(paper_layout):
    offsets = np.linspace(0.7, 1.9, 9)
    reg = dtl_jax.tracking_region(paper_layout, offsets, 0.7)
    for d, ivs, length in zip(offsets, reg.intervals, reg.length):
        one = dtl_jax.dynamic_tracking_line(paper_layout.with_conveyor(offset=d), 0.7)
        np.testing.assert_allclose(ivs, one, atol=1e-12)
        assert length == pytest.approx(sum(b - a for a, b in one), abs=1e-12)
    assert reg.area == pytest.approx(np.trapezoid(reg.length, offsets))
    gtl = dtl_jax.tracking_region(paper_layout, offsets, 0.0)  # speed 0: the GTLs
    np.testing.assert_allclose(gtl.length, 2 * np.sqrt(4 - offsets**2), atol=1e-8)


def test_bad_axes(paper_layout):
    with pytest.raises(ValueError, match="ascending"):
        dtl_jax.contour_map(paper_layout, [1.0], [0.0, -1.0])
    with pytest.raises(ValueError, match="offsets"):
        dtl_jax.contour_map(paper_layout, [], [0.0, 1.0])


@pytest.mark.parametrize("offsets", [np.linspace(1.9, 0.7, 5), [0.7, 1.0, 1.0, 1.3]], ids=["descending", "repeated"])
def test_tracking_region_needs_ascending_offsets(paper_layout, monkeypatch, offsets):
    """Its area integrates DTL length over the offsets: descending ones gave -2.86 m^2."""

    def no_computation(*a, **k):
        raise AssertionError("computed before the offsets were checked")

    import importlib

    monkeypatch.setattr(importlib.import_module("dtl_jax.sweep"), "_region_jit", no_computation)  # dtl_jax.sweep is the function
    with pytest.raises(ValueError, match="^offsets must be strictly ascending$"):
        dtl_jax.tracking_region(paper_layout, offsets, 0.5)


S = np.sqrt(0.5)


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
def test_sweep_over_every_axis_equals_profiles(paper_layout, tmp_path):
    lam = np.linspace(-2.0, 2.0, 301)
    # 2 x 2 x 2 = 8 lines in chunks of 3: the last chunk is padded.
    s = dtl_jax.sweep(paper_layout, offsets=[0.9, 1.4], lam=lam, directions=[[1, 0, 0], [S, S, 0]], origins=[[0, 0, 0], [0.1, -0.2, 0]], chunk_points=3 * 301)
    assert s.shape == (2, 2, 2, 301) and s.eps.dtype == np.float64
    np.testing.assert_allclose(s.normals[1], [-S, S, 0], atol=1e-15)  # the layout's y made perpendicular
    for o, k, d in np.ndindex(2, 2, 2):
        lay = paper_layout.with_conveyor(offset=float(s.offsets[d]), origin=tuple(map(float, s.origins[o])), direction=tuple(map(float, s.directions[k])), normal=tuple(map(float, s.normals[k])))
        p = dtl_jax.speed_profile(lay, lam)
        assert p.in_gtl.any()
        np.testing.assert_array_equal(s.in_gtl[o, k, d], p.in_gtl)
        np.testing.assert_array_equal(s.binding[o, k, d], p.binding)
        np.testing.assert_array_equal(s.outside[o, k, d], p.outside)
        # Two walks to the same solutions: the sweep's over these points, the profile's with
        # points between them (speed._fill_grid), so Newton's last iterates differ below its
        # (quadratic) convergence, amplified near the workspace's edge by J's conditioning
        # (eps ~ 500 beside ~2 inside; 1.9e-12 seen at eps = 17.6): 1e-11 inside, the map's
        # 1e-9 near the edge.
        inner = p.eps < 50
        np.testing.assert_allclose(s.eps[o, k, d][inner], p.eps[inner], rtol=1e-11)
        np.testing.assert_allclose(s.eps[o, k, d], p.eps, rtol=1e-9)
        np.testing.assert_allclose(s.vbar[o, k, d], p.vbar, rtol=1e-9)
        np.testing.assert_allclose(s.vmin[o, k, d], p.vmin, rtol=1e-9)
    # Closed form on a rotated line: foot (0.1, -0.2) + 0.9 n, direction (S, S).
    foot = np.array([0.1, -0.2]) + 0.9 * np.array([-S, S])
    j = 150
    ref = REF.eps(foot + lam[j] * np.array([S, S]), np.array([S, S]))[0]
    assert s.eps[1, 1, 0, j] == pytest.approx(ref, rel=1e-9)

    s.save(tmp_path / "s.npz")
    back = dtl_jax.load_sweep(tmp_path / "s.npz")
    for f in ("origins", "directions", "normals", "offsets", "lam", "eps", "vmin", "binding", "in_gtl", "outside"):
        np.testing.assert_array_equal(getattr(back, f), getattr(s, f))
    assert set(np.unique(s.outside)) == {0, 1}  # in the GTL or beyond reach here (joint ranges: the contour map's test)
    # A sweep saved before ``outside`` was recorded still loads: -1 (not recorded) outside the GTL.
    with np.load(tmp_path / "s.npz") as z:
        np.savez(tmp_path / "old.npz", **{k: z[k] for k in z.files if k != "outside"})
    old = dtl_jax.load_sweep(tmp_path / "old.npz")
    np.testing.assert_array_equal(old.outside, np.where(s.in_gtl, 0, -1))
    assert back.meta["layout"] == "paper-2link" and "[conveyor]" in back.meta["layout_toml"]
    with np.load(tmp_path / "s.npz") as z:
        assert '"eps": "s/m"' in str(z["meta"])
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    with pytest.raises(ValueError, match="not a dtl_jax sweep"):
        dtl_jax.load_sweep(tmp_path / "other.npz")


def test_sweep_rejects_bad_axes(paper_layout):
    with pytest.raises(ValueError, match=r"directions\[1\] must be a unit vector"):
        dtl_jax.sweep(paper_layout, directions=[[1, 0, 0], [1, 1, 0]])
    with pytest.raises(ValueError, match="parallel to the layout's conveyor.normal"):
        dtl_jax.sweep(paper_layout, directions=[[0, 1, 0]])
    with pytest.raises(ValueError, match="origins"):
        dtl_jax.sweep(paper_layout, origins=[[0, 0]])


#: float32 against float64 away from the GTL ends (2 grid points and more): vbar's rounding is
#: float32's (1.2e-7) amplified through the IK map's derivatives (f_lamlam holds J^-1 twice, so
#: up to ~cond(J)^2, a few 1e3 near the reach limits); worst seen: 5e-5 on the planar arm (a
#: line 0.2 m inside its reach circle), 1.04e-4 on the SCARA. The membership and the binding
#: constraint (but at its switches) do not change.
F32_RTOL = 3e-4


@pytest.mark.xdist_group("sweep-301")  # the float64 side runs the group's 3 x 301 program
def test_sharded_float32_sweep_equals_one_device_and_the_float64_sweep(paper_layout, tmp_path):
    """4 forced CPU devices in a fresh process (the flag must precede JAX's start), no x64: the
    sweep is float32, equal bit for bit on 4 devices and on one, and agrees with this process's
    float64 sweep of the same lines to float32 precision away from the GTL ends (the slow test
    below does the same for the shipped SCARA over random lines)."""
    out = _float32_run(paper_layout, tmp_path)
    assert out["devices"] == ["cpu:0", "cpu:1", "cpu:2", "cpu:3"]
    assert out["dtype"] == "float32"
    assert out["same"]  # sharded over 4 devices == on one device, every array, bit for bit

    _agree_to_float32(dtl_jax.load_sweep(tmp_path / "f32.npz"), paper_layout)


@pytest.mark.slow  # CI time; the test above runs the same code (float32 sweep against float64) on the planar arm
def test_scara_float32_sweep_agrees_with_float64_on_random_lines(paper_layout, tmp_path):
    _float32_run(paper_layout, tmp_path, LAYOUTS / "scara_conveyor.toml", tmp_path / "scara32.npz")
    _agree_to_float32(dtl_jax.load_sweep(tmp_path / "scara32.npz"), dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml"))


def _float32_run(paper_layout, tmp_path, *extra):
    """tests/sharded_sweep.py in a fresh process; returns its JSON."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    run = subprocess.run([sys.executable, str(here / "sharded_sweep.py"), str(paper_layout.source), str(tmp_path / "f32.npz"), *map(str, extra)],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def _agree_to_float32(f32, layout):
    """f32 (a float32 sweep) against this process's float64 sweep of the same lines."""
    f64 = dtl_jax.sweep(layout, offsets=f32.offsets.astype(float), lam=f32.lam.astype(float), directions=f32.directions.astype(float), chunk_points=3 * 301)
    assert f32.eps.dtype == np.float32 and f64.eps.dtype == np.float64
    ends = np.diff(f64.in_gtl.astype(np.int8), axis=-1) != 0  # between points j and j+1
    near = np.zeros_like(f64.in_gtl)
    for k in (0, 1):  # within 2 points of an end
        near[..., : near.shape[-1] - 1 - k] |= ends[..., k:]
        near[..., 1 + k :] |= ends[..., : ends.shape[-1] - k]
    away = ~near
    assert f64.in_gtl[away].sum() > 300 and (~f64.in_gtl[away]).sum() > 100  # not vacuous
    np.testing.assert_array_equal(f32.in_gtl[away], f64.in_gtl[away])
    inside = away & f64.in_gtl
    # The binding constraint, except next to a switch (a tie there goes either way in float32).
    switch = np.diff(f64.binding, axis=-1) != 0
    steady = inside.copy()
    steady[..., :-1] &= ~switch
    steady[..., 1:] &= ~switch
    np.testing.assert_array_equal(f32.binding[steady], f64.binding[steady])
    np.testing.assert_allclose(f32.vbar[inside], f64.vbar[inside], rtol=F32_RTOL)
    np.testing.assert_allclose(f32.vmin[inside], f64.vmin[inside], rtol=F32_RTOL)


#: A configuration this close to a joint range's end [rad] is on it (the walks' q agree to
#: ~1e-12 rad; a grid point placed on an end by construction is within ~1e-15 of it).
EDGE_RAD = 1e-9


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
def test_a_far_seed_and_the_strided_walk_give_the_same_arrays(paper_layout):
    """A seed whose tool point, (1.78, 0.86), projects out of reach on the lines at d > 0.91 finds
    the layout seed's branch (the walk starts at another point, solved from the seed); and the
    two-level walk (stride 7; the accelerators' default is about sqrt(N)) gives the one-level
    walk's configurations. The lines through the base cross the singular point; d = 2.1 misses
    the workspace, and d = -1.9 has no point with q2 in its range [0, 4 pi / 5]."""
    import jax
    import jax.numpy as jnp

    from dtl_jax import ik, speed

    far = dataclasses.replace(paper_layout, seed=(0.3, 0.3))
    offsets, lam = [-1.9, -1.0, -0.3, 0.0, 0.5, 1.0, 1.5, 1.95, 2.1], np.linspace(-2.0, 2.0, 301)
    kw = dict(offsets=offsets, lam=lam, chunk_points=3 * 301)
    ref = dtl_jax.sweep(paper_layout, **kw)
    one = dtl_jax.sweep(far, **kw)
    rob, line = far.robot, speed.line_of(far, jnp.float64)
    feet = jnp.asarray([[0.0, d, 0.0] for d in offsets])
    walks = {s: jax.jit(jax.vmap(lambda f, s=s: ik.ik_along_line(rob, line._replace(foot=f), jnp.asarray(lam), jnp.asarray(far.seed), s)))(feet) for s in (1, 7)}
    # A point on a joint range's end (lam = 0 at d = -1: q1 = 7 pi / 6, the upper end) is in or
    # out by rounding, which differs between walks from different starts: compared elsewhere.
    lo, hi = jax.vmap(jax.vmap(lambda q: ik.range_end_distances(rob, q)))(walks[1].q)
    firm = ~(np.asarray(jnp.minimum(lo, hi).min(-1)) < EDGE_RAD)
    assert (~firm).sum() <= 2
    np.testing.assert_array_equal(ref.in_gtl[0, 0].any(axis=1), [False] + [True] * 7 + [False])
    np.testing.assert_array_equal(one.in_gtl[0, 0][firm], ref.in_gtl[0, 0][firm])
    both = one.in_gtl[0, 0] & ref.in_gtl[0, 0]
    np.testing.assert_array_equal(one.binding[0, 0][both], ref.binding[0, 0][both])
    # Both stop Newton at 64 eps (1 + reach) of residual: q, and so eps, agree to ~1e-12.
    np.testing.assert_allclose(one.eps[0, 0][both], ref.eps[0, 0][both], rtol=1e-9)
    np.testing.assert_array_equal(walks[1].valid, one.in_gtl[0, 0])
    np.testing.assert_array_equal(walks[7].valid, walks[1].valid)
    np.testing.assert_array_equal(walks[7].converged, walks[1].converged)
    ok = np.asarray(walks[1].valid)  # (at the base, q1 is free: only the GTL's q are determined)
    np.testing.assert_allclose(np.asarray(walks[7].q)[ok], np.asarray(walks[1].q)[ok], atol=1e-10)


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
@pytest.mark.parametrize("workers", [1, 3])
def test_interrupted_sweep_resumes_to_the_same_arrays(paper_layout, tmp_path, monkeypatch, workers):
    """Ctrl-C (KeyboardInterrupt) during a sweep keeps the finished chunks in the checkpoint;
    resuming computes only the rest and gives the uninterrupted sweep's arrays exactly: with
    chunks run one after another (accelerators) and in threads at once (CPU), whose arrays are
    the same."""
    import importlib

    sweep_mod = importlib.import_module("dtl_jax.sweep")  # the module (dtl_jax.sweep is the function)
    kw = dict(offsets=np.linspace(0.8, 1.6, 8), lam=np.linspace(-2.0, 2.0, 301), chunk_points=3 * 301, progress=False)
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: 1)
    full = dtl_jax.sweep(paper_layout, **kw)  # 3 chunks of 3 lines, one after another
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: min(workers, n))
    for name in ("eps", "vmin", "binding", "in_gtl", "outside"):
        np.testing.assert_array_equal(getattr(dtl_jax.sweep(paper_layout, **kw), name), getattr(full, name))
    real, calls, feet = sweep_mod._sweep_jit, [], []

    def recorded(*a):
        feet.append(np.asarray(a[3])[0])  # each chunk's first line
        return real(*a)

    monkeypatch.setattr(sweep_mod, "_sweep_jit", recorded)
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: 1)  # chunks in order
    dtl_jax.sweep(paper_layout, **kw)
    assert len(feet) == 3
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: min(workers, n))

    def interrupted(*a):  # Ctrl-C during the last chunk (threads may start chunks in any order)
        calls.append(1)
        if np.array_equal(np.asarray(a[3])[0], feet[2]):
            raise KeyboardInterrupt
        return real(*a)

    ck = tmp_path / "s.partial.npz"
    monkeypatch.setattr(sweep_mod, "_sweep_jit", interrupted)
    with pytest.raises(KeyboardInterrupt):
        dtl_jax.sweep(paper_layout, checkpoint=ck, **kw)
    with np.load(ck) as z:
        assert int(z["done"]) == 2  # chunks 0 and 1 (dispatched before the interrupt) kept

    def counted(*a):
        calls.append(1)
        return real(*a)

    calls.clear()
    monkeypatch.setattr(sweep_mod, "_sweep_jit", counted)
    back = dtl_jax.sweep(paper_layout, checkpoint=ck, resume=True, **kw)
    assert len(calls) == 1  # only the last chunk
    for name in ("eps", "vmin", "binding", "in_gtl", "outside"):
        np.testing.assert_array_equal(getattr(back, name), getattr(full, name))
    # A checkpoint written before ``outside`` was recorded (in_gtl instead) resumes too: its
    # lines get -1 (not recorded) outside the GTL, the rest their codes.
    with np.load(ck) as z:
        np.savez(ck, **{k: z[k] for k in z.files if k != "outside"}, in_gtl=z["outside"] == 0)
    calls.clear()
    legacy = dtl_jax.sweep(paper_layout, checkpoint=ck, resume=True, **kw)
    assert len(calls) == 1
    kept = np.arange(8) < 6  # the checkpoint's two chunks of 3 lines
    np.testing.assert_array_equal(legacy.eps, full.eps)
    np.testing.assert_array_equal(legacy.outside[0, 0][kept], np.where(full.in_gtl[0, 0][kept], 0, -1))
    np.testing.assert_array_equal(legacy.outside[0, 0][~kept], full.outside[0, 0][~kept])
    with pytest.raises(ValueError, match="checkpoint of another sweep"):
        dtl_jax.sweep(paper_layout, checkpoint=ck, resume=True, **dict(kw, offsets=np.linspace(0.8, 1.6, 9)))


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
@pytest.mark.parametrize("workers", [1, 3])
def test_stop_flag_stops_the_sweep_as_ctrl_c_does(paper_layout, tmp_path, monkeypatch, workers):
    """A ``stop`` event set while a sweep runs stops it before its next chunk, as Ctrl-C does:
    the chunks finished are in the checkpoint, KeyboardInterrupt is raised, and resuming gives
    the uninterrupted sweep's arrays. Set only once the last chunk is collected, it changes
    nothing: the sweep is complete."""
    import importlib
    import threading

    sweep_mod = importlib.import_module("dtl_jax.sweep")
    kw = dict(offsets=np.linspace(0.8, 1.6, 8), lam=np.linspace(-2.0, 2.0, 301), chunk_points=3 * 301, progress=False)
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: min(workers, n))
    full = dtl_jax.sweep(paper_layout, **kw)  # 3 chunks of 3 lines
    real, calls, stop = sweep_mod._sweep_jit, [], threading.Event()

    def first_then_stop(*a):  # a stop requested while the first chunk runs
        calls.append(1)
        if len(calls) == 1:
            stop.set()
        return real(*a)

    ck = tmp_path / "s.partial.npz"
    monkeypatch.setattr(sweep_mod, "_sweep_jit", first_then_stop)
    with pytest.raises(KeyboardInterrupt, match="stop requested"):
        dtl_jax.sweep(paper_layout, checkpoint=ck, stop=stop, **kw)
    with np.load(ck) as z:
        # One after another: chunk 0 was dispatched when the stop came, and is kept. In threads,
        # up to all 3 were submitted; those finished in order are kept, at most 3 and not
        # necessarily any (the stop is seen before chunk 0 is waited for).
        kept = int(z["done"])
        assert kept == 1 if workers == 1 else 0 <= kept <= 3
    monkeypatch.setattr(sweep_mod, "_sweep_jit", real)
    back = dtl_jax.sweep(paper_layout, checkpoint=ck, resume=True, **kw)
    np.testing.assert_array_equal(back.eps, full.eps)
    np.testing.assert_array_equal(back.outside, full.outside)
    calls.clear()

    def last_then_stop(*a):
        calls.append(1)
        if len(calls) == 3:
            stop.set()
        return real(*a)

    if workers == 1:  # one after another: the stop comes during the last chunk, seen after it
        stop.clear()
        monkeypatch.setattr(sweep_mod, "_sweep_jit", last_then_stop)
        np.testing.assert_array_equal(dtl_jax.sweep(paper_layout, stop=stop, **kw).eps, full.eps)


def test_checkpoint_key_follows_the_robot_file_and_the_limits(tmp_path):
    """A checkpoint is of the same sweep only where the values would be the same: the key changes
    when the robot file the layout names is edited (here its link masses, the layout file
    unchanged), when a limit changes and when the walk's stride or platform does, not only when
    the layout file or the axes do."""
    import importlib
    import shutil

    sweep_mod = importlib.import_module("dtl_jax.sweep")
    (tmp_path / "robots").mkdir()
    shutil.copy(LAYOUTS / "paper_2link.toml", tmp_path / "cell.toml")
    xml = tmp_path / "robots" / "planar_2r.xml"
    shutil.copy(LAYOUTS / "robots" / "planar_2r.xml", xml)
    axes = (np.zeros((1, 3)), np.array([[1.0, 0, 0]]), np.linspace(0.8, 1.6, 8), np.linspace(-2, 2, 301))

    def key(lay):
        return sweep_mod._checkpoint_key(lay, np.float64, *axes, 3)

    lay = dtl_jax.load_layout(tmp_path / "cell.toml")
    k0 = key(lay)
    assert key(dtl_jax.load_layout(tmp_path / "cell.toml")) == k0  # the same sweep: resumable
    assert key(dataclasses.replace(lay, torque=tuple(2 * t for t in lay.torque))) != k0
    walk = (1, "while", "cpu")
    assert sweep_mod._checkpoint_key(lay, np.float64, *axes, 3, walk) != sweep_mod._checkpoint_key(lay, np.float64, *axes, 3, (17, "while", "gpu"))
    text = xml.read_text()
    assert 'mass="1"' in text
    xml.write_text(text.replace('mass="1"', 'mass="3"'))
    os.utime(xml, ns=(os.stat(xml).st_mtime_ns + 10**9,) * 2)  # a new mtime even on a coarse clock
    edited = dtl_jax.load_layout(tmp_path / "cell.toml")
    assert float(edited.robot.mj_model.body_mass.sum()) == pytest.approx(6.0)
    assert key(edited) != k0


@pytest.mark.parametrize("content", ["truncated", "random", "pickled"])
def test_unreadable_checkpoint_is_refused_naming_the_file(tmp_path, content):
    """A damaged checkpoint (a truncated NPZ, bytes that are no NPZ, an NPZ of pickled objects)
    gives a ValueError that names the file and what to do, never a traceback of zipfile's or
    numpy's own."""
    import importlib
    import io

    sweep_mod = importlib.import_module("dtl_jax.sweep")
    ck = tmp_path / "s.partial.npz"
    buf = io.BytesIO()
    np.savez(buf, key=np.array("k"), done=np.array(1), eps=np.zeros(3), vmin=np.zeros(3), binding=np.zeros(3, np.int8), outside=np.zeros(3, np.int8))
    data = {"truncated": buf.getvalue()[: len(buf.getvalue()) // 2], "random": np.random.default_rng(0).bytes(500)}
    if content == "pickled":
        np.savez(ck, key=np.array([{"k": 1}], dtype=object), done=np.array(1))
    else:
        ck.write_bytes(data[content])
    arrays = [np.zeros(3), np.zeros(3), np.zeros(3, np.int8), np.zeros(3, np.int8)]
    with pytest.raises(ValueError, match=r"s\.partial\.npz: not a readable sweep checkpoint .*remove it or drop resume"):
        sweep_mod._load_checkpoint(ck, "k", arrays, 1)


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
def test_cli_sweep_writes_npz_and_refuses_a_stale_checkpoint(paper_layout, tmp_path, capsys):
    from dtl_jax import cli

    out = tmp_path / "s.npz"
    args = ["sweep", str(paper_layout.source), "--offsets", "0.8:1.6:8", "--lam=-2:2:301", "--chunk-points", str(3 * 301), "--out", str(out)]
    assert cli.main(args) == 0
    s = dtl_jax.load_sweep(out)
    assert s.shape == (1, 1, 8, 301) and not (tmp_path / "s.npz.partial.npz").exists()
    ref = dtl_jax.sweep(paper_layout, offsets=np.linspace(0.8, 1.6, 8), lam=np.linspace(-2, 2, 301), chunk_points=3 * 301, progress=False)
    np.testing.assert_array_equal(s.eps, ref.eps)
    (tmp_path / "s.npz.partial.npz").write_bytes(b"")
    assert cli.main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli.main(args + ["--resume"]) == 2  # an unreadable checkpoint: a clear error, not a traceback
    assert "not a readable sweep checkpoint" in capsys.readouterr().err
    assert cli.main(["sweep", str(paper_layout.source), "--directions", "1,0", "--out", str(out)]) == 2


@pytest.mark.xdist_group("sweep-301")
def test_worker_threads_run_under_the_callers_thread_local_settings(paper_layout, monkeypatch):
    """JAX's context-manager settings are per thread: a sweep called under ``jax.enable_x64(False)``
    (this suite enables x64 globally) runs its CPU worker threads under it too (each chunk's
    call sees float32 as the default), and gives the one-thread sweep's arrays exactly."""
    import importlib

    import jax.numpy as jnp

    sweep_mod = importlib.import_module("dtl_jax.sweep")
    kw = dict(offsets=np.linspace(0.8, 1.6, 8), lam=np.linspace(-2.0, 2.0, 301), chunk_points=3 * 301, progress=False)
    real, seen = sweep_mod._sweep_jit, []

    def recorded(*a):
        seen.append(str(jnp.result_type(float)))  # in the thread that runs the chunk
        return real(*a)

    with jax.enable_x64(False):
        monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: 1)
        one = dtl_jax.sweep(paper_layout, **kw)
        monkeypatch.setattr(sweep_mod, "_sweep_jit", recorded)
        monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: min(3, n))
        threads = dtl_jax.sweep(paper_layout, **kw)
    assert seen == ["float32"] * 3
    assert one.eps.dtype == threads.eps.dtype == np.float32
    for name in ("eps", "vmin", "binding", "in_gtl", "outside"):
        np.testing.assert_array_equal(getattr(threads, name), getattr(one, name))


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
def test_cli_sweep_stopped_by_sigterm_keeps_its_finished_chunks(paper_layout, tmp_path, capsys, monkeypatch):
    """SIGTERM (a scheduler's stop) during the CLI's sweep is handled as Ctrl-C: the chunks
    finished before it are in OUT.partial.npz (before, only the checkpoint of once a minute was),
    exit code 143, and --resume completes it to the uninterrupted sweep's arrays. The handler
    is the caller's again afterwards."""
    import importlib
    import signal

    from dtl_jax import cli

    sweep_mod = importlib.import_module("dtl_jax.sweep")
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: 1)  # chunks in order
    real, calls = sweep_mod._sweep_jit, []

    def terminated(*a):  # the third (last) chunk: SIGTERM to this process
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return real(*a)

    out = tmp_path / "s.npz"
    args = ["sweep", str(paper_layout.source), "--offsets", "0.8:1.6:8", "--lam=-2:2:301", "--chunk-points", str(3 * 301), "--out", str(out)]
    monkeypatch.setattr(sweep_mod, "_sweep_jit", terminated)
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as stop:
        cli.main(args)
    assert stop.value.code == 143 and signal.getsignal(signal.SIGTERM) is before
    assert "terminated; the finished chunks are in" in capsys.readouterr().err
    with np.load(tmp_path / "s.npz.partial.npz") as z:
        assert int(z["done"]) >= 2  # chunks 0 and 1 at least (the last one was dispatched when the signal came)
    monkeypatch.setattr(sweep_mod, "_sweep_jit", real)
    assert cli.main(args + ["--resume"]) == 0 and not (tmp_path / "s.npz.partial.npz").exists()
    ref = dtl_jax.sweep(paper_layout, offsets=np.linspace(0.8, 1.6, 8), lam=np.linspace(-2, 2, 301), chunk_points=3 * 301, progress=False)
    np.testing.assert_array_equal(dtl_jax.load_sweep(out).eps, ref.eps)


@pytest.mark.xdist_group("sweep-301")  # one worker: one compiled chunk shape
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_cli_sweep_stops_even_where_the_signals_exception_is_lost(paper_layout, tmp_path, capsys, monkeypatch, signame):
    """A signal whose handler runs inside a garbage collector callback (JAX registers one) has
    its exception printed and dropped by Python; the CLI's handler also sets the sweep's stop
    flag, so the sweep still stops at its next chunk with the finished chunks kept (before, it
    ran to the end, or to the next signal). Here the handler is called as gc would, its
    exception swallowed, during the first of 3 chunks."""
    import importlib
    import signal

    from dtl_jax import cli

    sweep_mod = importlib.import_module("dtl_jax.sweep")
    monkeypatch.setattr(sweep_mod, "_host_workers", lambda devices, n: 1)  # chunks in order
    real, calls = sweep_mod._sweep_jit, []
    signum = getattr(signal, signame)

    def lost(*a):
        calls.append(1)
        if len(calls) == 1:
            try:
                signal.getsignal(signum)(signum, None)
            except KeyboardInterrupt:
                pass  # what Python does with an exception raised in a gc callback
        return real(*a)

    out = tmp_path / "s.npz"
    args = ["sweep", str(paper_layout.source), "--offsets", "0.8:1.6:8", "--lam=-2:2:301", "--chunk-points", str(3 * 301), "--out", str(out)]
    monkeypatch.setattr(sweep_mod, "_sweep_jit", lost)
    before = signal.getsignal(signum)
    with pytest.raises(SystemExit) as stop:
        cli.main(args)
    assert stop.value.code == (143 if signame == "SIGTERM" else 130) and signal.getsignal(signum) is before
    assert ("terminated" if signame == "SIGTERM" else "interrupted") + "; the finished chunks are in" in capsys.readouterr().err
    assert len(calls) == 1  # stopped before the second chunk
    with np.load(tmp_path / "s.npz.partial.npz") as z:
        assert int(z["done"]) == 1
    monkeypatch.setattr(sweep_mod, "_sweep_jit", real)
    assert cli.main(args + ["--resume"]) == 0
    ref = dtl_jax.sweep(paper_layout, offsets=np.linspace(0.8, 1.6, 8), lam=np.linspace(-2, 2, 301), chunk_points=3 * 301, progress=False)
    np.testing.assert_array_equal(dtl_jax.load_sweep(out).eps, ref.eps)
