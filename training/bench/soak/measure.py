"""What the soak reads of the process and the machine: resident memory, latency percentiles, the machine line."""

from __future__ import annotations

import os
import platform
import sys
from typing import Any

import numpy as np


def rss_mib() -> float:
    """Resident memory of this process (MiB): ``VmRSS`` of ``/proc/self/status``.

    Where ``/proc`` is missing, the peak resident size of :func:`resource.getrusage`.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def machine() -> dict[str, Any]:
    """Cores, CPU model, load and Python of this machine (for the headers)."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "cpu": model,
        "load_1min": load,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def machine_line(m: dict[str, Any]) -> str:
    """The header line of the machine ``m`` (see :func:`machine`)."""
    return (
        f"machine: {m['cores']} cores ({m['usable_cores']} usable, shared), {m['cpu']}, "
        f"1-min load {m['load_1min']:.2f} at start, Python {m['python']}"
    )


def pct(a: Any, q: float) -> float:
    """The ``q``-th percentile of the latencies ``a`` (NaN when there are none)."""
    a = np.asarray(a, dtype=float)
    return float(np.percentile(a, q)) if a.size else float("nan")
