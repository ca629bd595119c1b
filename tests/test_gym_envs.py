"""Gymnasium environments: env_checker, seeding, action bounds, the reward's definition, planners as policies."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")  # the `gym` extra (also in `test`)
from gymnasium.utils.env_checker import check_env  # noqa: E402

from controllers.planning import planner
from controllers.reservoir import Reservoir
from fep_bullet.canvas import CanvasConfig
from fep_bullet.classifier import CHAIN_CANVAS, LetterClassifier
from fep_bullet.config import RunConfig
from fep_bullet.errors import InputError
from fep_bullet.experiments.chain import EnvWorld
from fep_bullet.gym_envs import ENV_IDS, ChainEnv, DrawEnv, random_repertoire

from helpers import planar_3dof_urdf

T = 30  # control steps per primitive: short chains


def _check(env) -> None:
    # Unbounded joint angles and pen positions are true to the arm (continuous joints, a pen off the canvas),
    # so the checker's two warnings about infinite bounds are expected; any other warning fails.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*A Box observation space m.* value is -?infinity")
        check_env(env)


def _classifier(temperature: float = 1000.0) -> LetterClassifier:
    """Two letters of constant pixel probability: 'a' 0.5 everywhere, 'b' 0.1 everywhere."""
    d = CHAIN_CANVAS.size ** 2
    return LetterClassifier(("a", "b"), np.stack([np.full(d, 0.5), np.full(d, 0.1)]), temperature, CHAIN_CANVAS)


def _chain(**kwargs) -> ChainEnv:
    kwargs = {"repertoire": random_repertoire(6, np.random.default_rng(0)), "classifier": _classifier(),
              "letter": "a", "steps": 3, "T": T, **kwargs}
    return gym.make("fep_bullet/Chain-v0", **kwargs).unwrapped


def test_ids_are_registered():
    assert set(ENV_IDS) <= set(gym.registry)
    assert gym.spec("fep_bullet/Draw-v0").entry_point == "fep_bullet.gym_envs:DrawEnv"


def test_draw_env_passes_the_env_checker():
    env = gym.make("fep_bullet/Draw-v0", canvas_image=True, max_steps=20, render_mode="rgb_array").unwrapped
    try:
        _check(env)
        obs, _ = env.reset(seed=0)
        assert set(obs) == {"joints", "pen", "canvas"} and obs["canvas"].shape == (64, 64, 1)
        assert env.render().shape == (64, 64, 3) and env.render().dtype == np.uint8
    finally:
        env.close()


def test_draw_env_takes_any_urdf(write_urdf):
    env = gym.make("fep_bullet/Draw-v0", urdf=write_urdf(planar_3dof_urdf()), pen_frame="pen", max_steps=5).unwrapped
    try:
        _check(env)
        assert env.action_space.shape == (3,) and set(env.observation_space.spaces) == {"joints", "pen"}
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            obs, reward, terminated, truncated, _ = env.step(np.ones(3, dtype=np.float32))
        assert truncated and not terminated and reward == 0.0  # no score given: no reward
    finally:
        env.close()


def test_draw_env_action_bounds():
    env = DrawEnv()
    try:
        assert env.action_space.low.tolist() == [-1.0, -1.0] and env.action_space.high.tolist() == [1.0, 1.0]
        q0 = env.reset(seed=0)[0]["joints"]
        q1 = env.step(np.array([1.0, -1.0]))[0]["joints"]
        # A command of 1 is the arm's maximum joint speed (1.2 rad/s) for one control period (0.01 s).
        dt = env.world.config.sim.control_period
        np.testing.assert_allclose(q1 - q0, [1.2 * dt, -1.2 * dt], atol=1e-5)
        # Beyond the bounds an action is clipped: 5 moves exactly as 1 does.
        env.reset(seed=0)
        clipped = env.step(np.array([5.0, -5.0]))[0]
        np.testing.assert_array_equal(clipped["joints"], q1)
    finally:
        env.close()


def test_draw_env_seeding_is_deterministic_across_instances():
    runs = []
    for _ in range(2):
        env = DrawEnv(canvas_image=True)
        try:
            obs, _ = env.reset(seed=7)
            env.action_space.seed(7)
            seq = [obs]
            for _ in range(40):
                seq.append(env.step(env.action_space.sample())[0])
            runs.append((seq, env.np_random.integers(1 << 30)))
        finally:
            env.close()
    (a, ra), (b, rb) = runs
    assert ra == rb  # reset(seed=7) seeds the env's own generator, as Gymnasium's convention asks
    for x, y in zip(a, b):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])
    assert a[-1]["canvas"].any()


def test_chain_env_passes_the_env_checker():
    env = _chain(render_mode="rgb_array")
    try:
        _check(env)
        assert env.action_space == gym.spaces.Discrete(6)
        assert env.render().shape == (64, 64, 3)
    finally:
        env.close()


def test_chain_env_reward_is_the_drop_in_expected_free_energy():
    # 'a' has w = 0.5 on every pixel, 'b' w = 0.1.  An image with c inked pixels out of d has
    #   log p(o | a) = d ln 0.5,   log p(o | b) = c ln 0.1 + (d - c) ln 0.9,
    # q = softmax(log p / t), p = (0.96, 0.01) / 0.97 for target 'a', A = H / t with
    #   H_a = d ln 2,   H_b = -d (0.1 ln 0.1 + 0.9 ln 0.9),
    # and G = sum q ln(q / p) + sum q A.  The reward of a step is G(before) - G(after).
    t, d = 1000.0, CHAIN_CANVAS.size ** 2
    p = np.array([0.96, 0.01]) / 0.97
    A = np.array([d * math.log(2), -d * (0.1 * math.log(0.1) + 0.9 * math.log(0.9))]) / t

    def G(c: int) -> float:
        z = np.array([d * math.log(0.5), c * math.log(0.1) + (d - c) * math.log(0.9)]) / t
        q = np.exp(z - z.max())
        q /= q.sum()
        return float(np.sum(q * np.log(q / p)) + q @ A)

    env = _chain()
    try:
        obs, info = env.reset(seed=0)
        assert not obs.any() and info["efe"] == pytest.approx(G(0), rel=1e-9)
        total, inked = 0.0, [0]
        for k in (2, 0, 5):
            obs, reward, terminated, truncated, info = env.step(k)
            inked.append(int((obs == 255).sum()))
            assert set(np.unique(obs)) <= {0, 255}
            assert reward == pytest.approx(G(inked[-2]) - G(inked[-1]), rel=1e-9, abs=1e-9)
            total += reward
        assert terminated and not truncated and inked[-1] > inked[1] > 0
        assert total == pytest.approx(G(0) - G(inked[-1]), rel=1e-9, abs=1e-9)  # the return
        assert info["hit"] == bool(info["q"][0] > info["q"][1])
        with pytest.raises(InputError, match="action 6 is not a primitive"):
            env.step(6)
    finally:
        env.close()


def test_chain_env_seeding_is_deterministic_across_instances():
    runs = []
    for _ in range(2):
        env = _chain()
        try:
            obs, _ = env.reset(seed=3)
            env.action_space.seed(3)
            seq, rewards = [obs], []
            for _ in range(3):
                obs, reward, *_ = env.step(env.action_space.sample())
                seq.append(obs)
                rewards.append(reward)
            runs.append((seq, rewards))
        finally:
            env.close()
    for x, y in zip(runs[0][0], runs[1][0]):
        np.testing.assert_array_equal(x, y)
    assert runs[0][1] == runs[1][1]


def test_planners_are_policies_of_the_chain_env():
    env = _chain()
    try:
        for name, width in (("greedy", None), ("beam", 3)):
            env.reset(seed=0)
            g0 = env._g
            ks = env.plan(planner(name, width))
            before = env.world.canvas.image.copy()
            assert not before.any()  # planning put the world back
            total = 0.0
            for k in ks:
                obs, reward, terminated, _, info = env.step(k)
                total += reward
            assert terminated and len(ks) == 3
            # The planner's own result, from a fresh reset, reaches the same canvas and G bit for bit.
            env.reset(seed=0)
            res = planner(name, width)(EnvWorld(env.world), env.commands, env.scorer, 3, log_pref=env.scorer.log_pref)
            assert res.ks.tolist() == ks
            np.testing.assert_array_equal(res.images[-1], (obs[..., 0] == 255).reshape(-1).astype(float))
            assert info["efe"] == env.scorer(res.images[-1])[0] and info["complexity"] == res.risk
            assert total == pytest.approx(g0 - info["efe"], abs=1e-12)
        # Mid-episode, a planner plans the remaining steps only.
        env.reset(seed=0)
        env.step(1)
        assert len(env.plan(planner("beam", 2))) == 2
    finally:
        env.close()


def test_random_repertoire_comes_from_the_generator_passed_in():
    a = random_repertoire(4, np.random.default_rng(5))
    b = random_repertoire(4, np.random.default_rng(5))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.x.shape == (4, RunConfig().reservoir.n_units)
    assert not np.array_equal(a.x, random_repertoire(4, np.random.default_rng(6)).x)
    assert a.commands(5).shape == (4, 5, 2)


def test_chain_env_refuses_a_repertoire_for_another_arm():
    rep = random_repertoire(3, np.random.default_rng(0))
    rep3 = dataclasses.replace(rep, reservoir=Reservoir(RunConfig().reservoir, 3))  # 3 outputs, a 2-joint arm
    clf = LetterClassifier(("a", "b"), np.full((2, 16), 0.3), 10.0, CanvasConfig(size=4, extent=2.0))
    with pytest.raises(InputError, match="3 outputs but the arm has 2 joints"):
        ChainEnv(repertoire=rep3, classifier=clf, letter="a", T=T)


def test_draw_env_reward_with_a_scorer_is_the_drop_in_expected_free_energy():
    clf = _classifier()
    env = DrawEnv(score=clf.scorer("a"), max_steps=60)
    try:
        _, info = env.reset(seed=0)
        g = [info["efe"]]
        total = 0.0
        for _ in range(60):
            _, reward, _, truncated, info = env.step(np.array([1.0, 0.3]))
            g.append(info["efe"])
            assert reward == g[-2] - g[-1]
            total += reward
        assert truncated and g[-1] != g[0]
        assert total == pytest.approx(g[0] - g[-1], abs=1e-12)
        assert g[-1] == clf.scorer("a")(env.world.canvas.image.reshape(-1))[0]
    finally:
        env.close()


def test_the_policies_example_runs():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "chain_env_policies.py"
    out = subprocess.run([sys.executable, str(script), "--n", "4", "--steps", "2", "--episodes", "2", "--width", "2",
                          "--rl-steps", "256"], capture_output=True, text=True, timeout=600, check=True).stdout
    lines = out.splitlines()
    assert lines[0] == "letter 'c', 4 primitives, M = 2, T = 100"
    for name in ("random (2 episodes)", "greedy", "beam (B = 2)"):
        assert any(line.startswith(name) and "complexity" in line and "hit" in line for line in lines), out


# ------------------------------------------------------------------ one world, however it is built
def test_ur5_gets_the_same_world_from_the_cli_path_and_from_drawenv():
    """learn --urdf's path (options -> config -> resolve -> make_env) and DrawEnv(urdf=...) give UR5 the same
    derived joint speed, canvas and start posture: its own, not the default arm's 1.2 rad/s and 2 m."""
    import importlib.metadata

    from fep_bullet.cli import build_parser
    from fep_bullet.experiments.common import config_from_args
    from fep_bullet.experiments.world import make_env, resolve

    ur5 = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf")
    cfg = resolve(config_from_args(build_parser().parse_args(["learn", "--urdf", str(ur5), "--out", "unused"])))
    cli, gym_env = make_env(cfg), DrawEnv(urdf=ur5)
    try:
        world = gym_env.world
        np.testing.assert_array_equal(world.speed, cli.speed)
        assert world.canvas.config == cli.canvas.config
        np.testing.assert_array_equal(world.arm.initial_posture, cli.arm.initial_posture)
        assert world.config.max_joint_speed == cfg.arm.max_joint_speed == cli.arm.default_joint_speed != 1.2
        assert world.canvas.config.extent == pytest.approx(cli.arm.reach) and cli.arm.reach != 2.0
        assert gym_env.observation_space["joints"].shape == (6,)
    finally:
        cli.close()
        gym_env.close()


def test_the_gymnasium_module_imports_nothing_of_the_commands():
    import subprocess
    import sys

    code = ("import sys, fep_bullet.gym_envs; "
            "print(sorted(m for m in sys.modules if m.startswith('fep_bullet.experiments')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
