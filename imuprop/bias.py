"""Gyro bias: still-interval detection, the static estimate, and a fit to a reference.

A gyro's bias b is the rate it reads when not rotating; ω_true = ω_measured − b.

* :func:`detect_still` finds intervals where the sensor does not rotate, from
  the gyro alone or from the gyro and accelerometer together;
* :func:`static_bias` is the mean gyro reading over those intervals;
* :func:`fit_bias` is the constant b whose integration is closest to a
  reference orientation (least squares on the geodesic error, Gauss–Newton);
* :func:`estimate` is the bias stage of the pipeline: the chosen one of these.

Choices are read by :func:`imuprop.options.parse_bias`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.errors import ConfigError, InputError, ReferenceDataError
from imuprop.model import BiasInfo, GyroStream
from imuprop.options import (
    DEFAULT_METHOD,
    DEFAULT_SOLVER,
    BiasMode,
    OmegaFrame,
    RunSpec,
    for_increments,
    parse_bias,
)
from imuprop.progress import Progress
from imuprop.reference import Alignment
from imuprop.segments import integrate_segments

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class StillConfig:
    """Thresholds of :func:`detect_still`.

    Both signals are first smoothed by a moving mean over ``smooth_s`` (so that
    motor vibration and white noise, which average out, do not count as
    motion); a sample is still when, over the ``window_s`` centred on it, the
    smoothed signals barely move.

    Attributes:
        window_s: length of the window judged, s.
        smooth_s: length of the moving mean applied first, s.
        gyro_std_max: largest standard deviation of the smoothed ω per axis, rad/s.
        gyro_mean_max: largest ‖mean ω‖, rad/s: a constant rate larger than
            this is a rotation, not a bias (MEMS biases are ≲ 0.1 rad/s).
        accel_std_max: largest standard deviation of the smoothed specific force
            per axis, m/s² (a constant rotation tilts gravity in the body frame).
        min_duration_s: shortest interval reported, s.
    """

    window_s: float = 1.0
    smooth_s: float = 0.1
    gyro_std_max: float = 0.01
    gyro_mean_max: float = 0.15
    accel_std_max: float = 0.1
    min_duration_s: float = 0.5


def _window_bounds(t_ns: IntArray, half_ns: int) -> tuple[IntArray, IntArray]:
    """For each sample, the first and one past the last sample within ±``half_ns`` of it."""
    lo = np.searchsorted(t_ns, t_ns - half_ns, side="left")
    hi = np.searchsorted(t_ns, t_ns + half_ns, side="right")
    return lo, hi


def _window_mean(bounds: tuple[IntArray, IntArray], x: FloatArray) -> FloatArray:
    """Mean of ``x`` ``(N, k)`` over each sample's window (:func:`_window_bounds`), column by column.

    Each column's running sum is taken over a contiguous copy: the same additions
    in the same order as down the strided column of ``x``, and faster.
    """
    lo, hi = bounds
    count = (hi - lo).astype(np.float64)
    out = np.empty(x.shape)
    csum = np.empty(x.shape[0] + 1)
    csum[0] = 0.0
    for k in range(x.shape[1]):
        np.cumsum(x[:, k], out=csum[1:])
        out[:, k] = (csum[hi] - csum[lo]) / count
    return out


def _window_std(bounds: tuple[IntArray, IntArray], x: FloatArray) -> FloatArray:
    # Centre first: the running sums of squares would otherwise cancel badly.
    xc = x - x.mean(axis=0)
    k = x.shape[1]
    both = _window_mean(bounds, np.concatenate([xc, xc * xc], axis=1))  # one pass for the two sums
    mean = both[:, :k]
    var = both[:, k:] - mean * mean
    return np.sqrt(np.maximum(var, 0.0))


def still_mask(
    t_ns: IntArray, omega_b: FloatArray, accel: FloatArray | None = None, config: StillConfig | None = None
) -> NDArray[np.bool_]:
    """Which samples are still, by the criteria of :class:`StillConfig`.

    Samples closer than half a window plus half a smoothing length to either
    end of the log are never still: their window is incomplete.

    Args:
        t_ns: ``(N,)`` strictly increasing sample times.
        omega_b: ``(N, 3)`` gyro rates, rad/s (bias included).
        accel: ``(N, 3)`` specific force, m/s², or ``None``.
        config: thresholds.

    Returns:
        ``(N,)`` bool.
    """
    cfg = config or StillConfig()
    half_s = round(cfg.smooth_s * 0.5e9)
    half_w = round(cfg.window_s * 0.5e9)
    finite = np.all(np.isfinite(omega_b), axis=1)
    if accel is not None:
        finite &= np.all(np.isfinite(accel), axis=1)
    omega = np.where(finite[:, None], omega_b, 0.0)
    smoothing, window = _window_bounds(t_ns, half_s), _window_bounds(t_ns, half_w)
    smooth = _window_mean(smoothing, omega)
    still = np.all(_window_std(window, smooth) <= cfg.gyro_std_max, axis=1)
    still &= np.linalg.norm(_window_mean(window, smooth), axis=1) <= cfg.gyro_mean_max
    if accel is not None:
        a = _window_mean(smoothing, np.where(finite[:, None], accel, 0.0))
        still &= np.all(_window_std(window, a) <= cfg.accel_std_max, axis=1)
    # A window holding a non-finite sample or an incomplete window judges nothing.
    bad = np.zeros(t_ns.size, dtype=bool)
    if not finite.all():
        bad = _window_mean(_window_bounds(t_ns, half_w + half_s), (~finite).astype(np.float64)[:, None])[:, 0] > 0
    margin = half_w + half_s
    inside = (t_ns - t_ns[0] >= margin) & (t_ns[-1] - t_ns >= margin)
    mask: NDArray[np.bool_] = still & ~bad & inside
    return mask


def detect_still(
    t_ns: IntArray, omega_b: FloatArray, accel: FloatArray | None = None, config: StillConfig | None = None
) -> tuple[tuple[int, int], ...]:
    """Still intervals ``((t0_ns, t1_ns), ...)`` (inclusive), in time order.

    Runs of still samples (:func:`still_mask`) become intervals; a run is split
    where consecutive samples are more than half a window apart (a gap), and
    runs shorter than ``min_duration_s`` are dropped.
    """
    cfg = config or StillConfig()
    mask = still_mask(t_ns, omega_b, accel, cfg)
    if not np.any(mask):
        return ()
    idx = np.flatnonzero(mask)
    max_step = cfg.window_s * 0.5e9
    breaks = np.flatnonzero((np.diff(idx) > 1) | (np.diff(t_ns[idx]) > max_step))
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    min_ns = cfg.min_duration_s * 1e9
    return tuple((int(t_ns[a]), int(t_ns[b])) for a, b in zip(starts, ends, strict=True) if t_ns[b] - t_ns[a] >= min_ns)


def static_bias(stream: GyroStream, config: StillConfig | None = None) -> BiasInfo:
    """Bias = mean gyro reading over the still intervals of the stream.

    The accelerometer is used for detection when the stream has one.

    Raises:
        InputError: no still interval found (the thresholds are named).
    """
    cfg = config or StillConfig()
    intervals = detect_still(stream.t_ns, stream.omega_b, stream.accel, cfg)
    if not intervals:
        sensors = "gyro and accelerometer" if stream.accel is not None else "gyro"
        raise InputError(
            f"{stream.source}: bias='static': expected a still interval of at least {cfg.min_duration_s:g} s "
            f"(smoothed {sensors} steady over {cfg.window_s:g} s), found none; use bias='fit' with a reference or X,Y,Z"
        )
    inside = np.zeros(len(stream), dtype=bool)
    for t0, t1 in intervals:
        inside |= (stream.t_ns >= t0) & (stream.t_ns <= t1)
    bias = stream.omega_b[inside].mean(axis=0)
    return BiasInfo(
        mode="static",
        rad_s=(float(bias[0]), float(bias[1]), float(bias[2])),
        still_intervals_ns=intervals,
    )


def _rate_initial_guess(
    t_ns: IntArray, omega_b: FloatArray, reference_wxyz: FloatArray, omega_frame: str
) -> FloatArray:
    """A linear first estimate: mean of (measured − reference) rate over consecutive reference samples."""
    ok = np.isfinite(reference_wxyz[:, 0])
    pair = ok[:-1] & ok[1:]
    if not np.any(pair):
        return np.zeros(3)
    q0, q1 = reference_wxyz[:-1][pair], reference_wxyz[1:][pair]
    dt = np.diff(t_ns)[pair].astype(np.float64) * 1e-9
    rot_b = so3.rotvec_between(q0, q1)  # body-frame rotation vector
    rot = so3.rotate(q0, rot_b) if omega_frame == "world" else rot_b
    # Midpoint-rate measurement over each interval, weighted by its length.
    meas = 0.5 * (omega_b[:-1][pair] + omega_b[1:][pair]) * dt[:, None]
    return np.asarray((meas - rot).sum(axis=0) / dt.sum(), dtype=np.float64)


def _gauss_newton(
    residual: Callable[[FloatArray], FloatArray], b0: FloatArray, *, max_iterations: int, tol: float
) -> tuple[FloatArray, float, int]:
    """Minimise ‖residual(b)‖² over a 3-vector b from ``b0``: (b, cost, iterations).

    The Jacobian is by forward differences, reused while steps keep lowering
    the cost, with a step-halving line search.
    """
    h = 1e-6  # rad/s: ~1e-5 rad over 10 s, far above round-off and well inside the linear range

    def jacobian(b: FloatArray, r: FloatArray) -> FloatArray:
        return np.stack([(residual(b + h * e) - r) / h for e in np.eye(3)], axis=1)

    b = b0
    r = residual(b)
    cost = float(r @ r)
    # The residual is nearly linear in b, so the Jacobian is kept while steps keep
    # lowering the cost (a chord method: one integration per step instead of four)
    # and computed again at the current b when a step fails to.
    jac, fresh = jacobian(b, r), True
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        # Normal equations: 3 × 3, and J's columns are far from parallel.
        step = np.linalg.solve(jac.T @ jac, -(jac.T @ r))
        r_new = residual(b + step)
        cost_new = float(r_new @ r_new)
        if cost_new > cost and not fresh:
            jac, fresh = jacobian(b, r), True
            continue
        for _ in range(30):
            if cost_new <= cost:
                break
            step = 0.5 * step
            r_new = residual(b + step)
            cost_new = float(r_new @ r_new)
        else:
            break  # no descent along the step: b is at the minimum to round-off
        b, r, cost, fresh = b + step, r_new, cost_new, False
        if float(np.linalg.norm(step)) < tol:
            break
    return b, cost, iterations


@dataclass(frozen=True)
class _FitResidual:
    """b ↦ the stacked rotation vectors log(q_ref⁻¹ ⊗ q(b)) at the reference's samples, q(b) integrated for ω − b."""

    stream: GyroStream
    pieces: Sequence[slice]
    q0: FloatArray
    reference_wxyz: FloatArray
    ok: NDArray[np.bool_]  # the samples the reference has
    spec: RunSpec
    omega_frame: str
    bar: Progress

    @cached_property
    def _rows(self) -> slice | NDArray[np.bool_]:
        """The samples compared: every one as a slice (views, not copies) when the reference has them all."""
        return slice(None) if self.ok.all() else self.ok

    @cached_property
    def _reference(self) -> FloatArray:
        """q_ref at those samples: the same at every evaluation."""
        return self.reference_wxyz[self._rows]

    def __call__(self, b: FloatArray) -> FloatArray:
        traj = integrate_segments(
            self.stream, self.pieces, self.q0, self.reference_wxyz, spec=self.spec, omega_frame=self.omega_frame, bias=b
        )
        r = so3.rotvec_between(self._reference, traj.quat_wxyz[self._rows])
        self.bar.advance()
        return np.asarray(r.reshape(-1), dtype=np.float64)


def fit_run(
    stream: GyroStream, method: str = DEFAULT_METHOD, solver: str = DEFAULT_SOLVER, omega: str | None = None
) -> RunSpec:
    """The run a fit of ``stream`` integrates, for increments where the stream holds them.

    ``omega`` ``None`` is the solver's default ω model, for rates or for increments.
    """
    spec = RunSpec.with_defaults(method, solver, omega)
    return spec if stream.dtheta_b is None else for_increments((spec,))[0]


def fit_bias(
    stream: GyroStream,
    reference_wxyz: FloatArray,
    *,
    initial_wxyz: ArrayLike,
    method: str = DEFAULT_METHOD,
    solver: str = DEFAULT_SOLVER,
    omega: str | None = None,
    omega_frame: str = OmegaFrame.BODY,
    parts: Sequence[slice] | None = None,
    start_rad_s: ArrayLike | None = None,
    max_iterations: int = 20,
    tol_rad_s: float = 1e-11,
    progress: bool = False,
) -> BiasInfo:
    """The constant bias minimising Σ‖log(q_ref⁻¹ ⊗ q(b))‖² over the reference's samples.

    q(b) is the integrator's own result for ω − b (``imuprop.integration`` with
    the given method, solver and ω model), so the fit is exact for the
    discretisation used. Gauss–Newton on the 3 components, with the Jacobian by
    forward differences of the integrator, reused while it keeps lowering the
    cost (the residual is smooth and close to linear in b), and a step-halving
    line search; it starts from the mean difference between measured and
    reference rates.

    Args:
        stream: a repaired stream (strictly increasing, finite).
        reference_wxyz: ``(N, 4)`` the reference at ``stream.t_ns``, NaN rows
            outside its span (see :func:`imuprop.reference.associate`).
        initial_wxyz: ``(4,)`` orientation at ``stream.t_ns[0]``.
        method: integration method used for the fit.
        solver: its solver.
        omega: its ω model; ``None`` the solver's default, for rates or for increments as the stream holds.
        omega_frame: ``body`` or ``world``.
        parts: segments integrated on their own (``on_gap='split'``, see
            :func:`imuprop.segments.integrate_segments`); ``None`` is one segment.
        start_rad_s: first guess instead of the rate-difference estimate.
        max_iterations: Gauss–Newton iterations at most.
        tol_rad_s: stop when a step is smaller than this.
        progress: a progress bar on a terminal, by integration of the fit
            (the bar's end is an upper bound: the fit usually stops before).

    Returns:
        ``BiasInfo(mode="fit")`` with ``iterations``, ``rms_deg``
        (RMS geodesic error at the fitted bias), ``samples``.

    Raises:
        ReferenceDataError: fewer than 2 reference samples overlap the stream.
    """
    ok = np.isfinite(reference_wxyz[:, 0])
    n_ok = int(np.count_nonzero(ok))
    if n_ok < 2:
        raise ReferenceDataError(
            f"{stream.source}: bias='fit': expected at least 2 reference samples inside the gyro span, found {n_ok}"
        )
    q0, spec = np.asarray(initial_wxyz, dtype=np.float64), fit_run(stream, method, solver, omega)
    pieces = [slice(0, len(stream))] if parts is None else parts
    bar = Progress(4 * max_iterations + 1, "fitting the bias", enabled=progress)
    fit = _FitResidual(stream, pieces, q0, reference_wxyz, ok, spec, omega_frame, bar)
    b0 = (
        _rate_initial_guess(stream.t_ns, stream.omega_b, reference_wxyz, omega_frame)
        if start_rad_s is None
        else np.asarray(start_rad_s, dtype=np.float64).reshape(3)
    )
    with bar:
        b, cost, iterations = _gauss_newton(fit, b0, max_iterations=max_iterations, tol=tol_rad_s)
    return BiasInfo(
        mode="fit",
        rad_s=(float(b[0]), float(b[1]), float(b[2])),
        iterations=iterations,
        rms_deg=float(np.degrees(np.sqrt(cost / n_ok))),
        samples=n_ok,
        fit_run=fit.spec.label,
    )


def given_bias(bias: str | ArrayLike) -> BiasInfo:
    """``BiasInfo`` for a bias given by the user, ``"X,Y,Z"`` or ``(3,)`` in rad/s (see :func:`parse_bias`)."""
    vec = parse_bias(bias)
    if isinstance(vec, BiasMode):
        raise ConfigError(f"bias: expected X,Y,Z in rad/s, found the mode {vec.value!r}", param="bias")
    return BiasInfo(mode="given", rad_s=(float(vec[0]), float(vec[1]), float(vec[2])))


def estimate(
    bias: str | ArrayLike,
    *,
    repaired: GyroStream,
    alignment: Alignment,
    omega_frame: str = OmegaFrame.BODY,
    parts: Sequence[slice] | None = None,
    progress: bool = False,
) -> BiasInfo:
    """The bias stage: ``none``, ``static`` (over the whole repaired stream), ``fit`` or a given ``X,Y,Z``.

    Args:
        bias: the choice, as :func:`imuprop.options.parse_bias` reads it.
        repaired: the repaired stream; rest before the reference starts counts
            for ``static`` too, so the whole stream is searched.
        alignment: what is integrated and the reference there (``fit`` needs one).
        omega_frame: ``body`` or ``world``.
        parts: segments integrated on their own (``on_gap="split"``).
        progress: a progress bar on a terminal for the fit.

    Raises:
        ConfigError: ``fit`` without a reference.
    """
    choice_ = parse_bias(bias)
    if not isinstance(choice_, BiasMode):
        return given_bias(choice_)
    if choice_ is BiasMode.NONE:
        return BiasInfo(mode="none")
    if choice_ is BiasMode.STATIC:
        return static_bias(repaired)
    if alignment.reference_wxyz is None:
        raise ConfigError("bias 'fit': expected a reference to fit against, found none", param="bias")
    return fit_bias(
        alignment.work,
        alignment.reference_wxyz,
        initial_wxyz=alignment.q0_wxyz,
        omega_frame=omega_frame,
        parts=parts,
        progress=progress,
    )


__all__ = [
    "StillConfig",
    "detect_still",
    "estimate",
    "fit_bias",
    "fit_run",
    "given_bias",
    "static_bias",
    "still_mask",
]
