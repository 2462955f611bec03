"""What machine a benchmark ran on (printed beside every number it reports)."""
from __future__ import annotations

import platform
from pathlib import Path

from windowcount.hardware import VECTOR_FLAGS, cpu_flags  # noqa: F401  (re-exported for the benchmarks)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
