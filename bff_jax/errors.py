"""The errors bff_jax raises on purpose, so that a caller can tell bad input from a bug.

    BffError                 the base: every error below
      InputError             bad input: an argument's value or a file's content, named with its field
        FormatError          a file that is not in the format it is read as
      ConfigError            a bad configuration: settings, presets, a run folder made with other settings

`InputError` and `ConfigError` are also `ValueError`s, so code written
against the plain `ValueError` of earlier releases keeps working. The `bff`
command turns a `BffError` (or an `OSError`) into one line and exit status
2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class BffError(Exception):
    """Base of the errors bff_jax raises on purpose; the message names what was wrong and where."""


class InputError(BffError, ValueError):
    """Bad input: an argument's value, or a field of a file (the message names the argument or the file)."""


class FormatError(InputError):
    """A file that is not in the format it is read as (missing columns, a header where none belongs, bad encoding)."""


class ConfigError(BffError, ValueError):
    """A bad configuration: an unknown setting or preset, a value a setting rejects, or a run made otherwise."""
