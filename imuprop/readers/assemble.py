"""The stream of a container's decoded IMU rows, and the series of an orientation topic.

Whatever the container, :func:`assemble_stream` turns decoded rows into a
:class:`~imuprop.model.GyroStream`: it picks the clock, moves the reader's
damage events onto it, adds events for undecodable and missing messages and
for a ``gyro_unit`` override, and extracts the log's own orientation as a
reference. :func:`orientation_series` does the same for a topic read as a
reference orientation.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.errors import ConfigError, InputError, TimingError
from imuprop.model import Event, GyroStream, OrientationSeries
from imuprop.readers.batches import Decoded, RawBatch
from imuprop.readers.events import failed_event, on_stream_clock, reported_lost, shortfall_event
from imuprop.readers.imu_codec import UNIT_NORM_TOLERANCE, Deserialize, ImuArrays, valid_orientation

_I64 = NDArray[np.int64]

#: ``gyro_unit`` values a bag or MCAP stream accepts, and their factor to rad/s.
GYRO_UNITS = {"rad/s": 1.0, "deg/s": float(np.pi / 180.0)}


def _gyro_unit(source: str, topic: str, unit: str | None, t_ns: _I64) -> tuple[float, dict[str, Any], list[Event]]:
    """Scale, meta entries and events for a ``gyro_unit`` given to a ROS stream (rad/s by convention)."""
    if unit is None:
        return 1.0, {"gyro_unit": "rad/s", "gyro_unit_from": "convention"}, []
    if unit not in GYRO_UNITS:
        raise ConfigError(f"gyro_unit {unit}: expected one of {', '.join(GYRO_UNITS)}", param="gyro_unit")
    meta = {"gyro_unit": unit, "gyro_unit_from": "option"}
    if unit == "rad/s":
        return 1.0, meta, []
    event = Event(
        "units",
        int(t_ns.min()),
        int(t_ns.max()),
        f"{source}: topic {topic}: angular_velocity read as {unit} (gyro_unit) and converted to rad/s, "
        "overriding the sensor_msgs/Imu convention of rad/s",
        {"unit": unit, "convention": "rad/s", "from": "option", "scale_to_rad_s": GYRO_UNITS[unit], "count": 1},
    )
    return GYRO_UNITS[unit], meta, [event]


def check_time_source(time_source: str | None) -> None:
    """Refuse anything but ``header``, ``log`` and ``None`` (the default, ``header``)."""
    if time_source not in ("header", "log", None):
        raise ConfigError(f"time_source: expected header or log, found {time_source!r}", param="time_source")


def _clocks(source: str, topic: str, arrays: ImuArrays, log_ns: _I64, time_source: str) -> tuple[_I64, _I64]:
    """``t_ns`` and ``alt_t_ns``: header stamps and record times, in the order ``time_source`` says.

    Raises:
        TimingError: header stamps that never advance while the record times do.
    """
    t_ns, alt = (arrays.stamp_ns, log_ns) if time_source == "header" else (log_ns, arrays.stamp_ns)
    if time_source == "header" and t_ns.size > 1 and t_ns.min() == t_ns.max() and log_ns.min() != log_ns.max():
        # A driver that never fills in the header: nothing to integrate over on that clock.
        raise TimingError(
            f"{source}: topic {topic}: expected header stamps that advance, found all {t_ns.size} samples "
            f"sharing one header stamp (t_ns={int(t_ns[0])}) while their record times span "
            f"{(int(log_ns.max()) - int(log_ns.min())) * 1e-9:.3f} s; use time_source='log' for the record times"
        )
    return t_ns, alt


def _reference(
    source: str, topic: str, arrays: ImuArrays, t_ns: _I64, meta: dict[str, Any]
) -> OrientationSeries | None:
    """The log's own orientation on its valid rows whose time keeps increasing; counts go to ``meta``."""
    valid = valid_orientation(arrays)
    meta["orientation_valid"] = int(np.count_nonzero(valid))
    if np.any(valid) and np.all(arrays.quat_wxyz[valid] == np.array([1.0, 0.0, 0.0, 0.0])):
        # A driver that computes no orientation but fills in the identity: a
        # placeholder, not an estimate (the sparkfun_razor recording does this).
        meta["orientation_placeholder"] = "identity"
        return None
    if not np.any(valid):
        return None
    rows = np.flatnonzero(valid)
    tv = t_ns[rows]
    running = np.maximum.accumulate(tv)
    keep = np.ones(rows.size, bool)
    keep[1:] = tv[1:] > running[:-1]
    if np.count_nonzero(~keep):
        meta["orientation_out_of_order"] = int(np.count_nonzero(~keep))
    rows = rows[keep]
    q = arrays.quat_wxyz[rows]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return OrientationSeries(t_ns[rows], q, f"{source}:{topic}:orientation")


def _frame_meta(arrays: ImuArrays) -> dict[str, Any]:
    """The ``frame_id`` values (with counts when several) and how many rows the deserializer decoded."""
    meta: dict[str, Any] = {"frame_ids": list(arrays.frame_ids)}
    if len(arrays.frame_ids) > 1:
        counts = np.bincount(arrays.frame_index, minlength=len(arrays.frame_ids))
        meta["frame_id_counts"] = {f: int(c) for f, c in zip(arrays.frame_ids, counts, strict=True)}
    meta["decoded_by_deserializer"] = arrays.slow
    return meta


def assemble_stream(
    source: str,
    fmt: str,
    topic: str,
    decoded: Decoded,
    *,
    time_source: str | None,
    gyro_unit: str | None,
    events: Sequence[Event],
    meta: dict[str, Any],
    listed: int | None,
    listed_by: str,
) -> GyroStream:
    """The :class:`~imuprop.model.GyroStream` of decoded IMU rows.

    ``t_ns`` is the header stamp (``time_source="header"``, the default) or the
    record time (``"log"``), the other clock goes to ``alt_t_ns``. The log's own
    orientation becomes the reference on the valid rows whose time keeps
    increasing. Reader events (:func:`~imuprop.readers.events.damage_event`) are
    moved to the stream's clock; messages that failed to decode get a
    ``corrupt`` event; fewer messages than ``listed`` (decoded, failed or
    already reported lost) get a ``truncated`` event. ``gyro_unit`` ``deg/s``
    overrides the rad/s convention: the rates are converted and a ``units``
    event says so.

    Args:
        source: the file.
        fmt: ``ros1``, ``ros2`` or ``mcap``.
        topic: the topic read.
        decoded: the decoded rows, their record times and those of the rows that failed.
        time_source: ``header``, ``log`` or ``None`` (``header``).
        gyro_unit: ``rad/s``, ``deg/s`` or ``None`` (rad/s by convention).
        events: reader events (damage), on record times.
        meta: reader facts kept in the stream's ``meta``.
        listed: messages of ``topic`` the container lists (``None``: it lists none).
        listed_by: what lists them, for the event's sentence.
    """
    time_source = time_source or "header"
    check_time_source(time_source)
    arrays, log_ns, failed = decoded
    events = list(events)
    lost = reported_lost(events)
    if failed.size:
        events.append(failed_event(topic, failed, arrays.failed_reasons))
    if len(arrays) == 0:
        raise InputError(f"{source}: topic {topic}: expected sensor_msgs/Imu messages, found none readable")
    read = len(arrays) + int(failed.size)
    meta = {**meta, "messages_read": read}
    found_ns = np.concatenate([log_ns, failed])
    short = shortfall_event(
        source, topic, listed=listed, read=read, accounted=lost, where=listed_by, log_ns=found_ns
    )  # fmt: skip
    if short is not None:
        events.append(short)
    t_ns, alt = _clocks(source, topic, arrays, log_ns, time_source)
    events = on_stream_clock(events, log_ns, t_ns)
    if listed is not None:
        meta["messages_listed"] = int(listed)
    scale, unit_meta, unit_events = _gyro_unit(source, topic, gyro_unit, t_ns)
    meta.update(unit_meta)
    events += unit_events
    meta.update(_frame_meta(arrays))
    reference = _reference(source, topic, arrays, t_ns, meta)
    return GyroStream(
        t_ns=t_ns,
        omega_b=arrays.omega * scale if scale != 1.0 else arrays.omega,
        source=source,
        format=fmt,
        topic=topic,
        frame_id=arrays.frame_ids[arrays.frame_index[0]] if arrays.frame_ids else None,
        time_source=time_source,
        reference=reference,
        accel=arrays.accel,
        alt_t_ns=alt,
        events=tuple(events),
        meta=meta,
    )


ORIENTATION_TYPES = frozenset(
    {
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/QuaternionStamped",
        "nav_msgs/msg/Odometry",
        "sensor_msgs/msg/Imu",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "geometry_msgs/msg/TransformStamped",
    }
)


def orientation_of(msg: Any, msgtype: str) -> tuple[int, tuple[float, float, float, float]]:
    """Header stamp (ns) and orientation (w, x, y, z) of one orientation-carrying message."""
    if msgtype == "geometry_msgs/msg/QuaternionStamped":
        q = msg.quaternion
    elif msgtype in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovarianceStamped"):
        q = msg.pose.pose.orientation
    elif msgtype == "geometry_msgs/msg/TransformStamped":
        q = msg.transform.rotation
    elif msgtype == "sensor_msgs/msg/Imu":
        q = msg.orientation
    else:
        q = msg.pose.orientation
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp, (float(q.w), float(q.x), float(q.y), float(q.z))


def _orientations(
    source: str, topic: str, msgtype: str, batches: Iterable[RawBatch], deserialize: Deserialize, *, header: bool
) -> tuple[_I64, _I64, NDArray[np.float64]]:
    """Times (header stamps or record times), record times and quaternions (w, x, y, z) of every message.

    An IMU message whose orientation is marked absent gives zeros (skipped later as not unit).

    Raises:
        InputError: messages that could not be decoded.
    """
    times: list[int] = []
    logs: list[int] = []
    quats: list[tuple[float, float, float, float]] = []
    failed = 0
    for b in batches:
        for i in range(b.starts.size):
            try:
                msg = deserialize(b.payload(i))
                stamp, q = orientation_of(msg, msgtype)
            except Exception:
                failed += 1
                continue
            if msgtype == "sensor_msgs/msg/Imu" and float(msg.orientation_covariance[0]) == -1.0:
                q = (0.0, 0.0, 0.0, 0.0)
            logs.append(int(b.log_ns[i]))
            times.append(stamp if header else logs[-1])
            quats.append(q)
    if failed:
        raise InputError(f"{source}: topic {topic}: {failed} message(s) could not be decoded")
    return np.array(times, np.int64), np.array(logs, np.int64), np.array(quats, np.float64).reshape(-1, 4)


def orientation_series(
    source: str,
    topic: str,
    msgtype: str,
    batches: Iterable[RawBatch],
    deserialize: Deserialize,
    *,
    time_source: str | None,
    events: Sequence[Event],
    listed: int | None,
    listed_by: str,
) -> OrientationSeries:
    """An :class:`~imuprop.model.OrientationSeries` from a pose/quaternion/odometry/IMU topic.

    Rows that are not finite unit quaternions (or, for IMU, not valid
    orientations) are skipped and counted in ``skipped_nonfinite``; rows whose
    time does not increase are refused with an error naming the first one.
    ``events`` (the reader's damage events; a list the reader may still extend
    while ``batches`` are consumed) are carried on the series' clock, with a
    ``truncated`` event when fewer messages were found than ``listed``.
    """
    check_time_source(time_source)
    if msgtype not in ORIENTATION_TYPES:
        kinds = ", ".join(sorted(ORIENTATION_TYPES))
        raise InputError(f"{source}: topic {topic}: expected one of {kinds}, found {msgtype}")
    header = (time_source or "header") == "header"
    t, log_ns, qa = _orientations(source, topic, msgtype, batches, deserialize, header=header)
    found = list(events)
    short = shortfall_event(
        source, topic, listed=listed, read=t.size, accounted=reported_lost(found), where=listed_by, log_ns=log_ns
    )
    if short is not None:
        found.append(short)
    norm = so3.row_norms(qa)
    ok = np.all(np.isfinite(qa), axis=1) & (np.abs(norm - 1.0) <= UNIT_NORM_TOLERANCE)
    if not np.any(ok):
        raise InputError(f"{source}: topic {topic}: expected unit quaternions, found none valid in {t.size}")
    skipped = int(np.count_nonzero(~ok))
    return OrientationSeries(
        t[ok],
        qa[ok] / norm[ok, None],
        f"{source}:{topic}",
        skipped_nonfinite=skipped,
        events=tuple(on_stream_clock(found, log_ns, t)),
    )


__all__ = [
    "GYRO_UNITS",
    "ORIENTATION_TYPES",
    "assemble_stream",
    "check_time_source",
    "orientation_of",
    "orientation_series",
]
