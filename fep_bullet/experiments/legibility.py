"""``fep-bullet legibility``: which chaining settings draw letters a person can read (docs/results-legibility.md).

Every variant of :data:`VARIANTS` chains all 20 letters with each given repertoire; the judge
(:mod:`fep_bullet.judge`, which never sees the planner's model) reads every drawing.  The unit is the
repertoire, its score the number of letters legible.  :func:`decide` applies the rule written before the
deciding runs: an alternative replaces the candidate only if it makes more letters legible in total and the
95% t-interval of the paired per-repertoire difference lies above 0 (and, if it takes more time, gains at
least one letter per repertoire).  ``OUT/legibility.json`` holds every drawing (its ink pixels) and verdict.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..letters import LETTERS, load
from ..errors import ConfigError
from ..world import chain_canvas, letter_size
from .chain import build_classifier, run_chain, verdict
from .common import at_least, chain_env, load_repertoire, out_folder, repertoire_config
from .drawing import none_classifier
from .path_chain import PathSettings, trace_letter
from .sweep import parallel_map
from .threads import available_cores, one_blas_thread

#: The candidate default and, lever by lever, its alternatives: changes of PathSettings, a letter size
#: (as a fraction of the default's), or the class model.
VARIANTS: dict[str, dict[str, Any]] = {
    "candidate": {},
    "greedy (width 1)": {"path": {"width": 1}},
    "width 8": {"path": {"width": 8}},
    "whole primitives": {"path": {"whole_primitives": True}},
    "1 template": {"path": {"exemplars": 1}},
    "5 templates": {"path": {"exemplars": 5}},
    "sigma 0.7 px": {"path": {"sigma_px": 0.7}},
    "sigma 1.5 px": {"path": {"sigma_px": 1.5}},
    "letters 0.5 m": {"letter_size": 0.5 / 0.7},
    "letters 0.9 m": {"letter_size": 0.9 / 0.7},
    "at most 5 actions": {"path": {"max_steps": 5}},
    "at most 60 actions": {"path": {"max_steps": 60}},
    "class model (--classes none)": {"model": "classes"},
}

#: The lever each alternative belongs to.
LEVERS: dict[str, str] = {
    "greedy (width 1)": "lookahead", "width 8": "lookahead", "whole primitives": "timing",
    "1 template": "templates", "5 templates": "templates", "sigma 0.7 px": "tolerance",
    "sigma 1.5 px": "tolerance", "letters 0.5 m": "letter size", "letters 0.9 m": "letter size",
    "at most 5 actions": "chain length", "at most 60 actions": "chain length",
    "class model (--classes none)": "model",
}


def _chain_letters(task: dict[str, Any]) -> dict[str, Any]:
    """Worker: one variant on one repertoire, all its letters; each drawing's verdict, ink and time."""
    variant = VARIANTS[task["variant"]]
    rep = load_repertoire(task["repertoire"])
    cfg = repertoire_config(rep)
    canvas = chain_canvas(cfg)
    size = letter_size(canvas) * variant.get("letter_size", 1.0)
    data = load(task["data"])
    out = {}
    with chain_env(cfg, canvas) as env, one_blas_thread():
        A = rep.commands(cfg.search.steps)
        if variant.get("model") == "classes":
            clf = none_classifier(cfg, data, task["letters"], 5, canvas, size)
        settings = dataclasses.replace(PathSettings(), **variant.get("path", {}))
        for letter in task["letters"]:
            t0 = time.perf_counter()
            if variant.get("model") == "classes":
                result, _ = run_chain(rep, letter, clf, env, 5)
                image, record = result.images[-1], {"steps": 5}
            else:
                trace = trace_letter(env, A, data, letter, size, settings)
                image = env.canvas.image.reshape(-1).copy()
                record = {"steps": int(len(trace.result.ks)), "written": trace.written}
            out[letter] = {**record, **verdict(image, letter), "seconds": time.perf_counter() - t0,
                           "ink": np.flatnonzero(image > 0.5).tolist()}
    return {"variant": task["variant"], "repertoire": task["repertoire"], "letters": out}


def t_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """The mean of ``values`` (n >= 2) plus and minus ``t(1 - (1 - level) / 2, n - 1)`` standard errors."""
    from scipy.stats import t

    v = np.asarray(values, dtype=float)
    half = float(t.ppf(0.5 + level / 2, v.size - 1)) * float(v.std(ddof=1)) / math.sqrt(v.size)
    return float(v.mean() - half), float(v.mean() + half)


def decide(candidate: np.ndarray, alternative: np.ndarray, costlier: bool) -> dict[str, Any]:
    """The rule of docs/results-legibility.md for per-repertoire legible counts (R,) of the candidate and an
    alternative on the same repertoires: whether the alternative replaces the candidate, with the figures."""
    diff = np.asarray(alternative, dtype=float) - np.asarray(candidate, dtype=float)
    low, high = t_interval(diff) if diff.size > 1 else (math.nan, math.nan)
    replaces = bool(alternative.sum() > candidate.sum() and low > 0 and (not costlier or diff.mean() >= 1.0))
    return {"total": int(alternative.sum()), "candidate_total": int(candidate.sum()),
            "mean_difference": float(diff.mean()), "t95_low": low, "t95_high": high, "costlier": costlier,
            "replaces": replaces}


def legibility_study(repertoires: list[str], out: Path, variants: list[str], letters: list[str], workers: int,
                     data: str | None = None) -> dict[str, Any]:
    """Run every variant on every repertoire and decide each lever; writes and returns ``legibility.json``."""
    tasks = [{"variant": v, "repertoire": str(Path(r).resolve()), "letters": letters, "data": data}
             for v in variants for r in repertoires]
    results = parallel_map(_chain_letters, tasks, workers, progress="variants x repertoires")
    table: dict[str, Any] = {}
    for v in variants:
        rows = [res for res in results if res["variant"] == v]
        counts = np.array([sum(c["legible"] for c in res["letters"].values()) for res in rows])
        seconds = float(np.mean([c["seconds"] for res in rows for c in res["letters"].values()]))
        table[v] = {"legible_per_repertoire": counts.tolist(), "legible": int(counts.sum()),
                    "seconds_per_letter": seconds,
                    "per_letter": {L: int(sum(res["letters"][L]["legible"] for res in rows)) for L in letters}}
    if "candidate" in table:
        cand = np.array(table["candidate"]["legible_per_repertoire"])
        for v in variants:
            if v != "candidate":
                alt = np.array(table[v]["legible_per_repertoire"])
                table[v]["decision"] = decide(cand, alt, table[v]["seconds_per_letter"] >
                                              table["candidate"]["seconds_per_letter"]) | {"lever": LEVERS[v]}
    report = {"repertoires": [str(Path(r).resolve()) for r in repertoires], "letters": letters,
              "variants": table, "chains": results}
    fio.write_json(out / "legibility.json", report)
    return report


def _cmd_legibility(args: argparse.Namespace) -> int:
    at_least(workers=(args.workers, 1))
    bad = [v for v in args.variants or () if v not in VARIANTS]
    if bad:
        raise ConfigError(f"unknown variant {bad[0]!r}; choose among: {'; '.join(VARIANTS)}.")
    out = out_folder(args.out)
    for r in args.repertoires:
        load_repertoire(r)  # a damaged one is refused before the work
    out.mkdir(parents=True, exist_ok=True)
    rep = legibility_study(args.repertoires, out, args.variants or list(VARIANTS), list(args.letters),
                           args.workers, args.data)
    print(f"{'variant':<30}{'legible per repertoire':<26}{'total':>6}{'s/letter':>9}  decision (alternative - "
          f"candidate, 95% t-interval)")
    for v, row in rep["variants"].items():
        d = row.get("decision")
        text = "" if d is None else (f"{d['mean_difference']:+.1f} [{d['t95_low']:+.1f}, {d['t95_high']:+.1f}] "
                                     f"{'REPLACES the candidate' if d['replaces'] else 'keeps the candidate'}")
        print(f"{v:<30}{str(row['legible_per_repertoire']):<26}{row['legible']:>6}{row['seconds_per_letter']:>9.1f}"
              f"  {text}")
    print(f"wrote {out}/legibility.json")
    return 0


def register(sub) -> None:
    p = sub.add_parser("legibility", help="chain all 20 letters with each variant of the path model and judge "
                                          "them: the levers of docs/results-legibility.md")
    p.add_argument("repertoires", nargs="+", help="repertoire.npz files or run folders (the units)")
    p.add_argument("--variants", nargs="+", default=None, metavar="NAME",
                   help=f"variants to run (default all: {'; '.join(VARIANTS)})")
    p.add_argument("--letters", nargs="+", default=list(LETTERS))
    p.add_argument("--data", default=None)
    p.add_argument("--out", required=True)
    p.add_argument("--workers", type=int, default=available_cores(), help="parallel tasks (default: the cores)")
    p.set_defaults(func=_cmd_legibility)
