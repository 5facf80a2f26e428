"""Noise characterisation of a still log: the overlapping Allan deviation per axis and its fitted coefficients.

The Allan deviation σ(τ) is computed by ``allantools.oadev`` on the rates
(``data_type="freq"``) at about ten τ per decade. Its model for a gyro
(``docs/kinematics.md`` §7) is

    σ²(τ) = N²/τ + (0.664·B)² + K²·τ/3,

angle random walk N (slope −½), bias instability B (the flat floor) and rate
random walk K (slope +½). N and K are the weighted least-squares fit of that
sum, linear in N², (0.664·B)² and K² (each point weighted by the number of
clusters behind it); B is read at the curve's minimum, B = σ_min/0.664, with
the τ where it lies, as is usual.

Warnings: the log is not still (gyro, and the accelerometer where there is
one, by :func:`imuprop.bias.still_mask`), its curve rises faster than noise
can (:data:`MAX_NOISE_SLOPE`: motion the still share let pass), too short
for the τ range that would show B and K, or unevenly sampled (the Allan
deviation assumes one rate).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop.bias import still_mask
from imuprop.envelope import FLICKER_FLOOR
from imuprop.errors import ConfigError, InputError
from imuprop.model import GyroStream
from imuprop.ordered import in_order, threads
from imuprop.outputs import atomic_path, atomic_write_text
from imuprop.quality import take

FloatArray = NDArray[np.float64]

RAD_S_TO_DEG_H = math.degrees(1.0) * 3600.0
MIN_CLUSTERS = 9
"""The largest τ kept has at least this many clusters (its σ is then within ~25 %)."""
MIN_STILL_SHARE = 0.9
#: Steeper than this over a fourfold τ, a curve is not noise: rate random walk rises as τ^0.5 (its curves
#: measured up to 0.61 at 30 clusters), a rate ramp as τ^1, motion up to τ^1 (real flights and hand-held
#: logs 0.72–0.87).
MAX_NOISE_SLOPE = 0.7
RISE_CLUSTERS = 30
MAX_JITTER = 0.02
"""Interval spread (std / median) beyond which the rate counts as uneven."""
WANT_TAU_S = 100.0
"""A log shorter than MIN_CLUSTERS × this cannot show the bias floor and the rate random walk of a MEMS gyro."""
AXES = "xyz"


@dataclass(frozen=True)
class AxisNoise:
    """One axis's coefficients.

    Attributes:
        arw_rad_sqrt_s: angle random walk N, rad/√s.
        bias_instability_rad_s: B = σ_min / 0.664, rad/s.
        bias_instability_tau_s: τ of σ_min, s.
        rate_random_walk_rad_s_sqrt_s: K, rad/s/√s (0 when the fit finds none).
        floor_rad_s: the fit's constant term √(σ² − N²/τ − K²τ/3), rad/s.
    """

    arw_rad_sqrt_s: float
    bias_instability_rad_s: float
    bias_instability_tau_s: float
    rate_random_walk_rad_s_sqrt_s: float
    floor_rad_s: float = 0.0


@dataclass(frozen=True)
class NoiseResult:
    """What ``imuprop noise`` found.

    Attributes:
        source: the log.
        samples: samples used.
        rate_hz: their median rate.
        duration_s: their span.
        t0_ns: first sample used.
        tau_s: ``(M,)`` averaging times.
        adev_rad_s: ``(3, M)`` overlapping Allan deviation per axis, rad/s.
        axes: the fitted coefficients per axis.
        warnings: why the figures may mislead.
    """

    source: str
    samples: int
    rate_hz: float
    duration_s: float
    t0_ns: int
    tau_s: FloatArray
    adev_rad_s: FloatArray
    axes: tuple[AxisNoise, AxisNoise, AxisNoise]
    warnings: tuple[str, ...]

    def model_adev(self, tau_s: FloatArray | None = None) -> FloatArray:
        """``(3, M)`` the fitted σ(τ) per axis, rad/s."""
        tau = self.tau_s if tau_s is None else tau_s
        rows = [
            np.sqrt(a.arw_rad_sqrt_s**2 / tau + a.floor_rad_s**2 + a.rate_random_walk_rad_s_sqrt_s**2 * tau / 3.0)
            for a in self.axes
        ]
        return np.array(rows)

    def to_dict(self) -> dict[str, Any]:
        """The JSON: per-axis lists of every coefficient in SI and in °-per-hour units (as ``--noise`` reads)."""

        def col(name: str, scale: float = 1.0) -> list[float]:
            return [float(getattr(a, name)) * scale for a in self.axes]

        return {
            "input": self.source,
            "samples": self.samples,
            "rate_hz": self.rate_hz,
            "duration_s": self.duration_s,
            "t0_ns": self.t0_ns,
            "axes": list(AXES),
            "arw_rad_sqrt_s": col("arw_rad_sqrt_s"),
            "arw_deg_sqrt_h": col("arw_rad_sqrt_s", math.degrees(1.0) * 60.0),
            "bias_instability_rad_s": col("bias_instability_rad_s"),
            "bias_instability_deg_h": col("bias_instability_rad_s", RAD_S_TO_DEG_H),
            "bias_instability_tau_s": col("bias_instability_tau_s"),
            "rate_random_walk_rad_s_sqrt_s": col("rate_random_walk_rad_s_sqrt_s"),
            "rate_random_walk_deg_h_sqrt_h": col("rate_random_walk_rad_s_sqrt_s", RAD_S_TO_DEG_H * 60.0),
            "tau_range_s": [float(self.tau_s[0]), float(self.tau_s[-1])],
            "warnings": list(self.warnings),
        }


def _fit_axis(tau: FloatArray, adev: FloatArray, clusters: FloatArray) -> AxisNoise:
    """N and K by non-negative weighted least squares on σ²(τ); B at the curve's minimum."""
    avar = adev**2
    design = np.stack([1.0 / tau, np.ones_like(tau), tau / 3.0], axis=1)
    model = avar
    coef = np.zeros(3)
    for _ in range(4):
        # A point's standard deviation is about its σ² over √clusters; the model's σ², not the
        # measured one, so that points which came out low are not trusted more.
        w = np.sqrt(clusters) / model
        active = [0, 1, 2]
        while active:
            sol = np.linalg.lstsq(design[:, active] * w[:, None], avar * w, rcond=None)[0]
            if np.all(sol >= 0):
                coef[:] = 0.0
                coef[active] = sol
                break
            active.pop(int(np.argmin(sol)))
        model = np.maximum(design @ coef, 1e-300)
    k = int(np.argmin(adev))
    return AxisNoise(
        arw_rad_sqrt_s=float(math.sqrt(coef[0])),
        bias_instability_rad_s=float(adev[k] / FLICKER_FLOOR),
        bias_instability_tau_s=float(tau[k]),
        rate_random_walk_rad_s_sqrt_s=float(math.sqrt(coef[2])),
        floor_rad_s=float(math.sqrt(coef[1])),
    )


def select_interval(stream: GyroStream, interval: str | None) -> GyroStream:
    """The samples to characterise: all, ``still`` (the longest still interval) or ``T0,T1`` seconds from the start.

    Raises:
        ConfigError: a malformed interval, or one holding fewer than 100 samples.
    """
    if interval is None or interval.strip().lower() in ("", "all"):
        return stream
    t = stream.t_ns
    if interval.strip().lower() == "still":
        from imuprop.bias import detect_still

        found = detect_still(t, stream.omega_b, stream.accel)
        if not found:
            raise ConfigError("interval 'still': expected a still interval in the log, found none", param="interval")
        a, b = max(found, key=lambda iv: iv[1] - iv[0])
    else:
        try:
            t0, t1 = (float(v) for v in interval.split(","))
        except ValueError:
            raise ConfigError(
                f"interval {interval}: expected all, still or T0,T1 in seconds", param="interval"
            ) from None
        a, b = int(t[0] + round(t0 * 1e9)), int(t[0] + round(t1 * 1e9))
    keep = (t >= a) & (t <= b)
    if np.count_nonzero(keep) < 100:
        raise ConfigError(
            f"interval {interval}: expected 100 or more samples, found {int(np.count_nonzero(keep))}", param="interval"
        )
    lo, hi = int(np.argmax(keep)), int(len(keep) - np.argmax(keep[::-1]))
    return take(stream, slice(lo, hi))


def _still_share(stream: GyroStream) -> float | None:
    """The share of the samples the still mask judges (:func:`imuprop.bias.still_mask`) that are still.

    ``None`` when it judges none: a log shorter than its window and margins (1.2 s).
    """
    still = still_mask(stream.t_ns, stream.omega_b, stream.accel)
    # The mask never judges the first and last 0.6 s (incomplete windows).
    judged = (stream.t_ns - stream.t_ns[0] >= 0.6e9) & (stream.t_ns[-1] - stream.t_ns >= 0.6e9)
    return float(np.mean(still[judged])) if np.any(judged) else None


def _steepest_rise(tau: FloatArray, adev: FloatArray, duration_s: float) -> tuple[float, int, float, float]:
    """The steepest log–log slope of any axis's σ(τ) over a fourfold τ: (slope, axis, τ from, τ to).

    Only τ with :data:`RISE_CLUSTERS` clusters or more count, where a curve of
    noise alone is smooth enough to tell its slope.
    """
    best = (-math.inf, 0, 0.0, 0.0)
    for i in range(tau.size):
        j = int(np.searchsorted(tau, 4.0 * tau[i]))
        if j >= tau.size or duration_s / tau[j] < RISE_CLUSTERS:
            break
        slopes = np.log(adev[:, j] / adev[:, i]) / math.log(tau[j] / tau[i])
        k = int(np.argmax(slopes))
        if slopes[k] > best[0]:
            best = (float(slopes[k]), k, float(tau[i]), float(tau[j]))
    return best


def _warnings(
    stream: GyroStream, share: float | None, duration_s: float, dt: NDArray[np.int64], *, tau: FloatArray,
    adev: FloatArray,
) -> list[str]:  # fmt: skip
    out: list[str] = []
    tau_max_s = float(tau[-1])
    sensors = "gyro and accelerometer" if stream.accel is not None else "gyro"
    if share is not None and share < MIN_STILL_SHARE:  # too short to judge: the next warning says so
        out.append(
            f"the log is not still: {100 * share:.0f} % of it is at rest by the {sensors}; rotation inflates every "
            "figure (choose interval='still' or T0,T1)"
        )
    slope, axis, t0, t1 = _steepest_rise(tau, adev, duration_s)
    if slope > MAX_NOISE_SLOPE:
        out.append(
            f"the Allan deviation of {AXES[axis]} rises as τ^{slope:.2f} from τ {t0:.3g} to {t1:.3g} s, steeper "
            "than any noise term (rate random walk rises as τ^0.5): motion or a rate ramp dominates it, and "
            "the figures are not the gyro's noise (choose interval='still' or T0,T1)"
        )
    if duration_s < MIN_CLUSTERS * WANT_TAU_S:
        out.append(
            f"{duration_s:.3g} s is short: τ reaches {tau_max_s:.3g} s; the bias instability and "
            f"rate random walk need τ of {WANT_TAU_S:g} s and more ({MIN_CLUSTERS * WANT_TAU_S:g} s of log)"
        )
    spread = float(np.std(dt) / np.median(dt))
    if spread > MAX_JITTER:
        out.append(
            f"the rate is uneven (interval spread {100 * spread:.1f} % of the median); the Allan deviation "
            "assumes one rate, so the figures are approximate"
        )
    return out


def characterise(stream: GyroStream) -> NoiseResult:
    """The Allan deviation of each axis of ``stream`` (a repaired, mostly still stream) and its coefficients.

    Raises:
        InputError: fewer than 100 samples.
    """
    import allantools

    if len(stream) < 100:
        raise InputError(f"{stream.source}: noise: expected 100 or more samples, found {len(stream)}")
    dt = np.diff(stream.t_ns)
    rate = 1e9 / float(np.median(dt))
    duration = float(stream.t_ns[-1] - stream.t_ns[0]) * 1e-9
    taus = allantools.tau_generator(stream.omega_b[:, 0], rate, taus="log10")[2]
    taus = taus[taus <= duration / MIN_CLUSTERS]

    # Each axis's curve and the still share: numpy over the whole log, on the process's threads.
    parts = [partial(allantools.oadev, stream.omega_b[:, k], rate=rate, data_type="freq", taus=taus) for k in range(3)]
    *axes, share = in_order(lambda part: part(), [*parts, partial(_still_share, stream)], threads(), "imuprop-noise")
    tau = np.asarray(axes[0][0], dtype=np.float64)
    curves, counts = [a[1] for a in axes], [a[3] for a in axes]
    adev_all = np.array(curves, dtype=np.float64)
    if tau.size < 3 or not np.all(adev_all > 0):
        raise InputError(
            f"{stream.source}: noise: expected rates that vary from sample to sample over 3 or more τ, "
            f"found {tau.size} τ and {'no ' if not np.any(adev_all > 0) else ''}noise"
        )
    x, y, z = (_fit_axis(tau, adev_all[i], np.asarray(counts[i], dtype=np.float64)) for i in range(3))
    return NoiseResult(
        source=stream.source,
        samples=len(stream),
        rate_hz=rate,
        duration_s=duration,
        t0_ns=int(stream.t_ns[0]),
        tau_s=tau,
        adev_rad_s=adev_all,
        axes=(x, y, z),
        warnings=tuple(_warnings(stream, share, duration, dt, tau=tau, adev=adev_all)),
    )


def write_json(path: str | Path, result: NoiseResult) -> Path:
    """The coefficients as JSON (what ``--noise`` reads)."""
    p = Path(path)
    _write(p, json.dumps(result.to_dict(), indent=2) + "\n")
    return p


def write_csv(path: str | Path, result: NoiseResult) -> Path:
    """The curve: ``tau_s``, the Allan deviation per axis and the fitted model per axis, rad/s."""
    p = Path(path)
    model = result.model_adev()
    header = "tau_s," + ",".join(f"adev_{a}_rad_s" for a in AXES) + "," + ",".join(f"model_{a}_rad_s" for a in AXES)
    rows = [
        ",".join(repr(float(v)) for v in (t, *result.adev_rad_s[:, i], *model[:, i]))
        for i, t in enumerate(result.tau_s)
    ]
    _write(p, "\n".join([header, *rows]) + "\n")
    return p


def write_png(path: str | Path, result: NoiseResult) -> Path:
    """A log–log plot of σ(τ) per axis with the fitted slopes −½ (N), 0 (B) and +½ (K)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = Path(path)
    fig, ax = plt.subplots(figsize=(7.5, 5.0), dpi=110)
    tau = result.tau_s
    for i, (axis, a) in enumerate(zip(AXES, result.axes, strict=True)):
        line = ax.loglog(tau, result.adev_rad_s[i], label=f"{axis}", lw=1.6)[0]
        colour = line.get_color()
        ax.loglog(tau, a.arw_rad_sqrt_s / np.sqrt(tau), ls="--", lw=0.8, color=colour)
        ax.axhline(FLICKER_FLOOR * a.bias_instability_rad_s, ls=":", lw=0.8, color=colour)
        if a.rate_random_walk_rad_s_sqrt_s > 0:
            ax.loglog(tau, a.rate_random_walk_rad_s_sqrt_s * np.sqrt(tau / 3.0), ls="-.", lw=0.8, color=colour)
        ax.plot([1.0], [a.arw_rad_sqrt_s], marker="o", color=colour, ms=4)
    ax.set_xlabel("τ (s)")
    ax.set_ylabel("Allan deviation (rad/s)")
    ax.set_title(f"{Path(result.source).name}: N (−½, dashed), 0.664·B (dotted), K (+½, dash-dot)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    try:
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return p


def _write(path: Path, text: str) -> None:
    atomic_write_text(path, text)


def summary_lines(result: NoiseResult) -> list[str]:
    """What ``imuprop noise`` prints: the span, then per axis N, B and K in both units, then warnings."""
    lines = [
        f"{result.source}: {result.samples} samples over {result.duration_s:.1f} s at {result.rate_hz:.4g} Hz, "
        f"τ {result.tau_s[0]:.3g} … {result.tau_s[-1]:.3g} s"
    ]
    for axis, a in zip(AXES, result.axes, strict=True):
        n, b, k = a.arw_rad_sqrt_s, a.bias_instability_rad_s, a.rate_random_walk_rad_s_sqrt_s
        lines.append(
            f"  {axis}: N {n:.3g} rad/√s ({math.degrees(n) * 60:.3g}°/√h), B {b:.3g} rad/s "
            f"({b * RAD_S_TO_DEG_H:.3g}°/h at τ {a.bias_instability_tau_s:.3g} s), K {k:.3g} rad/s/√s"
        )
    lines.extend(f"WARNING: {w}" for w in result.warnings)
    return lines


__all__ = [
    "AxisNoise",
    "NoiseResult",
    "characterise",
    "select_interval",
    "summary_lines",
    "write_csv",
    "write_json",
    "write_png",
]
