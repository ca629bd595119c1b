"""``fep-bullet evaluate-chaining``: learned against random repertoires (the paper's fig. 10).

For each size n, R repertoires are learned (seeds: :func:`size_seeds`) and each gets a random twin on its
reservoir (x_k ~ N(0, 1)); every letter is chained with both.  ``OUT/classifier.npz`` and ``OUT/quality.npz``
are built before any chain, so no setting is chosen from chaining results; finished runs of the same config
are kept, so an interrupted evaluation resumes.  ``OUT/chaining.json`` holds every chain and the paired
statistics (:func:`paired_statistics`) of each :data:`CHAIN_METRICS` measure; ``OUT/drawings.png`` the drawings.
With ``--methods`` (controllers/baselines.py) each kind is made on the same reservoir seeds (``learned/`` for
``fep``, ``learned/METHOD/`` for the others) and paired with ``fep`` (:func:`method_statistics`,
``OUT/comparison.png``).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..classifier import AMBIGUITIES, NONE_STATE, LetterClassifier
from ..config import RunConfig
from ..errors import ConfigError
from ..letters import LETTERS, CharacterTrajectories, load
from controllers.baselines import METHODS
from controllers.planning import beam_rollouts, planner as make_planner

from ..canvas import rasterize
from ..classifier import letter_scale
from ..quality import DrawingQuality
from ..templates import letter_templates
from ..world import chain_canvas, letter_size as run_letter_size
from .bench import floor_seconds
from .chain import (CLASS_SETS, DEFAULT_CLASSES, MODELS, build_classifier, drawing_quality, run_chain, summarise,
                    verdict)
from .path_chain import PathSettings, trace_letter
from .common import (add_pool_options, add_run_options, at_least, chain_env, check_backend, config_from_args,
                     distinct, load_repertoire, out_folder, positive, random_twin, repertoire_config)
from .drawing import build_quality, none_classifier
from .stats import EXACT_UNITS, bootstrap_interval, difference_text, paired_summary
from .sweep import Jobs, prepare_run, run_one
from .threads import one_blas_thread
from .figures import plot_chaining, plot_comparison, plot_drawings

DEFAULT_SIZES = (10, 20, 30, 40, 50)


def _chain_task(task: dict[str, Any]) -> dict[str, Any]:
    """Worker: chain every letter with one repertoire (learned or random, or of another method), by the
    study's model; the judge reads every drawing."""
    rep = load_repertoire(task["repertoire"])
    if task["kind"] == "random":
        rep = random_twin(rep, task["random_seed"])
    study: ChainStudy = task["study"]
    out = {}
    if study.model == "path":
        cfg = repertoire_config(rep)
        canvas = chain_canvas(cfg)
        data = load(task["data"])
        with chain_env(cfg, canvas) as env, one_blas_thread():
            A = rep.commands(cfg.search.steps)
            for letter in study.letters:
                trace = trace_letter(env, A, data, letter, task["letter_size"], study.path)
                image = env.canvas.image.reshape(-1).copy()
                out[letter] = {"written": trace.written, "steps": int(len(trace.result.ks)),
                               "ks": trace.result.ks.tolist(), "durations": trace.result.durations.tolist(),
                               **verdict(image, letter), "ink": np.flatnonzero(image > 0.5).tolist()}
        return {"size": task["size"], "index": task["index"], "kind": task["kind"], "letters": out}
    plan = make_planner(study.planner, study.beam_width)
    clf = LetterClassifier.load(task["classifier"])
    quality = DrawingQuality.load(task["quality"])
    with chain_env(repertoire_config(rep), clf.canvas) as env, one_blas_thread():
        for letter in study.letters:
            result, A = run_chain(rep, letter, clf, env, study.steps, study.ambiguity, plan=plan)
            s = summarise(result, letter, clf, study.ambiguity, A.shape[1])
            image = result.images[-1]
            out[letter] = {"complexity": s["complexity"], "hit": s["hit"], "ks": s["ks"],
                           **drawing_quality(quality, image, letter), "ink": np.flatnonzero(image > 0.5).tolist(),
                           **verdict(image, letter)}
    return {"size": task["size"], "index": task["index"], "kind": task["kind"], "letters": out}


@dataclass(frozen=True)
class ChainStudy:
    """What ``evaluate-chaining`` chains, written into its ``chaining.json`` (``study``): ``sizes`` and
    ``repertoires`` per size (the units, learned with seeds :func:`size_seeds` of ``seed``), the ``letters``,
    the planner's generative ``model`` (``"path"``, the default of ``chain``, with ``path`` its settings; or
    ``"classes"``, the paper's, with ``classes``, ``steps`` (M), ``ambiguity``, ``planner`` and
    ``beam_width``), the ``letter_size`` (m; None: the runs' canvas side times
    :data:`fep_bullet.world.LETTER_SIZE_FRACTION`) and ``methods`` (``fep`` first) to compare instead of
    learned against random."""

    sizes: tuple[int, ...] = DEFAULT_SIZES
    repertoires: int = 5
    letters: tuple[str, ...] = tuple(LETTERS)
    model: str = "path"
    path: PathSettings = PathSettings()
    classes: str = DEFAULT_CLASSES
    steps: int = 5
    ambiguity: str = "tempered"
    planner: str = "greedy"
    beam_width: int | None = None
    letter_size: float | None = None
    methods: tuple[str, ...] | None = None
    seed: int = 0

    def metrics(self) -> dict[str, int]:
        """The per-chain measures of this model, and whether lower (-1) or higher (+1) is better."""
        return PATH_METRICS if self.model == "path" else CHAIN_METRICS


#: Per-chain measures the statistics are computed for (the class model), and whether lower (-1) or higher (+1)
#: is better.  A worker's per-letter record may carry more fields; any listed here flows into ``statistics``.
CHAIN_METRICS: dict[str, int] = {"complexity": -1, "hit": +1, "quality": +1, "legible": +1}

#: The same for the path model: legible by the judge, and the share of its template written.
PATH_METRICS: dict[str, int] = {"legible": +1, "written": +1}


def size_seeds(seed: int, n: int, count: int) -> list[int]:
    """The run (and reservoir) seeds of the ``count`` repertoires of size ``n``: a stream per size, so that
    the repertoires of different sizes are independent units."""
    return [int(s) for s in np.random.SeedSequence([seed, n]).generate_state(count, dtype=np.uint32)]


def repertoire_means(records: list[dict[str, Any]], metric: str, size: int, kind: str,
                     repertoires: int) -> np.ndarray:
    """The mean of ``metric`` over letters for each repertoire of one size and kind, shape (repertoires,)."""
    chosen = [rec for rec in records if rec["size"] == size and rec["kind"] == kind]
    index = [rec["repertoire"] for rec in chosen]
    counts = np.bincount(index, minlength=repertoires)
    if np.any(counts == 0):
        raise ValueError(f"no chains of kind {kind!r} for some repertoire of size {size}.")
    return np.bincount(index, [float(rec[metric]) for rec in chosen], repertoires) / counts


def paired_statistics(records: list[dict[str, Any]], metric: str, sizes: list[int], repertoires: int,
                      rng: np.random.Generator) -> dict[str, Any]:
    """Learned minus random for ``metric``, the unit being the repertoire (its letters' mean): per size and
    pooled over every (size, repertoire), :func:`stats.paired_summary` of each learned repertoire minus the
    random one on its reservoir, and each kind's mean with its bootstrap interval."""
    per_size, pooled = {}, []
    for n in sizes:
        lm = repertoire_means(records, metric, n, "learned", repertoires)
        rm = repertoire_means(records, metric, n, "random", repertoires)
        entry = paired_summary(lm - rm, rng)
        per_size[str(n)] = entry | {kind: _means(v, rng) for kind, v in (("learned", lm), ("random", rm))}
        pooled.extend(lm - rm)
    return _header(metric) | {"per_size": per_size, "pooled": paired_summary(np.array(pooled), rng)}


def _means(v: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
    """The mean of per-repertoire values (R,), its bootstrap 95% interval, and the values."""
    lo, hi = bootstrap_interval(v, rng)
    return {"mean": float(v.mean()), "bootstrap95_low": lo, "bootstrap95_high": hi, "per_repertoire": v.tolist()}


def _header(metric: str) -> dict[str, str]:
    """The head of a statistics entry: the measure, which way is better, the unit."""
    return {"metric": metric, "better": "lower" if (CHAIN_METRICS | PATH_METRICS).get(metric, -1) < 0 else "higher",
            "unit": "repertoire (mean over letters)"}


def method_statistics(records: list[dict[str, Any]], metric: str, sizes: list[int], repertoires: int,
                      methods: list[str], rng: np.random.Generator) -> dict[str, Any]:
    """Each method's mean of ``metric`` per size, and its paired difference with ``fep`` (method - fep): every
    method's repertoire ``r`` of size ``n`` is on the reservoir of ``fep``'s.  The unit is the repertoire (its
    letters' mean); :func:`stats.paired_summary` per size and pooled over every (size, repertoire)."""
    per_size, pooled = {}, {m: [] for m in methods[1:]}
    for n in sizes:
        means = {m: repertoire_means(records, metric, n, m, repertoires) for m in methods}
        entry: dict[str, Any] = {m: _means(v, rng) for m, v in means.items()}
        entry["minus_fep"] = {m: paired_summary(means[m] - means["fep"], rng) for m in methods[1:]}
        for m in methods[1:]:
            pooled[m].extend(means[m] - means["fep"])
        per_size[str(n)] = entry
    return _header(metric) | {"per_size": per_size,
                              "pooled_minus_fep": {m: paired_summary(np.array(v), rng) for m, v in pooled.items()}}


def check_methods(text: str | None) -> list[str] | None:
    """``--methods a,b,...`` as a list with ``fep`` first (None when absent); ConfigError for an unknown or
    repeated name, or a list without ``fep``, against which the others are paired."""
    if text is None:
        return None
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if bad:
        raise ConfigError(f"unknown method {bad[0]!r} in --methods; choose among {','.join(METHODS)}.")
    if len(set(names)) != len(names) or "fep" not in names:
        raise ConfigError(f"--methods must name each method once, fep among them (the others are paired "
                          f"with it), got {text!r}.")
    return ["fep"] + [m for m in names if m != "fep"]


def evaluate_chaining(base: RunConfig, study: ChainStudy, out: Path, jobs: Jobs = Jobs(),
                      data: str | CharacterTrajectories | None = None, learned_dir: Path | None = None,
                      rerun: bool = False) -> dict[str, Any]:
    """Learn the repertoires (or reuse finished ones of the same config), chain every letter, write the report.

    ``learned_dir`` (default ``out/learned``) holds the learning runs, which evaluations may share.  Finished
    runs of another config, and a saved classifier of other hidden states or letter size, are refused unless
    ``rerun``.  ``jobs`` says where the runs and chains go."""
    if study.model == "classes":
        make_planner(study.planner, study.beam_width)  # refuse a bad planner before any work
    canvas = chain_canvas(base)  # the runs' own canvas, and letters 0.35 of its side unless letter_size is given
    letter_size = run_letter_size(canvas) if study.letter_size is None else float(study.letter_size)
    learned_dir = out / "learned" if learned_dir is None else Path(learned_dir)
    letters, sizes, repertoires, seed = list(study.letters), list(study.sizes), study.repertoires, study.seed
    clf = _classifier(base, study, out, canvas, letter_size, data, rerun) if study.model == "classes" else None
    if study.model == "path":
        if not isinstance(data, CharacterTrajectories):
            load(data)  # before the folder is made: data that cannot be read leave nothing behind
        out.mkdir(parents=True, exist_ok=True)
    kinds = ["learned", "random"] if study.methods is None else list(study.methods)
    made = ["fep"] + [m for m in kinds if m not in ("fep", "random", "learned")]  # methods that learn
    keys = [(n, r, s, method) for method in made for n in sizes for r, s in enumerate(size_seeds(seed, n, repertoires))]
    learn_tasks = [prepare_run(learned_dir / f"n{n}_r{r}" if method == "fep" else learned_dir / method / f"n{n}_r{r}",
                               base.replace(seed=s, search={"primitives": n}, reservoir={"seed": s}), rerun)
                   + (() if method == "fep" else (method,)) for n, r, s, method in keys]
    learn_metrics = jobs.map(run_one, learn_tasks, "learning runs")
    folders = {(n, r, method): task[1] for (n, r, _, method), task in zip(keys, learn_tasks)}
    chain_tasks = [{"repertoire": str(Path(folders[n, r, kind if kind in made else "fep"]) / "repertoire.npz"),
                    "kind": kind, "random_seed": int(np.random.SeedSequence([seed, n, r, 1]).generate_state(1)[0]),
                    "classifier": str(out / "classifier.npz"), "quality": str(out / "quality.npz"), "study": study,
                    "data": data if not isinstance(data, CharacterTrajectories) else data.source,
                    "letter_size": letter_size, "size": n, "index": r}
                   for n, r, _, method in keys if method == "fep" for kind in kinds]
    t0 = time.perf_counter()
    results = jobs.map(_chain_task, chain_tasks, "repertoires chained")
    # One flat record per chain: size, repertoire index, kind, letter and every per-chain field.
    records = [{"size": res["size"], "repertoire": res["index"], "kind": res["kind"], "letter": L, **fields}
               for res in results for L, fields in res["letters"].items()]
    chaining_time = {"wall_seconds": time.perf_counter() - t0, "workers": jobs.workers}
    if study.model == "classes":
        width = 1 if study.planner == "greedy" else make_planner(study.planner, study.beam_width).keywords["width"]
        chaining_time["rollouts"] = sum(len(letters) * beam_rollouts(t["size"], study.steps, width)
                                        for t in chain_tasks)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    report: dict[str, Any] = {
        "sizes": sizes, "repertoires": repertoires, "letters": letters, "model": study.model,
        "letter_size": letter_size, "iterations": base.search.iterations, "seed": seed,
        "learned_dir": str(learned_dir), "run_seeds": {str(n): size_seeds(seed, n, repertoires) for n in sizes},
        "design": ("independent reservoir seeds for every size (a stream per size); each learned repertoire is "
                   "paired with a random one (x_k ~ N(0, 1)) on the same reservoir; the unit of every interval "
                   "and test is the repertoire, its letters' mean; bootstrap intervals resample repertoires; "
                   f"sign-flip tests are exact up to {EXACT_UNITS} units")}
    if study.model == "classes":
        report.update(steps=study.steps, ambiguity=study.ambiguity, classes=study.classes,
                      temperature=float(clf.temperature))
    else:
        report["path"] = dataclasses.asdict(study.path)
    metrics = study.metrics()
    if study.methods is None:
        report["statistics"] = {m: paired_statistics(records, m, sizes, repertoires, rng) for m in metrics}
    else:
        report.update(methods=kinds, planner=study.planner, beam_width=study.beam_width,
                      design=report["design"].replace("a random one (x_k ~ N(0, 1))", "each other method's"),
                      statistics={m: method_statistics(records, m, sizes, repertoires, kinds, rng) for m in metrics})
    finals = {(n, method): [] for n in sizes for method in made}
    for (n, _, _, method), m in zip(keys, learn_metrics):
        finals[n, method].append(m["final"])
    diversity = {method: {str(n): {k: float(np.mean([f[k] for f in finals[n, method]])) for k in
                                   ("mean_index_error", "distinct_winners", "mean_pairwise_iou", "direction_spread")}
                          for n in sizes} for method in made}
    if study.model == "classes":
        report["per_letter"] = {str(n): {L: {kind: [rec["complexity"] for rec in records if rec["size"] == n
                                                    and rec["letter"] == L and rec["kind"] == kind]
                                             for kind in kinds} for L in letters} for n in sizes}
    report.update({"diversity": diversity["fep"] if study.methods is None else diversity,
                   "drawing": drawing_summary(records, sizes, letters, kinds), "chains": records,
                   "study": _jsonable(study)})
    fio.write_json(out / "chaining.json", report)
    if study.methods is None:
        plot_chaining(report, out / "chaining.png")
    else:
        plot_comparison(report, out / "comparison.png")
    plot_drawings(report, _references(study, clf, canvas, letter_size, data), canvas.size, out / "drawings.png")
    report["chaining_time"] = chaining_time  # returned, not written: a timing of this machine
    return report


def _jsonable(study: ChainStudy) -> dict[str, Any]:
    """The study as ``chaining.json`` holds it (tuples as lists)."""
    return json.loads(json.dumps(dataclasses.asdict(study)))


def _classifier(base: RunConfig, study: ChainStudy, out: Path, canvas, letter_size: float, data,
                rerun: bool) -> LetterClassifier:
    """The class model's classifier and drawing-quality files of ``out``, built before any chain (so no
    setting is chosen from chaining results) or reused when they were built for the same states and size."""
    letters, classes = list(study.letters), study.classes
    clf_path, quality_path = out / "classifier.npz", out / "quality.npz"
    states = list(LETTERS) if classes == "all" else letters + ([NONE_STATE] if classes == "none" else [])
    clf = LetterClassifier.load(clf_path) if clf_path.is_file() else None
    if clf is not None and (list(clf.letters) != states or float(clf.letter_size) != letter_size):
        if not rerun:
            raise ConfigError(f"{clf_path} was built for states {' '.join(clf.letters)} at letter size "
                              f"{clf.letter_size:g} m, not {' '.join(states)} (--classes {classes}) at "
                              f"{letter_size:g} m; pass --rerun to rebuild it, or choose another --out.")
        clf = None
        quality_path.unlink(missing_ok=True)
    if not isinstance(data, CharacterTrajectories) and (clf is None or not quality_path.is_file()):
        data = load(data)  # before the folder is made: data that cannot be read leave nothing behind
    out.mkdir(parents=True, exist_ok=True)
    if clf is None:
        if classes == "none":
            clf = none_classifier(base, data, letters, study.steps, canvas, letter_size)
        else:
            clf = build_classifier(states, data, canvas, letter_size)
        clf.save(clf_path)
    if not quality_path.is_file():  # the drawing quality of the letters, calibrated once: it never sees a chain
        with chain_env(base, clf.canvas) as env:
            build_quality(base, env, data, letters, study.steps, clf.canvas, clf.letter_size).save(quality_path)
    return clf


def _references(study: ChainStudy, clf, canvas, letter_size: float, data) -> dict[str, np.ndarray]:
    """What each letter's row of ``drawings.png`` starts with: its filter (class model) or its most typical
    template (path model), images (d,)."""
    if clf is not None:
        return {L: clf.means[clf.index(L)] for L in study.letters}
    data = data if isinstance(data, CharacterTrajectories) else load(data)
    scale = letter_scale(data, letter_size)
    return {L: rasterize(letter_templates(data, L, scale, 1, canvas)[0], canvas).reshape(-1) for L in study.letters}


def drawing_summary(records: list[dict[str, Any]], sizes: list[int], letters: list[str],
                    kinds: list[str]) -> dict[str, Any]:
    """Per size and kind: how many chains the judge reads as their letter, per letter, and (class model) the
    mean drawing quality and how many chains look like their letter by it."""
    out: dict[str, Any] = {str(n): {} for n in sizes}
    for n, kind in itertools.product(sizes, kinds):
        rec = {L: [c for c in records if c["size"] == n and c["kind"] == kind and c["letter"] == L] for L in letters}
        every = [c for L in letters for c in rec[L]]
        entry = {"legible": int(sum(c["legible"] for c in every)), "chains": len(every),
                 "per_letter": {L: {"legible": int(sum(c["legible"] for c in rec[L]))} for L in letters}}
        if every and "quality" in every[0]:
            entry["mean_quality"] = float(np.mean([c["quality"] for c in every]))
            entry["looks_like"] = int(sum(c["looks_like"] for c in every))
            for L in letters:
                entry["per_letter"][L].update(quality=[c["quality"] for c in rec[L]],
                                              looks_like=int(sum(c["looks_like"] for c in rec[L])))
        out[str(n)][kind] = entry
    return out


def _cmd_evaluate(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    if any(n < 2 for n in args.sizes):
        raise ConfigError(f"--sizes must all be >= 2, got {args.sizes}.")
    distinct("sizes", args.sizes)
    at_least(repertoires=(args.repertoires, 1), workers=(args.workers, 1), steps=(args.steps, 1),
             eval_seed=(args.eval_seed, 0))
    model = args.model or ("classes" if args.classes or args.methods else "path")
    letters = args.letters or (list(LETTERS) if model == "path" else ["c", "h", "l", "s", "r"])
    bad = [L for L in letters if L not in LETTERS]
    if bad:
        raise ConfigError(f"unknown letter {bad[0]!r} in --letters; the data set has: {' '.join(LETTERS)}.")
    positive(letter_size=args.letter_size)
    methods = check_methods(args.methods)
    if model == "path" and (args.classes or args.methods):
        raise ConfigError("--classes and --methods go with --model classes.")
    make_planner(args.planner, args.beam_width)
    check_backend(args.backend, args.address)
    study = ChainStudy(sizes=tuple(args.sizes), repertoires=args.repertoires, letters=tuple(letters), model=model,
                       classes=args.classes or DEFAULT_CLASSES, steps=args.steps, ambiguity=args.ambiguity,
                       planner=args.planner, beam_width=args.beam_width, letter_size=args.letter_size,
                       methods=None if methods is None else tuple(methods), seed=args.eval_seed)
    # A started evaluation resumes; evaluate_chaining makes the folder once the data are read.
    out = out_folder(args.out, overwrite=args.overwrite or (Path(args.out) / "learned").is_dir())
    rep = evaluate_chaining(cfg, study, out, Jobs(args.workers, args.backend, args.address), args.data,
                            rerun=args.rerun)
    if methods is not None:
        print(comparison_table(rep))
    elif model == "path":
        print_legibility(rep)
    else:
        print_chaining(rep)
    if "rollouts" in rep["chaining_time"]:
        print(chaining_time_line(rep["chaining_time"], floor_seconds(cfg)))
    print(f"wrote {out}/chaining.json")
    return 0


def print_legibility(rep: dict[str, Any]) -> None:
    """Per size the letters the judge reads as legible, learned and random, and their paired difference."""
    st = rep["statistics"]["legible"]
    for n in rep["sizes"]:
        e, dr = st["per_size"][str(n)], rep["drawing"][str(n)]
        print(f"n={n:>3}: legible {dr['learned']['legible']}/{dr['learned']['chains']} learned, "
              f"{dr['random']['legible']}/{dr['random']['chains']} random; learned - random per repertoire (share "
              f"of its letters) {difference_text(e)}, sign-flip p = {e['sign_flip_p']:.3g}")
    p = st["pooled"]
    print(f"pooled over {p['units']} repertoires: learned - random {difference_text(p)} of the letters legible, "
          f"sign-flip p = {p['sign_flip_p']:.3g}")


def chaining_time_line(timing: dict[str, Any], floor: float) -> str:
    """The chaining phase's wall time and its multiple of the floor, ``rollouts x floor / workers``
    (``floor`` in seconds per rollout, single core)."""
    ideal = timing["rollouts"] * floor / timing["workers"]
    return (f"chaining: {timing['wall_seconds']:.1f} s wall for {timing['rollouts']} rollouts on "
            f"{timing['workers']} worker(s) = {timing['wall_seconds'] / ideal:.2f} x (rollouts x floor rollout "
            f"{1e3 * floor:.3f} ms / workers)")


def print_chaining(rep: dict[str, Any]) -> None:
    """The paired statistics of a chaining report: per size complexity, hits and drawing quality, then the
    pooled test."""
    st = rep["statistics"]["complexity"]
    hits = rep["statistics"]["hit"]["per_size"]
    quality = rep["statistics"]["quality"]["per_size"]
    for n in rep["sizes"]:
        e, q, dr = st["per_size"][str(n)], quality[str(n)], rep["drawing"][str(n)]
        print(f"n={n:>3}: learned {e['learned']['mean']:.3f}, random {e['random']['mean']:.3f} nats; learned - "
              f"random {difference_text(e)}, sign-flip p = {e['sign_flip_p']:.3g}, d = {e['effect_size']:+.2f}, "
              f"power 0.8 needs {e['units_for_power_0.8']} repertoires; hits {hits[str(n)]['learned']['mean']:.2f} "
              f"vs {hits[str(n)]['random']['mean']:.2f}")
        print(f"       drawing quality: learned {dr['learned']['mean_quality']:.2f} "
              f"({dr['learned']['looks_like']}/{dr['learned']['chains']} look like their letter), random "
              f"{dr['random']['mean_quality']:.2f} ({dr['random']['looks_like']}/{dr['random']['chains']}); "
              f"learned - random {difference_text(q)}, sign-flip p = {q['sign_flip_p']:.3g}; legible (judge) "
              f"{dr['learned']['legible']}/{dr['learned']['chains']} learned, {dr['random']['legible']}/"
              f"{dr['random']['chains']} random")
    p = st["pooled"]
    print(f"pooled over {p['units']} repertoires: learned - random {difference_text(p)} nats, sign-flip p = "
          f"{p['sign_flip_p']:.3g}, power 0.8 needs {p['units_for_power_0.8']} repertoires")


def comparison_table(rep: dict[str, Any]) -> str:
    """The table of a ``--methods`` report: per size and method, final complexity (nats) and hit rate, and
    each method minus fep on its reservoirs with the bootstrap 95% interval and the sign-flip p."""
    st, lines = rep["statistics"], []
    lines.append(f"planner {rep['planner']}" + (f" (width {rep['beam_width']})" if rep["beam_width"] else "")
                 + f"; {rep['repertoires']} repertoires per size; letters {' '.join(rep['letters'])}; "
                   f"E = {rep['iterations']}")
    lines.append(f"{'n':>4} {'method':<16} {'complexity':>10} {'- fep [95% CI], p':<34} {'hit':>5} "
                 f"{'- fep [95% CI], p':<30}")
    for n in rep["sizes"]:
        for m in rep["methods"]:
            row = f"{n:>4} {m:<16}"
            for metric, mean, width in (("complexity", ">10.3f", 34), ("hit", ">5.2f", 30)):
                e = st[metric]["per_size"][str(n)]
                d = e["minus_fep"].get(m)  # none for fep itself
                cell = "" if d is None else f"{difference_text(d)}, p={d['sign_flip_p']:.2g}"
                row += f" {e[m]['mean']:{mean}} " + cell.ljust(width)
            lines.append(row.rstrip())
    for m in rep["methods"][1:]:
        c, h = st["complexity"]["pooled_minus_fep"][m], st["hit"]["pooled_minus_fep"][m]
        lines.append(f"pooled over {c['units']} repertoires, {m} - fep: complexity {difference_text(c)} nats "
                     f"(p={c['sign_flip_p']:.2g}), hit {difference_text(h, 2)} (p={h['sign_flip_p']:.2g})")
    return "\n".join(lines)


def register(sub) -> None:
    p = sub.add_parser("evaluate-chaining", help="learned vs random repertoires for chaining (paper fig. 10)")
    add_run_options(p)
    p.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES))
    p.add_argument("--repertoires", type=int, default=5, help="repertoires per size (default 5, the paper's)")
    p.add_argument("--model", choices=MODELS, default=None,
                   help="the planner's generative model, as for `chain`: 'path' (default) or 'classes' (implied by "
                        "--classes and --methods)")
    p.add_argument("--letters", nargs="+", default=None,
                   help="default: all 20 with --model path; c h l s r (the paper's) with --model classes")
    p.add_argument("--classes", choices=CLASS_SETS, default=None,
                   help="hidden states of the class model (as for `chain`): 'none' (its default), 'paper', 'all'")
    p.add_argument("--steps", type=int, default=5, help="--model classes: primitives per chain (M)")
    p.add_argument("--ambiguity", choices=AMBIGUITIES, default="tempered", help="ambiguity term of the EFE")
    p.add_argument("--letter-size", type=float, default=None,
                   help="median letter extent on the canvas, m (default 0.35 x the canvas side: 0.7 on the default "
                        "arm)")
    p.add_argument("--eval-seed", type=int, default=0)
    p.add_argument("--data", default=None, help="Character Trajectories location (else $FEP_BULLET_DATA or the cache)")
    p.add_argument("--out", required=True)
    p.add_argument("--methods", default=None, metavar="fep,random,map-elites,diayn-objective",
                   help="compare these kinds of repertoire, each paired with fep on the same reservoirs "
                        "(default: learned against random, as in the paper)")
    p.add_argument("--planner", choices=("greedy", "beam"), default="greedy",
                   help="chaining planner: greedy EFE (default, the paper's) or beam search")
    p.add_argument("--beam-width", type=int, default=None, metavar="B", help="beam width (default 3)")
    add_pool_options(p)
    p.set_defaults(func=_cmd_evaluate)
