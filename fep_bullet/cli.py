"""Command-line interface: argument parsing only; the work is in ``fep_bullet.experiments``.

Exit codes: 0 success, 2 bad input or usage (one sentence, no traceback; settings too large for the memory
too), 130/143 interrupted by SIGINT/SIGTERM, 1 internal error (traceback only with ``--debug``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from .errors import USER_ERRORS
from .experiments.threads import one_blas_thread


def _cmd_inspect(args: argparse.Namespace) -> int:
    from .arm import Arm

    print(Arm.from_urdf(args.urdf, pen_frame=args.pen_frame).describe())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fep-bullet", description=(
        "Learn motor primitives by free-energy minimisation with a URDF arm in headless pybullet, "
        "and chain them to draw letters."))
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("inspect", help="print an arm's joints, limits, pen frame and canvas plane")
    p.add_argument("urdf", nargs="?", default=None, help="URDF file (default: the 2-DoF planar arm)")
    p.add_argument("--pen-frame", default=None, help="link carrying the pen (default: 'pen' or the chain's tip)")
    p.set_defaults(func=_cmd_inspect)

    # Each experiment module adds its own subcommand; imported here, so that `inspect` stays light.
    from .experiments import bench, chain, data, drawing, evaluate, judge, learn, legibility, reproduce, sweep, verify

    for module in (learn, sweep, chain, evaluate, legibility, bench, data, drawing, verify, reproduce, judge):
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        with one_blas_thread():
            return int(func(args) or 0)
    except USER_ERRORS as exc:
        print(f"fep-bullet: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # settings too large for this machine, such as --iterations 10**12
        print(f"fep-bullet: error: not enough memory for these settings ({exc}).", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fep-bullet: interrupted.", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: a bug to report
        if args.debug:
            raise
        print(f"fep-bullet: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the "
              f"traceback).", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
