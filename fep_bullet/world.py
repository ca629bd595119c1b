"""One world, however it is built: the arm, its drawing env and the chaining canvas from a run config.

The CLI (:mod:`fep_bullet.experiments`), the Gymnasium environments (:mod:`fep_bullet.gym_envs`),
:mod:`fep_bullet.testing` and the Python API all build an arm's world here, so that the same config gives
the same derived joint speed, canvas, start posture and letter size everywhere.  Also the repertoire files'
stored config, and the two adapters the agent drives a world through (:class:`PrimitiveWorld` for learning,
:class:`EnvWorld` for chaining).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.repertoire import Repertoire, RepertoireFileError

from .arm import Arm
from .canvas import CanvasConfig
from .config import RunConfig, from_dict, tomllib
from .env import DrawingEnv, EnvConfig, EnvSnapshot
from .errors import ConfigError, RepertoireError

__all__ = ["LETTER_SIZE_FRACTION", "EnvWorld", "PrimitiveWorld", "chain_canvas", "chain_env", "letter_size",
           "load_repertoire", "make_arm", "make_env", "repertoire_config", "resolve"]

#: The median letter size on the chaining canvas, as a fraction of the canvas side: 0.35 x 2.0 m = 0.7 m on the
#: default arm's canvas (:data:`fep_bullet.classifier.DEFAULT_LETTER_SIZE`).
LETTER_SIZE_FRACTION = 0.35


def make_arm(cfg: RunConfig) -> Arm:
    """The arm described by a run config."""
    a = cfg.arm
    return Arm.from_urdf(a.urdf or None, pen_frame=a.pen_frame or None,
                         initial_posture=list(a.initial_posture) if a.initial_posture else None,
                         canvas_normal=list(a.canvas_normal) if a.canvas_normal else None)


def resolve(cfg: RunConfig, arm: Arm | None = None) -> RunConfig:
    """The config with the canvas extent and joint speed the arm derives filled in, as run folders store it
    (for the default arm: 2.0 m and 1.2 rad/s).  ``arm``: the config's arm, when it is already built."""
    if cfg.canvas.extent is not None and cfg.arm.max_joint_speed is not None:
        return cfg
    arm = make_arm(cfg) if arm is None else arm
    extent = arm.default_extent if cfg.canvas.extent is None else cfg.canvas.extent
    speed = arm.default_joint_speed if cfg.arm.max_joint_speed is None else cfg.arm.max_joint_speed
    return cfg.replace(canvas={"extent": float(extent)}, arm={"max_joint_speed": float(speed)})


def make_env(cfg: RunConfig) -> DrawingEnv:
    """The drawing world described by a run config, its derived settings filled in (:func:`resolve`)."""
    arm = make_arm(cfg)
    cfg = resolve(cfg, arm)
    return DrawingEnv(arm, EnvConfig(max_joint_speed=cfg.arm.max_joint_speed, sim=cfg.sim, canvas=cfg.canvas))


def chain_canvas(cfg: RunConfig) -> CanvasConfig:
    """The canvas that chaining draws on: the run's own (size, extent, stroke), its extent derived if unset."""
    c = resolve(cfg).canvas
    return CanvasConfig(size=c.size, extent=float(c.extent), stroke_width=c.stroke_width)


def letter_size(canvas: CanvasConfig) -> float:
    """The median letter size (m) on a chaining canvas: :data:`LETTER_SIZE_FRACTION` of its side."""
    return LETTER_SIZE_FRACTION * float(canvas.extent)


def chain_env(cfg: RunConfig, canvas: CanvasConfig | None = None) -> DrawingEnv:
    """The world of a run (arm, simulation, maximum joint speed) on ``canvas`` (default: :func:`chain_canvas`)."""
    canvas = chain_canvas(cfg) if canvas is None else canvas
    return make_env(cfg.replace(canvas={"size": canvas.size, "extent": float(canvas.extent),
                                        "stroke_width": canvas.stroke_width}))


def load_repertoire(path: str | Path) -> Repertoire:
    """Read a repertoire file (or ``DIR/repertoire.npz`` when given a folder); RepertoireError if damaged."""
    path = Path(path)
    if path.is_dir():
        path = path / "repertoire.npz"
    try:
        return Repertoire.load(path)
    except RepertoireFileError as exc:
        raise RepertoireError(str(exc)) from None


def repertoire_config(repertoire: Repertoire) -> RunConfig:
    """The run configuration stored in a repertoire (the defaults when it stores none)."""
    text = repertoire.config_toml
    if not text.strip():
        return RunConfig()
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"the repertoire's stored configuration is not valid TOML ({exc}).") from None
    return from_dict(raw, "the repertoire's configuration")


class PrimitiveWorld:
    """Runs primitives from the start posture on a blank canvas, one after another: ``observe(A)`` maps
    commands (B, T, n_joints) in (-1, 1) to flat images (B, d), as the learner calls it."""

    def __init__(self, env: DrawingEnv) -> None:
        self.env = env
        self.d = env.canvas.config.size ** 2

    def observe(self, A: np.ndarray) -> np.ndarray:
        return self.observe_paths(A)[0]

    def observe_paths(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Images (B, d) and pen paths (B, T + 1, 2) in canvas metres."""
        env = self.env
        out = np.empty((A.shape[0], self.d))
        paths = np.empty((A.shape[0], A.shape[1] + 1, 2))
        for b in range(A.shape[0]):
            env.reset()
            r = env._run(A[b])
            out[b] = r.image.reshape(-1)
            paths[b] = r.pen_path
        return out, paths


class EnvWorld:
    """A :class:`DrawingEnv` as a :class:`controllers.chaining.ChainWorld`: ``run`` continues from the
    current state and returns the flat canvas (size * size,)."""

    def __init__(self, env: DrawingEnv) -> None:
        self.env = env

    def snapshot(self) -> EnvSnapshot:
        return self.env.snapshot()

    def restore(self, snap: EnvSnapshot) -> None:
        self.env.restore(snap)

    def release(self, snap: EnvSnapshot) -> None:
        self.env.release(snap)

    def run(self, commands: np.ndarray) -> np.ndarray:
        return self.env.run(commands).image.reshape(-1)

    def run_path(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`run`, with the pen path too ((T + 1, 2) canvas metres, from the pen now)."""
        r = self.env.run(commands)
        return r.image.reshape(-1), r.pen_path
