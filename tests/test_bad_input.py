"""Bad input, as a user types it: one sentence naming the option, file or value, exit code 2, before any work.

The CLI runs in this process (``fep_bullet.cli.main``).  Where a command must refuse before its work, the
function that starts the work is replaced by one that fails the test's way (exit 1), so that a refusal
found too late shows.  Small defects a user meets on the way (a figure's layout, bench's shares, learn's
usage line, an example's command, the declared dependencies) are checked here too.
"""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from controllers.repertoire import Repertoire, RepertoireFileError
from fep_bullet.arm import default_urdf
from fep_bullet.cli import main
from fep_bullet.config import tomllib
from fep_bullet.errors import ConfigError
from fep_bullet.experiments import bench, chain, drawing, evaluate, figures, learn, reproduce, sweep
from fep_bullet.experiments.common import out_folder, prepare_out

ROOT = Path(__file__).resolve().parents[1]


def cli_error(capsys, *argv) -> str:
    """The one sentence the CLI printed for exit code 2 (without its ``fep-bullet: error:`` prefix)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fep-bullet: error: "), err
    return lines[0].removeprefix("fep-bullet: error: ")


class WorkStarted(Exception):
    """Raised by a command's work function where the test expects the command to have refused first."""


def trip(monkeypatch, module, name: str) -> None:
    """Replace ``module.name`` by a function that raises :class:`WorkStarted`."""
    def started(*args, **kwargs):
        raise WorkStarted(f"{module.__name__}.{name} was called")

    monkeypatch.setattr(module, name, started)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    """A finished two-primitive learning run (config.toml, history.csv, repertoire.npz, ...)."""
    out = tmp_path_factory.mktemp("learned") / "run"
    assert main(["learn", "--primitives", "2", "--iterations", "6", "--workers", "1", "--quiet",
                 "--out", str(out)]) == 0
    return out


# ----------------------------------------------------------------------------------------------------
# An --out that cannot be made is refused before the work, by every command that has one.

#: command -> (arguments before --out, module and function whose call starts the work).
COMMANDS = {
    "learn": (["learn", "--primitives", "2", "--iterations", "4", "--workers", "1", "--quiet"], learn,
              "run_learning"),
    "chain": (["chain", "--letter", "c"], chain, "load"),
    "sweep-beta": (["sweep-beta", "--betas", "1", "--seeds", "1", "--primitives", "2", "--iterations", "4",
                    "--workers", "1"], sweep, "sweep_beta"),
    "evaluate-chaining": (["evaluate-chaining", "--sizes", "2", "--repertoires", "1", "--iterations", "4",
                           "--workers", "1"], evaluate, "evaluate_chaining"),
    "reproduce": (["reproduce", "--scale", "smoke", "--workers", "1"], reproduce, "run_study"),
    "bench --scaling": (["bench", "--scaling", "--ns", "2", "--scaling-iterations", "1"], bench, "run_scaling"),
}


def command_argv(command: str, run_folder: Path, out) -> list[str]:
    argv = list(COMMANDS[command][0]) + ["--out", str(out)]
    if command == "chain":
        argv += ["--repertoire", str(run_folder)]
    return argv


def bad_outs(tmp_path: Path) -> list[tuple[Path, str]]:
    """(--out, the sentence's end after "--out PATH ") for folders that cannot be made or written."""
    blocker = tmp_path / "F"
    blocker.write_text("a file where a folder is needed")
    cases = [(blocker, "is a file, not a folder."),
             (blocker / "x", f"cannot be created: {blocker} is a file."),
             (Path("/proc/fep-bullet-test/x"), "cannot be created: making the folder /proc/fep-bullet-test fails (")]
    if os.geteuid() == 0:  # permissions do not stop root; a folder of sysfs does
        cases.append((Path("/sys/fep-bullet-test"), "cannot be created: making the folder /sys/fep-bullet-test "
                                                    "fails ("))
    else:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o555)
        cases.append((locked / "x", f"cannot be created: making the folder {locked / 'x'} fails (Permission "
                                    f"denied)."))
    return cases


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="the cases use Linux's /proc and /sys")
@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_out_that_cannot_be_made_is_refused_before_the_work(tmp_path, capsys, monkeypatch, run_folder, command):
    _, module, work = COMMANDS[command]
    trip(monkeypatch, module, work)
    for out, ending in bad_outs(tmp_path):
        before = sorted(tmp_path.rglob("*"))
        sentence = cli_error(capsys, *command_argv(command, run_folder, out))
        # After "fails (" come the system's words for the reason, such as "Operation not permitted").
        assert sentence.startswith(f"--out {out} {ending}") and sentence.endswith("."), sentence
        assert "Errno" not in sentence
        assert sorted(tmp_path.rglob("*")) == before  # nothing made


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_new_nested_out_is_accepted_and_made_no_earlier_than_the_work(tmp_path, capsys, monkeypatch,
                                                                       run_folder, command):
    _, module, work = COMMANDS[command]
    made = {}

    def started(*args, **kwargs):
        made["out"] = (tmp_path / "a").exists()
        raise WorkStarted

    monkeypatch.setattr(module, work, started)
    out = tmp_path / "a" / "b" / "c"
    assert main(command_argv(command, run_folder, out)) == 1  # the work started (and failed the test's way)
    assert "WorkStarted" in capsys.readouterr().err
    # learn, sweep-beta and reproduce make the folder just before their work, the others when they first
    # write into it.
    assert made["out"] == (command in ("learn", "sweep-beta", "reproduce"))


def test_out_folder_makes_nothing_and_prepare_out_makes_the_folder(tmp_path):
    out = tmp_path / "a" / "b"
    assert out_folder(out) == out and list(tmp_path.iterdir()) == []
    assert prepare_out(out, overwrite=False).is_dir()
    (out / "keep").write_text("x")
    with pytest.raises(ConfigError, match=r"is a non-empty folder; pass --overwrite"):
        prepare_out(out, overwrite=False)
    assert prepare_out(out, overwrite=True) == out and (out / "keep").read_text() == "x"
    with pytest.raises(ConfigError, match=r"^--out must name a folder, got an empty path\.$"):
        out_folder("")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="the case uses Linux's /proc")
def test_a_folder_that_cannot_be_written_is_refused_before_the_work(capsys, monkeypatch, run_folder):
    # /proc exists and takes no files, even from root.
    trip(monkeypatch, chain, "load")
    sentence = cli_error(capsys, "chain", "--repertoire", run_folder, "--letter", "c", "--out", "/proc")
    assert sentence.startswith("--out /proc cannot be written: writing a file in it fails (") and \
        sentence.endswith(").")


def test_learn_resume_in_a_finished_run_still_works(capsys, run_folder):
    assert main(["learn", "--resume", str(run_folder)]) == 0
    assert capsys.readouterr().out.strip() == f"{run_folder} holds a finished run; nothing to resume."


def test_learn_resume_of_a_file_says_it_is_a_file(tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("x")
    assert cli_error(capsys, "learn", "--resume", notes) == f"--resume {notes} is a file, not a run folder."


# ----------------------------------------------------------------------------------------------------
# Sentences that misled: what a file is, how TOML spells a value, an empty URDF.

@pytest.mark.parametrize("option", ["--repertoire", "--classifier"])
def test_a_text_file_as_repertoire_or_classifier_says_what_it_is_and_never_suggests_unpickling(
        tmp_path, capsys, monkeypatch, run_folder, option):
    trip(monkeypatch, chain, "run_chain")
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes about the run\n")
    what = option.removeprefix("--")
    argv = ["chain", "--letter", "c", "--out", tmp_path / "o", "--repertoire", run_folder, option, notes]
    sentence = cli_error(capsys, *argv)
    assert sentence == f"{notes} is not a readable {what} file: it is a text file, not a .npz archive."
    assert "pickle" not in sentence.lower()


@pytest.mark.parametrize("content, kind", [
    (b"", "empty"),
    (b"\x93NUMPY\x01\x00v\x00{'descr': '<f8'}", "a single .npy array"),
    (b"\x80\x04\x95\x10\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x01a\x94K\x01s.", "a binary file of another kind"),
    ("notes ".encode(), "a text file"),
    (("x" * 511 + "ï and more").encode(), "a text file"),  # the first 512 bytes end inside the "ï"
])
def test_a_file_that_is_no_npz_archive_is_named_for_what_it_is(tmp_path, content, kind):
    path = tmp_path / "r.npz"
    path.write_bytes(content)
    with pytest.raises(RepertoireFileError) as info:
        Repertoire.load(path)
    assert str(info.value) == f"{path} is not a readable repertoire file: it is {kind}, not a .npz archive."


def test_a_folder_as_classifier_is_called_a_folder(tmp_path, capsys, monkeypatch, run_folder):
    trip(monkeypatch, chain, "run_chain")
    folder = tmp_path / "clf"
    folder.mkdir()
    argv = ["chain", "--letter", "c", "--out", tmp_path / "o", "--repertoire", run_folder, "--classifier", folder]
    assert cli_error(capsys, *argv) == f"classifier file {folder} is a folder."


@pytest.mark.parametrize("toml, sentence", [
    ("[search]\nprimitives = true\n", "config key search.primitives must be an integer, got true."),
    ("seed = true\n", "config key seed must be an integer, got true."),
    ("[free_energy]\nbeta = false\n", "config key free_energy.beta must be a number, got false."),
    ("[free_energy]\nbeta = inf\n", "config key free_energy.beta must be finite, got inf."),
    ("[free_energy]\ncyclic = 1\n", "config key free_energy.cyclic must be true or false, got 1."),
    ("[arm]\ninitial_posture = [true, 0.5]\n", "config key arm.initial_posture must be a list of numbers, got "
                                               "[true, 0.5]."),
    ("[search]\niterations = \"many\"\n", 'config key search.iterations must be an integer, got "many".'),
    ("[search]\niterations = 1979-05-27\n", "config key search.iterations must be an integer, got 1979-05-27."),
    ("[search]\niterations = {a = 1, 'b c' = [1, [2, [3, [4]]]]}\n",
     'config key search.iterations must be an integer, got {a = 1, "b c" = [1, [2, [...]]]}.'),
    ("[arm]\nurdf = 3\n", "config key arm.urdf must be a string, got 3."),
])
def test_config_errors_spell_values_as_toml_does(tmp_path, capsys, toml, sentence):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    assert cli_error(capsys, "learn", "--config", cfg, "--out", tmp_path / "run") == sentence
    assert not (tmp_path / "run").exists()


def test_a_config_that_is_a_folder_is_called_a_folder(tmp_path, capsys):
    assert cli_error(capsys, "learn", "--config", tmp_path, "--out", tmp_path / "run") == \
        f"config file {tmp_path} is a folder, not a file."


@pytest.mark.parametrize("content, what", [("", "is empty"), (" \n\t\n", "holds only white space")])
def test_an_empty_urdf_is_called_empty_not_malformed(tmp_path, capsys, content, what):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(content)
    assert cli_error(capsys, "inspect", urdf) == f"{urdf} {what}; a URDF holds a <robot> element."


# ----------------------------------------------------------------------------------------------------
# Figures, bench, usage line, examples and dependencies.

def test_bench_stage_shares_add_to_100_percent_and_say_when_the_stages_outlast_the_rollout():
    # Timed alone on a busy machine, the stages took 1130 us against 1000 us for the whole rollout.
    us = {"reservoir": 300.0, "physics_and_joint_reads": 500.0, "forward_kinematics": 200.0, "rasterising": 130.0,
          "other": 0.0}
    shares = bench.stage_shares({k: v * 1e-6 for k, v in us.items()})
    assert shares == pytest.approx({k: v / 1130 for k, v in us.items()}, rel=1e-12)
    # 26.55, 44.25, 17.70, 11.50, 0: the two largest remainders are rounded up.
    assert bench.percentages(shares) == {"reservoir": 27, "physics_and_joint_reads": 44, "forward_kinematics": 18,
                                         "rasterising": 11, "other": 0}
    r = {"urdf": "arm.urdf", "steps_per_rollout": 100, "control_period_s": 0.01, "kernels": "numpy",
         "floor_rollouts_per_s": 2000.0, "rollout_rollouts_per_s": 1000.0, "ratio": 0.5,
         "learning_rollouts_per_s": 800.0, "learning_ratio": 0.4, "learning_primitives": 50,
         "learning_protocol_iterations": 1400, "ratio_by_round": [0.5], "learning_ratio_by_round": [0.4],
         "rounds": 1, "chaining_seconds_per_step": 0.05, "chaining_candidates": 50, "chaining_floor_multiple": 2.0,
         "step_us": {"command": 1.0, "physics": 2.0, "joint_reads": 1.0, "limit_guard": 0.5, "fk_per_step": 3.0,
                     "fk_batch": 1.0},
         "rollout_stage_us": us, "rollout_stage_share": shares, "rollout_stages_over_whole": 1.13}
    line = next(ln for ln in bench.format_table(r).splitlines() if ln.startswith("share of (b):"))
    percents = [int(p) for p in re.findall(r" (\d+)% \(", line)]
    assert percents == [27, 44, 18, 11, 0] and sum(percents) == 100
    assert line.endswith("; timed alone, the stages took 1.13 x the whole rollout's time (a busy machine), so the "
                         "shares are of their sum and 'other' reads 0")
    # On a quiet machine the stages fit in the rollout and 'other' is the rest: shares of the whole.
    quiet = bench.stage_shares({"reservoir": 0.25, "other": 0.75})
    assert quiet == {"reservoir": 0.25, "other": 0.75} and bench.percentages(quiet) == {"reservoir": 25, "other": 75}


def test_training_curves_keep_the_left_panels_right_axis_label_off_the_right_panel(monkeypatch, run_folder):
    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig))
    figures.plot_training_curves(run_folder, run_folder / "unused.png")
    (fig,) = drawn
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    by_label = {}
    for ax in fig.axes:
        by_label.setdefault(ax.get_ylabel(), []).append(ax)
    left_twin = min(by_label["schedules"], key=lambda ax: ax.get_position().x0)
    (right,) = by_label["complexity (nats)"]
    label = left_twin.yaxis.label.get_window_extent(renderer)
    right_box = right.get_tightbbox(renderer)  # the right panel with its label and tick labels
    assert label.x1 < right_box.x0, (label, right_box)
    assert left_twin.get_tightbbox(renderer).x1 < right_box.x0


def test_learn_usage_shows_out_or_resume_as_required(capsys):
    with pytest.raises(SystemExit) as info:
        main(["learn"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    usage = " ".join(err.split())
    assert "(--out DIR | --resume DIR)" in usage and "[--out" not in usage
    assert err.strip().endswith("error: one of the arguments --out --resume is required")
    with pytest.raises(SystemExit):
        main(["learn", "--out", "a", "--resume", "b"])
    assert "argument --resume: not allowed with argument --out" in capsys.readouterr().err


def _quick_start_out() -> str:
    """The folder the README's Quick start learns into."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = readme[readme.index("## Quick start"):]
    quick = quick[:quick.index("\n## ", 1)]
    (out,) = re.findall(r"fep-bullet learn --preset quick --out (\S+)", quick)
    return out


def test_chain_letters_example_is_shown_on_the_quick_starts_repertoire():
    out = _quick_start_out()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    doc = (ROOT / "examples" / "chain_letters.py").read_text(encoding="utf-8")
    for text in (readme, doc):
        shown = re.findall(r"examples/chain_letters\.py --repertoire (\S+)", text)
        assert shown and all(s in (out, f"{out}/repertoire.npz") for s in shown), shown
    assert f"fep-bullet learn --preset quick --out {out}" in doc


def test_chain_letters_example_runs_on_a_run_folder(run_folder):
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "chain_letters.py"), "--repertoire",
                           str(run_folder), "--letters", "c", "s"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("classifier: letters c s")
    assert re.match(r"learned  'c': k = \[(\d, ){4}\d\], q = ", lines[1]) and lines[-1].startswith(
        "learned  mean complexity")


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    """Top-level names of the absolute imports in a module (those of its body only, with ``top_level_only``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else ast.walk(tree)
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"__future__", "controllers", "fep_bullet"}


def test_controllers_docstring_names_every_library_its_modules_import():
    import controllers

    imports = {p.stem: _imports(p) for p in (ROOT / "controllers").glob("*.py")}
    assert imports.pop("_numba_kernels") == {"numba"}  # the optional compiled twin (controllers/kernels.py)
    assert imports.pop("baselines") == {"numpy", "scipy", "ribs"}
    assert all(names <= {"numpy"} for names in imports.values()), imports  # the core: numpy only
    doc = " ".join(controllers.__doc__.split())
    assert "core (every module but ``baselines``) uses numpy only" in doc
    assert "scipy" in doc and "pyribs" in doc and "numba" in doc


def _requirement_names(requirements: list[str]) -> set[str]:
    return {re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0].lower().replace("_", "-") for r in requirements}


def test_every_library_the_package_imports_is_declared_in_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    core = _requirement_names(project["dependencies"])
    extras = set().union(*(_requirement_names(r) for r in project["optional-dependencies"].values()))
    dists = importlib.metadata.packages_distributions()

    def distribution(name: str) -> str:
        """The distribution that installed the importable ``name``; by the files it lists when its top-level
        names are not recorded (pin puts pinocchio in a prefix of its own, on a .pth path)."""
        if name not in dists:
            spec = importlib.util.find_spec(name)
            origin = Path(spec.origin).resolve() if spec and spec.origin else None
            dists[name] = [d.metadata["Name"] for d in importlib.metadata.distributions() if origin and any(
                f.parts[-2:] == origin.parts[-2:] and Path(d.locate_file(f)).resolve() == origin
                for f in d.files or [])] or [name]
        return dists[name][0].lower().replace("_", "-")

    optional_modules = {"gym_envs", "_numba_kernels", "_fk_kernel", "_raster_kernel"}  # loaded when installed
    missing = {}
    for path in sorted((ROOT / "fep_bullet").rglob("*.py")) + sorted((ROOT / "controllers").glob("*.py")):
        declared = core | extras
        for name in _imports(path):
            if distribution(name) not in declared:
                missing[f"{path.relative_to(ROOT)}: {name}"] = "undeclared"
        if path.stem not in optional_modules:  # what a module imports on loading must come with the package
            for name in _imports(path, top_level_only=True):
                if distribution(name) not in core:
                    missing[f"{path.relative_to(ROOT)}: {name}"] = "not a core dependency"
    assert missing == {}
    assert "pillow" in core  # chain --gif's PIL.Image


# ----------------------------------------------------------------------------------------------------
# Values a user may try: each was an internal error, a misleading sentence or a refusal after work.

@pytest.mark.parametrize("argv, sentence", [
    (["learn", "--seed", "-1", "--out", "{tmp}/o"], "--seed must be >= 0, got -1."),
    (["sweep-beta", "--sweep-seed", "-1", "--out", "{tmp}/o"], "--sweep-seed must be >= 0, got -1."),
    (["evaluate-chaining", "--eval-seed", "-1", "--out", "{tmp}/o"], "--eval-seed must be >= 0, got -1."),
    (["evaluate-chaining", "--repertoires", "0", "--out", "{tmp}/o"], "--repertoires must be >= 1, got 0."),
    (["evaluate-chaining", "--steps", "-2", "--out", "{tmp}/o"], "--steps must be >= 1, got -2."),
    (["evaluate-chaining", "--letter-size", "-1", "--out", "{tmp}/o"], "--letter-size must be a positive number, "
                                                                      "got -1.0."),
    (["reachable", "--eval", "{tmp}", "--seed", "-1"], "--seed must be >= 0, got -1."),
    (["verify", "{urdf}", "--seed", "-1"], "--seed must be >= 0, got -1."),
    (["bench", "--scaling", "--scaling-iterations", "0", "--out", "{tmp}/o"],
     "--scaling-iterations must be >= 1, got 0."),
    (["bench", "--scaling", "--scaling-iterations", "-1", "--out", "{tmp}/o"],
     "--scaling-iterations must be >= 1, got -1."),
    (["bench", "--scaling", "--ns", "10", "0", "--out", "{tmp}/o"], "--ns must all be >= 2 (primitives), got "
                                                                   "[10, 0]."),
    (["sweep-beta", "--address", "10.0.0.1:6379", "--out", "{tmp}/o"],
     "--address 10.0.0.1:6379 needs --backend ray; the process backend runs on this machine."),
    (["reproduce", "--address", "auto", "--out", "{tmp}/o"],
     "--address auto needs --backend ray; the process backend runs on this machine."),
    (["sweep-beta", "--betas", "1", "2", "1.0", "--out", "{tmp}/o"], "--betas names 1 twice; give each value once."),
    (["sweep-beta", "--betas", "0.5", "0.5000001", "--out", "{tmp}/o"],
     "--betas names 0.5 twice; give each value once."),
    (["evaluate-chaining", "--sizes", "10", "20", "10", "--out", "{tmp}/o"],
     "--sizes names 10 twice; give each value once."),
    (["reproduce", "--sizes", "10", "10", "--out", "{tmp}/o"], "--sizes names 10 twice; give each value once."),
    (["chain", "--repertoire", "{run}", "--letter", "c", "--letter-size", "0", "--out", "{tmp}/o"],
     "--letter-size must be a positive number, got 0.0."),
    (["chain", "--repertoire", "{run}", "--letter", "c", "--out", ""], "--out must name a folder, got an empty path."),
    (["learn", "--out", ""], "--out must name a folder, got an empty path."),
])
def test_bad_values_get_one_sentence_before_any_work(tmp_path, capsys, monkeypatch, run_folder, argv, sentence):
    for module, work in ((sweep, "sweep_beta"), (evaluate, "evaluate_chaining"), (reproduce, "run_study"),
                         (bench, "run_scaling"), (chain, "load"), (drawing, "reachable")):
        trip(monkeypatch, module, work)
    argv = [a.format(tmp=tmp_path, run=run_folder, urdf=default_urdf()) for a in argv]
    assert cli_error(capsys, *argv) == sentence
    assert not (tmp_path / "o").exists()


def test_settings_too_large_for_the_memory_are_one_sentence(tmp_path, capsys):
    # 8 PB of history: more than any address space, whatever the kernel's overcommit policy.
    said = cli_error(capsys, "learn", "--iterations", 10 ** 15, "--primitives", "2", "--workers", "1", "--quiet",
                     "--out", tmp_path / "o")
    assert said.startswith("not enough memory for these settings (Unable to allocate ") and said.endswith(").")


def test_evaluate_chaining_with_unreadable_data_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "eval"
    said = cli_error(capsys, "evaluate-chaining", "--sizes", "2", "--repertoires", "1", "--iterations", "2",
                     "--workers", "1", "--data", tmp_path / "nowhere", "--out", out)
    assert said.startswith(f"no Character Trajectories data at {tmp_path / 'nowhere'} (the given location)")
    assert not out.exists()


def test_reproduce_reads_the_data_before_the_study(tmp_path, capsys, monkeypatch):
    trip(monkeypatch, reproduce, "run_study")
    out = tmp_path / "study"
    said = cli_error(capsys, "reproduce", "--scale", "smoke", "--workers", "1", "--data", tmp_path / "nowhere",
                     "--out", out)
    assert said.startswith(f"no Character Trajectories data at {tmp_path / 'nowhere'} (the given location)")
    assert not out.exists()


@pytest.mark.parametrize("command", ["drawing-report", "reachable"])
def test_a_damaged_chaining_json_is_one_sentence(tmp_path, capsys, command):
    (tmp_path / "chaining.json").write_text('{"chains": [')
    said = cli_error(capsys, command, "--eval", tmp_path)
    assert said.startswith(f"{tmp_path / 'chaining.json'} is not a readable JSON file (Expecting value: line 1")


def test_reachable_checks_its_eval_folder_can_take_reachable_json(tmp_path, capsys, monkeypatch):
    trip(monkeypatch, drawing, "reachable")
    blocker = tmp_path / "F"
    blocker.write_text("x")
    assert cli_error(capsys, "reachable", "--eval", blocker / "eval") == \
        f"--eval {blocker / 'eval'} cannot be created: {blocker} is a file."


def test_ray_at_an_address_that_is_no_address_is_one_sentence(tmp_path, capsys):
    pytest.importorskip("ray")
    said = cli_error(capsys, "sweep-beta", "--backend", "ray", "--address", "not-an-address", "--betas", "1",
                     "--seeds", "1", "--primitives", "2", "--iterations", "2", "--workers", "1", "--out",
                     tmp_path / "o")
    assert said == "cannot connect to the Ray cluster at --address not-an-address (Invalid address format: " \
                   "not-an-address)."
