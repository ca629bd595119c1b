"""Headless pybullet simulation of an arm under joint-velocity control, the camera included.

Only this module imports pybullet.  Each :class:`Simulation` owns one client (DIRECT, or GUI where a
display exists), so several simulations live in one process without sharing state.  One velocity
command is sent per *control period* (default 0.01 s), over ``substeps`` physics steps of
``control_period / substeps`` seconds each.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from itertools import chain
from operator import itemgetter
from pathlib import Path
from types import BuiltinFunctionType

import numpy as np

from .errors import ParameterError, is_count, is_positive

__all__ = ["SimConfig", "Simulation", "Snapshot", "display_problem"]

_first = itemgetter(0)


class _BulletClient:
    """pybullet's functions with one physics client's id filled in, as ``pybullet_utils``' BulletClient
    (whose ``connect(options='')`` prints "argv[0]=" on stdout)."""

    def __init__(self, p, mode: int) -> None:
        self._p = p
        self._client = p.connect(mode)

    def __getattr__(self, name: str):
        attr = getattr(self._p, name)
        return functools.partial(attr, physicsClientId=self._client) if isinstance(attr, BuiltinFunctionType) else attr


def _bullet_client(mode_name: str) -> _BulletClient:
    """A client in pybullet's mode ``mode_name``, pybullet imported with its "pybullet build time" banner
    (printed by its C code) kept off the terminal."""
    import ctypes
    import sys

    if "pybullet" not in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(fd) for fd in (1, 2)]
        quiet = os.open(os.devnull, os.O_WRONLY)
        try:
            for fd in (1, 2):
                os.dup2(quiet, fd)
            import pybullet  # noqa: F401
            ctypes.CDLL(None).fflush(None)  # C's buffers too, when the stream is a pipe or a file
        finally:
            for fd, old in zip((1, 2), saved):
                os.dup2(old, fd)
                os.close(old)
            os.close(quiet)
    p = sys.modules["pybullet"]
    return _BulletClient(p, getattr(p, mode_name))


def _guard(cmd: list[float], q: list[float], guarded: list[tuple[int, float, float, float, float, float]],
           inv_dt: float) -> None:
    """Reduce, in place, each guarded joint's command (rad/s) so that the joint can still stop at its limit.

    ``guarded`` holds (position in ``cmd``, lower, upper, ``u``, ``u * dt``, ``far``), ``u`` the most the
    joint's motor can change its speed in one period (rad/s), ``far`` a distance from the limit (rad) beyond
    which no command of the run needs cutting; ``q`` the angles now, ``inv_dt`` 1 / period.  Within ``u * dt``
    of a limit the joint may go at most the rest of the way in the coming period, as one period's braking
    stops it; farther out, at most the speed from which braking by ``u`` each period ends at the limit
    (:func:`_braking_speed`).
    """
    for i, lo, hi, u, reach, far in guarded:
        c = cmd[i]
        if c > 0.0:
            room = hi - q[i]
            if room >= far:
                continue
            if room <= reach:
                vmax = room * inv_dt
            else:
                vmax = _braking_speed(room, u, reach)
            if c > vmax:
                cmd[i] = vmax if vmax > 0.0 else 0.0
        elif c < 0.0:
            room = q[i] - lo
            if room >= far:
                continue
            if room <= reach:
                vmin = -room * inv_dt
            else:
                vmin = -_braking_speed(room, u, reach)
            if c < vmin:
                cmd[i] = vmin if vmin < 0.0 else 0.0


def _braking_speed(room: float, u: float, reach: float) -> float:
    """The largest speed (rad/s) at which a joint ``room`` rad from its limit, moving one period and then
    slowing by ``u`` rad/s each period (``reach`` = ``u`` x period, the distance one period at ``u`` covers),
    stops at the limit.  From speed ``x u`` the periods cover ``reach`` x (x + (x - 1) + ... + (x - K)),
    K = floor(x), that is ``reach`` x (K + 1)(x - K / 2); solved for x."""
    ratio = room / reach
    k = math.floor((math.sqrt(8.0 * ratio + 1.0) - 1.0) / 2.0)
    return u * (ratio / (k + 1) + k / 2.0)


def _braking_room(speed: float, u: float, dt: float) -> float:
    """The distance (rad) a joint at ``speed`` covers in one period and then braking by ``u`` rad/s each period:
    the inverse of :func:`_braking_speed` (one period's travel when ``u`` is infinite)."""
    if not math.isfinite(u):
        return speed * dt
    x = speed / u
    k = math.floor(x)
    return u * dt * (k + 1) * (x - k / 2.0)


#: The motor force (N m) of a joint whose URDF gives no effort (none, or 0): more than any arm needs, so that
#: the joint moves as commanded.
UNLIMITED_FORCE = 1e9

#: Gravity (m/s^2, along -z) when the world runs uncompensated.
GRAVITY = 9.81

#: Iterations of pybullet's constraint solver per step (its default is 50).  The motors of a 6- or 7-joint arm
#: are coupled through its inertia, and 50 iterations left the joints of example-robot-data's Panda up to
#: 0.06 rad/s off their commands; the solver stops early once it has converged, as it does on the default arm.
SOLVER_ITERATIONS = 200


def display_problem() -> str | None:
    """Why pybullet's GUI cannot open here (one clause), or None when an X display can be opened: DISPLAY must
    be set and libX11's XOpenDisplay must connect to it, checked without pybullet, which would print its X11 log
    and exit."""
    import ctypes
    import ctypes.util

    display = os.environ.get("DISPLAY", "")
    if not display:
        return "DISPLAY is not set"
    name = ctypes.util.find_library("X11")
    if name is None:
        return "libX11 is not installed"
    x11 = ctypes.CDLL(name)
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    handle = x11.XOpenDisplay(None)
    if not handle:
        return f"the X display {display!r} cannot be opened"
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    x11.XCloseDisplay(handle)
    return None


@dataclass(frozen=True)
class SimConfig:
    """Physics settings: ``control_period`` (s between commands), ``substeps`` (physics steps per period),
    ``motor_force`` (N m for every actuated joint; None: each joint's URDF effort, :data:`UNLIMITED_FORCE`
    where it gives none), ``gui`` (pybullet's GUI instead of DIRECT, needs a display) and
    ``gravity_compensation``: true (the default), gravity is compensated exactly, as by a controller that adds
    each joint's gravity torque to its motor's, so the motors' effort goes to the motion alone; false, the
    arm hangs in gravity (9.81 m/s^2 along -z) and its velocity motors hold it up within their effort."""

    control_period: float = 0.01
    substeps: int = 1
    motor_force: float | None = None
    gui: bool = False
    # Written to TOML only when set, so that earlier runs' config text stays the same.
    gravity_compensation: bool = field(default=True, metadata={"omit_default": True})

    def __post_init__(self) -> None:
        if not is_positive(self.control_period):
            raise ParameterError(f"sim.control_period must be a positive number of seconds, got {self.control_period!r}.")
        if not is_count(self.substeps):
            raise ParameterError(f"sim.substeps must be an integer >= 1, got {self.substeps!r}.")
        if self.motor_force is not None and not is_positive(self.motor_force):
            raise ParameterError(f"sim.motor_force must be a positive number of N m, got {self.motor_force!r}.")
        if self.gui and (problem := display_problem()):
            raise ParameterError(f"sim.gui (--gui) opens pybullet's window, which needs a display, but {problem}; "
                                 f"run without --gui, or where a display is.")

    @property
    def timestep(self) -> float:
        """Physics timestep in seconds."""
        return self.control_period / self.substeps


@dataclass(frozen=True)
class Snapshot:
    """The simulator's full state at one moment (see :meth:`Simulation.snapshot`)."""

    state_id: int
    command: tuple[float, ...]
    q: tuple[float, ...]
    owner: int


class Simulation:
    """One pybullet world holding one fixed-base arm: ``urdf``, URDF text (:attr:`fep_bullet.arm.Arm.sim_urdf`)
    or a file path; ``joint_names``, the actuated joints in chain order; ``initial_posture``, their start
    angles (rad); ``inertia``, per joint the most inertia (kg m^2) its motor ever moves
    (:attr:`fep_bullet.arm.Arm.inertia_bound`), which with the motor force sets how fast the joint can brake
    before a limit (None: every motor stops its joint within one period)."""

    def __init__(self, urdf: str | Path, joint_names: tuple[str, ...],
                 initial_posture: np.ndarray, config: SimConfig | None = None, inertia=None) -> None:
        self.config = config or SimConfig()
        self._p = p = _bullet_client("GUI" if self.config.gui else "DIRECT")
        self._cid = p._client
        if self._cid < 0:
            raise RuntimeError("pybullet could not open a physics client.")
        p.resetSimulation()
        p.setGravity(0.0, 0.0, 0.0 if self.config.gravity_compensation else -GRAVITY)
        p.setPhysicsEngineParameter(fixedTimeStep=self.config.timestep, numSubSteps=0, deterministicOverlappingPairs=1,
                                    numSolverIterations=SOLVER_ITERATIONS)
        self._body = self._load(urdf)
        by_name: dict[str, int] = {}
        self._link_index: dict[str, int] = {}
        limits: dict[str, tuple[float, float, float]] = {}
        movable: list[int] = []
        for j in range(p.getNumJoints(self._body)):
            info = p.getJointInfo(self._body, j)
            name = info[1].decode()
            by_name[name] = j
            self._link_index[info[12].decode()] = j
            limits[name] = (info[8], info[9], info[10])
            if info[2] != p.JOINT_FIXED:
                movable.append(j)
            p.changeDynamics(self._body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        missing = [n for n in joint_names if n not in by_name]
        if missing:
            raise RuntimeError(f"pybullet did not load joints {missing}.")
        self.joint_names = tuple(joint_names)
        self._idx = [by_name[n] for n in joint_names]
        self._held = [j for j in movable if j not in self._idx]
        force = self.config.motor_force
        self._forces = [float(force) if force is not None else float(limits[n][2]) if limits[n][2] > 0
                        else UNLIMITED_FORCE for n in joint_names]
        self.initial_posture = np.asarray(initial_posture, dtype=float).copy()
        self._n = len(self._idx)
        self._states: list[int] = []
        # Finite joint limits, as (joint position in our order, lower, upper, the most the motor can change the
        # joint's speed in one period (rad/s), the distance it covers at that speed in one period (rad)).
        dt = self.config.control_period
        brake = [math.inf if inertia is None or inertia[i] <= 0 else f / inertia[i] * dt
                 for i, f in enumerate(self._forces)]
        self._bounds = [(i, limits[n][0], limits[n][1], brake[i], brake[i] * dt) for i, n in enumerate(joint_names)
                        if limits[n][0] < limits[n][1]]
        #: Per joint, the most its motor can change its speed in one period (rad/s; inf: no bound known).
        self.speed_steps = np.array(brake)
        self.reset()

    def _load(self, urdf: str | Path) -> int:
        """Load the arm, fixed at the origin, with the inertias of the URDF."""
        p = self._p
        load = lambda f: p.loadURDF(str(f), basePosition=(0.0, 0.0, 0.0), useFixedBase=True,  # noqa: E731
                                    flags=p.URDF_USE_INERTIA_FROM_FILE)
        if not isinstance(urdf, str):
            return load(urdf)
        fd, name = tempfile.mkstemp(suffix=".urdf", prefix="fep-bullet-")  # pybullet reads only files
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(urdf)
            return load(name)
        finally:
            os.unlink(name)

    # ---------------------------------------------------------------- control
    @property
    def client_id(self) -> int:
        """The pybullet physics client id owned by this simulation."""
        return self._cid

    @property
    def body_id(self) -> int:
        """The pybullet body id of the arm."""
        return self._body

    def _send(self, velocities) -> None:
        self._p.setJointMotorControlArray(self._body, self._idx, self._p.VELOCITY_CONTROL,
                                          targetVelocities=velocities, forces=self._forces)

    def reset(self) -> None:
        """Put the arm back in its initial posture, at rest, with a zero command."""
        p = self._p
        for j in self._held:
            p.resetJointState(self._body, j, 0.0, 0.0)
        if self._held:
            p.setJointMotorControlArray(self._body, self._held, p.POSITION_CONTROL,
                                        targetPositions=[0.0] * len(self._held), forces=[1e4] * len(self._held))
        self.set_joint_positions(self.initial_posture)

    def joint_positions(self) -> np.ndarray:
        """Current joint angles (rad), shape (n_joints,), read from pybullet."""
        return np.array([s[0] for s in self._p.getJointStates(self._body, self._idx)])

    def motor_torques(self) -> np.ndarray:
        """The torque (N m) each actuated joint's motor applied in the last physics step, read from pybullet."""
        return np.array([s[3] for s in self._p.getJointStates(self._body, self._idx)])

    @property
    def motor_forces(self) -> np.ndarray:
        """Each actuated joint's motor force limit (N m): the URDF effort, or :attr:`SimConfig.motor_force`."""
        return np.array(self._forces)

    def joint_velocities(self) -> np.ndarray:
        """Current joint speeds (rad/s), shape (n_joints,), read from pybullet."""
        return np.array([s[1] for s in self._p.getJointStates(self._body, self._idx)])

    def run(self, velocities: np.ndarray) -> np.ndarray:
        """Apply one velocity command (rad/s) per control period; joint angles (rad) after each, (T, n_joints).

        ``velocities`` (T, n_joints) is already validated and scaled.  A command that would carry a joint
        past its limit within the coming period is reduced so that the joint stops at the limit
        (pybullet's own limit constraint lets it overshoot).
        """
        p, body, idx, forces = self._p, self._body, self._idx, self._forces
        setm, step, gets = p.setJointMotorControlArray, p.stepSimulation, p.getJointStates
        mode = p.VELOCITY_CONTROL
        substeps = self.config.substeps
        dt = self.config.control_period
        T = velocities.shape[0]
        if T == 0:
            return np.empty((0, self._n))
        if self.config.gui and T > 1:  # in pybullet's window: one period at a time, in real time, to watch
            return np.concatenate([self._paced(velocities[t:t + 1], dt) for t in range(T)])
        cmds = velocities.tolist()
        q0 = self._q
        # Only joints that could come within braking distance of their run's fastest command from a limit need
        # the per-step guard (travel bounded by the summed commands, plus a margin for tracking).
        speed = np.abs(velocities)
        travel = (speed.sum(axis=0) * dt + 0.01).tolist()
        top = speed.max(axis=0).tolist()
        guarded = [(i, lo, hi, u, reach, far) for i, lo, hi, u, reach in self._bounds
                   for far in [_braking_room(top[i], u, dt) * (1.0 + 1e-9) + 1e-12]
                   if travel[i] + far >= hi - q0[i] or travel[i] + far >= q0[i] - lo]
        states: list = [None] * T
        if not guarded:
            for t in range(T):
                setm(body, idx, mode, targetVelocities=cmds[t], forces=forces)
                for _ in range(substeps):
                    step()
                states[t] = gets(body, idx)
        else:
            inv_dt = 1.0 / dt
            q = q0
            for t in range(T):
                cmd = cmds[t]
                _guard(cmd, q, guarded, inv_dt)
                setm(body, idx, mode, targetVelocities=cmd, forces=forces)
                for _ in range(substeps):
                    step()
                st = gets(body, idx)
                states[t] = st
                q = [s[0] for s in st]
        # Positions are item 0 of each joint's state tuple; one pass over all of them.
        out = np.fromiter(map(_first, chain.from_iterable(states)), float, count=T * self._n).reshape(T, self._n)
        self._command = cmds[-1]
        self._q = out[-1].tolist()
        return out

    def _paced(self, velocity: np.ndarray, dt: float) -> np.ndarray:
        start = time.perf_counter()
        q = self.run(velocity)
        time.sleep(max(0.0, dt - (time.perf_counter() - start)))
        return q

    def step_costs(self, velocities: np.ndarray, repeats: int = 5) -> dict[str, float]:
        """Seconds per control step of each part of :meth:`run` for these (scaled) commands, each timed
        alone from a reset (medians of ``repeats``): ``command`` (the velocity command), ``physics``
        (``stepSimulation`` under the commands: commands and steps, less the commands), ``joint_reads``
        (``getJointStates``) and ``limit_guard`` (every joint with limits guarded, the dearest case)."""
        p, body, idx, forces = self._p, self._body, self._idx, self._forces
        setm, gets, mode = p.setJointMotorControlArray, p.getJointStates, p.VELOCITY_CONTROL
        cmds = velocities.tolist()
        guarded = [b + (math.inf,) for b in self._bounds]
        inv_dt, q = 1.0 / self.config.control_period, self.initial_posture.tolist()

        def command():
            for c in cmds:
                setm(body, idx, mode, targetVelocities=c, forces=forces)

        def joint_reads():
            for _ in cmds:
                gets(body, idx)

        def limit_guard():
            for c in cmds:
                _guard(list(c), q, guarded, inv_dt)

        def timed(fn) -> float:
            self.reset()
            t0 = time.perf_counter()
            fn()
            return (time.perf_counter() - t0) / max(len(cmds), 1)

        parts = {"command": command, "physics": functools.partial(self.step_only, velocities),
                 "joint_reads": joint_reads, "limit_guard": limit_guard}
        out = {name: float(np.median([timed(fn) for _ in range(repeats)])) for name, fn in parts.items()}
        out["physics"] = max(0.0, out["physics"] - out["command"])
        self.reset()
        return out

    def step_only(self, velocities: np.ndarray) -> None:
        """The physics floor of ``fep-bullet bench``: send each command (rad/s) and step, reading nothing back."""
        p, body, idx, forces = self._p, self._body, self._idx, self._forces
        setm, step, mode = p.setJointMotorControlArray, p.stepSimulation, p.VELOCITY_CONTROL
        for cmd in velocities.tolist():
            setm(body, idx, mode, targetVelocities=cmd, forces=forces)
            for _ in range(self.config.substeps):
                step()

    # ------------------------------------------------------- snapshot/restore
    def snapshot(self) -> Snapshot:
        """Save the whole simulator state (pybullet ``saveState``) and the motor command."""
        sid = self._p.saveState()
        self._states.append(sid)
        return Snapshot(sid, tuple(self._command), tuple(self._q), self._cid)

    def restore(self, snap: Snapshot) -> None:
        """Bring back a :class:`Snapshot` exactly, re-issuing its motor command (``restoreState`` does not)."""
        if snap.owner != self._cid:
            raise ValueError("this snapshot belongs to another simulation.")
        self._p.restoreState(stateId=snap.state_id)
        self._command = list(snap.command)
        self._send(self._command)
        self._q = list(snap.q)

    def release(self, snap: Snapshot) -> None:
        """Free the memory pybullet holds for a snapshot."""
        if snap.state_id in self._states:
            self._p.removeState(snap.state_id)
            self._states.remove(snap.state_id)

    def close(self) -> None:
        """Disconnect the pybullet client."""
        if self._cid >= 0:
            with contextlib.suppress(Exception):  # already disconnected
                self._p.disconnect()
            self._cid = -1

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------ kinematics checks
    def set_joint_positions(self, q) -> None:
        """Put the actuated joints at angles ``q`` (rad), at rest, with a zero command (:meth:`reset`,
        :mod:`fep_bullet.testing`); joints off the chain stay where :meth:`reset` put them."""
        for j, a in zip(self._idx, q):
            self._p.resetJointState(self._body, j, float(a), 0.0)
        self._command = [0.0] * self._n
        self._send(self._command)
        self._q = [float(a) for a in q]

    def link_position(self, link_name: str) -> np.ndarray:
        """World position (m) of a link's URDF frame, shape (3,), by pybullet's forward kinematics."""
        state = self._p.getLinkState(self._body, self._link_index[link_name], computeForwardKinematics=True)
        return np.array(state[4])

    # ---------------------------------------------------------------- camera
    def camera(self, target, normal, up, half: float) -> tuple:
        """View and projection matrices of a camera on the line ``target + t * normal`` (m, shape (3,) each)
        that sees exactly the square of side ``2 * half`` m centred on ``target``, ``up`` pointing up."""
        p = self._p
        dist = 10.0 * half
        eye = np.asarray(target, dtype=float) + dist * np.asarray(normal, dtype=float)
        fov = 2.0 * math.degrees(math.atan(half / dist))
        view = p.computeViewMatrix(eye.tolist(), np.asarray(target, dtype=float).tolist(),
                                   np.asarray(up, dtype=float).tolist())
        return view, p.computeProjectionMatrixFOV(fov, 1.0, 0.1 * dist, 3.0 * dist)

    def render(self, view, proj, pixels: int) -> np.ndarray:
        """RGB image (pixels, pixels, 3), uint8, of this world by TinyRenderer (no display needed)."""
        rgba = self._p.getCameraImage(pixels, pixels, viewMatrix=view, projectionMatrix=proj,
                                      renderer=self._p.ER_TINY_RENDERER)[2]
        return np.asarray(rgba, dtype=np.uint8).reshape(pixels, pixels, 4)[..., :3]
