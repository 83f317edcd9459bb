"""The one command line of every experiment: a preset, overrides of any field, a work folder.

    python -m experiments.<name> [--preset NAME] [--set FIELD=VALUE ...] [--workdir DIR] [--no-progress]

An experiment is a package `experiments/<name>/` with `config.py` (a
dataclass `Config`, `presets()` -> name -> Config, `DEFAULT_PRESET`, and
optionally `HIDDEN`, the inherited fields it has no use for) and `run.py`
(`run(config, workdir)`, whose module docstring's first line describes it).
A bad setting or bad input (`BffError`) ends the run with one line and exit
status 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import textwrap
from pathlib import Path

from bff_jax.cli.main import OneLineParser
from bff_jax.errors import BffError, ConfigError
from experiments.common import fields

AUTO = "auto"  # a DEFAULT_PRESET that means: paper on a GPU or TPU, cpu otherwise


def main(name: str, argv=None):
    """Parse `argv` for experiment `name` (or a package named in full, "benchmarks.bench"), run it and return
    what its `run` returns."""
    package = name if "." in name else f"experiments.{name}"
    name = package.rsplit(".", 1)[-1]
    config_module = importlib.import_module(f"{package}.config")
    run_module = importlib.import_module(f"{package}.run")
    parser = build_parser(package, config_module, run_module.__doc__ or name)
    args = parser.parse_args(argv)
    try:
        config, why = configure(config_module, args)
        if args.workdir is not None and not args.workdir.strip():
            raise ConfigError("--workdir: an empty folder name")
        workdir = Path(args.workdir or f"runs/{name}")
        check_workdir(workdir)
        print(f"{name}: {why}")
        return run_module.run(config, workdir)
    except BffError as err:
        print(f"{name}: {err}", file=sys.stderr)
        raise SystemExit(2) from None


NAME_MAX = 255  # bytes of one file name on the common file systems


def check_workdir(workdir: Path) -> None:
    """ConfigError, before any work, for a work folder that cannot be made or written: a file or a link to
    nothing on its way, a name too long, a folder that is not writable."""
    long = next((part for part in workdir.parts if len(os.fsencode(part)) > NAME_MAX), None)
    if long is not None:
        raise ConfigError(f"--workdir: a name of {len(os.fsencode(long)):,} bytes, more than the {NAME_MAX} allowed")
    on_its_way = (workdir, *workdir.absolute().parents)
    dangling = next((p for p in on_its_way if p.is_symlink() and not p.exists()), None)
    if dangling is not None:
        where = "" if dangling == workdir else f"{dangling} on its way is "
        raise ConfigError(f"--workdir {workdir}: {where}a link to nothing ({os.readlink(dangling)})")
    existing = next(p for p in on_its_way if p.exists())
    if not existing.is_dir():
        which = "is a file" if existing == workdir else f"{existing} on its way is a file"
        raise ConfigError(f"--workdir {workdir}: {which}, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError(f"--workdir {workdir}: {existing} is not writable")


def as_program(main) -> None:
    """Run `main()` as `python -m experiments.<name>`: a run that ends with a non-zero status ends at once.

    SIGTERM and SIGHUP end the run as an exception would (exit 128 + the
    signal), so that the temporary of a file being written is removed.
    Finalising the interpreter while XLA threads still run aborts now and
    then with C++ runtime messages (exit 134) instead of the status said;
    the run's files are whole by then, so nothing is left to clean up.
    """
    received: list[int] = []

    def terminate(signum, frame):
        received.append(signum)
        raise SystemExit(128 + signum)

    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None:
            signal.signal(sig, terminate)
    try:
        main()
    except SystemExit as stop:
        if stop.code in (0, None):
            raise
        code = stop.code if isinstance(stop.code, int) else 1
        if received:
            print(
                f"{Path(sys.argv[0]).parent.name}: terminated (signal {received[0]}); nothing half-written",
                file=sys.stderr,
            )
        elif not isinstance(stop.code, int):
            print(stop.code, file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def configure(config_module, args: argparse.Namespace):
    """(the configuration the arguments ask for, how its preset was chosen)."""
    presets = config_module.presets()
    name, why = args.preset, f"preset {args.preset}"
    if name is None:
        name, why = default_preset(config_module)
    if name not in presets:
        raise ConfigError(f"--preset {name}: no such preset; choose from {', '.join(presets)}")
    assignments = list(args.set or [])
    if getattr(args, "no_progress", False):
        if any(a.partition("=")[0].strip() == "progress" for a in assignments):
            raise ConfigError("--no-progress and --set progress: give one")
        assignments.append("progress=false")
    return fields.with_overrides(presets[name], assignments, hidden(config_module)), why


def default_preset(config_module) -> tuple[str, str]:
    """(preset, why) when none is given: the experiment's DEFAULT_PRESET, `auto` told by the device."""
    name = config_module.DEFAULT_PRESET
    if name != AUTO:
        return name, f"preset {name} (its default)"
    import jax

    platform = jax.default_backend()
    if platform in ("gpu", "tpu", "cuda", "rocm"):
        return "paper", f"JAX sees a {platform.upper()}: the paper's settings (preset paper)"
    return "cpu", "JAX sees only a CPU: preset cpu (compact network); --preset paper for the paper's"


def hidden(config_module) -> frozenset[str]:
    """The fields --set may not change: the preset's name (--preset chooses it) and the experiment's HIDDEN."""
    return frozenset({"preset", *getattr(config_module, "HIDDEN", ())})


def build_parser(package: str, config_module, doc: str) -> argparse.ArgumentParser:
    presets = config_module.presets()
    default = config_module.DEFAULT_PRESET
    shown = "cpu" if default == AUTO else default
    parser = OneLineParser(
        prog=f"python -m {package}",
        description=doc.strip().splitlines()[0],
        epilog=_fields_text(presets[shown], hidden(config_module), shown),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    told = "paper on a GPU or TPU, else cpu" if default == AUTO else default
    parser.add_argument("--preset", choices=list(presets), help=f"the values to start from (default: {told})")
    parser.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="override one field of the configuration (repeatable; the fields are listed below)",
    )
    name = package.rsplit(".", 1)[-1]
    parser.add_argument("--workdir", "--out", dest="workdir", help=f"results folder (default runs/{name})")
    if "progress" in fields.flat_fields(presets[shown]):
        parser.add_argument("--no-progress", action="store_true", help="no progress bars (--set progress=false)")
    return parser


def _fields_text(config, hidden: frozenset[str], preset: str) -> str:
    lines = [f"fields, with the values of the {preset} preset (--set FIELD=VALUE):"]
    for key, (value, hint, text) in fields.flat_fields(config).items():
        if key in hidden:
            continue
        lines.append(f"  {key} = {fields.show_value(value)}  ({fields.show_type(hint)})")
        if text:
            lines += textwrap.wrap(text, 100, initial_indent=" " * 6, subsequent_indent=" " * 6)
    return "\n".join(lines)
