"""``hfm bench hand``: the human-like hand model's statistics beside the recorded reaches'.

The recorded figures (:data:`hfm_env.reach_stats.RECORDED`) come from 1,540 human VR
pointing reaches (13 people, a hand marker). Every statistic is measured the same way on
every column (:func:`hfm_env.reach_stats.reach_stats`: positions at 120 Hz from the go signal,
low-passed at 10 Hz, the movement from 5 % of the peak speed to 5 % after it):

* **model, recorded geometry**: the ``"human"`` model over the recorded data set's distances
  (:func:`training.experiments.hand_calibration.recorded_geometry`), the column to hold against
  the recording: "within 10 %" marks each median and p10 / p90 within 10 % of the recorded one;
* **model, HFM-v0**: the same model over HFM-v0's geometry (difficulty 1: the panel's
  0.30-0.65 m reaches; Fitts' law makes them faster);
* **min-jerk, HFM-v0 difficulty 3**: today's human-speed minimum-jerk reaches of the env, on
  the same seeds (their start-to-target geometry is the model's column's).

Reaches are drawn one per seed from :data:`training.seeds.HAND_TEST_REACHES` (used for
nothing else; the model was fitted on :data:`training.seeds.HAND_DEV_REACHES`).

Units: s, m, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.human import HumanHandParams, sample_human_reach
from hfm_env.reach import sample_reach
from hfm_env.reach_stats import RECORDED, reach_stats, summarize
from training.config import Checked, option
from training.experiments.hand_calibration import DISTANCE, RATE, model_stats
from training.seeds import HAND_TEST_REACHES

#: what "within" means: a relative difference of at most 10 %
TOLERANCE = 0.10

LABELS = {
    "duration": "duration (s)",
    "distance": "start-to-end distance (m)",
    "peak_speed": "peak speed (m/s)",
    "path_ratio": "path length / distance",
    "r2_path": "R^2, minimum-jerk fit to the path",
    "r2_speed": "R^2, minimum-jerk fit to the speed",
    "reaction_time": "reaction time (s)",
    "homing": "within 10 mm of the end, before the 5 % end (s)",
    "multi_peak": "share with more than one speed peak",
}


def _cell(values: tuple[float, float, float], name: str, recorded: tuple) -> str:
    if name == "multi_peak":
        return f"{100 * values[0]:.1f} %"
    parts = [f"{values[0]:.3f}"]
    if recorded[1] is not None or recorded[2] is not None:
        parts.append(f"({values[1]:.3f}-{values[2]:.3f})")
    return " ".join(parts)


def _recorded(rec: tuple) -> str:
    med, lo, hi = rec
    if lo is None and hi is None:
        return f"{med:g}"
    if hi is None:
        return f"{med:g} (p10 {lo:g})"
    return f"{med:g} ({lo:g}-{hi:g})"


def within(model: tuple[float, float, float], recorded: tuple) -> bool:
    """Each recorded figure (median, p10, p90; None: not recorded) matched within :data:`TOLERANCE`."""
    return all(r is None or abs(m - r) <= TOLERANCE * abs(r) for m, r in zip(model, recorded, strict=False))


def _sampled_stats(reaches: list[Any]) -> list:
    out = []
    for r in reaches:
        t = np.arange(0.0, r.contact_time + 0.4, 1.0 / RATE)
        out.append(reach_stats(t, r.position(t)))
    return out


@dataclass(frozen=True)
class HandConfig(Checked):
    """``hfm bench hand``'s settings: ``reaches`` per column, seeds ``seed ..``."""

    reaches: int = option(1000, "reaches per column (default %(default)s)", lo=1, hi=len(HAND_TEST_REACHES))
    seed: int = option(HAND_TEST_REACHES.start, "first seed (default %(default)s: test reaches)")


def bench_hand(config: HandConfig) -> dict[str, Any]:
    """Print the table of ``config``; return the three columns' summaries and the per-statistic verdicts."""
    reaches = config.reaches
    seeds = range(config.seed, config.seed + reaches)
    hp = HumanHandParams()
    model = summarize(model_stats(hp, tqdm(seeds, desc="human, recorded geometry", leave=False)))
    panel = summarize(_sampled_stats([sample_human_reach(np.random.default_rng(s), 1, None, hp) for s in seeds]))
    jerk = summarize(_sampled_stats([sample_reach(np.random.default_rng(s), 3) for s in seeds]))
    verdict = {name: within(model[name], rec) for name, rec in RECORDED.items()}
    mean, sd, (lo, hi) = DISTANCE
    print(
        f'Human-like hand (`hand="human"`), {reaches} reaches per column, one per seed {seeds.start}-'
        f"{seeds.stop - 1} (training.seeds.HAND_TEST_REACHES), positions at {RATE:g} Hz from the go signal, "
        "measured as on the recording; median (p10-p90). Columns: the model over the recording's geometry (start "
        f"at the origin, a random direction, start-to-button distance N({mean:g}, {sd:g}) m clipped to "
        f"[{lo:g}, {hi:g}] m); the model over HFM-v0's geometry at difficulty 1 (sample_human_reach); the min-jerk "
        "hand at difficulty 3 (sample_reach); the same seeds in each.\n"
    )
    print(
        "| statistic | recorded (1,540 reaches) | model, recorded geometry | within 10 % | model, HFM-v0 "
        "| min-jerk, HFM-v0 difficulty 3 |"
    )
    print("|---|---|---|---|---|---|")
    for name, rec in RECORDED.items():
        shown = (rec[0] * 100, None, None) if name == "multi_peak" else rec
        rec_cell = f"{shown[0]:g} %" if name == "multi_peak" else _recorded(rec)
        print(
            f"| {LABELS[name]} | {rec_cell} | {_cell(model[name], name, rec)} | {'yes' if verdict[name] else 'NO'} "
            f"| {_cell(panel[name], name, rec)} | {_cell(jerk[name], name, rec)} |"
        )
    print(f"\n{sum(verdict.values())} of {len(verdict)} statistics within 10 % of the recording.")
    return {"model": model, "panel": panel, "min_jerk": jerk, "within": verdict}
