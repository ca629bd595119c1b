"""``fep-bullet evaluate-chaining``: learned against random repertoires (the paper's fig. 10).

For each repertoire size n and each of R repertoires it learns a repertoire
(seed drawn from the evaluation's seed; its reservoir from the same seed) and
makes a random one on the same reservoir with x_k ~ N(0, 1).  Every letter is
then chained with both.  The classifier (filters from the train split,
temperature fixed on the test split) is built once, before any chaining, and
saved in ``OUT/classifier.npz``; no setting is ever chosen from chaining
results.

Every chain's record (``chains`` in ``OUT/chaining.json``) holds its drawing
(ink pixel indices) and its drawing quality (:mod:`fep_bullet.quality`,
calibrated once in ``OUT/quality.npz`` before any chaining);
``OUT/drawings.png`` shows the drawings.  ``--classes`` is that of
``fep-bullet chain``.

Learning runs and chaining runs go to a process pool (``--workers``); each
worker has its own pybullet client.  Finished learning runs are kept, so an
interrupted evaluation resumes.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..config import RunConfig, to_toml
from ..errors import ConfigError
from .chain import CLASS_SETS, DEFAULT_CLASSES

DEFAULT_SIZES = (10, 20, 30, 40, 50)


def random_repertoire(rep, seed: int):
    """The random twin of a repertoire: same reservoir, ``x_k ~ N(0, 1)`` from ``default_rng(seed)``."""
    from controllers.repertoire import Repertoire

    rng = np.random.default_rng(seed)
    return Repertoire(rng.normal(0.0, 1.0, size=rep.x.shape), rep.reservoir, rep.filters, rep.config_toml)


def _chain_task(task: dict[str, Any]) -> dict[str, Any]:
    """Worker: chain every letter with one repertoire (learned or random)."""
    from ..classifier import LetterClassifier
    from ..quality import DrawingQuality
    from .chain import chain_env, drawing_quality, load_repertoire, repertoire_config, run_chain, summarise
    from .threads import one_blas_thread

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
                result, A = run_chain(rep, letter, clf, env, task["steps"])
                s = summarise(result, letter, clf, "tempered", A.shape[1])
                image = result.images[-1]
                out[letter] = {"complexity": s["complexity"], "hit": s["hit"], "ks": s["ks"],
                               **drawing_quality(quality, image, letter),
                               "ink": np.flatnonzero(image > 0.5).tolist()}
    finally:
        env.close()
    return {"size": task["size"], "index": task["index"], "kind": task["kind"], "letters": out}


def _summary(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    sem = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0
    return {"mean": float(v.mean()), "sem": sem, "ci95_low": float(v.mean() - 1.96 * sem),
            "ci95_high": float(v.mean() + 1.96 * sem), "count": int(v.size)}


def evaluate_chaining(base: RunConfig, sizes: list[int], repertoires: int, letters: list[str], out: Path,
                      workers: int, seed: int = 0, data: str | None = None, steps: int = 5,
                      backend: str = "process", address: str | None = None,
                      classes: str = DEFAULT_CLASSES) -> dict[str, Any]:
    from ..classifier import NONE_STATE
    from ..letters import LETTERS, load
    from .chain import build_classifier
    from .sweep import map_runs, parallel_map, run_seeds

    clf_path = out / "classifier.npz"
    states = list(LETTERS) if classes == "all" else list(letters) + ([NONE_STATE] if classes == "none" else [])
    if clf_path.is_file():
        from ..classifier import LetterClassifier

        clf = LetterClassifier.load(clf_path)
        if list(clf.letters) != states:
            raise ConfigError(f"{clf_path} classifies {' '.join(clf.letters)}, not {' '.join(states)} "
                              f"(--classes {classes}); use another --out.")
    elif classes == "none":
        from .drawing import none_classifier

        clf = none_classifier(base, load(data), letters, steps)
        clf.save(clf_path)
    else:
        clf = build_classifier(states, data)
        clf.save(clf_path)
    quality_path = _quality_file(out / "quality.npz", base, clf, letters, steps, data)
    seeds = run_seeds(seed, repertoires)
    learn_tasks, keys = [], []
    for n in sizes:
        for r, s in enumerate(seeds):
            folder = out / "learned" / f"n{n}_r{r}"
            folder.mkdir(parents=True, exist_ok=True)
            cfg = base.replace(seed=s, search={"primitives": n}, reservoir={"seed": s})
            toml_path = folder / "config.toml"
            if not (folder / "metrics.json").is_file():
                fio.write_text(toml_path, to_toml(cfg))
            learn_tasks.append((str(toml_path), str(folder)))
            keys.append((n, r, s))
    learn_metrics = map_runs(learn_tasks, workers, backend, address)
    chain_tasks = []
    for (n, r, s), (toml_path, folder) in zip(keys, learn_tasks):
        for kind in ("learned", "random"):
            chain_tasks.append({"repertoire": str(Path(folder) / "repertoire.npz"), "kind": kind,
                                "random_seed": int(np.random.SeedSequence([seed, n, r, 1]).generate_state(1)[0]),
                                "classifier": str(clf_path), "quality": str(quality_path),
                                "letters": list(letters), "steps": steps,
                                "size": n, "index": r})
    results = parallel_map(_chain_task, chain_tasks, workers, backend, address)
    by = {(res["size"], res["index"], res["kind"]): res["letters"] for res in results}
    report: dict[str, Any] = {"sizes": sizes, "repertoires": repertoires, "letters": letters, "steps": steps,
                              "iterations": base.search.iterations, "seed": seed, "run_seeds": seeds,
                              "temperature": float(clf.temperature), "classes": classes, "learned": {}, "random": {},
                              "hit_rate": {}, "paired": {}, "per_letter": {}, "diversity": {}}
    for n in sizes:
        lc = [by[(n, r, "learned")][L]["complexity"] for r in range(repertoires) for L in letters]
        rc = [by[(n, r, "random")][L]["complexity"] for r in range(repertoires) for L in letters]
        lh = [by[(n, r, "learned")][L]["hit"] for r in range(repertoires) for L in letters]
        rh = [by[(n, r, "random")][L]["hit"] for r in range(repertoires) for L in letters]
        report["learned"][str(n)] = _summary(lc)
        report["random"][str(n)] = _summary(rc)
        report["hit_rate"][str(n)] = {"learned": float(np.mean(lh)), "random": float(np.mean(rh))}
        report["paired"][str(n)] = {"learned_lower": int(sum(a < b for a, b in zip(lc, rc))),
                                    "random_lower": int(sum(a > b for a, b in zip(lc, rc))),
                                    "ties": int(sum(a == b for a, b in zip(lc, rc)))}
        report["per_letter"][str(n)] = {
            L: {"learned": [by[(n, r, "learned")][L]["complexity"] for r in range(repertoires)],
                "random": [by[(n, r, "random")][L]["complexity"] for r in range(repertoires)]} for L in letters}
        ms = [m["final"] for (nn, _, _), m in zip(keys, learn_metrics) if nn == n]
        report["diversity"][str(n)] = {k: float(np.mean([m[k] for m in ms])) for k in
                                       ("mean_index_error", "distinct_winners", "mean_pairwise_iou",
                                        "direction_spread")}
    report["drawing"] = drawing_summary(by, sizes, repertoires, letters)
    report["chains"] = results  # every chain's record, drawing (ink pixel indices) included
    fio.write_json(out / "chaining.json", report)
    plot_chaining(report, out / "chaining.png")
    plot_drawings(report, clf, out / "drawings.png")
    return report


def _quality_file(path: Path, base: RunConfig, clf, letters: list[str], steps: int, data: str | None) -> Path:
    """Calibrate the drawing quality of the letters once (``OUT/quality.npz``); it never sees a chain."""
    if path.is_file():
        return path
    from ..letters import load
    from .chain import chain_env
    from .drawing import build_quality

    env = chain_env(base, clf.canvas)
    try:
        build_quality(base, env, load(data), letters, steps, clf.canvas, clf.letter_size).save(path)
    finally:
        env.close()
    return path


def drawing_summary(by: dict, sizes: list[int], repertoires: int, letters: list[str]) -> dict[str, Any]:
    """Per size and kind: mean drawing quality, and how many chains look like their letter, per letter."""
    out: dict[str, Any] = {}
    for n in sizes:
        out[str(n)] = {}
        for kind in ("learned", "random"):
            rec = {L: [by[(n, r, kind)][L] for r in range(repertoires)] for L in letters}
            out[str(n)][kind] = {
                "mean_quality": float(np.mean([c["quality"] for L in letters for c in rec[L]])),
                "looks_like": int(sum(c["looks_like"] for L in letters for c in rec[L])),
                "chains": repertoires * len(letters),
                "per_letter": {L: {"quality": [c["quality"] for c in rec[L]],
                                   "looks_like": int(sum(c["looks_like"] for c in rec[L]))} for L in letters}}
    return out


def plot_chaining(report: dict[str, Any], path: Path) -> None:
    from ..plots import _pyplot, save_figure

    plt = _pyplot()
    sizes = report["sizes"]
    x = np.arange(len(sizes))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for off, kind, colour in ((-0.2, "learned", "tab:blue"), (0.2, "random", "tab:gray")):
        m = [report[kind][str(n)]["mean"] for n in sizes]
        e = [1.96 * report[kind][str(n)]["sem"] for n in sizes]
        ax.bar(x + off, m, width=0.38, yerr=e, capsize=3, color=colour, label=kind)
    ax.set_xticks(x, [str(n) for n in sizes])
    ax.set_xlabel("repertoire size n")
    ax.set_ylabel("final complexity KL(q ∥ p) (nats)")
    ax.set_title(f"{report['repertoires']} repertoires × letters {' '.join(report['letters'])}, "
                 f"E = {report['iterations']}; bars: 95% intervals", fontsize=8)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    save_figure(fig, path)


def plot_drawings(report: dict[str, Any], clf, path: Path, crop: int = 8) -> None:
    """The drawings themselves: letters (rows) x sizes x kinds x repertoires, over the letter's filter.

    Each panel shows the final canvas of one chain (black) over the faint mean
    train image of its letter, with its drawing quality; a green frame marks a
    chain that looks like its letter.  ``crop`` pixels are cut from every side.
    """
    from ..plots import _pyplot, save_figure

    plt = _pyplot()
    letters, sizes, R = report["letters"], report["sizes"], report["repertoires"]
    s = clf.canvas.size
    by = {(c["size"], c["index"], c["kind"]): c["letters"] for c in report["chains"]}
    cols = [(n, kind, r) for n in sizes for kind in ("learned", "random") for r in range(R)]
    fig, axes = plt.subplots(len(letters), len(cols) + 1, figsize=(0.95 * (len(cols) + 1), 1.05 * len(letters)),
                             squeeze=False)
    view = slice(crop, s - crop)
    for i, L in enumerate(letters):
        f = clf.means[clf.index(L)].reshape(s, s)
        f = f / max(f.max(), 1e-12)
        axes[i, 0].imshow(f[view, view], cmap="gray_r", vmin=0, vmax=1, interpolation="nearest")
        axes[i, 0].set_ylabel(f"'{L}'", rotation=0, labelpad=12, fontsize=10)
        for j, (n, kind, r) in enumerate(cols, start=1):
            rec = by[(n, r, kind)][L]
            img = np.zeros(s * s)
            img[rec["ink"]] = 1.0
            rgb = np.ones((s, s, 3)) - 0.25 * f[..., None]
            rgb[img.reshape(s, s) > 0.5] = 0.0
            ax = axes[i, j]
            ax.imshow(rgb[view, view], interpolation="nearest")
            ax.set_title(f"{rec['quality']:.2f}", fontsize=7, pad=2)
            if rec["looks_like"]:
                for sp in ax.spines.values():
                    sp.set_edgecolor("tab:green")
                    sp.set_linewidth(2.5)
            if i == 0:
                ax.text(0.5, 1.35, f"n={n} {kind[:5]} r{r}", transform=ax.transAxes, ha="center", fontsize=6)
    axes[0, 0].set_title("filter", fontsize=7, pad=2)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"Chained drawings (M = {report['steps']}, classes {report.get('classes', 'paper')}); number: "
                 f"drawing quality (scribble 0, human 1); green frame: looks like its letter", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    save_figure(fig, path)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from ..letters import LETTERS
    from .learn import config_from_args, prepare_out

    cfg = config_from_args(args)
    if any(n < 2 for n in args.sizes):
        raise ConfigError(f"--sizes must all be >= 2, got {args.sizes}.")
    if args.repertoires < 1 or args.workers < 1 or args.steps < 1:
        raise ConfigError("--repertoires, --workers and --steps must be >= 1.")
    bad = [L for L in args.letters if L not in LETTERS]
    if bad:
        raise ConfigError(f"unknown letter {bad[0]!r} in --letters; the data set has: {' '.join(LETTERS)}.")
    out = Path(args.out)
    if not (out / "learned").is_dir():
        out = prepare_out(out, args.overwrite)
    rep = evaluate_chaining(cfg, list(args.sizes), args.repertoires, list(args.letters), out, args.workers,
                            args.eval_seed, args.data, args.steps, args.backend, args.address, args.classes)
    for n in rep["sizes"]:
        lrn, rnd, pr = rep["learned"][str(n)], rep["random"][str(n)], rep["paired"][str(n)]
        print(f"n={n:>3}: learned {lrn['mean']:.3f} ± {1.96 * lrn['sem']:.3f}, random {rnd['mean']:.3f} ± "
              f"{1.96 * rnd['sem']:.3f} nats; paired: learned lower {pr['learned_lower']}, random lower "
              f"{pr['random_lower']}, ties {pr['ties']}; hits {rep['hit_rate'][str(n)]['learned']:.2f} vs "
              f"{rep['hit_rate'][str(n)]['random']:.2f}")
        dr = rep["drawing"][str(n)]
        print(f"       drawing quality: learned {dr['learned']['mean_quality']:.2f} "
              f"({dr['learned']['looks_like']}/{dr['learned']['chains']} look like their letter), random "
              f"{dr['random']['mean_quality']:.2f} ({dr['random']['looks_like']}/{dr['random']['chains']})")
    print(f"wrote {out}/chaining.json")
    return 0


def register(sub) -> None:
    from .learn import add_run_options

    p = sub.add_parser("evaluate-chaining", help="learned vs random repertoires for chaining (paper fig. 10)")
    add_run_options(p)
    p.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES))
    p.add_argument("--repertoires", type=int, default=5)
    p.add_argument("--letters", nargs="+", default=["c", "h", "l", "s", "r"])
    p.add_argument("--classes", choices=CLASS_SETS, default=DEFAULT_CLASSES,
                   help="hidden states of the planner's model (as for `chain`): 'none' (default), 'paper', 'all'")
    p.add_argument("--steps", type=int, default=5, help="primitives per chain (M)")
    p.add_argument("--eval-seed", type=int, default=0)
    p.add_argument("--data", default=None, help="Character Trajectories location (else $FEP_BULLET_DATA or the cache)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    p.add_argument("--out", required=True)
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_cmd_evaluate)
