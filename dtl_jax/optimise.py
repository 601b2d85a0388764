"""Placement optimisation: the DTL length and its gradient, a surrogate where it is flat, and
gradient searches over conveyor placements (``optimise_placement``, ``max_line_speed``).

**Roots.** L(line; v) = total length of DTL(v). Its roots come from ``tracking.refine_intervals``
(bisection, no derivative). Each root lam_r solves one scalar condition F(lam, foot, b) = 0, found
at the root by which part of the predicate holds with equality there:

- a speed root: eps(lam) v - 1 = 0 (or v_min(lam) - v = 0 for the gravity band's lower end);
- a joint-range end: q_i(lam) - q_i,lim = 0, with q(lam) the IK map (distances to range ends are
  measured on the circle: a bisected root may sit a hair past the end);
- a workspace edge or a singular point: the GTL ends where the task Jacobian's rcond falls to
  ``ik.SINGULAR_RCOND``, just short of the singular surface; there F = det J(q(lam)) - det J(q_r),
  the level set of det J through the root (J is still regular, so q(lam) is differentiable; its
  large derivatives and det's small ones multiply to a finite, well-conditioned ratio).

and d lam_r = -(dF/dfoot . dfoot + dF/db . db) / (dF/dlam), every F derivative through the IK map's
own implicit-function rule (``ik.solve_ik`` with zero iterations at the converged q).

**Surrogate.** Where L = 0 its gradient is 0; the searches then follow a surrogate s <= 0 in
metres (so that its gradients are of the size of L's): at every grid point inside the GTL,
reach * clip(log min(vbar / v, v / v_min), -FLOOR, 0) / FLOOR, in [-reach, 0]; at every
``REACH_STRIDE``-th grid point, -reach - r with r = min over q of |[task miss; reach * range
excess]| at p(lam) (``ik.nearest_reachable``: Levenberg-Marquardt on the exact Hessian of that
residual, converged): the distance to the workspace where only reach is missing, below the
distance to the set reachable within the ranges where a range is exceeded. s is the best of these, and its derivative that
point's (the envelope theorem: the residual's q-derivative vanishes at the minimum, so
dr = e/r . de, de the residual's change at that q as the target moves).

**Window speed.** For ``max_line_speed``: the best window of k grid cells by its slowest point's
vbar (windows must stay in one GTL piece with v_min below that speed), derivative at that point.

**The grid moves.** A line's grid is centred on the base's projection onto it, an arc's spans
[-pi r, pi r]: both move with the placement, and the surrogate's and the window's points are grid
points, so their derivatives include that motion (dm = dm/dtheta + dm/dlam dlam). The roots do
not move with the grid (each is where its condition holds), except one at the grid's end.

**Searches.** Placements are (offset, height, direction, pitch) relative to the layout's conveyor
(``placement_line``); all starts are vmapped through one jitted program (``_objective_batch``),
differentiated in forward mode (``jax.jacfwd``: a few parameters), stepped by optax in the bound
box scaled to the unit cube and projected back onto it.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import cache as _cache
from dtl_jax import ik as _ik
from dtl_jax import linalg
from dtl_jax import robot as _robot
from dtl_jax import speed as _speed
from dtl_jax import tracking as _tracking
from dtl_jax.cache import Program
from dtl_jax.layout import Layout, unheld_motion_error

__all__ = ["PARAMS", "Evaluation", "PlacementResult", "default_bounds", "dtl_length", "eps_evaluations_per_line", "line_measures", "placement_objective", "max_line_speed", "optimise_placement", "placement_layout", "placement_line"]

#: Root kinds.
SPEED, SPEED_LOW, JOINT, EDGE = 0, 1, 2, 3

#: Surrogate: the floor of the log speed ratio inside the GTL (points outside score below it).
SURROGATE_FLOOR = 10.0
#: Levenberg-Marquardt steps for the distance to the reachable set, and the grid stride it uses.
REACH_ITERS = 32
REACH_STRIDE = 16


def _point_tangents(robot, limits, seed, speed, lam_r, q_near, path, dlam_r, dpath, dspeed):
    """At a point lam_r of the path (Newton from q_near), for tangents (dlam_r: the point's own,
    dpath: the path pytree's, dspeed): the root's d lam_r where lam_r is a root (see the module
    docstring; give a root dlam_r = 0), and the derivatives of the surrogate's speed margin and of
    vbar at the point moving by dlam_r (a grid point: the search grid moves with the placement).
    One function for the roots and the surrogate's and window's points: one copy of the
    differentiated speed in the program."""
    q_r = jax.lax.stop_gradient(_ik.solve_ik(robot, path.point(lam_r), path.rotation(lam_r), q_near, _ik.STEP_ITERS))
    lo, hi = jnp.asarray(robot.q_lower, q_r.dtype), jnp.asarray(robot.q_upper, q_r.dtype)
    # On the circle: the bisected root may sit a hair past the range end.
    d_lo, d_hi = _ik.range_end_distances(robot, q_r)
    dist = jnp.minimum(d_lo, d_hi)
    d_joint, joint_i = jnp.min(dist), jnp.argmin(dist)
    at_hi = d_hi[joint_i] < d_lo[joint_i]
    lim = jnp.where(at_hi, hi[joint_i], lo[joint_i])

    def conditions(lam, path, v):
        # q_r carries no tangent: point_speed's IK map (solve_ik at zero iterations) supplies
        # dq/d(lam, path) by the implicit function theorem on the moved target; the joint and
        # det J conditions read that q and its Jacobian from the same kinematics pass.
        sp, q, jac6 = _point_at(robot, limits, seed, q_r, lam, path)
        J = _ik.task_jacobian(robot, jac6)
        margin = _speed_margin(sp, v) * (robot.reach / SURROGATE_FLOOR)
        return jnp.stack([sp.eps * v - 1.0, sp.vmin - v, q[joint_i] - lim, linalg.det(J), margin, sp.vbar]), linalg.rcond(J)

    # One vmapped forward pass gives every condition's value and its derivatives along the
    # tangents and along lam (one copy of the computation to compile).
    primals = (lam_r, path, speed)
    z = jnp.zeros_like
    tangents = (jnp.stack([dlam_r, jnp.ones_like(lam_r)]), jax.tree_util.tree_map(lambda d, p: jnp.stack([d, z(p)]), dpath, path),
                jnp.stack([dspeed, z(speed)]))
    (vals, rc), (d, _) = jax.vmap(lambda t: jax.jvp(conditions, primals, t))(tangents)
    f_eps, f_vmin, rc = vals[0, 0], vals[0, 1], rc[0]
    d_th, d_lam = d[0], d[1]

    # Which condition holds at the root: the one closest to equality, each measured relative to its scale.
    tol = jnp.sqrt(jnp.finfo(q_r.dtype).eps)
    moving = speed > 0  # speed 0 (the GTL) has no speed roots
    score = jnp.stack([
        jnp.where(moving, jnp.abs(f_eps), jnp.inf),
        jnp.where(moving & jnp.isfinite(f_vmin), jnp.abs(f_vmin) / jnp.where(moving, speed, 1.0), jnp.inf),
        d_joint,
    ])
    # Near a singular configuration the boundary is the singular surface (a joint range ending at
    # the same place, as q2 = 0 at the two-link's outer edge, has an ill-conditioned derivative).
    near_singular = rc < 10 * _ik.singular_rcond(robot)
    kind = jnp.where((jnp.min(score) < tol) & ~near_singular, jnp.argmin(score), EDGE)
    ok = jnp.isfinite(d_lam[:4]) & (jnp.abs(d_lam[:4]) > 0) & jnp.isfinite(d_th[:4])
    by_condition = jnp.where(ok, -d_th[:4] / jnp.where(ok, d_lam[:4], 1.0), 0.0)
    return by_condition[kind], d_th[4], d_th[5]


def _point_at(robot, limits, seed, q, lam, path):
    """Speed quantities at p(lam) with the converged q held, and that q and its site Jacobian:
    derivatives in (lam, path) come from the IK map's implicit-function rule."""
    st = _ik.PointState(q=q, converged=jnp.array(True), in_range=jnp.array(True), regular=jnp.array(True), sign=jnp.array(1.0, q.dtype), piece=jnp.array(0, jnp.int32), rcond=jnp.array(1.0, q.dtype))
    return _speed.point_speed_and_pose(robot, limits, path, lam, st, seed)


def _log_ratio(num, den):
    """log(num / den) for num, den >= 0 (inf allowed): -inf where num = 0 or den = inf, +inf where
    den = 0 < num; finite gradients (double where)."""
    ok = (num > 0) & (den > 0) & jnp.isfinite(num) & jnp.isfinite(den)
    val = jnp.log(jnp.where(ok, num, 1.0)) - jnp.log(jnp.where(ok, den, 1.0))
    pos_inf = (num > 0) & ((den == 0) | jnp.isposinf(num) & jnp.isfinite(den))
    return jnp.where(ok, val, jnp.where(pos_inf, jnp.inf, -jnp.inf))


def _speed_margin(sp, speed):
    """log of the worst speed ratio at one point: min(log(vbar / v), log(v / v_min)), clipped to
    [-SURROGATE_FLOOR, 0]; 0 when v = 0 (the GTL)."""
    v = jnp.where(speed > 0, speed, 1.0)
    m = jnp.minimum(_log_ratio(sp.vbar, v), _log_ratio(v, sp.vmin))
    return jnp.where(speed > 0, jnp.clip(m, -SURROGATE_FLOOR, 0.0), 0.0)


class Measures(NamedTuple):
    """What one line evaluation gives (scalars; see :func:`line_measures`)."""

    total: jax.Array  # [m] total length of DTL(v) (the GTL for v = 0)
    longest: jax.Array  # [m] its longest interval
    surrogate: jax.Array  # [m] <= 0, see the module docstring
    window_speed: jax.Array  # [m/s] highest speed with a window of window_k grid cells in the DTL (0 when not asked for)


def _window_reduce(x, m, op, pad):
    """(N,) op over x[i : i + m] for every start i (m traced, 1 <= m), by a doubling table; entries
    whose window runs past the end are padded with ``pad``."""
    N = x.shape[0]
    levels = [x]
    while (1 << len(levels)) <= N:
        prev, w = levels[-1], 1 << (len(levels) - 1)
        levels.append(op(prev, jnp.concatenate([prev[w:], jnp.full((w,), pad, x.dtype)])))
    table = jnp.stack(levels)  # table[j, i] = op over x[i : i + 2^j]
    j = jnp.floor(jnp.log2(jnp.maximum(m, 1).astype(x.dtype))).astype(jnp.int32)
    j = jnp.clip(j, 0, len(levels) - 1)
    i = jnp.arange(N)
    second = jnp.clip(i + m - (1 << j), 0, N - 1)
    out = op(table[j, i], table[j, second])
    return jnp.where(i + m <= N, out, pad)


def _evaluate(robot, n_iv, limits, seed, lam, speed, window_k, line):
    """Primal of :func:`line_measures`, with what its tangent rule needs."""
    states, sp = _speed.evaluate_line(robot, limits, line, lam, seed, entries=False)  # compile time: see ik_along_line
    # The DTL's pieces are split each by itself (``ik.range_stops``' hold); the windows, which
    # may span its gaps, where the GTL is. (The junctions once, for both.)
    joined = _ik.walk_junctions(robot, line, lam, states, n_iv)
    closed = _ik.closed_grid(line, lam)
    stops = _ik.range_stops(robot, states, closed, joined=joined, hold=_tracking._predicate(states, sp, speed))
    stops_g = _ik.range_stops(robot, states, closed, joined=joined)
    iv = _tracking.refine_intervals(robot, limits, line, lam, seed, states, sp, speed, n_iv, SEARCH_BISECT, stops)
    k = jnp.arange(n_iv)
    lengths = jnp.where(k < iv.count, iv.end - iv.start, 0.0)
    # On a closed path (an arc's whole circle) an interval from the grid's first point and one to
    # its last are one stretch through the seam, as the query reports it (``tracking._wrap``):
    # the last counts the first's length too, where no joint's range end is at the seam.
    closed = jnp.asarray(closed)
    last = jnp.maximum(iv.count - 1, 0)
    span_tol = 1e-12 * (lam[-1] - lam[0])
    join = closed & iv.seam & (iv.count >= 2) & (iv.start[0] <= lam[0] + span_tol) & (iv.end[last] >= lam[-1] - span_tol)
    lengths = lengths.at[last].add(jnp.where(join, lengths[0], 0.0))
    i_long = jnp.argmax(lengths)
    aux = dict(iv=iv, states=states, i_long=i_long, join=join & (i_long == last))
    # Inside the GTL: reach * (speed margin) / FLOOR at every grid point, in [-reach, 0];
    # outside: -reach - (distance to the reachable set), on every REACH_STRIDE-th grid point.
    # The surrogate is the best of them: metres, like the length it stands in for.
    R = robot.reach
    m_in = jnp.where(states.valid, jax.vmap(lambda p: _speed_margin(p, speed))(sp) * (R / SURROGATE_FLOOR), -jnp.inf)
    sub = lam[::REACH_STRIDE]
    q_lm = jax.vmap(lambda l: _ik.nearest_reachable(robot, line.point(l), line.rotation(l), seed, REACH_ITERS))(sub)
    e = jax.vmap(lambda q, l: _ik.residual(robot, *_robot.site_pose(robot, q), line.point(l), line.rotation(l)))(q_lm, sub)
    viol = jax.vmap(lambda q: _ik.range_violation(robot, q))(q_lm)
    r = jnp.sqrt(jnp.sum(e**2, axis=-1) + robot.reach**2 * jnp.sum(viol**2, axis=-1))
    m_out = -R - r
    i_in, i_out = jnp.argmax(m_in), jnp.argmax(m_out)
    use_in = m_in[i_in] >= m_out[i_out]
    s_val = jnp.where(use_in, m_in[i_in], m_out[i_out])
    aux.update(i_in=i_in, use_in=use_in, e_out=e[i_out], r_out=r[i_out], i_out=i_out, q_out=q_lm[i_out])
    # The best window of window_k cells (window_k + 1 points), by its slowest point; 0 where the
    # window leaves the GTL, crosses a singular split or a joint's range end, or has v_min above
    # that speed.
    vb = jnp.where(states.valid, sp.vbar, 0.0)
    vlo = jnp.where(states.valid, sp.vmin, jnp.inf)
    cell_bad = _ik.motion_cuts(states, joined) | stops_g.stop  # (and a joint's range end each point passes)
    # On a closed path a window may run through the seam (where the intervals join there): the
    # grid's points and cells twice over (its last point is its first), windows starting in the
    # first turn.
    N = lam.shape[0]
    M = N - 1  # cells
    k = jnp.clip(window_k, 1, M)
    vb2, vlo2 = jnp.concatenate([vb, vb[1:]]), jnp.concatenate([vlo, vlo[1:]])
    bad2 = jnp.concatenate([cell_bad, cell_bad]).astype(vb.dtype)
    starts = jnp.arange(2 * M + 1)
    w_min = _window_reduce(vb2, k + 1, jnp.minimum, jnp.inf)
    w_lo = _window_reduce(vlo2, k + 1, jnp.maximum, -jnp.inf)
    w_bad = jnp.concatenate([_window_reduce(bad2, k, jnp.maximum, 1.0), jnp.ones(1, vb.dtype)])
    fits = jnp.where(closed & iv.seam, starts < M, starts + k <= M) & (window_k <= M)  # (a window past a whole turn: none)
    V = jnp.where(fits & (w_bad == 0) & (w_lo <= w_min) & jnp.isfinite(w_min) & (window_k > 0), w_min, 0.0)
    i_w = jnp.argmax(V)
    in_win = (starts >= i_w) & (starts <= i_w + k)
    j_w = jnp.argmin(jnp.where(in_win, vb2, jnp.inf))
    aux.update(j_w=jnp.where(j_w > M, j_w - M, j_w))  # the same point in the first turn
    w_val = V[i_w]
    m = Measures(iv.length(), lengths[i_long], s_val, w_val)
    return m, aux


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def line_measures(robot, n_iv, limits, seed, lam, speed, window_k, path) -> Measures:
    """DTL(v) measures of a conveyor path: jax functions, differentiable (forward mode) in speed
    and the path's parameters; the other arguments are held constant (their tangents are ignored).

    Args:
        robot: the arm (static).
        n_iv: most intervals per line (static).
        limits: joint limits.
        seed: (n,) IK seed.
        lam: (N,) the bracketing grid [m].
        speed: v [m/s]; 0 gives the GTL.
        window_k: int, the window for ``window_speed`` in grid cells (0: window_speed is 0).
        path: the conveyor path (``ik.Line`` or ``ik.Arc``; its tool orientation is held: give
            it no tangent).

    Returns:
        Measures (total and longest length [m], surrogate, window speed [m/s]).
    """
    return _evaluate(robot, n_iv, limits, seed, lam, speed, window_k, path)[0]


@line_measures.defjvp
def _line_measures_jvp(robot, n_iv, primals, tangents):
    limits, seed, lam, speed, window_k, path = primals
    dlam, dspeed, dpath = tangents[2], tangents[3], tangents[5]
    m, aux = _evaluate(robot, n_iv, *primals)
    iv, states = aux["iv"], aux["states"]
    real = jnp.arange(n_iv) < iv.count
    roots = jnp.concatenate([iv.start, iv.end])
    sign = jnp.concatenate([-jnp.ones(n_iv), jnp.ones(n_iv)]).astype(lam.dtype)
    mask = jnp.concatenate([real, real])
    # Start Newton at each root from the nearest grid point inside the interval.
    inside = jnp.where(sign < 0, jnp.searchsorted(lam, roots, side="left"), jnp.searchsorted(lam, roots, side="right") - 1)
    inside = jnp.clip(inside, 0, lam.shape[0] - 1)
    # A root at the grid's end is the search range's end, not a condition: no derivative.
    at_grid_end = (roots <= lam[0]) | (roots >= lam[-1])
    # The roots, then the surrogate's best point inside the GTL (its speed margin) and the
    # window's slowest point (its vbar): all derivatives from one vmapped pass. The two grid
    # points move with the grid (dlam: a line's grid is centred on the base's projection, an
    # arc's scales with its radius); a root is where its condition holds, wherever the grid is.
    pts = jnp.stack([aux["i_in"], aux["j_w"]])
    at = jnp.concatenate([roots, lam[pts]])
    d_at = jnp.concatenate([jnp.zeros_like(roots), dlam[pts]])
    q_near = jnp.concatenate([states.q[inside], states.q[pts]])
    tan, d_margin, d_vbar = jax.vmap(lambda r, qn, dl: _point_tangents(robot, limits, seed, speed, r, qn, path, dl, dpath, dspeed))(at, q_near, d_at)
    # A root at the grid's end is the search range's end and moves with it: by the centre's
    # motion on a line, by -+pi dr on an arc's [-pi r, pi r] (a stretch through the seam: its two
    # pieces' ends there, pi dr + pi dr, the growth of the circle's length).
    end_tan = jnp.where(roots <= lam[0], dlam[0], dlam[-1])
    tan = jnp.where(mask, jnp.where(at_grid_end, end_tan, tan[: 2 * n_iv]), 0.0)
    d_total = jnp.sum(sign * tan)
    d_longest = jnp.where(iv.count > 0, tan[n_iv + aux["i_long"]] - tan[aux["i_long"]], 0.0)
    d_longest += jnp.where(aux["join"], tan[n_iv] - tan[0], 0.0)  # the first interval's part, through the seam
    dm_in, dv = d_margin[2 * n_iv], d_vbar[2 * n_iv + 1]
    d_win = jnp.where((m.window_speed > 0) & jnp.isfinite(dv), dv, 0.0)
    # Outside: r = |[e; w viol]| at its minimum over q, so dr = e/r . de with de the residual's
    # change at that q (envelope) as its target moves: with the path, and along it with the grid.
    e, r = aux["e_out"], aux["r_out"]
    lam_out, dlam_out = lam[::REACH_STRIDE][aux["i_out"]], dlam[::REACH_STRIDE][aux["i_out"]]
    pos, rot = _robot.site_pose(robot, aux["q_out"])
    de = jax.jvp(lambda pth, l: _ik.residual(robot, pos, rot, pth.point(l), pth.rotation(l)), (path, lam_out), (dpath, dlam_out))[1]
    # Where the minimum reaches the target (r at the IK's convergence tolerance: a configuration
    # within the ranges reaches it, on another branch than the seed's, or a singular one) e / r
    # is a direction of rounding, not a derivative: r is 0 about the placement, and so is dr.
    away = r > _ik.converge_tol(robot)
    dr = jnp.dot(e, de) / jnp.where(away, r, 1.0)
    dm_out = jnp.where(away, -dr, 0.0)
    d_sur = jnp.where(aux["use_in"], dm_in, dm_out)
    d_sur = jnp.where(jnp.isfinite(d_sur), d_sur, 0.0)
    return m, Measures(d_total, d_longest, d_sur, d_win)


# ---------------------------------------------------------------------------------------------
# Placement search


#: Placement parameters, in this order: offset d [m] along the (turned) normal, height [m] along
#: the conveyor plane's upward normal, direction (yaw) [rad] of b about that normal, and pitch
#: [rad] of b toward it.
PARAMS = ("offset", "height", "direction", "pitch")
#: An arc conveyor's placement parameters: its centre moved in the arc's plane along the layout's
#: start direction (centre_u) and along axis x start (centre_v) [m], its radius [m], and the start
#: point turned about the axis by angle [rad] (the held tool orientation turns with it where
#: the tool turns with the part).
ARC_PARAMS = ("centre_u", "centre_v", "radius", "angle")
UNITS = {"offset": "m", "height": "m", "direction": "rad", "pitch": "rad", "centre_u": "m", "centre_v": "m", "radius": "m", "angle": "rad"}
#: Grid points along each line during a search, and most intervals per line.
SEARCH_GRID = 512
SEARCH_INTERVALS = 8
#: Bisection steps per root in a search: the grid spacing / 2^32, ~1e-12 m for a 1 m reach (the
#: roots' derivatives need the root, not 1e-18 m of it). A line with more intervals than
#: SEARCH_INTERVALS counts only the first ones (its length is underestimated, never over).
SEARCH_BISECT = 32
#: Adam's initial step, as a fraction of each bound's span (cosine-decayed to 1% of it).
DEFAULT_STEP = 0.03
#: A start outside the DTL (objective <= 0) whose objective has not risen in this many steps is
#: restarted at a new random placement in the bounds (seed ``RESTART_SEED``), its optimizer
#: moments reset: where the surrogate is flat (only another branch reaches the line) it would
#: otherwise stay where it is to the end. Not in the last STALL_STEPS steps.
STALL_STEPS = 10
RESTART_SEED = 1


class Frame(NamedTuple):
    """The conveyor's reference frame (a pytree): the layout's origin, b, n and the plane's upward
    normal h, and the layout's own parameter values (d, 0, 0, 0)."""

    origin: jax.Array
    b: jax.Array
    n: jax.Array
    h: jax.Array
    defaults: jax.Array  # (4,) in PARAMS order


class ArcFrame(NamedTuple):
    """An arc conveyor's reference (a pytree): the layout's centre, axis, start and axis x start,
    its tool orientation at lam = 0 and ``turns``, and the defaults (0, 0, radius, 0)."""

    centre: jax.Array
    axis: jax.Array
    start: jax.Array
    e2: jax.Array
    rot: jax.Array
    turns: jax.Array
    defaults: jax.Array  # (4,) in ARC_PARAMS order


def _params_of(layout: Layout) -> tuple[str, ...]:
    return ARC_PARAMS if layout.conveyor.path == "arc" else PARAMS


def _arc_frame_np(layout: Layout):
    c = layout.conveyor
    a, e1 = np.asarray(c.axis, float), np.asarray(c.start, float)
    return (np.asarray(c.centre, float), a, e1, np.cross(a, e1), _speed.tool_rotation(layout), np.asarray(1.0 if c.tool_turns else 0.0),
            np.array([0.0, 0.0, c.radius, 0.0]))


def placement_arc(frame: ArcFrame, params: jax.Array) -> _ik.Arc:
    """The arc of placement ``params`` (4,) in ARC_PARAMS order (jax arrays)."""
    u, v, r, ang = params[0], params[1], params[2], params[3]
    start = jnp.cos(ang) * frame.start + jnp.sin(ang) * frame.e2
    rot = linalg.matmul(_ik._axis_rotation(frame.axis, frame.turns * ang), frame.rot)
    return _ik.Arc(centre=frame.centre + u * frame.start + v * frame.e2, axis=frame.axis, start=start, radius=r, rot=rot, turns=frame.turns)


def _frame_np(layout: Layout):
    c = layout.conveyor
    b, n = np.asarray(c.direction, float), np.asarray(c.normal, float)
    h = np.cross(b, n)
    if np.dot(h, np.asarray(layout.robot.mj_model.opt.gravity, float)) > 0:
        h = -h  # up is against gravity
    return np.asarray(c.origin, float), b, n, h, np.array([c.offset, 0.0, 0.0, 0.0])


def frame_of(layout: Layout, dtype=None) -> Frame | ArcFrame:
    """The layout's frame: h = b x n, turned against gravity when gravity is not in the plane (an
    arc conveyor's: :class:`ArcFrame`)."""
    dtype = dtype or jnp.result_type(float)
    if layout.conveyor.path == "arc":
        return ArcFrame(*(jnp.asarray(x, dtype) for x in _arc_frame_np(layout)))
    return Frame(*(jnp.asarray(x, dtype) for x in _frame_np(layout)))


def placement_line(frame: Frame, params: jax.Array):
    """The line of placement ``params`` (4,) in PARAMS order.

    b is turned by the yaw psi about h, then pitched by phi toward h; the normal turns with the yaw:
    ``b = cos(phi) (cos(psi) b0 + sin(psi) n0) + sin(phi) h``, ``n = cos(psi) n0 - sin(psi) b0``,
    and the foot is ``origin + height h + offset n``. Works on numpy arrays too (in float64).

    Returns:
        foot (3,) [m], b (3,), n (3,).
    """
    xp = np if isinstance(params, np.ndarray) else jnp
    d, z, psi, phi = params[0], params[1], params[2], params[3]
    b1 = xp.cos(psi) * frame.b + xp.sin(psi) * frame.n
    n1 = xp.cos(psi) * frame.n - xp.sin(psi) * frame.b
    b = xp.cos(phi) * b1 + xp.sin(phi) * frame.h
    foot = frame.origin + z * frame.h + d * n1
    return foot, b, n1


def placement_layout(layout: Layout, params: dict[str, float]) -> Layout:
    """The layout with its conveyor moved to ``params`` (names from PARAMS; others as the layout's):
    origin raised by the height, direction and normal turned, offset set. For an arc (ARC_PARAMS):
    centre moved, radius set, start turned (and the tool orientation with it where it turns)."""
    if layout.conveyor.path == "arc":
        import mujoco

        centre, a, e1, e2, rot, turns, defaults = _arc_frame_np(layout)
        full = defaults.copy()
        for k, v in params.items():
            full[ARC_PARAMS.index(k)] = float(v)
        u, v, r, ang = full
        start = np.cos(ang) * e1 + np.sin(ang) * e2
        # The tool orientation turned about the axis with the start (where the tool turns).
        q0, turn, quat = np.zeros(4), np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(q0, np.ascontiguousarray(rot, float).reshape(-1))
        mujoco.mju_axisAngle2Quat(turn, a, float(turns) * ang)
        mujoco.mju_mulQuat(quat, turn, q0)
        return layout.with_conveyor(centre=centre + u * e1 + v * e2, radius=float(r), start=start / np.linalg.norm(start),
                                    orientation=quat / np.linalg.norm(quat) if layout.robot.has_rotation else None)  # (a task without rotation takes none)
    fr = Frame(*_frame_np(layout))
    full = fr.defaults.copy()
    for k, v in params.items():
        full[PARAMS.index(k)] = float(v)
    _, b, n = placement_line(fr, full)
    b, n = b / np.linalg.norm(b), n / np.linalg.norm(n)
    return layout.with_conveyor(origin=fr.origin + full[1] * fr.h, direction=b, normal=n, offset=float(full[0]))


def default_bounds(layout: Layout) -> dict[str, tuple[float, float]]:
    """Search bounds: offsets and heights at which the unturned line meets the reach ball about the
    first joint (its centre's coordinate +- reach), yaw in [-pi/2, pi/2] (with the offset's sign
    that is every line in the plane), pitch in [-pi/4, pi/4]."""
    rob, c = layout.robot, layout.conveyor
    if c.path == "arc":
        R = float(rob.reach)
        return {"centre_u": (-R, R), "centre_v": (-R, R), "radius": (0.02 * R, 1.5 * R), "angle": (-np.pi, np.pi)}
    _, _, n, h, _ = _frame_np(layout)
    rel = np.asarray(rob.base, float) - np.asarray(c.origin, float)
    cn, ch, R = float(rel @ n), float(rel @ h), float(rob.reach)
    return {"offset": (cn - R, cn + R), "height": (ch - R, ch + R), "direction": (-np.pi / 2, np.pi / 2), "pitch": (-np.pi / 4, np.pi / 4)}


def _objective_batch(robot, vary, limits, rot, seed, half, frame, lo, hi, speed, window, window_k, longest, x):
    """Objective, its derivative in x and the line measures for a batch x (S, P) in [0, 1].

    The placement is ``lo + (hi - lo) x``: the search works in the box scaled to the unit cube
    (so one step size suits metres and radians). With window = 0 the objective is the length of
    DTL(speed[s]) (its longest interval's where ``longest``); with window > 0 (window_k grid
    cells) it is the highest speed with a window. One compiled program per robot, vary, batch
    size and grid serves all three.
    """
    arc = isinstance(frame, ArcFrame)
    idx = jnp.array([(ARC_PARAMS if arc else PARAMS).index(k) for k in vary])
    for_speed = window > 0

    def obj(x, v):
        theta = lo + (hi - lo) * x
        full = frame.defaults.at[idx].set(theta)
        if arc:
            # The whole circle: lam over [-pi r, pi r], the grid scaling with r.
            path = placement_arc(frame, full)
            lam = path.radius * half  # its ends move with r: line_measures' grid-end roots use that
            # The window in grid cells of this circle (its spacing is 2 pi r / (N - 1)).
            cell = 2 * jnp.pi * jax.lax.stop_gradient(path.radius) / (half.shape[0] - 1)
            wk = jnp.clip(jnp.ceil(window / cell - 1e-9), 0, half.shape[0]).astype(jnp.int32)  # N: longer than the circle
        else:
            foot, b, _ = placement_line(frame, full)
            # The grid is centred on the base's projection and moves with the line: the
            # surrogate's and the window's grid points, and a root at the grid's end, move with it.
            center = jnp.dot(jnp.asarray(robot.base, foot.dtype) - foot, b)
            path, lam, wk = _ik.Line(foot, b, rot), center + half, window_k
        v = jnp.where(for_speed, 0.0, v)  # the window search works on the GTL
        m = line_measures(robot, SEARCH_INTERVALS, limits, seed, lam, v, jnp.where(for_speed, wk, 0), path)
        # Infeasible placements score below 0, in metres, so that their gradients are of the size
        # of the feasible ones' (Adam's step memory carries over when a start crosses over).
        short = m.longest - window  # in (-window, 0): a GTL interval, too short
        J_speed = jnp.where(m.window_speed > 0, m.window_speed, jnp.where(m.longest > 0, short, m.surrogate - window))
        length = jnp.where(longest, m.longest, m.total)
        J_length = jnp.where(length > 0, length, m.surrogate)
        J = jnp.where(for_speed, J_speed, J_length)
        return J, (J, m, theta)

    def one(x, v):
        dJ, aux = jax.jacfwd(obj, has_aux=True)(x, v)
        return aux[0], dJ, aux[1], aux[2]

    return jax.vmap(one)(x, speed)


_objective_batch = Program(_objective_batch, static_argnums=(0, 1))


@dataclasses.dataclass(frozen=True)
class PlacementResult:
    """The best placement found.

    Attributes:
        layout: the layout with the best conveyor placement (``save_layout`` writes it).
        params: the varied parameters' values {name: value} [m or rad].
        speed: the line speed [m/s] (the target for ``optimise_placement``; the highest found for
            ``max_line_speed``).
        dtl: DTL(speed) intervals [m] of the best line (``dynamic_tracking_line``, default grid).
        dtl_length: their total length [m].
        history: per start and step: "params" (S, T+1, P), "objective" (S, T+1) and "value"
            (S, T+1): the DTL length [m] (its longest interval's for objective="longest"; the
            window speed [m/s] for ``max_line_speed``) the search saw, on its coarser search
            grid: an estimate, which can miss a gap of a few mm and so exceed ``dtl_length``
            (a fresh query at the best placement, on the default grid: the number to use).
        vary: the parameter names, in the order of the last axis of history["params"].
        bounds: {name: (lo, hi)} used.
        best: (start, step) of the placement returned: of each start's best by the search grid,
            the one whose fresh DTL query is longest (``optimise_placement``) or whose exact
            speed is highest (``max_line_speed``).
        line_evaluations: lines evaluated (with their derivatives) during the search.
        seconds: wall time of the search [s].
        window: the tracking window [m] (``max_line_speed``), else None.
        restarts: starts restarted at a new random placement (``STALL_STEPS``: no progress
            outside the DTL); history["params"] jumps where a start was.
    """

    layout: Layout
    params: dict
    speed: float
    dtl: list
    dtl_length: float
    history: dict
    vary: tuple
    bounds: dict
    best: tuple
    line_evaluations: int
    seconds: float
    window: float | None = None
    restarts: int = 0


def _check_vary(layout, vary, bounds):
    names = _params_of(layout)
    if vary is None:  # the default: the offset and direction of a line, the centre and radius of an arc
        vary = ("centre_u", "centre_v", "radius") if layout.conveyor.path == "arc" else ("offset", "direction")
    vary = (vary,) if isinstance(vary, str) else tuple(vary)
    if not vary:
        raise ValueError(f"vary: give at least one of {names}")
    for k in vary:
        if k not in names:
            raise ValueError(f"vary: unknown parameter {k!r}; allowed for {'an arc' if layout.conveyor.path == 'arc' else 'a line'}: {', '.join(names)}")
    if len(set(vary)) != len(vary):
        raise ValueError(f"vary: {vary} names a parameter twice")
    if layout.conveyor.path == "line":
        # A turned, moved or raised belt must stay where the arm tracks it (as a layout's must):
        # the yaw turns it towards n0, the pitch towards h, the offset moves it along n0 (a
        # layout's normal may leave a planar arm's plane where its offset is 0), the height
        # along h.
        _, _, n0, h, _ = _frame_np(layout)
        for k, v, how in (("direction", n0, "turns the belt towards"), ("pitch", h, "turns the belt towards"), ("offset", n0, "moves the belt along"),
                          ("height", h, "moves the belt along")):
            msg = unheld_motion_error(layout.robot, f"{k} (it {how} {np.round(v, 6).tolist()})", v) if k in vary else None
            if msg is not None:
                raise ValueError(f"vary: {msg}; leave {k} out")
    full = default_bounds(layout)
    for k, v in (bounds or {}).items():
        if k not in names:
            raise ValueError(f"bounds: unknown parameter {k!r}; allowed: {', '.join(names)}")
        try:
            lo, hi = (float(x) for x in v)
        except (TypeError, ValueError):
            raise ValueError(f"bounds[{k!r}]: expected (lo, hi), got {v!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds[{k!r}]: expected finite lo < hi, got {v!r}")
        if k == "radius" and lo <= 0:
            raise ValueError(f"bounds['radius']: an arc's radius must stay > 0, got {v!r}")
        full[k] = (lo, hi)
    return vary, {k: full[k] for k in vary}


def _starts(layout, vary, bounds, starts):
    lo = np.array([bounds[k][0] for k in vary])
    hi = np.array([bounds[k][1] for k in vary])
    if np.ndim(starts) == 0:
        S = int(starts)
        if S < 1:
            raise ValueError(f"starts: need at least 1, got {starts!r}")
        # The layout's own placement first, then a Latin hypercube over the bounds (fixed seed).
        rng = np.random.default_rng(0)
        theta = (lo + (hi - lo) * (rng.permuted(np.tile(np.arange(S), (len(vary), 1)), axis=1).T + rng.uniform(size=(S, len(vary)))) / S)
        c = layout.conveyor
        own = np.array([c.offset if k == "offset" else c.radius if k == "radius" else 0.0 for k in vary])
        theta[0] = own
    else:
        theta = np.asarray(starts, float)
        if theta.ndim != 2 or theta.shape[1] != len(vary) or not np.all(np.isfinite(theta)):
            raise ValueError(f"starts: expected an int or a finite (S, {len(vary)}) array in the order {vary}, got shape {np.shape(starts)}")
    # Starts beyond a bound move onto it (the search projects onto the box).
    return np.clip(theta, lo, hi), lo, hi


def _batch_args(layout, lo, hi, speeds, window, objective="total"):
    """The arguments of ``_objective_batch`` before x, for per-row speeds (S,), a window (or
    None) and the length objective (``OBJECTIVES``)."""
    dtype = jnp.result_type(float)
    rob = layout.robot
    r = _tracking.search_half_width(rob)
    # Lines: lam about the base's projection; arcs: the unit circle's angles (times the radius).
    half = jnp.linspace(-np.pi, np.pi, SEARCH_GRID, dtype=dtype) if layout.conveyor.path == "arc" else jnp.linspace(-r, r, SEARCH_GRID, dtype=dtype)
    window_k = 0 if window is None else int(np.ceil(window / (2 * r / (SEARCH_GRID - 1)) - 1e-9))
    if layout.conveyor.path == "arc":
        window_k = 0  # computed per placement from its radius (_objective_batch)
    elif window is not None and window_k + 1 > SEARCH_GRID:
        raise ValueError(f"window: {window} m is longer than the reach ball's diameter {2 * rob.reach:.4g} m")
    return (_speed.limits_of(layout, dtype), _speed.line_of(layout, dtype).rot, jnp.asarray(_speed.seed_of(layout, rob), dtype), half,
            frame_of(layout, dtype), jnp.asarray(lo, dtype), jnp.asarray(hi, dtype), jnp.asarray(speeds, dtype),
            jnp.asarray(window or 0.0, dtype), jnp.asarray(window_k), jnp.asarray(objective == "longest"))


class Evaluation(NamedTuple):
    """:func:`placement_objective` at a batch of S placements (numpy arrays)."""

    objective: np.ndarray  # (S,) what the search maximises (see the module docstring)
    gradient: np.ndarray  # (S, P) its derivative in the parameters [per m or per rad]
    length: np.ndarray  # (S,) DTL(v) length [m] (GTL for window searches)
    longest: np.ndarray  # (S,) its longest interval [m]
    window_speed: np.ndarray  # (S,) grid estimate of the highest speed with the window [m/s] (0 without one)
    surrogate: np.ndarray  # (S,) [m] <= 0: in [-reach, 0] inside the GTL, -reach - distance outside


def placement_objective(layout: Layout, vary=None, bounds=None, objective: str = "total"):
    """The search's objective as a function of placements, with its forward-mode gradient
    (``objective``: the DTL length measure, one of ``OBJECTIVES``).

    Returns:
        f(theta, speed=None, window=None) -> Evaluation, for theta (S, P) in the order of ``vary``
        [m, rad], speed a scalar or (S,) [m/s] (default the layout's), window [m] (None: the DTL
        length objective). It runs the same compiled program as the searches (lines of
        ``SEARCH_GRID`` points), so its gradient is the one they follow.
    """
    vary, bounds = _check_vary(layout, vary, bounds)
    _check_objective(objective)
    lo = np.array([bounds[k][0] for k in vary])
    hi = np.array([bounds[k][1] for k in vary])

    def f(theta, speed=None, window=None):
        theta = np.atleast_2d(np.asarray(theta, float))
        if theta.shape[1] != len(vary):
            raise ValueError(f"theta: expected (S, {len(vary)}) in the order {vary}, got {theta.shape}")
        v = layout.conveyor.speed if speed is None else speed
        args = _batch_args(layout, lo, hi, np.broadcast_to(np.asarray(v, float), theta.shape[:1]), window, objective)
        x = jnp.asarray((theta - lo) / (hi - lo), jnp.result_type(float))
        J, dJ, m, _ = _objective_batch(layout.robot, vary, *args, x)
        return Evaluation(np.asarray(J), np.asarray(dJ) / (hi - lo), np.asarray(m.total), np.asarray(m.longest), np.asarray(m.window_speed), np.asarray(m.surrogate))

    return f


def eps_evaluations_per_line() -> int:
    """eps evaluations one search line costs: its grid, the bisection of every root slot (as
    computed: masked slots included), and the derivative passes at the roots, the surrogate's
    point and the window's point (about three evaluations' work each)."""
    slots = 2 * SEARCH_INTERVALS
    return SEARCH_GRID + slots * SEARCH_BISECT + 3 * (slots + 2)


def dtl_length(layout: Layout, speed: float | None = None) -> float:
    """Total DTL(v) length [m] of the layout's line (v default: the layout's speed)."""
    return float(sum(b - a for a, b in _tracking.dynamic_tracking_line(layout, speed)))


#: What a placement search for a line speed lengthens: "total", the DTL's whole length (every
#: interval), or "longest", its longest interval (the stretch one workpiece can be tracked over:
#: the arm cannot follow a part across a gap between intervals).
OBJECTIVES = ("total", "longest")


def _check_objective(objective) -> str:
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {OBJECTIVES}, got {objective!r}")
    return objective


def _check_search(layout, vary, bounds, steps, warn=False):
    """The search's argument checks: (vary, bounds) as :func:`_check_vary` gives them, steps as
    an int >= 0; where ``warn``, :func:`warn_if_coarse_search` (once per public call)."""
    vary, bounds = _check_vary(layout, vary, bounds)
    if int(steps) < 0:
        raise ValueError(f"steps: must be >= 0, got {steps!r}")
    if warn:
        warn_if_coarse_search(layout, vary, bounds)
    return vary, bounds, int(steps)


#: Fewest points the placement search's grid should put across the reach's diameter on an arc
#: (its candidates are ranked on it and the best measured afresh by the queries, on their finer
#: grid, so fewer than the queries' ``tracking.ARC_POINTS_IN_REACH`` do).
SEARCH_POINTS_IN_REACH = 16


def warn_if_coarse_search(layout, vary, bounds) -> None:
    """Warn (``CoarseGridWarning``) where the search's grid of ``SEARCH_GRID`` points over each
    candidate arc's whole circle, at the largest radius it may take, puts fewer than
    ``SEARCH_POINTS_IN_REACH`` of them across the reach's diameter (radii above about
    10 x the reach): a window or DTL between two of them can be missed. (The placement returned
    is measured afresh by the queries, which grid only the stretch within reach.)"""
    import warnings

    c, reach = layout.conveyor, float(layout.robot.reach)
    if c.path != "arc" or not np.isfinite(reach):
        return
    r = float(bounds["radius"][1]) if "radius" in vary else float(c.radius)
    cell = 2 * np.pi * r / (SEARCH_GRID - 1)
    if 2 * reach < SEARCH_POINTS_IN_REACH * cell:
        top = (SEARCH_GRID - 1) * 2 * reach / (SEARCH_POINTS_IN_REACH * 2 * np.pi)
        warnings.warn(f"the placement search grids each arc's whole circle on {SEARCH_GRID} points, {cell:.3g} m apart at radius {r:g} m, against the "
                      f"arm's reach bound of {reach:.3g} m: windows between grid points can be missed; keep the radius at most {top:.3g} m "
                      "(bounds, CLI --bounds radius=LO:HI), or search a straight line near the arm", _tracking.CoarseGridWarning, stacklevel=4)


def _search(layout, speed, window, vary, bounds, starts, steps, optimizer, progress, objective="total"):
    import time

    import optax

    vary, bounds, steps = _check_search(layout, vary, bounds, steps)
    theta0, lo, hi = _starts(layout, vary, bounds, starts)
    rob = layout.robot
    args = _batch_args(layout, lo, hi, np.full(theta0.shape[0], speed), window, objective)
    u = jnp.asarray((theta0 - lo) / (hi - lo), jnp.result_type(float))
    opt = optimizer if optimizer is not None else optax.adam(optax.cosine_decay_schedule(DEFAULT_STEP, max(steps, 1), alpha=0.01))
    state = opt.init(u)
    update = jax.jit(opt.update)
    hist_theta, hist_J, hist_val, hist_dJ = [], [], [], []
    rng = np.random.default_rng(RESTART_SEED)
    S = theta0.shape[0]
    since = np.zeros(S, int)  # the step each start began (its last restart)
    restarts = 0
    t0 = time.perf_counter()
    bar = _progress(steps + 1, progress)
    for it in range(steps + 1):
        J, dJ, m, theta = _objective_batch(rob, vary, *args, u)
        hist_theta.append(np.asarray(theta))
        hist_J.append(np.asarray(J))
        hist_val.append(np.asarray(m.window_speed if window is not None else m.longest if objective == "longest" else m.total))
        hist_dJ.append(np.asarray(dJ))
        if it < steps:
            # optax minimises: the negated objective's gradient (0 where not finite).
            g = jnp.where(jnp.isfinite(dJ), -dJ, 0.0)
            upd, state = update(g, state, u)
            u = jnp.clip(optax.apply_updates(u, upd), 0.0, 1.0)
            stalled = _stalled(np.stack(hist_J[-STALL_STEPS - 1:], 1), it - since) if it + 1 < steps - STALL_STEPS else np.zeros(S, bool)
            if stalled.any():
                u, state = _restart(u, state, stalled, rng)
                since[stalled] = it + 1
                restarts += int(stalled.sum())
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best=f"{max(float(np.max(h)) for h in hist_J):.4g}")
    if bar is not None:
        bar.close()
    seconds = time.perf_counter() - t0
    history = {"params": np.stack(hist_theta, axis=1), "objective": np.stack(hist_J, axis=1), "value": np.stack(hist_val, axis=1)}
    s, t = np.unravel_index(np.argmax(history["objective"]), history["objective"].shape)
    params = {k: float(history["params"][s, t, i]) for i, k in enumerate(vary)}
    out = dict(params=params, history=history, vary=vary, bounds=bounds, best=(int(s), int(t)),
               line_evaluations=int(S * (steps + 1)), seconds=seconds, window=window, restarts=restarts)
    if window is not None:
        # The objective's gradient [per parameter unit] at each start's best, as evaluated there
        # (0 where not finite), for max_line_speed's push to the window's edge.
        dJ = np.stack(hist_dJ, axis=1)[np.arange(S), np.argmax(history["objective"], axis=1)]
        out["_grads"] = np.where(np.isfinite(dJ), dJ, 0.0) / (hi - lo)
    return out


def _start_bests(res) -> list[tuple[tuple[int, int], dict]]:
    """Each start's best step of a search by its objective: [((start, step), {name: value})]."""
    h = res["history"]
    return [((s, int(t)), {k: float(h["params"][s, t, i]) for i, k in enumerate(res["vary"])})
            for s, t in enumerate(np.argmax(h["objective"], axis=1))]


def _has_window(layout, window, v) -> bool:
    """Whether DTL(v) of the layout has an interval at least ``window`` [m] long."""
    return any(b - a >= window for a, b in _tracking.dynamic_tracking_line(layout, v))


def _stalled(J, age):
    """Starts to restart: outside the DTL (objective <= 0 throughout) for the last STALL_STEPS
    steps of their own (age: steps since each began), without the objective rising over them.

    Args:
        J: (S, STALL_STEPS + 1) or fewer columns: the last objectives, oldest first.
        age: (S,) steps since each start began.
    """
    if J.shape[1] < STALL_STEPS + 1:
        return np.zeros(J.shape[0], bool)
    return (age >= STALL_STEPS) & np.all(J <= 0, axis=1) & (J[:, 1:].max(axis=1) <= J[:, 0])


def _restart(u, state, rows, rng):
    """u (S, P) in the unit cube with the rows ``rows`` (S,) drawn afresh (uniform, rng), and the
    optimizer state's per-start leaves (those shaped as u: Adam's moments) zeroed on them."""
    new = jnp.asarray(rng.uniform(size=u.shape), u.dtype)
    mask = jnp.asarray(rows)[:, None]
    reset = jax.tree_util.tree_map(lambda x: jnp.where(mask, jnp.zeros_like(x), x) if getattr(x, "shape", None) == u.shape else x, state)
    return jnp.where(mask, new, u), reset


def _progress(total, progress):
    import sys

    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="placement", unit="step")


def optimise_placement(layout: Layout, speed: float | None = None, vary=None, bounds=None, starts=8, steps: int = 200,
                       optimizer=None, progress: bool | None = None, objective: str = "total") -> PlacementResult:
    """Place the conveyor where DTL(speed) is longest, by gradient ascent from several starts.

    The DTL length's gradient comes from its roots by the implicit function theorem
    (:func:`line_measures`); where the length is 0 a surrogate (the module docstring) leads back
    toward feasibility. All starts run at once (vmapped). The optimizer (optax; default Adam, its
    step ``DEFAULT_STEP`` of each bound's span, cosine-decayed) works on the box scaled to the
    unit cube, and each step is projected back onto the bounds.

    Args:
        layout: the workcell; its conveyor is the reference for the parameters.
        speed: line speed v [m/s] (default the layout's).
        vary: parameters to vary (default offset and direction; an arc's: centre_u, centre_v,
            radius), from PARAMS (ARC_PARAMS for an arc conveyor): "offset" [m], "height" [m], "direction" (yaw) [rad],
            "pitch" [rad]; the others keep the layout's values (offset d, height 0, yaw 0, pitch 0).
        bounds: {name: (lo, hi)} overriding :func:`default_bounds`.
        starts: number of starts (the layout's own placement, then a Latin hypercube, seed 0), or
            an (S, P) array of starting values in the order of ``vary``.
        steps: optimizer steps.
        optimizer: an ``optax.GradientTransformation`` (it minimises the negated objective).
        progress: show a tqdm bar (default: when stderr is a terminal).
        objective: what is lengthened (``OBJECTIVES``): "total", the DTL's whole length, or
            "longest", its longest interval (where the DTL may come in pieces: an arm tracks a
            part over one interval only).

    Returns:
        PlacementResult; ``.dtl`` is recomputed on the best layout with the default grid, and the
        best is chosen by that fresh query among each start's best by the search grid.
    """
    v = layout.conveyor.speed if speed is None else speed
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not (v > 0 and np.isfinite(v)):
        raise ValueError(f"speed: must be a positive finite number [m/s], got {speed!r}")
    _check_search(layout, vary, bounds, steps, warn=True)  # bad arguments before any compiling
    _check_objective(objective)
    # The final DTL query's programs compile (or load) in a second thread during the search (a
    # speed-up only: its failure costs no result; the final query reports any real error).
    with _cache.in_background(_tracking.prepare_queries, layout, quiet=True):
        res = _search(layout, float(v), None, vary, bounds, starts, steps, optimizer, progress, objective)
    best, dtl = _fresh_choice(layout, res, float(v), objective)
    return PlacementResult(layout=best, speed=float(v), dtl=dtl, dtl_length=float(sum(b - a for a, b in dtl)), **res)


def _fresh_choice(layout, res, speed, objective):
    """The best placement by a fresh DTL query (default grid) among each start's best by the
    search grid, which can miss a gap of a few mm and so rank two placements wrongly. Updates
    res's "params" and "best" to the one chosen; returns (its layout, its DTL). Costs one query
    per start that found a DTL."""
    J = res["history"]["objective"]
    cands = [c for c in _start_bests(res) if J[c[0]] > 0] or [(res["best"], res["params"])]
    cands.sort(key=lambda c: -J[c[0]])  # ties in the fresh value go to the higher grid value
    chosen = None
    for st, params in cands:
        lay = placement_layout(layout, params).with_speed(speed)
        dtl = _tracking.dynamic_tracking_line(lay)
        value = max((b - a for a, b in dtl), default=0.0) if objective == "longest" else sum(b - a for a, b in dtl)
        if chosen is None or value > chosen[0]:
            chosen = (value, st, params, lay, dtl)
    _, res["best"], res["params"], lay, dtl = chosen
    return lay, dtl


def max_line_speed(layout: Layout, window: float, vary=None, bounds=None, starts=8, steps: int = 200,
                   optimizer=None, progress: bool | None = None, rtol: float = 1e-6) -> PlacementResult:
    """The highest line speed at which some placement has a DTL interval at least ``window`` long.

    The search maximises, per placement, the grid estimate of that speed: the best window of the
    line's grid by its slowest point (its derivative is that point's, the envelope theorem);
    placements without such a window score by how short their longest GTL interval falls (or by
    the surrogate). At each start's best placement the speed is then found exactly, by bisection
    on v of "DTL(v) has an interval >= window" with ``dynamic_tracking_line`` (at the search
    grid's best; at the others only where they have a window above the speed found: one query
    each, as DTL(v) only shrinks as v grows), and the fastest is then pushed along the
    objective's gradient to where the window stops fitting (:func:`_push_to_edge`: the search
    grid's window is up to a cell longer than ``window``, so a search whose best is where a
    window just fits stops short of it).

    Args:
        window: the tracking window the process needs [m].
        rtol: relative tolerance of the final speed.
        Others as :func:`optimise_placement`.

    Returns:
        PlacementResult with ``.speed`` the highest speed [m/s] (0 and an empty DTL if no placement
        within the bounds has a GTL interval that long) and ``.dtl`` DTL(speed) there.
    """
    if isinstance(window, bool) or not isinstance(window, (int, float, np.floating)) or not (window > 0 and np.isfinite(window)):
        raise ValueError(f"window: must be a positive finite length [m], got {window!r}")
    _check_search(layout, vary, bounds, steps, warn=True)
    with _cache.in_background(_tracking.prepare_queries, layout, quiet=True):  # as in optimise_placement
        res = _search(layout, 0.0, float(window), vary, bounds, starts, steps, optimizer, progress)
    # Each start's best by the search grid, best first; the speed is found exactly at the first,
    # and another start's replaces it only where it has a window above that speed (one query
    # each): DTL(v) only shrinks as v grows, so that test decides which is faster.
    grads = res.pop("_grads")
    J = res["history"]["objective"]
    v, chosen = 0.0, None
    for (s, t), params in sorted(_start_bests(res), key=lambda c: -J[c[0]]):
        lay = placement_layout(layout, params)
        found = _window_speed(lay, float(window), rtol, float(res["history"]["value"][s, t]), v)
        if found > v or chosen is None:
            v, chosen = max(found, v), ((s, t), params, lay, grads[s])
    res["best"], res["params"], best, grad = chosen
    if v > 0:
        pushed = _push_to_edge(layout, res["vary"], res["bounds"], res["params"], grad, v, float(window), rtol)
        if pushed is not None:
            v, res["params"], best = pushed
    if v <= 0:
        return PlacementResult(layout=best, speed=0.0, dtl=[], dtl_length=0.0, **res)
    best = best.with_speed(v)
    dtl = _tracking.dynamic_tracking_line(best)
    return PlacementResult(layout=best, speed=v, dtl=dtl, dtl_length=float(sum(b - a for a, b in dtl)), **res)


#: max_line_speed's push to the window's edge: how far [search grid cells] the placement moves
#: along the objective's gradient per try, at most how many tries, and the bisections that place
#: the edge within a try.
PUSH_CELLS, PUSH_TRIES, PUSH_BISECT = 2.0, 4, 20


def _push_to_edge(layout, vary, bounds, params, grad, v, window, rtol):
    """The search grid's window is a whole number of cells, up to one cell longer than the window
    itself, so where the best placement is where a window just fits (its speed rising until the
    GTL piece becomes too short) the search stops up to a cell short of it: 0.6 % of the speed on
    the RRR. This moves the placement along the objective's gradient (lengths in m, angles as
    arcs at the arm's reach) while DTL(v (1 + rtol)) still has a window: PUSH_CELLS cells a try,
    bisecting where a try loses it, then finds the speed there exactly.

    Returns:
        (speed [m/s], params, layout) where faster than v, else None.
    """
    reach = layout.robot.reach
    arc = layout.conveyor.path == "arc"
    scale = np.array([reach if UNITS[k] == "rad" else 1.0 for k in vary])  # metres per unit
    step = np.asarray(grad, float) / scale
    if not np.all(np.isfinite(step)) or not np.any(step != 0):
        return None
    step = step / np.linalg.norm(step) / scale  # per metre of motion, in parameter units
    cell = (2 * np.pi * params.get("radius", layout.conveyor.radius or 0.0) if arc else 2 * _tracking.search_half_width(layout.robot)) / (SEARCH_GRID - 1)
    lo = np.array([bounds[k][0] for k in vary])
    hi = np.array([bounds[k][1] for k in vary])
    theta0 = np.array([params[k] for k in vary])

    def at(t):
        theta = np.clip(theta0 + t * step, lo, hi)
        p = {k: float(x) for k, x in zip(vary, theta)}
        return p, placement_layout(layout, p)

    def holds(t):
        return _has_window(at(t)[1], window, v * (1 + rtol))

    T = PUSH_CELLS * cell
    t_ok, t_bad = 0.0, None
    for _ in range(PUSH_TRIES):
        if not holds(t_ok + T):
            t_bad = t_ok + T
            break
        t_ok += T
    if t_bad is not None:
        for _ in range(PUSH_BISECT):
            mid = 0.5 * (t_ok + t_bad)
            t_ok, t_bad = (mid, t_bad) if holds(mid) else (t_ok, mid)
    if t_ok == 0:
        return None
    p, lay = at(t_ok)
    found = _window_speed(lay, window, rtol, 0.0, v)
    return (found, p, lay) if found > v else None


def _window_speed(layout, window, rtol, v_grid, floor):
    """The highest speed [m/s] (to rtol) at which the layout's DTL has an interval >= window,
    by doubling and bisection from the grid estimate v_grid; 0 where it is not above floor
    (then one query) or no GTL interval is that long."""

    has_window = functools.partial(_has_window, layout, window)
    if floor > 0:
        lo = floor * (1 + rtol)
        if not has_window(lo):
            return 0.0
    elif not any(b - a >= window for a, b in _tracking.geometric_tracking_line(layout)):
        return 0.0
    else:
        lo = v_grid if v_grid > 0 and has_window(v_grid) else 0.0
    hi = max(2 * lo, 1e-3)
    while has_window(hi):
        lo, hi = hi, 2 * hi
        if hi > 1e9:
            raise _tracking.AnalysisError("max_line_speed: a window is feasible at any speed (no limit binds)")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (mid > 0 and has_window(mid)) else (lo, mid)
    return lo
