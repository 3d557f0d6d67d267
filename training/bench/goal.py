"""``hfm bench goal``: goal inference over the button layout beside today's tracker, on the same reaches.

Each reach (one per seed, :func:`hfm_env.buttons.sample_button_reach`) is a human-like reach
from one of HFM-v0's rest points to a random button of the default layout (39 buttons, 4-6 cm
pitch), observed every env period (20 ms) with N(0, 2 mm) noise per axis from t = 0 (the go
signal: the hand rests for its reaction time first), or, with ``--late F``, only from F of
the movement on (a reach that starts before the tracker's clock). At 10 %, 20 %, ... 90 % of
the movement (from its onset to the contact) the table gives:

* **right button**: the share of reaches whose most probable button is the one reached
  (goal inference; the tracker's nearest button to its predicted point);
* **mean p(most probable)**: the inference's mean probability of its choice (beside the right
  share: a calibrated posterior gives the same figure);
* **contact point / time error**: median (p90) of the distance (mm) from the predicted contact
  point to the button, and of |predicted - true contact time| (ms);

and per reach: **false switches**, the share of reaches (none of which switches target) in
which a switch was detected (goal inference: :attr:`hfm_env.goal.GoalInference.switched_at`;
the tracker: its ``switched_at``).

Seeds: :data:`training.seeds.GOAL_TEST_REACHES` (the inference was tuned on
``GOAL_DEV_REACHES``).

Units: mm, ms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.buttons import default_layout, sample_button_reach
from hfm_env.goal import GoalInference
from hfm_env.model import default_params
from hfm_env.settings import PERIOD
from hfm_env.tracker import TrackerBatch, tracker_time_scale
from training.config import check_range, option
from training.seeds import GOAL_TEST_REACHES

#: the observations' noise (m, per axis): HFM-v0's
NOISE = 0.002
#: the fractions of the movement at which the predictions are scored
FRACTIONS = tuple(round(0.1 * k, 1) for k in range(1, 10))


@dataclass(frozen=True)
class GoalConfig:
    """``hfm bench goal``'s settings: ``reaches`` from seed ``seed``, observed from ``late`` of the movement."""

    reaches: int = option(500, "reaches (default %(default)s)")
    seed: int = option(GOAL_TEST_REACHES.start, "first seed (default %(default)s: test reaches)")
    late: float = option(0.0, "observe from this fraction of the movement on, in [0, 0.5] (default %(default)s)")

    def __post_init__(self) -> None:
        check_range(self, "reaches", hi=len(GOAL_TEST_REACHES))
        if not 0.0 <= self.late <= 0.5:
            raise ValueError(f"late must be in [0, 0.5]; got {self.late!r}")


def score_reach(seed: int, late: float = 0.0) -> dict[str, Any]:
    """One reach's predictions at :data:`FRACTIONS` of its movement, by the inference and the tracker."""
    panel = default_params().panel
    layout = default_layout(panel)
    rng = np.random.default_rng(seed)
    button, reach = sample_button_reach(rng, layout, panel)
    t = np.arange(0.0, reach.contact_time + 1e-9, PERIOD)
    y = reach.position(t) + rng.normal(0.0, NOISE, (len(t), 3))
    span = reach.contact_time - reach.onset
    keep = t >= (reach.onset + late * span - 1e-12 if late > 0 else 0.0)
    t, y = t[keep], y[keep]
    goal = GoalInference(layout.positions, noise=NOISE)
    tracker = TrackerBatch(panel, noise=NOISE, time_scale=tracker_time_scale(3), onset="detect")
    at = reach.onset + np.array(FRACTIONS) * span
    rows: list[tuple[float, ...]] = []
    for ti, yi in zip(t, y, strict=True):
        clock = np.array([ti - t[0]])  # the observations' clock starts at the first one
        goal.observe(clock, yi[None])
        tracker.observe(clock, yi[None])
        while len(rows) < len(at) and ti >= at[len(rows)] - 1e-9:
            post = goal.posterior[0]
            rows.append(
                (
                    float(np.argmax(post) == button),
                    float(post.max()),
                    float(layout.nearest(tracker.pc[0]) == button),
                    float(np.linalg.norm(goal.pc[0] - reach.contact_point)),
                    float(np.linalg.norm(tracker.pc[0] - reach.contact_point)),
                    abs(float(goal.tc[0]) + t[0] - reach.contact_time),
                    abs(float(tracker.tc[0]) + t[0] - reach.contact_time),
                )
            )
    return {
        "at": np.array(rows),
        "goal_switch": bool(np.isfinite(goal.switched_at[0])),
        "tracker_switch": bool(np.isfinite(tracker.switched_at[0])),
    }


def _mm(x: np.ndarray, scale: float = 1000.0) -> str:
    return f"{scale * np.nanmedian(x):.0f} ({scale * np.nanpercentile(x, 90):.0f})"


def bench_goal(config: GoalConfig) -> dict[str, Any]:
    """Print the table of ``config``; return its figures (shares, errors in m and s, switch rates)."""
    seeds = range(config.seed, config.seed + config.reaches)
    scored = [score_reach(s, config.late) for s in tqdm(seeds, desc="reaches", leave=False)]
    at = np.stack([r["at"] for r in scored])  # (reaches, fractions, 7)
    goal_false = float(np.mean([r["goal_switch"] for r in scored]))
    tracker_false = float(np.mean([r["tracker_switch"] for r in scored]))
    observed = "from t = 0 (the go signal)" if config.late == 0 else f"from {config.late:g} of the movement on"
    print(
        f"Goal inference (hfm_env.goal.GoalInference) beside today's tracker (TrackerBatch, onset detect, difficulty "
        f"3's time scale), {config.reaches} human-like reaches to random buttons of the default layout (39 buttons), "
        f"one per seed {seeds.start}-{seeds.stop - 1} (training.seeds.GOAL_TEST_REACHES), observed every "
        f"{1000 * PERIOD:g} ms with N(0, {1000 * NOISE:g} mm) noise {observed}; errors median (p90).\n"
    )
    print(
        "| movement | right button, inference | mean p(most probable) | right button, tracker (nearest) "
        "| contact point error (mm), inference | tracker | contact time error (ms), inference | tracker |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for k, f in enumerate(FRACTIONS):
        a = at[:, k]
        print(
            f"| {100 * f:.0f} % | {100 * a[:, 0].mean():.1f} % | {a[:, 1].mean():.3f} | {100 * a[:, 2].mean():.1f} % "
            f"| {_mm(a[:, 3])} | {_mm(a[:, 4])} | {_mm(a[:, 5])} | {_mm(a[:, 6])} |"
        )
    print(
        f"\nFalse switch detections (no reach switches target): inference {100 * goal_false:.1f} % of reaches, "
        f"tracker {100 * tracker_false:.1f} %."
    )
    return {
        "fractions": list(FRACTIONS),
        "right": at[:, :, 0].mean(axis=0).tolist(),
        "mean_probability": at[:, :, 1].mean(axis=0).tolist(),
        "tracker_right": at[:, :, 2].mean(axis=0).tolist(),
        "point_error_median": np.median(at[:, :, 3], axis=0).tolist(),
        "tracker_point_error_median": np.median(at[:, :, 4], axis=0).tolist(),
        "time_error_median": np.nanmedian(at[:, :, 5], axis=0).tolist(),
        "tracker_time_error_median": np.median(at[:, :, 6], axis=0).tolist(),
        "false_switches": goal_false,
        "tracker_false_switches": tracker_false,
    }
