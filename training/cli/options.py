"""Small helpers the sub-command modules share."""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import io
import os
import pathlib
import platform
import subprocess
import sys
from collections.abc import Callable, Iterator
from typing import Any

#: the packages whose versions every report header records (distribution names)
REPORT_PACKAGES = ("numpy", "scipy", "casadi", "mujoco", "torch", "gymnasium", "stable-baselines3")
_REPO = pathlib.Path(__file__).resolve().parents[2]


def pick(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """The named options of a parsed command line, as keyword arguments.

    Examples
    --------
    >>> pick(argparse.Namespace(seed=3, out="x", other=1), "seed", "out")
    {'seed': 3, 'out': 'x'}
    """
    return {name: getattr(args, name) for name in names}


class _Tee(io.TextIOBase):
    """A text stream writing to several streams."""

    def __init__(self, *streams: Any) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _git_commit() -> str:
    """The checkout's commit (short hash, "+ uncommitted changes" when tracked files differ), or "unknown"."""
    try:
        run = {"cwd": _REPO, "capture_output": True, "text": True, "timeout": 10, "check": True}
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], **run).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head} + uncommitted changes" if dirty else head


def run_environment() -> dict[str, Any]:
    """What a report was made on: the CPU, its cores, the package versions and the git commit.

    Returns
    -------
    dict
        ``cpu`` (model name), ``cores`` (``os.cpu_count()``), ``usable_cores`` (this process's
        affinity), ``platform``, ``python``, ``packages`` (distribution name -> version, or
        "not installed", for each of ``REPORT_PACKAGES``) and ``commit`` (see :func:`_git_commit`).
    """
    packages = {}
    for name in REPORT_PACKAGES:
        try:
            packages[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            packages[name] = "not installed"
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "packages": packages,
        "commit": _git_commit(),
    }


def report_header(env: dict[str, Any] | None = None) -> str:
    """The first line of every ``--report`` file: :func:`run_environment` in words (markdown).

    Examples
    --------
    >>> env = {"cpu": "X", "cores": 2, "usable_cores": 2, "platform": "P", "python": "3.12.0",
    ...        "packages": {"numpy": "2.0"}, "commit": "abc"}
    >>> report_header(env)
    'Machine: X, 2 cores (2 usable), P. Software: Python 3.12.0, numpy 2.0. Code: git commit abc.'
    """
    env = run_environment() if env is None else env
    versions = ", ".join(f"{name} {version}" for name, version in env["packages"].items())
    return (
        f"Machine: {env['cpu']}, {env['cores']} cores ({env['usable_cores']} usable), {env['platform']}. "
        f"Software: Python {env['python']}, {versions}. Code: git commit {env['commit']}."
    )


@contextlib.contextmanager
def _report(path: str | None) -> Iterator[None]:
    """Copy stdout into ``path`` (nothing when None), after a header line (:func:`report_header`), atomically."""
    if path is None:
        yield
        return
    from planners.database import atomic_write_text

    buffer = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, buffer)):
        print(report_header())
        print()
        yield
    # written whole when the command has finished (a failed or interrupted run leaves the old
    # report), and after anything the command wrote itself to the same path
    atomic_write_text(pathlib.Path(path), buffer.getvalue())


def with_report(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``run`` with its stdout copied to ``args.report`` (when given), after :func:`report_header`."""

    def wrapped(args: argparse.Namespace) -> int:
        with _report(args.report):
            return run(args)

    wrapped.writes_report_header = True  # type: ignore[attr-defined]
    return wrapped


def add_report(p: argparse.ArgumentParser, run: Callable[[argparse.Namespace], int]) -> None:
    """Give ``p`` the option ``--report FILE`` and make ``run`` its command (its stdout copied to FILE)."""
    p.add_argument(
        "--report",
        metavar="FILE",
        help="also write the printed tables to FILE (markdown), after a line naming the machine, the package "
        "versions and the git commit",
    )
    p.set_defaults(func=with_report(run))
