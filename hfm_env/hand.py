"""The user's hand: minimum-jerk reaches and a tracker that predicts the contact.

Reaches follow the minimum-jerk model of Flash and Hogan (1985):
``p(t) = p0 + (pf - p0) s(t / D)``, ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``. A
mid-reach target switch is the superposition of a second minimum-jerk
displacement (Flash and Henis 1991), so the path stays smooth.

The tracker sees noisy positions and fits the same model by least squares
(for each candidate duration the end point is linear in the data), giving the
predicted contact point ``pc`` (projected onto the control panel) and time
``tc``. Predictions sharpen as the hand approaches. When new observations
leave the last consistent fit (an innovation test), it declares a target
switch and fits two superposed movements instead.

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


#: documented ranges of the reach generator
DURATION_RANGE = (1.8, 2.6)  # s: a deliberate cockpit reach (the arm needs up to ~1.5 s)
REST_DISTANCE = (0.30, 0.40)  # m: rest point in front of the panel, along its normal
REST_SPREAD = 0.10  # m: rest point spread in the panel plane
SWITCH_WATCH_FROM = 0.5  # s: the tracker looks for target switches from then on


def sample_reach(rng: np.random.Generator, difficulty: int = 1, params: HFMParams | None = None) -> Reach:
    """A random reach.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (the env's ``np_random``).
    difficulty : int
        0: the panel centre region, no switch; 1: anywhere on the panel; 2: plus a
        mid-reach target switch.
    params : HFMParams, optional
        Supplies the panel.

    Returns
    -------
    Reach
    """
    if difficulty not in (0, 1, 2):
        raise ValueError(f"difficulty must be one of [0, 1, 2]; got {difficulty!r}")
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
        return Reach(start, target, duration)
    t_switch = float(rng.uniform(0.3, 0.55) * duration)
    return Reach(start, target, duration, t_switch, on_panel(), float(rng.uniform(0.8, 1.2) * (duration - t_switch)))


class Tracker:
    """Least-squares minimum-jerk fit of the observed reach: predicts (pc, tc).

    Parameters
    ----------
    panel : PanelArea
        Predictions are projected onto this rectangle.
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
        ``max(0.01, 5 noise)`` (false switches in 100 plain reaches: 0 at 2 and 3 mm of
        noise, 5 at 4 mm). From then on the tracker
        fits the superposition of two minimum-jerk movements (Flash and Henis 1991):
        the first with its duration frozen at the last consistent fit, the second with
        its onset and duration searched on grids; both displacements by least squares.
    switch_count : int
        Consecutive outlying observations that declare a switch. Switches are looked for
        from ``SWITCH_WATCH_FROM`` s on: before, the fit leans on the duration prior and
        its extrapolation is too loose for the test.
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
    ) -> None:
        self.panel = panel
        # candidate durations: the plausible human range around the generator's, every 0.05 s
        self.durations = np.linspace(1.2, 4.0, 57) if durations is None else np.asarray(durations, dtype=float)
        self.min_travel = min_travel
        self.prior_duration = prior_duration
        # residual units (m^2) per unit of squared prior deviation (s^2)
        self._prior_weight = max(noise, 1e-4) ** 2 / prior_std**2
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
        # grid of the second movement's duration (s): the generator's corrections last up to
        # 1.2 x 0.7 x 2.6 = 2.2 s
        self._t2_grid = np.linspace(0.4, 2.4, 41)
        self.reset()

    def reset(self) -> None:
        """Forget the observations."""
        n = len(self.durations)
        self._n = 0
        self._t_last = 0.0
        self._p0 = np.zeros(3)
        self._rel_last = np.zeros(3)
        # sufficient statistics of the least-squares fit, one row per candidate duration D:
        # sum_i s_i^2 and sum_i s_i (p_i - p_0), with s_i = min_jerk(t_i / D)
        self._ss = np.zeros(n)
        self._sr = np.zeros((n, 3))
        self._inv_d = 1.0 / self.durations
        self._prior_term = self._prior_weight * (self.durations - self.prior_duration) ** 2
        # raw history (for the two-movement fit after a switch)
        self._hist_t = np.empty(512)
        self._hist_p = np.empty((512, 3))
        self._outliers = 0
        self._first: tuple[float, np.ndarray] | None = None  # (duration, displacement) before a switch
        #: time (s) at which a target switch was detected, None before
        self.switched_at: float | None = None
        self._prediction: tuple[np.ndarray, float] = (self.panel.center.copy(), self.prior_duration)

    def observe(self, t: float, p: np.ndarray) -> None:
        """Add an observed hand position p (m) at time t (s since the reach began).

        O(candidates) per observation; after a switch the two-movement fit costs
        O(grid x observations) (about 0.04 ms median, 1 ms p99).
        """
        p = np.asarray(p, dtype=float)
        if self._n == 0:
            self._p0 = p.copy()
        rel = p - self._p0
        u = np.minimum(float(t) * self._inv_d, 1.0)  # t >= 0
        s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)  # min_jerk(u), inlined (hot path)
        self._ss += s * s
        self._sr += s[:, None] * rel
        self._rel_last = rel
        self._t_last = float(t)
        if self._n == len(self._hist_t):
            self._hist_t = np.concatenate([self._hist_t, np.empty_like(self._hist_t)])
            self._hist_p = np.concatenate([self._hist_p, np.empty_like(self._hist_p)])
        self._hist_t[self._n], self._hist_p[self._n] = t, rel
        self._n += 1
        self._prediction = self._update()

    def predict(self) -> tuple[np.ndarray, float]:
        """Predicted contact point (m, on the panel) and contact time (s since the reach began).

        The most probable duration D among the candidates (least squares plus the
        Gaussian prior) and, for it, the least-squares end point; after a detected
        target switch, the two-movement fit. Computed when an observation arrives.
        """
        pc, tc = self._prediction
        return pc.copy(), tc

    def _update(self) -> tuple[np.ndarray, float]:
        """The prediction after a new observation (and the switch detection)."""
        if self._n < 3 or math.hypot(*self._rel_last) < self.min_travel:
            return self.panel.center.copy(), max(self.prior_duration, self._t_last + 0.1)
        if self.switched_at is not None:
            return self._predict_two()
        ss = np.maximum(self._ss, 1e-12)
        disp = self._sr / ss[:, None]  # (D, 3): best pf - p0 for each duration
        # residual = |rel|^2 - 2 disp . (s rel) + |disp|^2 ss, the first term common to all D
        resid = self._prior_term - (disp * disp).sum(axis=1) * ss
        k = int(np.argmin(resid))
        dur, d = float(self.durations[k]), disp[k]
        # does the newest observation still follow the last consistent fit (an innovation test:
        # the current fit bends towards the new data and would hide a switch)?
        ref_dur, ref_d = self._first if self._first is not None else (dur, d)
        miss = self._rel_last - ref_d * _min_jerk_scalar(self._t_last / ref_dur)
        if self._t_last >= SWITCH_WATCH_FROM and math.hypot(*miss) > self.switch_threshold:
            self._outliers += 1
            if self._outliers >= self.switch_count and self._first is not None:
                self.switched_at = self._t_last
                return self._predict_two()
        else:
            self._outliers = 0
            self._first = (dur, d.copy())
        return self._project(self._p0 + d), float(max(dur, self._t_last))

    def _predict_two(self) -> tuple[np.ndarray, float]:
        """Fit of two superposed minimum-jerk movements after a switch."""
        t1, _ = self._first
        n = self._n
        t, rel = self._hist_t[:n], self._hist_p[:n]
        onsets = np.arange(max(self.switched_at - 0.8, 0.0), self.switched_at - 0.02, 0.04)
        t2 = self._t2_grid
        onset, dur2 = np.repeat(onsets, len(t2)), np.tile(t2, len(onsets))  # (G,)
        s1 = min_jerk(t / t1)  # (n,)
        s2 = min_jerk((t[None, :] - onset[:, None]) / dur2[:, None])  # (G, n), 0 before the onset
        a = float(s1 @ s1)
        b, c = s2 @ s1, np.einsum("gn,gn->g", s2, s2)
        y1, y2 = s1 @ rel, s2 @ rel  # (3,), (G, 3)
        det = np.maximum(a * c - b * b, 1e-12)
        d1 = (c[:, None] * y1 - b[:, None] * y2) / det[:, None]
        d2 = (a * y2 - b[:, None] * y1) / det[:, None]
        resid = -(d1 @ y1 + (d2 * y2).sum(axis=1))  # residual minus the common |rel|^2
        # prior: the correction takes about the time the first movement had left
        resid += self._prior_weight * (dur2 - np.maximum(t1 - onset, 0.4)) ** 2
        k = int(np.argmin(resid))
        tc = max(t1, float(onset[k] + dur2[k]), self._t_last)
        return self._project(self._p0 + d1[k] + d2[k]), tc

    def _project(self, p: np.ndarray) -> np.ndarray:
        """The point of the panel rectangle nearest to p (m), in scalar math (hot path)."""
        panel = self.panel
        rel = p - panel.center
        u = min(max(float(rel @ panel.u_axis), -panel.half_width), panel.half_width)
        v = min(max(float(rel @ panel.v_axis), -panel.half_height), panel.half_height)
        return panel.center + u * panel.u_axis + v * panel.v_axis
