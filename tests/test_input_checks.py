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


# D3 -------------------------------------------------------------------------------------------

ARM_BODIES = """<mujoco>
  <worldbody>
    <body name="link1">
      <joint name="q1" type="hinge" axis="0 0 1" range="-0.5 3.6"/>
      <inertial pos="0.5 0 0" mass="{m}" diaginertia="1e-10 1e-10 1e-10"/>
      <body name="link2" pos="1 0 0">
        <joint name="q2" type="hinge" axis="0 0 1" range="0 2.5"/>
        <inertial pos="0.5 0 0" mass="{m}" diaginertia="1e-10 1e-10 1e-10"/>
        <site name="tool" pos="1 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
#: M(q = 0)[0, 0] of the paper arm with point masses m at 0.5 and 1.5 m: m (0.25 + 2.25) [kg m^2],
#: to rounding (the 1e-10 inertias are 2e-10 of it).
M00_PER_KG = 2.5
M_TOL = 1e-9


def test_an_edited_include_is_read_again_in_the_same_session(write):
    """load_layout, edit the <include>d file (link masses 1 -> 3.5 kg), load_layout again: the
    second robot has the new masses (the cache was keyed by the main file's mtime only)."""
    write("arm.xml", ARM_BODIES.format(m=1))
    write("main.xml", '<mujoco model="inc"><compiler angle="radian"/><include file="arm.xml"/></mujoco>')
    path = _layout(write, "main.xml")
    first = dtl_jax.load_layout(path).robot
    assert [p.name for p in first.files] == ["main.xml", "arm.xml"]
    np.testing.assert_allclose(R.mass_matrix(first, np.zeros(2))[0, 0], M00_PER_KG * 1.0, atol=M_TOL)
    write("arm.xml", ARM_BODIES.format(m=3.5))
    second = dtl_jax.load_layout(path).robot
    assert second is not first
    np.testing.assert_allclose(second.mj_model.body_mass, [0.0, 3.5, 3.5], atol=0)
    np.testing.assert_allclose(R.mass_matrix(second, np.zeros(2))[0, 0], M00_PER_KG * 3.5, atol=M_TOL)
    assert dtl_jax.load_layout(path).robot is second  # unchanged files: the cached robot


def test_an_edited_xacro_include_is_read_again_in_the_same_session(write):
    ns = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'
    inertial = '<inertial><origin xyz="0.5 0 0"/><mass value="${m}"/><inertia ixx="1e-10" ixy="0" ixz="0" iyy="1e-10" iyz="0" izz="1e-10"/></inertial>'
    write("mass.xacro", f'<robot {ns}><xacro:property name="m" value="1"/></robot>')
    write("arm.urdf.xacro", f"""<robot name="a" {ns}><xacro:include filename="mass.xacro"/>
  <link name="base"/><link name="l1">{inertial}</link><link name="l2">{inertial}</link><link name="tip"/>
  <joint name="q1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-0.5" upper="3.6" effort="1" velocity="1"/></joint>
  <joint name="q2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="1 0 0"/></joint></robot>""")
    path = write("u.toml", LAYOUT.format(mjcf="arm.urdf.xacro", task='["x", "y"]', ones=[1.0, 1.0], conveyor=LINE.format(offset=1.3))
                 .replace('mjcf = "arm.urdf.xacro"\nsite = "tool"', 'urdf = "arm.urdf.xacro"\ntcp = { body = "tip" }'))
    first = dtl_jax.load_layout(path).robot
    np.testing.assert_allclose(R.mass_matrix(first, np.zeros(2))[0, 0], M00_PER_KG * 1.0, atol=M_TOL)
    write("mass.xacro", f'<robot {ns}><xacro:property name="m" value="3.5"/></robot>')
    second = dtl_jax.load_layout(path).robot
    np.testing.assert_allclose(R.mass_matrix(second, np.zeros(2))[0, 0], M00_PER_KG * 3.5, atol=M_TOL)
