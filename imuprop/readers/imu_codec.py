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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view
from numpy.typing import NDArray

IMU_TYPES = frozenset({"sensor_msgs/msg/Imu", "sensor_msgs/Imu"})
ROS1_IMU_MD5 = "6a62c6daae103f4ff57a132d6f95cec2"
TAIL_BYTES = 296
_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]
_F64 = NDArray[np.float64]

#: Decodes one payload into a message object (rosbags' deserializer bound to a type).
Deserialize = Callable[[bytes], Any]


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


def _fast(buf: _U8, starts: _I64, lengths: _I64, encoding: str) -> tuple[_I64, _I64, _F64, _I64, _I64]:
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
            cand[keep],
            s_c[keep],
            l_c[keep],
            head[keep],
            words[keep],
            n[keep],
            big[keep],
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


#: ‖q‖ must be within this of 1 for ``Imu.orientation`` to count as a reference.
UNIT_NORM_TOLERANCE = 1e-3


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


__all__ = [
    "IMU_TYPES",
    "ROS1_IMU_MD5",
    "TAIL_BYTES",
    "UNIT_NORM_TOLERANCE",
    "Deserialize",
    "ImuArrays",
    "concat",
    "decode_imu",
    "gather_rows",
    "valid_orientation",
]
