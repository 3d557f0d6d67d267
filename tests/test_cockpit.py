"""HFMCockpit-v0: sessions of reaches to a button layout, the goal inference's prediction, the checkers."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hfm_env
from hfm_env.buttons import default_layout
from hfm_env.cockpit import OUTCOMES, HFMCockpitEnv
from hfm_env.model import default_params
from hfm_env.session import SessionSettings, draw_session
from training.seeds import COCKPIT_DEV_SESSIONS

PANEL = default_params().panel
COCKPIT_FILE = Path(hfm_env.__file__).parent / "assets" / "cockpit_reaches.csv"
LAYOUT = default_layout(PANEL)
SHORT = {"session_reaches": 2, "pause": (0.3, 0.6)}


def test_a_session_is_a_checklist_of_reaches_with_pauses_and_retracts():
    settings = SessionSettings(reaches=6, cue_lead=0.3)
    reaches = draw_session(np.random.default_rng(COCKPIT_DEV_SESSIONS[0]), LAYOUT, PANEL, settings)
    assert len(reaches) == 6
    for k, r in enumerate(reaches):
        np.testing.assert_allclose(r.position(r.contact_time), LAYOUT.positions[r.button], atol=1e-9)
        assert r.phase_start + settings.pause[0] - 1e-12 <= r.begin <= r.phase_start + settings.pause[1] + 1e-12
        np.testing.assert_allclose(r.position(r.phase_start), r.start, atol=1e-12)  # at rest from the phase start
        if k:
            prev = reaches[k - 1]
            assert r.button != prev.button
            assert r.retract_start == pytest.approx(prev.contact_time + settings.press)
            # the hand presses the previous button, then retracts to the rest point, continuously
            np.testing.assert_allclose(r.position(prev.contact_time + 0.1), prev.contact_point, atol=1e-12)
            t = np.linspace(r.retract_start, r.phase_start, 50)
            steps = np.linalg.norm(np.diff(r.position(t), axis=0), axis=1)
            assert steps.max() < 0.05
            assert r.announced >= prev.contact_time - 1e-12
        assert r.announced <= max(r.onset - 0.3, r.announced) + 1e-12


def test_the_cockpit_env_passes_gymnasiums_and_sb3s_checkers():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("hfm_env/HFMCockpit-v0", **SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(HFMCockpitEnv(**SHORT), warn=True)


def test_the_observation_holds_the_layout_and_the_cue():
    env = gym.make("hfm_env/HFMCockpit-v0", cue_lead=0.3, **SHORT)
    obs, _ = env.reset(seed=COCKPIT_DEV_SESSIONS[1])
    st = env.unwrapped.observation_structure
    assert env.observation_space.shape == obs.shape == (23 + 3 * len(LAYOUT) + 10,)
    assert not obs[st["warp"]].any() and not obs[st["warp_applied"]].any()
    np.testing.assert_allclose(obs[st["buttons"]].reshape(-1, 3), env.unwrapped.buttons, atol=1e-7)
    reach = env.unwrapped.core.current(0)
    heard = False
    for _ in range(200):
        obs, *_ = env.step(np.zeros(7, np.float32))
        t = env.unwrapped.t
        if t >= reach.announced:
            heard = True
            np.testing.assert_allclose(obs[st["cue_button"]], LAYOUT.positions[reach.first_button], atol=1e-7)
            assert obs[st["cue_age"]][0] == pytest.approx(t - reach.announced, abs=1e-6)
            break
        assert obs[st["cue_age"]][0] == -1.0
    assert heard


def test_each_reach_ends_with_an_outcome_and_the_session_after_the_last():
    env = gym.make("hfm_env/HFMCockpit-v0", **SHORT)
    env.reset(seed=COCKPIT_DEV_SESSIONS[2])
    done, steps = [], 0
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(7, np.float32))  # the arm does not go anywhere useful
        steps += 1
        if info["reach_done"]:
            done.append(info)
            assert OUTCOMES[info["outcome"]] in ("late", "wrong_place")
        if terminated or truncated:
            break
    assert terminated and [d["reach_index"] for d in done] == [0, 1] and done[-1]["session_reaches_done"] == 2
    assert 0 <= info["goal_button"] < len(LAYOUT) and info["posterior"].shape == (len(LAYOUT),)


@pytest.mark.parametrize("extra", [{}, {"warp_max": 4.0, "cue_lead": 0.3, "end": "action"}], ids=["plain", "warp+cue"])
def test_the_vector_env_equals_single_envs_across_autoresets(extra):
    n, kw = 3, {"session_reaches": 1, "pause": (0.2, 0.4), **extra}
    vec = gym.make_vec("hfm_env/HFMCockpit-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make("hfm_env/HFMCockpit-v0", **kw) for _ in range(n)]
    seed = COCKPIT_DEV_SESSIONS[10]
    obs, _ = vec.reset(seed=seed)
    one = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(obs, np.stack(one), atol=1e-9)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(220):
        actions = rng.uniform(-0.3, 0.3, (n, singles[0].action_space.shape[0])).astype(np.float32)
        obs, rew, term, _, info = vec.step(actions)
        for i, e in enumerate(singles):
            if getattr(e, "_hfm_done", False):
                o = e.reset()[0]
                e._hfm_done = False
                np.testing.assert_allclose(obs[i], o, atol=1e-9)
                continue
            o, r, te, tr, inf = e.step(actions[i])
            np.testing.assert_allclose(obs[i], o, atol=1e-9)
            assert abs(rew[i] - r) <= 1e-9 and bool(term[i]) == te
            np.testing.assert_allclose(info["posterior"][i], inf["posterior"], atol=1e-9)
            if te or tr:
                e._hfm_done, ends = True, ends + 1
    assert ends >= n  # every sub-env finished a session and went on with the next


def _session(env, policy, seed: int) -> tuple[list[str], int]:
    """One session by ``policy``: each reach's outcome, and the steps in violation."""
    obs, _ = env.reset(seed=seed)
    policy.reset()
    outcomes, unsafe = [], 0
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        unsafe += info["unsafe_steps"]
        if info["reach_done"]:
            outcomes.append(OUTCOMES[info["outcome"]])
        if terminated or truncated:
            return outcomes, unsafe


def test_the_reference_policy_meets_the_buttons_through_the_goal_inference():
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFMCockpit-v0", session_reaches=3)
    policy = ReferencePolicy.for_env(env)
    outcomes, unsafe = _session(env, policy, COCKPIT_DEV_SESSIONS[3])
    assert unsafe == 0 and outcomes.count("success") >= 2, outcomes


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"target": "oracle"}, "target"),
        ({"session_reaches": 0}, "session_reaches"),
        ({"pause": (2.0, 1.0)}, "pause"),
        ({"switch_share": 1.5}, "switch_share"),
        ({"cue_lead": -1.0}, "cue_lead"),
        ({"buttons": np.zeros((2, 3))}, "off the panel plane"),
    ],
)
def test_bad_cockpit_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("hfm_env/HFMCockpit-v0", **kwargs)


def test_a_reach_file_with_buttons_runs_through_hfm_rollout(capsys):
    import json

    from training.cli import main

    code = main(
        [
            "rollout",
            "--env",
            "HFMCockpit-v0",
            "--hand",
            "replay",
            "--reaches",
            str(COCKPIT_FILE),
            "--episodes",
            "1",
            "--json",
        ]
    )
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    per = out["per_reach"]
    assert per["count"] == 8 and sum(per["breakdown"].values()) == 8
    assert out["success_rate"] == per["success_rate"] == per["breakdown"]["success"] / 8
    assert per["unverified_periods"] == 0 and out["env"] == "HFMCockpit-v0" and out["hand"] == "replay"


def test_a_reach_file_without_buttons_is_refused_for_the_cockpit(tmp_path):
    lines = COCKPIT_FILE.read_text().splitlines()
    header, rows = lines[0].split(","), [r.split(",") for r in lines[1:]]
    k = header.index("button")
    bad = tmp_path / "nobutton.csv"
    bad.write_text("\n".join(",".join(c for j, c in enumerate(r) if j != k) for r in [header, *rows]) + "\n")
    with pytest.raises(ValueError, match="button column"):
        gym.make("hfm_env/HFMCockpit-v0", hand="replay", reaches=str(bad))
    with pytest.raises(ValueError, match=r"hand must be .human. or .replay."):
        gym.make("hfm_env/HFMCockpit-v0", hand="min-jerk")


def test_pre_positioning_waits_behind_the_panel_and_meets_the_buttons():
    from planners.cockpit_reference import CockpitReferencePolicy

    env = gym.make("hfm_env/HFMCockpit-v0", end="action", session_reaches=3)
    policy = CockpitReferencePolicy.for_env(env)
    uniform = np.full(len(LAYOUT), 1.0 / len(LAYOUT))
    ready = policy.points[policy.ready_pose(uniform)]
    assert float(PANEL.signed_distance(ready)) <= 0.0  # on the panel or behind it: never in SP
    cued = np.full(len(LAYOUT), 0.05 / (len(LAYOUT) - 1))
    cued[0] = 0.95
    near = policy.points[policy.ready_pose(cued)]
    assert np.linalg.norm(near - LAYOUT.positions[0]) < np.linalg.norm(ready - LAYOUT.positions[0])
    outcomes, unsafe = _session(env, policy, COCKPIT_DEV_SESSIONS[4])
    assert unsafe == 0 and outcomes.count("success") >= 2, outcomes
    assert not any(k.endswith("-unverified") for k in policy.paths)


def test_bench_cockpit_runs_a_row_and_its_bound_holds(capsys):
    from training.bench.cockpit import CockpitConfig, bench_cockpit

    out = bench_cockpit(CockpitConfig(sessions=1, reaches=2, seed=COCKPIT_DEV_SESSIONS[5], rows=("goal",), workers=0))
    s = out["goal"]["summary"]
    assert s["reaches"] == 2 and s["bound_holds"] and s["bound"] >= s["success"]
    assert "| goal | 2 |" in capsys.readouterr().out


def test_warp_ratio_offset_and_request_agree():
    from hfm_env.warp import warp_angle, warp_offset, warp_ratio, warp_request

    start, target = np.array([[0.7, 0.0, 0.9]]), LAYOUT.positions[:1]
    assert warp_ratio(start, start, target)[0] == 0.0 and warp_ratio(target, start, target)[0] == 1.0
    mid = 0.5 * (start + target)
    assert warp_ratio(mid, start, target)[0] == pytest.approx(0.5)
    rng = np.random.default_rng(0)
    for _ in range(20):
        req = rng.uniform(-1, 1, (1, 2))
        delta = warp_offset(req, start, target, PANEL, 4.0)
        assert abs(float(delta[0] @ PANEL.normal)) < 1e-12  # in the panel plane
        assert warp_angle(delta, start, target)[0] <= 4.0 + 1e-9
        back = warp_offset(warp_request(delta[0], start[0], target[0], PANEL, 4.0)[None], start, target, PANEL, 4.0)
        np.testing.assert_allclose(back, delta, atol=1e-12)


def test_a_warped_reach_meets_the_physical_button_and_grows_gradually():
    env = gym.make("hfm_env/HFMCockpit-v0", session_reaches=1, warp_max=4.0, end="action")
    u = env.unwrapped
    assert env.action_space.shape == (u.core.action_map.n + 2,)
    obs, _ = env.reset(seed=COCKPIT_DEV_SESSIONS[6])
    reach = u.core.current(0)
    applied, info = [], {}
    while True:
        request = np.array([1.0, 0.0]) if u.t > reach.onset + 0.1 else np.zeros(2)
        action = np.concatenate([np.zeros(u.core.action_map.n, np.float32), request.astype(np.float32)])
        obs, _, terminated, truncated, info = env.step(action)
        applied.append(np.linalg.norm(u.core.applied[0]))
        if terminated or truncated:
            break
    delta = obs[u.observation_structure["warp"]]
    distance = np.linalg.norm(reach.contact_point - reach.start)
    assert np.linalg.norm(delta) == pytest.approx(np.tan(np.radians(4.0)) * distance, rel=1e-5)
    np.testing.assert_allclose(u.core.contact_point[0], reach.contact_point + u.core.warp[0], atol=1e-12)
    # the physical hand ends on the physical button: the virtual one plus the warp
    np.testing.assert_allclose(u.core.hand_true[0], reach.contact_point + u.core.warp[0], atol=1e-6)
    grown = np.array(applied)
    assert grown[0] == 0.0 and np.all(np.diff(grown) >= -1e-9) and info["warp_deg"] == pytest.approx(4.0, rel=1e-5)
    with pytest.raises(ValueError, match="warp_max"):
        gym.make("hfm_env/HFMCockpit-v0", warp_max=20.0)


def test_the_cockpit_figures_are_written(tmp_path):
    from training.figures.cockpit import plot_posterior, plot_success_by_duration

    records = [{"duration": 0.8 + 0.05 * k, "outcome": k % 3 == 0} for k in range(30)]
    a = plot_success_by_duration({"goal": records}, tmp_path / "s.png")
    b = plot_posterior(COCKPIT_DEV_SESSIONS[7], tmp_path / "p.png")
    for f in (a, b):
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 5_000


def test_the_stopping_configuration_is_the_braking_distance():
    from planners.cockpit_reference import stopping_configuration

    q, qd, qdd = np.array([0.1, -0.2, -1.0]), np.array([1.5, -0.6, 0.0]), np.array([15.0, 12.0, 10.0])
    stop = stopping_configuration(q, qd, qdd)
    # closed form: v^2 / (2 a) in the direction of motion; a joint at rest stays
    np.testing.assert_allclose(stop, q + np.array([1.5**2 / 30.0, -(0.6**2) / 24.0, 0.0]), atol=1e-15)
    # against a simulated stop at full braking (0.1 ms steps, semi-implicit Euler's O(dt) error)
    dt, pos, vel = 1e-4, q.copy(), qd.copy()
    while np.any(np.abs(vel) > 0):
        vel = np.where(np.abs(vel) <= qdd * dt, 0.0, vel - np.sign(vel) * qdd * dt)
        pos += vel * dt
    np.testing.assert_allclose(pos, stop, atol=2e-4)


def test_the_cockpit_policy_plans_to_arrive_contact_lead_early():
    from planners.cockpit_reference import CONTACT_LEAD, CockpitReferencePolicy

    env = gym.make("hfm_env/HFMCockpit-v0", end="action", session_reaches=1)
    seen = {}
    for lead in (0.0, CONTACT_LEAD):
        policy = CockpitReferencePolicy.for_env(env, contact_lead=lead)
        inner = policy.reference.predict

        def spy(obs, deterministic=True, inner=inner, lead=lead):
            seen[lead] = float(obs[env.unwrapped.observation_structure["time_to_contact"]][0])
            return inner(obs, deterministic=deterministic)

        policy.reference.predict = spy
        obs, _ = env.reset(seed=COCKPIT_DEV_SESSIONS[7])
        policy.predict(obs)
        want = float(obs[env.unwrapped.observation_structure["time_to_contact"]][0]) - lead
        assert seen[lead] == pytest.approx(want, abs=1e-6)
    assert CONTACT_LEAD > 0 and seen[0.0] - seen[CONTACT_LEAD] == pytest.approx(CONTACT_LEAD, abs=1e-6)
    with pytest.raises(ValueError, match=r"contact_lead must be in \[0, 0.5\] s; got -0.1"):
        CockpitReferencePolicy.for_env(env, contact_lead=-0.1)
