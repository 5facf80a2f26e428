"""What reading container storage needs besides decoding: chunk expansion, page release, the damage guard.

Chunks of ROS 1 bags and MCAP files are expanded by :func:`decompress` (whole
chunks) and :func:`decompress_prefix` (the intact start of a chunk the file
ends inside), both bounded by :data:`MAX_CHUNK_BYTES`; :func:`release_pages`
lets go of a file mapping's pages once they are read.
"""

from __future__ import annotations

import mmap
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from imuprop.errors import InputError
from imuprop.model import Event
from imuprop.readers.events import damage_event


def release_pages(data: Any, start: int, end: int) -> None:
    """Unmap the whole pages of bytes ``start..end`` of a file mapping (they stay in the page cache).

    A reader that has copied what it needs out of that part of the file calls
    this, so the mapping does not keep the file resident; touching the bytes
    again maps them again. Anything but an :class:`mmap.mmap` is left alone.
    """
    if not isinstance(data, mmap.mmap):
        return
    page = mmap.PAGESIZE
    start, end = max(start, 0), min(end, len(data))  # a damaged index may point anywhere
    lo, hi = -(-start // page) * page, end // page * page
    if hi > lo:
        data.madvise(mmap.MADV_DONTNEED, lo, hi - lo)


#: Bytes examined at a time when looking for the end of a run of zeros.
_ZERO_BLOCK = 1 << 20


def zero_run_end(data: Any, start: int, end: int | None = None) -> int:
    """The first byte at or after ``start`` that is not zero (``end`` when there is none).

    Vectorised over blocks of :data:`_ZERO_BLOCK` bytes, so a zero-filled tail
    (what a recorder that crashed leaves on a filesystem that preallocates) is
    crossed at memory speed; the pages of a file mapping are let go behind it.
    """
    import numpy as np

    end = len(data) if end is None else min(end, len(data))
    pos = start
    while pos < end:
        n = min(_ZERO_BLOCK, end - pos)
        block = np.frombuffer(data, np.uint8, n, pos)
        nonzero = block != 0
        del block
        if nonzero.any():
            return pos + int(nonzero.argmax())
        release_pages(data, pos, pos + n)
        pos += n
    return end


def zero_span_event(path: Path | str, start: int, stop: int, size: int, last_ns: int | None) -> Event:
    """The ``truncated`` (to the end of the file) or ``corrupt`` event of bytes ``start..stop`` that are all zeros."""
    n = stop - start
    if stop >= size:
        detail = (
            f"{path}: its last {n} bytes (from byte {start}) are zeros, what a recorder that crashed leaves on a "
            "filesystem that preallocates; they were skipped, messages recorded after that point are missing"
        )
        return damage_event("truncated", detail, last_ns, byte=start, zero_bytes=n, file_size=size)
    detail = f"{path}: bytes {start}..{stop} are zeros ({n} bytes); they were skipped and reading went on after them"
    return damage_event("corrupt", detail, last_ns, byte=start, zero_bytes=n, resumed_at=stop)


class _Bz2Streams:
    """A bz2 decoder that goes on through one stream after another (bz2's own stops after the first)."""

    def __init__(self) -> None:
        import bz2

        self._new = bz2.BZ2Decompressor
        self._dec = bz2.BZ2Decompressor()

    def decompress(self, data: bytes, max_length: int) -> bytes:
        """At most ``max_length`` bytes of what ``data`` (the next input) expands to."""
        out = b""
        while True:
            if self._dec.eof:
                data, self._dec = self._dec.unused_data + data, self._new()
            if not data and not out:
                return out
            out += self._dec.decompress(data, max_length=max_length - len(out))
            data = b""
            if not self._dec.eof or not self._dec.unused_data or len(out) >= max_length:
                return out


#: Bytes a chunk may expand to: a header claiming more is damaged or hostile (a chunk is normally a few MB).
MAX_CHUNK_BYTES = 256 << 20


def decompress(compression: str, raw: memoryview | bytes, size: int) -> bytes | memoryview:
    """A chunk's data expanded: ``none``/``""`` as is, ``bz2``, ``lz4`` (frame) or ``zstd``.

    The decoders never produce more than ``size`` + 1 bytes, so a small
    hostile chunk cannot expand into gigabytes.

    Raises:
        ValueError: unknown compression, damaged data, a ``size`` above
            :data:`MAX_CHUNK_BYTES`, or not ``size`` bytes once expanded.
    """
    if compression not in ("", "none", "bz2", "lz4", "zstd"):
        raise ValueError(f"unknown chunk compression {compression!r}")
    if compression not in ("", "none") and size > MAX_CHUNK_BYTES:
        raise ValueError(f"its header says it expands to {size} bytes, more than the {MAX_CHUNK_BYTES} a chunk may")
    try:
        if compression in ("", "none"):
            out: bytes | memoryview = raw
        elif compression == "bz2":
            out = _Bz2Streams().decompress(bytes(raw), size + 1)
        elif compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            out = bytes(lz4.frame.LZ4FrameDecompressor().decompress(bytes(raw), max_length=size + 1))
        else:
            import zstandard

            reader = zstandard.ZstdDecompressor().stream_reader(raw)
            pieces: list[bytes] = []
            got = 0
            while got <= size and (piece := reader.read(size + 1 - got)):
                pieces.append(piece)
                got += len(piece)
            out = b"".join(pieces)
    except Exception as exc:  # the libraries' own error classes (and OSError from bz2): damaged data
        raise ValueError(f"{compression} data damaged: {exc}") from None
    if len(out) != size:
        found = len(out) if len(out) <= size else f"more than {size}"
        raise ValueError(f"chunk expands to {found} bytes, its header says {size}")
    return out


#: Compressed bytes handed to a decoder at a time when expanding what is left of a cut chunk: few, so that
#: the call that raises on damaged data takes little output with it, and no single call expands into much.
_PREFIX_STEP = 1 << 10


def decompress_prefix(compression: str, raw: memoryview | bytes, size: int) -> bytes | memoryview:
    """As much of a cut chunk's data as its intact start expands to, at most ``size`` bytes.

    ``raw`` is the start of a chunk's data (the file ended inside it);
    ``size`` is the chunk header's expanded size (at most
    :data:`MAX_CHUNK_BYTES` is taken), so a damaged header or crafted data
    cannot make it expand without bound. A streaming decoder is
    fed :data:`_PREFIX_STEP` bytes at a time, and what it gave before it ran
    out of input or raised (damaged data) is returned: possibly nothing. The
    caller keeps only the complete records of it.

    Raises:
        ValueError: a compression other than ``none``/``""``, ``bz2``, ``lz4`` or ``zstd``.
    """
    if compression in ("", "none"):
        return raw[:size]
    size = min(size, MAX_CHUNK_BYTES)
    feed: Callable[[bytes, int], bytes]
    if compression == "zstd":
        import zstandard

        zstd = zstandard.ZstdDecompressor().decompressobj()

        def feed(piece: bytes, room: int) -> bytes:  # zstd's object takes no cap: the result is trimmed
            return bytes(zstd.decompress(piece))

    elif compression in ("lz4", "bz2"):
        if compression == "lz4":
            import lz4.frame

            dec: Any = lz4.frame.LZ4FrameDecompressor()
        else:
            dec = _Bz2Streams()

        def feed(piece: bytes, room: int) -> bytes:
            return bytes(dec.decompress(piece, max_length=room))

    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    out = bytearray()
    view = memoryview(raw)
    try:
        for k in range(0, len(view), _PREFIX_STEP):
            out += feed(bytes(view[k : k + _PREFIX_STEP]), size - len(out))
            if len(out) >= size:
                break
    except Exception:  # the libraries' own error classes (and EOFError past a frame's end): the prefix ends
        pass
    return bytes(out[:size])


@contextmanager
def damage_as_input_error(path: Path | str) -> Iterator[None]:
    """Errors of damaged storage raised inside the block, as one-line InputErrors naming ``path``.

    A damaged sqlite3 database raises sqlite's own errors, from any query; text
    that is not UTF-8 (a sqlite3 column, a ROS 1 header field) raises
    UnicodeDecodeError.
    """
    import sqlite3

    import apsw

    try:
        yield
    except (apsw.Error, sqlite3.Error) as exc:
        raise InputError(
            f"{path}: expected a readable sqlite3 database, found it damaged ({type(exc).__name__}: {exc})"
        ) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: expected UTF-8 text in the bag's records, found {exc.reason} ({exc})") from None


__all__ = [
    "MAX_CHUNK_BYTES",
    "damage_as_input_error",
    "decompress",
    "decompress_prefix",
    "release_pages",
    "zero_run_end",
    "zero_span_event",
]
