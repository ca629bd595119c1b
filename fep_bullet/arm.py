"""The arm: a URDF serial chain, its pen frame, its kinematics and its canvas plane.

``Arm.from_urdf`` parses the user's URDF once (:mod:`fep_bullet.urdf_model`) and generates from it the text
that Pinocchio (here) and pybullet (:mod:`fep_bullet.sim`) load.  Units: metres, radians, seconds.
"""

from __future__ import annotations

import functools
import math
import os
from importlib import resources
from pathlib import Path

import numpy as np

from controllers.kernels import compiled_twin

from .errors import InputError, PenFrameError, URDFError
from .urdf_model import ACTUATED, JointSpec, find_pen, generate, parse, reach

__all__ = ["Arm", "JointSpec", "default_urdf", "DEFAULT_POSTURE", "DEFAULT_JOINT_SPEED"]

#: Initial posture of the default arm (rad): shoulder -pi/12, elbow 2*pi/3,
#: as in the authors' notebook.  The pen then starts at (sqrt(2)/2, sqrt(2)/2, 0) m.
DEFAULT_POSTURE = (-math.pi / 12.0, 2.0 * math.pi / 3.0)

#: Joint speed (rad/s) that a command of 1 means on the default arm; other arms get the
#: speed that moves their pen as fast relative to their reach (:attr:`Arm.default_joint_speed`).
DEFAULT_JOINT_SPEED = 1.2


_kernel = None  # None until looked up, then the kernel or False


def _fk_kernel():
    """The compiled ``fep_bullet/_fk_kernel.py``, or None without numba or with ``FEP_BULLET_NO_NUMBA``."""
    global _kernel
    if _kernel is None:
        _kernel = compiled_twin("fep_bullet._fk_kernel", "pen_positions") or False
    return _kernel or None


def default_urdf() -> Path:
    """Path of the default arm, ``planar_2dof.urdf``, as installed with the package."""
    return Path(str(resources.files("fep_bullet.urdf").joinpath("planar_2dof.urdf")))


@functools.lru_cache(maxsize=1)
def _reference() -> tuple[float, float]:
    """The default arm's projected-Jacobian norm at its start posture, and its reach."""
    arm = Arm.from_urdf()
    return arm._jacobian_norm(arm.initial_posture), arm.reach


class Arm:
    """A serial chain of revolute joints ending in a pen, with its canvas plane.

    Build it with :meth:`Arm.from_urdf`.  Joint vectors ``q`` are in radians, in the order of
    :attr:`joint_names` (chain order, base to pen).  Joints that are not on the chain to the pen, and the
    prismatic, planar or floating ones on it, are fixed at their zero position.
    """

    def __init__(self, path: str | os.PathLike | None = None, pen_frame: str | None = None,
                 initial_posture: np.ndarray | list[float] | None = None,
                 canvas_normal: np.ndarray | list[float] | None = None) -> None:
        import pinocchio as pin

        path = default_urdf() if path is None else Path(path)
        parsed = parse(path)
        pen, chain = find_pen(parsed, pen_frame)
        joints = [j for j in chain if j.type in ACTUATED]
        try:
            model = pin.buildModelFromXML(generate(parsed, chain, pen, geometry=False))
        except Exception as exc:
            raise URDFError(f"{path} could not be built by Pinocchio ({' '.join(str(exc).split())}).") from None
        if not model.existFrame(pen, pin.FrameType.BODY):
            raise PenFrameError(f"{path}: Pinocchio has no frame named {pen!r}.")
        for j in joints:
            if not model.existJointName(j.name):
                raise URDFError(f"{path}: Pinocchio did not build joint {j.name!r}.")
        n = len(joints)
        self.lower = np.array([j.lower for j in joints], dtype=float)
        self.upper = np.array([j.upper for j in joints], dtype=float)
        q0 = None
        if initial_posture is None:
            if n == len(DEFAULT_POSTURE):
                q0 = np.clip(np.array(DEFAULT_POSTURE), self.lower, self.upper)
        else:
            q0 = np.asarray(initial_posture, dtype=float)
            if q0.shape != (n,) or not np.all(np.isfinite(q0)):
                raise InputError(f"initial_posture must be {n} finite angles for {path}, got {q0.tolist()}.")
            for j, a in zip(joints, q0):
                if not j.lower <= a <= j.upper:
                    raise InputError(f"initial_posture {a} rad of joint {j.name!r} is outside its limits "
                                     f"[{j.lower}, {j.upper}].")
        if canvas_normal is not None:
            canvas_normal = np.asarray(canvas_normal, dtype=float)
            if (canvas_normal.shape != (3,) or not np.all(np.isfinite(canvas_normal))
                    or not 1e-9 < np.linalg.norm(canvas_normal) < 1e9):
                raise InputError(f"canvas_normal must be 3 finite numbers, not all zero, got "
                                 f"{canvas_normal.tolist()}.")
        self._pin = pin
        self.urdf_path = path
        self.pen_frame = pen
        self.joints = tuple(joints)
        self.joint_names = tuple(j.name for j in joints)
        self.n_joints = n
        self.velocity_limits = np.array([j.velocity for j in joints], dtype=float)
        #: The URDF text pybullet loads: this arm's tree, limits, dynamics and inertials, simple visuals.
        self.sim_urdf = generate(parsed, chain, pen, geometry=True)
        #: Sum of the joint offsets from the first actuated joint to the pen (m).
        self.reach = reach(chain)
        #: Joints on the chain that are not driven: prismatic, planar and floating ones, fixed at zero, and
        #: revolute ones whose limits leave no motion ([0, 0]), fixed at their one angle.
        self.held_joints = tuple(j.name for j in chain
                                 if (j.type not in ACTUATED and j.type != "fixed") or j.held_at is not None)
        #: The angle (rad) each held revolute joint of the chain is fixed at.
        self.held_angles = {j.name: j.held_at for j in chain if j.held_at is not None}
        self.model = model
        self.data = model.createData()
        self._frame_id = model.getFrameId(pen, pin.FrameType.BODY)  # a joint may share the name
        self._joint_ids = [model.getJointId(j.name) for j in joints]
        self._idx_q = [model.joints[i].idx_q for i in self._joint_ids]
        self._idx_v = [model.joints[i].idx_v for i in self._joint_ids]
        self._nq = [model.joints[i].nq for i in self._joint_ids]
        self._q_full = pin.neutral(model).copy()
        # The fast path: every configuration coordinate is one of our joint angles.
        self._direct = model.nq == n and all(k == 1 for k in self._nq) and self._idx_q == list(range(n))
        if canvas_normal is None:
            # The first actuated joint's axis in the world (its frame does not move with q).
            pin.forwardKinematics(model, self.data, self._q_full)
            canvas_normal = self.data.oMi[self._joint_ids[0]].rotation @ np.asarray(joints[0].axis, dtype=float)
        normal = canvas_normal / np.linalg.norm(canvas_normal)
        u = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
        if np.linalg.norm(u) < 1e-6:
            u = np.array([0.0, 1.0, 0.0]) - normal[1] * normal
        u /= np.linalg.norm(u)
        self.canvas_normal, self.canvas_u, self.canvas_v = normal, u, np.cross(normal, u)
        self._basis = np.stack([u, self.canvas_v], axis=1)  # (3, 2)
        self._chain_fk = self._fk_chain()
        self.initial_posture = np.asarray(self._posture_away_from_singularities() if q0 is None else q0,
                                          dtype=float)
        self.pen_start = self.pen_position(self.initial_posture)

    @classmethod
    def from_urdf(cls, path: str | os.PathLike | None = None, pen_frame: str | None = None,
                  initial_posture: np.ndarray | list[float] | None = None,
                  canvas_normal: np.ndarray | list[float] | None = None) -> "Arm":
        """Load an arm from a URDF (or, with the ``xacro`` extra, a .xacro) file.

        ``path``: the URDF, ``None`` for the default arm (:func:`default_urdf`).  ``pen_frame``: the link that
        carries the pen; by default a link named ``pen``, else the tool frame at the chain's end
        (:func:`fep_bullet.urdf_model.find_pen`).  ``initial_posture``: start angles (rad), shape (n_joints,);
        by default :data:`DEFAULT_POSTURE` for a 2-joint arm, else :meth:`_posture_away_from_singularities`.
        ``canvas_normal``: the canvas plane's normal in world axes; by default the first joint's axis.
        """
        return cls(path, pen_frame, initial_posture, canvas_normal)

    # ------------------------------------------------------- derived defaults
    def _jacobian_norm(self, q: np.ndarray) -> float:
        """Frobenius norm of the pen's velocity Jacobian projected on the canvas (m/rad)."""
        return float(np.linalg.norm(self._basis.T @ self.jacobian(q)))

    def _posture_away_from_singularities(self) -> np.ndarray:
        """A start posture where the pen can move freely in the canvas plane.

        Coordinate ascent, from the middle of each joint's range (clipped to [-pi, pi]), over 9 evenly spaced
        angles per joint, of the canvas manipulability sqrt(det(Jp Jp^T)) (Jp: the Jacobian projected on the
        canvas) times the geometric mean of each joint's distance to its limits, 1 in the middle of the range.
        A posture with the pen below the base (world z < 0, the base at the origin) scores minus its depth, so
        that the ascent climbs out of it and ends with the pen above the base wherever the arm can reach there.
        Deterministic; a few hundred Jacobians.
        """
        lo = np.maximum(self.lower, -math.pi)
        hi = np.minimum(self.upper, math.pi)
        span = np.maximum(hi - lo, 1e-12)
        grid = np.linspace(0.05, 0.95, 9)
        floor = -1e-9 * self.reach  # rounding below z = 0 still counts as above

        def score(q: np.ndarray) -> float:
            z = float(self._pen_positions_unchecked(q[None])[0, 2])
            if z < floor:
                return z
            Jp = self._basis.T @ self.jacobian(q)
            w = math.sqrt(max(float(np.linalg.det(Jp @ Jp.T)), 0.0))
            margin = np.clip(4.0 * (q - lo) * (hi - q) / span ** 2, 1e-12, 1.0)
            return w * float(np.exp(np.mean(np.log(margin))))

        q = (lo + hi) / 2.0
        best = score(q)
        for _ in range(3):
            improved = False
            for i in range(self.n_joints):
                for f in grid:
                    trial = q.copy()
                    trial[i] = lo[i] + f * span[i]
                    s = score(trial)
                    if s > best + 1e-9 * abs(best):
                        q, best, improved = trial, s, True
            if not improved:
                break
        return q

    @property
    def default_extent(self) -> float:
        """Canvas side (m) when the config gives none: the pen's reach (2.0 m for the default arm)."""
        return self.reach

    @property
    def default_joint_speed(self) -> float:
        """Joint speed (rad/s) for a command of 1 when the config gives none: the one that moves this
        pen as fast, relative to its reach, as 1.2 rad/s moves the default arm's, that is 1.2 x (reach /
        default reach) x (|Jp| default / |Jp|) at the start postures, Jp the Jacobian on the canvas."""
        ref_norm, ref_reach = _reference()
        norm = self._jacobian_norm(self.initial_posture)
        if norm <= 0.0:
            return DEFAULT_JOINT_SPEED
        return DEFAULT_JOINT_SPEED * (self.reach / ref_reach) * (ref_norm / norm)

    @functools.cached_property
    def inertia_bound(self) -> np.ndarray:
        """Per joint, the most inertia (kg m^2) its motor can ever have to turn, shape (n_joints,): every body
        beyond the joint counted as if its mass sat as far from the joint as the chain between them reaches
        (the sum of the joint offsets and the centre of mass's), plus its largest principal moment.  The
        simulation brakes each joint before its limits at its motor force over this bound
        (:class:`fep_bullet.sim.Simulation`)."""
        model = self.model
        out = np.zeros(self.n_joints)
        for i, ji in enumerate(self._joint_ids):
            for k in range(1, model.njoints):
                path = list(model.supports[k])
                if ji not in path:
                    continue
                body = model.inertias[k]
                r = float(np.linalg.norm(body.lever)) + sum(
                    float(np.linalg.norm(model.jointPlacements[m].translation)) for m in path[path.index(ji) + 1:])
                out[i] += body.mass * r * r + float(np.linalg.eigvalsh(body.inertia).max())
        return out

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
        return self._pen_positions_unchecked(self._check_q(q, 1)[None])[0]

    def pen_positions(self, qs: np.ndarray) -> np.ndarray:
        """Pen positions (m), shape (T, 3), for a joint trajectory ``qs`` of shape (T, n_joints)."""
        return self._pen_positions_unchecked(self._check_q(qs, 2))

    def _pen_positions_unchecked(self, qs: np.ndarray) -> np.ndarray:
        pin, model, data, fid = self._pin, self.model, self.data, self._frame_id
        fk, upd, full, direct = pin.forwardKinematics, pin.updateFramePlacement, self._full, self._direct
        pts: list[np.ndarray] = []
        append = pts.append
        for q in qs:
            fk(model, data, q if direct else full(q))
            append(upd(model, data, fid).translation)  # a new array per call, not a view
        return np.array(pts) if pts else np.empty((0, 3))

    def _fk_chain(self):
        """The pen's chain read from Pinocchio's model, for :meth:`pen_positions_batch`: per joint from the
        root, its column in ``q`` (-1 for a joint held at neutral, whose motion is the identity), placement
        rotations (L, 3, 3) and translations (L, 3) and unit axes (L, 3), and the pen frame's translation
        in its joint (3,); None when one of our joints' motion is not a known revolute one."""
        model, axes = self.model, {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
        frame = model.frames[self._frame_id]
        column = {jid: i for i, jid in enumerate(self._joint_ids)}
        cols, rot, trans, axis_rows = [], [], [], []
        for jid in list(model.supports[frame.parentJoint])[1:]:  # the universe (0) first, then root to pen
            axis = np.zeros(3)
            if jid in column:
                name = model.joints[jid].shortname()
                if name in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"):
                    axis = np.array(model.joints[jid].extract().axis, dtype=float)
                elif name[:-1] in ("JointModelR", "JointModelRUB"):
                    axis = np.array(axes.get(name[-1], (0.0, 0.0, 0.0)))
                if not abs(float(np.linalg.norm(axis)) - 1.0) < 1e-12:
                    return None
            cols.append(column.get(jid, -1))
            place = model.jointPlacements[jid]
            rot.append(place.rotation.copy())
            trans.append(place.translation.copy())
            axis_rows.append(axis)
        f64 = lambda a, *shape: np.ascontiguousarray(a, dtype=np.float64).reshape(*shape)  # noqa: E731
        return (np.array(cols, dtype=np.int64), f64(rot, -1, 3, 3), f64(trans, -1, 3), f64(axis_rows, -1, 3),
                f64(frame.placement.translation.copy(), 3))

    def pen_positions_batch(self, qs: np.ndarray) -> np.ndarray:
        """Pen positions (m), shape (T, 3), for joint angles ``qs`` (T, n_joints): Pinocchio's joint
        placements and axes composed over all T configurations in one compiled loop
        (``fep_bullet/_fk_kernel.py``), or Pinocchio per configuration without numba or for a joint
        motion the loop does not know.  Equal to :meth:`pen_positions` to 1e-12 m, on the default arm
        bit for bit (``tests/test_fk_batch.py``), so recorded results do not depend on which ran."""
        return self._rollout_pen_positions(self._check_q(qs, 2))

    def _rollout_pen_positions(self, qs: np.ndarray) -> np.ndarray:
        """:meth:`pen_positions_batch` without the check of ``qs``, for the rollouts
        (:meth:`fep_bullet.env.DrawingEnv.run`)."""
        kernel = _fk_kernel()
        if self._chain_fk is None or kernel is None:
            return self._pen_positions_unchecked(qs)
        out = np.empty((qs.shape[0], 3))
        kernel(np.ascontiguousarray(qs, dtype=np.float64), *self._chain_fk, out)
        return out

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """The torque (N m) each joint needs to hold the arm still at ``q`` against 9.81 m/s^2 along -z, shape
        (n_joints,): what a gravity-compensating controller adds (the simulation compensates it exactly)."""
        q = self._check_q(q, 1)
        return self._pin.computeGeneralizedGravity(self.model, self.data, self._full(q).copy())[self._idx_v].copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian of the pen's linear velocity in world axes (m/rad), shape (3, n_joints)."""
        q = self._check_q(q, 1)
        pin = self._pin
        J = pin.computeFrameJacobian(self.model, self.data, self._full(q), self._frame_id,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J.reshape(6, -1)[:3, self._idx_v]  # (a one-column Jacobian comes back 1-D)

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
        if self.held_joints:
            lines.append("held fixed on the chain: " + ", ".join(
                f"{n} (its limits leave no motion: at {self.held_angles[n]:.4g} rad)" if n in self.held_angles
                else f"{n} (not revolute: at zero)" for n in self.held_joints))
        lines.append(f"reach: {self.reach:.4g} m; defaults: canvas extent {self.default_extent:.4g} m, "
                     f"joint speed {self.default_joint_speed:.4g} rad/s for a command of 1")
        return "\n".join(lines)
