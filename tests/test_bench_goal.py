"""``hfm bench goal``: the table's figures on a few development reaches, and its settings' checks."""

from __future__ import annotations

import pytest

from training.bench.goal import FRACTIONS, GoalConfig, bench_goal
from training.seeds import GOAL_DEV_REACHES


def test_bench_goal_scores_both_predictors_on_the_same_reaches(capsys):
    out = bench_goal(GoalConfig(reaches=8, seed=GOAL_DEV_REACHES.start + 1000))
    table = capsys.readouterr().out
    assert sum(line.startswith("|") for line in table.splitlines()) == 2 + len(FRACTIONS)  # header, rule, rows
    assert len(out["right"]) == len(FRACTIONS)
    assert all(0.0 <= v <= 1.0 for v in out["right"] + out["tracker_right"] + out["mean_probability"])
    # late in the reach the inference names the button and its point error is 0
    assert out["right"][-1] == 1.0 and out["point_error_median"][-1] == 0.0
    assert 0.0 <= out["false_switches"] <= 1.0


@pytest.mark.parametrize(("field", "value"), [("late", 0.7), ("reaches", 0)])
def test_bench_goal_refuses_bad_settings(field, value):
    with pytest.raises(ValueError, match=field):
        GoalConfig(**{field: value})
