"""A corpus of published arm URDFs: each loads, agrees with pybullet, moves as commanded, draws and learns.

The arms come from three robot-description packages: ``example-robot-data`` and ``rtb-data`` (the Robotics
Toolbox's descriptions; both installed with the ``test`` extra; their URDFs and xacros reference
``package://`` meshes, many of them COLLADA) and ``pybullet_data`` (inside pybullet).  Their files are found
from Python, where pip put them.  The default tier runs the costly checks on a few arms (:data:`FEW`, one or
more of each package, a xacro among them); ``pytest -m slow`` runs them on the whole corpus.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import rtbdata

from controllers.reservoir import Reservoir
from fep_bullet import Arm, testing
from fep_bullet.cli import main
from fep_bullet.config import RunConfig
from fep_bullet.experiments.learn import OUTPUTS
from fep_bullet.experiments.world import PrimitiveWorld, make_env, resolve
from fep_bullet.sim import SimConfig


def _robots() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


ERD, PBD, RTB = _robots(), Path(pybullet_data.getDataPath()), Path(rtbdata.__file__).parent / "xacro"
#: name: (file, maker, joints driven, the pen frame: the tool, flange or end-effector link its package names,
#: which is also the one the arm picks by itself)
ARMS = {
    "ur3": (ERD / "ur_description/urdf/ur3_robot.urdf", "Universal Robots", 6, "ee_link"),
    "ur5": (ERD / "ur_description/urdf/ur5_robot.urdf", "Universal Robots", 6, "ee_link"),
    "ur10": (ERD / "ur_description/urdf/ur10_robot.urdf", "Universal Robots", 6, "ee_link"),
    "panda": (ERD / "panda_description/urdf/panda.urdf", "Franka", 7, "panda_hand_tcp"),
    "kinova": (ERD / "kinova_description/robots/kinova.urdf", "Kinova", 6, "j2s6s200_end_effector"),
    "xarm7": (ERD / "xarm_description/urdf/xarm7.urdf", "UFACTORY", 7, "link_eef"),
    "z1": (ERD / "z1_description/urdf/z1.urdf", "Unitree", 6, "gripperStator"),
    "so101": (ERD / "so_arm_description/urdf/so101.urdf", "TheRobotStudio", 5, "gripper_frame_link"),
    "talos_left_arm": (ERD / "talos_data/robots/talos_left_arm.urdf", "PAL Robotics", 6, "wrist_left_ft_tool_link"),
    "asr_twodof": (ERD / "asr_twodof_description/urdf/TwoDofs.urdf", "ASR", 2, "Tip"),
    "kuka_iiwa": (PBD / "kuka_iiwa/model.urdf", "KUKA", 7, "lbr_iiwa_link_7"),
    "xarm6": (PBD / "xarm/xarm6_robot.urdf", "UFACTORY", 6, "link6"),
    "franka_panda": (PBD / "franka_panda/panda.urdf", "Franka", 7, "panda_grasptarget"),
    "irb140": (RTB / "abb_irb140_description/urdf/irb140.urdf", "ABB", 6, "tool0"),
    "kr16": (RTB / "kuka_description/kuka_kr16/urdf/kr16_2.urdf", "KUKA", 6, "tool0"),
    "kr120": (RTB / "kuka_description/kuka_kr120/urdf/kr120r2500pro.urdf", "KUKA", 6, "tool0"),
    "kr210": (RTB / "kuka_description/kuka_kr210/urdf/kr210l150.urdf", "KUKA", 6, "tool0"),
    "lbr_iiwa_14": (RTB / "kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf", "KUKA", 7, "tool0"),
    "puma560": (RTB / "unimation_puma560_description/urdf/puma560_robot.urdf", "Unimation", 6, "link7"),
    "al5d": (RTB / "lynxmotion_al5d_description/urdf/al5d_robot.urdf", "Lynxmotion", 4, "link4"),
    "px150": (RTB / "trossen_descriptions/urdf/px150.urdf.xacro", "Trossen Robotics", 5, "/ee_gripper_link"),
    "vx300s": (RTB / "trossen_descriptions/urdf/vx300s.urdf.xacro", "Trossen Robotics", 6, "/ee_gripper_link"),
    "wx250s": (RTB / "trossen_descriptions/urdf/wx250s.urdf.xacro", "Trossen Robotics", 6, "/ee_gripper_link"),
}
#: pybullet_data's Panda gives its wrist links about ten times the inertia of Franka's published values
#: (example-robot-data's "panda" above), against the same 12 N m motors: too weak, a property of that URDF,
#: which verify reports (test_verify_names_the_motor_too_weak_for_the_speed) instead of passing.
WEAK = {"franka_panda": ("panda_joint6", 12.0)}
#: The arms of the default tier's costly checks: each package, a 7-joint arm and a xacro.
FEW = ("ur5", "kuka_iiwa", "kr16", "px150")


def corpus(names=None) -> list:
    """The corpus's names as parameters, those outside :data:`FEW` marked slow."""
    return [n if n in FEW else pytest.param(n, marks=pytest.mark.slow) for n in sorted(ARMS if names is None else names)]


def package(path: Path) -> str:
    return next(name for name, root in (("example-robot-data", ERD), ("pybullet_data", PBD), ("rtb-data", RTB))
                if path.is_relative_to(root))


def test_the_corpus_spans_three_packages_twenty_arms_and_ten_makers():
    assert len(ARMS) - len(WEAK) >= 20 and len({m for _, m, _, _ in ARMS.values()}) >= 10
    assert {package(f) for f, *_ in ARMS.values()} == {"example-robot-data", "pybullet_data", "rtb-data"}
    assert {package(ARMS[n][0]) for n in FEW} == {"example-robot-data", "pybullet_data", "rtb-data"}
    assert any(f.suffix == ".dae" for f in ERD.glob("*/meshes/**/*"))  # meshes no loader of ours reads
    assert any(f.name.endswith(".xacro") for f, *_ in ARMS.values())


VERIFY_ROW = r"^{}\s+(\S+) \S+\s+<= \S+ \S+\s+(pass|FAIL)$"


def verify_rows(out: str) -> dict[str, tuple[float, str]]:
    """The velocity rows of verify's table: {name: (measured, verdict)}."""
    rows = {}
    for name in ("velocity control: joint speeds", "velocity control: stops at limits"):
        m = re.search(VERIFY_ROW.format(re.escape(name)), out, re.M)
        assert m, out
        rows[name] = (float(m.group(1)), m.group(2))
    return rows


@pytest.mark.parametrize("name", corpus(set(ARMS) - set(WEAK)))
def test_verify_exits_0_with_the_pen_frame_its_package_names(name, capsys):
    """Gravity compensated, every joint tracks its command within 0.01 rad/s and stops at each limit within
    1e-3 rad, at the arm's derived speed.  Before the compensation and the braking guard, 22 of these 23 arms
    did not pass (UR5 overshot a limit by 7.5 mrad, Talos missed its speed by 2.7 rad/s, the three xacros
    stopped on an internal error)."""
    path, _, n, pen = ARMS[name]
    code = main(["verify", str(path), "--pen-frame", pen])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "gravity compensated" in out and "6 of 6 checks passed." in out
    rows = verify_rows(out)
    assert rows["velocity control: joint speeds"][0] <= 0.01
    assert rows["velocity control: stops at limits"][0] <= 1e-3


def test_verify_names_the_motor_too_weak_for_the_speed(capsys):
    """pybullet_data's Panda: the wrist's 12 N m motor saturates as the arm starts, and the joint lags its
    command by more than 1 rad/s; verify exits 1, naming the joint and the URDF's effort."""
    (name, (joint, effort)), = WEAK.items()
    path, _, _, pen = ARMS[name]
    assert main(["verify", str(path), "--pen-frame", pen, "--samples", "10"]) == 1
    out = capsys.readouterr().out
    assert verify_rows(out)["velocity control: joint speeds"][1] == "FAIL"
    assert (f"velocity control: joint speeds FAILED: worst" in out and f"joint {joint!r}" in out
            and f"its motor at the URDF's effort limit of {effort:g} N m: too weak for" in out)
    # Slower, the same motor keeps up.
    assert main(["verify", str(path), "--pen-frame", pen, "--samples", "10", "--max-joint-speed", "0.1"]) == 0


def test_gravity_compensation_is_what_lets_talos_arm_track():
    """Talos's shoulder needs up to 1.23 times its 22.3 N m effort just to hold the arm up against gravity
    (verify's gravity line), so uncompensated it lags its command by more than 1 rad/s; compensated, within
    0.01 rad/s."""
    arm = Arm.from_urdf(ARMS["talos_left_arm"][0])
    share, where = testing.gravity_load(arm, samples=10)
    assert share == pytest.approx(1.226, abs=1e-3) and "joint 'arm_left_2_joint' (22.32 N m)" in where
    on = testing.check_velocity_control_tracks(arm, samples=10)
    off = testing.check_velocity_control_tracks(arm, samples=10, sim=SimConfig(gravity_compensation=False))
    assert on.passed and on.value < 0.01, on.message
    assert not off.passed and off.value > 1.0, off.message


@pytest.mark.parametrize("name", sorted(ARMS))
def test_the_derived_posture_keeps_the_pen_above_the_base(name):
    assert Arm.from_urdf(ARMS[name][0]).pen_start[2] >= 0.0


@pytest.mark.parametrize("name", sorted(ARMS))
def test_inspect_exits_0_and_names_the_pen(name, capsys):
    path, _, n, pen = ARMS[name]
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"pen frame: {pen}" in out and f"actuated joints ({n}," in out


@pytest.mark.parametrize("name", sorted(ARMS))
def test_pinocchio_pen_matches_pybullet_link_frame_from_the_generated_urdf(name):
    path, _, n, pen = ARMS[name]
    arm = Arm.from_urdf(path)
    assert (arm.n_joints, arm.pen_frame) == (n, pen)
    assert "<mesh" not in arm.sim_urdf and "package://" not in arm.sim_urdf
    # pybullet loads the URDF generated from the parse (the default of fep_bullet.testing's checks).
    assert testing.assert_fk_matches_pybullet(arm, samples=50, atol=1e-5, seed=7).value < 1e-5
    # The start posture is away from singularities: the pen can move both ways in the canvas plane.
    s = np.linalg.svd(arm._basis.T @ arm.jacobian(arm.initial_posture), compute_uv=False)
    assert s[-1] > 0.05 * arm.reach, s


@pytest.mark.parametrize("name", corpus([k for k, v in ARMS.items() if v[2] >= 6]))
def test_random_primitives_of_6_and_7_dof_arms_draw_strokes_of_a_tenth_of_the_canvas(name):
    """With every default, the median random stroke is at least 10% of the canvas width (default arm: 21%)."""
    cfg = resolve(RunConfig().replace(arm={"urdf": str(ARMS[name][0])}))
    env = make_env(cfg)
    try:
        x = np.random.default_rng(1).normal(size=(20, cfg.reservoir.n_units))
        _, paths = PrimitiveWorld(env).observe_paths(Reservoir(cfg.reservoir, env.n_joints).run(x, cfg.search.steps))
    finally:
        env.close()
    length = np.linalg.norm(np.diff(paths, axis=1), axis=2).sum(axis=1) / cfg.canvas.extent
    assert np.median(length) >= 0.10, np.median(length)


@pytest.mark.slow  # 11 learning runs; the default tier learns on UR5 in the next test
@pytest.mark.parametrize("name", sorted(ARMS))
def test_short_learning_run_writes_every_output_with_real_strokes(name, tmp_path):
    out = tmp_path / name
    assert main(["learn", "--urdf", str(ARMS[name][0]), "--primitives", "4", "--iterations", "40",
                 "--out", str(out), "--quiet"]) == 0
    assert sorted(f.name for f in out.iterdir()) == sorted(OUTPUTS)
    m = json.loads((out / "metrics.json").read_text())
    for block in ("initial", "final", "random"):
        assert m[block]["mean_stroke_length"] > 3.0, (block, m[block])  # pixels, on a 64-pixel canvas
    cfg = m["config"]
    assert cfg["canvas"]["extent"] == pytest.approx(Arm.from_urdf(ARMS[name][0]).reach)


def test_canvas_and_posture_settings_reach_the_run_and_its_config_repeats_it(tmp_path):
    """--posture, --canvas-normal, --extent, --max-joint-speed: written to config.toml, which repeats the run."""
    path = ARMS["ur5"][0]
    args = ["--urdf", str(path), "--posture", "0.1,-1.2,1.5,-0.4,0.8,0", "--canvas-normal", "0,1,0",
            "--extent", "0.8", "--max-joint-speed", "0.9", "--primitives", "2", "--iterations", "10", "--quiet"]
    assert main(["learn", *args, "--out", str(tmp_path / "a")]) == 0
    text = (tmp_path / "a" / "config.toml").read_text()
    for line in ("initial_posture = [0.1, -1.2, 1.5, -0.4, 0.8, 0.0]", "canvas_normal = [0.0, 1.0, 0.0]",
                 "extent = 0.8", "max_joint_speed = 0.9"):
        assert line in text, line
    cfg = resolve(RunConfig().replace(arm={"urdf": str(path), "canvas_normal": (0.0, 1.0, 0.0),
                                           "initial_posture": (0.1, -1.2, 1.5, -0.4, 0.8, 0.0)},
                                      canvas={"extent": 0.8}))
    env = make_env(cfg)
    try:
        np.testing.assert_allclose(env.arm.canvas_normal, [0, 1, 0])
        np.testing.assert_array_equal(env.arm.initial_posture, [0.1, -1.2, 1.5, -0.4, 0.8, 0.0])
        assert env.canvas.config.extent == 0.8 and cfg.arm.max_joint_speed == env.arm.default_joint_speed
    finally:
        env.close()
    assert main(["learn", "--config", str(tmp_path / "a" / "config.toml"), "--out", str(tmp_path / "b"),
                 "--quiet"]) == 0
    assert (tmp_path / "a" / "history.csv").read_bytes() == (tmp_path / "b" / "history.csv").read_bytes()


@pytest.mark.parametrize("args, fragment", [
    (["--posture", "0,1"], "initial_posture must be 6 finite angles"),
    (["--posture", "a,b"], "--posture must be numbers"),
    (["--canvas-normal", "0,0,0"], "canvas_normal must be 3 finite numbers, not all zero"),
    (["--extent", "-1"], "canvas.extent must be a positive length"),
])
def test_bad_canvas_and_posture_settings_are_one_sentence_and_exit_2(args, fragment, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["learn", "--urdf", str(ARMS["ur5"][0]), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1
    assert not out.exists()


#: Whole robots, one arm of which carries the pen: (file, pen frame, joints driven).  Joints off the pen's
#: chain are held fixed, so tiago_dual's 130 links and 101 degrees of freedom load.
WHOLE = {
    "tiago_dual": (ERD / "tiago_description/robots/tiago_dual.urdf", "arm_left_tool_link", 7),
    "pr2": (ERD / "pr2_description/urdf/pr2.urdf", "l_gripper_tool_frame", 7),
    "icub": (ERD / "icub_description/robots/icub.urdf", "l_hand", 10),
}


def test_tiago_dual_has_more_links_than_pybullet_holds():
    text = WHOLE["tiago_dual"][0].read_text()
    assert text.count("<link ") == 130 and text.count('type="fixed"') < text.count("<joint ")


@pytest.mark.parametrize("name", sorted(WHOLE))
def test_one_arm_of_a_whole_robot_loads_and_agrees_with_pybullet(name):
    path, pen, n = WHOLE[name]
    arm = Arm.from_urdf(path, pen_frame=pen)
    assert (arm.n_joints, arm.pen_frame) == (n, pen)
    assert testing.assert_fk_matches_pybullet(arm, samples=20, atol=1e-5, seed=3).value < 1e-5
    assert testing.assert_fk_matches_yourdfpy(arm, samples=20, atol=1e-9, seed=3).value < 1e-9


def test_a_pen_chain_of_65_revolute_joints_is_one_sentence_and_exit_2(tmp_path, capsys):
    joint = ('<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{k}"/><origin xyz="0.01 0 0"/>'
             '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    body = "".join(f'<link name="l{i}"/>' for i in range(66)) + "".join(joint.format(i=i, k=i + 1) for i in range(65))
    path = tmp_path / "long.urdf"
    path.write_text(f'<robot name="long">{body}</robot>')
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert "the chain to the pen 'l65' has 65 revolute joints; fep-bullet drives at most 64." in err
    assert err.count("\n") == 1


@pytest.mark.slow
def test_ur5_chains_a_letter_on_its_own_canvas_with_no_size_flags(tmp_path, capsys):
    """`chain` takes the canvas (UR5's reach, 1.24 m) and the letter size (0.35 of it) from the run, and the
    traced 'c' spans more than a quarter of the canvas."""
    run, out = tmp_path / "ur5", tmp_path / "chain"
    assert main(["learn", "--urdf", str(ARMS["ur5"][0]), "--preset", "quick", "--out", str(run), "--quiet"]) == 0
    assert main(["chain", "--repertoire", str(run / "repertoire.npz"), "--letter", "c", "--out", str(out)]) == 0
    capsys.readouterr()
    summary = json.loads((out / "chain_c.json").read_text())
    reach = Arm.from_urdf(ARMS["ur5"][0]).reach
    assert summary["canvas"] == {"size": 64, "extent": reach, "stroke_width": 1}
    assert summary["letter_size"] == pytest.approx(0.35 * reach)
    from fep_bullet.canvas import CanvasConfig
    from fep_bullet.experiments.chain import executed, replay_chain
    from fep_bullet.world import chain_env, load_repertoire, repertoire_config

    repertoire = load_repertoire(run)
    runs = executed(repertoire.commands(repertoire_config(repertoire).search.steps), summary["ks"],
                    summary["durations"])
    with chain_env(repertoire_config(repertoire), CanvasConfig(64, reach, 1)) as env:
        _, image = replay_chain(env, runs)
    np.testing.assert_array_equal(image, np.load(out / "chain_c.npy"))   # the drawing the chain wrote
    ys, xs = np.nonzero(image > 0.5)
    assert max(xs.max() - xs.min(), ys.max() - ys.min()) + 1 >= 64 / 4, (xs.ptp(), ys.ptp())
