"""The MCAP writer from arrays holds the messages mcap's own ``Writer`` holds, read back by mcap's reader."""

from __future__ import annotations

import heapq
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imuprop.writers import mcapfile
from imuprop.writers import ros as ros_writer
from imuprop.writers.mcapfile import McapFile
from imuprop.writers.ros import Batch, in_time_order


def random_messages(seed: int, n: int, channels: int) -> list[tuple[int, int, bytes]]:
    """(log time, channel index, data): times with ties and steps back, data of 0 to 300 bytes."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(-3, 10, n)) + 1_700_000_000_000_000_000
    sizes = rng.choice([0, 1, 12, 52, 300], n)
    return [(int(t[i]), int(rng.integers(channels)), rng.bytes(int(sizes[i]))) for i in range(n)]


def read_back(path: Path) -> tuple[Any, list[tuple[str, int, int, int, bytes]], list[tuple[str, int, bytes]]]:
    """The summary, the messages in file order and those in log-time order (through the indexes), CRCs checked."""
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        stored = [(c.topic, m.sequence, m.log_time, m.publish_time, bytes(m.data)) for _, c, m in
                  reader.iter_messages(log_time_order=False)]  # fmt: skip
        timed = [(c.topic, m.log_time, bytes(m.data)) for _, c, m in reader.iter_messages(log_time_order=True)]
    return summary, stored, timed


def write_both(tmp_path: Path, messages: list[tuple[int, int, bytes]], channels: int, batch: int) -> tuple[Path, Path]:
    """The messages by mcap's ``Writer`` and by :class:`McapFile`, fed ``batch`` messages at a time."""
    from mcap.writer import CompressionType, Writer

    theirs, ours = tmp_path / "theirs.mcap", tmp_path / "ours.mcap"
    with theirs.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD, chunk_size=mcapfile.CHUNK_BYTES)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("pkg/msg/T", "ros2msg", b"float64 x")
        ids = [writer.register_channel(f"/topic{k}", "cdr", schema) for k in range(channels)]
        counts = [0] * channels
        for t, k, data in messages:
            writer.add_message(ids[k], t, data, t, sequence=counts[k])
            counts[k] += 1
        writer.finish()  # type: ignore[no-untyped-call]
    with ours.open("wb") as fh:
        out = McapFile(fh, profile="ros2", library="test")
        schema = out.schema("pkg/msg/T", "ros2msg", b"float64 x")
        ids_arr = np.array([out.channel(f"/topic{k}", "cdr", schema) for k in range(channels)])
        for a in range(0, len(messages), batch):
            b = Batch.of(messages[a : a + batch])
            out.messages(ids_arr[b.topic], b.t_ns, b.data, b.bounds)
        out.finish()
    return theirs, ours


@pytest.mark.parametrize(("chunk_bytes", "batch"), [(1 << 20, 5000), (2000, 7), (2000, 1), (64, 333)])
def test_messages_statistics_and_indexes_as_mcaps_own_writer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, chunk_bytes: int, batch: int
) -> None:
    # One chunk; chunks of a few messages fed a few at a time, or one at a time; a chunk per message.
    monkeypatch.setattr(mcapfile, "CHUNK_BYTES", chunk_bytes)
    messages = random_messages(1, 3000, 4)
    theirs, ours = write_both(tmp_path, messages, 4, batch)
    summary_t, stored_t, timed_t = read_back(theirs)
    summary_o, stored_o, timed_o = read_back(ours)
    assert ours.read_bytes() == theirs.read_bytes()
    assert stored_o == stored_t  # every field of every message, in the order written
    assert timed_o == timed_t  # the same order through the chunk and message indexes
    assert summary_o.statistics == summary_t.statistics
    assert [(c.message_start_time, c.message_end_time, c.uncompressed_size) for c in summary_o.chunk_indexes] == [
        (c.message_start_time, c.message_end_time, c.uncompressed_size) for c in summary_t.chunk_indexes
    ]
    assert len(summary_o.chunk_indexes) > (1 if chunk_bytes < 1 << 20 else 0)
    assert {k: (c.topic, c.message_encoding) for k, c in summary_o.channels.items()} == {
        k: (c.topic, c.message_encoding) for k, c in summary_t.channels.items()
    }


def test_a_time_window_is_read_through_the_indexes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mcap.reader import make_reader

    monkeypatch.setattr(mcapfile, "CHUNK_BYTES", 4096)
    messages = random_messages(2, 4000, 3)
    _, ours = write_both(tmp_path, messages, 3, 999)
    times = sorted(t for t, _, _ in messages)
    lo, hi = times[1000], times[2500]
    with ours.open("rb") as fh:
        got = sorted(
            (m.log_time, bytes(m.data)) for _, _, m in make_reader(fh).iter_messages(starting_at=lo, ending_before=hi)
        )
    assert got == sorted((t, d) for t, _, d in messages if lo <= t < hi)


def test_an_empty_file_is_read_back_empty(tmp_path: Path) -> None:
    _, ours = write_both(tmp_path, [], 2, 10)
    summary, stored, _ = read_back(ours)
    assert stored == []
    assert summary.statistics.message_count == 0
    assert summary.statistics.channel_count == 2


@pytest.mark.parametrize("batch", [ros_writer.BATCH_MESSAGES, 7, 1])
def test_in_time_order_is_heapq_merge_of_the_recorded_and_the_results(
    monkeypatch: pytest.MonkeyPatch, batch: int
) -> None:
    # Recorded messages out of time order and at the results' times; results of three topics tied in time.
    monkeypatch.setattr(ros_writer, "BATCH_MESSAGES", batch)
    rng = np.random.default_rng(4)
    recorded = [(t, 0, d) for t, _, d in random_messages(5, 400, 1)]
    t0 = recorded[0][0]
    streams = []
    for k in range(1, 4):
        t = np.sort(t0 + rng.integers(-20, 2500, 300))
        streams.append([(int(v), k, rng.bytes(int(rng.integers(0, 60)))) for v in t])
    results = Batch.joined([Batch.of(s) for s in streams])
    got = [m for b in in_time_order(iter(recorded), results) for m in b.messages()]
    assert got == list(heapq.merge(recorded, *streams, key=lambda m: m[0]))
    assert [m for b in in_time_order(iter([]), results) for m in b.messages()] == list(
        heapq.merge(*streams, key=lambda m: m[0])
    )
