"""PX4 ULog files (``.ulg``), parsed by pyulog, the PX4 project's own parser.

Gyro topics: ``sensor_combined`` (``gyro_rad[0..2]``), ``sensor_gyro`` (``x, y,
z``, one stream per instance) and ``vehicle_angular_velocity`` (``xyz[0..2]``),
all rad/s in the body FRD frame, and ``vehicle_imu``, whose ``delta_angle[0..2]``
are rotation increments in rad (``GyroStream.dtheta_b``: integrated as increments,
never as rates; its ``omega_b`` is each increment over its ``delta_angle_dt``). A topic with several instances is named
``NAME:INSTANCE`` (``sensor_gyro:1``); ``NAME`` alone is instance 0 when it is
the only one. Without ``topic``, ``sensor_combined`` is read (PX4's primary
gyro at sensor rate), else the only gyro topic holding data.

Clocks: ``timestamp`` (µs since boot, when the sample was published and
logged) is ``time_source="log"``, the default; ``timestamp_sample`` (when the
sensor sampled it) is ``time_source="header"``, for topics that have it. Both
are exact integers scaled to int64 ns.

``vehicle_attitude.q`` (w, x, y, z; body FRD → NED) is the log's own
reference when present. Logging dropouts the log records become ``dropout``
events; a file cut inside a message gives a ``truncated`` event and messages
pyulog found corrupted a ``corrupt`` event.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import ConfigError, InputError
from imuprop.model import Event, GyroStream, OrientationSeries, mean_rates
from imuprop.progress import Progress
from imuprop.readers.assemble import check_time_source
from imuprop.readers.container import TopicInfo, topic_line
from imuprop.readers.events import damage_event, on_stream_clock
from imuprop.readers.imu_codec import UNIT_NORM_TOLERANCE

if TYPE_CHECKING:
    from pyulog import ULog

    from imuprop.readers import ReadOptions

_I64 = NDArray[np.int64]

#: The gyro topics read, with their ω fields (x, y, z, rad/s, body FRD).
GYRO_FIELDS = {
    "sensor_combined": ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"),
    "sensor_gyro": ("x", "y", "z"),
    "vehicle_angular_velocity": ("xyz[0]", "xyz[1]", "xyz[2]"),
    "vehicle_imu": ("delta_angle[0]", "delta_angle[1]", "delta_angle[2]"),
}
#: Topics whose gyro fields are rotation increments (rad over ``delta_angle_dt`` µs), not rates.
INCREMENT_TOPICS = {"vehicle_imu": "delta_angle_dt"}
ACCEL_FIELDS = {"sensor_combined": ("accelerometer_m_s2[0]", "accelerometer_m_s2[1]", "accelerometer_m_s2[2]")}
#: The topic read when none is named and it holds data.
PREFERRED = "sensor_combined"
ATTITUDE = "vehicle_attitude"
ATTITUDE_FIELDS = ("q[0]", "q[1]", "q[2]", "q[3]")  # w, x, y, z
#: Info messages shown by ``imuprop info``, with their labels.
INFO_KEYS = {
    "sys_name": "system",
    "ver_hw": "hardware",
    "ver_hw_subtype": "hardware subtype",
    "ver_sw": "software",
    "ver_sw_branch": "software branch",
    "ver_sw_release": "software release",
}
_US_LIMIT = np.iinfo(np.int64).max // 1000


@dataclass(frozen=True)
class _Cut:
    """Where the last read came back short: the file ends inside a message.

    Attributes:
        start: byte the read started at (the message, or its 3-byte header).
        end: byte the file ends at.
        wanted: bytes the read asked for.
    """

    start: int
    end: int
    wanted: int


#: Bytes read between two advances of the reading bar: pyulog reads a message (or its header) at a time.
BAR_STEP_BYTES = 1 << 20


class _TrackedFile(io.BufferedReader):
    """The log file, noting where a read last came back short: a file that ends inside a message."""

    cut: _Cut | None = None

    def read(self, size: int | None = -1, /) -> bytes:
        pos = self.tell()
        data = super().read(size)
        if data:
            short = size is not None and 0 <= len(data) < size
            self.cut = _Cut(pos, pos + len(data), int(size or 0)) if short else None
        return data


class _CountedFile(_TrackedFile):
    """:class:`_TrackedFile` advancing ``bar`` by the bytes read, every :data:`BAR_STEP_BYTES` (when it is drawn)."""

    counted = 0

    def __init__(self, raw: io.RawIOBase, bar: Progress) -> None:
        super().__init__(raw)
        self.bar = bar

    def read(self, size: int | None = -1, /) -> bytes:
        data = super().read(size)
        pos = self.tell()
        if pos - self.counted >= BAR_STEP_BYTES:
            self.bar.advance(pos - self.counted)
            self.counted = pos
        return data


def _parse(path: Path, progress: bool = False) -> tuple[ULog, list[int], _Cut | None]:
    """The parsed log, the log times (µs) where pyulog marked damage, and the byte a cut file ends at.

    pyulog only says whether a file is corrupt; a subclass notes the log time
    each time it marks damage, so that the event can say where and how often.
    Every topic is parsed: pyulog stamps a dropout with the last log time it
    read, which a topic filter would make earlier. With ``progress``, a bar on
    a terminal counts the bytes parsed.

    Raises:
        InputError: not a ULog file (pyulog's reason given), or unreadable.
    """
    from pyulog import ULog
    from pyulog.exceptions import ULogException

    marks: list[int] = []

    class _Marking(ULog):  # type: ignore[misc]
        @property
        def _file_corrupt(self) -> bool:
            return bool(self.__dict__.get("_corrupt", False))

        @_file_corrupt.setter
        def _file_corrupt(self, value: bool) -> None:
            if value:
                marks.append(int(self.__dict__.get("_last_timestamp", 0)))
            self.__dict__["_corrupt"] = value

    try:
        raw = io.FileIO(path, "r")
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    bar = Progress(os.fstat(raw.fileno()).st_size, f"reading {path.name}", enabled=progress)
    handle = _CountedFile(raw, bar) if bar.enabled else _TrackedFile(raw)  # no cost a read unless it is drawn
    try:
        with bar, contextlib.redirect_stdout(io.StringIO()):  # pyulog prints its warnings
            log = _Marking(handle)
    except ULogException as exc:
        raise InputError(f"{path}: expected a PX4 ULog file, found {exc}") from None
    except (OSError, ValueError, KeyError, IndexError) as exc:
        raise InputError(f"{path}: expected a readable PX4 ULog file, found {type(exc).__name__}: {exc}") from None
    finally:
        handle.close()
    return log, marks, handle.cut


@dataclass(frozen=True)
class _Dataset:
    """One topic instance of the log: its listed name and pyulog's arrays."""

    name: str
    topic: str
    instance: int
    data: dict[str, Any]

    @property
    def info(self) -> TopicInfo:
        t = self.data["timestamp"]
        t0, t1 = (int(t[0]) * 1000, int(t[-1]) * 1000) if t.size else (None, None)
        return TopicInfo(self.name, self.topic, int(t.size), t0, t1, "ulog")


def _datasets(log: ULog) -> list[_Dataset]:
    """Every topic instance, named ``NAME`` or, where a topic has several instances, ``NAME:INSTANCE``."""
    instances: dict[str, int] = {}
    for d in log.data_list:
        instances[d.name] = instances.get(d.name, 0) + 1
    out = []
    for d in log.data_list:
        name = d.name if instances[d.name] == 1 and d.multi_id == 0 else f"{d.name}:{d.multi_id}"
        out.append(_Dataset(name, d.name, int(d.multi_id), d.data))
    return out


def _find(source: str, sets: Sequence[_Dataset], wanted: str) -> _Dataset:
    """The dataset ``wanted`` names (``NAME`` or ``NAME:INSTANCE``)."""
    topic, _, inst = wanted.partition(":")
    match = [d for d in sets if d.name == wanted or (d.topic == topic and inst.isdigit() and d.instance == int(inst))]
    if not match and not inst:
        match = [d for d in sets if d.topic == topic]
    gyro = [d for d in sets if d.topic in GYRO_FIELDS]
    if len(match) > 1:
        listed = ", ".join(topic_line(d.info) for d in match)
        raise InputError(
            f"{source}: topic {wanted} has {len(match)} instances: {listed}; choose one with topic=NAME:INSTANCE"
        )
    if not match:
        listed = ", ".join(topic_line(d.info) for d in (gyro or sets)) or "none"
        raise InputError(f"{source}: expected topic {wanted!r}, found {listed}")
    return match[0]


def choose(source: str, sets: Sequence[_Dataset], wanted: str | None) -> _Dataset:
    """The gyro dataset to read: ``wanted``, else ``sensor_combined``, else the only gyro topic with data.

    Raises:
        InputError: ``wanted`` is absent or not a gyro topic, there is no gyro
            topic, or there are several and none is ``sensor_combined`` (the
            message lists them with instances, counts and rates).
    """
    kinds = ", ".join(GYRO_FIELDS)
    if wanted is not None:
        found = _find(source, sets, wanted)
        if found.topic not in GYRO_FIELDS:
            raise InputError(f"{source}: topic {wanted}: expected one of {kinds}, found {found.topic}")
        return found
    gyro = [d for d in sets if d.topic in GYRO_FIELDS and d.data["timestamp"].size]
    preferred = [d for d in gyro if d.name == PREFERRED]
    if preferred:
        return preferred[0]
    if not gyro:
        listed = ", ".join(d.name for d in sets) or "no topics at all"
        raise InputError(f"{source}: expected a gyro topic ({kinds}), found {listed}")
    if len(gyro) > 1:
        listed = ", ".join(topic_line(d.info) for d in gyro)
        raise InputError(f"{source}: found {len(gyro)} gyro topics: {listed}; choose one with topic=NAME[:INSTANCE]")
    return gyro[0]


def _stamps_ns(source: str, data: dict[str, Any], field: str, topic: str) -> _I64:
    """``data[field]`` (integer µs) as exact int64 ns."""
    us = data[field]
    if us.size and int(us.max()) > _US_LIMIT:
        raise InputError(f"{source}: topic {topic}: {field} {int(us.max())} µs is outside the int64 ns range")
    return us.astype(np.int64) * 1000  # type: ignore[no-any-return]


def _clocks(source: str, d: _Dataset, time_source: str) -> tuple[_I64, _I64 | None]:
    """``t_ns`` and the other clock (``alt_t_ns``) of a dataset for ``time_source``.

    Raises:
        InputError: ``time_source='header'`` for a topic without ``timestamp_sample``.
    """
    logged = _stamps_ns(source, d.data, "timestamp", d.name)
    sampled = _stamps_ns(source, d.data, "timestamp_sample", d.name) if "timestamp_sample" in d.data else None
    if time_source == "log":
        return logged, sampled
    if sampled is None:
        raise InputError(
            f"{source}: topic {d.name}: time_source='header' reads timestamp_sample, which this topic lacks; "
            "expected time_source='log' (its timestamp)"
        )
    return sampled, logged


def _events(source: str, log: ULog, marks: Sequence[int], cut: _Cut | None) -> list[Event]:
    """``dropout``, ``truncated`` and ``corrupt`` events of the whole log, on its ``timestamp`` clock (ns)."""
    events = []
    for drop in log.dropouts:
        t0 = int(drop.timestamp) * 1000
        length = f"{int(drop.duration)} ms" if drop.duration else "under 1 ms"  # the message counts whole ms
        events.append(
            damage_event(
                "dropout",
                f"{source}: the logger dropped {length} of data after log time {t0 * 1e-9:.6f} s",
                t0,
                t0 + int(drop.duration) * 1_000_000,
                duration_ms=int(drop.duration),
            )
        )
    if marks:
        lo, hi = min(marks) * 1000, max(marks) * 1000
        events.append(
            damage_event(
                "corrupt",
                f"{source}: pyulog found {len(marks)} corrupted message(s) and skipped them (log times {lo}..{hi} ns)",
                lo,
                hi,
                count=len(marks),
            )
        )
    if cut is not None:
        t = int(log.last_timestamp) * 1000
        events.append(
            damage_event(
                "truncated",
                f"{source}: {_cut_text(cut)}; what followed is lost",
                t,
                t,
                byte=cut.start,
            )
        )
    return events


def _cut_text(cut: _Cut) -> str:
    """What a short last read means: the file cut short, or a damaged length that ran past its end."""
    return (
        f"the file ends at byte {cut.end} inside a message read from byte {cut.start} "
        f"({cut.wanted} bytes wanted, {cut.end - cut.start} there): it was cut short, "
        "or a damaged message length ran past its end"
    )


def _reference(source: str, sets: Sequence[_Dataset], time_source: str) -> OrientationSeries | None:
    """``vehicle_attitude.q`` as an orientation series, or ``None`` when the log has none valid.

    Rows that are not finite unit quaternions are skipped and counted, and so
    are rows whose time does not increase.
    """
    att = next((d for d in sets if d.topic == ATTITUDE and d.instance == 0), None)
    if att is None or not att.data["timestamp"].size:
        return None
    field = "timestamp_sample" if time_source == "header" and "timestamp_sample" in att.data else "timestamp"
    t = _stamps_ns(source, att.data, field, att.name)
    q = np.stack([att.data[f].astype(np.float64) for f in ATTITUDE_FIELDS], axis=1)
    norm = np.linalg.norm(q, axis=1)
    ok = np.all(np.isfinite(q), axis=1) & (np.abs(norm - 1.0) <= UNIT_NORM_TOLERANCE)
    rows = np.flatnonzero(ok)
    if not rows.size:
        return None
    tv = t[rows]
    keep = np.ones(rows.size, bool)
    keep[1:] = tv[1:] > np.maximum.accumulate(tv)[:-1]
    rows = rows[keep]
    return OrientationSeries(
        t[rows],
        q[rows] / norm[rows, None],
        f"{source}:{att.name}.q ({field})",
        skipped_nonfinite=int(np.count_nonzero(~ok)),
        dropped_duplicates=int(np.count_nonzero(~keep)),
    )


def read(path: Path, options: ReadOptions) -> GyroStream:
    """The gyro stream of a ULog file (see the module docstring for topics, clocks and events).

    Args:
        path: the ``.ulg`` file.
        options: ``topic``, ``time_source`` (``log``: ``timestamp``, the default;
            ``header``: ``timestamp_sample``) and ``gyro_unit`` (rad/s only: PX4 logs rad/s).

    Raises:
        InputError: not a ULog file, no (or several) gyro topics, a clock the topic lacks.
    """
    check_time_source(options.time_source)
    time_source = options.time_source or "log"
    source = str(path)
    if options.gyro_unit not in (None, "rad/s"):
        raise ConfigError(
            f"gyro_unit {options.gyro_unit}: PX4 logs ω in rad/s; expected rad/s or nothing", param="gyro_unit"
        )
    log, marks, cut = _parse(path, options.progress)
    sets = _datasets(log)
    if not sets and cut is not None:
        raise InputError(f"{source}: expected logged data, found none before {_cut_text(cut)}")
    chosen = choose(source, sets, options.topic)
    if not chosen.data["timestamp"].size:
        raise InputError(f"{source}: topic {chosen.name}: expected messages, found none")
    t_ns, alt = _clocks(source, chosen, time_source)
    logged = t_ns if time_source == "log" else alt
    assert logged is not None
    fields = GYRO_FIELDS[chosen.topic]
    if any(f not in chosen.data for f in fields):
        raise InputError(
            f"{source}: topic {chosen.name}: expected gyro fields {', '.join(fields)}, found {', '.join(chosen.data)}"
        )
    omega, dtheta = _gyro(chosen, fields, t_ns)
    accel_fields = [f for f in ACCEL_FIELDS.get(chosen.topic, ()) if f in chosen.data]
    accel = (
        np.stack([chosen.data[f].astype(np.float64) for f in accel_fields], axis=1) if len(accel_fields) == 3 else None
    )
    events = on_stream_clock(_events(source, log, marks, cut), logged, t_ns)
    meta = {
        "gyro_input": "rate" if dtheta is None else "delta-angle",
        "gyro_unit": "rad/s" if dtheta is None else "rad",
        "gyro_unit_from": "convention",
        "gyro_fields": list(GYRO_FIELDS[chosen.topic]),
        "instance": chosen.instance,
        "clock": "timestamp" if time_source == "log" else "timestamp_sample",
        "messages_read": int(t_ns.size),
        **log_facts(log),
    }
    return GyroStream(
        t_ns=t_ns,
        omega_b=omega,
        source=source,
        format="ulog",
        topic=chosen.name,
        time_source=time_source,
        reference=_reference(source, sets, time_source),
        accel=accel,
        alt_t_ns=alt,
        events=tuple(events),
        meta=meta,
        dtheta_b=dtheta,
    )


def _gyro(d: _Dataset, fields: Sequence[str], t_ns: _I64) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """``omega_b`` and, for an increment topic, ``dtheta_b`` (rad), from the dataset's gyro fields.

    An increment's rate is the increment over the interval the sensor states
    (``delta_angle_dt``, µs); where that is missing or zero, over the stamps' interval.
    """
    values = np.stack([d.data[f].astype(np.float64) for f in fields], axis=1)
    dt_field = INCREMENT_TOPICS.get(d.topic)
    if dt_field is None:
        return values, None
    omega = mean_rates(t_ns, values)
    if dt_field in d.data:
        dt_s = d.data[dt_field].astype(np.float64) * 1e-6
        stated = dt_s > 0
        omega[stated] = values[stated] / dt_s[stated, None]
    return omega, values


def read_orientation(path: Path, topic: str, options: ReadOptions) -> OrientationSeries:
    """``vehicle_attitude`` (``topic``) of a ULog file as an orientation series.

    Raises:
        InputError: ``topic`` is not ``vehicle_attitude`` or holds no valid quaternion.
    """
    check_time_source(options.time_source)
    source = str(path)
    if topic.partition(":")[0] != ATTITUDE:
        raise InputError(f"{source}: reference topic {topic}: expected {ATTITUDE} (its q field)")
    log, _, _ = _parse(path)
    series = _reference(source, _datasets(log), options.time_source or "log")
    if series is None:
        raise InputError(f"{source}: topic {ATTITUDE}: expected unit quaternions in q[0..3], found none")
    return series


def log_facts(log: ULog) -> dict[str, Any]:
    """The hardware and software versions (and system name) from the log's info messages, JSON-safe."""
    info = log.msg_info_dict
    facts: dict[str, Any] = {}
    for key, label in INFO_KEYS.items():
        if key not in info:
            continue
        value = info[key]
        if key == "ver_sw_release":
            value = log.get_version_info_str() or f"0x{int(value):08x}"
        facts[label] = value if isinstance(value, (str, int, float)) else str(value)
    return {"log_info": facts}


def _described_topics(sets: Sequence[_Dataset]) -> Iterator[dict[str, Any]]:
    for d in sets:
        yield {**d.info.describe(), "is_imu": d.topic in GYRO_FIELDS}


def describe(path: Path, options: ReadOptions) -> dict[str, Any]:
    """Topics (name, count, span, rate, whether a gyro topic), info messages and damage, for ``imuprop info``."""
    log, marks, cut = _parse(path)
    return {
        "path": str(path),
        "format": "ulog",
        **log_facts(log),
        "topics": list(_described_topics(_datasets(log))),
        "events": [e.to_dict() for e in _events(str(path), log, marks, cut)],
    }


__all__ = ["ATTITUDE", "GYRO_FIELDS", "PREFERRED", "choose", "describe", "log_facts", "read", "read_orientation"]
