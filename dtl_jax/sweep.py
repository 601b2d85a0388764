"""Sweeps over conveyor offsets: contour maps of vbar over (offset, lam) and DTLs per offset.

Each offset is one line, solved by continuation along lam; lines are ``vmap``-ed and jitted once
per robot and grid shape.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from dtl_jax import speed as _speed
from dtl_jax import tracking as _tracking
from dtl_jax.layout import Layout

__all__ = ["ContourMap", "contour_map", "tracking_region", "TrackingRegion"]


@dataclasses.dataclass(frozen=True)
class ContourMap:
    """vbar and friends over a grid of conveyor offsets and line positions.

    Attributes:
        offsets: (D,) conveyor offsets d [m] along ``conveyor.normal``.
        lam: (N,) positions along the line [m].
        vbar: (D, N) maximum permissible line-speed [m/s]; 0 outside the GTL.
        vmin: (D, N) minimum feasible line-speed [m/s] (0 in the paper's case; inf where none).
        eps: (D, N) 1 / vbar [s/m].
        in_gtl: (D, N) bool, inside the geometric tracking line.
        binding: (D, N) int, binding constraint (index into ``BINDING_NAMES``; -1 outside).
    """

    offsets: np.ndarray
    lam: np.ndarray
    vbar: np.ndarray
    vmin: np.ndarray
    eps: np.ndarray
    in_gtl: np.ndarray
    binding: np.ndarray


def _lines(layout: Layout, offsets: np.ndarray, dtype):
    line = _speed.line_of(layout, dtype)
    c = layout.conveyor
    feet = jnp.asarray(np.asarray(c.origin)[None, :] + offsets[:, None] * np.asarray(c.normal)[None, :], dtype)
    return line, feet


def _contour(robot, limits, line, feet, lam, seed):
    def one(foot):
        states, sp = _speed.evaluate_line(robot, limits, line._replace(foot=foot), lam, seed)
        return states.valid, sp.vbar, sp.vmin, sp.eps, sp.binding

    return jax.vmap(one)(feet)


_contour_jit = jax.jit(_contour, static_argnums=0)


def _check_axis(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a non-empty array of finite numbers [m]")
    return x


def contour_map(layout: Layout, offsets, lam) -> ContourMap:
    """vbar over (offset, lam), as one jitted, vmapped computation (Fig. 4 of the paper).

    Args:
        layout: the workcell; its conveyor's offset is replaced by each of ``offsets``.
        offsets: (D,) offsets d [m].
        lam: (N,) ascending positions along each line [m].

    Returns:
        ContourMap with (D, N) arrays.
    """
    offsets = _check_axis("offsets", offsets)
    lam = _check_axis("lam", lam)
    if np.any(np.diff(lam) <= 0):
        raise ValueError("lam must be strictly ascending")
    dtype = jnp.result_type(float)
    rob = layout.robot
    line, feet = _lines(layout, offsets, dtype)
    valid, vbar, vmin, eps, binding = _contour_jit(
        rob, _speed.limits_of(layout, dtype), line, feet, jnp.asarray(lam, dtype), jnp.asarray(_speed.seed_of(layout, rob), dtype)
    )
    return ContourMap(
        offsets=offsets.astype(dtype),
        lam=lam.astype(dtype),
        vbar=np.asarray(vbar),
        vmin=np.asarray(vmin),
        eps=np.asarray(eps),
        in_gtl=np.asarray(valid),
        binding=np.asarray(binding),
    )


@dataclasses.dataclass(frozen=True)
class TrackingRegion:
    """The feasible tracking region at one speed: DTL(v) for each offset (Fig. 3 of the paper).

    Attributes:
        speed: line speed v [m/s].
        offsets: (D,) offsets [m].
        intervals: per offset, the sorted DTL intervals [(lam_1, lam_2), ...] [m].
        length: (D,) total DTL length per offset [m].
        area: integral of ``length`` over the offsets [m^2] (trapezoid rule).
    """

    speed: float
    offsets: np.ndarray
    intervals: list[list[tuple[float, float]]]
    length: np.ndarray
    area: float


def _region(robot, limits, line, feet, lam, seed, speed):
    def one(foot):
        ln = line._replace(foot=foot)
        states, sp = _speed.evaluate_line(robot, limits, ln, lam, seed)
        return _tracking.refine_intervals(robot, limits, ln, lam, seed, states, sp, speed)

    return jax.vmap(one)(feet)


_region_jit = jax.jit(_region, static_argnums=0)


def tracking_region(layout: Layout, offsets, speed: float, *, grid: int = _tracking.GRID) -> TrackingRegion:
    """DTL(v) on every line of ``offsets`` (speed 0 gives the GTLs), vmapped over the lines.

    Args:
        layout: the workcell.
        offsets: (D,) ascending offsets [m].
        speed: line speed v [m/s] (>= 0).
        grid: grid points per line for bracketing.
    """
    offsets = _check_axis("offsets", offsets)
    if not (np.isfinite(speed) and speed >= 0):
        raise ValueError(f"speed must be a finite number >= 0 [m/s], got {speed!r}")
    dtype = jnp.result_type(float)
    rob = layout.robot
    line, feet = _lines(layout, offsets, dtype)
    # Offsets move the line along the normal (perpendicular to b): every line has the same range.
    lam = jnp.linspace(*_tracking.search_range(layout), grid, dtype=dtype)
    iv = _region_jit(rob, _speed.limits_of(layout, dtype), line, feet, lam, jnp.asarray(_speed.seed_of(layout, rob), dtype), jnp.asarray(speed, dtype))
    if bool(jnp.any(iv.overflow)):
        raise RuntimeError(f"more than {_tracking.MAX_INTERVALS} intervals on a line")
    counts = np.asarray(iv.count)
    starts, ends = np.asarray(iv.start), np.asarray(iv.end)
    intervals = [[(float(a), float(b)) for a, b in zip(starts[i, : counts[i]], ends[i, : counts[i]])] for i in range(offsets.size)]
    length = np.asarray(jax.vmap(_tracking.Intervals.length)(iv))
    area = float(np.trapezoid(length, offsets)) if offsets.size > 1 else 0.0
    return TrackingRegion(speed=float(speed), offsets=offsets, intervals=intervals, length=length, area=area)
