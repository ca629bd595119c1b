"""One parse of a user's URDF, and the URDF text generated from it for Pinocchio and pybullet.

``parse`` reads the file once with ``xml.etree`` (a ``.xacro`` file is first compiled by the optional
``xacro`` package) and checks the kinematic tree, limits, dynamics and inertials; every problem gets one
sentence naming the file and the element.  ``find_pen`` picks the pen frame and the chain to it.  ``generate``
writes the only text Pinocchio and pybullet read: meshes, materials, ``<gazebo>``, ``<transmission>`` and
every other tag are left out, movable joints off the chain are fixed at zero, and for pybullet the box, sphere
and cylinder visuals stay while a link drawn with meshes becomes sticks from its origin to its child joints.

Units: metres, radians, kilograms.
"""

from __future__ import annotations

import functools
import io
import math
import os
import re
import xml.etree.ElementTree as ET
from xml.sax.saxutils import quoteattr
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import PenFrameError, URDFError

__all__ = ["JointSpec", "LinkSpec", "URDFModel", "compile_xacro", "parse", "find_pen", "generate", "reach"]

ACTUATED = ("revolute", "continuous")
_MAX_URDF_BYTES = 16 * 1024 * 1024
# What the native code behind Arm.from_urdf survives; past each limit, fuzzing (tests/test_fuzz.py)
# found a crash, a failure inside pybullet, or a blow-up in time or memory.
_MAX_ELEMENTS = 100_000   # every parser holds the whole XML tree
_MAX_DEPTH = 64           # a URDF nests about 5 deep
_MAX_JOINTS = 500         # readers recurse once per link of a chain: Pinocchio's crashed at 4000 deep, and
                          # yourdfpy's FK (fep-bullet verify) passed Python's recursion limit at 999
_MAX_DOF = 64             # joints driven on the pen's chain; Pinocchio's data grows as their number ** 3
_MAX_NAME_BYTES = 255     # pybullet copies names into fixed-size buffers
_MAX_PATH_BYTES = 1023    # longer paths do not fit the file-name buffers of the native readers
_MAX_MAGNITUDE = 1e6      # m, kg, kg m^2 or rad: larger origins, axes, masses or inertias are absurd
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "planar", "floating")
_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")  # a plain decimal number
_SHAPES = {"box": (("size", 3),), "sphere": (("radius", 1),), "cylinder": (("radius", 1), ("length", 1))}
#: Words that mark a tool frame in a link name, best first (UR's tool0, Franka's grasptarget, ee_link ...).
_TOOL_WORDS = (("pen", "nib"), ("tcp", "grasp"), ("tool", "flange", "ee", "eef", "effector", "endeffector"), ("tip",))
#: Words that mark a joint of a gripper, whose jaws the pen does not ride on.
_GRIPPER_WORDS = ("gripper", "finger", "jaw", "claw", "knuckle", "thumb")
_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")  # the inertia terms, in the order LinkSpec keeps them
_GREY = (0.7, 0.7, 0.7, 1.0)
_MASSLESS_KG = 1e-6  # the mass pybullet gets for a link the URDF leaves without an inertial
_RED = (0.85, 0.1, 0.1, 1.0)


@dataclass(frozen=True)
class JointSpec:
    """One joint of the URDF as :func:`parse` reads it."""

    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    damping: float | None = None
    friction: float | None = None
    mimic: str | None = None
    #: For a revolute joint whose limits leave it no motion (lower = upper, such as [0, 0]): the angle (rad) it is
    #: held at, as a fixed joint (``type``) whose origin includes that turn.
    held_at: float | None = None


@dataclass(frozen=True)
class Visual:
    """A box, sphere or cylinder visual that pybullet may draw; ``shape`` is its XML (``<sphere radius="0.1"/>``)."""

    xyz: tuple[float, ...]
    rpy: tuple[float, ...]
    shape: str
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class LinkSpec:
    """One link: its inertial (origin xyz, origin rpy, mass, six inertia terms) and its visuals."""

    name: str
    inertial: tuple | None
    visuals: tuple[Visual, ...] = ()
    meshes: bool = False  # had a visual that is not one of our primitives


@dataclass
class URDFModel:
    """The parse of a URDF file."""

    path: Path
    name: str
    links: dict[str, LinkSpec]
    joints: list[JointSpec]
    parent_joint: dict[str, JointSpec]
    children: dict[str, list[JointSpec]]
    root: str


# ------------------------------------------------------------------ numbers
def _float(text: str | None, what: str, path: Path, default: float | None = None) -> float:
    if text is None:
        if default is None:
            raise URDFError(f"{path}: {what} is missing.")
        return default
    try:
        value = float(text)
    except ValueError:
        raise URDFError(f"{path}: {what} is {text!r}, not a number.") from None
    if not math.isfinite(value):
        raise URDFError(f"{path}: {what} is {text!r}, not a finite number.")
    if not _NUMBER.fullmatch(text.strip()):  # Python also reads '1_0' and non-ASCII digits
        raise URDFError(f"{path}: {what} is {text!r}, not a number.")
    return value


def _vector(text: str | None, what: str, path: Path, default: tuple[float, ...],
            required: bool = False) -> tuple[float, ...]:
    """The numbers of an attribute such as xyz="0 0 1", each at most _MAX_MAGNITUDE in size."""
    if text is None:
        if required:
            raise URDFError(f"{path}: {what} is missing.")
        return default
    parts = text.split()
    if len(parts) != len(default):
        raise URDFError(f"{path}: {what} is {text!r}, expected {len(default)} numbers.")
    values = tuple(_float(p, what, path) for p in parts)
    if any(abs(v) > _MAX_MAGNITUDE for v in values):
        raise URDFError(f"{path}: {what} is {text!r}, beyond the {_MAX_MAGNITUDE:g} that an arm could need.")
    return values


def _origin(el: ET.Element | None, what: str, path: Path) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if el is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return (_vector(el.get("xyz"), f"{what} origin xyz", path, (0.0, 0.0, 0.0)),
            _vector(el.get("rpy"), f"{what} origin rpy", path, (0.0, 0.0, 0.0)))


# ---------------------------------------------------------------------- XML
def _read_xml(path: Path, raw: bytes) -> ET.Element:
    """Parse the bytes of a URDF; refuse what would blow up a parser."""
    if b"<!ENTITY" in raw or b"<!entity" in raw:
        raise URDFError(f"{path} declares XML entities, which a URDF never needs; refusing to expand them.")
    if (nul := raw.find(b"\x00")) >= 0:
        raise URDFError(f"{path} holds a NUL byte at offset {nul}; a URDF is UTF-8 text.")
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise URDFError(f"{path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}).") from None
    if not raw.strip():
        raise URDFError(f"{path} {'is empty' if not raw else 'holds only white space'}; a URDF holds a <robot> "
                        f"element.")
    raw = raw.lstrip()  # blank lines before <?xml ...?>, which the URDF readers accept and expat does not
    try:
        return _parse_bounded(path, raw)
    except URDFError as exc:
        # Exporters write attributes such as drake:acceleration without declaring the prefix;
        # the URDF readers are not namespace-aware and accept them.  Declare each one and read again.
        fixed = _declare_prefixes(raw) if "unbound prefix" in str(exc) else raw
        if fixed == raw:
            raise
        return _parse_bounded(path, fixed)


def _declare_prefixes(raw: bytes) -> bytes:
    """The bytes with an xmlns declaration for every undeclared prefix, added to the <robot> tag."""
    used = set(re.findall(rb"[<\s/]([A-Za-z_][\w.\-]*):[A-Za-z_]", raw))
    declared = set(re.findall(rb"xmlns:([A-Za-z_][\w.\-]*)\s*=", raw)) | {b"xml", b"xmlns"}
    robot = re.search(rb"<robot\b", raw)
    if robot is None or not used - declared:
        return raw
    decl = b"".join(b' xmlns:%s="urn:fep-bullet:undeclared:%s"' % (p, p) for p in sorted(used - declared))
    return raw[:robot.end()] + decl + raw[robot.end():]


def _parse_bounded(path: Path, raw: bytes) -> ET.Element:
    root, depth, count = None, 0, 0
    try:
        for event, el in ET.iterparse(io.BytesIO(raw), events=("start", "end")):  # refused as they are read
            if event == "end":
                depth -= 1
                continue
            root = el if root is None else root
            depth, count = depth + 1, count + 1
            if depth > _MAX_DEPTH:
                raise URDFError(f"{path} nests elements more than {_MAX_DEPTH} deep, too deep to be a URDF.")
            if count > _MAX_ELEMENTS:
                raise URDFError(f"{path} has more than {_MAX_ELEMENTS} XML elements, too many for a URDF.")
    except ET.ParseError as exc:
        raise URDFError(f"{path} is not well-formed XML ({exc}).") from None
    except RecursionError:
        raise URDFError(f"{path} is nested too deeply to be a URDF.") from None
    return root


def _name(el: ET.Element, what: str, path: Path, required: bool = True) -> str | None:
    name = el.get("name")
    if name and len(name.encode()) > _MAX_NAME_BYTES:
        raise URDFError(f"{path}: a {what} name is {len(name.encode())} bytes long, more than the "
                        f"{_MAX_NAME_BYTES} that pybullet can hold.")
    if required and not name:
        raise URDFError(f"{path}: a <{what}> has no name.")
    return name


def _read_bytes(path: Path) -> bytes:
    if len(os.fsencode(str(path))) > _MAX_PATH_BYTES:
        raise URDFError(f"URDF path {str(path)[:60]}... is longer than the {_MAX_PATH_BYTES} bytes a URDF "
                        f"path may have.")
    try:
        if not path.exists():
            raise URDFError(f"URDF file {path} does not exist.")
        if not path.is_file():
            raise URDFError(f"URDF path {path} is not a file.")
        size = path.stat().st_size
        if size > _MAX_URDF_BYTES:
            raise URDFError(f"{path} is {size} bytes, more than the {_MAX_URDF_BYTES}-byte limit for a URDF.")
        return path.read_bytes()
    except OSError as exc:  # a file name too long for the file system, no permission ...
        raise URDFError(f"cannot read URDF file {path} ({exc.strerror or exc}).") from None


def _find_package(package: str, path: Path) -> str | None:
    """The folder of a ROS package, found without ROS: the one whose package.xml names it, among the
    ancestors of ``path`` and their subfolders (two levels), then in the folders of ``ROS_PACKAGE_PATH``."""
    here = path.resolve().parent
    roots = [here, *here.parents][:4] + [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)
                                         if p]
    for root in roots:
        for manifest in [root / "package.xml", *sorted(root.glob("*/package.xml")),
                         *sorted(root.glob("*/*/package.xml"))]:
            try:
                if ET.parse(manifest).getroot().findtext("name", "").strip() == package:
                    return str(manifest.parent)
            except (OSError, ET.ParseError):
                continue
    return None


def compile_xacro(path: Path, raw: bytes | None = None) -> bytes:
    """The URDF that a .xacro file (read from ``path`` unless its bytes ``raw`` are given) expands to (needs the
    optional ``xacro`` package)."""
    raw = _read_bytes(path) if raw is None else raw
    _read_xml(path, raw)  # the source itself must be safe to parse
    try:
        import xacro.substitution_args
    except ImportError:
        raise URDFError(f"{path} is a xacro file; install the 'xacro' extra (pip install 'fep-bullet[xacro]') "
                        f"to load it, or compile it to a URDF with `xacro {path} -o arm.urdf`.") from None
    ros_find, lost = xacro.substitution_args._eval_find, []

    def find(package: str) -> str:  # $(find package): with ROS if it is installed, else beside the file
        try:
            return ros_find(package)
        except Exception:  # noqa: BLE001 - no ROS here, or ROS does not know the package
            found = _find_package(package, path)
            if found is None:
                lost.append(package)  # xacro wraps what it catches in errors of its own
                raise
            return found

    try:
        xacro.substitution_args._eval_find = find
        text = xacro.process_file(str(path)).toxml()
    except BaseException as exc:  # xacro raises its own errors, and SystemExit on some of them
        if isinstance(exc, KeyboardInterrupt):
            raise
        if lost:
            raise URDFError(f"{path}: xacro's $(find {lost[0]}) names a package that neither ROS nor a search "
                            f"beside the file finds; add the folder that holds it to ROS_PACKAGE_PATH.") from None
        detail = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise URDFError(f"{path} could not be compiled by xacro ({detail}).") from None
    finally:
        xacro.substitution_args._eval_find = ros_find
    out = text.encode("utf-8")
    if len(out) > _MAX_URDF_BYTES:
        raise URDFError(f"{path} compiles to {len(out)} bytes, more than the {_MAX_URDF_BYTES}-byte limit "
                        f"for a URDF.")
    return out


# -------------------------------------------------------------------- links
def _materials(root: ET.Element) -> dict[str, tuple[float, ...]]:
    """Colours of the robot's named top-level materials (for rendering only; bad ones are skipped)."""
    return {m.get("name"): rgba for m in root.findall("material")
            if m.get("name") and (rgba := _rgba(m)) is not None}


def _rgba(material: ET.Element | None) -> tuple[float, ...] | None:
    color = material.find("color") if material is not None else None
    try:
        values = tuple(float(v) for v in color.get("rgba", "").split()) if color is not None else ()
    except ValueError:
        return None
    return values if len(values) == 4 and all(0.0 <= v <= 1.0 for v in values) else None


def _visual(item: ET.Element, materials: dict) -> Visual | None:
    """A visual we can hand pybullet: a box, sphere or cylinder with sane numbers; else None."""
    geometry = item.find("geometry")
    shapes = list(geometry) if geometry is not None else []
    if len(shapes) != 1 or shapes[0].tag not in _SHAPES:
        return None
    shape = shapes[0]
    try:
        xyz, rpy = _origin(item.find("origin"), "visual", Path())
        values = []
        for attr, n in _SHAPES[shape.tag]:
            v = _vector(shape.get(attr), attr, Path(), (0.0,) * n, required=True)
            if min(v) <= 0:
                return None
            values.append(f"{attr}=\"{' '.join(repr(x) for x in v)}\"")
    except URDFError:
        return None
    material = item.find("material")
    rgba = _rgba(material) or (materials.get(material.get("name")) if material is not None else None) or _GREY
    return Visual(xyz, rpy, f"<{shape.tag} {' '.join(values)}/>", rgba)


def _link(path: Path, el: ET.Element, name: str, materials: dict) -> LinkSpec:
    """Inertia (present where pybullet needs it, finite and of sane size) and the drawable visuals."""
    inertial = None
    for inertial_el in el.findall("inertial")[:1]:
        what = f"link {name!r} inertial"
        xyz, rpy = _origin(inertial_el.find("origin"), what, path)
        mass, inertia = inertial_el.find("mass"), inertial_el.find("inertia")
        if mass is None or inertia is None:
            raise URDFError(f"{path}: {what} needs both a <mass> and an <inertia>.")
        m = _float(mass.get("value"), f"{what} mass", path)
        if not 0.0 <= m <= _MAX_MAGNITUDE:
            raise URDFError(f"{path}: {what} mass is {m} kg, outside [0, {_MAX_MAGNITUDE:g}].")
        terms = []
        for key in _INERTIA:
            v = _float(inertia.get(key), f"{what} {key}", path)
            if key[1] == key[2] and -1e-9 <= v < 0:
                v = 0.0  # exporters write rounding noise such as -5.4e-20 for a zero moment
            if abs(v) > _MAX_MAGNITUDE or (key in ("ixx", "iyy", "izz") and v < 0):
                raise URDFError(f"{path}: {what} {key} is {v} kg m^2, outside "
                                f"[{0 if key[1] == key[2] else -_MAX_MAGNITUDE:g}, {_MAX_MAGNITUDE:g}].")
            terms.append(v)
        inertial = (xyz, rpy, m, tuple(terms))
    items = el.findall("visual")
    visuals = tuple(v for v in (_visual(item, materials) for item in items) if v is not None)
    return LinkSpec(name, inertial, visuals, meshes=len(visuals) < len(items))


# ------------------------------------------------------------------- joints
def _joint(path: Path, el: ET.Element, links: dict) -> JointSpec:
    name, jtype = _name(el, "joint", path), el.get("type")
    if jtype not in _JOINT_TYPES:
        raise URDFError(f"{path}: joint {name!r} has unknown type {jtype!r}.")
    parent, child = (None if (sub := el.find(tag)) is None else sub.get("link") for tag in ("parent", "child"))
    if not parent or not child:
        raise URDFError(f"{path}: joint {name!r} needs a <parent link=...> and a <child link=...>.")
    for role, lk in (("parent", parent), ("child", child)):
        if lk not in links:
            raise URDFError(f"{path}: joint {name!r} names {role} link {lk!r}, which is not defined.")
    xyz, rpy = _origin(el.find("origin"), f"joint {name!r}", path)
    axis_el = el.find("axis")
    axis = _vector(axis_el.get("xyz") if axis_el is not None else None, f"joint {name!r} axis", path,
                   (1.0, 0.0, 0.0), required=axis_el is not None)  # <axis/> is a mistake
    damping = friction = None
    dynamics = el.find("dynamics")
    if dynamics is not None:
        damping = _float(dynamics.get("damping"), f"joint {name!r} dynamics damping", path, 0.0)
        friction = _float(dynamics.get("friction"), f"joint {name!r} dynamics friction", path, 0.0)
        if damping < 0 or friction < 0 or max(damping, friction) > _MAX_MAGNITUDE:
            raise URDFError(f"{path}: joint {name!r} dynamics damping and friction must lie in "
                            f"[0, {_MAX_MAGNITUDE:g}].")
    lower, upper, effort, velocity = -math.inf, math.inf, math.inf, math.inf
    limit = el.find("limit")
    if jtype in ("revolute", "prismatic"):
        if limit is None:
            raise URDFError(f"{path}: {jtype} joint {name!r} has no <limit>.")
        lower = _float(limit.get("lower"), f"joint {name!r} limit lower", path, 0.0)
        upper = _float(limit.get("upper"), f"joint {name!r} limit upper", path, 0.0)
        if lower > upper and jtype == "revolute":  # a prismatic joint is held at zero, whatever its limits
            raise URDFError(f"{path}: joint {name!r} has lower limit {lower} above upper limit {upper}.")
    if limit is not None:
        effort = _float(limit.get("effort"), f"joint {name!r} limit effort", path, math.inf)
        velocity = _float(limit.get("velocity"), f"joint {name!r} limit velocity", path, math.inf)
        if effort < 0 or velocity < 0:
            raise URDFError(f"{path}: joint {name!r} has a negative effort or velocity limit.")
        velocity = velocity or math.inf  # velocity="0" is a limit left unset, not a joint that cannot move
    if jtype in ACTUATED:
        norm = math.sqrt(sum(a * a for a in axis))
        if norm < 1e-9:
            raise URDFError(f"{path}: joint {name!r} has a zero axis.")
        axis = tuple(a / norm for a in axis)
    mimic_el = el.find("mimic")
    mimic = mimic_el.get("joint") or "?" if mimic_el is not None else None
    if jtype == "revolute" and lower == upper:  # no motion: a fixed joint, turned to its one angle
        T = _transform(xyz, rpy)
        T[:3, :3] = T[:3, :3] @ _axis_rotation(axis, lower)
        return JointSpec(name, "fixed", parent, child, axis, lower, upper, effort, velocity, xyz, _rpy(T[:3, :3]),
                         damping, friction, mimic, held_at=lower)
    return JointSpec(name, jtype, parent, child, axis, lower, upper, effort, velocity, xyz, rpy,
                     damping, friction, mimic)


def _axis_rotation(axis, angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


# -------------------------------------------------------------------- parse
def parse(path: Path) -> URDFModel:
    """Read a URDF (or .xacro) file: links, joints and the tree; raise URDFError for anything malformed."""
    raw = _read_bytes(path)
    if path.name.lower().endswith(".xacro"):
        raw = compile_xacro(path, raw)
    root = _read_xml(path, raw)
    if root.tag != "robot":
        raise URDFError(f"{path} is not a URDF: its root element is <{root.tag}>, not <robot>.")
    robot = _name(root, "robot", path, required=False) or "arm"
    link_els, joint_els = root.findall("link"), root.findall("joint")
    if len(joint_els) > _MAX_JOINTS or len(link_els) > _MAX_JOINTS + 1:
        raise URDFError(f"{path} has {len(link_els)} links and {len(joint_els)} joints; fep-bullet "
                        f"handles at most {_MAX_JOINTS} joints.")
    materials = _materials(root)
    links: dict[str, LinkSpec] = {}
    for el in link_els:
        name = _name(el, "link", path)
        if name in links:
            raise URDFError(f"{path}: link name {name!r} is used twice.")
        links[name] = _link(path, el, name, materials)
    if not links:
        raise URDFError(f"{path} has no <link>.")
    joints: dict[str, JointSpec] = {}
    for el in joint_els:
        j = _joint(path, el, links)
        if j.name in joints:
            raise URDFError(f"{path}: joint name {j.name!r} is used twice.")
        joints[j.name] = j
    return URDFModel(path, robot, links, list(joints.values()), *_tree(path, links, joints.values()))


def _tree(path: Path, links: dict, joints: list[JointSpec]) -> tuple[dict, dict, str]:
    """Parent joint and children of every link, and the one root; refuse cycles and forests."""
    parent_joint: dict[str, JointSpec] = {}
    children: dict[str, list[JointSpec]] = {lk: [] for lk in links}
    for j in joints:
        if j.child in parent_joint:
            raise URDFError(f"{path}: link {j.child!r} has two parent joints "
                            f"({parent_joint[j.child].name!r} and {j.name!r}).")
        parent_joint[j.child] = j
        children[j.parent].append(j)
    roots = [lk for lk in links if lk not in parent_joint]
    if len(roots) != 1:
        if not roots:
            raise URDFError(f"{path}: the joints form a cycle; a URDF needs one root link.")
        raise URDFError(f"{path} has {len(roots)} root links ({', '.join(roots)}); a URDF needs exactly one.")
    reached, stack = {roots[0]}, [roots[0]]
    while stack:  # every link has one parent joint at most, so each is reached once at most
        for j in children[stack.pop()]:
            reached.add(j.child)
            stack.append(j.child)
    if len(reached) != len(links):
        missing = sorted(set(links) - reached)
        raise URDFError(f"{path}: the joints form a cycle through link {missing[0]!r}.")
    return parent_joint, children, roots[0]


# ---------------------------------------------------------------- pen frame
def _words(name: str) -> list[str]:
    """Lower-case words of a name: 'jointGripper' and 'joint_gripper' both give ['joint', 'gripper']."""
    return [w.lower() for w in re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])", name)]


def _tool_rank(name: str) -> int:
    """0 for the best tool-frame names, len(_TOOL_WORDS) for names that mark no tool frame."""
    for rank, group in enumerate(_TOOL_WORDS):
        if any(w.startswith(g) if g == "grasp" else w in group for w in _words(name) for g in group):
            return rank
    return len(_TOOL_WORDS)


def _transform(xyz, rpy) -> np.ndarray:
    """4x4 transform of an URDF origin (rpy: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = xyz
    return T


def _subtree(model: URDFModel, link: str, joined) -> list[tuple[str, np.ndarray]]:
    """``link`` and the links reached from it through joints ``j`` with ``joined(j)``, breadth first in the
    URDF's joint order, each with its 4x4 transform from ``link``."""
    group = [(link, np.eye(4))]
    for lk, T in group:
        group += [(j.child, T @ _transform(j.xyz, j.rpy)) for j in model.children[lk] if joined(j)]
    return group


def _default_pen(model: URDFModel, skip_grippers: bool = True) -> str:
    """The pen frame when the user names none: a link named 'pen', else the tool frame at the chain's end.

    From the root, follow the one child joint under which the arm still moves (a revolute or continuous joint,
    not one of a gripper: one that mimics another, or is named with gripper, finger, jaw, claw, knuckle or
    thumb, unless every joint is); where two branches move, the pen frame is ambiguous.  Where none does, the
    pen is rigidly attached to that link: of the links fixed to it, the one whose name marks the best tool
    frame (pen; tcp, grasp...; tool, flange, ee, effector; tip), the farthest one among equals; else the one
    tip of that rigid subtree, or any tip when all of them are at the same place (the pen's orientation does
    not matter).
    """
    path, children = model.path, model.children
    if "pen" in model.links:
        return "pen"

    @functools.cache
    def moving(j: JointSpec) -> bool:
        gripper = skip_grippers and (j.mimic is not None or any(w in _GRIPPER_WORDS for w in _words(j.name)))
        return not gripper and (j.type in ACTUATED or any(moving(c) for c in children[j.child]))

    link = model.root
    if skip_grippers and not any(moving(j) for j in children[link]):
        return _default_pen(model, skip_grippers=False)  # an arm whose every joint is named like a gripper's
    while True:
        ahead = [j for j in children[link] if moving(j)]
        if len(ahead) > 1:
            names = ", ".join(repr(j.child) for j in ahead)
            raise PenFrameError(f"{path}: the chain branches at link {link!r} (children {names}), so the pen "
                                f"frame is ambiguous; name it with pen_frame= or --pen-frame.")
        if not ahead:
            break
        link = ahead[0].child
    # The rigid subtree below `link`: every link with its position relative to `link`, and its tips.
    rigid = [(lk, T[:3, 3]) for lk, T in _subtree(model, link, lambda j: j.type == "fixed")]
    tips = [t for t in rigid if not any(j.type == "fixed" for j in children[t[0]])]
    tool = min(rigid, key=lambda t: (_tool_rank(t[0]), -float(np.linalg.norm(t[1]))))[0]  # the first of the farthest
    if _tool_rank(tool) < len(_TOOL_WORDS):
        return tool
    if all(np.allclose(t[1], tips[0][1], rtol=0, atol=1e-9) for t in tips):
        return tips[0][0]
    names = ", ".join(repr(t[0]) for t in tips)
    raise PenFrameError(f"{path}: the chain ends at link {link!r} with several rigid tips ({names}) at different "
                        f"places, so the pen frame is ambiguous; name it with pen_frame= or --pen-frame.")


def find_pen(model: URDFModel, pen_frame: str | None) -> tuple[str, list[JointSpec]]:
    """Return the pen link and the joints from the root to it, in chain order."""
    path = model.path
    if pen_frame is not None and pen_frame not in model.links:
        raise PenFrameError(f"{path} has no link named {pen_frame!r} to use as the pen frame "
                            f"(links: {', '.join(model.links)}).")
    pen = _default_pen(model) if pen_frame is None else pen_frame
    chain: list[JointSpec] = []
    lk = pen
    while lk in model.parent_joint:
        chain.insert(0, model.parent_joint[lk])
        lk = chain[0].parent
    for j in chain:  # prismatic, planar and floating joints on it are held at zero, as joints off it
        if j.mimic is not None and j.type in ACTUATED:
            raise URDFError(f"{path}: joint {j.name!r} on the chain to the pen mimics joint {j.mimic!r}; "
                            f"fep-bullet drives every joint of the chain on its own, so pick a pen frame "
                            f"whose chain has no mimic joint.")
    driven = sum(j.type in ACTUATED for j in chain)
    if not driven:
        held = [j.name for j in chain if j.held_at is not None]
        raise URDFError(f"{path} has no revolute joint between the root link {model.root!r} and the pen {pen!r}"
                        + (f" that can move (the limits of {', '.join(held)} leave no motion)." if held else "."))
    if driven > _MAX_DOF:
        raise URDFError(f"{path}: the chain to the pen {pen!r} has {driven} revolute joints; fep-bullet drives "
                        f"at most {_MAX_DOF}.")
    if reach(chain) <= 0.0:
        first = next(j for j in chain if j.type in ACTUATED)
        raise PenFrameError(f"{path}: the pen {pen!r} sits at the origin of joint {first.name!r} (reach 0 m), so it "
                            f"cannot draw; name a link farther out with pen_frame= or --pen-frame.")
    if driven < 2:
        moving = next(j.name for j in chain if j.type in ACTUATED)
        held = [j.name for j in chain if j.held_at is not None]
        raise URDFError(f"{path}: the chain to the pen {pen!r} has one joint that can move ({moving!r}"
                        + (f"; the limits of {', '.join(held)} leave no motion" if held else "")
                        + "), and drawing on a plane needs at least two.")
    return pen, chain


def reach(chain: list[JointSpec]) -> float:
    """Sum of the joint offsets after the first actuated joint, up to the pen (m): the pen's reach."""
    first = next(i for i, j in enumerate(chain) if j.type in ACTUATED)
    return float(sum(math.sqrt(sum(x * x for x in j.xyz)) for j in chain[first + 1:]))


# ----------------------------------------------------------------- generate
def _num(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _attr(text: str) -> str:
    """An XML attribute value, escaped and always in double quotes."""
    return quoteattr(text, {'"': "&quot;"})


def _stick_rpy(d: np.ndarray) -> tuple[float, float, float]:
    """rpy that turns a cylinder's z axis along d."""
    return 0.0, math.atan2(math.hypot(d[0], d[1]), d[2]), math.atan2(d[1], d[0])


def _visual_xml(xyz, rpy, shape: str, rgba) -> str:
    name = "rgba " + _num(rgba)  # one material per colour: pybullet keys materials by name
    return (f"    <visual><origin xyz=\"{_num(xyz)}\" rpy=\"{_num(rpy)}\"/><geometry>{shape}</geometry>"
            f"<material name=\"{name}\"><color rgba=\"{_num(rgba)}\"/></material></visual>")


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix (the inverse of :func:`_transform`)."""
    pitch = -math.asin(max(-1.0, min(1.0, float(R[2, 0]))))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    return 0.0, pitch, math.atan2(-R[0, 1], R[1, 1])  # gimbal lock: put all of the turn in the yaw


def _combined_inertial(parts: list[tuple[tuple, np.ndarray]]) -> tuple | None:
    """One inertial (origin at the centre of mass, axes of the link) for inertials placed by transforms."""
    pieces = []
    for (xyz, rpy, mass, (ixx, ixy, ixz, iyy, iyz, izz)), T in parts:
        frame = T @ _transform(xyz, rpy)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        pieces.append((mass, frame[:3, 3], frame[:3, :3] @ inertia @ frame[:3, :3].T))
    if not pieces:
        return None
    total = sum(m for m, _, _ in pieces)
    com = sum(m * c for m, c, _ in pieces) / total if total > 0 else np.zeros(3)
    inertia = sum(I + m * (float(d @ d) * np.eye(3) - np.outer(d, d)) for m, c, I in pieces for d in [c - com])
    return tuple(com), (0.0, 0.0, 0.0), total, tuple(inertia[np.triu_indices(3)])  # in _INERTIA's order


def _placed(T: np.ndarray, xyz, rpy) -> tuple[tuple, tuple]:
    """xyz and rpy of a frame given in a merged link, expressed in the link it is merged into."""
    if np.array_equal(T, np.eye(4)):
        return tuple(xyz), tuple(rpy)
    M = T @ _transform(xyz, rpy)
    return tuple(M[:3, 3]), _rpy(M[:3, :3])


def generate(model: URDFModel, chain: list[JointSpec], pen: str, geometry: bool) -> str:
    """URDF text of the arm: its tree, every joint but the revolute ones of ``chain`` fixed at zero.

    Without ``geometry`` (the text for Pinocchio) every link and joint is there and no link carries a visual.
    With it (the text for pybullet) links carry simple visuals for rendering, and a link held by a fixed joint
    is merged into its parent (inertia, visuals and child joints), so that pybullet steps only the moving
    bodies; the pen link stays, for pybullet to report its frame.  No text carries a collision shape: the arm
    is alone in its world.
    """
    driven = {j.name for j in chain if j.type in ACTUATED}
    kind = {j.name: j.type if j.name in driven else "fixed" for j in model.joints}
    merged = {j.child for j in model.joints if kind[j.name] == "fixed" and j.child != pen} if geometry else set()
    radius = min(max(0.025 * reach(chain), 0.004), 0.06)
    placement: dict[str, tuple[str, np.ndarray]] = {}  # kept child link -> (kept parent, transform to its joint)
    lines = [f"<robot name={_attr(model.name)}>"]
    for link in model.links.values():
        if link.name in merged:
            continue
        # The link and the links merged into it, with their placements in it.
        group = [(model.links[lk], T) for lk, T in _subtree(model, link.name, lambda j: j.child in merged)]
        for lk, T in group:
            placement.update((j.child, (link.name, T)) for j in model.children[lk.name] if j.child not in merged)
        lines.append(f"  <link name={_attr(link.name)}>")
        inertial = link.inertial if len(group) == 1 else _combined_inertial(
            [(lk.inertial, T) for lk, T in group if lk.inertial is not None])
        if inertial is None and geometry:
            # No inertial means massless; pybullet would give the link 1 kg and 1 kg m^2 instead.
            inertial = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _MASSLESS_KG, (0.0,) * 6
        if inertial is not None:
            xyz, rpy, mass, terms = inertial
            if not any(terms):
                # A point mass (or none) on a joint's axis would leave that joint nothing to turn, and pybullet
                # would not move it: the link becomes a ball, a solid sphere of the sticks' radius; a massless one
                # a tenth of the reach across, which weighs nothing but keeps pybullet's solver well conditioned
                # (the wrists of an arm without inertials, such as rtb-data's LBR iiwa 14, then track).
                ball = radius if mass > _MASSLESS_KG else 0.1 * reach(chain)
                moment = 0.4 * max(mass, _MASSLESS_KG) * ball ** 2
                terms = (moment, 0.0, 0.0, moment, 0.0, moment)
            inertia = " ".join(f"{key}=\"{float(v)!r}\"" for key, v in zip(_INERTIA, terms))
            lines.append(f"    <inertial><origin xyz=\"{_num(xyz)}\" rpy=\"{_num(rpy)}\"/>"
                         f"<mass value=\"{float(mass)!r}\"/><inertia {inertia}/></inertial>")
        if geometry:
            for lk, T in group:
                for v in lk.visuals:
                    lines.append(_visual_xml(*_placed(T, v.xyz, v.rpy), v.shape, v.rgba))
                if lk.meshes and not lk.visuals:
                    lines.append(_visual_xml(*_placed(T, (0, 0, 0), (0, 0, 0)),
                                             f"<sphere radius=\"{1.4 * radius!r}\"/>", _GREY))
                    for j in model.children[lk.name]:
                        d = np.asarray(j.xyz, dtype=float)
                        length = float(np.linalg.norm(d))
                        if length > 1e-4:
                            lines.append(_visual_xml(*_placed(T, d / 2, _stick_rpy(d)),
                                                     f"<cylinder radius=\"{radius!r}\" length=\"{length!r}\"/>", _GREY))
            if link.name == pen and not link.visuals:
                lines.append(_visual_xml((0, 0, 0), (0, 0, 0), f"<sphere radius=\"{1.6 * radius!r}\"/>", _RED))
        lines.append("  </link>")
    for j in model.joints:
        if j.child in merged:
            continue
        parent, T = placement[j.child]
        xyz, rpy = _placed(T, j.xyz, j.rpy)
        body = [f"<parent link={_attr(parent)}/><child link={_attr(j.child)}/>",
                f"<origin xyz=\"{_num(xyz)}\" rpy=\"{_num(rpy)}\"/>"]
        if kind[j.name] != "fixed":
            body.append(f"<axis xyz=\"{_num(j.axis)}\"/>")
            bounds = f"lower=\"{j.lower!r}\" upper=\"{j.upper!r}\" " if kind[j.name] == "revolute" else ""
            effort, velocity = (v if math.isfinite(v) else 0.0 for v in (j.effort, j.velocity))
            body.append(f"<limit {bounds}effort=\"{effort!r}\" velocity=\"{velocity!r}\"/>")
            if j.damping is not None:
                body.append(f"<dynamics damping=\"{j.damping!r}\" friction=\"{j.friction!r}\"/>")
        lines.append(f"  <joint name={_attr(j.name)} type=\"{kind[j.name]}\">{''.join(body)}</joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
