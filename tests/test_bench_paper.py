"""``hfm bench paper`` runs end to end on a tiny input set and writes its tables and figures."""

from __future__ import annotations

from training.cli import main


def test_bench_paper_small(tmp_path, capsys, planner):
    out = tmp_path / "bp"
    assert main(["bench", "paper", "--inputs", "4", "--k-max", "3", "--out", str(out)]) == 0
    text = (out / "tables.md").read_text()
    for heading in (
        "Table 7",
        "Table 6",
        "Table 8",
        "Fig. 13, CM-k-NN), refinement none",
        "Fig. 14, CM-LWR), refinement full",
    ):
        assert heading in text
    assert "| 100x25 | feasibility |" in text and "| 20x5 | full |" in text
    for fig in ("fig12.png", "fig13.png", "fig14.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    assert "Table 7" in capsys.readouterr().out
