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


def check_memory(needed: float, what: str, hint: str = "", error: type[Exception] | None = None) -> None:
    """Raise `error` (default InputError) before any work when `what` would need `needed` bytes, more than half
    the memory available; `hint` says what to change."""
    from bff_jax.errors import InputError

    available = available_bytes()
    if needed > available / 2:
        tail = f"; {hint}" if hint else ""
        raise (error or InputError)(
            f"{what} would need about {needed / 1e9:.3g} GB, more than half of the {available / 1e9:.1f} GB "
            f"available{tail}"
        )
