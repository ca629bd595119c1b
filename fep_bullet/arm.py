"""The arm: a URDF serial chain, its pen frame, its kinematics and its canvas plane.

``Arm.from_urdf`` reads a URDF file three times, each for its own purpose:

1. our own XML pass (``xml.etree``) checks the structure and finds the chain
   from the root link to the pen, so that every problem gets a sentence that
   names the file and the element at fault;
2. yourdfpy checks that the file is a URDF it can load (and serves as an
   independent forward-kinematics reference in the tests).  The package's own
   default arm, recognised by its sha256, skips this check: the tests load it
   with yourdfpy, and skipping it keeps trimesh and scipy (about 85 MB) out of
   every learning process that uses the default arm;
3. Pinocchio builds the kinematic model used for every pen position.

Units: metres, radians, seconds.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import InputError, PenFrameError, URDFError

__all__ = ["Arm", "JointSpec", "default_urdf", "DEFAULT_POSTURE", "DEFAULT_URDF_SHA256"]

#: Initial posture of the default arm (rad): shoulder -pi/12, elbow 2*pi/3,
#: as in the authors' notebook.  The pen then starts at (sqrt(2)/2, sqrt(2)/2, 0) m.
DEFAULT_POSTURE = (-math.pi / 12.0, 2.0 * math.pi / 3.0)

_ACTUATED = ("revolute", "continuous")
_MAX_URDF_BYTES = 16 * 1024 * 1024
# What the native code behind from_urdf survives; past each limit, fuzzing (tests/test_fuzz.py)
# found a crash, a failure inside pybullet, or a blow-up in time or memory.
_MAX_ELEMENTS = 100_000   # every parser holds the whole XML tree
_MAX_DEPTH = 64           # a URDF nests about 5 deep
_MAX_JOINTS = 127         # pybullet's joint-state buffers hold 128 joints
_MAX_DOF = 64             # Pinocchio's data grows as (degrees of freedom) ** 3
_MAX_NAME_BYTES = 255     # pybullet copies names into fixed-size buffers
_MAX_LINE_BYTES = 8191    # pybullet reads the file in lines of at most 8191 bytes and splits longer ones
_MAX_PATH_BYTES = 1023    # pybullet's file-name buffers hold 1024 bytes
_MAX_MAGNITUDE = 1e6      # m, kg, kg m^2 or rad: larger origins, axes, sizes, masses or inertias are absurd
_MESH_SUFFIXES = (".stl", ".obj")  # pybullet's COLLADA (.dae) reader crashes on malformed files
_DOF = {"revolute": 1, "continuous": 1, "prismatic": 1, "fixed": 0, "planar": 3, "floating": 6}
_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")  # what C's atof reads whole
_CONTACT = ("inertia_scaling", "lateral_friction", "rolling_friction", "restitution", "spinning_friction",
            "stiffness", "damping")  # pybullet's <contact> settings, each needing a value
_SHAPES = {"box": (("size", 3),), "sphere": (("radius", 1),), "cylinder": (("radius", 1), ("length", 1)),
           "mesh": ()}


#: sha256 of the shipped ``planar_2dof.urdf`` (``tests/test_arm.py`` keeps it true).
DEFAULT_URDF_SHA256 = "57ff2567856447367c8be5af5f71885a6e670bd123370c44750c28362a01cbab"


def default_urdf() -> Path:
    """Path of the default arm, ``planar_2dof.urdf``, as installed with the package."""
    return Path(str(resources.files("fep_bullet.urdf").joinpath("planar_2dof.urdf")))


@dataclass(frozen=True)
class JointSpec:
    """One joint of the URDF as our XML pass reads it."""

    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float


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
    if not _NUMBER.fullmatch(text.strip()):  # Python also reads '1_0' and non-ASCII digits, unlike pybullet
        raise URDFError(f"{path}: {what} is {text!r}, not a number.")
    return value


def _vector(text: str | None, what: str, path: Path, default: tuple[float, ...],
            bound: bool = False, required: bool = False) -> tuple[float, ...]:
    if text is None:
        if required:
            raise URDFError(f"{path}: {what} is missing.")
        return default
    parts = [p for p in text.split(" ") if p]  # pybullet splits on spaces only
    if len(parts) != len(default):
        raise URDFError(f"{path}: {what} is {text!r}, expected {len(default)} numbers.")
    values = tuple(_float(p, what, path) for p in parts)
    if bound and any(abs(v) > _MAX_MAGNITUDE for v in values):
        raise URDFError(f"{path}: {what} is {text!r}, beyond the {_MAX_MAGNITUDE:g} that an arm could need.")
    return values


def _origin(el: ET.Element | None, what: str, path: Path) -> None:
    if el is not None:
        _vector(el.get("xyz"), f"{what} origin xyz", path, (0.0, 0.0, 0.0), bound=True)
        _vector(el.get("rpy"), f"{what} origin rpy", path, (0.0, 0.0, 0.0), bound=True)


def _read_xml(path: Path, raw: bytes) -> ET.Element:
    """Parse the bytes pybullet, yourdfpy and Pinocchio will all read; refuse what one of them cannot survive."""
    if b"<!ENTITY" in raw or b"<!entity" in raw:
        raise URDFError(f"{path} declares XML entities, which a URDF never needs; refusing to expand them.")
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise URDFError(f"{path} holds a NUL byte at offset {nul}; a URDF is UTF-8 text.")
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise URDFError(f"{path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}).") from None
    for number, line in enumerate(raw.split(b"\n"), start=1):
        if len(line) > _MAX_LINE_BYTES:
            raise URDFError(f"{path}: line {number} is {len(line)} bytes long, more than the "
                            f"{_MAX_LINE_BYTES} bytes per line that pybullet reads unbroken.")
        if b"\r" in line.rstrip(b"\r"):
            raise URDFError(f"{path}: line {number} holds a carriage return before its end, "
                            f"where pybullet would cut the line.")
    parser = ET.XMLPullParser(events=("start", "end"))
    root, depth, count = None, 0, 0
    try:
        for chunk in [raw[i:i + (1 << 16)] for i in range(0, len(raw), 1 << 16)] + [b""]:
            if chunk:
                parser.feed(chunk)
            else:
                parser.close()
            for event, el in parser.read_events():
                if event == "end":
                    depth -= 1
                    continue
                root = el if root is None else root
                depth, count = depth + 1, count + 1
                if depth > _MAX_DEPTH:
                    raise URDFError(f"{path} nests elements more than {_MAX_DEPTH} deep, "
                                    f"too deep to be a URDF.")
                if count > _MAX_ELEMENTS:
                    raise URDFError(f"{path} has more than {_MAX_ELEMENTS} XML elements, too many for a URDF.")
    except ET.ParseError as exc:
        raise URDFError(f"{path} is not well-formed XML ({exc}).") from None
    except RecursionError:
        raise URDFError(f"{path} is nested too deeply to be a URDF.") from None
    return root


def _name(el: ET.Element, what: str, path: Path) -> str | None:
    name = el.get("name")
    if name and len(name.encode()) > _MAX_NAME_BYTES:
        raise URDFError(f"{path}: a {what} name is {len(name.encode())} bytes long, more than the "
                        f"{_MAX_NAME_BYTES} that pybullet can hold.")
    return name


def _mesh_file(path: Path, filename: str, what: str) -> None:
    """The mesh must be an .stl or .obj file that pybullet finds where it looks for it."""
    if Path(filename).suffix.lower() not in _MESH_SUFFIXES:
        raise URDFError(f"{path}: {what} mesh {filename!r} is not an .stl or .obj file, the mesh "
                        f"formats pybullet reads safely.")
    name = filename
    for prefix in ("file://", "package://", "model://"):
        name = name[len(prefix):] if name.startswith(prefix) else name
    folder = str(path.parent)
    if len(os.fsencode(folder)) + len(os.fsencode(name)) + 16 > _MAX_PATH_BYTES:
        raise URDFError(f"{path}: {what} mesh file name {filename[:40]!r}... is too long for pybullet.")
    # pybullet tries these places in turn (UrdfFindMeshFile).
    prefixes = ["", "./", "../", "../../"] + [folder[:i] + "/" for i, c in enumerate(folder + "/") if c == "/"]
    found = [p + name for p in prefixes if os.path.exists(p + name)]
    if not found:
        raise URDFError(f"{path}: {what} mesh file {filename!r} does not exist.")
    if not all(os.path.isfile(f) for f in found):
        raise URDFError(f"{path}: {what} mesh {filename!r} is not a regular file.")


def _check_link(path: Path, el: ET.Element, name: str) -> None:
    """Inertia and geometry of a link: present where pybullet needs them, finite and of sane size."""
    for inertial in el.findall("inertial"):
        what = f"link {name!r} inertial"
        _origin(inertial.find("origin"), what, path)
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        if mass is None or inertia is None:
            raise URDFError(f"{path}: {what} needs both a <mass> and an <inertia>.")
        m = _float(mass.get("value"), f"{what} mass", path)
        if not 0.0 <= m <= _MAX_MAGNITUDE:
            raise URDFError(f"{path}: {what} mass is {m} kg, outside [0, {_MAX_MAGNITUDE:g}].")
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            v = _float(inertia.get(key), f"{what} {key}", path)
            if abs(v) > _MAX_MAGNITUDE or (key in ("ixx", "iyy", "izz") and v < 0):
                raise URDFError(f"{path}: {what} {key} is {v} kg m^2, outside "
                                f"[{0 if key[1] == key[2] else -_MAX_MAGNITUDE:g}, {_MAX_MAGNITUDE:g}].")
    for contact in el.findall("contact"):
        for setting in contact:
            if setting.tag in _CONTACT:
                _float(setting.get("value"), f"link {name!r} contact {setting.tag} value", path)
    for part in ("visual", "collision"):
        for item in el.findall(part):
            what = f"link {name!r} {part}"
            _origin(item.find("origin"), what, path)
            if part == "visual" and any(not m.get("name") for m in item.findall("material")):
                raise URDFError(f"{path}: {what} has a <material> without a name.")
            geometry = item.find("geometry")
            if geometry is None or len(geometry) == 0:
                raise URDFError(f"{path}: {what} has no <geometry> shape.")
            for shape in geometry:
                if shape.tag not in _SHAPES:
                    raise URDFError(f"{path}: {what} has an unknown geometry <{shape.tag}>.")
                for attr, n in _SHAPES[shape.tag]:
                    values = _vector(shape.get(attr), f"{what} {shape.tag} {attr}", path, (0.0,) * n,
                                     bound=True, required=True)
                    if min(values) < 0:
                        raise URDFError(f"{path}: {what} {shape.tag} {attr} is negative.")
                if shape.tag == "mesh":
                    filename = shape.get("filename")
                    if not filename:
                        raise URDFError(f"{path}: {what} mesh has no filename.")
                    _vector(shape.get("scale"), f"{what} mesh scale", path, (1.0, 1.0, 1.0), bound=True)
                    _mesh_file(path, filename, what)


def _check_with_yourdfpy(path: Path) -> None:
    """Raise URDFError unless yourdfpy can load the file."""
    try:
        import yourdfpy

        yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                           build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises many kinds; report them as one
        raise URDFError(f"{path} is not a URDF that yourdfpy can load ({type(exc).__name__}: {exc}).") from None


def _parse_structure(path: Path) -> tuple[list[str], list[JointSpec]]:
    """Read links and joints; raise URDFError for anything malformed."""
    if len(os.fsencode(str(path))) > _MAX_PATH_BYTES:
        raise URDFError(f"URDF path {str(path)[:60]}... is longer than the {_MAX_PATH_BYTES} bytes pybullet accepts.")
    try:
        if not path.exists():
            raise URDFError(f"URDF file {path} does not exist.")
        if not path.is_file():
            raise URDFError(f"URDF path {path} is not a file.")
        size = path.stat().st_size
        if size > _MAX_URDF_BYTES:
            raise URDFError(f"{path} is {size} bytes, more than the {_MAX_URDF_BYTES}-byte limit for a URDF.")
        raw = path.read_bytes()
    except OSError as exc:  # a file name too long for the file system, no permission ...
        raise URDFError(f"cannot read URDF file {path} ({exc.strerror or exc}).") from None
    root = _read_xml(path, raw)
    if root.tag != "robot":
        raise URDFError(f"{path} is not a URDF: its root element is <{root.tag}>, not <robot>.")
    _name(root, "robot", path)

    link_els, joint_els = root.findall("link"), root.findall("joint")
    if len(joint_els) > _MAX_JOINTS or len(link_els) > _MAX_JOINTS + 1:
        raise URDFError(f"{path} has {len(link_els)} links and {len(joint_els)} joints; pybullet "
                        f"handles at most {_MAX_JOINTS} joints.")
    links: list[str] = []
    for el in link_els:
        name = _name(el, "link", path)
        if not name:
            raise URDFError(f"{path}: a <link> has no name.")
        if name in links:
            raise URDFError(f"{path}: link name {name!r} is used twice.")
        _check_link(path, el, name)
        links.append(name)
    if not links:
        raise URDFError(f"{path} has no <link>.")

    joints: list[JointSpec] = []
    seen: set[str] = set()
    for el in joint_els:
        name = _name(el, "joint", path)
        jtype = el.get("type")
        if not name:
            raise URDFError(f"{path}: a <joint> has no name.")
        if name in seen:
            raise URDFError(f"{path}: joint name {name!r} is used twice.")
        seen.add(name)
        if jtype not in ("revolute", "continuous", "prismatic", "fixed", "floating", "planar"):
            raise URDFError(f"{path}: joint {name!r} has unknown type {jtype!r}.")
        parent_el, child_el = el.find("parent"), el.find("child")
        parent = parent_el.get("link") if parent_el is not None else None
        child = child_el.get("link") if child_el is not None else None
        if not parent or not child:
            raise URDFError(f"{path}: joint {name!r} needs a <parent link=...> and a <child link=...>.")
        for role, lk in (("parent", parent), ("child", child)):
            if lk not in links:
                raise URDFError(f"{path}: joint {name!r} names {role} link {lk!r}, which is not defined.")
        _origin(el.find("origin"), f"joint {name!r}", path)
        axis_el = el.find("axis")
        axis = _vector(axis_el.get("xyz") if axis_el is not None else None, f"joint {name!r} axis", path,
                       (1.0, 0.0, 0.0), bound=True, required=axis_el is not None)  # pybullet: <axis/> is garbage
        dynamics = el.find("dynamics")
        if dynamics is not None:
            if dynamics.get("damping") is None and dynamics.get("friction") is None:
                raise URDFError(f"{path}: joint {name!r} has a <dynamics> with neither damping nor friction.")
            for key in ("damping", "friction"):
                _float(dynamics.get(key), f"joint {name!r} dynamics {key}", path, 0.0)
        lower, upper, effort, velocity = -math.inf, math.inf, math.inf, math.inf
        limit = el.find("limit")
        if jtype in ("revolute", "prismatic"):
            if limit is None:
                raise URDFError(f"{path}: {jtype} joint {name!r} has no <limit>.")
            lower = _float(limit.get("lower"), f"joint {name!r} limit lower", path, 0.0)
            upper = _float(limit.get("upper"), f"joint {name!r} limit upper", path, 0.0)
            if lower > upper:
                raise URDFError(f"{path}: joint {name!r} has lower limit {lower} above upper limit {upper}.")
        if limit is not None:
            effort = _float(limit.get("effort"), f"joint {name!r} limit effort", path, math.inf)
            velocity = _float(limit.get("velocity"), f"joint {name!r} limit velocity", path, math.inf)
            if effort < 0 or velocity < 0:
                raise URDFError(f"{path}: joint {name!r} has a negative effort or velocity limit.")
        if jtype in _ACTUATED:
            norm = math.sqrt(sum(a * a for a in axis))
            if norm < 1e-9:
                raise URDFError(f"{path}: joint {name!r} has a zero axis.")
            axis = tuple(a / norm for a in axis)
        joints.append(JointSpec(name, jtype, parent, child, axis, lower, upper, effort, velocity))
    dof = sum(_DOF[j.type] for j in joints)
    if dof > _MAX_DOF:
        raise URDFError(f"{path} has {dof} degrees of freedom; fep-bullet handles at most {_MAX_DOF}.")
    return links, joints


def _chain_to_pen(path: Path, links: list[str], joints: list[JointSpec],
                  pen_frame: str | None) -> tuple[str, list[JointSpec]]:
    """Return the pen link and the joints from the root to it, in chain order."""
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
    root = roots[0]
    # Every link must be reachable from the root (no cycle hidden off the tree).
    reached, stack = {root}, [root]
    while stack:
        for j in children[stack.pop()]:
            if j.child in reached:
                raise URDFError(f"{path}: the joints form a cycle through link {j.child!r}.")
            reached.add(j.child)
            stack.append(j.child)
    if len(reached) != len(links):
        missing = sorted(set(links) - reached)
        raise URDFError(f"{path}: the joints form a cycle through link {missing[0]!r}.")

    if pen_frame is None:
        if "pen" in links:
            pen = "pen"
        else:
            pen = root
            while children[pen]:
                if len(children[pen]) > 1:
                    names = ", ".join(repr(j.child) for j in children[pen])
                    raise PenFrameError(
                        f"{path}: the chain branches at link {pen!r} (children {names}), so the pen "
                        f"frame is ambiguous; name it with pen_frame= or --pen-frame.")
                pen = children[pen][0].child
    else:
        if pen_frame not in links:
            raise PenFrameError(f"{path} has no link named {pen_frame!r} to use as the pen frame "
                                f"(links: {', '.join(links)}).")
        pen = pen_frame

    chain: list[JointSpec] = []
    lk = pen
    while lk in parent_joint:
        j = parent_joint[lk]
        chain.append(j)
        lk = j.parent
    chain.reverse()
    for j in chain:
        if j.type in ("prismatic", "floating", "planar"):
            raise URDFError(f"{path}: joint {j.name!r} on the chain to the pen is {j.type}; "
                            f"fep-bullet drives chains of revolute joints only.")
    if not any(j.type in _ACTUATED for j in chain):
        raise URDFError(f"{path} has no revolute joint between the root link {root!r} and the pen {pen!r}.")
    return pen, chain


class Arm:
    """A serial chain of revolute joints ending in a pen, with its canvas plane.

    Build it with :meth:`Arm.from_urdf`.  Joint vectors ``q`` are in radians, in
    the order of :attr:`joint_names` (chain order, base to pen).  Joints that are
    not on the chain to the pen are held at Pinocchio's neutral position.
    """

    def __init__(self, *, urdf_path: Path, pen_frame: str, joints: list[JointSpec],
                 initial_posture: np.ndarray, model, pin_joint_ids: list[int],
                 canvas_normal: np.ndarray | None = None) -> None:
        import pinocchio as pin

        self._pin = pin
        self.urdf_path = urdf_path
        self.pen_frame = pen_frame
        self.joints = tuple(joints)
        self.joint_names = tuple(j.name for j in joints)
        self.n_joints = len(joints)
        self.lower = np.array([j.lower for j in joints], dtype=float)
        self.upper = np.array([j.upper for j in joints], dtype=float)
        self.velocity_limits = np.array([j.velocity for j in joints], dtype=float)
        self.effort_limits = np.array([j.effort for j in joints], dtype=float)
        self.model = model
        self.data = model.createData()
        self._frame_id = model.getFrameId(pen_frame)
        self._joint_ids = list(pin_joint_ids)
        self._idx_q = [model.joints[i].idx_q for i in pin_joint_ids]
        self._idx_v = [model.joints[i].idx_v for i in pin_joint_ids]
        self._nq = [model.joints[i].nq for i in pin_joint_ids]
        self._q_full = pin.neutral(model).copy()
        # The fast path: every configuration coordinate is one of our joint angles.
        self._direct = (model.nq == self.n_joints and all(n == 1 for n in self._nq)
                        and self._idx_q == list(range(self.n_joints)))
        q0 = np.asarray(initial_posture, dtype=float)
        self.initial_posture = q0
        self.pen_start = self.pen_position(q0)
        if canvas_normal is None:
            # The first actuated joint's axis, expressed in the world at the start posture.
            pin.forwardKinematics(model, self.data, self._full(q0))
            rot = self.data.oMi[self._joint_ids[0]].rotation
            canvas_normal = rot @ np.asarray(joints[0].axis, dtype=float)
        n = np.asarray(canvas_normal, dtype=float)
        n = n / np.linalg.norm(n)
        u = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if np.linalg.norm(u) < 1e-6:
            u = np.array([0.0, 1.0, 0.0]) - n[1] * n
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        self.canvas_normal, self.canvas_u, self.canvas_v = n, u, v
        self._basis = np.stack([u, v], axis=1)  # (3, 2)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_urdf(cls, path: str | os.PathLike | None = None, pen_frame: str | None = None,
                  initial_posture: np.ndarray | list[float] | None = None,
                  canvas_normal: np.ndarray | None = None) -> "Arm":
        """Load an arm from a URDF file.

        Parameters
        ----------
        path
            URDF file; ``None`` means the default arm (:func:`default_urdf`).
        pen_frame
            Name of the link that carries the pen.  By default a link named
            ``pen``, otherwise the tip of the chain (an error if the tree branches).
        initial_posture
            Joint angles (rad) of the start posture, shape (n_joints,).  Default:
            :data:`DEFAULT_POSTURE` for a 2-joint arm, otherwise each joint at 0
            clipped into its limits.
        canvas_normal
            Normal of the canvas plane in world coordinates; default: the first
            joint's axis at the start posture.
        """
        path = default_urdf() if path is None else Path(path)
        links, joints = _parse_structure(path)
        pen, chain = _chain_to_pen(path, links, joints, pen_frame)
        actuated = [j for j in chain if j.type in _ACTUATED]
        if hashlib.sha256(path.read_bytes()).hexdigest() != DEFAULT_URDF_SHA256:
            _check_with_yourdfpy(path)
        import pinocchio as pin

        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:
            raise URDFError(f"{path} could not be built by Pinocchio ({exc}).") from None
        if not model.existFrame(pen):
            raise PenFrameError(f"{path}: Pinocchio has no frame named {pen!r}.")
        ids = []
        for j in actuated:
            if not model.existJointName(j.name):
                raise URDFError(f"{path}: Pinocchio did not build joint {j.name!r}.")
            ids.append(model.getJointId(j.name))
        n = len(actuated)
        if initial_posture is None:
            if n == len(DEFAULT_POSTURE):
                q0 = np.array(DEFAULT_POSTURE)
            else:
                q0 = np.zeros(n)
            lo = np.array([j.lower for j in actuated])
            hi = np.array([j.upper for j in actuated])
            q0 = np.clip(q0, lo, hi)
        else:
            q0 = np.asarray(initial_posture, dtype=float)
            if q0.shape != (n,) or not np.all(np.isfinite(q0)):
                raise InputError(f"initial_posture must be {n} finite angles for {path}, got {q0.tolist()}.")
            for j, a in zip(actuated, q0):
                if not j.lower <= a <= j.upper:
                    raise InputError(f"initial_posture {a} rad of joint {j.name!r} is outside its limits "
                                     f"[{j.lower}, {j.upper}].")
        return cls(urdf_path=path, pen_frame=pen, joints=actuated, initial_posture=q0,
                   model=model, pin_joint_ids=ids, canvas_normal=canvas_normal)

    # ------------------------------------------------------------- kinematics
    def _full(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration vector for our joint angles ``q`` (n_joints,)."""
        if self._direct:
            return q
        full = self._q_full
        for a, iq, nq in zip(q, self._idx_q, self._nq):
            if nq == 1:
                full[iq] = a
            else:  # continuous joint: (cos, sin)
                full[iq] = math.cos(a)
                full[iq + 1] = math.sin(a)
        return full

    def _check_q(self, q: np.ndarray, ndim: int) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim != ndim or q.shape[-1] != self.n_joints:
            want = "(n_joints,)" if ndim == 1 else "(T, n_joints)"
            raise InputError(f"joint angles must have shape {want} with n_joints = {self.n_joints}, "
                             f"got {q.shape}.")
        if not np.all(np.isfinite(q)):
            raise InputError("joint angles contain NaN or inf.")
        return q

    def pen_position(self, q: np.ndarray) -> np.ndarray:
        """Pen position in world coordinates (m), shape (3,), for joint angles ``q`` (rad)."""
        q = self._check_q(q, 1)
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, self._full(q))
        return pin.updateFramePlacement(self.model, self.data, self._frame_id).translation.copy()

    def pen_positions(self, qs: np.ndarray) -> np.ndarray:
        """Pen positions (m), shape (T, 3), for a joint trajectory ``qs`` of shape (T, n_joints)."""
        qs = self._check_q(qs, 2)
        return self._pen_positions_unchecked(qs)

    def _pen_positions_unchecked(self, qs: np.ndarray) -> np.ndarray:
        pin, model, data, fid = self._pin, self.model, self.data, self._frame_id
        fk, upd, full, direct = pin.forwardKinematics, pin.updateFramePlacement, self._full, self._direct
        pts: list[np.ndarray] = []
        append = pts.append
        for q in qs:
            fk(model, data, q if direct else full(q))
            append(upd(model, data, fid).translation)  # a new array per call, not a view
        return np.array(pts) if pts else np.empty((0, 3))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian of the pen's linear velocity in world axes (m/rad), shape (3, n_joints)."""
        q = self._check_q(q, 1)
        pin = self._pin
        J = pin.computeFrameJacobian(self.model, self.data, self._full(q), self._frame_id,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J[:3, self._idx_v].copy()

    # ----------------------------------------------------------------- canvas
    def project(self, points: np.ndarray) -> np.ndarray:
        """Canvas coordinates (m) of world points: shape (..., 3) -> (..., 2).

        The origin is the pen's start position; axes are :attr:`canvas_u` and
        :attr:`canvas_v`, which span the plane normal to :attr:`canvas_normal`.
        """
        points = np.asarray(points, dtype=float)
        return (points - self.pen_start) @ self._basis

    def describe(self) -> str:
        """A human-readable summary: joints and limits, pen frame, canvas plane, pen start."""
        lines = [f"URDF: {self.urdf_path}", f"pen frame: {self.pen_frame}",
                 f"actuated joints ({self.n_joints}, base to pen):"]
        for j, q0 in zip(self.joints, self.initial_posture):
            lines.append(f"  {j.name:<16} {j.type:<10} axis {tuple(round(a, 4) for a in j.axis)}  "
                         f"limits [{j.lower:.4g}, {j.upper:.4g}] rad  velocity {j.velocity:.4g} rad/s  "
                         f"effort {j.effort:.4g} N m  start {q0:.4f} rad")
        fmt = lambda v: "(" + ", ".join(f"{x:.4f}" for x in v) + ")"  # noqa: E731
        lines.append(f"canvas plane: normal {fmt(self.canvas_normal)}, u {fmt(self.canvas_u)}, "
                     f"v {fmt(self.canvas_v)}, origin at the pen start")
        lines.append(f"pen start: {fmt(self.pen_start)} m")
        return "\n".join(lines)
