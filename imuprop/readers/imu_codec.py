"""Vectorised decoding of ``sensor_msgs/Imu`` payloads, CDR (ROS 2) and ROS 1.

``sensor_msgs/Imu`` has one variable-length field, ``header.frame_id``; what
follows it is 37 float64 (orientation 4, its covariance 9, angular velocity 3,
its covariance 9, linear acceleration 3, its covariance 9), always the last
296 bytes of the serialised message. Payloads are grouped by length and every
group is read through one numpy view.

Layouts (byte offsets into the payload):

* ROS 1: ``seq`` u32 @0, ``stamp.sec`` i32 @4 (signed, as rosbags reads it), ``stamp.nsec`` u32 @8,
  ``frame_id`` length n u32 @12 (no terminator), n bytes @16, then the tail;
  total ``16 + n + 296``.
* CDR: encapsulation ``00 01`` (little endian) or ``00 00`` (big endian) and two
  option bytes, then (offsets relative to byte 4) ``stamp.sec`` i32 @0,
  ``stamp.nanosec`` u32 @4, length n u32 @8 (including the NUL), n bytes @12,
  padding to a multiple of 8, then the tail; total ``4 + align8(12 + n) + 296``.

A payload whose length does not match what its own ``frame_id`` length implies,
or whose encapsulation is anything else, is handed to the rosbags deserializer
(``deserialize``); the result is then identical to what that deserializer
gives, bit for bit, for every payload. Payloads even the deserializer refuses
are reported in :attr:`ImuArrays.failed`, never silently dropped.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar, cast

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view
from numpy.typing import NDArray

from imuprop.errors import ConfigError, InputError, TimingError
from imuprop.model import Event, GyroStream, OrientationSeries

IMU_TYPES = frozenset({"sensor_msgs/msg/Imu", "sensor_msgs/Imu"})
ROS1_IMU_MD5 = "6a62c6daae103f4ff57a132d6f95cec2"
TAIL_BYTES = 296
_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]
_F64 = NDArray[np.float64]

Deserialize = Callable[[bytes], Any]
_F = TypeVar("_F", bound=Callable[..., Any])


@dataclass
class ImuArrays:
    """Decoded ``sensor_msgs/Imu`` fields, one row per decoded message, in input order.

    Attributes:
        index: ``(N,) int64`` position of each row in the input payload list.
        stamp_ns: ``(N,) int64`` header stamp, sec·10⁹ + nanosec, exact.
        values: ``(N, 11) float64`` the kept doubles of each message, in the
            order of :data:`_KEPT`; read them through the properties below.
        frame_index: ``(N,) int32`` index into ``frame_ids``.
        frame_ids: distinct ``header.frame_id`` values, in order of first appearance.
        failed: ``(K,) int64`` input positions no decoder could read.
        failed_reasons: one short reason per entry of ``failed``.
        slow: how many payloads went through the deserializer.
    """

    index: _I64
    stamp_ns: _I64
    values: _F64
    frame_index: NDArray[np.int32]
    frame_ids: list[str] = field(default_factory=list)
    failed: _I64 = field(default_factory=lambda: np.zeros(0, np.int64))
    failed_reasons: list[str] = field(default_factory=list)
    slow: int = 0

    def __len__(self) -> int:
        return int(self.index.size)

    @property
    def quat_wxyz(self) -> _F64:
        """``(N, 4)`` orientation, scalar first (the message is xyzw)."""
        return self.values[:, 0:4]

    @property
    def orientation_cov0(self) -> _F64:
        """``(N,)`` ``orientation_covariance[0]`` (−1: no orientation)."""
        return self.values[:, 4]

    @property
    def omega(self) -> _F64:
        """``(N, 3)`` ``angular_velocity`` in rad/s."""
        return self.values[:, 5:8]

    @property
    def accel(self) -> _F64:
        """``(N, 3)`` ``linear_acceleration`` in m/s²."""
        return self.values[:, 8:11]

    @classmethod
    def empty(cls) -> ImuArrays:
        """No rows."""
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, _KEPT.size)), np.zeros(0, np.int32))


#: Doubles of the 37-double tail kept in :class:`ImuArrays`, in its column order: orientation
#: w then x y z (the message is xyzw), ``orientation_covariance[0]``, angular velocity (13-15),
#: linear acceleration (25-27).
_KEPT = np.array([3, 0, 1, 2, 4, 13, 14, 15, 25, 26, 27])
#: Bytes of the tail read by the fixed-layout decoder: up to the end of the linear acceleration.
_TAIL_READ = 28 * 8


def gather_rows(buf: _U8, pos: _I64, width: int) -> _U8:
    """``(N, width)`` read-only bytes starting at each offset ``pos``.

    Evenly spaced offsets (payloads of one length side by side, the usual
    case) give a strided view of ``buf``, no copy. Otherwise only those bytes
    are copied: the buffer is viewed as overlapping ``width``-byte items, one
    per byte offset, so numpy copies each row as one item (about twice as fast
    as indexing a sliding window view row by row).
    """
    if pos.size == 0:
        return np.zeros((0, width), np.uint8)
    first, step = int(pos[0]), int(pos[1] - pos[0]) if pos.size > 1 else width
    last = first + (pos.size - 1) * step
    if step >= 0 and first >= 0 and last + width <= buf.size and _evenly_spaced(pos, first, step):
        byte = buf.strides[0]
        return as_strided(buf[first:], shape=(pos.size, width), strides=(step * byte, byte), writeable=False)
    if not buf.flags.c_contiguous:
        return sliding_window_view(buf, width)[pos]
    items = np.ndarray((buf.size - width + 1,), np.dtype((np.void, width)), buffer=buf, strides=(1,))
    return items[pos].view(np.uint8).reshape(-1, width)


def _evenly_spaced(pos: _I64, first: int, step: int) -> bool:
    """``pos == first + step * arange(N)``, checked without building the progression."""
    if pos.size <= 2:
        return True
    d = np.diff(pos)
    return bool(d.min() == step and d.max() == step) and int(pos[0]) == first


def _fields(buf: _U8, starts: _I64, lengths: _I64, big: bool) -> _F64:
    """``(N, 11)`` float64: the :data:`_KEPT` doubles of each payload's tail, in that order."""
    doubles = gather_rows(buf, starts + lengths - TAIL_BYTES, _TAIL_READ).view(">f8" if big else "<f8")
    out = np.empty((doubles.shape[0], _KEPT.size))
    # Runs of neighbouring doubles copied as slices (a fancy index of the strided rows costs twice as much).
    out[:, 0] = doubles[:, 3]
    out[:, 1:4] = doubles[:, 0:3]
    out[:, 4] = doubles[:, 4]
    out[:, 5:8] = doubles[:, 13:16]
    out[:, 8:11] = doubles[:, 25:28]
    return out


def _frame_ids(buf: _U8, pos: _I64, lengths: _I64, names: dict[bytes, int]) -> NDArray[np.int32]:
    """Index of each message's frame_id in ``names`` (extended in place)."""
    out = np.empty(pos.size, np.int32)
    if pos.size == 0:
        return out
    lo, hi = int(lengths.min()), int(lengths.max())
    for n in [lo] if lo == hi else np.unique(lengths).tolist():
        sel = None if lo == hi else np.flatnonzero(lengths == n)
        at = pos if sel is None else pos[sel]
        rows = np.zeros((at.size, 0), np.uint8) if n == 0 else gather_rows(buf, at, int(n))
        if rows.shape[0] and np.array_equal(rows, np.broadcast_to(rows[0], rows.shape)):
            uniq, inverse = rows[:1], np.zeros(at.size, np.int64)
        else:
            uniq, inverse = np.unique(rows, axis=0, return_inverse=True)
        codes = np.array([names.setdefault(bytes(u), len(names)) for u in uniq], np.int32)
        if sel is None:
            out[:] = codes[inverse.reshape(-1)]
        else:
            out[sel] = codes[inverse.reshape(-1)]
    return out


def _fast(
    buf: _U8, starts: _I64, lengths: _I64, encoding: str
) -> tuple[_I64, _I64, _F64, _I64, _I64]:
    """Positions that fit the layout (ascending) and their stamps, kept tail doubles and frame_id slices.

    The first 16 bytes of every payload (ROS 1: seq, sec, nsec, frame_id
    length; CDR: encapsulation, sec, nanosec, frame_id length) are read in one
    gather; of the tail only the :data:`_KEPT` doubles are read.
    """
    ros1 = encoding == "ros1"
    cand = np.flatnonzero(lengths >= (16 + TAIL_BYTES if ros1 else 20 + TAIL_BYTES))
    whole = cand.size == starts.size
    s_c = starts if whole else starts[cand]
    l_c = lengths if whole else lengths[cand]
    head = gather_rows(buf, s_c, 16)
    words = head.view("<u4")  # (N, 4)
    if ros1:
        big = np.zeros(cand.size, bool)
        n = words[:, 3].astype(np.int64)
        fits = l_c == 16 + n + TAIL_BYTES
    else:
        marker = head[:, 0].astype(np.int32) * 256 + head[:, 1]  # 00 01: little endian, 00 00: big endian
        big = marker == 0
        n = words[:, 3].astype(np.int64)
        if np.any(big):
            n[big] = head[big][:, 12:16].copy().view(">u4")[:, 0]
        fits = ((marker == 1) | big) & (n >= 1) & (l_c == 4 + (12 + n + 7) // 8 * 8 + TAIL_BYTES)
    if not np.all(fits):
        keep = np.flatnonzero(fits)
        cand, s_c, l_c, head, words, n, big = (
            cand[keep], s_c[keep], l_c[keep], head[keep], words[keep], n[keep], big[keep]
        )
    sec = words[:, 1].view("<i4").astype(np.int64)  # the same offsets in both layouts
    nsec = words[:, 2].astype(np.int64)
    values = _fields(buf, s_c, l_c, big=False)
    if np.any(big):
        rows = np.flatnonzero(big)
        be = head[rows][:, 4:12].copy().view(">u4")
        sec[rows] = be[:, 0].view(">i4").astype(np.int64)
        nsec[rows] = be[:, 1].astype(np.int64)
        values[rows] = _fields(buf, s_c[rows], l_c[rows], big=True)
    stamp = sec * 1_000_000_000 + nsec
    return cand, stamp, values, s_c + 16, n if ros1 else n - 1  # CDR lengths count the NUL


def _vec(v: Any) -> list[float]:
    return [float(v.x), float(v.y), float(v.z)]


_SlowRow = tuple[int, int, list[float], int]


def _slow(
    data: _U8, starts: _I64, lengths: _I64, rows: _I64, *, deserialize: Deserialize | None, names: dict[bytes, int]
) -> tuple[list[int], list[str], list[_SlowRow]]:
    """Decode payloads one by one with the deserializer: failed rows, reasons, decoded rows."""
    failed: list[int] = []
    reasons: list[str] = []
    out: list[_SlowRow] = []
    for s, n, i in zip(starts.tolist(), lengths.tolist(), rows.tolist(), strict=True):
        if deserialize is None:
            failed.append(i)
            reasons.append(f"{n}-byte payload does not fit the sensor_msgs/Imu layout")
            continue
        try:
            msg = deserialize(data[s : s + n].tobytes())
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            o = msg.orientation
            values = [
                float(o.x), float(o.y), float(o.z), float(o.w),
                *map(float, msg.orientation_covariance),
                *_vec(msg.angular_velocity),
                *map(float, msg.angular_velocity_covariance),
                *_vec(msg.linear_acceleration),
                *map(float, msg.linear_acceleration_covariance),
            ]  # fmt: skip
            if len(values) != 37:
                raise ValueError(f"expected 37 values, found {len(values)}")
            code = names.setdefault(str(msg.header.frame_id).encode(), len(names))
        except Exception as exc:  # any decoder failure is reported per message
            failed.append(i)
            reasons.append(f"{type(exc).__name__}: {exc}")
            continue
        out.append((i, stamp, values, code))
    return failed, reasons, out


def decode_imu(
    buf: _U8 | bytes | bytearray | memoryview,
    starts: Sequence[int] | _I64,
    lengths: Sequence[int] | _I64,
    encoding: str,
    deserialize: Deserialize | None = None,
    *,
    trust_layout: bool = True,
) -> ImuArrays:
    """Decode many ``sensor_msgs/Imu`` payloads held in one buffer.

    Args:
        buf: bytes holding the payloads.
        starts: ``(N,)`` byte offset of each payload in ``buf``.
        lengths: ``(N,)`` byte length of each payload.
        encoding: ``cdr`` (ROS 2, either byte order) or ``ros1``.
        deserialize: decodes one payload into a message object (rosbags'
            ``deserialize_cdr``/``deserialize_ros1`` bound to the type); used
            for payloads that do not fit the fixed layout.
        trust_layout: ``False`` sends every payload to ``deserialize`` (for a
            type whose definition differs from the standard one).

    Returns:
        The decoded rows in input order, with the positions that failed.
    """
    if encoding not in ("cdr", "ros1"):
        raise ValueError(f"encoding: expected cdr or ros1, found {encoding!r}")
    data = np.frombuffer(buf, np.uint8) if not isinstance(buf, np.ndarray) else buf
    starts_a = np.asarray(starts, np.int64)
    lengths_a = np.asarray(lengths, np.int64)
    total = starts_a.size
    names: dict[bytes, int] = {}
    if trust_layout and total:
        ok, stamp, tail, npos, nlen = _fast(data, starts_a, lengths_a, encoding)
    else:
        z = np.zeros(0, np.int64)
        ok, stamp, tail, npos, nlen = z, z, np.zeros((0, _KEPT.size)), z, z
    frame = _frame_ids(data, npos, nlen, names)
    slow_rows: list[_SlowRow] = []
    failed: list[int] = []
    reasons: list[str] = []
    if ok.size < total:
        rest = np.setdiff1d(np.arange(total, dtype=np.int64), ok, assume_unique=True)
        failed, reasons, slow_rows = _slow(
            data, starts_a[rest], lengths_a[rest], rest, deserialize=deserialize, names=names
        )
    if slow_rows:
        idx = np.array([r[0] for r in slow_rows], np.int64)
        ok = np.concatenate([ok, idx])
        stamp = np.concatenate([stamp, np.array([r[1] for r in slow_rows], np.int64)])
        tail = np.concatenate([tail, np.array([r[2] for r in slow_rows], np.float64)[:, _KEPT]])
        frame = np.concatenate([frame, np.array([r[3] for r in slow_rows], np.int32)])
        order = np.argsort(ok, kind="stable")
        ok, stamp, tail, frame = ok[order], stamp[order], tail[order], frame[order]
    frame_ids = [b.decode("utf-8", "replace") for b in names]
    # Renumber frame ids in order of first appearance in the output.
    if len(names) > 1 and frame.size:
        _, first = np.unique(frame, return_index=True)
        appearance = np.unique(frame)[np.argsort(first)]
        remap = np.empty(len(names), np.int32)
        remap[appearance] = np.arange(appearance.size, dtype=np.int32)
        frame = remap[frame]
        frame_ids = [frame_ids[k] for k in appearance.tolist()]
    elif not frame.size:
        frame_ids = []
    return ImuArrays(
        index=ok,
        stamp_ns=stamp,
        values=tail,
        frame_index=frame.astype(np.int32, copy=False),
        frame_ids=frame_ids,
        failed=np.array(failed, np.int64),
        failed_reasons=reasons,
        slow=len(slow_rows),
    )


def concat(parts: Sequence[ImuArrays], offsets: Sequence[int]) -> ImuArrays:
    """Join decoded batches; ``offsets[k]`` is added to batch k's input positions."""
    if not parts:
        return ImuArrays.empty()
    names: dict[str, int] = {}
    frames = []
    for p in parts:
        codes = np.array([names.setdefault(f, len(names)) for f in p.frame_ids], np.int32)
        frames.append(codes[p.frame_index] if p.frame_index.size else np.zeros(0, np.int32))
    return ImuArrays(
        index=np.concatenate([p.index + o for p, o in zip(parts, offsets, strict=True)]),
        stamp_ns=np.concatenate([p.stamp_ns for p in parts]),
        values=np.concatenate([p.values for p in parts]),
        frame_index=np.concatenate(frames),
        frame_ids=list(names),
        failed=np.concatenate([p.failed + o for p, o in zip(parts, offsets, strict=True)]),
        failed_reasons=[r for p in parts for r in p.failed_reasons],
        slow=sum(p.slow for p in parts),
    )


# --- what every container reader shares ------------------------------------------

DEFAULT_ROS2_STORE = "ROS2_HUMBLE"
DEFAULT_ROS1_STORE = "ROS1_NOETIC"
#: ‖q‖ must be within this of 1 for ``Imu.orientation`` to count as a reference.
UNIT_NORM_TOLERANCE = 1e-3


@dataclass
class RawBatch:
    """Raw payloads of one topic from one piece of a container (a chunk, a query batch).

    Attributes:
        buf: ``uint8`` buffer holding the payloads.
        starts: ``(N,) int64`` payload offsets in ``buf``.
        lengths: ``(N,) int64`` payload lengths.
        log_ns: ``(N,) int64`` record (log) time of each message.
    """

    buf: _U8
    starts: _I64
    lengths: _I64
    log_ns: _I64
    #: ``buf`` holds these payloads and nothing else (no other topics to let go of).
    dense: bool = False
    #: ``buf`` is a view of the mapped file: decoded where it lies, never copied (nothing to let go of).
    mapped: bool = False

    def payload(self, i: int) -> bytes:
        """Payload ``i`` as bytes."""
        return self.buf[self.starts[i] : self.starts[i] + self.lengths[i]].tobytes()


@dataclass(frozen=True)
class TopicInfo:
    """A topic (ROS) or channel (MCAP) as listed by a container.

    Attributes:
        name: topic name.
        msgtype: normalised message type, e.g. ``sensor_msgs/msg/Imu``.
        count: messages.
        t0_ns: first record time, when known.
        t1_ns: last record time, when known.
        encoding: ``cdr``, ``ros1`` or what the container says.
    """

    name: str
    msgtype: str
    count: int
    t0_ns: int | None = None
    t1_ns: int | None = None
    encoding: str = "cdr"

    @property
    def is_imu(self) -> bool:
        """Whether the messages are ``sensor_msgs/Imu``."""
        return self.msgtype in IMU_TYPES

    @property
    def rate_hz(self) -> float:
        """Mean rate over the record times, NaN when unknown."""
        if self.t0_ns is None or self.t1_ns is None or self.count < 2 or self.t1_ns <= self.t0_ns:
            return float("nan")
        return (self.count - 1) * 1e9 / (self.t1_ns - self.t0_ns)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {"name": self.name, "type": self.msgtype, "count": self.count, "encoding": self.encoding}

    def describe(self) -> dict[str, Any]:
        """:meth:`to_dict` with the record-time span, the mean rate (``None`` when unknown) and ``is_imu``."""
        rate = self.rate_hz
        return {
            **self.to_dict(),
            "t0_ns": self.t0_ns,
            "t1_ns": self.t1_ns,
            "rate_hz": rate if np.isfinite(rate) else None,
            "is_imu": self.is_imu,
        }


def _topic_line(t: TopicInfo) -> str:
    rate = t.rate_hz
    return f"{t.name} ({t.count} messages, {rate:.1f} Hz)" if np.isfinite(rate) else f"{t.name} ({t.count} messages)"


def choose_imu_topic(source: str, topics: Sequence[TopicInfo], wanted: str | None) -> TopicInfo:
    """The IMU topic to read: ``wanted``, or the only ``sensor_msgs/Imu`` topic holding messages.

    Raises:
        InputError: ``wanted`` is absent or not an IMU topic, there is no IMU
            topic, or there are several and ``wanted`` is ``None`` (the message
            lists them with counts and rates).
    """
    imu = [t for t in topics if t.is_imu]
    if wanted is None and any(t.count for t in imu):
        imu = [t for t in imu if t.count]  # a topic advertised but never published is no candidate
    if wanted is not None:
        match = [t for t in topics if t.name == wanted]
        if not match:
            listed = ", ".join(_topic_line(t) for t in (imu or topics)) or "none"
            raise InputError(f"{source}: expected topic {wanted!r}, found {listed}")
        if not match[0].is_imu:
            raise InputError(f"{source}: topic {wanted}: expected sensor_msgs/Imu, found {match[0].msgtype}")
        return match[0]
    if not imu:
        listed = ", ".join(f"{t.name} [{t.msgtype}]" for t in topics) or "no topics at all"
        raise InputError(f"{source}: expected a sensor_msgs/Imu topic, found {listed}")
    if len(imu) > 1:
        listed = ", ".join(_topic_line(t) for t in imu)
        raise InputError(f"{source}: found {len(imu)} sensor_msgs/Imu topics: {listed}; choose one with --topic")
    return imu[0]


def check_time_source(time_source: str | None) -> None:
    """Refuse anything but ``header``, ``log`` and ``None`` (the default, ``header``)."""
    if time_source not in ("header", "log", None):
        raise ConfigError(f"--time-source: expected header or log, found {time_source!r}")


def _resolvable(types: Any, msgtype: str) -> bool:
    """Every message type ``msgtype`` refers to (itself included) is defined in ``types``.

    Checked on the parsed definitions, without compiling them (which costs tens of ms);
    the two types every store has (``builtin_interfaces`` Time and Duration) count as defined.
    """
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.base import Nodetype  # type: ignore[attr-defined]

    seen: set[str] = set(get_typestore(Stores.EMPTY).fielddefs)
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        if name not in types:
            return False
        seen.add(name)
        for _field, desc in types[name][1]:
            node, arg = desc
            while node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                node, arg = arg[0]
            if node == Nodetype.NAME:
                todo.append(str(arg))
    return True


#: The fields (name, type) of sensor_msgs/Imu and the types it holds, as the fixed layout reads them.
_STANDARD_FIELDS = {
    "sensor_msgs/msg/Imu": (
        ("header", "std_msgs/msg/Header"),
        ("orientation", "geometry_msgs/msg/Quaternion"),
        ("orientation_covariance", "float64[9]"),
        ("angular_velocity", "geometry_msgs/msg/Vector3"),
        ("angular_velocity_covariance", "float64[9]"),
        ("linear_acceleration", "geometry_msgs/msg/Vector3"),
        ("linear_acceleration_covariance", "float64[9]"),
    ),
    "geometry_msgs/msg/Quaternion": (("x", "float64"), ("y", "float64"), ("z", "float64"), ("w", "float64")),
    "geometry_msgs/msg/Vector3": (("x", "float64"), ("y", "float64"), ("z", "float64")),
    "builtin_interfaces/msg/Time": (("sec", "int32"), ("nanosec", "uint32")),
}
#: std_msgs/Header per encoding (ROS 1's has a sequence number first).
_STANDARD_HEADER = {
    "cdr": (("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")),
    "ros1": (("seq", "uint32"), ("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")),
}


def _type_name(desc: Any) -> str:
    """A parsed field type as text: ``float64``, ``string<=8``, ``pkg/msg/Name``, ``float64[9]``, ``uint8[]``."""
    from rosbags.typesys.base import Nodetype  # type: ignore[attr-defined]

    node, arg = desc
    if node == Nodetype.BASE:
        name, bound = arg
        return f"{name}<={bound}" if bound else str(name)
    if node == Nodetype.NAME:
        return str(arg)
    inner, size = arg
    return f"{_type_name(inner)}[{size if node == Nodetype.ARRAY else ''}]"


def _standard_imu(types: dict[str, Any], msgtype: str, encoding: str) -> bool:
    """Whether parsed definitions give ``msgtype`` exactly the layout of the standard ``sensor_msgs/Imu``.

    Field names count too: a definition that swaps two fields of one size would
    otherwise be read with the wrong values in them.
    """
    expected = {**_STANDARD_FIELDS, "std_msgs/msg/Header": _STANDARD_HEADER[encoding]}
    names = {"sensor_msgs/msg/Imu": msgtype}
    for canonical, fields in expected.items():
        name = names.get(canonical, canonical)
        if name not in types:
            if canonical == "builtin_interfaces/msg/Time":
                continue  # every type store has it
            return False
        if tuple((f, _type_name(d)) for f, d in types[name][1]) != fields:
            return False
    return True


def _idl_types(text: str, parse: Callable[[str], Any]) -> dict[str, Any]:
    """Types of an IDL definition as rosbag2 embeds it: one section per type, each parsed on its own.

    rosidl-generated IDL opens with ``//`` comments and ``#include`` lines, which
    rosbags' parser does not take; they carry nothing the layout needs.
    """
    import re

    types: dict[str, Any] = {}
    for section in re.split(r"^=+\n(?:IDL: .*\n)?", text, flags=re.MULTILINE):
        lines = section.splitlines()
        body = "\n".join(x for x in lines if not x.startswith("#include") and not x.lstrip().startswith("//"))
        if body.strip():
            types.update(parse(body))
    return types


class Deserializer:
    """rosbags' deserializer for one message type, built when first called.

    Building it (parsing the log's definitions, compiling the type, or loading
    a default type store) costs tens of milliseconds, and payloads that fit the
    fixed layout never need it.

    Args:
        msgtype: normalised type name (``pkg/msg/Name``).
        encoding: ``cdr`` or ``ros1``.
        definition: the definition text embedded in the log, if any.
        definition_format: ``msg`` or ``idl``.
        ros1: the default type store is ROS 1 Noetic rather than ROS 2 Humble.
    """

    def __init__(
        self, msgtype: str, encoding: str, definition: str = "", definition_format: str = "", *, ros1: bool = False
    ) -> None:
        self.msgtype = msgtype
        self.encoding = encoding
        self._definition = definition
        self._format = definition_format
        self._default = DEFAULT_ROS1_STORE if ros1 else DEFAULT_ROS2_STORE
        self._types: dict[str, Any] | None = None
        self._parsed = False
        self._decode: Deserialize | None = None
        self._standard: bool | None = None
        self._lock = threading.Lock()  # the sqlite3 reader decodes in several threads

    def _embedded(self) -> dict[str, Any] | None:
        """The log's definitions parsed (once), ``None`` when absent, unreadable or lacking the type."""
        with self._lock:
            return self._parse()

    def _parse(self) -> dict[str, Any] | None:
        """:meth:`_embedded` for a caller holding the lock."""
        if not self._parsed:
            self._parsed = True
            if self._definition:
                from rosbags.typesys import get_types_from_idl, get_types_from_msg

                try:
                    if self._format == "idl":
                        types = _idl_types(self._definition, get_types_from_idl)
                    else:
                        types = get_types_from_msg(self._definition, self.msgtype)
                except Exception:
                    types = None
                self._types = dict(types) if types and _resolvable(types, self.msgtype) else None
        return self._types

    def standard_layout(self) -> bool:
        """Whether the fixed layout may be trusted: no readable definition in the log, or the standard one."""
        if self._standard is None:
            types = self._embedded()
            self._standard = types is None or _standard_imu(types, self.msgtype, self.encoding)
        return self._standard

    @property
    def source(self) -> str:
        """``embedded`` (the log's own definitions) or the name of the default type store used."""
        return "embedded" if self._embedded() is not None else self._default

    def _build(self) -> Deserialize:
        from rosbags.typesys import Stores, get_typestore

        store = None
        types = self._parse()
        if types is not None:
            try:
                store = get_typestore(Stores.EMPTY)
                store.register(types)
                store.get_msgdef(self.msgtype)
            except Exception:
                store, self._types = None, None
        if store is None:
            store = get_typestore(getattr(Stores, self._default))
        msgtype = self.msgtype
        if self.encoding == "ros1":
            return lambda raw: store.deserialize_ros1(raw, msgtype)
        return lambda raw: store.deserialize_cdr(raw, msgtype)

    def __call__(self, raw: bytes) -> Any:
        """One payload decoded into rosbags' message object."""
        if self._decode is None:
            with self._lock:
                if self._decode is None:
                    self._decode = self._build()
        return self._decode(raw)


def compact(batch: RawBatch) -> RawBatch:
    """The same payloads copied into a buffer of their own (payloads of one length side by side).

    A chunk's buffer also holds other topics (images); compacting lets it go at once.
    """
    n = batch.starts.size
    if n == 0:
        return RawBatch(np.zeros(0, np.uint8), batch.starts, batch.lengths, batch.log_ns)
    pieces: list[_U8] = []
    starts = np.empty(n, np.int64)
    offset = 0
    for length in np.unique(batch.lengths).tolist():
        sel = np.flatnonzero(batch.lengths == length)
        if length:
            pieces.append(gather_rows(batch.buf, batch.starts[sel], length).reshape(-1))
        starts[sel] = offset + np.arange(sel.size, dtype=np.int64) * length
        offset += sel.size * length
    buf = np.concatenate(pieces) if pieces else np.zeros(0, np.uint8)
    return RawBatch(buf, starts, batch.lengths.copy(), batch.log_ns.copy())


def merge(batches: Sequence[RawBatch]) -> RawBatch:
    """One batch holding ``batches`` in order."""
    if len(batches) == 1:
        return batches[0]
    shifts = np.cumsum([0] + [b.buf.size for b in batches[:-1]])
    return RawBatch(
        np.concatenate([b.buf for b in batches]),
        np.concatenate([b.starts + k for b, k in zip(batches, shifts, strict=True)]),
        np.concatenate([b.lengths for b in batches]),
        np.concatenate([b.log_ns for b in batches]),
    )


#: Messages decoded per numpy pass; smaller batches (chunks) are joined up to this.
DECODE_GROUP = 65536
#: Dense batches (:attr:`RawBatch.dense`) of at least this many messages are decoded without joining.
DENSE_GROUP = 4096


@dataclass
class DecodedBatch:
    """One batch decoded (:func:`decode_batch`).

    Attributes:
        arrays: the decoded rows; ``index`` and ``failed`` count payloads of this batch.
        log_ns: ``(N,) int64`` record time of each decoded row.
        failed_log_ns: ``(K,) int64`` record time of each payload no decoder could read.
        size: payloads in the batch.
    """

    arrays: ImuArrays
    log_ns: _I64
    failed_log_ns: _I64
    size: int


def decode_batch(
    batch: RawBatch, encoding: str, deserialize: Deserialize | None, trust_layout: bool = True
) -> DecodedBatch:
    """Decode one batch's payloads (:func:`decode_imu`), keeping each row's record time.

    A :class:`Deserializer` whose log defines the type otherwise than the
    standard ``sensor_msgs/Imu`` decodes every payload itself.
    """
    if trust_layout and isinstance(deserialize, Deserializer) and not deserialize.standard_layout():
        trust_layout = False
    part = decode_imu(batch.buf, batch.starts, batch.lengths, encoding, deserialize, trust_layout=trust_layout)
    return DecodedBatch(part, batch.log_ns[part.index], batch.log_ns[part.failed], int(batch.starts.size))


def decode_batches(
    batches: Iterable[RawBatch | DecodedBatch],
    encoding: str,
    deserialize: Deserialize | None,
    trust_layout: bool = True,
) -> tuple[ImuArrays, _I64, _I64]:
    """Decode batches in order; returns the rows, their log times and the failed rows' log times.

    Batches are consumed one at a time: each is compacted (so a chunk's buffer is
    released at once) and decoded in groups of about :data:`DECODE_GROUP` messages;
    a batch that is a view of a mapped file (:attr:`RawBatch.mapped`) is decoded
    where it lies, without a copy. Batches already decoded (by a reader that
    decodes in its own threads) are joined as they are.
    """
    parts: list[DecodedBatch] = []
    pending: list[RawBatch] = []
    waiting = 0

    def flush() -> None:
        nonlocal waiting
        parts.append(decode_batch(merge(pending), encoding, deserialize, trust_layout))
        pending.clear()
        waiting = 0

    for batch in batches:
        if isinstance(batch, DecodedBatch):
            if pending:
                flush()
            parts.append(batch)
            continue
        if batch.starts.size == 0:
            continue
        if batch.mapped:
            if pending:
                flush()
            pending.append(batch)
            flush()
            continue
        pending.append(batch if batch.dense else compact(batch))
        waiting += int(batch.starts.size)
        # A dense batch of a few thousand messages is decoded as it is: joining costs a copy.
        if waiting >= DECODE_GROUP or (batch.dense and waiting >= DENSE_GROUP):
            flush()
    if pending:
        flush()
    offsets = np.cumsum([0] + [p.size for p in parts[:-1]]).tolist()
    arrays = concat([p.arrays for p in parts], offsets)
    empty = np.zeros(0, np.int64)
    return (
        arrays,
        np.concatenate([p.log_ns for p in parts]) if parts else empty,
        np.concatenate([p.failed_log_ns for p in parts]) if parts else empty,
    )


def damage_event(kind: str, detail: str, log_t0_ns: int | None, log_t1_ns: int | None = None, **data: Any) -> Event:
    """A ``truncated`` or ``corrupt`` event over an interval of record (log) times.

    The record times are kept in ``data`` (``log_t0_ns``, ``log_t1_ns``);
    :func:`on_stream_clock` moves ``t0_ns``/``t1_ns`` to the clock of the stream
    read. ``None`` means the time is not known: the event is then placed inside
    the stream's span by :func:`on_stream_clock`.

    Args:
        kind: ``truncated`` or ``corrupt``.
        detail: one sentence naming the file, what was skipped and where.
        log_t0_ns: first record time affected.
        log_t1_ns: last record time affected (``log_t0_ns`` when ``None``).
        **data: JSON-safe extras, e.g. ``byte``, ``count``, ``topic``; extras
            given as ``None`` (not known) are left out, so a ``count`` present
            is always an int.
    """
    t1 = log_t0_ns if log_t1_ns is None else log_t1_ns
    t0 = 0 if log_t0_ns is None else int(log_t0_ns)
    t1 = t0 if t1 is None else max(int(t1), t0)
    extra = {"log_t0_ns": log_t0_ns if log_t0_ns is None else t0, "log_t1_ns": None if log_t0_ns is None else t1}
    return Event(kind, t0, t1, detail, {**extra, **{k: v for k, v in data.items() if v is not None}})


def on_stream_clock(events: Iterable[Event], log_ns: _I64, t_ns: _I64) -> list[Event]:
    """Events from :func:`damage_event` moved from record times to the clock of ``t_ns``.

    A record time T becomes T minus the transport delay (record time − stamp)
    of the last message recorded at or before T (the first message when none
    is), so an event between two messages lands between their stamps; the
    result is clipped to the span of ``t_ns``. Other events pass unchanged.

    Args:
        events: events of any kind.
        log_ns: ``(N,) int64`` record time of each message read.
        t_ns: ``(N,) int64`` the same messages on the stream's clock.
    """
    out = []
    order = np.argsort(log_ns, kind="stable") if log_ns.size else np.zeros(0, np.int64)
    log_sorted = log_ns[order]
    delay = log_sorted - t_ns[order]
    lo, hi = (int(t_ns.min()), int(t_ns.max())) if t_ns.size else (0, 0)

    def move(t: int) -> int:
        k = max(int(np.searchsorted(log_sorted, t, side="right")) - 1, 0)
        return min(max(t - int(delay[k]), lo), hi)

    for e in events:
        if "log_t0_ns" not in e.data or not log_ns.size:
            out.append(e)
            continue
        t0_log, t1_log = e.data["log_t0_ns"], e.data["log_t1_ns"]
        if t0_log is None:
            # Unknown time: at the end for a cut-off file, else at the start.
            t0 = t1 = hi if e.kind == "truncated" else lo
        else:
            t0, t1 = move(int(t0_log)), move(int(t1_log))
        out.append(Event(e.kind, t0, max(t0, t1), e.detail, e.data))
    return out


def failed_event(topic: str, failed_log_ns: _I64, reasons: Sequence[str]) -> Event:
    """One ``corrupt`` event for the messages no decoder could read."""
    n = int(failed_log_ns.size)
    lo, hi = int(failed_log_ns.min()), int(failed_log_ns.max())
    return damage_event(
        "corrupt",
        f"{n} message(s) of {topic} could not be decoded and were skipped "
        f"(record times {lo}..{hi} ns; first: {reasons[0]})",
        lo,
        hi,
        count=n,
        topic=topic,
    )


def shortfall_event(
    source: str, topic: str, *, listed: int | None, read: int, accounted: int, where: str, log_ns: _I64
) -> Event | None:
    """A ``truncated`` event for messages the container lists but lacks, ``listing`` for a surplus.

    More messages than listed means a stale listing (e.g. a metadata.yaml
    written before the recording ended); the count read is the true one.

    Args:
        source: the file.
        topic: the topic read.
        listed: messages of ``topic`` the container's own listing states
            (``None`` when it states none: nothing to compare).
        read: messages found (decoded or failed to decode).
        accounted: messages already reported lost by other events.
        where: what listed them, e.g. ``metadata.yaml`` or ``the summary statistics``.
        log_ns: record times of the messages found (the event spans them).
    """
    if listed is None or (listed <= read + accounted and read <= listed):
        return None
    lo, hi = (int(log_ns.min()), int(log_ns.max())) if log_ns.size else (None, None)
    if read > listed:
        return damage_event(
            "listing",
            f"{source}: {where} lists {listed} message(s) of {topic}, but {read} were read; "
            f"the listing is out of date and the count read is the one used",
            lo,
            hi,
            listed=listed,
            read=read,
            topic=topic,
        )
    missing = listed - read - accounted
    return damage_event(
        "truncated",
        f"{source}: {where} lists {listed} message(s) of {topic}, {read} were found"
        + (f" and {accounted} reported damaged" if accounted else "")
        + f"; {missing} are missing from the file (where in the recording is not known)",
        lo,
        hi,
        count=missing,
        listed=listed,
        topic=topic,
    )


def reported_lost(events: Iterable[Event]) -> int:
    """Messages already counted as lost by ``truncated``/``corrupt`` events (``data["count"]``)."""
    return sum(int(e.data.get("count") or 0) for e in events if e.kind in ("truncated", "corrupt"))


def release_pages(data: Any, start: int, end: int) -> None:
    """Unmap the whole pages of bytes ``start..end`` of a file mapping (they stay in the page cache).

    A reader that has copied what it needs out of that part of the file calls
    this, so the mapping does not keep the file resident; touching the bytes
    again maps them again. Anything but an :class:`mmap.mmap` is left alone.
    """
    import mmap

    if not isinstance(data, mmap.mmap):
        return
    page = mmap.PAGESIZE
    start, end = max(start, 0), min(end, len(data))  # a damaged index may point anywhere
    lo, hi = -(-start // page) * page, end // page * page
    if hi > lo:
        data.madvise(mmap.MADV_DONTNEED, lo, hi - lo)


class _Bz2Streams:
    """A bz2 decoder that goes on through one stream after another (bz2's own stops after the first)."""

    def __init__(self) -> None:
        import bz2

        self._new = bz2.BZ2Decompressor
        self._dec = bz2.BZ2Decompressor()

    def decompress(self, data: bytes, max_length: int) -> bytes:
        """At most ``max_length`` bytes of what ``data`` (the next input) expands to."""
        out = b""
        while True:
            if self._dec.eof:
                data, self._dec = self._dec.unused_data + data, self._new()
            if not data and not out:
                return out
            out += self._dec.decompress(data, max_length=max_length - len(out))
            data = b""
            if not self._dec.eof or not self._dec.unused_data or len(out) >= max_length:
                return out


#: Bytes a chunk may expand to: a header claiming more is damaged or hostile (a chunk is normally a few MB).
MAX_CHUNK_BYTES = 256 << 20


def decompress(compression: str, raw: memoryview | bytes, size: int) -> bytes | memoryview:
    """A chunk's data expanded: ``none``/``""`` as is, ``bz2``, ``lz4`` (frame) or ``zstd``.

    The decoders never produce more than ``size`` + 1 bytes, so a small
    hostile chunk cannot expand into gigabytes.

    Raises:
        ValueError: unknown compression, damaged data, a ``size`` above
            :data:`MAX_CHUNK_BYTES`, or not ``size`` bytes once expanded.
    """
    if compression not in ("", "none", "bz2", "lz4", "zstd"):
        raise ValueError(f"unknown chunk compression {compression!r}")
    if compression not in ("", "none") and size > MAX_CHUNK_BYTES:
        raise ValueError(f"its header says it expands to {size} bytes, more than the {MAX_CHUNK_BYTES} a chunk may")
    try:
        if compression in ("", "none"):
            out: bytes | memoryview = raw
        elif compression == "bz2":
            out = _Bz2Streams().decompress(bytes(raw), size + 1)
        elif compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            out = bytes(lz4.frame.LZ4FrameDecompressor().decompress(bytes(raw), max_length=size + 1))
        else:
            import zstandard

            reader = zstandard.ZstdDecompressor().stream_reader(raw)
            pieces: list[bytes] = []
            got = 0
            while got <= size and (piece := reader.read(size + 1 - got)):
                pieces.append(piece)
                got += len(piece)
            out = b"".join(pieces)
    except Exception as exc:  # the libraries' own error classes (and OSError from bz2): damaged data
        raise ValueError(f"{compression} data damaged: {exc}") from None
    if len(out) != size:
        found = len(out) if len(out) <= size else f"more than {size}"
        raise ValueError(f"chunk expands to {found} bytes, its header says {size}")
    return out


#: Compressed bytes handed to a decoder at a time when expanding what is left of a cut chunk: few, so that
#: the call that raises on damaged data takes little output with it, and no single call expands into much.
_PREFIX_STEP = 1 << 10


def decompress_prefix(compression: str, raw: memoryview | bytes, size: int) -> bytes | memoryview:
    """As much of a cut chunk's data as its intact start expands to, at most ``size`` bytes.

    ``raw`` is the start of a chunk's data (the file ended inside it);
    ``size`` is the chunk header's expanded size (at most
    :data:`MAX_CHUNK_BYTES` is taken), so a damaged header or crafted data
    cannot make it expand without bound. A streaming decoder is
    fed :data:`_PREFIX_STEP` bytes at a time, and what it gave before it ran
    out of input or raised (damaged data) is returned: possibly nothing. The
    caller keeps only the complete records of it.

    Raises:
        ValueError: a compression other than ``none``/``""``, ``bz2``, ``lz4`` or ``zstd``.
    """
    if compression in ("", "none"):
        return raw[:size]
    size = min(size, MAX_CHUNK_BYTES)
    feed: Callable[[bytes, int], bytes]
    if compression == "zstd":
        import zstandard

        zstd = zstandard.ZstdDecompressor().decompressobj()

        def feed(piece: bytes, room: int) -> bytes:  # zstd's object takes no cap: the result is trimmed
            return bytes(zstd.decompress(piece))

    elif compression in ("lz4", "bz2"):
        if compression == "lz4":
            import lz4.frame

            dec: Any = lz4.frame.LZ4FrameDecompressor()
        else:
            dec = _Bz2Streams()

        def feed(piece: bytes, room: int) -> bytes:
            return bytes(dec.decompress(piece, max_length=room))

    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    out = bytearray()
    view = memoryview(raw)
    try:
        for k in range(0, len(view), _PREFIX_STEP):
            out += feed(bytes(view[k : k + _PREFIX_STEP]), size - len(out))
            if len(out) >= size:
                break
    except Exception:  # the libraries' own error classes (and EOFError past a frame's end): the prefix ends
        pass
    return bytes(out[:size])


def damage_as_input_error(func: _F) -> _F:
    """``func(path, ...)`` with errors of damaged storage as one-line InputErrors naming ``path``.

    A damaged sqlite3 database raises sqlite's own errors, from any query; text
    that is not UTF-8 (a sqlite3 column, a ROS 1 header field) raises
    UnicodeDecodeError.
    """

    @functools.wraps(func)
    def guarded(path: Any, *args: Any, **kwargs: Any) -> Any:
        import sqlite3

        import apsw

        try:
            return func(path, *args, **kwargs)
        except (apsw.Error, sqlite3.Error) as exc:
            raise InputError(
                f"{path}: expected a readable sqlite3 database, found it damaged ({type(exc).__name__}: {exc})"
            ) from None
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: expected UTF-8 text in the bag's records, found {exc.reason} ({exc})") from None

    return cast(_F, guarded)


def valid_orientation(arrays: ImuArrays) -> NDArray[np.bool_]:
    """Rows whose ``Imu.orientation`` is a usable orientation.

    Valid means ``orientation_covariance[0] != -1``, not all zeros, finite and of
    unit norm within :data:`UNIT_NORM_TOLERANCE`.
    """
    q = arrays.quat_wxyz
    # ‖q‖ within the tolerance of 1 also rules out all zeros, NaN and inf (their norm compares false).
    norm = np.sqrt(np.einsum("ij,ij->i", q, q))
    valid: NDArray[np.bool_] = (arrays.orientation_cov0 != -1.0) & (np.abs(norm - 1.0) <= UNIT_NORM_TOLERANCE)
    return valid


#: ``--gyro-unit`` values a bag or MCAP stream accepts, and their factor to rad/s.
GYRO_UNITS = {"rad/s": 1.0, "deg/s": float(np.pi / 180.0)}


def _gyro_unit(source: str, topic: str, unit: str | None, t_ns: _I64) -> tuple[float, dict[str, Any], list[Event]]:
    """Scale, meta entries and events for a ``--gyro-unit`` given to a ROS stream (rad/s by convention)."""
    if unit is None:
        return 1.0, {"gyro_unit": "rad/s", "gyro_unit_from": "convention"}, []
    if unit not in GYRO_UNITS:
        raise ConfigError(f"--gyro-unit {unit}: expected one of {', '.join(GYRO_UNITS)}")
    meta = {"gyro_unit": unit, "gyro_unit_from": "option"}
    if unit == "rad/s":
        return 1.0, meta, []
    event = Event(
        "units",
        int(t_ns.min()),
        int(t_ns.max()),
        f"{source}: topic {topic}: angular_velocity read as {unit} (--gyro-unit) and converted to rad/s, "
        "overriding the sensor_msgs/Imu convention of rad/s",
        {"unit": unit, "convention": "rad/s", "from": "option", "scale_to_rad_s": GYRO_UNITS[unit], "count": 1},
    )
    return GYRO_UNITS[unit], meta, [event]


def assemble_stream(
    source: str,
    *,
    fmt: str,
    topic: str,
    arrays: ImuArrays,
    log_ns: _I64,
    time_source: str | None,
    events: Sequence[Event] = (),
    meta: dict[str, Any] | None = None,
    failed_log_ns: _I64 | None = None,
    listed: int | None = None,
    listed_by: str = "the container",
    gyro_unit: str | None = None,
) -> GyroStream:
    """The :class:`~imuprop.model.GyroStream` of decoded IMU rows.

    ``t_ns`` is the header stamp (``time_source="header"``, the default) or the
    record time (``"log"``), the other clock goes to ``alt_t_ns``. The log's own
    orientation becomes the reference on the valid rows whose time keeps
    increasing. Reader events (:func:`damage_event`) are moved to the stream's
    clock; messages that failed to decode get a ``corrupt`` event; fewer
    messages than ``listed`` (decoded, failed or already reported lost) get a
    ``truncated`` event. ``gyro_unit`` ``deg/s`` overrides the rad/s convention:
    the rates are converted and a ``units`` event says so.

    Args:
        source: the file.
        fmt: ``ros1``, ``ros2`` or ``mcap``.
        topic: the topic read.
        arrays: the decoded rows.
        log_ns: ``(N,) int64`` record time of each row.
        time_source: ``header``, ``log`` or ``None`` (``header``).
        events: reader events (damage), on record times.
        meta: reader facts kept in the stream's ``meta``.
        failed_log_ns: record times of the messages no decoder could read.
        listed: messages of ``topic`` the container lists (``None``: it lists none).
        listed_by: what lists them, for the event's sentence.
        gyro_unit: ``--gyro-unit`` (``None``: rad/s by convention).
    """
    time_source = time_source or "header"
    check_time_source(time_source)
    failed = failed_log_ns if failed_log_ns is not None else np.zeros(0, np.int64)
    events = list(events)
    lost = reported_lost(events)
    if failed.size:
        events.append(failed_event(topic, failed, arrays.failed_reasons))
    if len(arrays) == 0:
        raise InputError(f"{source}: topic {topic}: expected sensor_msgs/Imu messages, found none readable")
    read = len(arrays) + int(failed.size)
    meta = dict(meta or {})
    meta["messages_read"] = read
    short = shortfall_event(
        source,
        topic,
        listed=listed,
        read=read,
        accounted=lost,
        where=listed_by,
        log_ns=np.concatenate([log_ns, failed]),
    )
    if short is not None:
        events.append(short)
    t_ns, alt = (arrays.stamp_ns, log_ns) if time_source == "header" else (log_ns, arrays.stamp_ns)
    if time_source == "header" and t_ns.size > 1 and t_ns.min() == t_ns.max() and log_ns.min() != log_ns.max():
        # A driver that never fills in the header: nothing to integrate over on that clock.
        raise TimingError(
            f"{source}: topic {topic}: expected header stamps that advance, found all {t_ns.size} samples "
            f"sharing one header stamp (t_ns={int(t_ns[0])}) while their record times span "
            f"{(int(log_ns.max()) - int(log_ns.min())) * 1e-9:.3f} s; use --time-source log for the record times"
        )
    events = on_stream_clock(events, log_ns, t_ns)
    if listed is not None:
        meta["messages_listed"] = int(listed)
    scale, unit_meta, unit_events = _gyro_unit(source, topic, gyro_unit, t_ns)
    meta.update(unit_meta)
    events += unit_events
    meta["frame_ids"] = list(arrays.frame_ids)
    if len(arrays.frame_ids) > 1:
        counts = np.bincount(arrays.frame_index, minlength=len(arrays.frame_ids))
        meta["frame_id_counts"] = {f: int(c) for f, c in zip(arrays.frame_ids, counts, strict=True)}
    meta["decoded_by_deserializer"] = arrays.slow
    valid = valid_orientation(arrays)
    reference = None
    meta["orientation_valid"] = int(np.count_nonzero(valid))
    if np.any(valid) and np.all(arrays.quat_wxyz[valid] == np.array([1.0, 0.0, 0.0, 0.0])):
        # A driver that computes no orientation but fills in the identity: a
        # placeholder, not an estimate (the sparkfun_razor recording does this).
        meta["orientation_placeholder"] = "identity"
        valid = np.zeros_like(valid)
    if np.any(valid):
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
        reference = OrientationSeries(t_ns[rows], q, f"{source}:{topic}:orientation")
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


def orientation_series(
    source: str,
    *,
    topic: TopicInfo,
    batches: Iterable[RawBatch],
    deserialize: Deserialize,
    time_source: str | None,
    events: Sequence[Event] = (),
    listed_by: str = "the container",
) -> OrientationSeries:
    """An :class:`~imuprop.model.OrientationSeries` from a pose/quaternion/odometry/IMU topic.

    Rows that are not finite unit quaternions (or, for IMU, not valid
    orientations) are skipped and counted in ``skipped_nonfinite``; rows whose
    time does not increase are refused with an error naming the first one.
    ``events`` (the reader's damage events; a list the reader may still extend
    while ``batches`` are consumed) are carried on the series' clock, with a
    ``truncated`` event when fewer messages were found than ``topic.count``.
    """
    check_time_source(time_source)
    header = (time_source or "header") == "header"
    if topic.msgtype not in ORIENTATION_TYPES:
        kinds = ", ".join(sorted(ORIENTATION_TYPES))
        raise InputError(f"{source}: topic {topic.name}: expected one of {kinds}, found {topic.msgtype}")
    times: list[int] = []
    logs: list[int] = []
    quats: list[tuple[float, float, float, float]] = []
    failed = 0
    for b in batches:
        for i in range(b.starts.size):
            try:
                msg = deserialize(b.payload(i))
                stamp, q = orientation_of(msg, topic.msgtype)
            except Exception:
                failed += 1
                continue
            if topic.msgtype == "sensor_msgs/msg/Imu" and float(msg.orientation_covariance[0]) == -1.0:
                q = (0.0, 0.0, 0.0, 0.0)
            logs.append(int(b.log_ns[i]))
            times.append(stamp if header else logs[-1])
            quats.append(q)
    if failed:
        raise InputError(f"{source}: topic {topic.name}: {failed} message(s) could not be decoded")
    t = np.array(times, np.int64)
    log_ns = np.array(logs, np.int64)
    found = list(events)
    short = shortfall_event(
        source, topic.name, listed=topic.count, read=t.size, accounted=reported_lost(found), where=listed_by,
        log_ns=log_ns,
    )  # fmt: skip
    if short is not None:
        found.append(short)
    qa = np.array(quats, np.float64).reshape(-1, 4)
    norm = np.linalg.norm(qa, axis=1)
    ok = np.all(np.isfinite(qa), axis=1) & (np.abs(norm - 1.0) <= UNIT_NORM_TOLERANCE)
    if not np.any(ok):
        raise InputError(f"{source}: topic {topic.name}: expected unit quaternions, found none valid in {t.size}")
    skipped = int(np.count_nonzero(~ok))
    return OrientationSeries(
        t[ok],
        qa[ok] / norm[ok, None],
        f"{source}:{topic.name}",
        skipped_nonfinite=skipped,
        events=tuple(on_stream_clock(found, log_ns, t)),
    )


def read_orientation_topic(path: Any, topic: str, **options: Any) -> OrientationSeries:
    """Read an orientation topic of any bag or MCAP as an :class:`~imuprop.model.OrientationSeries`.

    Args:
        path: ``.bag``, ``.db3``, ROS 2 bag directory or ``.mcap``.
        topic: a PoseStamped, QuaternionStamped, Odometry or Imu topic.
        **options: fields of :class:`~imuprop.readers.ReadOptions` (``time_source``).
    """
    from pathlib import Path

    from imuprop.readers import ReadOptions, find_reader

    p = Path(path)
    module = find_reader(p).load()
    if not hasattr(module, "read_orientation"):
        raise InputError(f"{p}: expected a bag or MCAP file to read topic {topic} from, found a table")
    return module.read_orientation(p, topic, ReadOptions(**options))  # type: ignore[no-any-return]


__all__ = [
    "IMU_TYPES",
    "MAX_CHUNK_BYTES",
    "ORIENTATION_TYPES",
    "ROS1_IMU_MD5",
    "TAIL_BYTES",
    "DecodedBatch",
    "Deserializer",
    "ImuArrays",
    "RawBatch",
    "TopicInfo",
    "assemble_stream",
    "choose_imu_topic",
    "concat",
    "damage_as_input_error",
    "damage_event",
    "decode_batch",
    "decode_batches",
    "decode_imu",
    "decompress",
    "decompress_prefix",
    "gather_rows",
    "on_stream_clock",
    "orientation_series",
    "read_orientation_topic",
    "release_pages",
    "valid_orientation",
]
