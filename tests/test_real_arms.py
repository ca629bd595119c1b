"""A corpus of published arm URDFs: each loads, agrees with pybullet, draws and learns.

The arms come from two robot-description packages: ``example-robot-data``
(installed with the ``test`` extra; its URDFs reference ``package://`` meshes,
many of them COLLADA) and ``pybullet_data`` (inside pybullet).  Their files are
found from Python, where pip put them.
"""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from controllers.reservoir import Reservoir
from fep_bullet import Arm, testing
from fep_bullet.cli import main
from fep_bullet.config import RunConfig
from fep_bullet.experiments.learn import OUTPUTS
from fep_bullet.experiments.world import PrimitiveWorld, make_env, resolve


def _robots() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


ERD, PBD = _robots(), Path(pybullet_data.getDataPath())
#: name: (file, maker, joints driven, pen frame the arm picks by itself)
ARMS = {
    "ur5": (ERD / "ur_description/urdf/ur5_robot.urdf", "Universal Robots", 6, "ee_link"),
    "ur10": (ERD / "ur_description/urdf/ur10_robot.urdf", "Universal Robots", 6, "ee_link"),
    "panda": (ERD / "panda_description/urdf/panda.urdf", "Franka", 7, "panda_hand_tcp"),
    "kinova": (ERD / "kinova_description/robots/kinova.urdf", "Kinova", 6, "j2s6s200_end_effector"),
    "xarm7": (ERD / "xarm_description/urdf/xarm7.urdf", "UFACTORY", 7, "link_eef"),
    "z1": (ERD / "z1_description/urdf/z1.urdf", "Unitree", 6, "gripperStator"),
    "so101": (ERD / "so_arm_description/urdf/so101.urdf", "TheRobotStudio", 5, "gripper_frame_link"),
    "talos_left_arm": (ERD / "talos_data/robots/talos_left_arm.urdf", "PAL Robotics", 6, "wrist_left_ft_tool_link"),
    "kuka_iiwa": (PBD / "kuka_iiwa/model.urdf", "KUKA", 7, "lbr_iiwa_link_7"),
    "xarm6": (PBD / "xarm/xarm6_robot.urdf", "UFACTORY", 6, "link6"),
    "franka_panda": (PBD / "franka_panda/panda.urdf", "Franka", 7, "panda_grasptarget"),
}


def test_the_corpus_spans_two_packages_eight_arms_and_three_makers():
    assert len(ARMS) >= 8 and len({m for _, m, _, _ in ARMS.values()}) >= 3
    assert {ERD, PBD} == {f.parents[2] if f.is_relative_to(ERD) else PBD for f, *_ in ARMS.values()}
    assert any(f.suffix == ".dae" for f in ERD.glob("*/meshes/**/*"))  # meshes no loader of ours reads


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


@pytest.mark.parametrize("name", [k for k, v in sorted(ARMS.items()) if v[2] >= 6])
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
