"""ROS 2 bags: a folder with ``metadata.yaml`` and sqlite3 or MCAP storage, or a bare ``.db3``.

An uncompressed sqlite3 bag is opened directly and read in ranges of row ids,
sqlite concatenating each range's payloads, the ranges queried and decoded in
a few threads. Anything else (compressed bags, MCAP storage, old schemas) is
opened by rosbags' reader: sqlite3 payloads are then fetched in batches from
its connection, MCAP files go through :mod:`imuprop.readers.mcap`. A folder
without metadata.yaml (a recorder that died before writing it) is read from
its one storage file. Types without an embedded definition are decoded with
the ROS 2 Humble type store (``sensor_msgs/Imu`` is the same in every
distribution).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import InputError
from imuprop.model import Event
from imuprop.progress import Progress
from imuprop.readers.batches import DecodedBatch, RawBatch, decode_batch
from imuprop.readers.container import Container, TopicInfo, join_spans
from imuprop.readers.definitions import Deserializer

_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]
_SQL_BATCH = 65536
#: Row ids per aggregated query: results of a few MB stay in cache (16 k rows read ~1.5x faster than 64 k).
_SQL_RANGE = 16384


@dataclass
class _Sqlite:
    """One sqlite3 storage file opened directly, without counting its rows."""

    path: Path
    db: Any  # apsw.Connection
    topic_ids: dict[str, list[int]]


@dataclass
class SqliteBag(Container):
    """An uncompressed ROS 2 sqlite3 bag (directory or bare ``.db3``) opened directly, as a container.

    Opened here rather than by rosbags, whose reader counts every topic's rows
    (a scan of the whole table) before the first message is read. See
    :class:`~imuprop.readers.container.Container` for the methods.
    """

    path: Path
    files: list[_Sqlite]
    topics: list[TopicInfo]  # counts from metadata.yaml; 0 for a bare .db3 (nothing lists them)
    definitions: dict[str, tuple[str, str]]  # msgtype → (text, msg|idl)
    counted: bool  # metadata.yaml lists the counts
    format = "ros2"
    listed_by = "metadata.yaml"

    def __post_init__(self) -> None:
        self.source = str(self.path)

    def streams(self) -> list[TopicInfo]:
        """The topics, with counts from metadata.yaml (0 in a bare ``.db3``) and no spans."""
        return self.topics

    def listed(self, topic: TopicInfo) -> int | None:
        """Messages of ``topic`` metadata.yaml lists (``None`` for a bare ``.db3``)."""
        return topic.count if self.counted else None

    def deserializer(self, topic: TopicInfo) -> Deserializer:
        """The decoder of ``topic``, from the definitions the storage files embed."""
        text, dfmt = self.definitions.get(topic.msgtype, ("", ""))
        return Deserializer(topic.msgtype, "cdr", text, dfmt)

    def batches(
        self, topic: TopicInfo, events: list[Event], *, progress: bool, deserializer: Deserializer | None = None
    ) -> Iterator[RawBatch | DecodedBatch]:
        """Payloads of ``topic`` (:func:`_sqlite_decoded`), decoded in the query threads given a ``deserializer``."""
        des = deserializer
        decode = None if des is None else lambda b: decode_batch(b, "cdr", des)
        return _sqlite_decoded(self, topic.name, progress, decode)

    def close(self) -> None:
        """Close the storage files."""
        for f in self.files:
            f.db.close()

    def spanned(self, topic: TopicInfo) -> TopicInfo:
        """``topic`` with its record-time span (and its count, when nothing lists it): a scan of the table."""
        rows = [
            _topic_span(self.path, f.path, f.db, ids, topic.name)
            for f in self.files
            if (ids := f.topic_ids.get(topic.name, []))
        ]
        count = sum(n for n, _, _ in rows)
        t0, t1 = join_spans((lo, hi) for _, lo, hi in rows)
        return TopicInfo(topic.name, topic.msgtype, topic.count if self.counted else count, t0, t1, "cdr")


def _sqlite_metadata(path: Path) -> tuple[list[Path], dict[str, TopicInfo]] | None:
    """Storage files and listed topics of an uncompressed sqlite3 bag directory (``None``: anything else)."""
    topics: dict[str, TopicInfo] = {}
    try:
        info = _load_metadata(path)
        plain = (info.get("compression_mode") or "none").lower() == "none"
        if info["storage_identifier"] != "sqlite3" or int(info["version"]) > 9 or not plain:
            return None
        # Listed twice, a file would be read twice.
        files = list(dict.fromkeys(path / Path(str(x)).name for x in info["relative_file_paths"]))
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
    """A read-only connection to a storage file that nothing writes to any more.

    Opened as immutable (no locking, no journal) unless a write-ahead log lies
    beside it: a recorder stopped before checkpointing leaves its last rows
    there, and an immutable connection would not see them.
    """
    import apsw

    wal = _write_ahead_log(file)
    uri = f"file:{file}?mode=ro" if wal is not None else f"file:{file}?immutable=1"
    db = apsw.Connection(uri, flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI)
    if wal is not None:
        try:
            db.execute("PRAGMA schema_version").fetchall()  # reads the log's index
        except apsw.Error as exc:
            db.close()
            raise InputError(
                f"{file}: expected to read the rows in its write-ahead log {wal.name}, found that sqlite cannot "
                f"without writing {file.name}-shm beside it ({exc}); copy the bag to a writable folder"
            ) from None
    # Pages read through a mapping rather than copied into sqlite's cache: a quarter less time per scan.
    db.execute(f"PRAGMA mmap_size = {_SQL_MMAP_BYTES}")
    return db


def _write_ahead_log(file: Path) -> Path | None:
    """The non-empty ``-wal`` file beside a storage file (rows a recorder had not yet checkpointed), if any."""
    wal = file.with_name(file.name + "-wal")
    return wal if wal.is_file() and wal.stat().st_size > 0 else None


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


def _sqlite_fast(path: Path) -> SqliteBag | None:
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
    except Exception as exc:
        for f in opened:
            f.db.close()
        if isinstance(exc, InputError):
            raise  # a write-ahead log that cannot be read: rosbags' reader would not see its rows either
        return None
    return SqliteBag(path, opened, sorted(topics.values(), key=lambda t: t.name), definitions, path.is_dir())


def normalize_type(msgtype: str) -> str:
    """``pkg/msg/Name`` for ``pkg/Name`` or ``pkg/msg/Name``."""
    from rosbags.typesys.msg import normalize_msgtype

    return str(normalize_msgtype(msgtype))


#: The query plan the aggregated read relies on: a scan of a rowid range, in rowid order.
_ROWID_RANGE = "USING INTEGER PRIMARY KEY"


def _sqlite_decoded(
    bag: SqliteBag, topic: str, progress: bool, decode: Callable[[RawBatch], DecodedBatch] | None
) -> Iterator[RawBatch | DecodedBatch]:
    """The topic's messages, :data:`_SQL_RANGE` row ids at a time, each range fetched as one blob and decoded.

    sqlite concatenates the payloads (and writes their record times as
    decimal text) itself, so no Python object is made per message. The rows of
    a range come in row-id order, which the query plan is checked for. When
    every payload of a range has the length of the topic's first one (one
    ``frame_id``, the usual case) the lengths are not fetched at all; a range
    that holds other lengths is fetched again with them. :data:`_SQL_THREADS`
    threads, with a connection each, query and ``decode`` ranges in turn (sqlite
    and numpy's loops let go of the interpreter while they work); the ranges
    are yielded in order (raw, without ``decode``).
    """
    import apsw

    jobs: list[tuple[_SqlQueries, int, int]] = []
    try:
        for f in bag.files:
            queries = _sql_queries(f, topic)
            if queries is not None:
                jobs += [(queries, first, last) for first, last in _id_ranges(f.db, queries.lo, queries.hi)]
    except apsw.Error as exc:
        raise InputError(f"{bag.path}: the sqlite3 database is damaged: {exc}") from None
    threads = min(_SQL_THREADS, len(jobs))

    def work(db: Any, q: _SqlQueries, first: int, last: int) -> RawBatch | DecodedBatch | None:
        batch = _range_batch(bag, q, (first, last), topic, _sql_range(db, q, first, last))
        return batch if batch is None or decode is None else decode(batch)

    workers = [_SqlWorker(jobs[k::threads], work, own_connection=k > 0) for k in range(threads)]
    read = 0
    try:
        with Progress(len(jobs), topic, progress) as bar:
            for k, (queries, _first, _last) in enumerate(jobs):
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
                    read += value.size if isinstance(value, DecodedBatch) else int(value.starts.size)
                    yield value
    finally:
        for w in workers:
            w.close()


def _id_ranges(db: Any, lo: int, hi: int) -> list[tuple[int, int]]:
    """Row-id ranges ``(first, last)`` of at most :data:`_SQL_RANGE` ids covering the rows from ``lo`` to ``hi``.

    Each range starts at a row that exists (sqlite finds the next one in the
    b-tree), so holes in the ids cost nothing, however large.
    """
    out: list[tuple[int, int]] = []
    first: int | None = lo
    while first is not None:
        last = min(first + _SQL_RANGE - 1, hi)
        out.append((first, last))
        if last >= hi:
            break
        first = db.execute("SELECT MIN(id) FROM messages WHERE id > ?", [last]).fetchone()[0]
    return out


def _range_batch(
    bag: SqliteBag, q: _SqlQueries, span: tuple[int, int], topic: str, fetched: _Fetched
) -> RawBatch | None:
    """The payloads :func:`_sql_range` fetched as a batch (``None``: the range holds none of the topic).

    Raises:
        InputError: a record time that is not an integer, a row without a
            payload, or lengths that do not add up.
    """
    if fetched.odd_times:
        _refuse_timestamps(bag.path, q.file.path, q.ids, topic, span)
    if fetched.nulls:
        _refuse_null_payload(bag.path, q.file.path, q.ids, topic, span)
    buf, lengths_or_text, times_text, count = fetched.blob, fetched.lengths, fetched.times, fetched.count
    if buf is None:
        return None
    log_ns = _decimal_i64(times_text, count)
    if log_ns is None:
        _refuse_timestamps(bag.path, q.file.path, q.ids, topic, span)
    lengths = lengths_or_text if isinstance(lengths_or_text, np.ndarray) else _decimal_i64(lengths_or_text, count)
    if lengths is None or log_ns is None or int(lengths.sum()) != buf.size:
        raise InputError(
            f"{q.file.path}: message rows {span[0]}..{span[1]} of {topic} do not add up: {count} rows, "
            f"{buf.size} bytes of payload"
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
    where = f"FROM messages WHERE id >= ? AND id <= ? AND topic_id IN ({marks})"
    # Decimal text, parsed by numpy: cheaper in sqlite than printf() and exact for int64.
    times = "CAST(group_concat(timestamp) AS BLOB)"
    lengths_text = "CAST(group_concat(length(CAST(data AS BLOB))) AS BLOB)"
    # group_concat passes over NULLs, and text would be read as digits: both are counted to be refused.
    checks = "count(*), count(*) - count(data), sum(typeof(timestamp) != 'integer')"
    general = f"SELECT CAST(group_concat(data, '') AS BLOB), {lengths_text}, {times}, {checks} {where}"
    other_lengths = "sum(length(CAST(data AS BLOB)) != ?)"
    fixed = f"SELECT CAST(group_concat(data, '') AS BLOB), {times}, {checks}, {other_lengths} {where}"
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


@dataclass(frozen=True)
class _Fetched:
    """What one range query returned."""

    blob: _U8 | None  # the payloads, concatenated (None: no payload in the range)
    lengths: _I64 | bytes  # each payload's length, or their decimal text when not all alike
    times: bytes  # record times, decimal text
    count: int  # rows of the topic in the range
    nulls: int  # rows without a payload
    odd_times: int  # rows whose record time is not an integer


def _sql_range(db: Any, q: _SqlQueries, first: int, last: int) -> _Fetched:
    """Payloads, lengths and record times of the topic's rows with ids ``first`` .. ``last``."""
    args = [first, last, *q.ids]
    if q.first_length is not None:
        blob, times, count, nulls, odd, other = db.execute(q.fixed, [q.first_length, *args]).fetchone()
        if not count:
            return _Fetched(None, np.zeros(0, np.int64), b"", 0, 0, 0)  # other topics fill the range
        if not other and not nulls:
            lengths = np.full(int(count), int(q.first_length), np.int64)
            return _Fetched(_frombuffer(blob), lengths, times or b"", int(count), 0, int(odd or 0))
    blob, lengths_text, times, count, nulls, odd = db.execute(q.general, args).fetchone()
    return _Fetched(_frombuffer(blob), lengths_text or b"", times or b"", int(count), int(nulls), int(odd or 0))


def _frombuffer(blob: bytes | None) -> _U8 | None:
    return None if blob is None else np.frombuffer(blob, np.uint8)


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
    """A thread running ``work(connection, queries, first, last)`` for its jobs in order.

    Each job's result goes on :attr:`results`: ``("batch", value)``, or
    ``("error", exc)`` for a sqlite error and ``("raise", exc)`` for any
    other, after which the thread stops.
    """

    def __init__(
        self, jobs: list[tuple[_SqlQueries, int, int]], work: Callable[..., Any], *, own_connection: bool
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
            for q, first, last in self._jobs:
                db = q.file.db
                if self._own:
                    if q.file.path not in opened:
                        opened[q.file.path] = _sqlite_connect(q.file.path)
                    db = opened[q.file.path]
                if not self._put(("batch", self._work(db, q, first, last))):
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


def _first_row(file: Path, ids: list[int], condition: str, span: tuple[int, int] | None) -> list[tuple[Any, ...]]:
    """``(id, typeof(timestamp))`` of the first row of topics ``ids`` in ``file`` (in ``span``) where ``condition``."""
    within = "" if span is None else "id >= ? AND id <= ? AND "
    query = (
        f"SELECT id, typeof(timestamp) FROM messages WHERE {within}"
        f"topic_id IN ({','.join('?' * len(ids))}) AND {condition} ORDER BY id LIMIT 1"
    )
    db = _sqlite_connect(file)  # the bag's own connection may be busy in a query thread
    try:
        return list(db.execute(query, [*(span or ()), *ids]).fetchall())
    finally:
        db.close()


def _refuse_timestamps(bag: Path, file: Path, ids: list[int], topic: str, span: tuple[int, int] | None = None) -> None:
    """Name the first row of ``topic`` in ``file`` (of rows ``span``) whose record time is not an integer.

    Raises:
        InputError: such a row (a text, blob, real or NULL timestamp), or none
            found though the record times could not be read.
    """
    for row_id, kind in _first_row(file, ids, "typeof(timestamp) != 'integer'", span):
        raise InputError(
            f"{bag}: expected integer record times in {file.name}, found a {kind} timestamp "
            f"in message row {row_id} of {topic}"
        )
    where = "" if span is None else f" in rows {span[0]}..{span[1]}"
    raise InputError(f"{bag}: the record times of {topic}{where} could not be read")


def _refuse_null_payload(bag: Path, file: Path, ids: list[int], topic: str, span: tuple[int, int]) -> None:
    """Name the first row of ``topic`` in ``file`` (of rows ``span``) that holds no payload.

    Raises:
        InputError: always.
    """
    rows = _first_row(file, ids, "data IS NULL", span)
    where = f"message row {rows[0][0]}" if rows else f"rows {span[0]}..{span[1]}"
    raise InputError(f"{bag}: expected a payload in every message of {topic}, found NULL in {where} of {file.name}")


#: The largest metadata.yaml read.
_MAX_METADATA_BYTES = 16 << 20


def _load_metadata(path: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag directory's metadata.yaml (libyaml's parser when present).

    Raises:
        Exception: whatever the file or the parser raises (callers that can do without it catch it).
    """
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    meta = path / "metadata.yaml"
    if meta.stat().st_size > _MAX_METADATA_BYTES:  # a few kB normally: more is not a recorder's
        raise ValueError(f"metadata.yaml is {meta.stat().st_size} bytes, more than the {_MAX_METADATA_BYTES} read")
    info = yaml.load(meta.read_text(), Loader=loader)["rosbag2_bagfile_information"]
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


def _open_or_lone(path: Path) -> Any:
    """The bag opened by rosbags' reader, or the :class:`~pathlib.Path` of the one storage file to read alone.

    Raises:
        InputError: rosbags cannot open the bag and no lone storage file stands in for it.
    """
    try:
        reader = _ros2_open(path)
    except InputError:
        if (lone := _lone_storage(path)) is None:
            raise
        return lone
    files = [path] if path.is_file() else sorted(path.glob("*.db3"))
    if wal := next((w for f in files if (w := _write_ahead_log(f)) is not None), None):
        reader.close()
        raise InputError(
            f"{path}: expected a bag without rows in a write-ahead log, found {wal.name}, which rosbags' reader "
            "(used for compressed or unusual bags) does not read; checkpoint it first "
            f"(sqlite3 {wal.name[:-4]} 'PRAGMA wal_checkpoint')"
        )
    return reader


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
    # rosbags sums each topic's count from metadata.yaml only when asked (Reader.topics)
    if (odd := next((c for c in reader.connections if not isinstance(c.msgcount, int)), None)) is not None:
        reader.close()
        raise InputError(
            f"{path}: expected an integer message_count for topic {odd.topic} in metadata.yaml, found {odd.msgcount!r}"
        )
    return reader


def _ros2_storages(reader: Any) -> list[Any]:
    storage = reader.storage
    return list(getattr(storage, "storages", [storage]))


def _ros2_topic(reader: Any, name: str, times: bool) -> TopicInfo:
    """A topic of an open ROS 2 bag; ``times`` adds its first and last record time (a query per storage)."""
    spans: list[tuple[int | None, int | None]] = []
    for storage in _ros2_storages(reader) if times else ():
        db = getattr(storage, "dbconn", None)
        if db is None:
            from imuprop.readers.mcap import open_index, topics

            spans += [(t.t0_ns, t.t1_ns) for t in topics(open_index(Path(storage.path))) if t.name == name]
        elif ids := [c.id for c in storage.connections if c.topic == name]:
            spans.append(_topic_span(Path(reader.path), Path(storage.path), db, ids, name)[1:])
    t0, t1 = join_spans(spans)
    if t0 is None and reader.message_count and times:
        t0, t1 = reader.start_time, reader.end_time - 1
    info = reader.topics[name]
    return TopicInfo(name, info.msgtype or "?", int(info.msgcount), t0, t1, "cdr")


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
                    if not all(type(t) is int for t in stamps) or any(b is None for b in blobs):
                        k = next(k for k, (t, b) in enumerate(rows) if type(t) is not int or b is None)
                        t, b = rows[k]
                        found = "no payload (NULL)" if b is None else f"a {type(t).__name__} record time {t!r}"
                        raise InputError(
                            f"{path}: expected an integer record time and a payload in every message of {topic}, "
                            f"found {found} in message {read + k + 1} of {Path(storage.path).name}"
                        )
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


def _ros2_connection(path: Path, reader: Any, topic: str) -> tuple[str, str]:
    """The definition text of ``topic`` and its format (``msg``, ``idl``, or ``""`` with no text)."""
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise InputError(f"{path}: expected topic {topic!r}, found {', '.join(sorted(reader.topics)) or 'none'}")
    conn = conns[0]
    fmt = getattr(conn.msgdef.format, "name", "NONE").lower()
    return (conn.msgdef.data if fmt in ("msg", "idl") else ""), fmt


class Ros2Bag(Container):
    """A ROS 2 bag opened by rosbags' reader (compressed, MCAP storage, old schemas), as a container.

    See :class:`~imuprop.readers.container.Container` for the methods.
    """

    format = "ros2"

    def __init__(self, path: Path, reader: Any) -> None:
        self._path = path
        self._reader = reader
        self.source = str(path)
        self.listed_by = "metadata.yaml" if path.is_dir() else "the database's topics table"

    @classmethod
    def open(cls, path: Path) -> Container:
        """The bag at ``path``: opened directly when it is an uncompressed sqlite3 bag, else by rosbags.

        A folder rosbags cannot open whose one storage file stands in for it
        (see :func:`_lone_storage`) is that file, opened on its own.

        Raises:
            InputError: nothing readable as a ROS 2 bag.
        """
        if (fast := _sqlite_fast(path)) is not None:
            return fast
        reader = _open_or_lone(path)
        if not isinstance(reader, Path):
            return cls(path, reader)
        if reader.suffix == ".db3":
            return cls.open(reader)
        from imuprop.readers.mcap import McapFile  # it recovers what a cut or unindexed file holds

        return McapFile.open(reader)

    def streams(self) -> list[TopicInfo]:
        """The topics, with counts from the bag and no spans."""
        return [_ros2_topic(self._reader, name, times=False) for name in sorted(self._reader.topics)]

    def spanned(self, topic: TopicInfo) -> TopicInfo:
        """``topic`` with its first and last record time (a query per storage file)."""
        return _ros2_topic(self._reader, topic.name, times=True)

    def listed(self, topic: TopicInfo) -> int | None:
        """Messages of ``topic`` the bag lists."""
        return topic.count

    def deserializer(self, topic: TopicInfo) -> Deserializer:
        """The decoder of ``topic``, from the definition of its first connection."""
        return Deserializer(topic.msgtype, "cdr", *_ros2_connection(self._path, self._reader, topic.name))

    def batches(
        self, topic: TopicInfo, events: list[Event], *, progress: bool, deserializer: Deserializer | None = None
    ) -> Iterator[RawBatch]:
        """Payloads of ``topic`` (see :func:`_ros2_batches`)."""
        return _ros2_batches(self._path, self._reader, topic.name, progress, events)

    def close(self) -> None:
        """Close rosbags' reader."""
        self._reader.close()


__all__ = ["Ros2Bag", "SqliteBag"]
