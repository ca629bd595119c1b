"""Kinematics: Pinocchio FK against closed forms, pybullet and yourdfpy; URDF errors."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from fep_bullet import DEFAULT_POSTURE, Arm, DrawingEnv, SimConfig, Simulation, default_urdf, testing, urdf_model
from fep_bullet.errors import InputError, PenFrameError, URDFError
from fep_bullet.testing import (assert_fk_matches_pybullet, assert_fk_matches_yourdfpy,
                                assert_jacobian_matches_finite_differences, random_configurations)

from helpers import (branching_urdf, closed_form_2dof, continuous_urdf, planar_3dof_urdf,
                     spatial_3dof_urdf)


def test_default_arm_is_installed_and_found():
    path = default_urdf()
    assert path.name == "planar_2dof.urdf" and path.is_file()
    arm = Arm.from_urdf()
    assert arm.joint_names == ("shoulder", "elbow")
    assert arm.pen_frame == "pen"
    np.testing.assert_allclose(arm.lower, [-3.14, -3.14])
    np.testing.assert_allclose(arm.upper, [3.14, 3.14])
    np.testing.assert_allclose(arm.velocity_limits, [2.0, 2.0])
    np.testing.assert_allclose(arm.initial_posture, DEFAULT_POSTURE)


def test_fk_matches_closed_form_on_1000_configurations():
    arm = Arm.from_urdf()
    qs = random_configurations(arm, 1000, 0)
    expected = np.array([closed_form_2dof(q) for q in qs])
    np.testing.assert_allclose(arm.pen_positions(qs), expected, atol=1e-9, rtol=0)
    for q, e in zip(qs[:50], expected[:50]):
        np.testing.assert_allclose(arm.pen_position(q), e, atol=1e-9, rtol=0)


def test_pen_start_and_canvas_plane_of_default_arm():
    arm = Arm.from_urdf()
    np.testing.assert_allclose(arm.pen_start, closed_form_2dof(DEFAULT_POSTURE), atol=1e-12)
    np.testing.assert_allclose(arm.canvas_normal, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(arm.project(arm.pen_start), [0, 0], atol=1e-12)
    pts = arm.pen_start + np.array([[0.1, -0.2, 0.3]])
    np.testing.assert_allclose(arm.project(pts), [[0.1, -0.2]], atol=1e-12)


def test_jacobian_matches_finite_differences_and_closed_form():
    arm = Arm.from_urdf()
    rng = np.random.default_rng(1)
    for q in random_configurations(arm, 20, rng):
        J = arm.jacobian(q)
        q1, q12 = q[0], q[0] + q[1]
        closed = np.array([[-math.sin(q1) - math.sin(q12), -math.sin(q12)],
                           [math.cos(q1) + math.cos(q12), math.cos(q12)],
                           [0.0, 0.0]])
        np.testing.assert_allclose(J, closed, atol=1e-9)
    assert_jacobian_matches_finite_differences(arm, samples=20, seed=1, atol=1e-6)


@pytest.mark.parametrize("which", ["default", "two_joint_pybullet_data", "planar3", "spatial3"])
def test_pinocchio_fk_matches_pybullet(which, write_urdf, pybullet_two_joint):
    path = {"default": default_urdf(), "two_joint_pybullet_data": pybullet_two_joint,
            "planar3": None, "spatial3": None}[which]
    if which == "planar3":
        path = write_urdf(planar_3dof_urdf())
    elif which == "spatial3":
        path = write_urdf(spatial_3dof_urdf())
    assert_fk_matches_pybullet(path, samples=200, atol=1e-5, seed=2)


def test_pybullet_data_arm_tip_is_found(pybullet_two_joint):
    arm = Arm.from_urdf(pybullet_two_joint)
    assert arm.joint_names == ("joint_1", "joint_2")
    assert arm.pen_frame == "link_23_cyl"


@pytest.mark.parametrize("which", ["default", "spatial3", "continuous"])
def test_yourdfpy_fk_matches_pinocchio(which, write_urdf):
    path = {"default": default_urdf(), "spatial3": None, "continuous": None}[which]
    if which == "spatial3":
        path = write_urdf(spatial_3dof_urdf())
    elif which == "continuous":
        path = write_urdf(continuous_urdf())
    assert_fk_matches_yourdfpy(path, samples=50, atol=1e-9, seed=3)


def test_continuous_joint_uses_cos_sin(write_urdf):
    arm = Arm.from_urdf(write_urdf(continuous_urdf()))
    assert arm.model.nq == 3  # continuous (2) + revolute (1)
    q = np.array([2.5, -0.7])
    expected = closed_form_2dof(q, 0.6, 0.5)
    np.testing.assert_allclose(arm.pen_position(q), expected, atol=1e-12)


def test_spatial_arm_projects_onto_plane_normal_to_first_axis(write_urdf):
    arm = Arm.from_urdf(write_urdf(spatial_3dof_urdf()))
    np.testing.assert_allclose(arm.canvas_normal, [0, 0, 1], atol=1e-12)
    q = np.array([0.3, 0.2, -0.4])
    pos = arm.pen_position(q)
    np.testing.assert_allclose(arm.project(pos), (pos - arm.pen_start)[:2], atol=1e-12)


def test_branch_off_the_pen_chain_is_held_neutral(write_urdf):
    arm = Arm.from_urdf(write_urdf(branching_urdf()), pen_frame="finger_a")
    assert arm.joint_names == ("j1", "j2", "fa")
    arm_l2 = Arm.from_urdf(write_urdf(branching_urdf()), pen_frame="l2")
    assert arm_l2.joint_names == ("j1", "j2")


# ---------------------------------------------------------------- bad input
def test_missing_file(tmp_path):
    with pytest.raises(URDFError, match="does not exist"):
        Arm.from_urdf(tmp_path / "nope.urdf")


def test_not_xml(write_urdf):
    with pytest.raises(URDFError, match="not well-formed XML"):
        Arm.from_urdf(write_urdf("this is { not xml"))


def test_not_a_urdf(write_urdf):
    with pytest.raises(URDFError, match="root element is <html>"):
        Arm.from_urdf(write_urdf("<html><body/></html>"))


def test_no_revolute_joint(write_urdf):
    text = ('<robot name="r"><link name="a"/><link name="b"/>'
            '<joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(URDFError, match="no revolute joint"):
        Arm.from_urdf(write_urdf(text))


def test_branching_tree_without_pen_frame(write_urdf):
    with pytest.raises(PenFrameError, match="branches at link 'l2'"):
        Arm.from_urdf(write_urdf(branching_urdf()))


def test_unknown_pen_frame(write_urdf):
    with pytest.raises(PenFrameError, match="no link named 'nib'"):
        Arm.from_urdf(write_urdf(planar_3dof_urdf()), pen_frame="nib")


def test_entity_declaration_is_refused(write_urdf):
    bomb = ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;">]>'
            '<robot name="r"><link name="&b;"/></robot>')
    with pytest.raises(URDFError, match="entities"):
        Arm.from_urdf(write_urdf(bomb))


def test_bad_numbers_and_names(write_urdf):
    text = planar_3dof_urdf().replace('lower="-3.0"', 'lower="abc"', 1)
    with pytest.raises(URDFError, match="'abc', not a number"):
        Arm.from_urdf(write_urdf(text))
    text = planar_3dof_urdf().replace('<child link="l2"/>', '<child link="ghost"/>')
    with pytest.raises(URDFError, match="'ghost', which is not defined"):
        Arm.from_urdf(write_urdf(text))


def test_bad_joint_angles():
    arm = Arm.from_urdf()
    with pytest.raises(InputError, match="shape"):
        arm.pen_position(np.zeros(3))
    with pytest.raises(InputError, match="NaN or inf"):
        arm.pen_positions(np.array([[0.0, np.nan]]))
    with pytest.raises(InputError, match="outside its limits"):
        Arm.from_urdf(initial_posture=[0.0, 4.0])


def test_generated_urdf_keeps_kinematics_and_drops_meshes_and_other_tags(write_urdf, tmp_path):
    """pybullet and Pinocchio read our text: no mesh, material reference, gazebo or transmission reaches them."""
    (tmp_path / "broken.dae").write_text("<COLLADA><asset/></COLLADA>")  # pybullet's reader crashes on this
    text = planar_3dof_urdf().replace(
        '<geometry><box size="0.5 0.04 0.04"/></geometry></visual>',
        '<geometry><mesh filename="package://no_such_pkg/meshes/l1.dae"/></geometry><material name=""/></visual>', 1)
    text = text.replace('<geometry><box size="0.4 0.04 0.04"/></geometry></visual>',
                        '<geometry><mesh filename="broken.dae"/></geometry></visual>', 1)
    text = text.replace("</robot>", '<gazebo reference="l1"><material>Gazebo/Grey</material></gazebo>'
                        '<transmission name="t"><type>x</type><joint name="j1"/></transmission>'
                        '<ros2_control name="r" type="system"><hardware/></ros2_control></robot>')
    assert text.count("<mesh") == 2
    arm = Arm.from_urdf(write_urdf(text))
    reference = Arm.from_urdf(write_urdf(planar_3dof_urdf(), "plain.urdf"))
    qs = random_configurations(arm, 20, 5)
    np.testing.assert_array_equal(arm.pen_positions(qs), reference.pen_positions(qs))
    for tag in ("<mesh", "gazebo", "transmission", "ros2_control", "<collision", "package://"):
        assert tag not in arm.sim_urdf
    assert arm.sim_urdf.count("<cylinder") >= 2  # the mesh links are drawn as sticks
    env = DrawingEnv(arm)
    try:
        assert np.all(np.isfinite(env.run(np.ones((10, 3))).pen_path))
    finally:
        env.close()


XACRO = '''<?xml version="1.0"?>
<robot name="two" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="len" value="0.5"/>
  <xacro:macro name="bar" params="name">
    <link name="${name}"><inertial><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  </xacro:macro>
  <xacro:bar name="base"/><xacro:bar name="l1"/><xacro:bar name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="${len} 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
</robot>
'''


def test_xacro_without_the_extra_is_refused_with_the_command_that_compiles_it(write_urdf, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "xacro", None)  # as if the extra were not installed
    with pytest.raises(URDFError, match=r"xacro file; install the 'xacro' extra .* `xacro .* -o arm.urdf`"):
        Arm.from_urdf(write_urdf(XACRO, "arm.urdf.xacro"))


def test_xacro_is_compiled_with_the_extra(write_urdf):
    pytest.importorskip("xacro")
    arm = Arm.from_urdf(write_urdf(XACRO, "arm.urdf.xacro"))
    assert arm.joint_names == ("j1", "j2") and arm.pen_frame == "l2" and arm.reach == 0.5
    np.testing.assert_allclose(arm.pen_position(np.zeros(2)), [0.5, 0, 0], atol=1e-12)


def test_xacro_finds_the_packages_it_includes_without_ros(tmp_path, monkeypatch):
    """A description package as published: the arm includes its macros through $(find its_package)."""
    pytest.importorskip("xacro")
    pkg = tmp_path / "ws" / "src" / "two_description"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "package.xml").write_text('<?xml version="1.0"?><package format="2"><name>two_description</name>'
                                     '</package>')
    macro, body = XACRO.split("</xacro:macro>")
    (pkg / "urdf" / "macros.xacro").write_text(macro + "</xacro:macro>\n</robot>\n")
    include = '<xacro:include filename="$(find two_description)/urdf/macros.xacro"/>'
    arm_text = macro.split("<xacro:macro")[0] + include + body
    (pkg / "urdf" / "two.urdf.xacro").write_text(arm_text)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    arm = Arm.from_urdf(pkg / "urdf" / "two.urdf.xacro")
    assert arm.joint_names == ("j1", "j2") and arm.reach == 0.5
    elsewhere = tmp_path / "elsewhere" / "two.urdf.xacro"
    elsewhere.parent.mkdir()
    elsewhere.write_text(arm_text)
    with pytest.raises(URDFError, match=r"xacro's \$\(find two_description\) names a package that neither ROS nor "
                                        r"a search beside the file finds; add the folder that holds it to "
                                        r"ROS_PACKAGE_PATH\.$"):
        Arm.from_urdf(elsewhere)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(pkg.parent))
    assert Arm.from_urdf(elsewhere).joint_names == ("j1", "j2")


def test_mimic_joint_on_the_chain_is_refused_by_name(write_urdf):
    text = planar_3dof_urdf().replace('<joint name="j3" type="revolute">',
                                      '<joint name="j3" type="revolute"><mimic joint="j2" multiplier="1"/>')
    with pytest.raises(URDFError, match="joint 'j3' on the chain to the pen mimics joint 'j2'"):
        Arm.from_urdf(write_urdf(text))


def test_pen_frame_skips_gripper_joints_and_prefers_tool_frames(write_urdf):
    """Past the last arm joint: a gripper's revolute jaws are not followed; tool0 beats another fixed tip."""
    text = planar_3dof_urdf().replace('<link name="pen">', '<link name="flange_mount">').replace(
        '<child link="pen"/>', '<child link="flange_mount"/>')
    extra = ('<link name="tool0"/><link name="camera"/><link name="gripper_jaw"/>'
             '<joint name="t" type="fixed"><parent link="flange_mount"/><child link="tool0"/>'
             '<origin xyz="0.05 0 0"/></joint>'
             '<joint name="c" type="fixed"><parent link="flange_mount"/><child link="camera"/>'
             '<origin xyz="0 0.1 0"/></joint>'
             '<joint name="gripper_joint" type="revolute"><parent link="flange_mount"/><child link="gripper_jaw"/>'
             '<axis xyz="0 0 1"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>')
    arm = Arm.from_urdf(write_urdf(text.replace("</robot>", extra + "</robot>")))
    assert arm.pen_frame == "tool0" and arm.joint_names == ("j1", "j2", "j3")
    # pybullet gets the driven joints and the pen; the jaw, the camera and the mount are merged into l3.
    assert re.findall(r'<joint name="([^"]+)"', arm.sim_urdf) == ["j1", "j2", "j3", "t"]
    assert '<joint name="t" type="fixed"><parent link="l3"/>' in arm.sim_urdf


def test_links_on_fixed_joints_are_merged_for_pybullet_with_the_same_dynamics(write_urdf):
    """A heavy, tilted box on a fixed joint: merged into its parent, the arm falls as with the fixed joint."""
    box = ('<link name="box"><inertial><origin xyz="0.1 0.05 0" rpy="0.3 0 0.2"/><mass value="2"/>'
           '<inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>'
           '<joint name="box_joint" type="fixed"><parent link="l2"/><child link="box"/>'
           '<origin xyz="0.2 0 0.1" rpy="0 0.5 0.1"/></joint>')
    path = write_urdf(spatial_3dof_urdf().replace("</robot>", box + "</robot>"))
    arm = Arm.from_urdf(path)
    assert '<link name="box"' not in arm.sim_urdf and '<link name="tip"' in arm.sim_urdf
    parsed = urdf_model.parse(path)
    pen, chain = urdf_model.find_pen(parsed, None)
    unmerged = urdf_model.generate(parsed, chain, pen, geometry=False)
    assert '<link name="box"' in unmerged
    runs = []
    for text in (arm.sim_urdf, unmerged):
        s = Simulation(text, arm.joint_names, np.array([0.3, 0.4, -0.5]),
                       SimConfig(motor_force=1e-9, gravity_compensation=False))
        try:
            runs.append(s.run(np.zeros((100, 3))))  # no motor torque: the arm falls under gravity
        finally:
            s.close()
    assert np.ptp(runs[1], axis=0).max() > 0.5  # it does fall
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-6, rtol=0)


def test_derived_defaults_of_the_default_arm_are_todays_settings():
    arm = Arm.from_urdf()
    assert arm.default_extent == 2.0 and arm.default_joint_speed == 1.2 and arm.reach == 2.0


def test_undeclared_namespace_prefixes_are_read_as_the_urdf_readers_read_them(write_urdf):
    """Exporters write e.g. drake:acceleration without declaring drake; urdfdom and pybullet accept it."""
    text = planar_3dof_urdf().replace("<limit ", '<limit drake:acceleration="2.5" ')
    arm = Arm.from_urdf(write_urdf(text))
    assert arm.joint_names == ("j1", "j2", "j3")
    with pytest.raises(URDFError, match="not well-formed XML"):
        Arm.from_urdf(write_urdf(text.replace("<limit ", "<limit <")))


def test_prismatic_joint_on_the_chain_is_held_at_zero_and_named_by_inspect(write_urdf):
    """A linear rail under the arm: fixed at zero, the revolute joints driven, and inspect says so."""
    rail = ('<link name="cart"><inertial><mass value="3"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" '
            'izz="0.1"/></inertial></link><joint name="rail" type="prismatic"><parent link="cart"/>'
            '<child link="base"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="100" velocity="1"/></joint>')
    path = write_urdf(planar_3dof_urdf().replace("</robot>", rail + "</robot>"))
    arm = Arm.from_urdf(path)
    plain = Arm.from_urdf(write_urdf(planar_3dof_urdf(), "plain.urdf"))
    assert arm.joint_names == ("j1", "j2", "j3") and arm.held_joints == ("rail",)
    assert "held fixed on the chain: rail (not revolute: at zero)" in arm.describe()
    qs = random_configurations(arm, 20, 8)
    np.testing.assert_array_equal(arm.pen_positions(qs), plain.pen_positions(qs))
    assert "rail" not in arm.sim_urdf and '<link name="base"' not in arm.sim_urdf  # merged into the cart


def test_mimic_joints_of_a_gripper_are_not_followed_to_the_pen(write_urdf):
    """A linkage under the flange: one driven joint and two followers that mimic it (names of no gripper)."""
    base = planar_3dof_urdf().replace('"pen"', '"flange"')
    extra = "".join(f'<link name="{n}"/>' for n in ("tool0", "a", "b", "c"))
    for name, child, mimic in (("drive", "a", ""), ("follow_1", "b", '<mimic joint="drive"/>'),
                               ("follow_2", "c", '<mimic joint="drive"/>')):
        extra += (f'<joint name="{name}" type="revolute"><parent link="flange"/><child link="{child}"/>'
                  f'<origin xyz="0.05 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="0.8" effort="1" '
                  f'velocity="1"/>{mimic}</joint>')
    extra += '<joint name="t" type="fixed"><parent link="flange"/><child link="tool0"/><origin xyz="0.1 0 0"/></joint>'
    # The followers are not branches of the arm: the one driven joint is followed to its link ...
    arm = Arm.from_urdf(write_urdf(base.replace("</robot>", extra + "</robot>"), "driven.urdf"))
    assert arm.joint_names == ("j1", "j2", "j3", "drive") and arm.pen_frame == "a"
    # ... unless it is named as a gripper's: then the pen is the tool frame on the flange.
    text = base.replace("</robot>", extra.replace('name="drive"', 'name="gripper_drive"') + "</robot>")
    arm = Arm.from_urdf(write_urdf(text))
    assert arm.joint_names == ("j1", "j2", "j3") and arm.pen_frame == "tool0"


def test_what_pybullet_and_urdfdom_read_loads_too(write_urdf):
    """Blank lines before the XML declaration (as in pybullet_data's differential/diff_ring.urdf), and a
    prismatic joint whose lower limit exceeds its upper one (pybullet's "no limit"; held at zero here)."""
    text = planar_3dof_urdf()
    plain = Arm.from_urdf(write_urdf(text, "plain.urdf"))
    rail = ('<link name="cart"/><joint name="rail" type="prismatic"><parent link="cart"/><child link="base"/>'
            '<axis xyz="1 0 0"/><limit lower="1" upper="-1" effort="100" velocity="1"/></joint>')
    qs = random_configurations(plain, 20, 8)
    for variant in ("\n\n  " + text, text.replace("</robot>", rail + "</robot>")):
        arm = Arm.from_urdf(write_urdf(variant))
        assert arm.joint_names == ("j1", "j2", "j3")
        np.testing.assert_array_equal(arm.pen_positions(qs), plain.pen_positions(qs))
    inverted = re.sub(r'lower="[^"]*" upper="[^"]*"', 'lower="1" upper="-1"', text, count=1)
    with pytest.raises(URDFError, match=r"joint 'j1' has lower limit 1.0 above upper limit -1.0\.$"):
        Arm.from_urdf(write_urdf(inverted))


def test_a_pen_at_its_first_joint_cannot_draw_and_says_so(write_urdf):
    path = write_urdf(planar_3dof_urdf())
    assert Arm.from_urdf(path, pen_frame="l2").reach == 0.5
    with pytest.raises(PenFrameError, match=r"the pen 'l1' sits at the origin of joint 'j1' \(reach 0 m\), so it "
                                            r"cannot draw; name a link farther out with pen_frame= or --pen-frame\.$"):
        Arm.from_urdf(path, pen_frame="l1")


# ------------------------------------------------------------------ inertia bound, joints without motion, posture
def test_inertia_bound_is_reached_with_the_arm_straight_and_never_passed():
    """The bound counts every body as far out as the chain can put it: the default arm held straight (q = 0) puts
    them all there, so pybullet's joint-space inertia then equals the bound; in any other posture it is less."""
    arm = Arm.from_urdf()
    bound = arm.inertia_bound
    with Simulation(arm.sim_urdf, arm.joint_names, arm.initial_posture) as s:
        mass = lambda q: np.diag(np.array(s._p.calculateMassMatrix(s.body_id, list(q))))  # noqa: E731
        np.testing.assert_allclose(mass([0.0, 0.0]), bound, rtol=1e-9)
        for q in np.random.default_rng(2).uniform(-3.0, 3.0, size=(50, 2)):
            assert np.all(mass(q) <= bound * (1 + 1e-9))


def test_a_joint_whose_limits_leave_no_motion_is_held_at_its_angle(write_urdf):
    """j2 limited to [0.3, 0.3]: held fixed at 0.3 rad, in Pinocchio, pybullet and yourdfpy alike."""
    text = planar_3dof_urdf()
    start = text.index('<joint name="j2"')
    at = text.index('lower="-3.0" upper="3.0"', start)
    text = text[:at] + 'lower="0.3" upper="0.3"' + text[at + len('lower="-3.0" upper="3.0"'):]
    arm = Arm.from_urdf(write_urdf(text))
    assert arm.joint_names == ("j1", "j3") and arm.held_angles == {"j2": 0.3}
    assert "held fixed on the chain: j2 (its limits leave no motion: at 0.3 rad)" in arm.describe()
    # Links 0.5, 0.4, 0.3 m with j2 at 0.3 rad: the pen at q = (0, 0) is 0.5 + 0.7 (cos 0.3, sin 0.3) away.
    np.testing.assert_allclose(arm.pen_position([0.0, 0.0]), [0.5 + 0.7 * math.cos(0.3), 0.7 * math.sin(0.3), 0.0],
                               atol=1e-12)
    testing.assert_fk_matches_pybullet(arm, samples=20)
    testing.assert_fk_matches_yourdfpy(arm, samples=20)


def test_an_arm_needs_two_joints_that_move(write_urdf, capsys):
    """[0, 0] on j2 and j3 leaves j1 alone: refused in one sentence; example-robot-data's double pendulum, whose
    two joints are both [0, 0], has none that moves."""
    import importlib.metadata

    from fep_bullet.cli import main

    text = planar_3dof_urdf()
    for name in ("j2", "j3"):
        start = text.index(f'<joint name="{name}"')
        at = text.index('lower="-3.0" upper="3.0"', start)
        text = text[:at] + 'lower="0" upper="0"' + text[at + len('lower="-3.0" upper="3.0"'):]
    with pytest.raises(URDFError, match=r"has one joint that can move \('j1'; the limits of j2, j3 leave no "
                                        r"motion\), and drawing on a plane needs at least two\.$"):
        Arm.from_urdf(write_urdf(text))
    robots = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots")
    assert main(["inspect", str(robots / "double_pendulum_description/urdf/double_pendulum.urdf")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "that can move (the limits of joint1, joint2 leave no motion)" in err


def test_the_derived_posture_lifts_a_pen_that_the_middle_of_the_range_puts_below_the_base(write_urdf):
    """A shoulder pitching about y in [-0.4, 1.6] rad (positive turns the arm down): the middle of its range,
    0.6 rad, puts the pen below the base; the derived posture keeps it above."""
    from helpers import _joint, _link

    body = _link("base", 0.1) + _link("l1", 0.1) + _link("l2", 0.5) + _link("l3", 0.4) + _link("pen", 0.01)
    body += _joint("yaw", "base", "l1", "0 0 0", "0 0 1")
    body += _joint("shoulder", "l1", "l2", "0.1 0 0", "0 1 0").replace('lower="-3.0" upper="3.0"',
                                                                       'lower="-0.4" upper="1.6"')
    body += _joint("elbow", "l2", "l3", "0.5 0 0", "0 1 0").replace('lower="-3.0" upper="3.0"',
                                                                    'lower="-0.2" upper="0.2"')
    body += _joint("pj", "l3", "pen", "0.4 0 0", "0 1 0", jtype="fixed")
    arm = Arm.from_urdf(write_urdf(f'<robot name="low">{body}</robot>'))
    middle = (np.maximum(arm.lower, -math.pi) + np.minimum(arm.upper, math.pi)) / 2
    assert arm.pen_position(middle)[2] < -0.4
    assert arm.pen_start[2] >= 0.0
