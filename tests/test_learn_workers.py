"""``learn --workers N``: the rollouts' physics in N processes gives the bits of one process, through
Ctrl-C and resume too, and leaves no worker behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from controllers.reservoir import Reservoir
from fep_bullet.cli import main
from fep_bullet.config import RunConfig
from fep_bullet.experiments.pool import PhysicsPool
from fep_bullet.experiments.world import PrimitiveWorld, make_env

ARGS = ["--primitives", "6", "--iterations", "400", "--seed", "3", "--quiet", "--checkpoint-every", "20"]


def learn(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fep_bullet", "learn", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _same(a: Path, b: Path) -> None:
    assert (a / "repertoire.npz").read_bytes() == (b / "repertoire.npz").read_bytes()
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("w1") / "run"
    assert main(["learn", "--out", str(out), "--workers", "1", *ARGS]) == 0
    return out


def test_two_workers_give_the_bits_of_one(one_worker, tmp_path):
    out = tmp_path / "run"
    assert main(["learn", "--out", str(out), "--workers", "2", *ARGS]) == 0  # spawns its two workers from here
    _same(one_worker, out)


def _group_gone(pgid: int, timeout: float = 10.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
def test_ctrl_c_with_two_workers_then_resume_gives_the_same_bits(one_worker, tmp_path):
    out = tmp_path / "run"
    proc = learn("--out", str(out), "--workers", "2", *ARGS, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not (out / "checkpoint.npz").exists():
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: to the main process and its workers
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.fail("the run finished before SIGINT arrived; lengthen it")
    assert proc.returncode == 130, err
    assert "fep-bullet learn --resume" in err and "Traceback" not in err
    assert _group_gone(proc.pid), "a worker process outlived the interrupted run"
    proc = learn("--resume", str(out), "--workers", "2", "--quiet")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    _same(one_worker, out)


def test_the_pool_splits_rows_in_order_and_matches_one_process():
    cfg = RunConfig()
    env = make_env(cfg)
    try:
        reservoir = Reservoir(cfg.reservoir, env.n_joints)
        A = reservoir.run(np.random.default_rng(0).normal(size=(7, reservoir.n_units)), cfg.search.steps)
        here = PrimitiveWorld(env).observe(A)
        with PhysicsPool(cfg, 2) as pool:
            np.testing.assert_array_equal(pool(A), here)
            waits = pool.submit([A[:2], A[2:3], A[3:7]])
            np.testing.assert_array_equal(np.concatenate([w() for w in waits]), here)
            a, b, c = pool.submit([A[:2], A[2:4], A[4:]])  # a and c go to one worker; asked for out of order
            np.testing.assert_array_equal(c(), here[4:])
            np.testing.assert_array_equal(a(), here[:2])
            np.testing.assert_array_equal(b(), here[2:4])
    finally:
        env.close()


def test_a_failing_worker_is_reported_and_the_pool_stops():
    cfg = RunConfig()
    with PhysicsPool(cfg, 2) as pool:
        bad = np.zeros((1, 5, 3))  # three joints for a two-joint arm
        with pytest.raises(RuntimeError, match="physics worker 0 failed"):
            pool(bad)
        procs = list(pool._procs)
    assert not any(p.is_alive() for p in procs)
