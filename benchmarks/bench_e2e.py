"""Where a command's time goes: ``imuprop integrate`` and ``compare`` on 10⁶-sample logs, stage by stage.

Run from the repository root:

    python benchmarks/bench_e2e.py                  # 10⁶ samples: CSV, ROS 2 sqlite3 bag, MCAP
    python benchmarks/bench_e2e.py --samples 200000

For each log it runs both commands in a fresh process (numba's cache filled by a first run of each), takes
the report's ``timings_s`` and prints each stage's share of the command's wall time (target: no
stage but reading the input and writing the output over 30 %). Then, in this process and the same
run: reading the CSV against ``pyarrow.csv.read_csv`` of the same file (target: at least as fast,
with the exact ns stamps), the same for the CSV with its stamps in decimal seconds (``t_s``, read
exactly to the ns; pyarrow reads them as float64 seconds, which loses ns: no target, the ratio is
the figure), the same log as a whitespace table with printf-aligned columns against ``numpy.loadtxt``
(no target: the figure), a table ``numpy.savetxt`` wrote (exponent stamps with digits past a
nanosecond) against ``numpy.loadtxt`` (no target), the CSV with comment rows among its rows against
the CSV without them (no target: the figure), writing the CSV trajectory against
``numpy.savetxt`` of the same columns (target: at least 3× as fast), and writing the result as MCAP against
mcap's own ``Writer`` of the same messages (no target: the figure, once: the library's takes about 40 s for
10⁶ samples; the files are compared byte for byte). Both sides of a ratio take
the fastest of ``--repeat`` runs, alternated; the reads also print their CPU time (every thread's),
which neighbours on a shared machine disturb less.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from common import alternated, arguments, machine
from numpy.typing import NDArray

import imuprop
from imuprop.columns import columns
from imuprop.model import GyroStream
from imuprop.readers.stamps import parse_time_ns
from imuprop.simulate import motion, to_stream
from imuprop.simulate.logs import write_log
from imuprop.writers.csv import HEADER, write_columns

STAGE_SHARE = 0.30


def make_logs(folder: Path, samples: int) -> dict[str, Path]:
    """A coning log of ``samples`` samples at 200 Hz as CSV, ROS 2 sqlite3 bag and MCAP."""
    m = motion("coning", rate_hz=200.0, duration_s=(samples - 1) / 200.0)
    out = {}
    kinds = (("csv", "log.csv", "sqlite3"), ("ros2", "ros2_bag", "sqlite3"), ("mcap", "log.mcap", "mcap"))
    for name, target, storage in kinds:
        path = folder / target
        t0 = time.perf_counter()
        write_log(str(path), to_stream(m, source=str(path)), storage=storage)
        print(f"  wrote {name:5s} {samples} samples in {time.perf_counter() - t0:5.1f} s")
        out[name] = path
    return out


def run_command(args: list[str], report: Path) -> tuple[float, dict[str, float]]:
    """Wall seconds of ``imuprop ARGS --report REPORT`` in a fresh process, and its ``timings_s``."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "imuprop.cli", *args, "--report", str(report), "-q"], check=True,
                   capture_output=True)  # fmt: skip
    wall = time.perf_counter() - t0
    return wall, json.loads(report.read_text())["timings_s"]


def print_shares(label: str, wall: float, timings: dict[str, float]) -> None:
    print(f"\n{label}: {wall:.2f} s wall, stages sum to {sum(timings.values()):.2f} s")
    for stage, sec in sorted(timings.items(), key=lambda kv: -kv[1]):
        share = sec / wall
        io = stage == "read" or stage.startswith("write")
        verdict = "" if io else f"  ≤ {STAGE_SHARE:.0%} {'met' if share <= STAGE_SHARE else 'MISSED'}"
        print(f"  {stage:32s} {sec:7.3f} s {share:6.1%}{verdict}")
    rest = wall - sum(timings.values())
    print(f"  {'(start-up, imports, printing)':32s} {rest:7.3f} s {rest / wall:6.1%}")


def bench_csv_read(path: Path, repeat: int, t_ns: NDArray[np.int64] | None = None) -> None:
    """``imuprop.read`` against ``pyarrow.csv.read_csv`` of ``path``; the stamps checked against ``t_ns``.

    Without ``t_ns``, the table's own integer ``t_ns`` column is the truth.
    """
    import pyarrow.csv as pacsv

    ours, theirs = float("inf"), float("inf")
    ours_cpu, theirs_cpu = float("inf"), float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        stream = imuprop.read(path)
        ours, ours_cpu = min(ours, time.perf_counter() - t0), min(ours_cpu, time.process_time() - c0)
        t0, c0 = time.perf_counter(), time.process_time()
        table = pacsv.read_csv(path)
        theirs, theirs_cpu = min(theirs, time.perf_counter() - t0), min(theirs_cpu, time.process_time() - c0)
    exact = np.array_equal(stream.t_ns, table.column("t_ns").to_numpy() if t_ns is None else t_ns)
    size = path.stat().st_size / 1e6
    if t_ns is None:
        verdict = "; target ≥ 1× " + ("met" if ours <= theirs and exact else "MISSED")
        what = "CSV read"
    else:
        verdict = ""
        what = "CSV read, decimal seconds"
    print(f"\n{what}, {size:.0f} MB: imuprop.read {ours:.3f} s, pyarrow.csv.read_csv {theirs:.3f} s"
          f" → {theirs / ours:.2f}× pyarrow; ns stamps exact: {exact}{verdict}\n"
          f"  CPU time of every thread: imuprop.read {ours_cpu:.3f} s, pyarrow {theirs_cpu:.3f} s"
          f" → {theirs_cpu / ours_cpu:.2f}×")  # fmt: skip


def write_seconds_csv(source: Path, target: Path) -> NDArray[np.int64]:
    """``source`` (integer ``t_ns`` first) with its stamps as decimal seconds (``t_s``); the stamps in ns."""
    t_ns = []
    with source.open() as src, target.open("w") as dst:
        dst.write("t_s," + src.readline().split(",", 1)[1])
        for line in src:
            stamp, rest = line.split(",", 1)
            t = int(stamp)
            t_ns.append(t)
            dst.write(f"{'-' if t < 0 else ''}{abs(t) // 10**9}.{abs(t) % 10**9:09d},{rest}")
    return np.array(t_ns, dtype=np.int64)


def write_aligned_table(source: Path, target: Path) -> NDArray[np.int64]:
    """``source`` (integer ``t_ns`` first) as a whitespace table with printf-aligned columns; the stamps in ns."""
    t_ns = []
    with source.open() as src, target.open("w") as dst:
        dst.write("# " + " ".join(src.readline().strip().split(",")) + "\n")
        for line in src:
            cells = line.strip().split(",")
            t_ns.append(int(cells[0]))
            dst.write(f"{cells[0]:>18s} " + " ".join(f"{c:>24s}" for c in cells[1:]) + "\n")
    return np.array(t_ns, dtype=np.int64)


def _read_beside_loadtxt(path: Path, repeat: int, **loadtxt: Any) -> tuple[GyroStream, float, float]:
    """``imuprop.read``'s stream of ``path``, and the fastest of ``repeat`` alternated reads by it and by numpy.

    ``loadtxt`` is passed to ``numpy.loadtxt``; the times are in seconds.
    """
    stream, ours, _, theirs = alternated(lambda: imuprop.read(path), lambda: np.loadtxt(path, **loadtxt), repeat)
    return stream, ours, theirs


def bench_aligned_read(path: Path, t_ns: NDArray[np.int64], repeat: int) -> None:
    """``imuprop.read`` of a printf-aligned whitespace table against ``numpy.loadtxt`` of it (no target)."""
    stream, ours, theirs = _read_beside_loadtxt(path, repeat)
    exact = np.array_equal(stream.t_ns, t_ns)
    print(f"\nwhitespace table, aligned columns, {path.stat().st_size / 1e6:.0f} MB: imuprop.read {ours:.3f} s,"
          f" numpy.loadtxt {theirs:.3f} s → {theirs / ours:.2f}× numpy.loadtxt; ns stamps exact: {exact}")  # fmt: skip


def bench_savetxt_read(folder: Path, samples: int, repeat: int) -> None:
    """``imuprop.read`` of a table ``numpy.savetxt`` wrote (``%.18e``: seconds since boot, 16 decimals, an
    exponent) against ``numpy.loadtxt`` of it (no target); the first rows' stamps against the strict parse.
    """
    path = folder / "savetxt.csv"
    t_s = 123.456 + np.arange(samples) * 0.005
    rates = np.random.default_rng(0).normal(size=(samples, 3))
    np.savetxt(path, np.column_stack([t_s, rates]), delimiter=",", header="t [s],gx [rad/s],gy [rad/s],gz [rad/s]",
               comments="")  # fmt: skip
    stream, ours, theirs = _read_beside_loadtxt(path, repeat, delimiter=",", skiprows=1)
    with path.open() as fh:
        first = [next(fh) for _ in range(2001)][1:]
    strict = parse_time_ns(np.array([line.split(",", 1)[0] for line in first]), "s", path, "t")
    exact = np.array_equal(stream.t_ns[:2000], strict)
    print(f"\nnumpy.savetxt table (%.18e), {path.stat().st_size / 1e6:.0f} MB: imuprop.read {ours:.3f} s,"
          f" numpy.loadtxt {theirs:.3f} s → {theirs / ours:.2f}× numpy.loadtxt; first 2000 stamps as the strict"
          f" parse: {exact}")  # fmt: skip


def bench_commented_read(path: Path, folder: Path, repeat: int) -> None:
    """``imuprop.read`` of the CSV with a comment row every 10⁵ rows against the CSV itself (no target)."""
    commented = folder / "log_commented.csv"
    with path.open() as src, commented.open("w") as dst:
        for k, line in enumerate(src):
            if k % 100_000 == 99_999:
                dst.write("# logger restarted\n")
            dst.write(line)
    stream, ours, same, plain = alternated(lambda: imuprop.read(commented), lambda: imuprop.read(path), repeat)
    equal = np.array_equal(stream.t_ns, same.t_ns) and np.array_equal(stream.omega_b, same.omega_b)
    print(f"\nCSV with a comment row every 10⁵ rows: imuprop.read {ours:.3f} s, the CSV without them {plain:.3f} s"
          f" → {plain / ours:.2f}×; the same arrays: {equal}")  # fmt: skip


# In a fresh process, after reading and integrating the log as a command does: the CSV output's first
# write (what it imports on first use included) and a second one.
_FIRST_WRITE = """
import sys, time
from pathlib import Path
import imuprop
from imuprop.columns import columns
from imuprop.writers.csv import write_columns
cols = columns(imuprop.integrate(imuprop.read(sys.argv[1])), None)
t0 = time.perf_counter()
write_columns(Path(sys.argv[2]), cols)
t1 = time.perf_counter()
write_columns(Path(sys.argv[2]), cols)
print(t1 - t0, time.perf_counter() - t1)
"""


def first_write(path: Path, folder: Path, repeat: int) -> tuple[float, float]:
    """Seconds of the first and of a second CSV write of ``path``'s trajectory in a fresh process (least of each)."""
    first, again = float("inf"), float("inf")
    for _ in range(repeat):
        out = subprocess.run(
            [sys.executable, "-c", _FIRST_WRITE, str(path), str(folder / "first.csv")],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        a, b = (float(v) for v in out.stdout.split())
        first, again = min(first, a), min(again, b)
    return first, again


def bench_csv_write(path: Path, folder: Path, repeat: int) -> None:
    stream = imuprop.read(path)
    traj = imuprop.integrate(stream)
    cols = columns(traj, None)
    table = np.column_stack([cols.t_ns, cols.quat_wxyz, cols.rpy_deg, cols.near_gimbal_lock, *cols.numerical.values()])
    header = ",".join([*HEADER, *cols.numerical])
    _, ours, _, theirs = alternated(
        lambda: write_columns(folder / "ours.csv", cols),
        lambda: np.savetxt(folder / "savetxt.csv", table, fmt="%.17g", delimiter=",", header=header, comments=""),
        repeat,
    )
    verdict = "met" if theirs / ours >= 3.0 else "MISSED"
    print(f"CSV write, {len(traj)} rows: imuprop {ours:.3f} s, numpy.savetxt {theirs:.3f} s → {theirs / ours:.2f}×;"
          f" target ≥ 3× {verdict}")  # fmt: skip
    first, again = first_write(path, folder, repeat)
    print(f"  in a fresh process after the log is read, as a command writes it: the first write {first:.3f} s,"
          f" a second {again:.3f} s (the writer's first use adds {first - again:.3f} s)")  # fmt: skip


def _library_mcap(path: Path, result: Any) -> None:
    """The result's messages written by mcap's own ``Writer``, a message a call (the baseline)."""
    from mcap.writer import CompressionType, Writer

    from imuprop.writers.ros import in_time_order, result_topics

    topics, results = result_topics(result)
    with path.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="imuprop")
        schemas: dict[str, int] = {}
        channels = []
        for topic in topics:
            if topic.schema_name not in schemas:
                schemas[topic.schema_name] = writer.register_schema(
                    topic.schema_name, topic.schema_encoding, topic.definition.encode()
                )
            channels.append(writer.register_channel(topic.name, topic.encoding, schemas[topic.schema_name]))
        counts = [0] * len(topics)
        for batch in in_time_order(iter(()), results):
            for t, k, data in batch.messages():
                writer.add_message(channels[k], t, data, t, sequence=counts[k])
                counts[k] += 1
        writer.finish()  # type: ignore[no-untyped-call]


def bench_mcap_write(path: Path, folder: Path, repeat: int) -> None:
    """Writing a result to MCAP (``-o out.mcap``) against mcap's own ``Writer`` of the same messages (no target)."""
    from imuprop.pipeline import run
    from imuprop.writers.ros import result_topics, write_mcap

    result = run(imuprop.read(path))
    write_mcap(folder / "warm.mcap", result)  # the record kernel compiled or loaded from numba's cache
    _, ours, _, theirs = alternated(
        lambda: write_mcap(folder / "ours.mcap", result), lambda: _library_mcap(folder / "theirs.mcap", result), repeat
    )
    same = (folder / "ours.mcap").read_bytes() == (folder / "theirs.mcap").read_bytes()
    messages = result_topics(result)[1].t_ns.size
    print(f"MCAP write, {messages} messages: imuprop {ours:.3f} s, mcap's Writer {theirs:.3f} s → {theirs / ours:.1f}×;"
          f" the same bytes: {same}")  # fmt: skip


def main() -> None:
    args = arguments(__doc__, samples=1_000_000, repeat=2)
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        logs = make_logs(folder, args.samples)
        for name, log in logs.items():
            integrate = ["integrate", str(log), "-o", str(folder / f"{name}_out.csv")]
            compare = ["compare", str(log)]
            for warm in (integrate, compare):  # fill numba's cache with every run's kernels
                run_command(warm, folder / "warm.json")
            for label, cmd in ((f"integrate {name}", integrate), (f"compare {name}", compare)):
                wall, timings = run_command(cmd, folder / f"{name}.json")
                print_shares(label, wall, timings)
        bench_csv_read(logs["csv"], args.repeat)
        seconds = folder / "log_s.csv"
        bench_csv_read(seconds, args.repeat, write_seconds_csv(logs["csv"], seconds))
        aligned = folder / "log_aligned.txt"
        bench_aligned_read(aligned, write_aligned_table(logs["csv"], aligned), args.repeat)
        bench_savetxt_read(folder, args.samples, args.repeat)
        bench_commented_read(logs["csv"], folder, args.repeat)
        bench_csv_write(logs["csv"], folder, args.repeat)
        bench_mcap_write(logs["csv"], folder, 1)
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
