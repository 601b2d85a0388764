"""Workcell layouts: parse and validate TOML files into immutable :class:`Layout` values.

A layout names an MJCF robot, the end-effector site and task coordinates, the joint limits, and
the conveyor line ``p(lam) = origin + offset * normal + lam * direction``.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import os
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from dtl_jax import robot as _robot
from dtl_jax import robotfile as _robotfile

__all__ = ["Conveyor", "Layout", "LayoutError", "bundled_layout", "bundled_layouts", "copy_bundled_layout", "load_layout", "save_layout"]

#: Tolerance on |b| = 1, |n| = 1 and b . n = 0 for conveyor vectors given in a layout.
UNIT_TOL = 1e-6

#: Unit vectors and quaternions off length 1 by more than this (and at most ``UNIT_TOL``) are
#: divided by their length; within it they are kept as given (rounding: a saved vector loads back
#: equal).
NORMALISED_TOL = 1e-12

#: Largest payload mass [kg] and principal inertia [kg m^2]: 1000 t, far above any arm's rating
#: (MuJoCo's inertia solve fails long before 1e300, with a message naming neither).
MAX_PAYLOAD = 1e6
#: Farthest payload centre of mass from the site [m]: 1 km, far beyond any tool (1e200 m passed
#: to MuJoCo and came back as "the task Jacobian is singular", blamed on robot.task).
MAX_PAYLOAD_COM = 1e3

#: Conveyor origins, offsets, arc centres and radii may be at most this many reaches from the
#: robot's base: farther, the line's points lose the precision the interval search needs (float64
#: spacing is 16 m at 1e17 m, 3e-11 m at 1e5 x 2 m). Not 1e3: a nearly straight belt may be
#: modelled as an arc of radius 1e4 m (tests/test_arc.py).
FAR_REACHES = 1e5

#: Coarsest spacing [m] of the floating-point numbers at a conveyor's positions (its points and
#: lam) that a computation accepts: in float32 the spacing is 1.2e-7 of the value, 0.1 mm at
#: 839 m (an origin 1.9e5 m away along the belt put the GTL's ends 1-2 cm off, with pieces of
#: zero length); in float64 it is never reached within ``FAR_REACHES``.
MAX_POSITION_SPACING = 1e-4

#: Largest |ik.seed| [rad] of a hinge: up to here wrapping by 2 pi keeps the angle to 1e-10 rad
#: (float64 spacing); at 1e300 nothing of it is left.
MAX_SEED_ANGLE = 1e6

_KEYS: dict[str, set[str] | None] = {
    "": {"name", "description", "robot", "limits", "conveyor", "ik"},
    "robot": {"mjcf", "urdf", "xacro_args", "site", "tcp", "task", "payload"},
    "limits": {"velocity", "acceleration", "torque"},
    "conveyor": {"path", "origin", "direction", "normal", "offset", "speed", "orientation", "centre", "axis", "start", "radius", "tool_turns"},
    "ik": {"seed"},
}


class LayoutError(ValueError):
    """A layout is invalid; the message names the file, the key and what is allowed."""

    def __init__(self, source: str | os.PathLike | None, key: str, problem: str):
        self.source = str(source) if source is not None else "<layout>"
        self.key = key
        self.problem = problem
        super().__init__(f"{self.source}: {key}: {problem}")


@dataclasses.dataclass(frozen=True)
class Conveyor:
    """The conveyor path and its speed: a straight line (``path = "line"``, the paper's) or a
    circular arc (``path = "arc"``: curved belts, turntables). Origin, offset, centre and radius
    lie within ``FAR_REACHES`` robot reaches of its base.

    Attributes:
        origin: (3,) a point of the workcell [m]; offsets are measured from it (line).
        direction: (3,) unit vector b along the belt (line).
        normal: (3,) unit vector perpendicular to b; ``offset`` moves the line along it (line).
        offset: d [m], distance of the line from ``origin`` along ``normal`` (line).
        speed: target line speed v [m/s] (along the path).
        orientation: the tool orientation at lam = 0 as a unit quaternion (w, x, y, z), world from
            site, held by rotation task coordinates (fixed on a line: assumption A3); None: the
            site's at the IK seed.
        path: ``"line"`` or ``"arc"``.
        centre: (3,) the arc's centre [m] (arc).
        axis: (3,) unit axis; the part travels counter-clockwise about it (arc).
        start: (3,) unit, perpendicular to axis: from the centre towards lam = 0 (arc).
        radius: r [m] > 0 (arc); lam is the arc length from the start point (lam and
            lam + 2 pi r are one point; queries report it within ``tracking.search_range``).
        tool_turns: (arc) the held tool orientation turns about ``axis`` with the part (a
            turntable), or stays fixed.
    """

    origin: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    normal: tuple[float, float, float] | None = None
    offset: float | None = None
    speed: float = 0.0
    orientation: tuple[float, float, float, float] | None = None
    path: str = "line"
    centre: tuple[float, float, float] | None = None
    axis: tuple[float, float, float] | None = None
    start: tuple[float, float, float] | None = None
    radius: float | None = None
    tool_turns: bool | None = None

    @property
    def foot(self) -> np.ndarray:
        """(3,) the line's point at lam = 0 [m]: origin + offset * normal (an arc's start point)."""
        if self.path == "arc":
            return np.asarray(self.centre) + self.radius * np.asarray(self.start)
        return np.asarray(self.origin) + self.offset * np.asarray(self.normal)


@dataclasses.dataclass(frozen=True)
class Layout:
    """An immutable workcell layout (hashable; equal layouts compare equal).

    Attributes:
        name: layout name.
        source: the TOML file it was read from (None when built in code); not compared or hashed,
            so that a layout saved elsewhere loads back equal.
        mjcf: absolute path of the robot's MJCF.
        site: the end-effector site (MJCF site name).
        task: task coordinates held on the line, one per joint, of x y z rx ry rz.
        velocity: (n,) joint velocity limits [rad/s or m/s], MJCF joint order.
        acceleration: (n,) joint acceleration limits [rad/s^2 or m/s^2].
        torque: (n,) joint torque limits [N m or N].
        conveyor: the conveyor line and speed.
        seed: (n,) joint configuration on the wanted IK branch near the line's foot point, or
            None for ``Robot.default_seed`` (the middle of the joint ranges where the arm is
            regular there).
        description: free text.
        payload: (mass [kg], com (3,) [m], inertia (3,) [kg m^2]) rigidly held at the site, com and
            diagonal inertia (about the com) in the site frame; None for none.
        robot_format: ``"mjcf"`` or ``"urdf"`` (the file ``mjcf`` names; a ``.xacro`` is expanded).
        tcp: (body, pos (3,) [m], quat (4,) w x y z): the end effector as a site made on that body
            (URDF link), instead of ``site``; None when ``site`` names one.
        xacro_args: ((name, value), ...) passed to xacro.
        limit_sources: (("velocity", (n,) sources), ("acceleration", (n,)), ("torque", (n,))): per
            joint, ``"layout"`` or where the robot file states it (e.g. ``"URDF <limit effort>"``);
            accelerations are always the layout's.
        backend: where kinematics and dynamics come from, ``"chain"`` (default) or ``"mjx"``
            (``robot.BACKENDS``; the same numbers): a computation choice, not written to TOML.
        robot_stamps: the robot's ``Robot.file_stamps`` when the layout was loaded (() when built
            in code: not checked): ``robot`` refuses a robot file edited since, whose model would
            not match the limits, seed and conveyor checks taken from it at load. Not compared,
            hashed or shown (a layout loaded again after the edit compares equal).
    """

    name: str
    source: Path | None = dataclasses.field(compare=False)
    mjcf: Path
    site: str
    task: tuple[str, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    torque: tuple[float, ...]
    conveyor: Conveyor
    seed: tuple[float, ...] | None = None
    description: str = ""
    payload: tuple[float, tuple[float, float, float], tuple[float, float, float]] | None = None
    robot_format: str = "mjcf"
    tcp: tuple | None = None
    xacro_args: tuple = ()
    limit_sources: tuple = ()
    backend: str = "chain"
    robot_stamps: tuple = dataclasses.field(default=(), compare=False, repr=False)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.task)

    @property
    def robot(self) -> _robot.Robot:
        """The robot model (cached per robot file, site or tcp, task, payload and JAX float dtype).

        Raises:
            LayoutError: (key ``robot``) the robot file, or a file it includes, changed since this
                layout was loaded: its limits and checks are the old file's.
        """
        rob = _robot.get_robot(self.mjcf, None if self.tcp else self.site, self.task, self.payload, self.backend, fmt=self.robot_format, tcp=self.tcp, xacro_args=self.xacro_args)
        if self.robot_stamps and rob.file_stamps != self.robot_stamps:
            changed = [str(f) for f, a, b in zip(rob.files, rob.file_stamps, self.robot_stamps) if a != b] if len(rob.file_stamps) == len(self.robot_stamps) else []
            raise LayoutError(self.source, "robot", f"the robot file {self.mjcf.name} changed since this layout was loaded ({', '.join(changed) or 'its includes'}): its "
                                                    "limits, seed and conveyor checks are the old file's; load the layout again")
        return rob

    def with_backend(self, backend: str) -> "Layout":
        """A copy computing with another backend (``"chain"`` or ``"mjx"``: the same numbers)."""
        if backend not in _robot.BACKENDS:
            raise ValueError(f"backend must be one of {_robot.BACKENDS}, got {backend!r}")
        return dataclasses.replace(self, backend=backend)

    def with_conveyor(self, **changes: Any) -> "Layout":
        """A copy with conveyor fields replaced (``origin``, ``direction``, ``normal``, ``offset``,
        ``speed``), validated as in a file.

        Raises:
            LayoutError: unknown field or invalid value.
        """
        fields = {f.name for f in dataclasses.fields(Conveyor)}
        for key in changes:
            if key not in fields:
                raise LayoutError(self.source, f"conveyor.{key}", f"unknown field; allowed: {sorted(fields)}")
        raw = dataclasses.asdict(self.conveyor) | {k: _plain(v) for k, v in changes.items()}
        if "tool_turns" not in changes and not _robot.holds_rotation(self.task):
            raw.pop("tool_turns")  # the default: a task without rotation takes no tool_turns
        return dataclasses.replace(self, conveyor=_conveyor(raw, self.source, self.robot))

    def with_speed(self, speed: float) -> "Layout":
        """A copy with another target line speed [m/s]."""
        return self.with_conveyor(speed=speed)


def _plain(value: Any) -> Any:
    if isinstance(value, (np.ndarray, np.generic)) or hasattr(value, "__array__"):
        arr = np.asarray(value, dtype=float)
        return arr.tolist() if arr.ndim else float(arr)
    return value


def _is_number(x: Any) -> bool:
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # a TOML integer beyond float's range (10**400)
        return False


def _number(section: dict, key: str, source, *, positive: bool = False, where: str) -> float:
    if key not in section:
        raise LayoutError(source, f"{where}.{key}", "missing key" + (" (a positive number)" if positive else " (a number)"))
    x = section[key]
    if not _is_number(x) or (positive and x <= 0):
        raise LayoutError(source, f"{where}.{key}", f"expected a {'positive ' if positive else ''}finite number, got {x!r}")
    return float(x)


def _vector(section: dict, key: str, source, length: int, *, where: str, what: str, positive: bool = False) -> tuple[float, ...]:
    full = f"{where}.{key}"
    if key not in section:
        raise LayoutError(source, full, f"missing key ({what})")
    x = section[key]
    if isinstance(x, tuple):
        x = list(x)
    if not isinstance(x, list) or len(x) != length or not all(_is_number(v) for v in x):
        raise LayoutError(source, full, f"expected a list of {length} finite numbers ({what}), got {x!r}")
    if positive and not all(v > 0 for v in x):
        raise LayoutError(source, full, f"every value must be positive ({what}), got {x!r}")
    return tuple(float(v) for v in x)


_LINE_KEYS = {"origin", "direction", "normal", "offset"}
_ARC_KEYS = {"centre", "axis", "start", "radius", "tool_turns"}


def _unit(c, key, source, what):
    v = _vector(c, key, source, 3, where="conveyor", what=what)
    if abs(np.linalg.norm(v) - 1.0) > UNIT_TOL:
        raise LayoutError(source, f"conveyor.{key}", f"must be a unit vector (|v| = 1 within {UNIT_TOL}), got |v| = {np.linalg.norm(v):.9g}")
    return _normalised(v)


def _normalised(v: tuple[float, ...]) -> tuple[float, ...]:
    """v / |v| where |v| is off 1 by more than rounding (a direction of length 1 + 1e-6 would
    make lam 1e-6 off metres); as given otherwise, so that saved values load back equal."""
    norm = float(np.linalg.norm(v))
    return v if abs(norm - 1.0) <= NORMALISED_TOL else tuple(float(x) / norm for x in v)


def precision_error(dtype, what: str, value: float) -> str | None:
    """What is wrong with computing at a position of magnitude ``value`` [m] in ``dtype`` (None if
    nothing): its numbers there are more than ``MAX_POSITION_SPACING`` apart."""
    spacing = float(np.spacing(np.asarray(abs(value), dtype)))
    if spacing <= MAX_POSITION_SPACING:
        return None
    return (f"{what} is {value:.6g} m, where {np.dtype(dtype).name} numbers are {spacing:.3g} m apart (more than "
            f"{MAX_POSITION_SPACING:g} m): compute in float64 (jax_enable_x64; the CLI does without --float32), or put the "
            "conveyor's origin (or centre) near the robot")


def far_reach_error(robot: _robot.Robot, what: str, value: float) -> str | None:
    """What is wrong with a conveyor distance ``value`` [m] beyond ``FAR_REACHES`` reaches of
    the robot (None if nothing): the layout's and the sweep's check."""
    bound = FAR_REACHES * robot.reach
    if value <= bound:
        return None
    return f"{what} must be at most {bound:.6g} m ({FAR_REACHES:g} x the robot's reach bound {robot.reach:.6g} m), got {value:.6g} m"


def unheld_motion_error(robot: _robot.Robot, what: str, vectors) -> str | None:
    """What is wrong where a belt moves the part along a position axis that ``robot.task`` does
    not hold in a way the arm does not follow (None if nothing): the analysis tracks the held
    coordinates only, so such motion would be taken as standing still. Motion along unheld axes
    is fine where the arm follows it anyway (a planar arm whose plane is tilted, holding x and
    y: :func:`robot.follows_motion`). ``vectors``: (k, 3) unit vectors spanning the motion [1]."""
    v = np.atleast_2d(np.asarray(vectors, float))
    free = [i for i in range(3) if i not in robot.task_rows]
    if all(_robot.follows_motion(robot, x) for x in v):
        return None
    off = [_robot.TASK_COORDS[i] for i in free if np.any(np.abs(v[:, i]) > UNIT_TOL)]
    held = [_robot.TASK_COORDS[i] for i in range(3) if i in robot.task_rows]
    return (f"{what} moves the part along {', '.join(off)}, which robot.task = {robot.task} does not hold and the arm does not follow: it "
            f"could not track it there; allowed: motion within the held position coordinates ({', '.join(held) or 'none'}), or in the arm's own plane")


#: How far [m] a line may lie off the arm along a direction no joint moves the tool
#: (``unheld_position_error``: beyond the tool's slab, times max(1, reach): the typed origin,
#: normal and offset are each off by up to ``UNIT_TOL`` relative, which moves a foot a reach away
#: by ~UNIT_TOL x reach, so an absolute tolerance would refuse a big arm's correctly typed line),
#: and by how much [1] (the chord, ~ the angle) a tool axis that no joint turns may differ from the
#: arm's beyond its own sampled deviation (``unheld_rotation_error``): typed values to 6 digits pass.
ARM_TOL = 1e-6


def arm_tol(robot: _robot.Robot) -> float:
    """``ARM_TOL`` [m] scaled with the reach: ARM_TOL x max(1, reach)."""
    return ARM_TOL * max(1.0, float(robot.reach))


def _axis_name(u: np.ndarray) -> str:
    """"z" for a coordinate axis (either sign), else "n . p (n = the vector)"."""
    i = int(np.argmax(np.abs(u)))
    return _robot.TASK_COORDS[i] if abs(abs(u[i]) - 1.0) <= 1e-9 else f"n . p (n = {_v(u)})"


def _off_slabs(robot: _robot.Robot, points) -> np.ndarray:
    """(M, k) bool: which points (M, 3) [m] lie outside which of the k slabs of
    ``Robot.fixed_slabs``, each widened by ``arm_tol``."""
    P = np.atleast_2d(np.asarray(points, float))
    U, lo, hi = robot.fixed_slabs
    X, tol = P @ U.T, arm_tol(robot)
    return (X < lo - tol) | (X > hi + tol)


def first_off_arm(robot: _robot.Robot, feet) -> int | None:
    """Index of the first of ``feet`` (M, 3) [m] (points of lines) that lies off the arm along a
    direction no joint moves the tool (``unheld_position_error`` says why), or None."""
    bad = _off_slabs(robot, feet).any(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def unheld_position_error(robot: _robot.Robot, what: str, point) -> str | None:
    """What is wrong where ``point`` (3,) [m], a point of the line (its foot, an arc's centre),
    lies off the arm along a direction no joint moves the tool (None if nothing): a planar arm's
    tool stays in its plane (``Robot.fixed_slabs``: a slab a few um thick for rounded axes), and
    the analysis tracks the held coordinates only, so a line above that plane would be computed as
    if it were in it. The layout's check of ``conveyor.origin``/``offset``/``normal`` and an arc's
    centre; ``sweep._check_in_arm_plane``'s for ``sweep --origins`` (``what`` names the value, e.g.
    ``"origins[2]"``). Allowed: the slab widened by ``arm_tol``."""
    point = np.asarray(point, float)
    tol = arm_tol(robot)
    for u, lo, hi, off in zip(*robot.fixed_slabs, _off_slabs(robot, point)[0]):
        if not off:
            continue
        x, name = float(u @ point), _axis_name(u)
        if hi - lo <= tol:  # a plane to the tolerance: one height
            c = round(float((lo + hi) / 2), 12) + 0.0  # (no -2e-17 in the message)
            at, allowed = f"at {name} = {c:.6g} m", f"a line at {name} = {c:.6g} m (within {tol:g} m)"
        else:
            span = f"[{round(float(lo), 12) + 0.0:.9g}, {round(float(hi), 12) + 0.0:.9g}] m"
            at, allowed = f"within {name} in {span}", f"a line with {name} in {span} (widened by {tol:g} m)"
        return (f"{what} puts the line at {name} = {x:.6g} m, but the tool is {at} in every "
                f"configuration (robot.task = {robot.task} does not hold it and no joint moves it): the line would be computed as if it were "
                f"there; allowed: {allowed}")
    return None


def free_position_error(robot: _robot.Robot) -> str | None:
    """What is wrong where ``robot.task`` leaves a position coordinate free that the joints move
    (None if nothing): the analysis tracks the held coordinates only, so the tool would drift
    along it, off the belt, and where the line lies along it would change nothing (the paper arm
    holding x and rz: the same GTL for a belt 0.5 m or 50 m away). Allowed: every position
    coordinate held, or fixed by a direction no joint moves the tool (``Robot.fixed_slabs``: a
    planar arm's plane, tilted or not)."""
    fixed = robot.fixed_slabs[0].reshape(-1, 3)
    # An orthonormal basis of the held axes and the fixed directions: the coordinates they span.
    _, sv, vt = np.linalg.svd(np.vstack([np.eye(3)[[i for i in range(3) if i in robot.task_rows]], fixed, np.zeros((1, 3))]))
    basis = vt[: int(np.sum(sv > 1e-6))]
    if len(basis) == 3:
        return None
    free = [_robot.TASK_COORDS[i] for i in range(3) if np.linalg.norm(basis[:, i]) < 1 - 1e-6]  # axis i not in the span
    moved = [_robot.TASK_COORDS[i] for i in range(3) if np.linalg.norm(fixed[:, i]) < 1 - 1e-6]
    return (f"robot.task = {robot.task} does not hold {', '.join(free)}, which the joints move: the tool would drift along it, off the "
            f"belt, and where the line lies along it would change nothing; allowed: a task that holds every position coordinate the "
            f"joints move ({', '.join(moved)})")


def unheld_rotation_error(robot: _robot.Robot, what: str, rot) -> str | None:
    """What is wrong where the tool orientation ``rot`` (3, 3) (world from site) turns a tool
    axis that no joint turns (``Robot.fixed_tool_cones``: a SCARA's quill stays vertical, to its
    sampled deviation) away from where the arm has it (None if nothing): the analysis holds the
    task's rotation coordinates only, so the rest of such an orientation would be ignored."""
    rot = np.asarray(rot, float)
    for u, w, dev in zip(*robot.fixed_tool_cones):
        got = rot @ w  # where the orientation puts the tool axis w
        err = float(np.linalg.norm(got - u))
        if err > dev + ARM_TOL:
            angle = float(np.degrees(2 * np.arcsin(min(1.0, err / 2))))
            within = f"within {ARM_TOL:g}" if dev <= ARM_TOL else f"within {dev + ARM_TOL:.3g}: the arm's own deviation {dev:.3g} + {ARM_TOL:g}"
            return (f"{what} turns the tool axis {_v(w)} (site frame) to {_v(got)}, {angle:.6g} deg from {_v(u)}, where it is in every "
                    f"configuration (robot.task = {robot.task}; no joint turns it): the arm cannot take that orientation; allowed: orientations "
                    f"with that axis along {_v(u)} ({within})")
    return None


def _v(x) -> list[float]:
    """A vector for a message: 6 decimals, no -0.0."""
    return (np.round(np.asarray(x, float), 6) + 0.0).tolist()


def _quat_matrix(quat) -> np.ndarray:
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, float) / np.linalg.norm(quat))
    return R.reshape(3, 3)


def _near(key: str, value: float, what: str, robot: _robot.Robot, source) -> None:
    """Refuse a conveyor distance [m] beyond ``FAR_REACHES`` reaches of the robot."""
    msg = far_reach_error(robot, what, value)
    if msg is not None:
        raise LayoutError(source, f"conveyor.{key}", msg)


def _conveyor(c: dict, source, robot: _robot.Robot) -> Conveyor:
    c = {k: v for k, v in c.items() if v is not None}  # with_conveyor passes every field
    path = c.get("path", "line")
    if path not in ("line", "arc"):
        raise LayoutError(source, "conveyor.path", f"expected \"line\" or \"arc\", got {path!r}")
    other = _ARC_KEYS if path == "line" else _LINE_KEYS
    for key in sorted(other):
        if key in c:
            raise LayoutError(source, f"conveyor.{key}", f"belongs to the other path kind; allowed with path = \"{path}\": {sorted((_LINE_KEYS if path == 'line' else _ARC_KEYS) | {'path', 'speed', 'orientation'})}")
    speed = _number(c, "speed", source, positive=True, where="conveyor")
    quat = None
    if c.get("orientation") is not None:
        quat = _vector(c, "orientation", source, 4, where="conveyor", what="unit quaternion w, x, y, z")
        if abs(np.linalg.norm(quat) - 1.0) > UNIT_TOL:
            raise LayoutError(source, "conveyor.orientation", f"must be a unit quaternion (|q| = 1 within {UNIT_TOL}), got |q| = {np.linalg.norm(quat):.9g}")
        quat = _normalised(quat)
        if not robot.has_rotation:
            raise LayoutError(source, "conveyor.orientation", f"robot.task = {robot.task} holds no rotation coordinate (rx, ry, rz), so the tool "
                                                              "orientation would change nothing: leave it out, or hold the rotation coordinates it should fix")
        msg = unheld_rotation_error(robot, "the orientation", _quat_matrix(quat))
        if msg is not None:
            raise LayoutError(source, "conveyor.orientation", msg)
    if path == "arc":
        centre = _vector(c, "centre", source, 3, where="conveyor", what="the arc's centre, m")
        axis = _unit(c, "axis", source, "unit axis the part turns about (counter-clockwise)")
        start = _unit(c, "start", source, "unit vector from the centre towards lam = 0, perpendicular to axis")
        if abs(float(np.dot(axis, start))) > UNIT_TOL:
            raise LayoutError(source, "conveyor.start", f"must be perpendicular to conveyor.axis (|a . s| <= {UNIT_TOL}), got a . s = {np.dot(axis, start):.9g}")
        radius = _number(c, "radius", source, positive=True, where="conveyor")
        msg = unheld_motion_error(robot, "the arc", [start, np.cross(axis, start)])
        if msg is not None:
            raise LayoutError(source, "conveyor.axis", msg)
        msg = unheld_position_error(robot, "conveyor.centre", centre)
        if msg is not None:
            raise LayoutError(source, "conveyor.centre", msg)
        _near("centre", float(np.linalg.norm(np.subtract(centre, robot.base))), "the distance of the centre from the robot's base", robot, source)
        _near("radius", radius, "the radius", robot, source)
        turns = c.get("tool_turns", True)
        if not isinstance(turns, bool):
            raise LayoutError(source, "conveyor.tool_turns", f"expected true or false, got {turns!r}")
        if "tool_turns" in c and not robot.has_rotation:
            raise LayoutError(source, "conveyor.tool_turns", f"robot.task = {robot.task} holds no rotation coordinate (rx, ry, rz), so whether the "
                                                             "tool turns with the part would change nothing: leave it out")
        if turns and robot.has_rotation:
            U, _, dev = robot.fixed_tool_cones
            tilted = [u for u, d in zip(U, dev) if np.linalg.norm(np.cross(u, axis)) > d + ARM_TOL]
            if tilted:
                raise LayoutError(source, "conveyor.tool_turns", f"the tool turning with the part about the axis {list(axis)} would turn its axis "
                                                                 f"along {_v(tilted[0])}, which no joint turns (robot.task = {robot.task}); "
                                                                 "allowed: tool_turns = false, or an axis along it")
        _free_task(robot, source)
        return Conveyor(speed=speed, orientation=quat, path="arc", centre=centre, axis=axis, start=start, radius=radius, tool_turns=turns)
    origin = _vector(c, "origin", source, 3, where="conveyor", what="a point in m")
    b = _unit(c, "direction", source, "unit vector b along the belt")
    nrm = _unit(c, "normal", source, "unit vector perpendicular to direction")
    if abs(float(np.dot(b, nrm))) > UNIT_TOL:
        raise LayoutError(source, "conveyor.normal", f"must be perpendicular to conveyor.direction (|b . n| <= {UNIT_TOL}), got b . n = {np.dot(b, nrm):.9g}")
    msg = unheld_motion_error(robot, "the belt", b)
    if msg is not None:
        raise LayoutError(source, "conveyor.direction", msg)
    offset = _number(c, "offset", source, where="conveyor")
    foot = np.asarray(origin) + offset * np.asarray(nrm)
    msg = unheld_position_error(robot, "origin + offset * normal", foot)
    if msg is not None:  # whose fault: the origin's where it is off already, else the offset's direction
        raise LayoutError(source, "conveyor.origin" if unheld_position_error(robot, "", origin) else "conveyor.normal", msg)
    _near("origin", float(np.linalg.norm(np.subtract(origin, robot.base))), "the distance of the origin from the robot's base", robot, source)
    _near("offset", abs(offset), "|offset|", robot, source)
    _free_task(robot, source)
    return Conveyor(origin=origin, direction=b, normal=nrm, offset=offset, speed=speed, orientation=quat)


def _free_task(robot: _robot.Robot, source) -> None:
    """Refuse a task that leaves a moved position coordinate free (``free_position_error``);
    after the conveyor's own checks, which name the conveyor's key where that is what is off."""
    msg = free_position_error(robot)
    if msg is not None:
        raise LayoutError(source, "robot.task", msg)


def _payload(p: Any, source) -> tuple:
    allowed = {"mass", "com", "inertia"}
    if not isinstance(p, dict):
        raise LayoutError(source, "robot.payload", f"expected a table {{ mass = ..., com = [...], inertia = [...] }}, got {p!r}")
    for key in p:
        if key not in allowed:
            raise LayoutError(source, f"robot.payload.{key}", f"unknown key; allowed: {sorted(allowed)}")
    mass = _number(p, "mass", source, positive=True, where="robot.payload")
    com = _vector(p, "com", source, 3, where="robot.payload", what="centre of mass in the site frame, m") if "com" in p else (0.0, 0.0, 0.0)
    # A point mass still needs a (tiny) inertia: MuJoCo rejects zero inertia on a moving body.
    inertia = _vector(p, "inertia", source, 3, where="robot.payload", what="diagonal inertia about the com, kg m^2", positive=True) if "inertia" in p else (1e-10,) * 3
    for key, value, unit in (("mass", mass, "kg"), ("inertia", max(inertia), "kg m^2")):
        if value > MAX_PAYLOAD:
            raise LayoutError(source, f"robot.payload.{key}", f"must be at most {MAX_PAYLOAD:g} {unit}, got {value:.6g} {unit}")
    dist = float(np.hypot.reduce(com))  # (no overflow of the squares)
    if dist > MAX_PAYLOAD_COM:
        raise LayoutError(source, "robot.payload.com", f"must be at most {MAX_PAYLOAD_COM:g} m from the site, got |com| = {dist:.6g} m")
    return (mass, com, inertia)


def _check_keys(data: dict, source) -> None:
    for section, allowed in _KEYS.items():
        table = data if section == "" else data.get(section, {})
        if not isinstance(table, dict):
            raise LayoutError(source, section, f"expected a table [{section}]")
        for key in table:
            if key not in allowed:
                where = f"{section}.{key}" if section else key
                raise LayoutError(source, where, f"unknown key; allowed in {'[' + section + ']' if section else 'the top level'}: {sorted(allowed)}")


def parse_layout(data: dict, source: str | os.PathLike | None = None, base_dir: str | os.PathLike | None = None) -> Layout:
    """Validate a layout given as a dict (as read from TOML).

    Args:
        data: the TOML document.
        source: where it came from, for messages.
        base_dir: directory that ``robot.mjcf`` is relative to (default: the source's directory).

    Raises:
        LayoutError: any invalid or missing key.
    """
    _check_keys(data, source)
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise LayoutError(source, "name", f"missing key or not a non-empty string, got {name!r}")
    for section in ("robot", "limits", "conveyor"):
        if section not in data:
            raise LayoutError(source, section, f"missing table [{section}]")
    r = data["robot"]
    files = [k for k in ("mjcf", "urdf") if k in r]
    if len(files) != 1 or not isinstance(r[files[0]], str):
        raise LayoutError(source, "robot.mjcf", "give exactly one of robot.mjcf or robot.urdf (a path relative to the layout file; .urdf.xacro and .xacro files are expanded)")
    fmt = files[0]
    ends = [k for k in ("site", "tcp") if k in r]
    if len(ends) != 1:
        raise LayoutError(source, "robot.site", "give exactly one of robot.site (an MJCF site name) or robot.tcp = { body = ..., pos = [...], quat = [...] }")
    if "site" in r and not isinstance(r["site"], str):
        raise LayoutError(source, "robot.site", f"expected the name of the end-effector site, got {r['site']!r}")
    tcp = _tcp(r["tcp"], source) if "tcp" in r else None
    task = r.get("task")
    if not isinstance(task, list) or not task or not all(t in _robot.TASK_COORDS for t in task) or len(set(task)) != len(task):
        raise LayoutError(source, "robot.task", f"expected a list of distinct task coordinates from {list(_robot.TASK_COORDS)}, got {task!r}")
    base = Path(base_dir) if base_dir is not None else (Path(source).parent if source is not None else Path.cwd())
    if "\x00" in r[fmt] or not r[fmt].strip():
        raise LayoutError(source, f"robot.{fmt}", f"expected a file path, got {r[fmt]!r}")
    try:
        mjcf = (base / r[fmt]).resolve()
        found = mjcf.is_file()
    except OSError as exc:  # a path the file system refuses to look up (a name too long, say)
        raise LayoutError(source, f"robot.{fmt}", f"cannot be looked up: {exc.strerror or exc}") from None
    if not found:
        raise LayoutError(source, f"robot.{fmt}", f"file not found: {mjcf}")
    xacro_args = ()
    if "xacro_args" in r:
        xa = r["xacro_args"]
        if mjcf.suffix != ".xacro":
            raise LayoutError(source, "robot.xacro_args", f"only for a .xacro robot file, not {mjcf.name}")
        if not isinstance(xa, dict) or not all(isinstance(v, (str, int, float, bool)) for v in xa.values()):
            raise LayoutError(source, "robot.xacro_args", f"expected a table of xacro argument values, e.g. {{ prefix = \"\" }}, got {xa!r}")
        xacro_args = tuple(sorted((str(k), str(v).lower() if isinstance(v, bool) else str(v)) for k, v in xa.items()))
        bad = _robotfile.unknown_xacro_args(mjcf, xacro_args)
        if bad is not None:
            raise LayoutError(source, "robot.xacro_args", f"{bad[0]}: not declared by {mjcf.name} (<xacro:arg name=...>); it declares {sorted(bad[1])}")
    elif mjcf.suffix == ".xacro" and fmt == "mjcf":
        raise LayoutError(source, "robot.mjcf", f"{mjcf.name} is xacro: give it as robot.urdf")
    payload = _payload(r["payload"], source) if "payload" in r else None
    try:
        rob = _robot.get_robot(mjcf, r.get("site"), tuple(task), payload, fmt=fmt, tcp=tcp, xacro_args=xacro_args)
    except _robot.RobotLoadError as exc:
        msg = str(exc)
        key = ("robot.site" if msg.startswith("unknown site") else "robot.tcp" if msg.startswith("unknown tcp")
               else ("robot.tcp" if tcp else "robot.site") if msg.startswith("end effector")
               else "robot.task" if msg.startswith("task") else "robot.payload" if msg.startswith("MuJoCo could not add the payload")
               else f"robot.{fmt}")
        raise LayoutError(source, key, f"{mjcf.name}: {exc}") from None
    n = rob.n
    lim = data["limits"]
    per_joint = f"one positive value per joint, {n} joints {list(rob.joint_names)} in {'URDF' if fmt == 'urdf' else 'MJCF'} order"
    sources = []

    def limit(key, unit, from_file, file_sources):
        if key in lim or from_file is None:
            sources.append((key, ("layout",) * n))
            return _vector(lim, key, source, n, where="limits", what=per_joint + ", " + unit, positive=True)
        missing = [name for name, v in zip(rob.joint_names, from_file) if not np.isfinite(v)]
        if missing:
            # Where the file has a limit that does not bound a joint, why (robotfile.mjcf_limits).
            why = [f"{name}: {src}" for name, v, src in zip(rob.joint_names, from_file, file_sources) if not np.isfinite(v) and src]
            why = f" ({'; '.join(why)})" if why else ""
            raise LayoutError(source, f"limits.{key}", f"missing key, and {mjcf.name} states none for joints {missing}{why}: give {per_joint}, {unit}")
        sources.append((key, tuple(file_sources)))
        return tuple(float(v) for v in from_file)

    velocity = limit("velocity", "rad/s or m/s", rob.file_velocity, rob.file_limit_sources[0])
    acceleration = limit("acceleration", "rad/s^2 or m/s^2", None, None)
    torque = limit("torque", "N m or N", rob.file_torque, rob.file_limit_sources[1])
    conveyor = _conveyor(data["conveyor"], source, rob)
    seed = _seed(data["ik"], source, rob) if "seed" in data.get("ik", {}) else None
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise LayoutError(source, "description", f"expected a string, got {desc!r}")
    return Layout(
        name=name,
        source=Path(source) if source is not None else None,
        mjcf=mjcf,
        site=r.get("site", _robotfile.TCP_SITE),
        task=tuple(task),
        velocity=velocity,
        acceleration=acceleration,
        torque=torque,
        conveyor=conveyor,
        seed=seed,
        description=desc,
        payload=payload,
        robot_format=fmt,
        tcp=tcp,
        xacro_args=xacro_args,
        limit_sources=tuple(sources),
        robot_stamps=rob.file_stamps,
    )


def _seed(ik: dict, source, robot: _robot.Robot) -> tuple[float, ...]:
    """The IK seed: in the joint ranges, hinges after wrapping by 2 pi as ``ik.wrap_to_range``
    does (else no walk starts on the line, and the GTL comes out empty without a word)."""
    seed = _vector(ik, "seed", source, robot.n, where="ik", what=f"a joint configuration, {robot.n} values in rad or m")
    for name, q, lo, hi, hinge in zip(robot.joint_names, seed, robot.q_lower, robot.q_upper, robot.hinge):
        unit = "rad" if hinge else "m"
        if hinge and abs(q) > MAX_SEED_ANGLE:
            raise LayoutError(source, "ik.seed", f"joint {name}: {q!r} rad is beyond +-{MAX_SEED_ANGLE:g} rad (too large to wrap by 2 pi)")
        w = lo + np.mod(q - lo, 2 * np.pi) if hinge and np.isfinite(lo) and not lo <= q <= hi else q
        if not lo <= w <= hi:
            wrapped = " (also when wrapped by 2 pi)" if hinge else ""
            raise LayoutError(source, "ik.seed", f"joint {name}: {q!r} {unit} is outside its range [{lo:.6g}, {hi:.6g}] {unit}{wrapped}")
    return seed


def _tcp(t: Any, source) -> tuple:
    allowed = {"body", "pos", "quat"}
    if not isinstance(t, dict) or not isinstance(t.get("body"), str):
        raise LayoutError(source, "robot.tcp", f"expected a table {{ body = \"link or body name\", pos = [x, y, z], quat = [w, x, y, z] }}, got {t!r}")
    for key in t:
        if key not in allowed:
            raise LayoutError(source, f"robot.tcp.{key}", f"unknown key; allowed: {sorted(allowed)}")
    pos = _vector(t, "pos", source, 3, where="robot.tcp", what="offset in the body's frame, m") if "pos" in t else (0.0, 0.0, 0.0)
    quat = _vector(t, "quat", source, 4, where="robot.tcp", what="unit quaternion w x y z, body frame") if "quat" in t else (1.0, 0.0, 0.0, 0.0)
    if abs(math.sqrt(sum(x * x for x in quat)) - 1.0) > UNIT_TOL:
        raise LayoutError(source, "robot.tcp.quat", f"must be a unit quaternion (|q| = 1 within {UNIT_TOL}), got {list(quat)}")
    return (t["body"], pos, quat)


def load_layout(path: str | os.PathLike) -> Layout:
    """Read and validate a TOML layout.

    Args:
        path: the layout file; ``robot.mjcf`` in it is relative to this file.

    Raises:
        LayoutError: the file is missing, is not TOML, or any key is invalid.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        hint = f" (bundled layouts: {', '.join(bundled_layouts())}: NAME in the CLI, dtl_jax.bundled_layout(NAME) in Python)" if not path.exists() else ""
        raise LayoutError(path, "file", f"cannot be read: {exc.strerror or exc}{hint}") from None
    except UnicodeDecodeError:
        raise LayoutError(path, "file", "not UTF-8 text (a TOML layout is expected)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LayoutError(path, "file", f"not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise LayoutError(path, "file", "not a usable TOML layout: arrays or tables nested too deep") from None
    return parse_layout(data, source=path)


def layout_dict(layout: Layout, relative_to: str | os.PathLike | None = None) -> dict:
    """The layout as the TOML table ``load_layout`` reads; the robot file's path relative to
    ``relative_to`` (a directory) where the two share a folder below the file system's root
    (a project's results/ and layouts/), else absolute (a file written to /tmp naming a robot
    in the installed package: ../../usr/lib/... would break as soon as the file moved)."""
    mjcf = Path(layout.mjcf)
    if relative_to is not None:
        here = Path(relative_to).resolve()
        try:
            shared = Path(os.path.commonpath([mjcf.resolve(), here]))
            if shared != Path(shared.anchor):
                mjcf = Path(os.path.relpath(mjcf, here))
        except ValueError:  # another drive (Windows): keep it absolute
            pass
    c = layout.conveyor
    robot: dict[str, Any] = {layout.robot_format: mjcf.as_posix()}
    if layout.xacro_args:
        robot["xacro_args"] = dict(layout.xacro_args)
    if layout.tcp is not None:
        body, pos, quat = layout.tcp
        robot["tcp"] = {"body": body, "pos": [float(x) for x in pos], "quat": [float(x) for x in quat]}
    else:
        robot["site"] = layout.site
    robot["task"] = list(layout.task)
    if layout.payload is not None:
        mass, com, inertia = layout.payload
        robot["payload"] = {"mass": float(mass), "com": [float(x) for x in com], "inertia": [float(x) for x in inertia]}
    if c.path == "arc":
        conveyor: dict[str, Any] = {
            "path": "arc",
            "centre": [float(x) for x in c.centre],
            "axis": [float(x) for x in c.axis],
            "start": [float(x) for x in c.start],
            "radius": float(c.radius),
            "speed": float(c.speed),
        }
        if _robot.holds_rotation(layout.task):  # else it would change nothing: load_layout refuses it
            conveyor["tool_turns"] = bool(c.tool_turns)
    else:
        conveyor = {
            "origin": [float(x) for x in c.origin],
            "direction": [float(x) for x in c.direction],
            "normal": [float(x) for x in c.normal],
            "offset": float(c.offset),
            "speed": float(c.speed),
        }
    if c.orientation is not None:
        conveyor["orientation"] = [float(x) for x in c.orientation]
    data: dict[str, Any] = {"name": layout.name}
    if layout.description:
        data["description"] = layout.description
    data |= {
        "robot": robot,
        # The limits the layout gave; those taken from the robot file stay there.
        "limits": {k: [float(x) for x in getattr(layout, k)] for k in ("velocity", "acceleration", "torque") if _from_layout(layout, k)},
        "conveyor": conveyor,
    }
    if layout.seed is not None:
        data["ik"] = {"seed": [float(x) for x in layout.seed]}
    return data


def _from_layout(layout: Layout, key: str) -> bool:
    src = dict(layout.limit_sources).get(key)
    return src is None or all(x == "layout" for x in src)


def save_layout(layout: Layout, path: str | os.PathLike) -> Path:
    """Write ``layout`` as a TOML file that ``load_layout`` reads back to an equal layout.

    Floats are written with repr (shortest round-trip form), so every number is exact; the robot
    file's path is written relative to the file's directory where they share a folder below the
    file system's root, else absolute. The file is replaced atomically.
    """
    import tomli_w

    from dtl_jax import _io

    path = Path(path)
    text = tomli_w.dumps(layout_dict(layout, relative_to=path.parent.resolve() if path.parent.exists() else None))
    return _io.atomic_write(path, lambda f: f.write(text.encode("utf-8")))


# ---------------------------------------------------------------------------------------------
# The bundled layouts: package data (``dtl_jax/layouts``, the repository's ``layouts/``).


def _bundled_dir() -> Path:
    res = importlib.resources.files("dtl_jax") / "layouts"
    # An installed package is a folder on disk (MuJoCo reads the MJCF by path), not a zip.
    return Path(os.fspath(res))


def bundled_layouts() -> dict[str, Path]:
    """The layouts that ship with dtl_jax: name (file stem, e.g. ``"paper_2link"``) -> TOML path."""
    return {p.stem: p for p in sorted(_bundled_dir().glob("*.toml"))}


def bundled_layout(name: str) -> Path:
    """The path of a bundled layout, by name (``"paper_2link"``; ``"paper_2link.toml"`` too).

    Raises:
        LayoutError: no bundled layout has that name (the message lists them).
    """
    known = bundled_layouts()
    stem = name[:-5] if name.endswith(".toml") else name
    if stem not in known:
        raise LayoutError("bundled layouts", name, f"no such layout; bundled: {', '.join(known)}")
    return known[stem]


def resolve_layout_path(path: str | os.PathLike) -> tuple[Path, bool]:
    """``path`` if it exists, else the bundled layout it names: a bare name (``paper_2link``) or
    ``layouts/NAME.toml`` (the README's commands, run outside the source tree). Returns the path
    and whether it is the bundled one; a path that is neither comes back as it is (reading it
    then reports it missing)."""
    p = Path(path)
    if p.exists():
        return p, False
    # Only what a user types for a bundled layout: an absolute path or one into another folder
    # called layouts is a file of their own that is missing, not a bundled layout's name.
    bare = not p.is_absolute() and p.parent in (Path("."), Path("layouts"))
    if bare and (p.suffix in ("", ".toml")) and p.stem in bundled_layouts():
        return bundled_layouts()[p.stem], True
    return p, False


def copy_bundled_layout(name: str, dest: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Copy a bundled layout and the robot file it names into ``dest`` (made if missing), keeping
    their relative paths, for editing. Returns the copied TOML's path.

    Raises:
        LayoutError: unknown name, or a file exists in ``dest`` (and ``overwrite`` is False).
    """
    src = bundled_layout(name)
    lay = load_layout(src)
    dest = Path(dest)
    files = [(src, dest / src.name), (lay.mjcf, dest / lay.mjcf.relative_to(src.resolve().parent))]
    for _, dst in files:  # every check before the first copy: never half a layout
        if dst.is_dir():
            raise LayoutError(dst, "file", "is a directory; choose another folder")
        if not overwrite and dst.exists():
            raise LayoutError(dst, "file", "exists already; choose another folder, or overwrite it (dtl-jax layouts copy --force)")
        blocker = next((a for a in dst.parents if a.exists()), None)
        if blocker is not None and not blocker.is_dir():
            raise LayoutError(blocker, "file", f"is a file, where the folder for {dst.name} must be; choose another folder")
    for s, dst in files:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(s, dst)
    return dest / src.name
