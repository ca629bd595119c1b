"""What the commands share: run options, output folders, seeds and the repertoire a folder holds."""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from controllers.repertoire import Repertoire

from ..config import RunConfig, from_dict, read_toml
from ..errors import PARAMETER_ERRORS, ConfigError, is_positive
from ..world import chain_env, load_repertoire, repertoire_config  # noqa: F401 - the commands import them here
from .threads import available_cores

#: Named settings for ``learn --preset``, applied over the config file and under the other options.
#: ``quick``: the README's first run (README, "Why these settings").
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "quick": {"search": {"primitives": 10, "iterations": 3000, "pairs": 2}, "kohonen": {"learning_rate": 0.05}},
}


def out_folder(out: str | Path, option: str = "--out", overwrite: bool = True) -> Path:
    """``--out`` as a path, checked before any work and leaving nothing behind: a folder that can be written
    (refused when it holds files, unless ``overwrite``), or one that can be made.  The check makes the
    missing folders and a temporary file in the last, then removes them, so that whatever would stop the run
    later (a file on the way, a read-only or virtual file system, no permission, a name too long) is found
    now.  ConfigError naming ``option`` and the path."""
    if not str(out):
        raise ConfigError(f"{option} must name a folder, got an empty path.")
    out = Path(out)
    if os.path.exists(out) and not os.path.isdir(out):  # os.path: False, never OSError, where access fails
        raise ConfigError(f"{option} {out} is a file, not a folder.")
    if not overwrite and os.path.isdir(out) and any(out.iterdir()):
        raise ConfigError(f"{option} {out} is a non-empty folder; pass --overwrite to write into it.")
    missing = []  # the folders to make, innermost first
    above = out
    while not os.path.lexists(above):
        missing.append(above)
        above = above.parent
    if not os.path.isdir(above):
        what = "a file" if os.path.isfile(above) else "not a folder"
        raise ConfigError(f"{option} {out} cannot be created: {above} is {what}.")
    made: list[Path] = []
    try:
        for folder in reversed(missing):
            folder.mkdir()
            made.append(folder)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        if len(made) < len(missing):
            raise ConfigError(f"{option} {out} cannot be created: making the folder {missing[-1 - len(made)]} "
                              f"fails ({reason}).") from None
        raise ConfigError(f"{option} {out} cannot be written: writing a file in it fails ({reason}).") from None
    finally:
        for folder in reversed(made):
            with contextlib.suppress(OSError):
                folder.rmdir()
    return out


def prepare_out(out: str | Path, overwrite: bool, option: str = "--out") -> Path:
    """:func:`out_folder`, then make the folder.  Call it after the command's other checks, so that a refused
    command leaves no folder behind."""
    out = out_folder(out, option, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    return out


def positive(**options: float | None) -> None:
    """ConfigError for the first option given that is not a finite number > 0: ``positive(letter_size=0.7)``."""
    for opt, value in options.items():
        if value is not None and not is_positive(value):
            raise ConfigError(f"--{opt.replace('_', '-')} must be a positive number, got {value!r}.")


def seeds_for(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the search and for the evaluation's random repertoire."""
    a, b = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


def permutation_rng(seed: int, which: int) -> np.random.Generator:
    """The R3 permutation test's generator for evaluation ``which`` (0 initial, 1 final, 2 random) of a run:
    a stream of its own, made afresh, so that a resumed run draws the same permutations."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2, which)))


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options that set a learning run's config (:func:`config_from_args`)."""
    p.add_argument("--config", default=None, help="TOML file with any component setting")
    p.add_argument("--urdf", default=None, help="arm URDF (default: the 2-DoF planar arm)")
    p.add_argument("--pen-frame", default=None, help="link carrying the pen")
    p.add_argument("--posture", default=None, metavar="Q1,Q2,...",
                   help="start posture, rad (default: the arm's, away from singularities)")
    p.add_argument("--canvas-normal", default=None, metavar="X,Y,Z",
                   help="normal of the canvas plane (default: the first joint's axis)")
    p.add_argument("--extent", type=float, default=None, help="canvas side, m (default: the pen's reach)")
    p.add_argument("--max-joint-speed", type=float, default=None,
                   help="rad/s for a command of 1 (default: derived from the arm; 1.2 for the default arm)")
    p.add_argument("--primitives", type=int, default=None, help="n (default 50)")
    p.add_argument("--iterations", type=int, default=None, help="E (default 20000)")
    p.add_argument("--beta", type=float, default=None, help="prior precision (default 8)")
    p.add_argument("--inaccuracy", choices=("goal", "winner"), default=None,
                   help="likelihood under the goal filter k (default) or the winner's (eq 10)")
    p.add_argument("--pairs", type=int, default=None, help="antithetic pairs per iteration (default 1)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--gui", action="store_const", const=True, default=None,
                   help="watch the arm in pybullet's window (needs a display; [sim] gui = true)")


def add_pool_options(p: argparse.ArgumentParser, overwrite: bool = True) -> None:
    """``--workers``, ``--backend``, ``--address``, ``--rerun`` (and ``--overwrite``): commands of many runs."""
    p.add_argument("--workers", type=int, default=available_cores(),
                   help="parallel runs (default: every core this process may use)")
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    if overwrite:
        p.add_argument("--overwrite", action="store_true")
    p.add_argument("--rerun", action="store_true",
                   help="rerun finished runs whose config differs from the one asked for (default: refuse)")


def check_backend(backend: str, address: str | None) -> None:
    """ConfigError for ``--address`` without ``--backend ray``, or ``--backend ray`` without Ray installed."""
    if address is not None and backend != "ray":
        raise ConfigError(f"--address {address} needs --backend ray; the process backend runs on this machine.")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError("--backend ray needs Ray: pip install 'fep-bullet[ray]'.")


def at_least(**options: tuple[int | None, int]) -> None:
    """ConfigError for the first option given below its least value: ``at_least(workers=(args.workers, 1))``."""
    for opt, (value, least) in options.items():
        if value is not None and value < least:
            raise ConfigError(f"--{opt.replace('_', '-')} must be >= {least}, got {value}.")


def distinct(opt: str, values) -> None:
    """ConfigError when a list option names a value twice as the run folders spell it (``--betas 1 1.0``):
    it would be run, and counted, once more as if it were another."""
    seen = set()
    for v in values:
        if f"{v:g}" in seen:
            raise ConfigError(f"--{opt.replace('_', '-')} names {v:g} twice; give each value once.")
        seen.add(f"{v:g}")


def numbers(text: str, opt: str) -> tuple[float, ...]:
    """The numbers of a comma-separated option such as ``--posture 0,-1.2,1.5``."""
    try:
        return tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise ConfigError(f"--{opt.replace('_', '-')} must be numbers separated by commas, got {text!r}.") from None


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The config file (if any), then the preset (if any), with the command-line options on top."""
    at_least(seed=(args.seed, 0))  # before the reservoir's seed, which follows it, is checked
    raw = read_toml(args.config) if args.config else {}
    cfg = from_dict(raw, args.config) if args.config else RunConfig()
    changes: dict[str, dict[str, Any]] = {section: dict(values) for section, values in
                                          PRESETS.get(getattr(args, "preset", None), {}).items()}
    if args.urdf is not None:
        changes.setdefault("arm", {})["urdf"] = str(Path(args.urdf).resolve())
    for opt, section, key in (("posture", "arm", "initial_posture"), ("canvas_normal", "arm", "canvas_normal"),
                              ("pen_frame", "arm", "pen_frame"), ("max_joint_speed", "arm", "max_joint_speed"),
                              ("extent", "canvas", "extent"), ("primitives", "search", "primitives"),
                              ("iterations", "search", "iterations"), ("pairs", "search", "pairs"),
                              ("beta", "free_energy", "beta"), ("inaccuracy", "free_energy", "inaccuracy"),
                              ("gui", "sim", "gui")):
        value = getattr(args, opt, None)
        if value is not None:
            is_vector = opt in ("posture", "canvas_normal")
            changes.setdefault(section, {})[key] = numbers(value, opt) if is_vector else value
    seed = cfg.seed if args.seed is None else args.seed
    # The reservoir's weights follow the run seed unless the config file fixes them.
    if "seed" not in raw.get("reservoir", {}):
        changes.setdefault("reservoir", {})["seed"] = seed
    try:
        return cfg.replace(seed=seed, **changes)
    except PARAMETER_ERRORS as exc:
        raise ConfigError(str(exc)) from None


def random_twin(rep: Repertoire, seed: int) -> Repertoire:
    """The random twin of a repertoire: same reservoir, ``x_k ~ N(0, 1)`` from ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return Repertoire(rng.normal(0.0, 1.0, size=rep.x.shape), rep.reservoir, rep.filters, rep.config_toml)


def read_history(run: Path) -> dict[str, np.ndarray]:
    """A run folder's ``history.csv`` as one array (E,) per column."""
    path = Path(run) / "history.csv"
    with open(path, encoding="utf-8") as fh:
        names = fh.readline().strip().split(",")
    return dict(zip(names, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T))
