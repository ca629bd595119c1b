"""Chain the primitives of a learned repertoire to draw letters, through the Python API.

Runs headless (pybullet DIRECT mode).  First learn a repertoire, as the README's Quick start does:

    fep-bullet learn --preset quick --out runs/quick

then

    python examples/chain_letters.py --repertoire runs/quick --letters c h l s r

prints, for each target letter, the chosen primitives, the target's final posterior, whether its argmax
hits the target, and the final complexity KL(q || p); ``--random-seed`` adds the same chains with a random
repertoire (same reservoir, x_k ~ N(0, 1)) for comparison (paper section III, R4).
"""

from __future__ import annotations

import argparse

import numpy as np

from fep_bullet.classifier import DEFAULT_LETTERS
from fep_bullet.experiments.chain import build_classifier, chain_letter
from fep_bullet.experiments.common import chain_env, load_repertoire, random_twin, repertoire_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repertoire", required=True,
                        help="a run folder of `fep-bullet learn`, or the repertoire.npz in it")
    parser.add_argument("--letters", nargs="+", default=list(DEFAULT_LETTERS), help="targets (and letter set)")
    parser.add_argument("--data", default=None,
                        help="Character Trajectories folder or file (default: $FEP_BULLET_DATA or the cache)")
    parser.add_argument("--steps", type=int, default=5, help="primitives per chain (default 5)")
    parser.add_argument("--random-seed", type=int, default=None,
                        help="also chain with a random repertoire drawn with this seed")
    args = parser.parse_args()

    learned = load_repertoire(args.repertoire)
    classifier = build_classifier(tuple(args.letters), args.data)
    print(f"classifier: letters {' '.join(classifier.letters)}, temperature {classifier.temperature:.3f}, "
          f"test accuracy {classifier.info['test_accuracy']:.3f}")
    repertoires = {"learned": learned}
    if args.random_seed is not None:
        repertoires["random"] = random_twin(learned, args.random_seed)
    with chain_env(repertoire_config(learned), classifier.canvas) as env:
        for name, rep in repertoires.items():
            complexities = []
            for letter in args.letters:
                s = chain_letter(rep, letter, classifier, env, steps=args.steps)
                complexities.append(s["complexity"])
                print(f"{name:8s} '{letter}': k = {s['ks']}, q = {s['q'][letter]:.3f}, "
                      f"{'hit ' if s['hit'] else 'miss'} (argmax '{s['argmax']}'), "
                      f"complexity {s['complexity']:.3f} nats")
            print(f"{name:8s} mean complexity {np.mean(complexities):.3f} nats")


if __name__ == "__main__":
    main()
