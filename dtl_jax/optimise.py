"""Differentiable DTL length: L(line; v) = total length of DTL(v), with gradients with respect to
the line's foot point and direction by the implicit function theorem on its roots.

The roots come from ``tracking.refine_intervals`` (bisection, no derivative). Each root lam_r
solves one scalar condition F(lam, foot, b) = 0, found at the root by which part of the predicate
holds with equality there:

- a speed root: eps(lam) v - 1 = 0 (or v_min(lam) - v = 0 for the gravity band's lower end);
- a joint-range end: q_i(lam) - q_i,lim = 0, with q(lam) the IK map;
- a workspace edge or a singular point: the GTL ends where the task Jacobian's rcond falls to
  ``ik.SINGULAR_RCOND``, just short of the singular surface; there F = det J(q(lam)) - det J(q_r),
  the level set of det J through the root (J is still regular, so q(lam) is differentiable; its
  large derivatives and det's small ones multiply to a finite, well-conditioned ratio).

and d lam_r = -(dF/dfoot . dfoot + dF/db . db) / (dF/dlam), every F derivative through the IK map's
own implicit-function rule (``ik.solve_ik`` with zero iterations at the converged q).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from dtl_jax import ik as _ik
from dtl_jax import linalg
from dtl_jax import robot as _robot
from dtl_jax import speed as _speed
from dtl_jax import tracking as _tracking
from dtl_jax.layout import Layout

__all__ = ["dtl_length", "line_dtl_length"]

#: Root kinds.
SPEED, SPEED_LOW, JOINT, EDGE = 0, 1, 2, 3


def _root_tangent(robot, limits, rot, seed, speed, lam_r, q_near, foot, b, dfoot, db, dspeed):
    """d lam_r for tangents (dfoot, db, dspeed) at one root (see the module docstring)."""
    line = _ik.Line(foot, b, rot)
    q_r = _ik.solve_ik(robot, line.point(lam_r), rot, q_near, _ik.STEP_ITERS)
    q_r = jax.lax.stop_gradient(q_r)

    def ik_map(lam, foot, b):
        return _ik.solve_ik(robot, foot + lam * b, rot, q_r, 0)

    def eps_parts(lam, foot, b, v):
        ln = _ik.Line(foot, b, rot)
        # q_r carries no tangent: point_speed's IK map (solve_ik at zero iterations) supplies
        # dq/d(lam, foot, b) by the implicit function theorem on the moved target.
        st = _ik.PointState(q=q_r, converged=jnp.array(True), in_range=jnp.array(True), regular=jnp.array(True), sign=jnp.array(1.0, lam.dtype))
        sp = _speed.point_speed(robot, limits, ln, lam, st, seed)
        return sp.eps * v - 1.0, sp.vmin - v

    # Which condition holds at the root: the one closest to equality, each measured relative to its scale.
    (f_eps, f_vmin) = eps_parts(lam_r, foot, b, speed)
    lo, hi = jnp.asarray(robot.q_lower, q_r.dtype), jnp.asarray(robot.q_upper, q_r.dtype)
    qw, _ = _ik.wrap_to_range(robot, q_r)
    d_lo, d_hi = jnp.abs(qw - lo), jnp.abs(qw - hi)
    dist = jnp.minimum(jnp.where(jnp.isfinite(d_lo), d_lo, jnp.inf), jnp.where(jnp.isfinite(d_hi), d_hi, jnp.inf))
    d_joint, joint_i = jnp.min(dist), jnp.argmin(dist)
    at_hi = d_hi[joint_i] < d_lo[joint_i]
    tol = jnp.sqrt(jnp.finfo(q_r.dtype).eps)
    moving = speed > 0  # speed 0 (the GTL) has no speed roots
    score = jnp.stack([
        jnp.where(moving, jnp.abs(f_eps), jnp.inf),
        jnp.where(moving & jnp.isfinite(f_vmin), jnp.abs(f_vmin) / jnp.where(moving, speed, 1.0), jnp.inf),
        d_joint,
    ])
    # Near a singular configuration the boundary is the singular surface (a joint range ending at
    # the same place, as q2 = 0 at the two-link's outer edge, has an ill-conditioned derivative).
    J = _ik.task_jacobian(robot, _robot.site_jacobian(robot, q_r))
    near_singular = linalg.rcond(J) < 10 * _ik.singular_rcond(robot)
    kind = jnp.where((jnp.min(score) < tol) & ~near_singular, jnp.argmin(score), EDGE)

    def joint_F(lam, foot, b):
        qq = ik_map(lam, foot, b)
        return qq[joint_i] - jnp.where(at_hi, hi[joint_i], lo[joint_i])

    def det_F(lam, foot, b):
        qq = ik_map(lam, foot, b)
        return linalg.det(_ik.task_jacobian(robot, _robot.site_jacobian(robot, qq)))

    def conditions(lam, foot, b, v):
        f_e, f_m = eps_parts(lam, foot, b, v)
        return jnp.stack([f_e, f_m, joint_F(lam, foot, b), det_F(lam, foot, b)])

    # Two forward passes give every condition's derivatives: along the tangents and along lam.
    primals = (lam_r, foot, b, speed)
    _, d_th = jax.jvp(conditions, primals, (jnp.zeros_like(lam_r), dfoot, db, dspeed))
    _, d_lam = jax.jvp(conditions, primals, (jnp.ones_like(lam_r), jnp.zeros_like(foot), jnp.zeros_like(b), jnp.zeros_like(speed)))
    ok = jnp.isfinite(d_lam) & (jnp.abs(d_lam) > 0) & jnp.isfinite(d_th)
    by_condition = jnp.where(ok, -d_th / jnp.where(ok, d_lam, 1.0), 0.0)

    return by_condition[kind]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def line_dtl_length(robot, limits, rot, seed, lam, speed, foot, b):
    """Total DTL(v) length [m] of the line foot + lam b: a jax function, differentiable in speed,
    foot and b (the other arguments are held constant: their tangents are ignored).

    Args:
        robot: the arm (static).
        limits: joint limits.
        rot: (3, 3) the held tool orientation.
        seed: (n,) IK seed.
        lam: (N,) the bracketing grid [m].
        speed: v [m/s]; 0 gives the GTL length.
        foot: (3,) the line's foot point [m].
        b: (3,) its unit direction.
    """
    return _intervals(robot, limits, rot, seed, lam, speed, foot, b)[0].length()


def _intervals(robot, limits, rot, seed, lam, speed, foot, b):
    line = _ik.Line(foot, b, rot)
    states, sp = _speed.evaluate_line(robot, limits, line, lam, seed)
    iv = _tracking.refine_intervals(robot, limits, line, lam, seed, states, sp, speed)
    return iv, states


@line_dtl_length.defjvp
def _line_dtl_length_jvp(robot, primals, tangents):
    limits, rot, seed, lam, speed, foot, b = primals
    dspeed, dfoot, db = tangents[4], tangents[5], tangents[6]
    iv, states = _intervals(robot, limits, rot, seed, lam, speed, foot, b)
    K = iv.start.shape[0]
    real = jnp.arange(K) < iv.count
    roots = jnp.concatenate([iv.start, iv.end])
    sign = jnp.concatenate([-jnp.ones(K), jnp.ones(K)]).astype(foot.dtype)
    mask = jnp.concatenate([real, real])
    # Start Newton at each root from the nearest grid point inside the interval.
    inside = jnp.where(sign < 0, jnp.searchsorted(lam, roots, side="left"), jnp.searchsorted(lam, roots, side="right") - 1)
    inside = jnp.clip(inside, 0, lam.shape[0] - 1)
    # A root at the grid's end is the search range's end, not a condition: no derivative.
    at_grid_end = (roots <= lam[0]) | (roots >= lam[-1])
    tan = jax.vmap(lambda r, qn: _root_tangent(robot, limits, rot, seed, speed, r, qn, foot, b, dfoot, db, dspeed))(roots, states.q[inside])
    tan = jnp.where(mask & ~at_grid_end, tan, 0.0)
    return iv.length(), jnp.sum(sign * tan)


_length_jit = jax.jit(line_dtl_length, static_argnums=0)


def dtl_length(layout: Layout, speed: float | None = None, *, grid: int = _tracking.GRID):
    """The DTL(v) length [m] of the layout's line, and that length as a function of the line.

    Returns:
        (length, f) with ``f(foot, b, v)`` a jax function of the line's (3,) foot point [m], (3,)
        unit direction and the speed [m/s], giving the DTL length [m] with the layout's robot,
        limits, orientation, seed and search grid held fixed. Differentiate it in forward mode
        (``jax.jvp``, ``jax.jacfwd``): the roots' implicit-function rule is a JVP. It is compiled
        once per robot, grid size and dtype, and may be vmapped over lines and speeds.
    """
    v = layout.conveyor.speed if speed is None else float(speed)
    dtype = jnp.result_type(float)
    rob = layout.robot
    lam = jnp.linspace(*_tracking.search_range(layout), grid, dtype=dtype)
    line = _speed.line_of(layout, dtype)
    lim, seed = _speed.limits_of(layout, dtype), jnp.asarray(_speed.seed_of(layout, rob), dtype)

    def f(foot, b, v):
        return _length_jit(rob, lim, line.rot, seed, lam, jnp.asarray(v, dtype), jnp.asarray(foot, dtype), jnp.asarray(b, dtype))

    return float(f(line.foot, line.direction, v)), f
