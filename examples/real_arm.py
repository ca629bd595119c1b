"""A published 6-DoF industrial arm learns 10 primitives and chains them into a letter, with a GIF.

    FEP_BULLET_DATA=path/to/character_trajectories python examples/real_arm.py [--urdf FILE] [--out runs/real_arm]

The default arm is Universal Robots' UR5 from the example-robot-data package (pip install
example-robot-data).  Every drawing setting comes from the arm (start posture, canvas side, joint speed),
and chaining draws on the run's own canvas with letters 0.35 of its side, as `fep-bullet chain` does.
The GIF shows the arm as pybullet renders the URDF generated from the user's file (sticks where the file had
meshes), seen down the canvas normal.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import sys
from pathlib import Path

from fep_bullet.config import RunConfig
from fep_bullet.errors import USER_ERRORS
from fep_bullet.experiments.chain import build_classifier, render_gif, run_chain, summarise
from fep_bullet.experiments.learn import run_learning
from fep_bullet.world import chain_canvas, chain_env, letter_size, load_repertoire, resolve


def ur5() -> Path:
    """UR5's URDF, where pip installed example-robot-data."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/"
                                     "ur5_robot.urdf")))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--urdf", default=None, help="arm URDF (default: example-robot-data's UR5)")
    parser.add_argument("--out", default="runs/real_arm")
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--letter", default="c")
    parser.add_argument("--data", default=None, help="Character Trajectories folder (default $FEP_BULLET_DATA)")
    args = parser.parse_args()
    out = Path(args.out)
    try:
        urdf = Path(args.urdf) if args.urdf else ur5()
        cfg = resolve(RunConfig().replace(arm={"urdf": str(urdf.resolve())},
                                          search={"primitives": 10, "iterations": args.iterations}))
        (out / "learned").mkdir(parents=True, exist_ok=True)
        m = run_learning(cfg, out / "learned", quiet=False)
        print(f"learned 10 primitives with {urdf.name}: mean index error {m['initial']['mean_index_error']:.2f} -> "
              f"{m['final']['mean_index_error']:.2f}, mean stroke {m['final']['mean_stroke_length']:.1f} px on a "
              f"{cfg.canvas.extent:.3f} m canvas, {m['rollouts_per_second']:.0f} rollouts/s")
        canvas = chain_canvas(cfg)  # the run's canvas; no size to choose by hand
        classifier = build_classifier(data=args.data, canvas_config=canvas, letter_size=letter_size(canvas))
        repertoire = load_repertoire(out / "learned" / "repertoire.npz")
        with chain_env(cfg, classifier.canvas) as env:
            result, A = run_chain(repertoire, args.letter, classifier, env, steps=5)
            summary = summarise(result, args.letter, classifier, "tempered", A.shape[1])
            filt = classifier.means[classifier.index(args.letter)]
            frames = render_gif(env, A, result.ks, filt, out / f"chain_{args.letter}.gif")
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"chained k = {summary['ks']} towards '{args.letter}': q = {summary['q'][args.letter]:.3f}, argmax "
          f"'{summary['argmax']}' ({'hit' if summary['hit'] else 'miss'}); wrote {out}/chain_{args.letter}.gif "
          f"({frames} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
