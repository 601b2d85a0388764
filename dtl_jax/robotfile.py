"""Robot files -> a MuJoCo spec: MJCF or URDF (``.xacro`` expanded), geometry that cannot be found
dropped, a TCP site on any body, and the joint limits that the files state.

Dynamics need each moving body's mass and inertia, not its geometry. So:

- URDF: every ``<visual>`` and ``<collision>`` is dropped before MuJoCo reads the file (meshes
  behind ``package://`` URIs need a ROS install to resolve), and links behind fixed joints stay
  bodies of their own (``fusestatic="false"``), so that a TCP link is a valid ``tcp.body``. A
  moving link without ``<inertial>`` (nor one on a link welded to it) is an error naming it.
- MJCF: meshes whose files are missing are dropped with the geoms that use them (one warning line);
  a body whose inertia would have come from those geoms is an error naming it.

Limits: URDF ``<limit velocity effort>``; MJCF: the sum of the force ranges times gear of the
actuators on a joint (``forcerange``; for a plain motor also ``ctrlrange`` x gain), clamped by its
``actuatorfrcrange`` (the smaller magnitude of the two ends:
the bound is symmetric here). Each comes with the text saying where it came from.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

#: Name of the site added for a ``tcp`` (a body and an offset in its frame).
TCP_SITE = "dtl_jax_tcp"

FORMATS = ("mjcf", "urdf")


def _one_line(exc) -> str:
    """MuJoCo's compiler message (which spans lines) as one line."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())


#: Said after MuJoCo's message about a URDF where it gives a line number: MuJoCo reads the file
#: as dtl_jax rewrote it (xacro expanded, <visual> and <collision> dropped, a <mujoco> element
#: added), so its lines need not be the user's.
URDF_LINES = " (MuJoCo's line numbers count the URDF as dtl_jax passes it on: xacro expanded, without <visual> and <collision>)"


def urdf_message(msg: str) -> str:
    """MuJoCo's message about a URDF, with ``URDF_LINES`` where it names a line."""
    import re

    return msg + URDF_LINES if re.search(r"\bline \d+", msg) else msg


class RobotFileError(ValueError):
    """A robot file cannot be used (the message says why, naming the body, joint or file)."""


class GeometryWarning(UserWarning):
    """Geometry in a robot file was dropped (it is not needed for dynamics)."""


@dataclasses.dataclass(frozen=True)
class FileLimits:
    """Joint limits stated by the robot file, by joint name: (value, where it came from)."""

    velocity: dict
    torque: dict


def _is_xacro(tag: str, name: str) -> bool:
    """An element ``xacro:NAME``, in either namespace URI xacro accepts (``http://www.ros.org/wiki/xacro``
    or the older ``http://ros.org/wiki/xacro``)."""
    ns, _, local = tag.rpartition("}")
    return local == name and "xacro" in ns


def declared_xacro_args(path: Path, seen: set | None = None) -> set[str] | None:
    """The argument names a xacro file and the files it includes by a plain relative or absolute
    path know: declared by ``<xacro:arg>`` or used as ``$(arg NAME)`` (xacro takes a given value
    for either); None where an include cannot be followed (``$(find ...)`` and other
    substitutions) or a file cannot be read: then which arguments exist is unknown here."""
    import re

    seen = set() if seen is None else seen
    if path in seen:
        return set()
    seen.add(path)
    try:
        text = path.read_text()
        root = ET.fromstring(text)
    except (OSError, UnicodeDecodeError, ET.ParseError):
        return None
    names = {e.get("name") for e in root.iter() if _is_xacro(e.tag, "arg") and e.get("name")}
    names |= set(re.findall(r"\$\(arg\s+([^\s)]+)\s*\)", text))
    for inc in (e for e in root.iter() if _is_xacro(e.tag, "include")):
        file = inc.get("filename", "")
        if "$" in file or not file:
            return None
        sub = declared_xacro_args((path.parent / file).resolve(), seen)
        if sub is None:
            return None
        names |= sub
    return names


def unknown_xacro_args(path: Path, args: tuple[tuple[str, str], ...]) -> tuple[list[str], set[str]] | None:
    """The names in ``args`` that the xacro file does not know (:func:`declared_xacro_args`),
    sorted, with the names it knows; None where they are all known or which are cannot be told.
    xacro itself ignores unknown ones: a typo would give the default arm."""
    known = declared_xacro_args(path) if args else None
    unknown = sorted(k for k, _ in args if known is not None and k not in known)
    return (unknown, known) if unknown else None


def _mjcf_files(path: Path) -> list[Path]:
    """The files MuJoCo may read for the MJCF ``path`` besides its meshes: the file and those it
    names by ``<include file>`` or ``<model file>`` (nested too). MuJoCo looks for a nested
    include beside the main file, else beside the including file: both places are listed (a file
    that appears at the first would change the model). Files that cannot be parsed end the walk
    there (MuJoCo's own error then says why)."""
    main_dir = path.parent
    out, todo = [], [path]
    while todo:
        f = todo.pop()
        if f in out:
            continue
        out.append(f)
        try:
            root = ET.parse(f).getroot()
        except (OSError, ET.ParseError):
            continue
        for e in root.iter():
            name = e.get("file") if e.tag in ("include", "model") else None
            if name:
                todo += [_abs(d / name) for d in dict.fromkeys((main_dir, f.parent))]
    return out


def _xacro(path: Path, args: tuple[tuple[str, str], ...], files: list | None = None) -> str:
    try:
        import xacro
    except ImportError:  # pragma: no cover - a declared dependency
        raise RobotFileError("expanding xacro needs the 'xacro' package (pip install xacro)") from None
    bad = unknown_xacro_args(path, args)
    if bad is not None:  # (layouts check first, naming their key)
        raise RobotFileError(f"xacro_args {bad[0]}: not known to {path.name} (<xacro:arg name=...> or $(arg ...)); it knows {sorted(bad[1])}")
    before = len(xacro.all_includes)  # xacro lists every file it includes (and YAML it loads) here
    try:
        return xacro.process_file(str(path), mappings=dict(args)).toxml()
    except Exception as exc:  # xacro raises its own XacroException and others
        raise RobotFileError(f"xacro could not expand it: {exc}") from None
    finally:
        if files is not None:
            files += [_abs(f) for f in xacro.all_includes[before:]]


def _urdf_number(element, attr: str, joint: str | None) -> float | None:
    """A ``<limit>`` attribute as a finite number (None if absent), else RobotFileError naming it."""
    v = element.get(attr)
    if v is None:
        return None
    try:
        x = float(v)
    except ValueError:
        x = float("nan")
    if not np.isfinite(x):
        raise RobotFileError(f"joint {joint!r}: <limit {attr}={v!r}> is not a finite number")
    return x


def _urdf_spec(path: Path, xacro_args, files: list) -> tuple[mujoco.MjSpec, FileLimits, list[str]]:
    is_xacro = path.suffix == ".xacro"
    text = _xacro(path, xacro_args, files) if is_xacro else path.read_text()
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotFileError(f"not valid XML: {exc}") from None
    if root.tag != "robot":
        raise RobotFileError(f"not a URDF (root element <{root.tag}>, expected <robot>)")
    dropped = 0
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                dropped += len(e.findall(".//mesh"))
                link.remove(e)
    # Joints between links that exist (MuJoCo's message for a missing one names another link).
    links = {link.get("name") for link in root.findall("link")}
    for j in root.findall("joint"):
        for tag in ("parent", "child"):
            e = j.find(tag)
            if e is None or e.get("link") not in links:
                name = None if e is None else e.get("link")
                raise RobotFileError(f"joint {j.get('name')!r}: its <{tag} link={name!r}> is not a <link> of the file; links: {sorted(links)}")
    # Every moving link needs mass: its own <inertial> or one on a link welded to it.
    children = {}
    for j in root.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        children.setdefault(p.get("link"), []).append((j.get("type"), c.get("link")))
    inertial = {link.get("name"): link.find("inertial") is not None for link in root.findall("link")}

    def welded_mass(name):
        return inertial.get(name, False) or any(welded_mass(c) for t, c in children.get(name, []) if t == "fixed")

    for j in root.findall("joint"):
        if j.get("type") != "fixed":
            child = j.find("child").get("link")
            if not welded_mass(child):
                raise RobotFileError(f"link {child!r} moves (joint {j.get('name')!r}) but neither it nor a link welded to it has an <inertial>; dtl_jax reads no geometry, so give its mass and inertia")
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        mimic = j.find("mimic")
        if mimic is not None:  # (MuJoCo makes it a joint equality)
            raise RobotFileError(f"joint {name!r}: <mimic joint={mimic.get('joint')!r}> couples it to another joint, which dtl_jax does not model "
                                 "(it would compute the arm without it); allowed: joints without <mimic>")
        if kind in ("revolute", "prismatic") and (j.find("limit") is None or j.find("limit").get("lower") is None and j.find("limit").get("upper") is None):
            other = 'type="continuous" for a hinge without range' if kind == "revolute" else "a range (a slide's travel bounds the workspace)"
            raise RobotFileError(f"joint {name!r}: a {kind} joint needs <limit lower=... upper=...> (URDF: without it MuJoCo would take it as "
                                 f"unlimited); allowed: its range, or {other}")
    velocity, torque = {}, {}
    for j in root.findall("joint"):
        lim = j.find("limit")
        if j.get("type") == "fixed" or lim is None:
            continue
        for attr, out in (("velocity", velocity), ("effort", torque)):
            v = _urdf_number(lim, attr, j.get("name"))
            if v is not None and v > 0:
                out[j.get("name")] = (v, f"URDF <limit {attr}>")
        lo, hi = (_urdf_number(lim, attr, j.get("name")) for attr in ("lower", "upper"))  # MuJoCo names neither joint nor attribute
        if j.get("type") not in ("revolute", "prismatic"):
            continue
        # The URDF spec: a missing lower or upper is 0 (upper="1.0" alone is [0, 1]). MuJoCo's
        # URDF reader instead takes a <limit> with one bound as no range at all (limited=false), so
        # write the 0 in before it reads the file. (Neither bound: refused above.)
        filled = ""
        for attr, v in (("lower", lo), ("upper", hi)):
            if v is None:
                lim.set(attr, "0")
                filled = f" (URDF: the missing {attr} is 0)"
        lo, hi = lo or 0.0, hi or 0.0
        unit = "rad" if j.get("type") == "revolute" else "m"
        if lo > hi:
            raise RobotFileError(f"joint {j.get('name')!r}: its range [{lo:.6g}, {hi:.6g}] {unit}{filled} is inverted (<limit lower> > upper), which MuJoCo would read as no range at all; allowed: lower < upper")
        if lo == hi:
            raise RobotFileError(f"joint {j.get('name')!r}: its range [{lo:.6g}, {hi:.6g}] {unit}{filled} cannot move: lower = upper (MuJoCo would read it as no range "
                                 f"at all, an unlimited joint); allowed: lower < upper, or a fixed joint for a locked one")
    for m in root.findall("mujoco"):
        root.remove(m)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="false")
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except Exception as exc:
        raise RobotFileError(urdf_message(f"MuJoCo could not load it: {_one_line(exc)}")) from None
    notes = [f"{path.name}: {dropped} mesh reference(s) skipped (geometry is not needed for dynamics)"] if dropped else []
    return spec, FileLimits(velocity, torque), notes


def _mesh_path(spec: mujoco.MjSpec, base: Path, file: str) -> Path:
    meshdir = Path(spec.meshdir) if spec.meshdir else Path()
    p = Path(file)
    return p if p.is_absolute() else base / meshdir / p


def _mjcf_spec(path: Path, files: list) -> tuple[mujoco.MjSpec, list[str]]:
    files += _mjcf_files(_abs(path))
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:
        raise RobotFileError(f"MuJoCo could not load it: {_one_line(exc)}") from None
    base = path.parent
    files += [_abs(_mesh_path(spec, base, m.file)) for m in spec.meshes if m.file]  # missing ones too: one that appears changes the model
    missing = {m.name or Path(m.file).stem: m for m in spec.meshes if m.file and not _mesh_path(spec, base, m.file).is_file()}
    if missing:
        needs = set()
        for g in list(spec.geoms):
            if g.meshname in missing:
                body = g.parent
                if not body.explicitinertial:
                    needs.add(body.name)
                spec.delete(g)
        if needs:
            raise RobotFileError(f"mesh files are missing and the inertia of body {sorted(needs)[0]!r} would come from them; give it an <inertial> or the meshes")
        for m in missing.values():
            spec.delete(m)
        return spec, [f"{path.name}: {len(missing)} missing mesh file(s) skipped (geometry is not needed for dynamics)"]
    return spec, []


def _actuator_force_range(m: mujoco.MjModel, a: int) -> tuple[float, float, str]:
    """The range of actuator ``a``'s force (before gear) that the file bounds, and what bounds it.

    MuJoCo clamps the force to ``forcerange`` where ``forcelimited``. A plain motor (fixed gain,
    no bias, no activation dynamics) whose ``ctrlrange`` is clamped cannot exceed gain x ctrl
    either; any other actuator's force depends on the state (a servo's bias term), so only its
    ``forcerange`` bounds it. Unbounded ends are +-inf; the text is empty then."""
    ranges = []
    if m.actuator_forcelimited[a]:
        ranges.append((*sorted(map(float, m.actuator_forcerange[a])), "forcerange"))
    motor = (m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
             and m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE)
    clamped = m.actuator_ctrllimited[a] and not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL
    if motor and clamped:
        ranges.append((*sorted(float(m.actuator_gainprm[a][0]) * m.actuator_ctrlrange[a]), "ctrlrange x gain"))
    if not ranges:
        return -np.inf, np.inf, ""
    lo, hi = max(r[0] for r in ranges), min(r[1] for r in ranges)
    # Name what sets the ends (both ranges where each sets one).
    what = dict.fromkeys([max(ranges, key=lambda r: r[0])[2], min(ranges, key=lambda r: r[1])[2]])
    return lo, hi, " and ".join(what)


def mjcf_limits(m: mujoco.MjModel) -> FileLimits:
    """Torque limits an MJCF states, as MuJoCo applies them: the forces of the actuators on a
    joint add (each its force range x gear: ``forcerange``, and for a plain motor also its
    clamped ``ctrlrange`` x gain), and the joint's ``actuatorfrcrange`` clamps the total; the
    bound is the smaller magnitude of the ends (symmetric here). An actuator on the joint
    without a force bound leaves the sum unbounded (then only actuatorfrcrange bounds it).
    Actuators in a group that ``<option actuatorgroupdisable>`` turns off apply nothing and
    count for nothing. MJCF has no joint velocity limits.

    A fixed tendon on one joint acts as a joint actuator of gear x coefficient. An actuator that
    couples joints (a fixed tendon on several, a spatial tendon, a site or a slider-crank
    transmission) gives those joints torques that are not independent: no per-joint bound holds
    for any demand (a box of the actuators' sums would promise torque combinations it cannot
    give), so the joints it moves (every joint, but for a fixed tendon's) state none, as do all
    joints when ``<flag actuation="disable">`` turns actuation off. Their entry is (nan, why),
    and the layout must give them."""
    torque = {}
    acts: dict[int, list] = {}
    unbounded: dict[int, str] = {}
    if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ACTUATION:
        unbounded = dict.fromkeys(range(m.njnt), "the file disables actuation (<flag actuation=\"disable\">)")
    for a in range(m.nu if not unbounded else 0):
        if (int(m.opt.disableactuator) >> int(m.actuator_group[a])) & 1:
            continue  # its group is disabled: MuJoCo applies no force
        trn = int(m.actuator_trntype[a])
        act_name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator{a}"
        if trn == int(mujoco.mjtTrn.mjTRN_BODY):
            # Adhesion: a force on the body pulling it onto what it touches, balanced there by
            # the contact force; it drives no joint.
            continue
        g = float(m.actuator_gear[a][0])
        # jointinparent differs from joint only for ball and free joints, which are refused.
        if trn in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            j = int(m.actuator_trnid[a][0])
        else:
            moved = _fixed_tendon_joints(m, a) if trn == int(mujoco.mjtTrn.mjTRN_TENDON) else None
            if moved is not None and len(moved) == 1:
                (j, coef), = moved.items()
                g *= coef
            else:
                kind = {int(mujoco.mjtTrn.mjTRN_TENDON): "a tendon", int(mujoco.mjtTrn.mjTRN_SITE): "a site",
                        int(mujoco.mjtTrn.mjTRN_SLIDERCRANK): "a slider-crank"}.get(trn, "a non-joint transmission")
                for j in (moved if moved is not None else range(m.njnt)):
                    unbounded.setdefault(j, f"actuator {act_name!r} couples it with other joints through {kind}: no per-joint bound")
                continue
        f_lo, f_hi, what = _actuator_force_range(m, a)
        lo, hi = sorted((g * f_lo, g * f_hi)) if g else (0.0, 0.0)
        acts.setdefault(j, []).append((lo, hi, act_name, what))
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        if j in unbounded:
            torque[name] = (float("nan"), unbounded[j])
            continue
        found = []
        if j in acts:
            lo, hi = sum(x[0] for x in acts[j]), sum(x[1] for x in acts[j])
            kinds = {x[3] for x in acts[j]}
            if len(acts[j]) == 1:
                src = f"MJCF actuator {acts[j][0][2]!r} {acts[j][0][3]} x gear"
            elif len(kinds) == 1:
                src = f"MJCF actuators {' + '.join(repr(x[2]) for x in acts[j])} {kinds.pop()} x gear, summed"
            else:
                src = f"MJCF actuators {' + '.join(f'{x[2]!r} ({x[3]})' for x in acts[j])} x gear, summed"
            found.append((min(abs(lo), abs(hi)), src))
        if m.jnt_actfrclimited[j]:
            found.append((min(abs(m.jnt_actfrcrange[j][0]), abs(m.jnt_actfrcrange[j][1])), "MJCF joint actuatorfrcrange"))
        found = [(v, src) for v, src in found if np.isfinite(v) and v > 0]
        if found:
            v, src = min(found, key=lambda x: x[0])
            torque[name] = (float(v), src)
    return FileLimits({}, torque)


def _fixed_tendon_joints(m: mujoco.MjModel, a: int) -> dict[int, float] | None:
    """{joint: coefficient} (nonzero ones) of actuator ``a``'s tendon if it is a fixed tendon
    (every wrap a joint), else None (a spatial tendon)."""
    t = int(m.actuator_trnid[a][0])
    wraps = range(int(m.tendon_adr[t]), int(m.tendon_adr[t]) + int(m.tendon_num[t]))
    if not all(int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT) for w in wraps):
        return None
    out: dict[int, float] = {}
    for w in wraps:  # a joint listed twice: its coefficients add (MuJoCo sums the terms)
        out[int(m.wrap_objid[w])] = out.get(int(m.wrap_objid[w]), 0.0) + float(m.wrap_prm[w])
    return {j: c for j, c in out.items() if c != 0}


def read_spec(path: str | os.PathLike, fmt: str = "mjcf", xacro_args: tuple = (), files: list | None = None) -> tuple[mujoco.MjSpec, FileLimits | None, list[str]]:
    """The robot file as a MuJoCo spec, (URDF) the limits it states (MJCF: None here; see
    :func:`mjcf_limits` on the compiled model), and what was dropped, as one line each (the
    caller warns once the robot has loaded: a file that fails says only why).

    ``files``, where given, gets every file the model is read from appended (absolute paths):
    the file, its MJCF includes and meshes (missing ones too) or xacro includes; a change to
    any of them changes the model (``robot.get_robot`` re-reads it then).

    Raises:
        RobotFileError: the file cannot be read, expanded or used (message says why).
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    path = Path(path)
    files = [] if files is None else files
    if fmt == "urdf":
        files.append(_abs(path))
        return _urdf_spec(path, tuple(xacro_args), files)
    spec, notes = _mjcf_spec(path, files)
    return spec, None, notes


def _abs(path) -> Path:
    """``path`` made absolute as written: symlinks kept (``file_stamps`` follows them, and sees a
    re-pointed one; a resolved path would name the old target for good)."""
    return Path(os.path.abspath(path))


def file_stamps(files) -> tuple:
    """(path, mtime [ns], ctime [ns], size, inode, the path with symlinks resolved) of each file,
    (path, None) where it is missing: what changes when a file is written or replaced, or a
    symlink on the way is re-pointed. The ctime (which no user can set) catches a same-size
    rewrite that keeps the mtime (``cp -p``, ``rsync -t``, a clock coarser than the two writes)."""
    out = []
    for f in files:
        try:
            st = os.stat(f)
        except OSError:
            out.append((str(f), None))
        else:
            out.append((str(f), st.st_mtime_ns, st.st_ctime_ns, st.st_size, st.st_ino, os.path.realpath(f)))
    return tuple(out)


def add_tcp(spec: mujoco.MjSpec, body: str, pos, quat) -> None:
    """A site named :data:`TCP_SITE` on ``body`` at (pos [m], quat w x y z) in its frame."""
    b = spec.body(body)
    if b is None:
        names = [x.name for x in spec.bodies if x.name]
        raise RobotFileError(f"unknown tcp.body {body!r}; the bodies (URDF links) are {names}")
    b.add_site(name=TCP_SITE, pos=list(map(float, pos)), quat=list(map(float, quat)))


def limits_by_joint(limits: FileLimits | None, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, tuple, tuple]:
    """(velocity (n,), torque (n,)) with nan where the file states none, and their sources."""
    lim = limits or FileLimits({}, {})
    v = np.array([lim.velocity.get(n, (np.nan, ""))[0] for n in names])
    t = np.array([lim.torque.get(n, (np.nan, ""))[0] for n in names])
    return v, t, tuple(lim.velocity.get(n, (0, ""))[1] for n in names), tuple(lim.torque.get(n, (0, ""))[1] for n in names)
