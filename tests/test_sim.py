"""Velocity control, joint limits, snapshot/restore, separate clients."""

from __future__ import annotations

import numpy as np
import pytest

from fep_bullet import Arm, SimConfig, Simulation
from fep_bullet.errors import ParameterError
from fep_bullet.testing import assert_velocity_control_stops_at_limits, assert_velocity_control_tracks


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
    np.testing.assert_allclose(sim.joint_velocities(), [0.8, -0.5], atol=1e-3)


def test_joints_reach_the_commanded_speed_within_one_period():
    # Both joints at 1.2 rad/s from the start posture and 50 others: from the second 0.01 s
    # period on, each period's speed is within 1e-3 rad/s of the command (1e-5 rad per period).
    check = assert_velocity_control_tracks(None, samples=50, atol=1e-3, settle=1)
    assert check.value < 1e-3


def test_joint_stops_at_its_limit():
    # Each joint, 0.5 rad short of each of its +-3.14 rad limits, driven into it at 2 rad/s (the URDF's
    # velocity limit) then held there for 20 periods: never past it, and within 1e-4 rad of it at the end.
    assert_velocity_control_stops_at_limits(None, atol=1e-4, speed=2.0)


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
