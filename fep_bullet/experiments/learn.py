"""``fep-bullet learn``: the protocol of section II, writing a run folder.

Run folder contents: ``config.toml`` (repeats the run), ``repertoire.npz``, ``history.csv``, ``metrics.json``,
``training_curves.png`` (paper's fig. 5) and ``primitives.png`` (paper's fig. 7).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from controllers import baselines
from controllers.baselines import Discriminator, map_elites
from controllers.kohonen import KohonenRing
from controllers.random_search import Learner
from controllers.repertoire import Repertoire, RepertoireFileError, read_npz, save_npz
from controllers.reservoir import Reservoir

from .. import io as fio
from ..config import RunConfig, load_config, to_toml
from ..errors import ConfigError
from .common import (PRESETS, add_run_options, at_least, config_from_args, out_folder, permutation_rng, prepare_out,
                     seeds_for)
from .figures import plot_primitives, plot_training_curves
from .metrics import chance_index_error, mean_stroke_length, repertoire_metrics
from .pool import PhysicsPool
from .threads import available_cores, one_blas_thread
from .world import PrimitiveWorld, make_env, resolve

OUTPUTS = ("config.toml", "repertoire.npz", "history.csv", "metrics.json", "training_curves.png", "primitives.png")


def evaluate(learner: Learner, world: PrimitiveWorld, x: np.ndarray,
             rng: np.random.Generator) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Noise-free rollouts of ``x`` scored against the map as it stands (``rng``: the R3 test's permutations)."""
    A = learner.reservoir.run(x, learner.search.steps)
    images, paths = world.observe_paths(A)
    iw, comp, inacc = learner.score(images, np.arange(x.shape[0]))
    m = repertoire_metrics(iw, comp, inacc, images, paths, rng)
    canvas = world.env.canvas.config
    m["mean_stroke_length"] = mean_stroke_length(paths, canvas.size, canvas.extent)
    return m, {"images": images, "paths": paths, "winners": iw}


def history_csv(learner: Learner) -> str:
    """``history.csv``: per iteration e, the primitive k, the 2 x pairs winners and the four series (exact)."""
    h, P2 = learner.history, learner.history.winners.shape[1]
    cols = ["e", "k"] + [f"iw_{i}" for i in range(P2)] + ["complexity", "inaccuracy", "sigma", "sigma_k"]
    lines = [",".join(cols)]
    for e in range(learner.e):
        row = [str(e), str(int(h.k[e]))] + [str(int(v)) for v in h.winners[e]]
        row += [repr(float(v[e])) for v in (h.complexity, h.inaccuracy, h.sigma, h.sigma_k)]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


CHECKPOINT = "checkpoint.npz"


class Interrupted(Exception):
    """A run stopped by SIGINT/SIGTERM after writing its checkpoint."""

    def __init__(self, signum: int, e: int) -> None:
        super().__init__(f"interrupted by signal {signum} at iteration {e}")
        self.signum, self.e = signum, e


class StopFlag:
    """Set by a signal handler (:meth:`catch`); the training loop checks it after each iteration."""

    signum = 0

    @classmethod
    def catch(cls) -> tuple["StopFlag", dict]:
        """SIGINT/SIGTERM set a new flag instead of killing the run; returns it and the old handlers."""
        stop = cls()
        return stop, {sig: signal.signal(sig, lambda signum, frame: setattr(stop, "signum", signum))
                      for sig in (signal.SIGINT, signal.SIGTERM)}


def save_checkpoint(path: Path, learner: Learner, initial: dict[str, Any], wall: float) -> None:
    """Everything that decides the rest of the run, written atomically."""
    arrays = learner.state_arrays()
    arrays["initial_json"] = np.array(json.dumps(initial))
    arrays["wall_seconds"] = np.array(wall)
    save_npz(path, arrays)
    delay = os.environ.get("FEP_BULLET_TEST_CHECKPOINT_DELAY")
    if delay:  # test hook: widens the window in which a kill lands mid-checkpoint
        time.sleep(float(delay))


#: ``learn --method``: the methods of controllers/baselines.py that learn (not ``random``); ``fep`` is algorithm 1.
METHODS = tuple(m for m in baselines.METHODS if m != "random")


def run_learning(cfg: RunConfig, out: Path, quiet: bool = True, resume: bool = False,
                 checkpoint_every: int | None = None, checkpoint_seconds: float = 30.0,
                 stop: StopFlag | None = None, workers: int = 1, method: str = "fep") -> dict[str, Any]:
    """Run the whole protocol and write the run folder; returns ``metrics.json``'s content.

    ``workers`` > 1 runs the physics in a :class:`~fep_bullet.experiments.pool.PhysicsPool` (same bits).  A
    checkpoint is written every ``checkpoint_every`` iterations (None: about every ``checkpoint_seconds``)
    and when ``stop`` is set (then :class:`Interrupted`); ``resume`` continues from it, bit for bit.  Other
    methods than ``fep`` start again from the beginning; map-elites runs in one process."""
    cfg = resolve(cfg)  # the numbers the arm derives, so that config.toml states them
    ckpt = out / CHECKPOINT
    if method != "fep":
        ckpt.unlink(missing_ok=True)
        checkpoint_every, checkpoint_seconds = None, float("inf")
    fresh = not (resume and ckpt.is_file())
    if fresh:  # first, so that a folder being written always shows which run it holds
        fio.write_text(out / "config.toml", to_toml(cfg))
    with contextlib.ExitStack() as stack:
        stack.enter_context(one_blas_thread())  # the rollouts and scores; what follows the block uses no BLAS
        # The pool starts while this process works; map-elites runs its rollouts through `world` itself.
        pool = stack.enter_context(PhysicsPool(cfg, workers)) if workers > 1 and method != "map-elites" else None
        env = stack.enter_context(make_env(cfg))
        world = PrimitiveWorld(env)
        reservoir = Reservoir(cfg.reservoir, env.n_joints)
        rng, eval_rng = seeds_for(cfg.seed)
        learner = Learner.create(reservoir, pool or world.observe, world.d, cfg.search, cfg.kohonen,
                                 cfg.free_energy, rng)
        if not fresh:
            try:
                arrays = read_npz(ckpt, "checkpoint")
            except RepertoireFileError as exc:
                raise ConfigError(str(exc)) from None
            try:
                learner.load_state(arrays)
                initial = json.loads(str(arrays["initial_json"]))
                wall = float(arrays["wall_seconds"])
            except (KeyError, ValueError) as exc:
                raise ConfigError(f"checkpoint {ckpt} does not fit this run's config ({exc}).") from None
        else:
            initial, _ = evaluate(learner, world, learner.x, permutation_rng(cfg.seed, 0))
            wall = 0.0
        x_random = eval_rng.normal(0.0, 1.0, size=learner.x.shape)
        extra: dict[str, Any] = {}
        baseline_rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(3,)))
        if method == "diayn-objective":
            learner.objective = Discriminator(cfg.search.primitives, world.d, baseline_rng).objective
        if method == "map-elites":
            wall, extra = _map_elites(learner, world, cfg, baseline_rng)
        else:
            wall = _train(learner, quiet, ckpt, initial, wall, checkpoint_every, checkpoint_seconds, stop)

        final, detail = evaluate(learner, world, learner.x, permutation_rng(cfg.seed, 1))
        random_m, _ = evaluate(learner, world, x_random, permutation_rng(cfg.seed, 2))
    E = cfg.search.iterations
    rollouts = 2 * cfg.search.pairs * E
    at = int(0.6 * E)
    win = max(1, E // 50)
    inacc_06 = float(np.mean(learner.history.inaccuracy[max(0, at - win):at + win]))
    inacc_end = float(np.mean(learner.history.inaccuracy[max(0, E - 2 * win):]))
    if method == "map-elites":  # no iterations of algorithm 1
        inacc_06 = inacc_end = None
    metrics = {  # "config" with tuples as lists, as metrics.json reads back
        "config": json.loads(json.dumps(asdict(cfg))), "seed": cfg.seed, "iterations": E, "rollouts": rollouts,
        "wall_seconds": wall, "rollouts_per_second": rollouts / wall if wall > 0 else float("inf"),
        "initial": initial, "final": final, "random_mean_pairwise_iou": random_m["mean_pairwise_iou"],
        "random_direction_spread": random_m["direction_spread"], "random": random_m,
        "history_inaccuracy_at_0.6E": inacc_06, "history_inaccuracy_last_4pct": inacc_end,
        "final_winners": detail["winners"].tolist(),
    }
    if method != "fep":
        metrics.update(method=method, **extra)
    Repertoire(learner.x, reservoir, learner.kohonen.filters.copy(), to_toml(cfg)).save(out / "repertoire.npz")
    fio.write_text(out / "history.csv", history_csv(learner))
    if method != "map-elites":
        plot_training_curves(out, out / "training_curves.png")
    plot_primitives(detail, learner.kohonen.filters, cfg.canvas.size, final, out / "primitives.png")
    fio.write_json(out / "metrics.json", metrics)  # last: its presence marks a finished run
    ckpt.unlink(missing_ok=True)
    return metrics


def _train(learner: Learner, quiet: bool, ckpt: Path, initial: dict[str, Any], wall: float,
           every: int | None, seconds: float, stop: StopFlag | None) -> float:
    """The training loop with checkpoints; returns the accumulated wall time (s)."""
    E = learner.search.iterations
    refresh = max(1, E // 200)
    t0 = last = time.perf_counter()
    with tqdm(total=E, initial=learner.e, unit="it", mininterval=0.5, dynamic_ncols=True,
              disable=quiet or not sys.stdout.isatty()) as bar:
        while not learner.done:
            learner.step()
            e, now = learner.e, time.perf_counter()
            if stop is not None and stop.signum:
                save_checkpoint(ckpt, learner, initial, wall + now - t0)
                raise Interrupted(stop.signum, e)
            due = e % every == 0 if every is not None else e % 64 == 0 and now - last >= seconds
            if due and e < E:
                save_checkpoint(ckpt, learner, initial, wall + now - t0)
                last = now
            if not bar.disable and (e % refresh == 0 or e == E):
                h = learner.history
                lo = max(0, e - 200)
                bar.set_postfix(complexity=f"{np.mean(h.complexity[lo:e]):.2f}",
                                inaccuracy=f"{np.mean(h.inaccuracy[lo:e]):.1f}", refresh=False)
                bar.update(e - bar.n)
    return wall + time.perf_counter() - t0


def _map_elites(learner: Learner, world: PrimitiveWorld, cfg: RunConfig,
                rng: np.random.Generator) -> tuple[float, dict[str, Any]]:
    """MAP-Elites with the learner's budget (E x 2 x pairs rollouts); its elites become ``learner.x``, and
    their images the Kohonen filters (so that each primitive's filter is what it draws).  The descriptor
    range is a quarter of the canvas side each way."""
    s, T = cfg.search, cfg.search.steps
    rollouts = 2 * s.pairs * s.iterations
    batch = max(b for b in range(1, 33) if rollouts % b == 0)
    t0 = time.perf_counter()
    x, info = map_elites(lambda X: world.observe_paths(learner.reservoir.run(X, T))[1], s.primitives,
                         learner.reservoir.n_units, rollouts, batch, float(cfg.canvas.extent) / 4, rng,
                         x_init_std=s.x_init_std)
    wall = time.perf_counter() - t0
    learner.x = x
    learner.kohonen = KohonenRing(np.clip(world.observe(learner.reservoir.run(x, T)), 0.0, 1.0))
    return wall, {"archive_filled": info["filled"], "rollouts": info["rollouts"]}


def _cmd_learn(args: argparse.Namespace) -> int:
    at_least(checkpoint_every=(args.checkpoint_every, 1), workers=(args.workers, 1))  # before any folder is made
    if args.resume is not None:
        out = Path(args.resume)
        if os.path.exists(out) and not os.path.isdir(out):
            raise ConfigError(f"--resume {out} is a file, not a run folder.")
        cfg_path = out / "config.toml"
        if not cfg_path.is_file():
            raise ConfigError(f"--resume {out}: there is no run to resume there (no config.toml).")
        if (out / "metrics.json").is_file() and not (out / CHECKPOINT).is_file():
            print(f"{out} holds a finished run; nothing to resume.")
            return 0
        cfg = load_config(cfg_path)
        out_folder(out, "--resume")  # the checkpoint and the outputs will be written there
    else:
        cfg = config_from_args(args)
        make_env(cfg).close()  # check the arm before anything is written
        out = prepare_out(args.out, args.overwrite)
    stop, old = StopFlag.catch()
    try:
        with fio.RunLock(out):
            m = run_learning(cfg, out, quiet=args.quiet, resume=args.resume is not None,
                             checkpoint_every=args.checkpoint_every, stop=stop, workers=args.workers,
                             method=args.method)
    except Interrupted as exc:
        print(f"fep-bullet: interrupted at iteration {exc.e}; checkpoint written. Resume with:\n"
              f"  fep-bullet learn --resume {out}", file=sys.stderr)
        return 128 + exc.signum
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    print(summary_line(m, cfg.search.primitives, out))
    return 0


def summary_line(m: dict[str, Any], n: int, out: Path) -> str:
    """The line ``learn`` prints: what the run reached, against chance and against its start."""
    f, i = m["final"], m["initial"]
    return (f"learned {n} primitives in {m['wall_seconds']:.1f} s ({m['rollouts_per_second']:.0f} rollouts/s): "
            f"{f['distinct_winners']}/{n} filters won a primitive, mean index error {f['mean_index_error']:.2f} "
            f"(chance {chance_index_error(n):.1f}, {i['mean_index_error']:.2f} before learning), complexity "
            f"{i['complexity']:.2f} -> {f['complexity']:.2f} nats; wrote {out}/")


def register(sub) -> None:
    p = sub.add_parser("learn", help="learn a repertoire of motor primitives (paper section II)")
    add_run_options(p)
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="named settings under the other options ('quick': README, Quick start)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", metavar="DIR", help="run folder to write")
    where.add_argument("--resume", metavar="DIR", help="continue the interrupted run in DIR")
    p.add_argument("--checkpoint-every", type=int, default=None, metavar="N",
                   help="checkpoint every N iterations (default: about every 30 s of work)")
    p.add_argument("--workers", type=int, default=available_cores(), metavar="N",
                   help="processes for the rollouts' physics, same results for any N (default: the cores)")
    p.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--method", choices=METHODS, default="fep",
                   help="what makes the repertoire, with the same rollouts (default: fep, the paper's search)")
    p.set_defaults(func=_cmd_learn)
