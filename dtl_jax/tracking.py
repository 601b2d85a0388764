"""Geometric and dynamic tracking lines: the lam intervals of Definitions 1 and 3.

Both are sets {lam : P(lam)} for a predicate evaluated with the IK map: P = "in the GTL" (reached,
within the joint ranges, not singular: eq. (34)) or P = "in the GTL and v_min <= v <= vbar" (eq. (35),
with the exact gravity band). The predicate is evaluated on a grid along the line (IK by
continuation); every change of P between neighbours is refined by bisection to ``ROOT_TOL``. Where P
changes because eps crosses 1/v this is the root of eps(lam) = 1/v of problem (36); where it
changes at a joint-range end or the workspace edge it is that end. A singular point inside the line
(a wrist singularity, say) is found even between two grid points, by the sign change of det J
along the branch: it splits the GTL there, and every DTL with it. So is one that det J only
touches (an arc tangent to the reach sphere: the arm straightens and bends back on its branch),
by a golden-section search of rcond about its dips on the grid. Pieces of the GTL past a gap
come from further walks (``ik.walk_pieces``); two that touch but are not one branch are split where
they meet. So are intervals where a joint reaches a range end that every point's own (modulo 2 pi)
check passes (``ik.range_stops``: a hinge's range of a turn or more). Other intervals narrower
than the grid spacing can be missed (``grid`` sets the spacing).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import cache as _cache
from dtl_jax import ik as _ik
from dtl_jax import speed as _speed
from dtl_jax.cache import Program
from dtl_jax.layout import Layout
from dtl_jax.robot import Robot

__all__ = ["CoarseGridWarning", "arc_window", "geometric_tracking_line", "dynamic_tracking_line", "search_range", "tracking_lines"]

#: Bisection steps: the grid spacing is halved this often (1e-3 m spacing -> 1e-18 m, i.e. to
#: float64 resolution, well under the 1e-9 m asked for).
BISECT_STEPS = 52
#: Default number of grid points along the search range.
GRID = 2048
#: Most intervals returned per line (a predicate changing more often is reported as an error).
MAX_INTERVALS = 32
#: A grid point in P whose task-Jacobian rcond is a local minimum below this may sit next to a
#: singular point that det J only touches (no sign change: an arc tangent to the reach sphere,
#: where q bends back on the same branch): a golden-section search between its neighbours looks
#: for it. At such a point rcond falls linearly to 0 (seen: 2.7e-4 at the grid point nearest it,
#: 0.77 mm away on a 1.5 mm grid); a dip that is no singular point costs the search only.
DIP_RCOND = 1e-2
#: Grid dips searched per line, and golden-section steps (0.618^48 of two grid cells: ~1e-12 m).
DIP_SLOTS = 4
GOLDEN_STEPS = 48
#: Newton iterations per golden-section point: next to a singular point Newton converges only
#: linearly (the error halves per step at a fold), so the walk's 8 stop at rcond ~1e-5 there.
DIP_NEWTON = 40


class AnalysisError(RuntimeError):
    """The analysis has no answer it can report for this input (the message says why): the
    command line reports it as bad input, not as a crash."""


class Intervals(NamedTuple):
    """Fixed-size interval arrays (a pytree; vmappable over lines)."""

    start: jax.Array  # (MAX_INTERVALS,) [m]; padding is nan-free: 0
    end: jax.Array  # (MAX_INTERVALS,) [m]
    count: jax.Array  # int, number of real intervals
    overflow: jax.Array  # bool, more than MAX_INTERVALS changes on the grid
    # bool: on a closed path, the stretches ending at the grid's last point and starting at its
    # first may be joined across the seam (no joint's range end between them: ``ik.range_stops``)
    seam: jax.Array = True

    def length(self) -> jax.Array:
        """Total length [m] of the real intervals."""
        k = jnp.arange(self.start.shape[0])
        return jnp.sum(jnp.where(k < self.count, self.end - self.start, 0.0))

    def as_list(self) -> list[tuple[float, float]]:
        c = int(self.count)
        if bool(self.overflow):
            raise AnalysisError(f"more than {MAX_INTERVALS} intervals on one line (tracking.MAX_INTERVALS): its feasibility changes too often to report")
        return [(float(a), float(b)) for a, b in zip(np.asarray(self.start)[:c], np.asarray(self.end)[:c])]


def search_range(layout: Layout) -> tuple[float, float]:
    """The lam range [m] that holds every reachable point of the path.

    The workspace lies in the ball of radius ``robot.reach`` about the first joint's anchor, so a
    line can only meet it within that distance of the anchor's projection on the line. An arc
    meets the ball in one stretch of its circle (:func:`arc_window`): its range is that stretch,
    [-pi r, pi r] where the ball holds the whole circle, and it may run past pi r (lam and
    lam - 2 pi r are the same point).
    """
    rob = layout.robot
    c = layout.conveyor
    if c.path == "arc":
        lo, hi = arc_windows(layout)
        return float(lo), float(hi)
    center = float(np.dot(rob.base - c.foot, c.direction))
    r = search_half_width(rob)
    return center - r, center + r


def arc_window(centre, axis, start, radius, anchor, reach) -> tuple[np.ndarray, np.ndarray]:
    """The lam range (lo, hi) [m] of the arc(s) of ``radius`` that holds the arc's every point
    within ``reach`` of ``anchor``: the whole circle, [-pi r, pi r], where the ball holds it all,
    else a stretch of at least +-min(reach, pi r) about the point nearest the anchor, shorter
    than a turn. Its points within reach lie in [-pi r, pi r] or run across lam = pi r (then
    past it: lam and lam - 2 pi r are one point); the padding about them may run past +-pi r.

    Gridding only this stretch keeps a query's spacing at the arm's scale on a circle of any size
    (the whole circle of a 1 km arc on 2048 points was 3.07 m apart: a 3 m GTL read []).

    Args:
        centre, axis, start: (3,) the arc's centre [m], unit axis and unit start direction.
        radius: (...) radii [m] (> 0).
        anchor: (3,) the first joint's anchor [m]; reach: the ball's radius [m] (may be inf).
    """
    r = np.asarray(radius, float)
    axis, start = np.asarray(axis, float), np.asarray(start, float)
    v = np.asarray(anchor, float) - np.asarray(centre, float)
    h = float(v @ axis)
    w = v - h * axis
    rho = float(np.linalg.norm(w))
    phi = float(np.arctan2(w @ np.cross(axis, start), w @ start)) if rho > 0 else 0.0
    # The points at angle t from the anchor's direction are within reach where
    # 1 - cos t <= s = (reach^2 - h^2 - (rho - r)^2) / (2 rho r): written so (not with r^2 + rho^2
    # - 2 rho r cos t) that a circle 1e4 times the reach keeps its digits.
    with np.errstate(divide="ignore", invalid="ignore"):
        room = reach**2 - h**2 - (rho - r) ** 2 if np.isfinite(reach) else np.inf + 0 * r
        s = np.where(rho * r > 0, room / (2 * rho * r), np.where(room >= 0, np.inf, -np.inf))
        t = np.where(s >= 2, np.pi, 2 * np.arcsin(np.sqrt(np.clip(s, 0, 2) / 2)))
    half = np.maximum(r * t, np.minimum(reach, np.pi * r))  # (an unreachable circle: any stretch)
    whole = half >= np.pi * r
    # Where the stretch within reach runs across -pi r, it is moved a turn up to run across pi r
    # (the side past which intervals are reported); the padding alone moves nothing.
    shift = np.where(~whole & (r * (phi - t) < -np.pi * r), 2 * np.pi * r, 0.0)
    lo = np.where(whole, -np.pi * r, r * phi - half + shift)
    return lo, np.where(whole, np.pi * r, r * phi + half + shift)


def arc_windows(layout: Layout, radii=None, centre=None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`arc_window` of the layout's arc (its axis and start, the arm's reach with
    :func:`search_half_width`'s margin) for ``radii`` [m] (default its radius) about ``centre``
    ((3,) [m], default its centre): each circle's search range (lo, hi) [m]."""
    c, rob = layout.conveyor, layout.robot
    r = np.asarray(c.radius if radii is None else radii, float)
    return arc_window(c.centre if centre is None else centre, c.axis, c.start, r, rob.base, search_half_width(rob))


def search_half_width(robot: Robot) -> float:
    """Half-width [m] of every line's search range: the reach, with a hair of margin."""
    return robot.reach * 1.0001 + 1e-6


def _predicate(state: _ik.PointState, sp: _speed.PointSpeed, speed: jax.Array) -> jax.Array:
    """In the GTL, and for speed > 0 also v_min <= speed <= vbar (speed <= 0 selects the GTL)."""
    return state.valid & ((speed <= 0) | ((sp.vbar >= speed) & (sp.vmin <= speed)))


def refine_intervals(robot: Robot, limits: _speed.Limits, line: _ik.Line, lam: jax.Array, seed: jax.Array, states: _ik.PointState, speeds: _speed.PointSpeed, speed: jax.Array, max_intervals: int = MAX_INTERVALS, bisect_steps: int = BISECT_STEPS, stops: _ik.RangeStops | None = None) -> Intervals:
    """Intervals of P on one line (see module docstring) from its grid evaluation.

    Args:
        robot: the arm (static).
        limits: joint limits.
        line: the line.
        lam: (N,) ascending grid [m] covering the search range.
        seed: (n,) IK seed.
        states, speeds: ``speed.evaluate_line`` on that grid.
        speed: line speed v [m/s] for the DTL; 0 for the GTL.
        max_intervals: root slots / 2 (static): every slot is bisected, so fewer is cheaper.
        bisect_steps: bisection steps per root (static).
        stops: ``ik.line_stops`` of these states on this grid for P, where the caller has them.
    """
    p = _predicate(states, speeds, speed)
    N = lam.shape[0]
    pe = jnp.concatenate([jnp.array([False]), p, jnp.array([False])])
    change = pe[1:] != pe[:-1]  # (N+1,): change between grid points k-1 and k (padded ends)
    # A singular point between two neighbours in P: det J changes sign along the branch. It ends
    # one interval and starts the next (two roots in the same gap), even where the rcond dip is
    # far narrower than the grid spacing.
    flip = p[:-1] & p[1:] & (states.sign[:-1] * states.sign[1:] < 0)
    # Neighbours in P reached by different walks (``ik.walk_pieces``): on one branch when Newton
    # from the left one's q lands on the right one's; else a change of branch, which the robot
    # cannot track through: the left branch's stretch ends and the right one's starts there.
    # (``ik.walk_junctions``, from the GTL's states: the joint stops run on through one.)
    if stops is None:
        stops = _ik.line_stops(robot, line, lam, states, max_intervals, p)
    touch = p[:-1] & p[1:] & (states.piece[:-1] != states.piece[1:]) & ~flip
    junction = touch & ~stops.joined
    flip_e = jnp.concatenate([jnp.array([False]), flip, jnp.array([False])])  # (N+1,)
    dip_e, lam_dip = _touching_singular_points(robot, line, lam, states, p)
    # A joint's range end that each point's own check passes (a hinge's range of a turn, or one
    # whose gap between its ends the grid stepped over): the robot cannot track through it.
    # From the states and P (``ik.range_stops``' hold): each of P's pieces is split by itself,
    # only where no one shift holds it (never beside a point out of P: an interval's end there).
    stop_e = jnp.concatenate([jnp.array([False]), stops.stop & p[:-1] & p[1:], jnp.array([False])])  # (N+1,)
    split = flip_e | dip_e | stop_e | jnp.concatenate([jnp.array([False]), junction, jnp.array([False])])  # (N+1,)
    # Two root slots per gap, in lam order: slot 0 for a change or a split's end, slot 1 for a
    # split's start. Starts and ends still alternate.
    slots = jnp.stack([change | split, split], axis=1).reshape(-1)
    n_change = jnp.sum(slots)
    (flat,) = jnp.nonzero(slots, size=2 * max_intervals, fill_value=0)
    idx = flat // 2
    is_split = split[idx]
    rising = jnp.arange(2 * max_intervals) % 2 == 0  # changes alternate: start, end, start, ...
    lo_i = jnp.clip(idx - 1, 0, N - 1)
    hi_i = jnp.clip(idx, 0, N - 1)
    true_i = jnp.where(rising, hi_i, lo_i)  # the grid point where P holds
    at_edge = ((idx == 0) | (idx == N)) & ~is_split  # P holds at the grid's end: the interval ends there

    def bisect(a_true, b_false, q_true, t_true, k_lo, k_hi, held):
        s_true = _ik.point_state(robot, line, a_true, q_true).sign

        def step(_, c):
            a, b, q, t = c
            mid = 0.5 * (a + b)
            st = _ik.solve_point(robot, line, mid, q)
            sp = _speed.point_speed(robot, limits, line, mid, st, seed)
            # On the true end's branch: det J's sign changed means a singular point crossed
            # (at a change of branch the other side's branch may go on past it, regular). Where
            # ``held``, also within the interval's shifts: a joint's range end before P's end.
            fits, t_mid = _ik.within_shifts(robot, q, t, k_lo, k_hi, st.q)
            ok = _predicate(st, sp, speed) & (st.sign == s_true) & (fits | ~held)
            return jnp.where(ok, mid, a), jnp.where(ok, b, mid), jnp.where(ok & st.converged, st.q, q), jnp.where(ok & st.converged, t_mid, t)

        a, b, _, _ = jax.lax.fori_loop(0, bisect_steps, step, (a_true, b_false, q_true, t_true))
        return 0.5 * (a + b)

    def singular_point(a, b, q, s, t, k_lo, k_hi):
        """The det J = 0 crossing or the range end (``ik.range_stops``) in [a, b] (either order),
        whichever comes first walking from a with q (its turns t, shifts [k_lo, k_hi]) and sign s."""

        def step(_, c):
            a, b, q, t = c
            mid = 0.5 * (a + b)
            st = _ik.solve_point(robot, line, mid, q)
            fits, t_mid = _ik.within_shifts(robot, q, t, k_lo, k_hi, st.q)
            same = st.converged & (st.sign == s) & fits
            return jnp.where(same, mid, a), jnp.where(same, b, mid), jnp.where(same, st.q, q), jnp.where(same, t_mid, t)

        a, b, _, _ = jax.lax.fori_loop(0, bisect_steps, step, (a, b, q, t))
        return 0.5 * (a + b)

    a = lam[true_i]
    b = jnp.where(rising, lam[lo_i], lam[hi_i])
    # For a singular split, the false end is the singular point itself, found from the split's
    # left side; at a change of branch each side's stretch is bisected towards the other.
    # (A joint's stop kept whole on its right, ``ik.range_stops``, is walked from there.)
    cell = jnp.clip(idx - 1, 0, N - 2)
    right = stop_e[idx] & ~flip_e[idx] & stops.from_right[cell]
    w0, w1 = jnp.where(right, hi_i, lo_i), jnp.where(right, lo_i, hi_i)
    lam_sing = jax.vmap(singular_point)(lam[w0], lam[w1], states.q[w0], states.sign[w0], stops.turns[w0], stops.walk_lo[cell], stops.walk_hi[cell])
    b = jnp.where(flip_e[idx] | stop_e[idx], lam_sing, jnp.where(dip_e[idx], lam_dip[idx], b))
    # Where P changes in a cell (no split), its interval's shifts hold up to the end too: a joint
    # reaching its range end between the last point in P and P's end ends it there (the sliver
    # past it, another shift's, narrower than the cell, is left out).
    held = ~is_split & ~at_edge
    k_lo = jnp.where(rising[:, None], stops.rise_lo[cell], stops.walk_lo[cell])
    k_hi = jnp.where(rising[:, None], stops.rise_hi[cell], stops.walk_hi[cell])
    root = jax.vmap(bisect)(a, b, states.q[true_i], stops.turns[true_i], k_lo, k_hi, held)
    root = jnp.where(at_edge, lam[true_i], root)
    start = root[0::2]
    end = root[1::2]
    # Disjoint where two branches' stretches overlap about a change of branch: the next starts
    # where the last ended.
    start = start.at[1:].set(jnp.maximum(start[1:], end[:-1]))
    count = n_change // 2
    k = jnp.arange(max_intervals)
    return Intervals(
        start=jnp.where(k < count, start, 0.0),
        end=jnp.where(k < count, end, 0.0),
        count=count,
        overflow=n_change > 2 * max_intervals,
        seam=stops.seam,
    )


def _touching_singular_points(robot: Robot, line: _ik.Line, lam: jax.Array, states: _ik.PointState, p: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Singular points that det J touches without changing sign, between grid points in P.

    At each of the first ``DIP_SLOTS`` grid points i in P whose neighbours are in P with the same
    det J sign (from any walk: the walks' pieces may meet there) and whose rcond is a local
    minimum below ``DIP_RCOND``, a golden-section search over [lam[i-1], lam[i+1]] (Newton
    carried from the best point so far) minimises rcond; a minimum below ``ik.singular_rcond``
    is a singular point (or a sub-grid gap of the workspace, where Newton's iterate nears its
    edge: a split either way).

    Returns:
        (N+1,) bool: the gaps (between grid points k-1 and k) that hold one; (N+1,) its lam [m].
    """
    N = lam.shape[0]
    rc = states.rcond
    sg = states.sign
    dip = p[:-2] & p[1:-1] & p[2:] & (sg[:-2] == sg[1:-1]) & (sg[2:] == sg[1:-1]) & (rc[1:-1] < rc[:-2]) & (rc[1:-1] <= rc[2:]) & (rc[1:-1] < DIP_RCOND)
    (di,) = jnp.nonzero(dip, size=DIP_SLOTS, fill_value=0)
    i = di + 1
    real = jnp.arange(DIP_SLOTS) < jnp.sum(dip)
    g = (3 - 5**0.5) / 2

    def search(i):
        # Golden-section steps from the bracket (lam[i-1], lam[i], lam[i+1]) the dip gives
        # (rcond at lam[i] below both ends'): each probes the larger side once, so one Newton
        # (one copy of the kinematics in the program) per step.
        def step(_, c):
            a, b, x, f, q = c
            right = b - x > x - a
            u = jnp.where(right, x + g * (b - x), x - g * (x - a))
            st = _ik.solve_point(robot, line, u, q, DIP_NEWTON)
            better = st.rcond < f
            a = jnp.where(better, jnp.where(right, x, a), jnp.where(right, a, u))
            b = jnp.where(better, jnp.where(right, b, x), jnp.where(right, u, b))
            return a, b, jnp.where(better, u, x), jnp.where(better, st.rcond, f), jnp.where(better, st.q, q)

        _, _, x, f, _ = jax.lax.fori_loop(0, GOLDEN_STEPS, step, (lam[i - 1], lam[i + 1], lam[i], rc[i], states.q[i]))
        return x, f

    # Skipped where the grid has no dip (one condition per line: under a sweep's vmap both run).
    x, f = jax.lax.cond(jnp.any(dip), lambda: jax.vmap(search)(i), lambda: (lam[i], jnp.ones(DIP_SLOTS, lam.dtype)))
    hit = real & (f < _ik.singular_rcond(robot))
    gap = jnp.where(hit, jnp.where(x < lam[i], i, i + 1), N + 1)  # index N + 1: dropped
    return jnp.zeros(N + 1, bool).at[gap].set(True, mode="drop"), jnp.zeros(N + 1, lam.dtype).at[gap].set(x, mode="drop")


_refine_jit = Program(refine_intervals, static_argnums=(0,), cpu_options=_speed.QUERY_CPU_OPTIONS)


def check_grid(grid) -> int:
    """``grid`` as an int of at least 2 points (a bracketing grid needs two ends), else a
    ValueError saying so (not JAX's or numpy's error from deep inside)."""
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 2:
        raise ValueError(f"grid must be an integer number of points >= 2, got {grid!r}")
    return int(grid)


def _query_args(layout: Layout, grid: int):
    """The dtype, the query programs' arguments (limits, line, lam grid, seed) and the search
    range (lo, hi) [m] the grid spans."""
    grid = check_grid(grid)
    dtype = jnp.result_type(float)
    rob = layout.robot
    lo, hi = search_range(layout)
    return dtype, (_speed.limits_of(layout, dtype), _speed.line_of(layout, dtype), jnp.linspace(lo, hi, grid, dtype=dtype), jnp.asarray(_speed.seed_of(layout, rob), dtype)), (lo, hi)


def _prepare_refine(rob: Robot, args, dtype, shapes) -> None:
    # The refinement's arguments' shapes are the evaluation's outputs (``shapes``), known before
    # it runs (none of them weakly typed, so the stand-ins' signature is the call's:
    # tests/test_tracking.py).
    like = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)
    _refine_jit.prepare(rob, *args, *like, jnp.asarray(0.0, dtype))


def prepare_queries(layout: Layout, *, grid: int = GRID) -> None:
    """Compile (or load) the programs of the layout's GTL/DTL queries without running them:
    for a caller with other work meanwhile (``cache.in_background``; the placement search does
    so while its own program compiles). Any conveyor of the same robot and path kind uses them."""
    dtype, args, _ = _query_args(layout, grid)
    _prepare_refine(layout.robot, args, dtype, _speed.evaluate_line_jit.out_shapes(layout.robot, *args))
    _speed.evaluate_line_jit.prepare(layout.robot, *args)  # from out_shapes' trace, if it made one


#: Fewest grid points an arc's query grid should put across the reach's diameter: fewer, and a
#: GTL piece between two of them is missed (a review found GTL = [] where the whole circle of a
#: 1e4 m arc was gridded, 30.7 m apart; the stretch within reach, ``arc_window``, is gridded now),
#: or one is split where the walk cannot join two neighbours (a SCARA turntable, the tool turning,
#: at 24 points: right at 33) or merged across a gap (2 points on a turntable: its whole circle).
ARC_POINTS_IN_REACH = 64


class CoarseGridWarning(UserWarning):
    """An arc's query grid is too coarse for the arm's reach: GTL/DTL pieces can be missed."""


def warn_if_coarse_arc(layout: Layout, grid: int, radius=None) -> None:
    """Warn (:class:`CoarseGridWarning`) where the query grid of ``grid`` points over the arc's
    search range (:func:`arc_window`; of each of ``radius``, default the layout's) puts fewer than
    ``ARC_POINTS_IN_REACH`` of them across the reach's diameter (a grid of fewer than about 50
    points on an arc the arm's size, which is gridded over its whole circle)."""
    c, rob = layout.conveyor, layout.robot
    if c.path != "arc" or not np.isfinite(rob.reach):
        return
    radii = np.atleast_1d(np.asarray(c.radius if radius is None else radius, float))
    lo, hi = arc_windows(layout, radii)
    k = int(np.argmax(hi - lo))
    width, reach = float(hi[k] - lo[k]), rob.reach
    spacing = width / (grid - 1)
    if 2 * reach < ARC_POINTS_IN_REACH * spacing:
        need = int(np.ceil(ARC_POINTS_IN_REACH * width / (2 * reach))) + 1
        warnings.warn(f"the arc of radius {radii[k]:g} m is gridded over {width:.3g} m, {spacing:.3g} m apart, against the arm's reach bound of {reach:.3g} m: "
                      f"GTL/DTL pieces between grid points can be missed, split or merged; pass grid >= {need} to the query (CLI: --grid {need})",
                      CoarseGridWarning, stacklevel=3)


def _line_intervals(layout: Layout, speeds: tuple[float, ...], grid: int) -> list[list[tuple[float, float]]]:
    """The intervals for each of ``speeds`` (0: the GTL) from one evaluation of the line."""
    rob = layout.robot
    warn_if_coarse_arc(layout, check_grid(grid))
    dtype, args, (lo, hi) = _query_args(layout, grid)
    # The refinement's program compiles (or loads) in a second thread while the evaluation's
    # does (out_shapes here, first: its trace, if it makes one, is the evaluation's).
    shapes = _speed.evaluate_line_jit.out_shapes(rob, *args)
    with _cache.in_background(_prepare_refine, rob, args, dtype, shapes):
        states, sp = _speed.evaluate_line_jit(rob, *args)
    refine = lambda v: _refine_jit(rob, *args, states, sp, jnp.asarray(v, dtype))  # noqa: E731
    refined = [refine(v) for v in speeds]
    out = [iv.as_list() for iv in refined]
    r = layout.conveyor.radius
    if layout.conveyor.path == "arc":
        # The GTL is needed (refined, if not asked for) only where it can run across the seam:
        # on a whole circle where both ends of the grid are in it, else where a piece is past pi r.
        if whole_circle(lo, hi, r):
            needed = bool(states.valid[0]) and bool(states.valid[-1])
        else:
            needed = any(a >= np.pi * r for ivs in out for a, _ in ivs)
        g = refined[speeds.index(0.0)] if 0.0 in speeds else refine(0.0) if needed else None
        gtl, gtl_seam = (g.as_list(), bool(g.seam)) if g is not None else ([], False)
        out = [arc_numbers(ivs, lo, hi, r, gtl, bool(iv.seam), gtl_seam) for ivs, iv in zip(out, refined)]
    return out


def whole_circle(lo, hi, radius) -> bool:
    """Whether an arc's search range (lo, hi) [m] from :func:`arc_window` is its whole circle of
    ``radius`` [m] (its ends are then one point, the seam, which ``_wrap`` joins across)."""
    return bool(hi - lo >= 2 * np.pi * radius * (1 - 1e-12))


def arc_numbers(ivs: list[tuple[float, float]], lo: float, hi: float, radius: float, gtl: list[tuple[float, float]], seam: bool, gtl_seam: bool) -> list[tuple[float, float]]:
    """An arc's intervals found on its search range (lo, hi) [m] in the numbers they are
    reported in (``gtl``: the GTL on the same grid; ``seam`` and ``gtl_seam``: the
    ``Intervals.seam`` of ``ivs`` and of the GTL, each its own): :func:`_wrap` on a whole circle,
    else :func:`_fold`."""
    return _wrap(ivs, lo, hi, gtl, seam, gtl_seam) if whole_circle(lo, hi, radius) else _fold(ivs, radius, gtl)


def _fold(ivs: list[tuple[float, float]], radius: float, gtl: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """On an arc's partial search range (not its whole circle): the intervals past lam = pi r
    (the range's padding, or its stretch within reach run across the seam) a turn back, into
    [-pi r, pi r], but for those within the GTL interval through pi r (``gtl``: the GTL on the
    same grid), which stay in its numbers."""
    top = np.pi * radius
    through = max((b for a, b in gtl if a < top < b), default=-np.inf)  # that interval's end
    return sorted((a - 2 * top, b - 2 * top) if a >= top and not a < through else (a, b) for a, b in ivs)


def _wrap(ivs: list[tuple[float, float]], lo: float, hi: float, gtl: list[tuple[float, float]], seam: bool, gtl_seam: bool) -> list[tuple[float, float]]:
    """On a closed path (an arc's full circle, lam in [lo, hi] = [-pi r, pi r]): a stretch that
    ends at hi and one that starts at lo are one stretch across lam = pi r, reported as
    (its start, the other's end + 2 pi r), last, unless ``seam`` is False (a joint reaches its
    range end there: ``ik.range_stops``): then they stay two. The whole circle stays (lo, hi).

    ``gtl`` is the GTL on [lo, hi] (as ``ivs`` are, before this): where it runs across the seam
    (``gtl_seam``, its own flag: a DTL that misses the seam has its seam cut, ``ik.range_stops``'
    hold, where the GTL's may be joined), an interval of ``ivs`` in its piece from lo is reported
    past pi r (+ 2 pi r) as that stretch is, so that a DTL interval within a GTL interval lies
    within it in its numbers (a profile or figure over that stretch shows it where it is; one
    that one shift holds through the GTL's cut lies in no one GTL interval)."""
    tol = 1e-12 * (hi - lo)
    crosses = lambda x, joined: joined and len(x) >= 2 and x[0][0] <= lo + tol and x[-1][1] >= hi - tol  # noqa: E731
    if crosses(ivs, seam):
        ivs = ivs[1:-1] + [(ivs[-1][0], ivs[0][1] + (hi - lo))]
    if crosses(gtl, gtl_seam):
        end = gtl[0][1] + tol  # the GTL's piece from lo: [lo, end]
        ivs = sorted((a + (hi - lo), b + (hi - lo)) if b <= end else (a, b) for a, b in ivs)
    return [(float(a), float(b)) for a, b in ivs]


def _check_speed(v, given) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not (v > 0 and np.isfinite(v)):
        raise ValueError(f"speed must be a positive finite number [m/s], got {given!r}")
    return float(v)


def geometric_tracking_line(layout: Layout, *, grid: int = GRID) -> list[tuple[float, float]]:
    """The geometric tracking line (Definition 1): sorted, disjoint (lam_o, lam_f) intervals [m]
    (on an arc, in [-pi r, pi r] but that a stretch through lam = pi r is one interval ending
    past pi r).

    Points are in it when IK reaches them within the MJCF joint ranges and the task Jacobian is
    regular (reciprocal condition number above ``ik.SINGULAR_RCOND``). A singular point inside the
    line splits it into two intervals. A line that misses the workspace gives [].
    """
    return _line_intervals(layout, (0.0,), grid)[0]


def dynamic_tracking_line(layout: Layout, speed: float | None = None, *, grid: int = GRID) -> list[tuple[float, float]]:
    """The dynamic tracking line DTL(v) (Definition 3, problem (36)): sorted, disjoint intervals [m].

    Args:
        layout: the workcell.
        speed: line speed v [m/s]; default the layout's ``conveyor.speed``.
        grid: grid points along the search range used to bracket the roots.

    Returns:
        [(lam_1, lam_2), (lam_3, lam_4), ...] where v_min(lam) <= v <= vbar(lam); [] if none.
        On an arc, in [-pi r, pi r] but for those in a GTL interval through lam = pi r, which
        are in its numbers (past pi r where they are past the seam).
    """
    v = _check_speed(layout.conveyor.speed if speed is None else speed, speed)
    return _line_intervals(layout, (v,), grid)[0]


def tracking_lines(layout: Layout, speed: float | None = None, *, grid: int = GRID) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(GTL, DTL(v)): :func:`geometric_tracking_line` and :func:`dynamic_tracking_line` from one
    evaluation of the line (the same numbers as the two calls, at about half the cost)."""
    v = _check_speed(layout.conveyor.speed if speed is None else speed, speed)
    gtl, dtl = _line_intervals(layout, (0.0, v), grid)
    return gtl, dtl
