"""Hand redirection by body warping (Azmandian et al., CHI 2016): the virtual hand meets the virtual
button while the physical hand meets the physical one, offset by a small angle.

Once a warp ``delta`` (m, in the panel plane) is set at a point W of the reach, the physical hand is
the virtual hand plus ``alpha delta`` with Azmandian's ratio ``alpha = d_s / (d_s + d_t)``: d_s the
virtual hand's distance from W, d_t its distance to the virtual button. ``alpha`` grows from 0 at W to
1 at the button, so the offset grows gradually over the reach and the physical contact is the
button plus ``delta``. Its size is bounded by the angle ``warp_max`` seen from the reach's start S:
``|delta| <= tan(warp_max) |button - S|`` (warps of about 4 degrees go unnoticed: Zenner and Kruger
2019, [-4.38, +3.81] degrees horizontally at 75 % detection).

Units: m, deg.
"""

from __future__ import annotations

import math

import numpy as np

from hfm_env.model import PanelArea

#: the reward's penalty per degree of warp used, at the reach's contact
PENALTY_PER_DEGREE = 1.0


def warp_ratio(virtual: np.ndarray, start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Azmandian's ratio ``d_s / (d_s + d_t)`` of virtual hand positions (R, 3), warps from ``start`` (R, 3)
    to the virtual ``target`` (R, 3): 0 at the start, 1 at the target (1 where both distances vanish)."""
    d_s = np.linalg.norm(virtual - start, axis=-1)
    d_t = np.linalg.norm(target - virtual, axis=-1)
    total = d_s + d_t
    return np.where(total > 0.0, d_s / np.where(total > 0.0, total, 1.0), 1.0)


def warp_offset(request: np.ndarray, reach_start: np.ndarray, button: np.ndarray, panel: PanelArea, warp_max: float):
    """The warp (m, (R, 3), in the panel plane) of requests (R, 2) in [-1, 1]^2 (along the panel's u and v axes,
    norm clipped to 1), scaled to the largest the angle ``warp_max`` (deg) allows seen from ``reach_start``."""
    a = np.asarray(request, dtype=float)
    a = a / np.maximum(1.0, np.linalg.norm(a, axis=-1, keepdims=True))
    radius = math.tan(math.radians(warp_max)) * np.linalg.norm(button - reach_start, axis=-1, keepdims=True)
    return radius * (a[:, :1] * panel.u_axis + a[:, 1:2] * panel.v_axis)


def warp_request(offset: np.ndarray, reach_start: np.ndarray, button: np.ndarray, panel: PanelArea, warp_max: float):
    """The request (2,) in [-1, 1]^2 that :func:`warp_offset` maps to ``offset`` (m, (3,)), clipped to the allowed
    angle; zeros with ``warp_max`` 0."""
    radius = math.tan(math.radians(warp_max)) * float(np.linalg.norm(button - reach_start))
    if radius <= 0.0:
        return np.zeros(2)
    a = np.array([offset @ panel.u_axis, offset @ panel.v_axis]) / radius
    return a / max(1.0, float(np.linalg.norm(a)))


def warp_angle(offset: np.ndarray, reach_start: np.ndarray, button: np.ndarray) -> np.ndarray:
    """The angle (deg) of warps ``offset`` (R, 3) seen from the reaches' starts (R, 3) to their buttons."""
    d = np.linalg.norm(button - reach_start, axis=-1)
    return np.degrees(np.arctan2(np.linalg.norm(offset, axis=-1), d))
