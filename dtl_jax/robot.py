"""MJCF robot -> model: forward kinematics, site Jacobian and rigid-body dynamics.

Two backends give the same numbers (:data:`BACKENDS`): :mod:`dtl_jax.chain` (the default) and MJX.

Everything here is written for one configuration; callers ``vmap`` at the edge. The
:class:`Robot` is static structure (hashed by identity): jitted functions take it as a static
argument, so a new conveyor or joint value never recompiles, a new robot does.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import os
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from dtl_jax import chain as _chain, linalg, robotfile
from dtl_jax import _mjx

#: Task coordinate names, in the order of the stacked site Jacobian ``[jacp; jacr]``.
TASK_COORDS = ("x", "y", "z", "rx", "ry", "rz")

#: Where kinematics and dynamics come from: ``"chain"`` (:mod:`dtl_jax.chain`, straight-line jnp
#: code for hinge/slide trees: 3-10x faster per point on CPU) or ``"mjx"`` (MJX's general
#: pipeline). Both agree with MuJoCo C to rounding (the tests hold each to it).
BACKENDS = ("chain", "mjx")

def holds_rotation(task) -> bool:
    """Whether the task coordinate names ``task`` hold a rotation (rx, ry or rz)."""
    return any(TASK_COORDS.index(t) >= 3 for t in task)


_SUPPORTED_JOINTS = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A non-redundant serial arm loaded from MJCF (static structure; hashed by identity).

    Attributes:
        mjcf: path of the MJCF file.
        mj_model: the MuJoCo C model (float64, for reference computations).
        float_dtype: the JAX default float dtype when it was built: the dtype of its arrays.
        site: name of the end-effector site.
        site_id: MuJoCo id of that site.
        site_body: id of the body the site is attached to.
        task_rows: rows of ``[jacp; jacr]`` (0..5 for x y z rx ry rz) held on the line.
        joint_names: MJCF joint names, in joint order.
        hinge: (n,) bool, True for hinge joints (angles wrap by 2 pi).
        q_lower: (n,) lower joint range [rad or m]; -inf where the joint is unlimited.
        q_upper: (n,) upper joint range; +inf where unlimited.
        reach: upper bound [m] on the distance between the first joint anchor and the site (the
            chain's length: consecutive joint anchors, then the site, plus slide travel; where
            every joint axis is parallel, the plane's and the axis's parts as a right triangle).
        base: (3,) world position [m] of the first joint's anchor at qpos0.
        backend: ``"chain"`` or ``"mjx"`` (:data:`BACKENDS`).
        fmt: the robot file's format, ``"mjcf"`` or ``"urdf"`` (xacro expanded).
        file_velocity, file_torque: (n,) the joint limits the robot file states (nan where none).
        file_limit_sources: (velocity, torque) per joint, where each came from ("" for none).
        chain: the tree as :mod:`dtl_jax.chain` uses it.
        site_frame: (chain body index, pos (3,) [m], rotation (3, 3)) of the site in its body.
        files: every file the model was read from (the robot file, MJCF includes and meshes,
            xacro includes), absolute; file_stamps: their ``robotfile.file_stamps`` when read.
    """

    mjcf: Path
    mj_model: mujoco.MjModel
    float_dtype: np.dtype
    site: str
    site_id: int
    site_body: int
    task_rows: tuple[int, ...]
    joint_names: tuple[str, ...]
    hinge: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    reach: float
    base: np.ndarray
    backend: str = "chain"
    fmt: str = "mjcf"
    file_velocity: np.ndarray | None = None
    file_torque: np.ndarray | None = None
    file_limit_sources: tuple = ((), ())
    chain: _chain.Chain | None = None
    site_frame: tuple | None = None
    files: tuple = ()
    file_stamps: tuple = ()

    @property
    def n(self) -> int:
        """Number of joints (= number of task coordinates)."""
        return len(self.joint_names)

    @property
    def has_rotation(self) -> bool:
        """Whether any rotation coordinate (rx, ry, rz) is held on the line."""
        return holds_rotation(self.task)

    @property
    def task(self) -> list[str]:
        """The held task coordinate names (x y z rx ry rz), in ``task_rows`` order."""
        return [TASK_COORDS[r] for r in self.task_rows]

    @property
    def dtype(self):
        return self.float_dtype

    @functools.cached_property
    def model(self):
        """The MJX model in ``float_dtype`` (made, and MJX imported, on first use: only the
        ``"mjx"`` backend needs it)."""
        # Concrete arrays even when first asked for inside a trace (a cached tracer would leak).
        with jax.ensure_compile_time_eval():
            model = _mjx.mjx().put_model(self.mj_model)
            return jax.tree_util.tree_map(lambda x: x.astype(self.float_dtype) if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.floating) else x, model)

    @functools.cached_property
    def default_seed(self) -> np.ndarray:
        """(n,) the IK seed [rad or m] of a layout without ``ik.seed``: the middle of the joint
        ranges (0 for an unlimited hinge) where the task Jacobian is regular there, else the
        first of it moved by each of ``SEED_STEPS`` (fractions of every joint's half-range, pi
        for an unlimited hinge, all joints at once) where it is (``SEED_RCOND``; the best of
        them if none is)."""
        return _default_seed(self.mj_model, self.site_id, self.task_rows, self.q_lower, self.q_upper, self.hinge)

    @functools.cached_property
    def base_axis(self) -> np.ndarray:
        """(3,) world axis of the first joint when it is a hinge (fixed: no joint moves it), else
        zeros. The homotopies from the seed go round it (``ik.home_state``)."""
        m = self.mj_model
        joints = _chain_joints(m, self.site_id)
        if not joints or m.jnt_type[joints[0]] != mujoco.mjtJoint.mjJNT_HINGE:
            return np.zeros(3)
        jnt = joints[0]
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        return d.xaxis[jnt].copy()

    @functools.cached_property
    def fixed_slabs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(U (k, 3), lo (k,), hi (k,)): world unit vectors u along which the joints (next to) do not
        move the site, with the slab [lo, hi] [m] of u . p over ``RANK_SAMPLES`` random
        configurations: the normal of a planar arm's plane and its height (k = 1; lo = hi to
        rounding for an exactly planar arm, a few um apart for a vendor file's rounded axes), none
        (k = 0) for an arm that moves the site in 3-D. A direction counts when its sampled spread
        hi - lo is at most ``FIXED_SPREAD`` x max(1, reach)."""
        P = np.array([p for p, _ in _sampled_site_poses(self.mj_model, self.site_id, self.q_lower, self.q_upper, self.reach)])
        _, _, vt = np.linalg.svd(P - P.mean(axis=0))
        X = P @ vt.T
        keep = np.ptp(X, axis=0) <= FIXED_SPREAD * max(1.0, self.reach)
        U = _signed(vt[keep])
        X = P @ U.T
        return U, X.min(axis=0) if len(U) else np.zeros(0), X.max(axis=0) if len(U) else np.zeros(0)

    @functools.cached_property
    def fixed_tool_cones(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(U (k, 3), W (k, 3), dev (k,)): world unit vectors u that the site frame sees (next to)
        the same in every configuration, R(q)^T u ~ w (at ``RANK_SAMPLES`` random ones): no joint
        turns the tool's axis w away from u by more than dev = max |R(q) w - u| [1] over the
        samples (0 to rounding for an exact SCARA; ~1e-5 for a vendor file's rounded axis). A
        direction counts when the sampled R(q)^T u differ by at most ``FIXED_SPREAD``. A SCARA's or
        a planar arm's: u = z (k = 1); an arm of slides only: every u (k = 3); a 6-axis arm: none."""
        Rs = [R for _, R in _sampled_site_poses(self.mj_model, self.site_id, self.q_lower, self.q_upper, self.reach)]
        _, _, vt = np.linalg.svd(np.vstack([R.T - Rs[0].T for R in Rs[1:]]))
        Ws = np.array([vt @ R for R in Rs])  # (samples, 3 candidates u, 3): rows (R^T u)^T = u^T R
        spread = np.max(np.linalg.norm(Ws - Ws[:1], axis=2), axis=0)
        U = _signed(vt[spread <= FIXED_SPREAD])
        W = np.mean([U @ R for R in Rs], axis=0).reshape(len(U), 3)
        W = W / np.linalg.norm(W, axis=1, keepdims=True) if len(U) else W
        dev = np.array([max(float(np.linalg.norm(R @ w - u)) for R in Rs) for u, w in zip(U, W)])
        return U, W, dev

    @functools.cached_property
    def _fingerprint(self) -> str:
        import hashlib

        buf = np.zeros(mujoco.mj_sizeModel(self.mj_model), np.uint8)
        mujoco.mj_saveModel(self.mj_model, None, buf)
        h = hashlib.sha256(buf.tobytes())
        h.update(f"{self.site} {self.task_rows} {np.dtype(self.dtype)} {self.backend}".encode())
        return h.hexdigest()

    def cache_fingerprint(self) -> str:
        """A hash of everything a traced program takes from this robot (the compiled MuJoCo
        model's MJB bytes, the site, the task, the dtype and the backend): the program cache's
        key part."""
        return self._fingerprint


class RobotLoadError(ValueError):
    """The MJCF cannot be used as a non-redundant arm (message says why)."""


def load_mj_model(mjcf: str | os.PathLike) -> mujoco.MjModel:
    """Load an MJCF file with MuJoCo's compiler (raises ``ValueError`` with MuJoCo's message)."""
    return mujoco.MjModel.from_xml_path(str(mjcf))


def _chain_joints(m: mujoco.MjModel, site_id: int) -> list[int]:
    """The joints from the world to the site's body, root first."""
    body = int(m.site_bodyid[site_id])
    chain = []
    while body > 0:
        chain.append(body)
        body = int(m.body_parentid[body])
    return [j for b in reversed(chain) for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])]


#: Joint axes this close to parallel (|a x b| of unit axes) make a chain whose reach bound
#: separates the plane of the turns from the axis (``_reach``).
PARALLEL_AXES_TOL = 1e-12


def _reach(m: mujoco.MjModel, site_id: int) -> tuple[float, np.ndarray]:
    """A reach bound [m] and the first joint's anchor (3,) [m]: the distance from the anchor to
    the site is at most the sum of the distances between consecutive joint anchors along the
    chain, then to the site, at qpos0, plus the slides' travel. A hinge turns the rest of the
    chain about its own anchor, so the distance from it to the next anchor (fixed in the frame
    it turns) never changes; a slide changes it by at most its travel (every slide has a range:
    :func:`build_robot` refuses one without, whose reach would be unbounded). Where every axis
    is parallel, the smaller of that and the parallel-axis bound below."""
    joints = _chain_joints(m, site_id)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    points = [d.xanchor[j] for j in joints] + [d.site_xpos[site_id]]
    base = points[0].copy()
    segments = np.diff(np.asarray(points), axis=0)
    slides = [j for j in joints if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE]
    ranges = [m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf) for j in slides]
    total = float(np.linalg.norm(segments, axis=1).sum()) + float(sum(max(abs(lo), abs(hi)) for lo, hi in ranges))
    axes = np.asarray([d.xaxis[j] for j in joints])  # (build_robot: every joint a hinge or a slide)
    axis = axes[0] / np.linalg.norm(axes[0])
    if np.all(np.linalg.norm(np.cross(axes, axis), axis=1) < PARALLEL_AXES_TOL):
        # Every axis parallel (a SCARA): hinges turn the segments about it, keeping each one's
        # component along it and the length of the rest; slides add to the component along it.
        # |sum| <= sqrt((sum of the turning parts)^2 + (largest |component along|)^2), where the
        # bound above adds the slides' travel to the plane's lengths (the SCARA's 0.81 m
        # against 0.636 m).
        along = segments @ axis
        across = float(np.linalg.norm(segments - np.outer(along, axis), axis=1).sum())
        # Each slide's reach along ``axis`` from its reference position (qpos0).
        moves = [(np.array([lo, hi]) - m.qpos0[m.jnt_qposadr[j]]) * np.sign(d.xaxis[j] @ axis) for j, (lo, hi) in zip(slides, ranges)]
        low = float(along.sum() + sum(min(a, b) for a, b in moves))
        high = float(along.sum() + sum(max(a, b) for a, b in moves))
        total = min(total, float(np.hypot(across, max(abs(low), abs(high)))))
    return total, base


def _add_payload(spec: mujoco.MjSpec, m: mujoco.MjModel, site_id: int, payload) -> None:
    """A rigid payload body welded to the site's body at the site.

    ``payload`` is (mass [kg], com (3,) [m] in the site frame, inertia (3,) [kg m^2], the diagonal
    inertia about the com in the site frame).
    """
    mass, com, inertia = payload
    site = spec.site(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, site_id))
    # Compiled site pose relative to its body (any <frame> already resolved).
    site.parent.add_body(
        name="dtl_jax_payload", pos=m.site_pos[site_id].tolist(), quat=m.site_quat[site_id].tolist(),
        mass=float(mass), ipos=list(com), inertia=list(inertia),
    )


#: Compiled model arrays that must hold finite numbers: (array, element kind, its MJCF
#: attribute). MuJoCo reads "nan" and "inf" in a file with a warning only, and drops a joint
#: range with a NaN bound (the joint would be silently unlimited).
_FINITE_ARRAYS = (
    ("body_pos", "body", "pos"), ("body_quat", "body", "quat (or euler, axisangle)"),
    ("body_ipos", "body", "inertial pos"), ("body_iquat", "body", "inertial quat"),
    ("body_mass", "body", "mass"), ("body_inertia", "body", "inertia"),
    ("jnt_pos", "joint", "pos"), ("jnt_axis", "joint", "axis"), ("qpos0", "joint", "ref"),
    ("qpos_spring", "joint", "springref"), ("jnt_stiffness", "joint", "stiffness"),
    ("dof_armature", "joint", "armature"), ("dof_damping", "joint", "damping"),
    ("dof_frictionloss", "joint", "frictionloss"),
    ("site_pos", "site", "pos"), ("site_quat", "site", "quat (or euler, axisangle)"),
)


def _nonfinite_value(m: mujoco.MjModel) -> str | None:
    """The first NaN or infinity among the compiled model's numbers that dtl_jax uses, as a
    message naming the element and attribute (None if there is none). A joint range may be
    infinite (no bound on that side), never NaN."""
    kinds = {"body": mujoco.mjtObj.mjOBJ_BODY, "joint": mujoco.mjtObj.mjOBJ_JOINT, "site": mujoco.mjtObj.mjOBJ_SITE}
    checks = [(np.asarray(getattr(m, a)), k, attr) for a, k, attr in _FINITE_ARRAYS]
    checks.append((np.asarray(m.jnt_range), "joint", "range"))
    for values, kind, attr in checks:
        flat = values.reshape(values.shape[0], -1)
        bad = np.isnan(flat) if attr == "range" else ~np.isfinite(flat)
        rows = np.flatnonzero(bad.any(axis=1))
        if len(rows):
            i = int(rows[0])
            if attr in ("armature", "damping", "frictionloss"):  # per dof: its joint names it
                i = int(m.dof_jntid[i])
            name = mujoco.mj_id2name(m, kinds[kind], i) or f"{kind} {i}"
            got = np.asarray(values[rows[0]]).tolist()
            return f"{kind} {name!r}: {attr} is {got}; expected finite numbers" + (" (a range may be infinite on a side, never NaN)" if attr == "range" else "")
    if not np.all(np.isfinite(m.opt.gravity)):
        return f"<option gravity> is {m.opt.gravity.tolist()}; expected finite numbers"
    return None


def build_robot(path: str | os.PathLike, site: str | None, task: tuple[str, ...], payload=None, backend: str = "chain", *,
                fmt: str = "mjcf", tcp: tuple | None = None, xacro_args: tuple = ()) -> Robot:
    """Build a :class:`Robot` (uncached; use :func:`get_robot`).

    Args:
        path: the robot file: MJCF, or URDF (``fmt="urdf"``; ``.xacro`` files are expanded).
        site: end-effector site name (MJCF), or None with ``tcp``.
        task: held task coordinates, one per joint.
        payload: optional (mass, com (3,), inertia (3,)) rigidly attached at the site (site frame).
        backend: ``"chain"`` (default) or ``"mjx"``: see :data:`BACKENDS`.
        fmt: ``"mjcf"`` or ``"urdf"``.
        tcp: (body or URDF link name, pos (3,) [m], quat (4,) w x y z) in that body's frame: the
            end effector as a site made there (instead of ``site``).
        xacro_args: ((name, value), ...) for a ``.xacro`` file.

    Raises:
        RobotLoadError: the file does not load, the site or tcp body is unknown or fixed to the
            world, a joint is not a hinge or slide, a slide has no range, or the task does not
            have one coordinate per joint.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, not {backend!r}")
    files: list = []
    try:
        spec, file_limits, notes = robotfile.read_spec(path, fmt, xacro_args, files)
        files = tuple(dict.fromkeys(files))
        stamps = robotfile.file_stamps(files)  # as read (a file written while this compiles gives a new robot next time)
        if tcp is not None:
            robotfile.add_tcp(spec, *tcp)
            site = robotfile.TCP_SITE
    except robotfile.RobotFileError as exc:
        raise RobotLoadError(str(exc)) from None
    for b in spec.bodies:  # a NaN here reads as "not given" (MuJoCo's own marker), so it is looked for before compiling
        if b.explicitinertial and not np.all(np.isfinite(b.ipos)):
            raise RobotLoadError(f"body {b.name!r}: inertial pos is {np.asarray(b.ipos).tolist()}; expected finite numbers")
    try:
        m = spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError with its compiler message
        msg = f"MuJoCo could not load it: {robotfile._one_line(exc)}"
        raise RobotLoadError(robotfile.urdf_message(msg) if fmt == "urdf" else msg) from None
    site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(m.nsite)]
        hint = " (a URDF has none: give tcp = { body = ... })" if fmt == "urdf" else ""
        raise RobotLoadError(f"unknown site {site!r}; the file has sites {names}{hint}")
    # A site on the world body, or on a body welded to it (no joint above), never moves.
    body = int(m.site_bodyid[site_id])
    if int(m.body_weldid[body]) == 0:
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"
        raise RobotLoadError(f"end effector on body {name!r}, which is fixed to the world: it must be on a moving body (one with a joint above it)")
    if payload is not None:
        try:
            _add_payload(spec, m, site_id, payload)
            m = spec.compile()
        except Exception as exc:
            raise RobotLoadError(f"MuJoCo could not add the payload: {robotfile._one_line(exc)}") from None
    msg = _nonfinite_value(m)
    if msg is not None:
        raise RobotLoadError(msg)
    if fmt == "mjcf":
        file_limits = robotfile.mjcf_limits(m)
    bad = [j for j in range(m.njnt) if int(m.jnt_type[j]) not in _SUPPORTED_JOINTS]
    if bad or m.nq != m.nv:
        raise RobotLoadError("every joint must be a hinge or a slide (no free or ball joints)")
    if len(task) != m.njnt:
        raise RobotLoadError(f"task has {len(task)} coordinates but the robot has {m.njnt} joints {[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]}")
    # Only now: a Menagerie arm with a gripper hears first that its joints outnumber the task
    # (whose fix, dropping the gripper, drops the gripper's <equality> too).
    coupling = _coupling_error(m)
    if coupling is not None:
        raise RobotLoadError(coupling)
    names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(m.njnt))
    unlimited = {js.name for js in spec.joints if js.limited == mujoco.mjtLimited.mjLIMITED_FALSE}
    for j in range(m.njnt):
        lo, hi = m.jnt_range[j]
        if names[j] in unlimited:
            continue
        unit = "rad" if int(m.jnt_type[j]) == mujoco.mjtJoint.mjJNT_HINGE else "m"
        if lo > hi:  # MuJoCo takes such a range (limited="auto") as no range at all
            raise RobotLoadError(f"joint {names[j]!r}: its range [{lo:.6g}, {hi:.6g}] {unit} is inverted (lower > upper), which MuJoCo would read as no range at all; allowed: lower < upper, or no range for an unlimited joint")
        # range="1 1" (or limited="true" with lower = upper): MuJoCo ignores the limit and the joint
        # is unlimited. (range="0 0" without limited="true" is MuJoCo's own "no range": left alone.)
        if lo == hi and (lo != 0.0 or m.jnt_limited[j]):
            raise RobotLoadError(f"joint {names[j]!r}: its range [{lo:.6g}, {hi:.6g}] {unit} cannot move: lower = upper (MuJoCo would read it as no range at "
                                 "all, an unlimited joint); allowed: lower < upper, or no range for an unlimited joint (a locked joint: leave it out)")
    limited = m.jnt_limited.astype(bool)
    for j in range(m.njnt):
        if int(m.jnt_type[j]) == mujoco.mjtJoint.mjJNT_SLIDE and not limited[j]:
            where = "<limit lower upper> on the prismatic joint" if fmt == "urdf" else 'range="lower upper" on the joint'
            raise RobotLoadError(f"slide joint {names[j]!r} has no range: its travel bounds the workspace (the reach, and the search for the lines "
                                 f"over the belt, would be unbounded); give {where}, in m")
    lower = np.where(limited, m.jnt_range[:, 0], -np.inf)
    upper = np.where(limited, m.jnt_range[:, 1], np.inf)
    reach, base = _reach(m, site_id)
    rank_error = _task_rank_error(m, int(site_id), task, lower, upper, reach)
    if rank_error is not None:
        raise RobotLoadError(rank_error)
    fv, ft, sv, st = robotfile.limits_by_joint(file_limits, names)
    for note in notes:  # only now: a file that fails to load says only why
        warnings.warn(note, robotfile.GeometryWarning, stacklevel=2)
    return Robot(
        mjcf=Path(path),
        mj_model=m,
        float_dtype=np.dtype(jnp.result_type(float)),
        site=site,
        site_id=int(site_id),
        site_body=int(m.site_bodyid[site_id]),
        task_rows=tuple(TASK_COORDS.index(t) for t in task),
        joint_names=names,
        hinge=np.array([m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(m.njnt)]),
        q_lower=lower,
        q_upper=upper,
        reach=reach,
        base=base,
        backend=backend,
        fmt=fmt,
        file_velocity=fv,
        file_torque=ft,
        file_limit_sources=(sv, st),
        chain=_chain.from_mj_model(m),
        site_frame=_chain.site_frame(m, site_id),
        files=files,
        file_stamps=stamps,
    )


def _coupling_error(m: mujoco.MjModel) -> str | None:
    """What is wrong where the model couples joints (None if nothing): an active ``<equality>``
    (joint, connect, weld, tendon...; a URDF ``<mimic>`` becomes a joint equality) or a tendon
    with a range. dtl_jax computes the free serial arm, so its numbers would ignore them."""
    for e in range(m.neq):
        if not m.eq_active0[e]:
            continue  # inactive: MuJoCo ignores it too
        kind = mujoco.mjtEq(int(m.eq_type[e])).name.removeprefix("mjEQ_").lower()
        objtype = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "tendon": mujoco.mjtObj.mjOBJ_TENDON}.get(kind, mujoco.mjtObj(int(m.eq_objtype[e])))
        objs = [mujoco.mj_id2name(m, objtype, int(i)) or f"#{int(i)}" for i in (m.eq_obj1id[e], m.eq_obj2id[e]) if i >= 0]
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e)
        label = f"<equality><{kind}{f' name={name!r}' if name else ''}> on {', '.join(repr(o) for o in objs) or 'the world'}"
        return (f"{label} constrains the arm, which dtl_jax does not model (it would compute the arm without it); allowed: no active "
                "<equality> (remove it, or active=\"false\")")
    for t in range(m.ntendon):
        if m.tendon_limited[t]:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, t) or f"#{t}"
            return (f"<tendon> {name!r} has a range, which couples the joints it spans; dtl_jax does not model it (it would compute the "
                    "arm without it); allowed: tendons without a range")
    return None


#: Configurations sampled by ``_task_rank_error``, and the singular-value ratio below which the
#: task Jacobian counts as singular at one (far below any regular pose's: a wrist or elbow
#: singularity is a measure-zero set that random samples miss).
RANK_SAMPLES = 16
RANK_RCOND = 1e-8


def _sampled_configurations(m: mujoco.MjModel, lower: np.ndarray, upper: np.ndarray, reach: float):
    """``mujoco.MjData`` after ``mj_kinematics`` at ``RANK_SAMPLES`` random configurations in the
    ranges (seed 0; +-pi for an unlimited hinge, +-reach for an unlimited slide), one at a time
    (the same data object, overwritten): the one sampler of ``_sampled_jacobians`` and
    ``_sampled_site_poses``, so they see the same configurations."""
    rng = np.random.default_rng(0)
    d = mujoco.MjData(m)
    hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    span = np.where(hinge, np.pi, reach if np.isfinite(reach) else 1.0)
    lo = np.where(np.isfinite(lower), lower, -span)
    hi = np.where(np.isfinite(upper), upper, span)
    for _ in range(RANK_SAMPLES):
        d.qpos[:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(m, d)
        yield d


def _sampled_jacobians(m: mujoco.MjModel, site_id: int, lower: np.ndarray, upper: np.ndarray, reach: float):
    """(6, n) site Jacobians ``[jacp; jacr]`` (MuJoCo C's ``mj_jacSite``) at the
    ``_sampled_configurations``, one at a time."""
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for d in _sampled_configurations(m, lower, upper, reach):
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, site_id)
        yield np.vstack([jacp, jacr])


#: The default IK seed's least regularity: sigma_min / sigma_max of the held rows of MuJoCo C's
#: ``mj_jacSite``. The middle of symmetric ranges is often a stretched arm (a SCARA, a planar
#: 3R, a UR5e at zero), where the walk's first step bent the elbow whichever way round-off sent
#: it: the SCARA's line 0.2 m out read the mirror image of its GTL with the seed J2 > 0.
SEED_RCOND = 1e-3
#: Steps from the middle of the ranges tried in turn for the default seed, as fractions of each
#: joint's half-range (all joints together: 0.25 bends a SCARA's elbow to J2 > 0).
SEED_STEPS = (0.25, 0.5, -0.25, -0.5)


def _default_seed(m: mujoco.MjModel, site_id: int, rows, lower: np.ndarray, upper: np.ndarray, hinge: np.ndarray) -> np.ndarray:
    """:attr:`Robot.default_seed`."""
    fin = np.isfinite(lower) & np.isfinite(upper)
    # Masked before adding: -inf + inf would warn (a continuous URDF joint has no range).
    mid = np.where(fin, 0.5 * (np.where(fin, lower, 0.0) + np.where(fin, upper, 0.0)), 0.0)
    half = np.where(fin, 0.5 * (np.where(fin, upper, 0.0) - np.where(fin, lower, 0.0)), np.where(hinge, np.pi, 0.0))
    d = mujoco.MjData(m)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    best, best_rc = mid, -1.0
    for f in (0.0, *SEED_STEPS):
        q = mid + f * half
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, site_id)
        sv = np.linalg.svd(np.vstack([jacp, jacr])[list(rows)], compute_uv=False)
        rc = float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0
        if rc >= SEED_RCOND:
            return q
        if rc > best_rc:
            best, best_rc = q, rc
    return best


#: What counts as "the same at every sampled configuration" for ``Robot.fixed_slabs`` (the
#: sampled spread of u . p, in m times max(1, reach)) and ``Robot.fixed_tool_cones`` (of R^T u, 1):
#: random configurations over the joint ranges move the site by a sizeable fraction of the reach
#: along every direction that a joint really moves it in (and turn a really turned axis by
#: radians), while a vendor file's rounded axis (URDF rpy="1.5708 0 0" is 3.7e-6 rad off; printed
#: to 3-4 digits, up to ~1e-4 rad) moves it by only reach x that angle. 1e-3 sits between the two:
#: a 1 mm per m of reach (a 1 mrad tilt) spread is a plane that the file meant, and is kept as
#: the slab it is (the checks allow the whole slab, so nothing the arm reaches is refused).
FIXED_SPREAD = 1e-3


def _signed(U: np.ndarray) -> np.ndarray:
    """Rows of U, each with its largest component positive (z, not -z), without -0.0."""
    s = np.sign(U[np.arange(len(U)), np.argmax(np.abs(U), axis=1)]) if len(U) else np.ones(0)
    return U * s[:, None] + 0.0


def _sampled_site_poses(m: mujoco.MjModel, site_id: int, lower: np.ndarray, upper: np.ndarray, reach: float):
    """(position (3,) [m], rotation (3, 3)) of the site at the ``_sampled_configurations`` (those
    of ``_sampled_jacobians``)."""
    for d in _sampled_configurations(m, lower, upper, reach):
        yield d.site_xpos[site_id].copy(), d.site_xmat[site_id].reshape(3, 3).copy()


def follows_motion(robot: "Robot", v) -> bool:
    """Whether the tool, moved along ``v`` (3,) [1] in the held position coordinates (at fixed
    held orientation), also moves along v in the unheld ones, at some of ``RANK_SAMPLES``
    random configurations (to 1e-6): true where v has no unheld components, and for motion in
    the plane of a planar arm whatever that plane; false where the arm cannot follow v's unheld
    part (a planar arm in x, y and a belt along z; task y, rz and a belt along x)."""
    v = np.asarray(v, float)
    free = [i for i in range(3) if i not in robot.task_rows]
    if not free or np.all(np.abs(v[free]) <= 1e-6):
        return True
    rows = list(robot.task_rows)
    rhs = np.array([v[r] if r < 3 else 0.0 for r in rows])
    lower, upper = np.asarray(robot.q_lower, float), np.asarray(robot.q_upper, float)
    for J6 in _sampled_jacobians(robot.mj_model, robot.site_id, lower, upper, robot.reach):
        f = np.linalg.lstsq(J6[rows], rhs, rcond=None)[0]  # the joint rates that track v's held part
        if np.linalg.norm(J6[:3] @ f - v) <= 1e-6:
            return True
    return False


def _task_rank_error(m: mujoco.MjModel, site_id: int, task, lower: np.ndarray, upper: np.ndarray, reach: float) -> str | None:
    """What is wrong where the joints cannot move the held coordinates independently anywhere
    (the task Jacobian singular at every one of ``RANK_SAMPLES`` random configurations in the
    ranges, by MuJoCo C's ``mj_jacSite``): such a task (say x and z for an arm moving in x, y)
    has no GTL at all, every point "singular". None if the task is fine."""
    rows = [TASK_COORDS.index(t) for t in task]
    best = 0.0
    for J6 in _sampled_jacobians(m, site_id, lower, upper, reach):
        sv = np.linalg.svd(J6[rows], compute_uv=False)
        best = max(best, float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0)
        if best > RANK_RCOND:
            return None
    return (f"task {list(task)}: the joints cannot move these coordinates independently anywhere (the task Jacobian is singular at all "
            f"{RANK_SAMPLES} sampled configurations), so no point could be tracked; hold the coordinates the arm moves (a planar arm in "
            "the x-y plane: x and y, with rz where it has a third joint)")


#: Robots kept by :func:`get_robot` (the least recently used goes first).
ROBOT_CACHE_SIZE = 32
_robots: "collections.OrderedDict[tuple, Robot]" = collections.OrderedDict()


def get_robot(path: str | os.PathLike, site: str | None, task: tuple[str, ...], payload=None, backend: str = "chain", *,
              fmt: str = "mjcf", tcp: tuple | None = None, xacro_args: tuple = ()) -> Robot:
    """The cached :class:`Robot` for this file, site (or tcp), task, payload and backend, in the
    current JAX float dtype (arguments as :func:`build_robot`'s). Built again where any file it
    was read from (``Robot.files``: an ``<include>``d MJCF file or a mesh, a xacro include) has
    changed since (its size, mtime or inode), so that an edit in the same session is seen."""
    p = Path(path).resolve()
    key = (str(p), site, tuple(task), payload, bool(jax.config.jax_enable_x64), backend, fmt, tcp, tuple(xacro_args))
    robot = _robots.get(key)
    if robot is not None and robotfile.file_stamps(robot.files) == robot.file_stamps:
        _robots.move_to_end(key)
        return robot
    robot = build_robot(str(p), site, tuple(task), payload, backend, fmt=fmt, tcp=tcp, xacro_args=tuple(xacro_args))
    _robots[key] = robot
    _robots.move_to_end(key)
    while len(_robots) > ROBOT_CACHE_SIZE:
        _robots.popitem(last=False)
    return robot


# ----------------------------------------------------------------------------------------------
# One configuration at a time.
#
# The public functions below are jitted with the robot static. Not for dispatch (callers jit and
# vmap at the edge; a nested jit is inlined by XLA) but as a trace cache: a search program calls
# them at dozens of places under vmap and jvp, and MJX's kinematics costs about a second of
# Python to trace each time. A jitted function is traced once per robot and argument shape, and
# its transformed (batched, differentiated) jaxprs are cached too.
_traced_once = functools.partial(jax.jit, static_argnums=0)


def _q(robot: Robot, q: jax.Array) -> jax.Array:
    return jnp.asarray(q).astype(robot.dtype)


def _data(robot: Robot, q: jax.Array, qd: jax.Array | None = None):
    d = _mjx.mjx().make_data(robot.model)
    d = d.replace(qpos=q.astype(robot.dtype))
    if qd is not None:
        d = d.replace(qvel=qd.astype(robot.dtype))
    return d


def kinematics(robot: Robot, q: jax.Array):
    """MJX forward kinematics at q ((n,) in rad or m), with ``com_pos`` (cdof, which ``mjx.jac`` reads)."""
    mjx = _mjx.mjx()
    d = mjx.kinematics(robot.model, _data(robot, q))
    return mjx.com_pos(robot.model, d)


@_traced_once
def site_pose(robot: Robot, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Site position ((3,) in m) and rotation matrix ((3, 3), world from site) at q."""
    if robot.backend == "chain":
        return _chain.site_pose(robot.chain, _chain.frames(robot.chain, _q(robot, q)), robot.site_frame)
    d = kinematics(robot, q)
    return d.site_xpos[robot.site_id], d.site_xmat[robot.site_id].reshape(3, 3)


def _site_jacobian(robot: Robot, d) -> jax.Array:
    jacp, jacr = _mjx.mjx().jac(robot.model, d, d.site_xpos[robot.site_id], robot.site_body)
    return jnp.concatenate([jacp.T, jacr.T], axis=0)  # mjx.jac is (nv, 3): transpose to C layout


@_traced_once
def site_jacobian(robot: Robot, q: jax.Array) -> jax.Array:
    """Stacked site Jacobian ``[jacp; jacr]``, (6, n): world-frame linear [m/rad] and angular rows."""
    return site_pose_and_jacobian(robot, q)[2]


@_traced_once
def site_pose_and_jacobian(robot: Robot, q: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Site position (3,), rotation (3, 3) and Jacobian (6, n) from one kinematics pass."""
    if robot.backend == "chain":
        return _chain.site_pose_and_jacobian(robot.chain, _chain.frames(robot.chain, _q(robot, q)), robot.site_frame)
    d = kinematics(robot, q)
    return d.site_xpos[robot.site_id], d.site_xmat[robot.site_id].reshape(3, 3), _site_jacobian(robot, d)


def _bias(robot: Robot, d, qd: jax.Array) -> jax.Array:
    mjx = _mjx.mjx()
    d = d.replace(qvel=qd.astype(robot.dtype))
    d = mjx.com_vel(robot.model, d)
    return mjx.rne(robot.model, d).qfrc_bias


@_traced_once
def dynamics(robot: Robot, q: jax.Array, qd: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Joint-space dynamics at (q, qd) from one kinematics / CRB pass.

    Args:
        robot: the arm.
        q: (n,) joint positions [rad or m].
        qd: (n,) joint velocities [rad/s or m/s].

    Returns:
        M: (n, n) joint-space inertia [kg m^2], armature included (``mj_fullM``).
        bias: (n,) bias forces at (q, qd) [N m]: Coriolis, centrifugal and gravity (``qfrc_bias``).
        gravity: (n,) bias forces at (q, 0) [N m], i.e. g(q).
    """
    if robot.backend == "chain":
        q, qd = _q(robot, q), _q(robot, qd)
        tau, g = _chain.inverse_dynamics(robot.chain, q, qd, jnp.zeros_like(qd))
        return _chain.mass_matrix(robot.chain, q), tau + g, g
    m, mjx = robot.model, _mjx.mjx()
    d = mjx.crb(m, kinematics(robot, q))
    M = mjx.full_m(m, d)
    return M, _bias(robot, d, qd), _bias(robot, d, jnp.zeros_like(qd))


@_traced_once
def path_terms(robot: Robot, q: jax.Array, rhs: jax.Array, rhs_lam: jax.Array) -> tuple[jax.Array, ...]:
    """Kinematics and dynamics at q on a path, from one kinematics pass (eqs. (12), (15)).

    Along a path whose held task coordinates move by ``rhs`` per unit lam, changing by
    ``rhs_lam`` per unit lam (0 on a straight line with fixed orientation), q = f(lam) has
    f_lam = J^-1 rhs and f_lamlam = J^-1 (rhs_lam - Jdot f_lam), with Jdot the task Jacobian's
    time derivative at joint velocity f_lam (chain: one ``jax.jvp`` of the velocities along
    f_lam, which the dynamics' J' f_lam terms share; MJX: its ``jac_dot`` from the ``com_vel``
    pass that the bias forces need anyway). J is regular wherever this is used (the GTL, or a
    regular stand-in configuration).

    Args:
        robot: the arm.
        q: (n,) joint positions [rad or m].
        rhs: (n,) task velocity per unit lam [m/m, rad/m].
        rhs_lam: (n,) its derivative in lam [per m].

    Returns:
        jac6: (6, n) site Jacobian ``[jacp; jacr]``.
        f_lam: (n,) [rad/m]; f_lamlam: (n,) [rad/m^2].
        h: (n,) M f_lamlam + f_lam^T C f_lam [N m / (m/s)^2], the torque per unit squared line
            speed (eq. (15)); gravity: (n,) g(q) [N m].
    """
    rows = jnp.array(robot.task_rows)
    if robot.backend == "chain":
        ch, q = robot.chain, _q(robot, q)
        f = _chain.frames(ch, q)
        jac6 = _chain.site_pose_and_jacobian(ch, f, robot.site_frame)[2]
        J = jac6[rows]
        f_lam = linalg.solve(J, rhs)
        # Jdot f_lam for the site and every body from one forward-mode pass along f_lam.
        _, (site_dot, body_dot) = jax.jvp(lambda x: _chain.rates(ch, x, f_lam, robot.site_frame), (q,), (f_lam,))
        f_lamlam = linalg.solve(J, rhs_lam - site_dot[rows])
        h, gravity = _chain.newton_euler(ch, f, f_lam, f_lamlam, body_dot)
        return jac6, f_lam, f_lamlam, h, gravity
    m, mjx = robot.model, _mjx.mjx()
    d = kinematics(robot, q)
    jac6 = _site_jacobian(robot, d)
    J = jac6[rows]
    f_lam = linalg.solve(J, rhs)
    dv = mjx.com_vel(m, d.replace(qvel=f_lam.astype(robot.dtype)))
    jdp, jdr = _mjx.jac_dot(m, dv, d.site_xpos[robot.site_id], robot.site_body)
    jdot_fl = jnp.concatenate([jdp.T @ f_lam, jdr.T @ f_lam])[rows]
    f_lamlam = linalg.solve(J, rhs_lam - jdot_fl)
    # h + g in one inverse-dynamics pass (RNE with qacc = f_lamlam): no CRB pass and no n x n
    # M. MuJoCo's RNE leaves the rotor inertia out (mj_inverse adds it too), M has it.
    tau = mjx.rne(m, dv.replace(qacc=f_lamlam.astype(robot.dtype)), flg_acc=True).qfrc_bias
    tau = tau + m.dof_armature * f_lamlam
    # g: RNE at rest on the kinematics pass (its cvel and cdof_dot are make_data's zeros).
    gravity = mjx.rne(m, d).qfrc_bias
    return jac6, f_lam, f_lamlam, tau - gravity, gravity


def mass_matrix(robot: Robot, q: jax.Array) -> jax.Array:
    """Joint-space inertia M(q), (n, n) [kg m^2]."""
    return dynamics(robot, q, jnp.zeros_like(q))[0]


def bias_forces(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """Bias forces C(q, qd) qd + g(q), (n,) [N m]."""
    return dynamics(robot, q, qd)[1]
