"""Timestamp and data-quality checks, and the policies that repair them.

(First version: summary statistics and a strict check. Detection of every
anomaly kind and the repair policies land with the timing work.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from imuprop.errors import TimingError
from imuprop.model import Event, GyroStream, StreamSummary


@dataclass(frozen=True)
class TimingPolicy:
    """How anomalies are repaired (see the README's data-quality section)."""

    gap_factor: float = 5.0
    on_backwards: str = "auto"
    on_duplicate: str = "drop"
    on_nonfinite: str = "drop"
    on_gap: str = "bridge"


def summarize(stream: GyroStream, events: tuple[Event, ...] | list[Event] = ()) -> StreamSummary:
    """The report's ``stream`` block for the raw stream and the events found on it."""
    t = stream.t_ns
    dt = np.diff(t) if t.size > 1 else np.zeros(1, dtype=np.int64)
    median = int(np.median(dt))
    counts: dict[str, int] = {}
    for e in events:
        counts[e.kind] = counts.get(e.kind, 0) + int(e.data.get("count", 1))
    return StreamSummary(
        samples=int(t.size),
        t0_ns=int(t[0]) if t.size else 0,
        t1_ns=int(t[-1]) if t.size else 0,
        duration_s=float(t[-1] - t[0]) * 1e-9 if t.size else 0.0,
        rate_hz=1e9 / median if median > 0 else float("nan"),
        dt_min_ns=int(dt.min()),
        dt_median_ns=median,
        dt_max_ns=int(dt.max()),
        gaps=counts.get("gap", 0),
        duplicates=counts.get("duplicate", 0),
        backwards=counts.get("backwards", 0),
        nonfinite=counts.get("nonfinite", 0),
        saturated=counts.get("saturation", 0),
    )


def repair(stream: GyroStream, policy: TimingPolicy | None = None, **_: Any) -> tuple[GyroStream, list[Event]]:
    """Check the stream and repair it by ``policy``; returns the stream and the events."""
    if len(stream) < 2:
        raise TimingError(f"{stream.source}: expected at least 2 gyro samples, found {len(stream)}")
    dt = np.diff(stream.t_ns)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise TimingError(
            f"{stream.source}: expected strictly increasing timestamps, found t_ns[{i}]={stream.t_ns[i]} "
            f"after {stream.t_ns[i - 1]}"
        )
    if not np.all(np.isfinite(stream.omega_b)):
        i = int(np.argmax(~np.all(np.isfinite(stream.omega_b), axis=1)))
        raise TimingError(f"{stream.source}: expected finite rates, found non-finite omega at sample {i}")
    return stream, []
