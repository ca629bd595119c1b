"""sweep-beta: independent runs on a process pool; results do not depend on the number of workers."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fep_bullet.experiments.sweep import parallel_map, run_seeds

from helpers import assert_png_drawn, assert_user_error, run_main, square_after


def sweep(out, workers: int) -> dict:
    proc = subprocess.run([sys.executable, "-m", "fep_bullet", "sweep-beta", "--betas", "0.5", "4", "--seeds", "2",
                           "--iterations", "120", "--primitives", "6", "--workers", str(workers),
                           "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "beta_sweep.json").read_text())


def strip_times(s: dict) -> dict:
    for entry in s["betas"].values():
        for run in entry["runs"]:
            run.pop("wall_seconds")
    return s


def test_parallel_map_returns_results_in_task_order_when_they_finish_out_of_order(tmp_path):
    # Task 0 waits in one worker until the other worker has finished tasks 1-5: the pool's completion
    # order is not the task order, and the results still come back in task order.
    tasks = [(0, str(tmp_path / "two"), (1, 2, 3, 4, 5))] + [(x, str(tmp_path / "two"), ()) for x in range(1, 6)]
    (tmp_path / "two").mkdir()
    out = parallel_map(square_after, tasks, workers=2)
    assert [value for value, _ in out] == [0, 1, 4, 9, 16, 25]
    finished = [stamp for _, stamp in out]
    assert finished[0] > max(finished[1:])  # task 0 really finished last
    (tmp_path / "one").mkdir()
    in_order = [(x, str(tmp_path / "one"), tuple(range(x))) for x in range(6)]  # each waits for those before it
    assert [value for value, _ in parallel_map(square_after, in_order, workers=1)] == [0, 1, 4, 9, 16, 25]


@pytest.mark.slow
def test_one_worker_equals_two_workers(tmp_path):
    a = strip_times(sweep(tmp_path / "w1", 1))
    b = strip_times(sweep(tmp_path / "w2", 2))
    assert a == b
    assert set(a["betas"]) == {"0.5", "4"} and len(a["betas"]["4"]["runs"]) == 2
    assert_png_drawn(tmp_path / "w2" / "beta_sweep.png", figsize=(5.5, 3.6))
    # The same run seeds are used for every beta (paired), drawn from the sweep's seed.
    assert a["seeds"] == run_seeds(0, 2) and len(set(a["seeds"])) == 2


def _small_sweep(capsys, out, iterations: int = 40, *extra: str):
    return run_main(capsys, "sweep-beta", "--betas", "4", "--seeds", "1", "--iterations", str(iterations),
                    "--primitives", "4", "--workers", "1", "--out", str(out), *extra)


def test_finished_runs_are_kept_on_resume(tmp_path, capsys):
    out = tmp_path / "w"
    assert _small_sweep(capsys, out).returncode == 0
    first = json.loads((out / "beta_sweep.json").read_text())
    marker = next((out / "runs").iterdir()) / "metrics.json"
    stamp = marker.stat().st_mtime_ns
    assert _small_sweep(capsys, out).returncode == 0  # resumes: every run is finished, nothing is recomputed
    assert marker.stat().st_mtime_ns == stamp
    assert strip_times(first) == strip_times(json.loads((out / "beta_sweep.json").read_text()))
    assert_png_drawn(out / "beta_sweep.png", figsize=(5.5, 3.6))


@pytest.mark.parametrize("args, fragment", [(["--betas", "0"], "--betas"), (["--seeds", "0"], "--seeds"),
                                           (["--workers", "0"], "--workers")])
def test_bad_sweep_values(tmp_path, capsys, args, fragment):
    assert_user_error(run_main(capsys, "sweep-beta", "--out", str(tmp_path / "s"), *args), fragment)


def test_a_finished_run_of_another_config_is_refused_or_rerun(tmp_path, capsys):
    out = tmp_path / "s"
    assert _small_sweep(capsys, out, 60).returncode == 0
    refused = _small_sweep(capsys, out, 40)
    assert_user_error(refused, "search.iterations (60 there, 40 asked for)", "--rerun")
    assert len(refused.stderr.strip().splitlines()) == 1
    assert json.loads((out / "beta_sweep.json").read_text())["iterations"] == 60  # nothing was touched
    assert _small_sweep(capsys, out, 40, "--rerun").returncode == 0
    assert json.loads((out / "beta_sweep.json").read_text())["iterations"] == 40
    run_dir = next((out / "runs").iterdir())
    assert json.loads((run_dir / "metrics.json").read_text())["iterations"] == 40
