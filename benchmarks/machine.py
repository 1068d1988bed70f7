"""The machine a benchmark ran on, written beside its numbers (benchmarks.run, b10_programme)."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import exudyn

import torsim


def machine() -> dict:
    """The processor, its cores, Python, the platform, and the torsim and Exudyn versions."""
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu or platform.processor(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "torsim": torsim.__version__,
        "exudyn": exudyn.config.Version(),
    }
