"""The files a command writes: checked before any work, and all put back as they were if it fails."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from bff_jax._files import file_kind, temp_prefix
from bff_jax.cli import periods, predict, prior, update
from bff_jax.errors import InputError

_PNG_SUFFIXES = {"prior": prior.OUTPUT_SUFFIXES, "update": update.OUTPUT_SUFFIXES}
_INPUTS = ("tracks", "eval_tracks", "map", "model", "checkpoint", "prior")
_NAME_MAX = 255  # bytes in one file or folder name on Linux, macOS and Windows file systems


def _inputs(args) -> dict[str, str]:
    """Real path -> the option naming it, for every file the command reads (a map's image included)."""
    from bff_jax.io.maps import map_image_path

    inputs = {}
    for name in _INPUTS:
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [] if value is None else [value]:
            inputs[_same_file_key(v)] = f"--{name.replace('_', '-')}"
    image = map_image_path(args.map) if getattr(args, "map", None) else None
    if image is not None:
        inputs.setdefault(_same_file_key(image), f"the image of --map {args.map}")
    return inputs


def planned(args) -> list[tuple[str, Path]]:
    """(option, path) of every file the command will write: --out, --csv and the PNGs --png adds beside --out."""
    if args.command == "predict":
        return [("--out", path) for path in predict.outputs(args)]
    written = ("out", "csv", "json")
    outputs = [(f"--{option}", Path(v)) for option in written if (v := getattr(args, option, None)) is not None]
    if getattr(args, "period", None) is not None:
        outputs += [("--period", path) for _, path in periods.period_files(args)]
    if getattr(args, "png", False):
        out = Path(args.out)
        names = [out.with_suffix(".png"), *(out.with_name(out.stem + s) for s in _PNG_SUFFIXES[args.command])]
        outputs += [("--png", p) for p in names]
    return outputs


def check(args) -> None:
    """InputError naming the option unless every output can be written as a file, and no two outputs, nor an
    output and an input, are one file (--out may be the --prior of an update: the file is read first).

    Writability is tried, not guessed: a temporary file is made and removed in each output's folder (or the
    nearest folder that exists), which also catches names too long for the file system.
    """
    for name, value in vars(args).items():
        values = value if isinstance(value, list) else [value]  # an option given more than once (append)
        if any(isinstance(v, str) and not v.strip() for v in values):
            raise InputError(f"--{name.replace('_', '-')}: an empty value")
    inputs = _inputs(args)
    seen: dict[str, str] = {}
    for option, path in planned(args):
        given = getattr(args, option[2:].replace("-", "_"), None)
        if isinstance(given, str) and given.endswith(("/", os.sep)) and Path(given) == path:
            raise InputError(f"{option} {given}: ends in {given[-1]}, a folder's name; name a file")
        if args.command in ("prior", "update") and option == "--out" and path.suffix.lower() != ".npz":
            raise InputError(f"--out {path}: a model file is written as .npz (readers tell the formats by it)")
        key = _same_file_key(path)
        # An update in place: the --prior is read first, then replaced (only `bff update` does that).
        in_place = args.command == "update" and option == "--out" and inputs.get(key) == "--prior"
        if key in seen or (key in inputs and not in_place):
            raise InputError(f"{option} {path}: is also {seen.get(key) or inputs[key]}; name another file")
        seen[key] = option
        try:
            _check_writable(option, path)
        except OSError as err:  # e.g. a folder name too long for the file system
            raise InputError(f"{option} {path}: cannot write there: {err.strerror or err}") from None
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise InputError(
                f"{option} {path}: is {'a link' if path.is_symlink() else file_kind(path.stat().st_mode)}; "
                "writing would replace it: name a regular file"
            )


def _check_writable(option: str, path: Path) -> None:
    too_long = [part for part in path.parts if len(os.fsencode(part)) > _NAME_MAX]
    if too_long:
        raise InputError(
            f"{option} {path}: a name of {len(os.fsencode(too_long[0]))} bytes, more than the {_NAME_MAX} "
            "a file or folder name may have"
        )
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; name a file")
    folder = next((p for p in path.absolute().parents if p.exists()), Path("/"))
    if not folder.is_dir():
        raise InputError(f"{option} {path}: cannot write into {folder}: not a folder")
    trial = path if folder == path.absolute().parent else folder / "x"
    try:
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(trial), suffix=".tmp", dir=folder)
    except OSError as err:
        raise InputError(f"{option} {path}: cannot write into {folder}: {err.strerror or err}") from None
    os.close(fd)
    os.unlink(tmp)


def _same_file_key(path) -> str:
    """One spelling per file: symbolic links, '..' and relative paths resolved."""
    return os.path.realpath(path)


@contextlib.contextmanager
def all_or_nothing(paths: list[Path]):
    """On any failure, put back what the outputs were before the command: files it created are removed,
    files it replaced (an update in place, an earlier result) are restored from a hard link made first."""
    backups: dict[Path, Path | None] = {}
    for path in paths:
        backup = None
        if path.is_file():
            backup = path.with_name(f"{temp_prefix(path)}{os.getpid()}.backup")
            try:
                os.link(path, backup)
            except OSError:  # a file system without hard links: a copy
                shutil.copy2(path, backup)
        backups[path] = backup
    try:
        yield
    except BaseException:
        for path, backup in backups.items():
            if backup is None:
                path.unlink(missing_ok=True)
            elif path.exists() and os.path.samefile(path, backup):
                backup.unlink()  # never replaced (rename onto another link of the same file would do nothing)
            else:
                os.replace(backup, path)
        raise
    else:
        for backup in backups.values():
            if backup is not None:
                backup.unlink(missing_ok=True)


def owner(args, filename) -> str:
    """The option whose output an OSError's file (or its temporary) belongs to, for the message."""
    name = Path(filename or "").name
    written = planned(args)
    for option, path in written:
        if name == path.name or name.startswith(f".{path.name}."):
            return f"{option} {path}"
    if not name:  # the system named no file (a full disk, from a write): the outputs under way
        return "writing " + ", ".join(f"{option} {path}" for option, path in written) if written else "a file"
    return str(filename)
