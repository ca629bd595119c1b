"""The glue between the agent and the world: reservoir commands in, images out."""

from __future__ import annotations

import numpy as np

from controllers.reservoir import Reservoir

from ..config import RunConfig
from ..env import DrawingEnv, EnvConfig


def make_env(cfg: RunConfig) -> DrawingEnv:
    """The drawing world described by a run config."""
    a = cfg.arm
    env_cfg = EnvConfig(max_joint_speed=a.max_joint_speed, sim=cfg.sim, canvas=cfg.canvas)
    return DrawingEnv.from_urdf(a.urdf or None, pen_frame=a.pen_frame or None, config=env_cfg,
                                initial_posture=list(a.initial_posture) if a.initial_posture else None)


def make_reservoir(cfg: RunConfig, n_outputs: int) -> Reservoir:
    """The reservoir of a run (its weights come from ``cfg.reservoir.seed``)."""
    return Reservoir(cfg.reservoir, n_outputs)


class PrimitiveWorld:
    """Runs primitives from the start posture on a blank canvas, one after another.

    ``observe(A)`` is what the learner calls: commands (B, T, n_joints) in
    (-1, 1) -> flattened images (B, d).
    """

    def __init__(self, env: DrawingEnv) -> None:
        self.env = env
        self.d = env.canvas.config.size ** 2

    def observe(self, A: np.ndarray) -> np.ndarray:
        env = self.env
        out = np.empty((A.shape[0], self.d))
        for b in range(A.shape[0]):
            env.reset()
            out[b] = env._run(A[b]).image.reshape(-1)
        return out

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
