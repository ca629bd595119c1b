"""``fep-bullet bench``: speed as ratios against the physics floor, measured in one process and one run.

(a) floor: rollouts/s of bare pybullet stepping on one core; (b) rollout: rollouts/s of reservoir -> sim ->
FK -> canvas, in batches of 2 as in learning; (c) learning: rollouts/s of the real learner over one whole
short protocol (n = 50, E = ``--iterations``), in one process and (c2) with ``--workers`` physics processes;
(d) chaining: seconds per greedy step over n candidates, rewinds included, in one process and (d2) with
``--workers`` chaining workers.  (a)-(c2) run in interleaved rounds, so that a slow spell of a shared machine
hits all alike; every figure is a median or total over rounds after a warm-up.  Peak RSS comes from ``learn``
runs in child processes (default arm and pybullet_data's kuka_iiwa).  ``--scaling`` instead measures seconds
per learning iteration against n and against DoF (:func:`run_scaling`): each point a short in-process run
(early phase, E = 20 000, so the schedules sit at their start) timed after a warm-up, next to the single-core
floor of the same arm measured in the same run; ``scaling.json`` holds the figures and ``scaling.png`` draws them.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import timeit
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from controllers import kernels
from controllers.chaining import greedy_chain
from controllers.random_search import Learner
from controllers.reservoir import Reservoir

from .. import io as fio
from ..classifier import CHAIN_CANVAS, LetterClassifier
from ..config import RunConfig
from ..errors import ConfigError
from ..plots import _pyplot, save_figure
from .common import at_least, chain_env, out_folder, seeds_for
from .pool import ChainPool, PhysicsPool
from .threads import available_cores
from .world import EnvWorld, PrimitiveWorld, make_env, resolve


def _median_rate(fn: Callable[[], None], per_call: int, repeats: int = 7) -> float:
    """Median over repeats of (units per second) for ``fn`` doing ``per_call`` units; each repeat makes enough
    calls to last about 0.06 s, with garbage collection on, as in a run."""
    fn()  # warm-up
    dt = timeit.timeit(fn, setup="gc.enable()", number=1)
    calls = max(1, int(0.06 / max(dt, 1e-9)))
    times = timeit.repeat(fn, setup="gc.enable()", number=calls, repeat=repeats)
    return float(np.median([calls * per_call / t for t in times]))


def _burst(fn: Callable[[], int], seconds: float) -> tuple[int, float]:
    """Call ``fn`` (which returns the units it did) until ``seconds`` have passed."""
    units = 0
    t0 = time.perf_counter()
    while True:
        units += fn()
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return units, dt


def cpu_seconds(pids: list[int] = ()) -> tuple[float, float]:
    """CPU seconds (user + system) used so far by this process and by the processes ``pids`` together (read
    from Linux's ``/proc``; a process it cannot read counts 0)."""
    tick, others = os.sysconf("SC_CLK_TCK"), 0.0
    for pid in pids:
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            others += (int(fields[11]) + int(fields[12])) / tick  # utime, stime: fields 14 and 15 of stat
    return time.process_time(), others


class _CPU:
    """CPU seconds of this process (``main``) and of the processes ``pids`` (``workers``) inside its
    ``with`` blocks, summed over them."""

    def __init__(self, pids: list[int] = ()) -> None:
        self.pids, self.main, self.workers = list(pids), 0.0, 0.0

    def __enter__(self) -> None:
        self._start = cpu_seconds(self.pids)

    def __exit__(self, *exc) -> None:
        (m0, w0), (m1, w1) = self._start, cpu_seconds(self.pids)
        self.main, self.workers = self.main + m1 - m0, self.workers + w1 - w0


def floor_rollout(env, V: np.ndarray) -> Callable[[], int]:
    """A function that runs one rollout of the physics floor, bare pybullet stepping of ``env`` under the
    velocities ``V`` (T, n_joints) reading nothing back, and returns the rollouts done (1)."""
    def floor() -> int:
        env.sim.reset()
        env.sim.step_only(V)
        return 1
    return floor


def floor_seconds(cfg: RunConfig, repeats: int = 5) -> float:
    """The single-core physics floor, seconds per rollout of ``cfg.search.steps`` control steps of the run's
    arm under reservoir commands (median of repeats)."""
    with make_env(cfg) as env:
        reservoir = Reservoir(cfg.reservoir, env.n_joints)
        V = reservoir.run(np.random.default_rng(0).normal(size=(1, reservoir.n_units)), cfg.search.steps)[0] * env.speed
        return 1.0 / _median_rate(floor_rollout(env, V), 1, repeats)


def run_bench(cfg: RunConfig, repeats: int = 7, rss: bool = True, iterations: int = 1400,
              workers: int = 2) -> dict[str, Any]:
    env = make_env(cfg)
    world = PrimitiveWorld(env)
    reservoir = Reservoir(cfg.reservoir, env.n_joints)
    T = cfg.search.steps
    rng = np.random.default_rng(0)
    x2 = rng.normal(size=(2, reservoir.n_units))
    V = reservoir.run(x2, T)[0] * env.speed
    floor = floor_rollout(env, V)

    def rollout() -> int:
        world.observe(reservoir.run(x2, T))
        return 2

    search = replace(cfg.search, iterations=iterations)

    def new_learner(observe) -> Learner:
        return Learner.create(reservoir, observe, world.d, search, cfg.kohonen, cfg.free_energy, seeds_for(0)[0])

    rounds = max(1, repeats)
    chunk = -(-iterations // rounds)  # the rounds together run the protocol once
    pool = PhysicsPool(cfg, workers) if workers > 1 else None
    try:
        observers = {"learning": world.observe} | ({} if pool is None else {"learning_workers": pool})
        learners = {name: new_learner(observe) for name, observe in observers.items()}
        for observe in observers.values():
            new_learner(observe).run(until=20)  # warm-up (and the workers' start)
        floor(), rollout()

        def learning_chunk(learner: Learner) -> int:
            done = min(chunk, iterations - learner.e)
            learner.run(until=learner.e + done)
            return 2 * search.pairs * done

        stages = [("floor", floor, 0.25), ("rollout", rollout, 0.25)]
        stages += [(k, functools.partial(learning_chunk, learner), 0.0) for k, learner in learners.items()]
        totals = {name: [0, 0.0] for name, _, _ in stages}
        cpu = {name: _CPU(pool.pids if name == "learning_workers" else []) for name in learners}
        round_ratios: dict[str, list[float]] = {name: [] for name, _, _ in stages[1:]}
        for _ in range(rounds):
            rates = {}
            for name, fn, secs in stages:
                if name in learners and learners[name].done:
                    continue
                with cpu.get(name, _CPU()):
                    units, dt = _burst(fn, secs)
                totals[name][0] += units
                totals[name][1] += dt
                rates[name] = units / dt
                if name != "floor":  # the floor runs first in each round
                    round_ratios[name].append(rates[name] / rates["floor"])
    finally:
        if pool is not None:
            pool.close()
    rate = {k: u / t for k, (u, t) in totals.items()}

    out: dict[str, Any] = {"urdf": str(env.arm.urdf_path), "steps_per_rollout": T,
                           "control_period_s": cfg.sim.control_period, "substeps": cfg.sim.substeps,
                           "rounds": rounds, "kernels": kernels.backend(), "floor_rollouts_per_s": rate["floor"],
                           "rollout_rollouts_per_s": rate["rollout"], "ratio": rate["rollout"] / rate["floor"],
                           "ratio_by_round": round_ratios["rollout"]}

    # Stage shares of (b), each stage timed alone on the same inputs.
    qs = env.sim.run(V)

    def stage_sim() -> None:
        env.sim.reset()
        env.sim.run(V)

    def stage_fk() -> np.ndarray:
        return env.arm.project(env.arm._rollout_pen_positions(qs))

    path = np.vstack([[0.0, 0.0], stage_fk()])

    def stage_canvas() -> None:
        env.canvas.clear()
        env.canvas.draw(path)

    per_rollout = {
        "reservoir": 1.0 / _median_rate(lambda: reservoir.run(x2, T), 2, repeats),
        "physics_and_joint_reads": 1.0 / _median_rate(stage_sim, 1, repeats),
        "forward_kinematics": 1.0 / _median_rate(stage_fk, 1, repeats),
        "rasterising": 1.0 / _median_rate(stage_canvas, 1, repeats),
    }
    total = 1.0 / out["rollout_rollouts_per_s"]
    out["rollout_stages_over_whole"] = sum(per_rollout.values()) / total
    per_rollout["other"] = max(0.0, total - sum(per_rollout.values()))
    out["rollout_stage_us"] = {k: v * 1e6 for k, v in per_rollout.items()}
    out["rollout_stage_share"] = stage_shares(per_rollout)
    out["step_us"] = _step_costs(env, V, qs, repeats)

    out.update(learning_protocol_iterations=iterations, learning_primitives=search.primitives,
               learning_rollouts_per_s=rate["learning"],
               learning_iterations_per_s=rate["learning"] / (2 * search.pairs),
               learning_ratio=rate["learning"] / rate["floor"], learning_ratio_by_round=round_ratios["learning"],
               cores=available_cores())
    floor_s = 1.0 / rate["floor"]
    for name in learners:  # CPU per rollout in floor rollouts: what the cores can give at most
        main_cpu, workers_cpu = (c / totals[name][0] / floor_s for c in (cpu[name].main, cpu[name].workers))
        out[f"{name}_cpu_floor_rollouts"] = {"main": main_cpu, "workers": workers_cpu}
        out[f"{name}_ceiling"] = min(out["cores"] / (main_cpu + workers_cpu), 1.0 / main_cpu)
    if "learning_workers" in rate:
        out.update(workers=workers, learning_workers_rollouts_per_s=rate["learning_workers"],
                   learning_workers_ratio=rate["learning_workers"] / rate["floor"],
                   learning_workers_ratio_by_round=round_ratios["learning_workers"],
                   learning_workers_speedup=rate["learning_workers"] / rate["learning"])

    out.update(_bench_chaining(cfg, reservoir, repeats, workers=workers))
    env.close()
    if rss:
        out["rss"] = [_bench_rss(None, 4000, workers), _bench_rss(_arms()[7], 1000, workers)]
    out["floor_seconds_per_rollout"] = 1.0 / out["floor_rollouts_per_s"]
    ideal = out["chaining_candidates"] * out["floor_seconds_per_rollout"]
    out["chaining_floor_multiple"] = out["chaining_seconds_per_step"] / ideal
    if "chaining_workers_seconds_per_step" in out:
        out["chaining_workers_floor_multiple"] = out["chaining_workers_seconds_per_step"] / ideal
        c = out["chaining_workers_cpu_seconds_per_step"]
        out["chaining_workers_cpu_multiple"] = {k: v / ideal for k, v in c.items()}
        # the step can be no shorter than the main process's CPU, nor than all the CPU spread over the cores
        out["chaining_workers_floor_bound"] = max(c["main"], (c["main"] + c["workers"]) / out["cores"]) / ideal
    return out


def stage_shares(seconds: dict[str, float]) -> dict[str, float]:
    """Each stage's share of a rollout, adding to 1.  ``seconds`` holds the stages, each timed alone, and
    ``other``, what the whole rollout took beyond them (0 when they took longer than it, as on a loaded
    machine): the shares are of their sum, which is the whole rollout's time unless the stages exceed it."""
    whole = sum(seconds.values())
    return {k: v / whole for k, v in seconds.items()}


def percentages(shares: dict[str, float]) -> dict[str, int]:
    """Shares adding to 1 as whole percentages adding to 100 (largest remainders rounded up)."""
    exact = {k: 100 * v for k, v in shares.items()}
    floors = {k: math.floor(v) for k, v in exact.items()}
    for k in sorted(exact, key=lambda k: floors[k] - exact[k])[:100 - sum(floors.values())]:
        floors[k] += 1
    return floors


def _step_costs(env, V: np.ndarray, qs: np.ndarray, repeats: int) -> dict[str, float]:
    """Microseconds per control step of the parts of a rollout that grow with the joints: the velocity
    command, the physics, the joint-state reads, the limit guard (every bounded joint), and FK both ways:
    Pinocchio once per step (``fk_per_step``, before) and the whole rollout at once (``fk_batch``, after)."""
    out = {k: 1e6 * v for k, v in env.sim.step_costs(V, max(3, repeats)).items()}
    T = qs.shape[0]
    arm = env.arm
    out["fk_per_step"] = 1e6 / T / _median_rate(lambda: arm._pen_positions_unchecked(qs), 1, repeats)
    out["fk_batch"] = 1e6 / T / _median_rate(lambda: arm._rollout_pen_positions(qs), 1, repeats)
    return out


def _bench_chaining(cfg: RunConfig, reservoir, repeats: int, n: int = 50, workers: int = 2) -> dict[str, Any]:
    """(d): one greedy step over ``n`` candidates: batched reservoir, n trials with rewinds, execution; in one
    process and with ``workers`` chaining workers (:class:`ChainPool`), in interleaved rounds.  The classifier
    has synthetic filters (the scoring cost does not depend on their values), so the bench needs no data set."""
    env = chain_env(cfg, CHAIN_CANVAS)
    rng = np.random.default_rng(1)
    d = CHAIN_CANVAS.size ** 2
    clf = LetterClassifier(("c", "h", "l", "s", "r"), rng.uniform(0.0, 0.3, size=(5, d)), temperature=17.0,
                           canvas=CHAIN_CANVAS)
    score = clf.scorer("s")
    x = rng.normal(size=(n, reservoir.n_units))
    T = cfg.search.steps
    pool = ChainPool(env, cfg, CHAIN_CANVAS, workers) if workers > 1 else None
    try:
        worlds = {"one": EnvWorld(env)} if pool is None else {"one": EnvWorld(env), "pool": pool}

        def step(name: str, cpu: _CPU) -> float:
            t0 = time.perf_counter()
            with cpu:
                env.reset() if name == "one" else pool.reset()
                greedy_chain(worlds[name], reservoir.run(x, T), score, steps=1)
            return time.perf_counter() - t0

        for name in worlds:
            step(name, _CPU()), step(name, _CPU())  # warm-up (and the workers' start)
        cpu = {name: _CPU(pool.pids if name == "pool" else []) for name in worlds}  # counted from here
        times: dict[str, list[float]] = {name: [] for name in worlds}
        for _ in range(max(3, repeats)):
            for name in worlds:
                times[name].append(step(name, cpu[name]))
    finally:
        if pool is not None:
            pool.close()
        env.close()
    per_step = {name: {"main": cpu[name].main / len(t), "workers": cpu[name].workers / len(t)}
                for name, t in times.items()}
    out = {"chaining_seconds_per_step": float(np.median(times["one"])), "chaining_candidates": n,
           "chaining_cpu_seconds_per_step": per_step["one"]}
    if pool is not None:
        out.update(chaining_workers_cpu_seconds_per_step=per_step["pool"], chaining_workers=workers,
                   chaining_workers_seconds_per_step=float(np.median(times["pool"])))
    return out


def _arms() -> dict[int, str]:
    """DoF: URDF ('' for the default 2-DoF arm; pybullet_data's xarm6 and kuka_iiwa)."""
    import pybullet_data

    data = Path(pybullet_data.getDataPath())
    return {2: "", 6: str(data / "xarm" / "xarm6_robot.urdf"), 7: str(data / "kuka_iiwa" / "model.urdf")}


def _bench_rss(urdf: str | None, iterations: int, workers: int) -> dict[str, Any]:
    """Peak RSS (MiB) of a real ``learn`` run (n = 50) in a child process, at 25% and 100% of the run, and
    its physics workers' largest peak.  Linux's VmHWM where it exists: ``ru_maxrss`` of a child also counts
    the pages it shared with this (larger) process between fork and exec."""
    with tempfile.TemporaryDirectory() as tmp:
        code = (
            "import resource, sys, json, multiprocessing\n"
            "from fep_bullet.config import RunConfig\n"
            "from fep_bullet.experiments.learn import run_learning\n"
            "from pathlib import Path\n"
            "def peak(pid='self'):\n"
            "    try:\n"
            "        with open(f'/proc/{pid}/status') as fh:\n"
            "            return next(int(l.split()[1]) for l in fh if l.startswith('VmHWM:'))\n"
            "    except OSError:\n"
            "        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss if pid == 'self' else 0\n"
            "if __name__ == '__main__':\n"
            f"    cfg = RunConfig().replace(search={{'iterations': {iterations}}}, arm={{'urdf': {urdf or ''!r}}})\n"
            "    import controllers.random_search as rs\n"
            "    marks, workers = [], [0]\n"
            "    orig = rs.Learner.step\n"
            "    def step(self):\n"
            "        orig(self)\n"
            f"        if self.e in ({iterations // 4}, {iterations}):\n"
            "            marks.append(peak())\n"
            "            workers[0] = max([peak(p.pid) for p in multiprocessing.active_children()] + workers)\n"
            "    rs.Learner.step = step\n"
            f"    run_learning(cfg, Path(sys.argv[1]), quiet=True, workers={workers})\n"
            "    print(json.dumps(marks + [peak()] + workers))\n")
        proc = subprocess.run([sys.executable, "-c", code, tmp], capture_output=True, text=True, timeout=900)
        if proc.returncode != 0:
            return {"urdf": urdf or "default", "rss_error": proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed"}
        at25, at100, peak, child = json.loads(proc.stdout.strip().splitlines()[-1])
    return {"urdf": urdf or "default", "peak_mib": peak / 1024, "at_25pct_mib": at25 / 1024,
            "at_100pct_mib": at100 / 1024, "worker_peak_mib": child / 1024 if workers > 1 else None,
            "iterations": iterations, "workers": workers}


def _span(values: list[float]) -> str:
    return f"{min(values):.3f}-{max(values):.3f}" if values else "n/a"


def format_table(r: dict[str, Any]) -> str:
    lines = [f"arm: {r['urdf']}  ({r['steps_per_rollout']} steps of {r['control_period_s']} s per rollout; "
             f"{r['kernels']} kernels)",
             f"(a) floor     {r['floor_rollouts_per_s']:9.0f} rollouts/s  "
             f"({1e3 / r['floor_rollouts_per_s']:.3f} ms per rollout)",
             f"(b) rollout   {r['rollout_rollouts_per_s']:9.0f} rollouts/s  ratio (b)/(a) = {r['ratio']:.3f}",
             f"(c) learning  {r['learning_rollouts_per_s']:9.0f} rollouts/s  ratio to floor = "
             f"{r['learning_ratio']:.3f}  (one whole protocol, n = {r['learning_primitives']}, "
             f"E = {r['learning_protocol_iterations']})",
             f"    ratios by round: (b)/(a) {_span(r['ratio_by_round'])}, (c)/(a) "
             f"{_span(r['learning_ratio_by_round'])}  over {r['rounds']} interleaved rounds"]
    if "learning_workers_rollouts_per_s" in r:
        lines.append(f"(c2) learning {r['learning_workers_rollouts_per_s']:9.0f} rollouts/s  ratio to floor = "
                     f"{r['learning_workers_ratio']:.3f}  with {r['workers']} physics workers, "
                     f"{r['learning_workers_speedup']:.2f} x (c); by round "
                     f"{_span(r['learning_workers_ratio_by_round'])}")
    for name, label in (("learning", "(c) "), ("learning_workers", "(c2)")):
        if f"{name}_cpu_floor_rollouts" in r:
            c = r[f"{name}_cpu_floor_rollouts"]
            lines.append(f"{label} CPU per rollout = {c['main'] + c['workers']:.2f} floor rollouts (main process "
                         f"{c['main']:.2f}, workers {c['workers']:.2f}): on {r['cores']} cores at most "
                         f"{r[f'{name}_ceiling']:.3f} x floor")
    lines.append(f"(d) chaining  {r['chaining_seconds_per_step']:9.4f} s per greedy step over "
                 f"{r['chaining_candidates']} candidates  = {r['chaining_floor_multiple']:.2f} x "
                 f"(candidates x floor rollout)")
    if "chaining_workers_seconds_per_step" in r:
        lines.append(f"(d2) chaining {r['chaining_workers_seconds_per_step']:9.4f} s per greedy step with "
                     f"{r['chaining_workers']} chaining workers = {r['chaining_workers_floor_multiple']:.2f} x "
                     f"(candidates x floor rollout), "
                     f"{r['chaining_seconds_per_step'] / r['chaining_workers_seconds_per_step']:.2f} x (d)")
        c = r["chaining_workers_cpu_multiple"]
        lines.append(f"(d2) CPU per step = {c['main'] + c['workers']:.2f} x (candidates x floor rollout) (main "
                     f"process {c['main']:.2f}, workers {c['workers']:.2f}): on {r['cores']} cores at least "
                     f"{r['chaining_workers_floor_bound']:.2f} x")
    st = r["step_us"]
    lines.append(f"per control step: command {st['command']:.2f} us, physics {st['physics']:.2f} us, joint reads "
                 f"{st['joint_reads']:.2f} us, limit guard {st['limit_guard']:.2f} us, FK {st['fk_per_step']:.2f} us "
                 f"per step (Pinocchio) -> {st['fk_batch']:.2f} us (whole rollout at once): after/before = "
                 f"{st['fk_batch'] / st['fk_per_step']:.3f}")
    pct = percentages(r["rollout_stage_share"])
    line = "share of (b): " + ", ".join(f"{k} {pct[k]}% ({us:.0f} us)" for k, us in r["rollout_stage_us"].items())
    over = r["rollout_stages_over_whole"]
    if over > 1:  # timed alone, under load, the stages took longer than the whole rollout did
        line += (f"; timed alone, the stages took {over:.2f} x the whole rollout's time (a busy machine), so the "
                 f"shares are of their sum and 'other' reads 0")
    lines.append(line)
    for m in r.get("rss", []):
        if "rss_error" in m:
            lines.append(f"learn peak RSS ({m['urdf']}): failed: {m['rss_error']}")
            continue
        workers = f", each of {m['workers']} workers {m['worker_peak_mib']:.0f} MiB" if m["worker_peak_mib"] else ""
        lines.append(f"learn peak RSS {m['peak_mib']:.0f} MiB, {Path(m['urdf']).name} (at 25%: {m['at_25pct_mib']:.0f}"
                     f" MiB, at 100%: {m['at_100pct_mib']:.0f} MiB, over {m['iterations']} iterations{workers})")
    return "\n".join(lines)


def _point(cfg: RunConfig, iterations: int, warm: int = 5) -> dict[str, Any]:
    """Seconds per iteration of the learner and the floor's seconds per rollout, for one config."""
    cfg = resolve(cfg)
    with make_env(cfg) as env:
        world = PrimitiveWorld(env)
        reservoir = Reservoir(cfg.reservoir, env.n_joints)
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


def _cmd_bench(args: argparse.Namespace) -> int:
    cfg = RunConfig()
    if args.urdf:
        cfg = cfg.replace(arm={"urdf": str(Path(args.urdf).resolve())})
    at_least(repeats=(args.repeats, 1), workers=(args.workers, 1))
    if args.iterations < args.repeats:
        raise ConfigError(f"--iterations must be at least --repeats ({args.repeats}), got {args.iterations}.")
    if args.scaling:
        if min(args.ns) < 2:
            raise ConfigError(f"--ns must all be >= 2 (primitives), got {args.ns}.")
        at_least(scaling_iterations=(args.scaling_iterations, 1))
        print(run_scaling(out_folder(args.out), ns=args.ns, iterations=args.scaling_iterations))
        return 0
    r = run_bench(cfg, repeats=args.repeats, rss=not args.no_rss, iterations=args.iterations,
                  workers=args.workers)
    print(json.dumps(r, indent=2) if args.json else format_table(r))
    return 0


def register(sub) -> None:
    p = sub.add_parser("bench", help="speed against the physics floor (ratios measured in one run)")
    p.add_argument("--urdf", default=None)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=7, help="interleaved rounds and stage repeats (default 7)")
    p.add_argument("--iterations", type=int, default=1400,
                   help="E of the protocol that (c) runs once, over the rounds (default 1400)")
    p.add_argument("--no-rss", action="store_true", help="skip the peak-memory learn runs")
    p.add_argument("--workers", type=int, default=max(2, available_cores()),
                   help="physics workers of (c2) (default: the cores available, at least 2; 1 skips it)")
    p.add_argument("--scaling", action="store_true",
                   help="seconds per iteration against n and against DoF; writes scaling.json and scaling.png")
    p.add_argument("--out", default=".", help="folder for --scaling's files (default: here)")
    p.add_argument("--ns", type=int, nargs="+", default=[10, 50, 200, 500], help="n values of --scaling")
    p.add_argument("--scaling-iterations", type=int, default=200,
                   help="iterations timed per point of --scaling (default 200)")
    p.set_defaults(func=_cmd_bench)
