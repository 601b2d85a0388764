"""dtl_jax.chain (the default backend) against MuJoCo C on a tree that uses what MJCF allows for a
hinge/slide arm: joint refs, slide joints, two joints in one body, skew axes and body frames, joint
anchors off the body origin, a massive side branch, a site with its own rotation, armature and
full (rotated) inertias. Float64; MuJoCo C is the reference for every number."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from dtl_jax import chain
from dtl_jax import robot as R

TREE = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <body name="base" pos="0.1 -0.2 0.3" quat="0.9 0.1 -0.2 0.3">
      <joint name="j1" type="hinge" axis="0.2 0.3 1" pos="0.05 0 0" ref="0.4" armature="0.05"/>
      <inertial pos="0.02 0.01 0.1" quat="0.8 0.3 0.1 0.2" mass="2.0" diaginertia="0.03 0.02 0.01"/>
      <body name="slider" pos="0 0.1 0.2">
        <joint name="j2" type="slide" axis="1 0.5 0" ref="0.1" armature="0.2" range="-2 2"/>
        <inertial pos="0.1 0 0" mass="1.5" diaginertia="0.01 0.01 0.01"/>
        <body name="wrist" pos="0.3 0 0" quat="0.7071068 0 0.7071068 0">
          <joint name="j3" type="hinge" axis="0 0 1"/>
          <joint name="j4" type="hinge" axis="0 1 0" pos="0 0 0.05"/>
          <inertial pos="0 0.02 0.05" mass="0.8" fullinertia="0.004 0.003 0.002 0.0005 -0.0003 0.0002"/>
          <body name="side" pos="0 0.1 0">
            <inertial pos="0 0.05 0" mass="0.3" diaginertia="0.001 0.001 0.001"/>
          </body>
          <body name="tip" pos="0 0 0.2" quat="0.9 0 0.4 0.1">
            <joint name="j5" type="hinge" axis="1 0 0" range="-2 2"/>
            <inertial pos="0 0 0.04" mass="0.4" diaginertia="0.002 0.002 0.001"/>
            <site name="tool" pos="0.01 0.02 0.1" quat="0.8 0.2 0.3 0.1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

#: Exact rigid-body algorithms in float64 on both sides: agreement to rounding (entries <= ~20).
TOL = 1e-12


@pytest.fixture(scope="module", params=R.BACKENDS)
def tree(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("tree") / "tree.xml"
    path.write_text(TREE)
    return R.build_robot(path, "tool", ("x", "y", "z", "rx", "ry"), backend=request.param)


def _c_reference(m, q, qd, qdd, site):
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q, 0.0
    mujoco.mj_forward(m, d)
    g = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 0, g)
    d.qvel[:] = qd
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    bias = d.qfrc_bias.copy()
    d.qacc[:] = qdd  # after mj_forward, which overwrites qacc
    tau = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 1, tau)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, site)
    return dict(pos=d.site_xpos[site].copy(), rot=d.site_xmat[site].reshape(3, 3).copy(), jac=np.vstack([jp, jr]),
                M=M, bias=bias, g=g, tau=tau + m.dof_armature * qdd)


def test_tree_matches_mujoco_c(tree):
    m = tree.mj_model
    assert m.nq == 5 and np.count_nonzero(m.qpos0) == 2  # the refs are in play
    rng = np.random.default_rng(7)
    qs, qds, qdds = (rng.uniform(-1.5, 1.5, (12, 5)) for _ in range(3))
    pose = jax.jit(jax.vmap(lambda q: R.site_pose_and_jacobian(tree, q)))
    dyn = jax.jit(jax.vmap(lambda q, qd: R.dynamics(tree, q, qd)))
    pos, rot, jac = map(np.asarray, pose(jnp.asarray(qs)))
    M, bias, g = map(np.asarray, dyn(jnp.asarray(qs), jnp.asarray(qds)))
    if tree.backend == "chain":
        tau = np.asarray(jax.vmap(lambda q, qd, qdd: sum(chain.inverse_dynamics(tree.chain, q, qd, qdd)))(*map(jnp.asarray, (qs, qds, qdds))))
    for i in range(len(qs)):
        ref = _c_reference(m, qs[i], qds[i], qdds[i], tree.site_id)
        np.testing.assert_allclose(pos[i], ref["pos"], atol=TOL)
        np.testing.assert_allclose(rot[i], ref["rot"], atol=TOL)
        np.testing.assert_allclose(jac[i], ref["jac"], atol=TOL)
        np.testing.assert_allclose(M[i], ref["M"], atol=TOL)
        np.testing.assert_allclose(g[i], ref["g"], atol=TOL * 10)
        np.testing.assert_allclose(bias[i], ref["bias"], atol=TOL * 10)
        if tree.backend == "chain":
            np.testing.assert_allclose(tau[i], ref["tau"], atol=TOL * 10)


def test_path_terms_match_mujoco_c(tree):
    """f_lam = J^-1 rhs, f_lamlam = J^-1 (rhs_lam - Jdot f_lam) with Jdot f_lam from central
    differences of mj_jacSite along f_lam (step 1e-6: truncation ~1e-12, rounding ~1e-10
    relative), and h = M f_lamlam + f_lam^T C f_lam from mj_fullM and mj_rne at those f_lam,
    f_lamlam (exact: TOL)."""
    m = tree.mj_model
    d = mujoco.MjData(m)
    rows = list(tree.task_rows)
    rng = np.random.default_rng(3)
    qs, rhss, rls = rng.uniform(-1.5, 1.5, (8, 5)), rng.uniform(-1, 1, (8, 5)), rng.uniform(-1, 1, (8, 5))
    terms = jax.jit(jax.vmap(lambda q, r, rl: R.path_terms(tree, q, r, rl)))
    jac6, fl, fll, h, g = map(np.asarray, terms(*map(jnp.asarray, (qs, rhss, rls))))

    def jac_c(q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jp, jr = np.zeros((3, 5)), np.zeros((3, 5))
        mujoco.mj_jacSite(m, d, jp, jr, tree.site_id)
        return np.vstack([jp, jr])[rows]

    checked = 0
    for i, q in enumerate(qs):
        J = jac_c(q)
        if np.linalg.cond(J) > 1e3:
            continue
        checked += 1
        ref_fl = np.linalg.solve(J, rhss[i])
        eps = 1e-6
        jdot_fl = (jac_c(q + eps * ref_fl) - jac_c(q - eps * ref_fl)) @ ref_fl / (2 * eps)
        ref_fll = np.linalg.solve(J, rls[i] - jdot_fl)
        np.testing.assert_allclose(fl[i], ref_fl, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(fll[i], ref_fll, rtol=1e-6, atol=1e-6 * np.abs(ref_fll).max())
        ref = _c_reference(m, q, fl[i], fll[i], tree.site_id)
        np.testing.assert_allclose(h[i], ref["M"] @ fll[i] + ref["bias"] - ref["g"], atol=TOL * 10 * max(1, np.abs(h[i]).max()))
        np.testing.assert_allclose(g[i], ref["g"], atol=TOL * 10)
    assert checked >= 4


def test_constants_snap_only_rounding():
    """_snap makes exact only entries within 1e-15 of 0 and +-1 (a quaternion's rounding)."""
    a = chain._snap([1e-17, -2e-16, 1 - 1e-16, -1 + 3e-16, 1e-14, 0.5])
    assert a.tolist()[:4] == [0.0, 0.0, 1.0, -1.0]
    assert a[4] == 1e-14 and a[5] == 0.5


# The SCARA (a slide joint, gravity, n = 4: the array-step eliminations) in the default run; the
# UR5e's MJX profile costs a minute and a half of compiling, and test_six_axis holds MJX's UR5e
# path terms to MuJoCo C's in the default run (pytest -m slow runs this one on the UR5e too).
@pytest.mark.parametrize("layout", [pytest.param("scara_conveyor.toml", marks=pytest.mark.xdist_group("scara")), pytest.param("ur5e_conveyor.toml", marks=pytest.mark.slow)])
def test_layouts_compute_the_same_profile_on_either_backend(layout):
    """Layout.with_backend: a shipped cell's speed profile from MJX equals the chain backend's
    (both exact rigid-body algorithms in float64; the IK walks stop at 64 eps residual)."""
    from pathlib import Path

    import dtl_jax

    lay = dtl_jax.load_layout(Path(__file__).resolve().parent.parent / "layouts" / layout)
    lam = np.linspace(-0.5, 0.5, 41)
    a = dtl_jax.speed_profile(lay, lam)
    b = dtl_jax.speed_profile(lay.with_backend("mjx"), lam)
    assert lay.robot.backend == "chain" and lay.with_backend("mjx").robot.backend == "mjx"
    np.testing.assert_array_equal(a.in_gtl, b.in_gtl)
    assert a.in_gtl.sum() >= 20  # the SCARA's GTL is |lam| < 0.33 m
    np.testing.assert_allclose(a.eps[a.in_gtl], b.eps[b.in_gtl], rtol=1e-9)
    with pytest.raises(ValueError, match="backend must be one of"):
        lay.with_backend("warp")


# A minute of compiling MJX's query programs. The default run holds MJX's kinematics and path
# terms to MuJoCo C's (test_tree_matches_mujoco_c, test_path_terms_match_mujoco_c) and the query
# programs on MJX to the chain's (the SCARA's profile above); the roots are backend-independent
# code, tested on the chain backend against the closed form (test_tracking.py).
@pytest.mark.slow
def test_the_mjx_backend_gives_the_chain_backends_dtl():
    """The paper arm's DTL(0.7 m/s) on MJX equals the chain backend's to the root solver's
    tolerance (both bisect to rounding in float64)."""
    import dtl_jax

    from conftest import LAYOUTS

    lay = dtl_jax.load_layout(LAYOUTS / "paper_2link.toml")
    a = dtl_jax.dynamic_tracking_line(lay, 0.7)
    b = dtl_jax.dynamic_tracking_line(lay.with_backend("mjx"), 0.7)
    assert len(a) == len(b) == 1
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-9)
