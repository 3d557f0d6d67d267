"""Kinematics against MuJoCo (site position, mj_jacSite), casadi, and its own inverse."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from hfm_env.kinematics import (
    check_configuration,
    forward_kinematics,
    forward_kinematics_casadi,
    SCALAR_ROWS,
    inverse_kinematics,
    jacobian,
    jacobian_casadi,
    tip_velocity,
)


def test_fk_and_jacobian_equal_mujoco(mj, params, random_states):
    model, data = mj
    q = random_states[0]
    site = model.site("button").id
    p_np, j_np = forward_kinematics(q), jacobian(q)
    assert p_np.shape == (1000, 3) and j_np.shape == (1000, 3, 3)
    jacp = np.zeros((3, model.nv))
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, None, site)
        np.testing.assert_allclose(p_np[i], data.site_xpos[site], rtol=0, atol=1e-9)
        np.testing.assert_allclose(j_np[i], jacp, rtol=0, atol=1e-9)


def test_casadi_kinematics_equal_numpy(params, random_states):
    q = random_states[0][:200]
    qs = ca.SX.sym("q", 3)
    fk = ca.Function("fk", [qs], [forward_kinematics_casadi(qs)])
    jac = ca.Function("jac_closed", [qs], [jacobian_casadi(qs)])
    jac_ad = ca.Function("jac_ad", [qs], [ca.jacobian(forward_kinematics_casadi(qs), qs)])
    np.testing.assert_allclose(np.asarray(fk(q.T)).T, forward_kinematics(q), atol=1e-12)
    for i in range(len(q)):
        np.testing.assert_allclose(np.asarray(jac(q[i])), jacobian(q[i]), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jac_ad(q[i])), jacobian(q[i]), atol=1e-12)


def test_jacobian_equals_finite_differences(random_states):
    q = random_states[0][:50]
    eps = 1e-6
    cols = [(forward_kinematics(q + eps * e) - forward_kinematics(q - eps * e)) / (2 * eps) for e in np.eye(3)]
    fd = np.stack(cols, axis=-1)
    np.testing.assert_allclose(jacobian(q), fd, atol=1e-8)


def test_tip_velocity_equals_mujoco_sensor(mj, random_states):
    model, data = mj
    q, qd, _ = random_states
    v = tip_velocity(q[:100], qd[:100])
    for i in range(100):
        data.qpos[:], data.qvel[:] = q[i], qd[i]
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(v[i], data.sensor("button_linvel").data, atol=1e-9)


def test_ik_inverts_fk_inside_limits(params, random_states):
    q = random_states[0]
    np.testing.assert_allclose(inverse_kinematics(forward_kinematics(q)), q, atol=1e-9)
    # single point; at the limits themselves: the solution is valid, and unique up to the
    # waist limit q1 = +-90 deg, where turning the waist by 180 deg reaches the same point
    mid = 0.5 * (params.q_min + params.q_max)
    np.testing.assert_allclose(inverse_kinematics(forward_kinematics(mid)), mid, atol=1e-9)
    for corner in (params.q_min, params.q_max):
        p = forward_kinematics(corner)
        q = inverse_kinematics(p)
        assert np.all((q >= params.q_min) & (q <= params.q_max))
        np.testing.assert_allclose(forward_kinematics(q), p, atol=1e-12)
        np.testing.assert_allclose(inverse_kinematics(p, q_ref=corner), corner, atol=1e-7)


def test_ik_of_a_few_points_equals_the_batched_solution(params, random_states):
    # up to SCALAR_ROWS points are solved in scalar math: the same solutions as the batched path, to round-off,
    # the waist limits' two-solution plane and the limits themselves included
    q = np.concatenate([random_states[0][:200], [params.q_min, params.q_max, [np.pi / 2, -0.3, -0.5]]])
    p = forward_kinematics(q)
    batched = inverse_kinematics(p)
    assert len(p) > SCALAR_ROWS
    one_by_one = np.array([inverse_kinematics(pi) for pi in p])
    few = np.concatenate([inverse_kinematics(p[i : i + SCALAR_ROWS]) for i in range(0, len(p), SCALAR_ROWS)])
    np.testing.assert_allclose(one_by_one, batched, atol=1e-12)
    np.testing.assert_allclose(few, batched, atol=1e-12)
    assert inverse_kinematics(p[:0]).shape == (0, 3)
    with pytest.raises(ValueError, match=r"p\[1\]"):  # a bad point among a few: the batched path's message
        inverse_kinematics([[0.5, 0.0, 0.6], [0.0, 0.0, 2.0]])


def test_ik_closed_form_cases(params):
    # arm stretched horizontally along x: q = 0
    np.testing.assert_allclose(inverse_kinematics([0.7, 0.0, 0.4]), [0.0, 0.0, 0.0], atol=1e-7)
    # elbow at -90 deg, upper arm horizontal: tip straight above the elbow
    np.testing.assert_allclose(inverse_kinematics([0.0, 0.3, 0.8]), [np.pi / 2, 0.0, -np.pi / 2], atol=1e-12)


def test_ik_out_of_reach_raises():
    with pytest.raises(ValueError, match=r"out of reach.*allowed \[0.1, 0.7\] m"):
        inverse_kinematics([1.0, 0.0, 0.4])
    with pytest.raises(ValueError, match=r"p\[1\]"):
        inverse_kinematics([[0.5, 0.0, 0.6], [0.0, 0.0, 2.0]])


def test_ik_reachable_only_outside_limits_raises(params):
    # straight below the shoulder, arm extended: would need q2 = 90 deg
    with pytest.raises(ValueError, match="reachable only outside the joint limits"):
        inverse_kinematics([0.0, 0.0, 0.4 - 0.7 + 1e-3])
    # inside the limits, but not by the required margin
    q = np.array([0.0, 0.0, -0.05])
    with pytest.raises(ValueError, match="outside the joint limits"):
        inverse_kinematics(forward_kinematics(q), margin=0.1)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ([0.1, 0.2], r"shape \(3,\) or \(N, 3\)"),
        ([[0.1, 0.2, np.nan]], "finite"),
        ([0.1, np.inf, 0.0], "finite"),
        ("abc", "numeric"),
    ],
)
def test_bad_inputs_raise(bad, match):
    for fn in (forward_kinematics, jacobian, inverse_kinematics):
        with pytest.raises(ValueError, match=match):
            fn(bad)


def test_configuration_outside_limits_names_value_and_range():
    msg = r"q\[1\] = \[0, 1, 0\] rad is outside the allowed range \(\[-1.5708, 1.5708\]"
    with pytest.raises(ValueError, match=msg):
        check_configuration([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="margin"):
        inverse_kinematics([0.5, 0.0, 0.6], margin=-0.1)
    with pytest.raises(ValueError, match="same shape"):
        tip_velocity([0.0, 0.0, 0.0], [[0.0, 0.0, 0.0]])
