"""HFM-v0 with the default hand replays its golden episodes (``tests/golden_episodes.py``).

The golden file was recorded before the hand became a part (commit f619361); on the CPU that
recorded it the replay is bit-identical (checked once when the file was made). The test allows a
tolerance far below anything physical (1e-6 in the file's units: m, rad, s, reward), so that
another CPU or BLAS passes: the episodes run 40-60 periods of feedback control and their last
bits differ across machines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from golden_episodes import record

GOLDEN = Path(__file__).parent / "data" / "golden_hfm_v0.npz"


@pytest.mark.recorded
def test_the_default_hand_replays_the_golden_episodes():
    golden = np.load(GOLDEN)
    now = record()
    assert set(now) == set(golden.files)
    for key in golden.files:
        np.testing.assert_allclose(now[key], golden[key], rtol=0, atol=1e-6, err_msg=key)
