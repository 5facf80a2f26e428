"""MCAP files laid out or damaged in ways a plain recorder does not produce.

Files are written with the mcap library's writer and payloads with rosbags'
serializer; expected values are the written stream itself or what the mcap
library's own reader yields from the damaged file.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import as_imu_message, synthetic_stream
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore

import imuprop
from imuprop.cli import cli
from imuprop.errors import InputError
from imuprop.model import GyroStream

IMU = "sensor_msgs/msg/Imu"
IMAGE = "sensor_msgs/msg/Image"
ROS2 = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1_700_000_000_000_000_000
#: Longer than any read here takes; a read still running then is stuck.
TIMEOUT_S = 120.0


def _stream(n: int, seed: int = 11) -> GyroStream:
    return synthetic_stream(n, seed, t0_ns=T0, dt_ns=5_000_000, frame_id="imu", delay_jitter_ns=700)


def _imu_payload(stream: GyroStream, i: int) -> bytes:
    t = ROS2.types
    stamp = int(stream.t_ns[i])
    assert stream.accel is not None
    w, a = stream.omega_b[i], stream.accel[i]
    msg = t[IMU](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="imu"
        ),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=t["geometry_msgs/msg/Vector3"](x=float(w[0]), y=float(w[1]), z=float(w[2])),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=t["geometry_msgs/msg/Vector3"](x=float(a[0]), y=float(a[1]), z=float(a[2])),
        linear_acceleration_covariance=np.zeros(9),
    )
    return bytes(ROS2.serialize_cdr(msg, IMU))


def _image_payload(size: int) -> bytes:
    t = ROS2.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="cam")
    msg = t[IMAGE](
        header=header, height=1, width=size, encoding="mono8", is_bigendian=0, step=size, data=np.zeros(size, np.uint8)
    )
    return bytes(ROS2.serialize_cdr(msg, IMAGE))


def _write(
    path: Path,
    stream: GyroStream,
    *,
    images_after: int = -1,
    images: int = 0,
    image_bytes: int = 1 << 20,
    chunk_size: int = 1 << 20,
    compression: str = "none",
) -> Path:
    """The IMU stream as an MCAP file, with ``images`` camera messages after IMU message ``images_after``."""
    from mcap.writer import CompressionType, Writer

    imu_def = ROS2.generate_msgdef(IMU, ros_version=2)[0]
    image_def = ROS2.generate_msgdef(IMAGE, ros_version=2)[0]
    image = _image_payload(image_bytes) if images else b""
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=chunk_size, compression=CompressionType[compression.upper()])
        writer.start(profile="ros2", library="imuprop tests")
        imu = writer.register_channel("/imu", "cdr", writer.register_schema(IMU, "ros2msg", imu_def.encode()))
        cam = writer.register_channel("/cam", "cdr", writer.register_schema(IMAGE, "ros2msg", image_def.encode()))
        for i in range(len(stream)):
            log_ns = int(stream.alt_t_ns[i]) if stream.alt_t_ns is not None else int(stream.t_ns[i])
            writer.add_message(imu, log_ns, _imu_payload(stream, i), log_ns, sequence=i)
            if i == images_after:
                for k in range(images):
                    writer.add_message(cam, log_ns + k, image, log_ns + k)
        writer.finish()  # type: ignore[no-untyped-call]
    return path


def _bag_folder(folder: Path, stream: GyroStream, **layout: Any) -> Path:
    """A ROS 2 bag folder with MCAP storage: the file of :func:`_write` and a metadata.yaml listing it."""
    folder.mkdir()
    _write(folder / "rec_0.mcap", stream, **layout)
    images = int(layout.get("images", 0))
    assert stream.alt_t_ns is not None
    start, span = int(stream.alt_t_ns[0]), int(stream.alt_t_ns[-1] - stream.alt_t_ns[0]) + images
    topics = "".join(
        f"""
  - message_count: {count}
    topic_metadata:
      name: {name}
      offered_qos_profiles: []
      serialization_format: cdr
      type: {msgtype}
      type_description_hash: ''"""
        for name, msgtype, count in (("/imu", IMU, len(stream)), ("/cam", IMAGE, images))
    )
    (folder / "metadata.yaml").write_text(
        f"""rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: {span}
  files:
  - duration:
      nanoseconds: {span}
    message_count: {len(stream) + images}
    path: rec_0.mcap
    starting_time:
      nanoseconds_since_epoch: {start}
  message_count: {len(stream) + images}
  relative_file_paths:
  - rec_0.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: {start}
  storage_identifier: mcap
  topics_with_message_count:{topics}
  version: 9
"""
    )
    return folder


def _within_timeout(call: Callable[[], Any]) -> Any:
    """``call()`` in a thread; fails the test when it has not returned within :data:`TIMEOUT_S`."""
    out: list[Any] = []
    failure: list[BaseException] = []

    def run() -> None:
        try:
            out.append(call())
        except BaseException as exc:  # handed to the test's own thread
            failure.append(exc)

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(TIMEOUT_S)
    assert not worker.is_alive(), f"still running after {TIMEOUT_S} s"
    if failure:
        raise failure[0]
    return out[0]


@dataclass
class _Rows:
    """Messages as a reader independent of imuprop decodes them."""

    t_ns: NDArray[np.int64]
    log_ns: NDArray[np.int64]
    omega: NDArray[np.float64]
    accel: NDArray[np.float64]


def _written(stream: GyroStream) -> _Rows:
    assert stream.alt_t_ns is not None
    assert stream.accel is not None
    return _Rows(stream.t_ns, stream.alt_t_ns, stream.omega_b, stream.accel)


def _assert_is(got: GyroStream, rows: _Rows | GyroStream) -> None:
    """``got`` holds every one of ``rows`` (a stream written, or an independent read), bit for bit, in order."""
    want = _written(rows) if isinstance(rows, GyroStream) else rows
    assert len(got) == want.t_ns.size
    assert np.array_equal(got.t_ns, want.t_ns)
    assert got.alt_t_ns is not None
    assert np.array_equal(got.alt_t_ns, want.log_ns)
    assert got.omega_b.tobytes() == want.omega.tobytes()
    assert got.accel is not None
    assert got.accel.tobytes() == want.accel.tobytes()


# ---------------------------------------------------------------- chunks wanted far apart


def _far_apart(tmp_path: Path) -> tuple[Path, GyroStream]:
    """100 IMU messages, 40 one-MB camera-only chunks (more than the CRC thread's lead), 100 more."""
    stream = _stream(200)
    return _write(tmp_path / "gap.mcap", stream, images_after=99, images=40), stream


def _chunk_indexes(path: Path) -> list[Any]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def test_imu_chunks_far_apart_are_read_whole(tmp_path: Path) -> None:
    from imuprop.readers.mcap import _CRC_LEAD_BYTES

    path, stream = _far_apart(tmp_path)
    imu_chunks = [c for c in _chunk_indexes(path) if 1 in c.message_index_offsets]
    # The layout this is about: the second IMU chunk starts further past the first than the thread may lead.
    assert imu_chunks[-1].chunk_start_offset - imu_chunks[0].chunk_start_offset > _CRC_LEAD_BYTES
    got = _within_timeout(lambda: imuprop.read(path))
    _assert_is(got, stream)
    assert got.events == ()
    by_log = _within_timeout(lambda: imuprop.read(path, time_source="log"))
    assert by_log.alt_t_ns is not None
    assert stream.alt_t_ns is not None
    assert np.array_equal(by_log.t_ns, stream.alt_t_ns)


def test_imu_chunks_far_apart_info_finishes(tmp_path: Path) -> None:
    path, _ = _far_apart(tmp_path)
    result = _within_timeout(lambda: CliRunner().invoke(cli, ["info", str(path)]))
    assert result.exit_code == 0, result.output
    assert "samples      200 " in result.output


def test_imu_chunks_far_apart_in_a_ros2_bag_folder(tmp_path: Path) -> None:
    stream = _stream(200)
    folder = _bag_folder(tmp_path / "bag", stream, images_after=99, images=40)
    got = _within_timeout(lambda: imuprop.read(folder))
    _assert_is(got, stream)
    assert got.meta["messages_listed"] == 200
    assert got.events == ()


def test_a_damaged_far_chunk_is_still_caught_by_its_crc(tmp_path: Path) -> None:
    path, stream = _far_apart(tmp_path)
    last = _chunk_indexes(path)[-1]
    data = bytearray(path.read_bytes())
    data[last.chunk_start_offset + last.chunk_length - 100] ^= 0xFF  # inside its last IMU message
    path.write_bytes(bytes(data))
    got = _within_timeout(lambda: imuprop.read(path))
    (corrupt,) = [e for e in got.events if e.kind == "corrupt"]
    assert f"byte {last.chunk_start_offset}" in corrupt.detail
    assert "CRC mismatch" in corrupt.detail
    kept = len(got)
    assert kept + corrupt.data["count"] == len(stream)
    assert np.array_equal(got.t_ns, stream.t_ns[:kept])
    assert got.omega_b.tobytes() == stream.omega_b[:kept].tobytes()


# ---------------------------------------------------------------- message indexes that disagree with the records


def _message_index_entries(data: bytes | bytearray, chunk: Any) -> tuple[int, int]:
    """Where the first chunk's message index entries of channel 1 start, and how many there are."""
    at = chunk.message_index_offsets[1]
    assert data[at] == 0x07
    return at + 15, struct.unpack_from("<I", data, at + 11)[0] // 16


def _duplicate_entry(data: bytearray, entries: int, n: int) -> None:
    struct.pack_into("<QQ", data, entries + 11 * 16, *struct.unpack_from("<QQ", data, entries + 10 * 16))


def _wrong_time(data: bytearray, entries: int, n: int) -> None:
    t, offset = struct.unpack_from("<QQ", data, entries + 11 * 16)
    struct.pack_into("<QQ", data, entries + 11 * 16, t + 1, offset)


def _wrong_offset(data: bytearray, entries: int, n: int) -> None:
    t, offset = struct.unpack_from("<QQ", data, entries + 11 * 16)
    struct.pack_into("<QQ", data, entries + 11 * 16, t, offset + 3)


def _unreadable(data: bytearray, entries: int, n: int) -> None:
    data[entries - 15] = 0x55  # the message index record's opcode


def _entry_dropped(data: bytearray, entries: int, n: int) -> None:
    struct.pack_into("<I", data, entries - 4, (n - 1) * 16)  # lists one entry fewer than the record holds


DAMAGE_UNREADABLE = "the index record unreadable"
DAMAGE = {
    "an entry listed twice": (_duplicate_entry, "repeat an offset"),
    "an entry's log time wrong": (_wrong_time, "do not match the records"),
    "an entry's offset wrong": (_wrong_offset, "do not match the records"),
    DAMAGE_UNREADABLE: (_unreadable, "unreadable"),
}


def _mcap_library_view(path: Path) -> _Rows:
    """The damaged file as the mcap library's own reader yields it, decoded by rosbags."""
    from mcap.reader import make_reader

    t_ns, log_ns, omega, accel = [], [], [], []
    with path.open("rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=["/imu"], log_time_order=False):
            assert channel.topic == "/imu"
            m = as_imu_message(ROS2.deserialize_cdr(bytes(message.data), IMU))
            t_ns.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            log_ns.append(message.log_time)
            omega.append([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
            accel.append([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
    return _Rows(
        np.array(t_ns, np.int64), np.array(log_ns, np.int64), np.array(omega, np.float64), np.array(accel, np.float64)
    )


@pytest.mark.parametrize("compression", ["none", "zstd"])
@pytest.mark.parametrize("damage", DAMAGE)
def test_an_inconsistent_message_index_is_replaced_by_the_records(
    tmp_path: Path, damage: str, compression: str
) -> None:
    stream = _stream(400, seed=4)
    path = _write(tmp_path / "log.mcap", stream, chunk_size=64 * 1024, compression=compression)
    chunks = _chunk_indexes(path)
    assert len(chunks) > 1
    data = bytearray(path.read_bytes())
    entries, n = _message_index_entries(data, chunks[0])
    spoil, why = DAMAGE[damage]
    spoil(data, entries, n)
    path.write_bytes(bytes(data))
    expected = _mcap_library_view(path)
    assert expected.t_ns.size == len(stream)  # the records themselves are intact
    got = imuprop.read(path)
    _assert_is(got, expected)
    (event,) = got.events
    assert event.kind == "corrupt"
    assert str(path) in event.detail
    assert f"chunk at byte {chunks[0].chunk_start_offset}" in event.detail
    assert why in event.detail
    assert "its records were read instead" in event.detail
    assert (event.data["records_read"], event.data["index_entries"]) == (n, 0 if damage == DAMAGE_UNREADABLE else n)
    assert event.data["misindexed"] == (n if damage == DAMAGE_UNREADABLE else 1)
    assert "count" not in event.data  # nothing was lost


def test_an_index_listing_one_entry_fewer_is_caught_by_the_summary_count(tmp_path: Path) -> None:
    # A shorter list is consistent in itself (records may end in fields a reader does not know), so the
    # index is followed; the summary's statistics then say one message is missing.
    stream = _stream(400, seed=4)
    path = _write(tmp_path / "log.mcap", stream, chunk_size=64 * 1024)
    data = bytearray(path.read_bytes())
    entries, n = _message_index_entries(data, _chunk_indexes(path)[0])
    _entry_dropped(data, entries, n)
    path.write_bytes(bytes(data))
    got = imuprop.read(path)
    assert len(got) == len(stream) - 1
    (short,) = got.events
    assert short.data["count"] == 1


def test_a_duplicated_entry_in_a_chunk_failing_its_crc_is_not_read(tmp_path: Path) -> None:
    stream = _stream(400, seed=4)
    path = _write(tmp_path / "log.mcap", stream, chunk_size=64 * 1024)
    first = _chunk_indexes(path)[0]
    data = bytearray(path.read_bytes())
    entries, n = _message_index_entries(data, first)
    _duplicate_entry(data, entries, n)
    data[first.chunk_start_offset + first.chunk_length - 100] ^= 0xFF
    path.write_bytes(bytes(data))
    got = imuprop.read(path)
    (corrupt,) = got.events
    assert "CRC mismatch" in corrupt.detail
    assert len(got) + corrupt.data["count"] == len(stream)
    assert np.array_equal(got.t_ns, stream.t_ns[-len(got) :])


def test_a_duplicated_entry_in_a_ros2_bag_folder(tmp_path: Path) -> None:
    stream = _stream(400, seed=4)
    folder = _bag_folder(tmp_path / "bag", stream, chunk_size=64 * 1024)
    path = folder / "rec_0.mcap"
    data = bytearray(path.read_bytes())
    entries, n = _message_index_entries(data, _chunk_indexes(path)[0])
    _duplicate_entry(data, entries, n)
    path.write_bytes(bytes(data))
    got = imuprop.read(folder)
    _assert_is(got, stream)
    (event,) = got.events
    assert "repeat an offset" in event.detail
    assert event.data["misindexed"] == 1


# ---------------------------------------------------------------- chunk index entries outside the file


def _spoil_chunk_index(path: Path, field_at: int, value: int) -> Path:
    """The file with one u64 field of the summary's first chunk index record set to ``value``.

    ``field_at``: the field's byte in the record's body (0 message_start_time, 16
    chunk_start_offset, 24 chunk_length).
    """
    data = bytearray(path.read_bytes())
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]  # the footer's first field
    pos = summary_start
    while data[pos] != 0x08:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    struct.pack_into("<Q", data, pos + 9 + field_at, value)
    out = path.with_name(f"spoilt_{field_at}_{value}.mcap")
    out.write_bytes(bytes(data))
    return out


@pytest.mark.parametrize("compression", ["none", "zstd"])
@pytest.mark.parametrize("length", [(1 << 63) + 12345, "four times the file", 9])
def test_a_chunk_length_outside_the_file_uses_the_chunk_header(
    tmp_path: Path, length: int | str, compression: str
) -> None:
    stream = _stream(600, seed=7)
    path = _write(tmp_path / "log.mcap", stream, chunk_size=3000, compression=compression)
    value = 4 * path.stat().st_size if isinstance(length, str) else length
    bad = _spoil_chunk_index(path, 24, value)
    first = _chunk_indexes(path)[0]
    got = imuprop.read(bad)
    _assert_is(got, stream)
    (event,) = got.events
    assert event.kind == "corrupt"
    assert str(bad) in event.detail
    assert f"chunk at byte {first.chunk_start_offset}" in event.detail
    assert f"it gives the chunk {value} bytes" in event.detail
    assert f"the chunk record holds {first.chunk_length}" in event.detail
    result = CliRunner().invoke(cli, ["info", str(bad)])
    assert result.exit_code == 0, result.output
    assert "chunk index entry" in result.output


@pytest.mark.parametrize("start", [1 << 63, "the file's size", 3])
def test_a_chunk_start_outside_the_file_is_a_damaged_chunk(tmp_path: Path, start: int | str) -> None:
    stream = _stream(600, seed=7)
    path = _write(tmp_path / "log.mcap", stream, chunk_size=3000)
    value = path.stat().st_size if isinstance(start, str) else start
    bad = _spoil_chunk_index(path, 16, value)
    first = _chunk_indexes(path)[0]
    got = imuprop.read(bad)
    (corrupt,) = [e for e in got.events if e.kind == "corrupt"]
    assert str(bad) in corrupt.detail
    assert f"chunk at byte {value}" in corrupt.detail
    # Its message index, outside the chunk, still counts what was skipped: the chunk's messages, the first ones.
    lost = corrupt.data["count"]
    assert lost == struct.unpack_from("<I", path.read_bytes(), first.message_index_offsets[1] + 11)[0] // 16
    assert len(got) + lost == len(stream)
    assert np.array_equal(got.t_ns, stream.t_ns[lost:])
    assert got.omega_b.tobytes() == stream.omega_b[lost:].tobytes()
    result = CliRunner().invoke(cli, ["info", str(bad)])
    assert result.exit_code == 0, result.output


def test_the_only_chunk_starting_outside_the_file_is_a_one_line_error(tmp_path: Path) -> None:
    path = _write(tmp_path / "log.mcap", _stream(100, seed=7))  # one chunk
    bad = _spoil_chunk_index(path, 16, 1 << 63)
    with pytest.raises(InputError, match="found none readable") as err:
        imuprop.read(bad)
    assert str(bad) in str(err.value)
    assert "\n" not in str(err.value)
    result = CliRunner().invoke(cli, ["info", str(bad)])
    assert result.exit_code == 1
    assert isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output


def test_one_topic_on_channels_of_different_definitions_is_refused(tmp_path: Path) -> None:
    # One decoder serves a topic: channels that define its type differently (fields swapped here)
    # would have half the messages read with the wrong layout.
    from mcap.writer import Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    imu = "sensor_msgs/msg/Imu"
    standard = store.generate_msgdef(imu)[0]
    swapped = (
        standard.replace("angular_velocity\n", "tmp_vector\n")
        .replace("linear_acceleration\n", "angular_velocity\n")
        .replace("tmp_vector\n", "linear_acceleration\n")
    )
    assert swapped != standard
    path = tmp_path / "two.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        for k, text in enumerate((standard, swapped)):
            sid = w.register_schema(imu, "ros2msg", text.encode())
            cid = w.register_channel("/imu", "cdr", sid)
            msg = store.types[imu](
                header=store.types["std_msgs/msg/Header"](
                    stamp=store.types["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="imu"
                ),
                orientation=store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.zeros(9),
                angular_velocity=store.types["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=3.0),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=store.types["geometry_msgs/msg/Vector3"](x=4.0, y=5.0, z=6.0),
                linear_acceleration_covariance=np.zeros(9),
            )
            w.add_message(cid, k, bytes(store.serialize_cdr(msg, imu)), k)
        w.finish()  # type: ignore[no-untyped-call]
    with pytest.raises(InputError, match=r"topic /imu: expected its 2 channels to share one message definition"):
        imuprop.read(path)


def test_a_summary_listing_a_chunk_twice_reads_it_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mcap.reader

    from imuprop.simulate.bag import ImuTopic, write_bag

    stream = synthetic_stream(3000, 17, t0_ns=1_650_000_000_000_000_017, dt_ns=4_000_000, frame_id="imu")
    path = write_bag(tmp_path / "log.mcap", [ImuTopic("/imu", stream)], chunk_bytes=32 << 10)
    real = mcap.reader.SeekingReader.get_summary

    def doubled(self: Any) -> Any:  # the summary as a damaged file would give it: one chunk listed twice
        summary = real(self)
        assert summary is not None
        assert len(summary.chunk_indexes) > 2
        summary.chunk_indexes = [*summary.chunk_indexes, summary.chunk_indexes[1]]
        return summary

    monkeypatch.setattr(mcap.reader.SeekingReader, "get_summary", doubled)
    got = imuprop.read(path)
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b.tobytes()
    (event,) = got.events
    assert (event.kind, "lists 1 chunk(s) more than once" in event.detail) == ("corrupt", True)
