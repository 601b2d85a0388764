"""Robot files and layouts that used to load and give wrong numbers (or none) without a word: each
is now refused at load with one LayoutError line naming the file, the key and what is allowed."""

import warnings

import mujoco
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


def test_a_repointed_symlinked_include_is_read_again(write, tmp_path):
    """The include's path was stored resolved (the old target), so re-pointing the link changed
    no stamp and the cached robot kept the old masses."""
    import os

    write("arm_1.xml", ARM_BODIES.format(m=1))
    write("arm_2.xml", ARM_BODIES.format(m=3.5))
    os.symlink("arm_1.xml", tmp_path / "arm.xml")
    main = write("main.xml", '<mujoco model="inc"><compiler angle="radian"/><include file="arm.xml"/></mujoco>')
    first = R.get_robot(main, "tool", ("x", "y"))
    assert [p.name for p in first.files] == ["main.xml", "arm.xml"]
    os.remove(tmp_path / "arm.xml")
    os.symlink("arm_2.xml", tmp_path / "arm.xml")
    np.testing.assert_allclose(R.get_robot(main, "tool", ("x", "y")).mj_model.body_mass, [0.0, 3.5, 3.5], atol=0)


def test_a_same_size_rewrite_keeping_the_mtime_is_read_again(write):
    """cp -p / rsync -t of an equal-size variant, or a clock coarser than the two writes: mtime, size
    and inode stay; only st_ctime_ns (which no user can set) tells."""
    import os

    arm = write("arm.xml", ARM_BODIES.format(m=1))
    st = os.stat(arm)
    first = R.get_robot(arm, "tool", ("x", "y"))
    with open(arm, "r+") as f:  # in place: same inode
        f.write(ARM_BODIES.format(m=7))  # same length
    os.utime(arm, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert os.stat(arm).st_size == st.st_size and os.stat(arm).st_mtime_ns == st.st_mtime_ns
    second = R.get_robot(arm, "tool", ("x", "y"))
    assert second is not first
    np.testing.assert_allclose(second.mj_model.body_mass, [0.0, 7.0, 7.0], atol=0)


# D4 -------------------------------------------------------------------------------------------

PAPER = (LAYOUTS / "paper_2link.toml").read_text().replace('mjcf = "robots/planar_2r.xml"', f'mjcf = "{(LAYOUTS / "robots" / "planar_2r.xml").as_posix()}"')
SCARA = (LAYOUTS / "scara_conveyor.toml").read_text().replace('mjcf = "robots/scara_cobra600.xml"', f'mjcf = "{(LAYOUTS / "robots" / "scara_cobra600.xml").as_posix()}"')


def _edit(write, text, old, new, name="e.toml"):
    assert old in text
    return write(name, text.replace(old, new))


@pytest.mark.parametrize("old, new, key, words", [
    ("normal = [0.0, 1.0, 0.0]", "normal = [0.0, 0.0, 1.0]", "conveyor.normal", "puts the line at z = 1.3 m, but the tool is at z = 0 m in every configuration"),
    ("origin = [0.0, 0.0, 0.0]", "origin = [0.0, 0.0, 5.0]", "conveyor.origin", "puts the line at z = 5 m, but the tool is at z = 0 m"),
], ids=["offset-along-z", "origin-above"])
def test_a_line_off_the_plane_of_a_planar_arm_is_refused(write, old, new, key, words):
    """Both gave the in-plane line's numbers (offset 0 and the paper's GTL) before."""
    msg = _refused(_edit(write, PAPER, old, new), key, words)
    assert "allowed: a line at z = 0 m (within 2e-06 m)" in msg  # ARM_TOL x the paper arm's reach, 2 m


def test_a_line_in_the_plane_loads_and_the_helper_says_the_same(write, paper_layout):
    from dtl_jax.layout import ARM_TOL, unheld_position_error

    lay = dtl_jax.load_layout(_edit(write, PAPER, "origin = [0.0, 0.0, 0.0]", f"origin = [0.0, 0.0, {ARM_TOL / 2}]"))
    assert lay.conveyor.origin[2] == ARM_TOL / 2
    rob = paper_layout.robot
    assert unheld_position_error(rob, "origins[0]", [0.3, 1.3, 0.0]) is None
    assert "origins[1] puts the line at z = 0.25 m" in unheld_position_error(rob, "origins[1]", [0.3, 1.3, 0.25])
    with pytest.raises(dtl_jax.LayoutError, match="conveyor.origin: .*z = 0.5 m"):
        paper_layout.with_conveyor(origin=(0.0, 0.0, 0.5))
    # An arm that moves the tool in 3-D has no such direction: nothing to check.
    assert dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml").robot.fixed_slabs[0].shape == (0, 3)


#: A vendor file's rounded axis: URDF rpy="1.5708 0 0" is 3.7e-6 rad off pi/2. The paper arm's
#: second axis tilted by it moves the tool off z = 0 by up to ~1 reach x 3.7e-6 = 3.7e-6 m: well
#: above the old exact test (1e-9), so the arm counted as 3-D and nothing was checked.
NEAR_TILT = 3.7e-6


def _near_planar(write, origin_z):
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    i = xml.rindex('axis="0 0 1"')  # q2's
    write("near.xml", xml[:i] + f'axis="0 {NEAR_TILT!r} 1"' + xml[i + len('axis="0 0 1"'):])
    text = PAPER.replace(f'mjcf = "{(LAYOUTS / "robots" / "planar_2r.xml").as_posix()}"', 'mjcf = "near.xml"')
    return _edit(write, text, "origin = [0.0, 0.0, 0.0]", f"origin = [0.0, 0.0, {origin_z!r}]", name=f"near{origin_z}.toml")


def test_a_belt_above_a_nearly_planar_arm_is_refused_and_one_in_its_plane_loads(write):
    """Before: the belt 0.5 m above loaded and got the in-plane GTL (-1.5199, 1.5199)."""
    msg = _refused(_near_planar(write, 0.5), "conveyor.origin", "puts the line at z = 0.5 m, but the tool is within z in [")
    assert "widened by 2e-06 m" in msg  # ARM_TOL x reach (2 m)
    lay = dtl_jax.load_layout(_near_planar(write, 0.0))
    U, lo, hi = lay.robot.fixed_slabs
    assert U.shape == (1, 3) and abs(U[0, 2]) > 1 - 1e-9
    # The slab is the tool's sampled z: a few um thick (2 reaches x the tilt bounds it), not 0.
    assert 1e-7 < hi[0] - lo[0] <= 2 * 2.0 * NEAR_TILT
    from dtl_jax.layout import first_off_arm
    assert first_off_arm(lay.robot, [[0.3, 1.3, 0.0], [0.3, 1.3, 0.5]]) == 1
    assert first_off_arm(lay.robot, [[0.3, 1.3, 0.0]]) is None


def test_a_tilted_tool_on_a_nearly_exact_scara_is_refused(write, tmp_path):
    """The SCARA with j2's axis 3.7e-6 rad off vertical: its quill stays vertical to ~1e-5, and a
    tool tilted 90 deg about x (which it cannot take) loaded before (no fixed tool axis was found)."""
    xml = (LAYOUTS / "robots" / "scara_cobra600.xml").read_text()
    old = '<joint name="j2" type="hinge" axis="0 0 1"'
    assert old in xml
    write("near_scara.xml", xml.replace(old, f'<joint name="j2" type="hinge" axis="0 {NEAR_TILT!r} 1"'))
    text = SCARA.replace(f'mjcf = "{(LAYOUTS / "robots" / "scara_cobra600.xml").as_posix()}"', 'mjcf = "near_scara.xml"')
    h = np.radians(90) / 2
    _refused(_edit(write, text, SCARA_CONVEYOR, f"orientation = [{float(np.cos(h))!r}, {float(np.sin(h))!r}, 0.0, 0.0]\n" + SCARA_CONVEYOR),
             "conveyor.orientation", "the arm cannot take that orientation")
    # Upright it loads: the arm's own deviation (< 1e-4) is allowed.
    assert dtl_jax.load_layout(write("up.toml", text)).robot.fixed_tool_cones[2][0] < 1e-4


def test_the_off_plane_tolerance_scales_with_the_reach(write):
    """ARM_TOL x max(1, reach): the paper arm (reach 2 m) takes a line 1.5e-6 m off its plane (typed
    values off by UNIT_TOL relative move a foot a reach away by ~that; the absolute 1e-6 m refused
    it) and refuses one 2.5e-6 m off."""
    from dtl_jax.layout import ARM_TOL, arm_tol

    ok = dtl_jax.load_layout(_edit(write, PAPER, "origin = [0.0, 0.0, 0.0]", "origin = [0.0, 0.0, 1.5e-6]"))
    assert arm_tol(ok.robot) == ARM_TOL * 2.0
    _refused(_edit(write, PAPER, "origin = [0.0, 0.0, 0.0]", "origin = [0.0, 0.0, 2.5e-6]", name="f.toml"), "conveyor.origin", "(within 2e-06 m)")


def test_an_arc_centre_off_the_plane_is_refused(write):
    text = PAPER[: PAPER.index("[conveyor]")] + ('[conveyor]\npath = "arc"\ncentre = [0.3, 1.2, 0.4]\naxis = [0.0, 0.0, 1.0]\n'
                                                 'start = [1.0, 0.0, 0.0]\nradius = 0.5\nspeed = 0.4\n')
    _refused(write("arc.toml", text), "conveyor.centre", "conveyor.centre puts the line at z = 0.4 m, but the tool is at z = 0 m")


TILT = 0.3  # rad: the paper arm's joint axes tilted about x, so its plane's normal is (0, -sin, cos)


def test_a_line_off_a_tilted_plane_is_refused_and_one_in_it_loads(write):
    """Task x, y of an arm in the plane -sin(a) y + cos(a) z = 0: z must be y tan(a) on the line."""
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    axis = f'axis="0 {-float(np.sin(TILT))!r} {float(np.cos(TILT))!r}"'
    assert xml.count('axis="0 0 1"') == 2
    write("tilted.xml", xml.replace('axis="0 0 1"', axis))
    text = PAPER.replace(f'mjcf = "{(LAYOUTS / "robots" / "planar_2r.xml").as_posix()}"', 'mjcf = "tilted.xml"')
    z = 1.3 * np.tan(TILT)
    ok = dtl_jax.load_layout(_edit(write, text, "origin = [0.0, 0.0, 0.0]", f"origin = [0.0, 0.0, {float(z)!r}]", name="in.toml"))
    assert ok.conveyor.foot[2] == pytest.approx(z, abs=1e-15)
    # (The line lies in the plane only with the normal in it too: the offset moves along it.)
    msg = _refused(write("off.toml", text), "conveyor.normal", "puts the line at n . p (n = [0.0, -0.29552, 0.955336]) = -0.384176 m")
    assert "the tool is at n . p (n = [0.0, -0.29552, 0.955336]) = 0 m in every configuration" in msg


# D5 -------------------------------------------------------------------------------------------


def test_an_orientation_or_tool_turns_on_a_task_without_rotation_is_refused(write):
    """paper_2link with the tool at 90 deg about z gave the very numbers it gives without."""
    _refused(_edit(write, PAPER, "speed = 0.4 ", "orientation = [0.7071068, 0.0, 0.0, 0.7071068]\nspeed = 0.4 "),
             "conveyor.orientation", "robot.task = ['x', 'y'] holds no rotation coordinate (rx, ry, rz), so the tool orientation would change nothing")
    arc = PAPER[: PAPER.index("[conveyor]")] + ('[conveyor]\npath = "arc"\ncentre = [0.3, 1.2, 0.0]\naxis = [0.0, 0.0, 1.0]\n'
                                                'start = [1.0, 0.0, 0.0]\nradius = 0.5\nspeed = 0.4\n')
    _refused(write("turns.toml", arc + "tool_turns = false\n"), "conveyor.tool_turns", "would change nothing: leave it out")
    lay = dtl_jax.load_layout(write("arc.toml", arc))  # the default, and it saves without the key
    assert "tool_turns" not in dtl_jax.layout.layout_dict(lay)["conveyor"]
    assert lay.with_conveyor(radius=0.4).conveyor.radius == 0.4


SCARA_CONVEYOR = "speed = 0.5 "


@pytest.mark.parametrize("deg", [10.0, 90.0])
def test_a_scara_tool_tilted_off_vertical_is_refused(write, deg):
    """The SCARA's quill is vertical in every configuration: tilted by 90 deg about x it reported
    the full GTL of the vertical tool."""
    h = np.radians(deg) / 2
    msg = _refused(_edit(write, SCARA, SCARA_CONVEYOR, f"orientation = [{float(np.cos(h))!r}, {float(np.sin(h))!r}, 0.0, 0.0]\n" + SCARA_CONVEYOR),
                   "conveyor.orientation", f"{deg:.6g} deg from [0.0, 0.0, 1.0], where it is in every configuration")
    assert "the arm cannot take that orientation" in msg


def test_a_scara_yaw_loads_and_is_held(write):
    """Any yaw keeps the quill vertical: it loads, and the held rz is the given one."""
    from dtl_jax.speed import tool_rotation

    yaw = np.radians(30.0)
    lay = dtl_jax.load_layout(_edit(write, SCARA, SCARA_CONVEYOR, f"orientation = [{float(np.cos(yaw / 2))!r}, 0.0, 0.0, {float(np.sin(yaw / 2))!r}]\n" + SCARA_CONVEYOR))
    R0 = tool_rotation(lay)
    np.testing.assert_allclose(R0[:2, :2], [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]], atol=1e-15)


def test_a_scara_tool_turning_about_a_tilted_arc_axis_is_refused(write):
    s = float(np.sqrt(0.5))
    arc = SCARA[: SCARA.index("[conveyor]")] + (f'[conveyor]\npath = "arc"\ncentre = [0.45, 0.0, 0.25]\naxis = [{s!r}, 0.0, {s!r}]\n'
                                                'start = [0.0, 1.0, 0.0]\nradius = 0.05\nspeed = 0.3\n') + SCARA[SCARA.index("[ik]"):]
    _refused(write("tilt.toml", arc), "conveyor.tool_turns", "would turn its axis along [0.0, 0.0, 1.0], which no joint turns")
    lay = dtl_jax.load_layout(write("fixed.toml", arc.replace("speed = 0.3\n", "speed = 0.3\ntool_turns = false\n")))
    assert lay.conveyor.tool_turns is False


# D6 -------------------------------------------------------------------------------------------

PLANAR = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
URDF_ARM = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="q1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-0.5" upper="3.6" effort="0.5" velocity="0.8"/></joint>
  <joint name="q2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/>{q2}</joint>
  <joint name="tipj" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="1 0 0"/></joint>
</robot>
"""
Q2_LIMIT = '<limit lower="0" upper="2.5" effort="0.2" velocity="1.0"/>'


def _urdf_layout(write, q2, name):
    write(f"{name}.urdf", URDF_ARM.format(q2=q2))
    return write(f"{name}.toml", LAYOUT.format(mjcf="", task='["x", "y"]', ones=[1.0, 1.0], conveyor=LINE.format(offset=1.3))
                 .replace('mjcf = ""\nsite = "tool"', f'urdf = "{name}.urdf"\ntcp = {{ body = "tip" }}'))


@pytest.mark.parametrize("coupling, words", [
    ('<equality><joint joint1="q1" joint2="q2" polycoef="0 1 0 0 0"/></equality>', "<equality><joint> on 'q1', 'q2' constrains the arm"),
    ('<equality><weld name="w" body1="link2"/></equality>', "<equality><weld name='w'> on 'link2', 'world' constrains the arm"),
    ('<tendon><fixed name="t" limited="true" range="0 0.1"><joint joint="q1" coef="1"/><joint joint="q2" coef="1"/></fixed></tendon>',
     "<tendon> 't' has a range, which couples the joints it spans"),
], ids=["joint-equality", "weld", "tendon-range"])
def test_joint_couplings_in_an_mjcf_are_refused(write, coupling, words):
    """They were ignored: the GTL and DTL were the free arm's."""
    write("c.xml", PLANAR.replace("</worldbody>", "</worldbody>\n  " + coupling))
    _refused(_layout(write, "c.xml"), "robot.mjcf", "c.xml: " + words)
    # Inactive, MuJoCo ignores it too: it loads.
    if "equality" in coupling:
        write("i.xml", PLANAR.replace("</worldbody>", "</worldbody>\n  " + coupling.replace("/></equality>", ' active="false"/></equality>')))
        assert dtl_jax.load_layout(_layout(write, "i.xml", name="i.toml")).n == 2


def test_an_arm_with_a_coupled_gripper_hears_of_the_joint_count_first(write):
    """A Menagerie arm with a gripper: two finger slides coupled by an <equality> on link2. The
    coupling refusal came first (fix it, and the joint count refused the file next); the joint
    count is the one to fix (dropping the gripper drops its <equality> too)."""
    old = '<site name="tool" pos="1 0 0"/>'
    assert old in PLANAR
    fingers = "".join(f'<body name="f{i}"><joint name="f{i}" type="slide" axis="0 1 0" range="0 0.04"/>'
                      f'<inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/></body>' for i in (1, 2))
    xml = PLANAR.replace(old, old + fingers).replace("</worldbody>", '</worldbody>\n  <equality><joint joint1="f1" joint2="f2"/></equality>')
    write("g.xml", xml)
    msg = _refused(_layout(write, "g.xml"), "robot.task", "task has 2 coordinates but the robot has 4 joints")
    assert "equality" not in msg


def test_a_urdf_mimic_is_refused(write):
    _refused(_urdf_layout(write, Q2_LIMIT + '<mimic joint="q1" multiplier="1" offset="0"/>', "mimic"), "robot.urdf",
             "mimic.urdf: joint 'q2': <mimic joint='q1'> couples it to another joint")


def test_a_urdf_revolute_joint_without_limit_is_refused(write):
    """The URDF spec requires it; it was taken as continuous."""
    msg = _refused(_urdf_layout(write, "", "nolimit"), "robot.urdf", "joint 'q2': a revolute joint needs <limit lower=... upper=...>")
    assert 'type="continuous" for a hinge without range' in msg
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lay = dtl_jax.load_layout(_urdf_layout(write, Q2_LIMIT, "ok"))
    assert lay.robot.q_upper[1] == 2.5


# D8 -------------------------------------------------------------------------------------------


def _actuated(write, name, acts, xml=PLANAR):
    """The planar 2R MJCF ``xml`` with the <actuator> element ``acts``, written as NAME.xml, and
    the text of a layout for it that states no torque limits (they come from the file)."""
    write(f"{name}.xml", xml.replace("</worldbody>", "</worldbody>\n  " + acts))
    return _layout(write, f"{name}.xml").read_text().replace("torque = [1.0, 1.0]\n", "")


def test_motors_on_one_joint_add_and_actuatorfrcrange_clamps_the_sum(write):
    """MuJoCo: actuator forces on a joint add; the joint's actuatorfrcrange clamps the total. Two
    motors of forcerange +-1 (gear 1 and 0.5) on q1 give 1.5 N m, not the smaller 0.5."""
    acts = ('<actuator><motor name="m1" joint="q1" forcerange="-1 1"/><motor name="m2" joint="q1" gear="0.5" forcerange="-1 1"/>'
            '<motor name="m3" joint="q2" forcerange="-1 1"/></actuator>')
    lay = dtl_jax.load_layout(write("two.toml", _actuated(write, "two", acts)))
    np.testing.assert_allclose(lay.torque, (1.5, 1.0), rtol=1e-15)
    assert dict(lay.limit_sources)["torque"] == ("MJCF actuators 'm1' + 'm2' forcerange x gear, summed", "MJCF actuator 'm3' forcerange x gear")
    # A joint actuatorfrcrange of +-1.2 clamps q1's sum; one motor without a force range makes
    # the sum unbounded, so that q2's bound is its actuatorfrcrange alone.
    xml = PLANAR.replace('range="-0.5235987755982988 3.665191429188092"', 'range="-0.5235987755982988 3.665191429188092" actuatorfrcrange="-1.2 1.2"')
    xml = xml.replace('range="0 2.5132741228718345"', 'range="0 2.5132741228718345" actuatorfrcrange="-0.7 0.7"')
    text = _actuated(write, "clamp", acts.replace("</actuator>", '<motor name="m4" joint="q2"/></actuator>'), xml)
    lay = dtl_jax.load_layout(write("clamp.toml", text))
    np.testing.assert_allclose(lay.torque, (1.2, 0.7), rtol=1e-15)
    assert dict(lay.limit_sources)["torque"] == ("MJCF joint actuatorfrcrange",) * 2


def _saturated_joint_forces(write, name, xml):
    """MuJoCo's joint actuator forces (qfrc_actuator) at every control +1e6, then -1e6."""
    m = mujoco.MjModel.from_xml_path(str(write(name, xml)))
    d = mujoco.MjData(m)
    out = []
    for sign in (1, -1):
        d.ctrl[:] = sign * 1e6
        mujoco.mj_forward(m, d)
        out.append(d.qfrc_actuator.copy())
    return np.abs(out).max(axis=0)


def test_tendon_site_and_disabled_actuators_count_as_mujoco_applies_them(write):
    """Joint motors of +-1 N m on q1 and q2, and (a) a motor of +-2 on a fixed tendon q1 + 0 q2:
    MuJoCo applies up to 3 N m on q1 (mj_forward at saturated controls), which was taken as the
    motor's 1 N m; the tendon is a joint actuator of gear x coefficient. (b) q1's
    actuatorfrcrange +-1.5 clamps that. (c) A tendon q1 + 0.5 q2 couples the joints (the torques
    it gives them are not independent: no per-joint bound) and a site transmission reaches
    every joint: those state none, and the layout error says why. (d) A motor in a group that
    actuatorgroupdisable turns off applies nothing; actuation disabled: no joint is bounded."""
    motors = '<motor name="m1" joint="q1" forcerange="-1 1"/><motor name="m2" joint="q2" forcerange="-1 1"/>'

    def tendon(coef2, xml=PLANAR):
        acts = (f'<tendon><fixed name="t"><joint joint="q1" coef="1"/><joint joint="q2" coef="{coef2}"/></fixed></tendon>'
                f'<actuator>{motors}<motor name="mt" tendon="t" forcerange="-2 2"/></actuator>')
        return acts, xml.replace("</worldbody>", "</worldbody>" + acts)

    acts, xml = tendon(0)
    np.testing.assert_allclose(_saturated_joint_forces(write, "a_c.xml", xml), (3.0, 1.0), rtol=1e-12)
    lay = dtl_jax.load_layout(write("a.toml", _actuated(write, "a", acts)))
    assert lay.torque == (3.0, 1.0) and dict(lay.limit_sources)["torque"][0] == "MJCF actuators 'm1' + 'mt' forcerange x gear, summed"
    clamped = PLANAR.replace('range="-0.5235987755982988 3.665191429188092"', 'range="-0.5235987755982988 3.665191429188092" actuatorfrcrange="-1.5 1.5"')
    acts, xml = tendon(0, clamped)
    np.testing.assert_allclose(_saturated_joint_forces(write, "b_c.xml", xml), (1.5, 1.0), rtol=1e-12)
    assert dtl_jax.load_layout(write("b.toml", _actuated(write, "b", acts, clamped))).torque == (1.5, 1.0)
    acts, _ = tendon(0.5)
    text = _actuated(write, "c", acts)
    _refused(write("c.toml", text), "limits.torque", "states none for joints ['q1', 'q2'] (q1: actuator 'mt' couples it with other joints through a tendon")
    lay = dtl_jax.load_layout(write("given.toml", text.replace("[limits]\n", "[limits]\ntorque = [3.0, 1.0]\n")))
    assert lay.torque == (3.0, 1.0) and dict(lay.limit_sources)["torque"] == ("layout", "layout")
    site = PLANAR.replace('<site name="tool" pos="1 0 0"/>', '<site name="tool" pos="1 0 0"/><site name="push" pos="0.5 0 0"/>')
    text = _actuated(write, "site", f'<actuator>{motors}<general name="ms" site="push" gear="1 0 0 0 0 0" forcerange="-1 1" forcelimited="true"/></actuator>', site)
    _refused(write("site.toml", text), "limits.torque", "states none for joints ['q1', 'q2'] (q1: actuator 'ms' couples it with other joints through a site")
    off = PLANAR.replace("<worldbody>", '<option actuatorgroupdisable="3"/>\n  <worldbody>', 1)
    acts = f'<actuator>{motors}<motor name="m3" joint="q1" group="3" forcerange="-1 1"/></actuator>'
    np.testing.assert_allclose(_saturated_joint_forces(write, "d_c.xml", off.replace("</worldbody>", "</worldbody>" + acts)), (1.0, 1.0), rtol=1e-12)
    assert dtl_jax.load_layout(write("d.toml", _actuated(write, "d", acts, off))).torque == (1.0, 1.0)
    none = PLANAR.replace("<worldbody>", '<option><flag actuation="disable"/></option>\n  <worldbody>', 1)
    _refused(write("e.toml", _actuated(write, "e", f"<actuator>{motors}</actuator>", none)), "limits.torque", "(q1: the file disables actuation")


def test_a_plain_motor_is_bounded_by_its_ctrlrange_as_mujoco_clamps_it(write):
    """A motor without forcerange whose ctrlrange is clamped gives at most gear x gain x ctrl; it
    was taken as unbounded (the layout had to restate it). A position servo's force depends on the
    state, so its ctrlrange bounds nothing; nor does a ctrlrange that clampctrl="disable" lifts.
    Each bound read is checked against the torque MuJoCo C applies at controls of +-1e6."""
    acts = ('<actuator><motor name="m1" joint="q1" gear="50" ctrlrange="-1 2"/>'
            '<motor name="m2" jointinparent="q2" gear="-20" ctrlrange="-1 1" forcerange="-0.5 0.5"/></actuator>')
    lay = dtl_jax.load_layout(write("motor.toml", _actuated(write, "motor", acts)))
    # q1: 50 x min(|-1|, |2|) = 50 N m (ctrlrange); q2: 20 x 0.5 = 10 (forcerange is tighter).
    np.testing.assert_allclose(lay.torque, (50.0, 10.0), rtol=1e-15)
    assert dict(lay.limit_sources)["torque"] == ("MJCF actuator 'm1' ctrlrange x gain x gear", "MJCF actuator 'm2' forcerange x gear")
    m = lay.robot.mj_model
    # MuJoCo clamps the force to [-50, 100] on q1: the symmetric bound is the smaller end.
    d = mujoco.MjData(m)
    for j, want in enumerate((50.0, 10.0)):
        ends = []
        for sign in (1.0, -1.0):
            d.ctrl[:] = sign * 1e6
            mujoco.mj_forward(m, d)
            ends.append(abs(d.qfrc_actuator[j]))
        assert min(ends) == want, (j, ends)
    # A servo: at the clamped control its force still grows with the position error.
    servo_text = _actuated(write, "servo", '<actuator><position name="p1" joint="q1" kp="10" ctrlrange="-1 1"/><motor name="m2" joint="q2" ctrlrange="-1 1"/></actuator>')
    servo = mujoco.MjModel.from_xml_path(str(write("servo_c.xml", PLANAR.replace("</worldbody>", '</worldbody><actuator><position joint="q1" kp="10" ctrlrange="-1 1"/></actuator>'))))
    d = mujoco.MjData(servo)
    forces = []
    for q in (0.0, -0.5):
        d.qpos[0], d.ctrl[0] = q, 1e6
        mujoco.mj_forward(servo, d)
        forces.append(d.qfrc_actuator[0])
    np.testing.assert_allclose(forces, (10.0, 15.0), rtol=1e-12)
    _refused(write("servo.toml", servo_text), "limits.torque", "states none for joints ['q1']:")
    # clampctrl disabled: MuJoCo applies any control, so only m2's forcerange bounds anything.
    free = _actuated(write, "free", acts, PLANAR.replace("<worldbody>", '<option><flag clampctrl="disable"/></option>\n  <worldbody>', 1))
    _refused(write("free.toml", free), "limits.torque", "states none for joints ['q1']:")


# Minor ----------------------------------------------------------------------------------------


def test_a_direction_within_the_unit_tolerance_is_normalised(write):
    """[1.0000009, 0, 0] passed |b| = 1 within 1e-6 as given: lam came out 9e-7 off metres."""
    lay = dtl_jax.load_layout(_edit(write, PAPER, "direction = [1.0, 0.0, 0.0]", "direction = [1.0000009, 0.0, 0.0]"))
    assert lay.conveyor.direction == (1.0, 0.0, 0.0)
    assert dtl_jax.load_layout(dtl_jax.save_layout(lay, lay.source.parent / "saved.toml")).conveyor == lay.conveyor


def test_an_absurd_payload_is_refused_naming_the_key(write):
    """mass 1e300 gave MuJoCo's singular-inertia warning, then an unrelated error."""
    _refused(_edit(write, PAPER, 'task = ["x", "y"]', 'task = ["x", "y"]\npayload = { mass = 1e300 }'), "robot.payload.mass", "must be at most 1e+06 kg, got 1e+300 kg")
    _refused(_edit(write, PAPER, 'task = ["x", "y"]', 'task = ["x", "y"]\npayload = { mass = 1.0, com = [1e200, 0.0, 0.0] }'), "robot.payload.com",
             "must be at most 1000 m from the site, got |com| = 1e+200 m")


# Found by a bad-input review on 2026-12-17 --------------------------------------------------

#: The paper's arm with one attribute to replace per case (MuJoCo reads "nan" and "inf" with a
#: warning only).
NAN_ARM = """<mujoco>
  <compiler angle="radian"/>
  <option gravity="{gravity}"/>
  <worldbody>
    <body name="link1">
      <joint name="q1" type="hinge" axis="0 0 1" range="-0.5 3.6"/>
      <inertial pos="{ipos}" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
      <body name="link2" pos="{pos}">
        <joint name="q2" type="hinge" axis="{axis}" range="{range}" armature="{armature}"/>
        <inertial pos="0.5 0 0" mass="{mass}" diaginertia="1e-10 1e-10 1e-10"/>
        <site name="tool" pos="{site}"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
NAN_DEFAULTS = dict(gravity="0 0 -9.81", ipos="0.5 0 0", pos="1 0 0", axis="0 0 1", range="0 2.5", armature="0", mass="1", site="1 0 0")


@pytest.mark.parametrize(
    "attr, value, words",
    [
        # Each gave a number (range: q2 silently unlimited, another GTL; armature: as if 0;
        # inertial pos: as if 0, MuJoCo's "not given"; gravity: an empty DTL blamed on a limit)
        # or "SVD did not converge", naming nothing.
        ("range", "0 nan", "joint 'q2': range is [0.0, nan]; expected finite numbers"),
        ("armature", "nan", "joint 'q2': armature is nan"),
        ("ipos", "nan 0 0", "body 'link1': inertial pos is [nan, 0.0, 0.0]"),
        ("gravity", "0 nan -9.81", "<option gravity> is [0.0, nan, -9.81]"),
        ("pos", "nan 0 0", "body 'link2': pos is [nan, 0.0, 0.0]"),
        ("mass", "inf", "body 'link2': mass is inf"),
        ("axis", "0 nan 1", "joint 'q2': axis is"),
        ("site", "nan 0 0", "site 'tool': pos is [nan, 0.0, 0.0]"),
    ],
)
def test_nan_or_inf_in_the_robot_file_is_refused_naming_the_element(write, tmp_path, monkeypatch, attr, value, words):
    monkeypatch.chdir(tmp_path)  # MuJoCo's warning of the NaN goes to MUJOCO_LOG.TXT here
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write(f"{attr}.xml", NAN_ARM.format(**dict(NAN_DEFAULTS, **{attr: value})))
        _refused(_layout(write, f"{attr}.xml"), "robot.mjcf", f"{attr}.xml: {words}")


def test_an_infinite_joint_range_side_still_means_unbounded(write):
    """range="0 inf": no upper bound (MuJoCo keeps the joint limited with an infinite side), as
    before; only NaN is refused. The GTL is then the unlimited arm's at d = 1.3 m (q2 > 0
    reaches the whole annulus chord: -1.5198684 to 1.5198684, the same as with [0, 2.5] there)."""
    write("inf.xml", NAN_ARM.format(**dict(NAN_DEFAULTS, range="0 inf")))
    path = _layout(write, "inf.xml")
    path.write_text(path.read_text() + "[ik]\nseed = [0.5, 1.5]\n")  # the default seed, q2 = 0, is singular
    lay = dtl_jax.load_layout(path)
    assert lay.robot.q_upper[1] == np.inf
    (a, b), = dtl_jax.geometric_tracking_line(lay)
    assert a == pytest.approx(-1.5198684159, abs=1e-9) and b == pytest.approx(1.5198684159, abs=1e-9)


@pytest.mark.parametrize(
    "text, key, words",
    [
        # A TOML integer beyond float's range: an OverflowError traceback, before.
        ("offset = 1" + "0" * 400, "conveyor.offset", "expected a finite number"),
        # Arrays nested 5000 deep: tomllib's RecursionError traceback, before.
        ("offset = " + "[" * 5000 + "]" * 5000, "file", "nested too deep"),
    ],
    ids=["integer-1e400", "nested-5000"],
)
def test_unusable_toml_numbers_and_nesting_are_layout_errors(write, text, key, words):
    path = write("bad.toml", (LAYOUTS / "paper_2link.toml").read_text().replace("offset = 1.3", text).replace('"robots/', f'"{(LAYOUTS / "robots").as_posix()}/'))
    _refused(path, key, words)


def test_a_robot_path_with_a_nul_byte_is_a_layout_error(write):
    """"embedded null byte", naming nothing, before."""
    path = _layout(write, "robots/plan\\u0000ar.xml")
    _refused(path, "robot.mjcf", "expected a file path, got 'robots/plan\\x00ar.xml'")
