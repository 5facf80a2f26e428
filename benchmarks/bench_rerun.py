"""Writing a Rerun recording of 10⁶ samples, three runs and a reference, beside integrating them.

Run: ``python benchmarks/bench_rerun.py [--samples N] [--runs quat/exp/linear,...]``

The in-run baseline is the pipeline itself (integration of the three runs and their
drift against the reference) on the same stream; the recording is written with the
default decimation of the 3D transforms and, for comparison, with none.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from imuprop import rerun as rrw
from imuprop import simulate as sim
from imuprop.pipeline import run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--rate", type=float, default=1000.0, help="Hz")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many")
    parser.add_argument("--runs", default="quat/exp/linear,matrix/exp/linear,euler/rk4/linear")
    args = parser.parse_args()
    runs = args.runs.split(",")

    m = sim.motion("coning", rate_hz=args.rate, duration_s=args.samples / args.rate)
    stream = sim.to_stream(m, source="bench.csv")
    n = len(stream)
    run(stream.replace(t_ns=stream.t_ns[:1000], omega_b=stream.omega_b[:1000]), runs=runs)  # JIT warm-up

    # Best of a few repeats: the machine is shared, the minimum is the least disturbed figure.
    integrate_s = float("inf")
    for _ in range(args.repeat):
        t = time.perf_counter()
        result = run(stream, runs=runs)
        integrate_s = min(integrate_s, time.perf_counter() - t)
    print(f"{n} samples, best of {args.repeat}, runs {', '.join(runs)} + reference")
    print(f"{'step':<50}{'seconds':>9}{'× integrate':>13}{'file MB':>10}")
    print(f"{'integrate 3 runs + drift (baseline)':<50}{integrate_s:>9.3f}{1.0:>13.2f}{'':>10}")

    with tempfile.TemporaryDirectory() as tmp:
        for label, max_rows in (
            (f"write .rrd, orientation decimated above {rrw.MAX_TRANSFORMS}", rrw.MAX_TRANSFORMS),
            ("write .rrd, no decimation", max(n, 1)),
        ):
            path = Path(tmp) / "bench.rrd"
            write_s = float("inf")
            for _ in range(args.repeat):
                t = time.perf_counter()
                layout = rrw.save(path, result, max_transforms=max_rows)
                write_s = min(write_s, time.perf_counter() - t)
            size_mb = path.stat().st_size / 1e6
            print(f"{label:<50}{write_s:>9.3f}{write_s / integrate_s:>13.2f}{size_mb:>10.1f}")
            rows, drift = sum(layout.transform_rows.values()), sum(layout.drift_rows.values())
            print(f"{'':<4}transform rows {rows} (stride {layout.stride}), drift rows {drift}")
            path.unlink()


if __name__ == "__main__":
    main()
