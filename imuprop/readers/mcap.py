"""Standalone MCAP files of either ROS profile (``ros2msg``/``cdr`` and ``ros1msg``/``ros1``).

The mcap library reads the summary (schemas, channels, chunk indexes,
statistics). Each chunk holding the chosen channel is read once, its CRC
checked, decompressed, and its messages located from the chunk's message
index and cut out with numpy. A file without a summary (cut short) or
without indexes is walked record by record instead; what cannot be read is
reported as a ``truncated`` or ``corrupt`` event. ROS 2 bags with MCAP storage
use the same machinery (see :mod:`imuprop.readers.ros2`).
"""

from __future__ import annotations

import dataclasses
import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
from numpy.typing import NDArray

try:  # zlib-ng sums CRC-32 (the same polynomial) six times as fast as zlib
    from zlib_ng.zlib_ng import crc32
except ImportError:  # pragma: no cover - a platform without its wheels
    from zlib import crc32

from imuprop.errors import InputError
from imuprop.model import Event
from imuprop.progress import Progress
from imuprop.readers.assemble import ORIENTATION_TYPES
from imuprop.readers.batches import GROUP_BYTES, LOCATE_GROUP, RawBatch
from imuprop.readers.container import Container, TopicInfo, by_topic, join_spans
from imuprop.readers.definitions import Deserializer
from imuprop.readers.events import damage_event, undefined_event
from imuprop.readers.imu_codec import IMU_TYPES, gather_rows
from imuprop.readers.storage import decompress, decompress_prefix, release_pages, zero_run_end, zero_span_event

_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MSGINDEX = 0x03, 0x04, 0x05, 0x06, 0x07
_MAGIC = b"\x89MCAP0\r\n"
#: message encodings this reader decodes, and the payload layout each one means.
ENCODINGS = {"cdr": "cdr", "ros1": "ros1"}


@dataclass
class Channel:
    """An MCAP channel with its schema."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: str


@dataclass
class McapIndex:
    """What the summary (or a walk through the file) says about an MCAP file."""

    path: Path
    data: Any
    channels: dict[int, Channel]
    chunks: list[Any]  # mcap.records.ChunkIndex
    counts: dict[int, int]
    events: list[Event] = field(default_factory=list)
    # Messages found by walking the file: channel → [(log_ns, payload)]
    walked: dict[int, list[tuple[int, bytes]]] | None = None
    profile: str = ""
    #: ``counts`` come from the summary's statistics record (else from what was read).
    counted: bool = False

    @cached_property
    def whole(self) -> _U8:
        """The file as one ``uint8`` buffer (a view of the mapping)."""
        return np.frombuffer(self.data, np.uint8)


def _msgtype(ch: Channel) -> str:
    from rosbags.typesys.msg import normalize_msgtype

    return normalize_msgtype(ch.schema_name) if ch.schema_name else "?"


def _channel(ch: Any, schemas: dict[int, Any]) -> Channel:
    schema = schemas.get(ch.schema_id)
    return Channel(
        ch.id,
        ch.topic,
        ch.message_encoding,
        schema.name if schema else "",
        schema.encoding if schema else "",
        bytes(schema.data).decode("utf-8", "replace") if schema else "",
    )


def open_index(path: Path) -> McapIndex:
    """Open an MCAP file: summary when present, else a walk through its records.

    Raises:
        InputError: not an MCAP file, or nothing readable in it.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    read_errors = (McapError, EOFError, ValueError, KeyError, OSError, UnicodeDecodeError, AssertionError, struct.error)

    try:
        f = path.open("rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot open the MCAP file: {exc.strerror}") from None
    with f:
        head = f.read(8)
        if head != _MAGIC:
            raise InputError(f"{path}: expected an MCAP file starting with the MCAP magic, found {head[:8]!r}")
        data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        f.seek(0)
        summary = None
        problem = ""
        try:
            reader = make_reader(f)
            profile = reader.get_header().profile
            summary = reader.get_summary()
        except read_errors as exc:
            problem = f"{type(exc).__name__}: {exc}"
            profile = ""
    if summary is not None and summary.chunk_indexes:
        channels = {cid: _channel(ch, summary.schemas) for cid, ch in summary.channels.items()}
        counts = dict(summary.statistics.channel_message_counts) if summary.statistics else {}
        # A summary listing one chunk twice would have its messages read twice.
        unique = {c.chunk_start_offset: c for c in summary.chunk_indexes}
        chunks = sorted(unique.values(), key=lambda c: c.chunk_start_offset)
        index = McapIndex(path, data, channels, chunks, counts, profile=profile, counted=summary.statistics is not None)
        if len(unique) < len(summary.chunk_indexes):
            extra = len(summary.chunk_indexes) - len(unique)
            index.events.append(
                damage_event(
                    "corrupt",
                    f"{path}: the summary lists {extra} chunk(s) more than once; each chunk was read once",
                    None,
                    byte=0,
                    count=0,
                )
            )
        ids = {cid for c in chunks for cid in c.message_index_offsets} | set(counts)
        lost = {cid: counts.get(cid) for cid in ids - set(channels)}
        if (event := undefined_event(str(path), "channel", lost)) is not None:
            index.events.append(event)
        return index
    return _walk(path, data, problem, profile)


def _walk(path: Path, data: Any, problem: str, profile: str) -> McapIndex:
    """Read every record in order; stop at the first damaged one with an event.

    Whole chunks are expanded, their CRC checked and their records read; a
    damaged chunk is skipped with a ``corrupt`` event. When the file ends inside
    a chunk (a recorder killed mid-write), the complete records of the part
    present are kept (see :func:`_cut_chunk`) and a ``truncated`` event says
    how many messages were recovered and what is missing.
    """
    from mcap.exceptions import McapError
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader

    # struct.error: a record cut inside its fixed-size fields (e.g. a message index).
    read_errors = (McapError, EOFError, ValueError, KeyError, OSError, UnicodeDecodeError, AssertionError, struct.error)

    found = _Found()
    events: list[Event] = []
    stream = _RecordStream(data)
    complete = False
    start = len(_MAGIC)  # where the record being read begins

    try:
        for record in StreamReader(cast("IO[bytes]", stream), skip_magic=False, emit_chunks=True).records:
            if isinstance(record, Chunk):
                try:
                    found.take(_chunk_content(record))
                except ValueError as exc:
                    t0, t1 = record.message_start_time, record.message_end_time
                    events.append(
                        damage_event(
                            "corrupt",
                            f"{path}: chunk at byte {start} is damaged ({exc}); "
                            f"its messages (record times {t0}..{t1} ns) were skipped",
                            t0,
                            t1,
                            byte=start,
                        )
                    )
            elif isinstance(record, DataEnd | Footer):
                complete = True
                break
            else:
                found.take([record])
            start = stream.tell()
            stream.last_ns = found.last_t or None
    except read_errors as exc:
        count = sum(len(v) for v in found.walked.values())
        at = _failing_record(data, start)
        if at >= len(data) and stream.zeros and stream.zeros[-1][1] >= len(data):
            pass  # the file ends in zeros: their event below says so
        elif _ends_inside_chunk(data, at):
            cut = _cut_chunk(data, at)
            found.take(cut.records)
            events.append(_cut_chunk_event(path, len(data), at, cut, before=count, last_ns=found.last_t or None))
        else:
            why = "a record cut short" if isinstance(exc, struct.error) else type(exc).__name__
            events.append(
                damage_event(
                    "truncated",
                    f"{path} is cut short or damaged at byte {stream.tell()} of {len(data)} "
                    f"({why}: {exc}); the {count} message(s) before it were read, the rest is missing",
                    found.last_t or None,
                    byte=stream.tell(),
                    file_size=len(data),
                )
            )
    events += [zero_span_event(path, a, b, len(data), last_ns) for a, b, last_ns in stream.zeros]
    if not complete and not events:
        events.append(
            damage_event("truncated", f"{path} has no summary and no end record ({problem})", found.last_t or None)
        )
    channels = {cid: _channel(ch, found.schemas) for cid, ch in found.channels.items()}
    if not channels:
        detail = "; ".join(e.detail for e in events) or problem or "no channel records"
        raise InputError(f"{path}: expected MCAP channels, found none readable ({detail})")
    counts = {cid: len(v) for cid, v in found.walked.items()}
    events += found.orphans(path)
    return McapIndex(path, data, channels, [], counts, events, found.walked, profile)


#: Message types whose payloads a walk keeps: what the readers decode.
_DECODED_TYPES = IMU_TYPES | ORIENTATION_TYPES


@dataclass
class _Found:
    """What a walk through an MCAP file has read so far."""

    schemas: dict[int, Any] = field(default_factory=dict)  # id → mcap.records.Schema
    channels: dict[int, Any] = field(default_factory=dict)  # id → mcap.records.Channel
    #: channel id → [(log_ns, payload)], in file order
    walked: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    #: the latest record time (ns) of the messages read, 0 before any
    last_t: int = 0
    #: channel id → whether its payloads are kept (see :meth:`_decoded`)
    keep: dict[int, bool] = field(default_factory=dict)

    def _decoded(self, channel_id: int) -> bool:
        """Whether messages of the channel may be decoded (an IMU or orientation type, or not yet known)."""
        keep = self.keep.get(channel_id)
        if keep is None:
            ch = self.channels.get(channel_id)
            if ch is None:
                return True
            keep = self.keep[channel_id] = _msgtype(_channel(ch, self.schemas)) in _DECODED_TYPES
        return keep

    def orphans(self, path: Path) -> list[Event]:
        """The ``skipped`` event of the messages read on channels no Channel record defines (none: ``[]``)."""
        lost: dict[int, int | None] = {cid: len(v) for cid, v in self.walked.items() if cid not in self.channels}
        first = min((v[0][0] for cid, v in self.walked.items() if cid in lost and v), default=None)
        event = undefined_event(str(path), "channel", lost, first)
        return [] if event is None else [event]

    def take(self, records: Any) -> None:
        """Keep the Schema, Channel and Message records among ``records`` (mcap.records objects)."""
        from mcap.records import Channel as ChannelRecord
        from mcap.records import Message, Schema

        for r in records:
            if isinstance(r, Schema):
                self.schemas[r.id] = r
            elif isinstance(r, ChannelRecord):
                self.channels[r.id] = r
            elif isinstance(r, Message):
                # Payloads no reader decodes (images, point clouds) are counted and timed, not kept.
                payload = bytes(r.data) if self._decoded(r.channel_id) else b""
                self.walked.setdefault(r.channel_id, []).append((r.log_time, payload))
                self.last_t = max(self.last_t, r.log_time)


#: Opcodes of the records the mcap library's stream reader reads; it passes over any other unseen.
_READ_OPS = range(0x01, 0x10)


@dataclass
class _CutChunk:
    """What could be read of a chunk the file ends inside."""

    #: The complete Schema, Channel and Message records of the part present, in order.
    records: list[Any]
    #: The chunk header's first and last message record times (ns), ``None`` when the header is cut.
    log_t0_ns: int | None = None
    log_t1_ns: int | None = None
    #: Why nothing was recovered, when that is known before the records are read ("" otherwise).
    why_none: str = ""

    @property
    def messages(self) -> int:
        """How many Message records were recovered."""
        from mcap.records import Message

        return sum(isinstance(r, Message) for r in self.records)


class _RecordStream:
    """The file mapping read as a stream by mcap's stream reader, without copying it whole.

    A run of zeros where a record should begin (opcode 0 is no record: only a
    crashed recorder's preallocated tail, or damage, puts zeros there) is
    crossed at memory speed rather than nine bytes a record, and kept in
    :attr:`zeros` as ``(start, stop, last record time before it)``. Pages read
    are let go behind the reader.
    """

    def __init__(self, data: Any) -> None:
        self._data = data
        self._pos = 0
        self._released = 0
        self.last_ns: int | None = None
        self.zeros: list[tuple[int, int, int | None]] = []

    def tell(self) -> int:
        """The position in the file."""
        return self._pos

    def read(self, size: int = -1) -> bytes:
        """The next ``size`` bytes (fewer at the end); an opcode read at a run of zeros skips the run."""
        data, pos = self._data, self._pos
        if size == 1 and data[pos : pos + 9] == _EMPTY_RECORD:
            end = zero_run_end(data, pos)
            self.zeros.append((pos, end, self.last_ns))
            pos = end
        stop = len(data) if size < 0 else min(pos + size, len(data))
        out = bytes(data[pos:stop])
        self._pos = stop
        if stop - self._released > _RELEASE_BYTES:
            release_pages(data, self._released, stop - _MAX_HELD)
            self._released = max(self._released, stop - _MAX_HELD)
        return out


#: A top-level MCAP record of opcode 0 and length 0: zeros, never a record.
_EMPTY_RECORD = bytes(9)
#: How far the stream reads past the pages it lets go, and how often it lets them go.
_RELEASE_BYTES = 64 << 20
_MAX_HELD = 16 << 20


def _failing_record(data: Any, start: int) -> int:
    """Where the record the stream reader failed on begins.

    That is ``start`` (the end of the last record it returned) unless records
    it passes over unseen (opcodes it does not know) or runs of zeros lie in
    between.
    """
    pos, size = start, len(data)
    while pos + 9 <= size and data[pos] not in _READ_OPS:
        if data[pos : pos + 9] == _EMPTY_RECORD:
            pos = zero_run_end(data, pos)
            continue
        end = pos + 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
        if end > size:
            break
        pos = end
    return pos


def _ends_inside_chunk(data: Any, pos: int) -> bool:
    """Whether a chunk record begins at byte ``pos`` and the file ends before its last byte."""
    size = len(data)
    if pos >= size or data[pos] != _OP_CHUNK:
        return False
    return pos + 9 > size or pos + 9 + int.from_bytes(data[pos + 1 : pos + 9], "little") > size


def _chunk_content(chunk: Any) -> list[Any]:
    """The Schema, Channel and Message records of a whole chunk, its CRC checked.

    Raises:
        ValueError: unknown compression, damaged compressed data, a CRC
            mismatch, or a record cut short or running past the chunk's end.
    """
    out = bytes(decompress(chunk.compression, chunk.data, chunk.uncompressed_size))
    if chunk.uncompressed_crc and crc32(out) != chunk.uncompressed_crc:
        raise ValueError("CRC mismatch")
    records, end = _inner_records(out)
    if end != len(out):
        raise ValueError(f"the record at byte {end} of its {len(out)} bytes runs past its end")
    return records


def _cut_chunk(data: Any, start: int) -> _CutChunk:
    """The complete records at the head of a chunk that the file ends inside.

    Reads the chunk's header from the file (``data``, the mapping; ``start``
    the chunk's first byte), takes the bytes of its records that are present
    and, when they are compressed, expands as much of them as the decoder can;
    then keeps every record that lies whole inside that prefix. No CRC can be
    checked: it covers the whole chunk.
    """
    size = len(data)
    head = start + 9
    fixed = head + 32  # after the two times, the uncompressed size, the CRC and the compression name's length
    if fixed > size:
        return _CutChunk([], why_none="the file ends inside the chunk's header")
    t0 = int.from_bytes(data[head : head + 8], "little")
    t1 = int.from_bytes(data[head + 8 : head + 16], "little")
    usize = int.from_bytes(data[head + 16 : head + 24], "little")
    name_end = fixed + int.from_bytes(data[head + 28 : fixed], "little")
    if name_end + 8 > size:
        return _CutChunk([], t0, t1, "the file ends inside the chunk's header")
    try:
        compression = data[fixed:name_end].decode()
    except UnicodeDecodeError:
        return _CutChunk([], t0, t1, f"its compression name {data[fixed:name_end]!r} is not text")
    body = name_end + 8
    raw = data[body : min(body + int.from_bytes(data[name_end:body], "little"), size)]
    try:
        prefix = bytes(decompress_prefix(compression, raw, len(raw) if compression in ("", "none") else usize))
    except ValueError:
        return _CutChunk([], t0, t1, f"its compression {compression!r} is not one this reader expands")
    records, _ = _inner_records(prefix)
    return _CutChunk(records, t0, t1)


class _Fields:
    """The little-endian fields of one record's body, read in order."""

    def __init__(self, body: bytes) -> None:
        self.body = body
        self.pos = 0

    def take(self, n: int) -> bytes:
        """The next ``n`` bytes.

        Raises:
            ValueError: fewer than ``n`` are left.
        """
        if self.pos + n > len(self.body):
            raise ValueError("a field runs past the end of its record")
        self.pos += n
        return self.body[self.pos - n : self.pos]

    def uint(self, n: int) -> int:
        """The next ``n``-byte unsigned integer."""
        return int.from_bytes(self.take(n), "little")

    def text(self) -> str:
        """The next string (u32 byte length, then UTF-8)."""
        return self.take(self.uint(4)).decode()


#: The only records a chunk holds (MCAP specification): Schema, Channel and Message. A walk through a
#: chunk stops at anything else, so filler cannot make it step through millions of empty records.
_CHUNK_OPS = frozenset({_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE})


def _inner_record(op: int, body: bytes) -> Any:
    """A Schema, Channel or Message record from its body; ``None`` for other opcodes.

    Raises:
        ValueError: a field runs past the body, or a string is not UTF-8.
    """
    from mcap.records import Channel as ChannelRecord
    from mcap.records import Message, Schema

    f = _Fields(body)
    if op == _OP_SCHEMA:
        return Schema(id=f.uint(2), name=f.text(), encoding=f.text(), data=f.take(f.uint(4)))
    if op == _OP_CHANNEL:
        cid, sid, topic, encoding = f.uint(2), f.uint(2), f.text(), f.text()
        meta = _Fields(f.take(f.uint(4)))
        metadata = {}
        while meta.pos < len(meta.body):
            key = meta.text()
            metadata[key] = meta.text()
        return ChannelRecord(id=cid, schema_id=sid, topic=topic, message_encoding=encoding, metadata=metadata)
    if op == _OP_MESSAGE:
        cid, seq, log_ns, publish_ns = f.uint(2), f.uint(4), f.uint(8), f.uint(8)
        return Message(channel_id=cid, sequence=seq, log_time=log_ns, publish_time=publish_ns, data=body[22:])
    return None


def _record_spans(buf: bytes) -> Iterator[tuple[int, int, int]]:
    """``(opcode, start, end)`` of each record of a chunk's records section, in order.

    Stops at the first record not whole in ``buf`` or of an opcode a chunk
    cannot hold (past it is not a chunk's records: zeros a crash left, filler).
    """
    pos, size = 0, len(buf)
    while pos + 9 <= size and buf[pos] in _CHUNK_OPS:
        nxt = pos + 9 + int.from_bytes(buf[pos + 1 : pos + 9], "little")
        if nxt > size:
            return
        yield buf[pos], pos, nxt
        pos = nxt


def _inner_records(buf: bytes) -> tuple[list[Any], int]:
    """The records of a chunk's (expanded) records section, up to the first one not whole in ``buf``.

    Returns:
        The Schema, Channel and Message records (:func:`_record_spans`), and the
        byte of ``buf`` where reading stopped (``len(buf)`` when every record was whole).
    """
    records: list[Any] = []
    pos = 0
    for op, start, end in _record_spans(buf):
        try:
            records.append(_inner_record(op, buf[start + 9 : end]))
        except ValueError:
            break
        pos = end
    return records, pos


def _cut_chunk_event(path: Path, size: int, start: int, cut: _CutChunk, *, before: int, last_ns: int | None) -> Event:
    """The ``truncated`` event of a file of ``size`` bytes ending inside the chunk at byte ``start``.

    Args:
        path: the file.
        size: its length in bytes, where it is cut.
        start: the chunk's first byte.
        cut: what was recovered of the chunk.
        before: messages read before the chunk.
        last_ns: the latest record time read, the chunk's recovered messages included (``None``: none).
    """
    n = cut.messages
    if cut.why_none:
        what = f"{cut.why_none}, so none of its messages could be recovered"
    else:
        what = f"{n} message(s) were recovered from its intact part without a CRC check (the CRC spans the whole chunk)"
    span = "" if cut.log_t1_ns is None else f" (record times up to {cut.log_t1_ns} ns)"
    detail = (
        f"{path} is cut at byte {size} inside the chunk starting at byte {start}: {what}; the rest of the chunk{span} "
        f"is missing; the {before} message(s) before the chunk were read"
    )
    lost_from = last_ns if n or cut.log_t0_ns is None else cut.log_t0_ns
    return damage_event(
        "truncated",
        detail,
        lost_from,
        cut.log_t1_ns,
        byte=size,
        file_size=size,
        recovered=n,
        chunk_start=start,
    )


def topics(index: McapIndex) -> list[TopicInfo]:
    """One entry per topic (channels of the same topic are merged)."""
    parts = []
    for ch in index.channels.values():
        if index.walked is not None:
            times = [t for t, _ in index.walked.get(ch.id, [])]
            spans = [(min(times), max(times))] if times else []
        else:
            spans = [_span(index, c, ch.id) for c in index.chunks if ch.id in c.message_index_offsets]
        count = int(index.counts.get(ch.id, 0))
        parts.append(TopicInfo(ch.topic, _msgtype(ch), count, *join_spans(spans), encoding=ch.encoding))
    return by_topic(parts)


def _span(index: McapIndex, chunk: Any, channel_id: int) -> tuple[int, int]:
    """First and last log time of a channel in a chunk, from its message index (the chunk's span if unreadable)."""
    try:
        log_ns, _ = _message_index(index, chunk.message_index_offsets[channel_id], channel_id)
        if log_ns.size:
            return int(log_ns.min()), int(log_ns.max())
    except (ValueError, IndexError):
        pass
    return chunk.message_start_time, chunk.message_end_time


def _chunk_records(index: McapIndex, chunk: Any) -> tuple[_U8, int, int, int]:
    """A chunk's records: a buffer, where in it they start and end, and the CRC still to check.

    An uncompressed chunk's records are a view of the file (the buffer is the
    whole file) and its CRC (0: none written) is returned to be checked against
    :class:`_CrcAhead`'s sum; a compressed one is expanded into a buffer of its
    own and checked here (0 is returned).
    """
    data = index.data
    pos = chunk.chunk_start_offset
    if data[pos] != _OP_CHUNK:
        raise ValueError(f"no chunk record at byte {pos}")
    p = pos + 9
    uncompressed_size = int.from_bytes(data[p + 16 : p + 24], "little")
    crc = int.from_bytes(data[p + 24 : p + 28], "little")
    clen = int.from_bytes(data[p + 28 : p + 32], "little")
    compression = bytes(data[p + 32 : p + 32 + clen]).decode()
    p += 32 + clen
    rlen = int.from_bytes(data[p : p + 8], "little")
    if p + 8 + rlen > len(data):
        raise ValueError(f"chunk at byte {pos} runs past the end of the file")
    if compression in ("", "none"):
        if rlen != uncompressed_size:
            raise ValueError(f"chunk holds {rlen} bytes, its header says {uncompressed_size}")
        return index.whole, p + 8, p + 8 + rlen, crc
    out = decompress(compression, memoryview(data)[p + 8 : p + 8 + rlen], uncompressed_size)
    if crc and crc32(out) != crc:
        raise ValueError("CRC mismatch")
    return np.frombuffer(out, np.uint8), 0, len(out), 0


def _message_index(index: McapIndex, offset: int, channel_id: int) -> tuple[_I64, _I64]:
    """Log times (ns) and record offsets a message index record at byte ``offset`` lists.

    Raises:
        ValueError: no message index of ``channel_id`` lies whole in the file at ``offset``.
    """
    data = index.data
    if not 0 <= offset <= len(data) - 15 or data[offset] != _OP_MSGINDEX:
        raise ValueError(f"no message index record at byte {offset}")
    if int.from_bytes(data[offset + 9 : offset + 11], "little") != channel_id:
        raise ValueError(f"message index at byte {offset} is for another channel")
    n = int.from_bytes(data[offset + 11 : offset + 15], "little")
    if n % 16:
        raise ValueError(f"message index at byte {offset} lists {n} bytes of entries, not whole 16-byte entries")
    if 6 + n > int.from_bytes(data[offset + 1 : offset + 9], "little"):
        raise ValueError(f"message index at byte {offset} lists {n} bytes of entries, more than its record holds")
    pairs = np.frombuffer(data, "<u8", n // 8, offset + 15).reshape(-1, 2)
    return pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)


def _indexed_span(index: McapIndex, chunk: Any, ids: set[int]) -> tuple[int | None, int, int]:
    """Messages of ``ids`` in a chunk and their first and last record times.

    From the message indexes, which lie outside the chunk; ``None`` and the
    chunk's span when they are unreadable.
    """
    try:
        parts = [
            _message_index(index, chunk.message_index_offsets[c], c)[0]
            for c in ids & chunk.message_index_offsets.keys()
        ]
    except (ValueError, IndexError):
        return None, chunk.message_start_time, chunk.message_end_time
    log_ns = np.concatenate(parts) if parts else np.zeros(0, np.int64)
    if not log_ns.size:
        return 0, chunk.message_start_time, chunk.message_end_time
    return int(log_ns.size), int(log_ns.min()), int(log_ns.max())


def _log_times(times: list[int]) -> _I64:
    """Log times (uint64 ns, as records hold them) as int64, as the message index's are read (:func:`_message_index`).

    A time past 2⁶³ − 1 ns (the year 2262) wraps, as it does there, where a list of Python ints would not convert.
    """
    return np.array(times, np.uint64).astype(np.int64)


def _scan_records(buf: _U8, ids: set[int]) -> tuple[_I64, _I64]:
    """Log times and offsets of the messages of ``ids`` in a chunk without a usable index.

    What comes before a record that is not whole or foreign is kept: the chunk's CRC vouched for it.
    """
    raw = buf.tobytes()
    times: list[int] = []
    offs: list[int] = []
    for op, start, _ in _record_spans(raw):
        if op == _OP_MESSAGE and int.from_bytes(raw[start + 9 : start + 11], "little") in ids:
            times.append(int.from_bytes(raw[start + 15 : start + 23], "little"))
            offs.append(start)
    return _log_times(times), np.array(offs, np.int64)


def topic_batches(
    index: McapIndex, topic: str, progress: bool = False, events: list[Event] | None = None
) -> Iterator[RawBatch]:
    """Raw payloads of ``topic``, chunk by chunk in file order (messages by offset inside a chunk).

    Uncompressed chunks are not copied: their messages are located in the file's
    mapping, many chunks in one pass, and yielded as one :attr:`RawBatch.mapped`
    batch; the CRC of their records is summed by a thread alongside (see
    :class:`_CrcAhead`) and checked before the batch is yielded. Once a batch has
    been consumed its pages are handed back to the page cache, so the mapping
    never holds much of the file in memory. Damaged chunks are skipped with an
    event appended to ``events``. A chunk whose message index cannot be trusted
    (unreadable, an entry listed twice, entries not matching the records) has
    its records read instead, with a ``corrupt`` event; so has a chunk index
    entry of the summary that disagrees with the chunk record it points to.
    """
    ids = {c.id for c in index.channels.values() if c.topic == topic}
    events = events if events is not None else []
    if index.walked is not None:
        rows = [m for cid in sorted(ids) for m in index.walked.get(cid, [])]
        if rows:
            lengths = np.fromiter((len(p) for _, p in rows), np.int64, len(rows))
            starts = np.zeros(len(rows), np.int64)
            np.cumsum(lengths[:-1], out=starts[1:])
            buf = np.frombuffer(b"".join(p for _, p in rows), np.uint8)
            yield RawBatch(buf, starts, lengths, _log_times([t for t, _ in rows]))
        return
    wanted = [c for c in index.chunks if ids & c.message_index_offsets.keys() or not c.message_index_offsets]
    group = _Group()
    sums = _CrcAhead(index, wanted)
    try:
        with Progress(len(wanted), topic, progress) as bar:
            for listed in wanted:
                bar.advance()
                chunk = listed
                try:
                    chunk = _checked_entry(index, listed, topic, events)
                    buf, base, end, crc = _chunk_records(index, chunk)
                    log_ns, offsets, distrust = _listed(index, chunk, ids)
                    if log_ns is None:  # no message index at all (they are optional): the records say
                        if crc and sums.result(chunk.chunk_start_offset, base, end) != crc:
                            raise ValueError("CRC mismatch")
                        crc = 0
                        log_ns, offsets = _scan_records(buf[base:end], ids)
                except (ValueError, KeyError, IndexError, OSError, RuntimeError) as exc:
                    events.append(_damaged(index, chunk, ids, topic, str(exc)))
                    continue
                if buf is not index.whole:  # a buffer of its own: what was grouped goes first
                    if group.size:
                        yield from _yield_group(index, group, sums, ids=ids, topic=topic, events=events)
                        group = _Group()
                    one = _Group()
                    one.add(buf, chunk, offsets, log_ns, base=base, end=end, crc=0, distrust=distrust)
                    yield one.batch(index, ids, topic, events, sums)
                    continue
                group.add(buf, chunk, offsets, log_ns, base=base, end=end, crc=crc, distrust=distrust)
                if group.size >= LOCATE_GROUP or group.span >= GROUP_BYTES:
                    yield from _yield_group(index, group, sums, ids=ids, topic=topic, events=events)
                    group = _Group()
        if group.size:
            yield from _yield_group(index, group, sums, ids=ids, topic=topic, events=events)
    finally:
        sums.close()


def _checked_entry(index: McapIndex, listed: Any, topic: str, events: list[Event]) -> Any:
    """The chunk index entry to read a chunk by: the summary's, or one from the chunk's own header.

    Checked here, as the chunk is read, rather than all at once beforehand:
    touching every chunk's header first would map a page (and the kernel's
    read-ahead) of each into memory. A ``corrupt`` event says when the
    summary's entry was replaced.

    Raises:
        ValueError: no whole chunk record where the summary's entry says one starts.
    """
    entry, why = _usable_entry(index, listed)
    if why:
        events.append(
            damage_event(
                "corrupt",
                f"{index.path}: the summary's chunk index entry for the chunk at byte "
                f"{listed.chunk_start_offset} disagrees with the file ({why}); the chunk's own header was "
                "used instead",
                entry.message_start_time,
                entry.message_end_time,
                byte=listed.chunk_start_offset,
                topic=topic,
            )
        )
    return entry


def _usable_entry(index: McapIndex, chunk: Any) -> tuple[Any, str]:
    """The chunk index entry to read a chunk by, and what was wrong with the summary's (``""``: nothing).

    The entry is checked against the chunk record it points to. When its
    lengths disagree with the record's (one running past the end of the file,
    say), an entry rebuilt from the record's own header is returned instead.

    Raises:
        ValueError: no chunk record lies whole in the file where the entry says one starts.
    """
    data, size, pos = index.data, len(index.data), chunk.chunk_start_offset
    if not len(_MAGIC) <= pos <= size - 9 or data[pos] != _OP_CHUNK:
        raise ValueError(f"no chunk record at byte {pos} of the {size}-byte file")
    own = 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
    if pos + own > size:
        raise ValueError(f"its record of {own} bytes runs past the end of the {size}-byte file")
    p = pos + 9
    name_end = p + 32 + int.from_bytes(data[p + 28 : p + 32], "little")
    if name_end + 8 > pos + own:
        raise ValueError(f"its header runs past its own {own}-byte record")
    rlen = int.from_bytes(data[name_end : name_end + 8], "little")
    if name_end + 8 + rlen > pos + own:
        raise ValueError(f"its header gives {rlen} bytes of records, more than its {own}-byte record holds")
    if own == chunk.chunk_length and rlen == chunk.compressed_size:
        return chunk, ""
    try:
        compression = bytes(data[p + 32 : name_end]).decode()
    except UnicodeDecodeError:
        raise ValueError(f"its compression name {bytes(data[p + 32 : name_end])!r} is not text") from None
    entry = dataclasses.replace(
        chunk,
        chunk_length=own,
        compressed_size=rlen,
        uncompressed_size=int.from_bytes(data[p + 16 : p + 24], "little"),
        compression=compression,
        message_start_time=int.from_bytes(data[p : p + 8], "little"),
        message_end_time=int.from_bytes(data[p + 8 : p + 16], "little"),
    )
    return entry, (
        f"it gives the chunk {chunk.chunk_length} bytes with {chunk.compressed_size} of records, "
        f"the chunk record holds {own} with {rlen}"
    )


def _listed(index: McapIndex, chunk: Any, ids: set[int]) -> tuple[_I64 | None, _I64, str]:
    """What a chunk's message indexes list for ``ids``: log times (ns) and offsets in its records.

    Returns:
        The log times (``None`` when the chunk has no message index at all),
        the offsets, and why the indexes cannot be trusted (``""`` when they
        can be read; an unreadable one leaves both arrays empty).
    """
    parts = []
    for cid in sorted(ids & chunk.message_index_offsets.keys()):
        try:
            parts.append(_message_index(index, chunk.message_index_offsets[cid], cid))
        except (ValueError, IndexError) as exc:
            empty = np.zeros(0, np.int64)
            return empty, empty, f"the message index of channel {cid} is unreadable: {exc}"
    if not parts:
        return None, np.zeros(0, np.int64), ""
    if len(parts) == 1:
        return parts[0][0], parts[0][1], ""
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), ""


#: How far ahead of the last batch consumed the CRC thread may read.
_CRC_LEAD_BYTES = 32 << 20


def _damaged(index: McapIndex, chunk: Any, ids: set[int], topic: str, why: str) -> Event:
    lost, t0, t1 = _indexed_span(index, chunk, ids)
    return damage_event(
        "corrupt",
        f"{index.path}: chunk at byte {chunk.chunk_start_offset} is damaged ({why}); its "
        f"{'unknown number of' if lost is None else lost} message(s) of {topic} "
        f"(record times {t0}..{t1} ns) were skipped",
        t0,
        t1,
        byte=chunk.chunk_start_offset,
        count=lost,
        topic=topic,
    )


def _yield_group(
    index: McapIndex, group: _Group, sums: _CrcAhead, *, ids: set[int], topic: str, events: list[Event]
) -> Iterator[RawBatch]:
    """The group's batch; once it has been consumed, the group's pages go back to the page cache."""
    batch = group.batch(index, ids, topic, events, sums)
    if batch.starts.size:
        yield batch
    first, last = group.chunks[0], group.chunks[-1]
    sums.release(first.chunk_start_offset, last.chunk_start_offset + last.chunk_length)


class _CrcAhead:
    """A thread summing the CRCs of the uncompressed chunks among ``chunks``, in file order.

    crc32 lets go of the interpreter while it sums a large buffer, so the sums
    (a pass over every byte of the chunks, images included) run beside the
    decoding instead of before it. The thread stays at most
    :data:`_CRC_LEAD_BYTES` ahead of the end of what :meth:`release` handed
    back, so the file's mapping never holds much more than that in memory;
    except that it may always go as far as the chunk :meth:`result` waits for,
    so that the reader never waits on a chunk the thread is not allowed to sum
    (the chunks wanted can lie far apart, with unwanted ones between that are
    never released).
    """

    def __init__(self, index: McapIndex, chunks: list[Any]) -> None:
        import threading

        self._data = index.data
        self._jobs: list[tuple[int, int, int]] = []
        for c in chunks:
            end = c.chunk_start_offset + c.chunk_length
            start = end - c.compressed_size
            if c.compression in ("", "none") and 0 <= start <= end <= len(self._data):
                self._jobs.append((c.chunk_start_offset, start, end))
        self._ranges = {pos: (start, end) for pos, start, end in self._jobs}
        self._sums: dict[int, int] = {}
        #: The thread sums no chunk starting the lead or more past this byte.
        self._floor = self._jobs[0][1] if self._jobs else 0
        self._stop = False
        self._cv = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="mcap-crc", daemon=True)
        if self._jobs:
            self._thread.start()

    def _run(self) -> None:
        view = memoryview(self._data)
        try:
            for pos, start, end in self._jobs:
                with self._cv:
                    self._cv.wait_for(lambda s=start: self._stop or s - self._floor < _CRC_LEAD_BYTES)  # type: ignore[misc]
                    if self._stop:
                        return
                value = crc32(view[start:end])
                with self._cv:
                    self._sums[pos] = value
                    self._cv.notify_all()
        finally:
            view.release()
            with self._cv:
                self._stop = True
                self._cv.notify_all()

    def result(self, pos: int, start: int, end: int) -> int:
        """The CRC of bytes ``start..end``, the records of the chunk at byte ``pos``.

        Summed here when the thread was not asked for that range (a chunk index
        that disagrees with the chunk's own header).
        """
        if self._ranges.get(pos) != (start, end):
            return crc32(memoryview(self._data)[start:end])
        with self._cv:
            if start - self._floor >= _CRC_LEAD_BYTES:  # needed now, yet past the lead: let the thread reach it
                self._floor = start - _CRC_LEAD_BYTES + 1
                self._cv.notify_all()
            self._cv.wait_for(lambda: pos in self._sums or self._stop)
            value = self._sums.pop(pos, None)
        return crc32(memoryview(self._data)[start:end]) if value is None else value

    def release(self, start: int, end: int) -> None:
        """Bytes ``start..end`` of the file are no longer needed: drop them from memory, let the thread go on."""
        release_pages(self._data, start, end)
        with self._cv:
            self._floor = max(self._floor, end)
            self._cv.notify_all()

    def close(self) -> None:
        """Stop the thread (a reader that stops early leaves no work behind)."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        if self._thread.is_alive():
            self._thread.join()


@dataclass
class _Group:
    """Message records of chunks sharing one buffer (the file, for uncompressed chunks)."""

    buf: Any = None
    offsets: list[_I64] = field(default_factory=list)
    log_ns: list[_I64] = field(default_factory=list)
    limit: list[_I64] = field(default_factory=list)
    chunks: list[Any] = field(default_factory=list)
    crcs: list[int] = field(default_factory=list)
    ranges: list[tuple[int, int]] = field(default_factory=list)
    #: Per chunk, why its message index cannot be trusted ("" when it can so far).
    distrust: list[str] = field(default_factory=list)
    size: int = 0
    span: int = 0

    def add(
        self, buf: _U8, chunk: Any, offsets: _I64, log_ns: _I64, *, base: int, end: int, crc: int, distrust: str = ""
    ) -> None:
        """Add a chunk whose records are bytes ``base..end`` of ``buf``.

        Args:
            buf: the buffer holding the chunk's records.
            chunk: its chunk index entry.
            offsets: where the index says its messages of the topic start, from ``base``.
            log_ns: their log times (ns), as the index lists them.
            base: first byte of its records in ``buf``.
            end: the byte after them.
            crc: the CRC of its records still to check (0: none).
            distrust: why its message index cannot be trusted ("" when nothing is known against it);
                an index listing one offset twice cannot be either.
        """
        if offsets.size >= 2 and not np.all(offsets[1:] > offsets[:-1]):
            order = np.argsort(offsets, kind="stable")
            offsets, log_ns = offsets[order], log_ns[order]
            twice = int(np.count_nonzero(offsets[1:] == offsets[:-1]))
            if twice and not distrust:
                distrust = f"{twice} of its {offsets.size} entries repeat an offset listed already"
        self.buf = buf
        self.offsets.append(offsets + base)
        self.log_ns.append(log_ns)
        self.limit.append(np.full(offsets.size, end, np.int64))
        self.chunks.append(chunk)
        self.crcs.append(crc)
        self.ranges.append((base, end))
        self.distrust.append(distrust)
        self.size += int(offsets.size)
        self.span = chunk.chunk_start_offset + chunk.chunk_length - self.chunks[0].chunk_start_offset

    def batch(self, index: McapIndex, ids: set[int], topic: str, events: list[Event], sums: _CrcAhead) -> RawBatch:
        """The verified payloads; chunks failing their CRC are reported and skipped.

        A chunk whose message index cannot be trusted, or lists a record that is
        not there (another opcode, channel or log time, or not whole), has its
        records read instead of its index, with a ``corrupt`` event.
        """
        for k, (chunk, crc, (start, end)) in enumerate(zip(self.chunks, self.crcs, self.ranges, strict=True)):
            if crc and sums.result(chunk.chunk_start_offset, start, end) != crc:
                events.append(_damaged(index, chunk, ids, topic, "CRC mismatch"))
                self.offsets[k] = self.offsets[k][:0]
                self.log_ns[k] = self.log_ns[k][:0]
                self.limit[k] = self.limit[k][:0]
                self.distrust[k] = ""  # nothing in it is read
        buf = self.buf
        mapped = buf is index.whole
        offsets, log_ns, limit = np.concatenate(self.offsets), np.concatenate(self.log_ns), np.concatenate(self.limit)
        ok, length = _locate(buf, offsets, log_ns, limit, ids)
        if not any(self.distrust) and np.all(ok):
            return RawBatch(buf, offsets + 31, length - 22, log_ns, mapped=mapped)
        sizes = np.cumsum([0] + [x.size for x in self.offsets])
        misses = [int(np.count_nonzero(~ok[sizes[k] : sizes[k + 1]])) for k in range(len(self.chunks))]
        redo = [k for k, why in enumerate(self.distrust) if why or misses[k]]
        for k in redo:
            start, end = self.ranges[k]
            why = self.distrust[k] or f"{misses[k]} of its {self.offsets[k].size} entries do not match the records"
            found_ns, found = _scan_records(buf[start:end], ids)
            listed_at = (self.log_ns[k], self.offsets[k] - start)
            events.append(_reread(index, self.chunks[k], topic, why=why, listed=listed_at, found=(found_ns, found)))
            self.offsets[k], self.log_ns[k] = found + start, found_ns
            self.limit[k] = np.full(found.size, end, np.int64)
        offsets, log_ns, limit = np.concatenate(self.offsets), np.concatenate(self.log_ns), np.concatenate(self.limit)
        ok, length = _locate(buf, offsets, log_ns, limit, ids)
        sizes = np.cumsum([0] + [x.size for x in self.offsets])
        for k in redo:  # the chunks read by their records: what is still not a whole message record
            bad = log_ns[sizes[k] : sizes[k + 1]][~ok[sizes[k] : sizes[k + 1]]]
            if bad.size:
                chunk = self.chunks[k]
                events.append(
                    damage_event(
                        "corrupt",
                        f"{index.path}: chunk at byte {chunk.chunk_start_offset}: {bad.size} of the "
                        f"{sizes[k + 1] - sizes[k]} message record(s) of {topic} read from its records are not "
                        "whole and were skipped",
                        int(bad.min()),
                        int(bad.max()),
                        byte=chunk.chunk_start_offset,
                        count=int(bad.size),
                        topic=topic,
                    )
                )
        return RawBatch(buf, offsets[ok] + 31, length[ok] - 22, log_ns[ok], mapped=mapped)


def _locate(buf: _U8, offsets: _I64, log_ns: _I64, limit: _I64, ids: set[int]) -> tuple[NDArray[np.bool_], _I64]:
    """Which listed message records are there, and their record lengths.

    Args:
        buf: the buffer of the records.
        offsets: where each listed record starts in ``buf``.
        log_ns: the log time (ns) each is listed with.
        limit: the end of the records each must lie inside.
        ids: the channels wanted.

    Returns:
        Per entry, whether a whole message record of ``ids`` with that log time
        starts there, and its record length (0 where there is none).
    """
    ok = (offsets >= 0) & (offsets + 31 <= limit)
    length = np.zeros(offsets.size, np.int64)
    if np.any(ok):
        all_ok = bool(np.all(ok))
        o = offsets if all_ok else offsets[ok]
        head = gather_rows(buf, o, 31)
        n = head[:, 1:9].copy().view("<u8")[:, 0].astype(np.int64)
        channel = head[:, 9:11].copy().view("<u2")[:, 0]
        t = head[:, 15:23].copy().view("<u8")[:, 0].astype(np.int64)
        good = (head[:, 0] == _OP_MESSAGE) & (n >= 22)
        good &= channel == next(iter(ids)) if len(ids) == 1 else np.isin(channel, list(ids))
        good &= (o + 9 + n <= (limit if all_ok else limit[ok])) & (t == (log_ns if all_ok else log_ns[ok]))
        if all_ok:
            length, ok = n, good
        else:
            length[ok] = n
            ok[np.flatnonzero(ok)] = good
    return ok, length


def _reread(
    index: McapIndex, chunk: Any, topic: str, *, why: str, listed: tuple[_I64, _I64], found: tuple[_I64, _I64]
) -> Event:
    """The ``corrupt`` event of a chunk whose records were read because its message index was inconsistent.

    Args:
        index: the file.
        chunk: the chunk's index entry.
        topic: the topic read.
        why: what was wrong with the message index.
        listed: log times (ns) and offsets (in the chunk's records) its message index lists.
        found: log times (ns) and offsets of the message records of ``topic`` read from the chunk.
    """
    (listed_ns, listed_at), (found_ns, found_at) = listed, found
    right = np.zeros(found_at.size, bool)
    if listed_at.size and found_at.size:
        unique, first = np.unique(listed_at, return_index=True)
        k = np.minimum(np.searchsorted(unique, found_at), unique.size - 1)
        right = (unique[k] == found_at) & (listed_ns[first[k]] == found_ns)
    wrong = int(found_at.size - np.count_nonzero(right))
    times = np.concatenate([found_ns, listed_ns])
    t0, t1 = (int(times.min()), int(times.max())) if times.size else (chunk.message_start_time, chunk.message_end_time)
    return damage_event(
        "corrupt",
        f"{index.path}: chunk at byte {chunk.chunk_start_offset}: its message index of {topic} is inconsistent "
        f"({why}), so its records were read instead: {found_at.size} message(s) of {topic} where the index has "
        f"{listed_at.size} entries, {wrong} of those messages listed wrongly or not at all",
        t0,
        t1,
        byte=chunk.chunk_start_offset,
        topic=topic,
        records_read=int(found_at.size),
        index_entries=int(listed_at.size),
        misindexed=wrong,
    )


def _channel_of(index: McapIndex, topic: str) -> Channel:
    """The channel of ``topic`` (all its channels, when several, must share one encoding and schema).

    Raises:
        InputError: channels that define the topic's type differently (one decoder cannot read them all),
            or an encoding this reader does not decode.
    """
    chs = [c for c in index.channels.values() if c.topic == topic]
    ch = chs[0]
    kinds = {(c.encoding, c.schema_encoding, c.schema_data) for c in chs}
    if len(kinds) > 1:
        raise InputError(
            f"{index.path}: topic {topic}: expected its {len(chs)} channels to share one message definition, "
            f"found {len(kinds)} different ones"
        )
    if ch.encoding not in ENCODINGS:
        raise InputError(f"{index.path}: topic {topic}: expected message encoding cdr or ros1, found {ch.encoding!r}")
    return ch


def _deserializer(ch: Channel) -> Deserializer:
    ros1 = ch.encoding == "ros1"
    fmt = "idl" if ch.schema_encoding == "ros2idl" else "msg"
    text = ch.schema_data if ch.schema_encoding in ("ros2msg", "ros2idl", "ros1msg") else ""
    return Deserializer(_msgtype(ch), ENCODINGS[ch.encoding], text, fmt, ros1=ros1)


class McapFile(Container):
    """A standalone MCAP file (either ROS profile) as a :class:`~imuprop.readers.container.Container`."""

    format = "mcap"
    listed_by = "the summary statistics"

    def __init__(self, index: McapIndex) -> None:
        self._index = index
        self.source = str(index.path)

    @classmethod
    def open(cls, path: Path) -> McapFile:
        """Open the file (see :func:`open_index`)."""
        return cls(open_index(path))

    def streams(self) -> list[TopicInfo]:
        """The topics, with spans (see :func:`topics`)."""
        return topics(self._index)

    def listed(self, topic: TopicInfo) -> int | None:
        """Messages of ``topic`` the summary's statistics record lists (``None`` without one)."""
        return topic.count if self._index.counted else None

    def deserializer(self, topic: TopicInfo) -> Deserializer:
        """The decoder of ``topic``'s channels (see :func:`_channel_of`)."""
        return _deserializer(_channel_of(self._index, topic.name))

    def damage(self, topic: str | None) -> list[Event]:
        """The damage found on opening the file."""
        return list(self._index.events)

    def batches(
        self, topic: TopicInfo, events: list[Event], *, progress: bool, deserializer: Deserializer | None = None
    ) -> Iterator[RawBatch]:
        """Raw payloads of ``topic`` (see :func:`topic_batches`)."""
        return topic_batches(self._index, topic.name, progress, events)

    def meta(self, topic: TopicInfo) -> dict[str, Any]:
        """The file's profile and the topic's message encoding."""
        return {"profile": self._index.profile, "encoding": _channel_of(self._index, topic.name).encoding}

    def facts(self) -> dict[str, Any]:
        """The file's profile."""
        return {"profile": self._index.profile}


__all__ = ["McapFile", "open_index", "topic_batches", "topics"]
