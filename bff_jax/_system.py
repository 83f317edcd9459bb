"""What the machine has: memory the kernel says is available."""

from __future__ import annotations

import os
from pathlib import Path


def proc_mb(path: str, key: str) -> float | None:
    """A kB field of a Linux /proc file in MB; None where there is none (not Linux)."""
    file = Path(path)
    if file.exists():
        for line in file.read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024
    return None


def available_bytes() -> float:
    """Memory available to new allocations (Linux MemAvailable, else free physical pages); infinite where unknown."""
    mb = proc_mb("/proc/meminfo", "MemAvailable")
    if mb is not None:
        return mb * 2**20
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return float("inf")
