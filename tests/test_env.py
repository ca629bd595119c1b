"""DrawingEnv: run/reset/accumulate, snapshot/restore, determinism, bad commands."""

from __future__ import annotations

import numpy as np
import pytest

from fep_bullet import DrawingEnv
from fep_bullet.errors import InputError


@pytest.fixture(scope="module")
def env():
    e = DrawingEnv.from_urdf()
    yield e
    e.close()


def smooth_commands(rng: np.random.Generator, T: int = 100) -> np.ndarray:
    return np.tanh(np.cumsum(rng.normal(0, 0.3, size=(T, 2)), axis=0))


def test_run_draws_the_pinocchio_pen_path_of_the_pybullet_angles(env):
    env.reset()
    r = env.run(smooth_commands(np.random.default_rng(0)))
    assert r.image.shape == (64, 64) and r.joint_angles.shape == (100, 2) and r.pen_path.shape == (101, 2)
    np.testing.assert_array_equal(r.pen_path[0], [0.0, 0.0])
    np.testing.assert_allclose(r.pen_path[1:], env.arm.project(env.arm.pen_positions(r.joint_angles)))
    np.testing.assert_array_equal(r.joint_angles[-1], env.sim.joint_positions())
    assert r.image[32, 32] == 1.0 and r.image.sum() > 5


def test_command_scale_is_max_joint_speed(env):
    env.reset()
    r = env.run(np.tile([1.0, -1.0], (50, 1)))
    np.testing.assert_allclose(r.joint_angles[-1] - env.arm.initial_posture, [0.6, -0.6], atol=5e-4)


def test_canvas_accumulates_until_reset(env):
    rng = np.random.default_rng(1)
    env.reset()
    a = env.run(smooth_commands(rng)).image
    b = env.run(smooth_commands(rng)).image
    assert np.all(b >= a) and b.sum() > a.sum()
    env.reset()
    assert env.canvas.image.sum() == 0
    np.testing.assert_array_equal(env.sim.joint_positions(), env.arm.initial_posture)


def test_restore_gives_identical_image_and_joint_state(env):
    rng = np.random.default_rng(2)
    env.reset()
    env.run(smooth_commands(rng))
    snap = env.snapshot()
    cmds = smooth_commands(rng)
    first = env.run(cmds)
    env.run(smooth_commands(rng))  # wander off
    env.restore(snap)
    second = env.run(cmds)
    np.testing.assert_array_equal(first.image, second.image)
    np.testing.assert_array_equal(first.joint_angles, second.joint_angles)
    np.testing.assert_array_equal(first.pen_path, second.pen_path)
    env.release(snap)


def test_same_inputs_same_image_bit_for_bit(env):
    cmds = smooth_commands(np.random.default_rng(3))
    env.reset()
    a = env.run(cmds)
    env.reset()
    b = env.run(cmds)
    other = DrawingEnv.from_urdf()
    try:
        c = other.run(cmds)
    finally:
        other.close()
    for r in (b, c):
        np.testing.assert_array_equal(a.image, r.image)
        np.testing.assert_array_equal(a.joint_angles, r.joint_angles)


@pytest.mark.parametrize("bad, match", [(np.zeros((10, 3)), "shape"), (np.zeros(10), "shape"),
                                        (np.array([[0.0, np.nan]]), "NaN or inf"),
                                        (np.array([[np.inf, 0.0]]), "NaN or inf"),
                                        (np.array([[1.5, 0.0]]), r"\[-1, 1\]")])
def test_bad_velocities(env, bad, match):
    env.reset()
    with pytest.raises(InputError, match=match):
        env.run(bad)
    np.testing.assert_array_equal(env.sim.joint_positions(), env.arm.initial_posture)
