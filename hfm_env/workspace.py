"""Workspace of the HFM (paper Section 3.3.1): reachable set, SC, SE and SP.

* **S**, the reachable set: Monte Carlo image of uniform joint samples
  (:func:`reachable_set`, 50,000 seeded samples by default).
* **SC**, the control-panel area: the rectangle of the scene's
  ``control_panel`` site (:attr:`hfm_env.model.HFMParams.panel`). Every point of
  it has an inverse-kinematics solution at least :func:`panel_ik_margin` (about
  0.40 rad = 23 deg for the shipped scene) inside every joint limit.
* **SE** and **SP**: the panel's plane splits the rest of S into the robot's side
  (signed distance < 0, the effective workspace SE) and the user's side
  (signed distance > 0, the prohibited area SP).

Initial configurations are drawn from SE, objective configurations from SC.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np

from hfm_env.validate import as_vectors, count, integer_in, positive_scalar
from hfm_env.kinematics import forward_kinematics, inverse_kinematics
from hfm_env.model import HFMParams, default_params


class Region(enum.IntEnum):
    """Workspace regions of Section 3.3.1."""

    SE = 0  #: effective workspace, robot's side of the panel
    SC = 1  #: control-panel area (contact points)
    SP = 2  #: prohibited area, user's side of the panel


@dataclass(frozen=True)
class ReachableSet:
    """Monte Carlo samples of the reachable set S.

    Attributes
    ----------
    q : numpy.ndarray
        (N, 3) joint samples, uniform in the joint range (rad).
    p : numpy.ndarray
        (N, 3) button positions (m).
    region : numpy.ndarray
        (N,) :class:`Region` code of each point.
    """

    q: np.ndarray
    p: np.ndarray
    region: np.ndarray


def _rng(seed: Any) -> np.random.Generator:
    return np.random.default_rng(integer_in(seed, "seed", 0))


def uniform_configurations(n: int, seed: int = 0, params: HFMParams | None = None) -> np.ndarray:
    """Joint configurations drawn uniformly in the joint range.

    Parameters
    ----------
    n : int
        Number of samples (>= 1).
    seed : int
        Seed of the random generator (>= 0).
    params : HFMParams, optional
        Robot parameters (the joint range).

    Returns
    -------
    numpy.ndarray
        (n, 3) joint angles (rad).
    """
    prm = params or default_params()
    return _rng(seed).uniform(prm.q_min, prm.q_max, size=(count(n), 3))


def classify(p: Any, params: HFMParams | None = None, tol: float = 0.01) -> np.ndarray:
    """Region of each point.

    Parameters
    ----------
    p : array_like
        Points (m), shape (3,) or (N, 3).
    params : HFMParams, optional
        Robot parameters (the panel).
    tol : float
        Half thickness of SC around the panel plane (m), > 0.

    Returns
    -------
    numpy.ndarray
        :class:`Region` codes (int), shape () or (N,).
    """
    prm = params or default_params()
    tol = positive_scalar(tol, "tol", "m")
    u, v, d = np.moveaxis(prm.panel.coordinates(as_vectors(p, "p")), -1, 0)
    on_panel = (np.abs(d) <= tol) & (np.abs(u) <= prm.panel.half_width) & (np.abs(v) <= prm.panel.half_height)
    return np.where(on_panel, Region.SC, np.where(d < 0.0, Region.SE, Region.SP)).astype(int)


def reachable_set(n: int = 50_000, seed: int = 0, params: HFMParams | None = None) -> ReachableSet:
    """Monte Carlo sample of the reachable set, classified into SE / SC / SP.

    Parameters
    ----------
    n : int
        Number of joint samples (paper: 50,000).
    seed : int
        Seed of the joint samples (see :func:`uniform_configurations`).
    params : HFMParams, optional
        Robot parameters (joint range, kinematics and panel).

    Returns
    -------
    ReachableSet
    """
    q = uniform_configurations(n, seed, params)
    p = forward_kinematics(q, params)
    return ReachableSet(q=q, p=p, region=classify(p, params))


def sample_panel_points(n: int, seed: int = 0, params: HFMParams | None = None) -> np.ndarray:
    """Points drawn uniformly on the control-panel rectangle SC.

    Parameters
    ----------
    n : int
        Number of points on SC (>= 1).
    seed : int
        Seed of the random generator of the points.
    params : HFMParams, optional
        Robot parameters (the panel).

    Returns
    -------
    numpy.ndarray
        (n, 3) points (m).
    """
    panel = (params or default_params()).panel
    rng = _rng(seed)
    n = count(n)
    u = rng.uniform(-panel.half_width, panel.half_width, n)
    v = rng.uniform(-panel.half_height, panel.half_height, n)
    return panel.point(u, v)


def sample_objective_configurations(n: int, seed: int = 0, params: HFMParams | None = None) -> np.ndarray:
    """Objective configurations q_c: inverse kinematics of uniform points of SC.

    Parameters
    ----------
    n : int
        Number of objective configurations (>= 1).
    seed : int
        Seed of the panel points (see :func:`sample_panel_points`).
    params : HFMParams, optional
        Robot parameters (panel and inverse kinematics).

    Returns
    -------
    numpy.ndarray
        (n, 3) joint angles (rad), all inside the joint limits.
    """
    return inverse_kinematics(sample_panel_points(n, seed, params), params)


def sample_initial_configurations(
    n: int, seed: int = 0, params: HFMParams | None = None, clearance: float = 0.05
) -> np.ndarray:
    """Initial configurations q_0 whose button point lies in SE.

    Uniform joint samples are kept when the button is on the robot's side of the
    panel plane by at least ``clearance``.

    Parameters
    ----------
    n : int
        Number of initial configurations (>= 1).
    seed : int
        Seed of the rejection sampling (uniform joint samples).
    params : HFMParams, optional
        Robot parameters (joint range, kinematics and panel).
    clearance : float
        Minimum distance of the button behind the panel plane (m), >= 0.

    Returns
    -------
    numpy.ndarray
        (n, 3) joint angles (rad).
    """
    prm = params or default_params()
    n = count(n)
    if clearance != 0.0:
        clearance = positive_scalar(clearance, "clearance", "m")
    rng = _rng(seed)
    found: list[np.ndarray] = []
    total = 0
    while total < n:
        q = rng.uniform(prm.q_min, prm.q_max, size=(max(2 * (n - total), 64), 3))
        d = prm.panel.coordinates(forward_kinematics(q, prm))[:, 2]
        keep = q[d < -clearance]
        found.append(keep)
        total += len(keep)
    return np.concatenate(found)[:n]


def sample_configurations(region: str, n: int, seed: int = 0, params: HFMParams | None = None) -> np.ndarray:
    """Seeded configurations from a region: ``"SE"`` (initial) or ``"SC"`` (objective).

    Parameters
    ----------
    region : {"SE", "SC"}
        Region to draw from.
    n : int
        Number of configurations (>= 1).
    seed : int
        Seed of the sampler of ``region``.
    params : HFMParams, optional
        Robot parameters.

    Returns
    -------
    numpy.ndarray
        (n, 3) joint angles (rad).
    """
    if region == "SE":
        return sample_initial_configurations(n, seed, params)
    if region == "SC":
        return sample_objective_configurations(n, seed, params)
    raise ValueError(f"region must be one of ['SC', 'SE']; got {region!r}")


def panel_ik_margin(params: HFMParams | None = None, grid: int = 61) -> float:
    """Smallest distance to a joint limit of the IK solutions over SC (rad).

    Evaluated on a ``grid x grid`` lattice of the rectangle, edges included.

    Parameters
    ----------
    params : HFMParams, optional
        Robot parameters.
    grid : int
        Lattice points per side (>= 2).

    Returns
    -------
    float
        Margin (rad); positive when every lattice point is inside the limits.
    """
    prm = params or default_params()
    integer_in(grid, "grid", 2)
    u, v = np.meshgrid(
        np.linspace(-prm.panel.half_width, prm.panel.half_width, grid),
        np.linspace(-prm.panel.half_height, prm.panel.half_height, grid),
    )
    q = inverse_kinematics(prm.panel.point(u.ravel(), v.ravel()), prm)
    return float(np.min(np.minimum(q - prm.q_min, prm.q_max - q)))
