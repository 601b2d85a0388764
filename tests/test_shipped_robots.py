"""The shipped robots against their published sources and closed forms.

- UR5e (layouts/robots/ur5e.xml): its bodies hold Universal Robots' published masses and centres
  of mass, and its flange pose is UR's standard-DH forward kinematics (typed here from UR's table).
  (M and bias against Pinocchio: tests/test_six_axis.py.) A conveyor line through a wrist
  singularity splits the GTL exactly where the closed form puts the singular point.
- The planar 3R (ur5e_planar3r.xml) is the UR5e's joints 2-4: its pose and M equal the UR5e's.
- The SCARA (scara_cobra600.xml): FK, Jacobian and gravity against the closed form, M against
  Pinocchio.
"""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pinocchio as pin
import pytest

import dtl_jax
from dtl_jax import robot as R

ROBOTS = Path(__file__).resolve().parent.parent / "layouts" / "robots"
LAYOUTS = ROBOTS.parent

# Universal Robots, "DH parameters for calculations of kinematics and dynamics" (UR5e row).
UR_D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
UR_A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
UR_ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
UR_MASS = [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
UR_COM = [[0, -0.02561, 0.00193], [0.2125, 0, 0.11336], [0.15, 0, 0.0265], [0, -0.0018, 0.01634], [0, 0.0018, 0.01634], [0, 0, -0.001159]]

#: Exact kinematics and rigid-body algorithms in float64, entries of order 1: rounding only.
TOL = 1e-12


def ur_dh(q):
    """UR's standard-DH chain: (4, 4) base-to-flange and the list of frames 1..6."""
    T, frames = np.eye(4), []
    for qi, d, a, al in zip(q, UR_D, UR_A, UR_ALPHA):
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]])
        frames.append(T)
    return T, frames


def _fk(m, q, site):
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    sid = m.site(site).id
    return d, d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()


def test_ur5e_holds_urs_published_parameters_and_dh_kinematics():
    m = mujoco.MjModel.from_xml_path(str(ROBOTS / "ur5e.xml"))
    assert m.nq == 6
    np.testing.assert_allclose(m.body_mass[1:], UR_MASS, rtol=0, atol=0)
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 6)):
        T, frames = ur_dh(q)
        d, pos, rot = _fk(m, q, "flange")
        np.testing.assert_allclose(pos, T[:3, 3], atol=TOL)
        np.testing.assert_allclose(rot, T[:3, :3], atol=TOL)
        for i in range(6):  # every body is DH frame i, so its centre of mass is UR's c_i
            Ti = frames[i]
            np.testing.assert_allclose(d.xipos[i + 1], Ti[:3, :3] @ UR_COM[i] + Ti[:3, 3], atol=TOL)


def test_planar3r_is_the_ur5e_joints_2_to_4():
    m3 = mujoco.MjModel.from_xml_path(str(ROBOTS / "ur5e_planar3r.xml"))
    m6 = mujoco.MjModel.from_xml_path(str(ROBOTS / "ur5e.xml"))
    _, frames0 = ur_dh(np.zeros(6))
    T1 = frames0[0]  # the planar arm's world: UR DH frame 1 at q1 = 0
    rng = np.random.default_rng(1)
    robot3 = R.build_robot(ROBOTS / "ur5e_planar3r.xml", "flange", ("x", "y", "rz"))
    for q3 in rng.uniform(-3, 3, size=(10, 3)):
        q6 = np.array([0.0, *q3, 0.0, 0.0])
        T, _ = ur_dh(q6)
        _, pos, rot = _fk(m3, q3, "flange")
        Tp = np.linalg.inv(T1) @ T
        np.testing.assert_allclose(pos, Tp[:3, 3], atol=TOL)
        np.testing.assert_allclose(rot, Tp[:3, :3], atol=TOL)
        # The motion is planar: the flange z stays at d4 + d6 above the shoulder plane.
        assert abs(pos[2] - (UR_D[3] + UR_D[5])) < TOL
        # M of joints 2-4 involves only the bodies beyond joint 2: the UR5e's lower-right block.
        d6 = mujoco.MjData(m6)
        d6.qpos[:] = q6
        mujoco.mj_forward(m6, d6)
        M6 = np.zeros((6, 6))
        mujoco.mj_fullM(m6, d6, M6)
        M3, _, grav = map(np.asarray, R.dynamics(robot3, jnp.asarray(q3), jnp.zeros(3)))
        np.testing.assert_allclose(M3, M6[1:4, 1:4], atol=TOL)
        np.testing.assert_allclose(grav, 0.0, atol=TOL)  # vertical axes: gravity does no work


SCARA = dict(d1=0.387, a1=0.325, a2=0.275, m_quill=1.0 + 0.2)


def test_scara_matches_closed_form_and_pinocchio():
    path = ROBOTS / "scara_cobra600.xml"
    robot = R.build_robot(path, "tool", ("x", "y", "z", "rz"))
    model = pin.buildModelFromMJCF(str(path))
    model.gravity.linear = np.asarray(robot.mj_model.opt.gravity, float)
    data = model.createData()
    g = 9.81
    rng = np.random.default_rng(2)
    f = jax.jit(lambda q, qd: (R.site_pose_and_jacobian(robot, q), R.dynamics(robot, q, qd)))
    for _ in range(10):
        q = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-1.5, 1.5), rng.uniform(0, 0.21), rng.uniform(-3, 3)])
        qd = rng.uniform(-2, 2, 4)
        (pos, rot, jac), (M, bias, grav) = jax.tree_util.tree_map(np.asarray, f(jnp.asarray(q), jnp.asarray(qd)))
        c1, s1, c12, s12 = np.cos(q[0]), np.sin(q[0]), np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
        a1, a2 = SCARA["a1"], SCARA["a2"]
        np.testing.assert_allclose(pos, [a1 * c1 + a2 * c12, a1 * s1 + a2 * s12, SCARA["d1"] - q[2]], atol=TOL)
        yaw = q[0] + q[1] + q[3]
        np.testing.assert_allclose(rot, [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]], atol=TOL)
        Jp = [[-a1 * s1 - a2 * s12, -a2 * s12, 0, 0], [a1 * c1 + a2 * c12, a2 * c12, 0, 0], [0, 0, -1, 0]]
        np.testing.assert_allclose(jac[:3], Jp, atol=TOL)
        np.testing.assert_allclose(jac[3:], [[0, 0, 0, 0], [0, 0, 0, 0], [1, 1, 0, 1]], atol=TOL)
        # Potential m g (d1 - q3) of the quill and flange: dV/dq3 = -m g; the hinges are vertical.
        np.testing.assert_allclose(grav, [0, 0, -SCARA["m_quill"] * g, 0], atol=TOL)
        Mp = pin.crba(model, data, q)
        np.testing.assert_allclose(M, np.triu(Mp) + np.triu(Mp, 1).T, atol=TOL)
        np.testing.assert_allclose(bias, pin.rnea(model, data, q, qd, np.zeros(4)), atol=TOL * 10)


S = np.sqrt(0.5)


# The along-axis case runs the same code (a det J sign change bisected inside a grid cell) as the
# generic diagonal one; it is kept out of the default run for CI time (pytest -m slow runs it).
@pytest.mark.xdist_group("ur5e")  # beside test_layout's UR5e case: one compile of its profile
@pytest.mark.parametrize("direction", [pytest.param((0.0, 1.0, 0.0), marks=pytest.mark.slow), (S, S, 0.0)], ids=["along-tool-axis", "diagonal"])
def test_wrist_singularity_inside_the_line_splits_the_gtl(direction):
    """UR5e, flange z held along +y, line through (0.4, 0, 0.3).

    Joint 4's axis is z1 = (sin q1, -cos q1, 0) and every DH origin from 4 on satisfies
    p . z1 = d4, so with the flange axis along +y the wrist is singular (joints 4 and 6 parallel)
    where q1 = pi, i.e. where the wrist centre p5 = p6 - d6 y has y = d4: lam* = (d4 + d6) / b_y.
    Along the tool axis the crossing is non-generic (vbar stays finite); on the diagonal it is
    generic. Either way the GTL must split there, and the DTL with it.
    """
    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml")
    normal = (1.0, 0.0, 0.0) if direction[0] == 0 else (S, -S, 0.0)
    lay = lay.with_conveyor(origin=(0.4, 0.0, 0.3), offset=0.0, direction=direction, normal=normal, orientation=(S, -S, 0.0, 0.0))
    lay = dataclasses.replace(lay, seed=(3.0563, -1.4659, 1.9585, -0.4926, 3.0563, 0.0))
    lam_star = (UR_D[3] + UR_D[5]) / direction[1]
    gtl = dtl_jax.geometric_tracking_line(lay)
    assert len(gtl) == 2
    (a, b), (c, d) = gtl
    # The rcond > 1e-6 threshold leaves a gap of a few 1e-6 m around the singular point.
    assert b < lam_star < c and c - b < 1e-5, (gtl, lam_star)
    assert a < lam_star - 0.3 and d > lam_star + 0.1  # long intervals on both sides
    prof = dtl_jax.speed_profile(lay, np.array([lam_star - 1e-3, lam_star + 1e-3]))
    assert prof.in_gtl.all()
    # q1 passes pi between the two points (the branch is followed through the singularity).
    assert (prof.q[0, 0] - np.pi) * (prof.q[1, 0] - np.pi) < 0
    dtl = dtl_jax.dynamic_tracking_line(lay, 0.25)
    assert len(dtl) == 2 and dtl[0][1] <= b + 1e-9 and dtl[1][0] >= c - 1e-9
    assert dtl[0][0] >= a - 1e-9 and dtl[1][1] <= d + 1e-9


def _ur_pose_error(q, target, R0):
    T, _ = ur_dh(q)
    dR = R0.T @ T[:3, :3]
    return np.concatenate([T[:3, 3] - target, 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])])


@pytest.mark.xdist_group("ur5e")  # beside the UR5e cases above: one compile of its queries
def test_a_line_near_the_base_axis_keeps_both_pieces_of_the_gtl():
    """The shipped UR5e layout's line moved to 0.1 m from the base axis: near lam = 0 the wrist
    centre passes over the base axis (the shoulder singularity), and a walk from one side cannot
    follow its branch across. Both sides are in the GTL all the same: UR's DH chain solved for the
    held pose by bounded least squares (scipy, from the layout's seed, within the joint ranges)
    reaches y = +-0.3, +-0.5 at regular configurations, and the GTL holds all four points, in two
    pieces that are mirror images (the belt's tool pose is symmetric under y -> -y)."""
    from scipy.optimize import least_squares

    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml").with_conveyor(offset=0.1)
    gtl = dtl_jax.geometric_tracking_line(lay)
    R0 = np.diag([1.0, -1.0, -1.0])  # the flange pointing down: pi about x
    lo, hi = lay.robot.q_lower, lay.robot.q_upper
    for y in (-0.5, -0.3, 0.3, 0.5):
        sol = least_squares(_ur_pose_error, np.asarray(lay.seed), bounds=(lo, hi), args=(np.array([0.1, y, 0.0]), R0), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        assert np.linalg.norm(sol.fun) < 1e-9, (y, sol.fun)
        J = sol.jac
        assert 1 / np.linalg.cond(J) > 1e-3  # far from singular
        assert any(a < y < b for a, b in gtl), (y, gtl)
    assert len(gtl) == 2
    np.testing.assert_allclose(gtl[0], (-gtl[1][1], -gtl[1][0]), atol=1e-9)


@pytest.mark.xdist_group("ur5e")  # beside the UR5e cases above: one compile of its queries
def test_a_line_through_the_shoulder_singularity_reports_one_branch_on_every_grid():
    """The shipped UR5e layout's line at d4 from the base axis: at lam = 0, where the seed's tool
    point projects, the wrist centre crosses joint 1's axis (det J changes sign). Continuation
    across it goes on onto another branch (q1 fixed, the arm over the top), so which branch each
    side was reported on depended on which side of lam = 0 the walk started, i.e. on the grid: the
    GTL query gave (-0.9145, 0), (0.0012, 0.7151) and a profile the mirror image. Both sides must be
    on the seed's branch whatever the grid: the GTL is then mirror-symmetric (the belt's tool pose
    is symmetric under y -> -y), split at the singular point, and profiles on two grids whose
    points nearest lam = 0 lie on opposite sides of it agree with it and with each other."""
    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml").with_conveyor(offset=UR_D[3])
    gtl = dtl_jax.geometric_tracking_line(lay)
    assert len(gtl) == 2, gtl
    assert abs(gtl[0][0] + gtl[1][1]) < 1e-9 and gtl[1][1] > 0.5, gtl  # mirror images, long
    # Split at the singular point: the rcond > 1e-6 band is +-3e-6 m about it, but q1 turns at
    # ~1/lam rad/m there and the ends' bisection (Newton from each side's configuration) stops
    # converging on its branch up to ~2e-5 m short of the band: conservative, within 5e-5 m.
    assert -5e-5 < gtl[0][1] <= gtl[1][0] < 5e-5, gtl
    checks = np.array([-0.5, -0.1, 0.1, 0.5])
    base = np.arange(-0.9, 0.9, 0.0025)
    profs = [dtl_jax.speed_profile(lay, np.sort(np.concatenate([base + shift, checks]))) for shift in (1e-3, -1e-3)]
    for prof in profs:
        inside = np.zeros(prof.lam.size, bool)
        for a, b in gtl:
            inside |= (prof.lam > a + 1e-6) & (prof.lam < b - 1e-6)
        near_end = np.min(np.abs(prof.lam[:, None] - np.ravel(gtl)[None]), axis=1) < 1e-6
        assert np.array_equal(prof.in_gtl[~near_end], inside[~near_end])
    at = [np.searchsorted(p.lam, checks) for p in profs]
    np.testing.assert_allclose(profs[0].q[at[0]], profs[1].q[at[1]], atol=1e-9)  # one branch


@pytest.mark.xdist_group("ur5e")  # beside the UR5e cases above: one compile of its queries
def test_lines_behind_the_base_are_the_mirror_images_of_lines_in_front():
    """The shipped UR5e layout's line (along y, the flange down) at offset -d is the line at +d
    turned by pi about joint 1's axis, which the seed's branch follows by turning q1 (its range is
    +-2 pi; q6 restores the tool's yaw): the GTL at -d must be that at +d. The homotopies from the
    seed went straight across the base axis, out of the workspace: at -0.68 they found nothing
    where +0.68 has (-0.258, 0.258), and at -0.84 one of them jumped onto another branch (the
    shoulder thrown back, q2 = 2.88) and reported (-0.385, 0.385) where the seed's branch reaches
    nothing (+0.84: empty), on some grids only."""
    lay = dtl_jax.load_layout(LAYOUTS / "ur5e_conveyor.toml")
    for d in (0.45, 0.68, 0.84):
        front = dtl_jax.geometric_tracking_line(lay.with_conveyor(offset=d))
        back = dtl_jax.geometric_tracking_line(lay.with_conveyor(offset=-d))
        mirrored = sorted((-b, -a) for a, b in front)  # lam -> -lam under the turn
        assert len(back) == len(mirrored), (d, front, back)
        np.testing.assert_allclose(np.ravel(back), np.ravel(mirrored), atol=1e-9)
    assert front == [] and len(dtl_jax.geometric_tracking_line(lay.with_conveyor(offset=0.68))) == 1
