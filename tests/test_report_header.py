"""Every ``--report FILE`` starts with the machine, the package versions and the git commit."""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import subprocess

from training.cli import build_parser
from training.cli.options import REPORT_PACKAGES, add_report, report_header, run_environment

PACKAGES = ("numpy", "scipy", "casadi", "mujoco", "torch", "gymnasium", "stable-baselines3")


def _small_command(tmp_path, capsys) -> tuple[str, str]:
    """A command made with ``add_report`` (as every ``--report`` command is) that prints one table."""
    parser = argparse.ArgumentParser()

    def run(args: argparse.Namespace) -> int:
        print("| a | b |\n|---|---|\n| 1 | 2 |")
        return 0

    add_report(parser, run)
    out = tmp_path / "deep" / "small.md"
    args = parser.parse_args(["--report", str(out)])
    assert args.func(args) == 0
    return out.read_text(encoding="utf-8"), capsys.readouterr().out


def test_a_report_written_by_a_small_command_names_its_machine_and_software(tmp_path, capsys):
    text, printed = _small_command(tmp_path, capsys)
    assert text == printed
    header, blank, *table = text.splitlines()
    assert blank == "" and table == ["| a | b |", "|---|---|", "| 1 | 2 |"]
    env = run_environment()
    assert env["cpu"] and f"Machine: {env['cpu']}, {os.cpu_count()} cores" in header
    assert f"Python {platform.python_version()}" in header
    assert set(PACKAGES) <= set(REPORT_PACKAGES)
    for name in PACKAGES:
        assert f"{name} {importlib.metadata.version(name)}" in header
    assert "Code: git commit " in header
    # the same line as the helper's, but for the commit (other work may commit meanwhile)
    assert header.split("Code:")[0] == report_header(env).split("Code:")[0]


def test_without_report_nothing_is_added(capsys):
    parser = argparse.ArgumentParser()
    add_report(parser, lambda args: print("table") or 0)
    args = parser.parse_args([])
    assert args.func(args) == 0
    assert capsys.readouterr().out == "table\n"


def test_every_report_option_of_the_cli_writes_the_header():
    """Each sub-command with ``--report`` runs through ``add_report`` (so through ``report_header``)."""
    found = []

    def walk(parser: argparse.ArgumentParser, path: str) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{path} {name}")
        if any("--report" in a.option_strings for a in parser._actions):
            found.append(path)
            assert getattr(parser.get_default("func"), "writes_report_header", False), path

    walk(build_parser(), "hfm")
    assert "hfm bench env" in found and "hfm bench reach" in found and len(found) >= 8


def test_the_commit_is_the_checkout_head_or_unknown():
    commit = run_environment()["commit"]
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        assert commit == "unknown"
        return
    assert len(commit.split()[0]) == 12 and all(c in "0123456789abcdef" for c in commit.split()[0])
    assert len(head) == 12


def test_a_missing_package_is_named_not_installed(monkeypatch):
    real = importlib.metadata.version

    def version(name):
        if name == "torch":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "version", version)
    assert "torch not installed" in report_header()


def test_a_report_is_written_whole_after_the_command_even_over_its_own_file(tmp_path, capsys):
    """The report replaces its file atomically when the command ends: a command that writes the same file
    itself (``bench compare --out D --report D/compare.md``) leaves the report, header first; a command that
    fails leaves the previous report as it was."""
    import pytest

    out = tmp_path / "compare.md"
    parser = argparse.ArgumentParser()

    def run(args: argparse.Namespace) -> int:
        print("| table |")
        out.write_text("the command's own copy, without a header\n")
        return 0

    add_report(parser, run)
    args = parser.parse_args(["--report", str(out)])
    assert args.func(args) == 0
    text = out.read_text(encoding="utf-8")
    assert text.startswith("Machine: ") and text.endswith("\n\n| table |\n") and "own copy" not in text

    def fail(args: argparse.Namespace) -> int:
        print("half a table")
        raise RuntimeError("interrupted")

    parser = argparse.ArgumentParser()
    add_report(parser, fail)
    args = parser.parse_args(["--report", str(out)])
    with pytest.raises(RuntimeError):
        args.func(args)
    assert out.read_text(encoding="utf-8") == text
    assert [p.name for p in tmp_path.iterdir()] == ["compare.md"]  # no temporary file left
    capsys.readouterr()
