"""ISO/TS 15066 speed limit, Eq. (1)-(2)."""

from __future__ import annotations

import math

import pytest

from hfm_env.safety import BODY_REGIONS, HAND, max_relative_speed, reduced_mass


def test_paper_table3_gives_1_86_m_per_s(params):
    v = max_relative_speed(HAND, robot_mass=20.0, contact_area=100.0)
    assert v == pytest.approx(1.86, abs=0.01)  # the paper prints 1.86
    # closed form by hand: 390 N / sqrt(0.5825 kg * 75000 N/m)
    mu = 1.0 / (1.0 / 0.6 + 1.0 / 20.0)
    assert v == pytest.approx(3.9 * 100.0 / math.sqrt(mu * 75e3), rel=1e-12)
    # the model's Vs is this very number, read from the MJCF's m_R and A
    assert params.v_max_ee == pytest.approx(v, rel=1e-12)
    assert max_relative_speed("hand") == pytest.approx(v, rel=1e-12)


def test_trends():
    # heavier robot -> lower limit; larger area -> proportionally higher; stiffer region -> lower
    assert max_relative_speed(HAND, 40.0) < max_relative_speed(HAND, 20.0)
    assert max_relative_speed(HAND, 20.0, 200.0) == pytest.approx(2 * max_relative_speed(HAND, 20.0, 100.0))
    assert reduced_mass(0.6, 1e9) == pytest.approx(0.6)
    for region in BODY_REGIONS.values():
        assert max_relative_speed(region) > 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot_mass": 0.0}, r"m_r must be in \(0, inf\) kg; got 0.0"),
        ({"robot_mass": float("nan")}, "m_r must be in"),
        ({"contact_area": -1.0}, r"contact_area must be in \(0, inf\) mm\^2"),
        ({"region": "elbowpit"}, "region must be one of"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        max_relative_speed(**kwargs)
