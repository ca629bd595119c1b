"""Drive the default arm with smooth random joint velocities and save the drawing.

Runs headless (pybullet DIRECT mode): no display needed.

    python examples/draw_random.py --out drawing.png --seed 0
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.signal import lfilter

from fep_bullet import DrawingEnv
from fep_bullet.plots import save_image


def smooth_random_commands(rng: np.random.Generator, steps: int, n_joints: int,
                           smoothness: float = 0.95) -> np.ndarray:
    """Low-pass filtered Gaussian noise, ``s_t = smoothness s_(t-1) + 4 (1 - smoothness) noise_t`` from
    ``s_(-1) = 0``, squashed by tanh into (-1, 1): shape (steps, n_joints)."""
    noise = rng.normal(size=(steps, n_joints))
    return np.tanh(lfilter([(1 - smoothness) * 4.0], [1.0, -smoothness], noise, axis=0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="drawing.png")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=300, help="control periods of 0.01 s")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    with DrawingEnv.from_urdf() as env:
        rollout = env.run(smooth_random_commands(rng, args.steps, env.n_joints))
    save_image(args.out, rollout.image)
    print(f"wrote {args.out}: {int(rollout.image.sum())} inked pixels, pen ended at "
          f"{rollout.pen_path[-1].round(3).tolist()} m on the canvas")


if __name__ == "__main__":
    main()
