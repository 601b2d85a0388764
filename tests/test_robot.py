"""Both backends' dynamics and kinematics against closed forms and MuJoCo's C functions (float64)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from dtl_jax import robot as R
from twolink_reference import TwoLink

# Two different arms: the asymmetric one has real link inertia and its joint axis along -y, so
# that gravity (along -z) acts in the arm's plane and g(q) != 0.
ARM_MJCF = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -{g}"/>
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="{axis}" range="-3 3"/>
      <inertial pos="0.35 0 0" mass="1.3" diaginertia="0.05 0.05 0.05"/>
      <body name="l2" pos="0.9 0 0">
        <joint name="b" type="hinge" axis="{axis}" range="-3 3"/>
        <inertial pos="0.25 0 0" mass="0.7" diaginertia="0.02 0.02 0.02"/>
        <site name="tool" pos="0.6 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
# Horizontal: axis z, gravity along the axis -> g = 0. Vertical: axis -y, so x rotates towards +z.
CASES = {"horizontal": dict(axis="0 0 1", g=9.81), "vertical": dict(axis="0 -1 0", g=9.81)}
REF = dict(l=(0.9, 0.6), lc=(0.35, 0.25), m=(1.3, 0.7), I=(0.05, 0.02))

#: MJX and the closed form / MuJoCo C agree to rounding: a few ulps of the largest entry.
TOL = 1e-12


@pytest.fixture(scope="module", params=[(c, b) for c in CASES for b in R.BACKENDS], ids=lambda p: "-".join(p))
def arm(request, tmp_path_factory):
    name, backend = request.param
    case = CASES[name]
    path = tmp_path_factory.mktemp("mjcf") / f"{name}.xml"
    path.write_text(ARM_MJCF.format(**case))
    robot = R.build_robot(path, "tool", ("x", "y") if name == "horizontal" else ("x", "z"), backend=backend)
    assert robot.backend == backend
    ref = TwoLink(**REF, gravity=case["g"] if name == "vertical" else 0.0)
    return name, robot, ref


def _random_states(n=20, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-3, 3, size=(n, 2)), rng.uniform(-2, 2, size=(n, 2))


def test_dynamics_matches_closed_form(arm):
    name, robot, ref = arm
    qs, qds = _random_states()
    dyn = jax.jit(jax.vmap(lambda q, qd: R.dynamics(robot, q, qd)))
    M, bias, grav = map(np.asarray, dyn(jnp.asarray(qs), jnp.asarray(qds)))
    for i, (q, qd) in enumerate(zip(qs, qds)):
        np.testing.assert_allclose(M[i], ref.mass(q), atol=TOL, rtol=0)
        np.testing.assert_allclose(grav[i], ref.grav(q), atol=TOL * 10, rtol=0)  # g ~ 10: scale the ulps
        np.testing.assert_allclose(bias[i], ref.coriolis(q, qd) + ref.grav(q), atol=TOL * 10, rtol=0)
    if name == "horizontal":
        assert np.all(grav == 0.0)


def test_jacobian_and_fk_match_closed_form(arm):
    name, robot, ref = arm
    qs, _ = _random_states(seed=1)
    pose = jax.jit(jax.vmap(lambda q: R.site_pose_and_jacobian(robot, q)))
    pos, rot, jac = map(np.asarray, pose(jnp.asarray(qs)))
    plane = [0, 1] if name == "horizontal" else [0, 2]
    for i, q in enumerate(qs):
        np.testing.assert_allclose(pos[i][plane], ref.fk(q), atol=TOL)
        np.testing.assert_allclose(jac[i][plane], ref.jac(q), atol=TOL)


def test_matches_mujoco_c(arm):
    """mj_fullM, mj_rne (flg_acc=0: bias forces) and mj_jacSite at random q, qd."""
    _, robot, _ = arm
    m = robot.mj_model
    d = mujoco.MjData(m)
    qs, qds = _random_states(seed=2)
    dyn = jax.jit(jax.vmap(lambda q, qd: R.dynamics(robot, q, qd)))
    jac = jax.jit(jax.vmap(lambda q: R.site_jacobian(robot, q)))
    M, bias, _ = map(np.asarray, dyn(jnp.asarray(qs), jnp.asarray(qds)))
    J = np.asarray(jac(jnp.asarray(qs)))
    for i, (q, qd) in enumerate(zip(qs, qds)):
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        Mc = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, Mc)
        rne = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, rne)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, robot.site_id)
        np.testing.assert_allclose(M[i], Mc, atol=TOL)
        np.testing.assert_allclose(bias[i], rne, atol=TOL * 10)
        np.testing.assert_allclose(J[i], np.vstack([jp, jr]), atol=TOL)


def test_paper_robot_is_table_one(paper_layout):
    """The bundled MJCF is Table I: l1 = l2 = 1, point masses 1 kg at mid-links, the joint ranges."""
    rob = paper_layout.robot
    ref = TwoLink()
    q = jnp.array([0.4, 1.1])
    M, _, g = R.dynamics(rob, q, jnp.zeros(2))
    np.testing.assert_allclose(np.asarray(M), ref.mass(np.asarray(q)), atol=TOL)
    np.testing.assert_array_equal(np.asarray(g), 0.0)
    np.testing.assert_allclose(rob.q_lower, [-np.pi / 6, 0.0], atol=1e-15)
    np.testing.assert_allclose(rob.q_upper, [7 * np.pi / 6, 4 * np.pi / 5], atol=1e-15)
    assert rob.reach == pytest.approx(2.0)


def test_payload_is_a_rigid_body_at_the_site(tmp_path):
    """A point payload at the tool is the closed form with link 2's mass, centre and inertia merged."""
    import shutil

    import dtl_jax
    from conftest import LAYOUTS

    shutil.copy(LAYOUTS / "robots" / "planar_2r.xml", tmp_path / "planar_2r.xml")
    text = (LAYOUTS / "paper_2link.toml").read_text().replace("robots/planar_2r.xml", "planar_2r.xml")
    text = text.replace('task = ["x", "y"]', 'task = ["x", "y"]\npayload = { mass = 0.5, com = [0.1, 0.0, 0.0] }')
    (tmp_path / "p.toml").write_text(text)
    lay = dtl_jax.load_layout(tmp_path / "p.toml")
    assert lay.payload == (0.5, (0.1, 0.0, 0.0), (1e-10,) * 3)
    m2, mp, lc2, lp = 1.0, 0.5, 0.5, 1.1  # payload com at 1.1 m along link 2
    lc = (m2 * lc2 + mp * lp) / (m2 + mp)
    I2 = 2e-10 + m2 * (lc2 - lc) ** 2 + mp * (lp - lc) ** 2
    ref = TwoLink(l=(1.0, 1.0), lc=(0.5, lc), m=(1.0, m2 + mp), I=(1e-10, I2))
    for q in ([0.3, 1.0], [-0.4, 2.2]):
        M = np.asarray(R.mass_matrix(lay.robot, jnp.asarray(q)))
        np.testing.assert_allclose(M, ref.mass(np.asarray(q)), atol=TOL)
    bad = text.replace("mass = 0.5", "mass = -1.0")
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(dtl_jax.LayoutError, match="robot.payload.mass"):
        dtl_jax.load_layout(tmp_path / "bad.toml")


def test_reach_bounds_every_configuration_of_the_shipped_robots():
    """``Robot.reach`` (consecutive joint anchors, then the site) bounds the site's distance from
    the first joint's anchor at every configuration (MuJoCo C's kinematics at 2000 random ones
    within the ranges, seed 0), and it is the chain's length: the UR5e's is its DH lengths
    d1 + a2 + a3 + d4 + d5 + d6 (the old bound summed body and joint offsets: 2.46 m); where
    every joint axis is parallel, the plane's and the axis's parts add as a right triangle."""
    import dtl_jax
    from conftest import LAYOUTS

    rng = np.random.default_rng(0)
    for name in ("paper_2link", "scara_conveyor", "ur5e_conveyor", "ur5e_planar3r_conveyor", "ur5e_urdf_conveyor"):
        rob = dtl_jax.load_layout(LAYOUTS / f"{name}.toml").robot
        m = rob.mj_model
        d = mujoco.MjData(m)
        lo = np.where(np.isfinite(rob.q_lower), rob.q_lower, -np.pi)
        hi = np.where(np.isfinite(rob.q_upper), rob.q_upper, np.pi)
        far = 0.0
        for q in rng.uniform(lo, hi, (2000, m.nq)):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            far = max(far, np.linalg.norm(d.site_xpos[rob.site_id] - rob.base))
        assert far <= rob.reach, (name, far, rob.reach)
        assert far > 0.7 * rob.reach, (name, far, rob.reach)  # a bound, not a loose one
    ur = dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml").robot
    assert abs(ur.reach - (0.1625 + 0.425 + 0.3922 + 0.1333 + 0.0997 + 0.0996)) < 1e-12
    # Every axis parallel: the lengths turning in the plane, and along the axis the fixed offsets
    # with the slides' travel. SCARA: links 0.325 + 0.275 m, the quill's 0.21 m (it was 0.81 m,
    # the travel added to the plane's lengths); the planar 3R: a2 + a3 + d5 in the plane, d4 + d6
    # along the axes (it was 1.0705 m).
    scara = dtl_jax.load_layout(LAYOUTS / "scara_conveyor.toml").robot
    assert abs(scara.reach - np.hypot(0.325 + 0.275, 0.21)) < 1e-12
    planar = dtl_jax.load_layout(LAYOUTS / "ur5e_planar3r_conveyor.toml").robot
    assert abs(planar.reach - np.hypot(0.425 + 0.3922 + 0.0997, 0.1333 + 0.0996)) < 1e-12


@pytest.mark.xdist_group("scara")  # beside the other SCARA queries: one compile
def test_a_layout_without_a_seed_is_seeded_off_the_stretched_arm(tmp_path):
    """The SCARA's ranges are symmetric, so their middle is the stretched arm (J2 = 0), where
    the walk's first step bent the elbow whichever way round-off sent it: without ``ik.seed``
    the line 0.2 m out read the mirror image of its GTL, (-0.524, -0.384) m on J2 < 0, where the
    shipped seed (J2 > 0) reads (0.384, 0.524). The default seed is now the middle moved a
    quarter of each half-range (J2 > 0, ``robot.SEED_STEPS``), regular, and the GTL is the
    closed form's on J2 > 0 (tests/conftest.scara_gtl); the paper arm's middle, regular, stays."""
    import dtl_jax
    from conftest import LAYOUTS, SCARA_END_TOL, scara_gtl

    text = (LAYOUTS / "scara_conveyor.toml").read_text()
    text = text[: text.index("[ik]")].replace('mjcf = "robots/', f'mjcf = "{(LAYOUTS / "robots").as_posix()}/')
    (tmp_path / "noseed.toml").write_text(text)
    lay = dtl_jax.load_layout(tmp_path / "noseed.toml").with_conveyor(offset=0.2)
    assert lay.seed is None
    rob = lay.robot
    half = (rob.q_upper - rob.q_lower) / 2
    np.testing.assert_allclose(rob.default_seed, (rob.q_lower + rob.q_upper) / 2 + R.SEED_STEPS[0] * half, rtol=0, atol=1e-15)
    assert rob.default_seed[1] > 0
    ref = scara_gtl(lambda lam: np.stack([0.2 + 0 * lam, lam, 0.25 + 0 * lam], 1), *dtl_jax.search_range(lay))
    (a, b), = ref
    assert abs(a - 0.384) < 1e-3 and abs(b - 0.5238) < 1e-3
    np.testing.assert_allclose(dtl_jax.geometric_tracking_line(lay), ref, atol=SCARA_END_TOL)
    paper = dtl_jax.load_layout(LAYOUTS / "paper_2link.toml").robot
    np.testing.assert_array_equal(paper.default_seed, (paper.q_lower + paper.q_upper) / 2)


def test_the_reach_of_a_parallel_axis_chain_with_a_slide_bounds_and_nearly_meets_every_pose():
    """An inline chain of two hinges about y, a slide along -y with a reference position off its
    range's middle and offsets along the axis (MuJoCo C's kinematics at 20000 random
    configurations within the ranges, seed 1): the parallel-axis bound, the right triangle of the
    turning lengths 0.5 + 0.3 + 0.05 m and the largest offset along the axis (0.22 m), holds at
    every one and is met to 2 % (the lengths plus the travel would give 1.1 m)."""
    import mujoco

    from dtl_jax import robot as R

    xml = """<mujoco><worldbody><body pos="0 0.1 0">
      <joint type="hinge" axis="0 1 0" range="-3 3"/><geom size="0.01" mass="1"/>
      <body pos="0.5 0 0"><joint type="hinge" axis="0 1 0" range="-3 3"/><geom size="0.01" mass="1"/>
        <body pos="0.3 -0.02 0"><joint type="slide" axis="0 -1 0" range="-0.05 0.25" ref="0.05"/><geom size="0.01" mass="1"/>
          <site name="tip" pos="0.05 0 0"/></body></body></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    sid = m.site("tip").id
    reach, base = R._reach(m, sid)
    # Along +y from the first anchor: -0.02 fixed, and the slide moves the tip by -(q - 0.05) for
    # q in [-0.05, 0.25] (from its reference): from +0.08 to -0.22 m.
    along = np.array([-0.02 - (q - 0.05) for q in (-0.05, 0.25)])
    assert abs(reach - np.hypot(0.5 + 0.3 + 0.05, np.abs(along).max())) < 1e-12
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    far = 0.0
    for q in rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1], (20000, 3)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        far = max(far, np.linalg.norm(d.site_xpos[sid] - base))
    assert far <= reach + 1e-12 and far > 0.98 * reach, (far, reach)
