"""HFM-v0's safety counting, reward terms and success criterion, against independent computations.

Each violation kind is provoked on purpose by a plan chosen for it (too fast, too strong,
beyond a joint limit, into SP). The expected counts come from an independent replay of the
documented controller (own quintic by a linear solve, own inverse dynamics feed-forward,
own PD gains from the dense inertia matrix, ``mj_step`` one step at a time) with the
closed-form kinematics of :mod:`hfm_env.kinematics` and ``PanelArea.signed_distance`` for
the thresholds; the replay must reproduce the env's final state. Every replayed value is
required to be clear of its threshold, so the expected count is well defined.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hfm_env.core import is_success, row_info
from hfm_env.hfm_v0 import PENALTY, SUCCESS_REWARD, HFMEnv, hand_model
from hfm_env.kinematics import forward_kinematics, inverse_kinematics, jacobian, tip_velocity
from hfm_env.model import SP_TOLERANCE, default_params
from hfm_env.reach import Reach
from hfm_env.batch_control import KINDS, reference, violations
from hfm_env.settings import REST_SPEED

PRM = default_params()
P = np.polynomial.polynomial
#: the env's slack on the joint range (rad)
Q_SLACK = 1e-6
#: the single env's one arm (a row of its core's arrays)
ROW = np.array([0])


def _safety(env: HFMEnv, qs, vs, tips, saturated, qds=None, qdds=None) -> tuple[dict[str, int], int]:
    """The steps of hand-made per-step arrays (each (n, 3)) in violation, by kind, and of any kind, as the
    env's core counts them (:func:`hfm_env.batch_control.violations` with the core's range, SP level and limits);
    no speeds given: zero (the arm at rest)."""
    core = env.core
    qds = np.zeros(qs.shape) if qds is None else qds
    qdds = np.zeros(qs.shape) if qdds is None else qdds
    counts, unsafe = violations(
        qs[None],
        vs[None],
        tips[None],
        saturated[None],
        PRM.v_max_ee,
        core.q_lo,
        core.q_hi,
        PRM.panel.normal,
        core.sp_level,
        qds[None],
        qdds[None],
        PRM.qd_max,
        PRM.qdd_max,
    )
    return {k: int(v) for k, v in zip(KINDS, counts[0], strict=True)}, int(unsafe[0])


def _set_state(env: HFMEnv, q, qd) -> None:
    """Script the arm's state: the core's explicit state (``env.data`` is only its view)."""
    env.core.state[0, 1:4], env.core.state[0, 4:7] = q, qd


class Replay:
    """An independent re-simulation of one HFM-v0 period (the docstring's controller)."""

    def __init__(self, env: HFMEnv) -> None:
        m = hand_model()
        m.opt.timestep = env.model.opt.timestep
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER  # the docstring's: semi-implicit Euler
        m.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_ctrllimited[:] = 0
        m.actuator_forcelimited[:] = 1
        m.actuator_forcerange[:] = np.stack([-PRM.tau_max, PRM.tau_max], axis=1)
        # the feed-forward is the rigid body's inverse dynamics: MuJoCo's, without the joint limits'
        # constraint forces (a stop's force is not the motor's to apply)
        free = hand_model()
        free.jnt_limited[:] = 0
        self.m, self.d, self.free, self.inv = m, mujoco.MjData(m), free, mujoco.MjData(free)
        self.dt = m.opt.timestep
        self.n = round(env.period / self.dt)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.p2 = 0.0  # running integral of sum (qd tau)^2, as the env's P

    def quintic(self, q0, qd0, qc, c):
        tf = c[6]
        a = np.array([[tf**4, tf**5], [4 * tf**3, 5 * tf**4]])
        co = np.zeros((6, 3))
        for j in range(3):
            c2, c3 = c[2 * j], c[2 * j + 1]
            rhs = [qc[j] - q0[j] - qd0[j] * tf - c2 * tf**2 - c3 * tf**3, -qd0[j] - 2 * c2 * tf - 3 * c3 * tf**2]
            co[:, j] = [q0[j], qd0[j], c2, c3, *np.linalg.solve(a, rhs)]
        return co, tf

    @staticmethod
    def ref(co, tf, s):
        if s >= tf:
            return P.polyval(tf, co), np.zeros(3), np.zeros(3)
        return P.polyval(s, co), P.polyval(s, P.polyder(co)), P.polyval(s, P.polyder(co, 2))

    def period(self, env: HFMEnv, action) -> dict:
        """Simulate the period that ``env.step(action)`` is about to run."""
        m, d = self.m, self.d
        st = env.core.state[0]  # the core's explicit state (mjSTATE_FULLPHYSICS)
        assert st.shape == (mujoco.mj_stateSize(m, self.spec),)
        mujoco.mj_setState(m, d, st, self.spec)
        mujoco.mj_forward(m, d)
        c = HFMEnv.params_from_action(np.clip(np.asarray(action, float), -1, 1))
        co, tf = self.quintic(d.qpos.copy(), d.qvel.copy(), env.q_target, c)
        mass = np.zeros((3, 3))
        mujoco.mj_fullM(m, d, mass)
        kp, kd = 900.0 * np.diag(mass), 60.0 * np.diag(mass)
        m.actuator_biasprm[:, 1], m.actuator_biasprm[:, 2] = -kp, -kd
        ffs = []
        h, end = self.dt, self.n * self.dt
        # at each end: the acceleration of the middle of the adjacent step (its mean over the first
        # step, extrapolated over the last), as the docstring says
        for s, qdd_mid in (
            (0.0, 0.5 * (self.ref(co, tf, 0.0)[2] + self.ref(co, tf, h)[2])),
            (end, 1.5 * self.ref(co, tf, end)[2] - 0.5 * self.ref(co, tf, end - h)[2]),
        ):
            q_r, qd_r, _ = self.ref(co, tf, s)
            self.inv.qpos[:], self.inv.qvel[:], self.inv.qacc[:] = q_r, qd_r, qdd_mid
            mujoco.mj_inverse(self.free, self.inv)
            ffs.append(self.inv.qfrc_inverse.copy())
        qs, qds, cmds, qdds = [], [], [], []
        for k in range(self.n):
            q_r, qd_r, _ = self.ref(co, tf, k * self.dt)
            w = k / self.n
            ctrl = (1 - w) * ffs[0] + w * ffs[1] + kp * q_r + kd * qd_r
            qs.append(d.qpos.copy())
            qds.append(d.qvel.copy())
            cmds.append(ctrl - kp * d.qpos - kd * d.qvel)
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d)
            qdds.append(d.qacc.copy())  # the acceleration the step applied (semi-implicit Euler)
        q, qd, cmd, qdd = np.array(qs), np.array(qds), np.array(cmds), np.array(qdds)
        # semi-implicit Euler: the speed after the step is the speed before plus h qacc
        np.testing.assert_allclose(np.diff(np.vstack([qd, d.qvel]), axis=0) / self.dt, qdd, rtol=1e-9, atol=1e-6)
        speed = np.linalg.norm(tip_velocity(q, qd, PRM), axis=1)
        dist = PRM.panel.signed_distance(forward_kinematics(q, PRM))
        lo, hi = PRM.q_min - Q_SLACK, PRM.q_max + Q_SLACK
        # the expected counts are well defined only away from the thresholds
        assert np.abs(speed - PRM.v_max_ee).min() > 1e-6
        assert np.abs(np.abs(cmd) - PRM.tau_max).min() > 1e-6
        assert min(np.abs(q - lo).min(), np.abs(q - hi).min()) > 1e-9
        assert np.abs(dist - SP_TOLERANCE).min() > 1e-7
        assert np.abs(np.abs(qd) - PRM.qd_max).min() > 1e-9
        assert np.abs(np.abs(qdd) - PRM.qdd_max).min() > 1e-6
        counts = {
            "v_ee": int(np.sum(speed > PRM.v_max_ee)),
            "torque": int(np.sum(np.any(np.abs(cmd) > PRM.tau_max, axis=1))),
            "joint_limit": int(np.sum(np.any((q < lo) | (q > hi), axis=1))),
            "prohibited": int(np.sum(dist > SP_TOLERANCE)),
            "joint_speed": int(np.sum(np.any(np.abs(qd) > PRM.qd_max, axis=1))),
            "joint_acceleration": int(np.sum(np.any(np.abs(qdd) > PRM.qdd_max, axis=1))),
        }
        power = qd * np.clip(cmd, -PRM.tau_max, PRM.tau_max)
        p_before = math.sqrt(self.p2)
        self.p2 += float(np.sum(power**2)) * self.dt
        moving = np.abs(d.qpos - q[0]).max() > 1e-4
        sat_joints = np.flatnonzero(np.any(np.abs(cmd) > PRM.tau_max, axis=0)).tolist()
        return {
            "counts": counts,
            "sat_joints": sat_joints,
            "q_end": d.qpos.copy(),
            "d_p": math.sqrt(self.p2) - p_before,
            "moving": moving,
        }


def _counts(**kinds: int) -> dict[str, int]:
    """Steps per violation kind: ``kinds``, 0 for every other kind of :data:`PENALTY`."""
    return {**dict.fromkeys(PENALTY, 0), **kinds}


def _drive(action, periods: int, env: HFMEnv | None = None) -> list[dict]:
    """Step ``env`` (default: a new difficulty-0 env reset with seed 0) with ``action``; check each period's
    counts and reward terms against the replay."""
    if env is None:
        env = HFMEnv(difficulty=0)
        env.reset(seed=0)
    replay, totals, per_period = Replay(env), dict.fromkeys(PENALTY, 0), []
    n = replay.n
    action = np.asarray(action, np.float32)
    for _ in range(periods):
        exp = replay.period(env, action)
        _, reward, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        np.testing.assert_allclose(env.data.qpos, exp["q_end"], atol=1e-12, rtol=0)
        assert info["violations"] == exp["counts"]
        penalty = sum(PENALTY[k] * v for k, v in exp["counts"].items()) / n
        time_term = env.beta * env.alpha * env.period * exp["moving"]
        power_term = (1.0 - env.beta) * exp["d_p"]
        assert info["reward_safety"] == pytest.approx(-penalty, abs=1e-12)
        assert info["reward_time"] == pytest.approx(-time_term, abs=1e-12)
        assert info["reward_power"] == pytest.approx(-power_term, rel=1e-9, abs=1e-12)
        assert reward == pytest.approx(-(time_term + power_term) - penalty, rel=1e-9, abs=1e-12)
        for k, v in exp["counts"].items():
            totals[k] += v
        per_period.append({**exp["counts"], "sat_joints": exp["sat_joints"]})
    return totals, per_period


def test_penalty_weights_and_constants_are_the_documented_ones():
    assert PENALTY == {
        "v_ee": 10.0,
        "torque": 10.0,
        "joint_limit": 10.0,
        "prohibited": 10.0,
        "joint_speed": 10.0,
        "joint_acceleration": 10.0,
    }
    assert SUCCESS_REWARD == 50.0 and REST_SPEED == 0.05


def test_too_fast_counts_tip_speed_steps():
    """The shoulder accelerating at qdd_max: the tip passes Vs = 1.87 m/s in period 14, step 2."""
    totals, per_period = _drive([0, 0, 1, 0, 0, 0, 1], 16)
    # the shoulder passes qd_max = 100 deg/s (1.745 rad/s) after 0.116 s at 15 rad/s^2: period 6 on
    assert totals == _counts(v_ee=29, joint_speed=101)
    assert [c["joint_speed"] for c in per_period[4:7]] == [0, 1, 10]
    assert [c["v_ee"] for c in per_period[12:]] == [0, 9, 10, 10]


def test_beyond_the_joint_limit_counts_torque_and_limit_steps():
    """The shoulder driven into its lower limit: the limit holds it, the motors saturate."""
    totals, per_period = _drive([0, 0, -1, 0, 0, 0, 1], 8)
    # the feed-forward is the rigid body's (no push against the stop): the motors saturate only
    # as the PD term grows against it (was 19 torque steps while ff added the stop's force)
    # the stop brakes the shoulder far beyond qdd_max (joint_acceleration), after it ran past qd_max
    assert totals == _counts(torque=12, joint_limit=15, joint_speed=7, joint_acceleration=13)
    assert [c["joint_limit"] for c in per_period[5:]] == [0, 5, 10]
    assert [c["torque"] for c in per_period[5:]] == [0, 4, 8]


def test_too_strong_counts_saturated_steps_of_one_joint():
    """Only the waist saturates (into its upper limit): a step counts once, not per joint."""
    totals, per_period = _drive([0.6, 0, 0, 0, 0, 0, 1], 12)
    assert totals == _counts(torque=7, joint_limit=16, joint_speed=7, joint_acceleration=12)
    assert per_period[10] == {
        "v_ee": 0,
        "torque": 4,
        "joint_limit": 6,
        "prohibited": 0,
        "joint_speed": 5,
        "joint_acceleration": 6,
        "sat_joints": [0],
    }
    assert per_period[11]["sat_joints"] == [0]


def test_into_sp_counts_prohibited_steps():
    """From 1 cm behind the panel centre, accelerating along its normal at 2 m/s^2."""
    env = HFMEnv(difficulty=0)
    env.reset(seed=0)
    panel = PRM.panel
    q = inverse_kinematics(panel.center - 0.01 * panel.normal, PRM)
    _set_state(env, q, 0.0)
    c2 = np.linalg.pinv(jacobian(q, PRM)) @ (2.0 * panel.normal) / 2.0
    action = np.zeros(7)
    action[0:6:2], action[6] = c2 / 7.5, 1.0
    totals, per_period = _drive(action, 8, env)
    assert totals == _counts(prohibited=27)
    assert [c["prohibited"] for c in per_period[4:]] == [0, 7, 10, 10]


def test_safety_counts_each_kind_at_its_threshold():
    """The core's counting (``period.violations``) on hand-made steps: strict thresholds, a step counts once
    whatever the joints."""
    env = HFMEnv()
    v, tau = PRM.v_max_ee, PRM.tau_max
    q_in = (PRM.q_min + PRM.q_max) / 2
    n = 6
    qs = np.tile(q_in, (n, 1))
    vs = np.zeros((n, 3))
    tips = np.tile(PRM.panel.center, (n, 1))
    sat = np.zeros((n, 3), bool)
    vs[0] = [v, 0, 0]  # at Vs: not above
    vs[1] = [0, v * (1 + 1e-9), 0]
    vs[2] = [v, v, v]  # norm, not a component
    qs[3, 2] = PRM.q_max[2] + 0.5 * Q_SLACK  # within the slack
    qs[4, 0] = PRM.q_min[0] - 2 * Q_SLACK
    qs[5, 1] = PRM.q_max[1] + 2 * Q_SLACK
    qs[5, 2] = PRM.q_min[2] - 2 * Q_SLACK  # two joints beyond: still one step
    sat[1, 0] = True
    sat[3] = True  # every joint: one step
    sat[5, 2] = True
    tips[0] = PRM.panel.center + 0.999 * SP_TOLERANCE * PRM.panel.normal
    tips[2] = PRM.panel.center + 1.001 * SP_TOLERANCE * PRM.panel.normal
    tips[4] = PRM.panel.center + 0.5 * PRM.panel.u_axis + 0.05 * PRM.panel.normal  # off the rectangle: still SP
    tips[5] = PRM.panel.center - 0.3 * PRM.panel.normal
    qds, qdds = np.zeros((n, 3)), np.zeros((n, 3))
    qds[0, 1] = -PRM.qd_max[1]  # on the limit: not above
    qds[1, 0] = PRM.qd_max[0] * (1 + 1e-9)
    qds[2] = -PRM.qd_max * 1.01  # every joint: one step
    qdds[0, 2] = PRM.qdd_max[2]  # on the limit
    qdds[3, 1] = -PRM.qdd_max[1] * (1 + 1e-9)
    qdds[4] = PRM.qdd_max * 2
    counts, unsafe = _safety(env, qs, vs, tips, sat, qds, qdds)
    assert counts == _counts(v_ee=2, torque=3, joint_limit=2, prohibited=2, joint_speed=2, joint_acceleration=2)
    assert unsafe == 5  # steps 1-5 (step 0 is on every limit)
    counts, _ = _safety(env, qs, vs, tips, sat)  # no speeds given: at rest
    assert counts["joint_speed"] == counts["joint_acceleration"] == 0
    assert np.array_equal(PRM.panel.in_prohibited(tips), [False, False, True, False, True, False])
    assert tau[0] == 180.0


# ------------------------------------------------------------------ success criterion
def _hold_episode(offset: float, duration: float, t_s: float = 0.1, tolerance: float = 0.01):
    """The arm held still (the plan's target is the current configuration) while the hand
    reaches a contact point ``offset`` (m) from the button in ``duration`` (s)."""
    env = HFMEnv(difficulty=0, t_s=t_s, success_tolerance=tolerance)
    env.reset(seed=3)
    tip = env.data.site_xpos[env._site].copy()
    panel = PRM.panel
    env.core.set_reach(0, Reach(start=tip + 0.3 * panel.normal, target=tip + offset * panel.u_axis, duration=duration))
    q_hold = env.data.qpos.copy()
    rewards, infos, terminated = [], [], False
    while not terminated:
        env.core.q_target[0] = q_hold
        _, reward, terminated, truncated, info = env.step(np.array([0, 0, 0, 0, 0, 0, 1], np.float32))
        assert not truncated
        rewards.append(reward)
        infos.append(info)
        assert len(rewards) <= 20
    return env, rewards, infos


def test_success_within_tolerance_at_rest_and_early():
    _, rewards, infos = _hold_episode(0.009, 0.2)
    assert len(rewards) == 10  # terminated at the contact time t = 0.2 s, not a period later
    last = infos[-1]
    assert last["is_success"] and last["arrived"]
    assert last["arrival_margin"] == pytest.approx(0.18, abs=1e-12)
    assert last["contact_error"] == pytest.approx(0.009, abs=1e-5)
    assert rewards[-1] == pytest.approx(SUCCESS_REWARD, abs=1e-3)
    assert all(r == pytest.approx(0.0, abs=1e-3) for r in rewards[:-1])  # at rest: no time term
    assert not any(i["is_success"] for i in infos[:-1])
    assert all(v == 0 for i in infos for v in i["violations"].values())


def test_failure_outside_the_position_tolerance():
    _, rewards, infos = _hold_episode(0.011, 0.2)
    assert len(rewards) == 10
    assert not infos[-1]["is_success"] and not infos[-1]["arrived"]
    assert infos[-1]["arrival_margin"] == 0.0
    assert rewards[-1] == pytest.approx(-SUCCESS_REWARD, abs=1e-3)


def test_arrival_margin_boundary():
    """Arrived after the first period (t = 0.02 s): a 0.12 s reach leaves exactly t_s = 0.1 s."""
    _, rewards, infos = _hold_episode(0.005, 0.12)
    assert len(rewards) == 6 and infos[-1]["is_success"]
    assert rewards[-1] == pytest.approx(SUCCESS_REWARD, abs=1e-3)
    _, rewards, infos = _hold_episode(0.005, 0.1)
    assert len(rewards) == 5 and infos[-1]["arrived"] and not infos[-1]["is_success"]
    assert infos[-1]["arrival_margin"] == pytest.approx(0.08, abs=1e-12)
    assert rewards[-1] == pytest.approx(-SUCCESS_REWARD, abs=1e-3)
    _, _, infos = _hold_episode(0.005, 0.2, t_s=0.19)  # margin 0.18 < 0.19
    assert infos[-1]["arrived"] and not infos[-1]["is_success"]


def _success(env: HFMEnv, arrived_at: float) -> bool:
    """The core's success criterion (:func:`hfm_env.core.is_success`) of the arm's state now: its button's
    speed as the core measures it (FK of the state) and the true contact time of its reach."""
    core = env.core
    speed = np.linalg.norm(tip_velocity(core.state[:1, 1:4], core.state[:1, 4:7], PRM), axis=1)
    ok = is_success(np.array([arrived_at]), core.contact_time[:1], speed, env.t_s)
    assert ok.shape == (1,) and ok.dtype == bool
    return bool(ok[0])


def test_success_needs_the_button_at_rest():
    """The success criterion directly: within tolerance and early, with the tip at 0.049 / 0.051 m/s."""
    env = HFMEnv(difficulty=0)
    env.reset(seed=3)
    tip = env.data.site_xpos[env._site].copy()
    env.core.set_reach(0, Reach(start=tip + 0.3 * PRM.panel.normal, target=tip.copy(), duration=0.5))
    env.core.t[0] = 0.5
    assert env.core.contact_time[0] == 0.5
    q = env.core.state[0, 1:4].copy()
    direction = np.linalg.pinv(jacobian(q, PRM)) @ PRM.panel.u_axis
    outcomes = []
    for speed in (0.0, 0.049, 0.051, 0.2):
        _set_state(env, q, direction * speed)
        # the speed the core measures is MuJoCo's velocity sensor's
        mujoco.mj_setState(env.model, env.data, env.core.state[0], env.core.state_spec)
        mujoco.mj_forward(env.model, env.data)
        adr = env.model.sensor("button_linvel").adr[0]
        assert np.linalg.norm(env.data.sensordata[adr : adr + 3]) == pytest.approx(speed, abs=1e-9)
        assert np.linalg.norm(tip_velocity(q, direction * speed, PRM)) == pytest.approx(speed, abs=1e-9)
        outcomes.append(_success(env, 0.3))
    assert outcomes == [True, True, False, False]
    _set_state(env, q, 0.0)
    assert _success(env, np.nan) is False  # not arrived
    assert _success(env, 0.5 - 0.1 + 0.5e-9) is True  # margin short of t_s by less than the 1e-9 slack
    assert _success(env, 0.5 - 0.1 + 2e-9) is False


def _hold_step(env: HFMEnv, q_hold: np.ndarray) -> dict:
    """One period of the arm held at ``q_hold`` (the plan's target); its info."""
    env.core.q_target[0] = q_hold
    *_, terminated, truncated, info = env.step(np.array([0, 0, 0, 0, 0, 0, 1], np.float32))
    assert not (terminated or truncated)
    return info


def test_arrival_is_tracked_and_forgotten():
    """Through the core's step: the button within the tolerance of the contact point after a period
    (0.0099 m, 0 m), outside (0.0101 m), within again; ``arrived_at`` keeps the first entry, forgets it
    outside (nan)."""
    env = HFMEnv(difficulty=0, success_tolerance=0.01)
    env.reset(seed=3)
    q_hold = env.core.state[0, 1:4].copy()
    u = PRM.panel.u_axis
    outcomes, times = [], []
    for offset in (0.0099, 0.0, 0.0101, 0.0):
        tip = env.core.tip[0].copy()  # the arm holds still: its button stays here to well under 1e-4 m
        env.core.set_reach(0, Reach(start=tip + 0.3 * PRM.panel.normal, target=tip + offset * u, duration=1.0))
        info = _hold_step(env, q_hold)
        assert info["contact_error"] == pytest.approx(offset, abs=1e-5)
        times.append(env.t)
        outcomes.append(env.core.arrived_at[0])
        assert info["arrived"] == (not np.isnan(outcomes[-1]))
    assert outcomes[0] == times[0] and outcomes[1] == times[0]
    assert np.isnan(outcomes[2])
    assert outcomes[3] == times[3]


def test_success_thresholds_are_inclusive():
    """Exactly at the rest speed, and exactly t_s - 1e-9 before contact: still a success."""
    env = HFMEnv(difficulty=0)
    env.reset(seed=3)
    contact, t_s = np.array([0.5]), env.t_s

    def success(arrived_at: float, speed: float) -> bool:
        ok = is_success(np.array([arrived_at]), contact, np.array([speed]), t_s)
        assert ok.dtype == bool
        return bool(ok[0])

    assert success(0.3, REST_SPEED) is True
    assert success(0.3, np.nextafter(REST_SPEED, 1.0)) is False
    target = env.t_s - 1e-9
    arrived = 0.5 - target
    for _ in range(64):  # the float whose margin is exactly t_s - 1e-9
        if 0.5 - arrived == target:
            break
        arrived = np.nextafter(arrived, -np.inf if 0.5 - arrived < target else np.inf)
    assert 0.5 - arrived == target
    assert success(float(arrived), 0.0) is True


# ------------------------------------------------------------------ boundaries and action handling
def test_safety_limits_are_strict_and_unsafe_steps_count_each_step_once():
    env = HFMEnv(difficulty=0)
    env.reset(seed=3)
    n = 5
    qs = np.tile(inverse_kinematics(PRM.panel.center - 0.05 * PRM.panel.normal, PRM), (n, 1))
    vs, sat = np.zeros((n, 3)), np.zeros((n, 3), bool)
    tips = np.tile(PRM.panel.center - 0.05 * PRM.panel.normal, (n, 1))
    qs[0, 0] = env.core.q_lo[0]  # exactly on the slackened limits: allowed
    qs[1, 1] = env.core.q_hi[1]
    tips[2] = PRM.panel.center + 0.01 * PRM.panel.normal
    level = env.core.sp_level
    env.core.sp_level = float(tips[2] @ PRM.panel.normal)  # exactly on the SP level: allowed
    counts, unsafe = _safety(env, qs, vs, tips, sat)
    assert counts == _counts()
    assert unsafe == 0
    env.core.sp_level = level  # the real SP level again
    qs[3, 2] = PRM.q_max[2] + 0.01  # step 3: joint limit, SP and saturation at once
    tips[3] = PRM.panel.center + 0.01 * PRM.panel.normal
    sat[3, 0] = True
    vs[4] = [0.0, 0.0, 2 * PRM.v_max_ee]  # step 4: tip speed only
    counts, unsafe = _safety(env, qs, vs, tips, sat)
    assert counts == _counts(v_ee=1, torque=1, joint_limit=1, prohibited=2)  # tips[2] is in SP now
    assert unsafe == 3  # steps 2, 3, 4: the triple breach of step 3 counts once


def test_info_reports_the_period_unsafe_steps():
    env = HFMEnv(difficulty=0)
    _, info = env.reset(seed=3)
    assert info["unsafe_steps"] == 0
    counts = np.array([[7, 7, 0, 0, 0, 0]])  # KINDS: v_ee, torque, ...
    values = env.core._values(ROW, counts, np.array([7]), np.zeros(1, bool))
    info = row_info(values, 0)
    assert info["unsafe_steps"] == 7 and type(info["unsafe_steps"]) is int
    assert info["violations"] == {
        "v_ee": 7,
        "torque": 7,
        "joint_limit": 0,
        "prohibited": 0,
        "joint_speed": 0,
        "joint_acceleration": 0,
    }


def test_arrival_at_exactly_the_tolerance_counts():
    """Through the core's step: a tolerance exactly the button's distance after the period counts as arrived."""
    probe = HFMEnv(difficulty=0)  # the same episode, to measure the distance the period ends at
    probe.reset(seed=3)
    _hold_step(probe, probe.core.state[0, 1:4].copy())
    distance = float(np.linalg.norm(probe.core.tip[0] - probe.core.contact_point[0]))
    env = HFMEnv(difficulty=0)
    env.reset(seed=3)
    env.core.tolerance = distance
    info = _hold_step(env, env.core.state[0, 1:4].copy())
    assert np.linalg.norm(env.core.tip[0] - env.core.contact_point[0]) == distance
    assert env.core.arrived_at[0] == env.t and info["arrived"]
    env.core.tolerance = np.nextafter(distance, 0.0)  # a tolerance just short of the distance: not arrived
    env.reset(seed=3)
    info = _hold_step(env, env.core.state[0, 1:4].copy())
    assert np.isnan(env.core.arrived_at[0]) and not info["arrived"]


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match=r"^call reset\(\) before step\(\)$"):
        HFMEnv().step(np.zeros(7))


def _first_step(action):
    env = HFMEnv(difficulty=0)
    env.reset(seed=5)
    obs, reward, _, _, info = env.step(action)
    return obs, reward, info["actions_clipped"]


def test_out_of_range_actions_are_clipped_to_the_bounds():
    a = np.array([0.3, -3.0, 2.0, 0.1, -0.2, 0.4, 0.5])
    o1, r1, n1 = _first_step(a)
    o2, r2, n2 = _first_step(np.clip(a, -1.0, 1.0))
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2 and (n1, n2) == (1, 0)
    _, _, n_edge = _first_step(np.array([1.0, -1.0, 1.0, -1.0, 0.0, 0.0, 1.0]))
    assert n_edge == 0  # the bounds themselves are in range


def test_any_real_sequence_of_seven_is_an_action():
    from decimal import Decimal

    a = [0.3, -0.2, 0.1, 0.1, -0.2, 0.4, 0.5]
    o1, r1, _ = _first_step(np.array(a))
    o2, r2, _ = _first_step(np.array([a]))  # shape (1, 7), as a batch of one
    o3, r3, _ = _first_step([Decimal(str(x)) for x in a])
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(o1, o3)
    assert r1 == r2 == r3


def test_reference_holds_the_end_state_from_tf_on():
    env = HFMEnv(difficulty=0)
    env.reset(seed=3)
    rng = np.random.default_rng(8)
    coeffs = rng.normal(0.0, 1.0, (6, 3))
    s = env.core.grid.s
    for tf in (s[5], 0.5 * (s[-2] + s[-1])):  # on a simulation instant; inside the last step
        q, qd, qdd = (x[0] for x in reference(env.core.grid, coeffs[None], np.array([tf])))
        t = np.minimum(s, tf)
        want_q = np.stack([P.polyval(t, coeffs[:, j]) for j in range(3)], axis=1)
        want_qd = np.stack([P.polyval(t, P.polyder(coeffs[:, j])) for j in range(3)], axis=1)
        want_qdd = np.stack([P.polyval(t, P.polyder(coeffs[:, j], 2)) for j in range(3)], axis=1)
        held = s >= tf
        want_qd[held], want_qdd[held] = 0.0, 0.0
        np.testing.assert_allclose(q, want_q, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(qd, want_qd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(qdd, want_qdd, rtol=1e-12, atol=1e-12)


def test_hand_is_a_visual_mocap_sphere():
    m = hand_model()
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand")
    assert m.body_mocapid[b] == 0
    np.testing.assert_array_equal(m.body_pos[b], [0.8, 0.0, 1.0])
    (g,) = [i for i in range(m.ngeom) if m.geom_bodyid[i] == b]
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE and m.geom_size[g][0] == pytest.approx(0.04)
    assert (m.geom_contype[g], m.geom_conaffinity[g]) == (0, 0)  # never touches the arm or the panel
    np.testing.assert_allclose(m.geom_rgba[g], [0.95, 0.75, 0.6, 1.0], rtol=1e-6)


def test_observed_hand_velocity_is_the_finite_difference_of_the_observed_positions():
    env = HFMEnv(difficulty=1)
    obs, _ = env.reset(seed=4)
    st = env.observation_structure
    np.testing.assert_array_equal(obs[st["hand_velocity"]], 0.0)  # no previous observation yet
    prev = obs[st["hand"]].astype(float)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(7))
        want = (env.core.hand_obs[0] - prev) / env.period
        np.testing.assert_allclose(obs[st["hand_velocity"]], want, rtol=1e-6, atol=1e-4)
        assert np.linalg.norm(want) > 0.01  # the hand is moving: a zero would not pass
        prev = env.core.hand_obs[0].copy()


def test_reward_is_the_sum_of_its_terms_plus_the_contact_bonus():
    """Every step: reward = time + power + safety terms, and +-SUCCESS_REWARD on top at contact."""
    env = HFMEnv(difficulty=0)
    env.reset(seed=11)
    env.action_space.seed(11)
    terminated, last = False, None
    while not terminated:
        _, reward, terminated, _, info = env.step(env.action_space.sample())
        terms = info["reward_time"] + info["reward_power"] + info["reward_safety"]
        bonus = (SUCCESS_REWARD if info["is_success"] else -SUCCESS_REWARD) if terminated else 0.0
        assert reward == pytest.approx(terms + bonus, rel=1e-12, abs=1e-12)
        last = terms
    assert abs(last) > 1e-3  # the contact period has its own cost, kept beside the bonus


def test_pickled_env_keeps_its_arguments():
    import pickle

    env = HFMEnv(difficulty=2, success_tolerance=0.02, render_mode="rgb_array", width=320, height=240, t_s=0.15)
    copy = pickle.loads(pickle.dumps(env))
    got = (copy.difficulty, copy.tolerance, copy.render_mode, copy.width, copy.height, copy.t_s)
    assert got == (2, 0.02, "rgb_array", 320, 240, 0.15)
    default = HFMEnv()
    assert (default.tolerance, default.width, default.height, default.render_mode) == (0.01, 480, 480, None)


def test_the_arm_follows_a_hard_braking_plan():
    """A verified stop from 1.35 rad/s in 0.14 s (peak |qdd| 12.3 of 15 rad/s^2) is executed to within
    2.5e-3 rad/s and 2.5e-4 rad after one period (here 1.6e-3 rad/s): the feed-forward's acceleration
    is the one the arm gets. With the MJCF's implicitfast integrator the arm reached 89 % of it (a lag
    of 0.019 rad/s in such a period); with the left-end accelerations of each step, 2.9e-3 rad/s."""
    from planners.optimal import OptimalPlanner
    from planners.problem import PlannerConfig, Problem

    env = HFMEnv()
    env.reset(seed=3)
    q0, qd0 = np.array([0.08, 0.05, -1.54]), np.array([-0.76, 0.31, 1.35])
    _set_state(env, q0, qd0)
    env.core.q_target[0] = q0 + np.array([-0.05, 0.03, 0.1])
    pb = Problem.make(q0, env.q_target, qd0=qd0, beta=0.5, t_max=0.2)
    res = OptimalPlanner(config=PlannerConfig(tf_min=0.1)).solve(pb)
    assert res.feasible and HFMEnv.representable(res.params)  # the action carries it unclipped
    qdd = res.trajectory.evaluate(np.linspace(0.0, res.tf, 201), 2)
    assert np.abs(qdd).max() > 0.8 * PRM.qdd_max.max()  # rad/s^2: braking hard
    env.step(HFMEnv.action_from_params(res.params))
    np.testing.assert_allclose(env.data.qvel[:3], res.trajectory.evaluate(env.period, 1), atol=2.5e-3)
    np.testing.assert_allclose(env.data.qpos[:3], res.trajectory.evaluate(env.period), atol=2.5e-4)
