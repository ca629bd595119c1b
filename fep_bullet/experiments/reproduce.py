"""``fep-bullet reproduce --out DIR``: the whole study, the verdicts on R1-R4, and one report.

Stages (each resumes, :func:`sweep.prepare_run`): learning over seeds for the :data:`VARIANTS`, the
measures of each repertoire against random ones, both beta sweeps, chaining on the paper's letters and
five others, the chaining controls; then ``report.json``, ``report.md`` and ``figures/``.  Verdicts
follow :data:`TARGETS` and :data:`DECISIONS`, both written before this module first ran.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import io as fio
from ..classifier import DEFAULT_LETTER_SIZE
from ..config import RunConfig
from ..errors import ConfigError
from ..letters import LETTERS, CharacterTrajectories, load
from .common import (add_pool_options, at_least, check_backend, distinct, load_repertoire, out_folder,
                     read_history, repertoire_config)
from .evaluate import DEFAULT_SIZES, ChainStudy, check_methods, comparison_table, evaluate_chaining
from .figures import plot_late_climb, plot_sweep
from .metrics import direction_spread, mean_pairwise_iou, mean_stroke_length, ring_alignment_test, stroke_angles
from .stats import difference_text, sign_flip_test, spearman_rho
from .sweep import PAPER_BETAS, Jobs, parallel_map, prepare_run, run_one, sweep_beta
from .threads import one_blas_thread
from .world import PrimitiveWorld, make_env

PAPER_LETTERS = ("c", "h", "l", "s", "r")
#: Five letters drawn (not chosen) from those the paper's set leaves out: e g n o q.
OTHER_LETTERS = tuple(sorted(str(L) for L in np.random.default_rng(0).choice(
    [L for L in LETTERS if L not in PAPER_LETTERS], 5, replace=False)))


#: Thresholds of every verdict, fixed before any run of this module.
TARGETS: dict[str, float] = {
    "index_error": 0.75,         # final mean cyclic |i_w - k| of the default (goal) form at most this
    "complexity_fraction": 0.10,  # final complexity at most this fraction of the initial one
    "distinct_fraction": 0.9,     # at least this fraction of the n filters win a primitive
    "iou_vs_random": 1.5,         # mean pairwise IoU at most this times the random repertoires' mean
    "spread_vs_random": 1.0,      # direction spread at most this times the random repertoires' mean
    "r1_plateau_tolerance": 0.10,  # R1: inaccuracy of the last 4% at most 10% above its lowest later bin
    "r2_rho": -0.8,               # R2: Spearman rho(beta, mean index error) over beta <= 1 at most this
    "r3_alignment": 0.5,          # R3: ring alignment R of the mean at least this ...
    "r3_alpha": 0.05,             # ... and the permutation p of every seed below this
    "r4_alpha": 0.05,             # R4: two-sided pooled sign-flip p below this, learned lower
    "size_rho": -0.8,             # learned complexity against n: Spearman rho at most this
}

#: How each control decides a default or an explanation, fixed before any run of this module.
DECISIONS: dict[str, str] = {
    "step_scaling": ("'probe' becomes the default iff its final free energy (noise-free, complexity + "
                     "inaccuracy) is lower than that of 'unit' (the default when this rule was written) on every "
                     "seed; otherwise 'unit' stays"),
    "update_order": "measured and reported only: the default stays 'interleaved' whatever the result",
    "h_ambiguity": ("the 'h' gap is put on the ambiguity term iff, with --ambiguity none, the learned repertoires' "
                    "mean final complexity of 'h' minus that of 'r' (over sizes and repertoires) is below half "
                    "of the tempered one; otherwise the ambiguity term does not explain it"),
}

#: The learning variants, each spelt out in full so that its runs do not depend on the defaults.  One of
#: them is the default protocol (:func:`default_variant`); the claims of section II are measured on it.
VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "unit_step": {"search": {"step_scaling": "unit", "update_order": "interleaved"}},
    "probe_step": {"search": {"step_scaling": "probe", "update_order": "interleaved"}},
    "paper_order": {"search": {"step_scaling": "unit", "update_order": "paper"}},
}
#: Paired controls: (variant, reference, what is compared).
CONTROLS = (("paper_order", "unit_step", "the paper's update order against the interleaved one (unit step)"),
            ("probe_step", "unit_step", "the probe-scaled step against the unit step"))
#: The final measures each control compares.
CONTROL_MEASURES = ("free_energy", "complexity", "inaccuracy", "mean_index_error")


def default_variant() -> str:
    """The variant whose settings are the default protocol's."""
    return next(v for v, change in VARIANTS.items() if RunConfig().replace(**change) == RunConfig())


LETTER_SIZES = (0.5, 1.0)


@dataclasses.dataclass(frozen=True)
class Scale:
    """How big the study is.  ``full`` is the paper's protocol; ``quick`` and ``smoke`` run the same stages small."""

    name: str
    primitives: int
    iterations: int
    seeds: int
    betas: tuple[float, ...]
    sweep_seeds: int
    sweep_iterations: int
    sizes: tuple[int, ...]
    repertoires: int
    chain_iterations: int
    random_draws: int
    permutations: int = 999


SCALES: dict[str, Scale] = {
    "full": Scale("full", 50, 20_000, 5, PAPER_BETAS, 3, 20_000, DEFAULT_SIZES, 10, 20_000, 10),
    "quick": Scale("quick", 10, 1000, 5, (2 ** -5, 2 ** -2, 1.0, 8.0), 2, 400, (5, 10), 3, 400, 10),
    "smoke": Scale("smoke", 6, 100, 2, (0.25, 0.5, 1.0), 1, 60, (4,), 2, 60, 2, 99),
}


def _progress(stages: int):
    """``stage(text)``: one line per stage on stderr, ``[i/stages]`` and the elapsed time."""
    t0, count = time.perf_counter(), itertools.count(1)
    return lambda text: print(f"[{next(count)}/{stages}] {time.perf_counter() - t0:7.0f} s  {text}",
                              file=sys.stderr, flush=True)


def _measure(world, reservoir, x: np.ndarray, T: int, rng: np.random.Generator, permutations: int) -> dict[str, float]:
    images, paths = world.observe_paths(reservoir.run(x, T))
    angles = stroke_angles(paths)
    return {"mean_pairwise_iou": mean_pairwise_iou(images), "direction_spread": direction_spread(angles),
            "stroke_length": mean_stroke_length(paths, 1, 1.0),  # metres: one "pixel" per metre
            **{f"topology_{k}": v for k, v in ring_alignment_test(angles, rng, permutations).items()}}


def measure_run(task: tuple[str, int, int]) -> dict[str, Any]:
    """Worker: diversity, stroke length and R3 of a run's repertoire and of ``draws`` random ones on its
    reservoir, cached in the run folder's ``measures.json``."""
    folder, draws, permutations = Path(task[0]), int(task[1]), int(task[2])
    cache = folder / "measures.json"
    settings = {"random_draws": draws, "permutations": permutations}
    if cache.is_file():
        old = json.loads(cache.read_text())
        if old.get("settings") == settings:
            return old
    rep = load_repertoire(folder / "repertoire.npz")
    cfg = repertoire_config(rep)
    T = cfg.search.steps
    with make_env(cfg) as env, one_blas_thread():
        world = PrimitiveWorld(env)
        learned = _measure(world, rep.reservoir, rep.x, T, np.random.default_rng([cfg.seed, 12]), permutations)
        draw_rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 11]))
        perm_rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 13]))
        random = [_measure(world, rep.reservoir, draw_rng.normal(0.0, 1.0, size=rep.x.shape), T, perm_rng,
                           permutations) for _ in range(draws)]
    out = {"settings": settings, "learned": learned, "random_draws": random,
           "random_mean": {k: float(np.mean([r[k] for r in random])) for k in learned},
           "random_sd": {k: float(np.std([r[k] for r in random], ddof=1)) if draws > 1 else math.nan for k in learned}}
    fio.write_json(cache, out)
    return out


def history_summary(folder: Path, bins: int = 50) -> dict[str, Any]:
    """R1's numbers from a run's ``history.csv``: binned curves, the fall and the late climb."""
    data = read_history(folder)
    inacc, comp, sigma = data["inaccuracy"], data["complexity"], data["sigma"]
    E = inacc.size
    w = max(1, E // 25)  # 4% of E
    edges = np.linspace(0, E, bins + 1).astype(int)
    starts = edges[:-1]
    binned_inacc, binned_comp = (np.array([v[a:b].mean() for a, b in zip(starts, edges[1:])]) for v in (inacc, comp))
    after = starts >= int(0.6 * E)
    lowest = float(binned_inacc[after].min())
    at_floor = np.flatnonzero(sigma <= 1.05 * float(sigma.min()))
    last_inacc = float(inacc[-w:].mean())
    return {"inaccuracy_at_0.6E": float(inacc[max(0, int(0.6 * E) - w // 2):int(0.6 * E) + w // 2].mean()),
            "inaccuracy_last_4pct": last_inacc, "complexity_first_4pct": float(comp[:w].mean()),
            "complexity_last_4pct": float(comp[-w:].mean()), "inaccuracy_lowest_bin_after_0.6E": lowest,
            "lowest_bin_start": int(starts[after][int(np.argmin(binned_inacc[after]))]),
            "late_climb_nats": last_inacc - lowest, "sigma_floor_from": int(at_floor[0]) if at_floor.size else E,
            "bin_starts": starts.tolist(), "binned_inaccuracy": binned_inacc.tolist(),
            "binned_complexity": binned_comp.tolist()}


def _evaluation(out: Path, name: str, scale: Scale, letters: tuple[str, ...], workers: int, backend: str,
                address: str | None, data: str | CharacterTrajectories | None, rerun: bool,
                ambiguity: str = "tempered", letter_size: float | None = None,
                methods: list[str] | None = None) -> dict[str, Any]:
    """One chaining evaluation in ``out/chaining/<name>``, reused when its settings match; ``methods`` makes it
    the comparison of those kinds of repertoire (``evaluate-chaining --methods``)."""
    folder = out / "chaining" / name
    size = DEFAULT_LETTER_SIZE if letter_size is None else letter_size
    want = {"sizes": list(scale.sizes), "repertoires": scale.repertoires, "letters": list(letters),
            "iterations": scale.chain_iterations, "ambiguity": ambiguity, "letter_size": size, "classes": "paper"}
    if methods is not None:
        want["methods"] = list(methods)
    done = folder / "chaining.json"
    if done.is_file():
        old = json.loads(done.read_text())
        if {k: old.get(k) for k in want} == want:
            return old
    base = RunConfig().replace(search={"iterations": scale.chain_iterations})
    study = ChainStudy(sizes=tuple(scale.sizes), repertoires=scale.repertoires, letters=tuple(letters),
                       model="classes", classes="paper", steps=5, ambiguity=ambiguity, letter_size=size,
                       methods=None if methods is None else tuple(methods))
    evaluate_chaining(base, study, folder, Jobs(workers, backend, address, progress=True), data,
                      learned_dir=out / "chaining" / "learned", rerun=rerun)
    return json.loads(done.read_text())  # as a resumed study reads it (no wall times), so report.json repeats


def run_study(out: Path, scale: Scale, workers: int, backend: str = "process", address: str | None = None,
              data: str | CharacterTrajectories | None = None, rerun: bool = False, command: str = "",
              methods: list[str] | None = None) -> dict[str, Any]:
    """Every stage, then the report; returns ``report.json``'s content.  ``methods`` adds a stage: the
    comparison of those kinds of repertoire on the paper's letters (``chaining/comparison``)."""
    plan = [("paper_letters", PAPER_LETTERS, "tempered", None), ("other_letters", OTHER_LETTERS, "tempered", None),
            ("ambiguity_none", PAPER_LETTERS, "none", None)]  # (name, letters, ambiguity, letter size)
    plan += [(f"letter_size_{s:g}", PAPER_LETTERS, "tempered", s) for s in LETTER_SIZES]
    plan += [("comparison", PAPER_LETTERS, "tempered", None)] if methods is not None else []
    stage = _progress(5 + len(plan))
    base = RunConfig().replace(search={"primitives": scale.primitives, "iterations": scale.iterations})
    keys = [(variant, s) for variant in VARIANTS for s in range(scale.seeds)]
    tasks = [prepare_run(out / "learning" / variant / f"seed_{s}",
                         base.replace(seed=s, reservoir={"seed": s}, **VARIANTS[variant]), rerun)
             for variant, s in keys]
    stage(f"learning: {len(tasks)} runs ({len(VARIANTS)} variants x {scale.seeds} seeds, "
          f"n = {scale.primitives}, E = {scale.iterations})")
    metrics = parallel_map(run_one, tasks, workers, backend, address, "learning runs")
    stage(f"measures: diversity, stroke length and R3 of {len(tasks)} repertoires and "
          f"{scale.random_draws} random ones each")
    measures = parallel_map(measure_run, [(t[1], scale.random_draws, scale.permutations) for t in tasks], workers,
                            backend, address, "repertoires measured")
    learning = {}
    for (variant, s), (_, folder), m, ms in zip(keys, tasks, metrics, measures):
        learning.setdefault(variant, []).append({"seed": s, "folder": folder, "initial": m["initial"],
                                                 "final": m["final"], "wall_seconds": m["wall_seconds"],
                                                 "measures": ms, "history": history_summary(Path(folder))})
    sweeps = {}
    for form in ("goal", "winner"):
        stage(f"beta sweep, {form}: {len(scale.betas)} betas x {scale.sweep_seeds} seeds, E = {scale.sweep_iterations}")
        base = RunConfig().replace(search={"primitives": scale.primitives, "iterations": scale.sweep_iterations},
                                   free_energy={"inaccuracy": form})
        sweeps[form] = sweep_beta(base, scale.betas, scale.sweep_seeds, out / f"sweep_{form}", workers, 0, backend,
                                  address, rerun, "runs")
    chaining = {}
    sizes = f"sizes {' '.join(map(str, scale.sizes))} x {scale.repertoires} repertoires"
    for name, letters, ambiguity, size in plan:
        what = f"comparison of {','.join(methods)}" if name == "comparison" else f"chaining, {name}"
        stage(f"{what}: {sizes}, letters {' '.join(letters)}")
        chaining[name] = _evaluation(out, name, scale, letters, workers, backend, address, data, rerun, ambiguity,
                                     size, methods if name == "comparison" else None)
    comparison = chaining.pop("comparison", None)
    stage("report")
    report = build_report(scale, learning, sweeps, chaining, command)
    if comparison is not None:
        report["comparison"] = {"methods": comparison["methods"], "table": comparison_table(comparison),
                                "folder": str(out / "chaining" / "comparison")}
    write_report(out, report, sweeps)
    return report


def _check(name: str, values: list[float], threshold: float, below: bool) -> dict[str, Any]:
    """A target on the mean and on the worst seed: ``below`` means the value must be <= threshold."""
    v = np.asarray(values, dtype=float)
    worst = float(v.max() if below else v.min())
    ok = (lambda x: x <= threshold) if below else (lambda x: x >= threshold)
    return {"target": name, "mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else math.nan,
            "worst": worst, "per_seed": v.tolist(), "threshold": threshold, "direction": "<=" if below else ">=",
            "pass_mean": bool(ok(float(v.mean()))), "pass_worst": bool(ok(worst))}


def _grade(checks: list[dict[str, Any]], core: int) -> str:
    """``reproduces`` if every check passes on the mean and the worst seed; ``partly`` if the first ``core``
    checks pass on the mean; else ``not reproduced``."""
    if all(c["pass_mean"] and c["pass_worst"] for c in checks):
        return "reproduces"
    if all(c["pass_mean"] for c in checks[:core]):
        return "partly"
    return "not reproduced"


def learning_targets(runs: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """Section II's targets for the default variant, each on the mean over seeds and on the worst seed."""
    def vs_random(key: str) -> list[float]:
        return [r["measures"]["learned"][key] / r["measures"]["random_mean"][key] for r in runs]

    return [
        _check("mean index error", [r["final"]["mean_index_error"] for r in runs], TARGETS["index_error"], True),
        _check("complexity, final / initial", [r["final"]["complexity"] / r["initial"]["complexity"] for r in runs],
               TARGETS["complexity_fraction"], True),
        _check("distinct winners / n", [r["final"]["distinct_winners"] / n for r in runs],
               TARGETS["distinct_fraction"], False),
        _check("mean pairwise IoU / random", vs_random("mean_pairwise_iou"), TARGETS["iou_vs_random"], True),
        _check("direction spread / random", vs_random("direction_spread"), TARGETS["spread_vs_random"], True),
    ]


def r1_verdict(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """R1: inaccuracy and complexity fall, and inaccuracy then stays near its floor (no late climb)."""
    h = [r["history"] for r in runs]
    checks = [
        _check("inaccuracy, last 4% minus around 0.6E (nats)",
               [x["inaccuracy_last_4pct"] - x["inaccuracy_at_0.6E"] for x in h], 0.0, True),
        _check("complexity, last 4% / first 4%", [x["complexity_last_4pct"] / x["complexity_first_4pct"] for x in h],
               1.0, True),
        _check("plateau: last-4% inaccuracy / lowest later bin",
               [x["inaccuracy_last_4pct"] / x["inaccuracy_lowest_bin_after_0.6E"] for x in h],
               1.0 + TARGETS["r1_plateau_tolerance"], True),
    ]
    return {"verdict": _grade(checks, 2), "checks": checks}


def r2_verdict(sweep: dict[str, Any]) -> dict[str, Any]:
    """R2: the index error falls with beta over beta <= 1 (Spearman rho), on the mean curve and every seed."""
    entries = sorted((e for e in sweep["betas"].values() if e["beta"] <= 1.0), key=lambda e: e["beta"])
    betas = [e["beta"] for e in entries]
    seeds = sweep["seeds"]
    per_seed = [spearman_rho(betas, [next(r["mean_index_error"] for r in e["runs"] if r["seed"] == s) for e in entries])
                for s in seeds]
    mean_rho = spearman_rho(betas, [e["mean"]["mean_index_error"] for e in entries])
    check = _check("Spearman rho over beta <= 1", per_seed, TARGETS["r2_rho"], True)
    check["mean"] = mean_rho  # the rho of the mean curve, as the paper's figure shows it
    check["pass_mean"] = bool(mean_rho <= TARGETS["r2_rho"])
    verdict = (_grade([check], 1) if math.isfinite(mean_rho)
               else "not measured (rho undefined: fewer than 3 betas <= 1, or a flat curve)")
    return {"verdict": verdict, "checks": [check]}


def r3_verdict(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Reproduces: every seed's permutation p below the level and R at least the threshold on the mean and the
    worst seed; partly: every p below the level but R short of it."""
    p = _check("permutation p", [r["measures"]["learned"]["topology_p_value"] for r in runs], TARGETS["r3_alpha"],
               True)
    p["pass_mean"] = p["pass_worst"] = bool(p["worst"] < TARGETS["r3_alpha"])
    checks = [p, _check("ring alignment R", [r["measures"]["learned"]["topology_alignment"] for r in runs],
                        TARGETS["r3_alignment"], False)]
    return {"verdict": _grade(checks, 1), "checks": checks,
            "directions": [r["measures"]["learned"]["topology_direction"] for r in runs],
            "random_alignment_mean": float(np.mean([r["measures"]["random_mean"]["topology_alignment"] for r in runs]))}


def r4_verdict(evaluation: dict[str, Any]) -> dict[str, Any]:
    """Learned lower than random at every size, and pooled, by the clustered tests of ``chaining.json``."""
    st = evaluation["statistics"]["complexity"]
    sizes = evaluation["sizes"]
    diffs = {str(n): st["per_size"][str(n)]["mean_difference"] for n in sizes}
    pooled = st["pooled"]
    lower_everywhere = all(d < 0 for d in diffs.values())
    significant = pooled["sign_flip_p"] < TARGETS["r4_alpha"]
    if significant and pooled["mean_difference"] > 0:
        verdict = "reversed: random lower"
    elif significant and lower_everywhere:
        verdict = "reproduces"
    elif significant:
        verdict = "partly: pooled learned lower, not at every size"
    else:
        verdict = "not reproduced: no pooled difference at the 5% level"
    learned = [st["per_size"][str(n)]["learned"]["mean"] for n in sizes]
    trend = spearman_rho(sizes, learned)
    return {"verdict": verdict, "mean_difference_by_size": diffs, "learned_lower_at_every_size": lower_everywhere,
            "pooled": pooled, "size_trend_rho": trend,
            "size_trend": ("not measured (rho undefined: fewer than 3 sizes)" if not math.isfinite(trend)
                           else "learned complexity falls with n" if trend <= TARGETS["size_rho"]
                           else "no clear fall with n")}


def _paired_control(base: list[dict[str, Any]], other: list[dict[str, Any]], key: str) -> dict[str, Any]:
    a = np.array([r["final"][key] for r in base])
    b = np.array([r["final"][key] for r in other])
    d = b - a
    return {"reference": a.tolist(), "variant": b.tolist(), "difference": d.tolist(),
            "mean_difference": float(d.mean()), "variant_lower_on": int(np.sum(d < 0)), "seeds": int(d.size),
            "sign_flip_p": sign_flip_test(d, np.random.default_rng(0))}


def controls(learning: dict[str, list], chaining: dict[str, dict]) -> dict[str, Any]:
    """The paired :data:`CONTROLS`, the late climb, and the :data:`DECISIONS` on step scaling and ambiguity."""
    out: dict[str, Any] = {}
    for variant, ref, what in CONTROLS:
        out[variant] = {key: _paired_control(learning[ref], learning[variant], key) for key in CONTROL_MEASURES}
        out[variant].update(reference=ref, what=what)
    out["late_climb_nats"] = {v: [r["history"]["late_climb_nats"] for r in runs] for v, runs in learning.items()}
    out["topology_alignment"] = {v: [r["measures"]["learned"]["topology_alignment"] for r in runs]
                                 for v, runs in learning.items()}
    fe = out["probe_step"]["free_energy"]
    out["step_scaling_decision"] = ("probe" if fe["variant_lower_on"] == fe["seeds"] and fe["seeds"] > 0 else "unit")

    def h_gap(ev):
        pl = ev["per_letter"]
        mean = {L: float(np.mean([v for n in ev["sizes"] for v in pl[str(n)][L]["learned"]])) for L in ev["letters"]}
        return mean["h"] - mean["r"], mean

    g_t, m_t = h_gap(chaining["paper_letters"])
    g_n, m_n = h_gap(chaining["ambiguity_none"])
    out["ambiguity"] = {"h_minus_r_tempered": g_t, "h_minus_r_none": g_n, "letter_means_tempered": m_t,
                        "letter_means_none": m_n, "explains_h": bool(abs(g_n) < 0.5 * abs(g_t))}
    return out


def build_report(scale: Scale, learning: dict[str, list], sweeps: dict[str, dict], chaining: dict[str, dict],
                 command: str = "") -> dict[str, Any]:
    """``report.json``: the scale, targets, verdicts, controls and every stage's numbers."""
    name = default_variant()
    default = learning[name]
    return {
        "command": command, "commit": _commit(), "scale": dataclasses.asdict(scale), "targets": TARGETS,
        "decisions": DECISIONS, "default_variant": name,
        "verdicts": {"R1": r1_verdict(default), "R2_winner": r2_verdict(sweeps["winner"]),
                     "R2_goal": r2_verdict(sweeps["goal"]), "R3": r3_verdict(default),
                     "R4": r4_verdict(chaining["paper_letters"]),
                     "R4_other_letters": r4_verdict(chaining["other_letters"])},
        "learning_targets": learning_targets(default, scale.primitives),
        "controls": controls(learning, chaining),
        "chaining_controls": {name: r4_verdict(ev) for name, ev in chaining.items()},
        "learning": learning,
        "sweeps": sweeps,
        "chaining": {name: {k: v for k, v in ev.items() if k != "chains"} for name, ev in chaining.items()},
    }


def _commit() -> str:
    """The git commit of this source tree, marked when it has uncommitted changes, or ``unknown``."""
    here = Path(__file__).resolve().parents[2]
    try:
        proc = subprocess.run(["git", "-C", str(here), "describe", "--always", "--abbrev=40", "--exclude=*",
                               "--dirty= (with uncommitted changes)"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return proc.stdout.strip() if proc.returncode == 0 else "unknown"


def _f(x: Any, digits: int = 3) -> str:
    """A number in a table of ``report.md``: a dash when missing or not finite, yes/no, integers whole."""
    if x is None or isinstance(x, float) and not math.isfinite(x):
        return "—"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{x:.{digits}g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"


def _table(header: tuple[str, ...], rows: list) -> list[str]:
    """The lines of a markdown table."""
    lines = ["| " + " | ".join(cells) + " |" for cells in (header, *rows)]
    return lines[:1] + ["|" + "---|" * len(header)] + lines[1:]


def _check_rows(checks: list[dict[str, Any]]) -> list[str]:
    return _table(("target", "mean (sd)", "worst seed", "each seed", "threshold", "mean passes", "worst passes"),
                  [(c["target"], f"{_f(c['mean'])} ({_f(c['sd'], 2)})", _f(c["worst"]),
                    ", ".join(_f(v) for v in c["per_seed"]), f"{c['direction']} {_f(c['threshold'])}",
                    _f(c["pass_mean"]), _f(c["pass_worst"])) for c in checks])


def _chain_rows(ev: dict[str, Any]) -> list[str]:
    st, hits = ev["statistics"]["complexity"], ev["statistics"]["hit"]
    rows = []
    for n in map(str, ev["sizes"]):
        e, h = st["per_size"][n], hits["per_size"][n]
        rows.append((n, _f(e["learned"]["mean"]), _f(e["random"]["mean"]), difference_text(e), _f(e["sign_flip_p"]),
                     _f(e["effect_size"], 2), _f(e["units_for_power_0.8"]),
                     f"{h['learned']['mean']:.2f} : {h['random']['mean']:.2f}"))
    p = st["pooled"]
    return _table(("n", "learned", "random", "learned − random [bootstrap 95%]", "sign-flip p", "d",
                   "repertoires for power 0.8", "hits learned : random"), rows) + [
        f"| pooled ({p['units']} repertoires) | | | {difference_text(p)} | {_f(p['sign_flip_p'])} | "
        f"{_f(p['effect_size'], 2)} | {_f(p['units_for_power_0.8'])} | |"]


def report_markdown(r: dict[str, Any]) -> str:
    """``report.md``: the verdicts, then each claim's numbers and figures, then the controls."""
    sc, v, ctl = r["scale"], r["verdicts"], r["controls"]
    L: list[str] = ["# fep-bullet: the study, as `fep-bullet reproduce` measured it", "",
                    "```bash", r["command"] or "fep-bullet reproduce", "```", "",
                    f"Commit `{r['commit']}`.  Scale `{sc['name']}`: learning n = {sc['primitives']}, "
                    f"E = {sc['iterations']}, seeds 0-{sc['seeds'] - 1}; beta sweeps {len(sc['betas'])} betas x "
                    f"{sc['sweep_seeds']} seeds at E = {sc['sweep_iterations']}; chaining sizes "
                    f"{', '.join(map(str, sc['sizes']))} x {sc['repertoires']} repertoires at E = "
                    f"{sc['chain_iterations']}; {sc['random_draws']} random repertoires per seed; "
                    f"{sc['permutations']} permutations per R3 test.", "",
                    "Thresholds and decision rules (`fep_bullet/experiments/reproduce.py`, `TARGETS` and "
                    "`DECISIONS`) were written before the first run.", "", "## Verdicts", ""]
    L += _table(("claim", "verdict"), [
        ("R1, training curves fall then plateau", v["R1"]["verdict"]),
        ("R2, index error falls with beta, `winner` (printed) form", v["R2_winner"]["verdict"]),
        ("R2, same with the default `goal` form", v["R2_goal"]["verdict"]),
        ("R3, stroke direction follows the ring", v["R3"]["verdict"]),
        ("R4, learned beats random for chaining (paper letters)", v["R4"]["verdict"]),
        (f"R4 on other letters ({' '.join(r['chaining']['other_letters']['letters'])})",
         v["R4_other_letters"]["verdict"])]) + [""]
    L += [f"## Section II: learning over seeds (the default protocol: variant `{r['default_variant']}`)", ""]
    L += _check_rows(r["learning_targets"]) + [""]
    rb = r["learning"][r["default_variant"]]
    L += [f"Random baselines: mean (sd over {sc['random_draws']} draws) of each seed's random repertoires, "
          "then the mean over seeds.", ""]
    L += _table(("measure", "learned (mean over seeds)", "random", "sd of the draws"),
                [(k, *(_f(float(np.mean([x["measures"][part][k] for x in rb])))
                       for part in ("learned", "random_mean", "random_sd")))
                 for k in ("mean_pairwise_iou", "direction_spread", "stroke_length", "topology_alignment")])
    L += ["", "### R1: training curves", ""] + _check_rows(v["R1"]["checks"])
    L += ["", "![training curves, seed 0](figures/training_curves_seed0.png)", "",
          "![late climb of inaccuracy, by variant](figures/late_climb.png)", ""]
    L += ["### R3: ring alignment (rotation-invariant; permutation test)", ""] + _check_rows(v["R3"]["checks"])
    L += ["", f"Turning direction s per seed: {v['R3']['directions']}; random repertoires' mean R: "
          f"{_f(v['R3']['random_alignment_mean'])}.", "", "![primitives, seed 0](figures/primitives_seed0.png)", ""]
    L += ["## R2: beta sweeps", ""]
    for form in ("winner", "goal"):
        s = r["sweeps"][form]
        entries = sorted(s["betas"].values(), key=lambda e: e["beta"])
        L += [f"`{form}`: mean index error (s.e. over {len(s['seeds'])} seeds) by beta", ""]
        L += _table(("beta", *(f"{e['beta']:g}" for e in entries)),
                    [(name, *(f"{e[key]['mean_index_error']:.2f}" for e in entries))
                     for name, key in (("mean", "mean"), ("s.e.", "sem"))]) + [""]
        L += _check_rows(v[f"R2_{form}"]["checks"]) + [""]
    L += ["![beta sweeps](figures/beta_sweep.png)", ""]
    L += ["## R4: chaining, learned against random", "",
          "Unit: the repertoire (its letters' mean); every size has reservoirs of its own; each learned repertoire "
          "is paired with a random one on the same reservoir.", ""]
    for name, ev in r["chaining"].items():
        cv = r["chaining_controls"][name]
        L += [f"### {name}: letters {' '.join(ev['letters'])}, ambiguity {ev['ambiguity']}, letter size "
              f"{ev['letter_size']:g} m", ""] + _chain_rows(ev)
        L += ["", f"Verdict: {cv['verdict']}; learned complexity against n: {cv['size_trend']} "
              f"(rho {_f(cv['size_trend_rho'], 2)}).", "", f"![chaining, {name}](figures/chaining_{name}.png)", ""]
    L += ["## Controls", ""]
    for variant, ref, what in CONTROLS:
        c = ctl[variant]
        L += [f"### `{variant}` against `{ref}`: {what}, paired by seed", ""]
        L += _table(("final measure (noise-free)", ref, variant, f"{variant} − {ref}", f"{variant} lower on",
                     "sign-flip p"),
                    [(key, _f(float(np.mean(e["reference"]))), _f(float(np.mean(e["variant"]))),
                      f"{e['mean_difference']:+.3f}", f"{e['variant_lower_on']}/{e['seeds']}", _f(e["sign_flip_p"]))
                     for key, e in c.items() if key in CONTROL_MEASURES])
        L.append("")
    L += ["Late climb (inaccuracy of the last 4% of training minus its lowest bin after 0.6E, nats, per seed) and R3 "
          "alignment per seed:", ""]
    L += _table(("variant", "late climb", "R3 alignment"),
                [(name, ", ".join(map(_f, ctl["late_climb_nats"][name])),
                  ", ".join(map(_f, ctl["topology_alignment"][name]))) for name in ctl["late_climb_nats"]])
    amb = ctl["ambiguity"]
    L += ["", f"Step-scaling decision ({DECISIONS['step_scaling']}): **{ctl['step_scaling_decision']}**.", "",
          f"Ambiguity control: h − r learned complexity {amb['h_minus_r_tempered']:+.3f} nats "
          f"(tempered), {amb['h_minus_r_none']:+.3f} (none). Rule: {DECISIONS['h_ambiguity']}. "
          f"Result: the ambiguity term {'explains' if amb['explains_h'] else 'does not explain'} "
          "the 'h' gap.", ""]
    L += _table(("letter", "learned, tempered ambiguity", "learned, no ambiguity"),
                [(letter, _f(value), _f(amb["letter_means_none"][letter]))
                 for letter, value in amb["letter_means_tempered"].items()])
    L.append("")
    return "\n".join(L) + "\n"


def write_report(out: Path, report: dict[str, Any], sweeps: dict[str, dict]) -> None:
    """``report.json``, ``report.md`` and ``figures/``."""
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    runs = report["learning"][report["default_variant"]]
    for run, name in itertools.product(runs, ("training_curves", "primitives")):
        shutil.copyfile(Path(run["folder"]) / f"{name}.png", figs / f"{name}_seed{run['seed']}.png")
    plot_sweep(sweeps["winner"], figs / "beta_sweep.png", others=(sweeps["goal"],))
    for name in report["chaining"]:
        shutil.copyfile(out / "chaining" / name / "chaining.png", figs / f"chaining_{name}.png")
    plot_late_climb(report, figs / "late_climb.png")
    text = report_markdown(report)
    if "comparison" in report:
        shutil.copyfile(Path(report["comparison"]["folder"]) / "comparison.png", figs / "comparison.png")
        text += (f"\n## Comparison of repertoire kinds (`--methods`)\n\nEach method minus fep, paired on the same "
                 f"reservoirs (figures/comparison.png):\n\n```\n{report['comparison']['table']}\n```\n")
    fio.write_json(out / "report.json", report)
    fio.write_text(out / "report.md", text)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    scale = SCALES["quick" if args.quick else args.scale]
    least = {"seeds": 2, "sweep_seeds": 1, "sweep_iterations": 1, "repertoires": 2, "chain_iterations": 1}
    at_least(**{key: (getattr(args, key), n) for key, n in least.items()}, workers=(args.workers, 1))
    changes: dict[str, Any] = {key: getattr(args, key) for key in least if getattr(args, key) is not None}
    if args.sizes is not None:
        if min(args.sizes) < 2:
            raise ConfigError(f"--sizes must all be >= 2, got {args.sizes}.")
        distinct("sizes", args.sizes)
        changes["sizes"] = tuple(args.sizes)
    if changes:
        scale = dataclasses.replace(scale, name=f"{scale.name}, changed: {', '.join(sorted(changes))}", **changes)
    methods = check_methods(args.methods)
    check_backend(args.backend, args.address)
    out = out_folder(args.out)  # an interrupted study resumes in it
    data = load(args.data)  # read now, not after hours of learning, although only the chaining stages use it
    out.mkdir(parents=True, exist_ok=True)
    flags = [f"--out {out}", "--quick" if args.quick else f"--scale {args.scale}"]
    flags += [f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, tuple) else v}"
              for k, v in changes.items()]
    flags += [f"--workers {args.workers}"] + ([f"--backend {args.backend}"] if args.backend != "process" else [])
    if methods is not None:
        flags.append(f"--methods {','.join(methods)}")
    r = run_study(out, scale, args.workers, args.backend, args.address, data, args.rerun,
                  "fep-bullet reproduce " + " ".join(flags), methods)
    for claim, entry in r["verdicts"].items():
        print(f"{claim}: {entry['verdict']}")
    print(f"step scaling decision: {r['controls']['step_scaling_decision']}; wrote {out}/report.md, report.json "
          f"and figures/")
    return 0


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="run the whole study and write report.md, report.json and every figure")
    p.add_argument("--out", required=True, help="study folder (an interrupted study resumes in it)")
    p.add_argument("--quick", action="store_true", help="the same stages, small (a few minutes)")
    p.add_argument("--scale", choices=tuple(SCALES), default="full",
                   help="full (default, the paper's protocol), quick (= --quick) or smoke (the test suite's)")
    p.add_argument("--seeds", type=int, default=None, help="learning seeds per variant (full: 5)")
    p.add_argument("--sweep-seeds", type=int, default=None, help="seeds per beta (full: 3)")
    p.add_argument("--sweep-iterations", type=int, default=None, help="E of the beta sweeps (full: 20000)")
    p.add_argument("--repertoires", type=int, default=None, help="chaining repertoires per size (full: 10)")
    p.add_argument("--chain-iterations", type=int, default=None, help="E of the chaining repertoires (full: 20000)")
    p.add_argument("--sizes", type=int, nargs="+", default=None, help="chaining repertoire sizes (full: 10 .. 50)")
    p.add_argument("--data", default=None, help="Character Trajectories location (else $FEP_BULLET_DATA or the cache)")
    p.add_argument("--methods", default=None, metavar="fep,random,map-elites,diayn-objective",
                   help="add a stage comparing these kinds of repertoire, paired with fep (default: none)")
    add_pool_options(p, overwrite=False)
    p.set_defaults(func=_cmd_reproduce)
