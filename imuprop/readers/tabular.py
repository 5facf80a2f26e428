"""CSV/TSV gyro logs: columns and units recognised from the header alone.

Recognised layouts (names are matched case-insensitively, units read from
``[...]``, ``(...)`` or a ``_unit`` suffix):

* EuRoC/ASL: ``#timestamp [ns],w_RS_S_x [rad s^-1],…,a_RS_S_x [m s^-2],…``
* x-io: ``Time (s),Gyroscope X (deg/s),…,Accelerometer X (g),…``
* ``rostopic echo -p``: ``%time,field.header.stamp,…,field.angular_velocity.x,…``
* PX4's ``ulog2csv`` export: ``timestamp`` (µs since boot), indexed vector
  components ``gyro_rad[0]``, ``gyro_rad[1]``, ``gyro_rad[2]`` (rad/s),
  ``accelerometer_m_s2[0..2]`` and ``q[0]``…``q[3]`` (w, x, y, z);
* RepoIMU: ``;``-separated with a two-line header and a trailing ``;``
  (``skip_rows=1`` skips the group line; the columns are then named by index);
* delta angles: ``dtheta_x…`` / ``delta_angle_x…`` (``_rad``, ``_deg`` or ``[rad]``), the
  rotation increment over each interval ending at the row's stamp
  (``GyroStream.dtheta_b``); ``input='delta-angle'`` says so for other names.
* generic: time ``t``/``time``/``timestamp``/``stamp`` (``t_ns``, ``time [s]`` …),
  gyro ``gx,gy,gz`` / ``wx,wy,wz`` / ``gyro_x`` / ``omega_x`` / ``angular_velocity_x`` …,
  optional accelerometer and quaternion columns (``qw,qx,qy,qz`` in any order,
  ``q_RS_w``, ``W,X,Y,Z`` …), the latter becoming the stream's reference.

An index in brackets (``[0]``) is a vector component, never a unit. Units
come from the header (or the layout, for PX4's export); otherwise from
``--gyro-unit``/``--time-unit``; otherwise the reader stops and asks for every
missing unit at once. Time is parsed from its decimal text straight to int64
nanoseconds, never through float. A header or row ending in one empty field
(a trailing delimiter) is read without it. Files compressed with gzip, bzip2,
xz or zstd (``.csv.gz`` …) are read as decompressing streams
(:mod:`imuprop.readers.compressed`).
"""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Generator, Sequence
from contextlib import closing
from dataclasses import dataclass
from functools import partial
from itertools import pairwise, product
from pathlib import Path
from typing import Any, NoReturn, cast

import numpy as np
from numpy.typing import NDArray

from imuprop import ordered, so3
from imuprop.errors import ConfigError, InputError, UnitsError
from imuprop.model import Event, GyroStream, OrientationSeries, mean_rates
from imuprop.progress import Progress
from imuprop.readers import ReadOptions, compressed
from imuprop.readers.lines import MAX_CELL_CHARS, MAX_LINE_BYTES, first_problem
from imuprop.readers.stamps import MAX_EXPONENT_DIGITS, MAX_NUMBER_CHARS, TIME_SCALE_DIGITS, parse_time_ns

StrArray = NDArray[np.str_]

_SNIFF_BYTES = 65536
#: How far from 1 a quaternion's norm may be before its table is refused as not quaternions.
UNIT_TOLERANCE = 1e-3
_G = 9.80665  # standard gravity, m/s² per g

GYRO_TO_RAD_S = {"rad/s": 1.0, "deg/s": float(np.pi / 180.0)}
DELTA_TO_RAD = {"rad": 1.0, "deg": float(np.pi / 180.0)}

_TIME_UNIT_ALIASES = {
    "s": "s", "sec": "s", "secs": "s", "second": "s", "seconds": "s",
    "ms": "ms", "msec": "ms", "millisecond": "ms", "milliseconds": "ms",
    "us": "us", "µs": "us", "μs": "us", "usec": "us", "microsecond": "us", "microseconds": "us",
    "ns": "ns", "nsec": "ns", "nanosecond": "ns", "nanoseconds": "ns",
}  # fmt: skip
_GYRO_UNIT_ALIASES = {
    "rad/s": "rad/s", "rad s^-1": "rad/s", "rad*s^-1": "rad/s", "rad_s": "rad/s", "rads": "rad/s",
    "rad/sec": "rad/s", "rps": "rad/s", "radps": "rad/s", "rad.s^-1": "rad/s", "rad s-1": "rad/s",
    "deg/s": "deg/s", "deg s^-1": "deg/s", "deg_s": "deg/s", "dps": "deg/s", "°/s": "deg/s",
    "deg/sec": "deg/s", "degps": "deg/s", "degrees/s": "deg/s", "deg s-1": "deg/s",
}  # fmt: skip
_DELTA_UNIT_ALIASES = {"rad": "rad", "radian": "rad", "radians": "rad", "deg": "deg", "degree": "deg", "degrees": "deg"}
_ACCEL_UNIT_ALIASES = {
    "m/s^2": 1.0, "m s^-2": 1.0, "m/s2": 1.0, "m_s2": 1.0, "mps2": 1.0, "m s-2": 1.0, "m/s²": 1.0,
    "g": _G,
}  # fmt: skip

_BRACKET_UNIT = re.compile(r"^(?P<base>.*?)\s*(?:\[(?P<u1>[^\]]*)\]|\((?P<u2>[^)]*)\))\s*$")
_SUFFIX_UNITS = (
    ("_rad_s", "rad/s"), ("_rads", "rad/s"), ("_deg_s", "deg/s"), ("_dps", "deg/s"),
    ("_m_s2", "m/s^2"), ("_mps2", "m/s^2"), ("_ns", "ns"), ("_us", "us"), ("_ms", "ms"), ("_s", "s"),
    ("_rad", "rad"), ("_deg", "deg"),
)  # fmt: skip
# ``gyro_rad[0]``: a vector component; PX4's ``gyro_rad`` is in rad/s.
_INDEXED = re.compile(r"^(?P<base>.*\S)\[(?P<index>\d+)\]$")
_PX4_RATES = {"gyro_rad": "gyro"}
_TIME_BASES = {"t", "time", "timestamp", "stamp", "ts", "%time", "field.header.stamp", "header.stamp", "time_stamp"}
_AXIS = r"(?:[ _.\-]?(?P<axis>[xyz])|\[(?P<index>[0-2])\])"
_GYRO_NAME = re.compile(
    r"^(?:g|w|omega|gyr|gyro|gyroscope|rate|ang_vel|angvel|angular_velocity|angular_rate|"
    r"field\.angular_velocity|w_rs_s|omega_b|gyro_b)" + _AXIS + r"$"
)
# Rotation increments (delta angles) over each sample interval, as high-grade IMUs report them.
_DELTA_NAME = re.compile(r"^(?:dtheta|delta_theta|delta_angle|dangle|d_theta|dtheta_b)" + _AXIS + r"$")
_ACCEL_NAME = re.compile(
    r"^(?:a|acc|accel|accelerometer|linear_acceleration|field\.linear_acceleration|a_rs_s|acc_b)" + _AXIS + r"$"
)
# PX4's q[0..3] is w, x, y, z.
_QUAT_NAME = re.compile(
    r"^(?:(?:q|quat|quaternion|orientation|field\.orientation|q_rs|opt_q|q_ib|true_q)[ _.\-]?(?P<axis>[wxyz])"
    r"|q\[(?P<index>[0-3])\])$"
)


@dataclass(frozen=True)
class Column:
    """A header cell split into its base name and the unit it states (if any)."""

    index: int
    name: str
    base: str
    unit: str | None


@dataclass(frozen=True)
class TableHeader:
    """What the first lines of a table say: delimiter, column names, where data starts."""

    path: Path
    delimiter: str | None
    columns: tuple[Column, ...]
    has_header: bool
    data_line: int
    #: The header line starts with ``#``: EuRoC's ``#timestamp,…``, a whitespace table's ``# t wx wy wz``.
    behind_hash: bool = False

    @property
    def names(self) -> tuple[str, ...]:
        """The header's column names as written (``colN`` for a file without a header)."""
        return tuple(c.name for c in self.columns)


def split_unit(name: str) -> tuple[str, str | None]:
    """``"Gyroscope X (deg/s)"`` → ``("gyroscope x", "deg/s")``; base lower-cased, ``#`` removed.

    A bracketed index is a vector component: ``"gyro_rad[0]"`` → ``("gyro[0]", "rad/s")``.
    """
    text = name.strip().lstrip("#").strip()
    indexed = _INDEXED.match(text)
    if indexed:
        low, index = indexed.group("base").lower(), indexed.group("index")
        if low in _PX4_RATES:
            return f"{_PX4_RATES[low]}[{index}]", "rad/s"
        for suffix, unit in _SUFFIX_UNITS:
            if low.endswith(suffix) and len(low) > len(suffix):
                return f"{low[: -len(suffix)]}[{index}]", unit
        return f"{low}[{index}]", None
    m = _BRACKET_UNIT.match(text)
    if m:
        unit = (m.group("u1") if m.group("u1") is not None else m.group("u2")).strip()
        return m.group("base").strip().lower(), unit.lower() or None
    low = text.lower()
    for suffix, unit in _SUFFIX_UNITS:
        if low.endswith(suffix) and len(low) > len(suffix):
            return low[: -len(suffix)], unit
    return low, None


def _read_head(path: Path) -> str:
    raw = compressed.read_prefix(path, _SNIFF_BYTES)
    if b"\x00" in raw:
        raise InputError(f"{path}: expected a text table, found binary data (NUL bytes)")
    try:
        return raw.decode("utf-8-sig")  # spreadsheet exports start with a byte-order mark
    except UnicodeDecodeError as exc:
        if exc.start >= len(raw) - 4:  # a multi-byte character cut by the sniff window
            return raw[: exc.start].decode("utf-8-sig")
        raise InputError(f"{path}: expected UTF-8 text, found undecodable bytes at offset {exc.start}") from None


def _detect_delimiter(line: str) -> str | None:
    counts = {d: line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    if counts[best] > 0:
        return best
    return None  # whitespace (or a single column)


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return [f.strip().strip('"') for f in line.split()]
    # The csv module unquotes "Gyro X, rad/s"-style cells that hold the delimiter.
    return [f.strip() for f in next(csv.reader([line], delimiter=delimiter, skipinitialspace=True))]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _delimiter_option(text: str) -> str | None:
    """``--delimiter``: one character, ``tab`` (or a typed backslash-t), ``space``/``whitespace`` (runs of blanks)."""
    named = {"tab": "\t", "\\t": "\t", "space": None, "whitespace": None}
    if text.lower() in named:
        return named[text.lower()]
    if text.isspace() and text:
        return None if text != "\t" else "\t"
    if len(text) != 1 or text in '"\r\n':
        raise ConfigError(f"delimiter {text!r}: expected one character, tab or whitespace", param="delimiter")
    return text


def read_header(path: Path, delimiter: str | None = None, skip_rows: int = 0) -> TableHeader:
    r"""Sniff a table's delimiter and header from its first lines.

    Args:
        path: the file.
        delimiter: force ``,`` ``;`` ``\\t`` or ``" "`` (whitespace); ``None`` detects.
        skip_rows: lines before the header to ignore (a title, the first line
            of a two-line header); line numbers in errors still count them.

    Raises:
        InputError: empty, binary, or a header with no data rows.
    """
    text = _read_head(path)
    lines = text.splitlines()
    content = [i for i, ln in enumerate(lines) if ln.strip() and i >= skip_rows]
    if not content:
        found = f"only {len(lines)} line(s) before skipping {skip_rows}" if skip_rows else "an empty file"
        raise InputError(f"{path}: expected a header line and data rows, found {found}")
    first = content[0]
    sep = _detect_delimiter(lines[first]) if delimiter is None else _delimiter_option(delimiter)
    # Leading "# ..." lines are comments unless they have the table's shape (EuRoC's "#timestamp,..." header),
    # or the last of them has it without its lone "#" (a whitespace table's "# t wx wy wz").
    hash_cell = False
    for k, i in enumerate(content[:-1]):
        nxt = lines[content[k + 1]]
        width = len(_split(nxt, sep))
        cells = _split(lines[i], sep)
        if not lines[i].lstrip().startswith("#") or len(cells) == width:
            first = i
            break
        if cells[0] == "#" and len(cells) - 1 == width and not nxt.lstrip().startswith("#"):
            first, hash_cell = i, True
            break
        first = content[k + 1]
        if delimiter is None:
            sep = _detect_delimiter(nxt)
    if first == len(lines) - 1 and len(text.encode("utf-8")) >= _SNIFF_BYTES - 4:
        raise InputError(
            f"{path}: line {first + 1}: expected the header line within the first {_SNIFF_BYTES} bytes, "
            "found it longer (a table this wide is not supported)"
        )
    cells = _trailing_field(_split(lines[first], sep)[hash_cell:], lines, content, first, sep)
    has_header = not all(_is_number(c) for c in cells if c)
    if has_header:
        columns = tuple(Column(i, c, *split_unit(c)) for i, c in enumerate(cells))
        data_line = first + 1
    else:
        columns = tuple(Column(i, f"col{i}", f"col{i}", None) for i in range(len(cells)))
        data_line = first
    if not any(ln.strip() for ln in lines[data_line:]):
        raise InputError(
            f"{path}: expected data rows after the header, found none (columns: {', '.join(c.name for c in columns)})"
        )
    return TableHeader(path, sep, columns, has_header, data_line, has_header and lines[first].lstrip().startswith("#"))


def _trailing_field(cells: list[str], lines: list[str], content: list[int], first: int, sep: str | None) -> list[str]:
    """Header cells matched to the first row's width where one of them ends in an empty field (a trailing ``;``).

    A header ending in an empty field over rows one field shorter loses it; a
    header over rows ending in one more, empty, field gains an unnamed column.
    """
    after = [i for i in content if i > first]
    if sep is None or not after:
        return cells
    row = _split(lines[after[0]], sep)
    if len(cells) > 1 and cells[-1] == "" and len(row) == len(cells) - 1:
        return cells[:-1]
    if len(row) == len(cells) + 1 and row[-1] == "":
        return [*cells, ""]
    return cells


@dataclass(frozen=True)
class Columns:
    """The text of the chosen columns, and the partial last row dropped, if any.

    Attributes:
        text: one ``(M,)`` str array per chosen column, for every data row.
        partial_last: ``(line number, text)`` of a final line cut short (a logger
            stopped mid-write), which is dropped rather than refusing the table.
    """

    text: list[StrArray]
    partial_last: tuple[int, str] | None = None


def load_columns(header: TableHeader, indices: Sequence[int]) -> list[StrArray]:
    """The text of the chosen columns, one ``(M,)`` str array each, for every data row.

    Comment lines (``#``) and blank lines after the header are skipped.

    Raises:
        InputError: a row with a different number of fields (its line number named),
            including a cut-short last row (see :func:`load_table_columns` to drop it).
    """
    cols = load_table_columns(header, indices)
    if cols.partial_last is not None:
        line, text = cols.partial_last
        width = len(header.columns)
        raise InputError(f"{header.path}: line {line}: expected {width} fields, found a cut-short row {text[:40]!r}")
    return cols.text


def load_table_columns(header: TableHeader, indices: Sequence[int]) -> Columns:
    """Like :func:`load_columns`, but a cut-short *last* row is dropped and returned, not refused.

    Raises:
        InputError: any other row with a different number of fields (its line named).
    """
    width = len(header.columns)
    if header.delimiter is not None:
        data, bad = _load_columns_arrow(header, indices)
    else:
        bad = []
        rows: list[list[str]] = []
        for line in _read_lines(header.path)[header.data_line :]:
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            fields = line.split()
            if len(fields) != width:
                bad.append(line)
                continue
            rows.append(fields)
        table = np.array(rows, dtype=str).reshape(-1, width)
        data = [table[:, i] for i in indices]
    return Columns(data, _partial_last(header, bad) if bad else None)


def _partial_last(header: TableHeader, bad: Sequence[str]) -> tuple[int, str]:
    """``(line number, text)`` of the one row of the wrong width when it is the file's last line.

    Raises:
        InputError: any other row of the wrong width (the first one's line named).
    """
    lines = _read_lines(header.path)  # only now: the line numbers are wanted for the message
    # A whitespace table's rows come single-spaced from Arrow's text path, as written from the other.
    same: Callable[[str], str] = str.strip if header.delimiter is not None else lambda line: " ".join(line.split())
    last = max((i for i, ln in enumerate(lines) if ln.strip()), default=-1)
    if len(bad) == 1 and last >= 0 and same(bad[0]) == same(lines[last]):
        return last + 1, lines[last]
    first = same(bad[0])
    lineno = next((i + 1 for i in range(header.data_line, len(lines)) if same(lines[i]) == first), 0)
    if lineno:
        first = lines[lineno - 1].strip()
    found = len(_split(first, header.delimiter))
    width = len(header.columns)
    raise InputError(
        f"{header.path}: line {lineno}: expected {width} fields as in the header, found {found}: {first[:40]!r}"
    )


def _read_lines(path: Path) -> list[str]:
    return compressed.read_text(path).splitlines()


#: A stamp in the strict grammar of :mod:`imuprop.readers.stamps` (ASCII), exponent and all.
_EXPONENT_STAMP = rf"^[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]{{1,{MAX_EXPONENT_DIGITS}}})?$"

#: Decimals a stamp may have to be rounded by Arrow (:func:`_rounded`); with more, the strict parse rounds it.
_ROUND_SCALE = 40

#: The cells the text path reads as NaN (an empty one, and Python's ``float`` spellings, sign and case),
#: which the typed path takes as nulls: every other cell Arrow reads as NaN leaves the table to the text path.
NAN_CELLS = ("", *sorted({sign + "".join(c) for sign in ("", "+", "-") for c in product("nN", "aA", "nN")}))

_SPACE, _TAB, _LF, _CR, _HASH = (ord(c) for c in " \t\n\r#")


def _byte_set(codes: Sequence[int]) -> NDArray[np.bool_]:
    """A ``(256,)`` table, True at ``codes``: ``table[bytes].any()`` says whether any of them is there."""
    table = np.zeros(256, bool)
    table[list(codes)] = True
    return table


_OTHER_LINE_BREAKS = _byte_set([0x0B, 0x0C, 0x1C, 0x1D, 0x1E, 0x85, 0xA8, 0xA9])
_OTHER_WHITESPACE = _byte_set([0x0B, 0x0C, 0x1C, 0x1D, 0x1E, 0x1F, *range(0x80, 0x100)])

#: Comment rows in a block at most for them to be made empty (:func:`_uncommented`) rather than read as text.
MAX_COMMENT_ROWS = 4096
#: Bytes of the file parsed at a time (whole lines: a block is extended to the end of its last line).
#: Large enough that Arrow's fixed cost per parse is small beside the parse itself.
BLOCK_BYTES = 1 << 22
#: Blocks parsed at once at most, each on its own thread (Arrow releases the GIL while it parses); no more
#: than :func:`imuprop.ordered.threads` (a Dask worker, one of a process per core, parses on its own thread).
PARSE_THREADS = 2


class _OverlongLineError(Exception):
    """A line longer than :data:`MAX_LINE_BYTES`."""


def _chunks(header: TableHeader, bar: Progress | None = None) -> Generator[memoryview, None, None]:
    """The (decompressed) file in pieces of about :data:`BLOCK_BYTES`, each ending at a line's end.

    Arrow's own streaming reader reads up to 32 blocks ahead of the one
    parsed; cutting the file here holds only the blocks being parsed. A plain
    file is read again from the start of a block's unfinished last line, so a
    block is never copied to be joined to the next. ``bar`` counts the bytes
    of the file on disk read (compressed ones, for a compressed file).

    Raises:
        _OverlongLineError: a line longer than :data:`MAX_LINE_BYTES`.
    """
    rest = b""
    plain = compressed.compression(header.path) is None
    done = 0
    with compressed.opened_measured(header.path) as (fh, position):
        while data := fh.read(BLOCK_BYTES):
            buf = rest + data if rest else data
            newline = buf.rfind(b"\n")
            cut = max(newline, buf.rfind(b"\r", newline + 1)) + 1  # a last \r only after the last \n
            if (cut == 0 and len(buf) > MAX_LINE_BYTES) or (rest and _first_line_end(buf) > MAX_LINE_BYTES):
                raise _OverlongLineError
            if plain and cut:
                fh.seek(cut - len(buf), 1)
                rest = b""
            else:
                rest = buf[cut:]
            if cut:
                yield memoryview(buf)[:cut]
            if bar is not None:
                now = position()
                bar.advance(now - done)
                done = now
    if rest:
        yield memoryview(rest)


def _single_spaced(chunk: memoryview) -> memoryview | None:
    """A whitespace table's block with each run of blanks (spaces, tabs) one space, none at a line's ends, no comments.

    What ``str.split()`` splits a line at, as Arrow can read it: split at
    single spaces, the block gives the same cells as its text path, and a
    comment line (``#`` after blanks, which the text path skips) is made
    empty, which Arrow skips. Lines stay lines: ``None`` for a block where
    they would not (blanks or a comment alone between a CR and an LF, which
    would become one CRLF), or a comment holding a character Python also ends
    a line at.
    """
    raw = np.frombuffer(chunk, np.uint8)
    b = raw
    blank = (b == _SPACE) | (b == _TAB)
    # a blank is kept when a cell follows it: the last of a run between cells, or one at a line's start
    kept = ~blank
    kept[:-1] |= ~(blank[1:] | (b[1:] == _LF) | (b[1:] == _CR))
    b = b[kept]
    lead = (b == _SPACE) | (b == _TAB)
    ends = (b == _LF) | (b == _CR)
    lead[1:] &= ends[:-1]
    b, ends = b[~lead], ends[~lead]
    b[b == _TAB] = _SPACE
    if b.size and (b == _HASH).any():
        comment = _comment_bytes(b, ends)
        if _breaks_a_line(b[comment]):
            return None
        b = b[~comment]
    if (raw == _CR).any() and _lines(b) != _lines(raw):
        return None
    return memoryview(b)


def _other_whitespace(chunk: memoryview) -> bool:
    r"""Whether ``chunk`` may hold whitespace ``str.split`` or ``str.splitlines`` knows beyond space, tab, LF and CR.

    \v, \f, \x1c–\x1f, and any byte of 0x80 or more (U+0085, U+00A0, U+2000 … in UTF-8).
    """
    return bool(_OTHER_WHITESPACE[np.frombuffer(chunk, np.uint8)].any())


class _OtherWhitespaceError(Exception):
    """A whitespace table holds whitespace that only Python's own split reads as it should."""


def _comment_bytes(b: NDArray[np.uint8], ends: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The bytes of the lines of ``b`` that start with ``#``, their line ends left out."""
    starts = np.empty(b.size, bool)
    starts[0] = True
    starts[1:] = ends[:-1]
    line: NDArray[np.intp] = np.cumsum(ends, dtype=np.intp) - ends  # a line end is on the line it ends
    commented = np.zeros(int(line[-1]) + 1, bool)
    commented[line[starts & (b == _HASH)]] = True
    result: NDArray[np.bool_] = commented[line] & ~ends
    return result


def _uncommented(chunk: memoryview, delimiter: str, width: int, first: int) -> memoryview | None:
    """A delimited table's block with its comment rows made empty lines, which Arrow skips, as the text path skips them.

    A comment row is a line whose first byte after spaces and tabs is ``#``
    and whose field count is not ``width``: the text path is handed it as a
    row of the wrong width and skips it. One of the table's width is data to
    both paths (and a fault), and is left. Lines before line ``first`` (the
    header's, in the file's first block) are left. ``None`` where there is no
    comment row to empty, or where the text path might read the block
    otherwise: a quote among the rows (a quoted field may hold a line end or a delimiter)
    or a byte past ASCII in a comment row (not UTF-8, which the text path
    refuses). Each ``#`` is looked at on its own, some 2 µs each: a block with
    more than :data:`MAX_COMMENT_ROWS` is left to the text path, which reads it as quickly.
    """
    data = bytes(chunk)
    at = _line_start(data, first)
    if data.find(b"#", at) < 0 or data.find(b'"', at) >= 0:  # a quoted header is not a quote among the rows
        return None
    sep = delimiter.encode()
    kept: list[bytes] = []
    start = 0
    while (h := data.find(b"#", at)) >= 0:
        if len(kept) == MAX_COMMENT_ROWS:
            return None
        lf = data.rfind(b"\n", 0, h)
        begin = max(lf, data.rfind(b"\r", lf + 1, h)) + 1
        end = _line_end(data, h)
        at = end
        line = data[begin:end]
        if line[: h - begin].strip(b" \t") or line.count(sep) + 1 == width:
            continue  # a '#' after a cell, or a row of the table's width: data
        if not line.isascii():
            return None
        kept.append(data[start:begin])
        start = end  # the line end stays: an empty line
    if not kept:
        return None
    kept.append(data[start:])
    return memoryview(b"".join(kept))


def _line_end(data: bytes, at: int) -> int:
    r"""The offset of the first \n or \r of ``data`` from ``at`` on; ``len(data)`` where there is none."""
    lf = data.find(b"\n", at)
    lf = len(data) if lf < 0 else lf
    cr = data.find(b"\r", at, lf)
    return lf if cr < 0 else cr


def _line_start(data: bytes, line: int) -> int:
    r"""The offset of line ``line`` (from 0) of ``data``, lines ended by \n, \r or \r\n; ``len(data)`` past the last."""
    at = 0
    for _ in range(line):
        end = _line_end(data, at)
        if end == len(data):
            return end
        at = end + (2 if data[end : end + 2] == b"\r\n" else 1)
    return at


def _breaks_a_line(text: NDArray[np.uint8]) -> bool:
    r"""Whether UTF-8 ``text`` may hold a line boundary of ``str.splitlines`` other than ``\n`` and ``\r``.

    \v, \f, \x1c–\x1e, and U+0085, U+2028, U+2029 (C2 85, E2 80 A8, E2 80 A9: any 85, A8 or A9
    byte is taken for one).
    """
    return bool(_OTHER_LINE_BREAKS[text].any())


def _lines(b: NDArray[np.uint8]) -> int:
    r"""Line ends in ``b``: each ``\n``, ``\r`` and ``\r\n`` once."""
    cr = b == _CR
    crlf = np.count_nonzero(cr[:-1] & (b[1:] == _LF))
    return int(np.count_nonzero(b == _LF) + np.count_nonzero(cr) - crlf)


def _first_line_end(data: bytes) -> int:
    r"""Bytes of ``data``'s first line, its end (``\n`` or ``\r``) included; the whole of it without one."""
    return min(_line_end(data, 0) + 1, len(data))


def _batches(
    header: TableHeader,
    wanted: Sequence[str],
    types: dict[str, Any],
    *,
    invalid_row: Any = None,
    finish: Callable[[Any, memoryview], Any] | None = None,
    bar: Progress | None = None,
    null_values: Sequence[str] = ("",),
) -> Generator[Any, None, None]:
    """The chosen columns as Arrow tables, one per :func:`_chunks` block, in the file's order.

    Without ``invalid_row`` (a Python callback, called in order), up to
    :data:`PARSE_THREADS` blocks (no more than :func:`~imuprop.ordered.threads`) are
    parsed at once on threads of their own, and ``finish``, when given, runs
    on the block's thread: what it returns for each table (and the piece of
    the file it was parsed from) is yielded instead. A whitespace table is split at single spaces, quotes taken as
    they are (its text path splits at runs of blanks and reads no quotes:
    Arrow refuses what would read differently). Once a block is refused, it and
    every later block are parsed :func:`_prepared`: single-spaced, or a delimited
    table's with its comment rows empty. With ``invalid_row`` (the text path:
    rows of the wrong width are passed to it, not refused) every block of a
    whitespace table is single-spaced, a delimited table's parsed as it is.

    Unquoted cells spelled as one of ``null_values`` are nulls.

    Raises:
        _OverlongLineError: as :func:`_chunks`; pyarrow's errors as they come.
        _OtherWhitespaceError: with ``invalid_row``, a whitespace table's block
            that cannot be made single-spaced as Python splits it.
    """
    import pyarrow as pa
    from pyarrow import csv as pa_csv

    names = [f"c{i}" for i in range(len(header.columns))]
    parse = pa_csv.ParseOptions(
        delimiter=header.delimiter or " ",
        quote_char='"' if header.delimiter is not None else False,
        ignore_empty_lines=True,
        invalid_row_handler=invalid_row,
    )
    convert = pa_csv.ConvertOptions(
        column_types=types,
        include_columns=list(wanted),
        null_values=list(null_values),
        strings_can_be_null=False,
        quoted_strings_can_be_null=False,
    )

    # once a block had to be prepared to be parsed (_prepared), every later block is prepared before it is
    prepare = [header.delimiter is None and invalid_row is not None]

    def parse_block(piece: tuple[int, memoryview]) -> Any:
        k, chunk = piece
        skip = header.data_line if k == 0 else 0
        read = pa_csv.ReadOptions(skip_rows=skip, column_names=names, block_size=len(chunk) + 1, use_threads=False)

        def table_of(data: memoryview) -> Any:
            source = pa.BufferReader(pa.py_buffer(data))
            return pa_csv.read_csv(source, read_options=read, parse_options=parse, convert_options=convert)

        ready = prepare[0]  # read once: another block's thread may set it meanwhile
        if ready and (done := _prepared(header, chunk, skip, strict=invalid_row is not None)) is not None:
            chunk = done
        try:
            table = table_of(chunk)
        except pa.ArrowInvalid:
            again = None if ready or invalid_row is not None else _prepared(header, chunk, skip, strict=False)
            if again is None:
                raise
            prepare[0] = True
            chunk = again
            table = table_of(chunk)
        return table if finish is None else finish(table, chunk)

    threads = 1 if invalid_row is not None else min(PARSE_THREADS, ordered.threads())
    pieces = enumerate(_chunks(header, bar))
    with closing(ordered.in_order(parse_block, pieces, threads, "imuprop-csv")) as blocks:
        yield from blocks


def _prepared(header: TableHeader, chunk: memoryview, skip: int, strict: bool) -> memoryview | None:
    """A block as Arrow can read it as the text path does: single-spaced (a whitespace table), its comment rows empty.

    ``None`` where a delimited table's block has no comment row to empty (:func:`_uncommented`); ``skip``
    lines at its start are left, ``strict`` as :func:`_spaced_block`'s.
    """
    if header.delimiter is None:
        return _spaced_block(chunk, strict)
    return _uncommented(chunk, header.delimiter, len(header.columns), skip)


def _spaced_block(chunk: memoryview, strict: bool) -> memoryview:
    """:func:`_single_spaced` of ``chunk``, or ``chunk`` as it is for Arrow to refuse.

    Raises:
        _OtherWhitespaceError: with ``strict``, where the block holds whitespace
            Python splits at and Arrow does not, or cannot be made single-spaced.
    """
    spaced = None if strict and _other_whitespace(chunk) else _single_spaced(chunk)
    if spaced is None:
        if strict:
            raise _OtherWhitespaceError
        return chunk
    return spaced


class _TextBlocks:
    """The chosen columns of a table as Arrow string blocks, with the rows of the wrong width.

    A whitespace table's blocks are made single-spaced, its comment lines
    empty (:func:`_single_spaced`; :class:`_OtherWhitespaceError` where that
    cannot be done as Python would split it). Comment rows of the wrong width are skipped; the others are collected in
    ``bad``. Iterating yields ``(first data row, {name: string array})``; the
    table's faults (not UTF-8, overlong cells, unparseable) raise the
    :class:`InputError` naming their line.
    """

    def __init__(self, header: TableHeader, indices: Sequence[int], bar: Progress | None = None) -> None:
        self.header, self.indices, self.bar = header, indices, bar
        self.names = [f"c{i}" for i in indices]
        self.bad: list[str] = []

    def _invalid_row(self, row: Any) -> str:
        text = str(row.text)
        if not text.lstrip().startswith("#"):
            self.bad.append(text)
        return "skip"

    def __iter__(self) -> Generator[tuple[int, dict[str, Any]], None, None]:
        import sys

        import pyarrow as pa
        import pyarrow.compute as pc

        wanted = list(dict.fromkeys(self.names))
        unraisable: list[object] = []
        hook, sys.unraisablehook = sys.unraisablehook, unraisable.append  # pyarrow's row callback fails on non-UTF-8
        rows = 0
        try:
            types = dict.fromkeys(wanted, pa.string())
            for batch in _batches(self.header, wanted, types, invalid_row=self._invalid_row, bar=self.bar):
                cols = {n: batch.column(n) for n in wanted}
                longest = max((pc.max(pc.utf8_length(c)).as_py() or 0 for c in cols.values()), default=0)
                if unraisable or longest > MAX_CELL_CHARS:
                    _refuse_table(self.header, self.indices, "undecodable bytes" if unraisable else "an overlong cell")
                yield rows, cols
                rows += batch.num_rows
        except _OverlongLineError:
            _refuse_table(self.header, self.indices, "an overlong line")
        except pa.ArrowInvalid as exc:
            _refuse_table(self.header, self.indices, str(exc))
        except pa.ArrowException as exc:  # not the table's fault: no memory, no thread to parse with
            raise MemoryError(f"reading the table: {' '.join(str(exc).split())}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{self.header.path}: cannot read the table: {exc}") from None
        finally:
            sys.unraisablehook = hook
        if unraisable:
            _refuse_table(self.header, self.indices, "undecodable bytes")


def _as_text(column: Any) -> StrArray:
    """An Arrow string array as a stripped numpy str array (one block: fixed-width text costs 4 bytes a character)."""
    import pyarrow as pa

    try:
        return np.char.strip(column.to_numpy(zero_copy_only=False).astype(str))
    except pa.ArrowException as exc:  # valid text that cannot become Python strings: memory ran out
        raise MemoryError(f"converting the columns' text: {exc}") from None


def _load_columns_arrow(header: TableHeader, indices: Sequence[int]) -> tuple[list[StrArray], list[str]]:
    """The chosen columns by pyarrow, and the text of rows with the wrong field count (comments skipped)."""
    blocks = _TextBlocks(header, indices)
    parts: list[list[StrArray]] = [[] for _ in indices]
    with closing(iter(blocks)) as it:
        for _, cols in it:
            for k, name in enumerate(blocks.names):
                parts[k].append(_as_text(cols[name]))
    return [np.concatenate(p) if p else np.zeros(0, dtype=str) for p in parts], blocks.bad


def _refuse_table(header: TableHeader, indices: Sequence[int], why: str) -> NoReturn:
    """Raise the InputError of a table the parser refused, naming the first line at fault."""
    found = first_problem(
        header.path, data_line=header.data_line, width=len(header.columns), delimiter=header.delimiter, indices=indices
    )
    if found is not None:
        raise InputError(f"{header.path}: {found}")
    msg = why.splitlines()[0][:120].encode("unicode_escape").decode("ascii")
    if "UTF8" in msg or "utf8" in msg.lower():
        raise InputError(f"{header.path}: expected UTF-8 text, found invalid bytes ({msg})")
    raise InputError(f"{header.path}: expected {len(header.columns)} fields per row as in the header, {msg}")


@dataclass(frozen=True)
class Parsed:
    """A table's chosen columns parsed: the time as int64 ns, the others as float64 groups.

    Attributes:
        t_ns: ``(M,)`` stamps, int64 ns.
        groups: one ``(M, w)`` float64 array per group of the other columns, in order
            (the gyro's three, the accelerometer's three, the quaternion's four).
        partial_last: ``(line number, text)`` of a cut-short last line, dropped.
        unit_last: every row of the last group is a finite quaternion of norm 1 to 1e-3,
            already divided by its norm (see :func:`orientation_from_quat`).
    """

    t_ns: NDArray[np.int64]
    groups: list[NDArray[np.float64]]
    partial_last: tuple[int, str] | None = None
    unit_last: bool = False


#: Bytes at the start of a plain file whose lines set the estimate of its row count.
_SAMPLE_BYTES = 1 << 20


def _row_estimate(header: TableHeader) -> int:
    """About how many data rows a table has: its size over the line length of its first MiB, plus 5 %.

    The whole file when it is that short (an exact bound); a guess for a
    compressed one. A low estimate costs the outputs growing (:class:`_Outputs`),
    not a pass over the file to count its lines.
    """
    if compressed.compression(header.path) is not None:
        return 1 << 16
    size = header.path.stat().st_size
    with header.path.open("rb") as fh:
        sample = fh.read(_SAMPLE_BYTES)
    lines = sample.count(b"\n") + 1
    if len(sample) >= size:
        return max(lines - header.data_line, 1)
    return max(int(lines * 1.05 * size / max(len(sample), 1)) - header.data_line, 1)


class _Outputs:
    r"""The output arrays, allocated once at :func:`_row_estimate` rows and filled block by block.

    An estimate too small (shorter lines further on, a compressed file) grows the
    arrays in place by half again; the rows left unused are cut off at the end.
    """

    def __init__(self, header: TableHeader, widths: Sequence[int]) -> None:
        rows = _row_estimate(header)
        self.rows = 0
        self.t_ns = np.empty(rows, np.int64)
        self.groups = [np.empty((rows, w), np.float64) for w in widths]
        self.slots = [(g, j) for g, w in enumerate(widths) for j in range(w)]
        self.unit_last = True

    def _fit(self, rows: int) -> None:
        if self.rows + rows > self.t_ns.size:
            size = max(self.rows + rows, self.t_ns.size + self.t_ns.size // 2)
            self.t_ns.resize(size, refcheck=False)  # nothing else refers to the arrays
            for g in self.groups:
                g.resize((size, g.shape[1]), refcheck=False)

    def put(
        self, t_ns: NDArray[np.int64], values: Sequence[NDArray[np.float64]], norm: NDArray[np.float64] | None = None
    ) -> None:
        """Append one block: its stamps and one ``(n,)`` array per float column.

        ``norm``, when given, is the ``(n,)`` norm of the last four columns, every row unit
        (:attr:`Parsed.unit_last`): they are divided by it as they are copied in.
        """
        self.unit_last &= norm is not None
        n = t_ns.size
        self._fit(n)
        self.t_ns[self.rows : self.rows + n] = t_ns
        targets = [self.groups[g][self.rows : self.rows + n, j] for g, j in self.slots]
        copied = len(values) if norm is None else len(values) - 4
        for target, v in zip(targets[:copied], values[:copied], strict=True):
            target[...] = v
        if norm is not None:
            for target, v in zip(targets[copied:], values[copied:], strict=True):
                np.divide(v, norm, out=target)
        self.rows += n

    def done(self, partial_last: tuple[int, str] | None = None) -> Parsed:
        """The arrays cut to the rows read (in place)."""
        self.t_ns.resize(self.rows, refcheck=False)
        for g in self.groups:
            g.resize((self.rows, g.shape[1]), refcheck=False)
        return Parsed(self.t_ns, self.groups, partial_last, self.unit_last and self.rows > 0)


def load_typed_columns(  # noqa: PLR0917
    header: TableHeader,
    cols: Sequence[Column],
    time_unit: str,
    widths: Sequence[int],
    integer_stamps: bool = False,
    quat_last: bool = False,
    bar: Progress | None = None,
) -> Parsed | None:
    """The columns ``cols`` parsed by Arrow in C++ (the first as exact int64 ns, the rest as float64), or ``None``.

    The fast path for the common table: plain decimal stamps (integer ns, or
    seconds, ms, µs, in exponent notation too, rounded to the ns as the strict parse
    rounds: :func:`_decimal_ns`) and numbers, every
    row whole, NaN only as :data:`NAN_CELLS` spell it (an empty cell, ``nan``);
    a whitespace table's runs of blanks are made single spaces and its comment
    lines empty first where there are any (:func:`_single_spaced`), a delimited
    table's comment rows empty (:func:`_uncommented`).
    Anything else (an integer-ns stamp with an exponent, more than 40 decimals, text, another NaN
    such as ``nan(1)``, a comment row in a block with a quote among its rows, a
    cut-short or overlong row) returns ``None``, and
    the table is read as text (:func:`load_parsed_columns`), strictly and with
    messages naming the row. ``integer_stamps`` takes only integers in
    ``time_unit`` (the layout check of :func:`check_layout_time`); with
    ``quat_last`` the last four columns are a quaternion, divided by its norm
    (found on the block's thread) where every row is unit (:attr:`Parsed.unit_last`).
    Read block by block into the output arrays (``widths`` columns per group,
    see :class:`Parsed`), several blocks at once: the peak is those arrays and
    a fixed multiple of a block.
    """
    import pyarrow as pa

    indices = [c.index for c in cols]
    if len(set(indices)) != len(indices):
        return None
    wanted = [f"c{i}" for i in indices]
    digits = TIME_SCALE_DIGITS[time_unit]
    stamps = pa.int64() if digits == 0 or integer_stamps else pa.string()
    types = {name: stamps if k == 0 else pa.float64() for k, name in enumerate(wanted)}
    out = _Outputs(header, widths)
    try:
        finish = partial(_typed_block, wanted=wanted, digits=digits, quat_last=quat_last)
        with closing(_batches(header, wanted, types, finish=finish, bar=bar, null_values=NAN_CELLS)) as blocks:
            for block in blocks:
                if block is None:
                    return None
                arrays, norm = block
                out.put(arrays[0], arrays[1:], norm)
    except (pa.ArrowInvalid, MemoryError, OSError, UnicodeDecodeError, InputError, _OverlongLineError):
        return None  # the text path says what is wrong
    return out.done()


def _typed_block(
    table: Any, chunk: memoryview, wanted: Sequence[str], digits: int, quat_last: bool
) -> tuple[list[NDArray[Any]], NDArray[np.float64] | None] | None:
    """One block of :func:`load_typed_columns`: stamps in int64 ns and the float64 columns; ``None`` to read as text.

    Runs on the block's parsing thread (Arrow and numpy release the GIL).
    A block that may have a line of :data:`MAX_CELL_CHARS` bytes, and so a
    cell the text path refuses, goes there. With ``quat_last``, the last four
    columns' norm is returned beside them when every row is unit to 1e-3
    (:meth:`_Outputs.put` divides by it as it copies them); ``None`` otherwise.
    """
    import pyarrow as pa

    if not _short_lines(chunk, MAX_CELL_CHARS):
        return None
    stamps = table.column(wanted[0]).combine_chunks()
    if stamps.type == pa.string():
        t_ns = _decimal_ns(stamps, digits)
    elif stamps.null_count:
        t_ns = None
    else:
        t_ns = _scaled_ns(stamps.to_numpy(), digits)
    if t_ns is None:
        return None
    columns = [table.column(n) for n in wanted[1:]]
    floats = [c.to_numpy() for c in columns]  # a null (a cell of NAN_CELLS) is NaN
    # Arrow also reads "nan(1)" or " nan" as NaN, which the text path refuses or reads otherwise.
    if any(np.count_nonzero(np.isnan(f)) != c.null_count for f, c in zip(floats, columns, strict=True)):
        return None
    if quat_last:
        norm = _quat_norm(*floats[-4:])
        if np.all(np.abs(norm - 1.0) <= UNIT_TOLERANCE):
            return [t_ns, *floats], norm
    return [t_ns, *floats], None


def _quat_norm(
    w: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64]
) -> NDArray[np.float64]:
    """‖q‖ of each row from its four components, summed in the order np.linalg.norm sums a row.

    That order makes the rows divided by it here the same to the bit wherever they are
    divided (:meth:`_Outputs.put`, :func:`orientation_from_quat`).
    """
    with np.errstate(over="ignore"):  # a norm past 1e154 is inf: not unit, and refused as such
        norm: NDArray[np.float64] = np.sqrt(w * w + x * x + y * y + z * z)
    return norm


def _short_lines(chunk: memoryview, limit: int) -> bool:
    r"""Whether every line of ``chunk`` is surely shorter than ``limit`` bytes (lines end at ``\n`` or ``\r``).

    Each piece of ``limit // 2`` bytes holding a line end is enough, and
    cheaper to see than where each line ends: a line of ``limit // 2`` bytes
    or more may fail the test.
    """
    step = limit // 2
    whole = len(chunk) // step * step
    if whole == 0:
        return len(chunk) < limit
    # Each piece as one bytes item: NumPy's find stops at its first line end (a line end is never a trailing NUL).
    pieces = np.frombuffer(chunk[:whole], f"S{step}")
    ended = np.strings.find(pieces, b"\n") >= 0
    if not ended.all():  # a table with CR alone between its lines, or a long line
        ended[~ended] = np.strings.find(pieces[~ended], b"\r") >= 0
    return bool(ended.all())


def _scaled_ns(values: NDArray[np.int64], digits: int) -> NDArray[np.int64] | None:
    """Integer stamps times ``10**digits``; ``None`` if one of them would leave int64."""
    if digits == 0:
        return values
    limit = np.iinfo(np.int64).max // 10**digits
    if values.size and (values.max() > limit or values.min() < -limit):
        return None
    return values * np.int64(10**digits)


def _decimal_ns(text: Any, digits: int) -> NDArray[np.int64] | None:
    """Plain decimal stamps (an Arrow string array) times ``10**digits``, exactly, by Arrow's decimal parse.

    ``None`` for anything the strict parser (:func:`parse_time_ns`) might read
    differently: a cell longer than :data:`MAX_NUMBER_CHARS`, an exponent of more than
    :data:`MAX_EXPONENT_DIGITS` digits (or a cell its grammar refuses, where one has an
    exponent), more than :data:`_ROUND_SCALE` decimals, a value outside int64 ns.
    Arrow's decimal is the exact integer ``value * 10**digits``, exponent notation
    (numpy's and MATLAB's ``1.4036e+09``) included, rounded half away from zero as the
    strict parse rounds where the value has more decimals (:func:`_rounded`); its low
    64 bits are the stamp when the high 64 bits only extend their sign.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    if len(text) == 0:
        return np.zeros(0, np.int64)
    offsets = np.frombuffer(text.buffers()[1], np.int32)[text.offset : text.offset + len(text) + 1]
    cells = bytes(memoryview(text.buffers()[2])[offsets[0] : offsets[-1]])  # every cell's text, one after another
    if pc.max(pc.binary_length(text)).as_py() > MAX_NUMBER_CHARS:
        return None
    # Arrow reads exponents of any length and forms the strict grammar refuses: each cell is held to it.
    if (b"e" in cells or b"E" in cells) and not pc.all(pc.match_substring_regex(text, _EXPONENT_STAMP)).as_py():
        return None
    try:
        scaled = pc.cast(text, pa.decimal128(38, digits))
    except pa.ArrowInvalid:  # more digits than a nanosecond (rounded), or not a plain decimal (None)
        scaled = _rounded(text, digits)
        if scaled is None:
            return None
    words = np.frombuffer(scaled.buffers()[1], np.int64).reshape(-1, 2)[scaled.offset : scaled.offset + len(scaled)]
    low, high = words[:, 0], words[:, 1]
    if not np.array_equal(high, low >> 63):
        return None
    return low


def _rounded(text: Any, digits: int) -> Any:
    """Decimal text (an Arrow string array) rounded to ``digits`` decimals half away from zero, as decimal128.

    In decimal arithmetic (no binary floats): read with :data:`_ROUND_SCALE` decimals,
    rounded as :func:`~imuprop.readers.stamps.parse_time_ns` rounds, narrowed; ``None``
    where Arrow cannot (more decimals, not a decimal, too large).
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    try:
        wide = pc.cast(text, pa.decimal256(76, _ROUND_SCALE))
        return pc.cast(pc.round(wide, ndigits=digits, round_mode="half_towards_infinity"), pa.decimal128(38, digits))
    except pa.ArrowInvalid:
        return None


def load_parsed_columns(  # noqa: PLR0917
    header: TableHeader,
    cols: Sequence[Column],
    time_unit: str,
    widths: Sequence[int],
    check_layout: bool,
    bar: Progress | None = None,
) -> Parsed:
    """The columns ``cols`` (time first) of a table, parsed from their text block by block.

    Each block's text is parsed into int64 ns (:func:`parse_time_ns`, exact) and
    float64 (:func:`parse_arrow_float`) and written into the output arrays
    (``widths`` columns per group, see :class:`Parsed`) before the next block is
    read, so the peak is those arrays and a fixed multiple of a block.
    ``check_layout`` applies :func:`check_layout_time` to the stamps.

    Raises:
        InputError: as :func:`load_table_columns`, :func:`parse_time_ns` and
            :func:`parse_float`; a row of the wrong width is named before a
            cell that is not a number in the same block.
        _OtherWhitespaceError: a whitespace table only :func:`load_table_columns` reads as Python splits it.
    """
    blocks = _TextBlocks(header, [c.index for c in cols], bar)
    out = _Outputs(header, widths)
    with closing(iter(blocks)) as it:
        for first, arrays in it:
            try:
                t, values = _parse_block(
                    header, cols, time_unit, check_layout, first, [arrays[n] for n in blocks.names]
                )
            except InputError:
                if blocks.bad:
                    _partial_last(header, blocks.bad)  # a row of the wrong width is the first fault
                raise
            out.put(t, values)
    return out.done(_partial_last(header, blocks.bad) if blocks.bad else None)


def _parse_block(  # noqa: PLR0917
    header: TableHeader, cols: Sequence[Column], time_unit: str, check_layout: bool, first: int, arrays: list[Any]
) -> tuple[NDArray[np.int64], list[NDArray[np.float64]]]:
    """One block of :func:`load_parsed_columns` (data rows ``first..``): its stamps and its numbers.

    Plain decimal stamps are taken by Arrow's exact decimal parse (:func:`_decimal_ns`, which leaves
    to :func:`parse_time_ns` whatever it might read differently); the others are parsed strictly.
    """
    import pyarrow.compute as pc

    layout = check_layout and read_by_layout(header, cols[0], time_unit)
    t_ns = (
        None
        if layout
        else _decimal_ns(pc.utf8_trim_whitespace(arrays[0].combine_chunks()), TIME_SCALE_DIGITS[time_unit])
    )
    if t_ns is None:
        text = _as_text(arrays[0])
        if check_layout:
            check_layout_time(header, cols[0], text, time_unit, first)
        t_ns = parse_time_ns(text, time_unit, header.path, cols[0].name, first)
        del text  # the block's fixed-width text goes before the next column is parsed
    return t_ns, [parse_arrow_float(a, header.path, c.name, first) for a, c in zip(arrays[1:], cols[1:], strict=True)]


def parse_arrow_float(column: Any, path: Path, name: str, first_row: int = 0) -> NDArray[np.float64]:
    """An Arrow string array parsed to float64 as :func:`parse_float` parses its text, without numpy text.

    Arrow's string to double is correctly rounded, as Python's ``float`` is;
    what Arrow refuses (or reads as NaN without saying ``nan``) goes through
    :func:`parse_float`, which accepts what Python accepts and names the row
    of anything else.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    trimmed = pc.utf8_trim_whitespace(column)
    try:
        out = pc.cast(pc.if_else(pc.equal(trimmed, ""), pa.scalar("nan"), trimmed), pa.float64())
    except pa.ArrowInvalid:
        return parse_float(_as_text(trimmed), path, name, first_row)
    nan = pc.is_nan(out)
    if pc.any(nan).as_py():
        said = pc.is_in(pc.utf8_lower(pc.filter(trimmed, nan)), value_set=pa.array(["", "nan", "+nan", "-nan"]))
        if not pc.all(said).as_py():  # Arrow reads "nan(1)" too; Python does not
            return parse_float(_as_text(trimmed), path, name, first_row)
    return cast("NDArray[np.float64]", out.to_numpy(zero_copy_only=False))


def parse_float(values: NDArray[Any], path: Path, column: str, first_row: int = 0) -> NDArray[np.float64]:
    """Parse a text column to float64; empty cells become NaN (reported later as non-finite).

    A column already parsed (float64) is returned as it is.

    Raises:
        InputError: a cell that is not a number (its data row named, counting
            ``first_row`` rows before ``values``).
    """
    if values.dtype.kind == "f":
        return cast("NDArray[np.float64]", values)
    cells = np.where(values == "", "nan", values)
    try:
        return cells.astype(np.float64)
    except ValueError:
        bad = next(i for i, v in enumerate(cells) if not _is_number(v))
        raise InputError(
            f"{path}: column {column!r}: expected numbers, found {str(cells[bad])!r} in data row {first_row + bad + 1}"
        ) from None


def _pick(header: TableHeader, spec: str, what: str) -> Column:
    """A column named by the user: exact name, base name, or 0-based index."""
    for c in header.columns:
        if spec in (c.name, c.name.lstrip("#").strip()) or spec.lower() == c.base:
            return c
    if spec.isdigit() and int(spec) < len(header.columns):
        return header.columns[int(spec)]
    raise InputError(f"{header.path}: {what} {spec!r} not found; columns: {', '.join(header.names)}")


def _axis_columns(header: TableHeader, pattern: re.Pattern[str], axes: str, what: str = "") -> list[Column] | None:
    """The columns of the one name family (``gx…``, ``gyro_x…``) that has every axis.

    Raises:
        InputError: two families have every axis (``gx,gy,gz`` and ``wx,wy,wz``):
            which one is meant is the user's call (``what`` names the option).
    """
    families: dict[str, dict[str, Column]] = {}
    for c in header.columns:
        m = pattern.match(c.base)
        if m:
            # An indexed component (gyro[0]) is the axis of its position in ``axes``.
            group = "axis" if m.group("axis") is not None else "index"
            axis = m.group("axis") or axes[int(m.group("index"))]
            family = c.base[: m.start(group)] + "*" + c.base[m.end(group) :]
            families.setdefault(family, {}).setdefault(axis, c)
    complete = [f for f in families.values() if all(a in f for a in axes)]
    if len(complete) > 1 and what:
        sets = "; ".join(",".join(f[a].name for a in axes) for f in complete)
        raise InputError(
            f"{header.path}: several column sets could be the {what.replace('_cols', '')} columns ({sets}); "
            f"name one with {what}=X,Y,Z"
        )
    return [complete[0][a] for a in axes] if complete else None


def quaternion_columns(header: TableHeader) -> list[Column] | None:
    """The w, x, y, z quaternion columns named in the header, in that order, if all four are there.

    Recognises ``qw…qz`` / ``q_w`` / ``q_RS_w`` / ``opt_qw`` / ``orientation_w`` in any
    order, PX4's ``q[0]…q[3]`` (w first), and bare ``W,X,Y,Z`` (any order, or a
    ``W`` followed by ``X, Y, Z`` where other ``X, Y, Z`` columns follow).
    """
    cols = _axis_columns(header, _QUAT_NAME, "wxyz")
    if cols is not None:
        return cols
    bare = [c for c in header.columns if c.base in ("w", "x", "y", "z")]
    if len({c.base for c in bare}) == 4 and len(bare) == 4:
        return sorted(bare, key=lambda c: "wxyz".index(c.base))
    # RepoIMU's W;X;Y;Z;X;Y;Z;…: the W column and the three after it.
    ws = [c.index for c in bare if c.base == "w"]
    every = header.columns
    if len(ws) == 1 and ws[0] + 3 < len(every) and [c.base for c in every[ws[0] + 1 : ws[0] + 4]] == ["x", "y", "z"]:
        return list(every[ws[0] : ws[0] + 4])
    return None


def time_column(header: TableHeader, spec: str | None) -> Column:
    """The time column: named by ``spec`` or recognised by name."""
    if spec is not None:
        return _pick(header, spec, "time column")
    found = [c for c in header.columns if c.base in _TIME_BASES]
    if len(found) > 1:
        raise InputError(
            f"{header.path}: several columns could be the time ({', '.join(c.name for c in found)}); "
            "name one with time_col=NAME"
        )
    if found:
        return found[0]
    raise InputError(
        f"{header.path}: no time column recognised (expected t, time, timestamp or one named by time_col); "
        f"columns: {', '.join(header.names)}"
    )


def layout_time_unit(header: TableHeader, col: Column) -> str | None:
    """The time unit a known layout implies for ``col``: ``us`` for PX4's export, else ``None``.

    PX4's ``ulog2csv`` writes ``timestamp`` (µs since boot, no unit in the
    header) beside indexed columns (``gyro_rad[0]``, ``q[0]``).
    """
    if col.name == "timestamp" and any(_INDEXED.match(c.name) for c in header.columns):
        return "us"
    return None


def read_by_layout(header: TableHeader, col: Column, unit: str) -> bool:
    """Whether ``col`` is read in ``unit`` only because a known layout implies it (:func:`layout_time_unit`)."""
    return col.unit is None and unit == layout_time_unit(header, col)


def check_layout_time(header: TableHeader, col: Column, text: StrArray, unit: str, first_row: int = 0) -> None:
    """Refuse a time column read in µs because of PX4's layout whose cells are not the integers PX4 writes.

    Raises:
        UnitsError: a ``timestamp`` the layout says is µs holding a decimal point or an exponent.
    """
    if not read_by_layout(header, col, unit):
        return
    bad = ~np.char.isdigit(np.char.lstrip(text, "+-"))
    if np.any(bad):
        row = int(np.argmax(bad))
        raise UnitsError(
            f"{header.path}: time column {col.name!r}: expected the integer µs of PX4's export beside its indexed "
            f"columns, found {str(text[row])!r} in data row {first_row + row + 1}; pass time_unit='s|ms|us|ns'"
        )


def resolve_time_unit(header: TableHeader, col: Column, option: str | None) -> str:
    """The time unit from the header, else ``option``, else the layout's, else an error asking for ``--time-unit``."""
    if col.unit is not None:
        unit = _TIME_UNIT_ALIASES.get(col.unit)
        if unit is None:
            raise UnitsError(
                f"{header.path}: time column {col.name!r}: unknown unit {col.unit!r}; expected s, ms, us or ns"
            )
        if option is not None and _TIME_UNIT_ALIASES.get(option, option) != unit:
            raise UnitsError(
                f"time_unit {option!r} contradicts the header of {header.path}, whose time column is {col.name!r}; "
                "drop one of them",
                param="time_unit",
            )
        return unit
    if option is None:
        implied = layout_time_unit(header, col)
        if implied is not None:
            return implied
        raise UnitsError(f"{header.path}: time column {col.name!r} states no unit; pass time_unit='s|ms|us|ns'")
    unit = _TIME_UNIT_ALIASES.get(option.lower())
    if unit is None:
        raise UnitsError(f"time_unit {option!r}: expected s, ms, us or ns", param="time_unit")
    return unit


def resolve_gyro_unit(header: TableHeader, cols: Sequence[Column], option: str | None) -> tuple[str, str]:
    """The gyro unit and where it came from (``header`` or ``option``)."""
    stated = {c.unit for c in cols}
    if None not in stated:
        units = {_GYRO_UNIT_ALIASES.get(u or "") for u in stated}
        if None in units or len(units) != 1:
            raise UnitsError(
                f"{header.path}: gyro columns state units {sorted(u or '' for u in stated)}; "
                "expected one of rad/s, deg/s"
            )
        unit = units.pop()
        assert unit is not None
        if option is not None and _GYRO_UNIT_ALIASES.get(option, option) != unit:
            raise UnitsError(
                f"gyro_unit {option!r} contradicts the header of {header.path}, which says {unit}", param="gyro_unit"
            )
        return unit, "header"
    if option is None:
        raise UnitsError(
            f"{header.path}: gyro columns {', '.join(c.name for c in cols)} state no unit; pass gyro_unit='rad/s|deg/s'"
        )
    unit = _GYRO_UNIT_ALIASES.get(option.lower())
    if unit is None:
        raise UnitsError(f"gyro_unit {option!r}: expected rad/s or deg/s", param="gyro_unit")
    return unit, "option"


def _check_units_stated(
    header: TableHeader, tcol: Column, gyro: Sequence[Column], options: ReadOptions, increments: bool
) -> None:
    """Refuse, in one message, a table missing both its time unit and its gyro (or delta-angle) unit.

    One missing unit alone is refused by :func:`resolve_time_unit`, :func:`resolve_gyro_unit`
    or :func:`resolve_delta_unit`.
    """
    time_missing = tcol.unit is None and options.time_unit is None and layout_time_unit(header, tcol) is None
    gyro_missing = any(c.unit is None for c in gyro) and options.gyro_unit is None
    if time_missing and gyro_missing:
        what, units = ("delta-angle", "rad|deg") if increments else ("gyro", "rad/s|deg/s")
        raise UnitsError(
            f"{header.path}: time column {tcol.name!r} and {what} columns {', '.join(c.name for c in gyro)} "
            f"state no unit; pass time_unit='s|ms|us|ns' and gyro_unit='{units}'"
        )


@dataclass(frozen=True)
class Layout:
    """Which columns hold what, and in which units."""

    header: TableHeader
    time: Column
    time_unit: str
    gyro: list[Column]
    gyro_unit: str
    gyro_unit_from: str
    accel: list[Column] | None
    accel_scale: float | None
    quat: list[Column] | None
    increments: bool = False


def resolve_delta_unit(header: TableHeader, cols: Sequence[Column], option: str | None) -> tuple[str, str]:
    """The unit of delta-angle columns (``rad`` or ``deg``) and where it came from (``header`` or ``option``)."""
    stated = {c.unit for c in cols}
    names = ", ".join(c.name for c in cols)
    if None not in stated:
        units = {_DELTA_UNIT_ALIASES.get(u or "") for u in stated}
        if None in units or len(units) != 1:
            found = sorted(u or "" for u in stated)
            raise UnitsError(f"{header.path}: delta-angle columns {names} state units {found}; expected rad or deg")
        unit = units.pop()
        assert unit is not None
        if option is not None and _DELTA_UNIT_ALIASES.get(option.lower()) != unit:
            raise UnitsError(
                f"gyro_unit {option!r} contradicts the header of {header.path}, which says {unit}", param="gyro_unit"
            )
        return unit, "header"
    unit = _DELTA_UNIT_ALIASES.get((option or "").lower())
    if unit is None:
        raise UnitsError(
            f"{header.path}: delta-angle columns {names} state no unit; expected gyro_unit='rad|deg'"
            + (f", found {option!r}" if option else "")
        )
    return unit, "option"


def _gyro_columns(header: TableHeader, options: ReadOptions) -> tuple[list[Column], bool]:
    """The three gyro (or delta-angle) columns and whether they hold increments."""
    if options.gyro_cols is not None:
        gyro = [_pick(header, s, "gyro column") for s in options.gyro_cols]
        if len({c.index for c in gyro}) != 3:
            raise InputError(
                f"gyro_cols {','.join(options.gyro_cols)}: expected three different columns of {header.path}",
                param="gyro_cols",
            )
        named = _axis_columns(header, _DELTA_NAME, "xyz") or []
        return gyro, options.input == "delta-angle" or {c.index for c in gyro} == {c.index for c in named}
    rates = _axis_columns(header, _GYRO_NAME, "xyz", "gyro_cols")
    deltas = _axis_columns(header, _DELTA_NAME, "xyz", "gyro_cols")
    if rates is not None and options.input != "delta-angle":
        return rates, False
    if deltas is not None and options.input != "rate":
        return deltas, True
    raise InputError(
        f"{header.path}: no {'delta-angle' if options.input == 'delta-angle' else 'gyro'} columns recognised "
        "(expected e.g. gx,gy,gz / wx,wy,wz / gyro_x… for rates, dtheta_x / delta_angle_x… for increments, or "
        f"gyro_cols='X,Y,Z'); columns: {', '.join(header.names)}"
    )


def recognise(header: TableHeader, options: ReadOptions) -> Layout:
    """Find the time, gyro, accelerometer and quaternion columns and their units.

    Raises:
        InputError: no gyro columns recognised (the columns seen are listed).
        UnitsError: a unit missing from both the header and the options.
    """
    tcol = time_column(header, options.time_col)
    gyro, increments = _gyro_columns(header, options)
    _check_units_stated(header, tcol, gyro, options, increments)
    time_unit = resolve_time_unit(header, tcol, options.time_unit)
    resolve = resolve_delta_unit if increments else resolve_gyro_unit
    gyro_unit, source = resolve(header, gyro, options.gyro_unit)
    accel = _axis_columns(header, _ACCEL_NAME, "xyz")
    scale = None
    if accel is not None:
        units = {c.unit for c in accel}
        scale = _ACCEL_UNIT_ALIASES.get(units.pop() or "") if len(units) == 1 else None
    return Layout(
        header, tcol, time_unit, gyro, gyro_unit, source, accel, scale, quaternion_columns(header), increments
    )


def orientation_from_columns(
    t_ns: NDArray[np.int64], quat_text: Sequence[NDArray[Any]], path: Path, names: Sequence[str], source: str
) -> OrientationSeries | None:
    """:func:`orientation_from_quat` of w, x, y, z text columns (each parsed by :func:`parse_float`)."""
    quat = np.stack([parse_float(v, path, n) for v, n in zip(quat_text, names, strict=True)], axis=1)
    return orientation_from_quat(t_ns, quat, path, names, source)


def orientation_from_quat(  # noqa: PLR0917
    t_ns: NDArray[np.int64],
    quat_wxyz: NDArray[np.float64],
    path: Path,
    names: Sequence[str],
    source: str,
    normalised: bool = False,
) -> OrientationSeries | None:
    """An :class:`OrientationSeries` from ``(M, 4)`` w, x, y, z rows; NaN and all-zero rows skipped and counted.

    An all-zero row is a tracker's "no value" (RepoIMU writes ``0;0;0;0`` where
    the motion capture lost the body), counted with the non-finite rows. Other
    rows whose quaternion is not unit to 1e-3 are refused (the file is not a
    quaternion in the stated order), rather than normalised silently. Rows are
    put in time order and the first of each stamp kept; how many places stepped
    back and how many rows repeated a stamp are counted (``unsorted``,
    ``dropped_duplicates``). ``normalised`` says every row is already a finite
    unit quaternion divided by its norm (:attr:`Parsed.unit_last`).
    """
    quat = quat_wxyz
    increasing = bool(np.all(t_ns[1:] > t_ns[:-1]))
    if normalised and increasing:
        return OrientationSeries(t_ns.copy(), quat, source=source)
    norm = _quat_norm(*(quat[:, k] for k in range(4)))
    if increasing and np.all(np.abs(norm - 1.0) <= UNIT_TOLERANCE):
        # Every row finite, non-zero and unit (a NaN or inf fails the test), stamps increasing: all kept as they are.
        return OrientationSeries(t_ns.copy(), quat / norm[:, None], source=source)
    finite = np.all(np.isfinite(quat), axis=1) & np.any(quat != 0.0, axis=1)
    if not np.any(finite):
        return None
    off = np.abs(norm[finite] - 1.0) > UNIT_TOLERANCE
    if np.any(off):
        i = int(np.flatnonzero(finite)[np.argmax(off)])
        raise InputError(
            f"{path}: quaternion columns {', '.join(names)}: expected unit quaternions, found norm "
            f"{norm[i]:.6g} in data row {i + 1}"
        )
    q = quat[finite] / norm[finite, None]
    t = t_ns[finite]
    # Stamps as recorded may repeat or step back; a reference needs them strictly
    # increasing, so it keeps the first row of each stamp in time order.
    order = np.argsort(t, kind="stable")
    keep = np.ones(order.size, dtype=bool)
    keep[1:] = np.diff(t[order]) > 0
    idx = order[keep]
    return OrientationSeries(
        t[idx],
        q[idx],
        source=source,
        skipped_nonfinite=int(np.count_nonzero(~finite)),
        dropped_duplicates=int(order.size - idx.size),
        unsorted=int(np.count_nonzero(np.diff(t) < 0)),
    )


def _load_parsed(header: TableHeader, lay: Layout, cols: Sequence[Column], options: ReadOptions) -> Parsed:
    """The chosen columns parsed: Arrow's typed path, else block by block from text, else (whitespace) whole.

    With ``options.progress``, a bar on a terminal counts the bytes of the file read; it starts
    again for the text path's second pass, and says so.
    """
    size = header.path.stat().st_size
    with Progress(size, f"reading {header.path.name}", enabled=options.progress) as bar:
        return _parsed(header, lay, cols, options, bar)


def _parsed(header: TableHeader, lay: Layout, cols: Sequence[Column], options: ReadOptions, bar: Progress) -> Parsed:
    widths = [3] + ([3] if lay.accel is not None else []) + ([4] if lay.quat is not None else [])
    check = options.time_unit is None
    # PX4's layout says µs because its stamps are integers: Arrow reads only integers there.
    integers = check and read_by_layout(header, lay.time, lay.time_unit)
    typed = load_typed_columns(header, cols, lay.time_unit, widths, integers, lay.quat is not None, bar)
    if typed is not None:
        return typed
    bar.restart("again, as text")
    try:
        return load_parsed_columns(header, cols, lay.time_unit, widths, check, bar)
    except _OtherWhitespaceError:
        bar.restart("again, as text split by Python")
    loaded = load_table_columns(header, [c.index for c in cols])
    text = loaded.text
    if check and text[0].size:
        check_layout_time(header, lay.time, text[0], lay.time_unit)
    t_ns = parse_time_ns(text[0], lay.time_unit, header.path, lay.time.name)
    values = [parse_float(v, header.path, c.name) for v, c in zip(text[1:], cols[1:], strict=True)]
    bounds = np.cumsum([0, *widths])
    groups = [np.stack(values[i:j], axis=1) for i, j in pairwise(bounds)]
    return Parsed(t_ns, groups, loaded.partial_last)


def read(path: Path, options: ReadOptions) -> GyroStream:
    """Read a gyro table (see the module docstring for the layouts recognised)."""
    header = read_header(path, options.delimiter, options.skip_rows or 0)
    lay = recognise(header, options)
    cols = [lay.time, *lay.gyro, *(lay.accel or []), *(lay.quat or [])]
    parsed = _load_parsed(header, lay, cols, options)
    t_ns, groups = parsed.t_ns, parsed.groups
    if t_ns.size == 0:
        raise InputError(f"{path}: expected data rows after the header, found none")
    omega = groups[0]
    dtheta = None
    if lay.increments:
        dtheta = omega * DELTA_TO_RAD[lay.gyro_unit]
        omega = mean_rates(t_ns, dtheta)
    elif (to_rad_s := GYRO_TO_RAD_S[lay.gyro_unit]) != 1.0:
        omega *= to_rad_s
    accel = None
    events: list[Event] = []
    if parsed.partial_last is not None:
        line, row = parsed.partial_last
        t_last = int(t_ns[-1]) if t_ns.size else 0
        events.append(
            Event(
                "truncated",
                t_last,
                t_last,
                f"the last line ({line}) was cut short and is dropped: {row[:40]!r}",
                {"line": line, "count": 1},
            )
        )
    if lay.accel is not None:
        accel = groups[1]
        scale = lay.accel_scale
        if scale is None:
            # No unit stated: |a| at rest is ~1 in g and ~9.8 in m/s².
            med = float(np.nanmedian(so3.row_norms(accel)))
            scale = _G if med < 3.0 else 1.0
            events.append(
                Event(
                    "units",
                    int(t_ns[0]),
                    int(t_ns[0]),
                    f"accelerometer unit not stated; median |a| = {med:.3g}, read as {'g' if scale == _G else 'm/s^2'}",
                    {"median_norm": med},
                )
            )
        accel = accel * scale
    reference = None
    if lay.quat is not None:
        names = [c.name for c in lay.quat]
        source = f"{path}:{','.join(names)}"
        reference = orientation_from_quat(t_ns, groups[-1], path, names, source, parsed.unit_last)
    meta: dict[str, Any] = {
        "columns": list(header.names),
        "delimiter": header.delimiter or "whitespace",
        "time_column": lay.time.name,
        "time_unit": lay.time_unit,
        "gyro_columns": [c.name for c in lay.gyro],
        "gyro_input": "delta-angle" if lay.increments else "rate",
        "gyro_unit": lay.gyro_unit,
        "gyro_unit_from": lay.gyro_unit_from,
        "accel_columns": [c.name for c in lay.accel] if lay.accel else None,
        "quaternion_columns": [c.name for c in lay.quat] if lay.quat else None,
    }
    return GyroStream(
        t_ns=t_ns,
        omega_b=omega,
        source=str(path),
        format="csv",
        time_source="file",
        reference=reference,
        accel=accel,
        events=tuple(events),
        meta=meta,
        dtheta_b=dtheta,
    )


def describe(path: Path, options: ReadOptions) -> dict[str, Any]:
    """Columns and units recognised, for ``imuprop info``."""
    header = read_header(path, options.delimiter, options.skip_rows or 0)
    lay = recognise(header, options)
    return {
        "format": "csv",
        "columns": list(header.names),
        "delimiter": header.delimiter or "whitespace",
        "has_header": header.has_header,
        "time": {"column": lay.time.name, "unit": lay.time_unit},
        "gyro": {
            "columns": [c.name for c in lay.gyro],
            "input": "delta-angle" if lay.increments else "rate",
            "unit": lay.gyro_unit,
            "unit_from": lay.gyro_unit_from,
        },
        "accel": [c.name for c in lay.accel] if lay.accel else None,
        "quaternion": [c.name for c in lay.quat] if lay.quat else None,
    }
