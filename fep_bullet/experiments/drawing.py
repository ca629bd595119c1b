"""Random chains on the arm: the scribbles that calibrate the drawing quality, and what a repertoire can reach.

A *random chain* is ``M`` primitives run one after another from the start posture on a blank canvas:
:func:`scribble_images` (random reservoirs and activations: the quality's calibration and the "none of
these letters" state) or a repertoire's ``k`` drawn uniformly (the ceiling of any planner, ``fep-bullet
reachable``).  A chain's *reach* is ``max(x extent, y extent)`` of its pen path (m), as
:func:`fep_bullet.classifier.letter_extents` measures letters.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from controllers.reservoir import Reservoir

from .. import io as fio
from ..canvas import CanvasConfig
from ..classifier import (CHAIN_CANVAS, DEFAULT_LETTER_SIZE, NONE_STATE, LetterClassifier, letter_extents,
                          letter_observations)
from ..config import RunConfig
from ..env import DrawingEnv
from ..errors import ConfigError
from ..letters import CharacterTrajectories, load
from ..quality import DrawingQuality
from .common import at_least, chain_env, load_repertoire, out_folder, random_twin, repertoire_config
from .sweep import parallel_map
from .threads import one_blas_thread

#: Number of scribbles that calibrate the quality scale, and the seed of their Generator.
CALIBRATION_CHAINS = 200
CALIBRATION_SEED = 0

#: Seed of the scribbles that train and test the "none of these letters" state.
NONE_SEED = 1
_RESERVOIRS = 8  # the scribbles are spread over this many random reservoirs


def execute_chains(env: DrawingEnv, chains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run chains (K, M, T, n_joints) of commands in (-1, 1), each from a reset: final images (K, d), reaches (K,) m."""
    chains = np.asarray(chains, dtype=np.float64)
    d = env.canvas.config.size ** 2
    images = np.empty((chains.shape[0], d))
    reach = np.empty(chains.shape[0])
    for i, chain in enumerate(chains):
        env.reset()
        runs = [env.run(commands) for commands in chain]
        images[i] = runs[-1].image.reshape(-1)
        reach[i] = float(np.ptp(np.vstack([np.zeros((1, 2))] + [r.pen_path for r in runs]), axis=0).max())
    return images, reach


def scribble_images(cfg: RunConfig, env: DrawingEnv, steps: int = 5, count: int = CALIBRATION_CHAINS,
                    rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Final images and reaches of ``count`` random chains of ``steps`` random primitives (``x ~ N(0, 1)``, T =
    ``cfg.search.steps``) on reservoirs of ``cfg.reservoir``'s settings seeded from ``rng``."""
    rng = np.random.default_rng(CALIBRATION_SEED) if rng is None else rng
    T, J, n_units = cfg.search.steps, env.n_joints, cfg.reservoir.n_units
    groups = np.array_split(np.arange(count), min(_RESERVOIRS, count))
    chains = np.empty((count, steps, T, J))
    for g in groups:
        seed = int(rng.integers(0, 2 ** 31 - 1))
        res = Reservoir(dataclasses.replace(cfg.reservoir, seed=seed), J)
        x = rng.normal(0.0, 1.0, size=(g.size * steps, n_units))
        chains[g] = res.run(x, T).reshape(g.size, steps, T, J)
    return execute_chains(env, chains)


def build_quality(cfg: RunConfig, env: DrawingEnv, data: CharacterTrajectories, letters, steps: int = 5,
                  canvas: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE) -> DrawingQuality:
    """The drawing quality of some letters, calibrated on scribbles of ``steps`` primitives drawn in ``env``."""
    scribbles, _ = scribble_images(cfg, env, steps)
    return DrawingQuality.fit(data, letters, scribbles, canvas, letter_size)


def none_classifier(cfg: RunConfig, data: CharacterTrajectories, letters, steps: int = 5,
                    canvas: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE,
                    temperature: float | str = "auto") -> LetterClassifier:
    """The letters plus :data:`fep_bullet.classifier.NONE_STATE`, which learns from the blank canvas and
    ``CALIBRATION_CHAINS`` scribbles of each length 1..``steps`` on ``cfg``'s arm (alternately train, test)."""
    obs = letter_observations(data, letters, canvas, letter_size)
    rng = np.random.default_rng(NONE_SEED)
    with chain_env(cfg, canvas) as env:
        scribbles = np.concatenate([scribble_images(cfg, env, m, CALIBRATION_CHAINS, rng)[0]
                                    for m in range(1, steps + 1)])
    blank = np.zeros((1, canvas.size * canvas.size))
    train = np.concatenate([blank, scribbles[0::2]])
    test = np.concatenate([blank, scribbles[1::2]])
    m = len(obs.letters)
    clf = LetterClassifier.from_images(
        obs.letters + (NONE_STATE,), np.concatenate([obs.train_images, train]),
        np.concatenate([obs.train_labels, np.full(len(train), m)]), np.concatenate([obs.test_images, test]),
        np.concatenate([obs.test_labels, np.full(len(test), m)]), temperature, canvas,
        letter_size=obs.letter_size, scale=obs.scale)
    clf.info.update(split=obs.split, source=obs.source, none_seed=NONE_SEED)
    return clf


def _reach_summary(values: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(values)), "p10": float(np.percentile(values, 10)),
            "p90": float(np.percentile(values, 90))}


def reachable(folder: Path, chains: int, seed: int = 0, workers: int = 1,
              data_location: str | None = None) -> dict[str, Any]:
    """Ceiling and reach of every repertoire of an ``evaluate-chaining`` folder (learned and random kinds)."""
    ev = _records(folder)
    quality = DrawingQuality.load(folder / "quality.npz")
    data = load(data_location)  # before the chains, so that data that cannot be read stop nothing midway
    learned = Path(ev.get("learned_dir", folder / "learned"))
    tasks = [{"repertoire": str(learned / f"n{n}_r{r}" / "repertoire.npz"), "kind": kind,
              "random_seed": int(np.random.SeedSequence([ev["seed"], n, r, 1]).generate_state(1)[0]),
              "chain_seed": int(np.random.SeedSequence([seed, n, r, 2]).generate_state(1)[0]),
              "quality": str(folder / "quality.npz"), "letters": ev["letters"], "steps": ev["steps"],
              "chains": chains, "size": n, "index": r}
             for n, r, kind in itertools.product(ev["sizes"], range(ev["repertoires"]), ("learned", "random"))]
    results = parallel_map(_ceiling_task, tasks, workers)
    sizes = {}
    for L in ev["letters"]:
        sub = CharacterTrajectories(tuple(s for s in data if s.letter == L), data.source)
        sizes[L] = _reach_summary(letter_extents(sub) * quality.scale)
    summary = {}
    for n, kind in itertools.product(ev["sizes"], ("learned", "random")):
        rs = [r for r in results if r["size"] == n and r["kind"] == kind]
        summary[f"{n} {kind}"] = {
            "reach_median_m": float(np.median([r["reach_m"]["median"] for r in rs])),
            "letters": {L: {"mean_best": float(np.mean([r["letters"][L]["best"] for r in rs])),
                            "reached": int(sum(r["letters"][L]["looks_like"] > 0 for r in rs)),
                            "repertoires": len(rs)} for L in ev["letters"]}}
    out = {"eval": str(folder), "chains": chains, "seed": seed, "steps": ev["steps"],
           "thresholds": {L: quality.threshold(L) for L in ev["letters"]},
           "letter_extent_m": sizes, "repertoires": results, "summary": summary}
    fio.write_json(folder / "reachable.json", out)
    return out


def _ceiling_task(task: dict[str, Any]) -> dict[str, Any]:
    rep = load_repertoire(task["repertoire"])
    if task["kind"] == "random":
        rep = random_twin(rep, task["random_seed"])
    quality = DrawingQuality.load(task["quality"])
    cfg = repertoire_config(rep)
    with chain_env(cfg, quality.canvas) as env, one_blas_thread():  # chains of k drawn uniformly
        A = rep.commands(cfg.search.steps)
        ks = np.random.default_rng(task["chain_seed"]).integers(0, A.shape[0], size=(task["chains"], task["steps"]))
        images, reach = execute_chains(env, A[ks])
    letters = {}
    for L in task["letters"]:
        q = np.array([quality.quality(im, L) for im in images])
        letters[L] = {"best": float(q.max()), "median": float(np.median(q)),
                      "looks_like": float(np.mean(quality.looks_like(q, L)))}
    return {"size": task["size"], "index": task["index"], "kind": task["kind"], "reach_m": _reach_summary(reach),
            "letters": letters}


def _records(folder: Path) -> dict[str, Any]:
    """An evaluation's ``chaining.json``, with the drawing quality of its chains."""
    path = folder / "chaining.json"
    if not path.is_file():
        raise ConfigError(f"{folder} holds no chaining.json; run `fep-bullet evaluate-chaining` there first.")
    try:
        ev = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ConfigError(f"{path} is not a readable JSON file ({exc}).") from None
    if not isinstance(ev, dict) or "chains" not in ev or "drawing" not in ev:
        raise ConfigError(f"{path} has no drawing quality; rerun `fep-bullet evaluate-chaining` with this version.")
    return ev


def looks_like_table(ev: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows (letter, size, kind): chains that look like their letter, of how many, and their median quality."""
    rows = []
    for L, n, kind in itertools.product(ev["letters"], ev["sizes"], ("learned", "random")):
        chains = [c for c in ev["chains"] if c["size"] == n and c["kind"] == kind and c["letter"] == L]
        q = [c["quality"] for c in chains]
        rows.append({"letter": L, "size": n, "kind": kind, "looks_like": int(sum(c["looks_like"] for c in chains)),
                     "chains": len(q), "median_quality": float(np.median(q)), "best_quality": float(np.max(q)),
                     "hits": int(sum(c["hit"] for c in chains))})
    return rows


def compare_classes(paper: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    """The ``--classes`` criterion of docs/results-drawing.md (learned repertoires, sizes pooled): ``other``
    wins only if more of its chains look like their letter and the 95% interval (mean +- 1.96 SE over
    repertoires) of the paired quality difference (other - paper) lies above 0."""
    if (paper["sizes"], paper["repertoires"], paper["letters"], paper["run_seeds"]) != \
            (other["sizes"], other["repertoires"], other["letters"], other["run_seeds"]):
        raise ConfigError("the two evaluations differ in sizes, repertoires, letters or run seeds; "
                          "the comparison needs the same repertoires.")
    def by_repertoire(ev: dict[str, Any]) -> dict[tuple[int, int], dict[str, Any]]:
        out: dict[tuple[int, int], dict[str, Any]] = {}
        for c in ev["chains"]:
            if c["kind"] == "learned":
                out.setdefault((c["size"], c["repertoire"]), {})[c["letter"]] = c
        return out

    a, b = by_repertoire(paper), by_repertoire(other)
    letters = paper["letters"]

    def both(field: str, total) -> dict[str, Any]:
        return {side: total([c[k][L][field] for k in c for L in letters]) for side, c in (("paper", a), ("other", b))}

    diffs = np.array([np.mean([b[key][L]["quality"] - a[key][L]["quality"] for L in letters]) for key in sorted(a)])
    counts = both("looks_like", lambda v: int(sum(v)))
    sem = float(diffs.std(ddof=1) / np.sqrt(diffs.size)) if diffs.size > 1 else float("inf")
    low, high = float(diffs.mean() - 1.96 * sem), float(diffs.mean() + 1.96 * sem)
    switch = counts["other"] > counts["paper"] and low > 0
    return {"paper": paper.get("classes", "paper"), "other": other.get("classes", "?"),
            "looks_like": counts, "chains": len(a) * len(letters),
            "mean_quality": both("quality", lambda v: float(np.mean(v))), "hits": both("hit", lambda v: int(sum(v))),
            "paired_difference": {"mean": float(diffs.mean()), "ci95_low": low, "ci95_high": high,
                                  "repertoires": int(diffs.size)},
            "default": other.get("classes", "?") if switch else paper.get("classes", "paper")}


def _cmd_report(args: argparse.Namespace) -> int:
    ev = _records(Path(args.eval))
    cal = DrawingQuality.load(Path(args.eval) / "quality.npz").calibration()
    print(f"calibration (--classes {ev.get('classes', 'paper')}): letter, median distance of its test samples and "
          f"of the scribbles (px), threshold, share of scribbles at or above it and at or above 0.5")
    for L, c in cal.items():
        print(f"  {L}: human {c['human_px']:.3f} px ({c['human_count']}), scribble {c['scribble_px']:.3f} px "
              f"({c['scribble_count']}), threshold {c['threshold']:.3f}, scribbles above it "
              f"{c['scribble_looks_like']:.3f}, above 0.5 {c['scribble_above_half']:.3f}")
    print(f"{'letter':<7}{'n':>4} {'kind':<8}{'look like':>10}{'median q':>10}{'best q':>8}{'hits':>6}")
    for r in looks_like_table(ev):
        print(f"{r['letter']:<7}{r['size']:>4} {r['kind']:<8}{r['looks_like']:>5} / {r['chains']:<2}"
              f"{r['median_quality']:>10.2f}{r['best_quality']:>8.2f}{r['hits']:>4}/{r['chains']}")
    total = sum(c["looks_like"] for c in ev["chains"])
    print(f"all chains: {total} of {len(ev['chains'])} look like their letter")
    if args.against:
        other = _records(Path(args.against))
        c = compare_classes(ev, other)
        pd = c["paired_difference"]
        print(f"--classes {c['paper']} against {c['other']} (learned repertoires, sizes pooled, {c['chains']} chains "
              f"each): look like their letter {c['looks_like']['paper']} against {c['looks_like']['other']}; "
              f"mean quality {c['mean_quality']['paper']:.3f} against {c['mean_quality']['other']:.3f}; hits "
              f"{c['hits']['paper']} against {c['hits']['other']}; paired difference ({c['other']} - {c['paper']}) "
              f"{pd['mean']:+.3f} [{pd['ci95_low']:+.3f}, {pd['ci95_high']:+.3f}] over {pd['repertoires']} "
              f"repertoires; default by the criterion: {c['default']}")
    return 0


def _cmd_reachable(args: argparse.Namespace) -> int:
    at_least(chains=(args.chains, 1), workers=(args.workers, 1), seed=(args.seed, 0))
    out_folder(args.eval, "--eval")  # reachable.json is written there, after the chains
    out = reachable(Path(args.eval), args.chains, args.seed, args.workers, args.data)
    print(f"{'n':>3} {'kind':<8} {'reach m (p10-p90)':<20} " + " ".join(f"{L + ' best/share':>14}" for L in
                                                                          out["letter_extent_m"]))
    for r in out["repertoires"]:
        ex = r["reach_m"]
        cells = " ".join(f"{v['best']:>6.2f}/{v['looks_like']:<7.3f}" for v in r["letters"].values())
        print(f"{r['size']:>3} {r['kind']:<8} {ex['median']:.2f} ({ex['p10']:.2f}-{ex['p90']:.2f})       {cells}")
    print("per size and kind: median reach; per letter, mean best quality and the repertoires with at least one "
          "chain that looks like the letter")
    for key, v in out["summary"].items():
        cells = "  ".join(f"{L} {c['mean_best']:.2f} ({c['reached']}/{c['repertoires']})" for L, c in
                          v["letters"].items())
        print(f"{key:<11} reach {v['reach_median_m']:.2f} m   {cells}")
    th = ", ".join(f"{L} {v:.3f}" for L, v in out["thresholds"].items())
    print(f"thresholds: {th}")
    sizes = ", ".join(f"{L} {v['median']:.2f}" for L, v in out["letter_extent_m"].items())
    print(f"letter extents, median m: {sizes}; wrote {args.eval}/reachable.json")
    return 0


def register(sub) -> None:
    """Add the ``reachable`` and ``drawing-report`` subcommands."""
    p = sub.add_parser("reachable", help="what random chains of each repertoire of an evaluation reach: "
                                         "reach against letter sizes, best drawing quality (the ceiling)")
    p.add_argument("--eval", required=True, help="an evaluate-chaining output folder")
    p.add_argument("--chains", type=int, default=500, help="random chains per repertoire (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the chains' Generators (default 0)")
    p.add_argument("--data", default=None, help="Character Trajectories location (else $FEP_BULLET_DATA or the cache)")
    p.add_argument("--workers", type=int, default=1)
    p.set_defaults(func=_cmd_reachable)
    p = sub.add_parser("drawing-report", help="how many chains of an evaluation look like their letter, per "
                                              "letter, size and kind; with --against, the --classes criterion")
    p.add_argument("--eval", required=True, help="an evaluate-chaining output folder")
    p.add_argument("--against", default=None, help="a second evaluation (same repertoires, other --classes)")
    p.set_defaults(func=_cmd_report)
