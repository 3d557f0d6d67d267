"""The user's hand: minimum-jerk reaches and a tracker that predicts the contact.

Reaches follow the minimum-jerk model of Flash and Hogan (1985):
``p(t) = p0 + (pf - p0) s(t / D)``, ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``. A
mid-reach target switch is the superposition of a second minimum-jerk
displacement (Flash and Henis 1991), so the path stays smooth.

The tracker sees noisy positions and fits the same model by least squares
(for each candidate duration the end point is linear in the data), giving the
predicted contact point ``pc`` (projected onto the control panel) and time
``tc``. Predictions sharpen as the hand approaches.

Units: m, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hfm_env.model import HFMParams, PanelArea, default_params


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile s(u) for u in [0, 1] (clipped), s(0) = 0, s(1) = 1."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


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
        Candidate total durations (s) of the fit (default 1.2-4.0 s).
    min_travel : float
        Below this observed travel (m) the prior (panel centre, prior duration) is used.
    prior_duration : float
        Prior contact time (s).
    """

    def __init__(
        self,
        panel: PanelArea,
        durations: np.ndarray | None = None,
        min_travel: float = 0.02,
        prior_duration: float = float(np.mean(DURATION_RANGE)),
    ) -> None:
        self.panel = panel
        # candidate durations: the plausible human range around the generator's (a prior the
        # tracker is allowed to know); early fits are otherwise badly short
        self.durations = np.linspace(1.2, 4.0, 57) if durations is None else np.asarray(durations, dtype=float)
        self.min_travel = min_travel
        self.prior_duration = prior_duration
        self.reset()

    def reset(self) -> None:
        """Forget the observations."""
        self._t: list[float] = []
        self._p: list[np.ndarray] = []

    def observe(self, t: float, p: np.ndarray) -> None:
        """Add an observed hand position p (m) at time t (s since the reach began)."""
        self._t.append(float(t))
        self._p.append(np.asarray(p, dtype=float))

    def predict(self) -> tuple[np.ndarray, float]:
        """Predicted contact point (m, on the panel) and contact time (s since the reach began)."""
        if not self._p:
            return self.panel.center.copy(), self.prior_duration
        t = np.asarray(self._t)
        p = np.asarray(self._p)
        p0 = p[0]
        rel = p - p0
        if np.linalg.norm(rel[-1]) < self.min_travel or len(t) < 3:
            return self.panel.center.copy(), max(self.prior_duration, t[-1] + 0.1)
        coarse = self.durations[::4]
        d0, _ = self._fit(t, rel, coarse)
        step = coarse[1] - coarse[0] if len(coarse) > 1 else 0.1
        fine = np.clip(d0 + np.linspace(-step, step, 9), self.durations[0], self.durations[-1])
        dur, disp = self._fit(t, rel, fine)
        return self._project(p0 + disp), float(max(dur, t[-1]))

    @staticmethod
    def _fit(t: np.ndarray, rel: np.ndarray, durations: np.ndarray) -> tuple[float, np.ndarray]:
        """Best duration and its least-squares end displacement among ``durations``."""
        s = min_jerk(t[None, :] / durations[:, None])  # (D, n)
        ss = np.maximum((s * s).sum(axis=1), 1e-12)
        disp = (s @ rel) / ss[:, None]  # (D, 3): best pf - p0 for each duration
        # residual = |rel|^2 - 2 disp . (s rel) + |disp|^2 ss, without forming (D, n, 3)
        resid = -(disp * disp).sum(axis=1) * ss
        k = int(np.argmin(resid))
        return float(durations[k]), disp[k]

    def _project(self, p: np.ndarray) -> np.ndarray:
        u, v, _ = self.panel.coordinates(p)
        u = np.clip(u, -self.panel.half_width, self.panel.half_width)
        v = np.clip(v, -self.panel.half_height, self.panel.half_height)
        return self.panel.point(u, v)
