"""Reference orientations: what drift is measured against.

A reference (``--reference REF``) is one of

* a **file**: a EuRoC ground-truth CSV (``#timestamp, …, q_RS_w [], q_RS_x [], …``),
  any table whose header names quaternion columns (``qw,qx,qy,qz`` in any
  order, ``q_w``, ``q_RS_w``, ``opt_qw``, ``orientation_w``, bare ``W,X,Y,Z``)
  or whose columns are named with ``--reference-cols W,X,Y,Z`` (in w, x, y, z
  order) and ``--reference-time-col``, or a TUM trajectory (``t tx ty tz qx qy
  qz qw``, whitespace-separated, time in seconds, ``#`` comments);
* a **topic** of the log itself (bags and MCAP: ``PoseStamped``,
  ``QuaternionStamped``, ``Odometry``, ``Imu.orientation``);
* the **log itself** (``--reference LOG``): its own quaternion columns, or its
  ``Imu.orientation`` where the reader found it valid.

Rows whose quaternion is not finite are skipped and counted in
:attr:`~imuprop.model.OrientationSeries.skipped_nonfinite`; nothing is
interpolated across them silently (association reports samples outside the
reference's span as such). Tables are parsed by :mod:`imuprop.readers.tabular`,
so time columns are read from their decimal text straight to int64 ns.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from imuprop.errors import ConfigError, InputError, ReferenceDataError, UnitsError
from imuprop.model import GyroStream, OrientationSeries
from imuprop.readers import find_reader, tabular

# TUM columns: t tx ty tz qx qy qz qw; the quaternion as w, x, y, z.
_TUM_QUAT = (7, 4, 5, 6)
_TUM_FIELDS = 8
# An integer stamp this large can only be nanoseconds (1e17 µs is 3 000 years).
_NS_MAGNITUDE = 10**17


def _first_data_fields(path: Path) -> list[str]:
    """Fields of the first line that is neither blank nor a ``#`` comment (whitespace-split)."""
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            text = line.strip()
            if text and not text.startswith("#"):
                return text.split()
    return []


def _is_tum(path: Path, header: tabular.TableHeader) -> bool:
    if path.suffix.lower() == ".tum":
        return True
    if header.delimiter not in (None, "\t"):
        return False
    if header.has_header and not header.names[0].startswith("#"):
        return False
    fields = _first_data_fields(path)
    return len(fields) == _TUM_FIELDS and all(tabular._is_number(f) for f in fields)


def _tum_header(path: Path) -> tabular.TableHeader:
    cols = tuple(tabular.Column(i, n, n, None) for i, n in enumerate(("t", "tx", "ty", "tz", "qx", "qy", "qz", "qw")))
    # data_line 0: the whitespace loader skips blank and '#' lines itself.
    return tabular.TableHeader(path, None, cols, has_header=False, data_line=0)


def _time_unit(header: tabular.TableHeader, col: tabular.Column, text: np.ndarray, option: str | None) -> str:
    """The time column's unit: header, option, or ns for integer epoch stamps (EuRoC writes ``#timestamp``)."""
    if col.unit is not None or option is not None:
        return tabular.resolve_time_unit(header, col, option)
    sample = text[: min(text.size, 1000)]
    if sample.size and all(v.isdigit() for v in sample) and int(sample[0]) >= _NS_MAGNITUDE:
        return "ns"
    raise UnitsError(
        f"{header.path}: reference time column {col.name!r} states no unit; pass --reference-time-unit s|ms|us|ns"
    )


def _columns(header: tabular.TableHeader, names: Sequence[str]) -> list[tabular.Column]:
    if len(names) != 4:
        raise InputError(
            f"{header.path}: --reference-cols: expected 4 columns W,X,Y,Z (in w, x, y, z order), found {len(names)}"
        )
    return [tabular._pick(header, n.strip(), "reference column") for n in names]


def read_reference_file(
    path: str | Path,
    *,
    cols: Sequence[str] | None = None,
    time_col: str | None = None,
    time_unit: str | None = None,
    delimiter: str | None = None,
) -> OrientationSeries:
    """Read a reference orientation file (EuRoC ground truth, CSV with quaternion columns, TUM).

    Args:
        path: the file.
        cols: the quaternion's four columns in w, x, y, z order (names or 0-based
            indices), when the header does not name them recognisably.
        time_col: the time column (name or index) when it is not recognised.
        time_unit: ``s``, ``ms``, ``us`` or ``ns`` when the header does not say;
            integer stamps ≥ 1e17 are taken as ns, TUM time is in seconds.
        delimiter: force a delimiter; ``None`` detects it.

    Returns:
        The orientations, NaN rows skipped and counted, times strictly increasing.

    Raises:
        InputError: unreadable file or columns not found (the columns seen are named).
        UnitsError: the time unit cannot be known.
        ReferenceDataError: no finite orientation in the file.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: reference: no such file")
    header = tabular.read_header(p, delimiter)
    if cols is None and time_col is None and _is_tum(p, header):
        header = _tum_header(p)
        tcol = header.columns[0]
        qcols = [header.columns[i] for i in _TUM_QUAT]
        fmt = "tum"
    else:
        if cols is not None:
            qcols = _columns(header, cols)
        else:
            found = tabular.quaternion_columns(header)
            if found is None:
                raise ReferenceDataError(
                    f"{p}: expected quaternion columns (qw,qx,qy,qz / q_RS_w… / W,X,Y,Z, or --reference-cols W,X,Y,Z), "
                    f"found columns {', '.join(header.names)}"
                )
            qcols = found
        tcol = tabular.time_column(header, time_col)
        fmt = "csv"
    text = tabular.load_columns(header, [tcol.index, *(c.index for c in qcols)])
    if text[0].size == 0:
        raise ReferenceDataError(f"{p}: expected reference rows, found none")
    unit = "s" if fmt == "tum" and time_unit is None else _time_unit(header, tcol, text[0], time_unit)
    t_ns = tabular.parse_time_ns(text[0], unit, p, tcol.name)
    names = [c.name for c in qcols]
    series = tabular.orientation_from_columns(t_ns, text[1:], p, names, source=str(p))
    if series is None:
        raise ReferenceDataError(
            f"{p}: expected finite orientations in columns {', '.join(names)}, found none in {t_ns.size} rows"
        )
    return series


def _same_path(a: str | Path, b: str | Path) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def check_reference_options(
    reference: str | Path | None,
    columns: str | Sequence[str] | None = None,
    time_col: str | None = None,
    time_unit: str | None = None,
) -> None:
    """ConfigError when options that describe a reference file are given without ``--reference``.

    They would otherwise be ignored silently (the log's own orientation is used as read).
    """
    if reference:
        return
    given = [
        name
        for name, value in (
            ("--reference-cols", columns),
            ("--reference-time-col", time_col),
            ("--reference-time-unit", time_unit),
        )
        if value
    ]
    if given:
        raise ConfigError(f"{', '.join(given)}: expected together with --reference REF, which is not given")


def load_reference(
    spec: str | Path,
    *,
    log: str | Path | GyroStream | None = None,
    stream: GyroStream | None = None,
    columns: str | Sequence[str] | None = None,
    time_col: str | None = None,
    time_unit: str | None = None,
    topic_options: Mapping[str, Any] | None = None,
) -> OrientationSeries:
    """Resolve ``--reference REF`` to an orientation series.

    ``spec`` is taken, in this order, as: the log itself (same path as the
    log), a file on disk, or a topic of the log (bags and MCAP only).

    Args:
        spec: path or topic.
        log: the log's path (or its stream).
        stream: the gyro stream read from it, whose own valid orientation is
            the reference when ``spec`` is the log itself.
        columns: ``"W,X,Y,Z"`` or four names: see :func:`read_reference_file`.
        time_col: see :func:`read_reference_file`.
        time_unit: see :func:`read_reference_file`.
        topic_options: :class:`~imuprop.readers.ReadOptions` fields for reading a
            topic (``time_source``).

    Raises:
        ReferenceDataError: the log has no valid orientation of its own.
        InputError: neither a file nor a topic of the log.
    """
    if isinstance(log, GyroStream):
        stream = stream or log
        log = log.source
    if log is None and stream is not None:
        log = stream.source
    cols = [c.strip() for c in columns.split(",")] if isinstance(columns, str) else columns
    if cols is not None and (len(cols) != 4 or not all(cols)):
        raise ConfigError(f"--reference-cols {','.join(cols)}: expected 4 column names W,X,Y,Z, found {len(cols)}")
    text = str(spec)
    path = Path(text)
    if log is not None and _same_path(text, log) and cols is None and time_col is None:
        if stream is not None and stream.reference is not None:
            return stream.reference
        if stream is None and path.is_file() and stream_format(path) == "csv":
            return read_reference_file(path, time_unit=time_unit)
        raise ReferenceDataError(
            f"{log}: --reference is the log itself, expected quaternion columns or a valid "
            "orientation field in it, found none"
        )
    if path.is_file() and stream_format(path) == "csv":
        return read_reference_file(path, cols=cols, time_col=time_col, time_unit=time_unit)
    if log is not None and stream_format(Path(log)) in ("ros1", "ros2", "mcap") and not path.exists():
        from imuprop.readers import read_orientation_topic

        return read_orientation_topic(log, text, **dict(topic_options or {}))
    if path.exists():
        raise InputError(
            f"{path}: reference: expected a table (EuRoC, CSV with quaternion columns, TUM) or a topic of the log, "
            f"found a {stream_format(path)} log; name its topic instead when it is the log itself"
        )
    raise InputError(f"{text}: reference: no such file, and no bag or MCAP log to find it as a topic in")


def stream_format(path: Path) -> str:
    """``csv`` for any table (``.tum`` included), else the registry's format of a log."""
    if path.suffix.lower() == ".tum":
        return "csv"
    try:
        return find_reader(path).format
    except InputError:
        return "csv" if path.is_file() else "unknown"


__all__ = ["check_reference_options", "load_reference", "read_reference_file", "stream_format"]
