"""Small file helpers: atomic writes, strict JSON."""

from __future__ import annotations

import contextlib
import glob
import math
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside `path`; rename it onto `path` on success.

    A crash or exception leaves `path` as it was, never half-written, and the
    temporary is removed. A temporary a killed process (SIGKILL) could not
    remove, `.<name>.*.tmp` (the name cut to 239 characters), is removed by
    the next write of the same path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix = temp_prefix(path)
    for stale in path.parent.glob(f"{glob.escape(prefix)}*.tmp"):
        with contextlib.suppress(FileNotFoundError):
            stale.unlink()
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes the file private; give it the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


# A temporary's name adds 14 characters to its file's; names are kept to what file systems allow (255).
_MAX_TEMP_STEM = 255 - 14 - 2


def temp_prefix(path: Path) -> str:
    """`.<name>.` for the temporaries of `path`, the name cut short so that any legal name has a legal temporary."""
    return f".{path.name[:_MAX_TEMP_STEM]}."


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def json_safe(value):
    """`value` with every non-finite float inside it (dicts, lists, tuples) as the string "-inf", "inf" or
    "nan", so that it dumps as strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
