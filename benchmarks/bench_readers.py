"""Reader throughput: imuprop's bag/MCAP readers against rosbags' AnyReader + deserialize.

    python benchmarks/bench_readers.py [--messages 200000] [--image-bytes 307200] [--image-every 200] [--repeat 3]

Writes one log per format into a temporary folder (an IMU topic plus an image
topic interleaved), then reads the IMU topic end to end (file → t_ns, ω) in
fresh processes, ``--repeat`` times each: with ``imuprop.read`` and with
rosbags' ``AnyReader`` deserialising every message, the baseline. Of each
side the run of median wall time is reported ("spread": slowest over fastest
run, how noisy the machine was). Prints messages/s of both (wall
clock, and CPU time of the process: on a shared machine the wall clock also
measures the neighbours), their ratio, each process's peak resident memory
and, in the "(file)" column, how much of imuprop's is still mapped pages of the
log itself when it ends (page cache, not allocations); and whether the targets
are met: at least 4x the baseline in every format, and at least 1 M messages/s
for ROS 2 sqlite3 and both MCAP forms.

Then, for every format (CSV with integer-ns stamps, which Arrow parses as
int64, and CSV with decimal seconds, which Arrow parses as exact decimals), imuprop's peak
memory against the file's size: the peak resident set above that of the interpreter with the
libraries imported (measured in the same run), and its ratio to the file size.
Last, the zero-tail case: the MCAP file and the ROS 1 bag cut as a recorder that
crashed leaves them (no summary or index section) with ``--zero-tail-mib`` of
zeros after, read against the same cut file without the zeros; the ratio of
times is the figure (target: at most 2x).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias, cast

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray
    from rosbags.typesys.stores import ros1_noetic, ros2_humble

    ImuMessage: TypeAlias = ros1_noetic.sensor_msgs__msg__Imu | ros2_humble.sensor_msgs__msg__Imu
    #: rosbags' deserializers return ``object``; on the IMU topic it is a sensor_msgs/Imu.
    DeserializeImu: TypeAlias = Callable[[bytes, str], ImuMessage]

FORMATS = {"ros1": "log.bag", "ros2-sqlite3": "sqlite3", "ros2-mcap": "mcapbag", "mcap": "log.mcap"}
TARGET_RATIO = 4.0
#: messages/s imuprop must reach, per format (none for ROS 1).
TARGET_RATE = {"ros2-sqlite3": 1e6, "ros2-mcap": 1e6, "mcap": 1e6}
#: The most a zero-filled tail may slow a read down, as a ratio of the time without it.
TARGET_ZERO_TAIL = 2.0


def _write(folder: Path, n: int, image_bytes: int, every: int) -> dict[str, Path]:
    import numpy as np

    from imuprop.model import GyroStream
    from imuprop.simulate.bag import FillerTopic, ImuTopic, write_bag

    rng = np.random.default_rng(0)
    t = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 2_500_000
    stream = GyroStream(
        t_ns=t, omega_b=rng.normal(size=(n, 3)), source="bench", format="sim", frame_id="imu_link", alt_t_ns=t + 777
    )
    filler = FillerTopic("/camera/image_raw", image_bytes, every)
    paths = {}
    for fmt, name in FORMATS.items():
        path = folder / name
        storage = "mcap" if fmt == "ros2-mcap" else "sqlite3"
        start = time.perf_counter()
        write_bag(path, [ImuTopic("/imu/data", stream)], filler=filler, storage=storage, compression="none")
        print(f"wrote {fmt:13s} in {time.perf_counter() - start:5.1f} s", file=sys.stderr)
        paths[fmt] = path
    from imuprop.simulate.logs import write_csv_log

    paths["csv"] = folder / "log.csv"
    write_csv_log(paths["csv"], stream)
    paths["csv-seconds"] = folder / "log_s.csv"
    _write_seconds_csv(paths["csv-seconds"], stream.t_ns, stream.omega_b)
    os.sync()  # the kernel writing the new files back to disk would slow whichever reader runs meanwhile
    return paths


def _write_seconds_csv(path: Path, t_ns: NDArray[np.int64], omega_b: NDArray[np.float64]) -> None:
    """The CSV log with decimal-second stamps (``time [s]``), which the reader parses as Arrow's exact decimals."""
    with path.open("w") as fh:
        fh.write("time [s],gx [rad/s],gy [rad/s],gz [rad/s]\n")
        for t, row in zip(t_ns.tolist(), omega_b.tolist(), strict=True):
            fh.write(f"{t // 10**9}.{t % 10**9:09d}," + ",".join(repr(v) for v in row) + "\n")


def _baseline(path: str) -> tuple[int, float]:
    """Read with rosbags, deserialising every message: (messages, sum of ω)."""
    import numpy as np
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    mcap_alone = p.suffix == ".mcap"
    if mcap_alone:
        # AnyReader opens bags only; a standalone MCAP goes through rosbags' ROS 2 reader.
        from rosbags.rosbag2 import Reader

        store = get_typestore(Stores.ROS2_HUMBLE)
        with Reader(p) as reader:
            conns = [c for c in reader.connections if c.topic == "/imu/data"]
            t_ns, omega = [], []
            deserialize = cast("DeserializeImu", store.deserialize_cdr)
            for conn, _, raw in reader.messages(conns):
                m = deserialize(raw, conn.msgtype)
                t_ns.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
                omega.append((m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z))
    else:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            conns = [c for c in reader.connections if c.topic == "/imu/data"]
            t_ns, omega = [], []
            deserialize = cast("DeserializeImu", reader.deserialize)
            for conn, _, raw in reader.messages(conns):
                m = deserialize(raw, conn.msgtype)
                t_ns.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
                omega.append((m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z))
    arr = np.array(omega)
    np.array(t_ns, np.int64)
    n, check = len(arr), float(arr.sum())
    return n, check


def _measure(which: str, path: str) -> None:
    """Run in a child process: read, print JSON with seconds, messages and peak RSS."""
    # Libraries are imported before the clock starts, on both sides: the figure is file → arrays.
    import mcap.reader  # noqa: F401
    import numpy  # noqa: F401
    import pyarrow.compute
    import pyarrow.csv  # noqa: F401  (the CSV reader's, imported when it first reads)
    import rosbags.highlevel
    import rosbags.rosbag2
    import rosbags.typesys  # noqa: F401
    import yaml  # noqa: F401

    import imuprop
    import imuprop.readers.mcap
    import imuprop.readers.ros1
    import imuprop.readers.ros2
    import imuprop.readers.tabular

    start = time.perf_counter()
    cpu_start = time.process_time()
    if which == "imports":
        n, check = 0, 0.0
    elif which == "imuprop":
        stream = imuprop.read(path, topic=None if path.endswith(".csv") else "/imu/data")
        n, check = len(stream), float(stream.omega_b.sum())
    else:
        n, check = _baseline(path)
    seconds = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    # VmHWM, not ru_maxrss: Linux carries the parent's peak over into a child's ru_maxrss across exec.
    status = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
    rss_mb = int(status["VmHWM"].split()[0]) / 1024 if "VmHWM" in status else 0.0
    file_mb = int(status["RssFile"].split()[0]) / 1024 if "RssFile" in status else 0.0
    out = {"seconds": seconds, "cpu": cpu, "messages": n, "check": check, "rss_mb": rss_mb, "file_mb": file_mb}
    print(json.dumps(out))


def _child(which: str, path: Path) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, __file__, "--child", which, str(path)], check=True, capture_output=True, text=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def _median_run(which: str, path: Path, repeat: int) -> dict[str, float]:
    """``repeat`` fresh processes; the run of median wall time (its CPU time and memory with it)."""
    runs = sorted((_child(which, path) for _ in range(repeat)), key=lambda r: r["seconds"])
    out = dict(runs[len(runs) // 2])
    out["spread"] = runs[-1]["seconds"] / runs[0]["seconds"]
    return out


def _crashed(folder: Path, paths: dict[str, Path], zero_bytes: int) -> dict[str, tuple[Path, Path]]:
    """For MCAP and ROS 1: (the log cut where a crashed recorder stops, the same with a zero tail)."""
    import struct

    out = {}
    for fmt in ("mcap", "ros1"):
        data = paths[fmt].read_bytes()
        if fmt == "mcap":
            summary_start = struct.unpack_from("<Q", data, len(data) - 28)[0]
            body = bytearray(data[: summary_start - 13])  # before the data-end record
        else:
            at = data.index(b"index_pos=") + 10
            body = bytearray(data[: struct.unpack_from("<Q", data, at)[0]])  # before the index section
            body[at : at + 8] = bytes(8)  # the header a recorder writes first, never updated
        suffix = paths[fmt].suffix
        cut, tail = folder / f"cut-{fmt}{suffix}", folder / f"zeros-{fmt}{suffix}"
        cut.write_bytes(body)
        with tail.open("wb") as fh:
            fh.write(body)
            fh.write(bytes(zero_bytes))  # written zeros, not a hole: what a preallocating filesystem reads back
        out[fmt] = (cut, tail)
    os.sync()
    return out


def _memory_table(paths: dict[str, Path], measured: dict[str, dict[str, float]], repeat: int) -> None:
    base = _median_run("imports", paths["csv"], repeat)["rss_mb"]
    print(f"\npeak memory against the file size (the interpreter with the libraries imported: {base:.0f} MB)")
    print(f"{'format':13s} {'file':>9s} {'peak RSS':>9s} {'above imports':>14s} {'/ file':>7s}")
    for fmt, path in paths.items():
        run = measured.get(fmt) or _median_run("imuprop", path, repeat)
        size = sum(f.stat().st_size for f in path.rglob("*")) if path.is_dir() else path.stat().st_size
        above = run["rss_mb"] - base
        print(f"{fmt:13s} {size / 2**20:6.0f} MB {run['rss_mb']:6.0f} MB {above:11.0f} MB {above * 2**20 / size:6.2f}x")


def _zero_tail_table(crashed: dict[str, tuple[Path, Path]], zero_mib: int, repeat: int) -> None:
    print(f"\nzero-filled tail of {zero_mib} MiB after a crashed recording (target: <= {TARGET_ZERO_TAIL:g}x the time)")
    print(f"{'format':13s} {'without s':>10s} {'with s':>8s} {'ratio':>6s} {'RSS without':>12s} {'with':>7s}  verdict")
    for fmt, (cut, tail) in crashed.items():
        clean, zeros = _median_run("imuprop", cut, repeat), _median_run("imuprop", tail, repeat)
        if clean["messages"] != zeros["messages"] or clean["check"] != zeros["check"]:
            raise SystemExit(f"{fmt}: the zero tail changed what was read: {clean} vs {zeros}")
        ratio = zeros["seconds"] / clean["seconds"]
        verdict = "met" if ratio <= TARGET_ZERO_TAIL else f"missed: > {TARGET_ZERO_TAIL:g}x"
        print(
            f"{fmt:13s} {clean['seconds']:10.3f} {zeros['seconds']:8.3f} {ratio:5.2f}x "
            f"{clean['rss_mb']:9.0f} MB {zeros['rss_mb']:4.0f} MB  {verdict}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=200_000)
    parser.add_argument("--image-bytes", type=int, default=640 * 480)
    parser.add_argument("--image-every", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=3, help="processes per side and format (median taken)")
    parser.add_argument("--zero-tail-mib", type=int, default=64, help="zeros after the crashed logs, MiB")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _measure(*args.child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        paths = _write(Path(tmp), args.messages, args.image_bytes, args.image_every)
        print(
            f"{args.messages} IMU messages, one {args.image_bytes}-byte image every {args.image_every}; "
            f"targets: >= {TARGET_RATIO:g}x the baseline, >= 1 M msg/s for ROS 2 sqlite3 and MCAP\n"
            f"{'format':13s} {'imuprop msg/s':>14s} {'baseline msg/s':>15s} {'ratio':>6s} "
            f"{'cpu msg/s':>10s} {'cpu base':>10s} {'ratio':>6s} {'imuprop RSS':>12s} {'(file)':>8s} "
            f"{'baseline RSS':>13s} {'spread':>7s}  verdict"
        )
        measured: dict[str, dict[str, float]] = {}
        for fmt, path in paths.items():
            if fmt.startswith("csv"):
                continue  # no baseline reader: in the memory table only
            ours = measured[fmt] = _median_run("imuprop", path, args.repeat)
            base = _median_run("baseline", path, args.repeat)
            if ours["messages"] != base["messages"] or ours["check"] != base["check"]:
                raise SystemExit(f"{fmt}: imuprop and the baseline disagree: {ours} vs {base}")
            r_ours = ours["messages"] / ours["seconds"]
            r_base = base["messages"] / base["seconds"]
            c_ours = ours["messages"] / ours["cpu"]
            c_base = base["messages"] / base["cpu"]
            missed = []
            if r_ours / r_base < TARGET_RATIO:
                missed.append(f"ratio < {TARGET_RATIO:g}x")
            if r_ours < TARGET_RATE.get(fmt, 0.0):
                missed.append(f"< {TARGET_RATE[fmt] / 1e6:g} M msg/s")
            print(
                f"{fmt:13s} {r_ours:14,.0f} {r_base:15,.0f} {r_ours / r_base:5.1f}x "
                f"{c_ours:10,.0f} {c_base:10,.0f} {c_ours / c_base:5.1f}x "
                f"{ours['rss_mb']:9.0f} MB {ours['file_mb']:5.0f} MB {base['rss_mb']:10.0f} MB "
                f"{ours['spread']:6.2f}x  " + ("met" if not missed else "missed: " + ", ".join(missed))
            )

        _memory_table(paths, measured, args.repeat)
        _zero_tail_table(_crashed(Path(tmp), paths, args.zero_tail_mib << 20), args.zero_tail_mib, args.repeat)


if __name__ == "__main__":
    main()
