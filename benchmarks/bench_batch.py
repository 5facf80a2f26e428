"""Many logs through ``compare``'s pipeline on the embedded Dask cluster, against one after another in one process.

    python benchmarks/bench_batch.py [--logs 200] [--samples 100000] [--workers N] [--distinct 8]

``--distinct`` simulated CSV logs (coning and Euler-sinusoid motions with their
truth, jittered, each of ``--samples`` samples) are hard-linked to ``--logs``
paths in a temporary folder, so that 200 logs need the disk of 8. The baseline
runs :func:`imuprop.batch.process_log` over every path one after another in a
fresh process (after one warm-up log, so numba's loading is not counted), half
of them before the cluster's run and half after, so that a machine whose speed
drifts (a shared one does) moves both figures alike;
``run_batch`` then does the same work on a local cluster of ``--workers``
processes (default one per core), warmed up the same way, table writing and
consolidation included (the cluster's start is printed apart). Printed: both
wall times, the speed-up, and the per-log overhead: the workers' CPU seconds
beyond the baseline's, per log, which other load on the machine does not
change; the CPU this process spent meanwhile (the scheduler, the nannies and
the table), on the same cores; and the load average, which says how free the
cores were.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def make_logs(folder: Path, *, logs: int, distinct: int, samples: int) -> list[Path]:
    from imuprop import simulate
    from imuprop.simulate.logs import write_log

    sources = []
    for k in range(distinct):
        name = ("coning", "euler-sine")[k % 2]
        m = simulate.motion(name, rate_hz=200.0, duration_s=(samples - 1) / 200.0, jitter=0.01, seed=k)
        path = folder / f"source_{k}.csv"
        write_log(path, simulate.to_stream(m, source=str(path)))
        sources.append(path)
    paths = []
    for i in range(logs):
        link = folder / "logs" / f"log_{i:04d}.csv"
        link.parent.mkdir(exist_ok=True)
        os.link(sources[i % distinct], link)
        paths.append(link)
    return paths


def _cpu_s() -> float:
    return time.process_time()


_BASELINE = """
import sys, time
from imuprop.batch import process_log
from imuprop.logrun import LogOptions
from imuprop.options import DEFAULT_RUNS
paths = sys.argv[1:]
process_log(paths[0], LogOptions(), DEFAULT_RUNS)  # warm-up: numba's compiled loops loaded
start, cpu = time.perf_counter(), time.process_time()
failed = sum(process_log(p, LogOptions(), DEFAULT_RUNS).error is not None for p in paths)
print(time.perf_counter() - start, time.process_time() - cpu, failed)
"""


def _one_after_another(paths: list[Path]) -> tuple[float, float]:
    """Wall and CPU seconds of :func:`imuprop.batch.process_log` over ``paths``, one after another in a fresh process.

    A process of its own, so that the cluster's run leaves nothing behind in it (this process hosts the
    scheduler and the nannies, and runs a few per cent slower after them).
    """
    res = subprocess.run(
        [sys.executable, "-c", _BASELINE, *map(str, paths)], capture_output=True, text=True, check=True
    )
    wall, cpu, failed = res.stdout.split()
    assert int(failed) == 0, f"{failed} logs failed in the baseline"
    return float(wall), float(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=200)
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--distinct", type=int, default=8)
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()

    from imuprop.batch import dask_client, process_log, run_batch
    from imuprop.logrun import LogOptions
    from imuprop.options import DEFAULT_RUNS

    workers = args.workers or os.cpu_count() or 1
    options = LogOptions()
    print(f"load average at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        start = time.perf_counter()
        paths = make_logs(folder, logs=args.logs, distinct=min(args.distinct, args.logs), samples=args.samples)
        print(f"{len(paths)} logs of {args.samples} samples ({time.perf_counter() - start:.1f} s to write)")

        process_log(str(paths[0]), options, DEFAULT_RUNS)  # numba's compiled loops cached before any timing
        half = len(paths) // 2
        first = _one_after_another(paths[:half])

        start = time.perf_counter()
        with dask_client(workers=workers) as client:
            started = time.perf_counter() - start
            client.run(process_log, str(paths[0]), options, DEFAULT_RUNS)  # the same warm-up on every worker
            before = client.run(_cpu_s)
            start, client_cpu = time.perf_counter(), _cpu_s()
            summary = run_batch(
                paths,
                folder / "results.parquet",
                options=options,
                runs=DEFAULT_RUNS,
                scheduler=client.scheduler.address,
            )
            cluster, client_cpu = time.perf_counter() - start, _cpu_s() - client_cpu
            after = client.run(_cpu_s)
        assert not summary.failed, summary.failed[:3]
        cluster_cpu = sum(after[w] - before[w] for w in after)
        second = _one_after_another(paths[half:])

    n = len(paths)
    sequential, sequential_cpu = first[0] + second[0], first[1] + second[1]
    print(
        f"one process, one after another: {sequential:8.2f} s  ({sequential / n * 1e3:7.1f} ms per log; "
        f"{first[0] / max(half, 1) * 1e3:.1f} before the cluster, {second[0] / (n - half) * 1e3:.1f} after)"
    )
    print(f"local cluster, {workers} workers:     {cluster:8.2f} s  ({cluster / n * 1e3:7.1f} ms per log)")
    print(f"speed-up: {sequential / cluster:.2f}x (target >= 1.7x on 2 cores)")
    print(f"cluster start: {started:.1f} s (once per batch, not in the figures above)")
    print(
        f"per-log overhead: {(cluster_cpu - sequential_cpu) / n * 1e3:.1f} ms of CPU per log "
        f"({cluster_cpu / n * 1e3:.1f} ms on the workers against {sequential_cpu / n * 1e3:.1f} ms in one process)"
    )
    print(
        f"this process meanwhile (scheduler, nannies, table): {client_cpu / n * 1e3:.1f} ms of CPU per log, "
        "on the same cores as the workers"
    )
    print(f"speed-up the CPU figures allow on {workers} free cores: {workers * sequential_cpu / cluster_cpu:.2f}x")
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (the speed-up needs the cores free of other work)")


if __name__ == "__main__":
    main()
