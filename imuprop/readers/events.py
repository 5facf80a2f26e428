"""Events of damage read from a container, and how they reach the stream's clock.

Readers report what they could not read as ``truncated`` or ``corrupt``
events over record (log) times (:func:`damage_event`); once the stream's
clock is known :func:`on_stream_clock` moves them onto it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop.eventdata import DAMAGE_KINDS, payload
from imuprop.model import Event

_I64 = NDArray[np.int64]


def damage_event(kind: str, detail: str, log_t0_ns: int | None, log_t1_ns: int | None = None, **data: Any) -> Event:
    """A ``truncated`` or ``corrupt`` event over an interval of record (log) times.

    The record times are kept in ``data`` (``log_t0_ns``, ``log_t1_ns``);
    :func:`on_stream_clock` moves ``t0_ns``/``t1_ns`` to the clock of the stream
    read. ``None`` means the time is not known: the event is then placed inside
    the stream's span by :func:`on_stream_clock`.

    Args:
        kind: ``truncated`` or ``corrupt``.
        detail: one sentence naming the file, what was skipped and where.
        log_t0_ns: first record time affected.
        log_t1_ns: last record time affected (``log_t0_ns`` when ``None``).
        **data: JSON-safe extras, e.g. ``byte``, ``count``, ``topic``; extras
            given as ``None`` (not known) are left out, so a ``count`` present
            is always an int.
    """
    t1 = log_t0_ns if log_t1_ns is None else log_t1_ns
    t0 = 0 if log_t0_ns is None else int(log_t0_ns)
    t1 = t0 if t1 is None else max(int(t1), t0)
    extra = {"log_t0_ns": log_t0_ns if log_t0_ns is None else t0, "log_t1_ns": None if log_t0_ns is None else t1}
    return Event(kind, t0, t1, detail, {**extra, **{k: v for k, v in data.items() if v is not None}})


def on_stream_clock(events: Iterable[Event], log_ns: _I64, t_ns: _I64) -> list[Event]:
    """Events from :func:`damage_event` moved from record times to the clock of ``t_ns``.

    A record time T becomes T minus the transport delay (record time − stamp)
    of the last message recorded at or before T (the first message when none
    is), so an event between two messages lands between their stamps; the
    result is clipped to the span of ``t_ns``. Other events pass unchanged.

    Args:
        events: events of any kind.
        log_ns: ``(N,) int64`` record time of each message read.
        t_ns: ``(N,) int64`` the same messages on the stream's clock.
    """
    out = []
    order = np.argsort(log_ns, kind="stable") if log_ns.size else np.zeros(0, np.int64)
    log_sorted = log_ns[order]
    delay = log_sorted - t_ns[order]
    lo, hi = (int(t_ns.min()), int(t_ns.max())) if t_ns.size else (0, 0)

    def move(t: int) -> int:
        k = max(int(np.searchsorted(log_sorted, t, side="right")) - 1, 0)
        return min(max(t - int(delay[k]), lo), hi)

    for e in events:
        damage = payload(e, "truncated") if e.kind in DAMAGE_KINDS else None
        if damage is None or "log_t0_ns" not in damage or not log_ns.size:
            out.append(e)
            continue
        t0_log, t1_log = damage["log_t0_ns"], damage.get("log_t1_ns")
        if t0_log is None:
            # Unknown time: at the end for a cut-off file, else at the start.
            t0 = t1 = hi if e.kind == "truncated" else lo
        else:
            t0, t1 = move(int(t0_log)), move(int(t0_log if t1_log is None else t1_log))
        out.append(Event(e.kind, t0, max(t0, t1), e.detail, e.data))
    return out


def failed_event(topic: str, failed_log_ns: _I64, reasons: Sequence[str]) -> Event:
    """One ``corrupt`` event for the messages no decoder could read."""
    n = int(failed_log_ns.size)
    lo, hi = int(failed_log_ns.min()), int(failed_log_ns.max())
    return damage_event(
        "corrupt",
        f"{n} message(s) of {topic} could not be decoded and were skipped "
        f"(record times {lo}..{hi} ns; first: {reasons[0]})",
        lo,
        hi,
        count=n,
        topic=topic,
    )


def shortfall_event(
    source: str, topic: str, *, listed: int | None, read: int, accounted: int, where: str, log_ns: _I64
) -> Event | None:
    """A ``truncated`` event for messages the container lists but lacks, ``listing`` for a surplus.

    More messages than listed means a stale listing (e.g. a metadata.yaml
    written before the recording ended); the count read is the true one.

    Args:
        source: the file.
        topic: the topic read.
        listed: messages of ``topic`` the container's own listing states
            (``None`` when it states none: nothing to compare).
        read: messages found (decoded or failed to decode).
        accounted: messages already reported lost by other events.
        where: what listed them, e.g. ``metadata.yaml`` or ``the summary statistics``.
        log_ns: record times of the messages found (the event spans them).
    """
    if listed is None or (listed <= read + accounted and read <= listed):
        return None
    lo, hi = (int(log_ns.min()), int(log_ns.max())) if log_ns.size else (None, None)
    if read > listed:
        return damage_event(
            "listing",
            f"{source}: {where} lists {listed} message(s) of {topic}, but {read} were read; "
            f"the listing is out of date and the count read is the one used",
            lo,
            hi,
            listed=listed,
            read=read,
            topic=topic,
        )
    missing = listed - read - accounted
    return damage_event(
        "truncated",
        f"{source}: {where} lists {listed} message(s) of {topic}, {read} were found"
        + (f" and {accounted} reported damaged" if accounted else "")
        + f"; {missing} are missing from the file (where in the recording is not known)",
        lo,
        hi,
        count=missing,
        listed=listed,
        topic=topic,
    )


def undefined_event(source: str, what: str, counts: dict[int, int | None], log_ns: int | None = None) -> Event | None:
    """One ``skipped`` event for the records on ``what`` ids (connections, channels) that nothing defines.

    Such records belong to no topic, so they are skipped; the event says how many, per id.

    Args:
        source: the file.
        what: ``connection`` or ``channel``.
        counts: id → records on it (``None`` when the file does not say).
        log_ns: a record time to place the event at (the first, when known).
    """
    if not counts:
        return None
    known = [n for n in counts.values() if n is not None]
    total = sum(known) if len(known) == len(counts) else None
    ids = ", ".join(str(k) for k in sorted(counts))
    many = f"{total} record(s)" if total is not None else "records"
    return damage_event(
        "skipped",
        f"{source}: {many} on {what} id(s) {ids}, which no {what} record defines, were skipped",
        log_ns,
        count=total,
        ids={str(k): n for k, n in sorted(counts.items())},
    )


def reported_lost(events: Iterable[Event]) -> int:
    """Messages already counted as lost by ``truncated``/``corrupt`` events (``data["count"]``)."""
    return sum(payload(e, "truncated").get("count", 0) for e in events if e.kind in ("truncated", "corrupt"))


__all__ = [
    "damage_event",
    "failed_event",
    "on_stream_clock",
    "reported_lost",
    "shortfall_event",
    "undefined_event",
]
