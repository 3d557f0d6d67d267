"""Workspace regions, samplers and Fig. 8."""

from __future__ import annotations

import numpy as np
import pytest

from hfm_env.kinematics import forward_kinematics, inverse_kinematics
from hfm_env.workspace import (
    Region,
    classify,
    panel_ik_margin,
    reachable_set,
    sample_configurations,
    sample_initial_configurations,
    sample_objective_configurations,
    sample_panel_points,
)


def test_panel_is_a_0_6_by_0_5_rectangle(params):
    panel = params.panel
    c = panel.corners()
    sides = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    np.testing.assert_allclose(sides, [0.6, 0.5, 0.6, 0.5], atol=1e-12)
    np.testing.assert_allclose(np.dot(c[1] - c[0], c[2] - c[1]), 0.0, atol=1e-12)
    # the normal points away from the robot base, to the user's side
    assert panel.coordinates(np.zeros(3))[2] < 0
    assert np.dot(panel.normal, panel.center) > 0


def test_every_panel_point_has_ik_with_margin(params):
    # the whole rectangle (61 x 61 lattice, edges included) and 2,000 random points
    margin = panel_ik_margin(grid=61)
    assert margin > np.radians(10)
    pts = sample_panel_points(2000, seed=3)
    q = inverse_kinematics(pts, margin=np.radians(10))
    np.testing.assert_allclose(forward_kinematics(q), pts, atol=1e-12)


def test_objective_configurations_lie_in_sc(params):
    q = sample_objective_configurations(500, seed=1)
    assert np.all((q >= params.q_min) & (q <= params.q_max))
    assert np.all(classify(forward_kinematics(q)) == Region.SC)


def test_initial_configurations_lie_in_se(params):
    q = sample_initial_configurations(500, seed=2)
    assert q.shape == (500, 3)
    assert np.all((q >= params.q_min) & (q <= params.q_max))
    assert np.all(classify(forward_kinematics(q)) == Region.SE)
    assert np.all(params.panel.coordinates(forward_kinematics(q))[:, 2] < -0.05)


def test_samplers_are_seeded():
    for region in ("SE", "SC"):
        a = sample_configurations(region, 20, seed=7)
        np.testing.assert_array_equal(a, sample_configurations(region, 20, seed=7))
        assert not np.allclose(a, sample_configurations(region, 20, seed=8))


def test_reachable_set_split():
    ws = reachable_set(50_000, seed=0)
    assert ws.q.shape == ws.p.shape == (50_000, 3)
    counts = np.bincount(ws.region, minlength=3)
    assert counts[Region.SE] > counts[Region.SP] > counts[Region.SC] > 0
    # SP and SE lie on opposite sides of the plane
    d = ws.p @ (np.array([1.0, 0.0, 1.0]) / np.sqrt(2))
    assert d[ws.region == Region.SP].min() > d[ws.region == Region.SE].max() - 0.02


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: sample_configurations("SP", 3), "region must be one of"),
        (lambda: sample_initial_configurations(0), r"n must be an integer in \[1, inf\)"),
        (lambda: sample_panel_points(3, seed=-1), "seed must be an integer"),
        (lambda: sample_initial_configurations(3, clearance=-0.1), "clearance must be in"),
        (lambda: classify([0.0, 0.0]), "p must have shape"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
