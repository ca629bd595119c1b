"""DrawingEnv: the arm, its simulation and its canvas behind one narrow interface.

The agent sees the world only through :meth:`DrawingEnv.reset`, :meth:`DrawingEnv.run` (velocity commands in,
image out) and :meth:`DrawingEnv.snapshot` / :meth:`DrawingEnv.restore`.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from .arm import Arm
from .canvas import Canvas, CanvasConfig
from .errors import InputError, ParameterError, is_positive
from .sim import SimConfig, Simulation, Snapshot

__all__ = ["EnvConfig", "DrawingEnv", "Rollout", "EnvSnapshot"]


@dataclass(frozen=True)
class EnvConfig:
    """Settings of the drawing world.

    ``max_joint_speed``: the joint speed (rad/s) a command of 1 means, capped by each joint's URDF velocity
    limit; None (the default): the arm's :attr:`~fep_bullet.arm.Arm.default_joint_speed`.  An unset
    ``canvas.extent`` (the default) becomes the arm's :attr:`~fep_bullet.arm.Arm.default_extent`, as in a run
    (:func:`fep_bullet.world.make_env`); for the default arm these are 1.2 rad/s and 2.0 m.
    """

    max_joint_speed: float | None = None
    sim: SimConfig = field(default_factory=SimConfig)
    canvas: CanvasConfig = field(default_factory=lambda: CanvasConfig(extent=None))

    def __post_init__(self) -> None:
        v = self.max_joint_speed
        if v is not None and not is_positive(v):
            raise ParameterError(f"env.max_joint_speed must be a positive speed in rad/s, got {v!r}.")


@dataclass(frozen=True)
class Rollout:
    """What one :meth:`DrawingEnv.run` returns: ``image`` (size, size) in {0, 1}, ``joint_angles`` (rad)
    after each control step (T, n_joints), and ``pen_path`` in canvas metres (T + 1, 2), from the
    position before the run.
    """

    image: np.ndarray
    joint_angles: np.ndarray
    pen_path: np.ndarray


@dataclass(frozen=True)
class EnvSnapshot:
    """Arm and canvas state, from :meth:`DrawingEnv.snapshot`."""

    sim: Snapshot
    image: np.ndarray
    pen: np.ndarray


class DrawingEnv:
    """An :class:`~fep_bullet.arm.Arm` drawing on a canvas in a headless pybullet world."""

    def __init__(self, arm: Arm, config: EnvConfig | None = None) -> None:
        self.arm = arm
        config = config or EnvConfig()
        if config.canvas.extent is None:
            config = dataclasses.replace(config, canvas=dataclasses.replace(config.canvas, extent=arm.default_extent))
        if config.max_joint_speed is None:
            config = dataclasses.replace(config, max_joint_speed=arm.default_joint_speed)
        self.config = config
        self.sim = Simulation(arm.sim_urdf, arm.joint_names, arm.initial_posture, config.sim, arm.inertia_bound)
        self.canvas = Canvas(config.canvas)
        self.n_joints = arm.n_joints
        self.speed = np.minimum(config.max_joint_speed, arm.velocity_limits)
        self._pen = np.zeros(2)  # canvas metres; the canvas origin is the pen's start

    @classmethod
    def from_urdf(cls, path: str | os.PathLike | None = None, pen_frame: str | None = None,
                  config: EnvConfig | None = None, initial_posture=None, canvas_normal=None) -> "DrawingEnv":
        """Build the arm from a URDF (default arm when ``path`` is None) and its world."""
        return cls(Arm.from_urdf(path, pen_frame=pen_frame, initial_posture=initial_posture,
                                 canvas_normal=canvas_normal), config)

    def reset(self) -> None:
        """Reset the arm to its initial posture and blank the canvas."""
        self.sim.reset()
        self.canvas.clear()
        self._pen = np.zeros(2)

    def check_commands(self, velocities: np.ndarray) -> np.ndarray:
        """Validate commands: shape (T, n_joints), finite, within [-1, 1]."""
        v = np.asarray(velocities, dtype=float)
        if v.ndim != 2 or v.shape[1] != self.n_joints:
            raise InputError(f"velocities must have shape (T, {self.n_joints}), got {v.shape}.")
        if not np.all(np.isfinite(v)):
            raise InputError("velocities contain NaN or inf.")
        if v.size and np.max(np.abs(v)) > 1.0 + 1e-12:
            raise InputError(f"velocity commands must lie in [-1, 1], got a value of {np.max(np.abs(v)):.6g}.")
        return v

    def run(self, velocities: np.ndarray) -> Rollout:
        """Drive the arm with commands in [-1, 1], shape (T, n_joints), one per control period, and draw.

        A command of 1 means ``max_joint_speed`` rad/s.  The image keeps
        accumulating until :meth:`reset`; the joint angles are pybullet's and the
        pen path comes from Pinocchio FK (:meth:`~fep_bullet.arm.Arm.project`).
        """
        return self._run(self.check_commands(velocities))

    def _run(self, v: np.ndarray) -> Rollout:
        q = self.sim.run(v * self.speed)
        path = np.empty((q.shape[0] + 1, 2))
        path[0] = self._pen
        path[1:] = self.arm.project(self.arm._rollout_pen_positions(q))
        self.canvas.draw(path)
        self._pen = path[-1].copy()
        return Rollout(self.canvas.image.copy(), q, path)

    def snapshot(self) -> EnvSnapshot:
        """Save the arm's simulator state, the canvas and the pen position."""
        return EnvSnapshot(self.sim.snapshot(), self.canvas.image.copy(), self._pen.copy())

    def restore(self, snap: EnvSnapshot) -> None:
        """Bring back a snapshot exactly (arm, motor command, canvas, pen)."""
        self.sim.restore(snap.sim)
        self.canvas.image[...] = snap.image
        self._pen = snap.pen.copy()

    def release(self, snap: EnvSnapshot) -> None:
        """Free a snapshot's simulator memory."""
        self.sim.release(snap.sim)

    def close(self) -> None:
        """Close the pybullet client."""
        self.sim.close()

    def __enter__(self) -> "DrawingEnv":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
