"""sweep-beta: independent runs on a process pool; results do not depend on the number of workers."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fep_bullet.experiments.sweep import run_seeds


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


def test_one_worker_equals_two_workers(tmp_path):
    a = strip_times(sweep(tmp_path / "w1", 1))
    b = strip_times(sweep(tmp_path / "w2", 2))
    assert a == b
    assert set(a["betas"]) == {"0.5", "4"} and len(a["betas"]["4"]["runs"]) == 2
    assert (tmp_path / "w2" / "beta_sweep.png").stat().st_size > 0
    # The same run seeds are used for every beta (paired), drawn from the sweep's seed.
    assert a["seeds"] == run_seeds(0, 2) and len(set(a["seeds"])) == 2


def test_finished_runs_are_kept_on_resume(tmp_path):
    out = tmp_path / "w"
    first = sweep(out, 2)
    marker = next((out / "runs").iterdir()) / "metrics.json"
    stamp = marker.stat().st_mtime_ns
    again = sweep(out, 2)  # resumes: every run is finished, nothing is recomputed
    assert marker.stat().st_mtime_ns == stamp
    assert strip_times(first) == strip_times(again)


@pytest.mark.parametrize("args, fragment", [(["--betas", "0"], "--betas"), (["--seeds", "0"], "--seeds"),
                                           (["--workers", "0"], "--workers")])
def test_bad_sweep_values(tmp_path, args, fragment):
    proc = subprocess.run([sys.executable, "-m", "fep_bullet", "sweep-beta", "--out", str(tmp_path / "s"), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and fragment in proc.stderr and "Traceback" not in proc.stderr


def test_a_finished_run_of_another_config_is_refused_or_rerun(tmp_path):
    out = tmp_path / "s"

    def run(iterations, *extra):
        return subprocess.run([sys.executable, "-m", "fep_bullet", "sweep-beta", "--betas", "4", "--seeds", "1",
                               "--iterations", str(iterations), "--primitives", "4", "--workers", "1",
                               "--out", str(out), *extra], capture_output=True, text=True, timeout=600)

    assert run(60).returncode == 0
    refused = run(40)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert "search.iterations (60 there, 40 asked for)" in refused.stderr and "--rerun" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    assert json.loads((out / "beta_sweep.json").read_text())["iterations"] == 60  # nothing was touched
    assert run(40, "--rerun").returncode == 0
    assert json.loads((out / "beta_sweep.json").read_text())["iterations"] == 40
    run_dir = next((out / "runs").iterdir())
    assert json.loads((run_dir / "metrics.json").read_text())["iterations"] == 40
