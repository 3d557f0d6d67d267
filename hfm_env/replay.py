"""Recorded reaches from a CSV file, replayed as the env's hand.

Format (one row per sample, a header row first, comma-separated)::

    reach,t,x,y,z[,button]

- ``reach``: an integer id; a reach's rows are consecutive, and reaches run in file order;
- ``t``: time (s) from the recording's start, strictly increasing within a reach, at any
  sampling rate (uniform or not): the samples are interpolated onto the env's clock by a cubic
  spline (:class:`scipy.interpolate.CubicSpline`);
- ``x, y, z``: the hand's position (m);
- ``button`` (optional): the index of the button the reach went to (for scoring goal inference;
  the same on every row of a reach).

Each reach starts at its first sample (the env's t = 0 there, so any idle time before the
movement onset is kept) and **ends at its contact: its last sample is where and when the hand
touches** (``contact_point``, ``contact_time``); after it the hand stays there.

Frames: ``"world"`` takes the positions as the env's world frame (m): the start must lie on the
user's side of the panel (in front of it, where the hand rests; a start behind the panel plane
means another frame) and the last sample on the panel (within ``PANEL_MARGIN`` of its rectangle
and plane). ``"fit"`` maps each reach by a similarity transform (a rotation, a uniform scale and
a translation) that takes its movement onset (the position where its speed first exceeds 5 % of
its peak) to a rest point and its last sample to a panel point, both given by the env (drawn as
HFM-v0 draws its reaches), keeping the recorded timing.

A malformed file raises ``ValueError`` naming the file and the line or reach: a missing column,
a value that is not a number or NaN / inf, a reach whose rows are not consecutive, times not
strictly increasing, fewer than ``MIN_SAMPLES`` samples, a button that changes within a reach,
or (``"world"``) a start behind the panel or an end off the panel.

Units: m, s.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from hfm_env.model import PanelArea

COLUMNS = ("reach", "t", "x", "y", "z")
OPTIONAL = ("button",)
MIN_SAMPLES = 3
#: how far (m) a world-frame reach's last sample may lie from the panel's rectangle and plane
PANEL_MARGIN = 0.02
#: the movement onset of ``"fit"``: the first sample whose speed exceeds this share of the peak
ONSET_FRACTION = 0.05


@dataclass(frozen=True)
class Recording:
    """One reach as read from a file: its id, times (s, from its first sample), positions (m), button."""

    reach: int
    t: np.ndarray
    p: np.ndarray
    button: int | None
    line: int  # the file line of its first sample (1-based, the header is line 1)


class SampledReach:
    """A reach given by samples: a cubic spline through them, held at the last sample after it.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (s), strictly increasing, ``t[0] = 0``.
    p : numpy.ndarray
        Positions (m), shape (n, 3); the last sample is the contact.
    button : int, optional
        The button reached (an index of the task's layout).
    """

    def __init__(self, t: np.ndarray, p: np.ndarray, button: int | None = None) -> None:
        self.t = np.asarray(t, dtype=float)
        self.p = np.asarray(p, dtype=float)
        self.button = button
        self._spline = CubicSpline(self.t, self.p, axis=0)
        self._rate = self._spline.derivative()
        self.start = self.p[0].copy()

    @property
    def contact_point(self) -> np.ndarray:
        """Where the hand touches (m): the last sample."""
        return self.p[-1].copy()

    @property
    def onset(self) -> float:
        """The movement's onset (s): the first sample faster than ``ONSET_FRACTION`` of the peak speed."""
        return float(self.t[onset_index(self.t, self.p)])

    @property
    def contact_time(self) -> float:
        """When it touches (s): the last sample's time."""
        return float(self.t[-1])

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Hand position at time(s) t (s), shape t.shape + (3,): the first sample before, the last after."""
        tt = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        return self._spline(tt)

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """Hand velocity at time(s) t (m/s); zero outside the samples."""
        tt = np.asarray(t, dtype=float)
        v = self._rate(np.clip(tt, self.t[0], self.t[-1]))
        inside = (tt >= self.t[0]) & (tt <= self.t[-1])
        return np.where(np.asarray(inside)[..., None], v, 0.0)


def _number(text: str, path: Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{path}: line {line}: {column} must be a number; got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{path}: line {line}: {column} must be finite; got {text!r}")
    return value


def _row(
    row: list[str], col: dict[str, int], width: int, path: Path, k: int
) -> tuple[int, tuple[float, float, float, float], int | None]:
    """One sample row: (reach id, (t, x, y, z), button or None), checked."""
    if len(row) < width:
        raise ValueError(f"{path}: line {k}: {len(row)} values, the header has {width}")
    rid = _number(row[col["reach"]], path, k, "reach")
    if rid != int(rid):
        raise ValueError(f"{path}: line {k}: reach must be an integer id; got {row[col['reach']]!r}")
    sample = tuple(_number(row[col[c]], path, k, c) for c in ("t", "x", "y", "z"))
    button = None
    if "button" in col and row[col["button"]].strip():
        b = _number(row[col["button"]], path, k, "button")
        if b != int(b) or b < 0:
            raise ValueError(f"{path}: line {k}: button must be an integer index >= 0; got {row[col['button']]!r}")
        button = int(b)
    return int(rid), sample, button  # type: ignore[return-value]


def read_recordings(path: str | Path) -> list[Recording]:
    """The reaches of a CSV file (module docstring), checked for form; raises ``ValueError`` naming the line."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the reach file: {exc}") from None
    if not rows:
        raise ValueError(f"{path}: empty file; need a header {','.join(COLUMNS)}[,button] and samples")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{path}: line 1: missing column(s) {', '.join(missing)}; need {','.join(COLUMNS)}[,button]")
    col = {c: header.index(c) for c in (*COLUMNS, *OPTIONAL) if c in header}
    groups: list[tuple[int, int, list[tuple[float, float, float, float]], int | None]] = []
    seen: set[int] = set()
    for k, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        rid, sample, button = _row(row, col, len(header), path, k)
        if not groups or groups[-1][0] != rid:
            if rid in seen:
                raise ValueError(
                    f"{path}: line {k}: reach {rid} continues after another reach (its rows must be consecutive)"
                )
            seen.add(rid)
            groups.append((rid, k, [], button))
        _, _, samples, gbutton = groups[-1]
        if button != gbutton:
            raise ValueError(f"{path}: line {k}: reach {rid}'s button changes ({gbutton} then {button})")
        if samples and sample[0] <= samples[-1][0]:
            raise ValueError(
                f"{path}: line {k}: reach {rid}: t must increase strictly; got {sample[0]!r} after {samples[-1][0]!r}"
            )
        samples.append(sample)
    if not groups:
        raise ValueError(f"{path}: no samples after the header")
    out = []
    for rid, first, samples, button in groups:
        if len(samples) < MIN_SAMPLES:
            raise ValueError(f"{path}: reach {rid} (line {first}): {len(samples)} samples; need at least {MIN_SAMPLES}")
        a = np.array(samples)
        out.append(Recording(rid, a[:, 0] - a[0, 0], a[:, 1:], button, first))
    return out


def onset_index(t: np.ndarray, p: np.ndarray) -> int:
    """The first sample whose speed (finite differences) exceeds ``ONSET_FRACTION`` of the peak."""
    v = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    above = np.nonzero(v > ONSET_FRACTION * v.max())[0]
    return int(above[0]) if len(above) else 0


def world_reach(rec: Recording, panel: PanelArea, path: str | Path = "") -> SampledReach:
    """A recording in the env's world frame, checked: its start before the panel, its end on it."""
    start, end = rec.p[0], rec.p[-1]
    if not float(panel.signed_distance(start)) > 0.0:
        raise ValueError(
            f"{path}: reach {rec.reach} (line {rec.line}): starts at {np.round(start, 4).tolist()} m, "
            f"{float(panel.signed_distance(start)):.3f} m from the panel plane: behind it (the arm's side) or on it; "
            "a hand starts on the user's side (frame='world' takes the env's world frame; frame='fit' maps a reach)"
        )
    u, v, d = panel.coordinates(end)
    if abs(d) > PANEL_MARGIN or abs(u) > panel.half_width + PANEL_MARGIN or abs(v) > panel.half_height + PANEL_MARGIN:
        raise ValueError(
            f"{path}: reach {rec.reach} (line {rec.line}): ends at {np.round(end, 4).tolist()} m, off the panel "
            f"(panel coordinates u {u:.3f}, v {v:.3f}, distance {d:.3f} m; allowed within {PANEL_MARGIN} m of it)"
        )
    return SampledReach(rec.t, rec.p, rec.button)


def _rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least rotation taking the unit vector a onto the unit vector b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: a half turn about any axis perpendicular to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def fit_reach(rec: Recording, rest: np.ndarray, target: np.ndarray) -> SampledReach:
    """A recording mapped by the similarity transform taking its onset to ``rest`` and its end to ``target`` (m)."""
    onset = rec.p[onset_index(rec.t, rec.p)]
    chord = rec.p[-1] - onset
    length = float(np.linalg.norm(chord))
    if not length > 0.0:
        raise ValueError(f"reach {rec.reach} (line {rec.line}): its end is its onset; nothing to fit")
    want = np.asarray(target, dtype=float) - np.asarray(rest, dtype=float)
    scale = float(np.linalg.norm(want)) / length
    rot = _rotation(chord / length, want / np.linalg.norm(want))
    p = (rec.p - onset) @ (scale * rot).T + rest
    p[-1] = target  # exact, not up to rounding
    return SampledReach(rec.t, p, rec.button)
