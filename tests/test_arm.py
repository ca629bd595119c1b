"""Kinematics: Pinocchio FK against closed forms, pybullet and yourdfpy; URDF errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fep_bullet import DEFAULT_POSTURE, Arm, default_urdf
from fep_bullet.errors import InputError, PenFrameError, URDFError
from fep_bullet.testing import (assert_fk_matches_pybullet, assert_fk_matches_yourdfpy,
                                assert_jacobian_matches_finite_differences, random_configurations)

from conftest import (branching_urdf, closed_form_2dof, continuous_urdf, planar_3dof_urdf,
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


def test_the_default_arm_is_recognised_by_its_digest_and_other_files_are_checked(write_urdf, monkeypatch):
    """The shipped arm skips the yourdfpy check (it is loaded with yourdfpy above); any other file does not."""
    import hashlib

    import fep_bullet.arm as arm_module

    assert hashlib.sha256(default_urdf().read_bytes()).hexdigest() == arm_module.DEFAULT_URDF_SHA256
    checked = []
    monkeypatch.setattr(arm_module, "_check_with_yourdfpy", lambda p: checked.append(p))
    Arm.from_urdf()
    assert checked == []
    copy = write_urdf(default_urdf().read_text() + "\n<!-- a user's copy -->\n")
    Arm.from_urdf(copy)
    assert checked == [copy]
