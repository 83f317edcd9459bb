"""Markdown tables, the one form every results table of the project is written in."""

from __future__ import annotations

from collections.abc import Sequence

from bff_jax.errors import InputError


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-style Markdown table, one line per row, ending in a newline.

    Cells are written with str() (format numbers before passing them); a "|" in a cell is escaped and a line
    break becomes a space, so every row stays one line of its cells.
    """
    if isinstance(header, (str, bytes)) or isinstance(rows, (str, bytes)):
        raise InputError("markdown_table: header and rows are sequences of cells, not text")
    try:
        header, rows = list(header), [list(r) for r in rows]  # a generator is read once
    except TypeError:
        raise InputError("markdown_table: header must be a sequence of cells and rows a sequence of them") from None
    width = len(header)
    if width == 0:
        raise InputError("markdown_table: header: one or more cells")
    bad = [i for i, r in enumerate(rows) if len(r) != width]
    if bad:
        raise InputError(f"markdown_table: row {bad[0]} has {len(rows[bad[0]])} cells, the header {width}")
    lines = [_row(header), "|" + "---|" * width] + [_row(r) for r in rows]
    return "\n".join(lines) + "\n"


def _row(cells) -> str:
    text = (" ".join(str(c).replace("|", "\\|").splitlines()) for c in cells)
    return "| " + " | ".join(text) + " |"
