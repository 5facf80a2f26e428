"""ROS 1 bags (``.bag``) and ROS 2 bags (``metadata.yaml`` + sqlite3 or MCAP, or a bare ``.db3``).

ROS 1: the file is walked record by record (bag header, chunks, the index
records after each chunk, connections, chunk infos); only chunks holding the
chosen topic are decompressed, and inside a chunk the messages are located
from the index records and cut out with numpy. A bag cut short or damaged is
read up to the damage: every intact chunk is kept and the rest is reported as
a ``truncated`` or ``corrupt`` event. ROS 2: rosbags opens the bag (metadata,
topics, embedded definitions); sqlite3 payloads are fetched in batches from
rosbags' own database connection, MCAP files go through
:mod:`imuprop.readers.mcap`. Types without an embedded definition are decoded
with the ROS 2 Humble type store (``sensor_msgs/Imu`` is the same in every
distribution).
"""

from __future__ import annotations

import functools
import itertools
import mmap
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import InputError
from imuprop.model import Event, GyroStream, OrientationSeries
from imuprop.progress import Progress
from imuprop.readers import ReadOptions
from imuprop.readers.imu_codec import (
    ROS1_IMU_MD5,
    DecodedBatch,
    Deserializer,
    RawBatch,
    TopicInfo,
    assemble_stream,
    check_time_source,
    choose_imu_topic,
    damage_event,
    decode_batch,
    decode_batches,
    decompress,
    decompress_prefix,
    gather_rows,
    orientation_series,
    release_pages,
)

_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]
_NO_INDEX = "no index section"
_F = TypeVar("_F", bound=Callable[..., Any])
_OP_MSG, _OP_BAGHEADER, _OP_IDX, _OP_CHUNK, _OP_CHUNKINFO, _OP_CONN = 2, 3, 4, 5, 6, 7
_MAGIC = b"#ROSBAG V2.0\n"
_SQL_BATCH = 65536
#: Row ids per aggregated query: results of a few MB stay in cache (16 k rows read ~1.5x faster than 64 k).
_SQL_RANGE = 16384


# --- ROS 1 ----------------------------------------------------------------------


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

    def listed(self, conn_ids: set[int]) -> int | None:
        """Messages of ``conn_ids`` the index section lists (``None`` without one)."""
        if not self.complete:
            return None
        return sum(n for info in self.infos for c, n in info.counts.items() if c in conn_ids)

    def events(self, conn_ids: set[int] | None, label: str) -> list[Event]:
        """One event per damaged range that touches ``conn_ids`` (every connection when ``None``)."""
        return [e for d in self.damage if (e := _damage_event(self, d, conn_ids, label)) is not None]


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
        with_index = [c for c in bag.chunks if c.index]
        last = [int(v[0].max()) for v in with_index[-1].index.values() if v[0].size] if with_index else []
        bag.damage.append(_Damage("truncated", size, size, _NO_INDEX, [], max(last) if last else None))
    return bag


def _walk(bag: _Ros1Bag, pos: int, end: int) -> bool:
    """Read the chunk and index records from ``pos`` to ``end``; damaged ranges are skipped and recorded.

    Returns whether an index section the header does not point to was reached.

    After a damaged record, reading resumes at the next chunk (see
    :func:`_next_chunk`), so one bad record costs only the chunk it is in.
    """
    data, chunks = bag.data, bag.chunks
    while pos < end:
        start = pos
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
                    f"; the file ends inside this {chunk.compression} chunk, {expanded} of its {chunk.size} bytes "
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
        yield fields.get("op", b"\xff")[0], fields, dstart, dlen, at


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
    per: dict[str, list[Any]] = {}
    for c in bag.conns.values():
        entry = per.setdefault(c.topic, [c.msgtype, 0, None, None])
        listed = bag.listed({c.conn})
        if listed is not None:
            entry[1] += listed
        for chunk in bag.chunks:
            if c.conn in chunk.index:
                log_ns = chunk.index[c.conn][0]
                entry[1] += int(log_ns.size) if listed is None else 0
                if log_ns.size:
                    lo, hi = int(log_ns.min()), int(log_ns.max())
                    entry[2] = lo if entry[2] is None else min(entry[2], lo)
                    entry[3] = hi if entry[3] is None else max(entry[3], hi)
    return [TopicInfo(name, t, n, t0, t1, "ros1") for name, (t, n, t0, t1) in sorted(per.items())]


@dataclass
class _Located:
    """Message records of one or more chunks sharing a buffer, waiting to be located."""

    offsets: list[_I64] = field(default_factory=list)  # record offsets in the buffer
    log_ns: list[_I64] = field(default_factory=list)
    limit: list[_I64] = field(default_factory=list)  # end of each record's chunk in the buffer
    chunks: list[_Chunk] = field(default_factory=list)
    size: int = 0

    def add(self, chunk: _Chunk, index: Sequence[tuple[_I64, _I64]], base: int, end: int) -> None:
        log_ns = np.concatenate([i[0] for i in index])
        offsets = np.concatenate([i[1] for i in index])
        order = np.argsort(offsets, kind="stable")  # file order inside the chunk
        self.offsets.append(offsets[order] + base)
        self.log_ns.append(log_ns[order])
        self.limit.append(np.full(offsets.size, end, np.int64))
        self.chunks.append(chunk)
        self.size += int(offsets.size)

    @property
    def span(self) -> int:
        """Bytes of the file from the first chunk's data to the last one's end."""
        return self.chunks[-1].data_start + self.chunks[-1].data_len - self.chunks[0].data_start if self.chunks else 0


#: Messages of uncompressed chunks located in one numpy pass, at most.
_LOCATE_GROUP = 65536
#: Bytes of the file one such pass spans, at most (bounds what the mapping holds in memory).
_GROUP_BYTES = 16 << 20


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
            if chunk.indexed and chunk.compression == "none" and chunk.data_len == chunk.size:
                if index:
                    group.add(chunk, index, chunk.data_start, chunk.data_start + chunk.data_len)
                if group.size >= _LOCATE_GROUP or group.span >= _GROUP_BYTES:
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
            if chunk.indexed:
                if index:
                    one = _Located()
                    one.add(chunk, index, 0, buf.size)
                    yield from _indexed_batch(buf, one, bag=bag, label=label, events=events)
            else:
                batch = _scanned_batch(buf, bag=bag, chunk=chunk, conn_ids=conn_ids, label=label, events=events)
                if batch is not None:
                    yield batch
    if group.size:
        yield from _mapped_group(whole, group, bag=bag, label=label, events=events)


def _mapped_group(
    whole: _U8, group: _Located, *, bag: _Ros1Bag, label: str, events: list[Event]
) -> Iterator[RawBatch]:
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
        # Not a plain message record: parse those few one by one, as the format allows.
        for i in np.flatnonzero(~ok).tolist():
            pos, end = int(offsets[i]), int(limit[i])
            try:
                while True:
                    fields, dstart, dlen, pos = _record(buf, pos, end)
                    if fields.get("op", b"\xff")[0] != _OP_CONN:
                        break
                if fields.get("op", b"\xff")[0] != _OP_MSG:
                    raise ValueError("index points at a record that is not a message")
                starts[i], lengths[i], ok[i] = dstart, dlen, True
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
    if not bag.conns:
        detail = "; ".join(d.reason for d in bag.damage) or "no connection records"
        raise InputError(f"{bag.path}: expected connection records describing the topics, found none ({detail})")


def _ros1_deserializer(conn: _Conn) -> tuple[Deserializer, bool]:
    return Deserializer(conn.msgtype, "ros1", conn.definition, "msg", ros1=True), conn.md5sum in ("", ROS1_IMU_MD5)


# --- ROS 2 ----------------------------------------------------------------------


@dataclass
class _Sqlite:
    """One sqlite3 storage file opened directly, without counting its rows."""

    path: Path
    db: Any  # apsw.Connection
    topic_ids: dict[str, list[int]]


@dataclass
class _SqliteBag:
    """A ROS 2 sqlite3 bag (directory or bare ``.db3``) on the fast path.

    Opened here rather than by rosbags, whose reader counts every topic's rows
    (a scan of the whole table) before the first message is read.
    """

    path: Path
    files: list[_Sqlite]
    topics: list[TopicInfo]  # counts from metadata.yaml; 0 for a bare .db3 (nothing lists them)
    definitions: dict[str, tuple[str, str]]  # msgtype → (text, msg|idl)
    listed: bool

    def close(self) -> None:
        for f in self.files:
            f.db.close()

    def detailed(self, topic: TopicInfo) -> TopicInfo:
        """``topic`` with its record-time span (and its count, when nothing lists it): a scan of the table."""
        count, t0, t1 = 0, None, None
        for f in self.files:
            ids = f.topic_ids.get(topic.name, [])
            if ids:
                n, lo, hi = _topic_span(self.path, f.path, f.db, ids, topic.name)
                count += n
                if lo is not None and hi is not None:
                    t0 = lo if t0 is None else min(t0, lo)
                    t1 = hi if t1 is None else max(t1, hi)
        return TopicInfo(topic.name, topic.msgtype, topic.count if self.listed else count, t0, t1, "cdr")


def _sqlite_metadata(path: Path) -> tuple[list[Path], dict[str, TopicInfo]] | None:
    """Storage files and listed topics of an uncompressed sqlite3 bag directory (``None``: anything else)."""
    topics: dict[str, TopicInfo] = {}
    try:
        info = _load_metadata(path)
        plain = (info.get("compression_mode") or "none").lower() == "none"
        if info["storage_identifier"] != "sqlite3" or int(info["version"]) > 9 or not plain:
            return None
        files = [path / Path(str(x)).name for x in info["relative_file_paths"]]
        for t in info["topics_with_message_count"]:
            meta = t["topic_metadata"]
            if meta["serialization_format"] != "cdr":
                return None
            name = meta["name"]
            count = int(t["message_count"]) + (topics[name].count if name in topics else 0)
            topics[name] = TopicInfo(name, normalize_type(meta["type"]), count, encoding="cdr")
    except Exception:
        return None
    return files, topics


def _sqlite_connect(file: Path) -> Any:
    """A read-only connection to a storage file that nothing writes to any more."""
    import apsw

    db = apsw.Connection(f"file:{file}?immutable=1", flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI)
    # Pages read through a mapping rather than copied into sqlite's cache: a quarter less time per scan.
    db.execute(f"PRAGMA mmap_size = {_SQL_MMAP_BYTES}")
    return db


#: Bytes of a storage file sqlite may map at once.
_SQL_MMAP_BYTES = 1 << 40


def _sqlite_file(file: Path, topics: dict[str, TopicInfo] | None, definitions: dict[str, tuple[str, str]]) -> _Sqlite:
    """Open one storage file; its topics go into ``topics`` (when given) and its definitions into ``definitions``.

    Raises:
        ValueError: not the usual layout (rosbags' reader is then asked instead).
    """
    if not file.is_file():
        raise ValueError("missing storage file")
    db = _sqlite_connect(file)
    out = _Sqlite(file, db, {})
    try:
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        encoding = db.execute("PRAGMA encoding").fetchone()
        if not {"messages", "topics"} <= tables or encoding is None or encoding[0] != "UTF-8":
            raise ValueError("not the usual layout")
        for tid, name, msgtype, fmt in db.execute("SELECT id, name, type, serialization_format FROM topics"):
            if fmt != "cdr":
                raise ValueError("not cdr")
            out.topic_ids.setdefault(name, []).append(int(tid))
            if topics is not None and name not in topics:
                topics[name] = TopicInfo(name, normalize_type(msgtype), 0, encoding="cdr")
        if "message_definitions" in tables:
            query = "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
            for msgtype, encoding, text in db.execute(query):
                if text and encoding in ("ros2msg", "ros2idl"):
                    definitions.setdefault(normalize_type(msgtype), (text, encoding[4:]))
    except BaseException:
        db.close()
        raise
    return out


def _sqlite_fast(path: Path) -> _SqliteBag | None:
    """Open an uncompressed sqlite3 bag directly; ``None`` when rosbags' reader should (anything unusual).

    Everything refused here (compression, other storage, old schemas, damaged
    metadata) goes to rosbags' reader, which reads it or says what is wrong.
    """
    if path.is_dir():
        found = _sqlite_metadata(path)
        if found is None:
            return None
        files, topics = found
    else:
        files, topics = [path], {}
    opened: list[_Sqlite] = []
    definitions: dict[str, tuple[str, str]] = {}
    try:
        for file in files:
            opened.append(_sqlite_file(file, None if path.is_dir() else topics, definitions))
    except Exception:
        for f in opened:
            f.db.close()
        return None
    return _SqliteBag(path, opened, sorted(topics.values(), key=lambda t: t.name), definitions, path.is_dir())


def normalize_type(msgtype: str) -> str:
    """``pkg/msg/Name`` for ``pkg/Name`` or ``pkg/msg/Name``."""
    from rosbags.typesys.msg import normalize_msgtype

    return str(normalize_msgtype(msgtype))


#: The query plan the aggregated read relies on: a scan of a rowid range, in rowid order.
_ROWID_RANGE = "USING INTEGER PRIMARY KEY"


def _sqlite_decoded(
    bag: _SqliteBag, topic: str, progress: bool, decode: Callable[[RawBatch], DecodedBatch]
) -> Iterator[DecodedBatch]:
    """The topic's messages decoded, :data:`_SQL_RANGE` row ids at a time, each range fetched as one blob.

    sqlite concatenates the payloads (and writes their record times as
    decimal text) itself, so no Python object is made per message. The rows of
    a range come in row-id order, which the query plan is checked for. When
    every payload of a range has the length of the topic's first one (one
    ``frame_id``, the usual case) the lengths are not fetched at all; a range
    that holds other lengths is fetched again with them. :data:`_SQL_THREADS`
    threads, with a connection each, query and ``decode`` ranges in turn (sqlite
    and numpy's loops let go of the interpreter while they work); the ranges
    are yielded in order.
    """
    import apsw

    jobs: list[tuple[_SqlQueries, int]] = []
    try:
        for f in bag.files:
            queries = _sql_queries(f, topic)
            if queries is not None:
                jobs += [(queries, first) for first in range(queries.lo, queries.hi + 1, _SQL_RANGE)]
    except apsw.Error as exc:
        raise InputError(f"{bag.path}: the sqlite3 database is damaged: {exc}") from None
    threads = min(_SQL_THREADS, len(jobs))

    def work(db: Any, q: _SqlQueries, first: int) -> DecodedBatch | None:
        batch = _range_batch(bag, q, first, topic, _sql_range(db, q, first))
        return None if batch is None else decode(batch)

    workers = [_SqlWorker(jobs[k::threads], work, own_connection=k > 0) for k in range(threads)]
    read = 0
    try:
        with Progress(len(jobs), topic, progress) as bar:
            for k, (queries, _first) in enumerate(jobs):
                bar.advance()
                kind, value = workers[k % threads].results.get()
                if kind == "error":
                    raise InputError(
                        f"{bag.path}: the sqlite3 database {queries.file.path.name} is damaged after {read} "
                        f"message(s) of {topic}: {value}"
                    ) from None
                if kind == "raise":
                    raise value
                if value is not None:
                    read += value.size
                    yield value
    finally:
        for w in workers:
            w.close()


def _range_batch(
    bag: _SqliteBag, q: _SqlQueries, first: int, topic: str, fetched: tuple[Any, ...]
) -> RawBatch | None:
    """The payloads :func:`_sql_range` fetched as a batch (``None``: the range holds none of the topic).

    Raises:
        InputError: record times that are not integers, or lengths that do not add up.
    """
    buf, lengths_or_text, times_text, count = fetched
    if buf is None:
        return None
    log_ns = _decimal_i64(times_text, count)
    if log_ns is None:
        _refuse_timestamps(bag.path, q.file.path, q.ids, topic, first)
    lengths = lengths_or_text if isinstance(lengths_or_text, np.ndarray) else _decimal_i64(lengths_or_text, count)
    if lengths is None or log_ns is None or int(lengths.sum()) != buf.size:
        raise InputError(
            f"{q.file.path}: message rows {first}.. of {topic} do not add up: {count} rows, {buf.size} bytes of payload"
        )
    starts = np.zeros(lengths.size, np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    return RawBatch(buf, starts, lengths, log_ns, dense=True)


#: Threads querying a sqlite3 bag at once.
_SQL_THREADS = 2


@dataclass(frozen=True)
class _SqlQueries:
    """The queries reading one topic of one storage file, range by range."""

    file: _Sqlite
    ids: list[int]
    general: str  # payloads, their lengths and record times
    fixed: str  # payloads of one length (the first argument), record times, count, rows of other lengths
    first_length: int | None
    lo: int
    hi: int


def _sql_queries(f: _Sqlite, topic: str) -> _SqlQueries | None:
    """The queries for ``topic`` in ``f`` (``None``: no rows of it); the query plan is checked."""
    ids = f.topic_ids.get(topic, [])
    if not ids:
        return None
    marks = ",".join("?" * len(ids))
    where = f"FROM messages WHERE id >= ? AND id < ? AND topic_id IN ({marks})"
    # Decimal text, parsed by numpy: cheaper in sqlite than printf() and exact for int64.
    times = "CAST(group_concat(timestamp) AS BLOB)"
    lengths_text = "CAST(group_concat(length(CAST(data AS BLOB))) AS BLOB)"
    general = f"SELECT CAST(group_concat(data, '') AS BLOB), {lengths_text}, {times}, count(*) {where}"
    other_lengths = "sum(length(CAST(data AS BLOB)) != ?)"
    fixed = f"SELECT CAST(group_concat(data, '') AS BLOB), {times}, count(*), {other_lengths} {where}"
    plan = " ".join(str(r[-1]) for r in f.db.execute(f"EXPLAIN QUERY PLAN {general}", [0, 1, *ids]))
    if _ROWID_RANGE not in plan:
        raise InputError(f"{f.path}: unexpected query plan for reading messages in order: {plan}")
    # Two subqueries: sqlite finds a lone MIN or MAX of the rowid in the b-tree, both together by a scan.
    lo, hi = f.db.execute("SELECT (SELECT MIN(id) FROM messages), (SELECT MAX(id) FROM messages)").fetchone()
    if lo is None:
        return None
    row = f.db.execute(f"SELECT length(CAST(data AS BLOB)) FROM messages WHERE topic_id IN ({marks}) LIMIT 1", ids)
    first_length = next(iter(row), (None,))[0]
    return _SqlQueries(f, ids, general, fixed, first_length, int(lo), int(hi))


def _sql_range(db: Any, q: _SqlQueries, first: int) -> tuple[_U8 | None, _I64 | bytes, bytes, int]:
    """Payloads, lengths (decimal text when not all alike) and record times (decimal text) of a range of rows.

    The range is the topic's rows with ids ``first`` .. ``first + _SQL_RANGE - 1``;
    the last item is their count.
    """
    args = [first, first + _SQL_RANGE, *q.ids]
    if q.first_length is not None:
        blob, times_text, count, other = db.execute(q.fixed, [q.first_length, *args]).fetchone()
        if blob is not None and not other:
            return np.frombuffer(blob, np.uint8), np.full(int(count), int(q.first_length), np.int64), times_text, count
    blob, lengths_text, times_text, count = db.execute(q.general, args).fetchone()
    if blob is None:
        return None, np.zeros(0, np.int64), b"", 0
    return np.frombuffer(blob, np.uint8), lengths_text, times_text, count


def _decimal_i64(text: bytes, count: int) -> _I64 | None:
    """``count`` comma-separated decimal integers as ``int64``; ``None`` when the text is anything else.

    numpy stops at the first thing that is not an integer (numpy 2 raises,
    older versions warn and return what came before): the count tells.
    """
    try:
        values = np.fromstring(text, dtype=np.int64, sep=",")
    except ValueError:
        return None
    return values if values.size == count else None


class _SqlWorker:
    """A thread running ``work(connection, queries, first)`` for its jobs in order, one result each on :attr:`results`.

    Results are ``("batch", value)``, or ``("error", exc)`` for a sqlite error and
    ``("raise", exc)`` for any other, after which the thread stops.
    """

    def __init__(
        self, jobs: list[tuple[_SqlQueries, int]], work: Callable[..., Any], *, own_connection: bool
    ) -> None:
        import queue
        import threading

        self.results: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=2)
        self._stop = threading.Event()
        self._jobs = jobs
        self._work = work
        self._own = own_connection
        self._thread = threading.Thread(target=self._run, name="sqlite-fetch", daemon=True)
        self._thread.start()

    def _put(self, item: tuple[str, Any]) -> bool:
        import queue

        while not self._stop.is_set():
            try:
                self.results.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _run(self) -> None:
        import apsw

        opened: dict[Path, Any] = {}
        try:
            for q, first in self._jobs:
                db = q.file.db
                if self._own:
                    if q.file.path not in opened:
                        opened[q.file.path] = _sqlite_connect(q.file.path)
                    db = opened[q.file.path]
                if not self._put(("batch", self._work(db, q, first))):
                    return
        except apsw.Error as exc:
            self._put(("error", exc))
        except BaseException as exc:  # handed to the reading thread, which raises it
            self._put(("raise", exc))
        finally:
            for db in opened.values():
                db.close()

    def close(self) -> None:
        """Stop and wait for the thread."""
        self._stop.set()
        self._thread.join()


def _sqlite_fast_read(bag: _SqliteBag, options: ReadOptions) -> tuple[Any, ...]:
    """``chosen, arrays, log_ns, failed, types`` of the IMU topic of a bag opened by :func:`_sqlite_fast`."""
    topics = bag.topics
    if options.topic is None and sum(t.is_imu for t in topics) > 1:
        topics = [bag.detailed(t) if t.is_imu else t for t in topics]  # the error names each one's rate
    chosen = choose_imu_topic(str(bag.path), topics, options.topic)
    text, dfmt = bag.definitions.get(chosen.msgtype, ("", ""))
    des = Deserializer(chosen.msgtype, "cdr", text, dfmt)
    batches = _sqlite_decoded(bag, chosen.name, options.progress, lambda b: decode_batch(b, "cdr", des))
    arrays, log_ns, failed = decode_batches(batches, "cdr", des)
    return chosen, arrays, log_ns, failed, des.source


def _topic_span(bag: Path, file: Path, db: Any, ids: list[int], topic: str) -> tuple[int, int | None, int | None]:
    """Rows of ``topic`` in one storage file, and their first and last record time (a scan of the table).

    Raises:
        InputError: a record time that is not an integer.
    """
    query = (
        "SELECT COUNT(*), MIN(timestamp), MAX(timestamp), SUM(typeof(timestamp) != 'integer') "
        f"FROM messages WHERE topic_id IN ({','.join('?' * len(ids))})"
    )
    n, lo, hi, odd = db.execute(query, ids).fetchone()
    if odd:
        _refuse_timestamps(bag, file, ids, topic)
    return int(n), None if lo is None else int(lo), None if hi is None else int(hi)


def _refuse_timestamps(bag: Path, file: Path, ids: list[int], topic: str, first: int | None = None) -> None:
    """Name the first row of ``topic`` in ``file`` (of the range from row ``first``) whose record time is no integer.

    Raises:
        InputError: such a row (a text, blob or real timestamp), or none found
            though the record times could not be read.
    """
    span = "" if first is None else "id >= ? AND id < ? AND "
    query = (
        f"SELECT id, typeof(timestamp) FROM messages WHERE {span}"
        f"topic_id IN ({','.join('?' * len(ids))}) AND typeof(timestamp) != 'integer' LIMIT 1"
    )
    db = _sqlite_connect(file)  # the bag's own connection may be busy in a query thread
    try:
        found = db.execute(query, ([] if first is None else [first, first + _SQL_RANGE]) + ids).fetchall()
    finally:
        db.close()
    for row_id, kind in found:
        raise InputError(
            f"{bag}: expected integer record times in {file.name}, found a {kind} timestamp "
            f"in message row {row_id} of {topic}"
        )
    raise InputError(f"{bag}: the record times of message rows {first}.. of {topic} could not be read")


def _load_metadata(path: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag directory's metadata.yaml (libyaml's parser when present).

    Raises:
        Exception: whatever the file or the parser raises (callers that can do without it catch it).
    """
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    info = yaml.load((path / "metadata.yaml").read_text(), Loader=loader)["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise TypeError("rosbag2_bagfile_information is not a mapping")
    return info


def _lone_storage(path: Path) -> Path | None:
    """The one storage file of a ROS 2 bag directory that is read on its own, or ``None``.

    An MCAP file: from metadata.yaml when it is readable, else the directory's
    only ``.mcap`` (a recorder that crashed leaves the metadata unwritten or
    stale; the MCAP reader recovers what a cut file holds). A ``.db3``: the
    directory's only one when there is no metadata.yaml at all (sqlite3 keeps
    its rows intact; a damaged metadata.yaml is reported instead).
    """
    if not path.is_dir():
        return None
    try:
        info = _load_metadata(path)
        if info["storage_identifier"] != "mcap" or (info.get("compression_mode") or "none").lower() != "none":
            return None
        files = [path / Path(str(x)).name for x in info["relative_file_paths"]]
    except Exception:
        files = sorted(path.glob("*.mcap"))
        if not files and not (path / "metadata.yaml").exists():
            files = sorted(path.glob("*.db3"))
    return files[0] if len(files) == 1 and files[0].is_file() else None


def _bad_utf8_yaml(path: Path) -> bool:
    try:
        (path / "metadata.yaml").read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        return True
    except OSError:
        return False
    return False


def _ros2_open(path: Path) -> Any:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    try:
        reader = Reader(path)
        reader.open()
    except UnicodeDecodeError as exc:
        where = "metadata.yaml" if _bad_utf8_yaml(path) else "the bag's database"
        raise InputError(
            f"{path}: expected UTF-8 text in {where}, found byte 0x{exc.object[exc.start]:02x} "
            f"at position {exc.start} ({exc.reason})"
        ) from None
    except KeyError as exc:
        key = exc.args[0] if exc.args else "?"
        raise InputError(f"{path}: expected the key {key!r} in metadata.yaml, found it missing") from None
    except (ReaderError, FileNotFoundError, TypeError, ValueError) as exc:
        what = "ROS 2 bag directory" if path.is_dir() else "ROS 2 sqlite3 bag (.db3)"
        msg = str(exc) or type(exc).__name__
        if missing := re.search(r"metadata key is missing KeyError\((.+?)\)", msg):
            raise InputError(f"{path}: expected the key {missing[1]} in metadata.yaml, found it missing") from None
        yaml_error = exc.__context__
        if msg.startswith("Could not load YAML") and getattr(yaml_error, "problem", None):
            mark = getattr(yaml_error, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            problem = getattr(yaml_error, "problem", "")
            found = f"a syntax error{where} ({problem})"
            raise InputError(f"{path}: expected metadata.yaml in valid YAML, found {found}") from None
        raise InputError(f"{path}: expected a readable {what}, found a problem: {msg}") from None
    except Exception as exc:
        raise InputError(f"{path}: cannot open the ROS 2 bag: {type(exc).__name__}: {exc}") from None
    return reader


def _damage_as_input_error(func: _F) -> _F:
    """``func(path, ...)`` with errors of damaged storage as one-line InputErrors naming ``path``.

    A damaged sqlite3 database raises sqlite's own errors, or UnicodeDecodeError
    where a text column holds bytes that are not UTF-8, from any query.
    """

    @functools.wraps(func)
    def guarded(path: Path, *args: Any, **kwargs: Any) -> Any:
        import sqlite3

        import apsw

        try:
            return func(path, *args, **kwargs)
        except (apsw.Error, sqlite3.Error) as exc:
            raise InputError(
                f"{path}: expected a readable sqlite3 database, found it damaged ({type(exc).__name__}: {exc})"
            ) from None
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: expected UTF-8 text in the bag's records, found {exc.reason} ({exc})") from None

    return cast(_F, guarded)


def _ros2_storages(reader: Any) -> list[Any]:
    storage = reader.storage
    return list(getattr(storage, "storages", [storage]))


def _ros2_topics(reader: Any, times: bool = True) -> list[TopicInfo]:
    """Topics of an open ROS 2 bag; ``times`` adds each topic's first and last record time (a query each)."""
    out = []
    for name, info in sorted(reader.topics.items()):
        t0 = t1 = None
        for storage in _ros2_storages(reader) if times else ():
            db = getattr(storage, "dbconn", None)
            if db is None:
                import imuprop.readers.mcap as mcap_reader

                for t in mcap_reader.topics(mcap_reader.open_index(Path(storage.path))):
                    if t.name == name and t.t0_ns is not None and t.t1_ns is not None:
                        t0 = t.t0_ns if t0 is None else min(t0, t.t0_ns)
                        t1 = t.t1_ns if t1 is None else max(t1, t.t1_ns)
                continue
            ids = [c.id for c in storage.connections if c.topic == name]
            if not ids:
                continue
            _, lo, hi = _topic_span(Path(reader.path), Path(storage.path), db, ids, name)
            if lo is not None and hi is not None:
                t0 = lo if t0 is None else min(t0, lo)
                t1 = hi if t1 is None else max(t1, hi)
        if t0 is None and reader.message_count and times:
            t0, t1 = reader.start_time, reader.end_time - 1
        out.append(TopicInfo(name, info.msgtype or "?", int(info.msgcount), t0, t1, "cdr"))
    return out


def _sqlite_batches(path: Path, reader: Any, topic: str, progress: bool) -> Iterator[RawBatch]:
    import apsw

    read = 0
    per_message_zstd = reader.compression_mode == "message"
    total = sum(int(c.msgcount) for c in reader.connections if c.topic == topic)
    with Progress(max(total // _SQL_BATCH, 1), topic, progress) as bar:
        for storage in _ros2_storages(reader):
            ids = [c.id for c in storage.connections if c.topic == topic]
            if not ids:
                continue
            query = f"SELECT timestamp, data FROM messages WHERE topic_id IN ({','.join('?' * len(ids))}) ORDER BY id"
            try:
                cursor = iter(storage.dbconn.execute(query, ids))
                while rows := list(itertools.islice(cursor, _SQL_BATCH)):
                    bar.advance()
                    stamps, blobs = zip(*rows, strict=True)
                    log_ns = np.array(stamps, np.int64)
                    if per_message_zstd:
                        from backports import zstd

                        datas = [zstd.decompress(b) for b in blobs]
                    else:
                        datas = list(blobs)
                    lengths = np.fromiter(map(len, datas), np.int64, len(rows))
                    starts = np.zeros(len(rows), np.int64)
                    np.cumsum(lengths[:-1], out=starts[1:])
                    buf = np.frombuffer(b"".join(datas), np.uint8)
                    del rows, datas, blobs
                    read += len(starts)
                    yield RawBatch(buf, starts, lengths, log_ns)
            except apsw.Error as exc:
                raise InputError(
                    f"{path}: the sqlite3 database {Path(storage.path).name} is damaged after {read} "
                    f"message(s) of {topic}: {exc}"
                ) from None


def _ros2_batches(path: Path, reader: Any, topic: str, progress: bool, events: list[Event]) -> Iterator[RawBatch]:
    storages = _ros2_storages(reader)
    if all(getattr(s, "dbconn", None) is not None for s in storages):
        yield from _sqlite_batches(path, reader, topic, progress)
        return
    import imuprop.readers.mcap as mcap_reader

    if reader.compression_mode:
        mode = reader.compression_mode
        raise InputError(f"{path}: expected uncompressed MCAP storage files, found {mode} compression")
    for storage in storages:
        index = mcap_reader.open_index(Path(storage.path))
        events += index.events
        yield from mcap_reader.topic_batches(index, topic, progress, events)


def _ros2_connection(path: Path, reader: Any, topic: str) -> Any:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise InputError(f"{path}: expected topic {topic!r}, found {', '.join(sorted(reader.topics)) or 'none'}")
    conn = conns[0]
    fmt = getattr(conn.msgdef.format, "name", "NONE").lower()
    text = conn.msgdef.data if fmt in ("msg", "idl") else ""
    return conn, text, fmt


# --- the reader interface ---------------------------------------------------------


def _is_ros1(path: Path) -> bool:
    return path.is_file() and (path.suffix.lower() == ".bag" or path.name.lower().endswith(".bag.active"))


@_damage_as_input_error
def read(path: Path, options: ReadOptions) -> GyroStream:
    """The IMU stream of a ROS 1 bag, ROS 2 bag directory or bare ``.db3``.

    Args:
        path: the bag.
        options: ``topic``, ``time_source``, ``gyro_unit`` and ``progress`` apply.

    Returns:
        The stream in recorded order with header stamps (or record times) in
        ``t_ns``, the other clock in ``alt_t_ns`` and events for damaged parts
        and for messages the bag lists but does not hold.

    Raises:
        InputError: not a bag, no (or several) IMU topics, nothing readable.
    """
    check_time_source(options.time_source)
    source = str(path)
    if _is_ros1(path):
        bag = _open_ros1(path)
        _ros1_prepare(bag)
        chosen = choose_imu_topic(source, _ros1_topics(bag), options.topic)
        conns = [c for c in bag.conns.values() if c.topic == chosen.name]
        ids = {c.conn for c in conns}
        des, trusted = _ros1_deserializer(conns[0])
        all_events = bag.events(ids, chosen.name)
        batches = _ros1_batches(bag, ids, options.progress, chosen.name, all_events)
        arrays, log_ns, failed = decode_batches(batches, "ros1", des, trusted)
        fmt, listed, listed_by = "ros1", bag.listed(ids), "the bag's index"
        meta: dict[str, Any] = {"types": des.source, "md5sum": conns[0].md5sum}
    elif (fast := _sqlite_fast(path)) is not None:
        try:
            chosen, arrays, log_ns, failed, types = _sqlite_fast_read(fast, options)
        finally:
            fast.close()
        all_events = []
        fmt, listed, listed_by = "ros2", chosen.count if fast.listed else None, "metadata.yaml"
        meta = {"types": types}
    else:
        try:
            reader = _ros2_open(path)
        except InputError:
            if (lone := _lone_storage(path)) is None:
                raise
            if lone.suffix == ".db3":
                return read(lone, options)
            import imuprop.readers.mcap as mcap_reader

            return mcap_reader.read(lone, options)  # recovers what a cut or unindexed file holds
        try:
            topics = _ros2_topics(reader, times=False)
            if options.topic is None and sum(t.is_imu for t in topics) > 1:
                topics = _ros2_topics(reader)  # the error names each topic's rate
            chosen = choose_imu_topic(source, topics, options.topic)
            _conn, text, dfmt = _ros2_connection(path, reader, chosen.name)
            des = Deserializer(chosen.msgtype, "cdr", text, dfmt)
            all_events = []
            batches = _ros2_batches(path, reader, chosen.name, options.progress, all_events)
            arrays, log_ns, failed = decode_batches(batches, "cdr", des)
        finally:
            reader.close()
        fmt, listed, listed_by = "ros2", chosen.count, _ros2_lister(path)
        meta = {"types": des.source}
    return assemble_stream(
        source,
        fmt=fmt,
        topic=chosen.name,
        arrays=arrays,
        log_ns=log_ns,
        time_source=options.time_source,
        events=all_events,
        meta=meta,
        failed_log_ns=failed,
        listed=listed,
        listed_by=listed_by,
        gyro_unit=options.gyro_unit,
    )


def _ros2_lister(path: Path) -> str:
    return "metadata.yaml" if path.is_dir() else "the database's topics table"


@_damage_as_input_error
def read_orientation(path: Path, topic: str, options: ReadOptions) -> OrientationSeries:
    """An orientation topic (PoseStamped, QuaternionStamped, Odometry, Imu) of a bag.

    Args:
        path: ROS 1 bag, ROS 2 bag directory or ``.db3``.
        topic: the topic name.
        options: ``time_source`` (``header`` stamps or ``log`` record times).

    Returns:
        The series, with the bag's damage events for this topic on its clock.
    """
    source = str(path)
    if _is_ros1(path):
        bag = _open_ros1(path)
        _ros1_prepare(bag)
        info = next((t for t in _ros1_topics(bag) if t.name == topic), None)
        if info is None:
            raise InputError(f"{path}: expected topic {topic!r}, found {', '.join(t.name for t in _ros1_topics(bag))}")
        conns = [c for c in bag.conns.values() if c.topic == topic]
        ids = {c.conn for c in conns}
        des, _ = _ros1_deserializer(conns[0])
        events = bag.events(ids, topic)
        batches = _ros1_batches(bag, ids, options.progress, topic, events)
        if bag.listed(ids) is None:
            info = TopicInfo(info.name, info.msgtype, 0, info.t0_ns, info.t1_ns, info.encoding)  # nothing to compare
        return orientation_series(
            source,
            topic=info,
            batches=batches,
            deserialize=des,
            time_source=options.time_source,
            events=events,
            listed_by="the bag's index",
        )
    try:
        reader = _ros2_open(path)
    except InputError:
        if (lone := _lone_storage(path)) is None:
            raise
        if lone.suffix == ".db3":
            return read_orientation(lone, topic, options)
        import imuprop.readers.mcap as mcap_reader

        return mcap_reader.read_orientation(lone, topic, options)
    try:
        info = next((t for t in _ros2_topics(reader) if t.name == topic), None)
        if info is None:
            raise InputError(f"{path}: expected topic {topic!r}, found {', '.join(sorted(reader.topics))}")
        _, text, dfmt = _ros2_connection(path, reader, topic)
        des = Deserializer(info.msgtype, "cdr", text, dfmt)
        found: list[Event] = []
        batches = _ros2_batches(path, reader, topic, options.progress, found)
        return orientation_series(
            source,
            topic=info,
            batches=batches,
            deserialize=des,
            time_source=options.time_source,
            events=found,
            listed_by=_ros2_lister(path),
        )
    finally:
        reader.close()


@_damage_as_input_error
def describe(path: Path, options: ReadOptions) -> dict[str, Any]:
    """Topics of a bag (name, type, count, encoding, span, rate), for ``imuprop info``."""
    if _is_ros1(path):
        bag = _open_ros1(path)
        _ros1_prepare(bag)
        topics = _ros1_topics(bag)
        fmt = "ros1"
        events = [e.to_dict() for e in bag.events(None, "any topic")]
    elif (fast := _sqlite_fast(path)) is not None:
        try:
            topics = [fast.detailed(t) for t in fast.topics]
        finally:
            fast.close()
        fmt = "ros2"
        events = []
    else:
        try:
            reader = _ros2_open(path)
        except InputError:
            if (lone := _lone_storage(path)) is None:
                raise
            if lone.suffix == ".db3":
                return {**describe(lone, options), "path": str(path)}
            import imuprop.readers.mcap as mcap_reader

            return {**mcap_reader.describe(lone, options), "path": str(path), "format": "ros2"}
        try:
            topics = _ros2_topics(reader)
        finally:
            reader.close()
        fmt = "ros2"
        events = []
    return {
        "path": str(path),
        "format": fmt,
        "topics": [t.describe() for t in topics],
        "events": events,
    }


__all__ = ["describe", "read", "read_orientation"]
