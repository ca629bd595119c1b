"""``fep-bullet evaluate-chaining``: learned against random repertoires (the paper's fig. 10).

For each size n and each of R repertoires it learns one (seed drawn from the
evaluation's seed and n, :func:`size_seeds`) and makes a random one on the
same reservoir (x_k ~ N(0, 1)); every letter is chained with both.  The
classifier (``OUT/classifier.npz``) and the drawing quality
(``OUT/quality.npz``) are built once, before any chaining, so no setting is
ever chosen from chaining results.  Learning and chaining go to a process
pool, one pybullet client per worker; finished runs of the same config are
kept, so an interrupted evaluation resumes.  ``OUT/chaining.json`` holds
every chain and, for each measure of :data:`CHAIN_METRICS`, the paired
statistics of :func:`paired_statistics`; ``OUT/drawings.png`` shows the
drawings.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..classifier import AMBIGUITIES, DEFAULT_LETTER_SIZE, NONE_STATE, LetterClassifier, _check_letter_size
from ..config import RunConfig
from ..errors import ConfigError
from ..letters import LETTERS, load
from ..quality import DrawingQuality
from .chain import CLASS_SETS, DEFAULT_CLASSES, build_classifier, drawing_quality, run_chain, summarise
from .common import (add_pool_options, add_run_options, chain_env, config_from_args, load_repertoire, prepare_out,
                     random_repertoire, repertoire_config)
from .drawing import build_quality, none_classifier
from .stats import EXACT_UNITS, bootstrap_interval, paired_summary
from .sweep import map_runs, parallel_map, prepare_run
from .threads import one_blas_thread
from .figures import plot_chaining, plot_drawings

DEFAULT_SIZES = (10, 20, 30, 40, 50)


def _chain_task(task: dict[str, Any]) -> dict[str, Any]:
    """Worker: chain every letter with one repertoire (learned or random)."""
    rep = load_repertoire(task["repertoire"])
    if task["kind"] == "random":
        rep = random_repertoire(rep, task["random_seed"])
    clf = LetterClassifier.load(task["classifier"])
    quality = DrawingQuality.load(task["quality"])
    env = chain_env(repertoire_config(rep), clf.canvas)
    try:
        out = {}
        with one_blas_thread():
            for letter in task["letters"]:
                result, A = run_chain(rep, letter, clf, env, task["steps"], task["ambiguity"])
                s = summarise(result, letter, clf, task["ambiguity"], A.shape[1])
                image = result.images[-1]
                out[letter] = {"complexity": s["complexity"], "hit": s["hit"], "ks": s["ks"],
                               **drawing_quality(quality, image, letter),
                               "ink": np.flatnonzero(image > 0.5).tolist()}
    finally:
        env.close()
    return {"size": task["size"], "index": task["index"], "kind": task["kind"], "letters": out}


#: Per-chain measures the statistics are computed for, and whether lower (-1) or higher (+1) is better.
#: A worker's per-letter record may carry more fields; any listed here flows into ``statistics``.
CHAIN_METRICS: dict[str, int] = {"complexity": -1, "hit": +1, "quality": +1}


def size_seeds(seed: int, n: int, count: int) -> list[int]:
    """The run (and reservoir) seeds of the ``count`` repertoires of size ``n``: a stream per size, so
    the repertoires of different sizes are independent units.
    """
    return [int(s) for s in np.random.SeedSequence([seed, n]).generate_state(count, dtype=np.uint32)]


def chain_records(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One flat record per chain: size, repertoire index, kind, letter and every per-chain field."""
    return [{"size": res["size"], "repertoire": res["index"], "kind": res["kind"], "letter": L, **fields}
            for res in results for L, fields in res["letters"].items()]


def repertoire_means(records: list[dict[str, Any]], metric: str, size: int, kind: str,
                     repertoires: int) -> np.ndarray:
    """The mean of ``metric`` over letters for each repertoire of one size and kind, shape (repertoires,)."""
    out = np.zeros(repertoires)
    counts = np.zeros(repertoires)
    for rec in records:
        if rec["size"] == size and rec["kind"] == kind:
            out[rec["repertoire"]] += float(rec[metric])
            counts[rec["repertoire"]] += 1
    if np.any(counts == 0):
        raise ValueError(f"no chains of kind {kind!r} for some repertoire of size {size}.")
    return out / counts


def paired_statistics(records: list[dict[str, Any]], metric: str, sizes: list[int], repertoires: int,
                      rng: np.random.Generator) -> dict[str, Any]:
    """Learned minus random for ``metric``, the repertoire (its letters' mean) being the unit.

    Per size and pooled over every (size, repertoire) unit:
    :func:`stats.paired_summary` of the differences between each learned
    repertoire and the random one on its reservoir (mean, bootstrap interval
    over repertoires, exact sign-flip p, effect size, units for power 0.8).
    """
    per_size, pooled = {}, []
    for n in sizes:
        lm = repertoire_means(records, metric, n, "learned", repertoires)
        rm = repertoire_means(records, metric, n, "random", repertoires)
        entry = paired_summary(lm - rm, rng)
        for kind, v in (("learned", lm), ("random", rm)):
            lo, hi = bootstrap_interval(v, rng)
            entry[kind] = {"mean": float(v.mean()), "bootstrap95_low": lo, "bootstrap95_high": hi,
                           "per_repertoire": v.tolist()}
        per_size[str(n)] = entry
        pooled.extend(lm - rm)
    return {"metric": metric, "better": "lower" if CHAIN_METRICS.get(metric, -1) < 0 else "higher",
            "unit": "repertoire (mean over letters)", "per_size": per_size,
            "pooled": paired_summary(np.array(pooled), rng)}


def evaluate_chaining(base: RunConfig, sizes: list[int], repertoires: int, letters: list[str], out: Path,
                      workers: int, seed: int = 0, data: str | None = None, steps: int = 5,
                      backend: str = "process", address: str | None = None, ambiguity: str = "tempered",
                      letter_size: float | None = None, learned_dir: Path | None = None,
                      rerun: bool = False, progress: bool = False,
                      classes: str = DEFAULT_CLASSES) -> dict[str, Any]:
    """Learn the repertoires (or reuse finished ones of the same config), chain every letter, write the report.

    ``learned_dir`` (default ``out/learned``) holds the learning runs, so several
    evaluations can share them.  Finished runs of another config, and a saved
    classifier of other hidden states or letter size, are refused unless
    ``rerun``.
    """
    letter_size = DEFAULT_LETTER_SIZE if letter_size is None else float(letter_size)
    out.mkdir(parents=True, exist_ok=True)
    learned_dir = out / "learned" if learned_dir is None else Path(learned_dir)
    clf_path = out / "classifier.npz"
    states = list(LETTERS) if classes == "all" else list(letters) + ([NONE_STATE] if classes == "none" else [])
    clf = LetterClassifier.load(clf_path) if clf_path.is_file() else None
    if clf is not None and (list(clf.letters) != states or float(clf.letter_size) != letter_size):
        if not rerun:
            raise ConfigError(f"{clf_path} was built for states {' '.join(clf.letters)} at letter size "
                              f"{clf.letter_size:g} m, not {' '.join(states)} (--classes {classes}) at "
                              f"{letter_size:g} m; pass --rerun to rebuild it, or choose another --out.")
        clf = None
        (out / "quality.npz").unlink(missing_ok=True)
    if clf is None:
        if classes == "none":
            clf = none_classifier(base, load(data), letters, steps, letter_size=letter_size)
        else:
            clf = build_classifier(states, data, letter_size=letter_size)
        clf.save(clf_path)
    quality_path = _quality_file(out / "quality.npz", base, clf, letters, steps, data)
    learn_tasks, keys = [], []
    for n in sizes:
        for r, s in enumerate(size_seeds(seed, n, repertoires)):
            cfg = base.replace(seed=s, search={"primitives": n}, reservoir={"seed": s})
            learn_tasks.append(prepare_run(learned_dir / f"n{n}_r{r}", cfg, rerun))
            keys.append((n, r, s))
    learn_metrics = map_runs(learn_tasks, workers, backend, address, "learning runs" if progress else None)
    chain_tasks = []
    for (n, r, s), (toml_path, folder) in zip(keys, learn_tasks):
        for kind in ("learned", "random"):
            chain_tasks.append({"repertoire": str(Path(folder) / "repertoire.npz"), "kind": kind,
                                "random_seed": int(np.random.SeedSequence([seed, n, r, 1]).generate_state(1)[0]),
                                "classifier": str(clf_path), "quality": str(quality_path),
                                "letters": list(letters), "steps": steps, "ambiguity": ambiguity,
                                "size": n, "index": r})
    records = chain_records(parallel_map(_chain_task, chain_tasks, workers, backend, address,
                                         "repertoires chained" if progress else None))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    report: dict[str, Any] = {
        "sizes": sizes, "repertoires": repertoires, "letters": list(letters), "steps": steps,
        "ambiguity": ambiguity, "letter_size": letter_size, "classes": classes,
        "iterations": base.search.iterations, "seed": seed, "learned_dir": str(learned_dir),
        "run_seeds": {str(n): size_seeds(seed, n, repertoires) for n in sizes},
        "design": ("independent reservoir seeds for every size (a stream per size); each learned repertoire is "
                   "paired with a random one (x_k ~ N(0, 1)) on the same reservoir; the unit of every interval "
                   "and test is the repertoire, its letters' mean; bootstrap intervals resample repertoires; "
                   f"sign-flip tests are exact up to {EXACT_UNITS} units"),
        "temperature": float(clf.temperature),
        "statistics": {m: paired_statistics(records, m, sizes, repertoires, rng) for m in CHAIN_METRICS},
        "per_letter": {str(n): {L: {kind: [rec["complexity"] for rec in records if rec["size"] == n
                                           and rec["letter"] == L and rec["kind"] == kind]
                                    for kind in ("learned", "random")} for L in letters} for n in sizes},
        "diversity": {}, "drawing": drawing_summary(records, sizes, letters), "chains": records}
    for n in sizes:
        ms = [m["final"] for (nn, _, _), m in zip(keys, learn_metrics) if nn == n]
        report["diversity"][str(n)] = {k: float(np.mean([m[k] for m in ms])) for k in
                                       ("mean_index_error", "distinct_winners", "mean_pairwise_iou",
                                        "direction_spread")}
    fio.write_json(out / "chaining.json", report)
    plot_chaining(report, out / "chaining.png")
    plot_drawings(report, clf, out / "drawings.png")
    return report


def _quality_file(path: Path, base: RunConfig, clf, letters: list[str], steps: int, data: str | None) -> Path:
    """Calibrate the drawing quality of the letters once (``OUT/quality.npz``); it never sees a chain."""
    if path.is_file():
        return path
    env = chain_env(base, clf.canvas)
    try:
        build_quality(base, env, load(data), letters, steps, clf.canvas, clf.letter_size).save(path)
    finally:
        env.close()
    return path


def drawing_summary(records: list[dict[str, Any]], sizes: list[int], letters: list[str]) -> dict[str, Any]:
    """Per size and kind: mean drawing quality, and how many chains look like their letter, per letter."""
    out: dict[str, Any] = {}
    for n in sizes:
        out[str(n)] = {}
        for kind in ("learned", "random"):
            rec = {L: [c for c in records if c["size"] == n and c["kind"] == kind and c["letter"] == L]
                   for L in letters}
            every = [c for L in letters for c in rec[L]]
            out[str(n)][kind] = {
                "mean_quality": float(np.mean([c["quality"] for c in every])),
                "looks_like": int(sum(c["looks_like"] for c in every)), "chains": len(every),
                "per_letter": {L: {"quality": [c["quality"] for c in rec[L]],
                                   "looks_like": int(sum(c["looks_like"] for c in rec[L]))} for L in letters}}
    return out


def _cmd_evaluate(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    if any(n < 2 for n in args.sizes):
        raise ConfigError(f"--sizes must all be >= 2, got {args.sizes}.")
    if args.repertoires < 1 or args.workers < 1 or args.steps < 1:
        raise ConfigError("--repertoires, --workers and --steps must be >= 1.")
    bad = [L for L in args.letters if L not in LETTERS]
    if bad:
        raise ConfigError(f"unknown letter {bad[0]!r} in --letters; the data set has: {' '.join(LETTERS)}.")
    _check_letter_size(args.letter_size)
    out = Path(args.out)
    if not (out / "learned").is_dir():
        out = prepare_out(out, args.overwrite)
    rep = evaluate_chaining(cfg, list(args.sizes), args.repertoires, list(args.letters), out, args.workers,
                            args.eval_seed, args.data, args.steps, args.backend, args.address, args.ambiguity,
                            args.letter_size, rerun=args.rerun, classes=args.classes)
    print_chaining(rep)
    print(f"wrote {out}/chaining.json")
    return 0


def print_chaining(rep: dict[str, Any]) -> None:
    """The paired statistics of a chaining report: per size complexity, hits and drawing quality, then the
    pooled test."""
    st = rep["statistics"]["complexity"]
    hits = rep["statistics"]["hit"]["per_size"]
    quality = rep["statistics"]["quality"]["per_size"]
    for n in rep["sizes"]:
        e, q, dr = st["per_size"][str(n)], quality[str(n)], rep["drawing"][str(n)]
        print(f"n={n:>3}: learned {e['learned']['mean']:.3f}, random {e['random']['mean']:.3f} nats; learned - "
              f"random {e['mean_difference']:+.3f} [{e['bootstrap95_low']:+.3f}, {e['bootstrap95_high']:+.3f}], "
              f"sign-flip p = {e['sign_flip_p']:.3g}, d = {e['effect_size']:+.2f}, power 0.8 needs "
              f"{e['units_for_power_0.8']} repertoires; hits {hits[str(n)]['learned']['mean']:.2f} vs "
              f"{hits[str(n)]['random']['mean']:.2f}")
        print(f"       drawing quality: learned {dr['learned']['mean_quality']:.2f} "
              f"({dr['learned']['looks_like']}/{dr['learned']['chains']} look like their letter), random "
              f"{dr['random']['mean_quality']:.2f} ({dr['random']['looks_like']}/{dr['random']['chains']}); "
              f"learned - random {q['mean_difference']:+.3f} [{q['bootstrap95_low']:+.3f}, "
              f"{q['bootstrap95_high']:+.3f}], sign-flip p = {q['sign_flip_p']:.3g}")
    p = st["pooled"]
    print(f"pooled over {p['units']} repertoires: learned - random {p['mean_difference']:+.3f} "
          f"[{p['bootstrap95_low']:+.3f}, {p['bootstrap95_high']:+.3f}] nats, sign-flip p = {p['sign_flip_p']:.3g}, "
          f"power 0.8 needs {p['units_for_power_0.8']} repertoires")


def register(sub) -> None:
    p = sub.add_parser("evaluate-chaining", help="learned vs random repertoires for chaining (paper fig. 10)")
    add_run_options(p)
    p.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES))
    p.add_argument("--repertoires", type=int, default=5, help="repertoires per size (default 5, the paper's)")
    p.add_argument("--letters", nargs="+", default=["c", "h", "l", "s", "r"])
    p.add_argument("--classes", choices=CLASS_SETS, default=DEFAULT_CLASSES,
                   help="hidden states of the planner's model (as for `chain`): 'none' (default), 'paper', 'all'")
    p.add_argument("--steps", type=int, default=5, help="primitives per chain (M)")
    p.add_argument("--ambiguity", choices=AMBIGUITIES, default="tempered", help="ambiguity term of the EFE")
    p.add_argument("--letter-size", type=float, default=DEFAULT_LETTER_SIZE,
                   help="median letter extent on the canvas, m (default 0.7)")
    p.add_argument("--eval-seed", type=int, default=0)
    p.add_argument("--data", default=None, help="Character Trajectories location (else $FEP_BULLET_DATA or the cache)")
    p.add_argument("--out", required=True)
    add_pool_options(p)
    p.set_defaults(func=_cmd_evaluate)
