"""ROS 1 and ROS 2 bag readers: round trips through rosbags' writers, checked against rosbags' deserializer."""

from __future__ import annotations

import contextlib
import re
import shutil
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict, Unpack

import numpy as np
import pytest
from conftest import BagOptions, ReadKeywords, as_imu_message, synthetic_stream
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

import imuprop
from imuprop.errors import ConfigError, ImuPropError, InputError
from imuprop.model import GyroStream, OrientationSeries
from imuprop.readers import read_orientation_topic, ros2
from imuprop.simulate.bag import FillerTopic, ImuTopic, write_bag

if TYPE_CHECKING:
    from rosbags.rosbag1.reader import ChunkInfo
    from rosbags.typesys.store import MsgType, Typestore

T0 = 1_700_000_000_123_456_789


def _stream(n: int = 400, seed: int = 0, dt_ns: int = 5_000_000, delay_ns: int = 1_234) -> GyroStream:
    return synthetic_stream(
        n, seed, t0_ns=T0, dt_ns=dt_ns, frame_id="imu_link", omega_scale=3, delay_ns=delay_ns, delay_jitter_ns=1000
    )


def _truth(stream: GyroStream, seed: int = 1) -> OrientationSeries:
    q = np.random.default_rng(seed).normal(size=(len(stream), 4))
    return OrientationSeries(stream.t_ns, q / np.linalg.norm(q, axis=1, keepdims=True), "truth")


class RosbagsView(TypedDict):
    """A topic's sensor_msgs/Imu fields as rosbags decodes them, one row per message."""

    t_ns: NDArray[np.int64]
    log_ns: NDArray[np.int64]
    omega: NDArray[np.float64]
    accel: NDArray[np.float64]
    quat_wxyz: NDArray[np.float64]
    frames: list[str]


def rosbags_view(path: Path, topic: str) -> RosbagsView:
    """The independent decoding: rosbags' AnyReader and its deserializer, message by message."""
    rows = []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, log_ns, raw in reader.messages(conns):
            m = as_imu_message(reader.deserialize(raw, conn.msgtype))
            rows.append((m, log_ns))
    return {
        "t_ns": np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m, _ in rows], np.int64),
        "log_ns": np.array([t for _, t in rows], np.int64),
        "omega": np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m, _ in rows]),
        "accel": np.array(
            [[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m, _ in rows]
        ),
        "quat_wxyz": np.array([[m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z] for m, _ in rows]),
        "frames": [m.header.frame_id for m, _ in rows],
    }


def assert_matches_rosbags(stream: GyroStream, ref: RosbagsView) -> None:
    assert np.array_equal(stream.t_ns, ref["t_ns"])
    assert stream.alt_t_ns is not None
    assert np.array_equal(stream.alt_t_ns, ref["log_ns"])
    assert stream.omega_b.tobytes() == ref["omega"].tobytes()
    assert stream.accel is not None
    assert stream.accel.tobytes() == ref["accel"].tobytes()


FORMATS: dict[str, tuple[str, BagOptions]] = {
    "ros1-none": ("log.bag", {"compression": "none"}),
    "ros1-bz2": ("log.bag", {"compression": "bz2"}),
    "ros1-lz4": ("log.bag", {"compression": "lz4"}),
    "ros2-sqlite3": ("bag", {"storage": "sqlite3"}),
    "ros2-mcap": ("bag", {"storage": "mcap"}),
    "ros2-sqlite3-big-endian": ("bag", {"storage": "sqlite3", "big_endian": True}),
}


@pytest.mark.parametrize("kind", FORMATS)
def test_round_trip_equals_rosbags_deserializer(tmp_path: Path, kind: str) -> None:
    name, kw = FORMATS[kind]
    stream = _stream()
    frames = ["imu" + "x" * (i % 13) for i in range(len(stream))]  # mixed frame_id lengths
    path = write_bag(
        tmp_path / name,
        [ImuTopic("/imu/data", stream, _truth(stream), frames)],
        filler=FillerTopic(payload_bytes=5000, every=7),
        chunk_bytes=64 * 1024,
        **kw,
    )
    got = imuprop.read(path)
    ref = rosbags_view(path, "/imu/data")
    assert len(got) == len(stream)
    assert_matches_rosbags(got, ref)
    # And both equal what was written.
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b.tobytes()
    assert got.meta["decoded_by_deserializer"] == 0
    assert got.meta["frame_ids"] == sorted(set(frames), key=frames.index)
    assert got.frame_id == "imu"
    assert got.format == ("ros1" if name.endswith(".bag") else "ros2")
    assert got.topic == "/imu/data"
    assert got.events == ()
    # The truth written as Imu.orientation comes back as the reference.
    assert got.reference is not None
    assert np.allclose(got.reference.quat_wxyz, ref["quat_wxyz"], atol=1e-15, rtol=0)
    assert np.array_equal(got.reference.t_ns, stream.t_ns)


def test_bare_db3_reads_like_its_directory(tmp_path: Path) -> None:
    stream = _stream()
    folder = write_bag(tmp_path / "bag", stream)
    (db3,) = folder.glob("*.db3")
    alone = tmp_path / "alone.db3"
    shutil.copy(db3, alone)
    a, b = imuprop.read(folder), imuprop.read(alone)
    assert np.array_equal(a.t_ns, b.t_ns)
    assert a.omega_b.tobytes() == b.omega_b.tobytes()
    assert b.format == "ros2"


def test_time_source_log_swaps_the_clocks(tmp_path: Path) -> None:
    stream = _stream()
    path = write_bag(tmp_path / "log.bag", stream)
    header = imuprop.read(path)
    log = imuprop.read(path, time_source="log")
    assert stream.alt_t_ns is not None
    assert log.alt_t_ns is not None
    assert np.array_equal(log.t_ns, stream.alt_t_ns)
    assert np.array_equal(log.alt_t_ns, stream.t_ns)
    assert log.time_source == "log"
    assert header.time_source == "header"
    with pytest.raises(ConfigError, match="time_source"):
        imuprop.read(path, time_source="wall")


def test_no_orientation_marker_gives_no_reference(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "log.bag", _stream())  # no truth: covariance[0] = -1, zeros
    got = imuprop.read(path)
    assert got.reference is None
    assert got.meta["orientation_valid"] == 0


def test_readers_do_not_sort_or_drop(tmp_path: Path) -> None:
    stream = _stream(n=50)
    t = stream.t_ns.copy()
    t[[10, 11]] = t[[11, 10]]  # a swapped pair
    t[30] = t[29]  # a duplicate stamp
    messy = stream.replace(t_ns=t)
    cases: tuple[tuple[str, BagOptions], ...] = (
        ("log.bag", {}),
        ("bag", {"storage": "sqlite3"}),
        ("mbag", {"storage": "mcap"}),
    )
    for name, kw in cases:
        got = imuprop.read(write_bag(tmp_path / name, messy, **kw))
        assert np.array_equal(got.t_ns, t), name
        assert got.omega_b.tobytes() == stream.omega_b.tobytes()


def _two_imus(tmp_path: Path, name: str, **kw: Unpack[BagOptions]) -> Path:
    a, b = _stream(n=200, seed=1), _stream(n=100, seed=2, dt_ns=10_000_000)
    return write_bag(tmp_path / name, [ImuTopic("/imu/a", a), ImuTopic("/imu/b", b)], **kw)


@pytest.mark.parametrize(
    ("name", "kw"), [("log.bag", {}), ("bag", {"storage": "sqlite3"}), ("mb", {"storage": "mcap"})]
)
def test_several_imu_topics_are_listed_and_topic_selects(tmp_path: Path, name: str, kw: BagOptions) -> None:
    path = _two_imus(tmp_path, name, **kw)
    with pytest.raises(InputError) as err:
        imuprop.read(path)
    text = str(err.value)
    assert "/imu/a (200 messages, 200.0 Hz)" in text
    assert "/imu/b (100 messages, 100.0 Hz)" in text
    assert "topic=NAME" in text
    got = imuprop.read(path, topic="/imu/b")
    assert len(got) == 100
    assert got.omega_b.tobytes() == _stream(n=100, seed=2, dt_ns=10_000_000).omega_b.tobytes()
    with pytest.raises(InputError, match="/imu/c"):
        imuprop.read(path, topic="/imu/c")


def test_several_imu_topics_exit_1_from_the_command_line(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli

    path = _two_imus(tmp_path, "log.bag")
    out = tmp_path / "run.csv"
    result = CliRunner().invoke(cli, ["integrate", str(path), "-o", str(out)])
    assert result.exit_code == 1
    assert "/imu/a" in result.output
    assert "/imu/b" in result.output
    assert "Traceback" not in result.output
    assert not out.exists()
    ok = CliRunner().invoke(cli, ["integrate", str(path), "-o", str(out), "--topic", "/imu/b"])
    assert ok.exit_code == 0, ok.output
    assert "100 samples" in ok.output
    # info describes every IMU topic instead of choosing one.
    both = CliRunner().invoke(cli, ["info", str(path)])
    assert both.exit_code == 0, both.output
    assert "IMU /imu/a" in both.output
    assert "IMU /imu/b" in both.output


# --- orientation topics -------------------------------------------------------------


def _pose_bag(tmp_path: Path, ros1: bool) -> tuple[Path, NDArray[np.int64], NDArray[np.float64]]:
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    t = store.types
    rng = np.random.default_rng(5)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    stamps = T0 + np.arange(20, dtype=np.int64) * 50_000_000

    def header(i: int) -> MsgType:
        kw = {"seq": i} if ros1 else {}
        stamp = t["builtin_interfaces/msg/Time"](sec=int(stamps[i] // 10**9), nanosec=int(stamps[i] % 10**9))
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id="map", **kw)

    def quat(i: int) -> MsgType:
        return t["geometry_msgs/msg/Quaternion"](x=q[i, 1], y=q[i, 2], z=q[i, 3], w=q[i, 0])

    pose_type, qs_type = "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/QuaternionStamped"
    msgs = []
    for i in range(20):
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0), orientation=quat(i)
        )
        msgs.append(("/pose", pose_type, t[pose_type](header=header(i), pose=pose)))
        msgs.append(("/q", qs_type, t[qs_type](header=header(i), quaternion=quat(i))))
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        path = tmp_path / "poses.bag"
        with Writer1(path) as w:
            conns = {n: w.add_connection(n, ty, typestore=store) for n, ty in (("/pose", pose_type), ("/q", qs_type))}
            for k, (n, ty, m) in enumerate(msgs):
                w.write(conns[n], int(stamps[k // 2]) + 99, bytes(store.serialize_ros1(m, ty)))
    else:
        from rosbags.rosbag2 import Writer as Writer2

        path = tmp_path / "poses"
        with Writer2(path, version=9) as w2:
            conns = {n: w2.add_connection(n, ty, typestore=store) for n, ty in (("/pose", pose_type), ("/q", qs_type))}
            for k, (n, ty, m) in enumerate(msgs):
                w2.write(conns[n], int(stamps[k // 2]) + 99, bytes(store.serialize_cdr(m, ty)))
    return path, stamps, q


@pytest.mark.parametrize("ros1", [True, False])
def test_read_orientation_topics(tmp_path: Path, ros1: bool) -> None:
    path, stamps, q = _pose_bag(tmp_path, ros1)
    for topic in ("/pose", "/q"):
        series = read_orientation_topic(path, topic)
        assert np.array_equal(series.t_ns, stamps)
        assert np.allclose(series.quat_wxyz, q, atol=1e-15, rtol=0)
        assert series.source.endswith(topic)
    by_log = read_orientation_topic(path, "/q", time_source="log")
    assert np.array_equal(by_log.t_ns, stamps + 99)
    with pytest.raises(InputError, match="/nope"):
        read_orientation_topic(path, "/nope")


def test_read_orientation_from_imu_skips_invalid_rows(tmp_path: Path) -> None:
    stream = _stream(n=30)
    truth = _truth(stream)
    path = write_bag(tmp_path / "log.bag", [ImuTopic("/imu", stream, truth)])
    series = read_orientation_topic(path, "/imu")
    assert np.allclose(series.quat_wxyz, truth.quat_wxyz, atol=1e-15, rtol=0)
    assert series.skipped_nonfinite == 0
    with pytest.raises(InputError, match=r"no valid|none valid"):
        read_orientation_topic(write_bag(tmp_path / "none.bag", stream, topic="/imu"), "/imu")


# --- bad input ----------------------------------------------------------------------


def _bag(tmp_path: Path, compression: str = "bz2", n: int = 3000) -> tuple[Path, GyroStream]:
    stream = _stream(n=n)
    return write_bag(tmp_path / "log.bag", stream, compression=compression, chunk_bytes=32 * 1024), stream


@pytest.mark.parametrize("compression", ["none", "bz2"])
def test_ros1_cut_mid_chunk_keeps_every_intact_chunk(tmp_path: Path, compression: str) -> None:
    path, stream = _bag(tmp_path, compression)
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) * 3 // 5])
    got = imuprop.read(cut)
    kinds = [e.kind for e in got.events]
    assert "truncated" in kinds
    n = len(got)
    assert 0 < n < len(stream)
    # What was read is exactly the first n messages, nothing reordered or altered.
    assert np.array_equal(got.t_ns, stream.t_ns[:n])
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()
    detail = next(e.detail for e in got.events if e.kind == "truncated")
    assert str(cut) in detail
    assert "byte" in detail


def _chunk_record_length(data: bytes, pos: int) -> int:
    """Bytes of the ROS 1 record at ``pos``: header length, header, data length, data."""
    hlen = int.from_bytes(data[pos : pos + 4], "little")
    return 8 + hlen + int.from_bytes(data[pos + 4 + hlen : pos + 8 + hlen], "little")


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
@pytest.mark.parametrize("fraction", [0.2, 0.55, 0.9])
def test_ros1_cut_inside_the_last_chunk_recovers_its_intact_start(
    tmp_path: Path, compression: str, fraction: float
) -> None:
    # A recorder killed mid-write: the file ends inside its last chunk. The complete records
    # before the cut are intact messages; they are read, and the event says how many.
    path, stream = _bag(tmp_path, compression)
    infos = _ros1_chunks(path)
    data = path.read_bytes()
    last = infos[-1]
    length = _chunk_record_length(data, last.pos)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: last.pos + int(length * fraction)])
    got = imuprop.read(cut)
    before = sum(sum(i.connection_counts.values()) for i in infos[:-1])
    n = len(got)
    assert before <= n < len(stream)
    assert np.array_equal(got.t_ns, stream.t_ns[:n])
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()
    assert got.alt_t_ns is not None
    assert stream.alt_t_ns is not None
    assert np.array_equal(got.alt_t_ns, stream.alt_t_ns[:n])
    (trunc,) = [e for e in got.events if e.kind == "truncated"]
    assert trunc.data["recovered"] == n - before
    assert trunc.data["byte"] == last.pos
    assert (f"{n - before} message(s)" if n > before else "no message of /imu/data could be read") in trunc.detail
    if compression == "none":
        # An uncompressed chunk holds its records as they are: all but the one cut are read.
        held = sum(last.connection_counts.values())
        assert n - before >= int(held * fraction) - 2
    # The time of the event is the last message read, on the stream's clock.
    assert trunc.t0_ns == got.t_ns[-1]


@pytest.mark.parametrize("compression", ["none", "lz4", "bz2"])
def test_ros1_bag_of_one_cut_chunk_is_read_up_to_the_cut(tmp_path: Path, compression: str) -> None:
    # Small recordings have a single chunk, holding the connection records too: before, a cut
    # anywhere in it left nothing to read.
    stream = _stream(n=300)
    path = write_bag(tmp_path / "one.bag", stream, compression=compression, chunk_bytes=1 << 20)
    infos = _ros1_chunks(path)
    assert len(infos) == 1
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: infos[0].pos + _chunk_record_length(data, infos[0].pos) * 3 // 4])
    if compression == "bz2":
        # bz2 expands in 900 kB blocks: nothing of a cut one can be read, and the error says so.
        with pytest.raises(InputError, match=re.escape(str(cut)) + r".*ends inside this bz2 chunk, 0 of its"):
            imuprop.read(cut)
        return
    got = imuprop.read(cut)
    n = len(got)
    # LZ4 frames expand block by block (64 kB here): what the complete blocks hold is read.
    assert (0.7 if compression == "none" else 0.4) * len(stream) < n < len(stream)
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()
    (trunc,) = [e for e in got.events if e.kind == "truncated"]
    assert trunc.data["recovered"] == n
    assert f"ends inside this {'uncompressed' if compression == 'none' else compression} chunk" in trunc.detail


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_ros1_cut_bag_summarises_and_info_runs(tmp_path: Path, compression: str) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli
    from imuprop.quality import summary_lines

    path, _ = _bag(tmp_path, compression)
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    got = imuprop.read(cut)
    (trunc,) = [e for e in got.events if e.kind == "truncated"]
    # Without the index section nobody knows how many messages were lost: no count at all.
    assert "count" not in trunc.data
    assert summary_lines(got.events)[0] == "truncated: 1 event(s)"
    result = CliRunner().invoke(cli, ["info", str(cut)])
    assert result.exit_code == 0, result.output
    assert "truncated" in result.output


def test_ros1_flipped_bytes_in_a_compressed_chunk(tmp_path: Path) -> None:
    path, stream = _bag(tmp_path, "bz2")
    data = bytearray(path.read_bytes())
    # Damage the middle of the file: inside some bz2 chunk's data.
    mid = len(data) // 2
    for k in range(16):
        data[mid + k] ^= 0xFF
    bad = tmp_path / "flipped.bag"
    bad.write_bytes(bytes(data))
    got = imuprop.read(bad)
    corrupt = [e for e in got.events if e.kind == "corrupt"]
    assert len(corrupt) == 1
    skipped = int(corrupt[0].data["count"])
    assert skipped > 0
    assert len(got) + skipped == len(stream)
    # Every kept sample is an original one, in order.
    idx = np.searchsorted(stream.t_ns, got.t_ns)
    assert np.array_equal(stream.t_ns[idx], got.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b[idx].tobytes()
    assert np.all(np.diff(idx) > 0)
    assert stream.alt_t_ns is not None
    assert got.alt_t_ns is not None
    # The event's record times are those of the samples that are missing ...
    missing = np.setdiff1d(stream.alt_t_ns, got.alt_t_ns)
    assert corrupt[0].data["log_t0_ns"] == missing.min()
    assert corrupt[0].data["log_t1_ns"] == missing.max()
    # ... and its interval is on the stream's clock (header stamps): inside the hole,
    # within the transport delay's spread (1000 ns) of the missing stamps.
    lost = np.flatnonzero(np.isin(stream.alt_t_ns, missing))
    k = int(np.searchsorted(got.t_ns, stream.t_ns[lost[0]]))
    assert got.t_ns[k - 1] < corrupt[0].t0_ns <= corrupt[0].t1_ns < got.t_ns[k]
    assert abs(corrupt[0].t0_ns - stream.t_ns[lost[0]]) <= 1000
    assert abs(corrupt[0].t1_ns - stream.t_ns[lost[-1]]) <= 1000
    # Read on the record clock, the interval is the missing record times exactly.
    by_log = next(e for e in imuprop.read(bad, time_source="log").events if e.kind == "corrupt")
    assert (by_log.t0_ns, by_log.t1_ns) == (missing.min(), missing.max())


def _ros1_chunks(path: Path) -> list[ChunkInfo]:
    """The bag's chunk infos as rosbags reads them: position, record-time span and per-connection counts."""
    from rosbags.rosbag1 import Reader as Reader1

    with Reader1(path) as reader:
        return list(reader.chunk_infos)


def _damage_header_length(path: Path, chunk: int, out: Path, cut_index: bool = False) -> tuple[Path, ChunkInfo]:
    """Overwrite the header length of chunk ``chunk`` (its first 4 bytes) with 10^9; optionally cut the index off."""
    infos = _ros1_chunks(path)
    data = bytearray(path.read_bytes())
    pos = infos[chunk].pos
    data[pos : pos + 4] = (10**9).to_bytes(4, "little")
    if cut_index:
        data = data[: infos[-1].pos + 1]  # the last chunk cut short, the index section gone
    out.write_bytes(bytes(data))
    return out, infos[chunk]


@pytest.mark.parametrize("cut_index", [False, True], ids=["with-index", "index-cut-off"])
def test_ros1_damage_mid_bag_keeps_every_chunk_after_it(tmp_path: Path, cut_index: bool) -> None:
    path, stream = _bag(tmp_path, "bz2", n=4000)
    infos = _ros1_chunks(path)
    assert len(infos) >= 6
    bad, info = _damage_header_length(path, 3, tmp_path / "bad.bag", cut_index)
    got = imuprop.read(bad)
    assert stream.alt_t_ns is not None
    # rosbags reports a chunk's end time exclusive (the last record time + 1).
    in_chunk = (stream.alt_t_ns >= info.start_time) & (stream.alt_t_ns < info.end_time)
    keep = ~in_chunk
    if cut_index:
        keep &= stream.alt_t_ns < infos[-1].start_time  # the last chunk is cut short
    assert np.array_equal(got.t_ns, stream.t_ns[keep])
    assert got.omega_b.tobytes() == stream.omega_b[keep].tobytes()
    (corrupt,) = [e for e in got.events if e.kind == "corrupt"]
    assert corrupt.data["byte"] == info.pos
    assert corrupt.data["resumed_at"] == infos[4].pos
    assert f"byte {info.pos}" in corrupt.detail
    if cut_index:
        assert "count" not in corrupt.data  # nothing says how many messages the chunk held
        assert "unknown number" in corrupt.detail
        # Placed after the last intact chunk's last record, on the stamp clock.
        k = int(np.flatnonzero(in_chunk)[0])
        assert corrupt.data["log_t0_ns"] == stream.alt_t_ns[k - 1]
        assert corrupt.t0_ns == stream.t_ns[k - 1]
        assert [e.kind for e in got.events].count("truncated") == 1
    else:
        assert corrupt.data["count"] == int(np.count_nonzero(in_chunk)) == sum(info.connection_counts.values())
        assert (corrupt.data["log_t0_ns"], corrupt.data["log_t1_ns"]) == (info.start_time, info.end_time - 1)
        # On the header clock: inside the hole the chunk left.
        k = int(np.flatnonzero(in_chunk)[0])
        assert stream.t_ns[k - 1] < corrupt.t0_ns <= corrupt.t1_ns < stream.t_ns[k + int(in_chunk.sum())]
        assert got.events == (corrupt,)
        assert got.meta["messages_listed"] == len(stream)


def test_ros1_damaged_first_chunk_loses_that_chunk_only(tmp_path: Path) -> None:
    path, stream = _bag(tmp_path, "none")
    bad, info = _damage_header_length(path, 0, tmp_path / "broken.bag")
    got = imuprop.read(bad)
    lost = sum(info.connection_counts.values())
    assert np.array_equal(got.t_ns, stream.t_ns[lost:])
    (corrupt,) = got.events
    assert corrupt.kind == "corrupt"
    assert corrupt.data["count"] == lost
    assert str(bad) in corrupt.detail
    # The lost messages come before every sample read: the event sits at the stream's start.
    assert corrupt.t0_ns == corrupt.t1_ns == got.t_ns[0]
    assert stream.alt_t_ns is not None
    assert corrupt.data["log_t0_ns"] == stream.alt_t_ns[0]


def test_realdata_phidgets_damaged_chunk_3_of_10(realdata: Path, tmp_path: Path) -> None:
    path = realdata / "ros1-imu_tools" / "phidgets_imu_upside_down.bag"
    infos = _ros1_chunks(path)
    assert len(infos) == 10
    bad, info = _damage_header_length(path, 2, tmp_path / "phidgets.bag")
    whole = imuprop.read(path)
    got = imuprop.read(bad)
    imu_conn = next(c for c, n in info.connection_counts.items() if n and c == 0)
    lost = info.connection_counts[imu_conn]
    assert len(got) == 13964 - lost  # 12457: only chunk 3 is lost, the 7 after it are read
    assert whole.alt_t_ns is not None
    kept = (whole.alt_t_ns < info.start_time) | (whole.alt_t_ns >= info.end_time)
    assert np.array_equal(got.t_ns, whole.t_ns[kept])
    assert got.omega_b.tobytes() == whole.omega_b[kept].tobytes()
    (corrupt,) = got.events
    assert corrupt.data["count"] == lost
    assert whole.t_ns[0] < corrupt.t0_ns <= corrupt.t1_ns < whole.t_ns[-1]


@pytest.mark.parametrize(
    ("content", "match"),
    [(b"", "empty"), (b"#ROSBAG V1.2\n" + b"\0" * 100, "ROSBAG V2.0"), (b"not a bag at all", "ROSBAG V2.0")],
)
def test_not_a_ros1_bag(tmp_path: Path, content: bytes, match: str) -> None:
    bad = tmp_path / "x.bag"
    bad.write_bytes(content)
    with pytest.raises(InputError, match=match) as err:
        imuprop.read(bad)
    assert str(bad) in str(err.value)


def test_ros2_missing_metadata_yaml_reads_the_lone_db3(tmp_path: Path) -> None:
    from imuprop.readers import ReadOptions
    from imuprop.readers.container import describe

    # rosbag2 writes metadata.yaml when the recording ends: a crashed recorder leaves the .db3 alone.
    stream = _stream()
    folder = write_bag(tmp_path / "bag", stream)
    (folder / "metadata.yaml").unlink()
    (db,) = folder.glob("*.db3")
    got = imuprop.read(folder)
    assert got.source == str(db)
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b.tobytes()
    desc = describe(folder, ReadOptions())
    assert desc["path"] == str(folder)
    assert [t["count"] for t in desc["topics"] if t["name"] == "/imu/data"] == [len(stream)]
    # Two storage files and nothing saying how they go together: refused, naming metadata.yaml.
    shutil.copy(db, folder / "second.db3")
    with pytest.raises(InputError, match=r"metadata\.yaml") as err:
        imuprop.read(folder)
    assert str(folder) in str(err.value)


def test_directory_that_is_not_a_bag(tmp_path: Path) -> None:
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("just: some yaml\n")
    with pytest.raises(InputError) as err:
        imuprop.read(folder)
    assert str(folder) in str(err.value)
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(InputError):
        imuprop.read(folder)


def test_ros2_missing_storage_file(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", _stream())
    for db in folder.glob("*.db3"):
        db.unlink()
    with pytest.raises(InputError, match="missing"):
        imuprop.read(folder)


def test_truncated_db3_exits_with_a_message(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", _stream(n=3000))
    (db,) = folder.glob("*.db3")
    data = db.read_bytes()
    db.write_bytes(data[: len(data) // 2])
    # sqlite reads the pages it has or refuses: either an error naming the bag or, if
    # it reads anything, nothing may be silently lost.
    got = None
    with contextlib.suppress(ImuPropError):
        got = imuprop.read(folder)
    if got is None:
        with pytest.raises(ImuPropError, match=re.escape(str(folder))):
            imuprop.read(folder)
    else:
        assert len(got) == 3000 or any(e.kind in ("truncated", "corrupt") for e in got.events)


def test_cli_reports_bad_bags_in_one_line(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli

    bad = tmp_path / "x.bag"
    bad.write_bytes(b"garbage")
    result = CliRunner().invoke(cli, ["info", str(bad)])
    assert result.exit_code == 1
    assert "Traceback" not in result.output
    assert str(bad) in result.output


# --- the real recordings --------------------------------------------------------------


def test_realdata_same_recording_across_formats(realdata: Path) -> None:
    r1 = realdata / "ros1-imu_tools"
    r2 = realdata / "ros2-imu_tools"
    pairs = [
        (r1 / "phidgets_imu_upside_down.bag", r2 / "phidgets_imu_upside_down_mcap"),
        (
            r1 / "phidgets_imu_upside_down.bag",
            r2 / "phidgets_imu_upside_down_mcap" / "phidgets_imu_upside_down_mcap.mcap",
        ),
        (r1 / "ardrone_imu.bag", r2 / "ardrone_imu_sqlite3"),
        (r1 / "ardrone_imu.bag", r2 / "ardrone_imu_sqlite3" / "ardrone_imu_sqlite3.db3"),
    ]
    for a, b in pairs:
        sa, sb = imuprop.read(a), imuprop.read(b)
        assert np.array_equal(sa.t_ns, sb.t_ns), b
        assert sa.omega_b.tobytes() == sb.omega_b.tobytes(), b
        assert sa.alt_t_ns is not None
        assert sb.alt_t_ns is not None
        assert np.array_equal(sa.alt_t_ns, sb.alt_t_ns), b


@pytest.mark.parametrize(
    ("name", "topic", "count", "rate_hz", "duration_s"),
    [
        ("phidgets_imu_upside_down.bag", "/imu/data_raw", 13964, 250.0, 56.2),
        ("sparkfun_razor.bag", "/imu/data_raw", 2144, 69.0, 31.0),
        ("ardrone_imu.bag", "/ardrone/imu", 4308, 50.0, 92.4),
    ],
)
def test_realdata_counts_and_rates(  # noqa: PLR0917
    realdata: Path, name: str, topic: str, count: int, rate_hz: float, duration_s: float
) -> None:
    path = realdata / "ros1-imu_tools" / name
    got = imuprop.read(path)
    assert got.topic == topic
    assert len(got) == count
    dt = np.diff(got.t_ns)
    assert 1e9 / np.median(dt) == pytest.approx(rate_hz, rel=0.01)
    assert (got.t_ns[-1] - got.t_ns[0]) * 1e-9 == pytest.approx(duration_s, abs=0.1)
    assert got.events == ()
    ref = rosbags_view(path, topic)
    assert_matches_rosbags(got, ref)


def test_realdata_ardrone_gaps_and_reference(realdata: Path) -> None:
    got = imuprop.read(realdata / "ros1-imu_tools" / "ardrone_imu.bag")
    assert np.diff(got.t_ns).max() == pytest.approx(1.0e9, rel=0.01)  # gaps up to 1.0 s
    assert np.linalg.norm(got.omega_b, axis=1).max() == pytest.approx(23.6, abs=0.15)
    # The drone's onboard estimate is a valid orientation and becomes the reference.
    assert got.reference is not None
    assert len(got.reference) == len(got)


def test_realdata_sparkfun_full_scale_arrives_intact(realdata: Path) -> None:
    got = imuprop.read(realdata / "ros1-imu_tools" / "sparkfun_razor.bag")
    assert np.abs(got.omega_b).max() == pytest.approx(39.785, abs=5e-4)
    assert np.count_nonzero(np.isclose(np.abs(got.omega_b), 39.785, atol=2e-3)) >= 2
    # Its orientation is a constant identity placeholder: not a reference.
    assert got.reference is None
    assert got.meta["orientation_placeholder"] == "identity"


def test_realdata_phidgets_zero_orientation_is_no_reference(realdata: Path) -> None:
    for path in (
        realdata / "ros1-imu_tools" / "phidgets_imu_upside_down.bag",
        realdata / "ros2-imu_tools" / "phidgets_imu_upside_down_mcap",
    ):
        got = imuprop.read(path)
        assert got.reference is None
        assert got.meta["orientation_valid"] == 0


# --- counts against what the bag lists; reference topics; bags without definitions ---------


def _delete_rows(db: Path, topic: str, every: int) -> int:
    """Delete every ``every``-th message row of ``topic``; how many were deleted."""
    import sqlite3

    with sqlite3.connect(db) as con:
        (tid,) = con.execute("SELECT id FROM topics WHERE name = ?", (topic,)).fetchone()
        ids = [r[0] for r in con.execute("SELECT id FROM messages WHERE topic_id = ? ORDER BY id", (tid,))]
        gone = ids[::every]
        con.executemany("DELETE FROM messages WHERE id = ?", [(i,) for i in gone])
    return len(gone)


def test_ros2_rows_missing_from_the_database_are_reported(tmp_path: Path) -> None:
    stream = _stream(n=900)
    folder = write_bag(tmp_path / "bag", stream)
    (db,) = folder.glob("*.db3")
    gone = _delete_rows(db, "/imu/data", 3)
    assert gone == 300
    got = imuprop.read(folder)
    assert len(got) == 600
    (short,) = got.events
    assert short.kind == "truncated"
    assert short.data["count"] == 300
    assert short.data["listed"] == 900
    assert "metadata.yaml lists 900 message(s) of /imu/data, 600 were found" in short.detail
    assert got.t_ns[0] <= short.t0_ns <= short.t1_ns <= got.t_ns[-1]


def test_realdata_ardrone_sqlite_with_a_third_of_the_rows_deleted(realdata: Path, tmp_path: Path) -> None:
    folder = tmp_path / "ardrone"
    shutil.copytree(realdata / "ros2-imu_tools" / "ardrone_imu_sqlite3", folder)
    (db,) = folder.glob("*.db3")
    gone = _delete_rows(db, "/ardrone/imu", 3)
    got = imuprop.read(folder)
    assert len(got) == 4308 - gone == 2872
    (short,) = [e for e in got.events if e.kind == "truncated"]
    assert short.data["count"] == gone
    assert got.meta["messages_listed"] == 4308


def test_ros2_mcap_storage_listing_more_than_it_holds(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", _stream(n=300), storage="mcap")
    meta = folder / "metadata.yaml"
    text = meta.read_text()
    assert text.count("message_count: 300") == 3  # the bag's, the file's and the topic's totals
    meta.write_text(text.replace("message_count: 300", "message_count: 310"))
    got = imuprop.read(folder)
    assert len(got) == 300
    (short,) = got.events
    assert (short.kind, short.data["count"]) == ("truncated", 10)


def test_complete_bags_have_no_count_event(tmp_path: Path) -> None:
    cases: tuple[tuple[str, BagOptions], ...] = (
        ("log.bag", {}),
        ("bag", {"storage": "sqlite3"}),
        ("mb", {"storage": "mcap"}),
    )
    for name, kw in cases:
        got = imuprop.read(write_bag(tmp_path / name, _stream(n=300), **kw))
        assert got.events == (), name
        assert got.meta["messages_listed"] == 300, name


ODOM = "nav_msgs/msg/Odometry"


def _odometry(store: Typestore, i: int, stamp_ns: int, q: NDArray[np.float64], ros1: bool) -> MsgType:
    t = store.types
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
        frame_id="odom",
        **({"seq": i} if ros1 else {}),
    )
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0]),
    )
    twist = t["geometry_msgs/msg/Twist"](
        linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    return t[ODOM](
        header=header,
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )


def _odometry_log(tmp_path: Path, kind: str, n: int = 600) -> tuple[Path, NDArray[np.int64], NDArray[np.float64]]:
    """``n`` Odometry messages on /odom in a ROS 1 bag (many chunks), ROS 2 sqlite bag or ROS 2 MCAP file."""
    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    rng = np.random.default_rng(11)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    stamps = T0 + np.arange(n, dtype=np.int64) * 20_000_000
    msgs = [_odometry(store, i, int(stamps[i]), q[i], ros1) for i in range(n)]
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        path = tmp_path / "odom.bag"
        writer = Writer1(path)
        writer.chunk_threshold = 16 * 1024
        with writer:
            conn = writer.add_connection("/odom", ODOM, typestore=store)
            for i, m in enumerate(msgs):
                writer.write(conn, int(stamps[i]) + 500, bytes(store.serialize_ros1(m, ODOM)))
    elif kind == "sqlite3":
        from rosbags.rosbag2 import Writer as Writer2

        path = tmp_path / "odom"
        with Writer2(path, version=9) as w:
            conn = w.add_connection("/odom", ODOM, typestore=store)
            for i, m in enumerate(msgs):
                w.write(conn, int(stamps[i]) + 500, bytes(store.serialize_cdr(m, ODOM)))
    else:
        from mcap.writer import Writer as McapWriter

        path = tmp_path / "odom.mcap"
        text, _ = store.generate_msgdef(ODOM, ros_version=2)
        with path.open("wb") as f:
            mw = McapWriter(f, chunk_size=16 * 1024)
            mw.start(profile="ros2", library="test")
            channel = mw.register_channel("/odom", "cdr", mw.register_schema(ODOM, "ros2msg", text.encode()))
            for i, m in enumerate(msgs):
                mw.add_message(channel, int(stamps[i]) + 500, bytes(store.serialize_cdr(m, ODOM)), int(stamps[i]) + 500)
            mw.finish()  # type: ignore[no-untyped-call]
    return path, stamps, q


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_odometry_reference_topic(tmp_path: Path, kind: str) -> None:
    path, stamps, q = _odometry_log(tmp_path, kind)
    series = read_orientation_topic(path, "/odom")
    assert np.array_equal(series.t_ns, stamps)
    assert np.allclose(series.quat_wxyz, q, atol=1e-15, rtol=0)
    assert series.events == ()
    assert np.array_equal(read_orientation_topic(path, "/odom", time_source="log").t_ns, stamps + 500)


def test_damaged_reference_topic_keeps_its_events_ros1(tmp_path: Path) -> None:
    path, stamps, _q = _odometry_log(tmp_path, "ros1")
    bad, info = _damage_header_length(path, 2, tmp_path / "bad.bag")
    series = read_orientation_topic(bad, "/odom")
    lost = sum(info.connection_counts.values())
    kept = (stamps + 500 < info.start_time) | (stamps + 500 >= info.end_time)
    assert np.array_equal(series.t_ns, stamps[kept])
    assert len(series) == len(stamps) - lost
    (corrupt,) = series.events
    assert corrupt.kind == "corrupt"
    assert corrupt.data["count"] == lost
    # On the series' clock (header stamps: record time − 500 ns).
    assert (corrupt.t0_ns, corrupt.t1_ns) == (info.start_time - 500, info.end_time - 1 - 500)


def test_damaged_reference_topic_keeps_its_events_mcap(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path, stamps, _q = _odometry_log(tmp_path, "mcap")
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[3]
    data = bytearray(path.read_bytes())
    end = chunk.chunk_start_offset + chunk.chunk_length
    data[end - 100 : end - 92] = bytes(b ^ 0x5A for b in data[end - 100 : end - 92])
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    series = read_orientation_topic(bad, "/odom", time_source="log")
    (corrupt,) = series.events
    assert corrupt.kind == "corrupt"
    missing = np.setdiff1d(stamps + 500, series.t_ns)
    assert corrupt.data["count"] == missing.size > 0
    assert (corrupt.t0_ns, corrupt.t1_ns) == (missing.min(), missing.max())
    assert len(series) + corrupt.data["count"] == len(stamps)


def test_reference_topic_rows_missing_from_sqlite(tmp_path: Path) -> None:
    path, stamps, _q = _odometry_log(tmp_path, "sqlite3")
    (db,) = path.glob("*.db3")
    gone = _delete_rows(db, "/odom", 4)
    series = read_orientation_topic(path, "/odom")
    assert len(series) == len(stamps) - gone
    (short,) = series.events
    assert (short.kind, short.data["count"], short.data["listed"]) == ("truncated", gone, len(stamps))


def test_ros2_bag_without_definitions_reads_with_the_humble_store(tmp_path: Path) -> None:
    import sqlite3

    stream = _stream(n=200)
    folder = write_bag(tmp_path / "bag", stream)
    (db,) = folder.glob("*.db3")
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM message_definitions")
        # One payload off the fixed layout (CDR trailing padding): only a type store can decode it.
        con.execute(
            "UPDATE messages SET data = CAST(data || x'0000' AS BLOB) WHERE id = (SELECT MIN(id) + 7 FROM messages)"
        )
    got = imuprop.read(folder)
    assert got.meta["types"] == "ROS2_HUMBLE"
    assert got.meta["decoded_by_deserializer"] == 1
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b.tobytes()
    # With the definitions in place the same bag says so.
    assert imuprop.read(write_bag(tmp_path / "again", stream)).meta["types"] == "embedded"


def test_sqlite_payloads_off_the_layout_in_every_query_thread(tmp_path: Path) -> None:
    # Ranges are decoded in several threads; the deserializer they share is built once, from the
    # bag's own definitions, and every payload it decodes lands in its place.
    stream = _stream(n=3 * ros2._SQL_RANGE)
    folder = write_bag(tmp_path / "bag", stream)
    (db,) = folder.glob("*.db3")
    with contextlib.closing(sqlite3.connect(db)) as con:
        con.execute("UPDATE messages SET data = CAST(data || x'0000' AS BLOB) WHERE id % 997 = 0")
        con.commit()
        padded = con.execute("SELECT COUNT(*) FROM messages WHERE id % 997 = 0").fetchone()[0]
    got = imuprop.read(folder)
    assert padded > 40
    assert got.meta["decoded_by_deserializer"] == padded
    assert got.meta["types"] == "embedded"
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b.tobytes()


def test_ros2_odometry_without_definitions_reads_with_the_humble_store(tmp_path: Path) -> None:
    import sqlite3

    path, stamps, q = _odometry_log(tmp_path, "sqlite3")
    (db,) = path.glob("*.db3")
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*) FROM message_definitions").fetchone()[0] > 0
        con.execute("DELETE FROM message_definitions")
    series = read_orientation_topic(path, "/odom")
    assert np.array_equal(series.t_ns, stamps)
    assert np.allclose(series.quat_wxyz, q, atol=1e-15, rtol=0)


# --- options that do not apply to the format ---------------------------------------------


@pytest.mark.parametrize(("name", "kw"), [("log.bag", {}), ("bag", {"storage": "sqlite3"}), ("log.mcap", {})])
def test_gyro_unit_deg_s_converts_a_bag_and_says_so(tmp_path: Path, name: str, kw: BagOptions) -> None:
    from imuprop import quality as timing

    rng = np.random.default_rng(4)
    base = _stream(n=600)
    deg = base.replace(omega_b=rng.uniform(-300.0, 300.0, size=(600, 3)))  # deg/s numbers in a rad/s field
    path = write_bag(tmp_path / name, deg, **kw)
    as_is = imuprop.read(path)
    assert as_is.meta["gyro_unit"] == "rad/s"
    assert as_is.meta["gyro_unit_from"] == "convention"
    flagged = [e for e in timing.detect(as_is) if e.kind == "units"]
    assert flagged
    assert flagged[0].data["suspected"] == "deg/s"
    fixed = imuprop.read(path, gyro_unit="deg/s")
    assert np.array_equal(fixed.omega_b, deg.omega_b * (np.pi / 180.0))
    assert fixed.meta["gyro_unit"] == "deg/s"
    assert fixed.meta["gyro_unit_from"] == "option"
    (override,) = fixed.events
    assert override.kind == "units"
    assert "overriding the sensor_msgs/Imu convention of rad/s" in override.detail
    assert (override.t0_ns, override.t1_ns) == (int(fixed.t_ns[0]), int(fixed.t_ns[-1]))
    assert not [e for e in timing.detect(fixed) if e.kind == "units"]
    same = imuprop.read(path, gyro_unit="rad/s")
    assert same.omega_b.tobytes() == as_is.omega_b.tobytes()
    assert same.events == ()
    with pytest.raises(ConfigError, match="gyro_unit"):
        imuprop.read(path, gyro_unit="rpm")


@pytest.mark.parametrize(
    ("option", "flag"),
    [
        ({"time_col": "t"}, "time_col"),
        ({"gyro_cols": ("a", "b", "c")}, "gyro_cols"),
        ({"time_unit": "ms"}, "time_unit"),
        ({"delimiter": ";"}, "delimiter"),
    ],
)
def test_csv_options_on_a_bag_are_refused(tmp_path: Path, option: ReadKeywords, flag: str) -> None:
    from imuprop.readers import describe

    cases: tuple[tuple[str, BagOptions], ...] = (("log.bag", {}), ("bag", {"storage": "sqlite3"}), ("log.mcap", {}))
    for name, kw in cases:
        path = write_bag(tmp_path / f"{flag}-{name}", _stream(n=50), **kw)
        with pytest.raises(ConfigError, match=re.escape(flag)) as err:
            imuprop.read(path, **option)
        assert str(path) in str(err.value)
        with pytest.raises(ConfigError, match=re.escape(flag)):
            describe(path, **option)


def _csv(tmp_path: Path) -> Path:
    path = tmp_path / "log.csv"
    t = np.arange(100) * 0.005
    rows = "\n".join(f"{v:.3f},0.1,0.2,0.3" for v in t)
    path.write_text("time_s,gx_rad_s,gy_rad_s,gz_rad_s\n" + rows + "\n")
    return path


def test_bag_options_on_a_csv_are_refused(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli

    path = _csv(tmp_path)
    assert len(imuprop.read(path)) == 100  # the time-source default is not an option given
    assert len(imuprop.read(path, time_source=None)) == 100
    cases: tuple[tuple[ReadKeywords, str], ...] = (
        ({"topic": "/imu"}, "topic"),
        ({"time_source": "log"}, "time_source"),
    )
    for option, flag in cases:
        with pytest.raises(ConfigError, match=re.escape(flag)) as err:
            imuprop.read(path, **option)
        assert str(path) in str(err.value)
    with pytest.raises(ConfigError, match="topic, time_source: apply to bag, MCAP and ULog logs only"):
        imuprop.read(path, topic="/imu", time_source="header")
    out = tmp_path / "out.csv"
    ok = CliRunner().invoke(cli, ["integrate", str(path), "-o", str(out)])
    assert ok.exit_code == 0, ok.output
    refused = CliRunner().invoke(cli, ["integrate", str(path), "-o", str(tmp_path / "x.csv"), "--time-source", "log"])
    assert refused.exit_code == 1
    assert "--time-source: applies to bag, MCAP and ULog logs only" in refused.output
    assert "Traceback" not in refused.output
    info = CliRunner().invoke(cli, ["info", str(path), "--topic", "/imu"])
    assert info.exit_code == 1
    assert "--topic" in info.output
    bag = write_bag(tmp_path / "log.bag", _stream(n=50))
    refused = CliRunner().invoke(cli, ["info", str(bag), "--delimiter", ";"])
    assert refused.exit_code == 1
    assert "--delimiter: applies to CSV logs only" in refused.output


def test_ros1_damaged_message_in_an_uncompressed_chunk(tmp_path: Path) -> None:
    # Uncompressed chunks are located together in one pass: the damage must still be pinned to its chunk.
    path, stream = _bag(tmp_path, "none")
    infos = _ros1_chunks(path)
    data = bytearray(path.read_bytes())
    at = data.find(b"\x04\x00\x00\x00op=\x02", infos[2].pos + 100)
    data[at + 7] = 0x09  # the record's op is no longer "message"
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bytes(data))
    got = imuprop.read(bad)
    (corrupt,) = got.events
    assert corrupt.kind == "corrupt"
    assert corrupt.data["count"] == 1
    assert corrupt.data["byte"] == infos[2].pos
    assert len(got) == len(stream) - 1
    assert stream.alt_t_ns is not None
    assert got.alt_t_ns is not None
    missing = np.setdiff1d(stream.alt_t_ns, got.alt_t_ns)
    assert corrupt.data["log_t0_ns"] == missing[0]
    idx = np.searchsorted(stream.t_ns, got.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b[idx].tobytes()


@pytest.mark.parametrize(
    "damage",
    [
        "UPDATE messages SET timestamp = CAST(x'8e41' AS TEXT) WHERE id = 5",  # text that is not UTF-8
        "UPDATE messages SET timestamp = 12.5 WHERE id = 5",  # a real: no exact ns to read
        "UPDATE messages SET timestamp = x'0102' WHERE id = 5",
        "UPDATE topics SET name = CAST(x'2f8eff' AS TEXT)",
    ],
    ids=["timestamp", "real-timestamp", "blob-timestamp", "topic-name"],
)
@pytest.mark.parametrize("command", ["info", "integrate"])
def test_damaged_sqlite_text_is_one_line_error(tmp_path: Path, damage: str, command: str) -> None:
    import sqlite3

    from click.testing import CliRunner

    from imuprop.cli import cli

    folder = write_bag(tmp_path / "bag", _stream(n=300))
    (db,) = folder.glob("*.db3")
    with contextlib.closing(sqlite3.connect(db)) as con:
        con.execute(damage)
        con.commit()
    args = [command, str(folder)] + (["-o", str(tmp_path / "o.csv")] if command == "integrate" else [])
    result = CliRunner().invoke(cli, args)
    assert "Traceback" not in result.output
    assert not isinstance(result.exception, UnicodeDecodeError), result.exception
    # Refused in one line naming the bag: neither a traceback nor a stream with a wrong (zero) record time.
    assert result.exit_code == 1, result.output
    assert str(folder) in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_metadata_yaml_not_utf8_names_the_byte(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", _stream(n=50))
    meta = folder / "metadata.yaml"
    text = meta.read_bytes()
    at = text.index(b"storage_identifier")
    meta.write_bytes(text[:at] + b"\xff" + text[at:])
    with pytest.raises(InputError, match=r"expected UTF-8 text in metadata.yaml, found byte 0xff") as err:
        imuprop.read(folder)
    assert str(folder) in str(err.value)


def test_metadata_yaml_missing_key_is_named_where_it_is_needed(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", _stream(n=50))
    meta = folder / "metadata.yaml"
    lines = meta.read_text().splitlines(keepends=True)
    # Drop the bag-level starting_time (two-space indent) and its value line.
    k = lines.index("  starting_time:\n")
    meta.write_text("".join(lines[:k] + lines[k + 2 :]))
    from imuprop.readers import ReadOptions
    from imuprop.readers.container import describe

    # Neither reading nor describing an uncompressed sqlite3 bag needs the key: both go on.
    assert [t["count"] for t in describe(folder, ReadOptions())["topics"]] == [50]
    assert len(imuprop.read(folder)) == 50
    # A compressed bag is opened by rosbags, which needs it: the missing key is named.
    text = meta.read_text().replace("compression_mode: ''", "compression_mode: file")
    text = text.replace("compression_format: ''", "compression_format: zstd")
    assert "compression_mode: file" in text
    assert "compression_format: zstd" in text
    meta.write_text(text)
    with pytest.raises(InputError, match=r"expected the key 'starting_time' in metadata.yaml, found it missing"):
        describe(folder, ReadOptions())


@pytest.mark.parametrize("count", ["2a1", "[50]"])
def test_metadata_yaml_topic_count_not_an_integer_is_named(tmp_path: Path, count: str) -> None:
    """rosbags sums the topics' counts only when asked for its topics: the wrong type is named at opening."""
    from imuprop.readers import ReadOptions
    from imuprop.readers.container import describe

    folder = write_bag(tmp_path / "bag", _stream(n=50))
    meta = folder / "metadata.yaml"
    text = meta.read_text()
    assert text.count("  - message_count: 50\n") == 1  # the topic's, under topics_with_message_count
    meta.write_text(text.replace("  - message_count: 50\n", f"  - message_count: {count}\n"))
    pattern = r"expected an integer message_count for topic /imu/data in metadata.yaml, found "
    for attempt in (lambda: imuprop.read(folder), lambda: describe(folder, ReadOptions())):
        with pytest.raises(InputError, match=pattern) as err:
            attempt()
        assert str(err.value).startswith(f"{folder}: ")


def test_ros2_mcap_folder_cut_short_recovers_like_the_lone_file(tmp_path: Path) -> None:
    from imuprop.readers import ReadOptions
    from imuprop.readers.container import describe

    stream = _stream(n=12000)  # several of the storage's 1 MB chunks
    folder = write_bag(tmp_path / "bag", stream, storage="mcap")
    (mcap,) = folder.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])  # what a recorder killed mid-write leaves
    got = imuprop.read(folder)
    alone = imuprop.read(mcap)
    n = len(got)
    assert 0 < n < len(stream)
    assert n == len(alone)
    assert np.array_equal(got.t_ns, stream.t_ns[:n])
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()
    assert [e.kind for e in got.events if e.kind == "truncated"] == ["truncated"]
    desc = describe(folder, ReadOptions())
    assert desc["path"] == str(folder)
    assert [t["count"] for t in desc["topics"] if t["name"] == "/imu/data"] == [n]
    assert any(e["kind"] == "truncated" for e in desc["events"])
    # A recorder that crashed before writing metadata.yaml leaves the .mcap alone in its directory.
    (folder / "metadata.yaml").unlink()
    bare = imuprop.read(folder)
    assert np.array_equal(bare.t_ns, got.t_ns)
    assert [e.kind for e in bare.events if e.kind == "truncated"] == ["truncated"]


@pytest.mark.parametrize("name", ["log.bag", "log.mcap", "bag"])
def test_all_header_stamps_equal_suggests_the_record_time(tmp_path: Path, name: str) -> None:
    from dataclasses import replace

    from imuprop.errors import TimingError

    good = _stream(n=200)
    zero = replace(good, t_ns=np.zeros(200, np.int64))  # a driver that never sets the header
    path = write_bag(tmp_path / name, zero)
    with pytest.raises(TimingError, match=r"all 200 samples sharing one header stamp \(t_ns=0\).*time_source='log'"):
        imuprop.read(path)
    by_log = imuprop.read(path, time_source="log")
    assert good.alt_t_ns is not None
    assert np.array_equal(by_log.t_ns, good.alt_t_ns)


def _with_empty_imu_topic(src: Path, dst: Path) -> Path:
    """A copy of ROS 1 bag ``src`` with an extra sensor_msgs/Imu connection ``/imu`` that holds no message."""
    from rosbags.rosbag1 import Reader, Writer

    store = get_typestore(Stores.ROS1_NOETIC)
    with Reader(src) as reader, Writer(dst) as writer:
        writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
        out = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for conn, t, raw in reader.messages():
            writer.write(out[conn.id], t, raw)
    return dst


def test_an_empty_imu_topic_is_listed_but_not_chosen(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli

    stream = _stream(n=300)
    bag = _with_empty_imu_topic(write_bag(tmp_path / "one.bag", stream, topic="/other"), tmp_path / "two.bag")
    got = imuprop.read(bag)
    assert got.topic == "/other"
    assert np.array_equal(got.t_ns, stream.t_ns)
    result = CliRunner().invoke(cli, ["info", str(bag)])
    assert result.exit_code == 0, result.output
    listed = {line.split()[0]: line.split()[2] for line in result.output.splitlines() if line.startswith("  /")}
    assert listed == {"/imu": "0", "/other": "300"}
    assert "IMU /other" in result.output
    assert "IMU /imu " not in result.output
    with pytest.raises(InputError, match="found none readable"):
        imuprop.read(bag, topic="/imu")  # asked for by name, it is still read (and found empty)


def _active_bag(tmp_path: Path, stream: GyroStream, cut_in_chunk: bool) -> Path:
    """What a ROS 1 recorder that crashed leaves: header index_pos 0, no index section, maybe a partial chunk."""
    path = write_bag(tmp_path / "full.bag", stream, compression="none", chunk_bytes=32 * 1024)
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = bytes(8)
    chunks = [info.pos for info in _ros1_chunks(path)]
    end = chunks[-1] + (500 if cut_in_chunk else 0)
    active = tmp_path / "rec_2024.bag.active"
    active.write_bytes(bytes(data[:end]))
    return active


@pytest.mark.parametrize("cut_in_chunk", [False, True], ids=["between-chunks", "inside-a-chunk"])
def test_bag_active_is_read_as_an_unfinished_ros1_bag(tmp_path: Path, cut_in_chunk: bool) -> None:
    from imuprop.readers import find_reader

    stream = _stream(n=3000)
    active = _active_bag(tmp_path, stream, cut_in_chunk)
    assert find_reader(active).format == "ros1"
    got = imuprop.read(active)
    n = len(got)
    assert 0 < n < len(stream)
    assert np.array_equal(got.t_ns, stream.t_ns[:n])
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()
    (trunc,) = [e for e in got.events if e.kind == "truncated"]
    assert str(active) in trunc.detail
    assert "count" not in trunc.data  # nothing lists what the recorder had not written
    assert trunc.t0_ns == got.t_ns[-1]  # placed after the last message read


def test_metadata_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", _stream(n=50))
    meta = folder / "metadata.yaml"
    lines = meta.read_text().splitlines(keepends=True)
    k = next(i for i, line in enumerate(lines) if line.startswith("  storage_identifier:"))
    lines[k] = " " + lines[k]  # one space too many: breaks the block mapping
    meta.write_text("".join(lines))
    with pytest.raises(InputError) as err:
        imuprop.read(folder)
    message = str(err.value)
    assert message.startswith(f"{folder}: expected metadata.yaml in valid YAML, found a syntax error at line")
    assert f"line {k + 1}," in message
    assert "\n" not in message
    assert len(message) < 300


def _loosen(con: sqlite3.Connection) -> None:
    """Drop the NOT NULL and INTEGER constraints of the messages table (what a damaged file may hold)."""
    con.executescript(
        """
        CREATE TABLE m2(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp, data);
        INSERT INTO m2 SELECT id, topic_id, timestamp, data FROM messages;
        DROP TABLE messages; ALTER TABLE m2 RENAME TO messages;
        """
    )


def _edited_db3(tmp_path: Path, n: int, *sql: str, loosen: bool = False) -> tuple[Path, GyroStream]:
    stream = _stream(n=n)
    folder = write_bag(tmp_path / "bag", stream)
    (db,) = folder.glob("*.db3")
    with contextlib.closing(sqlite3.connect(db)) as con:
        if loosen:
            _loosen(con)
        for statement in sql:
            con.execute(statement)
        con.commit()
    return db, stream


@pytest.mark.parametrize(
    "ids",
    [
        "UPDATE messages SET id = 4611686018427387904 WHERE id = (SELECT MAX(id) FROM messages)",  # a huge hole
        "UPDATE messages SET id = id + 9223372036854770000",  # ids up to 2^63 - 1 - a few thousand
        "UPDATE messages SET id = -id",  # negative ids, in reverse order of the rows
    ],
    ids=["huge-gap", "near-int64-max", "negative"],
)
def test_sqlite_row_ids_anywhere_in_int64(tmp_path: Path, ids: str) -> None:
    # Ranges start at rows that exist, and end inside int64: holes and extreme ids cost nothing.
    db, stream = _edited_db3(tmp_path, 2000, ids)
    got = imuprop.read(db)
    assert len(got) == len(stream)
    order = np.argsort(-np.arange(len(stream))) if "-id" in ids else np.arange(len(stream))
    assert got.omega_b.tobytes() == stream.omega_b[order].tobytes()


def test_sqlite_rows_without_a_payload_are_refused_wherever_they_fall(tmp_path: Path) -> None:
    # A whole range of NULL payloads used to vanish without a word (group_concat passes over NULLs).
    n = ros2._SQL_RANGE + 3000
    db, _ = _edited_db3(tmp_path, n, f"UPDATE messages SET data = NULL WHERE id > {ros2._SQL_RANGE}", loosen=True)
    with pytest.raises(InputError, match=rf"found NULL in message row {ros2._SQL_RANGE + 1} of"):
        imuprop.read(db)
    db, _ = _edited_db3(tmp_path / "one", 3000, "UPDATE messages SET data = NULL WHERE id = 100", loosen=True)
    with pytest.raises(InputError, match=r"found NULL in message row 100 of"):
        imuprop.read(db)


def test_sqlite_null_and_comma_timestamps_do_not_shift_record_times(tmp_path: Path) -> None:
    # One NULL drops a value from the decimal list and '5,6' adds one: counting them is not enough.
    db, _ = _edited_db3(
        tmp_path,
        3000,
        "UPDATE messages SET timestamp = NULL WHERE id = 100",
        "UPDATE messages SET timestamp = '5,6' WHERE id = 200",
        loosen=True,
    )
    with pytest.raises(InputError, match=r"found a null timestamp in message row 100 of /imu/data"):
        imuprop.read(db)
    with pytest.raises(InputError, match=r"found a null timestamp in message row 100 of /imu/data"):
        imuprop.read(db, time_source="log")


def _bag_with_rows_in_its_wal(tmp_path: Path, *, metadata: bool) -> tuple[Path, Path, GyroStream]:
    """A bag whose recorder, in WAL mode, stopped before checkpointing: its last 1000 rows are in x.db3-wal."""
    import pickle
    import subprocess
    import sys

    stream = _stream(n=3000)
    folder = write_bag(tmp_path / "bag", stream)
    (db,) = folder.glob("*.db3")
    if not metadata:
        (folder / "metadata.yaml").unlink()
    with contextlib.closing(sqlite3.connect(db)) as con:
        con.execute("PRAGMA journal_mode=WAL")
        rows = con.execute("SELECT id, topic_id, timestamp, data FROM messages WHERE id > 2000").fetchall()
        con.execute("DELETE FROM messages WHERE id > 2000")
        con.commit()
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    saved = tmp_path / "rows.pkl"
    saved.write_bytes(pickle.dumps(rows))
    writer = (
        "import os, pickle, sqlite3, sys\n"
        "c = sqlite3.connect(sys.argv[1]); c.execute('PRAGMA wal_autocheckpoint=0')\n"
        "c.executemany('INSERT INTO messages VALUES (?,?,?,?)', pickle.load(open(sys.argv[2], 'rb'))); c.commit()\n"
        "os._exit(0)\n"  # dies without closing: no checkpoint
    )
    subprocess.run([sys.executable, "-c", writer, str(db), str(saved)], check=True)
    assert (folder / f"{db.name}-wal").stat().st_size > 0
    return folder, db, stream


@pytest.mark.parametrize("metadata", [False, True], ids=["crashed", "with-metadata"])
def test_sqlite_rows_still_in_the_write_ahead_log_are_read(tmp_path: Path, metadata: bool) -> None:
    folder, db, stream = _bag_with_rows_in_its_wal(tmp_path, metadata=metadata)
    for target in (folder, db):
        got = imuprop.read(target)
        assert np.array_equal(got.t_ns, stream.t_ns)
        assert got.omega_b.tobytes() == stream.omega_b.tobytes()


def test_metadata_listing_a_storage_file_twice_reads_it_once(tmp_path: Path) -> None:
    stream = _stream(n=500)
    folder = write_bag(tmp_path / "bag", stream)
    meta = folder / "metadata.yaml"
    (db,) = folder.glob("*.db3")
    text = meta.read_text()
    line = f"  - {db.name}\n"
    assert line in text
    meta.write_text(text.replace(line, line + line, 1))
    got = imuprop.read(folder)
    assert np.array_equal(got.t_ns, stream.t_ns)


def _edit_first_index(path: Path, out: Path, edit: Callable[[NDArray[np.uint32]], None]) -> Path:
    """``path`` with the entries (sec, nsec, offset) of its first index-data record changed by ``edit``."""
    import struct

    data = bytearray(path.read_bytes())
    pos = 13 + 4 + struct.unpack_from("<I", data, 13)[0]  # after the bag header's header
    pos += 4 + struct.unpack_from("<I", data, pos)[0]  # and its data
    while True:
        hlen = struct.unpack_from("<I", data, pos)[0]
        dlen = struct.unpack_from("<I", data, pos + 4 + hlen)[0]
        if b"op=\x04" in bytes(data[pos + 4 : pos + 4 + hlen]):
            start = pos + 8 + hlen
            entries = np.frombuffer(bytes(data[start : start + dlen]), "<u4").reshape(-1, 3).copy()
            edit(entries)
            data[start : start + dlen] = entries.tobytes()
            break
        pos += 8 + hlen + dlen
    out.write_bytes(bytes(data))
    return out


def test_ros1_index_entry_at_the_connection_record_is_not_a_second_copy(tmp_path: Path) -> None:
    # An entry may point at the connection record just before its message; one that leads to a
    # message another entry names is damage: the message it stood for is reported lost, none doubled.
    path, stream = _bag(tmp_path, "none", n=400)

    def at_connection(entries: NDArray[np.uint32]) -> None:
        entries[5, 2] = 0

    got = imuprop.read(_edit_first_index(path, tmp_path / "bad.bag", at_connection))
    assert np.array_equal(got.t_ns, np.delete(stream.t_ns, 5))
    assert got.omega_b.tobytes() == np.delete(stream.omega_b, 5, axis=0).tobytes()
    (event,) = got.events
    assert (event.kind, event.data["count"]) == ("corrupt", 1)


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_ros1_index_listing_a_record_twice_reads_the_chunk_itself(tmp_path: Path, compression: str) -> None:
    path, stream = _bag(tmp_path, compression, n=400)

    def doubled(entries: NDArray[np.uint32]) -> None:
        entries[11] = entries[10]

    bad = _edit_first_index(path, tmp_path / "doubled.bag", doubled)
    got = imuprop.read(bad)
    # Every message once, in order, as written: the index was not trusted for that chunk.
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b.tobytes()
    (event,) = got.events
    assert event.kind == "corrupt"
    assert "lists a message record twice" in event.detail


def test_rosbags_path_refuses_null_payloads_and_text_times(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Compressed and unusual sqlite3 bags are read through rosbags' connection, row by row.
    monkeypatch.setattr(ros2, "_sqlite_fast", lambda path: None)
    db, stream = _edited_db3(tmp_path, 300)
    assert imuprop.read(db).omega_b.tobytes() == stream.omega_b.tobytes()
    db, _ = _edited_db3(tmp_path / "null", 300, "UPDATE messages SET data = NULL WHERE id = 7", loosen=True)
    with pytest.raises(InputError, match=r"found no payload \(NULL\) in message 7 of"):
        imuprop.read(db)
    db, _ = _edited_db3(tmp_path / "text", 300, "UPDATE messages SET timestamp = 'x' WHERE id = 9", loosen=True)
    with pytest.raises(InputError, match=r"found a str record time 'x' in message 9 of"):
        imuprop.read(db)


def test_rosbags_path_refuses_rows_it_cannot_see_in_a_write_ahead_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # rosbags' reader (compressed or unusual bags) opens the database immutable: the log's rows would be lost.
    folder, _, _ = _bag_with_rows_in_its_wal(tmp_path, metadata=True)
    monkeypatch.setattr(ros2, "_sqlite_fast", lambda path: None)
    with pytest.raises(InputError, match=r"found bag\.db3-wal, which rosbags' reader .* does not read"):
        imuprop.read(folder)
