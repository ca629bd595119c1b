"""``fep-bullet verify URDF``: the kinematics checks of :mod:`fep_bullet.testing` on a user's arm, as a table.

Exit code 0 when every check passes, 1 when one fails (named with its worst configuration), 2 for bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator

from .. import testing
from ..arm import Arm
from ..errors import ConfigError
from ..sim import SimConfig
from .common import at_least, numbers


def run_checks(arm: Arm, samples: int = 50, seed: int = 0, bullet_urdf=None, speed: float | None = None,
               sim: SimConfig | None = None) -> list[testing.Check]:
    """Every check of :mod:`fep_bullet.testing` with its default tolerance, in the table's order; the velocity
    checks at ``speed`` (default: the arm's derived joint speed) in the world of ``sim`` (default: gravity
    compensated)."""
    control = {"bullet_urdf": bullet_urdf, "speed": speed, "sim": sim}
    return [testing.check_fk_matches_pybullet(arm, samples=samples, seed=seed, bullet_urdf=bullet_urdf),
            testing.check_fk_matches_yourdfpy(arm, samples=samples, seed=seed),
            testing.check_jacobian_matches_finite_differences(arm, samples=samples, seed=seed),
            testing.check_velocity_control_tracks(arm, samples=samples, seed=seed, **control),
            testing.check_velocity_control_stops_at_limits(arm, **control),
            testing.check_pen_moves_in_canvas_plane(arm)]


def format_table(checks: list[testing.Check]) -> str:
    """One row per check: what, worst value, tolerance, verdict."""
    rows = [("check", "measured", "tolerance", "result")]
    rows += [(c.name, f"{c.value:.3g} {c.unit}", c.bound, "pass" if c.passed else "FAIL") for c in checks]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in rows)


@contextlib.contextmanager
def _native_output_to_stderr() -> Iterator[None]:
    """Send what pybullet's C++ prints (warnings about the file) to stderr, keeping stdout for the table."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _cmd_verify(args: argparse.Namespace) -> int:
    if args.samples < 1:
        raise ConfigError(f"--samples must be at least 1, got {args.samples}.")
    at_least(seed=(args.seed, 0))
    if args.max_joint_speed is not None and not args.max_joint_speed > 0:
        raise ConfigError(f"--max-joint-speed must be a positive speed in rad/s, got {args.max_joint_speed}.")
    posture = None if args.posture is None else numbers(args.posture, "posture")
    arm = Arm.from_urdf(args.urdf, pen_frame=args.pen_frame, initial_posture=posture)
    sim = SimConfig(gravity_compensation=not args.no_gravity_compensation)
    speed = arm.default_joint_speed if args.max_joint_speed is None else args.max_joint_speed
    with _native_output_to_stderr():
        checks = run_checks(arm, args.samples, args.seed, args.bullet_urdf, speed, sim)
    print(f"arm: {arm.urdf_path}" + (f" (in pybullet: {args.bullet_urdf})" if args.bullet_urdf else ""))
    print(f"pen frame {arm.pen_frame!r}, {arm.n_joints} joints ({', '.join(arm.joint_names)}); "
          f"{args.samples} random configurations within the limits, seed {args.seed}")
    print(f"velocity control at {speed:.4g} rad/s (capped by each joint's URDF limit), gravity "
          + ("compensated" if sim.gravity_compensation else "not compensated (9.81 m/s^2 on the motors)"))
    print(format_table(checks))
    share, where = testing.gravity_load(arm, samples=args.samples, seed=args.seed)
    print(f"gravity takes at most {share:.2f} of a motor's URDF effort ({where})"
          + ("; that motor could not hold the arm up uncompensated" if share > 1 else ""))
    failed = [c for c in checks if not c.passed]
    for c in failed:
        print(c.message)
    print(f"{len(checks) - len(failed)} of {len(checks)} checks passed.")
    return 1 if failed else 0


def register(sub) -> None:
    p = sub.add_parser("verify", help="check an arm's kinematics: Pinocchio vs pybullet and yourdfpy, "
                                      "Jacobian, velocity control, canvas plane")
    p.add_argument("urdf", help="URDF file of the arm")
    p.add_argument("--pen-frame", default=None, help="link carrying the pen (default: 'pen' or the chain's tip)")
    p.add_argument("--samples", type=int, default=50, help="random configurations per check (default 50)")
    p.add_argument("--seed", type=int, default=0, help="seed of the configurations (default 0)")
    p.add_argument("--posture", default=None, metavar="Q1,Q2,...",
                   help="start posture, rad (default: the arm's, away from singularities)")
    p.add_argument("--bullet-urdf", default=None, metavar="FILE",
                   help="load FILE into pybullet instead, to check that it moves like URDF")
    p.add_argument("--max-joint-speed", type=float, default=None, metavar="RAD_S",
                   help="speed of the velocity checks (default: the arm's derived joint speed, as learn uses)")
    p.add_argument("--no-gravity-compensation", action="store_true",
                   help="check the world with gravity acting on the motors ([sim] gravity_compensation = false)")
    p.set_defaults(func=_cmd_verify)
