"""Load your own arm's URDF, print what `fep-bullet inspect` prints, and draw with it.

    python examples/custom_urdf.py path/to/arm.urdf [--pen-frame LINK] [--out custom.png]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from fep_bullet import DrawingEnv
from fep_bullet.errors import USER_ERRORS
from fep_bullet.plots import save_image


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("urdf")
    parser.add_argument("--pen-frame", default=None)
    parser.add_argument("--out", default="custom.png")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    try:
        env = DrawingEnv.from_urdf(args.urdf, pen_frame=args.pen_frame)
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with env:
        print(env.arm.describe())
        rng = np.random.default_rng(args.seed)
        commands = np.tanh(np.cumsum(rng.normal(0, 0.2, size=(200, env.n_joints)), axis=0))
        rollout = env.run(commands)
    save_image(args.out, rollout.image)
    print(f"wrote {args.out}: {int(rollout.image.sum())} inked pixels")
    return 0


if __name__ == "__main__":
    sys.exit(main())
