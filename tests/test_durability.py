"""Checkpoint and resume: killed runs, resumed, end bit for bit like uninterrupted ones."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ARGS = ["--primitives", "6", "--iterations", "700", "--seed", "4", "--quiet", "--checkpoint-every", "25"]
#: A shorter run for the default tier's SIGTERM test: still about 270 iterations left after the first checkpoint.
SHORT = ["--primitives", "6", "--iterations", "300", "--seed", "4", "--quiet", "--checkpoint-every", "25"]


def learn(*args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fep_bullet", "learn", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _uninterrupted(tmp_path_factory, args: list[str]) -> Path:
    """The run of `args`, uninterrupted (in this process)."""
    from fep_bullet.cli import main

    out = tmp_path_factory.mktemp("ref") / "run"
    assert main(["learn", "--out", str(out), *args]) == 0
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return _uninterrupted(tmp_path_factory, ARGS)


@pytest.fixture(scope="module")
def short_reference(tmp_path_factory) -> Path:
    return _uninterrupted(tmp_path_factory, SHORT)


def _finish(out: Path, env: dict, args: list[str] = ARGS) -> None:
    """Resume (or restart, if the kill came before config.toml existed) until the run ends."""
    for _ in range(5):
        if (out / "config.toml").is_file():
            proc = learn("--resume", str(out), "--quiet", env=env)
        else:
            proc = learn("--out", str(out), "--overwrite", *args, env=env)
        _, err = proc.communicate(timeout=600)
        if proc.returncode == 0 and (out / "metrics.json").is_file():
            return
    raise AssertionError(f"run in {out} did not finish: {err}")


def _wait_for_checkpoint(proc: subprocess.Popen, out: Path, timeout: float = 120.0) -> None:
    """Return once the run has written its first checkpoint (training is under way)."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None and not (out / "checkpoint.npz").exists():
        time.sleep(0.005)


def _kill(proc: subprocess.Popen) -> bool:
    """SIGKILL the run if it is still running; True if the kill landed."""
    alive = proc.poll() is None
    proc.kill()
    proc.wait()
    return alive


def _same(a: Path, b: Path) -> None:
    assert (a / "repertoire.npz").read_bytes() == (b / "repertoire.npz").read_bytes()
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()
    assert not (b / "checkpoint.npz").exists() and not (b / ".lock").exists()


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_is_bit_identical(reference, tmp_path):
    rng = np.random.default_rng(20261213)
    env = dict(os.environ)
    kills = 0
    for trial in range(3):
        out = tmp_path / f"run{trial}"
        proc = learn("--out", str(out), *ARGS, env=env)
        # Two kills per trial: one into the fresh run, one into the first resume, each at a random
        # moment after training has started.
        _wait_for_checkpoint(proc, out)
        time.sleep(float(rng.uniform(0.0, 1.2)))
        kills += _kill(proc)
        if (out / "config.toml").is_file():
            proc = learn("--resume", str(out), "--quiet", env=env)
            time.sleep(float(rng.uniform(1.0, 2.0)))
            kills += _kill(proc)
        _finish(out, env)
        _same(reference, out)
    assert kills >= 3


@pytest.mark.slow
def test_sigkill_while_a_checkpoint_is_being_written(reference, tmp_path):
    env = dict(os.environ, FEP_BULLET_TEST_CHECKPOINT_DELAY="0.4")
    hit = 0
    for trial in range(2):
        out = tmp_path / f"run{trial}"
        proc = learn("--out", str(out), *ARGS, env=env)
        deadline = time.time() + 120
        # The delay comes after os.replace; kill while the next checkpoint's temporary file exists
        # (mid-write) or during the delay that follows a write.
        while time.time() < deadline and proc.poll() is None:
            if any(p.name.startswith(".checkpoint.npz.") for p in out.glob(".*")) or (
                    (out / "checkpoint.npz").exists() and trial == 1):
                proc.send_signal(signal.SIGKILL)
                hit += 1
                break
            time.sleep(0.002)
        proc.wait()
        _finish(out, dict(os.environ))
        _same(reference, out)
    assert hit >= 1


def test_sigterm_in_process_checkpoints_returns_143_and_resumes_bit_for_bit(short_reference, tmp_path, capsys):
    """The signal path of learn, in this process: a thread sends SIGTERM once the first checkpoint exists."""
    from fep_bullet.cli import main

    out = tmp_path / "run"

    def terminate_after_the_first_checkpoint() -> None:
        deadline = time.time() + 120
        while not (out / "checkpoint.npz").exists() and time.time() < deadline:
            time.sleep(0.002)
        os.kill(os.getpid(), signal.SIGTERM)

    # learn catches SIGTERM while it runs; this handler takes a signal that would land after it returned.
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: None)
    sender = threading.Thread(target=terminate_after_the_first_checkpoint)
    try:
        sender.start()
        code = main(["learn", "--out", str(out), *SHORT])
        sender.join()
    finally:
        signal.signal(signal.SIGTERM, previous)
    err = capsys.readouterr().err
    if code == 0:
        pytest.fail("the run finished before SIGTERM arrived; lengthen it")
    assert code == 143, err
    assert "fep-bullet learn --resume" in err and (out / "checkpoint.npz").is_file()
    assert main(["learn", "--resume", str(out), "--quiet"]) == 0
    _same(short_reference, out)


@pytest.mark.slow  # the same through the command line's exit code, in a child process
def test_sigterm_checkpoints_and_exits_143(short_reference, tmp_path):
    out = tmp_path / "run"
    proc = learn("--out", str(out), *SHORT)
    _wait_for_checkpoint(proc, out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.fail("the run finished before SIGTERM arrived; lengthen it")
    assert proc.returncode == 143, err
    assert "fep-bullet learn --resume" in err and "Traceback" not in err
    assert (out / "checkpoint.npz").is_file()
    _finish(out, dict(os.environ), SHORT)
    _same(short_reference, out)


def test_the_run_lock_refuses_a_second_writer_and_is_taken_over_from_a_dead_one(tmp_path):
    from fep_bullet.errors import ConfigError
    from fep_bullet.io import RunLock

    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom fep_bullet.io import RunLock\n"
                               f"with RunLock({str(tmp_path)!r}):\n    print(flush=True)\n    time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "\n"  # the child holds the lock
        with pytest.raises(ConfigError) as info:
            with RunLock(tmp_path):
                pass
        assert str(info.value) == (f"{tmp_path} is being written by a live run (pid {holder.pid}); wait for it to "
                                   "finish or stop it first.")
    finally:
        holder.kill()
        holder.wait()
    assert (tmp_path / ".lock").read_text() == f"{holder.pid}\n"  # left behind by the killed writer ...
    with RunLock(tmp_path):  # ... and taken over
        assert (tmp_path / ".lock").read_text() == f"{os.getpid()}\n"
    assert not (tmp_path / ".lock").exists()


@pytest.mark.slow
def test_a_live_writer_is_not_disturbed_and_a_dead_ones_lock_is_taken_over(tmp_path):
    out = tmp_path / "run"
    first = learn("--out", str(out), *ARGS)
    deadline = time.time() + 60
    while not ((out / ".lock").exists() and (out / "config.toml").exists()) and time.time() < deadline:
        time.sleep(0.05)
    second = learn("--resume", str(out), "--quiet")
    _, err = second.communicate(timeout=120)
    assert second.returncode == 2 and "being written by a live run" in err and "Traceback" not in err
    first.kill()
    first.wait()
    assert (out / ".lock").exists()  # left behind by the killed writer
    _finish(out, dict(os.environ))
    assert (out / "metrics.json").is_file() and not (out / ".lock").exists()
