"""Build-once cache of compiled casadi code (shared by the env's feed-forward and the planners).

Generated C is compiled into a shared library under the cache folder
(``$HFM_CACHE_DIR``, default ``~/.cache/hfm``), named by a hash of everything
that shapes the code (model digest, options, casadi version, this project's
code version). A second process, or a second session on the same machine, loads
the library instead of compiling again. Where no C compiler exists,
:func:`compile_cached` returns ``None`` and callers fall back to casadi's
virtual machine (slower), with a warning.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import casadi as ca

#: bump when generated code changes for reasons the key does not see
CODE_VERSION = "2"


@contextlib.contextmanager
def in_folder(folder: pathlib.Path) -> Iterator[None]:
    """Run a block with ``folder`` as the working directory (casadi writes C files there)."""
    old = os.getcwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(old)


def generate_c(fn: ca.Function, path: pathlib.Path) -> None:
    """Write the C code of ``fn`` (and its dependencies) to ``path``."""
    cg = ca.CodeGenerator(path.name)
    cg.add(fn)
    with in_folder(path.parent):
        cg.generate()


def cache_dir() -> pathlib.Path:
    """The folder holding compiled libraries (``$HFM_CACHE_DIR`` or ``~/.cache/hfm``)."""
    root = os.environ.get("HFM_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "hfm")
    return pathlib.Path(root)


def compiler() -> str | None:
    """The C compiler to use (``$CC``, else ``cc``/``gcc``/``clang`` on PATH), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def cache_key(**parts: Any) -> str:
    """Stable hash of the keyword parts (JSON-serialisable) plus casadi and code versions."""
    blob = json.dumps({**parts, "casadi": ca.__version__, "code": CODE_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def compile_cached(
    name: str, key: str, write_c: Callable[[pathlib.Path], None], flags: str = "-O2"
) -> pathlib.Path | None:
    """Shared library ``<cache>/<name>-<key>.so``, compiled once from the C that ``write_c`` writes.

    Parameters
    ----------
    name : str
        Library stem.
    key : str
        Hash from :func:`cache_key`.
    write_c : callable
        Called with a ``.c`` path in a temporary folder; must write the source there.
    flags : str
        Optimisation flags for the compiler.

    Returns
    -------
    pathlib.Path or None
        The library, or None when no compiler is available or compiling failed
        (a warning says why).
    """
    lib = cache_dir() / f"{name}-{key}.so"
    if lib.is_file():
        return lib
    cc = compiler()
    if cc is None or os.environ.get("HFM_NO_COMPILE"):
        warnings.warn(
            f"no C compiler found (or HFM_NO_COMPILE set): {name} runs in casadi's virtual machine, "
            "several times slower",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        src = pathlib.Path(tmp) / f"{name}.c"
        write_c(src)
        out = pathlib.Path(tmp) / f"{name}.so"
        cmd = [cc, "-fPIC", "-shared", flags, str(src), "-o", str(out), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            warnings.warn(
                f"compiling {name} failed ({' '.join(cmd)}): {res.stderr.strip()[:500]}; "
                "using casadi's virtual machine",
                RuntimeWarning,
                stacklevel=3,
            )
            return None
        os.replace(out, lib)  # atomic: concurrent builders never see a half-written library
    return lib
