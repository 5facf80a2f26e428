"""Write gyro streams as ``sensor_msgs/Imu`` logs: ROS 1 ``.bag``, ROS 2 bags and standalone ``.mcap``.

The containers are written by rosbags' and mcap's own writers; the payloads
are serialised here (the layout of :mod:`imuprop.readers.imu_codec`), which
``tests/test_imu_codec.py`` checks byte for byte against rosbags' serializer.

* ``x.bag`` — ROS 1 bag (``compression`` ``none``, ``bz2`` or ``lz4``);
* ``x.mcap`` — standalone MCAP, ``profile`` ``ros2`` (``ros2msg`` schema, ``cdr``
  messages) or ``ros1`` (``ros1msg``/``ros1``);
* any other path — a ROS 2 bag directory, ``storage`` ``sqlite3`` or ``mcap``.

Each message carries ω in ``angular_velocity``, the specific force in
``linear_acceleration`` (zeros when the stream has none) and, when a truth
orientation is given, that orientation (``orientation_covariance`` zeros);
without one the orientation is all zeros with ``orientation_covariance[0] = −1``,
the ROS way of saying "no orientation".
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import OutputError
from imuprop.model import GyroStream, OrientationSeries
from imuprop.outputs import atomic_path

IMU_TYPE = "sensor_msgs/msg/Imu"
IMAGE_TYPE = "sensor_msgs/msg/Image"


@dataclass(frozen=True)
class ImuTopic:
    """One IMU topic to write.

    Attributes:
        name: topic name, e.g. ``/imu/data``.
        stream: the samples; ``t_ns`` becomes the header stamp, ``alt_t_ns`` (or
            ``t_ns`` when absent) the record/log time.
        truth: orientation written into ``Imu.orientation`` (slerped to ``t_ns``;
            samples outside its span get the "no orientation" marker).
        frame_ids: one ``header.frame_id`` per message, overriding ``stream.frame_id``.
    """

    name: str
    stream: GyroStream
    truth: OrientationSeries | None = None
    frame_ids: Sequence[str] | None = None


@dataclass(frozen=True)
class FillerTopic:
    """A bulky non-IMU topic (``sensor_msgs/Image``) interleaved with the IMU messages.

    Attributes:
        name: topic name.
        payload_bytes: image data bytes per message.
        every: one image after every ``every`` messages of the first IMU topic.
    """

    name: str = "/camera/image_raw"
    payload_bytes: int = 640 * 480
    every: int = 10


def _typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _tails(topic: ImuTopic) -> NDArray[np.float64]:
    """``(N, 37)`` float64 in message order (orientation xyzw, covariances, ω, a)."""
    s = topic.stream
    n = len(s)
    tail = np.zeros((n, 37))
    tail[:, 4] = -1.0
    if topic.truth is not None:
        if np.array_equal(topic.truth.t_ns, s.t_ns):
            q = np.asarray(topic.truth.quat_wxyz)
        else:
            from imuprop.reference import associate

            q = associate(topic.truth, s.t_ns)
        ok = np.isfinite(q[:, 0])
        tail[ok, 0:3] = q[ok, 1:4]
        tail[ok, 3] = q[ok, 0]
        tail[ok, 4] = 0.0
    tail[:, 13:16] = s.omega_b
    if s.accel is not None:
        tail[:, 25:28] = s.accel
    return tail


def encode_imu(
    stamp_ns: NDArray[np.int64],
    tail: NDArray[np.float64],
    frame_ids: Sequence[str],
    encoding: str,
    *,
    big_endian: bool = False,
) -> Iterator[bytes]:
    """Serialised ``sensor_msgs/Imu`` payloads, one per row.

    Args:
        stamp_ns: ``(N,) int64`` header stamps.
        tail: ``(N, 37) float64`` the fields after ``header`` in message order.
        frame_ids: ``N`` frame ids.
        encoding: ``cdr`` or ``ros1``.
        big_endian: CDR byte order (``cdr`` only).
    """
    sec = (stamp_ns // 1_000_000_000).astype(np.int64)
    nsec = (stamp_ns % 1_000_000_000).astype(np.int64)
    order = ">" if big_endian and encoding == "cdr" else "<"
    tails = tail.astype(f"{order}f8")
    for i in range(stamp_ns.size):
        name = frame_ids[i].encode()
        if encoding == "ros1":
            head = struct.pack("<IiII", i, int(sec[i]), int(nsec[i]), len(name)) + name
        else:
            body = struct.pack(f"{order}iII", int(sec[i]), int(nsec[i]), len(name) + 1) + name + b"\0"
            body += b"\0" * (-len(body) % 8)
            head = (b"\x00\x00" if big_endian else b"\x00\x01") + b"\x00\x00" + body
        yield head + tails[i].tobytes()


def _image_payload(typestore: Any, ros1: bool, size: int, stamp_ns: int) -> bytes:
    t = typestore.types
    width = max(size // 3, 1)
    header = (
        t["std_msgs/msg/Header"](seq=0, stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="cam")
        if ros1
        else t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="cam")
    )
    msg = t[IMAGE_TYPE](
        header=header,
        height=1,
        width=width,
        encoding="rgb8",
        is_bigendian=0,
        step=3 * width,
        data=np.zeros(3 * width, np.uint8),
    )
    raw = typestore.serialize_ros1(msg, IMAGE_TYPE) if ros1 else typestore.serialize_cdr(msg, IMAGE_TYPE)
    return bytes(raw)


def _messages(
    topics: Sequence[ImuTopic], filler: FillerTopic | None, encoding: str, big_endian: bool
) -> Iterator[tuple[int, int, bytes]]:
    """``(topic index, log time ns, payload)`` in writing order; the filler is index ``len(topics)``."""
    typestore = _typestore(encoding == "ros1") if filler is not None else None
    image = b""
    for k, topic in enumerate(topics):
        s = topic.stream
        frames = list(topic.frame_ids) if topic.frame_ids is not None else [s.frame_id or "imu"] * len(s)
        if len(frames) != len(s):
            raise OutputError(f"{topic.name}: expected {len(s)} frame ids, found {len(frames)}")
        log = s.alt_t_ns if s.alt_t_ns is not None else s.t_ns
        payloads = encode_imu(s.t_ns, _tails(topic), frames, encoding, big_endian=big_endian)
        for i, payload in enumerate(payloads):
            yield k, int(log[i]), payload
            if filler is not None and k == 0 and (i + 1) % filler.every == 0:
                if not image:
                    image = _image_payload(typestore, encoding == "ros1", filler.payload_bytes, 0)
                yield len(topics), int(log[i]), image


def write_bag(
    path: str | Path,
    topics: Sequence[ImuTopic] | GyroStream,
    *,
    truth: OrientationSeries | None = None,
    topic: str = "/imu/data",
    storage: str = "sqlite3",
    profile: str = "ros2",
    compression: str = "none",
    big_endian: bool = False,
    filler: FillerTopic | None = None,
    chunk_bytes: int = 1 << 20,
) -> Path:
    """Write IMU topics to a ROS 1 bag, a ROS 2 bag directory or a standalone MCAP.

    Args:
        path: ``.bag``, ``.mcap`` or a directory to create (ROS 2 bag).
        topics: the topics, or one stream written to ``topic`` with ``truth``.
        truth: orientation for the single-stream form.
        topic: topic name for the single-stream form.
        storage: ROS 2 bag storage, ``sqlite3`` or ``mcap``.
        profile: standalone MCAP profile, ``ros2`` or ``ros1``.
        compression: ROS 1 chunk compression (``none``, ``bz2``, ``lz4``) or MCAP
            chunk compression (``none``, ``zstd``, ``lz4``).
        big_endian: write big-endian CDR (ROS 2 payloads only).
        filler: an image topic interleaved with the first IMU topic.
        chunk_bytes: chunk size for ROS 1 and MCAP.

    Returns:
        The path written.

    Raises:
        OutputError: the path exists or the options do not fit the format.
    """
    path = Path(path)
    if isinstance(topics, GyroStream):
        topics = [ImuTopic(topic, topics, truth)]
    if not topics:
        raise OutputError(f"{path}: expected at least one IMU topic to write, found none")
    if path.exists():
        raise OutputError(f"{path}: exists already; expected a new path to write the log to")
    suffix = path.suffix.lower()
    try:
        if suffix == ".bag":
            _write_ros1(path, topics, filler, compression, chunk_bytes)
        elif suffix == ".mcap":
            if profile not in ("ros1", "ros2"):
                raise OutputError(f"{path}: MCAP profile: expected ros1 or ros2, found {profile!r}")
            _write_mcap(
                path,
                topics=topics,
                filler=filler,
                profile=profile,
                compression=compression,
                big_endian=big_endian,
                chunk_bytes=chunk_bytes,
            )
        else:
            if storage not in ("sqlite3", "mcap"):
                raise OutputError(f"{path}: ROS 2 storage: expected sqlite3 or mcap, found {storage!r}")
            _write_ros2(path, topics, filler, storage, big_endian)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write the log: {exc.strerror or exc}") from None
    return path


def _write_ros1(
    path: Path, topics: Sequence[ImuTopic], filler: FillerTopic | None, compression: str, chunk_bytes: int
) -> None:
    from rosbags.rosbag1 import Writer

    modes = {"bz2": Writer.CompressionFormat.BZ2, "lz4": Writer.CompressionFormat.LZ4}
    if compression not in ("none", *modes):
        raise OutputError(f"{path}: ROS 1 compression: expected none, bz2 or lz4, found {compression!r}")
    typestore = _typestore(True)
    writer = Writer(path)
    if compression != "none":
        writer.set_compression(modes[compression])
    writer.chunk_threshold = chunk_bytes
    with writer:
        conns = [writer.add_connection(t.name, IMU_TYPE, typestore=typestore) for t in topics]
        if filler is not None:
            conns.append(writer.add_connection(filler.name, IMAGE_TYPE, typestore=typestore))
        for k, log_ns, payload in _messages(topics, filler, "ros1", False):
            writer.write(conns[k], log_ns, payload)


def _write_ros2(
    path: Path, topics: Sequence[ImuTopic], filler: FillerTopic | None, storage: str, big_endian: bool
) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    typestore = _typestore(False)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(t.name, IMU_TYPE, typestore=typestore) for t in topics]
        if filler is not None:
            conns.append(writer.add_connection(filler.name, IMAGE_TYPE, typestore=typestore))
        for k, log_ns, payload in _messages(topics, filler, "cdr", big_endian):
            writer.write(conns[k], log_ns, payload)


def _write_mcap(
    path: Path,
    *,
    topics: Sequence[ImuTopic],
    filler: FillerTopic | None,
    profile: str,
    compression: str,
    big_endian: bool,
    chunk_bytes: int,
) -> None:
    from mcap.writer import CompressionType, Writer

    kinds = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
    if compression not in kinds:
        raise OutputError(f"{path}: MCAP compression: expected none, zstd or lz4, found {compression!r}")
    ros1 = profile == "ros1"
    typestore = _typestore(ros1)

    def schema(writer: Writer, msgtype: str) -> int:
        if ros1:
            text, _ = typestore.generate_msgdef(msgtype)
            return int(writer.register_schema(msgtype.replace("/msg/", "/"), "ros1msg", text.encode()))
        text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
        return int(writer.register_schema(msgtype, "ros2msg", text.encode()))

    with atomic_path(path) as tmp, tmp.open("wb") as f:
        writer = Writer(f, chunk_size=chunk_bytes, compression=kinds[compression])
        writer.start(profile=profile, library="imuprop")
        encoding = "ros1" if ros1 else "cdr"
        imu_schema = schema(writer, IMU_TYPE)
        channels = [writer.register_channel(t.name, encoding, imu_schema) for t in topics]
        if filler is not None:
            channels.append(writer.register_channel(filler.name, encoding, schema(writer, IMAGE_TYPE)))
        seq = [0] * len(channels)
        for k, log_ns, payload in _messages(topics, filler, encoding, big_endian):
            writer.add_message(channels[k], log_ns, payload, log_ns, sequence=seq[k])
            seq[k] += 1
        writer.finish()  # type: ignore[no-untyped-call]


def write_log(path: str | Path, stream: GyroStream, **options: Any) -> Path:
    """Write one stream, with its own reference as ``Imu.orientation``, to a bag or MCAP.

    Args:
        path: ``.bag``, ``.mcap``, ``.db3`` (a bare ROS 2 sqlite3 file) or a new
            directory (ROS 2 bag).
        stream: the samples; ``stream.reference`` becomes the orientation field.
        **options: keyword options of :func:`write_bag` (``topic``, ``storage``,
            ``profile``, ``compression``, ``big_endian``).
    """
    path = Path(path)
    if path.suffix.lower() != ".db3":
        return write_bag(path, stream, truth=stream.reference, **options)
    if path.exists():
        raise OutputError(f"{path}: exists already; expected a new path to write the log to")
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory(dir=path.parent if path.parent.exists() else None) as tmp:
        folder = Path(tmp) / path.stem
        write_bag(folder, stream, truth=stream.reference, **{**options, "storage": "sqlite3"})
        (db,) = folder.glob("*.db3")
        shutil.move(str(db), path)
    return path


__all__ = ["FillerTopic", "ImuTopic", "encode_imu", "write_bag", "write_log"]
