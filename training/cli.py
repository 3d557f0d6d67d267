"""The ``hfm`` console script: one parser gathering every layer's sub-commands."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from hfm_env import __version__
from hfm_env import cli as env_cli
from planners import cli as planner_cli


def info() -> dict[str, Any]:
    """All fields of ``hfm info --json``: the robot's, then the upper layers'."""
    return {**env_cli.robot_info(), **planner_cli.planner_info()}


def build_parser() -> argparse.ArgumentParser:
    """The ``hfm`` argument parser with all sub-commands."""
    parser = argparse.ArgumentParser(
        prog="hfm",
        description="Real-time optimal trajectory generation for the haptic feedback manipulator (HFM).",
    )
    parser.add_argument("--version", action="version", version=f"hfm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    env_cli.register(sub, info_fn=info)
    planner_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hfm``; returns the exit status."""
    args = build_parser().parse_args(argv)
    return env_cli.run(args)


if __name__ == "__main__":
    sys.exit(main())
