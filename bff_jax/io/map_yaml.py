"""Reading a ROS map YAML safely: a small regular file, no aliases, no duplicate keys, numbers as ROS reads them."""

from __future__ import annotations

import re
import reprlib
from pathlib import Path

import yaml

from bff_jax._files import regular_file
from bff_jax.errors import FormatError

MAX_YAML_BYTES = 1_000_000  # a map YAML is a few lines
_SHOW = reprlib.Repr()  # bounded: an error message never expands a huge value
_SHOW.maxstring, _SHOW.maxother, _SHOW.maxlist, _SHOW.maxdict, _SHOW.maxlevel = 60, 60, 6, 6, 2
# YAML 1.2 (yaml-cpp, which ROS uses) reads 1e-1 and 5E3 as numbers; PyYAML's YAML 1.1 wants a dot.
_FLOAT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$|^[-+]?\.(inf|Inf|INF)$|^\.(nan|NaN|NAN)$")


class _BadKey(Exception):
    """A mapping key that is given twice, or is no name."""


class _MapLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads numbers as YAML 1.2 (and ROS) do."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, (list, dict)):
                raise _BadKey(f"a key at line {key_node.start_mark.line + 1} is a list or mapping, not a name")
            if key in seen:
                raise _BadKey(
                    f"key {show(key)} appears twice (lines {seen[key]} and {key_node.start_mark.line + 1}): "
                    "which value is meant?"
                )
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


# YAML 1.1's other integers (0x10, 0o17, 0b101, 1_000, sexagesimal 1:30 = 90) are no numbers to ROS: text here;
# 010 is ten, not octal eight.
_INT = re.compile(r"^[-+]?[0-9]+$")
_NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
_MapLoader.yaml_implicit_resolvers = {
    k: [(tag, regexp) for tag, regexp in v if tag not in _NUMBER_TAGS]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_MapLoader.add_implicit_resolver("tag:yaml.org,2002:int", _INT, list("-+0123456789"))


def _decimal(loader, node):
    text = loader.construct_scalar(node)
    try:
        return int(text, 10)
    except ValueError:  # past Python's 4300 digits: left as text, which the map reader refuses by name
        return text


_MapLoader.add_constructor("tag:yaml.org,2002:int", _decimal)
_MapLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def show(value) -> str:
    """A value for an error message, bounded however large it is."""
    return _SHOW.repr(value)


def load_map_yaml(path: Path):
    """The parsed YAML of a map file, or FormatError naming the file and what is wrong."""
    regular_file(path, "map YAML")
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise FormatError(f"{path}: {size:,} bytes is not a map YAML (a few lines; at most {MAX_YAML_BYTES:,} bytes)")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise FormatError(f"{path}: cannot read map YAML: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise FormatError(
            f"{path}: the map YAML is not UTF-8 text (byte {err.start}: {err.object[err.start : err.start + 1]!r})"
        ) from None
    try:
        alias = _first_alias(path, text)
        if alias is None:
            return yaml.load(text, Loader=_MapLoader)
    except _BadKey as err:
        raise FormatError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise FormatError(f"{path}: invalid YAML{where}: {getattr(err, 'problem', None) or err}") from None
    mark = alias.start_mark
    where = f" at line {mark.line + 1}" if mark is not None else ""
    raise FormatError(f"{path}: an alias (*{alias.anchor}){where}: a map YAML holds plain values only")


MAX_DEPTH = 16  # lists and mappings in one another, at most: a map YAML is flat


def _first_alias(path, text: str):
    """The first alias event of a YAML text, or None; FormatError once lists and mappings nest past MAX_DEPTH
    (PyYAML would recurse, slowly, into a RecursionError)."""
    depth = 0
    for event in yaml.parse(text, Loader=_MapLoader):
        if isinstance(event, yaml.AliasEvent):
            return event
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark is not None else "?"
                raise FormatError(f"{path}: lists and mappings nest more than {MAX_DEPTH} deep (line {line})")
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            depth -= 1
    return None
