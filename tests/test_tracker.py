"""Minimum-jerk reaches (hfm_env.reach) and the contact tracker (hfm_env.tracker)."""

from __future__ import annotations

import numpy as np
import pytest

from hfm_env.model import default_params
from hfm_env.reach import ReachBatch, min_jerk, sample_reach
from hfm_env.tracker import Tracker, TrackerBatch, tracker_time_scale
from hfm_env.workspace import Region, classify


def test_min_jerk_profile():
    u = np.linspace(0, 1, 11)
    s = min_jerk(u)
    assert s[0] == 0 and s[-1] == 1
    np.testing.assert_allclose(s + min_jerk(1 - u), 1.0, atol=1e-12)  # symmetric
    h = 1e-6
    for x in (0.0, 1.0):  # zero speed at both ends
        assert abs(min_jerk(np.array(x + h)) - min_jerk(np.array(x - h))) / (2 * h) < 1e-5


@pytest.mark.parametrize("difficulty", [0, 1, 2, 3])
def test_reaches_end_on_the_panel_at_rest(params, difficulty):
    rng = np.random.default_rng(difficulty)
    for _ in range(20):
        r = sample_reach(rng, difficulty)
        tc = r.contact_time
        np.testing.assert_allclose(r.position(tc), r.contact_point, atol=1e-12)
        np.testing.assert_allclose(r.velocity(tc), 0.0, atol=1e-12)
        assert classify(r.contact_point) == Region.SC
        assert classify(r.start) == Region.SP  # the hand starts on the user's side
        # velocity is the derivative of position
        t = 0.4 * tc
        fd = (r.position(t + 1e-6) - r.position(t - 1e-6)) / 2e-6
        np.testing.assert_allclose(r.velocity(t), fd, atol=1e-6)


def _observed_reach(rng, panel, share):
    """A difficulty-1 reach and a tracker that observed its first ``share`` of the contact time.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the reach, then the observation noise (2 mm per axis, every 0.02 s).
    panel : hfm_env.model.PanelArea
        The panel of the tracker.
    share : float
        Observed share of the reach's contact time.

    Returns
    -------
    tuple
        (reach, tracker).
    """
    r = sample_reach(rng, 1)
    tr = Tracker(panel)
    for t in np.arange(0.0, share * r.contact_time, 0.02):
        tr.observe(t, r.position(t) + rng.normal(0, 0.002, 3))
    return r, tr


def test_tracker_converges(params):
    rng = np.random.default_rng(5)
    errors = []
    for _ in range(10):
        r, tr = _observed_reach(rng, params.panel, 0.6)
        pc, tc = tr.predict()
        errors.append((np.linalg.norm(pc - r.contact_point), abs(tc - r.contact_time)))
    err = np.array(errors)
    assert np.median(err[:, 0]) < 0.01 and np.median(err[:, 1]) < 0.05


def test_tracker_prior_and_bad_difficulty(params):
    tr = Tracker(params.panel)
    pc, tc = tr.predict()
    np.testing.assert_allclose(pc, params.panel.center)
    assert tc > 0
    with pytest.raises(ValueError, match="difficulty must be one of"):
        sample_reach(np.random.default_rng(0), 4)


def test_early_contact_time_predictions_are_plausible(params):
    """Early in a reach the in-plane data hardly constrain the duration; the end on the panel
    plane pins it (a fit anchored at the first observation, without the plane, was off by
    0.32 s here with its duration prior and 0.82 s without). With noisy observations the
    duration prior still keeps the fit from being badly short."""
    rng = np.random.default_rng(7)
    err = []
    for _ in range(20):
        r, tr = _observed_reach(rng, params.panel, 0.3)
        err.append(abs(tr.predict()[1] - r.contact_time))
    assert np.mean(err) < 0.05  # s (measured 0.016)
    rng = np.random.default_rng(7)
    err_prior, err_plain = [], []
    for _ in range(40):
        r = sample_reach(rng, 1)
        with_prior, plain = Tracker(params.panel, noise=0.02), Tracker(params.panel, noise=0.02, prior_std=1e6)
        for t in np.arange(0.0, 0.2 * r.contact_time, 0.02):
            p = r.position(t) + rng.normal(0, 0.02, 3)
            with_prior.observe(t, p)
            plain.observe(t, p)
        err_prior.append(abs(with_prior.predict()[1] - r.contact_time))
        err_plain.append(abs(plain.predict()[1] - r.contact_time))
    assert np.mean(err_prior) < 0.5 * np.mean(err_plain)  # measured 0.19 s and 0.51 s


def test_tracker_statistics_equal_a_direct_fit(params):
    """The incremental sufficient statistics give the direct least-squares fit: in the panel
    plane start and end free, along the normal the end on the panel."""
    rng = np.random.default_rng(3)
    r = sample_reach(rng, 1)
    tr = Tracker(params.panel, durations=np.array([r.duration]))
    ts = np.arange(0.0, 0.7 * r.duration, 0.02)
    ps = r.position(ts) + rng.normal(0, 0.002, (len(ts), 3))
    for t, p in zip(ts, ps, strict=True):
        tr.observe(t, p)
    panel = params.panel
    frame = np.array([panel.u_axis, panel.v_axis, panel.normal])
    y = (ps - ps[0]) @ frame.T
    h = panel.normal @ (panel.center - ps[0])
    s = min_jerk(ts / r.duration)
    (start, disp), *_ = np.linalg.lstsq(np.stack([np.ones_like(s), s], axis=1), y[:, :2], rcond=None)
    (dn,), *_ = np.linalg.lstsq((s - 1)[:, None], y[:, 2] - h, rcond=None)
    end = np.array([*(start + disp), h])
    pc, tc = tr.predict()
    np.testing.assert_allclose(pc, tr.batch._to_panel(np.array([0]), end[None])[0], atol=1e-12)
    assert tc == r.duration
    assert tr.batch.single(np.array([0]))[3][0, 2] == pytest.approx(dn, abs=1e-12)


def test_tracker_follows_a_target_switch(params):
    """After a mid-reach switch the two-movement fit finds the new target; the single fit does not."""
    rng = np.random.default_rng(11)
    err_two, err_one = [], []
    for _ in range(10):
        r = sample_reach(rng, 2)
        two, one = Tracker(params.panel), Tracker(params.panel, switch_threshold=np.inf)
        for t in np.arange(0.0, r.switch_time + 0.8, 0.02):
            p = r.position(t) + rng.normal(0, 0.002, 3)
            two.observe(t, p)
            one.observe(t, p)
        assert two.switched_at is not None and one.switched_at is None
        assert r.switch_time < two.switched_at < r.switch_time + 0.8
        err_two.append(np.linalg.norm(two.predict()[0] - r.contact_point))
        err_one.append(np.linalg.norm(one.predict()[0] - r.contact_point))
    assert np.median(err_two) < 0.03 and np.median(err_two) < 0.5 * np.median(err_one)


def test_tracker_converges_after_a_target_switch(params):
    """After a switch the prediction settles well before contact. Measured on 300 reaches
    (seeds 0-299): median error 0.3 s before contact 1.8 mm, share staying within 5 mm from
    then on 0.89; the grid-only fit anchored at the first observation had 5.1 mm and 0.51.
    Here: 1.9 mm and 0.93 (the old fit: 3.5 mm and 0.60, failing both bounds)."""
    rng = np.random.default_rng(21)
    late, stays = [], []
    for _ in range(30):
        r = sample_reach(rng, 2)
        tr = Tracker(params.panel)
        errs = []
        for t in np.arange(0.0, r.contact_time, 0.02):
            tr.observe(t, r.position(t) + rng.normal(0, 0.002, 3))
            if t >= r.contact_time - 0.3:
                errs.append(np.linalg.norm(tr.predict()[0] - r.contact_point))
        late.append(errs[0])
        stays.append(max(errs) < 0.005)
    assert np.median(late) < 0.003 and np.mean(stays) > 0.8


def test_tracker_sees_no_switch_in_plain_reaches(params):
    rng = np.random.default_rng(12)
    for _ in range(100):
        r = sample_reach(rng, 1)
        tr = Tracker(params.panel)
        for t in np.arange(0.0, r.contact_time, 0.02):
            tr.observe(t, r.position(t) + rng.normal(0, 0.002, 3))
            tr.predict()
        assert tr.switched_at is None


class _Idle:
    """A reach that starts ``idle`` s late: the hand rests at its start until then (m, s)."""

    def __init__(self, reach, idle: float) -> None:
        self.reach, self.idle, self.start = reach, idle, reach.start
        self.contact_point, self.contact_time = reach.contact_point, reach.contact_time + idle

    def position(self, t: float) -> np.ndarray:
        return self.reach.position(max(float(t) - self.idle, 0.0))


@pytest.mark.parametrize(("difficulty", "onset"), [(1, "zero"), (2, "zero"), (3, "zero"), (1, "detect"), (2, "detect")])
def test_tracker_batch_rows_are_trackers(params, difficulty, onset):
    """N reaches in one TrackerBatch (fed in two groups of rows) predict as N Trackers (to 1e-12: on this CPU
    bit for bit, but another BLAS may round a batch of N and one of 1 differently),
    before and after their target switches, with the onset known or detected (then each reach rests
    first for its own time); ReachBatch positions equal Reach.position."""
    k, n = tracker_time_scale(difficulty), 6
    rng = np.random.default_rng(100 + difficulty)
    reaches = [sample_reach(rng, difficulty, params) for _ in range(n)]
    idle = rng.uniform(0.1, 0.8, n) if onset == "detect" else np.zeros(n)
    singles = [Tracker(params.panel, time_scale=k, onset=onset) for _ in range(n)]
    batch = TrackerBatch(params.panel, n, time_scale=k, onset=onset)
    assert batch.size == n and batch.onset == onset and batch.time_scale == k
    hands = ReachBatch(reaches)
    groups = (np.array([0, 2, 4]), np.array([1, 3, 5]))
    for step in range(int(max(r.contact_time for r in reaches) / 0.02 + idle.max() / 0.02)):
        t = np.full(n, 0.02 * step)
        p = hands.position(np.maximum(t - idle, 0.0))
        np.testing.assert_allclose(
            p, [r.position(float(ti)) for r, ti in zip(reaches, t - idle, strict=True)], atol=1e-15
        )
        p = p + rng.normal(0, 0.002, (n, 3))
        for g in groups:  # the vector env observes its live sub-envs: any subset of rows
            batch.observe(t[g], p[g], g)
        for i, tr in enumerate(singles):
            tr.observe(float(t[i]), p[i])
            pc, tc = tr.predict()
            np.testing.assert_allclose(batch.pc[i], pc, rtol=0, atol=1e-12)
            assert abs(batch.tc[i] - tc) <= 1e-12
    switched = [tr.switched_at is not None for tr in singles]
    assert switched == (~np.isnan(batch.switched_at)).tolist()
    assert any(switched) == (difficulty >= 2)
    batch.reset(np.array([1]))
    np.testing.assert_array_equal(batch.pc[1], params.panel.center)
    assert np.isnan(batch.switched_at[1]) and batch.tc[0] == singles[0].predict()[1]


def _idle_reach_errors(panel, onset: str, reaches: int = 20) -> np.ndarray:
    """Contact point (m) and time (s) errors 0.3 s before contact, and the onset error (s), of a tracker
    observing difficulty-1 reaches that start after an idle time of 0.2-1.0 s (N(0, 2 mm) noise every
    0.02 s; seeds 0-19). Rows: reaches; columns: point, time, onset error (nan: no onset estimate)."""
    out = []
    for seed in range(reaches):
        rng = np.random.default_rng(seed)
        r = _Idle(sample_reach(rng, 1), float(rng.uniform(0.2, 1.0)))
        tr = Tracker(panel, onset=onset)
        for t in np.arange(0.0, r.contact_time - 0.3, 0.02):
            tr.observe(t, r.position(t) + rng.normal(0, 0.002, 3))
        pc, tc = tr.predict()
        onset_at = tr.batch.onset_at[0]  # nan: none
        out.append((np.linalg.norm(pc - r.contact_point), abs(tc - r.contact_time), abs(onset_at - r.idle)))
    return np.array(out)


def test_the_tracker_detects_the_movement_onset(params):
    """A reach after an idle time (a reaction time, a recording's idle prefix): with the onset detected the
    prediction 0.3 s before contact is as good as for a reach from t = 0; a tracker that takes t = 0 for the
    onset is off by the idle time. Measured here (20 reaches): detected, median / p90 point error 0.7 / 1.5 mm,
    median time error 7 ms; onset at 0: 1.9 / 25 mm and 390 ms."""
    detect = _idle_reach_errors(params.panel, "detect")
    assert np.median(detect[:, 0]) < 0.002 and np.percentile(detect[:, 0], 90) < 0.005  # m
    assert np.median(detect[:, 1]) < 0.03  # s
    assert np.median(detect[:, 2]) < 0.05  # s: the onset estimate
    zero = _idle_reach_errors(params.panel, "zero")
    assert np.median(zero[:, 1]) > 0.1 and np.percentile(zero[:, 0], 90) > 0.01  # what detection fixes


def test_a_resting_hand_is_not_a_movement(params):
    """Before the hand leaves its rest position the detecting tracker keeps the prior (the panel centre,
    contact a prior duration from now) and has no onset: 3 s of a hand at rest with 2 mm noise."""
    rng = np.random.default_rng(4)
    tr = Tracker(params.panel, onset="detect")
    rest = sample_reach(rng, 1).start
    for t in np.arange(0.0, 3.0, 0.02):
        tr.observe(t, rest + rng.normal(0, 0.002, 3))
    pc, tc = tr.predict()
    np.testing.assert_array_equal(pc, params.panel.center)
    assert np.isnan(tr.batch.onset_at[0]) and tc == pytest.approx(2.98 + tr.batch.prior_duration)
    with pytest.raises(ValueError, match="onset must be one of"):
        Tracker(params.panel, onset="guess")


def test_a_second_movement_of_the_firsts_shape_is_never_a_two_movement_fit():
    """onset 0 and dur2 = t1 make the 2 x 2 least squares singular: rounding noise, not a fit. The grid never
    picks it and its cost is infinite, so two observations 1e-7 m apart cannot give predictions 0.3 m apart
    (found replaying a human reach: tests/test_hands.py)."""
    params = default_params()
    batch = TrackerBatch(params.panel, 1)
    t = np.arange(1, 61) * 0.02
    yc = np.outer(min_jerk(t / 1.2) - min_jerk(t / 1.2).mean(), [0.3, -0.1])
    data = (t, yc, np.zeros_like(t), float(np.vdot(yc, yc)), 0.0)
    assert batch._evaluate(data, np.array([1.2, 0.0, 1.2]))[0] == np.inf
    theta = batch._grid(t, yc, 1.2, 0.7)
    assert not (theta[1] == 0.0 and theta[2] == 1.2)
    assert np.isfinite(batch._evaluate(data, theta)[0])
