"""The corpus of minimised hostile inputs: each a recipe that builds the file, and what reading it must give.

Each entry is the smallest input found for one class of failure (a wrapped
stamp, a zero-filled tail, garbage after valid rows, ...). The files are built
by these recipes rather than committed; ``tests/test_fuzz.py`` replays every
entry, and

    python tests/fuzz_corpus.py [FOLDER]

writes them all to FOLDER (default ``tests/corpus/``, ignored by git) for a
look with ``imuprop info`` or for an external fuzzer to start from.
"""

from __future__ import annotations

import struct
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HEADER = b"t_s,gx_rad_s,gy_rad_s,gz_rad_s\n"
ROWS = b"".join(b"%.2f,0.1,0.2,0.3\n" % (k * 0.01) for k in range(20))


@dataclass(frozen=True)
class Entry:
    """One corpus entry.

    Attributes:
        name: the file name written (its suffix picks the reader).
        build: the file's bytes.
        error: text the one-line error must hold, or ``None`` when the file must be read.
        event: an event kind the stream must carry when it is read (``None``: any).
    """

    name: str
    build: Callable[[], bytes]
    error: str | None = None
    event: str | None = None


def _container(suffix: str) -> bytes:
    from imuprop.model import GyroStream
    from imuprop.simulate.bag import ImuTopic, write_bag

    n = 200
    t = 10**18 + np.arange(n, dtype=np.int64) * 5_000_000
    omega = np.tile([0.1, -0.2, 0.3], (n, 1))
    stream = GyroStream(t_ns=t, omega_b=omega, source="corpus", format="sim", frame_id="imu", alt_t_ns=t + 100)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_bag(Path(tmp) / f"log{suffix}", [ImuTopic("/imu", stream)], chunk_bytes=4096)
        return path.read_bytes()


def _crashed(suffix: str, tail: bytes) -> bytes:
    """A log cut where a crashed recorder stops (no summary, no index section), ``tail`` after it."""
    data = _container(suffix)
    if suffix == ".mcap":
        summary_start = struct.unpack_from("<Q", data, len(data) - 28)[0]
        return data[: summary_start - 13] + tail
    at = data.index(b"index_pos=") + 10
    body = bytearray(data[: struct.unpack_from("<Q", data, at)[0]])
    body[at : at + 8] = bytes(8)
    return bytes(body) + tail


def _orphan_channel() -> bytes:
    """An MCAP file whose every other message names a channel that is never registered."""
    import io

    from mcap.reader import make_reader
    from mcap.writer import Writer

    source = make_reader(io.BytesIO(_container(".mcap")))
    summary = source.get_summary()
    assert summary is not None
    out = io.BytesIO()
    writer = Writer(out, chunk_size=4096)
    writer.start(profile="ros2", library="corpus")
    (schema,) = summary.schemas.values()
    cid = writer.register_channel("/imu", "cdr", writer.register_schema(schema.name, schema.encoding, schema.data))
    for k, (_, _, message) in enumerate(source.iter_messages()):
        writer.add_message(cid if k % 2 else 77, message.log_time, message.data, message.publish_time)
    writer.finish()  # type: ignore[no-untyped-call]
    return out.getvalue()


CORPUS: tuple[Entry, ...] = (
    Entry(
        "stamp-two-signs.csv", lambda: HEADER + ROWS + b"+-15000,0,0,0\n", error="expected a number, found '+-15000'"
    ),
    Entry("stamp-huge-exponent.csv", lambda: HEADER + ROWS + b"1e999999,0,0,0\n", error="expected a number"),
    Entry(
        "stamp-int64-plus-fraction.csv",
        lambda: b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n9223372036854775806,0,0,0\n9223372036854775807.5,0,0,0\n",
        error="outside the int64 ns range",
    ),
    Entry("stamp-unicode-digits.csv", lambda: HEADER + ROWS + "١٢,0,0,0\n".encode(), error="expected a number"),
    Entry("gyro-huge-exponent.csv", lambda: HEADER + b"0,1e999999,0,0\n0.01,0,0,0\n"),  # read as inf: quality's
    Entry("csv-garbage-tail.csv", lambda: HEADER + ROWS * 4000 + bytes(range(128, 256)) * 8, error="line 80002"),
    Entry("csv-long-line.csv", lambda: HEADER + ROWS + b"0," + b"9" * (5 << 20) + b",0,0\n", error="line 22"),
    Entry("csv-huge-cell.csv", lambda: HEADER + ROWS + b"0.5," + b"1" * 2000 + b",0,0\n", error="line 22"),
    Entry("csv-wide-header.csv", lambda: b",".join(b"c%d" % i for i in range(20000)) + b"\n0\n", error="line 1"),
    Entry("mcap-zero-tail.mcap", lambda: _crashed(".mcap", bytes(1 << 20)), event="truncated"),
    Entry("ros1-zero-tail.bag", lambda: _crashed(".bag", bytes(1 << 20)), event="truncated"),
    Entry("mcap-garbage-tail.mcap", lambda: _crashed(".mcap", bytes(range(256)) * 64), event="truncated"),
    Entry("ros1-garbage-tail.bag", lambda: _crashed(".bag", bytes(range(256)) * 64), event="truncated"),
    Entry("mcap-orphan-channel.mcap", _orphan_channel, event="skipped"),
)


def write(folder: Path) -> list[Path]:
    """Write every corpus entry into ``folder``; the paths written."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for entry in CORPUS:
        path = folder / entry.name
        path.write_bytes(entry.build())
        paths.append(path)
    return paths


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "corpus"
    for written in write(target):
        print(written)
