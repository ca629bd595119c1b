"""``fep-bullet sweep-beta``: the paper's fig. 6, final mean index error against beta.

Each (beta, seed) is a learning run of its own in ``OUT/runs/beta_<b>_seed_<s>/``, with the same run seeds
for every beta (paired comparisons); an interrupted sweep resumes (:func:`prepare_run`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..config import RunConfig, load_config, to_toml
from ..errors import ConfigError
from .common import (add_pool_options, add_run_options, at_least, check_backend, config_from_args, distinct,
                     prepare_out)
from .figures import plot_sweep
from .learn import CHECKPOINT, run_learning
from .stats import spearman_rho
from .world import resolve

PAPER_BETAS = (2 ** -5, 2 ** -4, 2 ** -3, 2 ** -2, 2 ** -1, 1.0, 2.0, 4.0, 8.0, 16.0)
NUMERIC = ("mean_index_error", "complexity", "inaccuracy", "free_energy", "distinct_winners",
           "mean_pairwise_iou", "direction_spread", "topology_alignment")


def run_seeds(sweep_seed: int, count: int) -> list[int]:
    """``count`` run seeds drawn from the sweep's seed."""
    return [int(s) for s in np.random.SeedSequence(sweep_seed).generate_state(count, dtype=np.uint32)]


def run_one(task: tuple[str, ...]) -> dict[str, Any]:
    """Worker: one learning run ``(config.toml, folder[, method])`` into its folder; a finished one is read
    back, not rerun."""
    toml_path, folder, *method = task
    done = Path(folder) / "metrics.json"
    if done.is_file():
        return json.loads(done.read_text())
    return run_learning(load_config(toml_path), Path(folder), quiet=True, resume=True,
                        method=method[0] if method else "fep")


def config_difference(old: RunConfig, new: RunConfig) -> str | None:
    """The first key (``section.key``) whose value differs between two configs, with both values, or None."""
    a, b = dataclasses.asdict(old), dataclasses.asdict(new)
    for section in a:
        if a[section] == b[section]:
            continue
        if not isinstance(a[section], dict):
            return f"{section} ({a[section]!r} there, {b[section]!r} asked for)"
        for key in a[section]:
            if a[section][key] != b[section][key]:
                return f"{section}.{key} ({a[section][key]!r} there, {b[section][key]!r} asked for)"
    return None


def prepare_run(folder: Path, cfg: RunConfig, rerun: bool = False) -> tuple[str, str]:
    """The ``(config.toml, folder)`` task of one learning run.  A run already in ``folder`` is reused if its
    config is ``cfg`` (:func:`world.resolve`d); else ConfigError names the first differing key, or, with
    ``rerun``, the old run is discarded."""
    cfg = resolve(cfg)
    folder.mkdir(parents=True, exist_ok=True)
    toml_path = folder / "config.toml"
    started = [folder / name for name in ("metrics.json", CHECKPOINT) if (folder / name).is_file()]
    if started:
        diff = config_difference(load_config(toml_path), cfg) if toml_path.is_file() else "config.toml (missing)"
        if diff is not None:
            if not rerun:
                raise ConfigError(f"{folder} holds a run of another config, which differs at {diff}; pass --rerun "
                                  f"to replace it, or choose another --out.")
            for path in started:
                path.unlink()
            started = []
    if not started:
        fio.write_text(toml_path, to_toml(cfg))
    return (str(toml_path), str(folder))


@dataclass(frozen=True)
class Jobs:
    """Where a study's independent runs go: ``workers`` processes of this machine (``backend="process"``) or
    Ray tasks (``"ray"``, on the cluster at ``address``); ``progress`` prints a line as each finishes."""

    workers: int = 1
    backend: str = "process"
    address: str | None = None
    progress: bool = False

    def map(self, fn: Callable[[Any], Any], tasks: list, label: str) -> list:
        """``[fn(t) for t in tasks]`` in task order (:func:`parallel_map`), ``label`` naming them in the progress."""
        return parallel_map(fn, tasks, self.workers, self.backend, self.address, label if self.progress else None)


def parallel_map(fn: Callable[[Any], Any], tasks: list, workers: int, backend: str = "process",
                 address: str | None = None, progress: str | None = None) -> list:
    """``[fn(t) for t in tasks]`` in task order, on a spawned process pool or as Ray tasks; with
    ``progress`` (a label) a line ``label: done/total`` goes to stderr as each task finishes."""
    def tick(done: int) -> None:
        if progress:
            print(f"  {progress}: {done}/{len(tasks)}", file=sys.stderr, flush=True)

    if backend == "ray":
        out = _map_ray(fn, tasks, address, workers)
        tick(len(tasks))
        return out
    if workers <= 1 or len(tasks) <= 1:
        out = []
        for t in tasks:
            out.append(fn(t))
            tick(len(out))
        return out
    results: list = [None] * len(tasks)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
        for done, fut in enumerate(as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            tick(done)
    return results


def _map_ray(fn: Callable[[Any], Any], tasks: list, address: str | None, workers: int) -> list:
    """``[fn(t) for t in tasks]`` as Ray tasks of one CPU each, on the cluster at ``address`` (``ray://HEAD:10001``,
    or ``auto`` on a node) or on a local instance of ``workers`` CPUs; the results equal the process pool's."""
    check_backend("ray", address)
    import ray

    started = not ray.is_initialized()
    if started:
        where = {"address": address} if address else {"num_cpus": workers}
        try:
            ray.init(**where, include_dashboard=False, log_to_driver=False, configure_logging=False)
        except (ValueError, ConnectionError, SystemExit) as exc:  # Ray exits when no cluster answers
            if address is None:
                raise
            reason = str(exc) if isinstance(exc, ValueError) else "no Ray cluster answered there"
            raise ConfigError(f"cannot connect to the Ray cluster at --address {address} ({reason}).") from None
    try:
        remote = ray.remote(num_cpus=1)(fn)
        return ray.get([remote.remote(t) for t in tasks])
    finally:
        if started:
            ray.shutdown()


def sweep_beta(base: RunConfig, betas: Sequence[float], seeds: int, out: Path, workers: int,
               sweep_seed: int = 0, backend: str = "process", address: str | None = None,
               rerun: bool = False, progress: str | None = None) -> dict[str, Any]:
    """Run the sweep and write ``beta_sweep.json`` and ``beta_sweep.png`` (``rerun``: see :func:`prepare_run`)."""
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    seed_list = run_seeds(sweep_seed, seeds)
    keys = [(beta, s) for beta in betas for s in seed_list]
    tasks = [prepare_run(runs_dir / f"beta_{beta:g}_seed_{s}",
                         base.replace(seed=s, free_energy={"beta": float(beta)}, reservoir={"seed": s}), rerun)
             for beta, s in keys]
    results = parallel_map(run_one, tasks, workers, backend, address, progress)
    table: dict[str, Any] = {}
    for (beta, s), m in zip(keys, results):
        entry = table.setdefault(f"{beta:g}", {"beta": beta, "runs": []})
        entry["runs"].append({"seed": s, **{k: m["final"][k] for k in NUMERIC},
                              "wall_seconds": m["wall_seconds"]})
    for entry in table.values():
        entry["mean"] = {k: float(np.mean([r[k] for r in entry["runs"]])) for k in NUMERIC}
        entry["sem"] = {k: float(np.std([r[k] for r in entry["runs"]], ddof=1) / math.sqrt(len(entry["runs"])))
                        if len(entry["runs"]) > 1 else 0.0 for k in NUMERIC}
    low = [b for b in betas if b <= 1.0]
    rho = spearman_rho(low, [table[f"{b:g}"]["mean"]["mean_index_error"] for b in low])
    summary = {"inaccuracy": base.free_energy.inaccuracy, "iterations": base.search.iterations,
               "primitives": base.search.primitives, "pairs": base.search.pairs, "seeds": seed_list,
               "sweep_seed": sweep_seed, "spearman_rho_beta_le_1": rho, "betas": table}
    fio.write_json(out / "beta_sweep.json", summary)
    plot_sweep(summary, out / "beta_sweep.png")
    return summary


def _cmd_sweep(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    if any(not (b > 0 and math.isfinite(b)) for b in args.betas):
        raise ConfigError(f"--betas must all be positive, got {args.betas}.")
    distinct("betas", args.betas)
    at_least(seeds=(args.seeds, 1), workers=(args.workers, 1), sweep_seed=(args.sweep_seed, 0))
    check_backend(args.backend, args.address)
    out = prepare_out(args.out, args.overwrite or (Path(args.out) / "runs").is_dir())  # a started sweep resumes
    s = sweep_beta(cfg, args.betas, args.seeds, out, args.workers, args.sweep_seed, args.backend, args.address,
                   args.rerun)
    for key, e in sorted(s["betas"].items(), key=lambda kv: kv[1]["beta"]):
        print(f"beta {key:>8}: mean index error {e['mean']['mean_index_error']:.2f} ± "
              f"{e['sem']['mean_index_error']:.2f}, distinct winners {e['mean']['distinct_winners']:.1f}")
    print(f"Spearman rho (beta <= 1): {s['spearman_rho_beta_le_1']:+.3f}; wrote {out}/beta_sweep.json")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sweep-beta", help="final mean index error against beta (paper fig. 6)")
    add_run_options(p)
    p.add_argument("--betas", type=float, nargs="+", default=list(PAPER_BETAS))
    p.add_argument("--seeds", type=int, default=3, help="runs per beta (default 3)")
    p.add_argument("--sweep-seed", type=int, default=0, help="seed the run seeds are drawn from")
    p.add_argument("--out", required=True)
    add_pool_options(p)
    p.set_defaults(func=_cmd_sweep)

