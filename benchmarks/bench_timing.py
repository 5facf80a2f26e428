"""Throughput of the timing checks and repairs, beside an in-run baseline.

Run: ``python benchmarks/bench_timing.py [N]`` (default 10⁷ samples).

The baseline is the least any check must do: one pass computing the intervals
and their median plus one pass testing ω for finiteness. Figures are samples
per second and the ratio of each step's time to the baseline's.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np

from imuprop.model import GyroStream
from imuprop.options import TimingPolicy
from imuprop.quality import detect, repair


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def streams(n: int) -> tuple[GyroStream, GyroStream]:
    rng = np.random.default_rng(0)
    t = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(4_500_000, 5_500_000, n)).astype(np.int64)
    omega = rng.normal(0.0, 1.0, (n, 3))
    clean = GyroStream(t, omega, "bench", "sim", time_source="header", alt_t_ns=t + 1_000_000)
    # 0.1 % duplicated stamps, 0.01 % NaN rows, 100 adjacent swaps, 10 holes of 100 samples.
    t2, w2 = t.copy(), omega.copy()
    dup = rng.choice(n - 1, n // 1000, replace=False) + 1
    t2[dup] = t2[dup - 1]
    w2[rng.choice(n, n // 10_000, replace=False)] = np.nan
    swap = rng.choice(np.arange(2, n - 2, 4), 100, replace=False)
    t2[swap], t2[swap + 1] = t2[swap + 1].copy(), t2[swap].copy()
    w2[swap], w2[swap + 1] = w2[swap + 1].copy(), w2[swap].copy()
    keep = np.ones(n, dtype=bool)
    for start in rng.choice(np.arange(1000, n - 1000, 10_000), 10, replace=False):
        keep[start : start + 100] = False
    dirty = GyroStream(t2[keep], w2[keep], "bench", "sim", time_source="header", alt_t_ns=t[keep] + 1_000_000)
    return clean, dirty


def main() -> None:
    n = int(float(sys.argv[1])) if len(sys.argv) > 1 else 10_000_000
    clean, dirty = streams(n)

    def baseline() -> None:
        np.median(np.diff(clean.t_ns))
        np.isfinite(clean.omega_b).all(axis=1)

    base = best_of(baseline)
    policy = TimingPolicy(on_backwards="sort", on_duplicate="average")
    rows = [
        ("baseline: median dt + finiteness", base),
        ("detect, clean stream", best_of(lambda: detect(clean))),
        ("repair, clean stream", best_of(lambda: repair(clean))),
        ("detect, dirty stream", best_of(lambda: detect(dirty))),
        ("repair, dirty stream (sort, average)", best_of(lambda: repair(dirty, policy))),
    ]
    events = detect(dirty)
    print(f"{n:,} samples; dirty stream: {len(events):,} events")
    print(f"{'step':40s} {'seconds':>9s} {'M samples/s':>12s} {'× baseline':>11s}")
    for name, sec in rows:
        print(f"{name:40s} {sec:9.3f} {n / sec / 1e6:12.1f} {sec / base:11.1f}")


if __name__ == "__main__":
    main()
