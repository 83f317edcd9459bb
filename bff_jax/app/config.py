"""Command-line overrides derived from dataclass fields: one mechanism for every setting.

Each field of a (frozen) dataclass becomes a `--field-name` option whose
type, choices and help come from the field's annotation and the class
docstring's `Attributes:` entry: `bool` gives `--x/--no-x`, `Literal[...]`
gives choices, `tuple[int, ...]` a comma-separated list. Options default to
None, meaning "keep the preset's value", so `overrides` returns only what the
command line asked for.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import types
import typing
from collections.abc import Callable, Iterable
from typing import Any, Literal, get_args, get_origin


def field_help(cls: type) -> dict[str, str]:
    """name -> text of each entry of the class docstring's `Attributes:` section.

    Entries are the lines at the section's first indentation that start with
    `name:`; deeper-indented lines continue the entry; a blank line ends the section.
    """
    doc = cls.__doc__ or ""
    if "Attributes:" not in doc:
        return {}
    entries: dict[str, str] = {}
    current, indent = None, None
    for line in doc.split("Attributes:", 1)[1].splitlines()[1:]:
        if not line.strip():
            break
        depth = len(line) - len(line.lstrip())
        indent = depth if indent is None else indent
        match = re.match(r"(\w+):\s*(.*)$", line.strip())
        if depth == indent and match:
            current = match.group(1)
            entries[current] = match.group(2)
        elif current and depth > indent:
            entries[current] += " " + line.strip()
    return entries


def _converter(hint) -> tuple[Callable[[str], Any], tuple | None, str | None]:
    """(str -> value, choices, metavar) for a field annotation."""
    origin = get_origin(hint)
    if origin is Literal:
        choices = get_args(hint)
        return type(choices[0]), choices, None
    if origin is tuple:
        element = get_args(hint)[0]

        def parse_tuple(text: str):
            try:
                return tuple(element(v) for v in text.split(",") if v.strip())
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"expected comma-separated {element.__name__} values, got {text!r}"
                ) from None

        return parse_tuple, None, f"{element.__name__},..."
    if origin in (typing.Union, types.UnionType):
        members = [_converter(h) for h in get_args(hint) if h is not type(None)]

        def parse_union(text: str):
            for convert, choices, _ in members:
                try:
                    value = convert(text)
                except (ValueError, argparse.ArgumentTypeError):
                    continue
                if choices is None or value in choices:
                    return value
            raise argparse.ArgumentTypeError(f"invalid value {text!r}")

        return parse_union, None, None
    if hint in (int, float, str):
        return hint, None, None
    raise TypeError(f"no command-line form for a field of type {hint!r}")


def add_arguments(
    parser: argparse.ArgumentParser,
    cls: type,
    title: str,
    skip: Iterable[str] = (),
    prefix: str = "",
    default_note: str = "default",
    defaults: dict | None = None,
) -> None:
    """Add one option per field of `cls` (dataclass fields are skipped: add them with their own call).

    Each help text ends with the field's default, introduced by `default_note`
    (e.g. "paper" where the defaults are the paper's values). `defaults`
    (field -> value) are set by this parser whatever the preset, and shown as
    "default here".
    """
    defaults = defaults or {}
    hints = typing.get_type_hints(cls)
    helps = field_help(cls)
    group = parser.add_argument_group(title)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if f.name in skip or (isinstance(hint, type) and dataclasses.is_dataclass(hint)):
            continue
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else None
        text = helps.get(f.name, "")
        if f.name in defaults:
            text = f"{text} (default here: {_show(defaults[f.name])}; {default_note}: {_show(default)})".lstrip()
        elif default is not None:
            text = f"{text} ({default_note}: {_show(default)})".lstrip()
        kwargs: dict[str, Any] = {"dest": prefix + f.name, "default": defaults.get(f.name), "help": text}
        if hint is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            convert, choices, metavar = _converter(hint)
            kwargs.update(type=convert, choices=choices, metavar=None if choices else metavar or f.name.upper())
        group.add_argument(flag, **kwargs)


def _show(value) -> str:
    return ",".join(str(v) for v in value) if isinstance(value, tuple) else str(value)


def overrides(args: argparse.Namespace, cls: type, prefix: str = "") -> dict[str, Any]:
    """The fields of `cls` that the command line set (options left at None are not included)."""
    names = [f.name for f in dataclasses.fields(cls)]
    return {n: getattr(args, prefix + n) for n in names if getattr(args, prefix + n, None) is not None}
