"""Training the judge: the drawings it learns from, the network's fit, and the reject threshold.

:func:`training_images` draws, from one seeded Generator:

- for every TRAIN-split letter of the data set, :data:`VARIANTS` legible variants
  (:func:`fep_bullet.judge.drawings.vary`), labelled with the letter;
- labelled :data:`~fep_bullet.judge.model.NONE`: for every TRAIN letter one each of ``tiny``, ``partial``,
  ``cut`` and ``overlaid`` (half of them with another letter), and :data:`RANDOM_CHAINS` random chains,
  :data:`RETRACED` retraced strokes and :data:`BLOBS` blobs; plus :data:`ARM_SCRIBBLES` random chains of
  1-8 random primitives on the 2-DoF arm (:func:`fep_bullet.experiments.drawing.scribble_images`) and the
  blank canvas.

:func:`fit` trains scikit-learn's ``MLPClassifier`` (one hidden layer of :data:`HIDDEN` ReLU units, Adam,
:data:`EPOCHS` epochs) on :func:`fep_bullet.judge.model.features`, seeded from the Generator, then picks the
reject threshold that agrees best with the ``tune`` split of the labelled drawings
(:mod:`fep_bullet.judge.labelled`); the ``holdout`` split is never used.  Only training needs scikit-learn
(``pip install 'fep-bullet[judge-train]'``); reading drawings needs numpy alone.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..canvas import Canvas
from ..classifier import CHAIN_CANVAS, letter_scale, place_letter
from ..errors import ConfigError
from ..letters import LETTERS, CharacterTrajectories
from . import drawings as dr
from .labelled import LabelledSet, agreement
from .model import CLASSES, Judge, features

__all__ = ["ARM_SCRIBBLES", "BLOBS", "EPOCHS", "HIDDEN", "RANDOM_CHAINS", "RETRACED", "THRESHOLDS", "VARIANTS",
           "best_threshold", "fit", "training_images"]

VARIANTS = 16
RANDOM_CHAINS = 3000
RETRACED = 2000
BLOBS = 1500
ARM_SCRIBBLES = 800
HIDDEN = 128
EPOCHS = 40
#: The reject thresholds tried on the tune split.
THRESHOLDS = tuple(np.round(np.arange(0.30, 0.96, 0.05), 2))

_NONE = len(LETTERS)


def _arm_scribbles(count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` random chains of 1-8 random primitives on the default arm, (count, 4096)."""
    from ..config import RunConfig
    from ..experiments.common import chain_env
    from ..experiments.drawing import scribble_images

    cfg = RunConfig()
    out = []
    with chain_env(cfg, CHAIN_CANVAS) as env:
        for steps, n in enumerate(np.array_split(np.arange(count), 8), start=1):
            if n.size:
                out.append(scribble_images(cfg, env, steps, int(n.size), rng)[0])
    return np.concatenate(out) if out else np.zeros((0, CHAIN_CANVAS.size ** 2))


def training_images(data: CharacterTrajectories, rng: np.random.Generator, variants: int = VARIANTS,
                    random_chains: int = RANDOM_CHAINS, blobs: int = BLOBS,
                    arm_scribbles: int = ARM_SCRIBBLES) -> tuple[np.ndarray, np.ndarray]:
    """Images (N, 4096) in {0, 1} and class indices (N,) into :data:`~fep_bullet.judge.model.CLASSES` (the
    module docstring says which).  The letters' scale is :func:`fep_bullet.classifier.letter_scale` of all of
    ``data``; ``ConfigError`` if ``data`` has no TRAIN split."""
    train = [s for s in data if s.split == "train"]
    if not train:
        raise ConfigError(f"the data from {data.source} has no train split; the judge learns from it.")
    scale = letter_scale(data)
    paths = [place_letter(s.path, scale) for s in train]
    labels = [LETTERS.index(s.letter) for s in train]
    canvas = Canvas(CHAIN_CANVAS)
    images, classes = [], []

    def add(pieces, k: int) -> None:
        images.append(dr.render(pieces, canvas))
        classes.append(k)

    for p, k in zip(paths, labels):
        for _ in range(variants):
            add(dr.vary(p, rng), k)
    for i, p in enumerate(paths):
        add(dr.tiny(p, rng), _NONE)
        add(dr.partial(p, rng), _NONE)
        add(dr.cut(p, rng), _NONE)
        other = paths[int(rng.integers(len(paths)))] if i % 2 else None
        add(dr.overlaid(p, rng, other), _NONE)
    for _ in range(random_chains):
        add(dr.random_chain(rng), _NONE)
    for _ in range(RETRACED):
        add(dr.retraced(rng), _NONE)
    for _ in range(blobs):
        add(dr.blob(rng), _NONE)
    X = np.array(images, dtype=np.float64)
    y = np.array(classes, dtype=np.int64)
    if arm_scribbles:
        arm = _arm_scribbles(arm_scribbles, rng)
        X = np.concatenate([X, np.zeros((1, X.shape[1])), arm])
        y = np.concatenate([y, np.full(arm.shape[0] + 1, _NONE, dtype=np.int64)])
    return X, y


def _mlp(seed: int, hidden: int, epochs: int):
    try:
        from sklearn.neural_network import MLPClassifier
    except ImportError:
        raise ConfigError("training the judge needs scikit-learn: pip install 'fep-bullet[judge-train]'.") from None
    return MLPClassifier(hidden_layer_sizes=(hidden,), activation="relu", solver="adam", alpha=1e-3,
                         batch_size=256, learning_rate_init=1e-3, max_iter=epochs, tol=0.0,
                         n_iter_no_change=epochs + 1, shuffle=True, random_state=seed)


def best_threshold(judge: Judge, tune: LabelledSet) -> tuple[float, float]:
    """The threshold of :data:`THRESHOLDS` with the best overall agreement on ``tune`` (ties: the lowest), and
    that agreement."""
    best, best_share = THRESHOLDS[0], -1.0
    for t in THRESHOLDS:
        judge.threshold = float(t)
        share = agreement(judge, tune)["overall"]["share"]
        if share > best_share:
            best, best_share = float(t), share
    judge.threshold = best
    return best, best_share


def fit(data: CharacterTrajectories, rng: np.random.Generator, tune: LabelledSet | None = None,
        variants: int = VARIANTS, random_chains: int = RANDOM_CHAINS, blobs: int = BLOBS,
        arm_scribbles: int = ARM_SCRIBBLES, hidden: int = HIDDEN, epochs: int = EPOCHS) -> Judge:
    """Train a judge from ``data``'s TRAIN split and the drawings of :func:`training_images`, all drawn from
    ``rng``; its threshold is chosen on ``tune`` (default: the shipped set's tune split)."""
    X_img, y = training_images(data, rng, variants, random_chains, blobs, arm_scribbles)
    X, _ = features(X_img)
    mean = X.mean(axis=0)
    scale = X.std(axis=0)
    scale[scale < 1e-6] = 1.0
    mlp = _mlp(int(rng.integers(0, 2 ** 31 - 1)), hidden, epochs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # max_iter reached: the epochs are fixed on purpose
        mlp.fit((X - mean) / scale, y)
    if list(mlp.classes_) != list(range(len(CLASSES))):
        raise ConfigError("the judge's training drawings lack some class; the data set needs every letter.")
    import sklearn

    judge = Judge(mean, scale, mlp.coefs_[0], mlp.intercepts_[0], mlp.coefs_[1], mlp.intercepts_[1], 0.5,
                  {"train_letters": sum(s.split == "train" for s in data), "train_drawings": int(y.size),
                   "train_accuracy": float(mlp.score((X - mean) / scale, y)), "hidden": hidden, "epochs": epochs,
                   "sklearn_version": sklearn.__version__})
    # The shipped weights are float32: choose the threshold with what will be shipped.
    judge = Judge(**{k: getattr(judge, k).astype(np.float32) for k in ("mean", "scale", "w1", "b1", "w2", "b2")},
                  threshold=0.5, info=judge.info)
    tune = LabelledSet.load().select("tune") if tune is None else tune
    threshold, share = best_threshold(judge, tune)
    judge.info.update(tune_agreement=share, tune_drawings=len(tune))
    return judge
