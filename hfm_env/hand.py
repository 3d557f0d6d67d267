"""The user's hand: minimum-jerk reaches and a tracker that predicts the contact.

Reaches follow the minimum-jerk model of Flash and Hogan (1985):
``p(t) = p0 + (pf - p0) s(t / D)``, ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``. A
mid-reach target switch is the superposition of a second minimum-jerk
displacement (Flash and Henis 1991), so the path stays smooth.

The tracker sees noisy positions and fits the same model by least squares
(for each candidate duration the start and end point are linear in the data;
the end lies on the control panel's plane), giving the predicted contact point
``pc`` (projected onto the control panel) and time ``tc``. Predictions sharpen
as the hand approaches. When new observations leave the last consistent fit (an
innovation test), it declares a target switch and fits two superposed movements
instead.

Reach durations: at difficulties 0-2 a deliberate reach, uniform in ``DURATION_RANGE``
(1.8-2.6 s). At difficulty 3 (human-speed reaches) the duration follows Fitts' law in
MacKenzie's Shannon form (MacKenzie 1992), ``MT = a + b log2(D / W + 1)``, with D the
distance (m) from the reach's start to its (first) target, W = ``BUTTON_WIDTH`` = 0.02 m
and the constants ``FITTS_A`` = -0.055 s, ``FITTS_B`` = 0.204 s/bit of MacKenzie, Sellen
and Buxton (1991, "A comparison of input devices in elemental pointing and dragging
tasks", CHI '91, pp. 161-166: the pointing task with a stylus on a tablet, of their
devices the closest to an unaided hand; the two constants are quoted from that paper's
regression as remembered, not re-checked against its table here, and a stylus on a tablet
is a stand-in for a free 3-D reach). The source gives regression lines, not a spread
of single movements, so the duration is deterministic in D (no jitter). On the panel D
lies in [0.30, 0.65] m (ID 4.0-5.1 bits), so MT lies in ``FITTS_DURATION_RANGE`` =
0.761-0.978 s; measured over 10,000 sampled reaches
(``sample_reach(np.random.default_rng(seed), 3)``, seeds 0-9999): D 0.301-0.608 m, MT
0.762-0.959 s, median 0.849 s. The target switch is that of difficulty 2 (onset at
0.3-0.55 of MT, the correction 0.8-1.2 times the time left), so contact comes at
0.76-1.06 s (median 0.87 s; 1.80-2.95 s at difficulty 2). The generator still draws, and
drops, difficulty 2's uniform duration: a seed gives the same start, targets and switch
fractions at difficulties 2 and 3, the reach at 3 being that of 2, faster.

Units: m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hfm_env.model import HFMParams, PanelArea, default_params


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile s(u) for u in [0, 1] (clipped), s(0) = 0, s(1) = 1."""
    u = np.minimum(np.maximum(u, 0.0), 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _min_jerk_scalar(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def min_jerk_rate(u: np.ndarray) -> np.ndarray:
    """ds/du of :func:`min_jerk` (zero outside [0, 1])."""
    inside = (u >= 0.0) & (u <= 1.0)
    return np.where(inside, 30.0 * u**2 * (1.0 - u) ** 2, 0.0)


@dataclass(frozen=True)
class Reach:
    """One reach of the hand.

    Attributes
    ----------
    start : numpy.ndarray
        Rest point on the user's side (m).
    target : numpy.ndarray
        First target on the panel (m).
    duration : float
        Duration of the first movement (s).
    switch_time : float
        Time of a target switch (s); ``inf`` for none.
    new_target : numpy.ndarray
        Final target after the switch (m).
    switch_duration : float
        Duration of the corrective movement (s).
    """

    start: np.ndarray
    target: np.ndarray
    duration: float
    switch_time: float = float("inf")
    new_target: np.ndarray | None = None
    switch_duration: float = 0.0

    @property
    def contact_point(self) -> np.ndarray:
        """Where the hand touches the panel (m)."""
        return self.target if self.new_target is None else self.new_target

    @property
    def contact_time(self) -> float:
        """When it touches (s since the reach began)."""
        if self.new_target is None:
            return self.duration
        return max(self.duration, self.switch_time + self.switch_duration)

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Hand position at time(s) t (s), shape t.shape + (3,)."""
        if isinstance(t, float):  # the env's hot path: scalar math
            p = self.start + (self.target - self.start) * _min_jerk_scalar(t / self.duration)
            if self.new_target is not None:
                u = (t - self.switch_time) / self.switch_duration
                p = p + (self.new_target - self.target) * _min_jerk_scalar(u)
            return p
        t = np.asarray(t, dtype=float)[..., None]
        p = self.start + (self.target - self.start) * min_jerk(t / self.duration)
        if self.new_target is not None:
            p = p + (self.new_target - self.target) * min_jerk((t - self.switch_time) / self.switch_duration)
        return p

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Hand velocity at time(s) t (m/s)."""
        t = np.asarray(t, dtype=float)[..., None]
        v = (self.target - self.start) * min_jerk_rate(t / self.duration) / self.duration
        if self.new_target is not None:
            u = (t - self.switch_time) / self.switch_duration
            v = v + (self.new_target - self.target) * min_jerk_rate(u) / self.switch_duration
        return v


#: the difficulties of the reach generator (and of HFM-v0)
DIFFICULTIES = (0, 1, 2, 3)

#: documented ranges of the reach generator
DURATION_RANGE = (1.8, 2.6)  # s: a deliberate cockpit reach (the arm needs up to ~1.5 s)
#: difficulty 3, Fitts' law (Shannon form, MacKenzie 1992) MT = FITTS_A + FITTS_B log2(D / W + 1):
#: the tablet-with-stylus pointing line of MacKenzie, Sellen and Buxton (1991)
FITTS_A = -0.055  # s
FITTS_B = 0.204  # s/bit
BUTTON_WIDTH = 0.02  # m: W, the size of a cockpit button
#: s: the Fitts durations of the panel's start-to-target distances, 0.30-0.65 m (the bounds of
#: the generator's geometry; measured over 10,000 reaches: 0.762-0.959 s)
FITTS_DURATION_RANGE = (0.761, 0.978)
REST_DISTANCE = (0.30, 0.40)  # m: rest point in front of the panel, along its normal
REST_SPREAD = 0.10  # m: rest point spread in the panel plane
SWITCH_WATCH_FROM = 0.5  # s: the tracker looks for target switches from then on


def tracker_time_scale(difficulty: int) -> float:
    """The tracker's time scale for the reaches of ``difficulty`` (dimensionless).

    1 at difficulties 0-2; at difficulty 3 the ratio of the Fitts durations' mid-range to the
    deliberate reaches' mid-range, ``mean(FITTS_DURATION_RANGE) / mean(DURATION_RANGE)``.
    """
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"difficulty must be one of {list(DIFFICULTIES)}; got {difficulty!r}")
    return float(np.mean(FITTS_DURATION_RANGE) / np.mean(DURATION_RANGE)) if difficulty == 3 else 1.0


def fitts_duration(distance: float, width: float = BUTTON_WIDTH) -> float:
    """Movement time (s) of a reach over ``distance`` (m) to a target of ``width`` (m) by Fitts' law.

    Shannon form (MacKenzie 1992), ``FITTS_A + FITTS_B log2(distance / width + 1)``, with the
    constants of MacKenzie, Sellen and Buxton (1991) (module docstring).
    """
    return FITTS_A + FITTS_B * math.log2(distance / width + 1.0)


def sample_reach(rng: np.random.Generator, difficulty: int = 1, params: HFMParams | None = None) -> Reach:
    """A random reach.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (the env's ``np_random``).
    difficulty : int
        0: the panel centre region, no switch; 1: anywhere on the panel; 2: plus a
        mid-reach target switch; 3: as 2 with a human-speed first movement, its duration
        by Fitts' law (:func:`fitts_duration`) of the start-to-target distance instead of
        uniform in ``DURATION_RANGE``.
    params : HFMParams, optional
        Supplies the panel.

    Returns
    -------
    Reach
    """
    start, target, duration, switch = draw_geometry(rng, difficulty, params)
    if difficulty == 3:  # the draw is kept, so that a seed gives difficulty 2's geometry and switch
        duration = fitts_duration(float(np.linalg.norm(target - start)))
    if switch is None:
        return Reach(start, target, duration)
    fraction, new_target, factor = switch
    t_switch = float(fraction * duration)
    return Reach(start, target, duration, t_switch, new_target, float(factor * (duration - t_switch)))


def draw_geometry(
    rng: np.random.Generator, difficulty: int = 1, params: HFMParams | None = None
) -> tuple[np.ndarray, np.ndarray, float, tuple[float, np.ndarray, float] | None]:
    """The reach generator's draws: rest point, target (m), a deliberate duration (s) and the switch.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (the env's ``np_random``).
    difficulty : int
        As for :func:`sample_reach`.
    params : HFMParams, optional
        Supplies the panel.

    Returns
    -------
    start, target : numpy.ndarray
        Rest point and first target (m).
    duration : float
        Uniform in ``DURATION_RANGE`` (s), drawn at every difficulty.
    switch : tuple or None
        At difficulties 2-3 ``(fraction, new_target, factor)``: the switch comes at ``fraction``
        (0.3-0.55) of the first movement, to ``new_target`` (m), its correction lasting ``factor``
        (0.8-1.2) times the time left; None below.
    """
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"difficulty must be one of {list(DIFFICULTIES)}; got {difficulty!r}")
    panel = (params or default_params()).panel
    frac = 0.4 if difficulty == 0 else 0.95

    def on_panel() -> np.ndarray:
        u = rng.uniform(-frac, frac) * panel.half_width
        v = rng.uniform(-frac, frac) * panel.half_height
        return panel.point(u, v)

    target = on_panel()
    start = (
        panel.center
        + panel.normal * rng.uniform(*REST_DISTANCE)
        + panel.u_axis * rng.uniform(-REST_SPREAD, REST_SPREAD)
        + panel.v_axis * rng.uniform(-REST_SPREAD, REST_SPREAD)
    )
    duration = float(rng.uniform(*DURATION_RANGE))
    if difficulty < 2:
        return start, target, duration, None
    fraction = float(rng.uniform(0.3, 0.55))
    new_target = on_panel()
    return start, target, duration, (fraction, new_target, float(rng.uniform(0.8, 1.2)))


def _min_jerk_and_rate(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`min_jerk` and :func:`min_jerk_rate` of u (clipped to [0, 1]) in one pass."""
    u = np.minimum(np.maximum(u, 0.0), 1.0)
    uu = u * u
    return uu * u * (10.0 - 15.0 * u + 6.0 * uu), 30.0 * uu * (1.0 - u) ** 2


class Tracker:
    """Least-squares minimum-jerk fit of the observed reach: predicts (pc, tc).

    The fit works in the panel frame (``u_axis``, ``v_axis``, ``normal``) and assumes
    that the hand aims at points of the panel plane: every target, the first one of a
    switched reach included, lies on it, so a correction moves within the plane. The
    start of the reach is a free parameter (not the first, noisy, observation).

    Parameters
    ----------
    panel : PanelArea
        Predictions are projected onto this rectangle; its plane holds the targets.
    durations : numpy.ndarray, optional
        Candidate total durations (s) of the fit (default 1.2-4.0 s every 0.05 s).
    min_travel : float
        Below this observed travel (m) the prior (panel centre, prior duration) is used.
    prior_duration : float
        Prior contact time (s): the prior mean of the reach duration.
    prior_std : float
        Prior standard deviation of the reach duration (s). The fit maximises the
        posterior (Gaussian noise, Gaussian duration prior): early in a reach the data
        hardly constrain the duration and a pure least-squares fit is badly short.
    noise : float
        Standard deviation of the observed positions (m), per axis.
    switch_threshold : float, optional
        A target switch is declared when ``switch_count`` consecutive observations lie
        farther than this (m) from the last consistent single-movement fit; default
        ``max(0.01, 5 noise)`` (false switches in 300 plain reaches: none at 2, 3 or
        4 mm of noise). From then on the tracker fits the superposition of two
        minimum-jerk movements (Flash and Henis 1991): a grid search (first duration
        frozen at the last consistent fit; onset and second duration every
        ``GRID_ONSET_STEP`` and ``GRID_DUR2_STEP``) seeds a continuous refinement of the
        first duration, the onset and the second duration (variable projection: the
        start and both displacements by least squares for given times), which is then
        carried on from observation to observation.
    switch_count : int
        Consecutive outlying observations that declare a switch. Switches are looked for
        from ``SWITCH_WATCH_FROM`` s on: before, the fit leans on the duration prior and
        its extrapolation is too loose for the test.
    time_scale : float
        Scales every time of the tracker (dimensionless, > 0): the default candidate
        durations, ``prior_duration``, ``prior_std``, the switch watch, the grids and the
        fit's least durations. 1 for the deliberate reaches of difficulties 0-2;
        :func:`tracker_time_scale` gives difficulty 3's, whose reaches are difficulty 2's
        geometry and switch fractions on a shorter time scale.

    Notes
    -----
    Measured on 300 reaches (``sample_reach(np.random.default_rng(seed), difficulty)``,
    seeds 0-299; N(0, 2 mm) noise per axis, an observation every 20 ms), the median /
    90th-percentile error of the predicted contact point went from 5.1 / 14.1 mm to
    1.8 / 5.2 mm 0.3 s before contact at difficulty 2, and from 2.5 / 6.3 mm to
    1.4 / 3.4 mm 0.5 s before contact at difficulty 1 (see ``_predict_two`` and
    ``_single`` for what each change gave).
    """

    def __init__(
        self,
        panel: PanelArea,
        durations: np.ndarray | None = None,
        min_travel: float = 0.02,
        prior_duration: float = float(np.mean(DURATION_RANGE)),
        prior_std: float = 0.3,
        noise: float = 0.002,
        switch_threshold: float | None = None,
        switch_count: int = 3,
        time_scale: float = 1.0,
    ) -> None:
        if not time_scale > 0:
            raise ValueError(f"time_scale must be > 0; got {time_scale!r}")
        k = self.time_scale = float(time_scale)
        self.panel = panel
        # candidate durations: the plausible human range around the generator's, every 0.05 s
        self.durations = k * np.linspace(1.2, 4.0, 57) if durations is None else np.asarray(durations, dtype=float)
        self.min_travel = min_travel
        self.prior_duration = k * prior_duration
        # residual units (m^2) per unit of squared prior deviation (s^2)
        self._prior_weight = max(noise, 1e-4) ** 2 / (k * prior_std) ** 2
        # the fit's other times (s), scaled with the reaches: switch watch, least correction,
        # least first duration and grid steps
        self._watch_from = k * SWITCH_WATCH_FROM
        self._min_dur2, self._min_t1, self._min_dur2_fit = k * 0.4, k * 0.5, k * 0.2
        self._onset_step, self._onset_window = k * self.GRID_ONSET_STEP, k * 0.8
        # the refinement stops when a step would lower the cost by less than this (m^2)
        self._tolerance = 1e-3 * max(noise, 1e-4) ** 2
        if not noise >= 0 or not prior_std > 0 or not min_travel >= 0:
            raise ValueError(
                f"noise, prior_std and min_travel must be >= 0 (prior_std > 0); got {noise!r}, {prior_std!r}, "
                f"{min_travel!r}"
            )
        if switch_count < 1:
            raise ValueError(f"switch_count must be an integer in [1, inf); got {switch_count!r}")
        default = max(0.01, 5.0 * noise)
        self.switch_threshold = default if switch_threshold is None else float(switch_threshold)
        self.switch_count = int(switch_count)
        # rows: the panel frame (orthonormal: PanelArea comes from a rotation)
        self._frame = np.array([panel.u_axis, panel.v_axis, panel.normal], dtype=float)
        # grid of the second movement's duration (s): the generator's corrections last up to
        # 1.2 x 0.7 x 2.6 = 2.2 s
        self._t2_grid = k * np.arange(0.4, 2.4 + 1e-9, self.GRID_DUR2_STEP)
        self.reset()

    #: after a switch, the grid search is repeated every this many observations (a guard
    #: against a local minimum; on the 300 test reaches it never changed a prediction)
    REGRID_EVERY = 10
    #: refinement iterations per observation after a switch (more right after a grid search)
    REFINE_ITERATIONS = 2
    #: grid steps (s) of the onset and of the duration of the second movement: the
    #: refinement leaves the grid, and 0.04 / 0.05 s gave the same errors as these, at 4 x the cost
    GRID_ONSET_STEP = 0.08
    GRID_DUR2_STEP = 0.1

    def reset(self) -> None:
        """Forget the observations."""
        n = len(self.durations)
        self._n = 0
        self._t_last = 0.0
        self._p0 = np.zeros(3)
        self._h = 0.0  # height of the panel plane above p0 along the normal (m, negative)
        self._y_last = np.zeros(3)
        # sufficient statistics of the least-squares fits, one row per candidate duration D,
        # with y_i = frame (p_i - p_0) and s_i = min_jerk(t_i / D): n, sum_i s_i, sum_i s_i^2,
        # sum_i y_i and sum_i s_i y_i
        self._s1 = np.zeros(n)
        self._ss = np.zeros(n)
        self._sy = np.zeros(3)
        self._sr = np.zeros((n, 3))
        self._inv_d = 1.0 / self.durations
        self._prior_term = self._prior_weight * (self.durations - self.prior_duration) ** 2
        # raw history (for the two-movement fit after a switch), panel frame relative to p0
        self._hist_t = np.empty(512)
        self._hist_p = np.empty((512, 3))
        self._outliers = 0
        # (duration, start, displacement) of the last consistent single fit (s, m, m; panel frame)
        self._first: tuple[float, np.ndarray, np.ndarray] | None = None
        self._theta: np.ndarray | None = None  # (t1, onset, dur2) of the two-movement fit (s)
        self._since_grid = 0
        #: time (s) at which a target switch was detected, None before
        self.switched_at: float | None = None
        self._prediction: tuple[np.ndarray, float] = (self.panel.center.copy(), self.prior_duration)

    def observe(self, t: float, p: np.ndarray) -> None:
        """Add an observed hand position p (m) at time t (s since the reach began).

        O(candidates) per observation; after a switch the refinement costs O(observations)
        and a grid search every ``REGRID_EVERY`` observations O(grid x observations):
        measured after a switch, about 0.3 ms median and 1.5 ms p99 (the former grid
        search at every observation: 1.1 and 1.9 ms on the same machine).
        """
        p = np.asarray(p, dtype=float)
        if self._n == 0:
            self._p0 = p.copy()
            self._h = float(self.panel.normal @ (self.panel.center - self._p0))
        y = self._frame @ (p - self._p0)
        u = np.minimum(float(t) * self._inv_d, 1.0)  # t >= 0
        s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)  # min_jerk(u), inlined (hot path)
        self._s1 += s
        self._ss += s * s
        self._sy += y
        self._sr += s[:, None] * y
        self._y_last = y
        self._t_last = float(t)
        if self._n == len(self._hist_t):
            self._hist_t = np.concatenate([self._hist_t, np.empty_like(self._hist_t)])
            self._hist_p = np.concatenate([self._hist_p, np.empty_like(self._hist_p)])
        self._hist_t[self._n], self._hist_p[self._n] = t, y
        self._n += 1
        self._prediction = self._update()

    def predict(self) -> tuple[np.ndarray, float]:
        """Predicted contact point (m, on the panel) and contact time (s since the reach began).

        The most probable duration D among the candidates (least squares plus the
        Gaussian prior) and, for it, the least-squares start and end point; after a
        detected target switch, the two-movement fit. Computed when an observation arrives.
        """
        pc, tc = self._prediction
        return pc.copy(), tc

    def _update(self) -> tuple[np.ndarray, float]:
        """The prediction after a new observation (and the switch detection)."""
        if self._n < 3 or math.hypot(*self._y_last) < self.min_travel:
            return self.panel.center.copy(), max(self.prior_duration, self._t_last + 0.1 * self.time_scale)
        if self.switched_at is not None:
            return self._predict_two()
        dur, start, d = self._single()
        # does the newest observation still follow the last consistent fit (an innovation test:
        # the current fit bends towards the new data and would hide a switch)?
        ref_dur, ref_start, ref_d = self._first if self._first is not None else (dur, start, d)
        miss = self._y_last - ref_start - ref_d * _min_jerk_scalar(self._t_last / ref_dur)
        if self._t_last >= self._watch_from and math.hypot(*miss) > self.switch_threshold:
            self._outliers += 1
            if self._outliers >= self.switch_count and self._first is not None:
                self.switched_at = self._t_last
                return self._predict_two()
        else:
            self._outliers = 0
            self._first = (dur, start, d)
        return self._to_panel(start + d), float(max(dur, self._t_last))

    def _single(self) -> tuple[float, np.ndarray, np.ndarray]:
        """MAP single movement ``y(t) = start + d min_jerk(t / D)`` from the statistics.

        In the panel plane the start and displacement are a 2-parameter linear least
        squares per candidate D; along the normal the end lies on the panel
        (``start_n + d_n = h``), leaving d_n alone. Returns (D (s), start (m), d (m)),
        panel frame relative to the first observation.
        """
        # Measured (300 reaches, difficulty 1, error 0.5 s before contact, median / p90):
        # anchoring the fit at the first observation gave 2.5 / 6.3 mm, a free start
        # 1.4 / 3.8 mm, plus the panel-plane end 1.4 / 3.4 mm (and a contact-time error
        # 0.3 s before contact, difficulty 2, of 3 / 26 ms instead of 13 / 38 ms).
        n, s1, ss, sy, sr, h = float(self._n), self._s1, self._ss, self._sy, self._sr, self._h
        det = np.maximum(n * ss - s1 * s1, 1e-12)
        sri, syi = sr[:, :2], sy[:2]
        num = sr[:, 2] - h * s1 - sy[2] + n * h  # normal, y_n - h = d_n (s - 1): sum (s - 1)(y_n - h)
        den = np.maximum(ss - 2.0 * s1 + n, 1e-12)  # sum (s - 1)^2
        # residual minus the common sum |y|^2 (with y_n - h): minus the fitted part, the in-plane
        # one (ss |sy|^2 - 2 s1 sr.sy + n |sr|^2) / det
        fitted = (ss * float(syi @ syi) - 2.0 * s1 * (sri @ syi) + n * np.einsum("dk,dk->d", sri, sri)) / det
        k = int(np.argmin(self._prior_term - fitted - num * num / den))
        a, b, c = float(ss[k]), float(s1[k]), float(det[k])
        start = (a * syi - b * sri[k]) / c
        disp = (n * sri[k] - b * syi) / c
        dn = float(num[k] / den[k])
        return float(self.durations[k]), np.array([start[0], start[1], h - dn]), np.array([disp[0], disp[1], dn])

    def _predict_two(self) -> tuple[np.ndarray, float]:
        """Fit of two superposed minimum-jerk movements after a switch."""
        # Measured (300 reaches, difficulty 2, share whose error stays below 5 mm from 0.3 s
        # before contact on): 0.51 with the grid alone (first duration frozen, first
        # observation as the start), 0.62 with a free start, 0.84 with the continuous
        # refinement, 0.88 with both, 0.89 with the panel-plane constraint. Refining from
        # the true parameters instead never found a cost lower by more than noise^2 (in 4470
        # late fits) and moved the share by one reach: what is left is the information in
        # the data, not the search.
        n = self._n
        t, y = self._hist_t[:n], self._hist_p[:n]
        mean = y[:, :2].mean(axis=0)
        yc, z = y[:, :2] - mean, y[:, 2] - self._h
        data = (t, yc, z, float(np.vdot(yc, yc)), float(z @ z))
        best = None if self._theta is None else self._refine(data, self._theta, self.REFINE_ITERATIONS)
        if best is None or self._since_grid + 1 >= self.REGRID_EVERY:
            self._since_grid = 0
            fit = self._refine(data, self._grid(t, yc), 4 * self.REFINE_ITERATIONS)
            if best is None or fit[1] < best[1]:
                best = fit
        else:
            self._since_grid += 1
        theta, _, (d1, d2, _, m1, m2) = best
        self._theta = theta
        end = mean + (1.0 - m1) * d1 + (1.0 - m2) * d2  # start + d1 + d2, in the plane
        tc = max(float(theta[0]), float(theta[1] + theta[2]), self._t_last)
        return self._to_panel(np.array([end[0], end[1], self._h])), tc

    def _grid(self, t: np.ndarray, yc: np.ndarray) -> np.ndarray:
        """Grid search of (onset, dur2), t1 frozen at the last consistent fit.

        Only the centred in-plane data yc (n, 2) enter: along the normal the fit does not
        depend on them. Returns theta = (t1, onset, dur2) (s).
        """
        t1 = self._first[0]
        onsets = np.arange(max(self.switched_at - self._onset_window, 0.0), self.switched_at - 0.02, self._onset_step)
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
        # prior: the correction takes about the time the first movement had left
        resid += self._prior_weight * (dur2 - np.maximum(t1 - onset, self._min_dur2)) ** 2
        k = int(np.argmin(resid))
        return np.array([t1, onset[k], dur2[k]])

    def _refine(self, data: tuple, theta: np.ndarray, iterations: int) -> tuple[np.ndarray, float, tuple]:
        """Levenberg-Marquardt on theta = (t1, onset, dur2) (s) by variable projection.

        For given theta the in-plane start and displacements (basis 1, s1, s2) and the
        normal displacement d1_n (basis s1 - 1: the end on the panel) are linear least
        squares (:meth:`_evaluate`); the Jacobian of the projected residual is Kaufman's
        approximation. The posterior adds the duration prior on t1 and the dur2 prior of
        :meth:`_grid`. Returns (theta, cost (m^2), the linear part of :meth:`_evaluate`).
        """
        t, yc, z = data[0], data[1], data[2]
        cost, fit, parts = self._evaluate(data, theta)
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
                cand[1] = min(max(cand[1], 0.0), self._t_last)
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
        s1, r1 = _min_jerk_and_rate(t / t1)
        s2, r2 = _min_jerk_and_rate((t - onset) / dur2)
        m1, m2 = float(s1.mean()), float(s2.mean())
        c1, c2 = s1 - m1, s2 - m2
        a, b, c = float(c1 @ c1), float(c1 @ c2), float(c2 @ c2)
        det = max(a * c - b * b, 1e-15)
        y1, y2 = c1 @ yc, c2 @ yc
        d1, d2 = (c * y1 - b * y2) / det, (a * y2 - b * y1) / det
        q = s1 - 1.0
        qz = float(q @ z)
        dn = qz / max(float(q @ q), 1e-12)
        prior = self._prior_weight * ((t1 - self.prior_duration) ** 2 + (dur2 - max(t1 - onset, self._min_dur2)) ** 2)
        cost = yy - float(d1 @ y1 + d2 @ y2) + zz - qz * dn + prior
        return cost, (d1, d2, dn, m1, m2), (s1, r1, r2, c1, c2, a, b, c, det)

    def _to_panel(self, y: np.ndarray) -> np.ndarray:
        """A panel-frame point y (relative to the first observation) as a point of the panel
        rectangle (m)."""
        return self._project(self._p0 + y @ self._frame)

    def _project(self, p: np.ndarray) -> np.ndarray:
        """The point of the panel rectangle nearest to p (m), in scalar math (hot path)."""
        panel = self.panel
        rel = p - panel.center
        u = min(max(float(rel @ panel.u_axis), -panel.half_width), panel.half_width)
        v = min(max(float(rel @ panel.v_axis), -panel.half_height), panel.half_height)
        return panel.center + u * panel.u_axis + v * panel.v_axis


class ReachBatch:
    """Several reaches as arrays, for :meth:`position` of all of them at once.

    Minimum-jerk reaches (:class:`Reach`) are evaluated as arrays; any other reach (a
    ``hfm_env.hands`` part's: human-like, replayed) by its own ``position``.

    Parameters
    ----------
    reaches : list of Reach (or any object with ``start`` and ``position(t)``)
    """

    def __init__(self, reaches: list) -> None:
        self.start = np.array([r.start for r in reaches])
        self.target = np.array([r.target if isinstance(r, Reach) else r.start for r in reaches])
        self.duration = np.array([r.duration if isinstance(r, Reach) else 1.0 for r in reaches])
        self._switched = [(i, r) for i, r in enumerate(reaches) if isinstance(r, Reach) and r.new_target is not None]
        self._other = [(i, r) for i, r in enumerate(reaches) if not isinstance(r, Reach)]

    def set(self, i: int, reach) -> None:
        """Replace reach ``i``."""
        self._switched = [(k, r) for k, r in self._switched if k != i]
        self._other = [(k, r) for k, r in self._other if k != i]
        if not isinstance(reach, Reach):  # evaluated by its own position(t); the arrays hold a still hand
            self.start[i], self.target[i], self.duration[i] = reach.start, reach.start, 1.0
            self._other.append((i, reach))
            return
        self.start[i], self.target[i], self.duration[i] = reach.start, reach.target, reach.duration
        if reach.new_target is not None:
            self._switched.append((i, reach))

    def position(self, t: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Hand positions (m) of the reaches ``rows`` (default: all) at their times ``t`` (s), (R, 3)."""
        sel = slice(None) if rows is None or len(rows) == len(self.duration) else rows
        start, target = self.start[sel], self.target[sel]
        p = start + (target - start) * min_jerk(t / self.duration[sel])[:, None]
        slot = np.full(len(self.duration), -1)  # reach -> its row of p (-1: not asked for)
        slot[sel] = np.arange(len(p))
        for i, r in self._switched:
            k = int(slot[i])
            if k >= 0:
                p[k] += (r.new_target - r.target) * _min_jerk_scalar((float(t[k]) - r.switch_time) / r.switch_duration)
        for i, r in self._other:
            k = int(slot[i])
            if k >= 0:
                p[k] = r.position(float(t[k]))
        return p


class TrackerBatch:
    """N :class:`Tracker` s observing N reaches, one observation each at a time, vectorised over N.

    The single-movement fit (the sufficient statistics, the MAP duration, the start and end)
    and the switch test run for all N reaches in one pass of array operations; a reach whose
    switch has been detected hands over to its own :class:`Tracker` (``trackers[i]``), which
    then fits the two movements as a lone tracker does. Predictions equal those of N separate
    trackers fed the same observations (tested to 1e-9).

    Parameters
    ----------
    trackers : list of Tracker
        One per reach, all with the same settings (panel, durations, noise, time scale, ...);
        they hold each reach's two-movement fit after its switch.
    """

    def __init__(self, trackers: list[Tracker]) -> None:
        self.trackers = trackers
        first = trackers[0]
        self._t0 = first
        self.size = len(trackers)
        self._frame = first._frame
        panel = first.panel
        self._center, self._u, self._v = panel.center, panel.u_axis, panel.v_axis
        self._half = np.array([panel.half_width, panel.half_height])
        self.reset()

    def reset(self, rows: np.ndarray | None = None) -> None:
        """Forget the observations of ``rows`` (default: all), and reset their trackers."""
        n, d = self.size, len(self._t0.durations)
        if rows is None:
            self._n = np.zeros(n, dtype=int)
            self._t_last = np.zeros(n)
            self._p0 = np.zeros((n, 3))
            self._h = np.zeros(n)
            self._y_last = np.zeros((n, 3))
            self._s1, self._ss = np.zeros((n, d)), np.zeros((n, d))
            self._sy, self._sr = np.zeros((n, 3)), np.zeros((n, d, 3))
            self._hist_t, self._hist_p = np.empty((n, 512)), np.empty((n, 512, 3))
            self._outliers = np.zeros(n, dtype=int)
            self._has_first = np.zeros(n, dtype=bool)
            self._first_dur, self._first_start, self._first_d = np.ones(n), np.zeros((n, 3)), np.zeros((n, 3))
            self._switched = np.zeros(n, dtype=bool)
            self.pc, self.tc = np.tile(self._center, (n, 1)), np.full(n, self._t0.prior_duration)
            rows = np.arange(n)
        for arr in (self._n, self._t_last, self._p0, self._h, self._y_last, self._s1, self._ss, self._sy, self._sr):
            arr[rows] = 0
        self._outliers[rows], self._has_first[rows], self._switched[rows] = 0, False, False
        self.pc[rows], self.tc[rows] = self._center, self._t0.prior_duration
        for i in np.atleast_1d(rows):
            self.trackers[i].reset()

    def observe(self, t: np.ndarray, p: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Add one observed hand position per reach: p (m), (R, 3), at times t (s since each reach began), (R,).

        ``rows`` (default: all N, in order) names the reaches observed. The predictions are then
        in ``pc`` (m, on the panel, (N, 3)) and ``tc`` (s, (N,)).
        """
        t0 = self._t0
        rows = np.arange(self.size) if rows is None else np.asarray(rows)
        sel = slice(None) if len(rows) == self.size else rows  # all reaches: views, not copies
        t, p = np.asarray(t, dtype=float), np.asarray(p, dtype=float)
        n = self._n[rows]
        new = rows[n == 0]
        if len(new):
            self._p0[new] = p[n == 0]
            self._h[new] = (self._center - self._p0[new]) @ t0.panel.normal
        y = (p - self._p0[sel]) @ self._frame.T
        u = np.minimum(t[:, None] * t0._inv_d, 1.0)
        s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)  # min_jerk(u), as Tracker.observe
        self._s1[sel] += s
        self._ss[sel] += s * s
        self._sy[sel] += y
        self._sr[sel] += s[:, :, None] * y[:, None, :]
        self._y_last[sel], self._t_last[sel] = y, t
        if n.max() == self._hist_t.shape[1]:
            self._hist_t = np.concatenate([self._hist_t, np.empty_like(self._hist_t)], axis=1)
            self._hist_p = np.concatenate([self._hist_p, np.empty_like(self._hist_p)], axis=1)
            for i in np.flatnonzero(self._switched):
                self._hand_over(i)  # the new history arrays
        self._hist_t[rows, n], self._hist_p[rows, n] = t, y
        self._n[rows] += 1
        self._update(rows)

    def _update(self, rows: np.ndarray) -> None:
        """Tracker._update for the reaches ``rows``: the prior, the single fit and switch test, or the two fits."""
        t0 = self._t0
        prior = (self._n[rows] < 3) | (np.hypot.reduce(self._y_last[rows], axis=1) < t0.min_travel)
        switched = self._switched[rows]
        if prior.any():
            r = rows[prior]
            self.pc[r] = self._center
            self.tc[r] = np.maximum(t0.prior_duration, self._t_last[r] + 0.1 * t0.time_scale)
        single = rows[~prior & ~switched]
        if len(single):
            self._single_rows(single)  # fits the rows whose switch it detects now, too
        for i in rows[~prior & switched]:
            self._two(i)

    def _single_rows(self, rows: np.ndarray) -> None:
        t0 = self._t0
        dur, start, disp = self.single(rows)
        has = self._has_first[rows]
        ref_dur = np.where(has, self._first_dur[rows], dur)
        ref_start = np.where(has[:, None], self._first_start[rows], start)
        ref_d = np.where(has[:, None], self._first_d[rows], disp)
        t_last, y_last = self._t_last[rows], self._y_last[rows]
        miss = y_last - ref_start - ref_d * min_jerk(t_last / ref_dur)[:, None]
        out = (t_last >= t0._watch_from) & (np.hypot.reduce(miss, axis=1) > t0.switch_threshold)
        self._outliers[rows] = np.where(out, self._outliers[rows] + 1, 0)
        keep = rows[~out]
        self._first_dur[keep], self._first_start[keep], self._first_d[keep] = dur[~out], start[~out], disp[~out]
        self._has_first[keep] = True
        switch = out & (self._outliers[rows] >= t0.switch_count) & has
        self.pc[rows] = self._to_panel(rows, start + disp)
        self.tc[rows] = np.maximum(dur, t_last)
        for i in rows[switch]:
            self._switched[i] = True
            self._hand_over(i)
            self.trackers[i].switched_at = float(self._t_last[i])
            self._two(i)

    def single(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`Tracker._single` of ``rows``: MAP duration (s, (R,)), start and displacement (m, (R, 3))."""
        t0 = self._t0
        sel = slice(None) if len(rows) == self.size else rows  # all reaches: views, not copies
        n = self._n[sel].astype(float)[:, None]
        s1, ss, sy, sr, h = self._s1[sel], self._ss[sel], self._sy[sel], self._sr[sel], self._h[sel]
        det = np.maximum(n * ss - s1 * s1, 1e-12)
        sri, syi = sr[:, :, :2], sy[:, :2]
        num = sr[:, :, 2] - h[:, None] * s1 - sy[:, 2:3] + n * h[:, None]
        den = np.maximum(ss - 2.0 * s1 + n, 1e-12)
        fitted = (
            ss * np.einsum("rk,rk->r", syi, syi)[:, None]
            - 2.0 * s1 * np.einsum("rdk,rk->rd", sri, syi)
            + n * np.einsum("rdk,rdk->rd", sri, sri)
        ) / det
        k = np.argmin(t0._prior_term - fitted - num * num / den, axis=1)
        r = np.arange(len(rows))
        a, b, c = ss[r, k][:, None], s1[r, k][:, None], det[r, k][:, None]
        start = (a * syi - b * sri[r, k]) / c
        disp = (n * sri[r, k] - b * syi) / c
        dn = num[r, k] / den[r, k]
        start3, disp3 = np.empty((len(rows), 3)), np.empty((len(rows), 3))
        start3[:, :2], start3[:, 2], disp3[:, :2], disp3[:, 2] = start, h - dn, disp, dn
        return t0.durations[k], start3, disp3

    def _to_panel(self, rows: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Panel-frame points y (R, 3) of ``rows`` as points of the panel rectangle (m): Tracker._to_panel."""
        rel = self._p0[rows] + y @ self._frame - self._center
        u = np.clip(rel @ self._u, -self._half[0], self._half[0])
        v = np.clip(rel @ self._v, -self._half[1], self._half[1])
        return self._center + u[:, None] * self._u + v[:, None] * self._v

    def _hand_over(self, i: int) -> None:
        """Give reach ``i``'s state to its own tracker (its history as views of the batch's)."""
        tr = self.trackers[i]
        tr._p0, tr._h = self._p0[i].copy(), float(self._h[i])
        tr._hist_t, tr._hist_p = self._hist_t[i], self._hist_p[i]
        tr._first = (float(self._first_dur[i]), self._first_start[i].copy(), self._first_d[i].copy())

    def _two(self, i: int) -> None:
        tr = self.trackers[i]
        tr._n, tr._t_last, tr._y_last = int(self._n[i]), float(self._t_last[i]), self._y_last[i].copy()
        pc, tc = tr._predict_two()
        self.pc[i], self.tc[i] = pc, tc
