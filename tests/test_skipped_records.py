"""Nothing vanishes: records on undefined connections and channels, and zero-filled tails, each get an event.

For the stream read, samples + skipped = the records the file holds; the zero
tails are 64 MiB, as a crashed recorder on a preallocating filesystem leaves
(``benchmarks/bench_readers.py`` times them against the clean file).
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from conftest import synthetic_stream
from test_eventdata import check_typed

import imuprop
from imuprop.model import Event
from imuprop.simulate.bag import ImuTopic, write_bag

N = 400
ZERO_TAIL = 64 << 20


def two_topics(path: Path, **options: object) -> Path:
    topics = [
        ImuTopic("/imu/a", synthetic_stream(N, 1, t0_ns=10**18, dt_ns=5_000_000, frame_id="a")),
        ImuTopic("/imu/b", synthetic_stream(N, 2, t0_ns=10**18 + 1000, dt_ns=5_000_000, frame_id="b")),
    ]
    return write_bag(path, topics, **options)  # type: ignore[arg-type]


def data_end(mcap: bytes) -> int:
    """Where an MCAP file's data-end record starts: just before the summary its footer points to."""
    summary_start = struct.unpack_from("<Q", mcap, len(mcap) - 8 - 20)[0]
    assert mcap[summary_start - 13] == 0x0F
    return int(summary_start) - 13


def skipped(events: tuple[Event, ...] | list[Event]) -> list[Event]:
    check_typed(events)
    return [e for e in events if e.kind == "skipped"]


def test_ros1_records_on_an_undefined_connection_are_counted(tmp_path: Path) -> None:
    path = two_topics(tmp_path / "two.bag")
    raw = bytearray(path.read_bytes())
    # Renumber the connection records of /imu/b (op=7, in the chunk and in the index section) only:
    # its messages and index entries then name a connection that nothing defines.
    conn_b = b"conn=\x01\x00\x00\x00"
    patched = 0
    at = raw.find(conn_b)
    while at >= 0:
        head = raw[max(0, at - 40) : at + 60]
        if b"op=\x07" in head and b"/imu/b" in head:
            raw[at + 5 : at + 9] = struct.pack("<I", 99)
            patched += 1
        at = raw.find(conn_b, at + 1)
    assert patched == 2
    path.write_bytes(bytes(raw))
    stream = imuprop.read(path, topic="/imu/a")
    (event,) = skipped(stream.events)
    assert event.data["count"] == N
    assert event.data["ids"] == {"1": N}
    assert "connection id(s) 1, which no connection record defines" in event.detail
    assert stream.t_ns.size + event.data["count"] == 2 * N  # every record of the file accounted for


def test_mcap_messages_on_an_undefined_channel_are_counted(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap.writer import Writer

    source = two_topics(tmp_path / "two.mcap")
    path = tmp_path / "orphans.mcap"
    with source.open("rb") as fin, path.open("wb") as fout:
        reader = make_reader(fin)
        writer = Writer(fout, chunk_size=1 << 14)
        writer.start(profile="ros2", library="test")
        summary = reader.get_summary()
        assert summary is not None
        (schema,) = summary.schemas.values()
        sid = writer.register_schema(schema.name, schema.encoding, schema.data)
        cid = writer.register_channel("/imu/a", "cdr", sid)
        for _, channel, message in reader.iter_messages():
            target = cid if channel.topic == "/imu/a" else 99  # channel 99 is never registered
            writer.add_message(target, message.log_time, message.data, message.publish_time)
        writer.finish()  # type: ignore[no-untyped-call]
    stream = imuprop.read(path)
    (event,) = skipped(stream.events)
    assert event.data == {**event.data, "count": N, "ids": {"99": N}}
    assert stream.t_ns.size + event.data["count"] == 2 * N
    # Without its summary the file is walked; the orphans are still counted.
    data = path.read_bytes()
    cut = tmp_path / "walked.mcap"
    cut.write_bytes(data[: data_end(data)])  # up to the data-end record
    walked = imuprop.read(cut)
    (event,) = skipped(walked.events)
    assert event.data["count"] == N
    assert walked.t_ns.size + event.data["count"] == 2 * N


@pytest.mark.parametrize("suffix", [".mcap", ".bag"])
def test_a_zero_filled_tail_of_64_mib_is_one_event_and_loses_nothing(tmp_path: Path, suffix: str) -> None:
    clean = write_bag(
        tmp_path / f"clean{suffix}",
        [ImuTopic("/imu", synthetic_stream(N, 3, t0_ns=10**18, dt_ns=5_000_000, frame_id="i"))],
    )
    data = clean.read_bytes()
    if suffix == ".mcap":
        body = bytearray(data[: data_end(data)])  # the recorder died before the data-end record and the summary
    else:
        index_pos = struct.unpack_from("<Q", data, data.index(b"index_pos=") + 10)[0]
        body = bytearray(data[:index_pos])  # ... before the index section, the header not yet updated
        at = body.index(b"index_pos=") + 10
        body[at : at + 8] = bytes(8)
    crashed = tmp_path / f"crashed{suffix}"
    with crashed.open("wb") as fh:
        fh.write(body)
        fh.truncate(len(body) + ZERO_TAIL)  # sparse zeros, as a preallocating filesystem leaves them
    stream = imuprop.read(crashed)
    expected = imuprop.read(clean)
    assert stream.t_ns.tolist() == expected.t_ns.tolist()
    check_typed(stream.events)
    (zeros,) = [e for e in stream.events if "zero_bytes" in e.data]
    assert zeros.kind == "truncated"
    assert zeros.data["zero_bytes"] == ZERO_TAIL
    assert zeros.data["byte"] == len(body)
    assert zeros.t0_ns == int(expected.t_ns[-1])  # placed at the last sample read
