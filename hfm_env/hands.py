"""The hand, a part of HFM-v0 that plugs in: who reaches for the button, and how.

``gym.make("hfm_env/HFM-v0", hand=...)`` takes a name of :data:`HANDS` or a :class:`Hand`:

==============  =============================================================================
``"min-jerk"``  the default: minimum-jerk reaches (:func:`hfm_env.reach.sample_reach`), the
                env's difficulties 0-3 as they always were (the same episodes)
``"human"``     the human-like model (:mod:`hfm_env.human`): a reaction time, a curved path,
                an asymmetric speed profile, a homing phase, sometimes a second speed peak
``"replay"``    recorded reaches from a file (:mod:`hfm_env.replay`), ``reaches="FILE"``,
                ``frame="world"`` or ``"fit"``; one reach per episode, in file order
==============  =============================================================================

A hand draws one reach per episode (:meth:`Hand.sample`). A reach has ``start`` (m),
``position(t)`` and ``velocity(t)`` (m, m/s at t s after the episode's start), and
``contact_point`` (m) and ``contact_time`` (s), the truth the env scores against.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hfm_env.human import HumanHandParams, sample_human_reach
from hfm_env.model import HFMParams, default_params
from hfm_env.reach import DIFFICULTIES, draw_geometry, sample_reach
from hfm_env.replay import fit_reach, read_recordings, world_reach

FRAMES = ("world", "fit")


class ReachLike(Protocol):
    """What the env asks of a reach."""

    start: np.ndarray

    @property
    def contact_point(self) -> np.ndarray: ...

    @property
    def contact_time(self) -> float: ...

    def position(self, t: Any) -> np.ndarray: ...

    def velocity(self, t: Any) -> np.ndarray: ...


class Hand(abc.ABC):
    """A source of reaches, one per episode."""

    #: the name ``gym.make(..., hand=name)`` knows it by
    name: str = ""
    #: how the tracker knows the movement's onset (:data:`hfm_env.tracker.ONSETS`): ``"zero"`` when
    #: every reach starts at t = 0 (the task's "go" signal), ``"detect"`` from the observed hand
    onset: str = "detect"

    @abc.abstractmethod
    def sample(self, rng: np.random.Generator, difficulty: int, params: HFMParams) -> ReachLike:
        """The next episode's reach, drawn from ``rng``."""

    def draw(self, env_rng: np.random.Generator, difficulty: int, params: HFMParams) -> ReachLike:
        """The next episode's reach for the env: :meth:`sample` from the hand's own generator.

        The hand's generator is seeded by one draw of the env's (``env_rng``, seeded by
        ``reset(seed=...)``), whatever the hand uses of it: so the env's later draws (the arm's
        start, the observation noise) are the same for every hand but the minimum-jerk one, and a
        replayed reach meets the same arm as the reach it was recorded from.
        """
        return self.sample(np.random.default_rng(int(env_rng.integers(2**63))), difficulty, params)

    def describe(self) -> dict[str, Any]:
        """The hand's settings, for a report."""
        return {"hand": self.name}


class MinJerkHand(Hand):
    """Minimum-jerk reaches (Flash and Hogan 1985), HFM-v0's original hand."""

    name = "min-jerk"
    onset = "zero"

    def sample(self, rng: np.random.Generator, difficulty: int, params: HFMParams) -> ReachLike:
        return sample_reach(rng, difficulty, params)

    def draw(self, env_rng: np.random.Generator, difficulty: int, params: HFMParams) -> ReachLike:
        """HFM-v0's original draw: the reach straight from the env's generator (bit-identical episodes)."""
        return self.sample(env_rng, difficulty, params)


class HumanHand(Hand):
    """The human-like reach model (:mod:`hfm_env.human`), over HFM-v0's geometry of ``difficulty``."""

    name = "human"

    def __init__(self, params: HumanHandParams | None = None) -> None:
        self.params = params or HumanHandParams()

    def sample(self, rng: np.random.Generator, difficulty: int, params: HFMParams) -> ReachLike:
        return sample_human_reach(rng, difficulty, params, self.params)


class ReplayHand(Hand):
    """Recorded reaches from a file (:mod:`hfm_env.replay`), one per episode in file order, then over again.

    The reset seed does not pick the reach (it still seeds the arm's start and the observation
    noise): episode k of the env replays reach k. So, unlike the other hands, two resets with the
    same seed give two reaches (Gymnasium's seeded-reset determinism holds for the arm, not the
    hand); :meth:`rewind` (``env.unwrapped.hand.rewind(k)``) starts the sequence again at reach k.

    Parameters
    ----------
    reaches : str or pathlib.Path
        The reach file (CSV: ``reach,t,x,y,z[,button]``).
    frame : {"world", "fit"}
        ``"world"``: positions in the env's world frame (checked: a start before the panel, an end
        on it). ``"fit"``: each reach mapped onto a rest point and a panel point drawn as HFM-v0 draws
        them (from the reset seed; the reach itself is the file's next one whatever the seed).
    params : HFMParams, optional
        Supplies the panel for the checks of ``"world"``.
    """

    name = "replay"

    def __init__(self, reaches: str | Path, frame: str = "world", params: HFMParams | None = None) -> None:
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {list(FRAMES)}; got {frame!r}")
        self.path, self.frame = Path(reaches), frame
        self.recordings = read_recordings(self.path)
        panel = (params or default_params()).panel
        # world-frame reaches are checked (and built) once, when the file is read
        self._world = [world_reach(r, panel, self.path) for r in self.recordings] if frame == "world" else None
        self._next = 0

    def __len__(self) -> int:
        return len(self.recordings)

    def rewind(self, k: int = 0) -> None:
        """Make reach ``k`` (0-based, in file order) the next episode's."""
        if not (isinstance(k, int | np.integer) and 0 <= k < len(self.recordings)):
            raise ValueError(f"k must be an integer in [0, {len(self.recordings) - 1}]; got {k!r}")
        self._next = int(k)

    def sample(self, rng: np.random.Generator, difficulty: int, params: HFMParams) -> ReachLike:
        i = self._next % len(self.recordings)
        self._next += 1
        if self._world is not None:
            return self._world[i]
        start, target, _, _ = draw_geometry(rng, difficulty, params)
        return fit_reach(self.recordings[i], start, target)

    def describe(self) -> dict[str, Any]:
        return {"hand": self.name, "reaches": str(self.path), "frame": self.frame, "count": len(self)}


#: the hands ``gym.make(..., hand=name)`` knows
HANDS: dict[str, type[Hand]] = {h.name: h for h in (MinJerkHand, HumanHand, ReplayHand)}


def make_hand(
    hand: str | Hand = "min-jerk",
    reaches: str | Path | None = None,
    frame: str = "world",
    params: HFMParams | None = None,
) -> Hand:
    """The hand part named ``hand`` (or ``hand`` itself); ``reaches`` and ``frame`` are the replay hand's.

    Raises
    ------
    ValueError
        An unknown name, a replay hand without a file (or a file for another hand), a bad frame or file.
    """
    if isinstance(hand, Hand):
        if reaches is not None:
            raise ValueError("reaches is an argument of hand='replay' only; got a Hand object and a file")
        return hand
    if hand not in HANDS:
        raise ValueError(f"hand must be one of {list(HANDS)} or a hfm_env.hands.Hand; got {hand!r}")
    if hand == "replay":
        if reaches is None:
            raise ValueError("hand='replay' needs reaches='FILE' (a CSV of reach,t,x,y,z[,button])")
        return ReplayHand(reaches, frame, params)
    if reaches is not None:
        raise ValueError(f"reaches is an argument of hand='replay' only; got hand={hand!r}, reaches={str(reaches)!r}")
    if frame != "world":
        raise ValueError(f"frame is an argument of hand='replay' only; got hand={hand!r}, frame={frame!r}")
    return HANDS[hand]()


__all__ = [
    "DIFFICULTIES",
    "FRAMES",
    "HANDS",
    "Hand",
    "HumanHand",
    "MinJerkHand",
    "ReachLike",
    "ReplayHand",
    "make_hand",
]
