"""``fep-bullet bench``: its JSON has every figure the README quotes, and bad values exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from helpers import assert_png_drawn, assert_user_error, run_main


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fep_bullet", "bench", *args], capture_output=True, text=True,
                          timeout=300)


@pytest.mark.slow  # the whole bench with its worker pools; --scaling below runs in the default tier
def test_bench_json_reports_the_floor_ratios_and_stage_shares():
    proc = _bench("--json", "--no-rss", "--repeats", "2", "--iterations", "40", "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["kernels"] in ("numba", "numpy")
    for key in ("floor_rollouts_per_s", "rollout_rollouts_per_s", "learning_rollouts_per_s"):
        assert r[key] > 0
    # Ratios and shares are identities of the measured rates (their values are timings: the bench prints
    # them, no test bounds them, since a loaded machine moves them anywhere).
    assert r["ratio"] == r["rollout_rollouts_per_s"] / r["floor_rollouts_per_s"]
    assert r["learning_ratio"] == r["learning_rollouts_per_s"] / r["floor_rollouts_per_s"]
    assert len(r["ratio_by_round"]) == 2 and r["learning_protocol_iterations"] == 40
    total_us = 1e6 / r["rollout_rollouts_per_s"]
    assert set(r["rollout_stage_share"]) == set(r["rollout_stage_us"]) and "other" in r["rollout_stage_share"]
    stages_us = sum(us for stage, us in r["rollout_stage_us"].items() if stage != "other")
    assert abs(r["rollout_stages_over_whole"] - stages_us / total_us) < 1e-9
    # The shares are of the whole rollout, or of the stages' sum when they took longer (a loaded machine).
    whole_us = max(total_us, stages_us)
    for stage, us in r["rollout_stage_us"].items():
        assert us >= 0 and abs(r["rollout_stage_share"][stage] - us / whole_us) < 1e-9
    assert abs(sum(r["rollout_stage_share"].values()) - 1) < 1e-12
    assert r["chaining_candidates"] == 50 and r["chaining_seconds_per_step"] > 0
    assert r["chaining_floor_multiple"] == r["chaining_seconds_per_step"] / (50 * r["floor_seconds_per_rollout"])
    # Per control step, the parts that grow with the joints, FK both ways.
    assert set(r["step_us"]) == {"command", "physics", "joint_reads", "limit_guard", "fk_per_step", "fk_batch"}
    assert all(v >= 0 for v in r["step_us"].values()) and r["step_us"]["fk_per_step"] > 0
    # (d2): the same greedy step with 2 chaining workers, against the same floor.
    assert r["chaining_workers"] == 2 and r["chaining_workers_seconds_per_step"] > 0
    assert r["chaining_workers_floor_multiple"] == r["chaining_workers_seconds_per_step"] / (
        50 * r["floor_seconds_per_rollout"])
    # (c2): the same protocol with 2 physics workers, against the same floor.
    assert r["workers"] == 2 and r["learning_workers_rollouts_per_s"] > 0
    assert r["learning_workers_ratio"] == r["learning_workers_rollouts_per_s"] / r["floor_rollouts_per_s"]
    assert len(r["learning_workers_ratio_by_round"]) == 2
    # CPU per rollout, in floor rollouts, of the main process and of the workers, and the ceiling it implies:
    # one process (c) uses no workers; with workers, the cores bound the total and the main process its share.
    assert r["learning_cpu_floor_rollouts"]["workers"] == 0 and r["learning_cpu_floor_rollouts"]["main"] > 0
    c = r["learning_workers_cpu_floor_rollouts"]
    assert c["main"] > 0 and c["workers"] > 0 and r["cores"] >= 1
    assert r["learning_workers_ceiling"] == min(r["cores"] / (c["main"] + c["workers"]), 1 / c["main"])
    c = r["chaining_workers_cpu_multiple"]
    assert c["main"] > 0 and c["workers"] > 0
    assert abs(r["chaining_workers_floor_bound"] - max(c["main"], (c["main"] + c["workers"]) / r["cores"])) < 1e-12


def test_cpu_seconds_counts_a_child_process_cpu_and_not_its_sleep():
    from fep_bullet.experiments.bench import cpu_seconds

    child = subprocess.Popen([sys.executable, "-c", "import time\nt = time.process_time()\n"
                              "while time.process_time() - t < 0.6: pass\nprint(flush=True)\ntime.sleep(30)"],
                             stdout=subprocess.PIPE, text=True)
    try:
        child.stdout.readline()  # it has burnt 0.6 s of CPU and sleeps now
        _, others = cpu_seconds([child.pid])
        assert 0.55 <= others <= 1.5  # the interpreter's start-up adds a little; the sleep adds nothing
        assert cpu_seconds([child.pid, 2 ** 22 + 7])[1] == others  # a process that is not there counts 0
    finally:
        child.kill()
        child.wait()


def test_bench_scaling_writes_json_and_png_with_every_point(tmp_path):
    proc = _bench("--scaling", "--out", str(tmp_path), "--ns", "3", "5", "--scaling-iterations", "3")
    assert proc.returncode == 0, proc.stderr
    r = json.loads((tmp_path / "scaling.json").read_text())
    assert [p["n"] for p in r["by_n"]] == [3, 5] and [p["dof"] for p in r["by_dof"]] == [2, 6, 7]
    for p in r["by_n"] + r["by_dof"]:
        assert p["seconds_per_iteration"] > 0 and p["floor_seconds_per_rollout"] > 0
        assert p["ratio_to_floor"] == 2 * p["floor_seconds_per_rollout"] / p["seconds_per_iteration"]
    assert_png_drawn(tmp_path / "scaling.png", figsize=(9, 3.6))


def test_bench_refuses_bad_values_with_exit_2(capsys):
    for args, fragment in ((("--repeats", "0"), "--repeats"), (("--iterations", "3", "--repeats", "5"), "--iterations"),
                           (("--workers", "0"), "--workers")):
        assert_user_error(run_main(capsys, "bench", "--no-rss", *args), fragment)
