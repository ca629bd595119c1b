"""The glue between the agent and the world: reservoir commands in, images out."""

from __future__ import annotations

import numpy as np

from ..arm import Arm
from ..config import RunConfig
from ..env import DrawingEnv, EnvConfig, EnvSnapshot


def make_arm(cfg: RunConfig) -> Arm:
    """The arm described by a run config."""
    a = cfg.arm
    return Arm.from_urdf(a.urdf or None, pen_frame=a.pen_frame or None,
                         initial_posture=list(a.initial_posture) if a.initial_posture else None,
                         canvas_normal=list(a.canvas_normal) if a.canvas_normal else None)


def resolve(cfg: RunConfig) -> RunConfig:
    """The config with the canvas extent and joint speed the arm derives filled in, as run folders store it
    (for the default arm: 2.0 m and 1.2 rad/s)."""
    if cfg.canvas.extent is not None and cfg.arm.max_joint_speed is not None:
        return cfg
    arm = make_arm(cfg)
    extent = arm.default_extent if cfg.canvas.extent is None else cfg.canvas.extent
    speed = arm.default_joint_speed if cfg.arm.max_joint_speed is None else cfg.arm.max_joint_speed
    return cfg.replace(canvas={"extent": float(extent)}, arm={"max_joint_speed": float(speed)})


def make_env(cfg: RunConfig) -> DrawingEnv:
    """The drawing world described by a run config."""
    env_cfg = EnvConfig(max_joint_speed=cfg.arm.max_joint_speed, sim=cfg.sim, canvas=cfg.canvas)
    return DrawingEnv(make_arm(cfg), env_cfg)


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
