"""casadi code generation for the planners: the build-once cache (:mod:`hfm_env.codegen`, re-exported
here) and :func:`quiet_stdout` for qpOASES's banner."""

from __future__ import annotations

import contextlib
import io
import os
import sys
from collections.abc import Iterator

from hfm_env.codegen import (  # noqa: F401  (the planners' names for the shared cache)
    CODE_VERSION,
    cache_dir,
    cache_key,
    compile_cached,
    compiler,
    generate_c,
    in_folder,
)

_DEVNULL: int | None = None


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence stdout for the block, at the Python and at the C level.

    qpOASES prints a licence banner when it is set up and error lines for QPs it
    cannot solve (through casadi, into Python's ``sys.stdout``, or straight to file
    descriptor 1), which would corrupt the JSON that ``hfm solve --json`` writes.
    """
    global _DEVNULL
    sink = io.StringIO()
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (e.g. captured by a test runner)
        with contextlib.redirect_stdout(sink):
            yield
        return
    if _DEVNULL is None:
        _DEVNULL = os.open(os.devnull, os.O_WRONLY)
    saved = os.dup(fd)
    os.dup2(_DEVNULL, fd)
    try:
        with contextlib.redirect_stdout(sink):
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
