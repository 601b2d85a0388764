"""Robot files as users have them: URDF (and xacro) of the paper arm against its MJCF, a TCP on a
link behind a fixed joint, package:// meshes, a Menagerie-style MJCF (default classes, missing
meshes, armature, actuators with forcerange and gear) with a tcp, limits read from each file, and
each bad case as one LayoutError line naming the key."""

import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import dtl_jax
from conftest import LAYOUTS
from dtl_jax import robot as R
from dtl_jax.robot import RobotLoadError, build_robot
from dtl_jax.robotfile import GeometryWarning

#: Two compiled models of the same rigid bodies (MuJoCo's URDF and MJCF compilers) in float64:
#: agreement to rounding.
TOL = 1e-12

# The paper's arm (layouts/robots/planar_2r.xml) as ROS would describe it: a base link, the tool
# link behind a fixed joint (rotated, so that the tcp's frame matters), velocity and effort
# limits (the paper's), meshes behind package:// URIs.
URDF = """<?xml version="1.0"?>
<robot name="planar_2r">
  <link name="base_link"/>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-10" ixy="0" ixz="0" iyy="1e-10" iyz="0" izz="1e-10"/></inertial>
    <visual><geometry><mesh filename="package://planar_2r_description/meshes/link1.dae"/></geometry></visual>
    <collision><geometry><mesh filename="package://planar_2r_description/meshes/link1.stl"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-10" ixy="0" ixz="0" iyy="1e-10" iyz="0" izz="1e-10"/></inertial>
    <visual><geometry><mesh filename="meshes/link2.stl"/></geometry></visual>
  </link>
  <link name="tool0"/>
  <joint name="q1" type="revolute"><parent link="base_link"/><child link="link1"/><axis xyz="0 0 1"/>
    <limit lower="-0.5235987755982988" upper="3.665191429188092" velocity="0.8" effort="0.5"/></joint>
  <joint name="q2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="2.5132741228718345" velocity="1.0" effort="0.2"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool0"/><origin xyz="0.8 0 0" rpy="0 0 0.7"/></joint>
</robot>
"""

XACRO = """<?xml version="1.0"?>
<robot name="planar_2r" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="l1" default="2.0"/>
  <xacro:property name="l1" value="$(arg l1)"/>
  <xacro:macro name="arm_link" params="name">
    <link name="${name}">
      <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-10" ixy="0" ixz="0" iyy="1e-10" iyz="0" izz="1e-10"/></inertial>
    </link>
  </xacro:macro>
  <link name="base_link"/>
  <xacro:arm_link name="link1"/>
  <xacro:arm_link name="link2"/>
  <link name="tool0"/>
  <joint name="q1" type="revolute"><parent link="base_link"/><child link="link1"/><axis xyz="0 0 1"/>
    <limit lower="-0.5235987755982988" upper="3.665191429188092" velocity="0.8" effort="0.5"/></joint>
  <joint name="q2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="${l1} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="2.5132741228718345" velocity="1.0" effort="0.2"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool0"/><origin xyz="0.8 0 0" rpy="0 0 0.7"/></joint>
</robot>
"""

LAYOUT = """
name = "urdf-2link"
[robot]
{robot}
task = ["x", "y"]
[limits]
{limits}
[conveyor]
origin = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
offset = 1.3
speed = 0.7
[ik]
seed = [0.7, 1.7]
"""
# The tool link sits 0.8 m along link2 rotated by 0.7 rad: the tcp 0.2 m along that frame's
# x-axis turned back by -0.7 rad is the MJCF's site, 1 m along link2.
PAPER_LIMITS = "velocity = [0.8, 1.0]\nacceleration = [1.8, 1.6]\ntorque = [0.5, 0.2]"


def _tcp_exact():
    a = -0.7
    pos = [float(0.2 * np.cos(0.7)), float(-0.2 * np.sin(0.7))]
    c, s = float(np.cos(a / 2)), float(np.sin(a / 2))
    return f'tcp = {{ body = "tool0", pos = [{pos[0]!r}, {pos[1]!r}, 0.0], quat = [{c!r}, 0.0, 0.0, {s!r}] }}'


@pytest.fixture
def files(tmp_path):
    (tmp_path / "arm.urdf").write_text(URDF)
    (tmp_path / "arm.urdf.xacro").write_text(XACRO)

    def layout(robot, limits=PAPER_LIMITS, name="l.toml"):
        p = tmp_path / name
        p.write_text(LAYOUT.format(robot=robot, limits=limits))
        return p

    return layout


def _paper():
    return dtl_jax.load_layout(LAYOUTS / "paper_2link.toml").with_speed(0.7)


def test_urdf_with_a_tcp_behind_a_fixed_joint_is_the_mjcf_arm(files):
    """Same M, bias, site pose and Jacobian at random q, and the same GTL and DTL, as the MJCF."""
    with pytest.warns(GeometryWarning, match="3 mesh reference"):
        lay = dtl_jax.load_layout(files(f'urdf = "arm.urdf"\n{_tcp_exact()}'))
    ref = _paper()
    a, b = lay.robot, ref.robot
    assert a.joint_names == b.joint_names and a.fmt == "urdf"
    np.testing.assert_allclose(a.q_lower, b.q_lower, atol=1e-15)
    rng = np.random.default_rng(0)
    qs, qds = jnp.asarray(rng.uniform(-2, 2, (12, 2))), jnp.asarray(rng.uniform(-2, 2, (12, 2)))
    for robot_a, robot_b in ((a, b),):
        pa = jax.vmap(lambda q: R.site_pose_and_jacobian(robot_a, q))(qs)
        pb = jax.vmap(lambda q: R.site_pose_and_jacobian(robot_b, q))(qs)
        np.testing.assert_allclose(pa[0], pb[0], atol=TOL)  # the tcp is the site, to rounding
        np.testing.assert_allclose(pa[2], pb[2], atol=TOL)
        da = jax.vmap(lambda q, qd: R.dynamics(robot_a, q, qd))(qs, qds)
        db = jax.vmap(lambda q, qd: R.dynamics(robot_b, q, qd))(qs, qds)
        for x, y in zip(da, db):
            np.testing.assert_allclose(x, y, atol=TOL)
    assert lay.robot.mj_model.nbody == 5  # world, base_link, link1, link2, tool0: nothing fused
    gtl, dtl = dtl_jax.geometric_tracking_line(lay), dtl_jax.dynamic_tracking_line(lay)
    np.testing.assert_allclose(gtl, dtl_jax.geometric_tracking_line(ref), atol=1e-9)
    np.testing.assert_allclose(dtl, dtl_jax.dynamic_tracking_line(ref), atol=1e-9)


def test_limits_come_from_the_urdf_unless_the_layout_gives_them(files):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        lay = dtl_jax.load_layout(files(f'urdf = "arm.urdf"\n{_tcp_exact()}', limits="acceleration = [1.8, 1.6]"))
        assert lay.velocity == (0.8, 1.0) and lay.torque == (0.5, 0.2)
        src = dict(lay.limit_sources)
        assert src["velocity"] == ("URDF <limit velocity>",) * 2 and src["torque"] == ("URDF <limit effort>",) * 2
        assert src["acceleration"] == ("layout", "layout")
        over = dtl_jax.load_layout(files(f'urdf = "arm.urdf"\n{_tcp_exact()}', limits="acceleration = [1.8, 1.6]\ntorque = [0.4, 0.1]", name="o.toml"))
        assert over.torque == (0.4, 0.1) and dict(over.limit_sources)["torque"] == ("layout", "layout") and over.velocity == (0.8, 1.0)
        # Saved, the file's limits stay in the file: the layout loads back equal.
        saved = dtl_jax.save_layout(lay, lay.source.parent / "saved.toml")
        assert "velocity" not in saved.read_text() and dtl_jax.load_layout(saved) == dataclasses_replace_source(lay, saved)
        # JSON metadata names each source.
        from dtl_jax._io import metadata

        assert metadata(lay)["limit_sources"]["torque"] == ["URDF <limit effort>"] * 2
    with pytest.raises(dtl_jax.LayoutError, match="limits.acceleration"):
        dtl_jax.load_layout(files(f'urdf = "arm.urdf"\n{_tcp_exact()}', limits="", name="none.toml"))


def dataclasses_replace_source(lay, path):
    import dataclasses

    return dataclasses.replace(lay, source=path)


def test_xacro_is_expanded_with_the_layouts_arguments(files):
    lay = dtl_jax.load_layout(files(f'urdf = "arm.urdf.xacro"\nxacro_args = {{ l1 = "1.0" }}\n{_tcp_exact()}'))
    ref = _paper()
    q, qd = jnp.asarray([0.3, 1.1]), jnp.asarray([-0.4, 0.9])
    np.testing.assert_allclose(R.site_pose(lay.robot, q)[0], R.site_pose(ref.robot, q)[0], atol=TOL)
    np.testing.assert_allclose(R.site_jacobian(lay.robot, q), R.site_jacobian(ref.robot, q), atol=TOL)
    for x, y in zip(R.dynamics(lay.robot, q, qd), R.dynamics(ref.robot, q, qd)):
        np.testing.assert_allclose(x, y, atol=TOL)
    np.testing.assert_allclose(dtl_jax.dynamic_tracking_line(lay), dtl_jax.dynamic_tracking_line(ref), atol=1e-9)
    # The default l1 = 2 m: another arm.
    other = dtl_jax.load_layout(files(f'urdf = "arm.urdf.xacro"\n{_tcp_exact()}', name="d.toml"))
    assert abs(float(R.site_pose(other.robot, jnp.zeros(2))[0][0]) - 3.0) < TOL


MENAGERIE = """
<mujoco model="menagerie-style 2R">
  <compiler angle="radian" meshdir="assets" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <default>
    <default class="arm">
      <joint axis="0 0 1" armature="0.05" damping="1" actuatorfrcrange="-0.9 0.9"/>
      <general gaintype="fixed" biastype="affine" gainprm="100" biasprm="0 -100 -10" forcerange="-0.25 0.5"/>
      <default class="visual"><geom type="mesh" contype="0" conaffinity="0" group="2"/></default>
    </default>
  </default>
  <asset>
    <mesh name="link1" file="link1.obj"/>
    <mesh name="link2" file="link2.obj"/>
  </asset>
  <worldbody>
    <body name="link1" childclass="arm">
      <joint name="q1" range="-0.5235987755982988 3.665191429188092"/>
      <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
      <geom class="visual" mesh="link1"/>
      <body name="link2" pos="1 0 0">
        <joint name="q2" range="0 2.5132741228718345"/>
        <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
        <geom class="visual" mesh="link2"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general class="arm" name="a1" joint="q1" gear="2"/>
    <general class="arm" name="a2" joint="q2" gear="0.8"/>
  </actuator>
</mujoco>
"""


def test_a_menagerie_style_mjcf_without_its_assets_and_with_a_tcp(files, tmp_path):
    (tmp_path / "menagerie.xml").write_text(MENAGERIE)
    with pytest.warns(GeometryWarning, match="2 missing mesh file"):
        lay = dtl_jax.load_layout(files('mjcf = "menagerie.xml"\ntcp = { body = "link2", pos = [1.0, 0.0, 0.0] }', limits="velocity = [0.8, 1.0]\nacceleration = [1.8, 1.6]"))
    m = lay.robot.mj_model
    assert np.all(m.dof_armature == 0.05) and m.ngeom == 0
    # Torque limits from the file: q1 min(0.9, 2 * 0.25) = 0.5 (the actuator); q2 min(0.9, 0.8 * 0.25) = 0.2.
    np.testing.assert_allclose(lay.torque, (0.5, 0.2), rtol=1e-15)
    assert dict(lay.limit_sources)["torque"] == ("MJCF actuator 'a1' forcerange x gear", "MJCF actuator 'a2' forcerange x gear")
    # A tighter joint actuatorfrcrange wins where it is the smaller: q1 min(0.3, 0.5), q2 min(0.3, 0.2).
    (tmp_path / "frc.xml").write_text(MENAGERIE.replace('actuatorfrcrange="-0.9 0.9"', 'actuatorfrcrange="-0.3 0.3"'))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        frc = dtl_jax.load_layout(files('mjcf = "frc.xml"\ntcp = { body = "link2", pos = [1.0, 0.0, 0.0] }', limits="velocity = [0.8, 1.0]\nacceleration = [1.8, 1.6]", name="frc.toml"))
    np.testing.assert_allclose(frc.torque, (0.3, 0.2), rtol=1e-15)
    assert dict(frc.limit_sources)["torque"] == ("MJCF joint actuatorfrcrange", "MJCF actuator 'a2' forcerange x gear")
    # Dynamics against MuJoCo C on the same compiled model (armature in M).
    d = mujoco.MjData(m)
    q, qd = np.array([0.4, 1.2]), np.array([0.3, -0.7])
    d.qpos[:], d.qvel[:] = q, qd
    mujoco.mj_forward(m, d)
    Mc = np.zeros((2, 2))
    mujoco.mj_fullM(m, d, Mc)
    M, bias, _ = R.dynamics(lay.robot, jnp.asarray(q), jnp.asarray(qd))
    np.testing.assert_allclose(M, Mc, atol=TOL)
    np.testing.assert_allclose(bias, d.qfrc_bias, atol=TOL)
    # The tcp is where the paper arm's site is: the same pose.
    np.testing.assert_allclose(R.site_pose(lay.robot, jnp.asarray(q))[0], R.site_pose(_paper().robot, jnp.asarray(q))[0], atol=TOL)


def test_a_body_whose_inertia_would_come_from_missing_meshes_is_named(files, tmp_path):
    (tmp_path / "geo.xml").write_text(MENAGERIE.replace('      <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 1e-10 1e-10"/>\n        <geom class="visual" mesh="link2"/>',
                                                        '      <geom class="visual" mesh="link2"/>'))
    with pytest.raises(dtl_jax.LayoutError, match="inertia of body 'link2' would come from them"):
        dtl_jax.load_layout(files('mjcf = "geo.xml"\ntcp = { body = "link2" }', limits=PAPER_LIMITS))


def test_continuous_urdf_joints_are_unlimited_hinges_without_warnings(files, tmp_path):
    (tmp_path / "cont.urdf").write_text(URDF.replace('type="revolute"><parent link="base_link"', 'type="continuous"><parent link="base_link"'))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning from the seed or the ranges
        warnings.filterwarnings("ignore", category=GeometryWarning)
        lay = dtl_jax.load_layout(files(f'urdf = "cont.urdf"\n{_tcp_exact()}', name="c.toml"))
        assert np.isinf(lay.robot.q_lower[0]) and lay.robot.hinge[0]
        from dtl_jax.speed import seed_of

        assert np.all(np.isfinite(seed_of(dataclasses_replace_seed(lay), lay.robot)))


def dataclasses_replace_seed(lay):
    import dataclasses

    return dataclasses.replace(lay, seed=None)


BAD = [
    ('mjcf = "arm.urdf"\nurdf = "arm.urdf"\nsite = "tool"', "robot.mjcf", "exactly one of robot.mjcf or robot.urdf"),
    ('urdf = "arm.urdf"', "robot.site", "exactly one of robot.site"),
    ('urdf = "arm.urdf"\nsite = "tool"', "robot.site", "a URDF has none: give tcp"),
    ('urdf = "arm.urdf"\ntcp = { body = "flange" }', "robot.tcp", "unknown tcp.body 'flange'"),
    ('urdf = "arm.urdf"\ntcp = { body = "tool0", quat = [1.0, 1.0, 0.0, 0.0] }', "robot.tcp.quat", "unit quaternion"),
    ('urdf = "arm.urdf"\ntcp = { body = "tool0", offset = [0.0, 0.0, 0.0] }', "robot.tcp.offset", "unknown key"),
    ('urdf = "arm.urdf"\nxacro_args = { l1 = "1" }\ntcp = { body = "tool0" }', "robot.xacro_args", "only for a .xacro"),
    ('urdf = "nolink.urdf"\ntcp = { body = "tool0" }', "robot.urdf", "link 'link2' moves (joint 'q2') but neither it nor a link welded to it has an <inertial>"),
    # Each of these named nothing, or the wrong thing, before (or was ignored: the xacro typo).
    ('urdf = "badlimit.urdf"\ntcp = { body = "tool0" }', "robot.urdf", "joint 'q2': <limit velocity='abc'> is not a finite number"),
    ('urdf = "badlower.urdf"\ntcp = { body = "tool0" }', "robot.urdf", "joint 'q1': <limit lower='-x'> is not a finite number"),
    ('urdf = "nochild.urdf"\ntcp = { body = "tool0" }', "robot.urdf", "joint 'q2': its <child link='link9'> is not a <link> of the file; links: ['base_link', 'link1', 'link2', 'tool0']"),
    ('urdf = "inverted.urdf"\ntcp = { body = "tool0" }', "robot.urdf", "joint 'q2': its range [2.5, 0] rad is inverted"),
    # MuJoCo's line number is of the rewritten file (the <visual> lines dropped): it says so.
    ('urdf = "badmass.urdf"\ntcp = { body = "tool0" }', "robot.urdf", "bad format in attribute 'value'; Element 'mass', line 4 (MuJoCo's line numbers count the URDF as dtl_jax passes it on"),
    ('urdf = "arm.urdf.xacro"\nxacro_args = { lx = "1.2" }\ntcp = { body = "tool0" }', "robot.xacro_args", "['lx']: not declared by arm.urdf.xacro (<xacro:arg name=...>); it declares ['l1']"),
]


@pytest.mark.parametrize("robot, key, words", BAD, ids=[b[1] + ":" + b[2][:30] for b in BAD])
def test_bad_robot_files_name_the_key(files, tmp_path, capsys, robot, key, words):
    from dtl_jax import cli

    text = URDF.replace('<link name="link2">\n    <inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-10" ixy="0" ixz="0" iyy="1e-10" iyz="0" izz="1e-10"/></inertial>',
                        '<link name="link2">')
    (tmp_path / "nolink.urdf").write_text(text)
    for name, a, b in [("badlimit", 'velocity="1.0"', 'velocity="abc"'), ("badlower", 'lower="-0.5235987755982988"', 'lower="-x"'),
                       ("nochild", '<child link="link2"/>', '<child link="link9"/>'), ("inverted", 'lower="0" upper="2.5132741228718345"', 'lower="2.5" upper="0"'),
                       ("badmass", '<inertial><origin xyz="0.5 0 0"/><mass value="1"/>', '<inertial><origin xyz="0.5 0 0"/><mass value="abc"/>')]:
        assert a in URDF
        (tmp_path / f"{name}.urdf").write_text(URDF.replace(a, b))
    path = files(robot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        with pytest.raises(dtl_jax.LayoutError) as exc:
            dtl_jax.load_layout(path)
    assert exc.value.key == key, str(exc.value)
    assert words in str(exc.value)
    # The CLI: exit 2, one line naming the file and the key, no traceback.
    assert cli.main(["dtl", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"dtl-jax: error: {path}: {key}: ") and len(err.strip().splitlines()) == 1 and words in err, err


def test_the_cli_says_dropped_geometry_in_one_line_and_bad_files_exit_2(files, tmp_path, capsys):
    import json

    from dtl_jax import cli

    good = files(f'urdf = "arm.urdf"\n{_tcp_exact()}', name="cli.toml")
    assert cli.main(["dtl", str(good), "--no-cache"]) == 0
    out, err = capsys.readouterr()
    assert err.strip().splitlines() == ["dtl-jax: warning: arm.urdf: 3 mesh reference(s) skipped (geometry is not needed for dynamics)"]
    np.testing.assert_allclose(json.loads(out)["dtl"], dtl_jax.dynamic_tracking_line(_paper()), atol=1e-9)
    bad = files('urdf = "arm.urdf"\ntcp = { body = "flange" }', name="bad.toml")
    assert cli.main(["dtl", str(bad)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "robot.tcp: arm.urdf: unknown tcp.body 'flange'" in err and "Traceback" not in err


def test_declared_xacro_args_follow_plain_includes_and_give_up_on_substitutions(tmp_path):
    """The arguments a layout may set: the file's and its plain includes'; unknown (None, so no
    check) behind a ``$(find ...)`` include, which only a ROS install resolves."""
    from dtl_jax.robotfile import declared_xacro_args

    ns = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'
    (tmp_path / "part.xacro").write_text(f'<robot {ns}><xacro:arg name="prefix" default=""/></robot>')
    (tmp_path / "main.urdf.xacro").write_text(f'<robot {ns}><xacro:arg name="l1" default="1"/><xacro:include filename="part.xacro"/></robot>')
    (tmp_path / "ros.urdf.xacro").write_text(f'<robot {ns}><xacro:arg name="l1" default="1"/><xacro:include filename="$(find pkg)/part.xacro"/></robot>')
    assert declared_xacro_args(tmp_path / "main.urdf.xacro") == {"l1", "prefix"}
    assert declared_xacro_args(tmp_path / "ros.urdf.xacro") is None


def test_xacro_args_in_the_older_namespace_or_only_used_and_urdf_transmissions_load(files, tmp_path):
    """What xacro and MuJoCo accept loads: the older ``http://ros.org/wiki/xacro`` namespace, an
    argument used as ``$(arg l1)`` without a declaration (xacro takes the given value), and
    ``<transmission>`` blocks, whose ``<joint>`` elements are not the robot's joints."""
    ref = _paper()
    old_ns = XACRO.replace("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro")
    undeclared = XACRO.replace('  <xacro:arg name="l1" default="2.0"/>\n', "")
    assert old_ns != XACRO and undeclared != XACRO
    for name, text in (("old.urdf.xacro", old_ns), ("undeclared.urdf.xacro", undeclared)):
        (tmp_path / name).write_text(text)
        lay = dtl_jax.load_layout(files(f'urdf = "{name}"\nxacro_args = {{ l1 = "1.0" }}\n{_tcp_exact()}', name=name + ".toml"))
        np.testing.assert_allclose(R.site_pose(lay.robot, jnp.asarray([0.3, 1.1]))[0], R.site_pose(ref.robot, jnp.asarray([0.3, 1.1]))[0], atol=TOL)
    transmission = ('  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>'
                    '<joint name="q1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>'
                    '<actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>\n</robot>')
    (tmp_path / "tr.urdf").write_text(URDF.replace("</robot>", transmission))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        lay = dtl_jax.load_layout(files(f'urdf = "tr.urdf"\n{_tcp_exact()}', name="tr.toml"))
    assert lay.robot.joint_names == ("q1", "q2")


def test_get_robot_refuses_unknown_xacro_args_too(files, tmp_path):
    """From the Python API (no layout): the same check, as a RobotLoadError naming the args."""
    files(f'urdf = "arm.urdf.xacro"\n{_tcp_exact()}')  # writes arm.urdf.xacro
    with pytest.raises(R.RobotLoadError, match=r"xacro_args \['lx'\]: not known to arm.urdf.xacro"):
        R.get_robot(tmp_path / "arm.urdf.xacro", None, ("x", "y"), None, fmt="urdf", tcp=("tool0", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), xacro_args=(("lx", "1.2"),))


Q2_LIMIT = 'lower="0" upper="2.5132741228718345"'


@pytest.mark.parametrize("limit, lower, upper", [('upper="2.5132741228718345"', 0.0, 2.5132741228718345), ('lower="-1.0"', -1.0, 0.0)],
                         ids=["upper-only", "lower-only"])
def test_a_urdf_limit_with_one_bound_takes_the_other_as_0(tmp_path, limit, lower, upper):
    """The URDF spec: a missing lower/upper is 0. MuJoCo took q2 with one bound as unlimited (-inf, inf)."""
    assert Q2_LIMIT in URDF
    (tmp_path / "one.urdf").write_text(URDF.replace(Q2_LIMIT, limit))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        rob = build_robot(tmp_path / "one.urdf", None, ("x", "y"), fmt="urdf", tcp=("tool0", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    assert (rob.q_lower[1], rob.q_upper[1]) == (lower, upper)  # exact: the typed numbers


@pytest.mark.parametrize("limit", ['lower="0" upper="0"', 'upper="0"', 'lower="0.5" upper="0.5"'])
def test_a_urdf_joint_with_lower_equal_to_upper_is_refused(tmp_path, limit):
    """MuJoCo reads lower = upper as no range at all: the locked joint loaded as unlimited."""
    (tmp_path / "eq.urdf").write_text(URDF.replace(Q2_LIMIT, limit))
    with pytest.raises(RobotLoadError, match="joint 'q2': its range .* cannot move: lower = upper.*allowed: lower < upper"):
        build_robot(tmp_path / "eq.urdf", None, ("x", "y"), fmt="urdf", tcp=("tool0", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))


@pytest.mark.parametrize("attrs", ['range="1 1"', 'range="-0.5 -0.5"'])
def test_an_mjcf_joint_with_lower_equal_to_upper_is_refused(tmp_path, attrs):
    """MuJoCo ignores such a range (limited="auto"): the joint loaded as unlimited. (limited="true"
    with range="0 0" MuJoCo refuses itself, naming the joint.)"""
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    old = 'range="0 2.5132741228718345"'
    assert old in xml
    (tmp_path / "eq.xml").write_text(xml.replace(old, attrs))
    with pytest.raises(RobotLoadError, match=r"joint 'q2': its range \[-?[0-9.]+, -?[0-9.]+\] rad cannot move: lower = upper"):
        build_robot(tmp_path / "eq.xml", "tool", ("x", "y"))


def test_the_inverted_range_message_allows_lower_below_upper(tmp_path):
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    (tmp_path / "inv.xml").write_text(xml.replace('range="0 2.5132741228718345"', 'range="2.5 0"'))
    with pytest.raises(RobotLoadError, match="is inverted .*allowed: lower < upper"):
        build_robot(tmp_path / "inv.xml", "tool", ("x", "y"))
