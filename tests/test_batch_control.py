"""hfm_env/batch_control.py: the batched period against MuJoCo and plain loops."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np

from hfm_env import codegen
from hfm_env import batch_control as P
from hfm_env.hfm_v0 import hand_model
from hfm_env.model import default_params

PRM = default_params()


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    span = PRM.q_max - PRM.q_min
    q = rng.uniform(PRM.q_min - 0.2 * span, PRM.q_max + 0.2 * span, (n, 3))  # beyond the stops too
    return q, rng.uniform(-3, 3, (n, 3)), rng.uniform(-20, 20, (n, 3))


def test_feedforward_is_mujocos_rigid_body_inverse_dynamics(monkeypatch, tmp_path):
    """Compiled and virtual-machine feed-forward equal mj_inverse with constraints disabled, and M_jj
    equals MuJoCo's mass matrix, on states inside and beyond the joint limits."""
    (q0, qd0, qdd0), (q1, qd1, qdd1) = _states(40, 1), _states(40, 2)
    model = hand_model()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    data = mujoco.MjData(model)
    want0, want1, want_m = np.empty((40, 3)), np.empty((40, 3)), np.empty((40, 3))
    diag = model.M_rowadr + model.M_rownnz - 1
    for i in range(40):
        for q, qd, qdd, out in ((q0, qd0, qdd0, want0), (q1, qd1, qdd1, want1)):
            data.qpos[:], data.qvel[:], data.qacc[:] = q[i], qd[i], qdd[i]
            mujoco.mj_inverse(model, data)
            out[i] = data.qfrc_inverse
        data.qpos[:] = q0[i]
        mujoco.mj_forward(model, data)
        want_m[i] = data.M[diag]
    compiled = P.rigid_body_feedforward(PRM)
    monkeypatch.setenv("HFM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    P._compiled_feedforward.cache_clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vm = P.rigid_body_feedforward(PRM)
    P._compiled_feedforward.cache_clear()
    assert any("no C compiler" in str(w.message) for w in caught)
    for ff in (compiled, vm):
        tau0, tau1, m_diag = ff(q0, qd0, qdd0, q1, qd1, qdd1)
        np.testing.assert_allclose(tau0, want0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(tau1, want1, rtol=0, atol=1e-9)
        np.testing.assert_allclose(m_diag, want_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        compiled(q0, qd0, qdd0, q1, qd1, qdd1)[0], vm(q0, qd0, qdd0, q1, qd1, qdd1)[0], atol=1e-12
    )


def test_violations_count_like_a_loop():
    rng = np.random.default_rng(5)
    n, steps = 6, 10
    qs = rng.uniform(PRM.q_min - 0.05, PRM.q_max + 0.05, (n, steps, 3))
    vs = rng.normal(0, 1.2, (n, steps, 3))
    tips = PRM.panel.center + rng.normal(0, 0.01, (n, steps, 3))
    sat = rng.random((n, steps, 3)) < 0.05
    qds = rng.normal(0, 1.2, (n, steps, 3))
    qdds = rng.normal(0, 10, (n, steps, 3))
    level = P.sp_level(PRM)
    counts, unsafe = P.violations(
        qs,
        vs,
        tips,
        sat,
        PRM.v_max_ee,
        PRM.q_min,
        PRM.q_max,
        PRM.panel.normal,
        level,
        qds,
        qdds,
        PRM.qd_max,
        PRM.qdd_max,
    )
    for i in range(n):
        rows = []
        for k in range(steps):
            rows.append(
                [
                    np.linalg.norm(vs[i, k]) > PRM.v_max_ee,
                    sat[i, k].any(),
                    bool(np.any(qs[i, k] < PRM.q_min) or np.any(qs[i, k] > PRM.q_max)),
                    PRM.panel.in_prohibited(tips[i, k]),
                    bool(np.any(np.abs(qds[i, k]) > PRM.qd_max)),
                    bool(np.any(np.abs(qdds[i, k]) > PRM.qdd_max)),
                ]
            )
        rows = np.array(rows)
        assert counts[i].tolist() == rows.sum(axis=0).tolist()
        assert unsafe[i] == rows.any(axis=1).sum()
    assert (counts.sum(axis=0) > 0).all()  # the draw breaks every kind of limit somewhere
