"""``fep-bullet chain``: draw a letter by chaining learned primitives (paper section III).

The arm of the repertoire's run (same URDF, simulation and maximum joint
speed) draws on the chaining canvas (:data:`fep_bullet.classifier.CHAIN_CANVAS`:
64 x 64 pixels over 4 m).  At each of ``M`` steps every primitive is tried
from the current arm and canvas state, the world is rewound (pybullet's
``saveState``/``restoreState`` behind :meth:`DrawingEnv.snapshot`), and the
primitive of lowest expected free energy is executed
(:func:`controllers.chaining.greedy_chain`).  The arm state carries over
between primitives, the reservoir restarts from ``x_k``, and the canvas
accumulates (docs/FAITHFULNESS.md row 16).  ``T`` (steps per primitive) is the
repertoire's ``search.steps``.

Outputs in ``--out``: ``chain_<letter>.json`` (chosen primitives, the EFE of
every candidate at every step, the final posterior, complexity and whether
its argmax is the target, the temperature, and the drawing quality of
:mod:`fep_bullet.quality`, computed after the chain and never seen by it), ``chain_<letter>.png`` (paper's
fig. 8: the letter's filter beside the drawing, each primitive's pen path in
its own colour, dots at the boundaries) and, with ``--gif``,
``chain_<letter>.gif`` (the arm drawing, rendered by pybullet's TinyRenderer
in DIRECT mode).

``--classes`` chooses the hidden states of the planner's model: ``none``
(default: the ``--letters`` and a "none of these letters" state, see
:func:`fep_bullet.experiments.drawing.none_classifier`), ``paper`` (the
``--letters`` only, the paper's model) or ``all`` (the 20 letters of the data
set).  The default was chosen by drawing quality on the paper's letters, by
the criterion written in docs/results-drawing.md before the runs.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from controllers.chaining import ChainResult, greedy_chain
from controllers.repertoire import Repertoire, RepertoireFileError

from .. import io as fio
from ..canvas import CanvasConfig
from ..classifier import (AMBIGUITIES, CHAIN_CANVAS, DEFAULT_LETTER_SIZE, DEFAULT_LETTERS, LetterClassifier,
                          check_letters)
from ..config import RunConfig, from_dict
from ..env import DrawingEnv, EnvSnapshot
from ..errors import PARAMETER_ERRORS, ConfigError, DataError, InputError, RepertoireError
from ..letters import LETTERS, CharacterTrajectories, load
from ..quality import DrawingQuality
from .drawing import build_quality, none_classifier
from .world import make_env

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Hidden-state sets of ``--classes``: the classifier's letters ('paper': ``--letters``), all 20, or the
#: letters and a "none of these" state (:func:`fep_bullet.experiments.drawing.none_classifier`).
CLASS_SETS: tuple[str, ...] = ("paper", "all", "none")

#: The default of ``--classes``, chosen by drawing quality with the criterion of docs/results-drawing.md.
DEFAULT_CLASSES = "none"

__all__ = ["CLASS_SETS", "DEFAULT_CLASSES", "EnvWorld", "build_classifier", "chain_env", "chain_letter", "drawing_quality", "load_repertoire", "plot_chain",
           "register", "render_gif", "replay_chain", "repertoire_config", "run_chain"]


class EnvWorld:
    """A :class:`DrawingEnv` seen through the :class:`controllers.chaining.ChainWorld` protocol.

    ``run`` continues from the current state (no reset) and returns the
    flattened canvas, shape (size * size,).  Call ``env.reset()`` once before
    a chain.
    """

    def __init__(self, env: DrawingEnv) -> None:
        self.env = env

    def snapshot(self) -> EnvSnapshot:
        return self.env.snapshot()

    def restore(self, snap: EnvSnapshot) -> None:
        self.env.restore(snap)

    def release(self, snap: EnvSnapshot) -> None:
        self.env.release(snap)

    def run(self, commands: np.ndarray) -> np.ndarray:
        return self.env.run(commands).image.reshape(-1)


# --------------------------------------------------------------------------
# Building the pieces
# --------------------------------------------------------------------------


def load_repertoire(path: str | Path) -> Repertoire:
    """Read a repertoire file (or ``DIR/repertoire.npz`` when given a folder).

    Raises
    ------
    RepertoireError
        If the file is missing or damaged.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "repertoire.npz"
    try:
        return Repertoire.load(path)
    except RepertoireFileError as exc:
        raise RepertoireError(str(exc)) from None


def repertoire_config(repertoire: Repertoire) -> RunConfig:
    """The run configuration stored in a repertoire (the defaults when it stores none).

    Raises
    ------
    ConfigError
        If the stored TOML is invalid.
    """
    text = repertoire.config_toml
    if not text.strip():
        return RunConfig()
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"the repertoire's stored configuration is not valid TOML ({exc}).") from None
    return from_dict(raw, "the repertoire's configuration")


def chain_env(cfg: RunConfig, canvas: CanvasConfig = CHAIN_CANVAS) -> DrawingEnv:
    """The world of a run (arm, simulation, maximum joint speed) with the chaining canvas."""
    c = {"size": canvas.size, "extent": float(canvas.extent), "stroke_width": canvas.stroke_width}
    try:
        cfg = cfg.replace(canvas=c)
    except PARAMETER_ERRORS as exc:
        raise ConfigError(str(exc)) from None
    return make_env(cfg)


def build_classifier(letters: tuple[str, ...] | list[str] = DEFAULT_LETTERS,
                     data: str | Path | CharacterTrajectories | None = None,
                     canvas_config: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE,
                     temperature: float | str = "auto") -> LetterClassifier:
    """Load the letters (``data``: a folder/file for :func:`fep_bullet.letters.load`, None for the
    default search, or loaded data) and fit the classifier.  Nothing is cached.

    Returns
    -------
    LetterClassifier
    """
    ds = data if isinstance(data, CharacterTrajectories) else load(data)
    return LetterClassifier.fit(ds, letters, canvas_config, letter_size, temperature)


def _same_canvas(a: CanvasConfig, b: CanvasConfig) -> bool:
    return a.size == b.size and float(a.extent) == float(b.extent) and a.stroke_width == b.stroke_width


def _commands(repertoire: Repertoire, env: DrawingEnv, T: int | None) -> tuple[np.ndarray, int]:
    if T is None:
        T = repertoire_config(repertoire).search.steps
    if isinstance(T, bool) or not isinstance(T, (int, np.integer)) or T < 1:
        raise ConfigError(f"T (control steps per primitive) must be an integer >= 1, got {T!r}.")
    A = repertoire.commands(int(T))
    if A.shape[2] != env.n_joints:
        raise InputError(f"the repertoire's reservoir has {A.shape[2]} outputs but the arm has "
                         f"{env.n_joints} joints.")
    for k in range(A.shape[0]):
        env.check_commands(A[k])
    return A, int(T)


# --------------------------------------------------------------------------
# Chaining
# --------------------------------------------------------------------------


def run_chain(repertoire: Repertoire, letter: str, classifier: LetterClassifier, env: DrawingEnv,
              steps: int = 5, ambiguity: str = "tempered", T: int | None = None, high: float = 0.96,
              low: float = 0.01) -> tuple[ChainResult, np.ndarray]:
    """Reset ``env`` and chain ``steps`` primitives towards ``letter``.

    Returns
    -------
    tuple
        The :class:`controllers.chaining.ChainResult` and the commands of all
        primitives, shape (n, T, n_joints).

    Raises
    ------
    DataError
        If ``letter`` is not one of the classifier's letters.
    ConfigError
        If the env's canvas is not the classifier's, or a setting is invalid.
    """
    if not _same_canvas(env.canvas.config, classifier.canvas):
        e, c = env.canvas.config, classifier.canvas
        raise ConfigError(f"the env's canvas ({e.size} px over {e.extent} m, stroke {e.stroke_width}) is not the "
                          f"classifier's ({c.size} px over {c.extent} m, stroke {c.stroke_width}).")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ConfigError(f"steps must be an integer >= 1, got {steps!r}.")
    scorer = classifier.scorer(letter, ambiguity, high, low)
    A, _ = _commands(repertoire, env, T)
    env.reset()
    result = greedy_chain(EnvWorld(env), A, scorer, int(steps), log_pref=scorer.log_pref)
    return result, A


def summarise(result: ChainResult, letter: str, classifier: LetterClassifier, ambiguity: str,
              T: int, high: float = 0.96, low: float = 0.01) -> dict[str, Any]:
    """The JSON-ready summary of a chain (what :func:`chain_letter` returns)."""
    letters = classifier.letters
    j = int(np.argmax(result.q))
    t = classifier.index(letter)
    efe = result.efe
    return {
        "letter": letter,
        "letters": list(letters),
        "hit": bool(j == t),
        "argmax": letters[j],
        "q": {a: float(v) for a, v in zip(letters, result.q)},
        "complexity": float(result.complexity),
        "steps": int(efe.shape[0]),
        "n": int(efe.shape[1]),
        "T": int(T),
        "ks": [int(k) for k in result.ks],
        "efe_chosen": [float(efe[m, k]) for m, k in enumerate(result.ks)],
        "efe": efe.tolist(),
        "complexity_steps": [float(v) for v in result.complexity_steps],
        "q_target_steps": [float(v) for v in result.q_steps[:, t]],
        "temperature": classifier.temperature,
        "temperature_source": classifier.info.get("temperature_source", ""),
        "ambiguity": ambiguity,
        "ambiguity_nats": {a: float(v) for a, v in zip(letters, classifier.ambiguity(ambiguity))},
        "preferences": {a: float(v) for a, v in zip(letters, classifier.preferences(letter, high, low))},
        "rewind_exact": bool(np.all(result.rewind_exact)),
        "ms_per_step": 1e3 * result.seconds_per_step,
        "canvas": {"size": classifier.canvas.size, "extent": float(classifier.canvas.extent),
                   "stroke_width": classifier.canvas.stroke_width},
        "letter_size": classifier.letter_size,
        "metres_per_data_unit": classifier.scale,
    }


def chain_letter(repertoire: Repertoire, letter: str, classifier: LetterClassifier, env: DrawingEnv,
                 steps: int = 5, ambiguity: str = "tempered", T: int | None = None) -> dict[str, Any]:
    """Chain ``steps`` primitives of ``repertoire`` to draw ``letter`` and summarise the outcome.

    Parameters
    ----------
    repertoire : Repertoire
    letter : str
        The target, one of ``classifier.letters``.
    classifier : LetterClassifier
        Its canvas must be ``env``'s canvas.
    env : DrawingEnv
        Reset here, once, before the chain (e.g. from :func:`chain_env`).
    steps : int
        ``M`` (>= 1).
    ambiguity : str
        One of :data:`fep_bullet.classifier.AMBIGUITIES`.
    T : int, optional
        Control steps per primitive; default the repertoire's ``search.steps``.

    Returns
    -------
    dict
        JSON-ready: ``ks``, ``efe`` (M x n, nats), ``q`` ({letter: prob}),
        ``complexity`` (final ``KL(q || p)``, nats), ``hit`` (argmax q is the
        target), ``temperature`` and more (see :func:`summarise`).
    """
    result, A = run_chain(repertoire, letter, classifier, env, steps, ambiguity, T)
    return summarise(result, letter, classifier, ambiguity, A.shape[1])


def drawing_quality(quality: DrawingQuality, image: np.ndarray, letter: str) -> dict[str, Any]:
    """The drawing-quality entries of a chain's summary (see :mod:`fep_bullet.quality`)."""
    d = quality.distance(image, letter)
    q = quality.to_quality(d, letter)
    return {"quality": q, "chamfer_px": d, "looks_like": quality.looks_like(q, letter),
            "quality_threshold": quality.threshold(letter)}


def replay_chain(env: DrawingEnv, commands: np.ndarray, ks: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Reset and execute the chosen primitives again, for their pen paths.

    Returns
    -------
    tuple
        The pen path of each primitive (each (T + 1, 2), canvas metres) and
        the final image (size, size).
    """
    env.reset()
    paths = []
    image = env.canvas.image.copy()
    for k in ks:
        r = env.run(commands[int(k)])
        paths.append(r.pen_path)
        image = r.image
    return paths, image


# --------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------


def plot_chain(classifier: LetterClassifier, summary: dict[str, Any], paths: list[np.ndarray],
               image: np.ndarray, out: Path) -> None:
    """Paper's fig. 8: the target's filter, the chained drawing, and the posterior."""
    from ..plots import _pyplot, save_figure

    plt = _pyplot()
    letter = summary["letter"]
    c = classifier.canvas
    half = c.extent / 2.0
    ext = (-half, half, -half, half)
    f = classifier.means[classifier.index(letter)].reshape(c.size, c.size)
    fig, axes = plt.subplots(1, 3, figsize=(11.5, 4.0), gridspec_kw={"width_ratios": [1, 1, 0.9]})
    ax = axes[0]
    ax.imshow(f, cmap="gray_r", vmin=0, vmax=max(f.max(), 1e-12), extent=ext, interpolation="nearest")
    ax.set_title(f"filter of '{letter}' (mean train image)", fontsize=9)
    ax = axes[1]
    rgb = np.ones((c.size, c.size, 3))
    fn = f / max(f.max(), 1e-12)
    rgb[..., 1] -= 0.35 * fn
    rgb[..., 2] -= 0.35 * fn
    ink = np.asarray(image).reshape(c.size, c.size) > 0.5
    rgb[ink] = (0.72, 0.72, 0.72)
    ax.imshow(rgb, extent=ext, interpolation="nearest")
    colours = plt.get_cmap("tab10")
    for m, (p, k) in enumerate(zip(paths, summary["ks"])):
        ax.plot(p[:, 0], p[:, 1], color=colours(m % 10), lw=1.8, label=f"{m + 1}: k={k}")
        ax.plot(p[0, 0], p[0, 1], "o", color="black", ms=3.5, zorder=5)
    if paths:
        ax.plot(paths[-1][-1, 0], paths[-1][-1, 1], "o", color="black", ms=3.5, zorder=5)
        ax.plot(0.0, 0.0, "s", color="black", ms=5, zorder=6)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.legend(fontsize=6, loc="lower right", framealpha=0.7)
    ax.set_title(f"{summary['steps']} primitives (pen paths; grey: drawn pixels)", fontsize=9)
    for a in axes[:2]:
        a.set_xlabel("u (m)", fontsize=8)
        a.set_ylabel("v (m)", fontsize=8)
        a.tick_params(labelsize=7)
    ax = axes[2]
    letters = summary["letters"]
    x = np.arange(len(letters))
    ax.bar(x, [summary["q"][a] for a in letters],
           color=["tab:green" if a == letter else "tab:gray" for a in letters])
    ax.plot(x, [summary["preferences"][a] for a in letters], "_", color="black", ms=18, mew=2, label="p(σ)")
    ax.set_xticks(x, letters)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("q(σ | o)")
    ax.legend(fontsize=7)
    ax.set_title(f"argmax '{summary['argmax']}' ({'hit' if summary['hit'] else 'miss'}), "
                 f"KL(q||p) = {summary['complexity']:.2f} nats", fontsize=9)
    fig.suptitle(f"Chaining towards '{letter}': k = {summary['ks']}, temperature {summary['temperature']:.3g}, "
                 f"ambiguity {summary['ambiguity']}", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out)


def render_gif(env: DrawingEnv, commands: np.ndarray, ks: np.ndarray, filt: np.ndarray, out: Path,
               every: int = 10, pixels: int = 320, ms_per_frame: int = 80) -> int:
    """Replay the chain from a reset and write an animated GIF of the arm drawing.

    Each frame is the TinyRenderer view of the arm, looking down the canvas
    normal at exactly the canvas square, with the letter's filter tinted red
    and the ink drawn so far in blue.  One frame every ``every`` control steps.

    Returns
    -------
    int
        Number of frames written.
    """
    from PIL import Image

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
    for k in ks:
        A = commands[int(k)]
        for t0 in range(0, A.shape[0], every):
            env.run(A[t0:t0 + every])
            grab()
    palette = [f.convert("P", palette=Image.Palette.ADAPTIVE, colors=128) for f in frames]
    durations = [ms_per_frame] * (len(palette) - 1) + [1500]
    with fio.atomic_path(out) as tmp:
        palette[0].save(tmp, format="GIF", save_all=True, append_images=palette[1:], duration=durations, loop=0)
    return len(frames)


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------


def _temperature(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        t = float(text)
    except ValueError:
        raise ConfigError(f"--temperature must be 'auto' or a positive number, got {text!r}.") from None
    if not (math.isfinite(t) and t > 0):
        raise ConfigError(f"--temperature must be 'auto' or a positive number, got {text!r}.")
    return t


def _cmd_chain(args: argparse.Namespace) -> int:
    temperature = _temperature(args.temperature)
    if args.steps < 1:
        raise ConfigError(f"--steps must be an integer >= 1, got {args.steps}.")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder.")
    repertoire = load_repertoire(args.repertoire)
    cfg = repertoire_config(repertoire)
    if args.classifier:
        classifier = LetterClassifier.load(args.classifier)
        data = load(args.data)
    else:
        letters = check_letters(LETTERS if args.classes == "all" else args.letters)
        if args.letter not in letters:  # fail before the data are read
            if args.letter not in LETTERS:
                raise DataError(f"unknown letter {args.letter!r}; the data set has: {' '.join(LETTERS)}.")
            raise DataError(f"letter {args.letter!r} is not one of the classifier's letters {' '.join(letters)}.")
        try:
            canvas = CanvasConfig(size=args.canvas_size, extent=args.extent, stroke_width=args.stroke_width)
        except PARAMETER_ERRORS as exc:
            raise ConfigError(str(exc)) from None
        data = load(args.data)
        if args.classes == "none":
            classifier = none_classifier(cfg, data, letters, args.steps, canvas, args.letter_size, temperature)
        else:
            classifier = build_classifier(letters, data, canvas, args.letter_size, temperature)
    classifier.index(args.letter)  # an unknown target fails before the arm is built
    env = chain_env(cfg, classifier.canvas)
    try:
        result, A = run_chain(repertoire, args.letter, classifier, env, args.steps, args.ambiguity)
        summary = summarise(result, args.letter, classifier, args.ambiguity, A.shape[1])
        summary["repertoire"] = str(Path(args.repertoire).resolve())
        paths, image = replay_chain(env, A, result.ks)
        summary["replay_exact"] = bool(np.array_equal(image.reshape(-1), result.images[-1]))
        out.mkdir(parents=True, exist_ok=True)
        stem = f"chain_{args.letter}"
        plot_chain(classifier, summary, paths, image, out / f"{stem}.png")
        if args.gif:
            filt = classifier.means[classifier.index(args.letter)]
            summary["gif_frames"] = render_gif(env, A, result.ks, filt, out / f"{stem}.gif")
        # Judged after the chain, never seen by it: the scribbles reuse the env once the chain is done.
        quality = build_quality(cfg, env, data, [args.letter], args.steps, classifier.canvas, classifier.letter_size)
        summary.update(drawing_quality(quality, image, args.letter))
        summary["classes"] = "file" if args.classifier else args.classes
    finally:
        env.close()
    fio.write_json(out / f"{stem}.json", summary)
    q = summary["q"][args.letter]
    print(f"chained {summary['steps']} of {summary['n']} primitives towards '{args.letter}': k = {summary['ks']}, "
          f"q('{args.letter}') = {q:.3f}, argmax '{summary['argmax']}' ({'hit' if summary['hit'] else 'miss'}), "
          f"complexity {summary['complexity']:.3f} nats, drawing quality {summary['quality']:.2f} ("
          f"{'looks like' if summary['looks_like'] else 'does not look like'} '{args.letter}': threshold "
          f"{summary['quality_threshold']:.2f}), {summary['ms_per_step']:.0f} ms per step; wrote "
          f"{out}/{stem}.*")
    return 0


def register(sub) -> None:
    """Add the ``chain`` subcommand to an argparse sub-parser collection."""
    p = sub.add_parser("chain", help="chain primitives to draw a letter by expected free energy (paper section III)")
    p.add_argument("--repertoire", required=True, help="repertoire.npz from `learn` (or its run folder)")
    p.add_argument("--letter", required=True, help="target letter, one of --letters")
    p.add_argument("--steps", type=int, default=5, help="M, primitives to chain (default 5)")
    p.add_argument("--letters", nargs="+", default=list(DEFAULT_LETTERS), metavar="L",
                   help="letter set of the classifier (default c h l s r; 'l' stands in for 'i')")
    p.add_argument("--classes", choices=CLASS_SETS, default=DEFAULT_CLASSES,
                   help="hidden states of the planner's model: 'none' (default): the --letters and a 'none of "
                        "these' state (the blank canvas and random chains); 'paper': the --letters only, as in the "
                        "paper; 'all': the 20 letters of the data set")
    p.add_argument("--data", default=None, help="Character Trajectories folder or file (default: $FEP_BULLET_DATA "
                                                "or the cache)")
    p.add_argument("--temperature", default="auto",
                   help="posterior temperature, or 'auto' (default): minimise the test-split NLL")
    p.add_argument("--ambiguity", choices=AMBIGUITIES, default="tempered",
                   help="ambiguity term: entropy/temperature (default), raw entropy, or none")
    p.add_argument("--letter-size", type=float, default=DEFAULT_LETTER_SIZE,
                   help="median letter size on the canvas, m (default 0.7)")
    p.add_argument("--canvas-size", type=int, default=CHAIN_CANVAS.size, help="chaining canvas, pixels (default 64)")
    p.add_argument("--extent", type=float, default=CHAIN_CANVAS.extent, help="chaining canvas side, m (default 4.0)")
    p.add_argument("--stroke-width", type=int, default=CHAIN_CANVAS.stroke_width, help="pixels (default 1)")
    p.add_argument("--classifier", default=None,
                   help="a saved classifier .npz to use instead of building one (then --letters, --classes, "
                        "--temperature and the canvas options are those of the file)")
    p.add_argument("--gif", action="store_true", help="also write an animation of the arm drawing")
    p.add_argument("--out", required=True, help="folder to write chain_<letter>.json/.png (created if needed)")
    p.set_defaults(func=_cmd_chain)
