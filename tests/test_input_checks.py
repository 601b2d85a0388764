"""Robot files and layouts that used to load and give wrong numbers (or none) without a word: each
is now refused at load with one LayoutError line naming the file, the key and what is allowed."""

import warnings

import numpy as np
import pytest

import dtl_jax
from conftest import LAYOUTS
from dtl_jax import robot as R

LAYOUT = """
name = "t"
[robot]
mjcf = "{mjcf}"
site = "tool"
task = {task}
[limits]
velocity = {ones}
acceleration = {ones}
torque = {ones}
[conveyor]
{conveyor}
speed = 0.4
"""
LINE = "origin = [0.0, 0.0, 0.0]\ndirection = [1.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\noffset = {offset}"

# A gantry: slide sx along x (range given or not), slide sy along y.
GANTRY = """
<mujoco>
  <worldbody>
    <body name="a">
      <joint name="sx" type="slide" axis="1 0 0" {sx_range}/>
      <inertial pos="0 0 0" mass="2" diaginertia="1e-2 1e-2 1e-2"/>
      <body name="b">
        <joint name="sy" type="slide" axis="0 1 0" range="0 2"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1e-2 1e-2 1e-2"/>
        <site name="tool"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def write(tmp_path):
    def _write(name, text):
        p = tmp_path / name
        p.write_text(text)
        return p

    return _write


def _layout(write, mjcf, task=("x", "y"), conveyor=LINE.format(offset=1.3), name="l.toml"):
    n = len(task)
    return write(name, LAYOUT.format(mjcf=mjcf, task=list(task), ones=[1.0] * n, conveyor=conveyor).replace("'", '"'))


def _refused(path, key, words):
    with pytest.raises(dtl_jax.LayoutError) as exc:
        dtl_jax.load_layout(path)
    assert exc.value.key == key and words in str(exc.value) and str(path) in str(exc.value), str(exc.value)
    return str(exc.value)


# D1 -------------------------------------------------------------------------------------------


def test_a_slide_without_range_is_refused_naming_the_file_and_joint(write, capsys):
    """Its reach was inf, and the GTL and DTL came out [] without a word (v-bar is 0.8 on it)."""
    from dtl_jax import cli

    write("unl.xml", GANTRY.format(sx_range=""))
    path = _layout(write, "unl.xml")
    msg = _refused(path, "robot.mjcf", "unl.xml: slide joint 'sx' has no range")
    assert 'give range="lower upper" on the joint, in m' in msg
    assert cli.main(["dtl", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "slide joint 'sx' has no range" in err and "Traceback" not in err
    with pytest.raises(R.RobotLoadError, match="slide joint 'sx' has no range"):
        R.build_robot(path.parent / "unl.xml", "tool", ("x", "y"))
    # With a range it loads, with a finite reach: the chain's length 0 plus the travels 1 + 2 m.
    write("lim.xml", GANTRY.format(sx_range='range="-1 1"'))
    lay = dtl_jax.load_layout(_layout(write, "lim.xml", name="lim.toml"))
    assert lay.robot.reach == pytest.approx(3.0, abs=1e-12)
