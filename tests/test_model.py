"""The MJCF is the one source of truth: the parameter object reads it faithfully."""

from __future__ import annotations

import dataclasses
import pathlib
import shutil

import mujoco
import numpy as np
import pytest

from hfm_env import ROBOT_XML, SCENE_XML, HFMParams, load_model


def test_scene_and_robot_files_load():
    scene = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    robot = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    assert scene.njnt == robot.njnt == 3
    assert scene.nu == 3
    # the scene adds the floor and the panel site to the robot
    assert scene.ngeom == robot.ngeom + 1
    assert scene.nsite == robot.nsite + 1


def test_dh_table_of_the_spec(params):
    assert params.dh == pytest.approx({"l1": 0.4, "l2": 0.3, "l3": 0.4}, abs=1e-15)
    assert params.joint_names == ("waist", "shoulder", "elbow")


def test_limits_of_table4(params):
    deg = np.radians
    np.testing.assert_allclose(params.q_min, deg([-90, -45, -135]), atol=1e-15)
    np.testing.assert_allclose(params.q_max, deg([90, 45, 0]), atol=1e-15)
    np.testing.assert_allclose(params.qd_max, deg([100] * 3), rtol=1e-15)
    np.testing.assert_allclose(params.qdd_max, deg([860] * 3), rtol=1e-15)
    np.testing.assert_allclose(params.tau_max, [180.0] * 3)


def test_parameters_are_read_only(params):
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.l1 = 1.0
    with pytest.raises(ValueError):
        params.q_max[0] = 0.0


def test_link_inertias_match_mujoco_totals(params):
    model = load_model()
    robot_mass = sum(params.body_masses.values())
    assert sum(link.mass for link in params.links) == pytest.approx(robot_mass)
    assert robot_mass == pytest.approx(float(np.sum(model.body_mass)))
    for link in params.links:
        eig = np.linalg.eigvalsh(link.inertia)
        assert np.all(eig > 0), link.body
        # triangle inequality of principal moments: physically realisable bodies
        assert eig[0] + eig[1] >= eig[2] - 1e-12, link.body


def _edited_copy(tmp_path: pathlib.Path, old: str, new: str) -> pathlib.Path:
    for f in ("hfm.xml", "scene.xml"):
        shutil.copy(SCENE_XML.with_name(f), tmp_path / f)
    robot = tmp_path / "hfm.xml"
    text = robot.read_text()
    assert old in text
    robot.write_text(text.replace(old, new))
    return tmp_path / "scene.xml"


def test_one_place_edit_of_an_inertia_reaches_the_parameters(tmp_path):
    scene = _edited_copy(tmp_path, 'mass="4.6" diaginertia', 'mass="5.5" diaginertia')
    prm = HFMParams.from_mjcf(scene)
    assert prm.body_masses["forearm"] == 5.5
    assert prm.links[2].mass == pytest.approx(5.5 + 3.4)
    assert prm.digest != HFMParams.from_mjcf(SCENE_XML).digest


def test_a_model_off_the_dh_table_is_refused(tmp_path):
    scene = _edited_copy(tmp_path, '<body name="forearm" pos="0.3 0 0">', '<body name="forearm" pos="0.3 0.05 0">')
    with pytest.raises(ValueError, match="DH table"):
        HFMParams.from_mjcf(scene)
