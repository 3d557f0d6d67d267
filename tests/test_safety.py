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


# ISO/TS 15066:2016, written out here independently of hfm_env/safety.py: Table A.2's maximum
# permissible quasi-static pressure (N/cm^2) of the body region each entry stands for (transient
# contact: twice that, and 1 N/cm^2 = 0.01 N/mm^2), Table A.3's effective spring constant (N/mm)
# and effective mass (kg) of its body region.
ISO_TABLE = {
    "palm": ("palm, dominant hand", 260, 75.0, 0.6),
    "back_of_hand": ("back of the hand, dominant", 200, 75.0, 0.6),
    "forefinger_pad": ("forefinger pad, dominant", 300, 75.0, 0.6),
    "lower_arm": ("forearm muscle", 180, 40.0, 2.0),
    "upper_arm": ("deltoid muscle", 190, 30.0, 3.0),
    "chest": ("sternum", 120, 25.0, 40.0),
}


@pytest.mark.parametrize("name", sorted(ISO_TABLE))
def test_body_regions_are_iso_ts_15066s(name):
    _, quasi_static, k, m_h = ISO_TABLE[name]
    region = BODY_REGIONS[name]
    assert region.p_max == pytest.approx(2 * quasi_static / 100.0, rel=1e-12)
    assert (region.k, region.m_h) == (k, m_h)
    # and the speed limit follows Eq. (1) from them
    mu = 1.0 / (1.0 / m_h + 1.0 / 20.0)
    assert max_relative_speed(name) == pytest.approx(2 * quasi_static / 100.0 * 100.0 / math.sqrt(mu * k * 1e3))


def test_the_table_has_no_region_the_test_does_not_know():
    assert set(BODY_REGIONS) == {*ISO_TABLE, "hand"}
    assert (HAND.p_max, HAND.k, HAND.m_h) == (3.9, 75.0, 0.6)  # the paper's Table 3


@pytest.mark.parametrize("field", ["p_max", "k", "m_h"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_region_with_a_bad_number_is_refused(field, bad):
    from dataclasses import replace

    region = replace(HAND, **{field: bad})
    with pytest.raises(ValueError, match=field):
        max_relative_speed(region)
