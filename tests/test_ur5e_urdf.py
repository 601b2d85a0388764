"""layouts/ur5e_urdf_conveyor.toml (robots/ur5e.urdf, Universal Robots' ROS 2 description of the
UR5e) against layouts/ur5e_conveyor.toml (robots/ur5e.xml, UR's DH table): one robot, one cell.

The two robot files differ in two ways, and the test states both:

- The world: the URDF's is UR's base_link, the MJCF's is UR's DH base frame (the URDF's
  base_link_inertia), turned by pi about z from it. Poses map through ``RZ``; joint-space
  quantities (M, bias, gravity) and the line parameter lam do not change.
- UR's default_kinematics.yaml writes pi/2 as 1.570796327 (shoulder_lift, wrist_2 origins) and
  1.570796326589793 (wrist_3), both pi/2 to ``DELTA`` = 2.05e-10 rad, and two zero z offsets as
  -2.04e-11 m. The URDF keeps UR's digits, the MJCF has exact DH frames, so the two arms differ by
  rotations of 2.05e-10 rad: first order, poses by a few DELTA times the ~1 m lever arms and M,
  bias and gravity by a few DELTA relative to their size. The tolerances are 10 DELTA on that
  scale; the same URDF with those entries written exactly agrees with the MJCF to rounding
  (1e-12), which shows that UR's rounding is all there is between them. The inertias (masses,
  centres of mass, full tensors, and the inertial rpy that turns each URDF link frame onto its DH
  frame) agree digit for digit.
"""

import math
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import dtl_jax
from dtl_jax import robot as R

LAYOUTS = Path(__file__).resolve().parent.parent / "layouts"

#: The URDF's world from the MJCF's: pi about z (UR's base_link -> base_link_inertia joint).
RZ = np.diag([-1.0, -1.0, 1.0])
#: UR's yaml pi/2 minus pi/2 (the three rounded rolls are off by this much, either sign).
DELTA = abs(1.570796327 - math.pi / 2)
assert 2.0e-10 < DELTA < 2.1e-10 and abs(1.570796326589793 - math.pi / 2 + DELTA) < 1e-16
#: Rounding only: float64 kinematics and rigid-body algorithms, entries of order 1-50.
EXACT = 1e-12


@pytest.fixture(scope="module")
def layouts():
    return dtl_jax.load_layout(LAYOUTS / "ur5e_urdf_conveyor.toml"), dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml")


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(7)
    # q [rad] over a turn of every joint; qd [rad/s] up to the velocity limit
    return rng.uniform(-np.pi, np.pi, (10, 6)), rng.uniform(-np.pi, np.pi, (10, 6))


def test_the_urdf_is_urs_chain_with_the_mjcfs_joints_and_ranges(layouts):
    urdf, mjcf = layouts
    a, b = urdf.robot, mjcf.robot
    assert a.fmt == "urdf"
    assert a.joint_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
    np.testing.assert_array_equal(a.q_lower, b.q_lower)  # +-360 deg, elbow +-180 deg
    np.testing.assert_array_equal(a.q_upper, b.q_upper)
    m = a.mj_model
    # Nothing fused: UR's links, behind fixed joints too (base_link_inertia, flange, tool0).
    assert [m.body(i).name for i in range(m.nbody)] == ["world", "base_link", "base_link_inertia", "shoulder_link", "upper_arm_link",
                                                        "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link", "flange", "tool0"]
    np.testing.assert_array_equal(m.body_mass[3:9], b.mj_model.body_mass[1:7])  # 3.761 8.058 2.846 1.37 1.3 0.365 kg


def test_dynamics_agree_to_urs_rounding_of_pi_over_2(layouts, samples):
    """(a) M, bias forces and gravity at 10 random (q, qd): joint space, no world rotation."""
    (urdf, mjcf), (qs, qds) = layouts, samples
    da = jax.vmap(lambda q, qd: R.dynamics(urdf.robot, q, qd))(jnp.asarray(qs), jnp.asarray(qds))
    db = jax.vmap(lambda q, qd: R.dynamics(mjcf.robot, q, qd))(jnp.asarray(qs), jnp.asarray(qds))
    for name, x, y in zip(("M", "bias", "gravity"), da, db):
        x, y = np.asarray(x), np.asarray(y)
        scale = np.abs(y).max()  # M: ~4 kg m^2; bias: ~63 N m; gravity: ~58 N m
        assert scale > 1.0
        # Measured (these samples): M 0.99 DELTA x scale, bias 0.18, gravity 0.018.
        np.testing.assert_allclose(x, y, rtol=0, atol=10 * DELTA * scale, err_msg=name)


def test_tcp_tool0_is_the_mjcf_flange_site_turned_by_pi_about_z(layouts, samples):
    """(b) tool0 is DH frame 6: the MJCF site "flange", mapped into the URDF's world."""
    (urdf, mjcf), (qs, _) = layouts, samples
    pa, ra = map(np.asarray, jax.vmap(lambda q: R.site_pose(urdf.robot, q))(jnp.asarray(qs)))
    pb, rb = map(np.asarray, jax.vmap(lambda q: R.site_pose(mjcf.robot, q))(jnp.asarray(qs)))
    # Three rolls off by DELTA each: to first order the flange turns by at most 3 DELTA (every
    # rotation-matrix entry within that) and, lever arms under 1 m, moves by under 3 DELTA x 1 m
    # (+ the 4e-11 m z entries). Measured: 0.71 DELTA m and 3.0 DELTA.
    np.testing.assert_allclose(pa, pb @ RZ.T, rtol=0, atol=10 * DELTA * 1.0)
    np.testing.assert_allclose(ra, RZ @ rb, rtol=0, atol=10 * DELTA)
    # The layouts' fixed tool orientations are the same physical one: Rz(pi) (pi about x).
    quat = np.zeros(9)
    mujoco.mju_quat2Mat(quat, np.asarray(urdf.conveyor.orientation, float))
    ref = np.zeros(9)
    mujoco.mju_quat2Mat(ref, np.asarray(mjcf.conveyor.orientation, float))
    np.testing.assert_allclose(quat.reshape(3, 3), RZ @ ref.reshape(3, 3), atol=EXACT)
    # ...and so is the line: Rz(pi) of the other's points at the same lam.
    for lam in (-0.3, 0.0, 0.5):
        p_a = urdf.conveyor.foot + lam * np.asarray(urdf.conveyor.direction)
        p_b = mjcf.conveyor.foot + lam * np.asarray(mjcf.conveyor.direction)
        np.testing.assert_allclose(p_a, RZ @ p_b, atol=EXACT)


def _mj_terms(m: mujoco.MjModel, site: str, q, qd):
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q, qd
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    bias = d.qfrc_bias.copy()
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    s = m.site(site).id
    return M, bias, d.qfrc_bias.copy(), d.site_xpos[s].copy(), d.site_xmat[s].reshape(3, 3).copy()


def test_with_pi_over_2_written_exactly_the_urdf_is_the_mjcf_to_rounding(tmp_path, samples):
    """The 2.05e-10 rad above is all that separates the two files (MuJoCo C, no compiles)."""
    text = (LAYOUTS / "robots" / "ur5e.urdf").read_text()
    exact = text
    for rounded, value in (('rpy="1.570796327 0 0"', f'rpy="{math.pi / 2!r} 0 0"'),
                           ('rpy="1.570796326589793 ', f'rpy="{math.pi / 2!r} '),
                           ("-2.044881182297852e-11", "0"), ("-2.042830148012698e-11", "0")):
        assert rounded in text, rounded
        exact = exact.replace(rounded, value)
    (tmp_path / "ur5e_exact.urdf").write_text(exact)
    task = ("x", "y", "z", "rx", "ry", "rz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the file has no geometry to drop
        a = R.build_robot(tmp_path / "ur5e_exact.urdf", None, task, fmt="urdf", tcp=("tool0", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    b = R.build_robot(LAYOUTS / "robots" / "ur5e.xml", "flange", task)
    for q, qd in zip(*samples):
        ta, tb = _mj_terms(a.mj_model, a.site, q, qd), _mj_terms(b.mj_model, b.site, q, qd)
        for name, x, y in zip(("M", "bias", "gravity"), ta[:3], tb[:3]):
            np.testing.assert_allclose(x, y, rtol=0, atol=EXACT * max(1.0, np.abs(y).max()), err_msg=name)
        np.testing.assert_allclose(ta[3], RZ @ tb[3], atol=EXACT)
        np.testing.assert_allclose(ta[4], RZ @ tb[4], atol=EXACT)


@pytest.mark.xdist_group("ur5e")  # the MJCF arm's query programs: test_shipped_robots' UR5e queries compile them on that worker
def test_tracking_lines_agree(layouts):
    """(c) GTL and DTL, in lam [m]: the same line of the same arm. Both are bisected to rounding
    (52 steps); the ends move with the arms' 2.05e-10 rad difference by ~1e-10 m (measured:
    GTL 1.3e-10 m at its reach-limited ends +-0.5715 m, DTL 7e-12 m), so 1e-8 m."""
    urdf, mjcf = layouts
    for f in (dtl_jax.geometric_tracking_line, dtl_jax.dynamic_tracking_line):
        a, b = f(urdf), f(mjcf)
        assert len(a) == len(b) >= 1, (f.__name__, a, b)
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-8, err_msg=f.__name__)


def test_limits_come_from_the_urdf_and_equal_the_mjcf_layouts(layouts):
    """(d) UR's joint_limits.yaml gives what ur5e_conveyor.toml states: pi rad/s; 150, 28 N m."""
    urdf, mjcf = layouts
    assert urdf.velocity == mjcf.velocity == (math.pi,) * 6
    assert urdf.torque == mjcf.torque == (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
    assert urdf.acceleration == mjcf.acceleration  # the layout's, in both
    src = dict(urdf.limit_sources)
    assert src["torque"] == ("URDF <limit effort>",) * 6
    assert src["velocity"] == ("URDF <limit velocity>",) * 6
    assert src["acceleration"] == ("layout",) * 6
    assert urdf.seed == mjcf.seed and urdf.conveyor.offset == mjcf.conveyor.offset and urdf.conveyor.speed == mjcf.conveyor.speed
