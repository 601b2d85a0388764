"""The IK map lam -> q = f(lam) along a conveyor line, differentiable by the implicit function theorem.

``solve_ik`` runs damped Newton on the MJX site Jacobian; its ``custom_jvp`` gives
``dq = J(q)^-1 dt`` at the converged q (eq. (12)), so ``jax.jacfwd`` yields exact f_lam and, applied
twice, f_lamlam, never by differentiating the iterations. ``ik_along_line`` follows one branch along
a line by continuation (a ``lax.scan`` outward from the point nearest the seed).
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.spatial.transform import Rotation
import numpy as np

from dtl_jax import linalg
from dtl_jax import robot as _robot
from dtl_jax.robot import Robot

#: A configuration is singular when the task Jacobian's reciprocal Frobenius condition number
#: 1 / (||J||_F ||J^-1||_F) (within a factor n of sigma_min / sigma_max) is below this.
SINGULAR_RCOND = {np.dtype("float64"): 1e-6, np.dtype("float32"): 1e-4}

#: Newton iterations for one continuation step, for the first point (per homotopy step), and in root refinement.
STEP_ITERS = 8
HOMOTOPY_STEPS = 16
HOMOTOPY_ITERS = 4
#: A homotopy step whose residual stays above this [m per m of 1 + reach] did not reach its target.
HOMOTOPY_MISS = 1e-3

#: Grid points, evenly spread, also solved from the seed in case the line's point nearest the
#: seed is out of reach: the walk then starts at the nearest of them that converged.
START_CANDIDATES = 8

#: Grid points at the middles of equal cells of a line's stretch within reach, solved from the
#: seed where the first walk is past a break (:func:`walk_pieces`): a piece
#: of the GTL there is found when it holds one, i.e. when it is longer than 1/17 of the stretch
#: (2/17 reach through the first joint's axis: the paper arm's piece [1.73, 2] on the line through
#: its base is 0.27 m). Odd, so that one lies at the stretch's middle, the foot of the
#: perpendicular from the first joint's anchor: where a line grazing the workspace meets it (a
#: 25 mm GTL 0.1 mm inside a yaw-pitch-pitch arm's reach lay between two of 16 and was lost).
PIECE_CANDIDATES = 17
#: Homotopies per batch when solving candidates past a break (``walk_pieces``).
PIECE_BLOCK = 64

#: Largest Newton step (2-norm, in rad or m): keeps a step on the current branch.
MAX_STEP = 0.3

#: The walk's Newton loops (see ``_newton``): "while" (a ``while_loop`` that stops once every
#: batch member has converged: two or three iterations with the walk's predictor) or "fixed" (all
#: ``iters`` iterations unrolled, those after convergence masked to no-ops: more arithmetic, no
#: loop and no loop condition, which on a GPU goes back to the host every iteration). Both give
#: the same q. The choice is a static argument (``ik_along_line``'s ``newton``), defaulted per
#: JAX platform by :func:`default_newton`.
NEWTON_LOOPS = ("while", "fixed")
#: Iterations of the walk's "while" loop run before it, unrolled (see ``_newton``).
WHILE_UNROLLED = 2


def converge_tol(robot: Robot) -> float:
    """Residual [m] below which Newton has converged: 1e-2 sqrt(eps) (1 + reach)."""
    eps = float(jnp.finfo(robot.dtype).eps)
    return 1e-2 * np.sqrt(eps) * (1.0 + robot.reach)


def stop_tol(robot: Robot) -> float:
    """Residual [m] at which Newton stops early: near FK's rounding floor in float64
    (64 eps (1 + reach), so that q is as exact as its finite differences need), and in float32
    (where that floor is close to ``converge_tol``) an eighth of ``converge_tol``."""
    eps = float(jnp.finfo(robot.dtype).eps)
    return min(converge_tol(robot) / 8, 64 * eps * (1.0 + robot.reach))


def singular_rcond(robot: Robot) -> float:
    return SINGULAR_RCOND[np.dtype(robot.dtype)]


class Line(NamedTuple):
    """A conveyor line p(lam) = foot + lam * direction with fixed tool orientation (a pytree).

    Every path (:class:`Line`, :class:`Arc`) gives, at lam: ``point`` (3,) [m], ``tangent`` (3,)
    dp/dlam (unit: lam is arc length), ``curvature`` (3,) d2p/dlam2 [1/m], ``rotation`` (3, 3)
    the held tool orientation, ``angular_rate`` (3,) its rate per unit lam [rad/m] (world
    frame), and ``nearest(p)``: the lam of the path point nearest p.

    Attributes:
        foot: (3,) p(0) [m].
        direction: (3,) unit vector b.
        rot: (3, 3) fixed tool orientation (world from site), used by rotation task coordinates.
    """

    foot: jax.Array
    direction: jax.Array
    rot: jax.Array

    def point(self, lam: jax.Array) -> jax.Array:
        """(3,) p(lam) [m]."""
        return self.foot + lam * self.direction

    def tangent(self, lam: jax.Array) -> jax.Array:
        return self.direction

    def curvature(self, lam: jax.Array) -> jax.Array:
        return jnp.zeros_like(self.direction)

    def rotation(self, lam: jax.Array) -> jax.Array:
        return self.rot

    def angular_rate(self, lam: jax.Array) -> jax.Array:
        return jnp.zeros_like(self.direction)

    def gap(self, lam: jax.Array, p: jax.Array) -> jax.Array:
        """|lam - lam_p| [m] to the lam of p's projection on the line."""
        return jnp.abs(lam - jnp.dot(p - self.foot, self.direction))


def _axis_rotation(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues), (3, 3)."""
    K = jnp.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], dtype=axis.dtype)
    return jnp.eye(3, dtype=axis.dtype) + jnp.sin(angle) * K + (1 - jnp.cos(angle)) * linalg.matmul(K, K)


class Arc(NamedTuple):
    """A circular conveyor arc (a pytree): p(lam) = centre + r (cos(lam/r) start + sin(lam/r)
    axis x start), lam the arc length [m]; the part travels counter-clockwise about ``axis``.

    Attributes:
        centre: (3,) [m]; axis: (3,) unit; start: (3,) unit, perpendicular to axis.
        radius: r [m] (scalar).
        rot: (3, 3) the tool orientation at lam = 0 (world from site).
        turns: 1.0 where the held orientation turns about ``axis`` with the part (a turntable:
            R(lam) = Rot(axis, lam / r) rot), 0.0 where it stays fixed (a number, not a flag, so
            that either is the same compiled program).
    """

    centre: jax.Array
    axis: jax.Array
    start: jax.Array
    radius: jax.Array
    rot: jax.Array
    turns: jax.Array

    def _frame(self, lam):
        t = lam / self.radius
        e2 = jnp.cross(self.axis, self.start)
        return jnp.cos(t), jnp.sin(t), e2

    def point(self, lam: jax.Array) -> jax.Array:
        c, s, e2 = self._frame(lam)
        return self.centre + self.radius * (c * self.start + s * e2)

    def tangent(self, lam: jax.Array) -> jax.Array:
        c, s, e2 = self._frame(lam)
        return -s * self.start + c * e2

    def curvature(self, lam: jax.Array) -> jax.Array:
        c, s, e2 = self._frame(lam)
        return -(c * self.start + s * e2) / self.radius

    def rotation(self, lam: jax.Array) -> jax.Array:
        return linalg.matmul(_axis_rotation(self.axis, self.turns * lam / self.radius), self.rot)

    def angular_rate(self, lam: jax.Array) -> jax.Array:
        return self.turns * self.axis / self.radius

    def gap(self, lam: jax.Array, p: jax.Array) -> jax.Array:
        """|lam - lam_p| [m] the shorter way round the circle, to the lam of p's projection on
        it: lam past pi r (a search range across the seam) is the same point as lam - 2 pi r."""
        d = p - self.centre
        e2 = jnp.cross(self.axis, self.start)
        turn = 2 * jnp.pi * self.radius
        g = lam - self.radius * jnp.arctan2(jnp.dot(d, e2), jnp.dot(d, self.start))
        return jnp.abs(g - turn * jnp.round(g / turn))


def line_rhs(robot: Robot, line, lam) -> jax.Array:
    """(n,) the held task coordinates' rate along the path per unit lam at ``lam``: [p_lam; w]
    (eq. (7); [b; 0] on a line)."""
    return jnp.concatenate([line.tangent(lam), line.angular_rate(lam)])[jnp.array(robot.task_rows)]


def line_rhs_lam(robot: Robot, line, lam) -> jax.Array:
    """(n,) its derivative in lam: [p_lamlam; 0] (the angular rate is constant on both paths)."""
    p2 = line.curvature(lam)
    return jnp.concatenate([p2, jnp.zeros_like(p2)])[jnp.array(robot.task_rows)]


def rotation_error(rot: jax.Array, target_rot: jax.Array) -> jax.Array:
    """(3,) rotation vector phi = log(R R0^T) [rad], world frame; finite gradients at phi = 0.

    Its time derivative at phi = 0 is the site's angular velocity, so the angular rows of the site
    Jacobian are d phi / dq on the line (where the held orientation is reached).
    """
    E = linalg.matmul(rot, target_rot.T)
    v = 0.5 * jnp.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])  # sin(theta) * axis
    c = 0.5 * (jnp.trace(E) - 1.0)
    s2 = v @ v
    small = s2 < 1e-12
    s = jnp.sqrt(jnp.where(small, 1.0, s2))  # double where: no NaN gradient from sqrt at 0
    factor = jnp.where(small, 1.0 + s2 / 6.0, jnp.arctan2(s, c) / s)  # theta / sin(theta)
    # Near a half turn sin(theta) * axis vanishes too (it read ~0 within 1e-6 rad of pi, where
    # the error is pi): there the axis comes from the symmetric part, (E + E^T) / 2 =
    # c I + (1 - c) a a^T, by its largest diagonal entry, signed along v (either sign at pi).
    half = c < -0.5
    B = (0.5 * (E + E.T) - c * jnp.eye(3, dtype=E.dtype)) / jnp.where(half, 1.0 - c, 1.0)
    i = jnp.argmax(jnp.diagonal(B))
    col = B[:, i] / jnp.sqrt(jnp.where(half, jnp.maximum(B[i, i], 1e-30), 1.0))  # B_ii >= 1/3 there
    axis = jnp.where(col @ v < 0, -col, col)
    near = half & (s2 < 1e-6)  # within 1e-3 rad of pi; farther, theta / sin(theta) * v is as accurate
    sin_t = jnp.sqrt(jnp.where(near & (s2 > 0), s2, 1.0))  # double where: at pi exactly, sqrt(0)
    theta = jnp.arctan2(jnp.where(near & (s2 > 0), sin_t, 0.0), c)
    return jnp.where(near, theta * axis, factor * v)


def residual(robot: Robot, pos: jax.Array, rot: jax.Array, target: jax.Array, target_rot: jax.Array) -> jax.Array:
    """Task residual (n,): the held coordinates of [pos - target; log(R R0^T)]."""
    if robot.has_rotation:
        full = jnp.concatenate([pos - target, rotation_error(rot, target_rot)])
    else:
        full = pos - target
    return full[jnp.array(robot.task_rows)]


def task_jacobian(robot: Robot, jac6: jax.Array) -> jax.Array:
    """(n, n) task Jacobian: the held rows of the stacked site Jacobian (6, n)."""
    return jac6[jnp.array(robot.task_rows)]


def _newton(robot: Robot, target: jax.Array, target_rot: jax.Array, q: jax.Array, iters, max_iters: int | None = None, unrolled: int = 0, loop: str = "while") -> tuple[jax.Array, tuple[jax.Array, jax.Array, jax.Array]]:
    """At most ``iters`` damped Newton steps; stops once the residual is below ``stop_tol``.

    ``iters`` may be traced when ``max_iters`` (static, >= iters) bounds it. ``loop`` (static):
    one of ``NEWTON_LOOPS``. With the "while" loop, the first ``unrolled`` (static) iterations run
    straight-line before it: the same iterates, without the loop's per-iteration cost where nearly
    every call stops (the walk's).

    Returns q and the site pose and Jacobian at q (position, rotation, (6, n) Jacobian): each
    iteration evaluates the kinematics at its q before stepping, and the last one does not step,
    so the pose needs no second kinematics pass.
    """
    n = robot.n
    tol = stop_tol(robot)
    max_iters = iters if max_iters is None else max_iters
    # A target farther (in the held position coordinates) from the first joint than the reach
    # bound plus the tolerance cannot be reached: one evaluation, no steps.
    pos_rows = [r for r in robot.task_rows if r < 3]
    if pos_rows:
        base = jnp.asarray(robot.base, target.dtype)
        gap = jnp.linalg.norm((target - base)[jnp.array(pos_rows)])
        hopeless = gap > robot.reach + converge_tol(robot)
    else:
        hopeless = jnp.asarray(False)

    def evaluate(q, k):
        """The kinematics at the k-th iterate q, its residual, and whether to stop there."""
        pose = _robot.site_pose_and_jacobian(robot, q)
        r = residual(robot, pose[0], pose[1], target, target_rot)
        done = (jnp.linalg.norm(r) < tol) | (k >= iters) | hopeless
        return q, k, done, pose, r

    def step(q, done, pose, r):
        """The Newton step from iterate q (its kinematics ``pose``, residual r); 0 where it
        stopped (``done``) or the step is not finite."""
        J = task_jacobian(robot, pose[2])
        JtJ = linalg.gram(J)
        # Tiny Levenberg damping: no effect at regular points, keeps the step finite at singular ones.
        mu = 1e-9 * (jnp.trace(JtJ) / n + 1e-12)
        dq = linalg.solve_spd(JtJ + mu * jnp.eye(n, dtype=q.dtype), linalg.matvec(J.T, r))
        norm = jnp.linalg.norm(dq)
        dq = dq * jnp.minimum(1.0, MAX_STEP / jnp.where(norm > 0, norm, 1.0))
        return jnp.where(jnp.all(jnp.isfinite(dq)) & ~done, dq, 0.0)

    def body(c):
        """One step from an iterate that has not stopped (a no-op on one that has), then the
        kinematics at the new iterate."""
        q, k, done, pose, r = c
        nxt = evaluate(q - step(q, done, pose, r), k + 1)
        # A stopped iterate stays, with its kinematics (the same values: no second evaluation needed).
        return jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), c, nxt)

    if loop == "while" and unrolled == 0:
        # One copy of the kinematics in the program (homotopies, refinement): each pass
        # evaluates at its iterate, then steps from it unless it stops there; the same iterates.
        zero = jnp.zeros((), target.dtype)
        pose0 = (jnp.zeros(3, q.dtype) + zero, jnp.eye(3, dtype=q.dtype) + zero, jnp.zeros((6, n), q.dtype) + zero)

        def compact(c):
            q, k, _, _, _ = c
            _, _, done, pose, r = evaluate(q, k)
            return q - step(q, done, pose, r), jnp.where(done, k, k + 1), done, pose, r

        c = jax.lax.while_loop(lambda c: ~c[2], compact, (q, jnp.asarray(0), jnp.asarray(False), pose0, jnp.zeros(len(robot.task_rows), q.dtype) + zero))
        return c[0], c[3]
    # Under vmap this runs until every batch member has stopped (or ``iters``): with the
    # continuation's predictor that is two or three iterations instead of ``iters``.
    c = evaluate(q, jnp.asarray(0))
    if loop == "fixed":
        c = jax.lax.fori_loop(0, max_iters, lambda _, c: body(c), c, unroll=True)
        return c[0], c[3]
    if loop != "while":
        raise ValueError(f"newton must be one of {NEWTON_LOOPS}, got {loop!r}")
    # On CPU the walk's point costs 182 -> 144 ns (two-link) so; elsewhere (homotopies, refinement)
    # the loop alone: the unrolled bodies would only grow those programs.
    for _ in range(min(unrolled, max_iters + 1) - 1):
        c = body(c)
    c = jax.lax.while_loop(lambda c: ~c[2], body, c)
    return c[0], c[3]


def joint_gap(robot: Robot, a: jax.Array, b: jax.Array) -> jax.Array:
    """(n,) |a - b| per joint [rad or m], for a hinge on the circle (in [0, pi])."""
    return jnp.where(jnp.asarray(robot.hinge), jnp.abs(jnp.mod(a - b + jnp.pi, 2 * jnp.pi) - jnp.pi), jnp.abs(a - b))


def range_end_distances(robot: Robot, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(n,), (n,): each joint's distance [rad or m] to the low and the high end of its range (inf
    where that end is unlimited); for a hinge measured on the circle, so that a q a hair past an
    end (which ``wrap_to_range`` cannot bring inside) is a hair from it."""
    lo = jnp.asarray(robot.q_lower, q.dtype)
    hi = jnp.asarray(robot.q_upper, q.dtype)

    def dist(end):
        fin = jnp.isfinite(end)
        return jnp.where(fin, joint_gap(robot, q, jnp.where(fin, end, 0.0)), jnp.inf)

    return dist(lo), dist(hi)


def range_violation(robot: Robot, q: jax.Array) -> jax.Array:
    """(n,) signed distance of each joint outside its range [rad or m]: + above, - below, 0 inside.

    For a hinge whose range is narrower than a turn the distance is on the circle (to the nearer
    end, either way round), so its derivative in q is 1 wherever it is not 0.
    """
    lo = jnp.asarray(robot.q_lower, q.dtype)
    hi = jnp.asarray(robot.q_upper, q.dtype)
    two_pi = 2 * jnp.pi
    fin = jnp.isfinite(lo) & jnp.isfinite(hi)
    lo_f, hi_f = jnp.where(fin, lo, 0.0), jnp.where(fin, hi, 0.0)
    # Slides (and one-sided ranges): the plain distance.
    plain = jnp.where(jnp.isfinite(hi) & (q > hi), q - hi, 0.0) + jnp.where(jnp.isfinite(lo) & (q < lo), q - lo, 0.0)
    circ = jnp.asarray(robot.hinge) & fin & (hi_f - lo_f < two_pi)
    m = jnp.mod(q - lo_f, two_pi)  # position past lo, in [0, 2 pi)
    width = hi_f - lo_f
    above, below = m - width, two_pi - m  # how far past hi, and how far short of lo (going round)
    on_circle = jnp.where(m <= width, 0.0, jnp.where(above <= below, above, -below))
    wide = jnp.asarray(robot.hinge) & fin & ~circ  # a range of a turn or more: every angle is in it
    return jnp.where(circ, on_circle, jnp.where(wide, 0.0, plain))


class RangeStops(NamedTuple):
    """:func:`range_stops` along a grid of N points (n joints)."""

    stop: jax.Array  # (N - 1,) bool: a joint reaches its range end between points i and i + 1
    turns: jax.Array  # (N, n): the continuous angle theta = q + 2 pi turns (0 for slides)
    # (N - 1,) bool: the stop in cell i is found walking from point i + 1 towards i (the interval
    # on its right is the one kept whole), else from point i towards i + 1.
    from_right: jax.Array
    walk_lo: jax.Array  # (N - 1, n): the shifts k (theta + 2 pi k in the range) of the interval walked from
    walk_hi: jax.Array  # (N - 1, n): their upper end (+-inf where a range end is unlimited)
    # bool: the interval ending at the last point and the one starting at the first are one
    # motion joined end to first (a closed path's seam, the same point: one configuration, on
    # one branch, and one shift fits both; ``tracking._wrap``).
    seam: jax.Array
    # (N - 1,) bool: neighbours in the GTL reached by different walks that are one motion
    # (:func:`walk_junctions`; all False where the caller gave none): not cut there.
    joined: jax.Array
    # (N - 1, n): at a cut in cell i, the shifts of the interval starting at point i + 1 (those of
    # the one ending at point i are walk_lo/walk_hi's): an end in the cut's cell stays in them.
    rise_lo: jax.Array
    rise_hi: jax.Array


def _shifts(robot: Robot, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(n,), (n,): the turns m with q + 2 pi m in each joint's range (an integer range; -inf, inf
    for slides, whose q is never shifted, and for unlimited ends), a rounding's worth of
    ``RANGE_SHIFT_TOL`` wide at each end."""
    lo = jnp.asarray(robot.q_lower, q.dtype)
    hi = jnp.asarray(robot.q_upper, q.dtype)
    two_pi = 2 * jnp.pi
    tol = RANGE_SHIFT_TOL * jnp.finfo(q.dtype).eps
    hinge = jnp.asarray(robot.hinge)
    a = jnp.where(jnp.isfinite(lo), jnp.ceil((jnp.where(jnp.isfinite(lo), lo, 0.0) - q) / two_pi - tol), -jnp.inf)
    b = jnp.where(jnp.isfinite(hi), jnp.floor((jnp.where(jnp.isfinite(hi), hi, 0.0) - q) / two_pi + tol), jnp.inf)
    return jnp.where(hinge, a, -jnp.inf), jnp.where(hinge, b, jnp.inf)


def _turns_between(robot: Robot, q_a: jax.Array, q_b: jax.Array) -> jax.Array:
    """(n,) whole turns to add to q_b so that it continues q_a (neighbours on one branch move
    less than half a turn): 0 for slides."""
    return jnp.where(jnp.asarray(robot.hinge), jnp.round((q_a - q_b) / (2 * jnp.pi)), 0.0)


#: Rounding allowed [machine epsilons, of turns] where an angle sits at a range end.
RANGE_SHIFT_TOL = 16
#: A closed path's two grid ends (one point) are one configuration where every joint agrees to
#: this [rad, or m for slides] after whole turns: two solves of one branch agree to about
#: converge_tol / |J| (1e-5 in float32), two branches at a regular point differ by far more.
SEAM_Q_TOL = 1e-3


def motion_cuts(states: PointState, joined=None) -> jax.Array:
    """(N - 1,) bool: where grid points i and i + 1 are not one tracking motion: either is out of
    the GTL, det J changes sign between them (a singular point) or different walks reached them
    (unless ``joined``, (N - 1,) bool from :func:`walk_junctions`, says they are one branch)."""
    one_walk = states.piece[:-1] == states.piece[1:]
    if joined is not None:
        one_walk = one_walk | joined
    return ~(_one_branch_neighbours(states) & one_walk)


def _one_branch_neighbours(states: PointState) -> jax.Array:
    """(N - 1,) bool: grid points i and i + 1 both in the GTL with one det J sign."""
    return states.valid[:-1] & states.valid[1:] & (states.sign[:-1] * states.sign[1:] > 0)


def line_stops(robot: Robot, line: Line, lam: jax.Array, states: PointState, slots: int, hold: jax.Array | None = None) -> RangeStops:
    """:func:`range_stops` of a grid's states with its :func:`walk_junctions` (``slots`` of
    them, static), round a whole circle (:func:`closed_grid`), for the intervals of ``hold``
    ((N,) bool: a DTL's points; None: the GTL's): what the refinement and the placement search
    both split at."""
    return range_stops(robot, states, closed_grid(line, lam), joined=walk_junctions(robot, line, lam, states, slots), hold=hold)


def walk_junctions(robot: Robot, line: Line, lam: jax.Array, states: PointState, slots: int) -> jax.Array:
    """(N - 1,) bool: neighbours in the GTL with one det J sign, reached by different walks
    (``walk_pieces``), that are on one branch: Newton from the left one's q lands on the right
    one's, to ``SAME_CARRY`` with hinges on the circle (each point's q is its own wrap: where a
    range is a turn wide two walks may hold one angle a turn apart). The first ``slots`` (static)
    such neighbours are tried; any beyond count as a change of branch."""
    touch = _one_branch_neighbours(states) & (states.piece[:-1] != states.piece[1:])
    (jk,) = jnp.nonzero(touch, size=slots, fill_value=0)
    st_k = jax.vmap(lambda k: solve_point(robot, line, lam[k + 1], states.q[k]))(jk)
    same = st_k.converged & (jnp.max(joint_gap(robot, st_k.q, states.q[jk + 1]), axis=-1) <= SAME_CARRY)
    return jnp.zeros_like(touch).at[jk].set(touch[jk] & same)


def range_stops(robot: Robot, states: PointState, closed=False, split_round: bool | None = None, joined=None, hold=None) -> RangeStops:
    """Where a tracking motion along a grid hits a joint's range end that every point's own check
    passes: a hinge moves continuously, so a range of a turn or more (say [-pi, pi]) holds every
    angle after a shift by 2 pi, but the joint cannot jump a turn mid-track; nor can one whose
    range is a little less than a turn pass the gap between its ends that the grid stepped over.

    Along each run of neighbours (between :func:`motion_cuts`), the continuous angle theta (the
    points' q unwrapped) must stay in the range after one shift 2 pi k for a whole interval.
    Where a range is wider than a turn the split could lie anywhere where two shifts overlap, so
    it is placed canonically: the run's longest stretch that one shift holds (in grid points,
    the first of equals) is one interval, whole; from its end on each interval runs as far as
    one shift fits, and so, mirrored, from its start back (stretches of equal length elsewhere
    may be cut). On a closed path (``closed``: the grid is a whole turn, its ends one point) where
    the two ends are one configuration, the grid is taken round: from a cut, or where there is
    none from the circle's longest stretch, so that where the seam lies changes nothing; a joint
    with both range ends finite that gains a turn round it stops there (one lap), one with an
    unlimited end laps on. (Only where some hinge's range is a turn wide, ``TURN_RANGE``:
    elsewhere each point allows one shift at most, and the split along the grid is the same.) A
    function of the GTL's states and the points held (``hold``): a DTL's pieces are each split by
    themselves, so that one that one shift holds stays whole where the GTL's canonical split (or a
    whole circle's lap) would cut it; such a piece then lies in no one GTL interval.

    Args:
        robot: the arm (static).
        states: (N,) the grid's states (each point's own wrap in ``q``).
        closed: bool (traced, or False: no closed-path pass is built), from :func:`closed_grid`.
        split_round: (static) whether a closed path's split round the circle is built: None
            where some hinge's range is a turn wide (elsewhere it gives the split along the
            grid, which tests/test_ik.py checks by building it anyway).
        joined: (N - 1,) bool, :func:`walk_junctions`: where two walks meet on one branch the
            motion runs on (else every change of walk is a cut).
        hold: (N,) bool, the points of the intervals split (a DTL's predicate, within the
            GTL; None: the GTL's): a cell with a point out of it is a cut.

    Returns:
        RangeStops: the stops (never at a cut), per point the turns, per cell the side and the
        shifts for finding the stop between grid points (``tracking.refine_intervals``), and
        whether the seam joins.
    """
    q = states.q
    N = q.shape[0]
    joined = jnp.zeros(N - 1, bool) if joined is None else jnp.asarray(joined)
    cut = motion_cuts(states, joined)
    held = states.valid
    if hold is not None:  # (a DTL's pieces are each split by themselves)
        held = held & jnp.asarray(hold)
        cut = cut | ~(held[:-1] & held[1:])
    sp = _split(robot, q, cut)
    # The seam joins where the two ends are one configuration (q[0] continues q[-1]: the same
    # branch; the walks that reached them may differ, as the walk from the seed does not run
    # through it); where one shift fits both sides is settled round the circle below (only a
    # whole circle's seam is ever joined: off one, the flag is read by nothing).
    tb = _turns_between(robot, q[-1], q[0])
    same = jnp.all(jnp.abs(q[0] + 2 * jnp.pi * tb - q[-1]) <= SEAM_Q_TOL) & (states.sign[0] * states.sign[-1] > 0)
    bounded, turn = _turn_ranges(robot)
    if closed is False or not (np.any(turn) if split_round is None else split_round):
        # (Off a closed path the seam joins nothing. Where no range is a turn wide, every point
        # allows at most one shift: the stops are where it changes, wherever a scan starts,
        # and a joint gaining a turn round a circle passes its range's gap, a stop on the grid.)
        return RangeStops(sp.stop, sp.t, sp.from_right, sp.walk_lo, sp.walk_hi, same, joined, sp.own_lo[1:], sp.own_hi[1:])
    # Round the circle (M points, M cells; the grid's last point is its first): the points K
    # times over, then the grid rolled to start after the first cut, or where there is none at
    # the longest stretch round and round it, and split there; its last cell (back to its start)
    # is a stop where that stretch is not the whole turn, or a joint gains turns round it.
    # A stretch round and round is endless where no joint with both range ends finite gains a
    # turn per lap; else it spans at most W / 2 pi + 1 laps (W the widest such range): K laps
    # hold it from every start in the first, so that the longest is found, not the first of
    # those reaching a cap (capped at a lap, the first in grid order: where the seam lies).
    M = N - 1
    K = min(int(np.ceil(np.max(np.where(turn, np.asarray(robot.q_upper, float) - np.asarray(robot.q_lower, float), 0.0)) / (2 * np.pi))) + 2, MAX_LAPS)
    cyc = jnp.asarray(closed) & same & held[0] & held[-1]
    qd = jnp.concatenate([q[:M]] * K + [q[:1]])
    cutd = jnp.concatenate([cut] * K)
    fd = _reach(robot, qd, cutd)[3]
    r_long = jnp.argmax(jnp.minimum(fd[:M] - jnp.arange(M), (K - 1) * M))
    r = jnp.where(jnp.any(cut), (jnp.argmax(cut) + 1) % M, r_long)
    j = r + jnp.arange(M + 1)
    qr = qd[j]
    sr = _split(robot, qr, cutd[j[:-1]])
    # (Also where one shift holds the whole turn but a joint gains turns round it: the turn
    # from the rolled start back to it is then one interval, not a motion round and round.)
    # (A joint with an unlimited end fits a shift over any stretch: it may lap.)
    laps = jnp.any((sr.t[M] != sr.t[0]) & bounded)
    wrap = ~jnp.any(cut) & ((sr.f[0] < M) | laps)
    stop_r = sr.stop.at[M - 1].set(sr.stop[M - 1] | wrap)
    right_r = sr.from_right.at[M - 1].set(sr.from_right[M - 1] | wrap)
    lo_r = sr.walk_lo.at[M - 1].set(jnp.where(wrap, sr.f_lo[sr.f[0]], sr.walk_lo[M - 1]))
    hi_r = sr.walk_hi.at[M - 1].set(jnp.where(wrap, sr.f_hi[sr.f[0]], sr.walk_hi[M - 1]))
    # Back to the grid: cell c is rolled cell c - r, point i rolled point i - r (mod M; the last
    # point as the first, the rolled start's frame, from which the cell before it is walked).
    cells = (jnp.arange(M) - r) % M
    pts = jnp.concatenate([cells, ((M - r) % M)[None]])
    t_o = sr.t[pts] + jax.vmap(lambda qa, qb: _turns_between(robot, qa, qb))(qr[pts], q)
    pick = lambda x_c, x_l: jnp.where(cyc, x_c, x_l)  # noqa: E731
    # (the interval from rolled point M, the last, is the one from its first: the rolled start)
    rise_lo_r = jnp.concatenate([sr.own_lo[1:M], sr.own_lo[:1]])
    rise_hi_r = jnp.concatenate([sr.own_hi[1:M], sr.own_hi[:1]])
    return RangeStops(pick(stop_r[cells], sp.stop), pick(t_o, sp.t), pick(right_r[cells], sp.from_right),
                      pick(lo_r[cells], sp.walk_lo), pick(hi_r[cells], sp.walk_hi), cyc, joined,
                      pick(rise_lo_r[cells], sp.own_lo[1:]), pick(rise_hi_r[cells], sp.own_hi[1:]))


#: Laps of a whole circle's grid searched for its longest stretch round and round (static, to
#: bound the program): enough where no range with both ends finite is wider than MAX_LAPS - 2
#: turns; with a wider one stretches are measured up to MAX_LAPS - 1 laps, and of those reaching
#: that the first in grid order is taken (where the seam lies may then move the lap's stop).
MAX_LAPS = 8
#: A hinge's range this wide or wider [rad], both ends finite, may hold an angle with two shifts
#: (a turn, less the ends' rounding ``RANGE_SHIFT_TOL`` with a wide margin).
TURN_RANGE = 2 * np.pi * (1 - 1e-3)


def _turn_ranges(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(n,) bool, static: the hinges with both range ends finite, and those of them whose range
    is ``TURN_RANGE`` or wider."""
    lo, hi = np.asarray(robot.q_lower, float), np.asarray(robot.q_upper, float)
    bounded = np.asarray(robot.hinge, bool) & np.isfinite(lo) & np.isfinite(hi)
    return bounded, bounded & (np.where(bounded, hi - lo, 0.0) >= TURN_RANGE)


def closed_grid(path, lam: jax.Array):
    """Whether the grid lam (N,) [m] is a closed path's whole turn (an arc's, its ends one point),
    to a rounding of its dtype (in float32 linspace(-pi r, pi r) spans up to an ulp short); False
    (a Python bool) for a line."""
    if not isinstance(path, Arc):
        return False
    return lam[-1] - lam[0] >= 2 * jnp.pi * path.radius * (1 - CLOSED_RTOL * jnp.finfo(lam.dtype).eps)


#: Rounding [machine epsilons, relative] allowed in a whole turn's span (:func:`closed_grid`).
CLOSED_RTOL = 64


class _Split(NamedTuple):
    stop: jax.Array
    t: jax.Array
    from_right: jax.Array
    walk_lo: jax.Array
    walk_hi: jax.Array
    f: jax.Array  # (N,) each point's forward reach
    f_lo: jax.Array  # (N, n) shifts accumulated forward at each point
    f_hi: jax.Array
    own_lo: jax.Array  # (N, n) at a run's first point, the shifts of the interval starting there
    own_hi: jax.Array


def _reach(robot: Robot, q: jax.Array, cut: jax.Array):
    """Along a grid (N points, cuts (N - 1,)): the turns t, each point's shifts [a, b] in its run's
    frame, run ids and each point's forward reach f(i): the last point j of its run with one
    shift over i..j (binary lifting on tables of max a / min b over 2^l points)."""
    N = q.shape[0]
    zero = jnp.zeros_like(q[0])

    def turn_step(c, x):
        q_prev, t_prev = c
        q_i, cut_i = x
        t = jnp.where(cut_i, 0.0, t_prev + _turns_between(robot, q_prev, q_i))
        return (q_i, t), t

    _, t = jax.lax.scan(turn_step, (q[0], zero), (q[1:], cut))
    t = jnp.concatenate([zero[None], t])
    a, b = jax.vmap(lambda x: _shifts(robot, x))(q)
    a, b = a - t, b - t  # theta_i = q_i + 2 pi t_i, in range for k in [a_i, b_i]
    run = jnp.concatenate([jnp.zeros(1, jnp.int32), jnp.cumsum(cut).astype(jnp.int32)])  # (N,) run ids, ascending
    idx = jnp.arange(N)
    L = max(1, (N - 1).bit_length())  # levels 0..L-1: 2^(L-1) <= N - 1 points past i at most
    # Tables stacked (L, N, n) and levels looped (not unrolled): the program stays small whatever
    # N is (unrolled, a closed path's three passes compiled for ~20 s on CPU).

    def level(c, w):
        lo, hi = c
        j = idx + w
        inside = (j < N)[:, None]
        lo = jnp.maximum(lo, jnp.where(inside, lo[jnp.minimum(j, N - 1)], jnp.inf))
        hi = jnp.minimum(hi, jnp.where(inside, hi[jnp.minimum(j, N - 1)], -jnp.inf))
        return (lo, hi), (lo, hi)

    _, (A, B) = jax.lax.scan(level, (a, b), jnp.left_shift(1, jnp.arange(L - 1, dtype=jnp.int32)))
    A, B = jnp.concatenate([a[None], A]), jnp.concatenate([b[None], B])

    def step(k, c):
        lvl = L - 1 - k
        lo, hi, pos = c
        nxt = jnp.minimum(pos + 1, N - 1)
        end = pos + jnp.left_shift(1, lvl)
        lo2, hi2 = jnp.maximum(lo, A[lvl][nxt]), jnp.minimum(hi, B[lvl][nxt])
        ok = (end <= N - 1) & (run[jnp.minimum(end, N - 1)] == run) & jnp.all(lo2 <= hi2, axis=-1)
        return jnp.where(ok[:, None], lo2, lo), jnp.where(ok[:, None], hi2, hi), jnp.where(ok, end, pos)

    f = jax.lax.fori_loop(0, L, step, (a, b, idx))[2]
    return t, a, b, f, run


def _split(robot: Robot, q: jax.Array, cut: jax.Array) -> _Split:
    """:func:`range_stops`' split along a grid (not round it)."""
    N = q.shape[0]
    t, a, b, f, run = _reach(robot, q, cut)
    idx = jnp.arange(N)
    # Each run's longest (its first of equals): s its start, per point (two passes, not one key
    # of length and index: that overflows int32 on grids of ~65000 points).
    length = f - idx
    best = jax.ops.segment_max(length, run, num_segments=N)
    s = jax.ops.segment_min(jnp.where(length == best[run], idx, N), run, num_segments=N)[run]
    star = idx == s

    def scan_stops(a_, b_, cut_, fresh_):
        """Greedy over points 1..: (stop per cell, the shifts accumulated at each point)."""

        def step(c, x):
            k_lo, k_hi = c
            a_i, b_i, cut_i, fresh_i = x
            lo, hi = jnp.maximum(k_lo, a_i), jnp.minimum(k_hi, b_i)
            stop = ~cut_i & ~fresh_i & jnp.any(lo > hi)
            new = cut_i | stop | fresh_i
            c = (jnp.where(new, a_i, lo), jnp.where(new, b_i, hi))
            return c, (stop, c[0], c[1])

        _, (stop, k_lo, k_hi) = jax.lax.scan(step, (a_[0], b_[0]), (a_[1:], b_[1:], cut_, fresh_))
        return stop, jnp.concatenate([a_[:1], k_lo]), jnp.concatenate([b_[:1], k_hi])

    # Forward from each longest stretch's start (fresh there), backward (mirrored) from the point
    # before it (fresh there); a cell is the forward pass's from s on, the backward one's before.
    f_stop, f_lo, f_hi = scan_stops(a, b, cut, star[1:])
    r_stop, r_lo, r_hi = scan_stops(a[::-1], b[::-1], cut[::-1], star[::-1][:-1])
    b_stop, b_lo, b_hi = r_stop[::-1], r_lo[::-1], r_hi[::-1]  # cell i; at point i, the interval from its right
    cell = idx[:-1]
    s_c = s[:-1]  # (a cell's left point's run: a cut cell is its run's end, >= s)
    stop = jnp.where(cell >= s_c, f_stop, jnp.where(cell == s_c - 1, True, b_stop)) & ~cut
    from_right = cell < s_c
    # The stop just before the longest stretch is walked from its start with its whole shifts
    # (accumulated at its end f(s)); one further back with the shifts of the interval on its right.
    f_s = f[s_c]
    before = (cell == s_c - 1)[:, None]
    walk_lo = jnp.where(before, f_lo[f_s], jnp.where(from_right[:, None], b_lo[1:], f_lo[:-1]))
    walk_hi = jnp.where(before, f_hi[f_s], jnp.where(from_right[:, None], b_hi[1:], f_hi[:-1]))
    # A run's first point j (<= s): its interval is the longest stretch where j = s, else the
    # backward pass's (accumulated from its right end back to j).
    own_lo = jnp.where((s == idx)[:, None], f_lo[f], b_lo)
    own_hi = jnp.where((s == idx)[:, None], f_hi[f], b_hi)
    return _Split(stop, t, from_right, walk_lo, walk_hi, f, f_lo, f_hi, own_lo, own_hi)


def within_shifts(robot: Robot, q_ref: jax.Array, t_ref: jax.Array, k_lo: jax.Array, k_hi: jax.Array, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Whether q, continuing q_ref (whose theta is q_ref + 2 pi t_ref), still fits one of the
    shifts [k_lo, k_hi] of every joint (:func:`range_stops`); and q's turns.

    Returns:
        bool; (n,) turns of q.
    """
    t = t_ref + _turns_between(robot, q_ref, q)
    a, b = _shifts(robot, q)
    return jnp.all(jnp.maximum(k_lo, a - t) <= jnp.minimum(k_hi, b - t)), t


#: Levenberg-Marquardt damping of :func:`nearest_reachable`: the first, as a fraction of the
#: Gauss-Newton curvature's mean diagonal, and the factors it falls by on an accepted step and
#: rises by on a rejected one (Nielsen's 1/3 and 2, as in Madsen, Nielsen & Tingleff 2004).
REACH_DAMPING, REACH_DAMPING_DOWN, REACH_DAMPING_UP = 1e-3, 1.0 / 3.0, 4.0
#: Its largest step [rad or m]: no branch to keep here (a step is taken only where it lowers the
#: cost), so longer than MAX_STEP: a target behind the arm is a half turn of the first joint away.
REACH_MAX_STEP = 1.0


def nearest_reachable(robot: Robot, target: jax.Array, target_rot: jax.Array, q0: jax.Array, iters: int) -> jax.Array:
    """q minimising c(q) = |[task(FK(q)) - target; reach * range_violation(q)]|^2 / 2 (a local
    minimum), by ``iters`` Levenberg-Marquardt steps from q0 on the exact Hessian: it converges
    where Newton cannot, at targets out of reach or reachable only outside the joint ranges, to
    the minimiser of that penalised miss. The range term is a quadratic penalty, not a bound: at
    a target reachable only outside the ranges the minimiser lies outside them too, trading a
    little range violation for a smaller miss (the paper arm at (0, -1.5): q = (-34.8, 161.4) deg,
    with q1's range from -30 deg and q2's up to 144 deg), not at the closest configuration in range.

    The Hessian keeps the large-residual term sum_i e_i d2e_i/dq2: out of reach the minimum lies
    on the stretched-arm boundary, where J^T J is singular along the bending direction and only
    that term holds the iterate there (Gauss-Newton's model overshoots, its clipped steps
    cycle). Each step solves (H + mu I) dq = -g and is taken only where it is finite, descends
    and lowers c; mu falls after a taken step and rises after a refused one, so c never
    increases. ``iters`` (static) counts tries, taken or not: a fixed ``lax.scan``.

    No derivative is defined through it; its use (the placement surrogate) needs only the residual
    at the minimum, whose derivative in the target follows from the envelope theorem (exact
    where the gradient in q vanishes, which this iteration reaches).

    Returns:
        (n,) joint configuration.
    """
    n = robot.n
    w = robot.reach  # [m/rad]: a radian outside a range counts like a reach-length miss
    target, target_rot = jax.lax.stop_gradient(target), jax.lax.stop_gradient(target_rot)
    eye = jnp.eye(n, dtype=target.dtype)

    def stacked(q):
        pos, rot = _robot.site_pose(robot, q)
        return jnp.concatenate([residual(robot, pos, rot, target, target_rot), w * range_violation(robot, q)])

    def gradient(q):
        # The exact Jacobian of the stacked residual (the rotation rows' too: log(R R0^T)'s
        # derivative is the angular Jacobian only where the orientation is reached).
        z, Jz = stacked(q), jax.jacfwd(stacked)(q)
        g = linalg.matvec(Jz.T, z)
        return g, (g, 0.5 * jnp.sum(z**2), linalg.gram(Jz))

    def state(q):
        H, (g, c, gn) = jax.jacfwd(gradient, has_aux=True)(q)
        ok = jnp.isfinite(c) & jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(H))
        return jnp.where(ok, c, jnp.inf), jnp.where(ok, g, 0.0), jnp.where(ok, 0.5 * (H + H.T), 0.0), gn

    def body(carry, _):
        q, c, g, H, mu = carry
        dq = -linalg.solve_spd(H + mu * eye, g)
        norm = jnp.linalg.norm(dq)
        dq = dq * jnp.minimum(1.0, REACH_MAX_STEP / jnp.where(norm > 0, norm, 1.0))
        dq = jnp.where(jnp.all(jnp.isfinite(dq)), dq, 0.0)
        q_t = q + dq
        c_t, g_t, H_t, _ = state(q_t)
        take = (c_t < c) & (jnp.dot(g, dq) < 0)
        mu = jnp.clip(mu * jnp.where(take, REACH_DAMPING_DOWN, REACH_DAMPING_UP), mu_lo, mu_hi)
        keep = lambda a, b: jnp.where(take, a, b)
        return (keep(q_t, q), keep(c_t, c), keep(g_t, g), keep(H_t, H), mu), None

    q0 = jax.lax.stop_gradient(q0)
    c0, g0, H0, gn0 = state(q0)
    scale = jnp.trace(gn0) / n + jnp.finfo(target.dtype).tiny ** 0.5
    mu_lo, mu_hi = 1e-12 * scale, 1e12 * scale
    (q, *_), _ = jax.lax.scan(body, (q0, c0, g0, H0, REACH_DAMPING * scale), None, length=iters)
    return jax.lax.stop_gradient(q)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 4))
def solve_ik(robot: Robot, target: jax.Array, target_rot: jax.Array, q0: jax.Array, iters: int) -> jax.Array:
    """q with task(FK(q)) = target, by ``iters`` damped Newton steps from q0.

    Derivatives with respect to ``target`` and ``target_rot`` follow the implicit function theorem
    at the returned q (exact when it has converged); q0 carries no derivative. With ``iters=0`` the
    value is q0 itself: the way to get exact f_lam, f_lamlam at an already converged q.

    Args:
        robot: the arm (static).
        target: (3,) site position [m].
        target_rot: (3, 3) site orientation, for rotation task coordinates.
        q0: (n,) start configuration.
        iters: Newton iterations (static).

    Returns:
        (n,) joint configuration.
    """
    return q0 if iters == 0 else _newton(robot, target, target_rot, q0, iters)[0]


@solve_ik.defjvp
def _solve_ik_jvp(robot, iters, primals, tangents):
    target, target_rot, q0 = primals
    dtarget, dtarget_rot, _ = tangents
    q = solve_ik(robot, target, target_rot, q0, iters)
    pos, rot, jac6 = _robot.site_pose_and_jacobian(robot, q)
    J = task_jacobian(robot, jac6)
    # d residual / d (target, target_rot) at fixed q; then dq = -J^-1 of it (implicit function theorem).
    _, dr = jax.jvp(lambda t, tr: residual(robot, pos, rot, t, tr), (target, target_rot), (dtarget, dtarget_rot))
    return q, -linalg.solve(J, dr)


class PointState(NamedTuple):
    """IK state at one point: the configuration and whether the point is in the GTL."""

    q: jax.Array  # (n,) continuation solution (hinge angles wrapped into the joint range when possible)
    converged: jax.Array  # bool: Newton residual below tolerance
    in_range: jax.Array  # bool: within the MJCF joint ranges
    regular: jax.Array  # bool: reciprocal condition number of the task Jacobian above SINGULAR_RCOND
    # Sign of det(task Jacobian): +-1, 0 where singular. It is continuous along one IK branch, so a
    # change between neighbours that are both in the GTL marks a singular point between them.
    sign: jax.Array
    # int32: the walk that reached the point: 0 from the walk's start, k > 0 from the k-th piece
    # found past a gap (:func:`walk_pieces`). Neighbours in the GTL from different walks may be
    # on different branches: the robot cannot track from one to the other.
    piece: jax.Array
    # The task Jacobian's reciprocal condition number (0 where not finite): a dip of it between
    # grid points without a sign change is a singular point det J only touches (``tracking``).
    rcond: jax.Array

    @property
    def valid(self) -> jax.Array:
        """In the geometric tracking line: reached, within the ranges, not singular."""
        return self.converged & self.in_range & self.regular


def wrap_to_range(robot: Robot, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Hinge angles shifted by multiples of 2 pi into the joint range where possible.

    Returns:
        q: (n,) wrapped configuration; in_range: bool, all joints within their ranges.
    """
    lo = jnp.asarray(robot.q_lower, q.dtype)
    hi = jnp.asarray(robot.q_upper, q.dtype)
    two_pi = 2 * jnp.pi
    lo_fin = jnp.where(jnp.isfinite(lo), lo, 0.0)
    wrapped = lo_fin + jnp.mod(q - lo_fin, two_pi)
    hinge = jnp.asarray(robot.hinge) & jnp.isfinite(lo)
    # A range of a turn or more holds every angle: a q a hair below lo wraps to lo + 2 pi, which
    # rounding can put a hair above hi (float32, [pi/2, pi/2 + 2 pi]): clipped into the range.
    turn = hinge & (hi - lo >= two_pi * (1 - 4 * jnp.finfo(q.dtype).eps))
    wrapped = jnp.where(turn, jnp.clip(wrapped, lo, hi), wrapped)
    q = jnp.where(hinge & (q < lo) | hinge & (q > hi), wrapped, q)
    return q, jnp.all((q >= lo) & (q <= hi))


def point_state(robot: Robot, line: Line, lam: jax.Array, q: jax.Array) -> PointState:
    """Classify a Newton result q at p(lam): converged, within ranges, regular."""
    return _classify(robot, line, lam, q, *_robot.site_pose_and_jacobian(robot, q))


def _classify(robot: Robot, line: Line, lam, q, pos, rot, jac6) -> PointState:
    return _classify_inv(robot, line, lam, q, pos, rot, jac6)[0]


def _classify_inv(robot: Robot, line: Line, lam, q, pos, rot, jac6) -> tuple[PointState, jax.Array]:
    """:func:`_classify` and the task Jacobian's inverse ((n, n); non-finite where singular),
    both from one elimination (the condition number, det J's sign and the walk's tangent)."""
    r = residual(robot, pos, rot, line.point(lam), line.rotation(lam))
    converged = jnp.linalg.norm(r) < converge_tol(robot)
    J = task_jacobian(robot, jac6)
    Ji, det = linalg.solve_det(J, jnp.eye(robot.n, dtype=J.dtype))
    rc = linalg.rcond(J, Ji)
    regular = rc > singular_rcond(robot)
    qw, in_range = wrap_to_range(robot, q)
    ok = jnp.all(jnp.isfinite(q))
    sign = jnp.where(ok, jnp.sign(det), 0.0)
    return PointState(q=qw, converged=converged & ok, in_range=in_range, regular=regular & ok, sign=sign, piece=jnp.zeros((), jnp.int32),
                      rcond=jnp.where(ok & jnp.isfinite(rc), rc, 0.0)), Ji


def solve_point(robot: Robot, line: Line, lam: jax.Array, q_start: jax.Array, iters: int = STEP_ITERS) -> PointState:
    """Newton from q_start to p(lam), classified."""
    q, pose = _newton(robot, line.point(lam), line.rotation(lam), q_start, iters)
    return _classify(robot, line, lam, q, *pose)


def home_state(robot: Robot, line: Line, lam: jax.Array, seed: jax.Array) -> tuple[jax.Array, PointState]:
    """Solve p(lam) from the seed by homotopy: targets moved in ``HOMOTOPY_STEPS`` steps from
    FK(seed) to p(lam) (round the first joint's axis:
    :func:`_homotopy_path`; the tool's rotation along the geodesic from the seed's to the
    point's: :func:`_rotation_path`), ``HOMOTOPY_ITERS`` Newton iterations each, then ``STEP_ITERS`` at
    p(lam) (one Newton loop in the program: its iteration count is traced). A homotopy that missed
    a step's target by more than ``HOMOTOPY_MISS`` (1 + reach) left the workspace on the way and
    may have jumped onto any branch: its point counts as not converged.

    Returns:
        q: (n,) configuration (not wrapped into the ranges: a walk's carry); its PointState.
    """
    start, start_rot = _robot.site_pose(robot, seed)  # under vmap over points: one FK (seed is not batched)
    goal = line.point(lam)
    path = _homotopy_path(robot, start, goal)
    turn = _rotation_path(start_rot, line.rotation(lam))

    def step(c, x):
        s, iters = x
        target, rot = path(s), turn(s)
        q, pose = _newton(robot, target, rot, c[0], iters, max(HOMOTOPY_ITERS, STEP_ITERS))
        miss = jnp.maximum(c[2], jnp.linalg.norm(residual(robot, pose[0], pose[1], target, rot)))
        return (q, pose, miss), None

    fracs = jnp.concatenate([jnp.linspace(0.0, 1.0, HOMOTOPY_STEPS + 1, dtype=seed.dtype)[1:], jnp.ones(1, seed.dtype)])
    iters = jnp.asarray([HOMOTOPY_ITERS] * HOMOTOPY_STEPS + [STEP_ITERS])
    pose0 = (jnp.zeros(3, seed.dtype), jnp.eye(3, dtype=seed.dtype), jnp.zeros((6, robot.n), seed.dtype))
    (q, pose, miss), _ = jax.lax.scan(step, (seed, pose0, jnp.zeros((), seed.dtype)), (fracs, iters))
    st = _classify(robot, line, lam, q, *pose)  # at turn(1) = line.rotation(lam): the point's own target
    # A homotopy that lost its target on the way (a step it did not reach: the path left the
    # workspace) has jumped, onto whatever branch: not a solution on the seed's.
    return q, st._replace(converged=st.converged & (miss < HOMOTOPY_MISS * (1 + robot.reach)))


def _rotation_path(start: jax.Array, goal: jax.Array) -> Callable:
    """s in [0, 1] -> the homotopy's target rotation (3, 3): from ``start`` (the seed's tool) to
    ``goal`` along the geodesic (the rotation vector of start^T goal scaled by s). Held at the
    goal from the first step, a turning tool's target (a turntable's, up to pi from the seed's)
    was out of Newton's reach there: the homotopy missed its step and found nothing."""
    w = Rotation.from_matrix(start.T @ goal).as_rotvec()  # robust at 0 and pi (no NaN)
    return lambda s: start @ Rotation.from_rotvec(s * w).as_matrix()


def _homotopy_path(robot: Robot, start: jax.Array, goal: jax.Array) -> Callable:
    """s in [0, 1] -> the homotopy's target (3,) [m] from ``start`` to ``goal``: round the first
    joint's axis where it is a hinge (angle, distance from the axis and height along it each
    linear in s), else straight. A straight path between points on opposite sides of the base
    passes by the axis, out of the workspace, where Newton loses its branch; round the axis the
    arm turns about it on the seed's branch."""
    axis = jnp.asarray(robot.base_axis, start.dtype)
    if not np.any(robot.base_axis):
        return lambda s: start + s * (goal - start)
    c = jnp.asarray(robot.base, start.dtype)
    r0, r1 = start - c, goal - c
    h0, h1 = jnp.dot(r0, axis), jnp.dot(r1, axis)
    v0, v1 = r0 - h0 * axis, r1 - h1 * axis
    rho0, rho1 = jnp.linalg.norm(v0), jnp.linalg.norm(v1)
    # On the axis (either end) the angle is undefined: straight (double where: no NaN).
    tiny = 1e-9 * (1 + robot.reach)
    ok = (rho0 > tiny) & (rho1 > tiny)
    u0 = jnp.where(ok, v0, axis) / jnp.where(ok, rho0, 1.0)
    w0 = jnp.cross(axis, u0)
    phi = jnp.arctan2(jnp.dot(jnp.cross(v0, v1), axis), jnp.dot(v0, v1))

    def at(s):
        rho = rho0 + s * (rho1 - rho0)
        round_ = c + (h0 + s * (h1 - h0)) * axis + rho * (jnp.cos(s * phi) * u0 + jnp.sin(s * phi) * w0)
        return jnp.where(ok, round_, start + s * (goal - start))

    return at


def home(robot: Robot, line: Line, lam: jax.Array, seed: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Solve p(lam) from the seed by homotopy (:func:`home_state`).

    Returns:
        q: (n,) configuration; converged: bool, the residual at p(lam) below ``converge_tol``.
    """
    q, st = home_state(robot, line, lam, seed)
    return q, st.converged


def _nearest(robot: Robot, line: Line, lam: jax.Array, seed_pos: jax.Array) -> jax.Array:
    """Index of the grid point nearest the seed's tool point (``seed_pos``) projected on the line."""
    return jnp.argmin(line.gap(lam, seed_pos))


def walk_starts(robot: Robot, lines: Line, lam: jax.Array, seed: jax.Array) -> tuple[jax.Array, jax.Array]:
    """:func:`_start` for a batch of lines (leading axis L), skipping the ``START_CANDIDATES``
    homotopies where every line's nearest point is in the GTL (under ``vmap`` a per-line ``cond``
    would run both branches; here the condition is one for the batch). Where some line's does not,
    only the spread candidates are solved next: the nearest points' solutions are reused.

    Returns:
        i0: (L,) grid indices; q: (L, n) their configurations; the same as ``vmap(_start)``.
    """

    N = lam.shape[0]
    seed_pos = _robot.site_pose(robot, seed)[0]

    def nearest(line):  # (1,)-arrays: the nearest point as a candidate list of one
        return _solve_candidates(robot, line, lam, seed, _nearest(robot, line, lam, seed_pos)[None])

    def spread(line, near):
        far = _solve_candidates(robot, line, lam, seed, _spread_indices(N))
        return _choose(near[0][0], *(jnp.concatenate([a, b]) for a, b in zip(near, far)), N)

    near = jax.vmap(nearest)(lines)
    return jax.lax.cond(jnp.all(near[2] == 0), lambda: (near[0][:, 0], near[1][:, 0]), lambda: jax.vmap(spread)(lines, near))


def _spread_indices(N: int) -> jax.Array:
    """(min(N, START_CANDIDATES),) evenly spread grid indices."""
    return jnp.asarray(np.round(np.linspace(0, N - 1, min(N, START_CANDIDATES))).astype(np.int32))


def _solve_candidates(robot: Robot, line: Line, lam: jax.Array, seed: jax.Array, cand: jax.Array):
    """The grid points ``cand`` solved from the seed by homotopy, all at once (one homotopy's
    sequential depth). Returns cand, their configurations and each one's rank: 0 in the GTL,
    1 converged only (out of range or singular), 2 not converged."""
    q, st = jax.vmap(lambda i: home_state(robot, line, lam[i], seed))(cand)
    return cand, q, jnp.where(st.valid, 0, jnp.where(st.converged, 1, 2))


def _choose(i_near, cand, q, rank, N: int):
    """Of the candidates (the nearest point first), the best ranked (in the GTL, else converged),
    the nearest point first among equals, then the nearest to it in lam; the nearest point when
    nothing converged. A start in the GTL matters: from a singular start (a line through the
    first joint's axis) the walk finds nothing."""
    dist = jnp.abs(cand - i_near).at[0].set(-1)
    j = jnp.argmin(jnp.minimum(rank, 2) * (2 * N + 2) + dist)  # 0 (the nearest point) when nothing converged
    return cand[j], q[j]


def _start(robot: Robot, line: Line, lam: jax.Array, seed: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Where a walk starts: the grid point nearest the seed's tool point projected on the line,
    solved from the seed by homotopy; where that is not in the GTL (out of reach, out of range or
    singular), the nearest (in lam) of ``START_CANDIDATES`` evenly spread grid points that is,
    else that converges (see :func:`_choose`), else the first anyway (the walk then carries it
    until it meets the workspace).

    Returns:
        i0: grid index; q: (n,) its configuration.
    """
    N = lam.shape[0]
    seed_pos = _robot.site_pose(robot, seed)[0]
    i_near = _nearest(robot, line, lam, seed_pos)
    return _choose(i_near, *_solve_candidates(robot, line, lam, seed, jnp.concatenate([i_near[None], _spread_indices(N)])), N)


def _platform(platform: str | None) -> str:
    return jax.default_backend() if platform is None else str(platform).lower()


def default_stride(n_points: int, platform: str | None = None) -> int:
    """Continuation stride for an ``n_points`` grid on a JAX ``platform`` ("cpu", "gpu", "tpu";
    default: JAX's default backend): 1 on CPU (the walk visits every point in turn), about
    sqrt(n_points) on accelerators, where the walk's sequential steps, not its arithmetic, set
    the time (see :func:`ik_along_line` and BENCHMARKS.md)."""
    if _platform(platform) == "cpu" or n_points < 16:
        return 1
    return int(np.ceil(np.sqrt(n_points)))


def default_newton(platform: str | None = None) -> str:
    """The walk's Newton loop (one of ``NEWTON_LOOPS``) on a JAX ``platform`` (default: JAX's
    default backend): "while" everywhere (on CPU it stops after two or three iterations; on GPUs
    not measured yet, see BENCHMARKS.md)."""
    del platform  # the same on every platform until a GPU measurement says otherwise
    return "while"


def check_stride(stride) -> int:
    """``stride`` as an int if it is >= 1, else ValueError."""
    s = int(stride)
    if s < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    return s


def check_newton(newton: str) -> str:
    """``newton`` if it is one of ``NEWTON_LOOPS``, else ValueError."""
    if newton not in NEWTON_LOOPS:
        raise ValueError(f"newton must be one of {NEWTON_LOOPS}, got {newton!r}")
    return newton


#: Two carried configurations are the same when they are of the same grid point and agree to
#: this [rad or m]: Newton from either lands on the same solution (distinct branches are
#: tenths of a radian or more apart).
SAME_CARRY = 1e-3


def _tangent(robot: Robot, line, jac6: jax.Array, at: jax.Array, Ji: jax.Array | None = None) -> jax.Array:
    """dq/dlam = J^-1 [p_lam; w] at lam = ``at`` (zero where it is not finite: no prediction);
    ``Ji``: J^-1 if known."""
    rhs = line_rhs(robot, line, at)
    t = linalg.solve(task_jacobian(robot, jac6), rhs) if Ji is None else linalg.matvec(Ji, rhs)
    norm = jnp.linalg.norm(t)
    return jnp.where(jnp.all(jnp.isfinite(t)) & (norm < 1e6), t, 0.0)


def _first_carry(robot: Robot, line, lam: jax.Array, i0: jax.Array, q_first: jax.Array):
    """The walk's carry (q, dq/dlam, lam) at its start."""
    return (q_first, _tangent(robot, line, _robot.site_jacobian(robot, q_first), lam[i0]), lam[i0])


def _advance(robot: Robot, line, lam: jax.Array, loop: str, carry, idx, live):
    """One walk step: solve point idx from carry = (q, dq/dlam, lam) of the last converged point;
    the carry moves to idx where Newton converged there (and ``live``: a real point, not
    padding). Returns the new carry and the point's state."""
    q_from, t_from, lam_from = carry
    # Predictor: a first-order step along the branch, capped like a Newton step.
    dq = (lam[idx] - lam_from) * t_from
    norm = jnp.linalg.norm(dq)
    q_pred = q_from + dq * jnp.minimum(1.0, MAX_STEP / jnp.where(norm > 0, norm, 1.0))
    # No derivative is taken through the walk (point_speed attaches the IK map's own).
    q_raw, pose = _newton(robot, line.point(lam[idx]), line.rotation(lam[idx]), q_pred, STEP_ITERS, unrolled=WHILE_UNROLLED, loop=loop)
    st, Ji = _classify_inv(robot, line, lam[idx], q_raw, *pose)
    # Carry the raw Newton iterate (not the range-wrapped one) so the walk stays continuous.
    ok = st.converged & live
    nxt = (jnp.where(ok, q_raw, q_from), jnp.where(ok, _tangent(robot, line, pose[2], lam[idx], Ji), t_from), jnp.where(ok, lam[idx], lam_from))
    return nxt, st


def ik_along_line(robot: Robot, line: Line, lam: jax.Array, seed: jax.Array, stride: int | None = None, start: tuple[jax.Array, jax.Array] | None = None, newton: str | None = None,
                  entries: bool = True) -> PointState:
    """IK at every lam of an ascending grid, on one branch, by continuation.

    Starts at the grid point nearest the seed's projection on the line (solved from the seed by
    homotopy) and walks outward in both directions, each point's Newton starting from its
    neighbour's solution plus a first-order predictor step along the branch (dq/dlam = J^-1 [b; 0]),
    so that it stops after two or three iterations. A point where Newton does not converge is left
    out of the GTL and the walk carries the last converged configuration. Pieces of the GTL past a
    gap that the walk missed are walked from their own homotopy solutions (:func:`walk_pieces`).

    With ``stride`` s > 1 the same walk is computed with a sequential depth of about N/s + s per
    pass instead of N (parareal-style): the walk is cut into segments of s points; a coarse walk
    over the segments' first points guesses the configuration carried into each segment; then all
    segments are walked point by point at once, each from its guess; a sequential re-walk over the
    segments then marks a segment exact where, from its exact carry in (its predecessor's carry
    out), its first point reaches the solution the fine walk reached (``SAME_CARRY``), and guesses
    anew past the first inexact one. Passes repeat until every segment is exact; each makes at
    least one more exact, so the result is the one-level walk's. Along one smooth branch one fine
    pass suffices; a GTL end or a newly found workspace piece takes a second.

    Args:
        robot: the arm (static).
        line: the conveyor line.
        lam: (N,) ascending positions along the line [m].
        seed: (n,) configuration on the wanted branch.
        stride: segment length in grid points (static); default :func:`default_stride`.
        start: (grid index, (n,) configuration) where the walk starts, from :func:`walk_starts`;
            default: found here (``_start``).
        newton: each point's Newton loop (static; one of ``NEWTON_LOOPS``, the same q either
            way); default :func:`default_newton`.
        entries: (static) repair where a walk entered the workspace (:func:`_repair_entries`);
            the placement search's program leaves it out (its compile time: one Newton loop
            less; its grid estimate may then lose a few grid points at a GTL end at the reach,
            where vbar is near 0 anyway; the final answer is a fresh query).

    Returns:
        PointState with (N, ...) leaves.
    """
    N = lam.shape[0]
    s = default_stride(N) if stride is None else check_stride(stride)
    loop = check_newton(default_newton() if newton is None else newton)
    i0, q_first = _start(robot, line, lam, seed) if start is None else start
    lines = jax.tree_util.tree_map(lambda x: x[None], line)  # a batch of one line for walk_pieces

    def walk(starts):
        return jax.vmap(lambda ln, i, q: _walk_line(robot, ln, lam, s, loop, i, q))(lines, *starts)

    states = walk_pieces(robot, lines, lam, seed, (jnp.asarray(i0)[None], q_first[None]), walk, entries)
    return jax.tree_util.tree_map(lambda x: x[0], states)


def _walk_line(robot: Robot, line: Line, lam: jax.Array, s: int, loop: str, i0: jax.Array, q_first: jax.Array) -> PointState:
    """One walk of :func:`ik_along_line` (stride ``s``) from grid point i0 solved as q_first."""
    N = lam.shape[0]
    dtype = q_first.dtype
    advance = functools.partial(_advance, robot, line, lam, loop)
    first = _first_carry(robot, line, lam, i0, q_first)
    if s == 1:
        # Visit i0, i0+1, ..., N-1, then i0-1, ..., 0; restart from the first solution at the turn.
        k = jnp.arange(N)
        n_fwd = N - i0
        order = jnp.where(k < n_fwd, i0 + k, i0 - 1 - (k - n_fwd))
        restart = k == n_fwd

        def step(prev, inp):
            idx, rs = inp
            return advance(jax.tree_util.tree_map(lambda a, b: jnp.where(rs, a, b), first, prev), idx, True)

        _, states = jax.lax.scan(step, first, (order, restart))
        inv = jnp.zeros(N, dtype=k.dtype).at[order].set(k)
        return jax.tree_util.tree_map(lambda x: x[inv], states)

    # Segments in walk order: forward [i0 + s g, i0 + s g + s), then backward from i0 - 1 - s m
    # down s points; F + B <= G (static) of them are real.
    G = (N - 2) // s + 2
    F = (N - i0 + s - 1) // s
    B = (i0 + s - 1) // s
    g = jnp.arange(G)
    fwd = g < F
    start = jnp.where(fwd, i0 + s * g, i0 - 1 - s * (g - F))
    sign = jnp.where(fwd, 1, -1)
    seg_live = fwd | (g - F < B)
    restart = (g == 0) | (g == F)

    def same(a, b):
        """Carries of the same point that agree to SAME_CARRY."""
        return (a[2] == b[2]) & (jnp.max(jnp.abs(a[0] - b[0])) <= SAME_CARRY)

    def rewalk(c0, cout):
        """Sequential over the segments: which segments' last fine walk was exact, and the carry
        into each for the next. The carry into a segment is exact after exact segments (the
        predecessor's carry out); a segment was exact when, from its exact carry in, the first
        point yields the carry it yielded in the fine walk (``c0``); past a segment that was not,
        the carries are guesses by a coarse step (the walk over segment starts)."""

        def step(c, inp):
            prev, exact = c
            st, rs, lv, c0_g, cout_g = inp
            cin = jax.tree_util.tree_map(lambda a, b: jnp.where(rs, a, b), first, prev)
            exact = rs | exact
            nxt, _ = advance(cin, jnp.clip(st, 0, N - 1), lv)
            ok = exact & same(nxt, c0_g)
            nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), cout_g, nxt)
            return (nxt, ok), (cin, ok | ~lv)

        _, (cin, ok) = jax.lax.scan(step, (first, jnp.asarray(True)), (start, restart, seg_live, c0, cout))
        return cin, jnp.all(ok)

    def fine(cin):
        """All segments walked at once from their carries in: states (s, G), and the carries after
        each segment's first point and its last (G,)."""

        def step(carry, o):
            idx = start + sign * o
            lv = seg_live & (idx >= 0) & (idx < N)
            nxt, st = jax.vmap(advance)(carry, jnp.clip(idx, 0, N - 1), lv)
            return nxt, (st, jnp.where(lv, idx, N), nxt)  # index N: dropped by the scatter

        cout, (st, idx, carries) = jax.lax.scan(step, cin, jnp.arange(s))
        return (st, idx), jax.tree_util.tree_map(lambda c: c[0], carries), cout

    # The coarse walk: no fine walk yet (a NaN position matches no carry).
    none = (jnp.broadcast_to(first[0], (G,) + first[0].shape), jnp.broadcast_to(first[1], (G,) + first[1].shape), jnp.full(G, jnp.nan, dtype))
    cin, _ = rewalk(none, none)

    def body(c):
        out, c0, cout = fine(c[0])
        cin, done = rewalk(c0, cout)
        return cin, out, done, c[3] + 1

    out, c0, cout = fine(cin)
    cin, done = rewalk(c0, cout)
    # Each pass makes at least one more segment exact: at most G passes, typically one or two.
    _, (states, idx), _, _ = jax.lax.while_loop(lambda c: ~c[2] & (c[3] < G), body, (cin, out, done, jnp.asarray(1)))
    template = jax.tree_util.tree_map(lambda x: jnp.zeros((N,) + x.shape[2:], x.dtype), states)
    flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
    return jax.tree_util.tree_map(lambda z, x: z.at[flat(idx)].set(flat(x), mode="drop"), template, states)


def _breaks(states: PointState) -> tuple[jax.Array, jax.Array]:
    """Where walks of L lines ((L, N) leaves) may have left their branch: points not converged or
    singular, and det J's sign changes between points k-1 and k (at k). Both (L, N) bool."""
    broken = ~(states.converged & states.regular)
    flips = jnp.concatenate([jnp.zeros_like(broken[:, :1]), states.sign[:, 1:] * states.sign[:, :-1] < 0], axis=1)
    return broken, flips


def _stretches(broken: jax.Array, flips: jax.Array) -> jax.Array:
    """(L, N) int32 ids of the stretches between :func:`_breaks` (a broken point starts a new one):
    points with the same id are one unbroken run of a walk."""
    return jnp.cumsum(broken | flips, axis=1, dtype=jnp.int32)


def walk_pieces(robot: Robot, lines: Line, lam: jax.Array, seed: jax.Array, starts: tuple[jax.Array, jax.Array], walk: Callable, entries: bool = True) -> PointState:
    """Walks of L lines from their starts, then from every further piece of the GTL they missed.

    A walk follows one branch; past a gap (a stretch out of range or beyond reach, a singular
    point on the line such as the first joint's axis) its carried configuration is stale and
    Newton from it may never converge again, or converge on another branch: the pieces beyond
    are lost. So each of ``PIECE_CANDIDATES`` grid points spread over the stretch within reach (one at its middle)
    that is not in the GTL after the first walk, past a break in it (a point not converged or
    singular, or a change of det J's sign, between the start and it), is solved from the seed by
    homotopy (as the start was). So are those the first walk reached past a break (converged and
    regular, in range or not): continuation
    through a singular point or across a gap may go on onto another branch, and which one depends
    on the grid (a profile's start and a GTL query's may lie on opposite sides of a singular point,
    and a line touching the inner reach circle takes an elbow through pi onto the other elbow);
    where the first of a stretch between breaks that converges from the seed is on another branch
    (``SAME_CARRY``, hinges on the circle), the stretch is walked again from it. A candidate
    the first walk did not converge at whose homotopy converges out of range or singular is
    walked from too, on the seed's branch: the GTL beside it may hold no candidate. While some line
    has such a point, all lines are walked again, each from its first such point; a walk's states
    replace those not in the GTL where the new ones are, on the new walk's own stretch between
    breaks, and the whole stretch it walks again (their ``piece``: the round). Every piece of the
    GTL that holds a candidate past a break is so on the branch the seed's homotopy reaches, as the
    start's is. One ``walk`` serves every round (one copy of it in the program: compile time).

    Args:
        robot: the arm (static).
        lines: L paths (leading axis L).
        lam: (N,) ascending positions [m].
        seed: (n,) configuration on the wanted branch.
        starts: (L,) grid indices and (L, n) configurations of the first walks.
        walk: starts -> PointState with (L, N) leaves: one walk of every line.
        entries: (static) then :func:`_repair_entries`.

    Returns:
        PointState with (L, N) leaves.
    """
    N = lam.shape[0]
    i_first, q_first = jnp.asarray(starts[0]), starts[1]
    L = i_first.shape[0]
    K = PIECE_CANDIDATES
    rows = jnp.arange(L)
    a, b = jax.vmap(lambda ln: reach_interval(robot, ln, lam))(lines)
    # K grid points evenly spread over each line's stretch within reach, at the middles of K
    # equal cells (its ends lie in the reach margin, beyond the workspace; none where it is empty).
    frac = (jnp.arange(K, dtype=lam.dtype) + 0.5) / K
    cand = jnp.clip(jnp.round(a[:, None] + frac[None] * (b - a)[:, None].astype(lam.dtype)), 0, N - 1).astype(i_first.dtype)  # (L, K)
    at = lambda X, i: jnp.take_along_axis(X, i, axis=1)  # noqa: E731

    def lost_after_first(states):
        """The first walk's candidates to walk from, solved from the seed: (L, K, n) q, usable,
        and which of them replace the first walk's stretch (its segment ids: (L, N))."""
        # A candidate reached on the walk's branch unbroken (every point from the start to it
        # converged and regular, det J's sign unchanged) is on that branch: continuation
        # defines the branch there. Past a break it does not: the walk crossed a singular point
        # or a gap, and which branch it went on with depends on the grid (its start's side, its
        # step across). So the candidates the walk reached past a break are solved from the seed
        # too; where the first of a stretch between breaks that so converges lands on another
        # branch, the stretch is walked again from it (the branch does not depend on the grid).
        broken, flips = _breaks(states)
        seg = _stretches(broken, flips)
        P, E = jnp.cumsum(broken, axis=1), jnp.cumsum(flips, axis=1)
        i0 = jnp.broadcast_to(i_first[:, None], cand.shape)
        lo, hi = jnp.minimum(cand, i0), jnp.maximum(cand, i0)
        unbroken = (at(P, hi) - at(P, lo) + at(broken, lo) == 0) & (at(E, hi) - at(E, lo) == 0)
        valid = states.valid[rows[:, None], cand]
        inside = (b >= a)[:, None] & ~unbroken
        lost = inside & ~valid
        cseg = at(seg, cand)
        k = jnp.arange(K)
        earlier = (k[None, :, None] < k[None, None, :]) & (cseg[:, :, None] == cseg[:, None, :])  # (L, k', k)
        # Out of range too: a stretch the walk reached on another branch may be in the GTL only
        # where no candidate falls (a 2-point profile's 45 of 2048 points).
        crossed = inside & (states.converged & states.regular)[rows[:, None], cand]
        todo = lost | crossed
        # Solved in blocks of B: where few lines have any (a sweep's chunk grazing the
        # workspace), a block, not a homotopy at every candidate of the chunk.
        B = min(L * K, PIECE_BLOCK)
        count = jnp.sum(todo)
        (pairs,) = jnp.nonzero(todo.reshape(-1), size=L * K, fill_value=0)  # those (line, candidate) pairs first

        def block(c):
            j, q_cand, good, reached, q_home = c
            sel = jax.lax.dynamic_slice(pairs, (j * B,), (B,))
            real = j * B + jnp.arange(B) < count
            l, k = sel // K, sel % K
            q, st = jax.vmap(lambda l, k: home_state(robot, jax.tree_util.tree_map(lambda x: x[l], lines), lam[cand[l, k]], seed))(l, k)
            l = jnp.where(real, l, L)  # index L: dropped by the scatter
            return (j + 1, q_cand.at[l, k].set(q, mode="drop"), good.at[l, k].set(st.valid, mode="drop"), reached.at[l, k].set(st.converged, mode="drop"),
                    q_home.at[l, k].set(st.q, mode="drop"))

        zq = jnp.zeros((L, K, robot.n), seed.dtype)
        zb = jnp.zeros((L, K), bool)
        init = (jnp.asarray(0, count.dtype), zq, zb, zb, zq)
        _, q_cand, good, reached, q_home = jax.lax.while_loop(lambda c: c[0] * B < count, block, init)
        # Another branch: the configurations differ by more than SAME_CARRY (hinges on the circle).
        other = jnp.max(joint_gap(robot, q_home, states.q[rows[:, None], cand]), axis=-1) > SAME_CARRY
        # Where the seed's branch reaches the point out of range (or singular), the walk's
        # stretch there is another branch's too: walked again, it leaves the GTL.
        home = crossed & reached
        first = home & ~jnp.any(earlier & home[:, :, None], axis=1)  # of its stretch, solved from the seed
        replace = first & other
        # Where the first walk lost its branch (did not converge) and the seed's homotopy reaches
        # the point, out of range or singular: a walk from it, on the seed's branch, reaches the
        # GTL next to it that holds no candidate (a sliver between a joint's range end and the
        # reach's edge: 11 mm of a SCARA's turntable, cells of 0.14 m).
        stray = lost & reached & ~good & ~states.converged[rows[:, None], cand]
        return q_cand, (lost & good) | replace | stray, replace, stray, seg

    def round_(c):
        """Round r: walk from (i, q) where ``found``, merge; then the next round's starts."""
        states, i, q, found, repl, usable, q_cand, replace, stray, seg, r, origin = c
        new = walk((i, q))
        origin = origin.at[:, r].set(i)  # where the round-r walk started (``_repair_entries``)
        # The first walk's states everywhere (out of the GTL too: why a point is out); a later
        # walk's where, on its own stretch between breaks (past one it too may be on another
        # branch), it reaches a point the GTL lacked, and over the first walk's stretch it replaces.
        seg_new = _stretches(*_breaks(new))
        own = seg_new == at(seg_new, i[:, None])
        stretch = repl[:, None] & (seg == at(seg, i[:, None]))
        # Points no walk converged at take a later walk's converged state too (out of the GTL
        # either way; the reason becomes the right one, and a stray candidate there is done).
        take = found[:, None] & ((~states.valid & new.valid & own) | (~states.converged & new.converged & own) | stretch | (r == 0))
        new = new._replace(piece=jnp.full_like(new.piece, r))
        states = jax.tree_util.tree_map(lambda x, y: jnp.where(take.reshape(take.shape + (1,) * (x.ndim - 2)), x, y), new, states)
        q_cand, usable, replace, stray, seg = jax.lax.cond(r == 0, lambda: lost_after_first(states), lambda: (q_cand, usable, replace, stray, seg))
        # A candidate a walk reached is no longer lost (a stray one: reached converged); one whose
        # stretch was walked again, done.
        left = jnp.where(stray, ~states.converged[rows[:, None], cand], ~states.valid[rows[:, None], cand])
        usable = usable & jnp.where(replace, at(states.piece, cand) == 0, left)
        k = jnp.argmax(usable, axis=1)  # each line's first usable candidate
        return states, cand[rows, k], q_cand[rows, k], usable[rows, k], replace[rows, k], usable.at[rows, k].set(False), q_cand, replace, stray, seg, r + 1, origin

    shapes = jax.eval_shape(walk, (i_first, q_first))
    none = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)  # nothing in the GTL yet
    zK = jnp.zeros((L, K), bool)
    init = (none, i_first, q_first.astype(seed.dtype), jnp.ones(L, bool), jnp.zeros(L, bool), zK, jnp.zeros((L, K, robot.n), seed.dtype), zK, zK,
            jnp.zeros((L, N), jnp.int32), jnp.asarray(0, jnp.int32), jnp.zeros((L, K + 2), i_first.dtype))
    # At most K + 1 rounds: the first, then one per candidate.
    out = jax.lax.while_loop(lambda c: (c[10] == 0) | jnp.any(c[3]), round_, init)
    return _repair_entries(robot, lines, lam, out[0], out[11]) if entries else out[0]


#: Points per line and pass that :func:`_repair_entries` solves again from a converged neighbour:
#: a walk enters the workspace at most twice per gap (once from each side).
ENTRY_SLOTS = 4
#: Its passes at most: each moves one grid point further from the converged ones.
ENTRY_PASSES = 8


def _repair_entries(robot: Robot, lines: Line, lam: jax.Array, states: PointState, origin: jax.Array) -> PointState:
    """Points where a walk entered the workspace, solved again from the converged point after them.

    A walk entering the workspace from beyond the reach (its start out of reach, a gap behind it)
    carries a stale configuration: Newton from it can fail at the first points within reach,
    converging only further in; the walk then leaves those points out of the GTL, and the GTL's end
    is the first converged one, not the reach's edge (a line grazing the paper arm's reach, 40 mm
    of GTL: its end 1.4 mm short on 2048 points, 2.2 mm on 8192). So a point no walk converged at,
    next to a converged one that the walk which reached it came to later (farther from its start:
    where a walk left the workspace it has tried this already), is solved from that neighbour one
    grid step away, as a walk leaving the workspace would. A point solved so keeps the neighbour's
    det J sign (else it is left: another branch) and takes its ``piece``; its own next point toward
    the start is tried in the next pass (at most ``ENTRY_PASSES``; the first ``ENTRY_SLOTS`` such
    points per line and pass). Where no walk entered the workspace nothing is solved.

    Args:
        robot: the arm (static).
        lines: L paths (leading axis L).
        lam: (N,) ascending positions [m].
        states: PointState with (L, N) leaves, the walks' merged states.
        origin: (L, R) grid index where each line's round-r walk started (its ``piece`` r).

    Returns:
        PointState with (L, N) leaves.
    """
    L, N = states.converged.shape
    S = min(ENTRY_SLOTS, N)
    rows = jnp.arange(L)[:, None]
    no = jnp.zeros((L, 1), bool)
    k = jnp.arange(N)
    start = jnp.take_along_axis(origin, jnp.clip(states.piece, 0, origin.shape[1] - 1), axis=1)  # (L, N): the walk's start of each point

    def to_repair(states, fresh):
        """(L, N): not converged, with a newly converged neighbour reached later than it; and
        whether that neighbour is the left one."""
        # Neighbour i - 1 (i + 1) newly converged and farther from its walk's start than i.
        left = jnp.concatenate([no, fresh[:, :-1] & (start[:, :-1] >= k[1:])], axis=1)
        right = jnp.concatenate([fresh[:, 1:] & (start[:, 1:] <= k[:-1]), no], axis=1)
        return ~states.converged & (left | right), left

    def body(c):
        states, todo, from_left, n = c
        idx = jax.vmap(lambda t: jnp.nonzero(t, size=S, fill_value=N)[0])(todo)  # (L, S); N: none
        real = idx < N
        i = jnp.minimum(idx, N - 1)
        nb = jnp.clip(jnp.where(from_left[rows, i], i - 1, i + 1), 0, N - 1)
        st = jax.vmap(lambda ln, i_l, q_l: jax.vmap(lambda j, q: solve_point(robot, ln, lam[j], q))(i_l, q_l))(lines, i, states.q[rows, nb])
        ok = real & st.converged & (st.sign == states.sign[rows, nb])
        st = st._replace(piece=states.piece[rows, nb])
        at = jnp.where(ok, i, N)  # index N: dropped by the scatter
        states = jax.tree_util.tree_map(lambda x, y: x.at[rows, at].set(y, mode="drop"), states, st)
        fresh = jnp.zeros((L, N), bool).at[rows, at].set(True, mode="drop")
        return (states, *to_repair(states, fresh), n + 1)

    init = (states, *to_repair(states, states.converged), jnp.asarray(0))
    return jax.lax.while_loop(lambda c: jnp.any(c[1]) & (c[3] < ENTRY_PASSES), body, init)[0]


#: Relative margin on the reach bound when a walk skips the points beyond it: they could only be
#: hopeless (``_newton``), so skipping them changes nothing; the margin keeps every point that
#: is not hopeless in despite the rounding of the interval's ends (it widens the kept interval by
#: 1e-3 reach on a line through the first joint, up to sqrt(2e-3) reach on a grazing one).
REACH_MARGIN = 1e-3


def reach_interval(robot: Robot, path, lam: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Grid indices a <= b bounding the points of ``path`` on ``lam`` (N,) that may be within
    the reach bound (in the held position coordinates; with ``REACH_MARGIN``): the others are
    beyond it. A line meets the reach ball in one interval; an arc (or an arm with no finite
    reach bound) keeps the whole grid. Where nothing is within reach, b < a."""
    N = lam.shape[0]
    pos_rows = [r for r in robot.task_rows if r < 3]
    full = (jnp.asarray(0), jnp.asarray(N - 1))
    if not isinstance(path, Line) or not pos_rows or not np.isfinite(robot.reach):
        return full
    rows = jnp.array(pos_rows)
    R = robot.reach * (1 + REACH_MARGIN) + converge_tol(robot)
    # |P (foot - base + lam b)|^2 <= R^2: the chord about the point nearest the first joint,
    # from the perpendicular offset (no cancellation for a foot far along the line).
    f = (path.foot - jnp.asarray(robot.base, lam.dtype))[rows]
    b = path.direction[rows]
    bb = jnp.dot(b, b)
    moving = bb > 1e-12
    bb_safe = jnp.where(moving, bb, 1.0)
    centre = -jnp.dot(f, b) / bb_safe
    perp = f + centre * b
    room = R * R - jnp.dot(perp, perp)
    half = jnp.sqrt(jnp.maximum(room, 0.0) / bb_safe)
    a = jnp.searchsorted(lam, centre - half, side="left")
    hi = jnp.searchsorted(lam, centre + half, side="right") - 1
    # A direction without held position rows: the whole line is in reach or none of it.
    inside = jnp.dot(f, f) <= R * R
    a = jnp.where(moving, jnp.where(room >= 0, a, N), jnp.where(inside, 0, N))
    hi = jnp.where(moving, jnp.where(room >= 0, hi, -1), jnp.where(inside, N - 1, -1))
    return a, hi


def walk_lines(robot: Robot, lines, lam: jax.Array, seed: jax.Array, starts: tuple[jax.Array, jax.Array], each: Callable, fill, newton: str | None = None):
    """The point-by-point walk of :func:`ik_along_line` (stride 1) of L lines at once, with
    ``each(line, lam, state)`` evaluated at every point within reach.

    Each line is walked only over the grid points within the reach bound (:func:`reach_interval`,
    in the walk's order): the loop runs as many steps as the batch's longest such stretch
    instead of N. The points left out are beyond reach, where the walk carries its state through
    unchanged, so the states are those of ``vmap(ik_along_line)`` (pieces past gaps included:
    :func:`walk_pieces`); ``fill`` stands for ``each``'s outputs there.

    Args:
        robot: the arm (static).
        lines: L paths (leading axis L).
        lam: (N,) ascending positions [m].
        seed: (n,) configuration on the wanted branch.
        starts: (L,) grid indices and (L, n) configurations, from :func:`walk_starts`.
        each: (line, lam, PointState) -> pytree of arrays, for one point.
        fill: pytree of arrays with the shapes and dtypes of ``each``'s outputs: their values at
            the points not visited.
        newton: the Newton loop (static), as in :func:`ik_along_line`.

    Returns:
        ``each``'s outputs with (L, N, ...) leaves.
    """
    N = lam.shape[0]
    loop = check_newton(default_newton() if newton is None else newton)
    a, b = jax.vmap(lambda ln: reach_interval(robot, ln, lam))(lines)
    states = walk_pieces(robot, lines, lam, seed, starts, lambda st: _walk_within_reach(robot, lines, lam, a, b, st, loop))
    # ``each`` over all points at once (a wide batch, which XLA spreads over the CPU's cores; in
    # blocks of the visited points inside a loop it ran a third slower).
    out = jax.vmap(jax.vmap(lambda ln, l, st: each(ln, l, st), in_axes=(None, 0, 0)), in_axes=(0, None, 0))(lines, lam, states)
    i = jnp.arange(N)[None, :]
    visited = (i >= a[:, None]) & (i <= b[:, None])
    return jax.tree_util.tree_map(lambda o, f: jnp.where(visited.reshape(visited.shape + (1,) * (o.ndim - 2)), o, f), out, fill)


def _walk_within_reach(robot: Robot, lines, lam: jax.Array, a: jax.Array, b: jax.Array, starts: tuple[jax.Array, jax.Array], loop: str) -> PointState:
    """One walk of each of L lines over its grid points a..b (within reach) from ``starts``:
    PointState with (L, N) leaves in grid order, not converged beyond reach."""
    N = lam.shape[0]
    i0, q_first = starts
    # Visit f0 = max(i0, a), ..., b, then b0 = min(i0 - 1, b), ..., a: the points within reach in
    # the walk's order (i0, ..., N - 1, then i0 - 1, ..., 0), the start too where it is beyond
    # reach (the carry passes such points unchanged).
    f0, b0 = jnp.maximum(i0, a), jnp.minimum(i0 - 1, b)
    n_fwd = jnp.maximum(b - f0 + 1, 0)
    count = n_fwd + jnp.maximum(b0 - a + 1, 0)
    first = jax.vmap(lambda ln, i, q: _first_carry(robot, ln, lam, i, q))(lines, i0, q_first)
    L = i0.shape[0]
    # The states in walk order: (N, L, ...), slot k of every line written at step k.
    proto = PointState(q=q_first[0], converged=True, in_range=True, regular=True, sign=q_first[0][0], piece=jnp.zeros((), jnp.int32), rcond=q_first[0][0])
    states = jax.tree_util.tree_map(lambda x: jnp.zeros((N, L) + jnp.shape(x), jnp.result_type(x)), proto)

    def step_one(line, carry, k, f, bk, nf, first_l, cnt):
        idx = jnp.clip(jnp.where(k < nf, f + k, bk - (k - nf)), 0, N - 1)
        carry = jax.tree_util.tree_map(lambda u, v: jnp.where(k == nf, u, v), first_l, carry)
        return _advance(robot, line, lam, loop, carry, idx, k < cnt)

    def walk(c):
        k, carry, states = c
        carry, st = jax.vmap(step_one, in_axes=(0, 0, None, 0, 0, 0, 0, 0))(lines, carry, k, f0, b0, n_fwd, first, count)
        states = jax.tree_util.tree_map(lambda buf, o: jax.lax.dynamic_update_index_in_dim(buf, o, k, 0), states, st)
        return k + 1, carry, states

    steps = jnp.max(count)
    _, _, states = jax.lax.while_loop(lambda c: c[0] < steps, walk, (jnp.asarray(0, i0.dtype), first, states))

    # Back from walk order to grid order: point i of line l is at step slot(l, i).
    i = jnp.arange(N)[None, :]
    slot = jnp.where(i >= i0[:, None], i - f0[:, None], n_fwd[:, None] + b0[:, None] - i)
    visited = (i >= a[:, None]) & (i <= b[:, None])
    slot = jnp.where(visited, slot, 0)

    def back(buf):
        return jnp.take_along_axis(jnp.moveaxis(buf, 0, 1), slot.reshape(slot.shape + (1,) * (buf.ndim - 2)), axis=1)

    states = jax.tree_util.tree_map(back, states)
    return states._replace(converged=states.converged & visited)
