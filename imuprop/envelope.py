"""The orientation error a gyro's noise predicts over a run (``docs/kinematics.md`` §7).

Per axis, the angle integrated from the rate noise has variance

    σ²(T) = N²·T + (0.664·B·T)² + K²·T³/3

(angle random walk N, bias instability B, rate random walk K); the three
axes add, so the 1σ angle is √(Σ σ_i²). :func:`envelope` compares a run's
final error with it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop.errors import ConfigError, InputError
from imuprop.model import EnvelopeInfo, NoiseModel, PredictedDrift, RunResult

FloatArray = NDArray[np.float64]

FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
"""The Allan deviation's floor over the bias instability B: σ_min = 0.664·B."""


def _triple(value: Any, name: str) -> tuple[float, float, float]:
    v = np.asarray(value if value is not None else 0.0, dtype=np.float64).reshape(-1)
    if v.size == 1:
        v = np.repeat(v, 3)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ConfigError(f"{name} {value!r}: expected one or three non-negative numbers", param=name)
    return float(v[0]), float(v[1]), float(v[2])


def noise_model(
    *,
    arw: ArrayLike | None = None,
    bias_instability: ArrayLike | None = None,
    rate_random_walk: ArrayLike | None = None,
    source: str = "options",
) -> NoiseModel:
    """A :class:`NoiseModel` from values in rad/√s, rad/s and rad/s/√s (one for all axes, or three)."""
    return NoiseModel(
        _triple(arw, "arw"),
        _triple(bias_instability, "bias_instability"),
        _triple(rate_random_walk, "rate_random_walk"),
        source,
    )


def load_noise(path: str | Path) -> NoiseModel:
    """The noise model of a JSON file written by ``imuprop noise``.

    Raises:
        InputError: not such a file.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{p}: noise: {(exc.strerror or str(exc)).lower()}") from None
    try:
        data = json.loads(text)
        return noise_model(
            arw=data["arw_rad_sqrt_s"],
            bias_instability=[v or 0.0 for v in data["bias_instability_rad_s"]],
            rate_random_walk=[v or 0.0 for v in data["rate_random_walk_rad_s_sqrt_s"]],
            source=str(p),
        )
    except (ValueError, KeyError, TypeError, ConfigError) as exc:
        raise InputError(
            f"{p}: noise: expected the JSON of 'imuprop noise' (arw_rad_sqrt_s, bias_instability_rad_s, "
            f"rate_random_walk_rad_s_sqrt_s), found {type(exc).__name__}: {exc}"
        ) from None


def sigma_deg(noise: NoiseModel, t_s: ArrayLike) -> FloatArray:
    """The 1σ angle error ``(M,)`` in degrees after ``t_s`` ``(M,)`` seconds of integration."""
    t = np.asarray(t_s, dtype=np.float64)
    var = np.zeros_like(t)
    for n, b, k in zip(noise.arw_rad_sqrt_s, noise.bias_instability_rad_s, noise.rate_random_walk, strict=True):
        var += n * n * t + (FLICKER_FLOOR * b * t) ** 2 + k * k * t**3 / 3.0
    out: FloatArray = np.degrees(np.sqrt(var))
    return out


def predicted_drift(noise: NoiseModel, t_ns: NDArray[np.int64]) -> PredictedDrift:
    """The 3σ envelope at every stamp of a run ``t_ns`` ``(N,)``, from its first sample on."""
    t_s = (t_ns - t_ns[0]).astype(np.float64) * 1e-9
    return PredictedDrift(t_ns, 3.0 * sigma_deg(noise, t_s))


def envelope(noise: NoiseModel, run: RunResult) -> EnvelopeInfo | None:
    """The envelope over ``run``'s drift span and where its final error lies; ``None`` without drift figures."""
    if run.drift is None or run.drift.against != "reference":
        return None
    d = run.drift
    s1 = float(sigma_deg(noise, [d.duration_s])[0])
    verdict = "inside 1σ" if d.final_deg <= s1 else ("inside 3σ" if d.final_deg <= 3 * s1 else "outside 3σ")
    where = {
        "inside 1σ": f"inside the 1σ envelope ({s1:.3g}°)",
        "inside 3σ": f"inside the 3σ envelope ({3 * s1:.3g}°)",
        "outside 3σ": f"outside the 3σ envelope ({3 * s1:.3g}°)",
    }[verdict]
    statement = f"{d.final_deg:.3g}° after {d.duration_s:.3g} s: {where} that this gyro's noise predicts" + (
        "" if verdict != "outside 3σ" else "; more than noise is left to explain"
    )
    return EnvelopeInfo(noise, d.duration_s, s1, 3 * s1, run.label, d.final_deg, verdict, statement)


__all__ = ["FLICKER_FLOOR", "envelope", "load_noise", "noise_model", "predicted_drift", "sigma_deg"]
