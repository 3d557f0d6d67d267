"""The ranges of the databases sampled over beta, their checks and their metadata kind.

Shared by the database over beta and t_max (:mod:`training.data.beta_db`) and the re-planning
database over beta (:mod:`training.data.replan` with ``--beta-range``), so that neither imports
the other for them.

Units: beta dimensionless, t_max in s.
"""

from __future__ import annotations

import numpy as np

from hfm_env.settings import TF_RANGE

#: the ``kind`` of the metadata of a database sampled over beta
KIND = "beta"
#: range of beta (-) of the requests
BETA_RANGE = (0.0, 1.0)
#: range of t_max (s) of the requests: every time-optimal SE -> SC motion fits (training.data.beta_db)
T_MAX_RANGE = (2.0, 3.0)


def check_range(rng: tuple[float, float], name: str, lo: float, hi: float, unit: str) -> tuple[float, float]:
    """``rng`` as a validated interval (low, high) within [lo, hi] (ValueError naming ``name`` otherwise)."""
    try:
        a, b = (float(v) for v in rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an interval (low, high) within [{lo:g}, {hi:g}]{unit}; got {rng!r}") from exc
    if not (np.isfinite(a) and np.isfinite(b) and lo <= a <= b <= hi):
        raise ValueError(f"{name} must be an interval (low, high) within [{lo:g}, {hi:g}]{unit}; got {tuple(rng)!r}")
    return a, b


def check_beta_range(beta_range: tuple[float, float]) -> tuple[float, float]:
    """``beta_range`` as a validated interval (low, high) within [0, 1] (ValueError naming it otherwise)."""
    return check_range(beta_range, "beta_range", 0.0, 1.0, "")


def check_count(n: int) -> int:
    """``n`` as a count of requests (an integer >= 1; ValueError naming it otherwise)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer in [1, inf); got {n!r}")
    return int(n)


def check_ranges(
    beta_range: tuple[float, float], t_max_range: tuple[float, float]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The validated sampling intervals: beta within [0, 1], t_max within (0, 3] s (ValueError naming them)."""
    b = check_beta_range(beta_range)
    t = check_range(t_max_range, "t_max_range", 0.0, TF_RANGE[1], " s")
    if t[0] <= 0.0:
        raise ValueError(f"t_max_range must be an interval of positive times within (0, {TF_RANGE[1]:g}] s; got {t!r}")
    return b, t
