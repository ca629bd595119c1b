"""``fep-bullet verify`` and ``fep_bullet.testing`` on our arm, third-party arms and arms broken on purpose."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from fep_bullet import DEFAULT_POSTURE, Arm, default_urdf, testing
from fep_bullet.errors import URDFError

from test_cli import assert_user_error, run_cli

CHECKS = ("FK: Pinocchio vs pybullet", "FK: Pinocchio vs yourdfpy", "Jacobian vs finite differences",
          "velocity control: joint speeds", "velocity control: stops at limits", "pen moves in the canvas plane")


@pytest.fixture(scope="module")
def data_path() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def table(stdout: str) -> dict[str, tuple[float, str]]:
    """The verify table as {check: (measured value, 'pass' or 'FAIL')}."""
    rows = {}
    for name in CHECKS:
        m = re.search(rf"^{re.escape(name)}\s+(\S+) \S+\s+[<>]= \S+ \S+\s+(pass|FAIL)$", stdout, re.M)
        assert m, (name, stdout)
        rows[name] = (float(m.group(1)), m.group(2))
    return rows


def with_elbow(text: str, old: str, new: str) -> str:
    """The default arm's URDF with one attribute of the elbow joint changed."""
    start = text.index('<joint name="elbow"')
    at = text.index(old, start)
    assert at < text.index("</joint>", start)
    return text[:at] + new + text[at + len(old):]


# ------------------------------------------------------------------ the command
def test_verify_default_arm_passes_every_check():
    proc = run_cli("verify", str(default_urdf()))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = table(proc.stdout)
    assert all(verdict == "pass" for _, verdict in rows.values())
    assert rows["FK: Pinocchio vs pybullet"][0] < 1e-5
    assert rows["FK: Pinocchio vs yourdfpy"][0] < 1e-9
    # Second singular value of the projected Jacobian at (-pi/12, 2pi/3): sigma1^2 + sigma2^2 = 3 + 2cos(q2)
    # and sigma1 sigma2 = |sin q2| give sigma2^2 = 0.5.
    assert rows["pen moves in the canvas plane"][0] == pytest.approx(math.sqrt(0.5), abs=1e-3)
    assert "6 of 6 checks passed." in proc.stdout
    assert "b3Warning" not in proc.stdout
    # The arm turns about z: gravity loads neither joint.
    assert "gravity takes at most 0.00 of a motor's URDF effort (joint 'shoulder' (1000 N m)" in proc.stdout


def test_verify_third_party_two_joint_arm_passes(data_path):
    proc = run_cli("verify", str(data_path / "TwoJointRobot_w_fixedJoints.urdf"), "--samples", "20")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "pen frame 'link_23_cyl', 2 joints (joint_1, joint_2); 20 random configurations" in proc.stdout
    assert all(v == "pass" for _, v in table(proc.stdout).values())


@pytest.mark.slow
def test_verify_kuka_draws_from_its_derived_start_but_not_from_straight_up(data_path):
    """The iiwa's kinematics agree.  Its derived start posture is away from singularities, so the pen can move in
    the canvas plane there; at q = 0 all its joints line up on the vertical, so the pen moves along one
    horizontal line only: rank 1, and verify exits 1 naming the start posture."""
    derived = run_cli("verify", str(data_path / "kuka_iiwa" / "model.urdf"), "--samples", "5")
    assert table(derived.stdout)["pen moves in the canvas plane"][1] == "pass", derived.stdout
    assert table(derived.stdout)["pen moves in the canvas plane"][0] > 0.1
    proc = run_cli("verify", str(data_path / "kuka_iiwa" / "model.urdf"), "--samples", "20",
                   "--posture", "0,0,0,0,0,0,0")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = table(proc.stdout)
    assert {n for n, (_, v) in rows.items() if v == "FAIL"} == {"pen moves in the canvas plane"}
    assert rows["pen moves in the canvas plane"][0] < 1e-9
    assert ("pen moves in the canvas plane FAILED" in proc.stdout
            and "at the start posture q = (0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.0000) rad "
                "(rank 1 of 2)" in proc.stdout)
    assert "5 of 6 checks passed." in proc.stdout


def test_third_party_arms_kinematics_agree(data_path):
    for path in (data_path / "xarm" / "xarm6_robot.urdf", data_path / "kuka_iiwa" / "model.urdf"):
        arm = Arm.from_urdf(path)
        assert testing.assert_fk_matches_pybullet(arm, samples=30).value < 1e-5
        assert testing.assert_fk_matches_yourdfpy(arm, samples=30).value < 1e-9
        testing.assert_jacobian_matches_finite_differences(arm, samples=30)
        # From the derived start posture the arm reaches out: joint 2's motor used to carry it 2.6 mrad (xarm6)
        # and 2.3 mrad (iiwa) past its limit.  It now brakes in time, as fast as its effort allows, and stops
        # each joint within 1e-4 rad of each limit, never past it by more.
        stop = testing.assert_velocity_control_stops_at_limits(arm, atol=1e-4)
        assert stop.value < 1e-4, stop.message


def test_verify_fails_when_pybullet_gets_a_wrong_joint_axis(write_urdf):
    """The elbow turns about y in the file pybullet loads, about z in the URDF: link 2's direction differs by
    (0, sin q2, sin q2), so the worst pen error is sqrt(2) max |sin q2|, at the sample where |sin q2| peaks."""
    broken = write_urdf(with_elbow(default_urdf().read_text(), '<axis xyz="0 0 1"/>', '<axis xyz="0 1 0"/>'),
                        "broken.urdf")
    proc = run_cli("verify", str(default_urdf()), "--bullet-urdf", str(broken), "--samples", "30", "--seed", "4")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = table(proc.stdout)
    assert {n for n, (_, v) in rows.items() if v == "FAIL"} == {"FK: Pinocchio vs pybullet"}
    qs = testing.random_configurations(Arm.from_urdf(), 30, 4)
    worst = int(np.argmax(np.abs(np.sin(qs[:, 1]))))
    expected = math.sqrt(2) * abs(math.sin(qs[worst, 1]))
    assert rows["FK: Pinocchio vs pybullet"][0] == pytest.approx(expected, rel=5e-3)  # printed to 3 digits
    check = testing.check_fk_matches_pybullet(None, samples=30, seed=4, bullet_urdf=broken)
    assert check.value == pytest.approx(expected, abs=1e-6)
    where = f"at configuration {worst + 1} of 30, q = ({qs[worst, 0]:.4f}, {qs[worst, 1]:.4f}) rad."
    assert "FK: Pinocchio vs pybullet FAILED" in proc.stdout and where in proc.stdout


@pytest.mark.parametrize("args, fragments", [
    (["verify", "no_such_arm.urdf"], ["no_such_arm.urdf", "does not exist"]),
    (["verify", "{default}", "--samples", "0"], ["--samples must be at least 1, got 0"]),
    (["verify", "{default}", "--pen-frame", "nib"], ["no link named 'nib'"]),
    (["verify", "{default}", "--bullet-urdf", "{three}"], ["has joints j1, j2, j3", "not those of"]),
])
def test_verify_bad_input_gets_one_sentence(args, fragments, write_urdf):
    from helpers import planar_3dof_urdf

    three = write_urdf(planar_3dof_urdf(), "three.urdf")
    args = [a.format(default=default_urdf(), three=three) for a in args]
    assert_user_error(run_cli(*args), *fragments)


# ------------------------------------------------------------------ the functions, failing on known answers
def test_weak_motors_in_pybullet_fail_the_speed_check(write_urdf):
    """With 0.01 N m the elbow could bring link 2 (1 kg over 1 m: 0.33 kg m^2 about it) to 0.006 rad/s in the
    0.2 s of the check, instead of 1.2; link 2 also lags as the shoulder turns, so the error exceeds 1 rad/s."""
    weak = write_urdf(with_elbow(default_urdf().read_text(), 'effort="1000"', 'effort="0.01"'), "weak.urdf")
    check = testing.check_velocity_control_tracks(None, samples=5, bullet_urdf=weak)
    assert not check.passed and check.value > 1.0 and "joint 'elbow'" in check.worst
    with pytest.raises(AssertionError, match="velocity control: joint speeds FAILED: .* joint 'elbow'"):
        testing.assert_velocity_control_tracks(None, samples=5, bullet_urdf=weak)


def test_wider_limits_in_pybullet_fail_the_limit_check(write_urdf):
    """pybullet stops the elbow at 4.0, not at the URDF's 3.14: from 0.5 rad short of 3.14 at 1.2 rad/s for
    ceil(0.5 / 0.012) + 20 = 62 periods it ends 62 * 0.012 - 0.5 = 0.244 rad past it."""
    wide = write_urdf(with_elbow(default_urdf().read_text(), 'upper="3.14"', 'upper="4.0"'), "wide.urdf")
    check = testing.check_velocity_control_stops_at_limits(None, bullet_urdf=wide)
    assert not check.passed
    assert check.value == pytest.approx(62 * 0.012 - 0.5, abs=1e-3)
    assert "joint 'elbow' driven into its upper limit 3.14 rad" in check.worst


def test_coarse_finite_differences_fail_by_the_known_factor():
    """Central differences of sines and cosines with step h give J * sin(h) / h exactly for this arm."""
    h = 0.5
    arm = Arm.from_urdf()
    check = testing.check_jacobian_matches_finite_differences(arm, samples=10, seed=1, step=h)
    qs = testing.random_configurations(arm, 10, 1)
    expected = max(np.max(np.abs(arm.jacobian(q))) for q in qs) * (1 - math.sin(h) / h)
    assert not check.passed and check.value == pytest.approx(expected, rel=1e-9)
    with pytest.raises(AssertionError, match="Jacobian vs finite differences FAILED"):
        testing.assert_jacobian_matches_finite_differences(arm, samples=10, seed=1, step=h)


def test_configurations_are_within_limits_and_follow_the_seed(data_path):
    arm = Arm.from_urdf(data_path / "xarm" / "xarm6_robot.urdf")
    qs = testing.random_configurations(arm, 500, 7)
    assert qs.shape == (500, 6)
    assert np.all(qs >= np.maximum(arm.lower, -math.pi)) and np.all(qs <= np.minimum(arm.upper, math.pi))
    np.testing.assert_array_equal(qs, testing.random_configurations(arm, 500, np.random.default_rng(7)))
    assert not np.array_equal(qs, testing.random_configurations(arm, 500, 8))


def test_two_joints_on_one_axis_cannot_draw_in_the_plane(write_urdf):
    """Two joints about z at the same point turn the pen on one circle: the projected Jacobian's columns are
    equal, rank 1."""
    from helpers import _joint, _link

    body = _link("base", 0.1) + _link("l1", 0.01) + _link("l2", 0.5) + _link("pen", 0.01)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1") + _joint("j2", "l1", "l2", "0 0 0", "0 0 1")
    body += _joint("pj", "l2", "pen", "0.5 0 0", "0 0 1", jtype="fixed")
    arm = Arm.from_urdf(write_urdf(f'<robot name="coaxial">{body}</robot>'))
    check = testing.check_pen_moves_in_canvas_plane(arm)
    assert not check.passed and check.value < 1e-12 and "rank 1 of 2" in check.worst
    with pytest.raises(AssertionError, match="pen moves in the canvas plane FAILED"):
        testing.assert_pen_moves_in_canvas_plane(arm)
    assert testing.assert_pen_moves_in_canvas_plane(Arm.from_urdf(initial_posture=DEFAULT_POSTURE)).passed


def test_bullet_file_without_the_arms_joints_is_refused(write_urdf):
    renamed = write_urdf(default_urdf().read_text().replace('"elbow"', '"knee"'), "renamed.urdf")
    with pytest.raises(URDFError, match="has joints shoulder, knee"):
        testing.check_fk_matches_pybullet(None, bullet_urdf=renamed)
