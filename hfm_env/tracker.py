"""The tracker: predicts where and when the hand touches the panel from its noisy positions.

It fits the minimum-jerk model of :mod:`hfm_env.reach` by least squares (for each candidate
duration the start and end point are linear in the data; the end lies on the control panel's
plane), giving the predicted contact point ``pc`` (projected onto the control panel) and time
``tc``. Predictions sharpen as the hand approaches. When new observations leave the last
consistent fit (an innovation test), it declares a target switch and fits two superposed
movements instead.

One implementation: :class:`TrackerBatch` tracks N reaches over explicit arrays (the vector
env's); :class:`Tracker` is its one-row case (the single env's).

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from hfm_env.model import PanelArea
from hfm_env.reach import DIFFICULTIES, DURATION_RANGE, FITTS_DURATION_RANGE, min_jerk, min_jerk_rate

#: how a tracker knows the movement's onset: ``"zero"``, at t = 0 (the task's "go" signal: the
#: minimum-jerk hand); ``"detect"``, from the data (a reaction time, a recording's idle prefix)
ONSETS = ("zero", "detect")
SWITCH_WATCH_FROM = 0.5  # s after the onset: the tracker looks for target switches from then on


def tracker_time_scale(difficulty: int) -> float:
    """The tracker's time scale for the reaches of ``difficulty`` (dimensionless).

    1 at difficulties 0-2; at difficulty 3 the ratio of the Fitts durations' mid-range to the
    deliberate reaches' mid-range, ``mean(FITTS_DURATION_RANGE) / mean(DURATION_RANGE)``.
    """
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"difficulty must be one of {list(DIFFICULTIES)}; got {difficulty!r}")
    return float(np.mean(FITTS_DURATION_RANGE) / np.mean(DURATION_RANGE)) if difficulty == 3 else 1.0


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b @ a_i`` (b (3, 3)) or ``a_i . b`` (b (3,)) of each row of a (R, 3), as for one row whatever the
    others (BLAS's product of all rows at once rounds a row differently with the batch's size)."""
    return np.matmul(b[None], a[:, :, None])[:, :, 0] if b.ndim == 2 else (a * b).sum(axis=-1)


#: the two-movement fit's 2 x 2 least squares is taken as singular (the two shapes coincide) when its
#: determinant is below this share of the product of its diagonal
DEGENERATE = 1e-9


class TrackerBatch:
    """Least-squares minimum-jerk fits of N observed reaches, vectorised over N: predicts (pc, tc).

    The fit works in the panel frame (``u_axis``, ``v_axis``, ``normal``) and assumes that the
    hand aims at points of the panel plane: every target, the first one of a switched reach
    included, lies on it, so a correction moves within the plane. The start of the reach is a
    free parameter (not the first, noisy, observation). The single-movement fit (sufficient
    statistics, the MAP duration, the start and end) and the switch test run for all rows in one
    pass of array operations; a row whose switch has been detected fits two movements alone.

    Parameters
    ----------
    panel : PanelArea
        Predictions are projected onto this rectangle; its plane holds the targets.
    size : int
        Number of rows N (reaches).
    durations : numpy.ndarray, optional
        Candidate total durations (s) of the fit (default 1.2-4.0 s every 0.05 s).
    min_travel : float
        Below this observed travel (m) the prior (panel centre, prior duration) is used.
    prior_duration : float
        Prior contact time (s after the onset): the prior mean of the reach duration.
    prior_std : float
        Prior standard deviation of the reach duration (s). The fit maximises the posterior
        (Gaussian noise, Gaussian duration prior): early in a reach the data hardly constrain
        the duration and a pure least-squares fit is badly short.
    noise : float
        Standard deviation of the observed positions (m), per axis.
    switch_threshold : float, optional
        A target switch is declared when ``switch_count`` consecutive observations lie farther
        than this (m) from the last consistent single-movement fit; default ``max(0.01, 5
        noise)`` (false switches in 300 plain reaches: none at 2, 3 or 4 mm of noise). From then
        on the row fits the superposition of two minimum-jerk movements (Flash and Henis 1991):
        a grid search (first duration frozen at the last consistent fit; onset and second
        duration every ``GRID_ONSET_STEP`` and ``GRID_DUR2_STEP``) seeds a continuous refinement
        of the first duration, the second movement's onset and its duration (variable
        projection: the start and both displacements by least squares for given times), which
        is then carried on from observation to observation.
    switch_count : int
        Consecutive outlying observations that declare a switch. Switches are looked for from
        ``SWITCH_WATCH_FROM`` s after the onset on: before, the fit leans on the duration prior
        and its extrapolation is too loose for the test.
    time_scale : float
        Scales every time of the tracker (dimensionless, > 0): the default candidate durations,
        ``prior_duration``, ``prior_std``, the switch watch, the grids, the fit's least
        durations and the onset window. 1 for the deliberate reaches of difficulties 0-2;
        :func:`tracker_time_scale` gives difficulty 3's, whose reaches are difficulty 2's
        geometry and switch fractions on a shorter time scale.
    onset : {"zero", "detect"}
        ``"zero"``: the movement starts at t = 0 (the minimum-jerk hand). ``"detect"``: the hand
        rests first for an unknown time (a reaction time, a recording's idle prefix). The row
        waits until the hand has left its first observed position by more than
        ``onset_threshold``; then the onset is a fitted parameter of the single-movement fit,
        ``y(t) = start + d s((t - t0) / D)`` (the hand at rest before ``t0``), over the
        candidates ``t0`` every ``ONSET_STEP`` s in the ``ONSET_WINDOW`` s before that moment
        (the statistics are rebuilt from the history then), jointly with the duration.
    onset_threshold : float, optional
        Travel (m) from the first observation that declares the movement begun (``"detect"``);
        default ``max(min_travel, 10 noise)``: 0.02 m at 2 mm of noise, where the difference of
        two observations of a hand at rest exceeds it with a probability of about 1e-11 per
        observation (7 standard deviations per axis).

    Attributes
    ----------
    pc, tc : numpy.ndarray
        Predicted contact points (m, on the panel), (N, 3), and times (s, the observations' clock), (N,).
    switched_at, onset_at : numpy.ndarray
        Times (s) at which each row's target switch was detected (nan before) and of its movement
        onset in the current single-movement fit (0 with ``onset="zero"``; nan before detected), (N,).

    Notes
    -----
    Measured on 300 reaches (``sample_reach(np.random.default_rng(seed), difficulty)``, seeds
    0-299; N(0, 2 mm) noise per axis, an observation every 20 ms), the median / 90th-percentile
    error of the predicted contact point went from 5.1 / 14.1 mm to 1.8 / 5.2 mm 0.3 s before
    contact at difficulty 2, and from 2.5 / 6.3 mm to 1.4 / 3.4 mm 0.5 s before contact at
    difficulty 1 (see :meth:`_predict_two` and :meth:`single` for what each change gave).
    """

    #: after a switch, the grid search is repeated every this many observations (a guard
    #: against a local minimum; on the 300 test reaches it never changed a prediction)
    REGRID_EVERY = 10
    #: refinement iterations per observation after a switch (more right after a grid search)
    REFINE_ITERATIONS = 2
    #: grid steps (s) of the second movement's onset and duration: the refinement leaves the
    #: grid, and 0.04 / 0.05 s gave the same errors as these, at 4 x the cost
    GRID_ONSET_STEP = 0.08
    GRID_DUR2_STEP = 0.1
    #: the movement onset's candidates (``onset="detect"``): every ONSET_STEP s over the
    #: ONSET_WINDOW s before the travel threshold is crossed (times the time scale)
    ONSET_STEP = 0.02
    ONSET_WINDOW = 0.8

    def __init__(
        self,
        panel: PanelArea,
        size: int = 1,
        durations: np.ndarray | None = None,
        min_travel: float = 0.02,
        prior_duration: float = float(np.mean(DURATION_RANGE)),
        prior_std: float = 0.3,
        noise: float = 0.002,
        switch_threshold: float | None = None,
        switch_count: int = 3,
        time_scale: float = 1.0,
        onset: str = "zero",
        onset_threshold: float | None = None,
    ) -> None:
        self.settings = {k: v for k, v in locals().items() if k not in ("self", "panel", "size", "__class__")}
        if not time_scale > 0:
            raise ValueError(f"time_scale must be > 0; got {time_scale!r}")
        if onset not in ONSETS:
            raise ValueError(f"onset must be one of {list(ONSETS)}; got {onset!r}")
        if not noise >= 0 or not prior_std > 0 or not min_travel >= 0:
            raise ValueError(
                f"noise, prior_std and min_travel must be >= 0 (prior_std > 0); got {noise!r}, {prior_std!r}, "
                f"{min_travel!r}"
            )
        if switch_count < 1:
            raise ValueError(f"switch_count must be an integer in [1, inf); got {switch_count!r}")
        k = self.time_scale = float(time_scale)
        self.panel, self.size, self.onset = panel, int(size), onset
        # candidate durations: the plausible human range around the generator's, every 0.05 s
        self.durations = k * np.linspace(1.2, 4.0, 57) if durations is None else np.asarray(durations, dtype=float)
        self.min_travel, self.prior_duration = min_travel, k * prior_duration
        # residual units (m^2) per unit of squared prior deviation (s^2)
        self._prior_weight = max(noise, 1e-4) ** 2 / (k * prior_std) ** 2
        # the fit's other times (s), scaled with the reaches: switch watch, least correction,
        # least first duration and grid steps
        self._watch_from = k * SWITCH_WATCH_FROM
        self._min_dur2, self._min_t1, self._min_dur2_fit = k * 0.4, k * 0.5, k * 0.2
        self._onset_step, self._onset_window = k * self.GRID_ONSET_STEP, k * 0.8
        # the refinement stops when a step would lower the cost by less than this (m^2)
        self._tolerance = 1e-3 * max(noise, 1e-4) ** 2
        self.switch_count = int(switch_count)
        self.switch_threshold = max(0.01, 5.0 * noise) if switch_threshold is None else float(switch_threshold)
        self.onset_threshold = max(min_travel, 10.0 * noise) if onset_threshold is None else float(onset_threshold)
        # the movement onset's candidates (s before the travel threshold is crossed)
        self._onset_lags = k * np.arange(self.ONSET_WINDOW, -1e-9, -self.ONSET_STEP) if onset == "detect" else None
        self._onsets_n = 1 if self._onset_lags is None else len(self._onset_lags)
        # rows: the panel frame (orthonormal: PanelArea comes from a rotation)
        self._frame = np.array([panel.u_axis, panel.v_axis, panel.normal], dtype=float)
        self._center, self._u, self._v = panel.center, panel.u_axis, panel.v_axis
        self._half = np.array([panel.half_width, panel.half_height])
        # grid of the second movement's duration (s): the generator's corrections last up to
        # 1.2 x 0.7 x 2.6 = 2.2 s
        self._t2_grid = k * np.arange(0.4, 2.4 + 1e-9, self.GRID_DUR2_STEP)
        self._inv_d = 1.0 / self.durations
        # (a column per candidate (onset, duration), as the statistics)
        self._prior_term = np.tile(self._prior_weight * (self.durations - self.prior_duration) ** 2, self._onsets_n)
        self.reset()

    def reset(self, rows: np.ndarray | None = None) -> None:
        """Forget the observations of ``rows`` (default: all)."""
        n, j, d = self.size, self._onsets_n, len(self.durations)
        if rows is None:
            # sufficient statistics of the least-squares fits, a column per candidate (onset t0,
            # duration D), with y_i = frame (p_i - p_0) and s_i = min_jerk((t_i - t0) / D): n,
            # sum_i s_i, sum_i s_i^2, sum_i y_i and sum_i s_i y_i; _onsets (s), inf: not yet moving
            self._onsets, self._s1, self._ss = np.zeros((n, j)), np.zeros((n, j * d)), np.zeros((n, j * d))
            self._sr = np.zeros((n, j * d, 3))
            self._n, self._outliers, self._since_grid = (np.zeros(n, dtype=int) for _ in range(3))
            # _h: height of the panel plane above p0 along the normal (m, negative); _first_*: the
            # last consistent single fit (duration, onset (s), start, displacement (m, panel frame))
            self._t_last, self._h, self._first_dur, self._first_onset = (np.zeros(n) for _ in range(4))
            self._p0, self._y_last, self._sy, self._first_start, self._first_d = (np.zeros((n, 3)) for _ in range(5))
            self._has_first = np.zeros(n, dtype=bool)
            # raw history (for the onset and the two-movement fit), panel frame relative to p0
            self._hist_t, self._hist_p = np.empty((n, 512)), np.empty((n, 512, 3))
            # _theta: (t1, onset, dur2) of the two-movement fit (s)
            self.switched_at, self.onset_at, self._theta, self.pc, self.tc = (
                np.zeros(s) for s in (n, n, (n, 3), (n, 3), n)
            )
            rows = np.arange(n)
        for arr in (self._n, self._t_last, self._p0, self._h, self._y_last, self._s1, self._ss, self._sy, self._sr):
            arr[rows] = 0
        self._outliers[rows], self._has_first[rows], self._since_grid[rows] = 0, False, 0
        self._onsets[rows] = 0.0 if self._onset_lags is None else np.inf
        self.onset_at[rows] = 0.0 if self._onset_lags is None else np.nan
        self.switched_at[rows], self._theta[rows] = np.nan, np.nan
        self.pc[rows], self.tc[rows] = self._center, self.prior_duration

    def observe(self, t: np.ndarray, p: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Add one observed hand position per row: p (m), (R, 3), at times t (s), (R,).

        ``t`` is each reach's clock (s since its episode began; with ``onset="zero"`` since the
        movement began). ``rows`` (default: all N, in order) names the rows observed. The
        predictions are then in ``pc`` (m, on the panel, (N, 3)) and ``tc`` (s, (N,)).

        O(candidates) per observation; after a switch the refinement costs O(observations) and a
        grid search every ``REGRID_EVERY`` observations O(grid x observations).
        """
        rows = np.arange(self.size) if rows is None else np.asarray(rows)
        sel = self._ix(rows)
        t, p = np.asarray(t, dtype=float), np.asarray(p, dtype=float)
        n = self._n[sel]
        if n.min() == 0:
            new = rows[n == 0]
            self._p0[new] = p[n == 0]
            self._h[new] = _dot(self._center - self._p0[new], self.panel.normal)
        y = _dot(p - self._p0[sel], self._frame)
        if self._onset_lags is None:  # the onset at t = 0 (t - 0 = t)
            s = min_jerk(t[:, None] * self._inv_d)
        else:
            s = min_jerk((t[:, None, None] - self._onsets[sel][:, :, None]) * self._inv_d).reshape(len(rows), -1)
        self._s1[sel] += s
        self._ss[sel] += s * s
        self._sy[sel] += y
        self._sr[sel] += s[:, :, None] * y[:, None, :]
        self._y_last[sel], self._t_last[sel] = y, t
        if n.max() == self._hist_t.shape[1]:
            self._hist_t = np.concatenate([self._hist_t, np.empty_like(self._hist_t)], axis=1)
            self._hist_p = np.concatenate([self._hist_p, np.empty_like(self._hist_p)], axis=1)
        self._hist_t[rows, n], self._hist_p[rows, n] = t, y
        self._n[sel] += 1
        if self._onset_lags is not None:
            self._detect_onsets(rows)
        self._update(rows)

    def _ix(self, rows: np.ndarray) -> slice | np.ndarray:
        """``rows`` as an index: a slice when they are all the rows, in order (views, not copies)."""
        return slice(None) if len(rows) == self.size else rows

    def _detect_onsets(self, rows: np.ndarray) -> None:
        """Start the onset fit of the resting ``rows`` whose hand has now left its first position."""
        resting = rows[np.isinf(self._onsets[rows, -1])]
        for i in resting[np.hypot.reduce(self._y_last[resting], axis=1) > self.onset_threshold]:
            n, t = self._n[i], self._hist_t[i, : self._n[i]]
            self._onsets[i] = np.maximum(t[-1] - self._onset_lags, t[0])
            s = min_jerk((t[:, None, None] - self._onsets[i][None, :, None]) * self._inv_d).reshape(n, -1)
            self._s1[i], self._ss[i], self._sr[i] = s.sum(axis=0), (s * s).sum(axis=0), s.T @ self._hist_p[i, :n]

    def _update(self, rows: np.ndarray) -> None:
        """The predictions of ``rows`` after a new observation: the prior, the single fit and
        switch test, or the two-movement fit."""
        ix = self._ix(rows)
        moving = ~np.isinf(self._onsets[ix, -1])
        prior = (self._n[ix] < 3) | (np.hypot.reduce(self._y_last[ix], axis=1) < self.min_travel) | ~moving
        switched = ~np.isnan(self.switched_at[ix])
        if not (prior.any() or switched.any()):  # the usual step: every row's single fit
            self._single_rows(rows)
            return
        if prior.any():
            r = rows[prior]
            # the onset so far: 0 (known), the first candidate (detected) or now (still at rest)
            since = np.where(moving[prior], self._onsets[r, 0], self._t_last[r])
            self.pc[r] = self._center
            self.tc[r] = np.maximum(since + self.prior_duration, self._t_last[r] + 0.1 * self.time_scale)
        single = rows[~prior & ~switched]
        if len(single):
            self._single_rows(single)  # fits the rows whose switch it detects now, too
        for i in rows[~prior & switched]:
            self.pc[i], self.tc[i] = self._predict_two(i)

    def _single_rows(self, rows: np.ndarray) -> None:
        """The single-movement fits of ``rows``, and their switch test."""
        ix = self._ix(rows)
        dur, onset, start, disp = self.single(rows)
        has = self._has_first[ix]
        ref = (self._first_dur[ix], self._first_onset[ix], self._first_start[ix], self._first_d[ix])
        if not has.all():  # a row's first fit is its own reference
            own = (dur, onset, start, disp)
            ref = tuple(np.where(has.reshape(-1, *[1] * (r.ndim - 1)), r, o) for r, o in zip(ref, own, strict=True))
        ref_dur, ref_onset, ref_start, ref_d = ref
        t_last, y_last = self._t_last[ix], self._y_last[ix]
        # does the newest observation still follow the last consistent fit (an innovation test:
        # the current fit bends towards the new data and would hide a switch)?
        miss = y_last - ref_start - ref_d * min_jerk((t_last - ref_onset) / ref_dur)[:, None]
        out = (t_last - ref_onset >= self._watch_from) & (np.hypot.reduce(miss, axis=1) > self.switch_threshold)
        self._outliers[ix] = np.where(out, self._outliers[ix] + 1, 0)
        keep, k = (rows[~out], ~out) if out.any() else (ix, slice(None))
        self._first_dur[keep], self._first_start[keep], self._first_d[keep] = dur[k], start[k], disp[k]
        self._first_onset[keep], self._has_first[keep] = onset[k], True
        self.onset_at[ix] = onset
        self.pc[ix] = self._to_panel(ix, start + disp)
        self.tc[ix] = np.maximum(onset + dur, t_last)
        for i in rows[out & (self._outliers[ix] >= self.switch_count) & has]:
            self.switched_at[i] = self._t_last[i]
            self.pc[i], self.tc[i] = self._predict_two(i)

    def single(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """MAP single movements ``y(t) = start + d min_jerk((t - t0) / D)`` of ``rows`` from the statistics.

        In the panel plane the start and displacement are a 2-parameter linear least squares per
        candidate (t0, D); along the normal the end lies on the panel (``start_n + d_n = h``),
        leaving d_n alone.

        Returns (D, t0) (s, (R,)) and (start, displacement) (m, (R, 3), panel frame relative to each
        row's first observation).
        """
        # Measured (300 reaches, difficulty 1, error 0.5 s before contact, median / p90):
        # anchoring the fit at the first observation gave 2.5 / 6.3 mm, a free start
        # 1.4 / 3.8 mm, plus the panel-plane end 1.4 / 3.4 mm (and a contact-time error
        # 0.3 s before contact, difficulty 2, of 3 / 26 ms instead of 13 / 38 ms).
        sel = self._ix(rows)
        n = self._n[sel].astype(float)[:, None]
        s1, ss, sy, sr, h = self._s1[sel], self._ss[sel], self._sy[sel], self._sr[sel], self._h[sel]
        det = np.maximum(n * ss - s1 * s1, 1e-12)
        sri, syi = sr[:, :, :2], sy[:, :2]
        # normal, y_n - h = d_n (s - 1): sum (s - 1)(y_n - h), over sum (s - 1)^2
        num = sr[:, :, 2] - h[:, None] * s1 - sy[:, 2:3] + n * h[:, None]
        den = np.maximum(ss - 2.0 * s1 + n, 1e-12)
        # residual minus the common sum |y|^2 (with y_n - h): minus the fitted part, the in-plane
        # one (ss |sy|^2 - 2 s1 sr.sy + n |sr|^2) / det
        fitted = (
            ss * (syi * syi).sum(axis=1, keepdims=True)
            - 2.0 * s1 * (sri * syi[:, None, :]).sum(axis=2)
            + n * (sri * sri).sum(axis=2)
        ) / det
        d = len(self.durations)
        k = np.argmin(self._prior_term - fitted - num * num / den, axis=1)
        r = np.arange(len(rows))
        a, b, c, nu, de = np.stack([ss, s1, det, num, den])[:, r, k, None]  # (R, 1) each, at the MAP candidates
        start, disp, dn = (a * syi - b * sri[r, k]) / c, (n * sri[r, k] - b * syi) / c, nu / de
        start3, disp3 = np.concatenate([start, h[:, None] - dn], axis=1), np.concatenate([disp, dn], axis=1)
        return self.durations[k % d], self._onsets[rows, k // d], start3, disp3

    def _to_panel(self, rows: np.ndarray | slice, y: np.ndarray) -> np.ndarray:
        """Panel-frame points y (R, 3) of ``rows`` (relative to their first observations) as
        points of the panel rectangle (m)."""
        rel = self._p0[rows] + _dot(y, self._frame.T) - self._center
        uv = (rel[:, None, :] * self._frame[:2]).sum(axis=2)  # (R, 2): the in-plane coordinates, each summed in order
        uv = np.minimum(np.maximum(uv, -self._half), self._half)
        return self._center + uv[:, 0:1] * self._u + uv[:, 1:2] * self._v

    def _predict_two(self, i: int) -> tuple[np.ndarray, float]:
        """Row ``i``'s fit of two superposed minimum-jerk movements after its switch: (pc (m), tc (s))."""
        # Measured (300 reaches, difficulty 2, share whose error stays below 5 mm from 0.3 s
        # before contact on): 0.51 with the grid alone (first duration frozen, first
        # observation as the start), 0.62 with a free start, 0.84 with the continuous
        # refinement, 0.88 with both, 0.89 with the panel-plane constraint. Refining from
        # the true parameters instead never found a cost lower by more than noise^2 (in 4470
        # late fits) and moved the share by one reach: what is left is the information in
        # the data, not the search.
        n, h, t0 = self._n[i], float(self._h[i]), float(self._first_onset[i])
        t, y = self._hist_t[i, :n] - t0, self._hist_p[i, :n]  # times since the first movement's onset
        t_last = float(self._t_last[i]) - t0
        mean = y[:, :2].mean(axis=0)
        yc, z = y[:, :2] - mean, y[:, 2] - h
        data = (t, yc, z, float(np.vdot(yc, yc)), float(z @ z))
        theta = self._theta[i]
        best = None if np.isnan(theta[0]) else self._refine(data, theta.copy(), self.REFINE_ITERATIONS, t_last)
        if best is None or self._since_grid[i] + 1 >= self.REGRID_EVERY:
            self._since_grid[i] = 0
            grid = self._grid(t, yc, float(self._first_dur[i]), float(self.switched_at[i]) - t0)
            fit = self._refine(data, grid, 4 * self.REFINE_ITERATIONS, t_last)
            if best is None or fit[1] < best[1]:
                best = fit
        else:
            self._since_grid[i] += 1
        theta, _, (d1, d2, _, m1, m2) = best
        self._theta[i] = theta
        end = mean + (1.0 - m1) * d1 + (1.0 - m2) * d2  # start + d1 + d2, in the plane
        tc = t0 + max(float(theta[0]), float(theta[1] + theta[2]), t_last)
        return self._to_panel(np.array([i]), np.array([[end[0], end[1], h]]))[0], tc

    def _grid(self, t: np.ndarray, yc: np.ndarray, t1: float, switched_at: float) -> np.ndarray:
        """Grid search of (onset, dur2), t1 (s) frozen at the last consistent fit.

        t (s since the first movement's onset), the switch's detection time ``switched_at`` (s,
        on that clock). Only the centred in-plane data yc (n, 2) enter: along the normal the fit
        does not depend on them. Returns theta = (t1, onset, dur2) (s).
        """
        onsets = np.arange(max(switched_at - self._onset_window, 0.0), switched_at - 0.02, self._onset_step)
        t2 = self._t2_grid
        onset, dur2 = np.repeat(onsets, len(t2)), np.tile(t2, len(onsets))  # (G,)
        c1 = min_jerk(t / t1)
        c1 -= c1.mean()  # the start drops out of the centred least squares
        s2 = min_jerk((t[None, :] - onset[:, None]) / dur2[:, None])  # (G, n), 0 before the onset
        m2 = s2.mean(axis=1)
        a = float(c1 @ c1)
        b, c = s2 @ c1, np.einsum("gn,gn->g", s2, s2) - len(t) * m2 * m2
        y1, y2 = c1 @ yc, s2 @ yc  # (2,), (G, 2)
        det = np.maximum(a * c - b * b, 1e-15)
        d1 = (c[:, None] * y1 - b[:, None] * y2) / det[:, None]
        d2 = (a * y2 - b[:, None] * y1) / det[:, None]
        resid = -(d1 @ y1 + (d2 * y2).sum(axis=1))  # residual minus the common sum |yc|^2
        # a second movement of the first's shape (onset 0, dur2 = t1) is no second movement: its 2 x 2
        # least squares is singular and its "residual" rounding noise, so it is never chosen
        resid[~(det > DEGENERATE * a * c)] = np.inf
        # prior: the correction takes about the time the first movement had left
        resid += self._prior_weight * (dur2 - np.maximum(t1 - onset, self._min_dur2)) ** 2
        k = int(np.argmin(resid))
        return np.array([t1, onset[k], dur2[k]])

    def _refine(
        self, data: tuple, theta: np.ndarray, iterations: int, t_last: float
    ) -> tuple[np.ndarray, float, tuple]:
        """Levenberg-Marquardt on theta = (t1, onset, dur2) (s) by variable projection.

        For given theta the in-plane start and displacements (basis 1, s1, s2) and the normal
        displacement d1_n (basis s1 - 1: the end on the panel) are linear least squares
        (:meth:`_evaluate`); the Jacobian of the projected residual is Kaufman's approximation.
        The posterior adds the duration prior on t1 and the dur2 prior of :meth:`_grid`; the
        onset stays below ``t_last`` (s, the newest observation's time). Returns (theta, cost
        (m^2), the linear part of :meth:`_evaluate`).
        """
        t, yc, z = data[0], data[1], data[2]
        cost, fit, parts = self._evaluate(data, theta)
        if not math.isfinite(cost):  # a degenerate start (see _evaluate): nothing to refine
            return theta, cost, fit
        w = math.sqrt(self._prior_weight)
        lam = 1e-3
        for _ in range(iterations):
            t1, onset, dur2 = theta
            d1, d2, dn = fit[0], fit[1], fit[2]
            s1, r1, r2, c1, c2, a, b, c, det = parts
            g = np.empty((3, len(t)))  # derivatives of the basis: s1 by t1, s2 by onset and dur2
            g[0] = -r1 * t / t1**2
            g[1] = -r2 / dur2
            g[2] = g[1] * (t - onset) / dur2
            gs1, gs2 = g @ c1, g @ c2
            k1, k2 = (c * gs1 - b * gs2) / det, (a * gs2 - b * gs1) / det
            pg = g - g.mean(axis=1)[:, None] - np.outer(k1, c1) - np.outer(k2, c2)  # off span(1, s1, s2)
            coef = np.stack([d1, d2, d2])  # (3, 2): the coefficient each derivative multiplies
            hess = (pg @ pg.T) * (coef @ coef.T)
            # minus the gradient of the half cost, with the residual e = yc - c1 d1 - c2 d2
            rhs = ((g @ yc - np.outer(gs1, d1) - np.outer(gs2, d2)) * coef).sum(axis=1)
            q = s1 - 1.0  # the normal: z = dn q
            gn = g[0] * dn
            pgn = gn - q * (float(q @ gn) / max(float(q @ q), 1e-12))
            hess[0, 0] += float(pgn @ pgn) + w * w
            rhs[0] += float(gn @ (z - dn * q)) - w * w * (t1 - self.prior_duration)
            rho = np.array([-w, w, w]) if t1 - onset > self._min_dur2 else np.array([0.0, 0.0, w])
            hess += np.outer(rho, rho)
            rhs -= rho * (w * (dur2 - max(t1 - onset, self._min_dur2)))
            for attempt in range(4):
                step = np.linalg.solve(hess + lam * np.diag(np.diag(hess) + 1e-12), rhs)
                if attempt == 0 and lam <= 1e-3 and float(step @ (2.0 * rhs - hess @ step)) < self._tolerance:
                    return theta, cost, fit  # converged: the (nearly Gauss-Newton) step gains nothing
                cand = theta + step
                cand[0] = min(max(cand[0], self._min_t1), 2.0 * self.durations[-1])
                cand[1] = min(max(cand[1], 0.0), t_last)
                cand[2] = min(max(cand[2], self._min_dur2_fit), 2.0 * self._t2_grid[-1])
                new = self._evaluate(data, cand)
                if new[0] < cost:
                    gain = cost - new[0]
                    theta, (cost, fit, parts), lam = cand, new, max(0.1 * lam, 1e-9)
                    break
                lam *= 10.0
            else:
                break
            if gain < 1e-9 * cost:
                break
        return theta, cost, fit

    def _evaluate(self, data: tuple, theta: np.ndarray) -> tuple[float, tuple, tuple]:
        """Posterior cost (m^2) at theta = (t1, onset, dur2) (s), its linear fit and parts.

        data: (t (n,) s, centred in-plane positions (n, 2) m, normal positions minus h (n,)
        m, their sums of squares). The in-plane start is eliminated by centring, so the
        displacements d1, d2 are a 2 x 2 least squares. Returns (cost, (d1, d2, d1_n,
        mean s1, mean s2), what :meth:`_refine` needs for the Jacobian).
        """
        t, yc, z, yy, zz = data
        t1, onset, dur2 = theta
        s1, r1 = min_jerk(t / t1), min_jerk_rate(t / t1)
        u2 = (t - onset) / dur2
        s2, r2 = min_jerk(u2), min_jerk_rate(u2)
        m1, m2 = float(s1.mean()), float(s2.mean())
        c1, c2 = s1 - m1, s2 - m2
        a, b, c = float(c1 @ c1), float(c1 @ c2), float(c2 @ c2)
        det = max(a * c - b * b, 1e-15)
        if not det > DEGENERATE * a * c:  # the two movements' shapes coincide: no two-movement fit (see _grid)
            return math.inf, (np.zeros(2), np.zeros(2), 0.0, 0.0, 0.0), (None,) * 9
        y1, y2 = c1 @ yc, c2 @ yc
        d1, d2 = (c * y1 - b * y2) / det, (a * y2 - b * y1) / det
        q = s1 - 1.0
        qz = float(q @ z)
        dn = qz / max(float(q @ q), 1e-12)
        prior = self._prior_weight * ((t1 - self.prior_duration) ** 2 + (dur2 - max(t1 - onset, self._min_dur2)) ** 2)
        cost = yy - float(d1 @ y1 + d2 @ y2) + zz - qz * dn + prior
        return cost, (d1, d2, dn, m1, m2), (s1, r1, r2, c1, c2, a, b, c, det)


class Tracker:
    """One reach's tracker: the one-row :class:`TrackerBatch` (the single env's).

    Parameters
    ----------
    panel : PanelArea
        Predictions are projected onto this rectangle; its plane holds the targets.
    **settings
        The keyword arguments of :class:`TrackerBatch` (``noise``, ``time_scale``, ``onset``, ...).
    """

    def __init__(self, panel: PanelArea, **settings) -> None:
        self.panel, self.batch = panel, TrackerBatch(panel, 1, **settings)
        self.time_scale, self.onset = self.batch.time_scale, self.batch.onset

    @property
    def switched_at(self) -> float | None:
        """Time (s) at which a target switch was detected, None before."""
        return None if np.isnan(self.batch.switched_at[0]) else float(self.batch.switched_at[0])

    def reset(self) -> None:
        """Forget the observations."""
        self.batch.reset()

    def observe(self, t: float, p: np.ndarray) -> None:
        """Add an observed hand position p (m) at time t (s since the episode began)."""
        self.batch.observe(np.array([float(t)]), np.asarray(p, dtype=float)[None])

    def predict(self) -> tuple[np.ndarray, float]:
        """Predicted contact point (m, on the panel) and time (s) after the last observation: the MAP
        single-movement fit (:meth:`TrackerBatch.single`), after a detected switch the two-movement fit."""
        return self.batch.pc[0].copy(), float(self.batch.tc[0])
