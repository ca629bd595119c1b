"""The Ray backend gives the same sweep results as the process backend (local Ray, 2 CPUs)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

ray = pytest.importorskip("ray")  # the `ray` extra (not in `test`); .ci/run installs it

pytestmark = pytest.mark.slow  # starting a local Ray instance takes about 10 s


def sweep(out, *extra) -> dict:
    proc = subprocess.run([sys.executable, "-m", "fep_bullet", "sweep-beta", "--betas", "1", "8", "--seeds", "1",
                           "--iterations", "100", "--primitives", "6", "--workers", "2", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads((out / "beta_sweep.json").read_text())
    for entry in s["betas"].values():
        for run in entry["runs"]:
            run.pop("wall_seconds")
    return s


def test_ray_backend_equals_process_backend(tmp_path):
    assert ray.__version__
    assert sweep(tmp_path / "ray", "--backend", "ray") == sweep(tmp_path / "proc")
