"""Configuration dataclasses as flat fields: their help texts, values read from text, and overrides applied.

A field of a nested dataclass is named with a dot (`train.epochs`). Values
are read by the field's annotation: `bool` (true/false, yes/no, 1/0),
`int`, `float`, `str`, `Literal[...]` (one of its choices), `tuple[T, ...]`
(comma-separated), `X | None` ("none" for None).
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import types
import typing
from typing import Any, Literal, get_args, get_origin

from bff_jax.errors import ConfigError

_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")


def field_help(cls: type) -> dict[str, str]:
    """name -> text of each entry of the class docstring's `Attributes:` section (of the class and its bases).

    Entries are the lines at the section's first indentation that start with
    `name:`; deeper-indented lines continue the entry; a blank line ends the section.
    """
    entries: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        doc = klass.__dict__.get("__doc__") or ""
        if "Attributes:" not in doc:
            continue
        current, indent = None, None
        for line in doc.split("Attributes:", 1)[1].splitlines()[1:]:
            if not line.strip():
                break
            depth = len(line) - len(line.lstrip())
            indent = depth if indent is None else indent
            match = re.match(r"([\w.]+):\s*(.*)$", line.strip())
            if depth == indent and match:
                current = match.group(1)
                entries[current] = match.group(2)
            elif current and depth > indent:
                entries[current] += " " + line.strip()
    return entries


def flat_fields(config) -> dict[str, tuple[Any, Any, str]]:
    """dotted name -> (value, annotation, help) of every field of a dataclass instance, nested ones included."""
    hints = typing.get_type_hints(type(config))
    helps = field_help(type(config))
    out: dict[str, tuple[Any, Any, str]] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            out |= {f"{f.name}.{k}": v for k, v in flat_fields(value).items()}
        else:
            out[f.name] = (value, hints[f.name], helps.get(f.name, ""))
    return out


def parse_value(text: str, hint, name: str):
    """The value of field `name` written as `text`; ConfigError saying what the field takes."""
    origin = get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        members = [h for h in get_args(hint) if h is not type(None)]
        if type(None) in get_args(hint) and text.strip().lower() == "none":
            return None
        for member in members:
            try:
                return parse_value(text, member, name)
            except ConfigError:
                continue
        raise ConfigError(f"{name}: cannot read {text!r} as {show_type(hint)}")
    if origin is Literal:
        choices = get_args(hint)
        for choice in choices:
            if text == str(choice):
                return choice
        raise ConfigError(f"{name}: must be one of {', '.join(map(str, choices))}, got {text!r}")
    if origin is tuple:
        element = get_args(hint)[0]
        if not text.strip():
            return ()
        parts = [v.strip() for v in text.split(",")]
        if not all(parts):
            raise ConfigError(f"{name}: an empty entry in {text!r} (entries are separated by single commas)")
        return tuple(parse_value(v, element, name) for v in parts)
    if hint is bool:
        if text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise ConfigError(f"{name}: expected true or false, got {text!r}")
    if hint in (int, float) and "_" in text:  # Python reads 0_5 as 5
        raise ConfigError(f"{name}: expected {hint.__name__}, got {text!r} (no digit separators)")
    if hint in (int, float, str):
        try:
            return hint(text)
        except ValueError:
            raise ConfigError(f"{name}: expected {hint.__name__}, got {text!r}") from None
    raise ConfigError(f"{name}: a field of type {show_type(hint)} cannot be set from the command line")


def show_type(hint) -> str:
    """A field's annotation as a user reads it: "int", "one of a, b", "float,...", "str or none"."""
    origin = get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(map(str, get_args(hint)))
    if origin is tuple:
        return f"{show_type(get_args(hint)[0])},..."
    if origin in (typing.Union, types.UnionType):
        return " or ".join("none" if h is type(None) else show_type(h) for h in get_args(hint))
    return getattr(hint, "__name__", str(hint))


def show_value(value) -> str:
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return "none" if value is None else str(value).lower() if isinstance(value, bool) else str(value)


def with_overrides(config, assignments: list[str], hidden: frozenset[str] = frozenset()):
    """`config` with each `field=value` of `assignments` applied (dotted names reach nested dataclasses).

    Raises ConfigError naming the field for an unknown name (with the closest
    known ones), a hidden field, a malformed assignment or a value the field rejects.
    """
    every = flat_fields(config)
    fields = {k: v for k, v in every.items() if k not in hidden}
    changes: dict[str, Any] = {}
    for assignment in assignments:
        name, sep, text = assignment.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not name:
            raise ConfigError(f"--set {assignment!r}: expected FIELD=VALUE")
        if name in every and name not in fields:
            raise ConfigError(f"--set {name}: not a setting of this experiment (it has no effect here)")
        if name not in fields:
            close = difflib.get_close_matches(name, fields, n=3)
            hint = f"; did you mean {' or '.join(close)}?" if close else "; --help lists the fields"
            raise ConfigError(f"--set {name}: no such field{hint}")
        changes[name] = parse_value(text.strip(), fields[name][1], name)
    return _replace(config, changes)


def _replace(config, changes: dict[str, Any]):
    own = {k: v for k, v in changes.items() if "." not in k}
    nested: dict[str, dict[str, Any]] = {}
    for k, v in changes.items():
        if "." in k:
            head, rest = k.split(".", 1)
            nested.setdefault(head, {})[rest] = v
    own |= {head: _replace(getattr(config, head), sub) for head, sub in nested.items()}
    try:
        return dataclasses.replace(config, **own)
    except (ValueError, TypeError) as err:
        raise ConfigError(str(err)) from None
