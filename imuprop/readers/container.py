"""The container protocol every bag and MCAP reader implements, and the reading they share.

A container (a ROS 1 bag, a ROS 2 bag of sqlite3 or MCAP storage, a
standalone MCAP file) lists its streams with type, count and definition,
yields raw payload batches of one topic with their record times, states its
own message counts (checked for truncation) and reports damage as events.
:func:`read` chooses the IMU topic and decodes it into a
:class:`~imuprop.model.GyroStream`; :func:`read_orientation` reads any
orientation topic; :func:`describe` lists what is inside. The registry
(:data:`imuprop.readers.REGISTRY`) names the container class of each format.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from imuprop.errors import InputError
from imuprop.model import Event, GyroStream, OrientationSeries
from imuprop.readers.assemble import assemble_stream, check_time_source, orientation_series
from imuprop.readers.batches import DecodedBatch, RawBatch, decode_batches
from imuprop.readers.imu_codec import IMU_TYPES
from imuprop.readers.storage import damage_as_input_error

if TYPE_CHECKING:
    from imuprop.readers import ReadOptions
    from imuprop.readers.definitions import Deserializer


@dataclass(frozen=True)
class TopicInfo:
    """A topic (ROS) or channel (MCAP) as listed by a container.

    Attributes:
        name: topic name.
        msgtype: normalised message type, e.g. ``sensor_msgs/msg/Imu``.
        count: messages.
        t0_ns: first record time, when known.
        t1_ns: last record time, when known.
        encoding: ``cdr``, ``ros1`` or what the container says.
    """

    name: str
    msgtype: str
    count: int
    t0_ns: int | None = None
    t1_ns: int | None = None
    encoding: str = "cdr"

    @property
    def is_imu(self) -> bool:
        """Whether the messages are ``sensor_msgs/Imu``."""
        return self.msgtype in IMU_TYPES

    @property
    def rate_hz(self) -> float:
        """Mean rate over the record times, NaN when unknown."""
        if self.t0_ns is None or self.t1_ns is None or self.count < 2 or self.t1_ns <= self.t0_ns:
            return float("nan")
        return (self.count - 1) * 1e9 / (self.t1_ns - self.t0_ns)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {"name": self.name, "type": self.msgtype, "count": self.count, "encoding": self.encoding}

    def describe(self) -> dict[str, Any]:
        """:meth:`to_dict` with the record-time span, the mean rate (``None`` when unknown) and ``is_imu``."""
        rate = self.rate_hz
        return {
            **self.to_dict(),
            "t0_ns": self.t0_ns,
            "t1_ns": self.t1_ns,
            "rate_hz": rate if np.isfinite(rate) else None,
            "is_imu": self.is_imu,
        }


def join_spans(spans: Iterable[tuple[int | None, int | None]]) -> tuple[int | None, int | None]:
    """The ``(first, last)`` record times covering every known span; ``(None, None)`` when none is known."""
    known = [(lo, hi) for lo, hi in spans if lo is not None and hi is not None]
    if not known:
        return None, None
    return min(lo for lo, _ in known), max(hi for _, hi in known)


def by_topic(parts: Iterable[TopicInfo]) -> list[TopicInfo]:
    """One entry per topic name, sorted: counts added, spans joined, type and encoding of the first part.

    Args:
        parts: one entry per connection or channel (several may share a topic).
    """
    per: dict[str, list[TopicInfo]] = {}
    for part in parts:
        per.setdefault(part.name, []).append(part)
    out = []
    for name, group in sorted(per.items()):
        t0, t1 = join_spans((p.t0_ns, p.t1_ns) for p in group)
        out.append(TopicInfo(name, group[0].msgtype, sum(p.count for p in group), t0, t1, group[0].encoding))
    return out


def topic_line(t: TopicInfo) -> str:
    """``name (N messages, R Hz)``, the rate left out when unknown."""
    rate = t.rate_hz
    return f"{t.name} ({t.count} messages, {rate:.1f} Hz)" if np.isfinite(rate) else f"{t.name} ({t.count} messages)"


def choose_imu_topic(source: str, topics: Sequence[TopicInfo], wanted: str | None) -> TopicInfo:
    """The IMU topic to read: ``wanted``, or the only ``sensor_msgs/Imu`` topic holding messages.

    Raises:
        InputError: ``wanted`` is absent or not an IMU topic, there is no IMU
            topic, or there are several and ``wanted`` is ``None`` (the message
            lists them with counts and rates).
    """
    imu = [t for t in topics if t.is_imu]
    if wanted is None and any(t.count for t in imu):
        imu = [t for t in imu if t.count]  # a topic advertised but never published is no candidate
    if wanted is not None:
        match = [t for t in topics if t.name == wanted]
        if not match:
            listed = ", ".join(topic_line(t) for t in (imu or topics)) or "none"
            raise InputError(f"{source}: expected topic {wanted!r}, found {listed}")
        if not match[0].is_imu:
            raise InputError(f"{source}: topic {wanted}: expected sensor_msgs/Imu, found {match[0].msgtype}")
        return match[0]
    if not imu:
        listed = ", ".join(f"{t.name} [{t.msgtype}]" for t in topics) or "no topics at all"
        raise InputError(f"{source}: expected a sensor_msgs/Imu topic, found {listed}")
    if len(imu) > 1:
        listed = ", ".join(topic_line(t) for t in imu)
        raise InputError(f"{source}: found {len(imu)} sensor_msgs/Imu topics: {listed}; choose one with topic=NAME")
    return imu[0]


class Container(ABC):
    """An opened bag or MCAP file: what :func:`read`, :func:`read_orientation` and :func:`describe` need.

    Subclasses set :attr:`source`, :attr:`format` and :attr:`listed_by` and
    implement the abstract methods; the others have defaults for a file that
    has nothing more to say.

    Attributes:
        source: the file a stream read from it names (for a ROS 2 folder read
            through its one storage file, that file).
        format: ``ros1``, ``ros2`` or ``mcap``, as the stream records it.
        listed_by: what states the message counts, for the sentence of a ``truncated`` event.
    """

    source: str
    format: str
    listed_by: str

    @abstractmethod
    def streams(self) -> list[TopicInfo]:
        """The topics, sorted by name, as the file lists them (spans may be missing where they cost a scan)."""

    def spanned(self, topic: TopicInfo) -> TopicInfo:
        """``topic`` with its record-time span (and its count, when nothing lists it); by default as listed."""
        return topic

    @abstractmethod
    def listed(self, topic: TopicInfo) -> int | None:
        """Messages of ``topic`` the file's own listing states (``None``: it states none)."""

    @abstractmethod
    def deserializer(self, topic: TopicInfo) -> Deserializer:
        """The decoder of ``topic``'s messages, from the file's own definition when it has one.

        Raises:
            InputError: connections or channels of the topic that define it differently.
        """

    def damage(self, topic: str | None) -> list[Event]:
        """Damage found on opening that touches ``topic`` (any topic when ``None``), on record times."""
        return []

    @abstractmethod
    def batches(
        self, topic: TopicInfo, events: list[Event], *, progress: bool, deserializer: Deserializer | None = None
    ) -> Iterator[RawBatch | DecodedBatch]:
        """Raw payloads of ``topic`` in recorded order; damage met on the way is appended to ``events``.

        Given the ``deserializer`` of a ``sensor_msgs/Imu`` topic, a container may
        yield batches it decoded itself (in threads of its own).
        """

    def meta(self, topic: TopicInfo) -> dict[str, Any]:
        """Facts about ``topic`` kept in a stream's ``meta``."""
        return {}

    def facts(self) -> dict[str, Any]:
        """Facts about the file for :func:`describe` (JSON-safe)."""
        return {}

    def close(self) -> None:  # noqa: B027 - most containers hold nothing that needs closing
        """Let go of the file."""


@contextmanager
def opened(path: Path) -> Iterator[Container]:
    """The container of ``path`` (found by the registry), closed on leaving; damaged storage raises InputError.

    Raises:
        InputError: ``path`` is a table, or cannot be opened.
    """
    from imuprop.readers import find_reader

    spec = find_reader(path)
    with damage_as_input_error(path):
        container = spec.open(path)
        try:
            yield container
        finally:
            container.close()


def read(path: Path, options: ReadOptions) -> GyroStream:
    """The IMU stream of a bag or MCAP file.

    Args:
        path: the bag (``.bag``, ``.db3``, ROS 2 bag directory) or ``.mcap``.
        options: ``topic``, ``time_source``, ``gyro_unit`` and ``progress`` apply.

    Returns:
        The stream in recorded order with header stamps (or record times) in
        ``t_ns``, the other clock in ``alt_t_ns`` and events for damaged parts
        and for messages the file lists but does not hold; a ``notice`` event
        when a folder without ``metadata.yaml`` was read as a bag.

    Raises:
        InputError: not a bag, no (or several) IMU topics, nothing readable.
    """
    from imuprop.readers import folder_notice

    check_time_source(options.time_source)
    with opened(path) as container:
        stream = read_imu(container, options)
    notice = folder_notice(path)
    if notice is None:
        return stream
    event = Event("notice", int(stream.t_ns[0]), int(stream.t_ns[0]), notice, {"folder": str(path)})
    return dataclasses.replace(stream, events=(*stream.events, event))


def read_imu(container: Container, options: ReadOptions) -> GyroStream:
    """The IMU stream of an opened container: topic choice, decoding, reference and events."""
    topics = container.streams()
    if options.topic is None and sum(t.is_imu for t in topics) > 1:
        topics = [container.spanned(t) if t.is_imu else t for t in topics]  # the error names each one's rate
    chosen = choose_imu_topic(container.source, topics, options.topic)
    des = container.deserializer(chosen)
    listed, meta = container.listed(chosen), container.meta(chosen)
    events = container.damage(chosen.name)
    batches = container.batches(chosen, events, progress=options.progress, deserializer=des)
    decoded = decode_batches(batches, des.encoding, des)
    return assemble_stream(
        container.source,
        container.format,
        chosen.name,
        decoded,
        time_source=options.time_source,
        gyro_unit=options.gyro_unit,
        events=events,
        meta={"types": des.source, **meta},
        listed=listed,
        listed_by=container.listed_by,
    )


def read_orientation(path: Path, topic: str, options: ReadOptions) -> OrientationSeries:
    """An orientation topic (PoseStamped, QuaternionStamped, Odometry, Imu, ...) of a bag or MCAP file.

    Args:
        path: the bag or MCAP file.
        topic: the topic name.
        options: ``time_source`` (``header`` stamps or ``log`` record times) and ``progress``.

    Returns:
        The series, with the file's damage events for this topic on its clock.
    """
    with opened(path) as container:
        topics = container.streams()
        info = next((t for t in topics if t.name == topic), None)
        if info is None:
            raise InputError(f"{container.source}: expected topic {topic!r}, found {', '.join(t.name for t in topics)}")
        des = container.deserializer(info)
        listed = container.listed(info)
        events = container.damage(topic)
        # Without a deserializer every batch is raw.
        batches = cast("Iterator[RawBatch]", container.batches(info, events, progress=options.progress))
        return orientation_series(
            container.source,
            info.name,
            info.msgtype,
            batches,
            des,
            time_source=options.time_source,
            events=events,
            listed=listed,
            listed_by=container.listed_by,
        )


def _notice(path: Path) -> list[dict[str, Any]]:
    from imuprop.readers import folder_notice

    notice = folder_notice(path)
    return [] if notice is None else [Event("notice", 0, 0, notice, {"folder": str(path)}).to_dict()]


def describe(path: Path, options: ReadOptions) -> dict[str, Any]:
    """Topics of a bag or MCAP file (name, type, count, encoding, span, rate) and its damage, for ``imuprop info``."""
    from imuprop.readers import find_reader

    with opened(path) as container:
        return {
            "path": str(path),
            "format": find_reader(path).format,
            **container.facts(),
            "topics": [container.spanned(t).describe() for t in container.streams()],
            "events": [e.to_dict() for e in container.damage(None)] + _notice(path),
        }


__all__ = [
    "Container",
    "TopicInfo",
    "by_topic",
    "choose_imu_topic",
    "describe",
    "join_spans",
    "opened",
    "read",
    "read_imu",
    "read_orientation",
    "topic_line",
]
