"""Reach files (``hfm_env.replay``'s CSV format): writing them, and the shipped example.

``python -m training.data.reach_files`` writes the example files shipped in ``hfm_env/assets/``:

* ``human_reaches.csv``: :data:`EXAMPLE_REACHES` reaches of the human-like hand model over
  HFM-v0's geometry (``sample_human_reach``, difficulty 1, the first seeds of
  :data:`training.seeds.HAND_EXAMPLE_REACHES`);
* ``cockpit_reaches.csv``: :data:`COCKPIT_EXAMPLE_REACHES` reaches of the same model from HFM-v0's
  rest points to buttons of the default cockpit layout (``hfm_env.buttons.sample_button_reach``,
  the next seeds), with the ``button`` column (for ``HFMCockpit-v0``, ``hand="replay"``);

each sampled at 120 Hz like a VR tracker from the go signal (t = 0) to the contact (the last
sample, at the contact time exactly), in the env's world frame (m).

Units: m, s.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from hfm_env.buttons import default_layout, sample_button_reach
from hfm_env.human import HumanReach, sample_human_reach
from hfm_env.model import default_params
from planners.database import atomic_write_text
from training.seeds import HAND_EXAMPLE_REACHES

#: the sampling rate of written reaches (Hz)
RATE = 120.0
EXAMPLE_REACHES = 20
COCKPIT_EXAMPLE_REACHES = 16
EXAMPLE = Path(__file__).resolve().parents[2] / "hfm_env" / "assets" / "human_reaches.csv"
COCKPIT_EXAMPLE = EXAMPLE.with_name("cockpit_reaches.csv")


def samples(reach: HumanReach, rate: float = RATE) -> tuple[np.ndarray, np.ndarray]:
    """The reach's times (s) from t = 0 every ``1 / rate`` s, then its contact time, and its positions (m)."""
    tc = reach.contact_time
    t = np.arange(0.0, tc, 1.0 / rate)
    t = np.append(t[t < tc - 1e-6], tc)
    return t, reach.position(t)


def write_reaches(path: str | Path, reaches: Iterable[tuple[np.ndarray, np.ndarray, int | None]]) -> None:
    """Write ``(t (s), p (m), button)`` reaches as a reach file, atomically; ids 0, 1, ... in order (1 us, 1 um)."""
    lines = ["reach,t,x,y,z,button"]
    for i, (t, p, button) in enumerate(reaches):
        b = "" if button is None else str(int(button))
        lines += [
            f"{i},{ti:.6f},{x:.6f},{y:.6f},{z:.6f},{b}" for ti, (x, y, z) in zip(t.tolist(), p.tolist(), strict=True)
        ]
    atomic_write_text(Path(path), "\n".join(lines) + "\n")


def example_reaches(n: int = EXAMPLE_REACHES, difficulty: int = 1) -> list[HumanReach]:
    """The example file's reaches (one per seed of ``HAND_EXAMPLE_REACHES``)."""
    return [sample_human_reach(np.random.default_rng(s), difficulty) for s in HAND_EXAMPLE_REACHES[:n]]


def cockpit_example_reaches(n: int = COCKPIT_EXAMPLE_REACHES) -> list[tuple[int, HumanReach]]:
    """The cockpit example file's (button, reach) pairs (one per seed of ``HAND_EXAMPLE_REACHES``, after
    the HFM-v0 example's)."""
    panel = default_params().panel
    layout = default_layout(panel)
    seeds = HAND_EXAMPLE_REACHES[EXAMPLE_REACHES : EXAMPLE_REACHES + n]
    return [sample_button_reach(np.random.default_rng(s), layout, panel) for s in seeds]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else EXAMPLE
    write_reaches(out, ((*samples(r), None) for r in example_reaches()))
    print(f"wrote {EXAMPLE_REACHES} reaches to {out}")
    cockpit = Path(argv[1]) if len(argv) > 1 else COCKPIT_EXAMPLE
    write_reaches(cockpit, ((*samples(r), b) for b, r in cockpit_example_reaches()))
    print(f"wrote {COCKPIT_EXAMPLE_REACHES} reaches to {cockpit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
