"""Raw payload batches as containers yield them, and their decoding in groups of many messages.

A container yields one :class:`RawBatch` per piece it reads (a chunk, a
query's rows); :func:`decode_batches` compacts, joins and decodes them with
:func:`~imuprop.readers.imu_codec.decode_imu` in numpy passes of about
:data:`DECODE_GROUP` messages.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imuprop.readers.definitions import Deserializer
from imuprop.readers.imu_codec import Deserialize, ImuArrays, concat, decode_imu, gather_rows

_U8 = NDArray[np.uint8]
_I64 = NDArray[np.int64]


@dataclass
class RawBatch:
    """Raw payloads of one topic from one piece of a container (a chunk, a query batch).

    Attributes:
        buf: ``uint8`` buffer holding the payloads.
        starts: ``(N,) int64`` payload offsets in ``buf``.
        lengths: ``(N,) int64`` payload lengths.
        log_ns: ``(N,) int64`` record (log) time of each message.
    """

    buf: _U8
    starts: _I64
    lengths: _I64
    log_ns: _I64
    #: ``buf`` holds these payloads and nothing else (no other topics to let go of).
    dense: bool = False
    #: ``buf`` is a view of the mapped file: decoded where it lies, never copied (nothing to let go of).
    mapped: bool = False

    def payload(self, i: int) -> bytes:
        """Payload ``i`` as bytes."""
        return self.buf[self.starts[i] : self.starts[i] + self.lengths[i]].tobytes()


def compact(batch: RawBatch) -> RawBatch:
    """The same payloads copied into a buffer of their own (payloads of one length side by side).

    A chunk's buffer also holds other topics (images); compacting lets it go at once.
    """
    n = batch.starts.size
    if n == 0:
        return RawBatch(np.zeros(0, np.uint8), batch.starts, batch.lengths, batch.log_ns)
    pieces: list[_U8] = []
    starts = np.empty(n, np.int64)
    offset = 0
    for length in np.unique(batch.lengths).tolist():
        sel = np.flatnonzero(batch.lengths == length)
        if length:
            pieces.append(gather_rows(batch.buf, batch.starts[sel], length).reshape(-1))
        starts[sel] = offset + np.arange(sel.size, dtype=np.int64) * length
        offset += sel.size * length
    buf = np.concatenate(pieces) if pieces else np.zeros(0, np.uint8)
    return RawBatch(buf, starts, batch.lengths.copy(), batch.log_ns.copy())


def merge(batches: Sequence[RawBatch]) -> RawBatch:
    """One batch holding ``batches`` in order."""
    if len(batches) == 1:
        return batches[0]
    shifts = np.cumsum([0] + [b.buf.size for b in batches[:-1]])
    return RawBatch(
        np.concatenate([b.buf for b in batches]),
        np.concatenate([b.starts + k for b, k in zip(batches, shifts, strict=True)]),
        np.concatenate([b.lengths for b in batches]),
        np.concatenate([b.log_ns for b in batches]),
    )


#: Messages of uncompressed chunks located in one numpy pass over a file's mapping, at most.
LOCATE_GROUP = 65536
#: Bytes of the file one such pass spans, at most (bounds what the mapping holds in memory).
GROUP_BYTES = 16 << 20
#: Messages decoded per numpy pass; smaller batches (chunks) are joined up to this.
DECODE_GROUP = 65536
#: Dense batches (:attr:`RawBatch.dense`) of at least this many messages are decoded without joining.
DENSE_GROUP = 4096


@dataclass
class DecodedBatch:
    """One batch decoded (:func:`decode_batch`).

    Attributes:
        arrays: the decoded rows; ``index`` and ``failed`` count payloads of this batch.
        log_ns: ``(N,) int64`` record time of each decoded row.
        failed_log_ns: ``(K,) int64`` record time of each payload no decoder could read.
        size: payloads in the batch.
    """

    arrays: ImuArrays
    log_ns: _I64
    failed_log_ns: _I64
    size: int


class Decoded(NamedTuple):
    """Every batch of a topic decoded (:func:`decode_batches`).

    Attributes:
        arrays: the decoded rows, in order.
        log_ns: ``(N,) int64`` record time of each row.
        failed_log_ns: ``(K,) int64`` record time of each payload no decoder could read.
    """

    arrays: ImuArrays
    log_ns: _I64
    failed_log_ns: _I64


def decode_batch(
    batch: RawBatch, encoding: str, deserialize: Deserialize | None, trust_layout: bool = True
) -> DecodedBatch:
    """Decode one batch's payloads (:func:`decode_imu`), keeping each row's record time.

    A :class:`Deserializer` whose log defines the type otherwise than the
    standard ``sensor_msgs/Imu`` decodes every payload itself.
    """
    if trust_layout and isinstance(deserialize, Deserializer) and not deserialize.standard_layout():
        trust_layout = False
    part = decode_imu(batch.buf, batch.starts, batch.lengths, encoding, deserialize, trust_layout=trust_layout)
    return DecodedBatch(part, batch.log_ns[part.index], batch.log_ns[part.failed], int(batch.starts.size))


def decode_batches(
    batches: Iterable[RawBatch | DecodedBatch],
    encoding: str,
    deserialize: Deserialize | None,
    trust_layout: bool = True,
) -> Decoded:
    """Decode batches in order: the rows, their log times and the failed rows' log times.

    Batches are consumed one at a time: each is compacted (so a chunk's buffer is
    released at once) and decoded in groups of about :data:`DECODE_GROUP` messages;
    a batch that is a view of a mapped file (:attr:`RawBatch.mapped`) is decoded
    where it lies, without a copy. Batches already decoded (by a reader that
    decodes in its own threads) are joined as they are.
    """
    parts: list[DecodedBatch] = []
    pending: list[RawBatch] = []
    waiting = 0

    def flush() -> None:
        nonlocal waiting
        parts.append(decode_batch(merge(pending), encoding, deserialize, trust_layout))
        pending.clear()
        waiting = 0

    for batch in batches:
        if isinstance(batch, DecodedBatch):
            if pending:
                flush()
            parts.append(batch)
            continue
        if batch.starts.size == 0:
            continue
        if batch.mapped:
            if pending:
                flush()
            pending.append(batch)
            flush()
            continue
        pending.append(batch if batch.dense else compact(batch))
        waiting += int(batch.starts.size)
        # A dense batch of a few thousand messages is decoded as it is: joining costs a copy.
        if waiting >= DECODE_GROUP or (batch.dense and waiting >= DENSE_GROUP):
            flush()
    if pending:
        flush()
    offsets = np.cumsum([0] + [p.size for p in parts[:-1]]).tolist()
    arrays = concat([p.arrays for p in parts], offsets)
    empty = np.zeros(0, np.int64)
    return Decoded(
        arrays,
        np.concatenate([p.log_ns for p in parts]) if parts else empty,
        np.concatenate([p.failed_log_ns for p in parts]) if parts else empty,
    )


__all__ = [
    "DECODE_GROUP",
    "DENSE_GROUP",
    "GROUP_BYTES",
    "LOCATE_GROUP",
    "Decoded",
    "DecodedBatch",
    "RawBatch",
    "compact",
    "decode_batch",
    "decode_batches",
    "merge",
]
