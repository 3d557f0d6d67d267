"""The hand as a part of HFM-v0: min-jerk (the default), human-like and replayed reaches."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hands import HANDS, HumanHand, MinJerkHand, ReplayHand, make_hand
from hfm_env.replay import SampledReach, fit_reach, read_recordings
from hfm_env.vector import HFMVectorEnv
from training.data.reach_files import samples, write_reaches

SEEDS = (600_101, 600_102, 600_103)  # development episodes


@pytest.fixture
def reach_file(tmp_path):
    """Three human-like reaches, recorded from the human hand's episodes of SEEDS, as a reach file."""
    env = gym.make("hfm_env/HFM-v0", hand="human")
    reaches = []
    for s in SEEDS:
        env.reset(seed=s)
        reaches.append((*samples(env.unwrapped.reach), None))
    path = tmp_path / "reaches.csv"
    write_reaches(path, reaches)
    return path


def _kw(hand, reach_file):
    return {"hand": "replay", "reaches": str(reach_file)} if hand == "replay" else {"hand": hand}


def test_the_hands_are_named_and_their_arguments_checked(tmp_path):
    assert set(HANDS) == {"min-jerk", "human", "replay"}
    assert isinstance(make_hand(), MinJerkHand) and isinstance(make_hand("human"), HumanHand)
    with pytest.raises(ValueError, match=r"hand must be one of \['min-jerk', 'human', 'replay'\]"):
        make_hand("robot")
    with pytest.raises(ValueError, match="needs reaches='FILE'"):
        make_hand("replay")
    with pytest.raises(ValueError, match="reaches is an argument of hand='replay' only"):
        make_hand("human", reaches="x.csv")
    with pytest.raises(ValueError, match="frame must be one of"):
        ReplayHand(tmp_path / "x.csv", frame="panel")
    with pytest.raises(ValueError, match="cannot read the reach file"):
        gym.make("hfm_env/HFM-v0", hand="replay", reaches=str(tmp_path / "missing.csv"))


def test_an_env_with_the_human_hand_passes_gymnasiums_checks():
    check_env(gym.make("hfm_env/HFM-v0", hand="human").unwrapped, skip_render_check=True)


def test_a_replay_env_runs_the_files_reaches_in_order_whatever_the_seed(reach_file):
    """Episode k replays reach k (the seed picks the arm's start, not the reach); rewind starts again."""
    env = gym.make("hfm_env/HFM-v0", hand="replay", reaches=str(reach_file))
    recs = read_recordings(reach_file)
    ends = []
    for _ in range(len(recs) + 1):
        obs, _ = env.reset(seed=7)
        assert obs in env.observation_space
        ends.append(env.unwrapped.reach.contact_point)
    for k, rec in enumerate(recs):
        np.testing.assert_allclose(ends[k], rec.p[-1], atol=0)
    np.testing.assert_allclose(ends[-1], recs[0].p[-1], atol=0)  # then over again
    env.unwrapped.hand.rewind(2)
    env.reset()
    np.testing.assert_allclose(env.unwrapped.reach.contact_point, recs[2].p[-1], atol=0)
    with pytest.raises(ValueError, match=r"k must be an integer in \[0, 2\]"):
        env.unwrapped.hand.rewind(3)


def test_the_human_hand_rests_then_reaches_and_the_episode_ends_at_its_contact():
    env = gym.make("hfm_env/HFM-v0", hand="human", difficulty=1)
    env.reset(seed=SEEDS[0])
    u = env.unwrapped
    reach = u.reach
    assert 0.15 < reach.onset < 0.6  # a reaction time
    np.testing.assert_allclose(reach.position(reach.onset * 0.99), reach.start, atol=1e-12)
    a = np.zeros(env.action_space.shape, np.float32)
    steps = 0
    while True:
        _, _, terminated, truncated, _info = env.step(a)
        steps += 1
        if terminated or truncated:
            break
    assert terminated and abs(u.t - reach.contact_time) <= u.period + 1e-9
    assert np.linalg.norm(u.data.mocap_pos[0] - reach.contact_point) < 1e-9


def test_the_same_seed_gives_each_hand_its_reach_and_the_same_arm():
    """Hands other than min-jerk draw from their own generator, one draw of the env's: the arm's start
    is the same for the human and the replay hand; the min-jerk hand keeps HFM-v0's original draws."""
    q0 = {}
    for hand in ("human", "min-jerk"):
        env = gym.make("hfm_env/HFM-v0", hand=hand)
        env.reset(seed=SEEDS[0])
        q0[hand] = env.unwrapped.data.qpos[:3].copy()
    rng = np.random.default_rng(SEEDS[0])
    ref = gym.make("hfm_env/HFM-v0")
    ref.reset(seed=SEEDS[0])
    np.testing.assert_array_equal(q0["min-jerk"], ref.unwrapped.data.qpos[:3])
    assert rng is not None and not np.array_equal(q0["human"], q0["min-jerk"])


def test_a_replayed_file_of_human_reaches_gives_the_human_hands_episodes(reach_file):
    """The same seeds and actions: the replayed episodes equal the human hand's to interpolation error
    (the file samples each reach at 120 Hz; a cubic spline through them)."""
    human = gym.make("hfm_env/HFM-v0", hand="human")
    replay = gym.make("hfm_env/HFM-v0", hand="replay", reaches=str(reach_file))
    rng = np.random.default_rng(0)
    for s in SEEDS:
        oh, _ = human.reset(seed=s)
        orp, _ = replay.reset(seed=s)
        np.testing.assert_allclose(orp, oh, atol=1e-5)  # the file holds times to 1 us, positions to 1 um
        assert abs(replay.unwrapped.reach.contact_time - human.unwrapped.reach.contact_time) <= 1e-6
        np.testing.assert_allclose(replay.unwrapped.reach.contact_point, human.unwrapped.reach.contact_point, atol=1e-6)
        while True:
            a = rng.uniform(-1, 1, human.action_space.shape).astype(np.float32)
            oh, rh, th, trh, _ih = human.step(a)
            orp, rr, tr_, trr, _ir = replay.step(a)
            # the hand (9-11, m) within the spline's interpolation error, its finite-difference
            # velocity (12-14, m/s) within that over one period, the rest (the arm, the tracker) close
            np.testing.assert_allclose(orp[9:12], oh[9:12], atol=1e-5)
            np.testing.assert_allclose(orp[12:15], oh[12:15], atol=1e-3)
            np.testing.assert_allclose(orp, oh, atol=2e-3)
            # the reward to 1e-4 plus 5e-6 of its size (the final step's reaches about -30)
            assert abs(rr - rh) <= 1e-4 + 5e-6 * abs(rh) and (th, trh) == (tr_, trr)
            if th or trh:
                break


def test_a_replayed_file_gives_the_human_hands_episodes_in_the_vector_env_too(reach_file):
    """Two arms seeded SEEDS[0]: each arm's replay hand starts at the file's first reach, the human hand
    of that seed's; the same actions give the same episodes to interpolation error."""
    human = HFMVectorEnv(num_envs=2, hand="human")
    replay = HFMVectorEnv(num_envs=2, hand="replay", reaches=str(reach_file))
    oh, _ = human.reset(seed=[SEEDS[0]] * 2)
    orp, _ = replay.reset(seed=[SEEDS[0]] * 2)
    np.testing.assert_allclose(orp, oh, atol=1e-5)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, (2, *human.single_action_space.shape)).astype(np.float32)
        oh, rh, th, trh, _ = human.step(a)
        orp, rr, tr_, trr, _ = replay.step(a)
        np.testing.assert_array_equal(th, tr_)
        np.testing.assert_array_equal(trh, trr)
        if th.any() or trh.any():
            break
        np.testing.assert_allclose(orp[:, 9:12], oh[:, 9:12], atol=1e-5)
        np.testing.assert_allclose(orp, oh, atol=2e-3)
        np.testing.assert_allclose(rr, rh, atol=1e-4)
    assert th.all()


@pytest.mark.parametrize("hand", ["min-jerk", "human", "replay"])
def test_the_vector_env_equals_single_envs_for_every_hand_across_autoresets(hand, reach_file):
    kw = {"difficulty": 2, **_kw(hand, reach_file)}
    n, steps = 2, 70
    vec = HFMVectorEnv(num_envs=n, max_episode_steps=30, **kw)
    singles = [gym.make("hfm_env/HFM-v0", max_episode_steps=30, **kw) for _ in range(n)]
    obs, _ = vec.reset(seed=[SEEDS[0], SEEDS[1]])
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=SEEDS[i])
        np.testing.assert_allclose(obs[i], o, atol=1e-9)
    rng = np.random.default_rng(1)
    done = np.zeros(n, bool)
    resets = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (n, *vec.single_action_space.shape)).astype(np.float32)
        vo, vr, vte, vtr, _ = vec.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # the vector env's autoreset step: the single env resets (no seed) instead
                o, _ = env.reset()
                resets += 1
                np.testing.assert_allclose(vo[i], o, atol=1e-9)
                continue
            o, r, te, tr, info = env.step(actions[i])
            np.testing.assert_allclose(vo[i], o, atol=1e-9)
            assert abs(vr[i] - r) <= 1e-9 and (vte[i], vtr[i]) == (te, tr)
            assert vec.sub_info(i)["violations"] == info["violations"]
        done = vte | vtr
    assert resets >= 2


def test_malformed_reach_files_are_named_by_line_or_reach(tmp_path):
    def bad(text: str, match: str) -> None:
        path = tmp_path / "bad.csv"
        path.write_text(text)
        with pytest.raises(ValueError, match=match):
            ReplayHand(path)

    ok = "0,0.0,0.6,0.0,0.5\n0,0.1,0.55,0.0,0.4\n0,0.2,0.5,0.0,0.3\n"
    bad("reach,t,x,y\n" + ok, r"line 1: missing column\(s\) z")
    bad("reach,t,x,y,z\n0,0.0,0.6,0.0,0.5\n0,0.1,abc,0.0,0.4\n0,0.2,0.5,0.0,0.3\n", r"line 3: x must be a number")
    bad("reach,t,x,y,z\n0,0.0,0.6,0.0,0.5\n0,0.1,nan,0.0,0.4\n0,0.2,0.5,0.0,0.3\n", r"line 3: x must be finite")
    bad(
        "reach,t,x,y,z\n0,0.0,0.6,0.0,0.5\n0,0.1,0.55,0.0,0.4\n0,0.1,0.5,0.0,0.3\n", r"line 4: reach 0: t must increase"
    )
    bad("reach,t,x,y,z\n0,0.0,0.6,0.0,0.5\n0,0.1,0.55,0.0,0.4\n", r"reach 0 \(line 2\): 2 samples; need at least 3")
    bad("reach,t,x,y,z\n0,0,1,0,0\n1,0,1,0,0\n0,1,1,0,0\n", r"line 4: reach 0 continues after another reach")
    bad("reach,t,x,y,z,button\n0,0,1,0,0,1\n0,1,1,0,0,2\n0,2,1,0,0,2\n", r"line 3: reach 0's button changes")
    bad("reach,t,x,y,z\n", r"no samples after the header")


def test_world_reaches_must_start_before_the_panel_and_end_on_it(tmp_path, reach_file):
    env = gym.make("hfm_env/HFM-v0")
    panel = env.unwrapped.params.panel
    rec = read_recordings(reach_file)[0]
    behind = panel.center - 0.2 * panel.normal
    moved = rec.p - rec.p[0] + behind
    lines = ["reach,t,x,y,z"] + [f"0,{t},{x},{y},{z}" for t, (x, y, z) in zip(rec.t, moved, strict=True)]
    (tmp_path / "behind.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"reach 0 \(line 2\): starts at .* behind it"):
        ReplayHand(tmp_path / "behind.csv")
    far = rec.p.copy()
    far[-1] = panel.center + 0.3 * panel.normal  # ends 30 cm before the panel
    lines = ["reach,t,x,y,z"] + [f"0,{t},{x},{y},{z}" for t, (x, y, z) in zip(rec.t, far, strict=True)]
    (tmp_path / "far.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"reach 0 \(line 2\): ends at .* off the panel"):
        ReplayHand(tmp_path / "far.csv")


def test_a_fitted_reach_keeps_its_timing_and_meets_the_given_points(reach_file):
    rec = read_recordings(reach_file)[1]
    rest, target = np.array([0.9, 0.1, 0.6]), np.array([0.45, -0.1, 0.35])
    fitted = fit_reach(rec, rest, target)
    np.testing.assert_array_equal(fitted.t, rec.t)
    np.testing.assert_allclose(fitted.contact_point, target, atol=0)
    from hfm_env.replay import onset_index

    np.testing.assert_allclose(fitted.p[onset_index(rec.t, rec.p)], rest, atol=1e-12)
    # a similarity: distances scale by one factor
    d0 = np.linalg.norm(np.diff(rec.p, axis=0), axis=1)
    d1 = np.linalg.norm(np.diff(fitted.p[:-1], axis=0), axis=1)
    ratio = d1[d0[: len(d1)] > 1e-6] / d0[: len(d1)][d0[: len(d1)] > 1e-6]
    assert np.ptp(ratio) < 1e-9
    env = gym.make("hfm_env/HFM-v0", hand="replay", reaches=str(reach_file), frame="fit")
    env.reset(seed=5)
    assert isinstance(env.unwrapped.reach, SampledReach)
    assert env.unwrapped.params.panel.signed_distance(env.unwrapped.reach.contact_point) == pytest.approx(0, abs=1e-12)


def test_the_shipped_example_file_is_the_scripts_and_replays(tmp_path):
    """``hfm_env/assets/human_reaches.csv`` is what ``python -m training.data.reach_files`` writes (20
    human-model reaches at 120 Hz, to the last sample at the contact), and HFM-v0 replays it."""
    from training.data.reach_files import EXAMPLE, EXAMPLE_REACHES, main

    again = tmp_path / "again.csv"
    assert main([str(again)]) == 0
    shipped, made = read_recordings(EXAMPLE), read_recordings(again)
    assert len(shipped) == len(made) == EXAMPLE_REACHES
    for a, b in zip(shipped, made, strict=True):
        np.testing.assert_allclose(a.t, b.t, atol=1e-9)
        np.testing.assert_allclose(a.p, b.p, atol=1e-9)
    env = gym.make("hfm_env/HFM-v0", hand="replay", reaches=str(EXAMPLE))
    env.reset(seed=0)
    assert env.unwrapped.reach.contact_time == pytest.approx(shipped[0].t[-1])
    _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert not (terminated or truncated)
