"""Button layouts (hfm_env.buttons): the default cockpit layout, files and arrays, bad layouts."""

from __future__ import annotations

import numpy as np
import pytest

from hfm_env.buttons import DEFAULT_GROUPS, default_layout, from_positions, load_layout, sample_button_reach
from hfm_env.kinematics import inverse_kinematics
from hfm_env.model import default_params

PANEL = default_params().panel


def test_the_default_layout_is_groups_of_small_buttons_on_the_panel():
    layout = default_layout(PANEL)
    assert len(layout) == sum(c * r for _, _, _, (c, r) in DEFAULT_GROUPS) == 39
    rel = layout.positions - PANEL.center
    np.testing.assert_allclose(rel @ PANEL.normal, 0.0, atol=1e-12)
    assert np.all(np.abs(rel @ PANEL.u_axis) <= PANEL.half_width)
    assert np.all(np.abs(rel @ PANEL.v_axis) <= PANEL.half_height)
    assert 0.04 - 1e-9 <= layout.pitch() <= 0.06 and layout.width == 0.02
    assert set(layout.groups) == {g[0] for g in DEFAULT_GROUPS}
    # every button is reachable inside the joint limits
    assert np.isfinite(inverse_kinematics(layout.positions)).all()
    # the nearest button of each centre is itself
    assert (layout.nearest(layout.positions) == np.arange(len(layout))).all()


def test_a_layout_round_trips_through_csv_and_npy(tmp_path):
    layout = default_layout(PANEL)
    csv = tmp_path / "b.csv"
    csv.write_text(
        "x,y,z,group\n"
        + "".join(
            f"{float(x)!r},{float(y)!r},{float(z)!r},{g}\n"
            for (x, y, z), g in zip(layout.positions, layout.groups, strict=True)
        )
    )
    again = load_layout(csv, PANEL)
    np.testing.assert_allclose(again.positions, layout.positions, atol=1e-15)
    assert again.groups == layout.groups
    np.save(tmp_path / "b.npy", layout.positions)
    np.testing.assert_allclose(load_layout(tmp_path / "b.npy", PANEL).positions, layout.positions, atol=1e-15)
    np.testing.assert_allclose(load_layout(layout.positions[:3], PANEL).positions, layout.positions[:3])
    assert len(load_layout(None, PANEL)) == 39


@pytest.mark.parametrize(
    ("shift", "match"),
    [
        (lambda p: p + 0.01 * PANEL.normal, "off the panel plane"),
        (lambda p: p + 0.5 * PANEL.u_axis, "outside the panel"),
        (lambda p: np.vstack([p, p[:1] + 0.005 * PANEL.u_axis]), "overlap"),
        (lambda p: p[:, :2], "shape"),
        (lambda p: np.where(np.arange(len(p))[:, None] == 2, np.nan, p), "button 2 is not finite"),
    ],
)
def test_bad_layouts_are_refused_naming_the_button(shift, match):
    with pytest.raises(ValueError, match=match):
        from_positions(shift(default_layout(PANEL).positions[:5]), PANEL)


def test_a_malformed_layout_file_names_its_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0.42,0,0.72\n0.4,oops,0.7\n")
    with pytest.raises(ValueError, match="line 3"):
        load_layout(bad, PANEL)
    bad.write_text("x,y\n0.42,0\n")
    with pytest.raises(ValueError, match="missing"):
        load_layout(bad, PANEL)


def test_a_button_reach_ends_on_its_button():
    layout = default_layout(PANEL)
    button, reach = sample_button_reach(np.random.default_rng(1_500_000), layout, PANEL)
    np.testing.assert_allclose(reach.position(reach.contact_time), layout.positions[button], atol=1e-9)
    assert 0.25 < np.linalg.norm(reach.start - reach.contact_point) < 0.8
