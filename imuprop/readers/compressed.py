"""Text logs compressed with gzip, bzip2, xz or zstd, opened as decompressing streams.

``log.csv.gz``, ``log.csv.bz2``, ``log.csv.xz``, ``log.csv.zst`` (and the same
for ``.tsv``, ``.txt``, ``.dat`` and TUM ``.tum`` files) are read through a
stream that decompresses as it is read: nothing is written to a temporary
file. A plain file opens as itself.
"""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import zlib
from collections.abc import Callable, Generator, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, BinaryIO, cast

from imuprop.errors import InputError


def _zstd(raw: IO[bytes]) -> IO[bytes]:
    import zstandard

    return zstandard.open(cast("BinaryIO", raw), "rb", closefd=False)  # type: ignore[no-any-return]


#: Compression suffixes and the decompressing stream over the opened file of each (the caller
#: closes both, the file last: see :func:`opened`).
OPENERS: dict[str, Callable[[IO[bytes]], IO[bytes]]] = {
    ".gz": lambda raw: cast("IO[bytes]", gzip.GzipFile(fileobj=raw, mode="rb")),
    ".bz2": lambda raw: bz2.BZ2File(raw, "rb"),
    ".xz": lambda raw: lzma.LZMAFile(raw, "rb"),  # noqa: SIM115
    ".zst": _zstd,
}


def compression(path: Path) -> str | None:
    """The compression suffix of ``path`` (``.gz``, ``.bz2``, ``.xz``, ``.zst``), ``None`` for a plain file."""
    suffix = path.suffix.lower()
    return suffix if suffix in OPENERS else None


def plain_suffix(path: Path) -> str:
    """The suffix under any compression suffix: ``.csv`` for ``log.csv.gz`` and for ``log.csv``."""
    return Path(path.stem).suffix.lower() if compression(path) else path.suffix.lower()


def compressed_suffixes(plain: tuple[str, ...]) -> tuple[str, ...]:
    """Every ``plain`` suffix followed by every compression suffix (``.csv.gz``, …)."""
    return tuple(p + c for p in plain for c in OPENERS)


def _errors() -> tuple[type[BaseException], ...]:
    errors: list[type[BaseException]] = [OSError, EOFError, zlib.error, lzma.LZMAError]
    try:
        import zstandard

        errors.append(zstandard.ZstdError)
    except ImportError:  # pragma: no cover - a dependency
        pass
    return tuple(errors)


@contextmanager
def opened(path: Path) -> Iterator[IO[bytes]]:
    """``path`` as a binary stream, decompressed as it is read when its suffix says so.

    Raises:
        InputError: the file cannot be read, or its compressed data is damaged.
    """
    with opened_measured(path) as (fh, _):
        yield fh


@contextmanager
def opened_measured(path: Path) -> Iterator[tuple[IO[bytes], Callable[[], int]]]:
    """:func:`opened`, and a function giving the bytes of the file on disk read so far (compressed ones, if it is).

    For a progress bar over a file whose decompressed size is unknown until its end.

    Raises:
        InputError: the file cannot be read, or its compressed data is damaged.
    """
    kind = compression(path)
    try:
        raw = path.open("rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with damaged_as_input_error(path), raw:
        fh = OPENERS[kind](raw) if kind else raw
        with fh:
            yield fh, raw.tell


@contextmanager
def damaged_as_input_error(path: Path) -> Iterator[None]:
    """Damaged compressed data (or a failed read) met inside the block becomes a one-line InputError."""
    kind = compression(path)
    try:
        yield
    except _errors() as exc:
        what = f"{kind[1:]} data" if kind else "file"
        raise InputError(f"{path}: expected readable {what}, found {type(exc).__name__}: {exc}") from None


def read_prefix(path: Path, size: int) -> bytes:
    """The first ``size`` bytes of the (decompressed) file."""
    with opened(path) as fh:
        return fh.read(size)


def read_text(path: Path) -> str:
    """The whole (decompressed) file as UTF-8 text, a byte-order mark removed.

    Raises:
        InputError: not UTF-8 (the offset named), unreadable or damaged.
    """
    with opened(path) as fh:
        raw = fh.read()
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: expected UTF-8 text, found undecodable bytes at offset {exc.start}") from None


def text_lines(path: Path) -> Generator[str, None, None]:
    """The lines of the (decompressed) file, read as a stream (undecodable bytes replaced)."""
    with opened(path) as fh:
        yield from io.TextIOWrapper(fh, encoding="utf-8-sig", errors="replace")


__all__ = [
    "OPENERS",
    "compressed_suffixes",
    "compression",
    "damaged_as_input_error",
    "opened",
    "opened_measured",
    "plain_suffix",
    "read_prefix",
    "read_text",
    "text_lines",
]
