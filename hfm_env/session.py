"""Cockpit sessions: a checklist of reaches to buttons, each after an idle pause.

A session is K reaches (default 8) to buttons of a layout (uniform, never the same button twice
in a row). Reach k's hand, on the session's clock (s since the session began):

* presses the previous button for ``press`` s after its contact (k > 1), then retracts to a
  rest point over ``retract`` s (minimum jerk); from then on (the reach's *phase start*) it rests;
* after an idle pause (uniform in ``pause``, s) the reach's own clock starts (its t = 0): the
  human-like reach (:func:`hfm_env.human.human_reach`) from the rest point to the button, its
  reaction time first;
* with probability ``switch_share`` it switches target at a random point of its primary stroke
  (30-55 %, as HFM-v0's difficulty 2-3) to another button.

Rest points are drawn as HFM-v0's (0.3-0.4 m in front of the panel, within 0.1 m of its centre
across). With ``cue_lead`` (s), the application announces the button that long before the hand
starts to move (its movement onset), but never before the previous reach's contact.

Units: m, s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hfm_env.buttons import ButtonLayout
from hfm_env.human import HumanHandParams, human_reach
from hfm_env.model import PanelArea
from hfm_env.reach import min_jerk, min_jerk_rate, rest_point
from hfm_env.replay import Recording, fit_reach, world_reach


@dataclass(frozen=True)
class SessionSettings:
    """A session's shape: reaches, pause range (s), press and retract times (s), switches, cue lead (s)."""

    reaches: int = 8
    pause: tuple[float, float] = (0.5, 2.0)
    press: float = 0.2
    retract: float = 0.5
    switch_share: float = 0.0
    cue_lead: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.reaches, (int, np.integer)) and self.reaches >= 1):
            raise ValueError(f"session_reaches must be an integer in [1, inf); got {self.reaches!r}")
        lo, hi = self.pause
        if not 0.0 <= lo <= hi:
            raise ValueError(f"pause must be a range (lo, hi) with 0 <= lo <= hi (s); got {self.pause!r}")
        if not 0.0 <= self.switch_share <= 1.0:
            raise ValueError(f"switch_share must be in [0, 1]; got {self.switch_share!r}")
        if self.cue_lead is not None and not 0.0 <= self.cue_lead <= 10.0:
            raise ValueError(f"cue_lead must be None or in [0, 10] s; got {self.cue_lead!r}")


@dataclass(frozen=True)
class SessionReach:
    """Reach k of a session on the session's clock (a ``hfm_env.hands.ReachLike``).

    Attributes
    ----------
    reach : HumanReach or hfm_env.replay.SampledReach
        The reach on its own clock (t = 0 at ``begin``).
    button : int
        The button it ends on (after a switch: the new one).
    first_button : int
        The button it aims at first (``button`` unless it switches).
    begin : float
        Session time of the reach's t = 0 (s).
    phase_start : float
        Session time from which the hand rests at the reach's start (s): the predictors restart.
    previous : numpy.ndarray or None
        The previous button (m), where the hand presses until ``phase_start - retract``.
    retract_start : float
        Session time the retract from ``previous`` begins (s).
    announced : float
        Session time of the application's announcement of ``first_button`` (s); inf: none.
    """

    reach: Any
    button: int
    first_button: int
    begin: float
    phase_start: float
    previous: np.ndarray | None
    retract_start: float
    announced: float = float("inf")

    @property
    def start(self) -> np.ndarray:
        """The rest point (m)."""
        return self.reach.start

    @property
    def contact_point(self) -> np.ndarray:
        """Where the hand touches the panel (m)."""
        return self.reach.contact_point

    @property
    def contact_time(self) -> float:
        """When, on the session's clock (s)."""
        return self.begin + self.reach.contact_time

    @property
    def onset(self) -> float:
        """The movement's onset on the session's clock (s)."""
        return self.begin + self.reach.onset

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Hand position(s) (m) at session time(s) t (s)."""
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        p = self.reach.position(np.maximum(tt - self.begin, 0.0)).reshape(-1, 3)
        if self.previous is not None:
            span = self.phase_start - self.retract_start
            u = np.clip((tt - self.retract_start) / span, 0.0, 1.0)
            back = self.previous + (self.reach.start - self.previous) * min_jerk(u)[:, None]
            p = np.where((tt < self.phase_start)[:, None], back, p)
        return p[0] if scalar else p.reshape((*np.shape(t), 3))

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Hand velocity (m/s) at session time(s) t (s)."""
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        v = np.where((tt >= self.begin)[:, None], self.reach.velocity(tt - self.begin).reshape(-1, 3), 0.0)
        if self.previous is not None:
            span = self.phase_start - self.retract_start
            u = (tt - self.retract_start) / span
            inside = (u > 0.0) & (u < 1.0)
            back = (self.reach.start - self.previous) * (min_jerk_rate(np.clip(u, 0.0, 1.0)) / span)[:, None]
            v = np.where(inside[:, None], back, np.where((tt < self.phase_start)[:, None], 0.0, v))
        return v[0] if scalar else v.reshape((*np.shape(t), 3))


#: the announced button's prior probability (the rest shared by the others: an announcement may be wrong)
CUE_PROBABILITY = 0.95


def cue_prior(n: int, button: int) -> np.ndarray:
    """The prior (n,) over ``n`` buttons after the application announces ``button``."""
    prior = np.full(n, (1.0 - CUE_PROBABILITY) / max(n - 1, 1))
    prior[button] = CUE_PROBABILITY if n > 1 else 1.0
    return prior


def _other(rng: np.random.Generator, n: int, not_this: int) -> int:
    """A uniform index in [0, n) other than ``not_this`` (any when n == 1)."""
    if n == 1:
        return 0
    k = int(rng.integers(n - 1))
    return k + (k >= not_this)


def human_reaches(hand: HumanHandParams | None = None) -> Any:
    """The human-like model as a session's reach source (:func:`draw_session`'s ``source``)."""

    def source(rng: np.random.Generator, rest: np.ndarray, first: int, final: int, layout: ButtonLayout, switch: Any):
        target = layout.positions[first]
        return human_reach(rng, rest, target, hand, switch), first, final

    return source


def replayed_reaches(recordings: list[Recording], frame: str, panel: PanelArea, path: str = "") -> Any:
    """A reach file's reaches, in file order, as a session's reach source: each reach's ``button`` column
    names its button; ``frame="fit"`` maps it onto the drawn rest point and that button, ``"world"`` takes it
    as recorded (its start is then the rest point). The drawn buttons and switches are not used."""
    state = {"next": 0}
    missing = [r.reach for r in recordings if r.button is None]
    if missing:
        raise ValueError(
            f"{path}: the cockpit needs a button column naming each reach's button; reach {missing[0]} has none"
        )

    def source(rng: np.random.Generator, rest: np.ndarray, first: int, final: int, layout: ButtonLayout, switch: Any):
        rec = recordings[state["next"] % len(recordings)]
        state["next"] += 1
        if not 0 <= rec.button < len(layout):
            raise ValueError(
                f"{path}: reach {rec.reach} (line {rec.line}): button {rec.button} is not one of the layout's "
                f"[0, {len(layout) - 1}]"
            )
        if frame == "fit":
            return fit_reach(rec, rest, layout.positions[rec.button]), rec.button, rec.button
        return world_reach(rec, panel, path), rec.button, rec.button

    return source


def draw_session(
    rng: np.random.Generator,
    layout: ButtonLayout,
    panel: PanelArea,
    settings: SessionSettings,
    source: Any = None,
) -> list[SessionReach]:
    """A session's reaches, drawn from ``rng`` (see the module docstring for the timeline); ``source``
    (default :func:`human_reaches`) makes each reach from its rest point and buttons."""
    source = source or human_reaches()
    out: list[SessionReach] = []
    button, contact, previous = -1, 0.0, None
    for k in range(settings.reaches):
        first = int(rng.integers(len(layout))) if k == 0 else _other(rng, len(layout), button)
        rest = rest_point(rng, panel)
        pause = float(rng.uniform(*settings.pause))
        switch = None
        final = first
        if rng.uniform() < settings.switch_share:
            final = _other(rng, len(layout), first)
            switch = (float(rng.uniform(0.3, 0.55)), layout.positions[final], float(rng.uniform(0.8, 1.2)))
        reach, first, final = source(rng, rest, first, final, layout, switch)
        retract_start = contact + settings.press if k else 0.0
        phase = retract_start + settings.retract if k else 0.0
        begin = phase + pause
        announced = float("inf")
        if settings.cue_lead is not None:
            announced = max(begin + reach.onset - settings.cue_lead, contact if k else 0.0)
        out.append(SessionReach(reach, final, first, begin, phase, previous, retract_start, announced))
        button, contact, previous = final, begin + reach.contact_time, layout.positions[final]
    return out
