"""Shared fixtures: URDF writers for arms the tests build themselves."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

# The shared Character Trajectories copy beside the checkout, unless the
# environment (CI sets it) points elsewhere.
os.environ.setdefault("FEP_BULLET_DATA",
                      str(Path(__file__).resolve().parents[1].parent / "shared" / "data" / "character_trajectories"))


def _link(name: str, length: float, axis_dir: str = "x") -> str:
    ox = {"x": f"{length / 2} 0 0", "z": f"0 0 {length / 2}"}[axis_dir]
    size = {"x": f"{length} 0.04 0.04", "z": f"0.04 0.04 {length}"}[axis_dir]
    inertia = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'
    return f"""
  <link name="{name}">
    <inertial><origin xyz="{ox}" rpy="0 0 0"/><mass value="0.5"/><inertia {inertia}/></inertial>
    <visual><origin xyz="{ox}" rpy="0 0 0"/><geometry><box size="{size}"/></geometry></visual>
    <collision><origin xyz="{ox}" rpy="0 0 0"/><geometry><box size="{size}"/></geometry></collision>
  </link>"""


def _joint(name: str, parent: str, child: str, xyz: str, axis: str, rpy: str = "0 0 0",
           jtype: str = "revolute") -> str:
    limit = '<limit lower="-3.0" upper="3.0" effort="500" velocity="3.0"/>' if jtype == "revolute" else ""
    ax = f'<axis xyz="{axis}"/>' if jtype != "fixed" else ""
    return f"""
  <joint name="{name}" type="{jtype}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>{ax}{limit}
  </joint>"""


def planar_3dof_urdf() -> str:
    """Three revolute joints about z, links 0.5, 0.4, 0.3 m, pen at the tip."""
    body = _link("base", 0.1) + _link("l1", 0.5) + _link("l2", 0.4) + _link("l3", 0.3) + _link("pen", 0.01)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1")
    body += _joint("j2", "l1", "l2", "0.5 0 0", "0 0 1")
    body += _joint("j3", "l2", "l3", "0.4 0 0", "0 0 1")
    body += _joint("pen_joint", "l3", "pen", "0.3 0 0", "0 0 1", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="planar3">{body}\n</robot>\n'


def spatial_3dof_urdf() -> str:
    """A non-planar arm: yaw about z, then two pitches about y, with offsets and a tilted origin."""
    body = _link("base", 0.1) + _link("l1", 0.3, "z") + _link("l2", 0.5) + _link("l3", 0.4) + _link("tip", 0.01)
    body += _joint("yaw", "base", "l1", "0 0 0.1", "0 0 1")
    body += _joint("pitch1", "l1", "l2", "0 0 0.3", "0 1 0", rpy="0.1 0 0")
    body += _joint("pitch2", "l2", "l3", "0.5 0 0", "0 1 0")
    body += _joint("tip_joint", "l3", "tip", "0.4 0.02 0", "0 0 1", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="spatial3">{body}\n</robot>\n'


def branching_urdf() -> str:
    """A 2-joint arm whose last link carries two fingers: the tip is ambiguous."""
    body = _link("base", 0.1) + _link("l1", 0.5) + _link("l2", 0.4) + _link("finger_a", 0.1) + _link("finger_b", 0.1)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1")
    body += _joint("j2", "l1", "l2", "0.5 0 0", "0 0 1")
    body += _joint("fa", "l2", "finger_a", "0.4 0.02 0", "0 0 1")
    body += _joint("fb", "l2", "finger_b", "0.4 -0.02 0", "0 0 1")
    return f'<?xml version="1.0"?>\n<robot name="branching">{body}\n</robot>\n'


def continuous_urdf() -> str:
    """Two joints about z, the first continuous (nq = 2 in Pinocchio)."""
    body = _link("base", 0.1) + _link("l1", 0.6) + _link("l2", 0.5) + _link("pen", 0.01)
    body += _joint("j1", "base", "l1", "0 0 0", "0 0 1", jtype="continuous")
    body += _joint("j2", "l1", "l2", "0.6 0 0", "0 0 1")
    body += _joint("pen_joint", "l2", "pen", "0.5 0 0", "0 0 1", jtype="fixed")
    return f'<?xml version="1.0"?>\n<robot name="cont">{body}\n</robot>\n'


@pytest.fixture
def write_urdf(tmp_path: Path):
    """Write URDF text to a file in tmp_path and return its path."""
    def write(text: str, name: str = "arm.urdf") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


@pytest.fixture(scope="session")
def pybullet_two_joint() -> Path:
    """pybullet_data's TwoJointRobot_w_fixedJoints.urdf."""
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "TwoJointRobot_w_fixedJoints.urdf"


def closed_form_2dof(q, l1: float = 1.0, l2: float = 1.0):
    """Pen position of the default arm for angles q = (q1, q2)."""
    return (l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
            l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1]), 0.0)
