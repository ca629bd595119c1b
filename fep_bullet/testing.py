"""Kinematics checks of a URDF arm, for a user's own pytest suite and for ``fep-bullet verify``.

Each ``check_*`` computes one quantity two independent ways, over configurations drawn uniformly within the
joint limits (unlimited joints: [-pi, pi]), and returns a :class:`Check` with the worst case; its ``assert_*``
twin raises AssertionError with that message when it fails.  Every function takes ``urdf`` (a path, None for
the default arm, or an :class:`Arm`) and ``pen_frame``; the sampled ones ``samples`` and ``seed`` (the same
seed gives the same configurations in every check); the pybullet ones ``bullet_urdf``, another file for
pybullet to load, checked against the arm's Pinocchio model.
"""

from __future__ import annotations

import functools
import io
import math
import os
from dataclasses import dataclass
from typing import Union

import numpy as np

from .arm import Arm
from .errors import URDFError
from .sim import SimConfig, Simulation
from .urdf_model import compile_xacro

__all__ = ["Check", "random_configurations", "check_fk_matches_pybullet", "assert_fk_matches_pybullet",
           "check_fk_matches_yourdfpy", "assert_fk_matches_yourdfpy",
           "check_jacobian_matches_finite_differences", "assert_jacobian_matches_finite_differences",
           "check_velocity_control_tracks", "assert_velocity_control_tracks",
           "check_velocity_control_stops_at_limits", "assert_velocity_control_stops_at_limits",
           "check_pen_moves_in_canvas_plane", "assert_pen_moves_in_canvas_plane", "gravity_load"]

#: A URDF file, ``None`` for the default arm, or an :class:`Arm` already built.
UrdfArg = Union[str, os.PathLike, Arm, None]
PathArg = Union[str, os.PathLike, None]


@dataclass(frozen=True)
class Check:
    """One check's outcome: ``value``, the worst error (the canvas-plane check: the second singular
    value), against ``tolerance`` (at most, or ``at_least``), both in ``unit``; ``worst`` says where."""

    name: str
    value: float
    tolerance: float
    unit: str
    passed: bool
    worst: str
    at_least: bool = False

    @property
    def bound(self) -> str:
        """The tolerance as a bound on the value, e.g. ``<= 1e-05 m``."""
        return f"{'>=' if self.at_least else '<='} {self.tolerance:.3g} {self.unit}"

    @property
    def message(self) -> str:
        """One line: the check, its verdict, the worst case and the tolerance."""
        verdict = "passed" if self.passed else "FAILED"
        return f"{self.name} {verdict}: worst {self.value:.3g} {self.unit} (needs {self.bound}) at {self.worst}."


def _arm(urdf, pen_frame: str | None) -> Arm:
    return urdf if isinstance(urdf, Arm) else Arm.from_urdf(urdf, pen_frame=pen_frame)


def _simulation(arm: Arm, bullet_urdf, config: SimConfig | None = None) -> Simulation:
    """The arm in pybullet, from its generated URDF or that of ``bullet_urdf``, which must hold the same
    joints on the chain to the same pen link."""
    other = arm if bullet_urdf is None else Arm.from_urdf(bullet_urdf, pen_frame=arm.pen_frame)
    if other.joint_names != arm.joint_names:
        raise URDFError(f"{other.urdf_path} has joints {', '.join(other.joint_names)} on the chain to "
                        f"{arm.pen_frame!r}, not those of {arm.urdf_path} ({', '.join(arm.joint_names)}).")
    return Simulation(other.sim_urdf, arm.joint_names, arm.initial_posture, config, other.inertia_bound)


def _q(q: np.ndarray) -> str:
    return "q = (" + ", ".join(f"{a:.4f}" for a in q) + ") rad"


def _full_speed(arm: Arm, speed: float | None) -> np.ndarray:
    """Joint speeds (rad/s): ``speed`` (default: what a command of 1 means in the arm's world,
    :attr:`Arm.default_joint_speed`), capped by each joint's URDF velocity limit as the env caps it."""
    return np.minimum(arm.default_joint_speed if speed is None else speed, arm.velocity_limits)


def _asserting(check):
    """The ``assert_*`` twin of a ``check_*`` function: the same arguments, AssertionError when it fails."""
    @functools.wraps(check)
    def assert_(*args, **kwargs) -> Check:
        result = check(*args, **kwargs)
        if not result.passed:
            raise AssertionError(result.message)
        return result

    assert_.__name__ = assert_.__qualname__ = check.__name__.replace("check_", "assert_", 1)
    assert_.__doc__ = f"Like :func:`{check.__name__}`, but raise AssertionError with its message when it fails."
    return assert_


def random_configurations(arm: Arm, samples: int, seed: int | np.random.Generator = 0) -> np.ndarray:
    """Joint angles (rad), shape (samples, n_joints), uniform within the limits (unlimited: [-pi, pi])."""
    lo = np.maximum(arm.lower, -math.pi)
    hi = np.minimum(arm.upper, math.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(samples, arm.n_joints))


def _worst_of(name: str, errors: np.ndarray, qs: np.ndarray, tolerance: float, unit: str) -> Check:
    """The check over sampled configurations: the largest error and where it happened."""
    i = int(np.argmax(errors))
    value = float(errors[i])
    where = f"configuration {i + 1} of {len(qs)}, {_q(qs[i])}"
    return Check(name, value, tolerance, unit, bool(value <= tolerance), where)


# ------------------------------------------------------------------ forward kinematics
def check_fk_matches_pybullet(urdf: UrdfArg = None, pen_frame: str | None = None, samples: int = 50,
                              atol: float = 1e-5, seed: int | np.random.Generator = 0,
                              bullet_urdf: PathArg = None) -> Check:
    """Pinocchio's pen position against pybullet's pen link frame (m), worst over ``samples`` configurations."""
    arm = _arm(urdf, pen_frame)
    qs = random_configurations(arm, samples, seed)
    with _simulation(arm, bullet_urdf) as sim:
        bullet = []
        for q in qs:
            sim.set_joint_positions(q)
            bullet.append(sim.link_position(arm.pen_frame))
    errors = np.linalg.norm(arm.pen_positions(qs) - np.array(bullet), axis=1)
    return _worst_of("FK: Pinocchio vs pybullet", errors, qs, atol, "m")


def check_fk_matches_yourdfpy(urdf: UrdfArg = None, pen_frame: str | None = None, samples: int = 50,
                              atol: float = 1e-9, seed: int | np.random.Generator = 0) -> Check:
    """Pinocchio's pen position against yourdfpy's (m), worst over ``samples`` configurations."""
    import yourdfpy

    arm = _arm(urdf, pen_frame)
    qs = random_configurations(arm, samples, seed)
    path = arm.urdf_path  # yourdfpy reads URDF only: a .xacro file as what it compiles to
    source = io.BytesIO(compile_xacro(path)) if path.name.lower().endswith(".xacro") else str(path)
    robot = yourdfpy.URDF.load(source, build_scene_graph=True, load_meshes=False,
                               build_collision_scene_graph=False, load_collision_meshes=False)
    other = []
    for q in qs:
        robot.update_cfg({**arm.held_angles, **dict(zip(arm.joint_names, q))})
        other.append(robot.get_transform(arm.pen_frame)[:3, 3])
    errors = np.linalg.norm(arm.pen_positions(qs) - np.array(other), axis=1)
    return _worst_of("FK: Pinocchio vs yourdfpy", errors, qs, atol, "m")


def check_jacobian_matches_finite_differences(urdf: UrdfArg = None, pen_frame: str | None = None,
                                              samples: int = 50, atol: float = 1e-6,
                                              seed: int | np.random.Generator = 0, step: float = 1e-6) -> Check:
    """``Arm.jacobian`` against central differences of the pen position (m/rad), largest entry error."""
    arm = _arm(urdf, pen_frame)
    qs = random_configurations(arm, samples, seed)
    errors = np.empty(len(qs))
    for s, q in enumerate(qs):
        shifts = step * np.eye(arm.n_joints)
        fd = (arm.pen_positions(q + shifts) - arm.pen_positions(q - shifts)).T / (2.0 * step)
        errors[s] = np.max(np.abs(arm.jacobian(q) - fd))
    return _worst_of("Jacobian vs finite differences", errors, qs, atol, "m/rad")


# ------------------------------------------------------------------ velocity control
def check_velocity_control_tracks(urdf: UrdfArg = None, pen_frame: str | None = None,
                                  samples: int = 50, atol: float = 0.01, seed: int | np.random.Generator = 0,
                                  bullet_urdf: PathArg = None, settle: int = 10,
                                  steps: int = 20, speed: float | None = None, sim: SimConfig | None = None) -> Check:
    """Joint speeds in pybullet against constant commands (rad/s), from the start posture and ``samples`` others.

    Every joint at once is commanded at ``speed`` (default: what a command of 1 means in the arm's world,
    :attr:`Arm.default_joint_speed`) away from its nearer limit, slower where the room left would not last
    ``steps`` periods.  After ``settle`` periods (for motors that accelerate over several), the speed over
    each period must be within ``atol`` of the command.  ``sim``: the physics settings (default: gravity
    compensated, as in every world).  Where the worst joint's motor ran at its effort limit, the URDF's motor
    is too weak for the speed, and ``worst`` says so with the effort.
    """
    arm = _arm(urdf, pen_frame)
    speed = _full_speed(arm, speed)
    postures = np.vstack([arm.initial_posture, random_configurations(arm, samples, seed)])
    errors = np.empty((len(postures), arm.n_joints))
    commands = np.empty_like(postures)
    with _simulation(arm, bullet_urdf, sim) as world:
        dt = world.config.control_period
        for s, q0 in enumerate(postures):
            up, down = arm.upper - q0, q0 - arm.lower
            room = np.maximum(up, down)
            commands[s] = np.where(up >= down, 1.0, -1.0) * np.minimum(speed, 0.5 * room / (steps * dt))
            world.set_joint_positions(q0)
            q = np.vstack([q0, world.run(np.tile(commands[s], (steps, 1)))])
            errors[s] = np.max(np.abs(np.diff(q[settle:], axis=0) / dt - commands[s]), axis=0)
        i, j = np.unravel_index(int(np.argmax(errors)), errors.shape)
        world.set_joint_positions(postures[i])  # the worst case again, one period at a time, to read its motor
        torque = 0.0
        for _ in range(steps):
            world.run(commands[i][None])
            torque = max(torque, abs(float(world.motor_torques()[j])))
        effort = float(world.motor_forces[j])
    where = (f"joint {arm.joint_names[j]!r}, from " + ("the start posture" if i == 0 else
                                                       f"configuration {i} of {samples}") + f", {_q(postures[i])}")
    worst = float(errors[i, j])
    if worst > atol and torque >= effort * (1.0 - 1e-9):
        where += (f", its motor at the URDF's effort limit of {effort:.4g} N m: too weak for "
                  f"{abs(commands[i, j]):.4g} rad/s (a lower --max-joint-speed, or a larger effort in the URDF)")
    return Check("velocity control: joint speeds", worst, atol, "rad/s", worst <= atol, where)


def check_velocity_control_stops_at_limits(urdf: UrdfArg = None, pen_frame: str | None = None,
                                           atol: float = 1e-3, bullet_urdf: PathArg = None,
                                           approach: float = 0.5, hold: int = 20,
                                           speed: float | None = None, sim: SimConfig | None = None) -> Check:
    """How far each limited joint, driven at ``speed`` into each of its limits, ends from it (rad).

    The joint starts ``approach`` rad from the limit (less for a short range), the others at the start
    posture, and is driven until ``hold`` periods after it should have arrived, braking included (the
    simulation slows a joint before its limit as fast as its motor can: :attr:`Simulation.speed_steps`); the
    error is the larger of the overshoot and the distance from the limit over those periods.  Continuous
    joints are skipped.
    """
    arm = _arm(urdf, pen_frame)
    speed = _full_speed(arm, speed)
    cases: list[tuple[float, str]] = []
    with _simulation(arm, bullet_urdf, sim) as sim:
        dt = sim.config.control_period
        for i, joint in enumerate(arm.joints):
            lo, hi = arm.lower[i], arm.upper[i]
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo and speed[i] > 0):
                continue  # no limits (continuous), or a joint that cannot move
            d = min(approach, (hi - lo) / 2.0)
            for limit, sign, side in ((hi, 1.0, "upper"), (lo, -1.0, "lower")):
                q0 = arm.initial_posture.copy()
                q0[i] = limit - sign * d
                sim.set_joint_positions(q0)
                braking = math.floor(speed[i] / sim.speed_steps[i]) if math.isfinite(sim.speed_steps[i]) else 0
                commands = np.zeros((math.ceil(d / (speed[i] * dt)) + braking + hold, arm.n_joints))
                commands[:, i] = sign * speed[i]
                q = sim.run(commands)[:, i]
                error = max(float(np.max(sign * (q - limit))), float(np.max(np.abs(q[-hold:] - limit))))
                cases.append((error, f"joint {joint.name!r} driven into its {side} limit {limit:.4g} rad, "
                                     f"ending at {q[-1]:.4f} rad"))
    error, where = max(cases, key=lambda c: c[0]) if cases else (0.0, "no joint with limits")
    return Check("velocity control: stops at limits", error, atol, "rad", error <= atol, where)


def gravity_load(urdf: UrdfArg = None, pen_frame: str | None = None, samples: int = 50,
                 seed: int | np.random.Generator = 0) -> tuple[float, str]:
    """The largest share of a joint's URDF effort that gravity alone takes, over the start posture and
    ``samples`` configurations, and where: above 1 that motor could not hold the arm up without the
    simulation's compensation (a property of the URDF; not a check, as the world compensates gravity).
    (0, "no joint has an effort") when the URDF gives none."""
    arm = _arm(urdf, pen_frame)
    efforts = np.array([j.effort if 0 < j.effort < math.inf else math.inf for j in arm.joints])
    if not np.isfinite(efforts).any():
        return 0.0, "no joint has an effort in the URDF"
    postures = np.vstack([arm.initial_posture, random_configurations(arm, samples, seed)])
    shares = np.array([np.abs(arm.gravity_torques(q)) / efforts for q in postures])
    i, j = np.unravel_index(int(np.argmax(shares)), shares.shape)
    return float(shares[i, j]), f"joint {arm.joint_names[j]!r} ({efforts[j]:.4g} N m) at {_q(postures[i])}"


# ------------------------------------------------------------------ the canvas plane
def check_pen_moves_in_canvas_plane(urdf: UrdfArg = None, pen_frame: str | None = None,
                                    tol: float = 1e-6) -> Check:
    """Second singular value (m/rad) of the Jacobian projected on the canvas plane at the start posture:
    above ``tol`` (rank 2) the pen can move in every canvas direction.
    """
    arm = _arm(urdf, pen_frame)
    q0 = arm.initial_posture
    J = np.stack([arm.canvas_u, arm.canvas_v]) @ arm.jacobian(q0)
    s = np.linalg.svd(J, compute_uv=False)
    sigma2 = float(s[1]) if s.size > 1 else 0.0
    rank = int(np.sum(s > tol))
    return Check("pen moves in the canvas plane", sigma2, tol, "m/rad", rank == 2,
                 f"the start posture {_q(q0)} (rank {rank} of 2)", at_least=True)


assert_fk_matches_pybullet = _asserting(check_fk_matches_pybullet)
assert_fk_matches_yourdfpy = _asserting(check_fk_matches_yourdfpy)
assert_jacobian_matches_finite_differences = _asserting(check_jacobian_matches_finite_differences)
assert_velocity_control_tracks = _asserting(check_velocity_control_tracks)
assert_velocity_control_stops_at_limits = _asserting(check_velocity_control_stops_at_limits)
assert_pen_moves_in_canvas_plane = _asserting(check_pen_moves_in_canvas_plane)
