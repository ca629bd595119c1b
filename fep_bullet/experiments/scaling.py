"""``fep-bullet bench --scaling``: seconds per learning iteration against n and against the arm's DoF.

Each point is a short in-process run (early phase, E = 20 000, so the schedules sit at their start) timed
after a warm-up, next to the single-core physics floor of the same arm measured in the same run;
``scaling.json`` holds the figures and ``scaling.png`` draws them.
"""

from __future__ import annotations

import time
import timeit
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from controllers.random_search import Learner

from .. import io as fio
from ..config import RunConfig
from ..plots import _pyplot, save_figure
from .bench import floor_rollout
from .common import seeds_for
from .world import PrimitiveWorld, make_env, make_reservoir, resolve


def _arms() -> dict[int, str]:
    """DoF: URDF ('' for the default 2-DoF arm; pybullet_data's xarm6 and kuka_iiwa)."""
    import pybullet_data

    data = Path(pybullet_data.getDataPath())
    return {2: "", 6: str(data / "xarm" / "xarm6_robot.urdf"), 7: str(data / "kuka_iiwa" / "model.urdf")}


def _point(cfg: RunConfig, iterations: int, warm: int = 5) -> dict[str, Any]:
    """Seconds per iteration of the learner and the floor's seconds per rollout, for one config."""
    cfg = resolve(cfg)
    with make_env(cfg) as env:
        world = PrimitiveWorld(env)
        reservoir = make_reservoir(cfg, env.n_joints)
        search = replace(cfg.search, iterations=20_000)
        learner = Learner.create(reservoir, world.observe, world.d, search, cfg.kohonen, cfg.free_energy,
                                 seeds_for(0)[0])
        learner.run(until=warm)
        t0 = time.perf_counter()
        learner.run(until=warm + iterations)
        per_iteration = (time.perf_counter() - t0) / iterations
        V = reservoir.run(np.random.default_rng(0).normal(size=(1, reservoir.n_units)), search.steps)[0] * env.speed
        rollouts = max(4, iterations // 2)
        floor = timeit.timeit(floor_rollout(env, V), setup="gc.enable()", number=rollouts) / rollouts
    rollouts_per_iteration = 2 * search.pairs
    return {"n": search.primitives, "dof": env.n_joints, "urdf": str(env.arm.urdf_path),
            "seconds_per_iteration": per_iteration, "floor_seconds_per_rollout": floor,
            "ratio_to_floor": rollouts_per_iteration * floor / per_iteration}


def run_scaling(out: Path, ns=(10, 50, 200, 500), iterations: int = 200) -> str:
    """Measure, write ``scaling.json`` and ``scaling.png`` into ``out``; returns the printed table."""
    out.mkdir(parents=True, exist_ok=True)
    base = RunConfig()
    by_n = [_point(base.replace(search={"primitives": int(n)}), iterations) for n in ns]
    by_dof = [_point(base.replace(arm={"urdf": urdf}), iterations) for urdf in _arms().values()]
    result = {"iterations_timed": iterations, "by_n": by_n, "by_dof": by_dof}
    fio.write_json(out / "scaling.json", result)
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, rows, key, label in ((axes[0], by_n, "n", "primitives n (default arm)"),
                                 (axes[1], by_dof, "dof", "joints (n = 50)")):
        x = [r[key] for r in rows]
        ax.plot(x, [1e3 * r["seconds_per_iteration"] for r in rows], "o-", label="learning iteration")
        ax.plot(x, [2e3 * r["floor_seconds_per_rollout"] for r in rows], "s--", label="2 floor rollouts")
        ax.set_xlabel(label)
        ax.set_ylabel("ms")
        ax.grid(alpha=0.3)
    axes[0].set_xscale("log")
    axes[0].legend()
    fig.suptitle(f"cost per iteration ({iterations} timed iterations per point)")
    save_figure(fig, out / "scaling.png")
    lines = [f"{'n':>5} {'DoF':>4} {'ms/iteration':>13} {'floor ms/rollout':>17} {'ratio to floor':>15}"]
    for r in by_n + by_dof:
        lines.append(f"{r['n']:5d} {r['dof']:4d} {1e3 * r['seconds_per_iteration']:13.3f} "
                     f"{1e3 * r['floor_seconds_per_rollout']:17.3f} {r['ratio_to_floor']:15.3f}")
    return "\n".join(lines) + f"\nwrote {out / 'scaling.json'} and {out / 'scaling.png'}"
