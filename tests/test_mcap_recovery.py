"""An MCAP file that ends inside a chunk: the complete messages of the part present are recovered.

Expected counts come from the mcap library (the chunk's message indexes and its
records, read from the intact file) and from the compression libraries' own
one-shot decoders run on the bytes left; never from the reader under test.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import synthetic_stream
from numpy.typing import NDArray

import imuprop
from imuprop.errors import InputError
from imuprop.model import Event, GyroStream
from imuprop.simulate.bag import ImuTopic, write_bag

T0 = 1_650_000_000_000_000_017
ONE_CHUNK = 1 << 24  # larger than any file written here: the writer flushes one chunk at the end


def _stream(n: int = 4000, seed: int = 5) -> GyroStream:
    return synthetic_stream(n, seed, t0_ns=T0, dt_ns=4_000_000, frame_id="imu")  # record times rise with the stamps


@dataclass
class Chunk:
    """A chunk of an intact file, as the mcap library reads it."""

    start: int  # first byte of the chunk record in the file
    length: int  # bytes of the whole record
    records_start: int  # first byte of its (compressed) records in the file
    compression: str
    uncompressed_size: int
    log_t0_ns: int
    #: where each message record ends in the uncompressed records, in file order
    message_ends: NDArray[np.int64]


def _chunks(path: Path) -> list[Chunk]:
    from mcap.records import Chunk as ChunkRecord
    from mcap.records import Message, MessageIndex
    from mcap.stream_reader import StreamReader, breakup_chunk

    stream = io.BytesIO(path.read_bytes())
    start = 8
    found: list[tuple[int, int, ChunkRecord, list[int]]] = []  # start, end, record, message offsets
    for record in StreamReader(stream, emit_chunks=True).records:
        if isinstance(record, ChunkRecord):
            found.append((start, stream.tell(), record, []))
        elif isinstance(record, MessageIndex):
            found[-1][3].extend(offset for _, offset in record.records)
        start = stream.tell()
    out = []
    for begin, end, record, offsets in found:
        sizes = [len(r.data) for r in breakup_chunk(record, validate_crc=True) if isinstance(r, Message)]
        assert len(sizes) == len(offsets)
        ends = np.sort(np.array(offsets, np.int64)) + 9 + 22 + np.array(sizes, np.int64)
        records_start = begin + 9 + 8 + 8 + 8 + 4 + 4 + len(record.compression.encode()) + 8
        out.append(
            Chunk(
                begin,
                end - begin,
                records_start,
                record.compression,
                record.uncompressed_size,
                record.message_start_time,
                ends,
            )
        )
    return out


def _one_chunk_file(tmp_path: Path, compression: str, n: int = 4000) -> tuple[Path, GyroStream, Chunk]:
    stream = _stream(n)
    path = tmp_path / f"{compression}.mcap"
    write_bag(path, [ImuTopic("/imu", stream)], compression=compression, chunk_bytes=ONE_CHUNK)
    (chunk,) = _chunks(path)
    assert chunk.compression == ("" if compression == "none" else compression)
    assert chunk.message_ends.size == n
    return path, stream, chunk


def _decodable(chunk: Chunk, present: bytes) -> int:
    """Bytes of the chunk's records the compression library's own decoder gives back from ``present``."""
    if chunk.compression == "":
        return len(present)
    if chunk.compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        return min(len(lz4.frame.LZ4FrameDecompressor().decompress(present)), chunk.uncompressed_size)
    import zstandard

    return min(len(zstandard.ZstdDecompressor().decompressobj().decompress(present)), chunk.uncompressed_size)


def _expected(data: bytes, chunk: Chunk, cut_at: int) -> int:
    """Messages whose record lies whole in what the decoder gives back of the chunk's bytes before ``cut_at``."""
    available = _decodable(chunk, data[chunk.records_start : cut_at])
    return int(np.count_nonzero(chunk.message_ends <= available))


def _truncated(events: tuple[Event, ...]) -> Event:
    (event,) = [e for e in events if e.kind == "truncated"]
    return event


def _assert_prefix(got: GyroStream, stream: GyroStream) -> int:
    n = len(got)
    assert np.array_equal(got.t_ns, stream.t_ns[:n])
    assert got.alt_t_ns is not None
    assert stream.alt_t_ns is not None
    assert np.array_equal(got.alt_t_ns, stream.alt_t_ns[:n])
    assert got.omega_b.tobytes() == stream.omega_b[:n].tobytes()
    return n


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9])
def test_cut_inside_the_only_chunk_keeps_its_intact_messages(tmp_path: Path, compression: str, fraction: float) -> None:
    path, stream, chunk = _one_chunk_file(tmp_path, compression)
    data = path.read_bytes()
    cut_at = chunk.start + int(fraction * chunk.length)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:cut_at])
    expected = _expected(data, chunk, cut_at)
    assert 0 < expected < len(stream)

    got = imuprop.read(cut)
    n = _assert_prefix(got, stream)
    assert n == expected
    event = _truncated(got.events)
    assert event.data["recovered"] == n
    assert (event.data["byte"], event.data["file_size"], event.data["chunk_start"]) == (cut_at, cut_at, chunk.start)
    assert str(cut) in event.detail
    assert f"cut at byte {cut_at} inside the chunk starting at byte {chunk.start}" in event.detail
    assert f"{n} message(s) were recovered" in event.detail
    assert "without a CRC check" in event.detail
    assert stream.alt_t_ns is not None
    # What is missing comes after the last message recovered: on the stream's clock, its end.
    assert event.data["log_t0_ns"] == stream.alt_t_ns[n - 1]
    assert event.t0_ns == event.t1_ns == got.t_ns[-1]


def test_the_more_is_left_the_more_is_recovered(tmp_path: Path) -> None:
    path, stream, chunk = _one_chunk_file(tmp_path, "zstd")
    data = path.read_bytes()
    counts = []
    for k, fraction in enumerate((0.25, 0.5, 0.75, 0.99)):
        cut = tmp_path / f"cut{k}.mcap"
        cut.write_bytes(data[: chunk.start + int(fraction * chunk.length)])
        got = imuprop.read(cut)
        counts.append(_assert_prefix(got, stream))
        assert _truncated(got.events).data["recovered"] == counts[-1]
    assert counts == sorted(counts)
    assert counts[0] > 0
    assert counts[-1] < len(stream)


def test_ros2_folder_without_metadata_cut_inside_its_only_chunk(tmp_path: Path) -> None:
    stream = _stream(1000)
    folder = write_bag(tmp_path / "bag", [ImuTopic("/imu/data", stream)], storage="mcap")
    (mcap_path,) = folder.glob("*.mcap")
    (chunk,) = _chunks(mcap_path)
    data = mcap_path.read_bytes()
    cut_at = chunk.start + chunk.length // 2
    mcap_path.write_bytes(data[:cut_at])
    (folder / "metadata.yaml").unlink()
    expected = _expected(data, chunk, cut_at)
    assert 0 < expected < len(stream)

    got = imuprop.read(folder)
    assert _assert_prefix(got, stream) == expected
    event = _truncated(got.events)
    assert event.data["recovered"] == expected
    assert str(mcap_path) in event.detail


def _multi_chunk_file(tmp_path: Path, compression: str) -> tuple[Path, GyroStream, list[Chunk]]:
    stream = _stream(3000)
    path = write_bag(tmp_path / "multi.mcap", [ImuTopic("/imu", stream)], compression=compression, chunk_bytes=65536)
    chunks = _chunks(path)
    assert len(chunks) >= 4
    return path, stream, chunks


def _before(stream: GyroStream, chunk: Chunk) -> int:
    """Messages of the chunks before ``chunk`` (record times rise through the file)."""
    assert stream.alt_t_ns is not None
    return int(np.count_nonzero(stream.alt_t_ns < chunk.log_t0_ns))


@pytest.mark.parametrize("into_header", [3, 9 + 20, 9 + 32 + 1])
def test_cut_inside_a_chunk_header(tmp_path: Path, into_header: int) -> None:
    # Inside the opcode's length, the fixed fields, the compression name ("lz4").
    path, stream, chunks = _multi_chunk_file(tmp_path, "lz4")
    last = chunks[-1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: last.start + into_header])
    got = imuprop.read(cut)
    assert _assert_prefix(got, stream) == _before(stream, last)
    event = _truncated(got.events)
    assert event.data["recovered"] == 0
    assert event.data["chunk_start"] == last.start
    assert "ends inside the chunk's header" in event.detail
    assert str(cut) in event.detail


@pytest.mark.parametrize("into_header", [3, 9 + 20, 9 + 32 + 4])
def test_cut_inside_the_header_of_the_only_chunk_is_an_input_error(tmp_path: Path, into_header: int) -> None:
    # Schema and channel records live inside the chunk: nothing is readable.
    path, _stream_written, chunk = _one_chunk_file(tmp_path, "zstd", n=200)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: chunk.start + into_header])
    with pytest.raises(InputError) as err:
        imuprop.read(cut)
    message = str(err.value)
    assert message.startswith(f"{cut}: expected MCAP channels, found none readable")
    assert "ends inside the chunk's header" in message


def _renamed(data: bytes, chunk: Chunk, name: bytes) -> bytes:
    """``data`` with the compression name of ``chunk`` (three bytes, "lz4") replaced by ``name`` (as long)."""
    at = chunk.start + 9 + 32
    assert data[at - 4 : at + 3] == b"\x03\x00\x00\x00lz4"
    assert len(name) == 3
    return data[:at] + name + data[at + 3 :]


@pytest.mark.parametrize(("name", "why"), [(b"lzq", "compression 'lzq' is not one"), (b"\xff\xfez", "is not text")])
def test_a_cut_chunk_of_unknown_compression_is_reported_not_guessed(tmp_path: Path, name: bytes, why: str) -> None:
    path, stream, chunks = _multi_chunk_file(tmp_path, "lz4")
    last = chunks[-1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(_renamed(path.read_bytes(), last, name)[: last.start + last.length // 2])
    got = imuprop.read(cut)
    assert _assert_prefix(got, stream) == _before(stream, last)
    event = _truncated(got.events)
    assert event.data["recovered"] == 0
    assert why in event.detail
    assert "none of its messages could be recovered" in event.detail

    path, _written, chunk = _one_chunk_file(tmp_path, "lz4", n=1000)
    only = tmp_path / "only.mcap"
    only.write_bytes(_renamed(path.read_bytes(), chunk, name)[: chunk.start + chunk.length // 2])
    with pytest.raises(InputError) as err:
        imuprop.read(only)
    assert str(err.value).startswith(f"{only}: ")
    assert why in str(err.value)


@pytest.mark.parametrize("into_record", [0, 5])
def test_garbage_after_a_valid_prefix_of_an_uncompressed_chunk(tmp_path: Path, into_record: int) -> None:
    # Garbage from a record boundary, or from inside the next record's length field.
    path, stream, chunk = _one_chunk_file(tmp_path, "none")
    data = path.read_bytes()
    k = 1500
    at = chunk.records_start + int(chunk.message_ends[k - 1]) + into_record
    garbage = np.random.default_rng(11).integers(0, 256, 20_000, dtype=np.uint8).tobytes()
    assert at + len(garbage) < chunk.start + chunk.length  # still inside the chunk
    cut = tmp_path / "garbage.mcap"
    cut.write_bytes(data[:at] + garbage)
    got = imuprop.read(cut)
    assert _assert_prefix(got, stream) == k
    assert _truncated(got.events).data["recovered"] == k


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_garbage_after_a_valid_prefix_of_a_compressed_chunk(tmp_path: Path, compression: str, seed: int) -> None:
    path, stream, chunk = _one_chunk_file(tmp_path, compression)
    data = path.read_bytes()
    at = chunk.records_start + (chunk.start + chunk.length - chunk.records_start) // 2
    garbage = np.random.default_rng(seed).integers(0, 256, 5_000, dtype=np.uint8).tobytes()
    cut = tmp_path / "garbage.mcap"
    cut.write_bytes(data[:at] + garbage)
    got = imuprop.read(cut)
    n = _assert_prefix(got, stream)
    assert _truncated(got.events).data["recovered"] == n
    # The decoder stops where the garbage begins: no more than the clean cut gives back.
    assert 0 < n <= _expected(data, chunk, at)


def test_zero_bytes_where_the_rest_of_the_chunk_should_be(tmp_path: Path) -> None:
    # A file system that extended the file but never wrote the data leaves zeros.
    path, stream, chunk = _one_chunk_file(tmp_path, "none")
    data = path.read_bytes()
    k = 700
    at = chunk.records_start + int(chunk.message_ends[k - 1])
    cut = tmp_path / "zeros.mcap"
    cut.write_bytes(data[:at] + bytes(chunk.start + chunk.length - at - 1))
    got = imuprop.read(cut)
    assert _assert_prefix(got, stream) == k
    assert _truncated(got.events).data["recovered"] == k


def test_cut_inside_a_record_that_is_not_a_chunk(tmp_path: Path) -> None:
    path, stream, chunks = _multi_chunk_file(tmp_path, "zstd")
    second = chunks[1]
    cut = tmp_path / "cut.mcap"
    # Just past the first chunk: inside the first of its message index records.
    cut.write_bytes(path.read_bytes()[: chunks[0].start + chunks[0].length + 12])
    got = imuprop.read(cut)
    assert _assert_prefix(got, stream) == _before(stream, second)
    event = _truncated(got.events)
    assert "recovered" not in event.data
    assert "cut short or damaged at byte" in event.detail


def test_a_damaged_whole_chunk_without_a_summary_is_skipped_with_an_event(tmp_path: Path) -> None:
    path, stream, chunks = _multi_chunk_file(tmp_path, "zstd")
    bad = chunks[1]
    data = bytearray(path.read_bytes())
    for k in range(8):
        data[bad.start + bad.length - 200 + k] ^= 0x5A
    last = chunks[-1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bytes(data[: last.start + last.length // 2]))
    got = imuprop.read(cut)
    (corrupt,) = [e for e in got.events if e.kind == "corrupt"]
    assert f"chunk at byte {bad.start} is damaged" in corrupt.detail
    assert stream.alt_t_ns is not None
    lost = (stream.alt_t_ns >= bad.log_t0_ns) & (stream.alt_t_ns < chunks[2].log_t0_ns)
    kept = np.flatnonzero(~lost)[: len(got)]
    assert np.array_equal(got.t_ns, stream.t_ns[kept])
    assert got.omega_b.tobytes() == stream.omega_b[kept].tobytes()
    # Every whole chunk but the damaged one is read, and what could be recovered of the cut last one.
    assert _truncated(got.events).data["recovered"] == len(got) - (_before(stream, last) - int(lost.sum()))
