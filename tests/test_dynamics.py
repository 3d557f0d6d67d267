"""casadi RNEA against MuJoCo's inverse dynamics, and its M, C qd, G split."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from hfm_env import HFMParams
from hfm_env.dynamics import Dynamics, inverse_dynamics, rnea


@pytest.mark.parametrize("armature", ["as shipped", "off"])
def test_torques_equal_mj_inverse(mj, dyn, random_states, armature):
    model, data = mj
    if armature == "off":
        model.dof_armature[:] = 0.0
        dyn = Dynamics(HFMParams.from_model(model))
        assert all(link.armature == 0.0 for link in dyn.params.links)
    else:
        assert np.all(model.dof_armature > 0)  # the calibrated model has drive inertia
    q, qd, qdd = random_states
    tau = dyn.inverse_dynamics(q, qd, qdd)
    for i in range(len(q)):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[i], qd[i], qdd[i]
        mujoco.mj_inverse(model, data)
        np.testing.assert_allclose(tau[i], data.qfrc_inverse, rtol=0, atol=1e-8)


def _full_mass(model, data, out):
    """Dense mass matrix: MuJoCo >= 3.4 takes (m, d, dst), older releases (m, dst, d.qM)."""
    try:
        mujoco.mj_fullM(model, data, out)
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)


def test_mass_matrix_equals_mujoco(mj, dyn, random_states):
    model, data = mj
    q = random_states[0][:200]
    mass = dyn.mass_matrix(q)
    full = np.zeros((model.nv, model.nv))
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_forward(model, data)
        _full_mass(model, data, full)
        np.testing.assert_allclose(mass[i], full, atol=1e-10)
        assert np.all(np.linalg.eigvalsh(mass[i]) > 0)


def test_split_recombines(dyn, random_states):
    q, qd, qdd = random_states
    tau = dyn.inverse_dynamics(q, qd, qdd)
    recombined = np.einsum("nij,nj->ni", dyn.mass_matrix(q), qdd) + dyn.coriolis(q, qd) + dyn.gravity(q)
    np.testing.assert_allclose(recombined, tau, atol=1e-10)
    # C(q, qd) qd is quadratic in qd; G does not depend on motion
    np.testing.assert_allclose(dyn.coriolis(q, 2 * qd), 4 * dyn.coriolis(q, qd), atol=1e-10)
    np.testing.assert_allclose(dyn.inverse_dynamics(q, 0 * qd, 0 * qdd), dyn.gravity(q), atol=1e-12)


def test_energy_balance_power_equals_dE_dt(dyn, params, random_states):
    """tau . qd = d/dt (kinetic + potential energy), checked by finite differences along a motion."""
    q0, qd0, qdd0 = (a[:20] for a in random_states)
    masses = [link.mass for link in params.links]

    def energy(q, qd):
        kin = 0.5 * np.einsum("ni,nij,nj->n", qd, dyn.mass_matrix(q), qd)
        # potential from the gravity torque is path independent: integrate G along a line from 0
        s = np.linspace(0, 1, 401)[:, None, None]
        g = dyn.gravity((s * q[None]).reshape(-1, 3)).reshape(len(s), len(q), 3)
        pot = np.trapezoid(np.einsum("snj,nj->sn", g, q), s[:, 0, 0], axis=0)
        return kin + pot

    h = 1e-5
    e_plus = energy(q0 + h * qd0 + 0.5 * h**2 * qdd0, qd0 + h * qdd0)
    e_minus = energy(q0 - h * qd0 + 0.5 * h**2 * qdd0, qd0 - h * qdd0)
    power = np.einsum("ni,ni->n", dyn.inverse_dynamics(q0, qd0, qdd0), qd0)
    np.testing.assert_allclose((e_plus - e_minus) / (2 * h), power, rtol=1e-4, atol=1e-4 * max(masses))


def test_symbolic_rnea_works_with_mx_and_gives_the_same_numbers(params, dyn, random_states):
    q, qd, qdd = (ca.MX.sym(n, 3) for n in ("q", "qd", "qdd"))
    f = ca.Function("tau_mx", [q, qd, qdd], [rnea(q, qd, qdd, params)])
    qn, qdn, qddn = (a[:10] for a in random_states)
    np.testing.assert_allclose(np.asarray(f(qn.T, qdn.T, qddn.T)).T, dyn.inverse_dynamics(qn, qdn, qddn), atol=1e-10)


def test_single_state_and_bad_input(dyn):
    tau = inverse_dynamics([0.1, 0.2, -0.3], [0, 0, 0], [0, 0, 0])
    assert tau.shape == (3,)
    np.testing.assert_allclose(tau, dyn.gravity([0.1, 0.2, -0.3]))
    with pytest.raises(ValueError, match="same shape"):
        dyn.inverse_dynamics([0.0, 0.0, 0.0], [[0.0, 0.0, 0.0]], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="qd must be finite"):
        dyn.inverse_dynamics([0.0, 0.0, 0.0], [0.0, np.nan, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"qdd must have shape"):
        dyn.inverse_dynamics([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0])
