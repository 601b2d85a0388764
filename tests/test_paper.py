"""Section IV reproduction and the CLI: figures written, numbers as the references give them."""

import json
import subprocess
import sys

import numpy as np
import pytest

import dtl_jax
from dtl_jax import cli
from twolink_reference import TwoLink, dtl_reference

from conftest import LAYOUTS


#: One worker for the module and test_sweep's map and regions: their 9 x 2048 programs compile once.
pytestmark = pytest.mark.xdist_group("paper")


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    res = dtl_jax.reproduce_paper(out, offsets=9, lam_points=2048)
    return out, res


def test_reproduce_paper_outputs(paper_run):
    out, res = paper_run
    for name in ("fig2.png", "fig3.png", "fig4.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
    on_disk = json.loads((out / "paper.json").read_text())
    assert on_disk["gtl"] == [list(iv) for iv in dtl_jax.geometric_tracking_line(dtl_jax.load_layout(LAYOUTS / "paper_2link.toml"))]
    ref = TwoLink()
    np.testing.assert_allclose(on_disk["gtl"][0], [-np.sqrt(4 - 1.69), np.sqrt(4 - 1.69)], atol=5e-9)
    np.testing.assert_allclose(on_disk["dtl_0.4"], dtl_reference(ref, 1.3, 0.4), atol=1e-9)
    np.testing.assert_allclose(on_disk["dtl_0.7"], dtl_reference(ref, 1.3, 0.7), atol=1e-9)
    assert on_disk["offset_range_eq37"] == pytest.approx([np.sqrt(2 - 2 * np.cos(np.pi / 5)), 2.0])
    assert on_disk["dtype"] == "float64" and on_disk["units"]["area"] == "m^2"
    # Areas: trapezoid over 9 offsets of per-line DTL lengths (checked in test_sweep); the GTL
    # region's area bounds them.
    assert 0 < on_disk["region_area_v_0.7"] < on_disk["region_area_v_0.5"]
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_cli_bad_layout_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    proc = subprocess.run([sys.executable, "-m", "dtl_jax.cli", "dtl", str(bad)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr and "robot" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_cli_profile_and_contour(tmp_path, capsys):
    lay = str(LAYOUTS / "paper_2link.toml")
    assert cli.main(["profile", lay, "--offset", "1.3", "--speed", "0.7", "--points", "2048", "--out", str(tmp_path / "p.png"), "--json", str(tmp_path / "p.json")]) == 0
    data = json.loads((tmp_path / "p.json").read_text())
    np.testing.assert_allclose(data["dtl"], dtl_reference(TwoLink(), 1.3, 0.7), atol=1e-9)
    assert data["layout"] == "paper-2link" and len(data["layout_sha256"]) == 64
    paper = dtl_jax.load_layout(lay)  # the robot is pinned too: its file and compiled model's hash
    assert data["robot_file"] == str(paper.mjcf) and data["robot_sha256"] == paper.robot.cache_fingerprint()
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert cli.main(["contour", lay, "--offsets", "0.7:1.9:9", "--lam=-2:2:2048", "--out", str(tmp_path / "c.png"), "--npz", str(tmp_path / "c.npz")]) == 0
    with np.load(tmp_path / "c.npz") as z:
        assert z["vbar"].shape == (9, 2048)
        assert json.loads(str(z["meta"]))["units"]["vbar"] == "m/s"
    assert cli.main(["contour", lay, "--offsets", "1:0:5", "--out", str(tmp_path / "c.png")]) == 2
    assert "A < B" in capsys.readouterr().err
    assert cli.main(["dtl", lay, "--speed", "-1"]) == 2


def test_import_changes_no_global_settings():
    """Importing dtl_jax leaves JAX's x64 flag and matplotlib's backend as the caller had them."""
    code = (
        "import matplotlib; matplotlib.use('svg'); import jax; "
        "x = jax.config.jax_enable_x64; import dtl_jax, dtl_jax.plots; "
        "assert jax.config.jax_enable_x64 == x == False, 'x64 changed'; "
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend(); print('ok')"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_a_chain_backend_query_imports_neither_mjx_nor_matplotlib(paper_layout):
    """MJX (half a second to import) is loaded only for the "mjx" backend, matplotlib only to
    draw: importing dtl_jax and its CLI and answering a DTL query on the default backend load
    neither (every CLI query pays its imports), and the mjx backend's first kinematics then
    loads MJX (its DTL equals the chain's: test_chain.py, a minute of compiling MJX's query
    programs in this subprocess before)."""
    code = (
        "import sys, jax; jax.config.update('jax_enable_x64', True); import dtl_jax, dtl_jax.cli; "
        "import jax.numpy as jnp; from dtl_jax import robot; "
        f"lay = dtl_jax.load_layout({str(paper_layout.source)!r}); "
        "d = dtl_jax.dynamic_tracking_line(lay, 0.7); "
        "print(int('mujoco.mjx' in sys.modules), int('matplotlib' in sys.modules)); "
        "q = jnp.array([0.3, 1.1]); a = robot.site_pose(lay.robot, q)[0]; "
        "b = robot.site_pose(lay.with_backend('mjx').robot, q)[0]; "
        "print(int('mujoco.mjx' in sys.modules), float(jnp.abs(a - b).max()), len(d))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.split("\n")[:2]
    assert first == "0 0"
    loaded, diff, pieces = second.split()
    assert loaded == "1" and float(diff) < 1e-12 and pieces == "1"  # float64 kinematics of two links: rounding
