"""Timestamp and data-quality checks, and the repairs their policies ask for.

Detection (:func:`detect`) looks at the raw stream, exactly as read, and turns
every anomaly into an :class:`~imuprop.model.Event`:

* ``gap``: an interval longer than ``gap_factor`` × the median interval (the
  median of the positive intervals). The default factor 5 is above the spacing
  of jittery logs that only drop the odd sample (the x-io table runs at 10 ms
  with intervals up to 30 ms) and below real outages (the AR.Drone bag stops
  for 120 ms … 1 s at 20 ms).
* ``duplicate``: a sample whose timestamp an earlier sample already had (in a
  stream that never steps backwards, dt = 0). One event per group of equal
  stamps; ``count`` is the number of surplus samples, ``values_equal`` says
  whether they repeat the same rates.
* ``backwards``: dt < 0. One event per run of consecutive backward steps;
  ``count`` is the number of steps.
* ``nonfinite``: rows of ω holding NaN or ±inf; one event per run of rows.
* ``implausible``: finite rows with an axis beyond ±10⁴ rad/s
  (:data:`IMPLAUSIBLE_RATE_RAD_S`); one event per run of rows. Such a number is
  a corrupted sample (a flipped exponent bit), not a rotation, and integrating
  it overflows the whole trajectory to NaN. They are repaired by the non-finite
  policy (``--on-nonfinite drop|error``) exactly like NaN rows.
* ``saturation``: samples pinned at an axis's full scale: the one given
  (``TimingPolicy.full_scale_rad_s``), the converter's last code, or the
  axis's largest value held over consecutive samples, never one sample at the
  log's maximum (see :func:`saturation_runs`); one event per run, ``count`` samples.
* ``units``: rates that do not fit the unit the reader assumed: |ω| too large
  for rad/s, or too small for the tilt the accelerometer sees (see
  :func:`units_check`); or a median sample rate outside 0.1 Hz … 100 kHz,
  stamps in another unit than the one read (:func:`rate_check`).
* ``jitter``: one event when more than 1 % of the intervals lie more than 5 %
  from the median; the dt percentiles are in its data and in
  ``StreamSummary.jitter`` (:func:`jitter_stats`).

Repair (:func:`repair`) applies :class:`TimingPolicy` in a fixed order —
non-finite rows, backward steps, duplicates, then gaps, which are found again
on the repaired stream because dropping rows can open new ones — and records
on each event what was done (``action``) and to how many samples
(``samples_touched``). :func:`summarize` counts the events into the report's
``stream`` block and lists the repairs in ``repairs``.

An ``error`` policy raises :class:`~imuprop.errors.TimingError` naming the
first offending sample by its index in the stream as read and its timestamp.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.errors import TimingError
from imuprop.eventdata import (
    BackwardsData,
    DuplicateData,
    GapData,
    ImplausibleData,
    NonfiniteData,
    SaturationData,
    payload,
)
from imuprop.model import Event, GyroStream, StreamSummary
from imuprop.options import IMPLAUSIBLE_RATE_RAD_S, TimingPolicy
from imuprop.progress import Progress

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# A gap longer than this is a clock jump (a stamp source switching from time since
# boot to epoch time, say), not an outage: bridging it would integrate the ω model
# across hours or decades. --on-gap bridge refuses it; split integrates either side.
CLOCK_JUMP_NS = 3_600_000_000_000

# A median sample rate outside this band is not an IMU's: the stamps are in
# another unit than the one read (ns read as s gives 2e-7 Hz for 200 Hz data).
RATE_PLAUSIBLE_HZ = (0.1, 100_000.0)
_TIME_UNITS_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}

# Above this 99th percentile of |ω| a stream cannot be rad/s: 35 rad/s is just
# over 2000 deg/s, the largest full scale of common MEMS gyros. Real rad/s logs
# stay well below it (the sparkfun bag, which saturates, has p99 18.5 rad/s),
# while deg/s numbers of ordinary motion read 57× larger (the x-io table: p99
# 201 deg/s). A percentile, not the maximum, so a few spikes cannot trigger it.
UNITS_P99_LIMIT_RAD_S = 35.0
DEG = math.pi / 180.0

# The tilt test of units_check: gravity directions from 0.5 s windows whose
# samples all read |a| within 5 % of g; pairs tilting more than 10°; flagged
# when the gyro shows under a fifth of that rotation over at least 3 pairs
# (rad/s numbers read as deg/s show 1/57; the x-io table read right shows 1.09).
STANDARD_GRAVITY = 9.80665
TILT_WINDOW_NS = 500_000_000
TILT_STATIC_TOL = 0.05
TILT_MIN_DEG = 10.0
TILT_MIN_PAIRS = 3
TILT_LAGS = (1, 2, 4, 8, 16)
TILT_RATIO_LIMIT = 0.2

# Saturation: samples within this fraction of an axis's full scale sit at it (one
# LSB of a 12-bit or finer converter, so the +full-scale and −full-scale codes
# count as one level).
SATURATION_LEVEL_TOL = 1e-3
# Without a full scale given or read from the converter's codes, an axis is taken
# as clipped at its largest |ω| only when that level is held for this many
# consecutive samples (one sample, or several apart, at the maximum is merely the
# log's peak) ...
SATURATION_MIN_RUN = 2
# ... and the band this far below the level holds no more samples than the level
# itself: clipping piles samples up at full scale, a free signal thins out towards
# its extreme (a sinusoid has ~5× more samples in the band than at its crest).
SATURATION_BAND = 0.02
# The converter's codes: an axis whose values are all integer multiples of one
# step (to this fraction of it), over at least this many distinct magnitudes, and
# whose largest magnitude is 2^(b−1) or 2^(b−1) − 1 steps for a b-bit converter
# (b from 12 up), is at that converter's last code.
CODE_STEP_TOL = 1e-3
CODE_MIN_LEVELS = 32
CODE_MIN_BITS = 12
# The step is read from this many samples spread over the log (every value is then checked against it).
CODE_SAMPLE = 65_536

# Jitter is reported when more than JITTER_FRACTION of the intervals lie more
# than JITTER_REL from the median.
JITTER_REL = 0.05
JITTER_FRACTION = 0.01
JITTER_PERCENTILES = (1, 5, 50, 95, 99)


# --- small array helpers ---------------------------------------------------------


def _runs(mask: BoolArray) -> tuple[IntArray, IntArray]:
    """Start and end (exclusive) indices of the runs of True in a 1-D mask."""
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.diff(padded)
    return np.flatnonzero(edges == 1).astype(np.int64), np.flatnonzero(edges == -1).astype(np.int64)


def finite_rows(values: FloatArray) -> BoolArray:
    """``(N,)`` True where every entry of the ``(N, k)`` row is finite."""
    # A row sum is non-finite whenever an entry is; only those rows need a closer look
    # (a sum can also overflow to inf with all entries finite). Summed column by column:
    # numpy's reductions along a short last axis are several times slower.
    total = values[:, 0].copy()
    with np.errstate(over="ignore", invalid="ignore"):  # inf and inf − inf are what is looked for
        for j in range(1, values.shape[1]):
            total += values[:, j]
    ok: BoolArray = np.isfinite(total)
    suspect = np.flatnonzero(~ok)
    if suspect.size:
        ok[suspect] = np.all(np.isfinite(values[suspect]), axis=1)
    return ok


def plausible_rows(values: FloatArray) -> BoolArray:
    """``(N,)`` True where every entry of the ``(N, 3)`` rate row is finite and within ±10⁴ rad/s."""
    return _RateRows.of(values).plausible


class _RateRows(NamedTuple):
    """Rows of ``(N, 3)`` rates: ``finite`` (:func:`finite_rows`) and ``big`` (beyond ±10⁴ rad/s), found once."""

    finite: BoolArray
    big: BoolArray

    @classmethod
    def of(cls, values: FloatArray) -> _RateRows:
        return cls(finite_rows(values), _big_rows(values))

    @property
    def plausible(self) -> BoolArray:
        """:func:`plausible_rows`."""
        ok: BoolArray = self.finite & ~self.big
        return ok


def _big_rows(values: FloatArray) -> BoolArray:
    """``(N,)`` True where an entry of the ``(N, 3)`` rate row is beyond ±10⁴ rad/s (±inf included, NaN not)."""
    with np.errstate(invalid="ignore"):
        big: BoolArray = np.abs(values[:, 0]) > IMPLAUSIBLE_RATE_RAD_S
        for j in range(1, values.shape[1]):
            big |= np.abs(values[:, j]) > IMPLAUSIBLE_RATE_RAD_S
    return big


def abs_omega_range(omega_b: FloatArray) -> tuple[float, float] | None:
    """Smallest and largest |ω| in rad/s over the finite rows of ``(N, 3)`` rates, without overflow.

    ``None`` when no row is finite. A norm of 1e200 rad/s is returned as such,
    not as inf (each row is scaled by its largest entry before squaring).
    """
    rows = omega_b[finite_rows(omega_b)]
    if rows.shape[0] == 0:
        return None
    # Column by column: numpy reduces rows of three slowly; the same operations in the same order.
    x, y, z = (np.abs(rows[:, k]) for k in range(3))
    scale = np.maximum(np.maximum(x, y), z)
    safe = np.where(scale > 0.0, scale, 1.0)
    x, y, z = x / safe, y / safe, z / safe
    norm = scale * np.sqrt((x * x + y * y) + z * z)
    return float(norm.min()), float(norm.max())


def in_time_order(t_ns: IntArray) -> IntArray:
    """``t_ns`` itself when it never decreases, else its values sorted (the stream's clock in time order)."""
    if t_ns.size < 2 or not np.any(t_ns[1:] < t_ns[:-1]):
        return t_ns
    out: IntArray = np.sort(t_ns, kind="stable")
    return out


def median_dt_ns(t_ns: IntArray) -> int:
    """Median of the positive intervals of ``t_ns`` in ns, truncated (0 when there is none)."""
    dt = _positive_steps(t_ns)
    return int(np.median(dt)) if dt.size else 0


def _positive_steps(t_ns: IntArray) -> IntArray:
    steps = np.diff(np.asarray(t_ns, dtype=np.int64))
    dt: IntArray = steps[steps > 0].astype(np.int64, copy=False)
    return dt


class Intervals(NamedTuple):
    """:func:`median_dt_ns` and :func:`jitter_stats` of one clock, taken together (:func:`intervals`)."""

    median_ns: int
    jitter: dict[str, Any]


def intervals(t_ns: IntArray) -> Intervals:
    """The median and the jitter statistics of the positive intervals of ``t_ns`` from one selection.

    The median is the percentiles' 50th (the same number: both average the two
    middle intervals, exactly for intervals below 2⁵³ ns), truncated to ns as
    :func:`median_dt_ns`'s. Every check of a stream shares it.
    """
    stats, median = _jitter(_positive_steps(t_ns))
    return Intervals(int(median), stats)


def take(stream: GyroStream, index: IntArray | slice) -> GyroStream:
    """The stream restricted to ``index`` (an index array or slice; every per-sample array alike)."""
    return stream.replace(
        t_ns=stream.t_ns[index],
        omega_b=stream.omega_b[index],
        accel=None if stream.accel is None else stream.accel[index],
        alt_t_ns=None if stream.alt_t_ns is None else stream.alt_t_ns[index],
        dtheta_b=None if stream.dtheta_b is None else stream.dtheta_b[index],
    )


def _sample(stream: GyroStream, index: int) -> str:
    return f"sample {index} (t_ns={int(stream.t_ns[index])})"


# --- statistics --------------------------------------------------------------------


def jitter_stats(t_ns: IntArray) -> dict[str, Any]:
    """Percentiles of the positive sample intervals.

    Args:
        t_ns: ``(N,) int64`` sample times.

    Returns:
        JSON-safe dict: ``intervals`` (number of positive intervals), ``p1_ns`` …
        ``p99_ns`` (percentiles, rounded to ns), ``mean_ns``, ``std_ns`` and
        ``off_median_fraction``, the fraction of intervals more than 5 % away
        from the median. Empty intervals give zeros.
    """
    return _jitter(_positive_steps(t_ns))[0]


def _jitter(dt: IntArray) -> tuple[dict[str, Any], float]:
    """:func:`jitter_stats` of the positive intervals ``dt``, and their median (0 for none)."""
    out: dict[str, Any] = {"intervals": int(dt.size)}
    if dt.size == 0:
        out.update({f"p{p}_ns": 0 for p in JITTER_PERCENTILES})
        out.update(mean_ns=0.0, std_ns=0.0, off_median_fraction=0.0)
        return out, 0.0
    pct = np.percentile(dt, JITTER_PERCENTILES)
    out.update({f"p{p}_ns": round(float(v)) for p, v in zip(JITTER_PERCENTILES, pct, strict=True)})
    med = float(pct[JITTER_PERCENTILES.index(50)])
    mean = float(dt.mean())
    out["mean_ns"] = mean
    # Two-pass variance on int64 deviations from the rounded mean: exact enough, no float copy.
    dev = dt - np.int64(round(mean))
    out["std_ns"] = math.sqrt(max(float(np.dot(dev, dev)) / dt.size - (mean - round(mean)) ** 2, 0.0))
    lo, hi = med * (1.0 - JITTER_REL), med * (1.0 + JITTER_REL)
    out["off_median_fraction"] = float(np.count_nonzero((dt < lo) | (dt > hi)) / dt.size)
    return out, med


class SaturationRun(NamedTuple):
    """A run of consecutive samples at an axis's full scale.

    Attributes:
        start: first sample (index in the stream as given).
        stop: one past the last sample.
        axis: 0, 1 or 2 (x, y, z).
        level_rad_s: the full scale, rad/s.
        basis: how the full scale is known: ``given`` (``full_scale_rad_s``),
            ``codes`` (the converter's last code, :func:`converter_step`) or
            ``held`` (the axis's largest |ω|, held for consecutive samples).
    """

    start: int
    stop: int
    axis: int
    level_rad_s: float
    basis: str


def converter_step(magnitudes: FloatArray) -> float | None:
    """The step of the converter behind one axis, when its values show one.

    The step is the smallest spacing of the distinct magnitudes (zero included)
    among up to ``CODE_SAMPLE`` samples spread over the axis; every magnitude
    of the axis must then be an integer multiple of it.

    Args:
        magnitudes: ``(N,)`` finite |ω| of one axis, rad/s.

    Returns:
        The step in rad/s, when every magnitude is an integer multiple of it and
        the samples hold at least ``CODE_MIN_LEVELS`` distinct magnitudes; else
        ``None`` (unquantised values).
    """
    spread = magnitudes[:: max(1, magnitudes.size // CODE_SAMPLE)]
    levels = np.unique(spread[spread > 0])
    if levels.size < CODE_MIN_LEVELS:
        return None
    step = float(np.min(np.diff(np.concatenate(([0.0], levels)))))
    for values in (spread, magnitudes):  # the spread first: an unquantised axis fails on it, for far less
        codes = values / step
        if float(np.max(np.abs(codes - np.round(codes)))) > CODE_STEP_TOL:
            return None
    return step


def _axis_full_scale(a: FloatArray, full_scale_rad_s: float | None) -> tuple[float, str] | None:
    """The full scale of one axis of |ω| and how it is known, or ``None`` when it shows no clipping."""
    if full_scale_rad_s is not None:
        return float(full_scale_rad_s), "given"
    level = float(a.max()) if a.size else 0.0
    if level <= 0.0:
        return None
    step = converter_step(a)
    if step is not None:
        code = round(level / step)
        if code >= 2 ** (CODE_MIN_BITS - 1) - 1 and ((code + 1) & code == 0 or code & (code - 1) == 0):
            return level, "codes"
    pinned = a >= level * (1.0 - SATURATION_LEVEL_TOL)
    at = int(np.count_nonzero(pinned))
    if 2 * at >= a.size:
        return None  # constant, or nearly: not clipped
    band = int(np.count_nonzero(a >= level * (1.0 - SATURATION_BAND))) - at
    starts, stops = _runs(pinned)
    if band > at or int(np.max(stops - starts)) < SATURATION_MIN_RUN:
        return None
    return level, "held"


def saturation_runs(omega_b: FloatArray, full_scale_rad_s: float | None = None) -> list[SaturationRun]:
    """Runs of samples pinned at an axis's full scale.

    The full scale of an axis is ``full_scale_rad_s`` when given; else the
    converter's last code, when the axis's values are codes of a 12-bit or
    finer converter and its largest |ω| is the last one (:func:`converter_step`);
    else its largest |ω| L, only when L is held for at least two consecutive
    samples, the samples at L (within 0.1 %, so the +full-scale and −full-scale
    codes count as one level) are fewer than half of all, and the band
    [0.98 L, L) below holds no more samples than L: clipping piles samples up
    at the full scale, a free signal thins out towards its extreme. One sample
    at the log's largest value, or several apart, is not saturation.

    Args:
        omega_b: ``(N, 3)`` rates; non-finite entries are ignored.
        full_scale_rad_s: the gyro's full scale, rad/s, when known; every
            sample at or beyond it is saturated.

    Returns:
        One :class:`SaturationRun` per run of consecutive pinned samples, in order.
    """
    out: list[SaturationRun] = []
    values = np.asarray(omega_b, dtype=np.float64)
    if values.ndim != 2:
        return out
    mag = np.empty(values.shape[::-1])
    np.abs(values.T, out=mag)  # an axis a row: every pass below reads at unit stride
    np.copyto(mag, 0.0, where=~np.isfinite(mag))
    for axis, a in enumerate(mag):
        found = _axis_full_scale(a, full_scale_rad_s)
        if found is None:
            continue
        level, basis = found
        starts, stops = _runs(a >= level * (1.0 - SATURATION_LEVEL_TOL))
        out.extend(SaturationRun(int(s), int(e), axis, level, basis) for s, e in zip(starts, stops, strict=True))
    return sorted(out)


def tilt_consistency(t_ns: IntArray, omega_b: FloatArray, accel: FloatArray) -> dict[str, Any] | None:
    """How much rotation the gyro shows for the tilt the accelerometer sees.

    The stream is cut into 0.5 s windows; a window whose every sample has
    |a| within 5 % of g gives a gravity direction. Between two such windows
    (1, 2, 4, 8 or 16 still windows apart) the tilt angle θ can be no
    larger than the gyro's path length L = ∫|ω| dt (rotation about the vertical
    adds to L, never to θ). Pairs with θ > 10° give ratios L/θ: about 1 or more
    when the rates are in the unit claimed, about 1/57 when rad/s numbers were
    read as deg/s.

    Args:
        t_ns: ``(N,)`` strictly increasing stamps.
        omega_b: ``(N, 3)`` rates in rad/s.
        accel: ``(N, 3)`` specific force in m/s².

    Returns:
        ``{"pairs": int, "median_ratio": float}`` over the pairs with θ > 10°,
        or ``None`` when the stamps are not increasing or no pair qualifies.
    """
    n = t_ns.size
    if n < 3 or np.any(np.diff(t_ns) <= 0):
        return None
    a = np.where(np.isfinite(accel), accel, np.nan)
    static = np.abs(so3.row_norms(a) - STANDARD_GRAVITY) < TILT_STATIC_TOL * STANDARD_GRAVITY
    window = (t_ns - t_ns[0]) // TILT_WINDOW_NS
    starts = np.flatnonzero(np.concatenate(([True], np.diff(window) != 0)))
    sizes = np.diff(np.append(starts, n))
    ok = (np.minimum.reduceat(static.astype(np.int8), starts) == 1) & (sizes >= 3)
    k = np.flatnonzero(ok)
    if k.size < 2:
        return None
    mean_a = np.add.reduceat(np.where(static[:, None], a, 0.0), starts, axis=0)[k]
    g = mean_a / np.linalg.norm(mean_a, axis=1, keepdims=True)
    # Non-finite and implausible entries (corrupted values, not rotation) count as rest.
    rate = np.linalg.norm(np.where(np.abs(omega_b) <= IMPLAUSIBLE_RATE_RAD_S, omega_b, 0.0), axis=1)
    path = np.concatenate(([0.0], np.cumsum(rate[:-1] * np.diff(t_ns) * 1e-9)))[(starts + sizes // 2)[k]]
    # Still windows 1, 2, 4 … 16 apart: slow tilting needs a few windows to pass 10°.
    theta_all, length_all = [], []
    for lag in TILT_LAGS:
        if lag >= k.size:
            break
        theta_all.append(np.arccos(np.clip(np.sum(g[lag:] * g[:-lag], axis=1), -1.0, 1.0)))
        length_all.append(path[lag:] - path[:-lag])
    theta, length = np.concatenate(theta_all), np.concatenate(length_all)
    sel = theta > np.radians(TILT_MIN_DEG)
    if not np.any(sel):
        return None
    return {"pairs": int(np.count_nonzero(sel)), "median_ratio": float(np.median(length[sel] / theta[sel]))}


def units_check(stream: GyroStream, plausible: BoolArray | None = None) -> Event | None:
    """A ``units`` event when |ω| does not fit the unit the reader assumed.

    Two independent tests:

    * too large: the 99th percentile of |ω| over finite rows (the sample at
      that rank, no interpolation) above 35 rad/s
      (2000 deg/s, the largest common gyro full scale) cannot be rad/s; a stream
      labelled rad/s is flagged as probably deg/s (one the reader converted from
      deg/s is flagged too: its numbers fit neither unit).
    * too small, when the stream has an accelerometer: the gyro shows less
      than a fifth of the rotation the accelerometer's tilt needs (median over
      at least 3 window pairs, :func:`tilt_consistency`); a stream labelled deg/s
      is flagged as probably rad/s. Magnitudes alone cannot tell rad/s numbers
      read as deg/s from slow motion; without an accelerometer it is not checked.

    The label is ``stream.meta["gyro_unit"]`` when the reader recorded one,
    else rad/s (sensor_msgs/Imu and simulated streams). ``plausible``, when
    given, is :func:`plausible_rows` of the rates, already found.
    """
    omega = stream.omega_b
    # Corrupted values are the implausible events' business.
    finite = plausible_rows(omega) if plausible is None else plausible
    if np.count_nonzero(finite) < 2:
        return None
    label = str(stream.meta.get("gyro_unit", "rad/s"))
    rows = omega if finite.all() else omega[finite]
    # Order statistics of |ω|² (inverted_cdf picks samples, so the square root commutes).
    squared = np.einsum("ij,ij->i", rows, rows)
    p50, p99, top = (math.sqrt(float(v)) for v in np.quantile(squared, [0.5, 0.99, 1.0], method="inverted_cdf"))
    data: dict[str, Any] = {
        "label": label,
        "p50_abs_omega_rad_s": p50,
        "p99_abs_omega_rad_s": p99,
        "max_abs_omega_rad_s": top,
        "limit_rad_s": UNITS_P99_LIMIT_RAD_S,
        "count": 1,
    }
    t0, t1 = int(stream.t_ns.min()), int(stream.t_ns.max())
    if p99 > UNITS_P99_LIMIT_RAD_S:
        raw_p99 = p99 / DEG if label == "deg/s" else p99
        suspected = "deg/s" if label == "rad/s" else "unknown"
        advice = f"; as deg/s it would be {p99 * DEG:.3g} rad/s" if suspected == "deg/s" else ""
        detail = (
            f"{stream.source}: 99th percentile of |ω| is {raw_p99:.4g} {label}, above the "
            f"{UNITS_P99_LIMIT_RAD_S:g} rad/s (2000 deg/s) no common gyro exceeds; the rates look like "
            f"{suspected}{advice}"
        )
        return Event("units", t0, t1, detail, {**data, "suspected": suspected, "test": "p99"})
    if stream.accel is None:
        return None
    tilt = tilt_consistency(stream.t_ns, omega, stream.accel)
    if tilt is None or tilt["pairs"] < TILT_MIN_PAIRS or tilt["median_ratio"] >= TILT_RATIO_LIMIT:
        return None
    suspected = "rad/s" if label == "deg/s" else "unknown"
    detail = (
        f"{stream.source}: the gyro turns {tilt['median_ratio']:.3g} × the tilt the accelerometer sees "
        f"(median of {tilt['pairs']} still-window pairs; at least 1 expected); the rates are too small"
        + ("; the numbers look like rad/s read as deg/s (57.3× too small)" if suspected == "rad/s" else "")
    )
    return Event("units", t0, t1, detail, {**data, **tilt, "suspected": suspected, "test": "tilt"})


def rate_check(stream: GyroStream, median_ns: int | None = None) -> Event | None:
    """A ``units`` event (``test: rate``) when the median sample rate is outside 0.1 Hz … 100 kHz.

    The evidence is the median interval and rate; when the reader recorded the
    time unit (``meta["time_unit"]``), ``likely_unit`` names the unit that
    would put the rate nearest 200 Hz among those giving 1 Hz … 10 kHz.
    ``median_ns``, when given, is the stream's :func:`median_dt_ns`, already taken.
    """
    median = median_dt_ns(in_time_order(stream.t_ns)) if median_ns is None else median_ns
    if median <= 0:
        return None
    rate = 1e9 / median
    lo, hi = RATE_PLAUSIBLE_HZ
    if lo <= rate <= hi:
        return None
    label = str(stream.meta.get("time_unit", ""))
    likely: str | None = None
    if label in _TIME_UNITS_S:
        fits = {
            u: rate * _TIME_UNITS_S[label] / scale
            for u, scale in _TIME_UNITS_S.items()
            if u != label and 1.0 <= rate * _TIME_UNITS_S[label] / scale <= 10_000.0
        }
        if fits:
            likely = min(fits, key=lambda u: abs(math.log(fits[u] / 200.0)))
    detail = (
        f"{stream.source}: the median interval {median * 1e-9:.6g} s gives {rate:.4g} Hz, outside the "
        f"{lo:g} Hz … {hi:g} Hz of any IMU; the timestamps are probably not in the unit read"
        + (f" ({label}); they look like {likely}" if likely else "")
    )
    data = {"test": "rate", "median_dt_ns": median, "rate_hz": rate, "label": label or None, "count": 1}
    data["suspected"] = likely
    return Event("units", int(stream.t_ns.min()), int(stream.t_ns.max()), detail, data)


# --- detection ------------------------------------------------------------------------


def _raw(index_of: IntArray | None, i: int) -> int:
    return int(index_of[i]) if index_of is not None else int(i)


def _gap_events(stream: GyroStream, median_ns: int, factor: float, index_of: IntArray | None = None) -> list[Event]:
    t = stream.t_ns
    if median_ns <= 0 or t.size < 2:
        return []
    dt = np.diff(t)
    idx = np.flatnonzero(dt > factor * median_ns) + 1
    events = []
    for i in idx.tolist():
        d = int(dt[i - 1])
        raw_i = _raw(index_of, i)
        events.append(
            Event(
                "gap",
                int(t[i - 1]),
                int(t[i]),
                f"no sample for {d * 1e-9:.6g} s before sample {raw_i}: {d / median_ns:.3g} × the median interval "
                f"{median_ns * 1e-6:.4g} ms",
                GapData(
                    index=raw_i,
                    dt_ns=d,
                    median_dt_ns=median_ns,
                    factor=d / median_ns,
                    missing=max(round(d / median_ns) - 1, 0),
                    count=1,
                ),
            )
        )
    return events


def _duplicate_events(stream: GyroStream, index_of: IntArray | None = None) -> list[Event]:
    t, omega = stream.t_ns, stream.omega_b
    if t.size < 2:
        return []
    dt = np.diff(t)
    # Monotonic streams have their duplicates adjacent (dt = 0); otherwise group equal stamps.
    order = np.arange(t.size) if not np.any(dt < 0) else np.argsort(t, kind="stable")
    ts = t[order]
    same = ts[1:] == ts[:-1]
    if not np.any(same):
        return []
    starts, stops = _runs(same)
    events = []
    for s, e in zip(starts, stops, strict=True):
        members = np.sort(order[s : e + 1])  # the whole group, positions in `stream`
        rows = omega[members]
        equal = bool(np.all(rows == rows[0]))
        count = int(e - s)
        stamp = int(ts[s])
        raw = [_raw(index_of, int(i)) for i in members]
        events.append(
            Event(
                "duplicate",
                stamp,
                stamp,
                f"{count + 1} samples share t_ns={stamp} (samples {', '.join(map(str, raw[:4]))}"
                f"{', …' if len(raw) > 4 else ''}), {'same' if equal else 'different'} rates",
                DuplicateData(index=raw[1], first_index=raw[0], count=count, values_equal=equal),
            )
        )
    return events


def _backwards_events(stream: GyroStream, index_of: IntArray | None = None) -> list[Event]:
    t = stream.t_ns
    if t.size < 2:
        return []
    dt = np.diff(t)
    starts, stops = _runs(dt < 0)
    events = []
    for s, e in zip(starts, stops, strict=True):
        i0, i1 = int(s) + 1, int(e) + 1  # samples i0 .. i1-1 each step back from the one before
        t_hi = int(t[i0 - 1])
        t_lo = int(t[i0:i1].min())
        back = t_hi - t_lo
        raw, prev = _raw(index_of, i0), _raw(index_of, i0 - 1)
        events.append(
            Event(
                "backwards",
                t_lo,
                t_hi,
                f"sample {raw} (t_ns={int(t[i0])}) is {back * 1e-9:.6g} s earlier than sample {prev}"
                + (f", and {i1 - i0 - 1} more step(s) back after it" if i1 - i0 > 1 else ""),
                BackwardsData(index=raw, previous_index=prev, step_ns=int(dt[s]), back_ns=back, count=int(e - s)),
            )
        )
    return events


def _nonfinite_events(
    stream: GyroStream, index_of: IntArray | None = None, rows: _RateRows | None = None
) -> list[Event]:
    bad = ~(rows or _RateRows.of(stream.omega_b)).finite
    starts, stops = _runs(bad)
    t = stream.t_ns
    events = []
    for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
        first, last = _raw(index_of, s), _raw(index_of, e - 1)
        events.append(
            Event(
                "nonfinite",
                int(t[s:e].min()),
                int(t[s:e].max()),
                f"samples {first}..{last} ({e - s}) hold non-finite rates",
                NonfiniteData(index=first, count=e - s),
            )
        )
    return events


def _implausible_events(
    stream: GyroStream, index_of: IntArray | None = None, rows: _RateRows | None = None
) -> list[Event]:
    rows = rows or _RateRows.of(stream.omega_b)
    bad = rows.finite & rows.big  # finite, and beyond the plausible
    starts, stops = _runs(bad)
    t = stream.t_ns
    events = []
    for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
        first, last = _raw(index_of, s), _raw(index_of, e - 1)
        peak = float(np.max(np.abs(stream.omega_b[s:e])))
        events.append(
            Event(
                "implausible",
                int(t[s:e].min()),
                int(t[s:e].max()),
                f"samples {first}..{last} ({e - s}) hold rates up to {peak:.6g} rad/s, beyond the "
                f"±{IMPLAUSIBLE_RATE_RAD_S:g} rad/s any gyro can measure (corrupted values)",
                ImplausibleData(index=first, count=e - s, max_abs_rad_s=peak, limit_rad_s=IMPLAUSIBLE_RATE_RAD_S),
            )
        )
    return events


_FULL_SCALE_BASIS = {
    "given": "as given",
    "codes": "the converter's last code",
    "held": "the axis's largest value, held over consecutive samples",
}


def _saturation_events(stream: GyroStream, full_scale_rad_s: float | None = None) -> list[Event]:
    t = stream.t_ns
    events = []
    for s, e, axis, level, basis in saturation_runs(stream.omega_b, full_scale_rad_s):
        values = stream.omega_b[s:e, axis]
        events.append(
            Event(
                "saturation",
                int(t[s:e].min()),
                int(t[s:e].max()),
                f"axis {'xyz'[axis]} pinned at {float(values[0]):+.6g} rad/s (full scale ±{level:.6g}: "
                f"{_FULL_SCALE_BASIS[basis]}) for {e - s} sample(s) from sample {s}",
                SaturationData(
                    index=s,
                    axis="xyz"[axis],
                    level_rad_s=level,
                    full_scale_from=basis,
                    value_rad_s=float(values[0]),
                    count=e - s,
                ),
            )
        )
    return events


def _jitter_event(stream: GyroStream, stats: dict[str, Any]) -> Event | None:
    if stats["intervals"] == 0 or stats["off_median_fraction"] <= JITTER_FRACTION:
        return None
    med = stats["p50_ns"]
    detail = (
        f"{100 * stats['off_median_fraction']:.3g} % of intervals are more than {100 * JITTER_REL:g} % from the median "
        f"{med * 1e-6:.4g} ms (p1 {stats['p1_ns'] * 1e-6:.4g} ms, p99 {stats['p99_ns'] * 1e-6:.4g} ms)"
    )
    return Event("jitter", int(stream.t_ns.min()), int(stream.t_ns.max()), detail, {**stats, "count": 1})


def detect(stream: GyroStream, policy: TimingPolicy | None = None) -> list[Event]:
    """Every timing and data-quality anomaly of the raw stream, in a fixed kind order.

    Args:
        stream: as read (nothing sorted or dropped).
        policy: supplies ``gap_factor``; defaults to :class:`TimingPolicy`.

    Returns:
        Events of kinds ``gap``, ``duplicate``, ``backwards``, ``nonfinite``,
        ``implausible``, ``saturation``, ``units`` and ``jitter`` (module docstring). Each has
        ``data["index"]`` (first offending sample, raw index; not for units and
        jitter) and ``data["count"]``.
    """
    policy = policy or TimingPolicy()
    ordered = in_time_order(stream.t_ns)
    # Gaps are intervals of the clock, so they are looked for in time order (a shuffled or
    # back-stepping log has no gap where its rows merely jump forward); indices stay raw.
    order = None if ordered is stream.t_ns else np.argsort(stream.t_ns, kind="stable")
    in_order = stream if order is None else take(stream, order)
    clock = intervals(ordered)
    events = _gap_events(in_order, clock.median_ns, policy.gap_factor, index_of=order)
    events += _duplicate_events(stream)
    events += _backwards_events(stream)
    rows = _RateRows.of(stream.omega_b)
    events += _nonfinite_events(stream, rows=rows)
    events += _implausible_events(stream, rows=rows)
    events += _saturation_events(stream, policy.full_scale_rad_s)
    for check in (units_check(stream, rows.plausible), rate_check(stream, clock.median_ns)):
        if check is not None:
            events.append(check)
    jitter = _jitter_event(stream, clock.jitter)
    if jitter is not None:
        events.append(jitter)
    return events


def bridged_gaps(events: Iterable[Event]) -> list[Event]:
    """The ``gap`` events the ω model was integrated across (``on_gap='bridge'``), in order."""
    return [e for e in events if e.kind == "gap" and payload(e, "gap").get("action") == "bridged"]


# --- summary -----------------------------------------------------------------------------


def summarize(
    stream: GyroStream, events: tuple[Event, ...] | list[Event] = (), clock: Intervals | None = None
) -> StreamSummary:
    """The report's ``stream`` block for the raw stream and the events found on it.

    Counts are sums of ``data["count"]`` over the events of each kind: gaps and
    backward steps are counted per interval, duplicates, non-finite and
    saturated samples per sample. The span (``t0_ns``, ``t1_ns``,
    ``duration_s``), ``rate_hz``, the ``dt`` statistics and ``jitter`` describe
    the samples in time order (sorted when the raw stream steps back, so they
    do not depend on the row order; ``time_order`` says ``sorted`` then, else
    ``as read``); the anomaly counts are of the raw stream. ``dt_median_ns`` and
    ``rate_hz`` use the positive intervals. ``jitter`` is :func:`jitter_stats`'s,
    and ``repairs`` says per kind and action how many events and samples a
    repair touched. ``clock`` is :func:`intervals` of the stream in time order, when already taken.
    """
    t = in_time_order(stream.t_ns)
    dt = np.diff(t) if t.size > 1 else np.zeros(1, dtype=np.int64)
    clock = clock or intervals(t)
    median = clock.median_ns
    counts: dict[str, int] = {}
    repairs: dict[tuple[str, str], dict[str, Any]] = {}
    for e in events:
        common = payload(e)
        counts[e.kind] = counts.get(e.kind, 0) + int(common.get("count", 1))
        action = common.get("action")
        if action is not None and action != "kept":
            blank = {"kind": e.kind, "action": action, "events": 0, "samples": 0}
            rec = repairs.setdefault((e.kind, str(action)), blank)
            rec["events"] += 1
            rec["samples"] += int(common.get("samples_touched", 0))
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
        jitter=clock.jitter,
        repairs=tuple(repairs.values()),
        implausible=counts.get("implausible", 0),
        time_order="as read" if t is stream.t_ns else "sorted",
    )


_KIND_ORDER = ("gap", "duplicate", "backwards", "nonfinite", "implausible", "saturation", "units", "jitter")
_SIZE_KEY = {
    "gap": "dt_ns",
    "dropout": "duration_ms",
    "duplicate": "count",
    "backwards": "back_ns",
    "nonfinite": "count",
    "implausible": "count",
    "saturation": "count",
}


def summary_lines(events: Iterable[Event], limit: int = 3, t0_ns: int | None = None) -> list[str]:
    """A short text summary: one line per kind, then its ``limit`` largest events.

    Args:
        events: events of any kinds (reader events included).
        limit: how many of each kind to list, largest first (gaps by length,
            backward steps by how far back, the rest by sample count).
        t0_ns: when given, times are printed relative to it in seconds.

    Returns:
        Lines without trailing newlines; empty when there are no events.
    """
    by_kind: dict[str, list[Event]] = {}
    for e in events:
        by_kind.setdefault(e.kind, []).append(e)
    kinds = [k for k in _KIND_ORDER if k in by_kind] + sorted(k for k in by_kind if k not in _KIND_ORDER)

    def when(t: int) -> str:
        return f"+{(t - t0_ns) * 1e-9:.3f} s" if t0_ns is not None else f"t_ns={t}"

    lines = []
    for kind in kinds:
        group = by_kind[kind]
        total = sum(int(payload(e).get("count", 1)) for e in group)
        head = f"{kind}: {len(group)} event(s)"
        if kind == "gap":
            head += f", {sum(payload(e, 'gap')['dt_ns'] for e in group) * 1e-9:.4g} s without samples"
        elif total != len(group):
            head += f", {total} {'steps' if kind == 'backwards' else 'samples'}"
        actions = sorted({str(a) for e in group if (a := payload(e).get("action")) is not None} - {"kept"})
        if actions:
            head += f" ({', '.join(actions)})"
        lines.append(head)
        key = _SIZE_KEY.get(kind)
        ranked = sorted(group, key=lambda e: -int(e.data.get(key, 0))) if key else group
        for e in ranked[:limit]:
            lines.append(f"  {when(e.t0_ns)}: {e.detail}")
        if len(group) > limit:
            lines.append(f"  … and {len(group) - limit} more")
    return lines


# --- repair --------------------------------------------------------------------------------


def _index(event: Event) -> int:
    """The raw index of an event's first offending sample (every detected kind but units and jitter)."""
    return int(event.data["index"])


def _mark(event: Event, action: str, touched: int, **more: Any) -> Event:
    return replace(event, data={**event.data, "action": action, "samples_touched": int(touched), **more})


def _auto_sort_refusal(stream: GyroStream, worst_back_ns: int, median_ns: int, policy: TimingPolicy) -> str | None:
    """Why ``auto`` must not sort this stream, or ``None`` when it may."""
    if stream.time_source == "log":
        return "the record time itself steps back"
    if stream.alt_t_ns is None:
        return "the log has no record time to confirm the samples were recorded in order"
    if np.any(np.diff(stream.alt_t_ns) < 0):
        return "the record time steps back too"
    if median_ns > 0 and worst_back_ns > policy.gap_factor * median_ns:
        return f"a step back of {worst_back_ns * 1e-9:.6g} s is a clock jump, not reordering"
    return None


# Each step takes the stream left by the previous one and `index_of`, the raw
# index of each of its samples, and returns both updated with its events.
_Step = tuple[GyroStream, IntArray, list[Event]]


def _repair_nonfinite(
    raw: GyroStream, cur: GyroStream, index_of: IntArray, policy: TimingPolicy, rows: _RateRows
) -> _Step:
    # Implausibly large rates are corrupted values like NaN rows and follow the same policy.
    events = _nonfinite_events(cur, index_of, rows) + _implausible_events(cur, index_of, rows)
    if not events:
        return cur, index_of, []
    if policy.on_nonfinite == "error":
        first = min(_index(e) for e in events)
        values = ", ".join(f"{float(v):g}" for v in raw.omega_b[first])
        what = "non-finite" if not np.all(np.isfinite(raw.omega_b[first])) else "implausible"
        raise TimingError(
            f"{raw.source}: {_sample(raw, first)} has {what} rates ({values}); expected finite values within "
            f"±{IMPLAUSIBLE_RATE_RAD_S:g} rad/s (on_nonfinite='drop' removes such rows)"
        )
    events.sort(key=_index)
    keep = np.flatnonzero(rows.plausible)
    return take(cur, keep), index_of[keep], [_mark(e, "dropped", payload(e).get("count", 1)) for e in events]


def _repair_backwards(
    raw: GyroStream, cur: GyroStream, index_of: IntArray, policy: TimingPolicy, median_ns: int
) -> _Step:
    events = _backwards_events(cur, index_of)
    if not events:
        return cur, index_of, []
    head = payload(events[0], "backwards")
    first, prev = head["index"], head["previous_index"]
    where = f"{_sample(raw, first)} is earlier than sample {prev} (t_ns={int(raw.t_ns[prev])})"
    mode: str = policy.on_backwards
    if mode == "auto":
        why = _auto_sort_refusal(cur, max(payload(e, "backwards")["back_ns"] for e in events), median_ns, policy)
        if why is not None:
            raise TimingError(
                f"{raw.source}: {where}; not sorted automatically because {why}; choose on_backwards='sort|drop'"
            )
        mode = "sort"
    if mode == "error":
        raise TimingError(f"{raw.source}: {where}; expected non-decreasing timestamps (on_backwards='error')")
    if mode == "sort":
        order = np.argsort(cur.t_ns, kind="stable")
        touched_raw = index_of[order != np.arange(order.size)]
        action = "sorted"
    else:
        keep_mask = cur.t_ns >= np.maximum.accumulate(cur.t_ns)
        touched_raw = index_of[~keep_mask]
        order = np.flatnonzero(keep_mask)
        action = "dropped"
    # Each touched sample is booked on the latest backward step at or before it (raw order).
    step_at = np.array([payload(e, "backwards")["index"] for e in events], dtype=np.int64)
    owner = np.clip(np.searchsorted(step_at, touched_raw, side="right") - 1, 0, len(events) - 1)
    touched = np.bincount(owner, minlength=len(events))
    marked = [_mark(e, action, int(n)) for e, n in zip(events, touched, strict=True)]
    return take(cur, order), index_of[order], marked


def _repair_duplicates(raw: GyroStream, cur: GyroStream, index_of: IntArray, policy: TimingPolicy) -> _Step:
    events = _duplicate_events(cur, index_of)
    if not events:
        return cur, index_of, []
    if policy.on_duplicate == "error":
        first = min(payload(e, "duplicate")["index"] for e in events)
        raise TimingError(
            f"{raw.source}: {_sample(raw, first)} repeats the timestamp of an earlier sample; expected strictly "
            "increasing timestamps (on_duplicate='drop|average')"
        )
    # `cur` is non-decreasing here: groups of equal stamps are adjacent.
    head = np.flatnonzero(np.concatenate(([True], np.diff(cur.t_ns) != 0)))
    if policy.on_duplicate == "average":
        sizes = np.diff(np.append(head, len(cur)))[:, None]
        cur = cur.replace(
            t_ns=cur.t_ns[head],
            omega_b=np.add.reduceat(cur.omega_b, head, axis=0) / sizes,
            accel=None if cur.accel is None else np.add.reduceat(cur.accel, head, axis=0) / sizes,
            alt_t_ns=None if cur.alt_t_ns is None else cur.alt_t_ns[head],
            # Like the rates: a repeated message is the same increment sent twice, not two increments.
            dtheta_b=None if cur.dtheta_b is None else np.add.reduceat(cur.dtheta_b, head, axis=0) / sizes,
        )
        marked = [_mark(e, "averaged", payload(e, "duplicate")["count"] + 1) for e in events]
    else:
        cur = take(cur, head)
        marked = [_mark(e, "dropped", payload(e).get("count", 1)) for e in events]
    return cur, index_of[head], marked


def _repair_gaps(
    raw: GyroStream, cur: GyroStream, index_of: IntArray, policy: TimingPolicy, median_ns: int
) -> list[Event]:
    gaps = _gap_events(cur, median_ns, policy.gap_factor, index_of)
    if gaps and policy.on_gap == "error":
        g = payload(gaps[0], "gap")
        raise TimingError(
            f"{raw.source}: {_sample(raw, int(g['index']))} follows the previous sample after "
            f"{g['dt_ns'] * 1e-9:.6g} s, {g['factor']:.3g} × the median interval (gap_factor="
            f"{policy.gap_factor:g}); expected no gaps (on_gap='bridge|split')"
        )
    jumps = [e for e in gaps if payload(e, "gap")["dt_ns"] > CLOCK_JUMP_NS]
    if jumps and policy.on_gap == "bridge":
        g = payload(jumps[0], "gap")
        raise TimingError(
            f"{raw.source}: {_sample(raw, int(g['index']))} follows the previous sample after "
            f"{g['dt_ns'] * 1e-9:.6g} s, a clock jump (a gap over {CLOCK_JUMP_NS * 1e-9:g} s) that bridging "
            "would integrate across; expected a continuous clock (on_gap='split' integrates each side separately)"
        )
    in_raw = {(e.t0_ns, e.t1_ns) for e in _gap_events(raw, median_ns, policy.gap_factor)}
    action = "split" if policy.on_gap == "split" else "bridged"
    return [_mark(e, action, 0, **({} if (e.t0_ns, e.t1_ns) in in_raw else {"opened_by_repair": True})) for e in gaps]


#: The steps :func:`repair` counts on its bar: non-finite rows, backward steps, duplicates, gaps,
#: saturation, units, and the rate with the jitter.
REPAIR_STEPS = 7


def repair(
    stream: GyroStream,
    policy: TimingPolicy | None = None,
    *,
    clock: Intervals | None = None,
    bar: Progress | None = None,
) -> tuple[GyroStream, list[Event]]:
    """Detect anomalies and repair the stream by ``policy``.

    Steps, in order: non-finite rows, backward steps, duplicates, gaps. Each
    step looks at the stream the previous steps left (the raw stream unless an
    earlier step removed rows: a dropped NaN row can take a backward step with
    it, dropping can open a gap); sample indices in events and errors are
    always those of the stream as read. Every event returned carries
    ``action`` (``dropped``, ``sorted``, ``averaged``, ``bridged``, ``split``
    or ``kept``) and ``samples_touched``; gaps opened by dropping rows carry
    ``opened_by_repair``. Saturation, units and jitter are reported, not repaired.

    Args:
        stream: as read.
        policy: defaults to :class:`TimingPolicy`.
        clock: :func:`intervals` of ``stream``'s clock in time order, when already taken.
        bar: advanced once a step (:data:`REPAIR_STEPS` in all).

    Returns:
        The repaired stream (strictly increasing ``t_ns``, finite ω; gaps are
        still in it and flagged) and the events.

    Raises:
        TimingError: an ``error`` policy met its anomaly (the message names the
            first offending sample and its timestamp), or fewer than 2 samples
            remain.
    """
    policy = policy or TimingPolicy()
    if len(stream) < 2:
        raise TimingError(f"{stream.source}: expected at least 2 gyro samples, found {len(stream)}")
    clock = clock or intervals(in_time_order(stream.t_ns))
    step = (bar or Progress(REPAIR_STEPS, "", enabled=False)).advance
    cur, index_of = stream, np.arange(len(stream), dtype=np.int64)
    rows = _RateRows.of(stream.omega_b)
    cur, index_of, out = _repair_nonfinite(stream, cur, index_of, policy, rows)
    step()
    cur, index_of, events = _repair_backwards(stream, cur, index_of, policy, clock.median_ns)
    out += events
    step()
    cur, index_of, events = _repair_duplicates(stream, cur, index_of, policy)
    out += events
    step()
    out += _repair_gaps(stream, cur, index_of, policy, clock.median_ns)
    step()
    kept: list[Event | None] = [*_saturation_events(stream, policy.full_scale_rad_s)]
    step()
    kept.append(units_check(stream, rows.plausible))
    step()
    kept += [rate_check(stream, clock.median_ns), _jitter_event(stream, clock.jitter)]
    step()
    out += [_mark(e, "kept", 0) for e in kept if e is not None]
    if len(cur) < 2:
        raise TimingError(f"{stream.source}: expected at least 2 gyro samples after repair, found {len(cur)}")
    rank = {k: i for i, k in enumerate(_KIND_ORDER)}
    out.sort(key=lambda e: (rank.get(e.kind, len(rank)), e.t0_ns))
    return cur, out


@dataclass(frozen=True)
class Prepared:
    """The quality stage's result.

    Attributes:
        stream: the repaired stream (strictly increasing ``t_ns``, finite rates).
        events: every anomaly found, each saying what its repair did.
        summary: the report's ``stream`` block of the raw stream, with the policy.
    """

    stream: GyroStream
    events: tuple[Event, ...]
    summary: StreamSummary


def prepare(stream: GyroStream, policy: TimingPolicy | None = None, progress: bool = False) -> Prepared:
    """Check the raw stream and repair it by ``policy``: the quality stage.

    With ``progress``, a bar on a terminal counts its steps (:func:`repair`'s, then the summary).
    The statistics of the stream's intervals are taken once for all of them (:func:`intervals`).

    Raises:
        TimingError: an ``error`` policy met its anomaly.
    """
    policy = policy or TimingPolicy()
    with Progress(REPAIR_STEPS + 1, "checking the stream", enabled=progress) as bar:
        clock = intervals(in_time_order(stream.t_ns))
        repaired, events = repair(stream, policy, clock=clock, bar=bar)
        summary = replace(summarize(stream, events, clock), policy=asdict(policy))
        bar.advance()
    return Prepared(repaired, tuple(events), summary)


__all__ = [
    "REPAIR_STEPS",
    "Intervals",
    "Prepared",
    "SaturationRun",
    "TimingPolicy",
    "bridged_gaps",
    "converter_step",
    "detect",
    "intervals",
    "jitter_stats",
    "median_dt_ns",
    "prepare",
    "repair",
    "saturation_runs",
    "summarize",
    "summary_lines",
    "take",
    "tilt_consistency",
    "units_check",
]
