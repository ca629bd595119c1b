"""Helpers the tests import (``from helpers import ...``): URDF texts of small arms, the default arm's
closed-form forward kinematics, and the small chaining setup behind the ``small_chain`` fixture."""

from __future__ import annotations

import math

import numpy as np


def _link(name: str, length: float, axis_dir: str = "x") -> str:
    ox = {"x": f"{length / 2} 0 0", "z": f"0 0 {length / 2}"}[axis_dir]
    size = {"x": f"{length} 0.04 0.04", "z": f"0.04 0.04 {length}"}[axis_dir]
    inertia = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'
    return f"""
  <link name="{name}">
    <inertial><origin xyz="{ox}" rpy="0 0 0"/><mass value="0.5"/><inertia {inertia}/></inertial>
    <visual><origin xyz="{ox}" rpy="0 0 0"/><geometry><box size="{size}"/></geometry></visual>
    <collision><origin xyz="{ox}" rpy="0 0 0"/><geometry><box size="{size}"/></geometry></collision>
  </link>"""


def _joint(name: str, parent: str, child: str, xyz: str, axis: str, rpy: str = "0 0 0",
           jtype: str = "revolute") -> str:
    limit = '<limit lower="-3.0" upper="3.0" effort="500" velocity="3.0"/>' if jtype == "revolute" else ""
    ax = f'<axis xyz="{axis}"/>' if jtype != "fixed" else ""
    return f"""
  <joint name="{name}" type="{jtype}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>{ax}{limit}
  </joint>"""


def planar_3dof_urdf() -> str:
    """Three revolute joints about z, links 0.5, 0.4, 0.3 m, pen at the tip."""
    body = _link("base", 0.1) + _link("l1", 0.5) + _link("l2", 0.4) + _link("l3", 0.3) + _link("pen", 0.01)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1")
    body += _joint("j2", "l1", "l2", "0.5 0 0", "0 0 1")
    body += _joint("j3", "l2", "l3", "0.4 0 0", "0 0 1")
    body += _joint("pen_joint", "l3", "pen", "0.3 0 0", "0 0 1", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="planar3">{body}\n</robot>\n'


def spatial_3dof_urdf() -> str:
    """A non-planar arm: yaw about z, then two pitches about y, with offsets and a tilted origin."""
    body = _link("base", 0.1) + _link("l1", 0.3, "z") + _link("l2", 0.5) + _link("l3", 0.4) + _link("tip", 0.01)
    body += _joint("yaw", "base", "l1", "0 0 0.1", "0 0 1")
    body += _joint("pitch1", "l1", "l2", "0 0 0.3", "0 1 0", rpy="0.1 0 0")
    body += _joint("pitch2", "l2", "l3", "0.5 0 0", "0 1 0")
    body += _joint("tip_joint", "l3", "tip", "0.4 0.02 0", "0 0 1", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="spatial3">{body}\n</robot>\n'


def branching_urdf() -> str:
    """A 2-joint arm whose last link carries two fingers: the tip is ambiguous."""
    body = _link("base", 0.1) + _link("l1", 0.5) + _link("l2", 0.4) + _link("finger_a", 0.1) + _link("finger_b", 0.1)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1")
    body += _joint("j2", "l1", "l2", "0.5 0 0", "0 0 1")
    body += _joint("fa", "l2", "finger_a", "0.4 0.02 0", "0 0 1")
    body += _joint("fb", "l2", "finger_b", "0.4 -0.02 0", "0 0 1")
    return f'<?xml version="1.0"?>\n<robot name="branching">{body}\n</robot>\n'


def continuous_urdf() -> str:
    """Two joints about z, the first continuous (nq = 2 in Pinocchio)."""
    body = _link("base", 0.1) + _link("l1", 0.6) + _link("l2", 0.5) + _link("pen", 0.01)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1", jtype="continuous")
    body += _joint("j2", "l1", "l2", "0.6 0 0", "0 0 1")
    body += _joint("pen_joint", "l2", "pen", "0.5 0 0", "0 0 1", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="cont">{body}\n</robot>\n'


def closed_form_2dof(q, l1: float = 1.0, l2: float = 1.0):
    """Pen position of the default arm for angles q = (q1, q2)."""
    return (l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
            l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1]), 0.0)


def small_chain_setup(n: int = 6, T: int = 40, seed: int = 0, letters: tuple[str, ...] = ("a", "b")):
    """A chaining setup that needs no learning and no data: ``(cfg, rep, clf)``, a run config of `n`
    primitives of `T` steps, a repertoire of `n` random initial states (normal, from ``seed``) of a
    40-unit reservoir of seed ``seed``, and a classifier of `letters` on the chaining canvas whose mean
    images are uniform in [0, 0.4] (the same generator, after the states), at temperature 7."""
    from controllers.repertoire import Repertoire
    from controllers.reservoir import Reservoir, ReservoirConfig
    from fep_bullet.classifier import CHAIN_CANVAS, LetterClassifier
    from fep_bullet.config import RunConfig, to_toml

    cfg = RunConfig().replace(search={"steps": T, "primitives": max(n, 2)})
    rng = np.random.default_rng(seed)
    rep = Repertoire(rng.normal(0.0, 1.0, size=(n, 40)), Reservoir(ReservoirConfig(n_units=40, seed=seed), 2),
                     np.zeros((n, 4)), to_toml(cfg))
    means = rng.uniform(0.0, 0.4, size=(len(letters), CHAIN_CANVAS.size ** 2))
    return cfg, rep, LetterClassifier(tuple(letters), means, temperature=7.0, canvas=CHAIN_CANVAS)


class CliResult:
    """What a command printed and returned, like subprocess.CompletedProcess."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def run_main(capsys, *args: str) -> CliResult:
    """``fep_bullet.cli.main(args)`` in this process (argparse's usage errors exit 2), with what it printed."""
    from fep_bullet.cli import main

    capsys.readouterr()  # drop what the test printed before
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return CliResult(code, out.out, out.err)


def assert_user_error(result, *fragments: str) -> None:
    """Exit code 2, no traceback, one line ``fep-bullet: error: ...`` on stderr holding every fragment."""
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    lines = [ln for ln in result.stderr.strip().splitlines() if ln.startswith("fep-bullet: error:")]
    assert len(lines) == 1, result.stderr
    for frag in fragments:
        assert frag in lines[0], lines[0]


def assert_png_drawn(path, figsize: tuple[float, float] | None = None, min_ink: float = 0.01) -> np.ndarray:
    """Decode the PNG at `path` and check that it is a drawing: at least a fraction `min_ink` of its pixels
    differ from its most common grey level (the background), and, given the matplotlib `figsize` (inches)
    it was made with, its size is within 20% of figsize x fep_bullet.plots.save_figure's 110 dpi (the
    tight bounding box trims or grows the margins).  Returns the grey levels, (height, width) uint8."""
    from PIL import Image

    with Image.open(path) as image:
        assert image.format == "PNG", (path, image.format)
        image.load()
        grey = np.asarray(image.convert("L"))
    if figsize is not None:
        for got, inches in zip(image.size, figsize):
            assert abs(got - 110 * inches) <= 0.2 * 110 * inches, (path, image.size, figsize)
    background = np.bincount(grey.ravel(), minlength=256).argmax()
    ink = float(np.mean(grey != background))
    assert ink >= min_ink, f"{path} is blank: {ink:.4f} of its pixels differ from the background"
    return grey


def square_after(task: tuple[int, str, tuple[int, ...]]) -> tuple[int, float]:
    """A cheap task for a process pool: ``(x, folder, others)`` waits (at most 60 s) until the tasks `others`
    have left their marks in `folder`, leaves its own, and returns x squared and the time it finished
    (time.monotonic, one clock for every process of the machine)."""
    import time
    from pathlib import Path

    x, folder, others = task
    deadline = time.monotonic() + 60.0
    while not all((Path(folder) / f"{k}.done").exists() for k in others) and time.monotonic() < deadline:
        time.sleep(0.01)
    (Path(folder) / f"{x}.done").touch()
    return x * x, time.monotonic()


#: The platform the digests of tests/test_bit_identity.py were recorded on, as pinned_platform pins it.
RECORDED_PLATFORM = "x86-64 with AVX2 and FMA3: numpy's SIMD kernels up to AVX2/FMA3, OpenBLAS's Haswell kernels"


def pinned_platform() -> tuple[dict[str, str] | None, str]:
    """The environment variables that make this machine compute like RECORDED_PLATFORM, and a one-line
    description; (None, why not) where it cannot.  numpy dispatches tanh, exp ... to the best SIMD kernels
    the CPU has (AVX-512 ones give other last bits): NPY_DISABLE_CPU_FEATURES turns off every dispatched
    target above AVX2/FMA3 this CPU has, computed from numpy's own lists, so any numpy version works.
    OpenBLAS picks its kernels by CPU (OPENBLAS_CORETYPE) and numba compiles for the host CPU
    (NUMBA_CPU_NAME with NUMBA_CPU_FEATURES empty: that CPU's own features)."""
    import platform

    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return None, f"the digests were recorded on x86-64 ({RECORDED_PLATFORM}); this machine is {machine}"
    missing = [name for name in ("AVX2", "FMA3") if not __cpu_features__.get(name)]
    if missing:
        return None, f"this CPU lacks {' and '.join(missing)}, so it cannot run the kernels of {RECORDED_PLATFORM}"
    above = [name for name in __cpu_dispatch__ if name.startswith(("AVX512", "X86_V4", "AVX10"))
             and __cpu_features__.get(name)]
    env = {"NPY_DISABLE_CPU_FEATURES": " ".join(above), "OPENBLAS_CORETYPE": "Haswell",
           "NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": ""}
    return env, " ".join(f"{k}={v!r}" if not v or " " in v else f"{k}={v}" for k, v in env.items())
