"""Refactoring guard: short runs of `learn`, `chain` and `evaluate-chaining` give the same bits as the
recorded ones (the five commands run one after the other in one child process).

The digests below were recorded with the code of commit f79f2c3 (the last one before the module
redesign) by running this file with ``FEP_BULLET_PRINT_DIGESTS=1``.  The three of learn_default, learn_variant
and evaluate were recorded again when SimConfig gained ``gravity_compensation``: each run's metrics.json
writes its config, which now holds ``sim.gravity_compensation = true``; every other byte of those runs
(repertoires, histories, chains, classifiers) was compared and is the same.  A change that alters any of
these outputs, even in the last bit, fails here: update the digests only for a change that is meant
to alter results, and say so in the commit.

The last bits of tanh, exp and of BLAS sums depend on the SIMD kernels numpy, OpenBLAS and numba pick
for the CPU.  The digests hold for helpers.RECORDED_PLATFORM; the runs here pin it with the environment
of helpers.pinned_platform (on an AVX-512 CPU numpy's AVX-512 kernels are turned off), and the session's
header says so.  A machine that cannot reach it (not x86-64, no AVX2/FMA3, an OpenBLAS that ignores
OPENBLAS_CORETYPE) skips with that reason.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from helpers import RECORDED_PLATFORM, pinned_platform

#: Run-dependent fields: wall times and the folders a run was written to.
VOLATILE = {"wall_seconds", "rollouts_per_second", "ms_per_step", "learned_dir", "repertoire"}
#: Keys the chain and evaluate-chaining outputs gained after these digests were recorded: the judge's verdict on
#: each drawing (read_as, confidence, legible, and the legible counts and statistics built from it), the model
#: and the study settings.  They are left out of the digests, so that every recorded result is still checked
#: bit for bit; tests/test_chaining.py and tests/test_tracing.py check that they are there.
ADDED_SINCE_RECORDING = {"read_as", "confidence", "legible", "model", "study"}
#: npz members that are not results: the config's text and the data set's location on this machine.
NOT_RESULTS = {"config_toml.npy", "info_source.npy"}

DIGESTS = {
    "learn_default": "43f21728711008985e5a684a74467f264b8311864716a8381db7ec90e0e46cae",
    "learn_variant": "04e01b7b97c99f9d92d5097a0d9f491f8459d728c8eaf255b92320a7da57cb9e",
    "chain_paper": "f125eaced94a97d187d3da5b2b07864352017755a5ee0acb9f2c805673cf8553",
    "chain_none": "7cda0f88ba9845509e0eb627148c817bed76ca8efe1464c251622780708dbf31",
    "evaluate": "f5f8f2d8fdcd9d56d9b75f9a54fe2065483849540558f5e1f8ad1581638696dc",
}

VARIANT_TOML = """[search]
step_scaling = "unit"
update_order = "paper"
pairs = 2
[free_energy]
inaccuracy = "winner"
"""


#: Run in a child with the pinned environment: the BLAS kernels and the numpy SIMD targets in use there.
_PROBE = """import json
from threadpoolctl import threadpool_info
try:
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
except ImportError:
    from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
blas = [i.get("architecture", "") for i in threadpool_info() if i.get("user_api") == "blas"]
print(json.dumps({"blas": blas, "simd": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]}))"""


def _pinned_environment() -> dict[str, str]:
    """os.environ with helpers.pinned_platform's variables, once a child has shown that they reach the
    recorded platform; else the test skips with the reason."""
    pinned, how = pinned_platform()
    if pinned is None:
        pytest.skip(how)
    env = {**os.environ, "MPLBACKEND": "Agg", **pinned}
    proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    if got["blas"] != ["Haswell"]:
        pytest.skip(f"with {how}, OpenBLAS runs {got['blas']} kernels, not those of {RECORDED_PLATFORM}")
    if any(f.startswith(("AVX512", "X86_V4", "AVX10")) for f in got["simd"]):
        pytest.skip(f"with {how}, numpy still dispatches {got['simd']}, not the kernels of {RECORDED_PLATFORM}")
    return env


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in sorted(value.items()) if k not in VOLATILE | ADDED_SINCE_RECORDING}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _json_digest(h, path: Path) -> None:
    # repr of a float is exact, so the canonical text changes with any bit of any number.
    h.update(json.dumps(_strip(json.loads(path.read_text())), sort_keys=True, default=repr).encode())


def _npz_digest(h, path: Path) -> None:
    with zipfile.ZipFile(path) as z:
        for name in sorted(z.namelist()):
            if name in NOT_RESULTS:
                continue
            a = np.load(io.BytesIO(z.read(name)), allow_pickle=False)
            h.update(f"{name}{a.dtype.str}{a.shape}".encode())
            h.update(np.ascontiguousarray(a).tobytes())


def _run_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(folder.rglob("*")):
        if f.suffix == ".npz":
            _npz_digest(h, f)
        elif f.suffix == ".json":
            _json_digest(h, f)
        elif f.suffix == ".csv":
            h.update(f.read_bytes())
        else:
            continue
        h.update(str(f.relative_to(folder)).encode())
    return h.hexdigest()


#: Runs each command line of argv[1] (JSON) with fep_bullet.cli.main, one after the other, in one process.
_DRIVER = """import json, sys
from fep_bullet.cli import main
for args in json.loads(sys.argv[1]):
    if main(args) != 0:
        sys.exit(f"fep-bullet {' '.join(args)} failed")"""


@pytest.fixture(scope="module")
def digests(tmp_path_factory, letters_file):
    env = _pinned_environment()
    data = ["--data", str(letters_file)]  # the bundled copy, whatever this machine's FEP_BULLET_DATA says
    tmp = tmp_path_factory.mktemp("bits")
    (tmp / "variant.toml").write_text(VARIANT_TOML)
    commands = [
        ["learn", "--primitives", "8", "--iterations", "300", "--seed", "5", "--out", "A"],
        ["learn", "--config", "variant.toml", "--primitives", "6", "--iterations", "200", "--seed", "2", "--out", "B"],
        ["chain", "--repertoire", "A/repertoire.npz", "--letter", "c", "--classes", "paper", *data, "--out", "C"],
        ["chain", "--repertoire", "B/repertoire.npz", "--letter", "s", "--classes", "none", *data, "--out", "D"],
        ["evaluate-chaining", "--sizes", "4", "--repertoires", "2", "--iterations", "60", "--letters", "c", "s",
         "--classes", "none", "--workers", "1", *data, "--out", "E"],
    ]
    # One child for the five commands: the pinned environment must be set before numpy loads.
    proc = subprocess.run([sys.executable, "-c", _DRIVER, json.dumps(commands)], cwd=tmp, env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    got = {name: _run_digest(tmp / folder) for name, folder in
           zip(DIGESTS, ("A", "B", "C", "D", "E"))}
    if os.environ.get("FEP_BULLET_PRINT_DIGESTS"):
        print(json.dumps(got, indent=4))
    return got


@pytest.mark.parametrize("name", list(DIGESTS))
def test_outputs_are_bit_identical_to_the_recorded_ones(digests, name):
    assert digests[name] == DIGESTS[name]
