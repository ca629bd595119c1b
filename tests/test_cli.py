"""The command line: bad input gets one sentence and exit code 2, no traceback, nothing written.

Argument errors call ``fep_bullet.cli.main`` in this process (helpers.run_main); a few tests run the
installed console script or ``python -m fep_bullet`` to check what a shell sees: output and exit codes.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import assert_user_error, branching_urdf, planar_3dof_urdf, run_main


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fep_bullet", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_inspect_default_arm_through_the_console_script():
    script = shutil.which("fep-bullet", path=str(Path(sys.executable).parent))
    assert script, "the fep-bullet console script is not installed beside this Python"
    proc = subprocess.run([script, "inspect"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "shoulder" in proc.stdout and "elbow" in proc.stdout and "pen frame: pen" in proc.stdout
    assert "pen start: (0.7071, 0.7071, 0.0000) m" in proc.stdout


def test_inspect_custom_arm(tmp_path, capsys):
    path = tmp_path / "arm3.urdf"
    path.write_text(planar_3dof_urdf())
    result = run_main(capsys, "inspect", str(path))
    assert result.returncode == 0 and "j3" in result.stdout


@pytest.mark.parametrize("content, args, fragments", [
    (None, [], ["does not exist"]),
    ("not xml at all <", [], ["not well-formed XML"]),
    ("<robot name='r'><link name='a'/></robot>", [], ["no revolute joint"]),
    ("BRANCH", [], ["branches at link 'l2'"]),
    ("PLANAR3", ["--pen-frame", "nib"], ["no link named 'nib'"]),
])
def test_inspect_bad_urdf(tmp_path, capsys, content, args, fragments):
    path = tmp_path / "bad.urdf"
    if content == "BRANCH":
        content = branching_urdf()
    elif content == "PLANAR3":
        content = planar_3dof_urdf()
    if content is not None:
        path.write_text(content)
    assert_user_error(run_main(capsys, "inspect", str(path), *args), str(path) if content is None else "bad.urdf",
                      *fragments)


@pytest.mark.parametrize("args, fragment", [
    (["--primitives", "1"], "search.primitives"),
    (["--iterations", "0"], "search.iterations"),
    (["--beta", "0"], "free_energy.beta"),
    (["--beta", "-2"], "free_energy.beta"),
    (["--pairs", "0"], "search.pairs"),
])
def test_learn_bad_values_write_nothing(tmp_path, capsys, args, fragment):
    out = tmp_path / "run"
    assert_user_error(run_main(capsys, "learn", "--out", str(out), *args), fragment)
    assert not out.exists()


@pytest.mark.parametrize("toml, fragment", [
    ("[search]\nsteps = 0\n", "search.steps"),
    ("[search]\nstep_size = -0.1\n", "search.step_size"),
    ("[search]\nsigma_high = -1.0\n", "search.sigma_high"),
    ("[kohonen]\nlearning_rate = -0.5\n", "kohonen.learning_rate"),
    ("[search]\nbogus = 1\n", "unknown key search.bogus"),
    ("[nonsense]\nx = 1\n", "unknown section or key 'nonsense'"),
    ("[search]\niterations = \"many\"\n", "search.iterations must be an integer"),
    ("this is = = not toml", "not valid TOML"),
])
def test_learn_bad_config_file(tmp_path, capsys, toml, fragment):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    out = tmp_path / "run"
    assert_user_error(run_main(capsys, "learn", "--config", str(cfg), "--out", str(out)), fragment)
    assert not out.exists()


def test_learn_refuses_file_and_non_empty_out(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert_user_error(run_main(capsys, "learn", "--out", str(f), "--iterations", "5"), "is a file")
    d = tmp_path / "full"
    d.mkdir()
    (d / "keep.txt").write_text("precious")
    assert_user_error(run_main(capsys, "learn", "--out", str(d), "--iterations", "5"), "non-empty", "--overwrite")
    assert sorted(p.name for p in d.iterdir()) == ["keep.txt"]


def test_usage_error_is_exit_2():
    proc = run_cli("learn")  # --out missing
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    last = proc.stderr.splitlines()[-1]
    assert last.startswith("fep-bullet") and "error: " in last and "--out" in last, proc.stderr


def test_data_info_of_a_new_user_reads_the_bundled_copy(new_user, tmp_path):
    from fep_bullet.letters import bundled_file

    # The child inherits new_user's environment; run outside the checkout, it imports the installed package.
    proc = run_cli("data", "info", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == (f"2858 samples from {bundled_file()} (the copy installed with fep-bullet; FEP_BULLET_DATA "
                        "is not set and the user cache folder holds no data files)")
    assert "a=171" in lines[1] and "z=171" in lines[1] and lines[2] == "per split: train=1422 test=1436"
    assert lines[3] == "sha256 of the paths: 4b50733f819e8c85069f7792dfeb6655ea975d8e37134c568cc4a26052471fc7"


def test_data_download_keeps_nothing_that_fails_the_checksum(tmp_path, capsys):
    src = tmp_path / "mixoutALL_shifted.mat"
    src.write_bytes(b"not the real file")
    dest = tmp_path / "cache"
    proc = run_main(capsys, "data", "download", "--dest", str(dest), "--url", src.as_uri(), "--quiet")
    assert_user_error(proc, "sha256", "expected 00ab9af0")
    assert not dest.exists() or list(dest.iterdir()) == []


def test_data_missing_folder(tmp_path, capsys):
    result = run_main(capsys, "data", "info", "--data", str(tmp_path / "nope"))
    assert_user_error(result, "no Character Trajectories data")


def test_a_run_prints_its_summary_and_not_pybullets_build_banner(tmp_path):
    proc = run_cli("learn", "--primitives", "2", "--iterations", "4", "--quiet", "--out", str(tmp_path / "r"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("learned 2 primitives") and proc.stderr == ""


def test_learn_refuses_bad_workers_or_checkpoint_every_before_making_its_folder(tmp_path, capsys):
    for option in ("--workers", "--checkpoint-every"):
        out = tmp_path / option.strip("-")
        proc = run_main(capsys, "learn", "--out", str(out), "--preset", "quick", option, "0")
        assert_user_error(proc, option)
        assert not out.exists()  # nothing is left behind by a refused command
