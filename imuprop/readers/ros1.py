"""ROS 1 bags (``.bag``, and the ``.bag.active`` a recorder that crashed leaves).

The file is walked record by record (bag header, chunks, the index records
after each chunk, connections, chunk infos); only chunks holding the chosen
topic are decompressed, and inside a chunk the messages are located from the
index records and cut out with numpy. A bag cut short or damaged is read up to
the damage: every intact chunk is kept, and so are the complete records at the
start of a chunk the file ends inside; the rest is reported as a ``truncated``
or ``corrupt`` event. Types without an embedded definition are decoded with the
ROS 1 Noetic type store.
"""

from __future__ import annotations

import mmap
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import InputError
from imuprop.model import Event
from imuprop.progress import Progress
from imuprop.readers.batches import GROUP_BYTES, LOCATE_GROUP, RawBatch
from imuprop.readers.container import Container, TopicInfo, by_topic, join_spans
from imuprop.readers.definitions import Deserializer
from imuprop.readers.events import damage_event, undefined_event
from imuprop.readers.imu_codec import ROS1_IMU_MD5, gather_rows
from imuprop.readers.storage import decompress, decompress_prefix, release_pages, zero_run_end, zero_span_event

_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]
_NO_INDEX = "no index section"
_OP_MSG, _OP_BAGHEADER, _OP_IDX, _OP_CHUNK, _OP_CHUNKINFO, _OP_CONN = 2, 3, 4, 5, 6, 7
_MAGIC = b"#ROSBAG V2.0\n"


@dataclass
class _Conn:
    conn: int
    topic: str
    msgtype: str
    md5sum: str
    definition: str


@dataclass
class _Chunk:
    pos: int
    data_start: int
    data_len: int
    compression: str
    size: int
    index: dict[int, tuple[_I64, _I64]] = field(default_factory=dict)  # conn → (log_ns, offsets)
    indexed: bool = False
    #: The file ends inside this chunk: ``data_len`` is what is there, ``prefix`` what of it expands.
    cut: bool = False
    prefix: _U8 | None = None


@dataclass(frozen=True)
class _ChunkInfo:
    """A chunk-info record of the index section: where a chunk is and what it holds."""

    pos: int
    t0_ns: int
    t1_ns: int
    counts: dict[int, int]  # conn → messages


@dataclass
class _Damage:
    """A byte range of the bag that could not be read."""

    kind: str  # truncated | corrupt
    byte0: int
    byte1: int  # where reading resumed, or the file size
    reason: str
    lost: list[_ChunkInfo]  # chunks the index section places in the range
    before_ns: int | None  # last record time of the last intact chunk before it
    #: Messages per connection read from the intact start of a chunk the end of the file cut.
    recovered: dict[int, int] | None = None


@dataclass
class _Ros1Bag:
    path: Path
    data: mmap.mmap | bytes
    conns: dict[int, _Conn]
    chunks: list[_Chunk]
    damage: list[_Damage]
    complete: bool  # the index section was found and read
    infos: list[_ChunkInfo] = field(default_factory=list)
    #: Events of what was skipped whole: runs of zeros, records on connections nothing defines.
    skipped: list[Event] = field(default_factory=list)

    def listed(self, conn_ids: set[int]) -> int | None:
        """Messages of ``conn_ids`` the index section lists (``None`` without one)."""
        if not self.complete:
            return None
        return sum(n for info in self.infos for c, n in info.counts.items() if c in conn_ids)

    def events(self, conn_ids: set[int] | None, label: str) -> list[Event]:
        """One event per damaged range that touches ``conn_ids`` (every connection when ``None``)."""
        undefined = undefined_event(str(self.path), "connection", self.undefined())
        return [
            *(e for d in self.damage if (e := _damage_event(self, d, conn_ids, label)) is not None),
            *self.skipped,
            *([undefined] if undefined is not None else []),
        ]

    def undefined(self) -> dict[int, int | None]:
        """Records per connection id that no connection record defines (from the chunks' indexes)."""
        counts: dict[int, int | None] = {}
        for chunk in self.chunks:
            for conn, (log_ns, _) in chunk.index.items():
                if conn not in self.conns:
                    counts[conn] = (counts.get(conn) or 0) + int(log_ns.size)
        for info in self.infos:
            for conn, n in info.counts.items():
                if conn not in self.conns and conn not in counts:
                    counts[conn] = n
        return counts


def _damage_event(bag: _Ros1Bag, d: _Damage, conn_ids: set[int] | None, label: str) -> Event | None:
    ids = set(bag.conns) if conn_ids is None else conn_ids
    known = bag.complete
    lost = sum(n for info in d.lost for c, n in info.counts.items() if c in ids) if known else None
    if lost == 0:
        return None  # the index section says no message of these connections was there
    if d.lost:
        t0, t1 = min(i.t0_ns for i in d.lost), max(i.t1_ns for i in d.lost)
    else:
        t0 = t1 = d.before_ns  # type: ignore[assignment]
    what = f"{lost} message(s) of {label}" if lost is not None else f"an unknown number of messages of {label}"
    if d.reason == _NO_INDEX:
        detail = (
            f"{bag.path} has no index section (its recording was not closed); every chunk in it was read, "
            f"messages recorded after the last one are missing"
        )
    elif d.kind == "truncated" and d.recovered is not None:
        recovered = sum(n for c, n in d.recovered.items() if c in ids)
        kept = (
            f"{recovered} message(s) of {label} were read from its intact start (ROS 1 chunks carry no "
            "checksum to confirm them)"
            if recovered
            else f"no message of {label} could be read from it"
        )
        detail = (
            f"{bag.path} ends at byte {d.byte1} inside a chunk starting at byte {d.byte0} ({d.reason}); "
            f"{kept}; the rest of the bag is missing"
        )
        return damage_event(d.kind, detail, t0, t1, byte=d.byte0, resumed_at=d.byte1, count=lost, recovered=recovered)
    elif d.kind == "truncated":
        detail = (
            f"{bag.path} ends at byte {d.byte1} inside a record starting at byte {d.byte0} ({d.reason}); "
            f"the chunks before it were read, the rest of the bag is missing"
            + (f" ({what})" if lost is not None else "")
        )
    else:
        resumed = f"reading resumed at byte {d.byte1}" if d.byte1 < len(bag.data) else "nothing after it was readable"
        detail = (
            f"{bag.path}: damaged record at byte {d.byte0} ({d.reason}); bytes {d.byte0}..{d.byte1} were skipped, "
            f"{resumed}; {what} lost"
        )
    return damage_event(
        d.kind, detail, t0, t1, byte=d.byte0, resumed_at=d.byte1, count=lost, chunks_lost=len(d.lost) if known else None
    )


def _fields(raw: bytes | memoryview, where: str) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    pos, n = 0, len(raw)
    while pos < n:
        if pos + 4 > n:
            raise ValueError(f"{where}: header field size cut off")
        size = int.from_bytes(raw[pos : pos + 4], "little")
        pos += 4
        if pos + size > n:
            raise ValueError(f"{where}: header field of {size} bytes runs past its header")
        name, sep, value = bytes(raw[pos : pos + size]).partition(b"=")
        if not sep:
            raise ValueError(f"{where}: header field without '='")
        out[name.decode("latin-1")] = value
        pos += size
    return out


def _record(buf: Any, pos: int, end: int) -> tuple[dict[str, bytes], int, int, int]:
    """Header fields, data start, data length and the next position of the record at ``pos``."""
    if pos + 4 > end:
        raise EOFError(f"record header length at byte {pos}")
    hlen = int.from_bytes(buf[pos : pos + 4], "little")
    if pos + 8 + hlen > end:
        raise EOFError(f"record header of {hlen} bytes at byte {pos}")
    fields = _fields(memoryview(buf)[pos + 4 : pos + 4 + hlen], f"byte {pos}")
    dpos = pos + 4 + hlen
    dlen = int.from_bytes(buf[dpos : dpos + 4], "little")
    if dpos + 4 + dlen > end:
        raise EOFError(f"record data of {dlen} bytes at byte {dpos + 4}")
    return fields, dpos + 4, dlen, dpos + 4 + dlen


def _u32f(fields: dict[str, bytes], name: str) -> int:
    return int.from_bytes(fields[name][:4], "little")


def _conn_from(fields: dict[str, bytes], data: bytes | memoryview) -> _Conn:
    from rosbags.typesys.msg import normalize_msgtype

    info = _fields(data, "connection")
    topic = fields.get("topic", info.get("topic", b"")).decode()
    return _Conn(
        _u32f(fields, "conn"),
        topic,
        normalize_msgtype(info["type"].decode()),
        info.get("md5sum", b"").decode(),
        info.get("message_definition", b"").decode(),
    )


_IDX_DTYPE = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("off", "<u4")])


def _time(raw: bytes) -> int:
    return int.from_bytes(raw[:4], "little") * 1_000_000_000 + int.from_bytes(raw[4:8], "little")


def _take(data: Any, pos: int, size: int, *, conns: dict[int, _Conn], chunks: list[_Chunk]) -> tuple[int, int]:
    """Read the top-level record at ``pos`` into ``conns``/``chunks``; its op and the next position."""
    start = pos
    fields, dstart, dlen, pos = _record(data, pos, size)
    op = fields.get("op", b"\xff")[0]
    if op == _OP_CHUNK:
        chunks.append(_Chunk(start, dstart, dlen, fields["compression"].decode(), _u32f(fields, "size")))
    elif op == _OP_IDX:
        if not chunks:
            raise ValueError("index record before any chunk")
        count = _u32f(fields, "count")
        if count * 12 != dlen:
            raise ValueError(f"index record of {count} entries has {dlen} bytes")
        entries = np.frombuffer(data, _IDX_DTYPE, count, dstart)
        log_ns = entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"]
        chunks[-1].index[_u32f(fields, "conn")] = (log_ns, entries["off"].astype(np.int64))
        chunks[-1].indexed = True
    elif op == _OP_CONN:
        c = _conn_from(fields, memoryview(data)[dstart : dstart + dlen])
        conns.setdefault(c.conn, c)
    return op, pos


def _chunk_info(fields: dict[str, bytes], data: bytes | memoryview) -> _ChunkInfo:
    n = _u32f(fields, "count")
    if len(data) != 8 * n:
        raise ValueError(f"chunk info of {n} connections has {len(data)} bytes")
    pairs = np.frombuffer(data, "<u4").reshape(-1, 2)
    return _ChunkInfo(
        int.from_bytes(fields["chunk_pos"][:8], "little"),
        _time(fields["start_time"]),
        _time(fields["end_time"]),
        {int(c): int(k) for c, k in pairs.tolist()},
    )


def _read_index_section(
    data: Any, index_pos: int, size: int, chunk_count: int
) -> tuple[dict[int, _Conn], list[_ChunkInfo], bool]:
    """Connections and chunk infos after ``index_pos``; whether the section was read whole."""
    conns: dict[int, _Conn] = {}
    infos: list[_ChunkInfo] = []
    if not 0 < index_pos < size:
        return conns, infos, False
    pos = index_pos
    try:
        while pos < size:
            fields, dstart, dlen, pos = _record(data, pos, size)
            op = fields.get("op", b"\xff")[0]
            body = memoryview(data)[dstart : dstart + dlen]
            if op == _OP_CONN:
                c = _conn_from(fields, body)
                conns.setdefault(c.conn, c)
            elif op == _OP_CHUNKINFO:
                infos.append(_chunk_info(fields, body))
            else:
                raise ValueError(f"record op {op} in the index section")
    except (EOFError, ValueError, KeyError, IndexError):
        return conns, infos, False
    infos.sort(key=lambda i: i.pos)
    return conns, infos, len(infos) == chunk_count and bool(conns)


#: Bytes a chunk record's header may hold before its op field (compression=… and size=… fields).
_CHUNK_OP_REACH = 64
_CHUNK_OP = b"\x04\x00\x00\x00op=\x05"


def _chunk_kind(compression: str) -> str:
    """A chunk's compression as a message names it: ``bz2``, ``lz4`` or ``uncompressed`` (the format's ``none``)."""
    return "uncompressed" if compression == "none" else compression


def _next_chunk(data: Any, after: int, end: int, infos: list[_ChunkInfo]) -> int | None:
    """Where the next readable chunk record after byte ``after`` starts (``None``: none).

    From the index section's chunk infos when there are any, else by looking for
    the ``op=5`` field of a chunk record header and parsing the record around it.
    """
    known = [i.pos for i in infos if after < i.pos < end]
    if infos:
        return min(known) if known else None
    find = data.find
    q = find(_CHUNK_OP, after + 1, end)
    while q >= 0:
        for s in range(max(after + 1, q - _CHUNK_OP_REACH), q - 3):
            try:
                fields, _, _, _ = _record(data, s, end)
            except (EOFError, ValueError, KeyError, IndexError):
                continue
            if fields.get("op") == bytes([_OP_CHUNK]) and "size" in fields and "compression" in fields:
                return s
        q = find(_CHUNK_OP, q + 1, end)
    return None


def _open_ros1(path: Path) -> _Ros1Bag:
    try:
        f = path.open("rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot open the bag: {exc.strerror}") from None
    with f:
        size = path.stat().st_size
        if size == 0:
            raise InputError(f"{path}: expected a ROS 1 bag, found an empty file")
        data: mmap.mmap | bytes = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    if data[: len(_MAGIC)] != _MAGIC:
        found = bytes(data[:13]).split(b"\n")[0][:20]
        raise InputError(f"{path}: expected a ROS 1 bag starting with '#ROSBAG V2.0', found {found!r}")
    try:
        fields, _, _, pos = _record(data, len(_MAGIC), size)
    except (EOFError, ValueError) as exc:
        raise InputError(f"{path}: expected a bag header record, found a damaged one ({exc})") from None
    if fields.get("op") != bytes([_OP_BAGHEADER]):
        raise InputError(f"{path}: expected a bag header record after the magic line, found another record")
    index_pos = int.from_bytes(fields.get("index_pos", b"\0" * 8)[:8], "little")
    chunk_count = int.from_bytes(fields.get("chunk_count", b"\0" * 4)[:4], "little")
    conns, infos, complete = _read_index_section(data, index_pos, size, chunk_count)
    bag = _Ros1Bag(path, data, conns, [], [], complete, infos if complete else [])
    if not _walk(bag, pos, index_pos if complete else size) and not complete and not bag.damage:
        # No index section at all, yet every record whole: a recorder stopped between two
        # chunks (a .bag.active). What it had not yet written is lost, how much is unknown.
        bag.damage.append(_Damage("truncated", size, size, _NO_INDEX, [], _last_ns(bag.chunks)))
    return bag


#: A top-level record of no header and no data: zeros, never what a recorder writes.
_EMPTY_RECORD = bytes(8)


def _last_ns(chunks: list[_Chunk]) -> int | None:
    """The last record time indexed in the last chunk that has an index, ``None`` before any."""
    with_index = [c for c in chunks if c.index]
    last = [int(v[0].max()) for v in with_index[-1].index.values() if v[0].size] if with_index else []
    return max(last) if last else None


def _walk(bag: _Ros1Bag, pos: int, end: int) -> bool:
    """Read the chunk and index records from ``pos`` to ``end``; damaged ranges are skipped and recorded.

    Returns whether an index section the header does not point to was reached.

    After a damaged record, reading resumes at the next chunk (see
    :func:`_next_chunk`), so one bad record costs only the chunk it is in.
    """
    data, chunks = bag.data, bag.chunks
    while pos < end:
        start = pos
        if data[pos : pos + 8] == _EMPTY_RECORD:  # no record is empty: a run of zeros, crossed at memory speed
            pos = zero_run_end(data, pos, end)
            bag.skipped.append(zero_span_event(bag.path, start, pos, len(data), _last_ns(chunks)))
            continue
        try:
            op, pos = _take(data, pos, end, conns=bag.conns, chunks=chunks)
            if op == _OP_CHUNKINFO and not bag.complete:
                return True  # the index section of a bag whose header does not point to it
        except (EOFError, ValueError, KeyError, IndexError) as exc:
            resume = _next_chunk(data, start, end, bag.infos)
            cut = isinstance(exc, EOFError) and resume is None
            before = [c for c in chunks if c.indexed and c.pos < start and c.index]
            last_ns = max(int(v[0].max()) for v in before[-1].index.values() if v[0].size) if before else None
            lost = [i for i in bag.infos if start <= i.pos < (resume if resume is not None else end)]
            kind = "truncated" if cut else "corrupt"
            damage = _Damage(kind, start, resume or len(data), str(exc), lost, last_ns)
            if cut and (chunk := _cut_chunk(bag, start, end)) is not None:
                expanded = 0 if chunk.prefix is None else chunk.prefix.size
                damage.reason += (
                    f"; the file ends inside this {_chunk_kind(chunk.compression)} chunk, {expanded} of its "
                    f"{chunk.size} bytes "
                    "could be read"
                )
                chunks.append(chunk)
                damage.recovered = {k: int(v[0].size) for k, v in chunk.index.items()}
                times = [int(v[0].max()) for v in chunk.index.values() if v[0].size]
                damage.before_ns = max(times) if times else last_ns
            bag.damage.append(damage)
            if chunks and chunks[-1].pos < start and not bag.complete:
                chunks[-1].indexed = False  # its index records may be what is damaged: walk the chunk itself
            if resume is None:
                break
            pos = resume
    if bag.complete:
        # A chunk whose index records disagree with its chunk info is walked instead.
        listed = {i.pos: {k: n for k, n in i.counts.items() if n} for i in bag.infos}
        for c in chunks:
            if c.indexed and {k: int(v[0].size) for k, v in c.index.items()} != listed.get(c.pos):
                c.indexed = False
    return False


def _decompress(bag: _Ros1Bag, chunk: _Chunk) -> _U8:
    if chunk.prefix is not None:
        return chunk.prefix
    raw = memoryview(bag.data)[chunk.data_start : chunk.data_start + chunk.data_len]
    return np.frombuffer(decompress(chunk.compression, raw, chunk.size), np.uint8)


def _cut_chunk(bag: _Ros1Bag, pos: int, end: int) -> _Chunk | None:
    """The chunk record at ``pos`` that the end of the file cut, indexed from its complete records.

    Its data is what the file holds of it, expanded as far as it goes
    (:func:`decompress_prefix`); the records up to the first incomplete one are
    read (connections join ``bag.conns``, messages make the chunk's index).
    ``None``: not a chunk, or cut inside its own header.
    """
    data = bag.data
    if pos + 4 > end:
        return None
    hlen = int.from_bytes(data[pos : pos + 4], "little")
    dstart = pos + 8 + hlen
    if dstart > end:
        return None
    try:
        fields = _fields(memoryview(data)[pos + 4 : pos + 4 + hlen], f"byte {pos}")
        compression = fields["compression"].decode()
        if fields.get("op") != bytes([_OP_CHUNK]):
            return None
        chunk = _Chunk(pos, dstart, end - dstart, compression, _u32f(fields, "size"), cut=True)
        raw = memoryview(data)[dstart:end]
        chunk.prefix = np.frombuffer(decompress_prefix(compression, raw, chunk.size), np.uint8)
    except (KeyError, ValueError, UnicodeDecodeError):
        return None
    found: dict[int, tuple[list[int], list[int]]] = {}
    try:
        for op, fields, dstart_k, dlen, at in _records(chunk.prefix):
            if op == _OP_CONN:
                c = _conn_from(fields, chunk.prefix[dstart_k : dstart_k + dlen].tobytes())
                bag.conns.setdefault(c.conn, c)
            elif op == _OP_MSG:
                times, offsets = found.setdefault(_u32f(fields, "conn"), ([], []))
                times.append(_time(fields["time"]))
                offsets.append(at)
    except (EOFError, ValueError, KeyError, IndexError):
        pass  # the cut (or damage just before it): what came before is kept
    chunk.index = {k: (np.array(t, np.int64), np.array(o, np.int64)) for k, (t, o) in found.items()}
    chunk.indexed = True
    return chunk


def _records(buf: _U8) -> Iterator[tuple[int, dict[str, bytes], int, int, int]]:
    """``(op, fields, data start, data length, record start)`` of every record inside a chunk (slow path)."""
    pos, end = 0, buf.size
    raw = buf.tobytes()
    while pos < end:
        at = pos
        fields, dstart, dlen, pos = _record(raw, pos, end)
        op = fields.get("op", b"")
        if len(op) != 1 or op[0] not in (_OP_MSG, _OP_CONN):
            # A chunk holds messages and connections only: past here is not records (zeros a crash
            # left, or filler that would make the walk step through millions of them).
            raise ValueError(f"record at byte {at} of the chunk is neither a message nor a connection")
        yield op[0], fields, dstart, dlen, at


def _u32_at(buf: _U8, pos: _I64) -> _I64:
    return np.ascontiguousarray(gather_rows(buf, pos, 4)).view("<u4")[:, 0].astype(np.int64)


# In a message record the header is conn (4+9 bytes), op (4+4) and time (4+13) in
# any order: 38 bytes, with the op field at one of these offsets.
_MSG_HEADER_LEN = 38
_OP_FIELD = int.from_bytes(b"\x04\x00\x00\x00op=\x02", "little")
_OP_OFFSETS = (0, 13, 17, 30)


def _locate(buf: _U8, offsets: _I64, limit: _I64) -> tuple[_I64, _I64, NDArray[np.bool_]]:
    """Payload starts and lengths of the message records at ``offsets``; the mask of those verified.

    ``limit`` is where each record's chunk ends: a record must lie before it.
    """
    n = offsets.size
    ok = offsets + 8 + _MSG_HEADER_LEN <= limit
    starts = np.zeros(n, np.int64)
    lengths = np.zeros(n, np.int64)
    if not np.any(ok):
        return starts, lengths, ok
    off = offsets[ok]
    hlen = _u32_at(buf, off)
    is_msg = np.zeros(off.size, bool)
    for k in _OP_OFFSETS:  # the 8 bytes of a field compared as one integer
        is_msg |= np.ascontiguousarray(gather_rows(buf, off + 4 + k, 8)).view("<u8")[:, 0] == _OP_FIELD
    good = (hlen == _MSG_HEADER_LEN) & is_msg
    dlen = np.where(good, _u32_at(buf, np.where(good, off + 4 + _MSG_HEADER_LEN, 0)), 0)
    good &= off + 8 + _MSG_HEADER_LEN + dlen <= limit[ok]
    sub = np.flatnonzero(ok)
    starts[sub] = off + 8 + _MSG_HEADER_LEN
    lengths[sub] = dlen
    ok[sub] = good
    return starts, lengths, ok


def _ros1_topics(bag: _Ros1Bag) -> list[TopicInfo]:
    """Topics with their counts (from the index section when it was read, else from the chunks' indexes)."""
    parts = []
    for c in bag.conns.values():
        times = [chunk.index[c.conn][0] for chunk in bag.chunks if c.conn in chunk.index]
        listed = bag.listed({c.conn})
        count = listed if listed is not None else sum(int(t.size) for t in times)
        t0, t1 = join_spans((int(t.min()), int(t.max())) for t in times if t.size)
        parts.append(TopicInfo(c.topic, c.msgtype, count, t0, t1, "ros1"))
    return by_topic(parts)


@dataclass
class _Located:
    """Message records of one or more chunks sharing a buffer, waiting to be located."""

    offsets: list[_I64] = field(default_factory=list)  # record offsets in the buffer
    log_ns: list[_I64] = field(default_factory=list)
    limit: list[_I64] = field(default_factory=list)  # end of each record's chunk in the buffer
    chunks: list[_Chunk] = field(default_factory=list)
    size: int = 0

    def add(self, chunk: _Chunk, index: Sequence[tuple[_I64, _I64]], base: int, end: int) -> bool:
        """Add a chunk's indexed records; ``False`` (nothing added) when its index lists one record twice."""
        log_ns = np.concatenate([i[0] for i in index])
        offsets = np.concatenate([i[1] for i in index])
        order = np.argsort(offsets, kind="stable")  # file order inside the chunk
        ordered = offsets[order]
        if ordered.size > 1 and bool(np.any(ordered[1:] == ordered[:-1])):
            return False
        self.offsets.append(ordered + base)
        self.log_ns.append(log_ns[order])
        self.limit.append(np.full(offsets.size, end, np.int64))
        self.chunks.append(chunk)
        self.size += int(offsets.size)
        return True

    @property
    def span(self) -> int:
        """Bytes of the file from the first chunk's data to the last one's end."""
        return self.chunks[-1].data_start + self.chunks[-1].data_len - self.chunks[0].data_start if self.chunks else 0


def _ros1_batches(
    bag: _Ros1Bag, conn_ids: set[int], progress: bool, label: str, events: list[Event]
) -> Iterator[RawBatch]:
    """Raw payloads of the connections ``conn_ids``, chunk by chunk in file order; problems go to ``events``.

    Uncompressed chunks are views of the file: their messages are located
    together, many chunks in one pass over the file's buffer.
    """
    wanted = [c for c in bag.chunks if not c.indexed or conn_ids & c.index.keys()]
    whole = np.frombuffer(bag.data, np.uint8)
    group = _Located()
    with Progress(len(wanted), label, progress) as bar:
        for chunk in wanted:
            bar.advance()
            index = [v for k, v in chunk.index.items() if k in conn_ids]
            mapped = chunk.indexed and chunk.compression == "none" and chunk.data_len == chunk.size
            if mapped and (not index or group.add(chunk, index, chunk.data_start, chunk.data_start + chunk.data_len)):
                if group.size >= LOCATE_GROUP or group.span >= GROUP_BYTES:
                    yield from _mapped_group(whole, group, bag=bag, label=label, events=events)
                    group = _Located()
                continue
            if group.size:  # keep file order: what was grouped goes first
                yield from _mapped_group(whole, group, bag=bag, label=label, events=events)
                group = _Located()
            try:
                buf = _decompress(bag, chunk)
            except (OSError, ValueError, EOFError, RuntimeError) as exc:
                lost: int | None = sum(int(v[0].size) for v in index) if chunk.indexed else None
                times = np.concatenate([v[0] for v in index]) if index else np.zeros(0, np.int64)
                t0, t1 = (int(times.min()), int(times.max())) if times.size else (None, None)
                events.append(
                    damage_event(
                        "corrupt",
                        f"{bag.path}: chunk at byte {chunk.pos} cannot be decompressed ({exc}); "
                        f"its {'unknown number of' if lost is None else lost} message(s) of {label} "
                        f"(record times {t0}..{t1} ns) were skipped",
                        t0,
                        t1,
                        byte=chunk.pos,
                        count=lost,
                    )
                )
                continue
            one = _Located()
            if chunk.indexed and (not index or one.add(chunk, index, 0, buf.size)):
                if index:
                    yield from _indexed_batch(buf, one, bag=bag, label=label, events=events)
                continue
            if chunk.indexed:
                events.append(_doubled_index_event(bag, chunk, index, label))
            batch = _scanned_batch(buf, bag=bag, chunk=chunk, conn_ids=conn_ids, label=label, events=events)
            if batch is not None:
                yield batch
    if group.size:
        yield from _mapped_group(whole, group, bag=bag, label=label, events=events)


def _doubled_index_event(bag: _Ros1Bag, chunk: _Chunk, index: Sequence[tuple[_I64, _I64]], label: str) -> Event:
    times = np.concatenate([v[0] for v in index])
    return damage_event(
        "corrupt",
        f"{bag.path}: chunk at byte {chunk.pos}: its index lists a message record twice, so the chunk's "
        f"records of {label} were read one by one instead",
        int(times.min()),
        int(times.max()),
        byte=chunk.pos,
        count=0,
    )


def _mapped_group(whole: _U8, group: _Located, *, bag: _Ros1Bag, label: str, events: list[Event]) -> Iterator[RawBatch]:
    """:func:`_indexed_batch` of uncompressed chunks read in the file's mapping, whose pages are let go after.

    The batch is not :attr:`RawBatch.mapped`, so it is compacted (copied) as soon
    as it is taken; when the consumer asks for the next one, the group's part of
    the mapping is no longer needed.
    """
    yield from _indexed_batch(whole, group, bag=bag, label=label, events=events)
    first, last = group.chunks[0], group.chunks[-1]
    release_pages(bag.data, first.data_start, last.data_start + last.data_len)


def _indexed_batch(buf: _U8, group: _Located, *, bag: _Ros1Bag, label: str, events: list[Event]) -> Iterator[RawBatch]:
    offsets = np.concatenate(group.offsets)
    log_ns = np.concatenate(group.log_ns)
    limit = np.concatenate(group.limit)
    starts, lengths, ok = _locate(buf, offsets, limit)
    if not np.all(ok):
        # Not a plain message record: parse those few one by one, as the format allows (an entry may
        # point at the connection record written just before its message). An entry that leads to a
        # message another entry already names is damage, not a second copy of it.
        taken = set(starts[ok].tolist())
        for i in np.flatnonzero(~ok).tolist():
            pos, end = int(offsets[i]), int(limit[i])
            try:
                while True:
                    fields, dstart, dlen, pos = _record(buf, pos, end)
                    if fields.get("op", b"\xff")[0] != _OP_CONN:
                        break
                if fields.get("op", b"\xff")[0] != _OP_MSG or dstart in taken:
                    raise ValueError("index points at a record that is not a message of its own")
                starts[i], lengths[i], ok[i] = dstart, dlen, True
                taken.add(dstart)
            except (EOFError, ValueError, KeyError, IndexError):
                continue
    if not np.all(ok):
        sizes = np.cumsum([0] + [o.size for o in group.offsets])
        for k, chunk in enumerate(group.chunks):
            bad = log_ns[sizes[k] : sizes[k + 1]][~ok[sizes[k] : sizes[k + 1]]]
            if not bad.size:
                continue
            events.append(
                damage_event(
                    "corrupt",
                    f"{bag.path}: chunk at byte {chunk.pos}: {bad.size} message record(s) of {label} are damaged "
                    f"(record times {int(bad.min())}..{int(bad.max())} ns) and were skipped",
                    int(bad.min()),
                    int(bad.max()),
                    byte=chunk.pos,
                    count=int(bad.size),
                )
            )
    yield RawBatch(buf, starts[ok], lengths[ok], log_ns[ok])


def _scanned_batch(
    buf: _U8, *, bag: _Ros1Bag, chunk: _Chunk, conn_ids: set[int], label: str, events: list[Event]
) -> RawBatch | None:
    """A chunk without index records (the bag was cut after it): walk its records."""
    starts: list[int] = []
    lengths: list[int] = []
    logs: list[int] = []
    try:
        for op, fields, dstart, dlen, _ in _records(buf):
            if op == _OP_CONN:
                c = _conn_from(fields, buf[dstart : dstart + dlen].tobytes())
                bag.conns.setdefault(c.conn, c)
            elif op == _OP_MSG and _u32f(fields, "conn") in conn_ids:
                t = fields["time"]
                starts.append(dstart)
                lengths.append(dlen)
                logs.append(_time(t))
    except (EOFError, ValueError, KeyError, IndexError) as exc:
        events.append(
            damage_event(
                "corrupt",
                f"{bag.path}: chunk at byte {chunk.pos} is damaged after {len(starts)} message(s) of {label} ({exc}); "
                "the rest of the chunk was skipped",
                logs[-1] if logs else None,
                byte=chunk.pos,
            )
        )
    if not starts:
        return None
    return RawBatch(buf, np.array(starts, np.int64), np.array(lengths, np.int64), np.array(logs, np.int64))


def _ros1_prepare(bag: _Ros1Bag) -> None:
    """Learn the connections of a bag cut before its index section from its chunks."""
    if bag.complete and bag.conns:
        return
    for chunk in bag.chunks:
        try:
            buf = _decompress(bag, chunk)
            for op, fields, dstart, dlen, _ in _records(buf):
                if op == _OP_CONN:
                    c = _conn_from(fields, buf[dstart : dstart + dlen].tobytes())
                    bag.conns.setdefault(c.conn, c)
        except (OSError, ValueError, EOFError, RuntimeError, KeyError, IndexError):
            continue
        finally:
            release_pages(bag.data, chunk.data_start, chunk.data_start + chunk.data_len)  # read once, let go
    if not bag.conns:
        detail = "; ".join(d.reason for d in bag.damage) or "no connection records"
        raise InputError(f"{bag.path}: expected connection records describing the topics, found none ({detail})")


def _ros1_deserializer(path: Path, conns: Sequence[_Conn]) -> Deserializer:
    """The deserializer of a topic's connections; their md5 sum says whether the fixed layout may be trusted.

    Raises:
        InputError: connections that define the topic's type differently (one decoder cannot read them all).
    """
    kinds = {c.md5sum or c.definition for c in conns}  # the md5 sums the definition up, when there is one
    if len(kinds) > 1:
        raise InputError(
            f"{path}: topic {conns[0].topic}: expected its {len(conns)} connections to share one message "
            f"definition, found {len(kinds)} different ones"
        )
    conn = conns[0]
    standard = conn.md5sum in ("", ROS1_IMU_MD5)
    return Deserializer(conn.msgtype, "ros1", conn.definition, "msg", ros1=True, standard=standard)


class Ros1Bag(Container):
    """A ROS 1 bag as a :class:`~imuprop.readers.container.Container`."""

    format = "ros1"
    listed_by = "the bag's index"

    def __init__(self, bag: _Ros1Bag) -> None:
        self._bag = bag
        self.source = str(bag.path)

    @classmethod
    def open(cls, path: Path) -> Ros1Bag:
        """Open the bag and learn its connections (from its chunks when the index section is missing).

        Raises:
            InputError: not a ROS 1 bag, or no connection records in it.
        """
        bag = _open_ros1(path)
        _ros1_prepare(bag)
        return cls(bag)

    def _conns(self, topic: str) -> list[_Conn]:
        return [c for c in self._bag.conns.values() if c.topic == topic]

    def _ids(self, topic: str) -> set[int]:
        return {c.conn for c in self._conns(topic)}

    def streams(self) -> list[TopicInfo]:
        """The topics, with counts and spans from the index (section or records)."""
        return _ros1_topics(self._bag)

    def listed(self, topic: TopicInfo) -> int | None:
        """Messages of ``topic`` the index section lists (``None`` without one)."""
        return self._bag.listed(self._ids(topic.name))

    def deserializer(self, topic: TopicInfo) -> Deserializer:
        """The decoder of ``topic`` (see :func:`_ros1_deserializer`)."""
        return _ros1_deserializer(self._bag.path, self._conns(topic.name))

    def damage(self, topic: str | None) -> list[Event]:
        """One event per damaged range of the bag touching ``topic`` (any, when ``None``)."""
        return self._bag.events(None if topic is None else self._ids(topic), topic or "any topic")

    def batches(
        self, topic: TopicInfo, events: list[Event], *, progress: bool, deserializer: Deserializer | None = None
    ) -> Iterator[RawBatch]:
        """Raw payloads of ``topic``, chunk by chunk (see :func:`_ros1_batches`)."""
        return _ros1_batches(self._bag, self._ids(topic.name), progress, topic.name, events)

    def meta(self, topic: TopicInfo) -> dict[str, Any]:
        """The md5 sum of ``topic``'s type as the bag gives it."""
        return {"md5sum": self._conns(topic.name)[0].md5sum}


__all__ = ["Ros1Bag"]
