"""Results as ROS 2 messages: a standalone ``.mcap`` file, or a ROS 2 bag folder (any path without a suffix).

Topics, each message stamped (header stamp and log time) with the log's own
sample time:

* ``/imuprop/<run>/orientation`` — ``geometry_msgs/msg/QuaternionStamped``, q_ib
  (frame ``world``), one per sample; ``<run>`` is the run's label with ``_``
  for ``/`` (``quat_exp_cubic``);
* ``/imuprop/<run>/drift_deg`` — ``std_msgs/msg/Float64``, the geodesic error in
  degrees at every sample that has one;
* ``/imuprop/reference/orientation`` — ``geometry_msgs/msg/QuaternionStamped``,
  the reference at the samples it covers;
* ``/imuprop/events`` — ``std_msgs/msg/String``, each event as its JSON object,
  at its start.

Payloads are CDR (``ros2msg`` schemas embedded in MCAP; the bag folder is written
by rosbags' writer). ``with_input`` copies every message of the input log
(bag, ROS 2 bag or MCAP) into the same file, so viewers show the results beside
the raw data: MCAP keeps each message as recorded (ROS 1 messages with their
``ros1msg`` schemas), a ROS 2 bag gets ROS 1 messages converted to CDR.
"""

from __future__ import annotations

import itertools
import json
import os
import struct
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import ConfigError, OutputError
from imuprop.outputs import atomic_path

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress

QUATERNION_TYPE = "geometry_msgs/msg/QuaternionStamped"
FLOAT_TYPE = "std_msgs/msg/Float64"
STRING_TYPE = "std_msgs/msg/String"
WORLD_FRAME = "world"
_CDR_LE = b"\x00\x01\x00\x00"


@dataclass(frozen=True)
class Topic:
    """One topic to write: its name, type, encoding and definition.

    Attributes:
        name: the topic.
        msgtype: ``pkg/msg/Type``.
        encoding: ``cdr`` or ``ros1``.
        schema_encoding: ``ros2msg``, ``ros2idl`` or ``ros1msg``.
        schema_name: the type as the schema names it (``pkg/Type`` for ROS 1).
        definition: the message definition text, dependencies included.
    """

    name: str
    msgtype: str
    encoding: str
    schema_encoding: str
    schema_name: str
    definition: str


#: ``(log time ns, topic index, payload)``
Message = tuple[int, int, bytes]
_INT64_MAX = 2**63 - 1
#: Messages a :class:`Batch` of a file's messages holds at most when it is written.
BATCH_MESSAGES = 1 << 16


@dataclass(frozen=True)
class Batch:
    """Messages as arrays: message i is on topic ``topic[i]`` at ``t_ns[i]`` (log time, ns).

    Its data is ``data[bounds[i, 0]:bounds[i, 1]]`` (``bounds`` ``(n, 2)``).
    """

    topic: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    data: NDArray[np.uint8]
    bounds: NDArray[np.int64]

    @classmethod
    def fixed(cls, t_ns: NDArray[np.int64], data: NDArray[np.uint8], size: int) -> Batch:
        """Messages of topic 0 whose data are ``size`` bytes each, one after another in ``data``."""
        starts = np.arange(t_ns.size, dtype=np.int64) * size
        return cls(np.zeros(t_ns.size, np.int64), t_ns, data, np.column_stack([starts, starts + size]))

    @classmethod
    def of(cls, messages: Sequence[Message]) -> Batch:
        """The messages of a list.

        Raises:
            ValueError: a log time past 2⁶³ − 1 ns (MCAP's are unsigned 64-bit; imuprop's stamps are int64).
        """
        times = [m[0] for m in messages]
        if times and max(times) > _INT64_MAX:
            raise ValueError(f"a message is logged at {max(times)} ns, past the 2^63 - 1 ns imuprop's stamps hold")
        lengths = np.array([len(m[2]) for m in messages], np.int64)
        ends = np.cumsum(lengths)
        data = np.frombuffer(b"".join(m[2] for m in messages), dtype=np.uint8)
        topic = np.array([m[1] for m in messages], np.int64)
        return cls(topic, np.array(times, np.int64), data, np.column_stack([ends - lengths, ends]))

    @staticmethod
    def joined(batches: Sequence[Batch]) -> Batch:
        """The messages of ``batches``, one batch after another."""
        shifts = np.cumsum([0] + [b.data.size for b in batches[:-1]])
        return Batch(
            np.concatenate([b.topic for b in batches]),
            np.concatenate([b.t_ns for b in batches]),
            np.concatenate([b.data for b in batches]),
            np.concatenate([b.bounds + shift for b, shift in zip(batches, shifts, strict=True)]),
        )

    def take(self, rows: NDArray[np.int64]) -> Batch:
        """Messages ``rows``, in that order, their data where it is."""
        return Batch(self.topic[rows], self.t_ns[rows], self.data, self.bounds[rows])

    def compact(self) -> Batch:
        """The same messages, their data gathered one after another into a buffer of their own."""
        lengths = self.bounds[:, 1] - self.bounds[:, 0]
        ends = np.cumsum(lengths)
        starts = ends - lengths
        src = np.arange(int(lengths.sum()), dtype=np.int64) + np.repeat(self.bounds[:, 0] - starts, lengths)
        return Batch(self.topic, self.t_ns, self.data[src], np.column_stack([starts, ends]))

    def payloads(self) -> list[bytes]:
        """Each message's data, one after another."""
        own = self.compact()
        data = own.data.tobytes()
        return [data[a:b] for a, b in own.bounds.tolist()]

    def messages(self) -> list[Message]:
        """One message after another."""
        return list(zip(self.t_ns.tolist(), self.topic.tolist(), self.payloads(), strict=True))


def run_topic(label: str) -> str:
    """The topic prefix of a run: ``/imuprop/quat_exp_cubic``."""
    return "/imuprop/" + label.replace("/", "_")


def _stamps(t_ns: NDArray[np.int64], what: str) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    if t_ns.size and int(t_ns.min()) < 0:
        raise OutputError(f"{what}: expected stamps at or after 0 ns for ROS messages, found {int(t_ns.min())}")
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


def encode_quaternions(
    t_ns: NDArray[np.int64], quat_wxyz: NDArray[np.float64], frame_id: str
) -> tuple[NDArray[np.uint8], int]:
    """``QuaternionStamped`` CDR payloads (little endian), one per row of ``(N, 4)`` wxyz, one after another.

    Returns them and the size of each.
    """
    frame = frame_id.encode() + b"\0"
    quat_at = 12 + len(frame) + (-(12 + len(frame)) % 8)  # offsets count from the end of the 4-byte header
    layout = np.dtype(
        {
            "names": ["enc", "sec", "nsec", "len", "frame", "q"],
            "formats": ["V4", "<i4", "<u4", "<u4", f"V{len(frame)}", ("<f8", 4)],
            "offsets": [0, 4, 8, 12, 16, 4 + quat_at],
        },
        align=False,
    )
    sec, nsec = _stamps(t_ns, "orientation")
    rows = np.zeros(t_ns.size, dtype=layout)
    rows["enc"] = np.void(_CDR_LE)
    rows["sec"], rows["nsec"], rows["len"] = sec, nsec, len(frame)
    rows["frame"] = np.void(frame)
    rows["q"] = np.asarray(quat_wxyz, dtype=np.float64)[:, [1, 2, 3, 0]]
    size = 4 + quat_at + 32
    raw = np.ascontiguousarray(rows).view(np.uint8).reshape(t_ns.size, layout.itemsize)[:, :size]
    return np.ascontiguousarray(raw).reshape(-1), size


def encode_floats(values: NDArray[np.float64]) -> tuple[NDArray[np.uint8], int]:
    """``Float64`` CDR payloads (little endian), one after another, and the size of each."""
    rows = np.empty((values.size, 12), dtype=np.uint8)
    rows[:, :4] = np.frombuffer(_CDR_LE, dtype=np.uint8)
    rows[:, 4:] = np.asarray(values, dtype="<f8").reshape(-1, 1).view(np.uint8)
    return rows.reshape(-1), 12


def encode_string(text: str) -> bytes:
    """One ``String`` CDR payload (little endian)."""
    data = text.encode() + b"\0"
    return _CDR_LE + struct.pack("<I", len(data)) + data


def _typestore(ros1: bool = False) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def result_topics(result: PipelineResult) -> tuple[list[Topic], Batch]:
    """The result's topics and their messages, topic after topic, each topic's in time order (topic indices from 0)."""
    from imuprop.writers.report import json_safe

    store = _typestore()
    topics: list[Topic] = []
    batches: list[Batch] = []

    def add(name: str, msgtype: str, messages: Batch) -> None:
        """Topic ``name`` of ``msgtype`` and its messages (their topic index made the new topic's)."""
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        batches.append(replace(messages, topic=np.full(messages.t_ns.size, len(topics), np.int64)))
        topics.append(Topic(name, msgtype, "cdr", "ros2msg", msgtype, text))

    for run in result.runs:
        traj = run.trajectory
        prefix = run_topic(traj.label)
        add(
            f"{prefix}/orientation",
            QUATERNION_TYPE,
            Batch.fixed(traj.t_ns, *encode_quaternions(traj.t_ns, traj.quat_wxyz, WORLD_FRAME)),
        )
        if run.error_deg is not None:
            ok = np.isfinite(run.error_deg)
            add(f"{prefix}/drift_deg", FLOAT_TYPE, Batch.fixed(traj.t_ns[ok], *encode_floats(run.error_deg[ok])))
    if result.reference_wxyz is not None:
        ok = np.isfinite(result.reference_wxyz[:, 0])
        t_ref = result.stream.t_ns[ok]
        add(
            "/imuprop/reference/orientation",
            QUATERNION_TYPE,
            Batch.fixed(t_ref, *encode_quaternions(t_ref, result.reference_wxyz[ok], WORLD_FRAME)),
        )
    events = sorted(result.report.events, key=lambda e: e.t0_ns)
    if events:
        texts = [encode_string(json.dumps(json_safe(e.to_dict()), allow_nan=False)) for e in events]
        t_events = [max(e.t0_ns, 0) for e in events]
        add("/imuprop/events", STRING_TYPE, Batch.of([(t, 0, p) for t, p in zip(t_events, texts, strict=True)]))
    return topics, Batch.joined(batches)


def in_time_order(recorded: Iterator[Message], results: Batch) -> Iterator[Batch]:
    """The recorded messages as they come and the results in time order among them, a batch at a time.

    The results are ordered by time, a topic's before a later topic's at the
    same time; a recorded message goes before every result not written yet
    that is not earlier than it (as :func:`heapq.merge` of the recorded
    messages and the results orders them).
    """
    order = np.argsort(results.t_ns, kind="stable")
    t_sorted = results.t_ns[order]
    done = 0
    while group := list(itertools.islice(recorded, BATCH_MESSAGES)):
        given = Batch.of(group)
        cut = np.maximum.accumulate(np.maximum(np.searchsorted(t_sorted, given.t_ns, side="left"), done))
        at = np.arange(cut.size) + (cut - done)  # each recorded message's place among this stretch's messages
        from_results = np.ones(cut.size + int(cut[-1]) - done, dtype=bool)
        from_results[at] = False
        given_before = np.concatenate([[0], np.cumsum(~from_results)])  # recorded messages before each place
        for a in range(0, from_results.size, BATCH_MESSAGES):
            b = min(a + BATCH_MESSAGES, from_results.size)
            g0, g1 = int(given_before[a]), int(given_before[b])
            rows = order[done + a - g0 : done + b - g1]
            both = Batch.joined([given.take(np.arange(g0, g1)).compact(), results.take(rows).compact()])
            part = from_results[a:b]
            place = np.empty(b - a, dtype=np.int64)
            place[~part] = np.arange(g1 - g0)
            place[part] = g1 - g0 + np.arange(rows.size)
            yield both.take(place)
        done = int(cut[-1])
    for a in range(done, order.size, BATCH_MESSAGES):
        yield results.take(order[a : a + BATCH_MESSAGES])


#: Formats whose messages ``with_input`` copies.
INPUT_FORMATS = ("ros1", "ros2", "mcap")


def check_input(log: str | Path) -> None:
    """Refuse ``with_input`` for a log that has no messages to copy (a table).

    Raises:
        ConfigError: ``log`` is not a bag, ROS 2 bag or MCAP file.
    """
    from imuprop.readers import find_reader

    fmt = find_reader(Path(log)).format
    if fmt not in INPUT_FORMATS:
        raise ConfigError(
            f"with_input: {log} is a {fmt} log, not a bag or MCAP file; expected ROS messages to copy",
            param="with_input",
        )


def input_topics(log: Path) -> tuple[list[Topic], Iterator[Message], Any]:
    """Every topic and message of a bag, ROS 2 bag or MCAP log, as recorded, and a typestore knowing its types.

    Raises:
        OutputError: a table (it has no messages), or a log that cannot be read whole.
    """
    check_input(log)
    return _mcap_input(log) if log.suffix.lower() == ".mcap" else _bag_input(log)


def _bag_input(log: Path) -> tuple[list[Topic], Iterator[Message], Any]:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import MessageDefinitionFormat

    from imuprop.readers import find_reader

    reader = AnyReader([log], default_typestore=_typestore(ros1=find_reader(log).format == "ros1"))
    reader.open()
    topics: list[Topic] = []
    index: dict[int, int] = {}
    for conn in reader.connections:
        ros1 = not reader.is2
        if ros1:
            definition, encoding, schema_encoding = conn.msgdef.data, "ros1", "ros1msg"
            name = conn.msgtype.replace("/msg/", "/")
        elif conn.msgdef.format == MessageDefinitionFormat.NONE:
            definition, _ = reader.typestore.generate_msgdef(conn.msgtype, ros_version=2)
            encoding, schema_encoding, name = "cdr", "ros2msg", conn.msgtype
        else:
            definition, encoding, name = conn.msgdef.data, "cdr", conn.msgtype
            schema_encoding = "ros2idl" if conn.msgdef.format == MessageDefinitionFormat.IDL else "ros2msg"
        index[conn.id] = len(topics)
        topics.append(Topic(conn.topic, conn.msgtype, encoding, schema_encoding, name, definition))

    def messages() -> Iterator[Message]:
        try:
            for conn, t, raw in reader.messages():
                yield t, index[conn.id], bytes(raw)
        finally:
            reader.close()

    return topics, messages(), reader.typestore


def _mcap_input(log: Path) -> tuple[list[Topic], Iterator[Message], Any]:
    from mcap.reader import make_reader
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    store = _typestore()
    with log.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    if summary is None:
        raise OutputError(f"with_input: {log} has no summary section; expected a complete MCAP file to copy")
    topics: list[Topic] = []
    index: dict[int, int] = {}
    for cid, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        if schema is None:
            raise OutputError(f"with_input: {log}: channel {channel.topic} has no schema; expected ROS messages")
        text = schema.data.decode()
        msgtype = schema.name if "/msg/" in schema.name else schema.name.replace("/", "/msg/", 1)
        store.register(get_types_from_idl(text) if schema.encoding == "ros2idl" else get_types_from_msg(text, msgtype))
        index[cid] = len(topics)
        topics.append(Topic(channel.topic, msgtype, channel.message_encoding, schema.encoding, schema.name, text))

    def messages() -> Iterator[Message]:
        with log.open("rb") as fh:
            for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
                yield message.log_time, index[channel.id], message.data

    return topics, messages(), store


def _all_messages(result: PipelineResult, with_input: bool) -> tuple[list[Topic], Iterator[Batch], Any, int]:
    """Every topic to write, the messages in time order a batch at a time, the input's typestore and its topic count.

    The input's topics (``with_input``) come first, their messages as recorded (:func:`in_time_order`).
    """
    topics, results = result_topics(result)
    if not with_input:
        return topics, in_time_order(iter(()), results), None, 0
    given, recorded, store = input_topics(Path(result.stream.source))
    shift = len(given)
    shifted = replace(results, topic=results.topic + shift)
    return [*given, *topics], in_time_order(recorded, shifted), store, shift


def write_mcap(
    path: Path, result: PipelineResult, *, with_input: bool = False, written: Callable[[Batch], None] | None = None
) -> None:
    """The results (and with ``with_input`` the input log's messages) as one MCAP file, schemas embedded.

    ``written``, when given, is called with each batch of messages once it is written.
    """
    from imuprop.writers.mcapfile import McapFile

    topics, batches, _, _ = _all_messages(result, with_input)
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        out = McapFile(fh, profile="ros2" if all(t.encoding == "cdr" for t in topics) else "", library="imuprop")
        schemas: dict[tuple[str, str, str], int] = {}
        channels: list[int] = []
        for topic in topics:
            key = (topic.schema_name, topic.schema_encoding, topic.definition)
            if key not in schemas:
                schemas[key] = out.schema(topic.schema_name, topic.schema_encoding, topic.definition.encode())
            channels.append(out.channel(topic.name, topic.encoding, schemas[key]))
        channel_of = np.array(channels, dtype=np.int64)
        for batch in batches:
            out.messages(channel_of[batch.topic], batch.t_ns, batch.data, batch.bounds)
            if written is not None:
                written(batch)
        out.finish()


def _ros2_store(ros1_store: Any) -> Any:
    """ROS 2 Humble's types, and those of a ROS 1 store that Humble does not have."""
    store = _typestore()
    store.register({name: d for name, d in ros1_store.fielddefs.items() if name not in store.fielddefs})
    return store


def write_bag(
    path: Path, result: PipelineResult, *, with_input: bool = False, written: Callable[[Batch], None] | None = None
) -> None:
    """The results (and with ``with_input`` the input log's messages) as a ROS 2 bag folder (sqlite3).

    ROS 1 messages of the input become their ROS 2 types (rosbags' migration: ``Header.seq`` dropped).
    ``written`` as :func:`write_mcap`'s.
    """
    topics, messages, store, n_input = _all_messages(result, with_input)
    # Staged in a folder beside the target and renamed into place: a bag is whole or absent.
    with tempfile.TemporaryDirectory(prefix=f".{path.name}.", dir=path.parent) as tmp:
        staged = Path(tmp) / path.name
        _write_bag_messages(staged, topics, messages, store, n_input, written=written)
        os.rename(staged, path)


def _write_bag_messages(
    path: Path,
    topics: Sequence[Topic],
    messages: Iterator[Batch],
    store: Any,
    n_input: int,
    *,
    written: Callable[[Batch], None] | None,
) -> None:
    from rosbags.convert.converter import migrate_bytes
    from rosbags.rosbag2 import Writer

    own = _typestore()  # the results' types are ROS 2's
    ros1 = [t.encoding == "ros1" for t in topics]
    target = _ros2_store(store) if any(ros1) else store
    cache: dict[str, object] = {}
    with Writer(path, version=9) as writer:
        conns = [
            writer.add_connection(t.name, t.msgtype, typestore=target if k < n_input else own)
            for k, t in enumerate(topics)
        ]
        for batch in messages:
            payloads = batch.payloads()
            for i in np.flatnonzero(np.array(ros1)[batch.topic]).tolist():
                msgtype = topics[int(batch.topic[i])].msgtype
                raw = migrate_bytes(store, target, msgtype, msgtype, cache, payloads[i], src_is2=False, dst_is2=True)
                payloads[i] = bytes(raw)
            insert(writer, conns, batch, payloads)
            if written is not None:
                written(batch)


def insert(writer: Any, conns: Sequence[Any], batch: Batch, payloads: Sequence[bytes]) -> None:
    """The messages of ``batch`` (their CDR data ``payloads``) into an open rosbags ``Writer``'s bag, as its write does.

    ``Writer.write`` runs an INSERT a message (about 10 µs: 30 s for the three topics of
    a 10⁶-sample result); this runs the same INSERT over them all through its
    storage's cursor, and keeps the message counts and the time range it writes
    ``metadata.yaml`` from (``tests/test_ros_output.py`` holds the bag to the one
    ``write`` makes). ``conns`` are the writer's connections, by topic index; no
    per-message compression.
    """
    if not batch.t_ns.size:
        return
    ids = np.array([c.id for c in conns], dtype=np.int64)[batch.topic]
    writer.storage.cursor.executemany(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)",
        zip(ids.tolist(), batch.t_ns.tolist(), payloads, strict=True),
    )
    for k, n in zip(*np.unique(batch.topic, return_counts=True), strict=True):
        writer.counts[conns[int(k)].id] += int(n)
    writer.min_timestamp = min(writer.min_timestamp, int(batch.t_ns.min()))
    writer.max_timestamp = max(writer.max_timestamp, int(batch.t_ns.max()))


def _say_compile(bar: Progress) -> None:
    """On the bar's terminal, one line before the first MCAP output of a machine compiles its record loop."""
    from imuprop.kernels import is_cached
    from imuprop.kernels.common import cache_dir
    from imuprop.kernels.records import interleave
    from imuprop.progress import notice

    if bar.enabled and not is_cached(interleave):
        notice(f"compiling the MCAP record writer once; cached in {cache_dir(interleave)}", stream=bar.stream)


def _advancing(bar: Progress, t_ns: NDArray[np.int64]) -> Callable[[Batch], None]:
    """What advances ``bar`` to the share of the span of ``t_ns`` (the log's stamps) that the batches written reach."""
    t0 = int(t_ns[0]) if t_ns.size else 0
    span = max(int(t_ns[-1]) - t0, 1) if t_ns.size else 1

    def written(batch: Batch) -> None:
        if batch.t_ns.size:
            bar.advance_to(round(bar.total * min(max((int(batch.t_ns.max()) - t0) / span, 0.0), 1.0)))

    return written


def write(path: Path, result: PipelineResult, bar: Progress, *, with_input: bool = False) -> list[Path]:
    """``.mcap``: one MCAP file; any path without a suffix: a new ROS 2 bag folder. Returns ``[path]``.

    The runs are written as the messages of one file, in time order: ``bar`` is
    advanced to the share of the log's time span written.
    """
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Bag1Error
    from rosbags.rosbag2 import ReaderError, WriterError
    from rosbags.serde import SerdeError

    try:
        if path.suffix.lower() == ".mcap":
            _say_compile(bar)
            write_mcap(path, result, with_input=with_input, written=_advancing(bar, result.stream.t_ns))
        else:
            write_bag(path, result, with_input=with_input, written=_advancing(bar, result.stream.t_ns))
    except (KeyError, ValueError, SerdeError, ReaderError, WriterError, Bag1Error, AnyReaderError) as exc:
        raise OutputError(f"{path}: cannot write ROS messages: {exc}") from None
    return [path]


__all__ = [
    "FLOAT_TYPE",
    "INPUT_FORMATS",
    "QUATERNION_TYPE",
    "STRING_TYPE",
    "Batch",
    "Topic",
    "check_input",
    "encode_floats",
    "encode_quaternions",
    "encode_string",
    "in_time_order",
    "input_topics",
    "insert",
    "result_topics",
    "run_topic",
    "write",
    "write_bag",
    "write_mcap",
]
