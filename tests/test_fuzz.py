"""Property-based fuzzing of every file and value a user hands to fep-bullet.

The property, for each kind of input: it either loads, or raises one of the
documented error types with a one-line message, quickly and without a large
memory growth.  No other exception, no hang, no crash inside pybullet,
Pinocchio or yourdfpy.

* URDF text -> ``Arm.from_urdf`` (``URDFError``; ``InputError`` for a bad
  posture).  An accepted arm must also load into pybullet through
  ``DrawingEnv``, run a few zero commands and give finite angles and pen paths.
* configuration values and TOML text -> ``config.from_dict`` / ``read_toml``
  (``ConfigError``, naming the key).
* ``repertoire.npz`` -> ``Repertoire.load`` (``RepertoireFileError``; never
  unpickles), ARFF / MAT data files -> ``letters.load`` (``DataError``) and the
  classifier file -> ``LetterClassifier.load`` (``DataError``).

Every test is derandomized (the same examples on every run) and keeps no
example database.  The example counts are those of the ``thorough`` Hypothesis
profile (``pytest -m fuzz --hypothesis-profile thorough``, as .ci/run does); the
default ``fast`` profile tries a twentieth of them.  The number of examples tried per input kind is printed at
the end of the module.  Hand-made pathological URDFs (entity bombs, deep
nesting, huge files, meshes pybullet cannot read ...) run in a child process,
so that a crash there is reported instead of killing the test session.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import datetime
import faulthandler
import io
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import time
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from hypothesis import example, given, settings
from hypothesis import strategies as st

from controllers.errors import ParameterError
from controllers.repertoire import Repertoire, RepertoireFileError
from controllers.reservoir import Reservoir, ReservoirConfig
from fep_bullet import Arm, DrawingEnv, default_urdf, letters
from fep_bullet import config as run_config
from fep_bullet.canvas import CanvasConfig
from fep_bullet.classifier import LetterClassifier
from fep_bullet.errors import USER_ERRORS, ConfigError, DataError, InputError, URDFError

from helpers import branching_urdf, continuous_urdf, planar_3dof_urdf, spatial_3dof_urdf

pytestmark = pytest.mark.fuzz  # every test here: .ci/run runs them again at the thorough profile

HERE = Path(__file__).resolve().parent
TIME_LIMIT = 2.0  # CPU seconds per input (CPU time, so that a busy shared machine does not fail the test)
WALL_LIMIT = 10.0  # wall-clock seconds per input: catches an input that blocks without using the CPU
MEMORY_LIMIT = 200 * 1024 * 1024  # bytes of peak RSS growth per input
HANG_GUARD = 60.0  # seconds: past this a stuck input dumps every thread's stack and ends the run

#: Examples tried per input kind, and how they ended; printed at the end of the module.
COUNTS: collections.Counter[tuple[str, str]] = collections.Counter()


def fuzz(n: int):
    """The settings of a test of `n` examples at the ``thorough`` profile (tests/conftest.py): the active
    profile's max_examples / 100 of them (at least 2), derandomized, no database, no deadline."""
    return settings(max_examples=max(2, round(n * settings.default.max_examples / 100)))


def peak_rss() -> int:
    """Peak resident set size of this process, in bytes (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def current_rss() -> int:
    """Current resident set size in bytes (Linux); falls back to the peak elsewhere."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return peak_rss()


def assert_one_sentence(exc: BaseException) -> None:
    """A user error carries one line ending in a full stop."""
    msg = str(exc)
    assert msg and msg == msg.strip() and "\n" not in msg and "\r" not in msg, repr(msg)
    assert msg.endswith("."), repr(msg)
    assert "Traceback" not in msg and len(msg) < 20_000, repr(msg[:300])


def guarded(kind: str, call, allowed: tuple[type[BaseException], ...]):
    """Run ``call()``; a documented error is fine, anything else fails the test.

    Checks the time (CPU and wall clock) and the growth of the peak RSS (memory
    actually touched, native code included; tracemalloc would also count the
    multi-gigabyte buffers that numpy and scipy reserve, untouched, for a corrupt
    size field before failing on the missing data).  Counts the outcome under
    ``kind`` and returns the result (``None`` if a documented error was raised).
    """
    rss0, t0, cpu0 = peak_rss(), time.perf_counter(), time.process_time()
    faulthandler.dump_traceback_later(HANG_GUARD, exit=True)
    try:
        result = call()
        outcome = "accepted"
    except allowed as exc:
        assert_one_sentence(exc)
        result, outcome = None, f"refused ({type(exc).__name__})"
    finally:
        faulthandler.cancel_dump_traceback_later()
    elapsed, cpu, grown = time.perf_counter() - t0, time.process_time() - cpu0, peak_rss() - rss0
    COUNTS[kind, outcome] += 1
    assert cpu < TIME_LIMIT and elapsed < WALL_LIMIT, f"{kind}: took {cpu:.2f} s of CPU, {elapsed:.2f} s in all"
    assert grown < MEMORY_LIMIT, f"{kind}: peak RSS grew by {grown / 2**20:.0f} MB"
    return result


@pytest.fixture(scope="module", autouse=True)
def report(request):
    """Print the examples tried per input kind, and check the whole module leaked no memory."""
    DrawingEnv.from_urdf().close()  # import pybullet, Pinocchio and yourdfpy before the baseline
    rss0 = current_rss()
    yield
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    kinds = sorted({k for k, _ in COUNTS})
    if reporter is not None and capture is not None and kinds:
        with capture.global_and_fixture_disabled():
            reporter.write_line("")
            reporter.write_line("fuzz examples per input kind:")
            for kind in kinds:
                ends = ", ".join(f"{n} {o}" for (k, o), n in sorted(COUNTS.items()) if k == kind)
                total = sum(n for (k, _), n in COUNTS.items() if k == kind)
                reporter.write_line(f"  {kind:<26} {total:>5}  ({ends})")
    grown = current_rss() - rss0
    assert grown < MEMORY_LIMIT, f"the fuzz tests grew the resident memory by {grown / 2**20:.0f} MB"


def populate(folder: Path) -> Path:
    """Put in ``folder`` the mesh files that the URDF inputs may point at."""
    folder.mkdir(exist_ok=True)
    rng = np.random.default_rng(7)
    (folder / "junk.stl").write_bytes(rng.bytes(600))
    (folder / "junk.obj").write_bytes(rng.bytes(600))
    (folder / "empty.stl").write_bytes(b"")
    (folder / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (folder / "bad.dae").write_text("<COLLADA><asset/></COLLADA>")  # pybullet segfaults on this one
    (folder / "dir.stl").mkdir(exist_ok=True)  # pybullet aborts on a directory
    return folder


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A folder for every generated file."""
    return populate(tmp_path_factory.mktemp("fuzz"))


_serial = iter(range(10**9))


def fresh(folder: Path, suffix: str) -> Path:
    """A new file name in ``folder`` (pybullet and the parsers never see a name twice)."""
    return folder / f"case{next(_serial):06d}{suffix}"


def discard(*paths: Path) -> None:
    """Remove the inputs of a passed example, so that thousands of them do not pile up (a failed one stays)."""
    for path in paths:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


# ==========================================================================
# 1. URDF text
# ==========================================================================

SEEDS = {
    "default": default_urdf().read_text(),
    "planar3": planar_3dof_urdf(),
    "spatial3": spatial_3dof_urdf(),
    "continuous": continuous_urdf(),
    "branching": branching_urdf(),
}
_TREES = {name: ET.fromstring(text) for name, text in SEEDS.items()}

ATTRIBUTES = ["name", "type", "link", "xyz", "rpy", "value", "size", "radius", "length", "filename", "scale",
              "lower", "upper", "effort", "velocity", "ixx", "ixy", "iyy", "izz", "rgba", "joint", "damping"]
TAGS = ["robot", "link", "joint", "parent", "child", "origin", "axis", "limit", "inertial", "mass", "inertia",
        "visual", "collision", "geometry", "box", "sphere", "cylinder", "mesh", "capsule", "material", "color",
        "dynamics", "mimic", "transmission", "gazebo", "contact", "lateral_friction", "x"]
NUMBERS = ["0", "-0", "1", "-1", "0.5", "3.2", "1e6", "1000001", "-1e6", "1e308", "-1e308", "1e-320", "1e400",
           "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1_0", "0x10", "1e", "--1", "+1", "\u0663",
           "1" * 400, "0 0 0", "0 0 1", "1 0 0", "1 2", "1 2 3 4", "nan 0 0", "0 inf 0", "1e308 1e308 1e308",
           "1e7 0 0", "-1 -1 -1", "0.1 0.1 0.1", "1 1 1 1", "0 0 1e-12", "0\t0\t1", "1_0 0 0", " 1  0  0 "]
WORDS = ["", " ", "\t", "abc", "\u2603", "a" * 300, "p" * 5000, "base_link", "base", "link_1", "link_2", "l1",
         "l2", "pen", "ghost", "shoulder", "elbow", "j1", "revolute", "continuous", "fixed", "prismatic",
         "floating", "planar", "spherical", "junk.stl", "junk.obj", "tri.obj", "empty.stl", "bad.dae", "dir.stl",
         "missing.stl", "package://junk.stl", "file://junk.stl", "../junk.stl", "/dev/zero", "x" * 2000 + ".stl",
         "'", '"', "<", "&", "]]>", "a\nb", "a\rb"]
SNIPPETS = [
    '<link name="extra"/>',
    '<link name="extra"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
    'izz="1"/></inertial></link>',
    '<joint name="extra_joint" type="fixed"><parent link="pen"/><child link="extra"/></joint>',
    '<joint name="loose" type="floating"><parent link="base"/><child link="extra"/></joint>',
    '<joint name="loop" type="revolute"><parent link="pen"/><child link="base_link"/>'
    '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>',
    '<inertial><mass value="1"/></inertial>',
    '<inertial><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>',
    '<inertial><mass/><inertia/></inertial>',
    '<visual><geometry/></visual>',
    '<collision><origin xyz="0 0 0"/></collision>',
    '<visual><geometry><mesh filename="junk.stl" scale="1 1 1"/></geometry></visual>',
    '<visual><geometry><mesh filename="tri.obj"/></geometry></visual>',
    '<collision><geometry><mesh filename="empty.stl"/></geometry></collision>',
    '<visual><geometry><mesh filename="bad.dae"/></geometry></visual>',
    '<visual><geometry><mesh filename="dir.stl"/></geometry></visual>',
    '<visual><geometry><mesh filename="missing.obj"/></geometry></visual>',
    '<visual><geometry><box size="1 1 1"/><sphere radius="1"/></geometry></visual>',
    '<visual><geometry><capsule radius="1" length="1"/></geometry></visual>',
    '<material name="m"><texture filename="junk.stl"/></material>',
    '<material name="m"><color rgba="1 0 0"/></material>',
    '<mimic joint="ghost" multiplier="nan"/>',
    '<dynamics damping="nan" friction="-1"/>',
    '<dynamics/>',
    '<material/>',
    '<material name=""><color rgba="1 0 0 1"/></material>',
    '<contact><lateral_friction/></contact>',
    '<contact><stiffness value="nan"/><damping value="1"/></contact>',
    '<safety_controller k_velocity="1e308"/>',
    '<calibration rising="x"/>',
    '<limit lower="1" upper="-1" effort="-1" velocity="nan"/>',
    '<axis xyz="0 0 0"/>',
    '<origin xyz="1e300 0 0" rpy="0 0 1e300"/>',
    '<x><y><z/></y></x>',
]

_elements = st.integers(0, 10**6)
_values = st.one_of(
    st.sampled_from(NUMBERS + WORDS),
    st.floats().map(repr),
    st.tuples(st.floats(-1e9, 1e9), st.floats(-1e9, 1e9), st.floats(-1e9, 1e9)).map(lambda v: " ".join(map(repr, v))),
    st.text(max_size=12),
)
#: One mutation of the XML tree: (operation, element index, index or value).
TREE_OPS = st.one_of(
    st.tuples(st.just("drop"), _elements),
    st.tuples(st.just("drop_attribute"), _elements, st.integers(0, 10)),
    st.tuples(st.just("set_attribute"), _elements, st.sampled_from(ATTRIBUTES), _values),
    st.tuples(st.just("duplicate"), _elements),
    st.tuples(st.just("retag"), _elements, st.sampled_from(TAGS)),
    st.tuples(st.just("move"), _elements, _elements),
    st.tuples(st.just("insert"), _elements, st.sampled_from(SNIPPETS)),
    st.tuples(st.just("text"), _elements, _values),
    st.tuples(st.just("relink"), _elements, st.sampled_from(["parent", "child"]), _elements),
)
#: One mutation of the serialised bytes.
BYTE_OPS = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(1, 255)),
    st.tuples(st.just("splice"), st.floats(0, 1), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("newlines"), st.sampled_from(["\r", "\r\n", " ", "\n\n"])),
    st.tuples(st.just("nest"), st.floats(0, 1), st.integers(1, 3000), st.booleans()),
    st.tuples(st.just("encode"), st.sampled_from(["utf-16", "utf-8-sig", "latin-1", "cp1252"])),
    st.tuples(st.just("declare"), st.sampled_from(['<?xml version="1.0"?>', '<?xml version="1.1"?>',
                                                   '<?xml version="1.0" encoding="UTF-16"?>',
                                                   '<?xml version="1.0" encoding="ascii"?>',
                                                   '<!DOCTYPE robot SYSTEM "missing.dtd">',
                                                   '<?xml-stylesheet href="x"?>'])),
)


def _pick(items: list, index: int):
    return items[index % len(items)]


def mutate_tree(root: ET.Element, op: tuple) -> None:
    """Apply one tree mutation in place (a no-op when it does not apply)."""
    everything = list(root.iter())
    el = _pick(everything, op[1])
    kind = op[0]
    parents = {child: parent for parent in everything for child in parent}
    if kind == "drop" and el in parents:
        parents[el].remove(el)
    elif kind == "drop_attribute" and el.attrib:
        del el.attrib[_pick(sorted(el.attrib), op[2])]
    elif kind == "set_attribute":
        el.set(op[2], op[3])
    elif kind == "duplicate" and el in parents:
        parent = parents[el]
        parent.insert(list(parent).index(el), copy.deepcopy(el))
    elif kind == "retag":
        el.tag = op[2]
    elif kind == "move" and el in parents:
        target = _pick(everything, op[2])
        if el not in target.iter():  # no element under itself
            parents[el].remove(el)
            target.append(el)
    elif kind == "insert":
        el.append(ET.fromstring(op[2]))
    elif kind == "text":
        el.text = op[2]
    elif kind == "relink":
        joints = [j for j in everything if j.tag == "joint"]
        links = [lk.get("name") for lk in everything if lk.tag == "link" and lk.get("name")]
        if joints and links:
            joint = _pick(joints, op[1])
            end = joint.find(op[2])
            if end is not None:
                end.set("link", _pick(links, op[3]))


def mutate_bytes(raw: bytes, op: tuple) -> bytes:
    kind = op[0]
    if kind == "truncate":
        return raw[: int(op[1] * len(raw))]
    if kind == "flip" and raw:
        i = min(int(op[1] * len(raw)), len(raw) - 1)
        return raw[:i] + bytes([raw[i] ^ op[2]]) + raw[i + 1:]
    if kind == "splice":
        i = int(op[1] * len(raw))
        return raw[:i] + op[2] + raw[i:]
    if kind == "newlines":
        return raw.replace(b"\n", op[1].encode())
    if kind == "nest":  # a block of k nested elements before an opening tag, one per line or all on one
        starts = [i for i in range(len(raw) - 1) if raw[i] == 60 and raw[i + 1] not in b"/!?"]
        if not starts:
            return raw
        i = starts[min(int(op[1] * len(starts)), len(starts) - 1)]
        sep = b"\n" if op[3] else b""
        return raw[:i] + (b"<nest>" + sep) * op[2] + (b"</nest>" + sep) * op[2] + raw[i:]
    if kind == "encode":
        return raw.decode("utf-8", errors="replace").encode(op[1], errors="replace")
    if kind == "declare":
        return op[1].encode() + b"\n" + raw
    return raw


def urdf_bytes(seed: str, tree_ops: list, byte_ops: list) -> bytes:
    root = copy.deepcopy(_TREES[seed])
    for op in tree_ops:
        mutate_tree(root, op)
    raw = ET.tostring(root, encoding="unicode").encode("utf-8")
    for op in byte_ops:
        raw = mutate_bytes(raw, op)
    return raw


def _first(seed: str, tag: str) -> int:
    """Index (as mutate_tree counts) of the first <tag> element of a seed."""
    return next(i for i, el in enumerate(_TREES[seed].iter()) if el.tag == tag)


def _snippet(word: str) -> str:
    return next(s for s in SNIPPETS if word in s)


def check_urdf(path: Path, kind: str = "urdf", pen_frame: str | None = None, posture=None) -> str:
    """Load a URDF; if accepted, drive it in pybullet.  Returns 'accepted' or 'refused'."""
    arm = guarded(kind, lambda: Arm.from_urdf(path, pen_frame=pen_frame, initial_posture=posture),
                  (URDFError, InputError))
    if arm is None:
        return "refused"
    env = guarded(f"{kind} (pybullet)", lambda: DrawingEnv(arm), ())
    try:
        for commands in (np.zeros((5, arm.n_joints)), np.ones((3, arm.n_joints))):
            rollout = env.run(commands)
            assert np.all(np.isfinite(rollout.joint_angles)), rollout.joint_angles
            assert np.all(np.isfinite(rollout.pen_path)), rollout.pen_path
            assert rollout.image.shape == (64, 64)
    finally:
        env.close()
    return "accepted"


@fuzz(2000)
@given(seed=st.sampled_from(sorted(SEEDS)), tree_ops=st.lists(TREE_OPS, min_size=1, max_size=4),
       byte_ops=st.lists(BYTE_OPS, max_size=1),
       pen_frame=st.sampled_from([None, None, None, "pen", "l2", "finger_a", "link_1", "ghost", ""]),
       posture=st.one_of(st.none(), st.none(), st.lists(st.floats(), max_size=4)))
@example(seed="default", tree_ops=[("set_attribute", _first("default", "mass"), "value", "nan")], byte_ops=[],
         pen_frame=None, posture=None)
@example(seed="default", tree_ops=[("insert", _first("default", "link"), _snippet("bad.dae"))], byte_ops=[],
         pen_frame=None, posture=None)
@example(seed="default", tree_ops=[("drop_attribute", _first("default", "axis"), 0)], byte_ops=[], pen_frame=None,
         posture=None)
@example(seed="planar3", tree_ops=[], byte_ops=[("nest", 0.5, 100_000, True)], pen_frame=None, posture=None)
def test_mutated_urdf_loads_or_raises_urdf_error(workdir, seed, tree_ops, byte_ops, pen_frame, posture):
    path = fresh(workdir, ".urdf")
    path.write_bytes(urdf_bytes(seed, tree_ops, byte_ops))
    check_urdf(path, "urdf mutation", pen_frame, posture)
    discard(path)


@fuzz(500)
@given(seed=st.sampled_from(sorted(SEEDS)), byte_ops=st.lists(BYTE_OPS, min_size=1, max_size=5))
def test_damaged_urdf_bytes_load_or_raise_urdf_error(workdir, seed, byte_ops):
    path = fresh(workdir, ".urdf")
    path.write_bytes(urdf_bytes(seed, [], byte_ops))
    check_urdf(path, "urdf bytes")
    discard(path)


@fuzz(150)
@given(raw=st.one_of(st.binary(max_size=4096), st.text(max_size=2000).map(str.encode),
                     st.binary(max_size=64).map(lambda b: b"<robot name='r'>" + b)))
def test_random_bytes_as_urdf_raise_urdf_error(workdir, raw):
    path = fresh(workdir, ".urdf")
    path.write_bytes(raw)
    # No arm fits in these bytes (a revolute joint between two links alone takes about 110), so each is refused.
    assert check_urdf(path, "urdf random bytes") == "refused"
    discard(path)


# -------------------------------------------------------- crafted, in a child


def _chain(n: int, joint_type: str) -> str:
    """A chain of n joints, the first two revolute (an arm draws with two at least), one element per line, ending
    in a link named pen."""
    inertial = '<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>'
    lines = ['<robot name="chain">', f'<link name="l0">{inertial}</link>']
    for i in range(1, n + 1):
        kind = "revolute" if i <= 2 else joint_type
        child = "pen" if i == n else f"l{i}"
        limit = '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/>' if kind == "revolute" else ""
        lines.append(f'<link name="{child}">{inertial}</link>')
        lines.append(f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="{child}"/>'
                     f'<origin xyz="0.1 0 0"/>{limit}</joint>')
    return "\n".join(lines + ["</robot>"]) + "\n"


def crafted_urdfs(folder: Path) -> dict[str, Path]:
    """Hand-made inputs, each of which once crashed, hung or flooded one of the URDF readers."""
    base = SEEDS["default"]
    box = '<box size="1.0 0.05 0.05"/>'
    lol = "".join(f'<!ENTITY l{i} "{("&l%d;" % (i - 1)) * 10}">' for i in range(1, 10))
    texts: dict[str, str | bytes] = {
        "billion laughs": f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY l0 "lol">{lol}]><robot name="&l9;"/>',
        "billion laughs in UTF-16": (f'<?xml version="1.0" encoding="UTF-16"?><!DOCTYPE r [<!ENTITY l0 "lol">{lol}]>'
                                     '<robot name="&l9;"><link name="a"/></robot>').encode("utf-16"),
        "quadratic blow-up": f'<!DOCTYPE r [<!ENTITY a "{"x" * 50_000}">]><robot name="{"&a;" * 2000}"/>',
        "external entity": '<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot name="&x;"/>',
        "external DTD": '<!DOCTYPE robot SYSTEM "file:///etc/passwd">' + base.split("?>", 1)[1],
        "XInclude": base.replace("</robot>", '<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" '
                                             'href="/etc/passwd" parse="text"/></robot>'),
        "100 000 nested elements on one line": base.replace("</robot>", "<a>" * 100_000 + "</a>" * 100_000 + "</robot>"),
        "100 000 nested elements, one per line": base.replace("</robot>", "<a>\n" * 100_000 + "</a>\n" * 100_000
                                                              + "</robot>"),
        "200 000 sibling elements": base.replace("</robot>", "<a/>\n" * 200_000 + "</robot>"),
        "more than 16 MB": base.replace("</robot>", ("<!-- " + "x" * 90 + " -->\n") * 170_000 + "</robot>"),
        "2 MB robot name": base.replace('name="planar_2dof"', f'name="{"r" * 2_000_000}"'),
        "5000-byte link name": base.replace('"link_2"', f'"{"k" * 5000}"'),
        "5000-byte joint name": base.replace('"elbow"', f'"{"j" * 5000}"'),
        "8 KiB line splitting a name": base.replace('  <link name="pen">', "<link" + " " * 8177 + 'name="pen">'),
        "5000 fixed joints in a chain": _chain(5000, "fixed"),
        "128 fixed joints": _chain(128, "fixed"),
        "127 revolute joints": _chain(127, "revolute"),
        "1000 revolute joints": _chain(1000, "revolute"),
        "mesh: COLLADA file": base.replace(box, '<mesh filename="bad.dae"/>', 1),
        "mesh: a directory": base.replace(box, '<mesh filename="dir.stl"/>', 1),
        "mesh: missing file": base.replace(box, '<mesh filename="missing.stl"/>', 1),
        "mesh: not a mesh": base.replace(box, '<mesh filename="/etc/passwd"/>', 1),
        "mesh: 1100-byte file name": base.replace(box, f'<mesh filename="{"./" * 550}junk.stl"/>', 1),
        "mesh: random-byte STL": base.replace(box, '<mesh filename="junk.stl"/>', 1),
        "inertial without inertia": base.replace(
            '<inertia ixx="0.000417" ixy="0" ixz="0" iyy="0.083542" iyz="0" izz="0.083542"/>', "", 1),
        "inertial without mass": base.replace('<mass value="1.0"/>', "", 1),
        "mass without value": base.replace('<mass value="1.0"/>', "<mass/>", 1),
        "NaN mass": base.replace('<mass value="1.0"/>', '<mass value="nan"/>', 1),
        "1e308 mass": base.replace('<mass value="1.0"/>', '<mass value="1e308"/>', 1),
        "1e308 axis": base.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 1e308"/>', 1),
        "axis without xyz": base.replace('<axis xyz="0 0 1"/>', "<axis/>", 1),
        "tab-separated axis": base.replace('<axis xyz="0 0 1"/>', '<axis xyz="0&#9;0&#9;1"/>', 1),
        "visual material without a name": base.replace('<material name="blue"/>', "<material/>", 1),
        "dynamics without damping or friction": base.replace('<dynamics damping="0.0" friction="0.0"/>',
                                                             "<dynamics/>", 1),
        "contact setting without a value": base.replace('<link name="pen">',
                                                        '<link name="pen"><contact><lateral_friction/></contact>'),
        "15 MB of comments": base.replace("</robot>", ("<!-- " + "x" * 90 + " -->\n") * 150_000 + "</robot>"),
        "carriage returns only": base.replace("\n", "\r"),
        "carriage return inside a tag": base.replace('<joint name="elbow" type="revolute">',
                                                     '<joint name="elbow"\rtype="revolute">'),
        "Latin-1 link name": base.replace('<?xml version="1.0"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>')
        .replace('<link name="pen">', '<link name="extr\u00e9"/><joint name="e" type="fixed"><parent link="pen"/>'
                                      '<child link="extr\u00e9"/></joint><link name="pen">').encode("latin-1"),
        "NUL byte": base.replace("planar_2dof", "planar\x00_2dof", 1),
        "empty file": "",
        "random bytes": np.random.default_rng(3).bytes(5000),
    }
    paths = {}
    for name, text in texts.items():
        path = fresh(folder, ".urdf")
        path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
        paths[name] = path
    deep = folder
    while len(str(deep)) < 1100:
        deep = deep / ("d" * 200)
    deep.mkdir(parents=True, exist_ok=True)
    (deep / "arm.urdf").write_text(base)
    paths["path over 1023 bytes"] = deep / "arm.urdf"
    paths["a directory"] = folder / "dir.stl"
    paths["missing file"] = folder / "no-such.urdf"
    paths["300-byte file name"] = folder / ("n" * 300 + ".urdf")
    return paths


def _crafted_child(folder: str) -> None:  # pragma: no cover - runs in the child process
    """Child side of test_crafted_urdfs: one JSON line per input, printed before and after."""
    DrawingEnv.from_urdf().close()  # warm the imports, so the first input is timed fairly
    cases = crafted_urdfs(populate(Path(folder)))
    print(json.dumps({"total": len(cases)}), flush=True)
    for name, path in cases.items():
        print(json.dumps({"start": name}), flush=True)
        try:
            outcome = check_urdf(path, "urdf crafted")
        except AssertionError as exc:
            outcome = f"FAILED: {exc}"
        print(json.dumps({"name": name, "outcome": outcome}), flush=True)
    print(json.dumps({"counts": [[k, o, n] for (k, o), n in COUNTS.items()]}), flush=True)


def test_crafted_urdfs_load_or_raise_urdf_error(workdir):
    folder = str(workdir / "crafted")
    code = f"import sys; sys.path.insert(0, {str(HERE)!r}); import test_fuzz; test_fuzz._crafted_child({folder!r})"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    started = [d["start"] for d in lines if "start" in d]
    results = {d["name"]: d["outcome"] for d in lines if "outcome" in d}
    for d in lines:
        for kind, outcome, n in d.get("counts", []):
            COUNTS[kind, outcome] += n
    assert proc.returncode == 0, (f"the child died (exit {proc.returncode}) on {started[-1:]!r}:\n"
                                  f"{proc.stderr[-3000:]}")
    failed = {name: outcome for name, outcome in results.items() if outcome.startswith("FAILED")}
    assert not failed, failed
    assert len(results) == len(started) == next(d["total"] for d in lines if "total" in d)
    # The inputs that once got through to native code must now be refused up front.
    for name in ("billion laughs", "5000-byte link name", "5000 fixed joints in a chain", "1000 revolute joints",
                 "NaN mass", "inertial without inertia", "Latin-1 link name", "path over 1023 bytes",
                 "axis without xyz"):
        assert results[name] == "refused", (name, results[name])
    # Native code reads only the URDF generated from the parse: what it could not read in the user's file
    # (geometry, materials, contact settings, line breaks, more links than pybullet holds) no longer blocks a load.
    for name in ("mesh: random-byte STL", "15 MB of comments", "mesh: COLLADA file", "mesh: a directory",
                 "mesh: missing file", "mesh: not a mesh", "mesh: 1100-byte file name", "carriage returns only",
                 "tab-separated axis", "visual material without a name", "dynamics without damping or friction",
                 "contact setting without a value", "128 fixed joints"):
        assert results[name] == "accepted", (name, results[name])


# ==========================================================================
# 2. Configuration
# ==========================================================================

_DEFAULTS = run_config.RunConfig()
FIELDS = {section: {f.name: getattr(getattr(_DEFAULTS, section), f.name)
                    for f in dataclasses.fields(getattr(_DEFAULTS, section))}
          for section in run_config._SECTIONS}

_toml_scalars = st.one_of(
    st.booleans(), st.integers(), st.integers(-10**400, 10**400), st.sampled_from([0, -1, 1, 2, 10**19, 10**400]),
    st.floats(), st.sampled_from([0.0, -0.0, 1e-300, 1e300, math.inf, -math.inf, math.nan]),
    st.text(max_size=12), st.sampled_from(["", "laje", "literal", "goal", "winner", "unit", "probe", "pen"]),
    st.datetimes(), st.dates(), st.times(),
)
_toml_values = st.recursive(_toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=8)


def _near(default):
    """Values close to a field's own type, so that validation beyond the type check is reached."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.one_of(st.integers(-5, 200), st.integers())
    if isinstance(default, float) or default is None:
        return st.one_of(st.floats(), st.floats(-2, 2), st.integers(-3, 3))
    if isinstance(default, str):
        return st.one_of(st.sampled_from(["", "laje", "literal", "goal", "winner", "unit", "probe"]), st.text())
    if isinstance(default, tuple):
        return st.lists(st.one_of(st.floats(), st.integers()), max_size=4)
    return _toml_values


_sections = {section: st.dictionaries(st.sampled_from(sorted(fields) + ["bogus"]),
                                      st.one_of(_toml_values, *[_near(d) for d in fields.values()]), max_size=4)
             for section, fields in FIELDS.items()}


@st.composite
def config_dicts(draw):
    data: dict = {}
    for section in draw(st.lists(st.sampled_from(sorted(FIELDS) + ["seed", "bogus"]), max_size=4, unique=True)):
        if section == "seed":
            data["seed"] = draw(st.one_of(st.integers(), _toml_values))
        elif section == "bogus":
            data["bogus"] = draw(_toml_values)
        else:
            data[section] = draw(st.one_of(_sections[section], _toml_values))
    if draw(st.booleans()) and data:  # fix all but one value, to test the checks one at a time
        section = draw(st.sampled_from(sorted(data)))
        data = {section: data[section]}
    return data


def _toml_string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def to_toml_text(data: dict) -> str:
    """Our own TOML writer (inline tables), for values tomllib can read back."""
    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return {math.inf: "inf", -math.inf: "-inf"}.get(v, "nan" if v != v else repr(v))
        if isinstance(v, str):
            return _toml_string(v)
        if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
            return v.isoformat()
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return "{" + ", ".join(f"{_toml_string(k)} = {value(x)}" for k, x in v.items()) + "}"
    return "\n".join(f"{_toml_string(k)} = {value(v)}" for k, v in data.items()) + "\n"


def _deep(levels: int) -> dict:
    """A table nested ``levels`` deep, as a TOML dotted key makes it."""
    table: dict = {}
    for _ in range(levels):
        table = {"a": table}
    return table


def check_config(data: dict, kind: str) -> None:
    cfg = guarded(kind, lambda: run_config.from_dict(data, "fuzz.toml"), (ConfigError,))
    if cfg is None:
        return
    # An accepted configuration is written to each run's config.toml, which must give it back.
    assert run_config.from_dict(run_config.tomllib.loads(run_config.to_toml(cfg)), "round trip") == cfg


@fuzz(400)
@given(data=config_dicts())
@example(data={"search": {"step_size": 10**400}})
@example(data={"arm": {"initial_posture": [10**400]}})
@example(data={"arm": {"urdf": "a\nb\x7f"}})
def test_config_values_build_or_raise_config_error(data):
    check_config(data, "config dict")


def test_config_value_nested_thousands_deep_is_refused():
    """A TOML dotted key ([search.step_size.a.a...]) nests a table deeper than repr() can go."""
    check_config({"search": {"step_size": _deep(5000)}}, "config dict")
    check_config({"kohonen": _deep(5000)}, "config dict")


@fuzz(300)
@given(choice=st.data())
def test_config_errors_name_the_key(choice):
    """One value at a time: if it is refused, the message names its key."""
    section = choice.draw(st.sampled_from(sorted(FIELDS) + ["seed"]))
    if section == "seed":
        key, data = "seed", {"seed": choice.draw(st.one_of(st.integers(), _toml_values))}
    else:
        key = choice.draw(st.sampled_from(sorted(FIELDS[section])))
        data = {section: {key: choice.draw(st.one_of(_near(FIELDS[section][key]), _toml_values))}}
    cfg = guarded("config single key", lambda: run_config.from_dict(data, "fuzz.toml"), (ConfigError,))
    if cfg is None:
        with pytest.raises(ConfigError, match=key):
            run_config.from_dict(data, "fuzz.toml")


@fuzz(300)
@given(data=config_dicts())
def test_config_toml_files_build_or_raise_config_error(workdir, data):
    path = fresh(workdir, ".toml")
    path.write_text(to_toml_text(data), encoding="utf-8")
    guarded("config TOML file", lambda: run_config.load_config(path), (ConfigError,))
    discard(path)


@fuzz(300)
@given(raw=st.one_of(
    st.text(max_size=300).map(str.encode),
    st.binary(max_size=300),
    st.sampled_from([b"a = " + b"[" * 50_000, b"a = " + b"{b = " * 50_000, b"[" + b"a." * 20_000 + b"b]",
                     b"a = 1" + b"0" * 5000, b"a = 0x" + b"f" * 5000, b"a = 1e99999", b"a = '\xff'",
                     b"\xef\xbb\xbfseed = 1", b"seed = 1\r\n[sim]\r\nsubsteps = 2",
                     b"[search.step_size" + b".a" * 20_000 + b"]", b"[arm]\ninitial_posture = [1e999]"]),
    st.lists(st.sampled_from(["[", "]", "{", "}", "=", '"', "'", "a", "1", ".", ",", "\n", " ", "#", "\\",
                              "[[", "]]", "seed", "sim", "inf", "nan", "true"]), max_size=60)
    .map(lambda t: "".join(t).encode()),
))
def test_random_toml_text_reads_or_raises_config_error(workdir, raw):
    path = fresh(workdir, ".toml")
    path.write_bytes(raw)
    table = guarded("TOML text", lambda: run_config.read_toml(path), (ConfigError,))
    if table is not None:
        assert isinstance(table, dict)
        guarded("TOML text (config)", lambda: run_config.from_dict(table, str(path)), (ConfigError,))
    discard(path)


# ==========================================================================
# 3. Files: repertoire, data set, classifier
# ==========================================================================


class _Tripwire:
    """Unpickling this creates a marker file: proof that something was unpickled."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def _npz(arrays: dict, compress: bool = False) -> bytes:
    """Any arrays, object arrays included, as .npz bytes (numpy pickles object arrays)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w") as fh:
                if isinstance(value, bytes):  # a member that is not an .npy file at all
                    fh.write(value)
                else:
                    np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=True)
    return buf.getvalue()


def _valid_repertoire() -> dict:
    rng = np.random.default_rng(11)
    reservoir = Reservoir(ReservoirConfig(n_units=20), 2)
    rep = Repertoire(x=rng.normal(size=(4, 20)), reservoir=reservoir, filters=rng.uniform(size=(4, 16)),
                     config_toml='seed = 3\n[arm]\nurdf = ""\n')
    return rep.to_arrays()


REPERTOIRE = _valid_repertoire()
_wrong_arrays = st.one_of(
    st.sampled_from([np.zeros(()), np.zeros(0), np.zeros(3), np.zeros((0, 20)), np.zeros((4, 21)), np.zeros((4, 20, 1)),
                     np.full((4, 20), np.nan), np.full((4, 20), np.inf), np.zeros((4, 20), np.float16),
                     np.zeros((4, 20), np.int64), np.zeros((4, 20), np.complex128), np.zeros((4, 20), bool),
                     np.array("text"), np.array(b"bytes"), np.array(3.5), np.array(-1), np.array(10**18),
                     np.array(1, np.uint64), np.array("laje"), np.array(["laje", "literal"]),
                     np.zeros(2, dtype=[("a", "f8"), ("b", "i4")]), np.array("2020-01-01", dtype="M8[D]"),
                     np.zeros((20, 20), np.float32), np.zeros((2, 20)), np.zeros((3, 21))]),
    st.builds(lambda shape, kind: np.zeros(shape, kind),
              st.lists(st.integers(0, 6), max_size=3).map(tuple),
              st.sampled_from(["f8", "f4", "i8", "u1", "?", "U3", "S3", "c16"])),
)
#: One change to the arrays of a valid file.
ARRAY_OPS = st.one_of(
    st.tuples(st.just("drop"), st.sampled_from(sorted(REPERTOIRE))),
    st.tuples(st.just("replace"), st.sampled_from(sorted(REPERTOIRE)), _wrong_arrays),
    st.tuples(st.just("object"), st.sampled_from(sorted(REPERTOIRE))),
    st.tuples(st.just("not npy"), st.sampled_from(sorted(REPERTOIRE)), st.binary(max_size=40)),
    st.tuples(st.just("extra"), st.sampled_from(["extra", "x.npy", "../evil", ""])),
    st.tuples(st.just("huge"), st.sampled_from(sorted(REPERTOIRE)),
              st.sampled_from([(2**40,), (2**31,), (10**8,), (2**62, 4), (-1,), (4, 2**40)])),
)
FILE_OPS = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(1, 255)),
    st.tuples(st.just("splice"), st.floats(0, 1), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("overwrite"), st.floats(0, 1), st.binary(min_size=1, max_size=8)),
    # Zip fields a single flipped byte can change: the compression method and the flags (bit 0: encrypted).
    st.tuples(st.just("zip method"), st.sampled_from([1, 8, 9, 12, 14, 99])),
    st.tuples(st.just("zip flags"), st.sampled_from([0x1, 0x8, 0x40, 0x800])),
)


def mutate_file(raw: bytes, op: tuple) -> bytes:
    if op[0] == "overwrite":
        i = int(op[1] * len(raw))
        return raw[:i] + op[2] + raw[i + len(op[2]):]
    if op[0] in ("zip method", "zip flags"):  # in every central-directory entry
        out = bytearray(raw)
        start = raw.find(b"PK\x01\x02")
        while 0 <= start <= len(out) - 12:
            i = start + (10 if op[0] == "zip method" else 8)
            old = int.from_bytes(out[i:i + 2], "little")
            out[i:i + 2] = (op[1] if op[0] == "zip method" else old | op[1]).to_bytes(2, "little")
            start = raw.find(b"PK\x01\x02", start + 4)
        return bytes(out)
    return mutate_bytes(raw, op)


def _npy_header_only(shape: tuple) -> bytes:
    """An .npy member that announces an array of ``shape`` but holds 16 bytes."""
    fh = io.BytesIO()
    np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return fh.getvalue() + bytes(16)


def mutate_arrays(arrays: dict, op: tuple, marker: str) -> dict:
    arrays = dict(arrays)
    kind, key = op[0], op[1]
    if kind == "drop":
        arrays.pop(key, None)
    elif kind == "replace":
        arrays[key] = op[2]
    elif kind == "object":
        arrays[key] = np.array([_Tripwire(marker), 1], dtype=object)
    elif kind == "not npy":
        arrays[key] = op[2]
    elif kind == "extra":
        arrays[key] = np.zeros(2)
    elif kind == "huge":
        arrays[key] = _npy_header_only(op[2])
    return arrays


def check_repertoire(path: Path, kind: str, marker: Path) -> None:
    rep = guarded(kind, lambda: Repertoire.load(path), (RepertoireFileError,))
    assert not marker.exists(), "Repertoire.load unpickled an object array"
    if rep is not None:  # what loads must also be usable
        commands = rep.commands(3)
        assert commands.shape == (rep.n, 3, rep.reservoir.n_outputs) and np.all(np.isfinite(commands))


@fuzz(400)
@given(array_ops=st.lists(ARRAY_OPS, max_size=3), file_ops=st.lists(FILE_OPS, max_size=3),
       compress=st.booleans())
@example(array_ops=[("object", "x")], file_ops=[], compress=False)
@example(array_ops=[("not npy", "format_version", b"hello")], file_ops=[], compress=False)
@example(array_ops=[], file_ops=[("zip method", 99)], compress=False)
@example(array_ops=[], file_ops=[("zip method", 8)], compress=False)
@example(array_ops=[], file_ops=[("zip flags", 0x1)], compress=False)
@example(array_ops=[("huge", "x", (2**40,))], file_ops=[], compress=False)
def test_damaged_repertoire_loads_or_raises_repertoire_file_error(workdir, array_ops, file_ops, compress):
    marker = fresh(workdir, ".unpickled")
    arrays = REPERTOIRE
    for op in array_ops:
        arrays = mutate_arrays(arrays, op, str(marker))
    raw = _npz(arrays, compress)
    for op in file_ops:
        raw = mutate_file(raw, op)
    path = fresh(workdir, ".npz")
    path.write_bytes(raw)
    check_repertoire(path, "repertoire.npz", marker)
    discard(path)


@fuzz(100)
@given(raw=st.one_of(st.binary(max_size=2000), st.binary(max_size=200).map(lambda b: b"PK\x03\x04" + b)))
def test_random_bytes_as_repertoire_raise_repertoire_file_error(workdir, raw):
    path = fresh(workdir, ".npz")
    path.write_bytes(raw)
    check_repertoire(path, "repertoire random bytes", fresh(workdir, ".unpickled"))
    discard(path)


def test_saved_repertoire_is_read_back_and_the_tripwire_works(workdir):
    """The fuzzed files start from a valid one, which loads; unpickling the tripwire leaves a marker."""
    path = fresh(workdir, ".npz")
    path.write_bytes(_npz(REPERTOIRE))
    rep = Repertoire.load(path)
    np.testing.assert_array_equal(rep.x, REPERTOIRE["x"])
    marker = fresh(workdir, ".unpickled")
    path.write_bytes(_npz(mutate_arrays(REPERTOIRE, ("object", "x"), str(marker))))
    with np.load(path, allow_pickle=True) as z:
        z["x"]
    assert marker.exists()


# ------------------------------------------------------------- data set files

ARFF_STEPS = 5
# (split, label, x, y, force): small series, NaN-padded to ARFF_STEPS.
ARFF_ROWS = [("TRAIN", 1, [0.5, 1.0, -0.5, math.nan, math.nan], [0.25, 0.5, 1.0, math.nan, math.nan], [1, 1, 1, 1, 1]),
             ("TRAIN", 20, [1.0, 1.0, 1.0, 1.0, 1.0], [0.0, 0.5, 1.0, 1.5, math.nan], [1, 1, 1, 1, 1]),
             ("TEST", 7, [-1.0, 2.0, math.nan, math.nan, math.nan], [1.0, 0.5, 0.25, math.nan, math.nan], [1, 1, 1, 1, 1])]
CLASSES = "{" + ",".join(str(k) for k in range(1, 21)) + "}"


def _number(v: float) -> str:
    return "?" if math.isnan(v) else repr(float(v))


def dimension_arff(split: str, dim: int) -> str:
    head = [f"@relation CharacterTrajectoriesDimension{dim}\n"]
    head += [f"@attribute c{dim}_{t} numeric\n" for t in range(ARFF_STEPS)]
    head += [f"@attribute class {CLASSES}\n", "@data\n"]
    rows = [",".join(_number(v) for v in row[1 + dim]) + f",{row[1]}\n" for row in ARFF_ROWS if row[0] == split]
    return "".join(head + rows)


def multivariate_arff(split: str) -> str:
    head = ["@relation CharacterTrajectories\n", "@attribute series relational\n"]
    head += [f"  @attribute t{t} numeric\n" for t in range(ARFF_STEPS)]
    head += ["@end series\n", f"@attribute class {CLASSES}\n", "@data\n"]
    rows = ["'" + "\\n".join(",".join(_number(v) for v in ch) for ch in row[2:]) + f"',{row[1]}\n"
            for row in ARFF_ROWS if row[0] == split]
    return "".join(head + rows)


def data_files(layout: str) -> dict[str, bytes]:
    if layout == "dimensions":
        return {f"CharacterTrajectoriesDimension{d}_{s}.arff": dimension_arff(s, d).encode()
                for d in (1, 2, 3) for s in ("TRAIN", "TEST")}
    if layout == "multivariate":
        return {f"CharacterTrajectories_{s}.arff": multivariate_arff(s).encode() for s in ("TRAIN", "TEST")}
    cells = np.empty((1, len(ARFF_ROWS)), dtype=object)
    for i, row in enumerate(ARFF_ROWS):
        n = int(np.sum(~np.isnan(row[2]) & ~np.isnan(row[3])))
        cells[0, i] = np.array([row[2][:n], row[3][:n], row[4][:n]], dtype=float)
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"mixout": cells, "consts": {"charlabels": np.array([[r[1] for r in ARFF_ROWS]], float),
                                                       "key": "".join(letters.LETTERS)}})
    return {letters.MAT_FILENAME: buf.getvalue()}


LINE_TOKENS = ["?", "nan", "inf", "1e999", "-0", "1", "21", "0", "abc", "'", '"', "{", "}", ",", "%", "\\n",
               "@data", "@relation r", "@attribute a numeric", "@attribute 'q'", "@attribute a relational",
               "@end a", "@attribute c {1,2}", "1" * 5000, "\u00e9", "\x00", "\r", "\t"]
ENCODINGS = st.tuples(st.just("encode"), st.sampled_from(["utf-16", "latin-1", "cp1252"]))
#: One change to the text of a data file: (operation, line, argument).
LINE_OPS = st.one_of(
    st.tuples(st.just("delete line"), st.integers(0, 10**6)),
    st.tuples(st.just("duplicate line"), st.integers(0, 10**6)),
    st.tuples(st.just("swap lines"), st.integers(0, 10**6), st.integers(0, 10**6)),
    st.tuples(st.just("replace token"), st.integers(0, 10**6), st.integers(0, 10**6),
              st.one_of(st.sampled_from(LINE_TOKENS), st.text(max_size=6))),
    st.tuples(st.just("insert line"), st.integers(0, 10**6), st.sampled_from(LINE_TOKENS)),
)


def mutate_lines(raw: bytes, op: tuple) -> bytes:
    lines = raw.split(b"\n")
    i = op[1] % len(lines)
    kind = op[0]
    if kind == "delete line":
        del lines[i]
    elif kind == "duplicate line":
        lines.insert(i, lines[i])
    elif kind == "swap lines":
        j = op[2] % len(lines)
        lines[i], lines[j] = lines[j], lines[i]
    elif kind == "replace token":
        tokens = lines[i].replace(b",", b" , ").split(b" ")
        tokens[op[2] % len(tokens)] = op[3].encode("utf-8", "replace")
        lines[i] = b" ".join(tokens).replace(b" , ", b",")
    elif kind == "insert line":
        lines.insert(i, op[2].encode("utf-8", "replace"))
    return b"\n".join(lines)


def check_letters(location: Path, kind: str) -> letters.CharacterTrajectories | None:
    """Load `location`: it raises DataError, or what it gives satisfies the invariants of the data set."""
    data = guarded(kind, lambda: letters.load(location), (DataError,))
    if data is not None:
        assert len(data) >= 1 and set(data.splits()) <= {"train", "test", "all"}
        for s in data:
            assert s.letter in letters.LETTERS and s.path.dtype == np.float64 and s.path.ndim == 2
            assert s.path.shape[0] >= 1 and s.path.shape[1] == 2 and np.all(np.isfinite(s.path))
    return data


@fuzz(400)
@given(layout=st.sampled_from(["dimensions", "multivariate"]), which=st.integers(0, 5),
       ops=st.lists(st.one_of(LINE_OPS, FILE_OPS, ENCODINGS), min_size=1, max_size=4),
       as_file=st.booleans(), drop=st.booleans())
@example(layout="dimensions", which=0, ops=[("insert line", 1, "@attribute 'q'")], as_file=False, drop=False)
@example(layout="dimensions", which=0, ops=[("replace token", 6, 2, "{" + "1" * 5000)], as_file=False, drop=False)
def test_damaged_arff_files_load_valid_letters_or_raise_data_error(workdir, layout, which, ops, as_file, drop):
    folder = fresh(workdir, ".data")
    folder.mkdir()
    files = data_files(layout)
    names = sorted(files)
    target = names[which % len(names)]
    raw = files[target]
    for op in ops:
        raw = mutate_lines(raw, op) if op[0] in ("delete line", "duplicate line", "swap lines",
                                                  "replace token", "insert line") else mutate_file(raw, op)
    files[target] = raw
    if drop:
        del files[names[(which + 1) % len(names)]]
    for name, content in files.items():
        (folder / name).write_bytes(content)
    check_letters(folder / target if as_file else folder, f"data {layout}")
    discard(folder)


@fuzz(25)
@given(ops=st.lists(FILE_OPS, min_size=1, max_size=4))
def test_damaged_mat_file_loads_valid_letters_or_raises_data_error(workdir, ops):
    folder = fresh(workdir, ".data")
    folder.mkdir()
    (raw,) = data_files("mat").values()
    for op in ops:
        raw = mutate_file(raw, op)
    (folder / letters.MAT_FILENAME).write_bytes(raw)
    check_letters(folder, "data mat")
    discard(folder)


@fuzz(100)
@given(raw=st.binary(max_size=3000),
       name=st.sampled_from(["CharacterTrajectoriesDimension1_TRAIN.arff", "CharacterTrajectories_TEST.arff",
                             letters.MAT_FILENAME]))
def test_random_bytes_as_data_files_raise_data_error(workdir, raw, name):
    folder = fresh(workdir, ".data")
    folder.mkdir()
    (folder / name).write_bytes(raw)
    assert check_letters(folder, "data random bytes") is None, "random bytes loaded as letters"
    discard(folder)


def test_valid_data_files_load(workdir):
    """The fuzzed data files start from valid ones."""
    for layout in ("dimensions", "multivariate", "mat"):
        folder = fresh(workdir, ".data")
        folder.mkdir()
        for name, content in data_files(layout).items():
            (folder / name).write_bytes(content)
        assert [s.letter for s in letters.load(folder)] == ["a", "z", "h"]


# -------------------------------------------------------------- classifier


def _valid_classifier() -> dict:
    rng = np.random.default_rng(5)
    clf = LetterClassifier(("a", "b", "c"), rng.uniform(size=(3, 9)), 2.5, CanvasConfig(size=3, extent=1.0),
                           info={"test_accuracy": 0.5, "split": "alternate", "temperature_at_bound": False})
    return clf.to_arrays()


CLASSIFIER = _valid_classifier()
CLASSIFIER_OPS = st.one_of(
    st.tuples(st.just("drop"), st.sampled_from(sorted(CLASSIFIER))),
    st.tuples(st.just("replace"), st.sampled_from(sorted(CLASSIFIER)),
              st.one_of(_wrong_arrays, st.sampled_from([np.array(0), np.array(2**40), np.array(-3), np.array(1e300),
                                                        np.array(["a", "a"]), np.array(["i", "b"]),
                                                        np.full((3, 9), 2.0), np.array("fep-bullet letter classifier")]))),
    st.tuples(st.just("object"), st.sampled_from(sorted(CLASSIFIER))),
    st.tuples(st.just("not npy"), st.sampled_from(sorted(CLASSIFIER)), st.binary(max_size=40)),
)


def check_classifier(path: Path, kind: str, marker: Path) -> None:
    clf = guarded(kind, lambda: LetterClassifier.load(path), (DataError,))
    assert not marker.exists(), "LetterClassifier.load unpickled an object array"
    if clf is not None:
        post = clf.posterior(np.zeros(clf.d))
        assert post.shape == (clf.m,) and np.all(np.isfinite(post))


@fuzz(300)
@given(array_ops=st.lists(CLASSIFIER_OPS, max_size=3), file_ops=st.lists(FILE_OPS, max_size=3),
       compress=st.booleans())
@example(array_ops=[("not npy", "kind", b"x")], file_ops=[], compress=False)
def test_damaged_classifier_loads_or_raises_data_error(workdir, array_ops, file_ops, compress):
    marker = fresh(workdir, ".unpickled")
    arrays = CLASSIFIER
    for op in array_ops:
        arrays = mutate_arrays(arrays, op, str(marker))
    raw = _npz(arrays, compress)
    for op in file_ops:
        raw = mutate_file(raw, op)
    path = fresh(workdir, ".npz")
    path.write_bytes(raw)
    check_classifier(path, "classifier file", marker)
    discard(path)


@fuzz(80)
@given(raw=st.binary(max_size=2000))
def test_random_bytes_as_classifier_raise_data_error(workdir, raw):
    path = fresh(workdir, ".npz")
    path.write_bytes(raw)
    check_classifier(path, "classifier random bytes", fresh(workdir, ".unpickled"))
    discard(path)


def test_file_names_too_long_for_the_file_system_raise_documented_errors(workdir):
    long = workdir / ("n" * 300)  # ENAMETOOLONG: pathlib's exists() and is_file() raise OSError for it
    for kind, call, allowed in [
            ("long path: URDF", lambda: Arm.from_urdf(long.with_suffix(".urdf")), (URDFError,)),
            ("long path: config", lambda: run_config.load_config(long.with_suffix(".toml")), (ConfigError,)),
            ("long path: repertoire", lambda: Repertoire.load(long.with_suffix(".npz")), (RepertoireFileError,)),
            ("long path: classifier", lambda: LetterClassifier.load(long.with_suffix(".npz")), (DataError,)),
            ("long path: data", lambda: letters.load(long), (DataError,))]:
        assert guarded(kind, call, allowed) is None


def test_documented_errors_are_user_errors():
    """Everything the fuzz tests accept as a refusal is turned into exit code 2 by the CLI."""
    for exc in (URDFError, InputError, ConfigError, ParameterError, DataError):
        assert issubclass(exc, USER_ERRORS)
