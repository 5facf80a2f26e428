"""Where a table goes wrong, by line number: overlong lines, overlong cells, bytes that are not UTF-8, wrong widths.

The table reader parses in large blocks and, when it fails, says little about
where; :func:`first_problem` reads the file again line by line, each line
bounded, to name the first line at fault. It runs only once a table has
already been refused, so its cost (linear in the file) is paid only then.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

from imuprop.readers import compressed

#: The longest line a table may have: the table parser's block size.
MAX_LINE_BYTES = 1 << 22
#: The longest cell read from a numeric column.
MAX_CELL_CHARS = 1024


def _fields(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return next(csv.reader([line], delimiter=delimiter, skipinitialspace=True), [])


def _fields_problem(
    line: str, delimiter: str | None, width: int, indices: Sequence[int], max_cell_chars: int
) -> str | None:
    """What is wrong with one data line's fields (their count, a cell too long to be a number), or ``None``."""
    fields = _fields(line, delimiter)
    if len(fields) != width:
        shown = line[:40].encode("unicode_escape").decode("ascii")
        return f"expected {width} fields as in the header, found {len(fields)}: '{shown}'"
    long = next((i for i in indices if len(fields[i]) > max_cell_chars), None)
    if long is not None:
        return (
            f"expected a number of at most {max_cell_chars} characters in field {long + 1}, found {len(fields[long])}"
        )
    return None


def first_problem(
    path: Path,
    *,
    data_line: int,
    width: int,
    delimiter: str | None,
    indices: Sequence[int] = (),
    max_line_bytes: int = MAX_LINE_BYTES,
    max_cell_chars: int = MAX_CELL_CHARS,
) -> str | None:
    """The first line of a table at fault, as ``line N: what``; ``None`` when every line is sound.

    Args:
        path: the table.
        data_line: 0-based index of the first data line (after the header).
        width: fields each data row should have.
        delimiter: the field delimiter; ``None`` for runs of whitespace.
        indices: the columns read, whose cells may hold at most ``max_cell_chars`` characters.
        max_line_bytes: the longest line allowed.
        max_cell_chars: the longest cell allowed in the columns read.
    """
    with compressed.opened(path) as fh:
        # Every byte one character (Latin-1), so that a line's bytes come back whole for their UTF-8 check; and
        # \n, \r\n or a lone \r ends a line (universal newlines), as for the table reader and Arrow.
        text = io.TextIOWrapper(fh, encoding="latin-1", newline=None)
        try:
            check = partial(
                _fields_problem, delimiter=delimiter, width=width, indices=indices, max_cell_chars=max_cell_chars
            )
            return _scan(text, data_line, max_line_bytes, check)
        finally:
            text.detach()  # the stream is the caller's to close


def _scan(
    text: io.TextIOWrapper, data_line: int, max_line_bytes: int, check: Callable[[str], str | None]
) -> str | None:
    """:func:`first_problem` over the lines of ``text``, ``check`` saying what is wrong with a data line."""
    lineno = 0
    while chunk := text.readline(max_line_bytes + 1):
        lineno += 1
        if len(chunk) > max_line_bytes and not chunk.endswith("\n"):
            return f"line {lineno}: expected lines of at most {max_line_bytes} bytes, found a longer one"
        raw = chunk.removesuffix("\n").encode("latin-1")
        try:
            line = raw.decode("utf-8-sig" if lineno == 1 else "utf-8")
        except UnicodeDecodeError as exc:
            return f"line {lineno}: expected UTF-8 text, found undecodable bytes at byte {exc.start + 1} of the line"
        if lineno <= data_line or not line.strip() or line.lstrip().startswith("#"):
            continue
        problem = check(line)
        if problem is not None:
            return f"line {lineno}: {problem}"
    return None


__all__ = ["MAX_CELL_CHARS", "MAX_LINE_BYTES", "first_problem"]
