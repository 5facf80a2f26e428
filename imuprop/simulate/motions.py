"""Synthetic gyro logs with analytic truth.

Every motion is a closed-form orientation q_ib(τ) together with its closed-form
derivative q̇(τ); the gyro rate is the analytic body rate

    ω_b = 2 · vec(q* ⊗ q̇)

so the truth is never obtained by integrating anything. Common parameters of
every motion (see :func:`motion`):

* ``bias_rad_s`` ``(3,)`` added to the gyro rates (the truth is unchanged);
* ``still_s``: the log starts with this many seconds at rest, the motion
  starts after it (static-bias estimation needs a still period);
* ``ramp_s``: after the still period the motion is eased in over this many
  seconds instead of starting with a step in ω (see below); ``None`` (the
  default) is :data:`DEFAULT_RAMP_S` when ``still_s > 0`` and 0 otherwise;
* ``noise_rad_s``: standard deviation of white Gaussian noise added per axis;
* ``jitter``: sample spacing drawn uniformly in ``dt·[1 − jitter, 1 + jitter]``
  (``0`` gives uniform spacing);
* ``seed``: seeds noise and jitter;
* ``frame``: ``body`` writes ω_b, ``world`` writes ω_i = R_ib · ω_b;
* ``initial_rpy_deg``: (roll, pitch, yaw) of the initial orientation in
  degrees; the truth is q(τ) = q_0 ⊗ m(τ) with m(0) = identity for every motion
  but ``euler-sine`` and ``gimbal-pass``, whose Euler angles are the motion.
* ``t0_ns``: first timestamp.

Sensor and reference errors, each with its analytic truth (the gyro reads
ω_m = M·ω_b + b(t) + n, with ω_b the true body rate):

* ``scale`` ``(3,)``: the diagonal of M (per-axis scale factors);
* ``misalignment`` ``(3,)``: M's upper off-diagonal (m_xy, m_xz, m_yz), so
  M = [[s_x, m_xy, m_xz], [0, s_y, m_yz], [0, 0, s_z]];
* ``bias_rate_rad_s2`` ``(3,)``: b grows linearly, b(t) = b_0 + ḃ·t (t since
  the first sample);
* ``bias_walk_rad_s2``: rate random walk K, rad/s/√s: b performs a Wiener
  process with increments of standard deviation K·√Δt on every axis;
* ``arw_rad_sqrt_s``: angle random walk N, rad/√s: white rate noise of
  standard deviation N/√Δt per sample (Δt the nominal interval);
* ``time_offset_s``: the reference's clock is off by this: the row stamped t
  holds the true orientation at t + time_offset_s, so ``time_offset`` of
  exactly this value aligns it;
* ``frame_rpy_deg``: the reference's body frame is rotated from the IMU
  frame by q_bs = ZYX(roll, pitch, yaw) (p_b = R_bs·p_s): it reports
  q_ib = q_is ⊗ q_bs⁻¹, and ``frame_rotation`` of exactly these angles
  brings it back to the IMU frame.

``SimulatedMotion.quat_wxyz`` is always the IMU's own truth q_is at its
samples; ``reference_wxyz`` is what the reference reports at the same stamps.

The log spans ``duration_s`` seconds in total (still period included) with
samples at ``rate_hz``; timestamps are integer nanoseconds and the truth is
evaluated at exactly those instants.

The ease-in is a time warp: with τ the time since the still period ended and
R = ``ramp_s``, the truth is q(s(τ)) with

    ṡ(τ) = ψ(τ/R),  ψ(x) = 350x⁴ − 1344x⁵ + 1960x⁶ − 1280x⁷ + 315x⁸  (0 ≤ x ≤ 1),

s(τ) = R·(70x⁵ − 224x⁶ + 280x⁷ − 160x⁸ + 35x⁹), and s(τ) = τ, ṡ = 1 from τ = R
on. ψ and its first three derivatives are 0 at x = 0 and match 1, 0, 0, 0 at
x = 1, so the rate ω = ṡ · ω_motion(s) and its first three derivatives are
continuous where the motion starts and where the ramp ends: the cubic ω model
keeps its fourth order across the start, where a step would cost it. ψ has
mean 1 over the ramp (it peaks at 1.79 at x = 5/9, playing the motion faster
for a while to catch up), so s(R) = R: from the end of the ramp the motion is
exactly the unwarped one on the same clock (``t_cross_ns`` of ``gimbal-pass``
does not move). The truth stays closed form: q̇ = dq/ds · ṡ.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.errors import ConfigError
from imuprop.model import GyroStream, OrientationSeries, mean_rates

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# A motion: (τ seconds since the motion started (M,), its parameters) → (q (M, 4), q̇ (M, 4)).
MotionFn = Callable[[FloatArray, Mapping[str, Any]], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class SimulatedMotion:
    """A synthetic gyro log and its true orientation.

    Attributes:
        name: motion name (a key of :data:`MOTIONS`).
        t_ns: ``(N,) int64`` sample times.
        omega_b: ``(N, 3) float64`` gyro rates in rad/s, bias and noise included;
            world-frame rates ω_i when ``omega_frame == "world"``.
        quat_wxyz: ``(N, 4) float64`` true q_ib at each sample.
        omega_frame: ``body`` or ``world``.
        params: every parameter used (defaults filled in) plus facts of the
            motion (e.g. ``t_cross_ns`` for ``gimbal-pass``); JSON-safe.
        reference_wxyz: ``(N, 4)`` what the reference reports at ``t_ns``
            (``time_offset_s`` and ``frame_rpy_deg`` applied); ``None`` when
            it is ``quat_wxyz`` itself.
        bias_true_rad_s: ``(N, 3)`` the bias b(t) added at each sample.
    """

    name: str
    t_ns: IntArray
    omega_b: FloatArray
    quat_wxyz: FloatArray
    omega_frame: str
    params: dict[str, Any] = field(default_factory=dict)
    reference_wxyz: FloatArray | None = None
    bias_true_rad_s: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.t_ns.size)


@dataclass(frozen=True)
class MotionSpec:
    """A registered motion: its closed form, its own parameters and a one-line description."""

    fn: MotionFn
    defaults: Mapping[str, Any]
    description: str
    # True when initial_rpy_deg is folded into the motion's own Euler angles.
    euler_initial: bool = False


DEFAULT_RAMP_S = 0.5
"""Ease-in after a still start, s: short enough that still detection sees the step from rest (a 1 s window)."""

COMMON_DEFAULTS: Mapping[str, Any] = {
    "bias_rad_s": (0.0, 0.0, 0.0),
    "still_s": 0.0,
    "ramp_s": None,
    "noise_rad_s": 0.0,
    "jitter": 0.0,
    "seed": 0,
    "frame": "body",
    "initial_rpy_deg": (0.0, 0.0, 0.0),
    "t0_ns": 0,
    "scale": (1.0, 1.0, 1.0),
    "misalignment": (0.0, 0.0, 0.0),
    "bias_rate_rad_s2": (0.0, 0.0, 0.0),
    "bias_walk_rad_s2": 0.0,
    "arw_rad_sqrt_s": 0.0,
    "time_offset_s": 0.0,
    "frame_rpy_deg": (0.0, 0.0, 0.0),
}


# A log longer than this is almost surely a typo (and would not fit in memory as text).
MAX_SAMPLES = 50_000_000


def _typed(motion_name: str, key: str, value: Any, default: Any) -> Any:
    """A parameter checked against the type of its default (vector, integer, number or text)."""
    where = f"simulate {motion_name}: {key}"
    if isinstance(default, tuple):
        return tuple(_vec3(value, key).tolist())
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected text, found {value!r}")
        return value
    if default is None:  # optional number (ramp_s): checked where it is used
        return value
    if isinstance(default, int) and isinstance(value, int | np.integer) and not isinstance(value, bool):
        return int(value)  # exact, even beyond 2**53
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a number, found {value!r}") from None
    if not math.isfinite(number):
        raise ConfigError(f"{where}: expected a finite number, found {value!r}")
    if isinstance(default, int):
        if number != int(number):
            raise ConfigError(f"{where}: expected a whole number, found {value!r}")
        if abs(number) > 2**53:
            raise ConfigError(f"{where}: {value!r} is beyond float precision; give it as an integer")
        return int(number)
    return number


def _vec3(value: Any, name: str) -> FloatArray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"simulate {name}: expected three numbers, found {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"simulate {name}: expected three finite numbers, found {value!r}")
    return v


def _pure(v: FloatArray) -> FloatArray:
    return np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)


# --- the ease-in after a still start -----------------------------------------------

# ψ(x) = ṡ and Σ(x) = s/R on the ramp, coefficients from x⁰ up (module docstring).
_RAMP_RATE = np.array([0.0, 0.0, 0.0, 0.0, 350.0, -1344.0, 1960.0, -1280.0, 315.0])
_RAMP_WARP = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 70.0, -224.0, 280.0, -160.0, 35.0])


def time_warp(tau: FloatArray, ramp_s: float) -> tuple[FloatArray, FloatArray]:
    """The ease-in s(τ) and ṡ(τ) ``(M,)`` of τ seconds since the motion started (module docstring)."""
    tau = np.asarray(tau, dtype=np.float64)
    if ramp_s <= 0.0:
        return tau, np.ones_like(tau)
    x = np.clip(tau / ramp_s, 0.0, 1.0)
    on_ramp = tau < ramp_s
    s = np.where(on_ramp, ramp_s * np.polynomial.polynomial.polyval(x, _RAMP_WARP), tau)
    sdot = np.where(on_ramp, np.polynomial.polynomial.polyval(x, _RAMP_RATE), 1.0)
    return s, sdot


def _unwarp(s_target: float, ramp_s: float) -> float:
    """τ with s(τ) = s_target (s is increasing): bisection on the ramp, the identity after it."""
    if s_target >= ramp_s or ramp_s <= 0.0:
        return s_target
    lo, hi = 0.0, ramp_s
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if ramp_s * float(np.polynomial.polynomial.polyval(mid / ramp_s, _RAMP_WARP)) < s_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --- motions -------------------------------------------------------------------


def _constant(tau: FloatArray, p: Mapping[str, Any]) -> tuple[FloatArray, FloatArray]:
    """m(τ) = exp(a·r·τ): rotation at ``rate_rad_s`` about the fixed body axis a."""
    axis = _vec3(p["axis"], "axis")
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        raise ConfigError("simulate constant: expected a non-zero axis, found (0, 0, 0)")
    omega = axis / norm * float(p["rate_rad_s"])
    q = so3.quat_exp(tau[:, None] * omega)
    # d/dτ exp(ωτ) = exp(ωτ) ⊗ (0, ω/2)
    qdot = so3.quat_multiply(q, _pure(0.5 * np.broadcast_to(omega, (tau.size, 3))))
    return q, qdot


def _coning(tau: FloatArray, p: Mapping[str, Any]) -> tuple[FloatArray, FloatArray]:
    """Classic coning: m(τ) = (cos(β/2), sin(β/2)·cos Ωτ, sin(β/2)·sin Ωτ, 0).

    The rotation axis lies in the x-y plane and turns at Ω about z while the
    angle β stays fixed; ω_b has a constant part along z and a rotating part
    in x-y, so consecutive rates do not commute (the coning error).
    """
    # The body z axis is tilted by β from the world z axis and sweeps a cone of half-angle β.
    beta = math.radians(float(p["half_angle_deg"]))
    big_omega = float(p["coning_rate_rad_s"])
    c, s = math.cos(0.5 * beta), math.sin(0.5 * beta)
    ph = big_omega * tau
    zero = np.zeros_like(tau)
    q = np.stack([np.full_like(tau, c), s * np.cos(ph), s * np.sin(ph), zero], axis=-1)
    qdot = np.stack([zero, -s * big_omega * np.sin(ph), s * big_omega * np.cos(ph), zero], axis=-1)
    return q, qdot


def _euler_quat_and_rate(e: FloatArray, edot: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Quaternion of ZYX angles e = (α, β, γ) ``(M, 3)`` and its derivative q̇ = ½ q ⊗ (0, ω_b) from their rates."""
    q = so3.euler_zyx_to_quat(e)
    sa, ca = np.sin(e[:, 0]), np.cos(e[:, 0])
    sb, cb = np.sin(e[:, 1]), np.cos(e[:, 1])
    ad, bd, gd = edot[:, 0], edot[:, 1], edot[:, 2]
    # ω_b = E_b⁻¹ · ė, E_b⁻¹ = [[1, 0, −sβ], [0, cα, sα·cβ], [0, −sα, cα·cβ]] (defined at every β).
    omega = np.stack([ad - sb * gd, ca * bd + sa * cb * gd, -sa * bd + ca * cb * gd], axis=-1)
    return q, 0.5 * so3.quat_multiply(q, _pure(omega))


def _sines(tau: FloatArray, p: Mapping[str, Any]) -> tuple[FloatArray, FloatArray]:
    amp = np.radians(_vec3(p["amplitude_deg"], "amplitude_deg"))
    freq = _vec3(p["frequency_hz"], "frequency_hz")
    phase = np.radians(_vec3(p["phase_deg"], "phase_deg"))
    offset = np.radians(_vec3(p["initial_rpy_deg"], "initial_rpy_deg"))
    w = 2.0 * np.pi * freq
    arg = tau[:, None] * w + phase
    e = offset + amp * (np.sin(arg) - np.sin(phase))
    edot = amp * w * np.cos(arg)
    return e, edot


def _euler_sine(tau: FloatArray, p: Mapping[str, Any]) -> tuple[FloatArray, FloatArray]:
    """Roll, pitch and yaw each a sinusoid about ``initial_rpy_deg`` (offset so e(0) = initial)."""
    e, edot = _sines(tau, p)
    return _euler_quat_and_rate(e, edot)


def _gimbal_pass(tau: FloatArray, p: Mapping[str, Any]) -> tuple[FloatArray, FloatArray]:
    """Pitch ramps at ``pitch_rate_deg_s`` through +90° at ``cross_s``; roll and yaw wobble."""
    e, edot = _sines(tau, p)
    rate = math.radians(float(p["pitch_rate_deg_s"]))
    # β(τ) = π/2 + rate·(τ − cross_s), the pitch sinusoid of _sines is not used.
    e[:, 1] = 0.5 * np.pi + rate * (tau - float(p["cross_s"]))
    edot[:, 1] = rate
    return _euler_quat_and_rate(e, edot)


def _still(tau: FloatArray, p: Mapping[str, Any]) -> tuple[FloatArray, FloatArray]:
    """No motion at all: the gyro reads only its bias and noise."""
    q = np.zeros((tau.size, 4))
    q[:, 0] = 1.0
    return q, np.zeros((tau.size, 4))


MOTIONS: dict[str, MotionSpec] = {
    "constant": MotionSpec(
        _constant,
        {"axis": (0.0, 0.0, 1.0), "rate_rad_s": 1.0},
        "constant rate_rad_s about a fixed body axis",
    ),
    "coning": MotionSpec(
        _coning,
        {"half_angle_deg": 10.0, "coning_rate_rad_s": 2.0 * np.pi},
        "coning: rotation by half_angle_deg about an axis turning in x-y at coning_rate_rad_s",
    ),
    "euler-sine": MotionSpec(
        _euler_sine,
        # 60 s at 200 Hz with peak |ω| ≈ 7.1 rad/s: the motion the accuracy figures are quoted on.
        {"amplitude_deg": (20.0, 15.0, 290.0), "frequency_hz": (0.1, 0.08, 0.222), "phase_deg": (0.0, 30.0, 60.0)},
        "roll, pitch and yaw each a sinusoid (amplitude_deg, frequency_hz, phase_deg)",
        euler_initial=True,
    ),
    "gimbal-pass": MotionSpec(
        _gimbal_pass,
        {
            "pitch_rate_deg_s": 20.0,
            "cross_s": 4.5,
            "amplitude_deg": (10.0, 0.0, 15.0),
            "frequency_hz": (0.3, 0.0, 0.2),
            "phase_deg": (0.0, 0.0, 0.0),
        },
        "pitch ramps through +90° at cross_s (stored as t_cross_ns) while roll and yaw wobble",
        euler_initial=True,
    ),
    "still": MotionSpec(_still, {}, "at rest: the gyro reads bias and noise only"),
}


def _timestamps(n: int, rate_hz: float, jitter: float, t0_ns: int, rng: np.random.Generator) -> IntArray:
    dt_ns = 1e9 / rate_hz
    if jitter == 0.0:
        offsets = np.rint(np.arange(n) * dt_ns).astype(np.int64)
    else:
        steps = np.rint(dt_ns * rng.uniform(1.0 - jitter, 1.0 + jitter, size=n - 1)).astype(np.int64)
        offsets = np.concatenate([[0], np.cumsum(np.maximum(steps, 1))])
    out: IntArray = np.int64(t0_ns) + offsets
    return out


def _check_t0(name: str, t0_ns: Any, duration_s: float) -> None:
    """Refuse a first stamp from which the log's stamps would not fit int64 nanoseconds."""
    if not -(2**62) <= t0_ns <= 2**62:
        raise ConfigError(f"simulate {name}: expected |t0_ns| <= 2^62 so stamps fit int64, found {t0_ns}")
    if abs(t0_ns) + duration_s * 1e9 * 2 >= 2**63:
        raise ConfigError(f"simulate {name}: t0_ns + {duration_s:g} s does not fit int64 nanoseconds; expected less")


def _check_common(name: str, p: dict[str, Any], rate_hz: float, duration_s: float) -> None:
    """Range checks of the common parameters; fills in the default ``ramp_s``.

    Raises:
        ConfigError: a value out of range, naming the parameter.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0 and math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"simulate {name}: expected positive rate and duration, found {rate_hz} Hz, {duration_s} s")
    if duration_s * rate_hz < 1:
        raise ConfigError(
            f"simulate {name}: {duration_s:g} s at {rate_hz:g} Hz is less than one sample interval; "
            "expected at least two samples"
        )
    if duration_s * rate_hz > MAX_SAMPLES:
        raise ConfigError(
            f"simulate {name}: {duration_s:g} s at {rate_hz:g} Hz is {duration_s * rate_hz:.3g} samples; "
            f"expected at most {MAX_SAMPLES:.0e}"
        )
    for key in ("noise_rad_s", "bias_walk_rad_s2", "arw_rad_sqrt_s"):
        if not p[key] >= 0:
            raise ConfigError(f"simulate {name}: expected {key} >= 0, found {p[key]}")
    if p["seed"] < 0:
        raise ConfigError(f"simulate {name}: expected a seed >= 0, found {p['seed']}")
    _check_t0(name, p["t0_ns"], duration_s)
    jitter = float(p["jitter"])
    if not 0.0 <= jitter < 1.0:
        raise ConfigError(f"simulate {name}: expected 0 <= jitter < 1, found {jitter}")
    if p["frame"] not in ("body", "world"):
        raise ConfigError(f"simulate {name}: expected frame body or world, found {p['frame']!r}")
    still_s = float(p["still_s"])
    if not still_s >= 0:
        raise ConfigError(f"simulate {name}: expected still_s >= 0, found {still_s}")
    try:
        ramp_s = (DEFAULT_RAMP_S if still_s > 0 else 0.0) if p["ramp_s"] is None else float(p["ramp_s"])
    except (TypeError, ValueError):
        ramp_s = math.nan
    if not (math.isfinite(ramp_s) and ramp_s >= 0):
        raise ConfigError(f"simulate {name}: expected ramp_s >= 0 seconds, found {p['ramp_s']!r}")
    p["ramp_s"] = ramp_s


def _truth(
    spec: MotionSpec, p: Mapping[str, Any], since_start_s: FloatArray, *, before_start: bool = False
) -> tuple[FloatArray, FloatArray]:
    """True q_ib and noise-free, bias-free rates (in ``p["frame"]``) at seconds since the motion starts.

    Before the start the sensor rests, unless ``before_start`` and the log has
    neither a still start nor a ramp: then the closed form holds there too (a
    reference whose clock runs ahead of the first sample).
    """
    if before_start and float(p["still_s"]) == 0.0 and float(p["ramp_s"]) == 0.0:
        resting = np.zeros(since_start_s.size, dtype=bool)
        warped, sdot = since_start_s, np.ones_like(since_start_s)
    else:
        resting = since_start_s < 0.0
        warped, sdot = time_warp(np.maximum(since_start_s, 0.0), float(p["ramp_s"]))
    m, mdot = spec.fn(warped, p)
    mdot = np.where(resting[:, None], 0.0, mdot * sdot[:, None])  # dq/dτ = dq/ds · ṡ
    omega_b = 2.0 * so3.quat_multiply(so3.quat_conjugate(m), mdot)[:, 1:] / np.sum(m * m, axis=1, keepdims=True)
    if spec.euler_initial:
        q = so3.quat_canonical(m)
    else:
        q0 = so3.euler_zyx_to_quat(np.radians(_vec3(p["initial_rpy_deg"], "initial_rpy_deg")))
        q = so3.quat_canonical(so3.quat_multiply(q0, m))
    return q, (so3.rotate(q, omega_b) if p["frame"] == "world" else omega_b)


# Gauss–Legendre nodes on [0, 1] and their weights: exact for polynomials of degree 15.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W


def delta_angles(m: SimulatedMotion) -> FloatArray:
    """The rotation increments a delta-angle gyro would report for ``m``: Δθ_k = ∫ω dt over [t_{k-1}, t_k].

    The integral of the closed-form rate by 8-point Gauss–Legendre quadrature
    per interval (error far below 1e-12 rad at the rates simulated), plus
    ``bias_rad_s``·h_k, plus ``noise_rad_s``·h_k·N(0, 1) when noise is asked
    for (a rate noise held over each interval). Row 0 covers the interval of
    the same length before the first stamp.

    Returns:
        ``(N, 3)`` rad, in the frame of ``m.omega_frame``.
    """
    p = dict(m.params)
    spec = MOTIONS[m.name]
    t = (m.t_ns - m.t_ns[0]).astype(np.float64) * 1e-9 - float(p["still_s"])
    h = np.diff(t)
    h = np.concatenate([h[:1], h])
    start = t - h
    nodes = start[:, None] + h[:, None] * _GL_X[None, :]
    _, rates = _truth(spec, p, nodes.reshape(-1))
    out = np.einsum("j,kjc->kc", _GL_W, rates.reshape(t.size, _GL_X.size, 3)) * h[:, None]
    out += h[:, None] * _vec3(p["bias_rad_s"], "bias_rad_s")[None, :]
    if float(p["noise_rad_s"]) > 0:
        rng = np.random.default_rng([int(p["seed"]), 1])
        out += h[:, None] * rng.normal(0.0, float(p["noise_rad_s"]), size=out.shape)
    return np.asarray(out, dtype=np.float64)


def motion(name: str, *, rate_hz: float = 200.0, duration_s: float = 10.0, **params: Any) -> SimulatedMotion:
    """Simulate a motion (a key of :data:`MOTIONS`).

    Args:
        name: ``constant``, ``coning``, ``euler-sine``, ``gimbal-pass`` or ``still``.
        rate_hz: nominal sample rate in Hz.
        duration_s: length of the log in seconds, the still period included.
        **params: the common parameters (module docstring) and the motion's own
            (``MOTIONS[name].defaults``).

    Returns:
        The samples, the truth and the parameters used.

    Raises:
        ConfigError: unknown motion or parameter, or a value out of range.
    """
    spec = MOTIONS.get(name)
    if spec is None:
        raise ConfigError(f"simulate: unknown motion {name!r}; expected one of {', '.join(MOTIONS)}")
    known = {**COMMON_DEFAULTS, **spec.defaults}
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"simulate {name}: unknown parameter(s) {', '.join(unknown)}; expected {', '.join(known)}")
    p: dict[str, Any] = {**known, **{k: _typed(name, k, v, known[k]) for k, v in params.items()}}
    _check_common(name, p, rate_hz, duration_s)
    jitter, still_s, ramp_s = float(p["jitter"]), float(p["still_s"]), float(p["ramp_s"])

    jitter_rng, noise_rng, walk_rng = np.random.default_rng(int(p["seed"])).spawn(3)
    n = max(2, round(duration_s * rate_hz) + 1)
    t_ns = _timestamps(n, float(rate_hz), jitter, int(p["t0_ns"]), jitter_rng)
    # Seconds since the first sample, from integer differences (exact to ~1e-16 relative).
    t_s = (t_ns - t_ns[0]).astype(np.float64) * 1e-9
    q, rates = _truth(spec, p, t_s - still_s)
    rates = _sensor(rates, p)
    bias_t = _bias_track(t_s, p, float(rate_hz), walk_rng)
    rates = rates + bias_t
    noise = float(p["noise_rad_s"])
    if noise > 0:
        rates = rates + noise_rng.normal(0.0, noise, size=rates.shape)
    arw = float(p["arw_rad_sqrt_s"])
    if arw > 0:
        rates = rates + noise_rng.normal(0.0, arw * math.sqrt(rate_hz), size=rates.shape)

    out_params = {k: (list(v) if isinstance(v, tuple | list | np.ndarray) else v) for k, v in p.items()}
    out_params.update(rate_hz=float(rate_hz), duration_s=float(duration_s))
    if name == "gimbal-pass":
        out_params["t_cross_ns"] = int(t_ns[0] + round((still_s + _unwarp(float(p["cross_s"]), ramp_s)) * 1e9))
    reference = _reference(spec, p, t_s - still_s, q)
    return SimulatedMotion(name, t_ns, rates, q, str(p["frame"]), out_params, reference, bias_t)


def sensor_matrix(scale: Any, misalignment: Any) -> FloatArray:
    """M ``(3, 3)`` of ω_m = M·ω + b: ``scale`` on the diagonal, ``misalignment`` (m_xy, m_xz, m_yz) above it."""
    s, m = _vec3(scale, "scale"), _vec3(misalignment, "misalignment")
    return np.array([[s[0], m[0], m[1]], [0.0, s[1], m[2]], [0.0, 0.0, s[2]]])


def _sensor(rates: FloatArray, p: Mapping[str, Any]) -> FloatArray:
    """M·ω per sample; the identity leaves the rates bit for bit as they are."""
    mat = sensor_matrix(p["scale"], p["misalignment"])
    if np.array_equal(mat, np.eye(3)):
        return rates
    return np.asarray(rates @ mat.T, dtype=np.float64)


def _bias_track(t_s: FloatArray, p: Mapping[str, Any], rate_hz: float, rng: np.random.Generator) -> FloatArray:
    """b(t) ``(M, 3)``: constant, plus the linear drift, plus the rate random walk."""
    bias = np.broadcast_to(_vec3(p["bias_rad_s"], "bias_rad_s"), (t_s.size, 3)).copy()
    slope = _vec3(p["bias_rate_rad_s2"], "bias_rate_rad_s2")
    if np.any(slope != 0.0):
        bias += t_s[:, None] * slope
    walk = float(p["bias_walk_rad_s2"])
    if walk > 0:
        steps = rng.normal(0.0, 1.0, size=(t_s.size, 3)) * walk * np.sqrt(np.diff(t_s, prepend=t_s[0]))[:, None]
        bias += np.cumsum(steps, axis=0)
    return bias


def _reference(spec: MotionSpec, p: Mapping[str, Any], since_start_s: FloatArray, q: FloatArray) -> FloatArray | None:
    """What the reference reports at the samples (its clock offset and frame applied), or ``None`` when it is ``q``."""
    offset = float(p["time_offset_s"])
    rpy = _vec3(p["frame_rpy_deg"], "frame_rpy_deg")
    if offset == 0.0 and not np.any(rpy != 0.0):
        return None
    ref = _truth(spec, p, since_start_s + offset, before_start=True)[0] if offset != 0.0 else q
    q_bs = so3.euler_zyx_to_quat(np.radians(rpy))
    return so3.quat_canonical(so3.quat_multiply(ref, so3.quat_conjugate(q_bs)))


def to_stream(m: SimulatedMotion, source: str = "sim", *, increments: bool = False) -> GyroStream:
    """The simulated log as a :class:`GyroStream` (format ``sim``) carrying its truth as reference.

    With ``increments``, the stream holds :func:`delta_angles` (``dtheta_b``) and
    ``omega_b`` their mean rates, as a delta-angle reader gives them.
    """
    dtheta = delta_angles(m) if increments else None
    return GyroStream(
        t_ns=m.t_ns,
        omega_b=m.omega_b if dtheta is None else mean_rates(m.t_ns, dtheta),
        dtheta_b=dtheta,
        source=source,
        format="sim",
        time_source="file",
        reference=OrientationSeries(
            m.t_ns, m.quat_wxyz if m.reference_wxyz is None else m.reference_wxyz, source=source
        ),
        meta={"motion": m.name, "omega_frame": m.omega_frame, "params": dict(m.params)},
    )


__all__ = [
    "DEFAULT_RAMP_S",
    "MOTIONS",
    "MotionSpec",
    "SimulatedMotion",
    "delta_angles",
    "motion",
    "sensor_matrix",
    "time_warp",
    "to_stream",
]
