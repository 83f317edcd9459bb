"""What the `bff` command prints beside its results: warnings as one line, orbax's noise held back on failure."""

from __future__ import annotations

import contextlib
import io
import os
import sys

from bff_jax.errors import InputError


def one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """`warnings.showwarning` for the command line: `bff: warning: <message>`, no source line."""
    print(f"bff: warning: {message}", file=sys.stderr)


@contextlib.contextmanager
def stderr_kept_on_failure():
    """Hold what is written to stderr while reading a checkpoint; on success pass it on, on failure keep holding.

    A damaged checkpoint makes orbax fail with reads still in flight, and
    those print tracebacks (from other threads, also after the error) that
    say nothing the command's one error line does not; `main` puts stderr
    back after it printed that line.
    """
    real = sys.stderr
    sys.stderr = held = io.StringIO()
    yield  # an exception leaves here, with stderr still held
    sys.stderr = real
    real.write(held.getvalue())


class Closable(io.TextIOBase):
    """stdout that goes quiet, instead of raising, once its reader has gone (a broken pipe), and that writes
    what its encoding lacks (an "α" to an ASCII or cp1252 console) as escapes, as Python's stderr does."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        if self._stream is not None:
            try:
                try:
                    self._stream.write(text)
                except UnicodeEncodeError:
                    encoding = getattr(self._stream, "encoding", None) or "ascii"
                    self._stream.write(text.encode(encoding, "backslashreplace").decode(encoding))
            except BrokenPipeError:
                self._gone()
        return len(text)

    def flush(self) -> None:
        if self._stream is not None:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone()

    def _gone(self) -> None:
        """The reader left: what is still buffered, and the interpreter's last flush, go to the null device."""
        with contextlib.suppress(OSError, ValueError, AttributeError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        self._stream = None

    def isatty(self) -> bool:
        return self._stream is not None and self._stream.isatty()


def check_jax_platform() -> None:
    """InputError naming JAX_PLATFORMS (or JAX_PLATFORM_NAME) when JAX cannot start the backend it asks for."""
    name = "JAX_PLATFORMS" if os.environ.get("JAX_PLATFORMS") else "JAX_PLATFORM_NAME"
    chosen = os.environ.get(name)
    if not chosen:
        return
    import jax

    try:
        jax.devices()
    except (RuntimeError, AssertionError) as err:  # a platform whose plugin is not installed fails an assertion
        why = str(err).strip().splitlines()[0][:200] if str(err).strip() else "its plugin is not installed"
        raise InputError(f"{name}={chosen:.40}: JAX cannot start it here ({why}); unset it to use the CPU") from None
