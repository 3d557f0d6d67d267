"""The native vector HFM-v0 shares its models: one for its sub-envs, one (never written) for the arms' periods.

The periods' model carries each arm's PD gains as controls (``hfm_env.model.env_model(split_gains=True)``);
its forces are the single env's affine motors' (the episodes themselves: tests/test_vector.py, to 1e-9).
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import HFMEnv
from hfm_env.model import env_model, hand_model


def _arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every array field of a model, copied."""
    out = {}
    for name in dir(model):
        value = getattr(model, name, None)
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    out["opt.timestep"] = np.array(model.opt.timestep)
    out["opt.integrator"] = np.array(int(model.opt.integrator))
    return out


def test_the_arms_share_one_model_and_no_model_is_written_while_stepping():
    vec = gym.make_vec("hfm_env/HFM-v0", num_envs=4, vectorization_mode="vector_entry_point")
    single = HFMEnv()
    for env, shape in ((vec, (4, 7)), (single, (7,))):
        model = env.unwrapped.core.model
        before = _arrays(model)
        env.reset(seed=2)
        rng = np.random.default_rng(0)
        for _ in range(20):
            env.step(rng.uniform(-1, 1, shape).astype(np.float32))
        after = _arrays(model)
        assert before.keys() == after.keys()
        for name, value in before.items():
            np.testing.assert_array_equal(after[name], value, err_msg=name)


def test_split_gain_forces_equal_the_single_envs_affine_motors_saturation_included():
    """Random states, gains and controls: the shared model's actuator forces and accelerations with
    (-Kp, -Kd, ctrl) as controls are those of the single env's model with the gains in its bias."""
    single, split = env_model(0.002), env_model(0.002, split_gains=True)
    assert (single.nu, split.nu) == (3, 9)
    d1, d2 = mujoco.MjData(single), mujoco.MjData(split)
    rng = np.random.default_rng(17)
    lo, hi = single.jnt_range[:, 0], single.jnt_range[:, 1]
    saturated = free = 0
    for _ in range(300):
        q = rng.uniform(lo - 0.05, hi + 0.05)  # a few beyond the joint range: limit forces too
        qd = rng.uniform(-3.0, 3.0, 3)
        kp, kd = rng.uniform(0.0, 9000.0, 3), rng.uniform(0.0, 600.0, 3)
        ctrl = kp * q + kd * qd + rng.uniform(-360.0, 360.0, 3)  # a net torque in +-2 tau_max: half saturate
        single.actuator_biasprm[:, 1], single.actuator_biasprm[:, 2] = -kp, -kd
        d1.ctrl[:] = ctrl
        d2.ctrl[:] = np.concatenate([-kp, -kd, ctrl])
        for d in (d1, d2):
            d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(single, d1)
        mujoco.mj_forward(split, d2)
        np.testing.assert_allclose(d2.qfrc_actuator, d1.qfrc_actuator, rtol=0, atol=1e-9)
        np.testing.assert_allclose(d2.qacc, d1.qacc, rtol=1e-12, atol=1e-9)
        saturated += int(np.sum(np.abs(d1.qfrc_actuator) >= 180.0 - 1e-12))
        free += int(np.sum(np.abs(d1.qfrc_actuator) < 180.0 - 1e-12))
    assert saturated >= 200 and free >= 200  # of 900 joint forces: both sides of the clamp at +-180 Nm


def test_hand_model_gives_independent_copies_of_one_compile():
    a, b = hand_model(), hand_model()
    assert a is not b
    a.actuator_biasprm[:, 1] = -123.0
    a.opt.timestep = 0.001
    c = hand_model()
    assert (c.actuator_biasprm[:, 1] == 0).all() and c.opt.timestep == b.opt.timestep != 0.001
    for name, value in _arrays(b).items():
        np.testing.assert_array_equal(_arrays(c)[name], value, err_msg=name)
