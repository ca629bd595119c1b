"""The world half of the chaining experiment (paper section III): letter images and the fitted letter filters.

Letters are drawn by the primitives' rasteriser (:mod:`fep_bullet.canvas`) on :data:`CHAIN_CANVAS`, the
learning canvas.  A sample (cumulative velocity steps in data units, :mod:`fep_bullet.letters`) gets the
origin prepended, so the pen starts where the letter starts, and is multiplied by ONE global factor (m
per data unit) that makes the data set's median ``max(x extent, y extent)`` equal ``letter_size``
(default 0.7 m, docs/INVESTIGATIONS.md); y points up.

:class:`LetterClassifier` fits the model's parts on data: each letter's filter is its mean TRAIN image
(eq 7), and the posterior's temperature minimises the mean NLL of the true letter on the TEST split
(:func:`fit_temperature`); data with only the ``"all"`` split are split per letter by alternation.  The
model itself (tempered posterior, preferences, ambiguity, risk, EFE) is in :mod:`controllers.chaining`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.chaining import (AMBIGUITIES, EFEScorer, ambiguity, bernoulli_entropy, preferences,
                                  tempered_posterior)
from controllers.free_energy import DEFAULT_EPS, Likelihood, clip_filters
from controllers.repertoire import read_npz, save_npz

from .canvas import Canvas, CanvasConfig
from .errors import ConfigError, DataError, InputError, is_positive
from .letters import CharacterTrajectories, check_letter

__all__ = ["AMBIGUITIES", "CHAIN_CANVAS", "DEFAULT_LETTERS", "DEFAULT_LETTER_SIZE", "FORMAT_VERSION",
           "LetterClassifier", "LetterImages", "NONE_STATE", "check_letters", "fit_temperature", "flat_images",
           "letter_extents", "letter_images", "letter_observations", "letter_scale", "place_letter", "split_images",
           "tempered_nll"]

#: The "none of these letters" state of ``--classes none`` (see fep_bullet/experiments/drawing.py).
NONE_STATE = "none"

#: The paper's letters c h i s r, with 'l' for the missing 'i' (docs/FAITHFULNESS.md row 12).
DEFAULT_LETTERS: tuple[str, ...] = ("c", "h", "l", "s", "r")

#: Median letter size on the canvas, metres (see the module docstring).
DEFAULT_LETTER_SIZE: float = 0.7

#: The chaining canvas: 64 x 64 pixels over 2 m, stroke width 1.
CHAIN_CANVAS = CanvasConfig(size=64, extent=2.0, stroke_width=1)

#: Version of the classifier file layout.
FORMAT_VERSION = 1

_KIND = "fep-bullet letter classifier"
_LOG_T_BOUNDS = (math.log(1e-3), math.log(1e6))


def check_letters(letters: Iterable[str]) -> tuple[str, ...]:
    """At least two distinct letters of ``fep_bullet.letters.LETTERS`` (or :data:`NONE_STATE`), as a tuple in order.

    An unknown letter raises ``DataError`` listing the valid ones; a repeat or fewer than two, ``ConfigError``.
    """
    if isinstance(letters, str):
        letters = [letters] if len(letters) <= 1 else list(letters)
    out = tuple(letters)
    for letter in out:
        if letter != NONE_STATE:
            check_letter(letter)
    if len(set(out)) != len(out):
        dup = next(letter for letter in out if out.count(letter) > 1)
        raise ConfigError(f"letter {dup!r} appears more than once in the letter set {' '.join(out)}.")
    if len(out) < 2:
        raise ConfigError(f"the classifier needs at least two letters, got {' '.join(out) or 'none'}.")
    return out


def _check_letter_size(letter_size: float) -> float:
    if not is_positive(letter_size):
        raise ConfigError(f"letter_size must be a positive length in metres, got {letter_size!r}.")
    return float(letter_size)


def flat_images(o: np.ndarray, size: int) -> np.ndarray:
    """Image(s) of ``size`` x ``size`` pixels as float64 (d,) or (B, d); ``InputError`` for a wrong shape or a NaN."""
    o = np.asarray(o, dtype=np.float64)
    d = size * size
    if o.shape[-2:] == (size, size):
        o = o.reshape(o.shape[:-2] + (d,))
    if o.shape[-1:] != (d,) or o.ndim not in (1, 2):
        raise InputError(f"images must have shape ({d},), ({size}, {size}) or (B, {d}), got {o.shape}.")
    if not np.all(np.isfinite(o)):
        raise InputError("images must be finite, got a NaN or infinite pixel.")
    return o


def letter_extents(data: CharacterTrajectories) -> np.ndarray:
    """``max(x extent, y extent)`` of every sample, origin included, shape (N,), data units."""
    return np.array([np.max(np.maximum(s.path.max(axis=0), 0.0) - np.minimum(s.path.min(axis=0), 0.0))
                     for s in data], dtype=np.float64)


def letter_scale(data: CharacterTrajectories, letter_size: float = DEFAULT_LETTER_SIZE) -> float:
    """The global factor (m per data unit) that makes the median sample of ``data`` ``letter_size`` m across.

    Pass the whole data set (both splits), so the factor does not depend on the letter subset.
    """
    size = _check_letter_size(letter_size)
    if len(data) == 0:
        raise DataError(f"the data from {data.source} holds no letter samples.")
    median = float(np.median(letter_extents(data)))
    if not median > 0:
        raise DataError(f"the letters from {data.source} have a median extent of {median!r} data units.")
    return size / median


def place_letter(path: np.ndarray, scale: float) -> np.ndarray:
    """Canvas coordinates (T + 1, 2), metres, of a path (T, 2) in data units (a
    :class:`fep_bullet.letters.LetterSample`'s, already checked): origin prepended, scaled, y up."""
    p = np.asarray(path, dtype=np.float64)
    out = np.zeros((p.shape[0] + 1, 2))
    out[1:] = p * float(scale)
    return out


def letter_images(paths: Sequence[np.ndarray], scale: float, canvas: CanvasConfig = CHAIN_CANVAS) -> np.ndarray:
    """Letter paths (each (T_i, 2), data units) rasterised on ``canvas``: shape (N, size * size), values in {0, 1}."""
    c = Canvas(canvas)
    out = np.empty((len(paths), canvas.size * canvas.size))
    for i, path in enumerate(paths):
        c.clear()
        c.draw(place_letter(path, scale))
        out[i] = c.image.reshape(-1)
    return out


@dataclass(frozen=True)
class LetterImages:
    """Rendered letter samples: label ``j`` is ``letters[j]``; images (N, d) binary, labels (N,) int64.

    ``split`` is ``"train/test"`` (the data's own) or ``"alternate"``; ``scale`` in m per data unit.
    """

    letters: tuple[str, ...]
    scale: float
    letter_size: float
    canvas: CanvasConfig
    train_images: np.ndarray
    train_labels: np.ndarray
    test_images: np.ndarray
    test_labels: np.ndarray
    split: str
    source: str = ""


def split_images(data: CharacterTrajectories, letter: str, scale: float,
                 canvas: CanvasConfig = CHAIN_CANVAS) -> tuple[np.ndarray, np.ndarray, str]:
    """Train and test images (N, d) of one letter, and the split used: ``"train/test"`` or ``"alternate"``.

    ``DataError`` for an unknown letter, or one without train or test samples.
    """
    check_letter(letter)
    names = data.splits()
    if "train" in names and "test" in names:
        train, test = ([s.path for s in data if s.letter == letter and s.split == name] for name in ("train", "test"))
        split = "train/test"
    elif names == ("all",):
        paths = data.by_letter(letter)
        train, test, split = paths[0::2], paths[1::2], "alternate"
    else:
        raise DataError(f"the data from {data.source} has splits {' '.join(names) or 'none'}; "
                        f"the classifier needs both train and test, or only all.")
    if not train or not test:
        raise DataError(f"the data from {data.source} has no {'test' if train else 'train'} sample of letter "
                        f"{letter!r}.")
    return letter_images(train, scale, canvas), letter_images(test, scale, canvas), split


def letter_observations(data: CharacterTrajectories, letters: Iterable[str] = DEFAULT_LETTERS,
                        canvas: CanvasConfig = CHAIN_CANVAS,
                        letter_size: float = DEFAULT_LETTER_SIZE) -> LetterImages:
    """Render the train and test samples of ``letters`` from the whole data set (module docstring: placement).

    A letter with no train or no test sample raises ``DataError``.
    """
    letters = check_letters(letters)
    scale = letter_scale(data, letter_size)
    train, test, splits = zip(*(split_images(data, letter, scale, canvas) for letter in letters))
    return LetterImages(letters=letters, scale=scale, letter_size=float(letter_size), canvas=canvas,
                        train_images=np.concatenate(train), train_labels=_labels(train),
                        test_images=np.concatenate(test), test_labels=_labels(test),
                        split=splits[0], source=str(data.source))


def _labels(groups: Sequence[np.ndarray]) -> np.ndarray:
    """Label ``j`` for every row of ``groups[j]``, concatenated, int64."""
    return np.concatenate([np.full(len(g), j, dtype=np.int64) for j, g in enumerate(groups)])


def tempered_nll(loglik: np.ndarray, labels: np.ndarray, temperature: float) -> float:
    """Mean ``-log q(true letter | o)`` of the tempered posterior, nats, for ``loglik`` (N, m) and ``labels`` (N,)."""
    z = np.asarray(loglik, dtype=np.float64) / float(temperature)
    labels = np.asarray(labels, dtype=np.intp)
    rows = np.arange(z.shape[0])
    # -log q_y = log sum_j exp(z_j - z_y) = dmax + log1p(sum_{j != argmax} exp(d_j - dmax)),
    # with d = z - z_y: precise even when q_y is within 1e-16 of 1.
    d = z - z[rows, labels][:, None]
    top = np.argmax(d, axis=1)
    dmax = d[rows, top]
    e = np.exp(d - dmax[:, None])
    e[rows, top] = 0.0
    return float(np.mean(dmax + np.log1p(e.sum(axis=1))))


def fit_temperature(loglik: np.ndarray, labels: np.ndarray) -> tuple[float, float, bool]:
    """The temperature minimising :func:`tempered_nll` on held-out ``loglik`` (N, m), ``labels`` (N,), N >= 1.

    A grid of 91 points over ``log T`` in [log 1e-3, log 1e6], then a bounded Brent
    search between the best point's neighbours.  Returns ``(temperature, nll, at_bound)``; at a
    bound the optimum is returned unrefined (a perfectly separated test set drives T to 0).
    """
    from scipy.optimize import minimize_scalar

    ll = np.asarray(loglik, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.intp)
    lo, hi = _LOG_T_BOUNDS
    xs = np.linspace(lo, hi, 91)
    fs = np.array([tempered_nll(ll, labels, math.exp(x)) for x in xs])
    i = int(np.argmin(fs))
    if i in (0, len(xs) - 1):
        return math.exp(float(xs[i])), float(fs[i]), True
    res = minimize_scalar(lambda x: tempered_nll(ll, labels, math.exp(x)), bounds=(xs[i - 1], xs[i + 1]),
                          method="bounded", options={"xatol": 1e-7})
    x, f = (float(res.x), float(res.fun)) if res.fun <= fs[i] else (float(xs[i]), float(fs[i]))
    return math.exp(x), f, False


def _labelled(images: np.ndarray, labels: np.ndarray, d: int, which: str) -> tuple[np.ndarray, np.ndarray]:
    X, y = np.asarray(images, dtype=np.float64), np.asarray(labels)
    if X.ndim != 2 or X.shape[1] != d or y.shape != (X.shape[0],):
        raise InputError(f"{which} images must have shape (N, {d}) and labels (N,), got {X.shape} and {y.shape}.")
    return X, y


@dataclass
class LetterClassifier:
    """Mean-image Bernoulli classifier over a letter set, with a tempered posterior.

    Build one with :meth:`fit` (from the data set) or :meth:`from_images`.  State ``j`` is ``letters[j]``;
    ``means`` (m, d) is each letter's mean train image in [0, 1] (unclipped); ``temperature`` > 0; ``d =
    canvas.size ** 2``; ``eps`` the filters' clipping margin; ``letter_size`` (m) and ``scale`` (m per data
    unit) as rendered (NaN if unknown); ``info`` holds numbers about the fit, for the record only.
    """

    letters: tuple[str, ...]
    means: np.ndarray
    temperature: float
    canvas: CanvasConfig = CHAIN_CANVAS
    eps: float = DEFAULT_EPS
    letter_size: float = math.nan
    scale: float = math.nan
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.letters = check_letters(self.letters)
        means = np.array(self.means, dtype=np.float64)
        d = self.canvas.size * self.canvas.size
        if means.shape != (len(self.letters), d):
            raise InputError(f"classifier means must have shape ({len(self.letters)}, {d}), got {means.shape}.")
        if not np.all(np.isfinite(means)) or means.min() < 0 or means.max() > 1:
            raise InputError("classifier means must be finite pixel probabilities in [0, 1].")
        self.means = means
        t = self.temperature
        if not is_positive(t):
            raise ConfigError(f"temperature must be a finite number > 0, got {t!r}.")
        self.temperature = float(t)
        if not (isinstance(self.eps, (int, float, np.floating)) and 0.0 < self.eps < 0.5):
            raise ConfigError(f"eps must be in (0, 0.5), got {self.eps!r}.")
        self.eps = float(self.eps)
        # log(1 - w) as np.log(1 - w): the chaining outputs have always been computed so.
        self._likelihood = Likelihood(means, self.eps, log1p=False)
        #: ``H(p(o | σ_j))``: sum of the per-pixel Bernoulli entropies of each clipped filter, (m,), nats, read-only.
        self.entropies = bernoulli_entropy(clip_filters(means, self.eps))
        self.entropies.flags.writeable = False

    @classmethod
    def from_images(cls, letters: Iterable[str], train_images: np.ndarray, train_labels: np.ndarray,
                    test_images: np.ndarray | None = None, test_labels: np.ndarray | None = None,
                    temperature: float | str = "auto", canvas: CanvasConfig = CHAIN_CANVAS,
                    eps: float = DEFAULT_EPS, letter_size: float = math.nan,
                    scale: float = math.nan) -> "LetterClassifier":
        """Filters = mean train image (N, d) per letter (labels index ``letters``); temperature given or ``"auto"``.

        ``"auto"`` fits it with :func:`fit_temperature` on the test images, which it then needs
        (else ``ConfigError``).  A letter with no train image raises ``DataError``; a wrong shape, ``InputError``.
        """
        letters = check_letters(letters)
        d = canvas.size * canvas.size
        X, y = _labelled(train_images, train_labels, d, "train")
        means = np.empty((len(letters), d))
        for j, letter in enumerate(letters):
            sel = y == j
            if not np.any(sel):
                raise DataError(f"letter {letter!r} has no train image.")
            means[j] = X[sel].mean(axis=0)
        auto = isinstance(temperature, str)
        if auto and temperature != "auto":
            raise ConfigError(f"temperature must be 'auto' or a positive number, got {temperature!r}.")
        clf = cls(letters, means, 1.0 if auto else temperature, canvas, eps, letter_size, scale)
        info: dict[str, Any] = {"n_train": int(X.shape[0]),
                                "train_accuracy": clf.accuracy(X, y),
                                "temperature_source": "fit on test NLL" if auto else "given"}
        if test_images is not None:
            Xt, yt = _labelled(test_images, test_labels, d, "test")
            ll = clf.log_likelihood(Xt)
            if auto:
                t, _, at_bound = fit_temperature(ll, yt)
                clf.temperature = t
                info["temperature_at_bound"] = bool(at_bound)
            info["n_test"] = int(Xt.shape[0])
            info["test_nll"] = tempered_nll(ll, yt, clf.temperature)
            info["test_accuracy"] = float(np.mean(np.argmax(ll, axis=1) == yt))
        elif auto:
            raise ConfigError("temperature 'auto' needs held-out test images to fit it on.")
        clf.info = info
        return clf

    @classmethod
    def fit(cls, data: CharacterTrajectories | LetterImages, letters: Iterable[str] = DEFAULT_LETTERS,
            canvas: CanvasConfig = CHAIN_CANVAS, letter_size: float = DEFAULT_LETTER_SIZE,
            temperature: float | str = "auto", eps: float = DEFAULT_EPS) -> "LetterClassifier":
        """Build the classifier from the whole data set (rendered with :func:`letter_observations`) or from
        :class:`LetterImages` already rendered (then their letters, canvas and letter size are used).
        """
        obs = data if isinstance(data, LetterImages) else letter_observations(data, letters, canvas, letter_size)
        clf = cls.from_images(obs.letters, obs.train_images, obs.train_labels, obs.test_images, obs.test_labels,
                              temperature, obs.canvas, eps, obs.letter_size, obs.scale)
        clf.info["split"] = obs.split
        clf.info["source"] = obs.source
        return clf

    @property
    def m(self) -> int:
        return len(self.letters)

    @property
    def d(self) -> int:
        return self.canvas.size * self.canvas.size

    def index(self, letter: str) -> int:
        """Position of a letter in :attr:`letters`; ``DataError`` if it is not one of them."""
        if letter not in self.letters:
            check_letter(letter)
            raise DataError(f"letter {letter!r} is not one of the classifier's letters {' '.join(self.letters)}.")
        return self.letters.index(letter)

    def log_likelihood(self, o: np.ndarray) -> np.ndarray:
        """``log p(o | σ_j)`` (eq 7), nats, shape (m,) or (B, m), of image(s) (d,), (size, size) or (B, d) in [0, 1]."""
        return self._likelihood(flat_images(o, self.canvas.size))

    def posterior(self, o: np.ndarray, temperature: float | None = None) -> np.ndarray:
        """Tempered posterior ``q(σ | o)``, shape (m,) or (B, m), at :attr:`temperature` unless one is given."""
        return tempered_posterior(self.log_likelihood(o), self.temperature if temperature is None else temperature)

    def predict(self, o: np.ndarray) -> np.ndarray:
        """Index of the most likely letter, shape () or (B,), int64."""
        return np.argmax(self.log_likelihood(o), axis=-1)

    def accuracy(self, images: np.ndarray, labels: np.ndarray) -> float:
        """Fraction of images whose argmax letter is the label."""
        return float(np.mean(self.predict(images) == np.asarray(labels)))

    def ambiguity(self, kind: str = "tempered") -> np.ndarray:
        """``A(σ_j)``, nats, shape (m,): see :func:`controllers.chaining.ambiguity`."""
        if kind not in AMBIGUITIES:
            raise ConfigError(f"ambiguity must be one of {', '.join(AMBIGUITIES)}, got {kind!r}.")
        return ambiguity(self.entropies, self.temperature, kind)

    def preferences(self, target: str) -> np.ndarray:
        """``p(σ)`` for a target letter (:func:`controllers.chaining.preferences`), shape (m,)."""
        return preferences(self.index(target), self.m)

    def scorer(self, target: str, ambiguity: str = "tempered") -> EFEScorer:
        """``score(image(s)) -> (G, q)`` for a target letter (:func:`controllers.chaining.greedy_chain` uses it)."""
        return EFEScorer(self.log_likelihood, self.temperature, self.preferences(target), self.ambiguity(ambiguity))

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain numeric and unicode arrays (what :meth:`save` writes)."""
        c = self.canvas
        return {"kind": np.array(_KIND), "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
                "letters": np.array(self.letters), "means": self.means, "temperature": np.array(self.temperature),
                "eps": np.array(self.eps), "canvas_size": np.array(c.size, dtype=np.int64),
                "canvas_extent": np.array(float(c.extent)),
                "canvas_stroke_width": np.array(c.stroke_width, dtype=np.int64),
                "letter_size": np.array(self.letter_size), "scale": np.array(self.scale),
                **{f"info_{key}": np.array(value) for key, value in self.info.items()
                   if isinstance(value, (int, float, str))}}

    def save(self, path: str | os.PathLike) -> None:
        """Write the classifier as ``.npz`` atomically (no pickled objects)."""
        save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "LetterClassifier":
        """Read a file written by :meth:`save` (``allow_pickle=False``).

        A missing, damaged or foreign file raises ``DataError``.
        """
        path = Path(path)
        data = read_npz(path, "classifier", DataError)
        kind = data.get("kind")
        if kind is None or kind.dtype.kind != "U" or str(kind) != _KIND:
            raise DataError(f"{path} is not a fep-bullet letter classifier file.")
        version = data.get("format_version")
        if version is None or version.shape != () or version.dtype.kind not in "iu" or int(version) != FORMAT_VERSION:
            raise DataError(f"{path} has classifier format version "
                            f"{None if version is None else version.tolist()!r}; this fep-bullet reads "
                            f"version {FORMAT_VERSION}.")
        try:
            canvas = CanvasConfig(size=int(data["canvas_size"]), extent=float(data["canvas_extent"]),
                                  stroke_width=int(data["canvas_stroke_width"]))
            info: dict[str, Any] = {k[5:]: v.item() for k, v in data.items() if k.startswith("info_")
                                    and v.shape == ()}
            return cls(tuple(str(s) for s in data["letters"]), data["means"], float(data["temperature"]), canvas,
                       float(data["eps"]), float(data["letter_size"]), float(data["scale"]), info)
        except KeyError as exc:
            raise DataError(f"{path} lacks the classifier array {exc.args[0]!r}.") from None
        except (ValueError, TypeError, InputError, ConfigError) as exc:
            raise DataError(f"{path} holds an inconsistent classifier ({exc}).") from None
