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

import heapq
import json
import os
import struct
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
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


def run_topic(label: str) -> str:
    """The topic prefix of a run: ``/imuprop/quat_exp_cubic``."""
    return "/imuprop/" + label.replace("/", "_")


def _stamps(t_ns: NDArray[np.int64], what: str) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    if t_ns.size and int(t_ns.min()) < 0:
        raise OutputError(f"{what}: expected stamps at or after 0 ns for ROS messages, found {int(t_ns.min())}")
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


def encode_quaternions(t_ns: NDArray[np.int64], quat_wxyz: NDArray[np.float64], frame_id: str) -> list[bytes]:
    """``QuaternionStamped`` CDR payloads (little endian), one per row of ``(N, 4)`` wxyz."""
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
    raw = np.ascontiguousarray(rows).view(np.uint8).reshape(t_ns.size, layout.itemsize)[:, :size].tobytes()
    return [raw[i * size : (i + 1) * size] for i in range(t_ns.size)]


def encode_floats(values: NDArray[np.float64]) -> list[bytes]:
    """``Float64`` CDR payloads (little endian)."""
    raw = np.asarray(values, dtype="<f8").tobytes()
    return [_CDR_LE + raw[8 * i : 8 * i + 8] for i in range(values.size)]


def encode_string(text: str) -> bytes:
    """One ``String`` CDR payload (little endian)."""
    data = text.encode() + b"\0"
    return _CDR_LE + struct.pack("<I", len(data)) + data


def _typestore(ros1: bool = False) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def result_topics(result: PipelineResult) -> tuple[list[Topic], list[Iterator[Message]]]:
    """The result's topics and, per topic, its messages in time order (topic indices from 0)."""
    from imuprop.writers.report import json_safe

    store = _typestore()

    def topic(name: str, msgtype: str) -> Topic:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        return Topic(name, msgtype, "cdr", "ros2msg", msgtype, text)

    topics: list[Topic] = []
    streams: list[Iterator[Message]] = []

    def add(name: str, msgtype: str, t_ns: NDArray[np.int64], payloads: Sequence[bytes]) -> None:
        k = len(topics)
        topics.append(topic(name, msgtype))
        streams.append((int(t), k, p) for t, p in zip(t_ns.tolist(), payloads, strict=True))

    for run in result.runs:
        traj = run.trajectory
        prefix = run_topic(traj.label)
        add(
            f"{prefix}/orientation",
            QUATERNION_TYPE,
            traj.t_ns,
            encode_quaternions(traj.t_ns, traj.quat_wxyz, WORLD_FRAME),
        )
        if run.error_deg is not None:
            ok = np.isfinite(run.error_deg)
            add(f"{prefix}/drift_deg", FLOAT_TYPE, traj.t_ns[ok], encode_floats(run.error_deg[ok]))
    if result.reference_wxyz is not None:
        ok = np.isfinite(result.reference_wxyz[:, 0])
        t_ref = result.stream.t_ns[ok]
        add(
            "/imuprop/reference/orientation",
            QUATERNION_TYPE,
            t_ref,
            encode_quaternions(t_ref, result.reference_wxyz[ok], WORLD_FRAME),
        )
    events = sorted(result.report.events, key=lambda e: e.t0_ns)
    if events:
        texts = [encode_string(json.dumps(json_safe(e.to_dict()), allow_nan=False)) for e in events]
        add("/imuprop/events", STRING_TYPE, np.array([max(e.t0_ns, 0) for e in events], np.int64), texts)
    return topics, streams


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


def _all_messages(result: PipelineResult, with_input: bool) -> tuple[list[Topic], Iterator[Message], Any, int]:
    """Every topic to write, the messages merged in time order, the input's typestore and its topic count.

    The input's topics (``with_input``) come first, their messages as recorded.
    """
    topics, streams = result_topics(result)
    if not with_input:
        return topics, heapq.merge(*streams, key=lambda m: m[0]), None, 0
    given, recorded, store = input_topics(Path(result.stream.source))
    shift = len(given)
    shifted = [((t, k + shift, p) for t, k, p in s) for s in streams]
    return [*given, *topics], heapq.merge(recorded, *shifted, key=lambda m: m[0]), store, shift


def write_mcap(path: Path, result: PipelineResult, *, with_input: bool = False) -> None:
    """The results (and with ``with_input`` the input log's messages) as one MCAP file, schemas embedded."""
    from mcap.writer import CompressionType, Writer

    topics, messages, _, _ = _all_messages(result, with_input)
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile="ros2" if all(t.encoding == "cdr" for t in topics) else "", library="imuprop")
        schemas: dict[tuple[str, str, str], int] = {}
        channels: list[int] = []
        for topic in topics:
            key = (topic.schema_name, topic.schema_encoding, topic.definition)
            if key not in schemas:
                schemas[key] = writer.register_schema(
                    topic.schema_name, topic.schema_encoding, topic.definition.encode()
                )
            channels.append(writer.register_channel(topic.name, topic.encoding, schemas[key]))
        sequence = [0] * len(topics)
        for log_ns, k, payload in messages:
            writer.add_message(channels[k], log_ns, payload, log_ns, sequence=sequence[k])
            sequence[k] += 1
        writer.finish()  # type: ignore[no-untyped-call]


def _ros2_store(ros1_store: Any) -> Any:
    """ROS 2 Humble's types, and those of a ROS 1 store that Humble does not have."""
    store = _typestore()
    store.register({name: d for name, d in ros1_store.fielddefs.items() if name not in store.fielddefs})
    return store


def write_bag(path: Path, result: PipelineResult, *, with_input: bool = False) -> None:
    """The results (and with ``with_input`` the input log's messages) as a ROS 2 bag folder (sqlite3).

    ROS 1 messages of the input become their ROS 2 types (rosbags' migration: ``Header.seq`` dropped).
    """
    topics, messages, store, n_input = _all_messages(result, with_input)
    # Staged in a folder beside the target and renamed into place: a bag is whole or absent.
    with tempfile.TemporaryDirectory(prefix=f".{path.name}.", dir=path.parent) as tmp:
        staged = Path(tmp) / path.name
        _write_bag_messages(staged, topics, messages, store, n_input)
        os.rename(staged, path)


def _write_bag_messages(
    path: Path, topics: Sequence[Topic], messages: Iterator[Message], store: Any, n_input: int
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
        for log_ns, k, payload in messages:
            raw = payload
            if ros1[k]:
                msgtype = topics[k].msgtype
                raw = bytes(migrate_bytes(store, target, msgtype, msgtype, cache, payload, src_is2=False, dst_is2=True))
            writer.write(conns[k], log_ns, raw)


def write(path: Path, result: PipelineResult, bar: Progress, *, with_input: bool = False) -> list[Path]:
    """``.mcap``: one MCAP file; any path without a suffix: a new ROS 2 bag folder. Returns ``[path]``.

    ``bar`` is not advanced: the runs are written as the messages of one file.
    """
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Bag1Error
    from rosbags.rosbag2 import ReaderError, WriterError
    from rosbags.serde import SerdeError

    try:
        if path.suffix.lower() == ".mcap":
            write_mcap(path, result, with_input=with_input)
        else:
            write_bag(path, result, with_input=with_input)
    except (KeyError, ValueError, SerdeError, ReaderError, WriterError, Bag1Error, AnyReaderError) as exc:
        raise OutputError(f"{path}: cannot write ROS messages: {exc}") from None
    return [path]


__all__ = [
    "FLOAT_TYPE",
    "INPUT_FORMATS",
    "QUATERNION_TYPE",
    "STRING_TYPE",
    "Topic",
    "check_input",
    "encode_floats",
    "encode_quaternions",
    "encode_string",
    "input_topics",
    "result_topics",
    "run_topic",
    "write",
    "write_bag",
    "write_mcap",
]
