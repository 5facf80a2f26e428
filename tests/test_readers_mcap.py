"""Standalone MCAP reader: both ROS profiles, written with the mcap library, checked against rosbags."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import TypedDict

import numpy as np
import pytest
from conftest import BagOptions, as_imu_message, synthetic_stream
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore

import imuprop
from imuprop.errors import InputError
from imuprop.model import GyroStream, OrientationSeries
from imuprop.readers import read_orientation_topic
from imuprop.simulate.bag import FillerTopic, ImuTopic, write_bag

T0 = 1_650_000_000_000_000_017
IMU = "sensor_msgs/msg/Imu"
ROS1 = get_typestore(Stores.ROS1_NOETIC)
ROS2 = get_typestore(Stores.ROS2_HUMBLE)


def _stream(n: int = 500, seed: int = 3) -> GyroStream:
    return synthetic_stream(n, seed, t0_ns=T0, dt_ns=4_000_000, frame_id="imu", delay_jitter_ns=300)


class McapView(TypedDict):
    """A channel's sensor_msgs/Imu fields as rosbags decodes them, one row per message."""

    t_ns: NDArray[np.int64]
    log_ns: NDArray[np.int64]
    omega: NDArray[np.float64]
    accel: NDArray[np.float64]
    frames: list[str]


def mcap_view(path: Path, topic: str) -> McapView:
    """Independent decoding: the mcap library's reader and rosbags' deserializer, message by message."""
    from mcap.reader import make_reader

    rows = []
    with path.open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(topics=[topic], log_time_order=False):
            if channel.message_encoding == "ros1":
                m = as_imu_message(ROS1.deserialize_ros1(message.data, IMU))
            else:
                m = as_imu_message(ROS2.deserialize_cdr(message.data, IMU))
            assert schema is not None
            rows.append((m, message.log_time))
    return {
        "t_ns": np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m, _ in rows], np.int64),
        "log_ns": np.array([t for _, t in rows], np.int64),
        "omega": np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m, _ in rows]),
        "accel": np.array(
            [[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m, _ in rows]
        ),
        "frames": [m.header.frame_id for m, _ in rows],
    }


CASES: dict[str, BagOptions] = {
    "ros2-zstd": {"profile": "ros2", "compression": "zstd"},
    "ros2-lz4": {"profile": "ros2", "compression": "lz4"},
    "ros2-none-big-endian": {"profile": "ros2", "compression": "none", "big_endian": True},
    "ros1-zstd": {"profile": "ros1", "compression": "zstd"},
    "ros1-none": {"profile": "ros1", "compression": "none"},
}


@pytest.mark.parametrize("case", CASES)
def test_round_trip_equals_the_deserializer(tmp_path: Path, case: str) -> None:
    stream = _stream()
    frames = ["f" * (i % 9) for i in range(len(stream))]
    path = write_bag(
        tmp_path / "log.mcap",
        [ImuTopic("/imu", stream, None, frames)],
        filler=FillerTopic(payload_bytes=3000, every=5),
        chunk_bytes=32 * 1024,
        **CASES[case],
    )
    got = imuprop.read(path)
    ref = mcap_view(path, "/imu")
    assert np.array_equal(got.t_ns, ref["t_ns"])
    assert got.alt_t_ns is not None
    assert np.array_equal(got.alt_t_ns, ref["log_ns"])
    assert got.omega_b.tobytes() == ref["omega"].tobytes()
    assert got.accel is not None
    assert got.accel.tobytes() == ref["accel"].tobytes()
    assert [got.meta["frame_ids"][i] for i in range(len(got.meta["frame_ids"]))] == sorted(
        set(frames), key=frames.index
    )
    assert np.array_equal(got.t_ns, stream.t_ns)
    assert got.format == "mcap"
    assert got.meta["profile"] == CASES[case]["profile"]
    assert got.meta["encoding"] == ("ros1" if CASES[case]["profile"] == "ros1" else "cdr")
    assert got.meta["decoded_by_deserializer"] == 0
    assert got.events == ()


def test_reference_from_orientation_and_time_source(tmp_path: Path) -> None:
    stream = _stream()
    q = np.random.default_rng(9).normal(size=(len(stream), 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    path = write_bag(tmp_path / "log.mcap", stream, truth=OrientationSeries(stream.t_ns, q, "truth"))
    got = imuprop.read(path, time_source="log")
    assert stream.alt_t_ns is not None
    assert np.array_equal(got.t_ns, stream.alt_t_ns)
    assert got.reference is not None
    assert np.array_equal(got.reference.t_ns, stream.alt_t_ns)
    assert np.allclose(got.reference.quat_wxyz, q, atol=1e-15, rtol=0)
    series = read_orientation_topic(path, "/imu/data")
    assert np.array_equal(series.t_ns, stream.t_ns)


def test_several_imu_channels_are_listed(tmp_path: Path) -> None:
    a, b = _stream(n=100, seed=1), _stream(n=50, seed=2)
    path = write_bag(tmp_path / "log.mcap", [ImuTopic("/left", a), ImuTopic("/right", b)])
    with pytest.raises(InputError, match="topic=NAME") as err:
        imuprop.read(path)
    assert "/left (100 messages, 250.0 Hz)" in str(err.value)
    assert "/right (50 messages, 250.0 Hz)" in str(err.value)
    assert imuprop.read(path, topic="/right").omega_b.tobytes() == b.omega_b.tobytes()


def _foreign_mcap(path: Path, encoding: str) -> Path:
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema("sensor_msgs/msg/Imu", "jsonschema", b"{}")
        cid = w.register_channel("/imu", encoding, sid)
        for i in range(5):
            w.add_message(cid, T0 + i, b'{"x": 1}', T0 + i)
        w.finish()  # type: ignore[no-untyped-call]
    return path


def test_an_undecodable_message_encoding_is_named(tmp_path: Path) -> None:
    path = _foreign_mcap(tmp_path / "json.mcap", "json")
    with pytest.raises(InputError, match="'json'") as err:
        imuprop.read(path)
    assert str(path) in str(err.value)


def _written(tmp_path: Path, compression: str = "none", n: int = 4000) -> tuple[Path, GyroStream]:
    stream = _stream(n=n)
    return write_bag(tmp_path / "log.mcap", stream, compression=compression, chunk_bytes=32 * 1024), stream


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_cut_short_keeps_every_intact_chunk(tmp_path: Path, compression: str) -> None:
    path, stream = _written(tmp_path, compression)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    got = imuprop.read(cut)
    truncated = [e for e in got.events if e.kind == "truncated"]
    assert len(truncated) == 1
    assert str(cut) in truncated[0].detail
    n = len(got)
    assert 0 < n < len(stream)
    assert np.array_equal(got.t_ns, stream.t_ns[:n])
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()


def _top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, offset, length) of each record outside chunks, from the MCAP framing."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        out.append((op, pos, length))
        pos += 9 + length
    return out


@pytest.mark.parametrize(("compression", "profile"), [("none", "ros2"), ("zstd", "ros2"), ("none", "ros1")])
def test_cut_inside_a_message_index_is_a_truncation(tmp_path: Path, compression: str, profile: str) -> None:
    stream = _stream(n=4000)
    path = write_bag(tmp_path / "log.mcap", stream, compression=compression, profile=profile, chunk_bytes=32 * 1024)
    data = path.read_bytes()
    _op, start, length = next(r for r in _top_level_records(data) if r[0] == 0x07)  # the first message index
    for cut_at in (start + 3, start + 9 + 2, start + 9 + 4 + 3, start + 9 + length - 5):
        cut = tmp_path / f"cut{cut_at}.mcap"
        cut.write_bytes(data[:cut_at])
        got = imuprop.read(cut)
        (truncated,) = [e for e in got.events if e.kind == "truncated"]
        assert str(cut) in truncated.detail
        assert "(error:" not in truncated.detail  # struct's bare class name says nothing
        # The chunk before the index is whole: its messages are the stream's first ones.
        n = len(got)
        assert 0 < n < len(stream)
        assert np.array_equal(got.t_ns, stream.t_ns[:n])


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_flipped_bytes_in_a_chunk_skip_that_chunk_with_an_event(tmp_path: Path, compression: str) -> None:
    path, stream = _written(tmp_path, compression)
    chunks = _chunk_offsets(path)
    start, length = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    # Flip bytes in the chunk's records, well past its header.
    for k in range(8):
        data[start + length - 200 + k] ^= 0x5A
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    got = imuprop.read(bad)
    corrupt = [e for e in got.events if e.kind == "corrupt"]
    assert len(corrupt) == 1
    assert f"byte {start}" in corrupt[0].detail
    assert 0 < len(got) < len(stream)
    idx = np.searchsorted(stream.t_ns, got.t_ns)
    assert np.array_equal(stream.t_ns[idx], got.t_ns)
    assert got.omega_b.tobytes() == stream.omega_b[idx].tobytes()
    assert stream.alt_t_ns is not None
    assert got.alt_t_ns is not None
    missing = np.setdiff1d(stream.alt_t_ns, got.alt_t_ns)
    # The message index outside the chunk still says how many of the topic's messages it held, and when.
    assert len(got) + corrupt[0].data["count"] == len(stream)
    assert (corrupt[0].data["log_t0_ns"], corrupt[0].data["log_t1_ns"]) == (missing.min(), missing.max())
    # On the stream's clock (header stamps) the interval lies inside the hole it left.
    k = int(np.searchsorted(got.t_ns, corrupt[0].t0_ns))
    assert got.t_ns[k - 1] < corrupt[0].t0_ns <= corrupt[0].t1_ns < got.t_ns[k]
    by_log = next(e for e in imuprop.read(bad, time_source="log").events if e.kind == "corrupt")
    assert (by_log.t0_ns, by_log.t1_ns) == (missing.min(), missing.max())


def test_not_an_mcap_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"PK\x03\x04 a zip, say")
    with pytest.raises(InputError, match="MCAP magic") as err:
        imuprop.read(bad)
    assert str(bad) in str(err.value)
    bad.write_bytes(b"\x89MCAP0\r\n" + struct.pack("<BQ", 1, 10**12))
    with pytest.raises(InputError) as err:
        imuprop.read(bad)
    assert str(bad) in str(err.value)


def test_realdata_mcap_alone_equals_the_ros1_bag(realdata: Path) -> None:
    mcap_path = realdata / "ros2-imu_tools" / "phidgets_imu_upside_down_mcap" / "phidgets_imu_upside_down_mcap.mcap"
    got = imuprop.read(mcap_path)
    ref = mcap_view(mcap_path, "/imu/data_raw")
    assert len(got) == 13964
    assert np.array_equal(got.t_ns, ref["t_ns"])
    assert got.omega_b.tobytes() == ref["omega"].tobytes()
    bag = imuprop.read(realdata / "ros1-imu_tools" / "phidgets_imu_upside_down.bag")
    assert np.array_equal(got.t_ns, bag.t_ns)
    assert got.omega_b.tobytes() == bag.omega_b.tobytes()
    assert got.reference is None
