"""Velocity control, joint limits, snapshot/restore, separate clients."""

from __future__ import annotations

import math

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


# ------------------------------------------------------------------ gravity, braking, motors, the GUI
def _pendulum_arm(write_urdf, effort: float = 5.0) -> Arm:
    """Two pitch joints about y holding 0.5 kg links out horizontally: gravity loads both."""
    from helpers import _joint, _link

    body = _link("base", 0.1) + _link("l1", 0.5) + _link("l2", 0.4) + _link("pen", 0.01)
    body += _joint("j1", "base", "l1", "0 0 0", "0 1 0") + _joint("j2", "l1", "l2", "0.5 0 0", "0 1 0")
    body += _joint("pj", "l2", "pen", "0.4 0 0", "0 1 0", jtype="fixed")
    text = f'<robot name="pendulum">{body}</robot>'.replace('effort="500"', f'effort="{effort}"')
    return Arm.from_urdf(write_urdf(text), initial_posture=[0.0, 0.0])


def test_gravity_is_compensated_by_default_and_can_be_left_on(write_urdf):
    """Held out straight, the three 0.5 kg links (centres 0.25, 0.7 and 0.905 m out) need 0.5 x 1.855 x 9.81 =
    9.10 N m at the shoulder and 0.5 x 0.605 x 9.81 = 2.97 N m at the elbow.  Compensated, a zero command holds
    the posture exactly, bit for bit; uncompensated, the 1 N m motors cannot hold it and the arm swings down."""
    arm = _pendulum_arm(write_urdf, effort=1.0)
    # Positive angles about y turn the links down, so holding them takes negative torques.
    np.testing.assert_allclose(arm.gravity_torques([0.0, 0.0]), [-0.5 * 1.855 * 9.81, -0.5 * 0.605 * 9.81],
                               rtol=1e-12)
    held = Simulation(arm.sim_urdf, arm.joint_names, arm.initial_posture, SimConfig(), arm.inertia_bound)
    hanging = Simulation(arm.sim_urdf, arm.joint_names, arm.initial_posture,
                         SimConfig(gravity_compensation=False), arm.inertia_bound)
    try:
        np.testing.assert_array_equal(held.run(np.zeros((100, 2))), np.zeros((100, 2)))
        fallen = hanging.run(np.zeros((100, 2)))
        assert fallen[-1, 0] > math.pi / 2  # it swung down through the vertical (q1 = pi/2) within the second
    finally:
        held.close()
        hanging.close()


def test_gravity_compensation_stays_out_of_config_text_unless_set():
    from fep_bullet.config import RunConfig, from_dict, to_toml

    assert "gravity_compensation" not in to_toml(RunConfig())
    off = RunConfig().replace(sim={"gravity_compensation": False})
    assert "gravity_compensation = false" in to_toml(off)
    assert from_dict({"sim": {"gravity_compensation": False}}) == off


def test_braking_speed_lands_on_the_limit():
    """At u = 1 rad/s less each 0.01 s period, from 0.03 rad out: 2 rad/s, then 1, then 0 cover 0.02 + 0.01 =
    0.03 rad; from 0.045 rad: 2.5 rad/s, then 1.5 and 0.5, cover 0.045 rad; within u x period, the room over
    one period."""
    from fep_bullet.sim import _braking_room, _braking_speed, _guard

    assert _braking_speed(0.03, 1.0, 0.01) == pytest.approx(2.0, abs=1e-12)
    assert _braking_speed(0.045, 1.0, 0.01) == pytest.approx(2.5, abs=1e-12)
    cmd = [5.0, -5.0, 0.5]
    inf = math.inf
    _guard(cmd, [0.97, -0.955, 0.995], [(0, -1.0, 1.0, 1.0, 0.01, inf), (1, -1.0, 1.0, 1.0, 0.01, inf),
                                        (2, -1.0, 1.0, 1.0, 0.01, inf)], 100.0)
    assert cmd == pytest.approx([2.0, -2.5, 0.5])  # 0.005 rad from the limit: 0.5 rad/s, within u x period
    assert _braking_room(2.5, 1.0, 0.01) == pytest.approx(0.045, abs=1e-15)  # the inverse
    cmd = [5.0]
    _guard(cmd, [0.9], [(0, -1.0, 1.0, 1.0, 0.01, 0.05)], 100.0)  # farther than the run ever needs: untouched
    assert cmd == [5.0]


def test_a_joint_without_effort_gets_an_unlimited_motor(write_urdf):
    from fep_bullet.sim import UNLIMITED_FORCE

    arm = _pendulum_arm(write_urdf, effort=0.0)
    with Simulation(arm.sim_urdf, arm.joint_names, arm.initial_posture, inertia=arm.inertia_bound) as s:
        np.testing.assert_array_equal(s.motor_forces, [UNLIMITED_FORCE, UNLIMITED_FORCE])
        assert not np.isfinite(s.speed_steps).any() or np.all(s.speed_steps > 1e6)


@pytest.mark.parametrize("display, reason", [("", "DISPLAY is not set"),
                                             (":97", "the X display ':97' cannot be opened")])
def test_gui_without_a_display_is_one_sentence_and_exit_2_before_any_work(display, reason, tmp_path):
    import os
    import subprocess
    import sys

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "fep_bullet", *args], capture_output=True, text=True,
                              env={**os.environ, "DISPLAY": display}, timeout=300)

    out = tmp_path / "run"
    proc = run("learn", "--gui", "--primitives", "2", "--iterations", "5", "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and reason in proc.stderr and "--gui" in proc.stderr
    assert "X11" not in proc.stderr + proc.stdout and not out.exists()
    config = tmp_path / "gui.toml"
    config.write_text("[sim]\ngui = true\n")
    proc = run("learn", "--config", str(config), "--out", str(out))
    assert proc.returncode == 2 and reason in proc.stderr and str(config) in proc.stderr and not out.exists()
