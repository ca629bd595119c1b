"""Velocity control, joint limits, snapshot/restore, separate clients."""

from __future__ import annotations

import numpy as np
import pytest

from fep_bullet import Arm, SimConfig, Simulation
from fep_bullet.errors import ParameterError


@pytest.fixture
def sim():
    arm = Arm.from_urdf()
    s = Simulation(arm.urdf_path, arm.joint_names, arm.initial_posture, SimConfig())
    yield s
    s.close()


def test_constant_command_moves_joint_at_that_speed(sim):
    # 0.8 rad/s and -0.5 rad/s for 1 s (100 control periods of 0.01 s).
    q0 = sim.joint_positions()
    q = sim.run(np.tile([0.8, -0.5], (100, 1)))
    moved = q[-1] - q0
    # Bound: the 1000 N m motors reach the target speed within the first step;
    # the angle error after 1 s is below 5e-4 rad (measured 1.1e-4 rad on the
    # elbow, from the coupling of the two links), i.e. under 0.02 px of pen.
    np.testing.assert_allclose(moved, [0.8, -0.5], atol=5e-4)
    np.testing.assert_allclose(np.diff(q[:, 0]), 0.008, atol=1e-5)
    np.testing.assert_allclose(sim.joint_velocities(), [0.8, -0.5], atol=1e-3)


def test_joint_stops_at_its_limit(sim):
    # The elbow starts at 2.094 rad; at 2 rad/s it reaches the 3.14 rad limit in ~0.5 s.
    q = sim.run(np.tile([0.0, 2.0], (150, 1)))
    assert q[:, 1].max() <= 3.14 + 1e-4
    np.testing.assert_allclose(q[-1, 1], 3.14, atol=1e-4)
    np.testing.assert_allclose(q[-20:, 1], q[-1, 1], atol=1e-3)  # it stays there


def test_reset_returns_to_initial_posture(sim):
    sim.run(np.tile([1.0, 1.0], (30, 1)))
    sim.reset()
    np.testing.assert_array_equal(sim.joint_positions(), sim.initial_posture)
    np.testing.assert_array_equal(sim.joint_velocities(), [0.0, 0.0])


def test_restore_brings_back_the_exact_state_and_command(sim):
    sim.run(np.tile([0.7, -0.4], (20, 1)))
    snap = sim.snapshot()
    cmds = np.random.default_rng(0).uniform(-1.5, 1.5, size=(60, 2))
    first = sim.run(cmds)
    sim.restore(snap)
    second = sim.run(cmds)
    np.testing.assert_array_equal(first, second)
    # After a restore with no new command the arm keeps the snapshot's command.
    sim.restore(snap)
    sim._send(sim._command)
    q_before = sim.joint_positions()
    import pybullet as p
    p.stepSimulation(physicsClientId=sim.client_id)
    np.testing.assert_allclose(sim.joint_positions() - q_before, [0.007, -0.004], atol=1e-6)
    sim.release(snap)


def test_each_simulation_owns_its_client():
    arm = Arm.from_urdf()
    a = Simulation(arm.urdf_path, arm.joint_names, arm.initial_posture)
    b = Simulation(arm.urdf_path, arm.joint_names, arm.initial_posture)
    try:
        assert a.client_id != b.client_id
        a.run(np.tile([1.0, 0.0], (50, 1)))
        np.testing.assert_array_equal(b.joint_positions(), arm.initial_posture)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("kwargs, field", [({"control_period": 0.0}, "control_period"),
                                           ({"substeps": 0}, "substeps"),
                                           ({"motor_force": -1.0}, "motor_force")])
def test_bad_sim_config(kwargs, field):
    with pytest.raises(ParameterError, match=field):
        SimConfig(**kwargs)


def test_default_arm_moves_bit_for_bit_alike_from_its_file_and_from_the_generated_urdf():
    """pybullet loads the URDF text that Arm generates; for the default arm its physics is the file's."""
    arm = Arm.from_urdf()
    v = np.random.default_rng(4).uniform(-1.2, 1.2, size=(600, 2))
    runs = []
    for source in (arm.urdf_path, arm.sim_urdf):
        s = Simulation(source, arm.joint_names, arm.initial_posture)
        try:
            runs.append(np.concatenate([s.run(v[i:i + 100]) for i in range(0, 600, 100)]))
        finally:
            s.close()
    assert "<collision" not in arm.sim_urdf
    np.testing.assert_array_equal(runs[0], runs[1])
