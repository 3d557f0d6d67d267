"""A stochastic human-like reach: reaction time, an asymmetric primary stroke, a curved path,
and a slow corrective submovement that homes in on the button.

A minimum-jerk reach (:mod:`hfm_env.reach`) is straight, symmetric in time and starts at
t = 0. Recorded human pointing reaches are not: their paths curve, their speed peaks before
mid-movement, they end in a slow homing phase, about one in seven has a second speed peak,
and they start a reaction time after the go signal. This model builds a reach from strokes
(the submovement decomposition of Meyer, Abrams, Kornblum, Wright and Smith 1988, "Optimality
in human motor performance: ideal control of rapid aimed movements", Psychological Review 95,
340-370: a primary movement that falls short and corrective submovements):

``p(t) = p0 + sum_k d_k I(u_k; a_k + 1, b_k + 1) + w 4 s_1 (1 - s_1)``

with ``u_k = (t - t_k) / T_k`` clipped to [0, 1] and ``I`` the regularized incomplete beta
function, so that each stroke's speed is a beta-shaped bell ``u^a (1 - u)^b`` (``a = b = 2``
is exactly the minimum-jerk profile; ``a < b`` peaks before mid-time, as human reaches do).
Stroke 1 (the primary) covers a random share of the distance with a random aiming error.
Stroke 2 (the correction) is the homing phase of the two-component model of aiming (Elliott,
Helsen and Chua 2001, "A century later: Woodworth's (1899) two-component model of
goal-directed aiming", Psychological Bulletin 127, 342-357): it starts early in the primary's
deceleration and brings the hand, slowly, the rest of the way to the button. Its bell is long
and skewed (``b`` = :attr:`HumanHandParams.correction_b` over a few primary durations), so that
its speed decays at a nearly constant relative rate, ``(b / (1 - u) - a / u) / T``, like the
exponential approach of the feedback model of aiming (Crossman and Goodeve 1983, "Feedback
control of hand-movement and Fitts' law", Quarterly Journal of Experimental Psychology 35A,
251-278: the distance left shrinks by a constant fraction per unit time): the hand passes
slowly through 5 % of its peak speed, and its last 10 mm before that end take about the
recorded 0.12 s, whatever the correction's amplitude. (A short, symmetric-tailed correction
ends either on the primary's fast decay or on a bell that is still steep at 5 %, and homes in
too fast.) The finger meets the panel partway through this creep, at the share
:attr:`HumanHandParams.touch` of the correction's time: the correction aims past the button,
the panel stops the hand on it, and the reach ends exactly on the button at about the time a
short correction would end. ``w`` (m) is a bulge
perpendicular to the movement that grows and vanishes with the primary's progress ``s_1``:
the curved path. At difficulties 2-3 a target switch adds a third stroke from the first to
the new target (a superposed movement, as in Flash and Henis 1991).

Timing follows Fitts' law, ``MT = a + b log2(D / W + 1)`` (MacKenzie 1992), with the slope of
MacKenzie, Sellen and Buxton (1991), ``FITTS_B`` = 0.204 s/bit, W = 0.02 m, and the intercept
fitted so that reaches over the recorded data set's median distance (0.65 m) last about its
median (0.94 s, 5 %-to-5 % of peak speed; within 10 %, see below): reaches over HFM-v0's
shorter distances (0.30-0.65 m) are proportionally faster.
Each reach's time is the law's times a person-and-trial factor drawn
from a split log-normal (the recorded spread is skewed to slow reaches). The other constants of
:class:`HumanHandParams` were fitted to the recorded data set's statistics
(:data:`hfm_env.reach_stats.RECORDED`) on the development reaches
(:data:`training.seeds.HAND_DEV_REACHES`): a Nelder-Mead search
(:mod:`training.experiments.hand_calibration`), then by hand where the search stalls on the
discrete statistics (the share with a second speed peak, the homing time); the homing revision
(issue 22: the long correction's start, duration and ``b``, the touch, the visible
submovement's share, primary share and part, and with them ``fitts_a``, ``primary_scale``,
``primary_share`` and ``spread_low``) was tuned by hand on development reaches
1200000-1200299 and checked on 1200000-1200999. On those 1,000 reaches
every statistic lies within 10 % of the recording's: the homing time is 0.112 s against 0.12 s
(it trades against the duration, 1.006 s against 0.94 s: a slower creep through 5 % of the
peak speed lengthens both; the intercept ``fitts_a`` is the compromise). ``hfm bench hand``
prints the model's statistics beside the recording's on test reaches.

Units: m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import beta as beta_fn
from scipy.special import betainc

from hfm_env.model import HFMParams
from hfm_env.reach import BUTTON_WIDTH, FITTS_B, draw_geometry


@dataclass(frozen=True)
class HumanHandParams:
    """The human-like reach model's constants (s, m, dimensionless); sources in the comments."""

    #: reaction time, log-normal: median (s) of the recorded data set, log-sd (an assumption:
    #: simple reaction times of 0.25-0.45 s are typical)
    reaction_median: float = 0.31
    reaction_log_sd: float = 0.15
    #: Fitts' law: the slope of MacKenzie et al. (1991); the intercept (s) calibrated on
    #: development reaches against the recorded median 5 %-to-5 % duration (0.94 s) and the
    #: homing time together (the model's median duration is 1.006 s there, see above)
    fitts_b: float = FITTS_B
    fitts_a: float = -0.11
    width: float = BUTTON_WIDTH
    #: the person-and-trial factor: split log-normal, log-sd below and above the median
    spread_low: float = 0.14
    spread_high: float = 0.16
    #: the primary stroke's duration over the law's 5 %-to-5 % time (a stroke's bell is
    #: longer than its 5 % window), and its beta exponents (peak at a / (a + b) of the stroke)
    primary_scale: float = 0.85
    primary_a: float = 1.4251
    primary_b: float = 3.1263
    #: the primary's share of the distance (it falls short, Meyer et al. 1988): mean, sd
    primary_share: float = 0.85
    primary_share_sd: float = 0.0315
    #: the aiming error perpendicular to the movement, sd over the distance
    aim_sd: float = 0.012
    #: the bulge w over the distance: |N(mean, sd)|, in a random perpendicular direction
    bulge_mean: float = 0.1459
    bulge_sd: float = 0.0517
    #: the correction (the homing phase, Elliott et al. 2001): its start (fraction of the
    #: primary), its duration (over the primary's), its beta exponents; a long, skewed bell whose
    #: speed decays nearly exponentially (Crossman and Goodeve 1983); start, duration and b
    #: calibrated on development reaches against the homing time, the duration and the peak
    #: speed (issue 22); ``a`` from the first calibration (the lower bound of its search)
    correction_start: tuple[float, float] = (0.2, 0.4)
    correction_duration: tuple[float, float] = (2.5, 3.5)
    correction_a: float = 1.0
    correction_b: float = 5.5
    #: the touch: the share of the correction's time at which the finger meets the panel (the
    #: correction aims past the button, so that the hand is still creeping when it touches it
    #: and the panel stops it; 1: the stroke runs out on the button); calibrated on development
    #: reaches against the homing time and the duration (issue 22)
    touch: float = 0.5
    #: the share of reaches with a visible secondary submovement (Meyer et al. 1988: a primary
    #: that falls clearly short, then a distinct corrective movement), its primary's share of
    #: the distance (mean; sd ``primary_share_sd``), the secondary's start (fraction of the
    #: primary) and duration (over the primary's), and its part of the primary's shortfall (the
    #: homing correction brings the rest: it follows a visible submovement too, Elliott et al.
    #: 2001); its bell is the minimum-jerk one; share, primary share and part calibrated on
    #: development reaches against the multi-peak share and the homing time (issue 22)
    visible_share: float = 0.175
    visible_primary_share: float = 0.72
    visible_start: tuple[float, float] = (0.55, 0.8)
    visible_duration: tuple[float, float] = (0.3, 0.45)
    visible_part: float = 0.5

    def duration(self, distance: float) -> float:
        """The law's 5 %-to-5 % movement time (s) over ``distance`` (m), before the spread."""
        return self.fitts_a + self.fitts_b * math.log2(distance / self.width + 1.0)


@dataclass(frozen=True)
class Stroke:
    """One submovement: displacement ``d`` (m) from ``t0`` (s) over ``T`` (s), bell ``u^a (1-u)^b``."""

    t0: float
    T: float
    d: np.ndarray
    a: float
    b: float

    def progress(self, t: np.ndarray) -> np.ndarray:
        u = np.clip((t - self.t0) / self.T, 0.0, 1.0)
        return betainc(self.a + 1.0, self.b + 1.0, u)

    def rate(self, t: np.ndarray) -> np.ndarray:
        """d progress / dt (1/s)."""
        u = (t - self.t0) / self.T
        inside = (u > 0.0) & (u < 1.0)
        uc = np.clip(u, 0.0, 1.0)
        return np.where(inside, uc**self.a * (1.0 - uc) ** self.b, 0.0) / (beta_fn(self.a + 1.0, self.b + 1.0) * self.T)


@dataclass(frozen=True)
class HumanReach:
    """A human-like reach: strokes from ``start`` that end exactly on :attr:`contact_point`.

    Attributes
    ----------
    start : numpy.ndarray
        Rest point (m).
    target : numpy.ndarray
        First target (m).
    strokes : tuple of Stroke
        Primary, correction, the visible secondary submovement if there is one and, after a
        target switch, the switch's stroke.
    bulge : numpy.ndarray
        The path's perpendicular bulge at the primary's mid-progress (m).
    onset : float
        Movement onset, the reaction time after t = 0 (s).
    new_target : numpy.ndarray or None
        The target after a switch (m).
    switch_time : float
        Time of the switch (s), ``inf`` for none.
    touch_time : float or None
        When the finger meets the panel, cutting the correction short (s); None: the end of the
        last stroke.
    """

    start: np.ndarray
    target: np.ndarray
    strokes: tuple[Stroke, ...]
    bulge: np.ndarray
    onset: float
    new_target: np.ndarray | None = None
    switch_time: float = float("inf")
    touch_time: float | None = None

    @property
    def contact_point(self) -> np.ndarray:
        """Where the hand touches the panel (m)."""
        return self.target if self.new_target is None else self.new_target

    @property
    def contact_time(self) -> float:
        """When it touches: :attr:`touch_time`, or the end of the last stroke (s since t = 0)."""
        return max(s.t0 + s.T for s in self.strokes) if self.touch_time is None else self.touch_time

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Hand position at time(s) t (s), shape t.shape + (3,); from the contact on, the contact point."""
        scalar = np.ndim(t) == 0
        tt = np.minimum(np.asarray(t, dtype=float), self.contact_time)[..., None]
        p = self.start + sum(s.d * s.progress(tt) for s in self.strokes)
        s1 = self.strokes[0].progress(tt)
        p = p + self.bulge * 4.0 * s1 * (1.0 - s1)
        return p.reshape(3) if scalar else p

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Hand velocity at time(s) t (m/s); zero from the contact on (the panel stops the hand)."""
        scalar = np.ndim(t) == 0
        tt = np.asarray(t, dtype=float)[..., None]
        v = sum(s.d * s.rate(tt) for s in self.strokes)
        first = self.strokes[0]
        s1 = first.progress(tt)
        v = v + self.bulge * 4.0 * (1.0 - 2.0 * s1) * first.rate(tt)
        v = np.where(tt < self.contact_time, v, 0.0)
        return v.reshape(3) if scalar else v


def _perpendicular(rng: np.random.Generator, axis: np.ndarray) -> np.ndarray:
    """A random unit vector perpendicular to the unit vector ``axis``."""
    v = rng.normal(size=3)
    v -= axis * float(v @ axis)
    return v / np.linalg.norm(v)


def human_reach(
    rng: np.random.Generator,
    start: np.ndarray,
    target: np.ndarray,
    params: HumanHandParams | None = None,
    switch: tuple[float, np.ndarray, float] | None = None,
) -> HumanReach:
    """A random human-like reach from ``start`` to ``target`` (m).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    start, target : numpy.ndarray
        Rest point and button (m), shape (3,).
    params : HumanHandParams, optional
        The model's constants (defaults: the fitted ones).
    switch : tuple, optional
        ``(fraction, new_target, duration_factor)``: a target switch at ``fraction`` of the
        primary stroke, to ``new_target`` (m), the switch's stroke lasting ``duration_factor``
        times the primary's time left.

    Returns
    -------
    HumanReach
    """
    hp = params or HumanHandParams()
    start = np.asarray(start, dtype=float)
    target = np.asarray(target, dtype=float)
    chord = target - start
    dist = float(np.linalg.norm(chord))
    if not dist > 0.0:
        raise ValueError(f"start and target must differ; got distance {dist!r} m")
    axis = chord / dist
    onset = float(hp.reaction_median * math.exp(hp.reaction_log_sd * rng.normal()))
    z = float(rng.normal())
    factor = math.exp((hp.spread_low if z < 0 else hp.spread_high) * z)
    T1 = hp.primary_scale * hp.duration(dist) * factor
    visible = bool(rng.uniform() < hp.visible_share)
    mean_share = hp.visible_primary_share if visible else hp.primary_share
    share = float(np.clip(rng.normal(mean_share, hp.primary_share_sd), 0.5, 1.0))
    aim = _perpendicular(rng, axis) * rng.normal(0.0, hp.aim_sd) * dist
    first_end = start + chord * share + aim
    primary = Stroke(onset, T1, first_end - start, hp.primary_a, hp.primary_b)
    gap = target - first_end
    secondary: tuple[Stroke, ...] = ()
    if visible:
        v0 = onset + float(rng.uniform(*hp.visible_start)) * T1
        secondary = (Stroke(v0, float(rng.uniform(*hp.visible_duration)) * T1, gap * hp.visible_part, 2.0, 2.0),)
        gap = gap * (1.0 - hp.visible_part)
    c0 = onset + float(rng.uniform(*hp.correction_start)) * T1
    T2 = float(rng.uniform(*hp.correction_duration)) * T1
    bulge = _perpendicular(rng, axis) * abs(float(rng.normal(hp.bulge_mean, hp.bulge_sd))) * dist
    end = max(onset + T1, c0 + hp.touch * T2, *(s.t0 + s.T for s in secondary))
    moved, new, ts = (), None, float("inf")
    if switch is not None:
        fraction, new_target, duration_factor = switch
        new = np.asarray(new_target, dtype=float)
        ts = onset + float(fraction) * T1
        moved = (Stroke(ts, float(duration_factor) * (end - ts), new - target, hp.correction_a, hp.correction_b),)
        end = max(end, moved[0].t0 + moved[0].T)
    # the correction, cut short by the touch at ``end``, is then exactly on the button: it aims
    # past it by the share of its displacement left at the touch
    u_touch = min((end - c0) / T2, 1.0)
    reached = float(betainc(hp.correction_a + 1.0, hp.correction_b + 1.0, u_touch))
    correction = Stroke(c0, T2, gap / reached, hp.correction_a, hp.correction_b)
    touch_time = None if u_touch >= 1.0 else end
    return HumanReach(start, target, (primary, correction, *secondary, *moved), bulge, onset, new, ts, touch_time)


def sample_human_reach(
    rng: np.random.Generator,
    difficulty: int = 1,
    params: HFMParams | None = None,
    hand: HumanHandParams | None = None,
) -> HumanReach:
    """A random human-like reach over HFM-v0's geometry.

    The rest point, the target and (at difficulties 2-3) the switch are those of
    :func:`hfm_env.reach.sample_reach` for the same generator state (the same draws, in the same
    order); the timing is the human model's (its Fitts law replaces the difficulty's duration,
    so difficulties 2 and 3 give the same reaches), drawn after them.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (the env's ``np_random``).
    difficulty : int
        0-3, as for :func:`hfm_env.reach.sample_reach`.
    params : HFMParams, optional
        Supplies the panel.
    hand : HumanHandParams, optional
        The model's constants.

    Returns
    -------
    HumanReach
    """
    start, target, _, switch = draw_geometry(rng, difficulty, params)
    return human_reach(rng, start, target, hand, switch)
