"""The tuned rollout path gives exactly the results of a straightforward one."""

from __future__ import annotations

import numpy as np
import pybullet as p

from fep_bullet import DrawingEnv, rasterize


def simple_rollout(env: DrawingEnv, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference: one pybullet call at a time, every joint guarded at every step, FK point by point."""
    sim, arm = env.sim, env.arm
    cid, body = sim.client_id, sim.body_id
    idx = [sim._idx[i] for i in range(arm.n_joints)]
    dt = sim.config.control_period
    q = [p.getJointState(body, j, physicsClientId=cid)[0] for j in idx]
    angles = []
    for a in commands * env.speed:
        cmd = list(a)
        for i in range(arm.n_joints):
            hi = (arm.upper[i] - q[i]) / dt
            lo = (arm.lower[i] - q[i]) / dt
            if cmd[i] > hi:
                cmd[i] = max(hi, 0.0)
            elif cmd[i] < lo:
                cmd[i] = min(lo, 0.0)
        p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, targetVelocities=cmd,
                                    forces=sim._forces, physicsClientId=cid)
        for _ in range(sim.config.substeps):
            p.stepSimulation(physicsClientId=cid)
        q = [p.getJointState(body, j, physicsClientId=cid)[0] for j in idx]
        angles.append(q)
    angles = np.array(angles)
    path = [np.zeros(2)] + [arm.project(arm.pen_position(qq)) for qq in angles]
    return rasterize(np.array(path), env.canvas.config), angles


def test_fast_rollout_equals_simple_rollout_bit_for_bit():
    env = DrawingEnv.from_urdf()
    try:
        rng = np.random.default_rng(0)
        cases = [np.tanh(np.cumsum(rng.normal(0, 0.3, size=(100, 2)), axis=0)) for _ in range(4)]
        cases.append(np.tile([0.2, 1.0], (100, 1)))  # drives the elbow into its limit: the guarded branch
        for cmds in cases:
            env.reset()
            fast = env.run(cmds)
            env.reset()
            img, angles = simple_rollout(env, cmds)
            np.testing.assert_array_equal(fast.joint_angles, angles)
            np.testing.assert_array_equal(fast.image, img)
        assert fast.joint_angles[:, 1].max() <= env.arm.upper[1] + 1e-5  # stopped at the limit
    finally:
        env.close()
