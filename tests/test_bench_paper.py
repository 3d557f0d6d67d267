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
    assert "The neural regressor (neural_100x25.safetensors" in text and "| neural | full |" in text
    for fig in ("fig12.png", "fig13.png", "fig14.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    assert "Table 7" in capsys.readouterr().out


def test_bench_compare_small(tmp_path, capsys):
    out = tmp_path / "bc"
    args = ["bench", "compare", "--inputs", "3", "--episodes", "1", "--replan-episodes", "1", "--out", str(out)]
    assert main(args) == 0
    text = (out / "compare.md").read_text()
    for row in ("global NLP (cold, 4 starts)", "CM-k-NN", "CM-LWR", "neural (100x25)", "neural (re-planning)"):
        assert f"| {row}" in text
    assert "| min-jerk (fixed time), unverified |" in text and "SB3 agent" in text
    assert text.count("| paper (") == 13 and "| re-planning (" in text
    assert (out / "ef_vs_tt.png").read_bytes()[:4] == b"\x89PNG"
    assert "eF mean" in capsys.readouterr().out
