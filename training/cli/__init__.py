"""The ``hfm`` command line: one parser, one sub-command per task; ``hfm --help`` lists them all.

=========================  ==========================================================
module                     sub-commands
=========================  ==========================================================
:mod:`training.cli.robot`     ``info``, ``sample``, ``workspace``
:mod:`training.cli.planning`  ``solve``, ``plan``, ``build-db``, ``build-replan-db``,
                              ``build-beta-db``, ``table5``, ``calibrate``, ``curves``
:mod:`training.cli.bench`     ``bench nlp | paper | compare | time | reach | env | soak | beta``
:mod:`training.cli.learning`  ``train-regressor``, ``train-rl``, ``rollout``
=========================  ==========================================================

Exit status: 0 success; 1 an infeasible request (``solve`` and ``plan`` with one request);
2 invalid input (a :class:`ValueError`: a bad value, a corrupted file, a locked output) or a
file the command cannot open or write (an :class:`OSError`), with a one-line message on
stderr and no traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys

from hfm_env import __version__
from training.cli import bench, learning, planning, robot
from training.config import ConfigParser


def build_parser() -> argparse.ArgumentParser:
    """The ``hfm`` argument parser with all sub-commands."""
    parser = argparse.ArgumentParser(
        prog="hfm", description="Real-time optimal trajectory generation for the haptic feedback manipulator (HFM)."
    )
    parser.add_argument("--version", action="version", version=f"hfm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=ConfigParser)
    robot.register(sub)
    planning.register(sub)
    bench.register(sub)
    learning.register(sub)
    return parser


#: exit status of a request that has no feasible trajectory, and of invalid input or an unusable file
EXIT_INFEASIBLE, EXIT_INVALID = 1, 2

#: options taking comma-separated numbers that may start with a minus sign
VECTOR_OPTIONS = ("--q0", "--qc", "--qd0")


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--q0 -0.3,0.2,-1`` -> ``--q0=-0.3,0.2,-1`` (argparse takes ``-0.3,...`` for an option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if tok in VECTOR_OPTIONS and nxt is not None and nxt.startswith("-") and nxt[1:2] in set("0123456789."):
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def run(args: argparse.Namespace) -> int:
    """Run a parsed sub-command, turning :class:`ValueError` and :class:`OSError` into a one-line error (exit 2)."""
    name = " ".join(x for x in (args.command, getattr(args, "what", None)) if x)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"hfm {name}: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:  # a file the command cannot open or write (permissions, a full disk, ...)
        print(f"hfm {name}: error: {exc}", file=sys.stderr)
        return EXIT_INVALID


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hfm``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if hasattr(signal, "SIGPIPE"):  # `hfm table5 | head` ends quietly, like other command-line tools
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    args = build_parser().parse_args(_join_negative_values(argv))
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
