"""The user's hand's minimum-jerk reaches (HFM-v0's default hand).

Reaches follow the minimum-jerk model of Flash and Hogan (1985):
``p(t) = p0 + (pf - p0) s(t / D)``, ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``. A
mid-reach target switch is the superposition of a second minimum-jerk
displacement (Flash and Henis 1991), so the path stays smooth. The tracker that
predicts the contact from the observed hand is :mod:`hfm_env.tracker`.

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


def min_jerk(u: float | np.ndarray) -> float | np.ndarray:
    """Minimum-jerk profile s(u) = 10 u^3 - 15 u^4 + 6 u^5 of u (dimensionless) clipped to [0, 1].

    s(0) = 0, s(1) = 1; a float gives a float (scalar math, the env's hot path), an array an array.
    """
    u = min(max(u, 0.0), 1.0) if isinstance(u, float) else np.minimum(np.maximum(u, 0.0), 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def min_jerk_rate(u: float | np.ndarray) -> float | np.ndarray:
    """ds/du = 30 u^2 (1 - u)^2 of :func:`min_jerk` (dimensionless), zero outside [0, 1]."""
    u = min(max(u, 0.0), 1.0) if isinstance(u, float) else np.minimum(np.maximum(u, 0.0), 1.0)
    return 30.0 * u * u * (1.0 - u) ** 2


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
        if not isinstance(t, float):  # a float: scalar math (the env's hot path)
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


def rest_point(rng: np.random.Generator, panel: PanelArea) -> np.ndarray:
    """A rest point of the hand (m): ``REST_DISTANCE`` in front of the panel, within ``REST_SPREAD`` of its
    centre along each of its axes (three draws of ``rng``: distance, u, v)."""
    return (
        panel.center
        + panel.normal * rng.uniform(*REST_DISTANCE)
        + panel.u_axis * rng.uniform(-REST_SPREAD, REST_SPREAD)
        + panel.v_axis * rng.uniform(-REST_SPREAD, REST_SPREAD)
    )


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
    start = rest_point(rng, panel)
    duration = float(rng.uniform(*DURATION_RANGE))
    if difficulty < 2:
        return start, target, duration, None
    fraction = float(rng.uniform(0.3, 0.55))
    new_target = on_panel()
    return start, target, duration, (fraction, new_target, float(rng.uniform(0.8, 1.2)))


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
                p[k] += (r.new_target - r.target) * min_jerk((float(t[k]) - r.switch_time) / r.switch_duration)
        for i, r in self._other:
            k = int(slot[i])
            if k >= 0:
                p[k] = r.position(float(t[k]))
        return p
