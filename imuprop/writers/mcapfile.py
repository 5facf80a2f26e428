"""An MCAP file written from arrays of messages: each chunk's message records and indexes built at once.

mcap's own ``Writer`` builds every message record, and its index entry, in
Python: about 13 µs a message where it was measured, 40 s for the three topics
of a 10⁶-sample result (``benchmarks/bench_e2e.py`` times both side by side).
Here a batch of messages becomes its records in a few array operations and a
compiled loop (:func:`imuprop.kernels.records.interleave`); everything else is
the library's own records. The file is the one its ``Writer`` writes, byte for
byte (a test holds them equal): zstd chunks closed once their records pass
:data:`CHUNK_BYTES`, the schemas and channels registered before a message in
the chunk that holds it, a message index per channel after each chunk in the
order of the channels' first messages, the summary (schemas, channels,
statistics, chunk indexes, the empty attachment and metadata indexes, their
offsets) with its CRC. Sequence numbers count each channel's messages from 0;
the publish time is the log time. Chunks are compressed on up to
:data:`COMPRESS_THREADS` threads.
"""

from __future__ import annotations

import struct
import zlib
from contextlib import closing
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from imuprop import ordered

#: Chunks compressed at once at most, each on its own thread; no more than :func:`imuprop.ordered.threads`.
COMPRESS_THREADS = 2
#: Bytes of message records a chunk holds: it is closed after the message that takes it past this (as mcap's
#: ``Writer`` does with its default).
CHUNK_BYTES = 1 << 20

_MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_OP, _MESSAGE_INDEX_OP = 0x05, 0x07
#: A message record before its data: opcode, length, channel id, sequence, log time, publish time.
_HEAD = np.dtype(
    [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"), ("log", "<u8"), ("publish", "<u8")]
)
_CONTENT = _HEAD.itemsize - 9  # the record's length counts what follows the opcode and the length itself


class McapFile:
    """An MCAP file written to a binary stream: :meth:`schema`, :meth:`channel`, :meth:`messages`, :meth:`finish`."""

    def __init__(self, fh: IO[bytes], *, profile: str, library: str) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.records import Header

        self._fh = fh
        self._builder = RecordBuilder()
        self._schemas: list[Any] = []
        self._channels: list[Any] = []
        self._chunk_indexes: list[Any] = []
        self._counts: dict[int, int] = {}  # messages per channel
        # The channels in the order of their first message, as the statistics list them.
        self._seen: dict[int, None] = {}
        self._span: tuple[int, int] | None = None  # the first and last log time written
        #: Messages not yet in a chunk: channels, log times, records, each record's size and the bytes before it.
        self._pending: list[tuple[NDArray[np.uint16], NDArray[np.uint64], NDArray[np.uint8], NDArray[np.int64],
                                  NDArray[np.int64]]] = []  # fmt: skip
        self._lead = b""  # schema and channel records for the chunk of the next message
        self._pending_bytes = 0
        fh.write(_MAGIC)
        Header(profile=profile, library=library).write(self._builder)
        self._flush()

    def _flush(self) -> None:
        self._fh.write(self._builder.end())  # type: ignore[no-untyped-call]

    def schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id (from 1)."""
        from mcap.records import Schema

        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        schema.write(self._builder)
        self._lead += self._builder.end()  # type: ignore[no-untyped-call]
        return int(schema.id)

    def channel(self, topic: str, encoding: str, schema_id: int) -> int:
        """Register a channel; returns its id (from 1)."""
        from mcap.records import Channel

        channel = Channel(
            id=len(self._channels) + 1, topic=topic, message_encoding=encoding, metadata={}, schema_id=schema_id
        )
        self._channels.append(channel)
        self._counts[channel.id] = 0
        channel.write(self._builder)
        self._lead += self._builder.end()  # type: ignore[no-untyped-call]
        return int(channel.id)

    def messages(self, channel: NDArray[Any], log_ns: NDArray[np.int64], data: NDArray[np.uint8],
                 bounds: NDArray[np.int64]) -> None:  # fmt: skip
        """Append messages in the order given: message i is on ``channel[i]`` at ``log_ns[i]`` (ns, ≥ 0).

        Its data is ``data[bounds[i, 0]:bounds[i, 1]]`` (``bounds`` ``(n, 2)``). Chunks
        are written as they fill; the rest waits for more messages or :meth:`finish`.
        """
        if log_ns.size == 0:
            return
        channel = np.asarray(channel, dtype=np.uint16)
        sequence = np.empty(channel.size, dtype=np.uint64)
        for c in _by_first(channel):
            where = np.flatnonzero(channel == c)
            sequence[where] = self._counts[c] + np.arange(where.size, dtype=np.uint64)
            self._seen.setdefault(c, None)
            self._counts[c] += where.size
        log = log_ns.astype(np.uint64)
        first, last = int(log.min()), int(log.max())
        self._span = (first, last) if self._span is None else (min(self._span[0], first), max(self._span[1], last))
        records = _records(channel, sequence, log, data, bounds)
        sizes = _HEAD.itemsize + (bounds[:, 1] - bounds[:, 0])
        lead = np.zeros(channel.size, dtype=np.int64)
        if self._lead:
            records = np.concatenate([np.frombuffer(self._lead, dtype=np.uint8), records])
            sizes[0] += len(self._lead)
            lead[0], self._lead = len(self._lead), b""
        self._pending.append((channel, log, records, sizes, lead))
        self._pending_bytes += records.size
        if self._pending_bytes > CHUNK_BYTES:
            self._chunks(final=False)

    def _chunks(self, *, final: bool) -> None:
        """Write the pending messages as whole chunks; keep a last one not yet full unless ``final``."""
        channel, log, records, sizes, lead = (np.concatenate([p[k] for p in self._pending]) for k in range(5))
        ends = np.cumsum(sizes)
        start, base = 0, 0
        chunks = []
        while start < ends.size:
            stop = int(np.searchsorted(ends, base + CHUNK_BYTES, side="right")) + 1  # with the one crossing it
            if stop > ends.size:
                if not final:
                    break
                stop = ends.size
            offsets = ends[start:stop] - sizes[start:stop] + lead[start:stop] - base
            chunks.append((channel[start:stop], log[start:stop], records[base : int(ends[stop - 1])], offsets))
            start, base = stop, int(ends[stop - 1])
        packed = ordered.in_order(
            _packed, [c[2] for c in chunks], min(COMPRESS_THREADS, ordered.threads()), "imuprop-mcap"
        )
        with closing(packed):
            for (c, t, _, offsets), (raw_size, crc, data) in zip(chunks, packed, strict=True):
                self._chunk(c, t, offsets, raw_size=raw_size, crc=crc, data=data)
        rest = (channel[start:], log[start:], records[base:], sizes[start:], lead[start:])
        self._pending = [rest] if start < ends.size else []
        self._pending_bytes = records.size - base

    def _chunk(self, channel: NDArray[np.uint16], log: NDArray[np.uint64], offsets: NDArray[np.int64], *,
               raw_size: int, crc: int, data: bytes) -> None:  # fmt: skip
        """One chunk (its records ``data`` compressed; ``offsets``: each record's start in them), then its indexes."""
        from mcap.records import Chunk, ChunkIndex

        start_t, end_t = int(log.min()), int(log.max())
        chunk = Chunk(
            compression="zstd",
            data=data,
            message_start_time=start_t,
            message_end_time=end_t,
            uncompressed_crc=crc,
            uncompressed_size=raw_size,
        )
        chunk_start = self._fh.tell()
        chunk.write(self._builder)
        chunk_length = self._builder.count
        self._flush()
        index_start = self._fh.tell()
        index_offsets: dict[int, int] = {}
        pieces = []
        at = index_start
        for c in _by_first(channel):
            where = np.flatnonzero(channel == c)
            pairs = np.empty((where.size, 2), dtype="<u8")
            pairs[:, 0], pairs[:, 1] = log[where], offsets[where]
            body = pairs.tobytes()
            piece = struct.pack("<BQHI", _MESSAGE_INDEX_OP, 2 + 4 + len(body), c, len(body)) + body
            index_offsets[c] = at
            at += len(piece)
            pieces.append(piece)
        self._fh.write(b"".join(pieces))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start_t,
                message_end_time=end_t,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=index_offsets,
                message_index_length=at - index_start,
                compression="zstd",
                compressed_size=len(data),
                uncompressed_size=raw_size,
            )
        )

    def finish(self) -> None:
        """Write the last chunk, the data end, the summary (schemas, channels, statistics, chunk indexes), footer."""
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import DataEnd, Footer, Statistics, SummaryOffset

        if self._pending:
            self._chunks(final=True)
        DataEnd(data_section_crc=0).write(self._builder)
        self._flush()
        summary_start = self._fh.tell()
        summary = RecordBuilder()
        offsets = []
        span = self._span or (0, 0)
        stats = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts={c: self._counts[c] for c in self._seen},
            chunk_count=len(self._chunk_indexes),
            message_count=sum(self._counts.values()),
            message_end_time=span[1],
            message_start_time=span[0],
            metadata_count=0,
            schema_count=len(self._schemas),
        )
        groups: tuple[tuple[int, list[Any]], ...] = (
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, []),  # none, as mcap's Writer says of a file without attachments
            (Opcode.METADATA_INDEX, []),
        )
        for opcode, items in groups:
            group_start = summary.count
            for item in items:
                item.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=summary.count - group_start,
                )
            )
        offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()  # type: ignore[no-untyped-call]
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start), zlib.crc32(data))
        self._fh.write(data)
        Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc).write(self._builder)
        self._flush()
        self._fh.write(_MAGIC)


def _by_first(channel: NDArray[np.uint16]) -> list[int]:
    """The channels of a chunk's messages in the order of their first message (mcap's order of the indexes)."""
    ids, first = np.unique(channel, return_index=True)
    return [int(c) for c in ids[np.argsort(first)]]


def _packed(records: NDArray[np.uint8]) -> tuple[int, int, bytes]:
    """A chunk's records: their size, CRC-32 and zstd frame (on a thread of their own: both release the GIL)."""
    import zstandard

    view = records.data
    return records.size, zlib.crc32(view), zstandard.compress(view)


def _records(channel: NDArray[np.uint16], sequence: NDArray[np.uint64], log: NDArray[np.uint64],
             data: NDArray[np.uint8], bounds: NDArray[np.int64]) -> NDArray[np.uint8]:  # fmt: skip
    """The message records of n messages, one after another, as bytes (``bounds`` as :meth:`McapFile.messages`)."""
    from imuprop.kernels.records import interleave

    lengths = bounds[:, 1] - bounds[:, 0]
    heads = np.empty(channel.size, dtype=_HEAD)
    heads["op"], heads["length"], heads["channel"] = _MESSAGE_OP, _CONTENT + lengths, channel
    heads["sequence"], heads["log"], heads["publish"] = sequence, log, log
    out = np.empty(channel.size * _HEAD.itemsize + int(lengths.sum()), dtype=np.uint8)
    interleave(heads.view(np.uint8), _HEAD.itemsize, data, np.ascontiguousarray(bounds, dtype=np.int64), out)
    return out


__all__ = ["CHUNK_BYTES", "COMPRESS_THREADS", "McapFile"]
