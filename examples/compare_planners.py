"""Greedy against beam-search chaining on the same repertoires (docs/results-planning.md, "One measurement").

Each repertoire folder is a `fep-bullet learn` run; a third repertoire is the random twin of the last one
(same reservoir, x_k ~ N(0, 1) from default_rng(0)).  The letter model is the chain command's default
('none' classes on the paper's letters), built on the last repertoire's arm.  One JSON line per chain:

    python examples/compare_planners.py runs/quick10 runs/learn50 --letters c h l s r
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from controllers.planning import beam_rollouts, planner
from fep_bullet.classifier import CHAIN_CANVAS, DEFAULT_LETTERS
from fep_bullet.experiments.chain import EnvWorld
from fep_bullet.experiments.common import chain_env, load_repertoire, random_twin, repertoire_config
from fep_bullet.experiments.drawing import none_classifier
from fep_bullet.letters import load


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders of `fep-bullet learn`")
    ap.add_argument("--letters", nargs="+", default=["c"])
    ap.add_argument("--widths", nargs="+", type=int, default=[3, 10], help="beam widths besides greedy")
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    reps = {run.name: load_repertoire(run) for run in args.runs}
    last = reps[args.runs[-1].name]
    reps[f"random{last.n}"] = random_twin(last, 0)
    clf = none_classifier(repertoire_config(last), load(None), DEFAULT_LETTERS, args.steps, CHAIN_CANVAS)
    for name, rep in reps.items():
        cfg = repertoire_config(rep)
        commands = rep.commands(cfg.search.steps)
        with chain_env(cfg, clf.canvas) as env:
            for letter in args.letters:
                score = clf.scorer(letter)
                for kind, width in [("greedy", 1)] + [("beam", w) for w in args.widths]:
                    env.reset()
                    t0 = time.perf_counter()
                    res = planner(kind, None if kind == "greedy" else width)(EnvWorld(env), commands, score, args.steps,
                                                                             log_pref=score.log_pref)
                    print(json.dumps({"repertoire": name, "n": rep.n, "letter": letter, "planner": kind, "B": width,
                                      "seconds": round(time.perf_counter() - t0, 3),
                                      "runs": beam_rollouts(rep.n, args.steps, width),
                                      "G": round(float(score(res.images[-1])[0]), 4), "complexity": round(res.risk, 4),
                                      "hit": int(np.argmax(res.q)) == clf.index(letter), "ks": res.ks.tolist()}),
                          flush=True)


if __name__ == "__main__":
    main()
