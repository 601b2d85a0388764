"""Rotation task coordinates (fixed tool orientation, assumption A3) on a planar three-joint arm
(task x y rz) against its closed form: the wrist point is a two-link problem, q3 = phi0 - q1 - q2."""

import numpy as np
import pytest

import dtl_jax
from twolink_reference import TwoLink

#: One pytest-xdist worker for the module: its tests share one robot, so one compile.
pytestmark = pytest.mark.xdist_group("rotation")

MJCF = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 0 1" range="-3 3"/>
      <inertial pos="0.5 0 0" mass="1" diaginertia="0.01 0.08 0.08"/>
      <body name="l2" pos="1 0 0">
        <joint name="b" type="hinge" axis="0 0 1" range="0.01 3"/>
        <inertial pos="0.4 0 0" mass="0.8" diaginertia="0.01 0.04 0.04"/>
        <body name="l3" pos="0.8 0 0">
          <joint name="c" type="hinge" axis="0 0 1" range="-3.1 3.1"/>
          <inertial pos="0.15 0 0" mass="0.3" diaginertia="0.001 0.002 0.002"/>
          <site name="tool" pos="0.3 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
LAYOUT = """
name = "planar-3r"
[robot]
mjcf = "arm3.xml"
site = "tool"
task = ["x", "y", "rz"]
[limits]
velocity = [1.0, 1.2, 2.0]
acceleration = [2.0, 2.5, 4.0]
torque = [5.0, 3.0, 1.0]
[conveyor]
origin = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
offset = 1.0
speed = 0.3
[ik]
seed = [0.4, 1.3, -0.9]
"""
SEED = np.array([0.4, 1.3, -0.9])
PHI0 = SEED.sum()  # the tool angle held on the line (the site's at the seed)
WRIST = TwoLink(l=(1.0, 0.8))


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    d = tmp_path_factory.mktemp("arm3")
    (d / "arm3.xml").write_text(MJCF)
    (d / "l.toml").write_text(LAYOUT)
    return dtl_jax.load_layout(d / "l.toml")


def test_orientation_is_held_and_derivatives_match(layout):
    lam = np.linspace(-1.0, 1.0, 41)
    prof = dtl_jax.speed_profile(layout, lam)
    assert np.all(prof.in_gtl)
    b = np.array([1.0, 0.0])
    off = 0.3 * np.array([np.cos(PHI0), np.sin(PHI0)])
    for i, x in enumerate(lam):
        w = np.array([x, 1.0]) - off
        q12, fl, fll, _, _ = WRIST.point(w, b)
        np.testing.assert_allclose(np.mod(prof.q[i, :2] - q12 + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-10)
        np.testing.assert_allclose(prof.q[i].sum(), PHI0, atol=1e-10)  # rz held
        np.testing.assert_allclose(prof.f_lam[i], [*fl, -fl.sum()], rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(prof.f_lamlam[i], [*fll, -fll.sum()], rtol=1e-8, atol=1e-9)
    assert not np.any(np.isnan(prof.vbar))
    assert np.all(prof.vbar > 0)


def test_explicit_orientation_key(layout):
    """[conveyor] orientation (w, x, y, z) overrides the seed's: the tool is held at that angle."""
    phi = 0.7
    quat = (np.cos(phi / 2), 0.0, 0.0, np.sin(phi / 2))
    lay = layout.with_conveyor(orientation=quat)
    prof = dtl_jax.speed_profile(lay, np.linspace(-0.5, 0.5, 11))
    ok = prof.in_gtl
    assert ok.sum() >= 9
    np.testing.assert_allclose(np.mod(prof.q[ok].sum(axis=1) - phi + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-10)


#: log(R R0^T) from its matrix in float64: ~1e-12 rad where it was built by Rodrigues' formula
#: from (axis, angle) and multiplied by a random R0 (measured worst 1.8e-12 over 260 cases).
LOG_TOL = 1e-10


def test_rotation_error_is_the_rotation_vector_up_to_a_half_turn():
    """The held orientation's error, log(R R0^T), against the rotation vector it was built from,
    at angles up to pi: within 1e-6 rad of a half turn it read ~0 (sin(theta) * axis vanishes
    there, as at 0), so Newton and the placement surrogate took an orientation off by pi for
    the held one. At pi itself either sign is the rotation. Its derivative is finite at 0 and pi
    and is the identity on the rotation vector (log of exp) on both sides of the switch near pi."""
    import jax
    import jax.numpy as jnp

    from dtl_jax import bench, ik

    def rodrigues(axis, theta):  # ik's Rodrigues formula, in float64
        return np.asarray(ik._axis_rotation(jnp.asarray(axis / np.linalg.norm(axis)), jnp.asarray(theta)))

    rng = np.random.default_rng(3)
    for theta in (0.0, 1e-9, 1e-3, 1.0, 2.5, np.pi - 1e-2, np.pi - 1.1e-3, np.pi - 9e-4, np.pi - 1e-6, np.pi - 1e-7, np.pi - 1e-10, np.pi):
        for _ in range(10):
            a = rng.normal(size=3)
            a /= np.linalg.norm(a)
            R0 = rodrigues(rng.normal(size=3), rng.uniform(0, 3))
            R = rodrigues(a, theta) @ R0
            got = np.asarray(ik.rotation_error(jnp.asarray(R), jnp.asarray(R0)))
            # The benchmark peers' numpy residual is the same map (at pi either sign).
            peer = bench._rotvec_err(R[None], R0[None])[0]
            assert min(np.abs(peer - got).max(), np.abs(peer + got).max() if theta == np.pi else np.inf) < LOG_TOL, (theta, peer, got)
            err = np.abs(got - theta * a).max()
            if theta == np.pi:
                err = min(err, np.abs(got + theta * a).max())
            assert err < LOG_TOL, (theta, got, theta * a)

    def rot_of(x):  # exp of a rotation vector (away from 0)
        t = jnp.linalg.norm(x)
        return ik._axis_rotation(x / t, t)

    a = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    for theta in (1.0, np.pi - 2e-3, np.pi - 5e-4):  # each side of the switch at 1e-3 rad from pi
        J = jax.jacfwd(lambda x: ik.rotation_error(rot_of(x), jnp.eye(3)))(jnp.asarray(theta * a))
        np.testing.assert_allclose(J, np.eye(3), atol=1e-9)
    for R in (jnp.eye(3), jnp.asarray(rodrigues(a, np.pi))):
        for jac in (jax.jacfwd, jax.jacrev):
            assert np.all(np.isfinite(jac(lambda m: ik.rotation_error(m, jnp.eye(3)))(R)))
