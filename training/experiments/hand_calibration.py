"""Fit the human-like hand model's constants to the recorded reaches' statistics.

``python -m training.experiments.hand_calibration`` runs a Nelder-Mead search
(:func:`scipy.optimize.minimize`) over :data:`FITTED` of :class:`hfm_env.human.HumanHandParams`,
from its current defaults, on the development reaches :data:`training.seeds.HAND_DEV_REACHES`
(common random numbers: the same reaches for every candidate). The objective is the sum of
squared relative errors of every recorded statistic (:data:`hfm_env.reach_stats.RECORDED`,
medians and p10 / p90), the R^2 figures weighted by 10 (their relative error is small at any
fit); ``--fit`` searches a subset of :data:`FITTED`. It prints the fitted
constants, which are then written into ``HumanHandParams`` by
hand (and adjusted by hand where the search stalls: the multi-peak share and the homing time
are step functions of the constants); ``hfm bench hand`` checks them on the test reaches.

Reaches are drawn over the recorded data set's geometry (:func:`recorded_geometry`): a start
at the origin, a random direction, and a start-to-button distance of N(0.69, 0.135) m clipped
to [0.3, 1.0] m, chosen so that the measured onset-to-end distance has the recorded median
and spread (0.65 m, p10 0.47, p90 0.79).

Units: m, s.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Iterable

import numpy as np

from hfm_env.human import HumanHandParams, HumanReach, human_reach
from hfm_env.reach_stats import RECORDED, ReachStats, reach_stats, summarize
from training.seeds import HAND_DEV_REACHES

#: the sampling rate of the measured reaches (Hz; VR trackers run at 90-120 Hz)
RATE = 120.0
#: the recorded-like start-to-button distance: mean, sd, clip (m)
DISTANCE = (0.69, 0.135, (0.3, 1.0))
#: the constants searched (scalars; a pair is searched as its two ends)
FITTED = (
    "reaction_median",
    "fitts_a",
    "spread_low",
    "spread_high",
    "primary_scale",
    "primary_a",
    "primary_b",
    "primary_share",
    "primary_share_sd",
    "aim_sd",
    "bulge_mean",
    "bulge_sd",
    "correction_start",
    "correction_duration",
    "correction_a",
    "correction_b",
    "touch",
    "visible_share",
    "visible_primary_share",
    "visible_start",
    "visible_duration",
    "visible_part",
)


def recorded_geometry(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A start (the origin) and a button (m) at a recorded-like distance in a random direction."""
    mean, sd, (lo, hi) = DISTANCE
    d = float(np.clip(rng.normal(mean, sd), lo, hi))
    axis = rng.normal(size=3)
    return np.zeros(3), axis / np.linalg.norm(axis) * d


def sampled(reach: HumanReach, rate: float = RATE, after: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """The reach's positions at ``rate`` (Hz) from t = 0 to ``after`` (s) past contact."""
    t = np.arange(0.0, reach.contact_time + after, 1.0 / rate)
    return t, reach.position(t)


def model_stats(hp: HumanHandParams, seeds: Iterable[int]) -> list[ReachStats]:
    """The statistics of the model's reaches over the recorded geometry, one reach per seed."""
    out = []
    for s in seeds:
        rng = np.random.default_rng(s)
        start, button = recorded_geometry(rng)
        out.append(reach_stats(*sampled(human_reach(rng, start, button, hp))))
    return out


def objective(summary: dict[str, tuple[float, float, float]]) -> float:
    """Sum of squared relative errors against :data:`RECORDED` (R^2 weighted by 10)."""
    total = 0.0
    for name, rec in RECORDED.items():
        weight = 10.0 if name.startswith("r2") else 1.0
        for model, value in zip(summary[name], rec, strict=False):
            if value is not None:
                total += weight * ((model - value) / value) ** 2
    return total


def _vector(hp: HumanHandParams, fitted: tuple[str, ...] = FITTED) -> np.ndarray:
    out: list[float] = []
    for name in fitted:
        v = getattr(hp, name)
        out.extend(v if isinstance(v, tuple) else (v,))
    return np.array(out, dtype=float)


def _params(x: np.ndarray, base: HumanHandParams, fitted: tuple[str, ...] = FITTED) -> HumanHandParams:
    kw, i = {}, 0
    for name in fitted:
        if isinstance(getattr(base, name), tuple):
            lo, hi = sorted((float(x[i]), float(x[i + 1])))
            kw[name], i = (lo, hi), i + 2
        else:
            kw[name], i = float(x[i]), i + 1
    return dataclasses.replace(base, **kw)


def calibrate(
    reaches: int = 200, iterations: int = 300, base: HumanHandParams | None = None, fitted: tuple[str, ...] = FITTED
) -> HumanHandParams:
    """Nelder-Mead over ``fitted`` (of :data:`FITTED`) from ``base`` on the first ``reaches`` development seeds."""
    from scipy.optimize import minimize

    base = base or HumanHandParams()
    seeds = HAND_DEV_REACHES[:reaches]

    def f(x: np.ndarray) -> float:
        try:
            hp = _params(x, base, fitted)
            if min(hp.spread_low, hp.spread_high, hp.primary_share_sd, hp.aim_sd, hp.bulge_sd) < 0:
                return math.inf
            if (
                not (0.0 < hp.primary_share <= 1.0)
                or not (0.0 < hp.touch <= 1.0)
                or min(hp.primary_a, hp.primary_b, hp.correction_a, hp.correction_b) < 1.0
            ):
                return math.inf
            return objective(summarize(model_stats(hp, seeds)))
        except (ValueError, FloatingPointError):
            return math.inf

    res = minimize(
        f, _vector(base, fitted), method="Nelder-Mead", options={"maxfev": iterations, "xatol": 1e-3, "fatol": 1e-4}
    )
    return _params(res.x, base, fitted)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reaches", type=int, default=200)
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--fit", nargs="+", choices=FITTED, default=list(FITTED), help="the constants to search")
    args = ap.parse_args(argv)
    base = HumanHandParams()
    print(f"start: objective {objective(summarize(model_stats(base, HAND_DEV_REACHES[: args.reaches]))):.4f}")
    hp = calibrate(args.reaches, args.iterations, base, tuple(args.fit))
    print(f"end: objective {objective(summarize(model_stats(hp, HAND_DEV_REACHES[: args.reaches]))):.4f}")
    for name in args.fit:
        v = getattr(hp, name)
        print(f"{name} = {tuple(round(x, 4) for x in v) if isinstance(v, tuple) else round(v, 4)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
