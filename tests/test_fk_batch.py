"""FK over a whole rollout at once (Arm.pen_positions_batch) against Pinocchio's per-configuration call."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fep_bullet import Arm, DrawingEnv, arm as arm_module

from helpers import _joint, _link, branching_urdf, continuous_urdf, spatial_3dof_urdf


def _kuka() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"


def offset_prismatic_urdf() -> str:
    """Revolute joints about tilted, negative and unaligned axes, at offsets with rotated origins, and a
    prismatic joint on the chain (held at zero)."""
    body = _link("base", 0.1) + _link("l1", 0.4) + _link("l2", 0.3) + _link("slide", 0.2) + _link("l3", 0.3)
    body += _link("pen", 0.01)
    body += _joint("a", "base", "l1", "0.05 -0.02 0.1", "0 0.6 0.8", rpy="0.3 -0.2 0.7")
    body += _joint("b", "l1", "l2", "0.4 0.01 0", "0 0 -1", rpy="0 0.25 0")
    body += """
  <joint name="s" type="prismatic">
    <parent link="l2"/><child link="slide"/>
    <origin xyz="0.3 0 0.02" rpy="0.1 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.1" effort="50" velocity="1.0"/>
  </joint>"""
    body += _joint("c", "slide", "l3", "0.2 0 0", "1 1 0", rpy="0 0 -0.4")
    body += _joint("pen_joint", "l3", "pen", "0.3 0.03 -0.01", "0 0 1", rpy="0.2 0.1 0", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="offset">{body}\n</robot>\n'


def _configs(arm: Arm, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(arm.lower, -4.0), np.minimum(arm.upper, 4.0), size=(count, arm.n_joints))


@pytest.mark.parametrize("which", ["default", "kuka", "offset_prismatic", "continuous", "spatial3", "branch"])
def test_batch_fk_equals_pinocchio_per_configuration(which, write_urdf):
    text = {"offset_prismatic": offset_prismatic_urdf, "continuous": continuous_urdf, "spatial3": spatial_3dof_urdf,
            "branch": branching_urdf}
    path = None if which == "default" else _kuka() if which == "kuka" else write_urdf(text[which]())
    arm = Arm.from_urdf(path, pen_frame="finger_a" if which == "branch" else None)
    assert arm._chain_fk is not None  # every joint of these chains is one the batch knows
    if which == "offset_prismatic":
        assert arm.held_joints == ("s",) and arm.n_joints == 3
    qs = _configs(arm, 2000)
    want = arm.pen_positions(qs)
    got = arm.pen_positions_batch(qs)
    assert np.max(np.abs(got - want)) <= 1e-12
    assert arm.pen_positions_batch(qs[:0]).shape == (0, 3)


def test_batch_fk_is_pinocchio_bit_for_bit_on_the_default_arm():
    arm = Arm.from_urdf()
    qs = _configs(arm, 50000, seed=3)
    qs[:100] = 0.0
    qs[100:200] = np.round(qs[100:200], 1)
    want = arm.pen_positions(qs)
    for got in (arm.pen_positions_batch(qs), arm._rollout_pen_positions(qs)):
        assert got.tobytes() == want.tobytes()  # sign bits of zeros included


def test_rollouts_use_the_batch_and_fall_back_to_pinocchio(monkeypatch):
    env = DrawingEnv.from_urdf(_kuka())
    try:
        rng = np.random.default_rng(0)
        r = env.run(rng.uniform(-1.0, 1.0, size=(60, env.n_joints)))
        want = env.arm.project(env.arm.pen_positions(r.joint_angles))
        np.testing.assert_allclose(r.pen_path[1:], want, rtol=0, atol=1e-12)
        monkeypatch.setattr(arm_module, "_kernel", False)  # as without numba: Pinocchio per step
        qs = r.joint_angles
        assert env.arm._rollout_pen_positions(qs).tobytes() == env.arm.pen_positions(qs).tobytes()
    finally:
        env.close()


def test_an_unknown_joint_motion_falls_back_to_pinocchio(monkeypatch):
    arm = Arm.from_urdf(_kuka())
    qs = _configs(arm, 50)
    monkeypatch.setattr(arm, "_chain_fk", None)
    assert arm.pen_positions_batch(qs).tobytes() == arm.pen_positions(qs).tobytes()
