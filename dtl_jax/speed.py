"""Maximum permissible line-speed: eps(lam) and its parts (Theorems 1-2, Corollary 1), exactly with gravity.

For one point on the line, with q = f(lam), f_lam, f_lamlam from ``jax.jacfwd`` of the IK map:

- velocity:      eps_v = || V^-1 f_lam ||_inf                                   (20)
- acceleration:  eps_a = || A^-1 f_lamlam ||_inf^(1/2)                           (21)
- torque:        tau = v^2 h + g with h = M f_lamlam + f_lam^T C f_lam (15), and
                 eps_t = || T^-1 h ||_inf^(1/2) with T of Theorem 2                (25)
- eps = max(eps_v, eps_a, eps_t), vbar = 1 / eps                                 (31)-(33)

Beyond the paper, the torque bound is solved exactly for u = v^2: joint i needs
-tau_i <= u h_i + g_i <= tau_i, an interval of u. Where |g_i| <= tau_i (the paper's case) it is
[0, |tau_i -+ g_i| / |h_i|], i.e. Theorem 2. Where |g_i| > tau_i the arm cannot hold the pose at rest
and a band [v_min, vbar] can still be feasible; ``vmin`` reports it (0 in the paper's case, inf where
no speed is feasible).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import ik as _ik
from dtl_jax import robot as _robot
from dtl_jax.cache import Program
from dtl_jax.layout import Layout
from dtl_jax.robot import Robot

__all__ = ["BINDING_NAMES", "OUTSIDE_NAMES", "SpeedProfile", "speed_profile"]

#: Codes of ``SpeedProfile.binding``; -1 is outside the GTL (or no feasible speed).
BINDING_NAMES = ("velocity", "acceleration", "torque")
#: Why a point is outside the GTL (``SpeedProfile.outside``): 1 not reached (IK did not
#: converge: beyond reach, or no solution on the walk's branch there), 2 a joint out of its
#: range, 3 a singular configuration; 0 (the empty name) inside.
OUTSIDE_NAMES = ("", "not reached", "joint range", "singular")


class Limits(NamedTuple):
    """Joint limits as arrays (a pytree). Each (n,): [rad/s], [rad/s^2], [N m] (or m, N for slides)."""

    velocity: jax.Array
    acceleration: jax.Array
    torque: jax.Array


class PointSpeed(NamedTuple):
    """Speed quantities at one point (see module docstring). Scalars unless noted."""

    eps: jax.Array  # [s/m]; inf outside the GTL or where no speed is feasible
    eps_velocity: jax.Array
    eps_acceleration: jax.Array
    eps_torque: jax.Array
    vbar: jax.Array  # [m/s]; 0 outside the GTL
    vmin: jax.Array  # [m/s]; 0 in the paper's case, inf where nothing is feasible
    binding: jax.Array  # int: index into BINDING_NAMES, -1 when infeasible
    binding_joint: jax.Array  # int: joint index, -1 when infeasible
    f_lam: jax.Array  # (n,) [rad/m]
    f_lamlam: jax.Array  # (n,) [rad/m^2]
    h: jax.Array  # (n,) [N m s^2/m^2]
    g: jax.Array  # (n,) [N m]


def limits_of(layout: Layout, dtype) -> Limits:
    return Limits(*(jnp.asarray(getattr(layout, k), dtype) for k in Limits._fields))


def tool_rotation(layout: Layout) -> np.ndarray:
    """(3, 3) the fixed tool orientation (A3): ``conveyor.orientation``, else the site's at the seed."""
    import mujoco

    rob = layout.robot
    if layout.conveyor.orientation is not None:
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.asarray(layout.conveyor.orientation, float))
        return R.reshape(3, 3)
    d = mujoco.MjData(rob.mj_model)
    d.qpos[:] = seed_of(layout, rob)
    mujoco.mj_kinematics(rob.mj_model, d)
    return d.site_xmat[rob.site_id].reshape(3, 3).copy()


def line_of(layout: Layout, dtype):
    """The layout's conveyor path: an :class:`ik.Line`, or an :class:`ik.Arc`.

    Raises:
        LayoutError: ``dtype`` cannot place the path's points (or lam) to
            ``layout.MAX_POSITION_SPACING`` (float32, a conveyor far from the world's origin).
    """
    c = layout.conveyor
    _check_precision(layout, dtype)
    rot = jnp.asarray(tool_rotation(layout), dtype)
    if c.path == "arc":
        return _ik.Arc(centre=jnp.asarray(c.centre, dtype), axis=jnp.asarray(c.axis, dtype), start=jnp.asarray(c.start, dtype),
                       radius=jnp.asarray(c.radius, dtype), rot=rot, turns=jnp.asarray(1.0 if c.tool_turns else 0.0, dtype))
    return _ik.Line(foot=jnp.asarray(c.foot, dtype), direction=jnp.asarray(c.direction, dtype), rot=rot)


def _check_precision(layout: Layout, dtype) -> None:
    from dtl_jax.layout import LayoutError, precision_error

    c = layout.conveyor
    if c.path == "arc":
        from dtl_jax.tracking import search_range

        # Points up to |centre| + r from the world's origin; lam over the search range (up to
        # pi r on a whole circle, past it where the stretch within reach runs across the seam).
        key, value = "conveyor.centre", float(np.linalg.norm(c.centre)) + c.radius
        lam = max(np.pi * c.radius, *np.abs(search_range(layout)))
        if lam > value:
            key, value = "conveyor.radius", lam
    else:
        # lam about the base's projection on the line, points near it: the foot's distance bounds both.
        key, value = "conveyor.origin", float(np.linalg.norm(c.foot)) + float(np.linalg.norm(layout.robot.base)) + layout.robot.reach
    msg = precision_error(dtype, "the largest position on this conveyor (from the world's origin, or along it)", value)
    if msg is not None:
        raise LayoutError(layout.source, key, msg)


def seed_of(layout: Layout, robot: Robot) -> np.ndarray:
    """The layout's IK seed, or ``robot.default_seed`` (the middle of the joint ranges where
    the arm is not singular there)."""
    if layout.seed is not None:
        return np.asarray(layout.seed, float)
    return robot.default_seed


def _safe_div(a, b):
    """a / b where b != 0, else +inf (a >= 0); finite gradients on both branches (double where)."""
    ok = b > 0
    return jnp.where(ok, a / jnp.where(ok, b, 1.0), jnp.inf)


def _safe_sqrt(x):
    """sqrt(x) for x >= 0 (inf at inf); a finite derivative everywhere (0 at x = 0, double where)."""
    ok = (x > 0) & jnp.isfinite(x)
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), jnp.where(x > 0, jnp.inf, 0.0))


def derivatives(robot: Robot, line: _ik.Line, lam: jax.Array, q: jax.Array):
    """f, f_lam, f_lamlam at a converged q of p(lam), by ``jax.jacfwd`` of the IK map.

    The IK map is ``solve_ik`` with zero iterations started at q: its value is q and its
    derivatives come from the implicit function theorem (eq. (12)). ``point_speed`` gets the same
    numbers from ``robot.path_terms`` (MJX's Jacobian derivative, no autodiff through the
    kinematics: a third of the program); the tests hold the two equal.
    """
    q = jax.lax.stop_gradient(q)  # the continuation has no derivative; the IFT rule supplies it

    def f(l):
        qq = _ik.solve_ik(robot, line.point(l), line.rotation(l), q, 0)
        return qq, qq

    def f_lam(l):
        fl, qq = jax.jacfwd(f, has_aux=True)(l)
        return fl, (qq, fl)

    fll, (qq, fl) = jax.jacfwd(f_lam, has_aux=True)(lam)
    return qq, fl, fll


def point_speed(robot: Robot, limits: Limits, line: _ik.Line, lam: jax.Array, state: _ik.PointState, q_safe: jax.Array) -> PointSpeed:
    """eps, vbar, vmin and their parts at one point.

    Args:
        robot: the arm (static).
        limits: joint limits.
        line: the conveyor line.
        lam: scalar position on the line [m].
        state: the IK result at lam.
        q_safe: (n,) a regular configuration used in place of q outside the GTL (double-where: the
            results there are masked, and their gradients stay finite).
    """
    return point_speed_and_pose(robot, limits, line, lam, state, q_safe)[0]


def point_speed_and_pose(robot: Robot, limits: Limits, line: _ik.Line, lam: jax.Array, state: _ik.PointState, q_safe: jax.Array):
    """:func:`point_speed`, with the configuration it was evaluated at ((n,), carrying the IK
    map's derivatives) and the site Jacobian there ((6, n)), from the same kinematics pass."""
    valid = state.valid
    q_eval = jax.lax.stop_gradient(jnp.where(valid, state.q, q_safe))
    # q = f(lam) carries the IK map's implicit-function derivatives in (lam, line) for callers
    # that differentiate (the placement search); f_lam, f_lamlam follow from eq. (12) exactly.
    q = _ik.solve_ik(robot, line.point(lam), line.rotation(lam), q_eval, 0)
    jac6, fl, fll, h, g = _robot.path_terms(robot, q, _ik.line_rhs(robot, line, lam), _ik.line_rhs_lam(robot, line, lam))
    V, A, tau = limits
    e_v = jnp.abs(fl) / V
    e_a = _safe_sqrt(jnp.abs(fll) / A)  # a joint with f_lamlam = 0 (a SCARA's slide): sqrt's derivative is inf there
    # Torque, exactly: u = v^2 must satisfy -tau <= u h + g <= tau for each joint.
    abs_h = jnp.abs(h)
    nonzero = abs_h > 0
    hold = jnp.abs(g) <= tau  # the pose can be held at rest: the paper's case
    room = jnp.where(h >= 0, tau - g, tau + g)  # Theorem 2's |tau_i,max -+ g_i|, on the side h pushes to
    e_t = jnp.where(room > 0, _safe_sqrt(_safe_div(abs_h, room)), jnp.where(nonzero | ~hold, jnp.inf, 0.0))
    u_lo = jnp.where(nonzero, jnp.maximum(jnp.abs(g) - tau, 0.0) / jnp.where(nonzero, abs_h, 1.0), jnp.where(hold, 0.0, jnp.inf))
    e = jnp.concatenate([e_v, e_a, e_t])
    eps_raw = jnp.max(e)
    u_min = jnp.max(u_lo)
    # u_min eps^2 <= 1 as sqrt(u_min) eps <= 1: eps^2 overflows past 1.3e154 (float64; 1.8e19 in
    # float32), where 0 * inf was NaN and a feasible point infeasible.
    feasible = valid & jnp.isfinite(u_min) & jnp.isfinite(eps_raw) & ((u_min <= 0) | (_safe_sqrt(u_min) * eps_raw <= 1.0))
    k = jnp.argmax(e)
    n = robot.n
    inf = jnp.asarray(jnp.inf, eps_raw.dtype)
    eps = jnp.where(feasible, eps_raw, inf)
    vbar = jnp.where(feasible, _safe_div(jnp.ones_like(eps_raw), eps_raw), 0.0)
    vbar = jnp.where(feasible & (eps_raw == 0), inf, vbar)
    sp = PointSpeed(
        eps=eps,
        eps_velocity=jnp.where(valid, jnp.max(e_v), inf),
        eps_acceleration=jnp.where(valid, jnp.max(e_a), inf),
        eps_torque=jnp.where(valid, jnp.max(e_t), inf),
        vbar=vbar,
        vmin=jnp.where(feasible, _safe_sqrt(u_min), inf),
        binding=jnp.where(feasible, k // n, -1),
        binding_joint=jnp.where(feasible, k % n, -1),
        # 0 outside the GTL: there they were q_safe's (the seed's, or inf/NaN where it is singular).
        f_lam=jnp.where(valid, fl, 0.0),
        f_lamlam=jnp.where(valid, fll, 0.0),
        h=jnp.where(valid, h, 0.0),
        g=jnp.where(valid, g, 0.0),
    )
    return sp, q, jac6


def evaluate_line(robot: Robot, limits: Limits, line: _ik.Line, lam: jax.Array, seed: jax.Array, stride: int | None = None, start=None, newton: str | None = None,
                  entries: bool = True):
    """IK by continuation and speed quantities on an ascending grid (N,). Returns (states, speeds).

    ``stride``, ``newton``, ``entries`` (static) and ``start`` are the continuation's, see
    ``ik.ik_along_line``."""
    states = _ik.ik_along_line(robot, line, lam, seed, stride, start, newton, entries)
    speeds = jax.vmap(lambda l, s: point_speed(robot, limits, line, l, s, seed))(lam, states)
    return states, speeds


#: XLA options of the query programs (profiles, GTL/DTL) on CPU. LLVM's -O0
#: (``{"xla_backend_optimization_level": 0}``) compiles them a quarter faster (evaluate_line +
#: refine 7.6 s -> 5.8 s) for a run a third slower, but the executables load no faster from the
#: program cache: measured as new processes (BENCHMARKS.md), the UR5e profile's first run took
#: 19.4 s at -O0 against 21.6 s, its warm run 5.68 s against 4.85 s. Warm runs are the common
#: case, so the queries keep the default, like sweeps and searches.
QUERY_CPU_OPTIONS: dict = {}

evaluate_line_jit = Program(evaluate_line, static_argnums=(0, 5, 7), cpu_options=QUERY_CPU_OPTIONS)


@dataclasses.dataclass(frozen=True)
class SpeedProfile:
    """Speed along a conveyor line; every array has a leading axis (N,) matching ``lam``.

    Attributes:
        lam: (N,) positions along the line [m].
        q: (N, n) joint configurations [rad or m].
        in_gtl: (N,) True inside the geometric tracking line.
        vbar: (N,) maximum permissible line-speed [m/s]; 0 outside the GTL.
        vmin: (N,) minimum feasible line-speed [m/s]; 0 where the arm can hold the pose at rest,
            inf where no speed is feasible (and outside the GTL).
        eps: (N,) eps = 1 / vbar [s/m]; inf outside the GTL.
        eps_velocity, eps_acceleration, eps_torque: (N,) the three parts [s/m]; inf outside the GTL.
        binding: (N,) int, the constraint that sets vbar: index into ``BINDING_NAMES``; -1 outside.
        binding_joint: (N,) int, the joint that sets vbar; -1 outside.
        f_lam, f_lamlam: (N, n) dq/dlam [rad/m] and d2q/dlam2 [rad/m^2]; 0 outside the GTL.
        h, g: (N, n) the parametric dynamics of eq. (15): tau = v^2 h + g [N m]; 0 outside the GTL.
        outside: (N,) int8, why a point is outside the GTL: index into ``OUTSIDE_NAMES`` (0
            inside; else the first that holds of not converged, out of range, singular).
    """

    lam: np.ndarray
    q: np.ndarray
    in_gtl: np.ndarray
    vbar: np.ndarray
    vmin: np.ndarray
    eps: np.ndarray
    eps_velocity: np.ndarray
    eps_acceleration: np.ndarray
    eps_torque: np.ndarray
    binding: np.ndarray
    binding_joint: np.ndarray
    f_lam: np.ndarray
    f_lamlam: np.ndarray
    h: np.ndarray
    g: np.ndarray
    outside: np.ndarray

    @property
    def binding_names(self) -> list[str]:
        """Name of the binding constraint at each point ("" outside the GTL)."""
        return [BINDING_NAMES[b] if b >= 0 else "" for b in self.binding]

    @property
    def outside_names(self) -> list[str]:
        """Why each point is outside the GTL ("" inside), from ``OUTSIDE_NAMES``."""
        return [OUTSIDE_NAMES[k] for k in self.outside]


def outside_codes(converged, in_range, regular) -> jax.Array:
    """Why points are outside the GTL, from the IK states' flags (bool arrays of one shape):
    int8 indices into ``OUTSIDE_NAMES``, the first that holds of not converged, out of range,
    singular (0: in the GTL). On host or device arrays, traced or not."""
    converged, in_range, regular = (jnp.asarray(x, bool) for x in (converged, in_range, regular))
    return jnp.where(~converged, 1, jnp.where(~in_range, 2, jnp.where(~regular, 3, 0))).astype(jnp.int8)


#: Smallest grid a profile is computed on (the tracking-line grid's size, so that profiles share
#: its compiled code): a shorter lam is filled up to it (:func:`_fill_grid`).
BUCKET = 2048


def _dtype():
    return jnp.result_type(float)


def _fill_grid(lam: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``lam`` (N,) sorted and filled up to ``size`` >= N points: the extra points spread evenly
    over [min, max], so that the walk continues over a fine grid with its start and re-solve
    candidates (spread by index) on the user's stretch; repeating the last point instead put
    nearly all of them there, and a coarse grid let the walk cross a singular point onto another
    branch. Returns the grid and the index of each lam in it."""
    grid = np.concatenate([lam, np.linspace(lam.min(), lam.max(), size - lam.size)])
    # Stable: the user's points first where values tie (the same point either way).
    perm = np.argsort(grid, kind="stable")
    at = np.empty_like(perm)
    at[perm] = np.arange(perm.size)
    return grid[perm], at[: lam.size]


def speed_profile(layout: Layout, lam) -> SpeedProfile:
    """The speed profile along the layout's conveyor line.

    Args:
        layout: the workcell.
        lam: (N,) positions along the line [m], any order (IK follows one branch through them in
            ascending order, starting next to the seed).

    Returns:
        SpeedProfile in the JAX default float dtype (float64 when the caller enabled x64).
    """
    dtype = _dtype()
    robot = layout.robot
    lam = np.asarray(lam, dtype=float)
    if lam.ndim > 1:  # flattening a grid would walk its rows as one line
        raise ValueError(f"lam must be 1-D (positions along one line), got shape {lam.shape}")
    lam = lam.reshape(-1)
    if lam.size == 0:
        raise ValueError("lam is empty")
    if not np.all(np.isfinite(lam)):
        raise ValueError("lam must be finite")
    padded, at = _fill_grid(lam, max(BUCKET, 1 << int(np.ceil(np.log2(lam.size)))))
    states, speeds = evaluate_line_jit(
        robot,
        limits_of(layout, dtype),
        line_of(layout, dtype),
        jnp.asarray(padded, dtype),
        jnp.asarray(seed_of(layout, robot), dtype),
    )
    pick = lambda x: np.asarray(x)[at]  # noqa: E731
    outside = np.asarray(outside_codes(*(pick(x) for x in (states.converged, states.in_range, states.regular))))
    return SpeedProfile(
        lam=lam.astype(dtype),
        q=pick(states.q),
        in_gtl=pick(states.valid),
        outside=outside,
        **{f: pick(getattr(speeds, f)) for f in ("vbar", "vmin", "eps", "eps_velocity", "eps_acceleration", "eps_torque", "binding", "binding_joint", "f_lam", "f_lamlam", "h", "g")},
    )
