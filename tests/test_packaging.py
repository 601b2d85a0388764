"""The wheel carries the bundled layouts: built from this tree, installed outside it, and run from
a folder that has no layouts/ (``reproduce-paper`` and a README command by layout name)."""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import dtl_jax

ROOT = Path(__file__).resolve().parent.parent

# One worker builds the wheel once (pip builds in the tree: two builds at once would clash).
pytestmark = pytest.mark.xdist_group("wheel")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    # Build isolation fetches the setuptools that pyproject asks for (a venv's own may be older).
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir", str(out), str(ROOT)],
                   check=True, capture_output=True, text=True)
    (whl,) = out.glob("dtl_jax-*.whl")
    return whl


def test_the_wheel_holds_every_bundled_layout_and_its_robot(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name, path in dtl_jax.bundled_layouts().items():
        assert f"dtl_jax/layouts/{name}.toml" in names
        robot = dtl_jax.load_layout(path).mjcf
        assert f"dtl_jax/layouts/robots/{robot.name}" in names
    assert len(dtl_jax.bundled_layouts()) >= 5


def test_an_installed_wheel_reproduces_the_paper_outside_the_source_tree(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
                   check=True, capture_output=True, text=True)
    work = tmp_path / "work"
    work.mkdir()
    # The run's program cache (inherited): the installed copy has this tree's source, so its keys
    # are this tree's and it shares test_paper's programs; what it runs comes from its own files
    # (the assertion below), and a program is only ever what that source traces and compiles.
    env = dict(os.environ, PYTHONPATH=str(site))
    where = subprocess.run([sys.executable, "-c", "import dtl_jax; print(dtl_jax.__file__)"], cwd=work, env=env, capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(site)  # the installed copy, not this tree
    run = subprocess.run([sys.executable, "-m", "dtl_jax.cli", "reproduce-paper", "--out", "results"], cwd=work, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    paper = json.loads((work / "results" / "paper.json").read_text())
    gtl = paper["gtl"]
    # The paper's GTL is [-1.52, 1.52] (2 decimals): the installed copy computes the same line.
    assert abs(gtl[0][0] + 1.52) < 0.005 and abs(gtl[-1][1] - 1.52) < 0.005
    for fig in ("fig2.png", "fig3.png", "fig4.png"):
        assert (work / "results" / fig).stat().st_size > 10_000
    # The README's command, run where layouts/ does not exist: the bundled layout by its path's name.
    dtl = subprocess.run([sys.executable, "-m", "dtl_jax.cli", "dtl", "layouts/paper_2link.toml", "--speed", "0.7"], cwd=work, env=env, capture_output=True, text=True)
    assert dtl.returncode == 0, dtl.stderr
    assert "using the bundled layout paper_2link" in dtl.stderr
    assert json.loads(dtl.stdout)["gtl"] == gtl
