"""``fep-bullet chain``: draw a letter by chaining learned primitives (paper section III).

On the repertoire's own canvas (:func:`fep_bullet.world.chain_canvas`, letters 0.35 of its side), each of ``M``
steps tries every primitive from the current arm and canvas state, rewinds (:meth:`DrawingEnv.snapshot`) and
executes the one of lowest expected free energy (:func:`controllers.chaining.greedy_chain`); arm and canvas carry over, the reservoir
restarts from ``x_k`` (docs/FAITHFULNESS.md row 16), ``T`` is the repertoire's ``search.steps``.  Writes
``chain_<letter>.json`` (:func:`summarise` and the drawing quality of :mod:`fep_bullet.quality`, judged after
the chain), ``chain_<letter>.png`` (fig. 8) and, with ``--gif``, an animation.  ``--classes`` picks the
planner's hidden states (:data:`CLASS_SETS`; default by the criterion of docs/results-drawing.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from controllers.chaining import ChainResult, greedy_chain
from controllers.planning import PLANNERS, Planner, planner as make_planner
from controllers.repertoire import Repertoire

from .. import io as fio
from ..canvas import CanvasConfig, rasterize
from ..classifier import (AMBIGUITIES, CHAIN_CANVAS, DEFAULT_LETTER_SIZE, DEFAULT_LETTERS, LetterClassifier,
                          check_letters)
from ..env import DrawingEnv
from ..errors import PARAMETER_ERRORS, ConfigError, DataError, InputError
from ..letters import LETTERS, CharacterTrajectories, check_letter, load
from ..judge import Judge
from ..quality import DrawingQuality
from ..world import chain_canvas, letter_size
from .common import chain_env, load_repertoire, out_folder, positive, repertoire_config
from .pool import ChainPool
from .world import EnvWorld
from .drawing import build_quality, none_classifier
from .figures import plot_chain, plot_trace
from .path_chain import PathSettings, trace_letter, trace_summary

#: Hidden-state sets of ``--classes``: the classifier's letters ('paper': ``--letters``), all 20, or the
#: letters and a "none of these" state (:func:`fep_bullet.experiments.drawing.none_classifier`).
CLASS_SETS: tuple[str, ...] = ("paper", "all", "none")

#: The default of ``--classes``, chosen by drawing quality with the criterion of docs/results-drawing.md.
DEFAULT_CLASSES = "none"

#: The generative models of ``--model``: preferences over the pen's path (:mod:`fep_bullet.experiments.path_chain`)
#: or over letter classes (the paper's, with ``--classes``).
MODELS: tuple[str, ...] = ("path", "classes")

#: The default of ``--model`` (docs/results-legibility.md).
DEFAULT_MODEL = "path"


def build_classifier(letters: tuple[str, ...] | list[str] = DEFAULT_LETTERS,
                     data: str | Path | CharacterTrajectories | None = None,
                     canvas_config: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE,
                     temperature: float | str = "auto") -> LetterClassifier:
    """Fit the classifier on the letters of ``data`` (a folder or file for :func:`fep_bullet.letters.load`,
    None for the default search, or loaded data)."""
    ds = data if isinstance(data, CharacterTrajectories) else load(data)
    return LetterClassifier.fit(ds, letters, canvas_config, letter_size, temperature)


def _positive_int(name: str, value: Any) -> int:
    """``value`` as an int; ConfigError naming ``name`` unless it is an integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}.")
    return int(value)


def run_chain(repertoire: Repertoire, letter: str, classifier: LetterClassifier, env: DrawingEnv, steps: int = 5,
              ambiguity: str = "tempered", T: int | None = None, plan: Planner = greedy_chain,
              workers: int = 1) -> tuple[ChainResult, np.ndarray]:
    """Reset ``env`` and chain ``steps`` primitives towards ``letter`` with ``plan`` (controllers.planning).

    Returns the :class:`controllers.chaining.ChainResult` and the commands (n, T, n_joints).  DataError for
    a letter the classifier does not know; ConfigError when the env's canvas is not the classifier's.
    ``workers`` > 1 tries each step's candidates in that many processes
    (:class:`fep_bullet.experiments.pool.ChainPool`, worlds ``chain_env(repertoire's config, classifier's
    canvas)``, as ``env`` must be), scored here in the same order: the same result, bit for bit."""
    e, c = env.canvas.config, classifier.canvas
    if e != c:
        raise ConfigError(f"the env's canvas ({e.size} px over {e.extent} m, stroke {e.stroke_width}) is not the "
                          f"classifier's ({c.size} px over {c.extent} m, stroke {c.stroke_width}).")
    steps = _positive_int("steps", steps)
    scorer = classifier.scorer(letter, ambiguity)
    T = repertoire_config(repertoire).search.steps if T is None else T
    A = repertoire.commands(_positive_int("T (control steps per primitive)", T))
    if A.shape[2] != env.n_joints:
        raise InputError(f"the repertoire's reservoir has {A.shape[2]} outputs but the arm has {env.n_joints} joints.")
    for k in range(A.shape[0]):
        env.check_commands(A[k])
    if _positive_int("workers", workers) == 1:
        env.reset()
        return plan(EnvWorld(env), A, scorer, steps, log_pref=scorer.log_pref), A
    with ChainPool(env, repertoire_config(repertoire), classifier.canvas, int(workers)) as pool:
        pool.reset()
        return plan(pool, A, scorer, steps, log_pref=scorer.log_pref), A


def summarise(result: ChainResult, letter: str, classifier: LetterClassifier, ambiguity: str, T: int) -> dict[str, Any]:
    """The JSON-ready summary of a chain (what :func:`chain_letter` returns)."""
    letters = classifier.letters
    j = int(np.argmax(result.q))
    t = classifier.index(letter)
    efe = result.efe

    def per_letter(values) -> dict[str, float]:
        return {a: float(v) for a, v in zip(letters, values)}

    c = classifier.canvas
    return {
        "letter": letter, "letters": list(letters), "hit": bool(j == t), "argmax": letters[j],
        "q": per_letter(result.q), "complexity": float(result.risk),
        "steps": int(efe.shape[0]), "n": int(efe.shape[1]), "T": int(T), "ks": [int(k) for k in result.ks],
        "efe_chosen": [float(efe[m, k]) for m, k in enumerate(result.ks)], "efe": efe.tolist(),
        "complexity_steps": [float(v) for v in result.risk_steps],
        "q_target_steps": [float(v) for v in result.q_steps[:, t]],
        "temperature": classifier.temperature, "temperature_source": classifier.info.get("temperature_source", ""),
        "ambiguity": ambiguity, "ambiguity_nats": per_letter(classifier.ambiguity(ambiguity)),
        "preferences": per_letter(classifier.preferences(letter)),
        "rewind_exact": bool(np.all(result.rewind_exact)), "ms_per_step": 1e3 * result.seconds_per_step,
        "canvas": {"size": c.size, "extent": float(c.extent), "stroke_width": c.stroke_width},
        "letter_size": classifier.letter_size, "metres_per_data_unit": classifier.scale,
    }


def chain_letter(repertoire: Repertoire, letter: str, classifier: LetterClassifier, env: DrawingEnv,
                 steps: int = 5, ambiguity: str = "tempered", T: int | None = None) -> dict[str, Any]:
    """:func:`run_chain` (greedy, one process) and :func:`summarise`'s record: ``ks``, ``efe`` (M x n, nats),
    ``q``, ``complexity`` (final KL(q || p), nats), ``hit`` and more.  ``ambiguity``: one of
    :data:`fep_bullet.classifier.AMBIGUITIES`; ``T`` defaults to the repertoire's ``search.steps``."""
    result, A = run_chain(repertoire, letter, classifier, env, steps, ambiguity, T)
    return summarise(result, letter, classifier, ambiguity, A.shape[1])


def verdict(image: np.ndarray, letter: str) -> dict[str, Any]:
    """What the judge (:mod:`fep_bullet.judge`, which never sees the planner's model) reads in a drawing:
    ``read_as`` (a letter or None), ``confidence`` and whether it is ``legible`` as ``letter``."""
    r = Judge.default().read(np.asarray(image, dtype=np.float64).reshape(-1))[0]
    return {"read_as": r.read_as, "confidence": float(r.confidence), "legible": bool(r.legible(letter))}


def drawing_quality(quality: DrawingQuality, image: np.ndarray, letter: str) -> dict[str, Any]:
    """The drawing-quality entries of a chain's summary (see :mod:`fep_bullet.quality`)."""
    d = quality.distance(image, letter)
    q = quality.to_quality(d, letter)
    return {"quality": q, "chamfer_px": d, "looks_like": quality.looks_like(q, letter),
            "quality_threshold": quality.threshold(letter)}


def executed(commands: np.ndarray, ks, durations=None) -> list[np.ndarray]:
    """The commands each executed action ran: ``commands[k]`` (n, T, n_joints), cut to its duration when
    ``durations`` are given."""
    if durations is None:
        return [commands[int(k)] for k in ks]
    return [commands[int(k)][:int(t)] for k, t in zip(ks, durations)]


def replay_chain(env: DrawingEnv, runs: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """Reset and execute the chain's actions again (:func:`executed`): each one's pen path ((t + 1, 2),
    canvas metres) and the final image (size, size)."""
    env.reset()
    done = [env.run(commands) for commands in runs]
    return [r.pen_path for r in done], done[-1].image if done else env.canvas.image.copy()


def render_gif(env: DrawingEnv, runs: list[np.ndarray], filt: np.ndarray, out: Path,
               every: int = 10, pixels: int = 320, ms_per_frame: int = 80) -> int:
    """Replay the chain's actions (:func:`executed`) from a reset into an animated GIF; returns the number of
    frames.  A frame every ``every`` control steps: the TinyRenderer view down the canvas normal of the canvas
    square, ``filt`` (the letter's filter, or its template's image) tinted red and the ink so far blue."""
    size = env.canvas.config.size
    up = max(1, pixels // size)
    pixels = up * size
    arm = env.arm
    view, proj = env.sim.camera(arm.pen_start, arm.canvas_normal, arm.canvas_v, env.canvas.config.extent / 2.0)
    # The camera looks down -normal; its right is -normal x v, against the canvas u when the image is mirrored.
    mirrored = float(np.dot(np.cross(-np.asarray(arm.canvas_normal, dtype=float), arm.canvas_v), arm.canvas_u)) < 0
    tint = np.kron(np.asarray(filt, dtype=float).reshape(size, size) / max(float(np.max(filt)), 1e-12),
                   np.ones((up, up)))[..., None]
    frames: list[Image.Image] = []

    def grab() -> None:
        rgb = env.sim.render(view, proj, pixels).astype(float)
        if mirrored:
            rgb = rgb[:, ::-1]
        rgb = rgb * (1 - 0.5 * tint) + np.array([230.0, 60.0, 60.0]) * 0.5 * tint
        ink = np.kron(env.canvas.image > 0.5, np.ones((up, up), dtype=bool))
        rgb[ink] = (25, 50, 240)
        frames.append(Image.fromarray(np.clip(rgb, 0, 255).astype(np.uint8)))

    env.reset()
    grab()
    for A in runs:
        for t0 in range(0, A.shape[0], every):
            env.run(A[t0:t0 + every])
            grab()
    palette = [f.convert("P", palette=Image.Palette.ADAPTIVE, colors=128) for f in frames]
    durations = [ms_per_frame] * (len(palette) - 1) + [1500]
    with fio.atomic_path(out) as tmp:
        palette[0].save(tmp, format="GIF", save_all=True, append_images=palette[1:], duration=durations, loop=0)
    return len(frames)


def _temperature(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        t = float(text)
    except ValueError:
        t = math.nan
    if not (math.isfinite(t) and t > 0):
        raise ConfigError(f"--temperature must be 'auto' or a positive number, got {text!r}.")
    return t


def _model(args: argparse.Namespace) -> str:
    """``--model``, with ``--classes`` or ``--classifier`` alone meaning the class model."""
    if args.model is None:
        return "classes" if args.classes is not None or args.classifier else DEFAULT_MODEL
    return args.model


def _cmd_chain(args: argparse.Namespace) -> int:
    model = _model(args)
    if model == "path" and (args.classes is not None or args.classifier):
        raise ConfigError("--classes and --classifier set the class model; they cannot be used with --model path.")
    for opt in ("steps", "workers", "beam_width", "exemplars"):
        if getattr(args, opt) is not None:
            _positive_int(f"--{opt.replace('_', '-')}", getattr(args, opt))
    positive(letter_size=args.letter_size)
    if model == "path":
        check_letter(args.letter)
        if args.planner == "greedy" and args.beam_width not in (None, 1):
            raise ConfigError("--planner greedy keeps one plan; leave --beam-width out or use --planner beam.")
        settings = PathSettings(width=1 if args.planner == "greedy" else args.beam_width or PathSettings.width,
                                max_steps=args.steps or PathSettings.max_steps,
                                exemplars=args.exemplars or PathSettings.exemplars)
    else:
        temperature = _temperature(args.temperature)
        plan = make_planner(args.planner or "greedy", args.beam_width)
    out = out_folder(args.out)  # made once the chain is drawn
    repertoire = load_repertoire(args.repertoire)
    cfg = repertoire_config(repertoire)
    if args.gui:  # checked here, before the data are read: a display must be there
        cfg = cfg.replace(sim={"gui": True})
    if model == "path":
        canvas, size = _canvas(args, cfg)
        data = load(args.data)
        with chain_env(cfg, canvas) as env:
            A = repertoire.commands(cfg.search.steps)
            for k in range(A.shape[0]):
                env.check_commands(A[k])
            trace = trace_letter(env, A, data, args.letter, size, settings)
            summary = trace_summary(trace, args.letter, settings)
            runs = executed(A, trace.result.ks, trace.result.durations)
            summary["repertoire"] = str(Path(args.repertoire).resolve())
            paths, image = replay_chain(env, runs)
            final = trace.result.images[-1] if len(trace.result.ks) else np.zeros(canvas.size ** 2)
            summary["replay_exact"] = bool(np.array_equal(image.reshape(-1), final))
            summary["canvas"] = {"size": canvas.size, "extent": float(canvas.extent),
                                 "stroke_width": canvas.stroke_width}
            summary["letter_size"] = float(size)
            summary.update(verdict(image, args.letter))
            stem = f"chain_{args.letter}"
            out.mkdir(parents=True, exist_ok=True)
            plot_trace(summary, trace.template, paths, image, canvas, out / f"{stem}.png")
            if args.gif:
                summary["gif_frames"] = render_gif(env, runs, rasterize(trace.template, canvas).reshape(-1),
                                                   out / f"{stem}.gif")
        fio.write_json(out / f"{stem}.json", summary)
        fio.save_npy(out / f"{stem}.npy", image)
        print(f"traced '{args.letter}' with {summary['steps']} actions of {A.shape[0]} primitives (k, steps) = "
              f"{list(zip(summary['ks'], summary['durations']))}: {100 * summary['written']:.0f}% of its template "
              f"written, G = {summary['efe_total']:.1f} nats, {summary['seconds']:.1f} s; the judge reads it as "
              f"{_read(summary)}; wrote {out}/{stem}.*")
        return 0
    steps = args.steps or 5
    if args.classifier:
        classifier = LetterClassifier.load(args.classifier)
        data = load(args.data)
    else:
        classes = args.classes or DEFAULT_CLASSES
        letters = check_letters(LETTERS if classes == "all" else args.letters)
        if args.letter not in letters:  # fail before the data are read
            check_letter(args.letter)
            raise DataError(f"letter {args.letter!r} is not one of the classifier's letters {' '.join(letters)}.")
        canvas, size = _canvas(args, cfg)
        data = load(args.data)
        if classes == "none":
            classifier = none_classifier(cfg, data, letters, steps, canvas, size, temperature)
        else:
            classifier = build_classifier(letters, data, canvas, size, temperature)
    classifier.index(args.letter)  # an unknown target fails before the arm is built
    with chain_env(cfg, classifier.canvas) as env:
        result, A = run_chain(repertoire, args.letter, classifier, env, steps, args.ambiguity, plan=plan,
                              workers=args.workers or 1)
        summary = summarise(result, args.letter, classifier, args.ambiguity, A.shape[1])
        if (args.planner or "greedy") != "greedy":
            summary["planner"] = {"name": args.planner, "beam_width": plan.keywords["width"]}
        summary["repertoire"] = str(Path(args.repertoire).resolve())
        runs = executed(A, result.ks)
        paths, image = replay_chain(env, runs)
        summary["replay_exact"] = bool(np.array_equal(image.reshape(-1), result.images[-1]))
        out.mkdir(parents=True, exist_ok=True)
        stem = f"chain_{args.letter}"
        plot_chain(classifier, summary, paths, image, out / f"{stem}.png")
        if args.gif:
            filt = classifier.means[classifier.index(args.letter)]
            summary["gif_frames"] = render_gif(env, runs, filt, out / f"{stem}.gif")
        # Judged after the chain, never seen by it: the scribbles reuse the env once the chain is done.
        quality = build_quality(cfg, env, data, [args.letter], steps, classifier.canvas, classifier.letter_size)
        summary.update(drawing_quality(quality, image, args.letter))
        summary.update(verdict(image, args.letter))
        summary["classes"] = "file" if args.classifier else args.classes or DEFAULT_CLASSES
    fio.write_json(out / f"{stem}.json", summary)
    fio.save_npy(out / f"{stem}.npy", image)
    q = summary["q"][args.letter]
    print(f"chained {summary['steps']} of {summary['n']} primitives towards '{args.letter}': k = {summary['ks']}, "
          f"q('{args.letter}') = {q:.3f}, argmax '{summary['argmax']}' ({'hit' if summary['hit'] else 'miss'}), "
          f"complexity {summary['complexity']:.3f} nats, drawing quality {summary['quality']:.2f} ("
          f"{'looks like' if summary['looks_like'] else 'does not look like'} '{args.letter}': threshold "
          f"{summary['quality_threshold']:.2f}), {summary['ms_per_step']:.0f} ms per step; the judge reads it as "
          f"{_read(summary)}; wrote {out}/{stem}.*")
    return 0


def _read(summary: dict[str, Any]) -> str:
    """The judge's verdict in words."""
    said = f"'{summary['read_as']}'" if summary["read_as"] else "no letter"
    return f"{said} (confidence {summary['confidence']:.2f}: {'legible' if summary['legible'] else 'not legible'} " \
           f"as '{summary['letter']}')"


def _canvas(args: argparse.Namespace, cfg) -> tuple[CanvasConfig, float]:
    """The chaining canvas, the repertoire's own unless an option overrides a setting of it, and the median
    letter size on it (m): ``--letter-size``, else :func:`fep_bullet.world.letter_size` of the canvas."""
    chosen = {"size": args.canvas_size, "extent": args.extent, "stroke_width": args.stroke_width}
    try:
        canvas = dataclasses.replace(chain_canvas(cfg), **{k: v for k, v in chosen.items() if v is not None})
    except PARAMETER_ERRORS as exc:
        raise ConfigError(str(exc)) from None
    return canvas, letter_size(canvas) if args.letter_size is None else float(args.letter_size)


def register(sub) -> None:
    """Add the ``chain`` subcommand to an argparse sub-parser collection."""
    p = sub.add_parser("chain", help="chain primitives to draw a letter by expected free energy (paper section III)")
    p.add_argument("--repertoire", required=True, help="repertoire.npz from `learn` (or its run folder)")
    p.add_argument("--letter", required=True, help="target letter, one of --letters")
    p.add_argument("--model", choices=MODELS, default=None,
                   help="the agent's generative model: 'path' (default): preferences over where the pen goes, along "
                        "a human sample of the letter, each primitive run for a duration the planner chooses; "
                        "'classes': preferences over letter classes, whole primitives (the paper's; see --classes)")
    p.add_argument("--steps", type=int, default=None,
                   help="--model path: the most actions (default 30; the planner stops when the letter is written); "
                        "--model classes: M, primitives to chain (default 5)")
    p.add_argument("--exemplars", type=int, default=None,
                   help=f"--model path: the letter's samples tried in turn, most typical first, until one is written "
                        f"(default {PathSettings.exemplars})")
    p.add_argument("--letters", nargs="+", default=list(DEFAULT_LETTERS), metavar="L",
                   help="--model classes: letter set of the classifier (default c h l s r; 'l' stands in for 'i')")
    p.add_argument("--classes", choices=CLASS_SETS, default=None,
                   help="hidden states of the class model (implies --model classes): 'none' (its default): the "
                        "--letters and a 'none of these' state (the blank canvas and random chains); 'paper': the "
                        "--letters only, as in the paper; 'all': the 20 letters of the data set")
    p.add_argument("--data", default=None, help="Character Trajectories folder or file (default: $FEP_BULLET_DATA "
                                                "or the cache)")
    p.add_argument("--temperature", default="auto",
                   help="posterior temperature, or 'auto' (default): minimise the test-split NLL")
    p.add_argument("--ambiguity", choices=AMBIGUITIES, default="tempered",
                   help="ambiguity term: entropy/temperature (default), raw entropy, or none")
    p.add_argument("--letter-size", type=float, default=None,
                   help="median letter size on the canvas, m (default 0.35 x the canvas side: 0.7 on the default arm)")
    p.add_argument("--canvas-size", type=int, default=None, help="chaining canvas, pixels (default: the run's, 64)")
    p.add_argument("--extent", type=float, default=None,
                   help="chaining canvas side, m (default: the run's canvas, 2.0 on the default arm)")
    p.add_argument("--stroke-width", type=int, default=None, help="stroke width, pixels (default: the run's, 1)")
    p.add_argument("--classifier", default=None,
                   help="a saved classifier .npz to use instead of building one (then --letters, --classes, "
                        "--temperature and the canvas options are those of the file)")
    p.add_argument("--planner", choices=PLANNERS, default=None,
                   help="greedy (one plan) or beam search (--beam-width plans); default: greedy for --model classes "
                        "(the paper's), beam for --model path")
    p.add_argument("--beam-width", type=int, default=None, metavar="B",
                   help=f"plans kept by the beam (default {PathSettings.width} for --model path, 3 for --model classes)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes that try each step's candidates, each with its own pybullet world; the chain "
                        "is the same bit for bit (default 1: starting workers costs more than one short chain)")
    p.add_argument("--gif", action="store_true", help="also write an animation of the arm drawing")
    p.add_argument("--gui", action="store_true", help="watch the arm draw in pybullet's window (needs a display)")
    p.add_argument("--out", required=True, help="folder to write chain_<letter>.json/.png (created if needed)")
    p.set_defaults(func=_cmd_chain)
