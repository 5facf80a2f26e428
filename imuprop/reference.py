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

Association and alignment (the pipeline's ``align`` stage, :func:`align`):

* the reference is slerped at every gyro timestamp inside its span (its
  stamps shifted by ``time_offset_ns``); samples outside the span, and samples
  inside an interval between reference rows longer than
  :data:`REFERENCE_GAP_FACTOR` × its median spacing (where rows were missing or
  skipped as non-finite), get no reference value and are counted;
* ``align="initial"`` starts every run from the reference at the first gyro
  sample that has a reference value, and integrates from that sample on (the
  samples before it are excluded and counted); ``align="none"`` integrates
  the whole stream from ``initial``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.errors import ConfigError, InputError, ReferenceDataError, UnitsError
from imuprop.model import GyroStream, OrientationSeries, ReferenceInfo
from imuprop.options import AlignMode, check_time_offset_ns, choice, parse_initial
from imuprop.quality import take
from imuprop.readers import check_regular_file, compressed, find_reader, stamps, tabular

FloatArray = NDArray[np.float64]
_INT64 = np.iinfo(np.int64)

# TUM columns: t tx ty tz qx qy qz qw; the quaternion as w, x, y, z.
_TUM_QUAT = (7, 4, 5, 6)
_TUM_FIELDS = 8
# An integer stamp this large can only be nanoseconds (1e17 µs is 3 000 years).
_NS_MAGNITUDE = 10**17


def _first_data_fields(path: Path) -> list[str]:
    """Fields of the first line that is neither blank nor a ``#`` comment (whitespace-split)."""
    with closing(compressed.text_lines(path)) as lines:
        for line in lines:
            text = line.strip()
            if text and not text.startswith("#"):
                return text.split()
    return []


def _is_tum(path: Path, header: tabular.TableHeader) -> bool:
    if compressed.plain_suffix(path) == ".tum":
        return True
    if header.delimiter not in (None, "\t"):
        return False
    if header.has_header and not header.behind_hash:
        return False
    fields = _first_data_fields(path)
    return len(fields) == _TUM_FIELDS and all(tabular._is_number(f) for f in fields)


def _tum_header(path: Path) -> tabular.TableHeader:
    cols = tuple(tabular.Column(i, n, n, None) for i, n in enumerate(("t", "tx", "ty", "tz", "qx", "qy", "qz", "qw")))
    # data_line 0: the whitespace loader skips blank and '#' lines itself.
    return tabular.TableHeader(path, None, cols, has_header=False, data_line=0)


def _time_unit(header: tabular.TableHeader, col: tabular.Column, text: np.ndarray, option: str | None) -> str:
    """The time column's unit: header, option, or ns for integer epoch stamps (EuRoC writes ``#timestamp``)."""
    if col.unit is not None or option is not None or tabular.layout_time_unit(header, col) is not None:
        return tabular.resolve_time_unit(header, col, option)
    sample = text[: min(text.size, 1000)]
    if sample.size and all(v.isdigit() for v in sample) and int(sample[0]) >= _NS_MAGNITUDE:
        return "ns"
    raise UnitsError(f"{header.path}: reference time column {col.name!r} states no unit; pass time_unit='s|ms|us|ns'")


def _columns(header: tabular.TableHeader, names: Sequence[str]) -> list[tabular.Column]:
    if len(names) != 4:
        raise InputError(
            f"{header.path}: columns={','.join(names)}: expected 4 columns W,X,Y,Z (in w, x, y, z order), "
            f"found {len(names)}"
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
                    f"{p}: expected quaternion columns (qw,qx,qy,qz / q_RS_w… / W,X,Y,Z, or columns='W,X,Y,Z'), "
                    f"found columns {', '.join(header.names)}"
                )
            qcols = found
        tcol = tabular.time_column(header, time_col)
        fmt = "csv"
    text = tabular.load_columns(header, [tcol.index, *(c.index for c in qcols)])
    if text[0].size == 0:
        raise ReferenceDataError(f"{p}: expected reference rows, found none")
    unit = "s" if fmt == "tum" and time_unit is None else _time_unit(header, tcol, text[0], time_unit)
    if fmt == "csv" and time_unit is None:
        tabular.check_layout_time(header, tcol, text[0], unit)
    t_ns = stamps.parse_time_ns(text[0], unit, p, tcol.name)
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
    """ConfigError when options that describe a reference file are given without a reference.

    They would otherwise be ignored silently (the log's own orientation is used as read).
    """
    if reference:
        return
    given = [
        name
        for name, value in (
            ("columns", columns),
            ("time_col", time_col),
            ("time_unit", time_unit),
        )
        if value
    ]
    if given:
        raise ConfigError(
            f"{', '.join(given)}: expected together with reference=REF, which is not given", param=given[0]
        )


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
    """Resolve a reference (a file, a topic or the log itself) to an orientation series.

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
        raise ConfigError(
            f"columns {','.join(cols)}: expected 4 column names W,X,Y,Z, found {len(cols)}", param="columns"
        )
    text = str(spec)
    path = Path(text)
    if path.exists() and not path.is_dir():
        check_regular_file(path, "reference")
    if path.is_dir() and stream_format(path) == "unknown":
        raise InputError(f"{path}: reference: expected a table file, found a folder")
    if log is not None and _same_path(text, log) and cols is None and time_col is None:
        if stream is not None and stream.reference is not None:
            return stream.reference
        if stream is None and path.is_file() and stream_format(path) == "csv":
            return read_reference_file(path, time_unit=time_unit)
        raise ReferenceDataError(
            f"{log}: the reference is the log itself, expected quaternion columns or a valid "
            "orientation field in it, found none"
        )
    if path.is_file() and stream_format(path) == "csv":
        return read_reference_file(path, cols=cols, time_col=time_col, time_unit=time_unit)
    if log is not None and stream_format(Path(log)) in ("ros1", "ros2", "mcap", "ulog") and not path.exists():
        from imuprop.readers import read_orientation_topic

        return read_orientation_topic(log, text, **dict(topic_options or {}))
    if path.exists():
        raise InputError(
            f"{path}: reference: expected a table (EuRoC, CSV with quaternion columns, TUM) or a topic of the log, "
            f"found a {stream_format(path)} log; name its topic instead when it is the log itself"
        )
    raise InputError(f"{text}: reference: no such file, and no bag or MCAP log to find it as a topic in")


def stream_format(path: Path) -> str:
    """``csv`` for any table (``.tum`` and compressed ones included), else the registry's format of a log."""
    if compressed.plain_suffix(path) == ".tum":
        return "csv"
    try:
        return find_reader(path).format
    except InputError:
        return "csv" if path.is_file() else "unknown"


# --- association: the reference at the gyro's samples ------------------------------

REFERENCE_GAP_FACTOR = 1.5
"""An interval between reference rows longer than this × their median spacing is a hole, not slerped across."""

# A reference this many times sparser than the gyro is compared at its own rows only.
SPARSE_REFERENCE_FACTOR = 4.0

MIN_COMPARED = 2


def associate(
    reference: OrientationSeries,
    t_ns: NDArray[np.int64],
    time_offset_ns: int = 0,
    max_gap_ns: int | None = None,
) -> FloatArray:
    """The reference slerped at ``t_ns`` ``(N,)``; rows it does not cover are NaN ``(N, 4)``.

    Args:
        reference: the orientation series.
        t_ns: ``(N,)`` times to evaluate it at.
        time_offset_ns: added to the reference's stamps before interpolation.
        max_gap_ns: times inside an interval between two reference rows longer
            than this are not covered (NaN) unless they fall on a row; ``None``
            slerps across any interval.
    """
    off = check_time_offset_ns(time_offset_ns)
    lo_ns, hi_ns = int(reference.t_ns.min()) + off, int(reference.t_ns.max()) + off
    if lo_ns < _INT64.min or hi_ns > _INT64.max:
        raise ConfigError(
            f"{reference.source}: a time offset of {off} ns moves the reference stamps {reference.t_ns[0]}.."
            f"{reference.t_ns[-1]} outside the int64 nanosecond range"
        )
    t_ref = reference.t_ns + np.int64(off)
    inside = (t_ns >= t_ref[0]) & (t_ns <= t_ref[-1])
    whole = bool(inside.all())  # every time covered (the log's own reference): no mask, no NaN rows
    if not whole and not np.any(inside):
        return np.full((t_ns.size, 4), np.nan)
    tq = t_ns if whole else t_ns[inside]
    if t_ref.size == 1:
        values = np.repeat(reference.quat_wxyz[:1], tq.size, axis=0)
    elif tq.size == t_ref.size and np.array_equal(tq, t_ref):
        values = _own_rows(reference.quat_wxyz)  # a row at every time: no search, none in a gap
    else:
        hi = np.clip(np.searchsorted(t_ref, tq, side="left"), 1, t_ref.size - 1)
        lo = hi - 1
        # Fractions from integer differences: exact at every sample, no float epoch.
        u = (tq - t_ref[lo]).astype(np.float64) / (t_ref[hi] - t_ref[lo]).astype(np.float64)
        values = so3.quat_slerp(reference.quat_wxyz[lo], reference.quat_wxyz[hi], u)
        if max_gap_ns is not None:
            hole = ((t_ref[hi] - t_ref[lo]) > max_gap_ns) & (tq != t_ref[lo]) & (tq != t_ref[hi])
            values[hole] = np.nan
    if whole:
        return values
    out = np.full((t_ns.size, 4), np.nan)
    out[inside] = values
    return out


def _own_rows(quat_wxyz: FloatArray) -> FloatArray:
    """The reference ``(N, 4)`` at its own stamps: what the slerp gives there, without it.

    Row k ≥ 1 is reached from row k − 1 at u = 1 along the short arc, so it takes the sign that
    makes its dot product with row k − 1 non-negative; row 0 is itself. The slerp would return
    the same rows, to rounding (about 1e-16), at ten times the cost: a log that carries its own
    reference (a simulated one, a CSV with an estimator's quaternion) has a row at every sample.
    """
    q = so3.quat_normalize(quat_wxyz)
    dot = sum(quat_wxyz[:-1, j] * quat_wxyz[1:, j] for j in range(4))
    q[1:][dot < 0.0] *= -1.0
    return q


def reference_gap_ns(reference: OrientationSeries, factor: float = REFERENCE_GAP_FACTOR) -> int | None:
    """The interval between reference rows beyond which :func:`associate` does not slerp.

    ``factor`` × the median spacing of the rows; ``None`` for fewer than 3 rows.
    """
    if len(reference) < 3:
        return None
    return int(factor * float(np.median(np.diff(reference.t_ns))))


def reference_stamp_samples(
    reference: OrientationSeries, t_ns: NDArray[np.int64], time_offset_ns: int = 0
) -> NDArray[np.bool_] | None:
    """For a sparse reference, the gyro samples drift is measured at; ``None`` for a dense one.

    A reference whose median row spacing is more than :data:`SPARSE_REFERENCE_FACTOR`
    × the gyro's median interval is slerped across spans in which the true motion
    is not a great-circle arc, so the slerped values between its rows are not the
    truth and would show as error of an exact integration. Drift is then measured
    only at the gyro sample nearest each reference row, when it lies within half a
    gyro interval of the row (there the slerp spans at most that half interval).

    Args:
        reference: its stamps ``t_ns`` (before ``time_offset_ns``).
        t_ns: ``(N,)`` strictly increasing gyro times.
        time_offset_ns: added to the reference's stamps.

    Returns:
        ``(N,)`` mask, or ``None`` when the reference is dense or has fewer than 2 rows.
    """
    if len(reference) < 2 or t_ns.size < 2:
        return None
    gyro_dt = float(np.median(np.diff(t_ns)))
    ref_dt = float(np.median(np.diff(reference.t_ns)))
    if not ref_dt > SPARSE_REFERENCE_FACTOR * gyro_dt:
        return None
    t_ref = reference.t_ns + np.int64(time_offset_ns)
    t_ref = t_ref[(t_ref >= t_ns[0]) & (t_ref <= t_ns[-1])]
    hi = np.clip(np.searchsorted(t_ns, t_ref), 1, t_ns.size - 1)
    nearest = np.where(t_ns[hi] - t_ref < t_ref - t_ns[hi - 1], hi, hi - 1)
    close = np.abs(t_ns[nearest] - t_ref).astype(np.float64) <= 0.5 * gyro_dt
    mask = np.zeros(t_ns.size, dtype=np.bool_)
    mask[nearest[close]] = True
    return mask


def associate_stream(
    ref: OrientationSeries, repaired: GyroStream, time_offset_ns: int
) -> tuple[FloatArray, ReferenceInfo]:
    """The reference at every sample of the stream, and the report's ``reference`` block."""
    time_offset_ns = check_time_offset_ns(time_offset_ns)
    gap_ns = reference_gap_ns(ref)
    full_ref = associate(ref, repaired.t_ns, time_offset_ns, gap_ns)
    covered = np.isfinite(full_ref[:, 0])
    t_ref0, t_ref1 = int(ref.t_ns[0]) + time_offset_ns, int(ref.t_ns[-1]) + time_offset_ns
    if not np.any(covered):
        shift = f" (shifted by {time_offset_ns} ns)" if time_offset_ns else ""
        raise ReferenceDataError(
            f"{ref.source}: expected a reference overlapping the gyro log; reference spans "
            f"{t_ref0}..{t_ref1} ns{shift}, gyro log {repaired.source} spans "
            f"{repaired.t_ns[0]}..{repaired.t_ns[-1]} ns"
        )
    in_span = (repaired.t_ns >= t_ref0) & (repaired.t_ns <= t_ref1)
    at_stamps = reference_stamp_samples(ref, repaired.t_ns, time_offset_ns)
    info = ReferenceInfo(
        source=ref.source,
        samples=len(ref),
        skipped_nonfinite=ref.skipped_nonfinite,
        outside_span=int(np.count_nonzero(~in_span)),
        inside_gaps=int(np.count_nonzero(in_span & ~covered)),
        associated=int(np.count_nonzero(covered)),
        max_gap_ns=gap_ns,
        time_offset_ns=int(time_offset_ns),
        dropped_duplicates=ref.dropped_duplicates,
        unsorted=ref.unsorted,
        drift_at="gyro_samples" if at_stamps is None else "reference_stamps",
        drift_samples=int(np.count_nonzero(covered if at_stamps is None else at_stamps & covered)),
        spacing_ratio=float(np.median(np.diff(ref.t_ns))) / max(float(np.median(np.diff(repaired.t_ns))), 1.0)
        if len(ref) > 1
        else None,
    )
    return full_ref, info


def drift_samples(
    ref: OrientationSeries | None,
    ref_wxyz: FloatArray | None,
    t_ns: NDArray[np.int64],
    time_offset_ns: int,
    *,
    k0: int,
    aligned: bool,
) -> NDArray[np.bool_] | None:
    """The work stream's samples drift is measured at when the reference is sparse (else ``None``).

    Raises:
        ReferenceDataError: drift could be measured at fewer than 2 samples besides the alignment one.
    """
    if ref is None or ref_wxyz is None:
        return None
    full = reference_stamp_samples(ref, t_ns, time_offset_ns)
    stamps = None if full is None else full[k0:]
    rows = np.isfinite(ref_wxyz[:, 0])
    if stamps is not None:
        rows &= stamps
    if aligned:
        rows[0] = False  # the run starts from the reference there: its error is 0 by construction
    if np.count_nonzero(rows) < MIN_COMPARED:
        raise ReferenceDataError(
            f"{ref.source}: expected the reference at {MIN_COMPARED} or more gyro samples besides the alignment one, "
            f"found {int(np.count_nonzero(rows))}; a drift measured there would say nothing"
        )
    return stamps


def resolve_reference(reference: OrientationSeries | str | Path | None, stream: GyroStream) -> OrientationSeries | None:
    """``reference`` as a series: a path or topic is loaded, ``None`` is the stream's own valid orientation.

    A string or path goes through :func:`imuprop.reference.load_reference` with
    the stream's log (``stream.source``) for topic references, read with the
    stream's own time source.
    """
    if reference is None:
        return stream.reference
    if isinstance(reference, OrientationSeries):
        return reference
    if not isinstance(reference, (str, Path)):
        raise ConfigError(
            f"reference: expected an OrientationSeries, a file or a topic of {stream.source}, "
            f"found {type(reference).__name__}"
        )
    topic_options = {"time_source": stream.time_source} if stream.time_source in ("header", "log") else None
    return load_reference(reference, log=stream.source, stream=stream, topic_options=topic_options)


def align_mode(align: str, initial: str | ArrayLike, has_reference: bool) -> AlignMode:
    """``initial`` or ``none``, from ``align`` and ``initial`` (contradictions are errors)."""
    mode = choice(AlignMode, align, "align")
    name = initial.strip().lower() if isinstance(initial, str) else None
    explicit = name not in ("auto", "reference")
    if mode is AlignMode.NONE:
        if name == "reference":
            raise ConfigError("initial 'reference' contradicts align='none'; drop one of them", param="initial")
        return AlignMode.NONE
    if mode is AlignMode.INITIAL and explicit and has_reference:
        raise ConfigError(
            f"initial {initial if name else 'quaternion'} contradicts align='initial' (start from the reference); "
            "pass align='none' to start from it",
            param="initial",
        )
    return AlignMode.INITIAL if has_reference and not explicit else AlignMode.NONE


@dataclass(frozen=True)
class Alignment:
    """The alignment stage's result: what is integrated, from where, against what.

    Attributes:
        mode: ``initial`` (the runs start from the reference) or ``none``.
        work: the stream integrated; with ``initial`` it starts at the first
            sample the reference covers.
        excluded_before: samples of the repaired stream before ``work`` starts.
        q0_wxyz: ``(4,)`` the orientation at ``work``'s first sample.
        reference: the series, or ``None``.
        reference_wxyz: ``(len(work), 4)`` the reference at ``work``'s samples,
            NaN where it has none, or ``None``.
        info: the report's ``reference`` block, or ``None``.
        drift_mask: ``(len(work),)`` for a sparse reference, the samples drift is
            measured at; ``None`` when it is measured wherever the reference has a value.
    """

    mode: AlignMode
    work: GyroStream
    excluded_before: int
    q0_wxyz: FloatArray
    reference: OrientationSeries | None = None
    reference_wxyz: FloatArray | None = None
    info: ReferenceInfo | None = None
    drift_mask: NDArray[np.bool_] | None = None


def align(
    repaired: GyroStream,
    reference: OrientationSeries | None,
    *,
    align: str = AlignMode.AUTO,
    initial: str | ArrayLike = "auto",
    time_offset_ns: int = 0,
) -> Alignment:
    """Associate the reference with the repaired stream and choose where the runs start.

    ``align="initial"`` starts every run from the reference at the first gyro
    sample that has a reference value, and integrates from that sample on;
    ``align="none"`` integrates the whole stream from ``initial``; ``auto`` is
    ``initial`` when there is a reference and ``initial`` is ``auto`` or
    ``reference``.

    Raises:
        ReferenceDataError: the reference does not overlap the stream, or too
            few samples would be left to integrate or to measure drift at.
        ConfigError: ``align`` and ``initial`` contradict each other.
    """
    mode = align_mode(align, initial, reference is not None)
    if reference is None:
        return Alignment(mode, repaired, 0, parse_initial(initial))
    full_ref, info = associate_stream(reference, repaired, time_offset_ns)
    k0 = int(np.argmax(np.isfinite(full_ref[:, 0]))) if mode is AlignMode.INITIAL else 0
    work = take(repaired, slice(k0, None)) if k0 else repaired
    q0 = so3.quat_normalize(full_ref[k0]) if mode is AlignMode.INITIAL else parse_initial(initial)
    if len(work) < 2:
        raise ReferenceDataError(
            f"{repaired.source}: expected at least 2 gyro samples from the first one the reference covers, "
            f"found {len(work)}"
        )
    mask = drift_samples(
        reference, full_ref[k0:], repaired.t_ns, time_offset_ns, k0=k0, aligned=mode is AlignMode.INITIAL
    )
    return Alignment(mode, work, k0, q0, reference, full_ref[k0:], info, mask)


__all__ = [
    "REFERENCE_GAP_FACTOR",
    "Alignment",
    "align",
    "align_mode",
    "associate",
    "associate_stream",
    "check_reference_options",
    "load_reference",
    "read_reference_file",
    "reference_gap_ns",
    "reference_stamp_samples",
    "resolve_reference",
    "stream_format",
]
