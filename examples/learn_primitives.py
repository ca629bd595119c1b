"""Learn a small repertoire of motor primitives with the Python API (no CLI).

    python examples/learn_primitives.py --out runs/quick --primitives 10 --iterations 2000

Writes the same run folder as `fep-bullet learn` (config.toml, repertoire.npz,
history.csv, metrics.json, training_curves.png, primitives.png).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fep_bullet.config import RunConfig
from fep_bullet.experiments.common import prepare_out
from fep_bullet.experiments.learn import run_learning


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/quick")
    parser.add_argument("--primitives", type=int, default=10)
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--beta", type=float, default=8.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    # One frozen dataclass per component; replace() changes a few fields.
    cfg = RunConfig().replace(seed=args.seed,
                              search={"primitives": args.primitives, "iterations": args.iterations},
                              free_energy={"beta": args.beta},
                              reservoir={"seed": args.seed})
    out = prepare_out(Path(args.out), overwrite=True)
    metrics = run_learning(cfg, out, quiet=False)
    first, last = metrics["initial"], metrics["final"]
    print(f"mean index error {first['mean_index_error']:.2f} -> {last['mean_index_error']:.2f}; "
          f"complexity {first['complexity']:.1f} -> {last['complexity']:.1f} nats; "
          f"{last['distinct_winners']}/{args.primitives} filters win; wrote {out}/")


if __name__ == "__main__":
    main()
