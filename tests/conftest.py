"""Test configuration: float64 everywhere (the caller's choice, made here), fast CPU compilation."""

import os

# MJX on CPU compiles and runs far faster without the fusion emitters; set before JAX starts.
# The suite is compile-bound: LLVM's -O0 cuts its compile time by about a sixth (same semantics,
# no fast-math either way). Test-only: the library and the CLI leave LLVM at its default.
# jaxlib 0.11 dropped the emitters' flag, and XLA aborts at start on a flag it does not know.
import importlib.metadata  # noqa: E402

#: jaxlib's (major, minor) version.
JAXLIB = tuple(int(x) for x in importlib.metadata.version("jaxlib").split(".")[:2])
os.environ.setdefault("XLA_FLAGS", ("--xla_cpu_use_fusion_emitters=false " if JAXLIB < (0, 11) else "") + "--xla_backend_optimization_level=0")

# dtl_jax's program cache: one empty folder per test run, made by the process that starts the
# run (pytest_configure, before pytest-xdist starts its workers, which inherit the environment)
# and shared by the workers and every process the tests start (the CLI's), so that a program is
# traced and compiled once per run, not once per worker and process. pytest_unconfigure removes
# it; a run that never got there (killed, or stopped by a bad argument) leaves a folder named by
# its pid, which the next run removes. Until pytest_configure the cache is off. Tests that count
# compilations turn it off for themselves (fixture ``no_program_cache``); tests/test_cache.py
# uses folders of its own.
_RUN_CACHE = "DTL_JAX_TEST_PROGRAMS"
os.environ["DTL_JAX_CACHE_DIR"] = os.environ.get(_RUN_CACHE, "off")
_own_run_cache: list = []

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# The suite is compile-bound and its pytest-xdist workers compile many of the same functions: a
# persistent compilation cache shared by the workers (test-only; the library sets nothing).
jax.config.update("jax_compilation_cache_dir", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "jax"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

import dtl_jax  # noqa: E402


def _remove_stale_run_caches(parent: Path) -> None:
    """Remove the folders of runs whose process is gone (named "<pid>-...")."""
    import shutil

    for d in parent.glob("*-*"):
        try:
            os.kill(int(d.name.split("-")[0]), 0)
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except (ValueError, OSError):  # not a run's folder, or another user's live process
            pass


def pytest_configure(config):
    if _RUN_CACHE not in os.environ:  # the process that starts the run
        import tempfile

        parent = Path(tempfile.gettempdir()) / "dtl_jax-test-programs"
        parent.mkdir(exist_ok=True)
        _remove_stale_run_caches(parent)
        os.environ[_RUN_CACHE] = tempfile.mkdtemp(prefix=f"{os.getpid()}-", dir=parent)
        _own_run_cache.append(os.environ[_RUN_CACHE])
    os.environ["DTL_JAX_CACHE_DIR"] = os.environ[_RUN_CACHE]
    dtl_jax.enable_cache(os.environ[_RUN_CACHE])


def pytest_unconfigure(config):
    if _own_run_cache:
        import shutil

        shutil.rmtree(_own_run_cache.pop(), ignore_errors=True)
        del os.environ[_RUN_CACHE]


@pytest.fixture(autouse=True)
def _program_cache_restored():
    """The program cache's folder as the run set it, after every test (``cli.main(["--no-cache",
    ...])`` turns it off for the rest of its process, as a CLI run would)."""
    from dtl_jax import cache

    before = cache.cache_dir()
    yield
    cache._dir = before


@pytest.fixture(autouse=True)
def _x64_restored():
    """float64 again after every test: ``cli.main(["--float32", ...])`` turns x64 off for the
    rest of its process, as a CLI run would, and the next test on that worker ran in float32."""
    yield
    jax.config.update("jax_enable_x64", True)


@pytest.fixture
def no_program_cache(monkeypatch):
    """The program cache off for one test (one that counts what it compiles)."""
    from dtl_jax import cache

    monkeypatch.setattr(cache, "_dir", None)

ROOT = Path(__file__).resolve().parent.parent
LAYOUTS = ROOT / "layouts"


@pytest.fixture(scope="session")
def paper_layout() -> dtl_jax.Layout:
    return dtl_jax.load_layout(LAYOUTS / "paper_2link.toml")


def q1_opened_layout(folder: Path, lo: float, hi: float) -> dtl_jax.Layout:
    """The paper arm with q1's range set to [lo, hi] [rad], written into ``folder``, on the line
    x = -1.3 along y (where q1 passes pi at lam ~ -0.93: ``twolink_reference.q1_level_on_x_line``)."""
    paper = dtl_jax.load_layout(LAYOUTS / "paper_2link.toml")
    arm = paper.mjcf.read_text().replace('range="-0.5235987755982988 3.665191429188092"', f'range="{lo!r} {hi!r}"')
    assert f'range="{lo!r} {hi!r}"' in arm
    (folder / "arm.xml").write_text(arm)
    (folder / "l.toml").write_text(paper.source.read_text().replace('mjcf = "robots/planar_2r.xml"', 'mjcf = "arm.xml"'))
    return dtl_jax.load_layout(folder / "l.toml").with_conveyor(direction=[0.0, 1.0, 0.0], normal=[1.0, 0.0, 0.0], offset=-1.3)


#: A yaw-pitch-pitch arm: shoulder at z = 0.4, links 0.4 and 0.3 m, the site at the tip.
RRR = """<mujoco model="rrr"><compiler angle="radian" autolimits="true"/><option gravity="0 0 -9.81"/>
  <worldbody><body name="l1" pos="0 0 0.3"><joint name="j1" axis="0 0 1" range="-2.8 2.8"/>
    <inertial pos="0 0.01 0.05" mass="2" diaginertia="0.01 0.012 0.008"/>
    <body name="l2" pos="0 0 0.1"><joint name="j2" axis="0 1 0" range="-1.5 1.5"/>
      <inertial pos="0.2 0 0" mass="3" diaginertia="0.005 0.04 0.04"/>
      <body name="l3" pos="0.4 0 0"><joint name="j3" axis="0 1 0" range="0.05 2.9"/>
        <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.002 0.015 0.015"/><site name="tip" pos="0.3 0 0"/>
  </body></body></body></worldbody></mujoco>"""
RRR_LAYOUT = """name = "rrr"
[robot]
mjcf = "rrr.xml"
site = "tip"
task = ["x", "y", "z"]
[limits]
velocity = [2.0, 1.5, 2.5]
acceleration = [6.0, 5.0, 8.0]
torque = [40.0, 60.0, 25.0]
[conveyor]
origin = [0.0, 0.0, 0.2]
direction = [0.0, 1.0, 0.0]
normal = [1.0, 0.0, 0.0]
offset = 0.0
speed = 0.3
[ik]
seed = [0.0, 1.0, 2.0]
"""


def rrr_layout(folder: Path, tip=(0.3, 0.0, 0.0), seed=None, **conveyor) -> dtl_jax.Layout:
    """The RRR layout, written into ``folder``: its site at ``tip`` in the last link's frame [m],
    its IK seed and conveyor fields changed where given."""
    (folder / "rrr.xml").write_text(RRR.replace('pos="0.3 0 0"/>', f'pos="{tip[0]} {tip[1]} {tip[2]}"/>'))
    (folder / "rrr.toml").write_text(RRR_LAYOUT)
    lay = dtl_jax.load_layout(folder / "rrr.toml")
    lay = lay.with_conveyor(**conveyor) if conveyor else lay
    return lay if seed is None else dataclasses.replace(lay, seed=tuple(seed))


#: The bundled SCARA (layouts/robots/scara_cobra600.xml, Cobra 600 kinematics): links [m], the
#: quill's top height [m], and joint ranges (J1, J2 [rad], J3 [m]; J4's +-2 pi takes any yaw).
SCARA_A1, SCARA_A2, SCARA_D1 = 0.325, 0.275, 0.387
SCARA_Q1, SCARA_Q2, SCARA_Q3 = 0.8726646259971648, 1.5358897417550099, (0.0, 0.21)

#: dtl_jax's GTL ends against scara_gtl's where joint ranges and the reach set them: bisected to
#: ~1e-12 m (seen: 2.4e-14 m, and 1.6e-9 m at the outer reach, where Newton converges slowly at
#: the fold): 1e-8 m.
SCARA_END_TOL = 1e-8


def scara_gtl(point, lo: float, hi: float, elbow: float = 1.0, step: float = 1e-5) -> list[tuple[float, float]]:
    """Closed-form GTL of the bundled SCARA with the tool's yaw held (any yaw: J4 takes it) on
    one elbow branch (sign of q2 = sign of det J), for the path ``point`` (lam (k,) -> (k, 3) [m])
    over [lo, hi]: where the point is strictly inside the annulus |a1 - a2| < r < a1 + a2
    (sin q2 != 0) and q1, q2, q3 are within their ranges (q1 wrapped by 2 pi where that helps).
    A grid of ``step`` finds the pieces; 60 bisections of the closed form place their ends."""

    def inside(lam):
        p = point(np.atleast_1d(np.asarray(lam, float)))
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        c2 = (x**2 + y**2 - SCARA_A1**2 - SCARA_A2**2) / (2 * SCARA_A1 * SCARA_A2)
        reach = np.abs(c2) < 1
        q2 = elbow * np.arccos(np.clip(c2, -1, 1))
        q1 = np.arctan2(y, x) - np.arctan2(SCARA_A2 * np.sin(q2), SCARA_A1 + SCARA_A2 * np.cos(q2))
        q1 = np.where(q1 > SCARA_Q1, q1 - 2 * np.pi, np.where(q1 < -SCARA_Q1, q1 + 2 * np.pi, q1))
        q3 = SCARA_D1 - z
        return reach & (np.abs(q1) <= SCARA_Q1) & (np.abs(q2) <= SCARA_Q2) & (q3 >= SCARA_Q3[0]) & (q3 <= SCARA_Q3[1])

    lam = np.linspace(lo, hi, int(np.ceil((hi - lo) / step)) + 1)
    ok = inside(lam)
    edges = np.flatnonzero(np.diff(ok.astype(np.int8)))

    def end(i):  # the switch between lam[i] and lam[i + 1]
        a, b = lam[i], lam[i + 1]
        for _ in range(60):
            m = 0.5 * (a + b)
            a, b = (m, b) if inside(m)[0] == ok[i] else (a, m)
        return 0.5 * (a + b)

    bounds = ([lo] if ok[0] else []) + [end(i) for i in edges] + ([hi] if ok[-1] else [])
    return list(zip(bounds[::2], bounds[1::2]))


def central_differences(f, theta, hs, rows: int | None = None, **kw):
    """A placement objective's forward-mode gradient, and central differences of the objective,
    at each row of theta (S, P) for each step h in ``hs``, from one call of ``f``
    (``placement_objective``'s function; one batch shape: one compiled program).

    The call's rows: for each row t of theta, t, then t +- h e_k for each h and k (a block of
    1 + 2 P len(hs) rows), padded with copies of the first row to ``rows`` rows where given (a
    batch size that other tests' calls share).

    Returns:
        g: (S, P) the gradient at theta's rows; fds: for each h, (S, P) differences; ev: the
        Evaluation of every row; blocks: each theta row's slice of ev's rows.
    """
    theta = np.asarray(theta, float)
    S, P = theta.shape
    steps = np.concatenate([np.zeros((1, P))] + [s * h * np.eye(P) for h in hs for s in (1, -1)])
    B = len(steps)
    x = (theta[:, None, :] + steps[None]).reshape(-1, P)
    if rows is not None:
        assert len(x) <= rows
        x = np.concatenate([x, np.repeat(x[:1], rows - len(x), axis=0)])
    ev = f(x, **kw)
    J = ev.objective[: S * B].reshape(S, B)
    g = ev.gradient[: S * B].reshape(S, B, P)[:, 0]
    fds = [(J[:, 1 + 2 * P * i : 1 + P * (2 * i + 1)] - J[:, 1 + P * (2 * i + 1) : 1 + 2 * P * (i + 1)]) / (2 * h) for i, h in enumerate(hs)]
    return g, fds, ev, [slice(i * B, (i + 1) * B) for i in range(S)]


def drawn_axes(fig, largest_tick: float):
    """The axes of ``fig`` once drawn (Agg), each checked to read its view's own numbers: no
    offset text ("+1e3") on either axis, and every tick in view below ``largest_tick`` [m] in
    magnitude."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            assert axis.get_offset_text().get_text() == ""
            lo, hi = axis.get_view_interval()
            assert max(abs(t) for t in axis.get_majorticklocs() if lo <= t <= hi) < largest_tick
    return fig.axes

