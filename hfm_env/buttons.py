"""Button layouts on the control panel: where the cockpit's buttons are.

A cockpit's buttons sit at fixed places, in groups: the target of a reach is one of a few
points, not any point of the panel. :class:`ButtonLayout` holds the button centres (m, world
frame, on the panel plane, inside the panel rectangle) and their panel coordinates;
:func:`default_layout` is a panel that resembles an airliner's glareshield and pedestal
(see its docstring); :func:`load_layout` reads a layout from an array or a file.

Units: m.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hfm_env.human import HumanHandParams, HumanReach, human_reach
from hfm_env.model import PanelArea
from hfm_env.reach import BUTTON_WIDTH, rest_point

#: a button centre must lie this close to the panel plane (m)
PLANE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class ButtonLayout:
    """The buttons of a panel.

    Attributes
    ----------
    positions : numpy.ndarray
        (n, 3) button centres (m), world frame, on the panel plane.
    uv : numpy.ndarray
        (n, 2) their panel coordinates (m) along ``u_axis`` and ``v_axis`` from the centre.
    groups : tuple of str
        (n,) the group each button belongs to (a name; "" when not given).
    width : float
        The buttons' width (m).
    """

    positions: np.ndarray
    uv: np.ndarray
    groups: tuple[str, ...]
    width: float = BUTTON_WIDTH

    def __len__(self) -> int:
        return len(self.positions)

    def nearest(self, points: np.ndarray) -> np.ndarray:
        """The index of the button nearest to each point (m), shape points.shape[:-1]."""
        p = np.asarray(points, dtype=float)
        return np.argmin(np.linalg.norm(p[..., None, :] - self.positions, axis=-1), axis=-1)

    def pitch(self) -> float:
        """The least distance between two button centres (m); inf for fewer than two buttons."""
        if len(self) < 2:
            return float("inf")
        d = np.linalg.norm(self.positions[:, None] - self.positions[None], axis=-1)
        return float(np.min(d[np.triu_indices(len(self), 1)]))


#: the default layout's groups: name, the first button's panel coordinates (u, v) (m), the
#: pitch (m) and the grid's columns x rows (u to the right, v up)
DEFAULT_GROUPS = (
    ("glareshield", (-0.175, 0.19), 0.05, (8, 1)),  # the flight-control unit's strip of push buttons
    ("efis-left", (-0.26, 0.07), 0.04, (2, 3)),  # display selectors beside each pilot's screens
    ("efis-right", (0.22, 0.07), 0.04, (2, 3)),
    ("keypad", (-0.09, -0.2), 0.045, (5, 3)),  # the flight-management keypad on the pedestal
    ("lights", (0.16, -0.2), 0.06, (2, 2)),  # a bank of larger-pitch switches
)


def _grid_uv() -> tuple[np.ndarray, tuple[str, ...]]:
    uv, names = [], []
    for name, (u0, v0), pitch, (cols, rows) in DEFAULT_GROUPS:
        for r in range(rows):
            for c in range(cols):
                uv.append((u0 + c * pitch, v0 + r * pitch))
                names.append(name)
    return np.array(uv), tuple(names)


def default_layout(panel: PanelArea) -> ButtonLayout:
    """The default cockpit-like layout: 39 buttons of 2 cm in five groups at 4-6 cm pitch.

    A strip of 8 push buttons across the top at 5 cm pitch (an autopilot's flight-control
    unit), two 2 x 3 groups of display selectors at the sides at 4 cm pitch, a 5 x 3 keypad at
    the bottom centre at 4.5 cm pitch (a flight-management keypad) and a 2 x 2 bank of switches
    at 6 cm pitch: groups of small buttons with gaps between the groups, as on an airliner's
    glareshield and pedestal (``DEFAULT_GROUPS`` gives each group's place).

    Parameters
    ----------
    panel : PanelArea
        The panel the buttons are on.

    Returns
    -------
    ButtonLayout
    """
    uv, names = _grid_uv()
    return from_positions(panel.point(uv[:, 0], uv[:, 1]), panel, names)


def from_positions(positions: np.ndarray, panel: PanelArea, groups: tuple[str, ...] | None = None) -> ButtonLayout:
    """A layout from button centres (m, world frame), checked to lie on the panel.

    Raises
    ------
    ValueError
        If ``positions`` is not (n, 3) with n >= 1 and finite, a centre is off the panel plane
        (by more than ``PLANE_TOLERANCE``) or outside its rectangle, or two buttons overlap
        (centres closer than the button width); the message names the button.
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1:
        raise ValueError(f"button positions must have shape (n, 3) with n >= 1; got shape {p.shape}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        raise ValueError(f"button {int(np.argmax(bad))} is not finite: {p[bad][0].tolist()}")
    rel = p - panel.center
    off = rel @ panel.normal
    uv = np.stack([rel @ panel.u_axis, rel @ panel.v_axis], axis=1)
    for i in range(len(p)):
        if abs(off[i]) > PLANE_TOLERANCE:
            raise ValueError(
                f"button {i} at {p[i].tolist()} m is {off[i]:.4g} m off the panel plane; allowed "
                f"[-{PLANE_TOLERANCE}, {PLANE_TOLERANCE}] m"
            )
        if abs(uv[i, 0]) > panel.half_width or abs(uv[i, 1]) > panel.half_height:
            raise ValueError(
                f"button {i} at panel coordinates {uv[i].round(4).tolist()} m is outside the panel; allowed "
                f"|u| <= {panel.half_width} m, |v| <= {panel.half_height} m"
            )
    layout = ButtonLayout(p - np.outer(off, panel.normal), uv, groups or ("",) * len(p))
    if len(layout.groups) != len(p):
        raise ValueError(f"groups must name each of the {len(p)} buttons; got {len(layout.groups)}")
    if layout.pitch() < layout.width:
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        i, j = np.unravel_index(np.argmin(d), d.shape)
        raise ValueError(
            f"buttons {min(i, j)} and {max(i, j)} overlap: centres {d[i, j]:.4g} m apart; allowed "
            f">= {layout.width} m (the button width)"
        )
    return layout


def load_layout(source: str | Path | np.ndarray | None, panel: PanelArea) -> ButtonLayout:
    """A layout from ``source``: None (the default), an (n, 3) array, or a file.

    Files: ``.npy`` (an (n, 3) array), or CSV with a header ``x,y,z`` (m, world frame) and
    optionally ``group``.
    """
    if source is None:
        return default_layout(panel)
    if isinstance(source, np.ndarray) or not isinstance(source, (str, Path)):
        return from_positions(np.asarray(source, dtype=float), panel)
    path = Path(source)
    if path.suffix == ".npy":
        return from_positions(np.load(path, allow_pickle=False), panel)
    lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    header = [h.strip() for h in lines[0].split(",")] if lines else []
    missing = [c for c in ("x", "y", "z") if c not in header]
    if missing:
        raise ValueError(f"{path}: line 1 must name the columns x, y, z (and optionally group); missing {missing}")
    rows, groups = [], []
    for k, line in enumerate(lines[1:], start=2):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != len(header):
            raise ValueError(f"{path}: line {k} has {len(cells)} cells; the header has {len(header)}")
        try:
            rows.append([float(cells[header.index(c)]) for c in ("x", "y", "z")])
        except ValueError:
            raise ValueError(f"{path}: line {k}: x, y, z must be numbers (m); got {line!r}") from None
        groups.append(cells[header.index("group")] if "group" in header else "")
    return from_positions(np.array(rows).reshape(-1, 3), panel, tuple(groups))


def sample_button_reach(
    rng: np.random.Generator, layout: ButtonLayout, panel: PanelArea, hand: HumanHandParams | None = None
) -> tuple[int, HumanReach]:
    """A human-like reach from one of HFM-v0's rest points to a random button of ``layout``.

    The rest point is drawn as HFM-v0's (:func:`hfm_env.reach.draw_geometry`: 0.3-0.4 m in front
    of the panel, within 0.1 m of its centre across), then the button (uniform), then the reach
    (:func:`hfm_env.human.human_reach`). Returns the button's index and the reach.
    """
    start = rest_point(rng, panel)
    button = int(rng.integers(len(layout)))
    return button, human_reach(rng, start, layout.positions[button], hand)
