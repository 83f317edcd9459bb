"""Small file helpers: atomic writes, strict JSON."""

from __future__ import annotations

import contextlib
import errno
import glob
import json
import math
import os
import stat
import tempfile
from pathlib import Path

from bff_jax.errors import FormatError, InputError


def as_path(value, name: str = "path") -> Path:
    """`value` (a str or os.PathLike, not empty) as a Path, else InputError naming it."""
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)) or not str(value).strip():
        raise InputError(f"{name}: a file name, got {value!r:.60}")
    if "\x00" in str(value):
        raise InputError(f"{name}: a file name cannot hold a NUL byte, got {str(value)!r:.60}")
    return Path(value)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside `path`; rename it onto `path` on success.

    A crash or exception leaves `path` as it was, never half-written, and the
    temporary is removed. Temporaries are `.<name>.<pid>.*.tmp` (the name cut
    to `_MAX_TEMP_STEM` characters): a write removes those, and the
    `.<name>.<pid>.backup` of an update in place, of processes that no
    longer run (killed with SIGKILL), never another live writer's. Two
    writers of one path: the last rename wins, each file complete.
    """
    path = as_path(path)
    _check_replaceable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix = temp_prefix(path)
    for pattern in ("*.tmp", "*.backup"):
        for stale in path.parent.glob(f"{glob.escape(prefix)}{pattern}"):
            if not _alive(stale.name[len(prefix) :].split(".", 1)[0]):
                with contextlib.suppress(FileNotFoundError):
                    stale.unlink()
    fd, tmp = tempfile.mkstemp(prefix=f"{prefix}{os.getpid()}.", suffix=".tmp", dir=path.parent)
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


def _check_replaceable(path: Path) -> None:
    """InputError when `path` is a link, a folder, a device or a pipe: the rename would replace it, not write
    through it (a name the file system refuses is left to the write to report)."""
    try:
        link, mode = path.is_symlink(), path.stat().st_mode
    except OSError:
        return
    if link or not stat.S_ISREG(mode):
        raise InputError(
            f"{path}: is {'a link' if link else file_kind(mode)}; a write would replace it: name a regular file"
        )


def file_kind(mode: int) -> str:
    """What a file that is not a regular one is, from its st_mode."""
    kinds = [(stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")]
    kinds += [(stat.S_ISFIFO, "a pipe (FIFO)"), (stat.S_ISSOCK, "a socket")]
    return next((kind for test, kind in kinds if test(mode)), "not a regular file")


def _alive(pid_text: str) -> bool:
    """Whether the process a temporary's name gives still runs (an older name without a pid: no)."""
    if not pid_text.isdigit():
        return False
    try:
        os.kill(int(pid_text), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


class Busy(Exception):
    """Another process holds the lock of an output."""


@contextlib.contextmanager
def exclusive(path: Path):
    """Hold `path`'s lock (`.<name>.lock` beside it) while the block runs, or raise `Busy` at once with the
    holder's pid: two commands never write one output at the same time. No lock where the system has none."""
    try:
        import fcntl
    except ImportError:  # Windows: no advisory locks; atomic renames still keep each file whole
        yield
        return
    lock = path.with_name(f"{temp_prefix(path)}lock")
    made = [folder for folder in (lock.parent, *lock.parent.parents) if not folder.exists()]
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        try:  # never through a link: a lock that is one would write our pid into its target
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666 & ~_umask())
        except OSError as err:
            why = f"its lock {lock.name} cannot be opened ({err.strerror}: a link or a folder? remove it)"
            raise OSError(err.errno, why, str(path)) from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise OSError(errno.EINVAL, f"its lock {lock.name} is not a regular file (remove it)", str(path))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise Busy(f"{path}: another process (pid {holder}) is writing it; nothing written") from None
        try:  # the holder before may have removed the file we opened: lock the one at the path
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()
        os.close(fd)
        for folder in made:  # folders made for the lock alone go again; one the command wrote into stays
            with contextlib.suppress(OSError):
                folder.rmdir()


# A temporary's name adds up to 14 + 11 characters (a pid) to its file's; names are kept to what file systems allow.
_MAX_TEMP_STEM = 255 - 14 - 11 - 2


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


def regular_file(path: Path, what: str) -> None:
    """FormatError unless `path` is a regular file (a FIFO or a device would block or never end)."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file (a {what})") from None
    except OSError as err:
        raise FormatError(f"{path}: cannot read {what}: {err.strerror}") from None
    except ValueError:  # a NUL byte in the name
        raise FormatError(f"{str(path)!r:.80}: no file name holds a NUL byte (a {what})") from None
    if not stat.S_ISREG(mode):
        raise FormatError(f"{path}: is {file_kind(mode)}, not a {what}")


def text_lines(path: Path, what: str, encoding: str = "utf-8") -> list[str]:
    """The lines of a text file, or FormatError naming it when it is not UTF-8 text (`what` it should be)."""
    try:
        return path.read_text(encoding=encoding).splitlines()
    except UnicodeDecodeError as err:
        raise FormatError(f"{path}: not UTF-8 text (byte {err.start}): not {what}") from None


def _unique_keys(pairs: list) -> dict:
    value = dict(pairs)
    if len(value) < len(pairs):
        seen: set = set()
        for key, _ in pairs:
            if key in seen:
                raise ValueError(f"the key {key!r:.40} is given twice")
            seen.add(key)
    return value


def read_json(path: Path, what: str):
    """The JSON value of a UTF-8 file, or FormatError naming it (`what` it should be): unreadable, not UTF-8,
    not JSON, an object that gives a key twice (which value is meant?), or nested too deep to read."""
    try:
        return json.loads(path.read_text(encoding="utf-8"), object_pairs_hook=_unique_keys)
    except OSError as err:
        raise FormatError(f"{path}: cannot read {what}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise FormatError(f"{path}: not UTF-8 text (byte {err.start}): not {what}") from None
    except ValueError as err:
        raise FormatError(f"{path}: not valid JSON ({err}): not {what}") from None
    except RecursionError:
        raise FormatError(f"{path}: JSON nested too deep to read: not {what}") from None
