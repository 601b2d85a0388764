"""Layout parsing and validation: every kind of bad file gives a LayoutError naming file and key."""

import dataclasses
import shutil

import pytest

import dtl_jax
from conftest import LAYOUTS

GOOD = """
name = "t"
[robot]
mjcf = "planar_2r.xml"
site = "tool"
task = ["x", "y"]
[limits]
velocity = [0.8, 1.0]
acceleration = [1.8, 1.6]
torque = [0.5, 0.2]
[conveyor]
origin = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
offset = 1.3
speed = 0.4
"""


@pytest.fixture
def write(tmp_path):
    shutil.copy(LAYOUTS / "robots" / "planar_2r.xml", tmp_path / "planar_2r.xml")
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody><body><joint type='hinge'/></body></worldbody>")
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    assert 'range="0 2.5132741228718345"' in xml
    (tmp_path / "inverted.xml").write_text(xml.replace('range="0 2.5132741228718345"', 'range="2.5 0"'))

    def _write(text, name="layout.toml"):
        p = tmp_path / name
        p.write_text(text)
        return p

    return _write


def test_good_layout_loads(write):
    lay = dtl_jax.load_layout(write(GOOD))
    assert lay.name == "t" and lay.n == 2 and lay.task == ("x", "y")
    assert lay.conveyor.offset == 1.3 and lay.conveyor.speed == 0.4
    assert lay.velocity == (0.8, 1.0) and lay.seed is None
    assert lay.mjcf.name == "planar_2r.xml" and lay.mjcf.is_absolute()


def test_a_seed_in_range_after_wrapping_by_2_pi_loads_as_given(write):
    """As the IK wraps it (ik.wrap_to_range): q1 = 0.7 + 2 pi is 0.7 in [-pi / 6, 7 pi / 6]."""
    lay = dtl_jax.load_layout(write(GOOD + "\n[ik]\nseed = [6.983185307179586, 1.7]\n"))
    assert lay.seed == (6.983185307179586, 1.7)


def test_layout_is_immutable_and_with_conveyor_copies(paper_layout):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_layout.name = "x"
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_layout.conveyor.offset = 2.0
    moved = paper_layout.with_conveyor(offset=1.1, speed=0.6)
    assert moved.conveyor.offset == 1.1 and moved.conveyor.speed == 0.6
    assert paper_layout.conveyor.offset == 1.3 and paper_layout.conveyor.speed == 0.4
    assert moved.with_conveyor(offset=1.3, speed=0.4) == paper_layout
    assert hash(moved.with_conveyor(offset=1.3, speed=0.4)) == hash(paper_layout)
    with pytest.raises(dtl_jax.LayoutError, match="conveyor.direction"):
        paper_layout.with_conveyor(direction=[1.0, 1.0, 0.0])
    with pytest.raises(dtl_jax.LayoutError, match="conveyor.height.*unknown"):
        paper_layout.with_conveyor(height=1.0)


BAD = [
    # (what to change in GOOD, key named in the message, words of what is allowed)
    (lambda t: t.replace('name = "t"\n', ""), "name", "missing"),
    (lambda t: t.replace("torque = [0.5, 0.2]\n", ""), "limits.torque", "missing"),
    (lambda t: t.replace("velocity = [0.8, 1.0]", "velocity = [0.8]"), "limits.velocity", "list of 2"),
    (lambda t: t.replace("acceleration = [1.8, 1.6]", "acceleration = [1.8, 0.0]"), "limits.acceleration", "positive"),
    (lambda t: t.replace("torque = [0.5, 0.2]", "torque = [-0.5, 0.2]"), "limits.torque", "positive"),
    (lambda t: t.replace('site = "tool"', 'site = "gripper"'), "robot.site", "unknown site"),
    (lambda t: t.replace("direction = [1.0, 0.0, 0.0]", "direction = [2.0, 0.0, 0.0]"), "conveyor.direction", "unit vector"),
    (lambda t: t.replace("normal = [0.0, 1.0, 0.0]", "normal = [0.6, 0.8, 0.0]"), "conveyor.normal", "perpendicular"),
    (lambda t: t.replace('task = ["x", "y"]', 'task = ["x", "y", "z"]'), "robot.task", "3 coordinates but the robot has 2 joints"),
    (lambda t: t.replace('task = ["x", "y"]', 'task = ["x", "q"]'), "robot.task", "distinct task coordinates"),
    (lambda t: t.replace('mjcf = "planar_2r.xml"', 'mjcf = "broken.xml"'), "robot.mjcf", "could not load"),
    (lambda t: t.replace('mjcf = "planar_2r.xml"', 'mjcf = "nothere.xml"'), "robot.mjcf", "not found"),
    (lambda t: t.replace("speed = 0.4", "speed = 0"), "conveyor.speed", "positive"),
    (lambda t: t.replace("offset = 1.3", 'offset = "far"'), "conveyor.offset", "number"),
    # 1e5 reaches (2 m) of the base at most: float64 spacing at 1e17 m is 16 m.
    (lambda t: t.replace("origin = [0.0, 0.0, 0.0]", "origin = [1e17, 0.0, 0.0]"), "conveyor.origin", "at most 200000 m"),
    (lambda t: t.replace("offset = 1.3", "offset = -2.1e5"), "conveyor.offset", "at most 200000 m"),
    (lambda t: t + "\n[extra]\nx = 1\n", "extra", "unknown key"),
    (lambda t: t.replace("offset = 1.3", "offest = 1.3"), "conveyor.offest", "unknown key"),
    (lambda t: t + '\n[ik]\nseed = [0.1]\n', "ik.seed", "list of 2"),
    # A seed outside the ranges (planar_2r: q2 in [0, 4 pi / 5]) gave an empty GTL, rc 0.
    (lambda t: t + '\n[ik]\nseed = [0.7, -1.7]\n', "ik.seed", "joint q2: -1.7 rad is outside its range [0, 2.51327] rad (also when wrapped by 2 pi)"),
    (lambda t: t + '\n[ik]\nseed = [1e300, 1.7]\n', "ik.seed", "joint q1: 1e+300 rad is beyond +-1e+06 rad"),
    (lambda t: t + '\n[ik]\nseed = [nan, 1.7]\n', "ik.seed", "finite numbers"),
    (lambda t: t.replace("speed = 0.4", "speed = 0.4\norientation = [1.0, 1.0, 0.0, 0.0]"), "conveyor.orientation", "unit quaternion"),
    (lambda t: t.replace("[limits]", "[limits"), "file", "not valid TOML"),
    # A belt along an axis the task does not hold: that motion would go untracked (a GTL
    # beyond reach, vbar = inf, rc 0, before).
    (lambda t: t.replace("direction = [1.0, 0.0, 0.0]", "direction = [0.0, 0.0, 1.0]"), "conveyor.direction", "the belt moves the part along z, which robot.task = ['x', 'y'] does not hold"),
    (lambda t: t.replace('task = ["x", "y"]', 'task = ["y", "rz"]'), "conveyor.direction", "along x, which robot.task = ['y', 'rz'] does not hold"),
    # y free though the joints move it: the offset along y changed nothing (a belt 50 m away had
    # the GTL of one 0.5 m away).
    (lambda t: t.replace('task = ["x", "y"]', 'task = ["x", "rz"]'), "robot.task", "robot.task = ['x', 'rz'] does not hold y, which the joints move"),
    # A payload MuJoCo refuses (A + B < C) is the payload's error, not the robot file's.
    (lambda t: t.replace('task = ["x", "y"]', 'task = ["x", "y"]\npayload = { mass = 1.0, inertia = [1.0, 1.0, 3.0] }'), "robot.payload", "could not add the payload"),
    # A task the joints cannot move (the planar arm has no z): every point was "singular", rc 0.
    (lambda t: t.replace('task = ["x", "y"]', 'task = ["x", "z"]'), "robot.task", "task ['x', 'z']: the joints cannot move these coordinates independently anywhere"),
    # An inverted range, which MuJoCo reads as no range (a GTL of the unlimited arm, rc 0, before).
    (lambda t: t.replace('mjcf = "planar_2r.xml"', 'mjcf = "inverted.xml"'), "robot.mjcf", "joint 'q2': its range [2.5, 0] rad is inverted (lower > upper)"),
]


@pytest.mark.parametrize("change,key,allowed", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_layouts(write, change, key, allowed):
    path = write(change(GOOD))
    with pytest.raises(dtl_jax.LayoutError) as exc:
        dtl_jax.load_layout(path)
    msg = str(exc.value)
    assert msg.startswith(str(path) + ": "), msg
    assert exc.value.key == key, msg
    assert allowed in msg, msg


# A site on <worldbody>, one on a body without a joint (welded to the world), and arm links.
FIXED_SITES = """
<mujoco>
  <worldbody>
    <site name="on_world" pos="1 0 0"/>
    <body name="pedestal"><site name="on_pedestal"/></body>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 0 1"/>
      <geom size="0.1" mass="1"/>
      <body name="l2" pos="1 0 0"><joint name="b" type="hinge" axis="0 0 1"/><geom size="0.1" mass="1"/></body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("end, key", [
    ('site = "on_world"', "robot.site"),
    ('site = "on_pedestal"', "robot.site"),
    ('tcp = { body = "world" }', "robot.tcp"),
    ('tcp = { body = "pedestal" }', "robot.tcp"),
])
def test_end_effector_fixed_to_the_world_is_a_layout_error(write, end, key):
    """An end effector that cannot move (no joint above it) is refused with the key the layout
    used, not an IndexError from the reach bound."""
    write(FIXED_SITES, "fixed.xml")
    path = write(GOOD.replace('mjcf = "planar_2r.xml"', 'mjcf = "fixed.xml"').replace('site = "tool"', end))
    with pytest.raises(dtl_jax.LayoutError) as exc:
        dtl_jax.load_layout(path)
    assert exc.value.key == key and str(exc.value).startswith(f"{path}: {key}: fixed.xml: "), exc.value
    assert "must be on a moving body" in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(dtl_jax.LayoutError, match="cannot be read"):
        dtl_jax.load_layout(tmp_path / "none.toml")
    # A bundled layout's name is not a path: the message says how to load one by name (it
    # listed the names "by name" only, which load_layout does not take).
    with pytest.raises(dtl_jax.LayoutError) as exc:
        dtl_jax.load_layout("paper_2link")
    assert "dtl_jax.bundled_layout(NAME) in Python" in str(exc.value) and "paper_2link_rods" in str(exc.value)
    assert dtl_jax.load_layout(dtl_jax.bundled_layout("paper_2link")).name == "paper-2link"


# The SCARA case runs beside test_properties' SCARA lines, the UR5e's beside test_shipped_robots'
# wrist-singularity line (one worker each: one compile of their 2048-point profile).
GROUPS = {"scara_conveyor.toml": "scara", "ur5e_conveyor.toml": "ur5e"}
SHIPPED = [pytest.param(p, marks=pytest.mark.xdist_group(GROUPS[p.name])) if p.name in GROUPS else p for p in sorted(LAYOUTS.glob("*.toml"))]


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_layouts_load_and_profile_without_nan(path):
    import numpy as np

    lay = dtl_jax.load_layout(path)
    assert lay.source == path
    prof = dtl_jax.speed_profile(lay, np.linspace(*dtl_jax.search_range(lay), 2048))
    assert prof.in_gtl.any()
    for name in ("q", "vbar", "vmin", "eps", "eps_velocity", "eps_acceleration", "eps_torque", "f_lam", "f_lamlam", "h", "g"):
        assert not np.isnan(getattr(prof, name)).any(), name


@pytest.mark.parametrize("name", ["paper_2link.toml", "ur5e_conveyor.toml"])
def test_save_layout_round_trip(name, tmp_path):
    import dataclasses

    lay = dtl_jax.load_layout(LAYOUTS / name)
    changed = lay.with_conveyor(offset=lay.conveyor.offset + 0.1234567890123, speed=0.3333333333333333)
    if name.startswith("ur5e"):  # exercise the optional keys too
        changed = dataclasses.replace(changed, payload=(0.5, (0.0, 0.0, 0.05), (1e-3, 1e-3, 2e-3)), description="with payload")
    out = tmp_path / "sub" / "saved.toml"
    out.parent.mkdir()
    dtl_jax.save_layout(changed, out)
    back = dtl_jax.load_layout(out)
    assert back.source == out != changed.source
    assert back == changed and hash(back) == hash(changed)  # every value exact; where it was read from is not compared
    if name.startswith("paper"):
        assert dtl_jax.dynamic_tracking_line(back) == dtl_jax.dynamic_tracking_line(changed)


def test_a_saved_layout_names_its_robot_relative_within_a_project_else_absolute(tmp_path):
    """A layout saved into a folder beside its robot's (a project's results/ and robots/) names
    the robot relative to itself, so that the project can move; one whose folder shares only
    the file system's root with the robot names it absolutely (a file in /tmp naming a robot of
    the installed package wrote ../../../usr/..., broken as soon as the file moved)."""
    import shutil

    proj = tmp_path / "proj"
    (proj / "robots").mkdir(parents=True)
    shutil.copy(LAYOUTS / "robots" / "planar_2r.xml", proj / "robots")
    shutil.copy(LAYOUTS / "paper_2link.toml", proj)
    lay = dtl_jax.load_layout(proj / "paper_2link.toml")
    out = proj / "results" / "best.toml"
    out.parent.mkdir()
    dtl_jax.save_layout(lay, out)
    assert 'mjcf = "../robots/planar_2r.xml"' in out.read_text()
    moved = tmp_path / "elsewhere" / "proj"
    shutil.copytree(proj, moved)
    assert dtl_jax.load_layout(moved / "results" / "best.toml").mjcf == (moved / "robots" / "planar_2r.xml").resolve()
    # Only the root in common (/proc is never a project): the absolute path.
    assert dtl_jax.layout.layout_dict(lay, relative_to="/proc")["robot"]["mjcf"] == (proj / "robots" / "planar_2r.xml").resolve().as_posix()


def test_a_planar_arm_in_a_tilted_plane_tracks_a_belt_in_that_plane(write, tmp_path):
    """The paper arm turned 30 degrees about x (gravity off, so that the tilt changes nothing
    else), holding x and y: its z follows from them, so a belt along the plane's (0, cos 30,
    sin 30) direction is tracked, with the flat arm's GTL and DTL on the same line of its plane.
    A belt out of that plane (along z) is still refused, and so is the search's pitch."""
    import numpy as np

    c, s = float(np.cos(np.pi / 6)), float(np.sin(np.pi / 6))
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    flat_xml = xml.replace('<option gravity="0 0 -9.81"/>', '<option gravity="0 0 0"/>')
    tilted_xml = flat_xml.replace('<body name="link1">', f'<body name="tilt" euler="{float(np.pi / 6)!r} 0 0"><body name="link1">').replace("  </worldbody>", "  </body></worldbody>")
    (tmp_path / "flat.xml").write_text(flat_xml)
    (tmp_path / "tilted.xml").write_text(tilted_xml)
    along_y = GOOD.replace("direction = [1.0, 0.0, 0.0]", "direction = [0.0, 1.0, 0.0]").replace("normal = [0.0, 1.0, 0.0]", "normal = [1.0, 0.0, 0.0]")
    flat = dtl_jax.load_layout(write(along_y.replace('mjcf = "planar_2r.xml"', 'mjcf = "flat.xml"'), "flat.toml"))
    in_plane = along_y.replace('mjcf = "planar_2r.xml"', 'mjcf = "tilted.xml"').replace("direction = [0.0, 1.0, 0.0]", f"direction = [0.0, {c!r}, {s!r}]")
    tilted = dtl_jax.load_layout(write(in_plane, "tilted.toml"))
    gtl_f, dtl_f = dtl_jax.tracking.tracking_lines(flat)
    gtl_t, dtl_t = dtl_jax.tracking.tracking_lines(tilted)
    assert gtl_f and dtl_f
    np.testing.assert_allclose(gtl_t, gtl_f, atol=1e-9)  # the same arm on the same line of its plane
    np.testing.assert_allclose(dtl_t, dtl_f, atol=1e-9)
    with pytest.raises(dtl_jax.LayoutError, match="does not hold and the arm does not follow"):
        dtl_jax.load_layout(write(in_plane.replace(f"direction = [0.0, {c!r}, {s!r}]", "direction = [0.0, 0.0, 1.0]"), "out.toml"))
    dtl_jax.optimise.placement_objective(tilted, ("offset", "direction"))  # the yaw turns the belt within the plane
    with pytest.raises(ValueError, match="vary: pitch"):
        dtl_jax.optimise.placement_objective(tilted, ("offset", "pitch"))


def test_an_unlimited_joint_may_keep_an_unused_inverted_range(write, tmp_path):
    """limited="false": MuJoCo ignores the range, and so does the check for inverted ones."""
    xml = (LAYOUTS / "robots" / "planar_2r.xml").read_text()
    (tmp_path / "unl.xml").write_text(xml.replace('range="0 2.5132741228718345"', 'limited="false" range="2.5 0"'))
    lay = dtl_jax.load_layout(write(GOOD.replace('mjcf = "planar_2r.xml"', 'mjcf = "unl.xml"'), "unl.toml"))
    assert lay.robot.q_upper[1] == float("inf")


def test_a_robot_file_edited_after_load_is_refused_not_mixed_with_the_old_limits(write, tmp_path):
    """Before: the same Layout computed with the new model (masses 3 kg) and the torque limits its
    robot file stated at load (0.5 N m, not 5)."""
    arm = tmp_path / "planar_2r.xml"
    xml = arm.read_text()
    motors = '<actuator><motor name="m1" joint="q1" forcerange="-{t} {t}"/><motor name="m2" joint="q2" forcerange="-{t} {t}"/></actuator>'
    arm.write_text(xml.replace("</worldbody>", "</worldbody>" + motors.format(t=0.5)))
    path = write(GOOD.replace("torque = [0.5, 0.2]\n", ""))
    lay = dtl_jax.load_layout(path)
    assert lay.torque == (0.5, 0.5) and lay.robot.n == 2
    arm.write_text(xml.replace("</worldbody>", "</worldbody>" + motors.format(t=5.0)).replace('mass="1"', 'mass="3"'))
    with pytest.raises(dtl_jax.LayoutError) as exc:
        lay.robot
    assert exc.value.key == "robot" and str(path) in str(exc.value) and "changed since this layout was loaded" in str(exc.value)
    assert "load the layout again" in str(exc.value)
    again = dtl_jax.load_layout(path)
    assert again.torque == (5.0, 5.0) and again.robot.mj_model.body_mass[1] == 3.0
    # The stamps are not compared: a layout is equal to itself loaded after the edit, limits aside.
    assert dataclasses.replace(again, torque=lay.torque, limit_sources=lay.limit_sources) == lay
